"""Benchmark: H∞ synthesis of the regularized EPAS plant (eq. 16) without region.

Side by side: our ``hinfsyn(method="lmi")`` (cvxpy + Clarabel), our ``method="riccati"``
(SLICOT bisection) and dkpy ``HinfSynLmi`` (cvxpy + Clarabel). For each: wall time
(best of ``--repeat``; the LMI also with the frequency scaling ω0 = 300 rad/s), γ
achieved recomputed by SLICOT ab13dd on the plant *without*
regularization, or the failure. Prints ratios against dkpy.

Run: python benchmarks/bench_hinf.py [--repeat 3] [--system epas]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore")


def _achieved(P0, K, nmeas=3, ncon=1):
    from sysid.controllers.hinf import closed_loop_check

    g, margin, _ = closed_loop_check(P0, K, nmeas, ncon)
    return g if margin < 0 else float("inf")


def main() -> int:
    from sysid.controllers.augmentation import Regularization, generalized_plant
    from sysid.controllers.hinf import hinfsyn
    from sysid.controllers.weights import paper_weights
    from sysid.system.presets import parameters_for

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--system", default="epas", choices=("epas", "ffb"))
    args = ap.parse_args()
    params, weights = parameters_for(args.system), paper_weights(args.system)
    P = generalized_plant(params, weights, regularization=Regularization())
    P0 = generalized_plant(params, weights)
    rows = []

    def bench(name, fn):
        best, out, err = np.inf, None, None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            try:
                out = fn()
                err = None
            except Exception as exc:  # noqa: BLE001 - a benchmark reports every failure
                err = f"{type(exc).__name__}: {str(exc).splitlines()[0][:90]}"
            best = min(best, time.perf_counter() - t0)
        rows.append((name, best, out, err))

    bench("sysid lmi", lambda: hinfsyn(P, 3, 1, method="lmi", check_plant=P0).gamma_achieved)
    bench("sysid lmi w0=300", lambda: hinfsyn(P, 3, 1, method="lmi", check_plant=P0,
                                              freq_scale=300.0).gamma_achieved)
    bench("sysid riccati", lambda: hinfsyn(P, 3, 1, method="riccati",
                                           check_plant=P0).gamma_achieved)

    def dk():
        import dkpy

        K, _, gamma, info = dkpy.HinfSynLmi().synthesize(P, 3, 1)
        if K is None:
            raise RuntimeError(f"dkpy returned no controller ({info.get('status')})")
        return _achieved(P0, K)

    bench("dkpy HinfSynLmi", dk)
    ref = next((r for r in rows if r[0] == "dkpy HinfSynLmi"), None)
    print(f"{args.system}: regularized eq. 16, no region, gamma* (Riccati) for reference")
    print(f"{'engine':<18} {'time [s]':>9} {'gamma achieved':>15}  {'vs dkpy':>8}  note")
    for name, t, g, err in rows:
        ratio = ref[1] / t if ref and ref[3] is None else float("nan")
        gs = f"{g:.4f}" if g is not None and err is None else "-"
        print(f"{name:<18} {t:9.3f} {gs:>15}  {ratio:8.2f}x  {err or ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
