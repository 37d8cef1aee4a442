"""Fig. 2b–e: measured vs fitted model FRF (magnitude, phase, coherence) per channel."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sysid.plots._drawn import Drawn, resolve_axes
from sysid.plots.style import EXTRA_COLOURS, freq_axis, legend, mag_db, phase_deg, styles_for

__all__ = ["plot_fit"]

_LABELS = {
    "G23": r"$\theta_p/M_{mot}$",
    "G33": r"$\omega_p/M_{mot}$",
    "G43": r"$M_{tb}/M_{mot}$",
    "theta_p/theta_p_ref": r"$\theta_p/\theta_{p,ref}$",
    "M_tb/theta_p_ref": r"$M_{tb}/\theta_{p,ref}$",
    "omega_p/theta_p_ref": r"$\omega_p/\theta_{p,ref}$",
}


def plot_fit(result: Any, *, channels: Sequence[str] | None = None, n_model: int = 400,
             show_coherence: bool = True, title: str | None = None, ax=None, fig=None) -> Drawn:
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
        Figure title (default: system, method and cost).
    ax : array of Axes, optional
        (rows, n_channels) axes to draw into.

    Returns
    -------
    Drawn
        ``axes`` (2 or 3, n_channels); ``lines`` keyed ``"measured:<channel>"``
        and ``"model:<channel>"``.

    References
    ----------
    Section II-B, Fig. 2b–e (EPAS G33, G43; FFb G33, G43).
    """
    chans = tuple(channels or result.channels)
    rows = 3 if show_coherence else 2
    ratios = [2.0, 1.5, 1.0][:rows]
    fig, axes = resolve_axes(ax, (rows, len(chans)), fig=fig,
                             size=(4.2 * len(chans) + 0.8, 6.4 if rows == 3 else 5.2),
                             sharex="col", height_ratios=ratios)
    st = styles_for(["measured", "model"])
    lines: dict[str, list] = {}
    f0, f1 = result.band_hz
    f_model = np.logspace(np.log10(f0), np.log10(f1), int(n_model))
    for c, ch in enumerate(chans):
        a_mag, a_ph = axes[0, c], axes[1, c]
        art: list = []
        for k, d in enumerate(result.data):
            if ch not in d.channels:
                continue
            cd = d.get(ch)
            lab = st["measured"].label if len(result.data) == 1 else \
                f"measured: {Path(str(d.source)).name}"
            kw = st["measured"].kwargs(label=lab if c == 0 else "_nolegend_")
            if len(result.data) > 1:  # one colour per log, apart from the controller colours
                kw["alpha"] = 0.8
                kw["color"] = EXTRA_COLOURS[k % len(EXTRA_COLOURS)]
            art += a_mag.plot(cd.freq_hz, mag_db(cd.response), **kw)
            kw = dict(kw, label="_nolegend_")
            art += a_ph.plot(cd.freq_hz, phase_deg(cd.response), **kw)
            if show_coherence and cd.coherence is not None:
                art += axes[2, c].plot(cd.freq_hz, cd.coherence, color=kw["color"],
                                       linewidth=1.0)
        lines[f"measured:{ch}"] = art
        h = result.response(ch, f_model)
        kw = st["model"].kwargs(label="model" if c == 0 else "_nolegend_")
        lm = a_mag.plot(f_model, mag_db(h), **kw)
        ph_meas = [phase_deg(d.get(ch).response) for d in result.data if ch in d.channels]
        ph = phase_deg(h)
        if ph_meas and np.isfinite(ph_meas[0]).any() and np.isfinite(ph).any():
            # put the model on the measured phase branch near the first point
            first = ph_meas[0][np.isfinite(ph_meas[0])][0]
            f_first = result.data[0].get(ch).freq_hz[0]
            ph = ph + 360.0 * np.round((first - np.interp(f_first, f_model, ph)) / 360.0)
        lp = a_ph.plot(f_model, ph, **dict(kw, label="_nolegend_"))
        lines[f"model:{ch}"] = lm + lp
        unit = _unit(ch)
        name = _LABELS.get(ch, ch)
        a_mag.set_title(f"{ch}: {name}  (NRMSE {result.nrmse.get(ch, float('nan')):.3f})",
                        fontsize="medium")
        a_mag.set_ylabel(f"magnitude [dB re 1 {unit}]" if unit else "magnitude [dB]")
        a_ph.set_ylabel("phase [deg]")
        if show_coherence:
            axes[2, c].set_ylabel("coherence [-]")
            axes[2, c].set_ylim(0.0, 1.05)
        for r in range(rows):
            freq_axis(axes[r, c], label=(r == rows - 1))
    legend(axes[0, 0], loc="lower left", fontsize="x-small")
    if title is None:
        title = f"{result.system or ''} {result.method} fit, cost {result.cost:.3g}".strip()
    if title:
        fig.suptitle(title, fontsize="medium")
    return Drawn(fig, axes, lines)


def _unit(channel: str) -> str:
    from sysid.errors import ParameterError
    from sysid.system.model import channel_units

    try:
        return channel_units(channel).replace("N*m", "N·m")
    except ParameterError:
        return ""
