"""One BLAS thread for the toolkit's many small products: the fits and the H∞ solvers.

Their matrices are small (a fit's transient terms have 11 columns, a synthesis's plant
30 states at most), where BLAS threads only add synchronization (measured: the fit's
normal equations 8x slower on two threads, 3 ms a call instead of 0.05 ms on a loaded
machine), and on one thread the rounding, hence the result, does not depend on how many
threads the machine would give BLAS.
"""

from __future__ import annotations

import functools
from contextlib import AbstractContextManager

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]


@functools.cache
def _controller(slycot: bool) -> ThreadpoolController:
    """The BLAS libraries loaded, scanned once: ``threadpool_limits`` reads the process's
    memory map on every call (6 ms, as long as a whole synthesis of a 3-state plant)."""
    import scipy.linalg  # noqa: F401 - each bundles its OpenBLAS: loaded before the scan

    if slycot:
        import slycot as _  # noqa: F401

    return ThreadpoolController()


def one_blas_thread(*, slycot: bool = False) -> AbstractContextManager:
    """A context in which numpy's and scipy's BLAS (and slycot's, with ``slycot``) run on
    one thread; the thread counts are restored after it.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> with one_blas_thread():
    ...     threads = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    >>> threads
    {1}
    """
    return _controller(bool(slycot)).limit(limits=1, user_api="blas")
