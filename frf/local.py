"""What the local estimators of one record share: its DFTs, its windows, pooled noise.

The Local Polynomial Method (:mod:`frf.lpm`) and the Local Rational Method
(:mod:`frf.lrm`) both take one DFT of the whole record (no window, no segments) and
solve, at each line k of a band, a small regression over the 2n + 1 lines k − n … k + n.
:func:`record_windows` forms those windows; :func:`pooled` sums a per-window quantity
over the disjoint windows k + j(2n + 1) that share no line with it, whose residuals are
independent (Pintelon, Schoukens, Vandersteen, Barbé, MSSP 24 (2010), part I, §4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft

from frf.errors import ShapeError
from frf.inputs import as_record

__all__ = ["RecordDFT", "RecordWindows", "pooled", "pooled_sum", "record_dft", "record_windows"]


@dataclass(frozen=True, eq=False)
class RecordWindows:
    """A record's DFTs and the windows of 2n + 1 lines around every line of a band.

    Attributes
    ----------
    fs : float
        Sampling rate, Hz.
    n_fft : int
        Samples in the record (the DFT's length: f = line · fs / n_fft).
    U : ndarray, shape (n_lines,)
        The input's DFT.
    centres : ndarray of int, shape (n_c,)
        The lines with a full window in the band.
    Yw : ndarray, shape (k, n_c, 2n + 1)
        The outputs' DFT over each window.
    others : ndarray, shape (n_o, n_lines)
        The DFTs of further inputs that a noise regression takes out.
    """

    fs: float
    n_fft: int
    U: np.ndarray
    centres: np.ndarray
    Yw: np.ndarray
    others: np.ndarray

    @property
    def noise_inputs(self) -> np.ndarray:
        """The input's DFT and the further inputs' (1 + n_o, n_lines)."""
        return np.vstack([self.U[None], self.others])


@dataclass(frozen=True, eq=False)
class RecordDFT:
    """One record's DFTs, for several local estimates of the same record.

    A record of a length with a large prime factor (150001 samples: 3 · 31 · 1613) has a
    DFT 15 times slower than one of 150000 (1 ms); an estimate and the noise estimates of
    one closed-loop record read it three times. :func:`record_dft` makes it once.

    Attributes
    ----------
    U : ndarray, shape (n_lines,)
        The input's DFT.
    V : ndarray, shape (k, n_lines)
        The outputs' DFTs.
    others : ndarray, shape (n_o, n_lines)
        The further inputs' DFTs.
    """

    U: np.ndarray
    V: np.ndarray
    others: np.ndarray


def _signals(x: np.ndarray, Y: np.ndarray, o: np.ndarray | None) -> list[np.ndarray]:
    """The record's signals as columns: the input, the outputs, the further inputs."""
    return [x[:, None], Y] + ([] if o is None else [o])


def _dft(x: np.ndarray, Y: np.ndarray, o: np.ndarray | None) -> RecordDFT:
    Uo = np.zeros((0, x.size // 2 + 1), dtype=complex) if o is None \
        else scipy.fft.rfft(o, axis=0).T
    return RecordDFT(scipy.fft.rfft(x), scipy.fft.rfft(Y, axis=0).T, Uo)


def _others(others: Any, N: int, who: str) -> np.ndarray | None:
    if others is None:
        return None
    o = np.asarray(others, dtype=float)
    o = o[:, None] if o.ndim == 1 else o
    if o.ndim != 2 or o.shape[0] != N or not np.all(np.isfinite(o)):
        raise ShapeError(f"{who}: noise_inputs: expected finite (n,) or (n, m) "
                         f"with n = {N} samples, got shape {np.shape(others)}")
    return o


def record_dft(u: Any, y: Any, fs: float, others: Any = None,
               who: str = "local polynomial") -> RecordDFT:
    """The DFTs of a record (input ``u``, outputs ``y``, further inputs ``others``) that
    :func:`record_windows` and the local estimators take as ``dft``.

    Examples
    --------
    >>> import numpy as np
    >>> u, y = np.sin(np.arange(1000.0)), np.zeros(1000)
    >>> dft = record_dft(u, y, 100.0)
    >>> w = record_windows(u, y, 100.0, (1.0, 10.0), 3, dft=dft)
    >>> bool(np.array_equal(w.U, dft.U)), w.Yw.shape
    (True, (1, 91, 7))
    """
    x, Y, _ = as_record(u, y, fs)
    return _dft(x, Y, _others(others, x.size, who))


def _check_dft(dft: RecordDFT, x: np.ndarray, Y: np.ndarray, o: np.ndarray | None,
               who: str) -> None:
    """``dft`` is of this record: its lines' count, its signals' count, and each signal's DC
    line against the signal's sum (to rounding), so that a record's DFTs are not taken for
    another's (another output, a differenced copy)."""
    want = (x.size // 2 + 1, Y.shape[1], 0 if o is None else o.shape[1])
    got = (dft.U.size, dft.V.shape[0], dft.others.shape[0])
    if got != want:
        raise ShapeError(f"{who}: dft: not the DFTs of this record (lines, outputs, further "
                         f"inputs {got} against {want})")
    cols = _signals(x, Y, o)
    sums = np.concatenate([np.sum(c, axis=0) for c in cols])
    scale = np.concatenate([np.sum(np.abs(c), axis=0) for c in cols])
    dc = np.concatenate([dft.U[:1], dft.V[:, 0], dft.others[:, 0]]).real
    if not np.all(np.abs(dc - sums) <= 1e-9 * np.maximum(scale, 1e-300)):
        raise ShapeError(f"{who}: dft: not the DFTs of this record (a DC line differs from "
                         "its signal's sum)")


def record_windows(u: Any, y: Any, fs: float, band: Any, n: int, others: Any = None,
                   who: str = "local polynomial", dft: RecordDFT | None = None
                   ) -> RecordWindows:
    """The record's DFTs and the windows of 2n + 1 lines around every line of the band.

    ``band`` (f_lo, f_hi) in Hz or None (every line with a full window, DC excluded);
    ``others`` further inputs (n,) or (n, m); ``who`` names the estimator in errors;
    ``dft`` the record's DFTs from :func:`record_dft` of the same ``u``, ``y`` and
    ``others`` (else they are made here).

    Raises
    ------
    ShapeError
        ``others`` is not (n,) or (n, m) and finite, no line of the band has a full
        window, or ``dft`` is not of this record.

    Examples
    --------
    >>> import numpy as np
    >>> w = record_windows(np.sin(np.arange(1000.0)), np.zeros(1000), 100.0, (1.0, 10.0), 3)
    >>> w.Yw.shape, int(w.centres[0]), int(w.centres[-1])
    ((1, 91, 7), 10, 100)
    """
    x, Y, fs_ = as_record(u, y, fs)  # (n,), (n, k)
    N = x.size
    o = _others(others, N, who)
    if dft is None:
        dft = _dft(x, Y, o)
    else:
        _check_dft(dft, x, Y, o, who)
    U, V, Uo = dft.U, dft.V, dft.others  # (n_lines,), (k, n_lines), (n_o, n_lines)
    k_lo, k_hi = n + 1, U.size - 1 - n
    if band is not None:
        k_lo = max(k_lo, math.ceil(float(band[0]) * N / fs_))
        k_hi = min(k_hi, math.floor(float(band[1]) * N / fs_))
    if k_hi < k_lo:
        raise ShapeError(f"{who}: no line of the band {band} Hz has a full window "
                         f"of {2 * n + 1} lines (record {N / fs_:.4g} s, {U.size} lines)")
    centres = np.arange(k_lo, k_hi + 1)
    r = np.arange(-n, n + 1)
    return RecordWindows(fs_, N, U, centres, V[:, centres[:, None] + r[None, :]], Uo)


def pooled_sum(X: np.ndarray, windows: int, step: int) -> np.ndarray:
    """Σ_j X[..., c + j·step] over the ``windows`` disjoint windows centred on each c.

    Windows that would leave the band are left out of the sum (fewer terms at its edges).

    Examples
    --------
    >>> pooled_sum(np.arange(6.0), 3, 2).tolist()
    [2.0, 4.0, 6.0, 9.0, 6.0, 8.0]
    """
    n_c = X.shape[-1]
    half = windows // 2
    total = np.zeros_like(X)
    for j in range(-half, half + 1):
        lo, hi = max(0, -j * step), min(n_c, n_c - j * step)
        if hi <= lo:
            continue
        total[..., lo:hi] += X[..., lo + j * step:hi + j * step]
    return total


def pooled(R: np.ndarray, q: np.ndarray, windows: int, step: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """Σ̂ pooled over disjoint windows (lines k + j·step), and its degrees of freedom per line.

    ``R`` (k, k, n_c): each window's residual sums of squares and cross products; ``q``
    (n_c,): their degrees of freedom. Σ̂ = Σ_j R_j / Σ_j q_j over the pooled windows.

    Examples
    --------
    >>> R = np.full((1, 1, 5), 4.0)
    >>> sigma, dof = pooled(R, np.full(5, 2.0), 3, 1)
    >>> sigma[0, 0].tolist(), dof.tolist()
    ([2.0, 2.0, 2.0, 2.0, 2.0], [4.0, 6.0, 6.0, 6.0, 4.0])
    """
    n_c = R.shape[-1]
    q = np.broadcast_to(np.asarray(q, dtype=float), (n_c,))
    total = pooled_sum(R, windows, step)
    count = pooled_sum(np.array(q), windows, step)
    return total / np.maximum(count, 1), np.maximum(count, 1)
