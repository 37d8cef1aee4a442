"""Residual statistics of a time-domain validation: noise level, prewhitening, the tests.

Each function takes plain arrays and returns numbers (or small named tuples); the
decisions (levels, what is adequate) are made in :mod:`sysid.validation.core`.

References
----------
Ljung, *System Identification* (1999), §16.6 (residual analysis: whiteness and the
input–residual cross-correlation, the bound for coloured signals); Ljung & Box,
Biometrika 65 (1978) (the portmanteau statistic); Carter, Knapp & Nuttall, IEEE
Trans. Audio Electroacoust. 21 (1973) (the distribution of the estimated coherence of
independent signals).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.fft
import scipy.signal
import scipy.stats

__all__ = [
    "ArFilter",
    "CrossCorrelation",
    "autocorrelation",
    "coherence_chi2",
    "cross_correlation_bartlett",
    "cross_correlation_test",
    "fit_ar",
    "ljung_box",
    "noise_std",
    "prewhitened_regression",
]


def noise_std(y: np.ndarray) -> float:
    """Standard deviation of the white measurement noise on ``y``, from its third difference.

    For y = s + e with e white of variance σ², Var(Δ³e) = 20σ² (the binomial
    coefficients 1, 3, 3, 1 squared), while Δ³ attenuates a signal at f by
    (2 sin(πf/fs))³, −54 dB at fs/50: the sweep's content below 20 Hz at 1 kHz does
    not reach it. Third differences beyond 8 robust scales (1.4826·MAD) are left out
    (the rare large ones of a fast transient); the rest give the plain standard
    deviation, unbiased for white noise of any distribution — quantization noise
    (uniform, q²/12) counts as white noise here, and its MAD alone would be 15 % off.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(100_000) * 1e-3
    >>> y = np.sin(2 * np.pi * 2.0 * t) + 0.01 * rng.standard_normal(t.size)
    >>> round(noise_std(y), 4)
    0.01
    """
    d3 = np.diff(np.asarray(y, dtype=float), 3)
    if d3.size < 8:
        return 0.0
    centre = float(np.median(d3))
    scale = 1.4826 * float(np.median(np.abs(d3 - centre)))
    if scale > 0.0:
        d3 = d3[np.abs(d3 - centre) <= 8.0 * scale]
    return float(np.sqrt(np.mean(d3**2))) / math.sqrt(20.0)


def autocorrelation(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Biased sample autocovariance r(0..max_lag) of the mean-removed ``x`` (by FFT)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = x.size
    nfft = scipy.fft.next_fast_len(n + max_lag + 1, real=True)
    X = scipy.fft.rfft(x, nfft)
    r = scipy.fft.irfft(X * np.conj(X), nfft)[: max_lag + 1]
    return r / n


class ArFilter(NamedTuple):
    """A(q) = 1 + a1 q⁻¹ + ... + ap q⁻ᵖ of an AR model, and its innovation variance."""

    a: np.ndarray
    order: int
    variance: float

    def apply(self, x: np.ndarray) -> np.ndarray:
        """A(q) x (the prewhitened signal), first ``order`` samples dropped."""
        return scipy.signal.lfilter(self.a, [1.0], np.asarray(x, dtype=float))[self.order:]


def fit_ar(x: np.ndarray, max_order: int = 30) -> ArFilter:
    """AR model of ``x`` by Yule–Walker (Levinson–Durbin), order by BIC over 0..max_order.

    BIC(p) = N ln σ²_p + p ln N. Yule–Walker keeps the filter minimum-phase, so
    A(q) applied to any signal is a stable FIR filter.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = scipy.signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(20_000))
    >>> f = fit_ar(x, 10)
    >>> f.order, round(float(f.a[1]), 1)
    (1, -0.9)
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    max_order = int(max(0, min(max_order, n // 10)))
    r = autocorrelation(x, max_order)
    if r[0] <= 0.0:
        return ArFilter(np.array([1.0]), 0, 0.0)
    a = np.array([1.0])
    err = r[0]
    best = (n * math.log(err), a.copy(), err)
    for p in range(1, max_order + 1):
        k = -float(np.dot(a, r[p:0:-1])) / err
        a = np.concatenate([a, [0.0]])
        a = a + k * a[::-1]
        err *= 1.0 - k * k
        if err <= 0.0:
            break
        bic = n * math.log(err) + p * math.log(n)
        if bic < best[0]:
            best = (bic, a.copy(), err)
    _, a_best, var = best
    return ArFilter(a_best, a_best.size - 1, float(var))


def ljung_box(e: np.ndarray, lags: int) -> tuple[float, float]:
    """Ljung–Box Q = N(N+2) Σ_{k=1..L} ρ̂_k²/(N−k) and its p-value against χ²(L)."""
    e = np.asarray(e, dtype=float)
    n = e.size
    r = autocorrelation(e, lags)
    if r[0] <= 0.0:
        return 0.0, 1.0
    rho = r[1:] / r[0]
    k = np.arange(1, lags + 1)
    q = float(n * (n + 2) * np.sum(rho**2 / (n - k)))
    return q, float(scipy.stats.chi2.sf(q, lags))


class CrossCorrelation(NamedTuple):
    """r_εu(τ) after prewhitening, its per-lag standard deviation and the 1 % test."""

    lags: np.ndarray
    r: np.ndarray
    std: float
    bound: float
    passed: bool
    worst_lag: int
    ar_order: int


def _cross(e: np.ndarray, u: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalized cross-correlation Σ e(t) u(t−τ)/√(Σe² Σu²) for τ = −L..L (by FFT)."""
    n = e.size
    nfft = scipy.fft.next_fast_len(n + max_lag + 1, real=True)
    c = scipy.fft.irfft(scipy.fft.rfft(e, nfft) * np.conj(scipy.fft.rfft(u, nfft)), nfft)
    c = np.concatenate([c[nfft - max_lag:], c[: max_lag + 1]])
    return c / math.sqrt(float(np.dot(e, e)) * float(np.dot(u, u)))


def cross_correlation_test(e: np.ndarray, u: np.ndarray, *, max_lag: int = 50,
                           alpha: float = 0.01, ar_max_order: int = 30) -> CrossCorrelation:
    """Input–residual independence with a bound that holds for coloured signals.

    ``u`` is prewhitened by its AR model A(q) (order by BIC, :func:`fit_ar`) and the
    residual ``e`` filtered by the same A(q), which leaves their cross-correlation
    zero when they are independent. The variance of r̂(τ) is then
    Σ_k ρ_e'(k) ρ_u'(k)/N (Bartlett; the formula of Ljung §16.6 applied to the
    prewhitened pair), ≈ 1/N when the prewhitening succeeded, and still right when it
    did not (a sweep is not an AR process). The test: max over the 2L+1 lags of
    |r̂(τ)|/std below z_{1−α/(2(2L+1))} (two-sided, Bonferroni over the lags, so the
    level is at most α whatever the correlation between lags).

    Examples
    --------
    >>> rng = np.random.default_rng(2)
    >>> u = scipy.signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(50_000))
    >>> e = scipy.signal.lfilter([1.0], [1.0, -0.8], rng.standard_normal(50_000))
    >>> cross_correlation_test(e, u).passed
    True
    >>> cross_correlation_test(e + 0.1 * np.roll(u, 3), u).worst_lag
    3
    """
    af = fit_ar(u, ar_max_order)
    up, ep = af.apply(u - np.mean(u)), af.apply(e - np.mean(e))
    n = up.size
    r = _cross(ep, up, max_lag)
    k_max = max(max_lag, 4 * af.order, 50)
    ru, re = autocorrelation(up, k_max), autocorrelation(ep, k_max)
    if ru[0] <= 0.0 or re[0] <= 0.0:
        return CrossCorrelation(np.arange(-max_lag, max_lag + 1), r, 0.0, 0.0, True, 0,
                                af.order)
    rho = (ru / ru[0]) * (re / re[0])
    var = (rho[0] + 2.0 * float(np.sum(rho[1:]))) / n
    std = math.sqrt(max(var, 1.0 / n))
    z = float(scipy.stats.norm.isf(alpha / (2.0 * (2 * max_lag + 1))))
    lags = np.arange(-max_lag, max_lag + 1)
    worst = int(np.argmax(np.abs(r)))
    return CrossCorrelation(lags, r, std, z * std, bool(np.abs(r[worst]) < z * std),
                            int(lags[worst]), af.order)


def cross_correlation_bartlett(e: np.ndarray, u: np.ndarray, *, max_lag: int = 50,
                               alpha: float = 0.01, n_lags: int = 2000) -> CrossCorrelation:
    """The cross-correlation without prewhitening, with Bartlett's bound for coloured signals.

    Var r̂(τ) = P/(N R_e(0) R_u(0)), P = Σ_k R_e(k) R_u(k) over |k| ≤ ``n_lags`` (Ljung
    §16.6); the same Bonferroni test over the lags as :func:`cross_correlation_test`.
    On a sweep it keeps the input's energy where the model error is (prewhitening a
    near-sinusoid notches out the very frequency a model error shows at), so it sees
    smaller errors; its level rests on the truncated sum, hence reported, not decisive.

    Examples
    --------
    >>> rng = np.random.default_rng(2)
    >>> u = scipy.signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(50_000))
    >>> e = scipy.signal.lfilter([1.0], [1.0, -0.8], rng.standard_normal(50_000))
    >>> cross_correlation_bartlett(e, u).passed
    True
    """
    e = np.asarray(e, dtype=float) - np.mean(e)
    u = np.asarray(u, dtype=float) - np.mean(u)
    n = e.size
    k = int(min(n_lags, n // 4))
    r = _cross(e, u, max_lag)
    ru, re = autocorrelation(u, k), autocorrelation(e, k)
    lags = np.arange(-max_lag, max_lag + 1)
    if ru[0] <= 0.0 or re[0] <= 0.0:
        return CrossCorrelation(lags, r, 0.0, 0.0, True, 0, 0)
    rho = (ru / ru[0]) * (re / re[0])
    std = math.sqrt(max((rho[0] + 2.0 * float(np.sum(rho[1:]))) / n, 1.0 / n))
    z = float(scipy.stats.norm.isf(alpha / (2.0 * (2 * max_lag + 1))))
    worst = int(np.argmax(np.abs(r)))
    return CrossCorrelation(lags, r, std, z * std, bool(np.abs(r[worst]) < z * std),
                            int(lags[worst]), 0)


def coherence_chi2(e: np.ndarray, u: np.ndarray, fs: float, band_hz: tuple[float, float],
                   *, n_segments: int = 16) -> tuple[float, int, float]:
    """Frequency-domain check: the coherence of residual and input over the excited band.

    The record is cut into ``n_segments`` = m non-overlapping Hann segments. For a
    residual independent of the input and Gaussian, given the input, the estimated
    coherence γ̂² at one line is Beta(1, m − 1) (Carter, Knapp & Nuttall 1973), so
    −2(m − 1) ln(1 − γ̂²) is χ²(2); every second line inside ``band_hz`` (neighbouring
    Hann lines overlap) is summed into one χ²(2F) statistic. The test looks at the
    input→residual FRF without needing the input to be white or stationary.

    Returns
    -------
    (statistic, dof, p-value, coherent_power)
        ``coherent_power``: the residual's power in the band that is coherent with the
        input beyond the 1/m an independent residual shows, Σ(γ̂² − 1/m)⁺ S_εε Δf over
        every line of the band (the effect size, in the residual's unit squared: a
        quantized sensor leaves a residual that is a deterministic, hence coherent,
        function of the signal, far below any model error in power).
    """
    n = e.size
    m = int(n_segments)
    nper = n // m
    if nper < 16 or m < 2:
        return 0.0, 0, 1.0, 0.0
    f, g2 = scipy.signal.coherence(e[: m * nper], u[: m * nper], fs=fs, window="hann",
                                   nperseg=nper, noverlap=0, detrend="constant")
    lines = np.flatnonzero((f >= band_hz[0]) & (f <= band_hz[1]))[::2]
    if lines.size == 0:
        return 0.0, 0, 1.0, 0.0
    _, pee = scipy.signal.welch(e[: m * nper], fs=fs, window="hann", nperseg=nper, noverlap=0,
                                detrend="constant")
    g2 = np.clip(g2[lines], 0.0, 1.0 - 1e-12)
    stat = float(np.sum(-2.0 * (m - 1) * np.log1p(-g2)))
    dof = 2 * lines.size
    power = 2.0 * float(np.sum(np.maximum(g2 - 1.0 / m, 0.0) * pee[lines])) * (f[1] - f[0])
    return stat, dof, float(scipy.stats.chi2.sf(stat, dof)), power


class Regression(NamedTuple):
    """Coefficients of a prewhitened least-squares regression, with t-values."""

    coef: np.ndarray
    stderr: np.ndarray
    t: np.ndarray
    reduction: np.ndarray


def prewhitened_regression(e: np.ndarray, X: np.ndarray, *, ar_max_order: int = 30
                           ) -> Regression:
    """Regress ``e`` on the columns of ``X`` with the AR model of the residual filtered out.

    One Cochrane–Orcutt step: ordinary least squares, an AR model A(q) of its residual
    (:func:`fit_ar`), then least squares of A(q)e on A(q)X, whose residual is close to
    white, so the usual standard errors σ̂²(XᵀX)⁻¹ hold. ``reduction[j]`` is the share
    of the prewhitened residual sum of squares that column j removes beside the others
    (the effect size, 0..1).
    """
    e = np.asarray(e, dtype=float)
    X = np.asarray(X, dtype=float).reshape(e.size, -1)
    c0, *_ = np.linalg.lstsq(X, e, rcond=None)
    af = fit_ar(e - X @ c0, ar_max_order)
    ew, Xw = af.apply(e), np.column_stack([af.apply(X[:, j]) for j in range(X.shape[1])])
    coef, *_ = np.linalg.lstsq(Xw, ew, rcond=None)
    res = ew - Xw @ coef
    dof = max(ew.size - X.shape[1], 1)
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.pinv(Xw.T @ Xw)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, coef / se, 0.0)
    sse = float(res @ res)
    red = np.zeros(X.shape[1])
    for j in range(X.shape[1]):
        keep = [i for i in range(X.shape[1]) if i != j]
        if keep:
            cj, *_ = np.linalg.lstsq(Xw[:, keep], ew, rcond=None)
            rj = ew - Xw[:, keep] @ cj
        else:
            rj = ew
        sj = float(rj @ rj)
        red[j] = 0.0 if sj <= 0 else max(0.0, 1.0 - sse / sj)
    return Regression(coef, se, t, red)
