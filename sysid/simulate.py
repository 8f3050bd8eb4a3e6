"""Exact sampled-data simulation of continuous-time transfer functions.

A continuous-time (CT) transfer function ``G(s) = num(s) / den(s)`` driven by a
sampled input is simulated exactly at the sampling instants under an explicit
*intersample* assumption on the input:

``"zoh"``
    zero-order hold: ``u(t) = u[k]`` for ``k dt <= t < (k+1) dt`` (a command held by a
    real-time target).
``"foh"``
    first-order hold: ``u(t)`` is the straight line through ``u[k]`` and ``u[k+1]`` on
    ``[k dt, (k+1) dt]`` (a smooth signal sampled fast enough to be interpolated linearly).

The initial state of the CT system is zero at ``t = 0`` (``x(0) = 0``), the same
convention as :func:`scipy.signal.lsim` (``interp=False`` for zoh, ``True`` for foh).

The discretization is exact: ``Phi = expm(A dt)`` and the hold integrals come from one
matrix exponential of an augmented matrix (Franklin, Powell & Workman, *Digital Control
of Dynamic Systems*, 3rd ed., sections 6.3-6.4).  The discrete system is applied with
:func:`mmtool.lti.lfilter.lfilter` (the compiled O(N) recursion of :func:`scipy.signal.lfilter`,
the same arithmetic), so 10^6 samples take milliseconds; no N x N matrix is ever formed.

Numerical structure: orders 1-2 run as one direct-form filter.  From order 3 on, a
direct-form polynomial with poles clustered near ``z = 1`` loses about
``log10(1 / prod |lambda_i dt|)`` digits, so systems with distinct poles run in parallel
(modal) form, one first-order recursion per real pole or conjugate pair with the exact
discrete pole ``exp(lambda dt)`` (after balancing the state).  Repeated or nearly repeated
poles (ill-conditioned eigenvectors) fall back to the direct form, whose relative accuracy
is then about ``1e-16 / prod |lambda_i dt|``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import DataError, OptionError
from ..lti.hold import zoh
from ..lti.lfilter import compiled, lfilter, lfilter_sections
from ..lti.blas import one_blas_thread

__all__ = ["INTERSAMPLE", "DiscreteFilter", "apply_bank", "check_intersample", "discretize_ss",
           "discretize_tf", "lsim_ct"]

#: Valid intersample assumptions.
INTERSAMPLE = ("zoh", "foh")


def check_intersample(intersample: object, where: str = "intersample") -> str:
    """Return ``intersample`` if it is ``"zoh"`` or ``"foh"``; raise :class:`OptionError` otherwise."""
    if not isinstance(intersample, str) or intersample not in INTERSAMPLE:
        raise OptionError(f"{where}: expected 'zoh' (input held between samples) or 'foh' "
                          f"(input piecewise linear), got {intersample!r}; use one of these")
    return intersample


@dataclass(frozen=True)
class DiscreteFilter:
    """An exact discrete equivalent ``b(z^-1) / a(z^-1)`` of a CT transfer function.

    Attributes
    ----------
    b, a : numpy.ndarray
        Numerator and denominator in powers of ``z^-1`` (``a[0] == 1``), as used by
        :func:`scipy.signal.lfilter`.
    zi_u0 : numpy.ndarray or None
        ``lfilter`` initial condition per unit first input sample, so that the CT state
        is zero at ``t = 0`` under foh (``None`` for zoh, where it is simply zero).
    """

    b: np.ndarray
    a: np.ndarray
    zi_u0: np.ndarray | None = None
    modal: tuple | None = None

    def apply(self, u: np.ndarray) -> np.ndarray:
        """Filter the sample sequence ``u`` (zero CT initial state at ``t = 0``)."""
        if self.modal is not None and u.shape[0]:
            return _apply_modal(self.modal, u)
        if self.zi_u0 is None or len(self.a) == 1 or u.shape[0] == 0:
            return lfilter(self.b, self.a, u)
        y, _ = lfilter(self.b, self.a, u, zi=self.zi_u0 * u[0])
        return y


def apply_bank(filters, u: np.ndarray, which=None) -> list[np.ndarray]:
    """Apply several filters that share their poles (one :func:`discretize_ss` call) to ``u``.

    Parameters
    ----------
    filters : sequence of DiscreteFilter
        From one :func:`discretize_ss` call.
    u : numpy.ndarray, shape (N,)
        Input samples.
    which : sequence of int, optional
        Indices of the filters to apply (default all), in the order returned.

    Returns
    -------
    list of numpy.ndarray

    In parallel (modal) form each section's all-pole part ``1/a_s`` runs once for all
    outputs, followed by the outputs' short FIR numerators; otherwise the filters run one by
    one.  Same result as ``[filters[i].apply(u) for i in which]`` up to round-off.
    """
    idx = list(range(len(filters))) if which is None else list(which)
    sel = [filters[i] for i in idx]
    if not sel or u.shape[0] == 0 or any(f.modal is None for f in sel) or len(sel) == 1:
        return [f.apply(u) for f in sel]
    ref = sel[0].modal[1]
    if any(len(f.modal[1]) != len(ref) or any(not np.array_equal(sa[1], sb[1]) for sa, sb in
                                              zip(f.modal[1], ref)) for f in sel):
        return [f.apply(u) for f in sel]
    N = u.shape[0]
    need_free = u[0] != 0 and any(sec[2] is not None for f in sel for sec in f.modal[1])
    delta = None
    if need_free:
        delta = np.zeros(N)
        delta[0] = 1.0
    S = len(ref)
    ones, dens = [[1.0]] * S, [a for _, a, _ in ref]
    X = np.empty((2 * S if need_free else S, N))
    lfilter_sections(ones, dens, u, out=X[:S])  # rows 0..S-1: each section's 1/a_s on u, once
    if need_free:  # rows S..2S-1: on the unit impulse (the free response, foh)
        lfilter_sections(ones, dens, delta, out=X[S:])
    # per output its terms (row of W or H, lag, coefficient) in the order they are added
    rows, lags, coefs, starts = [], [], [], [0]
    for f in sel:
        for s, (b, _, zi) in enumerate(f.modal[1]):
            for lag in range(1, b.size):  # b[0] == 0 for every section
                if b[lag] != 0.0:
                    rows.append(s)
                    lags.append(lag)
                    coefs.append(b[lag])
            if zi is not None and need_free:
                for lag in range(zi.size):
                    if zi[lag] != 0.0:
                        rows.append(S + s)
                        lags.append(lag)
                        coefs.append(zi[lag] * u[0])
        starts.append(len(rows))
    d = np.array([f.modal[0] for f in sel], dtype=float)
    Y = np.empty((len(sel), N))
    compiled(_fir_sum)(np.ascontiguousarray(u, dtype=float), d, X, np.array(rows, dtype=np.int64),
                       np.array(lags, dtype=np.int64), np.array(coefs, dtype=float),
                       np.array(starts, dtype=np.int64), Y)
    return list(Y)


def _fir_sum(u, d, X, rows, lags, coefs, starts, Y):
    """``Y[j, k] = d[j] u[k] + sum_t coefs[t] X[rows[t], k - lags[t]]`` over output ``j``'s terms
    ``t = starts[j] .. starts[j + 1] - 1`` (terms with ``k < lags[t]`` are absent), added one by
    one in that order: the operations of one ``y[lag:] += c * x[:N - lag]`` per term, fused
    over blocks of samples that stay in the cache (the same bits)."""
    N = u.shape[0]
    for j in range(Y.shape[0]):
        y = Y[j]
        dj = d[j]
        for k in range(N):
            y[k] = dj * u[k]
        for k0 in range(0, N, 4096):
            k1 = min(k0 + 4096, N)
            for t in range(starts[j], starts[j + 1]):
                c, lag = coefs[t], lags[t]
                lo = max(k0, lag)
                if lo >= k1:
                    continue
                ys = y[lo:k1]
                xs = X[rows[t], lo - lag:k1 - lag]
                for i in range(ys.shape[0]):
                    ys[i] = ys[i] + c * xs[i]


def _apply_modal(modal: tuple, u: np.ndarray) -> np.ndarray:
    """Parallel form: ``y = d u + sum_s lfilter(b_s, a_s, u)`` over real first/second-order
    sections (one per real pole / conjugate pair), each with its exact discrete poles."""
    d, sections = modal
    y = d * u
    for b, a, zi in sections:
        if zi is None:
            y = y + lfilter(b, a, u)
        else:
            y = y + lfilter(b, a, u, zi=zi * u[0])[0]
    return y


def _modal_form(A: np.ndarray, dt: float, Gam: np.ndarray, G1: np.ndarray, C: np.ndarray,
                Dp: np.ndarray, foh: bool):
    """Modal data per output row, or None when ``A`` is not safely diagonalisable.

    Direct-form polynomials lose digits when many poles cluster near ``z = 1`` (fast sampling,
    order >= 3); the parallel form keeps each pole exact (``exp(lambda dt)``).  Used only when
    the eigenvector matrix is well conditioned (distinct, separated poles)."""
    # balance first (a companion matrix has Vandermonde eigenvectors: cond ~ |lambda|^(n-1))
    Ab, (T, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    lam, Vb = np.linalg.eig(Ab)
    if not np.all(np.isfinite(lam)) or np.linalg.cond(Vb) > 1e6:
        return None
    V = T[:, None] * Vb                    # diag(T) Vb: eigenvectors of A
    Vi = np.linalg.inv(Vb) / T[None, :]    # Vb^-1 diag(T)^-1
    # keep one of each conjugate pair (weight 2) and the real poles (weight 1)
    keep, wts = [], []
    used = np.zeros(lam.size, bool)
    for i in range(lam.size):
        if used[i]:
            continue
        used[i] = True
        if abs(lam[i].imag) <= 1e-12 * max(abs(lam[i]), 1e-300):
            keep.append(i)
            wts.append(1.0)
            continue
        j = [k for k in range(lam.size) if not used[k] and abs(lam[k] - np.conj(lam[i])) <= 1e-9 * abs(lam[i])]
        if not j:
            return None
        used[j[0]] = True
        keep.append(i)
        wts.append(2.0)
    keep = np.array(keep)
    poles = np.exp(lam[keep] * dt)
    g = (Vi @ Gam)[keep, 0]
    x0 = (Vi @ (-G1))[keep, 0] if foh else None
    out = []
    for ci, di in zip(C, Dp):
        cm = (ci @ V)[keep]
        sections = []
        for q, w in enumerate(wts):
            p, cg = poles[q], cm[q] * g[q]
            if w == 1.0:  # real pole: c g z^-1 / (1 - p z^-1)
                b = np.array([0.0, cg.real])
                a = np.array([1.0, -p.real])
                zi = np.array([(cm[q] * x0[q]).real]) if foh else None
            else:  # pair: 2 Re(c g z^-1 / (1 - p z^-1))
                b = np.array([0.0, 2 * cg.real, -2 * (cg * np.conj(p)).real])
                a = np.array([1.0, -2 * p.real, abs(p) ** 2])
                zi = None
                if foh:
                    f0, f1 = 2 * (cm[q] * x0[q]).real, 2 * (cm[q] * p * x0[q]).real
                    zi = np.array([f0, f1 + a[1] * f0])
            sections.append((b, a, zi))
        out.append((float(di), sections))
    return out


def _hold_matrices(A: np.ndarray, B: np.ndarray, dt: float, intersample: str):
    """``Phi, Gamma0, Gamma1`` of ``x[k+1] = Phi x[k] + Gamma0 u[k] + Gamma1 (u[k+1] - u[k])``.

    ``Gamma1`` is zero for zoh.  One matrix exponential of the augmented system
    ``[x; u; du]' = [[A, B, 0], [0, 0, 1], [0, 0, 0]] [x; u; du]`` over ``dt`` with
    ``du = (u[k+1] - u[k]) / dt`` gives all three exactly.
    """
    n = A.shape[0]
    if intersample == "zoh":
        Phi, Gam = zoh(A, B, dt)
        return Phi, Gam, np.zeros((n, 1))
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A * dt
    M[:n, n:n + 1] = B * dt
    M[n, n + 1] = 1.0  # u' = du (du scaled by dt: the block is [0 0 1] * dt with du*dt = delta u)
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:n + 1], E[:n, n + 1:n + 2]


def _siso_ss(A, B, C, D) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Single-input ``(A, B, C, D)`` as float arrays: ``A`` (n, n), ``B`` (n, 1), ``C`` (p, n), ``D`` (p,)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    return (A, np.asarray(B, dtype=float).reshape(n, 1), np.atleast_2d(np.asarray(C, dtype=float)).reshape(-1, n),
            np.asarray(D, dtype=float).reshape(-1))


def discretize_ss(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float,
                  intersample: str = "zoh") -> list[DiscreteFilter]:
    """Exact discrete filters of a single-input CT state-space system, one per output row.

    Parameters
    ----------
    A : (n, n) array
        CT state matrix [1/s].
    B : (n, 1) array
        CT input matrix.
    C : (p, n) array
        Output rows; all outputs share the denominator ``det(zI - expm(A dt))``.
    D : (p,) array
        Direct feedthrough per output.
    dt : float
        Sample period [s].
    intersample : {"zoh", "foh"}
        Input behaviour between samples.

    Returns
    -------
    list of DiscreteFilter
        One filter per row of ``C``.

    Notes
    -----
    With ``x[k+1] = Phi x[k] + G0 u[k] + G1 (u[k+1] - u[k])`` and the state
    ``xi[k] = x[k] - G1 u[k]`` the recursion is proper:
    ``xi[k+1] = Phi xi[k] + (G0 + (Phi - I) G1) u[k]``, ``y[k] = C xi[k] + (C G1 + D) u[k]``.
    Its transfer function numerator follows from the Markov parameters
    ``h0 = C G1 + D``, ``h_k = C Phi^(k-1) Gam``: ``b = (a * h)[0..n]``.  Zero CT state at
    ``t = 0`` is ``xi[0] = -G1 u[0]``, whose free response ``C Phi^k xi[0]`` is realised as an
    ``lfilter`` initial condition.
    """
    check_intersample(intersample)
    A, B, C, D = _siso_ss(A, B, C, D)
    n = A.shape[0]
    if n == 0:
        return [DiscreteFilter(np.array([d]), np.array([1.0])) for d in D]
    Phi, G0, G1 = _hold_matrices(A, B, dt, intersample)
    Gam = G0 + (Phi - np.eye(n)) @ G1
    # denominator: characteristic polynomial of Phi, from the exact eigenvalues exp(lambda dt)
    a = np.real(np.poly(np.exp(np.linalg.eigvals(A) * dt)))
    # Markov parameters of (Phi, Gam, C) up to n, and free responses C Phi^k (-G1)
    K = np.empty((n, n + 1))           # columns: Phi^(k) Gam, k = 0..n-1 ; then free (-G1)
    F = np.empty((n, n))               # columns: Phi^k (-G1), k = 0..n-1
    v = Gam[:, 0].copy()
    w = -G1[:, 0].copy()
    for k in range(n):
        K[:, k] = v
        F[:, k] = w
        v = Phi @ v
        w = Phi @ w
    out = []
    modal = None
    if n >= 3:
        modal = _modal_form(A, dt, Gam, G1, C, C @ G1[:, 0] + D, intersample == "foh")
    for row, (ci, di) in enumerate(zip(C, D)):
        h = np.empty(n + 1)
        h[0] = ci @ G1[:, 0] + di
        h[1:] = ci @ K[:, :n]
        b = np.convolve(a, h)[: n + 1]
        zi = None
        if intersample == "foh":
            g = ci @ F                     # free response g_k, k = 0..n-1
            zi = np.convolve(a, g)[:n]     # lfilter state giving that free response
        out.append(DiscreteFilter(b, a, zi, None if modal is None else modal[row]))
    return out


def _tf_arrays(num, den, where: str = "lsim_ct"):
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if num.ndim != 1 or den.ndim != 1:
        raise DataError(f"{where}: num and den must be 1-D coefficient arrays (descending powers of s), "
                        f"got shapes {num.shape} and {den.shape}")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise DataError(f"{where}: num/den contain non-finite coefficients ({num}, {den}); "
                        f"pass a finite transfer function")
    nz = np.flatnonzero(den)
    if nz.size == 0:
        raise DataError(f"{where}: den is all zeros; pass a nonzero denominator")
    den = den[nz[0]:]
    nzn = np.flatnonzero(num)
    num = num[nzn[0]:] if nzn.size else np.zeros(1)
    if num.size > den.size:
        raise DataError(f"{where}: improper transfer function (numerator degree {num.size - 1} > "
                        f"denominator degree {den.size - 1}); a sampled simulation needs deg num <= deg den")
    return num, den


def discretize_tf(num, den, dt: float, *, intersample: str = "zoh") -> DiscreteFilter:
    """Exact discrete equivalent of the CT transfer function ``num(s)/den(s)``.

    Parameters
    ----------
    num, den : array_like
        Coefficients in descending powers of ``s`` (``deg num <= deg den``).
    dt : float
        Sample period [s].
    intersample : {"zoh", "foh"}
        Input behaviour between samples.

    Returns
    -------
    DiscreteFilter
    """
    check_intersample(intersample)
    num, den = _tf_arrays(num, den, "discretize_tf")
    num = num / den[0]
    den = den / den[0]
    n = den.size - 1
    if n == 0:
        return DiscreteFilter(np.array([num[0]]), np.array([1.0]))
    nump = np.zeros(n + 1)
    nump[n + 1 - num.size:] = num
    d = nump[0]
    # controllable canonical form, states [z, z', ..., z^(n-1)], z = u / den
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = (nump[:0:-1] - d * den[:0:-1])[None, :]
    return discretize_ss(A, B, C, np.array([d]), dt, intersample)[0]


def lsim_ct(num, den, u, dt: float, *, intersample: str = "zoh") -> np.ndarray:
    """Simulate ``num(s)/den(s)`` exactly at the samples of ``u`` (zero initial state).

    Parameters
    ----------
    num, den : array_like
        CT transfer function, coefficients in descending powers of ``s``.
    u : array_like, shape (N,)
        Input samples at ``t = k dt``.
    dt : float
        Sample period [s], > 0.
    intersample : {"zoh", "foh"}, keyword-only
        Input behaviour between samples (see module docstring).

    Returns
    -------
    numpy.ndarray, shape (N,)
        Output samples ``y(k dt)``; the CT state is zero at ``t = 0``.

    Examples
    --------
    >>> import numpy as np
    >>> y = lsim_ct([1.0], [1.0, 1.0], np.ones(3), 1.0)
    >>> bool(np.allclose(y, [0.0, 1 - np.exp(-1), 1 - np.exp(-2)]))
    True
    """
    check_intersample(intersample)
    if not (isinstance(dt, (int, float, np.floating)) and np.isfinite(dt) and dt > 0):
        raise DataError(f"lsim_ct: dt must be a finite sample period > 0 s, got {dt!r}")
    u = np.asarray(u, dtype=float)
    if u.ndim != 1:
        raise DataError(f"lsim_ct: u must be 1-D (one input), got shape {u.shape}")
    with one_blas_thread():  # the expm of a tiny matrix (mmtool.lti.blas)
        filt = discretize_tf(num, den, float(dt), intersample=intersample)
    return filt.apply(u)
