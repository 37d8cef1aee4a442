"""sysid.system.loops: the loop gain at the plant input and the block offsets it exports.

Tiers: (a) by hand (a static controller on the model's closed forms; the offsets read off
the loops), (b) a second implementation (python-control: the plant's and the controller's
state spaces in series, broken at M_mot, and closed with ``feedback``), (d) properties
(1 + L vanishes at the closed-loop poles: det(sI − A_cl) = det(sI − A)·det(sI − A_k)·(1 + L)).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from sysid import analysis
from sysid.controllers import ClassicalPosition, StateSpaceController, TorquePI
from sysid.errors import ParameterError
from sysid.system import loops
from sysid.system.loops import (
    CONTROLLER_INPUTS,
    MEASURED_INPUTS,
    N_MEASURED,
    N_PLANT_STATES,
    PLANT_STATES,
    THETA_P_STATE,
    close_loop,
    closed_loop_p,
    loop_gain_from_responses,
    plant_input_loop_gain,
    sampled_loop,
    transfer_matrix,
    zoh_plant,
)
from sysid.system.model import OUTPUTS, STATES, SteeringModel, response
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS

PLANTS = [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)]
IDS = ["epas", "ffb"]
F = np.geomspace(0.05, 800.0, 400)


def _proper_classical(gains) -> ClassicalPosition:
    """The classical law of eq. (3) with the 15 Hz ω_p filter and filtered reference
    derivatives: proper, so it has a state space on [θp,ref, θp, ωp, M_tb]."""
    return ClassicalPosition.from_gains(gains, omega_filter_hz=15.0,
                                        reference_derivatives="filtered")


def _static(k_ref, k_theta, k_omega, k_M) -> StateSpaceController:
    """u = k_ref θp,ref + k_θ θp + k_ω ωp + k_M M_tb: no states."""
    return StateSpaceController(A=np.zeros((0, 0)), B=np.zeros((0, 4)), C=np.zeros((1, 0)),
                                D=[[k_ref, k_theta, k_omega, k_M]])


# -- (a) the offsets and the formula by hand ----------------------------------------------------


def test_offsets_name_the_plant_block_and_the_measurements():
    assert N_PLANT_STATES == 4 and PLANT_STATES == STATES == (
        "theta_s", "omega_s", "theta_p", "omega_p")
    assert PLANT_STATES[THETA_P_STATE] == "theta_p"
    assert CONTROLLER_INPUTS == ("theta_p_ref", "theta_p", "omega_p", "M_tb")
    assert CONTROLLER_INPUTS[MEASURED_INPUTS] == OUTPUTS[1:]        # the rows of Cm
    assert len(CONTROLLER_INPUTS[MEASURED_INPUTS]) == N_MEASURED
    assert (loops.REF_INPUT, loops.THETA_P_INPUT, loops.OMEGA_P_INPUT, loops.M_TB_INPUT) == (
        0, 1, 2, 3)


@pytest.mark.parametrize("params,gains", PLANTS, ids=IDS)
def test_the_plant_comes_first_in_every_closed_loop_state(params, gains):
    """With a controller that feeds nothing back, the first N_PLANT_STATES states of each
    loop carry the plant's own matrix, and the states are named so."""
    k = _proper_classical(gains)
    assert close_loop(SteeringModel(params), k).states[:N_PLANT_STATES] == PLANT_STATES
    r = k.realization()
    idle = (r.A, np.zeros_like(r.B), np.zeros_like(r.C), np.zeros_like(r.D0))
    A = SteeringModel(params).matrices()[0]
    n = N_PLANT_STATES
    assert np.array_equal(closed_loop_p(params, idle, 1.0 / params.J_s).A[:n, :n], A)
    plant = zoh_plant(params, 1e-3)
    for delay in (False, True):
        Acl = sampled_loop(plant, idle, delay=delay).A
        assert np.array_equal(Acl[:n, :n], plant.Ad)
        assert np.array_equal(Acl[n:n + r.order, n:n + r.order], r.A)


@pytest.mark.parametrize("J_arm", [0.0, 0.057])
@pytest.mark.parametrize("params,gains", PLANTS, ids=IDS)
def test_static_controller_loop_gain_by_hand(params, gains, J_arm):
    k_theta, k_omega, k_M = -gains["beta1"], -gains["beta2"], 0.3
    model = SteeringModel(params, J_arm=J_arm)
    G23, G33, G43 = model.frequency_response(F, ("G23", "G33", "G43"))
    by_hand = -(k_theta * G23 + k_omega * G33 + k_M * G43)
    k = _static(2.0, k_theta, k_omega, k_M)
    np.testing.assert_allclose(plant_input_loop_gain(model, k, F), by_hand, rtol=1e-14)
    np.testing.assert_allclose(
        loop_gain_from_responses([k_theta, k_omega, k_M], (G23, G33, G43)), by_hand,
        rtol=1e-14)


@pytest.mark.parametrize("ctrl", ["classical", "torque_pi"])
def test_analysis_keeps_its_name_and_its_numbers(ctrl):
    """sysid.analysis.plant_input_loop_gain and loop_gains' L_input are this function."""
    model = SteeringModel(EPAS, J_arm=0.03)
    k = (ClassicalPosition if ctrl == "classical" else TorquePI).from_gains(EPAS_GAINS)
    L = plant_input_loop_gain(model, k, F)
    assert np.array_equal(analysis.plant_input_loop_gain(model, k, F), L)
    assert np.array_equal(analysis.plant_input_loop_gain(model=model, controller=k, freq_hz=F),
                          L)
    assert np.array_equal(analysis.loop_gains(model, k, F)["L_input"], L)


def test_rows_broadcast_over_plants_and_reference_rows_are_ignored():
    """H rows of shape (n_f,) with G rows (m, n_f) give each plant's loop gain; only the last
    N_MEASURED rows of H are read, so one or three reference rows may lead."""
    k = ClassicalPosition.from_gains(EPAS_GAINS)
    H = k.realization().response(F)
    J = np.array([0.0, 0.02, 0.057])
    G = response(EPAS, 2j * np.pi * F, ("G23", "G33", "G43"), J_arm=J[:, None])  # (3, 3, n)
    L = loop_gain_from_responses(H, np.moveaxis(G, 1, 0))
    assert L.shape == (J.size, F.size)
    for i, j in enumerate(J):
        np.testing.assert_allclose(L[i], plant_input_loop_gain(SteeringModel(EPAS, J_arm=j), k, F),
                                   rtol=1e-13)
    np.testing.assert_array_equal(loop_gain_from_responses(np.vstack([H[:1], H[:1], H]), G[0]),
                                  loop_gain_from_responses(H, G[0]))


def test_row_counts_are_checked():
    with pytest.raises(ParameterError, match="loop gain"):
        loop_gain_from_responses(np.ones((2, 5)), np.ones((3, 5)))
    with pytest.raises(ParameterError, match="loop gain"):
        loop_gain_from_responses(np.ones((4, 5)), np.ones((2, 5)))


# -- (b) python-control: the interconnection broken at M_mot ------------------------------------


def _broken_at_mot(model: SteeringModel, k: ClassicalPosition):
    """(P, K): the plant M_mot -> [θp, ωp, M_tb] and the controller's feedback part, u = K y."""
    plant = model.state_space()
    P = plant[list(OUTPUTS[1:]), "M_mot"]
    Kss = k.state_space()
    K = Kss[:, list(CONTROLLER_INPUTS[MEASURED_INPUTS])]
    return P, K


@pytest.mark.parametrize("J_arm", [0.0, 0.057])
@pytest.mark.parametrize("params,gains", PLANTS, ids=IDS)
def test_loop_gain_equals_python_control_series_broken_at_mot(params, gains, J_arm):
    model = SteeringModel(params, J_arm=J_arm)
    k = _proper_classical(gains)
    P, K = _broken_at_mot(model, k)
    L_pc = -control.series(P, K)          # M_mot -> y -> u, the sign of negative feedback
    ref = np.asarray(L_pc(2j * np.pi * F)).reshape(-1)
    np.testing.assert_allclose(plant_input_loop_gain(model, k, F), ref, rtol=1e-9)
    # closing that break with control.feedback gives the loop of close_loop
    cl = control.feedback(P, K, sign=+1)
    np.testing.assert_allclose(np.sort_complex(control.poles(cl)),
                               np.sort_complex(close_loop(model, k).poles()), rtol=1e-8)


# -- (d) the return difference and the closed-loop poles ----------------------------------------


@pytest.mark.parametrize("J_arm", [0.0, 0.057])
@pytest.mark.parametrize("params,gains", PLANTS, ids=IDS)
def test_return_difference_is_the_ratio_of_characteristic_polynomials(params, gains, J_arm):
    """1 + L(s) = det(sI − A_cl) / (det(sI − A)·det(sI − A_k)) for a proper controller on the
    strictly proper plant: its zeros are the closed-loop poles, its poles the open loop's."""
    model = SteeringModel(params, J_arm=J_arm)
    k = _proper_classical(gains)
    A = model.matrices()[0]
    Ak = k.realization().A
    Acl = close_loop(model, k).A
    s = 2j * np.pi * F

    def char(M):
        return np.linalg.det(s[:, None, None] * np.eye(M.shape[0]) - M)

    np.testing.assert_allclose(1.0 + plant_input_loop_gain(model, k, F),
                               char(Acl) / (char(A) * char(Ak)), rtol=1e-8)


@pytest.mark.parametrize("params,gains", PLANTS, ids=IDS)
def test_return_difference_vanishes_at_the_closed_loop_poles(params, gains):
    """The arrays-in form evaluated off the jω axis, at each closed-loop pole λ (but the
    reference filter's: those states see only θp,ref, so the loop keeps their poles)."""
    k = _proper_classical(gains)
    model = SteeringModel(params, J_arm=0.057)
    r = k.realization()
    lam = close_loop(model, k).poles()
    own = np.linalg.eigvals(r.A)
    lam = lam[np.min(np.abs(lam[:, None] - own[None]), axis=1) > 1e-9 * np.abs(lam)]
    assert lam.size >= N_PLANT_STATES
    H = (transfer_matrix(r.A, r.B, r.C, r.D0, lam)[:, 0]).T         # (4, n_poles)
    G = response(params, lam, ("G23", "G33", "G43"), J_arm=0.057)
    L = loop_gain_from_responses(H, G)
    # near a pole of L itself 1 + L is a difference of large numbers: scale by |L|
    assert np.all(np.abs(1.0 + L) <= 1e-7 * np.maximum(1.0, np.abs(L)))
    # and nowhere near zero a little off the poles
    L_off = loop_gain_from_responses((transfer_matrix(r.A, r.B, r.C, r.D0, lam * 1.05)[:, 0]).T,
                                     response(params, lam * 1.05, ("G23", "G33", "G43"),
                                              J_arm=0.057))
    assert np.all(np.abs(1.0 + L_off) > 1e-3 * np.maximum(1.0, np.abs(L_off)))
