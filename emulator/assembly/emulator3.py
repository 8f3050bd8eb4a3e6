"""Three-axis emulator: x, y and z of a macro-micro manipulator coupled through the contact
with a part (:class:`ThreeAxisEmulator`; ``docs/experiments.md``, "Assembly tasks").

Every axis is the single-axis model of :mod:`mmtool.emulator.plant` (macro velocity loop,
micro active velocity loop, passive mass on the flexure; state ``[v_M, a_M, x_M, v_a, a_a,
x_a, x_p, v_p]``), with its own plant (``AxisPlant`` of the plant JSON), its own robot
interface (``AxisPlant.robot``, or the ``EmulatorConfig`` override, exactly as
:class:`~mmtool.emulator.plant.AxisEmulator` resolves it) and its own controller (the
architecture's discrete controller with that axis's gains).  The axes are coupled only
through the contact (z is the part's normal, +z down into the part):

- **normal contact**: the part's supporting surface under the tool (:meth:`Part.contact`)
  is a one-sided spring of z's ``k_env``, ``F_z = k_env,z (Z - support)`` while positive;
- **Coulomb friction** on x and y while ``F_z > 0``, coefficient ``mu``, as an
  elasto-plastic (reset-integrator) contact: the tip is tied to an anchor point by a
  tangential spring of the lateral axis's ``k_env``; the anchor stays (stick) while the
  tangential spring force is within ``mu F_z`` and is moved along so that the force is
  exactly ``mu F_z`` when it would exceed it (slip; isotropic in x-y).  Stick therefore
  holds whenever the tangential force needed is below ``mu F_z``, the friction force is
  continuous in time, and there is no velocity sign function to chatter;
- **chamfers** push the tool towards the opening's axis with the normal force (45 deg);
- **walls** of the openings the tool is in push back with the lateral axis's ``k_env``
  times the penetration: a spring anchored at the wall point nearest to the tool (in the
  exactly discretized step, like the tangential friction spring; both at once give 2 k_env).

Numerics: each axis and mode (contact spring on/off times micro end stop free / at
``-rom_m`` / at ``+rom_m``) is discretized exactly (matrix exponential with the commands,
the springs' anchors and the chamfer's lateral force held over the integration step), the
three axes are advanced by one stacked block-diagonal product per step, and the contact
state, the friction anchor, the chamfer and wall forces are updated at the end of every
step (not located within it, unlike the single-axis emulator: a contact change is resolved
to one integration step).  End stops are inelastic as in the single-axis emulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
from scipy.linalg import expm

from ...architectures.discrete import discretize
from ...architectures.registry import check_gains, get
from ...errors import DataError, OptionError, UnstableError
from ...models import AxisPlant
from ..plant import DIVERGENCE_POSITION_M, DIVERGENCE_VELOCITY_M_PER_S, AxisEmulator, EmulatorConfig, State
from ._kernel import run_kernel
from .geometry import Part

__all__ = ["AXES", "DEFAULT_FRICTION", "Spiral", "AssemblyRecord", "ThreeAxisEmulator", "check_friction"]

#: The emulated axes, in state order; z is the part's normal (+ down into the part).
AXES = ("x", "y", "z")
#: Default Coulomb friction coefficient peg/part (dry steel on steel or aluminium, handbook
#: values 0.2-0.6 for static friction; docs/experiments.md).
DEFAULT_FRICTION = 0.3

_VM, _AM, _XM, _VA, _AA, _XA, _XP, _VP = range(8)


def check_friction(mu: Any) -> float:
    """``mu`` as a float if it is a finite coefficient >= 0, else a one-line DataError."""
    if isinstance(mu, bool) or not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu >= 0):
        raise DataError(f"friction coefficient mu = {mu!r}: must be a finite number >= 0 "
                        f"(default {DEFAULT_FRICTION}); give e.g. --friction 0.3")
    return float(mu)


@dataclass(frozen=True)
class Spiral:
    """Archimedean spiral search ``r = pitch theta / (2 pi)`` at path speed ``speed``, out to
    ``r_max`` and back along itself, repeatedly.

    ``theta(t) = sqrt(4 pi speed t / pitch)`` (arc length ``~ pitch theta^2 / (4 pi)``), so
    ``r(t) = sqrt(pitch speed t / pi)``; it reaches ``r_max`` after ``T = pi r_max^2 / (pitch
    speed)`` and then runs back to the centre in another ``T`` (time folded, ``t -> 2T - t``).
    ``r_max`` keeps the search inside the micro's range of motion: beyond it ``xp_des`` cannot
    be reached and a loop that re-centres the micro by the macro would chase it.

    Parameters
    ----------
    pitch : float
        Distance between turns [m].
    speed : float
        Path speed [m/s] (asymptotic).
    r_max : float
        Largest radius [m].
    """

    pitch: float
    speed: float
    r_max: float = 2e-3

    def __post_init__(self) -> None:
        for n, v, u in (("pitch", self.pitch, "m"), ("speed", self.speed, "m/s"), ("r_max", self.r_max, "m")):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"spiral search {n}: must be > 0 {u}, got {v!r}")

    @property
    def period(self) -> float:
        """Time out to ``r_max`` [s]."""
        return math.pi * self.r_max ** 2 / (self.pitch * self.speed)

    def at(self, t: float) -> tuple[float, float]:
        """Lateral offset [m] at ``t`` [s] after the start of the search."""
        T = self.period
        tt = max(t, 0.0)
        tf = tt - 2.0 * T * math.floor(tt / (2.0 * T))
        if tf > T:
            tf = 2.0 * T - tf
        th = math.sqrt(4.0 * math.pi * self.speed * tf / self.pitch)
        r = self.pitch * th / (2.0 * math.pi)
        return r * math.cos(th), r * math.sin(th)

    def to_dict(self) -> dict[str, float]:
        return {"pitch": self.pitch, "speed": self.speed, "r_max": self.r_max}


@dataclass(frozen=True)
class AssemblyRecord:
    """One three-axis run, sampled at the controller instants.

    Attributes
    ----------
    t : ndarray
        Sample instants [s], shape (N,).
    tip : ndarray
        Tool-tip position ``(X, Y, Z)`` [m], shape (N, 3): lateral from the start of the
        search, ``Z`` depth below the part's top (+ down).
    force : ndarray
        True contact force per axis ``(F_x, F_y, F_z)`` [N] (what the tool exerts on the part;
        the sensor reads it plus noise), shape (N, 3).
    flange : ndarray
        Robot (flange) position per axis [m], shape (N, 3).
    xp : ndarray
        Passive side relative to the flange per axis [m], shape (N, 3).
    t_engage, t_insert : float or None
        When the search stopped (tip ``part.engage_depth`` deep) and when the tool was
        inserted (``part.total_depth``) [s]; ``None``: not within the run.
    snaps : tuple of float
        Instants at which clip stages gave way [s].
    """

    t: np.ndarray
    tip: np.ndarray
    force: np.ndarray
    flange: np.ndarray
    xp: np.ndarray
    t_engage: float | None
    t_insert: float | None
    snaps: tuple[float, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def inserted(self) -> bool:
        return self.t_insert is not None

    def to_dict(self) -> dict[str, Any]:
        """Summary (no arrays)."""
        return {"n_samples": int(self.t.size), "t_engage": self.t_engage, "t_insert": self.t_insert,
                "inserted": self.inserted, "snaps": list(self.snaps), "meta": dict(self.meta)}


class _Axis:
    """One axis: its resolved emulator options and exact step matrices (8 x 12) per mode."""

    def __init__(self, plant: AxisPlant, config: EmulatorConfig):
        emu = AxisEmulator(plant, config)  # resolves the robot interface of the plant
        self.emu = emu
        # two contact springs at once (friction's tangential spring and a wall): 2 k_env
        self.emu2 = AxisEmulator(replace(plant, env=replace(plant.env, k_env=2.0 * plant.env.k_env)), config)
        self.plant = plant
        self.config = emu.config
        self.R = emu.config.robot_steps
        self.D = emu.config.delay_steps
        self.h = emu.config.h
        self._K: dict[tuple[bool, int], np.ndarray] = {}

    def K(self, springs: int, stop: int) -> np.ndarray:
        """Step matrix with ``springs`` (0, 1, 2) contact springs of ``k_env`` and end stop ``stop``."""
        key = (springs, stop)
        K = self._K.get(key)
        if K is None:
            A, B = (self.emu2 if springs == 2 else self.emu)._continuous(springs > 0, stop)
            M = np.zeros((12, 12))
            M[:8, :8] = A
            M[:8, 8:11] = B
            M[_VP, 11] = 1.0 / self.plant.flexure.m  # external force on the passive mass [N]
            K = expm(M * self.h)[:8, :]
            self._K[key] = K
        return K


class ThreeAxisEmulator:
    """x, y and z axes coupled through the contact with a part (see the module docstring).

    Parameters
    ----------
    plants : mapping
        ``AxisPlant`` per axis ``"x"``, ``"y"``, ``"z"``.
    config : EmulatorConfig, optional
        Controller rate, sensor noise (``noise_F``, ``noise_xp``: the controllers read the force
        and the passive-side position), limits and the robot-interface override (applied to
        every axis; by default each axis takes its plant's ``robot``).
    mu : float
        Coulomb friction coefficient between tool and part, >= 0.
    """

    def __init__(self, plants: Mapping[str, AxisPlant], config: EmulatorConfig | None = None, *,
                 mu: float = DEFAULT_FRICTION):
        missing = [a for a in AXES if a not in plants]
        if missing:
            raise OptionError(f"three-axis emulator: the plant has no axis {', '.join(missing)} (have: "
                              f"{', '.join(plants)}); the assembly tasks need x, y and z")
        cfg = config if config is not None else EmulatorConfig()
        self.mu = check_friction(mu)
        self.axes = [_Axis(plants[a], cfg) for a in AXES]
        hs = {ax.h for ax in self.axes}
        if len(hs) != 1:
            raise OptionError("three-axis emulator: all axes need the same integration step")
        self.config = cfg
        self.substeps = cfg.substeps
        self._Kall = np.array([[[ax.K(c, st) for st in (-1, 0, 1)] for c in (0, 1, 2)] for ax in self.axes])

    @staticmethod
    def _blocks(spec, g, dt):
        """The discrete controllers of the three axes as coefficient arrays for the kernel."""
        sig = {"e_F": 0, "xp_des - xp": 1, "xp - xp_des": 2}
        rows = []
        for i, a in enumerate(AXES):
            dc = discretize(spec, g[a], 1.0 / dt, source="assembly controller rate")
            for blk in dc.blocks:
                if blk.input not in sig:
                    raise OptionError(f"assembly: block {blk.name!r} reads {blk.input!r}, which the "
                                      f"three-axis emulator does not provide")
                rows.append((i, sig[blk.input], 0 if blk.output == "u_M" else 1, blk.b, blk.a))
        order = max(len(r[4]) for r in rows)
        nb = len(rows)
        b = np.zeros((nb, order))
        a = np.zeros((nb, order))
        off = np.zeros(nb, dtype=np.int64)
        nn = np.zeros(nb, dtype=np.int64)
        tot = 0
        for j, r in enumerate(rows):
            b[j, :len(r[3])] = r[3]
            a[j, :len(r[4])] = r[4]
            nn[j] = len(r[4]) - 1
            off[j] = tot
            tot += nn[j]
        return (np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows], dtype=np.int64),
                np.array([r[2] for r in rows], dtype=np.int64), nn, b, a, off, max(tot, 1))

    def pressing_state(self, F_z: float) -> tuple[dict[str, State], float]:
        """Start state pressing on the part's top with ``F_z`` [N]: z at rest with ``xp = 0``
        (active side at ``F_z / k``), x and y at rest at 0.  Returns the states and the
        absolute z position of the part's top [m]."""
        pz = self.axes[2].plant
        k, ke = pz.flexure.k, pz.env.k_env
        if not ke > 0:
            raise DataError("assembly: the z axis needs an environment stiffness k_env > 0 in the plant")
        xa = F_z / k
        if abs(xa) >= pz.rom_m:
            raise OptionError(f"assembly: a preload of {F_z:g} N needs the z active side at "
                              f"{xa * 1e3:.3g} mm, outside its range of motion +-{pz.rom_m * 1e3:g} mm")
        return ({"x": State(xp=0.0), "y": State(xp=0.0), "z": State(xa=xa, xp=0.0)}, -F_z / ke)

    def run(self, arch: str, gains: Mapping[str, Mapping[str, Any]], part: Part, *, duration: float,
            F_des: Mapping[str, float] | None = None, search: Spiral | None = None,
            initial: Mapping[str, State] | None = None, top: float | None = None,
            seed: int | np.random.Generator | None = 0, stop_at_insert: bool = True) -> AssemblyRecord:
        """Run the assembly closed loop for at most ``duration`` seconds.

        Parameters
        ----------
        arch : str
            Architecture name.
        gains : mapping
            Contract gains per axis ``{"x": {...}, "y": {...}, "z": {...}}``.
        part : Part
            The part geometry.
        duration : float
            Time limit of the run [s].
        F_des : mapping, optional
            Force set-point per axis [N] (default ``x = y = 0``, ``z = 20``).
        search : Spiral, optional
            Lateral search: ``xp_des`` of x and y follows it (architectures with a micro
            position path), or the robot's lateral set-point does (its velocity is added to
            ``u_M``; architectures without one, rb); frozen once the tool is engaged.
        initial, top : optional
            Start states per axis and the absolute z position of the part's top [m]
            (default: :meth:`pressing_state` with ``F_des["z"]``).
        seed : int or Generator
            Sensor-noise seed.
        stop_at_insert : bool
            End the run when the tool is inserted.
        """
        spec = get(arch, source="architecture")
        Fd = {"x": 0.0, "y": 0.0, "z": 20.0}
        if F_des is not None:
            Fd.update({k: float(v) for k, v in F_des.items()})
        g = {}
        for a in AXES:
            if a not in gains:
                raise OptionError(f"assembly: no {spec.name} gains for axis {a!r} (have: "
                                  f"{', '.join(gains) or 'none'}); tune it (mmtool tune --axis {a})")
            g[a] = check_gains(spec.name, gains[a])
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise OptionError(f"assembly run: duration must be > 0 s, got {duration!r}")
        cfg = self.config
        dt = cfg.dt
        S = self.substeps
        n = int(round(duration / dt))
        if initial is None or top is None:
            st0, top0 = self.pressing_state(Fd["z"])
            initial = initial if initial is not None else st0
            top = top if top is not None else top0
        micro_search = any(b.input != "e_F" for b in spec.blocks)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        nF, nxp = cfg.noise_F, cfg.noise_xp
        noise = rng.standard_normal((n, 6)) * np.array([nF, nF, nF, nxp, nxp, nxp]) if (nF or nxp) \
            else np.zeros((n, 6))
        x0 = np.zeros(24)
        for i, a in enumerate(AXES):
            s0 = initial.get(a, State(xp=0.0))
            if s0.xp is None:
                s0 = State(xM=s0.xM, vM=s0.vM, aM=s0.aM, xa=s0.xa, va=s0.va, aa=s0.aa, xp=s0.xa, vp=s0.vp)
            x0[8 * i:8 * i + 8] = s0.vector()
        blocks = self._blocks(spec, g, dt)
        geo = part.arrays()
        log = np.zeros((n, 13))
        ax = self.axes
        logged, k_eng, k_ins, status, s_ax, snaps, nsnap = run_kernel(
            self._Kall, x0, n, dt, S, float(top), np.array([Fd[a] for a in AXES]), noise, *blocks,
            micro_search, search is not None, search.pitch if search else 1.0, search.speed if search else 1.0,
            search.period if search else 1.0,
            *geo, part.engage_depth, part.total_depth,
            np.array([a.plant.env.k_env for a in ax]), np.array([a.plant.rom_m for a in ax]),
            np.array([a.plant.v_max if cfg.velocity_limit else math.inf for a in ax]), float(cfg.macro_v_max),
            bool(cfg.end_stops), np.array([a.R for a in ax], dtype=np.int64), np.array([a.D for a in ax], dtype=np.int64),
            self.mu, bool(stop_at_insert), DIVERGENCE_POSITION_M, DIVERGENCE_VELOCITY_M_PER_S, log)
        if status != 0:
            t = (logged - 1) * dt
            what = (f"axis {AXES[s_ax]}: a state exceeds the physical bound (+-{DIVERGENCE_POSITION_M:g} m, "
                    f"+-{DIVERGENCE_VELOCITY_M_PER_S:g} m/s)" if status == 1 else
                    f"axis {AXES[s_ax]}: the controller returned non-finite commands")
            err = UnstableError(f"assembly ({spec.name}): the closed loop diverged at t = {t:.4g} s: {what}; "
                                f"retune {spec.name} (mmtool tune --arch {spec.name} --axis {AXES[s_ax]}) or "
                                f"check the gain signs")
            err.t, err.detail = t, what
            raise err
        arr = log[:logged]
        t_eng = None if k_eng < 0 else k_eng * dt
        t_ins = None if k_ins < 0 else k_ins * dt
        snaps = [float(v) * dt for v in snaps[:nsnap]]
        meta = {"arch": spec.name, "part": part.to_dict(), "mu": self.mu,
                "F_des": dict(Fd), "search": None if search is None else search.to_dict(),
                "search_by": "micro xp_des" if micro_search else "robot set-point",
                "robot": {a: {"period_s": ax.R * ax.h, "delay_s": ax.D * ax.h} for a, ax in zip(AXES, self.axes)}}
        return AssemblyRecord(t=arr[:, 0], tip=arr[:, 1:4], force=arr[:, 4:7], flange=arr[:, 7:10],
                              xp=arr[:, 10:13], t_engage=t_eng, t_insert=t_ins, snaps=tuple(snaps), meta=meta)
