"""Fig. 2b–e: measured vs fitted model FRF (magnitude, phase, coherence) per channel.

With ``level`` (default 95 %) two bands are shaded: the model's confidence band
from the parameter covariance (:meth:`sysid.FitResult.response_band`, linearized),
and, lighter, the measured FRF's random-error bounds (Bendat & Piersol, from the
variance the estimate carries: :attr:`frf.FRF.magnitude_rel_error`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import frf
from sysid.plots._drawn import Drawn, resolve_axes
from sysid.plots.style import freq_axis, mag_db, phase_deg, place_legend, styles_for

__all__ = ["channel_unit", "magnitude_label", "plot_fit"]

#: Colours of the measured FRFs when several logs are drawn: dark, and none near the
#: model's red, so every log's dots stay visible on the model line.
_LOG_COLOURS = ("#000000", "#1f77b4", "#2ca02c", "#9467bd", "#17becf", "#7f7f7f", "#8c564b")
#: The model is a thin line on top of the measured dots (which stick out on both sides
#: of it), both above the shaded bands.
_MEASURED_ZORDER = 2.2
_MODEL_ZORDER = 3.0

_LABELS = {
    "G23": r"$\theta_p/M_{mot}$",
    "G33": r"$\omega_p/M_{mot}$",
    "G43": r"$M_{tb}/M_{mot}$",
    "theta_p/theta_p_ref": r"$\theta_p/\theta_{p,ref}$",
    "M_tb/theta_p_ref": r"$M_{tb}/\theta_{p,ref}$",
    "omega_p/theta_p_ref": r"$\omega_p/\theta_{p,ref}$",
}


def plot_fit(result: Any, *, channels: Sequence[str] | None = None, n_model: int = 400,
             show_coherence: bool = True, title: str | None = None, level: float | None = 0.95,
             ax=None, fig=None) -> Drawn:
    """Measured FRFs and the fitted model, one column per channel (paper Fig. 2b–e).

    Parameters
    ----------
    result : sysid.FitResult
        The fit; its ``data`` (the measured FRFs on the fit grid, every log) and
        ``response()`` (the model at the fitted values, sampling effects included)
        are drawn — nothing is refitted.
    channels : sequence of str, optional
        Default: the fitted channels.
    n_model : int
        Points of the model curve (log-spaced across the fit band).
    show_coherence : bool
        Third row with the measured coherence (where the data carry it).
    title : str, optional
        Figure title (default: system, method and cost; "NOT A RESULT" in front when
        the fit failed its checks).
    level : float or None
        Confidence level of the shaded bands: the model's, from the parameter
        covariance (:meth:`~sysid.identification.result.FitResult.response_band`),
        and the measured FRF's random-error bounds |H|·(1 ± z ε), phase ± z ε
        (ε the normalized random error, where the data carry their variance; z the
        normal quantile of ``level``). None: no bands.
    ax : array of Axes, optional
        (rows, n_channels) axes to draw into.

    Returns
    -------
    Drawn
        ``axes`` (2 or 3, n_channels); ``lines`` keyed ``"measured:<channel>"``
        and ``"model:<channel>"``; with ``level`` also ``"model_band:<channel>"``
        (magnitude and phase band, where finite) and ``"measured_band:<channel>"``.

    References
    ----------
    Section II-B, Fig. 2b–e (EPAS G33, G43; FFb G33, G43).
    """
    chans = tuple(channels or result.channels)
    rows = 3 if show_coherence else 2
    fig, axes = resolve_axes(ax, (rows, len(chans)), fig=fig,
                             size=(4.2 * len(chans) + 0.8, 6.4 if rows == 3 else 5.2),
                             sharex="col", height_ratios=[2.0, 1.5, 1.0][:rows])
    st = styles_for(["measured", "model"])
    f0, f1 = result.band_hz
    f_model = np.logspace(np.log10(f0), np.log10(f1), int(n_model))
    z = None
    if level is not None:
        from scipy.special import ndtri  # scipy.stats' norm.ppf, without its import

        z = float(ndtri(0.5 + float(level) / 2.0))
    lines: dict[str, list] = {}
    entries: list[tuple[tuple, str]] = []  # legend: each curve with its band, one entry
    for c, ch in enumerate(chans):
        col, legend = axes[:, c], entries if c == 0 else None
        art, measured_band = _draw_measured(col, result, ch, st["measured"], z, legend)
        lines[f"measured:{ch}"] = art
        lines.update(_draw_model(col, result, ch, f_model, st["model"], level, legend))
        if level is not None:
            lines[f"measured_band:{ch}"] = measured_band
        _label_column(col, ch, result.nrmse.get(ch, float("nan")))
    # where it covers no data, decided on the final layout: a fixed corner of the first
    # axes covered G23's antiresonance of the FFb and its 5-12 Hz of the EPAS
    order = [axes[0, :], axes[rows - 1, :], axes[1, :]] if rows == 3 else [axes[0, :],
                                                                            axes[1, :]]
    place_legend(fig, [h for h, _ in entries], [t for _, t in entries],
                 [a for row in order for a in row], fontsize="x-small")
    if title is None:
        title = f"{result.system or ''} {result.method} fit, cost {result.cost:.3g}".strip()
        if not getattr(result, "ok", True):
            title = f"NOT A RESULT (failed its checks) — {title}"
    if title:
        fig.suptitle(title, fontsize="medium")
    return Drawn(fig, axes, lines)


def _draw_measured(col, result, ch: str, style, z: float | None, legend: list | None
                   ) -> tuple[list, list]:
    """Every log's measured ``ch`` into one column of axes (magnitude, phase, coherence).

    With ``z`` (the normal quantile of the level) each log's random-error band too; with
    ``legend`` (the first column) the legend entries are appended to it. Returns the
    curves and the bands drawn.
    """
    several = len(result.data) > 1
    art: list = []
    bands: list = []
    for k, d in enumerate(result.data):
        if ch not in d.channels:
            continue
        cd = d.get(ch)
        lab = f"measured: {Path(str(d.source)).stem}" if several else style.label
        kw = style.kwargs(label=lab if legend is not None else "_nolegend_",
                          zorder=_MEASURED_ZORDER, markersize=3.0)
        if several:  # one colour per log, none near the model's red
            kw["color"] = _LOG_COLOURS[k % len(_LOG_COLOURS)]
        (line,) = col[0].plot(cd.freq_hz, mag_db(cd.response), **kw)
        art.append(line)
        kw = dict(kw, label="_nolegend_")
        art += col[1].plot(cd.freq_hz, phase_deg(cd.response), **kw)
        band_k: list = []
        if z is not None:
            band_k = _measured_band(col[0], col[1], cd, z, kw["color"],
                                    label=f"measured ±{z:.2f}σ" if legend is not None and k == 0
                                    else "_nolegend_")
            bands += band_k
        if legend is not None:
            legend.append(((line, *band_k[:1]), lab + (f" ±{z:.2f}σ" if band_k else "")))
        if len(col) > 2 and cd.coherence is not None:
            art += col[2].plot(cd.freq_hz, cd.coherence, color=kw["color"], linewidth=1.0)
    return art, bands


def _draw_model(col, result, ch: str, f_model: np.ndarray, style, level: float | None,
                legend: list | None) -> dict[str, list]:
    """The model's ``ch`` (and its confidence band at ``level``) into the column's magnitude
    and phase axes, the phase on the measured branch; the drawn artists keyed as
    :func:`plot_fit` returns them."""
    h = result.response(ch, f_model)
    kw = style.kwargs(label="model" if legend is not None else "_nolegend_",
                      zorder=_MODEL_ZORDER, linewidth=1.0)
    lm = col[0].plot(f_model, mag_db(h), **kw)
    ph = phase_deg(h)
    first_log = next((d for d in result.data if ch in d.channels), None)
    ph_meas = None if first_log is None else phase_deg(first_log.get(ch).response)
    if ph_meas is not None and np.isfinite(ph_meas).any() and np.isfinite(ph).any():
        # put the model on the measured phase branch near the first point
        first = ph_meas[np.isfinite(ph_meas)][0]
        f_first = result.data[0].get(ch).freq_hz[0]
        ph = ph + 360.0 * np.round((first - np.interp(f_first, f_model, ph)) / 360.0)
    lp = col[1].plot(f_model, ph, **dict(kw, label="_nolegend_"))
    out = {f"model:{ch}": lm + lp}
    band: list = []
    if level is not None:
        band = out[f"model_band:{ch}"] = _model_band(
            col[0], col[1], result.response_band(ch, f_model, level=level), ph, kw["color"],
            label=f"model {100 * level:g} % band" if legend is not None else "_nolegend_")
    if legend is not None:
        legend.append(((*lm, *band[:1]), "model" + (f", {100 * level:g} % band" if band else "")))
    return out


def _label_column(col, ch: str, nrmse: float) -> None:
    """Title (channel and NRMSE), axis labels with units, log frequency axes."""
    name = _LABELS.get(ch, ch)
    head = f"{ch}: {name}" if ch.startswith("G") else name
    col[0].set_title(f"{head}  (NRMSE {nrmse:.2g})", fontsize="medium")
    col[0].set_ylabel(magnitude_label(ch))
    col[1].set_ylabel("phase [deg]")
    if len(col) > 2:
        col[2].set_ylabel("coherence [-]")
        col[2].set_ylim(0.0, 1.05)
    for r, a in enumerate(col):
        freq_axis(a, label=(r == len(col) - 1))


def _model_band(a_mag, a_ph, band, phase_deg_drawn, color, *, label: str) -> list:
    """Shade the model's confidence band (magnitude in dB, phase on the drawn branch)."""
    ok = np.isfinite(band.mag_std_log) & np.isfinite(band.phase_std_rad)
    if not ok.any():
        return []
    kw = {"color": color, "alpha": 0.25, "linewidth": 0, "zorder": 1.5}
    half = np.degrees(band.z * band.phase_std_rad)
    return [a_mag.fill_between(band.freq_hz, mag_db(band.mag_lower), mag_db(band.mag_upper),
                               where=ok, label=label, **kw),
            a_ph.fill_between(band.freq_hz, phase_deg_drawn - half, phase_deg_drawn + half,
                              where=ok, label="_nolegend_", **kw)]


def _measured_band(a_mag, a_ph, cd, z: float, color, *, label: str) -> list:
    """Shade the measured FRF's random-error bounds (where its variance is known)."""
    if cd.variance is None:
        return []
    h = frf.FRF(cd.freq_hz, cd.response[None, None, :],
                response_variance=cd.variance[None, None, :])
    eps = np.asarray(h.magnitude_rel_error)[0, 0]
    ok = np.isfinite(eps) & (z * eps < 0.9)  # beyond that the first-order bound says nothing
    if not ok.any():
        return []
    mag = np.abs(cd.response)
    ph = phase_deg(cd.response)
    kw = {"color": color, "alpha": 0.15, "linewidth": 0, "zorder": 1.0}
    half = np.degrees(z * eps)
    return [a_mag.fill_between(cd.freq_hz, mag_db(mag * np.clip(1 - z * eps, 0.1, None)),
                               mag_db(mag * (1 + z * eps)), where=ok, label=label, **kw),
            a_ph.fill_between(cd.freq_hz, ph - half, ph + half, where=ok, label="_nolegend_",
                              **kw)]


#: Units of the signals in closed-loop channel names ("<output>/<reference>").
_SIGNAL_UNITS = {"theta_p_ref": "rad", "M_tb_ref": "N*m", "M_mot": "N*m"}


def channel_unit(channel: str) -> str:
    """The FRF unit of a fit channel, as printed: ``"G23"`` -> ``"rad/(N·m)"``.

    Plant channels ``G<i><j>`` (eq. 1) and closed-loop channels ``"<output>/<input>"``
    of the direct route (e.g. ``"theta_p/theta_p_ref"`` -> ``"rad/rad"``,
    ``"M_tb/theta_p_ref"`` -> ``"N·m/rad"``). "" when a signal's unit is unknown.

    >>> channel_unit("G33"), channel_unit("M_tb/theta_p_ref")
    ('(rad/s)/(N·m)', 'N·m/rad')
    """
    from sysid.errors import ParameterError
    from sysid.system.model import INPUT_UNITS, INPUTS, OUTPUT_UNITS, OUTPUTS, parse_channel

    units = {**OUTPUT_UNITS, **INPUT_UNITS, **_SIGNAL_UNITS}
    try:
        i, j = parse_channel(channel)
        out, inp = units[OUTPUTS[i]], units[INPUTS[j]]
    except ParameterError:
        out_name, sep, in_name = channel.partition("/")
        if not sep or out_name not in units or in_name not in units:
            return ""
        out, inp = units[out_name], units[in_name]
    num = f"({out})" if "/" in out else out
    den = f"({inp})" if ("/" in inp or "*" in inp) else inp
    return f"{num}/{den}".replace("*", "·")


def magnitude_label(channel: str) -> str:
    """The magnitude-axis label of a channel with its unit: ``"|G23| [dB re 1 rad/(N·m)]"``."""
    unit = channel_unit(channel)
    if channel.startswith("G"):
        name = f"|{channel}|"
    elif channel in _LABELS:
        name = "$|" + _LABELS[channel].strip("$") + "|$"
    else:
        name = f"|{channel}|"
    return f"{name} [dB re 1 {unit}]" if unit else f"{name} [dB]"
