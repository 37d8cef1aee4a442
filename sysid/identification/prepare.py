"""One log, ready for the fit: the steps before :func:`~sysid.identification.pipeline.fit_logs`.

:func:`prepare_log` loads a log (:func:`sysid.load`), refuses a system that contradicts
the one it records (:func:`~sysid.identification.gates.check_system`), estimates its FRFs
(:func:`sysid.estimate`), refuses a fit band outside its excited band
(:func:`~sysid.identification.gates.check_band`) and, when a fit band is given, estimates
over that band while keeping the log's detected excited band in the result (the verdict
of the fit checks the band against it). ``sysid fit``, the batch's rows
(:func:`sysid.fleet.fit_one`) and the report's inputs
(:func:`sysid.report.inputs_from_logs`) all prepare their logs with it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sysid.estimation import estimate
from sysid.identification.data import FitData
from sysid.identification.gates import check_band, check_system
from sysid.io import load
from sysid.recording import Recording

__all__ = ["PreparedLog", "prepare_log"]


@dataclass(frozen=True)
class PreparedLog:
    """A log ready for the fit.

    Attributes
    ----------
    recording : Recording
        The log as loaded.
    data : FitData
        Its measured FRFs (over the fit band when one was given); ``excited_band_hz`` is
        the excited band detected in the log either way.
    """

    recording: Recording
    data: FitData


def prepare_log(
    log: str | os.PathLike | Recording,
    *,
    signals: Any = None,
    system: str | None = None,
    i_mot: float | None = None,
    controller: Any = None,
    closed_loop: bool | None = None,
    band: tuple[float, float] | None = None,
    force: bool = False,
    system_label: str = "system",
    band_label: str = "band",
    band_hint: str = "",
    progress: Callable[[str], None] | None = None,
) -> PreparedLog:
    """Load a log, check it against the request and estimate its FRFs for the fit.

    Parameters
    ----------
    log : path-like or Recording
        The log file, or a recording already loaded (then nothing is loaded and
        ``signals`` is not used).
    signals : dict or str, optional
        Signal map, as :func:`sysid.load` takes it.
    system : {"epas", "ffb"}, optional
        The requested system: it must not contradict the log's metadata; default the
        log's.
    i_mot, controller, closed_loop : optional
        As :func:`sysid.estimate` takes them (default: the log's metadata).
    band : (f0, f1) Hz, optional
        The fit band: it must lie inside the log's excited band (the tolerance of
        :data:`~sysid.identification.gates.BAND_TOLERANCE`), and the FRFs are estimated
        over it.
    force : bool
        Estimate over ``band`` even outside the excited band (the fit's verdict then
        marks the result not ok).
    system_label, band_label : str
        How the system and the band are named in the messages (``"--system"``,
        ``"--band"`` for the CLI).
    band_hint : str
        Appended to the band's message (how to fit anyway).
    progress : callable, optional
        Called with ``"load NAME"`` before the load (a path only) and ``"FRF NAME"``
        before the estimate.

    Returns
    -------
    PreparedLog

    Raises
    ------
    ParameterError
        ``system`` contradicts the log's recorded system.
    FitError
        ``band`` lies outside the log's excited band (and not ``force``).
    LogFormatError, MissingSignalError
        From the load and the estimate.

    References
    ----------
    Section II-B (the measured FRFs the fit matches).

    Examples
    --------
    >>> from sysid.simulation import Sweep, recording_from_simulation, simulate_epas_open_loop
    >>> rec = recording_from_simulation(simulate_epas_open_loop(sweep=Sweep(0.5, 10.0, 10.0, 0.4),
    ...                                                         seed=0))
    >>> prepared = prepare_log(rec, system="epas")
    >>> prepared.data.method, [round(f, 2) for f in prepared.data.excited_band_hz]
    ('open_loop', [1.2, 9.27])
    >>> prepare_log(rec, band=(50.0, 100.0), band_label="--band", band_hint="pass --force")
    Traceback (most recent call last):
    ...
    sysid.errors.FitError: --band 50–100 Hz lies outside the excited band 1.2–9.27 Hz of \
sim-epas-seed0; pass --force
    """
    step = progress or (lambda _stage: None)
    if isinstance(log, Recording):
        rec = log
        name = Path(str(rec.metadata.source)).name
    else:
        name = Path(log).name
        step(f"load {name}")
        rec = load(log, signals=signals)
    check_system(system, rec, label=system_label)
    step(f"FRF {name}")
    kw = {"system": system, "i_mot": i_mot, "controller": controller,
          "closed_loop": closed_loop}
    data = estimate(rec, **kw)  # without the band: the detected excited band
    if band is not None:
        if not force:
            check_band(band, [data], label=band_label, hint=band_hint)
        data = _with_excited_band(estimate(rec, band=band, **kw), data.excited_band_hz)
    return PreparedLog(recording=rec, data=data)


def _with_excited_band(data: FitData, excited: tuple[float, float] | None) -> FitData:
    """``data`` (estimated over a fit band) carrying the log's detected excited band again."""
    closed = data.closed
    if closed is not None:
        closed = closed.replace(excited_band_hz=excited)
    return data.replace(excited_band_hz=excited, closed=closed)
