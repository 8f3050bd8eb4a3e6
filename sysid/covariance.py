"""Covariance of the IV (and output-error) estimates under coloured output noise.

The SRIVC estimate solves the IV normal equations ``sum_t zeta_t (y_f^(n)(t) - phi_t^T psi) = 0``
(:mod:`mmtool.sysid.srivc`).  To first order ``psi_hat - psi = R^-1 sum_t zeta_t v_t`` with
``R = sum_t zeta_t phi_t^T`` and ``v`` the output noise (at the fixed point ``A_hat = A`` the
filtered equation error is the output noise itself, :mod:`mmtool.sysid.prefilter`).  Hence the
sandwich::

    cov(psi) = R^-1 S R^-T,    S = cov(sum_t zeta_t v_t),

restricted to the null space ``Z`` of the equality constraints,
``Z (Z^T R Z)^-1 Z^T S Z (Z^T R Z)^-T Z^T``.  For white noise ``S = sigma^2 sum zeta zeta^T`` and
``R ~ sum zeta zeta^T``: the classical optimal-IV covariance, which is too small by a factor 2-3
as soon as the noise is coloured.

How ``S`` is estimated (the noise model)
----------------------------------------
The instruments are noise free (open loop), so ``S`` depends on the noise only through its
autocovariance.  The simulation residuals of each experiment are modelled by an autoregression
``D(q) v_t = e_t``, ``D = 1 + d_1 q^-1 + .. + d_p q^-p``, fitted by Yule-Walker (Levinson-Durbin)
with the order ``p <= min(100, N/20)`` chosen by Akaike's information criterion (order 0 = white
noise, the classical covariance).  With ``v = H(q) e``, ``H = 1/D``,
``sum_t zeta_t v_t = sum_s e_s w_s`` with ``w_s = sum_i h_i zeta_(s+i)`` (the instruments filtered
anti-causally by ``H``), so ``S = sigma_e^2 sum_s w_s w_s^T``: O(N p) per instrument column,
no N x N matrix.  This is the asymptotic covariance of an IV estimate under coloured noise of
Soderstrom & Stoica (1983, 1989) with the noise spectrum estimated by an autoregressive sieve
(Berk 1974), the parametric HAC estimator of den Haan & Levin (1997, "VARHAC").  A long AR
approximates ARMA noise as well (the order grows with the data).  The same ``S`` with the
output-error Jacobian in place of the instruments gives the sandwich of the output-error
refinement (:mod:`mmtool.sysid.output_error`).

References
----------
T. Soderstrom, P. Stoica, *Instrumental Variable Methods for System Identification*, Springer
LNCIS 57, 1983; *System Identification*, Prentice Hall 1989, ch. 8 (asymptotic distribution of
IV estimates).
K. N. Berk, "Consistent autoregressive spectral estimates", Ann. Statist. 2 (1974) 489-502.
W. J. den Haan, A. T. Levin, "A practitioner's guide to robust covariance matrix estimation",
Handbook of Statistics 15 (1997) 299-342.
H. Akaike, "A new look at the statistical model identification", IEEE Trans. Autom. Control 19
(1974) 716-723.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..lti.lfilter import lfilter
from ..lti.blas import one_blas_thread

__all__ = ["NoiseModel", "COVARIANCE_METHODS"]

#: ``"ar-sandwich"`` (default, coloured noise) or ``"white"`` (the classical IV formula).
COVARIANCE_METHODS = ("ar-sandwich", "white")

_MAX_ORDER = 100


@dataclass(frozen=True)
class NoiseModel:
    """Autoregressive model of the simulation residuals, one per experiment.

    Attributes
    ----------
    orders : tuple of int
        AR order per experiment (0: white).
    ar : tuple of tuple of float
        ``[1, d_1 .. d_p]`` of ``D(q) v = e`` per experiment.
    sigma2 : tuple of float
        Innovation variance ``var(e)`` per experiment [output unit^2].
    variance_ratio : tuple of float
        ``long-run variance / variance`` of the residual per experiment [-] (1 for white noise;
        how much the noise colour inflates the variance of a slowly varying average).
    """

    orders: tuple[int, ...]
    ar: tuple[tuple[float, ...], ...]
    sigma2: tuple[float, ...]
    variance_ratio: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """Compact JSON: the orders, the AR coefficients (6 significant digits) and ratios."""
        return {"kind": "ar", "orders": list(self.orders),
                "ar": [[float(f"{c:.6g}") for c in a] for a in self.ar],
                "sigma2": [float(f"{s:.6g}") for s in self.sigma2],
                "variance_ratio": [float(f"{s:.4g}") for s in self.variance_ratio]}


def _fit_ar(v: np.ndarray, dof_factor: float = 1.0):
    """Yule-Walker AR fit of ``v`` with the AIC order; returns ``(D, sigma2_e, long-run ratio)``."""
    N = v.size
    pmax = int(max(0, min(_MAX_ORDER, N // 20)))
    v = v - v.mean()
    r0 = float(np.dot(v, v)) / N
    if r0 <= 0 or not math.isfinite(r0):
        return np.ones(1), max(r0, 0.0) * dof_factor, 1.0
    r = _autocov(v, pmax) / N
    r[0] = r0
    # Levinson-Durbin: a[p] coefficients of order p, E[p] prediction error variance
    best_aic, best = N * math.log(r[0]), (np.ones(1), r[0])
    a = np.ones(1)
    E = r[0]
    for p in range(1, pmax + 1):
        k = -float(np.dot(a, r[p:0:-1])) / E
        ext = np.zeros(p + 1)  # [a, 0] (np.r_ cost more than the recursion itself)
        ext[:p] = a
        a = ext + k * ext[::-1]
        E *= 1.0 - k * k
        if E <= 0:
            break
        aic = N * math.log(E) + 2.0 * p
        if aic < best_aic:
            best_aic, best = aic, (a.copy(), E)
    D, s2 = best
    ratio = s2 / float(D.sum()) ** 2 / r[0] if abs(D.sum()) > 0 else float("inf")
    return D, s2 * dof_factor, ratio


def _autocov(v: np.ndarray, pmax: int) -> np.ndarray:
    """``sum_t v_t v_(t+k)``, ``k = 0..pmax`` (direct for few lags, else by FFT)."""
    if pmax <= 16 or v.size < 4096:
        return np.array([float(np.dot(v[:v.size - k], v[k:])) for k in range(pmax + 1)])
    from .fft import fast_len, irfft, rfft

    nf = fast_len(v.size + pmax + 1)
    V = rfft(v, nf)
    return irfft(V.real ** 2 + V.imag ** 2, nf)[:pmax + 1]


def _anticausal(col: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``w_s = sum_i h_i col_(s+i)`` with ``H = 1/D`` (time-reversed filtering)."""
    if D.size == 1:
        return col
    return lfilter([1.0], D, col[::-1])[::-1]


def _noise_gram(cols: Sequence[np.ndarray | None], resid: np.ndarray, n_free_share: float = 0.0,
                method: str = "ar-sandwich"):
    """``S_e = cov(sum_t col_t v_t)`` of one experiment and its AR fit.

    Parameters
    ----------
    cols : sequence of array or None
        Instrument (or Jacobian) columns of the experiment, length ``N_e``; ``None`` is the
        constant 1.
    resid : numpy.ndarray
        Simulation residuals of the experiment [output unit].
    n_free_share : float
        Free parameters charged to this experiment (degrees-of-freedom correction of the
        variance, ``N_e / (N_e - n_free_share)``).
    method : {"ar-sandwich", "white"}
        ``"white"`` forces order 0.

    Returns
    -------
    (S, D, sigma2_e, ratio)
    """
    N = resid.size
    dof = N / max(N - n_free_share, 1.0)
    if method == "white":
        s2 = float(np.dot(resid, resid)) / N * dof
        D, ratio = np.ones(1), 1.0
    else:
        D, s2, ratio = _fit_ar(resid, dof)
    W = np.empty((N, len(cols)))
    ones = None
    for j, c in enumerate(cols):
        if c is None:
            if ones is None:
                ones = _anticausal(np.ones(N), D)
            W[:, j] = ones
        else:
            W[:, j] = _anticausal(np.asarray(c, dtype=float), D)
    return s2 * _gram(W), D, s2, ratio


def _gram(W: np.ndarray) -> np.ndarray:
    """``W^T W`` with one BLAS thread (memory bound; :mod:`mmtool.lti.blas`)."""
    with one_blas_thread():
        return W.T @ W


def _null_basis(cons, S: np.ndarray, P: int):
    """Null-space basis ``Z`` of the scaled equality constraints (identity without)."""
    if cons is None:
        return np.eye(P)
    Af, _ = cons
    As = Af * S[None, :]
    _, _, Vt = np.linalg.svd(As)
    return Vt[As.shape[0]:].T


def _sandwich(R: np.ndarray, Smat: np.ndarray, cons, scale: np.ndarray) -> np.ndarray:
    """``Z (Z^T R Z)^-1 Z^T S Z (Z^T R Z)^-T Z^T`` in column-scaled coordinates.

    ``R`` the IV normal matrix ``sum zeta phi^T``, ``Smat`` the covariance of ``sum zeta v``,
    ``cons`` ``(A, b)`` of the equality constraints or None, ``scale`` the column scales of
    :func:`mmtool.sysid.normal_equations._solve`.  NaN where the system is singular.
    """
    Sc = 1.0 / scale
    Rs = R * Sc[:, None] * Sc[None, :]
    Ss = Smat * Sc[:, None] * Sc[None, :]
    Z = _null_basis(cons, Sc, R.shape[0])
    try:
        Minv = np.linalg.inv(Z.T @ Rs @ Z)
    except np.linalg.LinAlgError:
        return np.full(R.shape, np.nan)
    G = Z @ Minv @ Z.T
    cov_s = G @ Ss @ G.T
    cov_s = 0.5 * (cov_s + cov_s.T)
    return cov_s * Sc[:, None] * Sc[None, :]
