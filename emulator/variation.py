"""What a lab does not know, applied to a plant and the emulator options: a payload, a factor on
the contact stiffness, a factor on the sensor noise, and robot periods and latencies snapped to
the emulator's grid (``docs/experiments.md``, "Studies").

One home for these variations: ``mmtool experiment`` (``--payload``, ``--k-env-factor``,
``--noise-scale``) and ``mmtool study`` (its sweeps) both call them.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ..errors import OptionError
from ..limits import OPTIONS
from ..models import Environment, Flexure, Plant
from .plant import EmulatorConfig

__all__ = ["NOISE_FIELDS", "RANGES", "check_range", "with_payload", "with_k_env_factor", "with_noise_scale",
           "snap_to_period"]

#: The sensor-noise options of :class:`EmulatorConfig` that ``noise_scale`` multiplies.
NOISE_FIELDS = ("noise_F", "noise_xp", "noise_xa", "noise_xM", "noise_vM", "noise_va")


#: Ranges of the variations ``(low, high, unit, hint)``, SI units, both ends included (a value
#: outside is refused: most likely a unit slip, e.g. 5 for 5 mm/s).  The numbers are those of
#: the one table of plausible ranges (:data:`mmtool.limits.OPTIONS`, docs/errors.md), by flag.
_HINTS = {
    "spiral_speed": ("--spiral-speed", "in m/s: 5 mm/s is 0.005"),
    "spiral_pitch": ("--spiral-pitch", "in m: 0.5 mm is 0.0005"),
    "pose_radius": ("--pose-radius", "in m: 1.5 mm is 0.0015"),
    "payload": ("--payload", "added to the passive side's mass, e.g. 0.5"),
    "noise_scale": ("--noise-scale", "a factor on the default sensor noise, e.g. 2"),
    "k_env_factor": ("--k-env-factor", "a factor on every axis's k_env, e.g. 0.5"),
    "friction": ("--friction", "a Coulomb coefficient, e.g. 0.3"),
    "robot_period": ("--robot-period", "e.g. 0.008 (a 125 Hz interface)"),
    "robot_delay": ("--robot-delay", "e.g. 0.004"),
}
RANGES = {name: (OPTIONS[flag].lo, OPTIONS[flag].hi, "" if OPTIONS[flag].unit == "-" else OPTIONS[flag].unit, hint)
          for name, (flag, hint) in _HINTS.items()}


def check_range(name: str, v: Any, *, option: str | None = None) -> float:
    """``v`` as a float if it is finite and inside :data:`RANGES` ``[name]``, else a one-line
    OptionError naming ``option`` (default ``name``), the range and the hint."""
    lo, hi, unit, hint = RANGES[name]
    label = option or name
    u = f" {unit}" if unit else ""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise OptionError(f"{label} {v!r}: must be in [{lo:g}, {hi:g}]{u} ({hint})")
    return float(v)


def _finite(name: str, v: Any, *, positive: bool, unit: str, example: str) -> float:
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if positive else v >= 0)
    if not ok:
        raise OptionError(f"{name} {v!r}: must be a finite number {'> 0' if positive else '>= 0'}"
                          f"{' ' + unit if unit else ''}, e.g. {example}")
    return float(v)


def with_payload(plant: Plant, mass: float) -> Plant:
    """``plant`` with ``mass`` [kg] added to the passive side of every axis (nominal flexure and
    every variant): a part held by the end-effector moves with it.  ``mass = 0``: unchanged."""
    m = _finite("payload", mass, positive=False, unit="kg", example="0.5")
    if m == 0.0:
        return plant

    def add(f: Flexure) -> Flexure:
        return replace(f, m=f.m + m)

    return replace(plant, axes={k: replace(a, flexure=add(a.flexure),
                                           flexure_variants={n: add(f) for n, f in a.flexure_variants.items()})
                                for k, a in plant.axes.items()})


def with_k_env_factor(plant: Plant, factor: float) -> Plant:
    """``plant`` with every axis's contact stiffness ``k_env`` multiplied by ``factor`` (> 0)."""
    f = _finite("k_env factor", factor, positive=True, unit="", example="0.5 or 2")
    if f == 1.0:
        return plant
    return replace(plant, axes={k: replace(a, env=Environment(a.env.k_env * f)) for k, a in plant.axes.items()})


def with_noise_scale(config: EmulatorConfig, factor: float) -> EmulatorConfig:
    """``config`` with every sensor-noise standard deviation multiplied by ``factor`` (>= 0;
    1: the experiments' defaults 0.05 N force and 1 um position noise)."""
    f = _finite("noise scale", factor, positive=False, unit="", example="2 (twice the default noise)")
    return replace(config, **{n: getattr(config, n) * f for n in NOISE_FIELDS})


def snap_to_period(name: str, value: float, dt: float, *, minimum: int) -> tuple[float, int]:
    """``value`` [s] rounded to whole controller periods ``dt`` [s], at least ``minimum`` of them.

    The emulator represents the robot's period and latency only as whole controller periods;
    a study records both the asked and the snapped value.

    Returns
    -------
    snapped : float
        ``n * dt`` [s].
    n : int
        Whole periods.
    """
    v = _finite(name, value, positive=minimum > 0, unit="s", example=f"{max(minimum, 1) * dt:g}")
    n = max(minimum, int(math.floor(v / dt + 0.5)))
    return n * dt, n
