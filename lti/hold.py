"""Discretization of a continuous-time state space: exact zero-order hold (:func:`zoh`) and the
bilinear (Tustin) transform (:func:`tustin`).

With the input held constant over a step ``T``, ``x[k+1] = Phi x[k] + Gamma u[k]`` exactly, where
``Phi`` and ``Gamma`` are blocks of one matrix exponential of the augmented system
``[[A, B], [0, 0]] T``.  Used by the identification's simulation (:mod:`mmtool.sysid.simulate`),
the tuner's step responses and its sampled loop (:mod:`mmtool.tuning.analysis`,
:mod:`mmtool.tuning.margins`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["zoh", "tustin"]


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


def tustin(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
           T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear (Tustin) transform ``s = (2/T) (z - 1)/(z + 1)`` of ``(A, B, C, D)``, period ``T`` [s].

    With ``M = I - (T/2) A``: ``Ad = M^-1 (I + (T/2) A)``, ``Bd = M^-1 B T``,
    ``Cd = C M^-1``, ``Dd = D + C Bd / 2`` (the generalized bilinear transform with
    ``alpha = 1/2``; G. Zhang, X. Chen and T. Chen, "Digital redesign via the generalised bilinear
    transformation", Int. J. Control 82(4), 741-754, 2009), the same numbers as
    ``scipy.signal.cont2discrete(..., method="bilinear")``, without importing scipy.signal.

    Parameters
    ----------
    A, B, C, D : ndarray
        Continuous-time state space ([1/s], ...).
    T : float
        Sample period [s], > 0.
    """
    n = A.shape[0]
    M = np.eye(n) - 0.5 * T * A
    Ad = scipy.linalg.solve(M, np.eye(n) + 0.5 * T * A)
    Bd = scipy.linalg.solve(M, T * B)
    Cd = scipy.linalg.solve(M.T, C.T).T
    Dd = D + 0.5 * (C @ Bd)
    return Ad, Bd, Cd, Dd
