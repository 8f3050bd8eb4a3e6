"""Tune one architecture on one axis (:func:`tune`, :func:`tune_axes`): the entry point of ``mmtool tune``.

``method="hinf"`` runs the weight loop (:mod:`~mmtool.tuning.weightloop`), ``"manual"``
the paper's lf recipe (:mod:`~mmtool.tuning.manual`); either way the design is judged by
:func:`~mmtool.tuning.analysis.analyse` and returned as a :class:`TuneResult`
(docs/tuning.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

from ..architectures.registry import get
from ..errors import OptionError
from ..models import AxisPlant, Plant
from .analysis import LoopAnalysis, TuneCurves, analyse, tune_curves
from .manual import manual_lf
from .plant import plant_variants
from .synthesis import T_FILTER_BOUNDS
from .weightloop import design_wco, weight_loop
from .weights import WeightSet, paper_weights

__all__ = ["METHODS", "TuneResult", "tune", "tune_axes"]

METHODS = ("hinf", "manual")

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class TuneResult:
    """Tuned gains of one architecture on one axis, with the figures that judge them.

    Attributes
    ----------
    arch, axis, method : str
        Architecture, axis name, ``"hinf"`` or ``"manual"``.
    gains : dict
        Contract gains in SI units (:attr:`~mmtool.architectures.spec.Architecture.units`):
        ``c_F*`` [N s/m] (the controller gain is ``1/c``; ``inf`` = zero gain),
        ``k_x``/``k_p`` [1/s], ``c_x``/``k_d`` [-], ``T_filter`` [s].
    signs : dict
        ``"+"``/``"-"``/``"0"`` per gain (free signs by default: a negative gain is not an error).
    gamma : float
        Exact worst-case ``||T_{r -> z}||_inf`` at ``wco_F_hz`` (AB13DD, closed loop rebuilt
        from ``gains``); for the manual method, the same norm under the same weights.
    wco_F_hz, wco_x_hz : float or None
        Crossovers of the force / position weights [Hz] (manual: the weights gamma refers to).
    analysis : LoopAnalysis
        Nominal-plant figures (bandwidth, resonance peak, channel norms, binding channel).
    weights : WeightSet
        The weights at ``wco_F_hz``.
    physical_signs : bool
        Whether the gains were bounded ``>= 0``.
    abscissa_max : float
        Required stability margin [1/s] (H-infinity method).
    robust : tuple of dict
        Per plant variant (robust tuning): label, gamma, bandwidth_hz, peak_db, stable.
    history : tuple of dict
        The weight loop's solves.
    notes : tuple of str
        Choices and caveats, for the output.
    seconds : float
        Wall time [s].
    export : DiscreteController or None
        Discretized blocks (``--export-rate``).
    curves : TuneCurves or None
        The curves the report draws (nominal plant, the weights at ``wco_F_hz``): the JSON's ``curves``.
    """

    arch: str
    axis: str
    method: str
    gains: dict[str, float]
    signs: dict[str, str]
    gamma: float
    wco_F_hz: float | None
    wco_x_hz: float | None
    analysis: LoopAnalysis
    weights: WeightSet
    physical_signs: bool
    abscissa_max: float
    robust: tuple[dict[str, Any], ...] = ()
    history: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    export: Any = None
    curves: TuneCurves | None = None

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB bandwidth of ``F_des -> F`` on the nominal plant [Hz] (first crossing)."""
        return self.analysis.bandwidth_hz

    @property
    def stable(self) -> bool:
        return self.analysis.stable and all(r["stable"] for r in self.robust)

    def to_dict(self) -> dict[str, Any]:
        """Contract JSON (``docs/contract.md`` section 4) plus the figures behind it."""
        an = self.analysis
        d: dict[str, Any] = {
            "arch": self.arch,
            "axis": self.axis,
            "gains": dict(self.gains),
            "gamma": self.gamma,
            "wco_F_hz": self.wco_F_hz,
            "bandwidth_hz": an.bandwidth_hz,
            "stable": self.stable,
            "weights": self.weights.to_dict(),
            "method": self.method,
            "units": {k: get(self.arch).units[k] for k in self.gains},
            "signs": dict(self.signs),
            "physical_signs": self.physical_signs,
            "peak_db": an.peak_db,
            "peak_hz": an.bandwidth.peak_hz,
            "crossings_hz": list(an.bandwidth.crossings_hz),
            "shoulder_db": an.bandwidth.shoulder_db,
            "shoulder_hz": an.bandwidth.shoulder_hz,
            "binding": list(an.binding),
            "channel_norms": dict(an.channel_norms),
            "abscissa": an.abscissa,
            "loop_abscissa": an.loop_abscissa,
            "abscissa_max": self.abscissa_max,
            "wco_x_hz": self.wco_x_hz,
            "notes": list(self.notes),
            "seconds": self.seconds,
            "history": [dict(h) for h in self.history],
        }
        if self.robust:
            d["robust"] = [dict(r) for r in self.robust]
        if self.export is not None:
            d["export"] = self.export.to_dict()
        if self.curves is not None:
            d["curves"] = self.curves.to_dict()
        return d


def tune(plant: Plant | AxisPlant, *, arch: str, axis: str = "x", method: str = "hinf", scaling: str = "B",
         physical_signs: bool = False, abscissa: float = -0.05, robust: bool = False,
         wco_x_hz: float | None = None, export_rate_hz: float | None = None, starts: int = 8,
         warm_starts: int = 3, seed: int = 0, rel_tol: float = 0.01, K_hf_F: float | None = None,
         weights: WeightSet | None = None, progress=None) -> TuneResult:
    """Tune ``arch`` on one axis of ``plant`` (``docs/tuning.md``).

    Parameters
    ----------
    plant : Plant or AxisPlant
        The plant (the axis named ``axis`` is used) or one axis directly.
    arch : {"unified", "lf", "rb"}
        Architecture.
    axis : str
        Axis name in the plant, default ``"x"``.
    method : {"hinf", "manual"}
        ``"hinf"``: weight loop with fixed-structure H-infinity; ``"manual"``: the paper's
        manual recipe (lf only).
    scaling : {"A", "B"}
        Reference scaling (:mod:`~mmtool.tuning.weights`), default B.
    physical_signs : bool
        Bound every gain ``>= 0`` (default: free signs).
    abscissa : float
        Stability margin: every closed-loop pole (weights included) has ``Re <= abscissa`` [1/s].
    robust : bool
        One controller for all ``macro_variants x flexure_variants`` of the axis (worst case).
    wco_x_hz : float or None
        Fix ``w_co,x`` [Hz] instead of tying it to ``w_co,F``.
    export_rate_hz : float or None
        Also discretize the blocks at this rate [Hz] (:func:`~mmtool.architectures.discrete.discretize`).
    starts, warm_starts, seed, rel_tol :
        Weight-loop options (:func:`weight_loop`).
    K_hf_F : float or None
        High-frequency gain of the force weight (default: the paper's 10; scaling A needs < 1).
    weights : WeightSet, optional
        Custom weights (overrides ``scaling``, ``wco_x_hz`` and ``K_hf_F``).
    progress : callable, optional
        Progress callback.

    Raises
    ------
    OptionError
        Unknown arch / method / scaling, manual with another arch, robust without variants.
    InfeasibleError
        Infeasible weights, or no ``w_co,F`` reaches ``gamma < 1``.
    """
    t0 = time.perf_counter()
    spec = get(arch)
    arch = spec.name
    if method not in METHODS:
        raise OptionError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "manual" and arch != "lf":
        raise OptionError(f"--method manual: the paper's manual recipe is for --arch lf only, got --arch {arch}; "
                          f"use --method hinf")
    if method == "manual" and robust:
        raise OptionError("--robust: the manual lf recipe tunes one plant; use --method hinf for robust tuning")
    if not (isinstance(abscissa, (int, float)) and math.isfinite(abscissa) and abscissa < 0):
        raise OptionError(f"--abscissa: the stability margin must be a negative number [1/s], got {abscissa!r}; "
                          f"use e.g. -0.05")
    if wco_x_hz is not None and not (math.isfinite(wco_x_hz) and wco_x_hz > 0):
        raise OptionError(f"--wco-x: must be > 0 Hz, got {wco_x_hz!r}")
    ax = plant.axis(axis) if isinstance(plant, Plant) else plant
    if weights is None:
        kw = {} if K_hf_F is None else {"K_hf_F": float(K_hf_F)}
        weights = paper_weights(scaling=scaling, x_max=ax.rom_m, v_max=ax.v_max,
                                wco_x=None if wco_x_hz is None else _TWO_PI * wco_x_hz, **kw)
    else:
        from .weights import check_feasible

        check_feasible(weights)
    variants = plant_variants(ax) if robust else []
    if robust and len(variants) < 2:
        raise OptionError(f"--robust: axis {axis!r} has no macro_variants or flexure_variants to tune against "
                          f"(got {len(variants)} model); identify per position (mmtool identify MANIFEST) or drop --robust")
    notes: list[str] = []
    history: tuple = ()
    if method == "manual":
        gains, notes = manual_lf(ax)
        wl_wco, _ = design_wco(ax, arch, gains, weights)
        ws_eval = weights.with_wco(wl_wco) if wl_wco is not None else weights
        notes.append("gamma and wco_F_hz of the manual design: the largest w_co,F at which this fixed design "
                     "meets the same weights (gamma < 1); the recipe itself does not use them"
                     if wl_wco is not None else
                     f"the manual design meets the weights at no w_co,F >= 0.01 Hz (its force sensitivity peak "
                     f"exceeds F_norm/(K_hf,F F_ref)); gamma is given at w_co,F = {weights.F.wco_hz:g} Hz")
    else:
        axes = [a for _, a in variants] if robust else [ax]
        wl = weight_loop(axes, arch, weights, physical_signs=physical_signs, abscissa_max=abscissa,
                         starts=starts, warm_starts=warm_starts, seed=seed, rel_tol=rel_tol, progress=progress)
        gains = spec.gains_from_values(wl.theta)
        ws_eval = wl.weights
        wl_wco = wl.wco_F
        history = wl.history
        if wl.hit_upper:
            notes.append(f"gamma < 1 up to the top of the search range ({wl.wco_F / _TWO_PI:.4g} Hz): "
                         f"the weights do not limit this design")
        T = gains.get("T_filter")
        if T is not None and (abs(T - T_FILTER_BOUNDS[0]) <= 1e-6 * T_FILTER_BOUNDS[0] or T >= T_FILTER_BOUNDS[1] * (1 - 1e-6)):
            notes.append(f"T_filter = {T:.4g} s sits at its bound {T_FILTER_BOUNDS}: the optimizer wants a "
                         f"{'faster' if T < 0.5 else 'slower'} derivative filter")
        neg = [k for k, v in spec.signs(gains).items() if v == "-"]
        if neg:
            notes.append("negative gains (allowed: free signs): " + ", ".join(neg)
                         + "; --physical-signs bounds every gain >= 0")
    an = analyse(ax, arch, gains, ws_eval)
    bwr = an.bandwidth
    if len(bwr.crossings_hz) > 1:
        notes.append(f"|F/F_des| falls below -3 dB at {bwr.bandwidth_hz:.4g} Hz and rises above it again "
                     f"(crossings at {', '.join(f'{c:.4g}' for c in bwr.crossings_hz)} Hz; resonance peak "
                     f"{bwr.peak_db:.2f} dB at {bwr.peak_hz:.3g} Hz)")
    if bwr.shoulder_db is not None and bwr.shoulder_db < -2.0:
        notes.append(f"|F/F_des| has a shoulder at {bwr.shoulder_db:.2f} dB near {bwr.shoulder_hz:.3g} Hz, "
                     f"above the -3 dB level: a slightly different design would have its -3 dB bandwidth "
                     f"there instead of at {bwr.bandwidth_hz:.4g} Hz")
    robust_rows = []
    if robust:
        for label, a in variants:
            r = analyse(a, arch, gains, ws_eval)
            robust_rows.append({"label": label, "gamma": r.gamma, "bandwidth_hz": r.bandwidth_hz,
                                "peak_db": r.peak_db, "stable": r.stable})
    gamma = max([an.gamma] + [r["gamma"] for r in robust_rows])
    export = None
    if export_rate_hz is not None:
        from ..architectures.discrete import discretize

        export = discretize(arch, gains, export_rate_hz, bandwidth_hz=an.bandwidth_hz)
        notes.extend(export.warnings)
    curves = tune_curves(ax, arch, gains, ws_eval, bandwidth_hz=an.bandwidth_hz)
    return TuneResult(arch=arch, axis=axis, method=method, gains=gains, signs=spec.signs(gains),
                      gamma=gamma, wco_F_hz=None if wl_wco is None else wl_wco / _TWO_PI,
                      wco_x_hz=None if wl_wco is None else (ws_eval.x.wco_hz),
                      analysis=an, weights=ws_eval, physical_signs=physical_signs, abscissa_max=abscissa,
                      robust=tuple(robust_rows), history=history, notes=tuple(notes),
                      seconds=time.perf_counter() - t0, export=export, curves=curves)


def tune_axes(plant: Plant, axes: Sequence[str] | None = None, **options: Any) -> dict[str, TuneResult]:
    """:func:`tune` on several axes (default: all axes of the plant), same options."""
    names = list(plant.axes) if axes is None else list(axes)
    return {a: tune(plant, axis=a, **options) for a in names}
