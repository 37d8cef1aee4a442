"""Do the fit's error bars cover the truth? Seeded simulated sweeps, every identification route.

One *trial* simulates the logs of one seeded plant (the preset scaled by
factors in [0.7, 1.4], :func:`sysid.simulation.simulate_for_fit`), estimates
and fits them as ``sysid fit`` does, and returns, per free parameter, the
estimate, its standard error and the truth. Over many seeds the fraction with
``|estimate − truth| <= 1.96·stderr`` should be 0.95. The routes:

* ``"open_loop"`` — one EPAS open-loop log (120 s sweep);
* ``"indirect"`` — one FFb closed-loop log, the indirect route;
* ``"direct"`` — the same log, the direct closed-loop fit;
* ``"joint"`` — two EPAS logs of one plant (120 s and 60 s sweeps) fitted together;
* ``"per_file"`` — those two logs fitted one by one (both fits count).

``noise_scale`` multiplies the shipped logs' sensor noise (θp, M_tb) and the
EPAS rack-load noise. :func:`disagreement_trial` runs the "logs disagree"
test on two logs of one plant, or of two plants whose c_tb differ.

``benchmarks/coverage_fit.py`` runs the study; the slow tests
(``test_statistics.py``) run a few seeds. A test harness, not library code: it
lives beside the tests that use it and is imported as
``tests.sysid.identification.coverage_harness`` with the repository root on
``sys.path``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from sysid.estimation import estimate
from sysid.identification.pipeline import fit_logs
from sysid.simulation import recording_from_simulation, simulate_for_fit
from sysid.simulation.experiments import simulate_epas_open_loop
from sysid.simulation.sensors import RackLoad, SensorSpec
from sysid.simulation.sweep import Sweep

__all__ = ["ROUTES", "disagreement_trial", "trial"]

ROUTES = ("open_loop", "indirect", "direct", "joint", "per_file")

#: The second EPAS log of the joint and per-file routes: a shorter sweep, another seed.
_SECOND_LOG = Sweep(0.1, 20.0, 60.0, 0.4, kind="log")


def _noise(system: str, scale: float) -> dict[str, Any]:
    base = SensorSpec()
    kw: dict[str, Any] = {"sensors": dataclasses.replace(
        base, theta_p_noise_std=base.theta_p_noise_std * scale,
        M_tb_noise_std=base.M_tb_noise_std * scale)}
    if system == "epas":
        load = RackLoad()
        kw["load"] = dataclasses.replace(load, noise_std=load.noise_std * scale)
    return kw


def _epas_pair(seed: int, scale: float, true=None, duration_s: float = 120.0):
    kw = _noise("epas", scale)
    t, sim = simulate_for_fit("epas", seed, duration_s=duration_s, **kw)
    true = t if true is None else true
    if true is not t:
        sim = simulate_epas_open_loop(true, sweep=Sweep(0.1, 20.0, duration_s, 0.4, kind="log"),
                                      seed=seed, **kw)
    second = simulate_epas_open_loop(true, sweep=_SECOND_LOG, seed=seed + 100_000, **kw)
    return true, [estimate(recording_from_simulation(s, f"sim-{k}"))
                  for k, s in enumerate((sim, second))]


def trial(route: str, seed: int, noise_scale: float = 1.0, *,
          duration_s: float = 120.0) -> list[tuple[str, float, float, float]]:
    """One seeded trial: ``[(name, estimate, stderr, truth), ...]`` over the route's fits.

    Raises
    ------
    ValueError
        An unknown route.
    """
    if route not in ROUTES:
        raise ValueError(f"route: expected one of {ROUTES}, got {route!r}")
    if route in ("open_loop", "joint", "per_file"):
        if route == "open_loop":
            true, sim = simulate_for_fit("epas", seed, duration_s=duration_s,
                                         **_noise("epas", noise_scale))
            results = [fit_logs([estimate(recording_from_simulation(sim))])]
        else:
            true, logs = _epas_pair(seed, noise_scale, duration_s=duration_s)
            results = [fit_logs(logs)] if route == "joint" else [fit_logs([lg]) for lg in logs]
    else:
        true, sim = simulate_for_fit("ffb", seed, duration_s=duration_s,
                                     **_noise("ffb", noise_scale))
        r = fit_logs([estimate(recording_from_simulation(sim))], direct=route == "direct")
        results = [r if route == "indirect" else r.direct]
    out = []
    for r in results:
        for n in r.free:
            if hasattr(true, n):
                out.append((n, float(r.values[n]), float(r.stderr[n]), float(getattr(true, n))))
    return out


def disagreement_trial(seed: int, c_tb_ratio: float = 1.0, noise_scale: float = 1.0) -> bool:
    """Whether the joint fit of two EPAS logs warns that the logs disagree.

    The second log is of the same plant, with c_tb times ``c_tb_ratio``.
    """
    true, logs = _epas_pair(seed, noise_scale)
    if c_tb_ratio != 1.0:
        other = dataclasses.replace(true, c_tb=true.c_tb * c_tb_ratio)
        kw = _noise("epas", noise_scale)
        sim = simulate_epas_open_loop(other, sweep=_SECOND_LOG, seed=seed + 100_000, **kw)
        logs[1] = estimate(recording_from_simulation(sim, "sim-1"))
    r = fit_logs(logs)
    return any(w.startswith("the logs disagree") for w in r.warnings)
