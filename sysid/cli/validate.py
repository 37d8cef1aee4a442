"""``sysid validate LOG... --params PARAMS``: a fitted model against logs in the time domain.

Each log is loaded, the model of the parameter file simulated at the log's rate
(open loop from M_mot; a closed-loop log through the loop with its controller from
θp,ref) and compared per output channel: fit percentage beside the noise floor,
input–residual independence with a bound for coloured signals, residual whiteness
(reported), a frequency-domain residual check, and nonlinearity findings
(:func:`sysid.validate`; :mod:`sysid.validation.core` states every choice).

Exit status: 0 every log adequate, 3 any log not adequate (a result, not an error),
2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sysid.cli._common import Progress, load_gains, print_json
from sysid.errors import ParameterError

#: Exit status when a log is not adequate.
EXIT_NOT_ADEQUATE = 3

EPILOG = """\
examples:
  sysid validate datasets/epas_open_loop_p11_bundled_zstd.mcap --params fit-out/epas/parameters.toml
  sysid validate rig.mcap --params p.toml --closed-loop --gains ffb --json
  sysid validate bench.csv --signals map.toml --system epas --params p.toml --plot val-out

Open-loop logs are simulated from the logged motor torque (and rack torque M_d when
logged), the initial state and a constant torque offset estimated by least squares;
theta_p, which drifts in an open-loop simulation (a pole at the origin with a free
steering wheel), is compared after the same zero-phase high-pass on log and model at a
quarter of the lowest excited frequency. Closed-loop logs (the log's metadata, or
--closed-loop) are simulated from theta_p_ref through the controller of the metadata
or --gains (epas, ffb or a TOML/JSON spec, as in sysid fit).

A log is adequate when every channel's fit is within 5 points of its noise floor, the
input-residual cross-correlation stays inside its 1 % bound (prewhitened, Bonferroni
over the lags), the frequency-domain chi2 passes, and no nonlinearity is found
(Coulomb friction with its level in N*m at the pinion, backlash, even/odd distortion,
amplitude dependence). Whiteness (Ljung-Box) is reported, not decisive.

--json: {"logs": [{"file", "mode", "adequate", "nonlinear", "channels": {"theta_p":
{"fit_percent", "noise_floor_percent", ...}, "omega_p": ..., "M_tb": ...}, "findings",
"coulomb", "backlash", ...}], "adequate": all logs adequate}.

Exit status: 0 every log adequate; 3 any log not adequate; 2 bad input.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "validate", help="check a fitted model against logs in the time domain",
        description="Simulate the fitted model from each log's inputs and test the "
                    "residuals: fit %, noise floor, independence, whiteness, "
                    "frequency-domain check, nonlinearity findings.", epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="log files (MCAP, CSV, Parquet, MAT, MF4)")
    p.add_argument("--params", required=True, metavar="PARAMS",
                   help="parameter file written by `sysid fit`")
    p.add_argument("--signals", metavar="MAP", help="signal map (TOML file) for the logs")
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system (must agree with the parameter file and the logs)")
    p.add_argument("--closed-loop", action="store_true",
                   help="simulate the closed loop from theta_p_ref (default: the log's "
                        "metadata)")
    p.add_argument("--gains", metavar="G",
                   help="controller of a closed-loop log: epas, ffb or a TOML/JSON spec "
                        "(default: the log's metadata)")
    p.add_argument("--plot", metavar="DIR",
                   help="write DIR/<log stem>_validation.png per log")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.set_defaults(func=run)


def _check_paths(logs: list[str]) -> list[Path]:
    paths = [Path(p) for p in logs]
    for p in paths:
        if not p.is_file():
            raise FileNotFoundError(f"log not found: {p}")
    return paths


def _params(args: argparse.Namespace):
    from sysid.cli._common import read_params

    pf = read_params(args.params)
    if args.system and args.system != pf.system:
        raise ParameterError(f"--system {args.system} contradicts the parameter file's system "
                             f"{pf.system!r}")
    return pf


def _validate_one(path: Path, pf, args: argparse.Namespace, controller):
    import sysid

    rec = sysid.load(path, signals=args.signals)
    system = rec.metadata.system
    if system is not None and system != pf.system:
        raise ParameterError(f"{path}: the log is of system {system!r}, the parameter file "
                             f"of {pf.system!r}")
    closed = True if args.closed_loop or controller is not None else None
    return sysid.validate(rec, pf, closed_loop=closed, controller=controller)


def _text(results) -> str:
    lines = []
    for v in results:
        verdict = "adequate" if v.adequate else ("NONLINEAR" if v.nonlinear else "NOT ADEQUATE")
        lines.append(f"{v.file}: {v.mode.replace('_', ' ')}, {verdict}")
        lines.append(f"  {'channel':<8} {'fit %':>8} {'floor %':>8} {'indep.':>7} "
                     f"{'freq p':>8} {'white p':>8}")
        for name, ch in v.channels.items():
            lines.append(f"  {name:<8} {ch.fit_percent:>8.2f} {ch.noise_floor_percent:>8.2f} "
                         f"{'pass' if ch.independent else 'FAIL':>7} {ch.freq_p:>8.3g} "
                         f"{ch.whiteness_p:>8.3g}")
        c = v.coulomb
        lines.append(f"  Coulomb level {c['level']:.4g} ± {c['stderr']:.2g} {c['unit']} "
                     f"(t = {c['t']:.1f})")
        lines.extend(f"  - {f}" for f in v.findings)
    return "\n".join(lines)


def _plot(results, directory: str) -> list[str]:
    from sysid.cli._common import check_output_dir
    from sysid.io.atomic import atomic_path
    from sysid.plots.validation import plot_validation

    out = check_output_dir(directory, "--plot")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for v in results:
        target = out / f"{Path(v.file).stem}_validation.png"
        drawn = plot_validation(v)
        drawn.fig.set_layout_engine(None)
        drawn.fig.subplots_adjust(left=0.06, right=0.99, bottom=0.07, top=0.9, wspace=0.3,
                                  hspace=0.45)
        with atomic_path(target) as tmp:
            drawn.fig.savefig(tmp, format="png", dpi=90)
        written.append(str(target))
    return written


def run(args: argparse.Namespace) -> int:
    paths = _check_paths(args.logs)
    pf = _params(args)
    controller = load_gains(args.gains) if args.gains else None
    if args.plot:
        from sysid.cli._common import check_output_dir

        check_output_dir(args.plot, "--plot")
    results = []
    with Progress(len(paths), "validating") as bar:
        for p in paths:
            bar.advance(0, f"validate {p.name}")
            results.append(_validate_one(p, pf, args, controller))
            bar.advance(1)
    written = _plot(results, args.plot) if args.plot else []
    adequate = all(v.adequate for v in results)
    if args.json:
        print_json({"logs": [v.summary() for v in results], "adequate": adequate,
                    "written": written})
    else:
        sys.stdout.write(_text(results) + "\n")
        if written:
            sys.stdout.write("wrote " + ", ".join(written) + "\n")
    return 0 if adequate else EXIT_NOT_ADEQUATE


__all__ = ["EXIT_NOT_ADEQUATE", "register", "run"]
