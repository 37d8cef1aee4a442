"""What a fit found out about itself: :class:`FitDiagnostics` and its parts (all frozen).

A :class:`~sysid.identification.result.FitResult` carries them as ``diagnostics``:
whether the Jacobian was singular at the optimum, the noise model behind the
standard errors, every local search of the multistart (:class:`Candidate`), the
test that several logs are of one plant (:class:`Consistency`), the size of the
fitted record transient (:class:`TransientTerms`) and the best and least identified
parameter combinations (:class:`Identifiability`). :meth:`FitDiagnostics.as_extra`
gives them as the mapping ``FitResult.extra`` held before (deprecated).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.frozen import read_only, thawed

__all__ = ["Candidate", "Combination", "Consistency", "Disagreement", "FitDiagnostics",
           "Identifiability", "LackOfFit", "ParameterTest", "TransientTerms"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """Where one local search of the multistart ended.

    Attributes
    ----------
    cost : float
        The summed NRMSE there (the fit's cost, mean over logs).
    log_values : ndarray (n_free,)
        Natural logarithms of the free parameters, in the order of ``FitResult.free``
        (read-only).

    Examples
    --------
    >>> c = Candidate(0.25, [0.0, 1.0])
    >>> c.cost, c.log_values.tolist(), c.log_values.flags.writeable
    (0.25, [0.0, 1.0], False)
    """

    cost: float
    log_values: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "cost", float(self.cost))
        object.__setattr__(self, "log_values",
                           read_only(np.asarray(self.log_values, dtype=float)))


@dataclass(frozen=True)
class ParameterTest:
    """Cochran's Q of one parameter over the per-log fits, and its p-value."""

    chi2: float
    p_value: float


@dataclass(frozen=True)
class Disagreement:
    """The parameter whose per-log fits differ most, and the pair of logs that differ most.

    Attributes
    ----------
    parameter : str
    z : float
        Their difference in combined standard errors.
    relative_difference : float
        exp(ln θ_a − ln θ_b) − 1.
    logs : (str, str)
        File names of the two logs.
    """

    parameter: str
    z: float
    relative_difference: float
    logs: tuple[str, str]

    def __post_init__(self) -> None:
        object.__setattr__(self, "logs", tuple(self.logs))


@dataclass(frozen=True, eq=False)
class Consistency:
    """The test that several logs are of one plant (a joint fit of two or more logs).

    Either ``untested`` says why it was not run (a log that alone cannot be fitted or
    does not identify every parameter), or the other fields hold the test: Cochran's
    Q per parameter over the per-log fits, Bonferroni over the parameters.

    Attributes
    ----------
    untested : str or None
        Why the test was not run; None when it was.
    test : str
        The test's name.
    dof : int
        Degrees of freedom of each Q (logs − 1).
    p_value : float
        The smallest per-parameter p-value times the number of parameters (at most 1).
    alpha : float
        The false-alarm rate at which the logs are said to disagree.
    parameters : mapping name -> ParameterTest
    largest : Disagreement or None
    per_log, per_log_log_stderr : mapping file name -> (mapping name -> float)
        Each log's own fit: the values, and the standard errors of their logarithms.
    message : str
        The warning when the logs disagree.
    """

    untested: str | None = None
    test: str = ""
    dof: int = 0
    p_value: float = math.nan
    alpha: float = math.nan
    parameters: Mapping[str, ParameterTest] = field(default_factory=dict)
    largest: Disagreement | None = None
    per_log: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    per_log_log_stderr: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    message: str = ""

    def __post_init__(self) -> None:
        for name in ("parameters", "per_log", "per_log_log_stderr"):
            object.__setattr__(self, name, read_only(dict(getattr(self, name))))

    @property
    def disagree(self) -> bool:
        """Whether the test ran and found the logs of different plants (p < alpha)."""
        return self.untested is None and self.p_value < self.alpha

    def as_dict(self) -> dict[str, Any]:
        """The plain mapping (``FitResult.extra["consistency"]``, the summary's form)."""
        if self.untested is not None:
            return {"untested": self.untested}
        lg = self.largest
        return {"test": self.test, "dof": self.dof, "p_value": self.p_value,
                "alpha": self.alpha,
                "parameters": {n: {"chi2": t.chi2, "p_value": t.p_value}
                               for n, t in self.parameters.items()},
                "largest": None if lg is None else {
                    "parameter": lg.parameter, "z": lg.z,
                    "relative_difference": lg.relative_difference, "logs": list(lg.logs)},
                "per_log": thawed(self.per_log),
                "per_log_log_stderr": thawed(self.per_log_log_stderr),
                "message": self.message}


@dataclass(frozen=True, eq=False)
class TransientTerms:
    """The record transient fitted beside the parameters (sweep estimates with a kernel).

    Attributes
    ----------
    relative_size : mapping source -> (mapping channel -> float)
        ‖T‖/‖H‖ per log and channel at the optimum.
    terms_per_log : tuple of int
        Linear terms solved for per log (free responses at both ends, a level per
        channel).
    text : str
        The note the result prints.
    """

    relative_size: Mapping[str, Mapping[str, float]]
    terms_per_log: tuple[int, ...]
    text: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "relative_size", read_only(dict(self.relative_size)))
        object.__setattr__(self, "terms_per_log", tuple(int(n) for n in self.terms_per_log))

    def as_dict(self) -> dict[str, Any]:
        """The plain mapping (``FitResult.extra["transient"]``, the summary's form)."""
        return {"relative_size": thawed(self.relative_size),
                "terms_per_log": list(self.terms_per_log), "text": self.text}


@dataclass(frozen=True)
class Combination:
    """A combination of log-parameters (``"+0.71 ln J_s -0.71 ln J_p"``) and its stderr."""

    combination: str
    stderr: float


@dataclass(frozen=True, eq=False)
class Identifiability:
    """The best and the least identified combinations of the free log-parameters.

    Attributes
    ----------
    eigenvalues : tuple of float
        Of the log-parameter covariance, ascending (negative ones set to zero).
    names : tuple of str
        The free parameters, in the covariance's order.
    least, best : Combination
        Along the eigenvectors of the largest and the smallest eigenvalue.
    text : str
        The note the result prints when parameters are strongly correlated.
    """

    eigenvalues: tuple[float, ...]
    names: tuple[str, ...]
    least: Combination
    best: Combination
    text: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "eigenvalues", tuple(float(v) for v in self.eigenvalues))
        object.__setattr__(self, "names", tuple(self.names))

    def as_dict(self) -> dict[str, Any]:
        """The plain mapping (``FitResult.extra["identifiability"]``, the summary's form)."""
        return {"eigenvalues": list(self.eigenvalues), "names": list(self.names),
                "least": {"combination": self.least.combination, "stderr": self.least.stderr},
                "best": {"combination": self.best.combination, "stderr": self.best.stderr},
                "text": self.text}


@dataclass(frozen=True, eq=False)
class LackOfFit:
    """The χ² test of the residuals against the estimator's noise covariance (noise "known").

    T = Σ_p e_pᴴ C_p⁻¹ e_p over the points p of every log (e_p the residual of the
    log's channels at p, C_p the covariance of its FRF estimate there), at its minimum
    over the parameters (the fit's own cost, the summed NRMSE by default, is not T: its
    estimate can lie far above T's minimum where the noise varies by decades across the
    band; ``at_estimate`` keeps T there). For a model that holds, T is a sum of
    χ²-like terms: mean Σ k_p ν/(ν − k_p) (k_p channels, a covariance estimated on ν
    degrees of freedom) less what the minimum takes, about half the free parameters,
    variance Σ_{p,p'} k |ρ_pp'|² (ρ the correlation of neighbouring estimates that
    share lines). ``z`` is T standardized, ``dispersion`` T over its mean, and
    ``p_value`` T's upper tail as a scaled χ² with those two moments, T ≈ a·χ²_ν with
    a = σ²/(2μ) and ν = 2μ²/σ² (Satterthwaite's approximation; Box 1954): a sum of a few
    dozen χ²-like terms is skewed, and the normal tail had a 25-step stepped sine (ν ≈ 110)
    fail 3 of 48 right models at 1 % (this: 0 of 48, the p-values uniform to 0.10 below
    0.1); with hundreds of points it is the normal tail.

    Examples
    --------
    >>> t = LackOfFit(statistic=110.0, expected=100.0, std=10.0, points=50)
    >>> round(t.z, 3), t.passed, round(t.dispersion, 2)
    (1.0, True, 1.1)
    >>> t = LackOfFit(statistic=134.0, expected=100.0, std=math.sqrt(200.0), points=50)
    >>> round(t.p_value, 4), round(0.5 * math.erfc(t.z / math.sqrt(2.0)), 4)  # χ²_100; normal
    (0.0132, 0.0081)
    """

    statistic: float
    expected: float
    std: float
    points: int
    alpha: float = 0.01
    #: T at the fit's own estimate (None: not recorded); ``statistic`` is T at its minimum
    #: over the parameters, which the test reads: the fit's cost need not be the χ²
    at_estimate: float | None = None

    @property
    def z(self) -> float:
        return (self.statistic - self.expected) / self.std if self.std > 0 else math.inf

    @property
    def p_value(self) -> float:
        if not (self.std > 0 and self.expected > 0):
            return 0.0 if self.statistic > self.expected else 1.0
        from scipy.special import chdtrc  # scipy.stats' chi2.sf, without its import

        scale = self.std**2 / (2.0 * self.expected)
        return float(chdtrc(2.0 * self.expected**2 / self.std**2, self.statistic / scale))

    @property
    def passed(self) -> bool:
        return self.p_value >= self.alpha

    @property
    def dispersion(self) -> float:
        return self.statistic / self.expected if self.expected > 0 else math.inf

    @property
    def text(self) -> str:
        verdict = "passed" if self.passed else "FAILED"
        return (f"lack-of-fit χ² test {verdict} at {self.alpha:g}: the residuals are "
                f"{self.dispersion:.3g} times the noise the estimator measured "
                f"(z = {self.z:.3g}, p = {self.p_value:.3g}, {self.points} points)")

    def as_dict(self) -> dict[str, Any]:
        return {"statistic": self.statistic, "expected": self.expected, "std": self.std,
                "points": self.points, "z": self.z, "p_value": self.p_value,
                "passed": self.passed, "dispersion": self.dispersion, "alpha": self.alpha,
                "at_estimate": self.at_estimate}


@dataclass(frozen=True)
class FitDiagnostics:
    """How the fit went, beyond the values and their uncertainty (``FitResult.diagnostics``).

    Attributes
    ----------
    singular : bool
        The Gauss–Newton Hessian was singular at the optimum: no parameter is
        identifiable from these channels (the standard errors are infinite).
    noise_model : str or None
        The noise model behind the standard errors (``"hac"``, ``"residual"``,
        ``"frf"``, ``"constant"``).
    hac_lags : tuple of int
        Newey–West lags per log and grid (``"hac"`` and ``"residual"``).
    cost_per_file : mapping source -> float
        Each log's summed NRMSE at the optimum (weighted as in the cost).
    notes : tuple of str
        Information that is no warning: the transient's size, correlated pairs of
        well identified parameters, an untested consistency.
    candidates : tuple of Candidate
        Every local search that ended finite, best first.
    agreement : str or None
        How many local searches reached the best cost, in words.
    consistency : Consistency or None
        Several logs: the test that they are of one plant.
    transient : TransientTerms or None
        The record transient fitted beside the parameters.
    identifiability : Identifiability or None
        The best and least identified combinations (None when singular).
    lack_of_fit : LackOfFit or None
        The χ² test of the residuals against the estimator's noise covariance (noise
        model "known"); when it fails, the covariance is the least one above both the
        noise model's and the residuals' own (HAC) sandwich, and ``hac_lags`` are the
        HAC's lags.

    Examples
    --------
    >>> d = FitDiagnostics(singular=True, noise_model="hac", notes=["a note"])
    >>> d.singular, d.notes
    (True, ('a note',))
    >>> sorted(d.as_extra())[:3]
    ['agreement', 'consistency', 'cost_per_file']
    """

    singular: bool = False
    noise_model: str | None = None
    hac_lags: tuple[int, ...] = ()
    cost_per_file: Mapping[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    candidates: tuple[Candidate, ...] = ()
    agreement: str | None = None
    consistency: Consistency | None = None
    transient: TransientTerms | None = None
    identifiability: Identifiability | None = None
    lack_of_fit: LackOfFit | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "singular", bool(self.singular))
        object.__setattr__(self, "hac_lags", tuple(int(n) for n in self.hac_lags))
        object.__setattr__(self, "cost_per_file", read_only(dict(self.cost_per_file)))
        object.__setattr__(self, "notes", tuple(self.notes))
        object.__setattr__(self, "candidates", tuple(self.candidates))

    def as_extra(self) -> dict[str, Any]:
        """The mapping ``FitResult.extra`` held before these fields (same keys and values)."""
        def plain(part: Any) -> Any:
            return None if part is None else part.as_dict()

        return {"cost_per_file": dict(self.cost_per_file), "noise_model": self.noise_model,
                "hac_lags": list(self.hac_lags), "notes": self.notes,
                "consistency": plain(self.consistency), "transient": plain(self.transient),
                "identifiability": plain(self.identifiability), "agreement": self.agreement}
