"""The paper's controller-comparison figures: Fig. 3, 5, 8 and 9.

Every function takes results computed elsewhere (:mod:`sysid.analysis`,
:mod:`sysid.report`), draws them, and returns a :class:`~sysid.plots.Drawn`
(figure, axes, artists per curve). None of them computes a response.
Curves are passed as mappings keyed by a controller key
(:mod:`sysid.plots.style`), so colours agree across figures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.plots._drawn import Drawn, resolve_axes
from sysid.plots.style import freq_axis, legend, mag_db, phase_deg, place_legend, styles_for

__all__ = [
    "CLOSED_LOOP_CHANNELS",
    "CUTOFF_CHANGE_LIMIT_PCT",
    "MEASURED_ZORDER",
    "plot_closed_loop_targets",
    "plot_cutoff_change",
    "plot_cutoff_vs_arm_inertia",
    "plot_step_responses",
    "plot_tracking",
]

#: Fig. 5 columns: closed-loop output -> (title, magnitude-axis label).
CLOSED_LOOP_CHANNELS: Mapping[str, tuple[str, str]] = {
    "omega_s": (r"$\omega_s/\theta_{p,ref}$", "magnitude [dB re 1 (rad/s)/rad]"),
    "e": (r"$e_\theta/\theta_{p,ref}$", "magnitude [dB re 1 rad/rad]"),
    "M_tb": (r"$M_{tb}/\theta_{p,ref}$", "magnitude [dB re 1 Nm/rad]"),
}

#: Measured points are drawn above the model lines (whose zorder is matplotlib's 2).
MEASURED_ZORDER = 3.0

#: |Cut-off change| beyond which a point of Fig. 3 is off scale, %: the first -3 dB
#: crossing then jumps to another feature of the response (e.g. past a resonance).
CUTOFF_CHANGE_LIMIT_PCT = 100.0

_SYSTEM_LINESTYLES = {"epas": "-", "ffb": "--"}
_SYSTEM_MARKERS = {"epas": "o", "ffb": "s"}


def _check_grid(freq_hz: Any, response: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(freq_hz, dtype=float).reshape(-1)
    h = np.asarray(response).reshape(-1)
    if f.shape != h.shape:
        raise ParameterError(
            f"{what}: response has {h.size} points but the frequency grid has {f.size}"
        )
    return f, h


def _frf_siso(frf_like: Any, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(freq_hz, response, coherence or None) of a SISO FRF or a (freq, response) pair."""
    if isinstance(frf_like, tuple):
        f, h = _check_grid(frf_like[0], frf_like[1], what)
        coh = None if len(frf_like) < 3 or frf_like[2] is None else np.asarray(
            frf_like[2], dtype=float).reshape(-1)
        return f, h, coh
    f = np.asarray(frf_like.freq_hz, dtype=float)
    resp = np.asarray(frf_like.response)
    if resp.ndim == 3 and resp.shape[:2] != (1, 1):
        raise ParameterError(f"{what}: expected a SISO FRF, got shape {resp.shape[:2]}")
    coh = getattr(frf_like, "coherence", None)
    coh = None if coh is None else np.asarray(coh, dtype=float).reshape(-1)
    return f, resp.reshape(-1), coh


# -- Fig. 3 --------------------------------------------------------------------------------
def plot_cutoff_change(c_p_sweep, J_arm_sweep, *, labels: Mapping[str, str] | None = None,
                       ax=None, fig=None) -> Drawn:
    """Fig. 3: relative change of the tracking cut-off over c_p (a) and over J_arm (b).

    Parameters
    ----------
    c_p_sweep, J_arm_sweep : pandas.DataFrame
        Tidy tables of :func:`sysid.analysis.sweep_rack_stiffness` and
        :func:`sysid.analysis.sweep_arm_inertia` (columns ``controller``, ``c_p`` or
        ``J_arm``, ``cutoff_change_pct``, ``stable``), optionally with a ``system``
        column (``"epas"``/``"ffb"``: solid/dashed lines). Either may be None
        (that panel stays empty with a note). Unstable points are not drawn: a
        cross on the zero line and a dotted vertical line mark a controller's first
        unstable point. Points beyond ±:data:`CUTOFF_CHANGE_LIMIT_PCT` are not joined to
        the curve but marked by triangles on the axis edge, so the y axis keeps the
        range of the meaningful values.
    labels : mapping, optional
        Legend text per controller key.
    ax : two Axes, optional
        Panels (a) and (b); a new 1×2 figure when None.
    fig : Figure, optional
        Empty figure to draw into when ``ax`` is None.

    Returns
    -------
    Drawn
        ``axes`` shape (1, 2); ``lines`` keyed ``"<panel>:<system>:<controller>"``.

    References
    ----------
    Section II-C, Fig. 3: %Δω_c/ω_c0 at the θp/M_d port (c_p) and the θs/M_s port (J_arm).
    """
    fig, axes = resolve_axes(ax, (1, 2), fig=fig, size=(10.0, 3.8), sharex=False)
    lines: dict[str, list] = {}
    panels = (("c_p", c_p_sweep, r"rack coupling stiffness $c_p$ [Nm/rad]", "(a)", "Nm/rad"),
              ("J_arm", J_arm_sweep, r"arm inertia $J_{arm}$ [kg m$^2$]", "(b)", "kg m$^2$"))
    for k, (col, df, xlabel, tag, unit) in enumerate(panels):
        a = axes[0, k]
        a.set_xlabel(xlabel)
        a.set_ylabel(r"cut-off change $\Delta\omega_c/\omega_{c_0}$ [%]")
        a.set_title(f"{tag} tracking cut-off over ${col.replace('_arm', '_{arm}')}$")
        a.grid(True, alpha=0.4)
        a.axhline(0.0, color="0.6", linewidth=0.8)
        if df is None or len(df) == 0:
            a.text(0.5, 0.5, "no sweep given", ha="center", va="center", transform=a.transAxes)
            continue
        if col not in df.columns:
            raise ParameterError(f"{col} sweep: expected a column {col!r}, got {list(df.columns)}")
        systems = list(dict.fromkeys(df["system"])) if "system" in df.columns else [None]
        keys = list(dict.fromkeys(df["controller"]))
        styles = styles_for(keys, labels)
        in_range: list[np.ndarray] = []
        off_scale: list[tuple[np.ndarray, np.ndarray, str]] = []
        for system in systems:
            sub = df if system is None else df[df["system"] == system]
            for key in keys:
                rows = sub[sub["controller"] == key]
                if rows.empty:
                    continue
                x = rows[col].to_numpy(float)
                stable = rows["stable"].to_numpy(bool)
                y = np.where(stable, rows["cutoff_change_pct"].to_numpy(float), np.nan)
                far = np.abs(y) > CUTOFF_CHANGE_LIMIT_PCT
                st = styles[key]
                label = st.label if system is None else f"{system.upper()}: {st.label}"
                # off-scale points (the -3 dB crossing jumped to another feature) are not
                # joined to the curve: they are marked on the axis edge below
                (line,) = a.plot(x, np.where(far, np.nan, y), **st.kwargs(
                    label=label, linestyle=_SYSTEM_LINESTYLES.get(system, st.linestyle),
                    marker=_SYSTEM_MARKERS.get(system), markersize=3.0))
                art = [line]
                in_range.append(y[~far & np.isfinite(y)])
                if far.any():
                    off_scale.append((x[far], y[far], st.color))
                if (~stable).any():
                    x0 = x[~stable][0]
                    art.append(a.axvline(x0, color=st.color, linewidth=0.9, linestyle=":"))
                    art.append(a.scatter([x0], [0.0], marker="X", s=60, color=st.color,
                                         edgecolors="k", linewidths=0.5, zorder=5,
                                         label=f"{label}: unstable from {x0:.3g} {unit}"))
                lines[f"{col}:{system}:{key}"] = art
        finite = np.concatenate(in_range) if in_range else np.zeros(0)
        lo = min(float(finite.min()) if finite.size else 0.0, 0.0)
        hi = max(float(finite.max()) if finite.size else 0.0, 0.0)
        span = max(hi - lo, 1.0)
        a.set_ylim(lo - 0.08 * span, hi + 0.08 * span)
        for x, y, color in off_scale:
            top = y > 0
            art = a.scatter(x, np.where(top, 1.0, 0.0), transform=a.get_xaxis_transform(),
                            marker="^" if top.all() else "v", s=36, color=color, zorder=5,
                            clip_on=False,
                            label=f"off scale, up to {y[np.argmax(np.abs(y))]:+.0f} %")
            lines.setdefault(f"{col}:off_scale", []).append(art)
        legend(a)
    return Drawn(fig, axes, lines)


# -- Fig. 5 --------------------------------------------------------------------------------
def plot_closed_loop_targets(
    freq_hz, responses: Mapping[str, Mapping[str, np.ndarray]],
    targets: Mapping[str, np.ndarray] | None = None, *,
    channels: Sequence[str] = ("omega_s", "e", "M_tb"), title: str | None = None,
    labels: Mapping[str, str] | None = None, ax=None, fig=None,
) -> Drawn:
    """Fig. 5: closed-loop ωs/θp,ref, e_θ/θp,ref, M_tb/θp,ref with the H∞ targets.

    Parameters
    ----------
    freq_hz : array_like
        Frequency grid, Hz, shared by every response.
    responses : mapping
        Controller key -> {output: complex response per unit θp,ref} as returned by
        :func:`sysid.analysis.closed_loop_responses` (outputs ``"omega_s"``, ``"e"``,
        ``"M_tb"``).
    targets : mapping, optional
        Output -> complex H∞ target (inverse weight 1/W) on ``freq_hz``; drawn dashed grey.
    channels : sequence of str
        The outputs, one column each.
    title : str, optional
        Prefix of the column titles (e.g. the system).
    labels : mapping, optional
        Legend text per controller key.
    ax : Axes, optional
        One row of ``len(channels)`` axes.

    Returns
    -------
    Drawn
        ``axes`` shape (1, len(channels)); ``lines`` keyed ``"<output>:<controller>"``
        and ``"<output>:target"``.

    References
    ----------
    Section III-B, eq. (17) and Fig. 5; the weights of Appendix C are the inverse targets.
    """
    for ch in channels:
        if ch not in CLOSED_LOOP_CHANNELS:
            raise ParameterError(
                f"channels: expected names from {list(CLOSED_LOOP_CHANNELS)}, got {ch!r}")
    n = len(channels)
    fig, axes = resolve_axes(ax, (1, n), fig=fig, size=(4.0 * n, 3.4), sharex=False)
    styles = styles_for(list(responses) + ["target"], labels)
    lines: dict[str, list] = {}
    for k, ch in enumerate(channels):
        a = axes[0, k]
        name, ylabel = CLOSED_LOOP_CHANNELS[ch]
        for key, resp in responses.items():
            if ch not in resp:
                raise ParameterError(f"responses[{key!r}]: no {ch!r} response")
            f, h = _check_grid(freq_hz, resp[ch], f"responses[{key!r}][{ch!r}]")
            (line,) = a.plot(f, mag_db(h), **styles[key].kwargs())
            lines[f"{ch}:{key}"] = [line]
        if targets is not None and ch in targets:
            f, h = _check_grid(freq_hz, targets[ch], f"targets[{ch!r}]")
            (line,) = a.plot(f, mag_db(h), **styles["target"].kwargs())
            lines[f"{ch}:target"] = [line]
        freq_axis(a)
        a.set_ylabel(ylabel)
        a.set_title(f"{title}: {name}" if title else name)
    legend(axes[0, 0], loc="best")
    return Drawn(fig, axes, lines)


# -- Fig. 8 --------------------------------------------------------------------------------
def plot_tracking(
    freq_hz, responses: Mapping[str, np.ndarray], measured: Mapping[str, Any] | None = None, *,
    title: str | None = None, labels: Mapping[str, str] | None = None,
    show_coherence: bool = False, min_coherence: float | None = None, ax=None, fig=None,
) -> Drawn:
    """Fig. 8: tracking θp/θp,ref (magnitude in dB, phase in degrees) per controller.

    Parameters
    ----------
    freq_hz : array_like
        Grid of the model responses, Hz.
    responses : mapping
        Controller key -> complex θp/θp,ref on ``freq_hz`` (model prediction,
        :func:`sysid.analysis.tracking_response`).
    measured : mapping, optional
        Controller key -> a measured SISO FRF (``frf.FRF`` or ``(freq_hz, response[,
        coherence])``) from a closed-loop log; drawn as dots in the controller's colour.
    title : str, optional
        Title of the magnitude axis.
    labels : mapping, optional
        Legend text per controller key.
    show_coherence : bool
        Add a third row with the measured coherence.
    min_coherence : float, optional
        Leave out measured points whose coherence is below this (where it is known).
    ax : Axes, optional
        Two (or three with coherence) axes, top to bottom.

    Returns
    -------
    Drawn
        ``axes`` shape (2, 1) or (3, 1); ``lines`` keyed by controller key and
        ``"measured:<key>"``.

    References
    ----------
    Section IV-B, Fig. 8 (G_c0, G_c1, G_c1,H∞).
    """
    rows = 3 if show_coherence else 2
    ratios = [2.0, 1.5, 1.0][:rows]
    fig, axes = resolve_axes(ax, (rows, 1), fig=fig, size=(6.4, 5.6 if rows == 2 else 6.6),
                             sharex="col", height_ratios=ratios)
    a_mag, a_ph = axes[0, 0], axes[1, 0]
    keys = list(dict.fromkeys([*responses, *(measured or {})]))
    styles = styles_for(keys, labels)
    lines: dict[str, list] = {}
    for key, h in responses.items():
        f, h = _check_grid(freq_hz, h, f"responses[{key!r}]")
        label = f"{styles[key].label} (model)" if measured else styles[key].label
        kw = styles[key].kwargs(label=label)
        lm = a_mag.plot(f, mag_db(h), **kw)
        lp = a_ph.plot(f, phase_deg(h), **styles[key].kwargs(label="_nolegend_"))
        lines[key] = lm + lp
    for key, m in (measured or {}).items():
        f, h, coh = _frf_siso(m, f"measured[{key!r}]")
        if min_coherence is not None and coh is not None:
            h = np.where(coh >= min_coherence, h, np.nan)
        st = styles[key]
        # dots in the controller's colour ringed in black, above every model line (the
        # model of the same controller has the same colour and would hide plain dots)
        kw = {"color": st.color, "linestyle": "none", "marker": "o", "markersize": 3.2,
              "markeredgecolor": "k", "markeredgewidth": 0.5, "zorder": MEASURED_ZORDER}
        lm = a_mag.plot(f, mag_db(h), label=f"{st.label} (measured)", **kw)
        lp = a_ph.plot(f, phase_deg(h), **kw)
        art = lm + lp
        if show_coherence and coh is not None:
            art += axes[2, 0].plot(f, coh, color=st.color, linewidth=1.0)
        lines[f"measured:{key}"] = art
    a_mag.axhline(-3.0, color="0.5", linewidth=0.8, linestyle=":")
    for r in range(rows):
        freq_axis(axes[r, 0], label=(r == rows - 1))
    a_mag.set_ylabel(r"$|\theta_p/\theta_{p,ref}|$ [dB]")
    a_ph.set_ylabel(r"$\angle\,\theta_p/\theta_{p,ref}$ [deg]")
    if show_coherence:
        axes[2, 0].set_ylabel("coherence [-]")
        axes[2, 0].set_ylim(0.0, 1.05)
    if title:
        a_mag.set_title(title)
    handles, texts = a_mag.get_legend_handles_labels()
    place_legend(fig, handles, texts, [a_mag, a_ph])
    return Drawn(fig, axes, lines)


# -- Fig. 9 --------------------------------------------------------------------------------
def plot_cutoff_vs_arm_inertia(sweep, *, title: str | None = None,
                               labels: Mapping[str, str] | None = None, ax=None,
                               fig=None) -> Drawn:
    """Fig. 9a–b: tracking cut-off frequency over J_arm per controller.

    Parameters
    ----------
    sweep : pandas.DataFrame
        Tidy table of :func:`sysid.analysis.sweep_arm_inertia` (columns ``controller``,
        ``J_arm``, ``cutoff_hz``, ``stable``). Unstable points are left out and the first
        unstable J_arm of a controller is marked with a cross on the x axis.
    title : str, optional
    labels : mapping, optional
        Legend text per controller key.
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``axes`` shape (1, 1); ``lines`` keyed by controller key.

    References
    ----------
    Section IV-C, Fig. 9(a)–(b).
    """
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(5.6, 3.8))
    a = axes[0, 0]
    keys = list(dict.fromkeys(sweep["controller"]))
    styles = styles_for(keys, labels)
    lines: dict[str, list] = {}
    for key in keys:
        rows = sweep[sweep["controller"] == key]
        stable = rows["stable"].to_numpy(bool)
        J = rows["J_arm"].to_numpy(float)
        y = np.where(stable, rows["cutoff_hz"].to_numpy(float), np.nan)
        art = a.plot(J, y, **styles[key].kwargs(marker="o", markersize=3.0))
        if (~stable).any():
            j0 = J[~stable][0]
            art.append(a.scatter([j0], [0.0], marker="x", color=styles[key].color, zorder=5,
                                 clip_on=False, label=f"unstable from {j0:.3g} kg m$^2$"))
        lines[key] = art
    a.set_xlabel(r"arm inertia $J_{arm}$ [kg m$^2$]")
    a.set_ylabel(r"tracking cut-off $f_c$ [Hz]")
    a.set_ylim(bottom=0.0)
    a.grid(True, alpha=0.4)
    if title:
        a.set_title(title)
    legend(a, ncol=2 if len(keys) > 2 else 1)
    return Drawn(fig, axes, lines)


def plot_step_responses(steps: Mapping[str, Any], *, title: str | None = None,
                        labels: Mapping[str, str] | None = None, ax=None, fig=None) -> Drawn:
    """Fig. 9c–f: unit-step responses θp/θp,ref of the controllers at one J_arm.

    Parameters
    ----------
    steps : mapping
        Controller key -> :class:`sysid.analysis.StepResponse` (``time_s``, ``output``,
        ``overshoot_pct``, ``settling_time_s``).
    title : str, optional
        E.g. ``"EPAS, J_arm = 0.057 kg m²"``.
    labels : mapping, optional
        Legend text per controller key; the overshoot is appended.
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``axes`` shape (1, 1); ``lines`` keyed by controller key.

    References
    ----------
    Section IV-C, Fig. 9(c)–(f).
    """
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(5.6, 3.6))
    a = axes[0, 0]
    styles = styles_for(list(steps), labels)
    lines: dict[str, list] = {}
    for key, st in steps.items():
        t = np.asarray(st.time_s, dtype=float)
        y = np.asarray(st.output, dtype=float)
        if t.shape != y.shape:
            raise ParameterError(f"steps[{key!r}]: time has {t.size} points, output {y.size}")
        label = f"{styles[key].label} ({st.overshoot_pct:.0f} % overshoot)"
        lines[key] = a.plot(t, y, **styles[key].kwargs(label=label))
    a.axhline(1.0, color="0.5", linewidth=0.8, linestyle=":")
    a.set_xlabel("time [s]")
    a.set_ylabel(r"$\theta_p/\theta_{p,ref}$ [rad/rad]")
    a.grid(True, alpha=0.4)
    if title:
        a.set_title(title)
    legend(a, loc="lower right")
    return Drawn(fig, axes, lines)
