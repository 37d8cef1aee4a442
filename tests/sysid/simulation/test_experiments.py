"""sysid.simulation: sweeps, exact ZOH plant, the generated step loop, sensors, experiments."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.controllers import ClassicalPosition
from sysid.controllers.base import two_dof_response
from sysid.errors import ParameterError, UnstableLoopError
from sysid.simulation import (
    START_TIME_NS,
    CoulombFriction,
    RackLoad,
    SensorSpec,
    Sweep,
    default_ffb_controller,
    lsim_modal,
    perturb_parameters,
    quantize,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
    zoh,
)
from sysid.simulation.experiments import (
    sampled_closed_loop,
    sampled_tracking_response,
)
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB, FFB_GAINS

FS = 1000.0
EXACT = SensorSpec(
    theta_p_quantum=0.0, omega_p_quantum=0.0, M_tb_quantum=0.0, omega_s_quantum=0.0,
    M_mot_quantum=0.0, M_d_quantum=0.0, theta_p_ref_quantum=0.0,
    theta_p_noise_std=0.0, M_tb_noise_std=0.0,
)


def hold(freq_hz: np.ndarray, fs: float = FS) -> np.ndarray:
    """Frequency response of the zero-order hold, (1 − e^{−jωT})/(jωT)."""
    w = 2 * np.pi * np.asarray(freq_hz) / fs
    return np.exp(-0.5j * w) * np.sinc(w / (2 * np.pi))


# -- (a) sweeps ---------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["log", "linear"])
def test_sweep_frequency_law_and_taper(kind):
    s = Sweep(0.1, 20.0, 50.0, 0.4, kind=kind, taper_fraction=0.1)
    f = s.frequency_hz(np.array([0.0, 25.0, 50.0]))
    mid = math.sqrt(0.1 * 20.0) if kind == "log" else 10.05
    np.testing.assert_allclose(f, [0.1, mid, 20.0], rtol=1e-12)
    t = np.arange(0, 50001) / FS
    r, r_dot, _ = s.evaluate(t)
    assert r[0] == 0.0 and abs(r[-1]) < 1e-12 and abs(r_dot[0]) < 1e-12
    assert np.max(np.abs(r)) <= 0.4 + 1e-12
    assert np.max(np.abs(r[(t > 6) & (t < 44)])) > 0.399  # untapered middle reaches the peak


@pytest.mark.parametrize("kind", ["log", "linear"])
def test_sweep_derivatives_match_finite_differences(kind):
    s = Sweep(0.2, 15.0, 20.0, math.radians(1.0), kind=kind, taper_fraction=0.05)
    h = 1e-5
    t = np.linspace(0.01, 19.99, 4001)
    r_p, _, _ = s.evaluate(t + h)
    r_m, _, _ = s.evaluate(t - h)
    r, r_dot, r_ddot = s.evaluate(t)
    # central differences err by h^2/6 times the third derivative: compare relative to the peak
    np.testing.assert_allclose(r_dot, (r_p - r_m) / (2 * h), rtol=0,
                               atol=1e-6 * np.max(np.abs(r_dot)))
    rd_p = s.evaluate(t + h)[1]
    rd_m = s.evaluate(t - h)[1]
    np.testing.assert_allclose(r_ddot, (rd_p - rd_m) / (2 * h), rtol=0,
                               atol=1e-6 * np.max(np.abs(r_ddot)))


def test_sweep_rejects_bad_settings():
    with pytest.raises(ParameterError):
        Sweep(5.0, 1.0, 10.0, 0.4)
    with pytest.raises(ParameterError):
        Sweep(0.1, 1.0, 10.0, 0.4, kind="cubic")
    with pytest.raises(ParameterError):
        Sweep(0.1, 1.0, 10.0, 0.4, taper_fraction=0.7)


# -- (b) discretization and linear simulation ---------------------------------------------------


def test_the_simulation_uses_the_one_zoh():
    """sysid.simulation.zoh is the ZOH of sysid.system.loops (tested there against scipy)."""
    from sysid.system import loops

    assert zoh is loops.zoh


def _dlsim_states(Ad, Bd, u):
    """States from x[0] = 0 by scipy's discrete simulation (an independent implementation)."""
    n = Ad.shape[0]
    _, X, _ = scipy.signal.dlsim((Ad, Bd, np.eye(n), np.zeros((n, Bd.shape[1])), 1e-3), u)
    return X


def test_lsim_modal_matches_scipy_dlsim():
    A, B, _, _ = SteeringModel(EPAS, c_p=20.0).matrices()
    Ad, Bd = zoh(A, B, 1e-3)
    u = np.random.default_rng(1).standard_normal((5000, 3))
    X1 = lsim_modal(Ad, Bd, u)
    X2 = _dlsim_states(Ad, Bd, u)
    np.testing.assert_allclose(X1, X2, rtol=0, atol=1e-10 * np.max(np.abs(X2)))


def test_lsim_modal_on_a_defective_matrix_matches_scipy_dlsim():
    """A Jordan block (no eigenvector basis): the plain recursion takes over."""
    Ad = np.array([[0.9, 1.0], [0.0, 0.9]])
    Bd = np.array([[0.0], [1.0]])
    u = np.random.default_rng(2).standard_normal((300, 1))
    np.testing.assert_allclose(lsim_modal(Ad, Bd, u), _dlsim_states(Ad, Bd, u),
                               rtol=0, atol=1e-12)


def test_epas_open_loop_matches_scipy_lsim_with_zero_order_hold():
    """The noise-free simulation equals scipy's continuous lsim (tier b).

    M_mot is held (ZOH); the rack load is continuous: a first-order low-pass
    (corner f_c) of held white noise w, so the plant sees M_load between samples as
    the rack would. w is recovered from the logged load: with a = exp(−2π f_c T)
    and g = σ·sqrt(1 − a²), M_load[k+1] = a·M_load[k] + g·w[k].
    """
    sweep = Sweep(0.5, 20.0, 5.0, 0.4)
    load = RackLoad(c_p=20.0, noise_std=0.2)
    res = simulate_epas_open_loop(EPAS, sweep=sweep, load=load, sensors=EXACT, seed=4)
    model = SteeringModel(EPAS, c_p=20.0)
    A, B, C, D = model.matrices()
    t = res.signals.index.to_numpy()
    m_load = res.true_signals["M_load"].to_numpy()
    assert m_load[0] == 0.0 and np.std(m_load) > 0.5 * load.noise_std
    a = np.exp(-2 * np.pi * load.noise_bandwidth_hz * 1e-3)
    g = load.noise_std * np.sqrt(1 - a * a)
    w = np.append((m_load[1:] - a * m_load[:-1]) / g, 0.0)
    wc = 2 * np.pi * load.noise_bandwidth_hz
    # states [x, M_load]; ZOH inputs [M_arm, w, M_mot]; dM_load/dt = -wc M_load + wc ĝ w
    Aa = np.block([[A, B[:, 1:2]], [np.zeros((1, 4)), -wc * np.ones((1, 1))]])
    Ba = np.zeros((5, 3))
    Ba[:4, 0], Ba[:4, 2] = B[:, 0], B[:, 2]
    Ba[4, 1] = wc * g / (1 - a)
    Ca = np.hstack([C, np.zeros((4, 1))])
    U = np.column_stack([np.zeros_like(t), w, res.signals["M_mot"]])
    _, y, x = scipy.signal.lsim((Aa, Ba, Ca, np.zeros((4, 3))), U, t, interp=False)
    np.testing.assert_allclose(x[:, 4], m_load, rtol=0, atol=1e-9 * np.max(np.abs(m_load)))
    for j, name in enumerate(("omega_s", "theta_p", "omega_p", "M_tb")):
        np.testing.assert_allclose(
            res.signals[name], y[:, j], rtol=0, atol=1e-9 * np.max(np.abs(y[:, j]))
        )
    # the logged rack-load torque is the stiffness term plus the random load
    np.testing.assert_allclose(
        res.signals["M_d"], 20.0 * y[:, 1] + res.true_signals["M_load"], rtol=0, atol=1e-9
    )


def test_steady_state_sine_matches_analytic_model_with_hold():
    """A 7 Hz sine (noise-free) settles on the model's sampled response (tiers a/b).

    Exactly on the discrete transfer function of the ZOH plant; within 1e-4 on
    G(jω)·hold(jω) for θp (relative degree 2); for ωp and M_tb (relative degree
    1) the staircase input's aliases add O((ωT)²) terms, largest near the
    steering-wheel anti-resonance, so 1 % there.
    """
    f0 = 7.0
    model = SteeringModel(FFB, c_p=5.0)
    A, B, C, _ = model.matrices()
    Ad, Bd = zoh(A, B, 1e-3)
    n = 60000  # the slowest mode (tau ~ 2 s) has decayed by e^-25 over the first 50 s
    t = np.arange(n) / FS
    u = np.column_stack([np.zeros(n), np.zeros(n), np.sin(2 * np.pi * f0 * t)])
    y = lsim_modal(Ad, Bd, u) @ C.T
    tail = slice(n - 10000, n)  # 70 whole periods
    e = np.exp(-2j * np.pi * f0 * t[tail])
    measured = 2j * (y[tail].T @ e) / 10000  # sin = Re(-j e^{jωt}): G = phasor / (-j)
    z = np.exp(2j * np.pi * f0 / FS)
    G_d = C @ np.linalg.solve(z * np.eye(4) - Ad, Bd[:, 2])
    np.testing.assert_allclose(measured, G_d, rtol=1e-7)
    G = model.response_matrix([f0])[:, 2, 0] * hold([f0])[0]
    np.testing.assert_allclose(measured[1], G[1], rtol=1e-4)
    np.testing.assert_allclose(measured, G, rtol=1e-2)
    # the phase includes the hold's half-sample delay: leaving it out is visibly wrong
    G_nohold = model.response_matrix([f0])[:, 2, 0]
    assert abs(measured[1] / G_nohold[1] - 1) > 1e-2


def test_generated_loop_equals_modal_recursion_open_loop():
    sweep = Sweep(0.5, 20.0, 4.0, 0.4)
    for sensors in (SensorSpec(), SensorSpec(delay_samples=1)):
        a = simulate_epas_open_loop(sweep=sweep, sensors=sensors, seed=3, method="modal")
        b = simulate_epas_open_loop(sweep=sweep, sensors=sensors, seed=3, method="loop")
        for col in a.signals:
            np.testing.assert_allclose(a.signals[col], b.signals[col], rtol=0, atol=1e-12)


def test_closed_loop_kernel_equals_linear_sampled_loop():
    """Without quantizers and noise the step loop is the linear sampled loop (tier b)."""
    sweep = Sweep(0.5, 15.0, 3.0, math.radians(1.0))
    ctrl = default_ffb_controller()
    for delay in (0, 1):
        sensors = SensorSpec(**{**EXACT.to_dict(), "delay_samples": delay})
        res = simulate_ffb_closed_loop(FFB, controller=ctrl, sweep=sweep, sensors=sensors)
        A, B, C, D = sampled_closed_loop(FFB, ctrl, delay=bool(delay))
        w = np.column_stack(
            [res.true_signals[c] for c in ("theta_p_ref", "theta_p_ref_dot", "theta_p_ref_ddot")]
        )
        _, y, _ = scipy.signal.dlsim((A, B, C, D, 1e-3), w)
        np.testing.assert_allclose(res.true_signals["theta_p"], y[:, 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.signals["M_mot"], y[:, 4], rtol=0, atol=1e-10)


def test_sampled_tracking_response_agrees_with_model_and_discrete_controller():
    """Exact sampled loop vs. continuous model·hold closed with the discrete controller."""
    f = np.logspace(-1, np.log10(15.0), 40)
    ctrl = default_ffb_controller()
    T = sampled_tracking_response(FFB, ctrl, f)
    C_r, C_y = two_dof_response(ctrl, f, dt=1e-3)
    Gm = SteeringModel(FFB).response_matrix(f)[1:, 2] * hold(f)
    T2 = Gm[0] * C_r / (1 + np.sum(C_y * Gm, axis=0))
    np.testing.assert_allclose(T, T2, rtol=5e-3)
    # and at low frequency the continuous exact closed loop (ideal derivatives on ref)
    from sysid.system.loops import close_loop

    cl = close_loop(SteeringModel(FFB), ctrl)
    T_c = cl.frequency_response(f[:5], outputs="theta_p", inputs="theta_p_ref")[0, 0]
    np.testing.assert_allclose(T[:5], T_c, rtol=2e-3)


def test_unstable_sampled_loop_is_refused():
    wild = ClassicalPosition(beta0=15.0, beta1=5.0, beta2=30.0, beta3=0.0, omega_filter_hz=15.0)
    with pytest.raises(UnstableLoopError, match="unstable"):
        simulate_ffb_closed_loop(controller=wild, sweep=Sweep(1.0, 2.0, 0.5, 0.01))


# -- sensors, load, friction ---------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    x=st.lists(st.floats(-50, 50, allow_nan=False), min_size=1, max_size=20),
    q=st.sampled_from([1e-4, 5e-5, 1e-3, 0.01, 0.25]),
)
def test_quantize_rounds_to_nearest_multiple(x, q):
    v = quantize(np.array(x), q)
    assert np.all(np.abs(v - np.array(x)) <= q / 2 + 1e-9)
    k = v / q
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-6)


def test_sensor_noise_and_quantization_statistics():
    sweep = Sweep(0.5, 20.0, 30.0, 0.4)
    sensors = SensorSpec(theta_p_noise_std=2e-4, theta_p_quantum=1e-4, M_tb_noise_std=0.01)
    res = simulate_epas_open_loop(sweep=sweep, sensors=sensors, seed=7)
    e_th = res.signals["theta_p"] - res.true_signals["theta_p"]
    e_tb = res.signals["M_tb"] - res.true_signals["M_tb"]
    np.testing.assert_allclose(np.std(e_th), math.sqrt(2e-4**2 + 1e-4**2 / 12), rtol=0.03)
    np.testing.assert_allclose(np.std(e_tb), math.sqrt(0.01**2 + 1e-3**2 / 12), rtol=0.03)
    assert abs(np.mean(e_th)) < 5e-6
    # omega_p carries only its quantization: uniform error within half a quantum
    e_wp = res.signals["omega_p"] - res.true_signals["omega_p"]
    assert np.max(np.abs(e_wp)) <= 0.5e-3 + 1e-12


def test_one_sample_delay_shifts_the_measurements():
    sweep = Sweep(0.5, 20.0, 2.0, 0.4)
    a = simulate_epas_open_loop(sweep=sweep, seed=1)
    b = simulate_epas_open_loop(sweep=sweep, seed=1, sensors=SensorSpec(delay_samples=1))
    np.testing.assert_array_equal(b.signals["theta_p"].to_numpy()[1:],
                                  a.signals["theta_p"].to_numpy()[:-1])
    np.testing.assert_array_equal(a.signals["M_mot"], b.signals["M_mot"])


def test_rack_load_statistics():
    load = RackLoad(c_p=20.0, noise_std=0.3, noise_bandwidth_hz=2.0)
    res = simulate_epas_open_loop(sweep=Sweep(1.0, 2.0, 300.0, 0.0), load=load, seed=5)
    m = res.true_signals["M_load"].to_numpy()
    np.testing.assert_allclose(np.std(m), 0.3, rtol=0.15)  # 2 Hz noise: ~1200 correlation times
    # lag-1 correlation of the first-order low-pass: exp(-2π·2 Hz·1 ms)
    rho = np.corrcoef(m[:-1], m[1:])[0, 1]
    np.testing.assert_allclose(rho, math.exp(-2 * math.pi * 2.0e-3), atol=1e-3)


def test_coulomb_friction_dissipates_and_reduces_motion():
    sweep = Sweep(0.5, 5.0, 10.0, 0.4)
    free = simulate_epas_open_loop(sweep=sweep, seed=2)
    fr = simulate_epas_open_loop(sweep=sweep, seed=2, friction=CoulombFriction(torque=0.1))
    M_f = fr.true_signals["M_fric"].to_numpy()
    w = fr.true_signals["omega_p"].to_numpy()
    assert np.all(M_f * w <= 0.0)  # always opposes the motion
    assert np.max(np.abs(M_f)) <= 0.1
    rms = lambda s: float(np.sqrt(np.mean(s**2)))  # noqa: E731
    assert rms(fr.signals["omega_p"]) < 0.9 * rms(free.signals["omega_p"])
    with pytest.raises(ParameterError, match="friction"):
        simulate_epas_open_loop(sweep=sweep, friction=CoulombFriction(0.1), method="modal")


def test_arm_inertia_enters_the_plant():
    sweep = Sweep(1.0, 15.0, 20.0, math.radians(1.0))
    f = np.array([2.0, 5.0])
    T0 = sampled_tracking_response(FFB, default_ffb_controller(), f)
    T1 = sampled_tracking_response(FFB, default_ffb_controller(), f, J_arm=0.05)
    assert np.max(np.abs(T1 - T0)) > 0.02
    res = simulate_ffb_closed_loop(sweep=sweep, J_arm=0.05, sensors=EXACT)
    assert res.J_arm == 0.05
    A, B, C, D = sampled_closed_loop(FFB, default_ffb_controller(), J_arm=0.05)
    w = res.true_signals[["theta_p_ref", "theta_p_ref_dot", "theta_p_ref_ddot"]].to_numpy()
    _, y, _ = scipy.signal.dlsim((A, B, C, D, 1e-3), w)
    np.testing.assert_allclose(res.true_signals["theta_p"], y[:, 1], rtol=0, atol=1e-12)


# -- results, seeds, metadata -------------------------------------------------------------------


def test_seeded_and_reproducible():
    sweep = Sweep(0.5, 20.0, 2.0, 0.4)
    a = simulate_epas_open_loop(sweep=sweep, seed=11)
    b = simulate_epas_open_loop(sweep=sweep, seed=11)
    c = simulate_epas_open_loop(sweep=sweep, seed=12)
    assert a.signals.equals(b.signals)
    assert not a.signals["theta_p"].equals(c.signals["theta_p"])
    np.testing.assert_array_equal(a.signals["M_mot"], c.signals["M_mot"])


def test_metadata_record_and_time_base():
    res = simulate_ffb_closed_loop(sweep=Sweep(1.0, 5.0, 1.0, 0.01), generator="sysid simulate x")
    meta = res.metadata()
    assert all(isinstance(v, str) for v in meta.values())
    assert meta["system"] == "ffb" and meta["experiment"] == "closed_loop"
    assert float(meta["i_mot"]) == FFB.i_mot
    spec = json.loads(meta["controller"])
    assert spec == ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0).to_spec()
    assert json.loads(meta["controller_discretization"]) == {
        "dt": 0.001, "method": "euler", "reference_derivatives": "exact"}
    assert json.loads(meta["units"])["theta_p_ref"] == "rad"
    assert meta["generator"] == "sysid simulate x"
    t = res.log_times_ns()
    assert t[0] == START_TIME_NS > 0 and np.all(np.diff(t) == 1_000_000)
    epas = simulate_epas_open_loop(sweep=Sweep(1.0, 5.0, 1.0, 0.4)).metadata()
    assert "controller" not in epas and epas["experiment"] == "open_loop"
    assert list(simulate_epas_open_loop(sweep=Sweep(1.0, 5.0, 0.1, 0.4)).signals.columns) == [
        "M_mot", "M_d", "theta_p", "omega_p", "M_tb", "omega_s"]


def test_parameter_file_of_the_truth_round_trips():
    from sysid.io.paramfile import ParameterFile

    res = simulate_epas_open_loop(perturb_parameters(EPAS, 5), sweep=Sweep(1.0, 5.0, 0.5, 0.4))
    pf = ParameterFile.from_toml(res.parameter_file().to_toml())
    assert pf.parameters == res.parameters
    assert pf.extra["truth"]["c_p"] == 20.0
    assert pf.extra["truth"]["sensors"]["theta_p_quantum"] == 1e-4


def test_perturb_parameters_is_seeded_and_bounded():
    a, b, c = perturb_parameters(EPAS, 9), perturb_parameters(EPAS, 9), perturb_parameters(EPAS, 10)
    assert a == b and a != c and a.i_mot == EPAS.i_mot
    ratios = np.array([getattr(a, n) / getattr(EPAS, n) for n in EPAS.names() if n != "i_mot"])
    assert np.all((ratios >= 0.7) & (ratios <= 1.4)) and np.ptp(ratios) > 0.05


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(ParameterError):
        simulate_epas_open_loop(sweep=Sweep(1.0, 2.0, 0.1, 0.4), fs=3000.0)
    with pytest.raises(ParameterError):
        simulate_epas_open_loop(sweep=Sweep(1.0, 2.0, 0.1, 0.4), start_time_ns=0)
    with pytest.raises(ParameterError):
        SensorSpec(delay_samples=2)
    with pytest.raises(ParameterError):
        RackLoad(c_p=-1.0)


@pytest.mark.slow
def test_ten_minutes_of_closed_loop_simulate_20x_faster_than_real_time():
    t0 = time.perf_counter()
    res = simulate_ffb_closed_loop(sweep=Sweep(0.01, 15.0, 600.0, math.radians(1.0)), seed=1)
    elapsed = time.perf_counter() - t0
    assert res.n_samples == 600_001
    assert 600.0 / elapsed >= 20.0, f"only {600.0 / elapsed:.1f}x real time"
