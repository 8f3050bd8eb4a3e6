"""Fixed-structure H-infinity synthesis: generalized plants and the optimizer.

A :class:`~mmtool.architectures.controller.Controller` is a sum of tunable
:mod:`~mmtool.architectures.blocks`, each placed from
some measurements ``y`` to some controls ``u``.  A :class:`GeneralizedPlant`
``P`` has inputs ``[w; u]`` and outputs ``[z; y]``; the controller closes
``u = K y`` (lower LFT) and :func:`hinfstruct` minimizes the worst case over
several plants of ``||T_zw||_inf`` subject to closed-loop stability with a
margin (spectral abscissa ``<= abscissa_max``).

Method
------
Apkarian & Noll (2006) minimize the nonsmooth function
``f(theta) = max_i ||T_zw,i(theta)||_inf`` directly.  Here the same function is
minimized by BFGS with a weak-Wolfe line search, which Lewis & Overton show to
work on nonsmooth, locally Lipschitz functions (the method of HIFOO):

* ``f`` is evaluated exactly (SLICOT AB13DD, :func:`~mmtool.tuning.hinfnorm.hinf_norm`),
  which also gives the peak frequency ``w*``;
* its gradient is that of ``sigma_max(T(j w*))``: ``Re(u1^H dT v1)`` with the
  top singular vectors, chained through the derivatives of the closed-loop
  matrices ``(A_cl, B_cl, C_cl, D_cl)`` with respect to the parameters, which
  casadi forms symbolically from the lower LFT;
* stability with margin: phase 1 minimizes the spectral abscissa from an
  unstable start (gradient ``Re(v_l^H dA v_r / v_l^H v_r)``), phase 2 minimizes
  the exact penalty ``f + mu max(0, alpha - abscissa_max)``, with ``f = inf``
  once the loop is unstable (the line search backs off); ``mu`` is raised if
  the result violates the margin;
* bounds and log scaling by the MINUIT / lmfit variable transformations
  (``sin`` for two-sided bounds, ``sqrt(x^2 + 1) - 1`` for one-sided), so the
  optimizer runs unconstrained;
* multistart: the initial values (or ``init``) plus seeded random starts;
* polish (the epigraph form of Apkarian & Noll on an adaptive frequency set): from the
  BFGS point, a trust-region SQP linearizes every local peak of ``sigma_max`` within 50 %
  of the worst (found on a modal frequency grid and refined) for every plant, and the
  rightmost closed-loop eigenvalues, solves ``min t + d'Hd/2, f_k + g_k d <= t,
  alpha_i + h_i d <= abscissa_max`` (casadi ``conic`` with HiGHS; damped-BFGS Hessian of the
  Lagrangian) and accepts a step only if the exact AB13DD norm decreases.  This settles
  optima with several equal peaks, where BFGS alone stalls.

Unbounded parameters are scaled by the magnitude of their initial value: start values of
the right order of magnitude (e.g. a gain of 1e-4 given as 1e-4, not 0) matter.

The returned ``gamma`` is recomputed with AB13DD on a closed loop rebuilt in
numpy from :meth:`Controller.to_ss` (independent of the casadi expressions).

References
----------
P. Apkarian and D. Noll, "Nonsmooth H-infinity synthesis", IEEE Trans.
Automatic Control 51(1), 71-86, 2006.
A. S. Lewis and M. L. Overton, "Nonsmooth optimization via quasi-Newton
methods", Math. Programming 141, 135-163, 2013.
J. V. Burke, D. Henrion, A. S. Lewis and M. L. Overton, "HIFOO - a MATLAB
package for fixed-order controller design and H-infinity optimization", IFAC
ROCOND 2006.
F. James, "MINUIT Function Minimization and Error Analysis", CERN D506 (bounded
parameter transformations).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import scipy.linalg

from ..errors import ConvergenceError, DataError, OptionError, UnstableError
from ..progress import report
from ..architectures.blocks import StaticGain, is_casadi
from ..architectures.controller import Controller
from ..architectures.params import TunableParam
from .hinfnorm import as_abcd, hinf_norm, spectral_abscissa

__all__ = ["GeneralizedPlant", "HinfstructResult", "hinfstruct", "closed_loop", "closed_loop_norm",
           "SofProblem", "load_sof_problems"]


# --------------------------------------------------------------------------- parameters

class _Transform:
    """Map between the free parameters' values and unconstrained variables ``x``.

    Per parameter: ``log`` works on ``log(value)`` with log bounds; two finite
    bounds: ``v = lo + (hi - lo) (sin x + 1) / 2``; lower only:
    ``v = lo + s (sqrt(x^2 + 1) - 1)``; upper only: ``v = hi - s (sqrt(x^2 + 1) - 1)``
    (MINUIT, with a scale); unbounded: ``v = s x``.  The scale ``s`` is the magnitude of the
    initial value (1 if it is 0) so that ``x`` is of order one: give initial values of the
    right order of magnitude.
    """

    def __init__(self, params: Sequence[TunableParam]):
        self.params = tuple(params)
        n = len(self.params)
        self.log = np.array([p.log for p in self.params], bool)
        lo = np.array([p.lower for p in self.params], float)
        hi = np.array([p.upper for p in self.params], float)
        with np.errstate(divide="ignore"):
            self.lo = np.where(self.log, np.log(np.maximum(lo, 0.0)), lo)
            self.hi = np.where(self.log, np.log(hi), hi)
        self.kind = np.zeros(n, int)  # 0 free, 1 both, 2 lower, 3 upper
        flo, fhi = np.isfinite(self.lo), np.isfinite(self.hi)
        self.kind[flo & fhi] = 1
        self.kind[flo & ~fhi] = 2
        self.kind[~flo & fhi] = 3
        self.scale = np.ones(n)
        for i, p in enumerate(self.params):
            if self.kind[i] in (0, 2, 3) and not p.log and p.value != 0.0:
                self.scale[i] = abs(p.value)

    def to_x(self, v: np.ndarray) -> np.ndarray:
        u = np.where(self.log, np.log(np.maximum(v, 1e-300)), v)
        x = u / self.scale
        k = self.kind
        with np.errstate(invalid="ignore", divide="ignore"):
            both = np.arcsin(np.clip(2 * (u - self.lo) / (self.hi - self.lo) - 1, -1, 1))
            low = np.sqrt(np.maximum(((u - self.lo) / self.scale + 1) ** 2 - 1, 0.0))
            up = np.sqrt(np.maximum(((self.hi - u) / self.scale + 1) ** 2 - 1, 0.0))
        x = np.where(k == 1, both, x)
        x = np.where(k == 2, low, x)
        x = np.where(k == 3, up, x)
        return x

    def to_v(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and d(value)/dx."""
        k = self.kind
        u = x * self.scale
        du = self.scale.copy()
        r = np.sqrt(x * x + 1)
        width = np.where(k == 1, self.hi - self.lo, 0.0)
        u = np.where(k == 1, self.lo + width * (np.sin(x) + 1) / 2, u)
        du = np.where(k == 1, width * np.cos(x) / 2, du)
        u = np.where(k == 2, self.lo + self.scale * (r - 1), u)
        du = np.where(k == 2, self.scale * x / r, du)
        u = np.where(k == 3, self.hi - self.scale * (r - 1), u)
        du = np.where(k == 3, -self.scale * x / r, du)
        v = u.copy()
        if self.log.any():
            v[self.log] = np.exp(np.minimum(u[self.log], 700.0))
        dv = np.where(self.log, v * du, du)
        return v, dv

    def random_x(self, rng: np.random.Generator, v0: np.ndarray, spread: float) -> np.ndarray:
        """A random start around ``v0``: ``spread * N(0, 1)`` decades for log parameters,
        uniform between two bounds closer than 20 such steps, ``v0 + spread * |v0| * N(0, 1)``
        otherwise (``|v0|`` -> 1 if ``v0 = 0``; clipped to the bounds)."""
        x0 = self.to_x(v0)
        x = x0.copy()
        for i, p in enumerate(self.params):
            narrow = self.hi[i] - self.lo[i] <= (20.0 * spread * (math.log(10.0) if p.log else max(abs(v0[i]), 1.0)))
            if self.kind[i] == 1 and narrow:
                x[i] = rng.uniform(-math.pi / 2, math.pi / 2)
            elif p.log:
                u = math.log(v0[i]) + rng.normal() * spread * math.log(10.0)
                u = min(max(u, self.lo[i]), self.hi[i])
                x[i] = _one(self, i, math.exp(u))
            else:
                val = v0[i] + spread * (abs(v0[i]) if v0[i] != 0 else 1.0) * rng.normal()
                val = min(max(val, p.lower), p.upper)
                x[i] = _one(self, i, val)
        return x


def _one(tr: _Transform, i: int, value: float) -> float:
    v = np.array([p.value for p in tr.params], float)
    v[i] = value
    return float(tr.to_x(v)[i])


# --------------------------------------------------------------------------- plant

@dataclass(frozen=True)
class GeneralizedPlant:
    """A generalized plant ``P``: inputs ``[w; u]``, outputs ``[z; y]``.

    Parameters
    ----------
    P : control.StateSpace (or TransferFunction)
        Continuous-time plant with ``nw + nu`` inputs.
    nw : int
        Number of exogenous inputs ``w`` (the first inputs).
    nu : int
        Number of controls ``u`` (the last inputs).
    ny : int, optional
        Number of measurements ``y`` (the last outputs); if omitted it is taken
        from the controller in :func:`hinfstruct`.
    name : str
        Used in messages (e.g. ``"nominal"``, ``"k_env=40 N/mm"``).
    """

    P: Any
    nw: int
    nu: int
    ny: int | None = None
    name: str = ""

    def __post_init__(self) -> None:
        import control

        P = self.P
        if isinstance(P, control.TransferFunction):
            P = control.ss(P)
            object.__setattr__(self, "P", P)
        if not isinstance(P, control.StateSpace):
            raise DataError(f"generalized plant {self.name!r}: P must be a control.StateSpace, "
                            f"got {type(P).__name__}")
        if P.ninputs != self.nw + self.nu:
            raise DataError(f"generalized plant {self.name!r}: P has {P.ninputs} inputs but nw + nu = "
                            f"{self.nw} + {self.nu}; inputs must be [w; u]")
        if self.nw < 1 or self.nu < 1:
            raise DataError(f"generalized plant {self.name!r}: nw={self.nw}, nu={self.nu} must be >= 1")
        if self.ny is not None and not 1 <= self.ny < P.noutputs:
            raise DataError(f"generalized plant {self.name!r}: ny={self.ny} must lie in [1, {P.noutputs - 1}] "
                            "(outputs are [z; y], z non-empty)")

    @property
    def nz(self) -> int:
        """Number of performance outputs (needs ``ny``)."""
        if self.ny is None:
            raise DataError(f"generalized plant {self.name!r}: ny is not set")
        return self.P.noutputs - self.ny

    def partition(self) -> dict[str, np.ndarray]:
        """``A, B1, B2, C1, C2, D11, D12, D21, D22`` as float arrays."""
        A, B, C, D = as_abcd(self.P)
        nw, ny = self.nw, self.ny
        if ny is None:
            raise DataError(f"generalized plant {self.name!r}: ny is not set; give ny or pass the plant "
                            "to hinfstruct with its controller")
        nz = C.shape[0] - ny
        return {"A": A, "B1": B[:, :nw], "B2": B[:, nw:], "C1": C[:nz], "C2": C[nz:],
                "D11": D[:nz, :nw], "D12": D[:nz, nw:], "D21": D[nz:, :nw], "D22": D[nz:, nw:]}


def closed_loop(parts: Mapping[str, Any], K: tuple[Any, Any, Any, Any]) -> tuple[Any, Any, Any, Any]:
    """Lower LFT ``F_l(P, K)``: closed-loop ``(A, B, C, D)`` from ``w`` to ``z``.

    ``u = Ck xk + Dk y``, ``y = C2 x + D21 w + D22 u``; with
    ``E = (I - Dk D22)^-1`` (identity when ``D22 = 0``).  Works with numpy
    arrays and casadi matrices (``K``) alike.
    """
    Ak, Bk, Ck, Dk = K
    A, B1, B2, C1, C2 = parts["A"], parts["B1"], parts["B2"], parts["C1"], parts["C2"]
    D11, D12, D21, D22 = parts["D11"], parts["D12"], parts["D21"], parts["D22"]
    sym = is_casadi(Dk)
    if sym:
        import casadi as ca

        mm, cat_r, cat_c = ca.mtimes, ca.vertcat, ca.horzcat
    else:
        mm = np.dot
        cat_r = lambda *a: np.vstack(a)  # noqa: E731
        cat_c = lambda *a: np.hstack(a)  # noqa: E731
    if np.any(D22):
        nu = Dk.shape[0]
        if sym:
            import casadi as ca

            E = ca.inv(ca.SX.eye(nu) - mm(Dk, D22))
        else:
            E = np.linalg.inv(np.eye(nu) - Dk @ D22)
        EDk = mm(E, Dk)
        ECk = mm(E, Ck)
        Y_x = C2 + mm(D22, mm(EDk, C2))
        Y_k = mm(D22, ECk)
        Y_w = D21 + mm(D22, mm(EDk, D21))
    else:
        EDk, ECk = Dk, Ck
        Y_x, Y_k, Y_w = C2, None, D21
    Acl_11 = A + mm(B2, mm(EDk, C2))
    Acl_12 = mm(B2, ECk)
    Acl_21 = mm(Bk, Y_x)
    Acl_22 = Ak + (mm(Bk, Y_k) if Y_k is not None else 0)
    Acl = cat_r(cat_c(Acl_11, Acl_12), cat_c(Acl_21, Acl_22))
    Bcl = cat_r(B1 + mm(B2, mm(EDk, D21)), mm(Bk, Y_w))
    Ccl = cat_c(C1 + mm(D12, mm(EDk, C2)), mm(D12, ECk))
    Dcl = D11 + mm(D12, mm(EDk, D21))
    return Acl, Bcl, Ccl, Dcl


def closed_loop_norm(plant: GeneralizedPlant, controller: Controller,
                     values: Mapping[str, float] | None = None, *, tol: float = 1e-10):
    """Exact norm (:class:`~mmtool.tuning.hinfnorm.NormResult`) of ``T_zw`` for given parameter values,
    with the closed loop built in numpy."""
    plant = _with_ny(plant, controller)
    Kss = controller.to_ss(values)
    nk = controller.n_states
    K = (np.asarray(Kss.A, float).reshape(nk, nk), np.asarray(Kss.B, float).reshape(nk, controller.ny),
         np.asarray(Kss.C, float).reshape(controller.nu, nk), np.asarray(Kss.D, float))
    return hinf_norm(closed_loop(plant.partition(), K), tol=tol)


def _with_ny(plant: GeneralizedPlant, controller: Controller) -> GeneralizedPlant:
    if plant.nu != controller.nu:
        raise DataError(f"generalized plant {plant.name!r} has nu={plant.nu} controls but the controller "
                        f"drives {controller.nu}")
    if plant.ny is None:
        return replace(plant, ny=controller.ny)
    if plant.ny != controller.ny:
        raise DataError(f"generalized plant {plant.name!r} has ny={plant.ny} measurements but the controller "
                        f"reads {controller.ny}")
    return plant


# --------------------------------------------------------------------------- result

@dataclass(frozen=True)
class HinfstructResult:
    """Result of :func:`hinfstruct`.

    Attributes
    ----------
    values : dict
        Every parameter's value (tuned and fixed), by name, SI units.
    gamma : float
        Exact worst-case ``||T_zw||_inf`` over the plants (AB13DD on the
        rebuilt closed loop); meaningful only if ``stable``.
    gammas : tuple of float
        Exact norm per plant.
    stable : bool
        Every closed loop is stable.
    abscissa : float
        Worst spectral abscissa of the closed loops [1/s].
    abscissa_max : float
        The required margin; ``margin_met`` says if ``abscissa <= abscissa_max``
        (relative tolerance 1e-6).
    peak_hz : float
        Peak frequency of the worst plant [Hz].
    iterations : int
        BFGS iterations of the best start.
    seconds : float
        Wall time of the whole call [s].
    message : str
        How the best start ended.
    starts : tuple of float
        Final objective of every start (``inf`` for a start that never stabilized).
    """

    values: dict[str, float]
    gamma: float
    gammas: tuple[float, ...]
    stable: bool
    abscissa: float
    abscissa_max: float
    margin_met: bool
    peak_hz: float
    iterations: int
    seconds: float
    message: str
    starts: tuple[float, ...]
    controller: Controller = field(repr=False, compare=False)

    def controller_ss(self):
        """The tuned controller as a ``control.StateSpace``."""
        return self.controller.to_ss(self.values)

    def to_dict(self) -> dict[str, Any]:
        return {"values": dict(self.values), "gamma": self.gamma, "gammas": list(self.gammas),
                "stable": self.stable, "abscissa": self.abscissa, "abscissa_max": self.abscissa_max,
                "margin_met": self.margin_met, "peak_hz": self.peak_hz, "iterations": self.iterations,
                "seconds": self.seconds, "message": self.message, "starts": list(self.starts)}


# --------------------------------------------------------------------------- objective

class _Problem:
    """Numerical closed-loop matrices and their parameter derivatives for all plants (casadi)."""

    def __init__(self, plants: Sequence[GeneralizedPlant], controller: Controller,
                 values: Mapping[str, float] | None = None):
        import casadi as ca

        self.controller = controller
        self.free_idx = [k for k, p in enumerate(controller.params) if not p.fixed]
        fixed_values = controller.values(values)
        nf = len(self.free_idx)
        xs = ca.SX.sym("theta", nf)
        th = []
        j = 0
        for k, p in enumerate(controller.params):
            if p.fixed:
                th.append(ca.SX(fixed_values[p.name]))
            else:
                th.append(xs[j])
                j += 1
        theta = ca.vertcat(*th) if th else ca.SX(0, 1)
        K = controller.ss(theta)
        self.plants = plants
        self.parts = [p.partition() for p in plants]
        self.funcs = []
        self.shapes = []
        for parts in self.parts:
            Acl, Bcl, Ccl, Dcl = closed_loop(parts, K)
            mats = [ca.SX(M) for M in (Acl, Bcl, Ccl, Dcl)]
            vec = ca.vertcat(*[ca.vec(M) for M in mats])
            jac = ca.jacobian(vec, xs)
            self.funcs.append(ca.Function("cl", [xs], [vec, jac]))
            self.shapes.append([M.shape for M in mats])

    def matrices(self, v: np.ndarray) -> list[tuple[list[np.ndarray], np.ndarray]]:
        out = []
        for f, shapes in zip(self.funcs, self.shapes):
            vec, jac = f(v)
            vec = np.asarray(vec).ravel()
            jac = np.asarray(jac)
            mats, off = [], 0
            for r, c in shapes:
                mats.append(vec[off:off + r * c].reshape(c, r).T)  # casadi vec is column-major
                off += r * c
            out.append((mats, jac))
        return out


def _vecF(*Gs: np.ndarray) -> np.ndarray:
    """Column-major concatenation (casadi's ``vec`` order)."""
    return np.concatenate([G.T.ravel() for G in Gs])


def _abscissa_grad(A: np.ndarray) -> tuple[float, np.ndarray]:
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    k = int(np.argmax(lam.real))
    l, r = vl[:, k], vr[:, k]
    s = np.vdot(l, r)
    if abs(s) < 1e-300:
        s = 1e-300
    G = np.real(np.outer(np.conj(l), r) / s)
    return float(lam[k].real), G


def _norm_grad(mats: list[np.ndarray]) -> tuple[float, float, np.ndarray | None]:
    """Exact norm, peak frequency [rad/s] and d sigma_max / d(vec of A, B, C, D) at the peak."""
    A, B, C, D = mats
    r = hinf_norm((A, B, C, D), tol=1e-8)
    g, w = r.gamma, r.peak_w
    if not math.isfinite(g):
        return g, w, None
    n = A.shape[0]
    if math.isfinite(w):
        X = np.linalg.solve(1j * w * np.eye(n) - A, B)       # R B
        T = C @ X + D
    else:
        X = None
        T = D.astype(complex)
    U, S, Vh = np.linalg.svd(T)
    u, v = U[:, 0], np.conj(Vh[0])
    GD = np.real(np.outer(np.conj(u), v))
    if X is None:
        return g, w, _vecF(np.zeros_like(A), np.zeros_like(B), np.zeros_like(C), GD)
    a = X @ v                                                # R B v
    bh = np.linalg.solve((1j * w * np.eye(n) - A).T, C.T @ np.conj(u))  # (u^H C R)^T
    GA = np.real(np.outer(bh, a))
    GB = np.real(np.outer(bh, v))
    GC = np.real(np.outer(np.conj(u), a))
    return g, w, _vecF(GA, GB, GC, GD)


class _Objective:
    """phase 1: max abscissa; phase 2: max_i gamma_i + mu * max(0, alpha - abscissa_max)."""

    def __init__(self, prob: _Problem, tr: _Transform, abscissa_max: float):
        self.prob, self.tr, self.amax = prob, tr, abscissa_max
        self.mu = 0.0
        self.phase = 1
        self.evals = 0

    def state(self, x: np.ndarray) -> dict[str, Any]:
        v, dv = self.tr.to_v(x)
        self.evals += 1
        res = self.prob.matrices(v)
        alphas, agrads = [], []
        for mats, jac in res:
            a, G = _abscissa_grad(mats[0])
            nA = mats[0].size
            full = np.zeros(jac.shape[0])
            full[:nA] = G.T.ravel()
            alphas.append(a)
            agrads.append((full @ jac) * dv)
        k = int(np.argmax(alphas))
        st = {"v": v, "alpha": alphas[k], "galpha": agrads[k], "res": res, "dv": dv}
        return st

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray, dict[str, Any]]:
        st = self.state(x)
        if self.phase == 1:
            return st["alpha"], st["galpha"], st
        if not math.isfinite(st["alpha"]) or st["alpha"] >= -1e-9:
            return math.inf, np.zeros_like(x), st
        gams, grads, peaks = [], [], []
        for mats, jac in st["res"]:
            g, w, gv = _norm_grad(mats)
            if gv is None:
                return math.inf, np.zeros_like(x), st
            gams.append(g)
            grads.append((gv @ jac) * st["dv"])
            peaks.append(w)
        k = int(np.argmax(gams))
        f, grad = gams[k], grads[k]
        st.update(gammas=gams, peak_w=peaks[k])
        viol = st["alpha"] - self.amax
        if viol > 0:
            f = f + self.mu * viol
            grad = grad + self.mu * st["galpha"]
        return f, grad, st


def _bfgs(fun: Callable, x0: np.ndarray, *, max_iter: int, f_target: float = -math.inf,
          stop: Callable[[float, dict], bool] | None = None, ftol: float = 1e-8):
    """Nonsmooth BFGS with a weak-Wolfe bisection line search (Lewis & Overton 2013).

    Stops on ``f <= f_target``, ``stop(f, state)``, a failed line search, a
    relative decrease below ``ftol`` over 8 iterations, or ``max_iter``.
    """
    x = np.asarray(x0, float).copy()
    f, g, st = fun(x)
    n = x.size
    H = np.eye(n)
    hist = [f]
    msg = "maximum number of iterations"
    it = 0
    if not math.isfinite(f):
        return x, f, st, 0, "infinite objective at the start"
    c1, c2 = 1e-4, 0.9
    first = True
    for it in range(1, max_iter + 1):
        if f <= f_target or (stop is not None and stop(f, st)):
            msg = "target reached"
            break
        gn = float(np.linalg.norm(g))
        if gn < 1e-14 * max(1.0, abs(f)):
            msg = "zero gradient"
            break
        d = -H @ g
        gd = float(g @ d)
        if gd >= 0:  # H lost positive definiteness numerically: restart
            H = np.eye(n)
            d = -g
            gd = -gn * gn
        # weak Wolfe line search, bisection / doubling
        lo_t, hi_t, t = 0.0, math.inf, 1.0
        if first:
            t = min(1.0, 1.0 / max(gn, 1e-12))
        ok = False
        for _ in range(40):
            xt = x + t * d
            ft, gt, stt = fun(xt)
            if not (ft <= f + c1 * t * gd):
                hi_t = t
            elif not (float(gt @ d) >= c2 * gd):
                lo_t = t
            else:
                ok = True
                break
            t = 0.5 * (lo_t + hi_t) if math.isfinite(hi_t) else 2.0 * lo_t
            if hi_t - lo_t < 1e-14 * max(1.0, lo_t) and math.isfinite(hi_t):
                break
        if not ok:
            if lo_t > 0:  # Armijo holds at lo_t: take it (typical at a kink)
                xt = x + lo_t * d
                ft, gt, stt = fun(xt)
                t = lo_t
                if not ft < f:
                    msg = "line search failed (nonsmooth stationary point)"
                    break
            else:
                msg = "line search failed (nonsmooth stationary point)"
                break
        s = xt - x
        y = gt - g
        x, f, g, st = xt, ft, gt, stt
        sy = float(s @ y)
        if sy > 1e-16 * float(np.linalg.norm(s)) * float(np.linalg.norm(y)) and sy > 0:
            if first:
                H = np.eye(n) * (sy / float(y @ y))
                first = False
            rho = 1.0 / sy
            Hy = H @ y
            H = H - rho * (np.outer(s, Hy) + np.outer(Hy, s)) + (rho * rho * float(y @ Hy) + rho) * np.outer(s, s)
        hist.append(f)
        if len(hist) > 8 and hist[-9] - f <= ftol * max(abs(f), 1e-12):
            msg = "converged (relative decrease < ftol over 8 iterations)"
            break
    return x, f, st, it, msg


def hinfstruct(plants: GeneralizedPlant | Sequence[GeneralizedPlant], controller: Controller, *,
               starts: int = 8, seed: int = 0, abscissa_max: float = -0.05,
               init: Mapping[str, float] | None = None, max_iter: int = 200,
               spread: float = 1.0, ftol: float = 1e-8, progress=None) -> HinfstructResult:
    """Tune a fixed-structure controller: minimize the worst-case ``||T_zw||_inf`` over plants.

    Parameters
    ----------
    plants : GeneralizedPlant or sequence of GeneralizedPlant
        One or several models (worst case over all; same ``nw, nu, ny`` not required,
        only the same controller dimensions).
    controller : Controller
        Tunable structure; its parameters' values are the first start.
    starts : int, keyword-only
        Number of starts: the first from ``init`` / the initial values, the others random
        (seeded) around them.
    seed : int, keyword-only
        Seed of the random starts.
    abscissa_max : float, keyword-only
        Required stability margin: every closed-loop pole has ``Re <= abscissa_max`` [1/s] (< 0).
    init : mapping, optional
        Initial values by parameter name (warm start), overriding the controller's.
    max_iter : int, keyword-only
        BFGS iterations per start and phase.
    spread : float, keyword-only
        Size of the random perturbation of the starts (decades for log parameters,
        relative for the others).
    ftol : float, keyword-only
        Relative decrease over 8 iterations below which a start stops.
    progress : callable, optional
        ``progress(stage, done, total)``, once per start.

    Returns
    -------
    HinfstructResult
        ``gamma`` is the exact worst-case norm of the returned controller.

    Raises
    ------
    UnstableError
        No start found a controller meeting the margin (the message gives the best abscissa).
    OptionError
        Bad options.
    """
    t0 = time.perf_counter()
    if isinstance(plants, GeneralizedPlant):
        plants = [plants]
    plants = [_with_ny(p, controller) for p in plants]
    if not plants:
        raise OptionError("plants: give at least one GeneralizedPlant")
    if starts < 1:
        raise OptionError(f"starts={starts}: need at least 1 start")
    if max_iter < 1:
        raise OptionError(f"max_iter={max_iter}: need at least 1 iteration")
    if not abscissa_max < 0:
        raise OptionError(f"abscissa_max={abscissa_max}: the stability margin must be negative (e.g. -0.05 1/s)")
    values0 = controller.values(init)
    free = [replace(p, value=values0[p.name]) for p in controller.free]
    for p in free:
        if not p.lower <= p.value <= p.upper:
            raise OptionError(f"init: {p.name}={p.value} lies outside its bounds [{p.lower}, {p.upper}]")
    if not free:
        raise OptionError("controller has no free parameter: nothing to tune")
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        threadpool_limits = None
    limiter = threadpool_limits(limits=1) if threadpool_limits is not None else _nullctx()
    with limiter:
        prob = _Problem(plants, controller, values0)
        tr = _Transform(free)
        v0 = np.array([p.value for p in free], float)
        rng = np.random.default_rng(seed)
        xstarts = [tr.to_x(v0)] + [tr.random_x(rng, v0, spread) for _ in range(starts - 1)]
        best = None
        finals = []
        best_alpha = math.inf
        for k, xs in enumerate(xstarts):
            out = _solve_one(prob, tr, xs, abscissa_max, max_iter, ftol)
            finals.append(out[1])
            best_alpha = min(best_alpha, out[2]["alpha"])
            if out[1] < (best[1] if best else math.inf):
                best = out
            report(progress, "hinfstruct start", k + 1, starts)
    if best is None or not math.isfinite(best[1]):
        raise UnstableError(f"no start found a controller with spectral abscissa <= {abscissa_max} "
                            f"({starts} starts, seed {seed}; the best reached {best_alpha:.4g} 1/s); give a "
                            "stabilizing init, more starts, or a smaller margin (modes the controller cannot "
                            "move, e.g. slow weight poles, count too)")
    x, f, st, iters, msg = best
    v, _ = tr.to_v(x)
    values = dict(values0)
    for p, val in zip(free, v):
        values[p.name] = float(val)
    norms = [closed_loop_norm(p, controller, values) for p in plants]
    gammas = tuple(r.gamma for r in norms)
    k = int(np.argmax(gammas))
    alpha = max(r.abscissa for r in norms)
    return HinfstructResult(values=values, gamma=float(gammas[k]), gammas=gammas,
                            stable=all(r.stable for r in norms), abscissa=float(alpha),
                            abscissa_max=abscissa_max,
                            margin_met=bool(alpha <= abscissa_max + 1e-6 * abs(abscissa_max)),
                            peak_hz=float(norms[k].peak_hz), iterations=iters,
                            seconds=time.perf_counter() - t0, message=msg, starts=tuple(finals),
                            controller=controller)


class _nullctx:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def _solve_one(prob: _Problem, tr: _Transform, x0: np.ndarray, amax: float, max_iter: int, ftol: float):
    """Phase 1 (abscissa below the margin) then phase 2 (penalized norm); returns (x, f, state, iters, msg)."""
    obj = _Objective(prob, tr, amax)
    st = obj.state(x0)
    x = x0
    iters = 0
    target = amax - 0.1 * abs(amax) if amax < 0 else amax
    if st["alpha"] > amax:
        obj.phase = 1
        x, a, st, it1, _ = _bfgs(obj, x0, max_iter=max_iter, f_target=target, ftol=1e-10)
        iters += it1
        if not a <= amax:
            return x, math.inf, st, iters, "not stabilized"
    obj.phase = 2
    f0, _, st2 = obj(x)
    if not math.isfinite(f0):
        return x, math.inf, st, iters, "not stabilized"
    obj.mu = 10.0 * max(f0, 1e-12) / abs(amax)
    msg = ""
    f_prev = math.inf
    for _ in range(6):
        # restart BFGS (fresh inverse Hessian) while it still improves, as HIFOO does;
        # raise the penalty if the margin is violated
        x, f, st, it2, msg = _bfgs(obj, x, max_iter=max(max_iter - iters, 1), ftol=ftol)
        iters += it2
        feasible = st["alpha"] <= amax + 1e-7 * abs(amax)
        if not feasible:
            obj.mu *= 10.0
        elif iters >= max_iter or not f < f_prev - 1e-6 * abs(f_prev) or it2 <= 1:
            break
        f_prev = f
    if st["alpha"] > amax + 1e-7 * abs(amax):
        return x, math.inf, st, iters, "margin not met"
    # polish: SQP on the active peaks (handles several equal peaks and an active margin)
    try:
        xs, fs, its = _minimax_sqp(prob, tr, x, amax, max(50, max_iter // 4), ftol)
    except np.linalg.LinAlgError:  # e.g. a pole met exactly on a grid frequency: keep the BFGS point
        xs, fs, its = x, math.inf, 0
    iters += its
    if fs < f:
        f_bfgs = f
        obj.phase = 2
        f, _, st = obj(xs)
        x = xs
        msg = f"{msg}; SQP polish {f_bfgs:.6g} -> {fs:.6g} in {its} iterations"
    return x, f, st, iters, msg


# --------------------------------------------------------------------------- static output feedback problems

_SOF_KEYS = ("A", "B1", "B", "C1", "C", "D11", "D12", "D21")


@dataclass(frozen=True)
class SofProblem:
    """A static-output-feedback H-infinity problem (COMPleib format, see ``sof_compleib.json``).

    ``x' = A x + B1 w + B u``, ``z = C1 x + D11 w + D12 u``, ``y = C x + D21 w (+ D22 u)``,
    ``u = K y`` with ``K`` of shape ``(nu, ny)``.
    """

    name: str
    matrices: Mapping[str, np.ndarray]
    published: Mapping[str, Any]

    @property
    def n(self) -> int:
        return self.matrices["A"].shape[0]

    @property
    def nu(self) -> int:
        return self.matrices["B"].shape[1]

    @property
    def ny(self) -> int:
        return self.matrices["C"].shape[0]

    def plant(self) -> GeneralizedPlant:
        """The generalized plant (inputs ``[w; u]``, outputs ``[z; y]``)."""
        import control

        M = self.matrices
        D22 = M.get("D22", np.zeros((self.ny, self.nu)))
        P = control.ss(M["A"], np.hstack([M["B1"], M["B"]]), np.vstack([M["C1"], M["C"]]),
                       np.block([[M["D11"], M["D12"]], [M["D21"], D22]]))
        return GeneralizedPlant(P, nw=M["B1"].shape[1], nu=self.nu, ny=self.ny, name=self.name)

    def controller(self) -> Controller:
        """A full static gain ``K`` (``nu x ny``, block ``"K"``, starting at zero)."""
        return Controller([(StaticGain("K", self.nu, self.ny), range(self.ny), range(self.nu))],
                          ny=self.ny, nu=self.nu)


def load_sof_problems(data: Mapping[str, Any], *, source: str = "problems file") -> dict[str, SofProblem]:
    """Validate the contents of a ``sof_compleib.json``-style file and return its problems by name.

    Parameters
    ----------
    data : mapping
        The parsed JSON: ``{"problems": {NAME: {"A": [[...]], "B1", "B", "C1", "C", "D11",
        "D12", "D21", optional "D22", optional "published": {...}}}}``.
    source : str
        File name used in error messages.

    Raises
    ------
    DataError
        A missing key, a non-numeric or non-finite entry, or inconsistent shapes (the message
        names the file, the problem and the matrix).
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("problems"), Mapping):
        raise DataError(f"{source}: expected a JSON object with a 'problems' object "
                        "(name -> {A, B1, B, C1, C, D11, D12, D21}); fix the file")
    out: dict[str, SofProblem] = {}
    for name, pr in data["problems"].items():
        where = f"{source}: problem {name!r}"
        if not isinstance(pr, Mapping):
            raise DataError(f"{where}: expected an object of matrices, got {type(pr).__name__}; fix the file")
        missing = [k for k in _SOF_KEYS if k not in pr]
        if missing:
            raise DataError(f"{where}: missing matrices {missing}; each problem needs {list(_SOF_KEYS)}")
        M: dict[str, np.ndarray] = {}
        for k in _SOF_KEYS + (("D22",) if "D22" in pr else ()):
            try:
                arr = np.array(pr[k], dtype=float)
            except (TypeError, ValueError):
                raise DataError(f"{where}: {k} is not a numeric matrix (list of rows of numbers); "
                                "fix the file") from None
            if arr.ndim != 2:
                raise DataError(f"{where}: {k} must be a matrix (list of rows), got {arr.ndim} dimension(s); "
                                "fix the file")
            if not np.all(np.isfinite(arr)):
                raise DataError(f"{where}: {k} contains NaN or inf; fix the file")
            M[k] = arr
        n, nw, nu = M["A"].shape[0], M["B1"].shape[1], M["B"].shape[1]
        nz, ny = M["C1"].shape[0], M["C"].shape[0]
        expect = {"A": (n, n), "B1": (n, nw), "B": (n, nu), "C1": (nz, n), "C": (ny, n),
                  "D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
        for k, arr in M.items():
            if arr.shape != expect[k]:
                raise DataError(f"{where}: {k} has shape {arr.shape}, expected {expect[k]} "
                                f"(n={n}, nw={nw}, nu={nu}, nz={nz}, ny={ny}); fix the file")
        for k, v in (("n", n), ("nu", nu), ("ny", ny)):
            if k in pr and pr[k] != v:
                raise DataError(f"{where}: '{k}' says {pr[k]} but the matrices give {v}; fix the file")
        pub = pr.get("published", {})
        out[str(name)] = SofProblem(str(name), M, dict(pub) if isinstance(pub, Mapping) else {})
    if not out:
        raise DataError(f"{source}: 'problems' is empty; add at least one problem")
    return out


# --------------------------------------------------------------------------- minimax SQP polish

def _sigma_grid(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: np.ndarray,
                modal: tuple | None) -> np.ndarray:
    """sigma_max(T(j w)) on a grid, vectorized through the modal form when it is well conditioned."""
    if modal is not None:
        lam, CV, VB = modal
        R = 1.0 / (1j * w[:, None] - lam[None, :])                  # (G, n)
        T = np.einsum("pn,gn,nm->gpm", CV, R, VB) + D[None]
    else:
        n = A.shape[0]
        T = np.stack([C @ np.linalg.solve(1j * wk * np.eye(n) - A, B) + D for wk in w])
    p, m = T.shape[1:]
    if p == 1 or m == 1:
        return np.sqrt(np.sum(np.abs(T.reshape(len(w), -1)) ** 2, axis=1))
    return np.linalg.svd(T, compute_uv=False)[:, 0]


def _peaks(mats: list[np.ndarray], w_star: float, rel: float = 0.5, kmax: int = 12) -> list[float]:
    """Frequencies [rad/s] of the local maxima of sigma_max(T(j w)) within ``rel`` of the largest
    (an "enriched" set of active frequencies, Apkarian & Noll 2006), the exact peak ``w_star`` first;
    ``inf`` stands for the high-frequency limit (D term)."""
    A, B, C, D = mats
    lam, V = np.linalg.eig(A)
    modal = None
    if np.linalg.cond(V) < 1e8:
        modal = (lam, C @ V, np.linalg.solve(V, B))
    mag = np.abs(lam[np.abs(lam) > 0])
    lo = max(float(mag.min()) / 30 if mag.size else 1e-3, 1e-6)
    hi = max(float(mag.max()) * 30 if mag.size else 1e3, 10 * lo)
    ndec = math.log10(hi / lo)
    w = np.unique(np.concatenate([[0.0], np.logspace(math.log10(lo), math.log10(hi), int(40 * ndec) + 2),
                                  np.abs(lam.imag), [w_star] if math.isfinite(w_star) else []]))
    sv = _sigma_grid(A, B, C, D, w, modal)
    top = float(sv.max())
    dnorm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    cand = []
    for i in range(len(w)):
        left = sv[i - 1] if i > 0 else -math.inf
        right = sv[i + 1] if i + 1 < len(w) else -math.inf
        if sv[i] >= left and sv[i] >= right and sv[i] >= (1 - rel) * max(top, dnorm):
            cand.append(i)
    out: list[tuple[float, float]] = []
    for i in cand:
        a, b = (w[i - 1] if i > 0 else w[i]), (w[i + 1] if i + 1 < len(w) else w[i] * 1.1)
        wk, sk = w[i], sv[i]
        for _ in range(3):  # zoom in twice on 21 points
            ww = np.linspace(a, b, 21)
            ss = _sigma_grid(A, B, C, D, ww, modal)
            j = int(np.argmax(ss))
            wk, sk = ww[j], ss[j]
            a, b = ww[max(j - 1, 0)], ww[min(j + 1, 20)]
        out.append((float(sk), float(wk)))
    if dnorm >= (1 - rel) * max(top, dnorm) and dnorm >= sv[-1] * (1 - 1e-9):
        out.append((dnorm, math.inf))
    out.sort(reverse=True)
    ws = [w_star]
    for sk, wk in out:
        if all(abs(wk - x) > 1e-6 * max(1.0, abs(x)) for x in ws if math.isfinite(x) and math.isfinite(wk)) \
                and not (math.isinf(wk) and any(math.isinf(x) for x in ws)):
            ws.append(wk)
        if len(ws) >= kmax:
            break
    return ws


def _sigma_and_grad(mats: list[np.ndarray], w: float) -> tuple[float, np.ndarray]:
    """sigma_max(T(j w)) and its derivative with respect to vec(A, B, C, D) (casadi order)."""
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
        return float(S[0]), _vecF(np.zeros_like(A), np.zeros_like(B), np.zeros_like(C), GD)
    a = X @ v
    bh = np.linalg.solve(M.T, C.T @ np.conj(u))
    return float(S[0]), _vecF(np.real(np.outer(bh, a)), np.real(np.outer(bh, v)),
                              np.real(np.outer(np.conj(u), a)), GD)


def _eig_grads(A: np.ndarray, k: int = 6) -> list[tuple[float, np.ndarray]]:
    """Real parts of the ``k`` rightmost eigenvalues (one per conjugate pair) and their gradients."""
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


class _QP:
    """min 0.5 d'Hd + t  s.t.  f_k + g_k d <= t,  a_i + h_i d <= amax,  |d| <= delta  (casadi + HiGHS).

    Bounded by an iteration limit only (no wall-clock limit), so results do not depend on the
    machine's load.
    """

    def __init__(self, n: int, m: int):
        import casadi as ca

        self.n, self.m = n, m
        self.solver = ca.conic("minimax_qp", "highs", {"h": ca.Sparsity.dense(n + 1, n + 1),
                                                       "a": ca.Sparsity.dense(m, n + 1)},
                               {"highs": {"output_flag": False, "log_to_console": False,
                                          "qp_iteration_limit": 2000},
                                "error_on_fail": False})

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
        r = self.solver(h=H, g=g, a=A, lba=np.full(m, -1e20), uba=uba, lbx=lbx, ubx=ubx)
        z = np.asarray(r["x"]).ravel()
        lam = np.asarray(r["lam_a"]).ravel()[:len(rows)]
        ok = bool(self.solver.stats().get("success", True))
        return z[:n], f0 + z[n], lam, ok


def _minimax_sqp(prob: _Problem, tr: _Transform, x: np.ndarray, amax: float, max_iter: int,
                 ftol: float) -> tuple[np.ndarray, float, int]:
    """Trust-region SQP on the active peaks (epigraph form over the enriched frequency set).

    Each iteration linearizes every local peak of every plant within 50 % of the worst one and
    the rightmost closed-loop eigenvalues, solves the QP (casadi conic, HiGHS) with a damped-BFGS
    Hessian of the Lagrangian, and accepts the step if the exact worst-case norm (AB13DD)
    decreases with the margin kept.  Returns (x, f, iterations).
    """
    n = x.size
    kpk, keig = 12, 6
    qp = _QP(n, len(prob.funcs) * (kpk + keig))

    def evaluate(x):
        v, dv = tr.to_v(x)
        res = prob.matrices(v)
        f, alpha, per = -math.inf, -math.inf, []
        for mats, jac in res:
            r = hinf_norm(tuple(mats), tol=1e-10)
            if not math.isfinite(r.gamma) or not r.stable:
                return None
            f = max(f, r.gamma)
            alpha = max(alpha, r.abscissa)
            per.append((mats, jac, r))
        return {"x": x, "v": v, "dv": dv, "f": f, "alpha": alpha, "per": per}

    def linearize(S):
        rows, rhs, kinds = [], [], []
        for mats, jac, r in S["per"]:
            for w in _peaks(mats, r.peak_w, kmax=kpk):
                sk, gv = _sigma_and_grad(mats, w)
                rows.append(np.concatenate([(gv @ jac) * S["dv"], [-1.0]]))
                rhs.append(-sk)
                kinds.append(("peak", w))
            for a, G in _eig_grads(mats[0], keig):
                full = np.zeros(jac.shape[0])
                full[:G.size] = G.T.ravel()
                rows.append(np.concatenate([(full @ jac) * S["dv"], [0.0]]))
                rhs.append(amax - a)
                kinds.append(("eig", a))
        return np.array(rows), np.array(rhs), kinds

    S = evaluate(x)
    if S is None:
        return x, math.inf, 0
    rows, rhs, kinds = linearize(S)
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
        rows_n, rhs_n, kinds_n = linearize(N)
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
        S, rows, rhs, kinds = N, rows_n, rhs_n, kinds_n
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
