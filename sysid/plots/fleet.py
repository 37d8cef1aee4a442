"""The population view of a batch of fits: distributions, control charts, failure and
outlier tables, and the fleet report's PDF pages.

The figure functions take the table of ``sysid batch`` (one row per log, see
:mod:`sysid.report.fleet`) and optional limits (:class:`~sysid.fleet.limits.Limits`, the
batch's, or the parsed TOML dict) and return a :class:`~sysid.plots.Drawn` (``.fig`` is the
figure); what fails and the robust bands are computed by :mod:`sysid.report.fleet`,
never here. A table that mixes systems is refused (select one with
:func:`sysid.report.fleet.select_system`).

=================================  ==================================================
function                           draws
=================================  ==================================================
:func:`parameter_histograms`       one histogram per fitted parameter (ok rows), limits
:func:`control_chart`              a parameter over production order / start time
:func:`failures_table`             the rows that did not pass, with the first reason
:func:`outliers_table`             the rows flagged as outliers, with robust z-scores
:func:`write_fleet_pdf`            the fleet report (:data:`FLEET_PAGES`), atomically
=================================  ==================================================
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from sysid import __version__
from sysid.errors import ParameterError
from sysid.fleet.limits import OUTLIER_THRESHOLD, ROBUST_Z_FACTOR, Limits
from sysid.io.atomic import write_bytes
from sysid.plots._drawn import Drawn, resolve_axes
from sysid.plots.pages import page, pdf_bytes
from sysid.plots.tables import plot_notes, plot_table
from sysid.report.fleet import (
    FLEET_PARAMETERS,
    FleetContent,
    chart_x,
    check_fleet_table,
    failure_rows,
    fitted_parameters,
    fleet_system,
    limits_from,
    outlier_population,
    outlier_rows,
    robust_band,
    row_verdicts,
)
from sysid.system.parameters import SteeringParameters

__all__ = ["FLEET_PAGES", "ROWS_PER_PAGE", "control_chart", "failures_table",
           "fleet_chart_pages", "fleet_failure_pages", "fleet_histogram_page",
           "fleet_outlier_pages", "fleet_pdf_bytes", "fleet_title_page", "highlight_masks",
           "outliers_table", "parameter_histograms", "write_fleet_pdf"]

#: Table rows per page of the failures and outliers tables.
ROWS_PER_PAGE = 22
_OK = "#1f77b4"
_FAIL = "#d62728"
_OUTLIER = "#ff7f0e"
_NOMINAL = "#2ca02c"
_Limits = Limits | Mapping[str, Any] | None
#: The legend/caption text of the outlier band (the batch's rule, flag_outliers).
_BAND = f"median ± {OUTLIER_THRESHOLD:g}/{ROBUST_Z_FACTOR}·MAD"


def _unit(name: str) -> str:
    u = SteeringParameters.unit(name)
    return u.replace("^2", "²").replace("*", "·")


def _g(x: Any, digits: int = 4) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "–" if x is None else str(x)
    return f"{v:.{digits}g}" if math.isfinite(v) else "–"


def _prepare(table: pd.DataFrame, limits: _Limits):
    """(checked table, limits, verdicts) of one system."""
    t = check_fleet_table(table)
    fleet_system(t)
    lim = limits_from(limits)
    return t, lim, row_verdicts(t, lim)


def highlight_masks(table: pd.DataFrame, parameter: str, limits: _Limits = None
                    ) -> dict[str, np.ndarray]:
    """Which rows of the (checked, ``order``-sorted) table the figures of ``parameter``
    mark.

    Returns
    -------
    dict of bool arrays
        ``points``: ok rows with a finite value (drawn); ``failing``: of those, the rows
        that fail on ``parameter``; ``failing_other``: the rows that fail on something
        else only; ``outliers``: the outlier rows naming ``parameter`` in
        ``outlier_params`` (or naming none); ``not_fitted``: rows whose fit failed or
        that are error rows.
    """
    t, _, v = _prepare(table, limits)
    return _masks(t, v, parameter)


def _masks(t: pd.DataFrame, v: pd.DataFrame, parameter: str) -> dict[str, np.ndarray]:
    """:func:`highlight_masks` of a checked table and its verdicts."""
    if parameter not in FLEET_PARAMETERS:
        raise ParameterError(f"unknown parameter {parameter!r}; expected one of "
                             f"{', '.join(FLEET_PARAMETERS)}")
    ok = np.array([o is True for o in t["ok"]])
    points = ok & np.isfinite(t[parameter].to_numpy(float))
    fails_p = np.array([parameter in f for f in v["failing"]], dtype=bool)
    fails = np.array([p is False for p in v["pass"]], dtype=bool)
    named = [tuple(s.strip() for s in str(o).split(",") if s.strip())
             for o in t["outlier_params"]]
    out = t["outlier"].to_numpy(bool) & np.array([not n or parameter in n for n in named])
    return {"points": points, "failing": points & fails_p,
            "failing_other": points & fails & ~fails_p, "outliers": points & out,
            "not_fitted": ~ok}


def _no_data(fig, ax, text: str) -> Drawn:
    fig, axes = resolve_axes(ax, (1, 1), fig=fig, size=(8.0, 3.0))
    a = axes[0, 0]
    a.set_axis_off()
    t = a.text(0.5, 0.5, text, transform=a.transAxes, ha="center", va="center", fontsize=11)
    return Drawn(fig, axes, {"message": [t]})


def parameter_histograms(table: pd.DataFrame, limits: _Limits = None, *, fig=None) -> Drawn:
    """One histogram per fitted parameter over the ok rows, with limits and marks.

    Per panel: the histogram of the ok rows' values (counts of units); the nominal value
    (green dotted) and nominal ± tolerance (red dashed) where ``limits`` give them;
    ticks on the axis for the units out of this parameter's limit (red) and the
    outliers on it (orange triangles); the number of failed fits and error rows, which
    have no value and are not in the histogram.

    Parameters
    ----------
    table : pandas.DataFrame
        A ``sysid batch`` table of one system.
    limits : Limits or mapping, optional
    fig : Figure, optional
        Drawn into (its whole area); default a new figure.

    Returns
    -------
    Drawn
        ``axes`` (n_rows, n_cols); ``lines`` per parameter ``p``: ``"p:hist"`` (the bars),
        ``"p:nominal"``, ``"p:limits"`` (lower, upper), ``"p:failing"``, ``"p:outliers"``;
        ``"message"`` instead when no row was fitted.

    Raises
    ------
    ParameterError
        A malformed table or one that mixes systems.
    """
    t, lim, v = _prepare(table, limits)
    params = fitted_parameters(t)
    n_failed = int(sum(o is False for o in t["ok"]))
    n_err = int(sum(o is None for o in t["ok"]))
    if not params:
        return _no_data(fig, None, f"No successful fit among the {len(t)} logs "
                                   f"({n_failed} failed their checks, {n_err} errors): "
                                   "no distribution to draw.")
    n_cols = len(params) if len(params) <= 3 else (3 if len(params) in (5, 6) else 4)
    n_rows = math.ceil(len(params) / n_cols)
    fig, axes = resolve_axes(None, (n_rows, n_cols), fig=fig, sharex=False,
                             size=(3.0 * n_cols, 2.6 * n_rows))
    lines: dict[str, list] = {}
    flat = list(axes.ravel())
    for ax, p in zip(flat, params, strict=False):
        m = _masks(t, v, p)
        x = t[p].to_numpy(float)[m["points"]]
        edges = _bin_edges(x)
        _, _, bars = ax.hist(x, bins=edges, color=_OK, alpha=0.8, edgecolor="white",
                             linewidth=0.5)
        lines[f"{p}:hist"] = list(bars)
        lo_x, hi_x = float(x.min()), float(x.max())
        pl = lim.parameters.get(p) if lim is not None else None
        if pl is not None:
            lines[f"{p}:nominal"] = [ax.axvline(pl.nominal, color=_NOMINAL, ls=":", lw=1.5)]
            lines[f"{p}:limits"] = [ax.axvline(b, color=_FAIL, ls="--", lw=1.2)
                                    for b in (pl.lo, pl.hi)]
            lo_x, hi_x = min(lo_x, pl.lo), max(hi_x, pl.hi)
        pad = 0.06 * (hi_x - lo_x) or 0.05 * abs(hi_x) or 1.0
        ax.set_xlim(lo_x - pad, hi_x + pad)
        rug = ax.get_xaxis_transform()
        # ticks on the axis are drawn unclipped, but only when there are some: an empty
        # unclipped line has its bounding box at the figure origin (the layout collapses)
        vals = t[p].to_numpy(float)
        lines[f"{p}:failing"] = ax.plot(vals[m["failing"]], np.full(m["failing"].sum(), 0.0),
                                        ls="none", marker="|", ms=14, mew=2.0, color=_FAIL,
                                        transform=rug, clip_on=not m["failing"].any())
        lines[f"{p}:outliers"] = ax.plot(vals[m["outliers"]],
                                         np.full(m["outliers"].sum(), 0.04), ls="none",
                                         marker="^", ms=6, color=_OUTLIER, mec="k", mew=0.4,
                                         transform=rug, clip_on=not m["outliers"].any())
        note = f"n = {x.size}"
        if n_failed or n_err:
            note += f"\nnot drawn: {n_failed} failed, {n_err} errors"
        ax.text(0.98, 0.97, note, transform=ax.transAxes, ha="right", va="top", fontsize=7,
                color="0.25", bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1.0})
        ax.set_title(f"{p}: {SteeringParameters.meaning(p)}", fontsize=9)
        ax.set_xlabel(f"{p} [{_unit(p)}]")
        ax.set_ylabel("units")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
        ax.xaxis.set_major_locator(MaxNLocator(5))
    handles = [Line2D([], [], color=_OK, lw=6, alpha=0.8, label="ok fits"),
               Line2D([], [], color=_FAIL, ls="none", marker="|", ms=10, mew=2,
                      label="out of this limit"),
               Line2D([], [], color=_OUTLIER, ls="none", marker="^", mec="k", mew=0.4,
                      label="outlier on it (batch)")]
    if lim is not None and lim.parameters:
        handles[1:1] = [Line2D([], [], color=_NOMINAL, ls=":", lw=1.5, label="nominal"),
                        Line2D([], [], color=_FAIL, ls="--", lw=1.2,
                               label="nominal ± tolerance")]
    for ax in flat[len(params):]:
        ax.set_axis_off()
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               frameon=False, fontsize=8)
    return Drawn(fig, axes, lines)


def _bin_edges(x: np.ndarray, max_bins: int = 80) -> np.ndarray:
    """Histogram edges over the whole range of ``x``, as wide as the bulk needs.

    The width is the Freedman-Diaconis width of the values within median ± 5 robust
    standard deviations (so one far outlier does not merge the bulk into one bar),
    widened to at most ``max_bins`` bins over the full range and at least 5.
    """
    band = robust_band(x, k=5.0)
    bulk = x[(x >= band.lo) & (x <= band.hi)] if band.mad > 0 else x
    span = float(x.max() - x.min())
    if span == 0 or bulk.size < 2:
        return np.histogram_bin_edges(x, bins=5)
    q75, q25 = np.percentile(bulk, [75, 25])
    width = 2.0 * (q75 - q25) / bulk.size ** (1 / 3) or span / 10
    n = int(np.clip(math.ceil(span / width), 5, max_bins))
    return np.histogram_bin_edges(x, bins=n)


def control_chart(table: pd.DataFrame, parameter: str, limits: _Limits = None, *,
                  ax=None) -> Drawn:
    """A parameter over the production order (or the start time, when every row has one).

    Dots with ±1 standard-error bars (``<parameter>_se``) for the ok rows; the median
    (black) and the batch's outlier bounds median ± 3.5/0.6745·MAD (grey dashed: a robust
    z-score 0.6745·(x − median)/MAD beyond ±3.5, :func:`sysid.fleet.limits.flag_outliers`)
    over the fitted rows (:func:`sysid.report.fleet.outlier_population`,
    :func:`sysid.report.fleet.robust_band`); nominal (green dotted) and nominal ±
    tolerance (red dash-dot) from ``limits``; units out of this parameter's limit
    filled red, units failing on something else ringed red, outliers on this parameter
    ringed orange; failed fits and error rows (no value) as grey crosses on the bottom
    edge.

    Parameters
    ----------
    table : pandas.DataFrame
        A ``sysid batch`` table of one system.
    parameter : str
        A :class:`~sysid.system.parameters.SteeringParameters` field.
    limits : Limits or mapping, optional
    ax : Axes, optional

    Returns
    -------
    Drawn
        ``lines``: ``"points"`` (the dots), ``"median"``, ``"mad_band"`` (lower, upper),
        ``"nominal"``, ``"limits"`` (lower, upper; with limits), ``"failing"``,
        ``"failing_other"``, ``"outliers"``, ``"not_fitted"`` (PathCollections and
        Line2D); ``"message"`` instead when no ok row has a value.

    Raises
    ------
    ParameterError
        A malformed table, one that mixes systems, an unknown parameter.
    """
    t, lim, v = _prepare(table, limits)
    m = _masks(t, v, parameter)
    if not m["points"].any():
        return _no_data(None, ax, f"{parameter}: no ok row has a value (not fitted).")
    fig, axes = resolve_axes(ax, (1, 1), size=(10.0, 4.0))
    a = axes[0, 0]
    kind, x_s = chart_x(t)
    if kind == "start_time":
        x = (x_s * 1e3).round().astype(np.int64).astype("datetime64[ms]")
        a.set_xlabel("start time (UTC)")
    else:
        x = x_s
        a.set_xlabel("production order")
    y = t[parameter].to_numpy(float)
    se = t[f"{parameter}_se"].to_numpy(float)
    pts = m["points"]
    band = robust_band(y[outlier_population(t)])
    lines: dict[str, list] = {}
    eb = a.errorbar(x[pts], y[pts], yerr=np.where(np.isfinite(se[pts]), se[pts], 0.0),
                    ls="none", marker="o", ms=3.5, color=_OK, ecolor="#9ab8d8", elinewidth=0.8,
                    capsize=0, label="ok fit (±1 std. error)", zorder=3)
    lines["points"] = [eb.lines[0]]
    lines["median"] = [a.axhline(band.median, color="k", lw=1.2,
                                 label=f"median {_g(band.median)}")]
    lines["mad_band"] = [a.axhline(b, color="0.45", ls="--", lw=1.0) for b in (band.lo, band.hi)]
    lines["mad_band"][0].set_label(f"outlier bounds {_BAND}")
    pl = lim.parameters.get(parameter) if lim is not None else None
    if pl is not None:
        lines["nominal"] = [a.axhline(pl.nominal, color=_NOMINAL, ls=":", lw=1.5,
                                      label=f"nominal {_g(pl.nominal)}")]
        lines["limits"] = [a.axhline(b, color=_FAIL, ls="-.", lw=1.2) for b in (pl.lo, pl.hi)]
        lines["limits"][0].set_label(f"limits {_g(pl.lo)} … {_g(pl.hi)}")
    lines["failing"] = [a.scatter(x[m["failing"]], y[m["failing"]], s=36, color=_FAIL,
                                  zorder=4, label=f"out of the {parameter} limit")]
    lines["failing_other"] = [a.scatter(x[m["failing_other"]], y[m["failing_other"]], s=70,
                                        facecolors="none", edgecolors=_FAIL, linewidths=1.2,
                                        zorder=4, label="fails on another check")]
    lines["outliers"] = [a.scatter(x[m["outliers"]], y[m["outliers"]], s=130,
                                   facecolors="none", edgecolors=_OUTLIER, linewidths=1.6,
                                   zorder=4, label=f"outlier on {parameter} (batch)")]
    lines["not_fitted"] = [a.scatter(x[m["not_fitted"]], np.full(m["not_fitted"].sum(), 0.02),
                                     marker="x", s=30, color="0.4",
                                     transform=a.get_xaxis_transform(),
                                     clip_on=not m["not_fitted"].any(),
                                     zorder=4, label="failed fit / error (no value)")]
    for key in ("failing", "failing_other", "outliers", "not_fitted"):
        if not m[key].any():  # nothing of the kind: not in the legend
            lines[key][0].set_label(f"_{lines[key][0].get_label()}")
    a.set_ylabel(f"{parameter} [{_unit(parameter)}]")
    a.set_title(f"{parameter}: {SteeringParameters.meaning(parameter)}", loc="left")
    a.grid(True, alpha=0.3)
    a.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)
    a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return Drawn(fig, axes, lines)


def _file_names(files: pd.Series, all_files: pd.Series) -> list[str]:
    """File names as printed: the base name, the path as given when names repeat."""
    names = [Path(f).name for f in all_files]
    unique = len(set(names)) == len(names)
    return [Path(f).name if unique else str(f) for f in files]


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1].rstrip() + "…"


def failures_table(table: pd.DataFrame, limits: _Limits = None, *, start: int = 0,
                   max_rows: int | None = None, ax=None) -> Drawn:
    """The rows that did not pass (:func:`sysid.report.fleet.failure_rows`) as a table.

    Columns: order, file, result (error / fit failed / out of limits), what fails and
    the first reason (with the number of further reasons). ``start``/``max_rows``
    select a page of rows.

    Returns
    -------
    Drawn
        ``lines["table"]``: the matplotlib Table; ``lines["rows"]``: [the cell rows].
    """
    t, lim, _ = _prepare(table, limits)
    f = failure_rows(t, lim)
    stop = None if max_rows is None else start + max_rows
    f = f.iloc[start:stop]
    names = _file_names(f["file"], t["file"])
    rows = []
    for name, r in zip(names, f.to_dict("records"), strict=True):
        why = r["reason"] + (f" (+{r['n_reasons'] - 1} more)" if r["n_reasons"] > 1 else "")
        why = why.replace("*m^2", "·m²").replace("*", "·") if r["kind"] != "error" else why
        rows.append([str(r["order"]), name, r["kind"], r["failing"] or r["error_type"] or "",
                     _clip(why, 160)])
    if not rows:
        rows = [["–", "none", "", "", "every log was fitted" + (" and passed" if lim else "")]]
    d = plot_table(rows, ["order", "file", "result", "fails / error type", "first reason"],
                   col_widths=[0.06, 0.22, 0.1, 0.16, 0.46], font_size=8.0, ax=ax)
    return Drawn(d.fig, d.axes, {**d.lines, "rows": [rows]})


def outliers_table(table: pd.DataFrame, *, start: int = 0, max_rows: int | None = None,
                   ax=None) -> Drawn:
    """The rows flagged as outliers (:func:`sysid.report.fleet.outlier_rows`) as a table.

    Columns: order, file, fit ok, the parameters named, their values and robust
    z-scores 0.6745·(value − median)/MAD over the fitted rows (the batch's, flagged beyond
    ±3.5).

    Returns
    -------
    Drawn
        ``lines["table"]``: the matplotlib Table; ``lines["rows"]``: [the cell rows].
    """
    t = check_fleet_table(table)
    fleet_system(t)
    o = outlier_rows(t)
    stop = None if max_rows is None else start + max_rows
    o = o.iloc[start:stop]
    names = _file_names(o["file"], t["file"])
    ok_text = {True: "yes", False: "no", None: "error"}
    rows = [[str(r["order"]), name, ok_text[r["ok"]], r["outlier_params"] or "–",
             _clip(r["detail"] or "–", 200)]
            for name, r in zip(names, o.to_dict("records"), strict=True)]
    if not rows:
        rows = [["–", "none", "", "", "no unit was flagged as an outlier"]]
    d = plot_table(rows, ["order", "file", "fit ok", "outlier in", "value (robust z)"],
                   col_widths=[0.06, 0.22, 0.07, 0.17, 0.48], font_size=8.0, ax=ax)
    return Drawn(d.fig, d.axes, {**d.lines, "rows": [rows]})


# --- the pages of the fleet report ----------------------------------------------------

def _sys(content: FleetContent) -> str:
    return (content.system or "system unknown").upper()


def _count(n: int | None, total: int) -> str:
    if n is None:
        return "–"
    return f"{n}  ({100.0 * n / total:.0f} %)" if total else str(n)


def fleet_title_page(content: FleetContent) -> Figure:
    """Counts (logs, ok, failed, errors, pass/fail, outliers), system, time span, sources,
    a per-parameter summary, and the notes."""
    c = content.counts
    n = c["logs"]
    fig = page(f"Fleet report - {_sys(content)}, {n} logs",
               "Counts over the rows of the batch table. ok: the fit passed its own checks; "
               "failed: it ran but failed them; error: the log could not be fitted. "
               "pass/fail against the limits (nominal ± tolerance, max NRMSE); "
               "outliers as flagged by the batch (its outlier column): robust z = "
               f"{ROBUST_Z_FACTOR}·(x − median)/MAD beyond ±{OUTLIER_THRESHOLD:g} over the "
               f"fitted units. Robust σ = MAD/{ROBUST_Z_FACTOR}; n, median, σ, min and max "
               "over the fitted units (ok or failed checks).")
    gs = fig.add_gridspec(3, 2, height_ratios=[0.85, 0.9, 0.5], width_ratios=[1.0, 1.15])
    errs = ", ".join(f"{k} {v}" for k, v in content.error_types.items())
    verdict = {"limits": "from the limits given", "table": "from the table's pass column",
               None: "no limits given"}[content.verdict_source]
    rows = [["logs", str(n)], ["ok fits", _count(c["ok"], n)],
            ["fit failed its checks", _count(c["fit_failed"], n)],
            ["errors (not fitted)", _count(c["errors"], n)],
            ["pass", _count(c["pass"], n)], ["fail", _count(c["fail"], n)],
            ["pass unknown (errors)", _count(c["pass_unknown"], n)],
            ["outliers", _count(c["outliers"], n)]]
    plot_table(rows, ["count", "units"], col_widths=[0.5, 0.5], ax=fig.add_subplot(gs[0, 0]),
               title="Counts")
    src = content.sources
    lim = content.limits
    info = [["system", _sys(content)], ["time span", content.time_span_text],
            ["batch table", Path(src["table"]).name if src.get("table") else "–"],
            ["limits", Path(src["limits"]).name if src.get("limits") else
             ("given" if lim is not None else "none")],
            ["max NRMSE", _g(lim.max_nrmse) if lim is not None and lim.max_nrmse else "–"],
            ["pass/fail", verdict], ["error types", errs or "–"],
            ["tool", f"steering-sysid {__version__}"]]
    plot_table(info, ["input", "value"], col_widths=[0.25, 0.75], ax=fig.add_subplot(gs[0, 1]),
               title="Inputs")
    prow = []
    fitted = outlier_population(content.table)
    for p in FLEET_PARAMETERS:
        b = content.bands.get(p)
        pl = lim.parameters.get(p) if lim is not None else None
        vals = content.table[p].to_numpy(float)[fitted]
        vals = vals[np.isfinite(vals)]
        n_fail = sum(p in f for f in content.verdicts["failing"])
        n_out = int(_masks(content.table, content.verdicts, p)["outliers"].sum())
        if b is None:
            prow.append([p, _unit(p), "0", "not fitted", "–", "–", "–", "–",
                         f"{_g(pl.nominal)} ± {_g(pl.tol)}" if pl else "–", "–", "–"])
            continue
        prow.append([p, _unit(p), str(b.n), _g(b.median), _g(b.sigma, 3),
                     f"{100 * b.sigma / abs(b.median):.2g} %" if b.median else "–",
                     _g(vals.min()), _g(vals.max()),
                     f"{_g(pl.nominal)} ± {_g(pl.tol)}" if pl else "–",
                     str(n_fail) if pl or content.verdict_source == "table" else "–",
                     str(n_out)])
    plot_table(prow, ["parameter", "unit", "n", "median", "robust σ", "σ/median", "min",
                      "max", "limits", "out of limit", "outliers"],
               col_widths=[0.08, 0.1, 0.05, 0.1, 0.09, 0.08, 0.09, 0.09, 0.14, 0.09, 0.07],
               ax=fig.add_subplot(gs[1, :]), title="Parameters over the fitted units")
    notes = list(content.notes) or ["None."]
    plot_notes(notes, ax=fig.add_subplot(gs[2, :]), title="Notes", font_size=8.5)
    return fig


def fleet_histogram_page(content: FleetContent) -> Figure:
    """The parameter histograms (:func:`parameter_histograms`)."""
    cap = (f"Histograms of the {content.counts['ok']} ok fits per fitted parameter (SI units). "
           "Green dotted: nominal; red dashed: nominal ± tolerance of the limits; red ticks "
           "on the axis: units out of that parameter's limit; orange triangles: outliers on "
           "that parameter. Failed fits and error rows have no value and are not drawn.")
    fig = page(f"Parameter distributions - {_sys(content)}", cap)
    parameter_histograms(content.table, content.limits, fig=fig)
    return fig


def fleet_chart_pages(content: FleetContent) -> list[Figure]:
    """One control chart (:func:`control_chart`) per fitted parameter; one page saying so
    when nothing was fitted."""
    kind, _ = chart_x(content.table)
    over = "start time" if kind == "start_time" else "production order"
    if not content.parameters:
        fig = page(f"Control charts - {_sys(content)}")
        _no_data(fig, fig.add_subplot(), "No successful fit: no control chart to draw.")
        return [fig]
    figs = []
    for p in content.parameters:
        b = content.bands[p]
        m = _masks(content.table, content.verdicts, p)
        pl = content.limits.parameters.get(p) if content.limits is not None else None
        lim_txt = (f" Limits {_g(pl.lo)} … {_g(pl.hi)} {_unit(p)} (nominal {_g(pl.nominal)}): "
                   f"{int(m['failing'].sum())} unit(s) outside." if pl else " No limits.")
        cap = (f"{p} of each ok fit over the {over}, ±1 standard error. Median {_g(b.median)} "
               f"{_unit(p)}; outlier bounds (the batch's rule, robust z = "
               f"{ROBUST_Z_FACTOR}·(x − median)/MAD beyond ±{OUTLIER_THRESHOLD:g}) {_BAND} = "
               f"{_g(b.lo)} … {_g(b.hi)} (MAD {_g(b.mad, 3)} over the n = {b.n} fitted "
               f"units).{lim_txt} "
               f"{int(m['outliers'].sum())} outlier(s) on {p}, "
               f"{int(m['failing_other'].sum())} unit(s) failing on another check; "
               f"{int(m['not_fitted'].sum())} failed fit(s) / error(s) as crosses.")
        fig = page(f"Control chart {p} - {_sys(content)}", cap)
        control_chart(content.table, p, content.limits, ax=fig.add_subplot())
        figs.append(fig)
    return figs


def _table_pages(title: str, caption: str, n: int, draw: Callable[..., Drawn]) -> list[Figure]:
    figs = []
    n_pages = max(1, math.ceil(n / ROWS_PER_PAGE))
    for k in range(n_pages):
        more = f" ({k + 1}/{n_pages})" if n_pages > 1 else ""
        fig = page(title + more, caption)
        draw(start=k * ROWS_PER_PAGE, max_rows=ROWS_PER_PAGE, ax=fig.add_subplot())
        figs.append(fig)
    return figs


def fleet_failure_pages(content: FleetContent) -> list[Figure]:
    """The failures table (:func:`failures_table`), :data:`ROWS_PER_PAGE` rows a page."""
    cap = ("Every log that did not pass, in production order: error (the log could not be "
           "fitted: error type and message), fit failed (the fit ran but failed its own "
           "checks) or out of limits (what fails, value against nominal ± tolerance).")
    return _table_pages(f"Failures - {_sys(content)}, {len(content.failures)} of "
                        f"{content.counts['logs']} logs", cap, len(content.failures),
                        lambda **kw: failures_table(content.table, content.limits, **kw))


def fleet_outlier_pages(content: FleetContent) -> list[Figure]:
    """The outliers table (:func:`outliers_table`), :data:`ROWS_PER_PAGE` rows a page."""
    cap = ("Units the batch flagged as outliers, in production order, with the parameters "
           f"named and their robust z-score {ROBUST_Z_FACTOR}·(value − median)/MAD over the "
           f"fitted units (flagged beyond ±{OUTLIER_THRESHOLD:g}, unless out of limits).")
    return _table_pages(f"Outliers - {_sys(content)}, {len(content.outliers)} of "
                        f"{content.counts['logs']} logs", cap, len(content.outliers),
                        lambda **kw: outliers_table(content.table, **kw))


#: The pages of the fleet report, in order (each returns a figure or a list of them).
FLEET_PAGES: tuple[Callable[[FleetContent], Figure | list[Figure]], ...] = (
    fleet_title_page, fleet_histogram_page, fleet_chart_pages, fleet_failure_pages,
    fleet_outlier_pages)


def fleet_pdf_bytes(content: FleetContent) -> tuple[bytes, list[str]]:
    """The fleet report as PDF bytes (fixed metadata: same content, same bytes) and the
    page titles."""
    meta = {"Title": f"Fleet report ({_sys(content)})", "Author": "steering-sysid",
            "Subject": "population of fitted steering systems",
            "Creator": f"steering-sysid {__version__}", "Producer": "steering-sysid (matplotlib)",
            "CreationDate": None, "ModDate": None}
    return pdf_bytes([lambda b=b: b(content) for b in FLEET_PAGES], meta)


def write_fleet_pdf(content: FleetContent, path: str | os.PathLike) -> list[str]:
    """Draw the fleet report into a PDF at ``path``, written atomically; the page titles."""
    pdf, titles = fleet_pdf_bytes(content)
    write_bytes(path, pdf)
    return titles
