"""The report's tables and notes agree and fit: every α1′ listed, ∞ for a loop stable over
the whole J_arm range, notes wrapped in full."""

from __future__ import annotations

import math
import re

import matplotlib
import pytest

from sysid.plots import report_pages
from sysid.plots.pages import REPORT_RC
from sysid.plots.tables import plot_notes


def test_every_alpha1p_of_the_margins_table_is_in_the_gains_table(epas_data):
    rows = report_pages.gain_rows(epas_data)
    gain_values = {float(r[1]) for r in rows if r[0].startswith("α1′")}
    for key, label in epas_data.labels.items():
        m = re.search(r"= ([+-]?[0-9.]+)", label)
        if key.startswith("torque_feedback") and m:
            assert float(m.group(1)) in gain_values, (label, gain_values)
    pos = [r for r in rows if r[0] == "α1′ > 0"]
    assert pos and pos[0][1] == "+0.175" and "section IV-B" in pos[0][3]
    assert [r for r in rows if r[0] == "α1′ < 0"][0][1] == "-0.0175"


@pytest.mark.parametrize("value", [math.inf, None])
def test_stable_up_to_infinity_reads_the_same_everywhere(value):
    assert report_pages.stable_up_to_text(value).startswith("∞: stable over the whole")
    assert "whole" in report_pages.stable_up_to_text(value, sentence=False)
    assert report_pages.stable_up_to_text(0.28) == "0.28 kg·m²"
    assert "unstable" in report_pages.stable_up_to_text(math.nan)


def test_controller_page_shows_infinity_not_a_dash(controller_file, fast_options):
    from sysid import report
    from sysid.controllers.controller_file import load_controller
    from sysid.io.paramfile import ParameterFile
    from sysid.system.presets import EPAS

    data = report.compute_report(ParameterFile("epas", EPAS), options=fast_options,
                                 hinf=load_controller(controller_file[0]))
    assert data.locus_controller == "hinf"
    with matplotlib.rc_context(dict(REPORT_RC)):
        fig = report_pages.controller_page(data)
    cells = {}
    for table in fig.findobj(matplotlib.table.Table):
        celld = table.get_celld()
        for (r, c), cell in celld.items():
            if c == 0 and (r, 1) in celld:
                cells[cell.get_text().get_text()] = celld[(r, 1)].get_text().get_text()
    up = cells["stable over J_arm up to"].replace("\n", " ")
    assert up == report_pages.stable_up_to_text(data.locus.stable_up_to)
    assert up != "–" and ("∞" in up or "kg·m²" in up or "unstable" in up)
    assert cells["α1′ > 0"] == "+0.175"
    # the margins table: a balanced disk's gain interval as ±dB, the sampled loop's α and
    # disk phase margin where the controller has a discrete form ("hinf" here), – else
    rows = dict(zip(data.margins, report_pages.margin_rows(data), strict=True))
    assert rows["hinf"][4] == f"±{data.margins['hinf'].disk_gain_margin_high_db:.3g}"
    assert rows["hinf"][6].startswith(f"{data.sampled_margins['hinf'].disk_margin:.3g}, ")
    assert rows["classical"][6] == "–"


def test_notes_are_wrapped_in_full_and_fit_the_axes():
    long = ("FFB static torque feedback: alpha1' = -0.05; not given in the paper; chosen by "
            "Proposition 3.1 as the most negative value on a grid of fractions of -1/i_mot "
            "inside (-0.3333, 0) and above eq. (6)'s bound -0.3334 that keeps the nominal "
            "phase margin within 10 % of the classical one and the loop stable at J_arm = 0 "
            "and 0.057 kg m^2; nominal phase margin 54.7 deg against 60.4 deg classical.")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.69, 8.27))
    ax = fig.add_subplot(2, 1, 2)
    d = plot_notes([long, "short"], ax=ax)
    texts = d.lines["notes"]
    assert texts[0].get_text().split() == long.split()  # nothing cut, no "…"
    fig.draw_without_rendering()
    box = ax.get_window_extent()
    for t in texts:
        e = t.get_window_extent()
        assert box.x0 - 1 <= e.x0 and e.x1 <= box.x1 + 1
    assert texts[1].get_window_extent().y1 < texts[0].get_window_extent().y0  # no overlap
