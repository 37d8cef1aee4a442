"""The intermediate every format reader returns: mapped signals with their own stamps."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from sysid.errors import LogFormatError

__all__ = ["RawLog", "RawSignal", "parse_project_metadata", "uniform_stamps"]

#: Name of the project's metadata record in MCAP files (docs/architecture.md).
METADATA_NAME = "steering-sysid"

#: Unit strings a file may state, with the factor to SI.
UNIT_TO_SI = {
    "rad": 1.0, "rad/s": 1.0, "Nm": 1.0, "N m": 1.0, "N·m": 1.0,
    "deg": math.pi / 180.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0,
    "mNm": 1e-3, "m": 1.0, "m/s": 1.0, "N": 1.0, "V": 1.0, "A": 1.0,
    "N*m": 1.0, "N.m": 1.0, "Nm/s": 1.0, "rad s^-1": 1.0, "1/s": 1.0, "s^-1": 1.0,
    "mN*m": 1e-3, "mN.m": 1e-3, "deg s^-1": math.pi / 180.0, "rev/min": 2.0 * math.pi / 60.0,
}


@dataclass
class RawSignal:
    """One mapped signal as read: raw stamps (int64 ns) and SI values."""

    t_ns: np.ndarray
    values: np.ndarray
    source: str


@dataclass
class RawLog:
    """What a format reader hands to the time-base stage."""

    format: str
    signals: dict[str, RawSignal]
    time_source: str
    sort: bool
    file_metadata: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    fast_path: dict[str, bool] = field(default_factory=dict)


def uniform_stamps(n: int, fs: float, start_ns: int = 0) -> np.ndarray:
    """``start + round(k * 1e9 / fs)`` for k < n, int64 ns."""
    return start_ns + np.round(np.arange(n, dtype=np.float64) * (1e9 / fs)).astype(np.int64)


def parse_project_metadata(md: dict[str, str], where: str) -> dict:
    """Typed fields of a ``steering-sysid`` metadata record.

    Returns a dict with system, experiment, i_mot (float or None), controller (dict or
    None), units (dict), generator.

    Raises
    ------
    LogFormatError
        A field that is present but malformed (i_mot not a number, controller/units not JSON).
    """
    out: dict = {"system": md.get("system") or None, "experiment": md.get("experiment") or None,
                 "generator": md.get("generator") or None, "i_mot": None, "controller": None,
                 "units": {}}
    if md.get("i_mot"):
        try:
            out["i_mot"] = float(md["i_mot"])
        except ValueError:
            raise LogFormatError(f"{where}: metadata i_mot={md['i_mot']!r}; expected a "
                                 f"number") from None
    for key in ("controller", "units"):
        text = md.get(key)
        if text:
            try:
                val = json.loads(text)
            except ValueError:
                raise LogFormatError(f"{where}: metadata {key} is not JSON: "
                                     f"{text[:60]!r}") from None
            if not isinstance(val, dict):
                raise LogFormatError(f"{where}: metadata {key} must be a JSON object")
            out[key] = val
    if out["controller"] is not None and out["experiment"] is None:
        out["experiment"] = "closed_loop"
    return out


#: Column / variable names the default map accepts as the time base, in order.
DEFAULT_TIME_NAMES = ("time", "t", "time_s", "Time", "timestamp", "time_ns", "log_time")


def default_time_scale(name: str) -> float:
    """Seconds per unit implied by a time column's name (``*_ns``, ``*_us``, ``*_ms``)."""
    low = name.lower()
    for suffix, scale in (("_ns", 1e-9), ("_us", 1e-6), ("_ms", 1e-3)):
        if low.endswith(suffix):
            return scale
    return 1e-9 if low == "log_time" else 1.0


def time_to_ns(values: np.ndarray, scale: float, where: str) -> np.ndarray:
    """Convert a time vector (``scale`` seconds per unit) to int64 ns.

    Integer vectors whose unit is a whole number of ns are converted exactly in int64; float
    vectors are rounded after scaling (float64 resolves 0.24 µs at epoch seconds, far better
    for relative time).  datetime64 vectors are taken as they are.
    """
    v = np.asarray(values)
    if v.dtype.kind == "M":
        return v.astype("datetime64[ns]").view(np.int64)
    if v.dtype.kind in "iu":
        factor = scale * 1e9
        if abs(factor - round(factor)) < 1e-9 and round(factor) >= 1:
            return v.astype(np.int64) * int(round(factor))
        v = v.astype(np.float64)
    if v.dtype.kind not in "f":
        raise LogFormatError(f"{where}: time values of type {v.dtype}; expected numbers")
    v = v.astype(np.float64)
    if not np.isfinite(v).all():
        raise LogFormatError(f"{where}: time has NaN/inf entries; expected finite stamps")
    ns = v * (scale * 1e9)
    if np.abs(ns).max(initial=0) > 9.2e18:
        raise LogFormatError(f"{where}: time values overflow int64 ns")
    return np.round(ns).astype(np.int64)


def pick(arr: np.ndarray, index: int | None, where: str, n_expected: int | None = None):
    """A 1-D float64 signal from an array: vectors as they are, ``[i]`` picks a row/column.

    For a 2-D array the index runs along the short axis (``Acceleration[0]`` of a 3 × N
    array is its first row); with ``n_expected`` the long axis must have that length.
    """
    a = np.asarray(arr)
    if a.dtype.kind not in "fiub":
        raise LogFormatError(f"{where}: holds {a.dtype} data; expected numbers")
    a = np.squeeze(a)
    if a.ndim == 0:
        raise LogFormatError(f"{where}: is a scalar; expected a signal vector")
    if index is None:
        if a.ndim != 1:
            raise LogFormatError(f"{where}: has shape {np.shape(arr)}; pick a row/column with "
                                 f"[i] in the signal map")
        out = a
    else:
        if a.ndim != 2:
            raise LogFormatError(f"{where}: has shape {np.shape(arr)}; [i] needs a 2-D array")
        long_axis = 1 if a.shape[1] >= a.shape[0] else 0
        if index >= a.shape[1 - long_axis]:
            raise LogFormatError(f"{where}: index [{index}] out of range for shape {a.shape}")
        out = a[index] if long_axis == 1 else a[:, index]
    out = np.asarray(out, dtype=np.float64)
    if n_expected is not None and out.size != n_expected:
        raise LogFormatError(f"{where}: {out.size} samples; expected {n_expected} like the "
                             f"time base")
    return out
