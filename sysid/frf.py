"""Nonparametric frequency response: Welch H1 estimate with coherence, and model comparison.

The H1 estimator ``H1(f) = S_uy(f) / S_uu(f)`` (cross spectrum over input auto spectrum,
Welch averaging of windowed, overlapping segments) is unbiased for noise on the output
and biased low by noise on the input.  The magnitude-squared coherence
``gamma^2 = |S_uy|^2 / (S_uu S_yy)`` measures how much of the output is linearly explained
by the input; where it is low the estimate is not trustworthy (Bendat & Piersol, *Random
Data*, 4th ed., Wiley 2010, ch. 9).

The estimate relates the *sampled* input to the *sampled* output, so it is compared with the
model discretized under the same intersample assumption (``"zoh"``: the command is held,
as by a real-time target; ``"foh"``: linear between samples) -- otherwise the half-sample
delay of a hold shows up as a phase error of ``180 f dt`` degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DataError, OptionError
from ..lti.freqresp import tf_freqresp

__all__ = ["FrfResult", "FrfComparison", "frf", "model_response", "compare_frf"]


@dataclass(frozen=True)
class FrfResult:
    """Welch H1 frequency-response estimate.

    Attributes
    ----------
    f_hz : ndarray
        Frequencies [Hz], 0 .. rate/2.
    H : ndarray of complex
        H1 estimate ``S_uy / S_uu`` (output unit per input unit).
    coherence : ndarray
        Magnitude-squared coherence in [0, 1].
    dt : float
        Sample period [s].
    nperseg : int
        Segment length [samples]; frequency resolution ``1 / (nperseg dt)``.
    n_averages : int
        Number of (overlapping) segments averaged.
    window : str
        Window of each segment.
    name : str
        What was analysed (for messages and plots).
    """

    f_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    dt: float
    nperseg: int
    n_averages: int
    window: str
    name: str = ""

    @property
    def magnitude_db(self) -> np.ndarray:
        """``20 log10 |H|`` [dB]."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase of H [deg]."""
        return np.degrees(np.unwrap(np.angle(self.H)))

    def coherent(self, min_coherence: float = 0.9) -> np.ndarray:
        """Boolean mask of frequencies (> 0 Hz) with coherence >= ``min_coherence``."""
        return (self.coherence >= min_coherence) & (self.f_hz > 0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: frequencies, magnitude [dB], phase [deg], coherence and settings."""
        return {"f_hz": self.f_hz, "magnitude_db": self.magnitude_db, "phase_deg": self.phase_deg,
                "H_real": self.H.real, "H_imag": self.H.imag, "coherence": self.coherence,
                "dt": self.dt, "nperseg": self.nperseg, "n_averages": self.n_averages,
                "window": self.window, "name": self.name}


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def frf(u: np.ndarray, y: np.ndarray, *, dt: float, nperseg: int | None = None,
        overlap: float = 0.5, window: str = "hann", detrend: str = "constant",
        name: str = "") -> FrfResult:
    """Welch H1 estimate of the frequency response from ``u`` to ``y``, with coherence.

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output samples (uniformly sampled, same length).
    dt : float
        Sample period [s].
    nperseg : int, optional
        Segment length [samples]; default ``N // 8`` (8 segments without overlap, about 15
        averages with 50 % overlap), at least 16.  Longer segments: finer resolution, more
        variance.
    overlap : float, default 0.5
        Fraction of overlap of consecutive segments, in [0, 1).
    window : str, default "hann"
        Window passed to :func:`scipy.signal.get_window`.
    detrend : {"constant", "linear", "none"}
        Detrending of every segment (removes DC offsets / drift of recordings).
    name : str
        Label used in error messages.

    Returns
    -------
    FrfResult
    """
    where = name or "frf"
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or y.ndim != 1 or u.shape != y.shape:
        raise DataError(f"{where}: u and y must be 1-D of one length, got shapes {u.shape} and {y.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise DataError(f"{where}: u or y contains NaN/inf; load the data with mmtool.io.load_signals")
    if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise OptionError(f"dt: must be a positive sample period in s, got {dt!r}")
    if not (0.0 <= overlap < 1.0):
        raise OptionError(f"overlap: must be in [0, 1), got {overlap!r}")
    if detrend not in ("constant", "linear", "none"):
        raise OptionError(f"detrend: unknown {detrend!r}; use 'constant', 'linear' or 'none'")
    n = u.shape[0]
    if nperseg is None:
        nperseg = max(16, n // 8)
    nperseg = int(nperseg)
    if nperseg < 16 or nperseg > n:
        raise OptionError(f"nperseg: segment length must be in [16, N = {n}] samples, got {nperseg}; "
                          f"{'give a longer recording' if n < 16 else 'choose a shorter segment'}")
    if not np.any(u != u[0]):
        raise DataError(f"{where}: the input is constant; an FRF needs an exciting input (e.g. a chirp)")
    noverlap = int(round(overlap * nperseg))
    if noverlap >= nperseg:
        noverlap = nperseg - 1
    win = _window(window, nperseg)
    f = np.fft.rfftfreq(nperseg, dt)
    Puu, Pyy, Puy = _welch_spectra(u, y, win, nperseg - noverlap, detrend)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(Puu > 0, Puy / Puu, np.nan + 0j)
        coh = np.where((Puu > 0) & (Pyy > 0), np.abs(Puy) ** 2 / (Puu * Pyy), 0.0)
    coh = np.clip(coh, 0.0, 1.0)
    n_avg = 1 + (n - nperseg) // (nperseg - noverlap)
    return FrfResult(f_hz=_ro(f), H=_ro(H), coherence=_ro(coh), dt=float(dt), nperseg=nperseg,
                     n_averages=int(n_avg), window=str(window), name=name)


def _window(window: str, nperseg: int) -> np.ndarray:
    """The periodic (DFT-even) window of ``nperseg`` samples, as :func:`scipy.signal.get_window`
    gives it; ``"hann"`` is computed here (the identification need not import scipy.signal)."""
    if window == "hann":
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)
    import scipy.signal

    try:
        return np.asarray(scipy.signal.get_window(window, nperseg), dtype=float)
    except ValueError as e:
        raise OptionError(f"window: {e}") from None


def _welch_spectra(u: np.ndarray, y: np.ndarray, win: np.ndarray, step: int,
                   detrend: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Welch averages ``mean |U|^2``, ``mean |Y|^2``, ``mean conj(U) Y`` over the windowed,
    detrended segments ``[i step, i step + nperseg)`` (the segments and the one-sided spectra of
    :func:`scipy.signal.csd`; the common density scale cancels in H1 and the coherence, so it is
    left out).  Each segment's FFT is computed once for all three."""
    from numpy.lib.stride_tricks import sliding_window_view

    nper = win.size
    out = []
    for x in (u, y):
        seg = sliding_window_view(x, nper)[::step]
        if detrend == "constant":
            seg = seg - seg.mean(axis=1, keepdims=True)
        elif detrend == "linear":
            t = np.arange(nper) - 0.5 * (nper - 1)
            seg = seg - seg.mean(axis=1, keepdims=True)
            seg = seg - np.outer(seg @ t / (t @ t), t)
        out.append(np.fft.rfft(seg * win, axis=1))
    U, Y = out
    return (np.mean(U.real ** 2 + U.imag ** 2, axis=0), np.mean(Y.real ** 2 + Y.imag ** 2, axis=0),
            np.mean(np.conj(U) * Y, axis=0))


def _num_den(model: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(model, tuple) and len(model) == 2:
        return np.atleast_1d(np.asarray(model[0], float)), np.atleast_1d(np.asarray(model[1], float))
    if hasattr(model, "num_den"):
        return tuple(np.asarray(c, float) for c in model.num_den())  # type: ignore[return-value]
    try:
        import control

        if isinstance(model, control.TransferFunction) and model.ninputs == 1 and model.noutputs == 1:
            if model.isdtime(strict=True):
                raise OptionError("model: give a continuous-time model (it is discretized here)")
            return np.asarray(model.num[0][0], float), np.asarray(model.den[0][0], float)
    except ImportError:  # pragma: no cover
        pass
    raise OptionError(f"model: expected (num, den), an object with num_den() (LowPass2, Flexure) or a "
                      f"SISO control.TransferFunction, got {type(model).__name__}")


def model_response(model: Any, f_hz: np.ndarray, *, dt: float | None = None,
                   intersample: str = "zoh") -> np.ndarray:
    """Frequency response of a continuous-time model at ``f_hz`` [Hz].

    With ``dt`` and ``intersample`` in ``{"zoh", "foh"}`` the response is that of the model
    discretized the same way (what an FRF of sampled data estimates); ``intersample="none"``
    or ``dt=None`` gives ``G(j 2 pi f)``.
    """
    if intersample not in ("zoh", "foh", "none"):
        raise OptionError(f"intersample: unknown {intersample!r}; use 'zoh', 'foh' or 'none'")
    num, den = _num_den(model)
    f_hz = np.asarray(f_hz, dtype=float)
    if dt is None or intersample == "none":
        return tf_freqresp(num, den, 2.0 * np.pi * f_hz)
    if intersample == "zoh":
        return _zoh_response(num, den, f_hz, dt)
    import scipy.signal

    numd, dend, _ = scipy.signal.cont2discrete((num, den), dt, method=intersample)
    z = np.exp(2j * np.pi * f_hz * dt)
    numd = np.atleast_1d(np.squeeze(numd))
    return np.polyval(numd, z) / np.polyval(dend, z)


def _zoh_response(num: np.ndarray, den: np.ndarray, f_hz: np.ndarray, dt: float) -> np.ndarray:
    """``C (z I - Phi)^-1 Gamma + D`` at ``z = exp(j 2 pi f dt)``: the zero-order-hold
    equivalent of ``num(s)/den(s)`` (controllable canonical form, exact ``Phi, Gamma``),
    evaluated in state space (the polynomials of :func:`scipy.signal.cont2discrete` give the
    same response up to round-off)."""
    from ..lti.hold import zoh

    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if den.size == 0 or num.size > den.size:
        raise OptionError("model: need a proper transfer function (deg num <= deg den, den != 0)")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    c = np.zeros(n + 1)
    if num.size:
        c[n + 1 - num.size:] = num
    if n == 0:
        return np.full(f_hz.shape, c[0], dtype=complex)
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = (c[1:] - c[0] * den[1:])[::-1]
    Phi, Gam = zoh(A, B, dt)
    z = np.exp(2j * np.pi * f_hz * dt)
    M = z[:, None, None] * np.eye(n) - Phi
    x = np.linalg.solve(M, np.broadcast_to(Gam.astype(complex), (z.size, n, 1)))
    return (x[:, :, 0] @ C) + c[0]


@dataclass(frozen=True)
class FrfComparison:
    """Discrepancy between an FRF estimate and a parametric model over the coherent band.

    Attributes
    ----------
    band_hz : (float, float)
        Lowest and highest frequency compared [Hz].
    n_points : int
        Number of frequencies compared.
    min_coherence : float
        Coherence threshold that defined the band.
    mag_error_db_max, mag_error_db_rms : float
        Largest and RMS ``|20 log10(|H| / |G|)|`` [dB].
    phase_error_deg_max, phase_error_deg_rms : float
        Largest and RMS ``|angle(H / G)|`` [deg].
    """

    band_hz: tuple[float, float]
    n_points: int
    min_coherence: float
    mag_error_db_max: float
    mag_error_db_rms: float
    phase_error_deg_max: float
    phase_error_deg_rms: float

    def to_dict(self) -> dict[str, Any]:
        return {"band_hz": list(self.band_hz), "n_points": self.n_points,
                "min_coherence": self.min_coherence, "mag_error_db_max": self.mag_error_db_max,
                "mag_error_db_rms": self.mag_error_db_rms, "phase_error_deg_max": self.phase_error_deg_max,
                "phase_error_deg_rms": self.phase_error_deg_rms}


def compare_frf(est: FrfResult, model: Any, *, min_coherence: float = 0.9,
                band_hz: tuple[float, float] | None = None, intersample: str = "zoh",
                delay: float = 0.0) -> FrfComparison:
    """Magnitude and phase error of ``model`` against the estimate over the coherent band.

    Parameters
    ----------
    est : FrfResult
        The estimate.
    model : (num, den), LowPass2, Flexure or control.TransferFunction
        Continuous-time parametric model (descending powers of s).
    min_coherence : float, default 0.9
        Only frequencies with coherence >= this are compared.
    band_hz : (float, float), optional
        Further restrict to ``[f_lo, f_hi]`` [Hz] (e.g. the excited band of a chirp).
    intersample : {"zoh", "foh", "none"}
        How the model is discretized before comparison (see :func:`model_response`).
    delay : float, default 0
        Input delay of the model [s]: its response is multiplied by ``exp(-j 2 pi f delay)``.

    Raises
    ------
    DataError
        No frequency satisfies the coherence threshold (and band).
    """
    if not (0.0 <= min_coherence <= 1.0):
        raise OptionError(f"min_coherence: must be in [0, 1], got {min_coherence!r}")
    mask = est.coherent(min_coherence)
    if band_hz is not None:
        lo, hi = band_hz
        if not (0 <= lo < hi):
            raise OptionError(f"band_hz: expected (f_lo, f_hi) with 0 <= f_lo < f_hi, got {band_hz!r}")
        mask &= (est.f_hz >= lo) & (est.f_hz <= hi)
    if not np.any(mask):
        raise DataError(f"{est.name or 'frf'}: no frequency with coherence >= {min_coherence:g}"
                        f"{f' in {band_hz[0]:g}-{band_hz[1]:g} Hz' if band_hz else ''} (max coherence "
                        f"{float(np.max(est.coherence)):.3g}); the input does not excite the system "
                        f"there or the output is noise: lower min_coherence or use a better excitation")
    f = est.f_hz[mask]
    G = model_response(model, f, dt=est.dt, intersample=intersample)
    if delay:
        G = G * np.exp(-2j * np.pi * f * delay)
    ratio = est.H[mask] / G
    mag = np.abs(20.0 * np.log10(np.abs(ratio)))
    ph = np.abs(np.degrees(np.angle(ratio)))
    return FrfComparison(band_hz=(float(f[0]), float(f[-1])), n_points=int(f.size),
                         min_coherence=float(min_coherence), mag_error_db_max=float(mag.max()),
                         mag_error_db_rms=float(np.sqrt(np.mean(mag ** 2))),
                         phase_error_deg_max=float(ph.max()),
                         phase_error_deg_rms=float(np.sqrt(np.mean(ph ** 2))))
