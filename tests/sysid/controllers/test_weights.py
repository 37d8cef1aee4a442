"""Table IV weights, their transfer functions, and the tuned sets."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.controllers.weights import (
    EPAS_WEIGHTS,
    FFB_WEIGHTS,
    HinfWeights,
    paper_weights,
    tuned_weights,
)
from sysid.errors import ParameterError


def test_table_iv_values():
    assert (EPAS_WEIGHTS.w_z1, EPAS_WEIGHTS.w_z2, EPAS_WEIGHTS.T_pu) == (10178.0, 9.15, 0.05)
    assert (FFB_WEIGHTS.w_z1, FFB_WEIGHTS.w_zd, FFB_WEIGHTS.T_p2) == (107.95, 0.50, 1.0)
    assert paper_weights("EPAS") is EPAS_WEIGHTS


@pytest.mark.parametrize("w", [EPAS_WEIGHTS, FFB_WEIGHTS])
def test_responses_by_hand(w):
    f = np.array([0.01, 1.0, 100.0])
    s = 2j * np.pi * f
    np.testing.assert_allclose(w.response("W_f", f), s / (1 + w.T_f * s), rtol=1e-14)
    np.testing.assert_allclose(w.response("W_z1", f),
                               w.w_z1 * (1 + w.T_z1 * s) ** 2 / (1 + w.T_p1 * s) ** 2, rtol=1e-13)
    np.testing.assert_allclose(w.response("W_z2", f),
                               -w.w_z2 * (1 + w.T_z2 * s) / (1 + w.T_p2 * s), rtol=1e-14)
    # D12 of eq. 16 = high-frequency gain of W_zu
    np.testing.assert_allclose(abs(w.response("W_zu", [1e7])[0]), w.w_zu * w.T_zu / w.T_pu,
                               rtol=1e-6)


def test_tuned_sets_are_rescaled_table_iv():
    t = tuned_weights("epas")
    np.testing.assert_allclose(t.w_z1, 5 * EPAS_WEIGHTS.w_z1, rtol=1e-15)
    np.testing.assert_allclose(t.w_z2, 0.3 * EPAS_WEIGHTS.w_z2, rtol=1e-15)
    assert t.w_int == 100.0 and t.name == "tuned"
    f = tuned_weights("ffb")
    np.testing.assert_allclose([f.w_z1, f.w_z2], [2 * FFB_WEIGHTS.w_z1, FFB_WEIGHTS.w_z2],
                               rtol=1e-15)
    assert f.w_int == 0.0


def test_validation_and_mapping_roundtrip():
    with pytest.raises(ParameterError):
        EPAS_WEIGHTS.replace(T_f=-1.0)
    with pytest.raises(ParameterError):
        EPAS_WEIGHTS.scaled(nope=2.0)
    d = EPAS_WEIGHTS.as_dict()
    assert HinfWeights.from_mapping(d) == EPAS_WEIGHTS
    d.pop("w_z1")
    with pytest.raises(ParameterError):
        HinfWeights.from_mapping(d)


@pytest.mark.parametrize("order, k, T_p", [(1, 0.7, 0.8), (2, 2.5e-3, 0.3), (1, 40.0, 0.05)])
def test_fit_target_recovers_a_known_target(order, k, T_p):
    from sysid.controllers.weights import fit_target

    f = np.geomspace(0.1, 10.0, 80)
    s = 2j * np.pi * f
    T_c = 1 / (2 * np.pi * 25.0)
    h = np.abs(k * ((1 + T_p * s) / (1 + T_c * s)) ** order)
    k_fit, T_fit = fit_target(h, f, order, corner_min_hz=0.01)
    np.testing.assert_allclose([k_fit, T_fit], [k, T_p], rtol=1e-6)


def test_fit_target_bounds_the_corner_of_a_pure_power():
    """A response ∝ s over the whole band: the corner goes to the band edge, the mid-band
    asymptote k·T_p is still exact."""
    from sysid.controllers.weights import fit_target

    f = np.geomspace(0.1, 10.0, 80)
    h = 0.3 * 2 * np.pi * f
    k, T_p = fit_target(h, f, 1, cutoff_hz=1e6)
    np.testing.assert_allclose(T_p, 1 / (2 * np.pi * 0.1), rtol=1e-6)
    # log-LS on 1 + (ωT)^2 vs (ωT)^2: k T_p within a few % of 0.3
    np.testing.assert_allclose(k * T_p, 0.3, rtol=0.05)


#: Appendix C: each target channel's weight and its gain, zero and pole time constants.
PAPER_TARGETS = {"omega_s": ("W_zd", "w_zd", "T_zd", "T_pd"),
                 "e": ("W_z1", "w_z1", "T_z1", "T_p1"),
                 "M_tb": ("W_z2", "w_z2", "T_z2", "T_p2"),
                 "M_mot": ("W_zu", "w_zu", "T_zu", "T_pu")}


@pytest.mark.parametrize("J_arm", [0.0, 0.057])
@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_classical_targets_are_the_closed_loops_of_the_classical_controllers(system, J_arm):
    """The targets of eq. (17) equal the exact closed loops (:func:`sysid.analysis.
    closed_loop_responses`, built from the state-space interconnection) of the ideal PID of
    eq. (3), without (Δ = 1) and with the static torque feedback α1' (eq. 5)."""
    from sysid.analysis import closed_loop_responses
    from sysid.controllers import ClassicalPosition, StaticTorqueFeedback
    from sysid.controllers.weights import classical_targets
    from sysid.system.model import SteeringModel
    from sysid.system.presets import gains_for, parameters_for

    params, gains = parameters_for(system), gains_for(system)
    f = np.geomspace(0.1, 10.0, 50)
    tg = classical_targets(params, gains, f, J_arm=J_arm)
    model = SteeringModel(params, J_arm=J_arm)
    for label, cls in (("classical", ClassicalPosition), ("torque", StaticTorqueFeedback)):
        k = cls.from_gains(gains)
        for channel, ref in closed_loop_responses(model, k, f).items():
            np.testing.assert_allclose(tg[f"{label}:{channel}"], ref, rtol=1e-8,
                                       err_msg=f"{label}:{channel}")


@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_weights_from_classical_invert_the_classical_responses(system):
    """Weighted by the fitted weights the classical closed loop is ≈ 1 over the band, the
    weights are biproper with the 25 Hz cut-off, and W_zd lands near Table IV."""
    from sysid.controllers.weights import classical_targets, weights_from_classical
    from sysid.system.presets import gains_for, parameters_for

    params, gains = parameters_for(system), gains_for(system)
    w = weights_from_classical(params, gains)
    assert w.name == "classical" and w.w_int == 0.0
    f = np.geomspace(0.1, 10.0, 60)
    tg = classical_targets(params, gains, f)
    for channel, (weight, gain, tz, tp) in PAPER_TARGETS.items():
        assert np.isfinite(getattr(w, gain)) and 1e-3 < getattr(w, gain) < 1e5
        np.testing.assert_allclose(getattr(w, tz), 1 / (2 * np.pi * 25.0), rtol=1e-12)
        assert getattr(w, tp) > getattr(w, tz)
        env = np.maximum(np.abs(tg[f"classical:{channel}"]), np.abs(tg[f"torque:{channel}"]))
        weighted = np.abs(w.response(weight, f)) * env
        assert 0.6 < np.median(weighted) < 1.6
    paper = paper_weights(system)
    fz = np.array([1.0, 5.0, 20.0])
    ratio = np.abs(w.response("W_zd", fz)) / np.abs(paper.response("W_zd", fz))
    assert np.all((ratio > 0.7) & (ratio < 1.4))
