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
    make, nm, nc, ref = CASES[case]
    r = hinfsyn(make(), nm, nc, method="lmi")
    assert r.gamma_achieved <= r.gamma_design * (1 + 1e-3)
    assert abs(r.gamma_achieved / ref - 1) < 0.01
    assert abs(r.gamma_design / ref - 1) < 0.01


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
def test_lmi_frequency_scaling_solves_the_ffb_plant():
    """Regularized FFb eq. 16 without region: unscaled Clarabel fails; with ω0 = 300 rad/s
    the LMI returns a verified controller within 10 % of the Riccati γ*."""
    from sysid.controllers.augmentation import Regularization, generalized_plant
    from sysid.controllers.hinf import hinfsyn
    from sysid.controllers.weights import paper_weights
    from sysid.system.presets import FFB

    P = generalized_plant(FFB, paper_weights("ffb"), regularization=Regularization())
    P0 = generalized_plant(FFB, paper_weights("ffb"))
    ric = hinfsyn(P, 3, 1, method="riccati", check_plant=P0)
    res = hinfsyn(P, 3, 1, method="lmi", check_plant=P0, freq_scale=300.0, verify_rtol=1e-2)
    assert res.gamma_achieved >= ric.gamma_achieved * (1 - 1e-3)
    assert res.gamma_achieved <= 1.10 * ric.gamma_design
