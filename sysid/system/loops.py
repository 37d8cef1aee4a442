"""Every closed loop of the steering plant with a controller, and the ZOH discretization.

One interconnection (:func:`_interconnect`) closes the plant of eq. (2) with a linear
controller on v = [ref, θp, ωp, M_tb]; three loops are built on it:

* :func:`close_loop` — the exact continuous loop of a :class:`~sysid.system.model.SteeringModel`
  with any controller of :mod:`sysid.controllers`, ideal PID derivatives included
  (:class:`ClosedLoop`);
* :func:`closed_loop_p` — the loop A'_cl(p) of eq. (19) with the wheel-side inertia given
  as p = 1/(J_s + J_arm) ∈ [0, 1/J_s] (Remark 3.2; p = 0 is J_arm → ∞), for a proper
  controller given as matrices (:class:`ParametrizedLoop`);
* :func:`sampled_loop` — the plant under a zero-order hold at the sample time (:func:`zoh`,
  :func:`zoh_plant`) with a discrete controller, e.g. the explicit Euler form of
  Remark 3.1, optionally fed one-sample-late measurements (:class:`SampledLoop`).

Beside them, the one loop gain of the package in the frequency domain, broken at the plant
input M_mot: L = −(H_θ G23 + H_ω G33 + H_M G43) (:func:`loop_gain_from_responses` on given
responses, :func:`plant_input_loop_gain` for a model and a controller).

Exact continuous loop
---------------------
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

The plant matrices come from :func:`sysid.system.model.plant_matrices` and
:func:`sysid.system.model.measurement_matrix` only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.linalg

from sysid.errors import ParameterError
from sysid.frozen import freeze_fields
from sysid.system.model import OUTPUTS as PLANT_OUTPUTS
from sysid.system.model import (
    STATES,
    SteeringModel,
    check_freq_hz,
    measurement_matrix,
    plant_matrices,
)
from sysid.system.parameters import SteeringParameters

CL_OUTPUTS = (*PLANT_OUTPUTS, "M_mot", "e")
#: Outputs of :class:`ParametrizedLoop` and :class:`SampledLoop`.
LOOP_OUTPUTS = (*PLANT_OUTPUTS, "M_mot")
#: Number of measured plant outputs a controller sees: θp, ωp, M_tb.
N_MEASURED = 3

# -- block offsets of the closed-loop state and of the controller's input ---------------------
#: The plant state x = [θs, ωs, θp, ωp] of eq. (2). It is the first block of every
#: closed-loop state that :func:`close_loop`, :func:`closed_loop_p`, :func:`loop_matrix_p` and
#: :func:`sampled_loop` build, X = [x, xk] (the controller's states xk follow; the sampled
#: loop with ``delay`` appends the delayed measurements after xk).
PLANT_STATES = STATES
#: Number of plant states: X[:N_PLANT_STATES] is x, X[N_PLANT_STATES:] the controller's part.
N_PLANT_STATES = len(PLANT_STATES)
#: Index of θp in x: X[THETA_P_STATE:N_PLANT_STATES] is the pinion block [θp, ωp], the part
#: of the plant that stays coupled to the controller as p = 1/(J_s + J_arm) → 0 (Remark 3.2).
THETA_P_STATE = PLANT_STATES.index("theta_p")
#: The inputs v of a controller with one reference channel, in order: the reference
#: (θp,ref, or M_tb,ref for the torque controller), then the measured outputs
#: y_m = [θp, ωp, M_tb], the rows of :func:`~sysid.system.model.measurement_matrix`.
CONTROLLER_INPUTS = ("theta_p_ref", "theta_p", "omega_p", "M_tb")
#: Number of reference channels in :data:`CONTROLLER_INPUTS`.
N_REF = len(CONTROLLER_INPUTS) - N_MEASURED
#: v[MEASURED_INPUTS] = y_m: the columns of a controller's B and D that read the plant.
MEASURED_INPUTS = slice(N_REF, N_REF + N_MEASURED)
#: Index of the reference, θp, ωp and M_tb in v = :data:`CONTROLLER_INPUTS`.
REF_INPUT, THETA_P_INPUT, OMEGA_P_INPUT, M_TB_INPUT = range(len(CONTROLLER_INPUTS))


class Realizable(Protocol):
    """What :func:`close_loop` needs of a controller (every :mod:`sysid.controllers` class).

    ``realization()`` returns the matrices A, B, C, D0, D1, D2 on [ref, θp, ωp, M_tb] with
    ``reference`` and ``state_names`` (:class:`sysid.controllers.base.Realization`); the
    physical system never imports the controllers, it only calls this method.
    """

    def realization(self) -> Any: ...


# -- linear-systems building blocks -------------------------------------------------------------


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization: x[k+1] = Ad x[k] + Bd u[k].

    The one ZOH of the project: the simulation, the sampled loops and the synthesis
    checks all discretize the plant of eq. (2) with it.

    Parameters
    ----------
    A, B : numpy.ndarray
        Continuous-time (n, n) and (n, m) matrices.
    dt : float
        Sample time, s.

    Returns
    -------
    Ad, Bd : numpy.ndarray
        Ad = e^{A dt}, Bd = ∫₀^dt e^{A τ} dτ · B, from one matrix exponential of the
        augmented matrix [[A, B], [0, 0]]·dt.

    Raises
    ------
    ParameterError
        If ``dt`` is not a positive finite sample time.

    Examples
    --------
    >>> Ad, Bd = zoh(np.array([[0.0]]), np.array([[2.0]]), 0.5)
    >>> float(Ad[0, 0]), float(Bd[0, 0])
    (1.0, 1.0)
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    if not (dt > 0 and math.isfinite(dt)):
        raise ParameterError(f"dt: expected a positive sample time in s, got {dt!r}")
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = scipy.linalg.expm(M)
    return E[:n, :n].copy(), E[:n, n:].copy()


def euler(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, h: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Explicit Euler at step ``h``: (I + hA, hB, C, D), the controller rule of the paper's rig.

    Its stability region is the disc |1 + hλ| < 1 of Remark 3.1 (``Disc(h)``).

    Examples
    --------
    >>> Ad, Bd, Cd, Dd = euler(np.array([[-10.0]]), np.array([[1.0]]), np.array([[2.0]]),
    ...                        np.array([[0.0]]), 1e-3)
    >>> float(Ad[0, 0]), float(Bd[0, 0])
    (0.99, 0.001)
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    if A.size == 0:
        return np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D.copy()
    return np.eye(A.shape[0]) + h * A, h * B, C.copy(), D.copy()


def transfer_matrix(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                    points: np.ndarray) -> np.ndarray:
    """C (λI − A)⁻¹ B + D at each complex point λ (s = jω, or z = e^{jωT}), batched.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        (n, n), (n, m), (p, n), (p, m).
    points : numpy.ndarray
        (N,) complex evaluation points.

    Returns
    -------
    numpy.ndarray
        Complex (N, p, m).

    Examples
    --------
    >>> H = transfer_matrix(np.array([[-1.0]]), np.array([[1.0]]), np.array([[2.0]]),
    ...                     np.zeros((1, 1)), np.array([0.0 + 0j, 1j]))
    >>> np.round(H[:, 0, 0], 6).tolist()
    [(2+0j), (1-1j)]
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    lam = np.asarray(points).reshape(-1)
    n = A.shape[0]
    X = np.linalg.solve(lam[:, None, None] * np.eye(n) - A,
                        np.broadcast_to(B, (lam.size,) + B.shape))
    return C @ X + D


def controller_matrices(controller: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of a proper single-output controller as float arrays of matching shapes.

    Parameters
    ----------
    controller : tuple or object
        ``(A, B, C, D)``, or anything with attributes ``.A .B .C .D`` (e.g.
        :class:`~sysid.controllers.StateSpaceController`, a ``control.StateSpace``, the
        Euler form of :meth:`~sysid.controllers.base.Controller.discrete`). Inputs
        [ref…, θp, ωp, M_tb] (one or more reference channels first), output M_mot;
        the order nk may be 0.

    Returns
    -------
    A, B, C, D : numpy.ndarray
        (nk, nk), (nk, n_v), (1, nk), (1, n_v).

    Raises
    ------
    ParameterError
        If the matrices are missing or their shapes do not fit together.

    Examples
    --------
    >>> A, B, C, D = controller_matrices(([[0.0]], [[1.0, -1.0, 0.0, 0.0]], [[8.0]],
    ...                                   [[5.0, -5.0, -0.48, 0.0]]))
    >>> A.shape, B.shape, C.shape, D.shape
    ((1, 1), (1, 4), (1, 1), (1, 4))
    """
    if isinstance(controller, tuple):
        mats = controller
    else:
        try:
            mats = tuple(getattr(controller, k) for k in "ABCD")
        except AttributeError as exc:
            raise ParameterError(
                f"controller: expected (A, B, C, D) or an object with .A .B .C .D, got "
                f"{type(controller).__name__}"
            ) from exc
    if len(mats) != 4:
        raise ParameterError(f"controller: expected the four matrices (A, B, C, D), got "
                             f"{len(mats)}")
    A, B, C, D = (np.asarray(m, dtype=float) for m in mats)
    D = np.atleast_2d(D)
    nk = A.shape[0] if A.ndim == 2 else math.isqrt(A.size)
    try:
        A = A.reshape(nk, nk)
        B = B.reshape(nk, D.shape[1])
        C = C.reshape(D.shape[0], nk)
    except ValueError as exc:
        raise ParameterError(f"controller: matrix shapes do not fit together ({exc})") from exc
    if D.shape[0] != 1 or D.shape[1] <= N_MEASURED:
        raise ParameterError(
            f"controller: expected one output (M_mot) and inputs [ref, theta_p, omega_p, M_tb], "
            f"got D of shape {D.shape}"
        )
    return A, B, C, D


def _interconnect(A, Bw, Bu, Cm, Ak, Bk, Ck, D, n_ref):
    """Close x' = A x + Bw w + Bu u, y_m = Cm x with the controller on v = [r, y_m].

    Controller: xk' = Ak xk + Bk v, u = Ck xk + D[0] v + D[1] v' + D[2] v'' (the terms in
    s and s², zero for a proper or a discrete controller; D[2] on r only). The same
    algebra holds for x[k+1] in discrete time. The plant matrices may carry leading batch
    dimensions ``S`` (many plants, one controller): every result then has them too.

    Returns
    -------
    Acl : (S..., n, n)
        The loop on X = [x, xk].
    Bcl : (3, S..., n, n_ref + n_w)
        Input terms of [r, w], [r, w]', [r, w]''.
    Ku : (S..., 1, n); Du : (3, S..., 1, n_ref + n_w)
        The control law u = Ku X + Σ_p Du[p] [r, w]^(p).
    """
    S = np.broadcast_shapes(A.shape[:-2], Bw.shape[:-2], Bu.shape[:-2], Cm.shape[:-2])
    nx, nk, nw = A.shape[-1], Ak.shape[0], Bw.shape[-1]
    D0r, D0y = D[0][:, :n_ref], D[0][:, n_ref:]
    D1r, D1y = D[1][:, :n_ref], D[1][:, n_ref:]
    D2r = D[2][:, :n_ref]
    Bkr, Bky = Bk[:, :n_ref], Bk[:, n_ref:]

    denom = 1.0 - (D1y @ Cm @ Bu)[..., 0, 0]
    if np.any(np.abs(denom) < 1e-12):
        raise ParameterError("controller's measured-derivative terms make the loop singular")
    g = (1.0 / denom)[..., None, None]
    # u = Kx x + Kk xk + Kr0 r + Kr1 r' + Kr2 r'' + Kd w
    Kx = g * (D0y @ Cm + D1y @ Cm @ A)
    Kk = g * Ck
    Kr = [g * D0r, g * D1r, g * D2r]
    Kd = g * (D1y @ Cm @ Bw)

    n = nx + nk
    Acl = np.zeros(S + (n, n))
    Acl[..., :nx, :nx] = A + Bu @ Kx
    Acl[..., :nx, nx:] = Bu @ Kk
    Acl[..., nx:, :nx] = Bky @ Cm
    Acl[..., nx:, nx:] = Ak
    Bcl = np.zeros((3,) + S + (n, n_ref + nw))
    for p in range(3):
        Bcl[p, ..., :nx, :n_ref] = Bu @ Kr[p]
    Bcl[0, ..., :nx, n_ref:] = Bw + Bu @ Kd
    Bcl[0, ..., nx:, :n_ref] = Bkr
    Ku = np.zeros(S + (1, n))
    Ku[..., :nx], Ku[..., nx:] = Kx, Kk
    Du = np.zeros((3,) + S + (1, n_ref + nw))
    for p in range(3):
        Du[p, ..., :n_ref] = Kr[p]
    Du[0, ..., n_ref:] = Kd
    return Acl, Bcl, Ku, Du


def _plant_outputs(Cm: np.ndarray) -> np.ndarray:
    """Rows of y = [ωs, θp, ωp, M_tb] over x = [θs, ωs, θp, ωp] from the measured rows."""
    return np.vstack([[0.0, 1.0, 0.0, 0.0], Cm])


# -- the loop gain at the plant input -----------------------------------------------------------


def loop_gain_from_responses(H: Any, G: Any) -> np.ndarray:
    """The loop gain broken at the plant input M_mot, from the responses of both sides.

    With the controller u = H_r r + H_θ θp + H_ω ωp + H_M M_tb around the plant's
    M_mot → [θp, ωp, M_tb], every feedback path cut at M_mot:

        L = −(H_θ·G23 + H_ω·G33 + H_M·G43)

    and 1 + L is the return difference, zero at the closed-loop poles. The one spelling
    of this loop gain in the package; :func:`plant_input_loop_gain` evaluates it for a
    model and a controller.

    Parameters
    ----------
    H : array_like or sequence of array_like
        The controller's responses u/v_j, one row per input of v = [ref…, θp, ωp, M_tb]
        (:data:`CONTROLLER_INPUTS`, e.g. ``realization().response(freq_hz)``). Only the
        last :data:`N_MEASURED` rows, [H_θ, H_ω, H_M], are read: any number of reference
        rows may lead.
    G : array_like or sequence of array_like
        [G23, G33, G43]: θp, ωp and M_tb per unit M_mot (first axis of length 3).

    Returns
    -------
    numpy.ndarray
        Complex L; the rows of ``H`` and ``G`` broadcast against each other (e.g. H rows
        of shape (n_f,) with G rows of shape (m, n_f) for m plants and one controller).

    Raises
    ------
    ParameterError
        If ``H`` has fewer than N_MEASURED rows or ``G`` does not have three.

    Examples
    --------
    A static feedback u = −(2 θp + 0.5 ωp) on G23 = 1, G33 = s, at s = 1j:

    >>> L = loop_gain_from_responses([[1.0], [-2.0], [-0.5], [0.0]], [[1.0], [1j], [0.0]])
    >>> complex(L[0])
    (2+0.5j)
    """
    if len(H) < N_MEASURED or len(G) != N_MEASURED:
        raise ParameterError(
            f"loop gain: expected the controller's rows on {list(CONTROLLER_INPUTS)} (the last "
            f"{N_MEASURED} used) and the plant's [G23, G33, G43], got {len(H)} and {len(G)} rows"
        )
    H_theta, H_omega, H_M = (np.asarray(h) for h in H[len(H) - N_MEASURED:])
    G23, G33, G43 = (np.asarray(g) for g in G)
    return -(H_theta * G23 + H_omega * G33 + H_M * G43)


def plant_input_loop_gain(model: SteeringModel, controller: Realizable,
                          freq_hz: np.ndarray) -> np.ndarray:
    """Loop gain broken at the plant input M_mot: L = −Σ_j (∂u/∂y_j) G_j3, shape (n_freq,).

    Every feedback path (θp, ωp, M_tb) is cut at M_mot; 1 + L is the return difference
    (:func:`loop_gain_from_responses` on the controller's and the model's responses).

    Parameters
    ----------
    model : SteeringModel
    controller : Realizable
        Anything whose ``realization()`` has ``response(freq_hz)``, the rows u/v_j on
        [ref, θp, ωp, M_tb] (every controller of :mod:`sysid.controllers`).
    freq_hz : array_like
        Frequencies, Hz.

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> L = plant_input_loop_gain(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS),
    ...                           [1.0, 100.0])
    >>> bool(abs(L[0]) > 1.0 > abs(L[1]))
    True
    """
    H = controller.realization().response(freq_hz)  # u / [ref, theta_p, omega_p, M_tb]
    G = model.frequency_response(freq_hz, ("G23", "G33", "G43"))
    return loop_gain_from_responses(H, G)


# -- exact continuous loop ----------------------------------------------------------------------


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

    def __post_init__(self) -> None:
        freeze_fields(self)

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


def close_loop(model: SteeringModel, controller: Realizable) -> ClosedLoop:
    """Form the exact closed loop of ``model`` with ``controller``.

    Parameters
    ----------
    model : SteeringModel
    controller : Realizable
        Any controller of :mod:`sysid.controllers` (ideal or proper): anything whose
        ``realization()`` gives the matrices A, B, C, D0, D1, D2 on [ref, θp, ωp, M_tb].

    Returns
    -------
    ClosedLoop
        Inputs [ref, M_arm, M_d]; outputs [omega_s, theta_p, omega_p, M_tb, M_mot, e].

    Raises
    ------
    ParameterError
        If the controller's measured-derivative terms make the loop singular.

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
    r = controller.realization()
    A, Bfull, Cfull, _ = model.matrices()
    Acl, Bcl, Ku, Du = _interconnect(
        A, Bfull[:, :2], Bfull[:, 2:3], Cfull[1:], r.A, r.B, r.C, (r.D0, r.D1, r.D2), 1
    )
    n = Acl.shape[0]
    tracked = 3 if r.reference == "M_tb_ref" else 1  # row of the plant outputs
    Ccl = np.zeros((6, n))
    Dcl = np.zeros((3, 6, 3))
    Ccl[:4, :4] = Cfull
    Ccl[4] = Ku[0]
    Dcl[:, 4, :] = Du[:, 0, :]
    Ccl[5] = -Ccl[tracked]
    Dcl[0, 5, 0] = 1.0
    states = ("theta_s", "omega_s", "theta_p", "omega_p", *r.state_names)
    cl = ClosedLoop(
        Acl, Bcl, Ccl, Dcl, inputs=(r.reference, "M_arm", "M_d"), outputs=CL_OUTPUTS,
        states=states,
    )
    if model.c_p == 0.0 and not uses_theta_p(r):
        cl = _remove_rigid_body_mode(cl)
    return cl


def _rigid_body_coordinates(n: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """x = T z with z = [θs − θp, ωs, θp, ωp, xk]: (T, T⁻¹, the kept states, all but θp)."""
    T = np.eye(n)  # theta_s = z0 + z2
    T[0, 2] = 1.0
    return T, np.linalg.inv(T), [i for i in range(n) if i != 2]


def _remove_rigid_body_mode(cl: ClosedLoop) -> ClosedLoop:
    """Drop the free rotation: coordinates z = [θs − θp, ωs, θp, ωp, xk], then drop θp."""
    n = cl.A.shape[0]
    T, Tinv, keep = _rigid_body_coordinates(n)
    Az = Tinv @ cl.A @ T
    Cz = cl.C @ T
    if np.any(Az[:, 2][np.arange(n) != 2]) or np.any(np.delete(Cz[:, 2], 1)):
        raise ParameterError("internal: rigid-body mode is not decoupled")  # pragma: no cover
    out_keep = [i for i, name in enumerate(cl.outputs) if name != "theta_p"]
    Bz = np.stack([Tinv @ cl.B[p] for p in range(3)])
    states = ("twist", *cl.states[1:2], *cl.states[3:])
    return ClosedLoop(
        Az[np.ix_(keep, keep)], Bz[:, keep, :], Cz[np.ix_(out_keep, keep)],
        cl.D[:, out_keep, :], inputs=cl.inputs,
        outputs=tuple(cl.outputs[i] for i in out_keep), states=states, rigid_body_mode=True,
    )


def uses_theta_p(r: Any) -> bool:
    """Whether a controller realization reads θp (else, with c_p = 0 and a free wheel, the
    rigid rotation is a pole at 0 removed from the loop; module docstring)."""
    return bool(r.D0[0, 1] or r.D1[0, 1] or np.any(r.B[:, 1]))


def closed_loop_poles(params: Any, controller: Realizable, *, J_arm: Any = 0.0) -> np.ndarray:
    """Eigenvalues of :func:`close_loop`'s loop for many plants at once (c_p = 0).

    Parameters
    ----------
    params : SteeringParameters or mapping of arrays
        The plants: a mapping of the seven fields whose arrays broadcast (with
        ``J_arm``) to a batch shape S.
    controller : Realizable
        One controller for every plant.
    J_arm : float or array_like
        Arm inertia per plant, kg·m².

    Returns
    -------
    numpy.ndarray
        (S..., n) complex: the same loop matrix as :func:`close_loop` on
        ``SteeringModel(plant, J_arm)``, the rigid-body pole removed the same way.

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> k = ClassicalPosition.from_gains(EPAS_GAINS)
    >>> lam = closed_loop_poles(EPAS, k, J_arm=np.array([0.0, 0.057]))
    >>> one = close_loop(SteeringModel(EPAS, J_arm=0.057), k).poles()
    >>> bool(np.allclose(np.sort_complex(lam[1]), np.sort_complex(one)))
    True
    """
    v = params.as_dict() if isinstance(params, SteeringParameters) else params
    p = 1.0 / (np.asarray(v["J_s"], dtype=float) + np.asarray(J_arm, dtype=float))
    A, B = plant_matrices(v, p)
    Cm = measurement_matrix(v)
    r = controller.realization()
    Acl = _interconnect(A, B[..., :2], B[..., 2:3], Cm, r.A, r.B, r.C, (r.D0, r.D1, r.D2),
                        1)[0]
    if not uses_theta_p(r):  # the free rotation (c_p = 0) drops out, as in close_loop
        T, Tinv, keep = _rigid_body_coordinates(Acl.shape[-1])
        Acl = (Tinv @ Acl @ T)[..., keep, :][..., :, keep]
    return np.linalg.eigvals(Acl)


# -- the p = 1/(J_s + J_arm)-parametrized loop (eq. 19) ----------------------------------------


@dataclass(frozen=True, eq=False)
class ParametrizedLoop:
    """The loop A'_cl(p) of eq. (19) with its input and output maps.

    Attributes
    ----------
    p : float
        1/(J_s + J_arm), 1/(kg·m²); 0 is the limit J_arm → ∞.
    A : numpy.ndarray
        (4 + nk, 4 + nk) on X = [θs, ωs, θp, ωp, xk].
    B : numpy.ndarray
        (4 + nk, 3): inputs [ref, M_arm, M_d].
    C, D : numpy.ndarray
        (5, 4 + nk), (5, 3): outputs [ωs, θp, ωp, M_tb, M_mot].
    """

    p: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...] = ("ref", "M_arm", "M_d")
    outputs: tuple[str, ...] = LOOP_OUTPUTS

    def __post_init__(self) -> None:
        freeze_fields(self)

    def tracking_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of θp/ref, the tracking transfer G_c of Remark 3.1 (SISO)."""
        i = self.outputs.index("theta_p")
        return self.A, self.B[:, :1], self.C[i:i + 1], self.D[i:i + 1, :1]


def closed_loop_p(params: SteeringParameters, controller: Any, p: float) -> ParametrizedLoop:
    """The closed loop of eq. (19): the plant A(p) of eq. (2) with a proper linear controller.

    Parameters
    ----------
    params : SteeringParameters
    controller : tuple or object
        Proper controller on [θp,ref, θp, ωp, M_tb] → M_mot as (A, B, C, D) or an object
        with ``.A .B .C .D`` (see :func:`controller_matrices`).
    p : float
        1/(J_s + J_arm) ∈ [0, 1/J_s]; 0 is the limit J_arm → ∞ (Remark 3.2).

    Returns
    -------
    ParametrizedLoop

    References
    ----------
    Eq. (2), eq. (19), Remark 3.2.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> k = (np.zeros((1, 1)), np.array([[1.0, -1.0, 0, 0]]), np.array([[8.0]]),
    ...      np.array([[5.0, -5.0, -0.48, 0.0]]))
    >>> closed_loop_p(EPAS, k, 1.0 / EPAS.J_s).A.shape
    (5, 5)
    """
    Ak, Bk, Ck, Dk = controller_matrices(controller)
    if Dk.shape[1] != 1 + N_MEASURED:
        raise ParameterError(f"controller: expected inputs [theta_p_ref, theta_p, omega_p, M_tb], "
                             f"got {Dk.shape[1]} inputs")
    A, B = plant_matrices(params, p)
    Cm = measurement_matrix(params)
    zero = np.zeros_like(Dk)
    Acl, Bcl, Ku, Du = _interconnect(A, B[:, :2], B[:, 2:3], Cm, Ak, Bk, Ck, (Dk, zero, zero), 1)
    n = Acl.shape[0]
    C = np.zeros((5, n))
    C[:4, :4] = _plant_outputs(Cm)
    C[4] = Ku[0]
    D = np.zeros((5, 3))
    D[4] = Du[0, 0]
    return ParametrizedLoop(float(p), Acl, Bcl[0], C, D)


def loop_matrix_p(params: SteeringParameters, controller: Any, p: float) -> np.ndarray:
    """A'_cl(p) of eq. (19) for any controller: proper matrices or an ideal (improper) one.

    Parameters
    ----------
    params : SteeringParameters
    controller : tuple or object
        A proper controller as for :func:`closed_loop_p`, or anything with a
        ``realization()`` (e.g. the ideal PID of eq. 3, whose β3·ω̇p term is solved out
        exactly: it adds β3·i_mot to the pinion inertia).
    p : float
        1/(J_s + J_arm) ∈ [0, 1/J_s]; 0 is the limit J_arm → ∞ (Remark 3.2).

    Returns
    -------
    numpy.ndarray
        (4 + nk, 4 + nk) on X = [θs, ωs, θp, ωp, xk]; the same matrix as
        :func:`close_loop` forms on ``SteeringModel(params, J_arm)`` before any
        rigid-body reduction.

    References
    ----------
    Eq. (3), eq. (19), Remark 3.2.

    Examples
    --------
    >>> from sysid.controllers import ClassicalPosition
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> loop_matrix_p(EPAS, ClassicalPosition.from_gains(EPAS_GAINS), 0.0).shape
    (5, 5)
    """
    if not hasattr(controller, "realization"):
        return closed_loop_p(params, controller, p).A
    r = controller.realization()
    A, B = plant_matrices(params, p)
    Acl, *_ = _interconnect(A, B[:, :2], B[:, 2:3], measurement_matrix(params), r.A, r.B,
                            r.C, (r.D0, r.D1, r.D2), 1)
    return Acl


# -- the sampled loop: ZOH plant and a discrete controller --------------------------------------


@dataclass(frozen=True, eq=False)
class SampledPlant:
    """The plant of eq. (2) under a zero-order hold on M_mot at sample time ``dt``.

    Attributes
    ----------
    Ad, Bd : numpy.ndarray
        (4, 4), (4, 1): x[k+1] = Ad x[k] + Bd M_mot[k] (M_arm = M_d = 0).
    C : numpy.ndarray
        (4, 4): y = [ωs, θp, ωp, M_tb] = C x.
    dt : float
        s.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    dt: float

    def __post_init__(self) -> None:
        freeze_fields(self)


def zoh_plant(params: SteeringParameters, dt: float, *, J_arm: float = 0.0,
              c_p: float = 0.0) -> SampledPlant:
    """The ZOH discretization (:func:`zoh`) of eq. (2) from the motor torque.

    Examples
    --------
    >>> from sysid.system.presets import FFB
    >>> zoh_plant(FFB, 1e-3).Bd.shape
    (4, 1)
    """
    A, B, C, _ = SteeringModel(params, J_arm=J_arm, c_p=c_p).matrices()
    Ad, Bd = zoh(A, B[:, 2:3], dt)
    return SampledPlant(Ad, Bd, C, float(dt))


@dataclass(frozen=True, eq=False)
class SampledLoop:
    """x[k+1] = A x[k] + B r[k], y[k] = C x[k] + D r[k] of a sampled loop.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        States [x (plant, 4), xk (controller), the delayed measurements (3, with delay)];
        inputs: the controller's reference channels (e.g. [r] or [r, ṙ, r̈]); outputs
        [ωs, θp, ωp, M_tb, M_mot] at the sample instants.
    dt : float
        Sample time, s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    outputs: tuple[str, ...] = LOOP_OUTPUTS

    def __post_init__(self) -> None:
        freeze_fields(self)

    def spectral_radius(self) -> float:
        """max |eig(A)| (< 1: the sampled loop is stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    def is_stable(self) -> bool:
        return self.spectral_radius() < 1.0

    def frequency_response(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex response at z = e^{j2πf·dt}, shape (n_out, n_in, n_freq)."""
        f = check_freq_hz(freq_hz)
        z = np.exp(2j * np.pi * f * self.dt)
        return np.transpose(transfer_matrix(self.A, self.B, self.C, self.D, z), (1, 2, 0))


def sampled_loop(plant: SampledPlant, controller_d: Any, *, delay: bool = False) -> SampledLoop:
    """The ZOH plant closed with a discrete controller.

    Parameters
    ----------
    plant : SampledPlant
        From :func:`zoh_plant`.
    controller_d : tuple or object
        Discrete controller (A_d, B_d, C_d, D_d) at ``plant.dt`` on [ref…, θp, ωp, M_tb]
        → M_mot, e.g. the explicit Euler form (I + hA, hB, C, D) of Remark 3.1, with one
        or more reference channels first (see :func:`controller_matrices`).
    delay : bool, default False
        The controller sees the measurements one sample late (three more states).

    Returns
    -------
    SampledLoop

    References
    ----------
    Remark 3.1 (explicit Euler at h = 1 ms); eq. (2).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> k = (np.eye(1), 1e-3 * np.array([[1.0, -1.0, 0, 0]]), np.array([[8.0]]),
    ...      np.array([[5.0, -5.0, -0.48, 0.0]]))
    >>> sampled_loop(zoh_plant(EPAS, 1e-3), k).is_stable()
    True
    """
    Ak, Bk, Ck, Dk = controller_matrices(controller_d)
    n_ref = Dk.shape[1] - N_MEASURED
    nx = plant.Ad.shape[0]
    Cm = plant.C[1:]
    if delay:
        # z[k+1] = Cm x[k]: the controller reads the measurements of the previous sample
        A = np.zeros((nx + N_MEASURED, nx + N_MEASURED))
        A[:nx, :nx] = plant.Ad
        A[nx:, :nx] = Cm
        Bu = np.vstack([plant.Bd, np.zeros((N_MEASURED, 1))])
        Cy = np.hstack([np.zeros((N_MEASURED, nx)), np.eye(N_MEASURED)])
    else:
        A, Bu, Cy = plant.Ad, plant.Bd, Cm
    zero = np.zeros_like(Dk)
    Acl, Bcl, Ku, Du = _interconnect(A, np.zeros((A.shape[0], 0)), Bu, Cy, Ak, Bk, Ck,
                                     (Dk, zero, zero), n_ref)
    n = Acl.shape[0]
    C = np.zeros((5, n))
    C[:4, :nx] = plant.C
    C[4] = Ku[0]
    D = np.zeros((5, n_ref))
    D[4] = Du[0, 0]
    B = Bcl[0]
    if delay:
        # states in the order [x, xk, delayed measurements]
        order = [*range(nx), *range(A.shape[0], n), *range(nx, A.shape[0])]
        Acl, B, C = Acl[np.ix_(order, order)], B[order], C[:, order]
    return SampledLoop(Acl, B, C, D, plant.dt)
