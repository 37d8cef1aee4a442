"""The PDF report: computed content, deterministic output, the H∞ file, the CLI verb."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from sysid import analysis, report, theory  # noqa: E402
from sysid.cli import main  # noqa: E402
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback  # noqa: E402
from sysid.io.paramfile import ParameterFile, write_parameter_file  # noqa: E402
from sysid.system.model import SteeringModel  # noqa: E402
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS  # noqa: E402

FAST = report.ReportOptions(J_arm=(0.0, 0.057, 0.1), table_J_arm=(0.0, 0.057), date="test",
                            c_p=(0.0, 50.0), fig3_J_arm=(0.0, 0.1),
                            locus_J_arm=(0.0, 0.01, 0.1, 1.0, math.inf))


@pytest.fixture(scope="module")
def epas_data():
    pf = ParameterFile("epas", EPAS.replace(J_s=0.035), stderr={"J_s": 0.0007},
                       fit={"rmse": {"G33": 0.456, "G43": 0.541}, "nrmse": {"G33": 0.05},
                            "band_hz": [0.1, 20.0]})
    return report.compute_report(pf, options=FAST, sources=["a.mcap"])


def _pdf_text(pdf: bytes, tmp_path) -> str:
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) not installed")
    p = tmp_path / "r.pdf"
    p.write_bytes(pdf)
    return subprocess.run(["pdftotext", "-layout", str(p), "-"], check=True,
                          capture_output=True, text=True).stdout


def test_choose_negative_alpha1p_follows_proposition_3_1():
    c = report.choose_negative_alpha1p(FFB, FFB_GAINS)
    # Proposition 3.1's interval and eq. (6)'s bound
    assert -1.0 / FFB.i_mot < c.value < 0.0
    assert c.value > theory.static_feedback_bounds(FFB, {**FFB_GAINS, "alpha1p": c.value}
                                                   ).alpha1p_min
    assert c.delta0 == pytest.approx(1.0 / (1.0 + c.value * FFB.i_mot), rel=1e-12)
    # the rule: phase margin within 10 % of classical, and the next candidate breaks it
    pm0 = analysis.margins(SteeringModel(FFB), ClassicalPosition.from_gains(FFB_GAINS))
    pm = analysis.margins(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=c.value)).phase_margin_deg
    assert pm >= 0.9 * pm0.phase_margin_deg
    nxt = c.value - 0.05 / FFB.i_mot
    pm_next = analysis.margins(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=nxt)).phase_margin_deg
    assert pm_next < 0.9 * pm0.phase_margin_deg
    # and it improves tracking (Proposition 3.1), marginally
    fc0 = analysis.controller_metrics(SteeringModel(FFB), ClassicalPosition.from_gains(
        FFB_GAINS)).cutoff_hz
    fc1 = analysis.controller_metrics(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=c.value)).cutoff_hz
    assert 1.0 < fc1 / fc0 < 1.2
    assert "Proposition 3.1" in c.sentence("ffb")


def test_report_controllers_use_table_ii_for_epas():
    ctrls, choice = report.report_controllers("epas", EPAS)
    assert choice.source == "Table II" and choice.value == EPAS_GAINS["alpha1p"]
    assert list(ctrls) == ["classical", "torque_feedback", "torque_feedback_pos"]
    assert ctrls["torque_feedback_pos"].alpha1p == report.EPAS_POSITIVE_ALPHA1P
    ctrls, choice = report.report_controllers("ffb", FFB, alpha1p_negative=-0.1)
    assert choice.source == "given" and ctrls["torque_feedback"].alpha1p == -0.1
    assert ctrls["torque_feedback_pos"].alpha1p == FFB_GAINS["alpha1p"]
    with pytest.raises(Exception, match="expected < 0"):
        report.report_controllers("ffb", FFB, alpha1p_negative=0.1)


def test_compute_report_content(epas_data):
    d = epas_data
    assert d.params.J_s == 0.035
    ctrl = d.controllers["classical"]
    m = SteeringModel(d.params)
    np.testing.assert_allclose(d.tracking["classical"],
                               analysis.tracking_response(m, ctrl, d.freq_hz), rtol=1e-12)
    assert set(d.closed_loop["torque_feedback"]) == {"omega_s", "e", "M_tb"}
    # targets = inverse Table IV weights (no H∞ design given)
    from sysid.controllers.weights import paper_weights

    w = paper_weights("epas")
    np.testing.assert_allclose(d.targets["e"], 1.0 / w.response("W_z1", d.freq_hz))
    assert d.locus.controller == "classical" and d.locus.poles.shape[0] == d.locus.J_arm.size
    assert {r["J_arm"] for r in d.cutoff_table} == {0.0, 0.057}
    assert set(d.steps) == {0.0, 0.057}
    assert any("No H-infinity" in n for n in d.notes)
    s = d.summary()
    json.dumps(s, allow_nan=True)
    assert s["alpha1p_negative"]["value"] == EPAS_GAINS["alpha1p"]


def test_render_is_deterministic_and_readable(epas_data, tmp_path):
    pdf1, titles = report.render_report_bytes(epas_data)
    pdf2, _ = report.render_report_bytes(epas_data)
    assert pdf1 == pdf2
    assert pdf1.startswith(b"%PDF")
    assert b"CreationDate" not in pdf1
    assert len(re.findall(rb"/Type /Page\b", pdf1)) == len(titles) == 9
    assert titles[0].startswith("Steering identification")
    text = _pdf_text(pdf1, tmp_path)
    for needle in ("EPAS", "0.035", "0.0007", "Table I", "0.541", "Fig. 3", "Fig. 5",
                   "Fig. 6", "Fig. 8", "Fig. 9", "a.mcap", "frequency [Hz]"):
        assert needle in text, needle


def _proper_controller_file(tmp_path):
    c = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=40.0,
                                     reference_derivatives="filtered")
    r = c.realization()
    doc = {"inputs": ["theta_p_ref", "theta_p", "omega_p", "M_tb"], "outputs": ["M_mot"],
           "continuous": {"A": r.A.tolist(), "B": r.B.tolist(), "C": r.C.tolist(),
                          "D": r.D0.tolist()},
           "gamma_design": 2.5, "gamma_achieved": 2.4, "order": 2, "order_full": 4,
           "weights": "paper", "reduction_error": 0.04, "reduction_error_hz": 9.8}
    path = tmp_path / "controller.json"
    path.write_text(json.dumps(doc))
    return path, c


def test_hinf_from_file_and_report_with_it(tmp_path):
    path, c = _proper_controller_file(tmp_path)
    h = report.hinf_from_file(path, "epas")
    assert (h.gamma_design, h.gamma_achieved, h.order, h.order_full) == (2.5, 2.4, 2, 4)
    assert h.weights is not None and h.weights.name == "paper"
    m = SteeringModel(EPAS)
    f = np.array([0.5, 5.0])
    np.testing.assert_allclose(analysis.tracking_response(m, h.controller, f),
                               analysis.tracking_response(m, c, f), rtol=1e-10)
    d = report.compute_report(ParameterFile("epas", EPAS), hinf=h, options=FAST)
    assert "hinf" in d.controllers and d.locus.controller == "hinf"
    assert np.isinf(d.locus.J_arm[-1])  # proper controller: the limit J_arm -> inf is in
    pdf, _ = report.render_report_bytes(d)
    text = _pdf_text(pdf, tmp_path)
    assert "2.4" in text and "controller.json" in text and str(tmp_path) not in text
    assert "0.04 at 9.8 Hz" in text
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"inputs": ["x"]}))
    with pytest.raises(Exception, match="sysid synth controller file"):
        report.hinf_from_file(bad)


def test_cli_params_and_controller(tmp_path, capsys):
    pf = tmp_path / "p.toml"
    write_parameter_file(pf, ParameterFile("epas", EPAS, stderr={"J_s": 1e-3}))
    ctrl, _ = _proper_controller_file(tmp_path)
    out = tmp_path / "out" / "report.pdf"
    rc = main(["report", "--params", str(pf), "--controller", str(ctrl), "-o", str(out),
               "--date", "2026-01-01", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["system"] == "epas" and summary["hinf"]["gamma_achieved"] == 2.4
    assert summary["date"] == "2026-01-01" and len(summary["pages"]) == 9
    assert out.read_bytes().startswith(b"%PDF")
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]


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


def test_input_date_is_from_the_inputs(tmp_path, monkeypatch):
    f = tmp_path / "a.toml"
    f.write_text("x")
    import os

    os.utime(f, (0, 86400 * 365))
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    assert report._input_date([str(f)]) == "1971-01-01 00:00 UTC"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    assert report._input_date([str(f)]) == "1970-01-01 00:00 UTC"
    assert math.isnan(report._float("x"))


@pytest.mark.slow
def test_cli_from_a_closed_loop_log(tmp_path, capsys):
    """`sysid report LOG`: load, FRF, indirect fit, H∞, measured tracking in Fig. 8."""
    from pathlib import Path

    log = Path(__file__).resolve().parents[3] / "datasets" / "ffb_closed_loop_p23_bundled_zstd.mcap"
    assert log.is_file(), f"{log} is shipped in datasets/"
    out = tmp_path / "r.pdf"
    assert main(["report", str(log), "-o", str(out), "--no-hinf", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["system"] == "ffb" and summary["sources"] == [str(log)]
    assert any(n.startswith("Fig. 8 measured 'classical'") for n in summary["notes"])
    assert len(summary["pages"]) == 10 and summary["pages"][2].startswith("Fig. 2")
    # the fitted parameters, not the presets, are in the report
    assert summary["parameters"] != FFB.as_dict()
    text = _pdf_text(out.read_bytes(), tmp_path)
    assert "measured" in text and log.name in text
