"""An H∞ position controller that holds on every plausible plant of the fit (beyond the paper).

The paper designs for the nominal plant (section III-B) and checks robustness over J_arm
(eq. 19). Here the structured fixed-order H∞ design (:func:`sysid.controllers.synthesis.
synthesize_hinf` with ``design_plants``) is run on a set of plants chosen from the
fitted distribution, with the same disc, ZOH, tracking-peak, sensitivity and J_arm
constraints on every one:

1. the nominal plant and the plants at ±kσ along the principal directions of the
   covariance (:meth:`PlantDistribution.principal_plants`, the ``n_directions`` of
   largest variance);
2. a few rounds of screening: the design is evaluated on ``screen`` plants sampled at
   kσ; the most unstable of those it fails on join the design set and the design is
   redone from the previous one (a warm start), until none fails or ``rounds`` end;
3. verification on ``verify`` fresh samples it was not designed on (another seed):
   stability over :data:`VERIFY_J_ARM` and γ = ‖F_l(P0(sample), K0)‖∞ of eq. (16) on each,
   beside the nominal design's failure rate on the same samples.

"At kσ" means the distribution with every standard deviation multiplied by k
(:meth:`PlantDistribution.scaled`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import ParameterError
from sysid.robustness.distribution import PlantDistribution, PlantSamples, parameter_columns
from sysid.system.loops import closed_loop_poles

__all__ = ["VERIFY_J_ARM", "RobustDesign", "robust_hinf", "stability_over_samples"]

#: Arm inertias at which a sampled loop must be stable to count as stable, kg·m²
#: (the synthesis' J_arm check grid up to 1 kg·m²).
VERIFY_J_ARM = (0.0, 0.01, 0.03, 0.057, 0.1, 0.3, 1.0)


def stability_over_samples(samples: PlantSamples | np.ndarray, controller: Any,
                           J_arm: tuple[float, ...] = VERIFY_J_ARM) -> np.ndarray:
    """Worst closed-loop real part over ``J_arm`` per sample ((n,), < 0: stable on all)."""
    values = samples.values if isinstance(samples, PlantSamples) else np.asarray(samples)
    lam = closed_loop_poles(parameter_columns(values, column_axis=True), controller,
                            J_arm=np.asarray(J_arm, dtype=float)[None, :])
    return lam.real.max(axis=-1).max(axis=-1)


def _gammas(samples: PlantSamples, K0: Any, weights: Any) -> np.ndarray:
    """‖F_l(P0(sample), K0)‖∞ of eq. (16) per sample (inf where that loop is unstable)."""
    from sysid.controllers.augmentation import generalized_plant
    from sysid.controllers.lft import closed_loop_check

    out = np.empty(len(samples))
    for i in range(len(samples)):
        P0 = generalized_plant(samples.parameters(i), weights)
        out[i] = closed_loop_check(P0, K0, 3, 1)[0]
    return out


@dataclass(frozen=True, eq=False)
class RobustDesign:
    """Result of :func:`robust_hinf`.

    Attributes
    ----------
    synthesis : HinfSynthesis
        The design over ``design_plants`` (verified on each by the synthesis).
    design_plants : PlantSamples
        The plants designed on; row 0 is the nominal.
    sigma : float
        k of "at kσ".
    rounds : int
        Screening rounds run.
    verification : pandas.DataFrame
        Per fresh sample: ``max_real_pole`` (worst over :data:`VERIFY_J_ARM`), ``stable``,
        ``gamma`` (robust design), ``nominal_max_real_pole``, ``nominal_stable`` (the
        nominal design, when given).
    distribution : PlantDistribution
    """

    synthesis: Any
    design_plants: PlantSamples
    sigma: float
    rounds: int
    verification: pd.DataFrame
    distribution: PlantDistribution

    @property
    def stable_fraction(self) -> float:
        return float(self.verification["stable"].mean())

    def summary(self) -> dict[str, Any]:
        """Flat numbers and strings (the ``robust`` section of the controller file)."""
        v = self.verification
        g = v["gamma"].to_numpy(dtype=float)
        out: dict[str, Any] = {
            "source": self.distribution.source, "sigma": self.sigma,
            "design_plants": len(self.design_plants), "rounds": self.rounds,
            "verified_samples": len(v), "verified_stable": int(v["stable"].sum()),
            "verified_J_arm_max": float(max(VERIFY_J_ARM)),
            "gamma_design_plants": float(self.synthesis.gamma_achieved),
            "gamma_verified_median": float(np.median(g)),
            "gamma_verified_q95": float(np.quantile(g, 0.95)),
            "gamma_verified_max": float(np.max(g)),
        }
        if "nominal_stable" in v:
            out["nominal_design_stable"] = int(v["nominal_stable"].sum())
        return out


def robust_hinf(distribution: PlantDistribution, weights: Any, *, sigma: float = 2.0,
                n_directions: int | None = 3, screen: int = 500, rounds: int = 3,
                add_per_round: int = 2, verify: int = 2000, seed: int = 0,
                nominal_controller: Any = None, progress: Callable[[str], None] | None = None,
                **synthesis_options: Any) -> RobustDesign:
    """A structured H∞ design over plants chosen from ``distribution`` (module docstring).

    Parameters
    ----------
    distribution : PlantDistribution
        The fitted plant (:meth:`PlantDistribution.from_parameter_file`).
    weights : HinfWeights
    sigma : float, default 2
        The design set and the samples are taken at ``sigma`` × the fitted spread.
    n_directions : int or None, default 3
        Principal directions whose ±σ plants start the design set (None: all).
    screen, rounds, add_per_round : int
        Screening samples per round, rounds, failing samples added per round.
    verify : int, default 2000
        Fresh samples of the final verification (seed ``seed + 1``; screening uses
        ``seed``).
    nominal_controller : controller, optional
        The nominal design, evaluated on the same fresh samples (its failure rate is
        reported beside).
    progress : callable, optional
        Called with a short stage name.
    **synthesis_options
        Passed to :func:`~sysid.controllers.synthesis.synthesize_hinf`.

    Returns
    -------
    RobustDesign

    Raises
    ------
    ParameterError
        ``sigma`` not finite and > 0, or counts below 1.
    InfeasibleError
        No design holds on the design set.
    """
    from sysid.controllers.synthesis import synthesize_hinf

    if not (math.isfinite(float(sigma)) and sigma > 0):
        raise ParameterError(f"sigma: expected a finite k > 0, got {sigma!r}")
    if min(screen, verify) < 1 or rounds < 0 or add_per_round < 1:
        raise ParameterError("screen, verify and add_per_round: expected >= 1; rounds >= 0")
    step = progress or (lambda _s: None)
    at_k = distribution.scaled(sigma)
    plants = at_k.principal_plants(1.0, n_directions=n_directions)
    nominal = distribution.nominal
    synthesis = None
    done_rounds = 0
    for r in range(rounds + 1):
        step(f"design on {len(plants)} plants")
        others = [plants.parameters(i) for i in range(1, len(plants))]
        synthesis = synthesize_hinf(nominal, weights, design_plants=others, start=synthesis,
                                    **synthesis_options)
        if r == rounds:
            break
        step(f"screening on {screen} samples (round {r + 1})")
        cand = at_k.sample(screen, seed=seed + 1000 * r)
        worst = stability_over_samples(cand, synthesis.controller)
        bad = np.nonzero(worst >= 0)[0]
        done_rounds = r + 1
        if bad.size == 0:
            break
        add = bad[np.argsort(-worst[bad])][:add_per_round]
        plants = PlantSamples(np.vstack([plants.values, cand.values[add]]), nominal)
    step(f"verification on {verify} fresh samples")
    fresh = at_k.sample(verify, seed=seed + 1)
    worst = stability_over_samples(fresh, synthesis.controller)
    table = {"sample": np.arange(verify), "max_real_pole": worst, "stable": worst < 0,
             "gamma": _gammas(fresh, synthesis.K0_reduced, weights)}
    if nominal_controller is not None:
        w0 = stability_over_samples(fresh, nominal_controller)
        table.update(nominal_max_real_pole=w0, nominal_stable=w0 < 0)
    return RobustDesign(synthesis, plants, float(sigma), done_rounds, pd.DataFrame(table),
                        distribution)
