"""freq_axis: a log Hz axis whose locators return only the ticks drawn, its unlabelled minor
ticks drawn by one artist per axis instead of a Tick each; the pixels are matplotlib's."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sysid.plots.style import freq_axis


def _draw(configure, xlim, *, share: bool) -> tuple[np.ndarray, list]:
    """Render a 2×1 column (shared x like the fit figure's) configured by ``configure``."""
    fig = Figure(figsize=(4, 3), dpi=80)
    axes = fig.subplots(2, 1, sharex=share, squeeze=False)[:, 0]
    f = np.logspace(np.log10(xlim[0]), np.log10(xlim[1]), 50)
    for ax in axes:
        ax.plot(f, np.log(f))
        configure(ax)
    axes[0].set_xlim(*xlim)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy(), list(axes)


def _matplotlib_default(ax) -> None:
    """What freq_axis did with matplotlib's own log locators (the second implementation)."""
    ax.set_xscale("log")
    ax.set_xlabel("frequency [Hz]")
    ax.grid(True, which="major", alpha=0.5)
    ax.grid(True, which="minor", alpha=0.15)


@pytest.mark.parametrize("xlim", [(0.093, 23.6), (0.64, 16.0), (3.0, 7.0)])
@pytest.mark.parametrize("share", [True, False])
def test_same_pixels_as_matplotlibs_log_locators(xlim, share):
    ours, _ = _draw(freq_axis, xlim, share=share)
    theirs, _ = _draw(_matplotlib_default, xlim, share=share)
    assert ours.shape == theirs.shape
    assert np.array_equal(ours, theirs)


def _minor_marks(ax):
    """The artist that draws ``ax``'s unlabelled minor ticks (exactly one per axes)."""
    marks = [a for a in ax.artists if hasattr(a, "locations")]
    assert len(marks) == 1
    return marks[0]


def _minor_drawn(ax) -> np.ndarray:
    """The minor tick locations drawn: by the marks artist, or by the axis's own ticks."""
    locs = _minor_marks(ax).locations()
    return np.asarray(ax.xaxis.get_ticklocs(minor=True)) if locs is None else locs


@pytest.mark.parametrize("xlim", [(0.093, 23.6), (0.64, 16.0)])
def test_tick_locations_are_those_inside_the_view(xlim):
    _, (ax, _) = _draw(freq_axis, xlim, share=True)
    _, (ref, _) = _draw(_matplotlib_default, xlim, share=True)
    lo, hi = ax.get_xlim()
    for minor in (False, True):
        ours = _minor_drawn(ax) if minor else np.asarray(ax.xaxis.get_ticklocs())
        every = np.asarray(ref.xaxis.get_ticklocs(minor=minor))
        inside = every[(every >= lo) & (every <= hi)]
        assert every.size > inside.size  # matplotlib's locator reaches beyond the view
        np.testing.assert_array_equal(ours, inside)
    if xlim == (0.093, 23.6):  # by hand: 2..9 times 0.1 and 1, and 20
        np.testing.assert_allclose(_minor_drawn(ax),
                                   [*(0.1 * np.arange(2, 10)), *np.arange(2, 10), 20.0])


@pytest.mark.parametrize(("xlim", "by_marks"), [((0.093, 23.6), True), ((3.0, 7.0), False)])
def test_unlabelled_minor_ticks_are_the_marks_and_labelled_ones_the_axis(xlim, by_marks):
    """Over two decades no minor tick has a label: the marks draw them and the axis builds
    no Tick for them; within a decade matplotlib labels them, and the axis draws them."""
    _, (ax, below) = _draw(freq_axis, xlim, share=True)
    for a in (ax, below):  # shared axes share the locator, each has its own marks
        axis_locs = np.asarray(a.xaxis.get_ticklocs(minor=True))
        assert (_minor_marks(a).locations() is not None) == by_marks
        assert (axis_locs.size == 0) == by_marks
    labels = [t.get_text() for t in below.xaxis.get_minorticklabels()]
    assert any(labels) != by_marks


def test_minor_grid_switched_off_draws_no_minor_grid_line():
    def no_minor_grid(ax):
        freq_axis(ax)
        ax.grid(False, which="minor")

    def reference(ax):
        _matplotlib_default(ax)
        ax.grid(False, which="minor")

    ours, _ = _draw(no_minor_grid, (0.093, 23.6), share=False)
    theirs, _ = _draw(reference, (0.093, 23.6), share=False)
    with_grid, _ = _draw(freq_axis, (0.093, 23.6), share=False)
    assert np.array_equal(ours, theirs)
    assert not np.array_equal(ours, with_grid)


def test_zooming_keeps_the_ticks_in_the_view():
    _, (ax, _) = _draw(freq_axis, (0.1, 100.0), share=True)
    ax.set_xlim(2.0, 30.0)
    locs = _minor_drawn(ax)
    assert locs.min() >= 2.0 and locs.max() <= 30.0
    np.testing.assert_allclose(locs, [2, 3, 4, 5, 6, 7, 8, 9, 20, 30])


def test_minor_tick_parameters_are_drawn_as_matplotlib_draws_them():
    """Ticks inside, on top as well, longer and coloured: the marks take the axis's minor
    tick properties, set before or after freq_axis."""
    def styled(configure, before: bool):
        def run(ax):
            if before:
                ax.tick_params(which="minor", top=True, direction="in", length=5,
                               color="tab:red")
            configure(ax)
            if not before:
                ax.tick_params(which="minor", top=True, direction="inout", width=2)
        return run

    for before in (True, False):
        ours, _ = _draw(styled(freq_axis, before), (0.093, 23.6), share=True)
        theirs, _ = _draw(styled(_matplotlib_default, before), (0.093, 23.6), share=True)
        plain, _ = _draw(freq_axis, (0.093, 23.6), share=True)
        assert np.array_equal(ours, theirs)
        assert not np.array_equal(ours, plain)
