"""The state space a validation simulates: a grey-box model at its fitted values.

:class:`LinearPlant` is the continuous-time state space x' = A x + B u, y = C x + D u
of a grey-box model over named logged inputs and outputs, with the direction the
friction check injects a signal along (a generalized force on the driven body: the
pinion torque, N·m; the force on a mass, N) and, for a two-mass model with a measured
coupling torque (the torsion bar's M_tb), that output's name for the backlash check.
:func:`linear_plant` builds it for the project's models
(:class:`~sysid.identification.greybox.SteeringGreyBox`,
:class:`~sysid.identification.greybox.MassDamper`,
:class:`~sysid.identification.greybox.TwoInertia`); a user-defined model provides
``linear_plant(values) -> LinearPlant`` itself.

:func:`simulate` discretizes it with the one ZOH of the project
(:func:`sysid.system.loops.zoh`) at the log's rate; :func:`close_with` closes it with
a discrete controller (the explicit Euler form the rig runs, Remark 3.1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from sysid.errors import ParameterError
from sysid.frozen import freeze_fields
from sysid.identification.greybox import (
    GreyBoxModel,
    MassDamper,
    SteeringGreyBox,
    TwoInertia,
)
from sysid.simulation.discrete import lsim_modal
from sysid.system.loops import controller_matrices, zoh
from sysid.system.model import measurement_matrix, plant_matrices

__all__ = ["DiscreteSystem", "LinearPlant", "close_with", "free_response", "linear_plant",
           "simulate"]


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """A grey-box model's continuous state space over named logged signals.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        (n, n), (n, m), (p, n), (p, m); B and D over :attr:`inputs`.
    inputs, outputs : tuple of str
        Signal names (the recording's columns after the caller's renaming).
    excitation : str
        The input the independence test correlates with (open loop).
    force : numpy.ndarray
        (n,) state derivative per unit generalized force on the driven body.
    force_unit : str
    velocity : str
        The output that is the driven body's velocity (friction acts on its sign).
    position : str or None
        Its position output (the velocity is derived from it when not logged).
    integrating : tuple of str
        Outputs with a pole at the origin (drift in an open-loop simulation).
    coupling_torque : str or None
        The output that is the torque in the coupling of a two-mass model (M_tb).
    controller_outputs : tuple of str
        The outputs a closed-loop controller reads, in its input order.
    velocity_unit : str
        Unit of :attr:`velocity` (the viscous correction is per unit of it).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    excitation: str
    force: np.ndarray
    force_unit: str
    velocity: str
    position: str | None = None
    integrating: tuple[str, ...] = ()
    coupling_torque: str | None = None
    controller_outputs: tuple[str, ...] = ()
    velocity_unit: str = "rad/s"

    def __post_init__(self) -> None:
        n, m, p = self.A.shape[0], len(self.inputs), len(self.outputs)
        shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
        for name, want in shapes.items():
            got = np.shape(getattr(self, name))
            if got != want:
                raise ParameterError(f"LinearPlant.{name}: expected shape {want}, got {got}")
        if self.excitation not in self.inputs:
            raise ParameterError(f"LinearPlant: excitation {self.excitation!r} is not an input "
                                 f"{self.inputs}")
        freeze_fields(self)

    def select(self, inputs: tuple[str, ...], outputs: tuple[str, ...]) -> LinearPlant:
        """The same plant over a subset of its inputs and outputs (those logged)."""
        ii = [self.inputs.index(s) for s in inputs]
        oo = [self.outputs.index(s) for s in outputs]
        return LinearPlant(
            self.A, np.asarray(self.B)[:, ii], np.asarray(self.C)[oo],
            np.asarray(self.D)[np.ix_(oo, ii)], tuple(inputs), tuple(outputs),
            self.excitation, self.force, self.force_unit, self.velocity, self.position,
            tuple(s for s in self.integrating if s in outputs),
            self.coupling_torque if self.coupling_torque in outputs else None,
            self.controller_outputs, self.velocity_unit)


def _steering(values: Mapping[str, float]) -> LinearPlant:
    c_p = float(values.get("c_p", 0.0))
    A, B = plant_matrices(values, 1.0 / values["J_s"], c_p=c_p)
    Cm = measurement_matrix(values)
    C = np.vstack([Cm, [0.0, 1.0, 0.0, 0.0]])
    return LinearPlant(
        A, B[:, [2, 1]], C, np.zeros((4, 2)), ("M_mot", "M_d"),
        ("theta_p", "omega_p", "M_tb", "omega_s"), "M_mot", -B[:, 1], "N*m", "omega_p",
        "theta_p", ("theta_p",) if c_p == 0.0 else (), "M_tb", ("theta_p", "omega_p", "M_tb"))


def _mass_damper(values: Mapping[str, float]) -> LinearPlant:
    m, b, g = values["m"], values["b"], values["gain"]
    A = np.array([[0.0, 1.0], [0.0, -b / m]])
    return LinearPlant(A, np.array([[0.0], [g / m]]), np.eye(2), np.zeros((2, 1)), ("u",),
                       ("x", "v"), "u", np.array([0.0, 1.0 / m]), "N", "v", "x", ("x",),
                       velocity_unit="m/s")


def _two_inertia(values: Mapping[str, float]) -> LinearPlant:
    # eq. (1)-(2) with the motor as the pinion and the load as the wheel side
    v = {"J_s": values["J_l"], "b_s": values["b_l"], "c_tb": values["c"], "k_tb": values["k"],
         "J_p": values["J_m"], "b_p": values["b_m"], "i_mot": values["gain"]}
    A, B = plant_matrices(v, 1.0 / v["J_s"])
    C = np.eye(4)[[2, 0, 3, 1]]  # theta_m, theta_l, omega_m, omega_l
    return LinearPlant(A, B[:, [2]], C, np.zeros((4, 1)), ("u",),
                       ("theta_m", "theta_l", "omega_m", "omega_l"), "u", -B[:, 1],
                       "N*m/gain", "omega_m", "theta_m", ("theta_m", "theta_l"))


def linear_plant(model: Any, values: Mapping[str, float]) -> LinearPlant:
    """The :class:`LinearPlant` of a grey-box ``model`` at ``values``.

    Steering (eq. 2): inputs M_mot and (when logged) the rack torque M_d, outputs
    θp, ωp, M_tb, ωs; the pinion is the driven body (force in N·m at the pinion), the
    torsion bar the coupling. Mass–damper: input ``u`` (force = gain·u), outputs ``x``
    and ``v``. Two-inertia drive: input ``u``, outputs θm, θl, ωm, ωl. A model that
    defines ``linear_plant(values)`` is asked first (a user-defined model must); a
    plant closed with a known controller (the direct closed-loop fit's
    :class:`~sysid.identification.routes.ClosedLoopGreyBox`) gives its plant's.

    Raises
    ------
    ParameterError
        A model of another kind without ``linear_plant``.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> p = linear_plant(SteeringGreyBox.create(EPAS), EPAS.as_dict())
    >>> p.inputs, p.outputs[:3], p.integrating
    (('M_mot', 'M_d'), ('theta_p', 'omega_p', 'M_tb'), ('theta_p',))
    """
    vals = {k: float(v) for k, v in values.items()}
    inner = getattr(model, "plant", None)  # a plant closed with a known controller
    if isinstance(inner, GreyBoxModel) and not callable(getattr(model, "linear_plant", None)):
        return linear_plant(inner, values)
    own = getattr(model, "linear_plant", None)
    if callable(own):  # first: a subclass of a project model may change its dynamics
        plant = own(vals)
        if not isinstance(plant, LinearPlant):
            raise ParameterError(f"{type(model).__name__}.linear_plant: expected a LinearPlant, "
                                 f"got {type(plant).__name__}")
        return plant
    if isinstance(model, SteeringGreyBox):
        return _steering(vals)
    if isinstance(model, MassDamper):
        return _mass_damper(vals)
    if isinstance(model, TwoInertia):
        return _two_inertia(vals)
    raise ParameterError(
        f"{type(model).__name__}: a time-domain validation needs the model's state space; "
        "define linear_plant(values) -> sysid.validation.LinearPlant")


@dataclass(frozen=True, eq=False)
class DiscreteSystem:
    """x[k+1] = A x[k] + B w[k], y[k] = C x[k] + D w[k] at sample time ``dt``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    def response(self, w: np.ndarray) -> np.ndarray:
        """Outputs (N, p) from x[0] = 0 for inputs ``w`` (N, m)."""
        w = np.asarray(w, dtype=float).reshape(len(w), -1)
        X = lsim_modal(self.A, self.B, w)
        return X @ self.C.T + w @ self.D.T


def _foh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ0, Γ1) of an input interpolated linearly between samples (first-order hold).

    x[k+1] = Φ x[k] + Γ0 u[k] + Γ1 (u[k+1] − u[k]), from one exponential of
    [[A dt, B dt, 0], [0, 0, I], [0, 0, 0]] (Franklin, Powell & Workman, §6.3).
    """
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n:n + m], M[n:n + m, n + m:] = A * dt, B * dt, np.eye(m)
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def simulate(plant: LinearPlant, dt: float, extra: np.ndarray | None = None,
             extra_D: np.ndarray | None = None) -> DiscreteSystem:
    """The discretization at ``dt`` over [inputs, extra columns] (extra: (n, k) directions).

    The excitation (the motor torque, which the drive holds over a sample) goes through
    the zero-order hold of :func:`sysid.system.loops.zoh`; every other logged input
    (a rack torque M_d acts continuously) through a first-order hold, written as a
    state space in ξ = x − Γ1 u (B = ΦΓ1 + Γ0 − Γ1, D += CΓ1): holding such an input
    would delay it by half a sample. The extra directions (the friction force) are
    held. ``extra_D`` (p, k): their feedthrough to the outputs (default none).
    """
    A = np.asarray(plant.A)
    Bx = np.asarray(plant.B) if extra is None else np.column_stack([plant.B, extra])
    Ad, Bd = zoh(A, Bx, dt)
    C = np.asarray(plant.C)
    D = np.zeros((len(plant.outputs), Bx.shape[1]))
    D[:, : len(plant.inputs)] = plant.D
    if extra_D is not None:
        D[:, len(plant.inputs):] = extra_D
    smooth = [i for i, name in enumerate(plant.inputs) if name != plant.excitation]
    if smooth:
        Phi, G0, G1 = _foh(A, Bx[:, smooth], dt)
        Bd[:, smooth] = Phi @ G1 + G0 - G1
        D[:, smooth] += C @ G1
    return DiscreteSystem(Ad, Bd, C, D, float(dt))


def free_response(sys_d: DiscreteSystem, n: int) -> np.ndarray:
    """C A^k e_i for k < n, every state i: (n, p, n_states), the free response's basis."""
    ns = sys_d.A.shape[0]
    imp = np.zeros((n + 1, 1))
    imp[0] = 1.0
    basis = np.empty((n, sys_d.C.shape[0], ns))
    for i in range(ns):
        # x[0] = 0, x[1] = e_i, x[k] = A^(k-1) e_i
        X = lsim_modal(sys_d.A, np.eye(ns)[:, [i]], imp)[1:]
        basis[:, :, i] = X @ sys_d.C.T
    return basis


def close_with(open_d: DiscreteSystem, plant: LinearPlant, controller_d: Any,
               n_ref: int) -> DiscreteSystem:
    """The discrete plant closed with a discrete controller on [ref…, measured outputs].

    ``open_d`` is :func:`simulate` of ``plant`` over [M_mot, other inputs…]: its first
    input is the controller's output. The controller (A_k, B_k, C_k, D_k) reads the
    ``n_ref`` reference channels and :attr:`LinearPlant.controller_outputs`. The loop's
    inputs are [ref…, the plant's other inputs…], its outputs the plant's outputs and
    then M_mot.
    """
    Ak, Bk, Ck, Dk = controller_matrices(controller_d)
    rows = [plant.outputs.index(s) for s in plant.controller_outputs]
    Cm, Dm = open_d.C[rows], open_d.D[rows, 1:]
    if np.any(open_d.D[rows, 0] != 0.0):
        raise ParameterError("closed loop: a measured output with feedthrough from M_mot")
    Ad, Bu, Bw = open_d.A, open_d.B[:, :1], open_d.B[:, 1:]
    Dkr, Dky, Bkr, Bky = Dk[:, :n_ref], Dk[:, n_ref:], Bk[:, :n_ref], Bk[:, n_ref:]
    nx, nk = Ad.shape[0], Ak.shape[0]
    A = np.block([[Ad + Bu @ Dky @ Cm, Bu @ Ck], [Bky @ Cm, Ak]])
    B = np.block([[Bu @ Dkr, Bw + Bu @ Dky @ Dm], [Bkr, Bky @ Dm]])
    Ku = np.hstack([Dky @ Cm, Ck])
    C = np.vstack([np.hstack([open_d.C, np.zeros((open_d.C.shape[0], nk))]), Ku])
    D = np.vstack([np.hstack([np.zeros((open_d.C.shape[0], n_ref)), open_d.D[:, 1:]]),
                   np.hstack([Dkr, Dky @ Dm])])
    if not math.isfinite(float(np.max(np.abs(np.linalg.eigvals(A))))) or nx == 0:
        raise ParameterError("closed loop: not a finite system")
    return DiscreteSystem(A, B, C, D, open_d.dt)
