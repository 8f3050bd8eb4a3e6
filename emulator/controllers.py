"""The emulator's controllers: an architecture's discretized blocks, and an open-loop player.

All controllers follow the protocol of :class:`mmtool.emulator.plant.Controller`:
``controller(t, measurement) -> (u_M, u_a)`` velocity commands [m/s], called at
the controller rate ``1/dt``; ``reset()`` restores the initial state.

:class:`ArchitectureController` runs the difference equations of
:func:`mmtool.architectures.discrete.discretize`: exactly those the export hands to a
real-time target, started from rest (``docs/architectures.md``).  Sign convention
(``docs/conventions.md``): ``e_F = F_des - F``; ``xp`` is the passive side relative to
the flange.

References ``F_des`` [N] and ``xp_des`` [m] are a constant, an array with one
value per controller sample, or a callable ``f(t)``.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..architectures.discrete import DiscreteController, discretize
from ..architectures.registry import get
from ..architectures.spec import SIGNALS, Architecture
from ..errors import OptionError
from .kernel import LinearProgram, block_program, player_program
from .plant import Measurement

__all__ = ["Reference", "ArchitectureController", "CommandPlayer", "make_controller"]


def _check_dt(dt: float) -> float:
    if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise OptionError(f"controller dt: must be a positive sample period in s, got {dt!r}")
    return float(dt)


class Reference:
    """A reference signal: constant, array (one value per sample) or callable ``f(t)``."""

    def __init__(self, value: float | Sequence[float] | np.ndarray | Callable[[float], float], name: str):
        self.name = name
        self._f = None
        self._arr = None
        self._c = 0.0
        if callable(value):
            self._f = value
        elif np.ndim(value) == 0:
            v = float(value)
            if not math.isfinite(v):
                raise OptionError(f"reference {name}: must be finite, got {v}")
            self._c = v
        else:
            arr = np.asarray(value, dtype=float).ravel()
            if arr.size == 0 or not np.all(np.isfinite(arr)):
                raise OptionError(f"reference {name}: give a non-empty array of finite values")
            self._arr = arr.tolist()

    def values(self, k0: int, n: int, dt: float, t0: float = 0.0) -> np.ndarray | None:
        """``at(k0 + i, t0 + i * dt)`` for ``i = 0 .. n - 1`` as an array (the same floats), or
        ``None`` when an array reference is shorter than that (:meth:`at` then raises where
        the run gets there)."""
        if self._f is not None:
            f = self._f
            return np.array([float(f(t0 + i * dt)) for i in range(n)], dtype=float)
        if self._arr is not None:
            if k0 + n > len(self._arr):
                return None
            return np.array(self._arr[k0:k0 + n], dtype=float)
        return np.full(n, self._c)

    def at(self, k: int, t: float) -> float:
        if self._f is not None:
            return float(self._f(t))
        if self._arr is not None:
            if k >= len(self._arr):
                raise OptionError(f"reference {self.name}: array has {len(self._arr)} samples, "
                                  f"the run needs more; give at least duration/dt values")
            return self._arr[k]
        return self._c


class ArchitectureController:
    """The discretized controller of an architecture, run sample by sample in the emulator.

    Parameters
    ----------
    arch : str or Architecture
        Architecture name or specification.
    gains : mapping
        Contract gains (SI units; extra keys are ignored; ``None`` for a damping is an
        infinite damper).
    dt : float
        Controller sample period [s].
    F_des : float, array or callable
        Desired force [N].
    xp_des : float, array or callable
        Desired passive-side position relative to the flange [m].
    """

    def __init__(self, arch: str | Architecture, gains: Mapping[str, Any], *, dt: float, F_des=0.0,
                 xp_des=0.0):
        spec = get(arch, source="architecture")
        self.arch = spec.name
        self.dt = _check_dt(dt)
        self.discrete: DiscreteController = discretize(spec, gains, 1.0 / self.dt,
                                                       source="emulator controller rate")
        self._rt = self.discrete.runtime()
        self.F_des = Reference(F_des, "F_des")
        self.xp_des = Reference(xp_des, "xp_des")
        self._k = 0

    def reset(self) -> None:
        self._k = 0
        self._rt.reset()

    def __call__(self, t: float, m: Measurement) -> tuple[float, float]:
        k = self._k
        self._k = k + 1
        return self._rt.step(self.F_des.at(k, t), m.F, self.xp_des.at(k, t), m.xp)

    def linear_program(self, n: int, dt: float, t0: float = 0.0) -> LinearProgram | None:
        """The next ``n`` calls (at ``t = t0 + k dt``) as a :class:`~mmtool.emulator.kernel.LinearProgram`:
        the emulator then runs them compiled, with the same results as calling this object
        (``None``: not representable, e.g. an array reference too short for the run).  After
        the run the controller is where ``n`` calls would have left it."""
        k0 = self._k
        F = self.F_des.values(k0, n, dt, t0)
        xp = self.xp_des.values(k0, n, dt, t0)
        if F is None or xp is None:
            return None

        def done(history: np.ndarray) -> None:
            self._rt._z[:] = history[-1].tolist()
            self._k = k0 + n

        return block_program(self.discrete.blocks, SIGNALS, np.column_stack([F, xp]), self._rt.state, done)

    def at_sample(self, history: np.ndarray, i: int) -> "ArchitectureController":
        """A copy of this controller as it was before call ``i`` of the run whose
        ``history`` (:class:`~mmtool.emulator.kernel.LinearProgram`) it was given, called
        before ``done``."""
        c = copy.deepcopy(self)
        c._rt._z[:] = history[i].tolist()
        c._k = self._k + i
        return c


class CommandPlayer:
    """Open-loop velocity commands ``u_M``, ``u_a`` [m/s]: constants, per-sample arrays or
    callables ``f(t)`` (for :meth:`AxisEmulator.run`; :meth:`AxisEmulator.run_open_loop`
    takes arrays directly and is faster)."""

    def __init__(self, u_M=0.0, u_a=0.0):
        self.u_M = Reference(u_M, "u_M")
        self.u_a = Reference(u_a, "u_a")
        self._k = 0

    def reset(self) -> None:
        self._k = 0

    def __call__(self, t: float, m: Measurement) -> tuple[float, float]:
        k = self._k
        self._k = k + 1
        return self.u_M.at(k, t), self.u_a.at(k, t)

    def linear_program(self, n: int, dt: float, t0: float = 0.0) -> LinearProgram | None:
        """The next ``n`` commands as a :class:`~mmtool.emulator.kernel.LinearProgram` (see
        :meth:`ArchitectureController.linear_program`)."""
        k0 = self._k
        uM = self.u_M.values(k0, n, dt, t0)
        ua = self.u_a.values(k0, n, dt, t0)
        if uM is None or ua is None:
            return None

        def done(history: np.ndarray) -> None:
            self._k = k0 + n

        return player_program(np.column_stack([uM, ua]), done)


def make_controller(arch: str | Architecture, gains: Mapping[str, Any], *, dt: float, F_des=0.0,
                    xp_des=0.0) -> ArchitectureController:
    """The discrete controller of architecture ``arch`` (:class:`ArchitectureController`)."""
    return ArchitectureController(arch, gains, dt=dt, F_des=F_des, xp_des=xp_des)
