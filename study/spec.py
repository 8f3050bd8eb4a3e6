"""The study file (``mmtool study STUDY.toml``), its points and its tasks.

A study names a plant, gains, experiments and architectures, and what varies
(``docs/experiments.md``, "Studies")::

    name = "assembly_friction"
    plant = "../source_plant.json"          # relative to the study file
    architectures = ["unified", "lf", "rb"]
    experiments = ["peg-in-hole", "gear", "board"]
    repetitions = 50
    seed = 0
    design = "grid"                          # or "lhs" with samples = N

    [gains]                                  # optional: an architecture not named is tuned at the start
    unified = "tune_unified.json"

    [sweep]
    friction = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    spiral_speed = { from = 0.001, to = 0.01, n = 4 }

    [fixed]
    pose_radius = 0.0015

    [monte_carlo]                            # optional
    source = "estimation"                    # or "workspace"
    identify = "identify.json"               # mmtool identify --report-json, or a manifest
    draws = 100
    gains = "fixed"                          # or "retune"

Seeds: repetition ``r`` at point ``p`` uses the noise seed drawn from
``SeedSequence([seed, 0], spawn_key=(p, r))`` -- the same for every architecture and
experiment at that point (common random numbers: comparisons are paired) and independent
across points; Monte Carlo draw ``d`` perturbs the plant from ``SeedSequence([seed, 1],
spawn_key=(d,))``; the Latin hypercube is drawn from ``SeedSequence([seed, 2])``.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..emulator.experiments.assembly import TASKS
from ..emulator.experiments.runner import EXPERIMENTS
from ..emulator.variation import RANGES, check_range
from ..errors import DataError, OptionError

__all__ = ["PARAMETERS", "KINDS", "MC_SOURCES", "Axis", "MonteCarlo", "Study", "Task", "read_study",
           "parse_study", "run_seed", "draw_seed"]

#: What a study may vary: name -> (unit, the experiments it applies to: "assembly" or "all").
PARAMETERS = {
    "friction": ("", "assembly"),
    "spiral_speed": ("m/s", "assembly"),
    "spiral_pitch": ("m", "assembly"),
    "pose_radius": ("m", "assembly"),
    "robot_period": ("s", "all"),
    "robot_delay": ("s", "all"),
    "k_env_factor": ("", "all"),
    "payload": ("kg", "all"),
    "noise_scale": ("", "all"),
}
#: The task kinds: ``mmtool experiment``'s, with collision split into its two gaps.
KINDS = ("bandwidth", "collision_inside", "collision_outside", "trajectory") + TASKS + (
    "free-air-hold", "free-air-step")
#: Monte Carlo sources, named apart: each fit's ``param_cov`` (estimation uncertainty) or the
#: groups' ``param_cov`` over the workspace positions (workspace variation).
MC_SOURCES = ("estimation", "workspace")

_TOP = ("name", "description", "plant", "architectures", "experiments", "repetitions", "seed", "design",
        "samples", "axis", "quick", "timeout", "gains", "sweep", "fixed", "monte_carlo")


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its values (a list, or ``from``/``to`` with ``n`` for a grid, drawn
    within ``[from, to]`` for a Latin hypercube), ``scale`` ``"linear"`` or ``"log"``."""

    name: str
    values: tuple[float, ...] = ()
    low: float | None = None
    high: float | None = None
    n: int | None = None
    scale: str = "linear"

    @property
    def is_range(self) -> bool:
        return self.low is not None

    def grid(self) -> tuple[float, ...]:
        if not self.is_range:
            return self.values
        if self.n is None:
            raise DataError(f"sweep.{self.name}: a range needs n (values on the grid) for design = \"grid\"")
        v = np.geomspace(self.low, self.high, self.n) if self.scale == "log" else np.linspace(self.low, self.high, self.n)
        return tuple(float(f"{x:.12g}") for x in v)  # 0.3, not 0.30000000000000004, in the table

    def at(self, u: float) -> float:
        """The value at the quantile ``u`` in [0, 1) (Latin hypercube)."""
        if not self.is_range:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.scale == "log":
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))


@dataclass(frozen=True)
class MonteCarlo:
    """Monte Carlo over the identification (:mod:`.draws`)."""

    source: str
    identify: Path
    draws: int
    gains: str  # "fixed" | "retune"


@dataclass(frozen=True)
class Task:
    """One run: ``task`` its index, at ``point`` with repetition ``rep`` of ``arch`` in ``kind``."""

    task: int
    point: int
    rep: int
    arch: str
    kind: str


@dataclass(frozen=True)
class Study:
    """A parsed study file (:func:`read_study`); paths resolved against the file's folder."""

    path: Path
    name: str
    description: str
    plant: Path | None
    architectures: tuple[str, ...]
    kinds: tuple[str, ...]
    repetitions: int
    seed: int
    design: str
    samples: int | None
    axis: str
    quick: bool
    timeout: float | None
    gains: Mapping[str, Path]
    sweep: tuple[Axis, ...]
    fixed: Mapping[str, float]
    monte_carlo: MonteCarlo | None
    digest: str = field(default="")

    # ------------------------------------------------------------------ points
    def sweep_points(self) -> list[dict[str, float]]:
        """The swept parameter values, one dict per point (grid: last axis fastest)."""
        if not self.sweep:
            return [{}]
        if self.design == "grid":
            return [dict(zip([a.name for a in self.sweep], vals))
                    for vals in itertools.product(*(a.grid() for a in self.sweep))]
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2]))
        n = int(self.samples)
        cols = {a.name: [a.at((p + rng.uniform()) / n) for p in rng.permutation(n)] for a in self.sweep}
        return [{k: cols[k][i] for k in cols} for i in range(n)]

    def points(self) -> list[dict[str, Any]]:
        """Every point: the swept values and ``draw`` (0: the nominal plant; 1..draws: Monte Carlo
        draws), in the order of the point indices."""
        draws = range(self.monte_carlo.draws + 1) if self.monte_carlo else (0,)
        return [{**sp, "draw": d} for sp in self.sweep_points() for d in draws]

    def tasks(self) -> list[Task]:
        out = []
        for p, _ in enumerate(self.points()):
            for r in range(self.repetitions):
                for arch in self.architectures:
                    for k in self.kinds:
                        out.append(Task(len(out), p, r, arch, k))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "name": self.name, "description": self.description,
                "plant": None if self.plant is None else str(self.plant), "architectures": list(self.architectures),
                "kinds": list(self.kinds), "repetitions": self.repetitions, "seed": self.seed,
                "design": self.design, "samples": self.samples, "axis": self.axis, "quick": self.quick,
                "timeout": self.timeout, "gains": {a: str(p) for a, p in self.gains.items()},
                "sweep": [{"name": a.name, "values": list(a.values), "from": a.low, "to": a.high, "n": a.n,
                           "scale": a.scale} for a in self.sweep],
                "fixed": dict(self.fixed),
                "monte_carlo": None if self.monte_carlo is None else {
                    "source": self.monte_carlo.source, "identify": str(self.monte_carlo.identify),
                    "draws": self.monte_carlo.draws, "gains": self.monte_carlo.gains},
                "digest": self.digest}


def run_seed(study_seed: int, point: int, rep: int) -> int:
    """The noise seed of repetition ``rep`` at ``point`` (every architecture and experiment)."""
    return int(np.random.SeedSequence([study_seed, 0], spawn_key=(point, rep)).generate_state(1)[0])


def draw_seed(study_seed: int, draw: int) -> np.random.SeedSequence:
    """The seed sequence of Monte Carlo draw ``draw`` (>= 1)."""
    return np.random.SeedSequence([study_seed, 1], spawn_key=(draw,))


# ---------------------------------------------------------------------- parsing

def _where(src: str, key: str) -> str:
    return f"{src}: {key}"


def _int(d: Mapping[str, Any], key: str, src: str, default: Any, lo: int) -> int:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise DataError(f"{_where(src, key)} = {v!r}: must be an integer >= {lo}")
    return v


def _check_value(name: str, v: Any, where: str) -> float:
    """``v`` checked against the plausible range of ``name``; a DataError naming ``where``
    (the file and the key) otherwise."""
    try:
        return check_range(name, v, option=f"{where} =")
    except OptionError as e:
        raise DataError(str(e)) from None


def _axis(name: str, v: Any, src: str) -> Axis:
    where = _where(src, f"sweep.{name}")
    if name not in PARAMETERS:
        raise DataError(f"{where}: unknown parameter; sweep one of {', '.join(PARAMETERS)}")
    if isinstance(v, list):
        if not v:
            raise DataError(f"{where}: an empty list; give at least one value")
        vals = tuple(_check_value(name, x, f"{where}[{i}]") for i, x in enumerate(v))
        return Axis(name, values=vals)
    if isinstance(v, Mapping):
        extra = set(v) - {"from", "to", "n", "scale"}
        if extra or "from" not in v or "to" not in v:
            raise DataError(f"{where}: a range is {{from = ..., to = ..., n = ...}} (optional scale = "
                            f"\"linear\"|\"log\"); got keys {sorted(v)}")
        lo = _check_value(name, v["from"], f"{where}.from")
        hi = _check_value(name, v["to"], f"{where}.to")
        if not hi > lo:
            raise DataError(f"{where}: to = {hi:g} must be above from = {lo:g}")
        n = v.get("n")
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 2):
            raise DataError(f"{where}.n = {n!r}: must be an integer >= 2")
        scale = v.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise DataError(f"{where}.scale = {scale!r}: use \"linear\" or \"log\"")
        if scale == "log" and lo <= 0:
            raise DataError(f"{where}: a log range needs from > 0, got {lo:g}")
        return Axis(name, low=lo, high=hi, n=n, scale=scale)
    raise DataError(f"{where} = {v!r}: give a list of values or a range {{from, to, n}}")


def _resolve(base: Path, v: Any, where: str) -> Path:
    if not isinstance(v, str) or not v:
        raise DataError(f"{where} = {v!r}: must be a file path (relative to the study file)")
    p = Path(v)
    p = p if p.is_absolute() else (base / p)
    if not p.is_file():
        raise DataError(f"{where} = {v!r}: no such file ({p})")
    return p.resolve()


def read_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises
    ------
    DataError
        A missing file, bad TOML, an unknown key, a value out of its range; one line naming
        the file, the key and the rule.
    """
    p = Path(path)
    src = str(path)
    try:
        raw_bytes = p.read_bytes()
    except FileNotFoundError:
        raise DataError(f"{src}: no such study file") from None
    except OSError as e:
        raise DataError(f"{src}: cannot read the study file ({e.strerror})") from None
    try:
        raw = tomllib.loads(raw_bytes.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"{src}: not a valid TOML study file ({e})") from None
    return parse_study(raw, p, raw_bytes)


def parse_study(raw: Mapping[str, Any], path: Path, raw_bytes: bytes = b"") -> Study:
    """:func:`read_study` of an already parsed TOML document ``raw`` of the file ``path``."""
    from ..architectures.registry import names

    src = str(path)
    base = path.resolve().parent
    unknown = sorted(set(raw) - set(_TOP))
    if unknown:
        raise DataError(f"{src}: unknown key(s) {', '.join(unknown)}; a study has {', '.join(_TOP)}")
    archs = raw.get("architectures", list(names()))
    if not isinstance(archs, list) or not archs or any(a not in names() for a in archs) or len(set(archs)) < len(archs):
        raise DataError(f"{_where(src, 'architectures')} = {archs!r}: give distinct names among {', '.join(names())}")
    exps = raw.get("experiments")
    if not isinstance(exps, list) or not exps:
        raise DataError(f"{_where(src, 'experiments')}: give a list of experiments among {', '.join(EXPERIMENTS)}")
    kinds: list[str] = []
    for e in exps:
        if e not in EXPERIMENTS:
            raise DataError(f"{_where(src, 'experiments')}: {e!r} unknown; use {', '.join(EXPERIMENTS)}")
        for k in (("collision_inside", "collision_outside") if e == "collision" else (e,)):
            if k in kinds:
                raise DataError(f"{_where(src, 'experiments')}: {e!r} given twice")
            kinds.append(k)
    reps = _int(raw, "repetitions", src, 1, 1)
    seed = _int(raw, "seed", src, 0, 0)
    design = raw.get("design", "grid")
    if design not in ("grid", "lhs"):
        raise DataError(f"{_where(src, 'design')} = {design!r}: use \"grid\" (full factorial) or \"lhs\" (Latin hypercube)")
    samples = None
    if design == "lhs":
        samples = _int(raw, "samples", src, None, 1) if "samples" in raw else None
        if samples is None:
            raise DataError(f"{_where(src, 'samples')}: design = \"lhs\" needs samples = N (points to draw)")
    elif "samples" in raw:
        raise DataError(f"{_where(src, 'samples')}: only for design = \"lhs\"")
    axis = raw.get("axis", "x")
    if not isinstance(axis, str):
        raise DataError(f"{_where(src, 'axis')} = {axis!r}: an axis name of the plant, e.g. \"x\"")
    quick = raw.get("quick", False)
    if not isinstance(quick, bool):
        raise DataError(f"{_where(src, 'quick')} = {quick!r}: true or false")
    timeout = raw.get("timeout")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                                or not math.isfinite(timeout) or not 0 < timeout <= 3600):
        raise DataError(f"{_where(src, 'timeout')} = {timeout!r}: time limit of an assembly part in s, in (0, 3600]")
    sweep_raw = raw.get("sweep", {})
    if not isinstance(sweep_raw, Mapping):
        raise DataError(f"{_where(src, 'sweep')}: must be a table of parameter = values")
    sweep = tuple(_axis(k, v, src) for k, v in sweep_raw.items())
    if design == "grid":
        for a in sweep:
            a.grid()
    fixed_raw = raw.get("fixed", {})
    if not isinstance(fixed_raw, Mapping):
        raise DataError(f"{_where(src, 'fixed')}: must be a table of parameter = value")
    fixed: dict[str, float] = {}
    for k, v in fixed_raw.items():
        if k not in PARAMETERS:
            raise DataError(f"{_where(src, f'fixed.{k}')}: unknown parameter; use one of {', '.join(PARAMETERS)}")
        if k in sweep_raw:
            raise DataError(f"{_where(src, f'fixed.{k}')}: also swept; give it in one of [sweep] and [fixed]")
        fixed[k] = _check_value(k, v, _where(src, f"fixed.{k}"))
    if not any(k in TASKS for k in kinds):
        only = [n for n in list(sweep_raw) + list(fixed) if PARAMETERS[n][1] == "assembly"]
        if only:
            raise DataError(f"{src}: {', '.join(only)} only change the assembly tasks, and the study runs none")
    gains_raw = raw.get("gains", {})
    if not isinstance(gains_raw, Mapping):
        raise DataError(f"{_where(src, 'gains')}: must be a table of architecture = \"GAINS.json\"")
    gains: dict[str, Path] = {}
    for a, f in gains_raw.items():
        if a not in archs:
            raise DataError(f"{_where(src, f'gains.{a}')}: not one of the study's architectures ({', '.join(archs)})")
        gains[a] = _resolve(base, f, _where(src, f"gains.{a}"))
    mc = None
    if "monte_carlo" in raw:
        m = raw["monte_carlo"]
        if not isinstance(m, Mapping):
            raise DataError(f"{_where(src, 'monte_carlo')}: must be a table")
        extra = sorted(set(m) - {"source", "identify", "draws", "gains"})
        if extra:
            raise DataError(f"{_where(src, 'monte_carlo')}: unknown key(s) {', '.join(extra)}; "
                            f"use source, identify, draws, gains")
        if m.get("source") not in MC_SOURCES:
            raise DataError(f"{_where(src, 'monte_carlo.source')} = {m.get('source')!r}: use \"estimation\" (each "
                            f"fit's param_cov) or \"workspace\" (the spread over positions)")
        g = m.get("gains", "fixed")
        if g not in ("fixed", "retune"):
            raise DataError(f"{_where(src, 'monte_carlo.gains')} = {g!r}: use \"fixed\" (how robust is this design) "
                            f"or \"retune\" (how reproducible is the tuning)")
        if g == "retune" and gains:
            raise DataError(f"{_where(src, 'gains')}: monte_carlo.gains = \"retune\" tunes every draw; "
                            f"drop the [gains] table or use gains = \"fixed\"")
        mc = MonteCarlo(source=m["source"], identify=_resolve(base, m.get("identify"), _where(src, "monte_carlo.identify")),
                        draws=_int(m, "draws", src + " monte_carlo", None, 1),
                        gains=g)
        if "plant" in raw:
            raise DataError(f"{_where(src, 'plant')}: a Monte Carlo study takes its nominal plant from "
                            f"monte_carlo.identify; drop plant")
        plant = None
    else:
        if "plant" not in raw:
            raise DataError(f"{_where(src, 'plant')}: missing; give the plant JSON (relative to the study file)")
        plant = _resolve(base, raw["plant"], _where(src, "plant"))
    name = raw.get("name", path.stem)
    desc = raw.get("description", "")
    if not isinstance(name, str) or not isinstance(desc, str):
        raise DataError(f"{src}: name and description must be strings")
    h = hashlib.sha256(raw_bytes)
    for f in ([plant] if plant else []) + [gains[a] for a in sorted(gains)] + ([mc.identify] if mc else []):
        h.update(f.read_bytes())
    return Study(path=path, name=name, description=desc, plant=plant, architectures=tuple(archs),
                 kinds=tuple(kinds), repetitions=reps, seed=seed, design=design, samples=samples, axis=axis,
                 quick=quick, timeout=None if timeout is None else float(timeout), gains=gains, sweep=sweep,
                 fixed=fixed, monte_carlo=mc, digest=h.hexdigest())


def units() -> Mapping[str, str]:
    """Unit of every parameter (for labels)."""
    return {k: RANGES[k][2] for k in PARAMETERS}


def describe_points(study: Study, points: Sequence[Mapping[str, Any]]) -> str:
    """``"24 points (grid friction x spiral_speed) x 50 repetitions x 3 architectures x 3 experiments"``."""
    what = f"{study.design} {' x '.join(a.name for a in study.sweep)}" if study.sweep else "no sweep"
    mc = f", Monte Carlo {study.monte_carlo.source} {study.monte_carlo.draws} draws + nominal" if study.monte_carlo else ""
    return (f"{len(points)} points ({what}{mc}) x {study.repetitions} repetitions x {len(study.architectures)} "
            f"architectures x {len(study.kinds)} experiments")
