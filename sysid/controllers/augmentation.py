"""The generalized plant of the paper's H∞ design (eq. 16, Fig. 4) and its regularization.

Exogenous inputs w = [n1, n2, r], control u = M_mot, performance outputs
z = [z_d, z_1, z_2, z_u], measurements ν = [∫e_θ, ė_θ, −(M_tb + d_2)] with

* e_θ = r − θ_p − d_1, d_1 = W_d1 n1 (noise on θ_p), integrated inside the plant (ν1);
* ė_θ = W_f r − ω_p (ν2, the reference derivative through W_f);
* ν3 = −(M_tb + d_2), d_2 = W_d2 n2 (negative torque feedback, section III-B);
* z_d = W_zd ω_s, z_1 = W_z1 e_θ, z_2 = W_z2 (M_tb + d_2), z_u = W_zu u.

Order 13: plant 4, W_f 1, W_d1 1, W_d2 1, integrator 1, W_zd 1, W_z1 2, W_z2 1, W_zu 1.

As stated the problem is singular: no exogenous input drives the steering rigid-body
mode, the integrated error has no noise feedthrough, ė_θ carries a factor s, W_d2 is
high-pass, and z does not see the integrator at s = 0 — SLICOT (and any Riccati solver)
refuses it, and the LMI optimum runs X, Y to infinity. :class:`Regularization` adds,
for synthesis only, white noise on the three measurements, small disturbance torques on
M_arm and M_d and a small penalty on ∫e (or shifts the integrator to 1/(s + a)).
The achieved norm is always recomputed on the plant *without* regularization.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sysid.controllers.weights import HinfWeights
from sysid.errors import ParameterError
from sysid.system.parameters import SteeringParameters

W_NAMES = ("n1", "n2", "r")
Z_NAMES = ("z_d", "z_1", "z_2", "z_u")
NU_NAMES = ("nu_int_e", "nu_de", "nu_mtb")
U_NAMES = ("M_mot",)
REG_W_NAMES = ("v1", "v2", "v3", "d_arm", "d_d")


@dataclass(frozen=True)
class Regularization:
    """Synthesis-only regularization of eq. (16) (see module docstring).

    Parameters
    ----------
    noise : float, default 1e-3
        Gain of white noise added to each of the three measurements ν (makes D21 full rank).
    disturbance : float, default 1e-3
        Gain of the disturbance torques M_arm and M_d (drives the rigid-body mode).
    integral_penalty : float, default 0.1
        Weight of an extra performance output z_i = integral_penalty·∫e (makes the
        integrator observable from z at s = 0).
    integrator_shift : float, default 0
        If > 0, the integrator becomes 1/(s + integrator_shift) (rad/s) for synthesis.

    Examples
    --------
    >>> Regularization().is_active
    True
    >>> Regularization.none().is_active
    False
    """

    noise: float = 1e-3
    disturbance: float = 1e-3
    integral_penalty: float = 0.1
    integrator_shift: float = 0.0

    def __post_init__(self) -> None:
        for key in ("noise", "disturbance", "integral_penalty", "integrator_shift"):
            value = float(getattr(self, key))
            if not math.isfinite(value) or value < 0:
                raise ParameterError(f"{key}: expected a finite value >= 0, got {value!r}")
            object.__setattr__(self, key, value)

    @classmethod
    def none(cls) -> Regularization:
        """No regularization: the plant exactly as eq. (16)."""
        return cls(noise=0.0, disturbance=0.0, integral_penalty=0.0, integrator_shift=0.0)

    @property
    def is_active(self) -> bool:
        return any((self.noise, self.disturbance, self.integral_penalty, self.integrator_shift))


def _first_order(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    """Realization (a, b, c, d) of (n1 s + n0)/(d1 s + d0), d1 > 0."""
    n1, n0 = num
    d1, d0 = den
    a = -d0 / d1
    d = n1 / d1
    # (n1 s + n0)/(d1 s + d0) = d + (n0 - d d0)/(d1 s + d0)
    c = (n0 - d * d0) / d1
    return np.array([[a]]), np.array([[1.0]]), np.array([[c]]), np.array([[d]])


def generalized_plant(params: SteeringParameters, weights: HinfWeights, *,
                      regularization: Regularization | None = None, J_arm: float = 0.0):
    """Generalized plant P of eq. (16) as a ``control.StateSpace`` with named signals.

    Parameters
    ----------
    params : SteeringParameters
        Plant parameters (Table I or a fit).
    weights : HinfWeights
        Weighting functions (Appendix C).
    regularization : Regularization, optional
        ``None`` (default): the plant exactly as eq. (16). Otherwise the extra inputs
        ``v1, v2, v3, d_arm, d_d`` are appended to w and, if ``integral_penalty > 0``,
        the output ``z_i`` to z. A weight set with ``w_int > 0`` always has ``z_i``
        (weight max(w_int, integral_penalty)).
    J_arm : float, default 0
        Arm inertia coupled to the steering wheel, kg·m².

    Returns
    -------
    control.StateSpace
        Inputs ``[w..., M_mot]``, outputs ``[z..., nu_int_e, nu_de, nu_mtb]``; the last
        input is the control, the last three outputs the measurements
        (``nmeas = 3``, ``ncon = 1``). 13 states: ``theta_s, omega_s, theta_p, omega_p,
        x_f, x_d1, x_d2, x_int, x_zd, x_z1a, x_z1b, x_z2, x_zu``.

    References
    ----------
    Chugh et al., eq. (16), Fig. 4, Appendix C.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> from sysid.controllers.weights import EPAS_WEIGHTS
    >>> P = generalized_plant(EPAS, EPAS_WEIGHTS)
    >>> P.nstates, P.ninputs, P.noutputs
    (13, 4, 7)
    """
    import control

    from sysid.system.model import SteeringModel

    reg = Regularization.none() if regularization is None else regularization
    Ap, Bp, Cp, _ = SteeringModel(params, J_arm=J_arm).matrices()
    # plant inputs [M_arm, M_d, M_mot], outputs [omega_s, theta_p, omega_p, M_tb]
    use_reg = reg.is_active
    # the integral output: design weight w_int (always) or the regularization penalty
    w_int = max(weights.w_int, reg.integral_penalty if use_reg else 0.0)
    n_w = 3 + (5 if use_reg else 0)
    n_z = 4 + (1 if w_int > 0 else 0)
    bld = _Assembly(np.zeros((N_STATES, N_STATES)), np.zeros((N_STATES, n_w + 1)), Cp)
    # plant dynamics
    iu = n_w  # control column
    bld.A[_PLANT, _PLANT] = Ap
    bld.B[_PLANT, iu] = Bp[:, 2]
    if use_reg and reg.disturbance > 0:
        bld.B[_PLANT, 6] = reg.disturbance * Bp[:, 0]
        bld.B[_PLANT, 7] = reg.disturbance * Bp[:, 1]
    rows, meas = _signals(bld, weights, reg, iu)
    if n_z == 5:
        rows.append((w_int * bld.state(_I_INT), np.zeros(n_w + 1)))
    if use_reg and reg.noise > 0:
        for k in range(3):
            meas[k] = (meas[k][0], meas[k][1] + reg.noise * bld.unit_w(3 + k))
    C = np.zeros((n_z + 3, N_STATES))
    D = np.zeros((n_z + 3, n_w + 1))
    for r_i, (cx, dw) in enumerate(rows + meas):
        C[r_i] = cx
        D[r_i] = dw
    inputs = list(W_NAMES) + (list(REG_W_NAMES) if use_reg else []) + list(U_NAMES)
    outputs = list(Z_NAMES) + (["z_i"] if n_z == 5 else []) + list(NU_NAMES)
    return control.ss(bld.A, bld.B, C, D, states=list(STATES), inputs=inputs,
                      outputs=outputs, name="P_eq16")


#: The 13 states of :func:`generalized_plant`, in order.
STATES = ("theta_s", "omega_s", "theta_p", "omega_p", "x_f", "x_d1", "x_d2", "x_int",
          "x_zd", "x_z1a", "x_z1b", "x_z2", "x_zu")
N_STATES = len(STATES)
_PLANT = slice(0, 4)
_I_F, _I_D1, _I_D2, _I_INT, _I_ZD, _I_Z1A, _I_Z1B, _I_Z2, _I_ZU = range(4, N_STATES)


@dataclass
class _Assembly:
    """A and B of the generalized plant being assembled; every signal is a pair
    (state row, input row) of its output equation."""

    A: np.ndarray
    B: np.ndarray
    Cp: np.ndarray

    def unit_w(self, j: int) -> np.ndarray:
        v = np.zeros(self.B.shape[1])
        v[j] = 1.0
        return v

    def state(self, i: int) -> np.ndarray:
        x = np.zeros(self.A.shape[0])
        x[i] = 1.0
        return x

    def plant_output(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        cx = np.zeros(self.A.shape[0])
        cx[_PLANT] = self.Cp[k]
        return cx, np.zeros(self.B.shape[1])

    def add_filter(self, i: int, blk: tuple[np.ndarray, ...], in_x: np.ndarray,
                   in_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State ``i`` filters the signal (in_x, in_w) by the first-order ``blk``; its
        output signal."""
        a, b, c, d = (float(m[0, 0]) for m in blk)
        self.A[i, i] = a
        self.A[i] += b * in_x
        self.B[i] += b * in_w
        out_x = d * in_x
        out_x = out_x.copy()
        out_x[i] += c
        return out_x, d * in_w


def _signals(bld: _Assembly, wt: HinfWeights, reg: Regularization, iu: int
             ) -> tuple[list, list]:
    """The weight filters, the error and its integrator (eq. 16, Fig. 4): the performance
    outputs [z_d, z_1, z_2, z_u] and the measurements [ν1, ν2, ν3] as signals."""
    blocks = {name: _first_order(*wt.coefficients(name))
              for name in ("W_f", "W_d1", "W_d2", "W_zd", "W_z2", "W_zu")}
    # W_z1 = w (1 + T_z s)^2/(1 + T_p s)^2 as a cascade of two first-order sections
    z1a = _first_order([wt.w_z1 * wt.T_z1, wt.w_z1], [wt.T_p1, 1.0])
    z1b = _first_order([wt.T_z1, 1.0], [wt.T_p1, 1.0])
    zero_x = np.zeros(N_STATES)
    # noise filters: d1 = W_d1 n1, d2 = W_d2 n2; W_f r
    d1_x, d1_w = bld.add_filter(_I_D1, blocks["W_d1"], zero_x, bld.unit_w(0))
    d2_x, d2_w = bld.add_filter(_I_D2, blocks["W_d2"], zero_x, bld.unit_w(1))
    rf_x, rf_w = bld.add_filter(_I_F, blocks["W_f"], zero_x, bld.unit_w(2))
    th_x, th_w = bld.plant_output(1)
    om_x, om_w = bld.plant_output(2)
    mt_x, mt_w = bld.plant_output(3)
    ws_x, ws_w = bld.plant_output(0)
    # e = r - theta_p - d1
    e_x = -th_x - d1_x
    e_w = bld.unit_w(2) - th_w - d1_w
    # integrator on e
    bld.A[_I_INT] += e_x
    bld.B[_I_INT] += e_w
    bld.A[_I_INT, _I_INT] -= reg.integrator_shift
    int_x = bld.state(_I_INT)
    # torque measurement
    mtd_x, mtd_w = mt_x + d2_x, mt_w + d2_w
    # performance outputs
    zd = bld.add_filter(_I_ZD, blocks["W_zd"], ws_x, ws_w)
    z1m = bld.add_filter(_I_Z1A, z1a, e_x, e_w)
    z1 = bld.add_filter(_I_Z1B, z1b, *z1m)
    z2 = bld.add_filter(_I_Z2, blocks["W_z2"], mtd_x, mtd_w)
    zu = bld.add_filter(_I_ZU, blocks["W_zu"], zero_x, bld.unit_w(iu))
    n_in = bld.B.shape[1]
    meas = [(int_x, np.zeros(n_in)), (rf_x - om_x, rf_w - om_w), (-mtd_x, -mtd_w)]
    return [zd, z1, z2, zu], meas


def partition(P, nmeas: int, ncon: int) -> dict[str, np.ndarray]:
    """Blocks A, B1, B2, C1, C2, D11, D12, D21, D22 of a generalized plant."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    nw = B.shape[1] - ncon
    nz = C.shape[0] - nmeas
    return {"A": A, "B1": B[:, :nw], "B2": B[:, nw:], "C1": C[:nz], "C2": C[nz:],
            "D11": D[:nz, :nw], "D12": D[:nz, nw:], "D21": D[nz:, :nw], "D22": D[nz:, nw:]}

