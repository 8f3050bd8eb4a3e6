"""What the report draws of one identified group: a decimated time trace, the H1 FRF and the models.

The report (:mod:`mmtool.reports.pdf`) draws what it is given and never re-reads a recording,
re-simulates a model or re-estimates an FRF.  :func:`identify_manifest
<mmtool.sysid.manifest.identify_manifest>` therefore stores, for the first dataset of every
``(axis, role, variant)`` group of dynamic models (lowpass2, flexure), a
:class:`~mmtool.contract.ReportTrace` (``report_traces`` of the results JSON,
``docs/contract.md`` section 4.3), built here by :func:`report_trace`:

time series
    Measured and simulated output (zero initial state, offset as fitted) decimated to a
    min/max envelope of ``n_buckets`` buckets (:func:`envelope`: per bucket the smallest and
    the largest sample, in the order they occur, at the bucket's first and last time) -- a
    line through it covers the same band as the full-rate line to within one bucket width,
    less than the figure's line width at print size -- plus a ``zoom_s`` window at the full
    rate where the simulated output varies fastest (summed ``|diff|``; the chirp's end).
FRF
    The Welch H1 estimate and coherence (:func:`mmtool.sysid.frf.frf`, default settings) on
    its own frequency grid, only the bins inside ``f_range_hz`` and the one next to it on each
    side (so that the coherence line reaches the axes' edges): the coherent band (coherence
    ``>= min_coherence``) widened by a factor 2 on each side, within the first bin above 0 Hz
    and the Nyquist frequency -- the range the Bode figure shows.  The phase is put on the
    branch of the identified model's unwrapped phase (model sampled as the data were).
models
    ``(id, num, den)`` of every dataset of the group (continuous time, descending powers of
    ``s``, full precision); the figure evaluates them (:func:`mmtool.sysid.frf.model_response`)
    on its own grid -- it draws given models, it derives nothing.

Numbers of the arrays are rounded to :data:`DIGITS` significant digits (deterministic, small).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..contract import ReportTrace

__all__ = ["DIGITS", "N_BUCKETS", "ZOOM_S", "MIN_COHERENCE", "envelope", "report_trace"]

#: Significant digits of the stored arrays.
DIGITS = 6
#: Buckets of the min/max envelope of the time series (2 points each).
N_BUCKETS = 500
#: Length of the full-rate zoom window [s].
ZOOM_S = 0.25
#: Coherence that defines the band of the FRF (and that the figure marks).
MIN_COHERENCE = 0.8

def _round(a: Any, digits: int = DIGITS) -> np.ndarray:
    """``a`` rounded to ``digits`` significant digits (as ``float(f"{x:.{digits}g}")``)."""
    a = np.asarray(a, dtype=float).ravel()
    return np.array([float(f"{x:.{digits}g}") for x in a.tolist()], dtype=float)


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def envelope(t: np.ndarray, signals: Sequence[np.ndarray], n_buckets: int = N_BUCKETS
             ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Min/max envelope of ``signals`` sampled at ``t``: ``n_buckets`` buckets of (nearly) equal length.

    Per bucket and signal the smallest and the largest sample, in the order they occur; the
    times are the bucket's first and last sample times (shared by all signals).  Records of at
    most ``2 n_buckets`` samples are returned as they are.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    signals : sequence of ndarray, shape (N,)
        Signals (any unit).
    n_buckets : int
        Number of buckets (2 points each).

    Returns
    -------
    t_env : ndarray
    env : list of ndarray
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n <= 2 * n_buckets:
        return t.copy(), [np.asarray(s, dtype=float).copy() for s in signals]
    edges = np.linspace(0, n, n_buckets + 1).round().astype(int)
    lo, hi = edges[:-1], edges[1:] - 1
    t_env = np.stack([t[lo], t[hi]], axis=1).ravel()
    env = []
    for s in signals:
        s = np.asarray(s, dtype=float)
        out = np.empty((n_buckets, 2))
        for b, (i0, i1) in enumerate(zip(lo, hi + 1)):
            seg = s[i0:i1]
            kmin, kmax = int(np.argmin(seg)), int(np.argmax(seg))
            out[b] = (seg[kmin], seg[kmax]) if kmin <= kmax else (seg[kmax], seg[kmin])
        env.append(out.ravel())
    return t_env, env


def _zoom(y_sim: np.ndarray, dt: float, zoom_s: float) -> tuple[int, int]:
    """Sample range ``[k0, k1)`` of the ``zoom_s`` window where ``y_sim`` varies fastest."""
    dy = np.abs(np.diff(y_sim)) if y_sim.size > 1 else np.zeros(1)
    w = max(1, int(round(zoom_s / dt)))
    k0 = int(np.argmax(np.convolve(dy, np.ones(w), mode="valid"))) if dy.size > w else 0
    return k0, min(y_sim.size, k0 + w)


def report_trace(exp: Any, result: Any, *, dataset: str, axis: str, role: str, variant: str = "",
                 n_buckets: int = N_BUCKETS, zoom_s: float = ZOOM_S,
                 min_coherence: float = MIN_COHERENCE) -> ReportTrace:
    """The :class:`~mmtool.contract.ReportTrace` of one dataset: its recording ``exp`` and its identified ``result``.

    Parameters
    ----------
    exp : Experiment
        The recording (input, output, sample period [s]).
    result : IdentResult
        Its identified lowpass2 or flexure model.
    dataset, axis, role, variant : str
        Names of the dataset and its group.
    n_buckets : int
        Buckets of the time-series envelope.
    zoom_s : float
        Length of the full-rate zoom window [s].
    min_coherence : float
        Coherence that defines the FRF band, in [0, 1].

    Returns
    -------
    ReportTrace
        With ``models`` holding this dataset's model only (the manifest adds the group's others).
    """
    from .frf import frf, model_response

    dt = float(exp.dt)
    off = result.offsets[0] if (result.offset == "estimate" and len(result.offsets) == 1) else None
    y = np.asarray(exp.y, dtype=float)
    y_sim = np.asarray(result.simulate(exp, offset=off), dtype=float)
    t = np.arange(y.size) * dt
    t_env, (y_env, s_env) = envelope(t, [y, y_sim], n_buckets)
    k0, k1 = _zoom(y_sim, dt, zoom_s)
    num, den = (np.asarray(c, dtype=float) for c in result.num_den())
    # FRF on its own grid, bins above 0 Hz inside the band the figure shows
    est = frf(exp.u, y, dt=dt, name=dataset)
    sel = est.f_hz > 0
    f, H, coh = est.f_hz[sel], est.H[sel], est.coherence[sel]
    good = coh >= min_coherence
    f_lo = float(f[good][0]) if good.any() else float(f[0])
    f_hi = float(f[good][-1]) if good.any() else 0.5 / dt
    f_lo = max(f_lo / 2.0, float(f[0]))
    f_hi = min(0.5 / dt, f_hi * 2.0)
    G = model_response((num, den), f, dt=dt, intersample=result.intersample)
    ph = np.degrees(np.angle(G)) + np.degrees(np.angle(H / G))
    ph = ph + 360.0 * np.round((np.degrees(np.unwrap(np.angle(G))) - ph) / 360.0)
    inside = np.flatnonzero((f >= f_lo) & (f <= f_hi))
    band = slice(max(0, int(inside[0]) - 1), int(inside[-1]) + 2) if inside.size else slice(0, f.size)
    pe = getattr(result, "per_experiment", ()) or ()
    fit = float(pe[0].fit_percent) if pe else float(result.metrics.fit_percent)
    return ReportTrace(
        dataset=dataset, axis=axis, role=role, variant=variant, model=result.model, n_datasets=1, dt=dt,
        intersample=result.intersample, fit_percent=fit,
        t=_ro(_round(t_env)), y=_ro(_round(y_env)), y_sim=_ro(_round(s_env)),
        zoom_t=_ro(_round(t[k0:k1])), zoom_y=_ro(_round(y[k0:k1])), zoom_y_sim=_ro(_round(y_sim[k0:k1])),
        f_hz=_ro(_round(f[band])), H_abs=_ro(_round(np.abs(H[band]))), phase_deg=_ro(_round(ph[band])),
        coherence=_ro(_round(coh[band])), min_coherence=float(min_coherence), f_range_hz=(f_lo, f_hi),
        models=((dataset, _ro(num), _ro(den)),))
