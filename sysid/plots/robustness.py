"""Robustness figures: Fig. 6a (root locus over J_arm) and Fig. 6b–c (loop gains).

Both take computed results — closed-loop eigenvalues on a J_arm grid
(:func:`sysid.report.root_locus` or :mod:`sysid.robustness`), loop gains from
:func:`sysid.analysis.loop_gains` — and return a :class:`~sysid.plots.Drawn`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.plots._drawn import Drawn, resolve_axes
from sysid.plots.style import freq_axis, legend, mag_db, phase_deg, styles_for

__all__ = ["plot_loop_gains", "plot_root_locus", "plot_sampled_cutoff"]


def _pole_table(J_arm: Any, poles: Any) -> tuple[np.ndarray, list[np.ndarray]]:
    J = np.asarray(J_arm, dtype=float).reshape(-1)
    if isinstance(poles, np.ndarray) and poles.ndim == 2:
        rows = [np.asarray(r, dtype=complex) for r in poles]
    else:
        rows = [np.asarray(r, dtype=complex).reshape(-1) for r in poles]
    if len(rows) != J.size:
        raise ParameterError(
            f"poles: expected one row of eigenvalues per J_arm ({J.size}), got {len(rows)}")
    if J.size == 0:
        raise ParameterError("J_arm: expected at least one value")
    return J, rows


def plot_root_locus(
    J_arm_kgm2, poles, *, title: str | None = None, xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None, colorbar: bool = True, ax=None, fig=None,
) -> Drawn:
    """Fig. 6a: closed-loop eigenvalues of the driver port while J_arm grows from 0 to ∞.

    Parameters
    ----------
    J_arm_kgm2 : array_like, shape (n,)
        Arm inertias, kg·m², increasing; ``inf`` allowed for the limit p = 1/(J_s + J_arm) → 0.
    poles : array_like, shape (n, k), or a sequence of n arrays
        Closed-loop eigenvalues (rad/s) at each J_arm.
    title : str, optional
    xlim, ylim : (float, float), optional
        Axis limits in rad/s (e.g. to zoom on the dominant steering-wheel pair).
    colorbar : bool
        Add a colour bar of log10 J_arm.
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``axes`` shape (1, 1); ``lines`` with ``"locus"`` (the scatter), ``"start"``
        (J_arm = first value, crosses) and ``"end"`` (last value, circles).

    References
    ----------
    Section III-B, Remark 3.2, eq. (19); Fig. 6(a).
    """
    J, rows = _pole_table(J_arm_kgm2, poles)
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(5.6, 4.2))
    a = axes[0, 0]
    finite = np.isfinite(J)
    pos = J[finite & (J > 0)]
    lo = float(np.log10(pos.min())) if pos.size else -3.0
    hi = float(np.log10(pos.max())) if pos.size else 1.0
    if hi <= lo:
        hi = lo + 1.0
    # colour by log10(J_arm); J_arm = 0 at the low end, infinity at the high end
    cval = np.where(J > 0, np.log10(np.where(J > 0, J, 1.0)), lo)
    cval = np.where(np.isinf(J), hi, cval)
    xs = np.concatenate([r.real for r in rows])
    ys = np.concatenate([r.imag for r in rows])
    cs = np.concatenate([np.full(r.size, c) for r, c in zip(rows, cval, strict=True)])
    sc = a.scatter(xs, ys, c=cs, cmap="viridis", vmin=lo, vmax=hi, s=6, linewidths=0)
    start = a.scatter(rows[0].real, rows[0].imag, marker="x", color="k", s=28,
                      label=f"$J_{{arm}}$ = {J[0]:g} kg m$^2$")
    end_label = r"$J_{arm}\to\infty$" if np.isinf(J[-1]) else f"$J_{{arm}}$ = {J[-1]:g} kg m$^2$"
    end = a.scatter(rows[-1].real, rows[-1].imag, marker="o", facecolors="none",
                    edgecolors="r", s=34, label=end_label)
    a.axvline(0.0, color="0.4", linewidth=0.8)
    a.axhline(0.0, color="0.8", linewidth=0.6)
    a.set_xlabel("real part [rad/s]")
    a.set_ylabel("imaginary part [rad/s]")
    if xlim is not None:
        a.set_xlim(*xlim)
    if ylim is not None:
        a.set_ylim(*ylim)
    a.grid(True, alpha=0.4)
    if title:
        a.set_title(title)
    if colorbar:
        cb = fig.colorbar(sc, ax=a)
        cb.set_label(r"$\log_{10}(J_{arm}$ / kg m$^2)$")
    legend(a, loc="upper left")
    return Drawn(fig, axes, {"locus": [sc], "start": [start], "end": [end]})


def plot_loop_gains(
    freq_hz, gains: Mapping[str, np.ndarray], *, title: str | None = None,
    labels: Mapping[str, str] | None = None, ax=None, fig=None,
) -> Drawn:
    """Fig. 6b–c: driver-uncoupled loop gains L0, L1 and L1,H∞ (magnitude and phase).

    Parameters
    ----------
    freq_hz : array_like
        Frequency grid, Hz.
    gains : mapping
        Controller key -> complex loop gain on ``freq_hz``: ``"classical"`` L0 = K_θ G23,
        ``"torque_feedback"`` L1 = L0 Δ, ``"hinf"`` L1,H∞ (the ``"L1"`` entry of
        :func:`sysid.analysis.loop_gains` for each controller).
    title : str, optional
    labels : mapping, optional
        Legend text per key (default: L0, L1, L1,H∞ with the controller names).
    ax : two Axes, optional
        Magnitude and phase.

    Returns
    -------
    Drawn
        ``axes`` shape (2, 1); ``lines`` keyed by controller key.

    References
    ----------
    Section III-A (L1 = L0 Δ, eq. 7) and Remark 3.3; Fig. 6(b)–(c).
    """
    default = {"classical": "$L_0$ classical", "torque_feedback": "$L_1$ static torque feedback",
               "torque_feedback_pos": r"$L_1$ static torque feedback, $\alpha_1'>0$",
               "hinf": r"$L_{1,H_\infty}$", "hinf_full": r"$L_{1,H_\infty}$ full order"}
    default.update(labels or {})
    fig, axes = resolve_axes(ax, (2, 1), fig=fig, size=(5.6, 5.0), sharex="col",
                             height_ratios=[1.6, 1.2])
    styles = styles_for(list(gains), default)
    lines: dict[str, list] = {}
    f = np.asarray(freq_hz, dtype=float).reshape(-1)
    for key, L in gains.items():
        L = np.asarray(L).reshape(-1)
        if L.size != f.size:
            raise ParameterError(f"gains[{key!r}]: {L.size} points, grid has {f.size}")
        lines[key] = axes[0, 0].plot(f, mag_db(L), **styles[key].kwargs()) + axes[1, 0].plot(
            f, phase_deg(L, start=(-360.0, 0.0)), **styles[key].kwargs(label="_nolegend_"))
    axes[0, 0].axhline(0.0, color="0.5", linewidth=0.8, linestyle=":")
    axes[1, 0].axhline(-180.0, color="0.5", linewidth=0.8, linestyle=":")
    freq_axis(axes[0, 0], label=False)
    freq_axis(axes[1, 0])
    axes[0, 0].set_ylabel("loop gain |L| [dB]")
    axes[1, 0].set_ylabel(r"$\angle L$ [deg]")
    if title:
        axes[0, 0].set_title(title)
    legend(axes[0, 0], loc="upper right")
    return Drawn(fig, axes, lines)


def plot_sampled_cutoff(table, nominal=None, *, quantiles: tuple[float, float] = (0.05, 0.95),
                        labels: Mapping[str, str] | None = None, title: str | None = None,
                        ax=None, fig=None) -> Drawn:
    """The cut-off over J_arm on plants sampled from the fit: median and a quantile band per
    controller, with the probability of instability below (Fig. 3b/9 over the fit's spread).

    Parameters
    ----------
    table : pandas.DataFrame
        Per-sample table of :func:`sysid.robustness.evaluate_samples` (``sample``,
        ``controller``, ``J_arm``, ``cutoff_hz``, ``stable``).
    nominal : pandas.DataFrame, optional
        The same for the nominal plant: drawn as a thin dashed line.
    quantiles : (float, float)
        The band, default 5 %–95 % of the stable samples.
    ax : pair of Axes, optional
        Where to draw (cut-off, probability); a new figure otherwise.

    Returns
    -------
    Drawn
        ``axes`` shape (2, 1): cut-off [Hz], probability of instability [%]; ``lines``
        keyed by controller key.
    """
    fig, axes = resolve_axes(ax, (2, 1), fig=fig, size=(6.4, 5.6), sharex="col",
                             height_ratios=None if ax is not None else (1.6, 1.0))
    a, b = axes[0, 0], axes[1, 0]
    keys = list(dict.fromkeys(table["controller"]))
    if not keys:
        raise ParameterError("table: expected rows of at least one controller")
    styles = styles_for(keys, labels)
    lo, hi = quantiles
    lines: dict[str, list] = {}
    for key in keys:
        rows = table[table["controller"] == key]
        g = rows.groupby("J_arm", sort=True)
        J = np.array(sorted(rows["J_arm"].unique()), dtype=float)
        cut = g["cutoff_hz"]
        med = cut.median().to_numpy(float)
        q_lo, q_hi = cut.quantile(lo).to_numpy(float), cut.quantile(hi).to_numpy(float)
        p_unst = 100.0 * (1.0 - g["stable"].mean().to_numpy(float))
        st = styles[key]
        art = a.plot(J, med, **st.kwargs(marker="o", markersize=2.5))
        art.append(a.fill_between(J, q_lo, q_hi, color=st.color, alpha=0.2, lw=0))
        if nominal is not None:
            nom = nominal[nominal["controller"] == key].sort_values("J_arm")
            art += a.plot(nom["J_arm"], nom["cutoff_hz"], color=st.color, lw=0.8, ls="--")
        art += b.plot(J, p_unst, **st.kwargs(marker="o", markersize=2.5))
        lines[key] = art
    a.set_ylabel(r"tracking cut-off $f_c$ [Hz]")
    a.set_ylim(bottom=0.0)
    a.grid(True, alpha=0.4)
    a.set_title(title or f"median and {100 * lo:.0f}–{100 * hi:.0f} % of the sampled plants"
                + (" (dashed: nominal)" if nominal is not None else ""), fontsize=9)
    b.set_xlabel(r"arm inertia $J_{arm}$ [kg m$^2$]")
    b.set_ylabel("P(unstable) [%]")
    b.set_ylim(-2.0, 102.0)
    b.grid(True, alpha=0.4)
    legend(a, ncol=2 if len(keys) > 2 else 1)
    return Drawn(fig, axes, lines)
