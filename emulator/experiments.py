"""The paper's closed-loop experiments on the emulator, and the overall comparison table.

Every experiment takes one axis plant (:class:`mmtool.models.AxisPlant`), an
architecture (``"unified"`` | ``"lf"`` | ``"rb"``) and its gains dict (the
contract keys of :mod:`mmtool.architectures`), runs the
paper's procedure with one sensor-noise seed per repetition and returns a
frozen result with ``to_dict()``.  The metric definitions (thresholds, bands,
windows) are in ``docs/experiments.md`` and in :class:`MetricSettings`; they are
applied identically to every architecture.

- :func:`bandwidth_experiment` -- chirp ``F_des`` 0.1-50 Hz, 5 N amplitude, 15 N offset,
  in contact; SRIVC fit of a reduced-order ``F_des -> F`` model, its -3 dB cutoff, the H1 FRF.
- :func:`collision_experiment` -- start ``gap`` away from the surface, ``F_des = 20 N``
  commanded at ``t = 0`` (force mode while out of contact, as in the paper).
- :func:`trajectory_experiment` -- ``F_des`` 10 N <-> 20 N with quintic transitions, in contact.
- :func:`peg_in_hole_experiment` -- ``-20 N`` in z while the lateral search spiral runs;
  the surface under the peg becomes the hole when the lateral offset is within the clearance.
- :func:`comparison_table` -- the paper's Table (results and relative improvements).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ConvergenceError, DataError, OptionError, UnstableError
from ..models import AxisPlant
from ..architectures.paper import PAPER_NAMES as ARCHITECTURES
from ..architectures.registry import check_gains, get as get_arch, names as known_architectures
from .controllers import make_controller
from .metrics import (cutoff_hz, first_time, quintic, relative_improvement, rmse, settling_time,
                      spiral)
from .plant import AxisEmulator, EmulatorConfig, State

__all__ = ["DEFAULT_CONFIG", "MetricSettings", "Summary", "BandwidthRun", "BandwidthResult",
           "CollisionRun", "CollisionResult", "TrajectoryRun", "TrajectoryResult", "PegRun",
           "PegResult", "ComparisonRow", "ComparisonTable", "PAPER", "EXPERIMENTS",
           "bandwidth_experiment", "collision_experiment", "trajectory_experiment",
           "peg_in_hole_experiment", "comparison_table", "in_contact_state", "run_experiments",
           "PAPER_RUNS", "load_gains_file", "collision_metrics", "trajectory_metrics", "force_trajectory"]

#: Emulator options used by the experiments unless given: 1 kHz controller, force sensor
#: noise 0.05 N, micro position sensor noise 1 um (one noise seed per repetition).
DEFAULT_CONFIG = EmulatorConfig(dt=1e-3, noise_F=0.05, noise_xp=1e-6, noise_xa=1e-6)

EXPERIMENTS = ("bandwidth", "collision", "trajectory", "peg-in-hole")

Progress = Callable[[str, int, "int | None"], None] | None


@dataclass(frozen=True)
class MetricSettings:
    """Thresholds and bands of the metrics (identical for all architectures).

    Parameters
    ----------
    contact_force : float
        Contact is established at the first sample with measured ``F >= contact_force`` [N].
    force_band : float
        Relative band around ``F_des``: the desired force is *reached* at the first sample with
        ``F >= (1 - force_band) F_des``; it is *settled* once ``|F - F_des| <= force_band F_des``
        holds to the end of the run.
    xp_band : float
        The passive side is back at ``xp_des`` once ``|xp - xp_des| <= xp_band * rom_m`` holds to
        the end of the run [fraction of the range of motion].
    """

    contact_force: float = 0.5
    force_band: float = 0.05
    xp_band: float = 0.05

    def __post_init__(self) -> None:
        if not self.contact_force > 0:
            raise OptionError(f"contact_force: must be > 0 N, got {self.contact_force!r}")
        for name in ("force_band", "xp_band"):
            v = getattr(self, name)
            if not 0 < v < 1:
                raise OptionError(f"{name}: must be a fraction in (0, 1), got {v!r}")

    def to_dict(self) -> dict[str, float]:
        return {"contact_force": self.contact_force, "force_band": self.force_band,
                "xp_band": self.xp_band}


@dataclass(frozen=True)
class Summary:
    """Mean and sample standard deviation of one metric over the runs that produced a value."""

    mean: float | None
    std: float | None
    n: int
    n_missing: int

    @classmethod
    def of(cls, values: Sequence[float | None]) -> "Summary":
        v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
        miss = len(values) - v.size
        if v.size == 0:
            return cls(None, None, 0, miss)
        return cls(float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size), miss)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std, "n": self.n, "n_missing": self.n_missing}


# --------------------------------------------------------------------------- helpers
def _seeds(seed: int, runs: int) -> list[int]:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise OptionError(f"runs: need an integer >= 1 repetitions, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"seed: need an integer >= 0, got {seed!r}")
    return [seed + i for i in range(runs)]


def _positive(name: str, v: float, unit: str) -> float:
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise OptionError(f"{name}: must be > 0 {unit}, got {v!r}")
    return float(v)


def in_contact_state(plant: AxisPlant, force: float) -> tuple[State, float]:
    """Steady state pressing with ``force`` [N] with the passive side at ``xp = 0``.

    The active side sits at ``xa = force / k`` (flexure preload), the flange at ``xM = 0``
    and the surface at ``-force / k_env``; every architecture is at rest there with
    ``F_des = force`` and ``xp_des = 0`` (all its error signals vanish).

    Returns
    -------
    state : State
    surface : float
        Surface position [m].
    """
    k, ke = plant.flexure.k, plant.env.k_env
    if not ke > 0:
        raise OptionError("in-contact experiments need an environment stiffness k_env > 0 in the plant")
    xa = force / k
    if abs(xa) >= plant.rom_m:
        raise OptionError(f"preload {force:g} N needs the active side at {xa * 1e3:.3g} mm, outside the "
                          f"range of motion +-{plant.rom_m * 1e3:g} mm")
    return State(xM=0.0, xa=xa, xp=0.0), -force / ke


def _trace(rec, F_des, every: int = 5) -> dict[str, tuple[float, ...]]:
    """Decimated measured traces of a run (for plots): ``t``, ``F``, ``F_des``, ``xp``, ``xM``."""
    sl = slice(None, None, max(1, int(every)))
    Fd = np.broadcast_to(np.asarray(F_des, dtype=float), rec.t.shape)
    return {"t": tuple(rec.t[sl].tolist()), "F": tuple(rec.measured["F"][sl].tolist()),
            "F_des": tuple(Fd[sl].tolist()), "xp": tuple(rec.measured["xp"][sl].tolist()),
            "xM": tuple(rec.measured["xM"][sl].tolist())}


def _run(emu: AxisEmulator, ctrl, duration: float, *, what: str, arch: str, gains: Mapping[str, float],
         t0: float = 0.0, **kw):
    """``emu.run`` with a divergence reported as one line naming the experiment, the
    architecture, its gains and the time since the start of the experiment ``t0 + t``."""
    try:
        return emu.run(ctrl, duration, **kw)
    except UnstableError as e:
        if not hasattr(e, "t"):
            raise
        g = ", ".join(f"{k}={v:.4g}" for k, v in gains.items())
        raise UnstableError(f"{what}: {arch} with gains {g} diverged at t = {t0 + e.t:.4g} s ({e.detail}); "
                            f"retune {arch} (mmtool tune --arch {arch}) or check the gain signs "
                            f"(e.g. a force gain 1/c_F that is too large)") from None


def _report(progress: Progress, stage: str, done: int, total: int) -> None:
    if progress is not None:
        progress(stage, done, total)


# --------------------------------------------------------------------------- bandwidth
@dataclass(frozen=True)
class BandwidthRun:
    """One chirp run: the fitted ``F_des -> F`` model and its -3 dB cutoffs [Hz]."""

    seed: int
    cutoff_hz: float
    frf_cutoff_hz: float | None
    num: tuple[float, ...]
    den: tuple[float, ...]
    fit_percent: float
    converged: bool
    order: tuple[int, int] = (0, 0)
    candidates: tuple[Mapping[str, Any], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "cutoff_hz": self.cutoff_hz, "frf_cutoff_hz": self.frf_cutoff_hz,
                "num": list(self.num), "den": list(self.den), "fit_percent": self.fit_percent,
                "converged": self.converged, "order": {"n": self.order[0], "m": self.order[1]},
                "candidates": [dict(c) for c in self.candidates]}


@dataclass(frozen=True)
class BandwidthResult:
    """Force-control bandwidth of one architecture.

    ``cutoff_hz`` summarizes the -3 dB cutoffs of the fitted reduced-order models; ``frf``
    (first run) holds the H1 estimate ``F_des -> F``: ``f_hz``, ``mag_db``, ``phase_deg``,
    ``coherence`` up to the chirp's end frequency.
    """

    arch: str
    runs: tuple[BandwidthRun, ...]
    cutoff_hz: Summary
    frf_cutoff_hz: Summary
    frf: Mapping[str, tuple[float, ...]]
    order: tuple[int, int]
    settings: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "bandwidth", "arch": self.arch, "cutoff_hz": self.cutoff_hz.to_dict(),
                "frf_cutoff_hz": self.frf_cutoff_hz.to_dict(), "order": {"n": self.order[0], "m": self.order[1]},
                "runs": [r.to_dict() for r in self.runs], "frf": {k: list(v) for k, v in self.frf.items()},
                "settings": dict(self.settings)}


def _frf_cutoff(f, H, coh, *, f_ref_max: float, min_coherence: float = 0.8) -> float | None:
    """First frequency where the (coherent) FRF magnitude falls below -3 dB of its
    low-frequency level (mean over ``f <= f_ref_max``), linear interpolation in log f."""
    ok = (coh >= min_coherence) & (f > 0) & np.isfinite(H)
    f, mag = f[ok], np.abs(H[ok])
    if f.size < 3:
        return None
    low = f <= f_ref_max
    if not low.any():
        return None
    level = float(np.mean(mag[low])) / math.sqrt(2.0)
    below = np.nonzero(mag < level)[0]
    if below.size == 0 or below[0] == 0:
        return None
    i = int(below[0])
    l0, l1 = math.log(f[i - 1]), math.log(f[i])
    m0, m1 = mag[i - 1], mag[i]
    return float(math.exp(l0 + (l1 - l0) * (m0 - level) / (m0 - m1)))


def _fit_reduced(exp, orders, *, fit_tol: float):
    """SRIVC fits of the candidate orders; the lowest acceptable one within ``fit_tol`` Fit%
    points of the best acceptable (converged, stable, DC gain in (0.5, 2)).

    Returns (fit, fit_percent, (n, m), candidate summaries)."""
    import warnings

    from ..sysid.srivc import srivc

    y = exp.y
    fits = []
    cands = []
    for n, m in orders:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                f = srivc(exp, n=n, m=m, intersample="zoh", offset="estimate")
            except ConvergenceError as e:  # a degenerate candidate: not acceptable
                cands.append({"n": n, "m": m, "fit_percent": None, "dc_gain": None, "acceptable": False,
                              "message": str(e)})
                fits.append((None, -math.inf, False))
                continue
            yhat = f.simulate(exp)
        fp = float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))
        dc = float(f.num[-1] / f.den[-1]) if f.den[-1] != 0 else math.inf
        ok = bool(f.converged and f.stable and math.isfinite(fp) and 0.5 < dc < 2.0)
        cands.append({"n": n, "m": m, "fit_percent": fp if math.isfinite(fp) else None,
                      "dc_gain": dc if math.isfinite(dc) else None, "acceptable": ok})
        fits.append((f, fp, ok))
    good = [i for i, (_, _, ok) in enumerate(fits) if ok]
    if not good:
        raise DataError(f"{exp.name}: no reduced-order model ({', '.join(f'{n}/{m}' for n, m in orders)}) "
                        f"converged to a stable fit with DC gain near 1; check the loop (is it stable?)")
    best = max(fits[i][1] for i in good)
    i = next(i for i in good if fits[i][1] >= best - fit_tol)
    return fits[i][0], fits[i][1], orders[i], cands


def bandwidth_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 1,
                         seed: int = 0, config: EmulatorConfig | None = None, f0_hz: float = 0.1,
                         f1_hz: float = 50.0, amplitude: float = 5.0, offset: float = 15.0,
                         duration: float = 60.0, order: tuple[int, int] | str = "auto",
                         max_order: int = 6, fit_tol: float = 0.5,
                         progress: Progress = None) -> BandwidthResult:
    """Force-control bandwidth: logarithmic chirp of ``F_des`` in contact, reduced-order fit.

    The axis starts at rest pressing with ``offset`` (:func:`in_contact_state`);
    ``F_des(t) = offset + amplitude sin(phi(t))`` sweeps logarithmically from ``f0_hz``
    to ``f1_hz`` in ``duration``.  The transfer function ``F_des -> F`` (measured force,
    offsets removed) of order ``order = (n, m)`` is fitted by SRIVC
    (:func:`mmtool.sysid.srivc.srivc`, zoh, output offset estimated) and its -3 dB cutoff
    reported; the H1 FRF gives an independent nonparametric cutoff.

    Parameters
    ----------
    plant : AxisPlant
        The axis.
    arch : str
        ``"unified"`` | ``"lf"`` | ``"rb"``.
    gains : mapping
        Gains of ``arch`` (contract keys, SI units).
    runs, seed : int
        Repetitions, with noise seeds ``seed, seed + 1, ...``.
    config : EmulatorConfig, optional
        Emulator options (default :data:`DEFAULT_CONFIG`).
    f0_hz, f1_hz : float
        Sweep start and end frequency [Hz] (paper: 0.1, 50).
    amplitude, offset : float
        Sweep amplitude and force offset [N] (paper: 5, 15).
    duration : float
        Sweep length [s].
    order : (int, int)
        Denominator and numerator order of the reduced model.
    progress : callable, optional
        ``progress(stage, done, total)``.
    """
    from ..sysid.excitation import chirp_phase
    from ..sysid.experiment import Experiment
    from ..sysid.frf import frf

    g = check_gains(arch, gains)
    seeds = _seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    _positive("amplitude", amplitude, "N")
    _positive("offset", offset, "N")
    _positive("duration", duration, "s")
    if not 0 < f0_hz < f1_hz < 0.5 / cfg.dt:
        raise OptionError(f"chirp: need 0 < f0_hz < f1_hz < Nyquist {0.5 / cfg.dt:g} Hz, got "
                          f"{f0_hz!r}, {f1_hz!r}")
    if amplitude >= offset:
        raise OptionError(f"chirp: amplitude {amplitude:g} N must stay below the offset {offset:g} N "
                          f"(the force would reach 0 N and contact could be lost)")
    if order == "auto":
        if isinstance(max_order, bool) or not isinstance(max_order, int) or not 1 <= max_order <= 8:
            raise OptionError(f"max_order: need an integer in 1..8, got {max_order!r}")
        orders = [(k, k - 1) for k in range(1, max_order + 1)]
    elif (isinstance(order, tuple) and len(order) == 2 and all(isinstance(v, int) for v in order)
          and order[0] >= 1 and 0 <= order[1] < order[0]):
        orders = [order]
    else:
        raise OptionError(f"order: give 'auto' or a tuple (n, m) with n >= 1 and 0 <= m < n, got {order!r}")
    init, surface = in_contact_state(plant, offset)
    emu = AxisEmulator(plant, cfg)
    N = int(round(duration / cfg.dt))
    t = np.arange(N) * cfg.dt
    F_des = offset + amplitude * np.sin(chirp_phase(t, f0_hz=f0_hz, f1_hz=f1_hz, duration=duration,
                                                    method="logarithmic"))
    out: list[BandwidthRun] = []
    frf_data: dict[str, tuple[float, ...]] = {}
    for i, s in enumerate(seeds):
        _report(progress, f"bandwidth {arch}", i, len(seeds))
        ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)
        rec = _run(emu, ctrl, duration, what=f"bandwidth (seed {s})", arch=arch, gains=g, surface=surface,
                   initial=init, seed=s)
        F = rec.measured["F"]
        if np.any(~rec.true["contact"]):
            raise UnstableError(f"bandwidth {arch}: contact was lost during the chirp (seed {s}, first at t = "
                                f"{float(np.argmax(~rec.true['contact'])) * cfg.dt:.4g} s); the loop is too "
                                f"aggressive or unstable for these gains: retune {arch} or lower the chirp "
                                f"amplitude")
        u, y = F_des - offset, F - offset
        exp = Experiment(u=u, y=y, dt=cfg.dt, name=f"bandwidth {arch} seed {s}")
        fit, fitp, (n, m), cands = _fit_reduced(exp, orders, fit_tol=fit_tol)
        try:
            fc = cutoff_hz(fit.num, fit.den)
        except DataError:
            fc = math.nan
        H = frf(u, y, dt=cfg.dt, nperseg=max(16, N // 4), name=f"bandwidth {arch}")
        fc_frf = _frf_cutoff(np.asarray(H.f_hz), np.asarray(H.H), np.asarray(H.coherence),
                             f_ref_max=max(1.0, 4 * f0_hz), min_coherence=0.8)
        if i == 0:
            sel = (H.f_hz > 0) & (H.f_hz <= f1_hz)
            Hs = np.asarray(H.H)[sel]
            frf_data = {"f_hz": tuple(np.asarray(H.f_hz)[sel].tolist()),
                        "mag_db": tuple((20.0 * np.log10(np.abs(Hs))).tolist()),
                        "phase_deg": tuple(np.degrees(np.unwrap(np.angle(Hs))).tolist()),
                        "coherence": tuple(np.asarray(H.coherence)[sel].tolist())}
        out.append(BandwidthRun(seed=s, cutoff_hz=fc, frf_cutoff_hz=fc_frf,
                                num=tuple(map(float, fit.num)), den=tuple(map(float, fit.den)),
                                fit_percent=float(fitp), converged=bool(fit.converged),
                                order=(n, m), candidates=tuple(cands)))
    _report(progress, f"bandwidth {arch}", len(seeds), len(seeds))
    settings = {"f0_hz": f0_hz, "f1_hz": f1_hz, "amplitude": amplitude, "offset": offset,
                "duration": duration, "sweep": "logarithmic", "fit": "srivc zoh, output offset estimated",
                "order_rule": (f"lowest n (m = n - 1, n <= {max_order}) whose converged, stable fit with DC gain "
                               f"in (0.5, 2) is within {fit_tol:g} Fit% points of the best"
                               if order == "auto" else f"fixed {order}"),
                "config": cfg.to_dict(), "gains": g}
    return BandwidthResult(arch=arch, runs=tuple(out), cutoff_hz=Summary.of([r.cutoff_hz for r in out]),
                           frf_cutoff_hz=Summary.of([r.frf_cutoff_hz for r in out]), frf=frf_data,
                           order=out[0].order, settings=settings)


# --------------------------------------------------------------------------- collision
@dataclass(frozen=True)
class CollisionRun:
    """Metrics of one collision run (times from the force command at ``t = 0``) [s, N, m/s].

    ``t_xp`` is the time from reaching ``F_des`` until ``xp`` stays at ``xp_des``
    (``None`` for rb, whose micro is held, or when it never settles within the run).
    """

    seed: int
    t_contact: float | None
    t_force: float | None
    t_force_settled: float | None
    force_rmse: float
    t_xp: float | None
    max_force: float
    impact_velocity: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "t_contact": self.t_contact, "t_force": self.t_force,
                "t_force_settled": self.t_force_settled, "force_rmse": self.force_rmse,
                "t_xp": self.t_xp, "max_force": self.max_force, "impact_velocity": self.impact_velocity}


_COLLISION_METRICS = ("t_contact", "t_force", "t_force_settled", "force_rmse", "t_xp", "max_force",
                      "impact_velocity")


@dataclass(frozen=True)
class CollisionResult:
    """Collision with a surface ``gap`` away; per-run metrics and their summaries."""

    arch: str
    gap: float
    F_des: float
    duration: float
    runs: tuple[CollisionRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]
    trace: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def inside_rom(self) -> bool:
        return bool(self.settings.get("inside_rom"))

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "collision", "arch": self.arch, "gap": self.gap, "F_des": self.F_des,
                "duration": self.duration, "inside_rom": self.inside_rom,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings),
                "trace": {k: list(v) for k, v in self.trace.items()}}


def collision_metrics(t, F, xp, *, F_des: float, rom_m: float, xp_des: float = 0.0,
                      metrics: MetricSettings = MetricSettings(), has_xp: bool = True) -> dict[str, float | None]:
    """Collision metrics of sampled signals (docs/experiments.md): ``t_contact``, ``t_force``,
    ``t_force_settled``, ``force_rmse`` (whole record), ``t_xp`` (after ``t_force``), ``max_force``."""
    t = np.asarray(t, dtype=float)
    F = np.asarray(F, dtype=float)
    tc = first_time(t, F, metrics.contact_force)
    tf = first_time(t, F, (1.0 - metrics.force_band) * F_des, start=tc if tc is not None else -math.inf) \
        if tc is not None else None
    ts = settling_time(t, F, F_des, metrics.force_band * F_des, start=tc) if tc is not None else None
    txp = None
    if has_xp and tf is not None:
        s = settling_time(t, xp, xp_des, metrics.xp_band * rom_m, start=tf)
        txp = None if s is None else s - tf
    return {"t_contact": tc, "t_force": tf, "t_force_settled": ts, "force_rmse": rmse(F_des - F),
            "t_xp": txp, "max_force": float(np.max(F))}


def collision_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, gap: float = 2e-3,
                         F_des: float = 20.0, runs: int = 10, seed: int = 0, duration: float | None = None,
                         config: EmulatorConfig | None = None, metrics: MetricSettings = MetricSettings(),
                         progress: Progress = None) -> CollisionResult:
    """Collision with an object: start at rest ``gap`` [m] from the surface, command ``F_des`` at ``t = 0``.

    The controller is in force mode from the start (as in the paper): out of contact
    ``F = 0``, so the force error ``F_des`` itself drives the approach (its velocity is
    what each architecture commands; reported as ``impact_velocity``, the true TCP
    velocity ``vM + vp`` at the contact instant).  ``xp_des = 0``.  The paper's cases:
    ``gap = 2 mm`` (inside the +-2.5 mm range of motion) and ``10 mm`` (outside), ten runs.

    Parameters
    ----------
    gap : float
        Distance to the surface [m], > 0.
    F_des : float
        Desired force [N].
    duration : float, optional
        Run length [s] (the force RMSE window is the whole run); default 5 s inside the
        range of motion, 10 s outside.
    metrics : MetricSettings
        Thresholds (see :class:`MetricSettings`).
    """
    g = check_gains(arch, gains)
    seeds = _seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    _positive("gap", gap, "m")
    _positive("F_des", F_des, "N")
    inside = gap < plant.rom_m
    if duration is None:
        duration = 5.0 if inside else 10.0
    _positive("duration", duration, "s")
    emu = AxisEmulator(plant, cfg)
    init = State(xM=0.0, xa=0.0, xp=0.0)
    out = []
    for i, s in enumerate(seeds):
        _report(progress, f"collision {arch} gap {gap * 1e3:g} mm", i, len(seeds))
        ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)
        rec = _run(emu, ctrl, duration, what=f"collision (gap {gap * 1e3:g} mm, seed {s})", arch=arch, gains=g,
                   surface=gap, initial=init, seed=s)
        mt = collision_metrics(rec.t, rec.measured["F"], rec.measured["xp"], F_des=F_des,
                               rom_m=plant.rom_m, metrics=metrics, has_xp=get_arch(arch).uses_micro)
        contact = np.asarray(rec.true["contact"])
        v_imp = None
        if contact.any():
            k = int(np.argmax(contact))
            v_imp = float(rec.true["vM"][k] + rec.true["vp"][k])
        out.append(CollisionRun(seed=s, impact_velocity=v_imp, **mt))
        if i == 0:
            trace = _trace(rec, F_des)
    _report(progress, f"collision {arch} gap {gap * 1e3:g} mm", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out]) for k in _COLLISION_METRICS}
    settings = {"inside_rom": inside, "rom_m": plant.rom_m, "metrics": metrics.to_dict(),
                "start": "at rest, xp = xa = 0, force mode with F_des from t = 0",
                "rmse_window": [0.0, duration], "config": cfg.to_dict(), "gains": g}
    return CollisionResult(arch=arch, gap=float(gap), F_des=float(F_des), duration=float(duration),
                           runs=tuple(out), summary=summary, settings=settings, trace=trace)


# --------------------------------------------------------------------------- trajectory
@dataclass(frozen=True)
class TrajectoryRun:
    """Metrics of one force-trajectory run [N, N, m] (``xp_rmse`` is ``None`` for rb)."""

    seed: int
    max_force_error: float
    force_rmse: float
    xp_rmse: float | None
    overshoot: float

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "max_force_error": self.max_force_error, "force_rmse": self.force_rmse,
                "xp_rmse": self.xp_rmse, "overshoot": self.overshoot}


@dataclass(frozen=True)
class TrajectoryResult:
    """Force-trajectory metrics per run, summaries, and decimated traces of the first run."""

    arch: str
    runs: tuple[TrajectoryRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]
    trace: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "trajectory", "arch": self.arch,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings),
                "trace": {k: list(v) for k, v in self.trace.items()}}


def force_trajectory(t, *, low: float = 10.0, high: float = 20.0, hold: float = 1.5,
                     transition: float = 0.25, start: float = 1.0) -> np.ndarray:
    """``F_des(t)``: ``low`` until ``start``, then quintic transitions low -> high -> low ...
    of ``transition`` [s], each followed by ``hold`` [s] at the new level."""
    t = np.asarray(t, dtype=float)
    F = np.full(t.shape, float(low))
    period = 2.0 * (transition + hold)
    tt = t - start
    ph = np.mod(np.maximum(tt, 0.0), period)
    up = quintic(ph, 0.0, transition, low, high)
    down = quintic(ph, transition + hold, transition, high, low)
    F = np.where(ph < transition + hold, up, down)
    return np.where(tt < 0.0, float(low), F)


def trajectory_metrics(F_des, F, xp, *, xp_des: float = 0.0, has_xp: bool = True) -> dict[str, float | None]:
    """``max_force_error = max |F_des - F|``, ``force_rmse``, ``xp_rmse`` (of ``xp - xp_des``)
    and ``overshoot = max(F - max F_des, 0)`` over the whole record."""
    F_des = np.asarray(F_des, dtype=float)
    F = np.asarray(F, dtype=float)
    e = F_des - F
    return {"max_force_error": float(np.max(np.abs(e))), "force_rmse": rmse(e),
            "xp_rmse": rmse(np.asarray(xp, dtype=float) - xp_des) if has_xp else None,
            "overshoot": float(max(np.max(F - np.max(F_des)), 0.0))}


def trajectory_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 5,
                          seed: int = 0, low: float = 10.0, high: float = 20.0, transition: float = 0.25,
                          hold: float = 1.5, cycles: int = 2, config: EmulatorConfig | None = None,
                          progress: Progress = None) -> TrajectoryResult:
    """Force trajectory ``low`` <-> ``high`` [N] with fifth-order polynomial transitions, in contact.

    Starts at rest pressing with ``low`` (:func:`in_contact_state`); 1 s at ``low``, then
    ``cycles`` times: up in ``transition`` s, ``hold`` s, down in ``transition`` s, ``hold`` s.
    Metrics over the whole run (:func:`trajectory_metrics`, measured signals).  The paper
    does not state the transition time; 0.25 s is mmtool's choice (docs/experiments.md).
    """
    g = check_gains(arch, gains)
    seeds = _seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    _positive("low", low, "N")
    _positive("transition", transition, "s")
    _positive("hold", hold, "s")
    if not high > low:
        raise OptionError(f"trajectory: high {high!r} N must exceed low {low!r} N")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise OptionError(f"cycles: need an integer >= 1, got {cycles!r}")
    start = 1.0
    duration = start + cycles * 2.0 * (transition + hold)
    init, surface = in_contact_state(plant, low)
    emu = AxisEmulator(plant, cfg)
    n = int(round(duration / cfg.dt))
    t = np.arange(n) * cfg.dt
    F_des = force_trajectory(t, low=low, high=high, hold=hold, transition=transition, start=start)
    out = []
    for i, s in enumerate(seeds):
        _report(progress, f"trajectory {arch}", i, len(seeds))
        ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)
        rec = _run(emu, ctrl, duration, what=f"trajectory (seed {s})", arch=arch, gains=g, surface=surface,
                   initial=init, seed=s)
        mt = trajectory_metrics(F_des, rec.measured["F"], rec.measured["xp"], has_xp=get_arch(arch).uses_micro)
        out.append(TrajectoryRun(seed=s, **mt))
        if i == 0:
            trace = _trace(rec, F_des)
    _report(progress, f"trajectory {arch}", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out])
               for k in ("max_force_error", "force_rmse", "xp_rmse", "overshoot")}
    settings = {"low": low, "high": high, "transition": transition, "hold": hold, "cycles": cycles,
                "start": start, "duration": duration, "config": cfg.to_dict(), "gains": g}
    return TrajectoryResult(arch=arch, runs=tuple(out), summary=summary, settings=settings, trace=trace)


# --------------------------------------------------------------------------- peg-in-hole
class _Resumable:
    """Wraps a controller so that a run can be continued in a new emulator call.

    Each segment is run one sample longer than kept; the controller is deep-copied just
    before that extra sample and the copy continues the next segment, so its internal
    state (derivative filter, sample counter) is exactly that of one uninterrupted run.
    """

    def __init__(self, ctrl):
        self.inner = ctrl
        self.t0 = 0.0
        self.calls = 0
        self.snap_at = -1
        self.snap = None

    def __call__(self, t, m):
        if self.calls == self.snap_at:
            self.snap = copy.deepcopy(self.inner)
        self.calls += 1
        return self.inner(self.t0 + t, m)


def _state_at(rec, k: int) -> State:
    tr = rec.true
    return State(xM=float(tr["xM"][k]), vM=float(tr["vM"][k]), aM=float(tr["aM"][k]),
                 xa=float(tr["xa"][k]), va=float(tr["va"][k]), aa=float(tr["aa"][k]),
                 xp=float(tr["xp"][k]), vp=float(tr["vp"][k]))


@dataclass(frozen=True)
class PegRun:
    """One peg-in-hole run: hole offset [m], engagement and insertion times [s]."""

    seed: int
    hole_offset: tuple[float, float]
    t_engage: float | None
    t_insert: float | None
    max_force: float

    @property
    def inserted(self) -> bool:
        return self.t_insert is not None

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "hole_offset": list(self.hole_offset), "t_engage": self.t_engage,
                "t_insert": self.t_insert, "inserted": self.inserted, "max_force": self.max_force}


@dataclass(frozen=True)
class PegResult:
    arch: str
    runs: tuple[PegRun, ...]
    summary: Mapping[str, Summary]
    settings: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": "peg-in-hole", "arch": self.arch,
                "summary": {k: v.to_dict() for k, v in self.summary.items()},
                "runs": [r.to_dict() for r in self.runs], "settings": dict(self.settings)}


def peg_in_hole_experiment(plant_z: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 10,
                           seed: int = 0, F_des: float = 20.0, peg_diameter: float = 16e-3,
                           hole_diameter: float = 16.8e-3, offset_max: float = 1.5e-3,
                           pitch: float = 0.5e-3, speed: float = 2e-3, catch_depth: float = 0.2e-3,
                           insert_depth: float = 10e-3, timeout: float = 60.0,
                           config: EmulatorConfig | None = None, progress: Progress = None) -> PegResult:
    """Peg-in-hole with a spiral search: insertion time.

    The z axis (``plant_z``, +x of the emulator = down into the part) runs the
    architecture's force controller with ``F_des`` (the paper's -20 N in z), starting at
    rest pressing on the top surface (:func:`in_contact_state`).  The lateral search is a
    spiral of the peg's lateral offset (pitch ``pitch``, path speed ``speed``), the same
    kinematic path for every architecture (lateral dynamics are not emulated; see
    docs/experiments.md).  The hole centre lies at a random offset (uniform in a disc of
    radius ``offset_max``, drawn from the run's seed: the peg's pose in the gripper is
    uncertain).  Hole geometry: while the lateral offset to the hole centre is within the
    radial clearance ``(hole_diameter - peg_diameter) / 2``, the surface under the peg is
    gone and the peg can drop; once its tip is ``catch_depth`` below the top surface the
    hole wall holds it (the search stops, *engaged*); if it leaves the clearance before, the
    top surface is back under it (the edge pushes it up).  The peg is *inserted* when the
    tip is ``insert_depth`` below the top surface; insertion time is measured from the start
    of the search.  Runs that do not insert within ``timeout`` give ``None``.
    """
    g = check_gains(arch, gains)
    seeds = _seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    for name, v in (("F_des", F_des), ("peg_diameter", peg_diameter), ("offset_max", offset_max),
                    ("pitch", pitch), ("speed", speed), ("catch_depth", catch_depth),
                    ("insert_depth", insert_depth), ("timeout", timeout)):
        _positive(name, v, "s" if name == "timeout" else ("m/s" if name == "speed" else
                                                           ("N" if name == "F_des" else "m")))
    clearance = 0.5 * (hole_diameter - peg_diameter)
    if not clearance > 0:
        raise OptionError(f"peg-in-hole: hole diameter {hole_diameter!r} m must exceed the peg "
                          f"diameter {peg_diameter!r} m")
    if pitch > 2 * clearance:
        raise OptionError(f"peg-in-hole: spiral pitch {pitch * 1e3:g} mm exceeds the clearance "
                          f"diameter {2e3 * clearance:g} mm; the search could pass the hole")
    init, top = in_contact_state(plant_z, F_des)
    emu = AxisEmulator(plant_z, cfg)
    dt = cfg.dt
    n_max = int(round(timeout / dt))
    t_all = np.arange(n_max) * dt
    sx, sy = spiral(t_all, pitch=pitch, speed=speed)
    out = []
    for i, s in enumerate(seeds):
        _report(progress, f"peg-in-hole {arch}", i, len(seeds))
        rng = np.random.default_rng(s)
        r0 = offset_max * math.sqrt(rng.uniform())
        a0 = rng.uniform(0.0, 2.0 * math.pi)
        hx, hy = r0 * math.cos(a0), r0 * math.sin(a0)
        inside = np.hypot(sx - hx, sy - hy) <= clearance
        ctrl = _Resumable(make_controller(arch, g, dt=dt, F_des=F_des, xp_des=0.0))
        state = init
        k = 0
        engaged_k = None
        insert_k = None
        fmax = 0.0
        while k < n_max and insert_k is None:
            hole = engaged_k is not None or bool(inside[k])
            if engaged_k is not None:  # free fall into the hole: chunks until inserted
                seg = min(n_max - k, 500)
            else:
                flips = np.nonzero(inside[k:] != inside[k])[0]
                seg = int(flips[0]) if flips.size else n_max - k
            ctrl.snap_at = seg
            ctrl.calls = 0
            ctrl.t0 = k * dt
            rec = _run(emu, ctrl, (seg + 1) * dt, what=f"peg-in-hole (run {i + 1})", arch=arch, gains=g,
                       t0=k * dt, surface=None if hole else top, initial=state, seed=rng)
            depth = np.asarray(rec.true["xM"][:seg]) + np.asarray(rec.true["xp"][:seg]) - top
            fmax = max(fmax, float(np.max(rec.true["F"][:seg])))
            if hole and engaged_k is None:
                hit = np.nonzero(depth >= catch_depth)[0]
                if hit.size:
                    engaged_k = k + int(hit[0])
            if engaged_k is not None:
                hit = np.nonzero(depth >= insert_depth)[0]
                if hit.size:
                    insert_k = k + int(hit[0])
                    break
            state = _state_at(rec, seg)
            ctrl.inner = ctrl.snap
            k += seg
        out.append(PegRun(seed=s, hole_offset=(hx, hy),
                          t_engage=None if engaged_k is None else engaged_k * dt,
                          t_insert=None if insert_k is None else insert_k * dt, max_force=fmax))
    _report(progress, f"peg-in-hole {arch}", len(seeds), len(seeds))
    summary = {k: Summary.of([getattr(r, k) for r in out]) for k in ("t_engage", "t_insert", "max_force")}
    summary["t_drop"] = Summary.of([None if r.t_insert is None else r.t_insert - r.t_engage for r in out])
    settings = {"F_des": F_des, "peg_diameter": peg_diameter, "hole_diameter": hole_diameter,
                "clearance": clearance, "offset_max": offset_max, "pitch": pitch, "speed": speed,
                "catch_depth": catch_depth, "insert_depth": insert_depth, "timeout": timeout,
                "lateral": "kinematic spiral, identical for all architectures", "axis": "z",
                "config": cfg.to_dict(), "gains": g}
    return PegResult(arch=arch, runs=tuple(out), summary=summary, settings=settings)


# --------------------------------------------------------------------------- comparison table
#: The paper's Table "overall comparison" (values and relative improvements of unified, in %).
PAPER: dict[tuple[str, str], dict[str, float | None]] = {
    ("bandwidth", "cutoff_hz"): dict(unified=17.34, lf=8.13, rb=1.39, impr_lf=113, impr_rb=1150),
    ("collision_inside", "t_contact"): dict(unified=0.11, lf=0.33, rb=0.90, impr_lf=68, impr_rb=88),
    ("collision_inside", "force_rmse"): dict(unified=2.06, lf=2.85, rb=5.63, impr_lf=28, impr_rb=63),
    ("collision_inside", "t_force"): dict(unified=1.32, lf=1.69, rb=3.55, impr_lf=22, impr_rb=63),
    ("collision_inside", "t_xp"): dict(unified=0.51, lf=1.41, rb=None, impr_lf=64, impr_rb=None),
    ("collision_outside", "t_contact"): dict(unified=1.40, lf=2.46, rb=5.31, impr_lf=43, impr_rb=74),
    ("collision_outside", "force_rmse"): dict(unified=6.86, lf=9.30, rb=12.92, impr_lf=26, impr_rb=47),
    ("collision_outside", "t_force"): dict(unified=2.79, lf=4.31, rb=8.14, impr_lf=35, impr_rb=66),
    ("collision_outside", "t_xp"): dict(unified=1.87, lf=3.96, rb=None, impr_lf=53, impr_rb=None),
    ("trajectory", "max_force_error"): dict(unified=1.51, lf=1.25, rb=8.42, impr_lf=-21, impr_rb=82),
    ("trajectory", "force_rmse"): dict(unified=0.36, lf=0.22, rb=1.89, impr_lf=-61, impr_rb=81),
    ("trajectory", "xp_rmse"): dict(unified=3.43e-5, lf=5.19e-5, rb=None, impr_lf=34, impr_rb=None),
    ("peg-in-hole", "t_insert"): dict(unified=6.56, lf=19.35, rb=29.77, impr_lf=66, impr_rb=78),
}
_NONE = dict(unified=None, lf=None, rb=None, impr_lf=None, impr_rb=None)
#: Extra rows of mmtool (not in the paper's table): force settling and impact peak.
for _k in ("collision_inside", "collision_outside"):
    PAPER[(_k, "t_force_settled")] = dict(_NONE)
    PAPER[(_k, "max_force")] = dict(_NONE)

#: Rows of the table: (experiment key, metric, label, unit, higher is better).
_ROWS = (
    ("bandwidth", "cutoff_hz", "-3 dB cutoff frequency", "Hz", True),
    ("collision_inside", "t_contact", "contact established", "s", False),
    ("collision_inside", "force_rmse", "RMSE force", "N", False),
    ("collision_inside", "t_force", "desired force reached", "s", False),
    ("collision_inside", "t_xp", "desired position xp reached", "s", False),
    ("collision_outside", "t_contact", "contact established", "s", False),
    ("collision_outside", "force_rmse", "RMSE force", "N", False),
    ("collision_outside", "t_force", "desired force reached", "s", False),
    ("collision_outside", "t_xp", "desired position xp reached", "s", False),
    ("trajectory", "max_force_error", "maximum force error", "N", False),
    ("trajectory", "force_rmse", "RMSE force", "N", False),
    ("trajectory", "xp_rmse", "RMSE position xp", "m", False),
    ("peg-in-hole", "t_insert", "task time", "s", False),
    ("collision_inside", "t_force_settled", "force settled (mmtool)", "s", False),
    ("collision_inside", "max_force", "impact peak (mmtool)", "N", False),
    ("collision_outside", "t_force_settled", "force settled (mmtool)", "s", False),
    ("collision_outside", "max_force", "impact peak (mmtool)", "N", False),
)


@dataclass(frozen=True)
class ComparisonRow:
    """One metric of the overall comparison: emulated mean (and std) per architecture, the
    relative improvement of unified over lf and rb [%], and the paper's values."""

    experiment: str
    metric: str
    label: str
    unit: str
    higher_is_better: bool
    values: Mapping[str, float | None]
    std: Mapping[str, float | None]
    improvement: Mapping[str, float | None]
    paper: Mapping[str, float | None]
    paper_improvement: Mapping[str, float | None]

    def to_dict(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "metric": self.metric, "label": self.label,
                "unit": self.unit, "higher_is_better": self.higher_is_better,
                "values": dict(self.values), "std": dict(self.std), "improvement": dict(self.improvement),
                "paper": dict(self.paper), "paper_improvement": dict(self.paper_improvement)}


_CSV_COLUMNS = ("experiment", "metric", "unit", "unified", "lf", "rb", "unified_std", "lf_std", "rb_std",
                "improvement_vs_lf_percent", "improvement_vs_rb_percent", "paper_unified", "paper_lf",
                "paper_rb", "paper_improvement_vs_lf_percent", "paper_improvement_vs_rb_percent")


@dataclass(frozen=True)
class ComparisonTable:
    """The paper's overall comparison, emulated (rows in the paper's order)."""

    rows: tuple[ComparisonRow, ...]

    def row(self, experiment: str, metric: str) -> ComparisonRow:
        for r in self.rows:
            if r.experiment == experiment and r.metric == metric:
                return r
        raise KeyError(f"no row {experiment}/{metric}")

    def to_dict(self) -> dict[str, Any]:
        return {"rows": [r.to_dict() for r in self.rows],
                "improvement": "unified vs other: 100 (other - unified) / other for lower-is-better "
                               "metrics, 100 (unified - other) / other for the bandwidth"}

    def to_csv(self) -> str:
        """CSV text (header + one row per metric; empty cells for missing values)."""
        def fmt(v):
            return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.6g}"

        lines = [",".join(_CSV_COLUMNS)]
        for r in self.rows:
            cells = [r.experiment, r.metric, r.unit]
            cells += [fmt(r.values.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.std.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.improvement.get("lf")), fmt(r.improvement.get("rb"))]
            cells += [fmt(r.paper.get(a)) for a in ARCHITECTURES]
            cells += [fmt(r.paper_improvement.get("lf")), fmt(r.paper_improvement.get("rb"))]
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"


def _metric_of(result: Any, metric: str) -> Summary | None:
    if result is None:
        return None
    if isinstance(result, BandwidthResult):
        return result.cutoff_hz if metric == "cutoff_hz" else None
    summ = getattr(result, "summary", None)
    return summ.get(metric) if summ is not None else None


def comparison_table(results: Mapping[str, Mapping[str, Any]]) -> ComparisonTable:
    """Build the overall comparison from experiment results.

    Parameters
    ----------
    results : mapping
        ``results[key][arch]`` with ``key`` one of ``"bandwidth"``, ``"collision_inside"``,
        ``"collision_outside"``, ``"trajectory"``, ``"peg-in-hole"`` and the result objects of
        the experiment functions; missing entries give empty cells.
    """
    rows = []
    for key, metric, label, unit, hib in _ROWS:
        per = results.get(key, {})
        vals, stds = {}, {}
        for a in ARCHITECTURES:
            s = _metric_of(per.get(a), metric)
            vals[a] = None if s is None else s.mean
            stds[a] = None if s is None else s.std
        impr = {o: relative_improvement(vals["unified"], vals[o], higher_is_better=hib) for o in ("lf", "rb")}
        pp = PAPER[(key, metric)]
        rows.append(ComparisonRow(experiment=key, metric=metric, label=label, unit=unit, higher_is_better=hib,
                                  values=vals, std=stds, improvement=impr,
                                  paper={a: pp[a] for a in ARCHITECTURES},
                                  paper_improvement={"lf": pp["impr_lf"], "rb": pp["impr_rb"]}))
    return ComparisonTable(rows=tuple(rows))


#: Paper repetitions per experiment (the chirp's are not stated: mmtool uses 3).
PAPER_RUNS = {"bandwidth": 3, "collision": 10, "trajectory": 5, "peg-in-hole": 10}


def run_experiments(plants: Mapping[str, AxisPlant], gains: Mapping[str, Mapping[str, Mapping[str, Any]]], *,
                    kinds: Sequence[str] = EXPERIMENTS, axis: str = "x", runs: int | None = None,
                    seed: int = 0, config: EmulatorConfig | None = None, quick: bool = False,
                    progress: Progress = None) -> dict[str, Any]:
    """Run several experiments for several architectures.

    Parameters
    ----------
    plants : mapping
        Axis plants by axis name (``axis`` for bandwidth/collision/trajectory, ``"z"`` for
        the peg-in-hole).
    gains : mapping
        ``gains[arch][axis]`` gains dicts (contract keys).
    kinds : sequence of str
        Experiments from :data:`EXPERIMENTS`.
    runs : int, optional
        Repetitions of every experiment (default: :data:`PAPER_RUNS`).
    quick : bool
        Shortened runs for smoke tests (chirp 20 s, collision 2 s / 4 s, one trajectory cycle,
        peg timeout 30 s).

    Returns
    -------
    dict
        ``{"results": {key: {arch: result}}, "table": ComparisonTable}``.
    """
    for k in kinds:
        if k not in EXPERIMENTS:
            raise OptionError(f"experiment {k!r} unknown; use one of {', '.join(EXPERIMENTS)} or all")
    res: dict[str, dict[str, Any]] = {}
    for arch, per_axis in gains.items():
        for k in kinds:
            ax = "z" if k == "peg-in-hole" else axis
            if ax not in plants:
                raise OptionError(f"experiment {k}: the plant has no axis {ax!r} (have: {', '.join(plants)})")
            if ax not in per_axis:
                raise OptionError(f"experiment {k}: no {arch} gains for axis {ax!r} (have: "
                                  f"{', '.join(per_axis) or 'none'}); tune that axis (mmtool tune --axis {ax})")
            g = per_axis[ax]
            n = runs if runs is not None else PAPER_RUNS[k]
            p = plants[ax]
            kw = dict(runs=n, seed=seed, config=config, progress=progress)
            if k == "bandwidth":
                res.setdefault("bandwidth", {})[arch] = bandwidth_experiment(
                    p, arch, g, duration=20.0 if quick else 60.0, **kw)
            elif k == "collision":
                res.setdefault("collision_inside", {})[arch] = collision_experiment(
                    p, arch, g, gap=2e-3, duration=2.0 if quick else None, **kw)
                res.setdefault("collision_outside", {})[arch] = collision_experiment(
                    p, arch, g, gap=10e-3, duration=4.0 if quick else None, **kw)
            elif k == "trajectory":
                res.setdefault("trajectory", {})[arch] = trajectory_experiment(
                    p, arch, g, cycles=1 if quick else 2, **kw)
            else:
                res.setdefault("peg-in-hole", {})[arch] = peg_in_hole_experiment(
                    p, arch, g, timeout=30.0 if quick else 60.0, **kw)
    return {"results": res, "table": comparison_table(res)}


# --------------------------------------------------------------------------- gains files
def load_gains_file(path) -> tuple[str, dict[str, dict[str, float]]]:
    """Read the gains of one architecture from a JSON file.

    Accepted forms: a ``mmtool tune`` result (``{"arch", "axis", "gains"}``), a
    ``mmtool tune --axis all`` result (``{"arch", "axes": {axis: {"gains"}}}``), or a hand-written
    ``{"arch", "gains"}`` (no axis: the gains apply to every axis, key ``"*"``).

    Returns
    -------
    arch : str
    gains : dict
        ``{axis or "*": gains dict}``, validated (:func:`check_gains`).
    """
    from ..io import read_json

    d = read_json(path, "gains file")
    src = str(path)
    if not isinstance(d, Mapping):
        raise DataError(f"{src}: expected a JSON object with 'arch' and 'gains' (a mmtool tune result), "
                        f"got {type(d).__name__}")
    arch = d.get("arch")
    if arch not in known_architectures():
        raise DataError(f"{src}: key 'arch' must be one of {', '.join(known_architectures())}, got {arch!r}; "
                        f"give a mmtool tune result")
    try:
        if "axes" in d and "gains" not in d:
            axes = d["axes"]
            if not isinstance(axes, Mapping) or not axes:
                raise DataError(f"{src}: 'axes' must map axis names to tune results")
            out = {}
            for ax, r in axes.items():
                if not isinstance(r, Mapping) or "gains" not in r:
                    raise DataError(f"{src}: axes.{ax} has no 'gains'; give a mmtool tune result")
                out[str(ax)] = check_gains(arch, r["gains"], source=f"{src} (axes.{ax}.gains)")
            return arch, out
        if "gains" not in d:
            raise DataError(f"{src}: missing key 'gains' (have: {', '.join(map(str, d))}); give a mmtool "
                            f"tune result or {{\"arch\": ..., \"gains\": {{...}}}}")
        ax = d.get("axis", "*")
        return arch, {str(ax): check_gains(arch, d["gains"], source=f"{src} (gains)")}
    except OptionError as e:  # bad file content: a data error naming the file and the key
        raise DataError(str(e)) from None
