"""A tick locator that returns only the ticks an axis draws (imports matplotlib)."""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import Locator


class InViewLocator(Locator):
    """The ticks of ``inner`` inside the axis's view interval; the ticks drawn are the same.

    Matplotlib builds a tick (two marks, two labels, a grid line) for every location a
    locator returns, and leaves out the ones outside the view only when it draws. A log
    locator returns a decade beyond each end: on a frequency axis of two decades that is
    a third of its ticks, and building them was a third of the time a figure of many such
    axes took to draw.

    Parameters
    ----------
    inner : matplotlib.ticker.Locator
        The locator whose ticks are kept (its view limits and singular-range handling
        are used as they are).
    """

    def __init__(self, inner: Locator) -> None:
        self.inner = inner

    def set_axis(self, axis) -> None:  # noqa: D102 - matplotlib's, passed on to the inner one
        super().set_axis(axis)
        self.inner.set_axis(axis)

    def __call__(self) -> np.ndarray:
        locs = np.asarray(self.inner())
        lo, hi = sorted(self.axis.get_view_interval())
        slack = 1e-10 * (hi - lo)  # matplotlib's own test keeps ticks "close" to an end
        return locs[(locs >= lo - slack) & (locs <= hi + slack)]

    def tick_values(self, vmin: float, vmax: float):  # noqa: D102 - the inner locator's
        return self.inner.tick_values(vmin, vmax)

    def nonsingular(self, v0: float, v1: float):  # noqa: D102 - the inner locator's
        return self.inner.nonsingular(v0, v1)

    def view_limits(self, vmin: float, vmax: float):  # noqa: D102 - the inner locator's
        return self.inner.view_limits(vmin, vmax)


def ticks_in_view(axis) -> None:
    """Give ``axis`` (an x or y Axis) locators that return only the ticks it draws."""
    for get, put in ((axis.get_major_locator, axis.set_major_locator),
                     (axis.get_minor_locator, axis.set_minor_locator)):
        locator = get()
        if not isinstance(locator, InViewLocator):
            put(InViewLocator(locator))
