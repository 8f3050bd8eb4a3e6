"""Input-delay estimation with the SRIVC fit inside: :func:`srivc_delay` (:class:`DelayEstimate`).

Model: ``y = B(s)/A(s) e^(-tau s) u + offset + noise``, ``tau >= 0`` shared by all experiments
(a joint fit over several experiments has one delay).  For a given ``tau`` the model is
identified by SRIVC with the input delayed exactly under the hold
(:mod:`mmtool.sysid.fractional_delay`); the delay minimises the simulation loss of that fit,
``J(tau) = mean((y - x_hat(tau) - offset)^2)``.  This is the delay search of Young's
refined IV methods (P. C. Young, *Recursive Estimation and Time-Series Analysis*, 2nd ed.,
Springer 2011, ch. 8: the time delay of a continuous-time transfer function is found by
minimising the RIVC/SRIVC loss over the delay), here with an exact fractional delay as in
F. Chen, H. Garnier, M. Gilson, "Robust identification of continuous-time models with
arbitrary time-delay from irregularly sampled data", J. Process Control 25 (2015) 19-27.

Search (``dt`` the largest sample period of the experiments)
-------------------------------------------------------------
1. Whole samples ``k = 0 .. k_max`` (``k_max = floor(max_delay / dt)``): ``J`` on a coarse grid
   of step ``h = ceil(k_max / 10)``, then a pattern search around the best point with steps
   ``h/2, h/4, .., 1`` (each SRIVC run started from the best model so far, few iterations).
   A minimum at the top end ``k_max`` is not a minimum in the range: :class:`ConvergenceError`
   (exit 3) saying how to widen it.
2. Below one sample: successive parabolic interpolation of ``J`` on ``[k - 1, k + 1]`` with
   Brent's safeguards (a golden-section step when the parabola is not convex or leaves the
   bracket), to 0.005 sample; the fraction enters through the exact fractional delay of the
   hold (no Pade, no interpolation bias).  ``J`` is smooth there, so 3-5 SRIVC runs suffice.
3. Final SRIVC run at the estimate with the full ``max_iter``.

Standard deviation
------------------
Gauss-Newton at the estimate: the Jacobian of the simulated output with respect to
``[a_1..a_n, b_0..b_m, tau, offsets (drifts)]``, exact sampled sensitivities
``-s^(n-i) B/A^2``, ``s^(m-j)/A`` and ``d/dtau = -s B/A`` (each simulated with the same delayed
hold), ``cov = (J^T J)^-1 S (J^T J)^-1`` with ``S`` from an autoregressive model of the
residuals, the sandwich the other standard deviations use (:mod:`mmtool.sysid.covariance`;
honest under coloured noise).  ``J^T J`` is accumulated per experiment (``N x (p + 3)`` at a
time, never ``N x N``).  Needs
``m < n`` (for ``m = n`` the output jumps with a held input and ``d/dtau`` is not a function):
then ``std`` is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..errors import ConvergenceError, DataError, OptionError
from ..progress import report
from .experiment import Experiment
from .fractional_delay import lsim_delayed
from .offsets import _Prepared
from .srivc import _experiments, _names, srivc
from .srivc_result import SrivcResult

__all__ = ["DelayEstimate", "default_max_delay", "srivc_delay", "check_delay_option"]

#: Largest default search range [s] and its fraction of the shortest record.
MAX_DELAY_S = 0.1
MAX_DELAY_FRACTION = 0.1
_SEARCH_ITER = 8   # at most this many SRIVC iterations per search point (warm started) ...
_SEARCH_TOL = 1e-6  # ... to this relative parameter change (the loss is then settled to ~1e-12)
_COARSE_ITER = 2   # iterations on the coarse grid (a ranking of the delays, not a fit)
_PATTERN_ITER = 4  # iterations in the whole-sample pattern search
_XATOL = 0.005     # sub-sample tolerance [samples]
_MAX_PARABOLIC = 12


def check_delay_option(delay: object, where: str = "--delay") -> float | str | None:
    """``None``/0 (no delay), ``"auto"`` (estimate) or a finite number of seconds >= 0.

    Raises :class:`OptionError` naming ``where`` otherwise.
    """
    if delay is None:
        return None
    if isinstance(delay, str):
        if delay.strip().lower() == "auto":
            return "auto"
        try:
            value = float(delay)
        except ValueError:
            value = float("nan")
    elif isinstance(delay, bool) or not isinstance(delay, (int, float, np.integer, np.floating)):
        value = float("nan")
    else:
        value = float(delay)
    if not (math.isfinite(value) and value >= 0):
        raise OptionError(f"{where}: expected 'auto' (estimate the input delay) or a finite number of "
                          f"seconds >= 0, got {delay!r}; give auto, or a delay such as 0.004")
    return value if value > 0 else None


def default_max_delay(exps: Sequence[Experiment]) -> float:
    """Default upper end of the delay search [s]: ``min(0.1 s, 10 % of the shortest record)``."""
    shortest = min(e.n_samples * e.dt for e in exps)
    return min(MAX_DELAY_S, MAX_DELAY_FRACTION * shortest)


@dataclass(frozen=True)
class DelayEstimate:
    """Result of :func:`srivc_delay`.

    Attributes
    ----------
    delay, std : float
        Estimated input delay and its standard deviation [s] (NaN if unavailable).
    res : SrivcResult
        The SRIVC fit at ``delay`` (its ``delay`` attribute is the estimate).
    cov : numpy.ndarray
        Gauss-Newton covariance of ``[theta, tau]`` (``(n + m + 2)`` square, offsets
        marginalised) [theta units, s].
    max_delay : float
        Upper end of the search [s].
    dt : float
        Sample period of the whole-sample grid [s].
    evaluations : int
        SRIVC runs of the search (without the final one).
    grid : tuple of (float, float)
        ``(delay [s], loss)`` of every evaluated point, sorted by delay.
    """

    delay: float
    std: float
    res: SrivcResult
    cov: np.ndarray
    max_delay: float
    dt: float
    evaluations: int
    grid: tuple = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"delay_s": self.delay, "std_s": self.std, "delay_samples": self.delay / self.dt,
                "max_delay_s": self.max_delay, "dt": self.dt, "evaluations": self.evaluations}


def srivc_delay(data: Experiment | Sequence[Experiment], *, n: int, m: int, intersample: str = "zoh",
                offset: str = "estimate", max_delay: float | None = None, max_iter: int = 50,
                progress=None) -> DelayEstimate:
    """Estimate the input delay of ``B(s)/A(s) e^(-tau s)`` jointly with the SRIVC fit.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        As :func:`mmtool.sysid.srivc.srivc`; one delay for all experiments.
    n, m : int
        Model orders (``m < n`` for a standard deviation of the delay).
    intersample, offset : str
        As :func:`~mmtool.sysid.srivc.srivc`.
    max_delay : float, optional
        Upper end of the search [s], > 0 and at least two samples; default
        :func:`default_max_delay`.
    max_iter : int
        SRIVC iterations of the final fit.
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    DelayEstimate

    Raises
    ------
    OptionError
        Bad ``max_delay``.
    ConvergenceError
        The loss has no minimum inside ``0 .. max_delay`` (it is smallest at the top end), or no
        delay in the range gives a usable SRIVC fit.
    """
    exps = _experiments(data)
    dt = max(e.dt for e in exps)
    if max_delay is None:
        max_delay = default_max_delay(exps)
        given = False
    else:
        if isinstance(max_delay, bool) or not isinstance(max_delay, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(max_delay)) or max_delay <= 0:
            raise OptionError(f"max_delay: expected a finite search range > 0 s, got {max_delay!r}; "
                              f"e.g. 0.1")
        max_delay = float(max_delay)
        given = True
    k_max = int(math.floor(max_delay / dt + 1e-9))
    if k_max < 2:
        raise OptionError(f"max_delay: the delay search range {max_delay:g} s is below two samples "
                          f"({dt:g} s each); give at least {2 * dt:g} s")
    shortest = min(e.n_samples for e in exps)
    if k_max >= shortest // 2:
        raise OptionError(f"max_delay: {max_delay:g} s is half the shortest record or more "
                          f"({shortest} samples); give a smaller range or longer records")

    cache: dict[float, float] = {}
    best: dict[str, Any] = {"loss": math.inf, "res": None}
    count = [0]

    def cost(k: float, iters: int = _SEARCH_ITER) -> float:
        """SRIVC loss at a delay of ``k`` samples (cached; warm started from the best model)."""
        key = round(float(k), 9)
        if key in cache:
            return cache[key]
        den0 = None if best["res"] is None else best["res"].den
        count[0] += 1
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                r = srivc(exps, n=n, m=m, intersample=intersample, offset=offset, den0=den0,
                          max_iter=iters, tol=_SEARCH_TOL, delay=key * dt)
            loss = float(r.loss) if r.stable and math.isfinite(r.loss) else math.inf
        except (ConvergenceError, DataError):
            r, loss = None, math.inf
        cache[key] = loss
        if loss < best["loss"]:
            best.update(loss=loss, res=r, k=key)
        return loss

    # 1. whole samples: coarse grid, then pattern search down to one sample
    h = max(1, math.ceil(k_max / 10))
    coarse = list(range(0, k_max + 1, h))
    if coarse[-1] != k_max:
        coarse.append(k_max)
    # start the warm-start chain with a full fit at the delay-free model
    cost(0, max_iter)
    total = len(coarse) + 2 * max(1, int(math.log2(h)) + 1) + 15
    for i, k in enumerate(coarse):
        cost(k, _COARSE_ITER)
        report(progress, "delay search", i + 1, total)
    kb = min(coarse, key=lambda k: (cache[round(float(k), 9)], k))
    step = h
    while step > 1:
        step = max(1, step // 2)
        cands = [k for k in (kb - step, kb, kb + step) if 0 <= k <= k_max]
        for k in cands:
            cost(k, _PATTERN_ITER)
        kb = min(cands, key=lambda k: (cache[round(float(k), 9)], k))
    for k in (kb - 1, kb + 1):
        if 0 <= k <= k_max:
            cost(k)
    kb = min((k for k in (kb - 1, kb, kb + 1) if 0 <= k <= k_max),
             key=lambda k: (cache[round(float(k), 9)], k))
    report(progress, "delay search", len(cache), total)
    if not math.isfinite(cache[round(float(kb), 9)]):
        raise ConvergenceError(f"{_names(exps)}: no input delay in 0 .. {max_delay:g} s gives a stable "
                               f"SRIVC fit; check the input/output columns and the model orders")
    if kb >= k_max:
        how = ("give a larger --max-delay (max_delay)" if given else
               f"the default range is min({MAX_DELAY_S:g} s, {MAX_DELAY_FRACTION:.0%} of the shortest "
               f"record); give a larger --max-delay (max_delay)")
        raise ConvergenceError(
            f"{_names(exps)}: the delay search found no minimum inside 0 .. {max_delay:g} s: the loss "
            f"still decreases at the top end ({kb} samples of {dt:g} s); {how}, or check that the "
            f"output responds to the input and the model order fits")

    # 2. below one sample: safeguarded parabolic interpolation on [kb - 1, kb + 1]
    k_hat = _parabolic(cost, kb, 0.0, float(k_max))
    if cache.get(round(k_hat, 9), math.inf) > best["loss"]:
        k_hat = best["k"]
    report(progress, "delay search", total, total)
    evaluations = count[0]

    # 3. final fit at the estimate
    tau = k_hat * dt
    res = srivc(exps, n=n, m=m, intersample=intersample, offset=offset,
                den0=None if best["res"] is None else best["res"].den, max_iter=max_iter, delay=tau)
    cov = _gauss_newton_cov(exps, res, n, m, intersample, offset, tau)
    std = math.sqrt(cov[-1, -1]) if np.isfinite(cov[-1, -1]) and cov[-1, -1] >= 0 else float("nan")
    grid = tuple(sorted((k * dt, v) for k, v in cache.items()))
    return DelayEstimate(delay=tau, std=std, res=res, cov=cov, max_delay=max_delay, dt=dt,
                         evaluations=evaluations, grid=grid)


def _parabolic(cost, kb: int, lo: float, hi: float) -> float:
    """Minimise ``cost`` over ``[kb - 1, kb + 1]`` (within ``[lo, hi]``) given the whole-sample
    minimum ``kb``: successive parabolic interpolation through the best point and its two
    neighbours, with a golden-section step into the larger side when the parabola is not
    convex or leaves the bracket (Brent's safeguards); stops when the step is below
    ``_XATOL`` samples.  The minimum can sit on the lower end only at ``lo`` (delay 0)."""
    a, b = max(lo, kb - 1.0), min(hi, kb + 1.0)
    pts = {x: cost(x) for x in sorted({a, float(kb), b})}
    if len(pts) < 3:
        pts[0.5 * (a + b)] = cost(0.5 * (a + b))
    for _ in range(_MAX_PARABOLIC):
        xs = sorted(pts)
        i0 = min(range(len(xs)), key=lambda i: (pts[xs[i]], xs[i]))
        x0 = xs[i0]
        trio = xs[max(0, min(i0 - 1, len(xs) - 3)):][:3]
        (x1, f1), (x2, f2), (x3, f3) = ((x, pts[x]) for x in trio)
        num = (x2 - x1) ** 2 * (f2 - f3) - (x2 - x3) ** 2 * (f2 - f1)
        den = (x2 - x1) * (f2 - f3) - (x2 - x3) * (f2 - f1)
        convex = (f2 - f1) / (x2 - x1) < (f3 - f2) / (x3 - x2)
        vertex = x2 - 0.5 * num / den if (convex and den != 0 and math.isfinite(num / den)) else math.nan
        left = xs[i0 - 1] if i0 > 0 else x0
        right = xs[i0 + 1] if i0 < len(xs) - 1 else x0
        if math.isfinite(vertex) and left < vertex < right:
            x_new = vertex
        elif i0 == 0 or i0 == len(xs) - 1:
            break                       # the minimum is on the bound (delay 0)
        else:
            x_new = x0 + 0.381966 * ((right - x0) if right - x0 > x0 - left else (left - x0))
        step = abs(x_new - x0)
        if x_new not in pts:
            pts[x_new] = cost(x_new)
        if step < _XATOL:
            break
    return min(pts, key=lambda x: (pts[x], x))


def _gauss_newton_cov(exps, res: SrivcResult, n: int, m: int, intersample: str, offset: str,
                      tau: float) -> np.ndarray:
    """Covariance of ``[theta, tau]`` (offsets marginalised), NaN for ``m == n``: the sandwich
    ``(J^T J)^-1 S (J^T J)^-1`` with ``S`` from an autoregressive model of each experiment's
    residuals (:mod:`mmtool.sysid.covariance`, the method of ``res.covariance``; ``"white"``
    gives ``sigma2 (J^T J)^-1``)."""
    from .covariance import _noise_gram

    p = n + m + 1
    if m >= n:
        return np.full((p + 1, p + 1), np.nan)
    prep = _Prepared(list(exps), offset)
    k_off = prep.k_off
    n_exp = len(exps)
    P = p + 1 + k_off * n_exp
    G = np.zeros((P, P))
    S = np.zeros((P, P))
    method = getattr(res, "covariance", "ar-sandwich")
    N_all = sum(ex.n_samples for ex in exps)
    A = res.den
    B = res.num
    A2 = np.convolve(A, A)
    for e, ex in enumerate(exps):
        u = prep.u[e]
        cols = []
        for i in range(1, n + 1):          # d/da_i: -s^(n-i) B / A^2
            num = np.convolve(np.r_[1.0, np.zeros(n - i)], B)
            cols.append(-lsim_delayed(num, A2, u, ex.dt, intersample=intersample, delay=tau))
        for j in range(m + 1):             # d/db_j: s^(m-j) / A
            num = np.r_[1.0, np.zeros(m - j)]
            cols.append(lsim_delayed(num, A, u, ex.dt, intersample=intersample, delay=tau))
        # d/dtau: -s B/A (the derivative of the delayed response)
        cols.append(-lsim_delayed(np.r_[B, 0.0], A, u, ex.dt, intersample=intersample, delay=tau))
        if k_off >= 1:
            cols.append(np.ones(ex.n_samples))
        if k_off == 2:
            cols.append(prep.t[e])
        J = np.stack(cols, axis=1)
        idx = list(range(p + 1)) + [p + 1 + k_off * e + q for q in range(k_off)]
        G[np.ix_(idx, idx)] += J.T @ J
        v = ex.y - res.simulate(ex, index=e)
        Se, *_ = _noise_gram([J[:, q] for q in range(J.shape[1])], v, P * v.size / N_all, method)
        S[np.ix_(idx, idx)] += Se
    sc = np.sqrt(np.diag(G))
    sc[sc == 0] = 1.0
    Gs = G / np.outer(sc, sc)
    try:
        Ginv = np.linalg.inv(Gs) / np.outer(sc, sc)
    except np.linalg.LinAlgError:
        return np.full((p + 1, p + 1), np.nan)
    cov = Ginv @ S @ Ginv
    cov = 0.5 * (cov + cov.T)
    return cov[:p + 1, :p + 1]
