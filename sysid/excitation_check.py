"""Persistent-excitation check of a recording before a fit (:func:`check_excitation`).

Every physical-parameter estimator refuses an input that cannot excite its model (constant,
too short, too few spectral lines), naming the experiment, the rule and the fix, and warns
when an identified frequency lies outside the excited band (:func:`_band_warning`).  The
excitation *signals* themselves are designed in :mod:`mmtool.sysid.excitation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import DataError
from .arguments import _name
from .experiment import Experiment
from .plausibility import _check_magnitude

__all__ = ["ExcitationInfo", "check_excitation"]


@dataclass(frozen=True)
class ExcitationInfo:
    """What :func:`check_excitation` found.

    Attributes
    ----------
    lines : int
        Number of distinct spectral lines of the input (a contiguous band of
        ``w`` frequency bins counts ``round(w / 8)``, the Blackman-Harris main-lobe width).
    required : int
        Lines needed for the number of transfer-function coefficients: ``ceil(p / 2)``.
    band_hz : (float, float)
        Excited band [Hz]: the 1 % and 99 % quantiles of the input's amplitude spectrum
        ``|U(f)|`` (unwindowed).
    """

    lines: int
    required: int
    band_hz: tuple[float, float]


def _blackman_harris(n: int) -> np.ndarray:
    """4-term Blackman-Harris window (periodic), one cosine evaluation (Chebyshev recurrence)."""
    c1 = np.cos(2.0 * np.pi * np.arange(n) / n)
    c2 = 2.0 * c1 * c1 - 1.0
    c3 = (2.0 * c2 - 1.0) * c1            # cos 3x = 4 cos^3 x - 3 cos x
    return 0.35875 - 0.48829 * c1 + 0.14128 * c2 - 0.01168 * c3


def check_excitation(exp: Experiment, n_coef: int, *, model: str, index: int = 0) -> ExcitationInfo:
    """Raise :class:`DataError` if ``exp.u`` cannot excite a model with ``n_coef`` coefficients.

    Rules (each error names ``Experiment.name``, the rule and the fix):

    1. the input must not be constant (a single distinct value), the output must respond;
    2. at least ``4 n_coef`` samples;
    3. persistent excitation (checked per experiment: in a joint fit a record that does not
       excite the model on its own is almost always a wrong column or a failed run): a model
       with ``p`` free transfer-function coefficients needs an input whose spectrum holds
       at least ``ceil(p / 2)`` distinct sinusoids (Söderström & Stoica, System
       Identification, 1989, sec. 5.4).  Lines are counted in the periodogram of the input
       with a 4-term Blackman-Harris window (side lobes below -92 dB, main lobe 8 bins wide)
       as bins within 60 dB of the peak, leaving out the lowest 4 bins (not resolved from an
       offset over the record); a contiguous band of ``w`` bins counts ``round(w / 8)``, so
       a pure sine counts once and a sweep many times.

    Parameters
    ----------
    exp : Experiment
        The recording.
    n_coef : int
        Free transfer-function coefficients of the model (lowpass2: 3; constrained flexure: 3;
        flexure in free air: 2).
    model : str
        Model name for the message.
    """
    name = _name(exp, index)
    u = np.asarray(exp.u, dtype=float)
    y = np.asarray(exp.y, dtype=float)
    for what, v in (("input", u), ("output", y)):
        _check_magnitude(v, f"{name}: the {what}")
    if u.size < 4 * n_coef:
        raise DataError(f"{name}: only {u.size} samples; the {model} model needs at least {4 * n_coef}; "
                        f"record longer")
    if np.ptp(u) <= 1e-12 * max(1.0, float(np.max(np.abs(u)))):
        raise DataError(f"{name}: the input is constant ({u[0]:g}), it does not excite the {model} model; "
                        f"record a sine sweep (mmtool chirp) or check the input column")
    if np.ptp(y) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
        raise DataError(f"{name}: the output is constant ({y[0]:g}), the system did not respond; "
                        f"check the output column and that the system was enabled")
    win = _blackman_harris(u.size)
    uc = u - float(win @ u) / float(win.sum())     # window-weighted mean: no DC leakage
    P = np.abs(np.fft.rfft(uc * win)) ** 2
    P[:4] = 0.0                                    # not resolved from an offset in T
    f = np.fft.rfftfreq(uc.size, exp.dt)
    strong = P >= 1e-6 * P.max() if P.max() > 0 else np.zeros(P.size, dtype=bool)
    edges = np.diff(np.concatenate(([0], strong.view(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    lines = int(sum(max(1, int((b - a) / 8 + 0.5)) for a, b in zip(starts, stops)))
    required = math.ceil(n_coef / 2)
    # the band from the unwindowed amplitude spectrum (a Hann window would hide a sweep's
    # ends; amplitude rather than power so that a position sweep (1/f) keeps its top end)
    cum = np.cumsum(np.abs(np.fft.rfft(u - u.mean())))
    cum[0] = 0.0
    cum /= cum[-1]
    band = (float(f[np.searchsorted(cum, 0.01)]), float(f[min(np.searchsorted(cum, 0.99), f.size - 1)]))
    if lines < required:
        peaks = [float(f[a + int(np.argmax(P[a:b]))]) for a, b in zip(starts, stops)][:3]
        at = f" (at {', '.join(f'{p:.4g}' for p in peaks)} Hz)" if peaks else ""
        raise DataError(
            f"{name}: the input spectrum is too narrow for the {model} model: it holds {lines} distinct "
            f"frequency line(s){at} but {n_coef} coefficients need at "
            f"least {required} (persistent excitation); excite a band, e.g. a sine sweep over the "
            f"expected bandwidth (mmtool chirp)")
    return ExcitationInfo(lines=lines, required=required, band_hz=band)


def _band_warning(freq_hz: float, what: str, infos: Sequence[ExcitationInfo]) -> tuple[str, ...]:
    lo = min(i.band_hz[0] for i in infos)
    hi = max(i.band_hz[1] for i in infos)
    if math.isfinite(freq_hz) and not (lo <= freq_hz <= hi):
        return (f"{what} = {freq_hz:.4g} Hz lies outside the excited band {lo:.4g}-{hi:.4g} Hz "
                f"(1-99 % quantiles of the input amplitude spectrum); the estimate extrapolates - excite around it",)
    return ()
