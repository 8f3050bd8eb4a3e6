"""First-order derivatives of closed-loop quantities with respect to the state-space matrices.

``sigma_max(T(j w))`` of ``T = C (j w I - A)^-1 B + D`` (gradient ``Re(u1^H dT v1)`` with the
top singular vectors) and the real parts of eigenvalues of ``A`` (``Re(v_l^H dA v_r / v_l^H
v_r)``), as gradients with respect to ``vec(A, B, C, D)`` in casadi's column-major order
(:func:`_vec_abcd`), to be chained with the Jacobian of the closed-loop matrices with respect
to the tuned parameters (:mod:`mmtool.tuning.hinfstruct`, :mod:`mmtool.tuning.polish`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = ["sigma_max_grad", "abscissa_grad", "eig_grads"]


def _vec_abcd(*Gs: np.ndarray) -> np.ndarray:
    """Column-major concatenation (casadi's ``vec`` order)."""
    return np.concatenate([G.T.ravel() for G in Gs])


def sigma_max_grad(mats: list[np.ndarray], w: float) -> tuple[float, np.ndarray]:
    """``sigma_max(T(j w))`` and its derivative with respect to ``vec(A, B, C, D)`` (casadi order).

    Parameters
    ----------
    mats : sequence of ndarray
        ``(A, B, C, D)`` of ``T`` (continuous time, SI units).
    w : float
        Angular frequency [rad/s]; ``inf`` for the high-frequency limit ``sigma_max(D)``.

    Returns
    -------
    (float, ndarray)
        The largest singular value and its gradient ``Re(u1^H dT v1)``.
    """
    A, B, C, D = mats
    n = A.shape[0]
    if math.isfinite(w):
        M = 1j * w * np.eye(n) - A
        X = np.linalg.solve(M, B)
        T = C @ X + D
    else:
        T = D.astype(complex)
    U, S, Vh = np.linalg.svd(T)
    u, v = U[:, 0], np.conj(Vh[0])
    GD = np.real(np.outer(np.conj(u), v))
    if not math.isfinite(w):
        return float(S[0]), _vec_abcd(np.zeros_like(A), np.zeros_like(B), np.zeros_like(C), GD)
    a = X @ v
    bh = np.linalg.solve(M.T, C.T @ np.conj(u))
    return float(S[0]), _vec_abcd(np.real(np.outer(bh, a)), np.real(np.outer(bh, v)),
                                  np.real(np.outer(np.conj(u), a)), GD)


def abscissa_grad(A: np.ndarray) -> tuple[float, np.ndarray]:
    """Spectral abscissa of ``A`` [1/s] and its derivative with respect to ``A`` (same shape).

    Parameters
    ----------
    A : ndarray
        Square state matrix [1/s].

    Returns
    -------
    (float, ndarray)
        ``max Re(lambda)`` and ``Re(conj(v_l) v_r^T / v_l^H v_r)`` of the rightmost eigenvalue.
    """
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    k = int(np.argmax(lam.real))
    l, r = vl[:, k], vr[:, k]
    s = np.vdot(l, r)
    if abs(s) < 1e-300:
        s = 1e-300
    G = np.real(np.outer(np.conj(l), r) / s)
    return float(lam[k].real), G


def eig_grads(A: np.ndarray, k: int = 6) -> list[tuple[float, np.ndarray]]:
    """Real parts of the ``k`` rightmost eigenvalues (one per conjugate pair) and their gradients.

    Parameters
    ----------
    A : ndarray
        Square state matrix [1/s].
    k : int
        Number of eigenvalues (conjugate pairs count once).

    Returns
    -------
    list of (float, ndarray)
        ``(Re lambda [1/s], d Re lambda / dA)``, rightmost first; eigenvalues with (numerically)
        orthogonal left and right vectors are skipped.
    """
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    order = np.argsort(-lam.real)
    out = []
    for i in order:
        if lam[i].imag < -1e-12 * max(1.0, abs(lam[i])):
            continue
        l, r = vl[:, i], vr[:, i]
        s = np.vdot(l, r)
        if abs(s) < 1e-14:
            continue
        out.append((float(lam[i].real), np.real(np.outer(np.conj(l), r) / s)))
        if len(out) >= k:
            break
    return out
