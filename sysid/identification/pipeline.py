"""From logs to fits: estimate the FRFs of a :class:`~sysid.recording.Recording` and fit them.

Open loop (EPAS): FRFs from the net pinion input to θp, ωp, M_tb. With a
logged rack torque M_d the input is M_mot − M_d/i_mot (i_mot·M_mot − M_d at the
pinion, the paper's single input channel), so G23/G33/G43 stay per unit motor
torque. Closed loop (FFb): FRFs from θp,ref, then the known controller is
taken out (indirect route, :mod:`sysid.identification.routes`), and the closed-loop
responses are also fitted directly.

FRFs: Welch H1 (``frf.estimate``) with Hann segments of a third of the
record, 50 % overlap (seven segments), the record extended by half a segment
of its end values on both sides (a sweep passes its highest frequencies in
its last seconds, which would otherwise sit under the vanishing window edge of
a single segment), on the linear DFT grid (merging onto a coarse log grid
smears the torsion resonance and biases k_tb), fitted across the sweep band
found from the recorded excitation (``frf.excitation.sweep_band``) without its
first octave and last 5 %, where the taper and the start transients bias H1.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.errors import FitError, MissingSignalError
from sysid.identification.data import ChannelData, FitData
from sysid.identification.fitter import DEFAULT_CHANNELS, fit
from sysid.identification.greybox import Sampling, SteeringGreyBox
from sysid.identification.result import FitResult
from sysid.identification.routes import (
    STEERING_INPUT_CHANNEL,
    STEERING_LOOP_CHANNELS,
    ClosedLoopGreyBox,
    controller_pair,
    indirect_fit_data,
)

__all__ = ["LogFRFs", "estimate_fit_data", "fit_logs"]

log = logging.getLogger(__name__)

#: Default Welch segment: a third of the record. Shorter segments bias H1 on a sweep
#: (each passes through the response's transients); n/3 keeps that bias at a few
#: tenths of a percent on the inertias of the simulated sweeps.
_SEGMENT_DIVISOR = 3.0

PLANT_OUTPUTS = ("theta_p", "omega_p", "M_tb")
DIRECT_CHANNELS = ("theta_p/theta_p_ref", "M_tb/theta_p_ref")


@dataclass(frozen=True, eq=False)
class LogFRFs:
    """The FRFs of one log, ready to fit.

    Attributes
    ----------
    plant : FitData
        G23, G33, G43 (open loop, or indirect from a closed loop).
    closed : FitData or None
        Closed-loop responses y/θp,ref (closed loop only).
    system : str
    i_mot : float
    controller : Controller or None
    pair : callable or None
        (C_r, C_y) of the controller as executed (discrete).
    """

    plant: FitData
    closed: FitData | None
    system: str
    i_mot: float
    controller: Any = None
    pair: Callable | None = None


def _signal(rec, name: str) -> np.ndarray:
    return np.asarray(rec.signals[name].to_numpy(), dtype=float)


def _require(rec, names: Sequence[str], what: str) -> None:
    have = set(rec.signals.columns)
    missing = [n for n in names if n not in have]
    if missing:
        raise MissingSignalError(
            f"{rec.metadata.source}: {what} needs signals {list(names)}; missing {missing} "
            f"(the log has {sorted(have)}); map them with --signals"
        )


def _file_meta(rec) -> dict:
    return dict(getattr(rec.metadata, "file_metadata", {}) or {})


def _delay_s(rec, fs: float, delay_s: float | None) -> float:
    if delay_s is not None:
        return float(delay_s)
    meta = _file_meta(rec)
    for key in ("transport_delay_s", "delay_s"):
        if key in meta:
            return float(meta[key])
    if "delay_samples" in meta:
        return float(meta["delay_samples"]) / fs
    return 0.0


def _band(u: np.ndarray, fs: float) -> tuple[float, float] | None:
    try:
        from frf.excitation import sweep_band

        b = sweep_band(u, fs)
    except Exception as exc:  # noqa: BLE001 - any failure means "band unknown"
        log.info("excitation band not detected (%s); using the whole grid", exc)
        return None
    return float(b.f_lo_hz), float(b.f_hi_hz)


def _usable(band, fs: float, nperseg: int) -> tuple[float, float] | None:
    """The sweep band without its first octave and last 5 % (taper, start transients)."""
    if band is None:
        return None
    return max(2.0 * band[0], 4.0 * fs / nperseg), 0.95 * band[1]


def _nperseg(n: int, nperseg: int | None) -> int:
    return min(int(nperseg), n) if nperseg is not None else max(64, int(n // _SEGMENT_DIVISOR))


@dataclass(frozen=True)
class _Spectral:
    freq_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None
    response_variance: np.ndarray | None
    output_names: tuple[str, ...]
    settings: dict


def _levels(n: int, fs: float, band, nperseg: int | None) -> list[tuple[int, float, float]]:
    """Welch segment length and the range it serves (one level; see the module notes)."""
    lo, hi = (fs / n, fs / 2) if band is None else band
    nps = min(int(nperseg), n) if nperseg is not None else max(64, int(n // _SEGMENT_DIVISOR))
    return [(nps, lo, hi)]


def _estimate(u, Y, fs, names, band, nperseg, points_per_decade):
    import frf

    parts = []
    levels = _levels(u.size, fs, band, nperseg)
    for nps, f_lo, f_hi in levels:
        kw: dict[str, Any] = {}
        if points_per_decade:
            kw = {"points_per_decade": float(points_per_decade),
                  "f_min_hz": max(f_lo, fs / nps) * 0.999, "f_max_hz": f_hi * 1.001}
        # half a segment of the end values before and after the record: the sweep's
        # ends then sit mid-window instead of under the vanishing window edges
        pad = nps // 2
        uu = np.concatenate([np.full(pad, u[0]), u, np.full(pad, u[-1])])
        YY = np.concatenate([np.repeat(Y[:1], pad, axis=0), Y, np.repeat(Y[-1:], pad, axis=0)])
        H = frf.estimate(uu, YY, fs, nperseg=nps, output_names=list(names), **kw)
        f = np.asarray(H.freq_hz)
        last = (nps, f_lo, f_hi) == levels[-1]
        sel = (f >= f_lo) & ((f <= f_hi) if last else (f < f_hi))
        if band is None and len(levels) == 1:
            sel = f > 0
        parts.append((H, sel))
    H0 = parts[0][0]

    def cat(attr):
        arrs = [getattr(H, attr) for H, _ in parts]
        if any(a is None for a in arrs):
            return None
        return np.concatenate([np.asarray(a)[..., sel] for a, (_, sel) in zip(arrs, parts,
                                                                                 strict=True)],
                              axis=-1)

    settings = dict(H0.settings)
    settings["levels"] = [{"nperseg": nps, "f_min_hz": a, "f_max_hz": b} for nps, a, b in levels]
    return _Spectral(cat("freq_hz"), cat("response"), cat("coherence"),
                     cat("response_variance"), tuple(H0.output_names), settings)


def _hold_correction(H: _Spectral, sampling: Sampling) -> _Spectral:
    """Account for the rack torque acting continuously while M_mot is held.

    With u = M_mot − M_d/i_mot and θ = G (Z·M_mot − M_d/i_mot) (Z the ZOH factor,
    M_d not held), the measured θ/u is G·(Z (1 + H_d) − H_d) with H_d = (M_d/i_mot)/u,
    so G·Z — what the model with ZOH gives — is θ/u · Z / (Z + (Z − 1) H_d). Without
    it the sampled rack stiffness looks like extra pinion damping c_p·T/2.
    """
    names = list(H.output_names)
    k = names.index("_M_d_net")
    keep = [i for i in range(len(names)) if i != k]
    Z = Sampling(sampling.dt, zoh=True).factor(H.freq_hz)
    kappa = Z / (Z + (Z - 1.0) * H.response[k, 0])
    R = H.response[keep] * kappa[None, None, :]
    var = None if H.response_variance is None else \
        H.response_variance[keep] * np.abs(kappa)[None, None, :] ** 2
    coh = None if H.coherence is None else H.coherence[keep]
    return _Spectral(H.freq_hz, R, coh, var, tuple(names[i] for i in keep), H.settings)


def _channels_from(H, ref: str | None, rename: dict[str, str]) -> tuple[ChannelData, ...]:
    f = np.asarray(H.freq_hz)
    R = np.asarray(H.response)
    var = getattr(H, "response_variance", None)
    keep = (f > 0) & np.all(np.isfinite(R[:, 0]), axis=0)
    if var is not None:
        keep &= np.all(np.isfinite(np.asarray(var)[:, 0]), axis=0)
    out = []
    for i, name in enumerate(H.output_names):
        coh = None if H.coherence is None else np.asarray(H.coherence)[i, 0]
        v = None if var is None else np.asarray(var)[i, 0]
        out.append(ChannelData(rename.get(name, name), f, R[i, 0], coh, v).mask(keep))
    return tuple(out)


def estimate_fit_data(
    recording: Any,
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
) -> LogFRFs:
    """Estimate the FRFs of one log for the steering fit.

    Parameters
    ----------
    recording : Recording
        From :func:`sysid.io.load`.
    system : {"epas", "ffb"}, optional
        Default: the log's metadata.
    i_mot : float, optional
        Known gear ratio; default the metadata's, else the Table I value.
    controller : Controller or spec dict, optional
        The controller in the loop (closed loop); default the metadata's spec.
    closed_loop : bool, optional
        Default: the metadata's experiment, else whether θp,ref was logged.
    nperseg, points_per_decade : Welch segment length (default n/3, seven
        averages with the padding) and the log-grid density (None: the linear grid).
    band : (f0, f1), optional
        Default: detected from the recorded excitation.
    zoh, delay_s :
        Sampling effects added to the model for this log (ZOH on by default; the
        delay from the metadata, else 0).

    Raises
    ------
    MissingSignalError
        The log lacks the signals the route needs.
    FitError
        A closed-loop log without a known controller; system unknown.
    """
    from sysid.system.presets import parameters_for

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
            "theta_p_ref" in recording.signals.columns
    info = {"system": system, "i_mot": i_mot, "fs_hz": fs, "source": meta.source}

    if not closed_loop:
        _require(recording, ["M_mot"], "the open-loop fit")
        outs = [n for n in PLANT_OUTPUTS if n in recording.signals.columns]
        if not outs:
            _require(recording, PLANT_OUTPUTS, "the open-loop fit")
        u = _signal(recording, "M_mot")
        has_md = "M_d" in recording.signals.columns
        cols = [_signal(recording, n) for n in outs]
        names = list(outs)
        if has_md:
            m_d = _signal(recording, "M_d") / i_mot
            u = u - m_d
            cols.append(m_d)
            names.append("_M_d_net")
            info["input"] = "M_mot - M_d/i_mot (net pinion input / i_mot)"
        else:
            info["input"] = "M_mot"
        nps = _nperseg(u.size, nperseg)
        b = band or _usable(_band(_signal(recording, "M_mot"), fs), fs, nps)
        H = _estimate(u, np.column_stack(cols), fs, names, b, nperseg, points_per_decade)
        if has_md:
            H = _hold_correction(H, sampling)
            info["hold_correction"] = (
                "M_mot is held (ZOH) but M_d acts continuously: the net-input FRFs are "
                "multiplied by Z / (Z + (Z - 1) H_d), H_d = (M_d/i_mot)/u, Z the ZOH factor")
        rename = {"theta_p": "G23", "omega_p": "G33", "M_tb": "G43"}
        info["frf"] = dict(H.settings)
        plant = FitData(_channels_from(H, None, rename), meta.source, "open_loop", sampling, b,
                        info)
        return LogFRFs(plant, None, system, i_mot)

    # closed loop
    spec_ctrl = controller if controller is not None else meta.controller_spec()
    if spec_ctrl is None:
        raise FitError(
            f"{meta.source}: a closed-loop log without a known controller; the indirect route "
            "takes the controller out and needs it (pass --gains FILE, or log its spec)"
        )
    from sysid.controllers import from_spec
    from sysid.controllers.base import Controller

    ctrl = spec_ctrl if isinstance(spec_ctrl, Controller) else from_spec(spec_ctrl)
    disc = _file_meta(recording).get("controller_discretization")
    dt_c, method = 1.0 / fs, "euler"
    if disc:
        d = json.loads(disc) if isinstance(disc, str) else dict(disc)
        dt_c, method = float(d.get("dt", dt_c)), str(d.get("method", method))
    pair = controller_pair(ctrl, dt=dt_c, method=method)
    ref = ctrl.reference
    if ref != "theta_p_ref":
        raise FitError(f"{meta.source}: closed-loop fit needs a position controller "
                       f"(reference theta_p_ref), got {ctrl.name} tracking {ref}")
    _require(recording, ["theta_p_ref", *PLANT_OUTPUTS], "the closed-loop (indirect) fit")
    r = _signal(recording, "theta_p_ref")
    outs = list(PLANT_OUTPUTS)
    nps = _nperseg(r.size, nperseg)
    b = band or _usable(_band(r, fs), fs, nps)
    Y = np.column_stack([_signal(recording, n) for n in outs])
    H = _estimate(r, Y, fs, outs, b, nperseg, points_per_decade)
    rename = {n: f"{n}/theta_p_ref" for n in outs}
    info.update({"frf": dict(H.settings), "controller": ctrl.to_spec(),
                 "controller_discretization": {"dt": dt_c, "method": method}})
    closed = FitData(_channels_from(H, "theta_p_ref", rename), meta.source, "closed_loop",
                     sampling, b, info)
    plant = indirect_fit_data(closed, pair, loop_channels=STEERING_LOOP_CHANNELS)
    return LogFRFs(plant, closed, system, i_mot, ctrl, pair)


def _steering_model(system: str, i_mot: float, fit_c_p: bool) -> SteeringGreyBox:
    from sysid.system.presets import parameters_for

    return SteeringGreyBox.create(parameters_for(system).replace(i_mot=i_mot), fit_c_p=fit_c_p)


def fit_logs(
    logs: Sequence[LogFRFs],
    *,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    band: tuple[float, float] | None = None,
    weighting: str | None = None,
    direct: bool = True,
    fit_c_p: bool | None = None,
    **fit_kwargs: Any,
) -> FitResult:
    """One fit over several logs of one system (costs combined, see :func:`sysid.fit.fit`).

    ``fit_c_p`` None (default): the rack stiffness c_p is fitted when open-loop
    logs carry no rack torque M_d (otherwise the net input already holds it).
    Closed-loop logs are fitted through the indirect route; with ``direct``
    the closed-loop responses θp/θp,ref and M_tb/θp,ref are also fitted with
    model + known controller (started at the indirect optimum) and reported in
    ``result.direct``.
    """
    if not logs:
        raise FitError("fit_logs: no logs")
    systems = {lg.system for lg in logs}
    if len(systems) != 1:
        raise FitError(f"fit_logs: the logs are of different systems {sorted(systems)}; "
                       "fit them separately (--per-file)")
    i_mots = {lg.i_mot for lg in logs}
    if len(i_mots) != 1:
        raise FitError(f"fit_logs: the logs disagree on i_mot {sorted(i_mots)}")
    system, i_mot = systems.pop(), i_mots.pop()
    no_rack_torque = all(lg.closed is None for lg in logs) and not any(
        "M_d" in str(lg.plant.info.get("input", "")) for lg in logs)
    if fit_c_p is None:
        fit_c_p = no_rack_torque and system == "epas"
    fit_c_p = bool(fit_c_p) and no_rack_torque
    model = _steering_model(system, i_mot, fit_c_p)
    kinds = {lg.closed is None for lg in logs}
    if len(kinds) != 1:
        raise FitError("fit_logs: mixing open- and closed-loop logs; fit them separately")
    method = "open_loop" if logs[0].closed is None else "indirect"
    result = fit([lg.plant for lg in logs], model=model, channels=channels, band=band,
                 weighting=weighting, system=system, method=method, **fit_kwargs)
    if method == "indirect" and direct:
        specs = {lg.controller.to_spec().__repr__() for lg in logs}
        if len(specs) == 1:
            start = model.with_specs(**{n: {"initial": result.values[n]} for n in result.free})
            cl = ClosedLoopGreyBox(plant=start, pair=logs[0].pair,
                                   names_out=(*STEERING_LOOP_CHANNELS.values(),
                                              STEERING_INPUT_CHANNEL))
            try:
                d = fit([lg.closed for lg in logs], model=cl, channels=DIRECT_CHANNELS, band=band,
                        weighting=weighting, system=system, method="closed_loop_direct",
                        n_random=0, **fit_kwargs)
            except FitError as exc:
                log.warning("direct closed-loop fit failed: %s", exc)
            else:
                result = dataclasses.replace(result, extra={**result.extra, "direct": d})
    return result


def spread(results: Sequence[FitResult]) -> dict[str, Any]:
    """Spread of per-file fits: mean, std and relative std of every free parameter."""
    if not results:
        return {}
    out = {}
    for name in results[0].values:
        vals = np.array([r.values[name] for r in results], dtype=float)
        mean = float(vals.mean())
        std = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out[name] = {"mean": mean, "std": std,
                     "rel_std": std / abs(mean) if mean else math.nan,
                     "min": float(vals.min()), "max": float(vals.max())}
    return out
