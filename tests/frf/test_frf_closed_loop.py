"""frf.closed_loop: indirect and joint input-output plant FRFs under feedback (tier a, c)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import GridMismatchError, ShapeError

FS = 1000.0
NPERSEG = 2048
J, B, K = 0.01, 0.1, 10.0  # pinion-like inertia on a spring: resonance near 5 Hz
KP, KD, TAU = 20.0, 0.5, 1.0 / (2 * np.pi * 50.0)


def _plant():
    """ZOH discretization of theta/M and omega/M = s theta/M; common denominator A."""
    a_c = np.array([[0.0, 1.0], [-K / J, -B / J]])
    b_c = np.array([[0.0], [1.0 / J]])
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a_c, b_c, np.eye(2), np.zeros((2, 1))),
                                                   1.0 / FS, method="zoh")
    num, den = scipy.signal.ss2tf(ad, bd, cd, dd)
    return num[0], num[1], den


def _lfilter(num, den, x):
    return scipy.signal.lfilter(num, den, x)


def _true(num, den, f):
    return scipy.signal.freqz(num, den, worN=f, fs=FS)[1]


@pytest.fixture(scope="module")
def siso_loop():
    """u = KP r - (KP + KD D(z)) y_m, D a filtered derivative on the feedback path only;
    y_m = theta + n (measurement noise)."""
    b_th, _, a = _plant()
    dn, dd = scipy.signal.bilinear([1.0, 0.0], [TAU, 1.0], FS)
    cn, cd = KP * dd + KD * dn, dd  # C_y = cn / cd, C_r = KP
    den = np.convolve(a, cd) + np.convolve(b_th, cn)
    assert np.abs(np.roots(den)).max() < 1.0  # the loop is stable
    rng = np.random.default_rng(0)
    n_samples = 200_000
    r = 0.05 * rng.standard_normal(n_samples)
    noise = 0.002 * rng.standard_normal(n_samples)
    u = _lfilter(KP * np.convolve(a, cd), den, r) - _lfilter(np.convolve(a, cn), den, noise)
    y = _lfilter(b_th, a, u) + noise
    return dict(r=r, u=u, y=y, b=b_th, a=a, cn=cn, cd=cd)


def _coverage(h, g, sel):
    err = np.abs(h.response[0, 0] - g)[sel]
    return np.mean(err <= 2 * h.response_std[0, 0][sel]), np.median(err / np.abs(g[sel]))


@pytest.mark.slow
def test_direct_h1_is_biased_and_indirect_and_joint_io_are_not(siso_loop):
    control = pytest.importorskip("control")
    s = siso_loop
    direct = frf.estimate(s["u"], s["y"], FS, nperseg=NPERSEG)
    c_y = control.tf(s["cn"], s["cd"], 1.0 / FS)  # the controller as a python-control system
    ind = frf.closed_loop.indirect(s["r"], s["y"], FS, C_r=KP, C_y=c_y, nperseg=NPERSEG,
                                   output_names=["theta_p"], input_name="M_mot")
    jio = frf.closed_loop.joint_io(s["r"], s["u"], s["y"], FS, nperseg=NPERSEG,
                                   output_names=["theta_p"], input_name="M_mot")
    f = direct.freq_hz
    g = _true(s["b"], s["a"], f)
    sel = (f > 0.5) & (f < 80.0)
    cov_d, err_d = _coverage(direct, g, sel)
    cov_i, err_i = _coverage(ind, g, sel)
    cov_j, err_j = _coverage(jio, g, sel)
    assert cov_i >= 0.95 and cov_j >= 0.95
    assert cov_d < 0.5  # the direct estimate's own bound does not cover the truth
    assert err_d > 3 * max(err_i, err_j)
    # the bias is the one feedback predicts (white r and n of variances var_r, var_n):
    # H1 = G - conj(C_y) var_n / (S (|C_r|^2 var_r + |C_y|^2 var_n)), S = 1 / (1 + G C_y)
    cy = np.squeeze(c_y.frequency_response(2 * np.pi * f).complex)
    var_r, var_n = 0.05**2, 0.002**2
    h1_theory = g - np.conj(cy) * var_n * (1 + g * cy) / (KP**2 * var_r + np.abs(cy) ** 2 * var_n)
    rel = np.abs(direct.response[0, 0] / h1_theory - 1)[sel]
    assert np.median(rel) < 0.05
    assert ind.input_names == ("M_mot",) and ind.estimator == "indirect"
    assert jio.estimator == "joint_io" and jio.output_names == ("theta_p",)


def test_controller_as_arrays_on_the_grid_gives_same_result(siso_loop):
    control = pytest.importorskip("control")
    s = siso_loop
    f = np.fft.rfftfreq(NPERSEG, 1.0 / FS)
    c_y = control.tf(s["cn"], s["cd"], 1.0 / FS)
    arr = np.squeeze(c_y.frequency_response(2 * np.pi * f).complex)
    a = frf.closed_loop.indirect(s["r"], s["y"], FS, C_r=KP, C_y=c_y, nperseg=NPERSEG)
    b = frf.closed_loop.indirect(s["r"], s["y"], FS, C_r=np.full(f.size, KP), C_y=arr,
                                 nperseg=NPERSEG)
    c = frf.closed_loop.indirect(s["r"], s["y"], FS, C_r=KP, nperseg=NPERSEG,
                                 C_y=lambda fr: np.interp(fr, f, arr.real)
                                 + 1j * np.interp(fr, f, arr.imag))
    np.testing.assert_allclose(b.response, a.response, rtol=1e-12, equal_nan=True)
    np.testing.assert_allclose(c.response, a.response, rtol=1e-12, equal_nan=True)
    with pytest.raises(GridMismatchError, match="grid"):
        frf.closed_loop.indirect(s["r"], s["y"], FS, C_r=KP, C_y=arr[:-1], nperseg=NPERSEG)


def test_indirect_formula_by_hand():
    """Static plant G = 2, u = C_r r - C_y y with C_r = 3, C_y = 5: T = 6 / 11 exactly."""
    f = np.array([1.0, 2.0, 3.0])
    t = frf.FRF(f, np.full(3, 6.0 / 11.0), response_variance=np.full((1, 1, 3), 1e-4))
    g = frf.closed_loop.indirect_from_frf(t, 3.0, 5.0)
    np.testing.assert_allclose(g.response, 2.0, rtol=1e-14)
    # var G = |C_r|^2 / |C_r - C_y T|^4 var T
    np.testing.assert_allclose(g.response_variance, 9.0 / (3.0 - 30.0 / 11.0) ** 4 * 1e-4,
                               rtol=1e-12)
    # multi-output: G = [2, 7], C_y = [5, 1], C_r = 3: T_i = G_i C_r / (1 + 5*2 + 1*7)
    tt = frf.FRF(f, np.array([[[6.0 / 18] * 3], [[21.0 / 18] * 3]]))
    gg = frf.closed_loop.indirect_from_frf(tt, 3.0, [5.0, 1.0])
    np.testing.assert_allclose(gg.response[:, 0, 0], [2.0, 7.0], rtol=1e-14)
    with pytest.raises(ShapeError, match="column"):
        frf.closed_loop.indirect_from_frf(tt, 3.0, np.ones((3, 3)))


@pytest.mark.slow
def test_multi_output_indirect_with_filter_on_omega_only():
    """y = [theta_p, omega_p]; u = KP (r - theta_m) - KD F(z) omega_m with F a low-pass
    on the measured speed only (the FFb rig): C_r = KP, C_y = [KP, KD F]."""
    b_th, b_om, a = _plant()
    fn, fd = scipy.signal.bilinear([1.0], [TAU, 1.0], FS)
    den = np.convolve(a, fd) + KP * np.convolve(b_th, fd) + KD * np.convolve(b_om, fn)
    assert np.abs(np.roots(den)).max() < 1.0
    rng = np.random.default_rng(1)
    n_samples = 200_000
    r = 0.05 * rng.standard_normal(n_samples)
    n_th = 0.002 * rng.standard_normal(n_samples)
    n_om = 1.0 * rng.standard_normal(n_samples)
    u = (_lfilter(KP * np.convolve(a, fd), den, r) - _lfilter(KP * np.convolve(a, fd), den, n_th)
         - _lfilter(KD * np.convolve(a, fn), den, n_om))
    y = np.column_stack([_lfilter(b_th, a, u) + n_th, _lfilter(b_om, a, u) + n_om])
    f = np.fft.rfftfreq(NPERSEG, 1.0 / FS)
    filt = scipy.signal.freqz(fn, fd, worN=f, fs=FS)[1]
    ind = frf.closed_loop.indirect(r, y, FS, C_r=KP, C_y=np.vstack([np.full(f.size, KP),
                                   KD * filt]), nperseg=NPERSEG,
                                   output_names=["theta_p", "omega_p"])
    jio = frf.closed_loop.joint_io(r, u, y, FS, nperseg=NPERSEG,
                                   output_names=["theta_p", "omega_p"])
    direct = frf.estimate(u, y, FS, nperseg=NPERSEG)
    sel = (f > 0.5) & (f < 80.0)
    for i, num in enumerate((b_th, b_om)):
        g = _true(num, a, f)
        for h in (ind, jio):
            err = np.abs(h.response[i, 0] - g)[sel]
            assert np.mean(err <= 2 * h.response_std[i, 0][sel]) >= 0.95
        if i == 1:  # omega_p, whose noise is fed back (through F), is visibly biased
            err_d = np.abs(direct.response[i, 0] - g)[sel]
            assert np.mean(err_d <= 2 * direct.response_std[i, 0][sel]) < 0.5
    # the common divisor C_r - C_y T is the input sensitivity u / r, seen by joint I/O
    t = frf.estimate(r, np.column_stack([u, y]), FS, nperseg=NPERSEG)
    d = KP - (KP * t.response[1, 0] + KD * filt * t.response[2, 0])
    np.testing.assert_allclose(np.median(np.abs(d[sel] / t.response[0, 0][sel] - 1)), 0.0,
                               atol=0.02)
