"""The estimation stage: a :class:`~sysid.recording.Recording` to its FRFs and to the fit's data.

One home for how the package estimates frequency responses from a log.
:func:`estimate_frf` gives the ``frf.FRF`` that ``sysid frf`` writes;
:func:`estimate` (public as :func:`sysid.estimate`) gives the
:class:`~sysid.identification.data.FitData` that :func:`sysid.fit` and ``sysid fit``
consume, from the same FRF. The defaults are stated here, once:

* **Which estimator.** :func:`estimate` (the fit's data) takes a multisine (the input
  repeats, ``frf.excitation_kind``) through ``frf.estimate_periodic``, a stepped sine
  through ``frf.estimate_stepped``, a closed loop through the local polynomial method,
  and any other open-loop log through the record's response below, its transient
  fitted: whether the record ends at rest or not. :func:`estimate_frf` (``sysid frf``)
  gives the local polynomial estimate (``frf.lpm``: no leakage when the record ends
  mid-motion, the noise covariance across outputs, :class:`LpmEstimate`) unless an
  estimator is chosen; the local rational method (``frf.lrm``, ``estimator="lrm"``: a
  rational model across each window, exact for a lightly damped mode that a polynomial
  follows only in narrow windows) is a choice, never a default. Welch H1/H2/Hv are
  chosen explicitly; none is a fallback.
  :func:`quiet_ends` remains as a description of a record, not a gate.
* **The sweep estimator** (``frf.estimate(..., estimator="sweep")``): the response of the
  whole record, ``Y/U`` of one DFT, averaged over the fine bins around each bin of the Welch grid
  below. Welch H1 on a sweep is biased by its segments (a window does not commute
  with the system): 0.1–1 % on the parameters of the simulated sweeps, more than
  their random error; the whole-record response has no such error, and the
  average over fine bins is a known kernel the model is seen through
  (``Sampling.kernel_hz``). Noise-free simulated sweeps are then recovered to
  1e-5. The coherence and the random-error variance are those of Welch H1 on
  the same grid; the fit's noise model (``FitData.noise``, its "known" covariance
  when asked for; by default the fit takes the residuals' HAC covariance, see
  :func:`sysid.fit`) is the local polynomial noise spectrum of the record with a logged
  rack torque as a second input (:func:`_record_noise`) and the kernel's influence
  on the record's own DFT lines (:func:`_on_record_lines`). H1, H2, Hv remain
  (``estimator=``; H1 on a log grid and for the joint input-output method).
* **Welch grid**: :data:`WINDOW` (Hann) segments of a third of the record
  (:data:`SEGMENT_DIVISOR`, at least :data:`MIN_NPERSEG` samples), 50 % overlap
  (``noverlap = nperseg // 2``): seven segments, for the coherence and the
  random-error bound.
* **Padding**: the record is extended by half a segment of its end values on both
  sides. A sweep passes its highest frequencies in its last seconds, which would
  otherwise sit under the vanishing window edge of a single segment.
* **Grid**: the linear DFT grid (merging onto a coarse log grid smears the torsion
  resonance and biases k_tb); ``points_per_decade`` merges the spectra onto a log
  grid over the band instead.
* **Band**: detected from the recorded excitation (``frf.sweep_band``), then
  trimmed to where the estimate is trusted (:func:`usable_band`): without its
  first octave and its last 5 %, where the taper and the start transients bias
  H1, and not below four bins. It marks ``FRF.excited`` and is the fit's default
  band (``FitData.excited_band_hz``).
* **Gaps**: a log with gaps is estimated on its longest contiguous part.
* **Open loop**: from the motor torque M_mot to θp, ωp, M_tb (G23, G33, G43). With
  a logged rack torque M_d the input is the net pinion input per unit motor torque,
  M_mot − M_d/i_mot (i_mot·M_mot − M_d at the pinion, the paper's single input
  channel), and the FRFs are corrected for M_mot being held (ZOH) while M_d acts
  continuously (:func:`hold_correction`).
* **Closed loop**: from the reference θp,ref to θp, ωp, M_tb. The fit's data take
  the known controller out (the indirect route,
  :func:`sysid.identification.routes.indirect_fit_data`) and keep the closed-loop
  responses for the direct route; ``sysid frf`` shows the joint input-output
  estimate G = G_ry/G_ru by default, which needs no controller model.

The fit's own options (band, coherence threshold, weighting) are those of
:func:`sysid.fit`; its default band is the band found here.

References
----------
Paper section II-B (the sweep experiments and the FRFs G23, G33, G43 that the
fit of eq. (1)–(2) uses).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import frf
from sysid.errors import FitError, MissingSignalError, ParameterError
from sysid.identification.data import FitData, FrfNoise, SweepKernel, steering_channel
from sysid.identification.greybox import Sampling
from sysid.identification.routes import (
    STEERING_LOOP_CHANNELS,
    NodeRatios,
    controller_model,
    controller_pair,
    indirect_fit_data,
)
from sysid.io.messages import names_truncation_first
from sysid.recording import Recording
from sysid.system.presets import parameters_for

__all__ = [
    "METHODS",
    "MIN_NPERSEG",
    "PLANT_OUTPUTS",
    "QUIET_END_FRACTION",
    "QUIET_END_S",
    "SEGMENT_DIVISOR",
    "WINDOW",
    "estimate",
    "estimate_frf",
    "hold_correction",
    "quiet_ends",
    "segment_length",
    "usable_band",
]

log = logging.getLogger(__name__)

#: Welch window of every estimate.
WINDOW = "hann"
#: Default segment: the record (before padding) over this divisor.
SEGMENT_DIVISOR = 3.0
#: Shortest default segment, samples.
MIN_NPERSEG = 64
#: The measured plant outputs, in the model's channel order (G23, G33, G43 per M_mot).
PLANT_OUTPUTS = ("theta_p", "omega_p", "M_tb")
#: Estimation routes of :func:`estimate_frf`: M_mot -> y, joint input-output, θp,ref -> y.
METHODS = ("auto", "direct", "joint_io", "reference")

INPUT = "M_mot"
REFERENCE = "theta_p_ref"
RACK_TORQUE = "M_d"
_NET_RACK = "M_d/i_mot"  # the auxiliary output of the hold correction


def segment_length(n: int, nperseg: int | None = None) -> int:
    """The Welch segment for a record of ``n`` samples: ``nperseg``, or the default.

    Parameters
    ----------
    n : int
        Samples in the record (before the padding).
    nperseg : int, optional
        Requested segment; default ``max(MIN_NPERSEG, n // SEGMENT_DIVISOR)``.

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        ``nperseg`` is not positive or longer than the record.

    Examples
    --------
    >>> segment_length(60_001), segment_length(60_001, 4096), segment_length(100)
    (20000, 4096, 64)
    """
    if nperseg is None:
        return max(MIN_NPERSEG, int(n // SEGMENT_DIVISOR))
    if int(nperseg) < 2:
        raise ParameterError(f"nperseg: expected at least 2 samples, got {nperseg}")
    if int(nperseg) > n:
        raise ParameterError(f"nperseg {nperseg} is longer than the log ({n} samples)")
    return int(nperseg)


def usable_band(band: Any, fs: float, nperseg: int) -> tuple[float, float] | None:
    """The part of a detected sweep band where the estimate is trusted, Hz.

    The band without its first octave and its last 5 % (the window taper and the
    start transients bias H1 there), and not below four frequency bins, 4·fs/nperseg.

    Parameters
    ----------
    band : frf.ExcitationBand, (f_lo, f_hi) or None
        The detected sweep band.
    fs : float
        Sampling rate, Hz.
    nperseg : int
        Welch segment, samples.

    Returns
    -------
    (float, float) or None
        None when ``band`` is None.

    Examples
    --------
    >>> usable_band((0.2, 20.0), 1000.0, 20000)
    (0.4, 19.0)
    """
    if band is None:
        return None
    lo, hi = (band.f_lo_hz, band.f_hi_hz) if hasattr(band, "f_lo_hz") else band
    lo, hi = sorted((float(lo), float(hi)))
    f_lo, f_hi = max(2.0 * lo, 4.0 * fs / nperseg), 0.95 * hi
    if not f_lo < f_hi:
        raise FitError(
            f"the excitation sweeps {lo:.4g}-{hi:.4g} Hz: after its first octave, its last "
            f"5 % and four bins of {fs / nperseg:.3g} Hz nothing is left ({f_lo:.4g} Hz is "
            f"not below {f_hi:.4g} Hz); pass a band, or use a multisine's own estimator")
    return f_lo, f_hi


def hold_correction(H: frf.FRF, rack: frf.FRF, fs: float) -> frf.FRF:
    """Account for the rack torque acting continuously while M_mot is held.

    With u = M_mot − M_d/i_mot and θ = G (Z·M_mot − M_d/i_mot) (Z the ZOH factor of
    :class:`~sysid.identification.greybox.Sampling`, M_d not held), the measured θ/u
    is G·(Z (1 + H_d) − H_d) with H_d = (M_d/i_mot)/u, so G·Z — what the model with
    ZOH gives — is θ/u · Z / (Z + (Z − 1) H_d). Without it the sampled rack
    stiffness looks like extra pinion damping c_p·T/2.

    Parameters
    ----------
    H : frf.FRF
        The FRFs per net input u.
    rack : frf.FRF
        H_d = (M_d/i_mot)/u on the same grid (one output).
    fs : float
        Sampling rate of the log, Hz.

    Returns
    -------
    frf.FRF
        ``H`` corrected (response times the factor, variance times its squared
        magnitude).

    References
    ----------
    Eq. (2) with the motor torque through a zero-order hold (section II-B).

    Examples
    --------
    >>> f = np.array([1.0, 10.0])
    >>> H = frf.FRF(f, np.array([2.0, 2.0]) + 0j)
    >>> same = hold_correction(H, frf.FRF(f, np.zeros(2) + 0j), fs=1000.0)   # no rack torque
    >>> bool(np.allclose(same.response, H.response, rtol=1e-15))
    True
    """
    kappa = _hold_factor(rack.response[0, 0], H.freq_hz, fs)
    var = None if H.response_variance is None else \
        H.response_variance * np.abs(kappa)[None, None, :] ** 2
    settings = {**H.settings, "hold_correction": (
        "M_mot is held (ZOH) but M_d acts continuously: the net-input FRFs are multiplied "
        "by Z / (Z + (Z - 1) H_d), H_d = (M_d/i_mot)/u, Z the ZOH factor")}
    cov = None if H.output_covariance is None else \
        H.output_covariance * np.abs(kappa)[None, None, :] ** 2
    return dataclasses.replace(H, response=H.response * kappa[None, None, :],
                               response_variance=var, output_covariance=cov, settings=settings)


def _hold_factor(rack_response: np.ndarray, freq_hz: np.ndarray, fs: float) -> np.ndarray:
    """κ = Z / (Z + (Z − 1)·H_d) of :func:`hold_correction`."""
    Z = Sampling(1.0 / fs, zoh=True).factor(freq_hz)
    return Z / (Z + (Z - 1.0) * rack_response)


# -- helpers --------------------------------------------------------------------------------
def _net_input(rec: Recording, gear: float | None) -> tuple[np.ndarray, np.ndarray | None]:
    """(u, M_d/i_mot): the net input M_mot − M_d/i_mot with a gear ratio, else (M_mot, None)."""
    u = _signal(rec, INPUT)
    if gear is None:
        return u, None
    m_d = _signal(rec, RACK_TORQUE) / gear
    return u - m_d, m_d


def _require(rec: Recording, names: Sequence[str], what: str) -> None:
    missing = [n for n in names if n not in rec.names]
    if missing:
        raise MissingSignalError(
            f"{rec.metadata.source}: {what} needs signals {list(names)}; missing {missing} "
            f"(the log has {sorted(rec.names)}); map them with --signals"
        )


def _signal(rec: Recording, name: str) -> np.ndarray:
    return np.asarray(rec.signals[name].to_numpy(), dtype=float)


def _contiguous(rec: Recording) -> tuple[Recording, dict | None]:
    """The longest gap-free part of ``rec`` and where it lies (None: no gaps)."""
    if not rec.metadata.gaps:
        return rec, None
    parts = rec.segments()
    best = max(parts, key=len)
    log.warning("%s: %d gap(s); using the longest contiguous part (%.3g s of %.3g s)",
                rec.metadata.source, len(rec.metadata.gaps), best.duration_s, rec.duration_s)
    t = best.signals.index
    return best, {"start_s": float(t[0]), "end_s": float(t[-1]), "parts": len(parts)}


def _detect(x: np.ndarray, fs: float, source: str, name: str) -> frf.ExcitationBand | None:
    try:
        return frf.sweep_band(x, fs)
    except (frf.FRFError, np.linalg.LinAlgError) as exc:
        log.warning("%s: sweep band not detected from %s (%s); the whole grid is used",
                    source, name, exc)
        return None


def _i_mot(rec: Recording, system: str | None, i_mot: float | None) -> float | None:
    if i_mot is not None:
        return float(i_mot)
    if rec.metadata.i_mot:
        return float(rec.metadata.i_mot)
    system = system or rec.metadata.system
    return parameters_for(system.lower()).i_mot if system else None


def _method(rec: Recording, method: str) -> str:
    if method not in METHODS:
        raise ParameterError(f"method: expected one of {METHODS}, got {method!r}")
    names = rec.names
    if method != "auto":
        need = {"direct": [INPUT], "joint_io": [INPUT, REFERENCE], "reference": [REFERENCE]}
        _require(rec, need[method], f"method {method!r}")
        return method
    if REFERENCE in names and INPUT in names and rec.metadata.experiment != "open_loop":
        return "joint_io"
    if INPUT in names:
        return "direct"
    if REFERENCE in names:
        return "reference"
    raise MissingSignalError(f"{rec.metadata.source}: neither {INPUT} nor {REFERENCE} is logged "
                             f"(the log has {sorted(names)})")


def _outputs(rec: Recording, outputs: Sequence[str] | None) -> list[str]:
    if outputs is not None:
        wanted = [outputs] if isinstance(outputs, str) else list(outputs)
        _require(rec, wanted, "the outputs asked for")
        return wanted
    found = [s for s in PLANT_OUTPUTS if s in rec.names]
    if not found:
        _require(rec, PLANT_OUTPUTS, "an FRF of the plant outputs")
    return found


#: An excitation whose first and last :data:`QUIET_END_S` seconds have an RMS below this
#: fraction of the whole record's starts and ends at rest (a tapered sweep).
QUIET_END_FRACTION = 0.1
QUIET_END_S = 0.05


def quiet_ends(x: np.ndarray, fs: float) -> bool:
    """Whether an excitation starts and ends at rest: the sweep estimator's condition.

    The whole record's response ``Y/U`` is exact when the record holds the whole
    response; an excitation cut off at full amplitude leaves the response to its
    last cycles outside the record (a leakage error the Welch window tapers
    away). The default estimator is "sweep" when the RMS of the first and of the
    last :data:`QUIET_END_S` seconds is below :data:`QUIET_END_FRACTION` of the
    record's (mean removed), else Welch H1.

    Examples
    --------
    >>> t = np.arange(0.0, 20.0, 1e-3)
    >>> x = np.sin(2 * np.pi * t)
    >>> quiet_ends(x, 1000.0), quiet_ends(x * np.minimum(1.0, np.minimum(t, 20 - t)), 1000.0)
    (False, True)
    """
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = max(1, int(QUIET_END_S * fs))
    if x.size < 4 * n:
        return False
    total = float(np.sqrt(np.mean(x**2)))
    ends = max(float(np.sqrt(np.mean(x[:n] ** 2))), float(np.sqrt(np.mean(x[-n:] ** 2))))
    return total > 0 and ends < QUIET_END_FRACTION * total


def _checked_band(band: Any) -> tuple[float, float]:
    """A band given by the caller as (f_lo, f_hi) floats, 0 <= f_lo < f_hi Hz."""
    lo, hi = float(band[0]), float(band[1])
    if not 0 <= lo < hi:
        raise ParameterError(f"band: expected 0 <= f_lo < f_hi Hz, got {band}")
    return lo, hi


def _padded(x: np.ndarray, pad: int) -> np.ndarray:
    """Half a segment of the end values before and after the record (axis 0)."""
    return np.concatenate([np.repeat(x[:1], pad, axis=0), x, np.repeat(x[-1:], pad, axis=0)])


# -- the local polynomial estimate ----------------------------------------------------------
#: Estimators of :func:`estimate_frf`: frf's, the local polynomial method ("lpm") and the
#: local rational method ("lrm", chosen explicitly).
ESTIMATORS = (*frf.ESTIMATORS, "lpm", "lrm")
#: The estimators of one DFT of the whole record with a local model per line.
LOCAL_ESTIMATORS = ("lpm", "lrm")
#: The excited band: where the input's spectrum, averaged over an LPM window, is within this
#: factor of its largest value (-30 dB: a log sweep's density falls by 23 dB over 0.1-20 Hz).
EXCITED_POWER_FRACTION = 1e-3


def excited_band(x: np.ndarray, fs: float, lines: int = 2 * 12 + 1) -> tuple[float, float]:
    """The band an excitation excites, from its spectrum: an ordered interval, Hz.

    The record's periodogram averaged over ``lines`` neighbouring DFT lines; the band
    runs from the lowest to the highest frequency where that average is within
    :data:`EXCITED_POWER_FRACTION` of its largest value. Any excitation has one —
    sweep, multisine, noise, stepped sine — and f_lo < f_hi by construction.

    Raises
    ------
    FitError
        The input excites no band: constant, or all its power in one or two lines
        (a single sine); the message says where its power lies.

    Examples
    --------
    A multisine on the odd multiples of 0.5 Hz from 1.5 to 9.5 Hz:

    >>> t = np.arange(0.0, 40.0, 1e-3)
    >>> x = sum(np.sin(2 * np.pi * 0.5 * k * t + k) for k in range(3, 20, 2))
    >>> lo, hi = excited_band(x, 1000.0)
    >>> 1.0 < lo < 1.5, 9.5 < hi < 10.0
    (True, True)
    """
    x = np.asarray(x, dtype=float)
    P = np.abs(np.fft.rfft(x - x.mean())) ** 2
    P[0] = 0.0
    if not np.any(P > 0):
        raise FitError("the excitation is constant: it excites no frequency")
    avg = np.convolve(P, np.ones(lines) / lines, mode="same")
    on = np.flatnonzero(avg >= EXCITED_POWER_FRACTION * avg.max())
    f = np.arange(P.size) * fs / x.size
    lo, hi = float(f[on[0]]), float(f[on[-1]])
    if on[-1] - on[0] < 2 * lines:
        peak = float(f[int(np.argmax(P))])
        raise FitError(f"the excitation excites only {lo:.4g}-{hi:.4g} Hz (its power peaks at "
                       f"{peak:.4g} Hz): too narrow a band for an FRF; excite a band (a sweep, "
                       "a multisine) or several frequencies (a stepped sine)")
    return lo, hi


#: Outputs that integrate (a pole at the origin with a free steering wheel): the local
#: polynomial estimate takes their first difference.
INTEGRATING = ("theta_p", "theta_s")


def _differenced(Y: np.ndarray, integrating: np.ndarray) -> np.ndarray:
    """Y (n, k) with its integrating columns replaced by their first difference (first 0)."""
    return np.where(integrating[None, :], np.diff(Y, axis=0, prepend=Y[:1]), Y)


def _integrator_gain(freq_hz: np.ndarray, fs: float, integrating: np.ndarray) -> np.ndarray:
    """1/(1 − z⁻¹) for the integrating outputs, 1 for the others, (k, n_freq); 0 at DC."""
    with np.errstate(divide="ignore", invalid="ignore"):
        D = 1.0 - np.exp(-2j * np.pi * np.asarray(freq_hz, dtype=float) / fs)
        d = np.where(integrating[:, None], 1.0 / D[None, :], 1.0)
    return np.where(np.isfinite(d), d, 0.0)


def _undifference(lp: Any, integrating: np.ndarray, fs: float) -> tuple[Any, np.ndarray]:
    """The local polynomial estimate of differenced outputs back to the outputs themselves.

    Ĝ = Ĝ'/(1 − z⁻¹) per differenced output, its variance and cross terms likewise;
    the noise model keeps the differenced noise and takes 1/(1 − z⁻¹) as its mixing
    (returned per line and output, (n_freq, k)).
    """
    if not integrating.any():
        return lp, np.ones((lp.lines.size, integrating.size), dtype=complex)
    h = lp.frf
    d = _integrator_gain(h.freq_hz, fs, integrating)  # (k, n_freq)
    cov = h.output_covariance * d[:, None, :] * np.conj(d)[None, :, :]
    h = dataclasses.replace(h, response=h.response * d[:, None, :],
                            response_variance=h.response_variance * np.abs(d[:, None, :]) ** 2,
                            output_covariance=cov,
                            settings={**h.settings, "differenced": [
                                n for n, i in zip(h.output_names, integrating, strict=True)
                                if i]})
    return dataclasses.replace(lp, frf=h), d.T


@dataclass(frozen=True, eq=False)
class LpmEstimate:
    """A log's local-model FRF (hold-corrected) and its noise model for the fit.

    ``noise``: channels named by the outputs, mixing κ (the hold correction) or 1. The
    local rational estimate's with its denominator shared by the outputs (``frf.lrm``):
    the influence with D held at D̂, a_k(r) = [A⁺]₀(r) D̂_k(r), the same for every
    output (``LocalRational.held_influence``); the first-order effect of the noise on
    D̂ itself, which reaches across outputs, is left out (measured on a stopped EPAS
    sweep: it adds 1–3 % to Var(Ĝ); ``frf.lrm``'s notes). None with one denominator per
    output (a logged rack torque): each output's influence is its own, which
    :class:`FrfNoise` (one influence per point) does not hold; the per-line variances and
    cross-output covariances stay in the FRF, and a fit that needs the noise model
    (``weighting="ml"``, ``noise="known"``) refuses these data.
    """

    frf: frf.FRF
    noise: FrfNoise | None


def _local_model(u: np.ndarray, Y: np.ndarray, fs: float, band: Any, estimator: str,
                 m_d: np.ndarray | None, dft: Any = None, **names: Any) -> Any:
    """``frf.local_polynomial`` or ``frf.local_rational`` of the (differenced) outputs.

    The local rational estimate takes one denominator for the plant's outputs (they share
    its poles) unless a logged rack torque is among them (its response to u is not the
    plant's): one per output then. Either regresses the rack torque out of the noise.
    """
    if estimator == "lrm":
        from frf.lrm import local_rational

        return local_rational(u, Y, fs, band=band, noise_inputs=m_d, dft=dft,
                              denominator="common" if m_d is None else "output", **names)
    from frf.lpm import local_polynomial

    return local_polynomial(u, Y, fs, band=band, noise_inputs=m_d, dft=dft, **names)


def _lpm_frf(rec: Recording, method: str, outs: list[str], band: Any, system: str | None,
             i_mot: float | None, segment: dict | None, estimator: str = "lpm",
             dft: Any = None) -> LpmEstimate:
    """The local polynomial (or rational) estimate of :func:`estimate_frf` (direct or
    reference method); ``dft`` the record's DFTs (:func:`_reference_dft`) if made before."""

    fs = float(rec.fs)
    units = dict(rec.metadata.units)
    excitation = INPUT if method == "direct" else REFERENCE
    Y = np.column_stack([_signal(rec, s) for s in outs])
    notes: dict[str, Any] = {"input": excitation}
    u, m_d, gear = _signal(rec, excitation), None, None
    if method == "direct" and RACK_TORQUE in rec.names:
        gear = _i_mot(rec, system, i_mot)
        if gear is None:
            raise ParameterError(
                f"{rec.metadata.source}: M_d is logged, and the net input M_mot - M_d/i_mot "
                "needs the gear ratio i_mot; give the system or i_mot (or log them)")
        u, m_d = _net_input(rec, gear)
        notes.update(input="M_mot - M_d/i_mot (net pinion input / i_mot)", i_mot=gear)
    sweep = _detect(u, fs, rec.metadata.source, excitation) if band is None else None
    if band is None:
        band = (sweep.f_lo_hz, sweep.f_hi_hz) if sweep is not None else excited_band(u, fs)
    else:
        band = _checked_band(band)
    if np.ptp(u) == 0.0:
        raise frf.FRFError(f"{rec.metadata.source}: the input {excitation} is constant: it "
                           "excites nothing to estimate an FRF from")
    # an angle integrates (θp's free response drifts: a transient like 1/f that no low-degree
    # polynomial follows at low lines, which inflated its noise estimate 1e2-1e6 times below
    # 2 Hz): the LPM takes its first difference, whose DFT is (1 - z⁻¹)·Y plus a constant
    # (the ends), and the response is divided by 1 - z⁻¹ after
    integrating = np.array([s in INTEGRATING for s in outs] + ([False] if gear else []))
    Yd = _differenced(Y if m_d is None else np.column_stack([Y, m_d]), integrating)
    # the rack torque is regressed out of the noise (_record_noise: its random part drives
    # the outputs through G·(Z − 1), no smooth multiple of u)
    lp = _local_model(u, Yd, fs, band, estimator, m_d, dft, input_name=excitation,
                      output_names=outs + ([_NET_RACK] if gear else []),
                      input_unit=units.get(excitation, ""),
                      output_units=[units.get(s, "") for s in outs]
                      + ([units.get(INPUT, "")] if gear else []))
    lp, scale = _undifference(lp, integrating, fs)
    h = lp.frf
    k = len(outs)
    kappa = np.ones(h.n_freq, dtype=complex)
    if gear is not None:
        kappa = _hold_factor(h.response[k, 0], h.freq_hz, fs)
        kappa = np.where(np.isfinite(kappa), kappa, 1.0)
        h = hold_correction(h[outs], h[_NET_RACK], fs)
    excited = np.isfinite(h.response_variance).all(axis=(0, 1)) \
        & (h.freq_hz >= band[0]) & (h.freq_hz <= band[1])
    resolved = h.freq_hz[excited]
    band_hz = [float(resolved[0]), float(resolved[-1])] if resolved.size else None
    settings = {**h.settings, **notes, "method": method, "excitation": excitation,
                "excited_band_hz": list(band), "band_hz": band_hz, "segment": segment,
                "sweep": None if sweep is None else sweep.summary(), "estimator": estimator}
    h = dataclasses.replace(h, excited=excited, settings=settings)
    influence = lp.influence if estimator == "lpm" else lp.held_influence
    if influence is None:  # a local rational estimate with one denominator per output
        return LpmEstimate(h, None)
    mixing = (kappa[:, None] * scale[:, :k])[:, :, None] * np.eye(k)[None]
    noise = FrfNoise(tuple(outs), h.freq_hz, lp.lines - lp.half_width, influence, mixing,
                     lp.noise_covariance[:k, :k], np.asarray(h.dof), estimator)
    return LpmEstimate(h, noise)


# -- FRF ------------------------------------------------------------------------------------
def estimate_frf(
    recording: Recording,
    *,
    method: str = "auto",
    outputs: Sequence[str] | None = None,
    nperseg: int | None = None,
    noverlap: int | None = None,
    estimator: str | None = None,
    points_per_decade: float | None = None,
    band: tuple[float, float] | None = None,
    detect_band: bool = True,
    system: str | None = None,
    i_mot: float | None = None,
) -> frf.FRF:
    """The FRFs of a log with the stage's defaults (the module notes): what ``sysid frf`` writes.

    Parameters
    ----------
    recording : Recording
        From :func:`sysid.load`.
    method : {"auto", "direct", "joint_io", "reference"}
        ``"direct"``: from M_mot (net of M_d/i_mot when M_d is logged, hold-corrected)
        to the outputs; ``"joint_io"``: the plant G = G_ry/G_ru from θp,ref through
        the recorded M_mot (closed loop, no controller model); ``"reference"``: the
        closed-loop responses from θp,ref. ``"auto"``: joint_io when θp,ref and
        M_mot are logged and the log is not open loop, else direct, else reference.
    outputs : sequence of str, optional
        Default: those of θp, ωp, M_tb that are logged.
    nperseg, noverlap : int, optional
        Welch segment (default :func:`segment_length`) and overlap (nperseg // 2).
    estimator : {"lpm", "lrm", "sweep", "H1", "H2", "Hv"}, optional
        The direct and reference methods. Default "lpm" (the local polynomial
        method, ``frf.lpm``; see the module notes); "lrm" the local rational method
        (``frf.lrm``: exact across its window for a lightly damped mode, one
        denominator for the plant's outputs), only when chosen; "H1" when a Welch option
        (``nperseg``, ``noverlap``) or a log grid (``points_per_decade``) is given,
        and for the joint input-output method.
    points_per_decade : float, optional
        Merge onto a log grid of this density (None or 0: the linear grid).
    band : (f_lo, f_hi), optional
        The trusted band, Hz; default detected from the excitation (M_mot for the
        direct method, θp,ref otherwise) and trimmed by :func:`usable_band`.
    detect_band : bool
        False: no band (nothing marked as excited) unless ``band`` is given.
    system, i_mot : optional
        The gear ratio of the net input (default the log's metadata, else the Table I
        value of the system); needed only when M_d is logged.

    Returns
    -------
    frf.FRF
        Outputs per input (``M_mot``, or ``theta_p_ref`` for the reference method),
        coherence, random-error variance, ``excited`` over the band; ``settings`` also
        hold the method, the excitation, the band, the detected sweep and the
        contiguous part used.

    Raises
    ------
    MissingSignalError
        The method's signals or the outputs are not logged.
    ParameterError
        An invalid option, or M_d logged without a known i_mot.
    frf.FRFError
        The signals do not allow an estimate (constant input, too short, ...).

    References
    ----------
    Section II-B (sweep experiments; G23, G33, G43 of eq. (2)).

    Examples
    --------
    >>> import pandas as pd, scipy.signal
    >>> from sysid.recording import Recording, RecordingMetadata
    >>> fs = 1000.0
    >>> t = np.arange(0.0, 30.0, 1 / fs)
    >>> u = scipy.signal.chirp(t, 0.5, 30.0, 20.0, method="logarithmic")
    >>> df = pd.DataFrame({"M_mot": u, "M_tb": 2.0 * u}, index=pd.Index(t, name="time"))
    >>> meta = RecordingMetadata(source="doc", format="csv", time_source="column",
    ...                          start_time_ns=0, fs_hz=fs)
    >>> h = estimate_frf(Recording(df, meta))
    >>> h.estimator, h.output_names, bool(np.allclose(h.excited_only().response, 2.0))
    ('lpm', ('M_tb',), True)
    >>> estimate_frf(Recording(df, meta), estimator="H1").settings["nperseg"]
    10000
    """
    if estimator is not None and estimator not in ESTIMATORS:
        raise ParameterError(f"estimator: expected one of {ESTIMATORS}, got {estimator!r}")
    if points_per_decade is not None and not points_per_decade >= 0:
        raise ParameterError(f"points_per_decade: expected >= 0, got {points_per_decade}")
    rec, segment = _contiguous(recording)
    source = rec.metadata.source
    method = _method(rec, method)
    if estimator is None:  # segment options ask for Welch; so do a log grid and joint_io
        welch = points_per_decade or nperseg is not None or noverlap is not None
        estimator = "H1" if welch or method == "joint_io" else "lpm"
    if estimator in LOCAL_ESTIMATORS and points_per_decade:
        raise ParameterError(f"estimator {estimator!r} is on the DFT's linear grid; drop "
                             "points_per_decade, or choose 'H1' for a log grid")
    if method == "joint_io" and estimator != "H1":
        raise ParameterError(f"estimator {estimator!r}: the joint input-output method is H1 "
                             "(the ratio of two H1 estimates); choose method='reference' or "
                             "'direct' for another estimator")
    outs = _outputs(rec, outputs)
    if estimator in LOCAL_ESTIMATORS:
        return _lpm_frf(rec, method, outs, band, system, i_mot, segment, estimator).frf
    fs = float(rec.fs)
    n = len(rec)
    nps = segment_length(n, nperseg)
    excitation = INPUT if method == "direct" else REFERENCE
    sweep = _detect(_signal(rec, excitation), fs, source, excitation) \
        if band is None and detect_band else None
    if band is not None:
        band = _checked_band(band)
    else:
        band = usable_band(sweep, fs, nps)
    units = dict(rec.metadata.units)
    kw: dict[str, Any] = {"nperseg": nps, "noverlap": noverlap, "window": WINDOW,
                          "output_units": [units.get(s, "") for s in outs], "band": band}
    if points_per_decade:
        f_lo, f_hi = (fs / n, fs / 2) if band is None else band
        kw.update(points_per_decade=float(points_per_decade),
                  f_min_hz=max(f_lo, fs / nps) * 0.999, f_max_hz=f_hi * 1.001)
    pad = nps // 2
    Y = _padded(np.column_stack([_signal(rec, s) for s in outs]), pad)
    notes: dict[str, Any] = {"input": excitation}
    if method == "direct":
        rack = RACK_TORQUE in rec.names
        gear = _i_mot(rec, system, i_mot) if rack else None
        if rack and gear is None:
            raise ParameterError(
                f"{source}: M_d is logged, and the net input M_mot - M_d/i_mot needs the "
                "gear ratio i_mot; give the system or i_mot (or log them)")
        u, m_d = _net_input(rec, gear)
        if rack:
            Y = np.column_stack([Y, _padded(m_d, pad)])
            kw["output_units"] = [*kw["output_units"], units.get(INPUT, "")]
            notes["input"] = "M_mot - M_d/i_mot (net pinion input / i_mot)"
            notes["i_mot"] = gear
        h = frf.estimate(_padded(u, pad), Y, fs, estimator=estimator, input_name=INPUT,
                         output_names=[*outs, _NET_RACK] if rack else outs,
                         input_unit=units.get(INPUT, ""), **kw)
        if rack:
            h = hold_correction(h[outs], h[_NET_RACK], fs)
    elif method == "joint_io":
        h = frf.closed_loop.joint_io(_padded(_signal(rec, REFERENCE), pad),
                                     _padded(_signal(rec, INPUT), pad), Y, fs, input_name=INPUT,
                                     output_names=outs, input_unit=units.get(INPUT, ""), **kw)
    else:
        h = frf.estimate(_padded(_signal(rec, REFERENCE), pad), Y, fs, estimator=estimator,
                         input_name=REFERENCE, output_names=outs,
                         input_unit=units.get(REFERENCE, ""), **kw)
    settings = {**h.settings, **notes, "method": method, "excitation": excitation,
                "padding": pad, "band_hz": None if band is None else list(band),
                "sweep": None if sweep is None else sweep.summary(), "segment": segment}
    return dataclasses.replace(h, settings=settings)


# -- fit data -------------------------------------------------------------------------------
def _record_response(recording: Recording, h: frf.FRF
                     ) -> tuple[frf.FRF, SweepKernel, FrfNoise]:
    """The open-loop sweep estimate the fit takes, and how it was formed from the record.

    ``h`` is :func:`estimate_frf`'s (the record padded with its end values); the fit
    takes the response of the record itself extended with zeros
    (``frf.sweep_response(..., extend="zero")``, hold-corrected like ``h``). When the
    plant does not rest at the record's ends — a rack load keeps an EPAS moving —
    the error of that estimate is the free response from the end states and a
    level per output, which the fit solves for (:class:`SweepKernel`); the padded
    record's error has no form a model can follow. At rest both are exact. The
    coherence and the random-error variance stay those of ``h``.
    """
    rec, _ = _contiguous(recording)
    fs = float(rec.fs)
    nps = int(h.settings["nperseg"])
    outs = list(h.output_names)
    rack = RACK_TORQUE in rec.names
    # the gear ratio estimate_frf resolved (it refuses a logged M_d without one)
    u, m_d = _net_input(rec, float(h.settings["i_mot"]) if rack else None)
    Y = np.column_stack([_signal(rec, s) for s in outs] + ([m_d] if rack else []))
    nodes = frf.spectral.sweep_ratios(u, Y, nps, extend="zero")
    ratios = nodes.ratios  # (k_out, n, n_taps)
    f_nodes = nodes.index * fs / nodes.n_fft
    if rack:
        # the hold correction node by node: κ varies across a bin's nodes as H_d does
        # (≈ 1/f² at low frequency), and κ of the bin times the kernel's average would
        # leave a c_p·T·σ²/f²-order error (1e-5 of the parameters at 1 kHz, 120 s)
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = _hold_factor(ratios[-1], f_nodes, fs)
        kappa = np.where(np.isfinite(kappa), kappa, 1.0)
        # the motor torque's ZOH aliases, the rack torque's continuous action does not: the
        # alias part of θ/u comes out of the correction times (1 + H_d), not once
        # (c_p·T²/12J of gain on G33 otherwise)
        alias_gain = np.sum(nodes.weight * (1.0 + ratios[-1]) * kappa, axis=-1)
        alias_gain = np.where(np.isfinite(alias_gain), alias_gain, 1.0)
    else:
        kappa = np.ones(f_nodes.shape, dtype=complex)
        alias_gain = np.ones(f_nodes.shape[0], dtype=complex)
    with np.errstate(invalid="ignore"):  # bins where U = 0 (DC): NaN, out of every band
        resp = np.sum(nodes.weight[None] * kappa[None] * ratios[: len(outs)], axis=-1)
    kernel = SweepKernel(f_nodes, nodes.weight, nodes.input_dft, kappa, u.size, fs, alias_gain)
    settings = {**h.settings, "kernel_hz": frf.spectral.sweep_kernel_hz(u.size, nps, fs),
                "extend": "zero (the fit's record response)"}
    h = dataclasses.replace(h, response=resp[:, None, :], settings=settings)
    with np.errstate(divide="ignore", invalid="ignore"):
        influence = nodes.weight * kappa / nodes.input_dft  # Ĝ_p = Σ_o a_p(o) Y(index_p + o)
    influence = np.where(np.isfinite(influence), influence, 0.0)
    band = h.settings["band_hz"]
    rows = np.ones(h.n_freq, dtype=bool) if band is None else \
        (h.freq_hz >= band[0] * (1 - 1e-9)) & (h.freq_hz <= band[1] * (1 + 1e-9))
    first, influence = _on_record_lines(influence, nodes.index, nodes.n_fft, u.size, rows)
    noise = FrfNoise(tuple(outs), h.freq_hz, first, influence,
                     np.broadcast_to(np.eye(len(outs)), (h.n_freq, len(outs), len(outs))),
                     *_record_noise(rec, u, outs, h.freq_hz, h.settings["band_hz"], m_d),
                     "sweep")
    return h, kernel, noise


#: Record lines each side of a point that carry its sweep estimate's noise influence: the
#: extended record's bins spread over the record's lines as a Dirichlet kernel (energy
#: decaying as 1/δ²), and ±40 lines hold all of it but at most 2/(π²·40) = 0.5 %.
RECORD_INFLUENCE_HALF_WIDTH = 40


def _on_record_lines(influence: np.ndarray, index: np.ndarray, n_fft: int, n: int,
                     rows: np.ndarray, half: int = RECORD_INFLUENCE_HALF_WIDTH
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The influence of the extended record's bins, carried onto the record's own lines.

    The record of n samples extended with zeros to n_fft: its DFT at bin j is
    V_ext(j) = Σ_m V(m) K(m/n − j/n_fft), K(x) = (1/n) Σ_{t<n} e^{2πi t x}, over the lines
    m of the record's n-point DFT, which are the independent ones (white noise: E V(m)
    conj V(m') = 0 for m ≠ m', and Σ_m |K|² = 1). Neighbouring bins of the extended DFT
    are not independent (|K| = 0.3 one bin apart when n/n_fft = 3/4); taken as
    independent, the variance of a kernel's average lost its cross terms — 20-25 %
    where a log sweep passes mid-record, where the terms' phases line up. Returns
    (first line, influence (n_p, 2·half + 1)): Ĝ_p = Σ_m b_p(m) V(first_p + m), at the
    points ``rows`` (the band the fit keeps: the others' influence is left zero).
    """
    mid = index[:, index.shape[1] // 2]
    first = np.rint(mid * n / n_fft).astype(int) - half
    out = np.zeros((index.shape[0], 2 * half + 1), dtype=complex)
    index, influence = index[rows], influence[rows]
    m = first[rows][:, None] + np.arange(2 * half + 1)[None, :]  # (n_rows, L)
    # K = (1 − e^{2πi n x}) / (n (1 − e^{2πi x})), x = m/n − j/n_fft; e^{2πi n x} does not
    # depend on the (integer) m, and e^{2πi x} is a product of a factor per m and per j
    e_j = np.exp(-2j * np.pi * index / n_fft)  # (n_p, n_taps)
    num = (1.0 - np.exp(-2j * np.pi * (index * n % n_fft) / n_fft)) / n
    den = 1.0 - np.exp(2j * np.pi * m / n)[:, :, None] * e_j[:, None, :]
    at = np.abs(den) < 1e-12  # the bin is one of the record's lines
    K = np.where(at, 1.0 + 0j, num[:, None, :] / np.where(at, 1.0, den))
    out[rows] = np.einsum("plo,po->pl", K, influence)
    return first, out


def _record_noise(rec: Recording, u: np.ndarray, outs: list[str], freq_hz: np.ndarray,
                  band: tuple[float, float] | None, m_d: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Σ_V of the record's DFT at ``freq_hz`` and its dof: the local polynomial estimate's
    over ``band`` (outside it, the nearest line's: the fit keeps the band only).

    A logged rack torque (``m_d`` = M_d/i_mot) is a second input of the noise regression:
    the outputs are G·(Z·M_mot − M_d/i_mot) (:func:`hold_correction`), i.e. G·Z·u plus
    G·(Z − 1)·M_d/i_mot, and the random part of M_d (the road load) is no smooth multiple
    of u. Regressed on u alone, that term was counted as noise: on the simulated EPAS
    sweeps it made the noise model of θp below 2 Hz and of ωp at every frequency 5-90
    times the true noise variance (a noise-free log's noise model 50-90 times it), the
    fit's error bars 2-3 times too wide. With M_d regressed out as well (its own local
    polynomial response) the noise-free log's model is 1e-2 of the noise or less.

    The noise of the outputs themselves (an integrating output's differenced noise
    divided by 1 − z⁻¹ again). Where the estimate has no window (the grid's ends) the
    nearest one's. Σ_V is that of the record's own n-point DFT lines, on which the
    estimate's influence is carried (:func:`_on_record_lines`): those lines are
    independent, the zero-extended record's finer bins are not.
    """
    from frf.lpm import MIN_LINE_OVER_HALF_WIDTH, noise_spectrum

    fs = float(rec.fs)
    integrating = np.array([s in INTEGRATING for s in outs])
    Y = _differenced(np.column_stack([_signal(rec, s) for s in outs]), integrating)
    f = np.asarray(freq_hz, dtype=float)
    lo, hi = (0.0, np.inf) if band is None else band
    ok = np.isfinite(f) & (f > 0) & (f >= lo) & (f <= hi)
    ns = noise_spectrum(u, Y, fs, band=(float(f[ok].min()), float(f[ok].max()))
                        if ok.any() else None, noise_inputs=m_d)
    pos = np.clip(np.searchsorted(ns.freq_hz, f), 0, ns.freq_hz.size - 1)
    d = _integrator_gain(f, fs, integrating)
    S = ns.covariance[..., pos] * d[:, None, :] * np.conj(d)[None, :, :]
    # below MIN_LINE_OVER_HALF_WIDTH half-widths the windows' residuals hold the response's
    # approximation error, not the noise (θp's estimate there ran 10-1e4 times too high): the
    # noise spectrum there is taken flat from the first line that is resolved
    first = MIN_LINE_OVER_HALF_WIDTH * ns.half_width
    if np.any(ns.lines >= first):
        j = int(np.argmax(ns.lines >= first))
        d0 = _integrator_gain(ns.freq_hz[j:j + 1], fs, integrating)[:, 0]
        S[..., f < ns.freq_hz[j]] = (ns.covariance[..., j] * d0[:, None]
                                     * np.conj(d0)[None, :])[..., None]
    return S, ns.dof[pos]


def _with_kernel(sampling: Sampling, h: frf.FRF) -> Sampling:
    """The log's sampling with the estimate's frequency kernel (the sweep estimator's)."""
    kernel = float(h.settings.get("kernel_hz", 0.0) or 0.0)
    return dataclasses.replace(sampling, kernel_hz=kernel) if kernel else sampling


def _file_meta(rec: Recording) -> dict:
    return dict(rec.metadata.file_metadata or {})


def _delay_s(rec: Recording, fs: float, delay_s: float | None) -> float:
    if delay_s is not None:
        return float(delay_s)
    meta = _file_meta(rec)
    for key in ("transport_delay_s", "delay_s"):
        if key in meta:
            return float(meta[key])
    if "delay_samples" in meta:
        return float(meta["delay_samples"]) / fs
    return 0.0


def _in_band(h: frf.FRF, band: tuple[float, float] | None, source: str) -> frf.FRF:
    if band is None:
        return h
    try:
        return h.select(*band)
    except frf.FRFError:
        raise FitError(f"{source}: no frequency of the FRF lies in the band {band} Hz") from None


@names_truncation_first
def estimate(
    recording: Recording,
    *,
    system: str | None = None,
    i_mot: float | None = None,
    controller: Any = None,
    closed_loop: bool | None = None,
    nperseg: int | None = None,
    points_per_decade: float | None = None,
    band: tuple[float, float] | None = None,
    zoh: bool = True,
    delay_s: float | None = None,
    estimator: str | None = None,
) -> FitData:
    """The measured FRFs of one log, ready for :func:`sysid.fit` (the stage's defaults).

    Open loop: G23, G33, G43 from :func:`estimate_frf` (direct method). Closed loop:
    the responses from θp,ref (reference method), the known controller taken out
    (indirect route); the closed-loop responses stay in ``FitData.closed`` and the
    controller in ``FitData.controller`` for the direct route.

    Parameters
    ----------
    recording : Recording
        From :func:`sysid.load`.
    system : {"epas", "ffb"}, optional
        Default: the log's metadata.
    i_mot : float, optional
        Known gear ratio; default the metadata's, else the Table I value.
    controller : Controller or spec dict, optional
        The controller in the loop (closed loop); default the metadata's spec.
    closed_loop : bool, optional
        Default: the metadata's experiment, else whether θp,ref was logged.
    nperseg : int, optional
        Welch segment (default :func:`segment_length`: a third of the record).
    points_per_decade : float, optional
        Log-grid density (None: the linear grid).
    band : (f0, f1), optional
        Default: detected from the recorded excitation (:func:`usable_band`).
    zoh : bool
        Include the zero-order hold of the input in the model for this log.
    delay_s : float, optional
        Known transport delay (default the metadata's, else 0).
    estimator : {"sweep", "lpm", "lrm", "periodic", "stepped", "H1", "H2", "Hv"}, optional
        Default by the excitation (the module notes): periodic, stepped, the local
        polynomial method for a closed loop, else the sweep estimator with the
        record's transient fitted. "lrm", the local rational method, only when chosen:
        its data carry its :class:`FrfNoise` (the influence with the shared denominator
        held at its estimate, :class:`LpmEstimate`) unless a rack torque is logged (one
        denominator per output: ``FitData.noise`` None, and the fit's default HAC
        covariance needs none).

    Returns
    -------
    FitData
        Method ``"open_loop"`` or ``"indirect"``; ``excited_band_hz`` the band;
        ``sampling`` the log's ZOH and delay; ``info`` the system, i_mot, input and
        the estimator settings (JSON-safe).

    Raises
    ------
    MissingSignalError
        The log lacks the signals the route needs.
    FitError
        A closed-loop log without a known controller (or not a position controller);
        the system unknown.

    References
    ----------
    Section II-B (FRFs G23, G33, G43; indirect identification of the FFb).

    Examples
    --------
    >>> from pathlib import Path
    >>> import sysid
    >>> logs = Path(sysid.__file__).parents[1] / "datasets"
    >>> data = sysid.estimate(sysid.load(logs / "epas_open_loop_p11_per_topic_json_zstd.mcap"))
    >>> data.channels, data.method, data.info["rack_torque"]
    (('G23', 'G33', 'G43'), 'open_loop', True)
    """
    meta = recording.metadata
    system = (system or meta.system or "").lower() or None
    if system is None:
        raise FitError(f"{meta.source}: the system is not in the log's metadata; pass --system")
    preset = parameters_for(system)
    i_mot = float(i_mot if i_mot is not None else (meta.i_mot or preset.i_mot))
    fs = float(recording.fs)
    sampling = Sampling(1.0 / fs, zoh=zoh, delay_s=_delay_s(recording, fs, delay_s))
    if closed_loop is None:
        closed_loop = (meta.experiment == "closed_loop") if meta.experiment else \
            REFERENCE in recording.names
    info: dict[str, Any] = {"system": system, "i_mot": i_mot, "fs_hz": fs, "source": meta.source}
    if estimator is not None and estimator not in (*ESTIMATORS, "periodic", "stepped"):
        raise ParameterError(f"estimator: expected one of {(*ESTIMATORS, 'periodic', 'stepped')}"
                             f", got {estimator!r}")
    opts = _EstimateOptions(band, nperseg, points_per_decade, estimator)
    if not closed_loop:
        return _open_loop_estimate(recording, i_mot, sampling, info, opts)
    return _closed_loop_estimate(recording, system, i_mot, controller, sampling, info, opts)


@dataclass(frozen=True)
class _EstimateOptions:
    """The estimation options of :func:`estimate` that both routes read."""

    band: tuple[float, float] | None
    nperseg: int | None
    points_per_decade: float | None
    estimator: str | None

    def frf_options(self, estimator: str) -> dict[str, Any]:
        """The keyword arguments of :func:`estimate_frf` with ``estimator``."""
        return {"nperseg": self.nperseg, "points_per_decade": self.points_per_decade,
                "band": self.band, "estimator": estimator}


def _open_loop_estimate(recording: Recording, i_mot: float, sampling: Sampling,
                        info: dict[str, Any], opts: _EstimateOptions) -> FitData:
    """:func:`estimate` of an open-loop log: G23, G33, G43 by the direct method."""
    _require(recording, [INPUT], "the open-loop fit")
    if not any(n in recording.names for n in PLANT_OUTPUTS):
        _require(recording, PLANT_OUTPUTS, "the open-loop fit")
    estimator, band = opts.estimator, opts.band
    if estimator in LOCAL_ESTIMATORS:
        return _lpm_fit_data(recording, i_mot, band, sampling, info, estimator)
    if estimator in (None, "periodic", "stepped") and not opts.points_per_decade:
        # a multisine and a stepped sine have their own estimators; anything else is a
        # sweep (or noise): the record's response with its transient fitted
        kind = estimator or frf.excitation_kind(_signal(recording, INPUT),
                                                float(recording.fs)).kind
        if kind in ("periodic", "stepped"):
            return _harmonic_fit_data(recording, kind, i_mot, band, sampling, info)
        estimator = None
    if estimator is None:  # the fit's default: the record's response, transient fitted
        estimator = "H1" if opts.points_per_decade else "sweep"
    source, fs = recording.metadata.source, float(recording.fs)
    h = estimate_frf(recording, method="direct", i_mot=i_mot, **opts.frf_options(estimator))
    kernel = noise = None
    if h.estimator == "sweep":
        h, kernel, noise = _record_response(recording, h)
    sampling = _with_kernel(sampling, h)
    info.update(input=h.settings["input"], rack_torque=RACK_TORQUE in recording.names,
                frf=dict(h.settings))
    band_hz = None if h.settings["band_hz"] is None else tuple(h.settings["band_hz"])
    h = _in_band(h, band_hz, source)
    if kernel is not None:
        kernel = kernel.mask(np.rint(h.freq_hz * h.settings["nperseg"] / fs).astype(int))
    return _open_loop_data(h, band_hz, source, sampling, info, noise, kernel)


@dataclass(frozen=True)
class _LoopController:
    """The controller of a closed-loop log as it ran: its law, sample time and form."""

    controller: Any
    dt: float
    method: str
    model: dict[str, Any]  # :func:`controller_model`'s check against the logged M_mot


def _loop_controller(recording: Recording, run: Recording, controller: Any) -> _LoopController:
    """The known controller of a closed-loop log (``controller``, else the log's spec),
    its discretization (the gains file's, else the log's, else Euler at the log's rate),
    checked against the M_mot logged in ``run`` (the log's contiguous part)."""
    meta, fs = recording.metadata, float(recording.fs)
    spec = controller if controller is not None else meta.controller_spec()
    if spec is None:
        raise FitError(
            f"{meta.source}: a closed-loop log without a known controller; the indirect route "
            "takes the controller out and needs it (pass --gains FILE, or log its spec)"
        )
    from sysid.controllers import from_spec
    from sysid.controllers.base import Controller

    disc = _file_meta(recording).get("controller_discretization")
    where = "log metadata" if disc else "default"
    if isinstance(spec, Mapping) and "discretization" in spec:  # stated with the gains
        spec = dict(spec)
        disc, where = spec.pop("discretization"), "gains file"
    ctrl = spec if isinstance(spec, Controller) else from_spec(spec)
    dt_c, how = 1.0 / fs, "euler"
    if disc:
        d = json.loads(disc) if isinstance(disc, str) else dict(disc)
        dt_c, how = float(d.get("dt", dt_c)), str(d.get("method", how))
    if ctrl.reference != REFERENCE:
        raise FitError(f"{meta.source}: closed-loop fit needs a position controller "
                       f"(reference theta_p_ref), got {ctrl.name} tracking {ctrl.reference}")
    _require(recording, [REFERENCE, *PLANT_OUTPUTS], "the closed-loop (indirect) fit")
    # the controller model checked against the logged M_mot (the Euler form that ran)
    logged = INPUT in run.names and abs(dt_c * fs - 1.0) < 1e-9
    model = controller_model(
        ctrl, np.column_stack([_signal(run, n) for n in (REFERENCE, *PLANT_OUTPUTS)])
        if logged else None, _signal(run, INPUT) if logged else None, dt_c, how, where)
    if model["method"] != how or model["matched"] is False:
        log.warning("%s: the controller model %s (dt %g s) reproduces the logged M_mot to "
                    "%s; the routes take %s", meta.source, how, dt_c, model["m_mot_residual"],
                    model["method"])
    return _LoopController(ctrl, dt_c, model["method"], model)


def _closed_loop_estimate(recording: Recording, system: str, i_mot: float, controller: Any,
                          sampling: Sampling, info: dict[str, Any], opts: _EstimateOptions
                          ) -> FitData:
    """:func:`estimate` of a closed-loop log: the responses from θp,ref, the known
    controller taken out (indirect route)."""
    source = recording.metadata.source
    run, segment = _contiguous(recording)
    loop = _loop_controller(recording, run, controller)
    estimator = opts.estimator
    if estimator is None:
        # the closed loop's responses carry no fitted transient: the local polynomial
        # estimate takes it out model-free, so a reference sweep may end at full amplitude
        estimator = "H1" if opts.points_per_decade else "lpm"
    kw = opts.frf_options(estimator)
    noise = None
    if estimator in LOCAL_ESTIMATORS:
        # the record's DFTs once: the estimate and the loop's noise estimates read them
        dft = _reference_dft(run)
        est = _lpm_frf(run, "reference", list(PLANT_OUTPUTS), opts.band, system, i_mot,
                       segment, estimator, dft)
        h, noise = est.frf, est.noise
    else:
        h = estimate_frf(recording, method="reference", outputs=PLANT_OUTPUTS, **kw)
    if h.estimator in LOCAL_ESTIMATORS and h.settings["band_hz"] is None:
        log.warning("%s: the local %s estimate resolves no line of this %.3g-s log "
                    "from its transient; the record's response is used, without one",
                    source, "rational" if h.estimator == "lrm" else "polynomial",
                    recording.duration_s)
        h = estimate_frf(recording, method="reference", outputs=PLANT_OUTPUTS,
                         **{**kw, "estimator": "sweep"})
        noise = None
    sampling = _with_kernel(sampling, h)
    band_hz = None if h.settings["band_hz"] is None else tuple(h.settings["band_hz"])
    info.update(input=REFERENCE, rack_torque=False, frf=dict(h.settings),
                controller=loop.controller.to_spec(),
                controller_discretization={"dt": loop.dt, "method": loop.method},
                controller_model=loop.model)
    names = {(o, REFERENCE): f"{o}/{REFERENCE}" for o in PLANT_OUTPUTS}
    closed = FitData.from_frf(
        _in_band(h, band_hz, source), names, common_grid=True, source=source,
        method="closed_loop", sampling=sampling, excited_band_hz=band_hz, info=info,
        controller=loop.controller)
    if noise is not None:
        closed = closed.replace(noise=_channel_noise(noise, closed, {
            o: names[(o, REFERENCE)] for o in PLANT_OUTPUTS}))
    nodes = _bin_ratios(recording, h, names) if h.estimator == "sweep" else None
    pair = controller_pair(loop.controller, dt=loop.dt, method=loop.method)
    data = indirect_fit_data(closed, pair, loop_channels=STEERING_LOOP_CHANNELS, nodes=nodes)
    if noise is not None and data.noise is not None and INPUT in run.names:
        plant = _loop_noise(run, h, noise, pair, dft)
        data = data.replace(noise=plant.at(data.channel_data[0].freq_hz,
                                           tuple(STEERING_LOOP_CHANNELS)))
    return data


def _reference_record(run: Recording, outs: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """θp,ref and the (differenced) outputs ``outs`` of a closed-loop run: the record of
    its local estimates."""
    integrating = np.array([s in INTEGRATING for s in outs])
    return _signal(run, REFERENCE), _differenced(
        np.column_stack([_signal(run, s) for s in outs]), integrating)


def _reference_dft(run: Recording) -> Any:
    """The DFTs of :func:`_reference_record` for the plant's outputs (a record of a
    length with a large prime factor takes 15 times a round one's DFT time)."""
    from frf.local import record_dft

    return record_dft(*_reference_record(run, PLANT_OUTPUTS), float(run.fs))


def _loop_noise(run: Recording, h: frf.FRF, noise: FrfNoise, pair: Any,
                dft: Any = None) -> FrfNoise:
    """The plant responses' noise model on the indirect route, line by line.

    In the loop the outputs' noise is V = (I + G C_y)⁻¹ n, n the sensors' (white); the
    plant estimate Ĝ = T̂/S, S = C_r − C_y T̂, errs by δĜ = (I + G C_y) δT̂ / S. The local
    polynomial estimate pools Σ_V over five windows (125 lines: 0.3–1.3 Hz at 0.8 Hz on a
    120-s log), across which the loop gain changes several-fold: V's covariance is
    nearly singular (θp's and ωp's noise 0.998 coherent below 2 Hz) with a null
    direction that turns over the span, so the pooled Σ_V is not small there, and the
    Jacobian (I + G C_y)/S, large exactly there, made Var(Ĝ23) 25–54 times its Monte
    Carlo value at 0.8–2 Hz (G33 3–8 times; 26 noise draws of one plant) and c_tb's
    standard error four times its scatter. So the sensors' noise n, which is stationary,
    is estimated from the plant's equation y = G u + n: the outputs less Ĝ·U (Ĝ from the
    reference on every line the windows touch, U the logged M_mot) regressed on the
    reference as usual (what Ĝ's own error adds is a smooth multiple of it) and pooled
    (``frf.lpm.noise_spectrum(known=)``). Regressing the outputs on M_mot instead takes
    the part of n that the feedback puts into M_mot out with it (Var(Ĝ23) 0.02 of the
    Monte Carlo's at 0.8 Hz). From it, Σ_V line by line (``FrfNoise.line_cov``):
    Σ_V(l) = K Σ_n Kᴴ with K = D (I + G C_y)⁻¹ D⁻¹ at line l (D: the difference taken of
    θp), and the mixing (I + G C_y) D⁻¹ / S at each point's own line. One Σ_V per
    window (the sensors' noise through the mixing at the centre) still gave 0.3–0.5 of
    the scatter below 2 Hz; line by line every band is within 0.85–1.26 (20 draws).
    Pintelon & Schoukens 2012, §7.2 (first-order propagation); the paper's indirect
    route G = T/(C_r − C_y T).
    """
    import scipy.fft

    from frf.lpm import DEFAULT_NOISE_ORDER, local_polynomial, noise_spectrum

    outs = list(h.output_names)
    fs, f = float(run.fs), np.asarray(h.freq_hz, dtype=float)
    n = int(h.settings["half_width"])
    df = fs / float(h.settings["n_fft"])
    integrating = np.array([s in INTEGRATING for s in outs])
    r, Yd = _reference_record(run, outs)
    band = tuple(h.settings["excited_band_hz"])
    centres = np.rint(f / df).astype(int)
    lines = np.arange(centres[0] - n, centres[-1] + n + 1)
    # T̂ of the differenced outputs on every line the noise windows touch
    wide = local_polynomial(r, Yd, fs, band=(band[0] - n * df, band[1] + n * df),
                            half_width=n, noise_order=None, dft=dft)
    Td = _nearest_finite(np.asarray(wide.frf.response)[:, 0, :])
    Td = Td[:, _nearest(wide.lines, lines)]
    C_r, C_y = pair(lines * df)
    T = Td * _integrator_gain(lines * df, fs, integrating)
    S = C_r - np.sum(np.broadcast_to(np.atleast_2d(C_y), T.shape) * T, axis=0)
    U = scipy.fft.rfft(_signal(run, INPUT))[lines]
    ns = noise_spectrum(r, Yd, fs, band=band, half_width=n,
                        # a local rational estimate has no noise regression of its own
                        noise_order=int(h.settings.get("noise_order") or DEFAULT_NOISE_ORDER),
                        noise_windows=int(h.settings["noise_windows"]),
                        known=Td / S[None, :] * U[None, :], dft=dft)
    if not np.array_equal(ns.lines, centres):
        raise FitError(f"{run.metadata.source}: the loop's noise estimate is not on the "
                       "closed-loop estimate's lines")
    k = len(outs)
    # the outputs' noise line by line: V_d = D M⁻¹ D⁻¹ n_d (M = I + G C_y, n_d = D n)
    d = _integrator_gain(lines * df, fs, integrating)  # D⁻¹ per line (k, lines)
    M = np.eye(k)[:, :, None] \
        + (T / S)[:, None, :] * np.broadcast_to(np.atleast_2d(C_y), T.shape)[None, :, :]
    K = np.linalg.solve(np.moveaxis(M, 2, 0) * d.T[:, None, :], np.eye(k)[None]) \
        * d.T[:, None, :]  # (lines, k, k): D M⁻¹ D⁻¹ = (M D⁻¹)⁻¹ D⁻¹
    sigma = np.moveaxis(ns.covariance[..., np.clip(np.arange(lines.size) - n, 0, f.size - 1)],
                        2, 0)
    line_cov = np.moveaxis(K @ sigma @ np.conj(K).transpose(0, 2, 1), 0, 2)
    mixing = np.moveaxis(M[..., n:lines.size - n] / S[None, None, n:lines.size - n], 2, 0) \
        * d.T[n:lines.size - n, None, :]  # (I + G C_y)/S · D⁻¹ at the estimate's lines
    return FrfNoise(tuple(outs), f, noise.first_line, noise.influence, mixing,
                    line_cov[..., n:lines.size - n], ns.dof, noise.estimator,
                    line_cov=line_cov, line_first=int(lines[0]))


def _nearest(grid: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each of ``at``, the index of the nearest of the increasing ``grid`` (the lower
    one of two as near): ``np.abs(at[:, None] - grid).argmin(axis=1)``, without the
    (len(at), len(grid)) table (0.1 s of a closed-loop estimate at 2,000 lines each).

    Examples
    --------
    >>> _nearest(np.array([0, 4, 10]), np.array([-3, 2, 3, 7, 12])).tolist()
    [0, 0, 1, 1, 2]
    """
    grid, at = np.asarray(grid), np.asarray(at)
    if grid.size <= 1:
        return np.zeros(at.shape, dtype=int)
    hi = np.clip(np.searchsorted(grid, at), 1, grid.size - 1)
    lo = hi - 1
    return np.where(np.abs(at - grid[lo]) <= np.abs(grid[hi] - at), lo, hi)


def _nearest_finite(X: np.ndarray) -> np.ndarray:
    """X (k, n) with each non-finite column replaced by the nearest finite one.

    Examples
    --------
    >>> _nearest_finite(np.array([[np.nan, 1.0, np.nan, np.nan, 4.0]])).tolist()
    [[1.0, 1.0, 1.0, 4.0, 4.0]]
    """
    ok = np.all(np.isfinite(X), axis=0)
    if ok.all() or not ok.any():
        return X
    idx = np.flatnonzero(ok)
    at = _nearest(idx, np.arange(X.shape[1]))
    return X[:, idx[at]]


def _lpm_fit_data(recording: Recording, i_mot: float, band: Any, sampling: Sampling,
                  info: dict[str, Any], estimator: str = "lpm") -> FitData:
    """Open-loop FitData from the local polynomial (or rational) estimate, with its noise
    model (:class:`LpmEstimate`)."""
    rec, segment = _contiguous(recording)
    est = _lpm_frf(rec, "direct", _outputs(rec, None), band, None, i_mot, segment, estimator)
    h = est.frf
    info.update(input=h.settings["input"], rack_torque=RACK_TORQUE in rec.names,
                frf=dict(h.settings))
    band_hz = None if h.settings["band_hz"] is None else tuple(h.settings["band_hz"])
    if band_hz is None:
        raise FitError(f"{recording.metadata.source}: no line of the excited band "
                       f"{h.settings['excited_band_hz']} Hz is resolved from the transient")
    return _open_loop_data(h, band_hz, recording.metadata.source, sampling, info, est.noise)


def _harmonic_fit_data(recording: Recording, kind: str, i_mot: float, band: Any,
                       sampling: Sampling, info: dict[str, Any]) -> FitData:
    """Open-loop FitData of a periodic (multisine) or stepped-sine log.

    Periodic: the average over whole periods after the transient ones, with the
    sample noise covariance over periods and the best linear approximation's
    distortion (``frf.estimate_periodic``); stepped: one harmonic estimate per step
    after its settling time (``frf.estimate_stepped``). Their lines are independent
    estimates; the band is that of the excited lines.
    """
    rec, segment = _contiguous(recording)
    fs = float(rec.fs)
    outs = _outputs(rec, None)
    rack = RACK_TORQUE in rec.names
    u, m_d = _net_input(rec, i_mot if rack else None)
    Y = np.column_stack([_signal(rec, s) for s in outs] + ([m_d] if rack else []))
    names = outs + ([_NET_RACK] if rack else [])
    estimator = frf.estimate_periodic if kind == "periodic" else frf.estimate_stepped
    h = estimator(u, Y, fs, input_name=INPUT, output_names=names)
    if rack:
        h = hold_correction(h[outs], h[_NET_RACK], fs)
    ok = np.isfinite(h.response).all(axis=(0, 1))
    if h.excited is not None:
        ok &= h.excited
    f = h.freq_hz[ok]
    if f.size < 2:
        raise FitError(f"{recording.metadata.source}: the {kind} excitation gives {f.size} "
                       "usable line(s); nothing to fit")
    band_hz = (float(f[0]), float(f[-1])) if band is None else tuple(sorted(map(float, band)))
    info.update(input=INPUT if not rack else "M_mot - M_d/i_mot", rack_torque=rack,
                frf={**dict(h.settings), "estimator": kind, "segment": segment,
                     "band_hz": list(band_hz)})
    h = dataclasses.replace(h, excited=ok)
    noise = None
    if h.output_covariance is not None:
        dof = np.full(h.n_freq, np.inf) if h.dof is None else np.asarray(h.dof)
        noise = FrfNoise.independent(outs, h.freq_hz, h.output_covariance, dof, kind)
    return _open_loop_data(h, band_hz, recording.metadata.source, sampling, info, noise)


def _open_loop_data(h: frf.FRF, band_hz: Any, source: str, sampling: Sampling,
                    info: dict[str, Any], noise: FrfNoise | None,
                    kernel: SweepKernel | None = None) -> FitData:
    """Open-loop FitData of ``h`` in ``band_hz`` (a kernel on that band's points), one grid
    for every channel, the estimator's noise model at its points."""
    data = FitData.from_frf(_in_band(h, band_hz, source), common_grid=True, kernel=kernel,
                            source=source, method="open_loop", sampling=sampling,
                            excited_band_hz=band_hz, info=info)
    return data if noise is None else data.replace(noise=_channel_noise(noise, data))


def _channel_noise(noise: FrfNoise, data: FitData, names: Mapping[str, str] | None = None
                   ) -> FrfNoise:
    """``noise`` (channels named by outputs) at the points of ``data`` (one common grid),
    its channels named as ``data``'s: G23, G33, G43 per M_mot, or ``names``."""
    chans = [names[o] if names else steering_channel(o, INPUT) for o in noise.channels]
    return noise.at(data.channel_data[0].freq_hz, chans)


def _bin_ratios(recording: Recording, h: frf.FRF, names: Mapping[tuple[str, str], str]
                ) -> NodeRatios:
    """The reference sweep estimate's ratios at its DFT bins (the record padded as in ``h``)."""
    rec, _ = _contiguous(recording)
    nps, pad = int(h.settings["nperseg"]), int(h.settings["padding"])
    outs = list(h.output_names)
    r = _padded(_signal(rec, REFERENCE), pad)
    Y = _padded(np.column_stack([_signal(rec, s) for s in outs]), pad)
    nodes = frf.spectral.sweep_ratios(r, Y, nps)
    return NodeRatios(np.asarray(h.freq_hz, dtype=float), nodes.index * float(rec.fs) / nodes.n_fft,
                      nodes.weight, {names[(o, REFERENCE)]: nodes.ratios[k]
                                     for k, o in enumerate(outs)})
