"""Weight loop, manual lf recipe, closed-loop analysis: :func:`tune`.

H-infinity method (DESIGN.md section 4; paper section "Controller Synthesis"):
raise the force-weight crossover ``w_co,F`` until the best achievable
``gamma = ||T_{r -> [p_F, p_x, p_v]}||_inf`` reaches 1, and report the last
``w_co,F`` with ``gamma < 1`` and its gains.  The search is a bisection on
``log w_co,F``: expand by a factor 4 from 1 Hz to bracket ``gamma = 1``, then
halve the bracket (in log) until it is narrower than ``rel_tol``.  Every solve
is warm-started from the best feasible design found so far (the lower end of
the bracket).  The best gamma of a non-convex problem need not be monotonic in
``w_co,F`` and a local optimizer can miss it, so before a point is declared
infeasible it is solved again with a fresh multistart seeded from both bracket
ends; the lower end of the bracket is always a design whose ``gamma < 1`` was
verified by an exact norm (SLICOT AB13DD) on a closed loop rebuilt
independently of the optimizer.

Manual method (lf only; the paper's recipe, details fixed by DESIGN.md section 4):
step 1, macro held (its modes are then uncontrollable and left out of the
stability check), raise the force gain ``1/c_F`` until the force step response
overshoots by 1 %; step 2, with ``T_filter = 10 ms`` and ``k_d = 0.1 s x k_p``,
raise ``k_p`` until the force overshoot reaches 10 %.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.linalg

from ..errors import DataError, InfeasibleError, OptionError, UnstableError
from ..lti.bandwidth import Bandwidth, bandwidth
from ..models import AxisPlant, Plant
from ..progress import report
from ..architectures.registry import get
from .loops import closed_loop_matrices
from .plant import plant_variants
from .synthesis import T_FILTER_BOUNDS, controller_structure, generalized_plant, synthesis_plant
from .hinfnorm import hinf_norm, spectral_abscissa
from .weights import WeightSet, paper_weights

__all__ = [
    "TuneResult",
    "LoopAnalysis",
    "WeightLoopResult",
    "analyse",
    "step_overshoot",
    "weight_loop",
    "design_wco",
    "manual_lf",
    "tune",
    "tune_axes",
    "METHODS",
    "MANUAL_RECIPE",
]

METHODS = ("hinf", "manual")

#: Choices of the manual lf recipe (the paper leaves them open; DESIGN.md section 4).
MANUAL_RECIPE = {
    "step1_overshoot": 0.01,     # force overshoot that ends step 1 (macro held)
    "step2_overshoot": 0.10,     # force overshoot that ends step 2
    "T_filter": 0.01,            # s
    "kd_over_kp": 0.1,           # s: k_d = 0.1 s x k_p
}

_TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- analysis

def step_overshoot(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, *,
                   t_end: float | None = None) -> float:
    """Relative overshoot ``max(y) / y(inf) - 1`` of the unit step response of a stable SISO system.

    Exact response on a 0.1 ms grid over the first 2 s and a coarser one up to ``t_end``
    (default: 8 time constants of the slowest pole, at most 120 s): modal form
    ``y(t) = D + sum_i r_i (exp(l_i t) - 1) / l_i`` (vectorized), or exact ZOH propagation with
    the matrix exponential when the eigenvectors are ill-conditioned.
    """
    A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
    D = float(np.asarray(D).ravel()[0])
    n = A.shape[0]
    if n == 0:
        return 0.0
    lam, V = np.linalg.eig(A)
    if np.max(lam.real) >= 0:
        raise UnstableError("step response of an unstable loop requested")
    yinf = D - float((C @ np.linalg.solve(A, B)).ravel()[0])
    if t_end is None:
        t_end = min(max(8.0 / float(np.min(-lam.real)), 2.0), 120.0)
    t1 = np.arange(0.0, min(2.0, t_end) + 1e-4, 1e-4)
    t = np.concatenate([t1, np.linspace(t1[-1], t_end, 20001)[1:]]) if t_end > t1[-1] else t1
    if np.linalg.cond(V) < 1e8:
        r = (C @ V).ravel() * np.linalg.solve(V, B).ravel()
        ymax = -math.inf
        for chunk in np.array_split(t, max(1, t.size // 8192)):
            y = D + np.real(((np.exp(np.outer(chunk, lam)) - 1.0) / lam) @ r)
            ymax = max(ymax, float(np.max(y)))
        return ymax / yinf - 1.0
    ymax = max(D, 0.0)  # fallback: ZOH propagation on the two uniform grids
    x = np.zeros(n)
    c = C.ravel()
    for tt in (t1, t[t1.size - 1:]):
        if tt.size < 2:
            continue
        dt = float(tt[1] - tt[0])
        M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
        Ad, Bd = M[:n, :n], M[:n, n]
        for _ in range(tt.size - 1):
            x = Ad @ x + Bd
            ymax = max(ymax, float(c @ x) + D)
    return ymax / yinf - 1.0


@dataclass(frozen=True)
class LoopAnalysis:
    """Closed-loop figures of one design on one plant.

    Attributes
    ----------
    gamma : float
        Exact ``||T_{r -> z}||_inf`` (AB13DD) on the closed loop rebuilt from the contract gains.
    channel_norms : dict
        ``||T_{r -> p_i}||_inf`` per performance output.
    binding : tuple of str
        The channels whose norm is within 1 % of ``gamma`` (the constraints that bind).
    stable : bool
        Every closed-loop pole in the open left half-plane.
    abscissa : float
        Spectral abscissa of the closed loop [1/s].
    bandwidth : Bandwidth
        -3 dB figures of ``F_des -> F`` (first crossing, last crossing, resonance peak, dip).
    peak_hz : float
        Frequency of the worst performance peak [Hz].
    loop_abscissa : float
        Spectral abscissa of the physical closed loop (plant + controller, no weights) [1/s].
    """

    gamma: float
    channel_norms: dict[str, float]
    binding: tuple[str, ...]
    stable: bool
    abscissa: float
    bandwidth: Bandwidth
    peak_hz: float
    loop_abscissa: float

    @property
    def bandwidth_hz(self) -> float:
        return self.bandwidth.bandwidth_hz

    @property
    def peak_db(self) -> float:
        return self.bandwidth.peak_db

    def to_dict(self) -> dict[str, Any]:
        return {"gamma": self.gamma, "channel_norms": dict(self.channel_norms), "binding": list(self.binding),
                "stable": self.stable, "abscissa": self.abscissa, "loop_abscissa": self.loop_abscissa,
                **self.bandwidth.to_dict(), "peak_hz": self.peak_hz}


def analyse(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet) -> LoopAnalysis:
    """Exact norm per channel, stability and the ``F_des -> F`` bandwidth of a design.

    Independent of the optimizer: the closed loop is built from the contract gains
    with the architecture's LTI controller (:meth:`~mmtool.architectures.spec.Architecture.matrices`).
    """
    sp = synthesis_plant(axis, arch, weights)
    Acl, Bcl, Ccl, Dcl = sp.close(*get(arch).matrices(gains))
    alpha = spectral_abscissa(Acl)
    full = hinf_norm((Acl, Bcl, Ccl, Dcl))
    norms = {}
    for i, name in enumerate(sp.z_names):
        norms[name] = hinf_norm((Acl, Bcl, Ccl[[i]], Dcl[[i]])).gamma
    binding = tuple(k for k, v in norms.items() if v >= 0.99 * full.gamma)
    A, B, C, D = closed_loop_matrices(axis, arch, gains, outputs=["F"])
    loop_alpha = spectral_abscissa(A)
    stable = bool(alpha < 0 and loop_alpha < 0)
    if stable:
        siso = (A, B[:, [0]], C, D[:, [0]])
        nr = hinf_norm(siso)
        try:
            bw = bandwidth(siso, peak=(nr.gamma, nr.peak_hz))
        except DataError as e:
            raise UnstableError(f"closed loop F_des -> F: {e}") from None
    else:
        bw = Bandwidth(math.nan, (), math.nan, math.nan, None, None)
    return LoopAnalysis(gamma=full.gamma, channel_norms=norms, binding=binding, stable=stable,
                        abscissa=alpha, bandwidth=bw, peak_hz=full.peak_hz, loop_abscissa=loop_alpha)


# --------------------------------------------------------------------------- weight loop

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
                max_iter: int = 200, progress=None) -> WeightLoopResult:
    """Largest ``w_co,F`` with a best achievable ``gamma < 1`` (bisection on ``log w_co,F``).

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
    progress : callable, optional
        ``progress("weight loop <arch>", done, total)`` before the first solve and after every
        solve, ``total`` the most solves the search can take (its expansion and bisection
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
    cache: dict[float, tuple[float, dict[str, float], bool, tuple[float, ...], float]] = {}
    stage = f"weight loop {arch}"

    def solve(w: float, runs: Sequence[tuple[Mapping[str, float] | None, int]], s: int):
        """Best of several hinfstruct runs ``(init, starts)`` at ``w``: feasible first, then gamma."""
        ws = weights.with_wco(w)
        gps = [generalized_plant(ax, arch, ws) for ax in axes]
        best = None
        for j, (init, n_starts) in enumerate(runs):
            ctrl = controller_structure(arch, physical_signs=physical_signs, init=init)
            try:
                r = hinfstruct(gps if len(gps) > 1 else gps[0], ctrl, starts=n_starts, seed=s + 7919 * j,
                               abscissa_max=abscissa_max, max_iter=max_iter, progress=progress)
            except UnstableError:
                continue
            ok = r.stable and r.margin_met
            key = (0 if ok else 1, r.gamma)
            if best is None or key < best[0]:
                best = (key, r)
        if best is None:
            return math.inf, None, False, (), math.inf
        r = best[1]
        return r.gamma, dict(r.values), bool(r.stable and r.margin_met), tuple(r.gammas), r.abscissa

    def point(w: float, runs, *, recheck=(), left: int = 0) -> tuple[float, dict | None, bool]:
        g, th, ok, gs, ab = solve(w, runs, seed + len(history))
        retried = False
        if not (ok and g < 1.0) and recheck:
            retried = True
            g2, th2, ok2, gs2, ab2 = solve(w, recheck, seed + 1000 + len(history))
            if (ok2 and not ok) or (ok2 == ok and g2 < g):
                g, th, ok, gs, ab = g2, th2, ok2, gs2, ab2
        feas = bool(ok and g < 1.0)
        history.append({"wco_F_hz": w / _TWO_PI, "gamma": g, "feasible": feas, "retried": retried})
        cache[w] = (g, th, feas, gs, ab)
        report(progress, stage, len(history), len(history) + left)  # left: most solves still to come
        return g, th, feas

    w = min(max(_TWO_PI * wco_start_hz, w_min), w_max)
    n_bisect = _bisections(4.0, rel_tol)
    left = max(_expansions(w, w_max), _expansions(w, w_min)) + n_bisect
    report(progress, stage, 0, 1 + left)
    g, th, feas = point(w, [(None, starts)], left=left)
    lo = hi = None
    if feas:
        lo = w
        while hi is None:
            if lo >= w_max:
                break
            wn = min(lo * 4.0, w_max)
            g, thn, f2 = point(wn, [(cache[lo][1], warm_starts)], recheck=[(cache[lo][1], starts)],
                               left=_expansions(wn, w_max) + n_bisect)
            if f2:
                lo = wn
            else:
                hi = wn
    else:
        hi = w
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
        if lo is None:
            report(progress, stage, len(history), len(history))
            raise InfeasibleError(
                f"weight loop ({arch}): no w_co,F down to {w_min / _TWO_PI:.4g} Hz (the lowest the "
                f"margin {abscissa_max:g} 1/s admits: weight poles -w_co/K_lf) reaches gamma < 1 "
                f"(best gamma {min(h['gamma'] for h in history):.4g}); relax the weights "
                f"(smaller K_lf, or K_hf,F F_ref/F_norm well below 1), the stability margin "
                f"(--abscissa), or allow free signs")
    hit_upper = hi is None
    while hi is not None and hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        rech = [(cache[lo][1], starts)] + ([(cache[hi][1], 1)] if cache[hi][1] is not None else [])
        g, thm, fm = point(mid, [(cache[lo][1], warm_starts)], recheck=rech,
                           left=_bisections(math.sqrt(hi / lo), rel_tol))
        if fm:
            lo = mid
        else:
            hi = mid
    report(progress, stage, len(history), len(history))
    g, th, feas, gs, ab = cache[lo]
    assert feas and th is not None
    return WeightLoopResult(theta=th, gamma=g, wco_F=lo, weights=weights.with_wco(lo),
                            history=tuple(history), hit_upper=hit_upper,
                            seconds=time.perf_counter() - t0, gammas=gs, abscissa=ab)


def _expansions(w: float, limit: float) -> int:
    """Solves of the weight loop's bracket search from ``w`` to ``limit`` [rad/s]: steps of 4, the last clipped."""
    n = 0
    while w != limit:
        w = min(w * 4.0, limit) if limit > w else max(w / 4.0, limit)
        n += 1
    return n


def _bisections(ratio: float, rel_tol: float) -> int:
    """Solves of the weight loop's log-bisection to bring ``hi / lo = ratio`` to ``<= 1 + rel_tol``."""
    n = 0
    while ratio > 1.0 + rel_tol:
        ratio = math.sqrt(ratio)
        n += 1
    return n


def design_wco(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet, *,
               wco_range_hz: tuple[float, float] = (0.01, 2000.0), rel_tol: float = 1e-3) -> tuple[float | None, float]:
    """Largest ``w_co,F`` [rad/s] at which a FIXED design meets the weights (``gamma < 1``), and its gamma.

    ``|W(j w)|`` grows with ``w_co`` at every frequency (for ``K_lf > K_hf``), so gamma of a fixed
    design is monotonic in ``w_co`` and a bisection finds the level.  Used to put a design that
    was not tuned by the weight loop (the manual lf recipe) on the same scale.  Returns
    ``(None, gamma at the lowest w_co)`` when even that fails.
    """
    lo, hi = (_TWO_PI * f for f in wco_range_hz)

    def gam(w: float) -> float:
        sp = synthesis_plant(axis, arch, weights.with_wco(w))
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


# --------------------------------------------------------------------------- manual lf recipe

def _first_crossing(fun, lo: float, hi: float, *, grow: float = 2.0, n_bisect: int = 40,
                    rel: float = 1e-4) -> tuple[float, float]:
    """Largest ``x`` (log-bisection) with ``fun(x) <= 0`` before the first ``x`` with ``fun(x) > 0``.

    ``fun(lo)`` must be ``<= 0``; scan upward by ``grow`` up to ``hi`` to bracket.
    """
    a = lo
    b = None
    x = lo
    while x < hi:
        x = min(x * grow, hi)
        if fun(x) > 0:
            b = x
            break
        a = x
    if b is None:
        return a, math.inf
    for _ in range(n_bisect):
        if b / a < 1 + rel:
            break
        m = math.sqrt(a * b)
        if fun(m) > 0:
            b = m
        else:
            a = m
    return a, b


def manual_lf(axis: AxisPlant, *, recipe: Mapping[str, float] | None = None) -> tuple[dict[str, float], list[str]]:
    """The paper's manual tuning recipe of the lf architecture.

    Step 1 (macro held, ``k_p = k_d = 0``): the largest force gain ``1/c_F`` whose force
    step response overshoots by at most ``step1_overshoot`` (1 %), the loop stable (the
    held macro's modes are uncontrollable then and left out of the stability check).
    Step 2 (macro active, ``T_filter``, ``k_d = kd_over_kp x k_p``): the largest ``k_p``
    whose force overshoot stays at or below ``step2_overshoot`` (10 %), the loop stable.

    Returns
    -------
    gains : dict
        Contract gains ``c_F, k_p, k_d, T_filter``.
    notes : list of str
        The recipe's choices and its intermediate results, for the output.
    """
    rc = dict(MANUAL_RECIPE)
    rc.update(recipe or {})
    T = rc["T_filter"]
    ratio = rc["kd_over_kp"]

    def os1(g: float) -> float:
        gains = {"c_F": 1.0 / g, "k_p": 0.0, "k_d": 0.0, "T_filter": T}
        A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"], macro=False)
        if spectral_abscissa(A) >= 0:
            return math.inf
        return step_overshoot(A, B[:, [0]], C, D[:, [0]]) - rc["step1_overshoot"]

    g_lo = 1e-7
    if os1(g_lo) > 0:
        raise InfeasibleError("manual lf recipe: even a force gain 1/c_F = 1e-7 m/(N s) overshoots; "
                              "check the plant")
    g1, g1_hi = _first_crossing(os1, g_lo, 10.0)
    if not math.isfinite(g1_hi):
        raise InfeasibleError("manual lf recipe step 1: the force step never overshoots up to 1/c_F = 10 m/(N s)")
    c_F = 1.0 / g1

    def os2(kp: float) -> float:
        gains = {"c_F": c_F, "k_p": kp, "k_d": ratio * kp, "T_filter": T}
        A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"])
        if spectral_abscissa(A) >= 0:
            return math.inf
        return step_overshoot(A, B[:, [0]], C, D[:, [0]]) - rc["step2_overshoot"]

    kp_lo = 1e-3
    if os2(kp_lo) > 0:
        raise InfeasibleError(f"manual lf recipe step 2: k_p = {kp_lo:g} 1/s already overshoots by more than "
                              f"{100 * rc['step2_overshoot']:g} %")
    kp, kp_hi = _first_crossing(os2, kp_lo, 1e4)
    gains = {"c_F": c_F, "k_p": kp, "k_d": ratio * kp, "T_filter": T}
    A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"])
    final_os = step_overshoot(A, B[:, [0]], C, D[:, [0]])
    notes = [
        f"manual lf recipe (paper, details per DESIGN.md section 4): step 1 with the macro held "
        f"(k_p = k_d = 0; its modes left out of the stability check) raises 1/c_F until the force step "
        f"overshoots by {100 * rc['step1_overshoot']:g} %: c_F = {c_F:.6g} N s/m",
        f"step 2: T_filter = {T * 1e3:g} ms, k_d = {ratio:g} s x k_p, raise k_p until the force overshoot "
        f"reaches {100 * rc['step2_overshoot']:g} %: k_p = {kp:.6g} 1/s, k_d = {ratio * kp:.6g} "
        f"(force overshoot {100 * final_os:.2f} %)",
    ]
    if not math.isfinite(kp_hi):
        notes.append("step 2: the overshoot never reached the target up to k_p = 1e4 1/s")
    return gains, notes


# --------------------------------------------------------------------------- tune

@dataclass(frozen=True)
class TuneResult:
    """Tuned gains of one architecture on one axis, with the figures that judge them.

    Attributes
    ----------
    arch, axis, method : str
        Architecture, axis name, ``"hinf"`` or ``"manual"``.
    gains : dict
        Contract gains in SI units (:attr:`~mmtool.architectures.spec.Architecture.units`):
        ``c_F*`` [N s/m] (the controller gain is ``1/c``; ``inf`` = zero gain),
        ``k_x``/``k_p`` [1/s], ``c_x``/``k_d`` [-], ``T_filter`` [s].
    signs : dict
        ``"+"``/``"-"``/``"0"`` per gain (free signs by default: a negative gain is not an error).
    gamma : float
        Exact worst-case ``||T_{r -> z}||_inf`` at ``wco_F_hz`` (AB13DD, closed loop rebuilt
        from ``gains``); for the manual method, the same norm under the same weights.
    wco_F_hz, wco_x_hz : float or None
        Crossovers of the force / position weights [Hz] (manual: the weights gamma refers to).
    analysis : LoopAnalysis
        Nominal-plant figures (bandwidth, resonance peak, channel norms, binding channel).
    weights : WeightSet
        The weights at ``wco_F_hz``.
    physical_signs : bool
        Whether the gains were bounded ``>= 0``.
    abscissa_max : float
        Required stability margin [1/s] (H-infinity method).
    robust : tuple of dict
        Per plant variant (robust tuning): label, gamma, bandwidth_hz, peak_db, stable.
    history : tuple of dict
        The weight loop's solves.
    notes : tuple of str
        Choices and caveats, for the output.
    seconds : float
        Wall time [s].
    export : DiscreteController or None
        Discretized blocks (``--export-rate``).
    """

    arch: str
    axis: str
    method: str
    gains: dict[str, float]
    signs: dict[str, str]
    gamma: float
    wco_F_hz: float | None
    wco_x_hz: float | None
    analysis: LoopAnalysis
    weights: WeightSet
    physical_signs: bool
    abscissa_max: float
    robust: tuple[dict[str, Any], ...] = ()
    history: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    export: Any = None

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB bandwidth of ``F_des -> F`` on the nominal plant [Hz] (first crossing)."""
        return self.analysis.bandwidth_hz

    @property
    def stable(self) -> bool:
        return self.analysis.stable and all(r["stable"] for r in self.robust)

    def to_dict(self) -> dict[str, Any]:
        """Contract JSON (DESIGN.md section 6) plus the figures behind it."""
        an = self.analysis
        d: dict[str, Any] = {
            "arch": self.arch,
            "axis": self.axis,
            "gains": dict(self.gains),
            "gamma": self.gamma,
            "wco_F_hz": self.wco_F_hz,
            "bandwidth_hz": an.bandwidth_hz,
            "stable": self.stable,
            "weights": self.weights.to_dict(),
            "method": self.method,
            "units": {k: get(self.arch).units[k] for k in self.gains},
            "signs": dict(self.signs),
            "physical_signs": self.physical_signs,
            "peak_db": an.peak_db,
            "peak_hz": an.bandwidth.peak_hz,
            "crossings_hz": list(an.bandwidth.crossings_hz),
            "shoulder_db": an.bandwidth.shoulder_db,
            "shoulder_hz": an.bandwidth.shoulder_hz,
            "binding": list(an.binding),
            "channel_norms": dict(an.channel_norms),
            "abscissa": an.abscissa,
            "loop_abscissa": an.loop_abscissa,
            "abscissa_max": self.abscissa_max,
            "wco_x_hz": self.wco_x_hz,
            "notes": list(self.notes),
            "seconds": self.seconds,
            "history": [dict(h) for h in self.history],
        }
        if self.robust:
            d["robust"] = [dict(r) for r in self.robust]
        if self.export is not None:
            d["export"] = self.export.to_dict()
        return d


def tune(plant: Plant | AxisPlant, *, arch: str, axis: str = "x", method: str = "hinf", scaling: str = "B",
         physical_signs: bool = False, abscissa: float = -0.05, robust: bool = False,
         wco_x_hz: float | None = None, export_rate_hz: float | None = None, starts: int = 8,
         warm_starts: int = 3, seed: int = 0, rel_tol: float = 0.01, K_hf_F: float | None = None,
         weights: WeightSet | None = None, progress=None) -> TuneResult:
    """Tune ``arch`` on one axis of ``plant`` (DESIGN.md section 4).

    Parameters
    ----------
    plant : Plant or AxisPlant
        The plant (the axis named ``axis`` is used) or one axis directly.
    arch : {"unified", "lf", "rb"}
        Architecture.
    axis : str
        Axis name in the plant, default ``"x"``.
    method : {"hinf", "manual"}
        ``"hinf"``: weight loop with fixed-structure H-infinity; ``"manual"``: the paper's
        manual recipe (lf only).
    scaling : {"A", "B"}
        Reference scaling (:mod:`~mmtool.tuning.weights`), default B.
    physical_signs : bool
        Bound every gain ``>= 0`` (default: free signs).
    abscissa : float
        Stability margin: every closed-loop pole (weights included) has ``Re <= abscissa`` [1/s].
    robust : bool
        One controller for all ``macro_variants x flexure_variants`` of the axis (worst case).
    wco_x_hz : float or None
        Fix ``w_co,x`` [Hz] instead of tying it to ``w_co,F``.
    export_rate_hz : float or None
        Also discretize the blocks at this rate [Hz] (:func:`~mmtool.architectures.discrete.discretize`).
    starts, warm_starts, seed, rel_tol :
        Weight-loop options (:func:`weight_loop`).
    K_hf_F : float or None
        High-frequency gain of the force weight (default: the paper's 10; scaling A needs < 1).
    weights : WeightSet, optional
        Custom weights (overrides ``scaling``, ``wco_x_hz`` and ``K_hf_F``).
    progress : callable, optional
        Progress callback.

    Raises
    ------
    OptionError
        Unknown arch / method / scaling, manual with another arch, robust without variants.
    InfeasibleError
        Infeasible weights, or no ``w_co,F`` reaches ``gamma < 1``.
    """
    t0 = time.perf_counter()
    spec = get(arch)
    arch = spec.name
    if method not in METHODS:
        raise OptionError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "manual" and arch != "lf":
        raise OptionError(f"--method manual: the paper's manual recipe is for --arch lf only, got --arch {arch}; "
                          f"use --method hinf")
    if method == "manual" and robust:
        raise OptionError("--robust: the manual lf recipe tunes one plant; use --method hinf for robust tuning")
    if not (isinstance(abscissa, (int, float)) and math.isfinite(abscissa) and abscissa < 0):
        raise OptionError(f"--abscissa: the stability margin must be a negative number [1/s], got {abscissa!r}; "
                          f"use e.g. -0.05")
    if wco_x_hz is not None and not (math.isfinite(wco_x_hz) and wco_x_hz > 0):
        raise OptionError(f"--wco-x: must be > 0 Hz, got {wco_x_hz!r}")
    ax = plant.axis(axis) if isinstance(plant, Plant) else plant
    if weights is None:
        kw = {} if K_hf_F is None else {"K_hf_F": float(K_hf_F)}
        weights = paper_weights(scaling=scaling, x_max=ax.rom_m, v_max=ax.v_max,
                                wco_x=None if wco_x_hz is None else _TWO_PI * wco_x_hz, **kw)
    else:
        from .weights import check_feasible

        check_feasible(weights)
    variants = plant_variants(ax) if robust else []
    if robust and len(variants) < 2:
        raise OptionError(f"--robust: axis {axis!r} has no macro_variants or flexure_variants to tune against "
                          f"(got {len(variants)} model); identify per position (mmtool identify MANIFEST) or drop --robust")
    notes: list[str] = []
    history: tuple = ()
    if method == "manual":
        gains, notes = manual_lf(ax)
        wl_wco, _ = design_wco(ax, arch, gains, weights)
        ws_eval = weights.with_wco(wl_wco) if wl_wco is not None else weights
        notes.append("gamma and wco_F_hz of the manual design: the largest w_co,F at which this fixed design "
                     "meets the same weights (gamma < 1); the recipe itself does not use them"
                     if wl_wco is not None else
                     f"the manual design meets the weights at no w_co,F >= 0.01 Hz (its force sensitivity peak "
                     f"exceeds F_norm/(K_hf,F F_ref)); gamma is given at w_co,F = {weights.F.wco_hz:g} Hz")
    else:
        axes = [a for _, a in variants] if robust else [ax]
        wl = weight_loop(axes, arch, weights, physical_signs=physical_signs, abscissa_max=abscissa,
                         starts=starts, warm_starts=warm_starts, seed=seed, rel_tol=rel_tol, progress=progress)
        gains = spec.gains_from_values(wl.theta)
        ws_eval = wl.weights
        wl_wco = wl.wco_F
        history = wl.history
        if wl.hit_upper:
            notes.append(f"gamma < 1 up to the top of the search range ({wl.wco_F / _TWO_PI:.4g} Hz): "
                         f"the weights do not limit this design")
        T = gains.get("T_filter")
        if T is not None and (abs(T - T_FILTER_BOUNDS[0]) <= 1e-6 * T_FILTER_BOUNDS[0] or T >= T_FILTER_BOUNDS[1] * (1 - 1e-6)):
            notes.append(f"T_filter = {T:.4g} s sits at its bound {T_FILTER_BOUNDS}: the optimizer wants a "
                         f"{'faster' if T < 0.5 else 'slower'} derivative filter")
        neg = [k for k, v in spec.signs(gains).items() if v == "-"]
        if neg:
            notes.append("negative gains (allowed: free signs): " + ", ".join(neg)
                         + "; --physical-signs bounds every gain >= 0")
    an = analyse(ax, arch, gains, ws_eval)
    bwr = an.bandwidth
    if len(bwr.crossings_hz) > 1:
        notes.append(f"|F/F_des| falls below -3 dB at {bwr.bandwidth_hz:.4g} Hz and rises above it again "
                     f"(crossings at {', '.join(f'{c:.4g}' for c in bwr.crossings_hz)} Hz; resonance peak "
                     f"{bwr.peak_db:.2f} dB at {bwr.peak_hz:.3g} Hz)")
    if bwr.shoulder_db is not None and bwr.shoulder_db < -2.0:
        notes.append(f"|F/F_des| has a shoulder at {bwr.shoulder_db:.2f} dB near {bwr.shoulder_hz:.3g} Hz, "
                     f"above the -3 dB level: a slightly different design would have its -3 dB bandwidth "
                     f"there instead of at {bwr.bandwidth_hz:.4g} Hz")
    robust_rows = []
    if robust:
        for label, a in variants:
            r = analyse(a, arch, gains, ws_eval)
            robust_rows.append({"label": label, "gamma": r.gamma, "bandwidth_hz": r.bandwidth_hz,
                                "peak_db": r.peak_db, "stable": r.stable})
    gamma = max([an.gamma] + [r["gamma"] for r in robust_rows])
    export = None
    if export_rate_hz is not None:
        from ..architectures.discrete import discretize

        export = discretize(arch, gains, export_rate_hz, bandwidth_hz=an.bandwidth_hz)
        notes.extend(export.warnings)
    return TuneResult(arch=arch, axis=axis, method=method, gains=gains, signs=spec.signs(gains),
                      gamma=gamma, wco_F_hz=None if wl_wco is None else wl_wco / _TWO_PI,
                      wco_x_hz=None if wl_wco is None else (ws_eval.x.wco_hz),
                      analysis=an, weights=ws_eval, physical_signs=physical_signs, abscissa_max=abscissa,
                      robust=tuple(robust_rows), history=history, notes=tuple(notes),
                      seconds=time.perf_counter() - t0, export=export)


def tune_axes(plant: Plant, axes: Sequence[str] | None = None, **options: Any) -> dict[str, TuneResult]:
    """:func:`tune` on several axes (default: all axes of the plant), same options."""
    names = list(plant.axes) if axes is None else list(axes)
    return {a: tune(plant, axis=a, **options) for a in names}
