"""ASAM MDF4 files through :mod:`asammdf` (optional extra ``steering-sysid[mdf]``).

Only the mapped channels are read, each with its own time base; the common raster is made by
:func:`sysid.io.timebase.build_grid` (never the union of all time bases in the file).
"""

from __future__ import annotations

import os
import zlib
from typing import Any

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.limits import Budget, InflateLimit, inflate_limit
from sysid.io.raw import RawLog, RawSignal, time_to_ns
from sysid.io.signal_map import SignalMap

__all__ = ["check_group", "open_mdf", "read_mdf"]

#: asammdf's block types of deflate-compressed DZ blocks (plain and transposed).
_DEFLATE = (1, 2)
#: ... and of zstd-compressed ones (MDF 4.2).
_ZSTD = (5, 6)
#: Inflate DZ blocks in pieces of this many bytes.
_PIECE = 1 << 20


def _inflates_to(data: bytes, bound: int) -> int:
    """Bytes a zlib stream inflates to, counted in pieces; stops past ``bound``."""
    dec = zlib.decompressobj()
    got = 0
    piece = dec.decompress(data, _PIECE)
    while piece:
        got += len(piece)
        if got > bound or dec.eof:
            break
        piece = dec.decompress(dec.unconsumed_tail, _PIECE)
    return got


def _zstd_inflates_to(data: bytes, bound: int) -> int:
    """Bytes a zstd frame inflates to, counted in pieces; stops past ``bound``."""
    import zstandard

    got = 0
    try:
        with zstandard.ZstdDecompressor().stream_reader(data) as reader:
            while got <= bound:
                piece = reader.read(_PIECE)
                if not piece:
                    break
                got += len(piece)
    except zstandard.ZstdError:
        return got  # corrupt: asammdf reports it
    return got


def check_group(mdf: Any, index: int, budget: Budget, path: str) -> None:
    """Check the data blocks of channel group ``index`` before asammdf reads any.

    Each block's declared original size (a DZ block's ``dz_org_data_length``) must be within
    the per-part limit and all of them within the file's; a deflate or zstd DZ block is
    inflated in pieces (nothing kept) to prove that it gives no more than it declares (lz4
    DZ blocks are bounded by their declared size only); the group's records
    (cycles x record size) count against the limit too.

    Raises
    ------
    LogFormatError
        A block or the group over the limit, or a DZ block inflating past its header.
    """
    grp = mdf.groups[index]
    cg = grp.channel_group
    records = int(getattr(cg, "cycles_nr", 0)) * int(getattr(cg, "samples_byte_nr", 0) +
                                                      getattr(cg, "invalidation_bytes_nr", 0))
    budget.limit.check_part(f"channel group {index} ({cg.cycles_nr} records)", records)
    for info in list(grp.data_blocks):
        size = int(info.original_size or 0)
        what = f"data block at byte {info.address} of channel group {index}"
        budget.add_bytes(what, size)
        if info.block_type in (*_DEFLATE, *_ZSTD) and info.compressed_size:
            with open(path, "rb") as f:
                f.seek(info.address)
                data = f.read(int(info.compressed_size))
            deflate = info.block_type in _DEFLATE
            got = _inflates_to(data, size) if deflate else _zstd_inflates_to(data, size)
            if got > size:
                raise LogFormatError(f"{path}: {what} (DZ, {'deflate' if deflate else 'zstd'})"
                                     f" inflates past the {size} bytes its header declares; "
                                     f"refused")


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


def read_mdf(path: str | os.PathLike, smap: SignalMap,
             limit: InflateLimit | None = None) -> RawLog:
    """Read the mapped channels of an MF4 file.

    Raises
    ------
    MissingSignalError
        Channel absent (lists the channels present).
    LogFormatError
        Unreadable file; asammdf not installed; a data block over the inflate limit
        (``limit``, default :func:`sysid.io.limits.inflate_limit`; :func:`check_group`).
    """
    path = os.fspath(path)
    budget = Budget(limit if limit is not None else inflate_limit(path))
    checked: set[int] = set()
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
            for group, _ in mdf.channels_db[s.source][:1]:
                if group not in checked:
                    checked.add(group)
                    check_group(mdf, group, budget, path)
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
