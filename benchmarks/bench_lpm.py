"""Benchmark: the local polynomial (frf.lpm) and rational (frf.lrm) estimates against Welch H1.

A 120 s, 1 kHz log sweep 0.1–20 Hz into three outputs (a second-order resonance
and two filtered copies, with noise), stopped at 93 % as a rig stops it. Both
estimators give the FRF of the three outputs with their random error: Welch H1
as ``sysid.estimation.estimate_frf(..., estimator="H1")`` runs it (Hann, a third
of the record per segment, half overlap: ``frf.estimate``), the local polynomial
method as ``sysid frf`` runs it by default (``frf.local_polynomial`` over the
sweep's band, degree 2, 25 lines, the noise from a degree-4 regression), and the local
rational method as ``--estimator lrm`` runs it (``frf.local_rational``, orders (2, 2, 2)
over the same 25 lines, one denominator for the three outputs; "lrm_per_output": one
denominator per output).

Timing: median of ``--repeat`` interleaved runs, wall clock, one process.

    python benchmarks/bench_lpm.py [--repeat 7] [--seconds 120]

Target (issue 27): the local polynomial estimate costs at most 2x Welch H1; the local
rational estimate's cost is stated beside it (no target).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.signal

import frf

FS = 1000.0


def log_sweep(seconds: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The input and three outputs of the benchmark log."""
    t = np.arange(0.0, 0.93 * seconds, 1 / FS)
    k = np.log(20.0 / 0.1) / seconds
    u = np.sin(2 * np.pi * 0.1 * (np.exp(k * t) - 1) / k)
    w0, zeta = 2 * np.pi * 11.4, 0.084
    b, a, _ = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * zeta * w0, w0**2]), 1 / FS,
                                         method="zoh")
    y0 = scipy.signal.lfilter(np.ravel(b), np.ravel(a), u)
    lp_b, lp_a = scipy.signal.butter(1, 5.0, fs=FS)
    Y = np.column_stack([y0, scipy.signal.lfilter(lp_b, lp_a, y0), 2.0 * u])
    return u, Y + 1e-3 * rng.standard_normal(Y.shape)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--seconds", type=float, default=120.0)
    args = p.parse_args()
    u, Y = log_sweep(args.seconds, np.random.default_rng(0))
    nperseg = u.size // 3
    band = (0.1, 20.0)
    runs: dict[str, list[float]] = {"welch_h1": [], "lpm": [], "lpm_no_noise_order": [],
                                    "lrm": [], "lrm_per_output": []}
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        frf.estimate(u, Y, FS, nperseg=nperseg, estimator="H1")
        t1 = time.perf_counter()
        frf.local_polynomial(u, Y, FS, band=band)
        t2 = time.perf_counter()
        frf.local_polynomial(u, Y, FS, band=band, noise_order=None)
        t3 = time.perf_counter()
        frf.local_rational(u, Y, FS, band=band)
        t4 = time.perf_counter()
        frf.local_rational(u, Y, FS, band=band, denominator="output")
        t5 = time.perf_counter()
        runs["welch_h1"].append(t1 - t0)
        runs["lpm"].append(t2 - t1)
        runs["lpm_no_noise_order"].append(t3 - t2)
        runs["lrm"].append(t4 - t3)
        runs["lrm_per_output"].append(t5 - t4)
    med = {k: statistics.median(v) for k, v in runs.items()}
    print(f"log: {u.size} samples, 3 outputs, band {band} Hz; median of {args.repeat} runs")
    for name, value in med.items():
        ratio = value / med["welch_h1"]
        print(f"  {name:20s} {1e3 * value:8.1f} ms   ratio to Welch H1 {ratio:.2f}")
    print("target: lpm / welch_h1 <= 2; lrm: stated, no target")


if __name__ == "__main__":
    main()
