"""The intermediate every format reader returns: mapped signals with their own stamps."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from sysid.errors import LogFormatError

__all__ = ["RawLog", "RawSignal", "parse_project_metadata", "uniform_stamps"]

#: Name of the project's metadata record in MCAP files (DESIGN.md).
METADATA_NAME = "steering-sysid"

#: Unit strings a file may state, with the factor to SI.
UNIT_TO_SI = {
    "rad": 1.0, "rad/s": 1.0, "Nm": 1.0, "N m": 1.0, "N·m": 1.0,
    "deg": math.pi / 180.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0,
    "mNm": 1e-3, "m": 1.0, "m/s": 1.0, "N": 1.0, "V": 1.0, "A": 1.0,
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
