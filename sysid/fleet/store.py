"""Where a batch's rows go: a journal appended row by row, and the table written atomically.

Every row is appended to the journal ``<output>.partial.jsonl`` as it arrives (one JSON
object a line, flushed and fsynced), so a crash loses no finished fit; the table
(Parquet, or CSV for a ``.csv`` name) is rewritten atomically (:mod:`sysid.io.atomic`)
from time to time and at the end, when the journal is removed. :func:`read_rows` reads
the table and a journal left behind, for ``resume``.

The one reader (:func:`read_raw_table`) and normalizer (:func:`normalize`) of batch
tables: :func:`read_table` and the fleet report (:mod:`sysid.report.fleet`) both read
through them. The schema (columns, dtypes, meanings) is documented once, in
``docs/batch.md``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import LogFormatError, ParameterError
from sysid.fleet.row import COLUMNS, FIT_COLUMNS
from sysid.fleet.safety import journal_path

__all__ = ["FORMULA_STARTS", "ResultStore", "journal_path", "normalize", "protect_cell",
           "read_raw_table", "read_rows", "read_table", "table_format", "unprotect_cell",
           "write_table"]

log = logging.getLogger(__name__)

_BOOL_OR_NONE = ("ok", "pass")
_STRINGS = ("file", "hash", "system", "error_type", "error", "warnings", "reasons", "failing",
            "outlier_params")
#: The text columns that are "" (not None) when empty.
_TEXTS = ("warnings", "reasons", "failing", "outlier_params")


def table_format(path: str | os.PathLike) -> str:
    """``"csv"`` for a ``.csv`` name, else ``"parquet"``."""
    return "csv" if Path(path).suffix.lower() == ".csv" else "parquet"


def _tristate(v: Any) -> bool | None:
    """True/False/None from a bool, 0/1, "true"/"false"/"1"/"0" ("" and missing: None).

    Raises
    ------
    ValueError
        Anything else.
    """
    if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
        return None
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer | float | np.floating) and v in (0, 1):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("true", "false", "1", "0", ""):
        s = v.strip().lower()
        return None if s == "" else s in ("true", "1")
    raise ValueError(v)


def _tristates(values: pd.Series, column: str, strict: bool) -> list[bool | None]:
    out = []
    for k, v in enumerate(values.to_list()):
        try:
            out.append(_tristate(v))
        except ValueError:
            if strict:
                raise ParameterError(f"column {column!r}: expected true/false or empty, got "
                                     f"{v!r} (row {values.index[k]})") from None
            out.append(None if isinstance(v, str) else bool(v))
    return out


def _numbers(values: pd.Series, column: str, strict: bool) -> pd.Series:
    try:
        return pd.to_numeric(values, errors="raise" if strict else "coerce").astype("float64")
    except (ValueError, TypeError):
        raise ParameterError(f"column {column!r}: expected numbers") from None


def _order(values: pd.Series, strict: bool) -> pd.Series:
    if not strict:
        return values.astype("int64")
    order = _numbers(values, "order", strict)
    if not (np.isfinite(order).all() and (order == np.round(order)).all()):
        raise ParameterError("column 'order': expected integers in every row")
    return order.astype("int64")


def _missing(v: Any) -> bool:
    return v is None or v is pd.NA or v == "" or (isinstance(v, float) and math.isnan(v))


def normalize(table: pd.DataFrame, *, strict: bool = False) -> pd.DataFrame:
    """The table in the dtypes of its schema (``docs/batch.md``), columns in
    :data:`~sysid.fleet.row.COLUMNS` order, then any others as they are.

    ``order`` int64; ``ok``/``pass`` object (True, False or None; read from bools, 0/1
    and "true"/"false"/"1"/"0" strings, empty as None); strings object (None where absent;
    ``warnings``, ``reasons``, ``failing``, ``outlier_params`` "" when empty); ``outlier``
    bool; every other column of the schema float64. The one normalizer of a batch table:
    :func:`read_table` and the fleet report (:func:`sysid.report.fleet.check_fleet_table`)
    both use it. Applying it twice gives the same table.

    Parameters
    ----------
    table : DataFrame
        Rows of a batch table (any index; the result has a new one).
    strict : bool
        Refuse values of the wrong kind instead of reading them as missing: ``order`` not
        integers, ``ok``/``pass``/``outlier`` not true/false/empty, a numeric column
        holding text.

    Returns
    -------
    DataFrame

    Raises
    ------
    ParameterError
        ``strict`` and a value of the wrong kind (the message names the column).

    Examples
    --------
    >>> t = normalize(pd.DataFrame({"file": ["a.mcap"], "order": [0.0], "ok": ["true"],
    ...                             "c_tb": ["160.5"], "error": [""]}))
    >>> list(t.columns), t.loc[0, "ok"], float(t.loc[0, "c_tb"]), t.loc[0, "error"]
    (['order', 'file', 'ok', 'error', 'c_tb'], True, 160.5, None)
    >>> normalize(pd.DataFrame({"order": [0], "ok": ["maybe"]}), strict=True)
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: column 'ok': expected true/false or empty, got 'maybe' (row 0)
    """
    out = pd.DataFrame(index=range(len(table)))
    src = table.reset_index(drop=True)
    cols = [c for c in COLUMNS if c in src] + [c for c in src if c not in COLUMNS]
    for c in cols:
        s = src[c]
        if c == "order":
            out[c] = _order(s, strict)
        elif c in _BOOL_OR_NONE:
            out[c] = pd.Series(_tristates(s, c, strict), dtype=object)
        elif c == "outlier":
            out[c] = pd.Series([bool(v) for v in _tristates(s, c, strict)], dtype=bool)
        elif c in _STRINGS:
            empty = "" if c in _TEXTS else None
            out[c] = pd.Series([empty if _missing(v) else str(v) for v in s], dtype=object)
        elif c in COLUMNS:
            out[c] = _numbers(s, c, strict)
        else:
            out[c] = s
    return out


#: A CSV text cell starting with one of these (after any ``'``) is a formula to a
#: spreadsheet, unless it is a number (``-1``, ``+2.5e3``).
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _formula_like(text: str) -> bool:
    """``text`` (its leading ``'`` taken away) starts as a spreadsheet formula."""
    rest = text.lstrip("'")
    return rest.startswith(FORMULA_STARTS) and _NUMBER.fullmatch(rest) is None


def protect_cell(value: Any) -> Any:
    """A CSV text cell a spreadsheet will not run: ``'`` before a cell that starts with
    ``=``, ``+``, ``-`` (not a number), ``@``, a tab or a CR, and one more before such a
    cell that already starts with ``'`` (so :func:`unprotect_cell` restores every text).

    >>> [protect_cell(v) for v in ("=1+2.mcap", "@SUM(A1)", "'=x", "-1", "-x", "a", 1.5)]
    ["'=1+2.mcap", "'@SUM(A1)", "''=x", '-1', "'-x", 'a', 1.5]
    """
    if isinstance(value, str) and _formula_like(value):
        return "'" + value
    return value


def unprotect_cell(value: Any) -> Any:
    """The text :func:`protect_cell` protected: exactly one ``'`` removed before a cell
    that would start a formula.

    >>> [unprotect_cell(v) for v in ("'=1+2.mcap", "''=x", "'-1", "'a")]
    ['=1+2.mcap', "'=x", "'-1", "'a"]
    """
    if isinstance(value, str) and value.startswith("'") and _formula_like(value):
        return value[1:]
    return value


def _protected(table: pd.DataFrame) -> pd.DataFrame:
    out = table.copy()
    for c in out.columns:
        if out[c].dtype == object:
            out[c] = out[c].map(protect_cell)
    return out


def _write_error(exc: OSError, what: Path, role: str) -> OSError:
    """``exc`` naming the file the batch could not write (not a temporary's name)."""
    return OSError(exc.errno, f"{exc.strerror or exc} (writing the batch {role})", str(what))


def write_table(table: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write ``table`` atomically as Parquet (or CSV for a ``.csv`` name).

    In a CSV, a text cell a spreadsheet would run as a formula gets a leading ``'``
    (:func:`protect_cell`); :func:`read_table` removes it.

    Raises
    ------
    ParameterError
        Parquet requested but pyarrow is not installed (install ``steering-sysid[parquet]``
        or give a ``.csv`` name).
    OSError
        The table cannot be written (a full disk ...): the error names ``path``, which is
        left as it was.
    """
    from sysid.io.atomic import atomic_path

    target = Path(path)
    fmt = table_format(target)
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ParameterError(
                f"{target}: writing Parquet needs pyarrow (pip install "
                "'steering-sysid[parquet]'), or give a .csv name") from None
    try:
        with atomic_path(target) as tmp:
            if fmt == "csv":
                # CRLF rows: a cell holding a CR or LF is then quoted (with "\n" rows the
                # csv writer leaves a bare CR unquoted, and every reader splits the row there)
                _protected(table).to_csv(tmp, index=False, lineterminator="\r\n")
            else:
                table.to_parquet(tmp, index=False)
    except OSError as exc:
        raise _write_error(exc, target, "table") from exc
    return target


def read_raw_table(path: str | os.PathLike) -> pd.DataFrame:
    """The columns of a table file as stored (Parquet, or CSV for a ``.csv`` name), before
    :func:`normalize`: the one reader of batch tables.

    A CSV's text columns are read as text (an empty cell ""; the ``'`` that
    :func:`write_table` put before a formula-like cell removed), its other columns of the
    schema with an empty cell as NaN.

    Raises
    ------
    LogFormatError
        The file is not a readable table of its format.
    ParameterError
        A Parquet file and pyarrow is not installed.
    FileNotFoundError
        No file at ``path``.
    """
    p = Path(path)
    kind = table_format(p)
    try:
        if kind == "csv":
            raw = pd.read_csv(p, dtype={c: object for c in (*_STRINGS, *_BOOL_OR_NONE)},
                              keep_default_na=False, na_values={
                                  c: [""] for c in FIT_COLUMNS if c not in _STRINGS})
            for c in raw.columns:
                if raw[c].dtype == object:
                    raw[c] = raw[c].map(unprotect_cell)
            return raw
        return pd.read_parquet(p)
    except ImportError as exc:
        raise ParameterError(f"{p}: reading parquet needs pyarrow ({exc})") from None
    except (ValueError, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogFormatError(f"{p}: not a readable {kind} table ({reason})") from None


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a batch table written by :func:`write_table` (dtypes as :func:`normalize`).

    Raises
    ------
    LogFormatError
        Not a readable table, or one without the columns ``order``, ``file``, ``hash``.
    """
    raw = read_raw_table(path)
    missing = [c for c in ("order", "file", "hash") if c not in raw]
    if missing:
        raise LogFormatError(f"{path}: not a batch table (no column {', '.join(missing)})")
    return normalize(raw)


def _json_value(v: Any) -> Any:
    """A numpy scalar as its Python value, NaN kept (unlike :func:`sysid.jsonsafe.json_safe`):
    the journal holds a row's values as they are (``allow_nan``), for :func:`read_rows`."""
    if hasattr(v, "item") and not isinstance(v, str | bytes):
        v = v.item()
    return v


def _read_journal(path: Path) -> list[dict[str, Any]]:
    rows = []
    with open(path, encoding="utf-8", errors="replace") as f:  # a cut line may end mid-character
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # the last line of a killed run may be cut short
                row = None
            if isinstance(row, dict):
                rows.append(row)
            else:
                log.warning("%s: line %d is incomplete, skipped", path, n)
    return rows


def read_rows(output: str | os.PathLike) -> list[dict[str, Any]]:
    """The fit rows already done for ``output``: its table, then a journal left beside it.

    Rows are keyed by (file, hash); a journal row replaces a table row of the same key.
    Only the fit columns are kept (the acceptance columns are recomputed).
    """
    out = Path(output)
    rows: dict[tuple[Any, Any], dict[str, Any]] = {}
    if out.exists():
        for r in read_table(out).to_dict("records"):
            rows[(r["file"], r["hash"])] = {c: r.get(c) for c in FIT_COLUMNS}
    j = journal_path(out)
    if j.exists():
        for r in _read_journal(j):
            rows[(r.get("file"), r.get("hash"))] = {c: r.get(c) for c in FIT_COLUMNS}
    return list(rows.values())


class ResultStore:
    """The rows of one batch: appended to the journal at once, the table written every
    ``checkpoint_s`` seconds and by :meth:`close`.

    ``finish`` (a function of the list of rows returning the table, e.g. adding the limit
    and outlier columns) makes the table written. ``close(complete=True)`` removes the
    journal; an incomplete batch keeps it for ``resume``.
    """

    def __init__(self, output: str | os.PathLike, *, rows: Iterable[Mapping[str, Any]] = (),
                 finish: Any = None, checkpoint_s: float = 30.0, fresh: bool = True) -> None:
        self.output = Path(output)
        self.journal = journal_path(self.output)
        self.rows: list[dict[str, Any]] = [dict(r) for r in rows]
        self.finish = finish
        self.checkpoint_s = float(checkpoint_s)
        self._last = time.monotonic()
        self.output.parent.mkdir(parents=True, exist_ok=True)
        if fresh and self.journal.exists():
            self.journal.unlink()
        self._file = open(self.journal, "a+b")  # noqa: SIM115 - closed by close()
        self._dirty = False
        self._end_line()

    def _end_line(self) -> None:
        """A journal cut inside its last line (a crash) gets a newline before the first
        append, so the cut line stays one line of its own (skipped on reading)."""
        size = self._file.seek(0, os.SEEK_END)
        if size:
            self._file.seek(size - 1)
            last = self._file.read(1)
            self._file.seek(0, os.SEEK_END)
            if last != b"\n":
                self._write(b"\n")

    def _write(self, data: bytes) -> None:
        try:
            self._file.write(data)
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise _write_error(exc, self.journal, "journal") from exc

    def add(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` to the journal (durably) and to the rows in memory."""
        row = {c: _json_value(row.get(c)) for c in FIT_COLUMNS}
        # in memory first: a signal handled as the fsync returns (SIGTERM, Ctrl-C) must not
        # leave a journal row that the table written on the way out lacks
        self.rows.append(row)
        self._write((json.dumps(row, allow_nan=True) + "\n").encode("utf-8"))
        self._dirty = True
        if time.monotonic() - self._last >= self.checkpoint_s:
            self.checkpoint()

    def table(self) -> pd.DataFrame:
        """The table of the rows so far (through ``finish``), sorted by ``order``."""
        df = pd.DataFrame(self.rows, columns=list(FIT_COLUMNS))
        df = df.sort_values("order", kind="stable").reset_index(drop=True)
        if self.finish is not None:
            df = self.finish(df)
        return normalize(df)

    def checkpoint(self) -> pd.DataFrame:
        """Write the table now."""
        df = self.table()
        write_table(df, self.output)
        self._last = time.monotonic()
        self._dirty = False
        return df

    def close(self, *, complete: bool) -> pd.DataFrame:
        """Write the table; remove the journal when the batch is ``complete``."""
        try:
            df = self.checkpoint()
        finally:
            self._file.close()
        if complete:
            self.journal.unlink(missing_ok=True)
        return df
