"""Legibility of the figures: legends off the data, measured dots visible, units on the
magnitude axes, unstable and off-scale points of Fig. 3 marked."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import sysid.identification as fitmod
from sysid.plots.comparison import CUTOFF_CHANGE_LIMIT_PCT, plot_cutoff_change, plot_tracking
from sysid.plots.fit import channel_unit, magnitude_label, plot_fit
from sysid.plots.style import legend_overlap
from sysid.system.model import SteeringModel
from sysid.system.presets import FFB

CHANNELS = ("G23", "G33", "G43")


def _points_inside(box, ax) -> int:
    """Second implementation of the overlap test: data points of every line (display
    coordinates, densified along each segment) that fall inside ``box``."""
    n = 0
    for line in ax.lines:
        if line.get_transform() != ax.transData:
            continue
        xy = line.get_transform().transform(np.column_stack(
            [line.get_xdata(), line.get_ydata()]).astype(float))
        xy = xy[np.isfinite(xy).all(axis=1)]
        if line.get_linestyle() not in ("None", "none", ""):
            t = np.linspace(0.0, 1.0, 20)[:, None, None]
            xy = (xy[:-1][None] * (1 - t) + xy[1:][None] * t).reshape(-1, 2)
        inside = ((xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1) & (xy[:, 1] >= box.y0)
                  & (xy[:, 1] <= box.y1))
        n += int(inside.sum())
    return n


def _assert_legends_clear(fig):
    fig.draw_without_rendering()
    legends = list(fig.legends) + [a.get_legend() for a in fig.axes if a.get_legend()]
    assert legends
    for leg in legends:
        box = leg.get_window_extent()
        for ax in fig.axes:
            if ax.bbox.overlaps(box):
                assert _points_inside(box, ax) == 0, ax.get_title()
                assert legend_overlap(box, ax) == 0, ax.get_title()


@pytest.fixture(scope="module")
def ffb_two_logs():
    """An FFb fit of two logs: G23 with its antiresonance inside the band (Fig. 2)."""
    rng = np.random.default_rng(5)
    f = np.linspace(0.7, 14.0, 260)
    H = SteeringModel(FFB).frequency_response(f, CHANNELS)
    data = []
    for k in range(2):
        Hk = H * (1 + 0.01 * rng.standard_normal(H.shape))
        coh = {ch: np.full(f.size, 0.99) for ch in CHANNELS}
        data.append(fitmod.FitData.from_arrays(f, dict(zip(CHANNELS, Hk, strict=True)),
                                               coherence=coh, source=f"ffb_log_{k}.mcap"))
    return fitmod.fit(data, model=FFB, channels=CHANNELS, n_random=0, system="ffb")


@pytest.mark.parametrize("fixed_layout", [False, True])
def test_fit_legend_covers_no_data(ffb_two_logs, fixed_layout):
    d = plot_fit(ffb_two_logs)
    if fixed_layout:  # as `sysid fit` saves its PNGs
        d.fig.set_layout_engine(None)
        d.fig.subplots_adjust(left=0.07, right=0.99, bottom=0.08, top=0.9, wspace=0.32,
                              hspace=0.12)
    _assert_legends_clear(d.fig)
    labels = [t.get_text() for t in d.fig.legends[0].get_texts()]
    assert any("ffb_log_0" in t for t in labels) and any("model" in t for t in labels)


def test_fit_measured_dots_stay_visible(ffb_two_logs):
    d = plot_fit(ffb_two_logs)
    meas = d.lines["measured:G23"][0]
    model = d.lines["model:G23"][0]
    colours = {ln.get_color() for ln in d.lines["measured:G23"][::2]}
    assert model.get_color() not in colours and len(colours) == 2
    assert model.get_linewidth() < meas.get_markersize()  # dots stick out of the line


@pytest.mark.parametrize(("channel", "unit"), [
    ("G23", "rad/(N·m)"), ("G33", "(rad/s)/(N·m)"), ("G43", "N·m/(N·m)"),
    ("theta_p/theta_p_ref", "rad/rad"), ("M_tb/theta_p_ref", "N·m/rad"),
    ("omega_p/theta_p_ref", "(rad/s)/rad")])
def test_magnitude_labels_name_the_unit(channel, unit):
    assert channel_unit(channel) == unit
    assert magnitude_label(channel).endswith(f"[dB re 1 {unit}]")


def test_tracking_measured_dots_above_the_model(tracking, freq_hz):
    f = np.linspace(0.2, 12.0, 200)
    meas = {"classical": (f, np.interp(f, freq_hz, tracking["classical"]))}
    d = plot_tracking(freq_hz, tracking, meas)
    model = d.lines["classical"][0]
    dots = d.lines["measured:classical"][0]
    assert dots.get_zorder() > max(ln.get_zorder() for k, v in d.lines.items()
                                   if not k.startswith("measured") for ln in v)
    assert dots.get_marker() == "o" and dots.get_markeredgecolor() == "k"
    assert dots.get_markerfacecolor() == model.get_color()
    _assert_legends_clear(d.fig)


def _fig3_frames():
    J = np.round(np.linspace(0.0, 0.1, 11), 3)
    cls = pd.DataFrame({"controller": "classical", "J_arm": J, "stable": True,
                        "cutoff_change_pct": -300.0 * J})
    tpi_y = np.array([0.0, 17.0, 709.0, 700.0, 690.0] + [np.nan] * 6)
    tpi = pd.DataFrame({"controller": "torque_pi", "J_arm": J,
                        "stable": np.arange(J.size) < 5, "cutoff_change_pct": tpi_y})
    c_p = pd.DataFrame({"controller": "classical", "c_p": [0.0, 50.0], "stable": True,
                        "cutoff_change_pct": [0.0, 8.0]})
    return c_p, pd.concat([cls, tpi], ignore_index=True)


def test_fig3_marks_unstable_and_off_scale_points():
    c_p, J = _fig3_frames()
    d = plot_cutoff_change(c_p, J)
    a = d.axes[0, 1]
    lo, hi = a.get_ylim()
    assert hi < CUTOFF_CHANGE_LIMIT_PCT and lo < -30.0  # the classical curve fills the axis
    line = d.lines["J_arm:None:torque_pi"][0]
    assert np.nanmax(line.get_ydata()) == pytest.approx(17.0)  # nothing drawn off scale
    labels = d.labels
    assert any("torque PI: unstable from 0.05" in t for t in labels), labels
    assert any(t.startswith("off scale, up to +709 %") for t in labels), labels
    unstable = d.lines["J_arm:None:torque_pi"][2]
    assert unstable.get_offsets()[0][0] == pytest.approx(0.05)
    _assert_legends_clear(d.fig)
