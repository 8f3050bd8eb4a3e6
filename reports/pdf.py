"""Assemble the report: one PDF with every figure and table (:func:`build_report`).

Inputs are the JSON documents the other commands write (or the result objects behind
them) -- whatever is given is reported, what is missing is listed on the title page:

=================  ==========================================================================
input              written by
=================  ==========================================================================
plant              ``mmtool identify MANIFEST.toml --json PLANT.json`` (or any plant JSON)
identify           ``mmtool identify MANIFEST.toml --report-json RESULTS.json``
                   (per-dataset results, groups, checks, and the ``report_traces`` drawn on the
                   identification pages: decimated time series, H1 FRF, models)
tunes              ``mmtool tune PLANT.json --arch A --json tune_A.json`` (one per architecture;
                   ``--axis all`` files give one entry per axis)
experiments        ``mmtool experiment all PLANT.json tune_*.json --json experiments.json``
=================  ==========================================================================

Sections: title page, identification (time series, Bode + FRF + coherence per axis,
cut-off boxplots, stiffness map, parameter table), tuning (per axis: weights vs achieved
responses, ``F_des -> F`` Bode, step responses, and per tuned design a Nyquist page and a
contact-state page (:mod:`mmtool.reports.contact_figures`); then
the gains table and the robot interface and margins table), experiments (bandwidth, runs per
architecture, time series of the first runs), comparison table.

The PDF is deterministic: identical inputs give identical bytes (``CreationDate=None`` and a
fixed producer in the metadata; matplotlib's PDF backend adds nothing else that varies).
It is written atomically (temporary file, then renamed over the destination).

Speed: a page's layout is computed once, by its layout engine (:func:`_laid_out`), instead of
the full draw without output that ``savefig`` makes for it before the real one.  With
``jobs > 1`` (POSIX, ``fork``) worker processes build the figures and compute their layouts
while this process writes the pages, in order, into the one PDF: the pages arrive pickled
with their positions fixed, and the bytes are the same as with ``jobs = 1``
(``tests/test_report.py``, ``benchmarks/run_phases.py``).  Pickling the pages costs about a
third more CPU, so this pays only with a core to spare (docs/contract.md, ``mmtool report``).
:class:`PagesAhead` builds and lays out the identification and tuning pages earlier, in this
process, while it would otherwise wait (``mmtool run`` with ``--jobs`` > 1 does so while its
workers tune and run the experiments); :func:`render_report` then only writes them.

The report draws what it is given and simulates nothing: the identification pages show the
time series, FRF and models the identification stored (``report_traces``; a results file
without them, an older mmtool's, gets a note on the title page and no time-series or Bode
pages); the experiments' time-series page shows the first run of each collision and trajectory experiment as the experiments JSON stores it (the
``trace`` of each result); a file without traces (an older mmtool's) is named on the title
page instead.  Each assembly task (peg-in-hole, gear, board) has a page: the first run's 3-D
tool-tip path, its forces per axis, every run's task time and the lateral force RMS.  The
free-air experiments (hold and centring step) have one page: the first run's ``xp`` per axis
and architecture, the end stops, and why a step never reached its band.

The tuning pages draw the ``curves`` each tune JSON stores (``F_des -> F`` Bode, channel
responses with their weights' bounds, the 20 N step; :func:`mmtool.tuning.analysis.tune_curves`);
a tune file without them (an older mmtool's) gets a note on those pages instead.  The margins
pages draw what each tune JSON stores of the robot interface and the sampled loop (``robot``,
``interface_model``, ``margins``, ``curves.loops``; :mod:`mmtool.tuning.margins`): the Nyquist
plot of each loop, the disk its disk margin excludes and the margins python-control gave when
tuning; nothing is recomputed, and a file without these keys is named on the title page.
"""

from __future__ import annotations

import io as _io
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..progress import Progress, report
from ..architectures.paper import PAPER_NAMES
from ..architectures.registry import names as arch_names
from .contact_figures import contact_certificate
from .figures import (ExperimentTrace, IdentTrace, as_dict, bandwidth_experiment_figure,
                      comparison_table_figure, cutoff_boxplots, experiment_runs_figure,
                      experiment_traces_figure, assembly_figure, force_bode, identification_bode, identification_residuals,
                      identification_time_series, interface_table, margins_nyquist, parameter_table,
                      required_delay_margin, step_responses, stiffness_map, text_page, tuning_table,
                      tuning_weights)
from .figures import comparison_table_pages, free_air_figure

__all__ = ["ReportResult", "PagesAhead", "build_report", "render_report", "identification_traces", "experiment_traces",
           "load_report_inputs", "SECTIONS", "NO_TRACES"]

SECTIONS = ("identification", "tuning", "experiments", "comparison table")

_UNITS = {("lowpass2", "in"): "m/s", ("lowpass2", "out"): "m/s", ("flexure", "in"): "m", ("flexure", "out"): "m"}


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    path : str
        The PDF.
    pages : int
        Number of pages.
    titles : tuple of str
        Title of every page, in order.
    missing : tuple of str
        Inputs or parts that were not provided or not available (also on the title page).
    n_bytes : int
        Size of the PDF [bytes].
    """

    path: str
    pages: int
    titles: tuple[str, ...]
    missing: tuple[str, ...]
    n_bytes: int

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "pages": self.pages, "titles": list(self.titles),
                "missing": list(self.missing), "n_bytes": self.n_bytes}


# --------------------------------------------------------------------------- data for figures

NO_TRACES = "identify results store no traces: rerun mmtool identify"


def identification_traces(identify: Any) -> tuple[dict[str, list[IdentTrace]], list[str]]:
    """One :class:`IdentTrace` per (axis, role, variant) of the dynamic models, by axis.

    Built from the ``report_traces`` the identification stored (the first dataset's decimated
    time series and H1 FRF, and every model of the group; :mod:`mmtool.sysid.report_trace`):
    nothing is re-read, re-simulated or re-estimated.

    Returns
    -------
    traces : dict axis -> list of IdentTrace
    notes : list of str
        :data:`NO_TRACES` for a results file without ``report_traces`` (an older mmtool's).
    """
    from ..contract import ReportTrace

    d = as_dict(identify) or {}
    if "report_traces" not in d:
        return {}, [NO_TRACES]
    out: dict[str, list[IdentTrace]] = {}
    for i, raw in enumerate(d.get("report_traces") or []):
        st = raw if isinstance(raw, ReportTrace) else ReportTrace.from_dict(raw, source=f"report_traces[{i}]")
        label = st.dataset + (f" (1 of {st.n_datasets} datasets)" if st.n_datasets > 1 else "")
        out.setdefault(st.axis, []).append(IdentTrace(
            label=label, stored=st, input_unit=_UNITS.get((st.model, "in"), ""),
            output_unit=_UNITS.get((st.model, "out"), "")))
    return out, []


def experiment_traces(experiments: Any) -> tuple[dict[str, list[ExperimentTrace]], list[str]]:
    """The stored first run of every collision and trajectory experiment per architecture, for
    the time-series figure.

    Each result carries the signals of its first run (``trace``: ``t``, ``F``, ``F_des``, ``xp``,
    decimated by the experiment); they are drawn as they are, nothing is re-simulated.  rb
    holds its micro, so its ``xp`` is not drawn.

    Returns
    -------
    traces : dict experiment key -> list of ExperimentTrace
    notes : list of str
        Results without a usable trace (an experiments file of an older mmtool), not drawn.
    """
    d = as_dict(experiments) or {}
    res = d.get("results", {})
    out: dict[str, list[ExperimentTrace]] = {}
    lacking: list[str] = []
    for key in ("collision_inside", "collision_outside", "trajectory"):
        for arch in [a for a in arch_names() if a in res.get(key, {})]:
            tr = res[key][arch].get("trace") or {}
            sig = {k: np.asarray(tr.get(k) or [], dtype=float) for k in ("t", "F", "F_des", "xp")}
            n = sig["t"].size
            if n == 0 or any(sig[k].size != n for k in ("F", "F_des")) or sig["xp"].size not in (0, n):
                lacking.append(f"{key} {arch}")
                continue
            xp = None if sig["xp"].size == 0 else sig["xp"]
            out.setdefault(key, []).append(ExperimentTrace(arch=arch, t=sig["t"], F=sig["F"], F_des=sig["F_des"],
                                                           xp=xp))
    notes = []
    if lacking:
        notes.append(f"the experiments file stores no time series for {', '.join(lacking)} (written by an older "
                     f"mmtool?): not shown; rerun mmtool experiment ... --json to store them")
    return out, notes


# --------------------------------------------------------------------------- inputs

def load_report_inputs(*, plant: str | os.PathLike | None = None, identify: str | os.PathLike | None = None,
                       tunes: Sequence[str | os.PathLike] = (),
                       experiments: str | os.PathLike | None = None) -> dict[str, Any]:
    """Read the JSON files of :func:`build_report` with one-line errors naming the file
    (the readers of :mod:`mmtool.contract`)."""
    from ..contract import load_plant, read_experiments, read_identify_results, read_tune

    out: dict[str, Any] = {"plant": None, "identify": None, "tunes": [], "experiments": None, "sources": {}}
    if plant is not None:
        out["plant"] = load_plant(plant)
        out["sources"]["plant"] = str(plant)
    if identify is not None:
        out["identify"] = read_identify_results(identify)
        out["sources"]["identify"] = str(identify)
    for f in tunes:
        out["tunes"].extend(read_tune(f).results.values())
        out["sources"].setdefault("tunes", []).append(str(f))
    if experiments is not None:
        out["experiments"] = read_experiments(experiments)
        out["sources"]["experiments"] = str(experiments)
    return out


# --------------------------------------------------------------------------- report

def _margins_summary(t: Mapping[str, Any]) -> str:
    """``"; robot 8 ms / 2 ms, delay margins macro 25.7 ms (required 8 ms), micro 26.8 ms (required
    1 ms)"`` of a tune result ("" without margins)."""
    rob, m = t.get("robot"), t.get("margins")
    if not isinstance(rob, Mapping) or not isinstance(m, Mapping) or not m:
        return ""
    s = (f"; robot {rob['period_s'] * 1e3:g} ms / {rob['delay_s'] * 1e3:g} ms" if rob.get("declared", True)
         else "; no robot interface declared")
    parts = []
    for loop, v in m.items():
        dm = v.get("delay_s") if isinstance(v, Mapping) else None  # null: no gain crossover, infinite
        req = required_delay_margin(t, loop)
        parts.append(f"{loop} {'∞' if dm is None else f'{dm * 1e3:.3g} ms'}"
                     + ("" if req is None else f" (required {req * 1e3:.3g} ms)"))
    s += ", delay margins " + ", ".join(parts)
    if "margins_stable" in t and not t["margins_stable"]:
        s += ", sampled loop UNSTABLE"
    return s


def _title_lines(plant, identify, tunes, experiments, sources, missing) -> list[str]:
    lines = ["## Setup"]
    ident = as_dict(identify) or {}
    setup = ident.get("setup") or {}
    meta = {}
    if plant is not None:
        meta = getattr(plant, "meta", None) or (as_dict(plant) or {}).get("meta", {}) or {}
    name = setup.get("name") or meta.get("setup") or "-"
    lines.append(f"setup: {name}" + ("  (EMULATED recordings, not hardware)" if setup.get("emulated")
                                     or meta.get("emulated") else ""))
    if setup.get("description"):
        lines.append(f"description: {setup['description']}")
    if plant is not None:
        from ..models import Plant

        p = plant if isinstance(plant, Plant) else Plant.from_dict(as_dict(plant), source="plant")
        for a, ax in p.axes.items():
            lines.append(f"axis {a}: macro K {ax.macro.K:.4g}, zeta {ax.macro.zeta:.3g}, fc {ax.macro.fc_hz:.4g} Hz; "
                         f"micro active K {ax.micro_active.K:.4g}, zeta {ax.micro_active.zeta:.3g}, "
                         f"fc {ax.micro_active.fc_hz:.4g} Hz; flexure m {ax.flexure.m:.4g} kg, "
                         f"c {ax.flexure.c:.4g} N s/m, k {ax.flexure.k / 1e3:.4g} N/mm; "
                         f"k_env {ax.k_env / 1e3:.4g} N/mm; ROM ±{ax.rom_m * 1e3:.3g} mm, v_max {ax.v_max:g} m/s")
    lines.append("## Inputs")
    for k, v in sources.items():
        lines.append(f"{k}: {', '.join(v) if isinstance(v, list) else v}")
    if tunes:
        lines.append("## Tuning results")
        for t in tunes:
            t = as_dict(t)
            lines.append(f"{t.get('arch')} ({t.get('method', 'hinf')}), axis {t.get('axis')}: bandwidth "
                         f"{float(t.get('bandwidth_hz') or math.nan):.4g} Hz, gamma {float(t.get('gamma') or math.nan):.4g}, "
                         f"{'stable' if t.get('stable') else 'UNSTABLE'}" + _margins_summary(t))
    lines.append("## Not provided")
    lines.extend(missing or ["nothing: every part of the report is present"])
    lines.append("## Contents")
    lines.append("identification: measured vs simulated time series, Bode with H1 FRF and coherence, cut-off "
                 "boxplots, stiffness map, parameter table; tuning: weights vs achieved responses, F_des -> F "
                 "Bode, step responses, Nyquist plot of the sampled loops per architecture, gains, robot "
                 "interface and margins; experiments: bandwidth, runs per architecture, time series; "
                 "comparison table.")
    return lines


def _laid_out(fig):
    """``fig`` with its layout engine's positions computed once, with the PDF backend's text
    metrics, and then fixed (layout engine ``"none"``).

    ``savefig`` would do the same inside a full draw without output before the real draw
    (matplotlib ``print_figure``); the layout engine alone gives the same positions, so the
    page's bytes do not change."""
    from matplotlib.backends.backend_pdf import FigureCanvasPdf

    engine = fig.get_layout_engine()
    if engine is not None and fig.axes:
        FigureCanvasPdf(fig)  # the layout measures text as the PDF does (not as the default PNG canvas)
        engine.execute(fig)
        fig.set_layout_engine(None)  # None, not "none": savefig then skips its own pre-draw
    return fig


_FORKED_FIGURES: list = []  # the page list a forked worker of _pages reads (set before the fork)


def _forked_page(i: int):
    """Worker of :func:`_pages`: page ``i`` built and laid out (returned pickled by the pool)."""
    fn, a, kw = _FORKED_FIGURES[i][1]
    return _laid_out(fn(*a, **kw))


class _pages:
    """Context manager: an iterator over the laid-out figures of ``figures`` (``(name, (fn,
    args, kwargs))``), in order; ``ready`` maps an index to a figure already built and laid
    out (:class:`PagesAhead`).  The others: with ``jobs > 1`` and ``fork`` available they are
    built in ``jobs`` worker processes, otherwise here, one at a time."""

    def __init__(self, figures, jobs: int, ready: Mapping[int, Any] | None = None):
        self.figures, self.jobs, self.pool, self.ready = figures, jobs, None, dict(ready or {})

    def __enter__(self):
        import multiprocessing

        global _FORKED_FIGURES
        todo = [i for i in range(len(self.figures)) if i not in self.ready]
        if self.jobs > 1 and len(todo) > 1 and "fork" in multiprocessing.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            _FORKED_FIGURES = self.figures
            self.pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(todo)),
                                            mp_context=multiprocessing.get_context("fork"))
            built = self.pool.map(_forked_page, todo)
        else:
            built = (_laid_out(fn(*a, **kw)) for fn, a, kw in (self.figures[i][1] for i in todo))
        # built yields the pages of todo in their order, which is the pages' order
        return (self.ready.pop(i) if i in self.ready else next(built) for i in range(len(self.figures)))

    def __exit__(self, *exc):
        global _FORKED_FIGURES
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            _FORKED_FIGURES = []
        return False


def _adder(figures: list):
    """``add(name, fn, *args, **kwargs)``: appends the page ``(name, (fn, args, kwargs))`` to ``figures``."""

    def add(name, fn, *a, **kw):
        figures.append((name, (fn, a, kw)))

    return add


def _identification_figures(identify: Any) -> tuple[list, list[str]]:
    """The identification section's pages ``(name, (fn, args, kwargs))`` and its notes."""
    figures: list[tuple[str, Any]] = []
    add = _adder(figures)
    traces, tnotes = identification_traces(identify)
    for axis, trs in traces.items():
        add(f"identification {axis}: time series", identification_time_series, trs,
            title=f"Identification, axis {axis}: measured vs simulated output (simulation, zero initial state)")
        add(f"identification {axis}: Bode", identification_bode, trs,
            title=f"Identification, axis {axis}: identified models, H1 FRF and coherence")
        add(f"identification {axis}: residuals", identification_residuals, trs, identify,
            title=f"Identification, axis {axis}: residual autocorrelation and input cross-correlation")
    add("identification: cut-off boxplots", cutoff_boxplots, identify)
    add("identification: stiffness map", stiffness_map, identify)
    add("identification: parameter table", parameter_table, identify)
    return figures, tnotes


def _tuning_figures(tunes: list[dict]) -> list:
    """The tuning section's pages ``(name, (fn, args, kwargs))`` (``tunes``: tune JSON dicts)."""
    figures: list[tuple[str, Any]] = []
    add = _adder(figures)
    by_axis: dict[str, list[dict]] = {}
    for t in tunes:
        by_axis.setdefault(str(t.get("axis", "x")), []).append(t)
    for axis, ts in by_axis.items():
        sfx = f", axis {axis}"
        add(f"tuning {axis}: weights", tuning_weights, ts,
            title=f"Tuning{sfx}: achieved closed-loop responses (solid) against the weights' bounds 1/|W| (dashed)")
        add(f"tuning {axis}: force Bode", force_bode, ts, title=f"Tuning{sfx}: force closed loop F_des → F")
        add(f"tuning {axis}: step responses", step_responses, ts,
            title=f"Tuning{sfx}: response to a 20 N step of F_des (linear model, in contact)")
        order = {a: i for i, a in enumerate(arch_names())}
        for t in sorted(ts, key=lambda t: (order.get(t.get("arch"), len(order)), t.get("method", ""))):
            add(f"tuning {axis}: {t.get('arch')} ({t.get('method', 'hinf')}) margins", margins_nyquist, t)
            if isinstance(t.get("contact_states"), list):
                add(f"tuning {axis}: {t.get('arch')} ({t.get('method', 'hinf')}) contact states",
                    contact_certificate, t)
    add("tuning: results and gains table", tuning_table, tunes)
    add("tuning: robot interface and margins table", interface_table, tunes)
    return figures


class PagesAhead:
    """Report pages built and laid out ahead of :func:`build_report`, while this process would
    otherwise wait (``mmtool run``: the identification pages while the tunes run, the tuning
    pages while the experiments run).

    :meth:`add_identification` and :meth:`add_tuning` register a section's inputs;
    :meth:`build_one` builds and lays out its next page.  :func:`render_report` (``ahead=``)
    takes every section whose inputs are the very objects it is given (``is``, element by
    element for the tunes), with the pages built so far, and builds the rest itself.  The pages
    are the figures it would build from those inputs, so the PDF's bytes do not change
    (``tests/test_report.py``).  Used once: :func:`render_report` takes the pages out.
    """

    def __init__(self) -> None:
        self._sections: dict[str, tuple[tuple, list, list[str], dict[int, Any]]] = {}

    def add_identification(self, identify: Any) -> None:
        """The identification section of ``identify`` (a ManifestResult or its JSON)."""
        figs, notes = _identification_figures(identify)
        self._sections["identification"] = ((identify,), figs, notes, {})

    def add_tuning(self, tunes: Sequence[Any]) -> None:
        """The tuning section of ``tunes`` (TuneResult or tune JSON, the ones given to the report)."""
        tunes = list(tunes)
        self._sections["tuning"] = (tuple(tunes), _tuning_figures([as_dict(t) for t in tunes]), [], {})

    @property
    def pending(self) -> int:
        """Pages registered and not built yet."""
        return sum(len(figs) - len(built) for _, figs, _, built in self._sections.values())

    def build_one(self) -> bool:
        """Build and lay out the next page; ``False`` when every registered page is built.

        A page that fails to build drops its section (the error is not raised here):
        :func:`render_report` builds that section itself and raises the error there, where it
        would have without pages built ahead (after the other output files are written)."""
        for name, (_, figs, _, built) in self._sections.items():
            if len(built) < len(figs):
                j = len(built)
                fn, a, kw = figs[j][1]
                try:
                    built[j] = _laid_out(fn(*a, **kw))
                except Exception:
                    del self._sections[name]
                return True
        return False

    def _take(self, name: str, key: tuple):
        """``(figures, notes, built)`` of section ``name`` if built from ``key``; removed from here."""
        sec = self._sections.get(name)
        if sec is None or len(sec[0]) != len(key) or any(a is not b for a, b in zip(sec[0], key)):
            return None
        del self._sections[name]
        return sec[1], sec[2], sec[3]


def render_report(*, plant: Any = None, identify: Any = None, tunes: Sequence[Any] = (),
                  experiments: Any = None, sources: Mapping[str, Any] | None = None,
                  title: str = "mmtool report", progress: Progress | None = None,
                  jobs: int = 1, ahead: PagesAhead | None = None) -> tuple[bytes, ReportResult]:
    """Build the PDF in memory; returns ``(bytes, ReportResult)`` (``path`` empty).

    ``jobs``: processes that build and lay out the pages (1: this one; the bytes do not depend
    on it; see the module docstring).  ``ahead``: pages built earlier from the same inputs
    (:class:`PagesAhead`), used instead of building them again (the bytes do not change)."""
    from matplotlib.backends.backend_pdf import PdfPages

    tunes_in = list(tunes)
    tunes = [as_dict(t) for t in tunes_in]
    sources = dict(sources or {})
    missing: list[str] = []
    if identify is None:
        missing.append("identification results (mmtool identify MANIFEST.toml --report-json RESULTS.json): "
                       "no identification section")
    if plant is None:
        if identify is not None and (as_dict(identify) or {}).get("plant"):
            plant = as_dict(identify)["plant"]
            sources.setdefault("plant", "the identification results' plant")
        else:
            missing.append("plant JSON (--plant): no plant on the title page")
    if not tunes:
        missing.append("tune results (mmtool tune --json): no tuning section")
    else:
        have = {t.get("arch") for t in tunes}
        for t in tunes:
            if not isinstance(t.get("curves"), Mapping):
                missing.append(f"curves of the {t.get('arch')} tune result (axis {t.get('axis', 'x')}): "
                               f"the tuning pages do not draw it; rerun mmtool tune")
            if not isinstance(t.get("margins"), Mapping):
                missing.append(f"robot interface and margins of the {t.get('arch')} tune result (axis "
                               f"{t.get('axis', 'x')}): not in the file (an older mmtool's), its Nyquist page and "
                               f"margins table rows say so; rerun mmtool tune")
            if isinstance(t.get("margins"), Mapping) and not isinstance(t.get("contact_states"), list):
                missing.append(f"contact-state certificate of the {t.get('arch')} tune result (axis "
                               f"{t.get('axis', 'x')}): not in the file (an older mmtool's), no contact-state "
                               f"page; rerun mmtool tune")
            if isinstance(t.get("margins"), Mapping) and not isinstance((t.get("curves") or {}).get("loops"), Mapping):
                missing.append(f"loop responses (curves.loops) of the {t.get('arch')} tune result (axis "
                               f"{t.get('axis', 'x')}): its Nyquist page shows the margins only; rerun mmtool tune")
        for a in PAPER_NAMES:
            if a not in have:
                missing.append(f"tune result of architecture {a!r}")
    if experiments is None:
        missing.append("experiment results (mmtool experiment all ... --json): no experiments section, "
                       "no comparison table")
    figures: list[tuple[str, Any]] = []
    ready: dict[int, Any] = {}  # index in figures -> a page PagesAhead built

    def section(name, key, make):
        got = ahead._take(name, key) if ahead is not None else None
        figs, notes, built = got if got is not None else (*make(), {})
        ready.update({len(figures) + j: f for j, f in built.items()})
        figures.extend(figs)
        missing.extend(notes)

    add = _adder(figures)
    if identify is not None:
        section("identification", (identify,), lambda: _identification_figures(identify))
    if tunes:
        section("tuning", tuple(tunes_in), lambda: (_tuning_figures(tunes), []))
    if experiments is not None:
        exd = as_dict(experiments)
        res = exd.get("results", {})
        if "bandwidth" in res:
            add("experiments: bandwidth", bandwidth_experiment_figure, exd)
        if any(k in res for k in ("collision_inside", "collision_outside", "trajectory")):
            add("experiments: runs", experiment_runs_figure, exd)
            xtr, xnotes = experiment_traces(exd)
            missing.extend(xnotes)
            if xtr:
                add("experiments: time series", experiment_traces_figure, xtr,
                    title="Experiments: first run of each architecture (measured signals stored by the experiment)")
        for task in ("peg-in-hole", "gear", "board"):
            if task in res:
                add(f"experiments: {task}", assembly_figure, exd, task)
        if any(k in res for k in ("free-air-hold", "free-air-step")):
            add("experiments: free air", free_air_figure, exd)
        if exd.get("table"):
            add("comparison table", comparison_table_figure, exd["table"])
            for pg in range(1, comparison_table_pages(exd["table"])):
                add(f"comparison table ({pg + 1})", comparison_table_figure, exd["table"], page=pg)
        elif not res:
            missing.append("the experiments file has no results")
    title_fig = text_page(title, _title_lines(plant, identify, tunes, experiments, sources, missing),
                          subtitle="System identification and fixed-structure H-infinity tuning of a "
                                   "macro-micro manipulator")
    buf = _io.BytesIO()
    titles = ["title page"]
    total = len(figures) + 1
    # deterministic output: no creation date, fixed producer
    meta = {"Title": title, "Author": "mmtool", "Creator": "mmtool report", "Producer": "mmtool (matplotlib)",
            "CreationDate": None}
    with PdfPages(buf, metadata=meta) as pdf, _pages(figures, jobs, ready) as pages:
        pdf.savefig(_laid_out(title_fig))
        report(progress, "report pages", 1, total)
        for i, ((name, _), fig) in enumerate(zip(figures, pages)):
            pdf.savefig(fig)
            titles.append(name)
            del fig
            report(progress, "report pages", i + 2, total)
    data = buf.getvalue()
    return data, ReportResult(path="", pages=len(titles), titles=tuple(titles), missing=tuple(missing),
                              n_bytes=len(data))


def build_report(path: str | os.PathLike, *, plant: Any = None, identify: Any = None,
                 tunes: Sequence[Any] = (), experiments: Any = None,
                 sources: Mapping[str, Any] | None = None, title: str = "mmtool report",
                 progress: Progress | None = None, jobs: int = 1,
                 ahead: PagesAhead | None = None) -> ReportResult:
    """Write the report PDF to ``path`` atomically.

    Parameters
    ----------
    path : path-like
        Output PDF.
    plant : Plant or plant JSON dict, optional
        The plant the tune results refer to (default: the identification results' plant).
    identify : ManifestResult or its JSON, optional
        Identification results (``mmtool identify MANIFEST --report-json``).
    tunes : sequence of TuneResult or tune JSON
        One per architecture (and axis).
    experiments : mapping, optional
        The ``mmtool experiment --json`` document (``results`` by experiment and arch, ``table``).
    sources : mapping, optional
        Names of the input files, for the title page.
    title : str
        Title of the report.
    progress : callable, optional
        ``progress("report pages", done, total)``.
    jobs : int
        Processes that build and lay out the pages (1: this one, 0: one per CPU; the PDF's bytes
        do not depend on it).
    ahead : PagesAhead, optional
        Pages already built from these inputs (the same objects), used as they are (the PDF's
        bytes do not depend on it).

    Returns
    -------
    ReportResult
    """
    from ..io import atomic_write_bytes

    if jobs == 0:
        jobs = os.cpu_count() or 1
    data, res = render_report(plant=plant, identify=identify, tunes=tunes, experiments=experiments,
                              sources=sources, title=title, progress=progress, jobs=jobs, ahead=ahead)
    atomic_write_bytes(path, data)
    return ReportResult(path=str(path), pages=res.pages, titles=res.titles, missing=res.missing,
                        n_bytes=res.n_bytes)
