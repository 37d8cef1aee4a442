"""Simulated sine-sweep experiments of the paper (section II-B), at 1 kHz.

The public namespace of :mod:`sysid.simulation`:

* :func:`simulate_epas_open_loop` — EPAS motor-torque sweep, free steering
  wheel, rack load M_d = c_p·θp + M_load logged as ``M_d``;
* :func:`simulate_ffb_closed_loop` — FFb pinion-angle reference sweep under
  the classical position controller, executed in discrete time at 1 ms;
* :func:`simulate_for_fit`, :func:`recording_from_simulation` — seeded scenarios for
  recovery studies, and a result as a :class:`~sysid.recording.Recording`;
* :class:`SimulationResult`, :class:`Sweep`, :class:`SensorSpec`,
  :class:`RackLoad`, :class:`CoulombFriction`, :func:`perturb_parameters`.

Write a result as an MCAP log with :func:`sysid.io.mcap_writer.write_mcap`.

Examples
--------
>>> from sysid.simulation import simulate_epas_open_loop, Sweep
>>> r = simulate_epas_open_loop(sweep=Sweep(0.5, 5.0, 2.0, 0.4), seed=0)
>>> r.n_samples
2001
"""

from sysid.simulation.discrete import build_kernel, lsim_modal, zoh
from sysid.simulation.experiments import (
    DISCRETIZATION,
    FS_HZ,
    START_TIME_NS,
    SimulationResult,
    default_epas_sweep,
    default_ffb_controller,
    default_ffb_sweep,
    perturb_parameters,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
)
from sysid.simulation.scenarios import recording_from_simulation, simulate_for_fit
from sysid.simulation.sensors import CoulombFriction, RackLoad, SensorSpec, quantize
from sysid.simulation.sweep import Sweep

__all__ = [
    "DISCRETIZATION",
    "FS_HZ",
    "START_TIME_NS",
    "CoulombFriction",
    "RackLoad",
    "SensorSpec",
    "SimulationResult",
    "Sweep",
    "build_kernel",
    "default_epas_sweep",
    "default_ffb_controller",
    "default_ffb_sweep",
    "lsim_modal",
    "perturb_parameters",
    "quantize",
    "recording_from_simulation",
    "simulate_epas_open_loop",
    "simulate_ffb_closed_loop",
    "simulate_for_fit",
    "zoh",
]
