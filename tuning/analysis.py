"""Closed-loop figures of one design: exact norms per channel, stability, -3 dB bandwidth, step overshoot.

:func:`analyse` judges a design independently of the optimizer that produced it: the
closed loop is rebuilt from the contract gains, its H-infinity norms are exact (SLICOT
AB13DD, :mod:`~mmtool.tuning.hinfnorm`) and the ``F_des -> F`` bandwidth is
:func:`mmtool.lti.bandwidth.bandwidth` with that exact peak (docs/tuning.md, section 5).
:func:`step_overshoot` is the measure of the manual lf recipe (:mod:`~mmtool.tuning.manual`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import scipy.linalg

from ..architectures.registry import get
from ..errors import DataError, UnstableError
from ..lti.bandwidth import Bandwidth, bandwidth
from ..models import AxisPlant
from .hinfnorm import hinf_norm, spectral_abscissa
from .loops import closed_loop_matrices
from .synthesis import synthesis_plant
from .weights import WeightSet

__all__ = ["LoopAnalysis", "analyse", "step_overshoot"]


def step_overshoot(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, *,
                   t_end: float | None = None) -> float:
    """Relative overshoot ``max(y) / y(inf) - 1`` of the unit step response of a stable SISO system.

    Exact response on a 0.1 ms grid over the first 2 s and a coarser one up to ``t_end``
    (default: 8 time constants of the slowest pole, at most 120 s): modal form
    ``y(t) = D + sum_i r_i (exp(l_i t) - 1) / l_i`` (vectorized), or exact ZOH propagation with
    the matrix exponential when the eigenvectors are ill-conditioned.
    """
    A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
    D = float(np.asarray(D).ravel()[0])
    n = A.shape[0]
    if n == 0:
        return 0.0
    lam, V = np.linalg.eig(A)
    if np.max(lam.real) >= 0:
        raise UnstableError("step response of an unstable loop requested")
    yinf = D - float((C @ np.linalg.solve(A, B)).ravel()[0])
    if t_end is None:
        t_end = min(max(8.0 / float(np.min(-lam.real)), 2.0), 120.0)
    t1 = np.arange(0.0, min(2.0, t_end) + 1e-4, 1e-4)
    t = np.concatenate([t1, np.linspace(t1[-1], t_end, 20001)[1:]]) if t_end > t1[-1] else t1
    if np.linalg.cond(V) < 1e8:
        r = (C @ V).ravel() * np.linalg.solve(V, B).ravel()
        ymax = -math.inf
        for chunk in np.array_split(t, max(1, t.size // 8192)):
            y = D + np.real(((np.exp(np.outer(chunk, lam)) - 1.0) / lam) @ r)
            ymax = max(ymax, float(np.max(y)))
        return ymax / yinf - 1.0
    ymax = max(D, 0.0)  # fallback: ZOH propagation on the two uniform grids
    x = np.zeros(n)
    c = C.ravel()
    for tt in (t1, t[t1.size - 1:]):
        if tt.size < 2:
            continue
        dt = float(tt[1] - tt[0])
        M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
        Ad, Bd = M[:n, :n], M[:n, n]
        for _ in range(tt.size - 1):
            x = Ad @ x + Bd
            ymax = max(ymax, float(c @ x) + D)
    return ymax / yinf - 1.0


@dataclass(frozen=True)
class LoopAnalysis:
    """Closed-loop figures of one design on one plant.

    Attributes
    ----------
    gamma : float
        Exact ``||T_{r -> z}||_inf`` (AB13DD) on the closed loop rebuilt from the contract gains.
    channel_norms : dict
        ``||T_{r -> p_i}||_inf`` per performance output.
    binding : tuple of str
        The channels whose norm is within 1 % of ``gamma`` (the constraints that bind).
    stable : bool
        Every closed-loop pole in the open left half-plane.
    abscissa : float
        Spectral abscissa of the closed loop [1/s].
    bandwidth : Bandwidth
        -3 dB figures of ``F_des -> F`` (first crossing, last crossing, resonance peak, dip).
    peak_hz : float
        Frequency of the worst performance peak [Hz].
    loop_abscissa : float
        Spectral abscissa of the physical closed loop (plant + controller, no weights) [1/s].
    """

    gamma: float
    channel_norms: dict[str, float]
    binding: tuple[str, ...]
    stable: bool
    abscissa: float
    bandwidth: Bandwidth
    peak_hz: float
    loop_abscissa: float

    @property
    def bandwidth_hz(self) -> float:
        return self.bandwidth.bandwidth_hz

    @property
    def peak_db(self) -> float:
        return self.bandwidth.peak_db

    def to_dict(self) -> dict[str, Any]:
        return {"gamma": self.gamma, "channel_norms": dict(self.channel_norms), "binding": list(self.binding),
                "stable": self.stable, "abscissa": self.abscissa, "loop_abscissa": self.loop_abscissa,
                **self.bandwidth.to_dict(), "peak_hz": self.peak_hz}


def analyse(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet) -> LoopAnalysis:
    """Exact norm per channel, stability and the ``F_des -> F`` bandwidth of a design.

    Independent of the optimizer: the closed loop is built from the contract gains
    with the architecture's LTI controller (:meth:`~mmtool.architectures.spec.Architecture.matrices`).
    """
    sp = synthesis_plant(axis, arch, weights)
    Acl, Bcl, Ccl, Dcl = sp.close(*get(arch).matrices(gains))
    alpha = spectral_abscissa(Acl)
    full = hinf_norm((Acl, Bcl, Ccl, Dcl))
    norms = {}
    for i, name in enumerate(sp.z_names):
        norms[name] = hinf_norm((Acl, Bcl, Ccl[[i]], Dcl[[i]])).gamma
    binding = tuple(k for k, v in norms.items() if v >= 0.99 * full.gamma)
    A, B, C, D = closed_loop_matrices(axis, arch, gains, outputs=["F"])
    loop_alpha = spectral_abscissa(A)
    stable = bool(alpha < 0 and loop_alpha < 0)
    if stable:
        siso = (A, B[:, [0]], C, D[:, [0]])
        nr = hinf_norm(siso)
        try:
            bw = bandwidth(siso, peak=(nr.gamma, nr.peak_hz))
        except DataError as e:
            raise UnstableError(f"closed loop F_des -> F: {e}") from None
    else:
        bw = Bandwidth(math.nan, (), math.nan, math.nan, None, None)
    return LoopAnalysis(gamma=full.gamma, channel_norms=norms, binding=binding, stable=stable,
                        abscissa=alpha, bandwidth=bw, peak_hz=full.peak_hz, loop_abscissa=loop_alpha)
