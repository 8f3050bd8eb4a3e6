"""Fixed-structure H-infinity synthesis: the multistart nonsmooth optimizer ``hinfstruct``.

A :class:`~mmtool.architectures.controller.Controller` is a sum of tunable
:mod:`~mmtool.architectures.blocks`, each placed from
some measurements ``y`` to some controls ``u``.  A
:class:`~mmtool.tuning.generalized.GeneralizedPlant` ``P`` has inputs ``[w; u]`` and outputs
``[z; y]``; the controller closes ``u = K y`` (lower LFT) and :func:`hinfstruct` minimizes the worst case over
several plants of ``||T_zw||_inf`` subject to closed-loop stability with a
margin (spectral abscissa ``<= abscissa_max``).

Method
------
Apkarian & Noll (2006) minimize the nonsmooth function
``f(theta) = max_i ||T_zw,i(theta)||_inf`` directly.  Here the same function is
minimized by BFGS with a weak-Wolfe line search, which Lewis & Overton show to
work on nonsmooth, locally Lipschitz functions (the method of HIFOO):

* ``f`` is evaluated exactly (SLICOT AB13DD, :func:`~mmtool.tuning.hinfnorm.hinf_norm`),
  which also gives the peak frequency ``w*``; a line-search trial whose lower bound
  (``sigma_max`` of every plant at its latest peak frequency) already fails the
  sufficient-decrease test is rejected without it;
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
  optimizer runs unconstrained (:mod:`~mmtool.tuning.transform`);
* multistart: the initial values (or ``init``) plus seeded random starts; each start runs BFGS
  (weak-Wolfe line search of at most 12 trial steps) until its relative decrease over 8
  iterations falls below 1e-6 or its line search fails at a kink, then the polish below, then,
  where the polish moved the point and BFGS had been cut short rather than stopped at a kink,
  BFGS and the polish again (at most three polishes);
* polish (the epigraph form of Apkarian & Noll on an adaptive frequency set): from the
  BFGS point, a trust-region SQP linearizes every local peak of ``sigma_max`` within 50 %
  of the worst (found on a modal frequency grid and refined) for every plant, and the
  rightmost closed-loop eigenvalues, solves ``min t + d'Hd/2, f_k + g_k d <= t,
  alpha_i + h_i d <= abscissa_max`` (casadi ``conic`` with DAQP, HiGHS where DAQP fails;
  damped-BFGS Hessian of the Lagrangian) and accepts a step only if the exact AB13DD norm
  decreases and the margin holds (a step that breaks the margin through the curvature of the
  abscissa is re-solved with a second-order correction first).  This settles optima with
  several equal peaks and an active margin, where BFGS alone stalls
  (:mod:`~mmtool.tuning.polish`).

* certified norms: each start's final point is checked by the Hamiltonian at ``f (1 + 1e-6)``
  (:func:`~mmtool.tuning.hinfnorm.certify_norm`); where AB13DD missed the global peak (COMPleib
  DIS5), that plant's norm is certified at every evaluation of the start from then on and the
  descent goes on from the true value;
* balancing: unbounded parameters are tuned in units of the magnitude of their initial value;
  one that starts at 0 in the unit the problem gives it
  (:func:`~mmtool.tuning.problem.parameter_scales`: the closed loop's relative sensitivity to
  it in balanced state coordinates, a power of 2), so the starts and steps do not depend on
  the units of the plant's signals; its random starts try magnitudes of ``10^U(-1.5, 1.5)``
  times that unit;
* effort: ``starts=0`` and ``restarts=-1`` choose the starts and the rounds of restarts (while
  the starts disagree) from the problem's size (:func:`problem_work`).

The returned ``gamma`` is recomputed on a closed loop rebuilt in numpy from
:meth:`Controller.to_ss` (independent of the casadi expressions), by AB13DD certified by the
Hamiltonian (``gamma_ab13dd`` keeps AB13DD's alone).  ``docs/tuning.md`` section 3.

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

from ..architectures.controller import Controller
from ..errors import OptionError, UnstableError
from ..progress import report
from .derivatives import abscissa_grad, sigma_max_at, sigma_max_grad
from .generalized import GeneralizedPlant, closed_loop_norm, with_ny
from .hinfnorm import certify_norm, norm_of, spectral_abscissa
from .polish import minimax_sqp
from .problem import ClosedLoopProblem, parameter_scales
from .transform import BoundedTransform

#: The problem type's former name here (tests and older callers).
_Problem = ClosedLoopProblem

__all__ = ["HinfstructResult", "hinfstruct", "resolve_jobs"]


@dataclass(frozen=True)
class HinfstructResult:
    """Result of :func:`hinfstruct`.

    Attributes
    ----------
    values : dict
        Every parameter's value (tuned and fixed), by name, SI units.
    gamma : float
        Exact worst-case ``||T_zw||_inf`` over the plants on the rebuilt closed loop, certified:
        AB13DD's value confirmed (or, where AB13DD missed the global peak, raised) by the
        Hamiltonian at ``gamma (1 + 1e-6)`` (:func:`~mmtool.tuning.hinfnorm.certify_norm`);
        meaningful only if ``stable``.
    gammas : tuple of float
        Certified norm per plant.
    gamma_ab13dd : float
        What AB13DD alone gave for the worst plant (a diagnostic: below ``gamma`` where it missed
        the peak).
    certified : bool
        Every plant's norm has its Hamiltonian certificate.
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
    gamma_ab13dd: float
    certified: bool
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
                "gamma_ab13dd": self.gamma_ab13dd, "certified": self.certified,
                "stable": self.stable, "abscissa": self.abscissa, "abscissa_max": self.abscissa_max,
                "margin_met": self.margin_met, "peak_hz": self.peak_hz, "iterations": self.iterations,
                "seconds": self.seconds, "message": self.message, "starts": list(self.starts)}


class _Objective:
    """phase 1: max abscissa; phase 2: max_i gamma_i + mu * max(0, alpha - abscissa_max)."""

    def __init__(self, prob: _Problem, tr: BoundedTransform, abscissa_max: float):
        self.prob, self.tr, self.amax = prob, tr, abscissa_max
        self.mu = 0.0
        self.phase = 1
        self.evals = 0
        self._peaks: list[float] | None = None  # per plant, the peak frequency of the latest exact evaluation
        #: plants whose AB13DD value the Hamiltonian certificate raised at some point of this start:
        #: from then on their norm is certified (and raised) at every evaluation
        self.hard: set[int] = set()

    def norm(self, p: int, mats: list[np.ndarray]) -> tuple[float, float]:
        """``(gamma, peak_w)`` of plant ``p``'s closed loop: AB13DD, certified by the Hamiltonian for a
        plant in :attr:`hard` (where AB13DD was caught missing the global peak)."""
        g, w = norm_of(*mats, 1e-8)
        if p in self.hard and math.isfinite(g):
            try:
                c = certify_norm(*mats, g, w)
                g, w = c.gamma, c.peak_w
            except np.linalg.LinAlgError:
                pass
        return g, w

    def state(self, x: np.ndarray) -> dict[str, Any]:
        v, dv = self.tr.to_v(x)
        self.evals += 1
        res = self.prob.matrices(v)
        # eigenvalues only: the abscissa's gradient is needed in phase 1 and where the margin is
        # violated (:meth:`galpha`), the eigenvectors cost twice the eigenvalues
        alphas = [spectral_abscissa(mats[0]) for mats, _ in res]
        k = int(np.argmax(alphas))
        return {"v": v, "alpha": alphas[k], "alphas": alphas, "k_alpha": k, "res": res, "dv": dv}

    @staticmethod
    def galpha(st: dict[str, Any]) -> np.ndarray:
        """Gradient of the worst plant's spectral abscissa in ``x`` (the others are not used)."""
        mats, jac = st["res"][st["k_alpha"]]
        _, G = abscissa_grad(mats[0])
        full = np.zeros(jac.shape[0])
        full[:G.size] = G.T.ravel()
        return (full @ jac) * st["dv"]

    def __call__(self, x: np.ndarray, bound: float | None = None) -> tuple[float, np.ndarray | None, dict[str, Any]]:
        """``(f, gradient, state)`` at ``x``.

        With ``bound`` (the line search's sufficient-decrease level): where a lower bound of
        ``f`` -- ``sigma_max`` of every plant at its peak frequency of the latest exact
        evaluation, plus the penalty -- already exceeds ``bound``, that lower bound is returned
        with gradient ``None``: the trial step fails the test whatever the exact value, and the
        exact norms (AB13DD, most of an evaluation's cost) are not needed to decide it.
        """
        st = self.state(x)
        if self.phase == 1:
            return st["alpha"], self.galpha(st), st
        if not math.isfinite(st["alpha"]) or st["alpha"] >= -1e-9:
            return math.inf, np.zeros_like(x), st
        pen = self.mu * max(st["alpha"] - self.amax, 0.0)
        if bound is not None and self._peaks is not None:
            lb = -math.inf
            for (mats, _), w in zip(st["res"], self._peaks):
                lb = max(lb, sigma_max_at(mats, w))
                if lb + pen > bound:
                    return lb + pen, None, st
        gams, peaks = [], []
        for p, (mats, _) in enumerate(st["res"]):
            g, w = self.norm(p, mats)
            if not math.isfinite(g):
                return math.inf, np.zeros_like(x), st
            gams.append(g)
            peaks.append(w)
        self._peaks = peaks
        k = int(np.argmax(gams))
        # the subgradient of the worst plant's norm only (the others are not used)
        mats, jac = st["res"][k]
        f, grad = gams[k], (sigma_max_grad(mats, peaks[k])[1] @ jac) * st["dv"]
        st.update(gammas=gams, peak_w=peaks[k])
        viol = st["alpha"] - self.amax
        if viol > 0:
            f = f + self.mu * viol
            grad = grad + self.mu * self.galpha(st)
        return f, grad, st


def _bfgs(fun: Callable, x0: np.ndarray, *, max_iter: int, f_target: float = -math.inf,
          stop: Callable[[float, dict], bool] | None = None, ftol: float = 1e-8,
          line_steps: int = 12):
    """Nonsmooth BFGS with a weak-Wolfe bisection line search (Lewis & Overton 2013).

    Stops on ``f <= f_target``, ``stop(f, state)``, a failed line search, a
    relative decrease below ``ftol`` over 8 iterations, or ``max_iter``.

    The line search tries at most ``line_steps`` step lengths.  At a kink of ``f`` (a
    nonsmooth stationary point along ``d``: two peaks of equal height, or the margin) no step
    satisfies the weak Wolfe conditions, and a search down to the resolution of the step
    (about 40 bisections) spends its evaluations for nothing; 12 trials (steps down to
    ``2^-12`` of the first) find a step wherever ``f`` is smooth on that scale, and where they
    fail, :func:`_solve_one` hands the point to the SQP polish, which resolves kinks
    (measured on the tuning problems and COMPleib: half the evaluations of 40 trials).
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
        for _ in range(line_steps):
            xt = x + t * d
            ft, gt, stt = fun(xt, f + c1 * t * gd)
            if gt is None or not (ft <= f + c1 * t * gd):  # gt None: f(xt) above the level for sure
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
               spread: float = 1.0, ftol: float = 1e-8, jobs: int = 1, restarts: int = 0,
               progress=None) -> HinfstructResult:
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
        (seeded) around them; ``0``: from the problem's size (:func:`auto_starts`: 12 for small
        problems, else 8).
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
    jobs : int, keyword-only
        Worker processes for the starts (``0``: one per CPU; forked, so only where the
        platform forks).  This process works on the starts too, and it forks only where a
        start is slow enough for the parallel run to save more than the fork costs
        (:data:`FORK_COST_S`, :func:`_run_starts`).  The result does not depend on it.
    restarts : int, keyword-only
        Rounds of 4 more starts (half around the best point so far, half fresh) run while the
        starts disagree (fewer than 2 end within 0.1 % of the best, or none
        met the margin); ``-1``: as many
        as the problem's size allows (2 for small problems, 1 for medium, 0 for large:
        :func:`_restart_rounds`).  The result stays a deterministic function of the seed.
    progress : callable, optional
        ``progress("hinfstruct start", k, starts)``: ``k = 0`` before the first start, then
        after every start (:mod:`mmtool.progress`).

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
    plants = [with_ny(p, controller) for p in plants]
    if not plants:
        raise OptionError("plants: give at least one GeneralizedPlant")
    if not isinstance(starts, int) or starts < 0:
        raise OptionError(f"starts={starts}: need at least 1 start (0: chosen from the problem's size)")
    if not isinstance(restarts, int) or restarts < -1:
        raise OptionError(f"restarts={restarts}: give a number of rounds >= 0, or -1 to choose it from the problem")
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
        prob = ClosedLoopProblem(plants, controller, values0)
        v0 = np.array([p.value for p in free], float)
        # balancing: a parameter starting at 0 is tuned in the unit the problem gives it
        tr = BoundedTransform(free, parameter_scales(prob, v0) if np.any(v0 == 0) else None)
        work = problem_work(prob, len(free))
        if starts == 0:
            starts = auto_starts(work)
        rng = np.random.default_rng(seed)
        xstarts = [tr.to_x(v0)] + _fresh_starts(tr, rng, v0, spread, starts - 1)
        best = None
        finals = []
        best_alpha = math.inf
        total = starts
        report(progress, "hinfstruct start", 0, total)
        rounds = _restart_rounds(restarts, work)
        for rnd in range(rounds + 1):
            if rnd > 0:
                if _agree(finals):
                    break
                # the starts disagree (or none met the margin): another round, half around the best
                # point, half fresh
                size = RESTART_MIN
                if best is not None and math.isfinite(best[1]):
                    vb, _ = tr.to_v(best[0])
                    near = size // 2
                    xstarts = [tr.random_x(rng, vb, RESTART_SPREAD, RESTART_SPREAD) for _ in range(near)]
                else:
                    near, xstarts = 0, []
                xstarts += _fresh_starts(tr, rng, v0, spread, size - near)
                total += size
            for out in _run_starts(prob, tr, xstarts, abscissa_max, max_iter, ftol, jobs):
                finals.append(out[1])
                best_alpha = min(best_alpha, out[2]["alpha"])
                if out[1] < (best[1] if best else math.inf):
                    best = out
                report(progress, "hinfstruct start", len(finals), total)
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
    norms = [closed_loop_norm(p, controller, values) for p in plants]  # certified (hinf_norm)
    gammas = tuple(r.gamma for r in norms)
    k = int(np.argmax(gammas))
    alpha = max(r.abscissa for r in norms)
    return HinfstructResult(values=values, gamma=float(gammas[k]), gammas=gammas,
                            gamma_ab13dd=float(max(r.gamma_ab13dd for r in norms)),
                            certified=all(r.certified for r in norms),
                            stable=all(r.stable for r in norms), abscissa=float(alpha),
                            abscissa_max=abscissa_max,
                            margin_met=bool(alpha <= abscissa_max + 1e-6 * abs(abscissa_max)),
                            peak_hz=float(norms[k].peak_hz), iterations=iters,
                            seconds=time.perf_counter() - t0, message=msg, starts=tuple(finals),
                            controller=controller)


def _fresh_starts(tr: BoundedTransform, rng: np.random.Generator, v0: np.ndarray, spread: float,
                  count: int) -> list[np.ndarray]:
    """``count`` random starts around ``v0``; a parameter starting at 0 is drawn at a magnitude of its
    scale times ``10^u``, ``u`` uniform in :data:`ZERO_DECADES`, drawn for each parameter (the gains of
    a problem are known only up to the unit its balancing gives them, so the starts try several
    orders of magnitude and several ratios between the gains: on COMPleib HE5 and DIS2 every start
    at the unit magnitude ended in the same poor local minimum)."""
    if not np.any(v0 == 0):  # every parameter has a magnitude of its own (the warm starts of a tune)
        return [tr.random_x(rng, v0, spread) for _ in range(count)]
    out = []
    for _ in range(count):
        u = rng.uniform(*ZERO_DECADES, size=v0.size)
        out.append(tr.random_x(rng, v0, spread, 10.0 ** u))
    return out


def _agree(finals: Sequence[float]) -> bool:
    """The starts agree: at least :data:`AGREE_STARTS` of them end within :data:`AGREE_TOL` of the best."""
    fin = [f for f in finals if math.isfinite(f)]
    if not fin:
        return False
    b = min(fin)
    return sum(1 for f in fin if f <= b + AGREE_TOL * abs(b) + 1e-300) >= min(AGREE_STARTS, len(finals))


def problem_work(prob: ClosedLoopProblem, n_free: int) -> float:
    """A start's work, from the problem's size: closed-loop states^3 / 1000 x free parameters x plants
    (the norm's cost grows as n^3, the evaluations a start needs with the parameters)."""
    n = sum(s[0][0] for s in prob.shapes)
    return n ** 3 / 1000.0 * max(n_free, 1) * len(prob.shapes)


def auto_starts(work: float) -> int:
    """Starts for a problem of :func:`problem_work` ``work`` (``starts=0``): 12 for small problems, where a
    poor local minimum can catch 8 of 8 starts (COMPleib HE5), else 8."""
    return 12 if work <= SMALL_WORK else 8


def _restart_rounds(restarts: int, work: float) -> int:
    """Rounds of restarts allowed (``restarts < 0``: from the problem's size, :data:`RESTART_WORK`)."""
    if restarts >= 0:
        return restarts
    return 2 if work <= RESTART_WORK else (1 if work <= 4 * RESTART_WORK else 0)


#: Magnitudes (decades, around the balancing's unit) of the random starts of a parameter that starts at 0.
ZERO_DECADES = (-1.5, 1.5)
#: Starts agree when :data:`AGREE_STARTS` of them end within a relative :data:`AGREE_TOL` of the best.
AGREE_TOL = 1e-3
AGREE_STARTS = 2
#: Starts of a round of restarts.
RESTART_MIN = 4
#: Relative spread of the restarts around the best point so far.
RESTART_SPREAD = 0.5
#: Size (closed-loop states^3 / 1000 x free parameters x plants) up to which two rounds of restarts are
#: allowed by default, one round up to 4 times that.
RESTART_WORK = 5.0
#: :func:`problem_work` up to which ``starts=0`` means 12 starts.
SMALL_WORK = 1.0


#: The problem the forked workers of :func:`_run_starts` solve (set in the parent just before
#: the fork, inherited by the children; never pickled).
_WORK: tuple | None = None


def _start(k: int):
    """``_solve_one`` on start ``k`` of :data:`_WORK` with one BLAS thread (as in :func:`hinfstruct`),
    in whichever process of :func:`_run_starts` takes it."""
    from threadpoolctl import threadpool_limits

    prob, tr, xstarts, amax, max_iter, ftol = _WORK
    with threadpool_limits(limits=1):
        x, f, st, iters, msg = _solve_one(prob, tr, xstarts[k], amax, max_iter, ftol)
    return x, f, {"alpha": st["alpha"]}, iters, msg


def _share(counter, results) -> None:
    """A forked worker of :func:`_run_starts`: takes the next start from the shared ``counter`` until
    none is left, puts ``(k, result)`` on ``results``, then ``(None, None)``; an exception is
    put as ``(-1, its text)`` so that the parent raises instead of waiting."""
    import traceback

    try:
        n = len(_WORK[2])
        while True:
            with counter.get_lock():
                k = counter.value
                counter.value += 1
            if k >= n:
                break
            results.put((k, _start(k)))
    except BaseException:  # noqa: BLE001 - reported to the parent, which raises
        results.put((-1, traceback.format_exc(limit=3)))
        return
    results.put((None, None))


def _run_starts(prob: _Problem, tr: BoundedTransform, xstarts: Sequence[np.ndarray], amax: float,
                max_iter: int, ftol: float, jobs: int):
    """``_solve_one`` of every start, in order; shared by this process and ``jobs - 1`` forked ones
    when ``jobs > 1`` and forking pays.

    Every start is a deterministic function of its start point (drawn beforehand from the
    seed), so the results, and the start :func:`hinfstruct` picks (the first best), do not
    depend on ``jobs`` or on which process ran a start.  Whether the parallel run saves more
    than starting the workers costs (:data:`FORK_COST_S`) is judged from the time a start took
    in the last solve of the same size in this process, or, for the first one, from its own
    first start, run alone (a one-parameter rb solve's starts take 20 ms each, and forking made
    it slower).  The starts go to whichever process is free next (a shared counter), the
    calling process included.  Yields ``(x, f, {"alpha": ...}, iterations, message)`` per start.
    """
    global _WORK
    n = len(xstarts)
    key = (sum(s[0][0] for s in prob.shapes), len(prob.free_idx), len(prob.shapes))
    per_start = _START_SECONDS.get(key)
    first = 0
    if per_start is None:
        t0 = time.perf_counter()
        x, f, st, iters, msg = _solve_one(prob, tr, xstarts[0], amax, max_iter, ftol)
        yield x, f, {"alpha": st["alpha"]}, iters, msg
        per_start = _START_SECONDS[key] = time.perf_counter() - t0
        first = 1
    left = n - first
    if left <= 0:
        return
    jobs = min(resolve_jobs(jobs), left)
    if jobs <= 1 or not _can_fork() or per_start * left * (1.0 - 1.0 / jobs) < FORK_COST_S:
        for k in range(first, n):
            t0 = time.perf_counter()
            x, f, st, iters, msg = _solve_one(prob, tr, xstarts[k], amax, max_iter, ftol)
            _START_SECONDS[key] = time.perf_counter() - t0
            yield x, f, {"alpha": st["alpha"]}, iters, msg
        return
    import multiprocessing
    import queue

    ctx = multiprocessing.get_context("fork")
    counter = ctx.Value("i", first)
    results = ctx.Queue()
    _WORK = (prob, tr, list(xstarts), amax, max_iter, ftol)
    procs = [ctx.Process(target=_share, args=(counter, results), daemon=True) for _ in range(jobs - 1)]
    done: dict[int, Any] = {}
    nxt = first
    try:
        for p in procs:
            p.start()
        running = len(procs)

        def drain(block: bool) -> None:
            """Collect the workers' results: all that are there (``block`` False), or at least one."""
            nonlocal running
            while running:
                try:
                    k, out = results.get(timeout=0.5) if block else results.get_nowait()
                except queue.Empty:
                    if not block:
                        return
                    if not any(p.is_alive() for p in procs) and results.empty():
                        raise RuntimeError("hinfstruct: a worker process ended without its results")
                    continue
                if k is None:
                    running -= 1
                elif k == -1:
                    raise RuntimeError(f"hinfstruct: a worker process failed:\n{out}")
                else:
                    done[k] = out
                if block:
                    return

        spent, mine = 0.0, 0
        while True:  # this process takes starts too
            with counter.get_lock():
                k = counter.value
                counter.value += 1
            if k >= n:
                break
            t0 = time.perf_counter()
            done[k] = _start(k)
            spent, mine = spent + time.perf_counter() - t0, mine + 1
            drain(False)
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1
        if mine:
            _START_SECONDS[key] = spent / mine
        while nxt < n:
            if nxt not in done:
                drain(True)
                if nxt not in done and not running:
                    raise RuntimeError(f"hinfstruct: start {nxt} was lost by its worker process")
                continue
            yield done.pop(nxt)
            nxt += 1
    finally:
        _WORK = None
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()


#: What starting worker processes and collecting their results costs [s] (forking the tuning
#: process: 12-18 ms here; set higher to allow for the imbalance of the last round):
#: :func:`_run_starts` forks only where the parallel starts are expected to save more.
FORK_COST_S = 0.15

#: Seconds a start took, by problem size (closed-loop states, free parameters, plants), in the
#: latest solve of that size in this process: the estimate by which :func:`_run_starts` decides
#: on forking before its first start (it only schedules; results do not depend on it).
_START_SECONDS: dict[tuple[int, int, int], float] = {}


def resolve_jobs(jobs: int) -> int:
    """Worker processes for ``jobs`` (``0``: one per CPU available to this process)."""
    import os

    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 0:
        raise OptionError(f"jobs={jobs!r}: give a number of worker processes >= 1, or 0 for one per CPU")
    if jobs == 0:
        try:
            return max(len(os.sched_getaffinity(0)), 1)
        except AttributeError:  # pragma: no cover - not Linux
            return max(os.cpu_count() or 1, 1)
    return jobs


def _can_fork() -> bool:
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


class _nullctx:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def _solve_one(prob: ClosedLoopProblem, tr: BoundedTransform, x0: np.ndarray, amax: float, max_iter: int,
               ftol: float):
    """Phase 1 (abscissa below the margin) then phase 2 (penalized norm), then the certificate;
    returns (x, f, state, iters, msg).

    The start's final point is certified: every plant's AB13DD norm there is checked by the
    Hamiltonian (:func:`~mmtool.tuning.hinfnorm.certify_norm`).  Where the Hamiltonian raises it
    (AB13DD missed the global peak), that plant's norm is certified at every evaluation from
    then on and the descent goes on from the true value (at most :data:`CERTIFY_ROUNDS` times),
    so ``f`` is a certified value.
    """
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
    x, f, st, iters, msg = _descend(obj, prob, tr, x, amax, max_iter, ftol, iters)
    if not math.isfinite(f):
        return x, f, st, iters, msg
    for _ in range(CERTIFY_ROUNDS):
        raised = _uncertified(obj, x)
        if not raised:
            break
        obj.hard |= raised
        obj._peaks = None
        f_ab = f
        f, _, st = obj(x)  # the true (certified) value at the point
        msg = (f"{msg}; AB13DD missed the peak of plant(s) {sorted(raised)}: {f_ab:.6g} certified as "
               f"{f:.6g}, descent goes on")
        xn, fn, stn, iters, msg2 = _descend(obj, prob, tr, x, amax, max_iter, ftol, iters)
        if math.isfinite(fn) and fn < f:
            x, f, st = xn, fn, stn
            msg = f"{msg}: {msg2}"
    return x, f, st, iters, msg


def _uncertified(obj: _Objective, x: np.ndarray) -> set[int]:
    """The plants whose AB13DD norm at ``x`` the Hamiltonian certificate raises (not in ``obj.hard``)."""
    st = obj.state(x)
    out = set()
    for p, (mats, _) in enumerate(st["res"]):
        if p in obj.hard:
            continue
        g, w = norm_of(*mats, 1e-8)
        try:
            if certify_norm(*mats, g, w).raised:
                out.add(p)
        except np.linalg.LinAlgError:
            continue
    return out


def _descend(obj: _Objective, prob: ClosedLoopProblem, tr: BoundedTransform, x: np.ndarray, amax: float,
             max_iter: int, ftol: float, iters: int):
    """Phase 2 from a point that meets the margin: BFGS restarts, then the SQP polish rounds;
    returns (x, f, state, iters, msg) (``f = inf``: the margin was not met)."""
    obj.phase = 2
    msg = ""
    f_prev = math.inf
    for _ in range(6):
        # restart BFGS (fresh inverse Hessian) while it still improves, as HIFOO does;
        # raise the penalty if the margin is violated
        x, f, st, it2, msg = _bfgs(obj, x, max_iter=max(max_iter - iters, 1), ftol=max(ftol, HANDOFF_FTOL))
        iters += it2
        feasible = st["alpha"] <= amax + 1e-7 * abs(amax)
        if not feasible:
            obj.mu *= 10.0
        elif iters >= max_iter or not f < f_prev - 1e-6 * abs(f_prev) or it2 <= 1:
            break
        f_prev = f
    if st["alpha"] > amax + 1e-7 * abs(amax):
        return x, math.inf, st, iters, "margin not met"
    last_bfgs = msg
    # polish: SQP on the active peaks (handles several equal peaks and an active margin); where it
    # moved the point, BFGS again from there (a fresh inverse Hessian in the new region) and the
    # polish again, up to POLISH_ROUNDS polishes, while they improve
    for rnd in range(POLISH_ROUNDS):
        try:
            xs, fs, its = minimax_sqp(prob, tr, x, amax, max(50, max_iter // 4), ftol, hard=frozenset(obj.hard))
        except np.linalg.LinAlgError:  # e.g. a pole met exactly on a grid frequency: keep the BFGS point
            xs, fs, its = x, math.inf, 0
        iters += its
        if not fs < f:
            break
        f_bfgs = f
        obj.phase = 2
        f, _, st = obj(xs)
        x = xs
        msg = f"{msg}; SQP polish {f_bfgs:.6g} -> {fs:.6g} in {its} iterations"
        if rnd == POLISH_ROUNDS - 1 or last_bfgs.startswith("line search failed"):
            # BFGS ended at a kink, which the polish has settled: from the polished point BFGS
            # would stop at the same kink again
            break
        xb, fb, stb, it2, last_bfgs = _bfgs(obj, x, max_iter=max_iter, ftol=ftol)
        iters += it2
        if not (fb < f and stb["alpha"] <= amax + 1e-7 * abs(amax)):
            break
        x, f, st = xb, fb, stb
        msg = f"{msg}; BFGS {fb:.6g}"
    return x, f, st, iters, msg


#: Most times a start's final point is certified, found low and descended from again (:func:`_solve_one`).
CERTIFY_ROUNDS = 3


#: Most SQP polishes of one start (:func:`_solve_one`), with a BFGS run between two: where the
#: first BFGS run was cut short by the hand-off tolerance, the next one goes on from the polished
#: point (HE1, start 0 of 8: 0.154776 after the first run and its polish, 0.153821 after the second).
POLISH_ROUNDS = 3

#: Relative decrease over 8 iterations below which the first BFGS run hands over to the polish
#: (the later runs, between polishes, use ``ftol``): the polish settles the optimum from there
#: in a few iterations where BFGS would crawl on, and a BFGS run that still has a long way to
#: go (HE1) gets its turn after the polish.
HANDOFF_FTOL = 1e-6
