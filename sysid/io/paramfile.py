"""The parameter file (TOML, docs/architecture.md): written by ``sysid fit``, read by others.

.. code-block:: toml

    system = "epas"
    [parameters]   # every SteeringParameters field, SI
    b_s = 0.1414
    [stderr]       # optional, same keys; fixed parameters omitted
    [correlation]  # optional: names (the free parameters), matrix (their correlation)
    [fit]          # optional: ok, reasons, channels, band_hz, rmse, nrmse, source files

``[stderr]`` and ``[correlation]`` together are the fit's covariance of the free
parameters (:meth:`ParameterFile.covariance`); :mod:`sysid.robustness` samples plants
from it.

``[fit]`` of a file written by ``sysid fit`` carries the fit's verdict: ``ok``
(bool) and ``reasons`` (why it failed its checks, empty when ok;
:attr:`sysid.identification.result.FitResult.reasons`). Reading a file whose fit
is not ok logs a warning (:func:`read_parameter_file`), so that every consumer
(``sysid synth``, ``compare``, ``simulate``, ``report``) says so.

Extra top-level tables (e.g. ``[truth]`` with ``c_p`` and sensor settings
written by the simulator) are kept in :attr:`ParameterFile.extra`.
"""

from __future__ import annotations

import logging
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import tomli_w

from sysid.errors import ParameterError
from sysid.io.atomic import write_text
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import SYSTEMS

log = logging.getLogger(__name__)


def _toml_safe(obj: Any) -> Any:
    """TOML has no null: drop None values, turn NaN into the string "nan"."""
    if isinstance(obj, Mapping):
        return {str(k): _toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [_toml_safe(v) for v in obj if v is not None]
    if hasattr(obj, "item") and not isinstance(obj, str):  # numpy scalar
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


@dataclass(frozen=True)
class ParameterFile:
    """Contents of a parameter file.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> pf = ParameterFile("epas", EPAS)
    >>> ParameterFile.from_toml(pf.to_toml()).parameters == EPAS
    True
    """

    system: str
    parameters: SteeringParameters
    stderr: Mapping[str, float] = field(default_factory=dict)
    fit: Mapping[str, Any] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    correlation: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.system not in SYSTEMS:
            raise ParameterError(f"system: expected one of {SYSTEMS}, got {self.system!r}")
        unknown = [k for k in self.stderr if k not in SteeringParameters.names()]
        if unknown:
            raise ParameterError(f"[stderr]: unknown parameter names {unknown}")
        object.__setattr__(self, "correlation", MappingProxyType(
            _checked_correlation(self.correlation, self.stderr)))
        ok = self.fit.get("ok")
        if ok is not None and not isinstance(ok, bool):
            raise ParameterError(f"[fit] ok: expected true or false, got {ok!r}")
        reasons = self.fit.get("reasons", [])
        if not isinstance(reasons, list | tuple) or not all(isinstance(r, str) for r in reasons):
            raise ParameterError(f"[fit] reasons: expected a list of strings, got {reasons!r}")
        object.__setattr__(self, "stderr", MappingProxyType(dict(self.stderr)))
        object.__setattr__(self, "fit", MappingProxyType(dict(self.fit)))
        object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))

    @property
    def ok(self) -> bool | None:
        """The verdict of the fit that wrote the file (``[fit] ok``); None when not recorded.

        Examples
        --------
        >>> from sysid.system.presets import EPAS
        >>> ParameterFile("epas", EPAS).ok is None
        True
        >>> ParameterFile("epas", EPAS, fit={"ok": False, "reasons": ["G23: NRMSE 0.9"]}).reasons
        ('G23: NRMSE 0.9',)
        """
        return self.fit.get("ok")

    @property
    def reasons(self) -> tuple[str, ...]:
        """Why that fit failed its checks (``[fit] reasons``; empty when ok or not recorded)."""
        return tuple(self.fit.get("reasons", ()))

    def covariance(self) -> tuple[tuple[str, ...], np.ndarray]:
        """The free parameters' names and covariance (SI units squared) from [stderr] and
        [correlation]; without [correlation] the parameters are taken as uncorrelated.

        Examples
        --------
        >>> from sysid.system.presets import EPAS
        >>> pf = ParameterFile("epas", EPAS, stderr={"J_s": 0.001, "c_tb": 2.0},
        ...                    correlation={"names": ["J_s", "c_tb"],
        ...                                 "matrix": [[1.0, 0.5], [0.5, 1.0]]})
        >>> names, cov = pf.covariance()
        >>> names, float(cov[0, 1])
        (('J_s', 'c_tb'), 0.001)
        """
        names = tuple(n for n in SteeringParameters.names() if n in self.stderr)
        se = np.array([float(self.stderr[n]) for n in names])
        corr = np.eye(len(names))
        if self.correlation:
            order = [list(self.correlation["names"]).index(n) for n in names]
            corr = np.asarray(self.correlation["matrix"], dtype=float)[np.ix_(order, order)]
        return names, corr * np.outer(se, se)

    def to_toml(self) -> str:
        doc: dict[str, Any] = {"system": self.system, "parameters": self.parameters.as_dict()}
        if self.stderr:
            doc["stderr"] = dict(self.stderr)
        if self.correlation:
            doc["correlation"] = {"names": list(self.correlation["names"]),
                                  "matrix": [list(r) for r in self.correlation["matrix"]]}
        if self.fit:
            doc["fit"] = dict(self.fit)
        for key, value in self.extra.items():
            doc[key] = value
        return tomli_w.dumps(_toml_safe(doc))

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>") -> ParameterFile:
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"{source}: not valid TOML ({exc})") from None
        if "system" not in doc or "parameters" not in doc:
            raise ParameterError(
                f"{source}: expected a top-level 'system' and a [parameters] table, found "
                f"keys {sorted(doc)}"
            )
        try:
            params = SteeringParameters.from_dict(doc["parameters"])
        except ParameterError as exc:
            raise ParameterError(f"{source}: [parameters]: {exc}") from None
        extra = {k: v for k, v in doc.items()
                 if k not in ("system", "parameters", "stderr", "fit", "correlation")}
        try:
            return cls(
                system=str(doc["system"]).lower(),
                parameters=params,
                stderr=doc.get("stderr", {}),
                fit=doc.get("fit", {}),
                extra=extra,
                correlation=doc.get("correlation", {}),
            )
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None


def _checked_correlation(corr: Mapping[str, Any], stderr: Mapping[str, float]
                         ) -> dict[str, Any]:
    """[correlation] validated: names known and with a standard error, matrix square,
    symmetric, unit diagonal, entries in [-1, 1] (NaN where not identifiable)."""
    if not corr:
        return {}
    if set(corr) != {"names", "matrix"}:
        raise ParameterError(f"[correlation]: expected the keys names and matrix, got "
                             f"{sorted(corr)}")
    names = [str(n) for n in corr["names"]]
    missing = [n for n in names if n not in stderr]
    if missing:
        raise ParameterError(f"[correlation]: names {missing} have no [stderr] entry")
    try:
        m = np.asarray(corr["matrix"], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("[correlation] matrix: expected a square table of numbers") from None
    k = len(names)
    if m.shape != (k, k):
        raise ParameterError(f"[correlation] matrix: expected {k}x{k} for {k} names, got "
                             f"shape {m.shape}")
    fin = np.isfinite(m)
    if (not np.array_equal(fin, fin.T) or np.any(np.abs(m[fin] - m.T[fin]) > 1e-9)
            or np.any(np.abs(m[fin]) > 1 + 1e-9) or np.any(np.abs(np.diag(m)[np.isfinite(
                np.diag(m))] - 1) > 1e-9)):
        raise ParameterError("[correlation] matrix: expected a symmetric correlation matrix "
                             "(unit diagonal, entries in [-1, 1])")
    return {"names": tuple(names), "matrix": tuple(tuple(float(v) for v in r) for r in m)}


def read_parameter_file(path: str | Path) -> ParameterFile:
    """Read a parameter file (TOML) written by ``sysid fit`` or ``sysid simulate``.

    A file whose ``[fit]`` says ``ok = false`` is read, and a warning names its
    reasons (logger ``sysid.io.paramfile``): the values are not a result to rely on.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"parameter file not found: {p}")
    pf = ParameterFile.from_toml(p.read_text(encoding="utf-8"), source=str(p))
    if pf.ok is False:
        log.warning("%s: the fit that wrote this file failed its checks (%s); its parameters "
                    "are not a result to rely on", p, "; ".join(pf.reasons) or "no reason given")
    return pf


def write_parameter_file(path: str | Path, content: ParameterFile) -> None:
    """Write a parameter file atomically."""
    write_text(path, content.to_toml())
