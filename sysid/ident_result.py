"""Result of the physical-parameter estimators: :class:`IdentResult` and its :class:`Parameter` s.

:func:`~mmtool.sysid.lowpass2.identify_lowpass2`, :func:`~mmtool.sysid.flexure.identify_flexure`
and :func:`~mmtool.sysid.stiffness.identify_stiffness` return a frozen :class:`IdentResult`
whose :meth:`~IdentResult.to_dict` gives the JSON of the interface contract (``docs/contract.md``
section 4.2).  Metrics are simulation (zero initial state) metrics, see
:mod:`mmtool.sysid.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import OptionError
from ..models import Environment, Flexure, LowPass2
from .arguments import _experiments
from .experiment import Experiment
from .metrics import FitMetrics, combine, fit_metrics
from .fractional_delay import lsim_delayed

__all__ = ["Parameter", "IdentResult"]

_INF = float("inf")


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
        lowpass2: ``K``, ``zeta``, ``wc`` [rad/s], ``fc_hz`` [Hz] (and ``delay_s`` [s] when fitted
        with an input delay); flexure: ``m`` [kg],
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
    covariance : str
        How ``std`` was computed: ``"ar-sandwich"`` (sandwich with an autoregressive noise
        model, :mod:`mmtool.sysid.covariance`), ``"white"`` or ``"ols"`` (stiffness).
    noise_model : NoiseModel or None
        The residuals' AR model per experiment behind ``"ar-sandwich"``.
    std_white : mapping str -> float, optional
        The white-noise standard deviations, for comparison.
    residuals : ResidualAnalysis or None
        Residual autocorrelation and input cross-correlation tests (:mod:`mmtool.sysid.residuals`).
    param_cov : mapping or None
        Joint covariance of the parameters, ``{"names": tuple, "matrix": tuple of rows}``
        [unit_i * unit_j], by the same method as ``std`` (its diagonal is ``std**2``); a fixed
        parameter has a zero row (JSON ``"param_cov"``, ``docs/contract.md`` section 4.2).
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
    covariance: str = ""
    noise_model: Any = None
    std_white: Mapping[str, float] | None = None
    residuals: Any = None
    param_cov: Mapping[str, Any] | None = None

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

    def cov(self) -> tuple[tuple[str, ...], np.ndarray]:
        """``(names, matrix)``: the joint covariance of the parameters [unit_i * unit_j]
        (see :attr:`param_cov`); raises ``ValueError`` when the estimator gave none."""
        if self.param_cov is None:
            raise ValueError(f"this {self.model} result carries no parameter covariance")
        return tuple(self.param_cov["names"]), np.array(self.param_cov["matrix"], dtype=float)

    def to_control(self, *, input: str = "u", output: str = "y"):
        """The identified model as a :class:`control.TransferFunction` with named signals.

        Parameters
        ----------
        input, output : str
            Signal names (e.g. the recording's columns ``"u_M"``, ``"v_M"``).

        lowpass2 and flexure give their dynamics (a fitted input delay ``delay_s`` [s] is
        not part of the rational transfer function: add it, e.g. with ``control.pade``);
        stiffness gives the static gain ``k_env`` [N/m] from position to force (its offset
        ``F0`` [N] is not part of it).
        """
        import control

        num, den = self._num_den_si()
        return control.tf(num, den, inputs=[input], outputs=[output])

    def _num_den_si(self) -> tuple[np.ndarray, np.ndarray]:
        if self.model == "stiffness":
            return np.array([self.params["k_env"].value]), np.array([1.0])
        return self.num_den()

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
        delay = self.params["delay_s"].value if "delay_s" in self.params else 0.0
        x = lsim_delayed(num, den, u, exp.dt, intersample=self.intersample, delay=delay)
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
        num, den = self._num_den_si()
        d["num"], d["den"] = num.tolist(), den.tolist()
        if self.param_cov is not None:
            names = list(self.param_cov["names"])
            d["param_cov"] = {"names": names, "matrix": [list(r) for r in self.param_cov["matrix"]],
                              "units": [self.params[n].unit for n in names]}
        if self.info:
            d["info"] = dict(self.info)
        if self.covariance:
            d["covariance"] = {
                "method": self.covariance,
                "noise_model": self.noise_model.to_dict() if self.noise_model is not None else None,
                "std_white": dict(self.std_white) if self.std_white is not None else None}
        if self.residuals is not None:
            d["residuals"] = self.residuals.to_dict()
        return d
