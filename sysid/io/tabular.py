"""CSV and Parquet logs: a time column (or ``fs``) and one column per signal."""

from __future__ import annotations

import io
import os
import re

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.limits import Budget, InflateLimit, inflate_limit
from sysid.io.messages import one_line, plain
from sysid.io.raw import (
    DEFAULT_TIME_NAMES,
    RawLog,
    RawSignal,
    default_time_scale,
    time_to_ns,
    uniform_stamps,
)
from sysid.io.signal_map import SignalMap

__all__ = ["check_parquet", "csv_head", "read_table", "sniff_csv"]

_DECIMAL_COMMA = re.compile(r"(?:^|[;\t])\s*-?\d+,\d+\s*(?:[;\t]|$)")


def csv_head(path: str, size: int = 65536) -> str:
    """The first ``size`` bytes of a CSV as text (UTF-8 with or without BOM, else Latin-1)."""
    with open(path, "rb") as f:
        head = f.read(size)
    try:
        return head.decode("utf-8-sig")
    except UnicodeDecodeError:
        return head.decode("latin-1")


def sniff_csv(text: str) -> tuple[str, str]:
    """Separator and decimal mark of a CSV text from its first lines.

    >>> sniff_csv("t;x\\n0,1;2,5\\n")
    (';', ',')
    >>> sniff_csv("t,x\\n0.1,2.5\\n")
    (',', '.')
    """
    lines = [ln for ln in text.splitlines() if ln.strip()][:50]
    if not lines:
        return ",", "."
    header = lines[0]
    counts = {sep: header.count(sep) for sep in (";", "\t", ",")}
    if counts[";"]:
        sep = ";"
    elif counts["\t"]:
        sep = "\t"
    elif counts[","]:
        sep = ","
    else:
        sep = r"\s+"
    decimal = "."
    if sep in (";", "\t") and any(_DECIMAL_COMMA.search(ln) for ln in lines[1:]):
        decimal = ","
    return sep, decimal


#: Most columns a CSV header may name (each costs pandas about 30 us and 1 kB per row read).
MAX_CSV_COLUMNS = 10_000

#: Bytes per value of Parquet's physical types once read (byte arrays: their own size).
_WIDTH = {"BOOLEAN": 1, "INT32": 4, "FLOAT": 4, "INT64": 8, "DOUBLE": 8, "INT96": 12}


def check_parquet(pf, cols: list[str], budget: Budget) -> None:
    """Check every column chunk of ``cols`` against ``budget`` from the file's metadata.

    A column chunk's declared uncompressed size and what its values take once read (values
    x width) must each stay within the per-part limit, and their sum within the file's; the
    values count as samples.  Nothing is read before.

    Raises
    ------
    LogFormatError
        A column chunk, or the columns together, over the inflate limit.
    """
    md = pf.metadata
    wanted = set(cols)
    for rg in range(md.num_row_groups):
        group = md.row_group(rg)
        for j in range(group.num_columns):
            cc = group.column(j)
            name = cc.path_in_schema.split(".")[0]
            if name not in wanted:
                continue
            what = f"column {plain(name)} in row group {rg}"
            need = max(int(cc.total_uncompressed_size),
                       int(cc.num_values) * _WIDTH.get(cc.physical_type, 0))
            budget.add_bytes(what, need)
            budget.add_samples(what, int(cc.num_values))


def _read_columns(path: str, fmt: str, wanted: list[str] | None, budget: Budget):
    import pandas as pd

    if fmt == "parquet":
        import pyarrow.parquet as pq

        pf = pq.ParquetFile(path)
        names = list(pf.schema_arrow.names)
        cols = [c for c in (wanted or names) if c in names]
        check_parquet(pf, cols, budget)
        table = pf.read(columns=cols) if cols else None
        df = table.to_pandas() if table is not None else pd.DataFrame()
        return df, names
    text = csv_head(path)
    sep, decimal = sniff_csv(text)
    header = text.lstrip("\r\n").split("\n", 1)[0]
    n_cols = len(header.split()) if sep == r"\s+" else header.count(sep) + 1
    if n_cols > MAX_CSV_COLUMNS:
        raise LogFormatError(f"{path}: the CSV header has {n_cols} or more columns; at most "
                             f"{MAX_CSV_COLUMNS} are read (corrupt, or not a log table)")
    try:
        names = list(pd.read_csv(io.StringIO(text), sep=sep, nrows=0, engine="python"
                                 if sep == r"\s+" else "c").columns)
        names = [str(n).strip() for n in names]
        keep = None if wanted is None else set(wanted)
        df = pd.read_csv(path, sep=sep, decimal=decimal, encoding="utf-8-sig",
                         engine="python" if sep == r"\s+" else "c",
                         skipinitialspace=True,
                         usecols=None if keep is None else lambda c: str(c).strip() in keep)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: not a readable CSV table ({one_line(exc)})") from None
    df.columns = [str(c).strip() for c in df.columns]
    return df, names


def read_table(path: str | os.PathLike, smap: SignalMap, fmt: str,
               limit: InflateLimit | None = None) -> RawLog:
    """Read the mapped columns of a CSV or Parquet file.

    Raises
    ------
    MissingSignalError
        A mapped column is absent (lists the columns present).
    LogFormatError
        Unreadable table, non-numeric column, no time base; a Parquet column chunk over
        the inflate limit (``limit``, default :func:`sysid.io.limits.inflate_limit`),
        checked from the file's metadata before anything is read.
    """
    path = os.fspath(path)
    budget = Budget(limit if limit is not None else inflate_limit(path))
    # only the columns the map can use are read (a table of a million columns costs its
    # header, not a million pandas columns)
    wanted = [s.source for s in smap.specs] + ([smap.time] if smap.time else
                                               list(DEFAULT_TIME_NAMES))
    df, names = _read_columns(path, fmt, wanted, budget)
    listing = ", ".join(names[:60])
    specs = []
    for s in smap.specs:
        if s.source in df.columns:
            specs.append(s)
        elif not smap.is_default:
            raise MissingSignalError(
                f"{path}: signal {s.name!r}: column {s.source!r} not in the table; it has "
                f"columns {listing}")
    if not specs:
        raise MissingSignalError(f"{path}: none of the canonical signals is a column; the "
                                 f"table has {listing}; pass a signal map (draft one with: "
                                 f"sysid map {path})")
    n = df.shape[0]
    if n == 0:
        raise LogFormatError(f"{path}: table has no rows")
    if isinstance(smap.fs, str):
        raise SignalMapError(f"{path}: fs must be a number for a table, got {plain(smap.fs)}")
    if smap.fs is not None:
        t_ns = uniform_stamps(n, smap.fs)
        time_source = "fs"
    else:
        tname = smap.time
        if tname is None:
            tname = next((c for c in DEFAULT_TIME_NAMES if c in df.columns), None)
            if tname is None:
                raise LogFormatError(
                    f"{path}: no time column (looked for {', '.join(DEFAULT_TIME_NAMES)}); "
                    f"give time or fs in the signal map; the table has {listing}")
        elif tname not in df.columns:
            raise MissingSignalError(f"{path}: time column {tname!r} not in the table; it "
                                     f"has {listing}")
        scale = smap.time_scale if smap.time_scale is not None else default_time_scale(tname)
        col = df[tname]
        if col.dtype.kind == "O":
            raise LogFormatError(f"{path}: time column {tname!r} is not numeric")
        t_ns = time_to_ns(col.to_numpy(), scale, f"{path}: time column {tname!r}")
        time_source = tname
    signals = {}
    for s in specs:
        col = df[s.source]
        if col.dtype.kind not in "fiub":
            raise LogFormatError(f"{path}: column {s.source!r} holds {col.dtype} values; "
                                 f"expected numbers")
        signals[s.name] = RawSignal(t_ns, s.apply(col.to_numpy(dtype=np.float64)), s.source)
    return RawLog(fmt, signals, time_source, sort=False)
