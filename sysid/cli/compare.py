"""``sysid compare``: the controllers side by side — cut-off, peak and margins over J_arm."""

from __future__ import annotations

import argparse
import logging
import math
import sys
from typing import Any

from sysid import analysis, presets
from sysid.cli._common import Progress, parse_float_list, print_json, resolve_system
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.errors import ParameterError

log = logging.getLogger(__name__)

EPILOG = """examples:
  sysid compare --system epas
  sysid compare --system ffb --arm-inertia 0,0.03,0.057,0.1 --json
  sysid compare --params fit-out/epas/parameters.toml
  sysid synth --params fit-out/epas/parameters.toml -o k.json
  sysid compare --params fit-out/epas/parameters.toml --controller k.json
      the H-infinity controller of `sysid synth` instead of synthesizing it again

--controller FILE: a controller file (JSON) written by `sysid synth`; its system must
be the one compared (exit 2 otherwise). Without it the H-infinity controller is
synthesized with the default weights (the slow part of the comparison).
JSON: "system", "units" (of J_arm) and one row per controller, variant and J_arm.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="compare the position controllers (cut-off, peak, margins over J_arm)",
        description=(
            "Closed-loop comparison of the classical position controller (ideal, and with its "
            "reference derivatives through W_f), static torque feedback, the torque PI and, where "
            "available, the H-infinity controller, on the model of a system."
        ),
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--system", choices=presets.SYSTEMS, help="system (default: from --params)")
    p.add_argument("--params", metavar="FILE", help="parameter file (TOML) written by sysid fit")
    p.add_argument(
        "--arm-inertia", default="0,0.03,0.057,0.1", metavar="LIST",
        help="comma-separated driver arm inertias J_arm in kg*m^2 (default: %(default)s)",
    )
    p.add_argument("--controller", metavar="FILE",
                   help="H-infinity controller file (JSON) written by `sysid synth`, used "
                        "instead of synthesizing one")
    p.add_argument("--no-hinf", action="store_true", help="skip the H-infinity controller")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.set_defaults(func=run)


def controllers_for(system: str, params, *, hinf: Any = True) -> dict[str, Any]:
    """The controllers of the comparison, keyed by (controller, variant).

    ``hinf``: True synthesizes the H-infinity controller (default weights), False leaves
    it out, a controller object (e.g. a controller file's) is used as it is.
    """
    gains = presets.gains_for(system)
    ctrls: dict[tuple[str, str], Any] = {
        ("classical", "ideal"): ClassicalPosition.from_gains(gains),
        ("classical", "reference_via_W_f"): ClassicalPosition.from_gains(
            gains, reference_derivatives="filtered"
        ),
        ("static_torque_feedback", "ideal"): StaticTorqueFeedback.from_gains(gains),
        ("torque_pi", "ideal"): TorquePI.from_gains(gains),
    }
    if hinf is True:
        from sysid.controllers.synthesis import default_hinf_controller

        ctrls[("hinf", "reduced")] = default_hinf_controller(system, params)
    elif hinf is not False and hinf is not None:
        ctrls[("hinf", "reduced")] = hinf
    return ctrls


def load_hinf(path: str, system: str) -> Any:
    """The H-infinity controller of a `sysid synth` controller file designed for ``system``."""
    from sysid.controllers import load_controller

    cf = load_controller(path)
    if cf.system is None:
        log.warning("--controller %s names no system; used as a %s controller", path, system)
    elif cf.system != system:
        raise ParameterError(f"--controller {path}: a controller for {cf.system!r}, but the "
                             f"system compared is {system!r}")
    return cf.controller


def run(args: argparse.Namespace) -> int:
    J_arm = parse_float_list(args.arm_inertia, name="--arm-inertia")
    if any(j < 0 for j in J_arm):
        raise ParameterError(f"--arm-inertia: expected values >= 0 kg*m^2, got {J_arm}")
    if args.controller and args.no_hinf:
        raise ParameterError("give either --controller FILE or --no-hinf, not both")
    system, params = resolve_system(args.system, args.params)
    hinf: Any = not args.no_hinf
    if args.controller:
        hinf = load_hinf(args.controller, system)
    with Progress(2, "controllers") as bar:
        if hinf is True:
            bar.advance(0, "H-infinity synthesis")
        ctrls = controllers_for(system, params, hinf=hinf)
        bar.advance(label="closed loops")
        rows = []
        for (name, variant), ctrl in ctrls.items():
            for row in analysis.compare(params, {name: ctrl}, J_arm):
                row["variant"] = variant
                rows.append(row)
        bar.advance(label="done")
    if args.json:
        keys = ("controller", "variant", "label", "J_arm", "cutoff_hz", "peak_db",
                "phase_margin_deg", "gain_margin_db", "stable")
        print_json({"system": system, "units": {"J_arm": "kg*m^2"},
                    "hinf_source": args.controller if args.controller else (
                        None if args.no_hinf else "synthesized (default weights)"),
                    "results": [{k: r[k] for k in keys} for r in rows]})
        return 0
    _print_table(system, rows)
    return 0


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)


def _print_table(system: str, rows: list[dict[str, Any]]) -> None:
    out = sys.stdout
    out.write(f"system: {system}   (cut-off: first fall through -3 dB of the tracking response;\n"
              "margins: loop broken at the motor torque)\n")
    head = f"{'controller':<48} {'J_arm':>6} {'cut-off':>8} {'peak':>6} {'PM':>7} {'GM':>7}  stable"
    out.write(head + "\n" + "-" * len(head) + "\n")
    for r in rows:
        out.write(
            f"{r['label'][:48]:<48} {r['J_arm']:>6.3f} {_fmt(r['cutoff_hz'], '8.2f'):>8} "
            f"{_fmt(r['peak_db'], '6.2f'):>6} {_fmt(r['phase_margin_deg'], '7.1f'):>7} "
            f"{_fmt(r['gain_margin_db'], '7.1f'):>7}  {'yes' if r['stable'] else 'NO'}\n"
        )
    out.write("units: J_arm kg*m^2, cut-off Hz, peak dB, PM deg, GM dB\n")
