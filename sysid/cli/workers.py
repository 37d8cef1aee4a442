"""Independent steps of one verb on the machine's cores: forked workers, stderr kept in order.

``sysid fit`` loads and estimates its logs, then fits its systems, each independently of
the others; :func:`worker_pool` runs such steps in a :mod:`multiprocessing` pool of
forked workers (the parent's imports are inherited, so a worker starts in milliseconds)
and :func:`run_steps` hands back their results in the order the steps were given, as a
serial run returns them. What a step writes on stderr (warnings, log records) is
collected in its worker and written by the parent, step by step in that order, so the
output reads as a serial run's; a step's error is raised in the parent as it was raised.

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
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.reduction import ForkingPickler
from types import MappingProxyType
from typing import Any

__all__ = ["default_jobs", "keep_freed_memory", "run_steps", "signals_deferred", "worker_pool"]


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


def _init_worker(parent: int) -> None:
    # Ctrl-C reaches every process of the terminal's group: the parent alone answers it
    # (and ends the pool); SIGTERM ends a worker as it ends any process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with(parent)
    # one BLAS thread per worker: the workers fill the cores; OpenBLAS threads of two
    # workers on two cores spin against each other (measured: 30 % more CPU, 12 % more
    # wall time for sysid fit of the shipped logs). Its kernels give the same results
    # on one thread as on several (the parallel run equals the serial one, tested)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Ctrl-C (SIGINT) and SIGTERM within the block take effect when it ends, not inside.

    For what a signal must not cut in half: a fork (a Ctrl-C in the fork's handlers is
    swallowed, and a SIGTERM while a pool is made left it running) and imports (an
    extension module interrupted while it initializes raises ImportError, not
    KeyboardInterrupt). The signal is raised again once the handlers in place before are
    back; a process forked within the block takes the signal's default action. Main
    thread only; elsewhere Python delivers no signal anyway.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    kinds = (signal.SIGINT, signal.SIGTERM)
    owner = os.getpid()

    def hold(signum: int, _frame: Any) -> None:
        if os.getpid() != owner:  # a worker forked within the block: the default action
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        hit.append(signum)

    previous = {s: signal.signal(s, hold) for s in kinds}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(hit):
            signal.raise_signal(s)


@contextlib.contextmanager
def worker_pool(jobs: int) -> Iterator[Any]:
    """A pool of ``jobs`` forked workers (None for ``jobs <= 1``: steps run in-process).

    The pool is terminated when the block ends, also on an error, Ctrl-C or SIGTERM of
    the parent, and a worker ends with its parent when that one is killed (SIGKILL), so
    that no worker outlives the command.
    """
    if jobs <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        yield None
        return
    # the objects alive now move out of the collector's sight for the fork: the workers'
    # collections then leave the inherited heap alone (they scanned it, 0.1-0.15 s of an
    # EPAS fit's 2 s, and touching it copied its pages); the parent takes them back
    pool = None
    gc.freeze()
    try:
        try:
            # a signal within the fork is raised once the pool exists, and ends it below
            with signals_deferred():
                pool = multiprocessing.get_context("fork").Pool(
                    int(jobs), initializer=_init_worker, initargs=(os.getpid(),))
        finally:
            gc.unfreeze()
        yield pool
    finally:
        if pool is not None:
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
              done: Callable[[int], None] | None = None,
              meanwhile: Callable[[], None] | None = None) -> list[Any]:
    """``[fn(*args, **kwargs) for args, kwargs in steps]``, on ``pool``'s workers.

    Results come back in the order of ``steps``; ``done(i)`` is called as step i's
    result arrives (in that order). Each step's stderr is written to this process's
    stderr when its result arrives; the first step that raised raises here, after the
    stderr of the steps before it (the steps after it are not waited for). ``pool``
    None: the steps run here, one after the other. ``meanwhile()`` runs in this process
    once the steps are handed out, while the workers run them (e.g. imports that a
    later pool's workers then inherit); with no pool, not at all.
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
    if meanwhile is not None:
        meanwhile()
    for i, (ok, value, text) in enumerate(results):
        if text:
            sys.stderr.write(text)
        if not ok:
            raise value
        out.append(value)
        if done is not None:
            done(i)
    return out
