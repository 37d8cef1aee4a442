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


# ---------------------------------------------------------------- period, transient, BLA
def _odd_multisine(rng, period, k_max, skip=True, rng_lines=None):
    """Random-phase odd multisine on lines 1, 3, ... < k_max; with ``skip`` one odd line
    of every four left out at random (by ``rng_lines``, default ``rng``: the odd
    detection lines). Unit rms."""
    lines = np.arange(1, k_max, 2)
    if skip:
        groups = lines[: lines.size // 4 * 4].reshape(-1, 4)
        pick = (rng if rng_lines is None else rng_lines).integers(0, 4, groups.shape[0])
        drop = groups[np.arange(groups.shape[0]), pick]
        lines = np.setdiff1d(lines, drop)
    spec = np.zeros(period // 2 + 1, dtype=complex)
    spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    x = np.fft.irfft(spec, period)
    return x / x.std(), lines


def _second_order(fs, f_n=5.0, zeta=0.2):
    """A ZOH-discretized 2nd-order low-pass (b, a): the truth is scipy.signal.freqz of it."""
    w = 2 * np.pi * f_n
    num, den, _ = scipy.signal.cont2discrete(([w**2], [1.0, 2 * zeta * w, w**2]), 1 / fs,
                                             method="zoh")
    return np.squeeze(num), den


def test_detects_the_period_of_the_multisine_log_and_its_transient():
    """8 periods of 10 s at 1 kHz, odd lines 0.1-20 Hz, 0 dB-ish noise on the input."""
    rng = np.random.default_rng(3)
    one, lines = _odd_multisine(rng, 10_000, 200)
    u = np.tile(one, 8)
    assert frf.detect_period(u, FS) == 10_000
    assert frf.detect_period(u + 0.5 * rng.standard_normal(u.size), FS) == 10_000
    b, a = _second_order(FS, zeta=0.05)  # decays by 1/e in 0.64 s: the first period is transient
    y = scipy.signal.lfilter(b, a, u) + 1e-3 * rng.standard_normal(u.size)
    h = frf.estimate_periodic(u, y, FS)
    assert h.settings["period"] == 10_000 and h.settings["period_detected"]
    assert h.settings["n_transient"] == 1 and h.settings["n_transient_detected"]
    np.testing.assert_array_equal(np.round(h.freq_hz / 0.1).astype(int), lines)
    # without any noise the transient keeps shrinking: more periods are dropped
    h0 = frf.estimate_periodic(u, scipy.signal.lfilter(b, a, u), FS)
    assert h0.settings["n_transient"] >= 2


def test_noise_free_steady_state_is_exact():
    rng = np.random.default_rng(4)
    one, _ = _odd_multisine(rng, 2000, 200)
    b, a = _second_order(FS)
    u = np.tile(one, 8)
    h = frf.estimate_periodic(u, scipy.signal.lfilter(b, a, u), FS, period=2000)
    _, g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)
    assert np.max(np.abs(h.response[0, 0] - g)) < 1e-10
    assert h.settings["n_transient"] >= 2  # detected: the transient is below the 1e-10 floor


def test_detect_period_refuses_what_does_not_repeat():
    rng = np.random.default_rng(5)
    t = np.arange(0, 60, 1 / FS)
    assert frf.detect_period(rng.standard_normal(t.size), FS) is None
    assert frf.detect_period(scipy.signal.chirp(t, 0.1, 60, 20, method="logarithmic"), FS) \
        is None
    assert frf.detect_period(np.zeros(1000), FS) is None
    with pytest.raises(SegmentLengthError, match="does not repeat"):
        frf.estimate_periodic(t, t, FS)


def _two_output_runs(n_seeds, period=500, n_periods=8, sigma=0.02, shared=0.6):
    """Outputs of two known systems with noise partly shared (correlation ``shared``²)."""
    one, _ = _odd_multisine(np.random.default_rng(0), period, 100, skip=False)
    u0 = np.tile(one, n_periods)
    b, a = _second_order(FS, f_n=60.0, zeta=0.3)
    x = np.column_stack([scipy.signal.lfilter(b, a, u0), scipy.signal.lfilter([0.05], [1, -0.95],
                                                                              u0)])
    out = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        common = rng.standard_normal(u0.size)
        e = sigma * (shared * common[:, None]
                     + np.sqrt(1 - shared**2) * rng.standard_normal((u0.size, 2)))
        u = u0 + 0.3 * sigma * rng.standard_normal(u0.size)
        out.append(frf.estimate_periodic(u, x + e, FS, period=period, n_transient=2))
    h = out[0]
    g = np.stack([scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1],
                  scipy.signal.freqz([0.05], [1, -0.95], worN=h.freq_hz, fs=FS)[1]])
    return out, g


def test_standardized_errors_and_cross_covariance_over_seeds():
    """|Ĝ−G|²/var is χ²(2)/2 (mean 1) with the true variance (the mean of the estimates),
    F(2, 2(M−1)) with the estimated one; the off-diagonal output covariance is the
    empirical cross-covariance of the errors of the two outputs."""
    import scipy.stats

    n_seeds = 150
    runs, g = _two_output_runs(n_seeds)
    est = np.stack([h.response[:, 0] for h in runs])  # (seeds, 2, n)
    var = np.stack([h.response_variance[:, 0] for h in runs])
    cov = np.stack([h.output_covariance for h in runs])  # (seeds, 2, 2, n)
    m = runs[0].n_averages
    assert runs[0].dof.tolist() == [m - 1.0] * runs[0].n_freq
    np.testing.assert_allclose(np.einsum("siin->sin", cov).real, var, rtol=1e-12)
    err = est - g[None]
    z_true = np.abs(err) ** 2 / var.mean(axis=0)  # exponential(1): sd 1 per sample
    n = z_true.size
    assert abs(z_true.mean() - 1.0) < 4.0 / np.sqrt(n) + 0.02  # + the spread of var.mean
    f_stat = (np.abs(err) ** 2 / var).ravel()
    assert scipy.stats.kstest(f_stat, scipy.stats.f(2, 2 * (m - 1)).cdf).pvalue > 1e-3
    emp = np.mean(err[:, 0] * np.conj(err[:, 1]), axis=0)
    pred = cov[:, 0, 1].mean(axis=0)
    rho = np.abs(pred) / np.sqrt(var[:, 0].mean(axis=0) * var[:, 1].mean(axis=0))
    assert np.median(rho) > 0.3  # the shared noise is visible ...
    # ... and the empirical cross-covariance agrees: se of a mean of n_seeds products
    se = np.sqrt(var[:, 0].mean(axis=0) * var[:, 1].mean(axis=0) / n_seeds)
    assert np.mean(np.abs(emp - pred) < 3 * se) > 0.95


def _bla_record(seed, nonlinearity, period=1000, n_periods=6, sigma=0.01, k_max=200,
                fixed_lines=False):
    rng = np.random.default_rng(seed)
    one, lines = _odd_multisine(rng, period, k_max,
                                rng_lines=np.random.default_rng(0) if fixed_lines else None)
    u = np.tile(one, n_periods)
    b, a = _second_order(FS, f_n=40.0, zeta=0.3)
    x = scipy.signal.lfilter(b, a, u)
    return u, nonlinearity(x) + sigma * rng.standard_normal(u.size), lines


def test_cubic_gives_odd_distortion_square_law_even():
    u, y, _ = _bla_record(1, lambda x: x + 0.05 * x**3)
    bla = frf.estimate_periodic(u, y, FS, period=1000).settings["bla"]
    assert bla["odd_multisine"] and bla["distortion_significant"]
    out = bla["outputs"][0]
    assert out["odd_significant"] and not out["even_significant"]
    assert out["odd_db"] > out["noise_db"] + 10
    u, y, _ = _bla_record(1, lambda x: x + 0.05 * x**2)
    out = frf.estimate_periodic(u, y, FS, period=1000).settings["bla"]["outputs"][0]
    assert out["even_significant"] and not out["odd_significant"]
    assert out["even_db"] > out["noise_db"] + 10
    # the detection lines: in the band 1..lines.max(), the odd lines left out, the even lines
    u, y, lines = _bla_record(2, lambda x: x, sigma=0.0)
    bla = frf.estimate_periodic(u, y, FS, period=1000, n_transient=2).settings["bla"]
    band = np.arange(1, lines.max() + 1)
    assert bla["n_odd_detection_lines"] == np.sum((band % 2 == 1) & ~np.isin(band, lines))
    assert bla["n_even_detection_lines"] == np.sum(band % 2 == 0)
    assert not bla["distortion_significant"]  # noise-free and linear: round-off only
    u, y, _ = _bla_record(2, lambda x: x + 0.05 * x**3, sigma=0.0)
    assert frf.estimate_periodic(u, y, FS, period=1000, n_transient=2).settings["bla"][
        "outputs"][0]["odd_significant"]


def test_linear_system_is_not_flagged_at_one_percent():
    flags = [frf.estimate_periodic(*_bla_record(s, lambda x: x)[:2], FS, period=1000)
             .settings["bla"]["distortion_significant"] for s in range(100)]
    assert sum(flags) <= 5  # expected 1 of 100 (Bonferroni-corrected 1 % test)


def test_distortion_variance_predicts_the_spread_over_multisine_phases():
    """P&S ch. 3-4: the stochastic nonlinear contribution at the excited lines has the
    level of the odd detection lines. Over random phase realisations (noise-free), the
    spread of Ĝ around the BLA matches the predicted distortion_variance."""
    runs = [frf.estimate_periodic(*_bla_record(s, lambda x: x + 0.05 * x**3, sigma=0.0,
                                               k_max=120, fixed_lines=True)[:2],
                                  FS, period=1000, n_transient=2) for s in range(40)]
    g = np.array([h.response[0, 0] for h in runs])
    dv = np.array([h.distortion_variance[0, 0] for h in runs])
    spread = np.mean(np.abs(g - g.mean(axis=0)) ** 2, axis=0) * len(runs) / (len(runs) - 1)
    ratio = np.median(spread / dv.mean(axis=0))
    assert 0.5 < ratio < 2.0, ratio
    assert np.all(runs[0].response_variance < 1e-20)  # no noise, distortion only
