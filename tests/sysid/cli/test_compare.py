"""``sysid compare``: JSON keys, table, bad arguments."""

import json
import subprocess
import sys

import pytest

from sysid.cli import main

KEYS = {"controller", "J_arm", "cutoff_hz", "peak_db", "phase_margin_deg", "gain_margin_db"}


def test_json_output(capsys):
    assert main(["compare", "--system", "ffb", "--arm-inertia", "0,0.5", "--json",
                 "--no-hinf"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["system"] == "ffb"
    assert {r["controller"] for r in doc["results"]} >= {
        "classical", "static_torque_feedback", "torque_pi"}
    for r in doc["results"]:
        assert KEYS <= set(r)
    unstable = [r for r in doc["results"] if r["controller"] == "classical" and r["J_arm"] == 0.5]
    assert unstable and all(r["cutoff_hz"] is None for r in unstable)  # NaN written as null
    epas_like = [r for r in doc["results"] if r["J_arm"] == 0.0 and r["variant"] == "ideal"]
    assert all(isinstance(r["cutoff_hz"], float) for r in epas_like)


def test_table_output(capsys, tmp_path):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("epas", EPAS.replace(J_s=0.04)))
    assert main(["compare", "--params", str(path), "--arm-inertia", "0", "--no-hinf"]) == 0
    out = capsys.readouterr().out
    assert "system: epas" in out and "static torque feedback" in out


@pytest.mark.parametrize("argv,reason", [
    (["compare"], "--system"),
    (["compare", "--system", "epas", "--arm-inertia", "x"], "--arm-inertia"),
    (["compare", "--system", "epas", "--arm-inertia", "-1"], "--arm-inertia"),
    (["compare", "--params", "/nonexistent.toml"], "not found"),
])
def test_bad_arguments_exit_nonzero_with_one_line(argv, reason):
    proc = subprocess.run([sys.executable, "-m", "sysid.cli", *argv], capture_output=True,
                          text=True, check=False)
    assert proc.returncode != 0
    assert reason in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3  # usage + one reason at most


def test_system_contradicting_params_file(tmp_path, capsys):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("ffb", FFB))
    assert main(["compare", "--system", "epas", "--params", str(path)]) == 2
    assert "contradicts" in capsys.readouterr().err


def test_synth_takes_the_system_from_the_parameter_file(tmp_path, capsys):
    import json as _json

    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("ffb", FFB))
    out = tmp_path / "k.json"
    assert main(["synth", "--params", str(path), "-o", str(out)]) == 0
    doc = _json.loads(out.read_text())
    assert doc["inputs"] == ["theta_p_ref", "theta_p", "omega_p", "M_tb"] and doc["order"] == 5
    assert main(["synth", "-o", str(out)]) == 2
    assert "--system" in capsys.readouterr().err
