"""``sysid export``: the files and the summary, the closed-loop check, the errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sysid.cli import main
from sysid.controllers.codegen.check import find_compiler


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_classical_export_with_check_json(tmp_path, capsys):
    code, out, err = _run(capsys, ["export", "--system", "ffb", "--classical", "--c", tmp_path,
                                   "--name", "ffb_pid", "--fixed-point", "--saturation", "10",
                                   "--check", "--json"])
    assert code == 0, err
    doc = json.loads(out)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["ffb_pid.c", "ffb_pid.h", "ffb_pid_check.png", "ffb_pid_q.c",
                     "ffb_pid_q.h"]
    assert doc["anti_windup"] == "conditional integration"
    fp = doc["fixed_point"]
    assert fp["worst_case_state_margin"] >= 2.0  # one bit of headroom over the l1 bound
    assert fp["output"]["saturation_counts"] == round(10.0 / fp["output"]["lsb"])
    chk = doc["check"]
    assert chk["implementation"] == ("C (ctypes)" if find_compiler() else "numpy")
    for what in ("step", "sweep"):
        assert chk[what]["fixed_vs_double"]["theta_p"] < 0.01
        assert chk[what]["double_vs_continuous"]["theta_p"] < 0.1
    # the limit cycle is of the order of the θp sensor's resolution (1e-4 rad), not more
    for arith in ("double", "float32", "fixed"):
        assert chk["limit_cycle"][arith]["theta_p_pp_rad"] < 2e-3
    header = (tmp_path / "ffb_pid.h").read_text()
    assert "#define FFB_PID_NX 4" in header and "ffb_pid_state" in header
    assert "FFB_PID_SATURATION 10.0" in header


@pytest.mark.slow
def test_controller_file_export_prints_formats(tmp_path, capsys, default_controller):
    path, _ = default_controller("epas")
    code, out, err = _run(capsys, ["export", path, "--c", tmp_path, "--name", "steer_ctrl",
                                   "--fixed-point", "--float32"])
    assert code == 0, err
    assert "fixed point: inputs theta_p_ref Q" in out and "worst-case state margin" in out
    text = (tmp_path / "steer_ctrl.c").read_text()
    assert "float steer_ctrl_step(steer_ctrl_state *s, const float in[4])" in text
    sha = __import__("hashlib").sha256(path.read_bytes()).hexdigest()
    assert sha in text


@pytest.mark.parametrize("argv,needle", [
    (["--system", "epas", "--classical", "--name", "9x"], "--name: expected a C identifier"),
    (["--name", "k"], "expected a CONTROLLER.json or --classical"),
    (["--classical", "--name", "k"], "--classical: give --system"),
    (["--system", "epas", "--classical", "--name", "k", "--saturation", "-1"],
     "--saturation: expected a torque > 0"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, needle):
    code, out, err = _run(capsys, ["export", "--c", tmp_path / "out", *argv])
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_ranges_file_sets_the_input_formats(tmp_path, capsys):
    ranges = tmp_path / "r.toml"
    ranges.write_text("theta_p = 1.0\ntheta_p_ref = 1.0\nomega_p = 8.0\n")
    code, out, err = _run(capsys, ["export", "--system", "epas", "--classical", "--c",
                                   tmp_path / "c", "--name", "k", "--fixed-point", "--ranges",
                                   ranges, "--json"])
    assert code == 0, err
    ins = json.loads(out)["fixed_point"]["inputs"]
    # the largest fraction bits f with range * 2^f <= 2^30: 30 for 1 rad, 27 for 8 rad/s
    assert ins["theta_p"]["format"] == "Q2.30" and ins["omega_p"]["format"] == "Q5.27"
    assert np.isclose(ins["M_tb"]["range"], 20.0)
