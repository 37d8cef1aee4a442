"""``load`` and ``load_many``: any supported log file to a :class:`~sysid.recording.Recording`."""

from __future__ import annotations

import logging
import os
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sysid.errors import (
    LogFormatError,
    NotARegularFileError,
    ParameterError,
    SignalMapError,
    SysidError,
)
from sysid.io.limits import InflateLimit, inflate_limit
from sysid.io.mcap_load import mark_pool_worker
from sysid.io.messages import (
    after_truncation,
    one_line,
    one_line_error,
    plain,
    truncation_note,
)
from sysid.io.raw import UNIT_TO_SI, RawLog, parse_project_metadata
from sysid.io.regular import check_regular
from sysid.io.signal_map import SignalMap, parse_signal_map, unit_of
from sysid.io.timebase import build_grid, clean_channel
from sysid.progress import Progress
from sysid.recording import Gap, Recording, RecordingMetadata

__all__ = ["detect_format", "load", "load_many"]

log = logging.getLogger("sysid.io")

_HDF5 = b"\x89HDF\r\n\x1a\n"


def detect_format(path: str | os.PathLike) -> str:
    """Format of a log file from its first bytes, then its suffix.

    Returns one of ``"mcap"``, ``"mat"``, ``"mat73"``, ``"mdf"``, ``"parquet"``, ``"csv"``.

    Raises
    ------
    LogFormatError
        Missing, empty or unrecognised file.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(1024)
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read ({exc.strerror})") from None
    if not head:
        raise LogFormatError(f"{p}: empty file; expected a log (MCAP, CSV, Parquet, MAT, MF4)")
    if head.startswith(b"\x89MCAP"):
        return "mcap"
    if head.startswith(b"MATLAB"):
        return "mat73" if head[512:520] == _HDF5 else "mat"
    if head.startswith(b"MDF     ") or head.startswith(b"UnFinMF"):
        return "mdf"
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(_HDF5):
        return "mat73"
    suffix = p.suffix.lower()
    if suffix == ".mcap":
        raise LogFormatError(f"{p}: suffix .mcap but no MCAP magic; file corrupt or not MCAP")
    if suffix in (".csv", ".txt", ".tsv", ".dat"):
        return "csv"
    if suffix == ".mat":
        return "mat"  # v4 files have no text header
    if suffix in (".mf4", ".mdf"):
        return "mdf"
    if suffix in (".parquet", ".pq"):
        raise LogFormatError(f"{p}: suffix {suffix} but no Parquet magic")
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        raise LogFormatError(
            f"{p}: unknown format (suffix {suffix!r}, first bytes {head[:8]!r}); expected "
            f"MCAP, CSV, Parquet, MAT v5/v7.3 or MF4") from None
    return "csv"


def _read_raw(path: str, fmt: str, smap: SignalMap, time_source: str,
              limit: InflateLimit) -> RawLog:
    if fmt == "mcap":
        from sysid.io.mcap_load import read_mcap

        return read_mcap(path, smap, time_source, limit)
    if fmt in ("csv", "parquet"):
        from sysid.io.tabular import read_table

        return read_table(path, smap, fmt, limit)
    if fmt in ("mat", "mat73"):
        from sysid.io.matlab import read_mat

        return read_mat(path, smap, fmt, limit)
    if fmt == "mdf":
        from sysid.io.mdf import read_mdf

        return read_mdf(path, smap, limit)
    raise LogFormatError(f"{path}: unsupported format {fmt!r}")


def _to_si(raw: RawLog, smap: SignalMap, units_md: dict, where: str, warnings: list) -> dict:
    """Apply the file's stated units where the map does not state a scale (map wins)."""
    units = {}
    for name, sig in raw.signals.items():
        try:
            spec = smap[name]
        except KeyError:
            spec = None
        stated = units_md.get(name)
        explicit = spec is not None and (spec.scale != 1.0 or spec.offset != 0.0
                                         or spec.unit is not None)
        si = unit_of(spec) if spec is not None else ""
        if stated and not explicit and stated != si:
            factor = UNIT_TO_SI.get(stated)
            if factor is None:
                msg = (f"{where}: {name} stated in unknown unit {stated!r}; kept as is "
                       f"(give scale in the signal map)")
                log.warning(msg)
                warnings.append(msg)
                si = stated
            elif factor != 1.0:
                sig.values = sig.values * factor
                msg = f"{where}: {name} converted from {stated} to SI (x{factor:.9g})"
                log.info(msg)
                warnings.append(msg)
        units[name] = si
    return units


def load(path: str | os.PathLike, signals: Any = None, *, rate_hz: float | None = None,
         time_source: str = "log_time", max_inflate_bytes: int | str | None = None
         ) -> Recording:
    """Load a log file into a :class:`~sysid.recording.Recording`.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP, CSV (``,``/``;``/tab separated, decimal point or comma), Parquet, MATLAB .mat
        (v5 and v7.3) or ASAM MDF4 file; the format is detected from the content.
    signals : dict, str, os.PathLike, sequence of str or None
        Signal map (format in docs/architecture.md), a TOML file holding one, a list of
        canonical names from the default map, or None for the default map (the project's
        own layouts; signals absent from the file are skipped).
    rate_hz : float, optional
        Rate of the output grid.  Default: the native rate (no resampling when all signals
        share one uniform clock; values and stamps then pass through exactly).
    time_source : {"log_time", "publish_time", "header"}
        MCAP stamp to use; ``time``/``fs`` in the signal map take precedence for other formats.
    max_inflate_bytes : int or str, optional
        Most bytes any part of the file (MCAP chunk, MAT variable, HDF5 dataset, Parquet
        column chunk, MDF4 data block) and the whole file may inflate to, e.g. ``"2G"``.
        Default: the environment variable ``SYSID_MAX_INFLATE``, else
        ``max(64 x file size, 256 MiB)`` (:mod:`sysid.io.limits`).

    Returns
    -------
    Recording
        Signals in SI units on a uniform grid over the span every signal covers, rows absent in
        gaps; metadata with the file's ``steering-sysid`` record, rates, jitter, gaps,
        resampling and every repair made.

    Raises
    ------
    LogFormatError
        Empty, truncated beyond recovery, corrupt or unknown file; NaN values; constant or
        non-monotonic time; signals that never overlap; a part that declares or inflates to
        more than the inflate limit; an HDF5 dataset stored outside the file (external
        storage, external link, virtual dataset).  After the recovery of a truncated file,
        every error names the truncation first.
    MissingSignalError
        A mapped topic, field, column or variable is absent (the message lists what exists).
    SignalMapError
        A malformed signal map.

    References
    ----------
    Signal names and SI units are those of the paper's plant model, section II-A, eq. (1)
    (plant dynamics) and eq. (2) (state space: u = M_mot, d = [M_arm, M_d],
    y = [ωs, θp, ωp, M_tb]); the logs are the sine-sweep experiments of section II-B.

    Examples
    --------
    >>> import sysid.io, pathlib, tempfile, numpy as np
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = p.write_text("time;theta_p\\n0,000;0,5\\n0,001;0,25\\n0,002;0,0\\n")
    >>> rec = sysid.io.load(p)
    >>> rec.fs, rec.signals["theta_p"].tolist()
    (1000.0, [0.5, 0.25, 0.0])
    """
    path = os.path.abspath(os.fspath(path))
    try:  # before anything opens it: a FIFO would block, /dev/zero never end
        check_regular(path)
    except NotARegularFileError:
        raise
    except OSError:  # missing or unreadable: the format's detection says so, as before
        pass
    smap = parse_signal_map(signals)
    if rate_hz is not None:
        try:
            rate_hz = float(rate_hz)
        except (TypeError, ValueError):
            raise ParameterError(f"rate_hz must be a number, got {plain(rate_hz)}") from None
    fmt = detect_format(path)
    if fmt != "mcap" and time_source != "log_time":
        raise SignalMapError(f"{path}: time_source={time_source!r} applies to MCAP files; "
                             f"for {fmt} name the time column with time = ... in the map")
    limit = inflate_limit(path, max_inflate_bytes)
    try:
        raw = _read_raw(path, fmt, smap, time_source, limit)
    except SysidError as exc:
        raise one_line_error(exc) from None
    except (MemoryError, RecursionError) as exc:
        raise LogFormatError(f"{path}: cannot be read ({type(exc).__name__}); corrupt "
                             f"length fields?") from None
    except (ValueError, KeyError, IndexError, TypeError, OSError, EOFError, OverflowError,
            UnicodeDecodeError, AttributeError, RuntimeError, ArithmeticError, LookupError,
            zlib.error, struct.error) as exc:
        # parsers of the container formats raise these on corrupt bytes
        raise LogFormatError(f"{path}: corrupt or unreadable {fmt} file "
                             f"({one_line(f'{type(exc).__name__}: {exc}')})") from None
    try:
        return assemble(path, raw, smap, rate_hz)
    except SysidError as exc:
        new = after_truncation(exc, path, truncation_note(raw.warnings, path))
        raise one_line_error(new) from None


def assemble(path: str, raw: RawLog, smap: SignalMap, rate_hz: float | None) -> Recording:
    """Clean every channel, build the common grid, and wrap it in a Recording."""
    warnings = list(raw.warnings)
    md = parse_project_metadata(raw.file_metadata, path)
    units = _to_si(raw, smap, md["units"], path, warnings)
    stamps: dict = {}  # fields of one channel share their stamps: clean those once
    channels = [clean_channel(name, s.t_ns, s.values, where=f"{path}: {name} ({s.source})",
                              sort=raw.sort, warnings=warnings, stamp_cache=stamps)
                for name, s in raw.signals.items()]
    grid = build_grid(channels, rate_hz=rate_hz, where=path, warnings=warnings)
    start = int(grid.t_ns[0])
    index = (grid.t_ns - start) / 1e9
    # no copy: the frame takes the grid's arrays (pandas >= 3 is copy-on-write, so nothing a
    # caller does to a frame it gets from the Recording reaches them)
    df = pd.DataFrame(grid.columns, index=index, copy=False)
    gaps = tuple(Gap((g0 - start) / 1e9, (g1 - start) / 1e9, name)
                 for g0, g1, name in grid.gaps)
    metadata = RecordingMetadata(
        source=path, format=raw.format, time_source=raw.time_source, start_time_ns=start,
        fs_hz=grid.fs_hz, system=md["system"], experiment=md["experiment"],
        controller=md["controller"], i_mot=md["i_mot"],
        native_rate_hz={c.name: c.rate_hz for c in channels},
        jitter_s={c.name: c.jitter_s for c in channels},
        n_samples={c.name: int(c.t_ns.size) for c in channels},
        gaps=gaps,
        resampling={"method": grid.method, "fs_hz": grid.fs_hz,
                    "anti_alias": list(grid.anti_alias),
                    "span_ns": [start, int(grid.t_ns[-1])]},
        units=units, sources={n: s.source for n, s in raw.signals.items()},
        warnings=tuple(warnings), file_metadata=raw.file_metadata, generator=md["generator"])
    return Recording(df, metadata, grid.t_ns)


#: ``load_many`` uses worker processes only for at least this many bytes in total.
PARALLEL_MIN_TOTAL_BYTES = 4 << 20


def _total_bytes(paths) -> int:
    total = 0
    for p in paths:
        try:
            total += os.path.getsize(p)
        except OSError:
            pass  # reported by load()
    return total


def _load_one(args):
    path, signals, rate_hz, time_source, max_inflate_bytes = args
    return load(path, signals, rate_hz=rate_hz, time_source=time_source,
                max_inflate_bytes=max_inflate_bytes)


def load_many(paths: Sequence[str | os.PathLike], signals: Any = None, *,
              rate_hz: float | None = None, time_source: str = "log_time",
              max_workers: int | None = None, progress: bool | None = None,
              max_inflate_bytes: int | str | None = None) -> list[Recording]:
    """Load several files with one progress bar (stderr, terminals only).

    Files are read in worker processes when there are several files, more than one CPU and at
    least 4 MB in total (the MCAP decode is CPU bound and holds the GIL); results come back in
    input order.

    Parameters
    ----------
    paths : sequence of paths
    signals, rate_hz, time_source, max_inflate_bytes
        As for :func:`load`, applied to every file.
    max_workers : int, optional
        Worker processes (default: CPUs, at most the number of files, 1 for small inputs;
        1 loads in-process).
    progress : bool, optional
        Force the progress bar on or off (default: on when stderr is a terminal).

    Returns
    -------
    list of Recording

    Raises
    ------
    The first error of :func:`load`, in input order.
    """
    paths = [os.fspath(p) for p in paths]
    smap = parse_signal_map(signals)  # fail early, once
    jobs = [(p, smap, rate_hz, time_source, max_inflate_bytes) for p in paths]
    workers = max_workers or min(len(paths), os.cpu_count() or 1)
    if max_workers is None and _total_bytes(paths) < PARALLEL_MIN_TOTAL_BYTES:
        workers = 1  # worker start-up and pickling back would cost more than they save
    out: list[Recording] = []
    with Progress(len(paths), "loading", enabled=progress) as bar:
        if workers <= 1 or len(paths) <= 1:
            for job in jobs:
                out.append(_load_one(job))
                bar.advance(label=os.path.basename(job[0]))
            return out
        import concurrent.futures as cf
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                    initializer=mark_pool_worker) as ex:
            futures = [ex.submit(_load_one, job) for job in jobs]
            for fut in cf.as_completed(futures):
                fut.exception()  # wait without raising yet
                bar.advance()
            out = [f.result() for f in futures]
    return out
