"""A time-domain validation drawn: measured vs simulated, residual correlations with bounds.

One column per validated output channel of a :class:`sysid.validation.Validation`:
top, the measured and the simulated record (θp high-passed in open loop, as compared);
middle, the residual; bottom, the prewhitened input–residual cross-correlation over
±L lags with its 1 % bound (coloured-signal bound, Bonferroni over the lags). Nothing
is recomputed: every curve is a field of the result.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sysid.plots._drawn import Drawn, resolve_axes

__all__ = ["plot_validation"]


def _decimated(x: np.ndarray, n_max: int) -> tuple[np.ndarray, int]:
    step = max(1, int(np.ceil(x.size / n_max)))
    return x[::step], step


def plot_validation(result: Any, *, channels: Sequence[str] | None = None,
                    n_points: int = 4000, title: str | None = None, ax=None,
                    fig=None) -> Drawn:
    """Measured vs simulated outputs, residuals and their cross-correlation with the input.

    Parameters
    ----------
    result : sysid.validation.Validation
    channels : sequence of str, optional
        Default: every validated channel.
    n_points : int
        Samples drawn per record (the records are thinned to about this many).
    title : str, optional
        Default: the file, the mode and the verdict.
    ax : array of Axes (3, n_channels), optional
    fig : matplotlib Figure, optional

    Returns
    -------
    Drawn
        Axes (3, n_channels); lines keyed ``"<channel>:measured"``, ``":simulated"``,
        ``":residual"``, ``":xcorr"``, ``":bound"``.

    Examples
    --------
    >>> import sysid
    >>> from sysid.simulation import Sweep, recording_from_simulation, simulate_epas_open_loop
    >>> sim = simulate_epas_open_loop(sweep=Sweep(1.0, 5.0, 4.0, 0.4), seed=1)
    >>> d = plot_validation(sysid.validate(recording_from_simulation(sim), sim.parameters))
    >>> d.axes.shape
    (3, 4)
    """
    names = list(result.channels) if channels is None else list(channels)
    fig, axes = resolve_axes(ax, (3, len(names)), fig=fig, size=(4.2 * len(names), 7.5),
                             sharex=False)
    lines: dict[str, list] = {}
    for j, name in enumerate(names):
        ch = result.channels[name]
        y, step = _decimated(ch.measured, n_points)
        t = np.arange(y.size) * step / result.fs
        yh = ch.simulated[::step]
        a0, a1, a2 = axes[0, j], axes[1, j], axes[2, j]
        lines[f"{name}:measured"] = a0.plot(t, y, color="0.2", lw=0.8, label="measured")
        lines[f"{name}:simulated"] = a0.plot(t, yh, color="C3", lw=0.7, label="simulated")
        hp = f", high-passed {ch.highpassed_hz:.2g} Hz" if ch.highpassed_hz else ""
        a0.set_title(f"{name} [{ch.unit}]: fit {ch.fit_percent:.1f} % "
                     f"(floor {ch.noise_floor_percent:.1f} %){hp}", fontsize=8)
        a0.legend(fontsize=7, loc="upper right")
        lines[f"{name}:residual"] = a1.plot(t, y - yh, color="C0", lw=0.6, label="residual")
        a1.set_xlabel("time [s]", fontsize=8)
        a1.set_title("residual", fontsize=8)
        x = ch.xcorr
        lines[f"{name}:xcorr"] = [a2.vlines(x.lags, 0.0, x.r, color="C0", lw=1.0)]
        lines[f"{name}:bound"] = (a2.plot(x.lags, np.full(x.lags.size, x.bound), "k--", lw=0.8,
                                          label="1 % bound")
                                  + a2.plot(x.lags, np.full(x.lags.size, -x.bound), "k--",
                                            lw=0.8))
        a2.set_xlabel("lag [samples]", fontsize=8)
        verdict = "independent" if ch.independent else "correlated"
        a2.set_title(f"r(residual, {result.excitation}) prewhitened: {verdict}", fontsize=8)
        a2.legend(fontsize=7, loc="upper right")
    verdict = "adequate" if result.adequate else ("nonlinear" if result.nonlinear
                                                  else "not adequate")
    fig.suptitle(title or f"{result.file}: {result.mode.replace('_', ' ')}, {verdict}",
                 fontsize=10)
    return Drawn(fig, axes, lines)
