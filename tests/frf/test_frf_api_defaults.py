"""frf's Python API defaults: names from pandas, the default nperseg, a plottable FRD."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.signal

import frf
from frf.grid import DEFAULT_NPERSEG_DIVISOR, DEFAULT_NPERSEG_MIN, default_nperseg

FS = 100.0


@pytest.fixture
def signals() -> tuple[np.ndarray, np.ndarray]:
    u = np.random.default_rng(3).standard_normal(6000)
    y = np.column_stack([scipy.signal.lfilter([0.5, 0.5], [1.0], u),
                         scipy.signal.lfilter([1.0], [1.0, -0.5], u)])
    return u, y


# -- names from pandas -----------------------------------------------------------------------
def test_names_come_from_a_series_and_dataframe_columns(signals):
    u, y = signals
    h = frf.estimate(pd.Series(u, name="M_mot"), pd.DataFrame({"w": y[:, 0]}), FS)
    assert h.input_names == ("M_mot",) and h.output_names == ("w",)
    h2 = frf.estimate(pd.Series(u, name="M_mot"),
                      pd.DataFrame(y, columns=["theta_p", "omega_p"]), FS)
    assert h2.output_names == ("theta_p", "omega_p")
    np.testing.assert_array_equal(h2.response, frf.estimate(u, y, FS).response)


def test_a_named_series_as_output_and_explicit_names_win(signals):
    u, y = signals
    h = frf.estimate(pd.Series(u, name="M_mot"), pd.Series(y[:, 0], name="M_tb"), FS)
    assert h.output_names == ("M_tb",)
    h = frf.estimate(pd.Series(u, name="M_mot"), pd.DataFrame({"w": y[:, 0]}), FS,
                     input_name="torque", output_names=["speed"])
    assert (h.input_names, h.output_names) == (("torque",), ("speed",))


def test_arrays_and_unnamed_series_keep_the_generic_names(signals):
    u, y = signals
    assert frf.estimate(u, y[:, 0], FS).input_names == ("u",)
    h = frf.estimate(pd.Series(u), pd.Series(y[:, 0]), FS)
    assert (h.input_names, h.output_names) == (("u",), ("y",))


# -- the default segment ---------------------------------------------------------------------
@pytest.mark.parametrize("n, expected", [(60_000, 8192), (6000, 1024), (4096, 512),
                                         (2048, 256), (1000, 256), (100, 100)])
def test_default_nperseg_by_hand(n, expected):
    """The power of two nearest n/8 in log, at least 256, at most the record."""
    assert DEFAULT_NPERSEG_DIVISOR == 8 and DEFAULT_NPERSEG_MIN == 256
    assert default_nperseg(n) == expected


def test_estimate_without_nperseg_uses_the_default(signals):
    u, y = signals
    h = frf.estimate(u, y, FS)
    assert h.settings["nperseg"] == default_nperseg(u.size) == 1024
    assert h.n_averages == (u.size - 1024) // 512 + 1
    explicit = frf.estimate(u, y, FS, nperseg=1024)
    np.testing.assert_array_equal(h.response, explicit.response)
    # the same spectra as scipy at that segment
    f, g_uy = scipy.signal.csd(u, y[:, 1], FS, nperseg=1024)
    _, g_uu = scipy.signal.welch(u, FS, nperseg=1024)
    np.testing.assert_allclose(h.response[1, 0, 1:], (g_uy / g_uu)[1:], rtol=1e-10)
    assert frf.estimate(u, y, FS, estimator="sweep").settings["nperseg"] == 1024
    assert frf.cross_spectra(u, y, FS).settings["nperseg"] == 1024


def test_default_nperseg_on_a_short_record_is_the_record():
    u = np.random.default_rng(0).standard_normal(100)
    h = frf.estimate(u, 2.0 * u, FS)
    assert h.settings["nperseg"] == 100 and h.n_averages == 1


# -- python-control --------------------------------------------------------------------------
def test_to_control_is_named_and_equal_to_the_frf(signals):
    u, y = signals
    h = frf.estimate(pd.Series(u, name="M_mot"),
                     pd.DataFrame(y, columns=["theta_p", "omega_p"]), FS).select(0.5, 40.0)
    sys = h.to_control()
    assert sys.name == "theta_p,omega_p/M_mot"
    assert sys.input_labels == ["M_mot"] and sys.output_labels == ["theta_p", "omega_p"]
    np.testing.assert_array_equal(sys.omega, h.omega_rad_s)
    np.testing.assert_array_equal(sys.frdata, h.response)
    assert h.to_control(name="G").name == "G"
    back = frf.FRF.from_control(sys)
    np.testing.assert_allclose(back.freq_hz, h.freq_hz, rtol=1e-15)
    np.testing.assert_array_equal(back.response, h.response)


def test_control_bode_plot_draws_the_frd(signals):
    """python-control 0.10.2 titled a figure with the FRD's name and failed without one."""
    control = pytest.importorskip("control")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u, y = signals
    h = frf.estimate(u, y[:, 0], FS).select(0.5, 40.0)
    try:
        cplt = control.bode_plot(h.to_control())
        lines = cplt.lines.ravel()[0]
        np.testing.assert_allclose(lines[0].get_xdata(), h.omega_rad_s, rtol=1e-12)
        np.testing.assert_allclose(lines[0].get_ydata(), np.abs(h.response[0, 0]), rtol=1e-12)
        assert "y/u" in cplt.figure.get_suptitle()
    finally:
        plt.close("all")
