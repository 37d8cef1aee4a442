"""Tick locators that return only the ticks an axis draws, and an artist that draws an axis's
unlabelled minor ticks at once (imports matplotlib)."""

from __future__ import annotations

import numpy as np
from matplotlib.artist import Artist
from matplotlib.lines import Line2D
from matplotlib.ticker import Locator
from matplotlib.transforms import Bbox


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
        #: A minor locator whose unlabelled ticks each axis's MinorMarks draws (shared
        #: axes share their locators, each axis has its own marks)
        self.marks_draw = False

    def set_axis(self, axis) -> None:  # noqa: D102 - matplotlib's, passed on to the inner one
        super().set_axis(axis)
        self.inner.set_axis(axis)

    def __call__(self) -> np.ndarray:
        if self.marks_draw and unlabelled_minor(self.axis) is not None:
            return np.zeros(0)  # each axis's MinorMarks draws them
        return self.inner_in_view()

    def inner_in_view(self) -> np.ndarray:
        """The inner locator's ticks inside the view."""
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
    """Give ``axis`` (an x or y Axis) locators that return only the ticks it draws, and an
    x axis's unlabelled minor ticks a :class:`MinorMarks` that draws them."""
    for get, put in ((axis.get_major_locator, axis.set_major_locator),
                     (axis.get_minor_locator, axis.set_minor_locator)):
        locator = get()
        if not isinstance(locator, InViewLocator):
            put(InViewLocator(locator))
    if axis.axis_name != "x":
        return
    axis.get_minor_locator().marks_draw = True
    if not any(isinstance(a, MinorMarks) and a.axis is axis for a in axis.axes.artists):
        axis.axes.add_artist(MinorMarks(axis))


def unlabelled_minor(axis) -> np.ndarray | None:
    """The minor tick locations of ``axis`` (as ``Axis.get_minorticklocs``) when none of them
    has a label and its :class:`MinorMarks` draws them; None otherwise."""
    locator = axis.get_minor_locator()
    if not isinstance(locator, InViewLocator) or not locator.marks_draw:
        return None
    locs = np.asarray(locator.inner_in_view(), dtype=float)
    if locs.size and axis.remove_overlapping_locs:  # as Axis.get_minorticklocs
        major = np.asarray(axis.get_majorticklocs(), dtype=float)
        transform = axis.get_transform()
        lo, hi = sorted(transform.transform(axis.get_view_interval()))
        close = np.isclose(transform.transform(locs)[:, None],
                           transform.transform(major)[None, :],
                           atol=(hi - lo) * 1e-5, rtol=0).any(axis=1)
        locs = locs[~close]
    return None if any(axis.get_minor_formatter().format_ticks(locs)) else locs


class MinorMarks(Artist):
    """The unlabelled minor ticks of an x axis, drawn as two lines instead of a Tick each.

    A log frequency axis of two decades has about twenty minor ticks and none of them
    carries a label; matplotlib builds a Tick for each (two marks, two labels, a grid
    line: five artists with their properties), and that was a fifth of the time a fit
    figure took to draw (0.50 → 0.39 s of CPU for the EPAS fit figure). This artist
    draws the same marks and grid lines, with the properties of the axis's own minor
    tick, as one marker line and one grid line per axis, and the axis's minor locator
    (an :class:`InViewLocator` with ``marks_draw``) returns no location while it stands
    in. Where a minor tick would carry a label (an axis of less than about a decade),
    the axis draws its ticks itself.

    Drawn before the axis (the same z-order, added before it): no minor mark or grid
    line shares a pixel with a major one, so the pixels are those of matplotlib's ticks.
    """

    def __init__(self, axis) -> None:
        super().__init__()
        self.axis = axis
        self.set_zorder(axis.get_zorder())
        self.set_in_layout(False)

    def locations(self) -> np.ndarray | None:
        """The minor tick locations this artist draws (None: the axis draws them)."""
        return unlabelled_minor(self.axis)

    def get_window_extent(self, renderer=None):  # noqa: D102 - no extent of its own
        return Bbox.null()

    def draw(self, renderer) -> None:  # noqa: D102 - matplotlib's Artist.draw
        locs = self.locations() if self.get_visible() else None
        if locs is None or not locs.size:
            return
        tick = self.axis.get_minor_ticks(1)[0]  # the axis's minor tick properties
        n = locs.size  # grid lines from 0 to 1 in axes units, NaN between (no segment)
        grid_x = np.column_stack([locs, locs, np.full(n, np.nan)]).ravel()
        grid_y = np.tile([0.0, 1.0, np.nan], n)
        for template, x, y in ((tick.gridline, grid_x, grid_y),
                               (tick.tick1line, locs, np.zeros(n)),
                               (tick.tick2line, locs, np.ones(n))):
            if template.get_visible():
                line = Line2D(x, y)
                line.update_from(template)
                line.set_figure(self.axis.axes.figure)
                line.draw(renderer)
        self.stale = False
