"""Seeded sweep scenarios for recovery studies, and a simulation as a :class:`Recording`."""

from __future__ import annotations

import math
from typing import Any

from sysid.recording import Recording, RecordingMetadata
from sysid.simulation.experiments import (
    perturb_parameters,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
)
from sysid.simulation.sweep import Sweep
from sysid.system.presets import parameters_for

__all__ = ["recording_from_simulation", "simulate_for_fit"]


def recording_from_simulation(sim: Any, source: str | None = None) -> Recording:
    """A :class:`Recording` of a simulation result, metadata as its MCAP log would hold."""
    meta = sim.metadata()
    md = RecordingMetadata(
        source=source or f"sim-{sim.system}-seed{sim.seed}",
        format="simulation",
        time_source="log_time",
        start_time_ns=int(sim.start_time_ns),
        fs_hz=float(sim.fs),
        system=sim.system,
        experiment=sim.experiment,
        controller=None if sim.controller is None else sim.controller.to_spec(),
        i_mot=float(sim.parameters.i_mot),
        file_metadata=meta,
    )
    return Recording(sim.signals, md)


def simulate_for_fit(system: str, seed: int, *, duration_s: float = 120.0,
                     low: float = 0.7, high: float = 1.4, **kwargs: Any):
    """(true parameters, simulation) of a seeded sweep with the preset scaled by [low, high].

    EPAS: open-loop motor-torque log sweep 0.1–20 Hz, 0.4 N·m; FFb: closed-loop
    reference sweep 0.1–15 Hz, 1°, under the rig's controller. Default sensors
    (quantization and noise) and rack load.
    """
    true = perturb_parameters(parameters_for(system), seed, low=low, high=high)
    if system == "epas":
        sim = simulate_epas_open_loop(true, sweep=Sweep(0.1, 20.0, duration_s, 0.4, kind="log"),
                                      seed=seed, **kwargs)
    else:
        sim = simulate_ffb_closed_loop(
            true, sweep=Sweep(0.1, 15.0, duration_s, math.radians(1.0), kind="log"), seed=seed,
            **kwargs)
    return true, sim
