"""The :class:`Recording`: named signals on one uniform time grid, with their provenance.

Every loader in :mod:`sysid.io` returns a :class:`Recording`; the estimators consume only
this object.  The signals are a pandas DataFrame whose index is the time in seconds from
the first common sample (float64); the exact absolute time of every row is kept as int64
nanoseconds in :attr:`Recording.time_ns` and the start in
:attr:`RecordingMetadata.start_time_ns`, so no stamp is lost to float64 epoch seconds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import LogFormatError

__all__ = [
    "CANONICAL_UNITS",
    "FrozenDict",
    "Gap",
    "Recording",
    "RecordingMetadata",
]

#: SI unit of every canonical signal name (paper section II: rad, rad/s, Nm).
CANONICAL_UNITS: Mapping[str, str] = {
    "M_mot": "N*m",
    "theta_p": "rad",
    "omega_p": "rad/s",
    "M_tb": "N*m",
    "theta_p_ref": "rad",
    "omega_s": "rad/s",
    "theta_s": "rad",
    "M_d": "N*m",
    "M_arm": "N*m",
    "M_tb_ref": "N*m",
}


class FrozenDict(Mapping):
    """A read-only, hashable-free, picklable mapping (unlike ``types.MappingProxyType``).

    >>> d = FrozenDict({"a": 1})
    >>> d["a"], len(d), dict(d)
    (1, 1, {'a': 1})
    """

    __slots__ = ("_data",)

    def __init__(self, data: Mapping | None = None) -> None:
        object.__setattr__(self, "_data", dict(data or {}))

    def __getitem__(self, key: Any) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenDict({self._data!r})"

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("FrozenDict is read-only")

    def __reduce__(self):
        return (FrozenDict, (self._data,))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self.items()) == dict(other.items())

    __hash__ = None  # type: ignore[assignment]


def _freeze(obj: Any) -> Any:
    """Deep-freeze JSON-like data: dicts become :class:`FrozenDict`, lists tuples."""
    if isinstance(obj, Mapping):
        return FrozenDict({k: _freeze(v) for k, v in obj.items()})
    if isinstance(obj, list | tuple):
        return tuple(_freeze(v) for v in obj)
    return obj


def _thaw(obj: Any) -> Any:
    """Inverse of :func:`_freeze` (JSON-safe plain dicts and lists)."""
    if isinstance(obj, Mapping):
        return {k: _thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [_thaw(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


@dataclass(frozen=True)
class Gap:
    """A stretch without samples of at least one signal; no value is interpolated across it.

    Attributes
    ----------
    start_s, end_s : float
        Time of the last sample before and the first sample after the gap, in seconds on
        the recording's index (seconds from :attr:`RecordingMetadata.start_time_ns`).
    signal : str
        The signal whose samples are missing.
    """

    start_s: float
    end_s: float
    signal: str

    @property
    def duration_s(self) -> float:
        """Length of the gap in seconds."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class RecordingMetadata:
    """What a :class:`Recording` is and how it was made.  All mappings are read-only.

    Attributes
    ----------
    system : str or None
        ``"epas"`` or ``"ffb"`` (from the file's ``steering-sysid`` metadata or the caller).
    experiment : str or None
        ``"open_loop"`` or ``"closed_loop"``.
    controller : Mapping or None
        JSON-safe controller spec (``sysid.controllers.from_spec`` builds it); closed loop only.
    i_mot : float or None
        Motor-to-pinion gear ratio stated in the file.
    source : str
        The file read (absolute path).
    format : str
        ``"mcap"``, ``"csv"``, ``"parquet"``, ``"mat"``, ``"mat73"`` or ``"mdf"``.
    time_source : str
        The time stamp used: ``"log_time"``, ``"publish_time"``, ``"header"``, a column or
        variable name, or ``"fs"`` when the grid was built from a sample rate.
    start_time_ns : int
        Absolute time of the first row (index 0.0) in integer nanoseconds, exact.
    fs_hz : float
        Rate of the uniform grid of :attr:`Recording.signals`.
    native_rate_hz, jitter_s : Mapping[str, float]
        Per signal: rate from the median sample interval, and the RMS deviation of the
        sample intervals from that median, in seconds (0.0 for a perfect clock).
    n_samples : Mapping[str, int]
        Per signal: samples read after sorting and duplicate removal.
    gaps : tuple of Gap
        Stretches without samples (the grid has no rows there).
    resampling : Mapping
        What was done to reach the grid: ``method`` (``"none"`` or ``"linear"``),
        ``anti_alias`` (signals low-pass filtered before decimation), target rate.
    units : Mapping[str, str]
        SI unit per signal.
    sources : Mapping[str, str]
        The signal map entry each signal was read from.
    warnings : tuple of str
        Everything the loader noticed and repaired (also logged).
    file_metadata : Mapping[str, str]
        The raw ``steering-sysid`` metadata record (or other file-level metadata).
    generator : str or None
        The command line that made the file, if recorded.
    """

    source: str
    format: str
    time_source: str
    start_time_ns: int
    fs_hz: float
    system: str | None = None
    experiment: str | None = None
    controller: Mapping | None = None
    i_mot: float | None = None
    native_rate_hz: Mapping[str, float] = field(default_factory=FrozenDict)
    jitter_s: Mapping[str, float] = field(default_factory=FrozenDict)
    n_samples: Mapping[str, int] = field(default_factory=FrozenDict)
    gaps: tuple[Gap, ...] = ()
    resampling: Mapping[str, Any] = field(default_factory=FrozenDict)
    units: Mapping[str, str] = field(default_factory=FrozenDict)
    sources: Mapping[str, str] = field(default_factory=FrozenDict)
    warnings: tuple[str, ...] = ()
    file_metadata: Mapping[str, str] = field(default_factory=FrozenDict)
    generator: str | None = None

    def __post_init__(self) -> None:
        for name in ("native_rate_hz", "jitter_s", "n_samples", "resampling", "units",
                     "sources", "file_metadata"):
            object.__setattr__(self, name, _freeze(getattr(self, name)))
        if self.controller is not None:
            object.__setattr__(self, "controller", _freeze(self.controller))
        object.__setattr__(self, "gaps", tuple(self.gaps))
        object.__setattr__(self, "warnings", tuple(self.warnings))
        object.__setattr__(self, "start_time_ns", int(self.start_time_ns))
        if not (math.isfinite(self.fs_hz) and self.fs_hz > 0):
            raise LogFormatError(f"{self.source}: grid rate must be positive, got {self.fs_hz}")

    @property
    def jitter(self) -> Mapping[str, float]:
        """Alias of :attr:`jitter_s`."""
        return self.jitter_s

    def controller_spec(self) -> dict | None:
        """The controller spec as a plain (mutable) dict, ready for ``from_spec``."""
        return None if self.controller is None else _thaw(self.controller)

    def summary(self) -> dict:
        """JSON-safe dict of every field."""
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "gaps":
                value = [{"start_s": g.start_s, "end_s": g.end_s, "signal": g.signal}
                         for g in value]
            out[name] = _thaw(value)
        json.dumps(out)  # proves it is JSON-safe
        return out


@dataclass(frozen=True, eq=False, init=False)
class Recording:
    """Named signals in SI units on one uniform time grid, with metadata.

    Parameters
    ----------
    signals : pandas.DataFrame
        float64 columns named by canonical signal (``M_mot``, ``theta_p``, ...); index the
        time in seconds from the first sample (float64, strictly increasing).  Rows are absent
        inside gaps.  The frame is copied; :attr:`signals` hands out copy-on-write views, so
        nothing a caller does changes the recording.
    metadata : RecordingMetadata
    time_ns : numpy.ndarray, optional
        Absolute int64 nanosecond stamp of every row.  Derived from the index and
        ``metadata.start_time_ns`` when omitted.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from sysid.recording import Recording, RecordingMetadata
    >>> t = np.arange(5) * 1e-3
    >>> md = RecordingMetadata(source="x", format="csv", time_source="fs",
    ...                        start_time_ns=0, fs_hz=1000.0)
    >>> rec = Recording(pd.DataFrame({"M_mot": np.ones(5)}, index=t), md)
    >>> rec.fs, len(rec.slice(0.001, 0.003).signals)
    (1000.0, 2)
    """

    _signals: pd.DataFrame
    metadata: RecordingMetadata
    time_ns: np.ndarray | None = None

    def __init__(self, signals: pd.DataFrame, metadata: RecordingMetadata,
                 time_ns: np.ndarray | None = None) -> None:
        object.__setattr__(self, "_signals", signals)
        object.__setattr__(self, "metadata", metadata)
        object.__setattr__(self, "time_ns", time_ns)
        self._validate()

    def _validate(self) -> None:
        if not isinstance(self.metadata, RecordingMetadata):
            raise TypeError("metadata must be a RecordingMetadata")
        df = self._signals
        if not isinstance(df, pd.DataFrame):
            raise TypeError("signals must be a pandas DataFrame")
        # pandas >= 3 is copy-on-write: this shallow copy is independent of the caller's frame
        # (no data copied unless someone writes to either)
        df = df.astype(np.float64)
        df.index = pd.Index(np.asarray(df.index, dtype=np.float64), name="time_s")
        if len(set(df.columns)) != len(df.columns):
            raise LogFormatError(
                f"{self.metadata.source}: duplicate signal names {list(df.columns)}")
        idx = df.index.to_numpy()
        if idx.size > 1 and not np.all(np.diff(idx) > 0):
            raise LogFormatError(f"{self.metadata.source}: time index is not strictly increasing")
        object.__setattr__(self, "_signals", df)
        if self.time_ns is None:
            tns = self.metadata.start_time_ns + np.round(idx * 1e9).astype(np.int64)
        else:
            tns = np.array(self.time_ns, dtype=np.int64, copy=True)
            if tns.shape != idx.shape:
                raise LogFormatError(
                    f"{self.metadata.source}: {tns.size} stamps for {idx.size} rows")
        tns.flags.writeable = False
        object.__setattr__(self, "time_ns", tns)

    @property
    def signals(self) -> pd.DataFrame:
        """The signals (a copy-on-write copy; changing it leaves the recording intact)."""
        return self._signals.copy(deep=False)

    @property
    def fs(self) -> float:
        """Sample rate of the grid in Hz."""
        return self.metadata.fs_hz

    @property
    def names(self) -> tuple[str, ...]:
        """The signal names, in column order."""
        return tuple(self._signals.columns)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last row plus one sample interval."""
        idx = self._signals.index
        return float(idx[-1] - idx[0]) + 1.0 / self.fs if len(idx) else 0.0

    def __len__(self) -> int:
        return len(self._signals)

    def __getitem__(self, name: str) -> np.ndarray:
        """One signal as a read-only numpy array."""
        arr = self._signals[name].to_numpy(copy=True)
        arr.flags.writeable = False
        return arr

    def _take(self, mask: np.ndarray, extra_warning: str | None = None) -> Recording:
        md = self.metadata
        if extra_warning:
            md = replace(md, warnings=md.warnings + (extra_warning,))
        return Recording(self._signals.loc[mask], md, self.time_ns[mask])

    def slice(self, t0: float | None = None, t1: float | None = None) -> Recording:
        """Rows with ``t0 <= t < t1`` (seconds on the index), as a new Recording.

        The index keeps its origin (``metadata.start_time_ns``), so the absolute time of a
        row is unchanged; gaps outside the slice are dropped from the metadata.
        """
        idx = self._signals.index.to_numpy()
        lo = -np.inf if t0 is None else float(t0)
        hi = np.inf if t1 is None else float(t1)
        mask = (idx >= lo) & (idx < hi)
        gaps = tuple(g for g in self.metadata.gaps if g.end_s > lo and g.start_s < hi)
        rec = self._take(mask)
        return Recording(rec._signals, replace(rec.metadata, gaps=gaps), rec.time_ns)

    def segments(self, min_duration_s: float = 0.0) -> list[Recording]:
        """Split at gaps (index steps longer than 1.5 sample intervals).

        Returns the contiguous pieces, each a Recording on the same index origin, dropping
        pieces shorter than ``min_duration_s``.
        """
        idx = self._signals.index.to_numpy()
        if idx.size == 0:
            return []
        step = np.diff(self.time_ns)
        breaks = np.flatnonzero(step > 1.5e9 / self.fs) + 1
        bounds = np.concatenate(([0], breaks, [idx.size]))
        out = []
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            if (b - a) / self.fs < min_duration_s:
                continue
            mask = np.zeros(idx.size, dtype=bool)
            mask[a:b] = True
            lo, hi = idx[a], idx[b - 1]
            piece = self._take(mask)
            gaps = tuple(g for g in self.metadata.gaps if g.end_s > lo and g.start_s < hi)
            out.append(Recording(piece._signals, replace(piece.metadata, gaps=gaps),
                                 piece.time_ns))
        return out

    def __repr__(self) -> str:
        md = self.metadata
        return (f"Recording({md.source!r}, {len(self)} rows at {self.fs:g} Hz, "
                f"signals={list(self.names)}, system={md.system!r}, "
                f"experiment={md.experiment!r})")
