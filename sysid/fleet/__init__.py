"""Fleet and end-of-line identification: fit thousands of logs, one row per log.

``sysid.batch(paths, output)`` (= :func:`sysid.fleet.batch`) fits every log on its own —
the pipeline of ``sysid fit --per-file``, :func:`~sysid.fleet.row.fit_one` — locally
(this process or worker processes) or on a Dask cluster (``client=``/``scheduler=``),
streams the rows into ``output`` as they arrive (Parquet; CSV for a ``.csv`` name) and
returns the table.
A log that cannot be read or fitted is an error row; it never stops the batch.
``resume=True`` skips the logs (path and content hash) already in ``output`` (or in the
journal a killed run left beside it, ``<output>.partial.jsonl``). The run holds an
exclusive lock on ``output`` (:class:`~sysid.fleet.safety.OutputLock`), refuses an
output that is an input and reads regular files only (:mod:`sysid.fleet.safety`).

The table
---------
One row per log, sorted by ``order``: its columns, their types and meanings are
documented once, in ``docs/batch.md`` ("The table").

Acceptance limits (TOML, :func:`~sysid.fleet.limits.read_limits`)
-----------------------------------------------------------------
::

    system = "epas"          # optional
    max_nrmse = 0.2          # optional: largest NRMSE allowed on each channel
    require_ok = true        # optional, default true: a fit failing its checks fails
    [limits.c_tb]
    nominal = 160.0
    rel_tol = 0.1            # or abs_tol = 16.0 (SI unit of the parameter)

Outliers: per system over the fitted rows, robust z = 0.6745 (x - median) / MAD of each
parameter; beyond ``outlier_threshold`` (3.5) on any parameter flags the row.

Executors: ``client`` (a :class:`distributed.Client`) or ``scheduler`` (its address)
runs one task per log on a Dask cluster; otherwise ``workers`` local processes (default
the CPU count; 1: this process). Tasks ship file paths: workers must see the files.

Examples
--------
>>> import sysid, tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "results.csv"
>>> table = sysid.batch(["missing.mcap"], out, workers=1, progress=False)
>>> table.loc[0, ["file", "ok", "error_type"]].tolist()
['missing.mcap', None, 'FileNotFoundError']
"""

from __future__ import annotations

import contextlib
import glob
import logging
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd

from sysid.errors import LogFormatError, ParameterError, SchedulerLostError
from sysid.fleet.executors import Task, run_dask, run_processes, run_serial
from sysid.fleet.limits import (
    OUTLIER_THRESHOLD,
    Limits,
    Tolerance,
    apply_limits,
    flag_outliers,
    read_limits,
)
from sysid.fleet.row import (
    CHANNELS,
    COLUMNS,
    FIT_COLUMNS,
    PARAMETERS,
    FitOptions,
    error_row,
    file_hash,
    fit_one,
)
from sysid.fleet.safety import OutputLock, check_not_an_input, is_own_output, lock_path
from sysid.fleet.store import (
    ResultStore,
    journal_path,
    normalize,
    read_rows,
    read_table,
    write_table,
)
from sysid.progress import Progress

__all__ = [
    "CHANNELS", "COLUMNS", "FIT_COLUMNS", "OUTLIER_THRESHOLD", "PARAMETERS", "FitOptions",
    "Limits", "Tolerance", "apply_limits", "batch", "collect_paths", "error_row", "file_hash",
    "OutputLock", "fit_one", "flag_outliers", "journal_path", "lock_path", "read_limits",
    "read_table", "write_table",
]

log = logging.getLogger(__name__)


def _own_match(match: str, output: str | os.PathLike | None) -> bool:
    """A glob's match that is the batch's own output: its journal or lock, or the table
    when it reads as a batch table (a log named as the output stays, and is refused)."""
    if output is None or not is_own_output(match, output):
        return False
    if _identity_is(match, output):
        try:
            read_table(output)
        except (OSError, ValueError, LogFormatError, ParameterError):
            return False
    log.info("%s: the batch's own output, not an input", match)
    return True


def _identity_is(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def collect_paths(patterns: Iterable[str | os.PathLike] = (), *,
                  from_file: str | os.PathLike | None = None,
                  output: str | os.PathLike | None = None) -> list[str]:
    """The logs of a batch: ``patterns`` (paths or globs, ``**`` recursive) and the lines of
    ``from_file`` (one path or glob a line; blank lines and ``#`` comments skipped).

    A glob expands to its matches in sorted order; a plain path is kept as given (a
    missing file becomes an error row of the batch). Raises FileNotFoundError for a glob
    that matches nothing or a missing ``from_file``. With ``output``, a glob's matches
    leave out the batch's own files: the output table (when it is one), its journal and
    its lock (:func:`batch` refuses an output that is an input).
    """
    items = [str(p) for p in patterns]
    if from_file is not None:
        base = Path(from_file)
        for line in base.read_text(encoding="utf-8").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                items.append(line)
    out: list[str] = []
    for item in items:
        if glob.has_magic(item):
            matches = sorted(glob.glob(item, recursive=True))
            if not matches:
                raise FileNotFoundError(f"no log matches {item!r}")
            out.extend(m for m in matches if not Path(m).is_dir() and not _own_match(m, output))
        else:
            out.append(item)
    return out


class _Bar:
    """Progress over the batch: done, failed, remaining, rate (logs per minute)."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.bar = Progress(total, "starting", enabled=enabled)
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = time.perf_counter()

    def __enter__(self) -> _Bar:
        self.bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.__exit__(*exc)

    def row(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.failed += row.get("ok") is None
        rate = 60.0 * self.done / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.advance(1, f"failed {self.failed}, left {self.total - self.done}, "
                            f"{rate:.1f}/min")


def _hashes(paths: Sequence[str], threads: int = 8) -> list[str | None]:
    def one(p: str) -> str | None:
        try:
            return file_hash(p)
        except OSError:
            return None
        except LogFormatError:  # not a regular file: fitted again (an error row)
            return None

    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(one, paths))


def _resume_plan(tasks: list[Task], output: str | os.PathLike, retry_errors: bool
                 ) -> tuple[list[Task], list[dict[str, Any]]]:
    """The tasks still to fit and the rows kept, keyed on (file as given, content hash):
    two files of the same content are two logs, each with its own row."""
    done = read_rows(output)
    finished = {(r.get("file"), r["hash"]) for r in done
                if r.get("hash") and (r.get("ok") is not None or not retry_errors)}
    hashes = _hashes([t.path for t in tasks])
    todo = [t for t, h in zip(tasks, hashes, strict=True)
            if h is None or (t.file, h) not in finished]
    redo = {t.file for t in todo}
    kept = [r for r in done if r.get("file") not in redo]
    log.info("resume: %d of %d logs already done, %d to fit", len(tasks) - len(todo),
             len(tasks), len(todo))
    return todo, kept


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Silence distributed's loggers while a client that lost its scheduler closes (its
    reconnection attempts log tracebacks; the batch reports the loss in one line)."""
    loggers = [logging.getLogger(n) for n in list(logging.root.manager.loggerDict)
               if n == "distributed" or n.startswith("distributed.")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels, strict=True):
            lg.setLevel(lv)


def _stream(tasks: list[Task], options: FitOptions, client: Any, workers: int | None,
            window: int | None) -> Iterator[dict[str, Any]]:
    if client is not None:
        return run_dask(tasks, options, client, window=window)
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise ParameterError(f"batch: workers must be >= 1, got {n}")
    return (run_serial(tasks, options) if n == 1 or len(tasks) <= 1
            else run_processes(tasks, options, min(n, len(tasks)), window=window))


def _lost(exc: SchedulerLostError, where: str, done: int, total: int,
          output: str | os.PathLike | None) -> SchedulerLostError:
    kept = (f"the rows so far are in {output} and its journal; the same command with "
            "--resume (resume=True) continues" if output is not None else
            "no output table was given")
    reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return SchedulerLostError(f"the batch lost its Dask scheduler {where} after {done} of "
                              f"{total} rows ({reason}); {kept}")


def _finisher(limits: Limits | None, threshold: float) -> Callable[[pd.DataFrame], pd.DataFrame]:
    def finish(df: pd.DataFrame) -> pd.DataFrame:
        if limits is not None:
            df = apply_limits(df, limits)
        return flag_outliers(df, threshold=threshold)

    return finish


def batch(
    paths: Sequence[str | os.PathLike],
    output: str | os.PathLike | None = None,
    *,
    options: FitOptions | None = None,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    retry_errors: bool = False,
    limits: Limits | str | os.PathLike | None = None,
    outlier_threshold: float = OUTLIER_THRESHOLD,
    progress: bool | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    checkpoint_s: float = 30.0,
    window: int | None = None,
    wait: bool = False,
    **fit_options: Any,
) -> pd.DataFrame:
    """Fit every log on its own; one row per log (schema in ``docs/batch.md``).

    Parameters
    ----------
    paths : sequence of str or Path
        The logs (see :func:`collect_paths` for globs and list files).
    output : str or Path, optional
        Table written as the rows arrive (Parquet, or CSV for ``.csv``); None: nothing
        is written (and ``resume`` is not available).
    options : FitOptions, optional
        Options of each fit; or give them as keywords (``system=``, ``band=``, ...).
    client : distributed.Client, optional
        Run on this Dask cluster.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); a client is opened and closed.
    workers : int, optional
        Local worker processes when no cluster is given (default the CPU count; 1: fit
        in this process).
    resume : bool
        Skip the logs whose hash is already in ``output`` or its journal; their rows are
        kept. Error rows are kept too unless ``retry_errors``.
    limits : Limits or path, optional
        Acceptance limits (``pass``/``failing`` columns).
    outlier_threshold : float
        Robust z-score beyond which a unit is an outlier.
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    on_row : callable, optional
        Called with each new row once it is stored (the journal); an exception raised
        by it stops the batch (the rows so far are written, the journal kept).
    checkpoint_s : float
        Seconds between rewrites of ``output`` while the batch runs.
    window : int, optional
        Most tasks in flight (default: 4 per local worker, 1000 on a cluster).
    wait : bool
        When another batch holds ``output``'s lock: wait for it to end (default: raise
        :class:`~sysid.errors.OutputBusyError`). The lock (``fcntl.flock`` on
        ``<output>.lock``) is held for the whole run and released by the kernel when
        the process ends, however it ends.

    Returns
    -------
    pandas.DataFrame
        The whole table (resumed rows included), sorted by ``order``.

    Raises
    ------
    ParameterError
        Conflicting options (``client`` and ``scheduler``, ``resume`` without output,
        a limits file that does not parse); an output that is one of the inputs (by name
        or by file: a symlink, a hard link), before any work.
    OutputBusyError
        Another batch writes ``output`` (its lock, ``<output>.lock``, is held) and
        ``wait`` is False; the message names it (pid, host, since when).
    SchedulerLostError
        The Dask scheduler cannot be reached, or went away mid-run (the message says
        after how many rows; the rows so far are kept, ``resume`` continues).
    """
    if client is not None and scheduler is not None:
        raise ParameterError("batch: give client or scheduler, not both")
    if resume and output is None:
        raise ParameterError("batch: resume needs an output table")
    if options is None:
        options = FitOptions(**fit_options)
    elif fit_options:
        raise ParameterError("batch: give options or fit keywords, not both")
    if limits is not None and not isinstance(limits, Limits):
        limits = read_limits(limits)
    files = [str(p) for p in paths]
    tasks = [Task(i, os.path.abspath(f), f) for i, f in enumerate(files)]
    if output is None:
        return _run(tasks, None, [], options, client, scheduler, workers, limits,
                    outlier_threshold, progress, on_row, checkpoint_s, window)
    check_not_an_input(files, output)
    with OutputLock(output, wait=wait):
        kept: list[dict[str, Any]] = []
        if resume:
            tasks, kept = _resume_plan(tasks, output, retry_errors)
        return _run(tasks, output, kept, options, client, scheduler, workers, limits,
                    outlier_threshold, progress, on_row, checkpoint_s, window, resume=resume)


def _run(tasks: list[Task], output: str | os.PathLike | None, kept: list[dict[str, Any]],
         options: FitOptions, client: Any, scheduler: str | None, workers: int | None,
         limits: Limits | None, outlier_threshold: float, progress: bool | None,
         on_row: Callable[[dict[str, Any]], None] | None, checkpoint_s: float,
         window: int | None, *, resume: bool = False) -> pd.DataFrame:
    """The batch proper (:func:`batch`, once the output is locked and the plan made)."""
    finish = _finisher(limits, outlier_threshold)
    store = (ResultStore(output, rows=kept, finish=finish, checkpoint_s=checkpoint_s,
                         fresh=not resume) if output is not None else None)
    rows: list[dict[str, Any]] = list(kept)
    own_client = None
    complete = False
    try:
        if scheduler is not None:
            from distributed import Client

            try:
                client = own_client = Client(scheduler)
            except OSError as exc:
                raise SchedulerLostError(f"batch: cannot reach the Dask scheduler "
                                         f"{scheduler} ({exc})") from None
        stream = _stream(tasks, options, client, workers, window)
        with _Bar(len(tasks), progress) as bar:
            try:
                for row in stream:
                    if store is not None:
                        store.add(row)
                    rows.append(row)
                    bar.row(row)
                    if on_row is not None:
                        on_row(row)
            except SchedulerLostError as exc:
                where = scheduler or getattr(getattr(client, "scheduler", None), "address", "")
                raise _lost(exc, where, len(rows) - len(kept), len(tasks), output) from None
            finally:
                close = getattr(stream, "close", None)
                if close is not None:
                    close()
        complete = True
    finally:
        if own_client is not None:
            with _quiet_distributed():
                own_client.close()
        if store is not None:
            table = store.close(complete=complete)
    if store is None:
        df = pd.DataFrame(rows, columns=list(FIT_COLUMNS)).sort_values("order", kind="stable")
        table = normalize(finish(df.reset_index(drop=True)))
    return table
