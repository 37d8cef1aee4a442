"""Measured FRFs of a log: magnitude, phase and coherence per channel (``sysid frf --plot``)."""

from __future__ import annotations

import textwrap
from typing import Any

import numpy as np

from sysid.plots._drawn import Drawn
from sysid.plots.style import (
    CONTROLLER_STYLES,
    bode_axes,
    format_bode,
    mag_db,
    phase_deg,
    place_legend,
)

#: How far beyond the excited band the figure reaches (factor on each edge).
MARGIN = 3.0
#: Colour of the excited band and of the estimate outside it.
BAND_COLOR = "#fdf0c2"
OUTSIDE_COLOR = "0.6"

#: Figure notes by estimation method: what the FRF is, and how it relates to the fit figure.
NOTES = {
    "joint_io": (
        "Closed-loop log, joint input-output estimate G = (y/θp,ref) / (M_mot/θp,ref): both "
        "responses measured, no controller model. The fit figure's G23 is the indirect "
        "estimate T / (C_r − C_y·T), made with the known controller's response in place of "
        "the measured M_mot/θp,ref, and the fitted model, over the fit band only. Both "
        "estimate the plant θp/M_mot inside the excited band (shaded), where they agree; "
        "outside it θp,ref excites nothing and the ratio is noise (grey, phase not unwrapped)."
    ),
    "direct": (
        "Open-loop log: M_mot → outputs, the FRFs `sysid fit` fits (its figure shows them "
        "over the fit band only, with the model). Outside the excited band (shaded) the "
        "motor torque excites nothing and the estimate is noise (grey, phase not unwrapped)."
    ),
    "reference": (
        "Closed-loop responses from θp,ref (T = y/θp,ref), not the plant: the fit figure's "
        "G23 is the plant θp/M_mot. Outside the excited band (shaded) the estimate is noise "
        "(grey, phase not unwrapped)."
    ),
}


def _unit_text(unit: str) -> str:
    return unit.replace("N*m", "N·m").replace("Nm", "N·m").replace("*", "·")


def excited_band(h: Any) -> tuple[float, float] | None:
    """(f_lo, f_hi) in Hz of the frequencies an FRF marks as excited, or None.

    From ``h.excited`` (a mask over ``freq_hz``), else ``h.settings["band_hz"]``.
    """
    f = np.asarray(h.freq_hz, dtype=float)
    mask = getattr(h, "excited", None)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        m = m.reshape(-1, m.shape[-1]).any(axis=0) if m.ndim > 1 else m
        if m.shape == f.shape and m.any():
            return float(f[m].min()), float(f[m].max())
    band = (getattr(h, "settings", None) or {}).get("band_hz")
    if band is not None and len(band) == 2 and 0 < band[0] < band[1]:
        return float(band[0]), float(band[1])
    return None


def _wrap_around(deg: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``deg`` moved by multiples of 360° into [ref − 180°, ref + 180°)."""
    return ref + (deg - ref + 180.0) % 360.0 - 180.0


def _phase(resp: np.ndarray, f: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Phase in degrees: unwrapped inside the band (median on (−270°, 90°]), outside it
    wrapped around the phase at the nearest band edge (noise is never unwrapped)."""
    wrapped = np.degrees(np.angle(resp))
    if not inside.any():
        return phase_deg(resp)
    out = wrapped.copy()
    ph = phase_deg(resp[inside])
    finite = ph[np.isfinite(ph)]
    if finite.size:
        ph = ph - 360.0 * np.ceil((np.median(finite) - 90.0) / 360.0)
    out[inside] = ph
    idx = np.flatnonzero(inside)
    lo, hi = idx[0], idx[-1]
    below, above = np.arange(f.size) < lo, np.arange(f.size) > hi
    out[below] = _wrap_around(wrapped[below], out[lo])
    out[above] = _wrap_around(wrapped[above], out[hi])
    return out


def plot_frf(h: Any, *, fig=None, title: str | None = None, note: str | None = None) -> Drawn:
    """Bode plot of every output/input channel of a :class:`frf.FRF`, with coherence.

    One column per channel (output over input); rows: magnitude [dB of the FRF's
    unit], phase [deg] and, when the FRF carries one, coherence [-]. Where the FRF
    marks an excited band, the figure spans that band and a factor :data:`MARGIN` either
    side, the band is shaded, the estimate outside it is drawn in grey and its phase is
    only wrapped (around the phase at the nearest band edge), not unwrapped. The random
    error bound (±2σ, Bendat & Piersol) is shaded around magnitude and phase where known;
    the legend gives its median size in the band (often thinner than the line).

    Parameters
    ----------
    h : frf.FRF
        The estimate to draw (never recomputed).
    fig : matplotlib.figure.Figure, optional
        Empty figure to draw into.
    title : str, optional
        Figure title; None: the estimator and the number of averages.
    note : str, optional
        Text under the title; None: what the estimate is (from its method, see
        :data:`NOTES`) and how it relates to the fit figure's FRFs.

    Returns
    -------
    Drawn
        ``lines`` keyed ``"<output>/<input>"``: magnitude and phase inside the band (all
        frequencies when there is no band) and coherence.
    """
    n_out, n_in = h.n_out, h.n_in
    pairs = [(i, j) for j in range(n_in) for i in range(n_out)]
    with_coh = h.coherence is not None
    fig, axes = bode_axes(fig, n_cols=len(pairs), with_coherence=with_coh,
                          size=(3.6 * len(pairs) + 0.8, 7.6 if with_coh else 6.0))
    style = CONTROLLER_STYLES["measured"]
    f = np.asarray(h.freq_hz, dtype=float)
    band = excited_band(h)
    if band is None:  # every frequency, as estimated
        view = np.ones_like(f, dtype=bool)
        inside = np.ones_like(f, dtype=bool)
    else:
        view = (f >= band[0] / MARGIN) & (f <= band[1] * MARGIN) & (f > 0)
        inside = (f >= band[0]) & (f <= band[1])
    fv, inv = f[view], inside[view]
    lines: dict[str, list] = {}
    rel = getattr(h, "magnitude_rel_error", None)
    phase_std = getattr(h, "phase_std_rad", None)
    err_size: dict[int, str] = {}  # the random-error band's median width, per panel
    for col, (i, j) in enumerate(pairs):
        out, inp = h.output_names[i], h.input_names[j]
        key = f"{out}/{inp}"
        resp = np.asarray(h.response)[i, j][view]
        ax_m, ax_p = axes[0, col], axes[1, col]
        row_axes = [ax_m, ax_p] + ([axes[2, col]] if with_coh else [])
        if band is not None:
            for ax in row_axes:
                ax.axvspan(band[0], band[1], color=BAND_COLOR, lw=0, zorder=0,
                           label=f"excited band {band[0]:.3g}–{band[1]:.3g} Hz"
                           if ax is ax_m else None)
        mag = mag_db(resp)
        ph = _phase(resp, fv, inv)
        kw = style.kwargs(label="measured", linestyle="-", marker=None, linewidth=1.0)
        drawn = [ax_m.plot(fv[inv], mag[inv], **kw)[0], ax_p.plot(fv[inv], ph[inv], **kw)[0]]
        if not inv.all():
            _draw_outside(ax_m, ax_p, fv, mag, ph, inv)
        size = _draw_error_bands(
            ax_m, ax_p, fv, resp, mag, ph, inv,
            None if rel is None else np.asarray(rel)[i, j][view],
            None if phase_std is None else np.degrees(np.asarray(phase_std)[i, j][view]))
        if size is not None:
            err_size[col] = size
        _limits(ax_m, mag, inv)
        _limits(ax_p, ph, inv)
        unit = _unit_text(h.units.get(out, "")), _unit_text(h.units.get(inp, ""))
        frf_unit = f"{unit[0]}/{unit[1]}" if all(unit) else "-"
        format_bode(ax_m, ax_p, mag_label=f"|{out}/{inp}| [dB re 1 {frf_unit}]")
        ax_m.set_title(f"{out} / {inp}" + (f"\n({err_size[col]})" if col in err_size else ""),
                       fontsize="medium")
        if with_coh:
            ax_c = axes[2, col]
            drawn.append(ax_c.plot(fv, np.asarray(h.coherence)[i, j][view], color="0.2",
                                   lw=1.0, label="coherence")[0])
            ax_c.set_ylim(0.0, 1.05)
            ax_c.set_ylabel("coherence [-]")
            format_bode(ax_c, None, mag_label="coherence [-]")
            ax_p.set_xlabel("")
        if band is not None and fv.size:
            ax_m.set_xlim(fv[0], fv[-1])
        lines[key] = drawn
    _legend_and_title(fig, axes, h, title, note)
    return Drawn(fig, axes, lines)


def _draw_outside(ax_m, ax_p, fv: np.ndarray, mag: np.ndarray, ph: np.ndarray,
                  inv: np.ndarray) -> None:
    """The estimate below and above the excited band ``inv``, in grey (one legend entry)."""
    grey = {"color": OUTSIDE_COLOR, "lw": 0.6}
    for part in (fv < fv[inv][0] if inv.any() else fv > 0,
                 fv > fv[inv][-1] if inv.any() else fv < 0):
        if part.any():
            ax_m.plot(fv[part], mag[part], **grey,
                      label="outside the band (not excited)"
                      if part[0] or not (fv < fv[inv][0]).any() else None)
            ax_p.plot(fv[part], ph[part], **grey)


def _draw_error_bands(ax_m, ax_p, fv: np.ndarray, resp: np.ndarray, mag: np.ndarray,
                      ph: np.ndarray, inv: np.ndarray, err: np.ndarray | None,
                      sd_deg: np.ndarray | None) -> str | None:
    """The ±2σ random-error bands inside the excited band ``inv`` (outside it the estimate
    is noise, drawn grey): magnitude from the normalized error ``err``, phase from its
    standard deviation ``sd_deg``. Returns the magnitude band's median width as text."""
    size = None
    if err is not None:
        ok = np.isfinite(err) & np.isfinite(mag) & inv
        if ok.any():
            width = 20 * np.log10(1 + 2 * err[ok & inv]) if (ok & inv).any() else None
            if width is not None:
                size = f"±2σ median ±{np.median(width):.2g} dB in band"
            lo = mag_db(np.abs(resp) * np.clip(1 - 2 * err, 1e-3, None))
            hi = mag_db(np.abs(resp) * (1 + 2 * err))
            ax_m.fill_between(fv, lo, hi, where=ok, color="tab:blue", alpha=0.3, lw=0.6,
                              edgecolor="tab:blue", label="±2σ random error", zorder=3)
    if sd_deg is not None:
        ok = np.isfinite(sd_deg) & np.isfinite(ph) & inv
        if ok.any():
            sd = np.clip(sd_deg, 0, 180)
            ax_p.fill_between(fv, ph - 2 * sd, ph + 2 * sd, where=ok, color="tab:blue",
                              alpha=0.3, lw=0.6, edgecolor="tab:blue", zorder=3)
    return size


def _legend_and_title(fig, axes, h: Any, title: str | None, note: str | None) -> None:
    """One legend for all panels, where it covers no data (decided on the final layout),
    and the title with the note under it."""
    entries: dict[str, Any] = {}
    for ax in axes[0, :]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    place_legend(fig, list(entries.values()), list(entries), list(axes.ravel()),
                 fontsize="x-small")
    head = title if title is not None else f"{h.estimator} estimate, {h.n_averages} average(s)"
    if note is None:
        note = NOTES.get(str((getattr(h, "settings", None) or {}).get("method", "")), "")
    width = max(80, int(52 * axes.shape[1]))
    text = head + ("\n" + "\n".join(textwrap.wrap(note, width)) if note else "")
    fig.suptitle(text, fontsize="medium" if not note else "small")


def _limits(ax, y: np.ndarray, inside: np.ndarray) -> None:
    """y limits from the values inside the band (with a margin), outside values clipped."""
    v = y[inside & np.isfinite(y)]
    if v.size == 0 or inside.all():
        return
    lo, hi = float(v.min()), float(v.max())
    pad = max(0.15 * (hi - lo), 5.0)
    ax.set_ylim(lo - pad, hi + pad)
