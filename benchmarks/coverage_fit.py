"""Coverage of the fit's standard errors, every route, and the false-alarm rate of "logs disagree".

For each route of the harness ``tests/sysid/identification/coverage_harness.py``
(open loop, indirect and direct closed loop, two logs jointly, per file) and
each noise level (the shipped logs' sensor and rack-load noise times 1 and 5),
seeded trials of a randomly scaled plant; printed per parameter: the fraction of estimates within
±1.96 σ of the truth (nominal 0.95), within ±1 σ (0.68), the mean and the
spread of the z-scores; and the pooled fraction. Then the "logs disagree"
test over pairs of logs of one plant (false alarms; stated rate at most 1 %), of
plants 10 % apart in c_tb and of plants a few standard errors apart (``--near``;
detections).

    python benchmarks/coverage_fit.py                       # 100 seeds, both levels, ~30 min
    python benchmarks/coverage_fit.py --seeds 20 --routes open_loop,direct --pairs 0
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

# The study's harness lives with the tests that run a few of its seeds; run as
# ``python benchmarks/coverage_fit.py`` the repository root is not on sys.path.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)


def _trial(args):
    from tests.sysid.identification.coverage_harness import trial

    route, seed, scale = args
    try:
        return trial(route, seed, scale)
    except Exception as exc:  # a failed fit is a row of the table, not the end of the study
        return repr(exc)


def _pair(args):
    from tests.sysid.identification.coverage_harness import disagreement_trial

    seed, ratio = args
    return disagreement_trial(seed, ratio)


def main(argv=None) -> int:
    from tests.sysid.identification.coverage_harness import ROUTES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", default=",".join(ROUTES))
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--noise-scales", default="1,5")
    ap.add_argument("--pairs", type=int, default=100, help="pairs for the disagreement test")
    ap.add_argument("--near", type=float, default=5e-5,
                    help="a small relative c_tb difference for the power of the test (5e-5: 3 to "
                         "8 combined standard errors on these plants at the shipped noise)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    routes = [r for r in args.routes.split(",") if r]
    scales = [float(s) for s in args.noise_scales.split(",") if s]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"{sys.version.split()[0]}, numpy {np.__version__}, {args.workers} workers")
    with ProcessPoolExecutor(args.workers) as pool:
        for route in routes:
            for scale in scales:
                t0 = time.perf_counter()
                rows = list(pool.map(_trial, [(route, s, scale) for s in seeds]))
                failed = [r for r in rows if isinstance(r, str)]
                z: dict[str, list[float]] = {}
                for r in rows:
                    if isinstance(r, str):
                        continue
                    for name, est, se, truth in r:
                        z.setdefault(name, []).append((est - truth) / se)
                allz = np.concatenate([np.asarray(v) for v in z.values()])
                print(f"\n{route}, noise x{scale:g}: {args.seeds} seeds, {len(failed)} failed, "
                      f"{time.perf_counter() - t0:.0f} s; pooled within 1.96 sigma: "
                      f"{np.mean(np.abs(allz) <= 1.96):.3f} (nominal 0.95)")
                print(f"  {'param':<6} {'n':>4} {'cover95':>8} {'cover68':>8} {'mean z':>7} "
                      f"{'std z':>6}")
                for name, v in z.items():
                    v = np.asarray(v)
                    print(f"  {name:<6} {v.size:>4} {np.mean(np.abs(v) <= 1.96):>8.3f} "
                          f"{np.mean(np.abs(v) <= 1.0):>8.3f} {v.mean():>+7.2f} {v.std():>6.2f}")
                for f in failed[:3]:
                    print(f"  failed: {f}")
        if args.pairs:
            pair_seeds = range(args.first_seed, args.first_seed + args.pairs)
            t0 = time.perf_counter()
            same = list(pool.map(_pair, [(s, 1.0) for s in pair_seeds]))
            apart = list(pool.map(_pair, [(s, 1.1) for s in pair_seeds]))
            near = list(pool.map(_pair, [(s, 1.0 + args.near) for s in pair_seeds]))
            print(f"\nlogs disagree, {args.pairs} pairs each, {time.perf_counter() - t0:.0f} s: "
                  f"false alarms on one plant {np.mean(same):.3f} (stated at most 0.01), "
                  f"detections at c_tb +10 % {np.mean(apart):.3f}, at c_tb {args.near:+.1e} "
                  f"{np.mean(near):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
