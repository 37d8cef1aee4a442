"""frf.sweep_band: start/stop frequency of recorded sine sweeps."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import ConstantInputError, FRFError, NonFiniteError

FS = 1000.0


@pytest.mark.parametrize(
    "f0, f1, method",
    [(0.05, 20.0, "logarithmic"), (20.0, 0.5, "logarithmic"), (1.0, 30.0, "linear"),
     (15.0, 2.0, "linear")],
)
def test_sweep_band_of_noisy_sweep_with_quiet_ends(f0, f1, method):
    T = 120.0
    t = np.arange(0.0, T, 1.0 / FS)
    sweep = 0.4 * scipy.signal.chirp(t, f0, T, f1, method=method, phi=-90)
    quiet = np.zeros(int(3 * FS))
    rng = np.random.default_rng(0)
    u = np.r_[quiet, sweep, quiet] + 0.01 * rng.standard_normal(t.size + 2 * quiet.size)
    band = frf.sweep_band(u, FS)
    np.testing.assert_allclose(band.f_start_hz, f0, rtol=0.05)
    np.testing.assert_allclose(band.f_stop_hz, f1, rtol=0.05)
    assert band.direction == ("up" if f1 > f0 else "down")
    np.testing.assert_allclose(band.t_start_s, 3.0, atol=0.2 / min(f0, f1))
    np.testing.assert_allclose(band.t_stop_s, 3.0 + T, atol=0.2 / min(f0, f1))
    mask = band.contains([0.5 * min(f0, f1), np.sqrt(f0 * f1), 2 * max(f0, f1)])
    np.testing.assert_array_equal(mask, [False, True, False])
    assert set(band.summary()) >= {"f_start_hz", "f_stop_hz", "direction"}


def test_marks_frf_frequencies_outside_band():
    t = np.arange(0.0, 60.0, 1.0 / FS)
    u = scipy.signal.chirp(t, 2.0, 60.0, 10.0)
    y = scipy.signal.lfilter([0.1], [1.0, -0.9], u)
    band = frf.sweep_band(u, FS)
    h = frf.estimate(u, y, FS, nperseg=4096, band=band)
    np.testing.assert_array_equal(h.excited, (h.freq_hz >= band.f_lo_hz)
                                  & (h.freq_hz <= band.f_hi_hz))
    assert 2.0 <= h.excited_only().freq_hz[0] < 2.3


def test_bad_input():
    with pytest.raises(ConstantInputError):
        frf.sweep_band(np.zeros(1000), FS)
    with pytest.raises(FRFError, match="cycles"):
        frf.sweep_band(np.sin(2 * np.pi * 1.0 * np.arange(2000) / FS), FS)
    u = np.sin(np.arange(5000.0))
    u[3] = np.inf
    with pytest.raises(NonFiniteError):
        frf.sweep_band(u, FS)
