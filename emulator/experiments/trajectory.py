"""Force trajectory (:func:`trajectory_experiment`): ``F_des`` 10 N <-> 20 N with quintic
transitions (:func:`force_trajectory`), in contact; force and passive-side errors
(:func:`trajectory_metrics`, docs/experiments.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ...architectures.registry import check_gains, get as get_arch
from ...errors import OptionError
from ...models import AxisPlant
from ...progress import Progress, report
from ..controllers import make_controller
from ..metrics import quintic, rmse
from ..plant import AxisEmulator, EmulatorConfig
from .common import DEFAULT_CONFIG, Summary, check_positive, decimated_trace, in_contact_state, noise_seeds, run_checked

__all__ = ["TrajectoryRun", "TrajectoryResult", "force_trajectory", "trajectory_metrics", "trajectory_experiment"]


@dataclass(frozen=True)
class TrajectoryRun:
    """Metrics of one force-trajectory run [N, N, m] (``xp_rmse`` is ``None`` for rb)."""

    seed: int
    max_force_error: float
    force_rmse: float
    xp_rmse: float | None
    overshoot: float

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "max_force_error": self.max_force_error, "force_rmse": self.force_rmse,
                "xp_rmse": self.xp_rmse, "overshoot": self.overshoot}


@dataclass(frozen=True)
class TrajectoryResult:
    """Force-trajectory metrics per run, summaries, and the signals of the first run the report
    draws (``trace``: ``t``, ``F``, ``F_des``, ``xp``, every
    :data:`~mmtool.emulator.experiments.common.TRACE_EVERY`-th sample)."""

    arch: str
    runs: tuple[TrajectoryRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]
    trace: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "trajectory", "arch": self.arch,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings),
                "trace": {k: list(v) for k, v in self.trace.items()}}


def force_trajectory(t, *, low: float = 10.0, high: float = 20.0, hold: float = 1.5,
                     transition: float = 0.25, start: float = 1.0) -> np.ndarray:
    """``F_des(t)``: ``low`` until ``start``, then quintic transitions low -> high -> low ...
    of ``transition`` [s], each followed by ``hold`` [s] at the new level."""
    t = np.asarray(t, dtype=float)
    F = np.full(t.shape, float(low))
    period = 2.0 * (transition + hold)
    tt = t - start
    ph = np.mod(np.maximum(tt, 0.0), period)
    up = quintic(ph, 0.0, transition, low, high)
    down = quintic(ph, transition + hold, transition, high, low)
    F = np.where(ph < transition + hold, up, down)
    return np.where(tt < 0.0, float(low), F)


def trajectory_metrics(F_des, F, xp, *, xp_des: float = 0.0, has_xp: bool = True) -> dict[str, float | None]:
    """``max_force_error = max |F_des - F|``, ``force_rmse``, ``xp_rmse`` (of ``xp - xp_des``)
    and ``overshoot = max(F - max F_des, 0)`` over the whole record."""
    F_des = np.asarray(F_des, dtype=float)
    F = np.asarray(F, dtype=float)
    e = F_des - F
    return {"max_force_error": float(np.max(np.abs(e))), "force_rmse": rmse(e),
            "xp_rmse": rmse(np.asarray(xp, dtype=float) - xp_des) if has_xp else None,
            "overshoot": float(max(np.max(F - np.max(F_des)), 0.0))}


def trajectory_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 5,
                          seed: int = 0, low: float = 10.0, high: float = 20.0, transition: float = 0.25,
                          hold: float = 1.5, cycles: int = 2, config: EmulatorConfig | None = None,
                          progress: Progress | None = None) -> TrajectoryResult:
    """Force trajectory ``low`` <-> ``high`` [N] with fifth-order polynomial transitions, in contact.

    Starts at rest pressing with ``low`` (:func:`in_contact_state`); 1 s at ``low``, then
    ``cycles`` times: up in ``transition`` s, ``hold`` s, down in ``transition`` s, ``hold`` s.
    Metrics over the whole run (:func:`trajectory_metrics`, measured signals).  The paper
    does not state the transition time; 0.25 s is mmtool's choice (docs/experiments.md).
    """
    g = check_gains(arch, gains)
    seeds = noise_seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    check_positive("low", low, "N")
    check_positive("transition", transition, "s")
    check_positive("hold", hold, "s")
    if not high > low:
        raise OptionError(f"trajectory: high {high!r} N must exceed low {low!r} N")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise OptionError(f"cycles: need an integer >= 1, got {cycles!r}")
    start = 1.0
    duration = start + cycles * 2.0 * (transition + hold)
    init, surface = in_contact_state(plant, low)
    emu = AxisEmulator(plant, cfg)
    n = int(round(duration / cfg.dt))
    t = np.arange(n) * cfg.dt
    F_des = force_trajectory(t, low=low, high=high, hold=hold, transition=transition, start=start)
    out = []
    ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)  # each run resets it
    for i, s in enumerate(seeds):
        report(progress, f"trajectory {arch}", i, len(seeds))
        rec = run_checked(emu, ctrl, duration, what=f"trajectory (seed {s})", arch=arch, gains=g, surface=surface,
                          initial=init, seed=s)
        mt = trajectory_metrics(F_des, rec.measured["F"], rec.measured["xp"], has_xp=get_arch(arch).uses_micro)
        out.append(TrajectoryRun(seed=s, **mt))
        if i == 0:
            trace = decimated_trace(rec, F_des, has_xp=get_arch(arch).uses_micro)
    report(progress, f"trajectory {arch}", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out])
               for k in ("max_force_error", "force_rmse", "xp_rmse", "overshoot")}
    settings = {"low": low, "high": high, "transition": transition, "hold": hold, "cycles": cycles,
                "start": start, "duration": duration, "config": emu.config.to_dict(), "gains": g}
    return TrajectoryResult(arch=arch, runs=tuple(out), summary=summary, settings=settings, trace=trace)
