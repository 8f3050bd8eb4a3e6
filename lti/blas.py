"""One BLAS thread for small or memory-bound linear algebra (:func:`one_blas_thread`): the
estimators' (:mod:`mmtool.sysid`) and the tuner's sampled loops and margins (:mod:`mmtool.tuning`).

The matrix exponentials, solves and Gram products here are tiny (a few states) or memory bound;
multi-threaded OpenBLAS makes each such call up to ~1000x slower on a loaded machine.

The BLAS libraries are looked up once per process (one :class:`threadpoolctl.ThreadpoolController`,
after numpy's and scipy's BLAS are loaded): a fresh ``threadpool_limits`` scans every loaded
shared library, about 3 ms, which was a quarter of ``mmtool identify`` (2000 calls).
"""

from __future__ import annotations

import functools

__all__ = ["one_blas_thread", "single_blas_thread"]


_CONTROLLER = None


def _controller():
    """The process's :class:`threadpoolctl.ThreadpoolController` (built on first use)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        import scipy.linalg  # noqa: F401  (loads scipy's own BLAS before the one scan)
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def one_blas_thread():
    """Context manager limiting BLAS to one thread (``ThreadpoolController.limit``, the
    controller of :func:`threadpoolctl.threadpool_limits` built once per process)."""
    return _controller().limit(limits=1, user_api="blas")


def single_blas_thread(func):
    """Decorator: run ``func`` inside :func:`one_blas_thread`."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper
