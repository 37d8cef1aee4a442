"""The parameter file (TOML, docs/architecture.md): written by ``sysid fit``, read by others.

.. code-block:: toml

    system = "epas"
    [parameters]   # every SteeringParameters field, SI
    b_s = 0.1414
    [stderr]       # optional, same keys; fixed parameters omitted
    [fit]          # optional: channels, band_hz, rmse, nrmse, source files

Extra top-level tables (e.g. ``[truth]`` with ``c_p`` and sensor settings
written by the simulator) are kept in :attr:`ParameterFile.extra`.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import tomli_w

from sysid.errors import ParameterError
from sysid.io.atomic import write_text
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import SYSTEMS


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

    def __post_init__(self) -> None:
        if self.system not in SYSTEMS:
            raise ParameterError(f"system: expected one of {SYSTEMS}, got {self.system!r}")
        unknown = [k for k in self.stderr if k not in SteeringParameters.names()]
        if unknown:
            raise ParameterError(f"[stderr]: unknown parameter names {unknown}")
        object.__setattr__(self, "stderr", MappingProxyType(dict(self.stderr)))
        object.__setattr__(self, "fit", MappingProxyType(dict(self.fit)))
        object.__setattr__(self, "extra", MappingProxyType(dict(self.extra)))

    def to_toml(self) -> str:
        doc: dict[str, Any] = {"system": self.system, "parameters": self.parameters.as_dict()}
        if self.stderr:
            doc["stderr"] = dict(self.stderr)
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
        extra = {k: v for k, v in doc.items() if k not in ("system", "parameters", "stderr", "fit")}
        return cls(
            system=str(doc["system"]).lower(),
            parameters=params,
            stderr=doc.get("stderr", {}),
            fit=doc.get("fit", {}),
            extra=extra,
        )


def read_parameter_file(path: str | Path) -> ParameterFile:
    """Read a parameter file (TOML) written by ``sysid fit`` or ``sysid simulate``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"parameter file not found: {p}")
    return ParameterFile.from_toml(p.read_text(encoding="utf-8"), source=str(p))


def write_parameter_file(path: str | Path, content: ParameterFile) -> None:
    """Write a parameter file atomically."""
    write_text(path, content.to_toml())
