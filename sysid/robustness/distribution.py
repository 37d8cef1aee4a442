"""The fitted plant as a distribution: log-normal physical parameters from a fit's covariance.

A grey-box fit (:mod:`sysid.identification`) works in log-parameters, and its covariance
is, to first order, that of ln θ (:meth:`sysid.identification.result.FitResult.log_covariance`):
C = R ∘ (σ/θ)(σ/θ)ᵀ with R the correlation and σ the standard errors. Sampling
ln θ ~ N(ln θ̂, C) gives plants that are positive by construction, whose median is the
fitted plant, and whose spread is the fit's. With several logs fitted one by one
(``sysid fit --per-file``) the spread of the per-log fits is the other source
(:meth:`PlantDistribution.from_fits`): between-log scatter plus the mean within-fit
covariance (the law of total variance).

The fixed parameters (i_mot, and any parameter the fit held) do not vary.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sysid.errors import ParameterError
from sysid.frozen import freeze_fields
from sysid.system.parameters import SteeringParameters

__all__ = ["PlantDistribution", "PlantSamples", "parameter_columns"]

NAMES = SteeringParameters.names()


def parameter_columns(values: np.ndarray, *, column_axis: bool = False
                      ) -> dict[str, np.ndarray]:
    """(n, 7) parameters as ``{name: (n,) array}``, the batched form the model functions
    take (:func:`sysid.system.model.response`, :func:`sysid.system.loops.closed_loop_poles`);
    ``column_axis`` gives each array a trailing axis of length 1 (to broadcast against a
    grid)."""
    return {n: (values[:, k, None] if column_axis else values[:, k])
            for k, n in enumerate(NAMES)}


@dataclass(frozen=True, eq=False)
class PlantSamples:
    """Plants drawn from a :class:`PlantDistribution`: one row of parameters per sample.

    Attributes
    ----------
    values : numpy.ndarray
        (n, 7), SI, columns in the order of :meth:`SteeringParameters.names`.
    nominal : SteeringParameters
        The plant the distribution is centred on (its median).
    seed : int or None
        Seed of the generator that drew them.
    """

    values: np.ndarray
    nominal: SteeringParameters
    seed: int | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.ndim != 2 or v.shape[1] != len(NAMES) or not np.all(np.isfinite(v) & (v > 0)):
            raise ParameterError(f"samples: expected an (n, {len(NAMES)}) array of finite "
                                 f"positive parameters, got shape {v.shape}")
        object.__setattr__(self, "values", v)
        freeze_fields(self, ("values",))

    def __len__(self) -> int:
        return self.values.shape[0]

    def parameters(self, i: int) -> SteeringParameters:
        """Sample ``i`` as :class:`SteeringParameters`."""
        return SteeringParameters(**dict(zip(NAMES, self.values[int(i)].tolist(), strict=True)))

    def as_frame(self) -> pd.DataFrame:
        """The samples as a DataFrame (index ``sample``, one column per parameter)."""
        return pd.DataFrame(self.values, columns=list(NAMES)).rename_axis("sample")

    def take(self, index: Sequence[int]) -> PlantSamples:
        return PlantSamples(self.values[np.asarray(index, dtype=int)], self.nominal, self.seed)


@dataclass(frozen=True, eq=False)
class PlantDistribution:
    """Log-normal distribution of the steering parameters around a fitted plant.

    Attributes
    ----------
    nominal : SteeringParameters
        The median plant.
    names : tuple of str
        The uncertain parameters (the fit's free ones).
    log_covariance : numpy.ndarray
        (k, k) covariance of ln θ of ``names``.
    source : str
        Where the spread comes from, in words (for tables and reports).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> d = PlantDistribution(EPAS, ("J_s",), np.array([[0.01 ** 2]]), "example")
    >>> s = d.sample(2000, seed=1)
    >>> round(float(np.median(s.values[:, 1]) / EPAS.J_s), 2)
    1.0
    """

    nominal: SteeringParameters
    names: tuple[str, ...]
    log_covariance: np.ndarray
    source: str = "fit covariance"

    def __post_init__(self) -> None:
        names = tuple(self.names)
        unknown = [n for n in names if n not in NAMES]
        if unknown:
            raise ParameterError(f"uncertain parameters: unknown names {unknown}; expected some "
                                 f"of {list(NAMES)}")
        C = np.asarray(self.log_covariance, dtype=float)
        if C.shape != (len(names), len(names)):
            raise ParameterError(f"log_covariance: expected {len(names)}x{len(names)}, got "
                                 f"{C.shape}")
        bad = [n for n, v in zip(names, np.diag(C), strict=True) if not math.isfinite(v)]
        if bad or not np.all(np.isfinite(C)):
            raise ParameterError(
                f"the fit's covariance is not finite for {bad or list(names)} (parameters not "
                "identifiable): no distribution of plants can be drawn from it"
            )
        if np.any(np.abs(C - C.T) > 1e-12 * max(1.0, float(np.max(np.abs(C))))):
            raise ParameterError("log_covariance: expected a symmetric matrix")
        lam = np.linalg.eigvalsh(C) if C.size else np.zeros(0)
        if lam.size and lam[0] < -1e-9 * max(float(lam[-1]), 0.0) - 1e-300:
            raise ParameterError(f"log_covariance: not positive semi-definite (smallest "
                                 f"eigenvalue {lam[0]:.3g})")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "log_covariance", C)
        freeze_fields(self, ("log_covariance",))

    # -- constructors ----------------------------------------------------------------------
    @classmethod
    def from_parameter_file(cls, pf: Any) -> PlantDistribution:
        """From a parameter file of ``sysid fit`` ([stderr] and [correlation]).

        Raises
        ------
        ParameterError
            The file has no [stderr] (e.g. a preset): there is no spread to sample.
        """
        names, cov = pf.covariance()
        if not names:
            raise ParameterError(
                "the parameter file has no [stderr]: no fitted uncertainty to sample from "
                "(use a file written by `sysid fit`)"
            )
        source = "fit covariance" if pf.correlation else \
            "fit standard errors (no [correlation] in the file: taken as uncorrelated)"
        return cls._from_covariance(pf.parameters, names, cov, source)

    @classmethod
    def from_fit(cls, result: Any) -> PlantDistribution:
        """From a :class:`~sysid.identification.result.FitResult` of the steering model."""
        return cls.from_parameter_file(result.to_parameter_file(result.system or "epas"))

    @classmethod
    def _from_covariance(cls, nominal: SteeringParameters, names: Sequence[str],
                         cov: np.ndarray, source: str) -> PlantDistribution:
        v = np.array([getattr(nominal, n) for n in names])
        with np.errstate(invalid="ignore"):
            C = np.asarray(cov, dtype=float) / np.outer(v, v)
        return cls(nominal, tuple(names), C, source)

    @classmethod
    def from_fits(cls, fits: Sequence[Any]) -> PlantDistribution:
        """From several fits of one plant (parameter files, e.g. ``sysid fit --per-file``).

        Centre: the geometric mean of the fits. Covariance of ln θ: the scatter of the
        per-log values (ddof 1) plus the mean of the fits' own log-covariances (the law
        of total variance), so two logs already give a full-rank, honest spread.
        """
        if len(fits) < 2:
            raise ParameterError(f"from_fits: expected at least 2 fits, got {len(fits)}")
        dists = [cls.from_parameter_file(pf) for pf in fits]
        names = tuple(n for n in NAMES if all(n in d.names for d in dists))
        if not names:
            raise ParameterError("from_fits: the fits have no free parameter in common")
        logs = np.array([[math.log(getattr(d.nominal, n)) for n in names] for d in dists])
        within = np.mean([d.log_covariance[np.ix_([d.names.index(n) for n in names],
                                                   [d.names.index(n) for n in names])]
                          for d in dists], axis=0)
        between = np.cov(logs, rowvar=False, ddof=1).reshape(len(names), len(names))
        centre = dict(dists[0].nominal.as_dict())
        centre.update({n: math.exp(m) for n, m in zip(names, logs.mean(axis=0), strict=True)})
        return cls(SteeringParameters(**centre), names, between + within,
                   f"spread of {len(fits)} per-log fits")

    # -- derived distributions and samples -------------------------------------------------
    def scaled(self, factor: float) -> PlantDistribution:
        """The same distribution with every standard deviation multiplied by ``factor``."""
        f = float(factor)
        if not math.isfinite(f) or f < 0:
            raise ParameterError(f"scale factor: expected a finite value >= 0, got {factor!r}")
        return PlantDistribution(self.nominal, self.names, self.log_covariance * f * f,
                                 self.source if f == 1 else f"{self.source}, sigma x{f:g}")

    def relative_stderr(self) -> dict[str, float]:
        """Standard deviation of ln θ per uncertain parameter (≈ the relative stderr)."""
        return {n: float(math.sqrt(max(c, 0.0)))
                for n, c in zip(self.names, np.diag(self.log_covariance), strict=True)}

    def _factor(self) -> np.ndarray:
        """F with F Fᵀ = C (symmetric square root by eigh: defined for singular C)."""
        lam, V = np.linalg.eigh(self.log_covariance)
        return V * np.sqrt(np.clip(lam, 0.0, None))[None, :]

    def _plants(self, log_offsets: np.ndarray) -> np.ndarray:
        base = np.array([getattr(self.nominal, n) for n in NAMES])
        out = np.repeat(base[None, :], log_offsets.shape[0], axis=0)
        cols = [NAMES.index(n) for n in self.names]
        # θ = θ̂·exp(δ): exactly the nominal where δ = 0
        out[:, cols] = base[cols][None, :] * np.exp(log_offsets)
        return out

    def sample(self, n: int, *, seed: int | None = None) -> PlantSamples:
        """``n`` plants with ln θ ~ N(ln θ̂, C), from ``numpy.random.default_rng(seed)``."""
        n = int(n)
        if n < 1:
            raise ParameterError(f"number of samples: expected >= 1, got {n}")
        z = np.random.default_rng(seed).standard_normal((n, len(self.names)))
        return PlantSamples(self._plants(z @ self._factor().T), self.nominal, seed)

    def principal_plants(self, k_sigma: float, *, n_directions: int | None = None,
                         rtol: float = 1e-6) -> PlantSamples:
        """The nominal and the plants at ±``k_sigma`` along the principal directions of C.

        Directions are the eigenvectors of the log-covariance, largest variance first;
        those with a variance below ``rtol`` times the largest are left out (they move
        the plant by nothing). Row 0 is the nominal.
        """
        lam, V = np.linalg.eigh(self.log_covariance)
        order = np.argsort(lam)[::-1]
        keep = [i for i in order if lam[i] > rtol * max(float(lam[order[0]]), 0.0)
                and lam[i] > 0] if lam.size else []
        if n_directions is not None:
            keep = keep[:int(n_directions)]
        offsets = [np.zeros(len(self.names))]
        for i in keep:
            d = float(k_sigma) * math.sqrt(lam[i]) * V[:, i]
            offsets += [d, -d]
        return PlantSamples(self._plants(np.array(offsets)), self.nominal)

    def summary(self) -> dict[str, Any]:
        return {"source": self.source, "nominal": self.nominal.as_dict(),
                "uncertain": list(self.names), "relative_std": self.relative_stderr()}
