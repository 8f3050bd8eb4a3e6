"""Normal equations of the (instrumental-variable) least-squares fits in :mod:`mmtool.sysid.srivc`.

Per experiment the inner products of instrument and regressor columns are formed once
(:func:`_blocks`), summed over the experiments with one block of nuisance parameters
(offset, drift) each (:func:`_accumulate`), and solved in column-scaled coordinates with the
linear equality constraints imposed exactly in their null space ``Z`` (:func:`_solve`), which
also returns the unit covariance ``Z (Z^T [sum zeta zeta^T] Z)^-1 Z^T`` and the reciprocal
condition number.  A singular system raises the caller's exception class with its hint.
"""

from __future__ import annotations

import numpy as np

__all__: list[str] = []  # internal to mmtool.sysid.srivc

# reciprocal condition number (of the column-scaled normal matrix) below which it is singular
_RCOND_MIN = 1e-13


def _solve(R, r, Pm, cons, scale, *, what: str, names: str, hint: str, exc):
    """Solve the (constrained) IV normal equations in column-scaled coordinates.

    Returns ``(psi, cov_unit, rcond)`` with ``cov_unit = Z (Z^T Pm Z)^-1 Z^T`` (multiply by
    sigma2) and ``rcond`` the reciprocal condition number of the scaled reduced matrix.
    """
    S = 1.0 / scale
    Rs = R * S[:, None] * S[None, :]
    rs = r * S
    Ps = Pm * S[:, None] * S[None, :]
    P = R.shape[0]
    if cons is None:
        Z = np.eye(P)
        psi_p = np.zeros(P)
    else:
        Af, bf = cons
        As = Af * S[None, :]  # constraint on scaled parameters psi_s = psi * scale
        U, sv, Vt = np.linalg.svd(As)
        q = As.shape[0]
        Z = Vt[q:].T
        psi_p = Vt[:q].T @ ((U.T @ bf) / sv[:q])
    M = Z.T @ Rs @ Z
    rhs = Z.T @ (rs - Rs @ psi_p)
    if not np.all(np.isfinite(M)) or not np.all(np.isfinite(rhs)):
        raise exc(f"{names}: {what} normal equations contain non-finite values; {hint}")
    sv = np.linalg.svd(M, compute_uv=False)
    rcond = sv[-1] / sv[0] if sv[0] > 0 else 0.0
    if rcond < _RCOND_MIN:
        raise exc(f"{names}: {what} normal equations are singular (reciprocal condition {rcond:.1e} "
                  f"< {_RCOND_MIN:.0e}); {hint}")
    eta = np.linalg.solve(M, rhs)
    psi_s = psi_p + Z @ eta
    G = Z.T @ Ps @ Z
    try:
        cov_s = Z @ np.linalg.solve(G, Z.T)
    except np.linalg.LinAlgError:
        cov_s = np.full((P, P), np.nan)
    return psi_s * S, cov_s * S[:, None] * S[None, :], rcond


def _accumulate(blocks, p: int, k_off: int, n_exp: int):
    """Sum per-experiment ``(R_e, r_e, P_e, ss_e)`` into global matrices (psi = [theta; nuisance])."""
    P = p + k_off * n_exp
    R = np.zeros((P, P))
    r = np.zeros(P)
    Pm = np.zeros((P, P))
    sq = np.zeros(P)
    for e, (Re, re, Pe, se) in enumerate(blocks):
        idx = np.r_[np.arange(p), p + k_off * e + np.arange(k_off)].astype(int)
        R[np.ix_(idx, idx)] += Re
        r[idx] += re
        Pm[np.ix_(idx, idx)] += Pe
        sq[idx] += se
    return R, r, Pm, sq


def _blocks(zcols: list, pcols: list, target: np.ndarray, n_samples: int, signs=None):
    """``(Z^T Phi, Z^T target, Z^T Z, diag Z^T Z)`` of one experiment.

    Inner products of the distinct columns, each computed once (symmetric cache) with
    ``np.dot`` on the existing arrays: no (k, N) stacking copy.  ``None`` is the constant 1.
    ``signs`` (a sequence of +-1, default all +1): column ``i`` of ``Z`` and of ``Phi`` is
    ``signs[i] zcols[i]`` and ``signs[i] pcols[i]`` (e.g. ``-y_f``) without the negated copies;
    the signs are applied to the products, which is exact (round to nearest is symmetric, so
    ``dot(-a, b) == -dot(a, b)``, to the bit except for the sign of an exact zero, which no
    later operation here can tell apart).
    """
    cache: dict[tuple[int, int], float] = {}

    def ip(a, b) -> float:
        ka, kb = id(a), id(b)
        key = (ka, kb) if ka <= kb else (kb, ka)
        v = cache.get(key)
        if v is None:
            if a is None and b is None:
                v = float(n_samples)
            elif a is None:
                v = float(b.sum())
            elif b is None:
                v = float(a.sum())
            else:
                v = float(np.dot(a, b))
            cache[key] = v
        return v

    R = np.array([[ip(a, b) for b in pcols] for a in zcols])
    r = np.array([ip(a, target) for a in zcols])
    Pm = np.array([[ip(a, b) for b in zcols] for a in zcols])
    if signs is not None:
        sg = np.asarray(signs, dtype=float)
        R = R * sg[:, None] * sg[None, :]
        r = r * sg
        Pm = Pm * sg[:, None] * sg[None, :]
    return R, r, Pm, np.diag(Pm).copy()
