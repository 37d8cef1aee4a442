"""The foreign rig's physics, checked against the paper's equations, not against itself.

The references are computed here from eq. (1)–(2) by hand (the Laplace transfer functions
G23, G33, G43), by a second implementation (``sysid.SteeringModel``), and by the exact
zero-order-hold discretization with a matrix exponential (scipy), which the rig does not use.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from scipy.linalg import expm

import sysid
from tests.foreign.simulator import (
    NOISE_RMS,
    TABLE_I,
    TABLE_II,
    Plant,
    ar1_noise,
    classical_matrices,
    classical_step,
    closed_loop_radius,
    held_map,
    simulate,
    simulate_open_loop,
    write_log,
)

FS = 1000.0


def hand_responses(p: dict, freq_hz: np.ndarray) -> np.ndarray:
    """G23, G33, G43 of eq. (1)–(2) solved by hand (free wheel, M_d = 0).

    With Z = c_tb + k_tb s, P_s = J_s s² + b_s s, P_p = J_p s² + b_p s: the wheel gives
    Θs = Z Θp/(P_s + Z), so M_tb = −Z P_s Θp/(P_s + Z) and the pinion
    Θp (P_p + Z P_s/(P_s + Z)) = i_mot U.
    """
    s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
    Z = p["c_tb"] + p["k_tb"] * s
    Ps = p["J_s"] * s**2 + p["b_s"] * s
    Pp = p["J_p"] * s**2 + p["b_p"] * s
    G23 = p["i_mot"] / (Pp + Z * Ps / (Ps + Z))
    return np.array([G23, s * G23, -Z * Ps / (Ps + Z) * G23])


def zoh_exact(plant: Plant, freq_hz: np.ndarray) -> np.ndarray:
    """θp, ωp, M_tb per held M_mot sample at 1 kHz: C (zI − e^{AT})⁻¹ B_d, B_d by expm."""
    A, B = plant.matrices()
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A, B[:, 0]
    E = expm(M / FS)
    Ad, Bd = E[:4, :4], E[:4, 4]
    C = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [plant.c_tb, plant.k_tb, -plant.c_tb, -plant.k_tb]])
    z = np.exp(2j * np.pi * np.asarray(freq_hz) / FS)
    return np.array([C @ np.linalg.solve(zk * np.eye(4) - Ad, Bd) for zk in z]).T


def test_tables_are_the_presets():
    for system, preset, gains in (("epas", sysid.presets.EPAS, sysid.presets.EPAS_GAINS),
                                  ("ffb", sysid.presets.FFB, sysid.presets.FFB_GAINS)):
        for name, value in TABLE_I[system].items():
            assert getattr(preset, name) == pytest.approx(value, rel=1e-12), (system, name)
        for name, value in TABLE_II[system].items():
            assert gains[name] == pytest.approx(value, rel=1e-12), (system, name)


@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_hand_transfer_functions_equal_steering_model(system):
    f = np.geomspace(0.1, 50.0, 40)
    model = sysid.SteeringModel(sysid.SteeringParameters(**TABLE_I[system]))
    np.testing.assert_allclose(hand_responses(TABLE_I[system], f),
                               model.frequency_response(f, ("G23", "G33", "G43")), rtol=1e-10)


@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_rk4_map_is_close_to_the_exact_hold(system):
    """RK4 at 10 kHz differs from the matrix exponential by its local error O((h|λ|)⁵)."""
    plant = Plant(**TABLE_I[system])
    A, B = plant.matrices()
    Phi, Gam = held_map(A, B[:, :1], 1.0 / FS, 10)
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A, B[:, 0]
    E = expm(M / FS)
    np.testing.assert_allclose(Phi, E[:4, :4], atol=1e-9)
    np.testing.assert_allclose(Gam[:, 0], E[:4, 4], rtol=1e-7,
                               atol=1e-7 * np.max(np.abs(E[:4, 4])))


@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_sine_steady_state_matches_the_transfer_functions(system):
    """Noise-free sines: amplitude and phase of the last 2 s against G23, G33, G43.

    Against the exact ZOH-sampled response the difference is RK4's (relative 1e-7 at most
    here, h|λ| ≤ 0.03); against the continuous G_ij (hand-derived) it is the hold's
    e^{−jωT/2}·sinc(ωT/2) and the aliasing of the 1 kHz hold, checked at 0.5 Hz.
    """
    plant = Plant(**TABLE_I[system])
    freqs = np.array([0.5, 2.0, 8.0, 12.5, 20.0])   # whole periods in 2 s at 1 kHz
    settle = 40.0                                    # ≥ 30 slowest time constants
    n, tail = round((settle + 2.0) * FS), round(2.0 * FS)
    measured = []
    for f in freqs:
        k = np.arange(n)
        u = np.sin(2 * np.pi * f * k / FS)
        x = simulate_open_loop(plant, u)
        y = np.column_stack([x[:, 2], x[:, 3], plant.torsion_torque(x)])[-tail:]
        kk = k[-tail:]
        X = np.column_stack([np.sin(2 * np.pi * f * kk / FS), np.cos(2 * np.pi * f * kk / FS),
                             np.ones(tail)])
        ab = np.linalg.lstsq(X, y, rcond=None)[0]
        measured.append(ab[0] + 1j * ab[1])
    measured = np.array(measured).T                  # (3 outputs, n_freq)
    np.testing.assert_allclose(measured, zoh_exact(plant, freqs), rtol=1e-6)
    w = 2 * np.pi * 0.5 / FS
    hold = np.exp(-0.5j * w) * np.sin(0.5 * w) / (0.5 * w)
    np.testing.assert_allclose(measured[:, 0], hand_responses(TABLE_I[system], [0.5])[:, 0]
                               * hold, rtol=2e-5)


def test_rk4_stages_equal_the_matrix_form():
    plant = Plant(**TABLE_I["ffb"])
    u = np.sin(2 * np.pi * np.geomspace(1.0, 20.0, 1500) * np.arange(1500) / FS)
    np.testing.assert_allclose(simulate_open_loop(plant, u, force_rk4=True),
                               simulate_open_loop(plant, u), rtol=1e-9, atol=1e-13)


def test_friction_and_backlash_at_constant_speed():
    """A constant torque: ωp = (i_mot M − F_c)/(b_s + b_p), M_tb = −b_s ω, and the bar
    twisted by −b_s ω/c_tb − w/2 (the dead zone's half width on top of the spring)."""
    F_c, w, M = 0.3, 2e-3, 0.05
    plant = Plant(**TABLE_I["epas"], friction_Nm=F_c, backlash_rad=w)
    x = simulate_open_loop(plant, np.full(12000, M))[-1]
    omega = (plant.i_mot * M - F_c) / (plant.b_s + plant.b_p)
    assert x[3] == pytest.approx(omega, rel=1e-6)
    assert x[1] == pytest.approx(omega, rel=1e-6)
    assert float(plant.torsion_torque(x)) == pytest.approx(-plant.b_s * omega, rel=1e-5)
    assert x[0] - x[2] == pytest.approx(-plant.b_s * omega / plant.c_tb - w / 2, rel=1e-5)


def test_ar1_noise_has_its_rms_and_correlation():
    """Tolerances 4 standard errors: rms 0.5·√(2(1+ρ²)/(N(1−ρ²))) relative, lag-one
    correlation √((1−ρ²)/N)."""
    N, rms, rho = 1_000_000, 0.3, 0.95
    e = ar1_noise(np.random.default_rng(5), N, rms, rho)
    se_rms = 0.5 * math.sqrt(2 * (1 + rho**2) / (N * (1 - rho**2)))
    assert np.sqrt(np.mean(e**2)) == pytest.approx(rms, rel=4 * se_rms)
    r1 = np.dot(e[1:], e[:-1]) / np.dot(e, e)
    assert r1 == pytest.approx(rho, abs=4 * math.sqrt((1 - rho**2) / N))


def test_noise_scale_sets_the_sensor_noise():
    """Same seed: the same plant and excitation, so the difference is the noise itself."""
    noisy = simulate("multisine", seed=7, noise_scale=0.2, periods=2)
    clean = simulate("multisine", seed=7, noise_scale=0.0, periods=2)
    assert noisy.truth == clean.truth
    N = len(noisy.time_s)
    for name, rms in NOISE_RMS.items():
        d = noisy.signals[name] - clean.signals[name]
        assert np.sqrt(np.mean(d**2)) == pytest.approx(0.2 * rms, rel=4 / math.sqrt(2 * N))
    np.testing.assert_array_equal(noisy.signals["M_mot"], clean.signals["M_mot"])


@pytest.mark.parametrize("kind", ["multisine", "ffb_indirect"])
def test_csv_and_map_round_trip_through_load(tmp_path, kind):
    log = simulate(kind, seed=2, duration_s=15.0, periods=1)
    files = write_log(log, tmp_path)
    rec = sysid.load(files.csv, signals=str(files.signals))
    assert rec.fs == pytest.approx(FS)
    np.testing.assert_allclose(rec.signals.index.to_numpy(), log.time_s, atol=1e-9)
    for name, values in log.signals.items():
        np.testing.assert_allclose(rec.signals[name].to_numpy(), values, rtol=1e-11,
                                   atol=1e-14, err_msg=name)
    if kind == "ffb_indirect":
        # a file with `type` is the controller spec `sysid fit --gains` passes to from_spec
        ctrl = sysid.controllers.from_spec(tomllib.loads(files.gains.read_text()))
        assert (ctrl.beta0, ctrl.beta3, ctrl.omega_filter_hz, ctrl.reference_derivatives) \
            == (15.0, 0.00035, 15.0, "filtered")


def test_controller_floats_equal_its_matrices():
    gains = TABLE_II["ffb"]
    Ac, Bc, Cc, Dc = classical_matrices(gains, FS)
    rng = np.random.default_rng(3)
    v = rng.standard_normal((200, 3))
    xi, z = [0.0] * 4, np.zeros(4)
    for vk in v:
        u_mat = float((Cc @ z + Dc @ vk)[0])
        z = Ac @ z + Bc @ vk
        assert classical_step(xi, tuple(vk), gains, FS) == pytest.approx(u_mat, rel=1e-12,
                                                                            abs=1e-12)


def test_loop_stability_follows_the_paper_bound():
    """eq. (4): β0 < (b_s + b_p + β2 i_mot)/(J_s + J_p + β3 i_mot)·β1 for the ideal PID; the
    sampled loop with its filters is stable at half that β0 and unstable at twice."""
    plant = Plant(**TABLE_I["ffb"])
    g = dict(TABLE_II["ffb"])
    bound = (plant.b_s + plant.b_p + g["beta2"] * plant.i_mot) \
        / (plant.J_s + plant.J_p + g["beta3"] * plant.i_mot) * g["beta1"]
    assert closed_loop_radius(plant, {**g, "beta0": 0.5 * bound}) < 1.0
    assert closed_loop_radius(plant, {**g, "beta0": 2.0 * bound}) > 1.0
    assert closed_loop_radius(plant, g) < 1.0


def test_closed_loop_logs_are_bounded_and_redraws_counted():
    """Three FFb seeds under Table II: stable plants, bounded logs, the redraws reported
    (none needed within ±25 % of Table I: 200 drawn plants were all stable)."""
    for seed in range(3):
        log = simulate("ffb_indirect", seed=seed, duration_s=20.0)
        assert log.redraws >= 0 and log.summary()["redraws"] == log.redraws
        assert closed_loop_radius(log.truth, TABLE_II["ffb"]) < 1.0
        ref = np.max(np.abs(log.signals["theta_p_ref"]))
        assert np.all(np.isfinite(np.column_stack(list(log.signals.values()))))
        assert np.max(np.abs(log.signals["theta_p"])) < 3.0 * ref
        # tracking at the start of the sweep (0.1-0.2 Hz): θp follows θp,ref within 10 %
        first = slice(2000, 8000)
        err = log.signals["theta_p"][first] - log.signals["theta_p_ref"][first]
        assert np.sqrt(np.mean(err**2)) < 0.1 * ref


@pytest.mark.slow
def test_study_runs_the_public_pipeline_on_rig_logs():
    """Two seeds of the stopped sweep through the study: a row per parameter and seed, the
    truth the rig's, finite standard errors; the noise-free fit is within 20 % (the
    estimator's own error on these logs is what the study measures, not asserted here)."""
    from benchmarks.foreign_study import PARAMETERS, run_study, summarize

    df = run_study("sweep_stopped", [0, 1], noise_scale=1.0)
    df = df[df["parameter"].isin(PARAMETERS)]
    assert len(df) == 2 * len(PARAMETERS)
    assert not df["raised"].any(), df["error"].iloc[0]
    for seed in (0, 1):
        truth = simulate("sweep_stopped", seed, 0.0, duration_s=1.0).truth.parameters()
        rows = df[df["seed"] == seed].set_index("parameter")
        for n in PARAMETERS:
            assert rows.loc[n, "truth"] == truth[n]
            assert np.isfinite(rows.loc[n, "stderr"]) and rows.loc[n, "stderr"] > 0
            assert abs(rows.loc[n, "rel_error"]) < 0.2
    table = summarize(df)
    assert table.loc["all", "n"] == 2 * len(PARAMETERS)
    assert 0.0 <= table.loc["all", "cover95"] <= 1.0


def test_multisine_lines_give_the_sampled_transfer_functions():
    """Noise-free multisine, periods 2–3 (the first is transient): the DFT ratio at the odd
    lines equals the exact ZOH-sampled θp, ωp, M_tb per M_mot, and even lines carry nothing."""
    log = simulate("multisine", seed=4, noise_scale=0.0, periods=3)
    N = 10_000
    U = np.fft.rfft(log.signals["M_mot"][N:].reshape(2, N).mean(axis=0))
    lines = np.arange(1, 200, 2)
    assert np.max(np.abs(U[lines + 1])) < 1e-9 * np.max(np.abs(U[lines]))
    freqs = lines / 10.0
    want = zoh_exact(log.truth, freqs)
    for row, name in enumerate(("theta_p", "omega_p", "M_tb")):
        Y = np.fft.rfft(log.signals[name][N:].reshape(2, N).mean(axis=0))
        np.testing.assert_allclose(Y[lines] / U[lines], want[row], rtol=1e-5, err_msg=name)
