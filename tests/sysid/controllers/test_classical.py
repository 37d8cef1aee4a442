"""Classical controllers: specs, responses, state-space and discrete forms, exact closed loops."""

import control
import numpy as np
import pytest

from sysid import analysis, theory
from sysid.controllers import (
    ClassicalPosition,
    StateSpaceController,
    StaticTorqueFeedback,
    TorquePI,
    from_spec,
)
from sysid.controllers.base import two_dof_response
from sysid.controllers.classical import choose_negative_alpha1p
from sysid.errors import ParameterError
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS

F = np.logspace(-2, 2, 300)
SYSTEMS = [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)]


def all_controllers(gains):
    return [
        ClassicalPosition.from_gains(gains),
        ClassicalPosition.from_gains(gains, omega_filter_hz=15.0),
        ClassicalPosition.from_gains(gains, omega_filter_hz=15.0, reference_derivatives="filtered"),
        StaticTorqueFeedback.from_gains(gains),
        TorquePI.from_gains(gains),
    ]


@pytest.mark.parametrize("ctrl", all_controllers(FFB_GAINS), ids=lambda c: c.label)
def test_spec_round_trip_is_json_safe(ctrl):
    import json

    spec = json.loads(json.dumps(ctrl.to_spec()))
    assert from_spec(spec) == ctrl


def test_spec_errors():
    with pytest.raises(ParameterError, match="unknown type"):
        from_spec({"type": "lqr"})
    with pytest.raises(ParameterError, match="unknown keys"):
        from_spec({"type": "classical", "beta0": 1, "beta1": 1, "beta2": 1, "beta3": 0, "x": 1})
    with pytest.raises(ParameterError, match="beta1"):
        ClassicalPosition(beta0=1.0, beta1=float("nan"), beta2=0.1, beta3=0.0)
    with pytest.raises(ParameterError, match="reference_derivatives"):
        ClassicalPosition.from_gains(EPAS_GAINS, reference_derivatives="magic")


def test_ideal_pid_reference_response_is_K_theta():
    c = ClassicalPosition.from_gains(EPAS_GAINS)
    np.testing.assert_allclose(c.reference_response(F), c.K_theta(F), rtol=1e-13)
    C_r, C_y = two_dof_response(c, F)
    s = 2j * np.pi * F
    np.testing.assert_allclose(C_y[0], c.beta1 + c.beta0 / s, rtol=1e-13)
    np.testing.assert_allclose(C_y[1], c.beta2 + c.beta3 * s, rtol=1e-13)
    np.testing.assert_allclose(C_y[2], 0.0, atol=0)


def test_filtered_controller_by_hand_and_low_frequency_limit():
    c = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    C_r, C_y = two_dof_response(c, F)
    s = 2j * np.pi * F
    lp = 1.0 / (1.0 + s / (2 * np.pi * 15.0))
    np.testing.assert_allclose(C_y[1], (c.beta2 + c.beta3 * s) * lp, rtol=1e-12)
    np.testing.assert_allclose(C_r, c.K_theta(F), rtol=1e-12)  # reference derivatives exact


def test_statespace_matches_realization_and_python_control():
    c = ClassicalPosition.from_gains(
        FFB_GAINS, omega_filter_hz=15.0, reference_derivatives="filtered"
    )
    sys = c.state_space()
    assert sys.input_labels == ["theta_p_ref", "theta_p", "omega_p", "M_tb"]
    ref = control.frequency_response(sys, 2 * np.pi * F).complex[0]
    np.testing.assert_allclose(c.realization().response(F), ref, rtol=1e-10)
    with pytest.raises(ParameterError, match="omega_filter_hz=15.0"):
        ClassicalPosition.from_gains(FFB_GAINS).state_space()


def test_euler_discretization_by_hand():
    c = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    d = c.discrete(1e-3, derivative_inputs=True)
    sc = c.state_space(derivative_inputs=True)
    np.testing.assert_allclose(d.A, np.eye(sc.nstates) + 1e-3 * sc.A, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.B, 1e-3 * sc.B, rtol=0, atol=1e-15)
    assert d.dt == 1e-3
    # the discrete pair converges to the continuous one well below Nyquist
    f = np.array([0.05, 0.5])
    for a, b in zip(two_dof_response(c, f, dt=1e-3), two_dof_response(c, f), strict=True):
        np.testing.assert_allclose(a, b, rtol=5e-3)


@pytest.mark.parametrize("gains", [EPAS_GAINS, FFB_GAINS], ids=["epas", "ffb"])
def test_sampled_pair_is_python_controls_response_of_the_discrete_controller(gains):
    """two_dof_response(dt=h) builds the Euler matrices itself; python-control's frequency
    response of Controller.discrete(h) is the second implementation (z = e^{jωh}, the
    reference derivatives as inputs jω·r and (jω)²·r where the controller takes them)."""
    f = np.array([0.1, 1.0, 7.0, 30.0, 200.0])
    s = 2j * np.pi * f
    for c in [*all_controllers(gains), TorquePI(alpha0=-6, alpha1=-0.35)]:
        derivative_inputs = not c.realization().is_proper
        if np.any(c.realization().D1[0, 1:]):  # differentiates a measurement: no sampled form
            with pytest.raises(ParameterError, match="no state-space form"):
                two_dof_response(c, f, dt=1e-3)
            continue
        d = c.discrete(1e-3, derivative_inputs=derivative_inputs)
        H = d(np.exp(s * 1e-3))[0]                               # (n_inputs, n_freq)
        want_r = H[0] + s * H[1] + s**2 * H[2] if derivative_inputs else H[0]
        want_y = -H[3:] if derivative_inputs else -H[1:]
        C_r, C_y = two_dof_response(c, f, dt=1e-3)
        np.testing.assert_allclose(C_r, want_r, rtol=1e-10, atol=1e-12 * np.max(np.abs(want_r)))
        np.testing.assert_allclose(C_y, want_y, rtol=1e-10, atol=1e-12 * np.max(np.abs(want_y)))
    with pytest.raises(ParameterError, match="positive sample time"):
        two_dof_response(TorquePI(alpha0=-6, alpha1=-0.35), f, dt=0.0)


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=["epas", "ffb"])
@pytest.mark.parametrize("J_arm", [0.0, 0.057])
def test_exact_closed_loop_equals_loop_gain_formula(params, gains, J_arm):
    """θp/θp,ref = L/(1 + L) with L = K_θ G23 Δ and Δ = 1/(1 − α1' G43) (section III-A)."""
    model = SteeringModel(params, J_arm=J_arm)
    G23, G43 = model.frequency_response(F, ("G23", "G43"))
    for ctrl in (ClassicalPosition.from_gains(gains), StaticTorqueFeedback.from_gains(gains)):
        L = ctrl.K_theta(F) * G23 / (1.0 - ctrl.alpha1p_value * G43)
        T = close_loop(model, ctrl).frequency_response(F, "theta_p", "theta_p_ref")[0, 0]
        np.testing.assert_allclose(T, L / (1 + L), rtol=1e-9)


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=["epas", "ffb"])
def test_torque_pi_closed_loop_formula(params, gains):
    model = SteeringModel(params)
    (G43,) = model.frequency_response(F, ("G43",))
    ctrl = TorquePI.from_gains(gains)
    s = 2j * np.pi * F
    K = ctrl.alpha1 + ctrl.alpha0 / s
    cl = close_loop(model, ctrl)
    T = cl.frequency_response(F, "M_tb", "M_tb_ref")[0, 0]
    np.testing.assert_allclose(T, G43 * K / (1 + G43 * K), rtol=1e-9)


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=["epas", "ffb"])
def test_torque_loop_rigid_body_pole_removed_structurally(params, gains):
    """The free rotation is a pole exactly at 0 of the full loop; it is taken out, not ignored."""
    ctrl = TorquePI.from_gains(gains)
    cl = close_loop(SteeringModel(params), ctrl)
    assert cl.rigid_body_mode and "theta_p" not in cl.outputs
    assert cl.A.shape == (4, 4)
    full = control.feedback(
        SteeringModel(params).state_space()[3, 2],
        control.ss([[0.0]], [[1.0]], [[ctrl.alpha0]], [[ctrl.alpha1]]),
        sign=-1,
    )
    # python-control's full loop: the same poles plus one at the origin
    p_full = np.sort_complex(np.linalg.eigvals(full.A))
    p_ours = np.sort_complex(np.append(cl.poles(), 0.0))
    np.testing.assert_allclose(p_full, p_ours, atol=1e-8)
    assert cl.is_stable()
    # with a rack stiffness there is no rigid-body mode
    assert not close_loop(SteeringModel(params, c_p=50.0), ctrl).rigid_body_mode


@pytest.mark.parametrize("params,gains", SYSTEMS, ids=["epas", "ffb"])
def test_filtered_closed_loop_matches_python_control_interconnection(params, gains):
    ctrl = ClassicalPosition.from_gains(
        gains, omega_filter_hz=15.0, reference_derivatives="filtered"
    )
    model = SteeringModel(params, J_arm=0.03)
    plant = model.state_space()
    K = ctrl.state_space()
    sys = control.interconnect(
        [plant, K],
        connections=[["steering.M_mot", f"{K.name}.M_mot"],
                     [f"{K.name}.theta_p", "steering.theta_p"],
                     [f"{K.name}.omega_p", "steering.omega_p"],
                     [f"{K.name}.M_tb", "steering.M_tb"]],
        inplist=[f"{K.name}.theta_p_ref"], outlist=["steering.theta_p"],
        check_unused=False,
    )
    ref = np.asarray(control.frequency_response(sys, 2 * np.pi * F).complex).reshape(-1)
    ours = close_loop(model, ctrl).frequency_response(F, "theta_p", "theta_p_ref")[0, 0]
    np.testing.assert_allclose(ours, ref, rtol=1e-8)


def test_statespace_controller_closes_like_its_classical_twin():
    c = ClassicalPosition.from_gains(
        EPAS_GAINS, omega_filter_hz=20.0, reference_derivatives="filtered"
    )
    k = StateSpaceController.from_statespace(c.state_space(), name="twin")
    model = SteeringModel(EPAS)
    a = close_loop(model, c).frequency_response(F, "theta_p", "theta_p_ref")
    b = close_loop(model, k).frequency_response(F, "theta_p", "theta_p_ref")
    np.testing.assert_allclose(a, b, rtol=1e-12)
    with pytest.raises(ParameterError, match="expected A"):
        StateSpaceController(A=[[0.0]], B=[[1.0, 2.0]], C=[[1.0]], D=[[0, 0, 0, 0]])


def test_ideal_closed_loop_improper_channels_refused():
    cl = close_loop(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    assert cl.is_proper("theta_p", "theta_p_ref")
    assert not cl.is_proper("M_mot", "theta_p_ref")
    with pytest.raises(ParameterError, match="improper"):
        cl.state_space("M_mot", "theta_p_ref")


def test_choose_negative_alpha1p_follows_proposition_3_1():
    c = choose_negative_alpha1p(FFB, FFB_GAINS)
    # Proposition 3.1's interval and eq. (6)'s bound
    assert -1.0 / FFB.i_mot < c.value < 0.0
    assert c.value > theory.static_feedback_bounds(FFB, {**FFB_GAINS, "alpha1p": c.value}
                                                   ).alpha1p_min
    assert c.delta0 == pytest.approx(1.0 / (1.0 + c.value * FFB.i_mot), rel=1e-12)
    # the rule: phase margin within 10 % of classical, and the next candidate breaks it
    pm0 = analysis.margins(SteeringModel(FFB), ClassicalPosition.from_gains(FFB_GAINS))
    pm = analysis.margins(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=c.value)).phase_margin_deg
    assert pm >= 0.9 * pm0.phase_margin_deg
    nxt = c.value - 0.05 / FFB.i_mot
    pm_next = analysis.margins(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=nxt)).phase_margin_deg
    assert pm_next < 0.9 * pm0.phase_margin_deg
    # and it improves tracking (Proposition 3.1), marginally
    fc0 = analysis.controller_metrics(SteeringModel(FFB), ClassicalPosition.from_gains(
        FFB_GAINS)).cutoff_hz
    fc1 = analysis.controller_metrics(SteeringModel(FFB), StaticTorqueFeedback.from_gains(
        FFB_GAINS, alpha1p=c.value)).cutoff_hz
    assert 1.0 < fc1 / fc0 < 1.2
    assert "Proposition 3.1" in c.sentence("ffb") and "J_arm = 0 and 0.057" in c.sentence("ffb")
