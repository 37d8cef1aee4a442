"""hinfsyn engines against SLICOT on Skogestad & Postlethwaite Ex. 2.11 and Ex. 3.8."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sysid.controllers.hinf import Disc, closed_loop_check, hinfsyn
from sysid.errors import InfeasibleError

control = pytest.importorskip("control")


def ex211():
    s = control.tf("s")
    g = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(g, (s / 1.5 + 10) / (s + 1e-3), control.tf(1, 1))


def ex38(wb1, wb2):
    G = control.ss(control.tf([[[1], [1]], [[2, 1], [2]]], [[[0.2, 1.2, 1]] * 2] * 2))
    W1 = control.append(control.ss(control.tf([1 / 1.5, wb1], [1, 1e-4 * wb1])),
                        control.ss(control.tf([1 / 1.5, wb2], [1, 1e-4 * wb2])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(G, W1, control.ss([], [], [], np.eye(2)))


# (plant factory, nmeas, ncon, published SLICOT gamma)
CASES = {
    "ex2.11": (ex211, 1, 1, 1.365925),
    "ex3.8a": (lambda: ex38(0.25, 0.25), 2, 2, 2.7955),
    "ex3.8b": (lambda: ex38(0.25, 25), 2, 2, 2.9162),
    "ex3.8c": (lambda: ex38(25, 0.25), 2, 2, 6.7228),
}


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


def random_regular_plant(seed: int):
    """A seeded plant of 2–15 states meeting the standard H∞ assumptions generically.

    D12 of full column rank, D21 of full row rank, (A, B2) and (C2, A) generic (so
    stabilizable and detectable), a few unstable poles, D11 ≠ 0, D22 = 0. A draw whose
    Riccati γ* exceeds 1e3 (an unstable mode nearly uncontrollable or unobservable: the
    edge of regularity, measured γ* 2.6e3 and 6.3e3 on two of the first 34) is replaced by
    the next draw of the same generator, so every seed still names one plant.
    Returns (P, nmeas, ncon).
    """
    rng = np.random.default_rng(seed)
    n = 2 + seed % 14
    while True:
        nu, ny = rng.integers(1, 3, size=2)
        nw, nz = ny + rng.integers(1, 3), nu + rng.integers(1, 3)
        A = rng.standard_normal((n, n)) / np.sqrt(n) - 0.5 * np.eye(n)
        B = rng.standard_normal((n, nw + nu))
        C = rng.standard_normal((nz + ny, n))
        D = np.zeros((nz + ny, nw + nu))
        D[:nz, :nw] = 0.1 * rng.standard_normal((nz, nw))
        D[:nz, nw:] = np.vstack([np.eye(nu), 0.3 * rng.standard_normal((nz - nu, nu))])
        D[nz:, :nw] = np.hstack([0.3 * rng.standard_normal((ny, nw - ny)), np.eye(ny)])
        P = control.ss(A, B, C, D)
        if hinfsyn(P, int(ny), int(nu), method="riccati").gamma_achieved <= 1e3:
            return P, int(ny), int(nu)


RANDOM_SEEDS = range(34)


@pytest.mark.slow
def test_lmi_within_one_percent_on_random_plants():
    """34 seeded regular plants: the LMI engine returns a verified controller on every one
    (a solver error or a destabilizing reconstruction raises in hinfsyn), within 1 % of
    the smallest verified Riccati norm, and a verified norm is never below the other."""
    excess = []
    for seed in RANDOM_SEEDS:
        P, nm, nc = random_regular_plant(seed)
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
def test_lmi_with_the_disc_on_the_ffb_plant():
    """The paper's problem: regularized FFb eq. 16 with |1 + hλ| ≤ 1, h = 1 ms, default
    options. Every unbounded start fails in Clarabel (the near-optimal X, Y are unbounded,
    docs/hinf-reproduction.md); the engine bounds X, Y and returns a verified controller,
    never below the Riccati γ* of the same disc problem, poles in the disc, and an accuracy
    warning exactly when the excess exceeds the stated 1 %. The excess itself moves with
    the BLAS kernel (measured +1.11 % Haswell, +2.00 % Sandybridge, bound 1e6 not
    saturated): the 5 % asserted is a regression bound, not the engine's accuracy here."""
    from sysid.controllers.augmentation import Regularization, generalized_plant
    from sysid.controllers.lmi import FALLBACK_BOUNDS, GAMMA_RTOL, LmiAccuracyWarning
    from sysid.controllers.weights import paper_weights
    from sysid.system.presets import FFB

    P = generalized_plant(FFB, paper_weights("ffb"), regularization=Regularization())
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
