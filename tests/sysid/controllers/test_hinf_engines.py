"""hinfsyn engines against SLICOT on Skogestad & Postlethwaite Ex. 2.11 and Ex. 3.8 and
Scherer, Gahinet & Chilali (1997) Ex. 7 (plants from :mod:`sysid.controllers.examples`)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sysid.controllers.examples import TEXTBOOK, seeded_regular_plant, skogestad_ex211
from sysid.controllers.hinf import hinfsyn
from sysid.controllers.lft import Disc, closed_loop_check
from sysid.errors import InfeasibleError

control = pytest.importorskip("control")


# (plant factory, nmeas, ncon, published SLICOT gamma)
CASES = TEXTBOOK
ex211 = skogestad_ex211


@pytest.mark.parametrize("case", sorted(CASES))
def test_riccati_matches_slicot(case):
    make, nm, nc, ref = CASES[case]
    r = hinfsyn(make(), nm, nc, method="riccati")
    np.testing.assert_allclose(r.gamma_design, ref, rtol=2e-4)
    np.testing.assert_allclose(r.gamma_achieved, r.gamma_design, rtol=1e-3)
    assert np.max(r.closed_loop_poles.real) < 0


@pytest.mark.parametrize("case", sorted(CASES))
def test_lmi_without_region_within_one_percent(case):
    """Within the engine's stated 1 % of SLICOT's published γ (and never below it)."""
    make, nm, nc, ref = CASES[case]
    r = hinfsyn(make(), nm, nc, method="lmi")
    assert r.gamma_achieved <= r.gamma_design * (1 + 1e-3)
    assert ref * (1 - 1e-4) <= r.gamma_achieved < ref * 1.01
    assert r.gamma_design < ref * 1.01


RANDOM_SEEDS = range(34)


@pytest.mark.slow
def test_lmi_within_one_percent_on_random_plants():
    """34 seeded regular plants: the LMI engine returns a verified controller on every one
    (a solver error or a destabilizing reconstruction raises in hinfsyn), within 1 % of
    the smallest verified Riccati norm, and a verified norm is never below the other."""
    excess = []
    for seed in RANDOM_SEEDS:
        P, nm, nc = seeded_regular_plant(seed)
        ric = hinfsyn(P, nm, nc, method="riccati")
        r = hinfsyn(P, nm, nc, method="lmi")
        excess.append(r.gamma_achieved / ric.gamma_achieved - 1)
    excess = np.array(excess)
    assert excess.max() < 0.01, dict(zip(RANDOM_SEEDS, excess.round(4), strict=True))
    # the Riccati search is accurate to its bracket (rtol 1e-4): a verified LMI norm
    # further below it would mean one of the two verifications is wrong
    assert excess.min() > -2e-4


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_disc_region_holds(case, method):
    make, nm, nc, ref = CASES[case]
    region = Disc(1e-3)
    r = hinfsyn(make(), nm, nc, method=method, region=region)
    assert np.all(region.contains(r.closed_loop_poles, tol=1e-9))
    assert r.gamma_design >= ref * (1 - 1e-3)
    assert r.gamma_achieved <= r.gamma_design * (1 + 1e-3)


def test_disc_riccati_bound_is_on_the_circle():
    """With the exact disc, γ design is the norm on the circle |1 + hs| = 1 (max modulus)."""
    P = ex211()
    h = 0.05
    r = hinfsyn(P, 1, 1, method="riccati", region=Disc(h))
    from sysid.controllers.lft import lft_matrices

    A, B, C, D = lft_matrices(P, r.controller, 1, 1)
    theta = np.linspace(1e-4, np.pi, 4000)
    s = (np.exp(1j * theta) - 1) / h
    n = A.shape[0]
    vals = [np.linalg.norm(C @ np.linalg.solve(si * np.eye(n) - A, B) + D, 2) for si in s]
    np.testing.assert_allclose(max(vals), r.gamma_design, rtol=5e-3)
    assert r.gamma_achieved <= max(vals) * (1 + 1e-6)


def test_lft_check_detects_unstable_controller():
    P = ex211()
    K = control.ss([], [], [], [[10.0]])  # positive feedback u = +10 e: unstable loop
    g, margin, _ = closed_loop_check(P, K, 1, 1)
    assert margin > 0 and g == float("inf")


def test_infeasible_raises():
    P = ex211()
    with pytest.raises(InfeasibleError):
        hinfsyn(P, 1, 1, method="riccati", gamma=0.5)


@pytest.mark.slow
@pytest.mark.paper_lmi
def test_lmi_with_the_disc_on_the_ffb_plant():
    """The paper's problem: regularized FFb eq. 16 with |1 + hλ| ≤ 1, h = 1 ms, default
    options. The unbounded starts fail in Clarabel or end far above γ* (the split first
    start +6 %: the near-optimal X, Y are unbounded, docs/hinf-reproduction.md); the
    engine bounds X, Y and returns a verified controller,
    never below the Riccati γ* of the same disc problem, poles in the disc, and an accuracy
    warning exactly when the excess exceeds the stated 1 %. The excess itself moves with
    the solver's path (bound 1e6 not saturated): +1.85 % on Haswell, +1.10 % with Clarabel
    on one thread, +2.00 % on Sandybridge when first measured (docs/hinf-reproduction.md);
    the 5 % asserted is a regression bound, not the engine's accuracy here."""
    from sysid.controllers.examples import paper_plant
    from sysid.controllers.lmi import FALLBACK_BOUNDS, GAMMA_RTOL, LmiAccuracyWarning

    P = paper_plant("ffb")
    region = Disc(1e-3)
    ric = hinfsyn(P, 3, 1, method="riccati", region=region)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = hinfsyn(P, 3, 1, method="lmi", region=region)
    assert ric.gamma_design * (1 - 2e-4) <= res.gamma_design <= 1.05 * ric.gamma_design
    assert np.all(region.contains(res.closed_loop_poles, tol=1e-9))
    assert res.gamma_achieved <= res.gamma_design * (1 + 1e-3)
    # the reference is computed on the frequency-scaled plant: equal to the search's rtol
    np.testing.assert_allclose(res.info["gamma_riccati"], ric.gamma_design, rtol=2e-4)
    assert res.info.get("bound") in (None, *FALLBACK_BOUNDS)
    warned = [w for w in caught if issubclass(w.category, LmiAccuracyWarning)]
    assert bool(warned) == (res.info["gamma_excess"] > GAMMA_RTOL)


@pytest.mark.parametrize("case", sorted(CASES))
def test_lmi_accuracy_warning_silent_within_its_accuracy(case):
    """On the textbook cases the engine is within its stated 1 %: no accuracy warning."""
    from sysid.controllers.lmi import LmiAccuracyWarning

    make, nm, nc, _ = CASES[case]
    with warnings.catch_warnings():
        warnings.simplefilter("error", LmiAccuracyWarning)
        r = hinfsyn(make(), nm, nc, method="lmi")
    assert r.info["gamma_excess"] <= 0.01


@pytest.mark.parametrize("case", sorted(CASES))
def test_riccati_check_agrees_with_the_search(case):
    """The LMI engine's comparison with SLICOT says what the full verified search says.
    A norm near γ* is settled by one refused probe: no search, a recorded lower bound
    below the searched γ* and an excess bound γ/γ_lower − 1 no smaller than the true one."""
    make, nm, nc, _ = CASES[case]
    P = make()
    gstar = hinfsyn(P, nm, nc, method="riccati").gamma_design
    near = hinfsyn(P, nm, nc, method="lmi")
    info = near.info
    assert info["riccati_probes"] == 1 and info["gamma_riccati"] is None
    assert info["gamma_riccati_lower"] < gstar * (1 + 2e-4)  # the search's rtol 1e-4, twice
    np.testing.assert_allclose(info["gamma_excess"],
                               near.gamma_design / info["gamma_riccati_lower"] - 1, rtol=1e-12)
    assert info["gamma_excess"] >= near.gamma_design / gstar - 1 - 2e-4


def test_riccati_check_searches_when_the_lmi_is_far_above():
    """A norm far above γ* (X, Y bounded to 10: the LMI cannot reach γ*): SLICOT meets the
    probe, so γ* is searched in full, once, and the excess is γ/γ* − 1."""
    from sysid.controllers.lmi import LmiAccuracyWarning

    P = skogestad_ex211()
    gstar = hinfsyn(P, 1, 1, method="riccati").gamma_design
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LmiAccuracyWarning)
        far = hinfsyn(P, 1, 1, method="lmi", bound=10.0)
    info = far.info
    assert far.gamma_design > gstar * 1.03
    np.testing.assert_allclose(info["gamma_riccati"], gstar, rtol=2e-4)
    assert info["riccati_probes"] > 1
    np.testing.assert_allclose(info["gamma_excess"],
                               far.gamma_design / info["gamma_riccati"] - 1, rtol=1e-12)


def test_riccati_check_without_a_reference(caplog):
    """A plant SLICOT rejects at any γ (D21 = 0, noise-free measurement: [A − jωI, B1;
    C2, D21] loses row rank, its info 2) gives no reference: the diagnostics have no
    excess, rather than a vacuous bound, and the log says why."""
    P = skogestad_ex211()
    D = np.array(P.D, dtype=float)
    D[2, 0] = 0.0  # D21
    with caplog.at_level("INFO", logger="sysid.controllers.lmi"):
        r = hinfsyn(control.ss(P.A, P.B, P.C, D), 1, 1, method="lmi")
    assert r.info["gamma_riccati"] is None and r.info["riccati_probes"] == 1
    assert "gamma_excess" not in r.info and "gamma_riccati_lower" not in r.info
    assert "no Riccati reference (slycot (plant, info 2)" in caplog.text


def test_synthesis_runs_on_one_blas_thread(monkeypatch):
    """hinfsyn limits every loaded BLAS (numpy's, scipy's and slycot's OpenBLAS) to one
    thread while the engine runs, and restores the previous limits after."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from sysid.controllers import lmi

    def blas_threads():
        return {(i["filepath"], i["num_threads"]) for i in threadpool_info()
                if i["user_api"] == "blas"}

    seen = []
    engine = lmi.lmi_hinf

    def spy(*args, **kwargs):
        seen.append(blas_threads())
        return engine(*args, **kwargs)

    monkeypatch.setattr(lmi, "lmi_hinf", spy)
    with threadpool_limits(limits=2, user_api="blas"):  # whatever the suite runs with
        before = blas_threads()
        hinfsyn(ex211(), 1, 1, method="lmi")
        after = blas_threads()
    assert {path for path, _ in seen[0]} >= {path for path, _ in before}
    assert {threads for _, threads in seen[0]} == {1}
    assert after == before


def test_split_form_meets_the_riccati_optimum():
    """Projecting Â out of the bounded-real LMI (two principal sub-LMIs, Â formed after in
    closed form; the engine's first start) is exact: on the seeded plants where that solve
    ends "optimal" (unscaled, one start: half of them end only optimal_inaccurate, whose
    objective carries no such accuracy) γ_min is the H∞ optimum that SLICOT's Riccati
    search brackets (γ* its upper end, within rtol 1e-4 of the optimum), and on every
    plant the controller, with the closed-form Â, stabilizes the loop at a norm
    recomputed by ab13dd that meets its own γ_min up to the back-off and is no smaller
    than the optimum."""
    from sysid.controllers.lmi import lmi_hinf

    solved = 0
    for seed in range(8):
        P, nm, nc = seeded_regular_plant(seed)
        gstar = hinfsyn(P, nm, nc, method="riccati").gamma_design
        K, _, diag = lmi_hinf(P, nm, nc, scale=False, reference=False)
        assert diag.balance_history.startswith("plain eq=off pass 0"), seed  # the first start
        g, margin, _ = closed_loop_check(P, K, nm, nc)
        assert margin < 0, seed
        assert gstar * (1 - 1.1e-4) <= g <= diag.gamma_min * 1.005 * (1 + 1e-6), seed
        if diag.status == "optimal":
            solved += 1
            assert gstar * (1 - 1.1e-4) <= diag.gamma_min <= gstar * (1 + 1e-5), seed
    assert solved >= 2, solved  # 5 of the 8 on the Haswell kernel (measured)


#: Clarabel settings that make the first start's quick attempt (no iterative refinement,
#: tolerances 1e-8, at most 40 iterations) the full solve: refinement on, the full solve's
#: tolerances and iteration cap.
FULL_FIRST = {"iterative_refinement_enable": True, "max_iter": 500, "tol_gap_abs": 1e-9,
              "tol_gap_rel": 1e-9, "tol_feas": 1e-9}


def _first_start(seed: int, **opts):
    """lmi_hinf on seeded_regular_plant(seed) in its own coordinates, without the Riccati
    reference: one start (the first, with the quick attempt) where it gives a controller.
    The plant, K and the diagnostics."""
    from sysid.controllers.lmi import lmi_hinf

    P, nm, nc = seeded_regular_plant(seed)
    K, _, diag = lmi_hinf(P, nm, nc, scale=False, reference=False, **opts)
    return P, nm, nc, K, diag


class _Recording:
    """Clarabel's solver, recording (iterative refinement on?, status) of every solve;
    ``force`` rewrites the status of the solves without refinement (the quick ones),
    ``force_full`` that of the others."""

    def __init__(self, real, calls, force=None, force_full=None):
        self.real, self.calls, self.force = real, calls, {False: force, True: force_full}

    def __call__(self, P, q, A, b, cones, settings):
        solver, calls = self.real(P, q, A, b, cones, settings), self.calls
        refine = settings.iterative_refinement_enable
        force = self.force[bool(refine)]

        class Solve:
            def solve(self):
                sol = solver.solve()
                status = force if force is not None else str(sol.status)
                calls.append((refine, status))
                return type("Solution", (), {"status": status, "x": sol.x})()
        return Solve()


def test_the_quick_attempt_agrees_with_the_full_solve(monkeypatch):
    """The first start's quick attempt (no iterative refinement, tolerances 1e-8) is kept
    only "Solved" and with a controller that meets its γ_min up to the back-off — then it
    is the run's only solve; where it is kept, its γ_min agrees with the full solve's
    (1e-9, refinement on) to 1e-5 relative, the agreement of two Clarabel optima of the
    same LMIs at these tolerances; where it is not, the full γ-min solve follows."""
    import clarabel

    real = clarabel.DefaultSolver
    kept = 0
    for seed in range(8):
        calls = []
        monkeypatch.setattr(clarabel, "DefaultSolver", _Recording(real, calls))
        quick = _first_start(seed)[-1]
        n_quick = len(calls)
        full = _first_start(seed, solver_opts=FULL_FIRST)[-1]
        assert all(refine for refine, _ in calls[n_quick:]), (seed, calls)
        if calls[0] == (False, "Solved") and n_quick == 1:
            kept += 1
            if full.status == "optimal":
                np.testing.assert_allclose(quick.gamma_min, full.gamma_min, rtol=1e-5)
        else:  # not kept: the full γ-min solve followed, with refinement
            assert any(refine for refine, _ in calls[1:n_quick]), (seed, calls)
    assert kept >= 2, kept  # 5 of the 8 on the Haswell kernel, 3 on Sandybridge (measured)


def test_a_quick_solve_is_kept_only_solved_and_verified(monkeypatch):
    """A quick solve that ends AlmostSolved, or whose controller misses γ_min by more than
    the back-off, is dropped: the γ-min solve is run again in full, and its result is the
    one of a run whose first attempt is the full solve. Where the full solves then all
    fail, no controller is left: the dropped quick one is never returned."""
    import clarabel

    from sysid.controllers import lft

    real, real_check = clarabel.DefaultSolver, lft.closed_loop_check
    seed = 0
    reference = _first_start(seed, solver_opts=FULL_FIRST)[-1]
    calls = []
    monkeypatch.setattr(clarabel, "DefaultSolver",
                        _Recording(real, calls, force="AlmostSolved"))
    res = _first_start(seed)[-1]
    assert calls[0] == (False, "AlmostSolved") and calls[1][0] is True
    np.testing.assert_allclose(res.gamma_min, reference.gamma_min, rtol=1e-12)

    verified = []

    def miss_first(P, K, nmeas, ncon, **kw):  # the quick solution's controller "misses"
        verified.append(K)
        if len(verified) == 1:
            return np.inf, 1.0, np.zeros(0, complex)
        return real_check(P, K, nmeas, ncon, **kw)

    calls.clear()
    monkeypatch.setattr(clarabel, "DefaultSolver", _Recording(real, calls))
    monkeypatch.setattr(lft, "closed_loop_check", miss_first)
    P, nm, nc, K, res = _first_start(seed)
    assert calls[0] == (False, "Solved") and calls[1][0] is True
    np.testing.assert_allclose(res.gamma_min, reference.gamma_min, rtol=1e-12)
    g, margin, _ = real_check(P, K, nm, nc)
    assert margin < 0 and g <= res.gamma_min * 1.005 * (1 + 1e-6)

    # the full solves all fail after such a quick one: no pass gives a controller
    calls.clear()
    verified.clear()
    monkeypatch.setattr(clarabel, "DefaultSolver",
                        _Recording(real, calls, force_full="NumericalError"))
    with pytest.raises(InfeasibleError, match="no pass gave a stabilizing controller"):
        _first_start(seed)
    assert calls[0] == (False, "Solved") and all(refine for refine, _ in calls[1:])


def test_a_failed_solve_is_not_retried_with_the_same_settings(monkeypatch):
    """The retries after a failed solve skip an attempt whose settings equal a failed
    one's (the same iterates, the same failure), but not one after a solve that could not
    run at all. Clarabel ends every solve in NumericalError here, so lmi_hinf (one
    coordinate system: 2 equilibrations × 3 bounds on X, Y = 6 starts) tries every
    attempt of every start and raises."""
    import clarabel

    from sysid.controllers.lmi import FALLBACK_BOUNDS, lmi_hinf

    calls = []

    class Failing:  # Clarabel's solver, ending every solve in NumericalError
        def __init__(self, P, q, A, b, cones, settings):
            calls.append((settings.direct_solve_method, settings.tol_feas,
                          settings.iterative_refinement_enable))
            if settings.direct_solve_method == "missing":
                raise RuntimeError("linear solver 'missing' not built in")

        def solve(self):
            return type("Solution", (), {"status": "NumericalError", "x": []})()

    monkeypatch.setattr(clarabel, "DefaultSolver", Failing)
    n_starts = 2 * (1 + len(FALLBACK_BOUNDS))
    with pytest.raises(InfeasibleError, match="NumericalError"):
        lmi_hinf(ex211(), 1, 1, scale=False, reference=False)
    # the first start: the quick attempt (no iterative refinement), then the full solve
    # with faer and chordal decomposition off; its fallbacks differ from it: all run
    assert calls[0][2] is False
    assert calls[1:4] == [("faer", 1e-9, True), ("qdldl", 1e-9, True), ("qdldl", 1e-7, True)]
    # the later starts' settings (Clarabel's own linear solver choice, chordal on) override
    # the fallbacks' solver: the first fallback, the same tolerances with chordal on, would
    # repeat the failed solve; the second, looser, runs
    assert calls[4:] == [("auto", 1e-9, True), ("auto", 1e-7, True)] * (n_starts - 1)
    # a solver that raised has not failed on the iterates: the same settings run again
    calls.clear()
    with pytest.raises(InfeasibleError, match="not built in"):
        lmi_hinf(ex211(), 1, 1, scale=False, reference=False,
                 solver_opts={"direct_solve_method": "missing"})
    assert [c[:2] for c in calls] == (
        [("missing", 1e-8), ("missing", 1e-9), ("missing", 1e-9), ("missing", 1e-7)]
        + [("missing", 1e-9), ("missing", 1e-9), ("missing", 1e-7)] * (n_starts - 1))


@pytest.mark.parametrize("kwargs", [
    {"backof": 0.01},                       # no such option
    {"region_form": "circle"},
    {"backoff": -0.1},
    {"gamma_max": 0.0},
    {"strict": float("nan")},
    {"bound": -1.0},
    {"balance_passes": 1.5},
    {"freq_scale": -300.0},
    {"solver_opts": ["max_iter", 10]},
    {"options": {"backoff": 0.01}},         # not an LmiOptions
])
def test_lmi_rejects_bad_options(kwargs):
    """Every bad option is a ParameterError raised before any solve, naming the option."""
    from sysid.controllers.lmi import lmi_hinf
    from sysid.errors import ParameterError

    with pytest.raises(ParameterError, match=next(iter(kwargs)).rstrip("f")):
        lmi_hinf(ex211(), 1, 1, **kwargs)


@pytest.mark.parametrize("nmeas, ncon, bad", [(0, 1, "nmeas"), (1, 0, "ncon"), (3, 1, "nmeas"),
                                              (1, 2, "ncon"), (1.0, 1, "nmeas"),
                                              (True, 1, "nmeas")])
def test_lmi_rejects_bad_channel_counts(nmeas, ncon, bad):
    """Ex. 2.11 has 3 outputs and 2 inputs: a measurement or control count outside
    [1, outputs − 1] / [1, inputs − 1], or not an integer, is a ParameterError."""
    from sysid.controllers.lmi import lmi_hinf
    from sysid.errors import ParameterError

    with pytest.raises(ParameterError, match=bad):
        lmi_hinf(ex211(), nmeas, ncon)


def test_lmi_rejects_a_discrete_plant_and_a_bad_region():
    from sysid.controllers.lmi import lmi_hinf
    from sysid.errors import ParameterError

    P = ex211()
    with pytest.raises(ParameterError, match="continuous"):
        lmi_hinf(control.c2d(P, 0.01), 1, 1)
    with pytest.raises(ParameterError, match="region"):
        lmi_hinf(P, 1, 1, region=1e-3)


def test_lmi_options_object_and_keywords_agree():
    """An LmiOptions object and the same options as keywords pose the same problem: the
    same γ, bit for bit; the options object is left unchanged by the keywords."""
    from sysid.controllers.lmi import LmiOptions, lmi_hinf

    P = ex211()
    base = LmiOptions(balance_passes=1, reference=False)
    _, g_obj, d_obj = lmi_hinf(P, 1, 1, options=base)
    _, g_kw, d_kw = lmi_hinf(P, 1, 1, balance_passes=1, reference=False)
    _, g_mixed, _ = lmi_hinf(P, 1, 1, options=LmiOptions(balance_passes=6), balance_passes=1,
                             reference=False)
    assert g_obj == g_kw == g_mixed
    assert d_obj.balance_history == d_kw.balance_history and "gamma_riccati" not in d_obj
    assert base.balance_passes == 1 and LmiOptions().balance_passes == 6
    with pytest.raises(AttributeError):
        d_obj.gamma_min = 0.0
