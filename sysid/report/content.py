"""Everything the PDF report shows, computed into one frozen :class:`ReportContent`.

:func:`compute_report` takes the identified system (a parameter file, and optionally
the fit result and measured closed-loop FRFs) and an optional H∞ design (a controller
file, :mod:`sysid.controllers.controller_file`), and computes tracking, the eq. (17)
responses, loop gains, the root locus over J_arm (eq. 19), the J_arm and c_p sweeps,
step responses and the cut-off table. Nothing here draws: the pages are
:mod:`sysid.plots.report_pages`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from sysid import analysis
from sysid.controllers.base import Controller
from sysid.controllers.classical import Alpha1pChoice, TorquePI
from sysid.controllers.controller_file import ControllerFile
from sysid.controllers.weights import HinfWeights, paper_weights
from sysid.frozen import freeze_fields
from sysid.identification.result import FitResult
from sysid.io.paramfile import ParameterFile
from sysid.jsonsafe import json_safe
from sysid.report.designs import controller_labels, report_controllers
from sysid.report.inputs import input_date
from sysid.robustness import ArmInertiaSweep, arm_inertia_sweep
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import gains_for

__all__ = ["C_P_GRID", "DEFAULT_J_ARM", "FREQ_HZ", "J_ARM_GRID_FIG3", "LOCUS_J_ARM",
           "MIN_COHERENCE", "STEP_J_ARM", "TABLE_J_ARM", "ReportContent", "ReportOptions",
           "compute_report", "fit_verdict", "root_locus"]

#: The arm inertia of the step responses, Fig. 9d/9f (Schenk 2021 estimate), kg·m².
STEP_J_ARM = 0.057
#: J_arm grid of Fig. 9a–b, kg·m².
DEFAULT_J_ARM = tuple(np.round(np.linspace(0.0, 0.4, 21), 4))
#: Rows of the cut-off table, kg·m².
TABLE_J_ARM = (0.0, 0.01, 0.03, 0.057, 0.1, 0.2)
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
#: J_arm grid of the robustness page (the controllers on plants sampled from the fit), kg·m².
ROBUST_J_ARM = (0.0, 0.01, 0.02, 0.03, 0.045, 0.057, 0.075, 0.1)
#: Plants sampled from the fit's uncertainty for the robustness page.
ROBUST_SAMPLES = 500


@dataclass(frozen=True)
class ReportOptions:
    """Options of :func:`compute_report` (explicit, no global configuration).

    Attributes
    ----------
    J_arm : tuple of float
        Grid of Fig. 9a–b, kg·m².
    table_J_arm : tuple of float
        Rows of the cut-off table, kg·m² (0 is always in).
    step_J_arm : float
        Second arm inertia of the step responses (Fig. 9d/f), kg·m².
    alpha1p_negative : float or None
        α1' < 0 of the static torque feedback; None: Table II for the EPAS, chosen by
        :func:`~sysid.controllers.classical.choose_negative_alpha1p` for the FFb.
    c_p, fig3_J_arm : tuple of float
        Grids of Fig. 3a (N·m/rad) and 3b (kg·m²).
    locus_J_arm : tuple of float
        Grid of the root locus, kg·m² (``inf``: the limit J_arm → ∞).
    samples, samples_seed : int
        Plants drawn from the fit's uncertainty for the robustness page, and their seed
        (0 samples: no page).
    robust_J_arm : tuple of float
        J_arm grid of the robustness page, kg·m².
    title : str
    date : str or None
        Date printed on the title page; None:
        :func:`~sysid.report.inputs.input_date` of the input files.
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
    samples: int = ROBUST_SAMPLES
    samples_seed: int = 0
    robust_J_arm: tuple[float, ...] = ROBUST_J_ARM


@dataclass(frozen=True)
class ReportContent:
    """Everything the report draws, computed by :func:`compute_report` (read-only).

    Attributes
    ----------
    system : str
    parameter_file : ParameterFile
    controllers : mapping key -> Controller
        See :func:`~sysid.report.designs.report_controllers`.
    labels : mapping key -> legend text
    alpha1p : Alpha1pChoice
        How α1' < 0 was chosen.
    freq_hz : ndarray
        Grid of every frequency response, Hz.
    tracking : mapping key -> ndarray
        θp/θp,ref on ``freq_hz`` (``"<key>:logged"``: the controller as logged).
    closed_loop : mapping key -> {"omega_s", "e", "M_tb"} -> ndarray
        Closed-loop responses per unit reference, eq. (17) (Fig. 5).
    targets : mapping output -> ndarray
        H∞ targets = inverse weights (Fig. 5); empty without weights.
    loop_gains : mapping key -> ndarray
        L1 at the plant input (L0 for the classical controller), J_arm = 0 (Fig. 6b).
    locus : ArmInertiaSweep
        Closed-loop eigenvalues over ``options.locus_J_arm`` (eq. 19, Fig. 6a).
    locus_controller : str
        Key of the controller of ``locus`` (``"hinf"`` if given, else ``"classical"``).
    sweep_J_arm : DataFrame
        Cut-off over J_arm per controller (Fig. 9a–b,
        :func:`sysid.analysis.sweep_arm_inertia`).
    fig3_c_p, fig3_J_arm : DataFrame
        Relative cut-off change over c_p (classical) and J_arm (classical, torque PI).
    steps : mapping J_arm -> key -> StepResponse
        Unit-step responses of the stable loops at J_arm = 0 and ``options.step_J_arm``.
    cutoff_table : tuple of mapping
        :func:`sysid.analysis.compare` rows over ``options.table_J_arm``.
    margins : mapping key -> Margins
        At J_arm = 0, loop broken at M_mot: phase, gain and balanced disk margins of
        the continuous loop (:func:`sysid.analysis.margins`; crossover frequencies not
        kept).
    sampled_margins : mapping key -> Margins
        The same for the 1 kHz sampled loop (ZOH plant, Euler controller), for the
        controllers with a discrete feedback form (not the ideal PID and its static
        torque feedback variants, whose d/dt ωp has none).
    measured : mapping key -> (freq_hz, response, coherence)
        Measured θp/θp,ref of closed-loop logs (Fig. 8).
    hinf : ControllerFile or None
        The H∞ design.
    sampled : SampledComparison or None
        The controllers on plants drawn from the fit's uncertainty
        (:func:`sysid.robustness.compare_samples`); None without [stderr] in the
        parameter file or with ``options.samples = 0``.
    robust_hinf : ControllerFile or None
        An H∞ design over the fitted uncertainty (``sysid synth --robust-to-fit``), shown
        beside the nominal one on the robustness page.
    fit : FitResult or None
        The fit behind the parameter file (Fig. 2).
    validations : tuple of Validation
        The model checked against logs in the time domain (:func:`sysid.validate`),
        one page each (``sysid report ... --validate LOG``).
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
    locus: ArmInertiaSweep
    locus_controller: str
    sweep_J_arm: pd.DataFrame
    fig3_c_p: pd.DataFrame
    fig3_J_arm: pd.DataFrame
    steps: Mapping[float, Mapping[str, analysis.StepResponse]]
    cutoff_table: tuple[Mapping[str, Any], ...]
    margins: Mapping[str, analysis.Margins]
    measured: Mapping[str, tuple] = field(default_factory=dict)
    sampled_margins: Mapping[str, analysis.Margins] = field(default_factory=dict)
    hinf: ControllerFile | None = None
    sampled: Any = None
    robust_hinf: ControllerFile | None = None
    fit: FitResult | None = None
    validations: tuple[Any, ...] = ()
    sources: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    date: str = ""
    options: ReportOptions = field(default_factory=ReportOptions)

    def __post_init__(self) -> None:
        freeze_fields(self, ("controllers", "labels", "freq_hz", "tracking", "closed_loop",
                             "targets", "loop_gains", "steps", "cutoff_table", "margins",
                             "sampled_margins", "measured", "validations", "sources", "notes"))

    @property
    def params(self) -> SteeringParameters:
        """The parameters of the report."""
        return self.parameter_file.parameters

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary: system, parameters, α1' choice, H∞, cut-off table, margins
        (continuous and 1 kHz sampled, J_arm = 0), notes."""
        return {
            "system": self.system, "parameters": self.params.as_dict(),
            "stderr": dict(self.parameter_file.stderr),
            "fit_ok": self.parameter_file.ok,
            "fit_reasons": list(self.parameter_file.reasons),
            "alpha1p_negative": {"value": self.alpha1p.value, "source": self.alpha1p.source},
            "controllers": list(self.controllers),
            "hinf": None if self.hinf is None else self.hinf.summary(),
            "sampled": None if self.sampled is None else json_safe(self.sampled.to_dict()),
            "cutoff_table": [dict(r) for r in self.cutoff_table],
            "margins": {k: m.summary() for k, m in self.margins.items()},
            "sampled_margins": {k: m.summary() for k, m in self.sampled_margins.items()},
            "sources": list(self.sources), "notes": list(self.notes), "date": self.date,
            "validations": [v.summary() for v in self.validations],
        }


def sampled_comparison(parameter_file: ParameterFile, controllers: Mapping[str, Controller],
                       options: ReportOptions) -> Any:
    """The controllers on ``options.samples`` plants drawn from the fit (the parameter file
    must carry [stderr])."""
    from sysid.robustness import PlantDistribution, compare_samples

    dist = PlantDistribution.from_parameter_file(parameter_file)
    return compare_samples(dist, controllers, options.robust_J_arm, n=options.samples,
                           seed=options.samples_seed)


def root_locus(params: SteeringParameters, controller: Controller,
               J_arm: Sequence[float] = LOCUS_J_ARM) -> ArmInertiaSweep:
    """Closed-loop eigenvalues on a J_arm grid (eq. 19); ``inf`` in the grid adds the limit.

    :func:`sysid.robustness.arm_inertia_sweep` of the loop A'_cl(p) of eq. (19), for
    the H∞ design as for the ideal PID of eq. (3).

    Parameters
    ----------
    params : SteeringParameters
    controller : Controller
    J_arm : sequence of float
        kg·m², increasing; a trailing ``inf`` is the limit J_arm → ∞ (p = 0).

    Returns
    -------
    ArmInertiaSweep

    References
    ----------
    Eq. (19), Remark 3.2, Fig. 6a.

    Examples
    --------
    >>> from sysid.controllers import ClassicalPosition
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> loc = root_locus(EPAS, ClassicalPosition.from_gains(EPAS_GAINS), (0.0, 0.1))
    >>> loc.eigenvalues.shape, loc.stable_up_to
    ((2, 5), 0.1)
    """
    J = np.asarray(J_arm, dtype=float)
    return arm_inertia_sweep(params, controller, J_arm=J[np.isfinite(J)],
                             include_limit=bool(np.isinf(J).any()))


def _targets(weights: HinfWeights, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """H∞ targets = inverse weights (section III-B): 1/W_zd, 1/W_z1, 1/W_z2."""
    return {"omega_s": 1.0 / weights.response("W_zd", freq_hz),
            "e": 1.0 / weights.response("W_z1", freq_hz),
            "M_tb": 1.0 / weights.response("W_z2", freq_hz)}


def fit_verdict(parameter_file: ParameterFile) -> str | None:
    """The report's sentence on a parameter file whose fit failed its checks (else None).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> fit_verdict(ParameterFile("epas", EPAS)) is None
    True
    >>> fit_verdict(ParameterFile("epas", EPAS, fit={"ok": False, "reasons": ["G23: NRMSE 0.9"]}))
    'NOT A RESULT: the fit behind these parameters failed its checks (G23: NRMSE 0.9).'
    """
    if parameter_file.ok is not False:
        return None
    why = "; ".join(parameter_file.reasons) or "no reason recorded"
    return f"NOT A RESULT: the fit behind these parameters failed its checks ({why})."


def row_margins(row: Mapping[str, Any], prefix: str = "") -> analysis.Margins:
    """The :class:`~sysid.analysis.Margins` of a :func:`sysid.analysis.compare` row
    (``prefix="sampled_"``: its sampled loop's); the crossover frequencies are not in
    the rows (None).

    Examples
    --------
    >>> from sysid.controllers import TorquePI
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> row = analysis.compare(EPAS, {"pi": TorquePI.from_gains(EPAS_GAINS)}, [0.0])[0]
    >>> m, ms = row_margins(row), row_margins(row, "sampled_")
    >>> m.disk_margin == row["disk_margin"], ms.disk_margin == row["sampled_disk_margin"]
    (True, True)
    """
    return analysis.Margins(
        row[f"{prefix}phase_margin_deg"], row[f"{prefix}gain_margin_db"], None, None,
        *(row[f"{prefix}{k}"] for k in analysis.DISK_KEYS), disk_skew=row.get("disk_skew"))


def compute_report(
    parameter_file: ParameterFile, *, hinf: ControllerFile | None = None,
    fit: FitResult | None = None, measured: Mapping[str, Any] | None = None,
    measured_controllers: Mapping[str, Controller] | None = None, sources: Sequence[str] = (),
    notes: Sequence[str] = (), options: ReportOptions | None = None,
    progress: Callable[[str], None] | None = None, robust_hinf: ControllerFile | None = None,
    validations: Sequence[Any] = (),
) -> ReportContent:
    """Compute every response, sweep and table the report shows.

    Parameters
    ----------
    parameter_file : ParameterFile
        The identified system (``sysid fit`` output) or a preset.
    hinf : ControllerFile, optional
        The H∞ design (:func:`sysid.controllers.controller_file.load_controller`, or
        :func:`~sysid.report.designs.synthesize_for_report`); without it the H∞ curves
        are left out and a note says so. Its weights, where the file names them, give
        the targets of Fig. 5 (else Table IV).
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
    robust_hinf : ControllerFile, optional
        An H∞ design over the fitted uncertainty, beside the nominal one on the
        robustness page.
    validations : sequence of Validation
        Time-domain validations of the model against logs (:func:`sysid.validate`),
        one page each.

    Returns
    -------
    ReportContent

    References
    ----------
    Eq. (3), (5), (17), (19); Fig. 3, 5, 6, 8, 9; Table II.
    """
    opt = options or ReportOptions()
    step = progress or (lambda _stage: None)
    system = parameter_file.system
    params = parameter_file.parameters
    notes_out = list(notes)
    verdict = fit_verdict(parameter_file)
    if verdict:
        notes_out.insert(0, verdict)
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
            labels[f"{k}:logged"] = c.label.replace("ω_p", r"$\omega_p$") + " as logged"
    closed = {k: analysis.closed_loop_responses(model0, c, f, ("omega_s", "e", "M_tb"))
              for k, c in controllers.items() if k != "torque_feedback_pos"}
    weights = None if hinf is None else hinf.design_weights(system)
    targets = _targets(paper_weights(system) if weights is None else weights, f)
    gains_L = {k: analysis.loop_gains(model0, c, f)["L1"] for k, c in controllers.items()
               if k != "torque_feedback_pos"}
    step("root locus over J_arm")
    locus_key = "hinf" if "hinf" in controllers else "classical"
    locus = root_locus(params, controllers[locus_key], opt.locus_J_arm)
    step("J_arm sweeps")
    sweep = analysis.sweep_arm_inertia(params, controllers, J_arm=opt.J_arm)
    fig3_c = analysis.sweep_rack_stiffness(params, {"classical": controllers["classical"]},
                                           c_p=opt.c_p)
    fig3_j = analysis.sweep_arm_inertia(
        params, {"classical": controllers["classical"],
                 "torque_pi": TorquePI.from_gains(gains_for(system))}, J_arm=opt.fig3_J_arm)
    step("step responses")
    steps: dict[float, dict[str, analysis.StepResponse]] = {}
    for j in (0.0, float(opt.step_J_arm)):
        m = SteeringModel(params, J_arm=j)
        steps[j] = {k: analysis.step_response(m, c, t_end_s=1.0, dt_s=1e-3)
                    for k, c in controllers.items() if close_loop(m, c).is_stable()}
    step("cut-off table")
    table_J = tuple(sorted({0.0, *(float(j) for j in opt.table_J_arm)}))
    table = tuple(analysis.compare(params, controllers, table_J))
    margins = {r["controller"]: row_margins(r) for r in table if r["J_arm"] == 0.0}
    sampled_margins = {r["controller"]: row_margins(r, "sampled_") for r in table
                       if r["J_arm"] == 0.0 and r.get("sampled_disk_margin") is not None}
    sampled = None
    if opt.samples and parameter_file.stderr:
        step(f"controllers on {opt.samples} plants sampled from the fit")
        on_samples = {k: c for k, c in controllers.items() if k != "torque_feedback_pos"}
        if robust_hinf is not None:
            on_samples["hinf_robust"] = robust_hinf.controller
            labels["hinf_robust"] = "H∞ (robust to the fit)"
        sampled = sampled_comparison(parameter_file, on_samples, opt)
    elif opt.samples:
        notes_out.append("No robustness page: the parameter file has no [stderr] (no fitted "
                         "uncertainty to sample plants from).")
    sources = tuple(str(s) for s in sources)
    return ReportContent(
        system=system, parameter_file=parameter_file, controllers=controllers, labels=labels,
        alpha1p=choice, freq_hz=f, tracking=tracking, closed_loop=closed, targets=targets,
        loop_gains=gains_L, locus=locus, locus_controller=locus_key, sweep_J_arm=sweep,
        fig3_c_p=fig3_c, fig3_J_arm=fig3_j, steps=steps, cutoff_table=table, margins=margins,
        sampled_margins=sampled_margins, measured=dict(measured or {}), hinf=hinf,
        sampled=sampled, robust_hinf=robust_hinf,
        fit=fit, validations=tuple(validations), sources=sources,
        notes=tuple(notes_out), date=opt.date or input_date(sources), options=opt,
    )
