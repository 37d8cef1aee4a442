"""Who runs the fits of a batch: this process, local worker processes, or a Dask cluster.

Each executor takes the tasks (``Task``: the log's position, the path shipped to the
worker, the path as given) and yields one row per task as the rows arrive, in whatever
order they finish. A task ships a file path, never data: a cluster's workers must see the
same file system (the path is made absolute first). At most ``window`` tasks are in
flight, so a batch of very many logs holds only that many futures.

Dask (:mod:`distributed`) is the engine for clusters; a worker lost mid-task is replaced
and its task run again by the scheduler (up to its ``allowed-failures``); a task that
fails that often becomes an error row (``KilledWorker``). For identical numbers in every
executor run one thread per worker process (``dask worker --nthreads 1``,
``LocalCluster(threads_per_worker=1)``): the fits set the BLAS to one thread.

Dask's nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which fixes glibc's
mmap threshold at 128 KiB and returns memory to the system after nearly every numpy
temporary of a fit: measured on 2 cores, a fit took 0.81 s in such a worker against 0.43 s
in this process, and 0.54 s once the worker's thresholds were raised (``mallopt``, see
:func:`heap_friendly_malloc`). The Dask tasks raise them once per worker process.

Local workers end with the batch, however it ends: each watches a pipe whose other end
only the batch process holds (:func:`watch_parent`) and exits when it reads end-of-file,
which the kernel delivers when the batch dies (SIGKILL included); the forkserver ends
once its workers have. They ignore SIGINT (a Ctrl-C reaches the whole process group: the
batch stops them, without a traceback from each). When the batch stops early (an
exception, Ctrl-C, SIGTERM) the running fits are abandoned and the workers terminated.
Dask workers belong to their cluster and stay; a lost scheduler raises
:class:`~sysid.errors.SchedulerLostError` instead of making error rows of the rest.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from sysid.errors import SchedulerLostError, WorkerDiedError
from sysid.fleet.row import FitOptions, error_row, fit_one

__all__ = ["Task", "fit_on_worker", "heap_friendly_malloc", "map_parts", "run_dask",
           "run_processes", "run_serial", "watch_parent"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Task:
    """One log of a batch: ``order`` (input position), ``path`` (shipped), ``file`` (as given)."""

    order: int
    path: str
    file: str


#: glibc ``mallopt`` parameters (``<malloc.h>``) and the values a batch worker uses: keep
#: freed memory up to 128 MiB and serve allocations below 32 MiB from the heap.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
WORKER_TRIM_THRESHOLD, WORKER_MMAP_THRESHOLD = 128 * 2**20, 32 * 2**20
_malloc_tuned = False


def heap_friendly_malloc() -> bool:
    """Raise glibc's trim and mmap thresholds in this process (once; Linux/glibc only).

    Written by hand because no library exposes ``mallopt``; a worker keeps at most
    ``WORKER_TRIM_THRESHOLD`` of freed memory more than it would, bounded per process.
    Returns whether the thresholds are (now) set.
    """
    global _malloc_tuned
    if _malloc_tuned or not sys.platform.startswith("linux"):
        return _malloc_tuned
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        _malloc_tuned = bool(libc.mallopt(M_TRIM_THRESHOLD, WORKER_TRIM_THRESHOLD)
                             and libc.mallopt(M_MMAP_THRESHOLD, WORKER_MMAP_THRESHOLD))
    except (OSError, AttributeError):  # not glibc (musl, ...): leave the allocator alone
        _malloc_tuned = False
    return _malloc_tuned


def fit_on_worker(path: str, options: FitOptions, *, order: int, file: str) -> dict[str, Any]:
    """:func:`fit_one` as a Dask task: the worker's allocator made heap-friendly first."""
    heap_friendly_malloc()
    return fit_one(path, options, order=order, file=file)


def run_serial(tasks: Sequence[Task], options: FitOptions) -> Iterator[dict[str, Any]]:
    """Fit the logs one after the other in this process."""
    for t in tasks:
        yield fit_one(t.path, options, order=t.order, file=t.file)


def _context() -> multiprocessing.context.BaseContext:
    # forkserver: no fork of a threaded parent (the CLI's progress thread, pyarrow's pools)
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _exit_at_eof(conn: Any) -> None:
    try:
        while True:
            conn.recv_bytes()
    except (EOFError, OSError):
        os._exit(0)


def watch_parent(conn: Any) -> None:
    """The initializer of a local worker: exit (``os._exit``) once ``conn``, the read end
    of a pipe whose write end only the batch holds, reads end-of-file (the batch ended,
    however: a watchdog thread); ignore SIGINT (the batch handles Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_at_eof, args=(conn,), name="sysid-parent-watch",
                     daemon=True).start()


class _Lifeline:
    """The pipe of :func:`watch_parent`: its read end goes to each worker, its write end
    stays here (closed with :meth:`close`, or by the kernel when this process dies)."""

    def __init__(self, ctx: Any) -> None:
        self.reader, self.writer = ctx.Pipe(duplex=False)

    def close(self) -> None:
        self.writer.close()
        self.reader.close()


def _worker_pool(workers: int, ctx: Any) -> tuple[ProcessPoolExecutor, _Lifeline]:
    """A process pool whose workers end with this process (:func:`watch_parent`)."""
    lifeline = _Lifeline(ctx)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=watch_parent,
                               initargs=(lifeline.reader,))
    return pool, lifeline


def _stop_pool(pool: ProcessPoolExecutor, pending: Iterable[Any], finished: bool) -> None:
    """Shut ``pool`` down: wait for its workers after a complete run; otherwise cancel
    what is queued and terminate the workers (their fits are abandoned)."""
    for fut in pending:
        fut.cancel()
    if finished:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=5)


class _PoolBroken(Exception):
    """A worker of the pool died (BrokenProcessPool): ``tasks`` were in flight."""

    def __init__(self, tasks: list[Task]) -> None:
        super().__init__(f"{len(tasks)} tasks in flight")
        self.tasks = tasks


def _pool_rows(it: Iterator[Task], options: FitOptions, workers: int, window: int
               ) -> Iterator[dict[str, Any]]:
    """The rows of one process pool over ``it``; raises :class:`_PoolBroken` with the
    tasks in flight when a worker dies (the rest of ``it`` is left for the caller)."""
    pool, lifeline = _worker_pool(workers, _context())
    pending: dict[Any, Task] = {}
    finished = False

    def submit(t: Task) -> None:
        pending[pool.submit(fit_one, t.path, options, order=t.order, file=t.file)] = t

    try:
        for t in itertools.islice(it, window):
            submit(t)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                for f in [f for f in done if f.exception() is None]:
                    yield f.result()
                    pending.pop(f)
                raise _PoolBroken(list(pending.values()))
            for fut in done:
                t = pending.pop(fut)
                exc = fut.exception()
                yield (error_row(t.order, t.file, exc) if exc is not None else fut.result())
                for nxt in itertools.islice(it, 1):
                    try:
                        submit(nxt)
                    except BrokenProcessPool:
                        raise _PoolBroken([*pending.values(), nxt]) from None
        finished = True
    finally:
        _stop_pool(pool, pending, finished)
        lifeline.close()


def run_processes(tasks: Sequence[Task], options: FitOptions, workers: int, *,
                  window: int | None = None) -> Iterator[dict[str, Any]]:
    """Fit the logs in ``workers`` local processes (a ProcessPoolExecutor).

    The workers end with this process however it ends (:func:`watch_parent`); when the
    iteration stops early they are terminated. A worker that dies (killed, out of
    memory, a crash) breaks the pool: the logs that were in flight are fitted again in a
    new pool; those in flight at two deaths are then fitted each alone, and one that
    kills its worker alone too is an error row (:class:`~sysid.errors.WorkerDiedError`).
    """
    workers = max(1, int(workers))
    window = max(workers, int(window) if window else 4 * workers)
    it: Iterator[Task] = iter(tasks)
    strikes: dict[int, int] = {}
    while True:
        try:
            yield from _pool_rows(it, options, workers, window)
            return
        except _PoolBroken as broken:
            for t in broken.tasks:
                strikes[t.order] = strikes.get(t.order, 0) + 1
            again = [t for t in broken.tasks if strikes[t.order] == 1]
            alone = [t for t in broken.tasks if strikes[t.order] > 1]
            log.warning("a worker process died with %d logs in flight: %d fitted again, "
                        "%d of them (in flight at an earlier death too) each alone",
                        len(broken.tasks), len(again), len(alone))
            for t in alone:  # the log that kills its worker is found, the others fitted
                try:
                    yield from _pool_rows(iter([t]), options, 1, 1)
                except _PoolBroken:
                    yield error_row(t.order, t.file, WorkerDiedError(
                        f"{t.file}: the worker process fitting this log died (killed: out "
                        "of memory, a signal, or a crash), also when it ran alone"))
            it = itertools.chain(again, it)


def run_dask(tasks: Sequence[Task], options: FitOptions, client: Any, *,
             window: int | None = None, key_prefix: str | None = None
             ) -> Iterator[dict[str, Any]]:
    """Fit the logs on the Dask cluster of ``client`` (a :class:`distributed.Client`).

    One task per log (``fit_one(path, options)``); the rows stream back through
    :func:`distributed.as_completed`. ``window`` (default 1000, at least 4 per worker
    thread) bounds the tasks in flight.
    """
    from distributed import as_completed

    if window is None:
        threads = sum(client.nthreads().values()) or 1
        window = max(1000, 4 * threads)
    prefix = key_prefix or f"sysid-fit-{os.urandom(4).hex()}"
    it = iter(tasks)
    by_key: dict[str, Task] = {}

    def submit(t: Task) -> Any:
        fut = client.submit(fit_on_worker, t.path, options, order=t.order, file=t.file,
                            key=f"{prefix}-{t.order}", pure=False)
        by_key[fut.key] = t
        return fut

    first = [submit(t) for t in itertools.islice(it, window)]
    ac = as_completed(first)
    try:
        for fut in ac:
            t = by_key.pop(fut.key)
            try:
                row = fut.result()
            except CancelledError as exc:  # we cancel nothing while iterating: the client did
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise SchedulerLostError(reason.rstrip(".")) from None
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost task: an error row
                row = error_row(t.order, t.file, exc)
            finally:
                fut.release()
            yield row
            for nxt in itertools.islice(it, 1):
                ac.add(submit(nxt))
    finally:
        remaining = list(getattr(ac, "futures", ()))
        if remaining:
            client.cancel(remaining)


def _call_on_worker(func: Any, args: tuple) -> Any:
    heap_friendly_malloc()
    return func(*args)


def map_parts(func: Any, args: Sequence[tuple], *, workers: int = 1, client: Any = None,
              progress: Any = None) -> list[Any]:
    """``[func(*a) for a in args]`` on the executors of a batch, results in input order.

    For work split into parts that are independent (the sampled plants of
    :mod:`sysid.robustness`): in this process (``workers`` ≤ 1, no client), in
    ``workers`` local processes, or on the Dask cluster of ``client``. ``func`` and the
    arguments must pickle. ``progress(done, total)`` is called as parts finish.
    """
    total = len(args)
    results: list[Any] = [None] * total
    done = 0
    if client is not None:
        from distributed import as_completed

        futs = {client.submit(_call_on_worker, func, a, pure=False): k
                for k, a in enumerate(args)}
        for fut in as_completed(list(futs)):
            results[futs[fut]] = fut.result()
            done += 1
            if progress is not None:
                progress(done, total)
        return results
    if int(workers) <= 1 or total <= 1:
        for k, a in enumerate(args):
            results[k] = func(*a)
            if progress is not None:
                progress(k + 1, total)
        return results
    pool, lifeline = _worker_pool(min(int(workers), total), _context())
    futs = {pool.submit(func, *a): k for k, a in enumerate(args)}
    complete = False
    try:
        pending = set(futs)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                results[futs[fut]] = fut.result()
                done += 1
                if progress is not None:
                    progress(done, total)
        complete = True
    finally:
        _stop_pool(pool, {f: None for f in futs if not f.done()}, complete)
        lifeline.close()
    return results
