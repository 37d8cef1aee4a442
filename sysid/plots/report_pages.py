"""The pages of the PDF report, drawn from a computed :class:`~sysid.report.ReportContent`.

Each page function takes the content and returns a new A4 landscape figure
(:func:`sysid.plots.pages.page`) drawn with the figure functions of :mod:`sysid.plots`;
none recomputes a response. :data:`PAGES` lists them in the report's order;
:func:`report_pdf_bytes` renders them into a PDF whose bytes depend on the content
only, :func:`write_report_pdf` writes it atomically.

=================================  ==============================================
page                               content
=================================  ==============================================
:func:`title_page`                 system, inputs, conventions, notes
:func:`parameter_page`             eq. (1) parameters against Table I, fit quality
:func:`fit_pages`                  Fig. 2 (when a fit is given)
:func:`controller_page`            Table II gains, margins, the H∞ design
:func:`fig3_page` …                Fig. 3, 5, 6, 8, 9 of the paper
:func:`cutoff_table_page`          cut-off, peak and phase margin over J_arm
=================================  ==============================================
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from sysid import __version__
from sysid.controllers.classical import StaticTorqueFeedback
from sysid.io.atomic import write_bytes
from sysid.plots.comparison import (
    CUTOFF_CHANGE_LIMIT_PCT,
    plot_closed_loop_targets,
    plot_cutoff_change,
    plot_cutoff_vs_arm_inertia,
    plot_step_responses,
    plot_tracking,
)
from sysid.plots.fit import plot_fit
from sysid.plots.pages import page, pdf_bytes
from sysid.plots.robustness import plot_loop_gains, plot_root_locus
from sysid.plots.tables import plot_notes, plot_table, plot_text
from sysid.plots.validation import plot_validation
from sysid.report.content import MIN_COHERENCE, ReportContent, fit_verdict
from sysid.system.model import channel_units
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import gains_for, parameters_for

__all__ = ["PAGES", "controller_page", "cutoff_table_page", "fig3_page", "fig5_page",
           "fig6_page", "fig8_page", "fig9_page", "fit_pages", "gain_rows", "parameter_page",
           "report_pdf_bytes", "robust_design_sentence", "robustness_pages",
           "stable_up_to_text", "title_page", "write_report_pdf"]


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


_PRETTY = (
    ("H-infinity", "H∞"), ("Hinf", "H∞"), ("theta_p,ref", "θp,ref"), ("theta_p", "θp"),
    ("theta_s", "θs"), ("omega_s", "ωs"), ("omega_p", "ωp"), ("alpha1'", "α1′"),
    ("Delta0", "Δ0"), ("Delta", "Δ"), ("K_theta", "Kθ"), ("beta0", "β0"), ("beta1", "β1"),
    ("beta2", "β2"), ("beta3", "β3"), ("alpha0", "α0"), ("alpha1p", "α1′"), ("alpha1", "α1"),
    ("kg m^2", "kg·m²"), ("s^2", "s²"), ("-3 dB", "−3 dB"), ("to infinity", "to ∞"),
    ("||Gc - Gc^a||inf", "‖Gc − Gc^a‖∞"), ("gamma", "γ"), ("J_arm -> inf", "J_arm → ∞"),
    ("log10", "log₁₀"),
)


def _pretty(text: str) -> str:
    """ASCII symbols of captions and notes as Unicode (θp, α1′, H∞, kg·m², …)."""
    for a, b in _PRETTY:
        text = text.replace(a, b)
    return text


def _page(title: str, caption: str | None = None) -> Figure:
    return page(_pretty(title), _pretty(caption) if caption else None)


def title_page(data: ReportContent) -> Figure:
    """The title page: system, inputs, tool, contents, conventions, and the notes."""
    fig = _page(data.options.title)
    gs = fig.add_gridspec(2, 1, height_ratios=[1.0, 1.2])
    lines = [
        f"System: {data.system.upper()}"
        f" ({'electric power assisted steering' if data.system == 'epas' else 'steer-by-wire force feedback'})",  # noqa: E501
        f"Inputs dated: {data.date}",
        f"Tool: steering-sysid {__version__}",
        "Source files: " + (", ".join(Path(s).name for s in data.sources) or "none (presets)"),
        "",
        "Contents: parameters and fit; controllers and H-infinity design; Fig. 3 cut-off "
        "change over c_p and J_arm; Fig. 5 closed-loop responses and H-infinity targets; "
        "Fig. 6 root locus and loop gains; Fig. 8 tracking; Fig. 9 cut-off over J_arm and "
        "step responses; cut-off table.",
        "",
        "Reference: T. Chugh, F. Bruzelius, B. Kulcsar, 'Robust H-infinity position controller "
        "for steering systems' (equation and figure numbers refer to it).",
        "Conventions: frequencies in Hz, magnitudes in dB, phases in degrees; the classical "
        "controller is the ideal PID of eq. (3) with exactly known error derivatives; "
        "cut-off = first fall of |theta_p/theta_p,ref| through -3 dB from 0.1 Hz; margins "
        "with the loop broken at the plant input M_mot; free steering wheel, c_p = 0, unless "
        "stated.",
    ]
    wrapped = "\n".join(textwrap.fill(_pretty(t), 130) if t else "" for t in lines)
    plot_text(wrapped, ax=fig.add_subplot(gs[0]), font_size=10.5)
    notes = [data.alpha1p.sentence(data.system), *data.notes]
    plot_notes([_pretty(n) for n in notes], ax=fig.add_subplot(gs[1]), title="Notes",
               font_size=8.5)
    return fig


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1].rstrip() + "…"


def parameter_page(data: ReportContent) -> Figure:
    """Parameters of eq. (1) against Table I, and the fit quality per channel."""
    pf = data.parameter_file
    preset = parameters_for(data.system)
    caption = ("Table I layout. Value: the identified (or preset) parameter; std. error from "
               "the fit (– for fixed or not given); Table I: the paper's value for the same "
               "system; change = value/Table I - 1.")
    verdict = fit_verdict(pf)
    title = "Parameters of the 2-DOF steering model (eq. 1)"
    if verdict:
        title += " - NOT A RESULT: the fit failed its checks"
    fig = _page(title, caption)
    gs = fig.add_gridspec(2, 1, height_ratios=[1.0, 1.0])
    rows = []
    for name in SteeringParameters.names():
        v = getattr(pf.parameters, name)
        se = pf.stderr.get(name)
        ref = getattr(preset, name)
        rel = "–" if se is None or not math.isfinite(float(se)) else f"{100 * float(se) / v:.2g} %"
        rows.append([name, SteeringParameters.meaning(name), _fmt(v), _fmt(se, 3), rel,
                     _unit(SteeringParameters.unit(name)), _fmt(ref),
                     f"{100 * (v / ref - 1):+.1f} %"])
    plot_table(rows, ["symbol", "description", "value", "std. error", "rel. std. error",
                      "unit", "Table I", "change"],
               col_widths=[0.07, 0.2, 0.1, 0.1, 0.1, 0.1, 0.1, 0.08],
               ax=fig.add_subplot(gs[0]), title=f"{data.system.upper()} parameters")
    fitinfo = dict(pf.fit)
    rmse = fitinfo.get("rmse", {}) or {}
    nrmse = fitinfo.get("nrmse", {}) or {}
    rows2 = []
    for ch in sorted(set(rmse) | set(nrmse)):
        unit = _unit(channel_units(ch))
        rows2.append([ch, _fmt(rmse.get(ch)), unit, _fmt(nrmse.get(ch), 3)])
    band = fitinfo.get("band_hz")
    note = None
    if band:
        note = f"fit band {_fmt(band[0], 3)}–{_fmt(band[1], 3)} Hz"
        if pf.ok is not None:
            note += "; fit checks: passed" if pf.ok else "; " + textwrap.fill(
                _clip(_pretty(verdict or ""), 600), 150)
    if not rows2:
        note = "No fit information in the parameter file (preset or hand-made parameters)."
    plot_table(rows2 or [["–", "–", "–", "–"]], ["channel", "RMSE", "RMSE unit", "NRMSE [-]"],
               col_widths=[0.15, 0.2, 0.3, 0.2], ax=fig.add_subplot(gs[1]),
               title="Fit quality per channel", note=note)
    return fig


def controller_page(data: ReportContent) -> Figure:
    """Table II gains, the margins at J_arm = 0, and the H∞ design (section III-B)."""
    caption = ("Gains: Table II (beta0..beta3 of K_theta(s) = beta3 s^2 + beta2 s + beta1 + "
               "beta0/s, eq. 3; alpha1' static torque feedback, eq. 5; alpha0, alpha1 torque "
               "PI). " + data.alpha1p.sentence(data.system) + " Margins with the loop broken "
               "at the plant input M_mot, J_arm = 0: classical phase and gain margins, and "
               "the balanced disk margin alpha = 1/max(|S - T|/2) with the gain interval and "
               "phase it guarantees together; 1 kHz: the sampled loop (ZOH plant, Euler "
               "controller), – where the ideal PID's d/dt omega_p has no discrete form.")
    fig = _page("Controllers and H-infinity design", caption)
    gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.25])
    rows = gain_rows(data)
    left = fig.add_subfigure(gs[0])
    lg = left.add_gridspec(2, 1, height_ratios=[1.0, 0.8])
    plot_table(rows, ["gain", "value", "unit", "meaning (source)"],
               col_widths=[0.2, 0.14, 0.2, 0.46], ax=left.add_subplot(lg[0]),
               title="Gains (Table II and the α1′ compared)", font_size=8.0)
    plot_table(margin_rows(data), ["controller", "PM\n[deg]", "GM\n[dB]", "disk\nα",
                                   "disk GM\n[dB]", "disk PM\n[deg]", "1 kHz:\nα, disk PM"],
               col_widths=[0.3, 0.085, 0.085, 0.085, 0.13, 0.12, 0.195],
               ax=left.add_subplot(lg[1]), title="Stability margins", font_size=7.5)
    right = fig.add_subplot(gs[1])
    h = data.hinf
    if h is None:
        hrows = [["status", "not available (see notes on the title page)"]]
    else:
        hrows = [
            ["source", h.source or "–"], ["weights", h.weights or "–"],
            ["gamma design", _fmt(h.gamma_design)], ["gamma achieved (recomputed)",
                                                     _fmt(h.gamma_achieved)],
            ["order of K0 (full / reduced)", f"{_fmt(h.order_full)} / {_fmt(h.order)}"],
            ["states of the implementable controller", str(h.controller.order)],
            ["reduction error ||Gc - Gc^a||inf (J_arm = 0.03)",
             _fmt(h.reduction_error) + ("" if h.reduction_error_hz is None
                                        else f" at {_fmt(h.reduction_error_hz, 3)} Hz")],
            ["paper (EPAS / FFb)", "0.0454 at 9.82 Hz / 0.0807 at 2.86 Hz"],
            ["stable over J_arm up to",
             stable_up_to_text(data.locus.stable_up_to) if data.locus_controller == "hinf"
             else "not computed (no H-infinity root locus)"],
        ]
    hrows = [[_pretty(a), _pretty(b)] for a, b in hrows]
    plot_table(hrows, ["H∞ design", "value"], col_widths=[0.55, 0.45], ax=right,
               title="H∞ design (section III-B)")
    return fig


def _disk_gain(m: Any) -> str:
    lo, hi = m.disk_gain_margin_low_db, m.disk_gain_margin_high_db
    if m.disk_margin is None:
        return "–"
    if lo is not None and hi is not None and abs(lo + hi) <= 1e-9 * abs(hi):
        return f"±{hi:.3g}"      # a balanced disk: [1/γ, γ]
    return ("−∞" if lo is None or not math.isfinite(lo) else f"{lo:.3g}") + " / " + (
        "+∞" if hi is None or not math.isfinite(hi) else f"+{hi:.3g}")


def margin_rows(data: ReportContent) -> list[list[str]]:
    """Rows of the margins table: per controller the classical and the disk margins of
    the continuous loop, and the sampled loop's disk margin α and disk phase margin."""
    rows = []
    for k, m in data.margins.items():
        ms = data.sampled_margins.get(k)
        at_1k = "–" if ms is None else \
            f"{_fmt(ms.disk_margin, 3)}, {_fmt(ms.disk_phase_margin_deg, 3)}°"
        rows.append([_pretty(_plain(data.labels[k])), _fmt(m.phase_margin_deg, 3),
                     _fmt(m.gain_margin_db, 3), _fmt(m.disk_margin, 3), _disk_gain(m),
                     _fmt(m.disk_phase_margin_deg, 3), at_1k])
    return rows


#: Units of the gains of Table II.
_GAIN_UNITS = {"beta0": "N·m/(rad·s)", "beta1": "N·m/rad", "beta2": "N·m·s/rad",
               "beta3": "N·m·s²/rad", "alpha0": "1/s", "alpha1": "-", "alpha1p": "-"}
_GAIN_MEANING = {"beta0": "K_θ integral gain (eq. 3)", "beta1": "K_θ proportional gain (eq. 3)",
                 "beta2": "K_θ derivative gain (eq. 3)",
                 "beta3": "K_θ 2nd-derivative gain (eq. 3)",
                 "alpha0": "torque PI integral gain (section II-C)",
                 "alpha1": "torque PI proportional gain (section II-C)",
                 "alpha1p": "static torque feedback (eq. 5) of Table II"}


def gain_rows(data: ReportContent) -> list[list[str]]:
    """Rows of the gains table: Table II, then every α1′ the comparison uses.

    Each static torque feedback of the margins table, the cut-off table and the figures
    (``torque_feedback``: α1′ < 0, ``torque_feedback_pos``: α1′ > 0) has a row with its
    value and where it comes from, so every α1′ printed in the report is listed here:
    the EPAS α1′ > 0 = +0.175 is section IV-B's (Fig. 8a), not Table II's; the FFb
    α1′ < 0 is chosen by Proposition 3.1
    (:func:`sysid.controllers.classical.choose_negative_alpha1p`).
    """
    gains = gains_for(data.system)
    rows = [[_pretty(k), _fmt(v), _GAIN_UNITS.get(k, ""), _GAIN_MEANING.get(k, "")]
            for k, v in gains.items()]
    neg = data.controllers.get("torque_feedback")
    if neg is not None:
        src = {"Table II": "Table II", "given": "given by the user (--alpha1p)",
               "Proposition 3.1": "chosen by Proposition 3.1, see the caption"}.get(
            data.alpha1p.source, data.alpha1p.source)
        rows.append([_pretty("alpha1' < 0"), f"{neg.alpha1p:+.4g}", "-",
                     f"G_c1, negative torque feedback compared ({src})"])
    pos = data.controllers.get("torque_feedback_pos")
    if pos is not None:
        src = ("Table II" if math.isclose(pos.alpha1p, gains.get("alpha1p", math.nan))
               else "section IV-B, Fig. 8a; not in Table II")
        rows.append([_pretty("alpha1' > 0"), f"{pos.alpha1p:+.4g}", "-",
                     f"G_c1, positive torque feedback compared ({src})"])
    return rows


def stable_up_to_text(J_arm: float | None, *, sentence: bool = False) -> str:
    """A ``stable_up_to`` J_arm as printed in the report (one form on every page).

    ``inf`` or None (the CLI's JSON null): stable over the whole swept range,
    J_arm → ∞ included; NaN: unstable already at J_arm = 0; else the value in kg·m².

    >>> stable_up_to_text(float("inf")), stable_up_to_text(0.28)
    ('∞: stable over the whole J_arm range swept (J_arm → ∞ included)', '0.28 kg·m²')
    """
    if J_arm is None or (math.isinf(float(J_arm)) and float(J_arm) > 0):
        text = "∞: stable over the whole J_arm range swept (J_arm → ∞ included)"
        return "stable for every J_arm swept, J_arm → ∞ included" if sentence else text
    if math.isnan(float(J_arm)):
        return "unstable already at J_arm = 0"
    text = f"{_fmt(J_arm)} kg·m²"
    return f"stable up to J_arm = {text}" if sentence else text


def _unit(unit: str) -> str:
    """A unit as printed: ``N*m*s/rad`` -> ``N·m·s/rad``, ``kg*m^2`` -> ``kg·m²``."""
    return unit.replace("^2", "²").replace("*", "·")


def _plain(label: str) -> str:
    """A legend label without TeX markup, for table cells."""
    rep = {"$G_{c_0}$": "G_c0", "$G_{c_1}$": "G_c1", r"$H_\infty$": "H∞",
           r"$G_{c_{1,H_\infty}}$": "G_c1,Hinf", r"$\alpha_1'$": "alpha1'", "$": ""}
    for a, b in rep.items():
        label = label.replace(a, b)
    return label


def fig3_page(data: ReportContent) -> Figure:
    """Fig. 3: relative change of the cut-off over c_p (a) and J_arm (b)."""
    drop = data.fig3_c_p[data.fig3_c_p["cutoff_change_pct"] < -50.0]
    extra = ""
    if len(drop):
        extra = (f" Beyond c_p ~ {drop['c_p'].iloc[0]:.0f} Nm/rad the classical response dips "
                 "below -3 dB at low frequency (the slow integral action against the rack "
                 "stiffness), so its first -3 dB crossing moves to a fraction of a hertz.")
    extra += _fig3_off_scale_note(data)
    caption = (f"Fig. 3. Relative change of the tracking cut-off of the {data.system.upper()} "
               "(a) over the rack coupling stiffness c_p at the theta_p/M_d port (classical "
               "controller) and (b) over the arm inertia J_arm at the theta_s/M_s port, position "
               "control (classical) against torque control (torque PI, M_tb/M_tb,ref). "
               "Cut-off = first -3 dB crossing, relative to the first grid point." + extra)
    fig = _page(f"Fig. 3 - sensitivity of the cut-off ({data.system.upper()})", caption)
    plot_cutoff_change(data.fig3_c_p, data.fig3_J_arm, labels=data.labels,
                       ax=fig.subplots(1, 2))
    return fig


def _fig3_off_scale_note(data: ReportContent) -> str:
    """Caption sentences for Fig. 3b's off-scale points and unstable loops."""
    out = ""
    df = data.fig3_J_arm
    for key in dict.fromkeys(df["controller"]):
        rows = df[df["controller"] == key]
        name = _plain(data.labels.get(key, key)) if key != "torque_pi" else "torque PI"
        stable = rows["stable"].to_numpy(bool)
        y = np.where(stable, rows["cutoff_change_pct"].to_numpy(float), np.nan)
        far = np.abs(y) > CUTOFF_CHANGE_LIMIT_PCT
        if far.any():
            J = rows["J_arm"].to_numpy(float)[far]
            out += (f" Triangles on the top edge: the {name}'s cut-off is off scale from "
                    f"J_arm = {J[0]:g} kg m^2 (up to {np.nanmax(np.abs(y)):+.0f} %): the first "
                    "-3 dB crossing jumps past the torsion resonance while the loop nears "
                    "instability, a jump of the definition, not a faster loop.")
        if (~stable).any():
            out += (f" Cross and dotted line: the {name} loop is unstable from J_arm = "
                    f"{rows['J_arm'].to_numpy(float)[~stable][0]:g} kg m^2 (not drawn beyond).")
    return out


def fig5_page(data: ReportContent) -> Figure:
    """Fig. 5: closed-loop responses of eq. (17) with the H∞ targets (inverse weights)."""
    wname = (data.hinf.weights if data.hinf is not None else "") or "paper (Table IV)"
    caption = ("Fig. 5. Closed-loop responses per unit reference, eq. (17), with the classical "
               "law (eq. 3) and the static torque feedback (eq. 5); grey dashed: the H-infinity "
               f"targets = inverse weights 1/W_zd, 1/W_z1, 1/|W_z2| of the weight set '{wname}'"
               " (Appendix C). Magnitudes in dB of the units on each axis.")
    fig = _page(f"Fig. 5 - closed-loop responses and H-infinity targets "
                    f"({data.system.upper()})", caption)
    plot_closed_loop_targets(data.freq_hz, data.closed_loop, data.targets or None,
                             title=data.system.upper(), labels=data.labels,
                             ax=fig.subplots(1, 3))
    return fig


def fig6_page(data: ReportContent) -> Figure:
    """Fig. 6: root locus over J_arm (eq. 19, Remark 3.2) and the loop gains L0, L1."""
    loc, hinf = data.locus, data.locus_controller == "hinf"
    poles = np.sort_complex(loc.eigenvalues)  # branches by real, then imaginary part
    who = "H-infinity" if hinf else "classical (no H-infinity design given)"
    up = stable_up_to_text(loc.stable_up_to, sentence=True)
    caption = (f"Fig. 6. (a) Closed-loop eigenvalues of the {who} loop, i.e. the poles of the "
               "driver port d(omega_s)/dt / M_s, while J_arm grows from 0 to "
               f"{'infinity' if np.isinf(loc.J_arm).any() else _fmt(loc.J_arm[-1]) + ' kg m^2'}"
               f" (eq. 19, Remark 3.2): {up}; colour = log10 J_arm. (b) Driver-uncoupled loop "
               "gains (J_arm = 0): L0 = K_theta G23 (classical), L1 = L0 Delta (static torque "
               "feedback) and L1,Hinf.")
    fig = _page(f"Fig. 6 - robustness over J_arm ({data.system.upper()})", caption)
    gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.0])
    finite = poles[np.isfinite(poles)]
    # zoom on the modes of the tracking band (|λ| below 2π·15 Hz): the steering-wheel pair
    slow = np.abs(finite[np.abs(finite) < 2 * np.pi * 15.0])
    lim = float(max(1.2 * slow.max(), 10.0)) if slow.size else 100.0
    plot_root_locus(loc.J_arm, poles, title=f"(a) {data.system.upper()} root locus, "
                    f"{'H∞' if hinf else 'classical'}",
                    xlim=(-lim, 0.1 * lim), ylim=(-lim, lim), ax=fig.add_subplot(gs[0]))
    right = fig.add_subfigure(gs[1])
    plot_loop_gains(data.freq_hz, data.loop_gains, title=f"(b) {data.system.upper()} loop gains",
                    ax=right.subplots(2, 1, sharex=True))
    return fig


def fig8_page(data: ReportContent) -> Figure:
    """Fig. 8: tracking θp/θp,ref, model and (where logged) measured."""
    meas = ("Dots: FRF measured from the closed-loop log(s) ("
            + ", ".join(sorted(data.measured)) + f"; within the sweep band, coherence ≥ "
            f"{MIN_COHERENCE:g}); dotted: the model with the controller as it ran in the log "
            "(named in the notes on the title page), where it differs." if data.measured else
            "No closed-loop log was given: model prediction only.")
    caption = ("Fig. 8. Tracking theta_p/theta_p,ref of the identified model with the classical "
               "controller (G_c0), static torque feedback with alpha1' < 0 and > 0 (G_c1) and "
               "the H-infinity controller (G_c1,Hinf), J_arm = 0. The ideal classical PID's "
               "beta3 s^2 feedforward makes |theta_p/theta_p,ref| level off at high frequency. "
               + meas)
    fig = _page(f"Fig. 8 - tracking ({data.system.upper()})", caption)
    plot_tracking(data.freq_hz, data.tracking, data.measured or None,
                  title=f"{data.system.upper()} tracking", labels=data.labels,
                  min_coherence=MIN_COHERENCE,
                  ax=fig.subplots(2, 1, sharex=True, height_ratios=[1.4, 1.0]))
    return fig


def fig9_page(data: ReportContent) -> Figure:
    """Fig. 9: cut-off over J_arm, and unit-step responses at two arm inertias."""
    caption = (f"Fig. 9. (a) Tracking cut-off over J_arm of the {data.system.upper()} per "
               "controller (unstable loops left out, crosses mark the first unstable J_arm). "
               f"(b), (c) Unit-step responses theta_p/theta_p,ref at J_arm = 0 and "
               f"{data.options.step_J_arm:g} kg m^2 (simulation, free steering wheel). "
               + data.alpha1p.sentence(data.system))
    fig = _page(f"Fig. 9 - performance over J_arm ({data.system.upper()})", caption)
    gs = fig.add_gridspec(2, 2, height_ratios=[1.0, 1.0])
    plot_cutoff_vs_arm_inertia(data.sweep_J_arm, title=f"(a) {data.system.upper()} cut-off "
                               "frequency over $J_{arm}$", labels=data.labels,
                               ax=fig.add_subplot(gs[0, :]))
    for k, (j, steps) in enumerate(data.steps.items()):
        plot_step_responses(steps, title=f"({'bc'[k]}) step response, $J_{{arm}}$ = {j:g} "
                            "kg m$^2$", labels={kk: _short(v) for kk, v in data.labels.items()},
                            ax=fig.add_subplot(gs[1, k]))
    return fig


def _short_name(key: str, ctrl: Any) -> str:
    """A column header naming a controller in a few characters."""
    if isinstance(ctrl, StaticTorqueFeedback):
        return f"torque fb. α1′ = {ctrl.alpha1p:+.4g}"
    return {"classical": "classical", "hinf": "H∞", "hinf_full": "H∞ full"}.get(key, key)


def _short(label: str) -> str:
    return label.replace("static torque feedback", "torque fb.")


def cutoff_table_page(data: ReportContent) -> Figure:
    """The cut-off, peak and phase margin per controller and J_arm (a table)."""
    caption = ("Tracking cut-off f_c (first -3 dB crossing of |theta_p/theta_p,ref| from "
               "0.1 Hz) with its ratio to the classical controller at the same J_arm, the "
               "resonant peak of |theta_p/theta_p,ref|, and the phase margin at the plant input, "
               "per controller (columns) and arm inertia (rows); 'unstable' where the closed "
               "loop is unstable, – where a value does not exist.")
    fig = _page(f"Cut-off frequencies over J_arm ({data.system.upper()})", caption)
    keys = list(dict.fromkeys(r["controller"] for r in data.cutoff_table))
    J = sorted({float(r["J_arm"]) for r in data.cutoff_table})
    by = {(r["controller"], float(r["J_arm"])): r for r in data.cutoff_table}
    header = [_pretty("J_arm [kg m^2]")] + [_short_name(k, data.controllers.get(k))
                                             for k in keys]

    def cell(k: str, j: float, what: str) -> str:
        r = by.get((k, j))
        if r is None:
            return "–"
        if not r["stable"]:
            return "unstable"
        if what == "cutoff":
            base = by.get(("classical", j))
            txt = _fmt(r["cutoff_hz"], 4)
            if k != "classical" and base is not None and base["stable"] and math.isfinite(
                    base["cutoff_hz"]) and math.isfinite(r["cutoff_hz"]):
                txt += f"  ({r['cutoff_hz'] / base['cutoff_hz']:.2f}×)"
            return txt
        if what == "peak":
            return _fmt(r["peak_db"], 3)
        return _fmt(r["phase_margin_deg"], 3)

    gs = fig.add_gridspec(3, 1, height_ratios=[1.0, 1.0, 1.0])
    widths = [0.12] + [0.88 / len(keys)] * len(keys)
    for row, (what, title) in enumerate((("cutoff", "tracking cut-off f_c [Hz] (ratio to "
                                                     "classical)"),
                                         ("peak", "resonant peak [dB]"),
                                         ("pm", "phase margin at the plant input [deg]"))):
        rows = [[_fmt(j, 3)] + [cell(k, j, what) for k in keys] for j in J]
        plot_table(rows, header, col_widths=widths, font_size=8.0, title=title,
                   ax=fig.add_subplot(gs[row]))
    return fig


def robustness_pages(data: ReportContent) -> list[Figure]:
    """The controllers on plants sampled from the fit's uncertainty: the banded cut-off and
    the probability of instability over J_arm, and a table per controller (no page without
    a fitted uncertainty)."""
    res = data.sampled
    if res is None:
        return []
    d = res.distribution
    rel = ", ".join(f"{n} {100 * v:.2g} %" for n, v in d.relative_stderr().items())
    caption = (f"Every controller (designed on the nominal plant) on {len(res.samples)} plants "
               f"drawn from the {d.source} (log-normal around the fitted values, seed "
               f"{res.samples.seed}; relative standard deviations {rel}). Top: median and "
               "5-95 % of the cut-off of the stable samples over J_arm (dashed: the nominal "
               "plant); below: the fraction of samples whose loop is unstable. Table: per "
               "controller the nominal cut-off and the sampled median [5 %, 95 %] at J_arm = 0, "
               "and the probability of instability at each J_arm.")
    if data.robust_hinf is not None:
        caption += " " + robust_design_sentence(data.robust_hinf)
    fig = _page(f"Robustness over the fitted uncertainty ({data.system.upper()})", caption)
    gs = fig.add_gridspec(2, 1, height_ratios=[1.6, 1.0])
    sub = gs[0].subgridspec(2, 1, height_ratios=[1.6, 1.0], hspace=0.08)
    ax_top = fig.add_subplot(sub[0])
    ax_bot = fig.add_subplot(sub[1], sharex=ax_top)
    from sysid.plots.robustness import plot_sampled_cutoff

    plot_sampled_cutoff(res.table, res.nominal, labels=data.labels, ax=(ax_top, ax_bot))
    summ = res.summary
    J = sorted(summ["J_arm"].unique())
    shown = [j for j in J if j in (0.0, 0.03, 0.057, 0.1)] or J[:4]
    header = ["controller", _pretty("f_c nominal [Hz]"), _pretty("f_c sampled [Hz]")] + [
        f"P(unstable), {j:g}" for j in shown]
    rows = []
    for key in dict.fromkeys(summ["controller"]):
        r0 = summ[(summ.controller == key) & (summ.J_arm == J[0])].iloc[0]
        spread = (f"{_fmt(r0['cutoff_hz_median'], 3)} [{_fmt(r0['cutoff_hz_q05'], 3)}, "
                  f"{_fmt(r0['cutoff_hz_q95'], 3)}]")
        cells = [_short(data.labels.get(key, key)), _fmt(r0["cutoff_hz_nominal"], 3), spread]
        for j in shown:
            p = float(summ[(summ.controller == key) & (summ.J_arm == j)]["p_unstable"].iloc[0])
            cells.append(f"{100 * p:.1f} %")
        rows.append(cells)
    widths = [0.3, 0.13, 0.21] + [0.36 / len(shown)] * len(shown)
    plot_table(rows, header, col_widths=widths, font_size=7.5,
               title=_pretty(f"cut-off at J_arm = {J[0]:g} kg m^2; probability of instability "
                             "at J_arm = " + ", ".join(f"{j:g}" for j in shown) + " kg m^2"),
               ax=fig.add_subplot(gs[1]))
    return [fig]


def robust_design_sentence(cf: Any) -> str:
    """What the robust H∞ design was designed on and how it was verified, in words."""
    info = dict(getattr(cf, "robust", None) or {})
    if not info:
        return "The robust H∞ design is shown beside the nominal one."
    return (f"The robust H∞ design was designed on {info.get('design_plants', '?')} plants "
            f"(nominal and ±{info.get('sigma', '?')}σ of the fit) and verified stable on "
            f"{info.get('verified_stable', '?')} of {info.get('verified_samples', '?')} fresh "
            "samples.")


def fit_pages(data: ReportContent) -> list[Figure]:
    """Fig. 2: measured against model FRFs of the fit (:func:`sysid.plots.fit.plot_fit`).

    Returns
    -------
    list of Figure
        One page, or none when the content holds no fit.
    """
    if data.fit is None:
        return []
    caption = ("Fig. 2. Measured (dots) against model (line) frequency responses of the fitted "
               "channels, magnitude, phase and coherence (section II-B).")
    caption += (" Shaded: the model's 95 % confidence band from the parameter covariance "
                "(linearized) and, lighter, the measured FRF's random-error bounds.")
    title = f"Fig. 2 - identification ({data.system.upper()})"
    if not data.fit.ok:
        title += " - NOT A RESULT"
        caption += " NOT A RESULT - the fit failed its checks: " + _clip(
            "; ".join(data.fit.reasons), 300)
    fig = _page(title, caption)
    plot_fit(data.fit, fig=fig, title="")
    return [fig]


def validation_pages(data: ReportContent) -> list[Figure]:
    """The model against logs in the time domain, one page per log
    (:func:`sysid.plots.validation.plot_validation`); none without validations."""
    pages = []
    for v in data.validations:
        verdict = "adequate" if v.adequate else ("nonlinear" if v.nonlinear else "not adequate")
        caption = (f"The fitted model simulated from the log ({v.mode.replace('_', ' ')}) "
                   "against the measured outputs, the residual, and its prewhitened "
                   f"cross-correlation with {v.excitation} with the 1 % bound. Verdict: "
                   f"{verdict}.")
        if v.findings:
            caption += " " + _clip("; ".join(v.findings), 400)
        fig = _page(f"Validation - {Path(v.file).name}", caption)
        plot_validation(v, fig=fig, title="")
        pages.append(fig)
    return pages


#: The page functions of the report, in order (each returns a figure or a list of them).
PAGES: tuple[Callable[[ReportContent], Figure | list[Figure]], ...] = (
    title_page, parameter_page, fit_pages, validation_pages, controller_page, fig3_page,
    fig5_page, fig6_page, fig8_page, fig9_page, cutoff_table_page, robustness_pages)


def report_pdf_bytes(data: ReportContent) -> tuple[bytes, list[str]]:
    """The report as PDF bytes, and the page titles.

    The PDF carries fixed metadata (no creation or modification date, fixed producer),
    so two renderings of the same content give the same bytes.

    Parameters
    ----------
    data : ReportContent
        From :func:`sysid.report.compute_report`.

    Returns
    -------
    (bytes, list of str)

    Examples
    --------
    >>> from sysid.io.paramfile import ParameterFile
    >>> from sysid.report import ReportOptions, compute_report
    >>> from sysid.system.presets import EPAS
    >>> quick = ReportOptions(J_arm=(0.0,), table_J_arm=(0.0,), c_p=(0.0, 50.0),
    ...                       fig3_J_arm=(0.0, 0.1), locus_J_arm=(0.0, 0.1), date="-")
    >>> pdf, titles = report_pdf_bytes(compute_report(ParameterFile("epas", EPAS),
    ...                                               options=quick))
    >>> pdf[:4], len(titles)
    (b'%PDF', 9)
    """
    meta = {"Title": f"{data.options.title} ({data.system.upper()})",
            "Author": "steering-sysid", "Subject": "system identification and control report",
            "Creator": f"steering-sysid {__version__}", "Producer": "steering-sysid (matplotlib)",
            "CreationDate": None, "ModDate": None}
    return pdf_bytes([lambda b=b: b(data) for b in PAGES], meta)


def write_report_pdf(data: ReportContent, path: str | os.PathLike) -> list[str]:
    """Draw ``data`` into a multi-page PDF at ``path``, written atomically.

    Parameters
    ----------
    data : ReportContent
    path : path-like

    Returns
    -------
    list of str
        The page titles, in order.
    """
    pdf, titles = report_pdf_bytes(data)
    write_bytes(path, pdf)
    return titles
