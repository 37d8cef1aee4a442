"""Tables and text blocks drawn on a figure (the report's parameter, gain and cut-off tables)."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import numpy as np

from sysid.errors import ParameterError
from sysid.plots._drawn import Drawn, resolve_axes

__all__ = ["plot_notes", "plot_table", "plot_text"]


def plot_table(
    rows: Sequence[Sequence[str]], col_labels: Sequence[str], *, title: str | None = None,
    col_widths: Sequence[float] | None = None, note: str | None = None, font_size: float = 9.0,
    ax=None, fig=None,
) -> Drawn:
    """Draw a table of preformatted cells on an axis without frame.

    Parameters
    ----------
    rows : sequence of sequences of str
        Cell text, one inner sequence per row, ``len(col_labels)`` cells each.
    col_labels : sequence of str
        Column headers (put units here, e.g. ``"value [Nm/rad]"``).
    title : str, optional
        Drawn above the table.
    col_widths : sequence of float, optional
        Relative column widths (normalized to the axis width).
    note : str, optional
        A footnote below the table (sources, caveats).
    font_size : float
        Cell font size, points.
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``axes`` shape (1, 1); ``lines`` with ``"table"`` (the matplotlib Table) and
        ``"note"`` if given.

    Examples
    --------
    >>> d = plot_table([["J_s", "0.0337"]], ["name", "value [kg m^2]"])
    >>> d.lines["table"][0].get_celld()[(1, 1)].get_text().get_text()
    '0.0337'
    """
    n = len(col_labels)
    body = [[str(c) for c in r] for r in rows]
    for k, r in enumerate(body):
        if len(r) != n:
            raise ParameterError(f"rows[{k}]: expected {n} cells, got {len(r)}")
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(8.0, 0.4 * (len(body) + 2) + 0.8))
    a = axes[0, 0]
    a.set_axis_off()
    widths = None
    if col_widths is not None:
        w = np.asarray(col_widths, dtype=float)
        if w.size != n or np.any(w <= 0):
            raise ParameterError(f"col_widths: expected {n} positive numbers")
        widths = list(w / w.sum())
    # a cell wider than its column is wrapped (matplotlib's table would let it run over
    # the next cell); its row grows by the number of lines
    axes_width_pt = a.bbox.width / a.figure.dpi * 72 * 0.95
    room = [max(int(fr * axes_width_pt / (_CHAR_WIDTH_EM * font_size)) - 1, 4)
            for fr in (widths or [1.0 / n] * n)]
    body = [[c if len(c) <= room[j] or "\n" in c else textwrap.fill(c, room[j])
             for j, c in enumerate(r)] for r in body]
    table = a.table(cellText=body or [[""] * n], colLabels=list(col_labels), colWidths=widths,
                    loc="upper center", cellLoc="left", colLoc="left")
    table.auto_set_font_size(False)
    table.set_fontsize(font_size)
    table.scale(1.0, 1.35)
    fractions = widths or [1.0 / n] * n
    for (r, c), cell in table.get_celld().items():
        cell.set_edgecolor("0.75")
        # matplotlib pads by a fraction of the cell width: keep it ~1 % of the axis
        cell.PAD = min(0.1, 0.012 / max(fractions[c], 1e-3))
        if r == 0:
            cell.set_facecolor("#e8eef6")
            cell.get_text().set_fontweight("bold")
            n_lines = max(str(t).count("\n") + 1 for t in col_labels)
            if n_lines > 1:   # headers of several lines ("PM\n[deg]") grow as cells do
                cell.set_height(cell.get_height() * (0.35 + 0.65 * n_lines))
        elif body:
            n_lines = max(t.count("\n") + 1 for t in body[r - 1])
            if n_lines > 1:
                cell.set_height(cell.get_height() * (0.35 + 0.65 * n_lines))
    lines: dict[str, list] = {"table": [table]}
    if title:
        a.set_title(title, loc="left", fontsize=font_size + 2, fontweight="bold")
    if note:
        # directly below the table: its cells have heights in axes fractions
        height = sum(cell.get_height() for (r, c), cell in table.get_celld().items() if c == 0)
        lines["note"] = [a.text(0.0, max(1.0 - height - 0.03, 0.0), note, transform=a.transAxes,
                                fontsize=font_size - 1, va="top", ha="left", wrap=True,
                                color="0.25")]
    return Drawn(fig, axes, lines)


def plot_text(text: str, *, title: str | None = None, font_size: float = 10.0, ax=None,
              fig=None) -> Drawn:
    """Draw a block of (wrapped) text on an axis without frame, top left aligned.

    Returns
    -------
    Drawn
        ``lines`` with ``"text"``.
    """
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(8.0, 3.0))
    a = axes[0, 0]
    a.set_axis_off()
    if title:
        a.set_title(title, loc="left", fontsize=font_size + 2, fontweight="bold")
    t = a.text(0.0, 1.0, text, transform=a.transAxes, fontsize=font_size, va="top", ha="left",
               wrap=True, linespacing=1.35)
    return Drawn(fig, axes, {"text": [t]})


#: Width of an average character of the report's sans-serif font, in units of its size.
_CHAR_WIDTH_EM = 0.5
_LINE_SPACING = 1.3


def plot_notes(notes: Sequence[str], *, title: str | None = None, font_size: float = 9.0,
               min_font_size: float = 6.0, ax=None, fig=None) -> Drawn:
    """Numbered notes, each wrapped to the axes width in full (nothing is cut).

    The notes are wrapped to as many characters as the axes is wide; when they do not
    fit its height the font shrinks (down to ``min_font_size``; below that they run on
    past the axes rather than lose words).

    Parameters
    ----------
    notes : sequence of str
    title : str, optional
    font_size, min_font_size : float
        Points.
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``lines`` with ``"notes"`` (one Text per note, its full text wrapped) and
        ``"numbers"``.

    Examples
    --------
    >>> d = plot_notes(["a short note", "word " * 200])
    >>> d.lines["notes"][1].get_text().replace("\\n", " ").split() == ["word"] * 200
    True
    """
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(8.0, 3.0))
    a = axes[0, 0]
    a.set_axis_off()
    if title:
        a.set_title(title, loc="left", fontsize=font_size + 2, fontweight="bold")
    w_in = a.bbox.width / a.figure.dpi * 0.95
    h_in = a.bbox.height / a.figure.dpi * 0.95
    indent = 0.035  # axes fraction of the number column
    size = font_size
    while True:
        chars = max(int((1 - indent) * w_in * 72 / (_CHAR_WIDTH_EM * size)), 20)
        wrapped = [textwrap.fill(str(n), chars) for n in notes]
        n_lines = sum(t.count("\n") + 1 for t in wrapped) + 0.5 * max(len(notes) - 1, 0)
        if n_lines * size * _LINE_SPACING / 72 <= h_in or size <= min_font_size:
            break
        size = max(size - 0.5, min_font_size)
    line_h = size * _LINE_SPACING / 72 / max(a.bbox.height / a.figure.dpi, 1e-9)
    y = 1.0
    texts, numbers = [], []
    for k, t in enumerate(wrapped):
        numbers.append(a.text(0.0, y, f"{k + 1}.", transform=a.transAxes, fontsize=size,
                              va="top", ha="left", fontweight="bold"))
        texts.append(a.text(indent, y, t, transform=a.transAxes, fontsize=size, va="top",
                            ha="left", linespacing=_LINE_SPACING))
        y -= (t.count("\n") + 1.5) * line_h
    return Drawn(fig, axes, {"notes": texts, "numbers": numbers})
