"""Analytic results of section III-A against the exact closed-loop numerics."""

import numpy as np
import pytest
from scipy.optimize import brentq

from sysid import theory as th
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS

SYSTEMS = [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)]
IDS = ["epas", "ffb"]


def rigid(p):
    """The rigidly coupled limit (c_tb → ∞) in which eq. (4) and (6) are exact."""
    return p.replace(c_tb=1e6, k_tb=1e-6)


def max_pole(params, ctrl, J_arm=0.0):
    return close_loop(SteeringModel(params, J_arm=J_arm), ctrl).max_real_pole()


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=IDS)
def test_eq4_beta0_bound_exact_in_rigid_limit(params, gains):
    p = rigid(params)
    bound = th.classical_beta0_bound(p, gains)

    def margin(b0):
        return max_pole(p, ClassicalPosition.from_gains(gains, beta0=b0))

    assert margin(0.99 * bound) < 0 < margin(1.01 * bound)
    assert brentq(margin, 0.9 * bound, 1.1 * bound) == pytest.approx(bound, rel=1e-4)


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=IDS)
def test_eq4_arm_inertia_limit(params, gains):
    """Exact for a rigid torsion bar; with the real bar the loop fails a little earlier."""
    ctrl = ClassicalPosition.from_gains(gains)
    lim_rigid = th.classical_arm_inertia_limit(rigid(params), gains)
    assert brentq(lambda j: max_pole(rigid(params), ctrl, j), 0.5 * lim_rigid,
                  1.5 * lim_rigid) == pytest.approx(lim_rigid, rel=5e-4)
    lim = th.classical_arm_inertia_limit(params, gains)
    numeric = brentq(lambda j: max_pole(params, ctrl, j), 0.1 * lim, lim)
    assert 0.5 * lim < numeric < lim


def test_ffb_classical_limit_near_030():
    """Findings note: the ideal classical FFb loop fails at J_arm ≈ 0.30 kgm² (eq. 4)."""
    assert th.classical_arm_inertia_limit(FFB, FFB_GAINS) == pytest.approx(0.303, abs=0.001)


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=IDS)
def test_eq6_bounds_exact_in_rigid_limit(params, gains):
    p = rigid(params)
    b = th.static_feedback_bounds(p, gains)

    def beta_margin(b0):
        return max_pole(p, StaticTorqueFeedback.from_gains(gains, beta0=b0))

    assert beta_margin(0.99 * b.beta0_max) < 0 < beta_margin(1.01 * b.beta0_max)

    def alpha_margin(a):
        return max_pole(p, StaticTorqueFeedback.from_gains(gains, alpha1p=a))

    assert alpha_margin(0.99 * b.alpha1p_min) < 0 < alpha_margin(1.01 * b.alpha1p_min)


def test_eq6_reduces_to_eq4_without_torque_feedback():
    g = dict(EPAS_GAINS, alpha1p=0.0)
    assert th.static_feedback_bounds(EPAS, g).beta0_max == pytest.approx(
        th.classical_beta0_bound(EPAS, g), rel=1e-14)


F = np.logspace(-2, 3, 200)


@pytest.mark.parametrize("alpha1p", [-0.0175, 0.0725, -0.3])
def test_eq7_fixed_wheel_delta_against_numerics(alpha1p):
    p = FFB.replace(k_tb=1e-12)
    (G43,) = SteeringModel(p, J_arm=1e12).frequency_response(F, ("G43",))  # wheel held
    np.testing.assert_allclose(1 / (1 - alpha1p * G43), th.delta_fixed_wheel(p, alpha1p, F),
                               rtol=1e-8)


@pytest.mark.parametrize("params", [EPAS, FFB], ids=IDS)
@pytest.mark.parametrize("J_arm", [0.0, 0.057])
def test_appendix_b_free_wheel_delta_against_numerics(params, J_arm):
    p = params.replace(k_tb=1e-12)
    (G43,) = SteeringModel(p, J_arm=J_arm).frequency_response(F, ("G43",))
    np.testing.assert_allclose(1 / (1 + 0.0175 * G43),
                               th.delta_free_wheel(p, -0.0175, F, J_arm=J_arm), rtol=1e-8)


def test_eq8_limits():
    d0, dinf = th.delta_limits(EPAS, -0.0175)
    assert d0 == pytest.approx(1 / (1 - 0.0175 * 25))
    d = th.delta_fixed_wheel(EPAS, -0.0175, [1e-6, 1e6])
    assert d[0] == pytest.approx(d0, rel=1e-7) and d[1] == pytest.approx(dinf, rel=1e-6)


def test_eq11_second_order_feedback_high_frequency_limit():
    alphas = (-0.0175, 1e-4, 2e-4)
    d = th.delta_fixed_wheel_dynamic(EPAS, alphas, [1e7])[0]
    assert d.real == pytest.approx(th.delta_high_frequency_limit(EPAS, alphas[2]), rel=1e-6)
    assert th.delta_high_frequency_limit(EPAS, 2e-4) < 1  # α3' > 0: smaller high-freq. loop gain


@pytest.mark.parametrize("params", [EPAS, FFB], ids=IDS)
def test_proposition_32_overshoot_exists_in_the_band(params):
    """|G_c1| > 1 all through (ω̲1, ω̄1) of eq. (9); the peak of eq. (10) is exceeded."""
    T0 = 1.0 / (2 * np.pi * 6.0)
    alpha1p = -0.5 / params.i_mot
    band = th.overshoot_band(params, alpha1p, T0)
    w = np.linspace(band.omega_low_rad_s, band.omega_high_rad_s, 200)[1:-1]
    g = np.abs(th.first_order_tracking_with_torque_feedback(params, alpha1p, T0, w / (2 * np.pi)))
    assert np.all(g > 1.0)
    assert band.peak > 1.0
    wd = np.logspace(0, 4, 20000)
    gmax = np.abs(th.first_order_tracking_with_torque_feedback(params, alpha1p, T0,
                                                               wd / (2 * np.pi))).max()
    assert gmax >= band.peak - 1e-9
    # G_c1 is L1/(1 + L1) with L1 = Δ/(T0 s) (fixed wheel): check the closed form
    f = wd[::100] / (2 * np.pi)
    L1 = th.delta_fixed_wheel(params, alpha1p, f) / (T0 * 2j * np.pi * f)
    np.testing.assert_allclose(th.first_order_tracking_with_torque_feedback(params, alpha1p, T0, f),
                               L1 / (1 + L1), rtol=1e-10)


def test_eq15_reference_inertia_bound_from_small_gain():
    """With b_s → 0 and c_tb → ∞, eq. (13) tends to eq. (14): ‖L_h‖∞ = δ (J_s + J_arm)/J_ref."""
    p = FFB.replace(b_s=1e-9, c_tb=1e8)
    model = SteeringModel(p, J_arm=0.057)
    ctrl = ClassicalPosition.from_gains(FFB_GAINS)
    f = np.logspace(-1, 2, 400)
    T = close_loop(model, ctrl).frequency_response(f, "theta_p", "theta_p_ref")[0, 0]
    delta = np.abs(T).max()
    J_ref = th.reference_inertia_bound(p, delta, J_arm=0.057)
    L_h = th.outer_loop_gain(p, T, J_ref, f, J_arm=0.057)
    assert np.abs(L_h).max() == pytest.approx(1.0, rel=1e-4)  # the bound is where ‖L_h‖ = 1
