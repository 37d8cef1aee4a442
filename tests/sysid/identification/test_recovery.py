"""Tier (c): seeded simulated sweeps (sysid.simulation) with parameters scaled by [0.7, 1.4].

EPAS open loop: J_p, J_s, c_tb within 5 %, dampings within 15 %. FFb closed loop,
indirect route: J_s, c_tb within 5 %; the resonance lies above the sweep, so J_p
is reported weakly identifiable. Statistical coverage over 20 seeds: slow-marked.
"""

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
    below 0.85 (error bars too small) and above 0.99 (too wide: then nearly
    every seed would fall inside, as the old noise-shape estimate did on FFb).
    """
    z = []
    for seed in range(300, 320):
        true, res = _fit(system, seed, duration_s=60.0, direct=False)
        z += [(res.values[n] - getattr(true, n)) / res.stderr[n] for n in res.free]
    cover = np.mean(np.abs(np.array(z)) <= 1.96)
    assert 0.85 <= cover <= 0.99, cover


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
