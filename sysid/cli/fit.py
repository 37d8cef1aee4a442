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


def _prepare(paths: list[Path], args: argparse.Namespace, controller, band, bar: Progress
             ) -> list:
    """Every log loaded, checked (--system, --band) and estimated: its FitData."""
    from sysid.identification.prepare import prepare_log

    logs = []
    for p in paths:
        prepared = prepare_log(
            p, signals=args.signals, system=args.system, i_mot=args.i_mot,
            controller=controller, closed_loop=True if args.closed_loop else None, band=band,
            force=args.force, system_label="--system", band_label="--band",
            band_hint="pass --force to fit anyway", progress=_log_stages(bar))
        logs.append(prepared.data)
        bar.advance(1)
    return logs


def _fit(logs: list, per_file: bool, channels, band, bar: Progress,
         weighting: str | None = None) -> list:
    """One fit per log (``per_file``), else one per system over its logs."""
    from sysid.identification.pipeline import fit_logs

    results = []
    if per_file:
        for lg in logs:
            bar.advance(0, f"fit {Path(lg.source).name}")
            results.append(fit_logs([lg], channels=channels, band=band, weighting=weighting))
            bar.advance(1)
        return results
    groups: dict[str, list] = {}
    for lg in logs:
        groups.setdefault(lg.system, []).append(lg)
    for system, group in groups.items():
        bar.advance(0, f"fit {system} ({len(group)} logs)")
        results.append(fit_logs(group, channels=channels, band=band, weighting=weighting))
    bar.advance(1)
    return results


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


def _print_json(results, written_by: list[list[str]], per_file: bool) -> None:
    written = [w for ws in written_by for w in ws]
    fits = [_json_object(r, w) for r, w in zip(results, written_by, strict=True)]
    if per_file:
        spread = {s: _spread(rs) for s, rs in _by_system(results).items()}
        if len(spread) == 1:
            spread = next(iter(spread.values()))
        print_json({"fits": fits, "spread": spread, "written": written})
    elif len(results) == 1:
        print_json(_json_object(results[0], written))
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


def _print_text(results, written: list[str], per_file: bool) -> None:
    out = sys.stdout
    for r in results:
        heading = f"{r.system}: {r.method} fit of {len(r.files)} log(s): " + ", ".join(
            Path(f).name for f in r.files)
        out.write(_table(r, heading) + "\n\n")
    if per_file:
        _print_spread(out, results)
    out.write("wrote " + ", ".join(written) + "\n")


def run(args: argparse.Namespace) -> int:
    from sysid.cli._common import check_output_dir

    band, channels = fit_arguments(args)
    controller = load_gains(args.gains) if args.gains else None
    if controller is not None and not args.closed_loop:
        args.closed_loop = True
    paths = _check_paths(args.logs)
    out_dir = check_output_dir(args.output, "-o")
    total = 2 * len(paths) + (len(paths) if args.per_file else 1)
    with Progress(total, "loading") as bar:
        logs = _prepare(paths, args, controller, band, bar)
        _check_outputs(out_dir, logs, args.per_file)
        weighting = None if args.weighting == "nrmse" else args.weighting
        results = _fit(logs, args.per_file, channels, band, bar, weighting)
    _warn_failed(results)
    written_by: list[list[str]] = [
        _write(r, _result_dir(out_dir, r.system, r.files[0], args.per_file)) for r in results]
    if args.json:
        _print_json(results, written_by, args.per_file)
    else:
        _print_text(results, [w for ws in written_by for w in ws], args.per_file)
    return 0


__all__ = ["register", "run"]
