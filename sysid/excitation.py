"""Excitation signals for identification: sine sweeps (chirps) with fades and rest segments.

A chirp here is ``u(t) = offset + amplitude * w(tau) * sin(phi(tau))`` on the sweep
interval ``tau = t - t_start`` in ``[0, duration]``, preceded and followed by rest
segments where ``u = offset``.  The phase is in closed form (``phi(0) = 0``):

- linear:       ``f(tau) = f0 + (f1 - f0) tau / T``,
  ``phi(tau) = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T))``;
- logarithmic:  ``f(tau) = f0 k^(tau / T)``, ``k = f1 / f0``,
  ``phi(tau) = 2 pi f0 T (k^(tau / T) - 1) / ln k``
  (equal time per octave, the usual "exponential" sweep).

The window ``w`` is a raised cosine over ``fade`` seconds at each end
(``w = (1 - cos(pi tau / fade)) / 2``), so the signal starts and ends at rest with
zero value and zero slope relative to the offset; ``fade = 0`` gives a rectangular
window (the signal then starts with a slope).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import OptionError

__all__ = ["Chirp", "chirp", "chirp_phase", "chirp_frequency_hz", "METHODS"]

METHODS = ("linear", "logarithmic")


#: Most samples a sweep may have (t and u: 800 MB in memory; identification sweeps have 1e4-1e6).
MAX_SAMPLES = 50_000_000

def _check_method(method: str) -> str:
    if method not in METHODS:
        raise OptionError(f"method (--method): unknown chirp method {method!r}; use one of "
                          f"{', '.join(METHODS)}")
    return method


def chirp_frequency_hz(tau: np.ndarray | float, *, f0_hz: float, f1_hz: float, duration: float,
                       method: str = "linear") -> np.ndarray:
    """Instantaneous frequency [Hz] of the sweep at sweep time ``tau`` [s] (closed form)."""
    _check_method(method)
    tau = np.asarray(tau, dtype=float)
    if method == "linear":
        return f0_hz + (f1_hz - f0_hz) * tau / duration
    return f0_hz * (f1_hz / f0_hz) ** (tau / duration)


def chirp_phase(tau: np.ndarray | float, *, f0_hz: float, f1_hz: float, duration: float,
                method: str = "linear") -> np.ndarray:
    """Phase [rad] of the sweep at sweep time ``tau`` [s], ``phi(0) = 0`` (closed form)."""
    _check_method(method)
    tau = np.asarray(tau, dtype=float)
    if method == "linear":
        return 2.0 * np.pi * (f0_hz * tau + 0.5 * (f1_hz - f0_hz) * tau * tau / duration)
    lk = math.log(f1_hz / f0_hz)
    # expm1 keeps full relative precision near tau = 0
    return 2.0 * np.pi * f0_hz * duration / lk * np.expm1(lk * tau / duration)


@dataclass(frozen=True)
class Chirp:
    """A sampled sine sweep (see :func:`chirp`); arrays are read-only.

    Attributes
    ----------
    t : ndarray
        Time [s], ``k / rate_hz``.
    u : ndarray
        Signal, in the unit of ``amplitude`` (e.g. m/s for a velocity command).
    f_inst_hz : ndarray
        Instantaneous sweep frequency [Hz]; 0 in the rest segments.
    f0_hz, f1_hz, duration, rate_hz, amplitude, offset, method, fade, rest_before, rest_after
        The parameters the sweep was made with (SI units).
    """

    t: np.ndarray
    u: np.ndarray
    f_inst_hz: np.ndarray
    f0_hz: float
    f1_hz: float
    duration: float
    rate_hz: float
    amplitude: float
    offset: float
    method: str
    fade: float
    rest_before: float
    rest_after: float

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return 1.0 / self.rate_hz

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def sweep_start(self) -> float:
        """Time [s] at which the sweep starts (end of the first rest segment)."""
        return self.rest_before

    @property
    def sweep_end(self) -> float:
        """Time [s] at which the sweep ends."""
        return self.rest_before + self.duration

    def phase(self, t: np.ndarray | float) -> np.ndarray:
        """Closed-form sweep phase [rad] at times ``t`` [s] (0 before the sweep, held after it)."""
        tau = np.clip(np.asarray(t, dtype=float) - self.rest_before, 0.0, self.duration)
        return chirp_phase(tau, f0_hz=self.f0_hz, f1_hz=self.f1_hz, duration=self.duration,
                           method=self.method)

    def metadata(self) -> dict[str, Any]:
        """The parameters (JSON-ready, no samples)."""
        return {"kind": "chirp", "method": self.method, "f0_hz": self.f0_hz, "f1_hz": self.f1_hz,
                "duration": self.duration, "rate_hz": self.rate_hz, "amplitude": self.amplitude,
                "offset": self.offset, "fade": self.fade, "rest_before": self.rest_before,
                "rest_after": self.rest_after, "n_samples": self.n_samples,
                "total_duration": float(self.t[-1] - self.t[0])}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: :meth:`metadata` (the samples are in :meth:`table`)."""
        return self.metadata()

    def table(self) -> dict[str, np.ndarray]:
        """The columns written to a file: ``{"t": t, "u": u}``."""
        return {"t": self.t, "u": self.u}

    def summary(self) -> str:
        """One line describing the sweep."""
        rest = (f"{self.rest_before:g} s rest before, {self.rest_after:g} s after"
                if self.rest_before or self.rest_after else "no rest")
        return (f"{self.method} chirp {self.f0_hz:g}-{self.f1_hz:g} Hz over {self.duration:g} s, "
                f"amplitude {self.amplitude:g}, offset {self.offset:g}, {self.fade:g} s fades, "
                f"{rest}; {self.n_samples} samples at {self.rate_hz:g} Hz")


def _positive(name: str, flag: str, v: float, *, zero_ok: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise OptionError(f"{name} ({flag}): expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok):
        raise OptionError(f"{name} ({flag}): must be {'>= 0' if zero_ok else '> 0'} and finite, got {v:g}")
    return v


def chirp(*, f0_hz: float, f1_hz: float, duration: float, rate_hz: float, amplitude: float,
          offset: float = 0.0, method: str = "linear", fade: float | None = None,
          rest: float | tuple[float, float] = 1.0) -> Chirp:
    """A sampled sine sweep from ``f0_hz`` to ``f1_hz`` with raised-cosine fades and rest segments.

    Parameters
    ----------
    f0_hz, f1_hz : float
        Start and end frequency [Hz], ``0 < f0_hz < f1_hz < rate_hz / 2``.
    duration : float
        Duration of the sweep itself [s] (the rest segments come on top).
    rate_hz : float
        Sample rate [Hz].
    amplitude : float
        Peak amplitude (unit of the signal, e.g. 0.1 m/s for a velocity command), > 0.
    offset : float, default 0
        Constant added everywhere (the value at rest).
    method : {"linear", "logarithmic"}
        Frequency law of the sweep.
    fade : float, optional
        Raised-cosine fade-in and fade-out duration [s] at each end of the sweep,
        ``0 <= 2 fade <= duration``.  Default: 5 % of ``duration``.
    rest : float or (float, float), default 1.0
        Rest segment(s) [s] before and after the sweep (one value: both).

    Returns
    -------
    Chirp

    Raises
    ------
    OptionError
        A frequency, duration, rate, amplitude, fade or rest out of range, an unknown method.
    """
    _check_method(method)
    f0 = _positive("f0_hz", "--f0", f0_hz)
    f1 = _positive("f1_hz", "--f1", f1_hz)
    T = _positive("duration", "--duration", duration)
    fs = _positive("rate_hz", "--rate", rate_hz)
    A = _positive("amplitude", "--amplitude", amplitude)
    if isinstance(offset, bool) or not isinstance(offset, (int, float)) or not math.isfinite(offset):
        raise OptionError(f"offset (--offset): must be a finite number, got {offset!r}")
    if f1 <= f0:
        raise OptionError(f"f1_hz (--f1): the end frequency must be above the start frequency "
                          f"f0 = {f0:g} Hz, got {f1:g} Hz; swap them or raise --f1")
    if f1 >= fs / 2:
        raise OptionError(f"f1_hz (--f1): {f1:g} Hz is not below the Nyquist frequency "
                          f"{fs / 2:g} Hz of --rate {fs:g} Hz; raise --rate above {2 * f1:g} Hz "
                          f"(10x f1 is advisable) or lower --f1")
    fade_v = 0.05 * T if fade is None else _positive("fade", "--fade", fade, zero_ok=True)
    if 2 * fade_v > T:
        raise OptionError(f"fade (--fade): two fades of {fade_v:g} s do not fit in a "
                          f"{T:g} s sweep; use --fade <= {T / 2:g}")
    if isinstance(rest, (tuple, list)):
        if len(rest) != 2:
            raise OptionError(f"rest: give one duration or (before, after), got {rest!r}")
        rb, ra = (_positive("rest", "--rest", r, zero_ok=True) for r in rest)
    else:
        rb = ra = _positive("rest", "--rest", rest, zero_ok=True)
    total = rb + T + ra
    n = int(math.floor(total * fs * (1 + 1e-12))) + 1
    if T * fs < 10:
        raise OptionError(f"duration (--duration): a {T:g} s sweep at {fs:g} Hz has fewer than "
                          f"10 samples; lengthen it or raise --rate")
    if n > MAX_SAMPLES:
        raise OptionError(f"duration (--duration): {total:g} s at {fs:g} Hz are {n:.3g} samples, more than "
                          f"{MAX_SAMPLES:.0e} ({8 * MAX_SAMPLES / 1e6:.0f} MB per column, a CSV of hours to write); "
                          f"shorten --duration or --rest, or lower --rate")
    t = np.arange(n, dtype=float) / fs
    tau = t - rb
    inside = (tau >= 0.0) & (tau <= T)
    ti = tau[inside]
    phi = chirp_phase(ti, f0_hz=f0, f1_hz=f1, duration=T, method=method)
    w = np.ones_like(ti)
    if fade_v > 0:
        a = ti < fade_v
        w[a] = 0.5 * (1.0 - np.cos(np.pi * ti[a] / fade_v))
        b = ti > T - fade_v
        w[b] = 0.5 * (1.0 - np.cos(np.pi * (T - ti[b]) / fade_v))
    u = np.full(n, float(offset))
    u[inside] += A * w * np.sin(phi)
    f_inst = np.zeros(n)
    f_inst[inside] = chirp_frequency_hz(ti, f0_hz=f0, f1_hz=f1, duration=T, method=method)
    for a_ in (t, u, f_inst):
        a_.setflags(write=False)
    return Chirp(t=t, u=u, f_inst_hz=f_inst, f0_hz=f0, f1_hz=f1, duration=T, rate_hz=fs,
                 amplitude=A, offset=float(offset), method=method, fade=fade_v,
                 rest_before=rb, rest_after=ra)
