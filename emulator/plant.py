"""Fixed-step time-domain emulator of one axis of a macro-micro manipulator.

The emulated axis is built from the surrogate models of :mod:`mmtool.models`
(``docs/models.md``, ``docs/experiments.md``):

- macro velocity loop ``G_M`` (commanded -> actual velocity ``v_M``), robot
  position ``x_M`` its integral;
- micro active velocity loop ``G_mua`` (commanded -> actual ``v_a``), active
  position ``x_a`` (relative to the flange) its integral;
- passive mass ``m`` (incl. payload) on the flexure ``(c, k)``, relative to the
  flange, with a one-sided contact of stiffness ``k_env`` at ``x_surf``::

      m (x_M'' + x_p'') = -k_env (x_M + x_p - x_surf) [in contact]
                          - c (x_p' - x_a') - k (x_p - x_a)

  The force sensor reads ``F = k_env (x_M + x_p - x_surf) >= 0`` in contact, 0 out.

State vector (8): ``[v_M, a_M, x_M, v_a, a_a, x_a, x_p, v_p]``; inputs (3):
``[u_M, u_a, x_surf]`` (the commands after the robot's hold/delay and the micro
velocity limit, and the surface position).

Discretization
--------------
Between events the model is linear and time invariant, so it is discretized
exactly (matrix exponential of the augmented matrix ``[[A, B], [0, 0]]``,
zero-order hold of the commands) for each *mode*: contact on/off times micro
end stop (free, at ``-rom_m``, at ``+rom_m``) -- six modes, computed lazily.

Events are *located*, not stepped over: when a step ends in another contact
state, or with the active side beyond its range of motion, the step is
bisected with exactly discretized sub-steps of ``h / 2**j`` (precomputed for
``j = 0 .. event_bits``), so the switching instant is found to
``h / 2**event_bits`` (1 ns for 1 ms and the default 20 bits), the mode is
switched there and the remainder of the step is integrated exactly in the new
mode.  Contact therefore switches at zero penetration (no energy is created by
the switch; the contact spring is conservative) and cannot chatter within a step.
An end stop is inelastic: at the located instant the active position is set to
``+-rom_m`` and its velocity and acceleration to zero (energy can only be
removed); the active side stays at the stop while the command points outward
and leaves it at the first controller sample whose command points inward.
Events are detected at the end of each integration step, so a contact (or an
end-stop touch) that begins and ends within one step is missed; with the
contact frequencies of these plants (tens of Hz) against a 1 ms step that
needs a grazing touch of well under 1 um.

Timing
------
The controller is called every ``dt`` seconds with the measurement of that
instant and its commands are held (zero-order hold).  The micro takes its
command at once; the robot samples the controller's latest command every
``robot_period`` seconds and applies it ``robot_delay`` seconds later (both
integer multiples of the integration step ``dt / substeps``).

Open-loop runs (:meth:`AxisEmulator.run_open_loop`) are fully vectorized (a
parallel prefix scan of the exact discrete recursion) when no event happens;
otherwise they fall back to the stepping loop, with identical semantics.

The stepping loop runs compiled (:mod:`mmtool.emulator.kernel`, numba) for the open-loop
fallback and for every controller that describes itself as a linear program (the
architectures' discretized blocks, command players), with the same arithmetic as the
Python loop (:meth:`AxisEmulator._loop`), which runs any other controller callable.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Protocol, Sequence

import numpy as np
from scipy.linalg import expm

from ..errors import OptionError, PlantError, UnstableError
from ..io import atomic_write_bytes
from ..models import AxisPlant

__all__ = [
    "EmulatorConfig",
    "Measurement",
    "State",
    "Controller",
    "Recording",
    "AxisEmulator",
    "STATE_NAMES",
    "MEASURED",
    "DIVERGENCE_POSITION_M",
    "DIVERGENCE_VELOCITY_M_PER_S",
]

#: Names of the state vector entries.
STATE_NAMES = ("vM", "aM", "xM", "va", "aa", "xa", "xp", "vp")
#: Measured channels, in the order of :class:`Measurement` (after ``t``).
MEASURED = ("F", "xp", "xa", "xM", "vM", "va")

_VM, _AM, _XM, _VA, _AA, _XA, _XP, _VP = range(8)
_NX = 8
_NU = 3

#: Divergence bounds of a closed-loop run: a state beyond them (or non-finite) means the loop
#: diverged, and :meth:`AxisEmulator.run` raises :class:`~mmtool.errors.UnstableError`.
#: Robot excursion from its start [m] (more than a manipulator travels in a force-control run),
#: active/passive side relative to the flange [m] (far beyond any micro stage's travel), robot
#: velocity [m/s] (beyond industrial robots' TCP speeds).
DIVERGENCE_POSITION_M = 1.0
DIVERGENCE_VELOCITY_M_PER_S = 10.0


class Measurement(NamedTuple):
    """What a lab measures at one controller sample (SI units).

    ``F`` force sensor [N]; ``xp`` passive side relative to the flange [m]
    (micro position sensor); ``xa`` active side relative to the flange [m];
    ``xM`` robot (flange) position [m]; ``vM`` robot velocity [m/s];
    ``va`` micro active velocity [m/s] (servo drive).
    """

    t: float
    F: float
    xp: float
    xa: float
    xM: float
    vM: float
    va: float


class Controller(Protocol):
    """Controller callback: ``controller(t, measurement) -> (u_M, u_a)`` [m/s, m/s].

    Called once per controller sample, in time order, starting at ``t = 0``.
    An optional ``reset()`` method is called before each run.
    """

    def __call__(self, t: float, m: Measurement) -> tuple[float, float]: ...


@dataclass(frozen=True)
class EmulatorConfig:
    """Options of the emulator (all SI units).

    Parameters
    ----------
    dt : float
        Controller sample period [s] (controller rate ``1/dt``).
    substeps : int
        Integration steps per controller period (>= 1); the integration step is
        ``dt / substeps``.
    robot_period : float or None
        The robot takes a new velocity command every ``robot_period`` seconds
        (``None``: every controller sample).  Multiple of the integration step.
    robot_delay : float
        Latency from the robot taking a command to applying it [s]; multiple
        of the integration step.  With both at their defaults (``None``, 0) the emulator
        takes the plant's interface (:attr:`mmtool.models.AxisPlant.robot`) when it
        declares one; other values override it.
    noise_F, noise_xp, noise_xa, noise_xM, noise_vM, noise_va : float
        Standard deviation of white sensor noise on each measured channel
        [N, m, m, m, m/s, m/s].
    lsb_F, lsb_x, lsb_xM, lsb_v : float
        Quantization step of the force sensor [N], the micro position sensor
        (``xp`` and ``xa``) [m], the robot position [m] and the velocity
        channels [m/s]; 0 = no quantization.
    end_stops : bool
        Micro range-of-motion end stops at ``+-rom_m`` on the active side.
    velocity_limit : bool
        Clip the micro command to ``+-v_max``.
    macro_v_max : float
        Clip the robot command to ``+-macro_v_max`` [m/s] (``inf`` = none).
    event_bits : int
        Contact and end-stop instants are located to ``dt / substeps / 2**event_bits``.
    """

    dt: float = 1e-3
    substeps: int = 1
    robot_period: float | None = None
    robot_delay: float = 0.0
    noise_F: float = 0.0
    noise_xp: float = 0.0
    noise_xa: float = 0.0
    noise_xM: float = 0.0
    noise_vM: float = 0.0
    noise_va: float = 0.0
    lsb_F: float = 0.0
    lsb_x: float = 0.0
    lsb_xM: float = 0.0
    lsb_v: float = 0.0
    end_stops: bool = True
    velocity_limit: bool = True
    macro_v_max: float = math.inf
    event_bits: int = 20

    def __post_init__(self) -> None:
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise OptionError(f"emulator option dt: must be a positive sample period in s, got {self.dt!r}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise OptionError(f"emulator option substeps: must be an integer >= 1, got {self.substeps!r}")
        for name in ("noise_F", "noise_xp", "noise_xa", "noise_xM", "noise_vM", "noise_va",
                     "lsb_F", "lsb_x", "lsb_xM", "lsb_v", "robot_delay"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"emulator option {name}: must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.macro_v_max, (int, float)) and self.macro_v_max > 0):
            raise OptionError(f"emulator option macro_v_max: must be > 0 m/s (inf for none), "
                              f"got {self.macro_v_max!r}")
        if self.robot_period is not None and not (
                isinstance(self.robot_period, (int, float)) and math.isfinite(self.robot_period)
                and self.robot_period > 0):
            raise OptionError(f"emulator option robot_period: must be a positive period in s "
                              f"(or None), got {self.robot_period!r}")
        if isinstance(self.event_bits, bool) or not isinstance(self.event_bits, int) \
                or not 4 <= self.event_bits <= 40:
            raise OptionError(f"emulator option event_bits: must be an integer in 4..40, "
                              f"got {self.event_bits!r}")
        self.robot_steps  # validate multiples
        self.delay_steps

    @property
    def h(self) -> float:
        """Integration step [s]."""
        return self.dt / self.substeps

    def _multiple(self, name: str, value: float) -> int:
        n = value / self.h
        r = int(round(n))
        if abs(n - r) > 1e-6 * max(1.0, abs(n)):
            near = max(r, 1 if name == "robot_period" else 0) * self.h
            raise OptionError(f"emulator option {name}: {value:g} s is not a multiple of the "
                              f"integration step dt/substeps = {self.h:g} s; the nearest value the "
                              f"emulator can represent is {near:.6g} s (or raise substeps)")
        return r

    @property
    def robot_steps(self) -> int:
        """Robot command period in integration steps."""
        if self.robot_period is None:
            return self.substeps
        r = self._multiple("robot_period", self.robot_period)
        if r < 1:
            raise OptionError(f"emulator option robot_period: {self.robot_period:g} s is shorter "
                              f"than the integration step {self.h:g} s")
        return r

    @property
    def delay_steps(self) -> int:
        """Robot delay in integration steps."""
        return self._multiple("robot_delay", self.robot_delay)

    def to_dict(self) -> dict[str, Any]:
        """The options by name (``EmulatorConfig(**d)`` rebuilds them); no clip is
        ``macro_v_max = inf``, written as JSON ``null`` and read back by :mod:`mmtool.contract`."""
        return asdict(self)


@dataclass(frozen=True)
class State:
    """Initial state of the axis (positions relative to the flange except ``xM``) [m, m/s, m/s^2].

    ``xp=None`` places the passive side at static equilibrium (see
    :meth:`AxisEmulator.rest_state`).
    """

    xM: float = 0.0
    vM: float = 0.0
    aM: float = 0.0
    xa: float = 0.0
    va: float = 0.0
    aa: float = 0.0
    xp: float | None = None
    vp: float = 0.0

    def vector(self) -> np.ndarray:
        if self.xp is None:
            raise ValueError("State.xp is None; use AxisEmulator.rest_state")
        return np.array([self.vM, self.aM, self.xM, self.va, self.aa, self.xa, self.xp, self.vp],
                        dtype=float)


@dataclass(frozen=True)
class Recording:
    """One emulated run, sampled at the controller instants ``t``.

    Attributes
    ----------
    t : ndarray
        Controller sample instants [s], shape (N,).
    measured : mapping
        What the controller saw (noise and quantization included): ``F`` [N],
        ``xp``, ``xa``, ``xM`` [m], ``vM``, ``va`` [m/s].
    commands : mapping
        ``u_M``, ``u_a``: the controller's velocity commands [m/s];
        ``u_M_applied`` (the robot's command in effect at ``t``, after period,
        delay and limit) and ``u_a_applied`` (after the micro velocity limit).
    true : mapping
        Noise-free states at ``t``: ``F``, ``xM``, ``vM``, ``aM``, ``xa``, ``va``,
        ``aa``, ``xp``, ``vp``, ``contact`` (bool), ``end_stop`` (-1, 0, +1).
    dt : float
        Sample period [s].
    surface : float or None
        Surface position ``x_surf`` [m] (``None``: free air).
    config : EmulatorConfig
    meta : mapping
        Free-form information (seed, axis, plant parameters...).
    """

    t: np.ndarray
    measured: Mapping[str, np.ndarray]
    commands: Mapping[str, np.ndarray]
    true: Mapping[str, np.ndarray]
    dt: float
    surface: float | None
    config: EmulatorConfig
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.size)

    def columns(self) -> dict[str, np.ndarray]:
        """All channels as one flat mapping: ``t``, measured names, commands, ``true_<name>``."""
        d: dict[str, np.ndarray] = {"t": self.t}
        d.update(self.measured)
        d.update(self.commands)
        d.update({f"true_{k}": v for k, v in self.true.items()})
        return d

    def __getitem__(self, name: str) -> np.ndarray:
        cols = self.columns()
        if name not in cols:
            raise KeyError(f"recording has no channel {name!r} (have: {', '.join(cols)})")
        return cols[name]

    def to_csv(self, path: str | Path, *, columns: Sequence[str] | Mapping[str, str] | None = None,
               digits: int = 9) -> Path:
        """Write channels as CSV (gzip-compressed, deterministically, if the name ends ``.gz``).

        Parameters
        ----------
        path : path
            Output file; written atomically (temporary file + rename).
        columns : sequence or mapping, optional
            Channels to write (names of :meth:`columns`), or a mapping
            ``{csv_name: channel}``; default: all.
        digits : int
            Significant digits of every value.
        """
        cols = self.columns()
        if columns is None:
            mapping = {k: k for k in cols}
        elif isinstance(columns, Mapping):
            mapping = dict(columns)
        else:
            mapping = {c: c for c in columns}
        for out, src in mapping.items():
            if src not in cols:
                raise OptionError(f"Recording.to_csv: no channel {src!r} for column {out!r} "
                                  f"(have: {', '.join(cols)})")
        data = {out: np.asarray(cols[src], dtype=float) for out, src in mapping.items()}
        return write_csv(path, data, digits=digits)

    def to_dict(self) -> dict[str, Any]:
        """Summary (no arrays): length, rate, surface, config, meta."""
        return {"n_samples": len(self), "dt": self.dt, "surface": self.surface,
                "config": self.config.to_dict(), "meta": dict(self.meta)}


def format_csv(data: Mapping[str, np.ndarray], *, digits: int = 9) -> bytes:
    """CSV text (header row + one row per sample) of equal-length float columns."""
    names = list(data)
    arrs = [np.asarray(data[n], dtype=float).ravel() for n in names]
    n = arrs[0].size if arrs else 0
    for name, a in zip(names, arrs):
        if a.size != n:
            raise OptionError(f"CSV column {name!r} has {a.size} values, expected {n}")
    row = ",".join([f"%.{int(digits)}g"] * len(arrs))
    body = "\n".join([row % r for r in zip(*[a.tolist() for a in arrs])]) if arrs else ""
    text = ",".join(names) + "\n" + body + ("\n" if n else "")
    return text.encode("ascii")


def write_csv(path: str | Path, data: Mapping[str, np.ndarray], *, digits: int = 9) -> Path:
    """Write float columns as CSV atomically; ``.gz`` names are gzip-compressed with mtime 0
    (byte-identical for identical data)."""
    import gzip

    raw = format_csv(data, digits=digits)
    path = Path(path)
    if path.name.endswith(".gz"):
        raw = gzip.compress(raw, compresslevel=6, mtime=0)
    return atomic_write_bytes(path, raw)


_THREADPOOLS = None


def _one_blas_thread():
    """Context limiting BLAS to one thread: the products here are tiny (n <= 11) and BLAS
    threads only add contention (a 5x slower ``expm`` on a loaded 2-core machine)."""
    global _THREADPOOLS
    from threadpoolctl import ThreadpoolController

    if _THREADPOOLS is None:
        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1, user_api="blas")


class _Mode:
    """Exactly discretized matrices of one mode for steps ``h / 2**j``, ``j = 0..bits``.

    ``K[j]`` is ``expm([[A, B], [0, 0]] h / 2**j)[:n, :]`` (state and held input
    to the next state); the finer levels are computed on first use (an event).
    """

    __slots__ = ("_M", "_h", "_K", "contact", "stop")

    def __init__(self, A: np.ndarray, B: np.ndarray, h: float, bits: int, contact: bool, stop: int):
        n, m = B.shape
        M = np.zeros((n + m, n + m))
        M[:n, :n] = A
        M[:n, n:] = B
        self._M = M
        self._h = h
        self._K: list[np.ndarray | None] = [None] * (bits + 1)
        self.contact = contact
        self.stop = stop

    def level(self, j: int) -> np.ndarray:
        K = self._K[j]
        if K is None:
            n = self._M.shape[0] - _NU
            with _one_blas_thread():
                K = np.ascontiguousarray(expm(self._M * (self._h / 2.0 ** j))[:n, :])
            self._K[j] = K
        return K


class AxisEmulator:
    """Emulator of one axis (see the module docstring for the model and the method).

    Parameters
    ----------
    plant : AxisPlant
        The axis: ``macro``, ``micro_active``, ``flexure`` (the nominal one; use
        ``plant.with_flexure("high")`` for a variant), ``env.k_env``, ``rom_m``, ``v_max``.
    config : EmulatorConfig
        Sample rate, timing, sensors, limits.
    """

    #: Run linear controllers (:class:`~mmtool.emulator.kernel.LinearProgram`) and the stepping
    #: fallback of :meth:`run_open_loop` in the compiled loop (:mod:`mmtool.emulator.kernel`);
    #: False: the Python loop :meth:`_loop`, the reference the compiled one is tested against.
    compiled: bool = True

    def __init__(self, plant: AxisPlant, config: EmulatorConfig | None = None):
        self.plant = plant
        cfg = config if config is not None else EmulatorConfig()
        if cfg.robot_period is None and cfg.robot_delay == 0 and plant.robot is not None:
            # the config's defaults mean "the plant's interface" (docs/experiments.md)
            try:
                cfg = replace(cfg, robot_period=plant.robot.period_s, robot_delay=plant.robot.delay_s)
            except OptionError as e:
                raise PlantError(f"plant robot interface {plant.robot.to_dict()}: "
                                 f"{str(e).replace('emulator option ', '')}") from None
        self.config = cfg
        self._R = self.config.robot_steps
        self._D = self.config.delay_steps
        self._modes: dict[tuple[bool, int], _Mode] = {}
        self._levels: tuple[np.ndarray, np.ndarray] | None = None  # the compiled loop's matrices
        self.A0, self.B0 = self._continuous(False, 0)

    # ------------------------------------------------------------------ model
    def _continuous(self, contact: bool, stop: int) -> tuple[np.ndarray, np.ndarray]:
        p = self.plant
        A = np.zeros((_NX, _NX))
        B = np.zeros((_NX, _NU))
        for (v, a, x, u), lp in (((_VM, _AM, _XM, 0), p.macro), ((_VA, _AA, _XA, 1), p.micro_active)):
            w = lp.wc
            A[v, a] = 1.0
            A[a, v] = -w * w
            A[a, a] = -2.0 * lp.zeta * w
            B[a, u] = lp.K * w * w
            A[x, v] = 1.0
        if stop:
            A[_VA:_XA + 1, :] = 0.0
            B[_VA:_XA + 1, :] = 0.0
        m, c, k = p.flexure.m, p.flexure.c, p.flexure.k
        A[_XP, _VP] = 1.0
        A[_VP, _AM] = -1.0
        A[_VP, _VP] = -c / m
        A[_VP, _VA] = c / m
        A[_VP, _XP] = -k / m
        A[_VP, _XA] = k / m
        if contact:
            ke = p.env.k_env / m
            A[_VP, _XM] -= ke
            A[_VP, _XP] -= ke
            B[_VP, 2] += ke
        return A, B

    def _mode(self, contact: bool, stop: int) -> _Mode:
        key = (bool(contact), int(stop))
        mode = self._modes.get(key)
        if mode is None:
            A, B = self._continuous(*key)
            mode = _Mode(A, B, self.config.h, self.config.event_bits, *key)
            self._modes[key] = mode
        return mode

    def linear_ss(self, *, contact: bool = False):
        """The continuous linear model of one mode as ``control.StateSpace``.

        Inputs ``[u_M, u_a, x_surf]``, outputs the full state ``STATE_NAMES``.
        """
        import control

        A, B = self._continuous(contact, 0)
        return control.ss(A, B, np.eye(_NX), np.zeros((_NX, _NU)))

    def rest_state(self, *, surface: float | None = None, xM: float = 0.0, xa: float = 0.0) -> State:
        """The axis at rest: passive side at static equilibrium with the flexure and the surface.

        In contact (when the flexure alone would penetrate the surface)
        ``k (xp - xa) + k_env (xM + xp - surface) = 0``; otherwise ``xp = xa``.
        """
        xp = xa
        if surface is not None and xM + xp - surface > 0:
            k, ke = self.plant.flexure.k, self.plant.env.k_env
            xp = (k * xa + ke * (surface - xM)) / (k + ke)
        return State(xM=xM, xa=xa, xp=xp)

    def surface_for_preload(self, force: float, *, xM: float = 0.0, xa: float = 0.0) -> float:
        """Surface position at which the axis at rest (``xM``, ``xa``) pushes with ``force`` [N] > 0."""
        if not force > 0:
            raise OptionError(f"surface_for_preload: force must be > 0 N, got {force!r}")
        k, ke = self.plant.flexure.k, self.plant.env.k_env
        if ke <= 0:
            raise OptionError("surface_for_preload: k_env is 0, no preload is possible; "
                              "give the plant an environment stiffness > 0")
        # F = ke * k (xM + xa - surface) / (k + ke)
        return xM + xa - force * (k + ke) / (k * ke)

    # ------------------------------------------------------------------ helpers
    def _initial(self, initial: State | None, surface: float | None) -> tuple[np.ndarray, bool, int]:
        if initial is None:
            initial = self.rest_state(surface=surface)
        elif initial.xp is None:
            initial = State(**{**{f.name: getattr(initial, f.name) for f in fields(State)},
                               "xp": self.rest_state(surface=surface, xM=initial.xM, xa=initial.xa).xp})
        x = initial.vector()
        rom = self.plant.rom_m
        stop = 0
        if self.config.end_stops and abs(x[_XA]) >= rom:
            if abs(x[_XA]) > rom * (1 + 1e-12):
                raise OptionError(f"initial state: xa = {x[_XA]:g} m is outside the range of motion "
                                  f"+-{rom:g} m; start inside it")
            stop = 1 if x[_XA] > 0 else -1
            x[_VA] = x[_AA] = 0.0
        contact = surface is not None and (x[_XM] + x[_XP] - surface) > 0
        return x, contact, stop

    def _noise(self, n: int, seed: int | np.random.Generator | None) -> np.ndarray:
        c = self.config
        std = np.array([c.noise_F, c.noise_xp, c.noise_xa, c.noise_xM, c.noise_vM, c.noise_va])
        if not np.any(std > 0):
            return np.zeros((n, 6))
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        return rng.standard_normal((n, 6)) * std

    def _n_samples(self, duration: float) -> int:
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise OptionError(f"emulator run: duration must be a positive time in s, got {duration!r}")
        n = int(round(duration / self.config.dt))
        if n < 1:
            raise OptionError(f"emulator run: duration {duration:g} s is shorter than one sample "
                              f"dt = {self.config.dt:g} s")
        return n

    # ------------------------------------------------------------------ closed loop
    def run(self, controller: Callable[[float, Measurement], tuple[float, float]], duration: float, *,
            surface: float | None = None, initial: State | None = None,
            seed: int | np.random.Generator | None = 0, meta: Mapping[str, Any] | None = None) -> Recording:
        """Run a closed (or open) loop for ``duration`` seconds.

        Parameters
        ----------
        controller : callable
            ``controller(t, measurement) -> (u_M, u_a)`` [m/s], called every ``dt``.
        duration : float
            Length of the run [s]; ``round(duration / dt)`` samples.
        surface : float, optional
            Surface position ``x_surf`` [m] (absolute, like ``x_M``); ``None`` = free air.
        initial : State, optional
            Initial state (default: at rest at the origin, passive side at equilibrium).
        seed : int or Generator
            Seed of the sensor noise.
        meta : mapping, optional
            Stored in the recording.

        Raises
        ------
        UnstableError
            The loop diverged: a state left the bounds :data:`DIVERGENCE_POSITION_M` /
            :data:`DIVERGENCE_VELOCITY_M_PER_S` or became non-finite (the message gives the
            time and the state).
        """
        n = self._n_samples(duration)
        x0, contact, stop = self._initial(initial, surface)
        noise = self._noise(n, seed)
        if hasattr(controller, "reset"):
            controller.reset()
        program = getattr(controller, "linear_program", None) if self.compiled else None
        program = program(n, self.config.dt) if program is not None else None
        if program is not None:  # its BLAS calls are single-threaded 8 x 11 products
            return self._loop_compiled(program, n, x0, contact, stop, surface, noise, meta)
        with _one_blas_thread():
            return self._loop(controller, n, x0, contact, stop, surface, noise, meta)

    def _loop_compiled(self, program, n, x0, contact, stop, surface, noise, meta) -> Recording:
        """:meth:`_loop` compiled, for a controller given as a
        :class:`~mmtool.emulator.kernel.LinearProgram` (same operations, same results).  The
        emulator's first event is located here by :meth:`_step_with_events`; then the matrices
        of every mode and level are handed to the kernel, which locates the later ones itself."""
        from .kernel import DIVERGED, DONE, EVENT, run_kernel

        cfg = self.config
        p = self.plant
        S, R, D = cfg.substeps, self._R, self._D
        rom = p.rom_m
        vmax = p.v_max if cfg.velocity_limit else math.inf
        has_surf = surface is not None
        xs = float(surface) if has_surf else 0.0
        bits = cfg.event_bits
        if self._levels is None:  # Ls[3 contact + stop + 1, j] = the mode's level j (filled on demand)
            self._levels = (np.zeros((6, bits + 1, _NX, _NX + _NU)), np.zeros((6, bits + 1), dtype=bool))
        Ls, filled = self._levels

        def fill(c: bool, s: int, levels: range) -> None:
            i = 3 * int(c) + s + 1
            for j in levels:
                if not filled[i, j]:
                    Ls[i, j] = self._mode(c, s).level(j)
                    filled[i, j] = True

        def index(md: _Mode) -> int:
            fill(md.contact, md.stop, range(1))
            fill(md.contact, 0, range(1))  # its end-stop release
            return 3 * int(md.contact) + md.stop + 1

        ready = bool(filled.all())
        mode = self._mode(contact, stop)
        ist = np.array([0, 0, index(mode), 0, 0], dtype=np.int64)
        fst = np.zeros(5)
        z = np.zeros(_NX + _NU)
        z[:_NX] = x0
        z[_NX + 2] = xs
        cap = D // R + 4
        qstep = np.zeros(cap, dtype=np.int64)
        qval = np.zeros(cap)
        zc = np.array(program.z0, dtype=float)
        zh = np.empty((n + 1, zc.size))
        states = np.empty((n, _NX))
        flags = np.empty((n, 2), dtype=np.int8)
        meas = np.empty((n, 7))
        cmd = np.empty((n, 4))
        lsb = np.array([cfg.lsb_F, cfg.lsb_x, cfg.lsb_xM, cfg.lsb_v], dtype=float)
        noise = np.ascontiguousarray(noise, dtype=float)
        xM0 = float(x0[_XM])
        while True:
            code = run_kernel(ist, fst, z, Ls, ready, bits, qstep, qval, bool(program.direct), program.refs,
                              program.in_sig, program.in_coef, program.in_nterm, program.blk_in, program.blk_out,
                              program.blk_n, program.blk_off, program.blk_b, program.blk_a, zc, zh, noise,
                              states, flags, meas, cmd, n, S, R, D, float(cfg.dt), float(p.env.k_env),
                              float(rom), float(vmax), float(cfg.macro_v_max), bool(cfg.end_stops), has_surf, xs,
                              lsb, xM0, float(DIVERGENCE_POSITION_M), float(DIVERGENCE_VELOCITY_M_PER_S))
            if code == DONE:
                break
            k = int(ist[0])
            if code == EVENT:
                md = self._mode(bool(ist[2] // 3), int(ist[2] % 3) - 1)
                md = self._step_with_events(z, md, has_surf, xs, cfg.end_stops, rom)
                sub = int(ist[1]) + 1
                ist[0], ist[1] = (k, sub) if sub < S else (k + 1, 0)
                ist[2] = index(md)
                if not ready:  # from now on the kernel locates the events itself
                    for c in (False, True):
                        for st in (-1, 0, 1):
                            fill(c, st, range(bits + 1))
                    ready = True
            elif code == DIVERGED:
                raise self._divergence_error(k * cfg.dt, z[:_NX].tolist(), xM0)
            else:
                uM_cmd, ua_cmd = float(fst[2]), float(fst[3])
                raise OptionError(f"controller returned non-finite commands (u_M={uM_cmd!r}, "
                                  f"u_a={ua_cmd!r}) at t = {k * cfg.dt:g} s; check its gains and references")
        program.done(zh)
        return self._recording(n, states, flags, meas[:, 1:], cmd, surface, meta)

    def _loop(self, controller, n, x0, contact, stop, surface, noise, meta) -> Recording:
        """The stepping loop in Python (about 9 us per controller sample): any controller callable;
        the reference of the compiled loop :meth:`_loop_compiled`."""
        cfg = self.config
        p = self.plant
        S, R, D = cfg.substeps, self._R, self._D
        simple_robot = S == 1 and R == 1 and D == 0
        dt = cfg.dt
        ke = p.env.k_env
        rom = p.rom_m
        vmax = p.v_max if cfg.velocity_limit else math.inf
        vmM = cfg.macro_v_max
        end_stops = cfg.end_stops
        has_surf = surface is not None
        xs = float(surface) if has_surf else 0.0
        lF, lp, lM, lv = cfg.lsb_F, cfg.lsb_x, cfg.lsb_xM, cfg.lsb_v
        noise_l = noise.tolist()
        meas_log: list[tuple] = []
        cmd_log: list[tuple] = []
        state_log: list[list[float]] = []
        mode_log: list[_Mode] = []
        za = np.zeros(_NX + _NU)
        zb = np.zeros(_NX + _NU)
        za[:_NX] = x0
        za[_NX + 2] = zb[_NX + 2] = xs
        xl = za[:_NX].tolist()
        mode = self._mode(contact, stop)
        K0 = mode.level(0)
        queue: deque = deque()
        uM_app = 0.0
        Meas = Measurement
        rnd = round
        dot = np.dot
        IM, IP, IA, IVM, IVA = _XM, _XP, _XA, _VM, _VA
        IU0, IU1 = _NX, _NX + 1
        za_x, zb_x = za[:_NX], zb[:_NX]
        in_contact, check_rom = mode.contact, end_stops and not mode.stop
        xM0 = xl[IM]
        XB, VB = DIVERGENCE_POSITION_M, DIVERGENCE_VELOCITY_M_PER_S
        for k in range(n):
            t = k * dt
            if not (-XB < xl[IM] - xM0 < XB and -VB < xl[IVM] < VB and -XB < xl[IA] < XB
                    and -XB < xl[IP] < XB):
                raise self._divergence_error(t, xl, xM0)
            state_log.append(xl)
            mode_log.append(mode)
            nz = noise_l[k]
            if mode.contact:
                F = ke * (xl[IM] + xl[IP] - xs)
                if F < 0.0:
                    F = 0.0
                mF = F + nz[0]
            else:
                mF = nz[0]
            mp = xl[IP] + nz[1]
            ma = xl[IA] + nz[2]
            mM = xl[IM] + nz[3]
            mvM = xl[IVM] + nz[4]
            mva = xl[IVA] + nz[5]
            if lF:
                mF = rnd(mF / lF) * lF
            if lp:
                mp = rnd(mp / lp) * lp
                ma = rnd(ma / lp) * lp
            if lM:
                mM = rnd(mM / lM) * lM
            if lv:
                mvM = rnd(mvM / lv) * lv
                mva = rnd(mva / lv) * lv
            meas = Meas(t, mF, mp, ma, mM, mvM, mva)
            meas_log.append(meas)
            uM_cmd, ua_cmd = controller(t, meas)
            if not (-1e300 < uM_cmd < 1e300 and -1e300 < ua_cmd < 1e300):
                raise OptionError(f"controller returned non-finite commands (u_M={uM_cmd!r}, "
                                  f"u_a={ua_cmd!r}) at t = {t:g} s; check its gains and references")
            ua = ua_cmd
            if ua > vmax:
                ua = vmax
            elif ua < -vmax:
                ua = -vmax
            uMc = uM_cmd
            if uMc > vmM:
                uMc = vmM
            elif uMc < -vmM:
                uMc = -vmM
            if mode.stop and ua * mode.stop < 0.0:  # command points inward: leave the end stop
                mode = self._mode(mode.contact, 0)
                K0 = mode.level(0)
                in_contact, check_rom = mode.contact, end_stops
            for sub in range(S):
                if simple_robot:
                    uM_app = uMc
                else:
                    step = k * S + sub
                    if step % R == 0:
                        queue.append((step + D, uMc))
                    while queue and queue[0][0] <= step:
                        uM_app = queue.popleft()[1]
                if sub == 0:
                    cmd_log.append((uM_cmd, ua_cmd, uM_app, ua))
                za[IU0] = uM_app
                za[IU1] = ua
                dot(K0, za, out=zb_x)
                xl = zb_x.tolist()
                if (has_surf and ((xl[IM] + xl[IP] - xs > 0.0) is not in_contact)) or (
                        check_rom and (xl[IA] > rom or xl[IA] < -rom)):
                    mode = self._step_with_events(za, mode, has_surf, xs, end_stops, rom)
                    K0 = mode.level(0)
                    in_contact, check_rom = mode.contact, end_stops and not mode.stop
                    zb_x[:] = za_x
                    xl = za_x.tolist()
                za, zb, za_x, zb_x = zb, za, zb_x, za_x
        states = np.array(state_log, dtype=float).reshape(n, _NX)
        flags = np.array([(md.contact, md.stop) for md in mode_log], dtype=np.int8).reshape(n, 2)
        meas_arr = np.array(meas_log, dtype=float).reshape(n, 7)
        cmd_arr = np.array(cmd_log, dtype=float).reshape(n, 4)
        return self._recording(n, states, flags, meas_arr[:, 1:], cmd_arr, surface, meta)

    @staticmethod
    def _divergence_error(t: float, xl: Sequence[float], xM0: float) -> UnstableError:
        """The error of a diverged run: one line naming the time and the state that left its
        physical bound (or became non-finite); ``.t`` [s] and ``.detail`` are kept for callers
        that add context (the experiment, the architecture and its gains)."""
        checks = (("robot position x_M - x_M(0)", xl[_XM] - xM0, DIVERGENCE_POSITION_M, "m"),
                  ("robot velocity v_M", xl[_VM], DIVERGENCE_VELOCITY_M_PER_S, "m/s"),
                  ("active side x_a", xl[_XA], DIVERGENCE_POSITION_M, "m"),
                  ("passive side x_p", xl[_XP], DIVERGENCE_POSITION_M, "m"))
        what = "a state"
        for name, v, bound, unit in checks:
            if not math.isfinite(v):
                what = f"{name} became non-finite ({v})"
                break
            if abs(v) >= bound:
                what = f"{name} = {v:.3g} {unit} exceeds the physical bound +-{bound:g} {unit}"
                break
        err = UnstableError(f"the closed loop diverged at t = {t:.4g} s: {what}; the controller "
                            f"destabilizes the plant: retune it (smaller gains) or check the gain signs")
        err.t, err.detail = t, what
        return err

    def _event(self, x: np.ndarray, mode: _Mode, has_surf: bool, xs: float, end_stops: bool,
               rom: float) -> bool:
        if has_surf and ((x[_XM] + x[_XP] - xs > 0.0) != mode.contact):
            return True
        return bool(end_stops and not mode.stop and abs(x[_XA]) > rom)

    def _step_with_events(self, z: np.ndarray, mode: _Mode, has_surf: bool, xs: float,
                          end_stops: bool, rom: float) -> _Mode:
        """Integrate one step from ``z[:8]`` with located events; updates ``z`` in place."""
        bits = self.config.event_bits
        remaining = 1 << bits
        for _ in range(64):  # number of events within one step (a safeguard)
            if remaining <= 0:
                break
            hit = False
            for j in range(bits + 1):
                size = 1 << (bits - j)
                if not remaining & size:
                    continue
                xn = mode.level(j) @ z
                if not self._event(xn, mode, has_surf, xs, end_stops, rom):
                    z[:_NX] = xn
                    remaining -= size
                    continue
                # bisect the piece: the event lies in (0, size] ticks from z
                used = 0
                for lvl in range(j + 1, bits + 1):
                    xm = mode.level(lvl) @ z
                    if not self._event(xm, mode, has_surf, xs, end_stops, rom):
                        z[:_NX] = xm
                        used += 1 << (bits - lvl)
                xe = mode.level(bits) @ z
                used += 1
                remaining -= used
                contact = has_surf and (xe[_XM] + xe[_XP] - xs > 0.0)
                stop = mode.stop
                if end_stops and not stop and abs(xe[_XA]) > rom:
                    stop = 1 if xe[_XA] > 0 else -1
                if stop:
                    xe[_XA] = stop * rom
                    xe[_VA] = 0.0
                    xe[_AA] = 0.0
                z[:_NX] = xe
                mode = self._mode(contact, stop)
                hit = True
                break
            if not hit:
                break
        return mode

    def _recording(self, n, states, flags, meas, cmd, surface, meta) -> Recording:
        dt = self.config.dt
        t = np.arange(n) * dt
        ke = self.plant.env.k_env
        contact = flags[:, 0].astype(bool)
        if surface is not None:
            F_true = np.where(contact, ke * (states[:, _XM] + states[:, _XP] - surface), 0.0)
            F_true = np.maximum(F_true, 0.0)
        else:
            F_true = np.zeros(n)
        true = {"F": F_true}
        for i, name in enumerate(STATE_NAMES):
            true[name] = states[:, i].copy()
        true["contact"] = contact
        true["end_stop"] = flags[:, 1].astype(np.int8)
        measured = {name: np.ascontiguousarray(meas[:, i]) for i, name in enumerate(MEASURED)}
        commands = {"u_M": cmd[:, 0].copy(), "u_a": cmd[:, 1].copy(),
                    "u_M_applied": cmd[:, 2].copy(), "u_a_applied": cmd[:, 3].copy()}
        m = {"plant": self.plant.to_dict()}
        if meta:
            m.update(meta)
        for arr in (t, *measured.values(), *commands.values(), *true.values()):
            arr.setflags(write=False)
        return Recording(t=t, measured=measured, commands=commands, true=true, dt=dt,
                         surface=surface, config=self.config, meta=m)

    # ------------------------------------------------------------------ open loop
    def run_open_loop(self, u_M: np.ndarray | float, u_a: np.ndarray | float, *,
                      surface: float | None = None, initial: State | None = None,
                      seed: int | np.random.Generator | None = 0, duration: float | None = None,
                      meta: Mapping[str, Any] | None = None) -> Recording:
        """Play command sequences (one value per controller sample) open loop.

        Vectorized (exact discrete recursion evaluated as a parallel prefix scan)
        when the run has no contact change and no end-stop hit; otherwise the
        stepping loop runs with the same semantics.

        Parameters
        ----------
        u_M, u_a : array_like or float
            Velocity commands of the robot and the micro [m/s] per controller
            sample; scalars are held (then ``duration`` is required).
        """
        uM = np.asarray(u_M, dtype=float)
        ua = np.asarray(u_a, dtype=float)
        if uM.ndim == 0 and ua.ndim == 0:
            if duration is None:
                raise OptionError("run_open_loop: give command arrays or a duration in s")
            n = self._n_samples(duration)
        else:
            n = max(uM.size if uM.ndim else 0, ua.size if ua.ndim else 0)
            if duration is not None and self._n_samples(duration) != n:
                raise OptionError(f"run_open_loop: duration {duration:g} s does not match the "
                                  f"{n} command samples at dt = {self.config.dt:g} s")
        uM = np.broadcast_to(uM, (n,)).astype(float) if uM.ndim == 0 else uM.ravel()
        ua = np.broadcast_to(ua, (n,)).astype(float) if ua.ndim == 0 else ua.ravel()
        if uM.size != n or ua.size != n:
            raise OptionError(f"run_open_loop: u_M has {uM.size} samples and u_a {ua.size}; "
                              f"give equally long command sequences")
        if not (np.all(np.isfinite(uM)) and np.all(np.isfinite(ua))):
            raise OptionError("run_open_loop: commands contain NaN or inf; give finite velocities in m/s")
        x0, contact, stop = self._initial(initial, surface)
        noise = self._noise(n, seed)
        rec = None
        if stop == 0:
            rec = self._open_loop_scan(uM, ua, n, x0, contact, surface, noise, meta)
        if rec is None:
            from .kernel import player_program

            if self.compiled:
                rec = self._loop_compiled(player_program(np.column_stack([uM, ua])), n, x0, contact, stop,
                                          surface, noise, meta)
            else:
                commands = iter(zip(uM.tolist(), ua.tolist()))
                with _one_blas_thread():
                    rec = self._loop(lambda t, m: next(commands), n, x0, contact, stop, surface, noise, meta)
        return rec

    def _applied_commands(self, uM: np.ndarray, ua: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        S, R, D = cfg.substeps, self._R, self._D
        vmax = self.plant.v_max if cfg.velocity_limit else math.inf
        ua_c = np.clip(ua, -vmax, vmax)
        uM_c = np.clip(uM, -cfg.macro_v_max, cfg.macro_v_max)
        steps = np.arange(n * S)
        ua_app = np.repeat(ua_c, S)
        sample = ((steps - D) // R) * R  # robot tick whose command is in effect
        uM_app = np.where(steps - D >= 0, uM_c[np.clip(sample, 0, None) // S], 0.0)
        return uM_app, ua_app

    def _open_loop_scan(self, uM, ua, n, x0, contact, surface, noise, meta) -> Recording | None:
        cfg = self.config
        S = cfg.substeps
        N = n * S
        uM_app, ua_app = self._applied_commands(uM, ua, n)
        mode = self._mode(contact, 0)
        K = mode.level(0)
        Phi, Gam = K[:, :_NX], K[:, _NX:]
        xs = float(surface) if surface is not None else 0.0
        U = np.column_stack([uM_app, ua_app, np.full(N, xs)])
        c = np.empty((N + 1, _NX))
        c[0] = x0
        c[1:] = U @ Gam.T
        X = _prefix_scan(Phi, c)  # X[i] = state after i steps
        if cfg.end_stops and np.any(np.abs(X[1:, _XA]) > self.plant.rom_m):
            return None
        if surface is not None:
            g = X[1:, _XM] + X[1:, _XP] - xs
            if np.any((g > 0.0) != contact):
                return None
        states = X[0:N:S]
        flags = np.zeros((n, 2), dtype=np.int8)
        flags[:, 0] = contact
        ke = self.plant.env.k_env
        F = np.maximum(ke * (states[:, _XM] + states[:, _XP] - xs), 0.0) if contact else np.zeros(n)
        raw = np.column_stack([F, states[:, _XP], states[:, _XA], states[:, _XM],
                               states[:, _VM], states[:, _VA]]) + noise
        lsb = (cfg.lsb_F, cfg.lsb_x, cfg.lsb_x, cfg.lsb_xM, cfg.lsb_v, cfg.lsb_v)
        for i, q in enumerate(lsb):
            if q:
                raw[:, i] = np.round(raw[:, i] / q) * q
        cmd = np.column_stack([uM, ua, uM_app[0:N:S], ua_app[0:N:S]])
        return self._recording(n, states, flags, raw, cmd, surface, meta)


def _prefix_scan(Phi: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``X[i] = sum_{j <= i} Phi^(i-j) c[j]`` (the recursion ``X[i] = Phi X[i-1] + c[i]``).

    Hillis-Steele doubling: ``log2(N)`` vectorized passes of an (N, n) x (n, n)
    product; exact up to round-off (``Phi`` has no eigenvalue outside the unit circle).
    """
    X = np.array(c, dtype=float, copy=True)
    P = np.array(Phi, dtype=float, copy=True)
    d = 1
    N = X.shape[0]
    with _one_blas_thread():
        while d < N:
            X[d:] += X[:-d] @ P.T
            P = P @ P
            d *= 2
    return X
