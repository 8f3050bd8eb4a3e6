"""Goodness-of-fit of identified models, stated as *simulation* with zero initial state.

The model output ``yhat`` is the simulated response of the identified transfer
function to the measured input from a zero initial state (plus the estimated
output offset) -- not a one-step-ahead prediction, which would flatter any model.
``docs/identification.md`` (section 10) states the definitions:

- ``Fit% = 100 (1 - ||y - yhat|| / ||y - mean(y)||)`` (the NRMSE fit of MATLAB's
  ``compare``; 100 % is perfect, it can be negative),
- ``MSE = mean((y - yhat)^2)`` in the squared unit of the output,
- ``R^2 = 1 - ||y - yhat||^2 / ||y - mean(y)||^2``.

Several experiments are pooled by summing squared errors and squared deviations
of every experiment from *its own* mean (offsets differ between positions; the
mean of the concatenated records would mix them).  The paper's tables instead
report mean +- standard deviation over positions: :func:`aggregate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

__all__ = [
    "FitMetrics",
    "Summary",
    "fit_metrics",
    "pooled_metrics",
    "combine",
    "summarize",
    "aggregate",
    "simulation_metrics",
]


@dataclass(frozen=True)
class FitMetrics:
    """Simulation fit of one record (or pooled over several).

    Attributes
    ----------
    fit_percent : float
        ``100 (1 - ||e|| / ||y - mean(y)||)`` [%]; NaN when ``y`` is constant.
    mse : float
        Mean squared simulation error [output unit squared].
    r2 : float
        Coefficient of determination ``1 - ||e||^2 / ||y - mean(y)||^2`` [-];
        NaN when ``y`` is constant.
    n_samples : int
        Number of samples the metrics are computed over.
    """

    fit_percent: float
    mse: float
    r2: float
    n_samples: int
    # Sums kept so that metrics of several records can be pooled exactly.
    sse: float = float("nan")
    sst: float = float("nan")

    def to_dict(self) -> dict[str, float | int]:
        """JSON keys ``fit_percent``, ``mse``, ``r2``, ``n_samples``."""
        return {"fit_percent": self.fit_percent, "mse": self.mse, "r2": self.r2,
                "n_samples": self.n_samples}


def _from_sums(sse: float, sst: float, n: int) -> FitMetrics:
    if n <= 0:
        return FitMetrics(float("nan"), float("nan"), float("nan"), 0, sse, sst)
    if sst > 0.0:
        fit = 100.0 * (1.0 - math.sqrt(sse / sst))
        r2 = 1.0 - sse / sst
    else:
        fit = r2 = float("nan")
    return FitMetrics(fit_percent=fit, mse=sse / n, r2=r2, n_samples=int(n), sse=sse, sst=sst)


def fit_metrics(y: np.ndarray, yhat: np.ndarray) -> FitMetrics:
    """Metrics of a simulated output ``yhat`` against the measurement ``y``.

    Parameters
    ----------
    y : array_like, shape (N,)
        Measured output [any unit].
    yhat : array_like, shape (N,)
        Simulated model output (zero initial state, incl. offset) [same unit].

    Returns
    -------
    FitMetrics
        Fit% and R^2 are NaN when ``y`` is constant (the definitions divide by
        its spread).
    """
    y = np.asarray(y, dtype=float).ravel()
    yhat = np.asarray(yhat, dtype=float).ravel()
    if y.shape != yhat.shape:
        raise ValueError(f"fit_metrics: y has {y.size} samples but yhat has {yhat.size}; "
                         f"pass arrays of equal length")
    e = y - yhat
    d = y - y.mean() if y.size else y
    return _from_sums(float(e @ e), float(d @ d), y.size)


def combine(parts: Iterable[FitMetrics]) -> FitMetrics:
    """Pool metrics of several records (sums of squares; each record about its own mean)."""
    parts = list(parts)
    sse = sum(p.sse for p in parts)
    sst = sum(p.sst for p in parts)
    n = sum(p.n_samples for p in parts)
    return _from_sums(float(sse), float(sst), int(n))


def pooled_metrics(ys: Sequence[np.ndarray], yhats: Sequence[np.ndarray]) -> tuple[FitMetrics, tuple[FitMetrics, ...]]:
    """Pooled and per-record metrics of several records.

    Returns
    -------
    pooled : FitMetrics
        Over all records (see the module docstring for the pooling rule).
    per_record : tuple of FitMetrics
        One per record, in order.
    """
    if len(ys) != len(yhats):
        raise ValueError(f"pooled_metrics: {len(ys)} measured records but {len(yhats)} simulated")
    per = tuple(fit_metrics(y, yh) for y, yh in zip(ys, yhats))
    return combine(per), per


def simulation_metrics(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray, dt: float, *,
                       intersample: str = "zoh", offset: float = 0.0) -> FitMetrics:
    """Simulate ``num/den`` from a zero initial state and compare with ``y``.

    Parameters
    ----------
    num, den : array_like
        Continuous-time transfer function, descending powers of s (SI units).
    u : array_like, shape (N,)
        Input samples [input unit].
    y : array_like, shape (N,)
        Measured output [output unit].
    dt : float
        Sample period [s].
    intersample : {"zoh", "foh"}
        Intersample behaviour of ``u`` for the exact discretization.
    offset : float
        Output offset added to the simulation [output unit].
    """
    from .simulate import lsim_ct

    yhat = lsim_ct(num, den, np.asarray(u, dtype=float), dt, intersample=intersample) + offset
    return fit_metrics(y, yhat)


@dataclass(frozen=True)
class Summary:
    """Mean +- sample standard deviation (ddof = 1) of a quantity over positions/runs.

    ``std`` is 0 for a single value; NaN values are left out (``n`` counts the rest).
    """

    mean: float
    std: float
    n: int
    min: float
    max: float

    def to_dict(self) -> dict[str, float | int]:
        return {"mean": self.mean, "std": self.std, "n": self.n, "min": self.min, "max": self.max}

    def __str__(self) -> str:  # "91.6 +- 0.6"
        return f"{self.mean:.6g} +- {self.std:.3g}"


def summarize(values: Iterable[float]) -> Summary:
    """Mean +- std over a set of values (as in the paper's tables)."""
    v = np.asarray([float(x) for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = float("nan")
        return Summary(nan, nan, 0, nan, nan)
    std = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
    return Summary(float(v.mean()), std, int(v.size), float(v.min()), float(v.max()))


def aggregate(items: Sequence[FitMetrics] | Sequence[Mapping[str, float]],
              keys: Sequence[str] | None = None) -> dict[str, Summary]:
    """Mean +- std of every metric (or parameter) over positions.

    Parameters
    ----------
    items : sequence of FitMetrics or of mappings name -> value
        One entry per position/run, e.g. the ``metrics`` of several IdentResults
        or ``{name: p.value for name, p in result.params.items()}``.
    keys : sequence of str, optional
        Which quantities; default: ``fit_percent, mse, r2`` for FitMetrics, all
        keys of the first mapping otherwise.

    Returns
    -------
    dict str -> Summary
    """
    items = list(items)
    if not items:
        return {}
    if isinstance(items[0], FitMetrics):
        keys = list(keys or ("fit_percent", "mse", "r2"))
        return {k: summarize(getattr(it, k) for it in items) for k in keys}
    keys = list(keys or items[0].keys())
    return {k: summarize(it[k] for it in items) for k in keys}
