"""Lowpass2 estimator: ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)`` (macro, micro active side).

``docs/models.md``, ``docs/identification.md``.  With ``zeta`` free: SRIVC (n = 2, m = 0), ``theta = [a1, a2, b0]``
and ``wc = sqrt(a2)``, ``zeta = a1 / (2 wc)``, ``K = b0 / a2``; standard deviations by the
delta method from the SRIVC covariance.  With ``zeta`` fixed (the paper fixes
``zeta_M = 1``: ``a1^2 = 4 zeta^2 a2`` is a *nonlinear* constraint, outside the
linear-constraint IV regression) the SRIVC estimate starts the output-error refinement of
:mod:`mmtool.sysid.output_error`.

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
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ConvergenceError, OptionError
from ..progress import Progress, report
from .arguments import _choice, _experiments, _name
from .delay import check_delay_option, srivc_delay
from .delta_method import _cov_matrix, _delta, _srivc_cov
from .excitation_check import _band_warning, check_excitation
from .experiment import Experiment
from .ident_result import IdentResult, Parameter
from .metrics import combine, fit_metrics
from .offsets import OFFSET_MODES
from .output_error import _oe_lowpass2
from .plausibility import _finite_srivc, _plausibility
from .residuals import residual_analysis
from .simulate import INTERSAMPLE
from .srivc import srivc

__all__ = ["identify_lowpass2"]

_INF = float("inf")
_TWO_PI = 2.0 * math.pi


def identify_lowpass2(data: Experiment | Sequence[Experiment], *, zeta: float | None = None,
                      intersample: str = "zoh", offset: str = "estimate",
                      max_iter: int = 50, progress: Progress | None = None,
                      delay: float | str | None = None, max_delay: float | None = None) -> IdentResult:
    """Identify ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)`` from one or several experiments.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Commanded velocity ``u`` [m/s] and measured velocity ``y`` [m/s] (any
        consistent units: ``K`` is ``y/u``), sample period ``dt`` [s].  Several
        experiments (positions, repetitions) are fitted jointly with one offset each.
    zeta : float, optional
        Fix the damping ratio [-] (the paper uses 1 for the macro); default: estimate it.
    intersample : {"zoh", "foh"}
        Intersample behaviour of the input (zoh for a held command).
    offset : {"estimate", "estimate+drift", "remove", "none"}
        Output offsets per experiment: estimated jointly (plus a linear drift), sample means
        of ``u`` and ``y`` removed beforehand, or assumed 0 (see :mod:`mmtool.sysid.offsets`).
    max_iter : int
        Maximum SRIVC iterations.
    progress : callable, optional
        ``progress(stage, done, total)``.
    delay : None, float or "auto"
        Input delay of the model ``... e^(-delay s)``: None or 0 (none, the plain fit), a known
        delay [s], or ``"auto"``: estimated jointly with the SRIVC fit, one delay for all
        experiments (:mod:`mmtool.sysid.delay`; ``docs/identification.md``).
    max_delay : float, optional
        Upper end of the delay search [s] for ``delay="auto"``; default
        ``min(0.1 s, 10 % of the shortest record)``.

    Returns
    -------
    IdentResult
        ``params``: ``K`` [-], ``zeta`` [-] (``fixed`` if given), ``wc`` [rad/s], ``fc_hz`` [Hz],
        and with a delay ``delay_s`` [s] (``fixed`` if given; with ``"auto"`` its std from the
        Gauss-Newton Jacobian, and the std of ``K``, ``zeta``, ``wc`` then include the delay's
        uncertainty).  The metrics are those of the delayed model.
        With ``zeta`` free the standard deviations come from the SRIVC covariance by the
        delta method; with ``zeta`` fixed from the output-error Jacobian.  Both are sandwich
        covariances with an autoregressive model of the residuals, honest under coloured
        noise (:mod:`mmtool.sysid.covariance`; ``std_white`` keeps the white-noise values).
        ``residuals``: the residual tests (:mod:`mmtool.sysid.residuals`).

    Raises
    ------
    DataError
        An input does not excite the model (names the experiment), bad samples.
    OptionError
        Bad ``zeta``, ``intersample`` or ``offset``.
    ConvergenceError
        The SRIVC estimate is not a stable second-order low-pass (``a1, a2 <= 0``), or the
        delay search finds no minimum inside ``0 .. max_delay``.
    """
    _choice(intersample, INTERSAMPLE, "intersample")
    _choice(offset, OFFSET_MODES, "offset")
    if zeta is not None and not (isinstance(zeta, (int, float)) and math.isfinite(zeta) and 0 < zeta <= 100):
        raise OptionError(f"--zeta: the damping ratio must be <= 100 (beyond, the poles are 4e4 apart: not a "
                          f"second-order loop) and a finite number > 0, got {zeta!r}; omit it to estimate zeta")
    delay = check_delay_option(delay, "delay")
    exps = _experiments(data, "lowpass2")
    infos = [check_excitation(e, 3, model="lowpass2", index=i) for i, e in enumerate(exps)]
    est = None
    if delay == "auto":
        est = srivc_delay(exps, n=2, m=0, intersample=intersample, offset=offset, max_delay=max_delay,
                          max_iter=max_iter, progress=progress)
        res = est.res
    elif delay is not None:
        res = srivc(exps, n=2, m=0, intersample=intersample, offset=offset, max_iter=max_iter,
                    progress=progress, delay=delay)
    else:
        res = srivc(exps, n=2, m=0, intersample=intersample, offset=offset, max_iter=max_iter,
                    progress=progress)
    names = ", ".join(_name(e, i) for i, e in enumerate(exps))
    _finite_srivc(res, "lowpass2", names)
    a1, a2, b0 = (float(v) for v in res.theta[:3])
    if not (a2 > 0 and (a1 > 0 or zeta is not None)):
        raise ConvergenceError(
            f"identify lowpass2 ({names}): the SRIVC estimate s^2 + {a1:.4g} s + {a2:.4g} is not a stable "
            f"second-order low-pass ({res.message}); check the input/output columns, their sign and "
            f"the sample rate")
    warnings: list[str] = _plausibility(exps, "lowpass2")
    if not res.converged:
        warnings.append(f"SRIVC did not converge: {res.message}")
    wc0 = math.sqrt(a2)
    if zeta is None:
        # with an estimated delay: the Gauss-Newton covariance of [a1, a2, b0] with the delay free
        cov = _srivc_cov(res, 3) if est is None else est.cov[:3, :3]
        zeta_hat = a1 / (2.0 * wc0)
        K = b0 / a2
        grads = {
            "K": np.array([0.0, -b0 / a2 ** 2, 1.0 / a2]),
            "zeta": np.array([1.0 / (2.0 * wc0), -a1 / (4.0 * a2 ** 1.5), 0.0]),
            "wc": np.array([0.0, 0.5 / wc0, 0.0]),
        }
        std = _delta(cov, grads)
        params = _lowpass2_params(K, zeta_hat, wc0, std, zeta_fixed=False)
        # joint covariance: K, zeta, wc, fc_hz (and the delay, from the Gauss-Newton covariance
        # of [a1, a2, b0, tau] when it was estimated)
        jg = {**grads, "fc_hz": grads["wc"] / _TWO_PI}
        if est is None:
            param_cov = _cov_matrix(cov, jg, ("K", "zeta", "wc", "fc_hz"))
        else:
            full = np.asarray(est.cov, dtype=float)
            jg = {k: np.concatenate([g, np.zeros(full.shape[0] - 3)]) for k, g in jg.items()}
            jg["delay_s"] = np.eye(full.shape[0])[-1]
            param_cov = _cov_matrix(full, jg, ("K", "zeta", "wc", "fc_hz", "delay_s"))
        std_white = _with_fc(_delta(res.cov_white[:3, :3], grads))
        sims = [res.simulate(e, index=i) for i, e in enumerate(exps)]
        per = tuple(fit_metrics(e.y, x) for e, x in zip(exps, sims))
        resid = [e.y - x for e, x in zip(exps, sims)]
        noise = res.noise
        offsets = tuple(float(o) for o in res.offsets)
        iterations, converged, method = res.iterations, bool(res.converged), "srivc"
        message = (f"SRIVC (n=2, m=0), {res.iterations} iterations: {res.message}")
        info: dict[str, Any] = {"theta": [a1, a2, b0], "srivc_iterations": res.iterations}
    else:
        report(progress, "output-error refinement", 0, None)
        oe = _oe_lowpass2(exps, float(zeta), K0=b0 / a2, wc0=wc0, res=res,
                          intersample=intersample, offset=offset, delay=res.delay)
        report(progress, "output-error refinement", 1, 1)
        params = _lowpass2_params(oe["K"], float(zeta), oe["wc"], oe["std"], zeta_fixed=True)
        # joint covariance of the output-error estimate [K, wc] (zeta fixed: a zero row)
        param_cov = _cov_matrix(np.asarray(oe["cov"], dtype=float)[:2, :2],
                                {"K": np.array([1.0, 0.0]), "wc": np.array([0.0, 1.0]),
                                 "fc_hz": np.array([0.0, 1.0 / _TWO_PI])}, ("K", "zeta", "wc", "fc_hz"))
        per = oe["per"]
        resid = oe["resid"]
        noise = oe["noise"]
        std_white = _with_fc({"K": oe["std_white"]["K"], "zeta": 0.0, "wc": oe["std_white"]["wc"]})
        offsets = oe["offsets"]
        iterations = res.iterations + oe["nfev"]
        converged, method = oe["success"], "srivc+oe"
        message = (f"SRIVC start ({res.iterations} iterations, zeta free = {a1 / (2 * wc0):.4g}), "
                   f"output-error refinement with zeta fixed at {zeta:g} ({oe['nfev']} evaluations): "
                   f"{oe['message']}")
        if params["wc"].at_bound:
            warnings.append("wc ended on its lower bound: the data do not determine the cut-off frequency")
        info = {"theta": [a1, a2, b0], "srivc_iterations": res.iterations, "oe_nfev": oe["nfev"],
                "zeta_free": a1 / (2.0 * wc0)}
    if delay is not None:
        params["delay_s"] = _delay_param(res.delay, est)
        info["delay"] = (est.to_dict() if est is not None else
                         {"delay_s": res.delay, "fixed": True, "dt": max(e.dt for e in exps)})
        message += (f"; input delay {res.delay:.6g} s given" if est is None else
                    f"; input delay {est.delay * 1e3:.4g} +/- {est.std * 1e3:.2g} ms estimated "
                    f"(search over 0 .. {est.max_delay:g} s, {est.evaluations} SRIVC runs)")
        if "delay_s" not in param_cov["names"]:  # fixed, or held by the output-error refinement
            var = params["delay_s"].std ** 2
            n_p = len(param_cov["names"])
            param_cov = {"names": param_cov["names"] + ("delay_s",),
                         "matrix": tuple(row + (0.0,) for row in param_cov["matrix"])
                         + ((0.0,) * n_p + (var,),)}
        if est is not None and params["delay_s"].at_bound:
            warnings.append("the input delay ended on 0 (its lower bound): the data show no delay")
    if params["K"].value < 0:
        warnings.append(f"K = {params['K'].value:.4g} is negative: the output moves against the input; "
                        f"check the sign convention and the input/output columns")
    warnings.extend(_band_warning(params["fc_hz"].value, "fc_hz", infos))
    info["band_hz"] = [min(i.band_hz[0] for i in infos), max(i.band_hz[1] for i in infos)]
    return IdentResult(model="lowpass2", params=params, metrics=combine(per), per_experiment=per,
                       iterations=int(iterations), converged=bool(converged), message=message,
                       intersample=intersample, offset=offset, warnings=tuple(warnings),
                       offsets=offsets, method=method, info=info,
                       covariance=res.covariance, noise_model=noise, std_white=std_white,
                       residuals=residual_analysis([e.u for e in exps], resid), param_cov=param_cov)


def _with_fc(std: Mapping[str, float]) -> dict[str, float]:
    return {**std, "fc_hz": std["wc"] / _TWO_PI}


def _delay_param(tau: float, est) -> Parameter:
    if est is None:
        return Parameter("delay_s", tau, 0.0, "s", fixed=True, bounds=(0.0, _INF))
    return Parameter("delay_s", est.delay, est.std, "s", bounds=(0.0, est.max_delay))


def _lowpass2_params(K: float, zeta: float, wc: float, std: Mapping[str, float], *,
                     zeta_fixed: bool) -> dict[str, Parameter]:
    return {
        "K": Parameter("K", K, std["K"], ""),
        "zeta": Parameter("zeta", zeta, 0.0 if zeta_fixed else std["zeta"], "", fixed=zeta_fixed,
                          bounds=(0.0, _INF)),
        "wc": Parameter("wc", wc, std["wc"], "rad/s", bounds=(0.0, _INF)),
        "fc_hz": Parameter("fc_hz", wc / _TWO_PI, std["wc"] / _TWO_PI, "Hz", bounds=(0.0, _INF)),
    }
