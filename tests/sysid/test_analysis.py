"""sysid.analysis: cut-off, margins, step responses, sweeps vs hand values and python-control."""

import math

import control
import numpy as np
import pytest

from sysid import analysis as an
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.errors import ParameterError
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS


def test_cutoff_of_first_order_lag_by_hand():
    for fc in (0.7, 5.0, 42.0):
        tau = 1.0 / (2 * np.pi * fc)
        assert an.cutoff_hz(control.tf([1.0], [tau, 1.0])) == pytest.approx(fc, rel=1e-9)


def test_cutoff_ignores_resonant_peak_before_the_fall():
    wn, zeta = 2 * np.pi * 10.0, 0.1
    sys = control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2])
    met = an.tracking_metrics(sys)
    # |T| = 1/√2 solved by hand: x = (ω/ωn)², (1 − x)² + (2ζ)² x = 2
    b = 4 * zeta**2 - 2
    x = (-b + math.sqrt(b * b + 4)) / 2
    assert met.cutoff_hz == pytest.approx(10.0 * math.sqrt(x), rel=1e-8)
    assert met.peak_db == pytest.approx(-20 * np.log10(2 * zeta * math.sqrt(1 - zeta**2)), abs=0.01)


def test_cutoff_from_sampled_frf_interpolates():
    f = np.logspace(-1, 2, 300)
    tau = 1.0 / (2 * np.pi * 3.0)
    resp = 1.0 / (1 + 2j * np.pi * f * tau)
    assert an.cutoff_hz((f, resp)) == pytest.approx(3.0, rel=1e-3)
    assert math.isnan(an.cutoff_hz((f, np.ones_like(resp))))


def test_epas_classical_cutoff_reproduces_paper():
    """Paper section IV-B: the classical EPAS controller cuts off at ≈ 6.35 Hz."""
    met = an.controller_metrics(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    assert abs(met.cutoff_hz - 6.35) < 0.1


@pytest.mark.parametrize("params,gains", [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)], ids=["e", "f"])
def test_cutoff_falls_monotonically_with_arm_inertia(params, gains):
    ctrls = {"classical": ClassicalPosition.from_gains(gains),
             "static_torque_feedback": StaticTorqueFeedback.from_gains(gains)}
    df = an.sweep_arm_inertia(params, ctrls, np.linspace(0.0, 0.1, 11))
    for _, g in df.groupby("controller"):
        assert g["stable"].all()
        assert np.all(np.diff(g["cutoff_hz"].to_numpy()) < 0)
        assert g["cutoff_change_pct"].iloc[0] == 0.0


def test_ffb_torque_pi_cutoff_does_not_fall_with_arm_inertia():
    """Fig. 3b: the torque controller keeps its bandwidth when the driver couples."""
    df = an.sweep_arm_inertia(FFB, {"torque_pi": TorquePI.from_gains(FFB_GAINS)},
                              np.linspace(0.0, 0.1, 11))
    cut = df["cutoff_hz"].to_numpy()
    assert df["stable"].all()
    assert np.all(cut >= cut[0] - 1e-9)


def test_rack_stiffness_sweep_is_tidy():
    df = an.sweep_rack_stiffness(EPAS, {"classical": ClassicalPosition.from_gains(EPAS_GAINS)},
                                 [0.0, 50.0, 100.0])
    assert list(df.columns[:3]) == ["controller", "c_p", "cutoff_hz"]
    assert len(df) == 3 and df["stable"].all()


@pytest.mark.parametrize("params,gains", [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)], ids=["e", "f"])
def test_margins_match_python_control(params, gains):
    ctrl = ClassicalPosition.from_gains(
        gains, omega_filter_hz=15.0, reference_derivatives="filtered"
    )
    K, G = ctrl.state_space(), SteeringModel(params).state_space()
    L = -K[0, 1:] * G[1:, 2]
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L, returnall=False)
    ours = an.margins(SteeringModel(params), ctrl)
    assert ours.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert ours.gain_crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-3)
    if ours.gain_margin_db is not None and np.isfinite(gm):
        assert ours.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=0.05)


def test_loop_gains_reduce_to_paper_definitions():
    model = SteeringModel(EPAS)
    ctrl = StaticTorqueFeedback.from_gains(EPAS_GAINS)
    f = np.logspace(-1, 2, 50)
    G23, G43 = model.frequency_response(f, ("G23", "G43"))
    lg = an.loop_gains(model, ctrl, f)
    np.testing.assert_allclose(lg["L0"], ctrl.K_theta(f) * G23, rtol=1e-12)
    np.testing.assert_allclose(lg["Delta"], 1 / (1 - ctrl.alpha1p * G43), rtol=1e-12)
    np.testing.assert_allclose(lg["L_input"], an.plant_input_loop_gain(model, ctrl, f), rtol=1e-12)


def test_step_response_figures_match_step_info():
    model, ctrl = SteeringModel(FFB), ClassicalPosition.from_gains(FFB_GAINS)
    step = an.step_response(model, ctrl, t_end_s=1.0)
    info = control.step_info(an.tracking(model, ctrl), T=step.time_s)
    assert step.final_value == pytest.approx(1.0, rel=1e-9)
    assert step.overshoot_pct == pytest.approx(info["Overshoot"], rel=1e-6)
    assert step.output[-1] == pytest.approx(1.0, abs=0.01)
    assert 0 < step.rise_time_s < step.settling_time_s


def test_control_effort_at_low_frequency_is_damping_times_speed():
    """Slow tracking: the motor only overcomes the viscous damping, M_mot ≈ (b_s + b_p) jω/i_mot."""
    f = np.array([1e-3])
    u = an.control_effort(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS), f)
    expected = (EPAS.b_s + EPAS.b_p) * 2j * np.pi * f / EPAS.i_mot
    np.testing.assert_allclose(u, expected, rtol=2e-2)


def test_compare_rows_have_stable_names():
    rows = an.compare(FFB, {"classical": ClassicalPosition.from_gains(FFB_GAINS)}, [0.0, 0.5])
    assert rows[0]["stable"] and not rows[1]["stable"]  # eq. 4: FFb loses stability near 0.27
    assert math.isnan(rows[1]["cutoff_hz"])


def test_results_are_read_only_all_the_way_down():
    from sysid.robustness import arm_inertia_sweep

    c = ClassicalPosition.from_gains(EPAS_GAINS)
    sweep = arm_inertia_sweep(EPAS, c, J_arm=np.array([0.0, 0.057]))
    step = an.step_response(SteeringModel(EPAS), c, t_end_s=0.1)
    for array in (sweep.eigenvalues, sweep.max_real, step.output):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.0


# -- disk margins ---------------------------------------------------------------------------
def _pc_loop_gain(model, ctrl, dt=None):
    """L at the plant input built by python-control alone: −K_y·P (K's feedback columns),
    continuous, or the c2d-ZOH plant with the controller's Euler form at ``dt``."""
    P = control.ss(*model.matrices())[1:4, 2]          # M_mot -> [θp, ωp, M_tb]
    r = ctrl.realization()
    if dt is None and r.is_proper:
        return -(control.ss(r.A, r.B[:, 1:], r.C, r.D0[:, 1:]) * P)
    if dt is None:   # the ideal PID: β3 s on ωp, proper only in the product with G33
        s = control.tf("s")
        Ls = [(float(r.D0[0, j]) + float(r.D1[0, j]) * s
               + control.tf(control.ss(r.A, r.B[:, j:j + 1], r.C, 0))) * control.tf(P[j - 1, 0])
              for j in (1, 2, 3)]
        return control.minreal(-(Ls[0] + Ls[1] + Ls[2]), verbose=False)
    n = r.order
    K = control.ss(np.eye(n) + dt * r.A, dt * r.B[:, 1:], r.C, r.D0[:, 1:], dt)
    return -(K * control.c2d(P, dt, "zoh"))


def _pc_disk(L, f_peak_hz, skew=0.0, f_max_hz=2000.0):
    """python-control's disk margins on a grid of its own over 1 mHz .. ``f_max_hz`` and a
    dense one within ±2 % of the peak our search found (its result is the grid's worst)."""
    f = np.concatenate([np.logspace(-3, np.log10(f_max_hz), 1501),
                        np.linspace(0.98, 1.02, 801) * f_peak_hz])
    f = np.sort(f[f <= f_max_hz])
    return control.disk_margins(L, 2 * np.pi * f, skew=skew)


def test_disk_gain_phase_by_hand():
    """Balanced α = 1: gains [1/3, 3], phase 2 atan(1/2); σ = 1 (the disk of S), α = 1/2:
    [1/(1+α), 1/(1−α)] = [2/3, 2], cos φ = (1 + 4/3)/(2/3 + 2) = 7/8; α = 2 balanced: the
    disk is the right half plane (no upper gain bound, 90°); α = 4: both unbounded."""
    lo, hi, ph = an.disk_gain_phase([1.0, 2.0, 4.0])
    np.testing.assert_allclose(lo[:1], [20 * np.log10(1 / 3)], rtol=1e-14)
    np.testing.assert_allclose(hi[:1], [20 * np.log10(3.0)], rtol=1e-14)
    np.testing.assert_allclose(ph, np.degrees(2 * np.arctan(np.array([0.5, 1.0, 2.0]))),
                               rtol=1e-12)
    assert np.isinf(hi[1]) and hi[1] > 0 and lo[1] == -np.inf and lo[2] == -np.inf
    lo, hi, ph = an.disk_gain_phase(0.5, skew=1.0)
    assert float(lo) == pytest.approx(20 * np.log10(2 / 3), rel=1e-14)
    assert float(hi) == pytest.approx(20 * np.log10(2.0), rel=1e-14)
    assert float(ph) == pytest.approx(np.degrees(np.arccos(7 / 8)), rel=1e-12)


@pytest.mark.parametrize("k", [0.25, 1.0, 10.0])
def test_disk_margin_of_double_integrator_lag_by_hand(k):
    """L = k/(s(s+1)): |S − T|² = 1 + 4kω²/((k − ω²)² + ω²), largest at ω² = k, so the
    balanced α = 2/√(1 + 4k) at f = √k/(2π); and python-control agrees at every skew."""
    def L(q, f):
        s = 2j * np.pi * f
        return k / (s * (s + 1.0))

    f = an.MARGIN_GRID_HZ
    d = an.disk_margins_batch(L, L(None, f)[None], f, L_limit=np.zeros(1))
    assert d["disk_margin"][0] == pytest.approx(2 / math.sqrt(1 + 4 * k), rel=1e-13)
    assert d["disk_margin_hz"][0] == pytest.approx(math.sqrt(k) / (2 * math.pi), rel=1e-6)
    assert d["disk_phase_margin_deg"][0] == pytest.approx(
        math.degrees(2 * math.atan(1 / math.sqrt(1 + 4 * k))), rel=1e-12)
    for skew in (-0.3, 0.5, 1.0):
        d = an.disk_margins_batch(L, L(None, f)[None], f, skew=skew, L_limit=np.zeros(1),
                                  L_zero=np.full(1, np.inf))
        DM, DGM, DPM = _pc_disk(control.tf([k], [1.0, 1.0, 0.0]), d["disk_margin_hz"][0], skew)
        assert d["disk_margin"][0] == pytest.approx(DM, rel=1e-7)    # pc: grid maximum only
        assert d["disk_phase_margin_deg"][0] == pytest.approx(DPM, rel=1e-6)
        lo, hi = d["disk_gain_margin_low_db"][0], d["disk_gain_margin_high_db"][0]
        if np.isfinite(lo):   # python-control's one figure is min(1/γ_min, γ_max), inf if γ_min ≤ 0
            assert min(-lo, hi) == pytest.approx(DGM, rel=1e-6)


def test_disk_margin_supremum_at_zero_frequency():
    """σ = −1 measures T: with k = 1/4, T = k/(s² + s + k) is critically damped, |T| ≤ 1 with
    the supremum 1 as ω → 0 (beyond the grid): α = 1 at f = 0, once the limit is given."""
    def L(q, f):
        s = 2j * np.pi * f
        return 0.25 / (s * (s + 1.0))

    f = an.MARGIN_GRID_HZ
    d = an.disk_margins_batch(L, L(None, f)[None], f, skew=-1.0, L_limit=np.zeros(1),
                              L_zero=np.full(1, np.inf))
    assert d["disk_margin"][0] == 1.0 and d["disk_margin_hz"][0] == 0.0
    inner = an.disk_margins_batch(L, L(None, f)[None], f, skew=-1.0)
    assert 1.0 < inner["disk_margin"][0] < 1.0 + 1e-3      # at the grid's first point


def test_disk_margin_of_integrator_is_two():
    """L = k/s: (S − T)/2 = (s − k)/(2(s + k)), of modulus 1/2 at every ω: α = 2, the gain
    may rise without bound or fall to 0 (−inf dB), the phase change by 90°."""
    f = an.MARGIN_GRID_HZ
    d = an.disk_margins_batch(lambda q, fq: 3.0 / (2j * np.pi * fq), 3.0 / (2j * np.pi * f)[None],
                              f, L_limit=np.zeros(1))
    assert d["disk_margin"][0] == pytest.approx(2.0, rel=1e-12)
    assert d["disk_gain_margin_low_db"][0] < -200.0         # γ_min = 0 to rounding
    assert d["disk_gain_margin_high_db"][0] > 200.0
    assert d["disk_phase_margin_deg"][0] == pytest.approx(90.0, rel=1e-9)


@pytest.mark.parametrize("params,gains", [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)], ids=["e", "f"])
@pytest.mark.parametrize("omega_filter_hz", [None, 15.0], ids=["ideal", "w15"])
def test_disk_margins_match_python_control_classical(params, gains, omega_filter_hz):
    model = SteeringModel(params)
    ctrl = ClassicalPosition.from_gains(gains, omega_filter_hz=omega_filter_hz)
    for dt in (None, 1e-3) if omega_filter_hz else (None,):
        ours = an.margins(model, ctrl, dt=dt)
        DM, DGM, DPM = _pc_disk(_pc_loop_gain(model, ctrl, dt), ours.disk_margin_hz,
                                f_max_hz=2000.0 if dt is None else 500.0)
        assert ours.disk_margin == pytest.approx(DM, rel=1e-6)
        assert ours.disk_gain_margin_high_db == pytest.approx(DGM, rel=1e-6)
        assert ours.disk_gain_margin_low_db == pytest.approx(-DGM, rel=1e-6)
        assert ours.disk_phase_margin_deg == pytest.approx(DPM, rel=1e-6)
        # a disk margin is never more than the classical margins it guarantees
        assert ours.disk_phase_margin_deg <= ours.phase_margin_deg
        if ours.gain_margin_db is not None:
            assert ours.disk_gain_margin_high_db <= abs(ours.gain_margin_db)


def test_disk_margin_skew_matches_python_control():
    model = SteeringModel(FFB)
    ctrl = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    for skew in (-0.6, 0.4):
        ours = an.margins(model, ctrl, skew=skew)
        DM, DGM, DPM = _pc_disk(_pc_loop_gain(model, ctrl), ours.disk_margin_hz, skew)
        assert ours.disk_skew == skew
        assert ours.disk_margin == pytest.approx(DM, rel=1e-6)
        assert ours.disk_phase_margin_deg == pytest.approx(DPM, rel=1e-6)
        lo, hi = ours.disk_gain_margin_low_db, ours.disk_gain_margin_high_db
        assert lo != pytest.approx(-hi)                   # a skewed disk is not symmetric in dB
        assert min(-lo, hi) == pytest.approx(DGM, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("system,params", [("epas", EPAS), ("ffb", FFB)])
def test_disk_margins_match_python_control_hinf(system, params):
    """The default H∞ controller (synthesized in process), continuous and at 1 kHz."""
    from sysid.controllers.synthesis import default_hinf_controller

    model, ctrl = SteeringModel(params), default_hinf_controller(system, params)
    for dt, f_max in ((None, 2000.0), (1e-3, 500.0)):
        ours = an.margins(model, ctrl, dt=dt)
        DM, DGM, DPM = _pc_disk(_pc_loop_gain(model, ctrl, dt), ours.disk_margin_hz,
                                f_max_hz=f_max)
        assert ours.disk_margin == pytest.approx(DM, rel=1e-6)
        assert ours.disk_gain_margin_high_db == pytest.approx(DGM, rel=1e-6)
        assert ours.disk_phase_margin_deg == pytest.approx(DPM, rel=1e-6)
        assert ours.disk_margin < 2.0 and 0 < ours.disk_margin_hz <= 500.0


def test_sampled_margins_approach_the_continuous_ones_at_a_fast_rate():
    """The Euler controller and the ZOH lose phase ≈ ω·dt: at 1 kHz the sampled loop's
    margins are below the continuous ones, at 100 kHz equal to a fraction of a percent."""
    model = SteeringModel(EPAS)
    ctrl = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=15.0)
    cont = an.margins(model, ctrl)
    fast, rig = an.margins(model, ctrl, dt=1e-5), an.margins(model, ctrl, dt=1e-3)
    assert fast.disk_margin == pytest.approx(cont.disk_margin, rel=2e-3)
    assert fast.phase_margin_deg == pytest.approx(cont.phase_margin_deg, rel=2e-3)
    assert rig.disk_margin < cont.disk_margin and rig.phase_margin_deg < cont.phase_margin_deg
    with pytest.raises(ParameterError, match="omega_filter_hz"):
        an.margins(model, ClassicalPosition.from_gains(EPAS_GAINS), dt=1e-3)


def test_disk_margin_of_an_unstable_loop_is_zero():
    """FFb classical at J_arm = 0.5 kg·m² is unstable (eq. 4): no disk margin at all; the
    sampled loop at a 5 ms step (the 15 Hz-filtered PID on the aliased resonance) likewise."""
    m = an.margins(SteeringModel(FFB, J_arm=0.5), ClassicalPosition.from_gains(FFB_GAINS))
    assert m.disk_margin == 0.0 and m.disk_phase_margin_deg == 0.0 and m.disk_margin_hz is None
    ctrl = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0)
    from sysid.system.loops import sampled_loop, zoh_plant

    d = ctrl.discrete(5e-3, "euler", derivative_inputs=True)
    assert not sampled_loop(zoh_plant(FFB, 5e-3), d).is_stable()
    assert an.margins(SteeringModel(FFB), ctrl, dt=5e-3).disk_margin == 0.0
    assert an.margins(SteeringModel(FFB), ctrl, dt=2e-3).disk_margin > 0.0


def test_margins_summary_keeps_its_keys_and_is_json_safe():
    import json

    m = an.margins(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    s = m.summary()
    assert list(s)[:4] == ["phase_margin_deg", "gain_margin_db", "gain_crossover_hz",
                           "phase_crossover_hz"]
    assert {"disk_margin", "disk_gain_margin_low_db", "disk_gain_margin_high_db",
            "disk_phase_margin_deg", "disk_margin_hz", "disk_skew"} <= set(s)
    json.dumps(s, allow_nan=False)
    assert an.Margins(40.0, 6.0, 1.0, 2.0).disk_margin is None      # built without them


def test_sampled_torque_pi_leaves_the_free_rotation_out():
    """The torque PI does not read θp: the free rotation (z = 1 to rounding) is no loop
    pole, as in the continuous loop, so its disk margin at 1 kHz is python-control's."""
    model, ctrl = SteeringModel(FFB, J_arm=0.5), TorquePI.from_gains(FFB_GAINS)
    ours = an.margins(model, ctrl, dt=1e-3)
    DM, _, DPM = _pc_disk(_pc_loop_gain(model, ctrl, 1e-3), ours.disk_margin_hz, f_max_hz=500.0)
    assert ours.disk_margin == pytest.approx(DM, rel=1e-6)
    assert ours.disk_phase_margin_deg == pytest.approx(DPM, rel=1e-6)
