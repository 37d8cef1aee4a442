"""The Local Polynomial Method: an FRF of one record with its transient removed.

One DFT of the whole record, no window and no segments:
Y(k) = G(Ω_k) U(k) + T(Ω_k) + V(k), with T the transient (the response to the
state at the record's start and its end: smooth in k) and V the output noise. At
each line k the FRF and the transient are taken as polynomials of degree R in the
line offset r over the 2n + 1 lines k − n … k + n,

    Y(k + r) = Σ_s g_s r^s U(k + r) + Σ_s t_s r^s + V(k + r),   s = 0 … R,

solved by linear least squares; Ĝ(k) = g_0 and T̂(k) = t_0 (Pintelon, Schoukens,
Vandersteen, Barbé, "Estimation of nonparametric noise and FRF models for
multivariable systems", MSSP 24 (2010), parts I–II, eq. (7)–(13) of part I). A
record that ends while the plant still moves leaves an error of order N⁻¹ in the
plain ratio Y/U and in Welch's segments; here it is a part of T, and the leakage
left is of order N⁻³. The approximation error for a mode of 3-dB bandwidth B is
of order (B_LPM/B)^(R+2), B_LPM = (2n + 1)·fs/N (Schoukens et al., IEEE TIM 62(5),
2013).

The noise. The least-squares residuals at line k have q = 2n + 1 − 2(R + 1)
degrees of freedom (q = 2n + 1 − (n_u + 1)(R + 1) with n_u measured inputs, each with
its own polynomial response: ``noise_inputs`` takes the further ones, e.g. a logged
load torque whose random part the outputs answer to, out of the noise; the rank of a
window's columns where inputs are collinear); their outer products over the outputs,
summed over windows and divided by the summed q, estimate
the noise covariance Σ_V (n_out × n_out: the cross terms of outputs measured
through one input). The estimate is pooled over the ``noise_windows`` neighbouring
windows that share no line with it (the lines k + j(2n + 1)): their residuals are
independent, so the pooled estimate has exactly q times their number of degrees
of freedom, and a noise spectrum that is smooth over that span is all it assumes.
Ĝ(k) = Σ_r a_k(r) Y(k + r) is linear in the data, so Cov(Ĝ(k)) = ‖a_k‖² Σ_V and
two estimates less than 2n + 1 lines apart are correlated by
Σ_r a_k(r) conj(a_k'(r + k − k')) Σ_V: :class:`LocalPolynomial` keeps a_k (the
*influence*) so that a fit can carry that correlation.

Hand-written because neither scipy nor python-control has a local polynomial
FRF estimator (sdynpy's, the one Python implementation, brings a whole framework).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from frf.errors import ShapeError
from frf.frequency_response import FRF
from frf.local import RecordDFT, RecordWindows, pooled, record_windows

__all__ = ["DEFAULT_HALF_WIDTH", "DEFAULT_NOISE_ORDER", "DEFAULT_NOISE_WINDOWS", "DEFAULT_ORDER",
           "LocalPolynomial", "NoiseSpectrum", "local_polynomial", "noise_spectrum"]

#: Polynomial degree R of the FRF and of the transient across a window.
DEFAULT_ORDER = 2
#: Lines each side of the centre: 2n + 1 = 25 lines, q = 19 residual degrees of freedom.
DEFAULT_HALF_WIDTH = 12
#: Polynomial degree of the regression whose residuals estimate the noise: two above the
#: estimate's, so that a response much larger than the noise (a 1/f² angle at low lines)
#: leaves its approximation error out of the noise estimate (measured on an EPAS sweep at
#: 0.8-1 Hz: θp's noise estimate 1e2-1e6 times too large at degree 2, 3 at degree 4).
DEFAULT_NOISE_ORDER = 4
#: Disjoint windows pooled into each noise-covariance estimate (5 · q = 75 dof).
DEFAULT_NOISE_WINDOWS = 5
#: Lines whose local regression has a condition number above this carry no estimate.
MAX_CONDITION = 1e6
#: Lines where the transient terms inflate Ĝ's variance by more than this factor carry no
#: estimate: there the input's DFT is itself nearly polynomial across the window (a sweep
#: passes those frequencies within seconds of the record's start or end), G·U and T cannot
#: be told apart, and the error of T's polynomial leaks into Ĝ amplified by the same factor
#: (measured on a log sweep stopped at 93 %: relative error 2e-6 at a factor 2.8, 1e-4 at
#: 490, 4e-3 at 2.5e6).
MAX_VARIANCE_INFLATION = 2.0
#: Lines below this many half-widths from DC carry no estimate: a response that varies like
#: 1/f or 1/f² (an integrating channel) is not a low-degree polynomial across a window that
#: is not narrow against its frequency (measured on an EPAS plant, 120 s, n = 12: parameter
#: errors 5e-4 with lines from 0.15 Hz, 2e-4 from k = 5.6 n, 5e-5 from k = 9.3 n).
MIN_LINE_OVER_HALF_WIDTH = 8


@dataclass(frozen=True, eq=False)
class LocalPolynomial:
    """A local-polynomial estimate: the FRF and what a fit needs to weigh it.

    Attributes
    ----------
    frf : FRF
        Outputs per input at the estimated lines, with ``response_variance``,
        ``output_covariance``, ``dof`` and a local coherence (the share of the
        transient-free output that G·U explains in each window); estimator "lpm".
    lines : ndarray of int, shape (n_freq,)
        DFT line of each frequency (f = line · fs / n_fft).
    transient : ndarray, shape (n_out, n_freq)
        T̂(k), the transient's DFT at each line (the output's units times samples).
    influence : ndarray, shape (n_freq, 2n + 1)
        a_k(r): Ĝ(k) = Σ_r a_k(r) Y(k + r), r = −n … n.
    noise_covariance : ndarray, shape (n_out, n_out, n_freq)
        Σ_V at each line: the covariance of the output noise's DFT (pooled).
    """

    frf: FRF
    lines: np.ndarray
    transient: np.ndarray
    influence: np.ndarray
    noise_covariance: np.ndarray

    @property
    def half_width(self) -> int:
        """n: the window is 2n + 1 lines."""
        return (self.influence.shape[1] - 1) // 2


@dataclass(frozen=True, eq=False)
class _LocalFit:
    g0: np.ndarray  # (k, n_c): Ĝ
    t0: np.ndarray  # (k, n_c): T̂
    influence: np.ndarray  # (n_c, 2n+1): Ĝ = Σ_r a(r) Y(k + r)
    resid: np.ndarray  # (k, n_c, 2n+1)
    explained: np.ndarray  # (k, n_c, 2n+1): the window less its fitted transient
    good: np.ndarray  # (n_c,) a trusted solve
    inflation: np.ndarray  # (n_c,) Ĝ's variance gain over that with T known to be zero
    dof: np.ndarray  # (n_c,) the residuals' degrees of freedom: lines less the rank solved


def _local_fit(U: np.ndarray, Yw: np.ndarray, centres: np.ndarray, n: int, order: int
               ) -> _LocalFit:
    """The local regressions of every window at once, the transient projected out first.

    ``U`` is the input's DFT (n_lines,), or the DFTs of several inputs (n_u, n_lines):
    each input then has its own polynomial response, and Ĝ, T̂ and the influence are
    those of the first.

    Frisch–Waugh–Lovell: the transient's columns ρ^s are the same in every window, so
    one projector P = I − Φ Φ⁺ (2n+1 square, real) takes them out of the U·ρ^s columns
    and of Y for all windows in two matrix products; what is left per window is an
    (R+1)-column regression with a small Gram matrix. The same least squares as the
    joint regression (its residuals and Ĝ are identical), at a fraction of a batched
    factorization of every tall window (which cost 5x Welch H1 on a 120-s log).
    """
    r = np.arange(-n, n + 1)
    Phi = (r / max(n, 1))[:, None] ** np.arange(order + 1)[None, :]  # (w, R+1)
    Phi_pinv = np.linalg.pinv(Phi)
    P = np.eye(r.size) - Phi @ Phi_pinv  # symmetric
    # rows of (window, column) against the window's lines, so that P acts as one product
    lines = centres[:, None] + r[None, :]
    At = np.concatenate([Ui[lines][:, None, :] * Phi.T[None]
                         for Ui in np.atleast_2d(U)], axis=1)  # (n_c, m, w)
    n_c, m, w = At.shape
    k = Yw.shape[0]
    Apt = (At.reshape(-1, w) @ P).reshape(n_c, m, w)
    Yp = (np.ascontiguousarray(Yw).reshape(-1, w) @ P).reshape(k, n_c, w)
    scale = np.maximum(np.sqrt(np.mean(np.abs(Apt) ** 2, axis=2)), 1e-300)  # (n_c, m)
    Ast = Apt / scale[:, :, None]
    M = np.conj(Ast) @ Ast.transpose(0, 2, 1)  # (n_c, m, m) Hermitian
    lam, Q = np.linalg.eigh(M)
    # the minimum-norm solution on the well-conditioned part of the columns' span: its
    # residual is the projection of the window on what the columns cannot explain (a noise
    # regression on collinear inputs — a load that is a smooth multiple of u — keeps its
    # rank's residual degrees of freedom); Ĝ is trusted only where nothing was dropped
    kept = lam > lam[:, -1:] / MAX_CONDITION**2
    good = kept.all(axis=1)
    inv = np.where(kept, 1.0 / np.maximum(lam, 1e-300), 0.0)
    Minv = (Q * inv[:, None, :]) @ np.conj(Q).transpose(0, 2, 1)
    pinv = (Minv @ np.conj(Ast)) / scale[:, :, None]  # (n_c, m, w): θ = pinv · Yp
    theta = np.einsum("cmr,kcr->kcm", pinv, Yp)  # (k, n_c, m)
    resid = Yp - np.einsum("cmr,kcm->kcr", Apt, theta)
    AT = np.einsum("cmr,kcm->kcr", At, theta)  # G·U over the window
    tcoef = np.einsum("sr,kcr->kcs", Phi_pinv, Yw - AT)
    explained = resid + AT  # the window less its fitted transient
    influence = pinv[:, 0, :] @ P  # a = e₀ᵀ (ApᴴAp)⁻¹ Apᴴ P
    gain = np.sum(np.abs(influence) ** 2, axis=1)
    inflation = gain / _without_transient(At)
    return _LocalFit(theta[..., 0], tcoef[..., 0], influence, resid, explained, good,
                     inflation, w - (order + 1) - kept.sum(axis=1))


def _without_transient(At: np.ndarray) -> np.ndarray:
    """[(A Aᴴ)⁻¹]₀₀ of the response's columns At (n_c, R+1, w): Ĝ's variance gain were the
    transient known to be zero."""
    M = np.conj(At) @ At.transpose(0, 2, 1)
    e0 = np.zeros((At.shape[0], At.shape[1], 1), dtype=complex)
    e0[:, 0] = 1.0
    with np.errstate(all="ignore"):
        try:
            return np.real(np.linalg.solve(M, e0)[:, 0, 0])
        except np.linalg.LinAlgError:
            return np.real(np.linalg.pinv(M)[:, 0, 0])


def _window_noise(w: RecordWindows, n: int, noise_order: int, noise_windows: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Σ_V per line (k, k, n_c) and its dof from the degree-``noise_order`` regression.

    On every ``stride``-th window only (a divisor of 2n + 1, so that the pooled windows
    k + j(2n + 1) are among them), then carried to the lines between: the noise
    spectrum is smooth over the pooled span, and the second regression on every window
    cost as much as the estimate itself.
    """
    inputs = w.noise_inputs
    q_noise = 2 * n + 1 - (inputs.shape[0] + 1) * (noise_order + 1)
    if q_noise < 1:
        raise ShapeError(f"local polynomial: noise_order {noise_order} with "
                         f"{inputs.shape[0]} input(s) leaves no degree of freedom in "
                         f"{2 * n + 1} lines; widen half_width")
    stride = max(d for d in range(1, 6) if (2 * n + 1) % d == 0)
    sub = slice(0, None, stride)
    fit = _local_fit(inputs, w.Yw[:, sub], w.centres[sub], n, noise_order)
    R = np.einsum("icr,jcr->ijc", fit.resid, np.conj(fit.resid))
    sigma, dof = pooled(R, fit.dof, max(1, noise_windows), (2 * n + 1) // stride)
    at = np.minimum(np.arange(w.centres.size) // stride, sigma.shape[-1] - 1)
    return sigma[..., at], dof[at]


@dataclass(frozen=True, eq=False)
class NoiseSpectrum:
    """The output noise of a record's DFT, line by line (:func:`noise_spectrum`).

    Attributes
    ----------
    freq_hz, lines : ndarray, shape (n_lines,)
    covariance : ndarray, shape (k, k, n_lines)
        Σ_V: E[V_i conj(V_j)] of the outputs' DFT noise.
    dof : ndarray, shape (n_lines,)
    half_width : int
        The window's n (the line's neighbours the estimate used).
    """

    freq_hz: np.ndarray
    lines: np.ndarray
    covariance: np.ndarray
    dof: np.ndarray
    half_width: int


def noise_spectrum(
    u: Any,
    y: Any,
    fs: float,
    *,
    band: tuple[float, float] | None = None,
    half_width: int = DEFAULT_HALF_WIDTH,
    noise_order: int = DEFAULT_NOISE_ORDER,
    noise_windows: int = DEFAULT_NOISE_WINDOWS,
    noise_inputs: Any = None,
    known: Any = None,
    dft: RecordDFT | None = None,
) -> NoiseSpectrum:
    """The noise covariance of :func:`local_polynomial`, without its FRF estimate.

    For an estimator that forms its FRF another way but reads its noise from the same
    record (the fit's record response): only the noise regression runs.

    ``known`` (k, n_lines + 2n), complex: a part of the outputs' DFT known from elsewhere,
    on every line the windows touch (this function's lines and n beyond either end),
    taken out of the outputs before the regression. A closed loop's plant equation
    y = G·u + n, with G from the reference and u the logged command: ``known`` = Ĝ·U
    leaves the sensors' noise n (stationary) and a smooth multiple of the reference
    that the regression takes out, where the outputs' own noise
    V = (I + G C_y)⁻¹ n changes its direction over the pooled span.

    ``dft``: the record's DFTs (:func:`frf.local.record_dft` of ``u``, ``y`` and
    ``noise_inputs``), when another estimate of the same record has made them.

    ``noise_inputs`` (shape (n,) or (n, m)): further measured signals that drive the
    outputs through responses of their own, regressed out with ``u`` (each with its
    degree-``noise_order`` polynomial response: the multivariable local polynomial
    model of Pintelon et al. 2010, part I, eq. (8), n_u = 1 + m inputs, so
    q = 2n + 1 − (n_u + 1)(noise_order + 1)). A signal of the record that is not a
    smooth multiple of ``u`` and that the outputs respond to — a measured load whose
    random part is independent of ``u`` — would otherwise be counted as noise.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> u, v = rng.standard_normal(20_000), 0.1 * rng.standard_normal(20_000)
    >>> ns = noise_spectrum(u, 2.0 * u + v, 100.0, band=(1.0, 40.0))
    >>> bool(abs(np.median(ns.covariance[0, 0].real) / (20_000 * 0.01) - 1.0) < 0.1)
    True
    """
    n = int(half_width)
    w = record_windows(u, y, fs, band, n, noise_inputs, dft=dft)
    if known is not None:
        known = np.asarray(known)
        want = (w.Yw.shape[0], w.centres.size + 2 * n)
        if known.shape != want or not np.all(np.isfinite(known)):
            raise ShapeError(f"noise_spectrum: known: expected finite values of shape {want} "
                             "(the outputs on every line the windows touch), got "
                             f"{known.shape}")
        at = w.centres[:, None] - w.centres[0] + np.arange(2 * n + 1)[None, :]
        w = dataclasses.replace(w, Yw=w.Yw - known[:, at])
    sigma, dof = _window_noise(w, n, int(noise_order), int(noise_windows))
    return NoiseSpectrum(w.centres * w.fs / w.n_fft, w.centres, sigma, dof, n)


def local_polynomial(
    u: Any,
    y: Any,
    fs: float,
    *,
    band: tuple[float, float] | None = None,
    order: int = DEFAULT_ORDER,
    half_width: int = DEFAULT_HALF_WIDTH,
    noise_windows: int = DEFAULT_NOISE_WINDOWS,
    noise_order: int | None = DEFAULT_NOISE_ORDER,
    noise_inputs: Any = None,
    input_name: str | None = None,
    output_names: Any = None,
    input_unit: str = "",
    output_units: Any = None,
    dft: RecordDFT | None = None,
) -> LocalPolynomial:
    """The FRF of one record by the Local Polynomial Method (the module notes).

    Parameters
    ----------
    u : array_like, shape (n,)
        The input (the record as logged: no window, no padding).
    y : array_like, shape (n,) or (n, k)
        The outputs.
    fs : float
        Sampling rate, Hz.
    band : (f_lo, f_hi), optional
        The lines to estimate, Hz (default: every line with a full window, DC excluded).
        Lines whose window would leave the spectrum are dropped.
    order : int
        Polynomial degree R of G and of T across a window.
    half_width : int
        n: 2n + 1 lines per window; needs 2n + 1 > 2(R + 1) (q ≥ 1; 8–10 or more
        for a usable noise estimate).
    noise_windows : int
        Disjoint windows pooled into each noise-covariance estimate (odd; 1: none).
    noise_order : int, optional
        Degree of the regression whose residuals estimate the noise (at least
        ``order``; None: ``order``). Its q = 2n + 1 − (n_u + 1)(noise_order + 1) must
        be ≥ 1 (n_u = 1 + the columns of ``noise_inputs``).
    noise_inputs : array_like, shape (n,) or (n, m), optional
        Further measured inputs regressed out of the noise only (:func:`noise_spectrum`);
        Ĝ stays the response to ``u``.
    input_name, output_names, input_unit, output_units : optional
        Names and units carried into the FRF.
    dft : RecordDFT, optional
        The record's DFTs (:func:`frf.local.record_dft` of ``u``, ``y`` and
        ``noise_inputs``), when another estimate of the same record has made them.

    Returns
    -------
    LocalPolynomial

    Raises
    ------
    ShapeError
        An invalid order/half-width, or no line of the band has a full window.

    Examples
    --------
    A first-order system driven by a random input, the record cut while it moves:
    the plain ratio Y/U has a leakage error, the local polynomial estimate does not.

    >>> import numpy as np, scipy.signal
    >>> fs, n = 100.0, 20_000
    >>> u = np.random.default_rng(0).standard_normal(n)
    >>> b, a = scipy.signal.butter(1, 5.0, fs=fs)
    >>> y = scipy.signal.lfilter(b, a, u)
    >>> est = local_polynomial(u, y, fs, band=(0.5, 20.0))
    >>> G = scipy.signal.freqz(b, a, worN=est.frf.freq_hz, fs=fs)[1]
    >>> bool(np.max(np.abs(est.frf.response[0, 0] - G)) < 1e-6)
    True
    >>> est.frf.estimator, int(est.frf.dof.max())
    ('lpm', 75)
    """
    order, n = int(order), int(half_width)
    n_par = 2 * (order + 1)
    q = 2 * n + 1 - n_par
    if order < 0 or n < 1 or q < 1:
        raise ShapeError(f"local polynomial: 2n + 1 = {2 * n + 1} lines cannot carry "
                         f"{n_par} coefficients (order {order}); widen half_width")
    w = record_windows(u, y, fs, band, n, noise_inputs, dft=dft)
    fs_, N, U, centres, Yw = w.fs, w.n_fft, w.U, w.centres, w.Yw
    fit = _local_fit(U, Yw, centres, n, order)
    resid, good, influence = fit.resid, fit.good, fit.influence
    if (noise_order is not None and int(noise_order) > order) or noise_inputs is not None:
        sigma, dof = _window_noise(w, n, max(order, int(noise_order or order)),
                                   int(noise_windows))
    else:
        R = np.einsum("icr,jcr->ijc", resid, np.conj(resid))
        sigma, dof = pooled(R, fit.dof, max(1, int(noise_windows)), 2 * n + 1)
    gain = np.sum(np.abs(influence) ** 2, axis=1)  # ‖a_k‖²
    solved = good.copy()  # a finite estimate; `good`: also resolved from the transient
    good &= (fit.inflation <= MAX_VARIANCE_INFLATION) & (centres >= MIN_LINE_OVER_HALF_WIDTH * n)
    G = np.where(solved[None], fit.g0, np.nan)
    cov = sigma * np.where(good, gain, 0.0)[None, None, :]
    var = np.where(good[None], np.real(np.einsum("iic->ic", cov)), np.inf)
    explained = fit.explained
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = 1.0 - np.sum(np.abs(resid) ** 2, axis=-1) / np.sum(np.abs(explained) ** 2, axis=-1)
    coh = np.where(solved[None], np.clip(np.nan_to_num(coh, nan=0.0), 0.0, 1.0), np.nan)
    freq = centres * fs_ / N
    settings = {"fs": fs_, "n_fft": N, "order": order, "half_width": n, "dof_local": q,
                "noise_windows": int(noise_windows), "window_hz": (2 * n + 1) * fs_ / N,
                "noise_order": order if noise_order is None else max(order, int(noise_order)),
                "unresolved_lines": int(np.count_nonzero(~good)),
                "max_variance_inflation": MAX_VARIANCE_INFLATION,
                "min_line_over_half_width": MIN_LINE_OVER_HALF_WIDTH,
                "method": "local polynomial (Pintelon et al. 2010): FRF and transient as "
                          "degree-R polynomials over 2n+1 lines of one DFT of the record"}
    h = FRF(freq, G[:, None, :], coherence=coh[:, None, :], n_averages=1,
            input_names=None if input_name is None else [input_name],
            output_names=output_names, input_units=[input_unit] if input_unit else None,
            output_units=output_units, estimator="lpm", settings=settings,
            response_variance=var[:, None, :], output_covariance=cov, dof=dof)
    return LocalPolynomial(h, centres, fit.t0, influence, sigma)
