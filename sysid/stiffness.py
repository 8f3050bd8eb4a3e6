"""Stiffness estimator: environment stiffness by regression ``F = k_env x + F0``.

``docs/models.md``, ``docs/identification.md``.  Least squares on the contact part of a probing record, with an
errors-in-variables check (noise levels from the high-frequency residual, attenuation of
the slope, Deming regression).

References
----------
W. A. Fuller, "Measurement Error Models", Wiley, 1987 (attenuation, Deming regression).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..errors import DataError, OptionError
from .ident_result import IdentResult, Parameter
from .metrics import fit_metrics
from .plausibility import PLAUSIBLE_CONTACT_SPAN_MAX, _check_magnitude

__all__ = ["identify_stiffness"]

_INF = float("inf")


def _hf_noise_std(v: np.ndarray) -> float:
    """Noise level from the high-frequency residual: ``rms(second difference) / sqrt(6)``.

    For white noise of variance ``s^2`` the second difference has variance ``6 s^2``; the
    smooth part of a slow probing motion contributes little, so this is an upper estimate.
    """
    if v.size < 3:
        return float("nan")
    d2 = v[2:] - 2.0 * v[1:-1] + v[:-2]
    return float(np.sqrt(np.mean(d2 * d2) / 6.0))


def identify_stiffness(force: np.ndarray, position: np.ndarray, *, name: str = "",
                       threshold: float | None = None, min_samples: int = 10) -> IdentResult:
    """Environment stiffness by least squares ``F = k_env x + F0`` on the contact part.

    Parameters
    ----------
    force : array_like, shape (N,)
        Measured contact force [N], >= 0 pushing (+x toward the environment).
    position : array_like, shape (N,)
        End-effector position along the axis [m].
    name : str
        Name of the record for messages (e.g. ``"probe_p01.csv (force 'F', position 'x')"``).
    threshold : float, optional
        Contact threshold [N]: samples with ``F > threshold`` are used.  Default:
        ``F_free + max(5 sigma_F, 0.05 (F_max - F_free))`` with ``F_free`` the 5th percentile
        of ``F`` (the free-air level), ``F_max`` the 99.5th percentile and ``sigma_F`` the
        force noise from its high-frequency residual.  The value used is in ``info``.
    min_samples : int
        Minimum number of contact samples.

    Returns
    -------
    IdentResult
        ``params``: ``k_env`` [N/m], ``F0`` [N] with OLS standard errors (they assume white,
        independent force noise; a low-pass filtered force sensor makes them optimistic).
        ``metrics``: fit of ``F`` over the contact samples.  ``info``: threshold, contact
        samples, noise estimates, attenuation ``sigma_x^2 / var(x)``, and the Deming
        (errors-in-variables) slope.  A warning is issued when the position noise would
        bias the OLS slope by more than 1 % (attenuation: ``E[k_OLS] ~ k (1 - sigma_x^2 / var(x))``).

    Raises
    ------
    DataError
        Unequal lengths, non-finite samples, too few contact samples, no position spread,
        or a non-positive slope (sign convention).
    """
    where = name or "stiffness record"
    F = _samples(force, "force", where)
    x = _samples(position, "position", where)
    if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) or min_samples < 3:
        raise OptionError(f"min_samples: must be an integer >= 3 (a line through noisy points), got {min_samples!r}")
    if F.size != x.size:
        raise DataError(f"{where}: force has {F.size} samples but position has {x.size}; give columns "
                        f"of one recording")
    for what, v in (("force", F), ("position", x)):
        bad = ~np.isfinite(v)
        if bad.any():
            raise DataError(f"{where}: {what} has {int(bad.sum())} non-finite value(s) (first at sample "
                            f"{int(np.argmax(bad))}); remove or interpolate them")
        _check_magnitude(v, f"{where}: the {what}")
    if F.size < min_samples:
        raise DataError(f"{where}: only {F.size} samples, need at least {min_samples}; record longer")
    sigma_F_all = _hf_noise_std(F)
    if threshold is None:
        f_free, f_max = np.percentile(F, [5.0, 99.5])
        threshold = float(f_free + max(5.0 * sigma_F_all, 0.05 * (f_max - f_free)))
        how = (f"F > {threshold:.4g} N (5th percentile {f_free:.4g} N + max(5 sigma_F, 5 % of the range "
               f"to {f_max:.4g} N))")
    else:
        if not math.isfinite(threshold):
            raise OptionError(f"threshold: must be a finite force in N, got {threshold!r}")
        threshold = float(threshold)
        how = f"F > {threshold:.4g} N (given)"
    mask = F > threshold
    n = int(mask.sum())
    if n < min_samples:
        raise DataError(f"{where}: only {n} samples with {how.split(' (')[0]}, need at least {min_samples}; "
                        f"push further into contact or lower the threshold")
    Fc, xc = F[mask], x[mask]
    xm, Fm = float(xc.mean()), float(Fc.mean())
    dx, dF = xc - xm, Fc - Fm
    Sxx, Sxy, Syy = float(dx @ dx), float(dx @ dF), float(dF @ dF)
    if Sxx <= (1e-12 * max(1.0, abs(xm))) ** 2 * n:
        raise DataError(f"{where}: the position does not vary in contact (spread {math.sqrt(Sxx / n):.3g} m); "
                        f"move the probe into the surface while recording")
    k = Sxy / Sxx
    F0 = Fm - k * xm
    r = dF - k * dx
    sigma2 = float(r @ r) / max(n - 2, 1)
    std_k = math.sqrt(sigma2 / Sxx)
    std_F0 = math.sqrt(sigma2 * (1.0 / n + xm * xm / Sxx))
    if not k > 0:
        raise DataError(f"{where}: the force does not increase with the position in contact "
                        f"(slope {k:.4g} N/m); check the sign convention (+x toward the environment, "
                        f"F >= 0 pushing) and the force/position columns")
    # errors in variables: noise levels from the high-frequency residual of the contact part
    runs = _runs(mask)
    sx = _pooled_hf(x, runs)
    sF = _pooled_hf(F, runs)
    var_x = Sxx / n
    att = sx * sx / var_x if var_x > 0 else float("nan")
    k_deming = _deming(Sxx, Sxy, Syy, sF, sx)
    warnings: list[str] = []
    span = float(np.ptp(xc))
    if span > PLAUSIBLE_CONTACT_SPAN_MAX:
        warnings.append(f"{where}: the position spans {span:.4g} m in contact, implausible for a probe "
                        f"(> {PLAUSIBLE_CONTACT_SPAN_MAX:g} m): if the position is in mm, convert it to m - "
                        f"k_env is then off by 1000")
    if att > 0.01:
        warnings.append(
            f"position noise (sigma_x ~ {sx:.3g} m from its high-frequency residual) is {100 * att:.2g} % of "
            f"the position variance in contact: least squares underestimates k_env by about {100 * att:.2g} % "
            f"(errors in variables); Deming regression gives k_env ~ {k_deming:.6g} N/m - probe over a "
            f"larger range or filter the position")
    per = (fit_metrics(Fc, k * xc + F0),)
    params = {"k_env": Parameter("k_env", k, std_k, "N/m", bounds=(0.0, _INF)),
              "F0": Parameter("F0", F0, std_F0, "N")}
    info = {"threshold": threshold, "contact_rule": how, "n_contact": n, "n_total": int(F.size),
            "sigma_x": sx, "sigma_F": sF, "attenuation": att, "k_env_deming": k_deming}
    return IdentResult(model="stiffness", params=params, metrics=per[0], per_experiment=per,
                       iterations=1, converged=True,
                       message=f"least squares F = k_env x + F0 on {n} of {F.size} samples with {how}",
                       intersample="none", offset="estimate", warnings=tuple(warnings),
                       offsets=(F0,), method="ols", info=info,
                       param_cov={"names": ("k_env", "F0"),
                                  "matrix": ((std_k ** 2, -xm * sigma2 / Sxx), (-xm * sigma2 / Sxx, std_F0 ** 2))})


def _samples(v: Any, what: str, where: str) -> np.ndarray:
    """``v`` as a 1-D float64 array (a column or row vector is one signal); DataError otherwise."""
    a = np.asarray(v)
    if a.dtype.kind == "c":
        raise DataError(f"{where}: {what} is complex; give the real measured signal")
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as e:
        raise DataError(f"{where}: {what} must be numeric samples, got {type(v).__name__} ({e}); "
                        f"pass a 1-D array of floats") from None
    if a.ndim != 1 and not (a.ndim == 2 and 1 in a.shape):
        raise DataError(f"{where}: {what} must be one signal (1-D), got shape {a.shape}; pass one column")
    return a.ravel()


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _pooled_hf(v: np.ndarray, runs: Sequence[tuple[int, int]]) -> float:
    """High-frequency noise std pooled over the contiguous contact runs."""
    ss, cnt = 0.0, 0
    for a, b in runs:
        if b - a >= 3:
            seg = v[a:b]
            d2 = seg[2:] - 2.0 * seg[1:-1] + seg[:-2]
            ss += float(d2 @ d2)
            cnt += d2.size
    return math.sqrt(ss / (6.0 * cnt)) if cnt else float("nan")


def _deming(Sxx: float, Sxy: float, Syy: float, sF: float, sx: float) -> float:
    """Deming slope with error-variance ratio ``delta = sF^2 / sx^2`` (Fuller 1987, sec. 1.3)."""
    if not (math.isfinite(sF) and math.isfinite(sx)) or sx <= 0 or Sxy == 0:
        return Sxy / Sxx
    delta = (sF / sx) ** 2
    a = Syy - delta * Sxx
    return (a + math.sqrt(a * a + 4.0 * delta * Sxy * Sxy)) / (2.0 * Sxy)
