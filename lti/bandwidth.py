"""-3 dB crossing analysis of a SISO system: bandwidth, every crossing, resonance peak, shoulder.

One definition for every bandwidth mmtool reports (docs/tuning.md, section 5; the
emulated experiments' cutoff, docs/experiments.md): the first frequency where
``|H(j w)| = |H(0)| / sqrt(2)``, found on a log grid and refined by Brent's method
(Brent's method on ``log f``, :func:`mmtool.lti.roots.find_root`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import DataError
from .freqresp import StateSpaceResponse, tf_freqresp
from .roots import find_root, golden_max

__all__ = ["Bandwidth", "bandwidth"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Bandwidth:
    """-3 dB figures of a SISO system ``H``.

    Attributes
    ----------
    bandwidth_hz : float
        First frequency where ``|H| = |H(0)|/sqrt(2)`` [Hz] (``inf``: never below up to the
        grid's end; the grid's first frequency if ``|H|`` is below already there).
    crossings_hz : tuple of float
        Every crossing of that level up to the grid's end [Hz] (more than one: ``|H|`` rises
        above -3 dB again, e.g. at a resonance).
    peak_db, peak_hz : float
        Resonance peak ``20 log10(max |H| / |H(0)|)`` [dB] (0: none) and its frequency [Hz]
        (0 when there is no peak above the DC gain).
    shoulder_db, shoulder_hz : float or None
        The lowest local minimum of ``20 log10(|H|/|H(0)|)`` on the grid below ``bandwidth_hz``
        (a plateau or dip that stays above -3 dB) and its frequency [Hz]; ``None`` if ``|H|``
        falls monotonically.  A shoulder close to -3 dB means the -3 dB bandwidth would jump
        down to ``shoulder_hz`` under a small change.
    """

    bandwidth_hz: float
    crossings_hz: tuple[float, ...]
    peak_db: float
    peak_hz: float
    shoulder_db: float | None
    shoulder_hz: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (non-finite floats become ``None`` in :func:`mmtool.io.write_json`)."""
        return {"bandwidth_hz": self.bandwidth_hz, "crossings_hz": list(self.crossings_hz),
                "peak_db": self.peak_db, "peak_hz": self.peak_hz,
                "shoulder_db": self.shoulder_db, "shoulder_hz": self.shoulder_hz}


def _siso(system: Sequence[Any]) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
    """``(H(w), |H(0)|)`` of ``(num, den)`` or ``(A, B, C, D)``; ``H`` maps ``w`` [rad/s] to complex."""
    if not isinstance(system, (tuple, list)) or len(system) not in (2, 4):
        raise DataError(f"bandwidth: got a {type(system).__name__}; give the system as a tuple (num, den) "
                        f"or (A, B, C, D)")
    if len(system) == 2:
        num = np.atleast_1d(np.asarray(system[0], dtype=float))
        den = np.atleast_1d(np.asarray(system[1], dtype=float))
        dc = abs(num[-1] / den[-1]) if den[-1] != 0 else math.inf
        return (lambda w: tf_freqresp(num, den, w)), float(dc)
    resp = StateSpaceResponse(*system)
    if resp.shape != (1, 1):
        raise DataError(f"bandwidth: the system has {resp.shape[0]} outputs and {resp.shape[1]} inputs; "
                        f"select one of each (B[:, [j]], C[[i]], D[[i]][:, [j]])")
    with np.errstate(divide="ignore", invalid="ignore"):
        dc = abs(resp(np.array([0.0]))[0, 0, 0])
    return (lambda w: resp(w)[:, 0, 0]), float(dc)


def bandwidth(system: Sequence[Any], *, f_min_hz: float = 1e-3, f_max_hz: float = 1e3, n: int = 1500,
              peak: tuple[float, float] | None = None, xtol: float = 1e-12) -> Bandwidth:
    """-3 dB bandwidth, every crossing, resonance peak and shoulder of a stable SISO system.

    Parameters
    ----------
    system : (num, den) or (A, B, C, D)
        Transfer function in ``s`` (coefficients in descending powers) or state space with one
        input and one output (the conventions of :mod:`scipy.signal`).  Continuous time.
    f_min_hz, f_max_hz : float
        Range of the log grid [Hz].
    n : int
        Grid points; every crossing of ``|H(0)|/sqrt(2)`` between two of them is refined by
        Brent's method on ``log f``.
    peak : (float, float), optional
        ``(max |H|, its frequency [Hz])`` when the caller has the exact peak (the H-infinity
        norm of a stable system); default: the largest ``|H|`` on the grid, refined by a bounded
        Brent search between its neighbours (to ``1e-9`` in ``log f``: the location of a maximum
        is defined to about the square root of the round-off only).
    xtol : float
        Absolute tolerance of the crossings in ``log f`` (``1e-12``: relative ``1e-12`` in ``f``).

    Raises
    ------
    DataError
        The DC gain ``|H(0)|`` is zero or not finite (the -3 dB level is undefined), or the
        system is not SISO.
    """
    h, dc = _siso(system)
    if not (dc > 0 and math.isfinite(dc)):
        raise DataError(f"DC gain |H(0)| = {dc:g} is not finite and positive, so the -3 dB bandwidth is "
                        f"undefined (a pole or a zero at s = 0); give a system with a finite nonzero DC gain")
    level = dc / math.sqrt(2.0)
    f = np.geomspace(f_min_hz, f_max_hz, n)
    mag = np.abs(h(_TWO_PI * f))

    def at(lf: float) -> float:
        return float(abs(h(np.array([_TWO_PI * math.exp(lf)]))[0]))

    below = mag < level
    flips = np.nonzero(below[1:] != below[:-1])[0] + 1
    crossings = tuple(math.exp(find_root(lambda lf: at(lf) - level, math.log(f[i - 1]), math.log(f[i]), xtol=xtol))
                      for i in flips)
    if below[0]:
        crossings = (float(f_min_hz),) + crossings
    bw = crossings[0] if crossings else math.inf
    k_end = int(np.argmax(below)) if below.any() else n
    seg = mag[:k_end]
    loc = [i for i in range(1, seg.size - 1) if seg[i] < seg[i - 1] and seg[i] <= seg[i + 1]]
    if loc:
        j = min(loc, key=lambda i: seg[i])
        shoulder_db, shoulder_hz = 20.0 * math.log10(seg[j] / dc), float(f[j])
    else:
        shoulder_db = shoulder_hz = None
    if peak is None:
        k = int(np.argmax(mag))
        pk, pk_hz = float(mag[k]), float(f[k])
        if 0 < k < n - 1:
            lf_pk, v = golden_max(at, math.log(f[k - 1]), math.log(f[k + 1]), xtol=1e-9)
            if v > pk:
                pk, pk_hz = float(v), math.exp(lf_pk)
    else:
        pk, pk_hz = float(peak[0]), float(peak[1])
    top = max(pk, dc)
    return Bandwidth(bandwidth_hz=bw, crossings_hz=crossings, peak_db=20.0 * math.log10(top / dc),
                     peak_hz=pk_hz if pk > dc else 0.0, shoulder_db=shoulder_db, shoulder_hz=shoulder_hz)
