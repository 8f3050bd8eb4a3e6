"""Output offsets (and drifts) per experiment: the ``offset`` option of the SRIVC fits.

The four treatments
-------------------
``"estimate"``
    a constant ``c_e`` per experiment is a regressor (value ``1``; exact at the fixed point
    since ``[A/A]_d c = c``); its value and standard deviation are reported.  The iterations
    subtract the current offset from ``y`` and estimate its increment, so the error of the
    regressor away from the fixed point is second order.  The LS-SVF start uses the exact
    nuisance regressors ``[s^k/(s+lambda)^n]_d step``, ``k = 0..n``.  Reported offsets are the
    least-squares offsets of ``y - x_hat`` given the final model.
``"estimate+drift"``
    as ``"estimate"`` plus a linear drift ``r_e t`` (``t`` from the start of the experiment).
``"remove"``
    the sample means of ``u`` and ``y`` are subtracted per experiment before fitting
    (detrend); exact only for data recorded around a steady state.  Reported offsets are the
    output means.
``"none"``
    no offset.

An estimated offset is a separate parameter, so it never biases the gain.

This module holds the data after the offset treatment (:class:`_Prepared`), the offsets
given a model (:func:`_nuisance_fit`) and the warning for mean removal with a nonzero-mean
input; the regressors themselves are built in :mod:`mmtool.sysid.srivc`.
"""

from __future__ import annotations

import numpy as np

from ..errors import OptionError
from .experiment import Experiment

__all__ = ["OFFSET_MODES"]

#: Valid offset treatments.
OFFSET_MODES = ("estimate", "estimate+drift", "remove", "none")


def _check_offset(offset) -> str:
    if not isinstance(offset, str) or offset not in OFFSET_MODES:
        raise OptionError(f"offset: expected one of {', '.join(repr(o) for o in OFFSET_MODES)}, "
                          f"got {offset!r}")
    return offset


class _Prepared:
    """Experiment data after the offset treatment, with nuisance bookkeeping."""

    def __init__(self, exps: list[Experiment], offset: str):
        self.exps = exps
        self.offset = offset
        self.u, self.y, self.t = [], [], []
        self.umean, self.ymean = [], []
        for e in exps:
            t = np.arange(e.n_samples) * e.dt
            if offset == "remove":
                ub, yb = float(e.u.mean()), float(e.y.mean())
                self.u.append(e.u - ub)
                self.y.append(e.y - yb)
            else:
                ub = yb = 0.0
                self.u.append(e.u)
                self.y.append(e.y)
            self.umean.append(ub)
            self.ymean.append(yb)
            self.t.append(t)
        self.k_off = {"estimate": 1, "estimate+drift": 2}.get(offset, 0)
        self.N = sum(e.n_samples for e in exps)
        self.t_max = max(e.n_samples * e.dt for e in exps)


def _line_fit(r: np.ndarray, t: np.ndarray, *, drift: bool) -> tuple[float, float]:
    """Least-squares ``r ~ c0 + c1 t`` (``c1 = 0`` without drift), in closed form."""
    if not drift:
        return float(r.mean()), 0.0
    tm = float(t.mean())
    tc = t - tm
    stt = float(np.dot(tc, tc))
    c1 = float(np.dot(tc, r)) / stt if stt > 0 else 0.0
    return float(r.mean()) - c1 * tm, c1


def _nuisance_fit(prep: _Prepared, xhat_all):
    """Offsets (drifts) given the model by least squares per experiment, and residual SS."""
    offs, drs, ss = [], [], 0.0
    for e in range(len(prep.exps)):
        res = prep.y[e] - xhat_all[e]
        if prep.k_off == 0:
            offs.append(0.0)
            drs.append(0.0)
        else:
            c0, c1 = _line_fit(res, prep.t[e], drift=prep.k_off == 2)
            res = res - c0 - c1 * prep.t[e] if c1 else res - c0
            offs.append(c0)
            drs.append(c1)
        ss += float(np.dot(res, res))
    return offs, drs, ss


def _remove_note(prep: "_Prepared") -> str:
    """Message part warning that mean removal biases the gain for a nonzero-mean input."""
    if prep.offset != "remove":
        return ""
    bad = []
    for e, exp in enumerate(prep.exps):
        su = float(np.std(exp.u))
        if su > 0 and abs(prep.umean[e]) > 0.05 * su:
            bad.append(f"{exp.label}: mean {prep.umean[e]:.3g} = {abs(prep.umean[e]) / su:.2f} std")
    if not bad:
        return ""
    return ("; offset='remove' subtracted a nonzero input mean (" + "; ".join(bad[:3])
            + (" ..." if len(bad) > 3 else "") + "), which biases the gain unless the record "
            "starts in steady state; prefer offset='estimate'")
