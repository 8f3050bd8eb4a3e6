"""Result of :func:`mmtool.sysid.srivc.srivc` and :func:`~mmtool.sysid.srivc.ls_svf` (:class:`SrivcResult`).

The identified ``B(s)/A(s)`` with the covariance of its coefficients, the offsets per
experiment, the convergence diagnostics, and simulation of fitted or new experiments.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DataError, OptionError
from .experiment import Experiment, _fingerprint
from .offsets import _line_fit
from .fractional_delay import lsim_delayed

__all__ = ["SrivcResult"]


@dataclass(frozen=True)
class SrivcResult:
    """Result of :func:`srivc` (or :func:`ls_svf`).

    Attributes
    ----------
    num, den : numpy.ndarray
        ``B(s)`` and monic ``A(s)``, descending powers of ``s``.
    theta : numpy.ndarray
        ``[a_1..a_n, b_0..b_m]``.
    cov : numpy.ndarray
        Covariance of ``theta`` (``(n+m+1)`` square; constrained directions have zero variance).
    sigma2 : float
        Residual variance of the simulation error [output unit^2].
    offsets : tuple of float
        Output offset per experiment (estimated, or the removed mean, or 0).
    iterations : int
        SRIVC iterations done (0 for the LS-SVF start alone).
    converged : bool
    message : str
    loss : float
        Final mean squared simulation error over all samples [output unit^2].
    n_samples : int
        Total number of samples over all experiments.
    offset_std : tuple of float
        Standard deviation of each estimated offset (0 when not estimated).
    drifts, drift_std : tuple of float
        Linear drift per experiment [output unit/s] and its std (only ``"estimate+drift"``).
    input_means : tuple of float
        Removed input means (``"remove"``), else 0.
    intersample, offset, method : str
        Options used; ``method`` is ``"srivc"`` or ``"ls-svf"``.
    lambda_svf : float
        SVF pole of the start [rad/s].
    delay : float
        Input delay of the model ``B(s)/A(s) e^(-delay s)`` [s] (0: none), given to the fit.
    condition : float
        Condition number of the column-scaled normal equations of the last iteration; the
        round-off limit on the relative accuracy of ``theta`` is about ``eps * condition``.
    n, m : int
        Orders.
    covariance : str
        How ``cov`` was computed: ``"ar-sandwich"`` (IV sandwich with an autoregressive noise
        model, :mod:`mmtool.sysid.covariance`) or ``"white"`` (white-noise formula).
    noise : NoiseModel or None
        The residuals' AR model per experiment (``"ar-sandwich"`` only).
    cov_white : numpy.ndarray or None
        The white-noise covariance of ``theta`` (for comparison; None for LS-SVF).
    """

    num: np.ndarray
    den: np.ndarray
    theta: np.ndarray
    cov: np.ndarray
    sigma2: float
    offsets: tuple[float, ...]
    iterations: int
    converged: bool
    message: str
    loss: float
    n_samples: int
    offset_std: tuple[float, ...] = ()
    drifts: tuple[float, ...] = ()
    drift_std: tuple[float, ...] = ()
    input_means: tuple[float, ...] = ()
    intersample: str = "zoh"
    offset: str = "estimate"
    method: str = "srivc"
    lambda_svf: float = float("nan")
    n: int = 0
    m: int = 0
    condition: float = float("nan")
    delay: float = 0.0
    covariance: str = "white"
    noise: Any = None
    cov_white: np.ndarray | None = None
    _fingerprints: tuple = field(default=(), repr=False, compare=False)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of ``theta``."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def stable(self) -> bool:
        """True if every root of ``den`` has a negative real part."""
        return bool(np.all(np.roots(self.den).real < 0))

    def tf(self):
        """The model as a :class:`control.TransferFunction`."""
        import control

        return control.tf(self.num, self.den)

    def _index_of(self, exp: Experiment) -> int | None:
        fp = _fingerprint(exp)
        for i, f in enumerate(self._fingerprints):
            if f == fp:
                return i
        return None

    def simulate(self, exp: Experiment, *, index: int | None = None) -> np.ndarray:
        """Simulated output for ``exp`` (zero initial state), including its offset.

        Parameters
        ----------
        exp : Experiment
            A fitted experiment (recognised by its samples) or a new one.
        index : int, optional
            Use the offset (and drift) of fitted experiment ``index``.

        For a new experiment the offset follows the fit's ``offset`` mode: ``"none"`` adds
        nothing, ``"remove"`` uses the new experiment's own means, ``"estimate"`` /
        ``"estimate+drift"`` fit the offset (drift) of the new data by least squares given
        the model (documented choice for validation data).
        """
        if not isinstance(exp, Experiment):
            raise DataError(f"simulate: expected an Experiment, got {type(exp).__name__}")
        if index is not None:
            if not (0 <= int(index) < len(self.offsets)):
                raise OptionError(f"simulate: index must be in 0..{len(self.offsets) - 1}, got {index!r}")
            i = int(index)
        else:
            i = self._index_of(exp)
        t = np.arange(exp.n_samples) * exp.dt
        if i is not None:
            ubar = self.input_means[i] if self.input_means else 0.0
            x = lsim_delayed(self.num, self.den, exp.u - ubar, exp.dt, intersample=self.intersample,
                             delay=self.delay)
            x = x + self.offsets[i]
            if self.drifts:
                x = x + self.drifts[i] * t
            return x
        if self.offset == "remove":
            x = lsim_delayed(self.num, self.den, exp.u - exp.u.mean(), exp.dt, intersample=self.intersample,
                             delay=self.delay)
            return x + exp.y.mean()
        x = lsim_delayed(self.num, self.den, exp.u, exp.dt, intersample=self.intersample, delay=self.delay)
        if self.offset == "none":
            return x
        c0, c1 = _line_fit(exp.y - x, t, drift=self.offset == "estimate+drift")
        return x + c0 + c1 * t

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "method": self.method, "n": self.n, "m": self.m,
            "num": self.num.tolist(), "den": self.den.tolist(),
            "theta": self.theta.tolist(), "std": self.std.tolist(), "cov": self.cov.tolist(),
            "sigma2": self.sigma2, "offsets": list(self.offsets), "offset_std": list(self.offset_std),
            "drifts": list(self.drifts), "drift_std": list(self.drift_std),
            "iterations": self.iterations, "converged": self.converged, "message": self.message,
            "loss": self.loss, "n_samples": self.n_samples, "intersample": self.intersample,
            "offset": self.offset, "lambda_svf": self.lambda_svf, "condition": self.condition,
            **({"delay": self.delay} if self.delay else {}),
            "covariance": self.covariance,
            "noise_model": self.noise.to_dict() if self.noise is not None else None,
        }
