"""sysid.analysis: cut-off, margins, step responses, sweeps vs hand values and python-control."""

import math

import control
import numpy as np
import pytest

from sysid import analysis as an
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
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
