"""The frozen result of a parametric fit (:class:`FitResult`), read-only all the way down."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.frozen import read_only, thawed
from sysid.identification.greybox import GreyBoxModel, SteeringGreyBox
from sysid.system.model import channel_units
from sysid.system.parameters import SteeringParameters

__all__ = ["FitResult"]


def _finite_or_none(v: Any) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True, eq=False)
class FitResult:
    """Parameters of a grey-box fit with their uncertainty and the fit quality.

    Attributes
    ----------
    values : mapping name -> float
        Every model parameter (fixed ones included), SI.
    stderr : mapping name -> float or None
        Standard error of each free parameter (None for fixed ones; inf when
        not identifiable): the sandwich covariance of the estimating equations
        at the optimum, the per-channel noise scaled by the residual variance
        (robust median scale; shape across frequency from the FRF's random error
        when known, else each point's own residual).
    correlation : ndarray (n_free, n_free)
        Correlation of the free parameters (order of :attr:`free`).
    rmse, nrmse : mapping channel -> float
        RMSE in the channel's FRF units and NRMSE (the definition in
        ``docs/architecture.md``: ‖H_model − H_meas‖₂ / ‖H_meas‖₂, complex, over the
        fit grid; all logs together).
    cost : float
        The minimized cost: the (weighted) NRMSE summed over channels, averaged
        over logs.
    band_hz : (float, float)
    channels : tuple of str
    starts_tried, starts_agreeing : int
        Local searches run, and how many ended at the best optimum (cost within
        0.1 %, parameters within 2 %).
    warnings : tuple of str
        Poor identifiability (|correlation| > 0.99, relative stderr > 25 %, a
        resonance outside the band), a parameter ending on a bound.
    at_bound, weakly_identifiable : tuple of str
        Parameters on a bound; parameters with a relative stderr above 25 % or
        set by a resonance outside the band.
    correlated : tuple of (str, str)
        Pairs with |correlation| > 0.99 (only a combination is well identified).
    method : str
        ``"open_loop"``, ``"indirect"``, ``"closed_loop_direct"`` or ``"given"``.
    sampling : mapping or None
        The ZOH / transport delay included in the model evaluation.
    files : tuple of str
    model : GreyBoxModel
    data : tuple of FitData
        The measured FRFs on the fit grid (for plots and residuals).
    extra : mapping
        Further results, e.g. ``{"direct": <FitResult of the direct closed-loop fit>}``.

    Every mapping is read-only (``types.MappingProxyType``, nested ones too), the
    arrays are not writeable; :meth:`summary` gives plain JSON-safe containers.

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.identification import FitData, MassDamper, fit
    >>> f = np.linspace(0.5, 5.0, 30)
    >>> data = FitData.from_arrays(f, {"v": 1 / (2.0 * 2j * np.pi * f + 3.0)})  # m = 2, b = 3
    >>> r = fit(data, model=MassDamper.create())
    >>> round(r.values["m"], 6), round(r.rmse["v"], 9)
    (2.0, 0.0)
    >>> r.values["m"] = 1.0
    Traceback (most recent call last):
    ...
    TypeError: 'mappingproxy' object does not support item assignment
    """

    values: Mapping[str, float]
    stderr: Mapping[str, float | None]
    free: tuple[str, ...]
    correlation: np.ndarray
    rmse: Mapping[str, float]
    nrmse: Mapping[str, float]
    cost: float
    band_hz: tuple[float, float]
    channels: tuple[str, ...]
    units: Mapping[str, str]
    meanings: Mapping[str, str]
    n_points: Mapping[str, int]
    starts_tried: int
    starts_agreeing: int
    warnings: tuple[str, ...]
    at_bound: tuple[str, ...]
    weakly_identifiable: tuple[str, ...]
    method: str
    sampling: Mapping[str, Any] | None
    files: tuple[str, ...]
    model: GreyBoxModel = field(repr=False)
    data: tuple[Any, ...] = field(repr=False)
    weighting: str | None = None
    correlated: tuple[tuple[str, str], ...] = ()
    nfev: int = 0
    system: str | None = None
    characteristic_hz: Mapping[str, float] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "correlation",
                           read_only(np.asarray(self.correlation, dtype=float)))
        for name in ("values", "stderr", "rmse", "nrmse", "units", "meanings", "n_points",
                     "characteristic_hz", "extra"):
            object.__setattr__(self, name, read_only(dict(getattr(self, name))))
        for name in ("free", "band_hz", "channels", "warnings", "at_bound",
                     "weakly_identifiable", "files", "data", "correlated"):
            object.__setattr__(self, name, read_only(tuple(getattr(self, name))))
        if self.sampling is not None:
            object.__setattr__(self, "sampling", read_only(dict(self.sampling)))

    # -- views ---------------------------------------------------------------------------------
    @property
    def fixed(self) -> tuple[str, ...]:
        return tuple(n for n in self.values if n not in self.free)

    def relative_stderr(self, name: str) -> float:
        se = self.stderr.get(name)
        return math.nan if se is None else float(se) / abs(self.values[name])

    def correlation_of(self, a: str, b: str) -> float:
        return float(self.correlation[self.free.index(a), self.free.index(b)])

    def response(self, channel: str, freq_hz: Any) -> np.ndarray:
        """Model response of ``channel`` at the fitted values (sampling of the first log)."""
        return self.model.frequency_response(self.values, freq_hz, (channel,))[0]

    def parameters(self) -> SteeringParameters:
        """The fitted values as :class:`SteeringParameters` (steering model only)."""
        if not isinstance(self.model, SteeringGreyBox):
            raise ParameterError(f"{type(self.model).__name__} fit: not a steering model")
        return self.model.to_parameters(self.values)

    @property
    def direct(self) -> FitResult | None:
        """The direct closed-loop fit reported beside the indirect one (if any)."""
        return self.extra.get("direct")

    # -- output --------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (NaN/inf written as None)."""
        params = {}
        for name, value in self.values.items():
            fixed = name not in self.free
            params[name] = {
                "value": _finite_or_none(value),
                "stderr": None if fixed else _finite_or_none(self.stderr.get(name)),
                "unit": self.units.get(name, ""),
                "fixed": fixed,
            }
        out: dict[str, Any] = {
            "system": self.system,
            "method": self.method,
            "parameters": params,
            "rmse": {k: _finite_or_none(v) for k, v in self.rmse.items()},
            "nrmse": {k: _finite_or_none(v) for k, v in self.nrmse.items()},
            "rmse_units": {k: _unit(k) for k in self.rmse},
            "cost": _finite_or_none(self.cost),
            "band_hz": [float(self.band_hz[0]), float(self.band_hz[1])],
            "channels": list(self.channels),
            "n_points": {k: int(v) for k, v in self.n_points.items()},
            "weighting": self.weighting,
            "starts_tried": int(self.starts_tried),
            "starts_agreeing": int(self.starts_agreeing),
            "warnings": list(self.warnings),
            "at_bound": list(self.at_bound),
            "weakly_identifiable": list(self.weakly_identifiable),
            "correlated": [list(p) for p in self.correlated],
            "correlation": {
                "names": list(self.free),
                "matrix": [[_finite_or_none(v) for v in row] for row in self.correlation],
            },
            "sampling": thawed(self.sampling),
            "characteristic_hz": {k: _finite_or_none(v) for k, v in self.characteristic_hz.items()},
            "files": list(self.files),
            "cost_per_file": {k: _finite_or_none(v)
                              for k, v in self.extra.get("cost_per_file", {}).items()},
        }
        if self.direct is not None:
            out["direct_closed_loop"] = self.direct.summary()
        return out

    def to_parameter_file(self, system: str | None = None):
        """The parameter file of ``sysid fit`` (:class:`sysid.io.paramfile.ParameterFile`).

        The format is described in ``docs/architecture.md``.

        Raises
        ------
        ParameterError
            The system is unknown, or the model is not the steering model.
        """
        from sysid.io.paramfile import ParameterFile

        system = system or self.system
        if system is None:
            raise ParameterError("to_toml: the system ('epas' or 'ffb') is unknown; pass system=")
        params = self.parameters()
        stderr = {n: float(self.stderr[n]) for n in SteeringParameters.names()
                  if n in self.free and self.stderr.get(n) is not None
                  and math.isfinite(float(self.stderr[n]))}
        fit_table: dict[str, Any] = {
            "method": self.method,
            "channels": list(self.channels),
            "band_hz": [float(self.band_hz[0]), float(self.band_hz[1])],
            "rmse": {k: float(v) for k, v in self.rmse.items()},
            "nrmse": {k: float(v) for k, v in self.nrmse.items()},
            "cost": float(self.cost),
            "files": list(self.files),
        }
        if self.sampling:
            fit_table["sampling"] = thawed(self.sampling)
        if "c_p" in self.values:
            fit_table["c_p"] = float(self.values["c_p"])
        if self.warnings:
            fit_table["warnings"] = list(self.warnings)
        return ParameterFile(system=system, parameters=params, stderr=stderr, fit=fit_table)

    def to_toml(self, system: str | None = None) -> str:
        """The parameter file text (TOML, ``docs/architecture.md``) of a steering fit."""
        return self.to_parameter_file(system).to_toml()

    def table(self) -> str:
        """A plain-text table like the paper's Table I, with standard errors and RMSE."""
        lines = [f"{'symbol':<8} {'value':>12} {'stderr':>11} {'rel':>7}  {'unit':<12} meaning"]
        for name, value in self.values.items():
            se = self.stderr.get(name) if name in self.free else None
            if name not in self.free:
                se_txt, rel_txt = "fixed", ""
            elif se is None or not math.isfinite(se):
                se_txt, rel_txt = "inf", ""
            else:
                se_txt, rel_txt = f"{se:.4g}", f"{100 * se / abs(value):.1f}%"
            lines.append(f"{name:<8} {value:>12.5g} {se_txt:>11} {rel_txt:>7}  "
                         f"{self.units.get(name, ''):<12} {self.meanings.get(name, '')}")
        lines.append("")
        lines.append(f"{'channel':<16} {'RMSE':>10} {'NRMSE':>8}  unit")
        for ch in self.channels:
            lines.append(f"{ch:<16} {self.rmse[ch]:>10.4g} {self.nrmse[ch]:>8.4f}  {_unit(ch)}")
        lines.append(f"cost (summed NRMSE) {self.cost:.4f}; band {self.band_hz[0]:g}–"
                     f"{self.band_hz[1]:g} Hz; {self.starts_agreeing}/{self.starts_tried} starts "
                     "agree")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)


def _unit(channel: str) -> str:
    try:
        return channel_units(channel)
    except ParameterError:
        return ""
