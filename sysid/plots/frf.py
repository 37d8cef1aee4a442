"""Measured FRFs of a log: magnitude, phase and coherence per channel (``sysid frf --plot``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sysid.plots._drawn import Drawn
from sysid.plots.style import CONTROLLER_STYLES, bode_axes, format_bode, mag_db, phase_deg


def _unit_text(unit: str) -> str:
    return unit.replace("N*m", "N·m").replace("*", "·")


def plot_frf(h: Any, *, fig=None, title: str | None = None) -> Drawn:
    """Bode plot of every output/input channel of a :class:`frf.FRF`, with coherence.

    One column per channel (output over input); rows: magnitude [dB of the FRF's
    unit], phase [deg] and, when the FRF carries one, coherence [-]. The random
    error bound (±2σ of the magnitude, Bendat & Piersol) is shaded where known.

    Parameters
    ----------
    h : frf.FRF
        The estimate to draw (never recomputed).
    fig : matplotlib.figure.Figure, optional
        Empty figure to draw into.
    title : str, optional
        Figure title; None: the estimator and the number of averages.

    Returns
    -------
    Drawn
        ``lines`` keyed ``"<output>/<input>"``.
    """
    n_out, n_in = h.n_out, h.n_in
    pairs = [(i, j) for j in range(n_in) for i in range(n_out)]
    with_coh = h.coherence is not None
    fig, axes = bode_axes(fig, n_cols=len(pairs), with_coherence=with_coh,
                          size=(3.6 * len(pairs) + 0.8, 7.0 if with_coh else 5.4))
    style = CONTROLLER_STYLES["measured"]
    f = np.asarray(h.freq_hz)
    lines: dict[str, list] = {}
    rel = getattr(h, "magnitude_rel_error", None)
    for col, (i, j) in enumerate(pairs):
        out, inp = h.output_names[i], h.input_names[j]
        key = f"{out}/{inp}"
        resp = np.asarray(h.response)[i, j]
        ax_m, ax_p = axes[0, col], axes[1, col]
        kw = style.kwargs(label="measured", linestyle="-", marker=None, linewidth=1.0)
        drawn = [ax_m.plot(f, mag_db(resp), **kw)[0], ax_p.plot(f, phase_deg(resp), **kw)[0]]
        if rel is not None:
            err = np.asarray(rel)[i, j]
            ok = np.isfinite(err) & (2 * err < 0.9)  # beyond that the bound says nothing
            if ok.any():
                lo = mag_db(np.abs(resp) * np.clip(1 - 2 * err, 0.1, None))
                hi = mag_db(np.abs(resp) * (1 + 2 * err))
                ax_m.fill_between(f, lo, hi, where=ok, color="0.7", alpha=0.5, lw=0,
                                  label="±2σ random error")
        unit = _unit_text(h.units.get(out, "")), _unit_text(h.units.get(inp, ""))
        frf_unit = f"{unit[0]}/{unit[1]}" if all(unit) else "-"
        format_bode(ax_m, ax_p, mag_label=f"|{out}/{inp}| [dB re 1 {frf_unit}]")
        ax_m.set_title(f"{out} / {inp}")
        if with_coh:
            ax_c = axes[2, col]
            drawn.append(ax_c.plot(f, np.asarray(h.coherence)[i, j], color="0.2", lw=1.0,
                                   label="coherence")[0])
            ax_c.set_ylim(0.0, 1.05)
            ax_c.set_ylabel("coherence [-]")
            format_bode(ax_c, None, mag_label="coherence [-]")
            ax_p.set_xlabel("")
        lines[key] = drawn
        ax_m.legend(loc="best", fontsize="small")
    fig.suptitle(title if title is not None else
                 f"{h.estimator} estimate, {h.n_averages} average(s)")
    return Drawn(fig, axes, lines)
