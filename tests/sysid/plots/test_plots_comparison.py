"""Fig. 3, 5, 8, 9 figure functions: what they return and that they draw the given data."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from sysid.errors import ParameterError
from sysid.plots import (
    Drawn,
    plot_closed_loop_targets,
    plot_cutoff_change,
    plot_cutoff_vs_arm_inertia,
    plot_step_responses,
    plot_tracking,
)
from sysid.plots.comparison import CUTOFF_CHANGE_LIMIT_PCT
from sysid.plots.style import CONTROLLER_STYLES, mag_db, phase_deg


def _render(drawn: Drawn) -> None:
    drawn.fig.canvas.draw()  # raises if anything cannot be drawn


def test_tracking_axes_labels_and_data(freq_hz, tracking):
    d = plot_tracking(freq_hz, tracking, title="EPAS")
    _render(d)
    assert isinstance(d.fig, Figure)
    assert d.axes.shape == (2, 1)
    mag, ph = d.axes[:, 0]
    assert mag.get_xscale() == "log" and ph.get_xscale() == "log"
    assert "[dB]" in mag.get_ylabel() and "[deg]" in ph.get_ylabel()
    assert ph.get_xlabel() == "frequency [Hz]"
    assert d.labels == [CONTROLLER_STYLES["classical"].label,
                        CONTROLLER_STYLES["torque_feedback"].label]
    # the curves are the responses given, not recomputed
    line_mag, line_ph = d.lines["classical"]
    np.testing.assert_allclose(line_mag.get_ydata(), mag_db(tracking["classical"]), rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(line_ph.get_ydata(), phase_deg(tracking["classical"]), atol=1e-12)
    assert line_mag.get_color() == CONTROLLER_STYLES["classical"].color


def test_tracking_with_measured_and_coherence(freq_hz, tracking):
    coh = np.linspace(0.5, 1.0, freq_hz.size)
    meas = {"classical": (freq_hz, tracking["classical"] * 1.01, coh)}
    d = plot_tracking(freq_hz, tracking, meas, show_coherence=True)
    assert d.axes.shape == (3, 1)
    assert "coherence" in d.axes[2, 0].get_ylabel()
    assert any("(measured)" in lab for lab in d.labels)
    assert any("(model)" in lab for lab in d.labels)
    art = d.lines["measured:classical"]
    assert len(art) == 3  # magnitude, phase, coherence
    np.testing.assert_allclose(art[2].get_ydata(), coh)
    # ringed dots above the same-coloured model line (test_plots_legibility has more)
    assert art[0].get_linestyle() == "None" and art[0].get_marker() == "o"
    assert art[0].get_zorder() > d.lines["classical"][0].get_zorder()


def test_tracking_accepts_frf_like(freq_hz, tracking):
    class FakeFRF:
        def __init__(self, f, h):
            self.freq_hz = f
            self.response = h.reshape(1, 1, -1)
            self.coherence = None

    d = plot_tracking(freq_hz, {}, {"hinf": FakeFRF(freq_hz, tracking["classical"])})
    assert list(d.lines) == ["measured:hinf"]
    with pytest.raises(ParameterError, match="SISO"):
        bad = FakeFRF(freq_hz, tracking["classical"])
        bad.response = np.zeros((2, 1, freq_hz.size))
        plot_tracking(freq_hz, {}, {"hinf": bad})


def test_tracking_rejects_grid_mismatch(freq_hz, tracking):
    with pytest.raises(ParameterError, match="frequency grid"):
        plot_tracking(freq_hz[:-1], tracking)


def test_tracking_draws_into_given_axes(freq_hz, tracking):
    fig = Figure()
    axes = fig.subplots(2, 1)
    d = plot_tracking(freq_hz, tracking, ax=axes)
    assert d.fig is fig and d.axes[0, 0] is axes[0]
    with pytest.raises(ParameterError, match="expected 2 axes"):
        plot_tracking(freq_hz, tracking, ax=axes[0])


def test_closed_loop_targets(freq_hz, closed):
    targets = {"omega_s": np.full(freq_hz.size, 10.0 + 0j), "e": np.ones(freq_hz.size),
               "M_tb": np.full(freq_hz.size, 100.0)}
    d = plot_closed_loop_targets(freq_hz, closed, targets, title="EPAS")
    _render(d)
    assert d.axes.shape == (1, 3)
    for a, unit in zip(d.axes[0], ["(rad/s)/rad", "rad/rad", "Nm/rad"], strict=True):
        assert unit in a.get_ylabel() and "dB" in a.get_ylabel()
        assert a.get_xlabel() == "frequency [Hz]" and a.get_xscale() == "log"
    assert "EPAS" in d.axes[0, 0].get_title()
    np.testing.assert_allclose(d.lines["omega_s:target"][0].get_ydata(), 20.0)
    np.testing.assert_allclose(d.lines["M_tb:classical"][0].get_ydata(),
                               mag_db(closed["classical"]["M_tb"]))
    assert CONTROLLER_STYLES["target"].label in d.labels
    assert len(d.lines) == 3 * 3


def test_closed_loop_targets_bad_input(freq_hz, closed):
    with pytest.raises(ParameterError, match="channels"):
        plot_closed_loop_targets(freq_hz, closed, channels=("omega_p",))
    with pytest.raises(ParameterError, match="no 'e' response"):
        plot_closed_loop_targets(freq_hz, {"classical": {"omega_s": closed["classical"][
            "omega_s"]}}, channels=("omega_s", "e"))


def test_cutoff_change(fig3):
    c_p, J = fig3
    d = plot_cutoff_change(c_p, J)
    _render(d)
    assert d.axes.shape == (1, 2)
    assert "[Nm/rad]" in d.axes[0, 0].get_xlabel()
    assert "kg m$^2$" in d.axes[0, 1].get_xlabel()
    assert all("[%]" in a.get_ylabel() for a in d.axes[0])
    assert set(d.lines) >= {"c_p:None:classical", "J_arm:None:classical",
                            "J_arm:None:torque_pi"}
    y = d.lines["J_arm:None:torque_pi"][0].get_ydata()
    given = J[J["controller"] == "torque_pi"]["cutoff_change_pct"].to_numpy()
    # points beyond the limit are off scale: marked on the axis edge, not joined
    far = np.abs(given) > CUTOFF_CHANGE_LIMIT_PCT
    np.testing.assert_allclose(y[~far], given[~far])
    assert np.isnan(y[far]).all() and (("J_arm:off_scale" in d.lines) == far.any())
    assert y[0] == 0.0


def test_cutoff_change_systems_and_empty(fig3):
    c_p, J = fig3
    both = pd.concat([J.assign(system="epas"), J.assign(system="ffb")])
    d = plot_cutoff_change(None, both)
    assert "no sweep given" in d.axes[0, 0].texts[0].get_text()
    assert d.lines["J_arm:epas:classical"][0].get_linestyle() == "-"
    assert d.lines["J_arm:ffb:classical"][0].get_linestyle() == "--"
    assert any(lab.startswith("FFB: ") for lab in d.labels)
    with pytest.raises(ParameterError, match="column 'c_p'"):
        plot_cutoff_change(J, None)


def test_cutoff_vs_arm_inertia_marks_instability(sweep_J):
    df = sweep_J.copy()
    df.loc[(df["controller"] == "torque_feedback") & (df["J_arm"] >= 0.057), "stable"] = False
    d = plot_cutoff_vs_arm_inertia(df, title="EPAS")
    _render(d)
    a = d.axes[0, 0]
    assert d.axes.shape == (1, 1)
    assert a.get_ylabel() == r"tracking cut-off $f_c$ [Hz]"
    assert "J_{arm}" in a.get_xlabel() and "kg m$^2$" in a.get_xlabel()
    y = d.lines["torque_feedback"][0].get_ydata()
    assert np.isnan(y[2:]).all() and np.isfinite(y[:2]).all()
    assert len(d.lines["torque_feedback"]) == 2  # the line and the instability cross
    assert "unstable from 0.057 kg m$^2$" in d.labels
    assert len(d.lines["classical"]) == 1


def test_step_responses(steps):
    d = plot_step_responses(steps, title="J_arm = 0.057")
    _render(d)
    a = d.axes[0, 0]
    assert a.get_xlabel() == "time [s]" and "[rad/rad]" in a.get_ylabel()
    line = d.lines["classical"][0]
    np.testing.assert_allclose(line.get_xdata(), steps["classical"].time_s)
    np.testing.assert_allclose(line.get_ydata(), steps["classical"].output)
    assert f"({steps['classical'].overshoot_pct:.0f} % overshoot)" in line.get_label()
    assert len(d.labels) == 2
