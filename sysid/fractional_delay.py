"""Exact sampled-data simulation and prefiltering with an input delay (whole and fractional samples).

A CT system ``G(s) = C (sI - A)^-1 B + D`` driven by the sampled input ``u`` under the hold
model of :mod:`mmtool.sysid.simulate`, delayed by ``tau = (k + f) dt`` (``k`` whole samples,
``0 <= f < 1``), i.e. by ``u_d(t) = u(t - tau)`` for ``t >= tau`` and ``u_d = 0`` before (the
system is at rest until the delayed input starts), is simulated *exactly* at the samples.

Whole samples (``f = 0``) shift the undelayed output by ``k`` samples.  A fraction ``f > 0``
is the modified z-transform (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*,
3rd ed., section 4.6 "the modified z-transform" / delay in discrete equivalents): with
``s = (1 - f) dt`` the output at ``t_i = i dt`` is the continuous output of the *undelayed*
system a time ``s`` after sample ``j = i - 1 - k``::

    y_d[i] = y_c(j dt + s),   y_c(j dt + s) = C x(j dt + s) + D u(j dt + s),

and the state between samples follows from the hold:

``"zoh"``  ``x(j dt + s) = Phi_s x[j] + G0_s u[j]``, ``u(j dt + s) = u[j]``;
``"foh"``  ``x(j dt + s) = Phi_s x[j] + G0_s u[j] + f1 G1_s (u[j+1] - u[j])``,
           ``u(j dt + s) = u[j] + f1 (u[j+1] - u[j])``, ``f1 = s / dt``;

``Phi_s = expm(A s)``, ``G0_s``, ``G1_s`` the hold integrals over ``s`` (one matrix exponential,
:func:`mmtool.sysid.simulate._hold_matrices`).  So the delayed output is the ordinary exact
discrete filter of ``u`` (same poles) with the output row ``C Phi_s`` and feedthrough
``C G0_s + D`` (foh: plus a term in ``u[j+1]``), shifted by ``k + 1`` samples: O(N), no
approximation (no Pade, no interpolation of the output) and no N x N matrix.

The prefilters of SRIVC (:mod:`mmtool.sysid.prefilter`) filter the *input* through the same
construction (:func:`delayed_bank`), which keeps the exact fixed point of the iteration
(``[A/A]_d y = y``) for data that obey the delayed model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import OptionError
from ..lti.blas import one_blas_thread
from .prefilter import _bank_ss, _companion
from .simulate import (DiscreteFilter, _hold_matrices, _siso_ss, _tf_arrays, check_intersample, discretize_ss,
                       lsim_ct)

__all__ = ["check_delay", "delayed_bank", "lsim_delayed", "split_delay"]


def check_delay(delay: object, where: str = "delay") -> float:
    """Return ``delay`` [s] as a float if it is a finite number >= 0; raise :class:`OptionError` otherwise."""
    if isinstance(delay, bool) or not isinstance(delay, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(delay)) or float(delay) < 0:
        raise OptionError(f"{where}: the input delay must be a finite number of seconds >= 0, got {delay!r}; "
                          f"give e.g. 0.004, or 0 for none")
    return float(delay)


def split_delay(delay: float, dt: float) -> tuple[int, float]:
    """``(k, f)`` with ``delay = (k + f) dt``, ``k`` whole samples and ``0 <= f < 1`` (fractions
    within 1e-9 of a whole sample are rounded to it)."""
    d = delay / dt
    k = int(math.floor(d))
    f = d - k
    if f < 1e-9:
        f = 0.0
    elif f > 1.0 - 1e-9:
        k, f = k + 1, 0.0
    return k, f


@dataclass(frozen=True)
class _DelayedFilter:
    """``y[i] = z[i - shift]`` (0 before), ``z[j] = filt(u)[j] + g u[j+1]`` (``g`` only for foh)."""

    filt: DiscreteFilter
    shift: int
    g: float = 0.0
    modal = None  # apply_bank filters it on its own

    def apply(self, u: np.ndarray) -> np.ndarray:
        z = self.filt.apply(u)
        N = u.shape[0]
        if self.g != 0.0 and N > 1:
            z = z.copy()
            z[:-1] += self.g * u[1:]   # z[N-1] is shifted out (shift >= 1 whenever g != 0)
        if self.shift == 0:
            return z
        y = np.zeros(N)
        if self.shift < N:
            y[self.shift:] = z[:N - self.shift]
        return y


def delayed_ss(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float,
               intersample: str, delay: float) -> list:
    """Exact discrete filters of ``C (sI-A)^-1 B + D`` with the input delayed by ``delay`` [s].

    Same arguments as :func:`mmtool.sysid.simulate.discretize_ss` plus ``delay`` >= 0 [s].
    Returns objects with ``.apply(u)`` (and ``.modal = None``), one per row of ``C``;
    with ``delay == 0`` exactly the filters of :func:`~mmtool.sysid.simulate.discretize_ss`.
    """
    check_intersample(intersample)
    A, B, C, D = _siso_ss(A, B, C, D)
    n = A.shape[0]
    k, f = split_delay(delay, dt)
    if f == 0.0:
        base = discretize_ss(A, B, C, D, dt, intersample)
        return base if k == 0 else [_DelayedFilter(b, k) for b in base]
    s = (1.0 - f) * dt
    f1 = s / dt
    Phi_s, G0_s, G1_s = _hold_matrices(A, B, s, intersample)
    Cs = C @ Phi_s
    if intersample == "zoh":
        Ds = C @ G0_s[:, 0] + D
        g = np.zeros(C.shape[0])
    else:
        # the ramp over s is f1 of the ramp over a whole sample: G1 over s scales by f1
        G1 = f1 * G1_s[:, 0]
        Ds = C @ (G0_s[:, 0] - G1) + D * (1.0 - f1)
        g = C @ G1 + D * f1
    base = discretize_ss(A, B, Cs, Ds, dt, intersample)
    return [_DelayedFilter(b, k + 1, float(gi)) for b, gi in zip(base, g)]


def delayed_bank(den: np.ndarray, dt: float, intersample: str, delay: float) -> list:
    """Filters ``s^j / den(s)``, ``j = 0..n`` (den monic) with the input delayed by ``delay`` [s]:
    the input side of the SRIVC prefilter bank (:func:`mmtool.sysid.prefilter._filter_bank`)."""
    return delayed_ss(*_bank_ss(den), dt, intersample, delay)


def lsim_delayed(num, den, u, dt: float, *, intersample: str = "zoh", delay: float = 0.0) -> np.ndarray:
    """Simulate ``num(s)/den(s) e^(-delay s)`` exactly at the samples of ``u`` (zero initial state).

    Parameters
    ----------
    num, den : array_like
        CT transfer function, descending powers of ``s`` (proper).
    u : array_like, shape (N,)
        Input samples at ``t = k dt``.
    dt : float
        Sample period [s].
    intersample : {"zoh", "foh"}
        Input behaviour between samples.
    delay : float
        Input delay [s] >= 0; the delayed input is 0 before ``t = delay``.

    Returns
    -------
    numpy.ndarray, shape (N,)
        With ``delay == 0`` exactly :func:`mmtool.sysid.simulate.lsim_ct`.
    """
    delay = check_delay(delay)
    if delay == 0.0:
        return lsim_ct(num, den, u, dt, intersample=intersample)
    u = np.asarray(u, dtype=float)
    num, den = _tf_arrays(num, den, "lsim_delayed")
    num = num / den[0]
    den = den / den[0]
    n = den.size - 1
    k, f = split_delay(delay, dt)
    if n == 0:  # a static gain: the delayed input at the samples, u_d(i dt) = u(i dt - delay)
        uu = np.r_[u, u[-1:]] if u.size else u
        z = uu[:-1] if intersample == "zoh" or f == 0 else uu[:-1] + (1.0 - f) * (uu[1:] - uu[:-1])
        return _DelayedFilter(DiscreteFilter(np.array([num[0]]), np.array([1.0])), k + (f > 0)).apply(z)
    nump = np.zeros(n + 1)
    nump[n + 1 - num.size:] = num
    d = nump[0]
    A, B = _companion(den)
    C = (nump[:0:-1] - d * den[:0:-1])[None, :]
    with one_blas_thread():
        filt = delayed_ss(A, B, C, np.array([d]), dt, intersample, delay)[0]
    return filt.apply(u)
