"""Benchmark: frf.estimate (H1 + coherence) against the direct scipy.signal computation.

2,000,000 samples, one input and 3 outputs, Hann window, nperseg 4096, 50 % overlap.
The scipy baseline is what a user would write without this package:
``welch(u)``, then per output ``csd(u, y_i)`` and ``welch(y_i)`` (H1 = Pxy / Pxx,
coherence = |Pxy|² / (Pxx Pyy)), every call recomputing its segment FFTs.

Timing: best of ``--repeat`` runs each, interleaved. Memory: ``tracemalloc`` peak
during one call (numpy reports its allocations to tracemalloc), relative to the
bytes of the input arrays (u and y).

    python benchmarks/bench_frf.py [--n 2000000] [--nperseg 4096] [--repeat 3]

Targets (issue 3): time ratio frf / scipy <= 1.2, peak memory <= 2x the inputs.
"""

from __future__ import annotations

import argparse
import gc
import time
import tracemalloc

import numpy as np
import scipy.signal

import frf


def scipy_direct(u: np.ndarray, y: np.ndarray, fs: float, nperseg: int):
    """H1 and coherence with scipy.signal only."""
    _, puu = scipy.signal.welch(u, fs, nperseg=nperseg)
    h1, coh = [], []
    for i in range(y.shape[1]):
        _, puy = scipy.signal.csd(u, y[:, i], fs, nperseg=nperseg)
        _, pyy = scipy.signal.welch(y[:, i], fs, nperseg=nperseg)
        h1.append(puy / puu)
        coh.append(np.abs(puy) ** 2 / (puu * pyy))
    return np.array(h1), np.array(coh)


def ours(u: np.ndarray, y: np.ndarray, fs: float, nperseg: int):
    h = frf.estimate(u, y, fs, nperseg=nperseg)
    return h.response[:, 0, :], h.coherence[:, 0, :]


def peak_bytes(fn, *args) -> int:
    gc.collect()
    tracemalloc.start()
    tracemalloc.reset_peak()
    fn(*args)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2_000_000)
    ap.add_argument("--k", type=int, default=3)
    ap.add_argument("--nperseg", type=int, default=4096)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    fs = 1000.0
    rng = np.random.default_rng(0)
    u = rng.standard_normal(args.n)
    b, a = scipy.signal.butter(2, [0.02, 0.2], btype="band")
    y = np.empty((args.n, args.k))
    for i in range(args.k):
        y[:, i] = scipy.signal.lfilter(b, a, u) * (i + 1) + 0.1 * rng.standard_normal(args.n)
    input_bytes = u.nbytes + y.nbytes

    h_ref, c_ref = scipy_direct(u, y, fs, args.nperseg)
    h_us, c_us = ours(u, y, fs, args.nperseg)
    err_h = float(np.max(np.abs(h_us - h_ref) / np.abs(h_ref)))
    err_c = float(np.max(np.abs(c_us - c_ref) / np.abs(c_ref)))

    t_scipy, t_ours = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        scipy_direct(u, y, fs, args.nperseg)
        t_scipy.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ours(u, y, fs, args.nperseg)
        t_ours.append(time.perf_counter() - t0)
    ts, to = min(t_scipy), min(t_ours)

    m_scipy = peak_bytes(scipy_direct, u, y, fs, args.nperseg)
    m_ours = peak_bytes(ours, u, y, fs, args.nperseg)

    print(f"signals: n = {args.n}, outputs = {args.k}, nperseg = {args.nperseg}, "
          f"input arrays = {input_bytes / 2**20:.1f} MiB")
    print(f"agreement with scipy: max rel diff H1 {err_h:.2e}, coherence {err_c:.2e}")
    print(f"time   scipy direct {ts:8.3f} s   frf.estimate {to:8.3f} s   "
          f"ratio frf/scipy {to / ts:.2f} (target <= 1.2)")
    print(f"memory scipy direct {m_scipy / 2**20:8.1f} MiB frf.estimate {m_ours / 2**20:8.1f} MiB "
          f"peak/input frf {m_ours / input_bytes:.2f} (target <= 2), "
          f"scipy {m_scipy / input_bytes:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
