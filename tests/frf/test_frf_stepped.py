"""frf.estimate_stepped / detect_steps: one harmonic estimate per step of a stepped sine."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import LengthMismatchError, SegmentLengthError, ShapeError

FS = 1000.0
FREQS = np.geomspace(0.5, 20.0, 25)


def stepped_sine(freqs, fs=FS, cycles=10, min_s=2.0):
    """Phase-continuous stepped sine: each step max(min_s, cycles / f) seconds. Returns
    the signal and the true (start, stop) of every step."""
    parts, bounds, ph, n0 = [], [], 0.0, 0
    for f in freqs:
        n = int(round(max(min_s, cycles / f) * fs))
        parts.append(np.sin(ph + 2 * np.pi * f * np.arange(n) / fs))
        bounds.append((n0, n0 + n))
        ph += 2 * np.pi * f * n / fs
        n0 += n
    return np.concatenate(parts), bounds


def second_order(fs=FS, f_n=5.0, zeta=0.2):
    w = 2 * np.pi * f_n
    num, den, _ = scipy.signal.cont2discrete(([w**2], [1.0, 2 * zeta * w, w**2]), 1 / fs,
                                             method="zoh")
    return np.squeeze(num), den


def truth(b, a, freq_hz):
    return scipy.signal.freqz(b, a, worN=freq_hz, fs=FS)[1]


def test_detects_25_steps_with_their_frequencies_and_bounds():
    u, bounds = stepped_sine(FREQS)
    steps = frf.detect_steps(u, FS)
    assert len(steps) == 25
    np.testing.assert_allclose([s.freq_hz for s in steps], FREQS, rtol=1e-6)
    for s, (a, b), f in zip(steps, bounds, FREQS, strict=True):
        assert a <= s.start and s.stop <= b  # inside the true step ...
        assert (s.stop - s.start) >= (b - a) - 3 * FS / f  # ... losing at most 3 cycles
    noisy = u + 0.1 * np.random.default_rng(0).standard_normal(u.size)
    found = frf.detect_steps(noisy, FS)
    assert len(found) == 25
    np.testing.assert_allclose([s.freq_hz for s in found], FREQS, rtol=1e-3)


def test_noise_free_error_is_limited_by_settling():
    """5 Hz, ζ = 0.2 (1/e in 0.16 s): the leftover free response after the default
    settling is what limits the error; longer steps settle further."""
    b, a = second_order()
    errors = []
    for min_s in (2.0, 10.0):
        u, _ = stepped_sine(FREQS, min_s=min_s)
        h = frf.estimate_stepped(u, scipy.signal.lfilter(b, a, u), FS)
        assert h.n_freq == 25 and h.estimator == "stepped"
        errors.append(np.max(np.abs(h.response[0, 0] / truth(b, a, h.freq_hz) - 1)))
    assert errors[0] < 5e-3 and errors[1] < 1e-4 and errors[1] < errors[0] / 10
    # a well-damped plant settles within the default rule: exact to the fit's precision
    b, a = second_order(zeta=0.7)
    u, _ = stepped_sine(FREQS[::3], min_s=4.0)
    h = frf.estimate_stepped(u, scipy.signal.lfilter(b, a, u), FS)
    assert np.max(np.abs(h.response[0, 0] / truth(b, a, h.freq_hz) - 1)) < 1e-6
    assert all(r["stationary"] for r in h.settings["steps"])


def _noisy_runs(n_seeds, sigma=0.05, shared=0.8):
    b, a = second_order(zeta=0.7)
    b2, a2 = [0.02], [1.0, -0.98]
    u0, _ = stepped_sine(FREQS[::2], min_s=3.0)
    steps = frf.detect_steps(u0, FS)
    x = np.column_stack([scipy.signal.lfilter(b, a, u0), scipy.signal.lfilter(b2, a2, u0)])
    runs = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        common = rng.standard_normal(u0.size)
        e = sigma * (shared * common[:, None]
                     + np.sqrt(1 - shared**2) * rng.standard_normal((u0.size, 2)))
        u = u0 + 0.2 * sigma * rng.standard_normal(u0.size)
        runs.append(frf.estimate_stepped(u, x + e, FS, steps=steps))
    f = runs[0].freq_hz
    return runs, np.stack([truth(b, a, f), truth(b2, a2, f)])


@pytest.mark.slow
def test_standardized_errors_and_output_covariance_over_seeds():
    n_seeds = 80
    runs, g = _noisy_runs(n_seeds)
    est = np.stack([h.response[:, 0] for h in runs])
    var = np.stack([h.response_variance[:, 0] for h in runs])
    cov = np.stack([h.output_covariance for h in runs])
    h0 = runs[0]
    # the scatter of the periods from nine periods on, else the residual of the fit (n
    # less two per period, the level and the decays that are not yet gone): both kinds
    # of step are in this record
    rows = h0.settings["steps"]
    many = np.array([r["n_periods"] >= frf.stepped.MIN_SCATTER_DOF + 1 for r in rows])
    assert many.any() and not many.all()
    assert [r["variance"] for r in rows] == ["scatter" if m else "residual" for m in many]
    np.testing.assert_array_equal(h0.dof[many], [r["n_periods"] - 1.0 for r, m in
                                                 zip(rows, many, strict=True) if m])
    free = np.array([r["samples_used"] - 2.0 * r["n_periods"] for r in rows])[~many]
    n_decays = len(frf.stepped.TRANSIENT_TAUS_S)
    assert np.all((h0.dof[~many] <= free - 1) & (h0.dof[~many] >= free - 1 - n_decays))
    err = est - g[None]
    z = np.abs(err) ** 2 / var.mean(axis=0)  # χ²(2)/2 = exponential(1)
    assert abs(z.mean() - 1.0) < 4.0 / np.sqrt(z.size) + 0.03
    emp = np.mean(err[:, 0] * np.conj(err[:, 1]), axis=0)
    pred = cov[:, 0, 1].mean(axis=0)
    se = np.sqrt(var[:, 0].mean(axis=0) * var[:, 1].mean(axis=0) / n_seeds)
    assert np.all(np.abs(pred) > 3 * se)  # the shared noise is visible
    assert np.mean(np.abs(emp - pred) < 3 * se) >= 0.9


def test_settling_rule_and_stationarity_flag(caplog):
    pole = np.exp(-1.0 / (3.0 * FS))  # first order, τ = 3 s: still creeping after settling
    b, a = [1.0 - pole], [1.0, -pole]
    u, bounds = stepped_sine([1.0, 3.0, 6.0], min_s=6.0)
    y = scipy.signal.lfilter(b, a, u)
    # the creep is a decay the fit takes up beside the phasors: stationary, and right
    h = frf.estimate_stepped(u, y, FS)
    assert all(r["stationary"] for r in h.settings["steps"])
    g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1]
    assert np.max(np.abs(h.response[0, 0] / g - 1.0)) < 1e-4
    # a gain that drifts by 20 % over the record is no transient: flagged
    with caplog.at_level(logging.WARNING, logger="frf.stepped"):
        h = frf.estimate_stepped(u, y * (1.0 + 0.2 * np.arange(u.size) / u.size), FS)
    assert not all(r["stationary"] for r in h.settings["steps"])
    assert "not stationary" in caplog.text
    for r in h.settings["steps"]:  # default: max(20 % of the step, 3 periods) (long steps)
        n = r["stop"] - r["start"]
        assert r["settle_samples"] == int(np.ceil(max(0.2 * n, 3 * FS / r["freq_hz"])))
        assert r["samples_used"] == pytest.approx(r["n_periods"] * FS / r["freq_hz"], abs=1)
    h2 = frf.estimate_stepped(u, scipy.signal.lfilter(b, a, u), FS, settle_s=1.0)
    assert [r["settle_samples"] for r in h2.settings["steps"]] == [1000] * 3


def test_given_steps_and_bad_input():
    u, bounds = stepped_sine([2.0, 7.0], min_s=3.0)
    y = 0.5 * u
    h = frf.estimate_stepped(u, y, FS, steps=[(a, b, f) for (a, b), f in
                                              zip(bounds, [2.0, 7.0], strict=True)])
    np.testing.assert_allclose(h.response[0, 0], 0.5, rtol=1e-12)
    assert not h.settings["steps_detected"]
    with pytest.raises(LengthMismatchError):
        frf.estimate_stepped(u, y[:-1], FS)
    with pytest.raises(ShapeError, match="share one frequency"):
        frf.estimate_stepped(u, y, FS, steps=[(0, 3000, 2.0), (3000, 6000, 2.0)])
    with pytest.raises(ShapeError, match="start < stop"):
        frf.estimate_stepped(u, y, FS, steps=[(0, 10**7, 2.0)])
    with pytest.raises(SegmentLengthError, match="two whole periods"):
        frf.estimate_stepped(u, y, FS, steps=[(0, 600, 2.0)])
    assert frf.detect_steps(np.zeros(1000), FS) == ()
    assert frf.detect_steps(np.random.default_rng(1).standard_normal(20_000), FS) == ()
