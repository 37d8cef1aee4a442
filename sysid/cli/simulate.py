"""``sysid simulate``: make a sine-sweep log (MCAP) of a simulated EPAS or FFb experiment."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from sysid.cli._common import check_output_file, print_json, read_params, stages

EPILOG = """\
examples:
  sysid simulate --system epas -o epas.mcap
      EPAS open loop, Table I parameters, 0.01-20 Hz, 0.4 N*m, 600 s, bundled JSON, zstd
  sysid simulate --system ffb --layout per_topic_ros2 --compression lz4 -o ffb.mcap
      FFb closed loop under the classical controller (15 Hz omega_p filter), ROS 2 Float64 topics
  sysid simulate --system epas --perturb 7 --duration 120 --f-start 0.05 -o epas_p7.mcap
      parameters scaled by seeded factors in [0.7, 1.4] (i_mot kept); truth in epas_p7.truth.toml
  sysid simulate --system ffb --params fitted.toml --J-arm 0.02 --delay -o ffb_arm.mcap
  sysid simulate --system epas --population 40 --spread 0.05 --duration 30 -o fleet/
      40 units around Table I (a few out of tolerance, one corrupt file) for `sysid batch`

Beside LOG.mcap the true parameters are written to LOG.truth.toml (a parameter
file with a [truth] table: c_p, J_arm, sweep, sensors, controller, seed).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="simulate a sine-sweep experiment and write it as an MCAP log",
        description=(
            "Simulate the sine-sweep experiments of the paper (section II-B) at 1 kHz: the EPAS "
            "open-loop motor-torque sweep with a rack load, or the FFb closed-loop pinion-angle "
            "reference sweep under the classical position controller. The plant is integrated "
            "exactly between samples, the controller runs in discrete time (Euler, 1 ms)."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--system", required=True, choices=("epas", "ffb"))
    p.add_argument("-o", "--output", required=True, help="output MCAP file")
    p.add_argument("--params", help="parameter file (TOML) with the true plant (default: Table I)")
    p.add_argument("--perturb", type=int, metavar="SEED",
                   help="scale each parameter but i_mot by a seeded factor in [0.7, 1.4]")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    g = p.add_argument_group("sweep")
    g.add_argument("--duration", type=float, default=600.0, help="sweep length, s (default 600)")
    g.add_argument("--f-start", type=float, default=0.01, help="start frequency, Hz (0.01)")
    g.add_argument("--f-stop", type=float,
                   help="stop frequency, Hz (default: 20 for epas, 15 for ffb)")
    g.add_argument("--amplitude", type=float,
                   help="peak value, SI: N*m of M_mot (epas, 0.4) or rad of theta_p_ref "
                        "(ffb, 1 deg = 0.017453)")
    g.add_argument("--sweep", choices=("log", "linear"), default="log")
    g.add_argument("--taper", type=float, default=0.02,
                   help="fraction of the sweep tapered at each end (0.02)")
    g = p.add_argument_group("plant and load")
    g.add_argument("--J-arm", type=float, default=0.0, help="coupled arm inertia, kg*m^2 (0)")
    g.add_argument("--c-p", type=float, default=20.0,
                   help="epas rack stiffness at the pinion, N*m/rad (20, the 10 km/h case)")
    g.add_argument("--load-std", type=float, default=0.1,
                   help="epas random rack load, std N*m at the pinion (0.1)")
    g.add_argument("--load-bandwidth", type=float, default=2.0,
                   help="corner of the random load's low-pass, Hz (2)")
    g.add_argument("--friction", type=float, default=0.0,
                   help="epas Coulomb friction on the motor, N*m (0: off)")
    g = p.add_argument_group("sensors")
    g.add_argument("--theta-quantum", type=float, default=1e-4, help="theta_p resolution, rad")
    g.add_argument("--omega-quantum", type=float, default=1e-3,
                   help="omega_p and omega_s resolution, rad/s")
    g.add_argument("--torque-quantum", type=float, default=1e-3, help="M_tb resolution, N*m")
    g.add_argument("--theta-noise", type=float, default=5e-5, help="theta_p noise std, rad")
    g.add_argument("--torque-noise", type=float, default=5e-3, help="M_tb noise std, N*m")
    g.add_argument("--delay", action="store_true", help="one-sample sensor delay")
    g = p.add_argument_group("log")
    g.add_argument("--layout", choices=("bundled", "per_topic_json", "per_topic_ros2"),
                   default="bundled")
    g.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    g.add_argument("--chunk-size", type=int, default=4 * 1024 * 1024, help="bytes (4 MiB)")
    g.add_argument("--signals", help="comma-separated signals to log (default: all)")
    g.add_argument("--no-message-index", action="store_true",
                   help="omit the optional message-index records (smaller files)")
    g = p.add_argument_group("population (a fleet of units for `sysid batch`)")
    g.add_argument("--population", type=int, metavar="N",
                   help="write N logs of units drawn around the plant into the directory -o "
                        "(sysid.simulation.fleet.write_fleet), with truth.csv and limits.toml")
    g.add_argument("--spread", type=float, default=0.05,
                   help="relative std of each parameter over the units (0.05)")
    g.add_argument("--out-of-tolerance", type=int, metavar="K",
                   help="units with one parameter out of tolerance (default N // 20, >= 1)")
    g.add_argument("--outliers", type=int, default=0, metavar="K",
                   help="units within tolerance but far from the population (0)")
    g.add_argument("--corrupt", type=int, default=1, metavar="K", help="corrupt files (1)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def _population(args: argparse.Namespace) -> int:
    """--population N: a fleet of N short logs in the directory -o."""
    from sysid.simulation.fleet import write_fleet

    params = read_params(args.params).parameters if args.params else None
    truth = write_fleet(args.output, args.population, args.spread, args.seed,
                        system=args.system, out_of_tolerance=args.out_of_tolerance,
                        outliers=args.outliers, corrupt=args.corrupt,
                        duration_s=args.duration, f_start=args.f_start, f_stop=args.f_stop,
                        nominal=params)
    if args.json:
        print_json({"output": str(args.output), "units": len(truth),
                    "truth": truth.to_dict("records")})
    else:
        sys.stdout.write(f"wrote {len(truth)} logs, truth.csv and limits.toml to "
                         f"{args.output}\n")
    return 0


def _generator(args: argparse.Namespace) -> str:
    """The canonical command line: every setting explicit, in a fixed order."""
    parts = ["sysid", "simulate", "--system", args.system]
    if args.params:
        parts += ["--params", str(args.params)]
    if args.perturb is not None:
        parts += ["--perturb", str(args.perturb)]
    parts += ["--seed", str(args.seed)]
    for opt in ("duration", "f_start", "f_stop", "amplitude"):
        value = getattr(args, opt)
        if value is not None:
            parts += [f"--{opt.replace('_', '-')}", repr(float(value))]
    parts += ["--sweep", args.sweep, "--taper", repr(args.taper), "--J-arm", repr(args.J_arm)]
    if args.system == "epas":
        parts += ["--c-p", repr(args.c_p), "--load-std", repr(args.load_std),
                  "--load-bandwidth", repr(args.load_bandwidth), "--friction", repr(args.friction)]
    parts += ["--theta-quantum", repr(args.theta_quantum), "--omega-quantum",
              repr(args.omega_quantum), "--torque-quantum", repr(args.torque_quantum),
              "--theta-noise", repr(args.theta_noise), "--torque-noise", repr(args.torque_noise)]
    if args.delay:
        parts.append("--delay")
    parts += ["--layout", args.layout, "--compression", args.compression,
              "--chunk-size", str(args.chunk_size)]
    if args.signals:
        parts += ["--signals", args.signals]
    if args.no_message_index:
        parts.append("--no-message-index")
    parts += ["-o", str(args.output)]
    return " ".join(parts)


def truth_path(output: str | Path) -> Path:
    """``LOG.mcap`` -> ``LOG.truth.toml`` beside it."""
    out = Path(output)
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return out.with_name(f"{stem}.truth.toml")


def _plant(args: argparse.Namespace):
    """The true plant: ``--params`` (of the system ``--system``) or Table I, ``--perturb``ed."""
    from sysid.simulation import perturb_parameters
    from sysid.system.presets import parameters_for

    if args.params:
        pf = read_params(args.params)
        if pf.system != args.system:
            raise ValueError(
                f"--params {args.params}: a {pf.system!r} parameter file, but --system is "
                f"{args.system!r}"
            )
        params = pf.parameters
    else:
        params = parameters_for(args.system)
    if args.perturb is not None:
        params = perturb_parameters(params, args.perturb)
    return params


def _experiment(args: argparse.Namespace):
    """The sweep (with the system's default stop frequency and amplitude) and the sensors."""
    from sysid.simulation import SensorSpec, Sweep

    f_stop = args.f_stop if args.f_stop is not None else (20.0 if args.system == "epas" else 15.0)
    amplitude = args.amplitude
    if amplitude is None:
        amplitude = 0.4 if args.system == "epas" else math.radians(1.0)
    sweep = Sweep(args.f_start, f_stop, args.duration, amplitude, kind=args.sweep,
                  taper_fraction=args.taper)
    sensors = SensorSpec(
        theta_p_quantum=args.theta_quantum, omega_p_quantum=args.omega_quantum,
        omega_s_quantum=args.omega_quantum, M_tb_quantum=args.torque_quantum,
        theta_p_noise_std=args.theta_noise, M_tb_noise_std=args.torque_noise,
        delay_samples=1 if args.delay else 0,
    )
    return sweep, sensors


def _simulate(args: argparse.Namespace, params, sweep, sensors, generator: str):
    """The simulation result of the EPAS open-loop or the FFb closed-loop experiment."""
    from sysid.simulation import (
        CoulombFriction,
        RackLoad,
        simulate_epas_open_loop,
        simulate_ffb_closed_loop,
    )

    if args.system == "epas":
        return simulate_epas_open_loop(
            params, sweep=sweep, sensors=sensors, J_arm=args.J_arm, seed=args.seed,
            load=RackLoad(c_p=args.c_p, noise_std=args.load_std,
                          noise_bandwidth_hz=args.load_bandwidth),
            friction=CoulombFriction(torque=args.friction), generator=generator,
        )
    return simulate_ffb_closed_loop(
        params, sweep=sweep, sensors=sensors, J_arm=args.J_arm, seed=args.seed,
        generator=generator,
    )


def _print_summary(args: argparse.Namespace, result, out: Path, truth: Path,
                   signals: list[str] | None, t_sim: float, t_all: float) -> None:
    """What was written, as JSON (``--json``) or as one line."""
    duration = result.n_samples / result.fs
    summary = {
        "output": str(out),
        "truth_file": str(truth),
        "bytes": out.stat().st_size,
        "simulation_s": t_sim,
        "total_s": t_all,
        "realtime_ratio_simulation": duration / t_sim if t_sim > 0 else None,
        **result.summary(),
    }
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(
            f"wrote {out} ({summary['bytes'] / 1e6:.2f} MB, {result.n_samples} samples, "
            f"{len(signals or result.signals.columns)} signals) and {truth}; simulated "
            f"{duration:.0f} s in {t_sim:.2f} s ({summary['realtime_ratio_simulation']:.0f}x "
            f"real time)\n"
        )


def run(args: argparse.Namespace) -> int:
    from sysid.io.mcap_writer import write_mcap
    from sysid.io.paramfile import write_parameter_file

    if args.population is not None:
        return _population(args)
    check_output_file(args.output, "-o")
    check_output_file(truth_path(args.output), "-o")
    params = _plant(args)
    sweep, sensors = _experiment(args)
    generator = _generator(args)
    signals = [s.strip() for s in args.signals.split(",") if s.strip()] if args.signals else None
    t0 = time.perf_counter()
    with stages(3, f"simulate {args.system} {args.duration:g} s") as bar:
        with bar.ticking():
            result = _simulate(args, params, sweep, sensors, generator)
        t_sim = time.perf_counter() - t0
        bar.next(f"write {Path(args.output).name}")
        with bar.ticking():
            out = write_mcap(
                args.output, result, layout=args.layout, compression=args.compression,
                chunk_size=args.chunk_size, signals=signals,
                message_index=not args.no_message_index,
            )
        truth = truth_path(out)
        bar.next(f"write {truth.name}")
        write_parameter_file(truth, result.parameter_file())
    _print_summary(args, result, out, truth, signals, t_sim, time.perf_counter() - t0)
    return 0
