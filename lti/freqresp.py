"""Frequency responses of state-space systems and of continuous and discrete transfer functions.

State space ``G(j w) = C (j w I - A)^-1 B + D`` (:class:`StateSpaceResponse`,
:func:`ss_freqresp`, :func:`sigma_max`) is evaluated in one of two ways, after a
diagonal balancing of ``A`` (``T^-1 A T`` with ``T`` a diagonal of powers of 2, LAPACK
``gebal``: exact, and it removes the badly scaled units of the physical states -- m
next to N next to m/s):

``"modal"``
    Eigendecomposition ``A = V diag(lambda) V^-1`` once, then
    ``G(j w) = D + sum_i r_i / (j w - lambda_i)`` with residues
    ``r_i = (C V)[:, i] (V^-1 B)[i, :]``: one matrix product for all frequencies.  Its
    error grows with the condition number ``kappa(V)`` of the eigenvector matrix, so
    it is used only when ``kappa(V) <= COND_MAX`` (after balancing).
``"schur"``
    Complex Schur form ``A = Z T Z^H`` once (backward stable whatever the eigenvectors,
    also for defective ``A``), then a back substitution with the triangular
    ``j w I - T`` vectorized over the frequencies: ``O(n^2)`` per frequency, no
    pivoting needed.  The fallback of ``"auto"``.

Measured by ``benchmarks/freqresp.py`` (2-core shared machine, one BLAS thread, min of
7 calls, each call from (A, B, C, D) to the response, for 600 / 4000 log-spaced
frequencies 1 mHz - 1 kHz; ``control`` = ``control.frequency_response`` (SLICOT TB05AD),
``old`` = the Hessenberg + per-frequency solve this module replaced; error = largest
``||G - G_ref||_F / ||G_ref||_F`` over the 4000 frequencies, ``G_ref`` a per-frequency
``scipy.linalg.solve`` refined in extended precision; ``kappa(V)`` after balancing,
``S`` = auto used the Schur form):

======================= ======== ======== ========== ========== =========== ============== ===== ========
system                  n (pxm)  kappa(V) control ms old ms     lti auto ms error: control old   lti auto
======================= ======== ======== ========== ========== =========== ============== ===== ========
unified, 7 outputs      9 (7x2)  4e2      6.1 / 41   12.0 / 80  0.36 / 0.82 1e-07          5e-09 3e-11
lf, 7 outputs           9 (7x2)  1e3      6.1 / 40   12.0 / 78  0.33 / 0.72 5e-10          5e-10 1e-10
rb, 7 outputs           5 (7x2)  4e1      15.7 / 110 13.9 / 73  0.27 / 0.56 3e-15          2e-13 8e-14
unified F_des -> F      9 (1x1)  4e2      5.9 / 38   12.0 / 77  0.27 / 0.49 1e-06          4e-06 1e-10
unified + weights       11 (3x1) 4e2      6.2 / 39   12.6 / 83  0.32 / 0.62 6e-08          6e-07 1e-10
COMPleib HE4            8 (12x8) 4e0      14.7 / 101 12.4 / 84  0.45 / 1.60 7e-16          2e-14 6e-15
flexible, scaled states 60 (4x4) 2e3      12.8 / 89  46.1 / 310 1.80 / 3.65 4e-02          4e-02 2e-09
near-defective 1e-2     8 (2x2)  2e2      6.0 / 39   11.1 / 73  0.27 / 0.52 8e-13          1e-12 1e-12
near-defective 1e-4     8 (2x2)  2e4      6.0 / 39   11.1 / 72  0.29 / 0.55 3e-12          3e-12 4e-12
near-defective 1e-6     8 (2x2)  2e6 S    6.2 / 39   11.6 / 74  0.59 / 1.61 2e-12          2e-12 7e-13
near-defective 1e-8     8 (2x2)  4e7 S    10.8 / 53  12.0 / 75  0.60 / 2.19 2e-12          2e-12 3e-12
defective               8 (2x2)  6e7 S    6.3 / 40   11.1 / 73  0.60 / 1.60 2e-12          2e-12 7e-13
======================= ======== ======== ========== ========== =========== ============== ===== ========

Unbalanced, the unified and lf loops have ``kappa(V)`` near 2e7: the methods that do not
balance (``control``, ``old``) lose up to four digits on them (worst in the high-frequency
roll-off) and all but one or two on the scaled 60-state structure.  The modal form's error
is about ``2e-16 kappa(V)`` (forced on the near-defective cases: 3.5e-10 at ``kappa`` 2e6,
8e-9 for the defective one), hence ``COND_MAX = 1e6``; the Schur fallback stays near 1e-12
there and is about 25x faster than ``control`` for ``n = 8`` (1.4x for ``n = 60``).

Transfer functions in ``s`` (:func:`tf_freqresp`) are evaluated by Horner's rule
(:func:`numpy.polyval`); discrete ones ``b(z^-1)/a(z^-1)`` (:func:`dtf_freqresp`) the
same way in ``z^-1 = exp(-j 2 pi f / rate)``.  Frequencies are in rad/s (``w``) except
in names ending ``_hz``.  docs/tuning.md (section 5) describes where these are used.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg

from ..errors import DataError, OptionError

__all__ = ["COND_MAX", "METHODS", "StateSpaceResponse", "check_abcd", "ss_freqresp", "sigma_max",
           "tf_freqresp", "dtf_freqresp"]

#: Largest condition number of the (balanced) eigenvector matrix for which ``"auto"`` uses the
#: modal form; above it the Schur form is used.  The modal error is about ``1e-16 kappa(V)``
#: (benchmarks/freqresp.py), so this bounds it near ``1e-10``.
COND_MAX = 1e6

#: Evaluation methods of :class:`StateSpaceResponse`.
METHODS = ("auto", "modal", "schur")


def check_abcd(A: Any, B: Any, C: Any, D: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space matrices as 2-D float arrays of consistent shapes.

    Parameters
    ----------
    A, B, C, D : array_like
        ``A`` (n, n) [1/s], ``B`` (n, m), ``C`` (p, n), ``D`` (p, m) (a scalar ``D`` is a
        1 x 1 matrix).  An empty ``A`` is a static gain ``D``.

    Raises
    ------
    DataError
        Inconsistent shapes.
    """
    if np.asarray(A).size == 0:
        D = np.atleast_2d(np.asarray(D, dtype=float))
        p, m = D.shape
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise DataError(f"state-space matrices have inconsistent shapes A{A.shape} B{B.shape} "
                        f"C{C.shape} D{D.shape}; need A (n, n), B (n, m), C (p, n), D (p, m)")
    return A, B, C, D


class StateSpaceResponse:
    """``G(j w) = C (j w I - A)^-1 B + D`` of one system: factorized once, evaluated at any ``w``.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices (:func:`check_abcd`), continuous time.
    method : {"auto", "modal", "schur"}
        ``"auto"``: modal form if the balanced eigenvector matrix has ``kappa(V) <= cond_max``,
        else the Schur form (module docstring).
    cond_max : float
        Threshold of ``"auto"``.

    Attributes
    ----------
    method : str
        The form in use: ``"modal"``, ``"schur"`` or ``"static"`` (no states).
    cond : float
        2-norm condition number of the balanced eigenvector matrix (``inf``: defective).
    poles : ndarray
        Eigenvalues of ``A`` [1/s] (complex, from the form in use).
    shape : (int, int)
        ``(p, m)``: outputs, inputs.

    Raises
    ------
    DataError
        Inconsistent shapes, NaN or inf in the matrices.
    OptionError
        Unknown ``method``.
    """

    def __init__(self, A: Any, B: Any, C: Any, D: Any, *, method: str = "auto", cond_max: float = COND_MAX):
        if method not in METHODS:
            raise OptionError(f"method={method!r}: must be one of {', '.join(METHODS)}")
        A, B, C, D = check_abcd(A, B, C, D)
        if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
            raise DataError("state-space matrices contain NaN or inf; the frequency response is undefined")
        self.shape = D.shape
        self._D = D.astype(complex)
        n = A.shape[0]
        if n == 0:
            self.method, self.cond, self.poles = "static", 1.0, np.zeros(0, dtype=complex)
            return
        Ab, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        Bb, Cb = B / scale[:, None], C * scale[None, :]
        lam, V = np.linalg.eig(Ab)
        cond = float(np.linalg.cond(V)) if np.all(np.isfinite(V)) else math.inf
        self.cond = cond if math.isfinite(cond) else math.inf
        if method == "modal" or (method == "auto" and self.cond <= cond_max):
            p, m = self.shape
            VB = np.linalg.solve(V, Bb.astype(complex))
            CV = Cb @ V
            self._lam = self.poles = lam.astype(complex)
            self._res = (CV.T[:, :, None] * VB[:, None, :]).reshape(n, p * m)  # residues, (n, p m)
            self.method = "modal"
            return
        # Schur: solve on the side with fewer columns (G^T = B^T (sI - A^T)^-1 C^T + D^T)
        self._transposed = self.shape[1] > self.shape[0]
        if self._transposed:
            Ab, Bb, Cb = Ab.T, Cb.T, Bb.T
        T, Z = scipy.linalg.schur(Ab, output="complex")
        self._T = T
        self.poles = np.diag(T).copy()
        self._ZB = Z.conj().T @ Bb
        self._CZ = Cb @ Z
        self.method = "schur"

    def __call__(self, w: Any) -> np.ndarray:
        """Response at frequencies ``w`` [rad/s] (``w = inf`` gives ``D``): shape ``(len(w), p, m)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float)).ravel()
        if self.method == "static" or 0 in self.shape:
            return np.repeat(self._D[None], w.size, axis=0)
        fin = ~np.isinf(w)
        if fin.all():
            G = self._eval(1j * w)
            G += self._D
            return G
        out = np.repeat(self._D[None], w.size, axis=0)
        if fin.any():
            out[fin] += self._eval(1j * w[fin])
        return out

    def at(self, s: Any) -> np.ndarray:
        """Response ``C (s I - A)^-1 B + D`` at complex points ``s`` (e.g. ``z = exp(j w T)`` for a
        discrete-time system): shape ``(len(s), p, m)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
        if self.method == "static" or 0 in self.shape:
            return np.repeat(self._D[None], s.size, axis=0)
        return self._eval(s) + self._D

    def _eval(self, s: np.ndarray) -> np.ndarray:
        """``C (s I - A)^-1 B`` at the points ``s`` (no infinite ones), shape ``(len(s), p, m)``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.method == "modal":
                return ((1.0 / (s[:, None] - self._lam[None, :])) @ self._res).reshape((s.size,) + self.shape)
            return self._schur(s)

    def _schur(self, s: np.ndarray) -> np.ndarray:
        """``C Z (s I - T)^-1 Z^H B`` by column-oriented back substitution, vectorized over ``s``."""
        T = self._T
        n, k = self._ZB.shape
        X = np.repeat(self._ZB[:, :, None], s.size, axis=2)         # (n, k, nw): right side, then solution
        d = s[None, :] - np.diag(T)[:, None]                         # (n, nw)
        for i in range(n - 1, -1, -1):
            X[i] /= d[i]
            if i:
                X[:i] += T[:i, i][:, None, None] * X[i][None]
        G = self._CZ @ X.transpose(2, 0, 1)
        return G.transpose(0, 2, 1) if self._transposed else G

    def sigma_max(self, w: Any) -> np.ndarray:
        """Largest singular value of ``G(j w)`` at each ``w`` [rad/s] (0 for an empty system)."""
        G = self(w)
        p, m = self.shape
        if p == 0 or m == 0:
            return np.zeros(G.shape[0])
        if p == 1 or m == 1:
            return np.sqrt(np.sum(np.abs(G.reshape(G.shape[0], -1)) ** 2, axis=1))
        # the largest eigenvalue of the smaller Gram matrix: its absolute error is eps ||G||^2,
        # so sigma_max to round-off (the small singular values would lose accuracy, not the
        # largest); half the time of the batched SVD on the 12 x 8 responses of COMPleib HE4.
        # Where the Gram matrix would overflow or underflow (entries beyond 1e+-150) or the
        # response is not finite (a pole on the grid): the SVD, which raises LinAlgError on the
        # latter as it always did.
        amax = np.max(np.abs(G.reshape(G.shape[0], -1)), axis=1)
        good = (amax <= 1e150) & ((amax >= 1e-150) | (amax == 0.0))  # False for nan, inf
        if good.all():
            return self._gram_top(G, p >= m)
        out = np.empty(G.shape[0])
        out[~good] = np.linalg.svd(G[~good], compute_uv=False)[:, 0]
        out[good] = self._gram_top(G[good], p >= m)
        return out

    @staticmethod
    def _gram_top(G: np.ndarray, tall: bool) -> np.ndarray:
        """sqrt of the largest eigenvalue of ``G^H G`` (``tall``) or ``G G^H``, per frequency."""
        Gh = np.conj(np.swapaxes(G, 1, 2))
        gram = Gh @ G if tall else G @ Gh
        return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0))


def ss_freqresp(A: Any, B: Any, C: Any, D: Any, w: Any, *, method: str = "auto") -> np.ndarray:
    """Frequency response ``G(j w) = C (j w I - A)^-1 B + D``, shape ``(len(w), p, m)``.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices, continuous time (:func:`check_abcd`).
    w : array_like
        Frequencies [rad/s]; ``inf`` gives ``D``, a pole on the imaginary axis a non-finite value.
    method : {"auto", "modal", "schur"}
        :class:`StateSpaceResponse`.
    """
    return StateSpaceResponse(A, B, C, D, method=method)(w)


def sigma_max(A: Any, B: Any, C: Any, D: Any, w: Any) -> np.ndarray:
    """Largest singular value of ``G(j w) = C (j w I - A)^-1 B + D`` at each frequency ``w`` [rad/s]."""
    return StateSpaceResponse(A, B, C, D).sigma_max(w)


def tf_freqresp(num: Any, den: Any, w: Any) -> np.ndarray:
    """Frequency response ``num(j w) / den(j w)`` of a continuous transfer function.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients in ``s``, descending powers.
    w : array_like
        Frequencies [rad/s].
    """
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(np.asarray(num, dtype=float), s) / np.polyval(np.asarray(den, dtype=float), s)


def dtf_freqresp(b: Any, a: Any, f_hz: Any, rate_hz: float) -> np.ndarray:
    """Frequency response ``b(z^-1) / a(z^-1)`` of a discrete transfer function at ``z = exp(j 2 pi f / rate)``.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator coefficients in ascending powers of ``z^-1`` (the form of
        :func:`scipy.signal.lfilter`: ``a[0] y[k] + a[1] y[k-1] + ... = b[0] x[k] + b[1] x[k-1] + ...``).
    f_hz : array_like
        Frequencies [Hz].
    rate_hz : float
        Sample rate [Hz], > 0.
    """
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise OptionError(f"rate_hz={rate_hz!r}: the sample rate must be a positive number of Hz")
    zi = np.exp(-2j * math.pi * np.asarray(f_hz, dtype=float) / rate_hz)
    return (np.polyval(np.asarray(b, dtype=float)[::-1], zi) / np.polyval(np.asarray(a, dtype=float)[::-1], zi))
