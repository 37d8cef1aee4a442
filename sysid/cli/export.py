"""``sysid export``: the controller as C code for the 1 kHz ECU, double, float32 and fixed point."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sysid.errors import ParameterError

EPILOG = """examples:
  sysid export controller.json --c out --name steer_ctrl
  sysid export controller.json --c out --name steer_ctrl --fixed-point --saturation 5 --check
  sysid export controller.json --c out --name steer_ctrl --float32 --json
  sysid export --system ffb --classical --c out --name ffb_pid --fixed-point
  sysid export --system epas --classical --gains my_gains.toml --c out --name pid

Writes DIR/NAME.h and DIR/NAME.c (C99: no heap, no writable globals, no libm; the state
in the caller's NAME_state): NAME_step(s, in) returns M_mot (N*m) from in = {theta_p_ref,
theta_p (rad), omega_p (rad/s), M_tb (N*m)}: y = C x + D u, then x <- A x + B u, with the
file's explicit Euler matrices at h (a file without them: the Euler form at --h).

--saturation NM: the output clamped to +-NM with anti-windup by conditional integration
(the integrator, a state of its own in the exported realization, is held while the output
is clamped and its increment drives it further).

--fixed-point: also DIR/NAME_q.h and DIR/NAME_q.c, integers only (int32 counts, int64
accumulators, rounding, saturating): Q formats from the signal ranges (defaults per
system: theta_p_ref and theta_p +-2*pi rad, omega_p +-50 rad/s, M_tb +-20 N*m; M_mot +-5
N*m EPAS, +-15 N*m FFb), or --ranges FILE (TOML: theta_p_ref = 3.2, M_mot = 4, ...).
No state overflows for inputs within their ranges over --horizon seconds (the l1 norm of
the impulse responses); the integrator saturates at its format's limit. The export
prints the formats, the worst-case margin and the output's quantization noise.

--classical: the classical PID of Table II (or --gains: epas, ffb or a TOML/JSON file)
made proper as the paper's FFb rig runs it: omega_p low-passed at 15 Hz and the reference
derivatives through W_f, unless the gains file says otherwise.

--check: the sampled loop (ZOH plant at h, sensors quantized, torque saturated) with the
double, float32 and fixed-point C code (compiled and loaded through ctypes; numpy when no
C compiler is found): step and sweep against the continuous design, and the limit cycle
at zero reference; DIR/NAME_check.png beside the C files.

--json: {"name", "files", "precision", "saturation", "anti_windup", "realization",
"fixed_point": {formats, bounds, margins, "output_noise_rms"}, "check": {...}}.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "export", help="write the controller as C code (double, float32, fixed point)",
        description="The 1 kHz controller step as C99 from a controller file (sysid synth) "
                    "or the classical PID: double or float32, and fixed point.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controller", nargs="?", metavar="CONTROLLER.json",
                   help="controller file written by `sysid synth`")
    p.add_argument("--c", required=True, metavar="DIR", dest="c_dir",
                   help="directory for the C files")
    p.add_argument("--name", required=True, help="C identifier of the controller")
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system (with --classical; default: the controller file's)")
    p.add_argument("--classical", action="store_true",
                   help="export the classical PID (Table II gains or --gains)")
    p.add_argument("--gains", metavar="G", help="classical gains: epas, ffb or a TOML/JSON file")
    p.add_argument("--fixed-point", action="store_true", help="also write NAME_q.h/NAME_q.c")
    p.add_argument("--float32", action="store_true", help="float arithmetic in NAME.c")
    p.add_argument("--saturation", type=float, metavar="NM",
                   help="clamp M_mot to +-NM with anti-windup")
    p.add_argument("--ranges", metavar="TOML", help="signal ranges of the fixed-point formats")
    p.add_argument("--horizon", type=float, default=10.0, metavar="S",
                   help="horizon of the no-overflow bounds, s (default 10)")
    p.add_argument("--h", type=float, help="Euler step for a file without a discrete form "
                                           "or the classical PID, s (default 1e-3)")
    p.add_argument("--check", action="store_true",
                   help="simulate the sampled loop with the exported arithmetic")
    p.add_argument("--json", action="store_true", help="print the export summary as JSON")
    p.set_defaults(func=run)


def _ranges(path: str | None) -> dict | None:
    if path is None:
        return None
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"--ranges: file not found: {p}")
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"--ranges {p}: expected TOML (signal = range), {exc}") from None
    return dict(doc.get("ranges", doc))


def _classical(args: argparse.Namespace):
    from sysid.cli._common import load_gains
    from sysid.controllers import from_spec
    from sysid.system.presets import FFB_OMEGA_FILTER_HZ

    if not args.system:
        raise ParameterError("--classical: give --system {epas,ffb}")
    spec = load_gains(args.gains or args.system)
    c = spec if not isinstance(spec, dict) else from_spec(
        {k: v for k, v in spec.items() if k != "discretization"})
    import dataclasses

    changes = {}
    if getattr(c, "omega_filter_hz", 0.0) is None:
        changes["omega_filter_hz"] = FFB_OMEGA_FILTER_HZ
    if getattr(c, "reference_derivatives", "") == "ideal":
        changes["reference_derivatives"] = "filtered"
    return dataclasses.replace(c, **changes) if changes else c


def run(args: argparse.Namespace) -> int:
    from sysid.cli._common import check_output_dir, print_json
    from sysid.controllers.codegen import check_name, export_c

    check_name(args.name)
    check_output_dir(args.c_dir, "--c")
    if args.classical == bool(args.controller):
        raise ParameterError("expected a CONTROLLER.json or --classical (with --system), "
                             "not both nor neither")
    ranges = _ranges(args.ranges)
    if args.classical:
        source = continuous = _classical(args)
        system = args.system
    else:
        from sysid.controllers import load_controller

        source = args.controller
        cf = load_controller(source)
        continuous, system = cf.controller, cf.system or args.system
        if args.system and cf.system and args.system != cf.system:
            raise ParameterError(f"--system {args.system} contradicts the controller file's "
                                 f"system {cf.system!r}")
    res = export_c(source, args.c_dir, args.name, float32=args.float32,
                   fixed_point=args.fixed_point, saturation=args.saturation, ranges=ranges,
                   h=args.h, horizon_s=args.horizon, system=system)
    out = res.summary()
    if args.check:
        out["check"] = _check(res, continuous, system, args, ranges)
    if args.json:
        print_json(out)
    else:
        _print(out)
    return 0


def _check(res: Any, continuous: Any, system: str | None, args: argparse.Namespace,
           ranges: dict | None) -> dict:
    from sysid.controllers.codegen.check import check_export
    from sysid.plots.export import plot_export_check
    from sysid.system.presets import parameters_for

    if system is None:
        raise ParameterError("--check: the controller file names no system; give --system")
    chk = check_export(res.realization, continuous, parameters_for(system),
                       saturation=args.saturation, ranges=ranges, horizon_s=args.horizon)
    figure = Path(args.c_dir) / f"{args.name}_check.png"
    plot_export_check(chk, figure)
    return {**chk.summary(), "figure": str(figure)}


def _print(out: dict) -> None:
    w = sys.stdout.write
    w(f"wrote {', '.join(out['files'])}\n")
    r = out["realization"]
    w(f"{r['states']} states, h = {r['h']:g} s, system {r['system']}, integrator "
      f"{r['integrator']}, {out['precision']}; saturation {out['saturation']} "
      f"(anti-windup: {out['anti_windup']})\n")
    fp = out["fixed_point"]
    if fp:
        ins = ", ".join(f"{k} {v['format']}" for k, v in fp["inputs"].items())
        w(f"fixed point: inputs {ins}\n  states "
          f"{', '.join(s['format'] for s in fp['states'])}; output {fp['output']['format']}\n"
          f"  worst-case state margin {fp['worst_case_state_margin']:.3g}x over "
          f"{fp['horizon_s']:g} s; output quantization noise {fp['output_noise_rms']:.3g} "
          f"N*m RMS ({fp['output_noise_where']})\n")
    chk = out.get("check")
    if chk:
        w(f"check ({chk['implementation']}): theta_p RMS difference, step / sweep:\n")
        for key in ("double_vs_continuous", "float32_vs_double", "fixed_vs_double"):
            w(f"  {key:22s} {chk['step'][key]['theta_p']:.3g} / "
              f"{chk['sweep'][key]['theta_p']:.3g}\n")
        tr = chk["sweep"]["tracking_response"]
        w(f"  theta_p/theta_p_ref, sampled (linear) vs continuous: largest difference "
          f"{tr['max_abs_diff']:.3g} at {tr['at_hz']:.3g} Hz (|T| {tr['sampled_magnitude']:.3g} "
          f"vs {tr['continuous_magnitude']:.3g})\n")
        w("  limit cycle (peak-to-peak theta_p rad, M_mot N*m): " + "; ".join(
            f"{a} {v['theta_p_pp_rad']:.3g}, {v['M_mot_pp_Nm']:.3g}"
            for a, v in chk["limit_cycle"].items()) + "\n")
        w(f"  figure {chk['figure']}\n")
