"""The frozen result of a parametric fit (:class:`FitResult`), read-only all the way down."""

from __future__ import annotations

import math
import warnings as _warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.frozen import read_only, thawed
from sysid.identification.diagnostics import FitDiagnostics
from sysid.identification.gates import band_excess
from sysid.identification.greybox import MAY_VANISH, GreyBoxModel, SteeringGreyBox
from sysid.jsonsafe import json_safe
from sysid.system.model import channel_units
from sysid.system.parameters import SteeringParameters

__all__ = ["NRMSE_LIMIT", "REL_STDERR_LIMIT", "FitResult", "ResponseBand"]

#: A channel whose NRMSE exceeds this fails the fit's checks (:attr:`FitResult.ok`).
#: NRMSE is the complex misfit over the measured norm (``docs/architecture.md``), so
#: 0.2 is a model curve 20 % of the response away from the data on average — clearly
#: visible on a Bode plot, and a model that does not describe the log. The shipped
#: example logs fit at 0.002–0.07 per channel (joint and per-file fits, both
#: closed-loop routes), noise included; a fit in a band the sweep did not excite
#: ends near 1.
NRMSE_LIMIT = 0.2

#: A free parameter whose relative standard error exceeds this (100 %) fails the
#: checks: its ±1.96 σ interval then includes zero and every value of the same order,
#: so the number says nothing about the plant.
REL_STDERR_LIMIT = 1.0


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
        over logs; with :attr:`weighting` ``"ml"`` the negative log-likelihood
        Σ_p e_pᴴ C_p⁻¹ e_p (up to a constant), the errors e_p of a log's channels at
        point p whitened jointly by their estimate's covariance C_p, averaged over
        logs (about the number of complex points less half the free parameters
        when the noise model is right).
    band_hz : (float, float)
    channels : tuple of str
    starts_tried, starts_agreeing : int
        Local searches run, and how many ended at the best optimum (cost within
        0.1 %, parameters within 2 %).
    warnings : tuple of str
        Poor identifiability (|correlation| > 0.99, relative stderr > 25 %, a
        resonance outside the band), a parameter ending on a bound. Not all of them
        fail the fit's checks; :attr:`ok` and :attr:`reasons` say whether it passed.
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
        The measured FRFs on the fit grid (for plots and residuals), with the record's
        transient taken out where the fit solved for it (``diagnostics.transient``).
    diagnostics : FitDiagnostics
        How the fit went: the singular flag, the noise model, the multistart's
        candidates, the consistency test of several logs, the fitted transient, the
        identifiability of parameter combinations, notes.
    direct : FitResult or None
        The direct closed-loop fit reported beside an indirect one
        (:func:`~sysid.identification.pipeline.fit_logs`).

    The mapping ``extra`` of earlier versions is a deprecated read-only view of
    :attr:`diagnostics` and :attr:`direct` (:attr:`extra`).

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
    diagnostics: FitDiagnostics = field(default_factory=FitDiagnostics, repr=False)
    direct: FitResult | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "correlation",
                           read_only(np.asarray(self.correlation, dtype=float)))
        for name in ("values", "stderr", "rmse", "nrmse", "units", "meanings", "n_points",
                     "characteristic_hz"):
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

    def _vanished(self, name: str) -> bool:
        """A parameter the plant may lack (``MAY_VANISH``) found at its floor or within
        1.96 standard errors of zero: the data show none of it (a finding, not a failure)."""
        if name not in MAY_VANISH or name not in self.model.names:
            return False
        value, se = self.values[name], self.stderr.get(name)
        at_floor = value <= self.model.spec(name).lower * 1.001
        # an infinite error is the fit holding it there (consistent with zero, fitter)
        return at_floor or (se is not None and (not math.isfinite(se) or value < 1.96 * se))

    def relative_stderr(self, name: str) -> float:
        se = self.stderr.get(name)
        return math.nan if se is None else float(se) / abs(self.values[name])

    def correlation_of(self, a: str, b: str) -> float:
        return float(self.correlation[self.free.index(a), self.free.index(b)])

    # -- verdict -------------------------------------------------------------------------------
    @property
    def reasons(self) -> tuple[str, ...]:
        """Why the fit failed its checks (empty when it passed); see :attr:`ok`.

        In this order, each computed from the result itself:

        * the fitted band, where a log has data, reaches outside that log's excited
          band (``FitData.excited_band_hz``) by more than
          :data:`~sysid.identification.gates.BAND_TOLERANCE` (a fit forced there);
        * the Jacobian was singular at the optimum (``diagnostics.singular``: no
          parameter is identifiable);
        * a free parameter ended on a bound (:attr:`at_bound`);
        * a free parameter's relative standard error exceeds :data:`REL_STDERR_LIMIT`
          (100 %), or its standard error is not finite (not identifiable);
        * a channel's NRMSE exceeds :data:`NRMSE_LIMIT`.
        """
        out: list[str] = []
        for d in self.data:
            excited = getattr(d, "excited_band_hz", None)
            used = self._band_of(d)
            if used is not None and band_excess(used, excited):
                name = Path(str(getattr(d, "source", "<data>"))).name
                out.append(f"the fit band {used[0]:.3g}–{used[1]:.3g} Hz lies outside the "
                           f"excited band {excited[0]:.3g}–{excited[1]:.3g} Hz of {name}")
        singular = self.diagnostics.singular
        if singular:
            out.append("the Jacobian is singular at the optimum: no parameter is identifiable")
        out += [f"{n} ended on a bound of its allowed range" for n in self.at_bound]
        for n in self.free:
            rel = self.relative_stderr(n)
            if self._vanished(n):
                continue  # at a floor that stands for zero: its relative error means nothing
            if not math.isfinite(rel):
                if not singular:
                    out.append(f"{n} is not identifiable (standard error not finite)")
            elif rel > REL_STDERR_LIMIT:
                out.append(f"{n}: relative standard error {100 * rel:.3g} % exceeds "
                           f"{100 * REL_STDERR_LIMIT:.0f} %")
        for ch in self.channels:
            v = self.nrmse.get(ch, math.nan)
            if not math.isfinite(v) or v > NRMSE_LIMIT:
                out.append(f"{ch}: NRMSE {v:.3g} exceeds {NRMSE_LIMIT:g}")
        return tuple(out)

    @property
    def ok(self) -> bool:
        """Whether the fit passed its checks (no :attr:`reasons`): a result to use.

        A fit that is not ok is still a fit — written, drawn and printed — but with its
        reasons, and ``sysid fit`` prints it under a "NOT A RESULT" banner.

        Examples
        --------
        >>> import numpy as np
        >>> from sysid.identification import MassDamper, fit
        >>> f = np.linspace(0.5, 5.0, 30)
        >>> H = 1 / (2.0 * 2j * np.pi * f + 3.0)
        >>> fit({"v": (f, H)}, model=MassDamper.create()).ok
        True
        >>> bad = fit({"v": (f, H * (1 + 0.5 * np.cos(7 * f)))}, model=MassDamper.create())
        >>> bad.ok, bad.reasons[-1]
        (False, 'v: NRMSE 0.36 exceeds 0.2')
        """
        return not self.reasons

    def _band_of(self, d: Any) -> tuple[float, float] | None:
        """The part of :attr:`band_hz` where log ``d`` has data (None: none there)."""
        f = [np.asarray(c.freq_hz) for c in getattr(d, "channel_data", ())
             if c.channel in self.channels and np.size(c.freq_hz)]
        if not f:
            return None
        lo = max(float(self.band_hz[0]), min(float(x.min()) for x in f))
        hi = min(float(self.band_hz[1]), max(float(x.max()) for x in f))
        return (lo, hi) if lo <= hi else None

    # -- uncertainty of the model response -----------------------------------------------------
    def log_covariance(self) -> np.ndarray:
        """Covariance of the natural logarithms of the free parameters (order of :attr:`free`).

        ``C[i, j] = correlation[i, j] · (se_i / v_i) · (se_j / v_j)``: to first order the
        covariance of ln θ (the fitter works in log-parameters). Not finite where a
        standard error is not.
        """
        rel = np.array([self.relative_stderr(n) for n in self.free], dtype=float)
        with np.errstate(invalid="ignore"):
            return np.asarray(self.correlation, dtype=float) * np.outer(rel, rel)

    def response_band(self, channel: str, freq_hz: Any, level: float = 0.95,
                      *, step: float = 1e-5) -> ResponseBand:
        """Confidence band of the model response from the parameter covariance.

        Linearized propagation: with g_i(f) = ∂ ln H(f) / ∂ ln θ_i (a central
        difference of relative step ``step`` in each free parameter), the standard
        deviation of ln|H| is sqrt(Re g' C Re g) and that of the phase
        sqrt(Im g' C Im g), C = :meth:`log_covariance`. The band is
        |H| · exp(±z σ_ln|H|) (never below zero) and phase ± z σ_phase, z the
        two-sided normal quantile of ``level``.

        Parameters
        ----------
        channel : str
            A channel of the model.
        freq_hz : array_like
            Frequencies, Hz (> 0).
        level : float
            Two-sided confidence level, 0 < level < 1 (default 95 %).
        step : float
            Relative step of the numerical derivative.

        Returns
        -------
        ResponseBand
            NaN bounds where the covariance is not finite (parameters not identifiable).

        Raises
        ------
        ParameterError
            ``level`` not in (0, 1).

        Examples
        --------
        >>> import numpy as np
        >>> from sysid.identification import MassDamper, fit
        >>> rng = np.random.default_rng(0)
        >>> f = np.linspace(0.5, 5.0, 40)
        >>> H = 1 / (2.0 * 2j * np.pi * f + 3.0) * (1 + 0.02 * rng.standard_normal(40))
        >>> band = fit({"v": (f, H)}, model=MassDamper.create()).response_band("v", [1.0])
        >>> bool(band.mag_lower[0] < abs(band.response[0]) < band.mag_upper[0])
        True
        """
        from scipy.special import ndtri  # scipy.stats' norm.ppf, without its import

        if not 0.0 < float(level) < 1.0:
            raise ParameterError(f"level: expected a confidence level in (0, 1), got {level}")
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        names = tuple(self.model.names)
        base = np.array([float(self.values[n]) for n in names])
        k = len(self.free)
        batch = np.repeat(base[None, :], 2 * k + 1, axis=0)
        for i, n in enumerate(self.free):
            j = names.index(n)
            batch[1 + 2 * i, j] *= math.exp(step)
            batch[2 + 2 * i, j] *= math.exp(-step)
        H_all = np.asarray(self.model.frequency_response(batch, f, (channel,)))[:, 0, :]
        H = H_all[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            g = (H_all[1::2] - H_all[2::2]) / (2.0 * step) / H[None, :]  # (k, n_freq)
        C = self.log_covariance()
        if k == 0:
            var_mag = var_ph = np.zeros(f.size)
        elif not np.all(np.isfinite(C)):
            var_mag = var_ph = np.full(f.size, np.nan)
        else:
            var_mag = np.einsum("if,ij,jf->f", g.real, C, g.real)
            var_ph = np.einsum("if,ij,jf->f", g.imag, C, g.imag)
        z = float(ndtri(0.5 + float(level) / 2.0))
        return ResponseBand(channel=channel, freq_hz=f, response=H, level=float(level), z=z,
                            mag_std_log=np.sqrt(np.maximum(var_mag, 0.0)),
                            phase_std_rad=np.sqrt(np.maximum(var_ph, 0.0)))

    def response(self, channel: str, freq_hz: Any) -> np.ndarray:
        """Model response of ``channel`` at the fitted values (sampling of the first log)."""
        return self.model.frequency_response(self.values, freq_hz, (channel,))[0]

    def parameters(self) -> SteeringParameters:
        """The fitted values as :class:`SteeringParameters` (steering model only)."""
        if not isinstance(self.model, SteeringGreyBox):
            raise ParameterError(f"{type(self.model).__name__} fit: not a steering model")
        return self.model.to_parameters(self.values)

    @property
    def extra(self) -> Mapping[str, Any]:
        """Deprecated: the :attr:`diagnostics` (and :attr:`direct`) as a read-only mapping.

        The keys and values it held before the typed fields: ``cost_per_file``,
        ``noise_model``, ``hac_lags``, ``notes``, ``consistency``, ``transient``,
        ``identifiability``, ``agreement`` and, with a direct fit, ``direct``. Read
        :attr:`diagnostics` instead; reading this warns (DeprecationWarning).
        """
        _warnings.warn("FitResult.extra is deprecated; read FitResult.diagnostics (and "
                       "FitResult.direct) instead", DeprecationWarning, stacklevel=2)
        out = self.diagnostics.as_extra()
        if self.direct is not None:
            out["direct"] = self.direct
        return read_only(out)

    # -- output --------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (NaN/inf written as None)."""
        diag = self.diagnostics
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
            "ok": self.ok,
            "reasons": list(self.reasons),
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
            "starts": self.starts_sentence(),
            "warnings": list(self.warnings),
            "notes": list(diag.notes),
            "consistency": json_safe(_plain(diag.consistency)),
            "transient": json_safe(_plain(diag.transient)),
            "identifiability": json_safe(_plain(diag.identifiability)),
            "noise_model": diag.noise_model,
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
                              for k, v in diag.cost_per_file.items()},
        }
        info = dict(getattr(self.data[0], "info", None) or {}) if self.data else {}
        if "route" in info:  # closed loop: the route and the controller model it took
            out["route"] = info["route"]
            out["controller_model"] = json_safe(thawed(info.get("controller_model")))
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
            "ok": self.ok,
            "reasons": list(self.reasons),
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
        free = [n for n in self.free if n in stderr]
        correlation = {}
        if len(free) > 1:
            idx = [self.free.index(n) for n in free]
            correlation = {"names": free, "matrix": [[float(self.correlation[i, j]) for j in idx]
                                                     for i in idx]}
        return ParameterFile(system=system, parameters=params, stderr=stderr, fit=fit_table,
                             correlation=correlation)

    def to_toml(self, system: str | None = None) -> str:
        """The parameter file text (TOML, ``docs/architecture.md``) of a steering fit."""
        return self.to_parameter_file(system).to_toml()

    def table(self) -> str:
        """A plain-text table like the paper's Table I, with standard errors and RMSE.

        A fit that is not :attr:`ok` starts with the banner ``NOT A RESULT — the fit
        failed its checks:`` and one line per reason.
        """
        lines = []
        if not self.ok:
            lines.append("NOT A RESULT — the fit failed its checks:")
            lines.extend(f"  ! {r}" for r in self.reasons)
            lines.append("")
        lines += [f"{'symbol':<8} {'value':>12} {'stderr':>11} {'rel':>7}  {'unit':<12} meaning"]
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
        what = "ML: Σ eᴴC⁻¹e, channels whitened jointly" if self.weighting == "ml" else \
            "summed NRMSE"
        lines.append(f"cost ({what}) {self.cost:.4f}; band {self.band_hz[0]:g}–"
                     f"{self.band_hz[1]:g} Hz")
        lines.append(f"multistart: {self.starts_sentence()}")
        lines.extend(f"warning: {w}" for w in self.warnings)
        lines.extend(f"note: {n}" for n in self.diagnostics.notes)
        return "\n".join(lines)

    def starts_sentence(self) -> str:
        """:attr:`starts_agreeing` of :attr:`starts_tried` in words (the table's multistart line).

        Examples
        --------
        >>> import numpy as np
        >>> from sysid.identification import MassDamper, fit
        >>> f = np.linspace(0.5, 5.0, 30)
        >>> r = fit({"v": (f, 1 / (2.0 * 2j * np.pi * f + 3.0))}, model=MassDamper.create())
        >>> import dataclasses
        >>> dataclasses.replace(r, starts_tried=5, starts_agreeing=2).starts_sentence()
        '2 of 5 local searches reached the best cost (cost within 0.1 %, parameters within 2 %)'
        >>> once = dataclasses.replace(r, starts_tried=5, starts_agreeing=1)
        >>> print(once.starts_sentence())  # doctest: +NORMALIZE_WHITESPACE
        only 1 of 5 local searches reached the best cost (cost within 0.1 %, parameters within
        2 %): the optimum was found once, so it may be a local minimum
        """
        n, k = int(self.starts_tried), int(self.starts_agreeing)
        within = "cost within 0.1 %, parameters within 2 %"
        if n <= 1:
            return "one local search only: no other start to confirm the optimum"
        if k <= 1:
            return (f"only 1 of {n} local searches reached the best cost ({within}): the "
                    "optimum was found once, so it may be a local minimum")
        return f"{k} of {n} local searches reached the best cost ({within})"


@dataclass(frozen=True, eq=False)
class ResponseBand:
    """Confidence band of a fitted model's response (:meth:`FitResult.response_band`).

    Attributes
    ----------
    channel : str
    freq_hz : ndarray (n,)
    response : ndarray (n,), complex
        The model at the fitted values.
    level : float
        Two-sided confidence level.
    z : float
        Its normal quantile (1.96 for 95 %).
    mag_std_log : ndarray (n,)
        Standard deviation of ln|H| (the relative standard deviation of |H|).
    phase_std_rad : ndarray (n,)
        Standard deviation of the phase, rad.
    """

    channel: str
    freq_hz: np.ndarray
    response: np.ndarray
    level: float
    z: float
    mag_std_log: np.ndarray
    phase_std_rad: np.ndarray

    def __post_init__(self) -> None:
        for name in ("freq_hz", "response", "mag_std_log", "phase_std_rad"):
            object.__setattr__(self, name, read_only(np.asarray(getattr(self, name))))

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def mag_lower(self) -> np.ndarray:
        """|H| · exp(−z σ_ln|H|)."""
        return self.magnitude * np.exp(-self.z * self.mag_std_log)

    @property
    def mag_upper(self) -> np.ndarray:
        """|H| · exp(+z σ_ln|H|)."""
        return self.magnitude * np.exp(self.z * self.mag_std_log)

    @property
    def phase_rad(self) -> np.ndarray:
        """Unwrapped phase of the model, rad."""
        return np.unwrap(np.angle(self.response))

    @property
    def phase_lower_rad(self) -> np.ndarray:
        return self.phase_rad - self.z * self.phase_std_rad

    @property
    def phase_upper_rad(self) -> np.ndarray:
        return self.phase_rad + self.z * self.phase_std_rad


def _plain(part: Any) -> Any:
    """A diagnostics part as its plain mapping (None stays None)."""
    return None if part is None else part.as_dict()


def _unit(channel: str) -> str:
    try:
        return channel_units(channel)
    except ParameterError:
        return ""
