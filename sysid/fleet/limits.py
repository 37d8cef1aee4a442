"""End-of-line acceptance of a batch: limits per parameter (a TOML file) and robust outliers.

The limits file::

    system = "epas"          # optional: a row of another system fails ("system")
    max_nrmse = 0.2          # optional: the largest NRMSE allowed on each channel
    require_ok = true        # optional (default true): a fit failing its checks fails ("ok")

    [limits.c_tb]            # one table per limited parameter (SteeringParameters names)
    nominal = 160.0
    rel_tol = 0.1            # |value - nominal| <= rel_tol * |nominal|
    [limits.J_p]
    nominal = 0.2
    abs_tol = 0.02           # or an absolute tolerance, in the parameter's SI unit

:func:`apply_limits` gives each row ``pass`` (True/False; None for an error row) and
``failing`` (the failing parameter names, comma-joined, and ``nrmse``/``ok``/``system``;
:meth:`Limits.check` says why, one text per failed check); :func:`flag_outliers` marks the
units that pass (or have no limits) but sit far from the population: a robust z-score
:data:`ROBUST_Z_FACTOR` (x - median) / MAD beyond :data:`OUTLIER_THRESHOLD` (3.5, Iglewicz
and Hoaglin) on some parameter, per system. The fleet report (:mod:`sysid.report.fleet`)
reads the same file with :func:`read_limits` and draws the same rule.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import ParameterError
from sysid.fleet.row import CHANNELS, PARAMETERS
from sysid.system.parameters import SteeringParameters

__all__ = ["MIN_POPULATION", "OUTLIER_THRESHOLD", "ROBUST_Z_FACTOR", "Limits", "Tolerance",
           "apply_limits", "flag_outliers", "read_limits"]

#: Robust z-score beyond which a unit is an outlier (Iglewicz & Hoaglin's 3.5).
OUTLIER_THRESHOLD = 3.5
#: Fewest fitted units of a system for outlier flags (fewer: no flags).
MIN_POPULATION = 5
#: The robust z-score is ROBUST_Z_FACTOR (x - median) / MAD: 0.6745 = the 0.75 quantile of
#: the standard normal (its MAD), so z is in standard deviations for normal data and a
#: unit is an outlier outside median ± OUTLIER_THRESHOLD / ROBUST_Z_FACTOR · MAD.
ROBUST_Z_FACTOR = 0.6745


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """A parameter's nominal value and tolerance (absolute or relative, one of them).

    >>> t = Tolerance(160.0, rel_tol=0.1)
    >>> t.tol, t.lo, t.hi, t.accepts(170.0), t.accepts(180.0), t.accepts(float("nan"))
    (16.0, 144.0, 176.0, True, False, False)
    """

    nominal: float
    abs_tol: float | None = None
    rel_tol: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.nominal):
            raise ParameterError(f"limits: nominal must be finite, got {self.nominal}")
        if (self.abs_tol is None) == (self.rel_tol is None):
            raise ParameterError("limits: give exactly one of abs_tol and rel_tol, got "
                                 f"abs_tol={self.abs_tol}, rel_tol={self.rel_tol}")
        tol = self.abs_tol if self.abs_tol is not None else self.rel_tol
        if not (math.isfinite(tol) and tol >= 0):
            raise ParameterError(f"limits: a tolerance must be finite and >= 0, got {tol}")

    @property
    def tol(self) -> float:
        """The absolute tolerance."""
        if self.abs_tol is not None:
            return float(self.abs_tol)
        return float(self.rel_tol) * abs(float(self.nominal))

    @property
    def lo(self) -> float:
        """The lower bound nominal - tol (accepted)."""
        return float(self.nominal) - self.tol

    @property
    def hi(self) -> float:
        """The upper bound nominal + tol (accepted)."""
        return float(self.nominal) + self.tol

    def accepts(self, value: float) -> bool:
        """``value`` lies within nominal ± tol (NaN never does)."""
        return bool(math.isfinite(value) and abs(value - self.nominal) <= self.tol)


@dataclasses.dataclass(frozen=True)
class Limits:
    """Acceptance limits of an end-of-line test (the limits file of :mod:`sysid.fleet.limits`).

    >>> lim = Limits.from_dict({"max_nrmse": 0.2, "limits": {"c_tb": {"nominal": 160.0,
    ...                         "rel_tol": 0.1}}})
    >>> lim.failing({"ok": True, "system": "epas", "c_tb": 190.0, "nrmse_G33": 0.05})
    ['c_tb']
    >>> lim.check({"ok": True, "system": "epas", "c_tb": 190.0, "nrmse_G33": 0.25})
    [('c_tb', 'c_tb = 190 outside 144..176 N*m/rad'), ('nrmse', 'nrmse_G33 = 0.25 > 0.2')]
    """

    parameters: Mapping[str, Tolerance]
    max_nrmse: float | None = None
    system: str | None = None
    require_ok: bool = True

    def __post_init__(self) -> None:
        # read-only, like the frozen fields beside it (a copy: the caller's dict stays theirs)
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))

    def __getstate__(self) -> dict[str, Any]:
        # a mappingproxy does not pickle (nor deep-copy): its contents as a dict instead
        return {**self.__dict__, "parameters": dict(self.parameters)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, parameters=MappingProxyType(dict(state["parameters"])))

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, source: str = "limits") -> Limits:
        unknown = set(doc) - {"limits", "max_nrmse", "system", "require_ok"}
        if unknown:
            raise ParameterError(f"{source}: unknown top-level keys {sorted(unknown)}; expected "
                                 "limits, max_nrmse, system, require_ok")
        table = doc.get("limits", {})
        if not isinstance(table, Mapping):
            raise ParameterError(f"{source}: [limits] must be a table of parameter tables")
        params: dict[str, Tolerance] = {}
        for name, spec in table.items():
            if name not in PARAMETERS:
                raise ParameterError(f"{source}: unknown parameter {name!r} in [limits]; "
                                     f"expected one of {', '.join(PARAMETERS)}")
            if not isinstance(spec, Mapping) or "nominal" not in spec:
                raise ParameterError(f"{source}: [limits.{name}] needs nominal and abs_tol or "
                                     "rel_tol")
            extra = set(spec) - {"nominal", "abs_tol", "rel_tol"}
            if extra:
                raise ParameterError(f"{source}: [limits.{name}]: unknown keys {sorted(extra)}")
            where = f"{source}: [limits.{name}]"
            try:
                params[name] = Tolerance(
                    _number(spec["nominal"], f"{where}.nominal"),
                    abs_tol=None if spec.get("abs_tol") is None
                    else _number(spec["abs_tol"], f"{where}.abs_tol"),
                    rel_tol=None if spec.get("rel_tol") is None
                    else _number(spec["rel_tol"], f"{where}.rel_tol"))
            except ParameterError as exc:
                msg = str(exc)
                raise ParameterError(msg if msg.startswith(where) else f"{where}: {msg}"
                                     ) from None
        max_nrmse = doc.get("max_nrmse")
        if max_nrmse is not None:
            max_nrmse = _number(max_nrmse, f"{source}: max_nrmse")
            if not max_nrmse > 0:
                raise ParameterError(f"{source}: max_nrmse must be > 0, got {max_nrmse}")
        system = doc.get("system")
        if system is not None and system not in ("epas", "ffb"):
            raise ParameterError(f"{source}: system must be 'epas' or 'ffb', got {system!r}")
        require_ok = doc.get("require_ok", True)
        if not isinstance(require_ok, bool):
            raise ParameterError(f"{source}: require_ok must be true or false, got "
                                 f"{require_ok!r}")
        return cls(params, max_nrmse, system, require_ok)

    def to_dict(self) -> dict[str, Any]:
        """The TOML document of these limits (inverse of :meth:`from_dict`)."""
        doc: dict[str, Any] = {}
        if self.system is not None:
            doc["system"] = self.system
        if self.max_nrmse is not None:
            doc["max_nrmse"] = self.max_nrmse
        doc["require_ok"] = self.require_ok
        doc["limits"] = {
            n: {"nominal": t.nominal,
                **({"abs_tol": t.abs_tol} if t.abs_tol is not None else {"rel_tol": t.rel_tol})}
            for n, t in self.parameters.items()}
        return doc

    def failing(self, row: Mapping[str, Any]) -> list[str] | None:
        """What fails in one row (empty: it passes); None for an error row."""
        checks = self.check(row)
        if checks is None:
            return None
        return list(dict.fromkeys(name for name, _ in checks))

    def check(self, row: Mapping[str, Any]) -> list[tuple[str, str]] | None:
        """Every failed check of one row as (name, why): the names of :meth:`failing`
        (``nrmse`` once per channel over ``max_nrmse``, the text naming the channel);
        empty: it passes; None for an error row."""
        if row.get("ok") is None or _isna(row.get("ok")):
            return None
        out: list[tuple[str, str]] = []
        if self.system is not None and row.get("system") != self.system:
            out.append(("system", f"system {row.get('system')!r}, the limits are for "
                                  f"{self.system!r}"))
        if self.require_ok and not bool(row.get("ok")):
            why = _first(row.get("reasons")) or _first(row.get("warnings"))
            out.append(("ok", "fit failed its checks" + (f": {why}" if why else "")))
        for name, tol in self.parameters.items():
            x = _num(row.get(name))
            if not tol.accepts(x):
                bounds = f"{tol.lo:.4g}..{tol.hi:.4g} {SteeringParameters.unit(name)}"
                out.append((name, f"{name} = {x:.4g} outside {bounds}" if math.isfinite(x)
                            else f"{name} not fitted (NaN), limits {bounds}"))
        if self.max_nrmse is not None:
            for c in CHANNELS:
                v = _num(row.get(f"nrmse_{c}"))
                if math.isfinite(v) and v > self.max_nrmse:
                    out.append(("nrmse", f"nrmse_{c} = {v:.4g} > {self.max_nrmse:.4g}"))
        return out


def _isna(v: Any) -> bool:
    try:
        return bool(pd.isna(v))
    except (TypeError, ValueError):
        return False


def _is_false(v: Any) -> bool:
    return v is not None and not _isna(v) and not bool(v)


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _number(v: Any, what: str) -> float:
    """A number of the limits file (not a bool, not a string)."""
    if isinstance(v, bool) or not isinstance(v, int | float | np.number):
        raise ParameterError(f"{what}: expected a number, got {v!r}")
    return float(v)


def _first(text: Any) -> str:
    """The first line and '; ' clause of a message ('' for none)."""
    if text is None or _isna(text) or not str(text).strip():
        return ""
    return str(text).strip().splitlines()[0].split("; ")[0].strip()


def read_limits(path: str | os.PathLike) -> Limits:
    """Read a limits file (format in :mod:`sysid.fleet.limits`).

    Raises
    ------
    ParameterError
        Not TOML, or a key or value the format does not allow.
    FileNotFoundError
        No such file.
    """
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"limits {p}: cannot parse ({exc})") from None
    return Limits.from_dict(doc, source=f"limits {p}")


def apply_limits(table: pd.DataFrame, limits: Limits) -> pd.DataFrame:
    """``table`` with the columns ``pass`` (True/False/None) and ``failing`` (str)."""
    passed: list[bool | None] = []
    failing: list[str] = []
    for row in table.to_dict("records"):
        f = limits.failing(row)
        passed.append(None if f is None else not f)
        failing.append("" if f is None else ",".join(f))
    out = table.copy()
    out["pass"] = pd.Series(passed, index=table.index, dtype=object)
    out["failing"] = pd.Series(failing, index=table.index, dtype=object)
    return out


def flag_outliers(table: pd.DataFrame, *, threshold: float = OUTLIER_THRESHOLD,
                  parameters: tuple[str, ...] = PARAMETERS) -> pd.DataFrame:
    """``table`` with ``outlier`` (bool) and ``outlier_params`` (comma-joined names).

    Per system, over the fitted rows (``ok`` not None): a parameter's robust z-score is
    :data:`ROBUST_Z_FACTOR` (x - median) / MAD; a row is an outlier when some |z| exceeds
    ``threshold`` and it does not already fail its limits (``pass`` False). Parameters
    with MAD 0 (fixed, as i_mot) and systems with fewer than :data:`MIN_POPULATION` fitted
    rows are passed over.

    Examples
    --------
    >>> t = pd.DataFrame({"ok": [True] * 6, "system": ["epas"] * 6,
    ...                   "c_tb": [100.0, 101.0, 99.0, 100.5, 99.5, 130.0]})
    >>> flag_outliers(t, parameters=("c_tb",))["outlier"].tolist()
    [False, False, False, False, False, True]
    """
    flags = np.zeros(len(table), dtype=bool)
    names: list[list[str]] = [[] for _ in range(len(table))]
    fitted = np.array([v is not None and not _isna(v) for v in table.get("ok", [])], dtype=bool)
    if len(table) and fitted.any():
        systems = table["system"].astype(object).where(table["system"].notna(), "")
        for system in pd.unique(systems[fitted]):
            rows = np.flatnonzero(fitted & (systems.to_numpy() == system))
            if rows.size < MIN_POPULATION:
                continue
            for p in parameters:
                if p not in table:
                    continue
                x = table[p].to_numpy(dtype=float)[rows]
                finite = np.isfinite(x)
                if finite.sum() < MIN_POPULATION:
                    continue
                med = float(np.median(x[finite]))
                mad = float(np.median(np.abs(x[finite] - med)))
                if not mad > 0:
                    continue
                z = ROBUST_Z_FACTOR * (x - med) / mad
                for i in rows[np.isfinite(z) & (np.abs(z) > threshold)]:
                    names[i].append(p)
        passed = table["pass"].tolist() if "pass" in table else [None] * len(table)
        for i, ps in enumerate(names):
            if ps and _is_false(passed[i]):
                names[i] = []
            flags[i] = bool(names[i])
    out = table.copy()
    out["outlier"] = flags
    out["outlier_params"] = pd.Series([",".join(n) for n in names], index=table.index,
                                      dtype=object)
    return out
