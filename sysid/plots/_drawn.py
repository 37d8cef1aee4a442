"""What a figure function returns: the figure, its axes and the artists per curve."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Drawn:
    """The result of a figure function of :mod:`sysid.plots`.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        The figure drawn into (given, or made by the function).
    axes : numpy.ndarray of Axes
        The axes drawn into, in the function's documented layout.
    lines : mapping
        Curve key -> list of artists (``Line2D``, ``PathCollection``) drawn for it.
    """

    fig: Any
    axes: np.ndarray
    lines: Mapping[str, list] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        """Legend labels of every axis, in drawing order (duplicates removed)."""
        seen: list[str] = []
        for ax in np.ravel(self.axes):
            for text in ax.get_legend_handles_labels()[1]:
                if text not in seen:
                    seen.append(text)
        return seen


def resolve_axes(ax, shape: tuple[int, int], *, fig=None, size=None, sharex="col",
                 height_ratios=None):
    """(fig, axes array of ``shape``) from a given axis/axes or a new figure.

    ``ax`` may be None, one Axes (for shape (1, 1)) or an array-like of Axes with
    ``shape`` elements.
    """
    from sysid.plots.style import figure

    if ax is None:
        if fig is not None:
            kw = {"gridspec_kw": {"height_ratios": list(height_ratios)}} if height_ratios else {}
            axes = np.asarray(fig.subplots(*shape, sharex=sharex, squeeze=False, **kw))
            return fig, axes
        return figure(*shape, size=size, sharex=sharex, height_ratios=height_ratios)
    axes = np.asarray(ax, dtype=object).reshape(-1)
    if axes.size != shape[0] * shape[1]:
        from sysid.errors import ParameterError

        raise ParameterError(
            f"ax: expected {shape[0] * shape[1]} axes laid out as {shape}, got {axes.size}"
        )
    axes = axes.reshape(shape)
    return axes[0, 0].figure, axes
