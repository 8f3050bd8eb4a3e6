"""Report figures: one function per figure, data in, :class:`matplotlib.figure.Figure` out.

Every function builds its figure with the object-oriented API
(:class:`matplotlib.figure.Figure`, no :mod:`matplotlib.pyplot` state), at print size
(A4 landscape, :data:`PAGE`), with fonts of at least 8 pt and axes labelled with their
SI units, so that a figure can be saved as one vector page of the report
(:mod:`mmtool.reports.pdf`) or on its own (``fig.savefig("x.pdf")``).

Inputs are the library's result objects or their ``to_dict()`` JSON (what the commands
write): :func:`as_dict` accepts both.  The figures of recorded signals (measured vs
simulated time series, H1 FRF) take :class:`IdentTrace` objects: the signals, FRF and models
the identification stored (:mod:`mmtool.sysid.report_trace`), built from the results JSON by
:func:`mmtool.reports.pdf.identification_traces`; nothing is re-simulated or re-estimated.
The tuning figures draw the ``curves`` a tune result stores
(:func:`mmtool.tuning.analysis.tune_curves`) and import nothing from :mod:`mmtool.tuning`;
the margins figures draw its stored robot interface, margins and loop responses
(``robot``, ``interface_model``, ``margins``, ``curves.loops``; docs/contract.md section 4.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib import rc_context

from ..architectures.paper import PAPER_NAMES
from ..architectures.registry import get as get_arch, names as arch_names
from ..lti.freqresp import tf_freqresp

__all__ = [
    "PAGE", "STYLE", "ARCH_COLORS", "NO_CURVES", "as_dict", "IdentTrace", "identification_residuals",
    "identification_time_series", "identification_bode", "cutoff_boxplots", "stiffness_map",
    "parameter_table", "tuning_weights", "tuning_table", "force_bode", "step_responses",
    "bandwidth_experiment_figure", "experiment_runs_figure", "experiment_traces_figure", "assembly_figure",
    "comparison_table_figure", "comparison_table_pages", "COMPARISON_ROWS_PER_PAGE", "text_page", "table_figure", "NO_MARGINS", "interface_table",
    "margins_nyquist", "disk_margin_circle", "required_delay_margin", "free_air_figure", "TRANSITIONS_NOTE",
]

#: Page size of every figure [in]: A4 landscape.
PAGE = (11.69, 8.27)

#: rc settings applied while a figure is built (fonts >= 8 pt at print size, vector output).
STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "figure.titlesize": 12.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.2,
    "axes.prop_cycle": __import__("cycler").cycler(
        color=["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"]),
    "pdf.fonttype": 42,
    "svg.fonttype": "none",
}

#: Line colours of the paper's architectures (any other: grey).  Names and titles of the
#: architectures come from :mod:`mmtool.architectures`.
ARCH_COLORS = {"unified": "#1f77b4", "lf": "#d62728", "rb": "#2ca02c"}
ROLE_LABELS = {"macro": "macro G_M", "micro_active": "micro active G_mua", "flexure": "passive side G_mup",
               "env": "environment"}
_TWO_PI = 2.0 * math.pi


def as_dict(obj: Any) -> Any:
    """``obj.to_dict()`` for a result object, the object itself for a mapping (JSON)."""
    if obj is None:
        return None
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return obj.to_dict()
    return obj


def _figure(title: str | None = None, size: tuple[float, float] = PAGE) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    if title:
        fig.suptitle(title, fontweight="bold")
    return fig


def _arch_color(arch: str) -> str:
    return ARCH_COLORS.get(arch, "#444444")


def _num(v: Any, default: float = math.nan) -> float:
    """A JSON number (``null`` -> ``default``)."""
    if v is None:
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def _pm(mean: float, std: float | None, digits: int = 4) -> str:
    if mean is None or not math.isfinite(_num(mean)):
        return "-"
    s = f"{mean:.{digits}g}"
    if std is not None and math.isfinite(_num(std)) and std > 1e-9 * abs(mean):  # not round-off
        s += f" ± {std:.2g}"
    return s


def _logspace_hz(f_lo: float, f_hi: float, n: int = 600) -> np.ndarray:
    return np.logspace(math.log10(f_lo), math.log10(f_hi), n)


def _db(H: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(H))


def _phase_deg(H: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(H)))


def _empty_note(ax, text: str) -> None:
    """An axes that says why it has no data (still carries an artist)."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, wrap=True)
    ax.set_axis_off()  # not set_xticks([]): that would clear the ticks of shared axes too


# --------------------------------------------------------------------------- text and tables

def text_page(title: str, lines: Sequence[str], *, subtitle: str | None = None) -> Figure:
    """A page of text (title page, notes): ``lines`` top to bottom, monospace-free, wrapped."""
    import textwrap

    with rc_context(STYLE):
        fig = Figure(figsize=PAGE)
        fig.text(0.06, 0.92, title, fontsize=18, fontweight="bold", va="top")
        y = 0.86
        if subtitle:
            fig.text(0.06, y, subtitle, fontsize=11, va="top", style="italic")
            y -= 0.05
        for line in lines:
            bold = line.startswith("## ")
            text = line[3:] if bold else line
            wrapped = textwrap.wrap(text, width=150, subsequent_indent="    ") or [""]
            for w in wrapped:
                if y < 0.04:
                    break
                fig.text(0.06, y, w, fontsize=10 if bold else 9, va="top",
                         fontweight="bold" if bold else "normal")
                y -= 0.032 if bold else 0.026
    return fig


def table_figure(title: str, header: Sequence[str], rows: Sequence[Sequence[str]], *,
                 notes: Sequence[str] = (), col_widths: Sequence[float] | None = None,
                 fontsize: float = 8.5) -> Figure:
    """A table rendered as a figure (header row shaded), with notes below."""
    with rc_context(STYLE):
        fig = _figure(title)
        ax = fig.add_subplot()
        ax.axis("off")
        if not rows:
            _empty_note(ax, "no rows")
            return fig
        _draw_table(ax, header, rows, col_widths, fontsize=fontsize)
        if notes:
            _notes(ax, notes)
    return fig


def _notes(ax, notes: Sequence[str], *, width: int = 190, y: float = 0.0) -> None:
    import textwrap

    lines = []
    for n in notes:
        lines.extend(textwrap.wrap(n, width=width, subsequent_indent="   ") or [""])
    ax.text(0.0, y, "\n".join(lines), transform=ax.transAxes, va="top", ha="left", fontsize=8)


def _draw_table(ax, header, rows, col_widths, fontsize=8.5, loc="upper center", bbox=None):
    """A table in ``ax``: at ``loc`` with rows 1.35 times the font's height, or filling
    ``bbox`` (``[x0, y0, width, height]`` in axes fraction: the rows share its height)."""
    tab = ax.table(cellText=[list(r) for r in rows], colLabels=list(header), loc=None if bbox else loc,
                   cellLoc="center", colLoc="center", colWidths=col_widths, bbox=bbox)
    tab.auto_set_font_size(False)
    tab.set_fontsize(fontsize)
    if bbox is None:
        tab.scale(1.0, 1.35)
    for (r, c), cell in tab.get_celld().items():
        cell.set_linewidth(0.4)
        if r == 0:
            cell.set_facecolor("#dde4ee")
            cell.set_text_props(fontweight="bold")
    return tab


def tuning_table(tunes: Any, *, title: str | None = None) -> Figure:
    """Tuning summary (gamma, crossovers, bandwidth, resonance peak, binding channel, scaling)
    and every gain with its SI unit and sign, per architecture; the tuner's notes below."""
    ts = _tunes(tunes)
    with rc_context(STYLE):
        fig = _figure(title or "Tuning: results and gains (SI units)")
        a1, a2, a3 = fig.subplots(3, 1, height_ratios=[1.0, 1.0, 1.3])
        for a in (a1, a2, a3):
            a.axis("off")
        if not ts:
            _empty_note(a1, "no tune results given")
            return fig
        rows = []
        for t in ts:
            w = t.get("weights", {})
            f = lambda v, d=4: "-" if v is None or not math.isfinite(_num(v)) else f"{_num(v):.{d}g}"
            rows.append([_tune_label(t), str(t.get("axis", "")), f(t.get("gamma")), f(t.get("wco_F_hz")),
                         f(t.get("wco_x_hz")), f(t.get("bandwidth_hz")),
                         "-" if t.get("peak_db") is None else f"{_num(t.get('peak_db')):.2f}",
                         ", ".join(t.get("binding", [])) or "-",
                         f"{w.get('scaling', '?')} ({_num(w.get('F_ref')):g} N / {_num(w.get('F_norm')):g} N)",
                         "yes" if t.get("stable") else "NO"])
        _draw_table(a1, ["architecture", "axis", "γ", "w_co,F [Hz]", "w_co,x [Hz]", "bandwidth [Hz]",
                         "peak [dB]", "binding", "scaling (F_ref / F_norm)", "stable"], rows,
                    [0.14, 0.05, 0.08, 0.09, 0.09, 0.1, 0.08, 0.1, 0.17, 0.06])
        units: dict[str, str] = {}
        for name in arch_names():
            units.update(get_arch(name).units)
        keys = list(dict.fromkeys(k for t in ts for k in t.get("gains", {})))
        grows = []
        for t in ts:
            g = t.get("gains", {})
            grows.append([_tune_label(t), str(t.get("axis", ""))]
                         + [f"{_num(g[k]):.5g}" if k in g else "" for k in keys])
        _draw_table(a2, ["architecture", "axis"] + [f"{k} [{units.get(k, '')}]" for k in keys], grows,
                    [0.14, 0.05] + [0.1] * len(keys))
        notes = [f"{t.get('arch')}/{t.get('axis')}: {n}" for t in ts for n in t.get("notes", [])]
        notes.insert(0, "Gains in SI units (the controller's force gain is 1/c_F; inf = zero gain); "
                        "negative values are allowed with free signs.")
        _notes(a3, notes[:24], y=1.0)
    return fig


# --------------------------------------------------------------------------- identification

@dataclass(frozen=True)
class IdentTrace:
    """One identified group as the identification stored it, for time-series and Bode figures.

    Attributes
    ----------
    label : str
        Dataset id or a description (legend / titles).
    stored : ReportTrace
        The decimated time series, H1 FRF and models of the group
        (:class:`mmtool.contract.ReportTrace`, built by :mod:`mmtool.sysid.report_trace`), drawn as they are.
    input_unit, output_unit : str
        Units of the input and the output (``"m/s"``, ``"m"``).
    """

    label: str
    stored: Any
    input_unit: str = ""
    output_unit: str = ""

    @property
    def title(self) -> str:
        st = self.stored
        name = ROLE_LABELS.get(st.role, st.role)
        return f"{st.axis}: {name}" + (f" ({st.variant})" if st.variant else "")


def identification_time_series(traces: Sequence[IdentTrace], *, title: str | None = None) -> Figure:
    """Measured vs simulated output per model: the whole record (the stored envelope) and the
    stored full-rate zoom window (where the simulated output varies fastest: the chirp's end)."""
    with rc_context(STYLE):
        fig = _figure(title or "Identification: measured vs simulated output (simulation, zero initial state)")
        if not traces:
            _empty_note(fig.add_subplot(), "no recordings available")
            return fig
        axs = fig.subplots(len(traces), 2, squeeze=False, width_ratios=[2.2, 1.0])
        for row, tr in zip(axs, traces):
            st = tr.stored
            a, b = row
            a.plot(st.t, st.y, color="0.35", lw=0.9, label="measured")
            a.plot(st.t, st.y_sim, color="#d62728", lw=0.5, label=f"simulated (Fit {st.fit_percent:.1f} %)")
            a.set_title(f"{tr.title}: {tr.label}", loc="left")
            a.set_ylabel(f"output [{tr.output_unit}]" if tr.output_unit else "output")
            a.legend(loc="upper left", ncols=2)
            zt = st.zoom_t
            b.plot(zt, st.zoom_y, ".", color="0.35", ms=2.0, label="measured")
            b.plot(zt, st.zoom_y_sim, color="#d62728", lw=0.9, label="simulated")
            if zt.size:
                b.set_title(f"zoom {zt[0]:.2f}-{zt[-1]:.2f} s", loc="left")
                a.axvspan(zt[0], zt[-1], color="#ffcc00", alpha=0.25, lw=0)
        for a in axs[-1]:
            a.set_xlabel("time [s]")
    return fig


def identification_bode(traces: Sequence[IdentTrace], *, title: str | None = None) -> Figure:
    """Bode plot of every identified model with the stored H1 FRF of the recording and its coherence.

    One column per trace: magnitude [dB], phase [deg] and coherence over the stored frequency
    range.  The models (stored num/den) are drawn sampled as the data were (``intersample``;
    see :mod:`mmtool.sysid.frf`); FRF points with coherence below the stored ``min_coherence``
    are drawn faint.
    """
    from ..sysid.frf import model_response

    with rc_context(STYLE):
        fig = _figure(title or "Identification: Bode of the identified models, H1 FRF and coherence")
        if not traces:
            _empty_note(fig.add_subplot(), "no recordings available")
            return fig
        axs = fig.subplots(3, len(traces), squeeze=False, sharex="col", height_ratios=[2.0, 1.6, 1.0])
        for j, tr in enumerate(traces):
            st = tr.stored
            f, coh, min_coh = st.f_hz, st.coherence, st.min_coherence
            f_lo, f_hi = st.f_range_hz
            good = coh >= min_coh
            bad = ~good
            fm = _logspace_hz(f_lo, f_hi * 0.999, 400)
            am, ap, ac = axs[0, j], axs[1, j], axs[2, j]
            _, num, den = st.models[0]
            others = [(nu, de) for _, nu, de in st.models[1:]
                      if not (np.array_equal(nu, num) and np.array_equal(de, den))]
            for k, (nu, de) in enumerate(others):
                G = model_response((nu, de), fm, dt=st.dt, intersample=st.intersample)
                kw = dict(color="#9ecae1", lw=0.7)
                am.semilogx(fm, _db(G), **kw, label=f"other positions ({len(others)})" if k == 0 else None)
                ap.semilogx(fm, _phase_deg(G), **kw)
            G = model_response((num, den), fm, dt=st.dt, intersample=st.intersample)
            mag = _db(st.H_abs)
            ph = st.phase_deg
            am.semilogx(f[bad], mag[bad], ".", ms=2.0, color="0.75", label=f"H1 (coh < {min_coh:g})")
            am.semilogx(f[good], mag[good], ".", ms=2.5, color="0.25", label="H1 FRF")
            am.semilogx(fm, _db(G), color="#d62728", lw=1.3, label="identified model")
            ap.semilogx(f[bad], ph[bad], ".", ms=2.0, color="0.75")
            ap.semilogx(f[good], ph[good], ".", ms=2.5, color="0.25")
            ap.semilogx(fm, _phase_deg(G), color="#d62728", lw=1.3)
            ac.semilogx(f, coh, color="0.25", lw=0.8)
            ac.axhline(min_coh, color="#d62728", ls="--", lw=0.7)
            ac.set_ylim(0, 1.05)
            for a in (am, ap, ac):
                a.set_xlim(f_lo, f_hi)
            # y limits from the model and the coherent FRF points (incoherent points may scatter wildly)
            for a, yv in ((am, np.concatenate([_db(G), mag[good]])),
                          (ap, np.concatenate([_phase_deg(G), ph[good]]))):
                yv = yv[np.isfinite(yv)]
                if yv.size:
                    lo, hi = float(yv.min()), float(yv.max())
                    pad = 0.12 * max(hi - lo, 1.0)
                    a.set_ylim(lo - pad, hi + pad)
            unit = (f"({tr.output_unit})/({tr.input_unit})" if "/" in tr.output_unit else
                    f"{tr.output_unit}/{tr.input_unit}") if tr.output_unit and tr.input_unit else ""
            am.set_title(tr.title, loc="left")
            am.set_ylabel(f"|G| [dB, {unit}]" if unit else "|G| [dB]")
            ap.set_ylabel("phase [deg]")
            ac.set_ylabel("coherence [-]")
            ac.set_xlabel("frequency [Hz]")
            am.legend(loc="lower left")
    return fig


def identification_residuals(traces: Sequence[IdentTrace], identify: Any, *,
                             title: str | None = None) -> Figure:
    """Residual tests of each group's first dataset, as the identification stored them.

    Left: autocorrelation of the simulation residuals (lags 1..L) with the 99 % band of a white
    residual; right: input-residual cross-correlation (lags -L..L) with the 99 % band of an
    input independent of the residual (``result.residuals`` of the identify JSON,
    :mod:`mmtool.sysid.residuals`).  The verdict line is the title of each row.
    """
    by_id = {str(ds.get("id")): (ds.get("result") or {}).get("residuals") for ds in _datasets(identify)}
    rows = [(tr, by_id.get(tr.stored.dataset)) for tr in traces]
    rows = [(tr, r) for tr, r in rows if isinstance(r, Mapping) and r.get("auto")]
    with rc_context(STYLE):
        fig = _figure(title or "Identification: residual tests")
        if not rows:
            _empty_note(fig.add_subplot(), "the identification stored no residual tests: rerun mmtool identify")
            return fig
        axs = fig.subplots(len(rows), 2, squeeze=False, width_ratios=[1.0, 1.6])
        for (a, b), (tr, r) in zip(axs, rows):
            auto, cross = np.asarray(r["auto"], float), np.asarray(r["cross"], float)
            L = int(r.get("max_lag", auto.size))
            k = np.arange(1, auto.size + 1)
            tau = np.arange(-L, L + 1)[:cross.size]
            for ax, x, v, band in ((a, k, auto, _num(r.get("auto_band"))),
                                   (b, tau, cross, _num(r.get("cross_band")))):
                out = np.abs(v) > band
                ax.vlines(x, 0, v, color="0.35", lw=1.0)
                ax.plot(x[~out], v[~out], "o", color="0.35", ms=2.5)
                ax.plot(x[out], v[out], "o", color="#d62728", ms=3.0)
                ax.axhspan(-band, band, color="#1f77b4", alpha=0.15, lw=0, label="99 % band")
                ax.axhline(0, color="0.6", lw=0.6)
            a.set_title(f"{tr.title}: {tr.label}", loc="left")
            a.set_ylabel("autocorrelation")
            b.set_ylabel("cross-correlation u-residual")
            verdict = ("white" if r.get("white") else "not white") + ", " + (
                "independent of the input" if r.get("independent") else "correlated with the input")
            b.set_title(verdict, loc="left")
            a.legend(loc="upper right")
        axs[-1][0].set_xlabel("lag [samples]")
        axs[-1][1].set_xlabel("lag [samples] (> 0: the input leads)")
    return fig


def _datasets(identify: Any) -> list[Mapping[str, Any]]:
    d = as_dict(identify)
    return list(d.get("datasets", [])) if d else []


def _param(ds: Mapping[str, Any], name: str) -> float:
    return _num(ds.get("result", {}).get("params", {}).get(name))


def _pstd(ds: Mapping[str, Any], name: str) -> float:
    return _num(ds.get("result", {}).get("std", {}).get(name))


def cutoff_boxplots(identify: Any, *, role: str = "macro", title: str | None = None) -> Figure:
    """Boxplots over workspace positions, per axis, of the cut-off frequency and the gain of ``role``.

    ``identify``: a :class:`~mmtool.sysid.manifest.ManifestResult` or its JSON.  Every
    position is drawn as a point over its axis' box (the paper's Fig. of fc_M spread).
    """
    ds = [d for d in _datasets(identify) if d.get("role") == role]
    axes = list(dict.fromkeys(d.get("axis") for d in ds))
    with rc_context(STYLE):
        fig = _figure(title or f"Identification: {ROLE_LABELS.get(role, role)} over the workspace positions")
        a1, a2 = fig.subplots(1, 2)
        if not ds:
            _empty_note(a1, f"no {role} datasets")
            _empty_note(a2, f"no {role} datasets")
            return fig
        for ax, pname, ylabel in ((a1, "fc_hz", "cut-off frequency fc [Hz]"), (a2, "K", "gain K [-]")):
            data = [[_param(d, pname) for d in ds if d.get("axis") == a] for a in axes]
            ax.boxplot(data, tick_labels=[f"{a} (n={len(v)})" for a, v in zip(axes, data)], widths=0.5,
                       medianprops={"color": "#d62728"})
            rng = np.random.default_rng(0)
            for i, v in enumerate(data):
                ax.plot(i + 1 + rng.uniform(-0.12, 0.12, len(v)), v, "o", ms=3.5, color="#1f77b4", alpha=0.8)
            ax.set_ylabel(ylabel)
            ax.set_xlabel("axis")
            stats = ", ".join(f"{a}: {np.mean(v):.4g} ± {np.std(v, ddof=1) if len(v) > 1 else 0:.2g}"
                              for a, v in zip(axes, data))
            ax.set_title(f"{pname}: {stats}", loc="left", fontsize=8.5)
    return fig


def stiffness_map(identify: Any, *, title: str | None = None) -> Figure:
    """Environment stiffness ``k_env`` [N/mm] at every probe location, per axis, with ± 1 std.

    Top: ``k_env`` per probe (error bars: standard error of the regression) with the axis
    mean; bottom: the probe locations in the workspace (x-y plane), coloured by ``k_env``.
    """
    ds = [d for d in _datasets(identify) if d.get("model") == "stiffness"]
    axes = list(dict.fromkeys(d.get("axis") for d in ds))
    with rc_context(STYLE):
        fig = _figure(title or "Identification: environment stiffness over the probe locations")
        if not ds:
            _empty_note(fig.add_subplot(), "no stiffness datasets")
            return fig
        n = len(axes)
        for j, a in enumerate(axes):
            sub = [d for d in ds if d.get("axis") == a]
            k = np.array([_param(d, "k_env") for d in sub]) / 1e3
            s = np.array([_pstd(d, "k_env") for d in sub]) / 1e3
            ids = [str(d.get("id", i)).split("_")[-1] for i, d in enumerate(sub)]
            ax = fig.add_subplot(2, n, j + 1)
            x = np.arange(len(sub))
            ax.errorbar(x, k, yerr=s, fmt="o", ms=4, capsize=3, color="#1f77b4", label="probe ± std")
            ax.axhline(float(np.mean(k)), color="#d62728", lw=0.9, ls="--", label=f"mean {np.mean(k):.4g} N/mm")
            ax.set_xticks(x, ids, rotation=45)
            ax.set_xlabel("probe")
            ax.set_ylabel("k_env [N/mm]")
            ax.set_title(f"axis {a}: spread ± {np.std(k, ddof=1) if k.size > 1 else 0:.2g} N/mm", loc="left")
            ax.legend(loc="best")
            locs = [d.get("location") for d in sub]
            if all(isinstance(l, (list, tuple)) and len(l) == 3 for l in locs):
                L = np.array(locs, float) * 1e3
                ax3 = fig.add_subplot(2, n, n + j + 1, projection="3d")
                sc = ax3.scatter(L[:, 0], L[:, 1], L[:, 2], c=k, s=40, cmap="viridis", edgecolors="k",
                                 linewidths=0.4, depthshade=False)
                for (px, py, pz), lab in zip(L, ids):
                    ax3.text(px, py, pz, f" {lab}", fontsize=8)
                cb = fig.colorbar(sc, ax=ax3, shrink=0.7, pad=0.12)
                cb.set_label("k_env [N/mm]")
                ax3.set_xlabel("x [mm]", labelpad=-2)
                ax3.set_ylabel("y [mm]", labelpad=-2)
                ax3.set_zlabel("z [mm]", labelpad=-2)
                ax3.tick_params(labelsize=8, pad=0)
                ax3.set_title("probe locations (workspace)", loc="left", fontsize=9)
            else:
                _empty_note(fig.add_subplot(2, n, n + j + 1), "probe locations (x, y, z) not in the manifest")
    return fig


def parameter_table(identify: Any, *, title: str | None = None) -> Figure:
    """Identified parameters and fit metrics per (axis, role, variant): mean ± std over datasets."""
    d = as_dict(identify) or {}
    groups = d.get("groups", [])
    units_fmt = {"fc_hz": ("fc", "Hz", 1.0), "K": ("K", "", 1.0), "zeta": ("ζ", "", 1.0),
                 "m": ("m", "kg", 1.0), "c": ("c", "N s/m", 1.0), "k": ("k", "N/mm", 1e-3),
                 "k_env": ("k_env", "N/mm", 1e-3), "F0": ("F0", "N", 1.0)}
    rows = []
    for g in groups:
        who = "/".join(x for x in (g.get("axis"), g.get("role"), g.get("variant")) if x)
        parts = []
        for name, s in g.get("params", {}).items():
            if name == "wc":
                continue
            lab, unit, sc = units_fmt.get(name, (name, g.get("units", {}).get(name, ""), 1.0))
            mean, std = _num(s.get("mean")) * sc, _num(s.get("std")) * sc
            parts.append(f"{lab} = {_pm(mean, std)}{' ' + unit if unit else ''}")
        m = g.get("metrics", {})
        fit = m.get("fit_percent", {})
        mse = m.get("mse", {})
        rows.append([who, str(g.get("n", len(g.get("ids", [])))), "; ".join(parts),
                     _pm(_num(fit.get("mean")), _num(fit.get("std")), 4),
                     _pm(_num(mse.get("mean")), _num(mse.get("std")), 3)])
    notes = []
    te = d.get("truth_errors") or []
    if te:
        worst = max(te, key=lambda e: abs(_num(e.get("rel_error"), 0.0)))
        notes.append(f"Truth ({'emulated data' if d.get('setup', {}).get('emulated') else 'reference'}): "
                     f"largest relative error {100 * _num(worst.get('rel_error')):+.2f} % "
                     f"({worst.get('axis')}/{worst.get('role')}{'/' + worst['variant'] if worst.get('variant') else ''} "
                     f"{worst.get('param')}) over {len(te)} parameters.")
    checks = d.get("checks") or []
    if checks:
        notes.append(f"[[expect]] checks: {d.get('checks_passed', 0)} of {len(checks)} passed.")
    notes.append("mean ± sample std over datasets (positions, repetitions); a group of one dataset shows the "
                 "estimator's standard error. MSE in the output unit squared ((m/s)² or m²).")
    return table_figure(title or "Identification: parameters (mean ± std) and simulation fit",
                        ["axis/role/variant", "n", "parameters", "Fit [%]", "MSE"], rows, notes=notes,
                        col_widths=[0.14, 0.04, 0.56, 0.1, 0.16])


# --------------------------------------------------------------------------- tuning
#
# The tuning figures draw the curves a tune result stores (its ``curves``, computed by
# :func:`mmtool.tuning.analysis.tune_curves`); they re-derive nothing.

#: The note of a tune result without stored curves (a file of an older mmtool).
NO_CURVES = "tune file has no curves: rerun mmtool tune"


def _tunes(tunes: Any) -> list[Mapping[str, Any]]:
    out = [as_dict(t) for t in (tunes.values() if isinstance(tunes, Mapping) else tunes)]
    order = {a: i for i, a in enumerate(arch_names())}
    return sorted(out, key=lambda t: (order.get(t.get("arch"), len(order)), t.get("method", "")))


def _tune_label(t: Mapping[str, Any]) -> str:
    m = t.get("method", "hinf")
    return f"{t.get('arch')} ({'H∞' if m == 'hinf' else m})"


def _arr(v: Any) -> np.ndarray:
    """A stored curve as floats (``null`` -> nan)."""
    return np.asarray([math.nan if x is None else x for x in v], dtype=float)


def _split_curves(ts: Sequence[Mapping[str, Any]]) -> tuple[list[Mapping[str, Any]], list[str]]:
    """The tune results with stored curves, and the labels of those without."""
    have = [t for t in ts if isinstance(t.get("curves"), Mapping)]
    return have, [_tune_label(t) for t in ts if not isinstance(t.get("curves"), Mapping)]


def _no_curves_note(ax, missing: Sequence[str]) -> None:
    if missing:
        ax.text(0.99, 0.02, f"{', '.join(missing)}: {NO_CURVES}", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=8, color="#d62728")


def tuning_weights(tunes: Any, *, f_range_hz: tuple[float, float] = (0.01, 1000.0),
                   title: str | None = None) -> Figure:
    """Per architecture (columns) and channel (rows): the achieved closed-loop response against
    the bound ``1/|W|`` of its weight (for ``gamma = 1``), as the tune result stores them.

    Channels, from ``F_des``: force error ``|e_F/F_des|`` against ``F_norm / (F_ref |W_F|)``;
    position error ``|(xp_des - xp)/F_des|`` [m/N] against ``x_max / (F_ref |W_x|)``; micro
    command ``|u_a/F_des|`` [(m/s)/N] against ``1 / (F_ref W_v)``.  An architecture without
    a micro (rb) has the force channel only.
    """
    ts = _tunes(tunes)
    rows = [("e_F", "p_F", "e_F", "force error |e_F / F_des| [-]"),
            ("x_err", "p_x", "xp", "position error |x_err / F_des| [m/N]"),
            ("u_a", "p_v", "u_a", "micro command |u_a / F_des| [m/(N s)]")]
    with rc_context(STYLE):
        fig = _figure(title or "Tuning: achieved closed-loop responses (solid) against the weights' bounds "
                      "1/|W| (dashed)")
        if not ts:
            _empty_note(fig.add_subplot(), "no tune results given")
            return fig
        axs = fig.subplots(3, len(ts), squeeze=False, sharex=True)
        for j, t in enumerate(ts):
            arch = t["arch"]
            c = t.get("curves")
            micro = get_arch(arch).uses_micro
            wco = _num(t.get("wco_F_hz"))
            wtxt = f"{wco:.3g} Hz" if math.isfinite(wco) else "-"
            axs[0, j].annotate(f"{_tune_label(t)}: γ = {_num(t.get('gamma')):.3g}, w_co,F = {wtxt}", (0.0, 1.13),
                               xycoords="axes fraction", fontsize=9, fontweight="bold")
            axs[-1, j].set_xlabel("frequency [Hz]")
            if not isinstance(c, Mapping):
                for i in range(len(rows)):
                    _empty_note(axs[i, j], NO_CURVES if i == 0 else "")
                continue
            f = _arr(c["f_hz"])
            sel = (f >= f_range_hz[0]) & (f <= f_range_hz[1])
            cn = t.get("channel_norms", {})
            for i, (name, pname, signal, ylabel) in enumerate(rows):
                ax = axs[i, j]
                ch = c["channels"].get(name)
                if ch is None:
                    _empty_note(ax, f"{arch}: no {signal} channel\n(micro active side held)")
                    continue
                col = _arch_color(arch)
                ax.loglog(f[sel], _arr(ch["response"])[sel], color=col, label="achieved")
                ax.loglog(f[sel], _arr(ch["bound"])[sel], "--", color="k", lw=1.0, label="1/|W| (γ = 1)")
                if pname in cn and cn[pname] is not None:
                    bind = " (binding)" if pname in t.get("binding", []) else ""
                    ax.set_title(f"{pname}: ||·||∞ = {cn[pname]:.3g}{bind}", loc="left", fontsize=8.5)
                if j == 0 or not micro:
                    ax.set_ylabel(ylabel)
                ax.legend(loc="best")
    return fig


def force_bode(tunes: Any, *, f_range_hz: tuple[float, float] = (0.1, 500.0),
               title: str | None = None) -> Figure:
    """Bode of ``F_des -> F`` for every tuned architecture, with its -3 dB bandwidth marked
    (the stored curves, drawn over ``f_range_hz``)."""
    ts = _tunes(tunes)
    with rc_context(STYLE):
        fig = _figure(title or "Tuning: force closed loop F_des → F")
        am, ap = fig.subplots(2, 1, sharex=True, height_ratios=[1.4, 1.0])
        have, missing = _split_curves(ts)
        if not have:
            why = NO_CURVES if ts else "no tune results given"
            _empty_note(am, why)
            _empty_note(ap, why)
            return fig
        for t in have:
            c = t["curves"]
            f = _arr(c["f_hz"])
            sel = (f >= f_range_hz[0]) & (f <= f_range_hz[1])
            col = _arch_color(t["arch"])
            ls = "-" if t.get("method", "hinf") == "hinf" else "-."
            bw = _num(t.get("bandwidth_hz"))
            pk = _num(t.get("peak_db"))
            am.semilogx(f[sel], _db(_arr(c["F"]["mag"])[sel]), ls, color=col,
                        label=f"{_tune_label(t)}: bandwidth {bw:.3g} Hz, peak {pk:.2f} dB")
            ap.semilogx(f[sel], _arr(c["F"]["phase_deg"])[sel], ls, color=col)
            bw_mag = _num(c["F"].get("bandwidth_mag"))
            if math.isfinite(bw) and math.isfinite(bw_mag):
                am.plot([bw], [_db(np.array([bw_mag]))[0]], "o", color=col, ms=5)
        am.axhline(-3.0, color="k", lw=0.8, ls=":", label="-3 dB")
        am.set_ylabel("|F / F_des| [dB]")
        am.set_ylim(bottom=max(am.get_ylim()[0], -60.0))
        am.legend(loc="lower left")
        _no_curves_note(am, missing)
        ap.set_ylabel("phase [deg]")
        ap.set_xlabel("frequency [Hz]")
        ap.set_xlim(*f_range_hz)
    return fig


def step_responses(tunes: Any, *, t_end: float | None = None, title: str | None = None) -> Figure:
    """The stored step of ``F_des`` (20 N): force ``F`` [N] and passive-side position ``xp`` [mm].

    Drawn up to ``t_end`` [s] (default ``1.5 / bandwidth`` of the slowest design, within
    0.3-5 s, the span of the stored step).
    """
    ts = _tunes(tunes)
    have, missing = _split_curves(ts)
    F_step = _num(have[0]["curves"]["step"]["F_step"]) if have else 20.0
    with rc_context(STYLE):
        fig = _figure(title or f"Tuning: response to a {F_step:g} N step of F_des (linear model, in contact)")
        a1, a2 = fig.subplots(2, 1, sharex=True)
        if not have:
            why = NO_CURVES if ts else "no tune results given"
            _empty_note(a1, why)
            _empty_note(a2, why)
            return fig
        if t_end is None:
            bws = [b for b in (_num(t.get("bandwidth_hz")) for t in have) if math.isfinite(b) and b > 0]
            t_end = min(5.0, max(0.3, 1.5 / min(bws))) if bws else 2.0
        for t in have:
            st = t["curves"]["step"]
            tt = _arr(st["t_s"])
            sel = tt <= t_end * (1 + 1e-9)
            col = _arch_color(t["arch"])
            ls = "-" if t.get("method", "hinf") == "hinf" else "-."
            a1.plot(tt[sel], _arr(st["F"])[sel], ls, color=col, label=_tune_label(t))
            a2.plot(tt[sel], _arr(st["xp"])[sel] * 1e3, ls, color=col, label=_tune_label(t))
        a1.axhline(F_step, color="k", lw=0.8, ls=":")
        a1.set_ylabel("force F [N]")
        a1.legend(loc="lower right")
        _no_curves_note(a1, missing)
        a2.set_ylabel("passive side xp [mm]")
        a2.set_xlabel("time [s]")
        a2.legend(loc="best")
    return fig


# --------------------------------------------------------------------------- experiments

def _ordered(per_arch: Mapping[str, Any]) -> list[str]:
    """The architectures of ``per_arch`` in the registry's order (the paper's first), unknown ones last."""
    known = [a for a in arch_names() if a in per_arch]
    return known + [a for a in per_arch if a not in known]


def _held_micro(arch: str) -> bool:
    """Whether ``arch`` holds the micro's active side (it has no xp or u_a channel)."""
    return arch in arch_names() and not get_arch(arch).uses_micro


def _experiment_results(experiments: Any) -> Mapping[str, Mapping[str, Any]]:
    d = as_dict(experiments) or {}
    res = d.get("results", d)
    return {k: {a: as_dict(r) for a, r in per.items()} for k, per in res.items() if isinstance(per, Mapping)}


def bandwidth_experiment_figure(experiments: Any, *, title: str | None = None) -> Figure:
    """Bandwidth experiment: the H1 FRF ``F_des -> F`` of every architecture (points), its fitted
    reduced-order models, one per run (lines), and the -3 dB cutoffs."""
    res = _experiment_results(experiments).get("bandwidth", {})
    with rc_context(STYLE):
        fig = _figure(title or "Experiment: force-control bandwidth (chirp 0.1-50 Hz, 5 N on 15 N, in contact)")
        am, ap = fig.subplots(2, 1, sharex=True, height_ratios=[1.4, 1.0])
        if not res:
            _empty_note(am, "no bandwidth experiment")
            _empty_note(ap, "no bandwidth experiment")
            return fig
        f_hi = 50.0
        for arch in _ordered(res):
            r = res[arch]
            col = _arch_color(arch)
            fr = r.get("frf") or {}
            if fr.get("f_hz"):
                f = np.asarray(fr["f_hz"], float)
                m = f > 0
                coh = np.asarray(fr.get("coherence", np.ones_like(f)), float)
                g = m & (coh >= 0.8)
                am.semilogx(f[g], np.asarray(fr["mag_db"], float)[g], ".", ms=2.0, color=col, alpha=0.45)
                ap.semilogx(f[g], np.asarray(fr["phase_deg"], float)[g], ".", ms=2.0, color=col, alpha=0.45)
                f_hi = max(f_hi, float(f[m][-1]))
            c = r.get("cutoff_hz", {})
            fm = _logspace_hz(0.1, f_hi, 500)
            for k, run in enumerate(r.get("runs", [])):
                H = tf_freqresp(run["num"], run["den"], _TWO_PI * fm)
                H0 = tf_freqresp(run["num"], run["den"], _TWO_PI * np.array([1e-6]))[0]
                lab = (f"{arch}: cutoff {_pm(_num(c.get('mean')), _num(c.get('std')))} Hz "
                       f"(n={c.get('n', len(r.get('runs', [])))})") if k == 0 else None
                am.semilogx(fm, _db(H / H0), color=col, lw=1.0, label=lab)
                ap.semilogx(fm, _phase_deg(H), color=col, lw=1.0)
                cut = _num(run.get("cutoff_hz"))
                if math.isfinite(cut):
                    am.plot([cut], [-3.0], "o", color=col, ms=4)
        am.axhline(-3.0, color="k", lw=0.8, ls=":")
        am.set_ylabel("|F / F_des| [dB]")
        am.set_ylim(max(am.get_ylim()[0], -40.0), min(am.get_ylim()[1], 20.0))
        am.legend(loc="lower left", title="fitted models (lines), H1 FRF with coherence ≥ 0.8 (points)")
        ap.set_ylabel("phase [deg]")
        ap.set_xlabel("frequency [Hz]")
        ap.set_xlim(0.1, f_hi)
    return fig


#: Per experiment key: the per-run metrics drawn (key, label, unit, scale).
_RUN_METRICS = {
    "collision_inside": [("t_contact", "contact", "s", 1.0), ("t_force", "F_des reached", "s", 1.0),
                         ("t_xp", "xp returned", "s", 1.0), ("force_rmse", "force RMSE", "N", 1.0)],
    "collision_outside": [("t_contact", "contact", "s", 1.0), ("t_force", "F_des reached", "s", 1.0),
                          ("t_xp", "xp returned", "s", 1.0), ("force_rmse", "force RMSE", "N", 1.0)],
    "trajectory": [("max_force_error", "max force error", "N", 1.0), ("force_rmse", "force RMSE", "N", 1.0),
                   ("xp_rmse", "xp RMSE", "µm", 1e6)],
}
_EXPERIMENT_TITLES = {"collision_inside": "collision inside the ROM (gap 2 mm)",
                      "collision_outside": "collision outside the ROM (gap 10 mm)",
                      "trajectory": "force trajectory 10 N ↔ 20 N"}


def experiment_runs_figure(experiments: Any, *, title: str | None = None) -> Figure:
    """Every run's metrics per experiment and architecture (points = runs, bar = mean)."""
    res = _experiment_results(experiments)
    keys = [k for k in _RUN_METRICS if k in res]
    with rc_context(STYLE):
        fig = _figure(title or "Experiments: metrics of every run per architecture (points: runs, bars: mean)")
        if not keys:
            _empty_note(fig.add_subplot(), "no collision or trajectory experiments")
            return fig
        ncol = max(len(_RUN_METRICS[k]) for k in keys)
        axs = fig.subplots(len(keys), ncol, squeeze=False)
        rng = np.random.default_rng(0)
        for i, k in enumerate(keys):
            per = res[k]
            archs = _ordered(per)
            for j in range(ncol):
                ax = axs[i, j]
                if j >= len(_RUN_METRICS[k]):
                    ax.set_visible(False)
                    continue
                key, label, unit, sc = _RUN_METRICS[k][j]
                drawn = False
                for x, a in enumerate(archs):
                    vals = [_num(r.get(key)) * sc for r in per[a].get("runs", [])]
                    vals = [v for v in vals if math.isfinite(v)]
                    n_all = len(per[a].get("runs", []))
                    if vals:
                        ax.bar(x, float(np.mean(vals)), width=0.6, color=_arch_color(a), alpha=0.3)
                        ax.plot(x + rng.uniform(-0.15, 0.15, len(vals)), vals, "o", ms=3,
                                color=_arch_color(a))
                        drawn = True
                    if len(vals) < n_all:
                        why = ("micro\nheld" if _held_micro(a) and key.startswith(("t_xp", "xp_"))
                               else f"none in\n{n_all - len(vals)} of {n_all}\nruns")
                        ax.text(x, 0.5, why, transform=ax.get_xaxis_transform(), ha="center", va="center",
                                fontsize=8, color=_arch_color(a))
                ax.set_xlim(-0.6, len(archs) - 0.4)
                ax.set_xticks(range(len(archs)), archs)
                ax.set_ylabel(f"{label} [{unit}]")
                if not drawn:
                    ax.plot([], [])
                    ax.text(0.5, 0.5, "not applicable", transform=ax.transAxes, ha="center", fontsize=8)
                if j == 0:
                    ax.set_title(_EXPERIMENT_TITLES.get(k, k), loc="left", fontweight="bold")
    return fig


@dataclass(frozen=True)
class ExperimentTrace:
    """Time series of one emulated run (for :func:`experiment_traces_figure`).

    ``t`` [s], ``F`` measured force [N], ``F_des`` [N], ``xp`` passive side [m] (None: held).
    """

    arch: str
    t: np.ndarray
    F: np.ndarray
    F_des: np.ndarray
    xp: np.ndarray | None = None


def experiment_traces_figure(traces: Mapping[str, Sequence[ExperimentTrace]], *,
                             title: str | None = None) -> Figure:
    """The runs of each architecture overlaid, per experiment (the paper's figures): force
    (top row) and passive-side position (bottom row), one column per experiment."""
    keys = [k for k, v in traces.items() if v]
    with rc_context(STYLE):
        fig = _figure(title or "Experiments: force and passive-side position, runs overlaid per architecture")
        if not keys:
            _empty_note(fig.add_subplot(), "no experiment traces")
            return fig
        axs = fig.subplots(2, len(keys), squeeze=False, sharex="col")
        for j, k in enumerate(keys):
            aF, ax = axs[0, j], axs[1, j]
            des_drawn = False
            for tr in traces[k]:
                col = _arch_color(tr.arch)
                if not des_drawn:
                    aF.plot(tr.t, tr.F_des, color="k", lw=0.9, ls="--", label="F_des")
                    des_drawn = True
                aF.plot(tr.t, tr.F, color=col, lw=0.8, label=tr.arch)
                if tr.xp is not None:
                    ax.plot(tr.t, np.asarray(tr.xp) * 1e3, color=col, lw=0.8, label=tr.arch)
            aF.set_title(_EXPERIMENT_TITLES.get(k, k), loc="left")
            aF.set_ylabel("force F [N]")
            ax.set_ylabel("passive side xp [mm]")
            ax.set_xlabel("time [s]")
            h, l = aF.get_legend_handles_labels()
            uniq = dict(zip(l, h))
            aF.legend(uniq.values(), uniq.keys(), loc="best")
            if not ax.lines:
                ax.text(0.5, 0.5, "micro held (rb): no xp", transform=ax.transAxes, ha="center")
    return fig


def _fmt_val(v: Any, unit: str) -> str:
    v = _num(v)
    if not math.isfinite(v):
        return "-"
    if unit == "m":
        return f"{v * 1e6:.3g} µm"
    return f"{v:.3g}"


#: Rows of the comparison table per report page (a longer table continues on further pages).
COMPARISON_ROWS_PER_PAGE = 25


def comparison_table_pages(table: Any) -> int:
    """How many pages :func:`comparison_table_figure` needs for ``table``."""
    n = len((as_dict(table) or {}).get("rows", []))
    return max(1, -(-n // COMPARISON_ROWS_PER_PAGE))


def comparison_table_figure(table: Any, *, title: str | None = None, page: int = 0) -> Figure:
    """The paper's overall comparison, emulated: values per architecture, unified's relative
    improvement over lf and rb [%], and the paper's values beside them; page ``page`` of
    :func:`comparison_table_pages` (:data:`COMPARISON_ROWS_PER_PAGE` rows each)."""
    d = as_dict(table) or {}
    n = COMPARISON_ROWS_PER_PAGE
    rows_in = d.get("rows", [])[page * n:(page + 1) * n]
    if page and title is None:
        title = f"Overall comparison (emulated), continued ({page + 1} of {comparison_table_pages(d)})"
    rows = []
    for r in rows_in:
        unit = r.get("unit", "")
        v, s, im, pp, pim = (r.get(k, {}) for k in ("values", "std", "improvement", "paper", "paper_improvement"))
        cells = [r.get("experiment", ""), f"{r.get('label', r.get('metric'))} [{'µm' if unit == 'm' else unit}]"]
        for a in PAPER_NAMES:
            val = _fmt_val(v.get(a), unit).replace(" µm", "")
            sd = _num(s.get(a))
            if val != "-" and math.isfinite(sd) and sd > 1e-9 * abs(_num(v.get(a), 0.0)):
                val += f" ± {sd * (1e6 if unit == 'm' else 1):.2g}"
            cells.append(val)
        cells += ["-" if im.get(o) is None else f"{im[o]:+.0f} %" for o in ("lf", "rb")]
        # "vs lf" / "vs rb": unified's relative improvement over that architecture
        cells.append(" / ".join(_fmt_val(pp.get(a), unit).replace(" µm", "") for a in PAPER_NAMES))
        cells.append(" / ".join("-" if pim.get(o) is None else f"{pim[o]:+.0f} %" for o in ("lf", "rb")))
        rows.append(cells)
    notes = ["vs lf / vs rb: relative improvement of unified over lf / rb: " + d.get("improvement", ""),
             "Emulated values: mean ± std over the runs. Paper: the published values (real hardware)."]
    return table_figure(title or "Overall comparison (emulated) with the paper's values",
                        ["experiment", "metric", "unified", "lf", "rb", "vs lf", "vs rb",
                         "paper: unified / lf / rb", "paper: vs lf / rb"],
                        rows, notes=[n for n in notes if n],
                        col_widths=[0.12, 0.19, 0.1, 0.1, 0.1, 0.07, 0.07, 0.15, 0.11], fontsize=8.0)


# --------------------------------------------------------------------------- robot interface and margins
#
# Drawn from what a tune result stores: ``robot``, ``interface_model``, ``margins`` (python-control's
# margins of the sampled loop, :mod:`mmtool.tuning.margins`) and ``curves.loops`` (each loop's
# frequency response L(e^{jwT})); nothing is recomputed.

#: The note of a tune result without the interface and margin keys (a file of an older mmtool).
NO_MARGINS = "tune file has no robot interface or margins (an older mmtool's): rerun mmtool tune"

#: What each stored loop is broken at (``docs/tuning.md`` section 9).
LOOP_LABELS = {"macro": "macro loop, broken at the robot command u_M",
               "micro": "micro loop, broken at the micro command u_a"}


def _margin_loops(t: Mapping[str, Any]) -> list[str]:
    """The loops of ``t`` that have margins or a stored response, in :data:`LOOP_LABELS` order."""
    m = t.get("margins") if isinstance(t.get("margins"), Mapping) else {}
    c = t.get("curves") if isinstance(t.get("curves"), Mapping) else {}
    lc = c.get("loops") if isinstance(c.get("loops"), Mapping) else {}
    return [k for k in LOOP_LABELS if k in m or k in lc]


def _ms(v: Any, digits: int = 3) -> str:
    """A time [s] as ms (``null``: ``∞``, the margins' none/infinite)."""
    if v is None:
        return "∞"
    ms = _num(v) * 1e3
    return f"{ms:.0f}" if abs(ms) >= 10 ** digits else f"{ms:.{digits}g}"


def _g(v: Any, digits: int = 3, none: str = "∞") -> str:
    return none if v is None else f"{_num(v):.{digits}g}"


def disk_margin_circle(alpha: float) -> tuple[float, float] | None:
    """The region of the Nyquist plane a balanced (skew 0) disk margin ``alpha`` keeps ``L`` out of.

    With skew 0 the loop stays stable for every multiplicative perturbation ``L f`` with
    ``f = (1 + delta/2) / (1 - delta/2)``, ``|delta| < alpha``; it is the disk margin when
    ``alpha = 1 / max_w |S - 1/2|`` (``S = 1/(1 + L)``, python-control's :func:`control.disk_margins`).
    Equivalently ``|1 + L| / |1 - L| >= alpha/2`` at every frequency: ``L`` stays out of the
    Apollonius disk around ``-1`` of the points where that ratio is below ``a = alpha/2``, which
    crosses the real axis at ``-(1 - a)/(1 + a)`` and ``-(1 + a)/(1 - a)`` (the guaranteed gain
    variation ``(1 + a)/(1 - a)``, python-control's disk gain margin).

    Parameters
    ----------
    alpha : float
        Balanced disk margin [-].

    Returns
    -------
    (center, radius) : tuple of float, or None
        Center on the real axis and radius of that disk [-]; ``None`` unless ``0 < alpha < 2``
        (at ``alpha >= 2`` the region is a half plane or the outside of a disk).
    """
    if not (math.isfinite(alpha) and 0.0 < alpha < 2.0):
        return None
    a = alpha / 2.0
    return -(1.0 + a * a) / (1.0 - a * a), 2.0 * a / (1.0 - a * a)


def _interface_line(t: Mapping[str, Any]) -> str:
    """One line: the robot interface and the model the design was tuned on."""
    rob = t.get("robot")
    if not isinstance(rob, Mapping):
        return NO_MARGINS
    im = t.get("interface_model") if isinstance(t.get("interface_model"), Mapping) else {}
    rate = _num(rob.get("controller_rate_hz"))
    if rob.get("declared", True):
        s = (f"robot interface {_ms(rob.get('period_s'))} ms period, {_ms(rob.get('delay_s'))} ms latency"
             f" (from {rob.get('source', '?')})")
    else:
        s = "no robot interface declared: a command every controller sample, no latency"
    s += f"; controller {rate:g} Hz" if math.isfinite(rate) else ""
    s += "; " + _tuning_model(im, _margin_loops(t) or ("macro", "micro"))
    return s


def _tuning_model(im: Mapping[str, Any], loops: Sequence[str] = ("macro", "micro"), *, short: bool = False) -> str:
    """How the design was tuned: with the interface (the command delays of ``loops`` and their
    Padé orders) or on the continuous model."""
    if not im:
        return "not stored" if short else "tuning model not stored"
    if not im.get("sampled"):
        return "no (continuous model)" if short else "tuned on the continuous model without the interface"
    po = im.get("pade_order") or {}
    parts = [f"{k} {_ms(im.get(k + '_delay_s'))} ms (Padé {int(_num(po.get(k), 0))})"
             for k in loops if im.get(k + "_delay_s") is not None]
    head = "yes: " if short else "tuned with the command delays of the interface and the sampling: "
    return head + ", ".join(parts) if parts else ("yes" if short else "tuned with the interface")


def _stable_text(t: Mapping[str, Any]) -> str:
    if "margins_stable" not in t:
        return "-"
    rho = t.get("margins_spectral_radius")
    return ("stable" if t["margins_stable"] else "UNSTABLE") + (f" (ρ = {_num(rho):.4g})" if rho is not None else "")


def required_delay_margin(t: Mapping[str, Any], loop: str) -> float | None:
    """The delay margin [s] the loop ``loop`` of tune result ``t`` was required to keep (``None``:
    none): ``min_delay_margin_s`` for the macro loop, ``min_delay_margin_micro_s`` for the micro
    loop (docs/contract.md section 4.4); a file without the latter required the former of every loop."""
    if loop == "micro" and "min_delay_margin_micro_s" in t:
        v = t["min_delay_margin_micro_s"]
    else:
        v = t.get("min_delay_margin_s")
    return None if v is None else _num(v)


def _required_text(t: Mapping[str, Any], loop: str, delay: Any) -> str:
    req = required_delay_margin(t, loop)
    if req is None:
        return "not required"
    met = delay is None or _num(delay) >= _num(req)
    return f"{_ms(req)} ({'met' if met else 'MISSED'})"


def interface_table(tunes: Any, *, title: str | None = None) -> Figure:
    """The robot interface each design was tuned and checked at, and its stability margins
    per loop on the sampled loop, as the tune results store them (``robot``,
    ``interface_model``, ``margins``; docs/contract.md section 4)."""
    ts = _tunes(tunes)
    with rc_context(STYLE):
        fig = _figure(title or "Tuning: robot interface and stability margins (sampled loop with the interface)")
        if not ts:
            _empty_note(fig.add_subplot(), "no tune results given")
            return fig
        irows, mrows, old = [], [], []
        for t in ts:
            lab, axis = _tune_label(t), str(t.get("axis", ""))
            rob = t.get("robot")
            if not isinstance(rob, Mapping):
                old.append(f"{lab}/{axis}")
                irows.append([lab, axis, "-", "-", "-", "-", "not stored", "-"])
                continue
            rate = _num(rob.get("controller_rate_hz"))
            decl = (f"yes ({rob.get('source', '?')})" if rob.get("declared", True)
                    else "no: every controller sample")
            im = t.get("interface_model") if isinstance(t.get("interface_model"), Mapping) else {}
            irows.append([lab, axis, _ms(rob.get("period_s")), _ms(rob.get("delay_s")), decl,
                          f"{rate:g}" if math.isfinite(rate) else "-",
                          _tuning_model(im, _margin_loops(t) or ("macro", "micro"), short=True), _stable_text(t)])
            margins = t.get("margins") if isinstance(t.get("margins"), Mapping) else {}
            for loop in [k for k in LOOP_LABELS if k in margins]:
                m = margins[loop]
                mrows.append([lab, axis, loop, _g(m.get("gain_db")), _g(m.get("phase_deg")),
                              _ms(m.get("delay_s")), _required_text(t, loop, m.get("delay_s")),
                              _g(m.get("disk_alpha"), none="-"), _g(m.get("disk_gain_db"), none="-"),
                              _g(m.get("disk_phase_deg"), none="-"),
                              _g(m.get("crossover_hz"), 4, "none"), _g(m.get("phase_crossover_hz"), 4, "none")])
        # the rows of both tables share the page's height (at most 24 rows' worth each)
        n1, n2 = len(irows) + 1, max(len(mrows), 1) + 1
        a1, a2, a3, filler = fig.subplots(4, 1, height_ratios=[n1, n2, 4.0, max(24.0 - n1 - n2 - 4.0, 0.01)])
        for a in fig.axes:
            a.axis("off")
        filler.set_visible(False)
        a1.set_title("Robot interface and tuning model", loc="left", fontsize=9.5)
        _draw_table(a1, ["architecture", "axis", "period [ms]", "latency [ms]", "declared (source)",
                         "controller [Hz]", "delays in the tuning model", "sampled closed loop"], irows,
                    [0.095, 0.04, 0.08, 0.085, 0.2, 0.095, 0.27, 0.135], fontsize=8.0, bbox=[0, 0, 1, 1])
        a2.set_title("Stability margins per loop (sampled loop with the interface)", loc="left", fontsize=9.5)
        if mrows:
            _draw_table(a2, ["architecture", "axis", "loop", "gain margin [dB]", "phase margin [deg]",
                             "delay margin [ms]", "required [ms]", "disk α", "disk ± [dB]", "disk ± [deg]",
                             "crossover [Hz]", "phase crossover [Hz]"], mrows,
                        [0.09, 0.035, 0.05, 0.1, 0.11, 0.105, 0.09, 0.05, 0.07, 0.075, 0.09, 0.115],
                        fontsize=8.0, bbox=[0, 0, 1, 1])
        else:
            _empty_note(a2, "no margins stored: " + NO_MARGINS)
        notes = ["Margins of the loop the real-time target closes at the controller rate (the plant under a "
                 "zero-order hold, the controller by Tustin, the robot's hold and latency on the macro command), "
                 "broken at one command with the other loops closed, negative-feedback convention (critical "
                 "point -1); computed when tuning: disk margins by python-control, crossovers refined on the "
                 "exact response and checked against python-control (docs/tuning.md section 9).",
                 "Delay margin: the extra latency at that command the loop tolerates (smallest over the gain "
                 "crossovers); required: of the macro loop --min-delay-margin (default one robot period), of the "
                 "micro loop one controller period (docs/tuning.md section 9). Disk α: balanced disk "
                 "margin (skew 0), with the gain and phase variations it guarantees together. ∞ / none: no "
                 "gain or phase crossover below the Nyquist frequency. ρ: largest pole modulus of the sampled "
                 "closed loop."]
        notes += [f"{_tune_label(t)}/{t.get('axis')}: margins of the worst plant variant "
                  f"({t['margins_worst_variant']})" for t in ts if t.get("margins_worst_variant")]
        if old:
            notes.append(f"{', '.join(old)}: {NO_MARGINS}")
        _notes(a3, notes, width=165, y=1.0)  # narrower than the tables: no overhang to shrink them
    return fig


def margins_nyquist(tune: Any, *, span: float = 2.0, title: str | None = None) -> Figure:
    """Nyquist plot of each stored loop of one design near the critical point, with its margins.

    One panel per loop (``macro``; ``micro`` with a micro): the stored ``L(e^{jwT})`` from 0.1 Hz
    to the Nyquist frequency (solid; its mirror image for negative frequencies dashed), the unit
    circle, the critical point -1, the gain and phase crossovers the margins were taken at, and
    the disk around -1 that the balanced disk margin keeps ``L`` out of
    (:func:`disk_margin_circle`); the margins are written below.  The axes span ``span`` either
    side of -1.
    """
    t = as_dict(tune)
    label, axis = _tune_label(t), t.get("axis", "x")
    loops = _margin_loops(t)
    margins = t.get("margins") if isinstance(t.get("margins"), Mapping) else {}
    curves = t.get("curves") if isinstance(t.get("curves"), Mapping) else {}
    lcurves = curves.get("loops") if isinstance(curves.get("loops"), Mapping) else {}
    col = _arch_color(t.get("arch", ""))
    with rc_context(STYLE):
        fig = _figure(title or f"Tuning, axis {axis}: {label}, Nyquist plot of the sampled loops near -1")
        if not loops:
            _empty_note(fig.add_subplot(), f"{label}, axis {axis}: {NO_MARGINS}")
            return fig
        sub = [_interface_line(t), "sampled closed loop: " + _stable_text(t)]
        if t.get("margins_worst_variant"):
            sub.append(f"margins of the worst plant variant ({t['margins_worst_variant']})")
        import textwrap

        lines = [w for line in sub for w in textwrap.wrap(line, width=170)]
        fig.text(0.5, 0.95, "\n".join(lines), ha="center", va="top", fontsize=9)
        fig.get_layout_engine().set(rect=(0.0, 0.0, 1.0, 0.93 - 0.022 * len(lines)))
        axs = fig.subplots(2, len(loops), squeeze=False, height_ratios=[5.0, 1.0])
        for j, loop in enumerate(loops):
            ax, tx = axs[0, j], axs[1, j]
            tx.axis("off")
            m = margins.get(loop) or {}
            th = np.linspace(0.0, _TWO_PI, 361)
            ax.plot(np.cos(th), np.sin(th), color="0.55", lw=0.8, ls=":", label="unit circle |L| = 1")
            unstable = t.get("margins_stable") is False
            disk = None if unstable else disk_margin_circle(_num(m.get("disk_alpha")))
            if unstable:  # a disk margin presumes a stable nominal loop
                ax.text(0.5, 0.04, "the sampled closed loop is UNSTABLE: no margin holds (no disk drawn)",
                        transform=ax.transAxes, ha="center", fontsize=9, color="#d62728", fontweight="bold")
            if disk is not None:
                from matplotlib.patches import Circle

                c0, r0 = disk
                ax.add_patch(Circle((c0, 0.0), r0, facecolor="#d62728", alpha=0.12, edgecolor="#d62728",
                                    lw=0.9, ls="--", label=f"kept out by the disk margin α = {_num(m['disk_alpha']):.3g}"))
            lc = lcurves.get(loop)
            if isinstance(lc, Mapping):
                f, re, im = _arr(lc["f_hz"]), _arr(lc["re"]), _arr(lc["im"])
                ax.plot(re, -im, color=col, lw=0.8, ls="--", alpha=0.6, label="negative frequencies (mirror)")
                ax.plot(re, im, color=col, lw=1.4,
                        label=f"L(e^jωT), {f[0]:.3g} Hz to {f[-1]:.4g} Hz")
                _direction_arrows(ax, re, im, col, span)
                for key, mk, what in (("crossover_hz", "o", "gain crossover"),
                                      ("phase_crossover_hz", "s", "phase crossover")):
                    fc = m.get(key)
                    if fc is not None and f[0] <= _num(fc) <= f[-1]:
                        lf = np.log(f)
                        p = (np.interp(math.log(_num(fc)), lf, re), np.interp(math.log(_num(fc)), lf, im))
                        ax.plot(*p, mk, color=col, ms=6, mfc="white", mew=1.3, label=f"{what} {_num(fc):.3g} Hz")
            else:
                ax.text(0.5, 0.92, "no stored loop response (curves.loops): rerun mmtool tune",
                        transform=ax.transAxes, ha="center", fontsize=8.5, color="#d62728")
            ax.plot([-1.0], [0.0], "+", color="#d62728", ms=12, mew=2.0, label="critical point -1")
            ax.axhline(0.0, color="0.3", lw=0.5)
            ax.axvline(0.0, color="0.3", lw=0.5)
            ax.set_xlim(-1.0 - span, -1.0 + span)
            ax.set_ylim(-span, span)
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("Re L [-]")
            ax.set_ylabel("Im L [-]")
            ax.set_title(LOOP_LABELS[loop], loc="left")
            ax.legend(loc="upper left", fontsize=7.5, framealpha=0.9)
            tx.text(0.5, 1.0, _margins_text(t, loop, m), transform=tx.transAxes, va="top", ha="center",
                    multialignment="left", fontsize=9)
    return fig


def _margins_text(t: Mapping[str, Any], loop: str, m: Mapping[str, Any]) -> str:
    if not m:
        return "no margins stored for this loop"
    pc, gc = m.get("phase_crossover_hz"), m.get("crossover_hz")
    lines = [f"gain margin {_g(m.get('gain_db'))} dB" + (f" (phase crossover {_g(pc)} Hz)" if pc is not None
                                                          else " (no phase crossover)"),
             f"phase margin {_g(m.get('phase_deg'))}°" + (f", delay margin {_ms(m.get('delay_s'))} ms at "
                                                          f"{_g(gc)} Hz" if gc is not None else
                                                          f", delay margin {_ms(m.get('delay_s'))} ms"),
             f"required delay margin: {_required_text(t, loop, m.get('delay_s'))}".replace("(met)", "ms: met")
             .replace("(MISSED)", "ms: MISSED"),
             f"disk margin α = {_g(m.get('disk_alpha'), none='-')}: gain ± {_g(m.get('disk_gain_db'), none='-')} dB "
             f"and phase ± {_g(m.get('disk_phase_deg'), none='-')}° together"]
    return "\n".join(lines)


def _direction_arrows(ax, re: np.ndarray, im: np.ndarray, color: str, span: float, n: int = 3) -> None:
    """``n`` arrowheads along the curve (increasing frequency), evenly spaced by arc length over
    the part in view."""
    ok = np.isfinite(re) & np.isfinite(im) & (np.abs(re + 1.0) < span * 0.95) & (np.abs(im) < span * 0.95)
    seg = ok[:-1] & ok[1:]
    ds = np.where(seg, np.hypot(np.diff(re), np.diff(im)), 0.0)
    total = float(ds.sum())
    if total <= 0.0:
        return
    cum = np.cumsum(ds)
    for frac in (np.arange(n) + 0.5) / n:
        i = int(np.searchsorted(cum, frac * total))
        i = min(max(i, 0), re.size - 2)
        if seg[i]:
            ax.annotate("", xy=(re[i + 1], im[i + 1]), xytext=(re[i], im[i]),
                        arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2, mutation_scale=12))


#: Titles of the assembly tasks' pages.
_ASSEMBLY_TITLES = {"peg-in-hole": "peg-in-hole (peg 16 mm, hole 16.8 mm, 20 N)",
                    "gear": "gear assembly (two gears, 20 N)", "board": "circuit-board assembly (four pins, 10 N)"}


def assembly_figure(experiments: Any, task: str, *, title: str | None = None) -> Figure:
    """One assembly task (``docs/experiments.md``, "Assembly tasks"): the first run's 3-D tool-tip
    path per architecture, its contact forces per axis, and the task time of every run
    (force-controlled; runs not inserted within the time limit are counted, not drawn)."""
    res = _experiment_results(experiments).get(task, {})
    archs = _ordered(res)
    with rc_context(STYLE):
        fig = _figure(title or f"Assembly: {_ASSEMBLY_TITLES.get(task, task)} -- first run and every run's time")
        if not archs:
            _empty_note(fig.add_subplot(), f"no {task} results")
            return fig
        gs = fig.add_gridspec(3, max(3, len(archs)))
        for j, a in enumerate(archs):
            ax = fig.add_subplot(gs[0, j], projection="3d")
            tr = res[a].get("trace") or {}
            X, Y, Z = (np.asarray(tr.get(k) or [], dtype=float) * 1e3 for k in ("X", "Y", "Z"))
            if X.size:
                ax.plot(X, Y, -Z, color=_arch_color(a), lw=0.8)
                ax.plot(X[:1], Y[:1], -Z[:1], "o", color="k", ms=3)
                for r in (res[a].get("runs") or [])[:1]:
                    for off in r.get("offsets") or []:
                        ax.plot([off[0] * 1e3], [off[1] * 1e3], [0.0], "x", color="k", ms=5)
            ax.set_title(f"{a}: tool-tip path (x: opening)", fontsize=9)
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            ax.set_zlabel("z [mm] (up)")
        for i, (k, lab) in enumerate((("Fx", "F_x"), ("Fy", "F_y"), ("Fz", "F_z"))):
            ax = fig.add_subplot(gs[1, i])
            for a in archs:
                tr = res[a].get("trace") or {}
                t = np.asarray(tr.get("t") or [], dtype=float)
                f = np.asarray(tr.get(k) or [], dtype=float)
                if t.size and t.size == f.size:
                    ax.plot(t, f, color=_arch_color(a), lw=0.8, label=a)
            ax.set_xlabel("t [s] (parts one after the other)")
            ax.set_ylabel(f"{lab} [N]")
            if i == 0:
                ax.legend(loc="upper right")
        ax = fig.add_subplot(gs[2, :2])
        rng = np.random.default_rng(0)
        for x, a in enumerate(archs):
            runs = res[a].get("runs") or []
            vals = [_num(r.get("t_task")) for r in runs]
            ok = [v for v in vals if math.isfinite(v)]
            if ok:
                ax.bar(x, float(np.mean(ok)), width=0.6, color=_arch_color(a), alpha=0.3)
                ax.plot(x + rng.uniform(-0.15, 0.15, len(ok)), ok, "o", ms=3, color=_arch_color(a))
            ax.text(x, 0.92, f"{len(ok)} of {len(runs)} inserted", transform=ax.get_xaxis_transform(),
                    ha="center", va="center", fontsize=8, color=_arch_color(a))
        ax.set_xlim(-0.6, len(archs) - 0.4)
        ax.set_xticks(range(len(archs)), archs)
        ax.set_ylabel("force-controlled task time per run [s]")
        ax = fig.add_subplot(gs[2, 2])
        st = res[archs[0]].get("settings") or {}
        sp = st.get("spiral") or {}
        lines = [f"F_des z = {_num(st.get('F_des')):g} N, x = y = 0 N",
                 f"friction mu = {_num(st.get('mu')):g}",
                 f"spiral: pitch {_num(sp.get('pitch')) * 1e3:g} mm, {_num(sp.get('speed')) * 1e3:g} mm/s",
                 f"time limit {_num(st.get('timeout')):g} s per part",
                 f"offset of the opening: disc r = {_num(st.get('offset_max')) * 1e3:g} mm"]
        if "transfer_s" in st:
            lines.append(f"totals add a fixed transfer {_num(st.get('transfer_s')):g} s")
        rms = [(a, (res[a].get("summary") or {}).get("lateral_rms") or {},
                (res[a].get("summary") or {}).get("lateral_rms_engaged") or {}) for a in archs]
        if any(w for _, w, _ in rms):
            lines.append("lateral force RMS, whole run / after entering")
            lines.append("the first opening (mean over the runs):")
            lines += [f"  {a}: {_fmt_val(w.get('mean'), 'N')} / {_fmt_val(e.get('mean'), 'N')} N" for a, w, e in rms]
        ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=8, transform=ax.transAxes)
        ax.set_axis_off()
    return fig


# --------------------------------------------------------------------------- free air

#: What the frozen contact-state certificates cannot say, and which experiments can (issue 21).
TRANSITIONS_NOTE = ("Certifying each contact state frozen (free air, contact) says nothing about switching between "
                    "them (impact, stick and slip): the collision, free-air and assembly experiments are the "
                    "evidence for the transitions.")


def _free_air_axis(kind: str, r: Mapping[str, Any]) -> str:
    """A few words on one axis of a free-air result (the JSON keeps the full reason)."""
    runs = r.get("runs") or []
    if not runs:
        return "-"
    stops = [_num(x.get("t_end_stop")) for x in runs if x.get("t_end_stop") is not None]
    div = [_num(x.get("t_diverged")) for x in runs if x.get("t_diverged") is not None]
    txt = f"|xp| {max(_num(x.get('max_xp')) for x in runs) * 1e3:.3g} mm"
    txt += f", end stop {len(stops)}/{len(runs)} (first {min(stops):.3g} s)" if stops else ", no end stop"
    if div:
        txt += f", diverged {len(div)}/{len(runs)} (first {min(div):.3g} s)"
    travel = max(_num(x.get("max_travel")) for x in runs)
    if kind == "free-air-step":
        x0 = runs[0]
        if x0.get("t_band") is not None:
            txt += f", in band {_num(x0.get('t_band')):.3g} s (overshoot {_num(x0.get('overshoot')):.0%})"
        elif "does not read xp" in str(x0.get("reason")):
            txt += ", no xp path"
        else:
            e, st = _num(x0.get("final_error")), _num(x0.get("step"))
            txt += f", never in band (xp at the end {(e + st) * 1e3:.2g} mm)"
        txt += f", tool travel {travel * 1e3:.3g} mm"
    elif travel > 1e-3:
        txt += f", tool travel {travel * 1e3:.3g} mm"
    return txt


def free_air_figure(experiments: Any, *, title: str | None = None) -> Figure:
    """The free-air experiments (``docs/experiments.md``, "Free air"): per axis the first run's
    measured ``xp`` of the hold (``xp_des = 0``) and of the centring step, every architecture,
    with the micro's range of motion and the step's band; below, per architecture and axis,
    the largest ``|xp|``, the end stops, the tool's travel and the step's time into the band or
    why it never got there."""
    res = _experiment_results(experiments)
    kinds = [k for k in ("free-air-hold", "free-air-step") if res.get(k)]
    with rc_context(STYLE):
        fig = _figure(title or "Free air (no contact, F_des = 0): hold at xp_des = 0 and a 1 mm centring step")
        if not kinds:
            _empty_note(fig.add_subplot(), "no free-air results")
            return fig
        axes: list[str] = []
        for k in kinds:
            for r in res[k].values():
                axes += [a for a in (r.get("axes") or {}) if a not in axes]
        axes = axes[:3]
        gs = fig.add_gridspec(len(axes) + 1, 2, height_ratios=[1.0] * len(axes) + [1.3])
        for j, k in enumerate(("free-air-hold", "free-air-step")):
            per = res.get(k) or {}
            for i, axn in enumerate(axes):
                ax = fig.add_subplot(gs[i, j])
                rom, step, band = math.nan, 0.0, 0.02
                for a in _ordered(per):
                    r = (per[a].get("axes") or {}).get(axn) or {}
                    tr = r.get("trace") or {}
                    t = np.asarray(tr.get("t") or [], dtype=float)
                    xp = np.asarray(tr.get("xp") or [], dtype=float)
                    rom = _num(r.get("rom_m"), rom)
                    step, band = _num(per[a].get("step"), 0.0), _num(per[a].get("band"), 0.02)
                    if t.size and t.size == xp.size:
                        ax.plot(t, xp * 1e3, color=_arch_color(a), lw=0.8, label=a)
                    runs = r.get("runs") or []
                    ts = runs[0].get("t_end_stop") if runs else None
                    if ts is not None:
                        ax.axvline(_num(ts), color=_arch_color(a), lw=0.6, ls=":")
                if math.isfinite(rom):
                    for sgn in (-1, 1):
                        ax.axhline(sgn * rom * 1e3, color="0.4", lw=0.7, ls="--")
                if step:
                    ax.axhspan((step - band * abs(step)) * 1e3, (step + band * abs(step)) * 1e3, color="0.8",
                               alpha=0.6, lw=0)
                if not per:
                    _empty_note(ax, f"{k} not run")
                ax.set_ylabel(f"{axn}: xp [mm]")
                if i == 0:
                    ax.set_title("hold, xp_des = 0" if k == "free-air-hold" else
                                 f"centring step, xp_des = {step * 1e3:g} mm (grey: {band:.0%} band)", fontsize=9)
                    if per:
                        ax.legend(loc="upper right")
                if i == len(axes) - 1:
                    ax.set_xlabel("t [s] (first run, measured)")
        ax = fig.add_subplot(gs[len(axes), :])
        ax.set_axis_off()
        lines = []
        for k in kinds:
            for a in _ordered(res[k]):
                per_axis = res[k][a].get("axes") or {}
                lines.append(f"{'hold' if k == 'free-air-hold' else 'step'} {a}: "
                             + "; ".join(f"{axn}: {_free_air_axis(k, r)}" for axn, r in per_axis.items()))
        lines.append("Dashed: the micro's end stops (range of motion of the active side; xp, the passive side, "
                     "adds the flexure's deflection); dotted: the first run's first end stop.  Reasons in full: "
                     "the experiments JSON (runs[].reason).")
        _notes(ax, lines + [TRANSITIONS_NOTE], width=180, y=1.0)
    return fig
