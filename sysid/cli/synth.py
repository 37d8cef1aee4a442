"""``sysid synth``: the H∞ position controller with torque feedback from a parameter file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sysid.errors import ParameterError

WEIGHT_NAMES = ("tuned", "paper", "classical")

EPILOG = """examples:
  sysid synth --system epas -o controller.json
  sysid synth --params fit-out/ffb/parameters.toml --weights classical -o k.json
  sysid synth --system epas --weights paper -o k.json --mat k.mat --json
  sysid synth --system epas --weights my_weights.json -o k.json

weights: 'tuned' (default; Table IV rescaled, see docs/hinf-reproduction.md), 'paper'
(Table IV as printed), 'classical' (fitted to the plant's classical closed loop, III-B),
or a JSON/TOML file with every HinfWeights field.

--json: the synthesis summary with "system" and "output"; "stable_up_to" holds the
largest J_arm (kg*m^2) with stable loops, "full" and "reduced", null meaning stable
over the whole J_arm range checked, including J_arm -> infinity.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "synth", help="synthesize the H-infinity position controller (section III-B)",
        description="H-infinity position controller with torque feedback: disc |1+h*lambda|<=1, "
                    "13 -> 5 states, explicit Euler at h.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system (default: the parameter file's)")
    p.add_argument("--params", help="parameter file (TOML, written by `sysid fit`); default "
                                    "Table I of --system")
    p.add_argument("--weights", default="tuned",
                   help=f"one of {', '.join(WEIGHT_NAMES)} or a JSON/TOML file")
    p.add_argument("-o", "--output", required=True, help="controller JSON file")
    p.add_argument("--mat", help="also write a MATLAB .mat file (Simulink/dSPACE)")
    p.add_argument("--h", type=float, default=1e-3, help="Euler step / disc, s (default 1e-3)")
    p.add_argument("--order", type=int, default=None,
                   help="reduced order of K0, from 1 to the full order (13 for the shipped "
                        "weights; default 5)")
    p.add_argument("--json", action="store_true", help="print the synthesis summary as JSON")
    p.set_defaults(func=run)


def load_weights(spec: str, system: str, params, gains=None):
    """Weights by name or from a JSON/TOML file."""
    from sysid.controllers import weights as W
    from sysid.system.presets import gains_for

    if spec == "paper":
        return W.paper_weights(system)
    if spec == "tuned":
        return W.tuned_weights(system)
    if spec == "classical":
        return W.weights_from_classical(params, gains or gains_for(system))
    path = Path(spec)
    if not path.is_file():
        raise ParameterError(f"--weights: expected one of {WEIGHT_NAMES} or a file, got {spec!r}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"--weights {path}: expected a JSON or TOML weights file, found "
                             "binary data") from None
    if path.suffix.lower() == ".toml":
        import tomllib

        data = tomllib.loads(text)
    else:
        data = json.loads(text)
    data = data.get("weights", data)
    return W.HinfWeights.from_mapping(data, name=data.get("name", path.stem))


def _stable_text(value: float) -> str:
    return "infinity (the whole range checked)" if value == float("inf") else f"{value:.4g} kg*m^2"


def run(args: argparse.Namespace) -> int:
    from sysid.cli._common import (
        STABLE_UP_TO_NULL,
        check_output_file,
        print_json,
        resolve_system,
        stages,
    )
    from sysid.controllers.augmentation import generalized_plant
    from sysid.controllers.controller_file import write_controller, write_controller_mat
    from sysid.controllers.synthesis import DEFAULT_ORDER, cached_synthesis, synthesize_hinf

    check_output_file(args.output, "-o")
    if args.mat:
        check_output_file(args.mat, "--mat")
    with stages(3, "parameters and weights") as bar:
        args.system, params = resolve_system(args.system, args.params)
        weights = load_weights(args.weights, args.system, params)
        order = DEFAULT_ORDER[args.system] if args.order is None else args.order
        # the full-order K0 has the generalized plant's order (cheap to build, before
        # synthesis)
        full = generalized_plant(params, weights).nstates
        if not 1 <= order <= full:
            raise ParameterError(f"--order: expected 1 <= order <= {full} (the full order "
                                 f"of K0 with the {weights.name} weights), got {order}")
        bar.next("H-inf synthesis")
        with bar.ticking():
            if args.h == 1e-3 and order == DEFAULT_ORDER[args.system] and not bar.bar.enabled:
                res = cached_synthesis(args.system, params, weights)  # shared with `compare`
            else:  # the same synthesis, reporting its stages on the bar
                res = synthesize_hinf(params, weights, h=args.h, order=order,
                                      progress=bar.note)
        if res.order != order:
            raise ParameterError(f"--order {order}: the synthesis gave a controller of "
                                 f"{res.order} states (full order {res.order_full}); nothing "
                                 "written")
        bar.next("write controller file")
        written = write_controller(args.output, res, system=args.system)
        if args.mat:
            write_controller_mat(args.mat, written)
    summary = {"system": args.system, **res.summary(), "output": str(args.output),
               "stable_up_to_null": STABLE_UP_TO_NULL}
    if args.json:
        print_json(summary)
    else:
        print(f"H-inf {args.system} ({weights.name} weights): gamma design "
              f"{res.gamma_design:.4f}, achieved {res.gamma_achieved:.4f}; K0 "
              f"{res.order_full} -> {res.order} states ({res.info.get('design')}); "
              f"reduction error "
              f"{res.reduction_error:.4f} at {res.reduction_error_hz:.2f} Hz; stable up to "
              f"J_arm = {_stable_text(res.stable_up_to['reduced'])}; wrote {args.output}")
    return 0
