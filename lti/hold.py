"""Exact zero-order-hold discretization of a continuous-time state space (:func:`zoh`).

With the input held constant over a step ``T``, ``x[k+1] = Phi x[k] + Gamma u[k]`` exactly, where
``Phi`` and ``Gamma`` are blocks of one matrix exponential of the augmented system
``[[A, B], [0, 0]] T``.  Used by the identification's simulation (:mod:`mmtool.sysid.simulate`),
the tuner's step responses and its sampled loop (:mod:`mmtool.tuning.analysis`,
:mod:`mmtool.tuning.margins`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["zoh"]


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)`` of ``x' = A x + B u`` under a zero-order hold of period ``T`` [s].

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix [1/s].
    B : ndarray, shape (n, m)
        Input matrix.
    T : float
        Hold period [s], > 0.
    """
    n, m = A.shape[0], B.shape[1]
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * T)
    return M[:n, :n], M[:n, n:]
