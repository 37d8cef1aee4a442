"""One look for every figure: colours per controller, Bode axes in Hz/dB/deg, units on axes.

Every figure function of :mod:`sysid.plots` draws with these helpers, so a
controller has the same colour and line style in every figure of the report
and the notebooks, and every axis carries its unit.

Controller keys
---------------
Results are passed to the figure functions as mappings keyed by a short
controller key. The keys below have a fixed style; any other key gets a
colour from :data:`EXTRA_COLOURS`, in the order the keys are first seen in a
figure (deterministic, no global state).

``"classical"``
    Classical position PID of eq. (3), G_c0.
``"classical_filtered"``
    The same with its reference derivatives through W_f (fair comparison).
``"torque_feedback"``
    Static torque feedback of eq. (5) with α1' < 0, G_c1.
``"torque_feedback_pos"``
    Static torque feedback with α1' > 0.
``"hinf"``
    H∞ controller (reduced, implementable), G_c1,H∞.
``"hinf_full"``
    H∞ controller of full order.
``"torque_pi"``
    Torque PI of section II-C.
``"measured"``
    A measured FRF.
``"model"``
    A model response in a fit figure.
``"target"``
    An H∞ target (inverse weight).

A key ``"<key>:<variant>"`` (e.g. ``"classical:logged"``, the controller as it ran in a
log) takes the colour of ``<key>`` with a dotted line.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "CONTROLLER_STYLES",
    "EXTRA_COLOURS",
    "LineStyle",
    "bode_axes",
    "default_label",
    "figure",
    "format_bode",
    "freq_axis",
    "import_backend",
    "mag_db",
    "legend",
    "legend_overlap",
    "phase_deg",
    "place_legend",
    "styles_for",
]


@dataclass(frozen=True)
class LineStyle:
    """Matplotlib keyword arguments of one controller's curves."""

    color: str
    linestyle: str = "-"
    linewidth: float = 1.6
    marker: str | None = None
    label: str = ""

    def kwargs(self, **override: Any) -> dict[str, Any]:
        """``plot`` keyword arguments (``label`` included), updated by ``override``."""
        kw: dict[str, Any] = {
            "color": self.color, "linestyle": self.linestyle, "linewidth": self.linewidth,
            "label": self.label,
        }
        if self.marker:
            kw.update(marker=self.marker, markersize=3.0)
        kw.update(override)
        return kw


#: Fixed styles of the known controller keys (see module docstring).
CONTROLLER_STYLES: Mapping[str, LineStyle] = {
    "classical": LineStyle("#1f77b4", "-", label="classical $G_{c_0}$"),
    "classical_filtered": LineStyle("#1f77b4", ":", label="classical, ref. derivatives via $W_f$"),
    "torque_feedback": LineStyle("#ff7f0e", "--", label=r"static torque feedback $G_{c_1}$"),
    "torque_feedback_pos": LineStyle(
        "#2ca02c", "-.", label=r"static torque feedback, $\alpha_1'>0$"),
    "hinf": LineStyle("#d62728", "-", 2.0, label=r"$H_\infty$ $G_{c_{1,H_\infty}}$"),
    "hinf_full": LineStyle("#d62728", ":", 1.4, label=r"$H_\infty$ full order"),
    "torque_pi": LineStyle("#9467bd", "-", label="torque PI"),
    "measured": LineStyle("#000000", "none", 1.0, marker=".", label="measured"),
    "model": LineStyle("#d62728", "-", 1.6, label="model"),
    "target": LineStyle("#7f7f7f", "--", 1.2, label=r"$H_\infty$ target $W^{-1}$"),
}

#: Colours for keys without a fixed style, in order of appearance.
EXTRA_COLOURS: tuple[str, ...] = (
    "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f", "#393b79", "#637939",
)


def styles_for(
    keys: Iterable[str], labels: Mapping[str, str] | None = None
) -> dict[str, LineStyle]:
    """Styles of ``keys`` (fixed ones from :data:`CONTROLLER_STYLES`), with legend labels.

    Parameters
    ----------
    keys : iterable of str
        Controller keys, in drawing order.
    labels : mapping, optional
        Legend text per key, overriding the default label.

    Returns
    -------
    dict
        key -> :class:`LineStyle`.

    Examples
    --------
    >>> s = styles_for(["classical", "my_ctrl"], labels={"my_ctrl": "mine"})
    >>> s["classical"].color, s["my_ctrl"].label
    ('#1f77b4', 'mine')
    """
    labels = dict(labels or {})
    out: dict[str, LineStyle] = {}
    extra = 0
    for key in keys:
        base, _, variant = str(key).partition(":")
        if key in CONTROLLER_STYLES:
            style = CONTROLLER_STYLES[key]
        elif variant and base in CONTROLLER_STYLES:
            # "<key>:<variant>" (e.g. "classical:logged"): the base colour, dotted
            b = CONTROLLER_STYLES[base]
            style = LineStyle(b.color, ":", b.linewidth, None, f"{b.label} ({variant})")
        else:
            style = LineStyle(EXTRA_COLOURS[extra % len(EXTRA_COLOURS)], "-", label=str(key))
            extra += 1
        if key in labels:
            style = LineStyle(style.color, style.linestyle, style.linewidth, style.marker,
                              labels[key])
        out[key] = style
    return out


def default_label(key: str) -> str:
    """Legend text of a controller key (the key itself if it has no fixed style)."""
    style = CONTROLLER_STYLES.get(key)
    return style.label if style is not None else str(key)


# -- numbers -------------------------------------------------------------------------------
def mag_db(response: np.ndarray) -> np.ndarray:
    """20 log10 |H| in dB (−inf where H = 0, NaN stays NaN)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20.0 * np.log10(np.abs(np.asarray(response)))


def phase_deg(response: np.ndarray, *, unwrap: bool = True,
              start: tuple[float, float] | None = None) -> np.ndarray:
    """Phase in degrees, unwrapped along the frequency axis by default (NaN-safe).

    ``start`` = (lo, hi): shift the unwrapped phase by a multiple of 360° so that its
    first finite value lies in (lo, hi] (e.g. (−360, 0] for loop gains, so curves of
    several controllers start on the same branch).

    >>> phase_deg(np.array([-1j, -1.0]), start=(-360.0, 0.0)).tolist()
    [-90.0, -180.0]
    """
    h = np.asarray(response, dtype=complex)
    ph = np.angle(h)
    if unwrap:
        ok = np.isfinite(ph)
        if ok.any():
            ph = ph.copy()
            ph[ok] = np.unwrap(ph[ok])
    deg = np.degrees(ph)
    if start is not None:
        finite = deg[np.isfinite(deg)]
        if finite.size:
            lo, hi = start
            k = np.ceil((lo - finite[0]) / 360.0)
            if finite[0] + 360.0 * k <= lo:
                k += 1
            deg = deg + 360.0 * k
    return deg


# -- axes ----------------------------------------------------------------------------------
def import_backend() -> None:
    """Import matplotlib's figure and its Agg canvas (PNG) now, not at the first figure.

    For a process that forks workers to draw: they inherit the import (0.3 s) instead of
    each paying it.
    """
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401


def figure(n_rows: int = 1, n_cols: int = 1, *, size: tuple[float, float] | None = None,
           sharex: bool | str = False, height_ratios: Sequence[float] | None = None):
    """A new figure with a grid of axes (constrained layout), without pyplot state.

    Returns
    -------
    (matplotlib.figure.Figure, numpy.ndarray of Axes)
        The axes array always has shape (n_rows, n_cols).
    """
    from matplotlib.figure import Figure

    size = size or (6.4 * n_cols if n_cols > 1 else 6.4, 2.6 * n_rows + 0.6)
    fig = Figure(figsize=size, layout="constrained")
    gs_kw = {"height_ratios": list(height_ratios)} if height_ratios is not None else None
    axes = fig.subplots(n_rows, n_cols, sharex=sharex, squeeze=False, gridspec_kw=gs_kw)
    return fig, np.asarray(axes)


def freq_axis(ax, *, label: bool = True) -> None:
    """Log frequency axis in Hz with a grid."""
    from sysid.plots._ticks import ticks_in_view

    ax.set_xscale("log")
    ticks_in_view(ax.xaxis)  # a log locator also returns a decade beyond each end
    if label:
        ax.set_xlabel("frequency [Hz]")
    ax.grid(True, which="major", alpha=0.5)
    ax.grid(True, which="minor", alpha=0.15)


def format_bode(ax_mag, ax_phase, *, mag_label: str = "magnitude [dB]",
                phase_label: str = "phase [deg]") -> None:
    """Label a magnitude/phase pair: log Hz axes, dB and degrees, x label on the lower one."""
    freq_axis(ax_mag, label=ax_phase is None)
    ax_mag.set_ylabel(mag_label)
    if ax_phase is not None:
        freq_axis(ax_phase)
        ax_phase.set_ylabel(phase_label)


def bode_axes(fig=None, *, n_cols: int = 1, size: tuple[float, float] | None = None,
              with_phase: bool = True, with_coherence: bool = False):
    """A figure with magnitude (and phase, coherence) rows sharing a log Hz axis.

    Parameters
    ----------
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (must be empty); a new one when None.
    n_cols : int
        Number of columns (e.g. one per channel or system).
    size : (float, float), optional
        Figure size in inches when a new figure is made.
    with_phase, with_coherence : bool
        Which rows to add below the magnitude.

    Returns
    -------
    (Figure, ndarray of Axes) with shape (n_rows, n_cols).
    """
    rows = 1 + int(with_phase) + int(with_coherence)
    ratios = [2.0] + ([1.6] if with_phase else []) + ([1.0] if with_coherence else [])
    if fig is None:
        size = size or (4.2 * n_cols + 0.8, 1.7 * sum(ratios) + 0.8)
        fig, axes = figure(rows, n_cols, size=size, sharex="col", height_ratios=ratios)
    else:
        axes = np.asarray(fig.subplots(rows, n_cols, sharex="col", squeeze=False,
                                       gridspec_kw={"height_ratios": ratios}))
    for c in range(n_cols):
        for r in range(rows):
            freq_axis(axes[r, c], label=(r == rows - 1))
    return fig, axes


def legend(ax, *, outside: bool = False, **kwargs: Any):
    """A legend with the figure-wide defaults (small font, framed), only if there are labels.

    By default the legend goes where it covers no data: ``loc="best"``, which matplotlib
    resolves when the figure is drawn (the final layout), testing the candidate corners
    and edges against every line, band and marker of the axes. ``outside=True`` puts it
    to the right of the axes instead (for axes too full for any inner place); an explicit
    ``loc`` overrides both.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    kw: dict[str, Any] = {"fontsize": "small", "framealpha": 0.85, "loc": "best"}
    if outside:
        kw.update(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    kw.update(kwargs)
    return ax.legend(**kw)


def _data_paths(ax) -> tuple[list, list]:
    """Display-space paths and points of an axes' data: lines, bands, markers (no grid or
    reference lines drawn in axes coordinates)."""
    from matplotlib.collections import Collection, PolyCollection
    from matplotlib.lines import Line2D

    paths, points = [], []
    for art in ax.get_children():
        if not art.get_visible():
            continue
        if isinstance(art, Line2D):
            if art.get_transform() != ax.transData:
                continue  # axhline/axvline: a reference, not data
            xy = art.get_transform().transform(
                np.column_stack([art.get_xdata(), art.get_ydata()]).astype(float))
            ok = np.isfinite(xy).all(axis=1)
            if art.get_linestyle() not in ("None", "none", " ", "") and ok.sum() > 1:
                paths.append(art.get_transform().transform_path(art.get_path()))
            points.append(xy[ok])
        elif isinstance(art, PolyCollection):
            paths += [art.get_transform().transform_path(p) for p in art.get_paths()]
        elif isinstance(art, Collection):
            offsets = np.asarray(art.get_offsets(), dtype=float)
            if offsets.size:
                xy = art.get_offset_transform().transform(offsets)
                points.append(xy[np.isfinite(xy).all(axis=1)])
    return paths, points


def legend_overlap(box, ax) -> int:
    """How much of an axes' data a display-space box covers: the data points inside it
    plus the lines and band outlines that cross it (0: the box covers no data)."""
    paths, points = _data_paths(ax)
    n = sum(int(box.count_contains(p)) for p in points if len(p))
    n += sum(int(box.count_contains(p.vertices[np.isfinite(p.vertices).all(axis=1)]))
             for p in paths)
    return n + sum(bool(p.intersects_bbox(box, filled=False)) for p in paths)


#: Legend locations tried by :func:`place_legend`, in order of preference.
_CANDIDATE_LOCS = ("upper right", "upper left", "lower left", "lower right", "center right",
                   "center left", "upper center", "lower center", "center")


def _anchored(loc: str, outer, width: float, height: float, pad: float):
    from matplotlib.transforms import Bbox

    x0, y0, x1, y1 = outer.x0 + pad, outer.y0 + pad, outer.x1 - pad, outer.y1 - pad
    v, _, h = loc.partition(" ") if " " in loc else (loc, "", loc)
    if loc in ("center right", "center left"):
        v, h = "center", loc.split()[1]
    x = {"left": x0, "right": x1 - width}.get(h, 0.5 * (x0 + x1 - width))
    y = {"lower": y0, "upper": y1 - height}.get(v, 0.5 * (y0 + y1 - height))
    return Bbox.from_bounds(x, y, width, height)


def place_legend(fig, handles: Sequence, labels: Sequence[str], candidates: Sequence,
                 **kwargs: Any):
    """A legend placed, when the figure is drawn, where it covers no data.

    At draw time (the layout final, whatever engine or ``subplots_adjust`` set it) the
    legend is tried in the corners and edges of each candidate axes in turn
    (:data:`_CANDIDATE_LOCS`); the first place that covers none of that axes' points,
    lines or bands (:func:`legend_overlap`) is taken, else the one covering least.

    Parameters
    ----------
    fig : Figure
    handles, labels : sequences
        Legend entries.
    candidates : sequence of Axes
        The axes it may go into, in order of preference.
    **kwargs
        Passed to ``Figure.legend`` (``fontsize``, ``ncol``, ...).

    Returns
    -------
    matplotlib.legend.Legend or None
        None without entries; ``legend.placed_in`` names the axes and location chosen at
        the last draw.
    """
    from matplotlib.artist import Artist

    if not handles:
        return None
    axes = list(candidates)
    kw: dict[str, Any] = {"fontsize": "small", "framealpha": 0.85, "loc": "upper right",
                          "bbox_to_anchor": (0.0, 0.0, 1.0, 1.0),
                          "bbox_transform": axes[0].transAxes}
    kw.update(kwargs)
    leg = fig.legend(list(handles), list(labels), **kw)
    leg.placed_in = (axes[0], "upper right")

    class _Placer(Artist):
        zorder = leg.get_zorder() - 0.01

        def draw(self, renderer):  # noqa: D102 - places the legend, draws nothing
            size = leg.get_window_extent(renderer)
            pad = leg.borderaxespad * renderer.points_to_pixels(leg.prop.get_size_in_points())
            best = None
            for a in axes:
                for loc in _CANDIDATE_LOCS:
                    box = _anchored(loc, a.bbox, size.width, size.height, pad)
                    bad = legend_overlap(box, a)
                    if box.width > a.bbox.width or box.height > a.bbox.height:
                        bad += 10**6  # sticks out of the axes, over its labels
                    if best is None or bad < best[0]:
                        best = (bad, a, loc)
                    if bad == 0:
                        break
                if best[0] == 0:
                    break
            _, a, loc = best
            leg.set_loc(loc)
            leg.set_bbox_to_anchor((0.0, 0.0, 1.0, 1.0), a.transAxes)
            leg.placed_in = (a, loc)

    fig.add_artist(_Placer())
    return leg
