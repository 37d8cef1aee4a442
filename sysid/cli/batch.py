"""``sysid batch LOG... -o results.parquet``: fit each log on its own, one row per log.

The pipeline of ``sysid fit --per-file`` (:func:`sysid.fleet.fit_one`) over very many
logs, locally or on a Dask cluster, streamed into a table (:mod:`sysid.fleet`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from sysid.cli._common import (
    add_fit_options,
    check_output_file,
    fit_arguments,
    load_gains,
    print_json,
    scheduler_address,
)
from sysid.errors import ParameterError

EPILOG = """\
examples:
  sysid batch 'logs/**/*.mcap' -o results.parquet            # local processes, one per CPU
  sysid batch --from list.txt -o results.csv --workers 8
  sysid batch 'eol/*.mcap' --scheduler tcp://10.0.0.5:8786 -o eol.parquet --limits limits.toml
  sysid batch 'eol/*.mcap' -o eol.parquet --resume             # after a crash: only the rest
  sysid simulate --system epas --population 40 --spread 0.05 --duration 30 -o fleet/
  sysid batch 'fleet/*.mcap' -o fleet.parquet --limits fleet/limits.toml

LOG: paths or globs (quote them; ** is recursive); --from FILE adds one path or glob a
line. Each log is fitted on its own; a log that cannot be read or fitted becomes an error
row (ok empty, error_type and error filled) and never stops the batch. Rows are written
as they arrive: a journal OUTPUT.partial.jsonl (removed at the end) and the table,
rewritten every --checkpoint seconds; --resume skips the logs already in the table or
the journal, by path and content hash (--retry-errors fits the error rows again). Only
regular files are read: a FIFO, device or socket in the list is an error row "not a
regular file". The table, its journal and its lock are never inputs (a glob's matches
leave them out); an -o that is an input (also through a symlink or a hard link) exits 2.

Lock: one batch at a time writes a table. The batch holds an exclusive lock (flock) on
OUTPUT.lock, beside the table, for the whole run (the file names its pid, host and
start; the kernel releases it when the batch ends, however it ends). A second batch on
the same -o exits 2 with one line naming the running one; --wait queues it behind.

Stopping: Ctrl-C (exit 130) and SIGTERM (exit 143) write the table of the rows so far,
keep the journal and print one line; --resume continues. Local workers end with
the batch, also when it is killed (SIGKILL); the workers of a --scheduler cluster stay.
A lost Dask scheduler ends the batch (exit 2) with the count of rows done.

CSV tables: a text cell that a spreadsheet would run as a formula (starting with =, +,
- not followed by a number, @, a tab or CR) is written with a leading ' (one more ' when
it already starts with ' and such a character); sysid.fleet.read_table removes it, so
every file name reads back as it was.

Executors: --scheduler ADDR (or SYSID_SCHEDULER) runs one task per log on a Dask cluster
(pip install 'steering-sysid[dask]'); the workers must see the log files under the same
paths (relative paths are made absolute here). Start its workers with --nthreads 1 for
the same numbers as a local run. Otherwise --workers N local processes (default: the CPU
count; 1 fits in this process).

--limits FILE (TOML): per parameter a nominal and a tolerance, top-level max_nrmse and
optionally system; adds the columns pass and failing:
  system = "epas"
  max_nrmse = 0.2
  [limits.c_tb]
  nominal = 160.0
  rel_tol = 0.1        # or abs_tol = 16.0
Every row also gets outlier / outlier_params: a robust z-score (median/MAD per system)
beyond --outlier-threshold on some parameter, for the units that pass. The columns are
listed in docs/batch.md.

--json: a summary (output, counts of logs, fitted, skipped, ok, errors, pass, fail,
outliers, wall time, logs per minute) on stdout.

exit status: 0 the table is written (also with failing units and error rows); 2 bad
input, -o taken by another batch (without --wait), -o an input, a lost scheduler, a
table or journal that cannot be written (the message names the file); 130 Ctrl-C;
143 SIGTERM.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "batch", help="fit many logs, each on its own, into one table (fleet, end of line)",
        description="Fit every log on its own (as sysid fit --per-file), locally or on a Dask "
                    "cluster, one row per log in a Parquet or CSV table.", epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("logs", nargs="*", metavar="LOG", help="log files or globs")
    p.add_argument("--from", dest="from_file", metavar="LIST",
                   help="file with one log path or glob a line")
    p.add_argument("-o", "--output", default="results.parquet", metavar="TABLE",
                   help="output table: .parquet (default results.parquet) or .csv")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: the CPU count)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="Dask scheduler address, e.g. tcp://host:8786 (default: "
                        "$SYSID_SCHEDULER, else local processes)")
    p.add_argument("--resume", action="store_true",
                   help="skip the logs already in the output (by content hash)")
    p.add_argument("--retry-errors", action="store_true",
                   help="with --resume: fit the logs of error rows again")
    p.add_argument("--limits", metavar="TOML", help="acceptance limits (pass/failing columns)")
    p.add_argument("--outlier-threshold", type=float, default=3.5, metavar="Z",
                   help="robust z-score of an outlier (default 3.5)")
    p.add_argument("--wait", action="store_true",
                   help="when another batch writes the same -o: wait for it to end "
                        "(default: exit 2 naming it)")
    p.add_argument("--checkpoint", type=float, default=30.0, metavar="S",
                   help="seconds between rewrites of the table (default 30)")
    add_fit_options(p.add_argument_group("fit (as sysid fit)"))
    p.add_argument("--json", action="store_true", help="print a summary as JSON on stdout")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace):
    from sysid.fleet import FitOptions

    band, channels = fit_arguments(args)
    signals = os.path.abspath(args.signals) if args.signals else None
    controller = None
    if args.gains:
        controller = load_gains(args.gains)
        if not isinstance(controller, dict):  # a controller object: its spec goes to workers
            controller = controller.to_spec()
    return FitOptions(signals=signals, system=args.system, i_mot=args.i_mot, band=band,
                      force=args.force, channels=channels,
                      closed_loop=True if args.closed_loop or controller else None,
                      controller=controller,
                      weighting=None if args.weighting == "nrmse" else args.weighting)


def run(args: argparse.Namespace) -> int:
    import sysid.fleet

    paths = sysid.fleet.collect_paths(args.logs, from_file=args.from_file, output=args.output)
    if not paths:
        raise ParameterError("no logs given (LOG... or --from LIST)")
    options = _options(args)
    limits = sysid.fleet.read_limits(args.limits) if args.limits else None
    check_output_file(args.output, "-o")
    if args.retry_errors and not args.resume:
        raise ParameterError("--retry-errors needs --resume")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers: expected N >= 1, got {args.workers}")
    scheduler = scheduler_address(args.scheduler)
    fitted = 0

    def count(row: dict) -> None:
        nonlocal fitted
        fitted += 1

    t0 = time.perf_counter()
    table = sysid.fleet.batch(
        paths, args.output, options=options, scheduler=scheduler, workers=args.workers,
        resume=args.resume, retry_errors=args.retry_errors, limits=limits,
        outlier_threshold=args.outlier_threshold, checkpoint_s=args.checkpoint, on_row=count,
        wait=args.wait)
    wall = time.perf_counter() - t0
    errors = int(table["ok"].isna().sum())
    summary = {
        "output": str(args.output), "logs": len(paths), "rows": len(table), "fitted": fitted,
        "skipped": len(paths) - fitted, "ok": int((table["ok"] == True).sum()),  # noqa: E712
        "not_ok": int((table["ok"] == False).sum()), "errors": errors,  # noqa: E712
        "pass": int((table["pass"] == True).sum()) if "pass" in table else None,  # noqa: E712
        "fail": int((table["pass"] == False).sum()) if "pass" in table else None,  # noqa: E712
        "outliers": int(table["outlier"].sum()), "wall_s": wall,
        "logs_per_min": 60.0 * fitted / wall if wall > 0 else None,
        "executor": f"dask {scheduler}" if scheduler else (
            "serial" if args.workers == 1 else f"processes ({args.workers or os.cpu_count()})"),
    }
    if args.json:
        print_json(summary)
        return 0
    out = sys.stdout
    out.write(f"{summary['fitted']} logs fitted ({summary['skipped']} skipped as done) in "
              f"{wall:.1f} s, {summary['logs_per_min'] or 0:.1f} logs/min; {summary['ok']} ok, "
              f"{summary['not_ok']} not ok, {errors} errors\n")
    if limits is not None:
        out.write(f"limits: {summary['pass']} pass, {summary['fail']} fail\n")
        for r in table[table["pass"] == False].itertuples():  # noqa: E712
            out.write(f"  FAIL {r.file}: {r.failing}\n")
    for r in table[table["outlier"]].itertuples():
        out.write(f"  outlier {r.file}: {r.outlier_params}\n")
    for r in table[table["ok"].isna()].itertuples():
        out.write(f"  error {r.file}: {r.error_type}: {r.error}\n")
    out.write(f"wrote {args.output}\n")
    return 0


__all__ = ["register", "run"]
