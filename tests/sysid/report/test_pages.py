"""The report's pages (sysid.plots.report_pages): deterministic, readable PDF."""

from __future__ import annotations

import math
import re

from sysid import report
from sysid.controllers.controller_file import load_controller
from sysid.io.paramfile import ParameterFile
from sysid.plots import report_pages
from sysid.system.presets import EPAS


def test_render_is_deterministic_and_readable(epas_data, pdf_text):
    pdf1, titles = report_pages.report_pdf_bytes(epas_data)
    pdf2, _ = report_pages.report_pdf_bytes(epas_data)
    assert pdf1 == pdf2
    assert pdf1.startswith(b"%PDF")
    assert b"CreationDate" not in pdf1
    assert len(re.findall(rb"/Type /Page\b", pdf1)) == len(titles) == 9
    assert titles[0].startswith("Steering identification")
    text = pdf_text(pdf1)
    for needle in ("EPAS", "0.035", "0.0007", "Table I", "0.541", "Fig. 3", "Fig. 5",
                   "Fig. 6", "Fig. 8", "Fig. 9", "a.mcap", "frequency [Hz]"):
        assert needle in text, needle


def test_pages_are_figures(epas_data):
    figs = [page(epas_data) for page in report_pages.PAGES]
    assert figs[2] == []  # no fit: no Fig. 2 page
    assert [f.texts[0].get_text()[:6] for f in figs if f != []][4:] == [
        "Fig. 5", "Fig. 6", "Fig. 8", "Fig. 9", "Cut-of"]


def test_write_report_pdf_is_atomic(epas_data, tmp_path):
    out = tmp_path / "out" / "r.pdf"
    titles = report_pages.write_report_pdf(epas_data, out)
    assert out.read_bytes().startswith(b"%PDF") and len(titles) == 9
    assert not [p for p in out.parent.iterdir() if p.name != "r.pdf"]


def test_report_with_a_controller_file(controller_file, fast_options, pdf_text, tmp_path):
    path, _ = controller_file
    d = report.compute_report(ParameterFile("epas", EPAS), hinf=load_controller(path),
                              options=fast_options)
    pdf, _ = report_pages.report_pdf_bytes(d)
    text = pdf_text(pdf)
    assert "2.4" in text and "controller.json" in text and str(tmp_path) not in text
    assert "0.04 at 9.8 Hz" in text
    assert not math.isnan(d.locus.stable_up_to)
