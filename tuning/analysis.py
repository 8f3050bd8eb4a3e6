"""Closed-loop figures of one design: exact norms per channel, stability, -3 dB bandwidth, step overshoot,
and the curves the report draws.

:func:`analyse` judges a design independently of the optimizer that produced it: the
closed loop is rebuilt from the contract gains, its H-infinity norms are exact (SLICOT
AB13DD, :mod:`~mmtool.tuning.hinfnorm`) and the ``F_des -> F`` bandwidth is
:func:`mmtool.lti.bandwidth.bandwidth` with that exact peak (docs/tuning.md, section 5).
:func:`step_overshoot` is the measure of the manual lf recipe (:mod:`~mmtool.tuning.manual`).

:func:`tune_curves` computes the curves a design is judged by -- the ``F_des -> F`` Bode, the
channel responses against their weights' bounds and the 20 N step -- once, in the tuning
layer, so that the report draws them from the tune JSON (key ``curves``) and re-derives
nothing (docs/contract.md, section 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..architectures.registry import get
from ..errors import DataError, UnstableError
from ..lti.bandwidth import Bandwidth, bandwidth
from ..lti.freqresp import ss_freqresp
from ..lti.hold import zoh
from ..models import AxisPlant
from .hinfnorm import hinf_norm, spectral_abscissa
from .loops import closed_loop_matrices
from .synthesis import synthesis_plant
from .weights import PAPER_F_DES, WeightSet

__all__ = ["LoopAnalysis", "analyse", "step_overshoot", "step_response", "TuneCurves", "tune_curves",
           "CURVE_F_RANGE_HZ", "CURVE_N_FREQ", "STEP_GRID_S", "CURVE_DIGITS"]

#: Frequency grid of the stored curves: ``CURVE_N_FREQ`` log-spaced points over this range [Hz].
CURVE_F_RANGE_HZ = (0.01, 1000.0)
CURVE_N_FREQ = 400

#: Time grid of the stored step: ``(t_switch, dt_fine, t_end, dt_coarse)`` [s] -- 1 ms steps up
#: to 0.3 s, 10 ms steps up to 5 s (the shortest and the longest window the report shows).
STEP_GRID_S = (0.3, 1e-3, 5.0, 1e-2)

#: Significant digits of the stored curves (small, deterministic files).
CURVE_DIGITS = 6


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
        return _modal_grid_max(t, lam, r, D) / yinf - 1.0
    # fallback: exact ZOH propagation on the same piecewise-uniform grid
    y = step_response(A, B, C, np.array([[D]]), t)[:, 0]
    return max(float(np.max(y)), 0.0) / yinf - 1.0


def _modal_grid_max(t: np.ndarray, lam: np.ndarray, r: np.ndarray, D: float, *, stride: int = 16) -> float:
    """``max_k y(t_k)`` of ``y(t) = D + Re sum_i r_i (exp(lam_i t) - 1) / lam_i`` over the grid ``t``
    [s] (increasing; every ``lam_i`` in the open left half-plane [1/s]), evaluated at every
    ``stride``-th point and, between two of those, at all points only where the step could
    exceed the largest value found.

    The bound: ``|y'(t)| = |Re sum_i r_i exp(lam_i t)| <= M_a = sum_i |r_i| exp(Re(lam_i) t_a)``
    for ``t >= t_a``, so on ``[t_a, t_b]`` (length ``h``) ``y <= (y(t_a) + y(t_b) + M_a h) / 2``.
    An interval whose bound stays below the coarse maximum cannot hold the grid maximum; the
    others are evaluated point by point, so the result is the maximum over the whole grid, as
    if every point had been evaluated (about 1/10 of the exponentials on the lf recipe's loops).
    """

    def y(tt: np.ndarray) -> np.ndarray:
        return D + np.real(((np.exp(np.outer(tt, lam)) - 1.0) / lam) @ r)

    coarse = np.arange(0, t.size, stride)
    if coarse[-1] != t.size - 1:
        coarse = np.append(coarse, t.size - 1)
    yc = y(t[coarse])
    best = float(np.max(yc))
    if coarse.size < 2:
        return best
    ta = t[coarse[:-1]]
    slope = np.exp(np.outer(ta, lam.real)) @ np.abs(r)
    bound = 0.5 * (yc[:-1] + yc[1:] + slope * (t[coarse[1:]] - ta))
    # a margin for the rounding of y (its terms reach |D| + 2 sum |r / lam| before they cancel)
    # and of the bound: an interval at the level is evaluated
    scale = abs(float(D)) + 2.0 * float(np.sum(np.abs(r / lam)))
    tol = 1e-12 * max(abs(best), float(np.max(np.abs(yc))), 1e-300) + 16.0 * np.finfo(float).eps * scale
    open_ = np.flatnonzero(bound >= best - tol)
    if open_.size:
        inner = np.concatenate([np.arange(coarse[k] + 1, coarse[k + 1]) for k in open_])
        if inner.size:
            for chunk in np.array_split(inner, max(1, inner.size // 8192)):
                best = max(best, float(np.max(y(t[chunk]))))
    return best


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


def analyse(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet, *,
            lag=None) -> LoopAnalysis:
    """Exact norm per channel, stability and the ``F_des -> F`` bandwidth of a design.

    Independent of the optimizer: the closed loop is built from the contract gains
    with the architecture's LTI controller (:meth:`~mmtool.architectures.spec.Architecture.matrices`),
    on the plant with the command delays ``lag`` (:class:`~mmtool.tuning.interface.CommandLag`).
    """
    sp = synthesis_plant(axis, arch, weights, lag=lag)
    Acl, Bcl, Ccl, Dcl = sp.close(*get(arch).matrices(gains))
    alpha = spectral_abscissa(Acl)
    full = hinf_norm((Acl, Bcl, Ccl, Dcl))
    norms = {}
    for i, name in enumerate(sp.z_names):
        norms[name] = hinf_norm((Acl, Bcl, Ccl[[i]], Dcl[[i]])).gamma
    binding = tuple(k for k, v in norms.items() if v >= 0.99 * full.gamma)
    A, B, C, D = closed_loop_matrices(axis, arch, gains, outputs=["F"], lag=lag)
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


def step_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Exact step response (unit step on every input, zero initial state) at the times ``t`` [s].

    Exact zero-order-hold propagation with the matrix exponential of each distinct step
    ``t[k+1] - t[k]`` (a piecewise-uniform grid costs one exponential per piece).

    Parameters
    ----------
    A, B, C, D : ndarray
        Continuous-time state space (B with the step's inputs as columns, scaled as wanted).
    t : ndarray
        Increasing times [s], ``t[0] = 0``.

    Returns
    -------
    ndarray
        Outputs, shape ``(len(t), C.shape[0])``.
    """
    t = np.asarray(t, dtype=float)
    n, m = A.shape[0], B.shape[1]
    u = np.ones(m)
    x = np.zeros(n)
    out = np.empty((t.size, C.shape[0]))
    out[0] = C @ x + D @ u
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for k in range(1, t.size):
        h = round(float(t[k] - t[k - 1]), 12)
        if h not in cache:
            cache[h] = zoh(A, B, h)
        Ad, Bd = cache[h]
        x = Ad @ x + Bd @ u
        out[k] = C @ x + D @ u
    return out


def _step_grid() -> np.ndarray:
    t1, d1, t2, d2 = STEP_GRID_S
    fine = np.linspace(0.0, t1, int(round(t1 / d1)) + 1)
    coarse = np.linspace(t1, t2, int(round((t2 - t1) / d2)) + 1)[1:]
    return np.concatenate([fine, coarse])


def _rounded(a: np.ndarray, digits: int = CURVE_DIGITS) -> list[float]:
    """``a`` as a list with ``digits`` significant digits (non-finite values kept as they are)."""
    return [float(f"{v:.{digits}g}") for v in np.asarray(a, dtype=float).ravel()]


@dataclass(frozen=True)
class TuneCurves:
    """The curves a tune result is judged by, as the report draws them.

    Attributes
    ----------
    f_hz : ndarray
        Log-spaced frequencies [Hz] (:data:`CURVE_F_RANGE_HZ`, :data:`CURVE_N_FREQ` points).
    F_mag : ndarray
        ``|F / F_des|`` [-] at ``f_hz``.
    F_phase_deg : ndarray
        Phase of ``F / F_des`` [deg], unwrapped along ``f_hz``.
    bandwidth_hz : float
        -3 dB bandwidth of ``F / F_des`` (:func:`analyse`) [Hz], the marked point.
    bandwidth_mag : float
        ``|F / F_des|`` at ``bandwidth_hz`` [-] (nan when the bandwidth is not finite).
    channels : dict
        Per channel from ``F_des`` the architecture has (``"e_F"`` [-], ``"x_err"`` [m/N],
        ``"u_a"`` [(m/s)/N]; ``x_err`` and ``u_a`` only when it uses the micro):
        ``(|response|, bound)`` at ``f_hz``, the bound that ``gamma = 1`` allows
        (:meth:`~mmtool.tuning.weights.WeightSet.bounds`).
    t_s : ndarray
        Times of the step response [s] (:data:`STEP_GRID_S`).
    F_step : float
        Step of ``F_des`` [N].
    step_F : ndarray
        Force ``F`` [N] after the step.
    step_xp : ndarray
        Passive-side position ``xp`` [m] after the step.
    """

    f_hz: np.ndarray
    F_mag: np.ndarray
    F_phase_deg: np.ndarray
    bandwidth_hz: float
    bandwidth_mag: float
    channels: dict[str, tuple[np.ndarray, np.ndarray]]
    t_s: np.ndarray
    F_step: float
    step_F: np.ndarray
    step_xp: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """The tune JSON's ``curves`` (every number to :data:`CURVE_DIGITS` significant digits)."""
        r = _rounded
        return {"f_hz": r(self.f_hz),
                "F": {"mag": r(self.F_mag), "phase_deg": r(self.F_phase_deg),
                      "bandwidth_hz": r([self.bandwidth_hz])[0], "bandwidth_mag": r([self.bandwidth_mag])[0]},
                "channels": {k: {"response": r(h), "bound": r(b)} for k, (h, b) in self.channels.items()},
                "step": {"F_step": self.F_step, "t_s": r(self.t_s), "F": r(self.step_F), "xp": r(self.step_xp)}}


def tune_curves(axis: AxisPlant, arch: str, gains: Mapping[str, float], weights: WeightSet, *,
                bandwidth_hz: float, F_step: float = PAPER_F_DES, lag=None) -> TuneCurves:
    """The curves of one design (:class:`TuneCurves`), from the contract gains.

    Parameters
    ----------
    axis : AxisPlant
        The axis (in contact).
    arch : str
        Architecture.
    gains : mapping
        Contract gains (SI units).
    weights : WeightSet
        The weights the design is judged by (their bounds).
    bandwidth_hz : float
        The design's -3 dB bandwidth [Hz] (:attr:`LoopAnalysis.bandwidth_hz`).
    F_step : float
        Step of ``F_des`` [N] (default the paper's 20 N).
    lag : CommandLag, optional
        Command delays of the robot interface (the model the design was tuned on).
    """
    micro = get(arch).uses_micro
    outs = ["F", "xp", "e_F"] + (["u_a"] if micro else [])
    A, B, C, D = closed_loop_matrices(axis, arch, gains, outputs=outs, lag=lag)
    f = np.logspace(math.log10(CURVE_F_RANGE_HZ[0]), math.log10(CURVE_F_RANGE_HZ[1]), CURVE_N_FREQ)
    w = 2.0 * math.pi * f
    B0, D0 = B[:, [0]], D[:, [0]]
    H = ss_freqresp(A, B0, C, D0, w)[:, :, 0]
    bounds = weights.bounds(w)
    channels = {"e_F": (np.abs(H[:, 2]), bounds["e_F"])}
    if micro:
        channels["x_err"] = (np.abs(H[:, 1]), bounds["x_err"])  # xp_des = 0: |(xp_des - xp)/F_des| = |xp/F_des|
        channels["u_a"] = (np.abs(H[:, 3]), bounds["u_a"])
    bw = float(bandwidth_hz)
    bw_mag = (float(np.abs(ss_freqresp(A, B0, C[[0]], D0[[0]], [2.0 * math.pi * bw])[0, 0, 0]))
              if math.isfinite(bw) else math.nan)
    t = _step_grid()
    y = step_response(A, B0 * F_step, C[:2], D0[:2] * F_step, t)
    return TuneCurves(f_hz=f, F_mag=np.abs(H[:, 0]), F_phase_deg=np.degrees(np.unwrap(np.angle(H[:, 0]))),
                      bandwidth_hz=bw, bandwidth_mag=bw_mag, channels=channels, t_s=t, F_step=float(F_step),
                      step_F=y[:, 0], step_xp=y[:, 1])
