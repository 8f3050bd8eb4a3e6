"""Exact H-infinity norm of a continuous-time LTI system, with its peak frequency.

The reference implementation is SLICOT's ``AB13DD`` (via slycot): the
Bruinsma-Steinbuch / Boyd-Balakrishnan quadratically convergent algorithm on
the Hamiltonian, with the peak frequency.  :func:`hinf_norm_bisection` is an
independent implementation of the Bruinsma-Steinbuch iteration in numpy, used
as a cross-check in the tests and as the fallback when slycot fails.

AB13DD can miss the global peak (it did on COMPleib DIS5, 3 % low at the optimizer's design,
at every tolerance and equilibration setting), and a norm that is too low is the one thing an
H-infinity tool must not report.  :func:`certify_norm` therefore confirms a value ``gamma``
by a second method: the Hamiltonian ``H(gamma (1 + tol))`` (below) has no imaginary-axis
eigenvalue, which proves ``||G||_inf < gamma (1 + tol)``; where it has, ``sigma_max`` at
those frequencies and at the midpoints between them raises ``gamma`` and the check is
repeated (the Boyd-Balakrishnan / Bruinsma-Steinbuch iteration, started from the value being
checked), so the result is always an upper bound confirmed by the Hamiltonian.

Stability is a separate question.  ``AB13DD`` computes the **L-infinity** norm
(the peak of ``sigma_max(G(j w))`` over all real ``w``), which is finite for
any system without poles on the imaginary axis -- also for an unstable one, for
which that number is *not* an H-infinity norm and means nothing as a
performance measure.  :class:`NormResult` therefore carries ``stable`` and the
spectral ``abscissa`` (largest real part of the poles); callers must check
``stable`` before using ``gamma`` as a bound.

References
----------
N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the
H-infinity-norm of a transfer function matrix", Systems & Control Letters 14
(1990) 287-293.
S. Boyd and V. Balakrishnan, "A regularity result for the singular values of a
transfer matrix and a quadratically convergent algorithm for computing its
L-infinity norm", Systems & Control Letters 15 (1990) 1-7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DataError, OptionError
from ..lti.freqresp import StateSpaceResponse, check_abcd

__all__ = ["NormResult", "CertifiedNorm", "certify_norm", "hinf_norm", "hinf_norm_bisection",
           "spectral_abscissa", "as_abcd", "norm_of", "CERTIFY_TOL"]


@dataclass(frozen=True)
class NormResult:
    """Result of :func:`hinf_norm`.

    Attributes
    ----------
    gamma : float
        Peak of the largest singular value of ``G(j w)`` over ``w`` in
        ``[0, inf]`` (L-infinity norm).  It is the H-infinity norm only if
        ``stable``; ``inf`` when a pole lies on the imaginary axis.
    peak_w : float
        Frequency of the peak [rad/s] (``inf`` when the peak is the
        high-frequency limit ``sigma_max(D)``).
    peak_hz : float
        The same in Hz.
    stable : bool
        True if every pole has a negative real part (``abscissa < 0``).
    abscissa : float
        Spectral abscissa ``max Re(eig(A))`` [1/s] (``-inf`` for a static system).
    method : str
        ``"ab13dd"`` (SLICOT) or ``"bisection"`` (this module's fallback).
    certified : bool
        ``gamma`` was confirmed by the Hamiltonian (:func:`certify_norm`): ``||G||_inf <
        gamma (1 + CERTIFY_TOL)``.
    gamma_ab13dd : float
        What AB13DD alone gave (a diagnostic; ``nan`` where it was not used): below ``gamma``
        where AB13DD missed the global peak and the certificate raised it.
    """

    gamma: float
    peak_w: float
    peak_hz: float
    stable: bool
    abscissa: float
    method: str = "ab13dd"
    certified: bool = False
    gamma_ab13dd: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (non-finite floats become ``None`` in :func:`mmtool.io.write_json`)."""
        return {"gamma": self.gamma, "peak_w": self.peak_w, "peak_hz": self.peak_hz,
                "stable": self.stable, "abscissa": self.abscissa, "method": self.method,
                "certified": self.certified, "gamma_ab13dd": self.gamma_ab13dd}


def as_abcd(sys: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space matrices of ``sys`` as float arrays of consistent shapes.

    Parameters
    ----------
    sys : control.StateSpace, control.TransferFunction or tuple (A, B, C, D)
        A continuous-time system.
    """
    if isinstance(sys, (tuple, list)) and len(sys) == 4:
        return check_abcd(*sys)
    import control

    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise DataError(f"cannot compute a norm of a {type(sys).__name__}; pass a control.StateSpace, "
                        "control.TransferFunction or a tuple (A, B, C, D)")
    if not sys.isctime():
        raise DataError(f"system has sample time dt={sys.dt}; hinf_norm handles continuous-time systems only")
    A = np.asarray(sys.A, dtype=float)
    n = A.shape[0]
    return (A.reshape(n, n), np.asarray(sys.B, dtype=float).reshape(n, -1),
            np.asarray(sys.C, dtype=float).reshape(-1, n), np.asarray(sys.D, dtype=float))


def spectral_abscissa(A: Any) -> float:
    """Largest real part of the eigenvalues of ``A`` [1/s]; ``-inf`` for an empty matrix."""
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return -math.inf
    return float(np.max(np.linalg.eigvals(A).real))


def hinf_norm(sys: Any, *, tol: float = 1e-10, equilibrate: bool = True,
              abscissa: float | None = None, certify: bool = True) -> NormResult:
    """Exact H-infinity (L-infinity) norm of a continuous-time system and its peak frequency.

    Parameters
    ----------
    sys : control.StateSpace, control.TransferFunction or tuple (A, B, C, D)
        Continuous-time system (any number of inputs and outputs; ``D`` may be nonzero).
    tol : float, keyword-only
        Relative accuracy of the norm, ``0 <= tol < 1`` (SLICOT AB13DD's ``TOL``).
    equilibrate : bool, keyword-only
        Let AB13DD balance the system first (recommended).
    abscissa : float, optional, keyword-only
        The spectral abscissa of ``A`` [1/s] when the caller has it already (the optimizer's
        inner loop): it is not computed again.
    certify : bool, keyword-only
        Confirm AB13DD's value by the Hamiltonian at ``gamma (1 + CERTIFY_TOL)`` and raise it
        where AB13DD missed the global peak (:func:`certify_norm`; one ``2n x 2n`` eigenvalue
        problem where AB13DD was right).  ``False`` only in inner loops that certify their
        results themselves.

    Returns
    -------
    NormResult
        ``gamma`` is the L-infinity norm; it is the H-infinity norm only if
        ``stable``.  A pole on the imaginary axis gives ``gamma = inf``.

    Notes
    -----
    SLICOT AB13DD (slycot) is used; if it raises (rare, ill-conditioned
    Hamiltonians), :func:`hinf_norm_bisection` is used instead and ``method``
    says so.  With ``certify`` the returned ``gamma`` is AB13DD's confirmed or raised by
    :func:`certify_norm` (``gamma_ab13dd`` keeps AB13DD's); where no certificate can be had
    (an ill-conditioned Hamiltonian), the larger of AB13DD's and the bisection's value with
    ``certified`` False.
    """
    if not (0.0 <= tol < 1.0):
        raise OptionError(f"tol={tol!r}: the relative tolerance must satisfy 0 <= tol < 1; use e.g. 1e-10")
    A, B, C, D = as_abcd(sys)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C))
            and np.all(np.isfinite(D))):
        raise DataError("state-space matrices contain NaN or inf; the norm is undefined")
    alpha = spectral_abscissa(A) if abscissa is None else float(abscissa)
    stable = bool(alpha < 0)
    if m == 0 or p == 0:
        return NormResult(0.0, 0.0, 0.0, stable, alpha)
    if n == 0:
        return NormResult(float(np.linalg.norm(D, 2)), 0.0, 0.0, True, alpha)
    try:
        gamma, w = _ab13dd(A, B, C, D, tol, equilibrate)
    except Exception:  # slycot missing or numerical failure: the numpy implementation
        r = hinf_norm_bisection((A, B, C, D), tol=max(tol, 1e-12))
        return r
    if not certify or not math.isfinite(gamma):
        return NormResult(gamma, w, w / (2 * math.pi), stable, alpha, "ab13dd", False, gamma)
    try:
        c = certify_norm(A, B, C, D, gamma, w)
    except np.linalg.LinAlgError:
        b = hinf_norm_bisection((A, B, C, D), tol=max(tol, 1e-12))
        g2, w2 = (b.gamma, b.peak_w) if b.gamma > gamma else (gamma, w)
        return NormResult(g2, w2, w2 / (2 * math.pi), stable, alpha, "ab13dd", False, gamma)
    return NormResult(c.gamma, c.peak_w, c.peak_w / (2 * math.pi), stable, alpha, "ab13dd", True, gamma)


def _ab13dd(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float,
            equilibrate: bool = True) -> tuple[float, float]:
    """SLICOT AB13DD on float matrices of consistent shapes (``n, m, p >= 1``): ``(gamma, peak_w)``.

    No checks: :func:`hinf_norm` validates; the optimizer's inner loop
    (:mod:`mmtool.tuning.hinfstruct`) builds the matrices itself and calls this directly, as
    :func:`hinf_norm`'s checks cost a fifth of the norm on a 14-state loop.  Raises what
    slycot raises (the caller falls back to :func:`hinf_norm_bisection`).
    """
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "D" if D.any() else "Z"
    gpeak, fpeak = slycot.ab13dd("C", "I", "S" if equilibrate else "N", jobd, n, m, p,
                                 A, _eye(n), B, C, D, tol)
    return float(gpeak), float(fpeak)


_EYES: dict[int, np.ndarray] = {}


def _eye(n: int) -> np.ndarray:
    """A shared read-only ``n x n`` identity (AB13DD's ``E``; slycot copies its inputs)."""
    e = _EYES.get(n)
    if e is None:
        e = np.eye(n)
        e.setflags(write=False)
        _EYES[n] = e
    return e


def norm_of(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float) -> tuple[float, float]:
    """``(gamma, peak_w)`` of consistent float matrices (``n, m, p >= 1``) for the optimizer's inner
    loop: AB13DD (:func:`_ab13dd`), or :func:`hinf_norm_bisection` where it fails; no stability
    check (the caller has the spectral abscissa)."""
    try:
        return _ab13dd(A, B, C, D, tol)
    except Exception:  # numerical failure: the numpy implementation
        r = hinf_norm_bisection((A, B, C, D), tol=max(tol, 1e-12))
        return r.gamma, r.peak_w


def hinf_norm_bisection(sys: Any, *, tol: float = 1e-10, max_iter: int = 100) -> NormResult:
    """L-infinity norm by the Bruinsma-Steinbuch two-step algorithm (numpy implementation).

    Start from a lower bound at test frequencies (0, infinity and the poles'
    natural frequencies); then repeatedly set ``gamma = (1 + 2 tol) gamma_lb``,
    find the imaginary-axis eigenvalues ``j w_i`` of the Hamiltonian
    ``H(gamma)``, evaluate ``sigma_max`` at the midpoints of consecutive
    ``w_i`` and take the largest as the new lower bound, until ``H(gamma)``
    has no imaginary eigenvalue (then ``gamma_lb <= norm < gamma``).

    ``H(gamma) = [[A - B R^-1 D' C, -gamma B R^-1 B'], [gamma C' S^-1 C, -A' + C' D R^-1 B']]``
    with ``R = D'D - gamma^2 I``, ``S = DD' - gamma^2 I`` (Bruinsma & Steinbuch 1990).

    Parameters
    ----------
    sys : control.StateSpace, control.TransferFunction or tuple (A, B, C, D)
        Continuous-time system.
    tol : float, keyword-only
        Relative accuracy.
    max_iter : int, keyword-only
        Maximum number of Hamiltonian eigenvalue problems.
    """
    A, B, C, D = as_abcd(sys)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    alpha = spectral_abscissa(A)
    stable = bool(alpha < 0)
    dnorm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n == 0 or m == 0 or p == 0:
        return NormResult(dnorm, math.inf if n else 0.0, math.inf if n else 0.0, True, alpha, "bisection")
    poles = np.linalg.eigvals(A)
    if np.any(np.abs(poles.real) <= 1e-14 * max(1.0, float(np.max(np.abs(poles))))):
        wpk = float(np.abs(poles[np.argmin(np.abs(poles.real))].imag))
        return NormResult(math.inf, wpk, wpk / (2 * math.pi), stable, alpha, "bisection")
    # test frequencies (Bruinsma-Steinbuch, section 3)
    cand = [0.0]
    for lam in poles:
        if abs(lam.imag) > 0:
            r = abs(lam)
            cand.append(abs(lam.imag) if abs(lam.real) < 1e-3 * r else r)
        else:
            cand.append(abs(lam.real))
    cand = np.array(cand)
    sigma_max = StateSpaceResponse(A, B, C, D).sigma_max
    vals = sigma_max(cand)
    k = int(np.argmax(vals))
    lb, wpk = float(vals[k]), float(cand[k])
    if dnorm > lb:
        lb, wpk = dnorm, math.inf
    if lb == 0.0:
        return NormResult(0.0, 0.0, 0.0, stable, alpha, "bisection")
    eye_m, eye_p = np.eye(m), np.eye(p)
    for _ in range(max_iter):
        g = (1.0 + 2.0 * tol) * lb
        ev = _hamiltonian_eigs(A, B, C, D, g, eye_m, eye_p)
        scale = max(1.0, float(np.max(np.abs(ev))))
        wi = np.sort(ev[(np.abs(ev.real) < 1e-8 * scale) & (ev.imag >= 0)].imag)
        if wi.size < 2:
            if wi.size == 1:  # a tangent crossing: the peak is there
                v = float(sigma_max(wi)[0])
                if v > lb:
                    lb, wpk = v, float(wi[0])
                    continue
            break
        mids = 0.5 * (wi[:-1] + wi[1:])
        vals = sigma_max(mids)
        k = int(np.argmax(vals))
        if vals[k] <= lb * (1.0 + tol):
            break
        lb, wpk = float(vals[k]), float(mids[k])
    return NormResult(lb, wpk, wpk / (2 * math.pi), stable, alpha, "bisection")


#: Relative margin of the Hamiltonian certificate (:func:`certify_norm`): a certified ``gamma``
#: means ``||G||_inf < gamma (1 + CERTIFY_TOL)``, and ``gamma`` itself is ``sigma_max`` at a
#: frequency, a lower bound.
CERTIFY_TOL = 1e-6


@dataclass(frozen=True)
class CertifiedNorm:
    """Result of :func:`certify_norm`.

    Attributes
    ----------
    gamma : float
        ``sigma_max(G(j peak_w))``, within ``tol`` of the norm: ``gamma <= ||G||_inf <
        gamma (1 + tol)``, the upper bound confirmed by the Hamiltonian.
    bound : float
        The certified upper bound ``gamma (1 + tol)``.
    peak_w : float
        Frequency of ``gamma`` [rad/s] (``inf``: the high-frequency limit ``sigma_max(D)``).
    checked : float
        The value that was checked (e.g. AB13DD's).
    raised : bool
        The checked value was too low: the Hamiltonian at ``checked (1 + tol)`` had
        imaginary-axis eigenvalues at which ``sigma_max`` exceeds it.
    hamiltonians : int
        Hamiltonian eigenvalue problems solved.
    tol : float
        The certificate's relative margin.
    """

    gamma: float
    bound: float
    peak_w: float
    checked: float
    raised: bool
    hamiltonians: int
    tol: float

    def to_dict(self) -> dict[str, Any]:
        return {"gamma": self.gamma, "bound": self.bound, "peak_w": self.peak_w, "checked": self.checked,
                "raised": self.raised, "hamiltonians": self.hamiltonians, "tol": self.tol}


def _hamiltonian_eigs(A, B, C, D, g, eye_m, eye_p):
    """Eigenvalues of the Hamiltonian ``H(g)`` of ``G = (A, B, C, D)`` (``g > sigma_max(D)``)."""
    R = D.T @ D - g * g * eye_m
    S = D @ D.T - g * g * eye_p
    RiDt = np.linalg.solve(R, D.T)
    RiBt = np.linalg.solve(R, B.T)
    SiC = np.linalg.solve(S, C)
    H = np.block([[A - B @ (RiDt @ C), -g * (B @ RiBt)],
                  [g * (C.T @ SiC), -A.T + C.T @ (D @ RiBt)]])
    if not np.all(np.isfinite(H)):
        raise np.linalg.LinAlgError("Hamiltonian not finite")
    return np.linalg.eigvals(H)


def certify_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, gamma: float,
                 peak_w: float = math.nan, *, tol: float = CERTIFY_TOL, max_iter: int = 60) -> CertifiedNorm:
    """Confirm ``gamma`` as the L-infinity norm of ``G = (A, B, C, D)`` to ``tol``, raising it where it is low.

    The Hamiltonian ``H(g)`` of :func:`hinf_norm_bisection` has an eigenvalue ``j w`` exactly
    where some singular value of ``G(j w)`` equals ``g``.  With ``g = gamma (1 + tol)``: no
    eigenvalue on the imaginary axis proves ``||G||_inf < g`` (for a stable ``A``; for an
    unstable one the L-infinity norm).  Eigenvalues near the axis (``|Re| <= 1e-3 |lambda|``,
    generous on purpose) are candidates; ``sigma_max`` is evaluated at each candidate's
    frequency and at the midpoints between consecutive ones (Bruinsma-Steinbuch), and where
    it exceeds ``gamma (1 + tol/2)``, ``gamma`` is raised to the largest value found and the
    test repeats (the Boyd-Balakrishnan / Bruinsma-Steinbuch iteration, quadratically
    convergent).  A candidate where ``sigma_max`` stays below is a rounding artefact, not a
    crossing (at a true crossing ``sigma_max >= g``).  The system is balanced first (diagonal
    similarity by powers of 2, which leaves the transfer function exact).

    Parameters
    ----------
    A, B, C, D : ndarray
        Continuous-time system, consistent float matrices (``n, m, p >= 1``), no pole on the
        imaginary axis.
    gamma : float
        The value to check (e.g. AB13DD's norm), >= 0.
    peak_w : float, optional
        Its frequency [rad/s], returned if ``gamma`` is confirmed.
    tol : float, keyword-only
        Relative margin of the certificate (> 0).
    max_iter : int, keyword-only
        Most Hamiltonian eigenvalue problems.

    Returns
    -------
    CertifiedNorm

    Raises
    ------
    numpy.linalg.LinAlgError
        No certificate within ``max_iter`` Hamiltonians, or a singular one (a pole on the axis).
    """
    if not tol > 0:
        raise OptionError(f"tol={tol!r}: the certificate's relative margin must be > 0, e.g. 1e-6")
    import scipy.linalg

    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    D = np.asarray(D, float)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    checked = float(gamma)
    if n == 0 or m == 0 or p == 0:
        d = float(np.linalg.norm(D, 2)) if D.size else 0.0
        g = max(d, checked)
        return CertifiedNorm(g, g * (1 + tol), math.inf, checked, d > checked * (1 + tol / 2), 0, tol)
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A * sc[None, :] / sc[:, None]
    Bb = B / sc[:, None]
    Cb = C * sc[None, :]
    resp = StateSpaceResponse(Ab, Bb, Cb, D)
    dnorm = float(np.linalg.norm(D, 2))
    lb, wpk = checked, peak_w
    if dnorm > lb:
        lb, wpk = dnorm, math.inf
    if lb <= 0.0:  # gamma 0: test at a tiny level (a zero system passes at once)
        lb = max(float(np.max(resp.sigma_max(np.array([0.0, 1.0])))), 1e-300)
        wpk = 0.0
    eye_m, eye_p = np.eye(m), np.eye(p)
    raised = False
    for it in range(1, max_iter + 1):
        g = lb * (1.0 + tol)
        ev = _hamiltonian_eigs(Ab, Bb, Cb, D, g, eye_m, eye_p)
        near = ev[(np.abs(ev.real) <= 1e-3 * np.abs(ev)) & (ev.imag >= 0)]
        if near.size == 0:
            return CertifiedNorm(lb, g, wpk, checked, raised, it, tol)
        wi = np.unique(np.abs(near.imag))
        test = np.concatenate([wi, 0.5 * (wi[:-1] + wi[1:])]) if wi.size > 1 else wi
        vals = resp.sigma_max(test)
        k = int(np.argmax(vals))
        if not math.isfinite(vals[k]):
            raise np.linalg.LinAlgError("a pole on the imaginary axis: no finite norm")
        if vals[k] <= lb * (1.0 + 0.5 * tol):
            return CertifiedNorm(lb, g, wpk, checked, raised, it, tol)
        lb, wpk, raised = float(vals[k]), float(test[k]), True
    raise np.linalg.LinAlgError(f"no Hamiltonian certificate within {max_iter} iterations (last level {lb:.9g})")
