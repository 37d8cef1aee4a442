"""Tier (c): seeded simulated sweeps (sysid.simulation) with parameters scaled by [0.7, 1.4].

EPAS open loop: J_p, J_s, c_tb within 5 %, dampings within 15 %. FFb closed loop,
indirect route: J_s, c_tb within 5 %; the resonance lies above the sweep, so J_p
is reported weakly identifiable. Statistical coverage over 20 seeds: slow-marked.
"""

import dataclasses

import numpy as np
import pytest

import sysid
from sysid.identification.pipeline import fit_logs
from sysid.simulation import recording_from_simulation, simulate_for_fit

DAMPINGS = ("b_s", "k_tb", "b_p")


def _fit(system, seed, duration_s=120.0, **kw):
    true, sim = simulate_for_fit(system, seed, duration_s=duration_s)
    return true, fit_logs([sysid.estimate(recording_from_simulation(sim))], **kw)


def _rel(res, true, name):
    return res.values[name] / getattr(true, name) - 1.0


@pytest.mark.parametrize("seed", [11, 12])
def test_epas_open_loop_recovery(seed):
    true, res = _fit("epas", seed)
    assert res.method == "open_loop" and res.sampling["zoh"] is True
    for n in ("J_p", "J_s", "c_tb"):
        assert abs(_rel(res, true, n)) < 0.05, (n, _rel(res, true, n))
    for n in DAMPINGS:
        assert abs(_rel(res, true, n)) < 0.15, (n, _rel(res, true, n))
    assert res.starts_agreeing >= 2
    assert max(res.nrmse.values()) < 0.1


@pytest.mark.parametrize("seed", [21, 22])
def test_ffb_closed_loop_indirect_recovery(seed):
    true, res = _fit("ffb", seed)
    assert res.method == "indirect"
    for n in ("J_s", "c_tb"):
        assert abs(_rel(res, true, n)) < 0.05, (n, _rel(res, true, n))
    # the resonance (≈ 47 Hz for Table I) is far above the 15 Hz sweep
    assert res.characteristic_hz["resonance_hz"] > res.band_hz[1]
    assert "J_p" in res.weakly_identifiable
    assert res.relative_stderr("J_p") > res.relative_stderr("J_s")
    # the direct closed-loop fit is reported beside it and agrees on J_s, c_tb
    d = res.direct
    assert d is not None and d.method == "closed_loop_direct"
    for n in ("J_s", "c_tb"):
        assert abs(_rel(d, true, n)) < 0.05, (n, _rel(d, true, n))


@pytest.mark.slow
@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_stderr_coverage_over_20_seeds(system):
    """Pooled over every free parameter and 20 seeds, |estimate − truth| <= 1.96·stderr.

    Nominal 0.95; with 20 seeds (the parameters of one seed move together, so
    about 40 independent draws) the binomial 3σ band is ±0.10: the test fails
    below 0.85 (error bars too small). Error bars too wide show in the spread of
    the z-scores (the old noise-shape estimate gave 0.3–0.5 on the EPAS dampings):
    its 3σ band for ~40 draws is ±0.33 around 1. (All 120 inside ±1.96σ, cover 1.0,
    has probability 0.95⁴⁰ ≈ 0.13 with right error bars, so cover alone cannot say
    "too wide".)
    """
    z = []
    for seed in range(300, 320):
        true, res = _fit(system, seed, duration_s=60.0, direct=False)
        z += [(res.values[n] - getattr(true, n)) / res.stderr[n] for n in res.free]
    z = np.array(z)
    cover = np.mean(np.abs(z) <= 1.96)
    assert cover >= 0.85, cover
    assert 0.67 <= np.std(z) <= 1.33, np.std(z)


def test_epas_without_logged_rack_torque_fits_c_p():
    """Without M_d the rack stiffness stays in the loop: c_p is fitted beside the rest."""
    from sysid.recording import Recording

    true, sim = simulate_for_fit("epas", 13, duration_s=120.0)
    rec = recording_from_simulation(sim)
    rec = Recording(rec.signals.drop(columns=["M_d"]), rec.metadata)
    res = fit_logs([sysid.estimate(rec)])
    assert "c_p" in res.free
    assert sysid.fit(rec).values == res.values  # the same default model through sysid.fit
    assert res.values["c_p"] == pytest.approx(sim.c_p, rel=0.15)
    for n in ("J_s", "c_tb", "J_p"):
        assert abs(_rel(res, true, n)) < 0.05, (n, _rel(res, true, n))


def _without_kernel(data):
    return data.replace(channel_data=tuple(dataclasses.replace(c, kernel=None)
                                           for c in data.channel_data))


def test_a_plant_moving_at_the_record_ends_costs_the_fit_nothing():
    """The rack load keeps the EPAS moving at both ends of the record: the fit solves for
    the free responses from the end states (SweepKernel, variable projection) and recovers
    the plant as from a log whose load is quiet.

    Noise-free sensors, so only the estimate's own errors remain. The transient terms are
    exact for the sampled plant; what is left is the estimate's floor (the hold correction
    of the continuous rack torque, the model's aliasing and kernel approximations:
    measured 1e-7 to 3e-6 of the parameters on 60-s sweeps) and the load's own part of the
    measured rack ratio H_d in the hold correction. So the fits of the moving and the
    quiet log agree within 1e-6 on the inertias and the stiffness and 1e-5 on the
    dampings. The same data without the terms (the kernel taken off) leave J_s, c_tb, J_p
    off by ten times more than the fit with them (measured 2.7e-5 against 1.3e-6).
    """
    from sysid.simulation.experiments import simulate_epas_open_loop
    from sysid.simulation.sensors import RackLoad, SensorSpec
    from sysid.simulation.sweep import Sweep

    true, _ = simulate_for_fit("epas", 31, duration_s=1.0)
    exact = SensorSpec(**{f: 0.0 for f in SensorSpec.__dataclass_fields__
                          if f != "delay_samples"})
    data = []
    for load in (RackLoad(noise_std=0.0), RackLoad(noise_std=0.1)):
        sim = simulate_epas_open_loop(true, sweep=Sweep(0.1, 20.0, 60.0, 0.4, kind="log"),
                                      seed=31, sensors=exact, load=load)
        data.append(sysid.estimate(recording_from_simulation(sim)))
    quiet, moving = (fit_logs([d], direct=False) for d in data)
    untreated = fit_logs([_without_kernel(data[1])], direct=False)
    for n, tol in (("J_s", 1e-6), ("c_tb", 1e-6), ("J_p", 1e-6),
                   ("b_s", 1e-5), ("k_tb", 1e-5), ("b_p", 1e-5)):
        assert abs(moving.values[n] / quiet.values[n] - 1) < tol, n
    for n in ("J_s", "c_tb", "J_p"):
        assert abs(_rel(untreated, true, n)) > 10 * abs(_rel(moving, true, n)), n


def test_indirect_route_takes_the_plant_out_bin_by_bin():
    """The indirect route inverts the loop at every DFT bin of the sweep estimate and then
    averages with its kernel, which the model is seen through. Inverting the kernel's
    average instead leaves ½σ² of the map's curvature: on this noise-free 120-s FFb
    sweep c_tb 1.7e-4 off (measured), about its standard error at the shipped noise;
    bin by bin 1.3e-5 (the rest is the two-point kernel's σ⁴ term)."""
    from sysid.controllers import from_spec
    from sysid.identification.routes import controller_pair, indirect_fit_data
    from sysid.simulation.sensors import SensorSpec

    exact = SensorSpec(**{f: 0.0 for f in SensorSpec.__dataclass_fields__
                          if f != "delay_samples"})
    true, sim = simulate_for_fit("ffb", 1000, duration_s=120.0, sensors=exact)
    data = sysid.estimate(recording_from_simulation(sim), estimator="sweep")  # the bin-by-bin path
    by_bin = fit_logs([data], direct=False)
    how = data.info["controller_discretization"]
    pair = controller_pair(from_spec(data.info["controller"]), dt=how["dt"], method=how["method"])
    pointwise = fit_logs([indirect_fit_data(data.closed, pair)], direct=False)
    for n in ("J_s", "c_tb"):
        assert abs(_rel(by_bin, true, n)) < 4e-5, n
    assert abs(_rel(pointwise, true, "c_tb")) > 3 * abs(_rel(by_bin, true, "c_tb"))
