"""Time base: per-channel clean-up, native rate and jitter, common uniform grid.

All stamps are int64 nanoseconds; differences are taken in int64 and only converted to
float64 relative to the common start, so stamps stay exact (1 ns) through the pipeline.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from sysid.errors import LogFormatError, ParameterError
from sysid.io.messages import plain

__all__ = ["Channel", "Grid", "build_grid", "clean_channel"]

log = logging.getLogger("sysid.io")

#: A sample interval longer than this many nominal intervals is a gap.
GAP_FACTOR = 1.5
#: Stamps within this many ns of the nominal grid count as on the grid (no resampling).
ON_GRID_TOL_NS = 1000


@dataclass(frozen=True)
class Channel:
    """One cleaned signal: sorted unique int64 stamps and float64 values."""

    name: str
    t_ns: np.ndarray
    values: np.ndarray
    period_ns: float
    jitter_s: float
    where: str

    @property
    def rate_hz(self) -> float:
        return 1e9 / self.period_ns


def _nan_runs(values: np.ndarray) -> tuple[int, int, int]:
    bad = ~np.isfinite(values)
    first = int(np.argmax(bad))
    run_end = first + int(np.argmax(~bad[first:])) if not bad[first:].all() else values.size
    return int(bad.sum()), first, run_end - first


def clean_channel(name: str, t_ns: np.ndarray, values: np.ndarray, *, where: str,
                  sort: bool, warnings: list[str], stamp_cache: dict | None = None) -> Channel:
    """Sort (if allowed), drop duplicate stamps, check values, measure rate and jitter.

    Parameters
    ----------
    name : str
        Signal name (for messages).
    t_ns, values : numpy.ndarray
        int64 stamps and float64 values, same length.
    where : str
        ``"<file>: <source>"`` for error messages.
    sort : bool
        Sort out-of-order stamps (MCAP: message order is not time order).  When False,
        non-monotonic stamps are an error (a table's row order is its time order).
    warnings : list of str
        Appended to (and logged) for every repair.
    stamp_cache : dict, optional
        Shared by the calls of one load: signals that share one stamp array (the fields of
        one MCAP channel) have their stamps sorted, de-duplicated and measured once.

    Raises
    ------
    LogFormatError
        Fewer than two samples, constant or non-monotonic stamps, NaN/inf values.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values, dtype=np.float64)
    if t.shape != v.shape or t.ndim != 1:
        raise LogFormatError(f"{where}: {t.size} stamps for {v.size} values")
    if t.size < 2:
        raise LogFormatError(f"{where}: expected at least 2 samples, found {t.size}")
    if not np.isfinite(v).all():
        n, first, run = _nan_runs(v)
        raise LogFormatError(
            f"{where}: {n} NaN/inf values (first run of {run} from sample {first}); "
            f"expected finite numbers")
    key = id(t_ns)
    cached = None if stamp_cache is None else stamp_cache.get(key)
    if cached is not None and cached[0] is t_ns:  # same stamps: same repairs, same messages
        _, order, n_out, dup, t, period, jitter = cached
        if order is not None:
            v = v[order]
            _warn(warnings, f"{where}: {n_out} out-of-order samples sorted by time")
        if dup is not None:
            differ = int((v[1:][dup] != v[:-1][dup]).sum())
            _warn(warnings, f"{where}: {int(dup.sum())} samples with duplicate stamps dropped "
                            f"(first kept; {differ} with differing values)")
            v = v[np.concatenate(([True], ~dup))]
        return Channel(name, t, v, period, jitter, where)
    order, n_out, dup_kept = None, 0, None
    d = np.diff(t)
    if (d < 0).any():
        if not sort:
            k = int(np.argmax(d < 0))
            raise LogFormatError(
                f"{where}: time stamps are not monotonic (sample {k + 1} is earlier than "
                f"sample {k}); expected non-decreasing time")
        order = np.argsort(t, kind="stable")
        n_out = int((d < 0).sum())
        t = t[order]
        v = v[order]
        _warn(warnings, f"{where}: {n_out} out-of-order samples sorted by time")
        d = np.diff(t)
    dup = d == 0
    if dup.any():
        dup_kept = dup
        keep = np.concatenate(([True], ~dup))
        differ = int((v[1:][dup] != v[:-1][dup]).sum())
        _warn(warnings, f"{where}: {int(dup.sum())} samples with duplicate stamps dropped "
                        f"(first kept; {differ} with differing values)")
        t = t[keep]
        v = v[keep]
        d = np.diff(t)
    if t.size < 2 or t[-1] == t[0]:
        raise LogFormatError(
            f"{where}: time stamps are constant ({t[0]} ns); expected increasing time")
    median = float(np.median(d))
    normal = d[d <= GAP_FACTOR * median]
    # the mean of the regular intervals is the better clock estimate (a median of
    # float-rounded stamps can be off by ulps); gaps are excluded from both
    period = float(normal.mean())
    jitter = float(np.sqrt(np.mean((normal - period) ** 2)) * 1e-9)
    if stamp_cache is not None:
        stamp_cache[key] = (t_ns, order, n_out, dup_kept, t, period, jitter)
    return Channel(name, t, v, period, jitter, where)


def _warn(warnings: list[str], msg: str) -> None:
    log.warning(msg)
    warnings.append(msg)


@dataclass(frozen=True)
class Grid:
    """The common grid and the signals on it."""

    t_ns: np.ndarray
    columns: dict[str, np.ndarray]
    fs_hz: float
    method: str
    anti_alias: tuple[str, ...]
    gaps: tuple[tuple[int, int, str], ...]  # (last stamp before, first after, signal) in ns


def _gaps(ch: Channel) -> list[tuple[int, int, str]]:
    d = np.diff(ch.t_ns)
    idx = np.flatnonzero(d > GAP_FACTOR * ch.period_ns)
    return [(int(ch.t_ns[i]), int(ch.t_ns[i + 1]), ch.name) for i in idx]


def _lowpass(ch: Channel, fs_target: float) -> np.ndarray:
    """Zero-phase Butterworth low-pass at 0.4 * fs_target, per contiguous piece."""
    from scipy import signal as sps

    fs = ch.rate_hz
    sos = sps.butter(8, 0.4 * fs_target, fs=fs, output="sos")
    out = ch.values.copy()
    d = np.diff(ch.t_ns)
    cuts = np.concatenate(([0], np.flatnonzero(d > GAP_FACTOR * ch.period_ns) + 1,
                           [ch.t_ns.size]))
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if b - a > 3 * 2 * sos.shape[0]:
            out[a:b] = sps.sosfiltfilt(sos, ch.values[a:b])
    return out


def build_grid(channels: list[Channel], *, rate_hz: float | None, where: str,
               warnings: list[str]) -> Grid:
    """Put the channels on one uniform grid over the span all of them cover.

    Without resampling when every channel has the very same stamps and those lie on a
    uniform grid within 1 µs (values and stamps are then passed through exactly).  Otherwise
    linear interpolation onto ``start + round(k * 1e9 / fs)`` ns, after a zero-phase
    anti-alias low-pass for channels faster than 1.2 × the target rate; grid points inside
    a gap of any channel are dropped (never interpolated across).

    The target rate is ``rate_hz`` or, by default, the native rate; if the channels' native
    rates differ by more than 0.1 %, the slowest one (faster channels are low-passed).
    """
    rates = np.array([c.rate_hz for c in channels])
    if rate_hz is not None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ParameterError(f"rate_hz must be a positive number, got {plain(rate_hz)}")
        fs = float(rate_hz)
    else:
        fs = float(rates.min())
        if rates.max() > rates.min() * 1.001:
            _warn(warnings, f"{where}: native rates differ "
                            f"({', '.join(f'{c.name} {c.rate_hz:.6g} Hz' for c in channels)}); "
                            f"grid at the slowest, {fs:.6g} Hz")
    start = max(int(c.t_ns[0]) for c in channels)
    end = min(int(c.t_ns[-1]) for c in channels)
    if end <= start:
        raise LogFormatError(
            f"{where}: the signals do not overlap in time "
            f"({', '.join(f'{c.name} [{c.t_ns[0]}, {c.t_ns[-1]}] ns' for c in channels)})")
    gaps = [g for c in channels for g in _gaps(c) if g[1] > start and g[0] < end]

    # pass-through: identical stamps on a uniform grid at the requested rate
    first = channels[0]
    lo, hi = np.searchsorted(first.t_ns, [start, end], side="left")
    t_ref = first.t_ns[lo:hi + 1]
    period = first.period_ns
    same = all(
        np.array_equal(c.t_ns[np.searchsorted(c.t_ns, start):np.searchsorted(c.t_ns, end) + 1],
                       t_ref) for c in channels[1:])
    if same and t_ref.size >= 2:
        d = np.diff(t_ref)
        normal = d[d <= GAP_FACTOR * period]
        on_grid = normal.size > 0 and np.abs(normal - period).max() <= ON_GRID_TOL_NS
        rate_ok = rate_hz is None or abs(1e9 / period - fs) <= 1e-9 * fs
        if on_grid and rate_ok:
            cols = {}
            for c in channels:
                a = np.searchsorted(c.t_ns, start)
                cols[c.name] = c.values[a:a + t_ref.size]
            return Grid(t_ref, cols, 1e9 / period, "none", (), tuple(gaps))

    n = int(np.floor((end - start) * fs / 1e9 + 1e-9)) + 1
    k = np.arange(n, dtype=np.int64)
    t_grid = start + np.round(k * (1e9 / fs)).astype(np.int64)
    keep = np.ones(n, dtype=bool)
    for g0, g1, _ in gaps:
        keep &= ~((t_grid > g0) & (t_grid < g1))
    t_grid = t_grid[keep]
    if t_grid.size < 2:
        raise LogFormatError(f"{where}: fewer than 2 grid points outside gaps")
    rel = (t_grid - start).astype(np.float64)
    cols = {}
    aa = []
    for c in channels:
        vals = c.values
        if c.rate_hz > 1.2 * fs:
            vals = _lowpass(c, fs)
            aa.append(c.name)
        cols[c.name] = np.interp(rel, (c.t_ns - start).astype(np.float64), vals)
    if aa:
        _warn(warnings, f"{where}: anti-alias low-pass (0.4 fs) applied to {aa} before "
                        f"resampling to {fs:g} Hz")
    return Grid(t_grid, cols, fs, "linear", tuple(aa), tuple(gaps))
