"""Generalized plant of eq. (16): order, blocks, rank properties, regularization."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.controllers.augmentation import Regularization, generalized_plant, partition
from sysid.controllers.hinf import hinfsyn
from sysid.controllers.weights import EPAS_WEIGHTS, FFB_WEIGHTS
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB

CASES = [(EPAS, EPAS_WEIGHTS), (FFB, FFB_WEIGHTS)]


@pytest.mark.parametrize("params,weights", CASES)
def test_order_13_and_minimal(params, weights):
    import control

    P = generalized_plant(params, weights)
    assert P.nstates == 13
    assert control.minreal(P, verbose=False).nstates == 13


@pytest.mark.parametrize("params,weights", CASES)
def test_blocks_match_eq16(params, weights):
    """Every entry of P(jω) against eq. (16) built from the model FRF and the weights."""
    P = generalized_plant(params, weights)
    f = np.array([0.3, 3.0, 11.0, 40.0])
    s = 2j * np.pi * f
    H = P(s)
    G = SteeringModel(params).response_matrix(f)
    G13, G23, G33, G43 = G[0, 2], G[1, 2], G[2, 2], G[3, 2]
    W = {k: weights.response(k, f) for k in ("W_f", "W_zd", "W_z1", "W_z2", "W_zu", "W_d1",
                                             "W_d2")}
    E = np.zeros((7, 4, f.size), complex)
    E[0, 3] = W["W_zd"] * G13
    E[1, 0], E[1, 2], E[1, 3] = -W["W_z1"] * W["W_d1"], W["W_z1"], -W["W_z1"] * G23
    E[2, 1], E[2, 3] = W["W_z2"] * W["W_d2"], W["W_z2"] * G43
    E[3, 3] = W["W_zu"]
    # nu1 = integral of e (the integrator inside the plant), nu3 = -(M_tb + d2)
    E[4, 0], E[4, 2], E[4, 3] = -W["W_d1"] / s, 1 / s, -G23 / s
    E[5, 2], E[5, 3] = W["W_f"], -G33
    E[6, 1], E[6, 3] = -W["W_d2"], -G43
    np.testing.assert_allclose(H, E, rtol=1e-9, atol=1e-9 * np.max(np.abs(E)))


@pytest.mark.parametrize("params,weights", CASES)
def test_rank_properties(params, weights):
    P = generalized_plant(params, weights)
    b = partition(P, 3, 1)
    d12 = weights.w_zu * weights.T_zu / weights.T_pu
    np.testing.assert_allclose(b["D12"].ravel(), [0, 0, 0, d12], rtol=1e-12, atol=1e-15)
    assert np.linalg.matrix_rank(b["D21"]) == 2
    assert np.any(b["D11"] != 0)
    eig = np.linalg.eigvals(b["A"])
    assert np.sum(np.abs(eig) < 1e-9) == 2  # integrator and steering rigid-body mode
    # measurement channel loses rank at s = 0: [A B1; C2 D21] not of full row rank
    M = np.block([[b["A"], b["B1"]], [b["C2"], b["D21"]]])
    assert np.linalg.matrix_rank(M) < M.shape[0]
    # the control channel too: z does not see the integrator at s = 0
    M2 = np.block([[b["A"], b["B2"]], [b["C1"], b["D12"]]])
    assert np.linalg.matrix_rank(M2) < M2.shape[1]


@pytest.mark.parametrize("params,weights", CASES)
def test_regularization_restores_rank(params, weights):
    b = partition(generalized_plant(params, weights, regularization=Regularization()), 3, 1)
    assert np.linalg.matrix_rank(b["D21"]) == 3
    M = np.block([[b["A"], b["B1"]], [b["C2"], b["D21"]]])
    assert np.linalg.matrix_rank(M) == M.shape[0]
    M2 = np.block([[b["A"], b["B2"]], [b["C1"], b["D12"]]])
    assert np.linalg.matrix_rank(M2) == M2.shape[1]


def test_unregularized_plant_is_refused_by_slicot():
    import control

    P = generalized_plant(EPAS, EPAS_WEIGHTS)
    with pytest.raises(Exception, match="(?i)rank"):
        control.hinfsyn(P, 3, 1)


@pytest.mark.parametrize("params,weights,gamma_ref", [(EPAS, EPAS_WEIGHTS, 2.2544),
                                                       (FFB, FFB_WEIGHTS, 1.3231)])
def test_gamma_insensitive_to_regularization(params, weights, gamma_ref):
    """γ* within 0.3 % over noise/disturbance 1e-4…1e-3 and ∫e penalty 0.01…0.3."""
    P0 = generalized_plant(params, weights)
    gammas = []
    for nd in (1e-4, 1e-3):
        for ip in (0.01, 0.1, 0.3):
            reg = Regularization(noise=nd, disturbance=nd, integral_penalty=ip)
            P = generalized_plant(params, weights, regularization=reg)
            r = hinfsyn(P, 3, 1, method="riccati", check_plant=P0)
            gammas.append(r.gamma_design)
            assert r.gamma_achieved <= r.gamma_design * (1 + 1e-3)
    g = np.array(gammas)
    assert g.max() / g.min() - 1 < 3e-3
    # and near the value measured in the findings (same regularization family)
    np.testing.assert_allclose(np.median(g), gamma_ref, rtol=3e-3)


def test_integrator_shift_option():
    P = generalized_plant(EPAS, EPAS_WEIGHTS,
                          regularization=Regularization(integral_penalty=0.0,
                                                        integrator_shift=0.01))
    eig = np.linalg.eigvals(np.asarray(P.A))
    assert np.any(np.isclose(eig, -0.01, atol=1e-9))
    assert P.noutputs == 7


def _perturbed(P, rel: float, seed: int):
    """The plant with every entry of A, B, C multiplied by (1 + rel·N(0, 1))."""
    import control

    rng = np.random.default_rng(seed)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    return control.ss(*(M * (1 + rel * rng.standard_normal(M.shape)) for M in (A, B, C)), D)


@pytest.mark.parametrize("params,weights", CASES)
def test_gamma_star_holds_under_rounding(params, weights):
    """γ* moves < 0.05 % under 1e-12 relative perturbations of the plant.

    Rounding of that size is what another BLAS kernel or thread count does to the plant;
    the accepted stated accuracy of the search is its bracket, rtol 1e-4, so 5e-4 leaves
    room for SLICOT's own refusal threshold moving with the rounding.
    """
    P = generalized_plant(params, weights, regularization=Regularization())
    gammas = [hinfsyn(P, 3, 1, method="riccati").gamma_design]
    gammas += [hinfsyn(_perturbed(P, 1e-12, seed), 3, 1, method="riccati").gamma_design
               for seed in range(5)]
    g = np.array(gammas)
    assert g.max() / g.min() - 1 < 5e-4


def test_riccati_search_keeps_a_stable_candidate_above_its_trial_gamma(monkeypatch):
    """Near γ* SLICOT's controller can verify a hair above the trial γ: still an upper bound.

    An oracle with γ* = 1.5 that, at every trial γ ≥ γ*, returns a stabilizing controller
    of norm γ·(1 + 5e-5) and below γ* a destabilizing one. A search reading a failed
    verification as infeasibility finds nothing; the rule on verified norms finds γ*.
    """
    import control
    import slycot

    from sysid.controllers import riccati

    def sb10fd(n, m, p, ncon, nmeas, gamma, A, B, C, D):  # K remembers its trial γ
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[gamma]]), \
            np.ones(4)

    def check(P, K, nmeas, ncon, dt=None):  # (norm, max Re of the loop, poles)
        gamma = float(np.asarray(K.D)[0, 0])
        if gamma < 1.5:
            return np.inf, 1.0, np.array([1.0])
        return gamma * (1 + 5e-5), -1.0, np.array([-1.0])

    monkeypatch.setattr(slycot, "sb10fd", sb10fd)
    monkeypatch.setattr(riccati, "closed_loop_check", check)
    # D22 = 0: SLICOT's controller is returned without a loop shift
    _, gstar, info = riccati.riccati_hinf(control.ss([], [], [], [[0.0]]), 1, 1, rtol=1e-5)
    assert 1.5 <= gstar <= 1.5 * (1 + 5e-5) * (1 + 1e-5)
    lo, hi = info["gamma_bracket"]
    assert lo <= 1.5 and hi == gstar
