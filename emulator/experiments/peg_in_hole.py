"""Peg-in-hole with a spiral search (:func:`peg_in_hole_experiment`): ``-20 N`` in z while the
lateral search spiral runs; the surface under the peg becomes the hole when the lateral offset
is within the clearance (docs/experiments.md).  The run is emulated in segments between those
surface changes (:class:`_Resumable` keeps the controller's state across them).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ...architectures.registry import check_gains
from ...errors import OptionError
from ...models import AxisPlant
from ...progress import Progress, report
from ..controllers import make_controller
from ..metrics import spiral
from ..plant import AxisEmulator, EmulatorConfig, State
from .common import DEFAULT_CONFIG, Summary, check_positive, in_contact_state, noise_seeds, run_checked

__all__ = ["PegRun", "PegResult", "peg_in_hole_experiment"]


class _Resumable:
    """Wraps a controller so that a run can be continued in a new emulator call.

    Each segment is run one sample longer than kept; the controller is deep-copied just
    before that extra sample and the copy continues the next segment, so its internal
    state (derivative filter, sample counter) is exactly that of one uninterrupted run.
    """

    def __init__(self, ctrl):
        self.inner = ctrl
        self.t0 = 0.0
        self.calls = 0
        self.snap_at = -1
        self.snap = None

    def __call__(self, t, m):
        if self.calls == self.snap_at:
            self.snap = copy.deepcopy(self.inner)
        self.calls += 1
        return self.inner(self.t0 + t, m)


def _state_at(rec, k: int) -> State:
    tr = rec.true
    return State(xM=float(tr["xM"][k]), vM=float(tr["vM"][k]), aM=float(tr["aM"][k]),
                 xa=float(tr["xa"][k]), va=float(tr["va"][k]), aa=float(tr["aa"][k]),
                 xp=float(tr["xp"][k]), vp=float(tr["vp"][k]))


@dataclass(frozen=True)
class PegRun:
    """One peg-in-hole run: hole offset [m], engagement and insertion times [s]."""

    seed: int
    hole_offset: tuple[float, float]
    t_engage: float | None
    t_insert: float | None
    max_force: float

    @property
    def inserted(self) -> bool:
        return self.t_insert is not None

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "hole_offset": list(self.hole_offset), "t_engage": self.t_engage,
                "t_insert": self.t_insert, "inserted": self.inserted, "max_force": self.max_force}


@dataclass(frozen=True)
class PegResult:
    arch: str
    runs: tuple[PegRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "peg-in-hole", "arch": self.arch,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings)}


def peg_in_hole_experiment(plant_z: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 10,
                           seed: int = 0, F_des: float = 20.0, peg_diameter: float = 16e-3,
                           hole_diameter: float = 16.8e-3, offset_max: float = 1.5e-3,
                           pitch: float = 0.5e-3, speed: float = 2e-3, catch_depth: float = 0.2e-3,
                           insert_depth: float = 10e-3, timeout: float = 60.0,
                           config: EmulatorConfig | None = None, progress: Progress | None = None) -> PegResult:
    """Peg-in-hole with a spiral search: insertion time.

    The z axis (``plant_z``, +x of the emulator = down into the part) runs the
    architecture's force controller with ``F_des`` (the paper's -20 N in z), starting at
    rest pressing on the top surface (:func:`in_contact_state`).  The lateral search is a
    spiral of the peg's lateral offset (pitch ``pitch``, path speed ``speed``), the same
    kinematic path for every architecture (lateral dynamics are not emulated; see
    docs/experiments.md).  The hole centre lies at a random offset (uniform in a disc of
    radius ``offset_max``, drawn from the run's seed: the peg's pose in the gripper is
    uncertain).  Hole geometry: while the lateral offset to the hole centre is within the
    radial clearance ``(hole_diameter - peg_diameter) / 2``, the surface under the peg is
    gone and the peg can drop; once its tip is ``catch_depth`` below the top surface the
    hole wall holds it (the search stops, *engaged*); if it leaves the clearance before, the
    top surface is back under it (the edge pushes it up).  The peg is *inserted* when the
    tip is ``insert_depth`` below the top surface; insertion time is measured from the start
    of the search.  Runs that do not insert within ``timeout`` give ``None``.
    """
    g = check_gains(arch, gains)
    seeds = noise_seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    for name, v in (("F_des", F_des), ("peg_diameter", peg_diameter), ("offset_max", offset_max),
                    ("pitch", pitch), ("speed", speed), ("catch_depth", catch_depth),
                    ("insert_depth", insert_depth), ("timeout", timeout)):
        check_positive(name, v, "s" if name == "timeout" else ("m/s" if name == "speed" else
                                                           ("N" if name == "F_des" else "m")))
    clearance = 0.5 * (hole_diameter - peg_diameter)
    if not clearance > 0:
        raise OptionError(f"peg-in-hole: hole diameter {hole_diameter!r} m must exceed the peg "
                          f"diameter {peg_diameter!r} m")
    if pitch > 2 * clearance:
        raise OptionError(f"peg-in-hole: spiral pitch {pitch * 1e3:g} mm exceeds the clearance "
                          f"diameter {2e3 * clearance:g} mm; the search could pass the hole")
    init, top = in_contact_state(plant_z, F_des)
    emu = AxisEmulator(plant_z, cfg)
    dt = cfg.dt
    n_max = int(round(timeout / dt))
    t_all = np.arange(n_max) * dt
    sx, sy = spiral(t_all, pitch=pitch, speed=speed)
    out = []
    for i, s in enumerate(seeds):
        report(progress, f"peg-in-hole {arch}", i, len(seeds))
        rng = np.random.default_rng(s)
        r0 = offset_max * math.sqrt(rng.uniform())
        a0 = rng.uniform(0.0, 2.0 * math.pi)
        hx, hy = r0 * math.cos(a0), r0 * math.sin(a0)
        inside = np.hypot(sx - hx, sy - hy) <= clearance
        ctrl = _Resumable(make_controller(arch, g, dt=dt, F_des=F_des, xp_des=0.0))
        state = init
        k = 0
        engaged_k = None
        insert_k = None
        fmax = 0.0
        while k < n_max and insert_k is None:
            hole = engaged_k is not None or bool(inside[k])
            if engaged_k is not None:  # free fall into the hole: chunks until inserted
                seg = min(n_max - k, 500)
            else:
                flips = np.nonzero(inside[k:] != inside[k])[0]
                seg = int(flips[0]) if flips.size else n_max - k
            ctrl.snap_at = seg
            ctrl.calls = 0
            ctrl.t0 = k * dt
            rec = run_checked(emu, ctrl, (seg + 1) * dt, what=f"peg-in-hole (run {i + 1})", arch=arch, gains=g,
                              t0=k * dt, surface=None if hole else top, initial=state, seed=rng)
            depth = np.asarray(rec.true["xM"][:seg]) + np.asarray(rec.true["xp"][:seg]) - top
            fmax = max(fmax, float(np.max(rec.true["F"][:seg])))
            if hole and engaged_k is None:
                hit = np.nonzero(depth >= catch_depth)[0]
                if hit.size:
                    engaged_k = k + int(hit[0])
            if engaged_k is not None:
                hit = np.nonzero(depth >= insert_depth)[0]
                if hit.size:
                    insert_k = k + int(hit[0])
                    break
            state = _state_at(rec, seg)
            ctrl.inner = ctrl.snap
            k += seg
        out.append(PegRun(seed=s, hole_offset=(hx, hy),
                          t_engage=None if engaged_k is None else engaged_k * dt,
                          t_insert=None if insert_k is None else insert_k * dt, max_force=fmax))
    report(progress, f"peg-in-hole {arch}", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out]) for k in ("t_engage", "t_insert", "max_force")}
    summary["t_drop"] = Summary.of([None if r.t_insert is None else r.t_insert - r.t_engage for r in out])
    settings = {"F_des": F_des, "peg_diameter": peg_diameter, "hole_diameter": hole_diameter,
                "clearance": clearance, "offset_max": offset_max, "pitch": pitch, "speed": speed,
                "catch_depth": catch_depth, "insert_depth": insert_depth, "timeout": timeout,
                "lateral": "kinematic spiral, identical for all architectures", "axis": "z",
                "config": emu.config.to_dict(), "gains": g}
    return PegResult(arch=arch, runs=tuple(out), summary=summary, settings=settings)
