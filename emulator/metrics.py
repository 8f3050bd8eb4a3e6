"""Metrics of the emulated closed-loop experiments (docs/experiments.md defines them).

Pure functions on sampled signals and transfer functions, used identically for
every architecture by :mod:`mmtool.emulator.experiments`.  Times in s, forces
in N, positions in m, frequencies in Hz only in names ending ``_hz``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DataError, OptionError
from ..lti.bandwidth import bandwidth

__all__ = ["first_time", "settling_time", "rmse", "cutoff_hz", "relative_improvement",
           "quintic", "spiral"]


def _check_ty(t, y, where: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size == 0:
        raise DataError(f"{where}: t and y must be 1-D of one non-zero length, got shapes "
                        f"{t.shape} and {y.shape}")
    return t, y


def first_time(t, y, level: float, *, above: bool = True, start: float = -math.inf) -> float | None:
    """First sample instant ``t[k] >= start`` with ``y[k] >= level`` (``above``) or ``<= level``.

    Returns ``None`` if the level is never reached.  Sample resolution (no interpolation:
    the controller sees samples).
    """
    t, y = _check_ty(t, y, "first_time")
    hit = (y >= level) if above else (y <= level)
    hit &= t >= start
    if not hit.any():
        return None
    return float(t[int(np.argmax(hit))])


def settling_time(t, y, target: float, band: float, *, start: float = -math.inf) -> float | None:
    """First instant ``t[k] >= start`` from which ``|y - target| <= band`` holds to the end.

    ``None`` if the last sample is outside the band (not settled within the record).
    """
    t, y = _check_ty(t, y, "settling_time")
    if not band > 0:
        raise OptionError(f"settling_time: band must be > 0, got {band!r}")
    sel = t >= start
    if not sel.any():
        return None
    ts, ys = t[sel], y[sel]
    out = np.abs(ys - target) > band
    if out[-1]:
        return None
    if not out.any():
        return float(ts[0])
    last = int(np.nonzero(out)[0][-1])
    return float(ts[last + 1])


def rmse(e) -> float:
    """Root mean square of an error signal (uniform samples)."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        raise DataError("rmse: empty window; lengthen the run or move the window")
    return float(np.sqrt(np.mean(e * e)))


def cutoff_hz(num, den, *, f_max_hz: float = 1e3, n: int = 4000) -> float:
    """-3 dB cutoff of a stable continuous transfer function ``num / den`` (descending powers).

    The first frequency where ``|H(j 2 pi f)| = |H(0)| / sqrt(2)`` (log grid of ``n`` points
    from ``1e-4 Hz`` to ``f_max_hz``, the crossing refined by Brent's method:
    :func:`mmtool.lti.bandwidth.bandwidth`); ``inf`` if the magnitude stays above that level
    up to ``f_max_hz``.
    """
    try:
        return bandwidth((num, den), f_min_hz=1e-4, f_max_hz=f_max_hz, n=n).bandwidth_hz
    except DataError as e:
        raise DataError(f"cutoff_hz: {e}") from None


def relative_improvement(ours: float | None, other: float | None, *, higher_is_better: bool) -> float | None:
    """Relative improvement of ``ours`` over ``other`` in percent (the paper's table).

    Lower-is-better metrics (times, errors): ``100 (other - ours) / other``;
    higher-is-better (bandwidth): ``100 (ours - other) / other``.  ``None`` when a
    value is missing or ``other`` is 0.
    """
    if ours is None or other is None or not (math.isfinite(ours) and math.isfinite(other)) or other == 0:
        return None
    if higher_is_better:
        return 100.0 * (ours - other) / other
    return 100.0 * (other - ours) / other


def quintic(t, t0: float, duration: float, y0: float, y1: float) -> np.ndarray:
    """Fifth-order polynomial transition from ``y0`` to ``y1`` starting at ``t0``, lasting ``duration``.

    ``y = y0 + (y1 - y0) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = clip((t - t0)/duration, 0, 1)``:
    zero velocity and acceleration at both ends.
    """
    if not duration > 0:
        raise OptionError(f"quintic: duration must be > 0 s, got {duration!r}")
    s = np.clip((np.asarray(t, dtype=float) - t0) / duration, 0.0, 1.0)
    return y0 + (y1 - y0) * s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def spiral(t, *, pitch: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Archimedean spiral ``r = pitch theta / (2 pi)`` traversed at (asymptotically) constant speed.

    ``theta(t) = sqrt(4 pi speed t / pitch)`` (arc length ``~ pitch theta^2 / (4 pi)``).

    Parameters
    ----------
    t : array_like
        Time since the search started [s] (>= 0).
    pitch : float
        Distance between turns [m].
    speed : float
        Path speed [m/s].

    Returns
    -------
    x, y : ndarray
        Lateral offsets [m].
    """
    if not (pitch > 0 and speed > 0):
        raise OptionError(f"spiral: pitch and speed must be > 0, got {pitch!r} m, {speed!r} m/s")
    t = np.maximum(np.asarray(t, dtype=float), 0.0)
    th = np.sqrt(4.0 * math.pi * speed * t / pitch)
    r = pitch * th / (2.0 * math.pi)
    return r * np.cos(th), r * np.sin(th)
