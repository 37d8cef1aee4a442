"""``sysid.validate``: a fitted model against logs in the time domain.

Checked against physics and second implementations: the statistics against scipy
(Toeplitz solve, first-order hold) and their level under H0 by Monte Carlo; the
simulation against the project's sampled loop; the verdict on fresh linear logs of the
same plant, on a log with Coulomb friction and backlash integrated here by RK4 from the
2-DOF equations, and on the EMPS measurement against its published Coulomb level.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
import scipy.linalg
import scipy.signal

import sysid
from sysid.errors import MissingSignalError, ParameterError
from sysid.identification import MassDamper, SteeringGreyBox, TwoInertia
from sysid.recording import Recording, RecordingMetadata
from sysid.simulation import (
    Sweep,
    perturb_parameters,
    recording_from_simulation,
    simulate_epas_open_loop,
)
from sysid.system.presets import EPAS
from sysid.validation import linear_plant, stats, validate
from sysid.validation.plant import close_with, simulate

ROOT = Path(__file__).resolve().parents[2]


# -- the statistics -------------------------------------------------------------------------------
def test_levinson_matches_a_toeplitz_solve():
    rng = np.random.default_rng(0)
    x = scipy.signal.lfilter([1.0], [1.0, -1.2, 0.5], rng.standard_normal(40_000))
    f = stats.fit_ar(x, 12)
    r = stats.autocorrelation(x, f.order)
    a = scipy.linalg.solve_toeplitz(r[: f.order], -r[1 : f.order + 1])
    np.testing.assert_allclose(f.a[1:], a, rtol=1e-8, atol=1e-10)
    assert f.order == 2
    np.testing.assert_allclose(f.a, [1.0, -1.2, 0.5], atol=0.02)


def test_noise_std_of_white_noise_and_of_quantization():
    rng = np.random.default_rng(1)
    t = np.arange(200_000) * 1e-3
    s = 3.0 * np.sin(2 * np.pi * 0.7 * t) + np.sin(2 * np.pi * 12.0 * t)
    assert stats.noise_std(s + 0.02 * rng.standard_normal(t.size)) == pytest.approx(0.02, rel=0.02)
    q = 1e-2  # uniform quantization error: q / sqrt(12)
    assert stats.noise_std(np.round(s / q) * q) == pytest.approx(q / math.sqrt(12), rel=0.1)


def test_cross_correlation_level_for_coloured_signals_and_power():
    """H0 (independent, both coloured): rejections near the 1 % level; a delayed copy of
    the input in the residual is found at its lag."""
    rng = np.random.default_rng(2)
    rejections = 0
    for _ in range(150):
        u = scipy.signal.lfilter([1.0], [1.0, -0.97], rng.standard_normal(4000))
        e = scipy.signal.lfilter([1.0, 0.5], [1.0, -0.9], rng.standard_normal(4000))
        rejections += not stats.cross_correlation_test(e, u, max_lag=20).passed
    assert rejections <= 5  # expected ≤ 1.5 at 1 %; Bonferroni is conservative
    u = scipy.signal.lfilter([1.0], [1.0, -0.97], rng.standard_normal(4000))
    e = rng.standard_normal(4000) + 0.2 * np.roll(u, 5)
    xc = stats.cross_correlation_test(e, u, max_lag=20)
    assert not xc.passed and xc.worst_lag == 5


def test_coherence_chi2_level_and_power():
    rng = np.random.default_rng(3)
    fs, n = 1000.0, 32_000
    t = np.arange(n) / fs
    u = scipy.signal.chirp(t, 0.5, t[-1], 20.0, method="logarithmic")
    p_values = []
    for _ in range(60):
        e = scipy.signal.lfilter([1.0], [1.0, -0.5], rng.standard_normal(n))
        p_values.append(stats.coherence_chi2(e, u, fs, (0.5, 20.0))[2])
    assert np.mean(np.array(p_values) < 0.01) <= 0.05
    assert np.mean(p_values) == pytest.approx(0.5, abs=0.12)  # uniform under H0
    e = rng.standard_normal(n) + 0.3 * u
    stat, dof, p, power = stats.coherence_chi2(e, u, fs, (0.5, 20.0))
    assert p < 1e-6 and power > 0


def test_ljung_box_by_hand():
    rng = np.random.default_rng(4)
    e = rng.standard_normal(500)
    q, p = stats.ljung_box(e, 5)
    x = e - e.mean()
    rho = [np.dot(x[k:], x[:-k]) / np.dot(x, x) for k in range(1, 6)]
    q_hand = 500 * 502 * sum(r**2 / (500 - k) for k, r in enumerate(rho, start=1))
    assert q == pytest.approx(q_hand, rel=1e-9)
    assert p == pytest.approx(scipy.stats.chi2.sf(q_hand, 5), rel=1e-9)


# -- the simulation -------------------------------------------------------------------------------
@pytest.mark.parametrize("model, values, channels, rows", [
    (SteeringGreyBox.create(EPAS), EPAS.as_dict(), ("G23", "G33", "G43"), (0, 1, 2)),
    (MassDamper.create(2.0, 3.0, 1.5), {"m": 2.0, "b": 3.0, "gain": 1.5}, ("x", "v"), (0, 1)),
    (TwoInertia.create(J_m=1e-3, J_l=3e-3, c=50.0), None,
     ("theta_m", "theta_l", "omega_m", "omega_l"), (0, 1, 2, 3)),
])
def test_state_space_matches_the_models_frequency_response(model, values, channels, rows):
    values = values or model.initial_values()
    p = linear_plant(model, values)
    f = np.array([0.3, 2.0, 9.0])
    s = 2j * np.pi * f
    H = np.array([[(p.C[r] @ np.linalg.solve(si * np.eye(p.A.shape[0]) - p.A, p.B[:, 0]))
                   for si in s] for r in rows])
    np.testing.assert_allclose(H, model.frequency_response(values, f, channels), rtol=1e-10)


def test_first_order_hold_matches_scipy():
    plant = linear_plant(SteeringGreyBox.create(EPAS), EPAS.as_dict())
    dt = 1e-3
    sys_d = simulate(plant, dt)
    A, B, C, D = (np.asarray(m) for m in (plant.A, plant.B, plant.C, plant.D))
    _, Bz, _, _, _ = scipy.signal.cont2discrete((A, B[:, :1], C, D[:, :1]), dt, "zoh")
    Af, Bf, Cf, Df, _ = scipy.signal.cont2discrete((A, B[:, 1:], C, D[:, 1:]), dt, "foh")
    rng = np.random.default_rng(5)
    w = rng.standard_normal((400, 2))
    x, xf = np.zeros(4), np.zeros(4)
    y_ref = np.empty((400, 4))
    for k in range(400):  # the two inputs' responses add up
        y_ref[k] = C @ x + Cf @ xf + Df[:, 0] * w[k, 1]
        x = sys_d.A @ x + Bz[:, 0] * w[k, 0]
        xf = Af @ xf + Bf[:, 0] * w[k, 1]
    np.testing.assert_allclose(sys_d.response(w), y_ref, rtol=1e-9, atol=1e-12)


def test_closed_loop_matches_the_projects_sampled_loop():
    from sysid.controllers import ClassicalPosition
    from sysid.system.loops import sampled_loop, zoh_plant
    from sysid.system.presets import FFB, FFB_GAINS

    ctrl = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    cd = ctrl.discrete(1e-3, "euler", derivative_inputs=True)
    ref = sampled_loop(zoh_plant(FFB, 1e-3), cd)
    plant = linear_plant(SteeringGreyBox.create(FFB), FFB.as_dict()).select(
        ("M_mot",), ("theta_p", "omega_p", "M_tb", "omega_s"))
    loop = close_with(simulate(plant, 1e-3), plant, cd, 3)
    r = np.column_stack([np.sin(np.arange(2000) * 2e-3 * np.pi)] * 3) * [1.0, 0.3, 0.1]
    y = loop.response(r)
    from sysid.simulation import lsim_modal

    X = lsim_modal(ref.A, ref.B, r)
    y_ref = X @ ref.C.T + r @ ref.D.T  # [ωs, θp, ωp, M_tb, M_mot]
    np.testing.assert_allclose(y[:, [3, 0, 1, 2, 4]], y_ref, rtol=1e-8, atol=1e-12)


# -- the verdict on logs --------------------------------------------------------------------------
def _linear_log(seed: int, duration: float = 20.0):
    true = perturb_parameters(EPAS, seed, low=0.8, high=1.25)
    sim = simulate_epas_open_loop(true, sweep=Sweep(0.2, 15.0, duration, 0.4, kind="log"),
                                  seed=seed)
    return true, recording_from_simulation(sim)


def test_fresh_linear_log_of_the_same_plant_is_adequate():
    true, rec = _linear_log(7, 10.0)
    v = validate(rec, true)
    assert v.adequate and not v.nonlinear and v.findings == ()
    assert v.channels["omega_p"].fit_percent >= 90.0
    for ch in v.channels.values():  # a perfect model reaches its noise floor
        assert ch.fit_percent == pytest.approx(ch.noise_floor_percent, abs=0.05)
    assert v.channels["theta_p"].highpassed_hz == pytest.approx(0.05, rel=0.2)  # 0.2 Hz / 4
    assert abs(v.coulomb["level"]) < 5 * v.coulomb["stderr"] + 1e-3
    json.dumps(v.summary(), allow_nan=False)


def test_a_wrong_model_is_not_adequate_and_not_called_nonlinear():
    true, rec = _linear_log(8, 10.0)
    v = validate(rec, dataclasses.replace(true, J_p=1.3 * true.J_p))
    assert not v.adequate and not v.nonlinear
    assert any("noise floor" in f for f in v.findings)


@pytest.mark.slow
def test_fitted_model_on_its_log_is_adequate():
    _, rec = _linear_log(9)
    v = validate(rec, sysid.fit(rec))
    assert v.adequate, v.findings


def _nonlinear_log(params, *, coulomb: float, backlash: float, duration: float = 20.0,
                   fs: float = 1000.0, seed: int = 0) -> Recording:
    """RK4 of eq. (1)–(2) with Coulomb friction −F_c·tanh(ωp/0.01) at the pinion and a dead
    zone of total width ``backlash`` in the torsion angle; M_mot held over each sample."""
    n = int(duration * fs)
    t = np.arange(n) / fs
    u = Sweep(0.2, 15.0, duration, 0.4, kind="log").evaluate(t)[0]  # i_mot·0.4 = 10 N·m
    half = backlash / 2
    J_s, J_p, c, k = params.J_s, params.J_p, params.c_tb, params.k_tb
    b_s, b_p, i_mot = params.b_s, params.b_p, params.i_mot

    def f(x, m):
        d = x[0] - x[2]
        dz = d - half if d > half else (d + half if d < -half else 0.0)
        mtb = c * dz + k * (x[1] - x[3])
        return ((x[1], (-b_s * x[1] - mtb) / J_s, x[3],
                 (-b_p * x[3] + mtb + i_mot * m - coulomb * math.tanh(x[3] / 0.01)) / J_p), mtb)

    x, h = (0.0, 0.0, 0.0, 0.0), 0.5 / fs
    X, M = np.empty((n, 4)), np.empty(n)
    for j in range(n):
        m = float(u[j])
        X[j], M[j] = x, f(x, m)[1]
        for _ in range(2):
            k1 = f(x, m)[0]
            k2 = f(tuple(a + h / 2 * b for a, b in zip(x, k1, strict=True)), m)[0]
            k3 = f(tuple(a + h / 2 * b for a, b in zip(x, k2, strict=True)), m)[0]
            k4 = f(tuple(a + h * b for a, b in zip(x, k3, strict=True)), m)[0]
            x = tuple(a + h / 6 * (p + 2 * q + 2 * r + s)
                      for a, p, q, r, s in zip(x, k1, k2, k3, k4, strict=True))
    rng = np.random.default_rng(seed)
    frame = pd.DataFrame({"M_mot": u, "theta_p": X[:, 2] + 5e-5 * rng.standard_normal(n),
                          "omega_p": X[:, 3] + 1e-3 * rng.standard_normal(n),
                          "M_tb": M + 5e-3 * rng.standard_normal(n)}, index=t)
    md = RecordingMetadata(source=f"rk4-coulomb{coulomb}-backlash{backlash}", format="simulation",
                           time_source="fs", start_time_ns=1, fs_hz=fs, system="epas",
                           experiment="open_loop", i_mot=i_mot)
    return Recording(frame, md)


@pytest.mark.slow
def test_friction_and_backlash_log_with_a_fitted_model_is_nonlinear():
    rec = _nonlinear_log(EPAS, coulomb=0.3, backlash=2e-3)
    res = sysid.fit(rec, model=SteeringGreyBox.create(EPAS))
    v = validate(rec, res)
    assert not v.adequate and v.nonlinear
    assert any(f.startswith("friction") for f in v.findings)
    # the fitted viscous damping absorbs part of it: within a factor 2 of 0.3 N·m
    assert 0.15 < v.coulomb["level"] < 0.6
    assert v.coulomb["unit"] == "N*m"


@pytest.mark.slow
def test_coulomb_level_with_the_true_linear_part_and_backlash_alone():
    v = validate(_nonlinear_log(EPAS, coulomb=0.3, backlash=0.0), EPAS)
    assert v.coulomb["significant"]
    assert v.coulomb["level"] == pytest.approx(0.3, rel=0.05)
    assert v.backlash["ratio"] < 1.0  # friction spreads the residual, it does not gather it
    rec = _nonlinear_log(EPAS, coulomb=0.0, backlash=2e-3)
    assert not validate(rec, EPAS).adequate
    # against the log's best linear approximation (a fitted model) the gap's residual
    # gathers at the reversals; friction is not claimed
    v = validate(rec, sysid.fit(rec, model=SteeringGreyBox.create(EPAS)))
    assert v.nonlinear and any(f.startswith("backlash") for f in v.findings)
    assert v.backlash["ratio"] > 1.4
    assert not v.coulomb["significant"]
    v = validate(_nonlinear_log(EPAS, coulomb=0.0, backlash=0.0), EPAS)
    assert v.adequate, v.findings


def _emps():
    path = ROOT / "datasets" / "real" / "DATA_EMPS.mat"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    d = scipy.io.loadmat(path)
    dt = float(np.median(np.diff(d["t"].ravel())))
    frame = pd.DataFrame({"vir": d["vir"].ravel(), "qm": d["qm"].ravel()},
                         index=np.arange(d["qm"].size) * dt)
    md = RecordingMetadata(source="DATA_EMPS", format="mat", time_source="fs", start_time_ns=1,
                           fs_hz=1.0 / dt)
    return Recording(frame, md), float(d["gtau"].item())


def test_emps_mass_damper_finds_coulomb_friction_at_its_published_level():
    """EMPS: published IDIM-LS M = 95.11 kg, F_v = 203.5 N·s/m, F_c = 20.4 N (Janot et
    al.). Simulated open loop from the logged drive voltage, the linear mass–damper
    leaves a residual that the sign(v) regression explains (94 %): F_c within 10 % of the
    published value with the published linear part, within 30 % with a viscous term that
    has absorbed part of the friction (as the FRF fit's does)."""
    rec, g = _emps()
    model = MassDamper.create(95.11, 203.5, g)
    v = validate(rec, (model, {"m": 95.11, "b": 203.5, "gain": g}),
                 signals={"u": "vir", "x": "qm"})
    assert v.nonlinear and not v.adequate
    assert any(f.startswith("friction") for f in v.findings)
    assert v.coulomb["unit"] == "N" and v.coulomb["viscous_unit"] == "N/(m/s)"
    assert v.coulomb["level"] == pytest.approx(20.4, rel=0.10)
    v = validate(rec, (model, {"m": 93.3, "b": 300.0, "gain": g}),
                 signals={"u": "vir", "x": "qm"})
    assert v.coulomb["significant"]
    assert v.coulomb["level"] == pytest.approx(20.4, rel=0.3)


@pytest.mark.slow
def test_shipped_closed_loop_log_with_its_true_parameters():
    path = ROOT / "datasets" / "ffb_closed_loop_p23_ros2_lz4.mcap"
    pf = sysid.read_parameter_file(path.with_suffix(".truth.toml"))
    v = validate(sysid.load(path), pf)
    assert v.mode == "closed_loop" and v.excitation == "theta_p_ref"
    assert v.adequate, v.findings
    assert v.channels["theta_p"].highpassed_hz is None  # the loop holds θp: no drift


@pytest.mark.slow
def test_linear_logs_are_rarely_flagged():
    """Nominal level 1 % per test, shared by the channels: at most 4 of 40 fresh linear
    logs (true parameters) are not adequate."""
    flagged = [seed for seed in range(40)
               if not validate(*reversed(_linear_log(100 + seed, 12.0))).adequate]
    assert len(flagged) <= 4, flagged


@pytest.mark.slow
def test_fitted_models_on_linear_logs_are_rarely_flagged():
    """The same with the model fitted to each log (what a user validates): at most 2 of 10
    flagged (at the nominal 1 % per test, 2 or more of 10 has a probability under 1 %)."""
    flagged = []
    for seed in range(10):
        _, rec = _linear_log(200 + seed, 12.0)
        if not validate(rec, sysid.fit(rec)).adequate:
            flagged.append(seed)
    assert len(flagged) <= 2, flagged


# -- bad input ------------------------------------------------------------------------------------
def test_bad_input_is_a_typed_error():
    true, rec = _linear_log(10, 4.0)
    with pytest.raises(MissingSignalError, match="M_mot"):
        validate(rec, true, signals={"M_mot": "nope"})
    with pytest.raises(ParameterError, match="controller"):
        validate(rec, true, closed_loop=True)
    with pytest.raises(ParameterError, match="linear_plant"):
        validate(rec, (object(), {}))
    with pytest.raises(ParameterError, match="unknown option"):
        validate(rec, true, alpha_level=0.05)
    holed = Recording(rec.signals.drop(rec.signals.index[1000:1100]), rec.metadata)
    with pytest.raises(ParameterError, match="uniform record"):
        validate(holed, true)


@dataclasses.dataclass(frozen=True)
class _Spring(MassDamper):
    """A user-defined grey box: a mass on a spring, m ẍ = −b ẋ − k x + g u."""

    def linear_plant(self, values):
        from sysid.validation import LinearPlant

        m, b, k, g = values["m"], values["b"], 40.0, values["gain"]
        return LinearPlant(np.array([[0.0, 1.0], [-k / m, -b / m]]), np.array([[0.0], [g / m]]),
                           np.eye(2), np.zeros((2, 1)), ("u",), ("x", "v"), "u",
                           np.array([0.0, 1.0 / m]), "N", "v", "x")


def test_a_user_defined_model_with_its_own_state_space():
    model = _Spring(parameters=MassDamper.create(2.0, 3.0).parameters)
    values = {"m": 2.0, "b": 3.0, "gain": 1.0}
    plant = model.linear_plant(values)
    fs, n = 500.0, 10_000
    t = np.arange(n) / fs
    u = scipy.signal.chirp(t, 0.2, t[-1], 10.0, method="logarithmic")
    sys_d = simulate(plant, 1.0 / fs)
    y = sys_d.response(u[:, None])
    rng = np.random.default_rng(6)
    frame = pd.DataFrame({"u": u, "x": y[:, 0] + 1e-4 * rng.standard_normal(n)}, index=t)
    rec = Recording(frame, RecordingMetadata(source="spring", format="simulation",
                                             time_source="fs", start_time_ns=1, fs_hz=fs))
    v = validate(rec, (model, values))
    assert v.adequate and list(v.channels) == ["x"]
    assert v.channels["x"].highpassed_hz is None  # the spring holds x: not integrating
    assert v.channels["x"].fit_percent == pytest.approx(v.channels["x"].noise_floor_percent,
                                                        abs=0.05)
    wrong = validate(rec, (model, {**values, "m": 2.6}))
    assert not wrong.adequate


def test_a_delayed_sensor_log_with_the_known_delay():
    """Outputs logged one sample late: driven one sample late, the true model reaches its
    noise floor; ignoring the delay costs M_tb five fit points and the verdict."""
    from sysid.identification import Sampling
    from sysid.simulation import SensorSpec

    sim = simulate_epas_open_loop(sweep=Sweep(0.2, 15.0, 10.0, 0.4), seed=4,
                                  sensors=SensorSpec(delay_samples=1))
    rec = recording_from_simulation(sim)
    assert not validate(rec, sim.parameters, delay_samples=0).adequate
    model = SteeringGreyBox.create(sim.parameters, sampling=Sampling(1e-3, delay_s=1e-3))
    v = validate(rec, (model, sim.parameters.as_dict()))  # the model's delay by default
    assert v.adequate
    for ch in v.channels.values():
        assert ch.fit_percent == pytest.approx(ch.noise_floor_percent, abs=0.05)


def test_a_plant_closed_with_a_known_controller_gives_its_plants_state_space():
    from sysid.identification.routes import ClosedLoopGreyBox

    plant = SteeringGreyBox.create(EPAS)
    loop = ClosedLoopGreyBox(plant=plant, pair=lambda f: (None, None), measured=("G23",),
                             names_out=("theta_p/ref", "u/ref"))
    a, b = linear_plant(loop, EPAS.as_dict()), linear_plant(plant, EPAS.as_dict())
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.B, b.B)
    assert a.outputs == b.outputs


def test_the_unwhitened_bartlett_bound_sees_a_small_model_error():
    """Prewhitening a sweep notches out the frequency a model error shows at; Bartlett's
    bound on the raw pair keeps it (measured: a 2 % J_p error seen on 10 of 10 logs,
    0 of 10 after prewhitening; 1 of 40 true models flagged)."""
    true, rec = _linear_log(101, 12.0)
    assert all(ch.xcorr_bartlett.passed for ch in validate(rec, true).channels.values())
    v = validate(rec, dataclasses.replace(true, J_p=1.02 * true.J_p))
    assert any(not ch.xcorr_bartlett.passed for ch in v.channels.values())
    assert v.summary()["channels"]["omega_p"]["independence_bartlett"]["decisive"] is False
