"""Standard deviations of physical parameters from the SRIVC covariance (delta method).

A physical parameter ``g(theta)`` of the SRIVC coefficients ``theta`` has
``std = sqrt(grad_g^T cov(theta) grad_g)`` to first order; lowpass2 and flexure give the
gradients of their parameter maps.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

__all__: list[str] = []  # internal to the estimators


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


def _cov_matrix(cov: np.ndarray, grads: Mapping[str, np.ndarray], names, extra=None) -> dict:
    """Joint covariance of the physical parameters ``names`` by the delta method,
    ``J cov J^T`` with the rows of ``J`` from ``grads`` (a name without a gradient, e.g. a
    fixed parameter, has a zero row); ``extra`` (matrix over ``names``) is added.  Returns
    ``{"names": tuple, "matrix": tuple of row tuples}`` (:attr:`IdentResult.param_cov`)."""
    p = np.asarray(cov, dtype=float).shape[0]
    J = np.array([np.asarray(grads[n], dtype=float) if n in grads else np.zeros(p) for n in names])
    C = J @ np.asarray(cov, dtype=float) @ J.T
    if extra is not None:
        C = C + np.asarray(extra, dtype=float)
    C = 0.5 * (C + C.T)
    return {"names": tuple(names), "matrix": tuple(tuple(float(v) for v in row) for row in C)}
