"""The closed-loop check of an exported controller drawn (``sysid export --check``).

Three columns of a :class:`sysid.controllers.codegen.check.ExportCheck`: the 1° step and
the 2° sweep (θp of the continuous design and of the double controller in the sampled
loop, and below, the float32 and fixed-point θp minus the double one), and the limit
cycle at zero reference (θp and M_mot of each arithmetic over the last 2 s). Nothing is
recomputed: every curve is a field of the check.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sysid.plots._drawn import Drawn, resolve_axes

__all__ = ["plot_export_check"]

COLOURS = {"continuous": "0.3", "double": "C0", "float32": "C1", "fixed": "C2"}


def plot_export_check(check: Any, path: Any = None, *, ax=None, fig=None) -> Drawn:
    """Draw the check (3 × 2 axes); with ``path``, also write it as a PNG (atomically).

    Parameters
    ----------
    check : ExportCheck
    path : path-like, optional

    Returns
    -------
    Drawn
        Axes (2, 3): rows θp / difference (limit cycle: θp / M_mot), columns step,
        sweep, limit cycle.
    """
    fig, axes = resolve_axes(ax, (2, 3), fig=fig, size=(15.0, 6.4), sharex="col")
    lines: dict[str, list] = {}
    deg = 180.0 / np.pi
    for col, (what, t) in enumerate((("step", check.t_step), ("sweep", check.t_sweep))):
        runs = getattr(check, what)
        m = check.metrics[what]
        for key in ("continuous", "double"):
            lines.setdefault(key, []).extend(axes[0, col].plot(
                t, runs[key][0] * deg, color=COLOURS[key], lw=1.0,
                label=key if key == "continuous" else
                f"double (RMS diff {m['double_vs_continuous']['theta_p']:.2%})"))
        for key in ("float32", "fixed"):
            diff = (runs[key][0] - runs["double"][0]) * deg
            lines.setdefault(key, []).extend(axes[1, col].plot(
                t, diff, color=COLOURS[key], lw=0.8,
                label=f"{key} - double (RMS {m[f'{key}_vs_double']['theta_p']:.2%})"))
        title = f"{what}: theta_p (deg)"
        if "tracking_response" in m:
            tr = m["tracking_response"]
            title += (f"; |T_sampled - T_cont| <= {tr['max_abs_diff']:.2g} "
                      f"(at {tr['at_hz']:.3g} Hz)")
        axes[0, col].set_title(title, fontsize=9)
        axes[1, col].set_ylabel("difference (deg)")
        axes[1, col].set_xlabel("t (s)")
        for a in axes[:, col]:
            a.legend(fontsize=7, loc="best")
    tail = check.t_cycle >= check.t_cycle[-1] - check.metrics["limit_cycle_window_s"]
    for key, (th, mm) in check.cycle.items():
        pp = check.metrics["limit_cycle"][key]
        axes[0, 2].plot(check.t_cycle[tail], th[tail] * deg, color=COLOURS[key], lw=0.8,
                        label=f"{key} (p-p {pp['theta_p_pp_rad']:.2g} rad)")
        axes[1, 2].plot(check.t_cycle[tail], mm[tail], color=COLOURS[key], lw=0.8,
                        label=f"{key} (p-p {pp['M_mot_pp_Nm']:.2g} N*m)")
    axes[0, 2].set_title("limit cycle at zero reference: theta_p (deg)")
    axes[1, 2].set_ylabel("M_mot (N*m)")
    axes[1, 2].set_xlabel("t (s)")
    for a in axes[:, 2]:
        a.legend(fontsize=7, loc="best")
    fig.suptitle(f"sysid export --check: {check.system} ({check.implementation}), "
                 f"torque limit {check.metrics['torque_limit']:g} N*m")
    if path is not None:
        from sysid.io.atomic import atomic_path

        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=90)
    return Drawn(fig, axes, lines)
