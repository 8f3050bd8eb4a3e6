"""The robot interface and the true macro model behind a delay-free identification (``docs/models.md`` section 7).

The paper's macro table is a delay-free ``lowpass2`` fit with ``zeta = 1`` of a robot that
takes its command through an interface (a hold of period ``T_r`` and a latency ``d``).  Such a
fit absorbs the interface's phase lag into a lower cut-off, so the paper's ``K_M, fc_M`` are not
the robot's own.  For a candidate interface, :func:`true_macro` finds the true ``K, fc``
(``zeta = 1``) whose emulated macro sweeps -- made by the recordings' generator
(:func:`mmtool.emulator.recordings.macro_sweep`: same chirp, same sensors) -- give back the
paper's values under the same fit the manifest does (:func:`mmtool.sysid.lowpass2.identify_lowpass2`,
``zeta = 1``, zoh, offset estimated).  The fit % of those sweeps, with the sensor noise, then
tells the latencies apart: :func:`infer_interface` tabulates every candidate latency and
chooses the one whose fit % is nearest the paper's.

The solve is cheap: the response is linear in ``K``, so the fitted ``K`` scales with the true one
(``K`` is rescaled each step), and the fitted ``fc`` is monotone in the true one (a secant step).
It runs noise-free to convergence, then corrects for the noise on ``sweeps`` noisy sweeps
(mean over the sweeps, as the paper's table is a mean over workspace positions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ConvergenceError, OptionError
from ..models import AxisPlant, LowPass2, RobotInterface
from ..progress import Progress, report
from ..sysid.experiment import Experiment
from ..sysid.lowpass2 import identify_lowpass2
from .recordings import RecordingPlan, macro_sweep

__all__ = ["TrueMacro", "InterfaceInference", "true_macro", "infer_interface"]


@dataclass(frozen=True)
class TrueMacro:
    """The true macro model of one axis behind a delay-free fit, for one robot interface.

    Attributes
    ----------
    axis : str
        Axis name.
    period_s, delay_s : float
        The robot interface: command period and latency [s].
    K, fc_hz : float
        True macro gain [-] and cut-off [Hz] (``zeta = 1``).
    K_fit, fc_fit_hz : float
        What the delay-free fit returns on the noisy sweeps (mean over them) [-, Hz].
    fit_percent, fit_std : float
        Simulation fit % of the delay-free fit on the noisy sweeps: mean and sample std over
        the sweeps [%].
    fit_noise_free : float
        The same fit % without sensor noise [%].
    sweeps : int
        Number of noisy sweeps (0: noise-free only; then ``fit_percent`` is the noise-free one).
    fits : int
        Number of identifications the solve took.
    """

    axis: str
    period_s: float
    delay_s: float
    K: float
    fc_hz: float
    K_fit: float
    fc_fit_hz: float
    fit_percent: float
    fit_std: float
    fit_noise_free: float
    sweeps: int
    fits: int

    @property
    def macro(self) -> LowPass2:
        """The true macro model, ``zeta = 1``."""
        return LowPass2.from_fc_hz(self.K, 1.0, self.fc_hz)

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "period_s": self.period_s, "delay_s": self.delay_s, "K": self.K,
                "fc_hz": self.fc_hz, "K_fit": self.K_fit, "fc_fit_hz": self.fc_fit_hz,
                "fit_percent": self.fit_percent, "fit_std": self.fit_std,
                "fit_noise_free": self.fit_noise_free, "sweeps": self.sweeps, "fits": self.fits}


@dataclass(frozen=True)
class InterfaceInference:
    """Every candidate latency, and the one chosen (:func:`infer_interface`).

    Attributes
    ----------
    period_s : float
        Robot command period [s].
    target_fit_percent, target_fit_std : float
        The paper's fit % of the delay-free macro fit (mean, std over positions) [%].
    rows : tuple of TrueMacro
        One per (latency, axis), latencies in the order given.
    delay_s : float
        The chosen latency [s]: its fit %, averaged over the axes, is nearest the target.
    """

    period_s: float
    target_fit_percent: float
    target_fit_std: float
    rows: tuple[TrueMacro, ...]
    delay_s: float

    @property
    def chosen(self) -> dict[str, TrueMacro]:
        """The rows of the chosen latency, by axis."""
        return {r.axis: r for r in self.rows if r.delay_s == self.delay_s}

    @property
    def interface(self) -> RobotInterface:
        """The chosen robot interface."""
        return RobotInterface(period_s=self.period_s, delay_s=self.delay_s)

    def mean_fit(self, delay_s: float) -> float:
        """Fit % of one latency, averaged over the axes [%]."""
        return float(np.mean([r.fit_percent for r in self.rows if r.delay_s == delay_s]))

    def to_dict(self) -> dict[str, Any]:
        return {"period_s": self.period_s, "target_fit_percent": self.target_fit_percent,
                "target_fit_std": self.target_fit_std, "delay_s": self.delay_s,
                "rows": [r.to_dict() for r in self.rows]}


def _noise_free(plan: RecordingPlan) -> RecordingPlan:
    s = plan.sensors
    quiet = {f: 0.0 for f in ("noise_F", "noise_xp", "noise_xa", "noise_xM", "noise_vM", "noise_va",
                              "lsb_F", "lsb_x", "lsb_xM", "lsb_v")}
    return replace(plan, sensors=replace(s, **quiet))


def _fit(ax: AxisPlant, plan: RecordingPlan, seed: int):
    """The manifest's delay-free fit of one emulated macro sweep: (K, fc_hz, fit %)."""
    rec = macro_sweep(ax, plan, seed=seed)
    exp = Experiment(u=np.asarray(rec.commands["u_M"]), y=np.asarray(rec.measured["vM"]), dt=rec.dt)
    r = identify_lowpass2(exp, zeta=1.0, intersample="zoh", offset="estimate")
    return r.value("K"), r.value("fc_hz"), r.metrics.fit_percent


def true_macro(target: LowPass2, interface: RobotInterface, *, axis: AxisPlant, axis_name: str = "x",
               plan: RecordingPlan | None = None, sweeps: int = 9, seed: int = 0, rtol: float = 1e-4,
               max_iter: int = 12) -> TrueMacro:
    """The true macro ``K, fc`` (``zeta = 1``) whose delay-free fit returns ``target``.

    Parameters
    ----------
    target : LowPass2
        What the delay-free fit must return (the paper's ``K_M``, ``fc_M``; ``zeta`` must be 1).
    interface : RobotInterface
        The robot interface the sweeps go through (period and latency [s]).
    axis : AxisPlant
        The axis to emulate (its macro is replaced; the rest does not enter a macro sweep).
    axis_name : str
        Name of the axis in the result.
    plan : RecordingPlan, optional
        The recordings' plan (default :class:`RecordingPlan()`: the chirp and sensors of
        ``data/default``).
    sweeps : int
        Noisy sweeps to correct for the noise and to take the fit % over (0: noise-free only).
    seed : int
        Seed of the noisy sweeps' sensor noise.
    rtol : float
        Relative tolerance on the fitted ``K`` and ``fc`` [-].
    max_iter : int
        Most solve steps, noise-free and noisy each.

    Returns
    -------
    TrueMacro

    Raises
    ------
    ConvergenceError
        The solve did not reach ``rtol`` in ``max_iter`` steps.
    """
    if abs(target.zeta - 1.0) > 1e-12:
        raise OptionError(f"true_macro: the target's zeta must be 1 (the paper's fixed value), got {target.zeta:g}")
    if isinstance(sweeps, bool) or not isinstance(sweeps, int) or sweeps < 0:
        raise OptionError(f"true_macro: sweeps must be an integer >= 0, got {sweeps!r}")
    plan = plan if plan is not None else RecordingPlan()
    quiet = _noise_free(plan)
    Kt, fct = target.K, target.fc_hz
    fits = 0

    def with_macro(K, fc):
        return replace(axis, macro=LowPass2.from_fc_hz(K, 1.0, fc), robot=interface, macro_variants=())

    def solve(evaluate, K, fc, slope):
        nonlocal fits
        prev = None
        for _ in range(max_iter):
            Kf, fcf, fit = evaluate(K, fc)
            fits += 1
            if abs(Kf / target.K - 1) <= rtol and abs(fcf / target.fc_hz - 1) <= rtol:
                return K, fc, Kf, fcf, fit, slope
            if prev is not None and fc != prev[0] and fcf != prev[1]:
                slope = (fc - prev[0]) / (fcf - prev[1])
            prev = (fc, fcf)
            K, fc = K * target.K / Kf, fc + slope * (target.fc_hz - fcf)
        raise ConvergenceError(f"true_macro (axis {axis_name}, {interface.describe()}): the fitted K, fc "
                               f"did not reach {target.K:g}, {target.fc_hz:g} Hz within rtol {rtol:g} in "
                               f"{max_iter} steps (last {Kf:.5g}, {fcf:.5g} Hz); raise max_iter or rtol")

    def clean(K, fc):
        Kf, fcf, fit = _fit(with_macro(K, fc), quiet, 0)
        return Kf, fcf, (fit, 0.0)

    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(sweeps)]

    def noisy(K, fc):
        r = np.array([_fit(with_macro(K, fc), plan, s) for s in seeds])
        return float(r[:, 0].mean()), float(r[:, 1].mean()), (float(r[:, 2].mean()), float(r[:, 2].std(ddof=1))
                                                              if sweeps > 1 else 0.0)

    Kt, fct, Kf, fcf, (fit0, _), slope = solve(clean, Kt, fct, 1.0)
    fit, std = fit0, 0.0
    if sweeps:
        Kt, fct, Kf, fcf, (fit, std), _ = solve(noisy, Kt, fct, slope)
    return TrueMacro(axis=axis_name, period_s=interface.period(plan.sensors.dt), delay_s=interface.delay_s,
                     K=float(Kt), fc_hz=float(fct), K_fit=Kf, fc_fit_hz=fcf, fit_percent=fit, fit_std=std,
                     fit_noise_free=fit0, sweeps=sweeps, fits=fits)


def infer_interface(targets: Mapping[str, LowPass2], axes: Mapping[str, AxisPlant], *,
                    period_s: float = 0.008, delays_s: Sequence[float] | None = None,
                    target_fit_percent: float = 91.6, target_fit_std: float = 0.6,
                    plan: RecordingPlan | None = None, sweeps: int = 9, seed: int = 0,
                    progress: Progress | None = None) -> InterfaceInference:
    """Tabulate the true macro per candidate latency and axis; choose the latency by the fit %.

    Parameters
    ----------
    targets : mapping axis -> LowPass2
        The delay-free fit to reproduce per axis (the paper's macro table).
    axes : mapping axis -> AxisPlant
        The axes to emulate.
    period_s : float
        Robot command period [s] (0.008: a 125 Hz streaming interface).
    delays_s : sequence of float, optional
        Candidate latencies [s]; default every controller sample from 0 to ``period_s``.
    target_fit_percent, target_fit_std : float
        The paper's fit % of the delay-free fit (mean, std) [%].
    plan, sweeps, seed
        As in :func:`true_macro`.
    progress : callable, optional
        ``progress("infer robot interface", done, total)`` after every (latency, axis).

    Returns
    -------
    InterfaceInference
        The latency chosen is the one whose fit % (mean over the axes) is nearest the target.
    """
    plan = plan if plan is not None else RecordingPlan()
    dt = plan.sensors.dt if plan.rate_hz is None else 1.0 / plan.rate_hz
    if delays_s is None:
        n = int(round(period_s / dt))
        delays_s = [k * dt for k in range(n + 1)]
    delays_s = [float(d) for d in delays_s]
    if not delays_s:
        raise OptionError("infer_interface: give at least one candidate latency in s")
    rows = []
    total, done = len(delays_s) * len(targets), 0
    for d in delays_s:
        it = RobotInterface(period_s=period_s, delay_s=d)
        for name, tgt in targets.items():
            rows.append(true_macro(tgt, it, axis=axes[name], axis_name=name, plan=plan, sweeps=sweeps,
                                   seed=seed))
            done += 1
            report(progress, "infer robot interface", done, total)
    means = {d: float(np.mean([r.fit_percent for r in rows if r.delay_s == d])) for d in delays_s}
    best = min(delays_s, key=lambda d: (abs(means[d] - target_fit_percent), d))
    if not math.isfinite(means[best]):
        raise ConvergenceError("infer_interface: no candidate latency gave a finite fit %")
    return InterfaceInference(period_s=float(period_s), target_fit_percent=float(target_fit_percent),
                              target_fit_std=float(target_fit_std), rows=tuple(rows), delay_s=best)
