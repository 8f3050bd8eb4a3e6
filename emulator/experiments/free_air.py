"""Free-air experiments (``docs/experiments.md``, "Free air"): the tool touches nothing
(no surface, ``F = 0``), ``F_des = 0``.

- :func:`free_air_hold_experiment`: ``xp_des = 0`` for 10 s with the sensor noise of every
  experiment: the largest ``|xp|``, whether and when the micro reached an end stop, the tool's
  travel.  A design that is stable only in contact shows it here (its micro runs into a stop).
- :func:`free_air_step_experiment`: ``xp_des`` steps by 1 mm at ``t = 0``: the time until ``xp``
  stays within 2 % of the step, or ``None`` with the reason (:data:`FreeAirRun.reason`).

Both run on every axis given (:func:`free_air_experiment`); a run that diverges is a result
(``t_diverged``, the metrics up to then), not an error: free air is where a design tuned in
contact may fail, and the experiment reports how.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ...architectures.registry import check_gains, get as get_arch
from ...errors import OptionError, UnstableError
from ...models import AxisPlant
from ...progress import Progress, report
from ..controllers import make_controller
from ..metrics import first_time, settling_time
from ..plant import AxisEmulator, EmulatorConfig, State
from .common import DEFAULT_CONFIG, Summary, check_positive, noise_seeds

__all__ = ["FREE_AIR", "FREE_AIR_TRACE_EVERY", "FreeAirRun", "FreeAirAxisResult", "FreeAirResult",
           "free_air_run", "free_air_hold_experiment", "free_air_step_experiment", "free_air_experiment"]

#: The free-air experiments (``mmtool experiment free-air-hold|free-air-step``).
FREE_AIR = ("free-air-hold", "free-air-step")
#: Every how many controller samples the stored traces keep one: 5 (5 ms at 1 kHz; the metrics
#: read every sample, the trace is only drawn).
FREE_AIR_TRACE_EVERY = 5


@dataclass(frozen=True)
class FreeAirRun:
    """Metrics of one free-air run [m, s] (measured signals, every controller sample).

    Attributes
    ----------
    seed : int
        Sensor-noise seed.
    max_xp : float
        Largest ``|xp|`` [m] (passive side relative to the flange; it can exceed ``rom_m``
        when the active side is at its stop: the flexure's deflection adds to it).
    t_end_stop : float or None
        First sample at which the micro's active side was at an end stop [s] (``None``: never).
    end_stop_fraction : float
        Fraction of the run's samples at an end stop.
    max_travel : float
        Largest excursion of the tool ``|x_M + xp - (x_M + xp)(0)|`` [m].
    t_diverged : float or None
        When the loop left the emulator's physical bounds [s]; the metrics are those of the
        run up to then (``None``: it did not).
    step : float
        ``xp_des`` [m] (0 for the hold).
    t_band, t_band_first : float or None
        Step only: from when ``|xp - step| <= band |step|`` holds to the end of the run, and
        the first sample inside the band [s] (``None``: never).
    final_error : float or None
        Step only: ``xp - step`` at the last sample [m].
    overshoot : float or None
        Step only: ``max(xp / step) - 1`` (0 if ``xp`` never passes the step), a fraction.
    reason : str or None
        Step only, when ``t_band`` is ``None``: why (no micro position path, diverged, at an end
        stop, or outside the band at the end of the run with the error and how far ``xp`` moved).
    """

    seed: int
    max_xp: float
    t_end_stop: float | None
    end_stop_fraction: float
    max_travel: float
    t_diverged: float | None = None
    step: float = 0.0
    t_band: float | None = None
    t_band_first: float | None = None
    final_error: float | None = None
    overshoot: float | None = None
    reason: str | None = None

    @property
    def end_stop(self) -> bool:
        return self.t_end_stop is not None

    def to_dict(self) -> dict[str, Any]:
        d = {"seed": self.seed, "max_xp": self.max_xp, "end_stop": self.end_stop, "t_end_stop": self.t_end_stop,
             "end_stop_fraction": self.end_stop_fraction, "max_travel": self.max_travel,
             "t_diverged": self.t_diverged}
        if self.step:
            d.update({"step": self.step, "t_band": self.t_band, "t_band_first": self.t_band_first,
                      "final_error": self.final_error, "overshoot": self.overshoot, "reason": self.reason})
        return d


_METRICS = ("max_xp", "t_end_stop", "max_travel")
_STEP_METRICS = ("t_band", "t_band_first", "overshoot")


def _count(runs, pred) -> Summary:
    return Summary(float(sum(1 for r in runs if pred(r))), None, len(runs), 0)


def _summary(runs: tuple[FreeAirRun, ...], step: bool) -> dict[str, Summary]:
    s = {k: Summary.of([getattr(r, k) for r in runs]) for k in _METRICS + (_STEP_METRICS if step else ())}
    s["end_stop_runs"] = _count(runs, lambda r: r.end_stop)
    s["diverged_runs"] = _count(runs, lambda r: r.t_diverged is not None)
    if step:
        s["in_band_runs"] = _count(runs, lambda r: r.t_band is not None)
    return s


@dataclass(frozen=True)
class FreeAirAxisResult:
    """One axis of a free-air experiment: the runs, their summaries and the first run's trace
    (``t`` [s], measured ``xp`` [m], the tool's travel ``travel`` [m], every
    :data:`FREE_AIR_TRACE_EVERY`-th sample, up to a divergence)."""

    axis: str
    rom_m: float
    gains: Mapping[str, float]
    runs: tuple[FreeAirRun, ...]
    summary: Mapping[str, Summary]
    trace: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "rom_m": self.rom_m, "gains": dict(self.gains),
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "trace": {k: list(v) for k, v in self.trace.items()}}


@dataclass(frozen=True)
class FreeAirResult:
    """A free-air experiment of one architecture on one or more axes.

    ``summary`` is that of the first axis (``axis``, the one of the comparison table) plus
    ``end_stop_axes``: on how many of the axes run some run reached an end stop (``n``: the
    axes run).  ``axes`` holds every axis's result."""

    experiment: str
    arch: str
    axis: str
    duration: float
    step: float
    band: float
    axes: Mapping[str, FreeAirAxisResult]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"experiment": self.experiment, "arch": self.arch, "axis": self.axis,
                             "duration": self.duration}
        if self.experiment == "free-air-step":
            d.update({"step": self.step, "band": self.band})
        d.update({"summary": {k: v.to_dict() for k, v in self.summary.items()},
                  "axes": {a: r.to_dict() for a, r in self.axes.items()}, "settings": dict(self.settings)})
        return d


def _micro_position_path(arch: str) -> bool:
    """Whether some block of ``arch`` reads the passive side's position (``xp``)."""
    return any("xp" in b.input for b in get_arch(arch).blocks)


def _prefix(emu: AxisEmulator, ctrl, duration: float, init: State, seed: int):
    """The run, and when it diverged (``None``: it did not); a diverged run is run again up to
    the last sample before the divergence (same noise: its seed's draws are a prefix)."""
    try:
        return emu.run(ctrl, duration, surface=None, initial=init, seed=seed), None
    except UnstableError as e:
        if not hasattr(e, "t"):
            raise
        k = int(round(e.t / emu.config.dt))
        if k < 1:  # diverged in the first step: nothing to measure
            raise
        return emu.run(ctrl, k * emu.config.dt, surface=None, initial=init, seed=seed), float(e.t)


def free_air_run(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, step: float = 0.0,
                 band: float = 0.02, duration: float = 10.0, seed: int = 0,
                 config: EmulatorConfig | None = None, trace: dict | None = None) -> FreeAirRun:
    """One free-air run: at rest at the origin (``xM = xa = xp = 0``), no surface, ``F_des = 0``,
    ``xp_des = step`` [m] from ``t = 0``, for ``duration`` [s] with noise seed ``seed``.

    ``step = 0`` is the hold; otherwise ``t_band`` is the settling time into
    ``|xp - step| <= band |step|`` (``band`` a fraction), with the reason when it is ``None``.
    ``trace``, a dict, receives the run's signals every :data:`FREE_AIR_TRACE_EVERY`-th sample
    (``t`` [s], measured ``xp`` [m], the tool's ``travel`` from its start [m])."""
    g = check_gains(arch, gains)
    cfg = config or DEFAULT_CONFIG
    if not (isinstance(step, (int, float)) and math.isfinite(step)):
        raise OptionError(f"free-air step: xp_des must be a finite position in m, got {step!r}")
    if step and abs(step) >= plant.rom_m:
        raise OptionError(f"free-air step: xp_des = {step * 1e3:g} mm is not inside the range of motion "
                          f"+-{plant.rom_m * 1e3:g} mm; give a smaller step")
    if not 0 < band < 1:
        raise OptionError(f"free-air step: band must be a fraction in (0, 1) of the step, got {band!r}")
    check_positive("duration", duration, "s")
    emu = AxisEmulator(plant, cfg)
    ctrl = make_controller(arch, g, dt=cfg.dt, F_des=0.0, xp_des=float(step))
    rec, t_div = _prefix(emu, ctrl, duration, State(xM=0.0, xa=0.0, xp=0.0), seed)
    t = rec.t
    xp = rec.measured["xp"]
    tool = rec.measured["xM"] + xp
    travel = np.abs(tool - tool[0])
    stops = np.asarray(rec.true["end_stop"]) != 0
    t_stop = float(t[int(np.argmax(stops))]) if stops.any() else None
    if trace is not None:
        sl = slice(None, None, FREE_AIR_TRACE_EVERY)
        trace.update({"t": tuple(t[sl].tolist()), "xp": tuple(xp[sl].tolist()),
                       "travel": tuple((tool - tool[0])[sl].tolist())})
    out = dict(seed=int(seed), max_xp=float(np.max(np.abs(xp))), t_end_stop=t_stop,
               end_stop_fraction=float(np.mean(stops)), max_travel=float(np.max(travel)), t_diverged=t_div)
    if not step:
        return FreeAirRun(**out)
    tol = band * abs(step)
    err = xp - step
    t_band = None if t_div is not None else settling_time(t, xp, step, tol)
    if not _micro_position_path(arch):
        t_band, reason = None, f"{arch} does not read xp (no micro position path): xp_des is not one of its inputs"
    elif t_band is not None:
        reason = None
    elif t_div is not None:
        reason = f"the loop diverged at t = {t_div:.4g} s"
    elif t_stop is not None:
        reason = (f"the micro ran into an end stop at t = {t_stop:.4g} s (at a stop {np.mean(stops):.0%} of the "
                  f"run{', also at its end' if stops[-1] else ''}); at the end xp - xp_des = {err[-1] * 1e3:.3g} mm")
    else:
        moved = float(np.mean(xp[-min(len(xp), 100):]))  # the last 0.1 s: the noise averaged out
        reason = (f"outside the {band:.0%} band at the end of the run: xp - xp_des = {err[-1] * 1e3:.3g} mm "
                  f"(xp moved {moved * 1e3:.3g} mm of the {step * 1e3:g} mm step)")
    first = first_time(t, -np.abs(err), -tol) if _micro_position_path(arch) else None
    over = float(max(np.max(xp / step) - 1.0, 0.0))
    return FreeAirRun(**out, step=float(step), t_band=t_band, t_band_first=first, final_error=float(err[-1]),
                      overshoot=over, reason=reason)


def _experiment(kind: str, plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Mapping[str, Any]], *,
                axis: str | None, step: float, band: float, duration: float, runs: int, seed: int,
                config: EmulatorConfig | None, progress: Progress | None) -> FreeAirResult:
    if not plants:
        raise OptionError(f"{kind}: no axis to run (give at least one axis plant)")
    axes = list(plants)
    if axis is not None:
        if axis not in plants:
            raise OptionError(f"{kind}: the plant has no axis {axis!r} (have: {', '.join(plants)})")
        axes = [axis] + [a for a in axes if a != axis]
    for a in axes:
        if a not in gains:
            raise OptionError(f"{kind}: no {arch} gains for axis {a!r} (have: {', '.join(gains) or 'none'})")
    seeds = noise_seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    per: dict[str, FreeAirAxisResult] = {}
    stage = f"{kind} {arch}"
    total = len(seeds) * len(axes)
    for j, a in enumerate(axes):
        g = check_gains(arch, gains[a])
        out, trace = [], {}
        for i, s in enumerate(seeds):
            report(progress, stage, j * len(seeds) + i, total)
            out.append(free_air_run(plants[a], arch, g, step=step, band=band, duration=duration, seed=s,
                                    config=cfg, trace=trace if i == 0 else None))
        runs_t = tuple(out)
        per[a] = FreeAirAxisResult(axis=a, rom_m=plants[a].rom_m, gains=g, runs=runs_t,
                                   summary=_summary(runs_t, bool(step)), trace=trace)
    report(progress, stage, total, total)
    first = per[axes[0]]
    summary = dict(first.summary)
    summary["end_stop_axes"] = Summary(float(sum(1 for r in per.values() if r.summary["end_stop_runs"].mean)),
                                       None, len(per), 0)
    emu_cfg = AxisEmulator(plants[axes[0]], cfg).config
    settings = {"start": "at rest, xM = xa = xp = 0, no surface (F = 0), F_des = 0, xp_des = "
                         + (f"{step * 1e3:g} mm from t = 0" if step else "0"),
                "axes": axes, "config": emu_cfg.to_dict(), "gains": dict(first.gains)}
    return FreeAirResult(experiment=kind, arch=arch, axis=axes[0], duration=float(duration), step=float(step),
                         band=float(band), axes=per, summary=summary, settings=settings)


def free_air_hold_experiment(plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Mapping[str, Any]], *,
                             axis: str | None = None, duration: float = 10.0, runs: int = 3, seed: int = 0,
                             config: EmulatorConfig | None = None,
                             progress: Progress | None = None) -> FreeAirResult:
    """Free-air hold: ``F_des = 0``, ``xp_des = 0``, no surface, ``duration`` [s] from rest at
    the origin, on every axis of ``plants`` (``axis`` first: the summary's), ``runs``
    repetitions with noise seeds ``seed, seed + 1, ...``.

    Parameters
    ----------
    plants : mapping
        ``AxisPlant`` per axis to run.
    arch : str
        Architecture.
    gains : mapping
        Contract gains per axis (every axis of ``plants``).
    axis : str, optional
        The axis whose summary is the result's (default: the first of ``plants``).
    duration : float
        Run length [s].
    """
    return _experiment("free-air-hold", plants, arch, gains, axis=axis, step=0.0, band=0.02, duration=duration,
                       runs=runs, seed=seed, config=config, progress=progress)


def free_air_step_experiment(plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Mapping[str, Any]], *,
                             axis: str | None = None, step: float = 1e-3, band: float = 0.02,
                             duration: float = 10.0, runs: int = 3, seed: int = 0,
                             config: EmulatorConfig | None = None,
                             progress: Progress | None = None) -> FreeAirResult:
    """Free-air centring step: as :func:`free_air_hold_experiment` with ``xp_des = step`` [m]
    from ``t = 0``; ``t_band`` is the time until ``|xp - step| <= band |step|`` holds to the end
    of the run (``band`` a fraction, default 2 %)."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step != 0):
        raise OptionError(f"free-air step: the step must be a non-zero position in m, got {step!r}")
    return _experiment("free-air-step", plants, arch, gains, axis=axis, step=step, band=band, duration=duration,
                       runs=runs, seed=seed, config=config, progress=progress)


def free_air_experiment(kind: str, plants: Mapping[str, AxisPlant], arch: str,
                        gains: Mapping[str, Mapping[str, Any]], **kw: Any) -> FreeAirResult:
    """Dispatch ``kind`` (one of :data:`FREE_AIR`) to its experiment function."""
    fn = {"free-air-hold": free_air_hold_experiment, "free-air-step": free_air_step_experiment}.get(kind)
    if fn is None:
        raise OptionError(f"free-air experiment {kind!r} unknown; use one of {', '.join(FREE_AIR)}")
    return fn(plants, arch, gains, **kw)
