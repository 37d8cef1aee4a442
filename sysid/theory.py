"""Analytic results of the paper's section II-C and III-A, as functions.

Each is checked against the exact numerics of :mod:`sysid.system.loops` in the tests.
Gains use the paper's symbols (Table II); ``J_arm`` adds to J_s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sysid.errors import ParameterError
from sysid.system.parameters import SteeringParameters


def _s(freq_hz) -> np.ndarray:
    return 2j * np.pi * np.asarray(freq_hz, dtype=float)


def classical_beta0_bound(
    params: SteeringParameters, gains: Mapping[str, float], J_arm: float = 0.0
) -> float:
    """Upper bound on β0 of the classical controller, eq. (4).

    β0 < (b_s + b_p + β2 i_mot)/(J_s + J_arm + J_p + β3 i_mot) · β1

    It is the Routh–Hurwitz condition of the rigidly coupled (c_tb → ∞) loop:
    (J + β3 i) s³ + (b + β2 i) s² + β1 i s + β0 i.

    Examples
    --------
    >>> from sysid.system.presets import FFB, FFB_GAINS
    >>> round(classical_beta0_bound(FFB, FFB_GAINS), 3)
    159.968
    """
    p, i = params, params.i_mot
    return (p.b_s + p.b_p + gains["beta2"] * i) / (
        p.J_s + J_arm + p.J_p + gains["beta3"] * i
    ) * gains["beta1"]


def classical_arm_inertia_limit(params: SteeringParameters, gains: Mapping[str, float]) -> float:
    """The J_arm at which eq. (4) is met with equality (the classical loop's stability limit)."""
    p, i = params, params.i_mot
    return (p.b_s + p.b_p + gains["beta2"] * i) * gains["beta1"] / gains["beta0"] - (
        p.J_s + p.J_p + gains["beta3"] * i
    )


@dataclass(frozen=True)
class StaticFeedbackBounds:
    """The two stability conditions of eq. (6)."""

    beta0_max: float
    alpha1p_min: float


def static_feedback_bounds(
    params: SteeringParameters, gains: Mapping[str, float], J_arm: float = 0.0
) -> StaticFeedbackBounds:
    """Stability bounds with static torque feedback α1', eq. (6).

    β0 < (b_s + (b_p + β2 i)/(1 + α1' i)) / (J_s + J_arm + (J_p + β3 i)/(1 + α1' i)) · β1
    α1' > −(1/i) [1 + b_s/(b_p + β2 i) · ((J_p + β3 i)/(J_s + J_arm))²]
    """
    p, i = params, params.i_mot
    a = 1.0 + gains["alpha1p"] * i
    b2, b3 = gains["beta2"], gains["beta3"]
    beta0_max = (p.b_s + (p.b_p + b2 * i) / a) / (p.J_s + J_arm + (p.J_p + b3 * i) / a) * gains[
        "beta1"
    ]
    alpha1p_min = -(1.0 / i) * (
        1.0 + p.b_s / (p.b_p + b2 * i) * ((p.J_p + b3 * i) / (p.J_s + J_arm)) ** 2
    )
    return StaticFeedbackBounds(beta0_max, alpha1p_min)


def delta_fixed_wheel(params: SteeringParameters, alpha1p: float, freq_hz) -> np.ndarray:
    """Torque-feedback loop Δ(jω) with a fixed steering wheel and k_tb = 0, eq. (7).

    Δ(s) = (J_p s² + b_p s + c_tb) / (J_p s² + b_p s + c_tb (1 + α1' i_mot))
    """
    return delta_fixed_wheel_dynamic(params, (alpha1p, 0.0, 0.0), freq_hz)


def delta_fixed_wheel_dynamic(
    params: SteeringParameters, alphas: tuple[float, float, float], freq_hz
) -> np.ndarray:
    """Δ(jω) for K_M(s) = α3' s² + α2' s + α1' (fixed wheel, k_tb = 0), Proposition 3.3.

    ``alphas`` = (α1', α2', α3').
    """
    p, s = params, _s(freq_hz)
    a1, a2, a3 = alphas
    K_M = a3 * s**2 + a2 * s + a1
    num = p.J_p * s**2 + p.b_p * s + p.c_tb
    return num / (num + K_M * p.c_tb * p.i_mot)


def delta_free_wheel(
    params: SteeringParameters, alpha1p: float, freq_hz, J_arm: float = 0.0
) -> np.ndarray:
    """Δ(jω) with a free steering wheel and k_tb = 0, Appendix B (eq. 20).

    Δ = (b3 s³ + b2 s² + b1 s + b0)/(a3 s³ + a2 s² + a1 s + a0) with
    a3 = b3 = J_s J_p, a2 = b2 = J_s b_p + J_p b_s,
    a1 = (J_s (1 + α1' i) + J_p) c_tb + b_s b_p, b1 = (J_s + J_p) c_tb + b_s b_p,
    a0 = c_tb (b_s (1 + α1' i) + b_p), b0 = c_tb (b_s + b_p).
    """
    p, s = params, _s(freq_hz)
    J_s = p.J_s + J_arm
    k = 1.0 + alpha1p * p.i_mot
    a3 = b3 = J_s * p.J_p
    a2 = b2 = J_s * p.b_p + p.J_p * p.b_s
    a1 = (J_s * k + p.J_p) * p.c_tb + p.b_s * p.b_p
    b1 = (J_s + p.J_p) * p.c_tb + p.b_s * p.b_p
    a0 = p.c_tb * (p.b_s * k + p.b_p)
    b0 = p.c_tb * (p.b_s + p.b_p)
    return (((b3 * s + b2) * s + b1) * s + b0) / (((a3 * s + a2) * s + a1) * s + a0)


def delta_limits(params: SteeringParameters, alpha1p: float) -> tuple[float, float]:
    """(Δ0, Δ∞) of eq. (8): Δ0 = 1/(1 + α1' i_mot), Δ∞ = 1."""
    return 1.0 / (1.0 + alpha1p * params.i_mot), 1.0


def delta_high_frequency_limit(params: SteeringParameters, alpha3p: float) -> float:
    """lim Δ(jω), ω → ∞, for a second-order torque feedback, eq. (11): J_p/(J_p + c_tb α3' i)."""
    return params.J_p / (params.J_p + params.c_tb * alpha3p * params.i_mot)


def first_order_tracking_with_torque_feedback(
    params: SteeringParameters, alpha1p: float, T0: float, freq_hz
) -> np.ndarray:
    """G_c1(jω) of Proposition 3.2: nominal G_c0 = 1/(1 + T0 s), with Δ of eq. (7).

    G_c1 = (J_p s² + b_p s + c_tb) /
           (J_p T0 s³ + (J_p + b_p T0) s² + (b_p + c_tb T0 (1 + α1' i)) s + c_tb)
    """
    p, s = params, _s(freq_hz)
    num = p.J_p * s**2 + p.b_p * s + p.c_tb
    den = (p.J_p * T0 * s**3 + (p.J_p + p.b_p * T0) * s**2
           + (p.b_p + p.c_tb * T0 * (1 + alpha1p * p.i_mot)) * s + p.c_tb)
    return num / den


@dataclass(frozen=True)
class OvershootBand:
    """Proposition 3.2: |G_c1| > 1 for ω in (omega_low, omega_high), peak ≈ ``peak``."""

    omega_low_rad_s: float
    omega_high_rad_s: float
    peak: float


def overshoot_band(params: SteeringParameters, alpha1p: float, T0: float) -> OvershootBand:
    """The overshoot interval eq. (9) and the approximate peak eq. (10) (assumes J_p ≫ b_p T0).

    Raises
    ------
    ParameterError
        If 1 + α1' i_mot ≤ 0 (outside Proposition 3.1's range).
    """
    p = params
    k = 1.0 + alpha1p * p.i_mot
    if k <= 0:
        raise ParameterError(f"alpha1p: expected 1 + alpha1p*i_mot > 0, got {k}")
    lo2 = p.c_tb * k / p.J_p
    hi = math.sqrt((p.c_tb * k + 2.0 * p.b_p / T0) / p.J_p)
    peak = math.sqrt(
        1.0 + p.b_p**2 * (lo2 + p.b_p / (p.J_p * T0))
        / (p.c_tb * alpha1p * p.i_mot + p.b_p / T0) ** 2
    )
    return OvershootBand(math.sqrt(lo2), hi, peak)


def reference_inertia_bound(params: SteeringParameters, delta: float, J_arm: float = 0.0) -> float:
    """Lower bound on the haptic reference inertia, eq. (15): J_ref > (J_s + J_arm)·δ.

    ``delta`` = ‖G_ci‖∞, the peak of the inner tracking loop.
    """
    if not delta > 0:
        raise ParameterError(f"delta: expected ||G_c||_inf > 0, got {delta}")
    return (params.J_s + J_arm) * delta


def outer_loop_gain(
    params: SteeringParameters, tracking: np.ndarray, J_ref: float, freq_hz, J_arm: float = 0.0
) -> np.ndarray:
    """L_h(jω) of eq. (13) from the inner tracking response G_c(jω) (same grid)."""
    p, s = params, _s(freq_hz)
    Zs = (p.J_s + J_arm) * s**2 + p.b_s * s
    return tracking * Zs * p.c_tb / (Zs + p.c_tb) / (J_ref * s**2)
