"""``sysid report``: the PDF from a parameter file, a controller file or logs; bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from sysid.cli import main
from sysid.controllers import ClassicalPosition
from sysid.controllers.controller_file import ControllerFile, write_controller
from sysid.controllers.statespace import StateSpaceController
from sysid.io.paramfile import ParameterFile, write_parameter_file
from sysid.system.presets import EPAS, EPAS_GAINS, FFB

DATASETS = Path(__file__).resolve().parents[3] / "datasets"


def _pdf_text(pdf: Path) -> str:
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) not installed")
    return subprocess.run(["pdftotext", "-layout", str(pdf), "-"], check=True,
                          capture_output=True, text=True).stdout


def _controller_file(tmp_path: Path) -> Path:
    r = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=40.0,
                                     reference_derivatives="filtered").realization()
    path = tmp_path / "controller.json"
    write_controller(path, ControllerFile(
        StateSpaceController(A=r.A, B=r.B, C=r.C, D=r.D0), gamma_design=2.5,
        gamma_achieved=2.4, order=2, order_full=4, weights="paper", reduction_error=0.04,
        reduction_error_hz=9.8))
    return path


@pytest.mark.slow
def test_cli_params_and_controller(tmp_path, capsys, coarse_report):
    pf = tmp_path / "p.toml"
    write_parameter_file(pf, ParameterFile("epas", EPAS, stderr={"J_s": 1e-3}))
    ctrl = _controller_file(tmp_path)
    out = tmp_path / "out" / "report.pdf"
    rc = main(["report", "--params", str(pf), "--controller", str(ctrl), "-o", str(out),
               "--date", "2026-01-01", "--json", "--samples", "30",
               "--robust-controller", str(ctrl)])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["system"] == "epas" and summary["hinf"]["gamma_achieved"] == 2.4
    assert summary["hinf"]["reduction_error"] == 0.04
    assert summary["date"] == "2026-01-01" and len(summary["pages"]) == 10
    assert summary["pages"][-1].startswith("Robustness over the fitted uncertainty")
    sampled = summary["sampled"]
    assert sampled["samples"] == 30
    assert {r["controller"] for r in sampled["summary"]} >= {"classical", "hinf",
                                                              "hinf_robust"}
    assert summary["sources"] == [str(pf), str(ctrl), str(ctrl)]
    assert out.read_bytes().startswith(b"%PDF")
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]
    assert "0.04 at 9.8 Hz" in _pdf_text(out)


def test_cli_bad_input(tmp_path, capsys):
    assert main(["report", "-o", str(tmp_path / "x.pdf")]) == 2
    assert "give LOG files" in capsys.readouterr().err
    pf = tmp_path / "p.toml"
    write_parameter_file(pf, ParameterFile("ffb", FFB))
    assert main(["report", "--params", str(pf), "--system", "epas", "-o",
                 str(tmp_path / "x.pdf")]) == 2
    assert "disagrees" in capsys.readouterr().err
    assert main(["report", "--params", str(tmp_path / "missing.toml"), "-o",
                 str(tmp_path / "x.pdf")]) == 2
    assert not (tmp_path / "x.pdf").exists()


def test_cli_bad_controller_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "k.json"
    bad.write_text('{"inputs": ["theta_p_ref", "theta_p", "omega_p", "M_tb"],\n'
                   + '"continuous": {"A": [[0.0]],\n' * 500)
    assert main(["report", "--system", "epas", "--controller", str(bad), "-o",
                 str(tmp_path / "x.pdf")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a JSON controller file" in err and len(err) < 300
    assert not (tmp_path / "x.pdf").exists()


@pytest.mark.slow
def test_cli_from_a_closed_loop_log(tmp_path, capsys, coarse_report):
    """`sysid report LOG`: load, FRF, indirect fit, H∞, measured tracking in Fig. 8."""
    log = DATASETS / "ffb_closed_loop_p23_bundled_zstd.mcap"
    assert log.is_file(), f"{log} is shipped in datasets/"
    out = tmp_path / "r.pdf"
    assert main(["report", str(log), "-o", str(out), "--no-hinf", "--json",
                 "--samples", "50"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["system"] == "ffb" and summary["sources"] == [str(log)]
    assert any(n.startswith("Fig. 8 measured 'classical'") for n in summary["notes"])
    assert len(summary["pages"]) == 11 and summary["pages"][2].startswith("Fig. 2")
    # the fit's covariance: the controllers on plants drawn from it
    assert summary["pages"][-1].startswith("Robustness over the fitted uncertainty")
    assert summary["sampled"]["samples"] == 50
    # the fitted parameters, not the presets, are in the report
    assert summary["parameters"] != FFB.as_dict()
    text = _pdf_text(out)
    assert "measured" in text and log.name in text
