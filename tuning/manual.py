"""The paper's manual tuning recipe of the lf architecture (:func:`manual_lf`).

Manual method (lf only; the paper's recipe, details fixed in ``docs/tuning.md`` section 4):
step 1, macro held (its modes are then uncontrollable and left out of the
stability check), raise the force gain ``1/c_F`` until the force step response
overshoots by 1 %; step 2, with ``T_filter = 10 ms`` and ``k_d = 0.1 s x k_p``,
raise ``k_p`` until the force overshoot reaches 10 %.
"""

from __future__ import annotations

import math
from typing import Mapping

from ..errors import InfeasibleError
from ..models import AxisPlant
from .analysis import step_overshoot
from .hinfnorm import spectral_abscissa
from .loops import closed_loop_matrices

__all__ = ["MANUAL_RECIPE", "manual_lf"]

#: Choices of the manual lf recipe (the paper leaves them open; ``docs/tuning.md`` section 4).
MANUAL_RECIPE = {
    "step1_overshoot": 0.01,     # force overshoot that ends step 1 (macro held)
    "step2_overshoot": 0.10,     # force overshoot that ends step 2
    "T_filter": 0.01,            # s
    "kd_over_kp": 0.1,           # s: k_d = 0.1 s x k_p
}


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


def manual_lf(axis: AxisPlant, *, recipe: Mapping[str, float] | None = None,
              lag=None, accept=None) -> tuple[dict[str, float], list[str]]:
    """The paper's manual tuning recipe of the lf architecture.

    Step 1 (macro held, ``k_p = k_d = 0``): the largest force gain ``1/c_F`` whose force
    step response overshoots by at most ``step1_overshoot`` (1 %), the loop stable (the
    held macro's modes are uncontrollable then and left out of the stability check).
    Step 2 (macro active, ``T_filter``, ``k_d = kd_over_kp x k_p``): the largest ``k_p``
    whose force overshoot stays at or below ``step2_overshoot`` (10 %), the loop stable.

    ``lag`` (:class:`~mmtool.tuning.interface.CommandLag`): the command delays of the robot
    interface; the recipe runs on the same model as the H-infinity tuning.  ``accept(gains) ->
    None | str`` is a further requirement (the delay margin, docs/tuning.md section 9): step 2
    then raises ``k_p`` only as long as it holds, and stops below the overshoot target if it
    binds first (the notes say so).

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
        A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"], macro=False, lag=lag)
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

    refused: list[tuple[float, str]] = []

    def os2(kp: float) -> float:
        gains = {"c_F": c_F, "k_p": kp, "k_d": ratio * kp, "T_filter": T}
        A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"], lag=lag)
        if spectral_abscissa(A) >= 0:
            return math.inf
        over = step_overshoot(A, B[:, [0]], C, D[:, [0]]) - rc["step2_overshoot"]
        if over <= 0 and accept is not None:
            why = accept(gains)
            if why:
                refused.append((kp, why))
                return 1.0
        return over

    kp_lo = 1e-3
    if os2(kp_lo) > 0:
        if refused:
            raise InfeasibleError(f"manual lf recipe step 2: already at k_p = {kp_lo:g} 1/s {refused[-1][1]}")
        raise InfeasibleError(f"manual lf recipe step 2: k_p = {kp_lo:g} 1/s already overshoots by more than "
                              f"{100 * rc['step2_overshoot']:g} %")
    kp, kp_hi = _first_crossing(os2, kp_lo, 1e4)
    gains = {"c_F": c_F, "k_p": kp, "k_d": ratio * kp, "T_filter": T}
    A, B, C, D = closed_loop_matrices(axis, "lf", gains, outputs=["F"], lag=lag)
    final_os = step_overshoot(A, B[:, [0]], C, D[:, [0]])
    notes = [
        f"manual lf recipe (paper, details per docs/tuning.md section 4): step 1 with the macro held "
        f"(k_p = k_d = 0; its modes left out of the stability check) raises 1/c_F until the force step "
        f"overshoots by {100 * rc['step1_overshoot']:g} %: c_F = {c_F:.6g} N s/m",
        f"step 2: T_filter = {T * 1e3:g} ms, k_d = {ratio:g} s x k_p, raise k_p until the force overshoot "
        f"reaches {100 * rc['step2_overshoot']:g} %: k_p = {kp:.6g} 1/s, k_d = {ratio * kp:.6g} "
        f"(force overshoot {100 * final_os:.2f} %)",
    ]
    if not math.isfinite(kp_hi):
        notes.append("step 2: the overshoot never reached the target up to k_p = 1e4 1/s")
    bound = [w for k, w in refused if k >= kp_hi * (1 - 1e-9)] if math.isfinite(kp_hi) else []
    if bound:
        notes.append(f"step 2 stopped below the {100 * rc['step2_overshoot']:g} % overshoot target by a "
                     f"requirement: at k_p = {kp_hi:.6g} 1/s {bound[-1]}")
    return gains, notes
