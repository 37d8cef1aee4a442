"""The options of the parametric fit, :class:`FitSettings` (frozen; STYLE: no global state).

:func:`sysid.fit` takes them as ``options=FitSettings(...)`` or as keyword arguments,
which are laid over the options (``dataclasses.replace``) by
:func:`sysid.options.with_overrides`, the rule of every solver. The name differs
from :class:`sysid.fleet.FitOptions`, which holds the options of one log's job in a
batch (signal map, system, controller), not the solver's.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from typing import Any

from sysid.errors import ParameterError

__all__ = ["MIN_COHERENCE", "NOISE_MODELS", "WEIGHTINGS", "FitSettings"]

#: Points with a lower coherence are left out of the fit.
MIN_COHERENCE = 0.2
#: The weightings of the cost (None and "none": the plain NRMSE).
WEIGHTINGS = (None, "none", "ml", "coherence", "relative", "error")
#: The noise models behind the standard errors ("auto" is "hac").
NOISE_MODELS = ("auto", "known", "hac", "residual", "frf", "constant")


@dataclass(frozen=True)
class FitSettings:
    """How :func:`sysid.fit` fits: band, weighting, multistart and noise model.

    Attributes
    ----------
    band : (f0, f1) Hz, optional
        Fit band; default the data's excitation band, else all points.
    weighting : {None, "none", "ml", "coherence", "relative"}
        None: the paper's summed NRMSE (docs/architecture.md); "ml": maximum
        likelihood, the errors of a log's channels at each point whitened jointly by
        their covariance from the estimator's noise model (``FitData.noise``), Σ eᴴC⁻¹e
        (the efficient estimator for independent points, its weights not taken from
        the responses they weigh);
        "coherence": each point weighted by γ²; "relative": by 1/|H_meas| (relative
        complex error, every frequency counts alike — for responses spanning decades,
        e.g. angle per torque). "error" (weights from the FRF's own random-error
        bound, which comes from the same noisy data and biases the estimate) is
        deprecated: it now means "ml".
    min_coherence : float
        Points with a lower coherence are left out (default :data:`MIN_COHERENCE`).
    min_points : int, optional
        Fewest points per channel (default max(6, number of free parameters)).
    n_random : int
        Random-search samples around each physical guess (0: guesses only).
    guesses : {"data", "initial"}
        The starts of the local searches: "data", the model's initial values and the
        guesses it derives from the data (``GreyBoxModel.initial_guesses``); "initial",
        its initial values alone (a fit started at a known optimum: each log of a joint
        fit, started at the joint fit's).
    seed : int
        Seed of the random search (the fit is deterministic).
    max_nfev : int
        Evaluations per local search.
    system : str, optional
        ``"epas"``/``"ffb"``, carried into the result and parameter file.
    method : str, optional
        Label of how the data were obtained (default from the data).
    noise : {"auto", "known", "hac", "residual", "frf", "constant"}
        Noise model behind the standard errors. "known" ("auto" when every log
        carries one, ``FitData.noise``, and none is the record's response, estimator
        "sweep", or the weighting is "ml"): the estimator's own noise covariance, lines
        shared between neighbouring estimates included; the sandwich of the cost
        with it, tested by a χ² lack-of-fit test and widened by the misfit when that
        fails. "hac" ("auto" otherwise): the
        residuals with their correlation across frequency (Newey–West, Andrews'
        lags), which covers the FRF's random error and a misfit alike;
        "residual": the same with independent frequencies (White); "frf": the
        shape across frequency from the FRF's random error (variance, else
        coherence), "constant": constant per channel, both scaled per channel by
        the robust residual variance and independent across frequency.

    Raises
    ------
    ParameterError
        An unknown weighting or noise model, a band that is not two finite numbers,
        a coherence outside [0, 1], a negative count (n_random, seed) or one below 1
        (max_nfev, min_points), a system or method that is not a string.

    Examples
    --------
    >>> s = FitSettings(n_random=0)
    >>> s.n_random, s.noise, s.resolved_noise
    (0, 'auto', 'hac')
    >>> FitSettings(weighting="bogus")
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: weighting: expected one of (None, 'none', 'ml', 'coherence', \
'relative', 'error'), got 'bogus'
    """

    band: tuple[float, float] | None = None
    weighting: str | None = None
    min_coherence: float = MIN_COHERENCE
    min_points: int | None = None
    n_random: int = 256
    guesses: str = "data"
    seed: int = 0
    max_nfev: int = 80
    system: str | None = None
    method: str | None = None
    noise: str = "auto"

    def __post_init__(self) -> None:
        if self.weighting == "error":
            warnings.warn("weighting='error' is deprecated: its weights came from the noisy "
                          "responses they weigh; it now means 'ml' (the estimator's noise "
                          "model)", DeprecationWarning, stacklevel=3)
            object.__setattr__(self, "weighting", "ml")
        if self.weighting not in WEIGHTINGS:
            raise ParameterError(f"weighting: expected one of {WEIGHTINGS}, "
                                 f"got {self.weighting!r}")
        if self.guesses not in ("data", "initial"):
            raise ParameterError(f"guesses: expected 'data' or 'initial', got {self.guesses!r}")
        if self.noise not in NOISE_MODELS:
            raise ParameterError(f"noise: expected one of {NOISE_MODELS}, got {self.noise!r}")
        if self.band is not None:
            object.__setattr__(self, "band", _band(self.band))
        if not _real(self.min_coherence) or not 0.0 <= self.min_coherence <= 1.0:
            raise ParameterError(f"min_coherence: expected a number in [0, 1], "
                                 f"got {self.min_coherence!r}")
        for name, low in (("n_random", 0), ("max_nfev", 1), ("seed", 0)):
            _check_count(name, getattr(self, name), low)
        if self.min_points is not None:
            _check_count("min_points", self.min_points, 1)
        for name in ("system", "method"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ParameterError(f"{name}: expected a str or None, got {value!r}")

    @property
    def resolved_noise(self) -> str:
        """The noise model used without data: ``"auto"`` is ``"hac"``.

        With data, :func:`sysid.fit` makes ``"auto"`` ``"known"`` when every log carries
        its estimator's noise model (``FitData.noise``).
        """
        return "hac" if self.noise == "auto" else self.noise


def _real(value: Any) -> bool:
    """Whether ``value`` is a finite real number (not a bool)."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def _check_count(name: str, value: Any, low: int) -> None:
    """Raise unless ``value`` is an integer of at least ``low``."""
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < low:
        raise ParameterError(f"{name}: expected an integer >= {low}, got {value!r}")


def _band(band: Any) -> tuple[float, float]:
    """``band`` as two finite floats (their order is the fit's to check)."""
    try:
        f0, f1 = (float(f) for f in band)
    except (TypeError, ValueError):
        raise ParameterError(f"band: expected (f0, f1) in Hz, got {band!r}") from None
    if not (math.isfinite(f0) and math.isfinite(f1)):
        raise ParameterError(f"band: expected finite (f0, f1) in Hz, got {band!r}")
    return f0, f1
