"""Robust stability over J_arm (eq. 19): the classical FFb loop fails at the eq. 4 bound."""

from __future__ import annotations

import numpy as np

from sysid.robustness import arm_inertia_sweep, driver_port_root_locus
from sysid.system.presets import FFB, FFB_GAINS


def _classical_filtered_pid(params, gains):
    """β0/s + β1 + β2 s on the error with θp,ref derivative ideal -> as a PI-D state space
    with ωp measured: u = β0 ∫e + β1 e + β2 (0 - ωp) (β3 = 0, reference derivative 0)."""
    A = np.zeros((1, 1))
    B = np.array([[1.0, -1.0, 0.0, 0.0]])
    C = np.array([[gains["beta0"]]])
    D = np.array([[gains["beta1"], -gains["beta1"], -gains["beta2"], 0.0]])
    return A, B, C, D


def test_eq4_bound_reproduced_by_the_sweep():
    """PID without β3 on FFb: eq. (4) gives J_arm,max = (b_s+b_p+β2 i)/β0·β1 − J_s − J_p."""
    g = dict(FFB_GAINS)
    p = FFB
    bound = (p.b_s + p.b_p + g["beta2"] * p.i_mot) * g["beta1"] / g["beta0"] - p.J_s - p.J_p
    k = _classical_filtered_pid(p, g)
    sw = arm_inertia_sweep(p, k, J_arm=np.array([0.0, 0.9 * bound, 1.1 * bound]),
                           include_limit=False)
    assert sw.max_real[0] < 0 and sw.max_real[1] < 0
    assert sw.max_real[2] > 0
    assert sw.stable_up_to == 0.9 * bound


def test_root_locus_shapes():
    k = _classical_filtered_pid(FFB, FFB_GAINS)
    rl = driver_port_root_locus(FFB, k, J_arm=np.array([0.0, 0.1]))
    assert rl["poles"].shape == (3, 5)
    assert np.isinf(rl["J_arm"][-1])
    np.testing.assert_allclose(rl["poles"][-1][np.abs(rl["poles"][-1]) < 1e-12], 0.0)
