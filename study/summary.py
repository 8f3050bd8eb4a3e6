"""Summaries of a study's tidy table (one row per run): per point, architecture and experiment,
the paired comparisons of the architectures, and the crossings of a success level along a
swept parameter (``docs/experiments.md``, "Studies").
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..emulator.experiments.assembly import TASKS
from .spec import PARAMETERS
from .stats import km_median, paired, value_summary, wilson
from .task import METRICS

#: Assembly metrics censored at the time limit (a run that did not insert has no time).
CENSORED = ("time_s", "t_engage_s")

__all__ = ["CENSORED", "point_summaries", "pair_summaries", "crossings", "summarize", "swept_columns"]


def swept_columns(df) -> list[str]:
    """The parameter columns of the table that vary (in the table's order)."""
    return [c for c in df.columns if c in PARAMETERS and df[c].nunique(dropna=True) > 1]


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (np.floating, np.integer)):
        return _clean(x.item())
    return x


def point_summaries(df) -> list[dict[str, Any]]:
    """One entry per (point, experiment, arch): the parameters, ``n``; assembly: ``successes``,
    the success rate with its Wilson interval, the Kaplan-Meier median of the censored task
    times and, side by side, the median time among the successes; every metric's
    :func:`~.stats.value_summary`, except the censored times :data:`CENSORED` of the assembly
    tasks (a mean over the successes alone would reward failing the slow runs)."""
    params = [c for c in df.columns if c in PARAMETERS or c in ("draw", "robot_period_snapped", "robot_delay_snapped")]
    out = []
    for (point, kind, arch), g in df.groupby(["point", "experiment", "arch"], sort=True):
        e: dict[str, Any] = {"point": int(point), "experiment": kind, "arch": arch, "n": int(len(g))}
        e.update({c: _clean(g[c].iloc[0]) for c in params})
        if kind in TASKS:
            s = g["success"].astype(bool).to_numpy()
            k = int(s.sum())
            w = wilson(k, len(s))
            e.update({"successes": k, "success_rate": w.estimate, "success_low": w.low, "success_high": w.high,
                      "km_median_s": km_median(g["observed_s"].to_numpy(float), s),
                      "median_time_successes_s": float(np.median(g["time_s"][s])) if k else None})
        for m, unit, _ in METRICS[kind]:
            if kind in TASKS and m in CENSORED:
                continue  # censored at the time limit: the Kaplan-Meier median above, never a mean of the successes
            vs = value_summary(g[m].to_numpy(float))
            e.update({f"{m}_{q}": _clean(vs[q]) for q in ("mean", "mean_low", "mean_high", "std", "median",
                                                         "q05", "q95", "n")})
        out.append(e)
    return out


def pair_summaries(df, *, by_point: bool = False) -> list[dict[str, Any]]:
    """For each experiment, metric and pair of architectures, the paired comparison by seed
    (:func:`~.stats.paired`), pooled over the points (``by_point``: per point as well)."""
    out = []
    archs = sorted(df["arch"].unique())
    keys = ["experiment", "point"] if by_point else ["experiment"]
    for key, g in df.groupby(keys, sort=True):
        kind = key[0] if isinstance(key, tuple) else key
        wide = {a: g[g["arch"] == a].set_index(["point", "rep"]).sort_index() for a in archs}
        for a, b in itertools.combinations(archs, 2):
            ia, ib = wide[a], wide[b]
            idx = ia.index.intersection(ib.index)
            if not len(idx):
                continue
            xa, xb = ia.loc[idx], ib.loc[idx]
            for m, _, better in METRICS[kind]:
                if kind in TASKS and m != "time_s":
                    continue
                kw = {}
                if kind in TASKS:
                    kw = {"sa": xa["success"].astype(bool).to_numpy(), "sb": xb["success"].astype(bool).to_numpy()}
                p = paired(a, b, m, xa[m].to_numpy(float), xb[m].to_numpy(float), better, **kw)
                d = {"experiment": kind, **p.to_dict()}
                if by_point:
                    d["point"] = int(key[1])
                out.append(d)
    return out


def crossings(rows: Sequence[Mapping[str, Any]], axis: str, level: float = 0.9) -> list[dict[str, Any]]:
    """Where the success rate crosses ``level`` along the swept ``axis``, per experiment,
    architecture and combination of the other swept parameters.

    Between two neighbouring values with rates on either side of ``level`` the crossing is
    interpolated linearly; a value with a rate exactly at ``level`` is a crossing itself.
    Success need not be monotonic, so every crossing is listed, each with its direction
    (``"up"``: the rate rises through ``level`` as ``axis`` grows).
    """
    others = sorted({k for r in rows for k in r if k in PARAMETERS and k != axis})
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        if r.get("success_rate") is None or r.get(axis) is None:
            continue
        groups.setdefault((r["experiment"], r["arch"], r.get("draw", 0), *(r.get(o) for o in others)), []).append(r)
    out = []
    for key, rs in sorted(groups.items(), key=lambda kv: tuple(str(x) for x in kv[0])):
        rs = sorted(rs, key=lambda r: r[axis])
        x = [r[axis] for r in rs]
        y = [r["success_rate"] for r in rs]
        found = []
        for i in range(len(x)):
            if y[i] == level:
                found.append((x[i], "at"))
            if i + 1 < len(x) and (y[i] - level) * (y[i + 1] - level) < 0:
                xc = x[i] + (level - y[i]) * (x[i + 1] - x[i]) / (y[i + 1] - y[i])
                found.append((xc, "up" if y[i + 1] > y[i] else "down"))
        out.append({"experiment": key[0], "arch": key[1], "draw": key[2],
                    **{o: v for o, v in zip(others, key[3:])}, "axis": axis, "level": level,
                    "values": x, "rates": y, "crossings": [{"at": c, "direction": d} for c, d in found],
                    "always_above": all(v > level for v in y), "always_below": all(v < level for v in y)})
    return out


def summarize(df) -> dict[str, Any]:
    """Everything ``summary.json`` holds: the points, the pairs (pooled and per point), and for a
    swept friction the crossings of 90 % success."""
    pts = point_summaries(df)
    out: dict[str, Any] = {"points": pts, "pairs": pair_summaries(df), "pairs_by_point": pair_summaries(df, by_point=True)}
    sw = swept_columns(df)
    out["swept"] = sw
    if "friction" in sw and any(p["experiment"] in TASKS for p in pts):
        out["crossings_90"] = crossings(pts, "friction", 0.9)
    return out
