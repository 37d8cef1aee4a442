"""Independent steps of one verb on the machine's cores: forked workers, stderr kept in order.

``sysid fit`` loads and estimates its logs, then fits its systems, each independently of
the others; :func:`worker_pool` runs such steps in a :mod:`multiprocessing` pool of
forked workers (the parent's imports are inherited, so a worker starts in milliseconds)
and :func:`run_steps` hands back their results in the order the steps were given, as a
serial run returns them. What a step writes on stderr (warnings, log records) is
collected in its worker and written by the parent, step by step in that order, so the
output reads as a serial run's; a step's error is raised in the parent as it was raised.
:class:`StepQueue` hands steps to pools as they become ready (a system's fit once its
logs are loaded) and returns each as it ends, for a caller that reports them in its own
order; :func:`preload_workers` starts a fork server that imports a later pool's modules
while this process works, and ``worker_pool(preloaded=True)`` forks that pool from it.

Why a pool here and not Dask (which ``sysid batch`` uses): these are a handful of steps
of one command, each a fraction of a second to a few seconds, that share nothing but
their inputs; forked workers cost nothing to start and no scheduler, and the pool ends
with the command. Each step runs exactly the code of the serial run, on the same inputs,
with BLAS on one thread per worker: the results equal a serial run's on one BLAS thread
to the bit (tested; OpenBLAS's split over threads moves only last digits, 1e-10).
"""

from __future__ import annotations

import contextlib
import gc
import io
import logging
import multiprocessing
import os
import pickle
import queue
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.reduction import ForkingPickler
from types import MappingProxyType
from typing import Any

__all__ = ["StepQueue", "ctrl_c_deferred", "default_jobs", "keep_freed_memory",
           "preload_workers", "run_steps", "worker_pool"]


def _mapping_proxy(data: dict) -> MappingProxyType:
    return MappingProxyType(data)


# The read-only mappings of frozen results (sysid.frozen.read_only) are mappingproxy
# objects, which pickle cannot send; between the pool's processes they travel as the
# dict they show and arrive as the same read-only view. Registered with the pool's own
# pickler only: plain pickle is left as it is.
ForkingPickler.register(MappingProxyType, lambda m: (_mapping_proxy, (dict(m),)))


#: glibc's mallopt parameters and the values :func:`keep_freed_memory` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TRIM_BYTES, _MMAP_BYTES = 512 << 20, 32 << 20


def keep_freed_memory() -> bool:
    """Let this process (and the workers it forks) keep the memory it frees, for reuse.

    glibc's malloc gives a large block (from 128 KiB, rising as such blocks are freed) its
    own mapping and returns freed heap to the system above a trim threshold; a fit's many
    temporaries of a few MB then fault their pages in afresh each time, and a fresh worker
    does so for all of them (measured on ``sysid fit`` of the shipped logs: 410,000 page
    faults, 1.1 s of system time; 170,000 and 0.7 s with blocks up to 32 MiB taken from
    the heap and up to 512 MiB of freed heap kept; the peak memory 10 % higher). Only the
    allocator's behaviour changes, not a number. Linux with glibc only (elsewhere a
    no-op); returns whether both settings were taken.
    """
    if not sys.platform.startswith("linux"):  # pragma: no cover
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # both, or neither: setting one alone stops glibc's own adjustment of the other and
    # faults more than before (1.2-1.4 million)
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_BYTES)
                and mallopt(_M_TRIM_THRESHOLD, _TRIM_BYTES))


def default_jobs(n_steps: int) -> int:
    """Workers for ``n_steps`` independent steps: the CPUs this process may use, at most
    one per step (1: run in the process itself)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, int(n_steps)))


def _die_with(parent: int) -> None:
    """End this process when ``parent`` dies, also by SIGKILL (Linux: PR_SET_PDEATHSIG).

    A pool worker waits for its next step on a pipe whose writing end every worker holds
    too (fork copies it), so a killed parent leaves it waiting for ever; the kernel's
    parent-death signal ends it instead. Elsewhere nothing is set (the pool's workers are
    daemonic: they end with a parent that exits).
    """
    if not sys.platform.startswith("linux"):  # pragma: no cover
        return
    import ctypes

    pr_set_pdeathsig = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
        return
    if os.getppid() != parent:  # the parent died before the signal was set
        os._exit(1)


def _init_worker(parent: int | None) -> None:
    # Ctrl-C reaches every process of the terminal's group: the parent alone answers it
    # (and ends the pool); SIGTERM ends a worker as it ends any process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if parent is None:  # forked by the fork server (preload_workers), which ends with the
        # command; as worker_pool does before its fork: the inherited heap out of the
        # collector's sight, and freed memory kept
        parent = os.getppid()
        gc.freeze()
        keep_freed_memory()
    _die_with(parent)
    # one BLAS thread per worker: the workers fill the cores; OpenBLAS threads of two
    # workers on two cores spin against each other (measured: 30 % more CPU, 12 % more
    # wall time for sysid fit of the shipped logs). Its kernels give the same results
    # on one thread as on several (the parallel run equals the serial one, tested)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def preload_workers(modules: Sequence[str]) -> bool:
    """Start now, beside this process, the fork server of ``worker_pool(preloaded=True)``,
    which imports ``modules`` there while this process goes on.

    A fresh interpreter (:mod:`multiprocessing.forkserver`) imports the modules on a core
    that this process leaves idle while it imports what its first pool needs; the preloaded
    pool's workers are then forked from it, as they would be from this process after
    importing the modules here. A fork server forks no process that runs threads, so a
    preloaded pool may start while another pool (and its threads) runs. The server ends
    with this process. Returns whether it was started (False where the platform has none;
    a server already running keeps the modules it was started with).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return False
    from multiprocessing import forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(list(modules))
    # Ctrl-C reaches the terminal's whole process group, and the server would die of it
    # with a traceback while it imports (it ignores SIGINT only afterwards): it is started
    # with SIGINT blocked, a mask that survives its exec and that it never lifts (its
    # workers ignore SIGINT anyway); a Ctrl-C meanwhile waits here until the mask is
    # lifted. The resource tracker is started first: starting it lifts the mask.
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    main = threading.current_thread() is threading.main_thread()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if main else None
    try:
        forkserver.ensure_running()
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    return True


@contextlib.contextmanager
def ctrl_c_deferred() -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM within the block take effect when it ends, not inside.

    For what a signal must not cut in half: the start of a fork server's pool (its
    workers are forked by the server and take the pool's semaphores by name, so a pool
    left half made leaves a worker that finds them gone, and prints its traceback after
    the command's one line), a fork (a Ctrl-C in the fork's handlers is swallowed) and
    imports (an extension module interrupted while it initializes raises ImportError,
    not KeyboardInterrupt). The signal is raised again once the handlers in place before
    are back. Main thread only; elsewhere Python delivers no signal anyway.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    kinds = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, _frame: hit.append(signum)) for s in kinds}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(hit):
            signal.raise_signal(s)


@contextlib.contextmanager
def worker_pool(jobs: int, *, preloaded: bool = False) -> Iterator[Any]:
    """A pool of ``jobs`` forked workers (None for ``jobs <= 1``: steps run in-process).

    ``preloaded``: forked by the fork server of :func:`preload_workers` (started if it
    was not), else by this process. The pool is terminated when the block ends, also on
    an error, Ctrl-C or SIGTERM of the parent, and a worker ends with its parent when
    that one is killed (SIGKILL), so that no worker outlives the command.
    """
    methods = multiprocessing.get_all_start_methods()
    if jobs <= 1 or "fork" not in methods:
        yield None
        return
    if preloaded and "forkserver" in methods:
        with ctrl_c_deferred():
            pool = multiprocessing.get_context("forkserver").Pool(
                int(jobs), initializer=_init_worker, initargs=(None,))
    else:
        # the objects alive now move out of the collector's sight for the fork: the
        # workers' collections then leave the inherited heap alone (they scanned it,
        # 0.1-0.15 s of an EPAS fit's 2 s, and touching it copied its pages); the parent
        # takes them back
        gc.freeze()
        try:
            with ctrl_c_deferred():
                pool = multiprocessing.get_context("fork").Pool(
                    int(jobs), initializer=_init_worker, initargs=(os.getpid(),))
        finally:
            gc.unfreeze()
    try:
        yield pool
    finally:
        pool.terminate()
        pool.join()


@contextlib.contextmanager
def _stderr_into(buffer: io.StringIO) -> Iterator[None]:
    """sys.stderr, Python's warnings and the root logger's stream handlers into ``buffer``."""
    handlers = [h for h in logging.getLogger().handlers
                if isinstance(h, logging.StreamHandler) and h.stream is sys.stderr]
    for h in handlers:
        h.setStream(buffer)
    try:
        with contextlib.redirect_stderr(buffer):
            yield
    finally:
        for h in handlers:
            h.setStream(sys.stderr)


def _captured(call: tuple[Callable[..., Any], tuple, dict]) -> tuple[bool, Any, str]:
    """In a worker: run one step; (ok, value or error, what it wrote on stderr)."""
    fn, args, kwargs = call
    buffer = io.StringIO()
    try:
        with _stderr_into(buffer):
            value = fn(*args, **kwargs)
    except Exception as exc:  # raised again in the parent, as the serial run raises it
        try:  # both ways: an error that pickles but does not unpickle hangs the pool
            pickle.loads(ForkingPickler.dumps(exc))
        except Exception:  # an error that cannot travel travels as its text
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        return False, exc, buffer.getvalue()
    return True, value, buffer.getvalue()


def run_steps(pool: Any, fn: Callable[..., Any], steps: Sequence[tuple[tuple, dict]],
              done: Callable[[int], None] | None = None) -> list[Any]:
    """``[fn(*args, **kwargs) for args, kwargs in steps]``, on ``pool``'s workers.

    Results come back in the order of ``steps``; ``done(i)`` is called as step i's
    result arrives (in that order). Each step's stderr is written to this process's
    stderr when its result arrives; the first step that raised raises here, after the
    stderr of the steps before it (the steps after it are not waited for). ``pool``
    None: the steps run here, one after the other.
    """
    if pool is None:
        out = []
        for i, (args, kwargs) in enumerate(steps):
            out.append(fn(*args, **kwargs))
            if done is not None:
                done(i)
        return out
    out = []
    calls = [(fn, tuple(args), dict(kwargs)) for args, kwargs in steps]
    results = pool.imap(_captured, calls)
    for i, (ok, value, text) in enumerate(results):
        if text:
            sys.stderr.write(text)
        if not ok:
            raise value
        out.append(value)
        if done is not None:
            done(i)
    return out


class StepQueue:
    """Steps handed to pools as they become ready; their results taken as they arrive.

    For steps that depend on other steps' results (a system's fit on its logs): each
    :meth:`submit` runs ``fn(*args, **kwargs)`` on a pool's worker, its stderr captured
    as :func:`run_steps` does, and :meth:`next` returns ``(key, (ok, value, stderr))``
    of whichever step ended first; the caller decides the order in which it reports them.
    """

    def __init__(self) -> None:
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self.pending = 0

    def submit(self, pool: Any, key: Any, fn: Callable[..., Any], *args: Any,
               **kwargs: Any) -> None:
        def ended(result: tuple[bool, Any, str]) -> None:  # in the pool's result thread
            self._done.put((key, result))

        def failed(exc: BaseException) -> None:  # the step or its result did not travel
            self._done.put((key, (False, exc, "")))

        pool.apply_async(_captured, ((fn, args, kwargs),), callback=ended,
                         error_callback=failed)
        self.pending += 1

    def next(self) -> tuple[Any, tuple[bool, Any, str]]:
        """The next step to end: its key and ``(ok, value or error, stderr)``."""
        if self.pending == 0:
            raise LookupError("StepQueue.next: no step is running")
        key, result = self._done.get()
        self.pending -= 1
        return key, result
