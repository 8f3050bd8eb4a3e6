"""Force-control bandwidth (:func:`bandwidth_experiment`): chirp ``F_des`` 0.1-50 Hz, 5 N
amplitude, 15 N offset, in contact; SRIVC fit of a reduced-order ``F_des -> F`` model, its
-3 dB cutoff, and the H1 FRF with its own nonparametric cutoff (docs/experiments.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ...architectures.registry import check_gains
from ...errors import ConvergenceError, DataError, OptionError, UnstableError
from ...models import AxisPlant
from ...progress import Progress, report
from ..controllers import make_controller
from ..metrics import cutoff_hz
from ..plant import AxisEmulator, EmulatorConfig
from .common import DEFAULT_CONFIG, Summary, check_positive, in_contact_state, noise_seeds, run_checked

__all__ = ["BandwidthRun", "BandwidthResult", "bandwidth_experiment", "merge_bandwidth_results"]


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

    from ...sysid.srivc import srivc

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
            yhat = f.simulate(exp)  # an unstable candidate overflows: its fit is -inf, not acceptable
            fp = float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))
        dc = float(f.num[-1] / f.den[-1]) if f.den[-1] != 0 else math.inf
        ok = bool(f.converged and f.stable and math.isfinite(fp) and 0.5 < dc < 2.0)
        cands.append({"n": n, "m": m, "fit_percent": fp if math.isfinite(fp) else None,
                      "dc_gain": dc if math.isfinite(dc) else None, "acceptable": ok})
        fits.append((f, fp, ok))
    good = [i for i, (_, _, ok) in enumerate(fits) if ok]
    if not good:
        raise ConvergenceError(f"{exp.name}: no reduced-order model ({', '.join(f'{n}/{m}' for n, m in orders)}) "
                        f"converged to a stable fit with DC gain near 1; check the loop (is it stable?)")
    best = max(fits[i][1] for i in good)
    i = next(i for i in good if fits[i][1] >= best - fit_tol)
    return fits[i][0], fits[i][1], orders[i], cands


def bandwidth_experiment(plant: AxisPlant, arch: str, gains: Mapping[str, Any], *, runs: int = 1,
                         seed: int = 0, config: EmulatorConfig | None = None, f0_hz: float = 0.1,
                         f1_hz: float = 50.0, amplitude: float = 5.0, offset: float = 15.0,
                         duration: float = 60.0, order: tuple[int, int] | str = "auto",
                         max_order: int = 6, fit_tol: float = 0.5,
                         progress: Progress | None = None) -> BandwidthResult:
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
    from ...sysid.excitation import chirp_phase
    from ...sysid.experiment import Experiment
    from ...sysid.frf import frf

    g = check_gains(arch, gains)
    seeds = noise_seeds(seed, runs)
    cfg = config or DEFAULT_CONFIG
    check_positive("amplitude", amplitude, "N")
    check_positive("offset", offset, "N")
    check_positive("duration", duration, "s")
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
    ctrl = make_controller(arch, g, dt=cfg.dt, F_des=F_des, xp_des=0.0)  # each run resets it
    for i, s in enumerate(seeds):
        report(progress, f"bandwidth {arch}", i, len(seeds))
        rec = run_checked(emu, ctrl, duration, what=f"bandwidth (seed {s})", arch=arch, gains=g, surface=surface,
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
    report(progress, f"bandwidth {arch}", len(seeds), len(seeds))
    settings = {"f0_hz": f0_hz, "f1_hz": f1_hz, "amplitude": amplitude, "offset": offset,
                "duration": duration, "sweep": "logarithmic", "fit": "srivc zoh, output offset estimated",
                "order_rule": (f"lowest n (m = n - 1, n <= {max_order}) whose converged, stable fit with DC gain "
                               f"in (0.5, 2) is within {fit_tol:g} Fit% points of the best"
                               if order == "auto" else f"fixed {order}"),
                "config": emu.config.to_dict(), "gains": g}
    return BandwidthResult(arch=arch, runs=tuple(out), cutoff_hz=Summary.of([r.cutoff_hz for r in out]),
                           frf_cutoff_hz=Summary.of([r.frf_cutoff_hz for r in out]), frf=frf_data,
                           order=out[0].order, settings=settings)


def merge_bandwidth_results(parts) -> BandwidthResult:
    """One :class:`BandwidthResult` from the results of calls over consecutive seeds (the same
    plant, gains and settings; e.g. one call per run, in parallel processes): equal to the result
    of one :func:`bandwidth_experiment` call over all their runs (each run starts from the same
    state with its own seed, so it does not depend on the others).

    Raises
    ------
    OptionError
        No parts, or parts of different architectures, settings or non-consecutive seeds.
    """
    parts = list(parts)
    if not parts:
        raise OptionError("merge_bandwidth_results: no results given; pass at least one")
    first = parts[0]
    runs = tuple(r for p in parts for r in p.runs)
    if any(p.arch != first.arch or p.settings != first.settings for p in parts):
        raise OptionError("merge_bandwidth_results: the results differ in architecture or settings; merge "
                          "only runs of one experiment")
    if [r.seed for r in runs] != list(range(runs[0].seed, runs[0].seed + len(runs))):
        raise OptionError(f"merge_bandwidth_results: seeds {[r.seed for r in runs]} are not consecutive; "
                          f"pass the parts in seed order")
    return BandwidthResult(arch=first.arch, runs=runs, cutoff_hz=Summary.of([r.cutoff_hz for r in runs]),
                           frf_cutoff_hz=Summary.of([r.frf_cutoff_hz for r in runs]), frf=first.frf,
                           order=runs[0].order, settings=first.settings)
