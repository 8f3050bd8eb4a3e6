"""One BLAS thread for the estimators' small or memory-bound linear algebra (:func:`one_blas_thread`).

The matrix exponentials, solves and Gram products here are tiny (a few states) or memory bound;
multi-threaded OpenBLAS makes each such call up to ~1000x slower on a loaded machine.
"""

from __future__ import annotations

import functools

__all__ = ["one_blas_thread", "single_blas_thread"]


def one_blas_thread():
    """Context manager limiting BLAS to one thread (:func:`threadpoolctl.threadpool_limits`)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def single_blas_thread(func):
    """Decorator: run ``func`` inside :func:`one_blas_thread`."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper
