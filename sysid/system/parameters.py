"""Physical parameters of the 2-DOF steering model (paper, section II-A, Table I)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sysid.errors import ParameterError


def _param(unit: str, meaning: str) -> Any:
    return field(metadata={"unit": unit, "meaning": meaning})


@dataclass(frozen=True)
class SteeringParameters:
    """Parameters of the 2-DOF steering model of eq. (1), SI units.

    Parameters
    ----------
    b_s : float
        Steering (wheel/column) viscous damping, N·m·s/rad.
    J_s : float
        Steering-wheel inertia, kg·m².
    c_tb : float
        Torsion-bar stiffness, N·m/rad.
    k_tb : float
        Torsion-bar damping, N·m·s/rad.
    b_p : float
        Pinion viscous damping (motor and rack translated to the pinion), N·m·s/rad.
    J_p : float
        Pinion inertia (motor and rack translated to the pinion), kg·m².
    i_mot : float
        Motor-to-pinion gear ratio, dimensionless (the motor torque acts as i_mot·M_mot).

    Raises
    ------
    ParameterError
        If any value is not a finite, strictly positive number.

    References
    ----------
    Chugh, Bruzelius, Kulcsár, "Robust H∞ Position Controller for Steering
    Systems", eq. (1) and Table I.

    Examples
    --------
    >>> p = SteeringParameters(b_s=0.1414, J_s=0.0337, c_tb=143.24, k_tb=0.2292,
    ...                        b_p=0.2964, J_p=0.1658, i_mot=25.0)
    >>> p.replace(J_s=0.04).J_s
    0.04
    """

    b_s: float = _param("N*m*s/rad", "steering damping")
    J_s: float = _param("kg*m^2", "steering inertia")
    c_tb: float = _param("N*m/rad", "torsion bar stiffness")
    k_tb: float = _param("N*m*s/rad", "torsion bar damping")
    b_p: float = _param("N*m*s/rad", "pinion damping")
    J_p: float = _param("kg*m^2", "pinion inertia")
    i_mot: float = _param("-", "motor-to-pinion gear ratio")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ParameterError(
                        f"{f.name}: expected a finite positive number, got {value!r}"
                    ) from None
            value = float(value)
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(
                    f"{f.name}: expected a finite positive number ({f.metadata['unit']}), "
                    f"got {value!r}"
                )
            object.__setattr__(self, f.name, value)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Field names in the order of Table I."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def unit(cls, name: str) -> str:
        """SI unit of a field."""
        return cls._field(name).metadata["unit"]

    @classmethod
    def meaning(cls, name: str) -> str:
        """Description of a field, as in Table I."""
        return cls._field(name).metadata["meaning"]

    @classmethod
    def _field(cls, name: str) -> dataclasses.Field:
        for f in dataclasses.fields(cls):
            if f.name == name:
                return f
        raise ParameterError(f"unknown steering parameter {name!r}; expected one of {cls.names()}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SteeringParameters:
        """Build from a mapping holding every field (extra keys are an error)."""
        missing = [n for n in cls.names() if n not in values]
        extra = [k for k in values if k not in cls.names()]
        if missing or extra:
            raise ParameterError(
                f"steering parameters: missing {missing or 'none'}, unknown {extra or 'none'}; "
                f"expected exactly {list(cls.names())}"
            )
        return cls(**{n: values[n] for n in cls.names()})

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{name: value}`` dict (JSON-safe)."""
        return {n: getattr(self, n) for n in self.names()}

    def replace(self, **changes: float) -> SteeringParameters:
        """A copy with some fields changed (validated again)."""
        for name in changes:
            self._field(name)
        return dataclasses.replace(self, **changes)
