"""The PDF report: what is computed for it, and how it is drawn.

Two stages, kept apart (STYLE.md, compute apart from plot):

1. :func:`compute_report` takes the identified system (a parameter file, and
   optionally the fit result and measured closed-loop FRFs) and an optional H∞
   design, and computes every response the pages show into a frozen
   :class:`ReportData` — tracking, eq. (17) responses, loop gains, root locus,
   J_arm and c_p sweeps, step responses, a cut-off table.
2. :func:`render_report` draws a :class:`ReportData` into a multi-page PDF with
   :mod:`sysid.plots` only, with fixed metadata (no creation date), so that two
   runs on the same input give the same bytes.

:func:`write_report` does both and writes atomically.

The static torque feedback with α1' < 0 of Fig. 9b (FFb) is not given in the
paper; :func:`choose_negative_alpha1p` picks it by Proposition 3.1 and eq. (6)
(see there), and the figure captions say so.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import os
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid import __version__, analysis, theory
from sysid.controllers.base import Controller
from sysid.controllers.classical import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.controllers.statespace import StateSpaceController
from sysid.errors import ParameterError, SysidError
from sysid.io.atomic import write_bytes
from sysid.io.paramfile import ParameterFile
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import gains_for, parameters_for

log = logging.getLogger(__name__)

__all__ = [
    "HinfDesign",
    "ReportData",
    "ReportOptions",
    "choose_negative_alpha1p",
    "compute_report",
    "hinf_from_file",
    "render_report",
    "report_controllers",
    "root_locus",
    "write_report",
]

#: The arm inertia of the step responses, Fig. 9d/9f (Schenk 2021 estimate), kg·m².
STEP_J_ARM = 0.057
#: J_arm grid of Fig. 9a–b and of the cut-off table, kg·m².
DEFAULT_J_ARM = tuple(np.round(np.linspace(0.0, 0.4, 21), 4))
#: Rows of the cut-off table, kg·m².
TABLE_J_ARM = (0.0, 0.01, 0.03, 0.057, 0.1, 0.2)
#: Positive static torque feedback of section IV-B for the EPAS (Fig. 8a).
EPAS_POSITIVE_ALPHA1P = 0.175
#: Measured points of Fig. 8 with a lower coherence are left out.
MIN_COHERENCE = 0.5
#: Frequency grid of the Bode figures, Hz.
FREQ_HZ = np.logspace(-1, 2, 320)
#: c_p grid of Fig. 3a, N·m/rad.
C_P_GRID = tuple(np.linspace(0.0, 100.0, 21))
#: J_arm grid of Fig. 3b, kg·m².
J_ARM_GRID_FIG3 = tuple(np.linspace(0.0, 0.1, 21))
#: J_arm grid of the root locus (0, a log grid, and the limit J_arm → ∞), kg·m².
LOCUS_J_ARM = (0.0, *np.geomspace(1e-3, 10.0, 60), math.inf)



# =========================================================================================
# inputs
# =========================================================================================
@dataclass(frozen=True)
class HinfDesign:
    """An H∞ design as the report shows it (from ``synthesize_hinf`` or a ``sysid synth`` file).

    Attributes
    ----------
    controller : StateSpaceController
        The reduced implementable controller on [θp,ref, θp, ωp, M_tb].
    full_order : StateSpaceController or None
        The implementable full-order controller.
    gamma_design, gamma_achieved : float
        γ certified by the synthesis, and the closed-loop H∞ norm recomputed.
    order, order_full : int or None
        States of K0 (reduced and full).
    reduction_error : float or None
        ‖G_c − G_c^a‖∞ of the tracking response (J_arm = 0.03 kg·m²).
    reduction_error_hz : float or None
        Frequency of that peak, Hz.
    weights : HinfWeights or None
        The weights of the design (their inverses are the targets of Fig. 5).
    weights_name : str
    source : str
        Where the design came from (file name or "synthesized").
    """

    controller: StateSpaceController
    full_order: StateSpaceController | None = None
    gamma_design: float = math.nan
    gamma_achieved: float = math.nan
    order: int | None = None
    order_full: int | None = None
    reduction_error: float | None = None
    reduction_error_hz: float | None = None
    weights: Any = None
    weights_name: str = ""
    source: str = ""

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (no matrices)."""
        return {
            "gamma_design": self.gamma_design, "gamma_achieved": self.gamma_achieved,
            "order": self.order, "order_full": self.order_full,
            "implementable_states": self.controller.order,
            "reduction_error": self.reduction_error,
            "reduction_error_hz": self.reduction_error_hz,
            "weights": self.weights_name, "source": self.source,
        }


def _ss_from(block: Mapping[str, Any], name: str, label: str) -> StateSpaceController:
    missing = [k for k in "ABCD" if k not in block]
    if missing:
        raise ParameterError(f"controller file: block {name!r} lacks matrices {missing}")
    return StateSpaceController(A=block["A"], B=block["B"], C=block["C"], D=block["D"],
                                name=name, label=label)


def hinf_from_file(path: str | os.PathLike, system: str | None = None) -> HinfDesign:
    """Read a ``sysid synth`` controller file (JSON, issue 7 item 8) into an :class:`HinfDesign`.

    Parameters
    ----------
    path : path-like
        The JSON file: ``inputs``, ``outputs``, ``continuous`` {A, B, C, D}, optional
        ``full_order``, ``gamma_design``, ``gamma_achieved``, ``order``, ``order_full``,
        ``weights`` and, if written, ``reduction_error`` / ``reduction_error_hz``.
    system : str, optional
        ``"epas"``/``"ffb"``: the Table IV weights are used as targets when the file
        names the paper's weights.

    Raises
    ------
    ParameterError
        If the file is not such a controller file.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{p}: not a JSON controller file ({exc})") from None
    expected = ["theta_p_ref", "theta_p", "omega_p", "M_tb"]
    if list(doc.get("inputs", expected)) != expected or "continuous" not in doc:
        raise ParameterError(
            f"{p}: expected a sysid synth controller file with inputs {expected} and a "
            f"'continuous' block, found keys {sorted(doc)}")
    ctrl = _ss_from(doc["continuous"], "hinf", r"$H_\infty$ $G_{c_{1,H_\infty}}$")
    full = _ss_from(doc["full_order"], "hinf_full", r"$H_\infty$ full order") \
        if "full_order" in doc else None
    red = doc.get("reduction_error")
    red_hz = doc.get("reduction_error_hz")
    if isinstance(red, Mapping):
        red, red_hz = red.get("value", red.get("norm")), red.get("freq_hz", red_hz)
    weights_name = str(doc.get("weights", ""))
    weights = _weights_by_name(weights_name, system)
    return HinfDesign(
        controller=ctrl, full_order=full,
        gamma_design=_float(doc.get("gamma_design")),
        gamma_achieved=_float(doc.get("gamma_achieved")),
        order=doc.get("order"), order_full=doc.get("order_full"),
        reduction_error=_float_or_none(red), reduction_error_hz=_float_or_none(red_hz),
        weights=weights, weights_name=weights_name, source=p.name,
    )


def hinf_from_result(result: Any, *, weights: Any = None, source: str = "synthesized"
                     ) -> HinfDesign:
    """An :class:`HinfDesign` from the result of ``sysid.controllers.synthesize_hinf``.

    The result's attribute names are read defensively (``controller`` or ``reduced``,
    ``full_order`` or ``full``, ``gamma_design``, ``gamma_achieved``,
    ``reduction_error``), so the report follows the synthesis as it evolves.
    """
    def first(*names: str) -> Any:
        for n in names:
            v = getattr(result, n, None)
            if v is not None:
                return v
        return None

    ctrl = first("controller", "reduced", "implementable")
    if not isinstance(ctrl, Controller):
        raise ParameterError("H∞ result: no implementable controller found on the result")
    full = first("full_order", "full", "controller_full")
    red = first("reduction_error", "reduction_error_norm")
    red_hz = first("reduction_error_hz", "reduction_error_freq_hz")
    if isinstance(red, Mapping):
        red, red_hz = red.get("value", red.get("norm")), red.get("freq_hz", red_hz)
    elif red is not None and not isinstance(red, int | float):
        red_hz = getattr(red, "freq_hz", red_hz)
        red = getattr(red, "value", getattr(red, "norm", None))
    w = weights if weights is not None else first("weights")
    return HinfDesign(
        controller=_relabel(ctrl, "hinf", r"$H_\infty$ $G_{c_{1,H_\infty}}$"),
        full_order=_relabel(full, "hinf_full", r"$H_\infty$ full order")
        if isinstance(full, Controller) else None,
        gamma_design=_float(first("gamma_design")),
        gamma_achieved=_float(first("gamma_achieved")),
        order=first("order"), order_full=first("order_full"),
        reduction_error=_float_or_none(red), reduction_error_hz=_float_or_none(red_hz),
        weights=w, weights_name=str(getattr(w, "name", "") or ""), source=source,
    )


def _relabel(ctrl: Any, name: str, label: str) -> Any:
    if isinstance(ctrl, StateSpaceController):
        return StateSpaceController(A=ctrl.A, B=ctrl.B, C=ctrl.C, D=ctrl.D, name=name,
                                    label=label)
    return ctrl


def _weights_by_name(name: str, system: str | None) -> Any:
    if not name or system is None:
        return None
    try:
        from sysid.controllers import weights as wmod
    except ImportError:  # pragma: no cover
        return None
    if name == "paper":
        return wmod.paper_weights(system)
    if name == "tuned" and hasattr(wmod, "tuned_weights"):
        return wmod.tuned_weights(system)
    return None


def _float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _float_or_none(v: Any) -> float | None:
    f = _float(v)
    return f if math.isfinite(f) else None


@dataclass(frozen=True)
class ReportOptions:
    """Options of :func:`compute_report` (explicit, no global configuration).

    Attributes
    ----------
    J_arm : tuple of float
        Grid of Fig. 9a–b, kg·m².
    table_J_arm : tuple of float
        Rows of the cut-off table, kg·m².
    step_J_arm : float
        Second arm inertia of the step responses (Fig. 9d/f), kg·m².
    alpha1p_negative : float or None
        α1' < 0 of the static torque feedback; None: Table II for the EPAS, chosen by
        :func:`choose_negative_alpha1p` for the FFb.
    c_p, fig3_J_arm : tuple of float
        Grids of Fig. 3a (N·m/rad) and 3b (kg·m²).
    locus_J_arm : tuple of float
        Grid of the root locus, kg·m² (``inf``: the limit J_arm → ∞).
    title : str
    date : str or None
        Date printed on the title page; None: ``SOURCE_DATE_EPOCH`` if set, else the
        newest modification time of the input files (so the output depends only on
        the inputs).
    """

    J_arm: tuple[float, ...] = DEFAULT_J_ARM
    table_J_arm: tuple[float, ...] = TABLE_J_ARM
    step_J_arm: float = STEP_J_ARM
    alpha1p_negative: float | None = None
    c_p: tuple[float, ...] = C_P_GRID
    fig3_J_arm: tuple[float, ...] = J_ARM_GRID_FIG3
    locus_J_arm: tuple[float, ...] = LOCUS_J_ARM
    title: str = "Steering identification and position-control report"
    date: str | None = None


# =========================================================================================
# the controllers of the comparison
# =========================================================================================
@dataclass(frozen=True)
class Alpha1pChoice:
    """The α1' < 0 of the static torque feedback and why (Proposition 3.1, eq. 6)."""

    value: float
    source: str  # "Table II" | "Proposition 3.1" | "given"
    interval: tuple[float, float]
    eq6_min: float
    delta0: float
    phase_margin_deg: float | None
    classical_phase_margin_deg: float | None

    def sentence(self, system: str) -> str:
        lo, hi = self.interval
        base = (f"{system.upper()} static torque feedback: alpha1' = {self.value:.4g} "
                f"(Delta0 = 1/(1 + alpha1' i_mot) = {self.delta0:.3f}); ")
        if self.source == "Table II":
            return base + "Table II."
        if self.source == "given":
            return base + "given by the user."
        pm = "" if self.phase_margin_deg is None else (
            f"; nominal phase margin {self.phase_margin_deg:.1f} deg against "
            f"{self.classical_phase_margin_deg:.1f} deg classical")
        return base + (
            "not given in the paper; chosen by Proposition 3.1 as the most negative value "
            f"on a grid of fractions of -1/i_mot inside ({lo:.4g}, {hi:g}) and above eq. (6)'s "
            f"bound {self.eq6_min:.4g} that keeps the nominal phase margin within 10 % of the "
            f"classical one and the loop stable at J_arm = 0 and {STEP_J_ARM} kg m^2" + pm + ".")


def choose_negative_alpha1p(params: SteeringParameters, gains: Mapping[str, float], *,
                            pm_loss: float = 0.10,
                            fractions: Sequence[float] = tuple(np.arange(0.05, 0.951, 0.05)),
                            ) -> Alpha1pChoice:
    """Choose a negative static torque-feedback gain α1' by Proposition 3.1 and eq. (6).

    Proposition 3.1: α1' ∈ (−1/i_mot, 0) improves tracking without compromising the
    nominal phase margin; eq. (6) bounds α1' from below. Candidates are
    α1' = −k/i_mot for k in ``fractions``; kept are those above eq. (6)'s bound whose
    loop is stable at J_arm = 0 and 0.057 kg·m² and whose nominal phase margin (plant
    input) is at least (1 − ``pm_loss``) times the classical one; the most negative
    of them is returned (the largest low-frequency gain Δ0 = 1/(1 + α1' i_mot)).

    Parameters
    ----------
    params : SteeringParameters
    gains : mapping
        β0…β3 (Table II layout).
    pm_loss : float
        Allowed relative loss of nominal phase margin.
    fractions : sequence of float
        Candidate fractions k of −1/i_mot, in (0, 1).

    Returns
    -------
    Alpha1pChoice

    Raises
    ------
    ParameterError
        If no candidate qualifies.

    References
    ----------
    Section III-A, Proposition 3.1, eq. (6)–(8).

    Examples
    --------
    >>> from sysid.system.presets import FFB, FFB_GAINS
    >>> round(choose_negative_alpha1p(FFB, FFB_GAINS).value, 4)
    -0.05
    """
    i = params.i_mot
    model0 = SteeringModel(params)
    classical = ClassicalPosition.from_gains(gains)
    pm0 = analysis.margins(model0, classical).phase_margin_deg
    eq6 = min(theory.static_feedback_bounds(params, {**gains, "alpha1p": 0.0}, J_arm=j)
              .alpha1p_min for j in (0.0, STEP_J_ARM))
    best = None
    for k in sorted(float(x) for x in fractions):
        a = -k / i
        if not a > eq6:
            break
        ctrl = StaticTorqueFeedback.from_gains(gains, alpha1p=a)
        if not all(close_loop(SteeringModel(params, J_arm=j), ctrl).is_stable()
                   for j in (0.0, STEP_J_ARM)):
            break
        pm = analysis.margins(model0, ctrl).phase_margin_deg
        if pm0 is not None and (pm is None or pm < (1.0 - pm_loss) * pm0):
            break
        best = (a, pm)
    if best is None:
        raise ParameterError(
            "alpha1p: no negative static torque feedback in (-1/i_mot, 0) keeps the phase "
            "margin and stability; give one explicitly")
    a, pm = round(best[0], 4), best[1]
    return Alpha1pChoice(a, "Proposition 3.1", (-1.0 / i, 0.0), eq6, 1.0 / (1.0 + a * i), pm,
                         pm0)


def report_controllers(system: str, params: SteeringParameters, *,
                       alpha1p_negative: float | None = None,
                       hinf: HinfDesign | None = None,
                       ) -> tuple[dict[str, Controller], Alpha1pChoice]:
    """The controllers compared in the report, keyed as in :mod:`sysid.plots.style`.

    ``classical`` (eq. 3, Table II, ideal), ``torque_feedback`` (eq. 5, α1' < 0),
    ``torque_feedback_pos`` (α1' > 0: Table II for the FFb, 0.175 of section IV-B for
    the EPAS), ``hinf`` (if given). The torque PI is not a position controller and is
    only in Fig. 3.
    """
    gains = dict(gains_for(system))
    if alpha1p_negative is not None:
        a = float(alpha1p_negative)
        if not a < 0:
            raise ParameterError(f"alpha1p_negative: expected < 0, got {a}")
        choice = Alpha1pChoice(a, "given", (-1 / params.i_mot, 0.0), math.nan,
                               1 / (1 + a * params.i_mot), None, None)
    elif gains["alpha1p"] < 0:
        a = gains["alpha1p"]
        choice = Alpha1pChoice(a, "Table II", (-1 / params.i_mot, 0.0), math.nan,
                               1 / (1 + a * params.i_mot), None, None)
    else:
        choice = choose_negative_alpha1p(params, gains)
    pos = gains["alpha1p"] if gains["alpha1p"] > 0 else EPAS_POSITIVE_ALPHA1P
    out: dict[str, Controller] = {
        "classical": ClassicalPosition.from_gains(gains),
        "torque_feedback": StaticTorqueFeedback.from_gains(gains, alpha1p=choice.value),
        "torque_feedback_pos": StaticTorqueFeedback.from_gains(gains, alpha1p=pos),
    }
    if hinf is not None:
        out["hinf"] = hinf.controller
    return out, choice


def _plain_label(c: Controller) -> str:
    return c.label.replace("ω_p", r"$\omega_p$")


def controller_labels(controllers: Mapping[str, Controller]) -> dict[str, str]:
    """Legend labels naming each controller and its torque-feedback gain."""
    labels = {}
    for key, c in controllers.items():
        if key == "classical":
            labels[key] = "classical $G_{c_0}$"
        elif isinstance(c, StaticTorqueFeedback):
            labels[key] = f"static torque feedback $G_{{c_1}}$, $\\alpha_1'$ = {c.alpha1p:+.4g}"
        elif key == "hinf":
            labels[key] = r"$H_\infty$ $G_{c_{1,H_\infty}}$"
        else:
            labels[key] = c.label
    return labels


# =========================================================================================
# computed content
# =========================================================================================
@dataclass(frozen=True)
class RootLocus:
    """Closed-loop eigenvalues over J_arm (Fig. 6a)."""

    J_arm: np.ndarray
    poles: np.ndarray
    controller: str
    stable_up_to: float


def root_locus(params: SteeringParameters, controller: Controller, key: str,
               J_arm: Sequence[float] = LOCUS_J_ARM) -> RootLocus:
    """Closed-loop eigenvalues on a J_arm grid (eq. 19), the limit J_arm → ∞ included.

    Uses :func:`sysid.robustness.driver_port_root_locus` for proper controllers when it is
    available; otherwise the exact closed loop of :func:`sysid.system.loops.close_loop`
    on the finite grid points (the limit is then left out).
    """
    J = np.asarray(J_arm, dtype=float)
    if controller.is_proper:
        try:
            from sysid.robustness import arm_inertia_sweep
        except ImportError:
            arm_inertia_sweep = None
        if arm_inertia_sweep is not None:
            r = controller.realization()
            sweep = arm_inertia_sweep(params, (r.A, r.B, r.C, r.D0),
                                      J_arm=J[np.isfinite(J)], include_limit=bool(
                                          np.isinf(J).any()))
            poles = np.array([np.sort_complex(e) for e in sweep.eigenvalues])
            return RootLocus(sweep.J_arm, poles, key, float(sweep.stable_up_to))
    J = J[np.isfinite(J)]
    rows, stable = [], []
    for j in J:
        cl = close_loop(SteeringModel(params, J_arm=float(j)), controller)
        rows.append(np.sort_complex(cl.poles()))
        stable.append(cl.is_stable())
    stable_arr = np.array(stable)
    if not stable_arr[0]:
        up_to = math.nan
    elif stable_arr.all():
        up_to = float(J[-1])
    else:
        up_to = float(J[int(np.argmin(stable_arr)) - 1])
    width = max(len(r) for r in rows)
    poles = np.full((len(rows), width), np.nan + 0j)
    for k, r in enumerate(rows):
        poles[k, : len(r)] = r
    return RootLocus(J, poles, key, up_to)


@dataclass(frozen=True)
class ReportData:
    """Everything the report draws, computed by :func:`compute_report`.

    Attributes
    ----------
    system : str
    parameter_file : ParameterFile
    controllers : mapping key -> Controller
    labels : mapping key -> legend text
    alpha1p : Alpha1pChoice
    freq_hz : ndarray
    tracking : key -> θp/θp,ref on ``freq_hz``
    closed_loop : key -> {"omega_s", "e", "M_tb"} responses (eq. 17)
    targets : output -> H∞ target (inverse weight) or empty
    loop_gains : key -> L1 (L0 for the classical controller)
    locus : RootLocus
    sweep_J_arm : DataFrame (Fig. 9a–b)
    fig3_c_p, fig3_J_arm : DataFrame (Fig. 3)
    steps : {J_arm: {key: StepResponse}}
    cutoff_table : list of dict (analysis.compare rows)
    margins : key -> Margins at J_arm = 0
    measured : key -> measured θp/θp,ref FRF
    hinf : HinfDesign or None
    fit : FitResult or None
    sources : tuple of str
    notes : tuple of str
    date : str
    options : ReportOptions
    """

    system: str
    parameter_file: ParameterFile
    controllers: Mapping[str, Controller]
    labels: Mapping[str, str]
    alpha1p: Alpha1pChoice
    freq_hz: np.ndarray
    tracking: Mapping[str, np.ndarray]
    closed_loop: Mapping[str, Mapping[str, np.ndarray]]
    targets: Mapping[str, np.ndarray]
    loop_gains: Mapping[str, np.ndarray]
    locus: RootLocus
    sweep_J_arm: pd.DataFrame
    fig3_c_p: pd.DataFrame
    fig3_J_arm: pd.DataFrame
    steps: Mapping[float, Mapping[str, Any]]
    cutoff_table: tuple[Mapping[str, Any], ...]
    margins: Mapping[str, Any]
    measured: Mapping[str, Any] = field(default_factory=dict)
    hinf: HinfDesign | None = None
    fit: Any = None
    sources: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    date: str = ""
    options: ReportOptions = field(default_factory=ReportOptions)

    @property
    def params(self) -> SteeringParameters:
        return self.parameter_file.parameters

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary: system, parameters, α1' choice, H∞, cut-off table, notes."""
        return {
            "system": self.system, "parameters": self.params.as_dict(),
            "stderr": dict(self.parameter_file.stderr),
            "alpha1p_negative": {"value": self.alpha1p.value, "source": self.alpha1p.source},
            "controllers": list(self.controllers),
            "hinf": None if self.hinf is None else self.hinf.summary(),
            "cutoff_table": [dict(r) for r in self.cutoff_table],
            "sources": list(self.sources), "notes": list(self.notes), "date": self.date,
        }


def _targets(weights: Any, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """H∞ targets = inverse weights (section III-B): 1/W_zd, 1/W_z1, 1/W_z2."""
    if weights is None:
        return {}
    return {"omega_s": 1.0 / weights.response("W_zd", freq_hz),
            "e": 1.0 / weights.response("W_z1", freq_hz),
            "M_tb": 1.0 / weights.response("W_z2", freq_hz)}


def _input_date(paths: Sequence[str]) -> str:
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is not None:
        try:
            ts = float(epoch)
        except ValueError:
            ts = 0.0
    else:
        mtimes = [Path(p).stat().st_mtime for p in paths if Path(p).is_file()]
        if not mtimes:
            return "not recorded"
        ts = max(mtimes)
    return _dt.datetime.fromtimestamp(int(ts), _dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def compute_report(
    parameter_file: ParameterFile, *, hinf: HinfDesign | None = None, fit: Any = None,
    measured: Mapping[str, Any] | None = None,
    measured_controllers: Mapping[str, Controller] | None = None, sources: Sequence[str] = (),
    notes: Sequence[str] = (), options: ReportOptions | None = None,
    progress: Callable[[str], None] | None = None,
) -> ReportData:
    """Compute every response, sweep and table the report shows.

    Parameters
    ----------
    parameter_file : ParameterFile
        The identified system (``sysid fit`` output) or a preset.
    hinf : HinfDesign, optional
        The H∞ design (:func:`hinf_from_file`, :func:`hinf_from_result`); without it the
        H∞ curves are left out and a note says so.
    fit : FitResult, optional
        The fit behind the parameter file (its figures are drawn).
    measured : mapping, optional
        Controller key -> measured θp/θp,ref FRF of a closed-loop log (Fig. 8).
    measured_controllers : mapping, optional
        Controller key -> the controller as it ran in that log; where it differs from the
        report's controller of the key, its model tracking is added as ``"<key>:logged"``.
    sources : sequence of str
        Input files, listed on the title page (their newest mtime dates the report).
    notes : sequence of str
        Extra remarks for the title page.
    options : ReportOptions, optional
    progress : callable, optional
        Called with a short stage name before each stage (the CLI's progress bar).

    Returns
    -------
    ReportData
    """
    opt = options or ReportOptions()
    step = progress or (lambda _stage: None)
    system = parameter_file.system
    params = parameter_file.parameters
    notes_out = list(notes)
    controllers, choice = report_controllers(system, params,
                                             alpha1p_negative=opt.alpha1p_negative, hinf=hinf)
    if hinf is None:
        notes_out.append("No H-infinity design was given or could be synthesized: its curves "
                         "are left out.")
    labels = controller_labels(controllers)
    f = FREQ_HZ
    model0 = SteeringModel(params)
    step("tracking and closed-loop responses")
    tracking = {k: analysis.tracking_response(model0, c, f) for k, c in controllers.items()}
    for k, c in (measured_controllers or {}).items():
        if c is not None and c != controllers.get(k):
            tracking[f"{k}:logged"] = analysis.tracking_response(model0, c, f)
            labels[f"{k}:logged"] = f"{_plain_label(c)} as logged"
    closed = {k: analysis.closed_loop_responses(model0, c, f, ("omega_s", "e", "M_tb"))
              for k, c in controllers.items() if k != "torque_feedback_pos"}
    weights = hinf.weights if hinf is not None and hinf.weights is not None else None
    if weights is None:
        try:
            from sysid.controllers.weights import paper_weights

            weights = paper_weights(system)
        except ImportError:  # pragma: no cover
            weights = None
    targets = _targets(weights, f)
    gains_L = {k: analysis.loop_gains(model0, c, f)["L1"] for k, c in controllers.items()
               if k != "torque_feedback_pos"}
    step("root locus over J_arm")
    locus_key = "hinf" if "hinf" in controllers else "classical"
    locus = root_locus(params, controllers[locus_key], locus_key, opt.locus_J_arm)
    step("J_arm sweeps")
    sweep = analysis.sweep_arm_inertia(params, controllers, J_arm=opt.J_arm)
    gains = gains_for(system)
    fig3_c = analysis.sweep_rack_stiffness(params, {"classical": controllers["classical"]},
                                           c_p=opt.c_p)
    fig3_j = analysis.sweep_arm_inertia(
        params, {"classical": controllers["classical"],
                 "torque_pi": TorquePI.from_gains(gains)}, J_arm=opt.fig3_J_arm)
    step("step responses")
    steps: dict[float, dict[str, Any]] = {}
    for j in (0.0, float(opt.step_J_arm)):
        m = SteeringModel(params, J_arm=j)
        steps[j] = {}
        for k, c in controllers.items():
            if close_loop(m, c).is_stable():
                steps[j][k] = analysis.step_response(m, c, t_end_s=1.0, dt_s=1e-3)
    step("cut-off table")
    table_J = tuple(sorted({0.0, *(float(j) for j in opt.table_J_arm)}))
    table = tuple(analysis.compare(params, controllers, table_J))
    margins = {r["controller"]: analysis.Margins(r["phase_margin_deg"], r["gain_margin_db"],
                                                 None, None)
               for r in table if r["J_arm"] == 0.0}
    sources = tuple(str(s) for s in sources)
    date = opt.date or _input_date(sources)
    return ReportData(
        system=system, parameter_file=parameter_file, controllers=controllers, labels=labels,
        alpha1p=choice, freq_hz=f, tracking=tracking, closed_loop=closed, targets=targets,
        loop_gains=gains_L, locus=locus, sweep_J_arm=sweep, fig3_c_p=fig3_c,
        fig3_J_arm=fig3_j, steps=steps, cutoff_table=table, margins=margins,
        measured=dict(measured or {}), hinf=hinf, fit=fit, sources=sources,
        notes=tuple(notes_out), date=date, options=opt,
    )


# =========================================================================================
# rendering
# =========================================================================================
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


def _page(title: str, caption: str | None = None):
    from sysid.plots.pages import page

    return page(_pretty(title), _pretty(caption) if caption else None)


def _new_page(title: str, caption: str):
    return _page(title, caption)


def _title_page(data: ReportData):
    from sysid.plots.tables import plot_table, plot_text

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
    rows = [[str(k + 1), textwrap.fill(_pretty(_clip(n, 330)), 140)]
            for k, n in enumerate(notes)]
    d = plot_table(rows, ["#", "notes"], col_widths=[0.04, 0.96], ax=fig.add_subplot(gs[1]),
                   title="Notes", font_size=8.5)
    table = d.lines["table"][0]
    for (r, _c), cell in table.get_celld().items():
        if r > 0:
            n_lines = rows[r - 1][1].count("\n") + 1
            cell.set_height(cell.get_height() * n_lines)
    return fig


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1].rstrip() + "…"


def _parameter_page(data: ReportData):
    from sysid.plots.tables import plot_table

    pf = data.parameter_file
    preset = parameters_for(data.system)
    caption = ("Table I layout. Value: the identified (or preset) parameter; std. error from "
               "the fit (– for fixed or not given); Table I: the paper's value for the same "
               "system; change = value/Table I - 1.")
    fig = _new_page("Parameters of the 2-DOF steering model (eq. 1)", caption)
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
    from sysid.system.model import channel_units

    rows2 = []
    for ch in sorted(set(rmse) | set(nrmse)):
        unit = _unit(channel_units(ch))
        rows2.append([ch, _fmt(rmse.get(ch)), unit, _fmt(nrmse.get(ch), 3)])
    band = fitinfo.get("band_hz")
    note = None
    if band:
        note = f"fit band {_fmt(band[0], 3)}–{_fmt(band[1], 3)} Hz"
    if not rows2:
        note = "No fit information in the parameter file (preset or hand-made parameters)."
    plot_table(rows2 or [["–", "–", "–", "–"]], ["channel", "RMSE", "RMSE unit", "NRMSE [-]"],
               col_widths=[0.15, 0.2, 0.3, 0.2], ax=fig.add_subplot(gs[1]),
               title="Fit quality per channel", note=note)
    return fig


def _controller_page(data: ReportData):
    from sysid.plots.tables import plot_table

    gains = gains_for(data.system)
    caption = ("Gains: Table II (beta0..beta3 of K_theta(s) = beta3 s^2 + beta2 s + beta1 + "
               "beta0/s, eq. 3; alpha1' static torque feedback, eq. 5; alpha0, alpha1 torque "
               "PI). " + data.alpha1p.sentence(data.system) + " Margins with the loop broken "
               "at the plant input M_mot, J_arm = 0.")
    fig = _new_page("Controllers and H-infinity design", caption)
    gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.25])
    units = {"beta0": "N·m/(rad·s)", "beta1": "N·m/rad", "beta2": "N·m·s/rad",
             "beta3": "N·m·s²/rad", "alpha0": "1/s", "alpha1": "-", "alpha1p": "-"}
    rows = [[_pretty(k), _fmt(v), _pretty(units.get(k, ""))] for k, v in gains.items()]
    rows[-1][0] = _pretty("alpha1' (Table II)")
    rows.append([_pretty("alpha1' < 0 in the comparison"), _fmt(data.alpha1p.value), "-"])
    left = fig.add_subfigure(gs[0])
    lg = left.add_gridspec(2, 1, height_ratios=[1.0, 1.0])
    plot_table(rows, ["gain", "value", "unit"], col_widths=[0.4, 0.3, 0.3],
               ax=left.add_subplot(lg[0]), title="Table II gains")
    mrows = []
    for k, m in data.margins.items():
        mrows.append([_pretty(_plain(data.labels[k])), _fmt(m.phase_margin_deg, 3),
                      _fmt(m.gain_margin_db, 3)])
    plot_table(mrows, ["controller", "PM [deg]", "GM [dB]"],
               col_widths=[0.6, 0.2, 0.2], ax=left.add_subplot(lg[1]),
               title="Stability margins", font_size=8.0)
    right = fig.add_subplot(gs[1])
    h = data.hinf
    if h is None:
        hrows = [["status", "not available (see notes on the title page)"]]
    else:
        hrows = [
            ["source", h.source or "–"], ["weights", h.weights_name or "–"],
            ["gamma design", _fmt(h.gamma_design)], ["gamma achieved (recomputed)",
                                                     _fmt(h.gamma_achieved)],
            ["order of K0 (full / reduced)", f"{_fmt(h.order_full)} / {_fmt(h.order)}"],
            ["states of the implementable controller", str(h.controller.order)],
            ["reduction error ||Gc - Gc^a||inf (J_arm = 0.03)",
             _fmt(h.reduction_error) + ("" if h.reduction_error_hz is None
                                        else f" at {_fmt(h.reduction_error_hz, 3)} Hz")],
            ["paper (EPAS / FFb)", "0.0454 at 9.82 Hz / 0.0807 at 2.86 Hz"],
            ["stable over J_arm up to [kg m^2]",
             _fmt(data.locus.stable_up_to) if data.locus.controller == "hinf" else "–"],
        ]
    hrows = [[_pretty(a), _pretty(b)] for a, b in hrows]
    plot_table(hrows, ["H∞ design", "value"], col_widths=[0.55, 0.45], ax=right,
               title="H∞ design (section III-B)")
    return fig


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


def _fig3_page(data: ReportData):
    from sysid.plots import plot_cutoff_change

    drop = data.fig3_c_p[data.fig3_c_p["cutoff_change_pct"] < -50.0]
    extra = ""
    if len(drop):
        extra = (f" Beyond c_p ~ {drop['c_p'].iloc[0]:.0f} Nm/rad the classical response dips "
                 "below -3 dB at low frequency (the slow integral action against the rack "
                 "stiffness), so its first -3 dB crossing moves to a fraction of a hertz.")
    tpi = data.fig3_J_arm[data.fig3_J_arm["controller"] == "torque_pi"]
    if len(tpi) > 1 and abs(float(tpi["cutoff_change_pct"].iloc[1])) > 100.0:
        extra += (f" The torque PI's cut-off jumps from {tpi['cutoff_hz'].iloc[0]:.3g} Hz at "
                  f"J_arm = {tpi['J_arm'].iloc[0]:g} to {tpi['cutoff_hz'].iloc[1]:.3g} Hz at "
                  f"{tpi['J_arm'].iloc[1]:g} kg m^2: at the first point a dip of "
                  "|M_tb/M_tb,ref| just reaches -3 dB, beyond it the response stays above -3 dB "
                  "up to the torsion resonance.")
    caption = (f"Fig. 3. Relative change of the tracking cut-off of the {data.system.upper()} "
               "(a) over the rack coupling stiffness c_p at the theta_p/M_d port (classical "
               "controller) and (b) over the arm inertia J_arm at the theta_s/M_s port, position "
               "control (classical) against torque control (torque PI, M_tb/M_tb,ref). "
               "Cut-off = first -3 dB crossing, relative to the first grid point." + extra)
    fig = _new_page(f"Fig. 3 - sensitivity of the cut-off ({data.system.upper()})", caption)
    plot_cutoff_change(data.fig3_c_p, data.fig3_J_arm, labels=data.labels,
                       ax=fig.subplots(1, 2))
    return fig


def _fig5_page(data: ReportData):
    from sysid.plots import plot_closed_loop_targets

    wname = getattr(data.hinf, "weights_name", "") or "paper (Table IV)"
    caption = ("Fig. 5. Closed-loop responses per unit reference, eq. (17), with the classical "
               "law (eq. 3) and the static torque feedback (eq. 5); grey dashed: the H-infinity "
               f"targets = inverse weights 1/W_zd, 1/W_z1, 1/|W_z2| of the weight set '{wname}'"
               " (Appendix C). Magnitudes in dB of the units on each axis.")
    fig = _new_page(f"Fig. 5 - closed-loop responses and H-infinity targets "
                    f"({data.system.upper()})", caption)
    plot_closed_loop_targets(data.freq_hz, data.closed_loop, data.targets or None,
                             title=data.system.upper(), labels=data.labels,
                             ax=fig.subplots(1, 3))
    return fig


def _fig6_page(data: ReportData):
    from sysid.plots import plot_loop_gains, plot_root_locus

    loc = data.locus
    who = "H-infinity" if loc.controller == "hinf" else "classical (no H-infinity design given)"
    up = ("stable over the whole grid" if math.isinf(loc.stable_up_to) else
          f"stable up to J_arm = {_fmt(loc.stable_up_to)} kg m^2")
    caption = (f"Fig. 6. (a) Closed-loop eigenvalues of the {who} loop, i.e. the poles of the "
               "driver port d(omega_s)/dt / M_s, while J_arm grows from 0 to "
               f"{'infinity' if np.isinf(loc.J_arm).any() else _fmt(loc.J_arm[-1]) + ' kg m^2'}"
               f" (eq. 19, Remark 3.2): {up}; colour = log10 J_arm. (b) Driver-uncoupled loop "
               "gains (J_arm = 0): L0 = K_theta G23 (classical), L1 = L0 Delta (static torque "
               "feedback) and L1,Hinf.")
    fig = _new_page(f"Fig. 6 - robustness over J_arm ({data.system.upper()})", caption)
    gs = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.0])
    finite = loc.poles[np.isfinite(loc.poles)]
    # zoom on the modes of the tracking band (|λ| below 2π·15 Hz): the steering-wheel pair
    slow = np.abs(finite[np.abs(finite) < 2 * np.pi * 15.0])
    lim = float(max(1.2 * slow.max(), 10.0)) if slow.size else 100.0
    plot_root_locus(loc.J_arm, loc.poles, title=f"(a) {data.system.upper()} root locus, "
                    f"{'H∞' if loc.controller == 'hinf' else 'classical'}",
                    xlim=(-lim, 0.1 * lim), ylim=(-lim, lim), ax=fig.add_subplot(gs[0]))
    right = fig.add_subfigure(gs[1])
    plot_loop_gains(data.freq_hz, data.loop_gains, title=f"(b) {data.system.upper()} loop gains",
                    ax=right.subplots(2, 1, sharex=True))
    return fig


def _fig8_page(data: ReportData):
    from sysid.plots import plot_tracking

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
    fig = _new_page(f"Fig. 8 - tracking ({data.system.upper()})", caption)
    plot_tracking(data.freq_hz, data.tracking, data.measured or None,
                  title=f"{data.system.upper()} tracking", labels=data.labels,
                  min_coherence=MIN_COHERENCE,
                  ax=fig.subplots(2, 1, sharex=True, height_ratios=[1.4, 1.0]))
    return fig


def _fig9_page(data: ReportData):
    from sysid.plots import plot_cutoff_vs_arm_inertia, plot_step_responses

    caption = (f"Fig. 9. (a) Tracking cut-off over J_arm of the {data.system.upper()} per "
               "controller (unstable loops left out, crosses mark the first unstable J_arm). "
               f"(b), (c) Unit-step responses theta_p/theta_p,ref at J_arm = 0 and "
               f"{data.options.step_J_arm:g} kg m^2 (simulation, free steering wheel). "
               + data.alpha1p.sentence(data.system))
    fig = _new_page(f"Fig. 9 - performance over J_arm ({data.system.upper()})", caption)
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


def _table_page(data: ReportData):
    from sysid.plots.tables import plot_table

    caption = ("Tracking cut-off f_c (first -3 dB crossing of |theta_p/theta_p,ref| from "
               "0.1 Hz) with its ratio to the classical controller at the same J_arm, the "
               "resonant peak of |theta_p/theta_p,ref|, and the phase margin at the plant input, "
               "per controller (columns) and arm inertia (rows); 'unstable' where the closed "
               "loop is unstable, – where a value does not exist.")
    fig = _new_page(f"Cut-off frequencies over J_arm ({data.system.upper()})", caption)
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


def _fit_pages(data: ReportData) -> list:
    """The fit figures (Fig. 2b–e look) through :mod:`sysid.plots.fit`, when a fit is given."""
    if data.fit is None:
        return []
    try:
        from sysid.plots import fit as fitplots
    except ImportError:
        log.info("sysid.plots.fit is not available: fit figures left out")
        return []
    func = getattr(fitplots, "plot_fit", None)
    if func is None:
        return []
    caption = ("Fig. 2. Measured (dots) against model (line) frequency responses of the fitted "
               "channels, magnitude, phase and coherence (section II-B).")
    fig = _new_page(f"Fig. 2 - identification ({data.system.upper()})", caption)
    func(data.fit, fig=fig, title="")
    return [fig]


def render_report(data: ReportData, path: str | os.PathLike) -> list[str]:
    """Draw ``data`` into a multi-page PDF at ``path`` (written atomically).

    The PDF carries fixed metadata (no creation or modification date, fixed producer),
    so two runs on the same input give the same bytes.

    Returns
    -------
    list of str
        The page titles, in order.
    """
    pdf = render_report_bytes(data)
    write_bytes(path, pdf[0])
    return pdf[1]


def render_report_bytes(data: ReportData) -> tuple[bytes, list[str]]:
    """The report PDF as bytes, and the page titles."""
    from sysid.plots.pages import pdf_bytes

    builders = [_title_page, _parameter_page, _fit_pages, _controller_page, _fig3_page,
                _fig5_page, _fig6_page, _fig8_page, _fig9_page, _table_page]
    meta = {"Title": f"{data.options.title} ({data.system.upper()})",
            "Author": "steering-sysid", "Subject": "system identification and control report",
            "Creator": f"steering-sysid {__version__}", "Producer": "steering-sysid (matplotlib)",
            "CreationDate": None, "ModDate": None}
    return pdf_bytes([lambda b=b: b(data) for b in builders], meta)


def write_report(parameter_file: ParameterFile, path: str | os.PathLike, **kwargs: Any
                 ) -> ReportData:
    """Compute (:func:`compute_report`) and render (:func:`render_report`) in one call."""
    data = compute_report(parameter_file, **kwargs)
    render_report(data, path)
    return data


def synthesize_for_report(parameter_file: ParameterFile) -> tuple[HinfDesign | None, str | None]:
    """Run the H∞ synthesis once for the report, if the synthesis module is available.

    Returns
    -------
    (HinfDesign or None, note or None)
        The design, or None with the reason (no synthesis module, infeasible, ...).
    """
    try:
        from sysid.controllers import synthesis
    except ImportError as exc:
        return None, f"H-infinity synthesis is not available in this installation ({exc.name})."
    system = parameter_file.system
    try:
        result = synthesis.default_hinf_synthesis(system, parameter_file.parameters)
    except SysidError as exc:
        return None, f"H-infinity synthesis failed: {str(exc).splitlines()[0]}"
    weights = result.weights
    return hinf_from_result(result, weights=weights, source="synthesized for this report"), None
