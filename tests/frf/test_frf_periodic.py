"""frf.estimate_periodic: multisine averaging, noise variance from the periods, transients."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import LengthMismatchError, NonFiniteError, SegmentLengthError

FS = 1000.0
P = 500


def _multisine(rng, lines):
    spec = np.zeros(P // 2 + 1, dtype=complex)
    spec[lines] = np.exp(2j * np.pi * rng.random(len(lines)))
    return np.fft.irfft(spec * P / 2, P)  # every line a unit-amplitude sine


def _plant():
    # time constant 50 samples = 0.1 period: the first period is visibly transient
    return [0.01, 0.01], [1.0, -0.98]


LINES = np.arange(3, 100, 2)


def _run(seed, n_periods=12, noise_y=0.01, noise_u=0.0, lines=LINES):
    rng = np.random.default_rng(seed)
    one = _multisine(np.random.default_rng(0), lines)
    u0 = np.tile(one, n_periods)
    b, a = _plant()
    y = scipy.signal.lfilter(b, a, u0) + noise_y * rng.standard_normal(u0.size)
    u = u0 + noise_u * rng.standard_normal(u0.size)
    return u, y, one


def test_recovers_plant_at_excited_lines_only():
    lines = np.arange(3, 100, 2)
    u, y, one = _run(1, lines=lines)
    h = frf.estimate_periodic(u, y, FS, period=P, n_transient=1)
    np.testing.assert_array_equal(h.settings["lines"], lines)
    np.testing.assert_allclose(h.freq_hz, lines * FS / P, rtol=1e-15)
    b, a = _plant()
    _, g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)
    sigma = np.sqrt(h.response_variance[0, 0])
    assert np.mean(np.abs(h.response[0, 0] - g) <= 3 * sigma) > 0.97
    assert h.n_averages == 11 and h.excited.all()
    assert np.median(h.coherence) > 0.99
    # the designed excitation gives the same lines
    h_ref = frf.estimate_periodic(u, y, FS, period=P, reference=one)
    np.testing.assert_array_equal(h_ref.freq_hz, h.freq_hz)


def test_noise_variance_matches_spread_over_runs():
    """Predicted var(G) from one record = observed variance of G over 200 records (tier c)."""
    runs = [frf.estimate_periodic(*_run(s, noise_y=0.05, noise_u=0.02)[:2], FS, period=P,
                                  n_transient=1) for s in range(200)]
    g = np.array([h.response[0, 0] for h in runs])
    predicted = np.mean([h.response_variance[0, 0] for h in runs], axis=0)
    observed = np.mean(np.abs(g - g.mean(axis=0)) ** 2, axis=0)
    np.testing.assert_allclose(np.median(observed / predicted), 1.0, rtol=0.1)
    # the per-period noise variances themselves: sigma_Y^2 of white noise in rfft/P scaling
    ps = frf.periodic_spectra(*_run(5, noise_y=0.05)[:2], FS, period=P, n_transient=1)
    np.testing.assert_allclose(np.median(ps.var_Y), 0.05**2 / P, rtol=0.15)
    np.testing.assert_allclose(np.median(ps.var_U), 0.0, atol=1e-20)


def test_dropping_the_transient_period_removes_its_bias():
    u, y, _ = _run(2, noise_y=1e-5)
    b, a = _plant()
    h0 = frf.estimate_periodic(u, y, FS, period=P, n_transient=0)
    h1 = frf.estimate_periodic(u, y, FS, period=P, n_transient=1)
    _, g = scipy.signal.freqz(b, a, worN=h0.freq_hz, fs=FS)
    err0 = np.max(np.abs(h0.response[0, 0] / g - 1))
    err1 = np.max(np.abs(h1.response[0, 0] / g - 1))
    assert err0 > 10 * err1
    # the transient shows up as "noise" in the spread over periods when it is kept
    assert np.median(h0.response_variance) > 100 * np.median(h1.response_variance)
    assert h0.n_averages == 12 and h1.n_averages == 11


def test_bad_input():
    u, y, _ = _run(3)
    with pytest.raises(LengthMismatchError):
        frf.estimate_periodic(u, y[:-1], FS, period=P)
    with pytest.raises(SegmentLengthError, match="fewer than 2 remain"):
        frf.estimate_periodic(u[: 2 * P], y[: 2 * P], FS, period=P, n_transient=1)
    y2 = y.copy()
    y2[7] = np.nan
    with pytest.raises(NonFiniteError):
        frf.estimate_periodic(u, y2, FS, period=P)
    with pytest.raises(LengthMismatchError, match="reference"):
        frf.estimate_periodic(u, y, FS, period=P, reference=np.ones(P - 1))


def test_several_outputs_at_once():
    u, y, _ = _run(4, noise_y=1e-4)
    y2 = np.column_stack([y, -3.0 * y])
    h = frf.estimate_periodic(u, y2, FS, period=P, output_names=["a", "b"])
    assert h.response.shape == (2, 1, LINES.size)
    np.testing.assert_allclose(h["b"].response, -3.0 * h["a"].response, rtol=1e-12)
    np.testing.assert_allclose(h["b"].response_variance, 9.0 * h["a"].response_variance,
                               rtol=1e-9)
