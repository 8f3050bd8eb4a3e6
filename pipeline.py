"""``mmtool run``: identify -> tune (three architectures) -> experiments -> report, in one call.

The orchestrator sits between the CLI and :mod:`mmtool.reports`: it runs the stages
(:mod:`mmtool.sysid`, :mod:`mmtool.tuning`, :mod:`mmtool.emulator`) and hands their results
to the report, which only draws.

:func:`run_pipeline` writes into one folder, each file atomically and as soon as its stage
is done (an interruption leaves the files of the finished stages intact):

==================  =====================================================================
file                content (same format as the single commands write)
==================  =====================================================================
plant.json          identified plant (``mmtool identify MANIFEST --json``)
identify.json       per-dataset results, groups, checks (``mmtool identify MANIFEST --report-json``)
tune_<arch>.json    one per architecture (``mmtool tune --json``; several axes: the
                    ``--axis all`` form ``{"arch", "method", "axes": {axis: result}}``)
experiments.json    every experiment result and the comparison table (``mmtool experiment all --json``)
comparison.csv      the comparison table as CSV
report.pdf          the report (``mmtool report``)
==================  =====================================================================

Choices (stated in :attr:`RunResult.notes` too):

- lf is tuned by the paper's manual recipe by default (``lf_method="manual"``): the paper
  compares against its manually tuned lf (8.13 Hz) because it could not use the H-infinity
  functions for it; ``lf_method="hinf"`` tunes it like the others.
- the assembly tasks (peg-in-hole, gear, board) run on the x, y and z axes, so those are tuned
  too when one of them is among the experiments.
- failed ``[[expect]]`` checks of the manifest do not stop the run; they are reported.

``quick=True`` is for smoke tests: one start per H-infinity solve and a coarse weight-loop
bisection (``rel_tol`` 0.25), one run per experiment with the emulator's shortened
settings, no assembly tasks (so only one axis is tuned, and the free-air experiments run on it
alone).  Its numbers are not the paper's settings.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from .architectures.paper import PAPER_NAMES
from .errors import OptionError, PlantError
from .progress import Progress, report

__all__ = ["RunResult", "run_pipeline", "OUTPUT_FILES"]

OUTPUT_FILES = ("plant.json", "identify.json", "tune_unified.json", "tune_lf.json", "tune_rb.json",
                "experiments.json", "comparison.csv", "report.pdf")


@dataclass(frozen=True)
class RunResult:
    """What :func:`run_pipeline` did.

    Attributes
    ----------
    out_dir : str
        The output folder.
    files : dict
        Written file name -> path, in the order written.
    seconds : dict
        Wall time per stage [s] (``identify``, ``tune``, ``experiments``, ``report``).
    bandwidth_hz : dict
        Tuned ``F_des -> F`` bandwidth per architecture on ``axis`` [Hz] (linear model).
    experiment_cutoff_hz : dict
        Emulated bandwidth experiment's cutoff per architecture [Hz] (empty without it).
    checks_failed : int
        Failed ``[[expect]]`` checks of the manifest.
    pages : int
        Pages of the report.
    notes : tuple of str
        Choices and caveats.
    warnings : tuple of str
        The identified plant's implausible values (:func:`mmtool.limits.check_plant`), then the
        tunes' warnings (contact states in which a design is unstable, disk margins below
        0.4: docs/tuning.md section 10), which the CLI prints on stderr.
    """

    out_dir: str
    files: dict[str, str]
    seconds: dict[str, float]
    bandwidth_hz: dict[str, float]
    experiment_cutoff_hz: dict[str, float | None] = field(default_factory=dict)
    checks_failed: int = 0
    pages: int = 0
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": self.out_dir, "files": dict(self.files), "seconds": dict(self.seconds),
                "bandwidth_hz": dict(self.bandwidth_hz), "experiment_cutoff_hz": dict(self.experiment_cutoff_hz),
                "checks_failed": self.checks_failed, "pages": self.pages, "notes": list(self.notes),
                "warnings": list(self.warnings)}


def _tune_task(plant, arch: str, axis: str, method: str, opts: dict[str, Any]) -> dict[str, Any]:
    """One tune in a worker process of :func:`run_pipeline` (``jobs > 1``): its result's dict."""
    from .tuning.tune import tune

    return tune(plant, arch=arch, axis=axis, method=method, **_tune_options(method, opts)).to_dict()


def _tune_options(method: str, opts: dict[str, Any]) -> dict[str, Any]:
    """The tune options of one architecture: the manual recipe takes only the contact states (its
    design is the paper's, certified and warned about, never refused: docs/tuning.md section 10)."""
    return {"contact_states": opts.get("contact_states")} if method == "manual" else opts


def _experiment_pieces(kinds: Sequence[str], runs: int | None) -> list[tuple[tuple[str, ...], int | None, int]]:
    """How one architecture's experiments are split over the worker processes (``jobs > 1``):
    ``(kinds, runs, seed offset)`` per task.  The chirp (about 90 % of the time, its SRIVC fits)
    runs one task per run, the other experiments in one task; only when ``bandwidth`` comes first,
    so that the merged results keep the order of one :func:`run_experiments` call."""
    from .emulator.experiments.runner import PAPER_RUNS

    kinds = tuple(kinds)
    if not kinds or kinds[0] != "bandwidth":
        return [(kinds, runs, 0)] if kinds else []
    n_bw = runs if runs is not None else PAPER_RUNS["bandwidth"]
    pieces: list[tuple[tuple[str, ...], int | None, int]] = [(("bandwidth",), 1, i) for i in range(n_bw)]
    if kinds[1:]:
        pieces.append((kinds[1:], runs, 0))
    return pieces


def _merge_pieces(parts: list[dict[str, dict[str, Any]]], pieces) -> dict[str, dict[str, Any]]:
    """One architecture's results from its :func:`_experiment_pieces` tasks' results (in order)."""
    from .emulator.experiments.bandwidth import merge_bandwidth_results

    out: dict[str, dict[str, Any]] = {}
    bw = [part for part, (k, _, _) in zip(parts, pieces) if k == ("bandwidth",)]
    if bw:
        arch = next(iter(bw[0]["bandwidth"]))
        out["bandwidth"] = {arch: merge_bandwidth_results([b["bandwidth"][arch] for b in bw])}
    for part, (k, _, _) in zip(parts, pieces):
        if k != ("bandwidth",):
            for key, per_arch in part.items():
                out.setdefault(key, {}).update(per_arch)
    return out


def _wait(future, ahead):
    """``future.result()``; until it is done, this process builds report pages ``ahead`` (one at a
    time, so a finished worker waits for at most one page before its next task is submitted)."""
    while ahead is not None and not future.done() and ahead.build_one():
        pass
    return future.result()


def _experiments_task(plants, arch: str, gains: dict[str, Any], kinds, axis: str, runs: int | None, seed: int,
                      quick: bool) -> dict[str, dict[str, Any]]:
    """Experiments of one architecture (one piece of :func:`_experiment_pieces`) in a worker
    process of :func:`run_pipeline` (``jobs > 1``); the same results as its part of one
    :func:`run_experiments` call over all architectures."""
    from .emulator.experiments.common import DEFAULT_CONFIG
    from .emulator.experiments.runner import run_experiments

    return run_experiments(plants, {arch: gains}, kinds=kinds, axis=axis, runs=runs, seed=seed, quick=quick,
                           config=DEFAULT_CONFIG)["results"]


def run_pipeline(manifest: str | os.PathLike, out_dir: str | os.PathLike, *, quick: bool = False,
                 jobs: int = 1, axis: str = "x", seed: int = 0, lf_method: str = "manual",
                 experiments: Sequence[str] | None = None, runs: int | None = None,
                 starts: int | None = None, robot_period: float | None = None, robot_delay: float | None = None,
                 contact_states: str | None = None, min_disk_margin: float | None = None,
                 progress: Progress | None = None) -> RunResult:
    """Identify every dataset of ``manifest``, tune the three architectures, run the experiments
    on the emulator and write the report, all into ``out_dir``.

    Parameters
    ----------
    manifest : path-like
        The manifest TOML (e.g. ``data/default/manifest.toml``).
    out_dir : path-like
        Output folder (created if missing; its parent must exist).
    quick : bool
        Reduced settings for tests (see the module docstring).
    jobs : int
        Worker processes (0: one per CPU): the identification's; with ``jobs > 1`` the tunes
        (architecture x axis) run in parallel too, and each architecture's experiments start
        as soon as its tunes are done, while the others are still tuned (results identical to
        ``jobs = 1``; ``seconds["experiments"]`` is then the time after the last tune).  The
        report is written by this process (``build_report(jobs=...)`` pays only with a core to
        spare: docs/contract.md, ``mmtool report``); with ``jobs > 1`` it builds the
        identification and tuning pages while it waits for the workers
        (:class:`~mmtool.reports.pdf.PagesAhead`; the same PDF bytes).
    axis : str
        Axis of the tuning and of the bandwidth, collision and trajectory experiments.
    seed : int
        Seed of the tuner's random starts and of the experiments' sensor noise.
    lf_method : {"manual", "hinf"}
        How lf is tuned (default: the paper's manual recipe).
    experiments : sequence of str, optional
        Experiments to run (:data:`mmtool.emulator.experiments.runner.EXPERIMENTS`); default all
        (quick: all but the assembly tasks); ``()`` skips the experiments.
    runs : int, optional
        Repetitions of every experiment (default: the paper's; quick: 1).
    starts : int, optional
        Multistart size of the H-infinity solves (default 8; quick: 1).
    robot_period, robot_delay : float, optional
        Override the identified plant's robot interface on every axis [s] (plant.json then
        carries the override); default: the plant's (docs/models.md section 9).
    progress : callable, optional
        ``progress(stage, done, total)`` of every stage.

    Raises
    ------
    OptionError
        Bad options.
    DataError
        Another process is writing into ``out_dir`` (:func:`mmtool.io.folder_lock`: the message
        names its host and PID).
    PlantError, DataError, ...
        From the stages (the manifest, a recording, the tuner...).
    """
    from .emulator.experiments.assembly import TASKS
    from .emulator.experiments.runner import EXPERIMENTS
    from .io import folder_lock

    if lf_method not in ("manual", "hinf"):
        raise OptionError(f"--lf-method: must be manual or hinf, got {lf_method!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"--seed {seed!r}: must be an integer >= 0")
    if runs is not None and runs < 1:
        raise OptionError(f"--runs {runs}: need at least 1 repetition")
    if starts is not None and starts < 1:
        raise OptionError(f"--starts {starts}: need at least 1 start")
    if experiments is None:
        kinds = tuple(k for k in EXPERIMENTS if not (quick and k in TASKS))
    else:
        kinds = tuple(experiments)
        for k in kinds:
            if k not in EXPERIMENTS:
                raise OptionError(f"experiment {k!r} unknown; use {', '.join(EXPERIMENTS)}")
    out = Path(out_dir)
    if not out.parent.exists():
        raise OptionError(f"--out {out}: the parent folder {out.parent} does not exist; create it first")
    if out.exists() and not out.is_dir():
        raise OptionError(f"--out {out}: exists and is not a folder; choose a folder (it gets {', '.join(OUTPUT_FILES)})")
    out.mkdir(exist_ok=True)
    with folder_lock(out, "mmtool run"):  # a second run into the folder meanwhile is refused
        return _run_stages(manifest, out, kinds, quick=quick, jobs=jobs, axis=axis, seed=seed, lf_method=lf_method,
                           experiments=experiments, runs=runs, starts=starts, robot_period=robot_period,
                           robot_delay=robot_delay, contact_states=contact_states,
                           min_disk_margin=min_disk_margin, progress=progress)


def _run_stages(manifest, out: Path, kinds: tuple[str, ...], *, quick: bool, jobs: int, axis: str, seed: int,
                lf_method: str, experiments, runs: int | None, starts: int | None, robot_period: float | None,
                robot_delay: float | None, contact_states: str | None, min_disk_margin: float | None,
                progress: Progress | None) -> RunResult:
    """The stages of :func:`run_pipeline` (its options checked) in the locked folder ``out``."""
    from .contract import (read_experiments, read_gains, read_identify_results, read_tune, save_plant,
                           write_experiments, write_identify_results, write_tune)
    from .emulator.experiments.common import DEFAULT_CONFIG
    from .emulator.experiments.assembly import TASKS
    from .emulator.experiments.comparison import comparison_table
    from .emulator.experiments.runner import EXPERIMENTS, run_experiments
    from .io import atomic_write_text
    from .limits import check_plant
    from .reports.pdf import PagesAhead, build_report
    from .sysid.manifest import identify_manifest
    from .tuning.tune import tune

    files: dict[str, str] = {}
    seconds: dict[str, float] = {}
    notes: list[str] = []

    def wrote(name: str) -> Path:
        p = out / name
        files[name] = str(p)
        return p

    # ---- identify
    t0 = time.perf_counter()
    ident = identify_manifest(Path(manifest).resolve(), jobs=jobs, progress=progress)
    if ident.plant is None:
        raise PlantError(f"{manifest}: no axis has macro, micro_active, flexure and env datasets, so there is "
                         f"no plant to tune ({'; '.join(ident.notes)}); add the missing datasets")
    plant = ident.plant
    try:  # the identified plant meets the same plausible ranges as a plant file (mmtool.limits)
        plant_warnings = check_plant(plant, f"{manifest}: identified plant")
    except PlantError as e:
        raise PlantError(str(e).replace("; fix the plant file", "; check the recordings and the manifest's "
                                        "datasets of that axis")) from None
    if axis not in plant.axes:
        raise OptionError(f"--axis {axis!r}: the identified plant has no such axis (have: {', '.join(plant.axes)})")
    if robot_period is not None or robot_delay is not None:
        plant = plant.with_robot(... if robot_period is None else robot_period, robot_delay)
        notes.append("robot interface overridden by --robot-period/--robot-delay on every axis (plant.json "
                     "carries it)")
    for a in plant.axes:
        ax_p = plant.axis(a)
        if ax_p.robot is None:
            notes.append(f"axis {a}: the plant declares no robot interface: every controller sample, no latency")
        else:
            notes.append(f"axis {a}: {ax_p.robot.describe()}")
    save_plant(wrote("plant.json"), plant)
    write_identify_results(wrote("identify.json"), ident)
    ident_d = read_identify_results(files["identify.json"])  # the report sees what `mmtool report` would
    seconds["identify"] = time.perf_counter() - t0
    if ident.failed_checks:
        notes.append(f"{len(ident.failed_checks)} of {len(ident.checks)} [[expect]] checks of the manifest "
                     f"failed (see identify.json)")

    # ---- tune
    t0 = time.perf_counter()
    tune_axes = [axis]
    if any(k in TASKS for k in kinds):
        for a in ("x", "y", "z"):
            if a not in plant.axes:
                raise OptionError(f"{manifest}: the assembly tasks ({', '.join(k for k in kinds if k in TASKS)}) "
                                  f"run on axes x, y and z; the plant lacks {a}; drop them from the experiments")
            if a not in tune_axes:
                tune_axes.append(a)
    n_starts = starts if starts is not None else (1 if quick else 8)
    opts = dict(starts=n_starts, warm_starts=1 if quick else 3, rel_tol=0.25 if quick else 0.01, seed=seed,
                contact_states=contact_states, min_disk_margin=min_disk_margin)
    tunes: dict[str, dict[str, Any]] = {}
    tune_docs = []
    plants = {a: plant.axis(a) for a in plant.axes}
    n_runs = runs if runs is not None else (1 if quick else None)
    workers = (os.cpu_count() or 1) if jobs == 0 else jobs
    pool = None
    ahead = None  # jobs > 1: report pages built here while this process waits for the workers
    exp_jobs: dict[str, Any] = {}
    pieces = _experiment_pieces(kinds, n_runs)
    try:
        if workers > 1:  # tunes, then each architecture's experiments as soon as its tunes are done
            from .processes import process_pool

            pool = process_pool(workers)
            tune_jobs = {(arch, a): pool.submit(_tune_task, plant, arch, a, lf_method if arch == "lf" else "hinf",
                                                opts) for arch in PAPER_NAMES for a in tune_axes}
            ahead = PagesAhead()
            ahead.add_identification(ident_d)
        for arch in PAPER_NAMES:
            method = lf_method if arch == "lf" else "hinf"
            per = {}
            for a in tune_axes:
                report(progress, f"tune {arch} axis {a}", 0, None)
                if pool is not None:
                    per[a] = _wait(tune_jobs[(arch, a)], ahead)
                else:
                    r = tune(plant, arch=arch, axis=a, method=method, progress=progress,
                             **_tune_options(method, opts))
                    per[a] = r.to_dict()
                report(progress, f"tune {arch} axis {a}", 1, 1)
            tunes[arch] = per
            write_tune(wrote(f"tune_{arch}.json"), per, arch=arch, method=method)
            tune_docs.extend(read_tune(files[f"tune_{arch}.json"]).results.values())
            if pool is not None and kinds:
                g = read_gains(files[f"tune_{arch}.json"]).for_axes(list(plants))
                exp_jobs[arch] = [pool.submit(_experiments_task, plants, arch, g, k, axis, r, seed + off, quick)
                                  for k, r, off in pieces]
        seconds["tune"] = time.perf_counter() - t0
        if ahead is not None:
            ahead.add_tuning(tune_docs)

        # ---- experiments (jobs > 1: started above, each as soon as its architecture is tuned)
        if kinds:
            t0 = time.perf_counter()
            if pool is not None:
                merged: dict[str, dict[str, Any]] = {}
                for arch in PAPER_NAMES:
                    report(progress, f"experiments {arch}", 0, 1)
                    parts = _merge_pieces([_wait(f, ahead) for f in exp_jobs[arch]], pieces)
                    for key, per_arch in parts.items():
                        merged.setdefault(key, {}).update(per_arch)
                    report(progress, f"experiments {arch}", 1, 1)
                res = {"results": merged, "table": comparison_table(merged)}
            else:
                gains = {arch: read_gains(files[f"tune_{arch}.json"]).for_axes(list(plants)) for arch in PAPER_NAMES}
                res = run_experiments(plants, gains, kinds=kinds, axis=axis, runs=n_runs, seed=seed, quick=quick,
                                      config=DEFAULT_CONFIG, progress=progress)
    except BaseException:  # an error or Ctrl-C: end the workers now, not after their running tasks
        if pool is not None:
            from .processes import stop_pool

            stop_pool(pool)
        raise
    if pool is not None:
        pool.shutdown(wait=True)  # every task is done
    if lf_method == "manual":
        notes.append("lf tuned by the paper's manual recipe (the paper's comparison); --lf-method hinf for H-infinity")
    if quick:
        notes.append(f"quick: {n_starts} start(s) per H-infinity solve, weight-loop tolerance 25 %"
                     + (", one run per experiment, shortened experiments" if kinds else "")
                     + (", no assembly tasks" if experiments is None else "") + ": not the paper's settings")
    exp_doc = None
    cutoffs: dict[str, float | None] = {}
    if kinds:
        table = res["table"]
        write_experiments(wrote("experiments.json"),
                          experiment="all" if set(kinds) == set(EXPERIMENTS) else ",".join(kinds),
                          plant=files["plant.json"], axis=axis, seed=seed, runs=n_runs, quick=quick,
                          config=DEFAULT_CONFIG, gains_files=[files[f"tune_{a}.json"] for a in PAPER_NAMES],
                          results=res["results"], table=table)
        exp_doc = read_experiments(files["experiments.json"])
        atomic_write_text(wrote("comparison.csv"), table.to_csv())
        bw = res["results"].get("bandwidth", {})
        cutoffs = {a: r.cutoff_hz.mean for a, r in bw.items()}
        for arch, fa in res["results"].get("free-air-hold", {}).items():
            hit = [a for a, r in fa.axes.items() if r.summary["end_stop_runs"].mean]
            if hit:
                notes.append(f"free-air hold: {arch}'s micro ran into an end stop on axis {', '.join(hit)} (the design "
                             f"is not stable without contact; docs/experiments.md, \"Free air\")")
        seconds["experiments"] = time.perf_counter() - t0
    else:
        notes.append("experiments skipped: no experiments section and no comparison table in the report")

    # ---- report
    t0 = time.perf_counter()
    sources = {"manifest": str(manifest), "plant": files["plant.json"], "identify": files["identify.json"],
               "tunes": [files[f"tune_{a}.json"] for a in PAPER_NAMES]}
    if exp_doc is not None:
        sources["experiments"] = files["experiments.json"]
    setup = ident.manifest.setup.get("name") or Path(manifest).parent.name
    rep = build_report(wrote("report.pdf"), plant=plant, identify=ident_d, tunes=tune_docs, experiments=exp_doc,
                       sources=sources, title=f"mmtool report: {setup}" + (" (quick)" if quick else ""),
                       progress=progress, ahead=ahead)  # one process: page workers would pay only with a free core
    seconds["report"] = time.perf_counter() - t0
    return RunResult(out_dir=str(out), files=files, seconds=seconds,
                     bandwidth_hz={a: float(tunes[a][axis]["bandwidth_hz"] or float("nan")) for a in PAPER_NAMES},
                     experiment_cutoff_hz=cutoffs, checks_failed=len(ident.failed_checks), pages=rep.pages,
                     notes=tuple(notes),
                     warnings=tuple(plant_warnings) + tuple(w for per in tunes.values() for d in per.values()
                                                            for w in d.get("warnings", ())))
