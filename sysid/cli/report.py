"""``sysid report``: the multi-page PDF report from logs or from a parameter file."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any

from sysid.cli._common import check_output_file, print_json, read_params, stages
from sysid.errors import ParameterError

log = logging.getLogger(__name__)

EPILOG = """\
examples:
  sysid report datasets/epas_*.mcap -o report.pdf
      load the logs, estimate the FRFs, fit the model, synthesize the H-infinity
      controller once, and write the report (closed-loop logs add measured tracking)
  sysid report --params fit-out/ffb/parameters.toml -o report.pdf
      the same from a parameter file written by `sysid fit`
  sysid report --params parameters.toml --controller controller.json -o report.pdf
      use an H-infinity controller file written by `sysid synth` instead of synthesizing
  sysid report --system ffb -o ffb-presets.pdf --no-hinf
      the paper's Table I parameters, without H-infinity
  sysid report --batch results.parquet --limits limits.toml -o fleet.pdf
      the fleet report of a `sysid batch` table (parquet or CSV): counts, parameter
      histograms, control charts, failures and outliers (--system selects one system)
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "report", help="write the PDF report (parameters, fit, controllers, comparison figures)",
        description="Write a multi-page PDF: title page, parameter table with standard errors "
                    "and RMSE, fit figures, controller gains and H-infinity results, the "
                    "paper's comparison figures (Fig. 3, 5, 6, 8, 9) and a cut-off table.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="*", metavar="LOG", help="sweep logs (MCAP, CSV, ...) to fit")
    p.add_argument("--params", metavar="FILE", help="parameter file (TOML) from `sysid fit`")
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system; without logs or --params: the paper's Table I preset; "
                        "with --batch: report the rows of this system")
    p.add_argument("--signals", metavar="MAP", help="signal map (TOML) for the logs")
    p.add_argument("--controller", metavar="FILE",
                   help="H-infinity controller file (JSON) from `sysid synth`")
    p.add_argument("--no-hinf", action="store_true", help="leave the H-infinity design out")
    p.add_argument("--alpha1p", type=float, metavar="X",
                   help="negative static torque-feedback gain alpha1' (default: Table II for "
                        "EPAS, chosen by Proposition 3.1 for FFb)")
    p.add_argument("--batch", metavar="FILE",
                   help="table from `sysid batch` (.parquet or .csv): write the fleet report")
    p.add_argument("--limits", metavar="FILE",
                   help="production limits (TOML) for the fleet report of --batch")
    p.add_argument("--samples", type=int, default=500, metavar="N",
                   help="plants drawn from the fit's uncertainty for the robustness page "
                        "(default: %(default)s; 0: no page)")
    p.add_argument("--robust-controller", metavar="FILE",
                   help="an H-infinity controller file of `sysid synth --robust-to-fit`, shown "
                        "beside the nominal design on the robustness page")
    p.add_argument("--validate", action="append", default=[], metavar="LOG",
                   help="add a page validating the model against LOG in the time domain "
                        "(sysid validate; repeat for several logs)")
    p.add_argument("--date", help="date printed on the title page (default: from the inputs)")
    p.add_argument("-o", "--output", required=True, metavar="PDF", help="output PDF path")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sysid import report
    from sysid.controllers.controller_file import load_controller
    from sysid.io.paramfile import ParameterFile
    from sysid.plots.report_pages import write_report_pdf
    from sysid.system.presets import parameters_for

    t0 = time.perf_counter()
    if args.samples < 0:
        raise ParameterError(f"--samples: expected N >= 0, got {args.samples}")
    if args.batch or args.limits:
        return _run_batch(args, t0)
    if args.logs and args.params:
        raise ParameterError("give either LOG files or --params, not both")
    check_output_file(args.output, "-o")
    logged = None
    notes: list[str] = []
    total = 1 + (len(args.logs) + 1 if args.logs else 0) + 3
    with stages(total, "read inputs") as bar:
        if args.logs:
            logged = report.inputs_from_logs(args.logs, signals=args.signals,
                                             system=args.system, progress=bar.next)
            pf, sources, notes = logged.parameter_file, list(logged.sources), list(logged.notes)
        elif args.params:
            pf = read_params(args.params)
            if args.system and args.system != pf.system:
                raise ParameterError(
                    f"--system {args.system} disagrees with {args.params} (system {pf.system})")
            sources = [args.params]
        elif args.system:
            pf = ParameterFile(args.system, parameters_for(args.system))
            sources = []
            notes.append("Parameters: the paper's Table I preset (no logs or parameter file).")
        else:
            raise ParameterError("give LOG files, --params FILE or --system {epas,ffb}")
        hinf = None
        if args.controller:
            bar.next("H-infinity controller file")
            hinf = load_controller(args.controller)
            sources.append(args.controller)
        elif not args.no_hinf:
            bar.next("H-infinity synthesis")
            with bar.ticking():
                hinf, note = report.synthesize_for_report(pf)
            if note:
                notes.append(note)
        else:
            bar.next("H-infinity left out")
            notes.append("H-infinity design left out (--no-hinf).")
        robust = None
        if args.robust_controller:
            robust = load_controller(args.robust_controller)
            if robust.system is not None and robust.system != pf.system:
                raise ParameterError(f"--robust-controller {args.robust_controller}: a "
                                     f"controller for {robust.system!r}, but the report is of "
                                     f"{pf.system!r}")
            sources.append(args.robust_controller)
        options = report.ReportOptions(alpha1p_negative=args.alpha1p, date=args.date,
                                       samples=args.samples)
        validations = _validations(args, pf, bar)
        bar.next("compute")
        content = report.compute_report(
            pf, hinf=hinf, fit=None if logged is None else logged.fit,
            measured=None if logged is None else logged.measured,
            measured_controllers=None if logged is None else logged.measured_controllers,
            sources=sources, notes=notes, options=options, progress=bar.note,
            robust_hinf=robust, validations=validations)
        bar.next("render PDF")
        with bar.ticking():
            titles = write_report_pdf(content, args.output)
    return _done(args, content, titles, t0)


def _validations(args: argparse.Namespace, pf: Any, bar: Any) -> list:
    """``--validate LOG``: the model of the report against each log (:func:`sysid.validate`)."""
    import sysid

    out = []
    for path in args.validate:
        if not Path(path).is_file():
            raise FileNotFoundError(f"--validate: log not found: {path}")
        bar.note(f"validate {Path(path).name}")
        rec = sysid.load(path, signals=args.signals)
        if rec.metadata.system is not None and rec.metadata.system != pf.system:
            raise ParameterError(f"--validate {path}: a log of {rec.metadata.system!r}, the "
                                 f"report is of {pf.system!r}")
        out.append(sysid.validate(rec, pf))
    return out


def _done(args: argparse.Namespace, content: Any, titles: list[str], t0: float) -> int:
    """The closing output of both reports: the summary as JSON, or one line on stderr."""
    elapsed = time.perf_counter() - t0
    if args.json:
        out = content.summary()
        out.update({"output": str(args.output), "pages": titles, "elapsed_s": elapsed})
        print_json(out)
    else:
        sys.stderr.write(f"sysid report: wrote {args.output} ({len(titles)} pages, "
                         f"{elapsed:.1f} s)\n")
    return 0


def _run_batch(args: argparse.Namespace, t0: float) -> int:
    """``--batch FILE [--limits FILE]``: the fleet report."""
    from sysid.fleet.limits import read_limits
    from sysid.plots.fleet import write_fleet_pdf
    from sysid.report.fleet import compute_fleet, read_fleet_table

    if not args.batch:
        raise ParameterError("--limits is for the fleet report: give --batch FILE with it")
    clash = [name for name, given in (
        ("LOG files", args.logs), ("--params", args.params), ("--signals", args.signals),
        ("--controller", args.controller), ("--no-hinf", args.no_hinf),
        ("--alpha1p", args.alpha1p is not None), ("--date", args.date),
        ("--validate", args.validate)) if given]
    if clash:
        raise ParameterError(f"--batch writes the fleet report: {', '.join(clash)} cannot be "
                             "given with it")
    check_output_file(args.output, "-o")
    with stages(3, "read the table") as bar:
        table = read_fleet_table(args.batch)
        limits = read_limits(args.limits) if args.limits else None
        bar.next("compute")
        content = compute_fleet(table, limits, system=args.system,
                                sources={"table": args.batch, "limits": args.limits})
        bar.next("render PDF")
        with bar.ticking():
            titles = write_fleet_pdf(content, args.output)
    return _done(args, content, titles, t0)


__all__ = ["register", "run"]
