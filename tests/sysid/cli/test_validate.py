"""``sysid validate``: exit 0 on an adequate log, 3 on a model that is not, 2 on bad input;
the --json keys and their types."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from sysid.cli import main
from sysid.io.paramfile import ParameterFile, read_parameter_file, write_parameter_file

ROOT = Path(__file__).resolve().parents[3]
LOG = ROOT / "datasets" / "epas_open_loop_p11_per_topic_json_zstd.mcap"
TRUTH = LOG.with_suffix(".truth.toml")


def _run(capsys, *argv):
    code = main(["validate", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def _wrong_params(tmp_path: Path) -> Path:
    pf = read_parameter_file(TRUTH)
    bad = dataclasses.replace(pf.parameters, J_p=1.4 * pf.parameters.J_p)
    path = tmp_path / "wrong.toml"
    write_parameter_file(path, ParameterFile("epas", bad))
    return path


@pytest.mark.slow
def test_true_parameters_exit_0_with_the_json_keys(capsys, tmp_path):
    code, out, _ = _run(capsys, LOG, "--params", TRUTH, "--json", "--plot", tmp_path)
    assert code == 0
    doc = json.loads(out)
    assert doc["adequate"] is True
    (log,) = doc["logs"]
    assert isinstance(log["file"], str) and log["file"].endswith(LOG.name)
    assert log["adequate"] is True and log["nonlinear"] is False
    assert isinstance(log["findings"], list) and log["findings"] == []
    assert set(log["channels"]) >= {"theta_p", "omega_p", "M_tb"}
    for ch in log["channels"].values():
        assert isinstance(ch["fit_percent"], float) and ch["fit_percent"] > 90.0
        assert isinstance(ch["noise_floor_percent"], float)
        assert isinstance(ch["independence"]["passed"], bool)
        assert ch["whiteness"]["decisive"] is False
    assert log["coulomb"]["unit"] == "N*m"
    png = tmp_path / f"{LOG.stem}_validation.png"
    assert png.is_file() and png.stat().st_size > 10_000
    assert doc["written"] == [str(png)]


def test_a_wrong_model_exits_3_with_its_findings(capsys, tmp_path):
    code, out, err = _run(capsys, LOG, "--params", _wrong_params(tmp_path))
    assert code == 3
    assert "NOT ADEQUATE" in out and "noise floor" in out
    assert err == ""


def test_bad_input_exits_2(capsys, tmp_path):
    code, _, err = _run(capsys, tmp_path / "none.mcap", "--params", TRUTH)
    assert code == 2 and "log not found" in err
    code, _, err = _run(capsys, LOG, "--params", TRUTH, "--system", "ffb")
    assert code == 2 and "contradicts" in err
    ffb = ROOT / "datasets" / "ffb_closed_loop_p23_ros2_lz4.mcap"
    code, _, err = _run(capsys, ffb, "--params", TRUTH)
    assert code == 2 and "system 'ffb'" in err
    with pytest.raises(SystemExit) as exc:
        main(["validate", str(LOG)])  # --params is required
    assert exc.value.code == 2


@pytest.mark.slow
def test_report_page_with_validate(tmp_path, capsys, coarse_report):
    out = tmp_path / "report.pdf"
    code = main(["report", "--params", str(TRUTH), "--no-hinf", "--samples", "0", "--validate",
                 str(LOG), "-o", str(out), "--json", "--date", "-"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert f"Validation - {LOG.name}" in doc["pages"]
    assert doc["pages"].index(f"Validation - {LOG.name}") == 2  # after the parameters
    (v,) = doc["validations"]
    assert v["adequate"] is True and set(v["channels"]) >= {"theta_p", "omega_p", "M_tb"}
    assert out.read_bytes().startswith(b"%PDF")
    code = main(["report", "--params", str(TRUTH), "--no-hinf", "--validate",
                 str(tmp_path / "none.mcap"), "-o", str(tmp_path / "r2.pdf")])
    assert code == 2 and "--validate: log not found" in capsys.readouterr().err


@pytest.mark.slow
def test_closed_loop_log_with_gains(capsys):
    ffb = ROOT / "datasets" / "ffb_closed_loop_p23_ros2_lz4.mcap"
    code, out, _ = _run(capsys, ffb, "--params", ffb.with_suffix(".truth.toml"),
                        "--closed-loop", "--gains", "ffb", "--json")
    assert code == 0
    (log,) = json.loads(out)["logs"]
    assert log["mode"] == "closed_loop" and log["excitation"] == "theta_p_ref"
    assert log["channels"]["theta_p"]["highpass_hz"] is None
