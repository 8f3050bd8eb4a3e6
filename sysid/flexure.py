"""Flexure estimator: passive side ``(c s + k) / (m s^2 + c s + k + k_env)``.

``docs/models.md``, ``docs/identification.md``.  Normalised ``(c/m s + k/m) / (s^2 + c/m s + (k + k_env)/m)``: SRIVC
(n = 2, m = 1) with the linear constraint ``a1 = b0`` (the shared ``c/m``).  With
``k_env > 0`` given, ``m = k_env / (a2 - b1)``, ``c = a1 m``, ``k = b1 m``.  In free air
(``k_env = 0``) only ``c/m`` and ``k/m`` are identifiable (``a2 = b1`` is then imposed too)
and the mass must be given.

References
----------
P. C. Young, A. J. Jakeman, "Refined instrumental variable methods of recursive
time-series analysis, Part III: extensions", Int. J. Control 31 (1980) 741-764.
H. Garnier, M. Gilson, P. C. Young, E. Huselstein, "An optimal IV technique for
identifying continuous-time transfer function model of multiple input systems",
Control Eng. Practice 15 (2007) 471-486.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..errors import ConvergenceError, DataError, OptionError
from ..progress import Progress
from .arguments import _choice, _experiments, _name
from .constraint import LinearConstraint
from .delta_method import _cov_matrix, _delta, _srivc_cov
from .excitation_check import _band_warning, check_excitation
from .experiment import Experiment
from .ident_result import IdentResult, Parameter
from .metrics import combine, fit_metrics
from .offsets import OFFSET_MODES
from .plausibility import PLAUSIBLE_MASS, _finite_srivc, _plausibility
from .residuals import residual_analysis
from .simulate import INTERSAMPLE
from .srivc import srivc

__all__ = ["identify_flexure"]

_INF = float("inf")
_TWO_PI = 2.0 * math.pi


def identify_flexure(data: Experiment | Sequence[Experiment], *, k_env: float, mass: float | None = None,
                     k_env_std: float = 0.0, intersample: str = "zoh", offset: str = "estimate",
                     max_iter: int = 50, progress: Progress | None = None) -> IdentResult:
    """Identify the passive side ``(c s + k) / (m s^2 + c s + k + k_env)``.

    The normalised model ``(c/m s + k/m) / (s^2 + c/m s + (k + k_env)/m)`` is fitted by
    SRIVC (n = 2, m = 1) with the linear constraint ``a1 = b0`` (``c/m`` appears in both);
    in free air also ``a2 = b1``.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Active-side position ``u`` [m] -> passive-side position ``y`` [m] (both relative to
        the flange), sample period ``dt`` [s].
    k_env : float
        Environment stiffness during the experiment [N/m], >= 0 (from :func:`identify_stiffness`).
        ``0`` means free air.
    mass : float, optional
        Known moving mass of the passive side incl. payload [kg].  Required in free air.
        With ``k_env > 0`` the mass is *identified* from ``k_env`` (``m = k_env / (a2 - b1)``)
        and a given ``mass`` is only a check: a warning is issued when the two differ by more
        than ``3 std(m) + 5 %`` of ``mass``.
    k_env_std : float
        Standard deviation of ``k_env`` [N/m], propagated into ``m, c, k`` (independent of the fit).
    intersample, offset, max_iter, progress
        As in :func:`identify_lowpass2`.

    Returns
    -------
    IdentResult
        ``params``: ``m`` [kg], ``c`` [N s/m], ``k`` [N/m] (``m`` fixed in free air);
        ``info`` holds the identifiable ratios ``c_over_m`` [1/s] and ``k_over_m`` [1/s^2].

    Raises
    ------
    DataError
        Free air without ``mass``; data not showing ``k_env``; non-exciting input.
    OptionError
        ``k_env < 0``, ``mass <= 0`` or bad option strings.
    """
    _choice(intersample, INTERSAMPLE, "intersample")
    _choice(offset, OFFSET_MODES, "offset")
    if not (isinstance(k_env, (int, float)) and math.isfinite(k_env) and k_env >= 0):
        raise OptionError(f"--k-env: the environment stiffness must be a finite number >= 0 N/m, got {k_env!r}; "
                          f"use 0 for free air or the value from 'mmtool identify stiffness'")
    if mass is not None and not (isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0):
        raise OptionError(f"--mass: the moving mass must be a finite number > 0 kg, got {mass!r}; "
                          f"give payload + passive side, e.g. --mass 1.8")
    if not (math.isfinite(k_env_std) and k_env_std >= 0):
        raise OptionError(f"k_env_std: must be a finite number >= 0 N/m, got {k_env_std!r}")
    exps = _experiments(data, "flexure")
    names = ", ".join(_name(e, i) for i, e in enumerate(exps))
    free_air = k_env == 0
    if free_air and mass is None:
        raise DataError(
            f"identify flexure ({names}): in free air (k_env = 0) only c/m and k/m are identifiable, "
            f"the mass is needed to get m, c, k; give the moving mass with --mass KG (payload + passive side, "
            f"e.g. --mass 1.8) or identify in contact with --k-env N_PER_M")
    n_coef = 2 if free_air else 3
    infos = [check_excitation(e, n_coef, model="flexure", index=i) for i, e in enumerate(exps)]
    if free_air:
        con = LinearConstraint(A=np.array([[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0]]), b=np.zeros(2))
    else:
        con = LinearConstraint(A=np.array([[1.0, 0.0, -1.0, 0.0]]), b=np.zeros(1))
    res = srivc(exps, n=2, m=1, intersample=intersample, offset=offset, constraint=con,
                max_iter=max_iter, progress=progress)
    _finite_srivc(res, "flexure", names)
    a1, a2, b0, b1 = (float(v) for v in res.theta[:4])
    cov = _srivc_cov(res, 4)
    cov_w = np.asarray(res.cov_white, dtype=float)[:4, :4]
    warnings: list[str] = _plausibility(exps, "flexure")
    if not res.converged:
        warnings.append(f"SRIVC did not converge: {res.message}")
    if not (a2 > 0 and b1 > 0):
        raise ConvergenceError(
            f"identify flexure ({names}): the SRIVC estimate ({a1:.4g} s + {b1:.4g}) / (s^2 + {a1:.4g} s + "
            f"{a2:.4g}) is not a stable spring-mass system ({res.message}); check the input/output "
            f"columns, their sign and the sample rate")
    info: dict[str, Any] = {"theta": [a1, a2, b0, b1], "c_over_m": a1, "k_over_m": b1,
                            "srivc_iterations": res.iterations}
    if free_air:
        m = float(mass)
        grads = {"c": np.array([m, 0, 0, 0]), "k": np.array([0, 0, 0, m])}
        std = _delta(cov, grads)
        std_white = {"m": 0.0, **_delta(cov_w, grads)}
        param_cov = _cov_matrix(cov, grads, ("m", "c", "k"))
        params = {
            "m": Parameter("m", m, 0.0, "kg", fixed=True, bounds=(0.0, _INF)),
            "c": Parameter("c", a1 * m, std["c"], "N s/m", bounds=(0.0, _INF)),
            "k": Parameter("k", b1 * m, std["k"], "N/m", bounds=(0.0, _INF)),
        }
        how = f"free air: m = {m:g} kg given, c = (c/m) m, k = (k/m) m"
    else:
        D = a2 - b1
        gD = np.array([0.0, 1.0, 0.0, -1.0])
        std_D = math.sqrt(max(float(gD @ cov @ gD), 0.0))
        if not D > max(3.0 * std_D, 1e-6 * a2):
            raise DataError(
                f"identify flexure ({names}): the identified (k + k_env)/m - k/m = {D:.4g} +- {std_D:.2g} 1/s^2 "
                f"is not significantly > 0: "
                f"the data do not show an environment stiffness of {k_env:g} N/m; was the end-effector in "
                f"contact? For a free-air record use --k-env 0 with --mass KG")
        m = k_env / D
        dm = np.array([0.0, -k_env / D ** 2, 0.0, k_env / D ** 2])
        grads = {"m": dm, "c": np.array([m, 0, 0, 0]) + a1 * dm, "k": np.array([0, 0, 0, m]) + b1 * dm}
        std = _delta(cov, grads)
        std_white = _delta(cov_w, grads)
        vals = np.array([m, a1 * m, b1 * m])  # m, c, k are all proportional to k_env
        param_cov = _cov_matrix(cov, grads, ("m", "c", "k"),
                                extra=np.outer(vals, vals) * (k_env_std / k_env) ** 2 if k_env_std > 0 else None)
        if k_env_std > 0:  # m, c, k are all proportional to k_env
            for name_, val in (("m", m), ("c", a1 * m), ("k", b1 * m)):
                std[name_] = math.hypot(std[name_], val * k_env_std / k_env)
                std_white[name_] = math.hypot(std_white[name_], val * k_env_std / k_env)
        params = {
            "m": Parameter("m", m, std["m"], "kg", bounds=(0.0, _INF)),
            "c": Parameter("c", a1 * m, std["c"], "N s/m", bounds=(0.0, _INF)),
            "k": Parameter("k", b1 * m, std["k"], "N/m", bounds=(0.0, _INF)),
        }
        how = f"in contact: m = k_env / (a2 - b1) with k_env = {k_env:g} N/m"
        if not PLAUSIBLE_MASS[0] <= m <= PLAUSIBLE_MASS[1]:
            warnings.append(f"identified moving mass m = {m:.4g} kg is implausible for an end-effector "
                            f"(outside {PLAUSIBLE_MASS[0]:g}-{PLAUSIBLE_MASS[1]:g} kg): m, c, k scale with the "
                            f"given k_env = {k_env:g} N/m - is it in N/m (not N/mm)?")
        if mass is not None:
            tol = 3.0 * std["m"] + 0.05 * mass
            info["mass_given"] = float(mass)
            info["mass_check"] = "ok" if abs(m - mass) <= tol else "mismatch"
            how += f"; the given mass {mass:g} kg is used as a check only"
            if abs(m - mass) > tol:
                warnings.append(
                    f"identified mass {m:.4g} +- {std['m']:.2g} kg differs from the given --mass {mass:g} kg by "
                    f"more than 3 std + 5 %: check k_env (used: {k_env:g} N/m) or the mass")
    for p in params.values():
        if not p.fixed and p.value < 0:
            warnings.append(f"{p.name} = {p.value:.4g} {p.unit} is negative (non-physical); "
                            f"the data do not support the flexure model - check the recording")
    fn_hz = math.sqrt(a2) / _TWO_PI
    warnings.extend(_band_warning(fn_hz, "natural frequency sqrt((k + k_env)/m)", infos))
    info["fn_hz"] = fn_hz
    info["band_hz"] = [min(i.band_hz[0] for i in infos), max(i.band_hz[1] for i in infos)]
    sims = [res.simulate(e, index=i) for i, e in enumerate(exps)]
    per = tuple(fit_metrics(e.y, x) for e, x in zip(exps, sims))
    return IdentResult(model="flexure", params=params, metrics=combine(per), per_experiment=per,
                       iterations=int(res.iterations), converged=bool(res.converged),
                       message=f"SRIVC (n=2, m=1, a1 = b0{', a2 = b1' if free_air else ''}), "
                               f"{res.iterations} iterations: {res.message}; {how}",
                       intersample=intersample, offset=offset, warnings=tuple(warnings),
                       offsets=tuple(float(o) for o in res.offsets), k_env=float(k_env), method="srivc",
                       info=info, covariance=res.covariance, noise_model=res.noise, std_white=std_white,
                       residuals=residual_analysis([e.u for e in exps], [e.y - x for e, x in zip(exps, sims)]),
                       param_cov=param_cov)
