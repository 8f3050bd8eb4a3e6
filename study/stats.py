"""Summaries with their uncertainty: Wilson intervals of success rates, Kaplan-Meier medians of
censored task times, paired comparisons of two architectures by seed
(``docs/experiments.md``, "Studies", summaries).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["Z95", "Interval", "wilson", "km_median", "Paired", "paired", "value_summary"]

#: The standard normal quantile of a two-sided 95 % interval.
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Interval:
    """An estimate with a two-sided interval (``low``, ``high``)."""

    estimate: float | None
    low: float | None
    high: float | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def wilson(k: int, n: int, z: float = Z95) -> Interval:
    """Success rate ``k / n`` with its Wilson score interval (Wilson 1927, *J. Am. Stat. Assoc.*
    22: 209-212): the interval of the rates a score test at level ``z`` does not reject; unlike
    the normal approximation it stays inside [0, 1] and is not empty at ``k = 0`` or ``k = n``.

    ``n = 0``: no estimate (all ``None``).
    """
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"wilson: need 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return Interval(None, None, None)
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half))


def km_median(times: Sequence[float], events: Sequence[bool]) -> float | None:
    """Kaplan-Meier median of censored times (Kaplan & Meier 1958, *J. Am. Stat. Assoc.* 53:
    457-481).

    ``times[i]`` is when run ``i`` ended: its task time if ``events[i]`` (it inserted), else the
    time it was censored at (its time limit: it had not inserted by then).  The survival
    ``S(t) = prod_{t_j <= t} (1 - d_j / n_j)`` over the distinct event times ``t_j`` (``d_j``
    events among the ``n_j`` runs still at risk; a run censored at ``t_j`` is at risk there);
    the median is the first ``t`` with ``S(t) <= 1/2``, ``None`` when ``S`` stays above 1/2
    (fewer than half inserted: the median lies beyond the time limit).
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(events, dtype=bool)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError("km_median: times and events must be 1-D of equal length")
    if np.any(~np.isfinite(t)):
        raise ValueError("km_median: every time must be finite (a censored run has its time limit)")
    s = 1.0
    for tj in np.unique(t[e]):
        n_at_risk = int(np.sum(t >= tj))
        d = int(np.sum(e & (t == tj)))
        s *= 1.0 - d / n_at_risk
        if s <= 0.5 + 1e-12:
            return float(tj)
    return None


@dataclass(frozen=True)
class Paired:
    """Architecture ``a`` against ``b`` on one metric over runs paired by seed.

    ``a_better``/``b_better``: pairs one won; ``ties``: equal values (both succeeded in the same
    time: times are whole controller periods); ``both_failed``: neither succeeded (or neither has
    a value); ``one_missing``: one has no value on a metric without success (e.g. ``t_xp`` of rb).
    ``p_a_better``: ``a_better / decided`` with its Wilson interval, ``decided`` the pairs
    neither tied nor both failed nor one missing.
    """

    a: str
    b: str
    metric: str
    n: int
    a_better: int
    b_better: int
    ties: int
    both_failed: int
    one_missing: int
    p_a_better: Interval

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["p_a_better"] = self.p_a_better.to_dict()
        return d


def paired(a: str, b: str, metric: str, va: Sequence[float], vb: Sequence[float], better: str, *,
           sa: Sequence[bool] | None = None, sb: Sequence[bool] | None = None) -> Paired:
    """Compare ``va`` with ``vb`` pair by pair (the same seed at the same point).

    Parameters
    ----------
    va, vb : sequence of float
        The metric of each pair (NaN: no value).
    better : {"lower", "higher"}
        Which value wins.
    sa, sb : sequence of bool, optional
        Success of each run (assembly tasks): a success beats a failure whatever the times;
        without them a missing value counts as a failure only if both are missing.
    """
    if better not in ("lower", "higher"):
        raise ValueError(f"paired: better must be 'lower' or 'higher', got {better!r}")
    x = np.asarray(va, dtype=float)
    y = np.asarray(vb, dtype=float)
    if x.shape != y.shape:
        raise ValueError("paired: va and vb must pair up (equal lengths)")
    if sa is None:
        oka, okb = np.isfinite(x), np.isfinite(y)
    else:
        oka = np.asarray(sa, dtype=bool) & np.isfinite(x)
        okb = np.asarray(sb, dtype=bool) & np.isfinite(y)
    both = oka & okb
    sign = np.where(both, np.sign(x - y) * (1 if better == "lower" else -1), 0)  # -1: a better
    a_w = int(np.sum(both & (sign < 0)))
    b_w = int(np.sum(both & (sign > 0)))
    ties = int(np.sum(both & (sign == 0)))
    failed = int(np.sum(~oka & ~okb))
    one = int(np.sum(oka ^ okb))
    if sa is not None:  # a success beats a failure
        a_w += int(np.sum(oka & ~okb))
        b_w += int(np.sum(~oka & okb))
        one = 0
    return Paired(a, b, metric, int(x.size), a_w, b_w, ties, failed, one, wilson(a_w, a_w + b_w))


def value_summary(values: Sequence[float]) -> dict[str, Any]:
    """Mean with its 95 % t interval, std, median, 5 % and 95 % quantiles of the finite values;
    ``n_missing`` the others."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    f = v[np.isfinite(v)]
    out: dict[str, Any] = {"n": int(f.size), "n_missing": int(v.size - f.size)}
    if f.size == 0:
        return {**out, "mean": None, "mean_low": None, "mean_high": None, "std": None, "median": None,
                "q05": None, "q95": None}
    m = float(f.mean())
    sd = float(f.std(ddof=1)) if f.size > 1 else 0.0
    h = float(stats.t.ppf(0.975, f.size - 1) * sd / math.sqrt(f.size)) if f.size > 1 else None
    return {**out, "mean": m, "mean_low": None if h is None else m - h, "mean_high": None if h is None else m + h,
            "std": sd, "median": float(np.median(f)), "q05": float(np.quantile(f, 0.05)),
            "q95": float(np.quantile(f, 0.95))}
