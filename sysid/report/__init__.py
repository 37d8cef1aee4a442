"""What the PDF report computes; its pages are drawn by :mod:`sysid.plots.report_pages`.

=================================  =====================================================
module                             holds
=================================  =====================================================
:mod:`sysid.report.inputs`         the identified system from logs (:func:`inputs_from_logs`),
                                   the date of the inputs (:func:`input_date`)
:mod:`sysid.report.designs`        the controllers compared (:func:`report_controllers`),
                                   their labels, the H∞ design (:func:`synthesize_for_report`)
:mod:`sysid.report.content`        :func:`compute_report` -> the frozen :class:`ReportContent`
                                   (JSON-safe ``summary()``)
:mod:`sysid.report.fleet`          the fleet report of a ``sysid batch`` table:
                                   :func:`~sysid.report.fleet.compute_fleet` -> the frozen
                                   :class:`~sysid.report.fleet.FleetContent`; verdicts against
                                   the batch's limits (:mod:`sysid.fleet.limits`)
=================================  =====================================================

The H∞ design comes from a controller file
(:func:`sysid.controllers.controller_file.load_controller`) or is synthesized once.
Computing apart from drawing, a report is made in two calls::

    content = compute_report(parameter_file, hinf=design)
    titles = sysid.plots.report_pages.write_report_pdf(content, "report.pdf")

The α1' < 0 rule of Proposition 3.1 is
:func:`sysid.controllers.classical.choose_negative_alpha1p`.
"""

from __future__ import annotations

from sysid.report.content import (
    C_P_GRID,
    DEFAULT_J_ARM,
    FREQ_HZ,
    J_ARM_GRID_FIG3,
    LOCUS_J_ARM,
    MIN_COHERENCE,
    STEP_J_ARM,
    TABLE_J_ARM,
    ReportContent,
    ReportOptions,
    compute_report,
    fit_verdict,
    root_locus,
)
from sysid.report.designs import (
    EPAS_POSITIVE_ALPHA1P,
    HINF_LABEL,
    controller_labels,
    report_controllers,
    report_key,
    synthesize_for_report,
)
from sysid.report.inputs import ReportInputs, input_date, inputs_from_logs

__all__ = [
    "C_P_GRID",
    "DEFAULT_J_ARM",
    "EPAS_POSITIVE_ALPHA1P",
    "FREQ_HZ",
    "HINF_LABEL",
    "J_ARM_GRID_FIG3",
    "LOCUS_J_ARM",
    "MIN_COHERENCE",
    "STEP_J_ARM",
    "TABLE_J_ARM",
    "ReportContent",
    "ReportInputs",
    "ReportOptions",
    "compute_report",
    "controller_labels",
    "fit_verdict",
    "input_date",
    "inputs_from_logs",
    "report_controllers",
    "report_key",
    "root_locus",
    "synthesize_for_report",
]
