"""Weight loop: the largest force-weight crossover ``w_co,F`` a design can meet (:func:`weight_loop`).

H-infinity method (``docs/tuning.md`` sections 2-3; paper section "Controller Synthesis"):
raise the force-weight crossover ``w_co,F`` until the best achievable
``gamma = ||T_{r -> [p_F, p_x, p_v]}||_inf`` reaches 1, and report the last
``w_co,F`` with ``gamma < 1`` and its gains.  The search runs on
``log w_co,F``: expand by a factor 4 from 1 Hz to bracket ``gamma = 1``, then
shrink the bracket by a safeguarded secant (:func:`_next_trial`) until it is
narrower than ``rel_tol``.  Every solve
is warm-started from the best feasible design found so far (the lower end of
the bracket).  The best gamma of a non-convex problem need not be monotonic in
``w_co,F`` and a local optimizer can miss it, so before the upper end of the final
bracket is accepted as infeasible it is solved again with a fresh multistart seeded
from both bracket ends (where that finds it feasible, the search goes on above it);
other infeasible outcomes only steer the search, as the result does not rest on them.
The lower end of the bracket is always a design whose ``gamma < 1`` was
verified by an exact norm (SLICOT AB13DD) on a closed loop rebuilt
independently of the optimizer.

:func:`design_wco` puts a fixed design (the manual lf recipe's) on the same scale.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from ..architectures.registry import get
from ..errors import InfeasibleError, OptionError, UnstableError
from ..models import AxisPlant
from ..progress import report
from .hinfnorm import hinf_norm, spectral_abscissa
from .synthesis import controller_structure, generalized_plant, synthesis_plant
from .weights import WeightSet

__all__ = ["WeightLoopResult", "weight_loop", "design_wco", "RestartWeightLoop"]


class RestartWeightLoop(Exception):
    """Raised by an ``accept`` callback to end the weight loop so that the caller can change the
    problem and start again (the tuner's active set of contact states).  The weight loop sets
    ``lower_hz`` and ``lower_theta`` to its highest feasible point so far (``None``: none), where
    the next loop can start."""

    lower_hz: float | None = None
    lower_theta: dict[str, float] | None = None

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class WeightLoopResult:
    """Outcome of :func:`weight_loop`.

    Attributes
    ----------
    theta : dict
        Internal parameters of the last feasible design (``g = 1/c`` ...).
    gamma : float
        Its exact worst-case gamma (< 1).
    wco_F : float
        Its force-weight crossover [rad/s].
    weights : WeightSet
        The weights at ``wco_F``.
    history : tuple of dict
        Every solve: ``{"wco_F_hz", "gamma", "feasible", "retried"}`` in order.
    hit_upper : bool
        ``gamma < 1`` even at the upper end of the search range.
    seconds : float
        Wall time [s].
    gammas : tuple of float
        Exact gamma per plant (robust tuning) of the returned design.
    """

    theta: dict[str, float]
    gamma: float
    wco_F: float
    weights: WeightSet
    history: tuple[dict[str, Any], ...]
    hit_upper: bool
    seconds: float
    gammas: tuple[float, ...]
    abscissa: float


def weight_loop(axes: Sequence[AxisPlant], arch: str, weights: WeightSet, *,
                physical_signs: bool = False, abscissa_max: float = -0.05, starts: int = 8,
                warm_starts: int = 3, seed: int = 0, rel_tol: float = 0.01,
                wco_range_hz: tuple[float, float] = (0.01, 2000.0), wco_start_hz: float = 1.0,
                max_iter: int = 200, lag=None, accept=None, fixed_plants: Sequence[Any] = (),
                start_theta: Mapping[str, float] | None = None, jobs: int = 1, progress=None) -> WeightLoopResult:
    """Largest ``w_co,F`` with a best achievable ``gamma < 1`` (bracket and secant on ``log w_co,F``).

    Parameters
    ----------
    axes : sequence of AxisPlant
        The plant models (one: nominal; several: robust, worst case over all).
    arch : {"unified", "lf", "rb"}
        Architecture (rb uses the ``p_F`` part of the weights only).
    weights : WeightSet
        Weights; their ``wco`` is overwritten (``w_co,x`` too when ``weights.tie_x``).
    physical_signs : bool
        Bound every gain ``>= 0``.
    abscissa_max : float
        Stability margin: closed-loop spectral abscissa ``<=`` this [1/s].
    starts : int
        Multistart size of the first solve and of every re-check.
    warm_starts : int
        Starts of a warm-started solve (the warm start + random ones).
    seed : int
        Seed of the random starts (deterministic).
    rel_tol : float
        Stop when ``w_hi / w_lo < 1 + rel_tol``.
    wco_range_hz : (float, float)
        Search range of ``w_co,F`` [Hz].
    wco_start_hz : float
        First ``w_co,F`` tried [Hz].
    max_iter : int
        BFGS iterations per start.
    lag : CommandLag, optional
        Command delays of the robot interface in the synthesis model (docs/tuning.md section 9).
    accept : callable, optional
        ``accept(theta) -> None | str``: a further requirement on a solve's design (the
        delay margin, stability in every contact state); a string says why it misses, and the
        point counts as infeasible.  An exception it raises ends the loop (the tuner's active
        set of contact states: :func:`mmtool.tuning.tune.tune`).
    fixed_plants : sequence of GeneralizedPlant
        Further models whose goals do not depend on the weights (the free-air model,
        :func:`~mmtool.tuning.synthesis.free_air_plant`), in every solve.
    start_theta : mapping, optional
        A design to start the first solve from too (beside its multistart): a restarted loop's
        previous best (:class:`RestartWeightLoop`).
    jobs : int
        Worker processes for each solve's starts (``0``: one per CPU); the result does not
        depend on it (:func:`~mmtool.tuning.hinfstruct.hinfstruct`).
    progress : callable, optional
        ``progress("weight loop <arch>", done, total)`` before the first solve and after every
        solve, ``total`` the most solves the search can take (its expansion and secant
        bounds, tightened as the bracket is found), and ``(n, n)`` when it ends; every solve's
        :func:`~mmtool.tuning.hinfstruct.hinfstruct` reports its starts (``"hinfstruct start"``).

    Raises
    ------
    InfeasibleError
        No ``w_co,F`` in the range reaches ``gamma < 1``.
    """
    from .hinfstruct import hinfstruct

    spec = get(arch)
    t0 = time.perf_counter()
    if not (0 < rel_tol < 1):
        raise OptionError(f"rel_tol={rel_tol!r}: must lie in (0, 1), e.g. 0.01")
    w_min, w_max = (_TWO_PI * float(f) for f in wco_range_hz)
    if not (0 < w_min < w_max):
        raise OptionError(f"wco_range_hz={wco_range_hz!r}: need 0 < low < high")
    # The margin applies to the whole generalized closed loop, weights included: a weight's pole
    # -w_co/K_lf is a fixed closed-loop pole, so w_co must be >= |abscissa_max| K_lf.
    amax = abs(abscissa_max)
    uses_x = spec.uses_micro
    floor = 1.0001 * amax * weights.F.K_lf
    if uses_x:
        if weights.tie_x:
            floor = max(floor, 1.0001 * amax * weights.x.K_lf)
        elif weights.x.wco / weights.x.K_lf < amax:
            raise InfeasibleError(
                f"weights: the fixed w_co,x = {weights.x.wco_hz:g} Hz puts the pole of W_x at "
                f"-{weights.x.wco / weights.x.K_lf:.4g} 1/s, slower than the stability margin "
                f"{abscissa_max:g} 1/s that every closed-loop pole must meet; use w_co,x >= "
                f"{amax * weights.x.K_lf / _TWO_PI:.4g} Hz or a smaller margin (--abscissa)")
    if floor > w_min:
        w_min = floor
    if w_min >= w_max:
        raise InfeasibleError(f"weight loop: the stability margin {abscissa_max:g} 1/s needs w_co,F >= "
                              f"{w_min / _TWO_PI:.4g} Hz (weight poles -w_co/K_lf), above the search range "
                              f"{wco_range_hz[1]:g} Hz; use a smaller margin")
    history: list[dict[str, Any]] = []
    rejected: list[tuple[float, str]] = []
    cache: dict[float, tuple[float, dict[str, float], bool, tuple[float, ...], float]] = {}
    stage = f"weight loop {arch}"

    def solve(w: float, runs: Sequence[tuple[Mapping[str, float] | None, int]], s: int):
        """Best of several hinfstruct runs ``(init, starts)`` at ``w``: feasible first, then gamma."""
        ws = weights.with_wco(w)
        gps = [generalized_plant(ax, arch, ws, lag=lag) for ax in axes] + list(fixed_plants)
        best = None
        for j, (init, n_starts) in enumerate(runs):
            ctrl = controller_structure(arch, physical_signs=physical_signs, init=init)
            try:
                r = hinfstruct(gps if len(gps) > 1 else gps[0], ctrl, starts=n_starts, seed=s + 7919 * j,
                               abscissa_max=abscissa_max, max_iter=max_iter, jobs=jobs, progress=progress)
            except UnstableError:
                continue
            ok = r.stable and r.margin_met
            key = (0 if ok else 1, r.gamma)
            if best is None or key < best[0]:
                best = (key, r)
        if best is None:
            return math.inf, None, False, (), math.inf
        r = best[1]
        ok = bool(r.stable and r.margin_met)
        if ok and accept is not None and r.gamma < 1.0:
            try:
                why = accept(dict(r.values))
            except RestartWeightLoop as e:
                feasible = [v for v, c in cache.items() if c[2]]
                if feasible:
                    e.lower_hz, e.lower_theta = max(feasible) / _TWO_PI, dict(cache[max(feasible)][1])
                report(progress, stage, len(history), len(history))
                raise
            if why:
                rejected.append((w, why))
                ok = False
        return r.gamma, dict(r.values), ok, tuple(r.gammas), r.abscissa

    oks: dict[float, bool] = {}      # the solve met stability, margin and ``accept`` (gamma aside)
    index: dict[float, int] = {}     # each point's entry in ``history``
    verified: set[float] = set()     # infeasible points solved again from the lower end's design

    def point(w: float, runs, *, left: int = 0) -> tuple[float, dict | None, bool]:
        i = len(history)
        g, th, ok, gs, ab = solve(w, runs, seed + i)
        feas = bool(ok and g < 1.0)
        history.append({"wco_F_hz": w / _TWO_PI, "gamma": g, "feasible": feas, "retried": False})
        if rejected and rejected[-1][0] == w and not feas:
            history[-1]["rejected"] = rejected[-1][1]
        cache[w], oks[w], index[w] = (g, th, feas, gs, ab), ok, i
        report(progress, stage, len(history), len(history) + left)  # left: most solves still to come
        return g, th, feas

    def verify(w: float, lo: float) -> bool:
        """Solve the infeasible point ``w`` again, with ``starts`` starts around the lower end's
        design (plus the design of the nearest point above, as a further start), and keep the
        better of the two solves; True if ``w`` is feasible after all."""
        verified.add(w)
        above = [v for v in cache if v > w and cache[v][1] is not None]
        runs = [(cache[lo][1], starts)] + ([(cache[min(above)][1], 1)] if above else [])
        i = index[w]
        g, th, _, gs, ab = cache[w]
        ok = oks[w]
        g2, th2, ok2, gs2, ab2 = solve(w, runs, seed + 1000 + i)
        if (ok2 and not ok) or (ok2 == ok and g2 < g):
            g, th, ok, gs, ab = g2, th2, ok2, gs2, ab2
        feas = bool(ok and g < 1.0)
        history[i].update(gamma=g, feasible=feas, retried=True)
        history[i].pop("rejected", None)
        if rejected and rejected[-1][0] == w and not feas:
            history[i]["rejected"] = rejected[-1][1]
        cache[w], oks[w] = (g, th, feas, gs, ab), ok
        return feas  # no report of its own: the point was counted; its starts report theirs

    def expand_up(lo: float) -> tuple[float, float | None]:
        """Steps of 4 up from the feasible ``lo`` to the first infeasible point (or ``w_max``)."""
        hi = None
        while hi is None and lo < w_max:
            wn = min(lo * 4.0, w_max)
            g, thn, f2 = point(wn, [(cache[lo][1], warm_starts)], left=_expansions(wn, w_max) + n_bisect)
            if f2:
                lo = wn
            else:
                hi = wn
        return lo, hi

    w = min(max(_TWO_PI * wco_start_hz, w_min), w_max)
    n_bisect = _search_bound(4.0, rel_tol)
    left = max(_expansions(w, w_max), _expansions(w, w_min)) + n_bisect
    report(progress, stage, 0, 1 + left)
    g, th, feas = point(w, [(None, starts)] + ([(dict(start_theta), warm_starts)] if start_theta else []), left=left)
    lo = hi = None
    if feas:
        lo, hi = expand_up(w)
    else:
        hi = w
        verified.add(w)  # solved with a fresh multistart
        while lo is None:
            if hi <= w_min:
                break
            wn = max(hi / 4.0, w_min)
            g, thn, f2 = point(wn, [(cache[hi][1], warm_starts), (None, starts)],
                               left=_expansions(wn, w_min) + n_bisect)
            if f2:
                lo = wn
            else:
                hi = wn
                verified.add(wn)  # solved with a fresh multistart already
        if lo is None:
            report(progress, stage, len(history), len(history))
            if rejected:
                raise InfeasibleError(
                    f"weight loop ({arch}): at every w_co,F tried down to {w_min / _TWO_PI:.4g} Hz the design "
                    f"with gamma < 1 misses a requirement: {rejected[-1][1]}; relax it ("
                    + ("--min-disk-margin" if "--min-disk-margin" in rejected[-1][1] else
                       "--contact-states" if "unstable in" in rejected[-1][1] or "unstable at" in rejected[-1][1]
                       else "--min-delay-margin") + ") or the weights")
            raise InfeasibleError(
                f"weight loop ({arch}): no w_co,F down to {w_min / _TWO_PI:.4g} Hz (the lowest the "
                f"margin {abscissa_max:g} 1/s admits: weight poles -w_co/K_lf) reaches gamma < 1 "
                f"(best gamma {min(h['gamma'] for h in history):.4g}); relax the weights "
                f"(smaller K_lf, or K_hf,F F_ref/F_norm well below 1), the stability margin "
                f"(--abscissa), or allow free signs")
    # Shrink the bracket with warm-started solves only; an infeasible outcome is checked again
    # (verify) when it is the upper end of the final bracket -- the only infeasible point the
    # result rests on.  If the check finds it feasible, it becomes the lower end and the search
    # goes on above it.
    while True:
        slow = 0  # safeguard: after three secant steps in a row that did not halve the bracket, a bisection
        kept = {"lo": 1.0, "hi": 1.0}  # Illinois: an end kept twice in a row counts half as far from 1
        moved = None
        while hi is not None and hi / lo > 1.0 + rel_tol:
            width = math.log(hi / lo)
            bisect = slow >= 3
            g_lo, g_hi = 1.0 - (1.0 - cache[lo][0]) * kept["lo"], 1.0 + (cache[hi][0] - 1.0) * kept["hi"]
            mid = math.sqrt(lo * hi) if bisect else _next_trial(lo, hi, g_lo, g_hi, rel_tol)
            g, thm, fm = point(mid, [(cache[lo][1], warm_starts)],
                               left=_search_bound(hi / lo, rel_tol, slow) - 1)
            end = "lo" if fm else "hi"
            if fm:
                lo = mid
            else:
                hi = mid
            other = "hi" if end == "lo" else "lo"
            kept[end] = 1.0
            if moved == end:
                kept[other] *= 0.5
            moved = end
            slow = 0 if bisect or math.log(hi / lo) <= 0.5 * width else slow + 1
        if hi is None or hi in verified or not verify(hi, lo):
            break
        lo = hi
        ups = [v for v in cache if v > lo and not cache[v][2]]
        hi = min(ups) if ups else None
        if hi is None:
            lo, hi = expand_up(lo)
    hit_upper = hi is None
    report(progress, stage, len(history), len(history))
    g, th, feas, gs, ab = cache[lo]
    assert feas and th is not None
    return WeightLoopResult(theta=th, gamma=g, wco_F=lo, weights=weights.with_wco(lo),
                            history=tuple(history), hit_upper=hit_upper,
                            seconds=time.perf_counter() - t0, gammas=gs, abscissa=ab)


def _next_trial(lo: float, hi: float, g_lo: float, g_hi: float, rel_tol: float) -> float:
    """Next ``w_co,F`` [rad/s] to solve inside the bracket ``(lo, hi)``: a safeguarded secant on ``gamma = 1``.

    ``gamma(log w_co,F)`` is smooth near the level (the weights scale with ``w_co,F``), so the
    secant through the bracket ends (``g_lo < 1 <= g_hi``; the caller halves the distance from 1
    of an end kept twice in a row, the Illinois rule) estimates the level ``r`` well.  The
    trial is put a quarter tolerance below ``r`` (on the feasible side, so the result ends close
    to the level), kept at least 5 % of the bracket (in log) from either end, so the bracket
    shrinks in any case.  When ``lo`` is already within half a tolerance of ``r``, or ``hi``
    within one, the trial is one tolerance from that end, and in a bracket narrower than two
    tolerances within one of both: one outcome of that solve (either, in the narrow bracket)
    ends the search (the bracket is then at most ``1 + rel_tol`` wide).  Where the secant does not apply
    (``g_hi`` infinite or ``< 1``: no stabilizing design, or one refused for the delay margin)
    the trial is the geometric midpoint, as in a bisection.
    """
    L, U = math.log(lo), math.log(hi)
    tau = math.log1p(rel_tol) * (1.0 - 1e-9)
    if not (math.isfinite(g_hi) and math.isfinite(g_lo) and g_hi >= 1.0 > g_lo):
        return math.sqrt(lo * hi)
    r = L + (1.0 - g_lo) / (g_hi - g_lo) * (U - L)
    t = r - 0.25 * tau
    if U - L <= 2.0 * tau:  # nearly closed: a trial within one tolerance of both ends closes it either way
        return math.exp(min(max(t, U - tau), L + tau))
    if t - L <= 0.25 * tau:
        return math.exp(L + tau)
    if U - t <= tau:
        return math.exp(U - tau)
    guard = 0.05 * (U - L)
    return math.exp(min(max(t, L + guard), U - guard))


def _expansions(w: float, limit: float) -> int:
    """Solves of the weight loop's bracket search from ``w`` to ``limit`` [rad/s]: steps of 4, the last clipped."""
    n = 0
    while w != limit:
        w = min(w * 4.0, limit) if limit > w else max(w / 4.0, limit)
        n += 1
    return n


def _search_bound(ratio: float, rel_tol: float, slow: int = 0) -> int:
    """Most solves the secant search needs to bring ``hi / lo = ratio`` to ``<= 1 + rel_tol``, after
    ``slow`` secant steps in a row that did not halve the bracket: within every ``4 - slow`` steps
    one halves it (at the latest the bisection after three slow steps), so ``4`` per halving."""
    return 4 * _bisections(ratio, rel_tol) - slow if ratio > 1.0 + rel_tol else 0


def _bisections(ratio: float, rel_tol: float) -> int:
    """Solves of the weight loop's log-bisection to bring ``hi / lo = ratio`` to ``<= 1 + rel_tol``."""
    n = 0
    while ratio > 1.0 + rel_tol:
        ratio = math.sqrt(ratio)
        n += 1
    return n


def design_wco(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet, *,
               wco_range_hz: tuple[float, float] = (0.01, 2000.0), rel_tol: float = 1e-3,
               lag=None) -> tuple[float | None, float]:
    """Largest ``w_co,F`` [rad/s] at which a FIXED design meets the weights (``gamma < 1``), and its gamma.

    ``|W(j w)|`` grows with ``w_co`` at every frequency (for ``K_lf > K_hf``), so gamma of a fixed
    design is monotonic in ``w_co`` and a bisection finds the level.  Used to put a design that
    was not tuned by the weight loop (the manual lf recipe) on the same scale.  Returns
    ``(None, gamma at the lowest w_co)`` when even that fails.
    """
    lo, hi = (_TWO_PI * f for f in wco_range_hz)

    def gam(w: float) -> float:
        sp = synthesis_plant(axis, arch, weights.with_wco(w), lag=lag)
        A, B, C, D = sp.close(*get(arch).matrices(gains))
        return hinf_norm((A, B, C, D)).gamma if spectral_abscissa(A) < 0 else math.inf

    g_lo = gam(lo)
    if not g_lo < 1.0:
        return None, g_lo
    if gam(hi) < 1.0:
        return hi, gam(hi)
    while hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        if gam(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo, gam(lo)
