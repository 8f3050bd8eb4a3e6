"""What every emulated experiment shares: emulator options, metric settings, summaries,
noise seeds, the in-contact start state, the guarded emulator run and the decimated traces.

The metric definitions (thresholds, bands, windows) are in ``docs/experiments.md`` and in
:class:`MetricSettings`; they are applied identically to every architecture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ...errors import OptionError, UnstableError
from ...models import AxisPlant
from ..plant import AxisEmulator, EmulatorConfig, State

__all__ = ["DEFAULT_CONFIG", "TRACE_EVERY", "MetricSettings", "Summary", "noise_seeds", "check_positive",
           "in_contact_state", "decimated_trace", "run_checked"]

#: Emulator options used by the experiments unless given: 1 kHz controller, force sensor
#: noise 0.05 N, micro position sensor noise 1 um (one noise seed per repetition).
DEFAULT_CONFIG = EmulatorConfig(dt=1e-3, noise_F=0.05, noise_xp=1e-6, noise_xa=1e-6)


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds and bands of the metrics (identical for all architectures).

    Parameters
    ----------
    contact_force : float
        Contact is established at the first sample with measured ``F >= contact_force`` [N].
    force_band : float
        Relative band around ``F_des``: the desired force is *reached* at the first sample with
        ``F >= (1 - force_band) F_des``; it is *settled* once ``|F - F_des| <= force_band F_des``
        holds to the end of the run.
    xp_band : float
        The passive side is back at ``xp_des`` once ``|xp - xp_des| <= xp_band * rom_m`` holds to
        the end of the run [fraction of the range of motion].
    """

    contact_force: float = 0.5
    force_band: float = 0.05
    xp_band: float = 0.05

    def __post_init__(self) -> None:
        if not self.contact_force > 0:
            raise OptionError(f"contact_force: must be > 0 N, got {self.contact_force!r}")
        for name in ("force_band", "xp_band"):
            v = getattr(self, name)
            if not 0 < v < 1:
                raise OptionError(f"{name}: must be a fraction in (0, 1), got {v!r}")

    def to_dict(self) -> dict[str, float]:
        return {"contact_force": self.contact_force, "force_band": self.force_band,
                "xp_band": self.xp_band}


@dataclass(frozen=True)
class Summary:
    """Mean and sample standard deviation of one metric over the runs that produced a value."""

    mean: float | None
    std: float | None
    n: int
    n_missing: int

    @classmethod
    def of(cls, values: Sequence[float | None]) -> "Summary":
        v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
        miss = len(values) - v.size
        if v.size == 0:
            return cls(None, None, 0, miss)
        return cls(float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size), miss)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std, "n": self.n, "n_missing": self.n_missing}


def noise_seeds(seed: int, runs: int) -> list[int]:
    """The sensor-noise seeds ``seed, seed + 1, ...`` of ``runs`` repetitions (checked)."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise OptionError(f"runs: need an integer >= 1 repetitions, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"seed: need an integer >= 0, got {seed!r}")
    return [seed + i for i in range(runs)]


def check_positive(name: str, v: float, unit: str) -> float:
    """``v`` as a float if it is a finite number > 0 (in ``unit``), else an OptionError naming ``name``."""
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise OptionError(f"{name}: must be > 0 {unit}, got {v!r}")
    return float(v)


def in_contact_state(plant: AxisPlant, force: float) -> tuple[State, float]:
    """Steady state pressing with ``force`` [N] with the passive side at ``xp = 0``.

    The active side sits at ``xa = force / k`` (flexure preload), the flange at ``xM = 0``
    and the surface at ``-force / k_env``; every architecture is at rest there with
    ``F_des = force`` and ``xp_des = 0`` (all its error signals vanish).

    Returns
    -------
    state : State
    surface : float
        Surface position [m].
    """
    k, ke = plant.flexure.k, plant.env.k_env
    if not ke > 0:
        raise OptionError("in-contact experiments need an environment stiffness k_env > 0 in the plant")
    xa = force / k
    if abs(xa) >= plant.rom_m:
        raise OptionError(f"preload {force:g} N needs the active side at {xa * 1e3:.3g} mm, outside the "
                          f"range of motion +-{plant.rom_m * 1e3:g} mm")
    return State(xM=0.0, xa=xa, xp=0.0), -force / ke


#: Every how many controller samples the stored traces keep one (:func:`decimated_trace`): 2, i.e.
#: 2 ms at the default 1 kHz.  The report draws them as they are; at this rate the drawn force
#: peaks are within 0.5 % of the full-rate record, while every 5th sample cut the impact peak of
#: a stiff collision by over 5 %.
TRACE_EVERY = 2


def decimated_trace(rec, F_des, every: int = TRACE_EVERY, *, has_xp: bool = True) -> dict[str, tuple[float, ...]]:
    """The signals the report draws of one run, every ``every``-th sample.

    Parameters
    ----------
    rec : mmtool.emulator.plant.Recording
        The emulator's record of the run.
    F_des : float or array
        Desired force [N] (a constant or one value per sample).
    every : int
        Keep every ``every``-th sample (from the first).
    has_xp : bool
        False for an architecture that holds the micro: ``xp`` is then left empty (its
        passive-side deflection is not a controlled signal and is not drawn).

    Returns
    -------
    dict
        ``t`` [s], measured ``F`` [N], ``F_des`` [N], measured ``xp`` [m] (empty without
        ``has_xp``), equal lengths.
    """
    sl = slice(None, None, max(1, int(every)))
    Fd = np.broadcast_to(np.asarray(F_des, dtype=float), rec.t.shape)
    return {"t": tuple(rec.t[sl].tolist()), "F": tuple(rec.measured["F"][sl].tolist()),
            "F_des": tuple(Fd[sl].tolist()), "xp": tuple(rec.measured["xp"][sl].tolist()) if has_xp else ()}


def run_checked(emu: AxisEmulator, ctrl, duration: float, *, what: str, arch: str,
                gains: Mapping[str, float], t0: float = 0.0, **kw):
    """``emu.run`` with a divergence reported as one line naming the experiment, the
    architecture, its gains and the time since the start of the experiment ``t0 + t``."""
    try:
        return emu.run(ctrl, duration, **kw)
    except UnstableError as e:
        if not hasattr(e, "t"):
            raise
        g = ", ".join(f"{k}={v:.4g}" for k, v in gains.items())
        raise UnstableError(f"{what}: {arch} with gains {g} diverged at t = {t0 + e.t:.4g} s ({e.detail}); "
                            f"retune {arch} (mmtool tune --arch {arch}) or check the gain signs "
                            f"(e.g. a force gain 1/c_F that is too large)") from None

