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
    "mag_db",
    "phase_deg",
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
    ax.set_xscale("log")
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


def legend(ax, **kwargs: Any):
    """A legend with the figure-wide defaults (small font, framed), only if there are labels."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    kw = {"fontsize": "small", "framealpha": 0.85}
    kw.update(kwargs)
    return ax.legend(**kw)
