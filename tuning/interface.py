"""The robot interface and the controller's sampling, as the tuner models them (``docs/tuning.md`` section 9).

The real-time controller runs at the controller period ``T_c``; the robot takes the
controller's macro command every interface period ``T_r`` and applies it after the latency
``d`` (:class:`mmtool.models.RobotInterface`, ``docs/models.md`` section 9).  Two models of
this interface, each for one purpose:

- **synthesis** (:class:`CommandLag`): the continuous-time plant with each command delayed
  by its zero-order holds' mean delay -- ``d + T_r/2`` for the macro, ``T_c/2`` for the
  micro -- each delay a Padé approximant.  Its order is the smallest whose phase error
  stays within :data:`PADE_PHASE_TOL_DEG` at the loop's crossover
  (:func:`pade_order`); the tuner checks that bound at the crossovers of the design it
  returns and raises the order when it is missed.
- **margins** (:class:`SampledInterface`, used by :mod:`mmtool.tuning.margins`): the sampled
  loop at the controller rate, with the latency as whole controller samples and the
  robot's hold of ``n = T_r / T_c`` samples as its baseband response
  ``(1/n) sum_{i<n} z^-i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import OptionError, PlantError
from ..models import RobotInterface

__all__ = ["CONTROLLER_RATE_HZ", "PADE_PHASE_TOL_DEG", "MAX_PADE_ORDER", "pade_ss", "pade_phase_error_deg",
           "pade_order", "CommandLag", "SampledInterface"]

#: Default controller rate of the real-time target [Hz] (the emulator's 1 ms step).
CONTROLLER_RATE_HZ = 1000.0

#: Largest phase error of a Padé approximant at its loop's crossover [deg].
PADE_PHASE_TOL_DEG = 1.0

#: Highest Padé order the tuner uses.
MAX_PADE_ORDER = 8


def _pade_unit(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers of ``s``) of the ``[order/order]`` Padé
    approximant of ``exp(-s)`` (unit delay).

    The classical closed form: ``Q(s) = sum_k c_k s^k``, ``P(s) = Q(-s)`` with the integers
    ``c_k = (2n - k)! / (k! (n - k)!)`` (G. A. Baker and P. Graves-Morris, "Padé Approximants",
    2nd ed., Cambridge 1996, section 1.2), computed exactly, so the leading denominator
    coefficient is 1 (python-control's ``pade`` gives the same numbers up to its round-off of
    1 ulp at orders 4, 5, 7 and 8).
    """
    n = int(order)
    c = [math.factorial(2 * n - k) // (math.factorial(k) * math.factorial(n - k)) for k in range(n + 1)]
    den = np.array([float(c[k]) for k in range(n, -1, -1)])
    num = np.array([float((-1) ** k * c[k]) for k in range(n, -1, -1)])
    return num, den


def pade_ss(delay: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space ``(A, B, C, D)`` of the ``[order/order]`` Padé approximant of ``exp(-s delay)``.

    Built for a unit delay and scaled in time (``A/delay``, ``B/delay``), which keeps the
    matrices well conditioned for millisecond delays.

    Parameters
    ----------
    delay : float
        Delay [s], > 0.
    order : int
        Approximant order, 1 .. :data:`MAX_PADE_ORDER`.
    """
    num, den = _pade_unit(order)
    num, den = num / den[0], den / den[0]
    n = order
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    D = np.array([[num[0]]])
    C = (num[1:] - num[0] * den[1:]).reshape(1, n)
    return A / delay, B / delay, C, D


def pade_phase_error_deg(delay: float, order: int, omega: float) -> float:
    """Phase error [deg] of the Padé approximant of ``exp(-s delay)`` at ``omega`` [rad/s]."""
    if delay <= 0 or omega <= 0:
        return 0.0
    num, den = _pade_unit(order)
    x = np.linspace(0.0, omega * delay, 257)  # unwrap along the frequency axis
    ph = np.unwrap(np.angle(np.polyval(num, 1j * x) / np.polyval(den, 1j * x)))
    return float(abs(np.degrees(ph[-1] + x[-1])))


def pade_order(delay: float, omega: float, *, tol_deg: float = PADE_PHASE_TOL_DEG) -> int:
    """Smallest Padé order whose phase error at ``omega`` [rad/s] is at most ``tol_deg`` [deg]
    (:data:`MAX_PADE_ORDER` when none is)."""
    for n in range(1, MAX_PADE_ORDER + 1):
        if pade_phase_error_deg(delay, n, omega) <= tol_deg:
            return n
    return MAX_PADE_ORDER


@dataclass(frozen=True)
class CommandLag:
    """Delays of the commands in the synthesis model, each a Padé approximant.

    Attributes
    ----------
    macro_s, micro_s : float
        Delay of the macro command ``u_M`` and of the micro command ``u_a`` [s], >= 0.
    macro_order, micro_order : int
        Padé orders (ignored for a zero delay).
    """

    macro_s: float
    micro_s: float
    macro_order: int = 2
    micro_order: int = 1

    def block(self, command: str) -> tuple[np.ndarray, ...] | None:
        """``(A, B, C, D)`` of the delay on ``command`` (``"u_M"`` or ``"u_a"``); ``None`` for none."""
        tau, n = (self.macro_s, self.macro_order) if command == "u_M" else (self.micro_s, self.micro_order)
        return pade_ss(tau, n) if tau > 0 else None

    def with_orders(self, macro_order: int, micro_order: int) -> "CommandLag":
        return CommandLag(self.macro_s, self.micro_s, int(macro_order), int(micro_order))

    def to_dict(self) -> dict[str, Any]:
        return {"macro_delay_s": self.macro_s, "micro_delay_s": self.micro_s,
                "pade_order": {"macro": self.macro_order, "micro": self.micro_order}}


def _whole(value: float, step: float, what: str, source: str, err) -> int:
    n = value / step
    r = int(round(n))
    if abs(n - r) > 1e-6 * max(1.0, n):
        near = max(r, 1 if "period" in what else 0) * step
        raise err(f"{source}: {what} {value:g} s is not a whole number of controller periods "
                  f"({step:g} s); the nearest value the emulator and the sampled loop can represent "
                  f"is {near:.6g} s")
    return r


@dataclass(frozen=True)
class SampledInterface:
    """The robot interface of one axis with the controller's sampling.

    Attributes
    ----------
    robot : RobotInterface
        Period and latency in effect.
    controller_period : float
        Controller sample period ``T_c`` [s].
    declared : bool
        Whether the interface was declared (by the plant or an option); ``False``: the plant
        has none and every controller sample, no latency is assumed.
    source : str
        Where the interface comes from (``"plant"``, ``"--robot-period/--robot-delay"``,
        ``"not declared"``), for the output.
    """

    robot: RobotInterface
    controller_period: float
    declared: bool = True
    source: str = "plant"

    def __post_init__(self) -> None:
        T = self.controller_period
        if not (math.isfinite(T) and T > 0):
            raise OptionError(f"controller period: must be > 0 s, got {T!r}")
        err = OptionError if self.source.startswith("--") else PlantError
        per = self.robot.period(T)
        if _whole(per, T, "robot period", self.source, err) < 1:
            raise err(f"{self.source}: robot period {per:g} s is shorter than the controller period "
                      f"{T:g} s; the nearest value the emulator and the sampled loop can represent is {T:g} s")
        _whole(self.robot.delay_s, T, "robot latency", self.source, err)

    @classmethod
    def of(cls, robot: RobotInterface | None, controller_rate_hz: float = CONTROLLER_RATE_HZ, *,
           source: str = "plant") -> "SampledInterface":
        """From a plant's (possibly undeclared) interface and the controller rate [Hz]."""
        if not (isinstance(controller_rate_hz, (int, float)) and math.isfinite(controller_rate_hz)
                and controller_rate_hz > 0):
            raise OptionError(f"controller rate: must be > 0 Hz, got {controller_rate_hz!r}")
        if robot is None:
            return cls(RobotInterface(None, 0.0), 1.0 / controller_rate_hz, declared=False, source="not declared")
        return cls(robot, 1.0 / controller_rate_hz, declared=True, source=source)

    @property
    def hold_samples(self) -> int:
        """Controller samples per robot command ``n = T_r / T_c``."""
        return int(round(self.robot.period(self.controller_period) / self.controller_period))

    @property
    def delay_samples(self) -> int:
        """Latency in controller samples."""
        return int(round(self.robot.delay_s / self.controller_period))

    @property
    def period_s(self) -> float:
        """The robot's command period in effect [s]."""
        return self.robot.period(self.controller_period)

    def lag(self, *, macro_omega: float = 2 * math.pi * 10.0, micro_omega: float = 2 * math.pi * 200.0,
            tol_deg: float = PADE_PHASE_TOL_DEG) -> CommandLag:
        """The synthesis model's command delays, with Padé orders for crossovers ``*_omega`` [rad/s]."""
        tM = self.robot.macro_delay(self.controller_period)
        ta = 0.5 * self.controller_period
        return CommandLag(tM, ta, pade_order(tM, macro_omega, tol_deg=tol_deg),
                          pade_order(ta, micro_omega, tol_deg=tol_deg))

    def describe(self) -> str:
        """One line for the output."""
        if not self.declared:
            return (f"robot interface not declared in the plant: every controller sample "
                    f"({self.controller_period * 1e3:g} ms), no latency")
        return f"{self.robot.describe()} (from {self.source}), controller {1.0 / self.controller_period:g} Hz"

    def to_dict(self) -> dict[str, Any]:
        """The tune JSON's ``"robot"``: ``period_s`` and ``delay_s`` in effect, plus where they come from."""
        return {"period_s": self.period_s, "delay_s": self.robot.delay_s, "declared": self.declared,
                "source": self.source, "controller_rate_hz": 1.0 / self.controller_period}
