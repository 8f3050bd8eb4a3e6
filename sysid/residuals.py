"""Residual analysis of a fit: whiteness and independence of the input (:class:`ResidualAnalysis`).

The classical model-validation tests (Ljung, *System Identification: Theory for the User*,
2nd ed. 1999, sec. 16.6; MATLAB's ``resid``; CONTSID's residual tests), on the simulation
residuals ``v = y - y_hat`` of all experiments of a fit, pooled (each experiment's lagged
products stay within its own record, means removed per experiment):

- **autocorrelation** ``rho_v(k) = sum v_t v_(t+k) / sum v_t^2``, ``k = 1..L``, with the 99 %
  band ``+- 2.576 / sqrt(N)`` of a white residual;
- **input-residual cross-correlation** ``rho_uv(tau) = sum u_t v_(t+tau) / sqrt(sum u^2 sum v^2)``,
  ``tau = -L..L`` (``tau > 0``: the input leads, as unmodelled dynamics do; ``tau < 0``: the
  residual leads the input, as with feedback), with the 99 % band ``+- 2.576 sqrt(P / N)``,
  ``P = sum_k rho_u(k) rho_v(k)`` (Ljung eq. 16.64: the band of an input independent of the
  residual, valid for a coloured residual and a coloured input; Bartlett-tapered over
  ``|k| <= 10 L``).

Verdict: white if at most 5 % of the autocorrelation lags lie outside the band, independent of
the input if at most 5 % of the cross-correlation lags do (under the null hypothesis 1 % lie
outside on average).  Coloured residuals with an input-independent residual mean coloured
noise, which the covariance already accounts for (:mod:`mmtool.sysid.covariance`); a
residual correlated with the input means dynamics the model leaves out (order too low, a
delay, a nonlinearity).  The analysis is reported, never acted on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["ResidualAnalysis", "residual_analysis", "MAX_LAG"]

#: Default largest lag [samples].
MAX_LAG = 25
_Z99 = 2.5758293035489004        # two-sided 99 % quantile of the normal distribution
_MAX_OUTSIDE = 0.05              # fraction of lags outside the band above which a test fails


@dataclass(frozen=True)
class ResidualAnalysis:
    """Residual tests of one fit (all its experiments pooled).

    Attributes
    ----------
    max_lag : int
        Largest lag ``L`` [samples].
    n_samples : int
        Samples used ``N``.
    auto : numpy.ndarray
        ``rho_v(k)``, ``k = 1..L`` [-].
    cross : numpy.ndarray
        ``rho_uv(tau)``, ``tau = -L..L`` [-].
    auto_band, cross_band : float
        Half-widths of the 99 % bands [-].
    auto_outside, cross_outside : float
        Fractions of lags outside the bands [-].
    white, independent : bool
        Test outcomes (fraction outside <= 5 %).
    """

    max_lag: int
    n_samples: int
    auto: np.ndarray
    cross: np.ndarray
    auto_band: float
    cross_band: float
    auto_outside: float
    cross_outside: float
    white: bool
    independent: bool

    @property
    def verdict(self) -> str:
        """One line: white / not white, independent of the input or not, with the counts."""
        na = int(round(self.auto_outside * self.auto.size))
        nc = int(round(self.cross_outside * self.cross.size))
        w = "white" if self.white else "not white"
        i = "independent of the input" if self.independent else "correlated with the input"
        s = (f"residuals {w} ({na} of {self.auto.size} autocorrelation lags outside the 99 % band), "
             f"{i} ({nc} of {self.cross.size} cross-correlation lags outside)")
        if not self.independent:
            s += ": the model leaves dynamics out (order, delay or nonlinearity)"
        elif not self.white:
            s += ": coloured noise (the std accounts for it)"
        return s

    def to_dict(self) -> dict[str, Any]:
        """Compact JSON: the statistics and the lag arrays rounded to 3 decimals."""
        return {"max_lag": self.max_lag, "n_samples": self.n_samples, "level": 0.99,
                "auto": [round(float(v), 3) for v in self.auto],
                "cross": [round(float(v), 3) for v in self.cross],
                "auto_band": round(float(self.auto_band), 6),
                "cross_band": round(float(self.cross_band), 6),
                "auto_outside": round(float(self.auto_outside), 4),
                "cross_outside": round(float(self.cross_outside), 4),
                "white": self.white, "independent": self.independent, "verdict": self.verdict}


def _spectra(a: np.ndarray, b: np.ndarray, K: int):
    """Real FFTs of ``a`` and ``b`` zero padded to a fast length >= ``N + K + 1``."""
    from .fft import fast_len, rfft

    nf = fast_len(a.size + K + 1)
    return rfft(a, nf), rfft(b, nf), nf


def _lags(A: np.ndarray, B: np.ndarray, nf: int, K: int) -> np.ndarray:
    """``c(tau) = sum_t a_t b_(t+tau)``, ``tau = -K..K``, from the spectra of :func:`_spectra`."""
    from .fft import irfft

    c = irfft(np.conj(A) * B, nf)
    return np.r_[c[nf - K:], c[:K + 1]] if K > 0 else c[:1]


def residual_analysis(inputs: Sequence[np.ndarray], residuals: Sequence[np.ndarray], *,
                      max_lag: int = MAX_LAG) -> ResidualAnalysis:
    """Autocorrelation and input cross-correlation of the residuals with 99 % bands.

    Parameters
    ----------
    inputs : sequence of numpy.ndarray
        Input ``u`` of each experiment [input unit].
    residuals : sequence of numpy.ndarray
        Simulation residuals ``y - y_hat`` of each experiment [output unit], same lengths.
    max_lag : int
        Largest lag ``L`` [samples] (clipped to a quarter of the shortest record).

    Returns
    -------
    ResidualAnalysis
    """
    nmin = min(int(np.size(v)) for v in residuals)
    L = int(max(1, min(max_lag, nmin // 4)))
    K = 10 * L
    Ka = min(K, nmin - 1)
    cvv = np.zeros(2 * Ka + 1)
    cuu = np.zeros(2 * Ka + 1)
    cuv = np.zeros(2 * L + 1)
    N = 0
    for u0, v0 in zip(inputs, residuals):
        u = np.asarray(u0, dtype=float) - float(np.mean(u0))
        v = np.asarray(v0, dtype=float) - float(np.mean(v0))
        U, V, nf = _spectra(u, v, Ka)
        cvv += _lags(V, V, nf, Ka)
        cuu += _lags(U, U, nf, Ka)
        cuv += _lags(U, V, nf, Ka)[Ka - L:Ka + L + 1]
        N += v.size
    vv, uu = cvv[Ka], cuu[Ka]
    if not (vv > 0 and uu > 0):
        z = np.zeros
        return ResidualAnalysis(L, N, z(L), z(2 * L + 1), 0.0, 0.0, 0.0, 0.0, True, True)
    rv = cvv / vv
    ru = cuu / uu
    auto = rv[Ka + 1:Ka + 1 + L]
    cross = cuv / math.sqrt(vv * uu)
    auto_band = _Z99 / math.sqrt(N)
    # Bartlett-tapered sum of rho_u rho_v: the variance factor of the cross-correlation
    w = 1.0 - np.abs(np.arange(-Ka, Ka + 1)) / (Ka + 1)
    Pf = max(float(np.sum(w * rv * ru)), 0.0)
    cross_band = _Z99 * math.sqrt(Pf / N)
    ao = float(np.mean(np.abs(auto) > auto_band))
    co = float(np.mean(np.abs(cross) > cross_band))
    return ResidualAnalysis(L, int(N), auto, cross, auto_band, cross_band, ao, co,
                            bool(ao <= _MAX_OUTSIDE), bool(co <= _MAX_OUTSIDE))
