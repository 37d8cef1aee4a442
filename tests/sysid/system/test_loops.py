"""sysid.system.loops: ZOH, the exact, p-parametrized (eq. 19) and sampled loops.

Tiers: (a) by hand (ZOH of a double integrator, the p → 0 limit of Remark 3.2),
(b) second implementations (scipy ``cont2discrete``, python-control ``c2d`` and
``interconnect``, the exact loop of :func:`close_loop`), (d) properties.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.controllers import ClassicalPosition, StateSpaceController
from sysid.errors import ParameterError
from sysid.system.loops import (
    LOOP_OUTPUTS,
    close_loop,
    closed_loop_p,
    controller_matrices,
    loop_matrix_p,
    sampled_loop,
    transfer_matrix,
    zoh,
    zoh_plant,
)
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS

H = 1e-3
PLANTS = [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)]
IDS = ["epas", "ffb"]


def _proper_classical(gains) -> ClassicalPosition:
    """The classical controller with the 15 Hz ω_p filter and filtered reference derivatives:
    proper, so it has (A, B, C, D) on [θp,ref, θp, ωp, M_tb]."""
    return ClassicalPosition.from_gains(gains, omega_filter_hz=15.0,
                                        reference_derivatives="filtered")


def _hinf_like() -> StateSpaceController:
    """A proper dynamic controller with integral action and torque feedback (EPAS)."""
    A = np.array([[0.0, 0.0], [0.0, -200.0]])
    B = np.array([[1.0, -1.0, 0.0, 0.0], [200.0, 0.0, 0.0, 0.0]])
    C = np.array([[8.0, -1.0]])
    D = np.array([[6.0, -5.0, -0.48, -0.5]])
    return StateSpaceController(A=A, B=B, C=C, D=D)


# -- ZOH ------------------------------------------------------------------------------------------


def test_zoh_of_a_double_integrator_by_hand():
    dt = 0.01
    Ad, Bd = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), dt)
    np.testing.assert_allclose(Ad, [[1.0, dt], [0.0, 1.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(Bd, [[dt * dt / 2], [dt]], rtol=1e-13, atol=0)


@pytest.mark.parametrize("params", [EPAS, FFB], ids=IDS)
@pytest.mark.parametrize("columns", [slice(None), slice(2, 3)], ids=["all inputs", "M_mot"])
def test_zoh_matches_scipy_cont2discrete(params, columns):
    A, B, C, D = SteeringModel(params, J_arm=0.057, c_p=3.0).matrices()
    Ad, Bd = zoh(A, B[:, columns], H)
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((A, B[:, columns], C, D[:, columns]), H,
                                              method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(Bd, Bd2, rtol=1e-14, atol=1e-18)


def test_zoh_plant_is_the_zoh_of_the_motor_torque_column():
    A, B, C, _ = SteeringModel(FFB, J_arm=0.1).matrices()
    plant = zoh_plant(FFB, H, J_arm=0.1)
    Ad, Bd = zoh(A, B, H)
    np.testing.assert_allclose(plant.Ad, Ad, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(plant.Bd, Bd[:, 2:3], rtol=1e-14, atol=1e-18)
    np.testing.assert_array_equal(plant.C, C)
    assert plant.dt == H


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("inf"), float("nan")])
def test_zoh_rejects_a_bad_sample_time(dt):
    with pytest.raises(ParameterError, match="dt"):
        zoh(np.eye(2), np.ones((2, 1)), dt)


# -- the controller as matrices --------------------------------------------------------------


def test_controller_matrices_accepts_tuples_and_objects():
    ctrl = _hinf_like()
    from_obj = controller_matrices(ctrl)
    from_tuple = controller_matrices(tuple(np.asarray(getattr(ctrl, k)) for k in "ABCD"))
    for a, b in zip(from_obj, from_tuple, strict=True):
        np.testing.assert_array_equal(a, b)
    A, B, C, D = controller_matrices(([], np.zeros((0, 4)), np.zeros((1, 0)),
                                      [[1.0, -1.0, 0.0, 0.0]]))  # static: no states
    assert (A.shape, B.shape, C.shape, D.shape) == ((0, 0), (0, 4), (1, 0), (1, 4))


@pytest.mark.parametrize("bad", [
    (np.eye(2), np.ones((3, 4)), np.ones((1, 2)), np.ones((1, 4))),   # B rows != order
    (np.eye(1), np.ones((1, 4)), np.ones((2, 1)), np.ones((2, 4))),   # two outputs
    (np.eye(1), np.ones((1, 3)), np.ones((1, 1)), np.ones((1, 3))),   # no reference input
    (np.eye(1), np.ones((1, 4))),                                     # not four matrices
    "not a controller",
])
def test_controller_matrices_rejects_what_does_not_fit(bad):
    with pytest.raises(ParameterError, match="controller"):
        controller_matrices(bad)


# -- the p-parametrized loop (eq. 19) ---------------------------------------------------------


@pytest.mark.parametrize("params, gains", PLANTS, ids=IDS)
@pytest.mark.parametrize("J_arm", [0.0, 0.057, 1.0])
def test_p_loop_has_the_eigenvalues_of_the_exact_loop(params, gains, J_arm):
    """At p = 1/(J_s + J_arm) the loop of eq. (19) is close_loop on SteeringModel(J_arm)."""
    for ctrl in (_proper_classical(gains), _hinf_like()):
        loop = closed_loop_p(params, ctrl.state_space(), 1.0 / (params.J_s + J_arm))
        exact = close_loop(SteeringModel(params, J_arm=J_arm), ctrl)
        assert not exact.rigid_body_mode
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(loop.A)),
                                   np.sort_complex(exact.poles()), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(loop.A, exact.A, rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("params, gains", PLANTS, ids=IDS)
def test_p_loop_responses_equal_the_exact_loop(params, gains):
    ctrl = _proper_classical(gains)
    f = np.geomspace(0.1, 100.0, 50)
    J_arm = 0.057
    loop = closed_loop_p(params, ctrl.state_space(), 1.0 / (params.J_s + J_arm))
    exact = close_loop(SteeringModel(params, J_arm=J_arm), ctrl)
    H = np.transpose(transfer_matrix(loop.A, loop.B, loop.C, loop.D, 2j * np.pi * f), (1, 2, 0))
    ref = exact.frequency_response(f, list(LOOP_OUTPUTS), ["theta_p_ref", "M_arm", "M_d"])
    np.testing.assert_allclose(H, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))
    A, B, C, D = loop.tracking_matrices()
    T = transfer_matrix(A, B, C, D, 2j * np.pi * f)[:, 0, 0]
    np.testing.assert_allclose(T, ref[1, 0], rtol=1e-9)


@pytest.mark.parametrize("params, gains", PLANTS, ids=IDS)
def test_p_loop_limit_decouples_the_wheel(params, gains):
    """p → 0 (J_arm → ∞, Remark 3.2): θs' = ωs, ωs' = 0; two eigenvalues at 0 exactly."""
    loop = closed_loop_p(params, _hinf_like(), 0.0)
    np.testing.assert_array_equal(loop.A[1], np.zeros(loop.A.shape[1]))
    np.testing.assert_array_equal(loop.A[0, [0, *range(2, loop.A.shape[1])]], 0.0)
    np.testing.assert_array_equal(loop.B[1], 0.0)  # M_arm no longer moves the wheel


def test_p_loop_needs_the_four_inputs_of_eq_19():
    k = (np.zeros((1, 1)), np.ones((1, 6)), np.ones((1, 1)), np.ones((1, 6)))
    with pytest.raises(ParameterError, match="inputs"):
        closed_loop_p(EPAS, k, 1.0 / EPAS.J_s)


# -- the sampled loop: ZOH plant + Euler controller ------------------------------------------


def _python_control_sampled(params, ctrl, J_arm, *, delay=False, derivative_inputs=False):
    """The same loop from python-control alone: c2d ZOH of the plant, Euler controller,
    named-signal interconnection (and a unit delay on the measurements)."""
    plant = control.c2d(SteeringModel(params, J_arm=J_arm).state_space()[:, 2], H, "zoh")
    k_d = ctrl.discrete(H, "euler", derivative_inputs=derivative_inputs)
    systems = [plant, k_d]
    if delay:
        meas = ["theta_p", "omega_p", "M_tb"]
        plant = control.ss(plant.A, plant.B, plant.C, plant.D, H, inputs=plant.input_labels,
                           outputs=["omega_s", *(f"{m}_now" for m in meas)])
        late = control.ss(np.zeros((3, 3)), np.eye(3), np.eye(3), np.zeros((3, 3)), H,
                          inputs=[f"{m}_now" for m in meas], outputs=meas)
        systems = [plant, late, k_d]
        outputs = ["omega_s", "theta_p_now", "omega_p_now", "M_tb_now", "M_mot"]
    else:
        outputs = list(LOOP_OUTPUTS)
    return control.interconnect(systems, inplist=list(k_d.input_labels[:-3]), outlist=outputs)


@pytest.mark.parametrize("params, gains", PLANTS, ids=IDS)
@pytest.mark.parametrize("J_arm", [0.0, 0.057])
@pytest.mark.parametrize("delay", [False, True], ids=["now", "late"])
def test_sampled_loop_matches_python_control(params, gains, J_arm, delay):
    ctrl = _proper_classical(gains)
    loop = sampled_loop(zoh_plant(params, H, J_arm=J_arm),
                        ctrl.discrete(H, "euler"), delay=delay)
    ref = _python_control_sampled(params, ctrl, J_arm, delay=delay)
    assert loop.A.shape == (ref.nstates, ref.nstates)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(loop.A)),
                               np.sort_complex(ref.poles()), rtol=1e-9, atol=1e-10)
    f = np.geomspace(0.1, 400.0, 60)
    ours = loop.frequency_response(f)
    theirs = control.frequency_response(ref, 2 * np.pi * f).complex.reshape(ours.shape)
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-10 * np.max(np.abs(theirs)))


def test_sampled_loop_with_reference_derivative_inputs():
    """The simulation's form: the controller takes [r, ṙ, r̈, θp, ωp, M_tb]."""
    ctrl = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    loop = sampled_loop(zoh_plant(FFB, H), ctrl.discrete(H, "euler", derivative_inputs=True))
    ref = _python_control_sampled(FFB, ctrl, 0.0, derivative_inputs=True)
    assert loop.B.shape[1] == 3
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(loop.A)),
                               np.sort_complex(ref.poles()), rtol=1e-9, atol=1e-10)
    f = np.geomspace(0.1, 100.0, 30)
    theirs = control.frequency_response(ref, 2 * np.pi * f).complex
    np.testing.assert_allclose(loop.frequency_response(f), theirs.reshape(5, 3, -1),
                               rtol=1e-8, atol=1e-10 * np.max(np.abs(theirs)))


def test_sampled_loop_is_the_euler_loop_of_the_p_loop_as_h_shrinks():
    """Spectral radius ≈ e^{h·max Re λ} of the continuous loop for a small step."""
    ctrl = _hinf_like()
    lam = np.linalg.eigvals(closed_loop_p(EPAS, ctrl, 1.0 / EPAS.J_s).A)
    h = 1e-5
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    k_d = (np.eye(Ak.shape[0]) + h * Ak, h * Bk, Ck, Dk)
    rho = sampled_loop(zoh_plant(EPAS, h), k_d).spectral_radius()
    np.testing.assert_allclose(rho, np.exp(h * np.max(lam.real)), rtol=1e-6)


@settings(max_examples=25, deadline=None)
@given(J_arm=st.floats(0.0, 5.0), beta0=st.floats(0.5, 20.0))
def test_sampled_loop_stability_is_the_spectral_radius(J_arm, beta0):
    ctrl = ClassicalPosition(beta0=beta0, beta1=5.0, beta2=0.48, beta3=0.0,
                             omega_filter_hz=15.0, reference_derivatives="filtered")
    loop = sampled_loop(zoh_plant(EPAS, H, J_arm=J_arm), ctrl.discrete(H, "euler"))
    assert loop.is_stable() == (np.max(np.abs(np.linalg.eigvals(loop.A))) < 1.0)
    assert loop.outputs == LOOP_OUTPUTS


@pytest.mark.parametrize("J_arm", [0.0, 0.057, 1.0])
def test_loop_matrix_of_the_ideal_pid_is_close_loops_matrix(J_arm):
    """The ideal PID (improper, β3 solved out) gives the same A'_cl(p) as close_loop."""
    c = ClassicalPosition.from_gains(EPAS_GAINS)
    A = loop_matrix_p(EPAS, c, 1.0 / (EPAS.J_s + J_arm))
    np.testing.assert_allclose(A, close_loop(SteeringModel(EPAS, J_arm=J_arm), c).A,
                               rtol=1e-13, atol=0.0)


def test_loop_matrix_at_p_zero_keeps_the_wheel_at_rest():
    """Remark 3.2: at p = 0 the wheel rows are θs' = ωs, ωs' = 0 for any controller."""
    A = loop_matrix_p(EPAS, ClassicalPosition.from_gains(EPAS_GAINS), 0.0)
    np.testing.assert_array_equal(A[1], np.zeros(A.shape[1]))
    np.testing.assert_array_equal(A[0, :2], [0.0, 1.0])


def test_loops_are_read_only_all_the_way_down():
    cl = close_loop(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    with pytest.raises(ValueError, match="read-only"):
        cl.A[0, 0] = 1.0
    plant = zoh_plant(EPAS, 1e-3)
    with pytest.raises(ValueError, match="read-only"):
        plant.Ad[0, 0] = 1.0
