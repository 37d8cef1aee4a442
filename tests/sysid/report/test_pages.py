"""The report's pages (sysid.plots.report_pages): deterministic, readable PDF."""

from __future__ import annotations

import math
import re

import pytest

from sysid import report
from sysid.controllers.controller_file import load_controller
from sysid.io.paramfile import ParameterFile
from sysid.plots import report_pages
from sysid.system.presets import EPAS


@pytest.mark.slow
def test_render_is_deterministic_and_readable(epas_data, pdf_text):
    pdf1, titles = report_pages.report_pdf_bytes(epas_data)
    pdf2, _ = report_pages.report_pdf_bytes(epas_data)
    assert pdf1 == pdf2
    assert pdf1.startswith(b"%PDF")
    assert b"CreationDate" not in pdf1
    assert len(re.findall(rb"/Type /Page\b", pdf1)) == len(titles) == 10
    assert titles[0].startswith("Steering identification")
    text = pdf_text(pdf1)
    for needle in ("EPAS", "0.035", "0.0007", "Table I", "0.541", "Fig. 3", "Fig. 5",
                   "Fig. 6", "Fig. 8", "Fig. 9", "a.mcap", "frequency [Hz]"):
        assert needle in text, needle


def test_pages_are_figures(epas_data):
    figs = [page(epas_data) for page in report_pages.PAGES]
    assert figs[2] == []  # no fit: no Fig. 2 page
    assert len(figs[-1]) == 1  # [stderr] in the file: one robustness page
    flat = [f for page in figs for f in (page if isinstance(page, list) else [page])]
    assert [f.texts[0].get_text()[:6] for f in flat][4:] == [
        "Fig. 5", "Fig. 6", "Fig. 8", "Fig. 9", "Cut-of", "Robust"]


@pytest.mark.slow
def test_write_report_pdf_is_atomic(epas_data, tmp_path):
    out = tmp_path / "out" / "r.pdf"
    titles = report_pages.write_report_pdf(epas_data, out)
    assert out.read_bytes().startswith(b"%PDF") and len(titles) == 10
    assert not [p for p in out.parent.iterdir() if p.name != "r.pdf"]


@pytest.mark.slow
def test_report_with_a_controller_file(controller_file, fast_options, pdf_text, tmp_path):
    path, _ = controller_file
    d = report.compute_report(ParameterFile("epas", EPAS), hinf=load_controller(path),
                              options=fast_options)
    pdf, _ = report_pages.report_pdf_bytes(d)
    text = pdf_text(pdf)
    assert "2.4" in text and "controller.json" in text and str(tmp_path) not in text
    assert "0.04 at 9.8 Hz" in text
    assert not math.isnan(d.locus.stable_up_to)


def _texts(fig) -> str:
    from matplotlib.text import Text

    return "\n".join(t.get_text() for t in fig.findobj(Text))


def _steering_fit():
    import numpy as np

    from sysid.identification import FitData, SteeringGreyBox, fit

    f = np.logspace(-0.5, 1.3, 60)
    gb = SteeringGreyBox.create(EPAS)
    H = gb.frequency_response(EPAS.as_dict(), f, ("G33", "G43"))
    data = FitData.from_arrays(f, {"G33": H[0], "G43": H[1]}, excited_band_hz=(0.3, 20.0))
    return fit(data, model=gb, channels=("G33", "G43"), n_random=0, system="epas")


def test_pages_show_the_fit_verdict(epas_data):
    import dataclasses

    res = _steering_fit()
    assert res.ok
    bad = dataclasses.replace(res, nrmse={"G33": 0.5, "G43": 0.01})
    ok_content = dataclasses.replace(epas_data, parameter_file=res.to_parameter_file(), fit=res)
    bad_content = dataclasses.replace(epas_data, parameter_file=bad.to_parameter_file(), fit=bad)
    text = _texts(report_pages.parameter_page(ok_content))
    assert "fit checks: passed" in text and "NOT A RESULT" not in text
    text = _texts(report_pages.parameter_page(bad_content))
    assert "NOT A RESULT: the fit failed its checks" in text and "G33: NRMSE 0.5" in text
    (page,) = report_pages.fit_pages(ok_content)
    assert "NOT A RESULT" not in _texts(page) and "confidence band" in _texts(page)
    (page,) = report_pages.fit_pages(bad_content)
    assert "NOT A RESULT" in page.texts[0].get_text()
    assert "G33: NRMSE 0.5 exceeds 0.2" in _texts(page)


def test_compute_report_notes_a_failed_fit(fast_options):
    pf = ParameterFile("epas", EPAS, fit={"ok": False, "reasons": ["G23: NRMSE 0.999 exceeds "
                                                                   "0.2"]})
    d = report.compute_report(pf, options=fast_options)
    assert d.notes[0] == ("NOT A RESULT: the fit behind these parameters failed its checks "
                          "(G23: NRMSE 0.999 exceeds 0.2).")
    s = d.summary()
    assert s["fit_ok"] is False and s["fit_reasons"] == ["G23: NRMSE 0.999 exceeds 0.2"]
    assert report.fit_verdict(ParameterFile("epas", EPAS, fit={"ok": True})) is None
