"""Full EPAS and FFb syntheses with the disc: verified, reduced, discretized, robust."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from sysid.controllers.controller_file import ControllerFile
from sysid.controllers.lft import Disc
from sysid.controllers.synthesis import DEFAULT_ORDER, default_hinf_synthesis, synthesize_hinf
from sysid.controllers.weights import paper_weights
from sysid.errors import InfeasibleError
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS, parameters_for

warnings.filterwarnings("ignore", category=FutureWarning)


def _disc_ok(eigs, h, allow_zero=0):
    d = Disc(h).distance(np.asarray(eigs))
    zero = np.abs(eigs) < 1e-9
    assert zero.sum() <= allow_zero
    return bool(np.all(d[~zero] <= 1e-9))


@pytest.fixture(scope="module", params=["epas", "ffb"])
def synth(request):
    return request.param, default_hinf_synthesis(request.param)


def test_verified_and_orders(synth):
    system, r = synth
    assert r.order_full == 13
    assert r.order == DEFAULT_ORDER[system]
    assert r.controller.A.shape == (r.order + 2, r.order + 2)
    assert r.controller_full.A.shape == (15, 15)
    assert r.gamma_achieved <= r.gamma_design * (1 + 1e-3)
    assert r.gamma_star <= r.gamma_design


def test_every_eigenvalue_in_the_disc(synth):
    _, r = synth
    h = r.h
    assert _disc_ok(r.eigenvalues["K0"], h)
    assert _disc_ok(r.eigenvalues["K0_reduced"], h)
    # implementable controllers: the integrator exactly at 0 is the one exception
    assert _disc_ok(np.linalg.eigvals(r.controller.A), h, allow_zero=1)
    assert _disc_ok(np.linalg.eigvals(r.controller_full.A), h, allow_zero=1)
    assert np.all(np.abs(r.eigenvalues["discrete"]) <= 1 + 1e-12)
    # discrete = Euler of continuous
    n = r.controller.A.shape[0]
    np.testing.assert_allclose(r.discrete[0], np.eye(n) + h * r.controller.A, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.discrete[1], h * r.controller.B, rtol=0, atol=1e-15)
    assert r.info["zoh_spectral_radius"] < 1


def test_robust_stability_range(synth):
    from sysid.robustness import arm_inertia_sweep

    system, r = synth
    sw = arm_inertia_sweep(parameters_for(system), r.controller)
    assert sw.max_real[0] < 0
    # both hold the dense grid to 10 kgm2 and the limit J_arm -> inf (p -> 0)
    assert sw.robustly_stable
    assert np.isinf(sw.J_arm[-1]) and sw.J_arm[-2] == 10.0


def test_cutoff_above_ideal_classical(synth):
    from sysid import analysis
    from sysid.controllers import ClassicalPosition
    from sysid.system.model import SteeringModel

    system, r = synth
    params, gains = (EPAS, EPAS_GAINS) if system == "epas" else (FFB, FFB_GAINS)
    for J_arm in (0.0, 0.057):
        m = SteeringModel(params, J_arm=J_arm)
        hinf = analysis.controller_metrics(m, r.controller).cutoff_hz
        classical = analysis.controller_metrics(m, ClassicalPosition.from_gains(gains)).cutoff_hz
        assert hinf > classical


def test_reduction_error_is_small_and_independent(synth):
    """‖Gc − Gc^a‖∞ by ab13dd against a dense frequency grid of the same difference."""
    from sysid.system.loops import closed_loop_p

    system, r = synth
    params = parameters_for(system)
    full = tuple(np.asarray(getattr(r.controller_full, k)) for k in "ABCD")
    red = tuple(np.asarray(getattr(r.controller, k)) for k in "ABCD")
    f = np.geomspace(0.05, 200, 3000)
    diffs = []
    for abcd in (full, red):
        A, B, C, _ = closed_loop_p(params, abcd, 1.0 / (params.J_s + 0.03)).tracking_matrices()
        n = A.shape[0]
        diffs.append(np.array([(C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - A, B))[0, 0]
                               for fi in f]))
    grid_max = np.max(np.abs(diffs[0] - diffs[1]))
    assert grid_max <= r.reduction_error * (1 + 1e-6)
    np.testing.assert_allclose(grid_max, r.reduction_error, rtol=2e-2)
    if r.info["design"] == "reduction":
        assert r.reduction_error < 0.25
    else:
        # a structured K0 is a design, not an approximation of the full-order controller:
        # reported (docs/hinf-reproduction.md), finite, and the loops differ visibly
        assert 0 < r.reduction_error < 2.0


def test_file_format(synth, tmp_path):
    _, r = synth
    doc = json.loads(json.dumps(ControllerFile.from_synthesis(r).to_document()))
    assert doc["inputs"] == ["theta_p_ref", "theta_p", "omega_p", "M_tb"]
    assert doc["outputs"] == ["M_mot"]
    assert doc["discrete"]["dt"] == 0.001
    assert doc["order_full"] == 13 and doc["order"] == r.order
    for key in ("continuous", "discrete", "full_order"):
        assert set("ABCD") <= set(doc[key])
    assert len(doc["full_order"]["A"]) == 15


def test_ffb_five_states_by_reduction_is_refused_not_faked():
    """For FFb no balanced 5-state reduction passes the checks: a typed error, never a
    controller (the structured design is what delivers 5 states)."""
    with pytest.raises(InfeasibleError):
        synthesize_hinf(FFB, paper_weights("ffb"), order=5, structured="never",
                        gamma_ladder=(1.0, 1.75, 2.0))


def test_default_designs_are_structured_five_state(synth):
    system, r = synth
    assert r.info["design"] == "structured"
    assert r.order == 5
    # γ of the 5-state K0 is its norm on eq. 16 without regularization, recomputed here
    from sysid.controllers.augmentation import generalized_plant
    from sysid.controllers.lft import closed_loop_check

    g, margin, _ = closed_loop_check(generalized_plant(parameters_for(system), r.weights),
                                     r.K0_reduced, 3, 1)
    assert margin < 0
    np.testing.assert_allclose(g, r.gamma_design, rtol=1e-6)
    # the default tracking-peak constraint (3 dB) holds at J_arm = 0 and 0.057
    from sysid import analysis
    from sysid.system.model import SteeringModel

    for J_arm in (0.0, 0.057):
        model = SteeringModel(parameters_for(system), J_arm=J_arm)
        m = analysis.controller_metrics(model, r.controller)
        assert m.peak_db <= 3.0 + 0.05
        # and the input-sensitivity bound 2 (6 dB) of the loop broken at M_mot
        f = np.geomspace(0.1, 100.0, 4000)
        L = analysis.plant_input_loop_gain(model, r.controller, f)
        assert np.max(np.abs(1 / (1 + L))) <= 2.0 * 1.01
    # real integral action: every loop up to J_arm = 1 kgm2 decays at >= 0.3 rad/s
    from sysid.robustness import arm_inertia_sweep

    sw = arm_inertia_sweep(parameters_for(system), r.controller,
                           J_arm=np.array([0.0, 0.057, 0.3, 1.0]), include_limit=False)
    assert np.all(sw.max_real <= -0.3 * (1 - 1e-6))


@pytest.mark.slow
def test_fitted_plant_without_a_disc_full_order_controller():
    """A perturbed FFb plant (J_s +20 %, c_tb −10 %, b_p +30 %) has no full-order K0 in the
    disc at any γ of the ladder; the structured design still delivers a verified 5-state
    controller (from the balanced reduction of one outside the disc), flagged as such."""
    import dataclasses

    from sysid.controllers.weights import tuned_weights
    from sysid.robustness import arm_inertia_sweep

    p = dataclasses.replace(FFB, J_s=FFB.J_s * 1.2, c_tb=FFB.c_tb * 0.9, b_p=FFB.b_p * 1.3)
    r = synthesize_hinf(p, tuned_weights("ffb"))
    assert r.info["design"] == "structured" and r.order == 5
    assert r.info["full_order_in_disc"] is False
    assert _disc_ok(r.eigenvalues["K0_reduced"], r.h)
    assert _disc_ok(np.linalg.eigvals(r.controller.A), r.h, allow_zero=1)
    assert arm_inertia_sweep(p, r.controller).robustly_stable
    assert r.info["zoh_spectral_radius"] < 1
