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
