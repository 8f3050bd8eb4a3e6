"""One task of a study: one repetition of one experiment for one architecture at one point.

:func:`run_task` is a pure function of (plant, gains, parameters, seed): it returns the same
row on any worker of any cluster, whatever ran before it on that worker (a re-tuning is cached
per worker, and the tuner is deterministic per seed).  It runs with one BLAS and one numba
thread, so a worker is one core.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from ..emulator.assembly.emulator3 import AXES
from ..emulator.experiments.assembly import DEFAULT_SPIRAL, TASKS
from ..emulator.experiments.common import DEFAULT_CONFIG
from ..emulator.variation import snap_to_period, with_k_env_factor, with_noise_scale, with_payload
from ..errors import OptionError
from ..models import Plant
from .draws import DrawModel, draw_plant
from .spec import PARAMETERS, Task, draw_seed, run_seed

__all__ = ["METRICS", "Context", "run_task", "tune_gains", "metric_columns"]

#: The metrics of each task kind: ``(column, unit, better)``; ``better`` is ``"higher"`` or
#: ``"lower"``.  Assembly tasks also have ``success`` (inserted within the time limit),
#: ``time_s`` (the task time, missing when not inserted) and ``observed_s`` (the time the run
#: was observed: the task time, or the time limit it was censored at).
_ASSEMBLY = (("time_s", "s", "lower"), ("t_engage_s", "s", "lower"), ("max_force_z", "N", "lower"))
_COLLISION = (("t_contact", "s", "lower"), ("t_force", "s", "lower"), ("t_force_settled", "s", "lower"),
              ("force_rmse", "N", "lower"), ("t_xp", "s", "lower"), ("max_force", "N", "lower"),
              ("impact_velocity", "m/s", "lower"))
METRICS: Mapping[str, tuple[tuple[str, str, str], ...]] = {
    "bandwidth": (("cutoff_hz", "Hz", "higher"), ("frf_cutoff_hz", "Hz", "higher"), ("fit_percent", "%", "higher")),
    "collision_inside": _COLLISION,
    "collision_outside": _COLLISION,
    "trajectory": (("max_force_error", "N", "lower"), ("force_rmse", "N", "lower"), ("xp_rmse", "m", "lower"),
                   ("overshoot", "N", "lower")),
    **{t: _ASSEMBLY for t in TASKS},
    "free-air-hold": (("max_xp", "m", "lower"), ("end_stop_fraction", "-", "lower"), ("max_travel", "m", "lower")),
    "free-air-step": (("t_band", "s", "lower"), ("overshoot", "-", "lower"), ("max_xp", "m", "lower"),
                      ("end_stop_fraction", "-", "lower"), ("max_travel", "m", "lower")),
}


def metric_columns() -> list[str]:
    """Every metric column of the table, in a fixed order."""
    out = ["success", "observed_s", "parts_inserted"]
    for ms in METRICS.values():
        out += [m for m, _, _ in ms if m not in out]
    return out


@dataclass(frozen=True)
class Context:
    """What every task of a study shares (sent to each worker once).

    ``gains[arch][axis]``: the fixed gains (empty with ``retune``); ``points[p]``: the swept
    values and ``draw`` of point ``p``; ``fixed``: the study's ``[fixed]`` values.
    """

    digest: str
    plant: Plant
    gains: Mapping[str, Mapping[str, Mapping[str, float]]]
    points: tuple[Mapping[str, Any], ...]
    fixed: Mapping[str, float]
    seed: int
    axis: str
    quick: bool
    timeout: float | None
    draw_model: DrawModel | None
    retune: bool
    version: str


_TUNED: dict[tuple, dict[str, dict[str, float]]] = {}


def tune_gains(plant: Plant, arch: str, axes: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """``mmtool tune --axis all``'s gains for ``axes``: H-infinity (the weight loop), lf by the
    paper's manual recipe, one process (deterministic: the tuner's seed 0)."""
    from ..tuning.tune import tune

    method = "manual" if arch == "lf" else "hinf"
    return {a: dict(tune(plant, arch=arch, axis=a, method=method, jobs=1).gains) for a in axes}


def _limits():
    """One BLAS and one numba thread for the task (a worker is one core)."""
    from threadpoolctl import threadpool_limits

    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        pass
    return threadpool_limits(1)


def _values(ctx: Context, task: Task) -> dict[str, Any]:
    return {**ctx.fixed, **ctx.points[task.point]}


def run_task(ctx: Context, task: Task) -> dict[str, Any]:
    """Run ``task`` and return its row (:data:`METRICS`; missing values are NaN).

    Raises
    ------
    MMToolError
        What the experiment raises (e.g. a diverging closed loop, a spiral pitch above the
        capture diameter); the study records it with the task's parameters.
    """
    from .. import __version__

    if __version__ != ctx.version:
        raise OptionError(f"this worker runs mmtool {__version__}, the study mmtool {ctx.version}; "
                          f"install the same version on every worker")
    with _limits():
        return _run(ctx, task)


def _run(ctx: Context, task: Task) -> dict[str, Any]:
    v = _values(ctx, task)
    draw = int(v.get("draw", 0))
    seed = run_seed(ctx.seed, task.point, task.rep)
    row: dict[str, Any] = {"task": task.task, "point": task.point, "rep": task.rep, "seed": seed,
                           "arch": task.arch, "experiment": task.kind, "draw": draw}
    row.update({k: float(x) for k, x in v.items() if k in PARAMETERS})
    plant = ctx.plant
    if draw > 0:
        if ctx.draw_model is None:
            raise OptionError("a Monte Carlo draw without a draw model (internal)")
        plant, drawn = draw_plant(plant, ctx.draw_model, draw_seed(ctx.seed, draw))
        row.update(drawn)
    plant = with_k_env_factor(with_payload(plant, v.get("payload", 0.0)), v.get("k_env_factor", 1.0))
    cfg = with_noise_scale(DEFAULT_CONFIG, v.get("noise_scale", 1.0))
    if "robot_period" in v or "robot_delay" in v:
        per = dl = None
        if "robot_period" in v:
            per, _ = snap_to_period("robot_period", v["robot_period"], cfg.dt, minimum=1)
            row["robot_period_snapped"] = per
        if "robot_delay" in v:
            dl, _ = snap_to_period("robot_delay", v["robot_delay"], cfg.dt, minimum=0)
            row["robot_delay_snapped"] = dl
        plant = plant.with_robot(... if per is None else per, dl)
    axes = AXES if task.kind in TASKS else (ctx.axis,)
    for a in axes:
        if a not in plant.axes:
            raise OptionError(f"{task.kind}: the plant has no axis {a!r} (have: {', '.join(plant.axes)})")
    if ctx.retune:
        key = (ctx.digest, draw, v.get("payload", 0.0), v.get("k_env_factor", 1.0), v.get("robot_period"),
               v.get("robot_delay"), task.arch, axes)
        if key not in _TUNED:
            _TUNED[key] = tune_gains(plant, task.arch, axes)
        gains = _TUNED[key]
    else:
        gains = ctx.gains[task.arch]
        missing = [a for a in axes if a not in gains]
        if missing:
            raise OptionError(f"{task.kind}: no {task.arch} gains for axis {', '.join(missing)}; tune it "
                              f"(mmtool tune --arch {task.arch} --axis all)")
    row.update(_experiment(ctx, task, plant, gains, cfg, seed, v))
    return row


def _experiment(ctx: Context, task: Task, plant: Plant, gains, cfg, seed: int, v: Mapping[str, Any]) -> dict[str, Any]:
    from ..emulator.experiments.assembly import assembly_experiment
    from ..emulator.experiments.bandwidth import bandwidth_experiment
    from ..emulator.experiments.collision import collision_experiment
    from ..emulator.experiments.trajectory import trajectory_experiment

    k, arch, q = task.kind, task.arch, ctx.quick
    if k in TASKS:
        timeout = ctx.timeout if ctx.timeout is not None else (20.0 if q else 60.0)
        spiral = replace(DEFAULT_SPIRAL, speed=v.get("spiral_speed", DEFAULT_SPIRAL.speed),
                         pitch=v.get("spiral_pitch", DEFAULT_SPIRAL.pitch))
        kw: dict[str, Any] = {"spiral": spiral}
        if "friction" in v:
            kw["mu"] = v["friction"]
        if "pose_radius" in v:
            kw["offset_max"] = v["pose_radius"]
        res = assembly_experiment(k, {a: plant.axis(a) for a in AXES}, arch, {a: gains[a] for a in AXES},
                                  runs=1, seed=seed, timeout=timeout, config=cfg, **kw)
        r = res.runs[0]
        return {"success": bool(r.inserted), "time_s": r.t_task,
                "observed_s": float(sum(timeout if t is None else t for t in r.t_insert)),
                "parts_inserted": sum(t is not None for t in r.t_insert),
                "t_engage_s": r.t_engage[0], "max_force_z": r.max_force[2]}
    p, g = plant.axis(ctx.axis), gains[ctx.axis]
    if k == "bandwidth":
        b = bandwidth_experiment(p, arch, g, runs=1, seed=seed, config=cfg, duration=20.0 if q else 60.0).runs[0]
        return {"cutoff_hz": b.cutoff_hz, "frf_cutoff_hz": b.frf_cutoff_hz, "fit_percent": b.fit_percent}
    if k in ("collision_inside", "collision_outside"):
        inside = k == "collision_inside"
        dur = (2.0 if inside else 4.0) if q else None
        r = collision_experiment(p, arch, g, gap=2e-3 if inside else 10e-3, duration=dur, runs=1, seed=seed,
                                 config=cfg).runs[0]
        return {m: getattr(r, m) for m, _, _ in METRICS[k]}
    if k in ("free-air-hold", "free-air-step"):  # on the study's axis (mmtool experiment: every axis)
        from ..emulator.experiments.free_air import free_air_run

        r = free_air_run(p, arch, g, step=1e-3 if k == "free-air-step" else 0.0, duration=5.0 if q else 10.0,
                         seed=seed, config=cfg)
        return {m: getattr(r, m) for m, _, _ in METRICS[k]}
    if k != "trajectory":
        raise OptionError(f"study task kind {k!r} unknown (internal)")
    r = trajectory_experiment(p, arch, g, runs=1, seed=seed, cycles=1 if q else 2, config=cfg).runs[0]
    return {m: getattr(r, m) for m, _, _ in METRICS[k]}


def nan_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` with ``None`` metrics as NaN (the table's missing value)."""
    return {k: (np.nan if x is None else x) for k, x in row.items()}
