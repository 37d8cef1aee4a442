"""One log, one row: the per-log work of a batch (:func:`fit_one`), run by every executor.

The same pipeline as ``sysid fit --per-file``: :func:`sysid.io.load` →
:func:`sysid.identification.prepare.prepare_log` (the gates: system, band; the FRF
estimate) → :func:`sysid.identification.pipeline.fit_logs` on the one log. Every failure
becomes an error row (:func:`error_row`); nothing a log holds can stop a batch.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sysid.system.parameters import SteeringParameters

__all__ = ["CHANNELS", "COLUMNS", "FIT_COLUMNS", "PARAMETERS", "FitOptions", "error_row",
           "file_hash", "fit_one"]

log = logging.getLogger(__name__)

#: The parameters of the model, one value and one standard-error column each.
PARAMETERS: tuple[str, ...] = tuple(SteeringParameters.names())
#: The channels whose NRMSE has a column (``nrmse_<channel>``).
CHANNELS: tuple[str, ...] = ("G23", "G33", "G43")

#: The columns :func:`fit_one` fills, in table order.
FIT_COLUMNS: tuple[str, ...] = (
    "order", "file", "hash", "system", "ok", "error_type", "error", "duration_s",
    "band_lo_hz", "band_hi_hz",
    *(c for p in PARAMETERS for c in (p, f"{p}_se")),
    *(f"nrmse_{c}" for c in CHANNELS),
    "cost", "warnings", "reasons", "start_time",
)
#: Every column of a batch table: the fit's, then the acceptance columns
#: (``pass``/``failing`` only when limits are given).
COLUMNS: tuple[str, ...] = (*FIT_COLUMNS, "pass", "failing", "outlier", "outlier_params")

_CHUNK = 1 << 20


@dataclasses.dataclass(frozen=True)
class FitOptions:
    """The options of one log's fit, those of ``sysid fit`` (picklable, sent to workers).

    Parameters
    ----------
    signals : dict or str, optional
        Signal map (a dict, or a TOML file every worker can read), as :func:`sysid.load`.
    system : {"epas", "ffb"}, optional
        Required system; a log recorded as another one is an error row.
    i_mot : float, optional
        Known gear ratio.
    band : (f0, f1) Hz, optional
        Fit band; a band outside a log's excited band is an error row unless ``force``.
    force : bool
        Fit outside the excited band anyway (the fit is then marked not ok).
    channels : tuple of str
        Channels of the cost.
    closed_loop : bool, optional
        Closed-loop log (indirect identification); default: the log's metadata.
    controller : dict, optional
        Controller spec of a closed-loop log (default: the log's metadata).
    weighting : {None, "ml"}
        The cost: None the summed NRMSE, "ml" maximum likelihood (as :func:`sysid.fit`).
    blas_threads : int or None
        BLAS threads during the fit (default 1: the same numbers in every executor, and
        no oversubscription with one task per core); None leaves the BLAS alone.
    """

    signals: Any = None
    system: str | None = None
    i_mot: float | None = None
    band: tuple[float, float] | None = None
    force: bool = False
    channels: tuple[str, ...] = CHANNELS
    closed_loop: bool | None = None
    controller: Mapping[str, Any] | None = None
    weighting: str | None = None
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(self.channels))
        if self.band is not None:
            object.__setattr__(self, "band", (float(self.band[0]), float(self.band[1])))


def file_hash(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's content, read in chunks of 1 MiB (bounded memory, any
    size); only a regular file is read (:func:`sysid.fleet.safety.open_regular`).

    Raises
    ------
    NotARegularFileError
        A FIFO, device, socket or directory (or a link to one): nothing is read from it.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "x.bin"; _ = p.write_bytes(b"abc")
    >>> file_hash(p)[:16]
    'ba7816bf8f01cfea'
    """
    from sysid.fleet.safety import open_regular

    h = hashlib.sha256()
    with open(open_regular(path), "rb", buffering=0) as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _blank(order: int, file: str) -> dict[str, Any]:
    row: dict[str, Any] = {c: math.nan for c in FIT_COLUMNS}
    row.update(order=int(order), file=str(file), hash=None, system=None, ok=None,
               error_type=None, error=None, warnings="", reasons="")
    return row


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def error_row(order: int, file: str, exc: BaseException, *, file_hash: str | None = None,
              duration_s: float = math.nan) -> dict[str, Any]:
    """The row of a log that could not be fitted: ``ok`` None, the error's type and message.

    >>> r = error_row(3, "bad.mcap", ValueError("no\\nsignals"))
    >>> r["ok"], r["error_type"], r["error"], r["order"]
    (None, 'ValueError', 'no signals', 3)
    """
    row = _blank(order, file)
    row.update(hash=file_hash, error_type=type(exc).__name__, error=_one_line(exc),
               duration_s=float(duration_s))
    return row


def _float(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


def _fit_row(path: Path, options: FitOptions, row: dict[str, Any]) -> None:
    import sysid.io
    from sysid.identification.pipeline import fit_logs
    from sysid.identification.prepare import prepare_log

    rec = sysid.io.load(path, signals=options.signals)
    row["system"] = rec.metadata.system  # kept by the error row of a later failure
    start_ns = rec.metadata.start_time_ns
    row["start_time"] = start_ns / 1e9 if start_ns else math.nan
    data = prepare_log(rec, system=options.system, i_mot=options.i_mot,
                       controller=options.controller, closed_loop=options.closed_loop,
                       band=options.band, force=options.force, system_label="system",
                       band_label="band", band_hint="force=True fits anyway").data
    result = fit_logs([data], channels=options.channels, band=options.band,
                      weighting=options.weighting)
    row["system"] = result.system
    row["ok"] = bool(result.ok)
    row["band_lo_hz"], row["band_hi_hz"] = (float(b) for b in result.band_hz)
    for p in PARAMETERS:  # a fixed parameter (i_mot, known) is not a result: NaN
        fitted = p in result.free
        row[p] = _float(result.values.get(p)) if fitted else math.nan
        row[f"{p}_se"] = _float(result.stderr.get(p)) if fitted else math.nan
    for c in CHANNELS:
        row[f"nrmse_{c}"] = _float(result.nrmse.get(c))
    row["cost"] = _float(result.cost)
    row["warnings"] = "; ".join(" ".join(str(w).split()) for w in result.warnings)
    row["reasons"] = "; ".join(" ".join(str(r).split()) for r in result.reasons)


def fit_one(path: str | os.PathLike, options: FitOptions | None = None, *, order: int = 0,
            file: str | None = None, **fit_options: Any) -> dict[str, Any]:
    """Fit one log on its own and return its row of the batch table (never raises for a log).

    Parameters
    ----------
    path : str or os.PathLike
        The log (absolute, or relative to the working directory of the process that runs
        this: a Dask worker's, for a cluster).
    options : FitOptions, optional
        The fit's options; or give them as keywords (``system="epas"``, ``band=(0.5, 15)``).
    order : int
        The log's position in the batch's input list (the ``order`` column).
    file : str, optional
        The path as the user gave it (the ``file`` column); default ``path``.

    Returns
    -------
    dict
        One row: the columns :data:`FIT_COLUMNS` (schema in ``docs/batch.md``). A log
        that cannot be read, lacks signals or cannot be fitted gives an error row:
        ``ok`` None, ``error_type`` the exception's class name (e.g. ``LogFormatError``),
        ``error`` its one-line message, the parameters NaN.

    Examples
    --------
    >>> row = fit_one("no/such/log.mcap", order=7)
    >>> row["order"], row["ok"], row["error_type"]
    (7, None, 'FileNotFoundError')
    """
    if options is None:
        options = FitOptions(**fit_options)
    elif fit_options:
        options = dataclasses.replace(options, **fit_options)
    label = str(path) if file is None else str(file)
    row = _blank(order, label)
    t0 = time.perf_counter()
    try:
        row["hash"] = file_hash(path)
        if options.blas_threads is None:
            _fit_row(Path(path), options, row)
        else:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=int(options.blas_threads), user_api="blas"):
                _fit_row(Path(path), options, row)
    except Exception as exc:  # noqa: BLE001 - a batch turns every failure of a log into a row
        log.info("%s: %s: %s", label, type(exc).__name__, exc)
        row = {**error_row(order, label, exc, file_hash=row["hash"]), "system": row["system"],
               "start_time": row["start_time"]}
    row["duration_s"] = time.perf_counter() - t0
    return row

