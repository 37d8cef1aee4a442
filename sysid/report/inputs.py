"""What the report is computed from: the identified system from logs, and the input date.

:func:`inputs_from_logs` loads sweep logs, estimates their FRFs, fits the 2-DOF model
(section II-B; closed-loop logs by the indirect route) and keeps the measured tracking
θp/θp,ref of each closed-loop log for Fig. 8. :func:`input_date` dates the report by
its inputs, so that the output depends on the inputs only.
"""

from __future__ import annotations

import datetime as dt
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sysid.controllers.base import Controller
from sysid.identification.pipeline import fit_logs
from sysid.identification.prepare import prepare_log
from sysid.identification.result import FitResult
from sysid.io.paramfile import ParameterFile
from sysid.report.designs import report_key

__all__ = ["ReportInputs", "input_date", "inputs_from_logs"]


@dataclass(frozen=True)
class ReportInputs:
    """The identified system and the measurements the report draws, from logs.

    Attributes
    ----------
    parameter_file : ParameterFile
        The fitted parameters, as ``sysid fit`` would write them.
    fit : FitResult
    measured : mapping key -> (freq_hz, response, coherence)
        Measured θp/θp,ref of a closed-loop log within its sweep band, per report
        controller key (:func:`~sysid.report.designs.report_key`).
    measured_controllers : mapping key -> Controller
        The controller as it ran in that log.
    sources : tuple of str
        The log paths.
    notes : tuple of str
        Remarks for the title page (which logs were fitted, which drawn, fit warnings).
    """

    parameter_file: ParameterFile
    fit: FitResult
    measured: Mapping[str, tuple] = field(default_factory=dict)
    measured_controllers: Mapping[str, Controller] = field(default_factory=dict)
    sources: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()


def inputs_from_logs(paths: Sequence[str | os.PathLike], *, signals: str | None = None,
                     system: str | None = None,
                     progress: Callable[[str], None] | None = None) -> ReportInputs:
    """Load, estimate and fit the logs; keep the measured tracking of closed-loop logs.

    Open-loop logs are fitted when there are any (closed-loop ones then only give the
    measured tracking of Fig. 8), else the closed-loop logs (indirect route).

    Parameters
    ----------
    paths : sequence of path-like
        Sweep logs (MCAP, CSV, ...) of one system.
    signals : str, optional
        Signal map (TOML path) for the logs.
    system : {"epas", "ffb"}, optional
        Default: the logs' metadata.
    progress : callable, optional
        Called with a short stage name before each log and before the fit.

    Returns
    -------
    ReportInputs

    Raises
    ------
    ParameterError
        ``system`` contradicts the system recorded in a log
        (:func:`~sysid.identification.prepare.prepare_log`).

    References
    ----------
    Section II-B (identification), Fig. 8 (measured tracking).
    """
    step = progress or (lambda _stage: None)
    notes: list[str] = []
    logs = []
    for path in paths:
        step(f"load {Path(path).name}")  # one stage per log: its load and FRF estimate
        logs.append(prepare_log(path, signals=signals, system=system).data)
    open_ = [f for f in logs if f.closed is None]
    closed = [f for f in logs if f.closed is not None]
    to_fit = open_ or closed
    if open_ and closed:
        notes.append(f"{len(open_)} open-loop log(s) fitted; {len(closed)} closed-loop log(s) "
                     "used only for the measured tracking of Fig. 8.")
    step("fit")
    result = fit_logs(to_fit)
    measured: dict[str, tuple] = {}
    logged: dict[str, Controller] = {}
    for path, f in zip(paths, logs, strict=True):
        if f.closed is None or f.controller is None:
            continue
        if "theta_p/theta_p_ref" not in f.closed.channels:
            continue
        closed_data = f.closed
        band = closed_data.excited_band_hz
        if band is not None:  # outside the sweep band the estimate is noise
            closed_data = closed_data.select(*band)
        ch = closed_data.get("theta_p/theta_p_ref")
        key = report_key(f.controller)
        if key in measured:
            notes.append(f"{Path(path).name}: a second closed-loop log of the {key} controller "
                         "is not drawn in Fig. 8.")
            continue
        measured[key] = (ch.freq_hz, ch.response, ch.coherence)
        logged[key] = f.controller
        notes.append(f"Fig. 8 measured '{key}': {Path(path).name}, controller in the log: "
                     f"{f.controller.label}.")
    notes += [f"fit: {w}" for w in result.warnings]
    return ReportInputs(parameter_file=result.to_parameter_file(to_fit[0].system), fit=result,
                        measured=measured, measured_controllers=logged,
                        sources=tuple(str(p) for p in paths), notes=tuple(notes))


def input_date(paths: Sequence[str | os.PathLike]) -> str:
    """The date printed on the title page: of the inputs, not of the run.

    ``SOURCE_DATE_EPOCH`` (reproducible builds) if set, else the newest modification
    time of the files in ``paths``; "not recorded" without either.

    Parameters
    ----------
    paths : sequence of path-like
        The input files (those that do not exist are passed over).

    Returns
    -------
    str
        ``"YYYY-MM-DD HH:MM UTC"`` or ``"not recorded"``.
    """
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
    return dt.datetime.fromtimestamp(int(ts), dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
