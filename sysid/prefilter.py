"""Prefilters of SRIVC and LS-SVF: discretised banks ``s^k / A(s)``, root reflection, SVF pole.

The SRIVC iterations filter with ``s^k / A_hat(s)``, the LS-SVF start with the state-variable
filter ``s^k / (s + lambda)^n`` (``k = 0..n``); both banks are one state-space system
(:func:`_filter_bank`).  An unstable ``A_hat`` is reflected into the left half plane before it
is used as a filter (:func:`_stabilize`); the SVF pole ``lambda`` defaults to the data
bandwidth (:func:`_rms_frequency`).

How the sampled signals are filtered (the intersample question)
-----------------------------------------------------------------
Every filter ``s^k/A_hat(s)`` is discretised exactly under the chosen intersample assumption
(:func:`mmtool.sysid.simulate.discretize_ss`) and applied with :func:`scipy.signal.lfilter`
(O(N) per regressor).  The *output* ``y`` is a sampled continuous signal whose intersample
behaviour is unknown; mmtool filters it with the **same** discrete filters as the input.
This is a deliberate choice, not an approximation of convenience: discretisation is linear,
so ``sum_i a_i [s^(n-i)/A_hat]_d = [A/A_hat]_d``, which is the identity when ``A_hat = A``.
Hence for data obeying ``y = [B/A]_d u`` (exact sampled response to a held / piecewise-linear
input) the true parameters are an exact fixed point of the iteration, noise-free data are
recovered to round-off, and with noise the estimator stays consistent (the setting analysed
by Pan, González, Welsh & Rojas, "Consistency analysis of the simplified refined instrumental
variable method for continuous-time systems", Automatica, 2020).  The price is that the
intersample assumption matters: fitting zoh data with foh (or vice versa) biases the
estimate at low sample rates.  The LS-SVF *start*, which has no exact fixed point anyway,
interpolates ``y`` linearly (foh), the better approximation of a smooth signal.

Orders >= 3 with distinct poles are filtered in parallel (modal) form, orders 1-2 and
repeated poles in direct form (see :mod:`mmtool.sysid.simulate`).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .experiment import Experiment
from .simulate import discretize_ss

__all__: list[str] = []  # internal to mmtool.sysid.srivc


def _companion(den: np.ndarray):
    """Controllable canonical form of ``1/den``: states [z, z', .., z^(n-1)]."""
    n = den.size - 1
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    return A, B


def _bank_ss(den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of the filters ``s^k / den(s)``, ``k = 0..n`` (den monic), one per row of ``C``."""
    n = den.size - 1
    A, B = _companion(den)
    C = np.zeros((n + 1, n))
    C[:n, :] = np.eye(n)
    C[n, :] = -den[:0:-1]
    D = np.zeros(n + 1)
    D[n] = 1.0
    return A, B, C, D


def _filter_bank(den: np.ndarray, dt: float, intersample: str):
    """Discrete filters of ``s^k / den(s)``, ``k = 0..n`` (den monic)."""
    return discretize_ss(*_bank_ss(den), dt, intersample)


def _stabilize(den: np.ndarray, t_max: float) -> tuple[np.ndarray, bool]:
    """Reflect the unstable roots of the monic ``den`` into the left half plane (``s -> -conj(s)``).

    Only roots that grow by more than 10 % over the longest record (``Re > 0.1 / t_max``) are
    reflected: a filter over a finite record does not need more, and an integrator (a root at
    the origin within round-off) must stay where it is for the fixed point to stay exact.
    """
    r = np.roots(den)
    bad = r.real > 0.1 / t_max
    if not np.any(bad):
        return den, False
    r = np.where(bad, -r.real + 1j * r.imag, r)
    return np.real(np.poly(r)), True


def _rms_frequency(ys: Sequence[np.ndarray], us: Sequence[np.ndarray],
                   exps: Sequence[Experiment]) -> float:
    """SVF pole from the data bandwidth [rad/s]: the larger of the rms frequencies of ``y`` and
    ``u`` (median over experiments).

    ``w_rms(x) = sqrt(mean((dx/dt)^2) / var(x))`` with first differences.  The output alone
    underestimates the band when the input carries much low-frequency power through a large
    DC gain; the input band is where the data inform the model.  Clipped to
    ``[20 pi / T_max, 0.5 pi / dt_min]``.  Noise raises it, which is harmless for a start.
    """
    def wrms(x0: np.ndarray, dt: float) -> float | None:
        x = x0 - x0.mean()
        vx = float(np.dot(x, x))
        if vx <= 0 or x.size < 3:
            return None
        dx = np.diff(x0) / dt
        return math.sqrt(float(np.dot(dx, dx)) / (x.size - 1) / (vx / x.size))

    w = []
    for y0, u0, e in zip(ys, us, exps):
        cand = [v for v in (wrms(y0, e.dt), wrms(u0, e.dt)) if v is not None]
        if cand:
            w.append(max(cand))
    if not w:
        return float("nan")
    lam = float(np.median(w))
    dtmin = min(e.dt for e in exps)
    tmax = max(e.n_samples * e.dt for e in exps)
    return float(np.clip(lam, 20 * math.pi / tmax, 0.5 * math.pi / dtmin))
