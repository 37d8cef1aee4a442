"""``sysid simulate``: writes LOG.mcap and LOG.truth.toml, JSON summary, typed failures."""

from __future__ import annotations

import json

import pytest

from sysid.cli import main
from sysid.cli.simulate import truth_path
from sysid.io.mcap_writer import decoded_messages, read_metadata
from sysid.io.paramfile import ParameterFile, read_parameter_file, write_parameter_file
from sysid.simulation import perturb_parameters
from sysid.system.presets import EPAS, FFB

SHORT = ["--duration", "1", "--f-start", "1", "--f-stop", "5"]


def test_simulate_writes_log_and_truth_with_json_summary(tmp_path, capsys):
    out = tmp_path / "e.mcap"
    rc = main(["simulate", "--system", "epas", *SHORT, "--c-p", "12", "--seed", "4",
               "--layout", "per_topic_json", "-o", str(out), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["output"] == str(out) and summary["bytes"] == out.stat().st_size
    assert summary["n_samples"] == 1001 and summary["truth"]["c_p"] == 12.0
    truth = read_parameter_file(truth_path(out))
    assert truth_path(out).name == "e.truth.toml"
    assert truth.parameters == EPAS and truth.extra["truth"]["seed"] == 4
    meta = read_metadata(out)
    assert meta["system"] == "epas" and "--c-p 12.0" in meta["generator"]
    assert meta["generator"].startswith("sysid simulate --system epas")
    d = decoded_messages(out)
    assert len(d["/steering/M_d:value"]) == 1001


def test_simulate_ffb_with_params_file_perturbation_and_delay(tmp_path, capsys):
    pfile = tmp_path / "p.toml"
    write_parameter_file(pfile, ParameterFile("ffb", FFB.replace(J_p=0.002)))
    out = tmp_path / "f.mcap"
    rc = main(["simulate", "--system", "ffb", "--params", str(pfile), "--perturb", "3",
               "--delay", "--J-arm", "0.01", *SHORT, "--layout", "per_topic_ros2",
               "--compression", "lz4", "--signals", "theta_p_ref,M_mot,theta_p", "-o", str(out)])
    assert rc == 0
    assert "real time" in capsys.readouterr().out
    truth = read_parameter_file(truth_path(out))
    assert truth.parameters == perturb_parameters(FFB.replace(J_p=0.002), 3)
    assert truth.extra["truth"]["sensors"]["delay_samples"] == 1
    assert truth.extra["truth"]["J_arm"] == 0.01
    meta = read_metadata(out)
    assert json.loads(meta["controller"])["omega_filter_hz"] == 15.0
    assert set(json.loads(meta["units"])) == {"theta_p_ref", "M_mot", "theta_p"}


@pytest.mark.parametrize(
    "argv, reason",
    [
        (["--duration", "-1"], "duration"),
        (["--f-start", "30"], "f_start"),
        (["--theta-quantum=-1e-4"], "theta_p_quantum"),
        (["--signals", "theta_p_ref"], "theta_p_ref"),
    ],
)
def test_bad_input_exits_2_with_one_line_reason(tmp_path, capsys, argv, reason):
    rc = main(["simulate", "--system", "epas", *SHORT, *argv, "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and reason in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()


def test_params_file_of_the_other_system_is_refused(tmp_path, capsys):
    pfile = tmp_path / "p.toml"
    write_parameter_file(pfile, ParameterFile("epas", EPAS))
    rc = main(["simulate", "--system", "ffb", "--params", str(pfile), *SHORT,
               "-o", str(tmp_path / "x.mcap")])
    assert rc == 2 and "epas" in capsys.readouterr().err


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "--perturb" in out and "truth.toml" in out
