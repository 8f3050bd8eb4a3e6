"""Output-error refinement of the lowpass2 model with ``zeta`` fixed (:func:`_oe_lowpass2`).

Started from the SRIVC estimate, :func:`scipy.optimize.least_squares` minimises the
simulation error of the exact discretized model over ``K``, ``wc`` and the output offsets
(drifts), with analytic sensitivities; covariance the sandwich ``(J^T J)^-1 S (J^T J)^-1`` with
``S`` from an autoregressive model of the residuals (:mod:`mmtool.sysid.covariance`; the
white-noise ``sigma^2 (J^T J)^-1`` is kept as ``cov_white``).  Used by
:func:`mmtool.sysid.lowpass2.identify_lowpass2` when ``zeta`` is given.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .covariance import NoiseModel, _noise_gram
from .experiment import Experiment
from .metrics import fit_metrics
from .fractional_delay import lsim_delayed

__all__: list[str] = []  # internal to mmtool.sysid.lowpass2


def _prepared(e: Experiment, offset: str) -> tuple[np.ndarray, np.ndarray]:
    """``(u, y)`` as the fit sees them: sample means removed for ``offset="remove"`` (as SRIVC does)."""
    if offset == "remove":
        return e.u - e.u.mean(), e.y - e.y.mean()
    return e.u, e.y


def _oe_lowpass2(exps: Sequence[Experiment], zeta: float, *, K0: float, wc0: float, res,
                 intersample: str, offset: str, delay: float = 0.0,
                 covariance: str = "ar-sandwich") -> dict[str, Any]:
    """Output-error fit of ``K wc^2/(s^2 + 2 zeta wc s + wc^2)`` (+ offsets, drifts) with ``zeta`` fixed.

    Residuals ``y_i - K g_i(wc) - o_i (- d_i t)`` of every experiment, each simulated from a
    zero initial state and stacked (never concatenated before simulation).  The Jacobian
    uses the exact sensitivity ``d/dwc [wc^2 / D] = (2 wc s^2 + 2 zeta wc^2 s) / D^2``
    simulated under the same intersample rule, i.e. the derivative of the discretized
    simulation itself.  Started from the SRIVC estimate (``res``).  ``delay`` [s]: a known
    input delay (exact under the hold, :mod:`mmtool.sysid.fractional_delay`).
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
            cache["g"] = [lsim_delayed(np.array([w * w]), den, u, e.dt, intersample=intersample, delay=delay)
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
            J[sl, 1] = -x[0] * lsim_delayed(num_s, den2, us[i], exps[i].dt, intersample=intersample,
                                            delay=delay)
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
    Jinv = np.linalg.pinv(Js.T @ Js)
    cov_white = sigma2 * Jinv / np.outer(sc, sc)
    cov, noise = _oe_sandwich(Js, r, idx, Jinv, sc, n_p, covariance)
    if not np.all(np.isfinite(cov)):
        cov = cov_white
    std = {"K": math.sqrt(max(cov[0, 0], 0.0)), "wc": math.sqrt(max(cov[1, 1], 0.0))}
    std_white = {"K": math.sqrt(max(cov_white[0, 0], 0.0)), "wc": math.sqrt(max(cov_white[1, 1], 0.0))}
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
            "resid": [r[idx[i]:idx[i + 1]] for i in range(n_exp)],
            "cov": cov, "cov_white": cov_white, "std_white": std_white, "noise": noise,
            "covariance": covariance}


def _oe_sandwich(Js, r, idx, Jinv, sc, n_p, method):
    """Sandwich ``(J^T J)^-1 S (J^T J)^-1`` with ``S`` from an AR model of each experiment's
    residuals (:mod:`mmtool.sysid.covariance`); ``Js`` the column-scaled Jacobian."""
    S = np.zeros((n_p, n_p))
    orders, ars, s2s, ratios = [], [], [], []
    n_exp = len(idx) - 1
    for i in range(n_exp):
        sl = slice(idx[i], idx[i + 1])
        ri = r[sl]
        Se, D, s2, ratio = _noise_gram([Js[sl, j] for j in range(n_p)], ri,
                                       n_p * ri.size / r.size, method)
        S += Se
        orders.append(D.size - 1)
        ars.append(tuple(float(c) for c in D))
        s2s.append(float(s2))
        ratios.append(float(ratio))
    cov = Jinv @ S @ Jinv
    cov = 0.5 * (cov + cov.T) / np.outer(sc, sc)
    return cov, NoiseModel(tuple(orders), tuple(ars), tuple(s2s), tuple(ratios))
