"""The interface shared by every controller, and the generic realization behind it.

Every controller acts on v = [ref, θp, ωp, M_tb] and gives the motor torque

    xk' = A xk + B v
    u   = C xk + D0 v + D1 v' + D2 v''

where the derivative terms D1, D2 exist only for the ideal classical PID of the
paper (eq. 3), which acts on exactly known error states: D2 only on the
reference, D1 on the reference and on measured outputs (the β3·ω̇p term). Such
a controller has no state-space form of its own, but the closed loop with the
plant is formed exactly (:func:`sysid.system.loops.close_loop`): β3 then adds
β3·i_mot to the pinion inertia and the reference derivatives enter as
feedforward. A controller whose D1 and D2 vanish is proper and has a
state-space and a discrete form.

The two-degree-of-freedom pair of closed-loop identification, u = C_r r − C_y y,
is :meth:`Controller.reference_response` (C_r) and
:meth:`Controller.feedback_response` (C_y, one column per measurement).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.system.loops import euler, transfer_matrix
from sysid.system.model import check_freq_hz

#: The measured plant outputs a controller may use, in the order of v[1:].
MEASUREMENTS = ("theta_p", "omega_p", "M_tb")
#: Characters of a value quoted in an error message at most (:func:`quote`).
QUOTE_CHARS = 80


def quote(value: Any, n: int = QUOTE_CHARS) -> str:
    """``repr`` of a value (a string as it is) on one line, at most ``n`` characters.

    What the error messages of specs and controller files quote of what they were given.

    >>> quote("a  b\\nc"), quote(list(range(100)), 20)
    ('a b c', '[0, 1, 2, 3, 4, 5, …')
    """
    text = value if isinstance(value, str) else repr(value)
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 1] + "…"


@dataclass(frozen=True)
class Realization:
    """Controller matrices on v = [ref, θp, ωp, M_tb] (see module docstring).

    Parameters
    ----------
    A, B, C : numpy.ndarray
        (nk, nk), (nk, 4), (1, nk); nk may be 0.
    D0, D1, D2 : numpy.ndarray
        (1, 4) feedthrough of v, v' and v''.
    reference : str
        Name of the reference signal: ``"theta_p_ref"`` or ``"M_tb_ref"``.
    state_names : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D0: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    reference: str = "theta_p_ref"
    state_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        A = A.reshape(0, 0) if A.size == 0 else np.atleast_2d(A)
        nk = A.shape[0]
        if A.shape != (nk, nk):
            raise ParameterError(f"controller matrix A: expected a square matrix, got {A.shape}")
        mats = {
            "A": (A, (nk, nk)),
            "B": (np.asarray(self.B, dtype=float).reshape(nk, 4), (nk, 4)),
            "C": (np.asarray(self.C, dtype=float).reshape(1, nk), (1, nk)),
            "D0": (np.asarray(self.D0, dtype=float).reshape(1, 4), (1, 4)),
            "D1": (np.asarray(self.D1, dtype=float).reshape(1, 4), (1, 4)),
            "D2": (np.asarray(self.D2, dtype=float).reshape(1, 4), (1, 4)),
        }
        for name, (value, _shape) in mats.items():
            if not np.all(np.isfinite(value)):
                raise ParameterError(f"controller matrix {name} has non-finite entries")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(self.D2[0, 1:] != 0):
            raise ParameterError("second derivatives of measured outputs are not supported")
        names = tuple(self.state_names) or tuple(f"xk{i}" for i in range(nk))
        if len(names) != nk:
            raise ParameterError(f"state_names: expected {nk} names, got {len(names)}")
        object.__setattr__(self, "state_names", names)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    @property
    def is_proper(self) -> bool:
        """True when no derivative term is left (a state-space form exists)."""
        return not (np.any(self.D1) or np.any(self.D2))

    def response(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex response u/v_j, shape (4, n_freq), from each input of v to u."""
        f = check_freq_hz(freq_hz)
        s = 2j * np.pi * f
        H = self.D0.T + self.D1.T * s + self.D2.T * s**2  # (4, n)
        if self.order:
            H = H + transfer_matrix(self.A, self.B, self.C, np.zeros_like(self.D0), s)[:, 0].T
        return H


class Controller:
    """Base class: what every controller offers (subclasses are frozen dataclasses).

    Subclasses implement :meth:`realization`, :meth:`to_spec` and the class
    attribute ``spec_type``; they get the responses, the state-space and the
    discrete forms from here.
    """

    spec_type: str = ""
    #: Which reference the controller tracks.
    reference: str = "theta_p_ref"

    # -- to implement ------------------------------------------------------------------------
    def realization(self) -> Realization:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_spec(self) -> dict[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- shared ------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.spec_type

    @property
    def label(self) -> str:
        return self.name

    @property
    def is_proper(self) -> bool:
        return self.realization().is_proper

    def reference_response(self, freq_hz: np.ndarray) -> np.ndarray:
        """C_r(jω): motor torque per unit reference, shape (n_freq,)."""
        return self.realization().response(freq_hz)[0]

    def feedback_response(self, freq_hz: np.ndarray) -> np.ndarray:
        """C_y(jω) with u = C_r r − C_y·[θp, ωp, M_tb]: shape (3, n_freq)."""
        return -self.realization().response(freq_hz)[1:]

    def state_space(self, *, derivative_inputs: bool = False):
        """The controller as a ``control.StateSpace``: inputs [ref, θp, ωp, M_tb] -> M_mot.

        Parameters
        ----------
        derivative_inputs : bool
            Take exact reference derivatives as two extra inputs
            (``<ref>_dot``, ``<ref>_ddot``, placed after the reference), as a rig
            that knows its reference trajectory does. Feedback derivatives must
            still be filtered.

        Raises
        ------
        ParameterError
            For a controller that differentiates a measurement (the ideal PID).
        """
        import control

        A, B, C, D, inputs = self._matrices(derivative_inputs)
        return control.ss(A, B, C, D, inputs=inputs, outputs=["M_mot"],
                          states=list(self.realization().state_names), name=self.name)

    def _matrices(self, derivative_inputs: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """(A, B, C, D, input names) of :meth:`state_space`, without python-control."""
        r = self.realization()
        ref = self.reference
        if derivative_inputs:
            if np.any(r.D1[0, 1:]):
                raise ParameterError(self.improper_message(derivative_inputs=True))
            D = np.column_stack([r.D0[:, :1], r.D1[:, :1], r.D2[:, :1], r.D0[:, 1:]])
            B = np.column_stack([r.B[:, :1], np.zeros((r.order, 2)), r.B[:, 1:]])
            inputs = [ref, f"{ref}_dot", f"{ref}_ddot", *MEASUREMENTS]
        else:
            if not r.is_proper:
                raise ParameterError(self.improper_message(derivative_inputs=False))
            D, B, inputs = r.D0, r.B, [ref, *MEASUREMENTS]
        if not r.order:
            return np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((1, 0)), D, inputs
        return r.A, B, r.C, D, inputs

    def improper_message(self, *, derivative_inputs: bool) -> str:
        """Why :meth:`state_space` has no form for this controller, and every way out.

        Subclasses with derivative terms name their own options, so that one message
        says all that is needed (:class:`~sysid.controllers.ClassicalPosition`).
        """
        r = self.realization()
        what = "a measurement" if np.any(r.D1[0, 1:]) else "its reference"
        way = "" if derivative_inputs or np.any(r.D1[0, 1:]) else \
            "; call state_space(derivative_inputs=True) to take the reference derivatives " \
            "as inputs"
        return f"{self.name}: the controller differentiates {what} and has no state-space " \
               f"form{way}"

    def discrete(self, dt: float = 1e-3, method: str = "euler", *, derivative_inputs=False):
        """Discrete-time form at sample time ``dt``.

        ``method="euler"`` is the explicit Euler rule of the paper's rig
        (A_d = I + dt·A, B_d = dt·B, C and D unchanged); ``"zoh"``, ``"tustin"``
        and the other methods of ``control.sample_system`` are passed through.
        """
        import control

        sys_c = self.state_space(derivative_inputs=derivative_inputs)
        if dt <= 0 or not np.isfinite(dt):
            raise ParameterError(f"dt: expected a positive sample time in s, got {dt!r}")
        if method == "euler":
            return control.ss(
                *euler(sys_c.A, sys_c.B, sys_c.C, sys_c.D, dt), dt,
                inputs=sys_c.input_labels, outputs=sys_c.output_labels,
                states=sys_c.state_labels, name=f"{self.name}_d",
            )
        return control.sample_system(sys_c, dt, method=method, name=f"{self.name}_d")


def two_dof_response(
    controller: Controller, freq_hz: np.ndarray, *, dt: float | None = None, method: str = "euler"
) -> tuple[np.ndarray, np.ndarray]:
    """The pair (C_r, C_y) of u = C_r r − C_y·[θp, ωp, M_tb] on a frequency grid.

    Parameters
    ----------
    controller : Controller
    freq_hz : array_like
        Frequencies, Hz (> 0).
    dt : float or None
        None: the continuous controller. A sample time: the controller as
        executed in discrete time (:meth:`Controller.discrete` with ``method``),
        evaluated at z = exp(jωdt); exact reference derivatives, where the
        controller takes them, stay jω·r and (jω)²·r sampled.

    Returns
    -------
    C_r : complex ndarray (n_freq,)
    C_y : complex ndarray (3, n_freq)

    Examples
    --------
    >>> from sysid.controllers import TorquePI
    >>> C_r, C_y = two_dof_response(TorquePI(alpha0=-6, alpha1=-0.35), [1.0])
    >>> bool(np.allclose(C_r, C_y[2]))  # u = K (r - M_tb)
    True
    """
    f = check_freq_hz(freq_hz)
    if dt is None:
        H = controller.realization().response(f)
        return H[0], -H[1:]
    r = controller.realization()
    derivative_inputs = not r.is_proper
    if method == "euler":  # the rig's rule, here without python-control (its import costs
        # more than the whole evaluation): the matrices of Controller.discrete, the same floats
        if dt <= 0 or not np.isfinite(dt):
            raise ParameterError(f"dt: expected a positive sample time in s, got {dt!r}")
        A, B, C, D = euler(*controller._matrices(derivative_inputs)[:4], dt)
    else:
        sys_d = controller.discrete(dt, method, derivative_inputs=derivative_inputs)
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sys_d.A, sys_d.B, sys_d.C, sys_d.D))
    z = np.exp(2j * np.pi * f * dt)
    n = A.shape[0]
    if n:
        H = transfer_matrix(A, B, C, D, z)[:, 0].T
    else:
        H = np.repeat(D.T, f.size, axis=1).astype(complex)
    if derivative_inputs:
        s = 2j * np.pi * f
        H_r = H[0] + s * H[1] + s**2 * H[2]
        return H_r, -H[3:]
    return H[0], -H[1:]
