"""The discrete realization that the exported C code runs, with the integrator as its own state.

The controller runs as explicit Euler at step h (Remark 3.1: A_d = I + hA, B_d = hB,
C and D unchanged), on u = [θp,ref, θp, ωp, M_tb] (rad, rad, rad/s, N·m), giving
M_mot (N·m):

    y[k]   = C x[k] + D u[k]
    x[k+1] = A x[k] + B u[k]

An integrator of the design (an eigenvalue 1 of A_d with a left eigenvector w,
wᵀA_d = wᵀ) is made a coordinate of the state, so that anti-windup can act on it: the
state i where w is largest is replaced by z = wᵀx / w_i, the other states kept (the
transformation T is the identity with row i replaced by w / w_i; when the design holds
the integrator as a state already, w = e_i and T = I, so the exported matrices are the
file's, bit for bit; the unclamped double and float code keeps the given matrices in any
case, :meth:`ExportRealization.as_given`). Then z[k+1] = z[k] + b_zᵀu[k] exactly, and
its DC gain to the output through the other (stable) states,
g = c_z + C_r (I − A_rr)⁻¹ a_rz, says in which direction it winds up.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.frozen import freeze_fields

#: The inputs of the exported step, in order, with their units.
SIGNALS = (("theta_p_ref", "rad"), ("theta_p", "rad"), ("omega_p", "rad/s"), ("M_tb", "N*m"))
#: The output of the exported step and its unit.
OUTPUT = ("M_mot", "N*m")
#: An eigenvalue of A_d within this of 1 is taken for an integrator.
INTEGRATOR_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class ExportRealization:
    """The discrete controller as the C code runs it (see the module docstring).

    Attributes
    ----------
    A, B, C, D : ndarray
        (n, n), (n, 4), (1, n), (1, 4), step ``h``.
    h : float
        Sample time, s.
    integrator : int or None
        Index of the integrator state (its row of A is e_i), None if the design has none.
    integrator_gain : float
        DC gain g from the integrator state to the output (0 without integrator).
    transformed : bool
        Whether the file's state was transformed to make the integrator a state.
    original : tuple of ndarray or None
        The matrices as given, when ``transformed`` (:meth:`as_given`).
    system, source, sha256, gamma, label : str, str, str, float or None, str
        What the header comment says of the source.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    h: float
    integrator: int | None = None
    integrator_gain: float = 0.0
    transformed: bool = False
    original: tuple | None = None
    system: str | None = None
    source: str = ""
    sha256: str = ""
    gamma: float | None = None
    label: str = ""

    def __post_init__(self) -> None:
        freeze_fields(self)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def as_given(self) -> ExportRealization:
        """The realization in the state of its source: itself unless ``transformed``, else
        the given matrices (the integrator then not a state of its own: no anti-windup).

        The plain double and float exports use it, so that their matrices are the file's
        exactly; the saturated and fixed-point ones need the integrator as a state.
        """
        if not self.transformed:
            return self
        return dataclasses.replace(self, A=self.original[0], B=self.original[1],
                                   C=self.original[2], D=self.original[3], integrator=None,
                                   integrator_gain=0.0, transformed=False, original=None)

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (no matrices)."""
        return {"states": self.order, "h": self.h, "integrator": self.integrator,
                "integrator_gain": self.integrator_gain, "transformed": self.transformed,
                "system": self.system, "source": self.source, "sha256": self.sha256,
                "gamma": self.gamma, "label": self.label}


def separate_integrator(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
                        ) -> tuple[tuple[np.ndarray, ...], int | None, float, bool]:
    """(A, B, C, D) with an integrator (eigenvalue 1 of A) as a coordinate state.

    Returns
    -------
    mats : tuple of ndarray
        The transformed matrices (the inputs unchanged when the integrator is a state
        already, or when there is none).
    index : int or None
        The integrator's state, None without one.
    gain : float
        Its DC gain to the output through the other states.
    transformed : bool

    Raises
    ------
    ParameterError
        With more than one integrator (a double integrator has no such form).

    Examples
    --------
    >>> A = np.array([[0.9, 0.5], [0.0, 1.0]]); B = np.array([[1.0, 0, 0, 0], [1.0, -1, 0, 0]])
    >>> mats, i, g, t = separate_integrator(A, B, np.array([[1.0, 2.0]]), np.zeros((1, 4)))
    >>> i, round(g, 12), t    # 2 + 1·(1 - 0.9)^-1·0.5
    (1, 7.0, False)
    """
    n = A.shape[0]
    if n == 0:
        return (A, B, C, D), None, 0.0, False
    lam, W = np.linalg.eig(A.T)
    ones = np.flatnonzero(np.abs(lam - 1.0) < INTEGRATOR_TOL)
    if ones.size == 0:
        return (A, B, C, D), None, 0.0, False
    if ones.size > 1:
        raise ParameterError(f"controller: expected at most one integrator (eigenvalue 1 of "
                             f"A_d), found {ones.size}")
    w = np.real(W[:, ones[0]])
    i = int(np.argmax(np.abs(w)))
    w = w / w[i]
    w[np.abs(w) < 1e-12] = 0.0
    unit = np.eye(n)[i]
    if np.count_nonzero(w) == 1 and np.array_equal(A[i], unit):
        mats, transformed = (A, B, C, D), False  # already a state: the file's matrices
    else:
        T = np.eye(n)
        T[i] = w
        Ti = np.linalg.inv(T)
        mats = (T @ A @ Ti, T @ B, C @ Ti, D)
        mats[0][i] = unit  # exactly: z[k+1] = z[k] + b_z u[k]
        transformed = True
    A2, B2, C2, _ = mats
    rest = [k for k in range(n) if k != i]
    gain = float(C2[0, i])
    if rest:
        Arr = A2[np.ix_(rest, rest)]
        gain += float(C2[0, rest] @ np.linalg.solve(np.eye(len(rest)) - Arr, A2[rest, i]))
    return mats, i, gain, transformed


def build_realization(A: Any, B: Any, C: Any, D: Any, h: float, **meta: Any
                      ) -> ExportRealization:
    """An :class:`ExportRealization` of discrete matrices at step ``h``.

    Raises
    ------
    ParameterError
        Shapes that do not fit [θp,ref, θp, ωp, M_tb] → M_mot, non-finite entries, a
        non-positive step, or more than one integrator.
    """
    A = np.asarray(A, dtype=float)
    A = A.reshape(0, 0) if A.size == 0 else np.atleast_2d(A)
    n = A.shape[0]
    try:
        B = np.asarray(B, dtype=float).reshape(n, 4)
        C = np.asarray(C, dtype=float).reshape(1, n)
        D = np.asarray(D, dtype=float).reshape(1, 4)
    except ValueError:
        raise ParameterError(f"controller: expected A (n,n), B (n,4), C (1,n), D (1,4) with "
                             f"n = {n}") from None
    if A.shape != (n, n) or not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
        raise ParameterError("controller: expected finite matrices A (n,n), B (n,4), C (1,n), "
                             "D (1,4)")
    if not (h > 0 and math.isfinite(h)):
        raise ParameterError(f"h: expected a positive sample time in s, got {h!r}")
    mats, i, g, t = separate_integrator(A, B, C, D)
    return ExportRealization(*mats, h=float(h), integrator=i, integrator_gain=g,
                             transformed=t, original=(A, B, C, D) if t else None, **meta)


def from_controller_file(path: str | Path, *, h: float | None = None) -> ExportRealization:
    """The realization of a controller file (``sysid synth -o``): its ``discrete`` block, or
    the Euler form of its continuous controller at its ``h`` (or ``h``).

    Raises
    ------
    ParameterError
        No step to discretize at, or ``h`` contradicting the file's discrete step.
    """
    from sysid.controllers.controller_file import load_controller
    from sysid.system.loops import euler

    p = Path(path)
    cf = load_controller(p)
    sha = hashlib.sha256(p.read_bytes()).hexdigest()
    if cf.discrete is not None and (h is None or h == cf.h):
        mats, step = cf.discrete, cf.h
    else:
        step = h if h is not None else cf.h
        if step is None:
            raise ParameterError(f"{p.name}: the file has no discrete form; give its step "
                                 "with --h")
        c = cf.controller
        mats = euler(c.A, c.B, c.C, c.D, step)
    return build_realization(*mats, step, system=cf.system, source=p.name, sha256=sha,
                             gamma=cf.gamma_achieved, label=cf.controller.label)


def from_classical(controller: Any, *, h: float = 1e-3, system: str | None = None,
                   source: str = "") -> ExportRealization:
    """The realization of a proper classical controller (its Euler form at ``h``,
    :meth:`~sysid.controllers.ClassicalPosition.euler_matrices` where it has one).

    Raises
    ------
    ParameterError
        An improper controller (the ideal PID: filter ω_p and the reference derivatives).
    """
    import json

    if not hasattr(controller, "euler_matrices"):
        raise ParameterError(f"classical export: expected a ClassicalPosition or "
                             f"StaticTorqueFeedback, got {type(controller).__name__}")
    mats = controller.euler_matrices(h)
    spec = json.dumps(controller.to_spec(), sort_keys=True).encode()
    return build_realization(*mats, h, system=system, source=source or controller.spec_type,
                             sha256=hashlib.sha256(spec).hexdigest(), gamma=None,
                             label=controller.label)
