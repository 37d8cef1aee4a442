"""Robustness of the controllers: over the driver's arm inertia, and over the fitted plant.

Two questions, one package:

* :mod:`sysid.robustness.arm` — the paper's: is the loop stable for every arm inertia
  J_arm ∈ [0, ∞) (eq. 19, Remark 3.2, Fig. 6a)? :func:`arm_inertia_sweep`,
  :func:`driver_port_root_locus`.
* :mod:`sysid.robustness.distribution` and :mod:`sysid.robustness.sampled` — beyond the
  paper: the fit gives a covariance of the physical parameters (or, with several logs, a
  spread of per-log fits). :class:`PlantDistribution` samples plants from it (log-normal,
  positive by construction) and :func:`evaluate_samples` forms every controller's closed
  loop on each sample and J_arm at once (batched, exact closed forms): cut-off, peak,
  margins, stability, per sample; :func:`summarize` gives the quantiles, the probability
  of instability and the worst case with the sample that causes it.
* :mod:`sysid.robustness.design` — a structured H∞ design that holds on a set of plants
  chosen from that distribution (``sysid synth --robust-to-fit``).
"""

from __future__ import annotations

from sysid.robustness.arm import ArmInertiaSweep, arm_inertia_sweep, driver_port_root_locus
from sysid.robustness.distribution import PlantDistribution, PlantSamples
from sysid.robustness.sampled import (
    SampledComparison,
    compare_samples,
    evaluate_samples,
    summarize,
)

__all__ = ["ArmInertiaSweep", "PlantDistribution", "PlantSamples", "SampledComparison",
           "arm_inertia_sweep", "compare_samples", "driver_port_root_locus", "evaluate_samples",
           "summarize"]
