"""Regenerate the example logs and ``manifest.toml`` from the commands listed here.

Run from the repository root: ``python datasets/regenerate.py``. Each entry's
command runs inside ``datasets/``; the manifest records the command, the true
parameters (from the ``.truth.toml`` the simulator writes), c_p, J_arm, size and
SHA-256. The logs of one system share one plant (the same ``--perturb`` seed), so
``sysid fit datasets/*.mcap`` fits several logs of the same steering, as a test
engineer would log it: a long bundled log and a short one in another layout.
"""

from __future__ import annotations

import hashlib
import os
import shlex
from pathlib import Path

import tomli_w

from sysid.cli import main
from sysid.io.paramfile import read_parameter_file

HERE = Path(__file__).resolve().parent

ENTRIES = [
    ("epas_open_loop_p11_bundled_zstd.mcap",
     "EPAS open loop, parameters scaled by seeded factors (perturb 11), log sweep 0.05-20 Hz "
     "in 150 s, 0.4 N*m, rack load c_p = 20 N*m/rad, one JSON message per sample",
     "sysid simulate --system epas --perturb 11 --seed 1 --duration 150 --f-start 0.05 "
     "--layout bundled --compression zstd --no-message-index "
     "-o epas_open_loop_p11_bundled_zstd.mcap"),
    ("epas_open_loop_p11_per_topic_json_zstd.mcap",
     "EPAS open loop, the same plant (perturb 11), another run: log sweep 0.1-20 Hz in 60 s, "
     "one JSON topic per signal (no omega_s)",
     "sysid simulate --system epas --perturb 11 --seed 2 --duration 60 --f-start 0.1 "
     "--layout per_topic_json --compression zstd --signals M_mot,M_d,theta_p,omega_p,M_tb "
     "--no-message-index -o epas_open_loop_p11_per_topic_json_zstd.mcap"),
    ("ffb_closed_loop_p23_ros2_lz4.mcap",
     "FFb closed loop under the classical controller (Table II, 15 Hz omega_p filter, Euler at "
     "1 ms), parameters scaled (perturb 23), log reference sweep 0.1-15 Hz in 60 s, 1 deg, "
     "ROS 2 std_msgs/msg/Float64 topics, lz4",
     "sysid simulate --system ffb --perturb 23 --seed 3 --duration 60 --f-start 0.1 "
     "--layout per_topic_ros2 --compression lz4 --signals theta_p_ref,M_mot,theta_p,omega_p,M_tb "
     "--no-message-index -o ffb_closed_loop_p23_ros2_lz4.mcap"),
    ("ffb_closed_loop_p23_bundled_zstd.mcap",
     "FFb closed loop, the same rig (perturb 23), another run: log reference sweep 0.05-15 Hz "
     "in 150 s, 1 deg, one JSON message per sample",
     "sysid simulate --system ffb --perturb 23 --seed 4 --duration 150 --f-start 0.05 "
     "--layout bundled --compression zstd --no-message-index "
     "-o ffb_closed_loop_p23_bundled_zstd.mcap"),
]

HEADER = """\
# Example logs made by `sysid simulate` (see README.md). One table per file:
# the exact command (run inside datasets/), the true parameters under the
# SteeringParameters names, and c_p / J_arm. Written by datasets/regenerate.py;
# regenerated and compared by tests/sysid/test_simulate_datasets.py.

"""


def main_() -> None:
    cwd = os.getcwd()
    files = {}
    try:
        os.chdir(HERE)
        for name, description, command in ENTRIES:
            argv = shlex.split(command)
            if main(argv[1:]) != 0:
                raise SystemExit(f"failed: {command}")
            truth_file = name.removesuffix(".mcap") + ".truth.toml"
            truth = read_parameter_file(truth_file)
            data = (HERE / name).read_bytes()
            files[name] = {
                "description": description, "command": command, "system": truth.system,
                "experiment": "closed_loop" if name.startswith("ffb_") else "open_loop",
                "truth_file": truth_file, "bytes": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "c_p": truth.extra["truth"]["c_p"], "J_arm": truth.extra["truth"]["J_arm"],
                "parameters": truth.parameters.as_dict(),
            }
    finally:
        os.chdir(cwd)
    (HERE / "manifest.toml").write_text(HEADER + tomli_w.dumps({"files": files}), "utf-8")
    keep = {n for n, _, _ in ENTRIES} | {n.removesuffix(".mcap") + ".truth.toml"
                                         for n, _, _ in ENTRIES}
    for path in HERE.glob("*.mcap"):
        if path.name not in keep:
            path.unlink()
    for path in HERE.glob("*.truth.toml"):
        if path.name not in keep:
            path.unlink()


if __name__ == "__main__":
    main_()
