"""``sysid fit LOG...``: load sweep logs, estimate their FRFs, fit the 2-DOF steering model.

Prints a table like the paper's Table I (values, standard errors, per-channel
RMSE), writes ``DIR/<system>/parameters.toml`` (the parameter file of
``docs/architecture.md``) and the fit figures (``DIR/<system>/fit.png``: measured vs
model magnitude/phase and coherence per channel), always one directory per system,
however many systems the logs hold; with ``--per-file`` the same files in
``DIR/<system>/<log stem>/``. The FRFs come from the estimation stage (:func:`sysid.estimate`, the
same as ``sysid frf``), the fit from :func:`sysid.identification.pipeline.fit_logs`.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sysid.cli._common import (
    Progress,
    add_fit_options,
    fit_arguments,
    load_gains,
    print_json,
)
from sysid.errors import ParameterError

EPILOG = """\
examples:
  sysid fit datasets/*.mcap                      # one fit per system, fit-out/<system>/
  sysid fit logs/epas_*.mcap -o out --json       # machine-readable result
  sysid fit run1.mcap run2.mcap --per-file       # one fit per log, fit-out/<system>/<stem>/
  sysid fit rig.mcap --system ffb --closed-loop --gains gains.toml --band 0.2,14
  sysid fit bench.csv --signals map.toml --system epas --i-mot 25

--gains FILE: TOML or JSON holding a controller spec (e.g. type = "classical",
beta0 = 15, beta1 = 5, beta2 = 0.325, beta3 = 0.00035, omega_filter_hz = 15),
or just the Table II gains (a classical controller; alpha1p adds static torque
feedback); the words "epas" or "ffb" take the paper's Table II gains (FFb with
its 15 Hz omega_p filter). Closed-loop logs written by `sysid simulate` carry
their controller and need no --gains.

Several logs of one system are fitted together: the cost is the mean over the
logs of each log's summed NRMSE. Logs of different systems are fitted
separately. Output: DIR/<system>/parameters.toml and DIR/<system>/fit.png (and
fit_closed_loop.png for a closed-loop log), whatever the number of systems; with
--per-file DIR/<system>/<log stem>/. The output paths are checked before the
work starts (exit 2, nothing written).

Gates (exit 2, nothing written): --band must lie inside every log's excited band
(10 % below its lower, 5 % above its upper edge allowed; --force fits anyway and
marks the result not ok); --system must not contradict a log's recorded system.

--json: one fit's object (several fits: {"fits": [...]}), each with "system", the
parameters with value, stderr and unit, per-channel rmse/nrmse, "files" (the logs read)
and "written" (the files written; with several fits also at the top level).
A fit that fails its checks (a relative standard error above 100 %, an NRMSE
above 0.2, a parameter on a bound, a singular Jacobian, a forced band) is still
written, under a "NOT A RESULT" banner, with ok = false and its reasons in the
JSON and the parameter file.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fit", help="fit the 2-DOF steering model to sweep logs",
        description="Load sweep logs, estimate their FRFs and fit the 2-DOF steering model "
                    "(paper section II-B).", epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="log files (MCAP, CSV, Parquet, MAT, MF4)")
    add_fit_options(p)
    p.add_argument("--per-file", action="store_true", help="fit each log on its own")
    p.add_argument("-o", "--output", default="fit-out", metavar="DIR",
                   help="output directory, one subdirectory per system (default: fit-out)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="processes for the logs and the systems (default: the usable CPUs, "
                        "at most one per log, each on one BLAS thread; 1: all in this "
                        "process); the results are the same for any N")
    p.set_defaults(func=run)


def _json_object(result, written: list[str]) -> dict[str, Any]:
    from sysid.system.parameters import SteeringParameters

    s = result.summary()
    out = {
        "system": s["system"],
        "written": list(written),
        "parameters": {n: s["parameters"][n] for n in SteeringParameters.names()},
        "rmse": s["rmse"],
        "nrmse": s["nrmse"],
        "band_hz": s["band_hz"],
        "files": s["files"],
        "method": s["method"],
        "ok": s["ok"],
        "reasons": s["reasons"],
        "cost": s["cost"],
        "warnings": s["warnings"],
        "starts": {"tried": s["starts_tried"], "agreeing": s["starts_agreeing"],
                   "sentence": s["starts"]},
        "sampling": s["sampling"],
    }
    if "c_p" in s["parameters"]:
        out["c_p"] = s["parameters"]["c_p"]
    if "direct_closed_loop" in s:
        d = s["direct_closed_loop"]
        out["direct_closed_loop"] = {
            "parameters": {n: d["parameters"][n] for n in SteeringParameters.names()},
            "rmse": d["rmse"], "nrmse": d["nrmse"], "cost": d["cost"],
            "ok": d["ok"], "reasons": d["reasons"], "warnings": d["warnings"],
        }
    return out


def _spread(results) -> dict[str, Any]:
    from sysid.identification.pipeline import spread
    from sysid.system.parameters import SteeringParameters

    sp = spread(results)
    return {n: sp[n] for n in SteeringParameters.names() if n in sp}


@dataclass(frozen=True)
class _Fitted:
    """What the command prints of one fit, made where the fit ran (a worker's FitResult
    holds its model's closures, which cannot travel back): enough for the warnings, the
    table, the JSON and the spread of per-file fits."""

    system: str
    files: tuple[str, ...]
    ok: bool
    reasons: tuple[str, ...]
    values: dict[str, float]
    json: dict[str, Any]
    table: str
    written: list[str]


def _fitted(result, written: list[str]) -> _Fitted:
    heading = f"{result.system}: {result.method} fit of {len(result.files)} log(s): " + \
        ", ".join(Path(f).name for f in result.files)
    return _Fitted(system=result.system, files=tuple(result.files), ok=bool(result.ok),
                   reasons=tuple(result.reasons), values=dict(result.values),
                   json=_json_object(result, written), table=_table(result, heading),
                   written=list(written))


def _png(drawn) -> bytes:
    """The figure as PNG, with a fixed layout (the constrained layout costs more than the
    drawing)."""
    import io

    fig = drawn.fig
    fig.set_layout_engine(None)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.08, top=0.9, wspace=0.32, hspace=0.12)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


#: Files a fit may write into its directory.
_OUTPUT_FILES = ("parameters.toml", "fit.png", "fit_closed_loop.png")


def _result_dir(out_dir: Path, system: str, source: str, per_file: bool) -> Path:
    """Where one fit goes: ``DIR/<system>/``, with --per-file ``DIR/<system>/<log stem>/``."""
    return out_dir / system / Path(source).stem if per_file else out_dir / system


def _check_outputs(out_dir: Path, logs, per_file: bool) -> None:
    """Every directory and file the fits will write can be written (nothing is created)."""
    from sysid.cli._common import check_output_dir, check_output_file

    seen: dict[Path, str] = {}
    for lg in logs:
        d = _result_dir(out_dir, lg.system, lg.source, per_file)
        if per_file and d in seen:
            raise ParameterError(
                f"--per-file: {Path(seen[d]).name} and {Path(lg.source).name} would both be "
                f"written to {d}; give the logs distinct file names")
        seen[d] = lg.source
        check_output_dir(d, "-o")
        for name in _OUTPUT_FILES:
            check_output_file(d / name, "-o")


def _files(result, directory: Path, stem: str = "fit") -> list[tuple[Path, bytes]]:
    """What a fit writes into ``directory``: its parameter file and figures, as bytes."""
    from sysid.plots.fit import plot_fit

    files = [(directory / "parameters.toml",
              result.to_parameter_file().to_toml().encode("utf-8")),
             (directory / f"{stem}.png", _png(plot_fit(result)))]
    if result.direct is not None:
        files.append((directory / f"{stem}_closed_loop.png",
                      _png(plot_fit(result.direct,
                                    title=f"{result.system} direct closed-loop fit"))))
    return files


def _write_files(files: list[tuple[Path, bytes]]) -> None:
    """Each file written atomically (its directory created), in order."""
    from sysid.io.atomic import write_bytes

    for path, data in files:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, data)


def _table(result, heading: str) -> str:
    lines = [heading, "=" * len(heading), result.table()]
    if result.direct is not None:
        d = result.direct
        lines.append("")
        lines.append("direct closed-loop fit (model + known controller vs measured θp/θp,ref, "
                     "M_tb/θp,ref):")
        for n in result.free:
            se = d.stderr.get(n)
            se_txt = f"± {se:.3g}" if se is not None and math.isfinite(se) else ""
            lines.append(f"  {n:<6} {d.values[n]:>12.5g} {se_txt}")
        lines.append("  " + ", ".join(f"NRMSE {k} {v:.4f}" for k, v in d.nrmse.items()))
        if not d.ok:
            lines.append("  the direct fit failed its checks: " + "; ".join(d.reasons))
    return "\n".join(lines)


def _check_paths(logs) -> list[Path]:
    """The log arguments as paths, each an existing file."""
    paths = [Path(p) for p in logs]
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f"log not found: {p}")
        if p.is_dir():
            raise IsADirectoryError(f"{p} is a directory; give the log files (e.g. {p}/*.mcap)")
    return paths


def _log_stages(bar: Progress):
    """``progress`` of one log's :func:`~sysid.identification.prepare.prepare_log` on the bar:
    the load starts the log's two steps, the FRF estimate ends the first."""
    steps = iter((0, 1))
    return lambda label: bar.advance(next(steps), label)


def _prepare_one(path: Path, args: argparse.Namespace, controller, band, progress=None):
    """One log loaded, checked (--system, --band) and estimated: its FitData."""
    from sysid.identification.prepare import prepare_log

    return prepare_log(
        path, signals=args.signals, system=args.system, i_mot=args.i_mot,
        controller=controller, closed_loop=True if args.closed_loop else None, band=band,
        force=args.force, system_label="--system", band_label="--band",
        band_hint="pass --force to fit anyway", progress=progress).data


#: What the fits, their figures and parameter files import, and what a log's FitData
#: needs to arrive in a fit's worker: the fork server of the fits' workers imports it
#: while the command imports its readers (each worker imported it on its own before, or
#: this process while the logs loaded: 0.3 s for matplotlib alone).
_FIT_STAGE = ("sysid.cli.fit", "sysid.identification.pipeline",
              "sysid.plots.fit", "sysid.plots._ticks", "sysid.io.paramfile", "sysid.io.atomic",
              "matplotlib.backends.backend_agg", "matplotlib.figure", "PIL.PngImagePlugin",
              "PIL.BmpImagePlugin", "PIL.GifImagePlugin", "PIL.JpegImagePlugin",
              "PIL.PpmImagePlugin", "frf.closed_loop", "frf.lpm", "frf.periodic", "frf.stepped",
              "sysid.controllers.classical", "sysid.controllers.controller_file")


def _prepare_here(paths: list[Path], args: argparse.Namespace, controller, band,
                  bar: Progress) -> list:
    """Every log's FitData, in the order of ``paths``, loaded in this process."""
    logs = []
    for p in paths:
        logs.append(_prepare_one(p, args, controller, band, _log_stages(bar)))
        bar.advance(1)
    return logs


def _system_hint(path: Path, system: str | None) -> str | None:
    """The system a log will be fitted as, known before it is loaded (None: not known).

    ``--system``, else the system of an MCAP log's project metadata, read through its
    summary (a few reads at the end of the file). Only a hint: a fit started on it is
    used only when the loaded logs group as it said.
    """
    if system:
        return system.lower()
    if path.suffix.lower() != ".mcap":
        return None
    try:
        from mcap.reader import SeekingReader

        from sysid.io.raw import METADATA_NAME

        with open(path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=False)
            summary = reader.get_summary()
            if summary is None or not summary.metadata_indexes:
                return None
            for md in reader.iter_metadata():
                if md.name == METADATA_NAME:
                    return (md.metadata.get("system") or "").lower() or None
    except Exception:  # a log the hint cannot read: the load says what is wrong with it
        return None
    return None


class _Pooled:
    """``sysid fit`` on worker pools: each log loaded by a worker, and each fit started as
    soon as its logs are loaded (on the systems' hints, checked when every log is in),
    while the other logs still load. Output, errors and files as the serial run's: the
    steps' stderr and errors reported in the serial order; nothing is written before
    every log has loaded and every output path was checked; the fits' files written here.
    """

    def __init__(self, paths: list[Path], args: argparse.Namespace, fit_args: tuple,
                 bar: Progress) -> None:
        from sysid.cli.workers import StepQueue

        self.paths, self.args, self.fit_args, self.bar = paths, args, fit_args, bar
        self.steps = StepQueue()
        self.logs: dict[int, tuple] = {}  # log index -> (ok, FitData or error, stderr)
        self.fits: dict[tuple, tuple] = {}  # the logs' indices -> the fit's result
        self.started: set[tuple] = set()
        self.reported = 0  # the logs whose stderr and progress were reported, in order
        self.hints: list[str | None] = []

    def run(self, controller, band, jobs: int) -> list[_Fitted]:
        from sysid.cli.workers import worker_pool

        self.bar.advance(0, f"loading {len(self.paths)} logs")
        with worker_pool(jobs) as logs_pool, contextlib.ExitStack() as stack:
            for i, p in enumerate(self.paths):
                self.steps.submit(logs_pool, ("log", i), _prepare_one, p, self.args,
                                  controller, band)
            self.hints = [_system_hint(p, self.args.system) for p in self.paths]
            # while the logs load (its workers fork as soon as the fit stage is imported)
            self.fits_pool = stack.enter_context(worker_pool(jobs, preloaded=True))
            logs = self._loaded()
            _check_outputs(self.fit_args[-1], logs, self.args.per_file)
            groups = self._groups(logs, final=True)
            self.bar.advance(len(self.paths) - len(groups))
            for g in groups:
                self._start(g, logs)
            return self._fitted(groups)

    def _loaded(self) -> list:
        """Every log's FitData in order, once all are in (fits started on the way)."""
        while len(self.logs) < len(self.paths):
            key, result = self.steps.next()
            if key[0] == "fit":
                self.fits[key[1]] = result
                continue
            self.logs[key[1]] = result
            self._report_logs()
            if all(ok for ok, _, _ in self.logs.values()):
                loaded = {i: r[1] for i, r in self.logs.items()}
                for g in self._groups(loaded, final=False):
                    self._start(g, loaded)
        return [self.logs[i][1] for i in range(len(self.paths))]

    def _report_logs(self) -> None:
        """The stderr and progress of the logs in order, as far as they are in; the first
        that failed raises (after the ones before it)."""
        while self.reported in self.logs:
            i = self.reported
            ok, value, text = self.logs[i]
            if text:
                sys.stderr.write(text)
            if not ok:
                raise value
            self.bar.advance(2, f"loaded {self.paths[i].name}")
            self.reported += 1

    def _groups(self, logs: dict | list, final: bool) -> list[tuple]:
        """The fits as tuples of log indices: all of them (``final``), else those whose
        logs the hints say are all loaded, and loaded as the hints said."""
        have = logs if isinstance(logs, dict) else dict(enumerate(logs))
        if final or self.args.per_file:
            keyed = [(i if self.args.per_file else have[i].system, i) for i in sorted(have)]
        elif None in self.hints or any(have[i].system != self.hints[i] for i in have):
            return []
        else:
            keyed = [(h, i) for i, h in enumerate(self.hints)]
        groups: dict = {}
        for k, i in keyed:
            groups.setdefault(k, []).append(i)
        return [tuple(g) for g in groups.values() if all(i in have for i in g)]

    def _start(self, group: tuple, logs) -> None:
        if group not in self.started:
            self.started.add(group)
            self.steps.submit(self.fits_pool, ("fit", group), _fit_and_render,
                              [logs[i] for i in group], self.args.per_file, *self.fit_args)

    def _fitted(self, groups: list[tuple]) -> list[_Fitted]:
        """The fits in order, their stderr reported and files written as each is in."""
        done = []
        for g in groups:
            while g not in self.fits:
                key, result = self.steps.next()
                self.fits[key[1]] = result
            ok, value, text = self.fits[g]
            if text:
                sys.stderr.write(text)
            if not ok:
                raise value
            fitted, files = value
            _write_files(files)
            done.append(fitted)
            self.bar.advance(1, _label([self.logs[i][1] for i in g], self.args.per_file)
                             + ": done")
        return done


def _groups(logs: list, per_file: bool) -> list[list]:
    """The logs of each fit: one per log (``per_file``), else one per system, in order."""
    if per_file:
        return [[lg] for lg in logs]
    groups: dict[str, list] = {}
    for lg in logs:
        groups.setdefault(lg.system, []).append(lg)
    return list(groups.values())


def _fit_and_render(group: list, per_file: bool, channels, band, weighting: str | None,
                    out_dir: Path) -> tuple[_Fitted, list[tuple[Path, bytes]]]:
    """One fit of ``group`` (:func:`~sysid.identification.pipeline.fit_logs`): what the
    command prints of it, and the files it writes (not yet written)."""
    from sysid.identification.pipeline import fit_logs

    result = fit_logs(group, channels=channels, band=band, weighting=weighting)
    files = _files(result, _result_dir(out_dir, result.system, result.files[0], per_file))
    return _fitted(result, [str(p) for p, _ in files]), files


def _label(group: list, per_file: bool) -> str:
    return (f"fit {Path(group[0].source).name}" if per_file
            else f"fit {group[0].system} ({len(group)} logs)")


def _fit_here(groups: list[list], per_file: bool, channels, band, bar: Progress,
              weighting: str | None, out_dir: Path) -> list[_Fitted]:
    """Every group fitted and written in this process, in order."""
    done = []
    for g in groups:
        bar.advance(0, _label(g, per_file))
        fitted, files = _fit_and_render(g, per_file, channels, band, weighting, out_dir)
        _write_files(files)
        done.append(fitted)
        bar.advance(1)
    return done


def _warn_failed(results) -> None:
    """A warning on stderr for every fit that failed its checks (written all the same)."""
    for r in results:
        if r.ok:
            continue
        where = ", ".join(Path(f).name for f in r.files)
        sys.stderr.write(f"sysid fit: warning: NOT A RESULT ({r.system}, {where}): "
                         + "; ".join(r.reasons) + " (written with ok = false)\n")


def _by_system(results) -> dict[str, list]:
    by_system: dict[str, list] = {}
    for r in results:
        by_system.setdefault(r.system, []).append(r)
    return by_system


def _print_json(results: list[_Fitted], per_file: bool) -> None:
    written = [w for r in results for w in r.written]
    fits = [r.json for r in results]
    if per_file:
        spread = {s: _spread(rs) for s, rs in _by_system(results).items()}
        if len(spread) == 1:
            spread = next(iter(spread.values()))
        print_json({"fits": fits, "spread": spread, "written": written})
    elif len(results) == 1:
        print_json(results[0].json)
    else:
        print_json({"fits": fits, "written": written})


def _print_spread(out, results) -> None:
    """Per system, the spread of the per-file fits (mean, std, rel std, min, max)."""
    for s, rs in _by_system(results).items():
        sp = _spread(rs)
        out.write(f"{s}: spread over {len(rs)} logs\n")
        out.write(f"{'symbol':<8} {'mean':>12} {'std':>11} {'rel std':>8} {'min':>11} "
                  f"{'max':>11}\n")
        for n, v in sp.items():
            rel = v["rel_std"]
            rel_txt = f"{100 * rel:.1f}%" if rel is not None and math.isfinite(rel) else "-"
            std_txt = f"{v['std']:.4g}" if math.isfinite(v["std"]) else "-"
            out.write(f"{n:<8} {v['mean']:>12.5g} {std_txt:>11} {rel_txt:>8} "
                      f"{v['min']:>11.5g} {v['max']:>11.5g}\n")
        out.write("\n")


def _print_text(results: list[_Fitted], per_file: bool) -> None:
    out = sys.stdout
    for r in results:
        out.write(r.table + "\n\n")
    if per_file:
        _print_spread(out, results)
    out.write("wrote " + ", ".join(w for r in results for w in r.written) + "\n")


def run(args: argparse.Namespace) -> int:
    from sysid.cli._common import check_output_dir
    from sysid.cli.workers import (
        ctrl_c_deferred,
        default_jobs,
        keep_freed_memory,
        preload_workers,
    )

    keep_freed_memory()
    band, channels = fit_arguments(args)
    if args.jobs is not None and args.jobs < 1:
        raise ParameterError(f"--jobs: expected a number of processes >= 1, got {args.jobs}")
    controller = load_gains(args.gains) if args.gains else None
    if controller is not None and not args.closed_loop:
        args.closed_loop = True
    paths = _check_paths(args.logs)
    out_dir = check_output_dir(args.output, "-o")
    jobs = default_jobs(len(paths)) if args.jobs is None else min(args.jobs, len(paths))
    if jobs > 1:
        # the fits' workers come from a fork server that imports the fit stage now; the
        # logs' workers fork from here once the readers are imported (each inherits them)
        preload_workers(_FIT_STAGE)
        with ctrl_c_deferred():  # imports are not cut in half (workers.ctrl_c_deferred)
            import mcap.reader  # noqa: F401 - the systems' hints, and every MCAP load

            import frf.excitation  # noqa: F401 - a sweep's band and law (scipy.optimize)
            import frf.lpm  # noqa: F401 - the estimators
            import frf.stepped  # noqa: F401
            import sysid.identification.prepare  # noqa: F401
    weighting = None if args.weighting == "nrmse" else args.weighting
    fit_args = (channels, band, weighting, out_dir)
    total = 3 * len(paths)  # per log: its load and its estimate; then a unit per fit,
    # the units of the logs that share a fit given back when the groups are known
    with Progress(total, "loading") as bar:
        if jobs > 1:
            results = _Pooled(paths, args, fit_args, bar).run(controller, band, jobs)
        else:
            logs = _prepare_here(paths, args, controller, band, bar)
            _check_outputs(out_dir, logs, args.per_file)
            groups = _groups(logs, args.per_file)
            bar.advance(len(paths) - len(groups))
            results = _fit_here(groups, args.per_file, channels, band, bar, weighting, out_dir)
    _warn_failed(results)
    if args.json:
        _print_json(results, args.per_file)
    else:
        _print_text(results, args.per_file)
    return 0


__all__ = ["register", "run"]
