"""Physical-parameter estimators of the surrogate models (DESIGN.md sections 1-2).

- :func:`identify_lowpass2` -- ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)`` (macro, micro active side).
  With ``zeta`` free: SRIVC (n = 2, m = 0), ``theta = [a1, a2, b0]`` and
  ``wc = sqrt(a2)``, ``zeta = a1 / (2 wc)``, ``K = b0 / a2``; standard deviations by
  the delta method from the SRIVC covariance.  With ``zeta`` fixed (the paper fixes
  ``zeta_M = 1``: ``a1^2 = 4 zeta^2 a2`` is a *nonlinear* constraint, outside the
  linear-constraint IV regression) the SRIVC estimate starts an output-error
  refinement: :func:`scipy.optimize.least_squares` over the exact discretized
  simulation in ``K``, ``wc`` and the output offsets, with analytic sensitivities;
  covariance ``sigma^2 (J^T J)^-1``.
- :func:`identify_flexure` -- passive side ``(c s + k) / (m s^2 + c s + k + k_env)``,
  normalised ``(c/m s + k/m) / (s^2 + c/m s + (k + k_env)/m)``: SRIVC (n = 2, m = 1)
  with the linear constraint ``a1 = b0`` (the shared ``c/m``).  With ``k_env > 0``
  given, ``m = k_env / (a2 - b1)``, ``c = a1 m``, ``k = b1 m``.  In free air
  (``k_env = 0``) only ``c/m`` and ``k/m`` are identifiable (``a2 = b1`` is then imposed
  too) and the mass must be given.
- :func:`identify_stiffness` -- environment stiffness by regression ``F = k_env x + F0``
  on the contact part of a probing record, with an errors-in-variables check.

Units off by 1000 (a time column in ms, velocities in mm/s, positions in mm, k_env in N/mm)
are caught by plausibility rules that add a warning to ``IdentResult.warnings`` (printed by
the CLI, collected per dataset by the manifest) and never change the estimate:
sample period > :data:`PLAUSIBLE_DT_MAX` (lowpass2, flexure), lowpass2 velocities above
:data:`PLAUSIBLE_VELOCITY_MAX`, a flexure mass outside :data:`PLAUSIBLE_MASS`, a stiffness
record whose contact position spans more than :data:`PLAUSIBLE_CONTACT_SPAN_MAX`.  Samples
beyond :data:`MAX_ABS_SAMPLE` (no unit makes them a measurement) raise :class:`DataError`.

Every estimator checks that the input excites the model (:func:`check_excitation`)
and returns a frozen :class:`IdentResult` whose :meth:`~IdentResult.to_dict` gives
the JSON of the interface contract (DESIGN.md section 6).  Metrics are simulation
(zero initial state) metrics, see :mod:`mmtool.sysid.metrics`.  Inputs are never
modified.

References
----------
P. C. Young, A. J. Jakeman, "Refined instrumental variable methods of recursive
time-series analysis, Part III: extensions", Int. J. Control 31 (1980) 741-764.
H. Garnier, M. Gilson, P. C. Young, E. Huselstein, "An optimal IV technique for
identifying continuous-time transfer function model of multiple input systems",
Control Eng. Practice 15 (2007) 471-486.
W. A. Fuller, "Measurement Error Models", Wiley, 1987 (attenuation, Deming regression).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ConvergenceError, DataError, OptionError
from ..models import Environment, Flexure, LowPass2
from ..progress import Progress, report
from .metrics import FitMetrics, combine, fit_metrics
from .simulate import lsim_ct
from .constraint import LinearConstraint
from .experiment import Experiment
from .srivc import srivc

__all__ = [
    "Parameter",
    "IdentResult",
    "ExcitationInfo",
    "check_excitation",
    "identify_lowpass2",
    "identify_flexure",
    "identify_stiffness",
    "INTERSAMPLE",
    "OFFSET",
]

INTERSAMPLE = ("zoh", "foh")
OFFSET = ("estimate", "estimate+drift", "remove", "none")
_INF = float("inf")
_TWO_PI = 2.0 * math.pi

#: Largest ``|sample|`` the estimators accept (:class:`DataError` beyond): the regressions
#: form sums of squares, which must stay finite (``1e100**2`` times 1e9 samples is ~1e209).
#: Larger values are a corrupted column or a unit error, never a measurement.
MAX_ABS_SAMPLE = 1e100

# Plausibility rules for units off by 1000 (a time column in ms, velocities in mm/s,
# positions in mm).  They only add a warning to the result (``IdentResult.warnings``,
# printed by the CLI, collected by the manifest): the estimate is never repaired, and an
# unusual but genuine recording still fits.
#: Longest plausible sample period [s] of a macro-micro recording (< 20 Hz sampling cannot
#: resolve velocity loops of a few Hz; a time column in ms reads as dt = 1 "s" at 1 kHz).
PLAUSIBLE_DT_MAX = 0.05
#: Largest plausible velocity [m/s] of the lowpass2 input/output: a lab's macro and micro
#: velocities stay below ~2 m/s; 100 mm/s read as m/s is 100.
PLAUSIBLE_VELOCITY_MAX = 10.0
#: Plausible moving mass [kg] of an end-effector identified in contact (``m = k_env / D``): a
#: k_env given in N/mm instead of N/m makes it 1000 x too small.
PLAUSIBLE_MASS = (1e-2, 1e2)
#: Largest plausible position span [m] in contact of a stiffness record (the micro's range of
#: motion is a few mm; a deflection of 5 mm read as m is 5).
PLAUSIBLE_CONTACT_SPAN_MAX = 0.05


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class Parameter:
    """An estimated physical parameter (lmfit-like).

    Attributes
    ----------
    name : str
        Parameter name (``"K"``, ``"fc_hz"``, ``"m"``...).
    value : float
        Estimate [``unit``].
    std : float
        Standard deviation [``unit``] (0 for a fixed parameter; NaN if unavailable).
    unit : str
        SI unit (``"kg"``, ``"N/m"``, ``"rad/s"``, ``"Hz"``, ``""`` for dimensionless).
    fixed : bool
        True if the value was imposed, not estimated.
    bounds : (float, float)
        Admissible interval (physical range or optimizer bounds).
    """

    name: str
    value: float
    std: float
    unit: str = ""
    fixed: bool = False
    bounds: tuple[float, float] = (-_INF, _INF)

    @property
    def at_bound(self) -> bool:
        """True if a free parameter ended on (or outside) one of its bounds."""
        if self.fixed:
            return False
        lo, hi = self.bounds
        tol = 1e-9 * max(1.0, abs(self.value))
        return bool(self.value <= lo + tol or self.value >= hi - tol)

    @property
    def rel_std(self) -> float:
        """``std / |value|`` (NaN for a zero value)."""
        return self.std / abs(self.value) if self.value != 0 else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "value": self.value, "std": self.std, "unit": self.unit,
                "fixed": self.fixed, "bounds": list(self.bounds), "at_bound": self.at_bound}


@dataclass(frozen=True)
class IdentResult:
    """Result of one identification (one model, one or several experiments fitted jointly).

    Attributes
    ----------
    model : str
        ``"lowpass2"``, ``"flexure"`` or ``"stiffness"``.
    params : mapping str -> Parameter
        lowpass2: ``K``, ``zeta``, ``wc`` [rad/s], ``fc_hz`` [Hz]; flexure: ``m`` [kg],
        ``c`` [N s/m], ``k`` [N/m]; stiffness: ``k_env`` [N/m], ``F0`` [N].
    metrics : FitMetrics
        Simulation metrics (zero initial state) pooled over all experiments.
    per_experiment : tuple of FitMetrics
        One per experiment, in the order given.
    iterations : int
        Iterations of the estimator (SRIVC iterations + output-error iterations).
    converged : bool
        Whether the final estimator met its tolerance.
    message : str
        Human-readable summary of how the estimate was obtained.
    intersample : str
        ``"zoh"`` / ``"foh"`` (``"none"`` for the static stiffness regression).
    offset : str
        How output offsets were treated: ``"estimate"``, ``"estimate+drift"``, ``"remove"``
        or ``"none"``.
    warnings : tuple of str
        Things the user should know (extrapolated band, non-physical values,
        errors-in-variables bias, mass check...).
    offsets : tuple of float
        Output offset per experiment [output unit] (estimated, removed, or 0).
    k_env : float
        flexure: the environment stiffness the model was identified with [N/m].
    method : str
        ``"srivc"``, ``"srivc+oe"`` or ``"ols"``.
    info : mapping
        Further JSON-ready details (SRIVC theta, identifiable ratios, contact threshold...).
    """

    model: str
    params: Mapping[str, Parameter]
    metrics: FitMetrics
    per_experiment: tuple[FitMetrics, ...]
    iterations: int
    converged: bool
    message: str
    intersample: str
    offset: str
    warnings: tuple[str, ...] = ()
    offsets: tuple[float, ...] = ()
    k_env: float = 0.0
    method: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)

    def value(self, name: str) -> float:
        """Value of parameter ``name``."""
        return self._param(name).value

    def std(self, name: str) -> float:
        """Standard deviation of parameter ``name``."""
        return self._param(name).std

    def _param(self, name: str) -> Parameter:
        try:
            return self.params[name]
        except KeyError:
            raise KeyError(f"{self.model} result has no parameter {name!r} "
                           f"(have: {', '.join(self.params)})") from None

    @property
    def n_samples(self) -> int:
        return self.metrics.n_samples

    def to_model(self) -> LowPass2 | Flexure | Environment:
        """The identified model as :class:`~mmtool.models.LowPass2`, ``Flexure`` or ``Environment``.

        Raises :class:`~mmtool.errors.PlantError` if the estimate is not physical
        (e.g. a negative damping).
        """
        v = {k: p.value for k, p in self.params.items()}
        if self.model == "lowpass2":
            return LowPass2(K=v["K"], zeta=v["zeta"], wc=v["wc"])
        if self.model == "flexure":
            return Flexure(m=v["m"], c=v["c"], k=v["k"])
        if self.model == "stiffness":
            return Environment(k_env=v["k_env"])
        raise ValueError(f"unknown model {self.model!r}")  # pragma: no cover

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Identified transfer function (lowpass2 / flexure with its ``k_env``), descending powers of s."""
        v = {k: p.value for k, p in self.params.items()}
        if self.model == "lowpass2":
            w = v["wc"]
            return np.array([v["K"] * w * w]), np.array([1.0, 2.0 * v["zeta"] * w, w * w])
        if self.model == "flexure":
            return np.array([v["c"], v["k"]]), np.array([v["m"], v["c"], v["k"] + self.k_env])
        raise ValueError(f"a {self.model} model has no transfer function")

    def tf(self):
        """The identified transfer function as a :class:`control.TransferFunction`."""
        import control

        return control.tf(*self.num_den())

    def simulate(self, exp: Experiment, *, offset: float | None = None) -> np.ndarray:
        """Simulated output of the identified model for (new) data ``exp``, zero initial state.

        Parameters
        ----------
        exp : Experiment
            Input ``u`` and sample period; ``y`` is used only to place the offset.
        offset : float, optional
            Output offset to add [output unit].  Default, following the fit's ``offset``
            mode: ``"none"`` adds 0; ``"remove"`` simulates the mean-free input and adds the
            mean of ``exp.y``; ``"estimate"`` (``"estimate+drift"``) adds the constant (and
            drift) that fits ``exp.y`` best given the model (least squares) - the documented
            choice for validation data, whose offset the fit cannot know.
        """
        if self.model == "stiffness":
            raise ValueError("a stiffness result has no dynamics to simulate; use k_env * x + F0")
        if not isinstance(exp, Experiment):
            raise OptionError(f"simulate: expected an Experiment, got {type(exp).__name__}")
        num, den = self.num_den()
        u = exp.u - exp.u.mean() if (self.offset == "remove" and offset is None) else exp.u
        x = lsim_ct(num, den, u, exp.dt, intersample=self.intersample)
        if offset is not None:
            return x + float(offset)
        if self.offset == "none":
            return x
        if self.offset == "remove":
            return x + exp.y.mean()
        t = np.arange(exp.n_samples) * exp.dt
        X = np.stack([np.ones_like(t)] + ([t] if self.offset == "estimate+drift" else []), axis=1)
        coef, *_ = np.linalg.lstsq(X, exp.y - x, rcond=None)
        return x + X @ coef

    def validate(self, data: Experiment | Sequence[Experiment], *, offset: float | None = None) -> FitMetrics:
        """Simulation metrics of the identified model on (validation) data, pooled over experiments.

        Offsets as in :meth:`simulate`.
        """
        exps = _experiments(data, self.model)
        return combine(fit_metrics(e.y, self.simulate(e, offset=offset)) for e in exps)

    def to_dict(self) -> dict[str, Any]:
        """JSON of the contract: ``model, params{...}, std{...}, fit_percent, mse, n_samples, converged``
        plus ``r2, iterations, message, warnings, intersample, offset`` and details."""
        d: dict[str, Any] = {
            "model": self.model,
            "params": {k: p.value for k, p in self.params.items()},
            "std": {k: p.std for k, p in self.params.items()},
            "units": {k: p.unit for k, p in self.params.items()},
            "fixed": [k for k, p in self.params.items() if p.fixed],
            "at_bound": [k for k, p in self.params.items() if p.at_bound],
            "fit_percent": self.metrics.fit_percent,
            "mse": self.metrics.mse,
            "r2": self.metrics.r2,
            "n_samples": self.metrics.n_samples,
            "iterations": self.iterations,
            "converged": self.converged,
            "message": self.message,
            "warnings": list(self.warnings),
            "intersample": self.intersample,
            "offset": self.offset,
            "offsets": list(self.offsets),
            "method": self.method,
            "per_experiment": [m.to_dict() for m in self.per_experiment],
        }
        if self.model == "flexure":
            d["k_env"] = self.k_env
        if self.info:
            d["info"] = dict(self.info)
        return d


# --------------------------------------------------------------------------- validation

def _choice(value: str, allowed: Sequence[str], option: str) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise OptionError(f"{option}: unknown value {value!r}; use one of {', '.join(allowed)}")
    return value


def _experiments(data: Experiment | Sequence[Experiment], model: str) -> list[Experiment]:
    """One Experiment or a sequence of them as a list (Experiment validates its samples and
    holds read-only copies, so nothing here can modify the caller's arrays)."""
    exps = [data] if isinstance(data, Experiment) else list(data) if isinstance(data, (list, tuple)) else None
    if exps is None:
        raise OptionError(f"identify {model}: data must be an Experiment or a sequence of Experiments, "
                          f"got {type(data).__name__}")
    if not exps:
        raise DataError(f"identify {model}: no experiments given; pass at least one recording")
    for i, e in enumerate(exps):
        if not isinstance(e, Experiment):
            raise OptionError(f"identify {model}: item {i} is a {type(e).__name__}, not an Experiment")
    return exps


def _name(e: Experiment, i: int) -> str:
    return e.name or f"experiment {i + 1}"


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


def _check_magnitude(v: np.ndarray, what: str) -> None:
    """DataError if a sample exceeds :data:`MAX_ABS_SAMPLE` (``what`` starts the message)."""
    if v.size:
        i = int(np.argmax(np.abs(v)))
        if abs(float(v[i])) > MAX_ABS_SAMPLE:
            raise DataError(f"{what} has a value of {float(v[i]):.3g} at sample {i} (|value| must be <= "
                            f"{MAX_ABS_SAMPLE:g}); a corrupted column or a unit error: check the recording")


def _plausibility(exps: Sequence[Experiment], model: str) -> list[str]:
    """Warnings for recordings whose units look off by 1000 (rules: the ``PLAUSIBLE_*`` constants)."""
    out = []
    for i, e in enumerate(exps):
        name = _name(e, i)
        if e.dt > PLAUSIBLE_DT_MAX:
            out.append(f"{name}: sample period dt = {e.dt:.6g} s ({1.0 / e.dt:.4g} Hz) is implausibly long "
                       f"for a macro-micro recording (> {PLAUSIBLE_DT_MAX:g} s): if the time column is in ms "
                       f"(or --rate in kHz), convert it to s - the frequencies are then off by 1000")
        if model == "lowpass2":
            peak = max(float(np.max(np.abs(e.u))), float(np.max(np.abs(e.y))))
            if peak > PLAUSIBLE_VELOCITY_MAX:
                out.append(f"{name}: velocities up to {peak:.4g} m/s are implausible for a macro-micro "
                           f"manipulator (> {PLAUSIBLE_VELOCITY_MAX:g} m/s): if the columns are in mm/s, "
                           f"convert them to m/s (K, zeta, fc are unaffected, the plant's velocity limits are not)")
    return out


def _band_warning(freq_hz: float, what: str, infos: Sequence[ExcitationInfo]) -> tuple[str, ...]:
    lo = min(i.band_hz[0] for i in infos)
    hi = max(i.band_hz[1] for i in infos)
    if math.isfinite(freq_hz) and not (lo <= freq_hz <= hi):
        return (f"{what} = {freq_hz:.4g} Hz lies outside the excited band {lo:.4g}-{hi:.4g} Hz "
                f"(1-99 % quantiles of the input amplitude spectrum); the estimate extrapolates - excite around it",)
    return ()


def _finite_srivc(res, model: str, names: str) -> None:
    """ConvergenceError if SRIVC returned non-finite parameters or offsets (degenerate data)."""
    vals = np.concatenate([np.ravel(res.theta), np.ravel(np.asarray(res.offsets, dtype=float))])
    if not np.all(np.isfinite(vals)):
        raise ConvergenceError(
            f"identify {model} ({names}): SRIVC returned non-finite parameters or offsets "
            f"(theta {np.array2string(np.asarray(res.theta), precision=4)}; {res.message}); the data do not "
            f"determine the model - check the input/output columns and the sample rate")


def _delta(cov: np.ndarray, grads: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Delta method: ``std_i = sqrt(g_i^T cov g_i)``."""
    out = {}
    for k, g in grads.items():
        v = float(g @ cov @ g)
        out[k] = math.sqrt(v) if v >= 0 else float("nan")
    return out


def _srivc_cov(res, p: int) -> np.ndarray:
    cov = np.asarray(res.cov, dtype=float)
    return cov[:p, :p]


# --------------------------------------------------------------------------- lowpass2

def identify_lowpass2(data: Experiment | Sequence[Experiment], *, zeta: float | None = None,
                      intersample: str = "zoh", offset: str = "estimate",
                      max_iter: int = 50, progress: Progress | None = None) -> IdentResult:
    """Identify ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)`` from one or several experiments.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Commanded velocity ``u`` [m/s] and measured velocity ``y`` [m/s] (any
        consistent units: ``K`` is ``y/u``), sample period ``dt`` [s].  Several
        experiments (positions, repetitions) are fitted jointly with one offset each.
    zeta : float, optional
        Fix the damping ratio [-] (the paper uses 1 for the macro); default: estimate it.
    intersample : {"zoh", "foh"}
        Intersample behaviour of the input (zoh for a held command).
    offset : {"estimate", "estimate+drift", "remove", "none"}
        Output offsets per experiment: estimated jointly (plus a linear drift), sample means
        of ``u`` and ``y`` removed beforehand, or assumed 0 (see :mod:`mmtool.sysid.offsets`).
    max_iter : int
        Maximum SRIVC iterations.
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    IdentResult
        ``params``: ``K`` [-], ``zeta`` [-] (``fixed`` if given), ``wc`` [rad/s], ``fc_hz`` [Hz].
        With ``zeta`` free the standard deviations come from the SRIVC covariance by the
        delta method; with ``zeta`` fixed from the output-error Jacobian.  Both assume
        white output noise and are optimistic for coloured noise.

    Raises
    ------
    DataError
        An input does not excite the model (names the experiment), bad samples.
    OptionError
        Bad ``zeta``, ``intersample`` or ``offset``.
    ConvergenceError
        The SRIVC estimate is not a stable second-order low-pass (``a1, a2 <= 0``).
    """
    _choice(intersample, INTERSAMPLE, "intersample")
    _choice(offset, OFFSET, "offset")
    if zeta is not None and not (isinstance(zeta, (int, float)) and math.isfinite(zeta) and 0 < zeta <= 100):
        raise OptionError(f"--zeta: the damping ratio must be <= 100 (beyond, the poles are 4e4 apart: not a "
                          f"second-order loop) and a finite number > 0, got {zeta!r}; omit it to estimate zeta")
    exps = _experiments(data, "lowpass2")
    infos = [check_excitation(e, 3, model="lowpass2", index=i) for i, e in enumerate(exps)]
    res = srivc(exps, n=2, m=0, intersample=intersample, offset=offset, max_iter=max_iter,
                progress=progress)
    names = ", ".join(_name(e, i) for i, e in enumerate(exps))
    _finite_srivc(res, "lowpass2", names)
    a1, a2, b0 = (float(v) for v in res.theta[:3])
    if not (a2 > 0 and (a1 > 0 or zeta is not None)):
        raise ConvergenceError(
            f"identify lowpass2 ({names}): the SRIVC estimate s^2 + {a1:.4g} s + {a2:.4g} is not a stable "
            f"second-order low-pass ({res.message}); check the input/output columns, their sign and "
            f"the sample rate")
    warnings: list[str] = _plausibility(exps, "lowpass2")
    if not res.converged:
        warnings.append(f"SRIVC did not converge: {res.message}")
    wc0 = math.sqrt(a2)
    if zeta is None:
        cov = _srivc_cov(res, 3)
        zeta_hat = a1 / (2.0 * wc0)
        K = b0 / a2
        std = _delta(cov, {
            "K": np.array([0.0, -b0 / a2 ** 2, 1.0 / a2]),
            "zeta": np.array([1.0 / (2.0 * wc0), -a1 / (4.0 * a2 ** 1.5), 0.0]),
            "wc": np.array([0.0, 0.5 / wc0, 0.0]),
        })
        params = _lowpass2_params(K, zeta_hat, wc0, std, zeta_fixed=False)
        per = tuple(fit_metrics(e.y, res.simulate(e, index=i)) for i, e in enumerate(exps))
        offsets = tuple(float(o) for o in res.offsets)
        iterations, converged, method = res.iterations, bool(res.converged), "srivc"
        message = (f"SRIVC (n=2, m=0), {res.iterations} iterations: {res.message}")
        info: dict[str, Any] = {"theta": [a1, a2, b0], "srivc_iterations": res.iterations}
    else:
        report(progress, "output-error refinement", 0, None)
        oe = _oe_lowpass2(exps, float(zeta), K0=b0 / a2, wc0=wc0, res=res,
                          intersample=intersample, offset=offset)
        report(progress, "output-error refinement", 1, 1)
        params = _lowpass2_params(oe["K"], float(zeta), oe["wc"], oe["std"], zeta_fixed=True)
        per = oe["per"]
        offsets = oe["offsets"]
        iterations = res.iterations + oe["nfev"]
        converged, method = oe["success"], "srivc+oe"
        message = (f"SRIVC start ({res.iterations} iterations, zeta free = {a1 / (2 * wc0):.4g}), "
                   f"output-error refinement with zeta fixed at {zeta:g} ({oe['nfev']} evaluations): "
                   f"{oe['message']}")
        if params["wc"].at_bound:
            warnings.append("wc ended on its lower bound: the data do not determine the cut-off frequency")
        info = {"theta": [a1, a2, b0], "srivc_iterations": res.iterations, "oe_nfev": oe["nfev"],
                "zeta_free": a1 / (2.0 * wc0)}
    if params["K"].value < 0:
        warnings.append(f"K = {params['K'].value:.4g} is negative: the output moves against the input; "
                        f"check the sign convention and the input/output columns")
    warnings.extend(_band_warning(params["fc_hz"].value, "fc_hz", infos))
    info["band_hz"] = [min(i.band_hz[0] for i in infos), max(i.band_hz[1] for i in infos)]
    return IdentResult(model="lowpass2", params=params, metrics=combine(per), per_experiment=per,
                       iterations=int(iterations), converged=bool(converged), message=message,
                       intersample=intersample, offset=offset, warnings=tuple(warnings),
                       offsets=offsets, method=method, info=info)


def _lowpass2_params(K: float, zeta: float, wc: float, std: Mapping[str, float], *,
                     zeta_fixed: bool) -> dict[str, Parameter]:
    return {
        "K": Parameter("K", K, std["K"], ""),
        "zeta": Parameter("zeta", zeta, 0.0 if zeta_fixed else std["zeta"], "", fixed=zeta_fixed,
                          bounds=(0.0, _INF)),
        "wc": Parameter("wc", wc, std["wc"], "rad/s", bounds=(0.0, _INF)),
        "fc_hz": Parameter("fc_hz", wc / _TWO_PI, std["wc"] / _TWO_PI, "Hz", bounds=(0.0, _INF)),
    }


def _prepared(e: Experiment, offset: str) -> tuple[np.ndarray, np.ndarray]:
    """``(u, y)`` as the fit sees them: sample means removed for ``offset="remove"`` (as SRIVC does)."""
    if offset == "remove":
        return e.u - e.u.mean(), e.y - e.y.mean()
    return e.u, e.y


def _oe_lowpass2(exps: Sequence[Experiment], zeta: float, *, K0: float, wc0: float, res,
                 intersample: str, offset: str) -> dict[str, Any]:
    """Output-error fit of ``K wc^2/(s^2 + 2 zeta wc s + wc^2)`` (+ offsets, drifts) with ``zeta`` fixed.

    Residuals ``y_i - K g_i(wc) - o_i (- d_i t)`` of every experiment, each simulated from a
    zero initial state and stacked (never concatenated before simulation).  The Jacobian
    uses the exact sensitivity ``d/dwc [wc^2 / D] = (2 wc s^2 + 2 zeta wc^2 s) / D^2``
    simulated under the same intersample rule, i.e. the derivative of the discretized
    simulation itself.  Started from the SRIVC estimate (``res``).
    """
    from scipy.optimize import least_squares

    prep = [_prepared(e, offset) for e in exps]
    us = [p[0] for p in prep]
    ys = [p[1] for p in prep]
    ts = [np.arange(e.n_samples) * e.dt for e in exps]
    idx = np.cumsum([0] + [y.size for y in ys])
    n_exp = len(exps)
    k_nu = {"estimate": 1, "estimate+drift": 2}.get(offset, 0)
    n_p = 2 + k_nu * n_exp
    cache: dict[str, Any] = {}

    def unit_response(x: np.ndarray) -> list[np.ndarray]:
        key = x[:2].tobytes()
        if cache.get("key") != key:
            w = float(x[1])
            den = np.array([1.0, 2.0 * zeta * w, w * w])
            cache["g"] = [lsim_ct(np.array([w * w]), den, u, e.dt, intersample=intersample)
                          for u, e in zip(us, exps)]
            cache["key"] = key
        return cache["g"]

    def model(x: np.ndarray, i: int, g: list[np.ndarray]) -> np.ndarray:
        out = x[0] * g[i]
        if k_nu:
            out = out + x[2 + k_nu * i]
        if k_nu == 2:
            out = out + x[3 + k_nu * i] * ts[i]
        return out

    def fun(x: np.ndarray) -> np.ndarray:
        g = unit_response(x)
        r = np.empty(idx[-1])
        for i in range(n_exp):
            r[idx[i]:idx[i + 1]] = ys[i] - model(x, i, g)
        return r

    def jac(x: np.ndarray) -> np.ndarray:
        g = unit_response(x)
        w = float(x[1])
        den = np.array([1.0, 2.0 * zeta * w, w * w])
        num_s = np.array([2.0 * w, 2.0 * zeta * w * w, 0.0])
        den2 = np.convolve(den, den)
        J = np.zeros((idx[-1], n_p))
        for i in range(n_exp):
            sl = slice(idx[i], idx[i + 1])
            J[sl, 0] = -g[i]
            J[sl, 1] = -x[0] * lsim_ct(num_s, den2, us[i], exps[i].dt, intersample=intersample)
            if k_nu:
                J[sl, 2 + k_nu * i] = -1.0
            if k_nu == 2:
                J[sl, 3 + k_nu * i] = -ts[i]
        return J

    nu0 = []
    for i in range(n_exp):
        if k_nu:
            nu0.append(float(res.offsets[i]))
        if k_nu == 2:
            nu0.append(float(res.drifts[i]) if res.drifts else 0.0)
    x0 = np.concatenate(([K0, wc0], nu0))
    lb = np.full(n_p, -np.inf)
    lb[1] = 1e-9 * wc0
    # typical magnitudes as the variable scale (x_scale="jac" would recompute column norms of
    # the N x p Jacobian at every iteration)
    y_scale = max(float(np.mean([np.std(y) for y in ys])), 1e-300)
    x_scale = np.full(n_p, y_scale)
    x_scale[0] = max(abs(K0), 1e-12)
    x_scale[1] = wc0
    if k_nu == 2:
        x_scale[3::2] = y_scale / max(e.n_samples * e.dt for e in exps)
    sol = least_squares(fun, x0, jac=jac, bounds=(lb, np.full(n_p, np.inf)), method="trf",
                        x_scale=x_scale, ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=100)
    x = sol.x
    r = sol.fun
    sigma2 = float(r @ r) / max(r.size - n_p, 1)
    J = jac(x)
    # covariance sigma^2 (J^T J)^-1, column-scaled for conditioning
    sc = np.sqrt(np.einsum("ij,ij->j", J, J))
    sc[sc == 0] = 1.0
    Js = J / sc
    cov = sigma2 * np.linalg.pinv(Js.T @ Js) / np.outer(sc, sc)
    std = {"K": math.sqrt(max(cov[0, 0], 0.0)), "wc": math.sqrt(max(cov[1, 1], 0.0))}
    g = unit_response(x)
    if k_nu:
        offs = tuple(float(x[2 + k_nu * i]) for i in range(n_exp))
    elif offset == "remove":
        offs = tuple(float(e.y.mean()) for e in exps)
    else:
        offs = (0.0,) * n_exp
    per = tuple(fit_metrics(ys[i], model(x, i, g)) for i in range(n_exp))
    return {"K": float(x[0]), "wc": float(x[1]), "std": std, "offsets": offs, "per": per,
            "nfev": int(sol.nfev), "success": bool(sol.success), "message": str(sol.message),
            "cov": cov}


# --------------------------------------------------------------------------- flexure

def identify_flexure(data: Experiment | Sequence[Experiment], *, k_env: float, mass: float | None = None,
                     k_env_std: float = 0.0, intersample: str = "zoh", offset: str = "estimate",
                     max_iter: int = 50, progress: Progress | None = None) -> IdentResult:
    """Identify the passive side ``(c s + k) / (m s^2 + c s + k + k_env)``.

    The normalised model ``(c/m s + k/m) / (s^2 + c/m s + (k + k_env)/m)`` is fitted by
    SRIVC (n = 2, m = 1) with the linear constraint ``a1 = b0`` (``c/m`` appears in both);
    in free air also ``a2 = b1``.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Active-side position ``u`` [m] -> passive-side position ``y`` [m] (both relative to
        the flange), sample period ``dt`` [s].
    k_env : float
        Environment stiffness during the experiment [N/m], >= 0 (from :func:`identify_stiffness`).
        ``0`` means free air.
    mass : float, optional
        Known moving mass of the passive side incl. payload [kg].  Required in free air.
        With ``k_env > 0`` the mass is *identified* from ``k_env`` (``m = k_env / (a2 - b1)``)
        and a given ``mass`` is only a check: a warning is issued when the two differ by more
        than ``3 std(m) + 5 %`` of ``mass``.
    k_env_std : float
        Standard deviation of ``k_env`` [N/m], propagated into ``m, c, k`` (independent of the fit).
    intersample, offset, max_iter, progress
        As in :func:`identify_lowpass2`.

    Returns
    -------
    IdentResult
        ``params``: ``m`` [kg], ``c`` [N s/m], ``k`` [N/m] (``m`` fixed in free air);
        ``info`` holds the identifiable ratios ``c_over_m`` [1/s] and ``k_over_m`` [1/s^2].

    Raises
    ------
    DataError
        Free air without ``mass``; data not showing ``k_env``; non-exciting input.
    OptionError
        ``k_env < 0``, ``mass <= 0`` or bad option strings.
    """
    _choice(intersample, INTERSAMPLE, "intersample")
    _choice(offset, OFFSET, "offset")
    if not (isinstance(k_env, (int, float)) and math.isfinite(k_env) and k_env >= 0):
        raise OptionError(f"--k-env: the environment stiffness must be a finite number >= 0 N/m, got {k_env!r}; "
                          f"use 0 for free air or the value from 'mmtool identify stiffness'")
    if mass is not None and not (isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0):
        raise OptionError(f"--mass: the moving mass must be a finite number > 0 kg, got {mass!r}; "
                          f"give payload + passive side, e.g. --mass 1.8")
    if not (math.isfinite(k_env_std) and k_env_std >= 0):
        raise OptionError(f"k_env_std: must be a finite number >= 0 N/m, got {k_env_std!r}")
    exps = _experiments(data, "flexure")
    names = ", ".join(_name(e, i) for i, e in enumerate(exps))
    free_air = k_env == 0
    if free_air and mass is None:
        raise DataError(
            f"identify flexure ({names}): in free air (k_env = 0) only c/m and k/m are identifiable, "
            f"the mass is needed to get m, c, k; give the moving mass with --mass KG (payload + passive side, "
            f"e.g. --mass 1.8) or identify in contact with --k-env N_PER_M")
    n_coef = 2 if free_air else 3
    infos = [check_excitation(e, n_coef, model="flexure", index=i) for i, e in enumerate(exps)]
    if free_air:
        con = LinearConstraint(A=np.array([[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0]]), b=np.zeros(2))
    else:
        con = LinearConstraint(A=np.array([[1.0, 0.0, -1.0, 0.0]]), b=np.zeros(1))
    res = srivc(exps, n=2, m=1, intersample=intersample, offset=offset, constraint=con,
                max_iter=max_iter, progress=progress)
    _finite_srivc(res, "flexure", names)
    a1, a2, b0, b1 = (float(v) for v in res.theta[:4])
    cov = _srivc_cov(res, 4)
    warnings: list[str] = _plausibility(exps, "flexure")
    if not res.converged:
        warnings.append(f"SRIVC did not converge: {res.message}")
    if not (a2 > 0 and b1 > 0):
        raise ConvergenceError(
            f"identify flexure ({names}): the SRIVC estimate ({a1:.4g} s + {b1:.4g}) / (s^2 + {a1:.4g} s + "
            f"{a2:.4g}) is not a stable spring-mass system ({res.message}); check the input/output "
            f"columns, their sign and the sample rate")
    info: dict[str, Any] = {"theta": [a1, a2, b0, b1], "c_over_m": a1, "k_over_m": b1,
                            "srivc_iterations": res.iterations}
    if free_air:
        m = float(mass)
        grads = {"c": np.array([m, 0, 0, 0]), "k": np.array([0, 0, 0, m])}
        std = _delta(cov, grads)
        params = {
            "m": Parameter("m", m, 0.0, "kg", fixed=True, bounds=(0.0, _INF)),
            "c": Parameter("c", a1 * m, std["c"], "N s/m", bounds=(0.0, _INF)),
            "k": Parameter("k", b1 * m, std["k"], "N/m", bounds=(0.0, _INF)),
        }
        how = f"free air: m = {m:g} kg given, c = (c/m) m, k = (k/m) m"
    else:
        D = a2 - b1
        gD = np.array([0.0, 1.0, 0.0, -1.0])
        std_D = math.sqrt(max(float(gD @ cov @ gD), 0.0))
        if not D > max(3.0 * std_D, 1e-6 * a2):
            raise DataError(
                f"identify flexure ({names}): the identified (k + k_env)/m - k/m = {D:.4g} +- {std_D:.2g} 1/s^2 "
                f"is not significantly > 0: "
                f"the data do not show an environment stiffness of {k_env:g} N/m; was the end-effector in "
                f"contact? For a free-air record use --k-env 0 with --mass KG")
        m = k_env / D
        dm = np.array([0.0, -k_env / D ** 2, 0.0, k_env / D ** 2])
        grads = {"m": dm, "c": np.array([m, 0, 0, 0]) + a1 * dm, "k": np.array([0, 0, 0, m]) + b1 * dm}
        std = _delta(cov, grads)
        if k_env_std > 0:  # m, c, k are all proportional to k_env
            for name_, val in (("m", m), ("c", a1 * m), ("k", b1 * m)):
                std[name_] = math.hypot(std[name_], val * k_env_std / k_env)
        params = {
            "m": Parameter("m", m, std["m"], "kg", bounds=(0.0, _INF)),
            "c": Parameter("c", a1 * m, std["c"], "N s/m", bounds=(0.0, _INF)),
            "k": Parameter("k", b1 * m, std["k"], "N/m", bounds=(0.0, _INF)),
        }
        how = f"in contact: m = k_env / (a2 - b1) with k_env = {k_env:g} N/m"
        if not PLAUSIBLE_MASS[0] <= m <= PLAUSIBLE_MASS[1]:
            warnings.append(f"identified moving mass m = {m:.4g} kg is implausible for an end-effector "
                            f"(outside {PLAUSIBLE_MASS[0]:g}-{PLAUSIBLE_MASS[1]:g} kg): m, c, k scale with the "
                            f"given k_env = {k_env:g} N/m - is it in N/m (not N/mm)?")
        if mass is not None:
            tol = 3.0 * std["m"] + 0.05 * mass
            info["mass_given"] = float(mass)
            info["mass_check"] = "ok" if abs(m - mass) <= tol else "mismatch"
            how += f"; the given mass {mass:g} kg is used as a check only"
            if abs(m - mass) > tol:
                warnings.append(
                    f"identified mass {m:.4g} +- {std['m']:.2g} kg differs from the given --mass {mass:g} kg by "
                    f"more than 3 std + 5 %: check k_env (used: {k_env:g} N/m) or the mass")
    for p in params.values():
        if not p.fixed and p.value < 0:
            warnings.append(f"{p.name} = {p.value:.4g} {p.unit} is negative (non-physical); "
                            f"the data do not support the flexure model - check the recording")
    fn_hz = math.sqrt(a2) / _TWO_PI
    warnings.extend(_band_warning(fn_hz, "natural frequency sqrt((k + k_env)/m)", infos))
    info["fn_hz"] = fn_hz
    info["band_hz"] = [min(i.band_hz[0] for i in infos), max(i.band_hz[1] for i in infos)]
    per = tuple(fit_metrics(e.y, res.simulate(e, index=i)) for i, e in enumerate(exps))
    return IdentResult(model="flexure", params=params, metrics=combine(per), per_experiment=per,
                       iterations=int(res.iterations), converged=bool(res.converged),
                       message=f"SRIVC (n=2, m=1, a1 = b0{', a2 = b1' if free_air else ''}), "
                               f"{res.iterations} iterations: {res.message}; {how}",
                       intersample=intersample, offset=offset, warnings=tuple(warnings),
                       offsets=tuple(float(o) for o in res.offsets), k_env=float(k_env), method="srivc",
                       info=info)


# --------------------------------------------------------------------------- stiffness

def _hf_noise_std(v: np.ndarray) -> float:
    """Noise level from the high-frequency residual: ``rms(second difference) / sqrt(6)``.

    For white noise of variance ``s^2`` the second difference has variance ``6 s^2``; the
    smooth part of a slow probing motion contributes little, so this is an upper estimate.
    """
    if v.size < 3:
        return float("nan")
    d2 = v[2:] - 2.0 * v[1:-1] + v[:-2]
    return float(np.sqrt(np.mean(d2 * d2) / 6.0))


def identify_stiffness(force: np.ndarray, position: np.ndarray, *, name: str = "",
                       threshold: float | None = None, min_samples: int = 10) -> IdentResult:
    """Environment stiffness by least squares ``F = k_env x + F0`` on the contact part.

    Parameters
    ----------
    force : array_like, shape (N,)
        Measured contact force [N], >= 0 pushing (+x toward the environment).
    position : array_like, shape (N,)
        End-effector position along the axis [m].
    name : str
        Name of the record for messages (e.g. ``"probe_p01.csv (force 'F', position 'x')"``).
    threshold : float, optional
        Contact threshold [N]: samples with ``F > threshold`` are used.  Default:
        ``F_free + max(5 sigma_F, 0.05 (F_max - F_free))`` with ``F_free`` the 5th percentile
        of ``F`` (the free-air level), ``F_max`` the 99.5th percentile and ``sigma_F`` the
        force noise from its high-frequency residual.  The value used is in ``info``.
    min_samples : int
        Minimum number of contact samples.

    Returns
    -------
    IdentResult
        ``params``: ``k_env`` [N/m], ``F0`` [N] with OLS standard errors (they assume white,
        independent force noise; a low-pass filtered force sensor makes them optimistic).
        ``metrics``: fit of ``F`` over the contact samples.  ``info``: threshold, contact
        samples, noise estimates, attenuation ``sigma_x^2 / var(x)``, and the Deming
        (errors-in-variables) slope.  A warning is issued when the position noise would
        bias the OLS slope by more than 1 % (attenuation: ``E[k_OLS] ~ k (1 - sigma_x^2 / var(x))``).

    Raises
    ------
    DataError
        Unequal lengths, non-finite samples, too few contact samples, no position spread,
        or a non-positive slope (sign convention).
    """
    where = name or "stiffness record"
    F = _samples(force, "force", where)
    x = _samples(position, "position", where)
    if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) or min_samples < 3:
        raise OptionError(f"min_samples: must be an integer >= 3 (a line through noisy points), got {min_samples!r}")
    if F.size != x.size:
        raise DataError(f"{where}: force has {F.size} samples but position has {x.size}; give columns "
                        f"of one recording")
    for what, v in (("force", F), ("position", x)):
        bad = ~np.isfinite(v)
        if bad.any():
            raise DataError(f"{where}: {what} has {int(bad.sum())} non-finite value(s) (first at sample "
                            f"{int(np.argmax(bad))}); remove or interpolate them")
        _check_magnitude(v, f"{where}: the {what}")
    if F.size < min_samples:
        raise DataError(f"{where}: only {F.size} samples, need at least {min_samples}; record longer")
    sigma_F_all = _hf_noise_std(F)
    if threshold is None:
        f_free, f_max = np.percentile(F, [5.0, 99.5])
        threshold = float(f_free + max(5.0 * sigma_F_all, 0.05 * (f_max - f_free)))
        how = (f"F > {threshold:.4g} N (5th percentile {f_free:.4g} N + max(5 sigma_F, 5 % of the range "
               f"to {f_max:.4g} N))")
    else:
        if not math.isfinite(threshold):
            raise OptionError(f"threshold: must be a finite force in N, got {threshold!r}")
        threshold = float(threshold)
        how = f"F > {threshold:.4g} N (given)"
    mask = F > threshold
    n = int(mask.sum())
    if n < min_samples:
        raise DataError(f"{where}: only {n} samples with {how.split(' (')[0]}, need at least {min_samples}; "
                        f"push further into contact or lower the threshold")
    Fc, xc = F[mask], x[mask]
    xm, Fm = float(xc.mean()), float(Fc.mean())
    dx, dF = xc - xm, Fc - Fm
    Sxx, Sxy, Syy = float(dx @ dx), float(dx @ dF), float(dF @ dF)
    if Sxx <= (1e-12 * max(1.0, abs(xm))) ** 2 * n:
        raise DataError(f"{where}: the position does not vary in contact (spread {math.sqrt(Sxx / n):.3g} m); "
                        f"move the probe into the surface while recording")
    k = Sxy / Sxx
    F0 = Fm - k * xm
    r = dF - k * dx
    sigma2 = float(r @ r) / max(n - 2, 1)
    std_k = math.sqrt(sigma2 / Sxx)
    std_F0 = math.sqrt(sigma2 * (1.0 / n + xm * xm / Sxx))
    if not k > 0:
        raise DataError(f"{where}: the force does not increase with the position in contact "
                        f"(slope {k:.4g} N/m); check the sign convention (+x toward the environment, "
                        f"F >= 0 pushing) and the force/position columns")
    # errors in variables: noise levels from the high-frequency residual of the contact part
    runs = _runs(mask)
    sx = _pooled_hf(x, runs)
    sF = _pooled_hf(F, runs)
    var_x = Sxx / n
    att = sx * sx / var_x if var_x > 0 else float("nan")
    k_deming = _deming(Sxx, Sxy, Syy, sF, sx)
    warnings: list[str] = []
    span = float(np.ptp(xc))
    if span > PLAUSIBLE_CONTACT_SPAN_MAX:
        warnings.append(f"{where}: the position spans {span:.4g} m in contact, implausible for a probe "
                        f"(> {PLAUSIBLE_CONTACT_SPAN_MAX:g} m): if the position is in mm, convert it to m - "
                        f"k_env is then off by 1000")
    if att > 0.01:
        warnings.append(
            f"position noise (sigma_x ~ {sx:.3g} m from its high-frequency residual) is {100 * att:.2g} % of "
            f"the position variance in contact: least squares underestimates k_env by about {100 * att:.2g} % "
            f"(errors in variables); Deming regression gives k_env ~ {k_deming:.6g} N/m - probe over a "
            f"larger range or filter the position")
    per = (fit_metrics(Fc, k * xc + F0),)
    params = {"k_env": Parameter("k_env", k, std_k, "N/m", bounds=(0.0, _INF)),
              "F0": Parameter("F0", F0, std_F0, "N")}
    info = {"threshold": threshold, "contact_rule": how, "n_contact": n, "n_total": int(F.size),
            "sigma_x": sx, "sigma_F": sF, "attenuation": att, "k_env_deming": k_deming}
    return IdentResult(model="stiffness", params=params, metrics=per[0], per_experiment=per,
                       iterations=1, converged=True,
                       message=f"least squares F = k_env x + F0 on {n} of {F.size} samples with {how}",
                       intersample="none", offset="estimate", warnings=tuple(warnings),
                       offsets=(F0,), method="ols", info=info)


def _samples(v: Any, what: str, where: str) -> np.ndarray:
    """``v`` as a 1-D float64 array (a column or row vector is one signal); DataError otherwise."""
    a = np.asarray(v)
    if a.dtype.kind == "c":
        raise DataError(f"{where}: {what} is complex; give the real measured signal")
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as e:
        raise DataError(f"{where}: {what} must be numeric samples, got {type(v).__name__} ({e}); "
                        f"pass a 1-D array of floats") from None
    if a.ndim != 1 and not (a.ndim == 2 and 1 in a.shape):
        raise DataError(f"{where}: {what} must be one signal (1-D), got shape {a.shape}; pass one column")
    return a.ravel()


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _pooled_hf(v: np.ndarray, runs: Sequence[tuple[int, int]]) -> float:
    """High-frequency noise std pooled over the contiguous contact runs."""
    ss, cnt = 0.0, 0
    for a, b in runs:
        if b - a >= 3:
            seg = v[a:b]
            d2 = seg[2:] - 2.0 * seg[1:-1] + seg[:-2]
            ss += float(d2 @ d2)
            cnt += d2.size
    return math.sqrt(ss / (6.0 * cnt)) if cnt else float("nan")


def _deming(Sxx: float, Sxy: float, Syy: float, sF: float, sx: float) -> float:
    """Deming slope with error-variance ratio ``delta = sF^2 / sx^2`` (Fuller 1987, sec. 1.3)."""
    if not (math.isfinite(sF) and math.isfinite(sx)) or sx <= 0 or Sxy == 0:
        return Sxy / Sxx
    delta = (sF / sx) ** 2
    a = Syy - delta * Sxx
    return (a + math.sqrt(a * a + 4.0 * delta * Sxy * Sxy)) / (2.0 * Sxy)
