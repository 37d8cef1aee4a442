"""Structured fixed-order H∞ design of K0 (hinfstruct-like), section III-B.

Where the full-order route (Riccati with the exact disc, then balanced reduction) cannot
deliver a 5-state K0 with the reduced controller's properties (FFb: the disc-constrained
optimal K0 reduces to controllers that destabilize the loop), the 5-state K0 is optimized
directly:

    minimize  max_ω σ̄(F_l(P0, K0)(jω))                       (eq. 16 without regularization)
    subject to  every eigenvalue of K0 in the disc |1 + hλ| ≤ 1  (explicit in the modal form)
                loop stable at every p = 1/(J_s + J_arm) of a grid and at p → 0 (eq. 19)
                loop of the Euler controller with the ZOH plant at h Schur stable
                optional: tracking peak max |θp/θp,ref| ≤ bound at given J_arm
                optional: input-sensitivity peak max |1/(1 + L)| ≤ bound (margins)

K0 is parametrized in real modal form (complex pairs as 2×2 blocks [[σ, ω], [−ω, σ]],
real poles, C fixed to [1, 0] / 1 per mode so the parametrization has no redundant
state-scaling directions; σ = −e^a, ω = e^b, real poles −e^c), so the disc is an explicit
scalar constraint per mode. The max over the grid is written as an epigraph (min t,
σ_k ≤ t) and solved by SLSQP with exact gradients: σ̄ by its singular vectors, every
eigenvalue by its left and right eigenvectors (the closed-loop matrix is affine in the
controller). After each solve the exact H∞ norm is recomputed by SLICOT ab13dd; its peak
frequency is added to the grid and the solve repeated until the grid maximum is within
``rtol`` of the exact norm.

Several design plants (``plants``: the nominal one plus, e.g., plants drawn from a fit's
uncertainty) give one K0 for all of them: each plant has its own generalized plant P0_i
(eq. 16), its own loops (eq. 19 on a J_arm grid from its J_s, p → 0, the ZOH/Euler loop of
Remark 3.1) and its own tracking and sensitivity bounds, in one :class:`EpigraphObjective`
per plant; :class:`MultiPlantObjective` stacks them, so that t bounds max_i max_ω σ̄ and
the constraints are the union (the disc once). The grid is shared and refined at the
peak of the plant with the largest exact norm. The solver is local: a design for more
plants can end *below* a nominal-only design from another start; what holds is that the
nominal design started from the multi-plant K0 ends at most ``rtol`` above that K0's
nominal norm.

References
----------
Apkarian & Noll (2006), Nonsmooth H∞ synthesis, IEEE TAC 51(1); Chugh et al. eq. (16),
(19), Remark 3.1.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.controllers.augmentation import generalized_plant
from sysid.controllers.lft import closed_loop_check, hinf_norm, lft_matrices
from sysid.controllers.weights import HinfWeights
from sysid.errors import InfeasibleError, ParameterError
from sysid.frozen import read_only
from sysid.options import with_overrides
from sysid.system.loops import (
    CONTROLLER_INPUTS,
    M_TB_INPUT,
    MEASURED_INPUTS,
    N_PLANT_STATES,
    OMEGA_P_INPUT,
    PLANT_STATES,
    REF_INPUT,
    THETA_P_STATE,
    closed_loop_p,
    euler,
    loop_gain_from_responses,
    sampled_loop,
    transfer_matrix,
    zoh_plant,
)
from sysid.system.model import SteeringModel, measurement_matrix, plant_matrices
from sysid.system.parameters import SteeringParameters

#: Index of ω_p in the plant state (the row of the closed loop that M_mot drives).
OMEGA_P_STATE = PLANT_STATES.index("omega_p")
#: J_arm grid (kg·m²) of the stability constraints; p → 0 is always added.
J_ARM_CONSTRAINT = (0.0, 0.003, 0.01, 0.02, 0.03, 0.057, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0,
                    5.0, 10.0)


@dataclass(frozen=True)
class ModalForm:
    """Real modal parametrization of a K0 with ``n_complex`` pairs and ``n_real`` poles.

    Parameter vector: per pair (log −σ, log ω, B rows 2×3), per real pole (log −a, B row),
    then D (1×3). C is [1, 0] per pair and 1 per real pole.
    """

    n_complex: int
    n_real: int
    nmeas: int = 3

    @property
    def order(self) -> int:
        return 2 * self.n_complex + self.n_real

    @property
    def size(self) -> int:
        m = self.nmeas
        return self.n_complex * (2 + 2 * m) + self.n_real * (1 + m) + m

    def pole_slices(self) -> list[tuple[str, int]]:
        """(kind, index of the first log parameter) per mode."""
        out, i = [], 0
        m = self.nmeas
        for _ in range(self.n_complex):
            out.append(("c", i))
            i += 2 + 2 * m
        for _ in range(self.n_real):
            out.append(("r", i))
            i += 1 + m
        return out

    def log_mask(self) -> np.ndarray:
        mask = np.zeros(self.size, bool)
        for kind, i in self.pole_slices():
            mask[i] = True
            if kind == "c":
                mask[i + 1] = True
        return mask

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) of K0."""
        m, n = self.nmeas, self.order
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        C = np.zeros((1, n))
        k = 0
        for kind, i in self.pole_slices():
            if kind == "c":
                sg, om = -np.exp(theta[i]), np.exp(theta[i + 1])
                A[k:k + 2, k:k + 2] = [[sg, om], [-om, sg]]
                B[k] = theta[i + 2:i + 2 + m]
                B[k + 1] = theta[i + 2 + m:i + 2 + 2 * m]
                C[0, k] = 1.0
                k += 2
            else:
                A[k, k] = -np.exp(theta[i])
                B[k] = theta[i + 1:i + 1 + m]
                C[0, k] = 1.0
                k += 1
        D = theta[-m:].reshape(1, m).copy()
        return A, B, C, D

    def matrix_derivatives(self, theta: np.ndarray) -> tuple[np.ndarray, ...]:
        """dA (P, n, n), dB (P, n, m), dD (P, 1, m) with respect to each parameter."""
        m, n, P = self.nmeas, self.order, self.size
        dA = np.zeros((P, n, n))
        dB = np.zeros((P, n, m))
        dD = np.zeros((P, 1, m))
        k = 0
        for kind, i in self.pole_slices():
            if kind == "c":
                sg, om = -np.exp(theta[i]), np.exp(theta[i + 1])
                dA[i, k, k] = dA[i, k + 1, k + 1] = sg
                dA[i + 1, k, k + 1] = om
                dA[i + 1, k + 1, k] = -om
                for j in range(m):
                    dB[i + 2 + j, k, j] = 1.0
                    dB[i + 2 + m + j, k + 1, j] = 1.0
                k += 2
            else:
                dA[i, k, k] = -np.exp(theta[i])
                for j in range(m):
                    dB[i + 1 + j, k, j] = 1.0
                k += 1
        for j in range(m):
            dD[P - m + j, 0, j] = 1.0
        return dA, dB, dD

    def response(self, theta: np.ndarray, s: np.ndarray, *, grad: bool = False):
        """K0(s) on a grid, shape (N, m); with ``grad`` also dK (N, m, P)."""
        m, P = self.nmeas, self.size
        N = s.size
        K = np.tile(theta[-m:].astype(complex), (N, 1))
        dK = np.zeros((N, m, P), complex) if grad else None
        for kind, i in self.pole_slices():
            if kind == "c":
                sg, om = -np.exp(theta[i]), np.exp(theta[i + 1])
                b1, b2 = theta[i + 2:i + 2 + m], theta[i + 2 + m:i + 2 + 2 * m]
                q = s - sg
                den = q * q + om * om
                num = q[:, None] * b1 + om * b2
                K += num / den[:, None]
                if grad:
                    dsg = (-b1[None, :] / den[:, None]
                           + num * (2 * q / den ** 2)[:, None])
                    dom = b2[None, :] / den[:, None] - num * (2 * om / den ** 2)[:, None]
                    dK[:, :, i] = dsg * sg
                    dK[:, :, i + 1] = dom * om
                    for j in range(m):
                        dK[:, j, i + 2 + j] = q / den
                        dK[:, j, i + 2 + m + j] = om / den
            else:
                a = -np.exp(theta[i])
                b = theta[i + 1:i + 1 + m]
                r = 1.0 / (s - a)
                K += r[:, None] * b
                if grad:
                    dK[:, :, i] = (r * r)[:, None] * b * a
                    for j in range(m):
                        dK[:, j, i + 1 + j] = r
        if grad:
            for j in range(m):
                dK[:, j, P - m + j] = 1.0
        return K, dK

    def disc_margin(self, theta: np.ndarray, h: float, *, grad: bool = False):
        """Per complex pair g = 1 − h|λ|²/(2|σ|) (> 0 ⇔ strictly inside the disc)."""
        gs, dg = [], []
        for kind, i in self.pole_slices():
            if kind != "c":
                continue
            ea, eb = np.exp(theta[i]), np.exp(theta[i + 1])
            g = 1.0 - h * (ea * ea + eb * eb) / (2 * ea)
            gs.append(g)
            if grad:
                row = np.zeros(self.size)
                # g = 1 - h/2 (e^a + e^{2b - a})
                row[i] = -0.5 * h * (ea - eb * eb / ea)
                row[i + 1] = -h * eb * eb / ea
                dg.append(row)
        g = np.array(gs)
        if grad:
            return g, (np.array(dg) if dg else np.zeros((0, self.size)))
        return g

    def from_statespace(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                        h: float) -> np.ndarray:
        """Parameters of a K0 (A, B, C, D) with this structure; poles outside the disc
        (or unstable) are moved just inside first."""
        A, B, C, D = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C, D))
        lam, V = np.linalg.eig(A)
        cpx = [i for i in range(lam.size) if lam[i].imag > 1e-9 * max(1.0, abs(lam[i]))]
        real = [i for i in range(lam.size) if abs(lam[i].imag) <= 1e-9 * max(1.0, abs(lam[i]))]
        if len(cpx) != self.n_complex or len(real) != self.n_real:
            raise ParameterError(
                f"modal form: K0 has {len(cpx)} pairs and {len(real)} real poles, expected "
                f"{self.n_complex} and {self.n_real}")
        cols, blocks = [], []
        for i in cpx:
            cols += [V[:, i].real, V[:, i].imag]
            blocks.append(("c", lam[i]))
        for i in real:
            cols.append(V[:, i].real)
            blocks.append(("r", lam[i].real))
        T = np.column_stack(cols)
        Bm = np.linalg.solve(T, B)
        Cm = C @ T
        theta = np.zeros(self.size)
        m = self.nmeas
        k = 0
        # complex pairs first, then real poles, matching pole_slices()
        for (kind, i), (_, lam_k) in zip(self.pole_slices(), blocks, strict=True):
            if kind == "c":
                lam_k = into_disc(complex(lam_k), h)
                c1, c2 = Cm[0, k], Cm[0, k + 1]
                # M = [[a, b], [-b, a]] with [c1, c2] M = [1, 0]
                ab = np.linalg.solve(np.array([[c1, -c2], [c2, c1]]), [1.0, 0.0])
                M = np.array([[ab[0], ab[1]], [-ab[1], ab[0]]])
                b = np.linalg.solve(M, Bm[k:k + 2])
                theta[i] = np.log(-lam_k.real)
                theta[i + 1] = np.log(abs(lam_k.imag))
                theta[i + 2:i + 2 + m] = b[0]
                theta[i + 2 + m:i + 2 + 2 * m] = b[1]
                k += 2
            else:
                a = float(np.real(into_disc(complex(lam_k), h)))
                theta[i] = np.log(-a)
                theta[i + 1:i + 1 + m] = Bm[k] * Cm[0, k]
                k += 1
        theta[-m:] = D.ravel()
        return theta


def into_disc(lam: complex, h: float, g0: float = 2e-3, min_re: float = 1e-3) -> complex:
    """λ itself if strictly inside the disc |1 + hλ| ≤ 1 of Remark 3.1, else a point inside.

    Parameters
    ----------
    lam : complex
        Eigenvalue, rad/s.
    h : float
        Euler step, s.
    g0 : float
        Required margin of the disc constraint g = 1 − h|λ|²/(2|σ|) (see
        :meth:`ModalForm.disc_margin`).
    min_re : float
        Smallest |Re λ| of a real eigenvalue (keeps it off the imaginary axis), rad/s.

    Returns
    -------
    complex
        λ, or a nearby point (σ clipped, then ω) strictly inside the disc with margin g0.

    Examples
    --------
    >>> into_disc(complex(-3.0, 40.0), 1e-3)
    (-3+40j)
    >>> abs(1 + 1e-3 * into_disc(complex(5.0, 10.0), 1e-3)) < 1
    True
    """
    sg, om = abs(lam.real) if lam.real < 0 else 0.0, abs(lam.imag)
    if om <= 1e-12:
        a = min(max(sg, min_re), (2.0 - g0) / h)
        return complex(-a, 0.0)
    if sg > 0 and 1.0 - h * (sg * sg + om * om) / (2 * sg) >= g0:
        return lam
    q = 1.0 - g0
    om = min(om, 0.99 * q / h)
    disc = np.sqrt(q * q - (h * om) ** 2)
    r1, r2 = (q - disc) / h, (q + disc) / h
    sg = min(max(sg, r1 * 1.0001), r2 / 1.0001)
    return complex(-sg, om if lam.imag >= 0 else -om)


# ---------------------------------------------------------------------------------------------
# the problem data
# ---------------------------------------------------------------------------------------------
def partitioned_response(P, s: np.ndarray, nmeas: int, ncon: int) -> tuple[np.ndarray, ...]:
    """The generalized plant's response on s, split into its four blocks.

    Parameters
    ----------
    P : control.StateSpace or object with ``.A .B .C .D``
        Generalized plant (eq. 16) with ``nmeas`` measurements last among its outputs and
        ``ncon`` controls last among its inputs.
    s : numpy.ndarray
        (N,) complex points, rad/s.
    nmeas, ncon : int

    Returns
    -------
    P11, P12, P21, P22 : numpy.ndarray
        (N, nz, nw), (N, nz, ncon), (N, nmeas, nw), (N, nmeas, ncon).
    """
    G = transfer_matrix(P.A, P.B, P.C, P.D, s)
    nz = G.shape[1] - nmeas
    nw = G.shape[2] - ncon
    return G[:, :nz, :nw], G[:, :nz, nw:], G[:, nz:, :nw], G[:, nz:, nw:]


@dataclass
class LoopMaps:
    """The loops of the design with the implementable controller, and their derivatives.

    The loops themselves are those of :mod:`sysid.system.loops`: A'_cl(p) of eq. (19) at
    every p of ``p_grid`` (:func:`~sysid.system.loops.closed_loop_p`) and the ZOH plant at
    ``h`` with the Euler controller (:func:`~sysid.system.loops.sampled_loop`, Remark 3.1).
    What is added here is :meth:`d_cl_all`: both are affine in K0 (C of K0 fixed).

    Attributes
    ----------
    params : SteeringParameters
    T_f : float
        Time constant of W_f(s) = s/(1 + T_f s) in the implementable controller, s.
    h : float
        Euler and ZOH step, s.
    p_grid : numpy.ndarray
        p = 1/(J_s + J_arm) of the stability constraints; 0 is the limit J_arm → ∞.
    """

    params: SteeringParameters
    T_f: float
    h: float
    p_grid: np.ndarray

    def __post_init__(self) -> None:
        self.Cy = measurement_matrix(self.params)
        self.Bm = plant_matrices(self.params, 1.0)[1][:, 2].copy()   # B_mot, free of p
        self.plant_d = zoh_plant(self.params, self.h)
        self.Bd = self.plant_d.Bd[:, 0]

    def implementable(self, A, B, C, D):
        """The controller on [θp,ref, θp, ωp, M_tb] of K0 (A, B, C, D)."""
        from types import SimpleNamespace

        from sysid.controllers.reduction import implementable

        return implementable(SimpleNamespace(A=A, B=B, C=C, D=D, nstates=A.shape[0]), self.T_f)

    def cl(self, K: tuple, p: float) -> np.ndarray:
        """A'_cl(p) of eq. (19) with the implementable controller K = (A, B, C, D)."""
        return closed_loop_p(self.params, K, p).A

    def sampled(self, K: tuple) -> np.ndarray:
        """The sampled loop matrix: ZOH plant at h with the Euler form of K (Remark 3.1)."""
        return sampled_loop(self.plant_d, euler(*K, self.h)).A

    def d_cl_all(self, dA, dB, dD):
        """d(closed-loop matrix)/dθ for K0 derivatives dA (P,n,n), dB (P,n,m), dD (P,1,m)
        (C of K0 fixed): the implementable controller and the loop are affine in K0.

        The closed-loop state is [x, x_K0, x_int, x_f] (:data:`~sysid.system.loops.
        N_PLANT_STATES` plant states first); the implementable controller reads
        ν = C_s [x_int, x_f] + D_ν v on v = :data:`~sysid.system.loops.CONTROLLER_INPUTS`
        (:func:`sysid.controllers.reduction.implementable`)."""
        T_f = self.T_f
        Cs = np.array([[1.0, 0.0], [0.0, -1.0 / T_f], [0.0, 0.0]])
        Dn = np.zeros((3, len(CONTROLLER_INPUTS)))
        Dn[1, REF_INPUT] = 1.0 / T_f          # ν2 = W_f θp,ref − ωp
        Dn[1, OMEGA_P_INPUT] = -1.0
        Dn[2, M_TB_INPUT] = -1.0              # ν3 = −M_tb
        P, n = dA.shape[0], dA.shape[1]
        x = slice(0, N_PLANT_STATES)
        xk = slice(N_PLANT_STATES, N_PLANT_STATES + n)     # K0's states
        xs = slice(N_PLANT_STATES + n, None)               # the integrator and W_f
        out = np.zeros((P, N_PLANT_STATES + n + 2, N_PLANT_STATES + n + 2))
        dBc = dB @ Dn                      # (P, n, 4)
        dDc = dD @ Dn                      # (P, 1, 4)
        dCc2 = dD @ Cs                     # (P, 1, 2): the integrator and W_f columns
        out[:, x, x] = self.Bm[None, :, None] * (dDc[:, 0, MEASURED_INPUTS] @ self.Cy)[:, None, :]
        out[:, x, xs] = self.Bm[None, :, None] * dCc2[:, 0, None, :]
        out[:, xk, x] = dBc[:, :, MEASURED_INPUTS] @ self.Cy
        out[:, xk, xk] = dA
        out[:, xk, xs] = dB @ Cs
        return out


class TrackingPeak:
    """Constraint max_ω |F(jω)| ≤ ``peak`` at given J_arm (smooth log-sum-exp bound).

    With the implementable controller (integrator and W_f inside), K0 = [k1, k2, k3] reads
    θp, ωp and M_tb through u/θp = −k1/s, u/ωp = −k2, u/M_tb = −k3, and d = 1 + L is the
    return difference at the plant input M_mot, L of
    :func:`~sysid.system.loops.loop_gain_from_responses` (= G23 k1/s + G33 k2 + G43 k3):

    * ``quantity="tracking"``: F = θp/θp,ref = G23 (k1/s + k2 W_f)/d;
    * ``quantity="input_sensitivity"``: F = 1/d, the input sensitivity; max |1/d| ≤ M
      guarantees the gain margins [M/(M+1), M/(M−1)] and a phase margin 2·asin(1/(2M)).
    """

    def __init__(self, params: SteeringParameters, T_f: float, s: np.ndarray | None,
                 peak: float, J_arm: tuple[float, ...] = (0.0, 0.057),
                 band_hz: tuple[float, float] = (0.1, 100.0), sharpness: float = 200.0,
                 form: ModalForm | None = None, n_points: int = 400,
                 quantity: str = "tracking"):
        """With ``form`` the constraint has its own grid (``n_points`` log-spaced over
        ``band_hz``, dense enough for the resonances) and evaluates K0 on it itself;
        otherwise it uses the points of ``s`` inside the band and the K0 response passed
        to :meth:`__call__`."""
        if quantity not in ("tracking", "input_sensitivity"):
            raise ParameterError(f"quantity: expected 'tracking' or 'input_sensitivity', got "
                                 f"{quantity!r}")
        self.quantity = quantity
        self.form = form
        if form is not None:
            ss = 2j * np.pi * np.geomspace(band_hz[0], band_hz[1], n_points)
            self.idx = None
        else:
            f = s.imag / (2 * np.pi)
            self.idx = np.nonzero((f >= band_hz[0]) & (f <= band_hz[1]))[0]
            ss = s[self.idx]
        self.s, self.Wf, self.peak, self.beta = ss, ss / (1 + T_f * ss), float(peak), sharpness
        self.G = []
        for J in J_arm:
            G = SteeringModel(params, J_arm=J).response_matrix(ss.imag / (2 * np.pi))
            self.G.append((G[1, 2], G[2, 2], G[3, 2]))     # G23, G33, G43

    def __call__(self, theta, K, dK):
        if self.form is not None:
            k, dk = self.form.response(theta, self.s, grad=True)
        else:
            k, dk = K[self.idx], dK[self.idx]
        vals, grads = [], []
        s = self.s
        for G23, G33, G43 in self.G:
            d = 1 + loop_gain_from_responses((-k[:, 0] / s, -k[:, 1], -k[:, 2]),
                                             (G23, G33, G43))
            dd = np.stack([G23 / s, G33, G43], axis=1)
            if self.quantity == "tracking":
                n = k[:, 0] / s + k[:, 1] * self.Wf
                T = G23 * n / d
                dn = np.stack([1 / s, self.Wf, np.zeros_like(s)], axis=1)
                dT = (G23 / d ** 2)[:, None] * (dn * d[:, None] - n[:, None] * dd)  # (N, 3)
            else:
                T = 1.0 / d
                dT = -dd / (d ** 2)[:, None]
            mag = np.abs(T)
            # d|T|/dθ = Re(conj(T)/|T| · Σ_m ∂T/∂k_m · ∂k_m/∂θ)
            g = np.real(np.einsum("n,nm,nmp->np", np.conj(T) / mag, dT, dk))
            w = np.exp(self.beta * (mag - mag.max()))
            lse = mag.max() + np.log(w.sum()) / self.beta
            vals.append(lse)
            grads.append((w / w.sum()) @ g)
        return np.array(vals), np.array(grads)


@dataclass(frozen=True)
class StructuredOptions:
    """Options of :func:`structured_hinf` (each also accepted as a keyword argument).

    Attributes
    ----------
    form : ModalForm, optional
        Parametrization of K0 (default: from the start's pole structure).
    h : float, default 1e-3
        Disc |1 + hλ| ≤ 1 and Euler/ZOH step, s.
    J_arm : tuple of float, default :data:`J_ARM_CONSTRAINT`
        Stability-constraint grid, kg·m² (p → 0 added).
    freq_hz : tuple of float, optional
        Initial frequency grid (default 180 points log-spaced 1e-5 … 500 Hz: the
        near-cancelled integrator makes the peak sit at very low frequency for some
        weights).
    stab_eps : float, default 1e-6
        Required stability margin −max Re λ (rad/s) at every grid point.
    decay_rate, decay_J_max : float, default 0 and 1
        Required decay −max Re λ ≥ decay_rate (rad/s) of the loop at the grid points with
        J_arm ≤ decay_J_max (real integral action: without it the optimum nearly cancels
        the integrator; docs/hinf-reproduction.md). Default off.
    disc_eps : float, default 1e-3
        Required margin of the disc constraint g (see :meth:`ModalForm.disc_margin`).
    n_eig : int, default 3
        Number of rightmost eigenvalues constrained per loop.
    maxiter, restarts : int, default 30 and 20
        SLSQP iterations per run; runs (restarted from the best feasible point while it
        improves by 0.1 % or more).
    active_fraction : float, default 0.6
        Grid points with σ̄ ≥ this fraction of the maximum enter the epigraph.
    time_budget_s : float, default inf
        No restart begins after this time.
    rtol, max_refine : float and int, default 1e-3 and 4
        Grid-vs-exact tolerance; number of grid refinements. The returned γ is the exact
        norm; the grid maximum the solver minimized is within ``rtol`` of it unless the
        refinements ran out (:attr:`StructuredDiagnostics.grid_converged`).
    tracking_peak : float, optional
        If given, max |θp/θp,ref| ≤ tracking_peak (linear) at every J_arm of
        ``tracking_J_arm`` over 0.1–100 Hz (:class:`TrackingPeak`).
    sensitivity_peak : float, optional
        If given, max |1/(1 + L)| ≤ sensitivity_peak for the loop broken at the motor
        torque, at every J_arm of ``sensitivity_J_arm`` (margins; :class:`TrackingPeak`).
    plants : tuple of SteeringParameters, default ()
        Further design plants besides ``params`` (e.g. drawn from a fit's uncertainty).
        Each gets its own eq. (16) plant P0_i, its own loops of eq. (19) (p grid from its
        J_s, p → 0, the ZOH/Euler loop of Remark 3.1) and its own tracking and sensitivity
        constraints; the objective is max over plants and frequencies of σ̄(F_l(P0_i, K0))
        (:class:`MultiPlantObjective`), the disc is imposed once. The frequency grid is
        shared and refined at the peak of the plant with the largest exact norm.

    Examples
    --------
    >>> StructuredOptions(tracking_peak=1.4, J_arm=[0.0, 0.3]).J_arm
    (0.0, 0.3)
    """

    form: ModalForm | None = None
    h: float = 1e-3
    J_arm: tuple[float, ...] = J_ARM_CONSTRAINT
    freq_hz: tuple[float, ...] | None = None
    stab_eps: float = 1e-6
    decay_rate: float = 0.0
    decay_J_max: float = 1.0
    disc_eps: float = 1e-3
    n_eig: int = 3
    maxiter: int = 30
    restarts: int = 20
    active_fraction: float = 0.6
    time_budget_s: float = float("inf")
    rtol: float = 1e-3
    max_refine: int = 4
    tracking_peak: float | None = None
    tracking_J_arm: tuple[float, ...] = (0.0, 0.057)
    sensitivity_peak: float | None = None
    sensitivity_J_arm: tuple[float, ...] = (0.0, 0.057)
    plants: tuple[SteeringParameters, ...] = ()

    def __post_init__(self) -> None:
        for name in ("J_arm", "tracking_J_arm", "sensitivity_J_arm", "plants"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.freq_hz is not None:
            object.__setattr__(self, "freq_hz",
                               tuple(np.asarray(self.freq_hz, dtype=float).ravel().tolist()))


@dataclass(frozen=True)
class StructuredDiagnostics:
    """What :func:`structured_hinf` measured (read-only).

    Attributes
    ----------
    grid_points : int
        Size of the final frequency grid.
    min_constraint : float
        Smallest constraint value at the result (≥ 0).
    evaluations : int
        Objective evaluations on the final grid.
    history : tuple of (float, float)
        (elapsed s, best grid maximum) after each SLSQP run.
    n_plants : int
        Number of design plants, the nominal one included.
    gamma_per_plant : tuple of float
        Exact ‖F_l(P0_i, K0)‖∞ of every design plant, the nominal first.
    worst_plant : int
        Index of the largest of them.
    grid_converged : bool
        The grid maximum is within ``rtol`` of the exact norm (or the peak is on the grid).
    """

    grid_points: int
    min_constraint: float
    evaluations: int
    history: tuple[tuple[float, float], ...]
    n_plants: int
    gamma_per_plant: tuple[float, ...]
    worst_plant: int
    grid_converged: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "history", tuple(tuple(h) for h in self.history))
        object.__setattr__(self, "gamma_per_plant", tuple(self.gamma_per_plant))


@dataclass(frozen=True)
class StructuredResult:
    """Result of :func:`structured_hinf` (verified: see :func:`structured_hinf`)."""

    K0: Any
    theta: np.ndarray
    form: ModalForm
    gamma: float
    gamma_grid: float
    peak_hz: float
    iterations: int
    solve_time_s: float
    status: str
    diagnostics: StructuredDiagnostics

    @property
    def info(self) -> Mapping[str, Any]:
        """:attr:`diagnostics` as a read-only mapping of its fields."""
        return read_only(dataclasses.asdict(self.diagnostics))


class _Epigraph:
    """The SLSQP callbacks of the epigraph problem min t s.t. t ≥ σ_k (k active), cons ≥ 0,
    in the variables y = [θ/scale, t], over whatever ``_eval`` caches: ``sig`` (K,),
    ``dsig`` (K, P), ``cons`` (M,), ``dcons`` (M, P); ``active`` indexes ``sig``."""

    scale: np.ndarray
    active: np.ndarray
    best: tuple[float, np.ndarray] | None
    sig: np.ndarray
    dsig: np.ndarray
    cons: np.ndarray
    dcons: np.ndarray

    def _eval(self, y: np.ndarray) -> None:
        raise NotImplementedError

    def theta(self, y: np.ndarray) -> np.ndarray:
        return y[:-1] * self.scale

    def _keep_if_best(self, y: np.ndarray) -> None:
        """Remember y if it is feasible and its grid maximum the lowest so far."""
        gmax = float(np.max(self.sig))
        if (np.all(np.isfinite(self.cons)) and np.all(np.isfinite(self.sig))
                and np.min(self.cons) >= 0 and (self.best is None or gmax < self.best[0])):
            self.best = (gmax, y.copy())

    # SLSQP callbacks: y = [scaled theta, t]
    def f(self, y):
        return y[-1]

    def df(self, y):
        g = np.zeros_like(y)
        g[-1] = 1.0
        return g

    def c(self, y):
        self._eval(y)
        return np.concatenate([y[-1] - self.sig[self.active], self.cons])

    def dc(self, y):
        self._eval(y)
        N = self.active.size
        J1 = np.hstack([-self.dsig[self.active], np.ones((N, 1))])
        J2 = np.hstack([self.dcons, np.zeros((self.dcons.shape[0], 1))])
        return np.vstack([J1, J2])


class EpigraphObjective(_Epigraph):
    """Cached values and gradients of the epigraph problem in scaled variables.

    Parameters
    ----------
    form : ModalForm
    s : numpy.ndarray
        Frequency grid of σ̄(F_l(P0, K0)), complex rad/s.
    Pr : tuple
        :func:`partitioned_response` of P0 on ``s``.
    loop : LoopMaps
    h : float
        Euler and ZOH step, s.
    scale : numpy.ndarray
        Scaling of the parameters (θ = y[:-1]·scale).
    stab_eps : float or numpy.ndarray
        Required −max Re λ, one value or one per p > 0 point.
    n_eig : int
        Rightmost eigenvalues constrained per loop.
    disc_eps : float
        Required margin of the disc constraint.
    track : list of TrackingPeak, optional
    disc : bool, default True
        Include the disc constraint (a property of K0 alone: of the plants of a
        :class:`MultiPlantObjective` only the first carries it).
    """

    def __init__(self, form: ModalForm, s: np.ndarray, Pr: tuple, loop: LoopMaps, h: float,
                 scale: np.ndarray, stab_eps: float, n_eig: int, disc_eps: float,
                 track: list[tuple] | None = None, disc: bool = True):
        self.form, self.s, self.Pr, self.loop, self.h = form, s, Pr, loop, h
        self.scale, self.stab_eps, self.n_eig, self.disc_eps = scale, stab_eps, n_eig, disc_eps
        self.track = track or []
        self.disc = disc
        self._key = None
        self.best: tuple[float, np.ndarray] | None = None   # best feasible (grid γ, y)
        self.active = np.arange(s.size)                      # frequencies in the epigraph
        self.evaluations = 0

    def _eval(self, y: np.ndarray) -> None:
        key = y.tobytes()
        if key == self._key:
            return
        self._key = key
        try:
            with np.errstate(all="ignore"):
                self._eval_raw(y)
            ok = all(np.all(np.isfinite(x)) for x in (self.sig, self.dsig, self.cons,
                                                       self.dcons))
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            ok = False
        if not ok:
            # a wild trial point of the line search: report it as very bad, never feasible
            if not hasattr(self, "cons"):
                raise InfeasibleError("structured: the start point cannot be evaluated")
            n_p = self.scale.size
            self.sig = np.full(self.s.size, 1e10)
            self.dsig = np.zeros((self.s.size, n_p))
            self.cons = np.full(self.cons.size, -1e10)
            self.dcons = np.zeros((self.cons.size, n_p))

    def _eval_raw(self, y: np.ndarray) -> None:
        form, th = self.form, self.theta(y)
        P11, P12, P21, P22 = self.Pr
        K, dK = form.response(th, self.s, grad=True)           # (N, m), (N, m, P)
        a = np.einsum("nm,nmw->nw", K, P21)                   # K P21
        b = np.einsum("nm,nm->n", K, P22[:, :, 0])            # K P22
        den = 1.0 - b
        T = P11 + P12 * (a / den[:, None])[:, None, :]        # (N, nz, nw)
        U, S, Vh = np.linalg.svd(T)
        u, v = U[:, :, 0], Vh[:, 0, :].conj()
        sig = S[:, 0]
        Sz = P12[:, :, 0] / den[:, None]                      # (N, nz)
        Yw = P21 + P22 * (a / den[:, None])[:, None, :]       # (N, m, nw)
        alpha = np.einsum("nz,nz->n", u.conj(), Sz)
        beta = np.einsum("nmw,nw->nm", Yw, v)
        dsig = np.real(np.einsum("n,nm,nmp->np", alpha, beta, dK))   # (N, P)
        self.sig, self.dsig = sig, dsig * self.scale
        # loops
        A, B, C, D = form.matrices(th)
        dA, dB, dD = form.matrix_derivatives(th)
        Kc = self.loop.implementable(A, B, C, D)
        dcl = self.loop.d_cl_all(dA, dB, dD)                  # (P, ncl, ncl)
        vals, grads = [], []
        Ms = np.array([self.loop.cl(Kc, p) for p in self.loop.p_grid if p > 0])
        re, g = _top_eigs_batch(Ms, dcl, self.n_eig)
        # required decay per p > 0 point (scalar, or one value per point)
        eps = np.repeat(np.broadcast_to(np.asarray(self.stab_eps, dtype=float),
                                        (Ms.shape[0],)), self.n_eig)
        vals.append(-re - eps)
        grads.append(-g)
        if np.any(self.loop.p_grid == 0.0):
            # p -> 0: the wheel block decouples with both eigenvalues at 0 (Remark 3.2)
            M0 = self.loop.cl(Kc, 0.0)[THETA_P_STATE:, THETA_P_STATE:]
            re, g = _top_eigs_batch(M0[None], dcl[:, THETA_P_STATE:, THETA_P_STATE:],
                                    self.n_eig)
            vals.append(-re - float(np.min(self.stab_eps)))
            grads.append(-g)
        # Euler controller with the ZOH plant
        Md = self.loop.sampled(Kc)
        dMd = np.zeros((form.size,) + Md.shape)
        # dcl's ω_p' row carries B_mot·(dD_y C_y, dC_c): reuse it for the ZOH input vector
        x, xc, w = slice(0, N_PLANT_STATES), slice(N_PLANT_STATES, None), OMEGA_P_STATE
        dMd[:, x, x] = np.einsum("a,pb->pab", self.loop.Bd, dcl[:, w, x] / self.loop.Bm[w])
        dMd[:, x, xc] = np.einsum("a,pb->pab", self.loop.Bd, dcl[:, w, xc] / self.loop.Bm[w])
        dMd[:, xc, x] = self.h * dcl[:, xc, x]
        dMd[:, xc, xc] = self.h * dcl[:, xc, xc]
        mod, g = _top_eigs(Md, dMd, self.n_eig, np.abs,
                           lambda lam, dl: np.real(np.conj(lam) * dl) / np.abs(lam))
        vals.append((1.0 - mod) / self.h - float(np.min(self.stab_eps)))
        grads.append(-g / self.h)
        if self.disc:
            gd, dgd = form.disc_margin(th, self.h, grad=True)
            vals.append(gd - self.disc_eps)
            grads.append(dgd)
        for con in self.track:
            fv, fg = con(th, K, dK)
            vals.append(con.peak - fv)
            grads.append(-fg)
        self.cons = np.concatenate(vals)
        self.dcons = np.vstack(grads) * self.scale[None, :]
        self.evaluations += 1
        self._keep_if_best(y)


class MultiPlantObjective(_Epigraph):
    """The epigraph problem over several design plants, composed of one
    :class:`EpigraphObjective` per plant (same ``form``, ``scale`` and ``h``).

    ``sig`` stacks every plant's σ̄(F_l(P0_i, K0)) on its grid (plant-major), so t bounds
    the maximum over plants and frequencies; ``cons`` is the union of the plants'
    constraints in their order (the disc only once, carried by the first plant: build the
    others with ``disc=False``). With a single member every value is the member's own,
    bit for bit.

    Parameters
    ----------
    members : sequence of EpigraphObjective
        The nominal plant's first.

    Raises
    ------
    ParameterError
        No member, or members with different parameter scalings.

    Examples
    --------
    >>> MultiPlantObjective(())
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: MultiPlantObjective: expected at least one plant
    """

    def __init__(self, members):
        self.members = tuple(members)
        if not self.members:
            raise ParameterError("MultiPlantObjective: expected at least one plant")
        self.scale = self.members[0].scale
        if any(m.scale is not self.scale and not np.array_equal(m.scale, self.scale)
               for m in self.members):
            raise ParameterError("MultiPlantObjective: the plants' parameter scalings differ")
        sizes = [m.s.size for m in self.members]
        #: sig[offsets[i]:offsets[i + 1]] are plant i's values
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self._key = None
        self.best: tuple[float, np.ndarray] | None = None
        self.active = np.arange(self.offsets[-1])
        self.evaluations = 0

    def plant_sig(self, i: int) -> np.ndarray:
        """σ̄ on plant i's grid at the last evaluated point."""
        return self.sig[self.offsets[i]:self.offsets[i + 1]]

    def _eval(self, y: np.ndarray) -> None:
        key = y.tobytes()
        if key == self._key:
            return
        self._key = key
        for m in self.members:
            m._eval(y)
        ms = self.members
        self.sig = np.concatenate([m.sig for m in ms])
        self.dsig = np.vstack([m.dsig for m in ms])
        self.cons = np.concatenate([m.cons for m in ms])
        self.dcons = np.vstack([m.dcons for m in ms])
        self.evaluations += 1
        self._keep_if_best(y)


def _top_eigs_batch(Ms: np.ndarray, dM: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Real parts of the k rightmost eigenvalues (one per conjugate pair) of each matrix of
    the stack Ms (L, n, n), with gradients through the common dM (P, n, n): (L·k,), (L·k, P)."""
    lam, X = np.linalg.eig(Ms)
    Xi = np.linalg.inv(X)
    L, n = lam.shape
    key = np.where(lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam)), lam.real, -np.inf)
    order = np.argsort(-key, axis=1)[:, :k]
    rows = np.arange(L)[:, None]
    xs = X.transpose(0, 2, 1)[rows, order]          # (L, k, n) right eigenvectors
    ys = Xi[rows, order]                             # (L, k, n) rows of X^-1
    dl = np.einsum("lki,pij,lkj->lkp", ys, dM, xs)
    vals = lam[rows, order].real
    return vals.reshape(-1), dl.real.reshape(L * k, -1)


def _top_eigs(M, dM, k, fval, fgrad):
    """The k largest values fval(λ) (one per conjugate pair) and their gradients."""
    import scipy.linalg

    lam, Yl, Xr = scipy.linalg.eig(M, left=True, right=True)
    keep = lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam))
    idx = np.nonzero(keep)[0]
    order = idx[np.argsort(-fval(lam[idx]))][:k]
    vals = fval(lam[order])
    grads = []
    for j in order:
        x, yv = Xr[:, j], Yl[:, j]
        dl = np.einsum("i,pij,j->p", yv.conj(), dM, x) / (yv.conj() @ x)
        grads.append(fgrad(lam[j], dl))
    out_v = np.full(k, vals[-1] if vals.size else 0.0)
    out_v[:vals.size] = vals
    out_g = np.zeros((k, dM.shape[0]))
    out_g[:len(grads)] = np.array(grads)
    if len(grads) < k and grads:
        out_g[len(grads):] = grads[-1]
    return out_v, out_g


#: τ sought by the phase-1 solve (every constraint ≥ τ at its end).
_PHASE_ONE_MARGIN = 1e-7


def _phase_one(obj: _Epigraph, y: np.ndarray, bounds: list, maxiter: int,
               margin: float = _PHASE_ONE_MARGIN) -> tuple[np.ndarray, int, float]:
    """Maximize τ ≤ ``margin`` subject to every non-γ constraint ≥ τ (a strictly feasible
    start when τ reaches the margin): the point, SLSQP's iterations and its final τ."""
    import scipy.optimize

    obj._eval(y)
    z = y.copy()
    z[-1] = float(np.min(obj.cons))

    def cons(zz):
        yy = zz.copy()
        obj._eval(yy)
        return obj.cons - zz[-1]

    def dcons(zz):
        obj._eval(zz)
        J = obj.dcons
        return np.hstack([J, -np.ones((J.shape[0], 1))])

    b = list(bounds[:-1]) + [(None, margin)]
    sol = scipy.optimize.minimize(lambda zz: -zz[-1], z, jac=lambda zz: -np.eye(zz.size)[-1],
                                  method="SLSQP", bounds=b,
                                  constraints=[{"type": "ineq", "fun": cons, "jac": dcons}],
                                  options={"maxiter": maxiter, "ftol": 1e-12})
    out = sol.x.copy()
    out[-1] = 0.0
    return out, int(sol.nit), float(sol.x[-1])


def structured_hinf(params: SteeringParameters, weights: HinfWeights, start, *,
                    options: StructuredOptions | None = None,
                    **overrides: Any) -> StructuredResult:
    """Fixed-order H∞ design of K0 from a start controller (module docstring).

    Parameters
    ----------
    params : SteeringParameters
        The nominal design plant.
    weights : HinfWeights
    start : control.StateSpace or (A, B, C, D)
        Start K0 on ν (its pole structure fixes ``form`` unless given).
    options : StructuredOptions, optional
        Default ``StructuredOptions()``.
    **overrides
        Any field of :class:`StructuredOptions` (``tracking_peak=1.4``, …), applied on
        ``options``.

    Returns
    -------
    StructuredResult
        ``gamma`` is the largest exact ‖F_l(P0_i, K0)‖∞ (ab13dd) over the design plants,
        ``peak_hz`` that plant's peak; ``diagnostics.gamma_per_plant`` has every plant's,
        the nominal first, ``diagnostics.n_plants`` their number. The caller still runs
        the full verification (:func:`sysid.controllers.synthesis.synthesize_hinf`).

    Raises
    ------
    InfeasibleError
        SLSQP ends without a point satisfying the constraints, or the loop with some P0_i
        is unstable.
    ParameterError
        An entry of ``plants`` is not a SteeringParameters, or a keyword names no option.

    References
    ----------
    Chugh et al., eq. (16) (the objective), eq. (19) and Remark 3.2 (the J_arm grid and
    p → 0), Remark 3.1 (disc and Euler controller).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> from sysid.controllers.weights import tuned_weights
    >>> from sysid.controllers.synthesis import default_hinf_synthesis
    >>> K0 = default_hinf_synthesis("epas").K0_reduced                     # doctest: +SKIP
    >>> r = structured_hinf(EPAS, tuned_weights("epas"), K0,
    ...                     plants=[EPAS.replace(J_s=1.3 * EPAS.J_s)])      # doctest: +SKIP
    >>> d = r.diagnostics                                                  # doctest: +SKIP
    >>> d.n_plants, r.gamma == max(d.gamma_per_plant)                      # doctest: +SKIP
    (2, True)
    """
    t0 = time.perf_counter()
    opts = with_overrides(options, StructuredOptions, overrides, "structured_hinf")
    design = [params, *opts.plants]
    for i, pl in enumerate(design):
        if not isinstance(pl, SteeringParameters):
            raise ParameterError(f"{'params' if i == 0 else f'plants[{i - 1}]'}: expected "
                                 f"SteeringParameters, got {type(pl).__name__}")
    form, theta0 = _start_form(start, opts.form, opts.h)
    prob, y = _problem(design, weights, form, theta0, opts)
    f = (np.geomspace(1e-5, 500.0, 180) if opts.freq_hz is None
         else np.asarray(opts.freq_hz, float))
    y, it_total = _feasible_start(prob.objective(f), y, prob.bounds, opts.maxiter)
    history: list[tuple[float, float]] = []
    status, converged = "no solve", False
    for _ in range(opts.max_refine + 1):
        obj = prob.objective(f)
        obj._eval(y)
        status, iterations = _runs(obj, y, prob.bounds, opts, t0, history, status)
        it_total += iterations
        y = obj.best[1].copy()
        obj._eval(y)
        th = obj.theta(y)
        K, gammas = _exact_norms(prob.P0s, form, th, status)
        worst = int(np.argmax(gammas))
        g = gammas[worst]
        grid_max = float(np.max(obj.sig))
        _, w_peak = hinf_norm(*lft_matrices(prob.P0s[worst], K, 3, 1))
        if g <= grid_max * (1 + opts.rtol):
            converged = True
            break
        # the exact peak may sit at (or numerically near) DC, where P0 has its integrators:
        # add a point just below the grid instead of s = 0
        f_new = max(w_peak / (2 * np.pi), 0.1 * f[0])
        if not np.isfinite(f_new) or np.min(np.abs(f - f_new)) <= 1e-9 * f_new:
            converged = True
            break    # peak at ω → ∞ (feedthrough) or already on the grid: γ is exact anyway
        f = np.sort(np.append(f, f_new))
    viol = float(np.min(obj.cons))
    if viol < 0:
        raise InfeasibleError(f"structured: constraints violated ({viol:.3g}); SLSQP: {status}")
    diagnostics = StructuredDiagnostics(
        grid_points=int(f.size), min_constraint=viol, evaluations=obj.evaluations,
        history=history, n_plants=len(design), gamma_per_plant=gammas, worst_plant=worst,
        grid_converged=converged)
    return StructuredResult(K0=K, theta=th, form=form, gamma=float(g), gamma_grid=grid_max,
                            peak_hz=float(w_peak / (2 * np.pi)), iterations=it_total,
                            solve_time_s=time.perf_counter() - t0, status=status,
                            diagnostics=diagnostics)


def _start_form(start, form: ModalForm | None, h: float) -> tuple[ModalForm, np.ndarray]:
    """The modal form (default: the start's pole structure) and the start's θ in it."""
    if isinstance(start, tuple):
        A0, B0, C0, D0 = start
    else:
        A0, B0, C0, D0 = (np.asarray(getattr(start, k), dtype=float) for k in "ABCD")
    if form is None:
        lam = np.linalg.eigvals(np.atleast_2d(A0))
        ncp = int(np.sum(lam.imag > 1e-9 * np.maximum(1.0, np.abs(lam))))
        form = ModalForm(ncp, lam.size - 2 * ncp)
    return form, form.from_statespace(A0, B0, C0, D0, h)


@dataclass(frozen=True, eq=False)
class _Problem:
    """The data of one structured design that does not depend on the frequency grid."""

    form: ModalForm
    scale: np.ndarray
    bounds: list
    P0s: list
    loops: list
    tracks: list
    eps_p: np.ndarray
    opts: StructuredOptions

    def objective(self, f: np.ndarray) -> MultiPlantObjective:
        """The epigraph problem on the grid ``f`` (Hz), one member per design plant."""
        s = 2j * np.pi * f
        o = self.opts
        return MultiPlantObjective(
            EpigraphObjective(self.form, s, partitioned_response(P, s, 3, 1), loop, o.h,
                              self.scale, self.eps_p, o.n_eig, o.disc_eps, track,
                              disc=(i == 0))
            for i, (P, loop, track) in enumerate(zip(self.P0s, self.loops, self.tracks,
                                                     strict=True)))


def _problem(design: list, weights: HinfWeights, form: ModalForm, theta0: np.ndarray,
             opts: StructuredOptions) -> tuple[_Problem, np.ndarray]:
    """Plants, loops and constraints of every design plant, the scaling of θ and its
    bounds; and the scaled start y = [θ0/scale, t = 0]."""
    P0s = [generalized_plant(pl, weights) for pl in design]
    eps_p = np.array([max(opts.stab_eps, opts.decay_rate) if j <= opts.decay_J_max
                      else opts.stab_eps for j in opts.J_arm])
    loops = [LoopMaps(pl, weights.T_f, opts.h,
                      np.array([1.0 / (pl.J_s + j) for j in opts.J_arm] + [0.0]))
             for pl in design]
    logm = form.log_mask()
    scale = np.where(logm, 1.0, np.maximum(np.abs(theta0), 1e-6))
    grp = np.abs(theta0[~logm])
    scale[~logm] = np.maximum(scale[~logm], 0.05 * np.sqrt(np.mean(grp ** 2)))
    y = np.append(theta0 / scale, 0.0)
    bounds = [((np.log(1e-4), np.log(1.999 / opts.h)) if lm else (None, None)) for lm in logm]
    bounds.append((0.0, None))
    tracks = [_peak_constraints(pl, weights.T_f, form, opts) for pl in design]
    return _Problem(form, scale, bounds, P0s, loops, tracks, eps_p, opts), y


def _peak_constraints(pl: SteeringParameters, T_f: float, form: ModalForm,
                      opts: StructuredOptions) -> list[TrackingPeak]:
    """The tracking and sensitivity bounds of one plant (each on its own grid: ``form``
    given, so independent of the objective's)."""
    out = []
    if opts.tracking_peak is not None:
        out.append(TrackingPeak(pl, T_f, None, opts.tracking_peak, opts.tracking_J_arm,
                                form=form))
    if opts.sensitivity_peak is not None:
        out.append(TrackingPeak(pl, T_f, None, opts.sensitivity_peak, opts.sensitivity_J_arm,
                                form=form, quantity="input_sensitivity"))
    return out


def _feasible_start(obj: _Epigraph, y: np.ndarray, bounds: list,
                    maxiter: int) -> tuple[np.ndarray, int]:
    """A start satisfying every constraint (phase 1 where y does not) and SLSQP's
    iterations; InfeasibleError where none is found."""
    iterations = 0
    obj._eval(y)
    # repeated (at most twice) only where SLSQP stopped with τ at the margin and the
    # constraints still violated: its own tolerance can call such a point feasible
    for _ in range(3):
        if np.min(obj.cons) >= 0:
            break
        y, it, tau = _phase_one(obj, y, bounds, maxiter)
        iterations += it
        obj._eval(y)
        if tau < 0.5 * _PHASE_ONE_MARGIN:
            break
    obj._eval(y)
    if np.min(obj.cons) < 0:
        raise InfeasibleError(f"structured: no feasible start (min constraint "
                              f"{np.min(obj.cons):.3g})")
    return y, iterations


def _runs(obj: _Epigraph, y: np.ndarray, bounds: list, opts: StructuredOptions, t0: float,
          history: list, status: str) -> tuple[str, int]:
    """The SLSQP runs on one grid, each restarted from the best feasible point, until one
    gains less than 0.1 % (or the time budget is spent): SLSQP's last message and its
    iterations; ``history`` gets (elapsed s, best grid maximum) per run."""
    import scipy.optimize

    cons = [{"type": "ineq", "fun": obj.c, "jac": obj.dc}]
    prev = np.inf
    iterations = 0
    for restart in range(opts.restarts):
        start_y = y.copy() if obj.best is None else obj.best[1].copy()
        obj._eval(start_y)
        # epigraph on the (plant, frequency) points near the peak only (the others are
        # far below)
        near = np.nonzero(obj.sig >= opts.active_fraction * np.max(obj.sig))[0]
        obj.active = np.union1d(obj.active if restart else near, near)
        start_y[-1] = float(np.max(obj.sig)) * 1.001
        sol = scipy.optimize.minimize(obj.f, start_y, jac=obj.df, method="SLSQP",
                                      bounds=bounds, constraints=cons,
                                      options={"maxiter": opts.maxiter, "ftol": 1e-10})
        iterations += int(sol.nit)
        status = str(sol.message)
        obj._eval(sol.x)
        if obj.best is None:
            break
        history.append((time.perf_counter() - t0, obj.best[0]))
        if obj.best[0] > prev * (1 - 1e-3):
            break
        prev = min(prev, obj.best[0])
        if time.perf_counter() - t0 > opts.time_budget_s:
            break
    if obj.best is None:
        raise InfeasibleError(f"structured: SLSQP left the feasible set ({status})")
    return status, iterations


def _exact_norms(P0s: list, form: ModalForm, th: np.ndarray,
                 status: str) -> tuple[Any, list[float]]:
    """K0 of θ and its exact ‖F_l(P0_i, K0)‖∞ on every design plant; InfeasibleError
    where a loop is unstable."""
    import control

    K = control.ss(*form.matrices(th))
    gammas = []
    for i, P0 in enumerate(P0s):
        g_i, margin, _ = closed_loop_check(P0, K, 3, 1)
        if not np.isfinite(g_i):
            which = "" if i == 0 else f" of design plant {i}"
            raise InfeasibleError(f"structured: loop with eq. 16{which} unstable "
                                  f"({margin:.3g}); SLSQP: {status}")
        gammas.append(float(g_i))
    return K, gammas
