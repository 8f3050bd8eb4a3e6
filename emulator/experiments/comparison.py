"""The paper's overall comparison table (:func:`comparison_table`): emulated results per
architecture, relative improvements of unified over lf and rb, the paper's values
(:data:`PAPER`) next to them, and the CSV form (:meth:`ComparisonTable.to_csv`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from ...architectures.paper import PAPER_NAMES as ARCHITECTURES
from ..metrics import relative_improvement
from .bandwidth import BandwidthResult
from .common import Summary

__all__ = ["PAPER", "ComparisonRow", "ComparisonTable", "comparison_table"]


#: The paper's Table "overall comparison" (values and relative improvements of unified, in %).
PAPER: dict[tuple[str, str], dict[str, float | None]] = {
    ("bandwidth", "cutoff_hz"): dict(unified=17.34, lf=8.13, rb=1.39, impr_lf=113, impr_rb=1150),
    ("collision_inside", "t_contact"): dict(unified=0.11, lf=0.33, rb=0.90, impr_lf=68, impr_rb=88),
    ("collision_inside", "force_rmse"): dict(unified=2.06, lf=2.85, rb=5.63, impr_lf=28, impr_rb=63),
    ("collision_inside", "t_force"): dict(unified=1.32, lf=1.69, rb=3.55, impr_lf=22, impr_rb=63),
    ("collision_inside", "t_xp"): dict(unified=0.51, lf=1.41, rb=None, impr_lf=64, impr_rb=None),
    ("collision_outside", "t_contact"): dict(unified=1.40, lf=2.46, rb=5.31, impr_lf=43, impr_rb=74),
    ("collision_outside", "force_rmse"): dict(unified=6.86, lf=9.30, rb=12.92, impr_lf=26, impr_rb=47),
    ("collision_outside", "t_force"): dict(unified=2.79, lf=4.31, rb=8.14, impr_lf=35, impr_rb=66),
    ("collision_outside", "t_xp"): dict(unified=1.87, lf=3.96, rb=None, impr_lf=53, impr_rb=None),
    ("trajectory", "max_force_error"): dict(unified=1.51, lf=1.25, rb=8.42, impr_lf=-21, impr_rb=82),
    ("trajectory", "force_rmse"): dict(unified=0.36, lf=0.22, rb=1.89, impr_lf=-61, impr_rb=81),
    ("trajectory", "xp_rmse"): dict(unified=3.43e-5, lf=5.19e-5, rb=None, impr_lf=34, impr_rb=None),
    ("peg-in-hole", "t_insert"): dict(unified=6.56, lf=19.35, rb=29.77, impr_lf=66, impr_rb=78),
    ("gear", "t_total_best"): dict(unified=63.50, lf=85.10, rb=138.50, impr_lf=25, impr_rb=54),
    ("gear", "t_gear1_best"): dict(unified=10.40, lf=19.30, rb=37.00, impr_lf=46, impr_rb=72),
    ("gear", "t_gear2_best"): dict(unified=14.10, lf=27.70, rb=62.00, impr_lf=49, impr_rb=77),
    ("board", "t_total_best"): dict(unified=26.70, lf=27.90, rb=40.00, impr_lf=4, impr_rb=33),
    ("board", "t_board_best"): dict(unified=5.70, lf=6.90, rb=19.10, impr_lf=17, impr_rb=70),
}
_NONE = dict(unified=None, lf=None, rb=None, impr_lf=None, impr_rb=None)
#: Extra rows of mmtool (not in the paper's table): force settling and impact peak.
for _k in ("collision_inside", "collision_outside"):
    PAPER[(_k, "t_force_settled")] = dict(_NONE)
    PAPER[(_k, "max_force")] = dict(_NONE)
#: Extra rows of mmtool: how many runs of each assembly task were inserted within the time limit.
for _k in ("peg-in-hole", "gear", "board"):
    PAPER[(_k, "inserted")] = dict(_NONE)
#: Extra rows of mmtool: the assembly tasks' lateral forces (whole run, and after the tool entered
#: the part's first opening) and the free-air experiments (docs/experiments.md, "Free air").
for _k in ("peg-in-hole", "gear", "board"):
    PAPER[(_k, "lateral_rms")] = dict(_NONE)
    PAPER[(_k, "lateral_rms_engaged")] = dict(_NONE)
for _m in ("max_xp", "end_stop_runs", "t_end_stop", "end_stop_axes"):
    PAPER[("free-air-hold", _m)] = dict(_NONE)
for _m in ("t_band", "max_travel"):
    PAPER[("free-air-step", _m)] = dict(_NONE)

#: Rows of the table: (experiment key, metric, label, unit, higher is better).
_ROWS = (
    ("bandwidth", "cutoff_hz", "-3 dB cutoff frequency", "Hz", True),
    ("collision_inside", "t_contact", "contact established", "s", False),
    ("collision_inside", "force_rmse", "RMSE force", "N", False),
    ("collision_inside", "t_force", "desired force reached", "s", False),
    ("collision_inside", "t_xp", "desired position xp reached", "s", False),
    ("collision_outside", "t_contact", "contact established", "s", False),
    ("collision_outside", "force_rmse", "RMSE force", "N", False),
    ("collision_outside", "t_force", "desired force reached", "s", False),
    ("collision_outside", "t_xp", "desired position xp reached", "s", False),
    ("trajectory", "max_force_error", "maximum force error", "N", False),
    ("trajectory", "force_rmse", "RMSE force", "N", False),
    ("trajectory", "xp_rmse", "RMSE position xp", "m", False),
    ("peg-in-hole", "t_insert", "task time", "s", False),
    ("gear", "t_total_best", "total time (best, + transfer)", "s", False),
    ("gear", "t_gear1_best", "gear 1 installed (best)", "s", False),
    ("gear", "t_gear2_best", "gear 2 installed (best)", "s", False),
    ("board", "t_total_best", "total time (best, + transfer)", "s", False),
    ("board", "t_board_best", "board installed (best)", "s", False),
    ("collision_inside", "t_force_settled", "force settled (mmtool)", "s", False),
    ("collision_inside", "max_force", "impact peak (mmtool)", "N", False),
    ("collision_outside", "t_force_settled", "force settled (mmtool)", "s", False),
    ("collision_outside", "max_force", "impact peak (mmtool)", "N", False),
    ("peg-in-hole", "inserted", "runs inserted (mmtool)", "-", True),
    ("gear", "inserted", "runs inserted (mmtool)", "-", True),
    ("board", "inserted", "runs inserted (mmtool)", "-", True),
    ("peg-in-hole", "lateral_rms", "lateral RMS (mmtool)", "N", False),
    ("peg-in-hole", "lateral_rms_engaged", "lateral RMS engaged (mmtool)", "N", False),
    ("gear", "lateral_rms", "lateral RMS (mmtool)", "N", False),
    ("gear", "lateral_rms_engaged", "lateral RMS engaged (mmtool)", "N", False),
    ("board", "lateral_rms", "lateral RMS (mmtool)", "N", False),
    ("board", "lateral_rms_engaged", "lateral RMS engaged (mmtool)", "N", False),
    ("free-air-hold", "max_xp", "largest |xp| (mmtool)", "m", False),
    ("free-air-hold", "end_stop_runs", "runs at an end stop (mmtool)", "-", False),
    ("free-air-hold", "t_end_stop", "end stop reached (mmtool)", "s", True),
    ("free-air-hold", "end_stop_axes", "axes at an end stop (mmtool)", "-", False),
    ("free-air-step", "t_band", "xp in 2 % band (mmtool)", "s", False),
    ("free-air-step", "max_travel", "tool travel (mmtool)", "m", False),
)


@dataclass(frozen=True)
class ComparisonRow:
    """One metric of the overall comparison: emulated mean (and std) per architecture, the
    relative improvement of unified over lf and rb [%], and the paper's values."""

    experiment: str
    metric: str
    label: str
    unit: str
    higher_is_better: bool
    values: Mapping[str, float | None]
    std: Mapping[str, float | None]
    improvement: Mapping[str, float | None]
    paper: Mapping[str, float | None]
    paper_improvement: Mapping[str, float | None]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "metric": self.metric, "label": self.label,
                "unit": self.unit, "higher_is_better": self.higher_is_better,
                "values": dict(self.values), "std": dict(self.std), "improvement": dict(self.improvement),
                "paper": dict(self.paper), "paper_improvement": dict(self.paper_improvement)}


_CSV_COLUMNS = ("experiment", "metric", "unit", "unified", "lf", "rb", "unified_std", "lf_std", "rb_std",
                "improvement_vs_lf_percent", "improvement_vs_rb_percent", "paper_unified", "paper_lf",
                "paper_rb", "paper_improvement_vs_lf_percent", "paper_improvement_vs_rb_percent")


@dataclass(frozen=True)
class ComparisonTable:
    """The paper's overall comparison, emulated (rows in the paper's order)."""

    rows: tuple[ComparisonRow, ...]

    def row(self, experiment: str, metric: str) -> ComparisonRow:
        for r in self.rows:
            if r.experiment == experiment and r.metric == metric:
                return r
        raise KeyError(f"no row {experiment}/{metric}")

    def to_dict(self) -> dict[str, Any]:
        return {"rows": [r.to_dict() for r in self.rows],
                "improvement": "unified vs other: 100 (other - unified) / other for lower-is-better "
                               "metrics, 100 (unified - other) / other for the bandwidth"}

    def to_csv(self) -> str:
        """CSV text (header + one row per metric; empty cells for missing values)."""
        def fmt(v):
            return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.6g}"

        lines = [",".join(_CSV_COLUMNS)]
        for r in self.rows:
            cells = [r.experiment, r.metric, r.unit]
            cells += [fmt(r.values.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.std.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.improvement.get("lf")), fmt(r.improvement.get("rb"))]
            cells += [fmt(r.paper.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.paper_improvement.get("lf")), fmt(r.paper_improvement.get("rb"))]
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def _metric_of(result: Any, metric: str) -> Summary | None:
    if result is None:
        return None
    if isinstance(result, BandwidthResult):
        return result.cutoff_hz if metric == "cutoff_hz" else None
    summ = getattr(result, "summary", None)
    return summ.get(metric) if summ is not None else None


def comparison_table(results: Mapping[str, Mapping[str, Any]]) -> ComparisonTable:
    """Build the overall comparison from experiment results.

    Parameters
    ----------
    results : mapping
        ``results[key][arch]`` with ``key`` one of ``"bandwidth"``, ``"collision_inside"``,
        ``"collision_outside"``, ``"trajectory"``, ``"peg-in-hole"``, ``"gear"``, ``"board"``,
        ``"free-air-hold"``, ``"free-air-step"`` and the result objects of the experiment
        functions; missing entries give empty cells.
    """
    rows = []
    for key, metric, label, unit, hib in _ROWS:
        per = results.get(key, {})
        vals, stds = {}, {}
        for a in ARCHITECTURES:
            s = _metric_of(per.get(a), metric)
            vals[a] = None if s is None else s.mean
            stds[a] = None if s is None else s.std
        impr = {o: relative_improvement(vals["unified"], vals[o], higher_is_better=hib) for o in ("lf", "rb")}
        pp = PAPER[(key, metric)]
        rows.append(ComparisonRow(experiment=key, metric=metric, label=label, unit=unit, higher_is_better=hib,
                                  values=vals, std=stds, improvement=impr,
                                  paper={a: pp[a] for a in ARCHITECTURES},
                                  paper_improvement={"lf": pp["impr_lf"], "rb": pp["impr_rb"]}))
    return ComparisonTable(rows=tuple(rows))
