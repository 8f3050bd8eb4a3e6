"""Collision with an object (:func:`collision_experiment`): start ``gap`` away from the
surface, ``F_des = 20 N`` commanded at ``t = 0`` (force mode while out of contact, as in the
paper); contact, force and passive-side metrics (:func:`collision_metrics`, docs/experiments.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ...architectures.registry import check_gains, get as get_arch
from ...models import AxisPlant
from ...progress import Progress, report
from ..controllers import make_controller
from ..metrics import first_time, rmse, settling_time
from ..plant import AxisEmulator, EmulatorConfig, State
from .common import (DEFAULT_CONFIG, MetricSettings, Summary, check_positive, decimated_trace, noise_seeds,
                     run_checked)

__all__ = ["CollisionRun", "CollisionResult", "collision_metrics", "collision_experiment"]


@dataclass(frozen=True)
class CollisionRun:
    """Metrics of one collision run (times from the force command at ``t = 0``) [s, N, m/s].

    ``t_xp`` is the time from reaching ``F_des`` until ``xp`` stays at ``xp_des``
    (``None`` for rb, whose micro is held, or when it never settles within the run).
    """

    seed: int
    t_contact: float | None
    t_force: float | None
    t_force_settled: float | None
    force_rmse: float
    t_xp: float | None
    max_force: float
    impact_velocity: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "t_contact": self.t_contact, "t_force": self.t_force,
                "t_force_settled": self.t_force_settled, "force_rmse": self.force_rmse,
                "t_xp": self.t_xp, "max_force": self.max_force, "impact_velocity": self.impact_velocity}


_COLLISION_METRICS = ("t_contact", "t_force", "t_force_settled", "force_rmse", "t_xp", "max_force",
                      "impact_velocity")


@dataclass(frozen=True)
class CollisionResult:
    """Collision with a surface ``gap`` away; per-run metrics, their summaries, and the signals
    of the first run the report draws (``trace``: ``t``, ``F``, ``F_des``, ``xp``, every
    :data:`~mmtool.emulator.experiments.common.TRACE_EVERY`-th sample)."""

    arch: str
    gap: float
    F_des: float
    duration: float
    runs: tuple[CollisionRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]
    trace: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def inside_rom(self) -> bool:
        return bool(self.settings.get("inside_rom"))

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "collision", "arch": self.arch, "gap": self.gap, "F_des": self.F_des,
                "duration": self.duration, "inside_rom": self.inside_rom,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings),
                "trace": {k: list(v) for k, v in self.trace.items()}}


def collision_metrics(t, F, xp, *, F_des: float, rom_m: float, xp_des: float = 0.0,
                      metrics: MetricSettings = MetricSettings(), has_xp: bool = True) -> dict[str, float | None]:
    """Collision metrics of sampled signals (docs/experiments.md): ``t_contact``, ``t_force``,
    ``t_force_settled``, ``force_rmse`` (whole record), ``t_xp`` (after ``t_force``), ``max_force``."""
    t = np.asarray(t, dtype=float)
    F = np.asarray(F, dtype=float)
    tc = first_time(t, F, metrics.contact_force)
    tf = first_time(t, F, (1.0 - metrics.force_band) * F_des, start=tc if tc is not None else -math.inf) \
        if tc is not None else None
    ts = settling_time(t, F, F_des, metrics.force_band * F_des, start=tc) if tc is not None else None
    txp = None
    if has_xp and tf is not None:
        s = settling_time(t, xp, xp_des, metrics.xp_band * rom_m, start=tf)
        txp = None if s is None else s - tf
    return {"t_contact": tc, "t_force": tf, "t_force_settled": ts, "force_rmse": rmse(F_des - F),
            "t_xp": txp, "max_force": float(np.max(F))}


def collision_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, gap: float = 2e-3,
                         F_des: float = 20.0, runs: int = 10, seed: int = 0, duration: float | None = None,
                         config: EmulatorConfig | None = None, metrics: MetricSettings = MetricSettings(),
                         progress: Progress | None = None) -> CollisionResult:
    """Collision with an object: start at rest ``gap`` [m] from the surface, command ``F_des`` at ``t = 0``.

    The controller is in force mode from the start (as in the paper): out of contact
    ``F = 0``, so the force error ``F_des`` itself drives the approach (its velocity is
    what each architecture commands; reported as ``impact_velocity``, the true TCP
    velocity ``vM + vp`` at the contact instant).  ``xp_des = 0``.  The paper's cases:
    ``gap = 2 mm`` (inside the +-2.5 mm range of motion) and ``10 mm`` (outside), ten runs.

    Parameters
    ----------
    gap : float
        Distance to the surface [m], > 0.
    F_des : float
        Desired force [N].
    duration : float, optional
        Run length [s] (the force RMSE window is the whole run); default 5 s inside the
        range of motion, 10 s outside.
    metrics : MetricSettings
        Thresholds (see :class:`MetricSettings`).
    """
    g = check_gains(arch, gains)
    seeds = noise_seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    check_positive("gap", gap, "m")
    check_positive("F_des", F_des, "N")
    inside = gap < plant.rom_m
    if duration is None:
        duration = 5.0 if inside else 10.0
    check_positive("duration", duration, "s")
    emu = AxisEmulator(plant, cfg)
    init = State(xM=0.0, xa=0.0, xp=0.0)
    out = []
    ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)  # each run resets it
    for i, s in enumerate(seeds):
        report(progress, f"collision {arch} gap {gap * 1e3:g} mm", i, len(seeds))
        rec = run_checked(emu, ctrl, duration, what=f"collision (gap {gap * 1e3:g} mm, seed {s})", arch=arch, gains=g,
                          surface=gap, initial=init, seed=s)
        mt = collision_metrics(rec.t, rec.measured["F"], rec.measured["xp"], F_des=F_des,
                               rom_m=plant.rom_m, metrics=metrics, has_xp=get_arch(arch).uses_micro)
        contact = np.asarray(rec.true["contact"])
        v_imp = None
        if contact.any():
            k = int(np.argmax(contact))
            v_imp = float(rec.true["vM"][k] + rec.true["vp"][k])
        out.append(CollisionRun(seed=s, impact_velocity=v_imp, **mt))
        if i == 0:
            trace = decimated_trace(rec, F_des, has_xp=get_arch(arch).uses_micro)
    report(progress, f"collision {arch} gap {gap * 1e3:g} mm", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out]) for k in _COLLISION_METRICS}
    settings = {"inside_rom": inside, "rom_m": plant.rom_m, "metrics": metrics.to_dict(),
                "start": "at rest, xp = xa = 0, force mode with F_des from t = 0",
                "rmse_window": [0.0, duration], "config": emu.config.to_dict(), "gains": g}
    return CollisionResult(arch=arch, gap=float(gap), F_des=float(F_des), duration=float(duration),
                           runs=tuple(out), summary=summary, settings=settings, trace=trace)
