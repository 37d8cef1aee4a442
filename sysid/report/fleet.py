"""The population view of a batch of fits: what the fleet report computes (no drawing).

``sysid batch`` writes one row per log (parquet or CSV); this module reads and checks
that table (:func:`read_fleet_table`, :func:`check_fleet_table`), decides which rows fail
and why against the production limits of the batch (:class:`sysid.fleet.limits.Limits`,
read by :func:`sysid.fleet.limits.read_limits`; :func:`row_verdicts` applies them with
:func:`sysid.fleet.limits.apply_limits`), computes the robust spread of every parameter
with the batch's outlier rule (:func:`robust_band`: the median and median ±
OUTLIER_THRESHOLD/ROBUST_Z_FACTOR·MAD = median ± 3.5/0.6745·MAD, outside which
:func:`sysid.fleet.limits.flag_outliers` flags a unit) and collects everything the report
shows in one frozen :class:`FleetContent` (:func:`compute_fleet`). The pages are drawn by
:mod:`sysid.plots.fleet`.

Rows of the table
-----------------
The table of ``sysid batch``, its columns and dtypes as documented in ``docs/batch.md``
(section "The table"), read and normalized by :mod:`sysid.fleet.store`; the report
needs the columns :data:`REQUIRED_COLUMNS` and refuses values of the wrong kind
(:func:`check_fleet_table`).

Limits
------
The limits file of ``sysid batch --limits`` (format in :mod:`sysid.fleet.limits`), or
the same as a dict. A unit passes when every limited parameter lies in nominal ±
tolerance (bounds included; a limited parameter without a value fails), no channel's
NRMSE exceeds ``max_nrmse``, its fit passed its checks (unless ``require_ok`` is false)
and it is of the limits' ``system``: the batch's ``pass``/``failing`` columns.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import LogFormatError, ParameterError
from sysid.fleet.limits import (
    MIN_POPULATION,
    OUTLIER_THRESHOLD,
    ROBUST_Z_FACTOR,
    Limits,
    apply_limits,
)
from sysid.fleet.store import normalize, read_raw_table
from sysid.frozen import freeze_fields
from sysid.jsonsafe import json_safe
from sysid.system.parameters import SteeringParameters

__all__ = ["FLEET_PARAMETERS", "NRMSE_COLUMNS", "REQUIRED_COLUMNS", "FleetContent",
           "RobustBand", "chart_x",
           "check_fleet_table", "compute_fleet", "failure_rows", "fitted_parameters",
           "fleet_system", "limits_from", "limits_summary", "outlier_population",
           "outlier_rows", "read_fleet_table", "robust_band", "row_verdicts",
           "select_system"]

#: The parameters of a row, in the order of Table I.
FLEET_PARAMETERS: tuple[str, ...] = SteeringParameters.names()
#: The NRMSE columns checked against ``max_nrmse``.
NRMSE_COLUMNS = ("nrmse_G23", "nrmse_G33", "nrmse_G43")
#: Columns every table must have (the others of the row schema are optional here).
REQUIRED_COLUMNS: tuple[str, ...] = (
    "order", "file", "ok", "error_type", "error", "outlier", "outlier_params",
    *FLEET_PARAMETERS, *(f"{p}_se" for p in FLEET_PARAMETERS))
_TABLE_SUFFIXES = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}


# --- limits ---------------------------------------------------------------------------

def limits_from(limits: Limits | Mapping[str, Any] | None) -> Limits | None:
    """``limits`` as :class:`~sysid.fleet.limits.Limits`: None, a Limits, or the parsed TOML
    of a limits file (:meth:`Limits.from_dict <sysid.fleet.limits.Limits.from_dict>`)."""
    if limits is None or isinstance(limits, Limits):
        return limits
    if isinstance(limits, Mapping):
        return Limits.from_dict(limits)
    raise ParameterError(f"limits: expected a mapping or Limits, got {type(limits).__name__}")


def limits_summary(limits: Limits) -> dict[str, Any]:
    """JSON-safe: the limits as read, with the bounds and units."""
    return {"system": limits.system, "max_nrmse": limits.max_nrmse,
            "require_ok": limits.require_ok,
            "parameters": {p: {"nominal": t.nominal, "rel_tol": t.rel_tol,
                               "abs_tol": t.abs_tol, "lo": t.lo, "hi": t.hi,
                               "unit": SteeringParameters.unit(p)}
                           for p, t in limits.parameters.items()}}


# --- the table ------------------------------------------------------------------------

def read_fleet_table(path: str | os.PathLike, option: str = "--batch") -> pd.DataFrame:
    """Read a batch table (``.parquet``/``.pq`` or ``.csv``) and check it.

    Read with :func:`sysid.fleet.store.read_raw_table`, checked by
    :func:`check_fleet_table`; the messages name ``option`` and the path.

    Raises
    ------
    ParameterError
        Unknown suffix, unreadable content, missing columns, values of the wrong kind.
    FileNotFoundError
        No file at ``path``.
    """
    p = Path(path)
    if p.suffix.lower() not in _TABLE_SUFFIXES:
        raise ParameterError(f"{option} {p}: expected a .parquet or .csv table from "
                             "`sysid batch`")
    if not p.is_file():
        raise FileNotFoundError(2, "No such file", str(p))
    try:
        return check_fleet_table(read_raw_table(p))
    except (LogFormatError, ParameterError) as exc:
        msg = str(exc)
        raise ParameterError(f"{option} {msg if msg.startswith(str(p)) else f'{p}: {msg}'}"
                             ) from None


def check_fleet_table(table: pd.DataFrame) -> pd.DataFrame:
    """A checked, normalized copy of a batch table (the input is not changed).

    :func:`sysid.fleet.store.normalize` with ``strict`` (``ok`` and ``pass`` True/False/
    None, ``outlier`` bool, numeric columns float, text columns str, None where missing;
    ``outlier_params``, ``failing``, ``warnings``, ``reasons`` ''; a value of the wrong
    kind refused), after the checks the report needs: the columns it reads
    (:data:`REQUIRED_COLUMNS`), at least one row, ``order`` unique, ``file`` in every row.
    Absent optional columns are added (``hash``, ``system``, ``error_type``, ``error``
    None; ``warnings``, ``reasons`` ''; ``start_time``, the NRMSE columns and the other
    numbers NaN); rows are sorted by ``order``. Applying it twice gives the same table.

    Raises
    ------
    ParameterError
        Not a DataFrame, no rows, a required column missing (:data:`REQUIRED_COLUMNS`),
        ``order`` not unique integers, values of the wrong kind.
    """
    if not isinstance(table, pd.DataFrame):
        raise ParameterError(f"expected a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in REQUIRED_COLUMNS if c not in table.columns]
    if missing:
        more = f" (+{len(missing) - 6} more)" if len(missing) > 6 else ""
        raise ParameterError(f"not a `sysid batch` table: missing column(s) "
                             f"{', '.join(missing[:6])}{more}")
    if len(table) == 0:
        raise ParameterError("the table has no rows")
    t = normalize(table, strict=True)
    if t["order"].duplicated().any():
        dup = sorted(set(t["order"][t["order"].duplicated()].tolist()))[:5]
        raise ParameterError(f"column 'order': duplicate values {dup}")
    if t["file"].isna().any():
        raise ParameterError("column 'file': empty in some rows")
    for c in ("hash", "system", "error_type", "error"):
        if c not in t.columns:
            t[c] = pd.Series([None] * len(t), index=t.index, dtype=object)
    for c in ("warnings", "reasons"):
        if c not in t.columns:
            t[c] = pd.Series([""] * len(t), index=t.index, dtype=object)
    numeric = [*FLEET_PARAMETERS, *(f"{p}_se" for p in FLEET_PARAMETERS), *NRMSE_COLUMNS,
               "start_time", "duration_s", "band_lo_hz", "band_hi_hz", "cost"]
    for c in numeric:
        if c not in t.columns:
            t[c] = np.full(len(t), np.nan)
    return t.sort_values("order", kind="stable").reset_index(drop=True)


def fleet_system(table: pd.DataFrame) -> str | None:
    """The one system of the table (None when no row names one).

    Raises
    ------
    ParameterError
        The rows name more than one system (select one with :func:`select_system`).
    """
    systems = pd.Series([s for s in table["system"].to_list() if s is not None], dtype=object)
    counts = systems.value_counts()
    if len(counts) > 1:
        listed = ", ".join(f"{s} ({n} rows)" for s, n in counts.items())
        raise ParameterError(f"the table mixes systems: {listed}; report one system at a time "
                             "(sysid report --batch ... --system NAME)")
    return None if counts.empty else str(counts.index[0])


def select_system(table: pd.DataFrame, system: str) -> pd.DataFrame:
    """The rows of ``system``; rows naming no system are kept only when no other is named.

    Raises
    ------
    ParameterError
        No row of ``system``.
    """
    named = table["system"]
    other = named.notna() & (named != system)
    keep = (named == system) | (named.isna() & ~other.any())
    if not (named == system).any() and other.any():
        found = ", ".join(sorted(set(named.dropna())))
        raise ParameterError(f"no row of system {system!r} in the table (systems: {found})")
    return table[keep.to_numpy(bool)].reset_index(drop=True)


def _ok(table: pd.DataFrame) -> np.ndarray:
    return np.array([v is True for v in table["ok"].to_list()], dtype=bool)


def fitted_parameters(table: pd.DataFrame) -> tuple[str, ...]:
    """Parameters with a finite value in at least one ok row (fixed ones have none)."""
    ok = _ok(table)
    return tuple(p for p in FLEET_PARAMETERS if np.isfinite(table[p].to_numpy(float)[ok]).any())


def outlier_population(table: pd.DataFrame) -> np.ndarray:
    """The rows the batch computes its outlier statistics over: the fitted rows (``ok``
    True or False, not the error rows), as :func:`sysid.fleet.limits.flag_outliers`."""
    return np.array([v is not None for v in table["ok"].to_list()], dtype=bool)


@dataclass(frozen=True)
class RobustBand:
    """Median and median ± k/0.6745·MAD of a sample (its finite values): the rule of
    :func:`sysid.fleet.limits.flag_outliers`, a robust z-score
    z = 0.6745·(x − median)/MAD (:data:`ROBUST_Z_FACTOR`) beyond ``k``
    (:data:`OUTLIER_THRESHOLD`, 3.5).

    Examples
    --------
    >>> b = robust_band([1.0, 2.0, 3.0, 4.0, 100.0])
    >>> b.median, b.mad, round(b.hi, 4), b.n, round(b.z(100.0), 2)
    (3.0, 1.0, 8.189, 5, 65.43)
    """

    median: float
    mad: float
    lo: float
    hi: float
    n: int
    k: float = OUTLIER_THRESHOLD

    @property
    def sigma(self) -> float:
        """The robust standard deviation MAD/0.6745 (≈ 1.4826·MAD)."""
        return self.mad / ROBUST_Z_FACTOR

    def z(self, value: float) -> float:
        """Robust z-score 0.6745·(value − median)/MAD, as the batch computes it (±inf when
        the MAD is 0 and value differs)."""
        d = value - self.median
        if self.mad > 0:
            return ROBUST_Z_FACTOR * d / self.mad
        return 0.0 if d == 0 else math.copysign(math.inf, d)


def robust_band(values: Sequence[float] | np.ndarray, k: float = OUTLIER_THRESHOLD
                ) -> RobustBand:
    """:class:`RobustBand` of the finite ``values``: bounds median ± k/0.6745·MAD (NaN when
    none is finite)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return RobustBand(math.nan, math.nan, math.nan, math.nan, 0, k)
    med = float(np.median(x))
    mad = float(np.median(np.abs(x - med)))
    half = k / ROBUST_Z_FACTOR * mad
    return RobustBand(med, mad, med - half, med + half, int(x.size), k)


def chart_x(table: pd.DataFrame) -> tuple[str, np.ndarray]:
    """The x of a control chart: ``("start_time", POSIX s)`` when every row has one, else
    ``("order", order)``."""
    t = table["start_time"].to_numpy(float)
    if np.isfinite(t).all():
        return "start_time", t
    return "order", table["order"].to_numpy(float)


# --- verdicts -------------------------------------------------------------------------

def _first(text: str | None) -> str:
    """The first line (and first '; ' clause) of a message."""
    if not text:
        return ""
    return str(text).strip().splitlines()[0].split("; ")[0].strip()


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in str(text or "").split(",") if s.strip())


def _g(x: float) -> str:
    return f"{x:.4g}"


#: Limits that check only the fit's own verdict (the reason of a failed fit, no limits).
_FIT_CHECKS_ONLY = Limits({})


def row_verdicts(table: pd.DataFrame, limits: Limits | Mapping | None = None
                 ) -> pd.DataFrame:
    """Per row: ``pass`` (True/False/None), ``failing`` (tuple of names) and ``reasons``.

    With ``limits`` the verdicts are the batch's: :func:`sysid.fleet.limits.apply_limits`
    over the table (its own ``pass`` column, if any, is not used), the reasons
    :meth:`Limits.check <sysid.fleet.limits.Limits.check>` (one per failed check, the
    NRMSE ones naming the channel). An error row (``ok`` None) has ``pass`` None and its
    error as the reason; a failed fit (``ok`` False) fails as ``"ok"`` unless
    ``require_ok`` is false; a limited parameter outside nominal ± tolerance, or without a
    value, fails by its name; a channel over ``max_nrmse`` as ``nrmse``; a row of another
    system than the limits' as ``system``. Without ``limits`` the table's ``pass`` and
    ``failing`` columns are used (a failed fit fails as ``"ok"``); without those ``pass``
    is None in every row.

    Returns
    -------
    pandas.DataFrame
        One row per row of the checked table (:func:`check_fleet_table`, sorted by
        ``order``); columns ``pass``, ``failing``, ``reasons``.
    """
    table = check_fleet_table(table)
    lim = limits_from(limits)
    applied = apply_limits(table, lim) if lim is not None else None
    passed: list[bool | None] = []
    failing: list[tuple[str, ...]] = []
    reasons: list[tuple[str, ...]] = []
    has_pass, has_failing = "pass" in table.columns, "failing" in table.columns
    for i, r in enumerate(table.to_dict("records")):
        ok = r["ok"]
        if ok is None:
            why = f"{r['error_type'] or 'error'}: {_first(r['error'])}".rstrip(": ")
            passed.append(None)
            failing.append(())
            reasons.append((why,))
        elif applied is not None:
            passed.append(applied["pass"].iat[i])
            failing.append(_names(applied["failing"].iat[i]))
            reasons.append(tuple(why for _, why in lim.check(r) or ()))
        else:
            p = r["pass"] if has_pass else None
            names = _names(r["failing"]) if has_failing else ()
            if not ok:
                p = False if has_pass else None
                names = names or ("ok",)
                why = tuple(w for _, w in _FIT_CHECKS_ONLY.check(r) or ())
            else:
                why = tuple(f"fails {n}" for n in names) if p is False else ()
            passed.append(p)
            failing.append(names if p is False else ())
            reasons.append(why)
    return pd.DataFrame({"pass": pd.Series(passed, dtype=object), "failing": failing,
                         "reasons": reasons}, index=table.index)


def failure_rows(table: pd.DataFrame, limits: Limits | Mapping | None = None
                 ) -> pd.DataFrame:
    """The rows that did not pass, in production order: error rows (``kind`` "error"),
    failed fits ("fit failed") and ok fits out of limits ("out of limits").

    Returns
    -------
    pandas.DataFrame
        Columns ``order``, ``file``, ``kind``, ``error_type`` (None unless an error row),
        ``failing`` (comma-joined names), ``reason`` (the first reason) and
        ``n_reasons``.
    """
    table = check_fleet_table(table)
    v = row_verdicts(table, limits)
    rows = []
    for i, r in table.iterrows():
        ok, p = r["ok"], v.at[i, "pass"]
        if ok is None:
            kind = "error"
        elif ok is False:
            kind = "fit failed"
        elif p is False:
            kind = "out of limits"
        else:
            continue
        why = v.at[i, "reasons"]
        rows.append({"order": int(r["order"]), "file": r["file"], "kind": kind,
                     "error_type": r["error_type"] if ok is None else None,
                     "failing": ", ".join(v.at[i, "failing"]),
                     "reason": why[0] if why else "", "n_reasons": len(why)})
    cols = ["order", "file", "kind", "error_type", "failing", "reason", "n_reasons"]
    return pd.DataFrame(rows, columns=cols)


def outlier_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The rows the batch flagged as outliers (``outlier`` True), in production order.

    ``detail`` gives, per parameter named in ``outlier_params``, its value and robust
    z-score 0.6745·(x − median)/MAD over the fitted rows (:func:`outlier_population`,
    :func:`robust_band`): the z the batch flagged beyond ±3.5.

    Returns
    -------
    pandas.DataFrame
        Columns ``order``, ``file``, ``ok``, ``outlier_params``, ``detail``.
    """
    table = check_fleet_table(table)
    fitted = outlier_population(table)
    bands = {p: robust_band(table[p].to_numpy(float)[fitted]) for p in FLEET_PARAMETERS}
    rows = []
    for _, r in table[table["outlier"].to_numpy(bool)].iterrows():
        parts = []
        for p in _names(r["outlier_params"]):
            if p in bands and math.isfinite(float(r[p])):
                z = bands[p].z(float(r[p]))
                zt = f"{z:+.1f}" if math.isfinite(z) else ("+inf" if z > 0 else "-inf")
                parts.append(f"{p} = {_g(float(r[p]))} (z = {zt})")
        rows.append({"order": int(r["order"]), "file": r["file"], "ok": r["ok"],
                     "outlier_params": r["outlier_params"], "detail": "; ".join(parts)})
    return pd.DataFrame(rows, columns=["order", "file", "ok", "outlier_params", "detail"])


# --- the content of the report --------------------------------------------------------

def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, tz=UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


@dataclass(frozen=True)
class FleetContent:
    """Everything the fleet report shows (from :func:`compute_fleet`).

    Attributes
    ----------
    table : pandas.DataFrame
        The checked table (:func:`check_fleet_table`), one system.
    verdicts : pandas.DataFrame
        :func:`row_verdicts` of ``table``.
    limits : Limits or None
    system : str or None
    counts : mapping
        ``logs``, ``ok``, ``fit_failed``, ``errors``, ``pass``, ``fail``,
        ``pass_unknown``, ``outliers`` (``pass``/``fail``/``pass_unknown`` None when
        neither limits nor a ``pass`` column were given).
    verdict_source : str or None
        ``"limits"`` (computed from the limits), ``"table"`` (the table's ``pass``
        column) or None.
    parameters : tuple of str
        Fitted parameters (:func:`fitted_parameters`).
    bands : mapping
        Parameter -> :class:`RobustBand` of its fitted rows (:func:`outlier_population`):
        the band outside which the batch flags outliers.
    time_span : tuple of float or None
        First and last ``start_time`` (POSIX s) of the rows that have one.
    error_types : mapping
        Error type -> number of error rows.
    failures, outliers : pandas.DataFrame
        :func:`failure_rows`, :func:`outlier_rows`.
    notes : tuple of str
    sources : mapping
        ``table`` and ``limits`` file names (None when not from a file).
    """

    table: pd.DataFrame
    verdicts: pd.DataFrame
    limits: Limits | None
    system: str | None
    counts: Mapping[str, int | None]
    verdict_source: str | None
    parameters: tuple[str, ...]
    bands: Mapping[str, RobustBand]
    time_span: tuple[float, float] | None
    error_types: Mapping[str, int]
    failures: pd.DataFrame
    outliers: pd.DataFrame
    notes: tuple[str, ...] = ()
    sources: Mapping[str, str | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_fields(self, ["counts", "bands", "error_types", "notes", "sources"])

    @property
    def time_span_text(self) -> str:
        """The time span as printed ('–' when no row has a start time)."""
        if self.time_span is None:
            return "–"
        a, b = self.time_span
        return _iso(a) if a == b else f"{_iso(a)} to {_iso(b)}"

    def summary(self) -> dict[str, Any]:
        """JSON-safe (:func:`sysid.jsonsafe.json_safe`: NaN as None): counts, system, time
        span, per-parameter robust bands, the files that failed and the outliers."""
        return json_safe({
            "system": self.system, "counts": dict(self.counts),
            "verdict_source": self.verdict_source,
            "time_span": None if self.time_span is None else list(self.time_span),
            "parameters": {p: {"median": b.median, "mad": b.mad, "lo": b.lo, "hi": b.hi,
                               "n": b.n, "unit": SteeringParameters.unit(p)}
                           for p, b in self.bands.items()},
            "limits": None if self.limits is None else limits_summary(self.limits),
            "error_types": dict(self.error_types),
            "failures": self.failures.to_dict("records"),
            "outliers": self.outliers[["order", "file", "outlier_params"]].to_dict("records"),
            "notes": list(self.notes), "sources": dict(self.sources),
        })


def compute_fleet(table: pd.DataFrame, limits: Limits | Mapping | None = None, *,
                  system: str | None = None, sources: Mapping[str, str | None] | None = None
                  ) -> FleetContent:
    """The content of the fleet report from a batch table.

    Parameters
    ----------
    table : pandas.DataFrame
        Rows of ``sysid batch`` (checked with :func:`check_fleet_table`).
    limits : Limits or mapping, optional
        Production limits; with them the pass/fail verdicts are computed here.
    system : str, optional
        Report the rows of this system only (:func:`select_system`); default: the
        limits' system, else the table's one system.
    sources : mapping, optional
        ``table``/``limits`` file names for the title page.

    Raises
    ------
    ParameterError
        A malformed table; the rows mix systems and none was selected; the limits are
        for another system than the rows.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> rows = []
    >>> for k, c in enumerate([150.0, 160.0, 170.0, np.nan]):
    ...     r = {"order": k, "file": f"u{k}.mcap", "system": "epas", "ok": k < 3 or None,
    ...          "error_type": None if k < 3 else "LogFormatError",
    ...          "error": None if k < 3 else "truncated", "outlier": False,
    ...          "outlier_params": ""}
    ...     r.update({p: np.nan for p in FLEET_PARAMETERS})
    ...     r.update({f"{p}_se": np.nan for p in FLEET_PARAMETERS})
    ...     r["c_tb"] = c
    ...     rows.append(r)
    >>> fc = compute_fleet(pd.DataFrame(rows), {"limits": {"c_tb": {"nominal": 155.0,
    ...                                                               "abs_tol": 10.0}}})
    >>> fc.counts["ok"], fc.counts["errors"], fc.counts["fail"], list(fc.failures["file"])
    (3, 1, 1, ['u2.mcap', 'u3.mcap'])
    """
    lim = limits_from(limits)
    t = check_fleet_table(table)
    notes: list[str] = []
    wanted = system or (lim.system if lim is not None else None)
    if wanted is not None:
        before = len(t)
        named = set(t["system"].dropna())
        if system is None and named and wanted not in named:
            raise ParameterError(f"the limits are for system {wanted!r}, the table's rows are "
                                 f"{', '.join(map(repr, sorted(named)))}")
        t = select_system(t, wanted)
        if len(t) < before:
            notes.append(f"{before - len(t)} of {before} rows are of another system and are "
                         f"left out (this report: {wanted.upper()}).")
    found = fleet_system(t)
    if lim is not None and lim.system is not None and found is not None and found != lim.system:
        raise ParameterError(f"the limits are for system {lim.system!r}, the table's rows are "
                             f"{found!r}")
    system = found or wanted
    v = row_verdicts(t, lim)
    ok = np.array([o is True for o in t["ok"]])
    fit_failed = np.array([o is False for o in t["ok"]])
    errors = np.array([o is None for o in t["ok"]])
    source = "limits" if lim is not None else ("table" if "pass" in t.columns else None)
    pv = v["pass"].to_list()
    counts: dict[str, int | None] = {
        "logs": len(t), "ok": int(ok.sum()), "fit_failed": int(fit_failed.sum()),
        "errors": int(errors.sum()),
        "pass": None if source is None else sum(p is True for p in pv),
        "fail": None if source is None else sum(p is False for p in pv),
        "pass_unknown": None if source is None else sum(p is None for p in pv),
        "outliers": int(t["outlier"].sum()),
    }
    if lim is not None and "pass" in t.columns:
        theirs = t["pass"].to_list()
        differ = [t.at[i, "file"] for i in range(len(t))
                  if theirs[i] is not None and pv[i] is not None and theirs[i] != pv[i]]
        if differ:
            notes.append(f"The table's own pass column disagrees with these limits in "
                         f"{len(differ)} row(s) (e.g. {', '.join(differ[:3])}); the report "
                         "uses the limits given.")
    params = fitted_parameters(t)
    fixed = [p for p in FLEET_PARAMETERS if p not in params]
    if fixed and ok.any():
        notes.append(f"Not fitted in any ok row (fixed or missing), not drawn: "
                     f"{', '.join(fixed)}.")
    if not ok.any():
        notes.append("No log was fitted successfully: there are no distributions or control "
                     "charts to draw.")
    if lim is not None:
        unlimited = [p for p in params if p not in lim.parameters]
        if unlimited:
            notes.append(f"No limits for: {', '.join(unlimited)}.")
    start = t["start_time"].to_numpy(float)
    span = (float(np.nanmin(start)), float(np.nanmax(start))) if np.isfinite(start).any() \
        else None
    if span is not None and not np.isfinite(start).all():
        notes.append(f"{int((~np.isfinite(start)).sum())} row(s) without a start time: the "
                     "control charts are drawn over the production order.")
    etypes = pd.Series([e or "error" for e, o in zip(t["error_type"], errors, strict=True) if o],
                       dtype=object).value_counts()
    fitted = outlier_population(t)
    bands = {p: robust_band(t[p].to_numpy(float)[fitted]) for p in params}
    if 0 < int(fitted.sum()) < MIN_POPULATION:
        notes.append(f"Only {int(fitted.sum())} fitted unit(s): the batch flags outliers only "
                     f"among {MIN_POPULATION} or more; the robust bands are for reference.")
    return FleetContent(
        table=t, verdicts=v, limits=lim, system=system, counts=counts,
        verdict_source=source, parameters=params, bands=bands, time_span=span,
        error_types={str(k): int(n) for k, n in etypes.items()},
        failures=failure_rows(t, lim), outliers=outlier_rows(t), notes=tuple(notes),
        sources=dict(sources or {}))
