"""Any proper linear controller on [θp,ref, θp, ωp, M_tb] -> M_mot (e.g. the H∞ design)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.controllers.base import MEASUREMENTS, Controller, Realization, quote
from sysid.errors import ParameterError

INPUTS = ("theta_p_ref", *MEASUREMENTS)


@dataclass(frozen=True, kw_only=True, eq=False)
class StateSpaceController(Controller):
    """M_mot = C x + D [θp,ref, θp, ωp, M_tb], x' = A x + B [θp,ref, θp, ωp, M_tb].

    All signs are inside the matrices (no implied negative feedback).

    Parameters
    ----------
    A, B, C, D : array_like
        (n, n), (n, 4), (1, n), (1, 4).
    name : str
        Short identifier used in tables and JSON (e.g. ``"hinf"``).
    label : str
        Legend text.

    Examples
    --------
    >>> k = StateSpaceController(A=[[0.0]], B=[[1.0, -1.0, 0, 0]], C=[[2.0]],
    ...                          D=[[5.0, -5.0, -0.1, 0.0]], name="pi")
    >>> from sysid.controllers import from_spec
    >>> from_spec(k.to_spec()).D.tolist()
    [[5.0, -5.0, -0.1, 0.0]]
    """

    spec_type = "statespace"

    A: Any
    B: Any
    C: Any
    D: Any
    name_: str = "statespace"
    label_: str = ""

    def __init__(self, *, A, B, C, D, name: str = "statespace", label: str = "") -> None:
        try:
            A = np.asarray(A, dtype=float)
            A = A.reshape(0, 0) if A.size == 0 else np.atleast_2d(A)
            n = A.shape[0]
            B = np.asarray(B, dtype=float).reshape(n, 4)
            C = np.asarray(C, dtype=float).reshape(1, n)
            D = np.asarray(D, dtype=float).reshape(1, 4)
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"state-space controller: expected A (n,n), B (n,4), C (1,n), D (1,4) of numbers "
                f"on inputs {INPUTS}; {quote(str(exc))}"
            ) from None
        for key, value in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(value)):
                raise ParameterError(f"state-space controller: {key} has non-finite entries")
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "name_", str(name))
        object.__setattr__(self, "label_", str(label) or str(name))

    @property
    def name(self) -> str:
        return self.name_

    @property
    def label(self) -> str:
        return self.label_

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StateSpaceController):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in "ABCD")

    def __hash__(self) -> int:
        return hash((self.name_, self.A.tobytes(), self.D.tobytes()))

    def realization(self) -> Realization:
        n = self.order
        return Realization(
            self.A, self.B, self.C, self.D, np.zeros((1, 4)), np.zeros((1, 4)),
            reference="theta_p_ref", state_names=tuple(f"xk{i}" for i in range(n)),
        )

    @classmethod
    def from_statespace(cls, sys, *, name: str = "statespace", label: str = ""):
        """From a ``control.StateSpace`` with 4 inputs [θp,ref, θp, ωp, M_tb] and 1 output."""
        if sys.ninputs != 4 or sys.noutputs != 1:
            raise ParameterError(
                f"expected a controller with 4 inputs {INPUTS} and 1 output, got "
                f"{sys.ninputs} inputs and {sys.noutputs} outputs"
            )
        return cls(A=sys.A, B=sys.B, C=sys.C, D=sys.D, name=name, label=label)

    def to_spec(self) -> dict[str, Any]:
        return {
            "type": self.spec_type, "name": self.name, "label": self.label,
            "inputs": list(INPUTS), "outputs": ["M_mot"],
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
        }

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> StateSpaceController:
        missing = [k for k in "ABCD" if k not in spec]
        if missing:
            raise ParameterError(f"statespace spec: missing matrices {missing}")
        if list(spec.get("inputs", INPUTS)) != list(INPUTS):
            raise ParameterError(
                f"statespace spec: expected inputs {list(INPUTS)}, got {quote(spec.get('inputs'))}"
            )
        return cls(
            A=spec["A"], B=spec["B"], C=spec["C"], D=spec["D"],
            name=spec.get("name", "statespace"), label=spec.get("label", ""),
        )
