"""Figures of the paper, drawn from computed results (matplotlib is imported only here).

Every function takes results computed by :mod:`sysid.analysis`, :mod:`sysid.fit`,
:mod:`sysid.robustness` or :mod:`sysid.report`, an optional ``ax``/``fig``, and returns
a :class:`Drawn` (figure, axes, artists per curve); none recomputes a response.
Figures are made with :class:`matplotlib.figure.Figure` directly, never through
pyplot's global state. Styles (colours per controller, Hz/dB/deg axes) are in
:mod:`sysid.plots.style`.

========================================  =====================================
paper                                     function
========================================  =====================================
Fig. 2b–e measured vs model FRF           :mod:`sysid.plots.fit`
Fig. 3 cut-off change over c_p, J_arm     :func:`plot_cutoff_change`
Fig. 5 closed loop and H∞ targets         :func:`plot_closed_loop_targets`
Fig. 6a root locus over J_arm             :func:`plot_root_locus`
Fig. 6b–c loop gains L0, L1, L1,H∞        :func:`plot_loop_gains`
Fig. 8 tracking θp/θp,ref                 :func:`plot_tracking`
Fig. 9a–b cut-off over J_arm              :func:`plot_cutoff_vs_arm_inertia`
Fig. 9c–f step responses                  :func:`plot_step_responses`
cut-off bands over the fit's uncertainty  :func:`plot_sampled_cutoff`
tables of the report                      :func:`plot_table`
the report's pages, the PDF               :mod:`sysid.plots.report_pages`
                                          (:func:`write_report_pdf`)
fleet: histograms, control charts, PDF    :mod:`sysid.plots.fleet`
                                          (:func:`~sysid.plots.fleet.write_fleet_pdf`)
========================================  =====================================
"""

from sysid.plots._drawn import Drawn
from sysid.plots.comparison import (
    plot_closed_loop_targets,
    plot_cutoff_change,
    plot_cutoff_vs_arm_inertia,
    plot_step_responses,
    plot_tracking,
)
from sysid.plots.robustness import plot_loop_gains, plot_root_locus, plot_sampled_cutoff
from sysid.plots.tables import plot_table

__all__ = [
    "Drawn",
    "plot_fit",
    "plot_closed_loop_targets",
    "plot_cutoff_change",
    "plot_cutoff_vs_arm_inertia",
    "plot_loop_gains",
    "plot_root_locus",
    "plot_sampled_cutoff",
    "plot_step_responses",
    "plot_table",
    "plot_tracking",
    "report_pdf_bytes",
    "write_report_pdf",
]


def __getattr__(name: str):
    # Fig. 2b–e (sysid.plots.fit) and the report's pages (which import the report's
    # computation) are imported on first use
    if name == "plot_fit":
        from sysid.plots.fit import plot_fit

        return plot_fit
    if name in ("report_pdf_bytes", "write_report_pdf"):
        from sysid.plots import report_pages

        return getattr(report_pages, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
