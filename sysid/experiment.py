"""One recorded experiment: uniformly sampled input ``u`` and output ``y`` (:class:`Experiment`).

Every fit in :mod:`mmtool.sysid` takes one or several experiments.  An experiment checks its
samples on construction (real, finite, 1-D, equal lengths, ``dt > 0``) and holds read-only
copies, so no fit can modify the caller's arrays or see later changes to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DataError

__all__ = ["Experiment"]


def _as_signal(x, what: str, name: str) -> np.ndarray:
    where = f"{name}: " if name else ""
    if np.iscomplexobj(x):  # np.array(..., dtype=float) would drop the imaginary part silently
        raise DataError(f"{where}{what} is complex; give real samples (e.g. the real part or the "
                        f"magnitude, chosen explicitly)")
    try:
        a = np.array(x, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{where}{what} must be numeric samples, got {type(x).__name__} ({exc}); "
                        f"pass a 1-D array of floats") from None
    if a.ndim != 1:
        raise DataError(f"{where}{what} must be 1-D (one signal), got shape {a.shape}; "
                        f"pass one column")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise DataError(f"{where}{what} has {bad.size} non-finite samples (first at index {bad[0]}: "
                        f"{a[bad[0]]}); remove or repair them before identification")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Experiment:
    """One recorded experiment, uniformly sampled.

    Parameters
    ----------
    u : array_like, shape (N,)
        Input samples (any unit; the model gain carries unit output / unit input).
    y : array_like, shape (N,)
        Output samples.
    dt : float
        Sample period [s], > 0.
    name : str
        Shown in error messages, e.g. ``"run1.csv (input 'u', output 'v')"``.

    The arrays are copied (read-only), so a fit never sees later changes to the caller's data.
    """

    u: np.ndarray
    y: np.ndarray
    dt: float
    name: str = ""

    def __post_init__(self) -> None:
        name = str(self.name)
        u = _as_signal(self.u, "input u", name)
        y = _as_signal(self.y, "output y", name)
        where = f"{name}: " if name else ""
        if u.shape != y.shape:
            raise DataError(f"{where}input u has {u.shape[0]} samples but output y has {y.shape[0]}; "
                            f"both must have the same length")
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) \
                or not math.isfinite(float(dt)) or float(dt) <= 0:
            raise DataError(f"{where}sample period dt must be a finite number > 0 s, got {dt!r}")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "dt", float(dt))
        object.__setattr__(self, "name", name)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.u.shape[0])

    @property
    def label(self) -> str:
        """``name`` or a placeholder for messages."""
        return self.name or "experiment"


def _fingerprint(e: Experiment) -> tuple:
    return (e.n_samples, e.dt, float(e.u.sum()), float(e.y.sum()),
            float(e.y[0]) if e.n_samples else 0.0, float(e.y[-1]) if e.n_samples else 0.0)
