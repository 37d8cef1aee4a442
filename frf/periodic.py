"""Period-synchronous averaging for periodic excitation (multisines), with the
best-linear-approximation (BLA) split of noise and nonlinear distortion.

With an excitation that repeats every ``period`` samples and a record of M
periods (after dropping ``n_transient`` leading periods in which the system
has not reached its periodic steady state), each period m gives DFT spectra
``U_m[k]``, ``Y_m[k]`` (``rfft / period``) without leakage. At the excited lines

* the FRF is the ratio of the averaged spectra, Ĝ = Ȳ / Ū;
* the noise (co)variances follow from the spread over periods,
  σ²_U = Σ|U_m − Ū|² / (M − 1), σ²_Y likewise, σ²_YU = Σ (Y_m − Ȳ) conj(U_m − Ū) / (M − 1);
* the variance of Ĝ is, to first order (Pintelon & Schoukens, *System
  Identification*, 2nd ed., §2.4 and §7.2),
  σ²_Ĝ = |Ĝ|² / M · (σ²_Y/|Ȳ|² + σ²_U/|Ū|² − 2 Re(σ²_YU / (Ȳ conj(Ū)))),
  computed as the sample covariance of the per-period residuals
  R_im = Y_im − Ĝ_i U_m, Cov(Ĝ_i, Ĝ_j) = Σ_m R_im conj(R_jm) / ((M − 1) M |Ū|²),
  which is the same expression on the diagonal and gives the covariance across
  outputs off it (M − 1 degrees of freedom).

The coherence is the usual one over the M periods taken as rectangular-window
segments, |Σ conj(U_m) Y_m|² / (Σ|U_m|² Σ|Y_m|²).

Nonlinear distortion (Pintelon & Schoukens, ch. 3–4). In the band of the
excitation every DFT line that carries no input is a *detection line*: with
g the greatest common divisor of the excited lines, a line k is *odd* when k/g
is odd and *even* otherwise. An odd multisine (all k/g odd) puts the even
nonlinear distortions on the even lines only; the odd ones appear on the odd
lines left out of the excitation and, with the same level, at the excited lines
as the stochastic part of the BLA. At a detection line

* the noise power of the mean spectrum is σ̂²_Y / M;
* the distortion power is P_S = |Ȳ|² − σ̂²_Y / M (the M·(σ²_total − σ²_noise)
  of one period, divided by M), clipped at 0 after averaging;
* without distortion F = M |Ȳ|² / σ̂²_Y follows an F(2, 2(M − 1)) law exactly
  (Gaussian noise), so each line has the p-value (1 + F/(M − 1))^−(M−1), and
  the lines of one kind are combined by Fisher's method, −2 Σ ln p ~ χ²(2K)
  (lines more than 200 dB below the output count as empty: round-off);
  the flag ``distortion_significant`` tests each kind and output at
  ``alpha`` / (number of tests) (Bonferroni).

``distortion_variance`` at an excited line is the mean P_S of the nearest
``n_neighbors`` detection lines (odd ones for an odd multisine, all otherwise)
divided by |Ū|²: the variance of the stochastic nonlinear contribution G_S to
the BLA estimate from this one realisation of the multisine.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.fft
import scipy.special

from frf.errors import LengthMismatchError, SegmentLengthError, ShapeError
from frf.frequency_response import FRF
from frf.inputs import as_input, as_record, check_finite, check_fs, detrender

__all__ = ["PeriodicSpectra", "detect_period", "estimate_periodic", "periodic_spectra"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PeriodicSpectra:
    """Averaged spectra and noise (co)variances at the selected DFT lines.

    Attributes
    ----------
    freq_hz : ndarray, shape (n_lines,)
    lines : ndarray of int, shape (n_lines,)
        DFT line numbers (frequency = line · fs / period).
    U, Y : ndarray
        Mean spectra over periods, shapes (n_lines,) and (k, n_lines).
    var_U, var_Y, cov_YU : ndarray
        Noise variance of one period's spectrum (not of the mean), shapes
        (n_lines,), (k, n_lines), (k, n_lines) (complex).
    coherence : ndarray, shape (k, n_lines)
    n_periods : int
        Periods averaged (after dropping the transient).
    cov_G : ndarray, shape (k, k, n_lines), complex
        Noise covariance of Ĝ = Ȳ/Ū across outputs (module notes).
    """

    freq_hz: np.ndarray
    lines: np.ndarray
    U: np.ndarray
    Y: np.ndarray
    var_U: np.ndarray
    var_Y: np.ndarray
    cov_YU: np.ndarray
    coherence: np.ndarray
    n_periods: int
    settings: dict[str, Any] = field(default_factory=dict)
    cov_G: np.ndarray | None = None

    @property
    def snr_u_db(self) -> np.ndarray:
        """Input signal-to-noise ratio of the averaged spectrum, ``10 log10(M |Ū|² / σ²_U)``."""
        with np.errstate(divide="ignore"):
            return 10.0 * np.log10(self.n_periods * np.abs(self.U) ** 2 / self.var_U)


def _excited_lines(U: np.ndarray, threshold_db: float) -> np.ndarray:
    mag = np.abs(U)
    mag[0] = 0.0  # never DC
    return np.flatnonzero(mag >= mag.max() * 10.0 ** (-threshold_db / 20.0))


def detect_period(
    u: Any, fs: float, *, min_periods: int = 2, threshold: float = 0.5
) -> int | None:
    """Period of a repeating excitation in samples, or None when it does not repeat.

    The normalized correlation of the record with itself shifted by L samples,
    r(L) = Σ x_t x_{t+L} / √(Σ_head x² Σ_tail x²) over the overlap (x = u − mean),
    is 1 at every multiple of the period for an exactly repeating signal and
    S/(S + N) with noise of power N. Lags inside the main lobe (before r first
    falls below ``threshold / 2``) are skipped; the period is the smallest local
    maximum within 10 % of the largest r over lags up to n / ``min_periods``,
    provided that largest r reaches ``threshold`` (0.5: a signal-to-noise ratio
    above 0 dB). Random noise, sweeps and stepped sines do not repeat and give
    None. Only whole-sample periods are found. One FFT of twice the record:
    about 10 ms for 120 s at 1 kHz.

    Parameters
    ----------
    u : array_like, shape (n,)
    fs : float
        Sampling rate in Hz (checked; the period is returned in samples).
    min_periods : int
        Whole periods the record must hold.
    threshold : float
        Smallest accepted correlation at the period.

    Returns
    -------
    int or None

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> one = rng.standard_normal(250)
    >>> u = np.tile(one, 6) + 0.3 * rng.standard_normal(1500)
    >>> detect_period(u, 100.0), detect_period(rng.standard_normal(1500), 100.0)
    (250, None)
    """
    x = as_input(u, "u")
    check_fs(fs)
    check_finite(x, "u")
    x = x - x.mean()
    n = x.size
    max_lag = n // max(int(min_periods), 2)
    if max_lag < 2:
        return None
    nfft = scipy.fft.next_fast_len(2 * n, real=True)
    spec = scipy.fft.rfft(x, nfft)
    acf = scipy.fft.irfft(spec.real**2 + spec.imag**2, nfft)[: max_lag + 2]
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    lags = np.arange(acf.size)
    head, tail = c[n - lags], c[n] - c[lags]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = acf / np.sqrt(head * tail)
    r = np.where(np.isfinite(r), r, 0.0)
    below = np.flatnonzero(r < threshold / 2.0)
    if c[n] == 0.0 or below.size == 0:
        return None
    lo = int(below[0])
    cand = np.arange(max(lo, 1), max_lag + 1)
    if cand.size == 0:
        return None
    rc = r[cand]
    best = float(rc.max())
    if best < threshold:
        return None
    peak = (rc >= r[cand - 1]) & (rc >= r[cand + 1]) & (rc >= 0.9 * best)
    return int(cand[np.flatnonzero(peak)[0]])


def _transient_periods(y: np.ndarray, period: int, total: int, floor_rel: float = 1e-20) -> int:
    """Leading periods whose change to the next one exceeds the later periods' scatter.

    d_m = ‖y_{m+1} − y_m‖² (all outputs) is 2 × the noise energy of a period in
    steady state; period m is transient while d_m > 2 · median(d over the later
    half) (+ a floor of ``floor_rel`` × the energy of a period, so a noise-free
    record stops once the transient is below 1e-10 of the signal). At least 1
    and at most total // 2 periods are dropped.
    """
    if total < 4:
        return 1
    yy = y[: total * period] - y[: total * period].mean(axis=0)
    per = yy.reshape(total, period, -1)
    d = np.sum((per[1:] - per[:-1]) ** 2, axis=(1, 2))
    ref = float(np.median(d[(total - 1) // 2 :]))
    ref = max(ref, floor_rel * float(np.sum(per[-1] ** 2)))
    n_tr = 1
    while n_tr < total // 2 and d[n_tr] > 2.0 * ref:
        n_tr += 1
    return n_tr


def _check_int(value: Any, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise SegmentLengthError(f"{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


def _period_spectra(
    u: Any, y: Any, fs: float, period: int | None, n_transient: int | None, detrend: Any
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Per-period spectra ``fu`` (M, n_lines_all) and ``fy`` (k, M, n_lines_all)."""
    ua, ya, fs_ = as_record(u, y, fs)
    detected = period is None
    if detected:
        period = detect_period(ua, fs_)
        if period is None:
            raise SegmentLengthError("period: none given and u does not repeat (detect_period "
                                     "found no lag with correlation >= 0.5)")
    period = _check_int(period, "period", 2)
    total = ua.size // period
    tr_detected = n_transient is None
    n_tr = _transient_periods(ya, period, total) if tr_detected else \
        _check_int(n_transient, "n_transient", 0)
    m = total - n_tr
    if m < 2:
        raise SegmentLengthError(
            f"{ua.size} samples hold {total} periods of {period}; after dropping "
            f"{n_tr} transient period(s) fewer than 2 remain"
        )
    start, stop = n_tr * period, total * period
    k = ya.shape[1]
    det = detrender(detrend, stop - start)
    uu = det(ua[start:stop]).reshape(m, period)
    yy = det(np.ascontiguousarray(ya[start:stop].T)).reshape(k, m, period)
    settings = {
        "fs": fs_, "period": period, "period_detected": detected, "n_transient": n_tr,
        "n_transient_detected": tr_detected, "n_periods_total": int(total),
        "tail_samples_unused": int(ua.size - stop),
        "detrend": detrend if isinstance(detrend, str) or detrend in (False, None)
        else "callable",
        "resolution_hz": fs_ / period,
    }
    return scipy.fft.rfft(uu, axis=-1) / period, scipy.fft.rfft(yy, axis=-1) / period, settings


def _select_lines(mean_u: np.ndarray, period: int, lines: Any, reference: Any,
                  threshold_db: float) -> np.ndarray:
    if lines is None and reference is not None:
        ref = np.asarray(reference, dtype=float).reshape(-1)
        if ref.size != period:
            raise LengthMismatchError(
                f"reference: expected one period of {period} samples, got {ref.size}"
            )
        mag = np.abs(scipy.fft.rfft(ref))
        mag[0] = 0.0
        sel = np.flatnonzero(mag > 1e-6 * mag.max())
        if sel.size == 0:
            raise ShapeError("reference: has no excited line besides DC")
        return sel
    if lines is None:
        return _excited_lines(mean_u, threshold_db)
    sel = np.asarray(lines, dtype=int)
    if sel.ndim != 1 or sel.size == 0 or sel.min() < 1 or sel.max() >= mean_u.size:
        raise ShapeError(f"lines: expected line numbers in [1, {mean_u.size - 1}]")
    return np.unique(sel)


def periodic_spectra(
    u: Any,
    y: Any,
    fs: float,
    *,
    period: int | None = None,
    n_transient: int | None = 1,
    lines: Sequence[int] | None = None,
    reference: Any = None,
    threshold_db: float = 10.0,
    detrend: Any = "constant",
) -> PeriodicSpectra:
    """Per-line mean spectra and noise (co)variances over the periods of a record.

    Parameters
    ----------
    u : array_like, shape (n,)
    y : array_like, shape (n,) or (n, k)
    fs : float
    period : int, optional
        Samples per period of the excitation; None: :func:`detect_period`.
    n_transient : int or None
        Leading periods dropped (default 1); None: detected from y (the leading
        periods whose difference to the next one exceeds twice the median
        difference of the later half; at least 1, at most half the periods).
    lines : sequence of int, optional
        DFT lines to keep.
    reference : array_like, shape (period,), optional
        One period of the designed excitation (e.g. the multisine as
        generated); its non-zero lines (above 1e-6 of its largest) are kept.
    threshold_db : float
        Without ``lines`` or ``reference``: keep every line whose mean measured
        input amplitude is within ``threshold_db`` of the largest (DC excluded);
        suits flat multisines, whose non-excited lines (distortion, noise) lie
        well below.
    detrend : {"constant", "linear", False}
        Applied once to the kept record (a constant does not change any line
        but DC; "linear" removes a drift, at the price of a small change of the
        low lines).

    Raises
    ------
    LengthMismatchError, NonFiniteError, SegmentLengthError
        Lengths differ, non-finite samples, no period found, or fewer than two
        periods remain.
    """
    fu, fy, settings = _period_spectra(u, y, fs, period, n_transient, detrend)
    return _line_statistics(fu, fy, settings, _select_lines(
        fu.mean(axis=0), settings["period"], lines, reference, threshold_db), lines, reference,
        threshold_db)


def _line_statistics(fu: np.ndarray, fy: np.ndarray, settings: dict[str, Any], sel: np.ndarray,
                     lines: Any, reference: Any, threshold_db: float) -> PeriodicSpectra:
    m = fu.shape[0]
    fu, fy = fu[:, sel], fy[:, :, sel]
    U, Y = fu.mean(axis=0), fy.mean(axis=1)
    du, dy = fu - U, fy - Y[:, None, :]
    var_u = (np.abs(du) ** 2).sum(axis=0) / (m - 1)
    var_y = (np.abs(dy) ** 2).sum(axis=1) / (m - 1)
    cov_yu = (dy * np.conj(du)[None]).sum(axis=1) / (m - 1)
    suu = (np.abs(fu) ** 2).sum(axis=0)
    syy = (np.abs(fy) ** 2).sum(axis=1)
    suy = (np.conj(fu)[None] * fy).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.abs(suy) ** 2 / (suu[None] * syy)
        g = Y / U[None, :]
        res = fy - g[:, None, :] * fu[None]  # (k, M, n)
        cov_g = np.einsum("imn,jmn->ijn", res, np.conj(res)) / ((m - 1) * m * np.abs(U) ** 2)
    return PeriodicSpectra(
        freq_hz=sel * settings["fs"] / settings["period"],
        lines=sel, U=U, Y=Y, var_U=var_u, var_Y=var_y, cov_YU=cov_yu,
        coherence=np.where(np.isfinite(coh), coh, np.nan),
        n_periods=m,
        settings=settings | {
            "line_selection": "given" if lines is not None else "reference"
            if reference is not None else f"within {threshold_db} dB of the largest",
        },
        cov_G=cov_g,
    )


def _fisher_p(F: np.ndarray, q: int) -> float:
    """Combined p-value of per-line F(2, 2q) statistics (Fisher's method), 1 if none."""
    if F.size == 0:
        return 1.0
    stat = 2.0 * q * np.sum(np.log1p(np.maximum(F, 0.0) / q))  # −2 Σ ln p
    return float(scipy.special.gammaincc(F.size, stat / 2.0))


def _db(power: float, ref: float) -> float | None:
    return 10.0 * math.log10(power / ref) if power > 0 and ref > 0 else None


def _nearest_mean(values: np.ndarray, at: np.ndarray, src: np.ndarray, n: int) -> np.ndarray:
    """Mean of ``values`` (k, n_src) over the n lines of ``src`` nearest to each line of ``at``."""
    n = min(n, src.size)
    pos = np.searchsorted(src, at)
    cand = np.clip(pos[:, None] + np.arange(-n, n)[None], 0, src.size - 1)
    dist = np.abs(src[cand] - at[:, None]) + 1e-3 * np.arange(2 * n)[None]  # ties: lower first
    dist[:, 1:][cand[:, 1:] == cand[:, :-1]] = np.inf  # clipped duplicates
    pick = np.take_along_axis(cand, np.argsort(dist, axis=1)[:, :n], axis=1)
    return values[:, pick].mean(axis=-1)


def _distortion(fu: np.ndarray, fy: np.ndarray, sel: np.ndarray, n_neighbors: int,
                alpha: float) -> tuple[np.ndarray | None, dict[str, Any]]:
    """BLA analysis at the detection lines (module notes): distortion variance at the
    excited lines (k, n_sel) or None, and the summary for ``settings``."""
    m, k = fu.shape[0], fy.shape[0]
    q = m - 1
    g = math.gcd(*(int(v) for v in sel))
    band = np.arange(sel.min(), sel.max() + 1)
    det = band[~np.isin(band, sel) & (band % g == 0)]
    odd, even = det[(det // g) % 2 == 1], det[(det // g) % 2 == 0]
    odd_design = bool(np.all((sel // g) % 2 == 1))
    ybar = fy.mean(axis=1)  # (k, n_all)
    var_mean = (np.abs(fy - ybar[:, None]) ** 2).sum(axis=1) / (q * m)  # σ̂²_Y / M
    power = np.abs(ybar) ** 2
    out_ref = power[:, sel].mean(axis=1)
    kinds = {"odd": odd, "even": even}
    tested = [name for name, lines in kinds.items() if lines.size]
    alpha_each = alpha / max(len(tested) * k, 1)  # Bonferroni over kinds and outputs
    per_output = []
    flag = False
    for i in range(k):
        row: dict[str, Any] = {"noise_db": _db(float(var_mean[i, sel].mean()), out_ref[i])}
        for name, lines in kinds.items():
            with np.errstate(divide="ignore", invalid="ignore"):
                F = power[i, lines] / var_mean[i, lines]  # inf: output without noise
            # below -200 dB of the output: round-off and the dropped transient, not a signal
            F[~(power[i, lines] > 1e-20 * out_ref[i])] = 0.0
            p = _fisher_p(F, q)
            ps = float(np.mean(power[i, lines] - var_mean[i, lines])) if lines.size else 0.0
            sig = bool(lines.size and p < alpha_each)
            flag |= sig
            row |= {f"{name}_db": _db(ps, out_ref[i]), f"{name}_p": p,
                    f"{name}_significant": sig}
        per_output.append(row)
    src = odd if odd_design else det
    dist_var = None
    if src.size:
        ps_src = power[:, src] - var_mean[:, src]
        with np.errstate(divide="ignore", invalid="ignore"):
            dist_var = np.maximum(_nearest_mean(ps_src, sel, src, n_neighbors), 0.0) \
                / np.abs(fu.mean(axis=0)[sel]) ** 2
    summary = {
        "odd_multisine": odd_design, "line_gcd": g, "n_odd_detection_lines": int(odd.size),
        "n_even_detection_lines": int(even.size), "alpha": alpha,
        "alpha_per_test": alpha_each, "distortion_significant": bool(flag),
        "n_neighbors": int(n_neighbors), "outputs": per_output,
        "levels": "dB relative to the mean output power of the averaged spectrum at the "
                  "excited lines",
        "distortion_power": "|Y_mean|^2 - var_Y/M at the detection lines",
        "test": "per line F(2, 2(M-1)); lines combined by Fisher's method; Bonferroni",
        "distortion_variance_from": "odd detection lines" if odd_design else
        "all detection lines",
    }
    return dist_var, summary


def estimate_periodic(
    u: Any,
    y: Any,
    fs: float,
    *,
    period: int | None = None,
    n_transient: int | None = None,
    lines: Sequence[int] | None = None,
    reference: Any = None,
    threshold_db: float = 10.0,
    detrend: Any = "constant",
    n_neighbors: int = 4,
    alpha: float = 0.01,
    input_name: str | None = None,
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
) -> FRF:
    """FRF at the excited lines of a periodic excitation, with its noise and
    nonlinear-distortion variances (best linear approximation).

    See :func:`periodic_spectra` for the parameters (here ``period=None``
    detects the period, ``n_transient=None`` the transient periods). The FRF
    carries ``response_variance`` (σ²_Ĝ of the module notes), the Hermitian
    ``output_covariance`` across outputs, ``dof = M − 1``, ``n_averages = M``,
    and ``distortion_variance`` from the non-excited lines of the band (None
    when there are none of the kind needed); every line is marked ``excited``.
    ``settings["bla"]`` holds the noise and distortion levels per output and
    the significance test at level ``alpha``; ``n_neighbors`` detection lines
    are averaged per excited line.

    Raises
    ------
    LengthMismatchError, NonFiniteError, SegmentLengthError, ShapeError
        As :func:`periodic_spectra`.

    References
    ----------
    R. Pintelon and J. Schoukens, *System Identification: A Frequency Domain
    Approach*, 2nd ed., Wiley-IEEE Press, 2012, §2.4, ch. 3–4, §7.2.

    Examples
    --------
    >>> import numpy as np, scipy.signal, frf
    >>> P, rng = 200, np.random.default_rng(1)
    >>> one = np.fft.irfft(np.r_[0, np.exp(2j * np.pi * rng.random(30)), np.zeros(70)], P)
    >>> u = np.tile(one, 8)
    >>> y = scipy.signal.lfilter([0.2], [1.0, -0.8], u) + 1e-4 * rng.standard_normal(u.size)
    >>> h = frf.estimate_periodic(u, y, 100.0)
    >>> z = np.exp(2j * np.pi * h.freq_hz / 100.0)
    >>> bool(np.allclose(h.response[0, 0], 0.2 / (1 - 0.8 / z), rtol=1e-2))
    True
    >>> h.n_averages, h.n_freq, h.settings["period"], h.settings["n_transient"]
    (7, 30, 200, 1)
    """
    fu, fy, settings = _period_spectra(u, y, fs, period, n_transient, detrend)
    sel = _select_lines(fu.mean(axis=0), settings["period"], lines, reference, threshold_db)
    ps = _line_statistics(fu, fy, settings, sel, lines, reference, threshold_db)
    dist_var, bla = _distortion(fu, fy, sel, int(n_neighbors), float(alpha))
    if bla["distortion_significant"]:
        _log.info("estimate_periodic: nonlinear distortion significant at %g", alpha)
    m = ps.n_periods
    with np.errstate(divide="ignore", invalid="ignore"):
        g = ps.Y / ps.U[None, :]
    ok = np.isfinite(g)
    g = np.where(ok, g, np.nan)
    cov = np.where(np.all(ok, axis=0)[None, None], ps.cov_G, np.nan)
    cov = np.where(np.isnan(cov) & np.all(ok, axis=0)[None, None], np.inf, cov)
    var = np.einsum("iin->in", cov).real
    names = None
    if output_names is not None:
        names = (output_names,) if isinstance(output_names, str) else tuple(output_names)
    return FRF(
        ps.freq_hz,
        g[:, None, :],
        coherence=ps.coherence[:, None, :],
        n_averages=m,
        input_names=None if input_name is None else (input_name,),
        output_names=names,
        input_units=None if input_unit is None else (input_unit,),
        output_units=output_units,
        estimator="periodic",
        settings=ps.settings | {"lines": ps.lines.tolist(), "bla": bla},
        n_independent=np.full(ps.freq_hz.size, float(m)),
        response_variance=var[:, None, :],
        excited=np.ones(ps.freq_hz.size, dtype=bool),
        output_covariance=cov,
        dof=np.full(ps.freq_hz.size, float(m - 1)),
        distortion_variance=None if dist_var is None else dist_var[:, None, :],
    )
