"""Bounded-variable transform: tunable parameters <-> unconstrained optimization variables.

The optimizer of :func:`~mmtool.tuning.hinfstruct.hinfstruct` runs unconstrained; bounds
and log scaling are built into the variables by the MINUIT / lmfit transformations
(``sin`` for two-sided bounds, ``sqrt(x^2 + 1) - 1`` for one-sided ones).

References
----------
F. James, "MINUIT Function Minimization and Error Analysis", CERN D506 (bounded
parameter transformations).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..architectures.params import TunableParam

__all__ = ["BoundedTransform"]


class BoundedTransform:
    """Map between the free parameters' values and unconstrained variables ``x``.

    Per parameter: ``log`` works on ``log(value)`` with log bounds; two finite
    bounds: ``v = lo + (hi - lo) (sin x + 1) / 2``; lower only:
    ``v = lo + s (sqrt(x^2 + 1) - 1)``; upper only: ``v = hi - s (sqrt(x^2 + 1) - 1)``
    (MINUIT, with a scale); unbounded: ``v = s x``.  The scale ``s`` is the magnitude of the
    initial value so that ``x`` is of order one: give initial values of the right order of
    magnitude.  For an initial value of 0 it is ``zero_scale`` (the optimizer passes
    :func:`~mmtool.tuning.problem.parameter_scales`, the unit the problem itself gives the
    parameter), or 1.
    """

    def __init__(self, params: Sequence[TunableParam], zero_scale: Sequence[float] | None = None):
        self.params = tuple(params)
        n = len(self.params)
        self.log = np.array([p.log for p in self.params], bool)
        lo = np.array([p.lower for p in self.params], float)
        hi = np.array([p.upper for p in self.params], float)
        with np.errstate(divide="ignore"):
            self.lo = np.where(self.log, np.log(np.maximum(lo, 0.0)), lo)
            self.hi = np.where(self.log, np.log(hi), hi)
        self.kind = np.zeros(n, int)  # 0 free, 1 both, 2 lower, 3 upper
        flo, fhi = np.isfinite(self.lo), np.isfinite(self.hi)
        self.kind[flo & fhi] = 1
        self.kind[flo & ~fhi] = 2
        self.kind[~flo & fhi] = 3
        self.scale = np.ones(n) if zero_scale is None else np.array(zero_scale, float).reshape(n)
        for i, p in enumerate(self.params):
            if self.kind[i] in (0, 2, 3) and not p.log and p.value != 0.0:
                self.scale[i] = abs(p.value)
            elif self.kind[i] == 1 or p.log:
                self.scale[i] = 1.0
        self._spec = tuple((int(k), float(a), float(b), float(c), bool(g))
                           for k, a, b, c, g in zip(self.kind, self.lo, self.hi, self.scale, self.log))

    def to_x(self, v: np.ndarray) -> np.ndarray:
        u = np.where(self.log, np.log(np.maximum(v, 1e-300)), v)
        x = u / self.scale
        k = self.kind
        with np.errstate(invalid="ignore", divide="ignore"):
            both = np.arcsin(np.clip(2 * (u - self.lo) / (self.hi - self.lo) - 1, -1, 1))
            low = np.sqrt(np.maximum(((u - self.lo) / self.scale + 1) ** 2 - 1, 0.0))
            up = np.sqrt(np.maximum(((self.hi - u) / self.scale + 1) ** 2 - 1, 0.0))
        x = np.where(k == 1, both, x)
        x = np.where(k == 2, low, x)
        x = np.where(k == 3, up, x)
        return x

    def to_v(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and d(value)/dx.

        Evaluated parameter by parameter in scalar arithmetic (the optimizer calls this at every
        evaluation, with a handful of parameters, where numpy's per-call overhead would
        dominate); the formulas are those of the class docstring.
        """
        n = len(self._spec)
        v = np.empty(n)
        dv = np.empty(n)
        for j, (xj, (kind, lo, hi, s, lg)) in enumerate(zip(np.asarray(x, float).tolist(), self._spec)):
            if kind == 1:
                width = hi - lo
                u = lo + width * (math.sin(xj) + 1) / 2
                du = width * math.cos(xj) / 2
            elif kind == 2 or kind == 3:
                r = math.sqrt(xj * xj + 1)
                if kind == 2:
                    u, du = lo + s * (r - 1), s * xj / r
                else:
                    u, du = hi - s * (r - 1), -s * xj / r
            else:
                u, du = xj * s, s
            if lg:
                e = math.exp(min(u, 700.0))
                v[j], dv[j] = e, e * du
            else:
                v[j], dv[j] = u, du
        return v, dv

    def random_x(self, rng: np.random.Generator, v0: np.ndarray, spread: float,
                 zero_magnitude: float = 1.0) -> np.ndarray:
        """A random start around ``v0``: ``spread * N(0, 1)`` decades for log parameters,
        uniform between two bounds closer than 20 such steps, ``v0 + spread * |v0| * N(0, 1)``
        otherwise (``|v0|`` -> the parameter's scale times ``zero_magnitude`` if ``v0 = 0``;
        clipped to the bounds)."""
        x0 = self.to_x(v0)
        x = x0.copy()
        for i, p in enumerate(self.params):
            narrow = self.hi[i] - self.lo[i] <= (20.0 * spread * (math.log(10.0) if p.log else max(abs(v0[i]), 1.0)))
            if self.kind[i] == 1 and narrow:
                x[i] = rng.uniform(-math.pi / 2, math.pi / 2)
            elif p.log:
                u = math.log(v0[i]) + rng.normal() * spread * math.log(10.0)
                u = min(max(u, self.lo[i]), self.hi[i])
                x[i] = _one(self, i, math.exp(u))
            else:
                val = v0[i] + spread * (abs(v0[i]) if v0[i] != 0 else self.scale[i] * float(np.broadcast_to(zero_magnitude, self.scale.shape)[i])) * rng.normal()
                val = min(max(val, p.lower), p.upper)
                x[i] = _one(self, i, val)
        return x


def _one(tr: BoundedTransform, i: int, value: float) -> float:
    v = np.array([p.value for p in tr.params], float)
    v[i] = value
    return float(tr.to_x(v)[i])
