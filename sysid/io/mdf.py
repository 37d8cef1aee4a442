"""ASAM MDF4 files through :mod:`asammdf` (optional extra ``steering-sysid[mdf]``).

Only the mapped channels are read, each with its own time base; the common raster is made by
:func:`sysid.io.timebase.build_grid` (never the union of all time bases in the file).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.raw import RawLog, RawSignal, time_to_ns
from sysid.io.signal_map import SignalMap

__all__ = ["open_mdf", "read_mdf"]


def open_mdf(path: str) -> Any:
    """The file as an ``asammdf.MDF``; a LogFormatError when asammdf is missing or the file
    is not MDF (the one opening of the loader and of ``sysid map``)."""
    try:
        from asammdf import MDF
    except ImportError:
        raise LogFormatError(f"{path}: MDF4 needs asammdf (pip install "
                             f"'steering-sysid[mdf]')") from None
    try:
        return MDF(path)
    except Exception as exc:  # asammdf raises MdfException, struct.error, ...
        raise LogFormatError(f"{path}: not a readable MDF file ({type(exc).__name__}: "
                             f"{exc})") from None


def read_mdf(path: str | os.PathLike, smap: SignalMap) -> RawLog:
    """Read the mapped channels of an MF4 file.

    Raises
    ------
    MissingSignalError
        Channel absent (lists the channels present).
    LogFormatError
        Unreadable file; asammdf not installed.
    """
    path = os.fspath(path)
    if smap.fs is not None or smap.time is not None:
        raise SignalMapError(f"{path}: MDF channels carry their own time base; drop time/fs "
                             f"from the signal map")
    mdf = open_mdf(path)
    try:
        names = sorted(mdf.channels_db)
        start_ns = 0
        try:
            start_ns = int(mdf.header.start_time.timestamp() * 1e6) * 1000
        except (AttributeError, OverflowError, OSError, ValueError):
            start_ns = 0
        signals = {}
        for s in smap.specs:
            if s.source not in mdf.channels_db:
                if smap.is_default:
                    continue
                raise MissingSignalError(
                    f"{path}: signal {s.name!r}: channel {s.source!r} not in the file; it "
                    f"has {', '.join(names[:60])}")
            sig = mdf.get(s.source, raw=False)
            v = np.asarray(sig.samples)
            if v.dtype.kind not in "fiub" or v.ndim != 1:
                raise LogFormatError(f"{path}: channel {s.source!r} holds {v.dtype} "
                                     f"{v.shape}; expected a numeric signal")
            t = start_ns + time_to_ns(np.asarray(sig.timestamps, dtype=np.float64), 1.0,
                                      f"{path}: time of {s.source!r}")
            signals[s.name] = RawSignal(t, s.apply(v.astype(np.float64)), s.source)
        if not signals:
            raise MissingSignalError(f"{path}: none of the canonical signals is a channel; "
                                     f"the file has {', '.join(names[:60])}; pass a signal "
                                     f"map (draft one with: sysid map {path})")
    finally:
        mdf.close()
    return RawLog("mdf", signals, "mdf", sort=True)
