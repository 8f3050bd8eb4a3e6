"""The paper's assembly tasks on the three-axis emulator (``docs/experiments.md``, "Assembly
tasks"): peg-in-hole (:func:`peg_in_hole_experiment`), gear assembly (:func:`gear_experiment`)
and circuit-board assembly (:func:`board_experiment`).

Every task starts pressing on the part's top with the task's normal force, the lateral force
set-points at 0 N, and searches with a spiral (:class:`~mmtool.emulator.assembly.emulator3.Spiral`):
on the micro's ``xp_des`` for an architecture with a micro position path, on the robot's
lateral set-point otherwise (rb).  The part's position relative to the tool is uncertain: its
opening lies at a random offset, uniform in a disc of ``offset_max``, drawn from the run's seed.
A run that does not finish within ``timeout`` is *not inserted* (a missing value, not an error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ...errors import DataError, OptionError, UnstableError
from ...models import AxisPlant
from ...progress import Progress, report
from ..assembly.emulator3 import AXES, DEFAULT_FRICTION, AssemblyRecord, Spiral, ThreeAxisEmulator, check_friction
from ..assembly.geometry import Part, board_part, gear_part, peg_hole_part
from ..plant import EmulatorConfig
from .common import DEFAULT_CONFIG, Summary, check_positive, noise_seeds

__all__ = ["TASKS", "TRACE_DT", "DEFAULT_SPIRAL", "TRANSFER_S", "AssemblyRun", "AssemblyResult", "entered_depth",
           "lateral_force_rms",
           "peg_in_hole_experiment", "gear_experiment", "board_experiment", "assembly_experiment"]

#: The tasks (``mmtool experiment peg-in-hole|gear|board``).
TASKS = ("peg-in-hole", "gear", "board")
#: Sample interval of the stored traces [s] (the report's 3-D path and forces).
TRACE_DT = 0.05
#: The search spiral: pitch 0.5 mm (below the smallest opening's clearance diameter... see
#: docs/experiments.md), path speed 5 mm/s (mmtool's choice; the paper gives neither).
DEFAULT_SPIRAL = Spiral(pitch=0.5e-3, speed=5e-3)
#: Position-controlled transfer phases (gripping, moving) of the paper's totals [s], not
#: emulated: its total minus its force-controlled times, which is the same for the three
#: architectures within 1.4 s (gear 39.1 / 38.1 / 39.5 s, board 21.0 / 21.0 / 20.9 s);
#: their mean is added to the emulated force-controlled time to give the total.
TRANSFER_S = {"gear": round((63.5 - 24.5 + 85.1 - 47.0 + 138.5 - 99.0) / 3, 2),
              "board": round((26.7 - 5.7 + 27.9 - 6.9 + 40.0 - 19.1) / 3, 2)}


@dataclass(frozen=True)
class AssemblyRun:
    """One repetition of a task: per installed part its offset [m], engagement and insertion
    times [s] (``None``: not within the time limit); ``t_task`` [s] the force-controlled time
    (sum over the parts, ``None`` if any was not inserted).

    Lateral forces (:func:`lateral_force_rms`, docs/experiments.md): ``t_entered`` [s] per part,
    when the tool entered the part's first opening (the engagement the lateral metric starts
    from); ``lateral_rms`` [N] the RMS of ``|(F_x, F_y)|`` over every sample of every part,
    ``lateral_rms_engaged`` [N] over the samples from each part's ``t_entered`` on (``None``: no
    part was entered)."""

    seed: int
    offsets: tuple[tuple[float, float], ...]
    t_engage: tuple[float | None, ...]
    t_insert: tuple[float | None, ...]
    max_force: tuple[float, float, float]
    t_entered: tuple[float | None, ...] = ()
    lateral_rms: float | None = None
    lateral_rms_engaged: float | None = None

    @property
    def inserted(self) -> bool:
        return all(t is not None for t in self.t_insert)

    @property
    def t_task(self) -> float | None:
        return float(sum(self.t_insert)) if self.inserted else None

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "offsets": [list(o) for o in self.offsets], "t_engage": list(self.t_engage),
                "t_insert": list(self.t_insert), "t_task": self.t_task, "inserted": self.inserted,
                "max_force": list(self.max_force), "t_entered": list(self.t_entered),
                "lateral_rms": self.lateral_rms, "lateral_rms_engaged": self.lateral_rms_engaged}


@dataclass(frozen=True)
class AssemblyResult:
    """A task for one architecture: the runs, summaries (``Summary`` per metric), the first
    run's trace (``t`` [s], tip ``X``, ``Y``, ``Z`` [m], forces ``Fx``, ``Fy``, ``Fz`` [N], every
    :data:`TRACE_DT`; the parts one after the other) and the settings."""

    experiment: str
    arch: str
    runs: tuple[AssemblyRun, ...]
    summary: Mapping[str, Summary]
    trace: Mapping[str, tuple[float, ...]]
    settings: Mapping[str, Any]

    @property
    def inserted(self) -> int:
        return sum(1 for r in self.runs if r.inserted)

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "arch": self.arch, "inserted": self.inserted,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "trace": {k: list(v) for k, v in self.trace.items()},
                "settings": dict(self.settings)}


def _offset(rng: np.random.Generator, offset_max: float) -> tuple[float, float]:
    r0 = offset_max * math.sqrt(rng.uniform())
    a0 = rng.uniform(0.0, 2.0 * math.pi)
    return (r0 * math.cos(a0), r0 * math.sin(a0))


def _trace(recs: list[AssemblyRecord], dt: float) -> dict[str, tuple[float, ...]]:
    every = max(1, int(round(TRACE_DT / dt)))
    cols: dict[str, list[float]] = {k: [] for k in ("t", "X", "Y", "Z", "Fx", "Fy", "Fz")}
    t0 = 0.0
    for rec in recs:
        sl = slice(None, None, every)
        cols["t"] += (rec.t[sl] + t0).tolist()
        for j, k in enumerate(("X", "Y", "Z")):
            cols[k] += rec.tip[sl, j].tolist()
        for j, k in enumerate(("Fx", "Fy", "Fz")):
            cols["F" + k[1]] += rec.force[sl, j].tolist()
        t0 += float(rec.t[-1]) + dt if rec.t.size else 0.0
    return {k: tuple(v) for k, v in cols.items()}


def entered_depth(part: Part) -> float:
    """Depth [m] at which the tool has entered the part's first opening: ``catch_depth`` past its
    chamfer (the peg in the hole, the gear's bore on the shaft, the board's holes on the pins)."""
    st = part.stages[0]
    return part.tops[0] + (st.chamfer if st.snap_force is None else 0.0) + part.catch_depth


def lateral_force_rms(recs: list[AssemblyRecord],
                      parts: list[Part]) -> tuple[tuple[float | None, ...], float | None, float | None]:
    """Lateral force metrics of one repetition's part runs (docs/experiments.md, "Assembly tasks").

    Returns ``t_entered`` per part (first sample with the tip :func:`entered_depth` deep [s],
    ``None``: never), the RMS of the lateral force magnitude ``sqrt(F_x^2 + F_y^2)`` (the true
    contact force) over all samples of all parts [N], and over the samples from each part's
    ``t_entered`` to the end of its run (``None`` when no part was entered) [N]."""
    t_in: list[float | None] = []
    all_sq, eng_sq = [], []
    for rec, part in zip(recs, parts):
        sq = rec.force[:, 0] ** 2 + rec.force[:, 1] ** 2
        all_sq.append(sq)
        hit = rec.tip[:, 2] >= entered_depth(part)
        if hit.any():
            k = int(np.argmax(hit))
            t_in.append(float(rec.t[k]))
            eng_sq.append(sq[k:])
        else:
            t_in.append(None)
    cat = np.concatenate(all_sq) if all_sq else np.zeros(0)
    rms_all = float(np.sqrt(np.mean(cat))) if cat.size else None
    eng = np.concatenate(eng_sq) if eng_sq else np.zeros(0)
    return tuple(t_in), rms_all, (float(np.sqrt(np.mean(eng))) if eng.size else None)


def _lateral_summary(out: list[AssemblyRun]) -> dict[str, Summary]:
    return {"lateral_rms": Summary.of([r.lateral_rms for r in out]),
            "lateral_rms_engaged": Summary.of([r.lateral_rms_engaged for r in out])}


def _gains_per_axis(gains: Mapping[str, Any]) -> Mapping[str, Mapping[str, Any]]:
    """``{axis: gains}``; a flat gains dict applies to every axis."""
    if all(a in gains and isinstance(gains[a], Mapping) for a in AXES):
        return gains
    return {a: gains for a in AXES}


def _run_parts(task: str, plants: Mapping[str, AxisPlant], arch: str, gains, parts_of, *, runs: int, seed: int,
               F_des: float, mu: float, spiral: Spiral, timeout: float, config: EmulatorConfig | None,
               progress: Progress | None, settings: dict[str, Any]) -> tuple[list[AssemblyRun], list]:
    check_positive("F_des", F_des, "N")
    check_positive("timeout", timeout, "s")
    mu = check_friction(mu)
    seeds = noise_seeds(seed, runs)
    emu = ThreeAxisEmulator(plants, config or DEFAULT_CONFIG, mu=mu)
    g = _gains_per_axis(gains)
    out, first = [], []
    for i, s in enumerate(seeds):
        report(progress, f"{task} {arch}", i, len(seeds))
        rng = np.random.default_rng(s)
        parts: list[tuple[Part, tuple[float, float]]] = parts_of(rng)
        eng, ins, offs, recs = [], [], [], []
        fmax = np.zeros(3)
        for j, (part, off) in enumerate(parts):
            if j == 0 and i == 0:
                _check_pitch(task, spiral, part)
            try:
                rec = emu.run(arch, g, part, duration=timeout, F_des={"x": 0.0, "y": 0.0, "z": F_des},
                              search=spiral, seed=rng)
            except UnstableError as e:
                if not hasattr(e, "t"):
                    raise
                gs = ", ".join(f"{k}={v:.4g}" for k, v in g["z"].items())
                raise UnstableError(f"{task} (run {i + 1}): {arch} with gains {gs} diverged at t = {e.t:.4g} s "
                                    f"({e.detail}); retune {arch} (mmtool tune --arch {arch}) or check the gain "
                                    f"signs (e.g. a force gain 1/c_F that is too large)") from None
            eng.append(rec.t_engage)
            ins.append(rec.t_insert)
            offs.append(off)
            fmax = np.maximum(fmax, np.max(np.abs(rec.force), axis=0))
            recs.append(rec)
            if i == 0:
                first.append(rec)
        t_in, rms_all, rms_eng = lateral_force_rms(recs, [p for p, _ in parts])
        out.append(AssemblyRun(seed=s, offsets=tuple(offs), t_engage=tuple(eng), t_insert=tuple(ins),
                               max_force=tuple(float(v) for v in fmax), t_entered=t_in, lateral_rms=rms_all,
                               lateral_rms_engaged=rms_eng))
    report(progress, f"{task} {arch}", len(seeds), len(seeds))
    settings.update({"F_des": F_des, "mu": mu, "spiral": spiral.to_dict(), "timeout": timeout,
                     "search_by": "micro xp_des" if _micro_search(arch) else "robot set-point",
                     "config": emu.config.to_dict(),
                     "robot": {a: {"period_s": ax.R * ax.h, "delay_s": ax.D * ax.h} for a, ax in zip(AXES, emu.axes)},
                     "axis_gains": {a: dict(g[a]) for a in AXES}})
    return out, first


def _check_pitch(task: str, spiral: Spiral, part: Part) -> None:
    """The spiral's pitch must not exceed the capture diameter of the first opening (its
    clearance plus chamfer, both sides), or the search could pass over it."""
    st = part.stages[0]
    cap = 2.0 * (st.clearance + st.chamfer)
    if spiral.pitch > cap:
        raise OptionError(f"{task}: spiral pitch {spiral.pitch * 1e3:g} mm exceeds the capture diameter "
                          f"{cap * 1e3:g} mm of the {st.name} (clearance + chamfer); the search could pass it; "
                          f"use a pitch <= {cap * 1e3:g} mm")


def _micro_search(arch: str) -> bool:
    from ...architectures.registry import get

    return any(b.input != "e_F" for b in get(arch).blocks)


def _best(values: list[float | None]) -> Summary:
    v = [x for x in values if x is not None]
    return Summary(min(v) if v else None, None, len(v), len(values) - len(v))


def peg_in_hole_experiment(plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Any], *, runs: int = 10,
                           seed: int = 0, F_des: float = 20.0, peg_diameter: float = 16e-3,
                           hole_diameter: float = 16.8e-3, chamfer: float = 0.5e-3, insert_depth: float = 10e-3,
                           offset_max: float = 1.5e-3, mu: float = DEFAULT_FRICTION,
                           spiral: Spiral = DEFAULT_SPIRAL, timeout: float = 60.0,
                           config: EmulatorConfig | None = None, progress: Progress | None = None) -> AssemblyResult:
    """Peg-in-hole (paper: peg 16 mm, hole 16.8 mm, 20 N down, ten runs): insertion time.

    Parameters
    ----------
    plants : mapping
        ``AxisPlant`` per axis x, y, z.
    arch : str
        Architecture.
    gains : mapping
        Gains per axis ``{"x": {...}, "y": {...}, "z": {...}}`` (a flat dict: every axis).
    runs, seed : int
        Repetitions; repetition ``i`` uses seed ``seed + i`` (noise and the hole's offset).
    F_des : float
        Normal force [N] (the paper's -20 N in z).
    peg_diameter, hole_diameter, chamfer, insert_depth : float
        Geometry [m]: 45 deg chamfer width at the hole; inserted at ``insert_depth`` below the top.
    offset_max : float
        The hole's offset from the search's start is uniform in a disc of this radius [m].
    mu : float
        Coulomb friction coefficient peg/part (>= 0).
    spiral : Spiral
        The search.
    timeout : float
        Time limit of a run [s]; a run not inserted by then is reported as not inserted.

    Raises
    ------
    DataError
        A peg not smaller than the hole, or a negative friction coefficient.
    """
    check_positive("offset_max", offset_max, "m")
    peg_hole_part(peg_diameter=peg_diameter, hole_diameter=hole_diameter, chamfer=chamfer, depth=insert_depth)

    def parts_of(rng):
        off = _offset(rng, offset_max)
        return [(peg_hole_part(peg_diameter=peg_diameter, hole_diameter=hole_diameter, chamfer=chamfer,
                               depth=insert_depth, centre=off), off)]

    settings: dict[str, Any] = {"peg_diameter": peg_diameter, "hole_diameter": hole_diameter,
                                "clearance": 0.5 * (hole_diameter - peg_diameter), "chamfer": chamfer,
                                "insert_depth": insert_depth, "offset_max": offset_max}
    out, first = _run_parts("peg-in-hole", plants, arch, gains, parts_of, runs=runs, seed=seed, F_des=F_des, mu=mu,
                            spiral=spiral, timeout=timeout, config=config, progress=progress, settings=settings)
    summary = {"t_insert": Summary.of([r.t_insert[0] for r in out]),
               "t_engage": Summary.of([r.t_engage[0] for r in out]),
               "inserted": Summary(float(sum(r.inserted for r in out)), None, len(out), 0),
               "max_force_z": Summary.of([r.max_force[2] for r in out]), **_lateral_summary(out)}
    return AssemblyResult("peg-in-hole", arch, tuple(out), summary, _trace(first, (config or DEFAULT_CONFIG).dt),
                          settings)


def gear_experiment(plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Any], *, runs: int = 3,
                    seed: int = 0, F_des: float = 20.0, shaft_diameter: float = 10e-3, bore_diameter: float = 10.6e-3,
                    chamfer: float = 0.5e-3, lead_depth: float = 2e-3, tooth_window: float = 0.1e-3,
                    face_width: float = 5e-3, offset_max: float = 1.5e-3, mu: float = DEFAULT_FRICTION,
                    spiral: Spiral = DEFAULT_SPIRAL, timeout: float = 60.0, config: EmulatorConfig | None = None,
                    progress: Progress | None = None) -> AssemblyResult:
    """Gear assembly (paper: two gears onto shafts, 20 N down, best of three): installation
    time per gear and the total (with the paper's transfer time :data:`TRANSFER_S`).

    Each gear: its bore (``bore_diameter``) must find the shaft (``shaft_diameter``, tip
    chamfer ``chamfer``) and slide ``lead_depth`` down onto the mating gear; then its teeth
    must align, modelled as a lateral window of radial clearance ``tooth_window`` at a random
    offset within the bore's clearance (the phase the search must find), and the gear slides
    ``face_width`` into mesh.  Both gears are separate runs with their own random poses.
    Other parameters as :func:`peg_in_hole_experiment` [N, m, s].
    """
    check_positive("offset_max", offset_max, "m")
    c = 0.5 * (bore_diameter - shaft_diameter)
    gear_part(shaft_diameter=shaft_diameter, bore_diameter=bore_diameter, chamfer=chamfer, lead_depth=lead_depth,
              tooth_window=tooth_window, face_width=face_width, centre=(0.0, 0.0), tooth_offset=(0.0, 0.0))

    def parts_of(rng):
        out = []
        for _ in range(2):
            off = _offset(rng, offset_max)
            toff = _offset(rng, max(c - tooth_window, 0.0) or 1e-12)
            out.append((gear_part(shaft_diameter=shaft_diameter, bore_diameter=bore_diameter, chamfer=chamfer,
                                  lead_depth=lead_depth, tooth_window=tooth_window, face_width=face_width,
                                  centre=off, tooth_offset=toff), off))
        return out

    settings: dict[str, Any] = {"shaft_diameter": shaft_diameter, "bore_diameter": bore_diameter, "clearance": c,
                                "chamfer": chamfer, "lead_depth": lead_depth, "tooth_window": tooth_window,
                                "face_width": face_width, "offset_max": offset_max,
                                "transfer_s": TRANSFER_S["gear"], "best_of": runs}
    out, first = _run_parts("gear", plants, arch, gains, parts_of, runs=runs, seed=seed, F_des=F_des, mu=mu,
                            spiral=spiral, timeout=timeout, config=config, progress=progress, settings=settings)
    done = [r for r in out if r.inserted]
    best = min(done, key=lambda r: r.t_task) if done else None
    summary = {"t_gear1": Summary.of([r.t_insert[0] for r in out]),
               "t_gear2": Summary.of([r.t_insert[1] for r in out]),
               "t_task": Summary.of([r.t_task for r in out]),
               "inserted": Summary(float(len(done)), None, len(out), 0),
               "t_gear1_best": Summary(None if best is None else best.t_insert[0], None, len(done), len(out) - len(done)),
               "t_gear2_best": Summary(None if best is None else best.t_insert[1], None, len(done), len(out) - len(done)),
               "t_total_best": Summary(None if best is None else best.t_task + TRANSFER_S["gear"], None, len(done),
                                       len(out) - len(done)), **_lateral_summary(out)}
    return AssemblyResult("gear", arch, tuple(out), summary, _trace(first, (config or DEFAULT_CONFIG).dt), settings)


#: Pin positions on the board [m] (relative to its centre) and the board size [m].
BOARD_PINS = ((-40e-3, -30e-3), (40e-3, -30e-3), (40e-3, 30e-3), (-40e-3, 30e-3))
BOARD_SIZE = (100e-3, 80e-3)


def board_experiment(plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Any], *, runs: int = 3,
                     seed: int = 0, F_des: float = 10.0, pin_diameter: float = 3e-3, hole_diameter: float = 3.4e-3,
                     chamfer: float = 0.5e-3, pin_length: float = 3e-3, clip_travel: float = 1e-3,
                     snap_force: float = 2.0, pins: tuple[tuple[float, float], ...] = BOARD_PINS,
                     board_size: tuple[float, float] = BOARD_SIZE, offset_max: float = 1.5e-3,
                     mu: float = DEFAULT_FRICTION, spiral: Spiral = DEFAULT_SPIRAL, timeout: float = 60.0,
                     config: EmulatorConfig | None = None, progress: Progress | None = None) -> AssemblyResult:
    """Circuit-board assembly (paper: a board clipped onto four pins, 10 N down, best of three).

    The board's holes (``hole_diameter``) must find the pins (``pin_diameter``, tip chamfer
    ``chamfer``, at ``pins`` on a ``board_size`` board); the board slides ``pin_length`` down to
    the clips, which snap in when the force across each pin reaches ``snap_force`` [N] (the
    normal force shared by the pins), and then travel ``clip_travel``.  Other parameters as
    :func:`peg_in_hole_experiment` [N, m, s].

    Raises
    ------
    DataError
        A pin outside the board, a pin not smaller than its hole, or a negative friction.
    """
    check_positive("offset_max", offset_max, "m")
    kw = dict(pin_diameter=pin_diameter, hole_diameter=hole_diameter, chamfer=chamfer, pins=tuple(pins),
              board_size=tuple(board_size), pin_length=pin_length, clip_travel=clip_travel, snap_force=snap_force)
    board_part(**kw)
    if len(pins) * snap_force >= F_des:
        raise DataError(f"circuit-board geometry: the clips need {len(pins)} x {snap_force:g} N = {len(pins) * snap_force:g} N, "
                          f"not below the pressing force F_des = {F_des:g} N; the board could never clip in")

    def parts_of(rng):
        off = _offset(rng, offset_max)
        return [(board_part(**kw, centre=off), off)]

    settings: dict[str, Any] = {**{k: (list(map(list, v)) if k == "pins" else (list(v) if isinstance(v, tuple) else v))
                                   for k, v in kw.items()}, "clearance": 0.5 * (hole_diameter - pin_diameter),
                                "offset_max": offset_max, "transfer_s": TRANSFER_S["board"], "best_of": runs}
    out, first = _run_parts("board", plants, arch, gains, parts_of, runs=runs, seed=seed, F_des=F_des, mu=mu,
                            spiral=spiral, timeout=timeout, config=config, progress=progress, settings=settings)
    done = [r for r in out if r.inserted]
    best = min(r.t_task for r in done) if done else None
    summary = {"t_board": Summary.of([r.t_task for r in out]),
               "inserted": Summary(float(len(done)), None, len(out), 0),
               "t_board_best": Summary(best, None, len(done), len(out) - len(done)),
               "t_total_best": Summary(None if best is None else best + TRANSFER_S["board"], None, len(done),
                                       len(out) - len(done)), **_lateral_summary(out)}
    return AssemblyResult("board", arch, tuple(out), summary, _trace(first, (config or DEFAULT_CONFIG).dt), settings)


def assembly_experiment(task: str, plants: Mapping[str, AxisPlant], arch: str, gains: Mapping[str, Any],
                        **kw: Any) -> AssemblyResult:
    """Dispatch ``task`` (one of :data:`TASKS`) to its experiment function."""
    fn = {"peg-in-hole": peg_in_hole_experiment, "gear": gear_experiment, "board": board_experiment}.get(task)
    if fn is None:
        raise OptionError(f"assembly task {task!r} unknown; use one of {', '.join(TASKS)}")
    return fn(plants, arch, gains, **kw)
