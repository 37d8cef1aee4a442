"""Structured fixed-order K0: modal parametrization, exact gradients, tracking constraint."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.controllers.structured import (
    J_ARM_CONSTRAINT,
    EpigraphObjective,
    LoopMaps,
    ModalForm,
    TrackingPeak,
    into_disc,
    partitioned_response,
)
from sysid.controllers.weights import tuned_weights
from sysid.system.loops import closed_loop_p
from sysid.system.presets import FFB

H = 1e-3


def _random_k0(rng, n_complex, n_real):
    """A stable K0 with the given pole structure in a random basis."""
    n = 2 * n_complex + n_real
    A = np.zeros((n, n))
    k = 0
    for _ in range(n_complex):
        sg, om = -rng.uniform(1, 50), rng.uniform(1, 30)
        A[k:k + 2, k:k + 2] = [[sg, om], [-om, sg]]
        k += 2
    for _ in range(n_real):
        A[k, k] = -rng.uniform(0.5, 1500)
        k += 1
    T = rng.normal(size=(n, n))
    return (T @ A @ np.linalg.inv(T), rng.normal(size=(n, 3)), rng.normal(size=(1, n)),
            rng.normal(size=(1, 3)))


def _resp(A, B, C, D, s):
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(si * np.eye(n) - A, B) + D)[0] for si in s])


@pytest.mark.parametrize("nc, nr", [(2, 1), (1, 3), (0, 5)])
def test_modal_form_roundtrip(nc, nr):
    rng = np.random.default_rng(nc * 10 + nr)
    K = _random_k0(rng, nc, nr)
    form = ModalForm(nc, nr)
    theta = form.from_statespace(*K, H)
    s = 2j * np.pi * np.geomspace(0.01, 300, 40)
    ref = _resp(*K, s)
    np.testing.assert_allclose(_resp(*form.matrices(theta), s), ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(form.response(theta, s)[0], ref, rtol=1e-9, atol=1e-12)
    assert theta.size == form.size


def test_response_gradient_against_finite_differences():
    rng = np.random.default_rng(3)
    form = ModalForm(2, 1)
    theta = form.from_statespace(*_random_k0(rng, 2, 1), H)
    s = 2j * np.pi * np.geomspace(0.01, 300, 30)
    K, dK = form.response(theta, s, grad=True)
    for i in range(form.size):
        step = 1e-6 * max(1.0, abs(theta[i]))
        t2 = theta.copy()
        t2[i] += step
        fd = (form.response(t2, s)[0] - K) / step
        np.testing.assert_allclose(dK[:, :, i], fd, rtol=1e-4, atol=1e-6 * np.abs(K).max())


def test_disc_margin_and_projection():
    lam_in = complex(-3.0, 40.0)         # |1 + hλ| < 1
    assert into_disc(lam_in, H) == lam_in
    for lam in (complex(5.0, 10.0), complex(-100.0, 1200.0), complex(-3000.0, 0.0)):
        moved = into_disc(lam, H)
        assert abs(1 + H * moved) < 1
    form = ModalForm(1, 0)
    for sg, om in ((-3.0, 40.0), (-1.0, 60.0)):
        theta = np.array([np.log(-sg), np.log(om), 0, 0, 0, 0, 0, 0, 0, 0, 0])
        g = form.disc_margin(theta, H)[0]
        assert (g > 0) == (abs(1 + H * complex(sg, om)) < 1)


def test_constraint_jacobian_against_finite_differences():
    """σ̄ on the grid, loop eigenvalues over J_arm, ZOH moduli, disc: exact gradients."""
    from sysid.controllers.augmentation import generalized_plant

    w = tuned_weights("ffb")
    rng = np.random.default_rng(7)
    form = ModalForm(1, 3)
    theta = form.from_statespace(*_random_k0(rng, 1, 3), H)
    s = 2j * np.pi * np.geomspace(0.01, 300, 40)
    P0 = generalized_plant(FFB, w)
    p_grid = np.array([1 / (FFB.J_s + j) for j in J_ARM_CONSTRAINT[:4]] + [0.0])
    obj = EpigraphObjective(form, s, partitioned_response(P0, s, 3, 1),
                            LoopMaps(FFB, w.T_f, H, p_grid), H, np.ones(form.size), 1e-6, 3, 1e-3)
    y = np.append(theta, 3.0)
    c0, J = obj.c(y).copy(), obj.dc(y).copy()
    for i in range(form.size):
        y2 = y.copy()
        y2[i] += 1e-7 * max(1.0, abs(y[i]))
        fd = (obj.c(y2) - c0) / (y2[i] - y[i])
        np.testing.assert_allclose(J[:, i], fd, rtol=2e-3, atol=2e-4 * np.abs(J).max())


@pytest.mark.parametrize("nc, nr", [(1, 3), (2, 1)])
def test_closed_loop_derivative_against_finite_differences(nc, nr):
    """LoopMaps.d_cl_all against central differences of A'_cl(p) of eq. (19), built by
    sysid.system.loops.closed_loop_p from the implementable controller of K0(θ), at every
    p of a J_arm grid and at p → 0: the offsets of the plant, K0, integrator and W_f
    blocks agree with the loop's own state order."""
    from types import SimpleNamespace

    from sysid.controllers.reduction import implementable

    w = tuned_weights("ffb")
    rng = np.random.default_rng(5 + nc)
    form = ModalForm(nc, nr)
    theta = form.from_statespace(*_random_k0(rng, nc, nr), H)
    p_grid = np.array([1 / (FFB.J_s + j) for j in (0.0, 0.057, 1.0)] + [0.0])
    loop = LoopMaps(FFB, w.T_f, H, p_grid)

    def a_cl(th, p):
        A, B, C, D = form.matrices(th)
        K = implementable(SimpleNamespace(A=A, B=B, C=C, D=D, nstates=A.shape[0]), w.T_f)
        return closed_loop_p(FFB, K, p).A

    dcl = loop.d_cl_all(*form.matrix_derivatives(theta))
    assert dcl.shape == (form.size, 4 + form.order + 2, 4 + form.order + 2)
    for p in p_grid:
        for i in range(form.size):
            step = 1e-6 * max(1.0, abs(theta[i]))
            tp, tm = theta.copy(), theta.copy()
            tp[i] += step
            tm[i] -= step
            fd = (a_cl(tp, p) - a_cl(tm, p)) / (2 * step)
            scale = max(np.abs(fd).max(), np.abs(dcl[i]).max(), 1.0)
            np.testing.assert_allclose(dcl[i], fd, rtol=1e-6, atol=1e-7 * scale,
                                       err_msg=f"p = {p}, parameter {i}")


def test_tracking_peak_against_state_space_loop():
    """|θp/θp,ref| of TrackingPeak equals the loop of sysid.system.loops (eq. 19)."""
    from types import SimpleNamespace

    from sysid.controllers.reduction import implementable

    w = tuned_weights("ffb")
    rng = np.random.default_rng(11)
    form = ModalForm(1, 3)
    theta = form.from_statespace(*_random_k0(rng, 1, 3), H)
    s = 2j * np.pi * np.geomspace(0.1, 100, 60)
    K, dK = form.response(theta, s, grad=True)
    tp = TrackingPeak(FFB, w.T_f, s, 1.4, (0.0, 0.057), sharpness=1e9)
    vals, _ = tp(theta, K, dK)
    A, B, C, D = form.matrices(theta)
    impl = implementable(SimpleNamespace(A=A, B=B, C=C, D=D, nstates=A.shape[0]), w.T_f)
    for J_arm, v in zip((0.0, 0.057), vals, strict=True):
        Acl, Bcl, Ccl, _ = closed_loop_p(FFB, impl, 1.0 / (FFB.J_s + J_arm)).tracking_matrices()
        n = Acl.shape[0]
        T = [(Ccl @ np.linalg.solve(si * np.eye(n) - Acl, Bcl))[0, 0] for si in s]
        np.testing.assert_allclose(v, np.max(np.abs(T)), rtol=1e-9)


def test_impossible_constraints_raise_instead_of_returning():
    """A tracking peak below the DC gain (|T| → 1 at 0.1 Hz) cannot be met: a typed
    error, never a controller."""
    from sysid.controllers.structured import structured_hinf
    from sysid.controllers.synthesis import default_hinf_synthesis
    from sysid.errors import InfeasibleError

    r = default_hinf_synthesis("ffb")
    with pytest.raises(InfeasibleError):
        structured_hinf(FFB, tuned_weights("ffb"), r.K0_reduced, tracking_peak=0.5,
                        restarts=2, maxiter=20)


def test_input_sensitivity_against_the_loop_gain_of_sysid_analysis():
    """1/(1 + L) of the constraint equals the plant-input loop gain of sysid.analysis, and
    its gradient matches finite differences."""
    from types import SimpleNamespace

    from sysid import analysis
    from sysid.controllers.reduction import implementable
    from sysid.controllers.statespace import StateSpaceController
    from sysid.system.model import SteeringModel

    w = tuned_weights("ffb")
    rng = np.random.default_rng(5)
    form = ModalForm(1, 3)
    theta = form.from_statespace(*_random_k0(rng, 1, 3), H)
    sp = TrackingPeak(FFB, w.T_f, None, 2.0, (0.0, 0.057), form=form, n_points=200,
                      quantity="input_sensitivity", sharpness=1e9)
    vals, grads = sp(theta, None, None)
    A, B, C, D = form.matrices(theta)
    impl = implementable(SimpleNamespace(A=A, B=B, C=C, D=D, nstates=A.shape[0]), w.T_f)
    ctrl = StateSpaceController(A=impl[0], B=impl[1], C=impl[2], D=impl[3])
    f = sp.s.imag / (2 * np.pi)
    for J_arm, v in zip((0.0, 0.057), vals, strict=True):
        L = analysis.plant_input_loop_gain(SteeringModel(FFB, J_arm=J_arm), ctrl, f)
        np.testing.assert_allclose(v, np.max(np.abs(1 / (1 + L))), rtol=1e-9)
    soft = TrackingPeak(FFB, w.T_f, None, 2.0, (0.0, 0.057), form=form, n_points=200,
                        quantity="input_sensitivity")
    v0, g0 = soft(theta, None, None)
    for i in range(form.size):
        t2 = theta.copy()
        t2[i] += 1e-6 * max(1.0, abs(theta[i]))
        fd = (soft(t2, None, None)[0] - v0) / (t2[i] - theta[i])
        np.testing.assert_allclose(g0[:, i], fd, rtol=1e-3, atol=1e-6 * np.abs(g0).max())
