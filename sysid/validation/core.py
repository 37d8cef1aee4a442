"""``sysid.validate``: a fitted grey-box model checked against a log in the time domain.

What is computed, in order (the choices are stated here once):

1. **Simulation.** The model's state space (:func:`~sysid.validation.plant.linear_plant`)
   is discretized with a zero-order hold at the log's rate. Open loop: it is driven by
   the logged inputs (M_mot, and the rack torque M_d when logged). Closed loop: the
   plant is closed with the known controller in the discrete form the rig runs
   (explicit Euler, Remark 3.1, from the log's metadata or ``controller=``) and driven
   by the logged reference θp,ref, its first and second derivatives taken by a
   Savitzky–Golay filter (cubic, 21 samples); θp then does not drift.
2. **Initial state and offsets by linear least squares.** The free response is linear
   in x0, so x0 (every state of the plant, or of the loop), a constant generalized
   force on the driven body (a torque offset, N·m at the pinion) and one constant per
   output (sensor offsets) are solved for together, each channel weighted by
   1/‖y − ȳ‖ so that the channels count equally, as in the fit percentage.
3. **The integrating channel in open loop.** θp has a pole at the origin with a free
   steering wheel: any low-frequency error of the input or of the total damping
   accumulates without bound, while the data hold no information about it below the
   excited band. θp, its simulation and every least-squares column of θp are
   high-passed by the same zero-phase 2nd-order Butterworth filter at a quarter of the
   lowest excited frequency (``highpass_hz``): a linear filter applied to y and ŷ alike
   leaves a correct model's residual the filtered noise, while a drift below the band
   is not held against the model. The filtered record is what the θp statistics use.
4. **Fit percentage** 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) per output; the **noise floor** is what
   a perfect model reaches when the residual is the measurement noise alone,
   100·(1 − σ̂√N/‖y − ȳ‖), σ̂ from the third difference of the measured output
   (:func:`~sysid.validation.stats.noise_std`: white sensor noise and quantization).
   The fit is within the noise floor when it is at most ``fit_tolerance_percent``
   points below it (a fitted model carries its estimation error).
5. **Independence** of residual and excitation (the primary test for an output-error
   model; open loop M_mot, closed loop θp,ref): prewhitened cross-correlation at
   τ = −L..L with the coloured-signal bound and Bonferroni over the lags
   (:func:`~sysid.validation.stats.cross_correlation_test`), beside it the same
   without prewhitening against Bartlett's bound (reported, not decisive: on a 30 s
   sweep it saw a 2 % error in J_p that the prewhitened test did not); **whiteness** by
   Ljung–Box (reported, not decisive: coloured sensor noise makes an output-error
   residual coloured); the **frequency-domain check**: the χ² of the residual–input
   coherence over the excited band (:func:`~sysid.validation.stats.coherence_chi2`),
   decisive when it is significant and the input-coherent part of the residual is at
   least ``coherent_tolerance_percent`` of the output's RMS (a quantized sensor's
   residual is a deterministic function of the signal, coherent with it, but three
   orders of magnitude below any model error worth the name).
   The log's level ``alpha`` (1 %) is shared by its channels (α/p each).
6. **Nonlinearity.** The least squares of step 2 is repeated with two more columns:
   the model's response to a unit force −sign(v) on the driven body (v its velocity,
   smoothed: Coulomb friction; the coefficient is the Coulomb level, in N·m at the
   pinion or N on a mass, converted through the model), estimated together with a
   correction of the viscous damping (the response to a force −v): a linear fit lets
   its viscous term absorb part of the friction, which this column gives back, so the
   level does not depend on how much the fit absorbed (the joint estimate of Coulomb
   and viscous friction of the IDIM methods). Each channel is prewhitened
   by the AR model of its residual before the t-test. Backlash (a dead zone in the
   torsion bar): while the coupling crosses its gap it carries no torque, then takes
   up the load with a jolt, so the M_tb residual concentrates near the torsion-bar
   reversals; the statistic is the residual's mean power in the 10 % of samples
   nearest a reversal (smallest smoothed |M_tb|) over that of the whole record: about
   1 or below for a linear model (noise is stationary, model error scales with the signal),
   0.4 with Coulomb friction alone, 1.6–1.9 with a 0.5–2 mrad gap in the tests; a
   finding above ``backlash_ratio`` when the near-reversal residual is at least
   twice the noise power. The statistic assumes the model is the log's best linear
   approximation (a fitted one): a gap lowers the effective stiffness, and against
   another linear part that error dominates everywhere (ratio 0.65 with the true
   linear part and a 2 mrad gap, 1.63 with the fitted one). (A regression on a
   sign(M_tb) torque in the coupling was tried and gave gap widths 30 times too
   small: the gap is crossed slowly, not switched.) Per
   channel the residual is also regressed on ŷ², ŷ³ (even and odd distortion). A
   finding needs |t| above the Bonferroni-corrected z at ``alpha``, the physical sign,
   and a share of at least ``min_effect`` of the residual it explains. Amplitude
   dependence: fit percentages of the low- and high-amplitude halves of the record
   (by the 1 s moving RMS of the simulated output), a finding when the low half lies
   more than ``amplitude_gap_percent`` points further below its own noise floor.
7. **Verdict.** ``adequate``: every fit within its noise floor, the independence test
   and the frequency-domain χ² passed for every channel, no nonlinearity finding.
   ``nonlinear``: a friction, backlash, distortion or amplitude finding.

References
----------
Ljung, *System Identification* (1999), §16.6; eq. (1)–(3) of the paper for the
steering model and its controller; Remark 3.1 (Euler at 1 ms).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal
import scipy.stats

from sysid.errors import MissingSignalError, ParameterError
from sysid.frozen import freeze_fields
from sysid.options import with_overrides
from sysid.validation import stats
from sysid.validation.plant import (
    LinearPlant,
    close_with,
    free_response,
    linear_plant,
    simulate,
)

__all__ = ["ChannelValidation", "Validation", "ValidationSettings", "validate"]


@dataclass(frozen=True)
class ValidationSettings:
    """Options of :func:`validate` (the module notes say what each one does).

    Attributes
    ----------
    alpha : float
        Level of each log's tests (0.01), shared by the channels.
    max_lag : int
        Lags ±L of the cross-correlation, samples.
    whiteness_lags : int
        Lags of the Ljung–Box test.
    fit_tolerance_percent : float
        How far below its noise floor a fit may lie, percentage points.
    coherent_tolerance_percent : float
        The frequency-domain check fails when its χ² is significant and the residual's
        input-coherent part is at least this large, in percent of the output's RMS.
    n_segments : int
        Segments of the coherence in the frequency-domain check.
    ar_max_order : int
        Largest AR order of the prewhitening (chosen by BIC).
    min_effect : float
        Least share of the residual a nonlinearity must explain to be a finding.
    amplitude_gap_percent : float
        Extra distance below the noise floor of the low-amplitude half that makes an
        amplitude finding, points.
    backlash_ratio : float
        Near-reversal over mean residual power above which backlash is a finding.
    highpass_hz : float or None
        Corner of the integrating channel's high-pass (None: a quarter of the lowest
        excited frequency).
    delay_samples : int or None
        Transport delay of the logged outputs behind the inputs, samples; the open-loop
        simulation is driven that late. None: the fitted model's known delay
        (``model.sampling.delay_s``), 0 without one. (A closed loop is simulated
        without it.)
    """

    alpha: float = 0.01
    max_lag: int = 50
    whiteness_lags: int = 50
    fit_tolerance_percent: float = 5.0
    coherent_tolerance_percent: float = 2.0
    n_segments: int = 16
    ar_max_order: int = 30
    min_effect: float = 0.01
    amplitude_gap_percent: float = 15.0
    backlash_ratio: float = 1.4
    highpass_hz: float | None = None
    delay_samples: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha < 0.5:
            raise ParameterError(f"alpha: expected a level in (0, 0.5), got {self.alpha}")
        if self.max_lag < 1 or self.whiteness_lags < 1 or self.n_segments < 2:
            raise ParameterError("max_lag, whiteness_lags >= 1 and n_segments >= 2 expected")


@dataclass(frozen=True, eq=False)
class ChannelValidation:
    """One output channel of a :class:`Validation`.

    Attributes
    ----------
    name, unit : str
    fit_percent, noise_floor_percent : float
    noise_std : float
        σ̂ of the measurement noise, in the channel's unit.
    within_noise_floor : bool
    xcorr : stats.CrossCorrelation
        Input–residual cross-correlation after prewhitening, with its bound.
    xcorr_bartlett : stats.CrossCorrelation
        The same without prewhitening, Bartlett's bound (reported, not decisive).
    whiteness_q, whiteness_p : float
        Ljung–Box statistic and p-value (reported, not decisive).
    freq_chi2, freq_dof, freq_p, freq_coherent_percent : float, int, float, float
        The frequency-domain χ² of the residual–input coherence, and the RMS of the
        residual's input-coherent part in percent of the output's RMS (the effect size,
        in fit-percentage points).
    fit_low_percent, fit_high_percent : float
        Fit of the low- and high-amplitude halves.
    measured, simulated : numpy.ndarray
        The compared records (θp high-passed in open loop).
    highpassed_hz : float or None
        The high-pass corner applied to this channel, if any.
    """

    name: str
    unit: str
    fit_percent: float
    noise_floor_percent: float
    noise_std: float
    within_noise_floor: bool
    xcorr: stats.CrossCorrelation
    xcorr_bartlett: stats.CrossCorrelation
    whiteness_q: float
    whiteness_p: float
    freq_chi2: float
    freq_dof: int
    freq_p: float
    freq_coherent_percent: float
    fit_low_percent: float
    fit_high_percent: float
    noise_floor_low_percent: float
    noise_floor_high_percent: float
    measured: np.ndarray = field(repr=False)
    simulated: np.ndarray = field(repr=False)
    highpassed_hz: float | None = None
    level: float = 0.01
    coherent_tolerance_percent: float = 2.0

    def __post_init__(self) -> None:
        freeze_fields(self, ("measured", "simulated"))

    @property
    def independent(self) -> bool:
        return bool(self.xcorr.passed)

    @property
    def freq_passed(self) -> bool:
        """The χ² at the level, or a coherent misfit below its tolerance (module notes)."""
        return bool(self.freq_p >= self.level
                    or self.freq_coherent_percent < self.coherent_tolerance_percent)

    @property
    def residual(self) -> np.ndarray:
        return self.measured - self.simulated

    def summary(self) -> dict[str, Any]:
        """JSON-safe numbers (no records)."""
        x = self.xcorr
        return {
            "unit": self.unit, "fit_percent": self.fit_percent,
            "noise_floor_percent": self.noise_floor_percent, "noise_std": self.noise_std,
            "within_noise_floor": self.within_noise_floor,
            "independence": {"passed": bool(x.passed), "max_abs_r": float(np.max(np.abs(x.r))),
                             "bound": float(x.bound), "worst_lag": int(x.worst_lag),
                             "max_lag": int(x.lags[-1]), "prewhitening_ar_order": x.ar_order,
                             "level": self.level},
            "independence_bartlett": {
                "passed": bool(self.xcorr_bartlett.passed),
                "max_abs_r": float(np.max(np.abs(self.xcorr_bartlett.r))),
                "bound": float(self.xcorr_bartlett.bound),
                "worst_lag": int(self.xcorr_bartlett.worst_lag), "decisive": False},
            "whiteness": {"ljung_box_q": self.whiteness_q, "p_value": self.whiteness_p,
                          "decisive": False},
            "frequency_domain": {"chi2": self.freq_chi2, "dof": self.freq_dof,
                                 "p_value": self.freq_p,
                                 "coherent_percent": self.freq_coherent_percent,
                                 "passed": self.freq_passed},
            "amplitude": {"fit_low_percent": self.fit_low_percent,
                          "fit_high_percent": self.fit_high_percent,
                          "noise_floor_low_percent": self.noise_floor_low_percent,
                          "noise_floor_high_percent": self.noise_floor_high_percent},
            "highpass_hz": self.highpassed_hz,
        }


@dataclass(frozen=True, eq=False)
class Validation:
    """A fitted model against one log: per-channel checks, nonlinearity, the verdict.

    Attributes
    ----------
    file : str
    mode : str
        ``"open_loop"`` (simulated from the logged inputs) or ``"closed_loop"`` (the
        loop with the known controller from the logged reference).
    channels : mapping name -> ChannelValidation
    adequate, nonlinear : bool
    findings : tuple of str
        Every reason the log is not adequate, and every nonlinearity, in words.
    coulomb : mapping
        The Coulomb-friction regression: ``level`` (in ``unit``), ``stderr``, ``t``,
        ``share`` (of the residual it explains), ``significant``.
    backlash : mapping or None
        The backlash statistic (``ratio``, ``near_power``, ``noise_power``,
        ``significant``), for a model with a logged coupling torque (M_tb).
    distortion : mapping
        Per channel the even/odd t-values and shares.
    offset : float
        The fitted constant force on the driven body (``coulomb['unit']``).
    fs : float
    excitation : str
        The signal the independence test used.
    """

    file: str
    mode: str
    channels: Mapping[str, ChannelValidation]
    adequate: bool
    nonlinear: bool
    findings: tuple[str, ...]
    coulomb: Mapping[str, Any]
    backlash: Mapping[str, Any] | None
    distortion: Mapping[str, Any]
    offset: float
    fs: float
    excitation: str
    settings: ValidationSettings = field(default_factory=ValidationSettings)

    def __post_init__(self) -> None:
        freeze_fields(self, ("channels", "findings", "coulomb", "backlash", "distortion"))

    def summary(self) -> dict[str, Any]:
        """JSON-safe: the keys of ``sysid validate --json`` for one log."""
        from sysid.jsonsafe import json_safe

        return json_safe({
            "file": self.file, "mode": self.mode, "adequate": bool(self.adequate),
            "nonlinear": bool(self.nonlinear),
            "channels": {k: c.summary() for k, c in self.channels.items()},
            "findings": list(self.findings), "coulomb": dict(self.coulomb),
            "backlash": None if self.backlash is None else dict(self.backlash),
            "distortion": {k: dict(v) for k, v in self.distortion.items()},
            "offset": self.offset, "fs_hz": self.fs, "excitation": self.excitation,
        })


# -- inputs ----------------------------------------------------------------------------------------
def _model_and_values(fit_result: Any) -> tuple[Any, dict[str, float]]:
    from sysid.identification.greybox import SteeringGreyBox
    from sysid.io.paramfile import ParameterFile
    from sysid.system.parameters import SteeringParameters

    if isinstance(fit_result, ParameterFile):
        fit_result = fit_result.parameters
    if isinstance(fit_result, SteeringParameters):
        return SteeringGreyBox.create(fit_result), fit_result.as_dict()
    if isinstance(fit_result, tuple) and len(fit_result) == 2:
        model, values = fit_result
        return model, {k: float(v) for k, v in dict(values).items()}
    model = getattr(fit_result, "model", None)
    values = getattr(fit_result, "values", None)
    if model is None or values is None:
        raise ParameterError(
            "fit_result: expected a FitResult, a ParameterFile, SteeringParameters or "
            f"(model, values), got {type(fit_result).__name__}")
    return model, {k: float(v) for k, v in values.items()}


def _column(frame: Any, name: str, signals: Mapping[str, str], source: str) -> np.ndarray:
    col = signals.get(name, name)
    if col not in frame.columns:
        raise MissingSignalError(f"{source}: validation needs the signal {col!r}; the log has "
                                 f"{list(frame.columns)}")
    x = frame[col].to_numpy(dtype=float)
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"{source}: {col!r} holds non-finite samples (gaps?)")
    return x


def _check_uniform(recording: Any) -> None:
    """The simulation steps at 1/fs: the grid must be uniform, without gaps."""
    t = np.asarray(recording.signals.index, dtype=float)
    dt = 1.0 / float(recording.metadata.fs_hz)
    if t.size > 1 and np.max(np.abs(np.diff(t) - dt)) > 1e-3 * dt:
        gaps = [f"{g.start_s:.3f}-{g.end_s:.3f} s" for g in recording.metadata.gaps][:3]
        raise ParameterError(
            f"{recording.metadata.source}: validation needs one uniform record at "
            f"{1 / dt:g} Hz; the log has gaps ({', '.join(gaps) or 'uneven time steps'}); "
            "validate a stretch without them (Recording.slice)")


def _has(frame: Any, name: str, signals: Mapping[str, str]) -> bool:
    return signals.get(name, name) in frame.columns


def _band(u: np.ndarray, fs: float) -> tuple[float, float]:
    """The excited band of the excitation: its sweep band, else where its PSD is high."""
    import frf

    try:
        b = frf.sweep_band(u, fs)
        return float(b.f_start_hz), float(b.f_stop_hz)
    except (frf.FRFError, ValueError, np.linalg.LinAlgError):  # not a sweep: the spectrum
        f, p = scipy.signal.welch(u - np.mean(u), fs=fs, nperseg=min(u.size, 4096))
        hot = f[(f > 0) & (p > 1e-3 * p.max())]
        return (float(hot.min()), float(hot.max())) if hot.size else (fs / u.size, fs / 2)


def _velocity(frame: Any, plant: LinearPlant, signals: Mapping[str, str], fs: float,
              f_hi: float) -> np.ndarray:
    """The driven body's velocity, smoothed: logged, else the derivative of its position."""
    cut = min(0.45 * fs, max(5.0 * f_hi, 20.0))
    sos = scipy.signal.butter(2, cut, fs=fs, output="sos")
    if _has(frame, plant.velocity, signals):
        return scipy.signal.sosfiltfilt(sos, _column(frame, plant.velocity, signals, ""))
    if plant.position is None or not _has(frame, plant.position, signals):
        raise MissingSignalError(f"validation needs {plant.velocity!r} or its position")
    x = _column(frame, plant.position, signals, "")
    return scipy.signal.savgol_filter(x, 21, 3, deriv=1, delta=1.0 / fs)


def _torsion(frame: Any, plant: LinearPlant, signals: Mapping[str, str], fs: float,
             f_hi: float) -> np.ndarray:
    """The logged coupling torque, smoothed as the velocity is."""
    cut = min(0.45 * fs, max(5.0 * f_hi, 20.0))
    sos = scipy.signal.butter(2, cut, fs=fs, output="sos")
    return scipy.signal.sosfiltfilt(sos, _column(frame, plant.coupling_torque, signals, ""))


# -- the simulation and the least squares ----------------------------------------------------------
@dataclass
class _Design:
    """Per channel: target y (transformed), forced response, LS columns by name."""

    y: dict[str, np.ndarray]
    forced: dict[str, np.ndarray]
    columns: dict[str, dict[str, np.ndarray]]
    weights: dict[str, float]
    highpass: dict[str, float | None]


def _highpass(x: np.ndarray, fs: float, f_c: float | None) -> np.ndarray:
    if f_c is None:
        return x
    sos = scipy.signal.butter(2, f_c, btype="highpass", fs=fs, output="sos")
    return scipy.signal.sosfiltfilt(sos, x, axis=0)


def _solve(design: _Design, names: Sequence[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Weighted least squares over the channels (normal equations, one channel at a time)."""
    k = len(names)
    G, h = np.zeros((k, k)), np.zeros(k)
    for ch, y in design.y.items():
        X = np.column_stack([design.columns[ch][n] for n in names])
        w2 = design.weights[ch] ** 2
        G += w2 * X.T @ X
        h += w2 * X.T @ (y - design.forced[ch])
    scale = np.sqrt(np.maximum(np.diag(G), 1e-300))
    theta = np.linalg.lstsq(G / np.outer(scale, scale), h / scale, rcond=None)[0] / scale
    fitted = {ch: design.forced[ch] + np.column_stack(
        [design.columns[ch][n] for n in names]) @ theta for ch in design.y}
    return theta, fitted


def _regress(design: _Design, base: Sequence[str], extra: Sequence[str],
             fitted: Mapping[str, np.ndarray], ar_max_order: int) -> dict[str, tuple]:
    """(level, stderr, t, share) of each ``extra`` column beside ``base``, prewhitened."""
    names = [*base, *extra]
    k = len(names)
    G, h, yy = np.zeros((k, k)), np.zeros(k), 0.0
    for ch, y in design.y.items():
        af = stats.fit_ar(y - fitted[ch], ar_max_order)
        s = 1.0 / math.sqrt(max(af.variance, 1e-300))
        X = np.column_stack([af.apply(design.columns[ch][n]) for n in names]) * s
        t = af.apply(y - design.forced[ch]) * s
        G += X.T @ X
        h += X.T @ t
        yy += float(t @ t)
    scale = np.sqrt(np.maximum(np.diag(G), 1e-300))
    Gs = G / np.outer(scale, scale)
    theta = np.linalg.lstsq(Gs, h / scale, rcond=None)[0] / scale
    sse = yy - 2 * theta @ h + theta @ G @ theta
    n_rows = sum(y.size for y in design.y.values())
    s2 = max(sse / max(n_rows - k, 1), 1e-300)
    cov = s2 * np.linalg.pinv(Gs) / np.outer(scale, scale)
    out = {}
    for j, name in enumerate(names):
        if name not in extra:
            continue
        keep = [i for i in range(k) if i != j]
        th = np.linalg.lstsq(G[np.ix_(keep, keep)], h[keep], rcond=None)[0]
        sse_j = yy - 2 * th @ h[keep] + th @ G[np.ix_(keep, keep)] @ th
        se = math.sqrt(max(cov[j, j], 0.0))
        share = 0.0 if sse_j <= 0 else max(0.0, 1.0 - sse / sse_j)
        out[name] = (float(theta[j]), se, float(theta[j] / se) if se > 0 else 0.0, share)
    return out


def _fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    d = float(np.linalg.norm(y - np.mean(y)))
    return float("nan") if d == 0 else 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / d)


def _floor(y: np.ndarray, sigma: float) -> float:
    d = float(np.linalg.norm(y - np.mean(y)))
    return float("nan") if d == 0 else 100.0 * (1.0 - sigma * math.sqrt(y.size) / d)


# -- the simulated system --------------------------------------------------------------------------
def _reference_inputs(frame: Any, controller_d: Any, n_ref: int, fs: float,
                      reference: str, signals: Mapping[str, str], source: str) -> np.ndarray:
    """[r, ṙ, r̈][:n_ref] from the logged reference (Savitzky–Golay derivatives)."""
    r = _column(frame, reference, signals, source)
    cols = [r]
    for d in range(1, n_ref):
        cols.append(scipy.signal.savgol_filter(r, 21, 3, deriv=d, delta=1.0 / fs))
    return np.column_stack(cols[:n_ref])


def _controller(recording: Any, controller: Any) -> Any:
    from sysid.controllers import from_spec

    if controller is None:
        spec = recording.metadata.controller_spec()
        if spec is None:
            raise ParameterError(
                f"{recording.metadata.source}: a closed-loop validation needs the controller; "
                "the log's metadata has none (give controller=, or --gains)")
        return from_spec(spec)
    return from_spec(controller) if isinstance(controller, Mapping) else controller


def _delayed(x: np.ndarray, k: int) -> np.ndarray:
    """``x`` k samples late, its first row held before the record starts."""
    if k <= 0:
        return x
    return np.concatenate([np.repeat(x[:1], k, axis=0), x[:-k]], axis=0)


def _system(recording, plant: LinearPlant, extra: np.ndarray, closed: bool, controller: Any,
            signals: Mapping[str, str], delay: int = 0):
    """(discrete system over [drive…, extra…], drive (N, m), excitation, output names)."""
    frame, fs = recording.signals, float(recording.metadata.fs_hz)
    source = recording.metadata.source
    open_d = simulate(plant, 1.0 / fs, extra)
    inputs = np.column_stack([_column(frame, s, signals, source) for s in plant.inputs])
    if not closed:
        inputs = _delayed(inputs, delay)
        return open_d, inputs, inputs[:, plant.inputs.index(plant.excitation)], plant.outputs
    if plant.inputs[0] != plant.excitation or not plant.controller_outputs:
        raise ParameterError(f"closed loop: {type(plant).__name__} has no controller inputs")
    ctrl = _controller(recording, controller)
    ctrl_d = ctrl.discrete(1.0 / fs, "euler", derivative_inputs=True)
    n_ref = np.atleast_2d(np.asarray(ctrl_d.D)).shape[1] - len(plant.controller_outputs)
    ref = _reference_inputs(frame, ctrl_d, n_ref, fs, getattr(ctrl, "reference", "theta_p_ref"),
                            signals, source)
    loop = close_with(open_d, plant, ctrl_d, n_ref)
    if np.max(np.abs(np.linalg.eigvals(loop.A))) >= 1.0:
        raise ParameterError(f"{source}: the model closed with the controller is unstable "
                             "at the log's rate; it cannot be simulated from the reference")
    drive = np.column_stack([ref, inputs[:, 1:]])
    return loop, drive, ref[:, 0], (*plant.outputs, plant.inputs[0])


def _design(recording, plant: LinearPlant, closed: bool, controller: Any,
            signals: Mapping[str, str], settings: ValidationSettings, delay: int = 0):
    frame, fs = recording.signals, float(recording.metadata.fs_hz)
    extra = np.asarray(plant.force, dtype=float).reshape(-1, 1)
    sys_d, drive, excitation, out_names = _system(recording, plant, extra, closed, controller,
                                                  signals, delay)
    n, m, k = drive.shape[0], drive.shape[1], extra.shape[1]
    band = _band(excitation, fs)
    v = _velocity(frame, plant, signals, fs, band[1])

    def resp(col: int, w: np.ndarray) -> np.ndarray:
        W = np.zeros((n, m + k))
        W[:, col] = w
        return sys_d.response(W)

    W0 = np.zeros((n, m + k))
    W0[:, :m] = drive
    forced = sys_d.response(W0)
    cols = {"offset": resp(m, np.ones(n)), "coulomb": resp(m, -np.sign(v)),
            "viscous": resp(m, -v)}
    basis = free_response(sys_d, n)
    hp = settings.highpass_hz if settings.highpass_hz is not None else band[0] / 4.0
    d = _Design({}, {}, {}, {}, {})
    logged = [s for s in plant.outputs if _has(frame, s, signals)]
    for s in logged:
        j = out_names.index(s)
        f_c = hp if (not closed and s in plant.integrating) else None
        y = _highpass(_column(frame, s, signals, recording.metadata.source), fs, f_c)
        d.y[s] = y
        d.forced[s] = _highpass(forced[:, j], fs, f_c)
        c = {f"x0_{i}": _highpass(basis[:, j, i], fs, f_c) for i in range(basis.shape[2])}
        c.update({name: _highpass(r[:, j], fs, f_c) for name, r in cols.items()})
        for s2 in logged:  # sensor offsets (a high-passed channel has none left)
            if closed or s2 not in plant.integrating:
                c[f"bias_{s2}"] = np.full(n, 1.0 if s2 == s else 0.0)
        d.columns[s] = c
        d.weights[s] = 1.0 / max(float(np.linalg.norm(y - y.mean())), 1e-300)
        d.highpass[s] = f_c
    if not d.y:
        raise MissingSignalError(f"{recording.metadata.source}: none of the outputs "
                                 f"{plant.outputs} is logged")
    tors = None
    if plant.coupling_torque is not None and plant.coupling_torque in d.y:
        tors = _torsion(frame, plant, signals, fs, band[1])
    return d, excitation, band, basis.shape[2], tors


# -- the checks ------------------------------------------------------------------------------------
def _halves(y: np.ndarray, yhat: np.ndarray, sigma: float, fs: float) -> tuple[float, ...]:
    """Fit and noise floor of the low- and high-amplitude halves (1 s moving RMS of ŷ)."""
    w = max(int(fs), 3)
    env = np.sqrt(scipy.signal.convolve((yhat - yhat.mean()) ** 2, np.ones(w) / w, "same"))
    low = env <= np.median(env)
    out = []
    for mask in (low, ~low):
        out += [_fit_percent(y[mask], yhat[mask]), _floor(y[mask], sigma)]
    return tuple(out)


def _channel(name: str, unit: str, y: np.ndarray, yhat: np.ndarray, excitation: np.ndarray,
             fs: float, band: tuple[float, float], level: float, hp: float | None,
             s: ValidationSettings) -> ChannelValidation:
    e = y - yhat
    sigma = stats.noise_std(y)
    fit, floor = _fit_percent(y, yhat), _floor(y, sigma)
    xc = stats.cross_correlation_test(e, excitation, max_lag=s.max_lag, alpha=level,
                                      ar_max_order=s.ar_max_order)
    xb = stats.cross_correlation_bartlett(e, excitation, max_lag=s.max_lag, alpha=level)
    q, qp = stats.ljung_box(e, s.whiteness_lags)
    chi2, dof, fp, power = stats.coherence_chi2(e, excitation, fs, band,
                                                n_segments=s.n_segments)
    spread = float(np.std(y))
    coherent = 100.0 * math.sqrt(power) / spread if spread > 0 else 0.0
    fl, nl, fh, nh = _halves(y, yhat, sigma, fs)
    return ChannelValidation(
        name, unit, fit, floor, sigma, bool(fit >= floor - s.fit_tolerance_percent), xc, xb,
        q, qp,
        chi2, dof, fp, coherent, fl, fh, nl, nh, y, yhat, hp, level,
        s.coherent_tolerance_percent)


def _distortion(ch: ChannelValidation, s: ValidationSettings, z: float) -> dict[str, Any]:
    """Even/odd distortion: the residual on ŷ² and ŷ³ beside ŷ (prewhitened t-tests)."""
    yh = ch.simulated - ch.simulated.mean()
    sc = max(float(np.std(yh)), 1e-300)
    yh = yh / sc
    X = np.column_stack([np.ones_like(yh), yh, yh**2 - np.mean(yh**2), yh**3])
    reg = stats.prewhitened_regression(ch.residual, X, ar_max_order=s.ar_max_order)
    even = bool(abs(reg.t[2]) > z and reg.reduction[2] >= s.min_effect)
    odd = bool(abs(reg.t[3]) > z and reg.reduction[3] >= s.min_effect)
    return {"even_t": float(reg.t[2]), "even_share": float(reg.reduction[2]), "even": even,
            "odd_t": float(reg.t[3]), "odd_share": float(reg.reduction[3]), "odd": odd}


def _units(recording: Any, names: Sequence[str]) -> dict[str, str]:
    from sysid.system.model import OUTPUT_UNITS

    units = dict(recording.metadata.units)
    return {n: units.get(n, OUTPUT_UNITS.get(n, "")) for n in names}


def validate(recording: Any, fit_result: Any, *, closed_loop: bool | None = None,
             controller: Any = None, signals: Mapping[str, str] | None = None,
             settings: ValidationSettings | None = None, **overrides: Any) -> Validation:
    """Check a fitted grey-box model against one log in the time domain.

    Parameters
    ----------
    recording : Recording
        The log (uniform grid, no gaps).
    fit_result : FitResult, ParameterFile, SteeringParameters or (model, values)
        The fitted model: any grey-box model of :mod:`sysid.identification.greybox`
        (steering, mass–damper, two-inertia) or a user-defined one with
        ``linear_plant(values)`` (:class:`~sysid.validation.plant.LinearPlant`).
    closed_loop : bool, optional
        Simulate the loop with the controller from the logged reference (steering
        models). Default: the log's ``experiment`` metadata.
    controller : controller object or spec, optional
        The controller of a closed-loop log (default: the log's metadata).
    signals : mapping, optional
        Model signal name -> the recording's column (e.g. ``{"u": "vir", "x": "qm"}``).
    settings : ValidationSettings, optional
    **overrides
        Fields of :class:`ValidationSettings`.

    Returns
    -------
    Validation

    Raises
    ------
    MissingSignalError
        The excitation (or, closed loop, the reference) is not logged, or no output is.
    ParameterError
        A model without a state space, a closed loop without a controller, bad options.

    References
    ----------
    Ljung (1999) §16.6; eq. (1)–(3) and Remark 3.1 of the paper. The module notes of
    :mod:`sysid.validation.core` state every choice.

    Examples
    --------
    >>> import sysid
    >>> from sysid.simulation import Sweep, recording_from_simulation, simulate_epas_open_loop
    >>> sim = simulate_epas_open_loop(sweep=Sweep(0.5, 10.0, 20.0, 0.4), seed=3)
    >>> v = sysid.validate(recording_from_simulation(sim), sim.parameters)
    >>> v.adequate, v.channels["omega_p"].fit_percent > 90
    (True, True)
    """
    s = with_overrides(settings, ValidationSettings, overrides, "validate")
    signals = dict(signals or {})
    model, values = _model_and_values(fit_result)
    plant = linear_plant(model, values)
    frame = recording.signals
    _check_uniform(recording)
    if len(frame) < 200:
        raise ParameterError(f"{recording.metadata.source}: {len(frame)} samples; a "
                             "validation needs at least 200")
    inputs = tuple(n for n in plant.inputs if n == plant.excitation or _has(frame, n, signals))
    if not _has(frame, plant.excitation, signals):
        col = signals.get(plant.excitation, plant.excitation)
        where = "" if col == plant.excitation else f" (as column {col!r})"
        raise MissingSignalError(f"{recording.metadata.source}: validation needs the input "
                                 f"{plant.excitation!r}{where}; the log has "
                                 f"{list(frame.columns)}")
    plant = plant.select(inputs, plant.outputs)
    closed = (recording.metadata.experiment == "closed_loop") if closed_loop is None \
        else bool(closed_loop)
    fs = float(recording.metadata.fs_hz)
    delay = s.delay_samples
    if delay is None:
        samp = getattr(model, "sampling", None)
        delay = int(round(samp.delay_s * fs)) if samp is not None else 0
    design, excitation, band, n_states, tors = _design(recording, plant, closed, controller,
                                                       signals, s, delay)
    chans = list(design.y)
    biases = [n for n in next(iter(design.columns.values())) if n.startswith("bias_")]
    base = [*(f"x0_{i}" for i in range(n_states)), "offset", *biases]
    theta, fitted = _solve(design, base)
    level = s.alpha / len(chans)
    units = _units(recording, chans)
    channels = {c: _channel(c, units[c], design.y[c], fitted[c], excitation, fs, band, level,
                            design.highpass[c], s) for c in chans}
    nl = _regress(design, [*base, "viscous"], ["coulomb", "viscous"], fitted, s.ar_max_order)
    z = float(scipy.stats.norm.isf(s.alpha / (2.0 * (1 + 2 * len(chans)))))
    dist = {c: _distortion(ch, s, z) for c, ch in channels.items()}
    coulomb = _coulomb(nl["coulomb"], nl["viscous"], plant, z, s)
    backlash = None if tors is None else _backlash(channels[plant.coupling_torque], tors, s)
    findings, nonlinear = _findings(channels, coulomb, backlash, dist, plant, s)
    adequate = not findings
    return Validation(
        file=str(recording.metadata.source), mode="closed_loop" if closed else "open_loop",
        channels=channels, adequate=adequate, nonlinear=nonlinear, findings=tuple(findings),
        coulomb=coulomb, backlash=backlash, distortion=dist,
        offset=float(theta[base.index("offset")]), fs=fs,
        excitation=(getattr(_controller(recording, controller), "reference", "theta_p_ref")
                    if closed else plant.excitation), settings=s)


def _coulomb(term: tuple, viscous: tuple, plant: LinearPlant, z: float,
             s: ValidationSettings) -> dict:
    lvl, se, t, share = term
    return {"level": lvl, "stderr": se, "t": t, "share": share, "unit": plant.force_unit,
            "significant": bool(t > z and share >= s.min_effect), "z": z,
            "viscous_correction": viscous[0],
            "viscous_unit": f"{plant.force_unit}/({plant.velocity_unit})"}


def _backlash(ch: ChannelValidation, torque: np.ndarray, s: ValidationSettings) -> dict:
    """Residual power near the coupling's reversals over the whole record's (module notes)."""
    near = np.abs(torque) <= np.quantile(np.abs(torque), 0.1)
    e2 = ch.residual ** 2
    noise = ch.noise_std ** 2
    near_p, all_p = float(np.mean(e2[near])), float(np.mean(e2))
    ratio = near_p / all_p if all_p > 0 else 0.0
    return {"ratio": ratio, "near_power": near_p, "noise_power": noise,
            "threshold": s.backlash_ratio,
            "significant": bool(ratio > s.backlash_ratio and near_p >= 2.0 * noise)}


def _findings(channels: Mapping[str, ChannelValidation], coulomb: Mapping, backlash, dist,
              plant: LinearPlant, s: ValidationSettings) -> tuple[list[str], bool]:
    out: list[str] = []
    nonlinear = False
    if coulomb["significant"]:
        nonlinear = True
        out.append(f"friction: Coulomb level {coulomb['level']:.4g} ± {coulomb['stderr']:.2g} "
                   f"{plant.force_unit} on the driven body (residual correlated with "
                   f"sign({plant.velocity}); t = {coulomb['t']:.1f}, explains "
                   f"{100 * coulomb['share']:.0f} % of the residual)")
    if backlash is not None and backlash["significant"]:
        nonlinear = True
        out.append(f"backlash: the {plant.coupling_torque} residual concentrates near the "
                   f"coupling's reversals ({backlash['ratio']:.2f} times its mean power in "
                   f"the 10 % of samples nearest a reversal; a gap in the torsion bar)")
    for c, ch in channels.items():
        d = dist[c]
        for kind in ("even", "odd"):
            if d[kind]:
                nonlinear = True
                out.append(f"{c}: {kind} distortion (residual on ŷ{'²' if kind == 'even' else '³'}"
                           f", t = {d[kind + '_t']:.1f}, explains "
                           f"{100 * d[kind + '_share']:.0f} %)")
        gap_low = ch.noise_floor_low_percent - ch.fit_low_percent
        gap_high = ch.noise_floor_high_percent - ch.fit_high_percent
        if gap_low - gap_high > s.amplitude_gap_percent and ch.fit_percent < \
                ch.noise_floor_percent - s.fit_tolerance_percent:
            nonlinear = True
            out.append(f"{c}: amplitude dependence (fit {ch.fit_low_percent:.1f} % on the low-"
                       f"amplitude half, {ch.fit_high_percent:.1f} % on the high half)")
    for c, ch in channels.items():
        if not ch.within_noise_floor:
            out.append(f"{c}: fit {ch.fit_percent:.1f} % more than {s.fit_tolerance_percent:g} "
                       f"points below the noise floor {ch.noise_floor_percent:.1f} %")
        if not ch.independent:
            x = ch.xcorr
            side = "unmodelled dynamics or delay" if x.worst_lag >= 0 else "feedback"
            out.append(f"{c}: residual correlated with the input (|r| "
                       f"{np.max(np.abs(x.r)):.3g} > bound {x.bound:.3g} at lag "
                       f"{x.worst_lag}: {side})")
        if not ch.freq_passed:
            out.append(f"{c}: residual coherent with the input in the excited band "
                       f"(χ² {ch.freq_chi2:.0f} on {ch.freq_dof} dof, p = {ch.freq_p:.2g})")
    return out, nonlinear
