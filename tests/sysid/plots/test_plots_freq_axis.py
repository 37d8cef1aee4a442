"""freq_axis: a log Hz axis whose locators return only the ticks drawn, drawn as before."""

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


@pytest.mark.parametrize("xlim", [(0.093, 23.6), (0.64, 16.0)])
def test_tick_locations_are_those_inside_the_view(xlim):
    _, (ax, _) = _draw(freq_axis, xlim, share=True)
    _, (ref, _) = _draw(_matplotlib_default, xlim, share=True)
    lo, hi = ax.get_xlim()
    for minor in (False, True):
        ours = np.asarray(ax.xaxis.get_ticklocs(minor=minor))
        every = np.asarray(ref.xaxis.get_ticklocs(minor=minor))
        inside = every[(every >= lo) & (every <= hi)]
        assert every.size > inside.size  # matplotlib's locator reaches beyond the view
        np.testing.assert_array_equal(ours, inside)
    if xlim == (0.093, 23.6):  # by hand: 2..9 times 0.1 and 1, and 20
        np.testing.assert_allclose(ax.xaxis.get_ticklocs(minor=True),
                                   [*(0.1 * np.arange(2, 10)), *np.arange(2, 10), 20.0])


def test_zooming_keeps_the_ticks_in_the_view():
    _, (ax, _) = _draw(freq_axis, (0.1, 100.0), share=True)
    ax.set_xlim(2.0, 30.0)
    locs = ax.xaxis.get_ticklocs(minor=True)
    assert locs.min() >= 2.0 and locs.max() <= 30.0
    np.testing.assert_allclose(locs, [2, 3, 4, 5, 6, 7, 8, 9, 20, 30])
