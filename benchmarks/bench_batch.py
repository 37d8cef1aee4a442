"""Benchmark: a fleet batch (sysid.batch) serial vs 2 local processes vs a 2-worker Dask cluster.

Baseline: the serial batch (``workers=1``, every fit in this process), run before and
after the others and averaged (the machine's speed drifts). Ours: the same
batch in two local worker processes (``workers=2``, a ProcessPoolExecutor) and on a
``distributed.LocalCluster`` of two single-threaded worker processes (``client=``).
Same logs (a simulated fleet, ``sysid.simulation.fleet.write_fleet``: ``--n`` units of
``--duration`` s, generated once into ``--dir`` or a temporary directory), same options;
the three tables must agree row by row. Printed: wall time, speed-up over serial (the
target is >= 1.7x on 2 cores), throughput in logs per minute per core, the scheduler
overhead per task (a batch of no-op tasks through the same executor), and the peak RSS
of a worker process (sampled every 0.1 s with psutil; the serial figure is this process's
getrusage high-water mark, log generation included when the logs are made here).

    python benchmarks/bench_batch.py               # 200 logs of 60 s (long: generation ~4 min)
    python benchmarks/bench_batch.py --n 20        # a quick run
    python benchmarks/bench_batch.py --dir /tmp/fleet200   # keep / reuse the logs
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

SAME_COLUMNS_EXCLUDED = ("duration_s",)


def _noop(i: int) -> int:
    return i


def _peak_rss_mb() -> float:
    """Peak resident set of this process, MB (Linux ru_maxrss is in KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / 1024.0 if sys.platform != "darwin" else kib / 2**20


class _ChildRSS:
    """Peak RSS of any descendant process (the forkserver's workers are not our children
    for getrusage), sampled every 0.1 s with psutil (installed with distributed)."""

    def __init__(self) -> None:
        self.peak: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        import psutil

        me = psutil.Process()
        while not self._stop.wait(0.1):
            for child in me.children(recursive=True):
                try:
                    rss = child.memory_info().rss / 2**20
                except psutil.Error:
                    continue
                self.peak[child.pid] = max(self.peak.get(child.pid, 0.0), rss)

    def __enter__(self) -> _ChildRSS:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def largest(self) -> float:
        return max(self.peak.values(), default=float("nan"))


def _warm() -> None:
    """Import the fitting stack (what a worker does before its first fit)."""
    import sysid.estimation  # noqa: F401
    import sysid.identification.pipeline  # noqa: F401
    import sysid.io  # noqa: F401


def _fleet(directory: Path, n: int, duration: float) -> list[str]:
    from sysid.simulation.fleet import write_fleet

    names = sorted(directory.glob("unit_*.mcap"))
    if len(names) != n:
        t0 = time.perf_counter()
        truth = write_fleet(directory, n, 0.05, seed=0, duration_s=duration, f_start=0.1)
        print(f"generated {n} logs of {duration:g} s in {time.perf_counter() - t0:.1f} s "
              f"into {directory}")
        names = [directory / f for f in truth["file"]]
    else:
        print(f"reusing {n} logs in {directory}")
    return [str(p) for p in names]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="logs (default 200)")
    ap.add_argument("--duration", type=float, default=60.0, help="log length, s (default 60)")
    ap.add_argument("--dir", help="directory of the logs (default: a temporary one)")
    args = ap.parse_args(argv)

    from distributed import Client, LocalCluster

    import sysid.fleet

    tmp = None
    if args.dir:
        directory = Path(args.dir)
        directory.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="sysid-bench-batch-")
        directory = Path(tmp.name)
    paths = _fleet(directory, args.n, args.duration)
    limits = directory / "limits.toml"
    out = Path(tempfile.mkdtemp(prefix="sysid-bench-out-"))
    cores = os.cpu_count() or 1
    load_start = os.getloadavg()[0]
    print(f"{cores} CPU(s); load average {load_start:.1f} at the start")
    results = {}

    t0 = time.perf_counter()
    serial = sysid.batch(paths, out / "serial.parquet", workers=1, limits=limits,
                         progress=False)
    serial_walls = [time.perf_counter() - t0]
    serial_rss = _peak_rss_mb()  # before the cluster's client adds to this process

    with _ChildRSS() as rss_local:  # the pool's start and imports are inside the time
        t0 = time.perf_counter()
        local = sysid.batch(paths, out / "local.parquet", workers=2, limits=limits,
                            progress=False)
        results["2 local processes"] = (time.perf_counter() - t0, 2, 0.0)
    results["2 local processes"] = (*results["2 local processes"][:2], rss_local.largest())

    with ProcessPoolExecutor(2) as pool:  # per-task overhead of the pool: no-op tasks
        list(pool.map(_noop, range(20)))
        t0 = time.perf_counter()
        list(pool.map(_noop, range(2000)))
        pool_overhead = (time.perf_counter() - t0) / 2000

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        t0 = time.perf_counter()
        client.run(_warm)  # started and warm, as a standing cluster is
        print(f"cluster workers warmed (imports) in {time.perf_counter() - t0:.1f} s, "
              "outside the timed batch")
        # a spawned worker's getrusage(ru_maxrss) keeps its parent's high-water mark across
        # exec (Linux), so the workers' resident set is sampled instead
        pids = set(client.run(os.getpid).values())
        with _ChildRSS() as rss_dask:
            t0 = time.perf_counter()
            cluster_table = sysid.batch(paths, out / "dask.parquet", client=client,
                                        limits=limits, progress=False)
            wall = time.perf_counter() - t0
        worker_rss = max((v for pid, v in rss_dask.peak.items() if pid in pids),
                         default=float("nan"))
        results["2-worker LocalCluster"] = (wall, 2, worker_rss)
        client.gather(client.map(_noop, range(20), pure=False))
        t0 = time.perf_counter()
        client.gather(client.map(_noop, range(1000), pure=False))
        dask_bulk = (time.perf_counter() - t0) / 1000
        t0 = time.perf_counter()
        for i in range(100):  # one at a time, as latency
            client.submit(_noop, i, pure=False).result()
        dask_latency = (time.perf_counter() - t0) / 100

    # the serial baseline again, after the parallel runs (A-B-A): on this shared machine the
    # same serial batch has run 0.90 s per fit in its first minute and 0.57 s in its last,
    # so one serial run before the others would flatter (or hurt) the speed-ups
    t0 = time.perf_counter()
    sysid.batch(paths, out / "serial2.parquet", workers=1, limits=limits, progress=False)
    serial_walls.append(time.perf_counter() - t0)
    results = {"serial": (sum(serial_walls) / 2, 1, serial_rss), **results}

    cols = [c for c in serial.columns if c not in SAME_COLUMNS_EXCLUDED]
    same_local = serial[cols].equals(local[cols])
    same_dask = serial[cols].equals(cluster_table[cols])
    n_ok = int((serial["ok"] == True).sum())  # noqa: E712
    print(f"\n{args.n} logs of {args.duration:g} s ({n_ok} fitted ok, "
          f"{int(serial['ok'].isna().sum())} error rows, "
          f"{int((serial['pass'] == False).sum())} failing the limits); "  # noqa: E712
          f"mean fit {serial['duration_s'].mean():.2f} s")
    print(f"serial wall times before / after the parallel runs: {serial_walls[0]:.1f} / "
          f"{serial_walls[1]:.1f} s (the baseline is their mean)")
    print(f"{'executor':<24} {'wall s':>8} {'speed-up':>9} {'logs/min/core':>14} "
          f"{'peak RSS/worker MB':>19}")
    base = results["serial"][0]
    for name, (wall, n_cores, rss) in results.items():
        print(f"{name:<24} {wall:>8.1f} {base / wall:>8.2f}x {60 * args.n / wall / n_cores:>14.1f} "
              f"{rss:>19.0f}")
    print(f"\nscheduler overhead per task: process pool {1e3 * pool_overhead:.2f} ms, Dask "
          f"{1e3 * dask_bulk:.2f} ms (1000 no-op tasks in bulk), {1e3 * dask_latency:.1f} ms "
          "(one at a time, round trip)")
    print(f"tables identical to serial (all columns but duration_s): local {same_local}, "
          f"dask {same_dask}")
    for name in ("2 local processes", "2-worker LocalCluster"):
        s = base / results[name][0]
        verdict = "met" if s >= 1.7 else "NOT met"
        print(f"speed-up target >= 1.7x on 2 cores, {name}: {s:.2f}x, {verdict}")
    if load_start > 1.0:
        # the load average at the end counts this benchmark's own workers; at the start it
        # is other work, which takes cores from the parallel runs more than from the serial
        print(f"note: load average {load_start:.1f} at the start: other work was running and "
              "the speed-ups may be understated")
    if tmp is not None:
        tmp.cleanup()
    return 0 if (same_local and same_dask) else 1


if __name__ == "__main__":
    sys.exit(main())
