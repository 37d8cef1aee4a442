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
    p.add_argument("--no-hinf", action="store_true", help="skip the H-infinity controller")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.set_defaults(func=run)


def controllers_for(system: str, params, *, hinf: bool = True) -> dict[str, Any]:
    """The controllers of the comparison, keyed by (controller, variant)."""
    gains = presets.gains_for(system)
    ctrls: dict[tuple[str, str], Any] = {
        ("classical", "ideal"): ClassicalPosition.from_gains(gains),
        ("classical", "reference_via_W_f"): ClassicalPosition.from_gains(
            gains, reference_derivatives="filtered"
        ),
        ("static_torque_feedback", "ideal"): StaticTorqueFeedback.from_gains(gains),
        ("torque_pi", "ideal"): TorquePI.from_gains(gains),
    }
    if hinf:
        from sysid.controllers.synthesis import default_hinf_controller

        ctrls[("hinf", "reduced")] = default_hinf_controller(system, params)
    return ctrls


def run(args: argparse.Namespace) -> int:
    J_arm = parse_float_list(args.arm_inertia, name="--arm-inertia")
    if any(j < 0 for j in J_arm):
        raise ParameterError(f"--arm-inertia: expected values >= 0 kg*m^2, got {J_arm}")
    system, params = resolve_system(args.system, args.params)
    with Progress(2, "controllers") as bar:
        ctrls = controllers_for(system, params, hinf=not args.no_hinf)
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
        print_json({"system": system, "results": [{k: r[k] for k in keys} for r in rows]})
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
