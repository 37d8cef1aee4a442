"""Exact closed loops of the steering model with any controller of :mod:`sysid.controllers`.

The closed loop keeps the exogenous inputs w = [ref, M_arm, M_d] and, for the
ideal classical PID, the reference derivatives as feedforward terms:

    X' = A X + B0 w + B1 w' + B2 w''
    y  = C X + D0 w + D1 w' + D2 w''

with outputs y = [ωs, θp, ωp, M_tb, M_mot, e] (e = ref − tracked signal).
Measured derivatives in the controller (the β3·ω̇p term of eq. 3) are solved
out exactly: u·(1 − D1_y C_m B_u) = …, i.e. β3 adds β3·i_mot to the pinion
inertia.

Rigid-body mode: with a free steering wheel, no rack stiffness (c_p = 0) and a
controller that never uses θp (the torque PI), the common rotation of wheel
and pinion is neither controllable nor observable from anything but θp; it is
a pole exactly at s = 0. It is removed structurally — coordinates
[θs − θp, ωs, ωp, …] — and reported in :attr:`ClosedLoop.rigid_body_mode`, so
no tolerance ever decides stability.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sysid.controllers.base import Controller, Realization
from sysid.errors import ParameterError
from sysid.system.model import OUTPUTS as PLANT_OUTPUTS
from sysid.system.model import SteeringModel, check_freq_hz

CL_OUTPUTS = (*PLANT_OUTPUTS, "M_mot", "e")


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A closed loop with polynomial-in-s input terms (see module docstring).

    Attributes
    ----------
    A : (n, n); B : (3, n, 3) for w, w', w''; C : (m, n); D : (3, m, 3)
    inputs : names of w; outputs : names of y; states : names of X
    rigid_body_mode : bool
        True when the pole at s = 0 of the free rigid rotation was removed (θp is
        then not an output).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]
    rigid_body_mode: bool = False

    def poles(self) -> np.ndarray:
        """Closed-loop eigenvalues, rad/s (the removed rigid-body pole excluded)."""
        return np.linalg.eigvals(self.A)

    def max_real_pole(self) -> float:
        return float(np.max(self.poles().real))

    def is_stable(self) -> bool:
        """All remaining eigenvalues strictly in the open left half plane."""
        return bool(self.max_real_pole() < 0.0)

    def _index(self, names: Sequence[str] | str | None, pool: tuple[str, ...], what: str):
        if names is None:
            return list(range(len(pool)))
        if isinstance(names, str):
            names = [names]
        missing = [n for n in names if n not in pool]
        if missing:
            raise ParameterError(f"closed loop has no {what} {missing}; it has {list(pool)}")
        return [pool.index(n) for n in names]

    def frequency_response(
        self,
        freq_hz: np.ndarray,
        outputs: Sequence[str] | str | None = None,
        inputs: Sequence[str] | str | None = None,
    ) -> np.ndarray:
        """Complex response, shape (n_out, n_in, n_freq), evaluated exactly (batched solves)."""
        f = check_freq_hz(freq_hz)
        oi = self._index(outputs, self.outputs, "output")
        ii = self._index(inputs, self.inputs, "input")
        s = 2j * np.pi * f
        Bs = self.B[0][:, ii][None] + s[:, None, None] * self.B[1][:, ii] \
            + (s**2)[:, None, None] * self.B[2][:, ii]
        n = self.A.shape[0]
        X = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A, Bs)  # (f, n, k)
        H = np.einsum("mn,fnk->mkf", self.C[oi], X)
        for p in range(3):
            H = H + self.D[p][np.ix_(oi, ii)][:, :, None] * (s**p)[None, None, :]
        return H

    def is_proper(self, outputs=None, inputs=None) -> bool:
        D1, D2 = self._proper_terms(outputs, inputs)[1:]
        return not (np.any(D1) or np.any(D2))

    def _proper_terms(self, outputs, inputs):
        oi = self._index(outputs, self.outputs, "output")
        ii = self._index(inputs, self.inputs, "input")
        A, C = self.A, self.C[oi]
        B0, B1, B2 = (self.B[p][:, ii] for p in range(3))
        D0, D1, D2 = (self.D[p][np.ix_(oi, ii)] for p in range(3))
        # C (sI-A)^-1 s B1 = C B1 + C A (sI-A)^-1 B1 ; s^2 B2 similarly (see module docstring)
        B_eff = B0 + A @ B1 + A @ A @ B2
        D_eff0 = D0 + C @ B1 + C @ A @ B2
        D_eff1 = D1 + C @ B2
        return (B_eff, D_eff0), D_eff1, D2

    def state_space(self, outputs=None, inputs=None):
        """A proper ``control.StateSpace`` of the selected channels.

        Raises
        ------
        ParameterError
            If a selected channel is improper (e.g. ω_p/θp,ref with the ideal PID).
        """
        import control

        (B_eff, D_eff0), D1, D2 = self._proper_terms(outputs, inputs)
        if np.any(D1) or np.any(D2):
            raise ParameterError(
                "the selected closed-loop channels are improper (the ideal PID's exact "
                "derivatives reach them); use frequency_response() or a derivative filter"
            )
        oi = self._index(outputs, self.outputs, "output")
        ii = self._index(inputs, self.inputs, "input")
        return control.ss(
            self.A, B_eff, self.C[oi], D_eff0,
            inputs=[self.inputs[i] for i in ii], outputs=[self.outputs[i] for i in oi],
            states=list(self.states),
        )


def close_loop(model: SteeringModel, controller: Controller) -> ClosedLoop:
    """Form the exact closed loop of ``model`` with ``controller``.

    Parameters
    ----------
    model : SteeringModel
    controller : Controller
        Any controller of :mod:`sysid.controllers` (ideal or proper).

    Returns
    -------
    ClosedLoop
        Inputs [ref, M_arm, M_d]; outputs [omega_s, theta_p, omega_p, M_tb, M_mot, e].

    References
    ----------
    Eq. (2)–(3), (5); closed-loop transfer functions eq. (17).

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> cl = close_loop(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    >>> cl.is_stable()
    True
    """
    r: Realization = controller.realization()
    A, Bfull, Cfull, _ = model.matrices()
    Bw = Bfull[:, :2]  # M_arm, M_d
    Bu = Bfull[:, 2:3]
    Cm = Cfull[1:]  # theta_p, omega_p, M_tb
    nk = r.order
    D0r, D0y = r.D0[:, :1], r.D0[:, 1:]
    D1r, D1y = r.D1[:, :1], r.D1[:, 1:]
    D2r = r.D2[:, :1]
    Bkr, Bky = r.B[:, :1], r.B[:, 1:]

    denom = 1.0 - float((D1y @ Cm @ Bu)[0, 0])
    if abs(denom) < 1e-12:
        raise ParameterError("controller's measured-derivative terms make the loop singular")
    g = 1.0 / denom
    # u = Kx x + Kk xk + Kr0 r + Kr1 r' + Kr2 r'' + Kd d
    Kx = g * (D0y @ Cm + D1y @ Cm @ A)
    Kk = g * r.C
    Kr = [g * D0r, g * D1r, g * D2r]
    Kd = g * (D1y @ Cm @ Bw)

    n = 4 + nk
    Acl = np.zeros((n, n))
    Acl[:4, :4] = A + Bu @ Kx
    Acl[:4, 4:] = Bu @ Kk
    Acl[4:, :4] = Bky @ Cm
    Acl[4:, 4:] = r.A
    Bcl = np.zeros((3, n, 3))
    for p in range(3):
        Bcl[p, :4, :1] = Bu @ Kr[p]
    Bcl[0, :4, 1:] = Bw + Bu @ Kd
    Bcl[0, 4:, :1] = Bkr

    tracked = 3 if r.reference == "M_tb_ref" else 1  # row of the plant outputs
    Ccl = np.zeros((6, n))
    Dcl = np.zeros((3, 6, 3))
    Ccl[:4, :4] = Cfull
    Ccl[4, :4], Ccl[4, 4:] = Kx[0], Kk[0]
    for p in range(3):
        Dcl[p, 4, 0] = Kr[p][0, 0]
    Dcl[0, 4, 1:] = Kd[0]
    Ccl[5] = -Ccl[tracked]
    Dcl[0, 5, 0] = 1.0
    states = ("theta_s", "omega_s", "theta_p", "omega_p", *r.state_names)
    cl = ClosedLoop(
        Acl, Bcl, Ccl, Dcl, inputs=(r.reference, "M_arm", "M_d"), outputs=CL_OUTPUTS,
        states=states,
    )
    uses_theta_p = bool(r.D0[0, 1] or r.D1[0, 1] or np.any(r.B[:, 1]))
    if model.c_p == 0.0 and not uses_theta_p:
        cl = _remove_rigid_body_mode(cl)
    return cl


def _remove_rigid_body_mode(cl: ClosedLoop) -> ClosedLoop:
    """Drop the free rotation: coordinates z = [θs − θp, ωs, θp, ωp, xk], then drop θp."""
    n = cl.A.shape[0]
    T = np.eye(n)  # x = T z: theta_s = z0 + z2
    T[0, 2] = 1.0
    Tinv = np.linalg.inv(T)
    Az = Tinv @ cl.A @ T
    Cz = cl.C @ T
    if np.any(Az[:, 2][np.arange(n) != 2]) or np.any(np.delete(Cz[:, 2], 1)):
        raise ParameterError("internal: rigid-body mode is not decoupled")  # pragma: no cover
    keep = [i for i in range(n) if i != 2]
    out_keep = [i for i, name in enumerate(cl.outputs) if name != "theta_p"]
    Bz = np.stack([Tinv @ cl.B[p] for p in range(3)])
    states = ("twist", *cl.states[1:2], *cl.states[3:])
    return ClosedLoop(
        Az[np.ix_(keep, keep)], Bz[:, keep, :], Cz[np.ix_(out_keep, keep)],
        cl.D[:, out_keep, :], inputs=cl.inputs,
        outputs=tuple(cl.outputs[i] for i in out_keep), states=states, rigid_body_mode=True,
    )
