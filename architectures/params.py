"""Tunable parameters: a value with bounds, a ``fixed`` flag and optional log scaling.

A :class:`TunableParam` is what a controller block is made of: the H-infinity tuner
(:mod:`mmtool.tuning.hinfstruct`) varies the free ones, every other consumer (the LTI
controller, the discretized export, the emulator's controller) reads their values.
See ``docs/architectures.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import OptionError

__all__ = ["TunableParam", "as_param"]


@dataclass(frozen=True)
class TunableParam:
    """One tunable parameter.

    Parameters
    ----------
    name : str
        Unique name (parameters of the same name in several blocks are one parameter).
    value : float
        Initial (or, if ``fixed``, the) value, in the parameter's SI unit.
    lower, upper : float
        Bounds (``-inf`` / ``inf`` = unbounded).
    fixed : bool
        Keep the value; it is not tuned.
    log : bool
        Optimize ``log(value)`` (needs ``value > 0`` and ``lower >= 0``): for
        time constants and gains that span decades and must stay positive.
    """

    name: str
    value: float
    lower: float = -math.inf
    upper: float = math.inf
    fixed: bool = False
    log: bool = False

    def __post_init__(self) -> None:
        v, lo, hi = float(self.value), float(self.lower), float(self.upper)
        if self.log and lo == -math.inf:
            lo = 0.0  # a log-scaled parameter is positive
        object.__setattr__(self, "value", v)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        if not self.name:
            raise OptionError("TunableParam: name must be a non-empty string")
        if math.isnan(v) or math.isnan(lo) or math.isnan(hi):
            raise OptionError(f"parameter {self.name!r}: value and bounds must not be NaN")
        if not lo <= hi:
            raise OptionError(f"parameter {self.name!r}: lower={lo} > upper={hi}; swap the bounds")
        if not lo <= v <= hi:
            raise OptionError(f"parameter {self.name!r}: value={v} lies outside [{lo}, {hi}]; "
                              "choose an initial value inside the bounds")
        if self.log and not self.fixed and (v <= 0 or lo < 0):
            raise OptionError(f"parameter {self.name!r}: log scaling needs value > 0 and lower >= 0 "
                              f"(got value={v}, lower={lo}); use log=False for signed parameters")

    @property
    def at_bound(self) -> bool:
        """True if the value sits on a finite bound (relative tolerance 1e-6)."""
        tol = 1e-6 * max(1.0, abs(self.value))
        return abs(self.value - self.lower) <= tol or abs(self.value - self.upper) <= tol

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "value": self.value, "lower": self.lower, "upper": self.upper,
                "fixed": self.fixed, "log": self.log}


def as_param(p: TunableParam | float | None, name: str, default: float, **kw: Any) -> TunableParam:
    """A TunableParam from a float (default options ``kw``) or the given TunableParam."""
    if isinstance(p, TunableParam):
        return p
    return TunableParam(name, default if p is None else float(p), **kw)

