"""Benchmark: every controller on 500 sampled plants × 4 arm inertias (sysid.robustness).

Baseline: a per-sample python-control loop — for each plant and J_arm, the plant as a
``control.StateSpace``, ``control.feedback`` with the controller's state-space form and
``poles()`` of the loop (stability only). Ours: :func:`sysid.robustness.evaluate_samples`,
which gives stability *and* the cut-off, peak and both margins of every loop, serial and
in 2 local processes; and, for like against like, its stability part alone
(:func:`sysid.system.loops.closed_loop_poles` on every loop) against the baseline, and the
whole table against python-control doing the same work per loop (``feedback``,
``poles``, ``stability_margins`` of the loop broken at the motor torque and ``bandwidth``
of the tracking response) on the first ``--full-baseline`` samples, scaled per loop.
Same plants (``PlantDistribution.sample``, seed 0, the FFb preset with 5 % relative
spread), same three proper controllers (classical PID and static torque
feedback with their derivatives filtered, torque PI); the stability flags of the two must
agree loop by loop. Printed: wall time of each, time per loop, ratio baseline / ours
(target: ours under 10 s on 2 cores).

    python benchmarks/bench_robustness.py                # 500 samples
    python benchmarks/bench_robustness.py --samples 100  # quick
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def controllers():
    from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
    from sysid.system.presets import FFB_GAINS

    filt = {"omega_filter_hz": 15.0, "reference_derivatives": "filtered"}
    return {"classical": ClassicalPosition.from_gains(FFB_GAINS, **filt),
            "static_torque_feedback": StaticTorqueFeedback.from_gains(FFB_GAINS, **filt),
            "torque_pi": TorquePI.from_gains(FFB_GAINS)}


def baseline(values: np.ndarray, ctrls: dict, J_arm: tuple[float, ...]) -> dict:
    """python-control: feedback + poles per plant, J_arm and controller.

    The torque PI never reads θp: with a free wheel the common rotation of wheel and
    pinion is then a pole at s = 0 (sysid.system.loops removes it structurally); here the
    eigenvalue nearest 0 is dropped for such a controller, as the stability of the rest
    is what decides.
    """
    import control

    from sysid.robustness.distribution import NAMES
    from sysid.system.loops import uses_theta_p
    from sysid.system.model import SteeringModel
    from sysid.system.parameters import SteeringParameters

    Ks = {name: c.state_space()[0, 1:] for name, c in ctrls.items()}   # u from θp, ωp, M_tb
    rigid = {name: not uses_theta_p(c.realization()) for name, c in ctrls.items()}
    stable = {name: [] for name in ctrls}
    for row in values:
        params = SteeringParameters(**dict(zip(NAMES, row.tolist(), strict=True)))
        for j in J_arm:
            plant = control.ss(*SteeringModel(params, J_arm=j).matrices())[1:, 2]
            for name, K in Ks.items():
                lam = control.feedback(plant, K, sign=1).poles()
                if rigid[name]:
                    lam = np.delete(lam, np.argmin(np.abs(lam)))
                stable[name].append(bool(np.max(lam.real) < 0))
    return stable


def full_baseline(values: np.ndarray, ctrls: dict, J_arm: tuple[float, ...]) -> float:
    """python-control doing what evaluate_samples does, per loop; returns the wall time."""
    import control

    from sysid.robustness.distribution import NAMES
    from sysid.system.model import SteeringModel
    from sysid.system.parameters import SteeringParameters

    t = time.perf_counter()
    Ks = {name: c.state_space() for name, c in ctrls.items()}
    for row in values:
        params = SteeringParameters(**dict(zip(NAMES, row.tolist(), strict=True)))
        for j in J_arm:
            plant = control.ss(*SteeringModel(params, J_arm=j).matrices())[1:, 2]
            for name, K in Ks.items():
                closed = control.feedback(plant, K[0, 1:], sign=1)
                closed.poles()
                control.stability_margins(-K[0, 1:] * plant)
                track = 2 if ctrls[name].reference == "M_tb_ref" else 0
                control.bandwidth(closed[track, 0] * K[0, 0])
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=500)
    ap.add_argument("--full-baseline", type=int, default=50, metavar="N",
                    help="samples of the full python-control baseline (default: %(default)s)")
    args = ap.parse_args()

    from sysid.robustness import PlantDistribution, evaluate_samples
    from sysid.system.presets import FFB

    J_arm = (0.0, 0.03, 0.057, 0.1)
    names = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
    dist = PlantDistribution(FFB, names, np.diag([0.05 ** 2] * len(names)))
    samples = dist.sample(args.samples, seed=0)
    ctrls = controllers()
    loops = args.samples * len(J_arm) * len(ctrls)
    print(f"{args.samples} samples x {len(ctrls)} controllers x {len(J_arm)} J_arm = {loops} "
          "loops")

    t = time.perf_counter()
    ref = baseline(samples.values, ctrls, J_arm)
    t_base = time.perf_counter() - t
    results = {}
    for workers in (1, 2):
        t = time.perf_counter()
        df = evaluate_samples(samples, ctrls, J_arm, workers=workers)
        results[workers] = (time.perf_counter() - t, df)
    from sysid.robustness.distribution import NAMES
    from sysid.system.loops import closed_loop_poles

    V = np.repeat(samples.values, len(J_arm), axis=0)
    JJ = np.tile(np.array(J_arm), args.samples)
    cols = {n: V[:, k] for k, n in enumerate(NAMES)}
    t = time.perf_counter()
    for c in ctrls.values():
        closed_loop_poles(cols, c, J_arm=JJ)
    t_poles = time.perf_counter() - t
    n_full = min(args.full_baseline, args.samples)
    t_full = full_baseline(samples.values[:n_full], ctrls, J_arm) * args.samples / n_full
    df = results[1][1]
    assert df.equals(results[2][1]), "2 processes differ from serial"
    mismatch = sum(int(np.sum(df[df.controller == name]["stable"].to_numpy()
                              != np.array(ref[name]))) for name in ctrls)
    print(f"stability flags differing from python-control: {mismatch} of {loops}")
    print(f"baseline python-control feedback+poles : {t_base:7.2f} s  "
          f"({1e3 * t_base / loops:.3f} ms/loop, stability only)")
    print(f"ours, stability only (batched poles)   : {t_poles:7.2f} s  "
          f"({1e3 * t_poles / loops:.3f} ms/loop)  ratio baseline/ours {t_base / t_poles:5.1f}x")
    print(f"python-control, the same metrics       : {t_full:7.2f} s  "
          f"({1e3 * t_full / loops:.3f} ms/loop; measured on {n_full} samples, scaled)")
    for workers, (t_ours, _) in results.items():
        print(f"ours, {workers} process{'es' if workers > 1 else '  '}                 : "
              f"{t_ours:7.2f} s  ({1e3 * t_ours / loops:.3f} ms/loop, + cut-off, peak, margins)"
              f"  ratio baseline/ours {t_base / t_ours:5.1f}x, same-metrics python-control/ours "
              f"{t_full / t_ours:5.1f}x   target < 10 s: {'met' if t_ours < 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
