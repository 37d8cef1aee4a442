"""Frequency grids: the log-spaced output grid and the nperseg trade-off.

Resolution, lowest usable frequency and averages
------------------------------------------------
With ``nperseg`` samples per segment at ``fs``:

* the bin spacing is ``Δf = fs / nperseg``;
* a frequency is only usable a few bins above DC, ``f_min ≈ min_bins · Δf``
  (the Hann main lobe is ±2 bins wide, so ``min_bins = 4`` by default);
* a record of n samples gives ``K = 1 + (n − nperseg) // (nperseg − noverlap)``
  segments and ``n_d ≤ K`` independent averages (:mod:`frf.uncertainty`),
  and the random error falls as ``1 / sqrt(n_d)``.

A sweep starting at 0.01 Hz at 1 kHz therefore wants ``nperseg ≥ 4 · 1000 / 0.01
= 400 000`` samples: a 10-minute sweep then yields one or two segments, too few
averages for coherence or error bounds. The way out is to average over
frequency instead of time: take long segments (for a sweep, the whole record
with ``window="boxcar"``, since any taper would suppress the start and end of
the sweep, i.e. its lowest and highest frequencies) and merge neighbouring bins
on a log-spaced grid (:func:`merge_log`). At 0.01 Hz few bins are merged and
the resolution is the finest the record allows; at 20 Hz hundreds of bins are
merged and n_d is large. :func:`segment_plan` makes these numbers explicit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from frf.errors import SegmentLengthError, ShapeError
from frf.uncertainty import effective_averages, effective_bins, random_error

__all__ = [
    "DEFAULT_NPERSEG_DIVISOR", "DEFAULT_NPERSEG_MIN", "SegmentPlan", "default_nperseg",
    "log_grid", "merge_log", "segment_plan",
]

#: :func:`default_nperseg` aims at the record over this divisor (about 15 Hann
#: segments at 50 % overlap: coherence and error bounds from many averages).
DEFAULT_NPERSEG_DIVISOR = 8
#: Shortest default segment, samples: scipy's own default ``nperseg`` of ``welch``/``csd``.
DEFAULT_NPERSEG_MIN = 256


def default_nperseg(n_samples: int) -> int:
    """The segment :func:`frf.estimate` uses when no ``nperseg`` is given.

    The power of two nearest to ``n_samples / DEFAULT_NPERSEG_DIVISOR`` (eight
    segments' length, i.e. about 15 segments at 50 % overlap), at least
    :data:`DEFAULT_NPERSEG_MIN` (scipy's default) and at most the record. It is a
    generic Welch choice for broadband excitation; a slow sweep wants longer
    segments (``sysid.estimate`` takes a third of the record) and
    :func:`segment_plan` shows the trade-off for a given lowest frequency.

    Parameters
    ----------
    n_samples : int
        Samples in the record.

    Returns
    -------
    int

    Examples
    --------
    >>> default_nperseg(60_000), default_nperseg(4096), default_nperseg(1000), default_nperseg(100)
    (8192, 512, 256, 100)
    """
    n = int(n_samples)
    target = max(n / DEFAULT_NPERSEG_DIVISOR, 1.0)
    nearest = 1 << max(0, round(math.log2(target)))
    return min(n, max(DEFAULT_NPERSEG_MIN, nearest))


def log_grid(f_min_hz: float, f_max_hz: float, points_per_decade: float) -> np.ndarray:
    """Log-spaced centre frequencies from f_min_hz to at most f_max_hz.

    >>> log_grid(1.0, 100.0, 2).round(3).tolist()
    [1.0, 3.162, 10.0, 31.623, 100.0]
    """
    if not (f_min_hz > 0 and f_max_hz >= f_min_hz and points_per_decade > 0):
        raise ShapeError(
            f"log_grid: need 0 < f_min_hz <= f_max_hz and points_per_decade > 0, got "
            f"{f_min_hz}, {f_max_hz}, {points_per_decade}"
        )
    n = int(math.floor(math.log10(f_max_hz / f_min_hz) * points_per_decade + 1e-9)) + 1
    return f_min_hz * 10.0 ** (np.arange(n) / points_per_decade)


def merge_log(
    spectra: Any,
    points_per_decade: float,
    *,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
) -> Any:
    """Average neighbouring bins of :class:`frf.spectral.Spectra` onto a log grid.

    Bin k is assigned to the log-grid point nearest to it in log frequency
    (points ``f_min_hz · 10^(j / points_per_decade)``); the auto and cross
    spectra of the bins assigned to one point are averaged and the point is
    placed at the mean frequency of its bins. Points with no bin are left out,
    so below the frequency where the grid becomes finer than the DFT spacing the
    result is the linear grid itself. DC is never part of a log grid.

    ``n_independent`` of a merged point is the time-average n_d times the
    equivalent number of independent bins among the m merged
    (:func:`frf.uncertainty.effective_bins`, which accounts for the window's
    bin-to-bin correlation). Averaging spectra across m bins assumes the FRF
    is nearly constant across them: choose ``points_per_decade`` so that
    ``10^(1/points_per_decade) − 1`` is well below the relative bandwidth of the
    sharpest resonance (≈ 2ζ).

    Returns
    -------
    Spectra
        On the merged grid; ``bins_merged`` says how many bins each point holds.
    """
    f = spectra.freq_hz
    lo = f[f > 0][0] if f_min_hz is None else float(f_min_hz)
    hi = f[-1] if f_max_hz is None else float(f_max_hz)
    if not (lo > 0 and hi >= lo and points_per_decade > 0):
        raise ShapeError(
            f"merge_log: need 0 < f_min_hz <= f_max_hz and points_per_decade > 0, got "
            f"{lo}, {hi}, {points_per_decade}"
        )
    keep = np.flatnonzero((f > 0) & (f >= lo * 10 ** (-0.5 / points_per_decade))
                          & (f <= hi))
    if keep.size == 0:
        raise ShapeError(f"merge_log: no bin in [{lo}, {hi}] Hz")
    band = np.floor(np.log10(f[keep] / lo) * points_per_decade + 0.5).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(band) != 0])
    counts = np.diff(np.r_[starts, keep.size])
    idx = keep[starts]

    def avg(a: np.ndarray) -> np.ndarray:
        return np.add.reduceat(a[..., keep], starts - 0, axis=-1) / counts

    n_bins = np.array([effective_bins(int(m), spectra.bin_rho2) for m in counts])
    n_time = spectra.n_independent[idx]
    settings = dict(spectra.settings)
    settings.update(
        {"grid": "log", "points_per_decade": float(points_per_decade), "f_min_hz": float(lo),
         "f_max_hz": float(hi)}
    )
    return replace(
        spectra,
        freq_hz=avg(f),
        G_uu=avg(spectra.G_uu),
        G_yy=avg(spectra.G_yy),
        G_uy=avg(spectra.G_uy),
        n_independent=n_time * n_bins,
        bins_merged=(spectra.bins_merged[idx] * counts).astype(int),
        settings=settings,
    )


@dataclass(frozen=True)
class SegmentPlan:
    """What a choice of ``nperseg`` buys on a record (see the module notes).

    Attributes
    ----------
    nperseg, noverlap : int
    resolution_hz : float
        Bin spacing ``fs / nperseg``.
    lowest_usable_hz : float
        ``min_bins · resolution_hz``.
    n_segments : int
        Segments K in the record.
    n_independent : float
        Equivalent independent averages n_d (overlap counted).
    record_s : float
        Record length in seconds.
    """

    fs: float
    n_samples: int
    nperseg: int
    noverlap: int
    window: str
    resolution_hz: float
    lowest_usable_hz: float
    n_segments: int
    n_independent: float
    record_s: float

    def relative_error(self, coherence: float) -> float:
        """Bendat & Piersol magnitude error (and phase std in rad) at this coherence."""
        return float(random_error(coherence, self.n_independent))

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary including the error at γ² = 0.9 and 0.99."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["rel_error_at_coherence_0.9"] = self.relative_error(0.9)
        out["rel_error_at_coherence_0.99"] = self.relative_error(0.99)
        return out


def get_window(window: Any, n: int) -> np.ndarray:
    """``scipy.signal.get_window(window, n)``: the DFT-even ("periodic") window of length n.

    The Hann window, every estimator's default, is built here with scipy's own arithmetic
    (``general_cosine`` with a = (0.5, 0.5) over ``linspace(-π, π, n + 1)``, the last
    point dropped), so it equals scipy's to the bit; any other window comes from scipy.
    Why not always scipy: importing ``scipy.signal`` loads the whole package and
    ``scipy.stats`` with it, ≈ 0.4 s, the largest single import of ``sysid fit``, which
    needs nothing else from it.

    >>> import scipy.signal
    >>> bool(np.array_equal(get_window("hann", 1000), scipy.signal.get_window("hann", 1000)))
    True
    """
    if window == "hann" and int(n) == n and n > 1:
        fac = np.linspace(-np.pi, np.pi, int(n) + 1)
        w = np.zeros(int(n) + 1)
        for k, a in enumerate((0.5, 0.5)):
            w += a * np.cos(k * fac)
        return w[:-1]
    import scipy.signal

    return scipy.signal.get_window(window, n)


def segment_plan(
    n_samples: int,
    fs: float,
    *,
    f_min_hz: float | None = None,
    nperseg: int | None = None,
    n_averages: int | None = None,
    overlap: float = 0.5,
    window: str = "hann",
    min_bins: float = 4.0,
) -> SegmentPlan:
    """Make the nperseg / resolution / averages trade-off explicit.

    Give exactly one of ``f_min_hz`` (the lowest frequency that must be usable,
    nperseg = ceil(min_bins · fs / f_min_hz)), ``nperseg``, or ``n_averages``
    (the largest nperseg that still gives that many segments).

    Raises
    ------
    SegmentLengthError
        The record is too short for the request; the message says how long it
        would have to be.

    Examples
    --------
    >>> p = segment_plan(300_000, 1000.0, f_min_hz=0.01)   # 5 min, from 0.01 Hz
    Traceback (most recent call last):
    ...
    frf.errors.SegmentLengthError: f_min_hz = 0.01 Hz needs nperseg >= 400000 ...
    >>> p = segment_plan(600_000, 1000.0, f_min_hz=0.1)
    >>> p.nperseg, p.resolution_hz, p.n_segments
    (40000, 0.025, 29)
    """
    given = [v is not None for v in (f_min_hz, nperseg, n_averages)]
    if sum(given) != 1:
        raise ShapeError("segment_plan: give exactly one of f_min_hz, nperseg, n_averages")
    if not 0.0 <= overlap < 1.0:
        raise ShapeError(f"segment_plan: overlap must be in [0, 1), got {overlap}")
    n = int(n_samples)
    if f_min_hz is not None:
        nperseg = int(math.ceil(min_bins * fs / f_min_hz))
        if nperseg > n:
            raise SegmentLengthError(
                f"f_min_hz = {f_min_hz:g} Hz needs nperseg >= {nperseg} ({nperseg / fs:g} s) "
                f"but the record has {n} samples ({n / fs:g} s); use one segment "
                f"(window='boxcar') and a log grid (points_per_decade) instead"
            )
    elif n_averages is not None:
        k = int(n_averages)
        nperseg = int(math.floor(n / (1.0 + (k - 1) * (1.0 - overlap))))
        while nperseg > 2 and 1 + (n - nperseg) // (nperseg - int(overlap * nperseg)) < k:
            nperseg -= 1
    assert nperseg is not None
    if nperseg < 2 or nperseg > n:
        raise SegmentLengthError(f"nperseg = {nperseg} does not fit a record of {n} samples")
    noverlap = int(overlap * nperseg)
    step = nperseg - noverlap
    k = 1 + (n - nperseg) // step
    w = get_window(window, nperseg)
    return SegmentPlan(
        fs=float(fs),
        n_samples=n,
        nperseg=nperseg,
        noverlap=noverlap,
        window=window,
        resolution_hz=fs / nperseg,
        lowest_usable_hz=min_bins * fs / nperseg,
        n_segments=k,
        n_independent=effective_averages(w, noverlap, k),
        record_s=n / fs,
    )
