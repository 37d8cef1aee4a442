"""A "foreign rig": steering logs made the way another lab's rig and logger would make them.

It shares no code with the project's own simulator or model: the physics of the paper's
section II (eq. 1–2) is written here again with numpy and scipy only, integrated with the
classical Runge–Kutta rule (RK4) at ten steps per logged sample (10 kHz for 1 kHz logs), not
with the matrix exponential of a zero-order hold, and written out as a CSV in the user's own
column names and units with the signal map (and, for a closed loop, the gains file) a user
would write.

The plant, x = [θs, ωs, θp, ωp] (eq. 1–2, free steering wheel M_arm = 0 unless given):

    (J_s + J_arm) ω̇s = −b_s ωs − M_tb + M_arm
    J_p ω̇p = −b_p ωp − M_d + M_tb + i_mot M_mot − M_fric
    M_tb = c_tb·dz(θs − θp) + k_tb (ωs − ωp)

with optional Coulomb friction at the pinion M_fric = F_c·tanh(ωp/ε) (a smoothed sign;
``friction_Nm`` = F_c, ``friction_eps_rad_s`` = ε) and an optional backlash in the torsion
bar: dz is a dead zone of total width ``backlash_rad`` (dz(δ) = 0 for |δ| ≤ w/2, else
δ ∓ w/2), in the stiffness term only. Both are off by default.

Timing as on a rig: at t_k = k/fs the sensors are read (the state at t_k plus noise), the
command M_mot[k] is computed and held until t_{k+1} (zero-order hold), so no logged output
depends on the command of its own sample.

Sensor noise (``noise_scale`` times the rms levels :data:`NOISE_RMS`: 1e-4 rad, 1e-2 rad/s,
2.5e-2 N·m on θp, ωp, M_tb) is white or AR(1) (ρ = 0.95, scaled to the same rms).
Quantization (optional, after the noise), :data:`QUANT_STEP`: θp 2π/2¹⁶ rad (a 16-bit
absolute pinion encoder), ωp 0.1 °/s (a CAN speed signal), M_tb 0.01 N·m, and the motor
command 1 mN·m (the plant gets the quantized command, so the log holds what was applied).

The excitations (:data:`KINDS`): ``sweep_stopped`` (EPAS, log sweep 0.1–20 Hz over 120 s,
stopped at a seeded fraction 0.90–0.95 of its length, no taper at the end),
``sweep_ar1_quant`` (the same with AR(1) noise and quantization), ``multisine`` (EPAS, odd
random-phase multisine, 8 periods of 10 s), ``stepped`` (EPAS, stepped sine, 25 frequencies
0.3–20 Hz; :func:`stepped_sine`) and ``ffb_indirect`` (FFb under the classical position
controller of eq. 3 with the Table II gains, a 15 Hz low-pass on ωp and W_f-filtered
reference derivatives, Euler at 1 kHz; :func:`classical_step`).

References
----------
Chugh, Bruzelius, Kulcsár, "Robust H∞ position controller for steering systems": eq. (1)–(2)
(plant), eq. (3) (classical controller), Table I (parameters), Table II (gains), Table IV
(the W_f time constant T = 0.0106 s).

Examples
--------
>>> log = simulate("multisine", seed=1, noise_scale=0.0, periods=2)
>>> sorted(log.signals), log.system, log.experiment
(['M_mot', 'M_tb', 'omega_p', 'theta_p'], 'epas', 'open_loop')
>>> len(log.time_s)
20000
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.signal import lfilter

__all__ = [
    "KINDS", "NOISE_RMS", "QUANT_STEP", "TABLE_I", "TABLE_II", "ForeignLog", "LogFiles",
    "Plant", "ar1_noise", "classical_matrices", "closed_loop_radius", "draw_plant",
    "held_map", "log_sweep", "odd_multisine", "rk4_matrices", "simulate",
    "simulate_closed_loop", "simulate_open_loop", "stepped_sine", "write_log",
]

#: Table I of the paper (SI units: N·m·s/rad, kg·m², N·m/rad, N·m·s/rad, N·m·s/rad, kg·m², -).
TABLE_I: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "epas": MappingProxyType({"b_s": 0.1414, "J_s": 0.0337, "c_tb": 143.24, "k_tb": 0.2292,
                              "b_p": 0.2964, "J_p": 0.1658, "i_mot": 25.0}),
    "ffb": MappingProxyType({"b_s": 0.0195, "J_s": 0.0286, "c_tb": 143.24, "k_tb": 0.1150,
                             "b_p": 0.0085, "J_p": 0.0017, "i_mot": 3.0}),
})

#: Table II of the paper: the classical position controller's gains β0..β3.
TABLE_II: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "epas": MappingProxyType({"beta0": 8.0, "beta1": 5.0, "beta2": 0.48, "beta3": 0.0065}),
    "ffb": MappingProxyType({"beta0": 15.0, "beta1": 5.0, "beta2": 0.325, "beta3": 0.00035}),
})

#: The FFb rig's first-order low-pass on the measured ωp (section IV-B), Hz.
OMEGA_FILTER_HZ = 15.0
#: T of W_f(s) = s/(1 + T s), which forms the reference's derivatives (Table IV), s.
REFERENCE_FILTER_T = 0.0106

#: Sensor noise rms at ``noise_scale`` 1 (rad, rad/s, N·m).
NOISE_RMS: Mapping[str, float] = MappingProxyType(
    {"theta_p": 1e-4, "omega_p": 1e-2, "M_tb": 2.5e-2})
#: Quantization steps (rad, rad/s, N·m, N·m) when ``quantize`` is on.
QUANT_STEP: Mapping[str, float] = MappingProxyType({
    "theta_p": 2.0 * math.pi / 2**16, "omega_p": math.radians(0.1), "M_tb": 0.01,
    "M_mot": 1e-3})

#: Each kind: (system, experiment, noise model, quantized).
KINDS: Mapping[str, tuple[str, str, str, bool]] = MappingProxyType({
    "sweep_stopped": ("epas", "open_loop", "white", False),
    "sweep_ar1_quant": ("epas", "open_loop", "ar1", True),
    "multisine": ("epas", "open_loop", "white", False),
    "stepped": ("epas", "open_loop", "white", False),
    "ffb_indirect": ("ffb", "closed_loop", "white", False),
})

#: EPAS motor-torque amplitude of the sweeps and steps, N·m: θp ≈ 2.6 rad at 0.1 Hz on the
#: Table I plant, the motion of the project's example EPAS logs (about ±2 rad).
EPAS_AMPLITUDE_NM = 0.03
#: FFb reference amplitude: 1° (the paper's FFb identification, section II-B), rad.
FFB_REFERENCE_RAD = math.radians(1.0)

#: The user's CSV columns per canonical signal: (column, factor from SI to the column's unit).
CSV_COLUMNS: Mapping[str, tuple[str, float]] = MappingProxyType({
    "M_mot": ("MotTrq_Nm", 1.0),
    "theta_p": ("PinionAngle_deg", 180.0 / math.pi),
    "omega_p": ("pinion_speed[deg/s]", 180.0 / math.pi),
    "M_tb": ("tbar_torque", 1.0),
    "theta_p_ref": ("PinionAngleRef_deg", 180.0 / math.pi),
})


@dataclass(frozen=True)
class Plant:
    """The 2-DOF plant of eq. (1)–(2) with the nonlinear options of this rig.

    Examples
    --------
    >>> A, B = Plant(**TABLE_I["epas"]).matrices()
    >>> A.shape, B.shape
    ((4, 4), (4, 3))
    """

    b_s: float
    J_s: float
    c_tb: float
    k_tb: float
    b_p: float
    J_p: float
    i_mot: float
    J_arm: float = 0.0
    friction_Nm: float = 0.0
    friction_eps_rad_s: float = 1e-2
    backlash_rad: float = 0.0

    @property
    def linear(self) -> bool:
        return self.friction_Nm == 0.0 and self.backlash_rad == 0.0

    def parameters(self) -> dict[str, float]:
        """The seven Table I parameters (the names of the paper)."""
        return {k: getattr(self, k) for k in TABLE_I["epas"]}

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """A (4, 4) and B (4, 3) of ẋ = A x + B [M_mot, M_arm, M_d] (linear part)."""
        js, jp, c, k = self.J_s + self.J_arm, self.J_p, self.c_tb, self.k_tb
        A = np.array([
            [0.0, 1.0, 0.0, 0.0],
            [-c / js, -(self.b_s + k) / js, c / js, k / js],
            [0.0, 0.0, 0.0, 1.0],
            [c / jp, k / jp, -c / jp, -(self.b_p + k) / jp],
        ])
        B = np.array([[0.0, 0.0, 0.0], [0.0, 1.0 / js, 0.0], [0.0, 0.0, 0.0],
                      [self.i_mot / jp, 0.0, -1.0 / jp]])
        return A, B

    def torsion_torque(self, x: np.ndarray) -> np.ndarray:
        """M_tb of states ``x`` (..., 4), the backlash's dead zone included."""
        x = np.asarray(x, dtype=float)
        d = x[..., 0] - x[..., 2]
        if self.backlash_rad > 0.0:
            d = np.sign(d) * np.maximum(np.abs(d) - 0.5 * self.backlash_rad, 0.0)
        return self.c_tb * d + self.k_tb * (x[..., 1] - x[..., 3])

    def derivative(self, x, u: float, m_arm: float = 0.0, m_d: float = 0.0):
        """ẋ of eq. (1)–(2) with friction and backlash, on plain floats (the RK4 stages)."""
        ts, ws, tp, wp = x
        d = ts - tp
        if self.backlash_rad > 0.0:
            half = 0.5 * self.backlash_rad
            d = d - half if d > half else (d + half if d < -half else 0.0)
        mtb = self.c_tb * d + self.k_tb * (ws - wp)
        fric = self.friction_Nm * math.tanh(wp / self.friction_eps_rad_s) \
            if self.friction_Nm else 0.0
        return (ws, (-self.b_s * ws - mtb + m_arm) / (self.J_s + self.J_arm), wp,
                (-self.b_p * wp - m_d + mtb + self.i_mot * u - fric) / self.J_p)


def draw_plant(system: str, rng: np.random.Generator, spread: float = 0.25, **options) -> Plant:
    """Table I with each parameter but i_mot scaled by a factor uniform in [1 − s, 1 + s].

    Examples
    --------
    >>> p = draw_plant("ffb", np.random.default_rng(0))
    >>> p.i_mot, 0.75 * 143.24 <= p.c_tb <= 1.25 * 143.24
    (3.0, True)
    """
    base = TABLE_I[system]
    values = {k: (v if k == "i_mot" else v * rng.uniform(1.0 - spread, 1.0 + spread))
              for k, v in base.items()}
    return Plant(**values, **options)


def rk4_matrices(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of ẋ = A x + B u with u held: x⁺ = P x + Q u.

    For a linear system with a held input the four stages of RK4 sum to the Taylor series
    of the exact step cut after the fourth power: P = Σ_{j≤4} (hA)^j/j!,
    Q = h Σ_{j≤3} (hA)^j/(j+1)! B. Its local error is O((h|λ|)⁵).

    Examples
    --------
    >>> P, Q = rk4_matrices(np.array([[-1.0]]), np.array([[1.0]]), 0.1)
    >>> round(float(P[0, 0]), 10), round(float(Q[0, 0]), 10)   # e^-0.1 = 0.904837418...
    (0.9048375, 0.0951625)
    """
    M = h * np.asarray(A, dtype=float)
    eye = np.eye(M.shape[0])
    P, Q, term = eye.copy(), eye.copy(), eye.copy()
    for j in range(1, 5):
        term = term @ M / j
        P = P + term
        if j <= 3:
            Q = Q + term / (j + 1)
    return P, h * Q @ np.asarray(B, dtype=float)


def held_map(A: np.ndarray, B: np.ndarray, dt: float, substeps: int = 10
             ) -> tuple[np.ndarray, np.ndarray]:
    """``substeps`` RK4 steps over one held sample of length ``dt``: x[k+1] = Φ x[k] + Γ u[k]."""
    P, Q = rk4_matrices(A, B, dt / substeps)
    Phi, Gam = np.eye(P.shape[0]), np.zeros_like(Q)
    for _ in range(substeps):
        Phi, Gam = P @ Phi, P @ Gam + Q
    return Phi, Gam


def _rk4_advance(plant: Plant, x: tuple, u: float, dt: float, substeps: int, m_d: float = 0.0):
    """The state after one held sample, by ``substeps`` genuine RK4 steps on ``derivative``."""
    h = dt / substeps
    f = plant.derivative
    for _ in range(substeps):
        k1 = f(x, u, 0.0, m_d)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1, strict=True)), u, 0.0, m_d)
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2, strict=True)), u, 0.0, m_d)
        k4 = f(tuple(a + h * b for a, b in zip(x, k3, strict=True)), u, 0.0, m_d)
        x = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True))
    return x


def _check_step(plant: Plant, dt: float, substeps: int) -> None:
    h = dt / substeps
    if plant.friction_Nm and h * plant.friction_Nm / (plant.friction_eps_rad_s * plant.J_p) > 2.5:
        raise ValueError(
            f"friction: the tanh smoothing makes the pinion stiff (F_c/(ε J_p) = "
            f"{plant.friction_Nm / (plant.friction_eps_rad_s * plant.J_p):.3g} 1/s); RK4 at "
            f"h = {h:g} s needs it below {2.5 / h:.3g}: raise friction_eps_rad_s or substeps")


def simulate_open_loop(plant: Plant, u: np.ndarray, fs: float = 1000.0, substeps: int = 10,
                       *, force_rk4: bool = False) -> np.ndarray:
    """States (n, 4) at the log instants for the motor torque ``u`` held over each sample.

    The linear plant steps with :func:`held_map` (the RK4 polynomial, exactly what the
    stages compute); with friction or backlash (or ``force_rk4``) the RK4 stages run on
    :meth:`Plant.derivative` (about 10 s per 120 s at 1 kHz). The plant starts at rest.

    Examples
    --------
    >>> p = Plant(**TABLE_I["epas"])
    >>> x = simulate_open_loop(p, np.full(3000, 0.01))
    >>> round(float(x[-1, 3]), 3)   # towards i_mot·M/(b_s + b_p) = 0.5718 rad/s
    0.57
    """
    u = np.asarray(u, dtype=float)
    n, dt = len(u), 1.0 / fs
    out = np.zeros((n, 4))
    if plant.linear and not force_rk4:
        A, B = plant.matrices()
        Phi, Gam = held_map(A, B[:, :1], dt, substeps)
        x = np.zeros(4)
        g = Gam[:, 0]
        for k in range(n - 1):
            x = Phi @ x + g * u[k]
            out[k + 1] = x
        return out
    _check_step(plant, dt, substeps)
    x = (0.0, 0.0, 0.0, 0.0)
    for k in range(n - 1):
        x = _rk4_advance(plant, x, float(u[k]), dt, substeps)
        out[k + 1] = x
    return out


# -- the classical position controller (eq. 3) ------------------------------------------------

def classical_matrices(gains: Mapping[str, float], fs: float = 1000.0,
                       omega_filter_hz: float = OMEGA_FILTER_HZ,
                       T: float = REFERENCE_FILTER_T) -> tuple[np.ndarray, ...]:
    """The classical law of eq. (3) as the rig runs it: Euler at 1/fs, (Ac, Bc, Cc, Dc).

    State ξ = [∫e, ω̂p, r1, r2]; inputs v = [θp,ref, θp, ωp] (measured):

    * ω̂p, a first-order low-pass of ωp at ``omega_filter_hz``; its derivative
      ω_f (ωp − ω̂p) stands for ω̇p;
    * r1, r2: the reference through 1/(1 + T s) twice; ṙ̂ = (θp,ref − r1)/T is
      W_f θp,ref and r̈̂ = (ṙ̂ − r2)/T is W_f² θp,ref, W_f = s/(1 + T s);
    * M_mot = β0 ∫e + β1 (θp,ref − θp) + β2 (ṙ̂ − ω̂p) + β3 (r̈̂ − ω_f (ωp − ω̂p)).

    Examples
    --------
    >>> Ac, Bc, Cc, Dc = classical_matrices(TABLE_II["ffb"])
    >>> Ac.shape, Dc.round(3).tolist()   # β1 + β2/T + β3/T², −β1, −β3 ω_f
    ((4, 4), [[38.775, -5.0, -0.033]])
    """
    b0, b1, b2, b3 = (float(gains[k]) for k in ("beta0", "beta1", "beta2", "beta3"))
    h, wf = 1.0 / fs, 2.0 * math.pi * omega_filter_hz
    # continuous: ξ̇ = A ξ + B v, u = C ξ + D v
    A = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, -wf, 0.0, 0.0],
                  [0.0, 0.0, -1.0 / T, 0.0], [0.0, 0.0, -1.0 / T**2, -1.0 / T]])
    B = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, wf], [1.0 / T, 0.0, 0.0],
                  [1.0 / T**2, 0.0, 0.0]])
    C = np.array([[b0, -b2 + b3 * wf, -b2 / T - b3 / T**2, -b3 / T]])
    D = np.array([[b1 + b2 / T + b3 / T**2, -b1, -b3 * wf]])
    return np.eye(4) + h * A, h * B, C, D


def closed_loop_radius(plant: Plant, gains: Mapping[str, float], fs: float = 1000.0,
                       substeps: int = 10) -> float:
    """Spectral radius of the sampled loop: RK4 plant over 1/fs, Euler controller, ZOH.

    Examples
    --------
    >>> closed_loop_radius(Plant(**TABLE_I["ffb"]), TABLE_II["ffb"]) < 1.0
    True
    """
    A, B = plant.matrices()
    Phi, Gam = held_map(A, B[:, :1], 1.0 / fs, substeps)
    Ac, Bc, Cc, Dc = classical_matrices(gains, fs)
    meas = np.zeros((3, 4))          # v = [θp,ref, θp, ωp] from x with θp,ref = 0
    meas[1, 2] = meas[2, 3] = 1.0
    K = np.hstack([Dc @ meas, Cc])   # u = K [x; ξ]
    top = np.hstack([Phi, np.zeros((4, 4))]) + Gam @ K
    bottom = np.hstack([Bc @ meas, Ac])
    return float(np.max(np.abs(np.linalg.eigvals(np.vstack([top, bottom])))))


def classical_step(xi: list[float], v: tuple[float, float, float], gains, fs: float,
                   omega_filter_hz: float = OMEGA_FILTER_HZ, T: float = REFERENCE_FILTER_T
                   ) -> float:
    """One sample of the controller on plain floats: returns M_mot[k], updates ``xi`` (Euler).

    The same law as :func:`classical_matrices` (the test checks one against the other).
    """
    r, tp, wp = v
    h, wf = 1.0 / fs, 2.0 * math.pi * omega_filter_hz
    e = r - tp
    rd = (r - xi[2]) / T
    rdd = (rd - xi[3]) / T
    wdot = wf * (wp - xi[1])
    u = gains["beta0"] * xi[0] + gains["beta1"] * e + gains["beta2"] * (rd - xi[1]) \
        + gains["beta3"] * (rdd - wdot)
    xi[0] += h * e
    xi[1] += h * wdot
    xi[2] += h * rd
    xi[3] += h * rdd
    return u


def simulate_closed_loop(plant: Plant, theta_ref: np.ndarray, gains: Mapping[str, float],
                         noise: Mapping[str, np.ndarray], fs: float = 1000.0,
                         substeps: int = 10, quantize: bool = False) -> dict[str, np.ndarray]:
    """Position control of ``plant``: the logged (measured) signals and the command.

    ``noise`` holds the sensor noise sequences of θp, ωp, M_tb (arrays of the record's
    length); the controller sees the noisy (and quantized) measurements, as on the rig.
    """
    r = np.asarray(theta_ref, dtype=float)
    n, dt = len(r), 1.0 / fs
    if plant.linear:
        A, B = plant.matrices()
        Phi, Gam = held_map(A, B[:, :1], dt, substeps)
        Phi_l, gam_l = Phi.tolist(), Gam[:, 0].tolist()
    else:
        _check_step(plant, dt, substeps)
    q = QUANT_STEP if quantize else {}
    th = np.empty(n)
    om = np.empty(n)
    mt = np.empty(n)
    u = np.empty(n)
    x, xi = (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0, 0.0]
    gains = {k: float(gains[k]) for k in ("beta0", "beta1", "beta2", "beta3")}
    nth, nom, nmt = (np.asarray(noise[k], dtype=float) for k in ("theta_p", "omega_p", "M_tb"))
    for k in range(n):
        th[k] = _q(x[2] + nth[k], q.get("theta_p"))
        om[k] = _q(x[3] + nom[k], q.get("omega_p"))
        mt[k] = _q(float(plant.torsion_torque(np.array(x))) + nmt[k], q.get("M_tb"))
        u[k] = _q(classical_step(xi, (r[k], th[k], om[k]), gains, fs), q.get("M_mot"))
        if plant.linear:
            x = tuple(sum(a * b for a, b in zip(row, x, strict=True)) + g * u[k]
                      for row, g in zip(Phi_l, gam_l, strict=True))
        else:
            x = _rk4_advance(plant, x, u[k], dt, substeps)
    return {"M_mot": u, "theta_p": th, "omega_p": om, "M_tb": mt, "theta_p_ref": r}


def _q(value: float, step: float | None) -> float:
    return value if not step else step * round(value / step)


# -- excitations --------------------------------------------------------------------------------

def log_sweep(f0: float, f1: float, duration_s: float, amplitude: float, fs: float = 1000.0,
              stop_fraction: float = 1.0, taper_s: float = 1.0) -> np.ndarray:
    """Exponential sine sweep f(t) = f0 (f1/f0)^(t/T), cut at ``stop_fraction`` of its length.

    A raised-cosine ramp over the first ``taper_s``; no taper at the end (a rig that stops
    the record while the plant still moves). Cut at q, the last frequency is f0 (f1/f0)^q.

    Examples
    --------
    >>> u = log_sweep(0.1, 20.0, 120.0, 1.0, stop_fraction=0.9)
    >>> len(u), round(float(np.max(np.abs(u[-2000:]))), 2)
    (108000, 1.0)
    """
    t = np.arange(round(stop_fraction * duration_s * fs)) / fs
    L = duration_s / math.log(f1 / f0)
    u = amplitude * np.sin(2.0 * math.pi * f0 * L * np.expm1(t / L))
    if taper_s > 0:
        ramp = t < taper_s
        u[ramp] *= 0.5 * (1.0 - np.cos(math.pi * t[ramp] / taper_s))
    return u


def odd_multisine(rng: np.random.Generator, rms: float, fs: float = 1000.0,
                  period_s: float = 10.0, periods: int = 8, f_max: float = 20.0) -> np.ndarray:
    """Odd random-phase multisine: lines at odd multiples of 1/period_s up to ``f_max``.

    Flat amplitude spectrum, phases uniform in [0, 2π) from ``rng``, scaled to ``rms``;
    exactly periodic (one period by an inverse FFT, repeated ``periods`` times).

    Examples
    --------
    >>> u = odd_multisine(np.random.default_rng(0), 0.5, periods=2)
    >>> len(u), round(float(np.sqrt(np.mean(u**2))), 12), bool(np.allclose(u[:10000], u[10000:]))
    (20000, 0.5, True)
    """
    N = round(period_s * fs)
    lines = np.arange(1, round(f_max * period_s) + 1, 2)
    X = np.zeros(N // 2 + 1, dtype=complex)
    X[lines] = np.exp(2j * math.pi * rng.uniform(size=lines.size))
    one = np.fft.irfft(X, N)
    one *= rms / np.sqrt(np.mean(one**2))
    return np.tile(one, periods)


def stepped_sine(amplitude: float, fs: float = 1000.0, f_lo: float = 0.3, f_hi: float = 20.0,
                 n_freq: int = 25, settle_s: float = 3.0, measure_s: float = 2.0
                 ) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Stepped sine and its schedule: 25 log-spaced frequencies, 0.3–20 Hz.

    Each step: a settling part of max(2, ⌈settle_s·f⌉) periods, then a measured part of
    max(4, ⌈measure_s·f⌉) periods; the frequency is moved to the nearest f' with an integer
    number of samples over the step's whole periods, and every step starts at phase 0
    (so the input is continuous). Schedule rows: f_hz, start and settled sample, end sample.

    Examples
    --------
    >>> u, steps = stepped_sine(1.0)
    >>> len(steps), round(steps[0]["f_hz"], 3), round(len(u) / 1000.0, 1)
    (25, 0.3, 189.3)
    """
    parts, steps, start = [], [], 0
    for f in np.geomspace(f_lo, f_hi, n_freq):
        n_settle = max(2, math.ceil(settle_s * f))
        m = n_settle + max(4, math.ceil(measure_s * f))
        n = round(m * fs / f)
        f_step = m * fs / n
        k = np.arange(n)
        parts.append(amplitude * np.sin(2.0 * math.pi * f_step * k / fs))
        steps.append({"f_hz": f_step, "start": start,
                      "settled": start + round(n_settle * fs / f_step), "end": start + n})
        start += n
    return np.concatenate(parts), steps


def ar1_noise(rng: np.random.Generator, n: int, rms: float, rho: float = 0.95) -> np.ndarray:
    """Stationary AR(1) noise e[k] = ρ e[k−1] + √(1 − ρ²)·rms·w[k], started in its law.

    Examples
    --------
    >>> e = ar1_noise(np.random.default_rng(0), 200_000, 2.0)
    >>> round(float(np.std(e)), 1)
    2.0
    """
    w = rng.standard_normal(n) * rms
    w[1:] *= math.sqrt(1.0 - rho**2)
    return lfilter([1.0], [1.0, -rho], w)


def _noise(rng: np.random.Generator, n: int, scale: float, kind: str) -> dict[str, np.ndarray]:
    out = {}
    for name, rms in NOISE_RMS.items():
        if scale == 0.0:
            out[name] = np.zeros(n)
        elif kind == "ar1":
            out[name] = ar1_noise(rng, n, rms * scale)
        else:
            out[name] = rng.standard_normal(n) * (rms * scale)
    return out


# -- one log ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ForeignLog:
    """One simulated log: SI signals on the log grid, the true plant and how it was made.

    ``signals``: canonical names (M_mot, theta_p, omega_p, M_tb and, closed loop,
    theta_p_ref) in rad, rad/s, N·m; ``gains``: the controller in the loop (closed loop);
    ``redraws``: plants drawn and refused because the loop was not stable.
    """

    kind: str
    system: str
    experiment: str
    fs: float
    time_s: np.ndarray
    signals: Mapping[str, np.ndarray]
    truth: Plant
    seed: int
    noise_scale: float
    noise: str
    quantize: bool
    gains: Mapping[str, float] | None = None
    redraws: int = 0
    excitation: Mapping[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-safe: how the log was made and the true parameters."""
        return {"kind": self.kind, "system": self.system, "experiment": self.experiment,
                "fs_hz": self.fs, "n": len(self.time_s), "seed": self.seed,
                "noise_scale": self.noise_scale, "noise": self.noise,
                "quantize": self.quantize, "redraws": self.redraws,
                "truth": asdict(self.truth), "gains": dict(self.gains or {}),
                "excitation": dict(self.excitation)}


def _excitation(kind: str, rng: np.random.Generator, fs: float, periods: int,
                duration_s: float) -> tuple[np.ndarray, dict[str, Any]]:
    a = EPAS_AMPLITUDE_NM
    if kind in ("sweep_stopped", "sweep_ar1_quant"):
        q = float(rng.uniform(0.90, 0.95))
        return log_sweep(0.1, 20.0, duration_s, a, fs, stop_fraction=q), {
            "type": "log_sweep", "f_hz": [0.1, 20.0], "duration_s": duration_s,
            "stop_fraction": q, "f_stop_hz": 0.1 * 200.0**q, "amplitude_Nm": a}
    if kind == "multisine":
        rms = a / math.sqrt(2.0)   # the sweep's rms
        return odd_multisine(rng, rms, fs, periods=periods), {
            "type": "odd_multisine", "period_s": 10.0, "periods": periods, "f_max_hz": 20.0,
            "rms_Nm": rms}
    if kind == "stepped":
        u, steps = stepped_sine(a, fs)
        return u, {"type": "stepped_sine", "amplitude_Nm": a, "steps": steps}
    return log_sweep(0.1, 15.0, duration_s, FFB_REFERENCE_RAD, fs), {
        "type": "log_sweep_reference", "f_hz": [0.1, 15.0], "duration_s": duration_s,
        "amplitude_rad": FFB_REFERENCE_RAD}


def _stable_plant(rng: np.random.Generator, fs: float, substeps: int, **options
                  ) -> tuple[Plant, int]:
    for redraws in range(1000):
        plant = draw_plant("ffb", rng, **options)
        if closed_loop_radius(plant, TABLE_II["ffb"], fs, substeps) < 1.0 - 1e-9:
            return plant, redraws
    raise RuntimeError("no FFb plant within ±25 % of Table I keeps the Table II loop stable")


def simulate(kind: str, seed: int, noise_scale: float = 1.0, *, noise: str | None = None,
             quantize: bool | None = None, fs: float = 1000.0, substeps: int = 10,
             periods: int = 8, duration_s: float = 120.0, friction_Nm: float = 0.0,
             backlash_rad: float = 0.0) -> ForeignLog:
    """One seeded log of ``kind`` (:data:`KINDS`): plant drawn ±25 % around Table I.

    ``noise`` ("white", "ar1") and ``quantize`` override the kind's; ``periods`` is the
    multisine's number of periods, ``duration_s`` the sweeps' length (before a stop).
    One generator from ``seed`` draws, in order, the plant (FFb: again until the loop is
    stable), the excitation, the noise.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {tuple(KINDS)}, got {kind!r}")
    system, experiment, noise_kind, quant = KINDS[kind]
    noise_kind = noise or noise_kind
    quant = quant if quantize is None else quantize
    rng = np.random.default_rng(seed)
    opts = {"friction_Nm": friction_Nm, "backlash_rad": backlash_rad}
    redraws = 0
    if experiment == "closed_loop":
        plant, redraws = _stable_plant(rng, fs, substeps, **opts)
    else:
        plant = draw_plant(system, rng, **opts)
    u, info = _excitation(kind, rng, fs, periods, duration_s)
    n = len(u)
    e = _noise(rng, n, noise_scale, noise_kind)
    if experiment == "closed_loop":
        signals = simulate_closed_loop(plant, u, TABLE_II["ffb"], e, fs, substeps, quant)
    else:
        signals = _open_loop_signals(plant, u, e, fs, substeps, quant)
    return ForeignLog(kind=kind, system=system, experiment=experiment, fs=fs,
                      time_s=np.arange(n) / fs, signals=MappingProxyType(signals), truth=plant,
                      seed=seed, noise_scale=noise_scale, noise=noise_kind, quantize=quant,
                      gains=TABLE_II["ffb"] if experiment == "closed_loop" else None,
                      redraws=redraws, excitation=MappingProxyType(info))


def _open_loop_signals(plant: Plant, u: np.ndarray, e: Mapping[str, np.ndarray], fs: float,
                       substeps: int, quant: bool) -> dict[str, np.ndarray]:
    if quant:
        u = QUANT_STEP["M_mot"] * np.round(u / QUANT_STEP["M_mot"])
    x = simulate_open_loop(plant, u, fs, substeps)
    out = {"M_mot": u, "theta_p": x[:, 2] + e["theta_p"], "omega_p": x[:, 3] + e["omega_p"],
           "M_tb": plant.torsion_torque(x) + e["M_tb"]}
    if quant:
        for name in ("theta_p", "omega_p", "M_tb"):
            out[name] = QUANT_STEP[name] * np.round(out[name] / QUANT_STEP[name])
    return out


# -- the files a user would have --------------------------------------------------------------

@dataclass(frozen=True)
class LogFiles:
    """The CSV, its signal map (TOML) and, closed loop, the gains file (TOML)."""

    csv: Path
    signals: Path
    gains: Path | None


def write_log(log: ForeignLog, directory: str | Path, stem: str = "rig") -> LogFiles:
    """Write ``log`` as the user's CSV (their column names and units) with the signal map.

    Columns: ``time_s``, ``MotTrq_Nm``, ``PinionAngle_deg``, ``pinion_speed[deg/s]``,
    ``tbar_torque`` (N·m) and, closed loop, ``PinionAngleRef_deg``; 12 significant digits.
    The map converts degrees through ``scale`` (``docs/signal-maps.md``); the gains file is
    the ``--gains`` spec of ``sysid fit`` (type ``classical``, the filters of the rig).

    Examples
    --------
    >>> import tempfile
    >>> log = simulate("multisine", seed=1, noise_scale=0.0, periods=1)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     files = write_log(log, d)
    ...     print(files.signals.read_text().splitlines()[1])
    M_mot = "MotTrq_Nm"
    """
    import pandas as pd

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cols = {"time_s": log.time_s}
    lines = ['time = "time_s"']
    for name, (column, factor) in CSV_COLUMNS.items():
        if name not in log.signals:
            continue
        cols[column] = np.asarray(log.signals[name]) * factor
        lines.append(f'{name} = "{column}"' if factor == 1.0 else
                     f'{name} = {{ source = "{column}", scale = {1.0 / factor!r} }}')
    csv = directory / f"{stem}.csv"
    pd.DataFrame(cols).to_csv(csv, index=False, float_format="%.12g")
    signals = directory / f"{stem}_signals.toml"
    signals.write_text("\n".join(lines) + "\n", encoding="utf-8")
    gains = None
    if log.gains is not None:
        gains = directory / f"{stem}_gains.toml"
        body = ['type = "classical"', *(f"{k} = {float(v)!r}" for k, v in log.gains.items()),
                f"omega_filter_hz = {OMEGA_FILTER_HZ!r}", 'reference_derivatives = "filtered"',
                f"reference_filter_T = {REFERENCE_FILTER_T!r}"]
        gains.write_text("\n".join(body) + "\n", encoding="utf-8")
    return LogFiles(csv=csv, signals=signals, gains=gains)

