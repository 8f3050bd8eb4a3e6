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
import scipy.linalg.lapack

__all__ = ["sigma_max_grad", "sigma_max_at", "abscissa_grad", "eig_grads"]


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
    if not math.isfinite(w):
        s, u, v = _top_singular(D.astype(complex))
        GD = np.real(np.outer(np.conj(u), v))
        return s, _vec_abcd(np.zeros_like(A), np.zeros_like(B), np.zeros_like(C), GD)
    # one LU factorization for both solves, M X = B and M^T b = C^T conj(u)
    lu, piv, X, T = _response_lu(A, B, C, D, w)
    if lu is None:
        raise np.linalg.LinAlgError(f"j w I - A is singular at w = {w:g} rad/s (a pole on the axis)")
    s, u, v = _top_singular(T)
    GD = np.real(np.outer(np.conj(u), v))
    a = X @ v
    bh, _ = _zgetrs(lu, piv, (C.T @ np.conj(u))[:, None], trans=1)
    bh = bh[:, 0]
    # the column-major vec of Re(outer(bh, a)) is the row-major ravel of Re(outer(a, bh)), etc.
    return s, np.concatenate([np.real(np.outer(a, bh)).ravel(), np.real(np.outer(v, bh)).ravel(),
                              np.real(np.outer(a, np.conj(u))).ravel(), GD.T.ravel()])


_zgetrf, _zgetrs = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), (np.zeros(1, complex),))


def sigma_max_at(mats: list[np.ndarray], w: float) -> float:
    """``sigma_max(T(j w))`` alone (a lower bound of the norm; ``w = inf``: ``sigma_max(D)``;
    ``inf`` where ``j w`` is a pole)."""
    A, B, C, D = mats
    if not math.isfinite(w):
        return _top_singular(D.astype(complex))[0]
    lu, _, _, T = _response_lu(A, B, C, D, w)
    return math.inf if lu is None else _top_singular(T)[0]


def _response_lu(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: float):
    """``(lu, piv, X, T)`` at a finite ``w`` [rad/s]: the LU factors (LAPACK zgetrf) of
    ``M = j w I - A``, ``X = M^-1 B`` and ``T = C X + D``; ``lu`` is ``None`` where ``M`` is singular."""
    n = A.shape[0]
    M = -A.astype(complex)
    M.flat[::n + 1] += 1j * w
    lu, piv, info = _zgetrf(M, overwrite_a=True)
    if info != 0:
        return None, None, None, None
    X, _ = _zgetrs(lu, piv, B.astype(complex))
    return lu, piv, X, C @ X + D


def _top_singular(T: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Largest singular value of ``T`` and its left and right singular vectors ``(s, u, v)``,
    ``T v = s u``; closed form for a single column or row (one disturbance or one output)."""
    p, m = T.shape
    if m == 1 or p == 1:
        s = float(np.sqrt(np.sum(T.real ** 2 + T.imag ** 2)))
        if s > 0:
            if m == 1:
                return s, T[:, 0] / s, np.ones(1, complex)
            return s, np.ones(1, complex), np.conj(T[0]) / s
    U, S, Vh = np.linalg.svd(T)
    return float(S[0]), U[:, 0], np.conj(Vh[0])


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
