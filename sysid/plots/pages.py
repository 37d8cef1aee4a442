"""Report pages: an A4 landscape figure with a title and a caption, and a deterministic PDF.

:mod:`sysid.plots.report_pages` draws the report's content (:mod:`sysid.report`) on
these pages with the figure functions of :mod:`sysid.plots`; matplotlib stays inside
:mod:`sysid.plots`.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["A4_LANDSCAPE", "REPORT_RC", "caption_lines", "page", "pdf_bytes"]

#: Page size, inches.
A4_LANDSCAPE = (11.69, 8.27)
#: Characters per caption line.
CAPTION_WIDTH = 150
#: Font sizes of the report (applied with ``matplotlib.rc_context`` while rendering only).
REPORT_RC: Mapping[str, Any] = {
    "font.size": 9.0, "axes.titlesize": 10.0, "axes.labelsize": 9.0, "legend.fontsize": 8.0,
    "path.simplify": True,
}


def caption_lines(caption: str, width: int = CAPTION_WIDTH) -> int:
    """Number of lines ``caption`` wraps to (paragraphs split at newlines)."""
    return sum(len(textwrap.wrap(par, width)) or 1 for par in caption.split("\n"))


def page(title: str, caption: str | None = None, *, width: int = CAPTION_WIDTH):
    """A new A4 landscape page: bold title on top, the wrapped caption at the bottom.

    The constrained layout of the page keeps the plots between the two.

    Returns
    -------
    matplotlib.figure.Figure
        ``fig.texts[0]`` is the title.

    Examples
    --------
    >>> fig = page("Fig. 1", "A caption.")
    >>> fig.texts[0].get_text(), fig.texts[1].get_text()
    ('Fig. 1', 'A caption.')
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=A4_LANDSCAPE)
    bottom = 0.04 + 0.022 * (caption_lines(caption, width) if caption else 0)
    fig.set_layout_engine("constrained", rect=(0.02, bottom, 0.96, 0.93 - bottom))
    fig.text(0.03, 0.965, title, fontsize=15, fontweight="bold", va="top")
    if caption:
        wrapped = "\n".join(textwrap.fill(par, width) for par in caption.split("\n"))
        fig.text(0.03, bottom - 0.01, wrapped, fontsize=9, va="top", ha="left",
                 linespacing=1.35, color="0.15")
    return fig


def pdf_bytes(builders: Iterable[Callable[[], Any]], metadata: Mapping[str, Any]
              ) -> tuple[bytes, list[str]]:
    """Render pages into one PDF with fixed metadata; (bytes, page titles).

    Each builder returns a figure or a list of figures (built inside the report's
    ``rc_context``). ``metadata`` is passed to ``PdfPages``; give ``CreationDate=None``
    and ``ModDate=None`` for output that depends on the content only.
    """
    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages

    buf = io.BytesIO()
    titles: list[str] = []
    with matplotlib.rc_context(dict(REPORT_RC)), PdfPages(buf, metadata=dict(metadata)) as pdf:
        for build in builders:
            figs = build()
            for fig in figs if isinstance(figs, list) else [figs]:
                titles.append(fig.texts[0].get_text() if fig.texts else "")
                pdf.savefig(fig)
    return buf.getvalue(), titles
