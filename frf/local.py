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

__all__ = ["RecordWindows", "pooled", "pooled_sum", "record_windows"]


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


def record_windows(u: Any, y: Any, fs: float, band: Any, n: int, others: Any = None,
                   who: str = "local polynomial") -> RecordWindows:
    """The record's DFTs and the windows of 2n + 1 lines around every line of the band.

    ``band`` (f_lo, f_hi) in Hz or None (every line with a full window, DC excluded);
    ``others`` further inputs (n,) or (n, m); ``who`` names the estimator in errors.

    Raises
    ------
    ShapeError
        ``others`` is not (n,) or (n, m) and finite, or no line of the band has a full
        window.

    Examples
    --------
    >>> import numpy as np
    >>> w = record_windows(np.sin(np.arange(1000.0)), np.zeros(1000), 100.0, (1.0, 10.0), 3)
    >>> w.Yw.shape, int(w.centres[0]), int(w.centres[-1])
    ((1, 91, 7), 10, 100)
    """
    x, Y, fs_ = as_record(u, y, fs)  # (n,), (n, k)
    N = x.size
    U = scipy.fft.rfft(x)
    if others is None:
        Uo = np.zeros((0, U.size), dtype=complex)
    else:
        o = np.asarray(others, dtype=float)
        o = o[:, None] if o.ndim == 1 else o
        if o.ndim != 2 or o.shape[0] != N or not np.all(np.isfinite(o)):
            raise ShapeError(f"{who}: noise_inputs: expected finite (n,) or (n, m) "
                             f"with n = {N} samples, got shape {np.shape(others)}")
        Uo = scipy.fft.rfft(o, axis=0).T
    V = scipy.fft.rfft(Y, axis=0).T  # (k, n_lines)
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
