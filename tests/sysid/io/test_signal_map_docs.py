"""The signal-map guide (docs/signal-maps.md) is true: its ROS 2 example map, read from the
document itself, loads a file written by the official ROS 2 MCAP writer in the layout the
guide describes, with the unit conversions it states; the errors it promises happen."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.errors import MissingSignalError, SignalMapError

pytest.importorskip("mcap_ros2")

DOC = Path(__file__).resolve().parents[3] / "docs" / "signal-maps.md"

def _doc_map() -> dict:
    """The first ```toml block of the guide."""
    blocks = re.findall(r"```toml\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    assert blocks, "docs/signal-maps.md has no toml example"
    return tomllib.loads(blocks[0])


def _write_vehicle_log(path: Path, joint_state_msgdef: str, n: int = 400) -> dict[str, np.ndarray]:
    """The guide's vehicle: JointState (wheel, motor; degrees at the motor side) and two
    Float64 topics, 1 kHz; returns the raw values written."""
    import mcap_ros2.writer

    rng = np.random.default_rng(3)
    raw = {k: rng.standard_normal(n) for k in
           ("wheel_vel", "motor_pos", "motor_vel", "torque", "tb")}
    t = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    with open(path, "wb") as f:
        w = mcap_ros2.writer.Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", joint_state_msgdef)
        f64 = w.register_msgdef("std_msgs/msg/Float64", "float64 data")
        for i in range(n):
            stamp = int(t[i])
            header = {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9},
                      "frame_id": "eps"}
            w.write_message("/eps/joint_states", js, {
                "header": header, "name": ["steering_wheel", "motor"],
                "position": [0.0, float(raw["motor_pos"][i])],
                "velocity": [float(raw["wheel_vel"][i]), float(raw["motor_vel"][i])],
                "effort": []}, log_time=stamp, publish_time=stamp, sequence=i)
            w.write_message("/eps/motor_torque", f64, {"data": float(raw["torque"][i])},
                            log_time=stamp, publish_time=stamp, sequence=i)
            w.write_message("/eps/torsion_bar", f64, {"data": float(raw["tb"][i])},
                            log_time=stamp, publish_time=stamp, sequence=i)
        w.finish()
    return raw


def test_guide_example_map_loads_a_ros2_vehicle_log(tmp_path, mk):
    path = tmp_path / "vehicle.mcap"
    raw = _write_vehicle_log(path, mk.JOINTSTATE_MSGDEF)
    rec = sysid.load(path, signals=_doc_map())
    s = rec.signals
    deg = math.pi / 180.0
    np.testing.assert_allclose(s["M_mot"], raw["torque"], rtol=0, atol=0)
    np.testing.assert_allclose(s["M_tb"], raw["tb"], rtol=0, atol=0)
    np.testing.assert_allclose(s["theta_p"], raw["motor_pos"] * deg / 25.0, rtol=1e-15)
    np.testing.assert_allclose(s["omega_p"], raw["motor_vel"] * deg / 25.0, rtol=1e-15)
    np.testing.assert_allclose(s["omega_s"], raw["wheel_vel"] * deg, rtol=1e-15)
    np.testing.assert_allclose(np.diff(s.index), 1e-3, rtol=1e-9)


def test_guide_example_map_from_a_toml_file_and_header_stamps(tmp_path, mk):
    """The same map as a file, with time = "header": the stamps equal the log times here."""
    path = tmp_path / "vehicle.mcap"
    raw = _write_vehicle_log(path, mk.JOINTSTATE_MSGDEF)
    text = re.findall(r"```toml\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)[0]
    # only the JointState topic has a header; map the signals of that topic alone
    lines = [ln for ln in text.splitlines()
             if ln.startswith(("theta_p", "omega_p", "omega_s"))]
    map_file = tmp_path / "eps_map.toml"
    map_file.write_text('time = "header"\n' + "\n".join(lines) + "\n", encoding="utf-8")
    rec = sysid.load(path, signals=map_file)
    np.testing.assert_allclose(rec.signals["omega_s"], raw["wheel_vel"] * math.pi / 180,
                               rtol=1e-15)


def test_guide_errors_topic_listing_and_bad_map(tmp_path, mk):
    path = tmp_path / "vehicle.mcap"
    _write_vehicle_log(path, mk.JOINTSTATE_MSGDEF, n=50)
    with pytest.raises(MissingSignalError, match=r"/eps/joint_states"):
        sysid.load(path, signals={"M_mot": "/eps/motor_torq:data"})
    with pytest.raises(MissingSignalError, match="they contain data"):
        sysid.load(path, signals={"M_mot": "/eps/motor_torque:value"})
    with pytest.raises(SignalMapError):
        sysid.load(path, signals={"M_mot": {"source": "/eps/motor_torque:data",
                                            "scale": float("nan")}})
    with pytest.raises(SignalMapError, match="unknown keys"):
        sysid.load(path, signals={"M_mot": {"source": "/eps/motor_torque:data", "gain": 2}})
    # other names than the canonical ones are kept, as the guide says
    rec = sysid.load(path, signals={"M_mot": "/eps/motor_torque:data",
                                    "rack_force": "/eps/torsion_bar:data"})
    assert list(rec.signals.columns) == ["M_mot", "rack_force"]
