"""Period-synchronous averaging for periodic excitation (multisines).

With an excitation that repeats every ``period`` samples and a record of M
periods (after dropping ``n_transient`` leading periods in which the system
has not reached its periodic steady state), each period m gives DFT spectra
``U_m[k]``, ``Y_m[k]`` (``rfft / period``) without leakage. At the excited lines

* the FRF is the ratio of the averaged spectra, Ĝ = Ȳ / Ū;
* the noise (co)variances follow from the spread over periods,
  σ²_U = Σ|U_m − Ū|² / (M − 1), σ²_Y likewise, σ²_YU = Σ (Y_m − Ȳ) conj(U_m − Ū) / (M − 1);
* the variance of Ĝ is, to first order (Pintelon & Schoukens, *System
  Identification*, 2nd ed., §2.4 and §7.2),
  σ²_Ĝ = |Ĝ|² / M · (σ²_Y/|Ȳ|² + σ²_U/|Ū|² − 2 Re(σ²_YU / (Ȳ conj(Ū)))).

The coherence is the usual one over the M periods taken as rectangular-window
segments, |Σ conj(U_m) Y_m|² / (Σ|U_m|² Σ|Y_m|²).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.fft

from frf.errors import LengthMismatchError, SegmentLengthError, ShapeError
from frf.frequency_response import FRF
from frf.inputs import as_input, as_outputs, check_finite, check_fs, detrender

__all__ = ["PeriodicSpectra", "estimate_periodic", "periodic_spectra"]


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

    @property
    def snr_u_db(self) -> np.ndarray:
        """Input signal-to-noise ratio of the averaged spectrum, ``10 log10(M |Ū|² / σ²_U)``."""
        with np.errstate(divide="ignore"):
            return 10.0 * np.log10(self.n_periods * np.abs(self.U) ** 2 / self.var_U)


def _excited_lines(U: np.ndarray, threshold_db: float) -> np.ndarray:
    mag = np.abs(U)
    mag[0] = 0.0  # never DC
    return np.flatnonzero(mag >= mag.max() * 10.0 ** (-threshold_db / 20.0))


def periodic_spectra(
    u: Any,
    y: Any,
    fs: float,
    *,
    period: int,
    n_transient: int = 1,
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
    period : int
        Samples per period of the excitation.
    n_transient : int
        Leading periods dropped (default 1).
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
        Lengths differ, non-finite samples, or fewer than two periods remain.
    """
    ua = as_input(u, "u")
    ya = as_outputs(y, "y")
    if ya.shape[0] != ua.size:
        raise LengthMismatchError(f"u has {ua.size} samples but y has {ya.shape[0]}")
    fs_ = check_fs(fs)
    check_finite(ua, "u")
    check_finite(ya, "y")
    if isinstance(period, bool) or not isinstance(period, numbers.Integral) or period < 2:
        raise SegmentLengthError(f"period: expected an integer >= 2 samples, got {period!r}")
    if isinstance(n_transient, bool) or not isinstance(n_transient, numbers.Integral) \
            or n_transient < 0:
        raise SegmentLengthError(f"n_transient: expected an integer >= 0, got {n_transient!r}")
    total = ua.size // period
    m = total - int(n_transient)
    if m < 2:
        raise SegmentLengthError(
            f"{ua.size} samples hold {total} periods of {period}; after dropping "
            f"{n_transient} transient period(s) fewer than 2 remain"
        )
    start, stop = int(n_transient) * period, total * period
    k = ya.shape[1]
    det = detrender(detrend, stop - start)
    uu = det(ua[start:stop]).reshape(m, period)
    yy = det(np.ascontiguousarray(ya[start:stop].T)).reshape(k, m, period)
    fu = scipy.fft.rfft(uu, axis=-1) / period  # (m, n_lines_all)
    fy = scipy.fft.rfft(yy, axis=-1) / period  # (k, m, n_lines_all)
    mean_u = fu.mean(axis=0)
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
    elif lines is None:
        sel = _excited_lines(mean_u, threshold_db)
    else:
        sel = np.asarray(lines, dtype=int)
        if sel.ndim != 1 or sel.size == 0 or sel.min() < 1 or sel.max() >= mean_u.size:
            raise ShapeError(f"lines: expected line numbers in [1, {mean_u.size - 1}]")
        sel = np.unique(sel)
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
    return PeriodicSpectra(
        freq_hz=sel * fs_ / period,
        lines=sel,
        U=U,
        Y=Y,
        var_U=var_u,
        var_Y=var_y,
        cov_YU=cov_yu,
        coherence=np.where(np.isfinite(coh), coh, np.nan),
        n_periods=m,
        settings={
            "fs": fs_,
            "period": int(period),
            "n_transient": int(n_transient),
            "n_periods_total": int(total),
            "tail_samples_unused": int(ua.size - stop),
            "detrend": detrend if isinstance(detrend, str) or detrend in (False, None)
            else "callable",
            "line_selection": "given" if lines is not None else "reference"
            if reference is not None else f"within {threshold_db} dB of the largest",
            "resolution_hz": fs_ / period,
        },
    )


def estimate_periodic(
    u: Any,
    y: Any,
    fs: float,
    *,
    period: int,
    n_transient: int = 1,
    lines: Sequence[int] | None = None,
    reference: Any = None,
    threshold_db: float = 10.0,
    detrend: Any = "constant",
    input_name: str | None = None,
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
) -> FRF:
    """FRF at the excited lines of a periodic excitation, with its noise variance.

    See :func:`periodic_spectra` for the parameters. The FRF's
    ``response_variance`` is σ²_Ĝ of the module notes, ``n_averages`` the number
    of periods averaged; every returned line is marked ``excited``.

    Examples
    --------
    >>> import numpy as np, scipy.signal, frf
    >>> P, rng = 200, np.random.default_rng(1)
    >>> one = np.fft.irfft(np.r_[0, np.exp(2j * np.pi * rng.random(30)), np.zeros(70)], P)
    >>> u = np.tile(one, 8)
    >>> y = scipy.signal.lfilter([0.2], [1.0, -0.8], u) + 1e-4 * rng.standard_normal(u.size)
    >>> h = frf.estimate_periodic(u, y, 100.0, period=P)
    >>> z = np.exp(2j * np.pi * h.freq_hz / 100.0)
    >>> bool(np.allclose(h.response[0, 0], 0.2 / (1 - 0.8 / z), rtol=1e-2))
    True
    >>> h.n_averages, h.n_freq
    (7, 30)
    """
    ps = periodic_spectra(
        u, y, fs, period=period, n_transient=n_transient, lines=lines, reference=reference,
        threshold_db=threshold_db, detrend=detrend,
    )
    m = ps.n_periods
    with np.errstate(divide="ignore", invalid="ignore"):
        g = ps.Y / ps.U[None, :]
        rel = (
            ps.var_Y / np.abs(ps.Y) ** 2
            + ps.var_U[None] / np.abs(ps.U[None]) ** 2
            - 2.0 * np.real(ps.cov_YU / (ps.Y * np.conj(ps.U[None])))
        )
        var = np.abs(g) ** 2 * np.maximum(rel, 0.0) / m
    g = np.where(np.isfinite(g), g, np.nan)
    var = np.where(np.isfinite(g), np.where(np.isfinite(var), var, np.inf), np.nan)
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
        settings=ps.settings | {"lines": ps.lines.tolist()},
        n_independent=np.full(ps.freq_hz.size, float(m)),
        response_variance=var[:, None, :],
        excited=np.ones(ps.freq_hz.size, dtype=bool),
    )
