"""The local rational estimator against known discrete systems (scipy's exact response)."""

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from frf.errors import FRFError, ShapeError
from frf.lpm import local_polynomial
from frf.lrm import local_rational

FS = 100.0


def _resonance(f0=11.0, zeta=0.03):
    """A ZOH-discretized second-order resonance: (b, a) and its exact response."""
    w0 = 2 * np.pi * f0
    b, a, _ = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * zeta * w0, w0**2]), 1 / FS,
                                         method="zoh")
    b, a = np.ravel(b), np.ravel(a)
    return b, a, (lambda f: scipy.signal.freqz(b, a, worN=f, fs=FS)[1])


def _stopped_sweep(seconds, f0=0.5, f1=20.0, stop=0.93):
    """A log sweep f0 -> f1 over ``seconds``, stopped at ``stop`` of it at full amplitude."""
    t = np.arange(0.0, stop * seconds, 1 / FS)
    k = np.log(f1 / f0) / seconds
    return np.sin(2 * np.pi * f0 * (np.exp(k * t) - 1) / k), f0 * np.exp(k * t[-1])


def test_stopped_sweep_through_a_light_resonance_beats_the_polynomial():
    """A rational model of one mode is exact across a window; a polynomial is not: with
    25 lines of 0.018 Hz against a 3-dB bandwidth 2ζf₀ = 0.66 Hz, (B_LPM/B)^4 ≈ 0.2."""
    b, a, G = _resonance(f0=11.0, zeta=0.03)
    u, f_end = _stopped_sweep(60.0)  # stops at 15.5 Hz, the plant still ringing
    y = scipy.signal.lfilter(b, a, u)
    est = local_rational(u, y, FS, band=(1.0, 18.0), half_width=12)
    rat = est.frf
    pol = local_polynomial(u, y, FS, band=(1.0, 18.0), half_width=12).frf
    ok = np.isfinite(rat.response_variance[0, 0])
    assert not ok[rat.freq_hz > f_end].any()  # nothing excited there, nothing resolved
    near = ok & (np.abs(rat.freq_hz - 11.0) < 1.0)
    assert near.sum() > 50  # the resonance is resolved
    g = G(rat.freq_hz)
    rat_err = np.abs(rat.response[0, 0] / g - 1)
    pol_err = np.abs(pol.response[0, 0] / g - 1)
    assert rat_err[ok].max() < 1e-4
    assert pol_err[near].max() > 1e-2  # the polynomial's approximation error
    assert rat_err[near].max() < 1e-3 * pol_err[near].max()
    # the transient is what the record's ends leave in the plain ratio: Y − G U
    k = est.lines[ok]
    T = np.fft.rfft(y)[k] - g[ok] * np.fft.rfft(u)[k]
    np.testing.assert_allclose(est.transient[0, ok], T, rtol=0,
                               atol=1e-4 * np.abs(T).max())


def test_variance_estimate_agrees_with_monte_carlo():
    """Over 100 noise seeds: the MC variance of Ĝ against the mean estimated variance at
    lines 25 apart (independent estimates), inside the χ² bounds of 2(M − 1) dof; the mean
    error inside its standard error (|z| Rayleigh: P(|z| > x) = exp(−x²))."""
    b, a, G = _resonance(f0=11.0, zeta=0.05)
    n, M, sd = 4000, 100, 0.002
    u = np.random.default_rng(0).standard_normal(n)
    y0 = scipy.signal.lfilter(b, a, u)
    rng = np.random.default_rng(1)
    est, var = [], []
    for _ in range(M):
        h = local_rational(u, y0 + sd * rng.standard_normal(n), FS, band=(8.5, 13.5)).frf
        est.append(h.response[0, 0])
        var.append(h.response_variance[0, 0])
    est, var = np.array(est), np.array(var)
    sel = slice(12, None, 25)
    g = G(h.freq_hz[sel])
    mc = np.var(est[:, sel], axis=0, ddof=1)
    ratio = mc / var[:, sel].mean(axis=0)
    m = ratio.size
    nu = 2 * (M - 1)  # the MC variance of a circular complex normal: χ²(ν)/ν
    lo, hi = scipy.stats.chi2.ppf([0.0005 / m, 1 - 0.0005 / m], nu) / nu
    assert m >= 8 and np.all((ratio > lo) & (ratio < hi))
    assert abs(ratio.mean() - 1.0) < 4.0 * np.sqrt(2.0 / nu / m)
    z = np.abs(est[:, sel].mean(axis=0) - g) / np.sqrt(mc / M)
    assert z.max() < np.sqrt(-np.log(0.001 / m))
    # q = 2n + 1 − (nb + 1) − na − (nm + 1) per window, pooled over 5 windows
    dof = float(np.median(h.dof))
    assert dof == pytest.approx(5 * (25 - 3 - 2 - 3), rel=1e-9)


def test_zero_order_denominator_is_the_local_polynomial_method():
    """na = 0: D ≡ 1 and the regression is the LPM's (a second spelling of the same least
    squares), on a first-order plant with two outputs sharing nothing but the input."""
    b, a = scipy.signal.butter(1, 5.0, fs=FS)
    rng = np.random.default_rng(2)
    u = rng.standard_normal(6000)
    y0 = scipy.signal.lfilter(b, a, u)
    Y = np.column_stack([y0, 3.0 * y0]) + 0.01 * rng.standard_normal((u.size, 2))
    for order in (1, 2):
        rat = local_rational(u, Y, FS, band=(0.5, 30.0), orders=(order, 0, order))
        pol = local_polynomial(u, Y, FS, band=(0.5, 30.0), order=order, noise_order=None)
        r, p = rat.frf, pol.frf
        np.testing.assert_array_equal(r.freq_hz, p.freq_hz)
        np.testing.assert_allclose(r.response, p.response, rtol=1e-9)
        np.testing.assert_allclose(rat.transient, pol.transient, rtol=1e-9)
        np.testing.assert_array_equal(np.isfinite(r.response_variance),
                                      np.isfinite(p.response_variance))
        fin = np.isfinite(p.response_variance)
        np.testing.assert_allclose(r.response_variance[fin], p.response_variance[fin],
                                   rtol=1e-9)
        np.testing.assert_allclose(r.output_covariance, p.output_covariance, rtol=1e-9,
                                   atol=1e-12 * np.abs(p.output_covariance).max())
        np.testing.assert_allclose(rat.noise_covariance, pol.noise_covariance, rtol=1e-9)
        np.testing.assert_allclose(r.dof, p.dof)
        np.testing.assert_allclose(r.coherence, p.coherence, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(rat.influence[0, :, 0], pol.influence, rtol=1e-9,
                                   atol=1e-12 * np.abs(pol.influence).max())


def test_common_denominator_needs_common_poles():
    """Two outputs with their own modes 0.3 Hz apart (four poles, 25 lines of 0.025 Hz
    against 3-dB bandwidths of 0.22 Hz): one second-degree denominator cannot hold both
    (its numerators absorb most of it), one per output can; the outputs of one system
    (one mode, seen through two numerators) are exact with a common one."""
    b1, a1, G1 = _resonance(f0=11.0, zeta=0.01)
    b2, a2, G2 = _resonance(f0=11.3, zeta=0.01)
    u = np.random.default_rng(4).standard_normal(4000)
    Y = np.column_stack([scipy.signal.lfilter(b1, a1, u), scipy.signal.lfilter(b2, a2, u)])
    band = (10.0, 12.5)
    per = local_rational(u, Y, FS, band=band, denominator="output")
    com = local_rational(u, Y, FS, band=band, denominator="common")
    f = per.frf.freq_hz
    g = np.array([G1(f), G2(f)])
    err_per = np.max(np.abs(per.frf.response[:, 0] / g - 1))
    err_com = np.max(np.abs(com.frf.response[:, 0] / g - 1))
    assert err_per < 1e-6 and err_com > 100 * err_per
    assert per.frf.settings["denominator"] == "output"
    # a denominator per output: no output's noise reaches another's estimate
    assert np.all(per.influence[0, :, 1] == 0) and np.any(com.influence[0, :, 1] != 0)
    one = np.column_stack([Y[:, 0], scipy.signal.lfilter([1.0, -0.5], [1.0], Y[:, 0])])
    h = local_rational(u, one, FS, band=band).frf
    g1 = G1(h.freq_hz)
    g = np.array([g1, g1 * (1 - 0.5 * np.exp(-2j * np.pi * h.freq_hz / FS))])
    assert np.max(np.abs(h.response[:, 0] / g - 1)) < 1e-5


def test_an_output_that_is_a_gain_of_the_input_is_exact():
    """Y = 2U: D is not identified (any D with N = 2D fits), but N(0) = 2 is."""
    u = np.random.default_rng(5).standard_normal(4000)
    b, a, G = _resonance()
    Y = np.column_stack([2.0 * u, scipy.signal.lfilter(b, a, u)])
    for den in ("common", "output"):
        h = local_rational(u, Y, FS, band=(2.0, 30.0), denominator=den).frf
        np.testing.assert_allclose(h.response[0, 0], 2.0, rtol=1e-9)
        assert np.max(np.abs(h.response[1, 0] / G(h.freq_hz) - 1)) < 1e-4


@pytest.mark.parametrize("kwargs, error, match", [
    ({"orders": (2, 2)}, ShapeError, r"orders: expected three integers .*got \(2, 2\)"),
    ({"orders": (2, -1, 2)}, ShapeError, r"expected orders >= 0 .*got orders \(2, -1, 2\)"),
    ({"half_width": 0}, ShapeError, r"half_width >= 1, got .*half_width 0"),
    ({"half_width": 3}, ShapeError, r"7 lines cannot carry the 8 coefficients .*q = -1"),
    ({"denominator": "shared"}, FRFError, r"expected one of \('common', 'output'\), got 'shared'"),
    ({"noise_windows": 0}, ShapeError, r"noise_windows: expected >= 1, got 0"),
    ({"band": (60.0, 70.0)}, ShapeError, r"local rational: no line of the band"),
])
def test_bad_arguments_are_refused_with_typed_errors(kwargs, error, match):
    u = np.random.default_rng(0).standard_normal(1000)
    with pytest.raises(error, match=match):
        local_rational(u, u, FS, **kwargs)


def test_signals_are_checked():
    u = np.random.default_rng(0).standard_normal(1000)
    with pytest.raises(ShapeError):
        local_rational(u, u[:999], FS)
    with pytest.raises(FRFError):
        local_rational(np.where(np.arange(1000) == 3, np.nan, u), u, FS)


def test_a_second_measured_input_is_regressed_out_of_the_noise():
    """Y = G₁ u + G₂ d + v, d a measured load independent of u: regressed on u alone,
    G₂ d is counted as noise; with d as a noise input (its own numerator over the common
    denominator) the estimate is N σ² within its accuracy, and far below it on a
    noise-free record; Ĝ is the response to u either way."""
    b, a, _ = _resonance(f0=11.0, zeta=0.05)
    b2, a2, _ = _resonance(f0=12.0, zeta=0.2)
    rng = np.random.default_rng(3)
    n, sigma = 8000, 0.01
    u = rng.standard_normal(n)
    d = scipy.signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(n))
    y0 = scipy.signal.lfilter(b, a, u) + 0.3 * scipy.signal.lfilter(b2, a2, d)
    v = sigma * rng.standard_normal(n)
    band, level = (2.0, 30.0), n * sigma**2
    alone = local_rational(u, y0 + v, FS, band=band)
    both = local_rational(u, y0 + v, FS, band=band, noise_inputs=d)
    free = local_rational(u, y0, FS, band=band, noise_inputs=d)
    # q = 25 − 3·2 − 2 − 3 = 14 per window, pooled over 5
    assert float(np.median(both.frf.dof)) == pytest.approx(70.0)
    windows = both.lines.size / 25
    accuracy = 1.0 / np.sqrt(14 * windows)
    # the band mean, within its accuracy and the linearization's few per cent (module notes)
    assert abs(np.mean(both.noise_covariance[0, 0].real) / level - 1.0) < 4 * accuracy + 0.05
    assert np.median(alone.noise_covariance[0, 0].real) / level > 10.0
    assert np.max(free.noise_covariance[0, 0].real) / level < 1e-3
    np.testing.assert_array_equal(both.frf.response, alone.frf.response)
    with pytest.raises(ShapeError, match="noise input"):
        local_rational(u, y0, FS, band=band, noise_inputs=np.column_stack([d] * 6))


@pytest.mark.slow  # about 6 s each
@pytest.mark.parametrize("denominator", ["common", "output"])
def test_covariance_across_outputs_is_calibrated(denominator):
    """Two outputs of one mode sharing part of their noise (correlation 1/√10): |Ĝ − G|²
    over its estimated variance averages q/(q − 1), and the predicted Cov(Ĝ₀, Ĝ₁) is the
    Monte Carlo one, within its standard error (about 8 % over 100 seeds and 8 lines)."""
    b, a, G = _resonance(f0=11.0, zeta=0.05)
    rng = np.random.default_rng(1)
    n = 4000
    u = rng.standard_normal(n)
    y0 = scipy.signal.lfilter(b, a, u)
    z2, cross, pred = [], [], []
    sel = slice(12, None, 25)  # estimates 25 lines apart share no line: independent
    for _ in range(100):
        common = 0.01 * rng.standard_normal(n)
        Y = np.column_stack([y0 + common + 0.01 * rng.standard_normal(n),
                             2 * y0 + common + 0.02 * rng.standard_normal(n)])
        h = local_rational(u, Y, FS, band=(8.5, 13.5), denominator=denominator).frf
        g = G(h.freq_hz[sel])
        e0, e1 = h.response[0, 0, sel] - g, h.response[1, 0, sel] - 2 * g
        z2 += [np.abs(e0) ** 2 / h.response_variance[0, 0, sel],
               np.abs(e1) ** 2 / h.response_variance[1, 0, sel]]
        cross.append(e0 * np.conj(e1))
        pred.append(h.output_covariance[0, 1, sel])
    z2 = np.concatenate(z2)
    dof = float(np.median(h.dof))
    assert abs(z2.mean() - dof / (dof - 1)) < 4.0 / np.sqrt(z2.size)
    cross, pred = np.concatenate(cross), np.concatenate(pred)
    # complex: the two estimates have their own influence (their own D per output, and
    # Ĝ₁'s depends on output 0's noise through a common one), so the cross term has a phase
    ratio = np.mean(cross) / np.mean(pred)
    assert abs(ratio - 1.0) < 4 * 0.083
