"""``sysid frf``: estimate (and save, and plot) the FRFs of sine-sweep logs.

The estimate is the estimation stage's (:func:`sysid.estimation.estimate_frf`), with
the defaults ``sysid fit`` uses: Welch H1, Hann segments of a third of the record,
50 % overlap, the record padded with half a segment of its end values, the linear
grid, the trusted sweep band marked as excited. On an open-loop log this is the
FRF that ``sysid fit`` fits.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sysid.cli._common import check_output_dir, check_output_file, print_json, stages
from sysid.errors import ParameterError

# sysid.estimation's METHODS, ESTIMATORS and PLANT_OUTPUTS, spelled here so that the parser
# is built without importing the library (tests/sysid/cli/test_lazy_imports.py checks them).
METHODS = ("auto", "direct", "joint_io", "reference")
ESTIMATORS = ("H1", "H2", "Hv", "sweep", "lpm", "lrm")
PLANT_OUTPUTS = ("theta_p", "omega_p", "M_tb")

EPILOG = """\
examples:
  sysid frf logs/epas.mcap -o frf-out
      open loop: M_mot -> theta_p, omega_p, M_tb (G23, G33, G43; net of M_d/i_mot when the
      rack torque M_d is logged); Hann segments of a third of the record on the linear grid,
      the sweep band detected from M_mot: the FRFs `sysid fit` fits
  sysid frf logs/ffb.mcap --json
      closed loop (theta_p_ref logged): joint input-output G = G_ry / G_ru, no controller
      model needed; JSON summary on stdout
  sysid frf bench.csv --signals map.toml --nperseg 8192 --points-per-decade 20
      8192-sample segments, merged onto a log grid of 20 points per decade
  sysid frf logs/*.mcap --method reference -o cl
      the closed-loop responses from theta_p_ref to every output
  sysid frf logs/epas.mcap --estimator lrm -o frf-out
      the local rational method: one DFT of the record, a rational model over each window
      of lines (exact for a lightly damped mode), its noise covariance across outputs

Each LOG gives DIR/<stem>.frf.npz (frf.FRF.save: arrays + JSON metadata; frf.load reads
it back) and, with --plot, DIR/<stem>.frf.png: magnitude with the +-2 sigma random-error
band, unwrapped phase and coherence over the excited band (shaded), a factor 3 either
side; outside the band the estimate is grey and its phase only wrapped.
--json: "system" (of the logs; null if they differ or none is known) and one entry per
log with its "system", the estimate's settings and the files written.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "frf",
        help="estimate frequency responses (H1 + coherence + error bounds) of logs",
        description=(
            "Estimate the plant frequency responses of sine-sweep logs: open loop from the "
            "motor torque M_mot to theta_p, omega_p and M_tb (H1 with coherence and Bendat & "
            "Piersol error bounds); closed loop by joint input-output estimation from the "
            "reference theta_p_ref. Frequencies outside the trusted sweep band are not "
            "marked as excited. The estimate is the one `sysid fit` uses."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="log files (MCAP, CSV, Parquet, MAT, MF4)")
    p.add_argument("--signals", metavar="MAP",
                   help="signal map (TOML file); the default map if omitted")
    p.add_argument("--method", choices=METHODS, default="auto",
                   help="auto: joint_io if theta_p_ref is logged in a closed-loop log, else "
                        "direct (M_mot -> outputs); reference: theta_p_ref -> outputs")
    p.add_argument("--outputs", metavar="A,B",
                   help=f"comma-separated outputs (default: those of {','.join(PLANT_OUTPUTS)} "
                        "logged)")
    p.add_argument("--estimator", choices=ESTIMATORS, default=None,
                   help="direct and reference methods (default sweep: the whole record's "
                        "response, as sysid fit uses; lpm: the local polynomial method, the "
                        "transient removed, with its noise covariance; lrm: the local rational "
                        "method, exact for a lightly damped mode; H1 on a log grid and "
                        "for joint_io)")
    p.add_argument("--nperseg", type=int, metavar="N",
                   help="Welch segment length (default: a third of the record)")
    p.add_argument("--noverlap", type=int, metavar="N", help="segment overlap (nperseg // 2)")
    p.add_argument("--points-per-decade", type=float, metavar="P",
                   help="merge onto a log grid of this density (default 0: the linear grid)")
    p.add_argument("--no-band", action="store_true",
                   help="do not detect the sweep band (no frequency marked as excited)")
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system, for i_mot when M_d is logged (default: log metadata)")
    p.add_argument("--i-mot", type=float, metavar="X",
                   help="gear ratio of the net input M_mot - M_d/i_mot (default: log metadata, "
                        "else the system's Table I value)")
    p.add_argument("-o", "--output-dir", metavar="DIR", help="write <stem>.frf.npz files here")
    p.add_argument("--plot", action="store_true", help="also write <stem>.frf.png (needs -o)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def estimate_log(rec: Any, args: argparse.Namespace) -> tuple[Any, dict]:
    """The FRF of one recording and a JSON-safe description of how it was made."""
    from sysid.estimation import estimate_frf

    outputs = None
    if args.outputs:
        outputs = [s.strip() for s in args.outputs.split(",") if s.strip()]
    h = estimate_frf(rec, method=args.method, outputs=outputs, nperseg=args.nperseg,
                     noverlap=args.noverlap, estimator=args.estimator,
                     points_per_decade=args.points_per_decade, detect_band=not args.no_band,
                     system=args.system, i_mot=args.i_mot)
    s = h.settings
    info = {
        "log": rec.metadata.source,
        "system": args.system or getattr(rec.metadata, "system", None),
        "method": s["method"],
        "excitation": s["excitation"],
        "input": s["input"],
        "band_hz": s["band_hz"],
        "sweep": s["sweep"],
        "segment": s["segment"],
        "frf": h.summary(),
    }
    return h, info


def _plot(h: Any, path: Path) -> str | None:
    from sysid.io.atomic import atomic_path
    from sysid.plots.frf import plot_frf

    drawn = plot_frf(h)
    fig = getattr(drawn, "figure", None) or getattr(drawn, "fig", None) or drawn
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return str(path)


def _stem(path: str) -> str:
    """``logs/run1.mcap`` -> ``run1`` (the name of its output files)."""
    return Path(path).name.rsplit(".", 1)[0]


def run(args: argparse.Namespace) -> int:
    import sysid

    if args.plot and not args.output_dir:
        raise ParameterError("--plot needs -o DIR")
    out_dir = check_output_dir(args.output_dir, "-o") if args.output_dir else None
    if out_dir is not None:  # every target checked before the first log is read
        targets: dict[str, str] = {}
        for path in args.logs:
            stem = _stem(path)
            if stem in targets:
                raise ParameterError(
                    f"-o {out_dir}: {targets[stem]} and {path} would both be written to "
                    f"{out_dir / (stem + '.frf.npz')}; give the logs distinct file names")
            targets[stem] = path
            check_output_file(out_dir / f"{stem}.frf.npz", "-o")
            if args.plot:
                check_output_file(out_dir / f"{stem}.frf.png", "-o")
    results = []
    per_log = 2 + (out_dir is not None) + bool(args.plot)
    with stages(per_log * len(args.logs), f"load {Path(args.logs[0]).name}") as bar:
        for k, path in enumerate(args.logs):
            name = Path(path).name
            if k:
                bar.next(f"load {name}")
            if not Path(path).exists():
                raise FileNotFoundError(f"{path}: no such file")
            with bar.ticking():
                rec = sysid.load(path, args.signals)
            bar.next(f"FRF {name}")
            with bar.ticking():
                h, info = estimate_log(rec, args)
            if out_dir is not None:
                stem = _stem(path)
                target = out_dir / f"{stem}.frf.npz"
                bar.next(f"save {target.name}")
                h.save(target)
                info["file"] = str(target)
                if args.plot:
                    bar.next(f"plot {stem}.frf.png")
                    with bar.ticking():
                        info["plot"] = _plot(h, out_dir / f"{stem}.frf.png")
            results.append(info)
    if args.json:
        systems = {info["system"] for info in results}
        print_json({"system": systems.pop() if len(systems) == 1 else None,
                    "logs": results})
    else:
        for info in results:
            s = info["frf"]
            band = info["band_hz"]
            sys.stdout.write(
                f"{info['log']}: {info['method']} from {info['input']}, {s['n_freq']} "
                f"frequencies {s['f_min_hz']:.4g}..{s['f_max_hz']:.4g} Hz"
                + (f", band {band[0]:.4g}..{band[1]:.4g} Hz" if band else "") + "\n"
            )
            coh = s.get("median_coherence")
            for i, name in enumerate(s["outputs"]):
                c = "n/a" if not coh or coh[i][0] is None else f"{coh[i][0]:.3f}"
                sys.stdout.write(f"  {name:<10} median coherence {c}\n")
            if "file" in info:
                sys.stdout.write(f"  written {info['file']}\n")
    return 0
