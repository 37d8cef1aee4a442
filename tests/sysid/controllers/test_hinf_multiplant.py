"""One structured 5-state K0 for several plants: the nominal plant plus
plants drawn from a fit's uncertainty (``structured_hinf(plants=...)``,
``synthesize_hinf(design_plants=..., start=...)``)."""

from __future__ import annotations

import numpy as np
import pytest

from sysid import analysis
from sysid.controllers.augmentation import generalized_plant
from sysid.controllers.lft import closed_loop_check, hinf_norm, lft_matrices
from sysid.controllers.structured import (
    J_ARM_CONSTRAINT,
    EpigraphObjective,
    LoopMaps,
    ModalForm,
    MultiPlantObjective,
    StructuredOptions,
    partitioned_response,
    structured_hinf,
)
from sysid.controllers.synthesis import (
    STRUCTURED_DEFAULTS,
    SynthesisOptions,
    default_hinf_synthesis,
    synthesize_hinf,
)
from sysid.controllers.weights import tuned_weights
from sysid.errors import ParameterError
from sysid.system.loops import close_loop, sampled_loop, transfer_matrix, zoh_plant
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB

H = 1e-3
#: J_arm (kg·m²) at which every loop is closed independently (sysid.system.loops.close_loop)
J_ARM_LOOP = (0.0, 0.057, 1.0)
#: the structured solver's grid-vs-exact tolerance, the bound of every γ comparison below
RTOL = StructuredOptions().rtol


def _stable_everywhere(params, controller) -> bool:
    return all(close_loop(SteeringModel(params, J_arm=j), controller).is_stable()
               for j in J_ARM_LOOP)


def _member(params, w, theta, s, *, disc=True):
    p_grid = np.array([1 / (params.J_s + j) for j in J_ARM_CONSTRAINT[:4]] + [0.0])
    return EpigraphObjective(ModalForm(1, 3), s, partitioned_response(
        generalized_plant(params, w), s, 3, 1), LoopMaps(params, w.T_f, H, p_grid), H,
        np.ones(theta.size), 1e-6, 3, 1e-3, disc=disc)


def _theta(rng):
    form = ModalForm(1, 3)
    A = np.diag([-3.0, -40.0, -900.0])
    A = np.block([[np.array([[-20.0, 30.0], [-30.0, -20.0]]), np.zeros((2, 3))],
                  [np.zeros((3, 2)), A]])
    return form.from_statespace(A, rng.normal(size=(5, 3)), rng.normal(size=(1, 5)),
                                rng.normal(size=(1, 3)), H)


# -- (a) no extra plant: exactly the single-plant design ---------------------------------------
def test_composite_of_one_plant_is_the_plant_bit_for_bit():
    w = tuned_weights("ffb")
    rng = np.random.default_rng(2)
    theta = _theta(rng)
    s = 2j * np.pi * np.geomspace(0.01, 300, 40)
    single = _member(FFB, w, theta, s)
    multi = MultiPlantObjective([_member(FFB, w, theta, s)])
    for _ in range(3):
        y = np.append(theta + 0.01 * rng.normal(size=theta.size), 3.0)
        np.testing.assert_array_equal(multi.c(y), single.c(y))
        np.testing.assert_array_equal(multi.dc(y), single.dc(y))
    assert (multi.best is None) == (single.best is None)


def test_composite_stacks_sigma_and_takes_the_disc_once():
    w = tuned_weights("ffb")
    rng = np.random.default_rng(4)
    theta = _theta(rng)
    s = 2j * np.pi * np.geomspace(0.01, 300, 40)
    other = FFB.replace(J_s=1.3 * FFB.J_s)
    a, b = _member(FFB, w, theta, s), _member(other, w, theta, s, disc=False)
    multi = MultiPlantObjective([_member(FFB, w, theta, s),
                                 _member(other, w, theta, s, disc=False)])
    y = np.append(theta, 3.0)
    for obj in (a, b, multi):
        obj.c(y)  # evaluates (and caches sig and cons) at y
    np.testing.assert_array_equal(multi.plant_sig(0), a.sig)
    np.testing.assert_array_equal(multi.plant_sig(1), b.sig)
    np.testing.assert_array_equal(multi.cons, np.concatenate([a.cons, b.cons]))
    # one disc margin per complex pair of K0, only in the first plant's constraints
    assert a.cons.size - b.cons.size == ModalForm(1, 3).n_complex
    np.testing.assert_array_equal(multi.c(y)[:2 * s.size],
                                  3.0 - np.concatenate([a.sig, b.sig]))


@pytest.mark.slow
def test_no_extra_plant_gives_the_single_plant_design():
    w = tuned_weights("ffb")
    K0 = default_hinf_synthesis("ffb").K0_reduced
    opts = {"restarts": 2, "maxiter": 10, "max_refine": 1,
            "freq_hz": np.geomspace(1e-5, 500.0, 60)}
    ref = structured_hinf(FFB, w, K0, **opts)
    for plants in ((), []):
        r = structured_hinf(FFB, w, K0, plants=plants, **opts)
        np.testing.assert_array_equal(r.theta, ref.theta)
        assert r.gamma == ref.gamma and r.iterations == ref.iterations
        assert r.diagnostics.n_plants == 1 and r.diagnostics.gamma_per_plant == (r.gamma,)
        assert r.info["gamma_per_plant"] == (r.gamma,)
        with pytest.raises(TypeError):
            r.info["n_plants"] = 2
    # the same options as an object: the same design, bit for bit
    same = structured_hinf(FFB, w, K0, options=StructuredOptions(**opts))
    np.testing.assert_array_equal(same.theta, ref.theta)
    assert same.gamma == ref.gamma and same.diagnostics.history[-1][1] == \
        ref.diagnostics.history[-1][1]
    with pytest.raises(ParameterError, match="restart"):
        structured_hinf(FFB, w, K0, restart=2)
    syn = default_hinf_synthesis("ffb")
    assert syn.info["design_plants"] == 0
    assert syn.info["gamma_per_plant"] == (syn.gamma_achieved_reduced,)


def test_arguments_are_checked_before_any_solve():
    w = tuned_weights("ffb")
    syn = default_hinf_synthesis("ffb")
    with pytest.raises(ParameterError):
        synthesize_hinf(FFB, w, design_plants=[FFB], structured="never")
    with pytest.raises(ParameterError):
        synthesize_hinf(FFB, w, design_plants=[{"J_s": 0.03}])
    with pytest.raises(ParameterError):          # a 13-state start for order 5
        synthesize_hinf(FFB, w, start=syn.K0)
    with pytest.raises(ParameterError):
        structured_hinf(FFB, w, syn.K0_reduced, plants=[1.0])
    with pytest.raises(ParameterError, match="structured"):
        synthesize_hinf(FFB, w, structured="sometimes")
    with pytest.raises(ParameterError, match="unknown option 'orders'"):
        synthesize_hinf(FFB, w, orders=5)
    with pytest.raises(ParameterError, match="options: expected a SynthesisOptions, got dict"):
        synthesize_hinf(FFB, w, options={"order": 5})


def test_synthesis_options_object_and_keywords_agree():
    """SynthesisOptions and the same options as keywords give the same design (the
    default FFb synthesis, cached, against one through an options object), and the
    diagnostics are read-only."""
    syn = default_hinf_synthesis("ffb")
    again = synthesize_hinf(FFB, tuned_weights("ffb"), options=SynthesisOptions(order=4),
                            order=5)
    assert again.gamma_achieved == syn.gamma_achieved
    np.testing.assert_array_equal(again.K0_reduced.A, syn.K0_reduced.A)
    assert again.info == syn.info | {"structured": again.info["structured"]}
    assert again.diagnostics.failures == syn.diagnostics.failures
    with pytest.raises(TypeError):
        again.info["design"] = "reduction"
    with pytest.raises(AttributeError):
        again.diagnostics.design = "reduction"


# -- (b) EPAS with two extra plants: γ and stability verified independently -------------------
EPAS_PLANTS = (EPAS.replace(J_s=1.3 * EPAS.J_s), EPAS.replace(c_tb=0.8 * EPAS.c_tb))


@pytest.fixture(scope="module")
def epas_multi():
    return synthesize_hinf(EPAS, tuned_weights("epas"), design_plants=EPAS_PLANTS)


def _sigma_max(P0, K, freq_hz):
    """max σ̄ of F_l(P0, K) on a grid: numpy's SVD of C(sI − A)⁻¹B + D, not SLICOT."""
    G = transfer_matrix(*lft_matrices(P0, K, 3, 1), 2j * np.pi * np.asarray(freq_hz))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


@pytest.mark.slow
def test_reported_gamma_is_the_worst_plant_recomputed(epas_multi):
    r = epas_multi
    w = r.weights
    assert r.info["design"] == "structured" and r.order == 5
    assert r.info["design_plants"] == 2 and len(r.info["gamma_per_plant"]) == 3
    peak_hz = r.info["structured"]["peak_hz"]
    f = np.union1d(np.geomspace(1e-5, 500.0, 4000), [peak_hz])
    gammas = []
    for params in (EPAS, *EPAS_PLANTS):
        P0 = generalized_plant(params, w)
        g, margin, _ = closed_loop_check(P0, r.K0_reduced, 3, 1)
        assert margin < 0
        np.testing.assert_allclose(hinf_norm(*lft_matrices(P0, r.K0_reduced, 3, 1))[0], g,
                                   rtol=1e-12)
        # ab13dd bounds the SVD on a dense grid from above
        assert np.max(_sigma_max(P0, r.K0_reduced, f)) <= g * (1 + 1e-9)
        gammas.append(g)
    np.testing.assert_allclose(r.info["gamma_per_plant"], gammas, rtol=1e-12)
    np.testing.assert_allclose(r.gamma_achieved, max(gammas), rtol=1e-12)
    assert r.gamma_design == r.gamma_achieved
    # ... and reaches it at the reported peak of the worst plant
    worst = generalized_plant((EPAS, *EPAS_PLANTS)[int(np.argmax(gammas))], w)
    np.testing.assert_allclose(_sigma_max(worst, r.K0_reduced, [peak_hz])[0], max(gammas),
                               rtol=1e-6)


@pytest.mark.slow
def test_loop_holds_on_every_design_plant(epas_multi):
    r = epas_multi
    f = np.geomspace(0.1, 100.0, 4000)
    for params in (EPAS, *EPAS_PLANTS):
        assert _stable_everywhere(params, r.controller)
        rho = sampled_loop(zoh_plant(params, r.h), r.discrete).spectral_radius()
        assert rho < 1
        # the design's tracking (3 dB) and input-sensitivity (2) bounds, per plant
        for J_arm in (0.0, 0.057):
            model = SteeringModel(params, J_arm=J_arm)
            assert analysis.controller_metrics(model, r.controller).peak_db <= 3.0 + 0.05
            L = analysis.plant_input_loop_gain(model, r.controller, f)
            assert np.max(np.abs(1 / (1 + L))) <= 2.0 * 1.01
    assert r.info["zoh_spectral_radius"] == max(r.info["zoh_per_plant"])


# -- (c) more plants cannot beat the nominal optimum -------------------------------------------
@pytest.mark.slow
def test_more_plants_cannot_beat_the_nominal_optimum(epas_multi):
    """The multi-plant K0 is feasible for the nominal problem (its constraints are a subset),
    so the nominal design started from it ends at most ``rtol`` above its nominal norm (the
    solver keeps the best feasible grid point; the exact norm is within rtol of the grid
    maximum once the grid has converged). Hence γ_multi ≥ γ_multi(nominal) ≥
    γ_nominal/(1 + rtol). (Against a nominal design from another start there is no such
    bound: the solver is local; for FFb the multi-plant design is the better one.)"""
    r = epas_multi
    w = r.weights
    K = r.K0_reduced
    lam = np.linalg.eigvals(K.A)
    n_complex = int(np.sum(lam.imag > 0))
    form = ModalForm(n_complex, lam.size - 2 * n_complex)
    theta = form.from_statespace(K.A, K.B, K.C, K.D, r.h)
    # the start is the multi-plant K0 itself (no pole moved into the disc)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(form.matrices(theta)[0])),
                               np.sort_complex(np.linalg.eigvals(K.A)), rtol=1e-12)
    nominal = structured_hinf(EPAS, w, K, **STRUCTURED_DEFAULTS)
    assert nominal.diagnostics.grid_converged
    g_multi_on_nominal = closed_loop_check(generalized_plant(EPAS, w), K, 3, 1)[0]
    assert r.gamma_achieved >= g_multi_on_nominal
    assert g_multi_on_nominal >= nominal.gamma / (1 + RTOL)


# -- (d) a plant the nominal design does not hold, the multi-plant design does ----------------
FFB_STIFF = FFB.replace(c_tb=8.0 * FFB.c_tb)


@pytest.fixture(scope="module")
def ffb_multi():
    return synthesize_hinf(FFB, tuned_weights("ffb"), design_plants=[FFB_STIFF])


@pytest.mark.slow
def test_multiplant_design_stabilizes_where_the_nominal_one_does_not(ffb_multi):
    nominal = default_hinf_synthesis("ffb")
    assert _stable_everywhere(FFB, nominal.controller)
    assert not close_loop(SteeringModel(FFB_STIFF, J_arm=0.0), nominal.controller).is_stable()
    assert _stable_everywhere(FFB, ffb_multi.controller)
    assert _stable_everywhere(FFB_STIFF, ffb_multi.controller)


@pytest.mark.slow
def test_warm_start_from_a_previous_round(ffb_multi):
    """Started from the previous result on the same plants, the design takes that start and
    ends no worse than it (up to the grid tolerance rtol)."""
    again = synthesize_hinf(FFB, tuned_weights("ffb"), design_plants=[FFB_STIFF],
                            start=ffb_multi)
    assert again.info["structured"]["start"] == "warm start"
    assert again.gamma_achieved <= ffb_multi.gamma_achieved * (1 + RTOL)
    assert _stable_everywhere(FFB_STIFF, again.controller)
