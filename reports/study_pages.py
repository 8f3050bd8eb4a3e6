"""The report of a study (``mmtool study`` writes ``DIR/report.pdf``): success-rate heatmaps over
two swept parameters per architecture, curves with their interval bands over one parameter,
and the Monte Carlo distribution of each metric with the nominal value marked.

It draws the study's ``summary.json`` (:func:`mmtool.study.summary.summarize`) and its tidy
table; it computes nothing that is not in them except the per-draw aggregates of a Monte Carlo.
"""

from __future__ import annotations

import io as _io
import os
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure

from ..emulator.experiments.assembly import TASKS
from ..study.spec import units
from ..study.task import METRICS
from .figures import ARCH_COLORS, PAGE, STYLE, text_page

__all__ = ["heatmap_figure", "curves_figure", "mc_figure", "study_figures", "build_study_report"]


def _label(name: str) -> str:
    u = units().get(name, "")
    return f"{name} [{u}]" if u else name


def _archs(points: Sequence[Mapping[str, Any]]) -> list[str]:
    return sorted({p["arch"] for p in points})


def heatmap_figure(points: Sequence[Mapping[str, Any]], kind: str, x: str, y: str) -> Figure:
    """Success rate of ``kind`` over the swept ``x`` and ``y``, one panel per architecture, each
    cell annotated with the rate and its 95 % Wilson interval (pooled over other parameters)."""
    pts = [p for p in points if p["experiment"] == kind and p.get("draw", 0) == 0]
    archs = _archs(pts)
    xs = sorted({p[x] for p in pts})
    ys = sorted({p[y] for p in pts})
    with rc_context(STYLE):
        fig = Figure(figsize=PAGE, layout="constrained")
        fig.suptitle(f"{kind}: success rate [%] over {x} and {y}, {int(max(p['n'] for p in pts))} runs per point "
                     f"(95 % Wilson intervals: the curves' bands)")
        axs = fig.subplots(1, len(archs), squeeze=False)[0]
        for ax, arch in zip(axs, archs):
            k = np.zeros((len(ys), len(xs)))
            n = np.zeros_like(k)
            for p in pts:
                if p["arch"] == arch:
                    i, j = ys.index(p[y]), xs.index(p[x])
                    k[i, j] += p["successes"]
                    n[i, j] += p["n"]
            rate = np.where(n > 0, k / np.maximum(n, 1), np.nan)
            im = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="viridis", aspect="auto")
            from ..study.stats import wilson

            wide = len(xs) * len(archs) > 15  # too narrow a cell for the interval: the rate alone
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if n[i, j]:
                        w = wilson(int(k[i, j]), int(n[i, j]))
                        txt = f"{100 * w.estimate:.0f}" if wide else \
                            f"{100 * w.estimate:.0f}%\n[{100 * w.low:.0f}, {100 * w.high:.0f}]"
                        ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                                color="white" if w.estimate < 0.6 else "black")
            ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs], rotation=45)
            ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
            ax.set_xlabel(_label(x))
            ax.set_ylabel(_label(y))
            ax.set_title(arch, color=ARCH_COLORS.get(arch, "black"))
        fig.colorbar(im, ax=list(axs), shrink=0.8, label="success rate")
    return fig


def curves_figure(points: Sequence[Mapping[str, Any]], kind: str, x: str, group: str | None) -> Figure:
    """Over the swept ``x``: the success rate with its Wilson band (assembly tasks) or each
    metric's mean with its 95 % t band, one panel per architecture (assembly) or metric, one
    line per value of ``group`` (another swept parameter)."""
    pts = [p for p in points if p["experiment"] == kind and p.get("draw", 0) == 0]
    archs = _archs(pts)
    gvals = sorted({p.get(group) for p in pts}) if group else [None]
    with rc_context(STYLE):
        fig = Figure(figsize=PAGE, layout="constrained")
        if kind in TASKS:
            fig.suptitle(f"{kind}: success rate over {x} (band: 95 % Wilson interval)")
            axs = fig.subplots(1, len(archs), squeeze=False, sharey=True)[0]
            panels = [(ax, a, "success") for ax, a in zip(axs, archs)]
        else:
            ms = [m for m, _, _ in METRICS[kind]]
            fig.suptitle(f"{kind}: metrics over {x} (band: 95 % interval of the mean)")
            axs = fig.subplots(1, len(ms), squeeze=False)[0]
            panels = [(ax, None, m) for ax, m in zip(axs, ms)]
        cmap = __import__("matplotlib").colormaps["viridis"]
        for ax, arch, m in panels:
            for gi, gv in enumerate(gvals):
                for a in ([arch] if arch else archs):
                    sel = sorted((p for p in pts if p["arch"] == a and (group is None or p.get(group) == gv)),
                                 key=lambda p: p[x])
                    if not sel:
                        continue
                    xv = np.array([p[x] for p in sel], dtype=float)
                    if m == "success":
                        yv, lo, hi = ([p[f"success_{q}"] if q != "rate" else p["success_rate"] for p in sel]
                                      for q in ("rate", "low", "high"))
                        color = cmap(gi / max(1, len(gvals) - 1)) if group else ARCH_COLORS.get(a)
                        lab = f"{group} = {gv:.3g}" if group else a
                    else:
                        yv, lo, hi = ([p.get(f"{m}_{q}") for p in sel] for q in ("mean", "mean_low", "mean_high"))
                        color = ARCH_COLORS.get(a)
                        lab = a if gi == 0 else None
                    f = lambda v: np.array([np.nan if z is None else z for z in v], dtype=float)  # noqa: E731
                    yv, lo, hi = f(yv), f(lo), f(hi)
                    ls = "-" if m == "success" or gi == 0 else ["--", ":", "-."][(gi - 1) % 3]
                    ax.plot(xv, yv, ls, marker="o", ms=3, color=color, label=lab)
                    ax.fill_between(xv, lo, hi, color=color, alpha=0.15, lw=0)
            ax.set_xlabel(_label(x))
            if m == "success":
                ax.set_title(arch, color=ARCH_COLORS.get(arch, "black"))
                ax.set_ylim(-0.02, 1.02)
                ax.axhline(0.9, color="0.5", lw=0.8, ls=":")
                ax.set_ylabel("success rate")
            else:
                unit = dict((mm, u) for mm, u, _ in METRICS[kind])[m]
                ax.set_title(m)
                ax.set_ylabel(f"{m} [{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best")
    return fig


def mc_figure(df, kind: str) -> Figure:
    """Monte Carlo distribution of each metric of ``kind`` over the draws (one value per draw:
    the mean over its repetitions; assembly: the success rate per draw), per architecture, with
    the nominal plant's value (draw 0) marked."""
    d = df[df["experiment"] == kind]
    archs = sorted(d["arch"].unique())
    ms = [("success", "-", "higher")] if kind in TASKS else list(METRICS[kind])
    if kind in TASKS:
        ms += [("time_s", "s", "lower")]
    with rc_context(STYLE):
        fig = Figure(figsize=PAGE, layout="constrained")
        fig.suptitle(f"{kind}: Monte Carlo over {d['draw'].max()} draws (histogram), nominal plant marked (line)")
        axs = fig.subplots(len(archs), len(ms), squeeze=False)
        for i, a in enumerate(archs):
            da = d[d["arch"] == a]
            for j, (m, unit, _) in enumerate(ms):
                ax = axs[i, j]
                col = da[m].astype(float)
                per = col.groupby(da["draw"]).mean()
                draws = per[per.index > 0].to_numpy(float)
                draws = draws[np.isfinite(draws)]
                if draws.size:
                    ax.hist(draws, bins=min(30, max(5, draws.size // 3)), color=ARCH_COLORS.get(a, "0.5"), alpha=0.7)
                lines = []
                if 0 in per.index and np.isfinite(per.loc[0]):
                    ax.axvline(per.loc[0], color="black", lw=1.5)
                    lines.append(f"nominal {per.loc[0]:.4g}")
                if draws.size:
                    q = np.quantile(draws, [0.05, 0.5, 0.95])
                    lines += [f"5 % {q[0]:.4g}", f"50 % {q[1]:.4g}", f"95 % {q[2]:.4g}"]
                ax.text(0.02, 0.98, "\n".join(lines), transform=ax.transAxes, va="top", ha="left", fontsize=6.5,
                        bbox={"facecolor": "white", "alpha": 0.7, "lw": 0})
                if i == 0:
                    ax.set_title(m, fontsize=8)
                ax.tick_params(labelsize=6.5)
                ax.set_xlabel(f"[{unit}]" if unit not in ("-", "") else "", fontsize=7)
                ax.set_ylabel(f"{a}: draws" if j == 0 else "", fontsize=8, color=ARCH_COLORS.get(a, "black"))
    return fig


def _table_lines(summary: Mapping[str, Any]) -> list[str]:
    st = summary.get("study", {})
    lines = [st.get("description", ""), "",
             f"study file {st.get('path')}; {summary.get('n_rows')} of {summary.get('n_tasks')} runs in the table, "
             f"{summary.get('n_failed', 0)} failed (failures.csv)",
             f"experiments {', '.join(st.get('kinds', []))}; architectures {', '.join(st.get('architectures', []))}; "
             f"{st.get('repetitions')} repetitions per point; seed {st.get('seed')}",
             f"swept: {', '.join(summary.get('swept', [])) or 'nothing'}; design {st.get('design')}; "
             f"fixed: {st.get('fixed') or 'nothing'}"]
    mc = st.get("monte_carlo")
    if mc:
        lines.append(f"Monte Carlo: {mc['source']} ({'each fit' if mc['source'] == 'estimation' else 'the groups'}"
                     f"' param_cov), {mc['draws']} draws, gains {mc['gains']}")
    for c in summary.get("crossings_90", []):
        if c["crossings"]:
            at = ", ".join(f"{x['at']:.3g} ({x['direction']})" for x in c["crossings"])
        else:
            at = "none (always above)" if c["always_above"] else ("none (always below)" if c["always_below"] else "none")
        others = {k: v for k, v in c.items() if k in units() and k != "friction"}
        lines.append(f"90 % crossing in friction, {c['experiment']} {c['arch']}"
                     f"{' ' + str(others) if others else ''}: {at}")
    return lines


def study_figures(summary: Mapping[str, Any], df) -> list[tuple[str, Figure]]:
    """Every page of a study's report, titled."""
    pts = summary.get("points", [])
    swept = list(summary.get("swept", []))
    kinds = list(dict.fromkeys(p["experiment"] for p in pts))
    figs: list[tuple[str, Figure]] = []
    for k in kinds:
        if k in TASKS and len(swept) >= 2:
            figs.append((f"{k} heatmap", heatmap_figure(pts, k, swept[0], swept[1])))
        for i, x in enumerate(swept[:2]):
            other = next((s for s in swept if s != x), None)
            figs.append((f"{k} over {x}", curves_figure(pts, k, x, other)))
        if "draw" in df and df["draw"].max() > 0:
            figs.append((f"{k} Monte Carlo", mc_figure(df, k)))
    return figs


def build_study_report(path: str | os.PathLike, summary: Mapping[str, Any], table: str | os.PathLike) -> str:
    """Write the study's report PDF to ``path`` atomically; returns the path."""
    import pandas as pd
    from matplotlib.backends.backend_pdf import PdfPages

    from ..io import atomic_write_bytes

    df = pd.read_parquet(table)
    st = summary.get("study", {})
    buf = _io.BytesIO()
    meta = {"Title": f"mmtool study {st.get('name', '')}", "Author": "mmtool", "Creator": "mmtool study",
            "Producer": "mmtool (matplotlib)", "CreationDate": None}
    with PdfPages(buf, metadata=meta) as pdf:
        pdf.savefig(text_page(f"Study {st.get('name', '')}", _table_lines(summary)))
        for _, fig in study_figures(summary, df):
            pdf.savefig(fig)
    atomic_write_bytes(path, buf.getvalue())
    return str(path)
