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


def _save(drawn, target: Path) -> None:
    """PNG with a fixed layout (the constrained layout costs more than the drawing)."""
    from sysid.io.atomic import atomic_path

    fig = drawn.fig
    fig.set_layout_engine(None)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.08, top=0.9, wspace=0.32, hspace=0.12)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=100)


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


def _write(result, directory: Path, stem: str = "fit") -> list[str]:
    from sysid.io.paramfile import write_parameter_file
    from sysid.plots.fit import plot_fit

    directory.mkdir(parents=True, exist_ok=True)
    write_parameter_file(directory / "parameters.toml", result.to_parameter_file())
    written = [str(directory / "parameters.toml")]
    target = directory / f"{stem}.png"
    _save(plot_fit(result), target)
    written.append(str(target))
    if result.direct is not None:
        target = directory / f"{stem}_closed_loop.png"
        _save(plot_fit(result.direct, title=f"{result.system} direct closed-loop fit"), target)
        written.append(str(target))
    return written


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


def _import_fit_stage() -> None:
    """What the fits and their figures import, once, here: the fit stage's workers are
    forked after it and inherit it (each imported it on its own before: 0.3 s for
    matplotlib alone, on both cores). A signal takes effect after the imports: inside an
    extension module's initialization it became an ImportError (workers.signals_deferred)."""
    from sysid.cli.workers import signals_deferred

    with signals_deferred():
        import sysid.identification.pipeline
        import sysid.plots.fit  # noqa: F401
        from sysid.plots.style import import_backend

        import_backend()


def _prepare(paths: list[Path], args: argparse.Namespace, controller, band, bar: Progress,
             pool) -> list:
    """Every log's FitData, in the order of ``paths`` (on ``pool``'s workers, if any; the
    fit stage imported here meanwhile)."""
    from sysid.cli.workers import run_steps

    if pool is None:
        logs = []
        for p in paths:
            logs.append(_prepare_one(p, args, controller, band, _log_stages(bar)))
            bar.advance(1)
        return logs
    bar.advance(0, f"loading {len(paths)} logs")
    return run_steps(pool, _prepare_one, [((p, args, controller, band), {}) for p in paths],
                     done=lambda i: bar.advance(2, f"loaded {paths[i].name}"),
                     meanwhile=_import_fit_stage)


def _groups(logs: list, per_file: bool) -> list[list]:
    """The logs of each fit: one per log (``per_file``), else one per system, in order."""
    if per_file:
        return [[lg] for lg in logs]
    groups: dict[str, list] = {}
    for lg in logs:
        groups.setdefault(lg.system, []).append(lg)
    return list(groups.values())


def _fit_and_write(group: list, per_file: bool, channels, band, weighting: str | None,
                   out_dir: Path):
    """One fit of ``group`` (:func:`~sysid.identification.pipeline.fit_logs`), its files
    written: what the command prints of it."""
    from sysid.identification.pipeline import fit_logs

    result = fit_logs(group, channels=channels, band=band, weighting=weighting)
    return _fitted(result, _write(result, _result_dir(out_dir, result.system,
                                                       result.files[0], per_file)))


def _fit(groups: list[list], per_file: bool, channels, band, bar: Progress,
         weighting: str | None, out_dir: Path, pool) -> list[_Fitted]:
    """Every group fitted and written, in order."""
    from sysid.cli.workers import run_steps

    def label(g: list) -> str:
        return (f"fit {Path(g[0].source).name}" if per_file
                else f"fit {g[0].system} ({len(g)} logs)")

    steps = [((g, per_file, channels, band, weighting, out_dir), {}) for g in groups]
    if pool is None:
        done = []
        for (a, k), g in zip(steps, groups, strict=True):
            bar.advance(0, label(g))
            done.append(_fit_and_write(*a, **k))
            bar.advance(1)
    else:
        bar.advance(0, f"fitting {len(groups)} " + ("logs" if per_file else "systems"))
        done = run_steps(pool, _fit_and_write, steps,
                         done=lambda i: bar.advance(1, label(groups[i]) + ": done"))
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
    from sysid.cli.workers import default_jobs, keep_freed_memory, signals_deferred, worker_pool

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
    if jobs > 1:  # imported before the workers fork, so that each inherits them
        with signals_deferred():  # imports are not cut in half (workers.signals_deferred)
            import frf.excitation  # noqa: F401 - a sweep's band and law (scipy.optimize)
            import sysid.identification.prepare  # noqa: F401
    weighting = None if args.weighting == "nrmse" else args.weighting
    total = 3 * len(paths)  # per log: its load and its estimate; then a unit per fit,
    # the units of the logs that share a fit given back when the groups are known
    with Progress(total, "loading") as bar:
        # two pools: the fits' workers are forked once the fit stage is imported
        with worker_pool(jobs) as pool:
            logs = _prepare(paths, args, controller, band, bar, pool)
        _check_outputs(out_dir, logs, args.per_file)
        groups = _groups(logs, args.per_file)
        bar.advance(len(paths) - len(groups))
        with worker_pool(min(jobs, len(groups))) as pool:
            results = _fit(groups, args.per_file, channels, band, bar, weighting, out_dir,
                           pool)
    _warn_failed(results)
    if args.json:
        _print_json(results, args.per_file)
    else:
        _print_text(results, args.per_file)
    return 0


__all__ = ["register", "run"]
