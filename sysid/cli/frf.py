"""``sysid frf``: estimate (and save, and plot) the FRFs of sine-sweep logs."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from sysid.cli._common import print_json, track

log = logging.getLogger("sysid.cli.frf")

#: Plant outputs estimated when present, in the model's channel order (G23, G33, G43).
OUTPUTS = ("theta_p", "omega_p", "M_tb")
INPUT = "M_mot"
REFERENCE = "theta_p_ref"

EPILOG = """\
examples:
  sysid frf logs/epas.mcap -o frf-out
      open loop: M_mot -> theta_p, omega_p, M_tb (G23, G33, G43); the whole record as one
      segment, 20 points per decade, excitation band detected from M_mot
  sysid frf logs/ffb.mcap --json
      closed loop (theta_p_ref logged): joint input-output G = G_ry / G_ru, no controller
      model needed; JSON summary on stdout
  sysid frf bench.csv --signals map.toml --nperseg 8192 --points-per-decade 0
      Welch, Hann, 8192-sample segments on the linear grid
  sysid frf logs/*.mcap --method reference -o cl
      the closed-loop responses from theta_p_ref to every output

Each LOG gives DIR/<stem>.frf.npz (frf.FRF.save: arrays + JSON metadata; frf.load reads
it back) and, with --plot, DIR/<stem>.frf.png.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "frf",
        help="estimate frequency responses (H1 + coherence + error bounds) of logs",
        description=(
            "Estimate the plant frequency responses of sine-sweep logs: open loop from the "
            "motor torque M_mot to theta_p, omega_p and M_tb (H1 with coherence and Bendat & "
            "Piersol error bounds); closed loop by joint input-output estimation from the "
            "reference theta_p_ref. Frequencies outside the detected sweep band are marked."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="log files (MCAP, CSV, Parquet, MAT, MF4)")
    p.add_argument("--signals", metavar="MAP",
                   help="signal map (TOML file); the default map if omitted")
    p.add_argument("--method", choices=("auto", "direct", "joint_io", "reference"),
                   default="auto",
                   help="auto: joint_io if theta_p_ref is logged in a closed-loop log, else "
                        "direct (M_mot -> outputs); reference: theta_p_ref -> outputs")
    p.add_argument("--outputs", metavar="A,B",
                   help=f"comma-separated outputs (default: those of {','.join(OUTPUTS)} logged)")
    p.add_argument("--estimator", choices=("H1", "H2", "Hv"), default="H1",
                   help="direct method only (default H1)")
    p.add_argument("--nperseg", type=int, metavar="N",
                   help="Welch segment length with a Hann window (default: the whole record as "
                        "one segment, boxcar window, merged on a log grid)")
    p.add_argument("--noverlap", type=int, metavar="N", help="segment overlap (nperseg // 2)")
    p.add_argument("--points-per-decade", type=float, metavar="P",
                   help="log-grid density; 0 keeps the linear grid (default 20 without "
                        "--nperseg, 0 with it)")
    p.add_argument("--no-band", action="store_true",
                   help="do not detect the sweep band (no frequency marked as excited)")
    p.add_argument("-o", "--output-dir", metavar="DIR", help="write <stem>.frf.npz files here")
    p.add_argument("--plot", action="store_true", help="also write <stem>.frf.png (needs -o)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def _outputs(args: argparse.Namespace, names: tuple[str, ...], source: str) -> list[str]:
    if args.outputs:
        wanted = [s.strip() for s in args.outputs.split(",") if s.strip()]
        missing = [s for s in wanted if s not in names]
        if missing:
            raise ValueError(f"{source}: --outputs {missing} not in the log (has {list(names)})")
        return wanted
    found = [s for s in OUTPUTS if s in names]
    if not found:
        raise ValueError(f"{source}: none of the outputs {list(OUTPUTS)} is logged "
                         f"(has {list(names)}); give --outputs")
    return found


def _method(args: argparse.Namespace, rec: Any) -> str:
    names = rec.names
    if args.method != "auto":
        need = {"direct": [INPUT], "joint_io": [INPUT, REFERENCE], "reference": [REFERENCE]}
        missing = [s for s in need[args.method] if s not in names]
        if missing:
            raise ValueError(f"{rec.metadata.source}: --method {args.method} needs {missing}, "
                             f"not in the log (has {list(names)})")
        return args.method
    experiment = getattr(rec.metadata, "experiment", None)
    if REFERENCE in names and INPUT in names and experiment != "open_loop":
        return "joint_io"
    if INPUT not in names:
        if REFERENCE in names:
            return "reference"
        raise ValueError(f"{rec.metadata.source}: neither {INPUT} nor {REFERENCE} is logged "
                         f"(has {list(names)})")
    return "direct"


def _contiguous(rec: Any) -> tuple[Any, dict | None]:
    if not getattr(rec.metadata, "gaps", ()):
        return rec, None
    parts = rec.segments()
    best = max(parts, key=len)
    log.warning("%s: %d gap(s); using the longest contiguous part (%.3g s of %.3g s)",
                rec.metadata.source, len(rec.metadata.gaps), best.duration_s, rec.duration_s)
    t = best.signals.index
    return best, {"start_s": float(t[0]), "end_s": float(t[-1]), "parts": len(parts)}


def estimate_log(rec: Any, args: argparse.Namespace) -> tuple[Any, dict]:
    """The FRF of one recording and a JSON-safe description of how it was made."""
    import frf

    rec, segment = _contiguous(rec)
    source = rec.metadata.source
    method = _method(args, rec)
    outs = _outputs(args, rec.names, source)
    df = rec.signals
    fs = float(rec.fs)
    n = len(df)
    units = dict(getattr(rec.metadata, "units", {}) or {})
    excitation = INPUT if method == "direct" else REFERENCE
    x = df[excitation].to_numpy()
    band = None
    if not args.no_band:
        try:
            band = frf.sweep_band(x, fs)
        except frf.FRFError as exc:
            log.warning("%s: sweep band not detected from %s (%s)", source, excitation, exc)
    if args.nperseg is None:
        kw: dict[str, Any] = {"nperseg": n, "window": "boxcar"}
        ppd = 20.0 if args.points_per_decade is None else args.points_per_decade
    else:
        if args.nperseg > n:
            raise ValueError(f"{source}: --nperseg {args.nperseg} is longer than the log "
                             f"({n} samples)")
        kw = {"nperseg": args.nperseg, "noverlap": args.noverlap, "window": "hann"}
        ppd = 0.0 if args.points_per_decade is None else args.points_per_decade
    if ppd < 0:
        raise ValueError(f"--points-per-decade must be >= 0, got {ppd}")
    if ppd:
        kw["points_per_decade"] = ppd
    y = df[outs].to_numpy()
    out_units = [units.get(s, "") for s in outs]
    if method == "direct":
        h = frf.estimate(df[INPUT].to_numpy(), y, fs, estimator=args.estimator,
                         input_name=INPUT, output_names=outs, input_unit=units.get(INPUT, ""),
                         output_units=out_units, band=band, **kw)
    elif method == "joint_io":
        h = frf.closed_loop.joint_io(x, df[INPUT].to_numpy(), y, fs, input_name=INPUT,
                                     output_names=outs, input_unit=units.get(INPUT, ""),
                                     output_units=out_units, band=band, **kw)
    else:
        h = frf.estimate(x, y, fs, input_name=REFERENCE, output_names=outs,
                         input_unit=units.get(REFERENCE, ""), output_units=out_units,
                         band=band, **kw)
    info = {
        "log": source,
        "method": method,
        "excitation": excitation,
        "band_hz": None if band is None else [band.f_lo_hz, band.f_hi_hz],
        "sweep": None if band is None else band.summary(),
        "segment": segment,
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


def run(args: argparse.Namespace) -> int:
    import sysid

    if args.plot and not args.output_dir:
        raise ValueError("--plot needs -o DIR")
    out_dir = Path(args.output_dir) if args.output_dir else None
    results = []
    for path in track(args.logs, len(args.logs), "frf"):
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: no such file")
        rec = sysid.load(path, args.signals)
        h, info = estimate_log(rec, args)
        if out_dir is not None:
            stem = Path(path).name.rsplit(".", 1)[0]
            target = out_dir / f"{stem}.frf.npz"
            h.save(target)
            info["file"] = str(target)
            if args.plot:
                info["plot"] = _plot(h, out_dir / f"{stem}.frf.png")
        results.append(info)
    if args.json:
        print_json({"logs": results})
    else:
        for info in results:
            s = info["frf"]
            band = info["band_hz"]
            sys.stdout.write(
                f"{info['log']}: {info['method']} from {s['inputs'][0]}, {s['n_freq']} "
                f"frequencies {s['f_min_hz']:.4g}..{s['f_max_hz']:.4g} Hz"
                + (f", sweep band {band[0]:.4g}..{band[1]:.4g} Hz" if band else "") + "\n"
            )
            coh = s.get("median_coherence")
            for i, name in enumerate(s["outputs"]):
                c = "n/a" if not coh or coh[i][0] is None else f"{coh[i][0]:.3f}"
                sys.stdout.write(f"  {name:<10} median coherence {c}\n")
            if "file" in info:
                sys.stdout.write(f"  written {info['file']}\n")
    return 0
