"""hinfsyn engines against SLICOT on Skogestad & Postlethwaite Ex. 2.11 and Ex. 3.8 and
Scherer, Gahinet & Chilali (1997) Ex. 7 (plants from :mod:`sysid.controllers.examples`)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sysid.controllers.examples import TEXTBOOK, seeded_regular_plant, skogestad_ex211
from sysid.controllers.hinf import Disc, closed_loop_check, hinfsyn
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
    from sysid.controllers.hinf import lft_matrices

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
    options. Every unbounded start fails in Clarabel (the near-optimal X, Y are unbounded,
    docs/hinf-reproduction.md); the engine bounds X, Y and returns a verified controller,
    never below the Riccati γ* of the same disc problem, poles in the disc, and an accuracy
    warning exactly when the excess exceeds the stated 1 %. The excess itself moves with
    the BLAS kernel (measured +1.11 % Haswell, +2.00 % Sandybridge, bound 1e6 not
    saturated): the 5 % asserted is a regression bound, not the engine's accuracy here."""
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
