"""``sysid compare``: the controllers side by side — cut-off, peak and margins over J_arm."""

from __future__ import annotations

import argparse
import logging
import math
import sys
from typing import Any

from sysid.cli._common import (
    check_output_file,
    parse_float_list,
    print_json,
    read_params,
    resolve_system,
    scheduler_address,
    stages,
)
from sysid.errors import ParameterError

log = logging.getLogger(__name__)

EPILOG = """examples:
  sysid compare --system epas
  sysid compare --system ffb --arm-inertia 0,0.03,0.057,0.1 --json
  sysid compare --params fit-out/epas/parameters.toml
  sysid synth --params fit-out/epas/parameters.toml -o k.json
  sysid compare --params fit-out/epas/parameters.toml --controller k.json
      the H-infinity controller of `sysid synth` instead of synthesizing it again

  sysid compare --params fit-out/epas/parameters.toml --samples 500 --seed 1 \
      --plot cutoff_bands.png
      the same controllers on 500 plants drawn from the fit's uncertainty
  sysid compare --params fit-out/ffb/parameters.toml --fits fit-out/ffb/*/parameters.toml \
      --samples 2000 --no-hinf --scheduler tcp://host:8786

--controller FILE: a controller file (JSON) written by `sysid synth`; its system must
be the one compared (exit 2 otherwise). Without it the H-infinity controller is
synthesized with the default weights (the slow part of the comparison).

--samples N: plants drawn from the fitted distribution — log-normal around the fitted
values with the covariance of the parameter file ([stderr] and [correlation]), or with
--fits the spread of per-log fits (`sysid fit --per-file`) — each with every controller
(designed on the nominal plant) and every J_arm. The table gives the nominal value, the
median and the 5-95 % range over the stable samples (the disk margin DM balanced,
whatever --skew), and the probability of instability;
--sigma K widens every standard deviation K times. Runs in --workers local processes
(default: the CPU count from 20000 loops = samples x J_arm x controllers on; fewer run in
this process, faster than starting workers) or on a Dask cluster (--scheduler ADDR or
SYSID_SCHEDULER).
Margins: the loop broken at the motor torque M_mot. PM/GM the classical phase and gain
margins; DM the disk margin alpha = 1/max|S + (sigma - 1)/2| (balanced, sigma = 0, unless
--skew), DGM the gain interval in dB and DPM the phase in deg that it guarantees
together (a gain and a phase change inside the disk at once); "1 kHz": the same for the
sampled loop of the rig (ZOH plant, Euler controller at 1 ms), "-" for the ideal PID,
whose d/dt omega_p has no discrete form.

JSON: "system", "units" (of J_arm) and one row per controller, variant and J_arm (its
disk margins under "disk_margin", "disk_gain_margin_low_db", "disk_gain_margin_high_db",
"disk_phase_margin_deg", "disk_margin_hz", "disk_skew", the sampled loop's under the
same names with "sampled_" before them, and "sampled_phase_margin_deg",
"sampled_gain_margin_db"; null: none, or an unbounded end of the gain interval);
with --samples also "sampled": the distribution, the seed and one summary row per
controller and J_arm.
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
    p.add_argument("--system", choices=("epas", "ffb"), help="system (default: from --params)")
    p.add_argument("--params", metavar="FILE", help="parameter file (TOML) written by sysid fit")
    p.add_argument(
        "--arm-inertia", default="0,0.03,0.057,0.1", metavar="LIST",
        help="comma-separated driver arm inertias J_arm in kg*m^2 (default: %(default)s)",
    )
    p.add_argument("--controller", metavar="FILE",
                   help="H-infinity controller file (JSON) written by `sysid synth`, used "
                        "instead of synthesizing one")
    p.add_argument("--no-hinf", action="store_true", help="skip the H-infinity controller")
    p.add_argument("--skew", type=float, default=0.0, metavar="SIGMA",
                   help="skew of the disk margins: 0 balanced (default), 1 the sensitivity S, "
                        "-1 the complementary sensitivity T")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    g = p.add_argument_group("over the fitted uncertainty")
    g.add_argument("--samples", type=int, default=0, metavar="N",
                   help="plants drawn from the fit's uncertainty (default 0: nominal only)")
    g.add_argument("--seed", type=int, default=0, help="seed of the samples (default: %(default)s)")
    g.add_argument("--sigma", type=float, default=1.0, metavar="K",
                   help="multiply every standard deviation by K (default: %(default)s)")
    g.add_argument("--fits", nargs="+", metavar="FILE",
                   help="parameter files of per-log fits: sample from their spread")
    g.add_argument("--plot", metavar="FILE",
                   help="PNG of the cut-off bands and the instability probability over J_arm")
    g.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: the CPU count from 20000 loops "
                        "on, else this process)")
    g.add_argument("--scheduler", metavar="ADDR",
                   help="Dask scheduler address (default: SYSID_SCHEDULER if set)")
    p.set_defaults(func=run)


def controllers_for(system: str, params, *, hinf: Any = True) -> dict[str, Any]:
    """The controllers of the comparison, keyed by (controller, variant).

    ``hinf``: True synthesizes the H-infinity controller (default weights), False leaves
    it out, a controller object (e.g. a controller file's) is used as it is.
    """
    from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
    from sysid.system import presets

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


def _check_sampling(args: argparse.Namespace) -> None:
    if args.samples < 0:
        raise ParameterError(f"--samples: expected N >= 0, got {args.samples}")
    sampling_only = {"--fits": args.fits, "--plot": args.plot, "--workers": args.workers,
                     "--scheduler": args.scheduler, "--sigma": args.sigma != 1.0}
    given = [k for k, v in sampling_only.items() if v]
    if given and not args.samples:
        raise ParameterError(f"{', '.join(given)}: only with --samples N")
    if args.samples and not (args.params or args.fits):
        raise ParameterError("--samples: give --params FILE (a fit with [stderr]) or --fits "
                             "FILE... to sample from")
    if not (args.sigma >= 0 and math.isfinite(args.sigma)):
        raise ParameterError(f"--sigma: expected a finite K >= 0, got {args.sigma}")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers: expected N >= 1, got {args.workers}")
    if args.plot:
        check_output_file(args.plot, "--plot")


def _distribution(args: argparse.Namespace, system: str):
    from sysid.robustness import PlantDistribution

    if args.fits:
        pfs = [read_params(f, "--fits") for f in args.fits]
        other = sorted({pf.system for pf in pfs if pf.system != system})
        if other:
            raise ParameterError(f"--fits: fits of {other}, but the system compared is "
                                 f"{system!r}")
        dist = PlantDistribution.from_fits(pfs)
    else:
        dist = PlantDistribution.from_parameter_file(read_params(args.params))
    return dist.scaled(args.sigma)


def _sampled(args: argparse.Namespace, system: str, ctrls: dict, J_arm: list[float],
             bar: Any):
    import os

    from sysid.robustness import compare_samples

    dist = _distribution(args, system)
    keyed = {_key(name, variant): c for (name, variant), c in ctrls.items()}
    scheduler = scheduler_address(args.scheduler)
    client = None
    if scheduler:
        from distributed import Client

        client = Client(scheduler)
    try:
        grid = sorted(set(J_arm) | set(PLOT_J_ARM)) if args.plot else J_arm
        loops = args.samples * len(grid) * len(keyed)
        workers = args.workers or ((os.cpu_count() or 1) if loops >= PARALLEL_LOOPS else 1)
        res = compare_samples(dist, keyed, grid, n=args.samples, seed=args.seed,
                              workers=workers, client=client,
                              progress=lambda d, t: bar.note(f"{d}/{t} parts"))
    finally:
        if client is not None:
            client.close()
    if args.plot:
        _plot(res, args.plot, system, {k: c.label for k, c in keyed.items()})
    keep = res.summary["J_arm"].isin(J_arm)
    return res, res.summary[keep].reset_index(drop=True)


#: Loops (samples x J_arm x controllers) from which worker processes pay off by default:
#: starting them costs about 2 s, a loop about 1 ms (benchmarks/bench_robustness.py).
PARALLEL_LOOPS = 20000

#: J_arm grid of the --plot figure, kg*m^2 (with those of --arm-inertia).
PLOT_J_ARM = tuple(float(j) for j in (0.0, 0.01, 0.02, 0.03, 0.04, 0.057, 0.07, 0.085, 0.1))


def _key(name: str, variant: str) -> str:
    return name if variant in ("ideal", "reduced") else f"{name}:{variant}"


def _plot(res: Any, path: str, system: str, labels: dict[str, str]) -> None:
    from pathlib import Path

    from sysid.io.atomic import atomic_path
    from sysid.plots import plot_sampled_cutoff

    drawn = plot_sampled_cutoff(res.table, res.nominal, labels=labels, title=(
        f"{system}: {len(res.samples)} plants, {res.distribution.source}\n"
        "median and 5-95 % of the stable samples (dashed: nominal)"))
    with atomic_path(Path(path)) as tmp:
        drawn.fig.savefig(tmp, format="png", dpi=120)


def run(args: argparse.Namespace) -> int:
    from sysid import analysis

    J_arm = parse_float_list(args.arm_inertia, name="--arm-inertia")
    if not math.isfinite(args.skew):
        raise ParameterError(f"--skew: expected a finite real sigma, got {args.skew}")
    if any(j < 0 for j in J_arm):
        raise ParameterError(f"--arm-inertia: expected values >= 0 kg*m^2, got {J_arm}")
    if args.controller and args.no_hinf:
        raise ParameterError("give either --controller FILE or --no-hinf, not both")
    _check_sampling(args)
    if args.fits and not args.params and not args.system:
        args.system = read_params(args.fits[0], "--fits").system
    system, params = resolve_system(args.system, args.params)
    if args.fits and not args.params:
        params = _distribution(args, system).nominal   # the centre of the per-log fits
    hinf: Any = not args.no_hinf
    if args.controller:
        hinf = load_hinf(args.controller, system)
    with stages(3 if args.samples else 2, "controllers") as st:
        if hinf is True:
            st.note("H-infinity synthesis")
        with st.ticking():
            ctrls = controllers_for(system, params, hinf=hinf)
        st.next("closed loops")
        rows = []
        for (name, variant), ctrl in ctrls.items():
            for row in analysis.compare(params, {name: ctrl}, J_arm, skew=args.skew):
                row["variant"] = variant
                rows.append(row)
        sampled = summary = None
        if args.samples:
            st.next(f"{args.samples} sampled plants")
            with st.ticking():
                sampled, summary = _sampled(args, system, ctrls, J_arm, st)
    if args.json:
        keys = ("controller", "variant", "label", "J_arm", "cutoff_hz", "peak_db",
                "phase_margin_deg", "gain_margin_db", "stable", *analysis.DISK_KEYS,
                "disk_skew", *analysis.SAMPLED_KEYS)
        out = {"system": system, "units": {"J_arm": "kg*m^2"},
               "hinf_source": args.controller if args.controller else (
                   None if args.no_hinf else "synthesized (default weights)"),
               "results": [{k: r[k] for k in keys} for r in rows]}
        if sampled is not None:
            out["sampled"] = {**sampled.to_dict(), "summary": summary.to_dict(orient="records"),
                              "plot": args.plot}
        print_json(out)
        return 0
    _print_table(system, rows)
    if summary is not None:
        _print_sampled(sampled, summary, {_key(r["controller"], r["variant"]): r["label"]
                                          for r in rows})
    return 0


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)


def _interval(lo: Any, hi: Any) -> str:
    """The disk's gain interval in dB, '-inf'/'+inf' for an unbounded end."""
    if lo is None and hi is None:
        return "-"
    return f"{_fmt(lo, '.1f') if lo is not None else '-inf'}/" \
           f"{_fmt(hi, '+.1f') if hi is not None else '+inf'}"


def _print_table(system: str, rows: list[dict[str, Any]]) -> None:
    out = sys.stdout
    skew = rows[0].get("disk_skew", 0.0) if rows else 0.0
    out.write(f"system: {system}   (cut-off: first fall through -3 dB of the tracking response;\n"
              "margins: loop broken at the motor torque; DM the disk margin "
              f"{'balanced' if not skew else f'at skew {skew:g}'}, 1 kHz the sampled loop)\n")
    head = (f"{'controller':<48} {'J_arm':>6} {'cut-off':>8} {'peak':>6} {'PM':>7} {'GM':>7} "
            f"{'DM':>5} {'DGM':>11} {'DPM':>5} {'DM 1kHz':>7} {'DPM 1kHz':>8}  stable")
    out.write(head + "\n" + "-" * len(head) + "\n")
    for r in rows:
        stable_text = "yes" if r["stable"] else "NO"
        out.write(
            f"{r['label'][:48]:<48} {r['J_arm']:>6.3f} {_fmt(r['cutoff_hz'], '8.2f'):>8} "
            f"{_fmt(r['peak_db'], '6.2f'):>6} {_fmt(r['phase_margin_deg'], '7.1f'):>7} "
            f"{_fmt(r['gain_margin_db'], '7.1f'):>7} {_fmt(r.get('disk_margin'), '5.2f'):>5} "
            f"{_interval(r.get('disk_gain_margin_low_db'), r.get('disk_gain_margin_high_db')):>11} "
            f"{_fmt(r.get('disk_phase_margin_deg'), '5.1f'):>5} "
            f"{_fmt(r.get('sampled_disk_margin'), '7.2f'):>7} "
            f"{_fmt(r.get('sampled_disk_phase_margin_deg'), '8.1f'):>8}  {stable_text}\n"
        )
    out.write("units: J_arm kg*m^2, cut-off Hz, peak dB, PM deg, GM dB, DM alpha (-), DGM dB, "
              "DPM deg\n")


def _range(r: Any, k: str, spec: str) -> str:
    lo, hi = r[f"{k}_q05"], r[f"{k}_q95"]
    return f"{_fmt(r[f'{k}_median'], spec)} [{_fmt(lo, spec)}, {_fmt(hi, spec)}]".strip()


def _print_sampled(res: Any, summary: Any, labels: dict[str, str]) -> None:
    out = sys.stdout
    d = res.distribution
    rel = ", ".join(f"{n} {100 * v:.3g} %" for n, v in d.relative_stderr().items())
    out.write(f"\nover {len(res.samples)} plants drawn from the {d.source} (seed "
              f"{res.samples.seed}; relative std: {rel}):\n"
              "median [5 %, 95 %] over the stable samples; P(unst.) the unstable fraction\n")
    head = (f"{'controller':<36} {'J_arm':>6} {'cut-off nom.':>12} {'cut-off':>24} "
            f"{'peak':>20} {'PM':>20} {'DM':>18} {'P(unst.)':>8}")
    out.write(head + "\n" + "-" * len(head) + "\n")
    for _, r in summary.iterrows():
        out.write(
            f"{labels.get(r['controller'], r['controller'])[:36]:<36} {r['J_arm']:>6.3f} "
            f"{_fmt(r['cutoff_hz_nominal'], '12.2f'):>12} {_range(r, 'cutoff_hz', '.2f'):>24} "
            f"{_range(r, 'peak_db', '.2f'):>20} {_range(r, 'phase_margin_deg', '.1f'):>20} "
            f"{_range(r, 'disk_margin', '.2f'):>18} {100 * r['p_unstable']:>7.1f}%\n")
    worst = summary.loc[summary["p_unstable"].idxmax()] if len(summary) else None
    if worst is not None and worst["p_unstable"] > 0:
        out.write(f"worst: {labels.get(worst['controller'], worst['controller'])} at J_arm "
                  f"{worst['J_arm']:g}: unstable on {100 * worst['p_unstable']:.1f} % of the "
                  f"samples (most unstable: sample {worst['worst_sample']}, max Re = "
                  f"{worst['worst_max_real_pole']:.3g} rad/s)\n")
