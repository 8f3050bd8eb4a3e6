"""Several experiments for several architectures in one call (:func:`run_experiments`), with
the paper's repetitions (:data:`PAPER_RUNS`) and the comparison table of the results.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from ...errors import OptionError
from ...models import AxisPlant
from ...progress import Progress
from ..assembly.emulator3 import Spiral
from ..plant import EmulatorConfig
from .bandwidth import bandwidth_experiment
from .collision import collision_experiment
from .assembly import TASKS, assembly_experiment
from .comparison import comparison_table
from .free_air import FREE_AIR, free_air_experiment
from .trajectory import trajectory_experiment

__all__ = ["EXPERIMENTS", "PAPER_RUNS", "run_experiments"]

#: The experiments :func:`run_experiments` knows (``mmtool experiment KIND``).
EXPERIMENTS = ("bandwidth", "collision", "trajectory", "peg-in-hole", "gear", "board", "free-air-hold",
               "free-air-step")

#: Paper repetitions per experiment (the chirp's are not stated: mmtool uses 3; the free-air
#: experiments are mmtool's own: 3).
PAPER_RUNS = {"bandwidth": 3, "collision": 10, "trajectory": 5, "peg-in-hole": 10, "gear": 3, "board": 3,
              "free-air-hold": 3, "free-air-step": 3}


def run_experiments(plants: Mapping[str, AxisPlant], gains: Mapping[str, Mapping[str, Mapping[str, Any]]], *,
                    kinds: Sequence[str] = EXPERIMENTS, axis: str = "x", runs: int | None = None,
                    seed: int = 0, config: EmulatorConfig | None = None, quick: bool = False,
                    friction: float | None = None, spiral: Spiral | None = None,
                    pose_radius: float | None = None, progress: Progress | None = None) -> dict[str, Any]:
    """Run several experiments for several architectures.

    Parameters
    ----------
    plants : mapping
        Axis plants by axis name (``axis`` for bandwidth/collision/trajectory; x, y and z for
        the assembly tasks peg-in-hole, gear and board; the free-air experiments run on
        ``axis`` and every other axis of ``plants`` the architecture has gains for).
    gains : mapping
        ``gains[arch][axis]`` gains dicts (contract keys).
    kinds : sequence of str
        Experiments from :data:`EXPERIMENTS`.
    runs : int, optional
        Repetitions of every experiment (default: :data:`PAPER_RUNS`).
    quick : bool
        Shortened runs for smoke tests (chirp 20 s, collision 2 s / 4 s, one trajectory cycle,
        assembly time limit 20 s, free air 5 s).
    friction : float, optional
        Coulomb friction coefficient of the assembly tasks (default
        :data:`mmtool.emulator.assembly.emulator3.DEFAULT_FRICTION`).
    spiral : Spiral, optional
        Search spiral of the assembly tasks (default :data:`.assembly.DEFAULT_SPIRAL`: pitch
        0.5 mm, 5 mm/s).
    pose_radius : float, optional
        Radius of the disc the part's opening lies in around the search's start [m] (the
        tasks' ``offset_max``, default 1.5 mm).

    Returns
    -------
    dict
        ``{"results": {key: {arch: result}}, "table": ComparisonTable}``.
    """
    for k in kinds:
        if k not in EXPERIMENTS:
            raise OptionError(f"experiment {k!r} unknown; use one of {', '.join(EXPERIMENTS)} or all")
    res: dict[str, dict[str, Any]] = {}
    for arch, per_axis in gains.items():
        for k in kinds:
            axes = ("x", "y", "z") if k in TASKS else (axis,)
            for ax in axes:
                if ax not in plants:
                    raise OptionError(f"experiment {k}: the plant has no axis {ax!r} (have: {', '.join(plants)})")
                if ax not in per_axis:
                    raise OptionError(f"experiment {k}: no {arch} gains for axis {ax!r} (have: "
                                      f"{', '.join(per_axis) or 'none'}); tune that axis (mmtool tune --axis {ax})")
            g = per_axis[axis] if k not in TASKS else None
            n = runs if runs is not None else PAPER_RUNS[k]
            p = plants[axis] if k not in TASKS else None
            kw = dict(runs=n, seed=seed, config=config, progress=progress)
            if k == "bandwidth":
                res.setdefault("bandwidth", {})[arch] = bandwidth_experiment(
                    p, arch, g, duration=20.0 if quick else 60.0, **kw)
            elif k == "collision":
                res.setdefault("collision_inside", {})[arch] = collision_experiment(
                    p, arch, g, gap=2e-3, duration=2.0 if quick else None, **kw)
                res.setdefault("collision_outside", {})[arch] = collision_experiment(
                    p, arch, g, gap=10e-3, duration=4.0 if quick else None, **kw)
            elif k in FREE_AIR:
                fa = [axis] + [a for a in plants if a != axis and a in per_axis]
                res.setdefault(k, {})[arch] = free_air_experiment(
                    k, {a: plants[a] for a in fa}, arch, {a: per_axis[a] for a in fa}, axis=axis,
                    duration=5.0 if quick else 10.0, **kw)
            elif k == "trajectory":
                res.setdefault("trajectory", {})[arch] = trajectory_experiment(
                    p, arch, g, cycles=1 if quick else 2, **kw)
            else:
                fr = {} if friction is None else {"mu": friction}
                if spiral is not None:
                    fr["spiral"] = spiral
                if pose_radius is not None:
                    fr["offset_max"] = pose_radius
                res.setdefault(k, {})[arch] = assembly_experiment(
                    k, {a: plants[a] for a in ("x", "y", "z")}, arch, {a: per_axis[a] for a in ("x", "y", "z")},
                    timeout=20.0 if quick else 60.0, **fr, **kw)
    return {"results": res, "table": comparison_table(res)}
