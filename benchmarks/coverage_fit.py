"""Coverage of the fit's standard errors over seeded simulations (issue 6, tier c).

For each seed the plant is the preset scaled by random factors in [0.7, 1.4]
(``sysid.simulation.perturb_parameters``), the sweep is simulated with the
project's simulator (noise and quantization of ``SensorSpec()``), the FRFs are
estimated and fitted; the script prints per parameter the fraction of seeds
with |estimate − truth| <= 1.96·stderr (nominal 95 %) and <= 1·stderr
(nominal 68 %), and the largest relative error.

    python benchmarks/coverage_fit.py --system epas --seeds 20
    python benchmarks/coverage_fit.py --system ffb --seeds 20
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def run_seed(system: str, seed: int, duration_s: float, noise: str = "auto"):
    from sysid.estimation import estimate
    from sysid.identification.pipeline import fit_logs
    from sysid.simulation import recording_from_simulation, simulate_for_fit

    true, sim = simulate_for_fit(system, seed, duration_s=duration_s)
    res = fit_logs([estimate(recording_from_simulation(sim))], direct=False,
                   noise=noise)
    return true, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", choices=("epas", "ffb"), default="epas")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--duration", type=float, default=120.0, help="sweep length, s")
    ap.add_argument("--noise", choices=("auto", "frf", "constant", "residual"), default="auto")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    z, rel = {}, {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        true, res = run_seed(args.system, seed, args.duration, args.noise)
        for n in res.free:
            t = getattr(true, n)
            z.setdefault(n, []).append((res.values[n] - t) / res.stderr[n])
            rel.setdefault(n, []).append(res.values[n] / t - 1)
    print(f"{args.system}: {args.seeds} seeds, sweep {args.duration:g} s, noise shape "
          f"{args.noise}, {time.perf_counter() - t0:.1f} s")
    print(f"{'param':<6} {'cover95':>8} {'cover68':>8} {'mean z':>7} {'std z':>6} "
          f"{'max|rel err|':>13} {'mean rel err':>13}")
    for n in z:
        zz, rr = np.array(z[n]), np.array(rel[n])
        print(f"{n:<6} {np.mean(np.abs(zz) <= 1.96):>8.2f} {np.mean(np.abs(zz) <= 1.0):>8.2f} "
              f"{zz.mean():>+7.2f} {zz.std():>6.2f} {np.max(np.abs(rr)):>12.1%} "
              f"{rr.mean():>+12.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
