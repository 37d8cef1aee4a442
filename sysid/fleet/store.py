"""Where a batch's rows go: a journal appended row by row, and the table written atomically.

Every row is appended to the journal ``<output>.partial.jsonl`` as it arrives (one JSON
object a line, flushed and fsynced), so a crash loses no finished fit; the table
(Parquet, or CSV for a ``.csv`` name) is rewritten atomically (:mod:`sysid.io.atomic`)
from time to time and at the end, when the journal is removed. :func:`read_rows` reads
the table and a journal left behind, for ``resume``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from sysid.errors import LogFormatError, ParameterError
from sysid.fleet.row import COLUMNS, FIT_COLUMNS

__all__ = ["ResultStore", "journal_path", "read_rows", "read_table", "table_format",
           "write_table"]

log = logging.getLogger(__name__)

_BOOL_OR_NONE = ("ok", "pass")
_STRINGS = ("file", "hash", "system", "error_type", "error", "warnings", "reasons", "failing",
            "outlier_params")


def table_format(path: str | os.PathLike) -> str:
    """``"csv"`` for a ``.csv`` name, else ``"parquet"``."""
    return "csv" if Path(path).suffix.lower() == ".csv" else "parquet"


def journal_path(output: str | os.PathLike) -> Path:
    """The journal beside ``output``: ``<output>.partial.jsonl``."""
    out = Path(output)
    return out.with_name(out.name + ".partial.jsonl")


def _bool_or_none(v: Any) -> bool | None:
    if v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA:
        return None
    if isinstance(v, str):
        return {"true": True, "false": False}.get(v.strip().lower())
    return bool(v)


def normalize(table: pd.DataFrame) -> pd.DataFrame:
    """The table in its documented dtypes (columns in :data:`~sysid.fleet.row.COLUMNS` order).

    ``order`` int64; ``ok``/``pass`` object (True, False or None); strings object (None
    where absent; ``warnings``, ``reasons``, ``failing``, ``outlier_params`` "" when
    empty); ``outlier`` bool; every other column float64.
    """
    out = pd.DataFrame(index=range(len(table)))
    src = table.reset_index(drop=True)
    cols = [c for c in COLUMNS if c in src] + [c for c in src if c not in COLUMNS]
    for c in cols:
        s = src[c]
        if c == "order":
            out[c] = s.astype("int64")
        elif c in _BOOL_OR_NONE:
            out[c] = pd.Series([_bool_or_none(v) for v in s], dtype=object)
        elif c == "outlier":
            out[c] = pd.Series([bool(_bool_or_none(v)) for v in s], dtype=bool)
        elif c in _STRINGS:
            empty = "" if c in ("warnings", "reasons", "failing", "outlier_params") else None
            out[c] = pd.Series([empty if v is None or v == "" or (isinstance(v, float)
                                                               and math.isnan(v))
                                else str(v) for v in s], dtype=object)
        elif c in COLUMNS:
            out[c] = pd.to_numeric(s, errors="coerce").astype("float64")
        else:
            out[c] = s
    return out


def write_table(table: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write ``table`` atomically as Parquet (or CSV for a ``.csv`` name).

    Raises
    ------
    ParameterError
        Parquet requested but pyarrow is not installed (install ``steering-sysid[parquet]``
        or give a ``.csv`` name).
    """
    from sysid.io.atomic import atomic_path

    target = Path(path)
    fmt = table_format(target)
    with atomic_path(target) as tmp:
        if fmt == "csv":
            table.to_csv(tmp, index=False)
        else:
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ParameterError(
                    f"{target}: writing Parquet needs pyarrow (pip install "
                    "'steering-sysid[parquet]'), or give a .csv name") from None
            table.to_parquet(tmp, index=False)
    return target


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a batch table written by :func:`write_table` (dtypes as :func:`normalize`)."""
    p = Path(path)
    try:
        if table_format(p) == "csv":
            raw = pd.read_csv(p, dtype={c: object for c in (*_STRINGS, *_BOOL_OR_NONE)},
                              keep_default_na=False, na_values={
                                  c: [""] for c in FIT_COLUMNS if c not in _STRINGS})
        else:
            raw = pd.read_parquet(p)
    except (ValueError, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise LogFormatError(f"{p}: not a batch table ({exc})") from None
    missing = [c for c in ("order", "file", "hash") if c not in raw]
    if missing:
        raise LogFormatError(f"{p}: not a batch table (no column {', '.join(missing)})")
    return normalize(raw)


def _json_value(v: Any) -> Any:
    if hasattr(v, "item") and not isinstance(v, str | bytes):
        v = v.item()
    return v


def _read_journal(path: Path) -> list[dict[str, Any]]:
    rows = []
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # the last line of a killed run may be cut short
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
        self._file = open(self.journal, "a", encoding="utf-8")  # noqa: SIM115 - closed by close()
        self._dirty = False

    def add(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` to the journal (durably) and to the rows in memory."""
        row = {c: _json_value(row.get(c)) for c in FIT_COLUMNS}
        self._file.write(json.dumps(row, allow_nan=True) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows.append(row)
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
