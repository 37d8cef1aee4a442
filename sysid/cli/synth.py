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

  sysid synth --params fit-out/ffb/parameters.toml --robust-to-fit --sigma 2 -o k.json
      one controller for the nominal plant and the plants at +-2 sigma of the fit

--json: the synthesis summary with "system" and "output"; "stable_up_to" holds the
largest J_arm (kg*m^2) with stable loops, "full" and "reduced", null meaning stable
over the whole J_arm range checked, including J_arm -> infinity. "margins" holds the
reduced controller's margins on the nominal plant (J_arm = 0), the loop broken at the
motor torque: "continuous" and "sampled" (ZOH plant, the Euler controller at --h), each
with the phase and gain margins and the balanced disk margin ("disk_margin" alpha, the
gain interval "disk_gain_margin_low_db"/"_high_db", "disk_phase_margin_deg",
"disk_margin_hz"), and "h".

--robust-to-fit (needs --params with [stderr]): the structured 5-state design on the
nominal plant and the plants at +-K sigma (--sigma K, default 2) along the --directions
principal directions of the fit's covariance, plus, for up to --rounds rounds, the most
unstable of --screen samples at K sigma it fails on; verified on --verify fresh samples
(stability for J_arm up to 1 kg*m^2 and gamma on each) beside the nominal design's
failure rate on the same samples. The controller file gets a "robust" section.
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
    g = p.add_argument_group("robust to the fitted uncertainty")
    g.add_argument("--robust-to-fit", action="store_true",
                   help="design over plants chosen from the fit's uncertainty")
    g.add_argument("--sigma", type=float, default=2.0, metavar="K",
                   help="the design and the samples at K x the fitted spread (default 2)")
    g.add_argument("--directions", type=int, default=3, metavar="N",
                   help="principal directions of the covariance in the design set (default 3)")
    g.add_argument("--screen", type=int, default=500, metavar="N",
                   help="screening samples per round (default 500)")
    g.add_argument("--rounds", type=int, default=3, metavar="N",
                   help="screening rounds (default 3)")
    g.add_argument("--verify", type=int, default=2000, metavar="N",
                   help="fresh samples of the verification (default 2000)")
    g.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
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


def margins_summary(params, controller, h: float) -> dict[str, Any]:
    """The controller's margins on the nominal plant, continuous and sampled at ``h``."""
    from sysid import analysis
    from sysid.system.model import SteeringModel

    model = SteeringModel(params)
    return {"continuous": analysis.margins(model, controller).summary(),
            "sampled": analysis.margins(model, controller, dt=h).summary(), "h": h}


def _margins_text(m: dict[str, Any]) -> str:
    def one(d: dict[str, Any]) -> str:
        if d["disk_margin"] is None:
            return "-"
        hi = d["disk_gain_margin_high_db"]
        gain = "unbounded" if hi is None else f"+-{hi:.1f} dB"
        return f"{d['disk_margin']:.3f} ({gain}, {d['disk_phase_margin_deg']:.1f} deg)"

    return (f"disk margin {one(m['continuous'])}, sampled at {1e3 * m['h']:g} ms "
            f"{one(m['sampled'])}")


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
    if args.robust_to_fit:
        return _run_robust(args)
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
               "stable_up_to_null": STABLE_UP_TO_NULL,
               "margins": margins_summary(params, res.controller, args.h)}
    if args.json:
        print_json(summary)
    else:
        print(f"H-inf {args.system} ({weights.name} weights): gamma design "
              f"{res.gamma_design:.4f}, achieved {res.gamma_achieved:.4f}; K0 "
              f"{res.order_full} -> {res.order} states ({res.info.get('design')}); "
              f"reduction error "
              f"{res.reduction_error:.4f} at {res.reduction_error_hz:.2f} Hz; stable up to "
              f"J_arm = {_stable_text(res.stable_up_to['reduced'])}; "
              f"{_margins_text(summary['margins'])}; wrote {args.output}")
    return 0


def _run_robust(args: argparse.Namespace) -> int:
    """``--robust-to-fit``: :func:`sysid.robustness.design.robust_hinf`."""
    import dataclasses
    import math

    from sysid.cli._common import print_json, read_params, stages
    from sysid.controllers.controller_file import (
        ControllerFile,
        write_controller,
        write_controller_mat,
    )
    from sysid.controllers.synthesis import DEFAULT_ORDER, cached_synthesis
    from sysid.robustness import PlantDistribution
    from sysid.robustness.design import robust_hinf

    if not args.params:
        raise ParameterError("--robust-to-fit: give --params FILE (a fit with [stderr])")
    if not (math.isfinite(args.sigma) and args.sigma > 0):
        raise ParameterError(f"--sigma: expected a finite K > 0, got {args.sigma}")
    for name in ("directions", "screen", "verify"):
        if getattr(args, name) < 1:
            raise ParameterError(f"--{name}: expected N >= 1, got {getattr(args, name)}")
    if args.rounds < 0:
        raise ParameterError(f"--rounds: expected N >= 0, got {args.rounds}")
    pf = read_params(args.params)
    if args.system and args.system != pf.system:
        raise ParameterError(f"--system {args.system} contradicts the parameter file's "
                             f"system {pf.system!r}")
    args.system = pf.system
    dist = PlantDistribution.from_parameter_file(pf)
    weights = load_weights(args.weights, args.system, pf.parameters)
    order = DEFAULT_ORDER[args.system] if args.order is None else args.order
    with stages(4, "nominal design") as bar:
        with bar.ticking():
            nominal = cached_synthesis(args.system, pf.parameters, weights)
        bar.next("robust design")
        with bar.ticking():
            rd = robust_hinf(dist, weights, sigma=args.sigma, n_directions=args.directions,
                             screen=args.screen, rounds=args.rounds, verify=args.verify,
                             seed=args.seed, nominal_controller=nominal.controller,
                             progress=bar.note, h=args.h, order=order)
        bar.next("write controller file")
        content = dataclasses.replace(
            ControllerFile.from_synthesis(rd.synthesis, system=args.system),
            robust=rd.summary())
        written = write_controller(args.output, content)
        if args.mat:
            write_controller_mat(args.mat, written)
        bar.next("done")
    summary = {"system": args.system, **rd.synthesis.summary(), "robust": rd.summary(),
               "nominal_gamma_achieved": nominal.gamma_achieved, "output": str(args.output),
               "margins": margins_summary(pf.parameters, rd.synthesis.controller, args.h)}
    if args.json:
        print_json(summary)
        return 0
    r = rd.summary()
    n = r["verified_samples"]
    print(f"H-inf {args.system}, robust to the fit ({weights.name} weights): designed on "
          f"{r['design_plants']} plants (nominal and {args.sigma:g} sigma; {r['rounds']} "
          f"screening rounds); gamma {r['gamma_design_plants']:.4f} on them (nominal design "
          f"{nominal.gamma_achieved:.4f}); on {n} fresh samples at {args.sigma:g} sigma: "
          f"stable {r['verified_stable']}/{n} (nominal design "
          f"{r.get('nominal_design_stable', '?')}/{n}), gamma median "
          f"{r['gamma_verified_median']:.4f}, 95 % {r['gamma_verified_q95']:.4f}; "
          f"{_margins_text(summary['margins'])}; wrote {args.output}")
    return 0
