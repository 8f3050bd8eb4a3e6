"""Minimax SQP polish of a fixed-structure H-infinity design.

The epigraph form of Apkarian & Noll on an adaptive frequency set: from a point (the BFGS
result of :func:`~mmtool.tuning.hinfstruct.hinfstruct`), a trust-region SQP linearizes every
local peak of ``sigma_max`` within 50 % of the worst (found on a frequency grid evaluated by
:class:`mmtool.lti.freqresp.StateSpaceResponse`, and refined, :func:`_peaks`) for every plant, and the rightmost
closed-loop eigenvalues, solves ``min t + d'Hd/2, f_k + g_k d <= t, alpha_i + h_i d <=
abscissa_max`` (casadi ``conic`` with DAQP, HiGHS where DAQP fails; damped-BFGS Hessian of
the Lagrangian) and accepts a step only if the exact AB13DD norm decreases and the margin
holds.  This settles optima with several equal peaks, where BFGS alone stalls.  On an active
margin the QP's step ends on the linearized margin, which the curved spectral abscissa then
overshoots by ``O(|d|^2)``; such a step is corrected (the margin rows shifted by the
curvature seen at the trial point, Fletcher's second-order correction) rather than rejected,
as rejecting it would shrink the trust region until the polish stops where it started.

References
----------
P. Apkarian and D. Noll, "Nonsmooth H-infinity synthesis", IEEE Trans.
Automatic Control 51(1), 71-86, 2006.
D. Arnstrom, A. Bemporad and D. Axehill, "A dual active-set solver for embedded quadratic
programming using recursive LDL^T updates", IEEE Trans. Automatic Control 67(8),
4362-4369, 2022 (DAQP).
R. Fletcher, "Second order corrections for non-differentiable optimization", in
Numerical Analysis (Dundee 1981), Lecture Notes in Mathematics 912, Springer, 85-114, 1982.
J. Nocedal and S. J. Wright, "Numerical Optimization", 2nd ed., Springer, 2006, ch. 15
(second-order correction).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..lti.freqresp import StateSpaceResponse
from .derivatives import eig_grads, sigma_max_grad
from .hinfnorm import hinf_norm
from .transform import BoundedTransform

if TYPE_CHECKING:
    from .problem import ClosedLoopProblem

__all__ = ["minimax_sqp"]


def _peaks(mats: list[np.ndarray], w_star: float, rel: float = 0.5, kmax: int = 12) -> list[float]:
    """Frequencies [rad/s] of the local maxima of sigma_max(T(j w)) within ``rel`` of the largest
    (an "enriched" set of active frequencies, Apkarian & Noll 2006), the exact peak ``w_star`` first;
    ``inf`` stands for the high-frequency limit (D term)."""
    A, B, C, D = mats
    resp = StateSpaceResponse(A, B, C, D)
    lam = resp.poles
    mag = np.abs(lam[np.abs(lam) > 0])
    lo = max(float(mag.min()) / 30 if mag.size else 1e-3, 1e-6)
    hi = max(float(mag.max()) * 30 if mag.size else 1e3, 10 * lo)
    ndec = math.log10(hi / lo)
    w = np.unique(np.concatenate([[0.0], np.logspace(math.log10(lo), math.log10(hi), int(40 * ndec) + 2),
                                  np.abs(lam.imag), [w_star] if math.isfinite(w_star) else []]))
    sv = resp.sigma_max(w)
    top = float(sv.max())
    dnorm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    left = np.concatenate([[-math.inf], sv[:-1]])
    right = np.concatenate([sv[1:], [-math.inf]])
    cand = np.flatnonzero((sv >= left) & (sv >= right) & (sv >= (1 - rel) * max(top, dnorm)))
    # zoom in on every candidate at once (21 points, 3 times), one frequency-response call a round
    last = len(w) - 1
    a = np.where(cand > 0, w[np.maximum(cand - 1, 0)], w[cand])
    b = np.where(cand < last, w[np.minimum(cand + 1, last)], w[cand] * 1.1)
    lo_c, hi_c = a.copy(), b.copy()
    wk, sk = w[cand], sv[cand]
    rows_c = np.arange(cand.size)
    for _ in range(3):
        if not cand.size:
            break
        ww = np.linspace(a, b, 21, axis=1)
        ss = resp.sigma_max(ww.ravel()).reshape(ww.shape)
        j = np.argmax(ss, axis=1)
        wk, sk = ww[rows_c, j], ss[rows_c, j]
        a, b = ww[rows_c, np.maximum(j - 1, 0)], ww[rows_c, np.minimum(j + 1, 20)]
    out: list[tuple[float, float, float, float]] = [
        (float(sk[i]), float(wk[i]), float(lo_c[i]), float(hi_c[i])) for i in range(cand.size)]
    if dnorm >= (1 - rel) * max(top, dnorm) and dnorm >= sv[-1] * (1 - 1e-9):
        out.append((dnorm, math.inf, math.inf, math.inf))
    out.sort(reverse=True)
    # one frequency per peak: a grid maximum whose bracket holds a frequency already taken (the
    # exact peak w_star, which is on the grid, or a higher maximum) is that peak again, found
    # to the zoom's resolution only; a second, nearly parallel row for it makes the QP degenerate
    ws = [w_star]
    for sk, wk, lo_i, hi_i in out:
        if math.isinf(wk):
            if not any(math.isinf(x) for x in ws):
                ws.append(wk)
        elif not any(lo_i <= x <= hi_i or abs(wk - x) <= 1e-6 * max(1.0, abs(x)) for x in ws if math.isfinite(x)):
            ws.append(wk)
        if len(ws) >= kmax:
            break
    return ws


class _QP:
    """min 0.5 d'Hd + t  s.t.  f_k + g_k d <= t,  a_i + h_i d <= amax,  |d| <= delta  (casadi conic).

    Solved by DAQP (dual active set for small dense strictly convex QPs, primal tolerance 1e-10),
    with casadi's HiGHS where DAQP reports a failure.  Bounded by iteration limits only (no
    wall-clock limit), so results do not depend on the machine's load.  DAQP is the first
    choice since it is both faster and more accurate on these QPs: on the 50 QPs of three
    starts of the unified tuning it took 0.40 ms a QP against HiGHS's 1.18 ms, and it agreed
    with qpOASES to 1e-15 where HiGHS's solutions differed by up to 7e-5 (HiGHS 1.13's QP
    solver in casadi 3.8 also fails on about 4 % of these QPs: a solve error after claiming
    optimality, "unbounded", cycling to the iteration limit).  The QP's minimizer is unique.
    """

    def __init__(self, n: int, m: int):
        import casadi as ca

        self.n, self.m = n, m
        shapes = {"h": ca.Sparsity.dense(n + 1, n + 1), "a": ca.Sparsity.dense(m, n + 1)}
        highs = ca.conic("minimax_qp", "highs", shapes,
                         {"highs": {"output_flag": False, "log_to_console": False,
                                    "qp_iteration_limit": 2000},
                          "error_on_fail": False})
        if ca.has_conic("daqp"):
            self.solver = ca.conic("minimax_qp_daqp", "daqp", shapes,
                                   {"daqp": {"primal_tol": 1e-10}, "error_on_fail": False})
            self.fallback = highs
        else:  # pragma: no cover - casadi builds without DAQP
            self.solver, self.fallback = highs, None

    def solve(self, Hd, rows, rhs, delta, f0):
        """Step ``d``, model value ``t`` (= f0 + tau), multipliers, success flag.

        ``t`` is shifted by ``f0`` and given the curvature ``eps tau^2 / 2`` (``eps = 0.1 / f0``):
        the objective stays increasing in ``tau`` over the region of interest, so the minimizer
        is unchanged, and the KKT system is regular.
        """
        n, m = self.n, self.m
        f0s = max(abs(f0), 1e-12)
        H = np.zeros((n + 1, n + 1))
        # keep the model Hessian symmetric and well conditioned (eigenvalues within 1e8 of the largest)
        ev, Q = np.linalg.eigh(0.5 * (Hd + Hd.T))
        ev = np.clip(ev, max(ev.max(), 1e-12) * 1e-8, None)
        H[:n, :n] = (Q * ev) @ Q.T
        H[n, n] = 0.1 / f0s
        g = np.zeros(n + 1)
        g[n] = 1.0
        A = np.zeros((m, n + 1))
        uba = np.full(m, 1e20)
        A[:len(rows)] = rows
        uba[:len(rows)] = rhs + f0 * (rows[:, n] != 0)   # peak rows: g d - tau <= f0 - f_k
        lbx = np.concatenate([-delta * np.ones(n), [-10.0 * f0s]])
        ubx = np.concatenate([delta * np.ones(n), [10.0 * f0s]])
        args = dict(h=H, g=g, a=A, lba=np.full(m, -1e20), uba=uba, lbx=lbx, ubx=ubx)
        r = self.solver(**args)
        ok = bool(self.solver.stats().get("success", True))
        if not ok and self.fallback is not None:
            r = self.fallback(**args)
            ok = bool(self.fallback.stats().get("success", True))
        z = np.asarray(r["x"]).ravel()
        lam = np.asarray(r["lam_a"]).ravel()[:len(rows)]
        return z[:n], f0 + z[n], lam, ok


def minimax_sqp(prob: ClosedLoopProblem, tr: BoundedTransform, x: np.ndarray, amax: float, max_iter: int,
                ftol: float, *, hard: frozenset[int] = frozenset()) -> tuple[np.ndarray, float, int]:
    """Trust-region SQP on the active peaks (epigraph form over the enriched frequency set).

    Each iteration linearizes every local peak of every plant within 50 % of the worst one and
    the rightmost closed-loop eigenvalues, solves the QP (casadi conic, DAQP or HiGHS) with a
    damped-BFGS Hessian of the Lagrangian, and accepts the step if the exact worst-case norm
    (AB13DD) decreases with the margin kept (a step that breaks the margin is first re-solved with the
    margin rows corrected for its curvature, up to 3 times).  The plants in ``hard`` (where
    AB13DD was caught missing the global peak) have their norm certified by the Hamiltonian at
    every evaluation (:func:`~mmtool.tuning.hinfnorm.hinf_norm` with ``certify``); the others
    use AB13DD alone, the start's final point being certified by the caller.  Returns (x, f,
    iterations).
    """
    n = x.size
    kpk, keig = 12, 6
    qp = _QP(n, len(prob.shapes) * (kpk + keig))

    def evaluate(x):
        v, dv = tr.to_v(x)
        res = prob.matrices(v)
        f, alpha, per = -math.inf, -math.inf, []
        for p, (mats, jac) in enumerate(res):
            r = hinf_norm(tuple(mats), tol=1e-10, certify=p in hard)
            if not math.isfinite(r.gamma) or not r.stable:
                return None
            f = max(f, r.gamma)
            alpha = max(alpha, r.abscissa)
            per.append((mats, jac, r))
        return {"x": x, "v": v, "dv": dv, "f": f, "alpha": alpha, "per": per}

    def linearize(S):
        rows, rhs, kinds, plant = [], [], [], []
        for p, (mats, jac, r) in enumerate(S["per"]):
            for w in _peaks(mats, r.peak_w, kmax=kpk):
                sk, gv = sigma_max_grad(mats, w)
                rows.append(np.concatenate([(gv @ jac) * S["dv"], [-1.0]]))
                rhs.append(-sk)
                kinds.append(("peak", w))
                plant.append(-1)
            for a, G in eig_grads(mats[0], keig):
                full = np.zeros(jac.shape[0])
                full[:G.size] = G.T.ravel()
                rows.append(np.concatenate([(full @ jac) * S["dv"], [0.0]]))
                rhs.append(amax - a)
                kinds.append(("eig", a))
                plant.append(p)
        return np.array(rows), np.array(rhs), kinds, np.array(plant)

    def corrected(N, d, rows, rhs, eig_of):
        """Margin rows shifted by the curvature seen at the trial point (second-order correction):
        plant p's rows ``alpha_i + h_i d <= amax`` become ``... <= amax - c_p - backoff`` with
        ``c_p = alpha_p(x + d) - max_i (alpha_i + h_i d)``; the small back-off keeps the
        corrected step strictly inside the margin although ``c_p`` changes a little with it."""
        out = rhs.copy()
        for p, (_, _, r) in enumerate(N["per"]):
            mine = eig_of == p
            if mine.any():
                lin = float(np.max(rows[mine, :n] @ d - rhs[mine])) + amax
                out[mine] -= max(r.abscissa - lin, 0.0) + backoff
        return out

    S = evaluate(x)
    if S is None:
        return x, math.inf, 0
    rows, rhs, kinds, eig_of = linearize(S)
    backoff = 1e-9 * abs(amax)
    Hd = np.eye(n)
    delta = 0.5
    it = 0
    for it in range(1, max_iter + 1):
        d, t, lam, ok = qp.solve(Hd, rows, rhs, delta, S["f"])
        pred = S["f"] - t
        if not ok:  # QP solver trouble: restart the Hessian, smaller region
            Hd = np.eye(n)
            delta *= 0.25
            if delta < 1e-8:
                break
            continue
        if not np.all(np.isfinite(d)) or pred <= ftol * abs(S["f"]) * 1e-2:
            if delta < 1e-6 or pred <= 0:
                break
            delta *= 0.25
            continue
        N = evaluate(S["x"] + d)
        for _ in range(3):
            # the QP's step ends on the linearized margin, which the curved alpha(x) then
            # overshoots by O(|d|^2): correct the margin rows by that curvature and re-solve
            # (Fletcher's second-order correction) instead of shrinking the trust region,
            # which would stall on an active margin
            if N is None or N["alpha"] <= amax:
                break
            d2, t2, lam2, ok2 = qp.solve(Hd, rows, corrected(N, d, rows, rhs, eig_of), delta, S["f"])
            if not ok2 or not np.all(np.isfinite(d2)):
                break
            d, t, lam = d2, t2, lam2
            N = evaluate(S["x"] + d)
        if N is None or N["alpha"] > amax:
            delta = 0.25 * float(np.max(np.abs(d)))
            if delta < 1e-10:
                break
            continue
        actual = S["f"] - N["f"]
        rho = actual / max(S["f"] - t, 1e-300)
        if rho < 0.1:
            delta = 0.25 * float(np.max(np.abs(d)))
            if delta < 1e-10:
                break
            continue
        # accepted: damped BFGS on the Lagrangian gradient (multipliers of this QP)
        rows_n, rhs_n, kinds_n, eig_of_n = linearize(N)
        gL_old = lam @ rows[:, :n]
        gL_new = _lagr_grad(lam, kinds, rows_n, kinds_n, n)
        s_, y_ = d, gL_new - gL_old
        Bs = Hd @ s_
        sBs = float(s_ @ Bs)
        sy = float(s_ @ y_)
        if sBs > 0:
            th = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
            r_ = th * y_ + (1 - th) * Bs
            Hd = Hd - np.outer(Bs, Bs) / sBs + np.outer(r_, r_) / max(float(s_ @ r_), 1e-300)
        if rho > 0.75 and np.max(np.abs(d)) > 0.9 * delta:
            delta *= 2.0
        improved = actual
        S, rows, rhs, kinds, eig_of = N, rows_n, rhs_n, kinds_n, eig_of_n
        if improved <= ftol * abs(S["f"]) and it > 3:
            break
    return S["x"], S["f"], it


def _lagr_grad(lam, kinds, rows_n, kinds_n, n):
    """Sum of multiplier-weighted gradients at the new point, matching each active constraint to the
    nearest new peak (log frequency) or eigenvalue of the same kind."""
    g = np.zeros(n)
    for l, (kind, val) in zip(lam, kinds):
        if l == 0:
            continue
        best, bd = None, math.inf
        for j, (k2, v2) in enumerate(kinds_n):
            if k2 != kind:
                continue
            if kind == "peak":
                dist = 0.0 if (math.isinf(val) and math.isinf(v2)) else (
                    math.inf if math.isinf(val) or math.isinf(v2) else abs(math.log((v2 + 1e-12) / (val + 1e-12))))
            else:
                dist = abs(v2 - val)
            if dist < bd:
                best, bd = j, dist
        if best is not None:
            g += l * rows_n[best, :n]
    return g
