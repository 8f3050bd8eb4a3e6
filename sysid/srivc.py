"""Refined instrumental-variable identification of continuous-time transfer functions (SRIVC).

Model (one input, one output, per experiment ``e``)::

    y_e(t_k) = B(p)/A(p) u_e(t_k) + offset_e (+ drift_e t_k) + noise,
    A(s) = s^n + a_1 s^(n-1) + ... + a_n   (monic),   B(s) = b_0 s^m + ... + b_m,
    theta = [a_1 .. a_n, b_0 .. b_m],

with the CT system at rest at the start of every experiment.

Algorithm (Young & Jakeman 1980, "Refined instrumental variable methods of recursive
time-series analysis, Part III: extensions", Int. J. Control 31; Garnier, Gilson, Young &
Huselstein 2007, "An optimal IV technique for identifying continuous-time transfer function
model of multiple input systems", Control Eng. Practice 15; Garnier & Wang (eds.) 2008,
*Identification of Continuous-time Models from Sampled Data*, Springer, ch. 4):

1. Start: least squares with the state-variable filter ``1/(s + lambda)^n`` (LS-SVF),
   ``lambda`` from the data bandwidth (rms frequency of the output) or given.
2. Iterate: with the current ``A_hat`` prefilter ``u``, ``y`` and the auxiliary-model output
   ``x_hat = B_hat/A_hat u`` by ``s^k / A_hat(s)``, ``k = 0..n``; regressor
   ``phi = [-y_f^(n-1) .. -y_f, u_f^(m) .. u_f, 1, (t)]``, instrument ``zeta`` the same with
   ``x_f`` in place of ``y_f``; solve ``sum zeta phi^T psi = sum zeta y_f^(n)`` (summed over the
   experiments, each filtered from its own zero initial state); stop when the relative
   parameter change is below ``tol``.  An unstable ``A_hat`` is stabilised by reflecting its
   right-half-plane roots before it is used as a filter.

Stopping rule: ``converged=True`` when the relative change of the frequency-normalised
parameters (``s = w s~``, ``w`` the SVF pole, i.e. the data bandwidth) falls below ``tol``, or when it is below the
round-off floor ``max(1e-8, eps cond)`` (``cond`` of the scaled normal equations) and has
stopped decreasing for three iterations (the message says so and names the floor).
Otherwise ``converged=False`` after ``max_iter`` iterations, with a message.

How the sampled signals are filtered (the exact discretisation, and why ``y`` is filtered
with the input's intersample assumption) is explained in :mod:`mmtool.sysid.prefilter`; the
four offset treatments (``offset=``) in :mod:`mmtool.sysid.offsets`.  The data come as
:class:`~mmtool.sysid.experiment.Experiment` objects, constraints as
:class:`~mmtool.sysid.constraint.LinearConstraint`, the result is a
:class:`~mmtool.sysid.srivc_result.SrivcResult`.

Covariance
----------
``cov`` is the sandwich ``R^-1 S R^-T`` of the IV normal equations with ``S`` from an
autoregressive model of the simulation residuals ``y - x_hat - offset`` of each experiment
(:mod:`mmtool.sysid.covariance`; honest under coloured noise).  ``cov_white`` keeps the
optimal-IV covariance for white output noise, ``sigma2 Z (Z^T [sum zeta zeta^T] Z)^-1 Z^T``
(``Z`` a basis of the null space of the equality constraints, identity without them),
``sigma2`` the variance of the simulation residuals with ``n_samples - n_free`` degrees of
freedom; with coloured noise it is optimistic by a factor 2-3.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ..errors import ConvergenceError, DataError, OptionError
from ..progress import report
from ..lti.blas import single_blas_thread
from .constraint import LinearConstraint, _constraint_basis
from .fractional_delay import check_delay, delayed_bank, lsim_delayed
from .covariance import COVARIANCE_METHODS, NoiseModel, _noise_gram, _sandwich
from .experiment import Experiment, _fingerprint
from .normal_equations import _accumulate, _blocks, _solve
from .offsets import _check_offset, _nuisance_fit, _Prepared, _remove_note
from .prefilter import _filter_bank, _rms_frequency, _stabilize
from .simulate import apply_bank, check_intersample, lsim_ct
from .srivc_result import SrivcResult

__all__ = ["srivc", "ls_svf"]


# ----------------------------------------------------------------------------- helpers
def _check_order(n, m) -> tuple[int, int]:
    for nm, v in (("n", n), ("m", m)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise OptionError(f"{nm}: model order must be an integer, got {v!r}")
    n, m = int(n), int(m)
    if n < 1:
        raise OptionError(f"n: denominator order must be >= 1, got {n}")
    if not (0 <= m <= n):
        raise OptionError(f"m: numerator order must satisfy 0 <= m <= n = {n}, got {m}; "
                          f"a CT model must be proper")
    return n, m


def _experiments(data) -> list[Experiment]:
    if isinstance(data, Experiment):
        exps = [data]
    elif isinstance(data, (list, tuple)):
        exps = list(data)
    else:
        raise DataError(f"data: expected an Experiment or a sequence of them, got {type(data).__name__}")
    if not exps:
        raise DataError("data: no experiments given; pass at least one Experiment")
    for i, e in enumerate(exps):
        if not isinstance(e, Experiment):
            raise DataError(f"data[{i}]: expected an Experiment, got {type(e).__name__}")
    return exps


def _freq_scale(theta: np.ndarray, n: int, m: int, ws: float) -> np.ndarray:
    """Frequency-normalised parameters (``s = ws s~``) for scale-free change measures."""
    a = theta[:n] / ws ** np.arange(1, n + 1)
    b = theta[n:] / ws ** (n - m + np.arange(m + 1))
    return np.concatenate([a, b])


def _stability_note(den: np.ndarray, w_data: float) -> str:
    """Message part for a denominator with roots not strictly in the left half plane
    (``w_data`` [rad/s] a frequency scale of the data, e.g. the SVF pole)."""
    r = np.roots(den)
    worst = r[np.argmax(r.real)]
    scale = max(float(np.max(np.abs(r))), w_data if math.isfinite(w_data) else 0.0, 1e-300)
    if worst.real <= 1e-8 * scale:
        return (f"; the estimate has a pole at {worst.real:.2g} rad/s, i.e. on the imaginary axis "
                f"within round-off (an integrator or an undamped mode)")
    return f"; the estimated denominator is unstable (pole with real part {worst.real:.3g} rad/s)"


def _names(exps) -> str:
    labels = [e.label for e in exps]
    if len(labels) > 3:
        return ", ".join(labels[:3]) + f" (+{len(labels) - 3} more)"
    return ", ".join(labels)


def _excitation_hint(n: int, m: int) -> str:
    return (f"the input is not exciting enough for a model of order n={n}, m={m} (it needs at "
            f"least {math.ceil((n + m + 1) / 2)} distinct frequencies, e.g. a chirp over the "
            f"bandwidth), or the output does not respond to it; use a richer excitation or a "
            f"lower order")


def _input_bank(bank, den: np.ndarray, dt: float, intersample: str, delay: float):
    """The prefilter bank for the input: ``bank`` itself, or with the input delayed by ``delay``
    [s] (exact under the hold, :mod:`mmtool.sysid.fractional_delay`); ``y`` keeps ``bank``."""
    return bank if delay == 0.0 else delayed_bank(den, dt, intersample, delay)


# ----------------------------------------------------------------------------- LS-SVF start
def _ls_svf_start(prep: _Prepared, n: int, m: int, lam: float, intersample: str, cons_theta,
                  names: str, *, auto: bool, delay: float = 0.0):
    """LS-SVF start; with an automatic ``lambda`` a singular start is retried with ``lambda``
    4x, 1/4x and 16x before the DataError (a badly placed SVF pole is not the data's fault).
    Returns ``(theta, cov_unit, lam_used)``."""
    try:
        return (*_ls_svf_core(prep, n, m, lam, intersample, cons_theta, names, delay), lam)
    except DataError as first:
        if not auto:
            raise
        dtmin = min(e.dt for e in prep.exps)
        for f in (4.0, 0.25, 16.0):
            lam2 = lam * f
            if lam2 >= math.pi / dtmin:
                continue
            try:
                return (*_ls_svf_core(prep, n, m, lam2, intersample, cons_theta, names, delay), lam2)
            except DataError:
                continue
        raise first


def _ls_svf_core(prep: _Prepared, n: int, m: int, lam: float, intersample: str, cons_theta,
                 names: str, delay: float = 0.0):
    p = n + m + 1
    # nuisance regressors in the start: [s^k/L]_d step (k=0..n) and for drift also [1/L]_d ramp
    k_start = {"estimate": n + 1, "estimate+drift": n + 2}.get(prep.offset, 0)
    Lden = np.real(np.poly(-lam * np.ones(n)))
    blocks = []
    for e, exp in enumerate(prep.exps):
        bank = _filter_bank(Lden, exp.dt, intersample)
        # y is a sampled smooth signal: in the start it is interpolated linearly (foh), the
        # better approximation; the iterations then use the exact-fixed-point filtering.
        ybank = bank if intersample == "foh" else _filter_bank(Lden, exp.dt, "foh")
        yf = apply_bank(ybank, prep.y[e])
        uf = apply_bank(_input_bank(bank, Lden, exp.dt, intersample, delay), prep.u[e], range(m + 1))
        cols = [yf[k] for k in range(n - 1, -1, -1)] + [uf[k] for k in range(m, -1, -1)]
        if k_start:
            one = np.ones(exp.n_samples)
            cols += apply_bank(bank, one)
            if k_start == n + 2:
                cols.append(bank[0].apply(prep.t[e]))
        sign = [-1.0] * n + [1.0] * (len(cols) - n)  # the regressors -y_f^(k), without negated copies
        blocks.append(_blocks(cols, cols, yf[n], exp.n_samples, sign))
    R, r, Pm, sq = _accumulate(blocks, p, k_start, len(prep.exps))
    cons = None
    if cons_theta is not None:
        Af = np.zeros((cons_theta[0].shape[0], R.shape[0]))
        Af[:, :p] = cons_theta[0][:, :p]
        cons = (Af, cons_theta[1])
    scale = np.sqrt(np.where(sq > 0, sq, 1.0))
    psi, cov_unit, _ = _solve(R, r, Pm, cons, scale, what="least-squares (SVF start)", names=names,
                           hint=_excitation_hint(n, m), exc=DataError)
    return psi[:p], cov_unit[:p, :p]


# ----------------------------------------------------------------------------- SRIVC pass
def _srivc_pass(prep: _Prepared, theta: np.ndarray, n: int, m: int, intersample: str,
                nuis: np.ndarray | None = None, *, need_solve: bool = True, delay: float = 0.0,
                instruments: list | None = None):
    """One pass with the prefilter from ``theta``: per-experiment normal-equation blocks.

    ``nuis`` (shape (n_exp, k_off)) holds the current offset (and drift) estimates; they are
    subtracted from ``y`` before filtering, so the nuisance columns estimate *increments*.  The
    nuisance regressor ``1`` (``t``) is exact only at the fixed point, and working with
    increments makes its error second order (much faster convergence with large offsets).
    A list ``instruments`` receives each experiment's instrument columns (for the covariance).
    """
    den = np.r_[1.0, theta[:n]]
    bnum = theta[n:]
    fden, _ = _stabilize(den, prep.t_max)
    blocks = []
    xhat_all = []
    for e, exp in enumerate(prep.exps):
        bank = _filter_bank(fden, exp.dt, intersample)
        uf = apply_bank(_input_bank(bank, fden, exp.dt, intersample, delay), prep.u[e], range(m + 1))
        # auxiliary model output x_hat = B/A_f u = sum_j b_j [s^(m-j)/A_f] u
        xhat = np.zeros(exp.n_samples)
        for j in range(m + 1):
            xhat += bnum[j] * uf[m - j]
        xhat_all.append(xhat)
        if not need_solve:
            continue
        yw = prep.y[e]
        if nuis is not None and prep.k_off:
            yw = yw - nuis[e, 0]
            if prep.k_off == 2:
                yw = yw - nuis[e, 1] * prep.t[e]
        yf = apply_bank(bank, yw)
        xf = apply_bank(bank, xhat, range(n))
        ucols = [uf[k] for k in range(m, -1, -1)]
        extra = []
        if prep.k_off >= 1:
            extra.append(None)  # the constant 1
        if prep.k_off == 2:
            extra.append(prep.t[e])
        # phi = [-y_f^(n-1) .. -y_f, u_f.., 1, (t)], zeta the same with x_f: the signs are
        # applied to the inner products (exact), not to copies of the columns
        pcols = [yf[k] for k in range(n - 1, -1, -1)] + ucols + extra
        zcols = [xf[k] for k in range(n - 1, -1, -1)] + ucols + extra
        sign = [-1.0] * n + [1.0] * (len(zcols) - n)
        blocks.append(_blocks(zcols, pcols, yf[n], exp.n_samples, sign))
        if instruments is not None:
            instruments.append([-c for c in zcols[:n]] + zcols[n:])
    return blocks, xhat_all, not np.array_equal(fden, den)


def _validate_common(data, n, m, intersample, offset, constraint, lambda_svf):
    n, m = _check_order(n, m)
    intersample = check_intersample(intersample)
    offset = _check_offset(offset)
    exps = _experiments(data)
    if constraint is not None and not isinstance(constraint, LinearConstraint):
        raise OptionError(f"constraint: expected a LinearConstraint or None, got {type(constraint).__name__}")
    prep = _Prepared(exps, offset)
    p = n + m + 1
    n_nuis = prep.k_off * len(exps)
    n_free = p + n_nuis - (0 if constraint is None else constraint.A.shape[0])
    if prep.N <= n_free + 1:
        raise DataError(f"{_names(exps)}: {prep.N} samples in total for {n_free} free parameters; "
                        f"record more samples")
    for e, exp in enumerate(exps):
        if exp.n_samples < n + m + 2:
            raise DataError(f"{exp.label}: only {exp.n_samples} samples for a model with "
                            f"{n + m + 1} parameters; record a longer experiment")
        if not np.any(prep.u[e] != prep.u[e][0]):
            raise DataError(f"{exp.label}: input u is constant ({prep.u[e][0]:g}); it excites "
                            f"nothing - use a chirp or another broadband input")
        if not np.any(prep.y[e] != prep.y[e][0]):
            raise DataError(f"{exp.label}: output y is constant ({prep.y[e][0]:g}); check the "
                            f"output column and the sensor")
    cons = _constraint_basis(constraint, p, p, "constraint")
    if lambda_svf is None:
        lam = _rms_frequency(prep.y, prep.u, exps)
    else:
        if isinstance(lambda_svf, bool) or not isinstance(lambda_svf, (int, float, np.floating)) \
                or not math.isfinite(lambda_svf) or lambda_svf <= 0:
            raise OptionError(f"lambda_svf: expected a finite SVF pole > 0 rad/s, got {lambda_svf!r}")
        lam = float(lambda_svf)
    return n, m, intersample, offset, exps, prep, cons, lam


def _make_result(prep, exps, theta, cov_theta, nuis_std, offs, drs, sigma2, loss, iters, converged,
                 message, intersample, offset, method, lam, n, m, condition=float("nan"), delay=0.0):
    k = len(exps)
    if offset == "remove":
        offs_rep = tuple(prep.ymean)
    else:
        offs_rep = tuple(float(o) for o in offs)
    ostd = tuple(float(s) for s in nuis_std[0]) if nuis_std else (0.0,) * k
    dstd = tuple(float(s) for s in nuis_std[1]) if nuis_std and offset == "estimate+drift" else ()
    return SrivcResult(
        num=np.array(theta[n:], dtype=float), den=np.r_[1.0, theta[:n]], theta=np.array(theta),
        cov=cov_theta, sigma2=float(sigma2), offsets=offs_rep, iterations=int(iters),
        converged=bool(converged), message=message, loss=float(loss), n_samples=int(prep.N),
        offset_std=ostd, drifts=tuple(float(d) for d in drs) if offset == "estimate+drift" else (),
        drift_std=dstd, input_means=tuple(prep.umean), intersample=intersample, offset=offset,
        method=method, lambda_svf=float(lam), n=n, m=m, condition=float(condition), delay=float(delay),
        _fingerprints=tuple(_fingerprint(e) for e in exps))


# ----------------------------------------------------------------------------- public API
@single_blas_thread
def ls_svf(data: Experiment | Sequence[Experiment], *, n: int, m: int, intersample: str = "zoh",
           constraint: LinearConstraint | None = None, offset: str = "estimate",
           lambda_svf: float | None = None) -> SrivcResult:
    """Least squares with the state-variable filter ``1/(s + lambda)^n`` (the SRIVC start).

    Parameters are those of :func:`srivc`.  Plain least squares is biased with noisy output
    data (the filtered equation error is coloured and correlated with the regressor); it is
    exposed for comparison and as the start of :func:`srivc`.  Its ``cov`` is the textbook LS
    formula ``sigma_eq^2 (sum phi phi^T)^-1`` with the equation-error variance, which assumes
    a white equation error and is therefore only indicative.  Offsets are fitted by least
    squares given the model; ``offset_std`` is zero.
    """
    n, m, intersample, offset, exps, prep, cons, lam = _validate_common(
        data, n, m, intersample, offset, constraint, lambda_svf)
    names = _names(exps)
    theta, cov_unit, lam = _ls_svf_start(prep, n, m, lam, intersample, cons, names,
                                         auto=lambda_svf is None)
    den = np.r_[1.0, theta[:n]]
    # model output and nuisance given the model
    xh = [lsim_ct(theta[n:], den, prep.u[e], ex.dt, intersample=intersample) for e, ex in enumerate(exps)]
    offs, drs, ss = _nuisance_fit(prep, xh)
    n_free = n + m + 1 - (0 if constraint is None else constraint.A.shape[0]) + prep.k_off * len(exps)
    sigma2 = ss / max(prep.N - n_free, 1)
    # equation-error variance for the indicative LS covariance
    cov = cov_unit * sigma2
    stable = bool(np.all(np.roots(den).real < 0))
    msg = f"LS-SVF estimate (lambda = {lam:.4g} rad/s), no IV iterations"
    if not stable:
        msg += _stability_note(den, lam)
    msg += _remove_note(prep)
    return _make_result(prep, exps, theta, cov, None, offs, drs, sigma2, ss / prep.N, 0, True, msg,
                        intersample, offset, "ls-svf", lam, n, m)


@single_blas_thread
def srivc(data: Experiment | Sequence[Experiment], *, n: int, m: int, intersample: str = "zoh",
          constraint: LinearConstraint | None = None, offset: str = "estimate",
          den0: np.ndarray | None = None, max_iter: int = 50, tol: float = 1e-10,
          lambda_svf: float | None = None, progress=None, delay: float = 0.0,
          covariance: str = "ar-sandwich") -> SrivcResult:
    """Identify ``B(s)/A(s)`` from sampled data with the simplified refined IV method (SRIVC).

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        One or several experiments (fitted jointly by summing normal equations; each is
        filtered from its own zero initial state; the sample periods may differ).
    n, m : int, keyword-only
        Orders of ``A`` (monic, degree n >= 1) and ``B`` (degree m, 0 <= m <= n).
    intersample : {"zoh", "foh"}
        Input behaviour between samples (it also fixes how ``y`` is filtered, see
        :mod:`mmtool.sysid.prefilter`).
    constraint : LinearConstraint, optional
        ``A @ theta = b`` on ``theta = [a_1..a_n, b_0..b_m]``, imposed exactly (null space).
    offset : {"estimate", "estimate+drift", "remove", "none"}
        Offset treatment per experiment (:mod:`mmtool.sysid.offsets`).
    den0 : array_like, optional
        Initial denominator ``[1, a_1, .., a_n]`` (normalised to monic); the numerator start is
        then its IV/LS solution.  Default: the LS-SVF start.
    max_iter : int
        Maximum number of SRIVC iterations (>= 1).
    tol : float
        Stop when the relative change of the frequency-normalised parameters is below ``tol``.
    lambda_svf : float, optional
        SVF pole of the LS start [rad/s]; default the rms frequency of the output.
    progress : callable, optional
        ``progress(stage, done, total)``.
    delay : float
        Known input delay [s] >= 0, shared by the experiments: the model is
        ``B(s)/A(s) e^(-delay s)``, simulated exactly under the hold (whole and fractional
        samples, :mod:`mmtool.sysid.fractional_delay`); 0 (default) is the plain model.
        Estimating it: :func:`mmtool.sysid.delay.srivc_delay`.
    covariance : {"ar-sandwich", "white"}
        ``cov``: the sandwich with an autoregressive noise model per experiment, honest
        under coloured noise (default), or the classical white-noise IV formula
        (:mod:`mmtool.sysid.covariance`).  ``cov_white`` always holds the latter.

    Returns
    -------
    SrivcResult
        ``converged=False`` with a message when ``max_iter`` is reached (not an exception).

    Raises
    ------
    OptionError
        Invalid option (message echoes the value).
    DataError
        Unusable data, or normal equations of the start singular (input not exciting enough).
    ConvergenceError
        Normal equations singular during the iterations.

    Examples
    --------
    >>> import numpy as np
    >>> from mmtool.sysid.experiment import Experiment
    >>> from mmtool.sysid.simulate import lsim_ct
    >>> wc = 2 * np.pi * 26.87
    >>> num, den = [1.25 * wc**2], [1.0, 2 * 0.45 * wc, wc**2]
    >>> t = np.arange(4000) / 1000.0
    >>> u = 0.1 * np.sin(2 * np.pi * (5 * t + 11.875 * t**2)) * np.sin(np.pi * t / 4) ** 2
    >>> y = lsim_ct(num, den, u, 1e-3) + 0.3          # zoh data with an offset
    >>> res = srivc(Experiment(u, y, 1e-3, "run1"), n=2, m=0)
    >>> bool(res.converged), bool(np.allclose(res.den, den, rtol=1e-9)), round(res.offsets[0], 9)
    (True, True, 0.3)
    """
    n, m, intersample, offset, exps, prep, cons, lam = _validate_common(
        data, n, m, intersample, offset, constraint, lambda_svf)
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise OptionError(f"max_iter: expected an integer >= 1, got {max_iter!r}")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or not (0 < tol < 1):
        raise OptionError(f"tol: expected a relative tolerance in (0, 1), got {tol!r}")
    delay = check_delay(delay)
    if covariance not in COVARIANCE_METHODS:
        raise OptionError(f"covariance: expected one of {', '.join(map(repr, COVARIANCE_METHODS))}, "
                          f"got {covariance!r}")
    names = _names(exps)
    p = n + m + 1
    P = p + prep.k_off * len(exps)
    cons_full = None
    if constraint is not None:
        cons_full = _constraint_basis(constraint, p, P, "constraint")
    hint_iter = ("the auxiliary model degenerated during the iterations (order too high for "
                 "the data, or a near pole-zero cancellation); lower n/m, "
                 + ("try another den0" if den0 is not None else "give den0") + ", or use a richer input")

    report(progress, "srivc", 0, max_iter)
    if den0 is not None:
        d0 = np.atleast_1d(np.array(den0, dtype=float))
        if d0.ndim != 1 or d0.size != n + 1 or not np.all(np.isfinite(d0)) or d0[0] == 0:
            raise OptionError(f"den0: expected {n + 1} finite coefficients [1, a_1..a_{n}] with a "
                              f"nonzero leading one, got {den0!r}")
        d0 = d0 / d0[0]
        # numerator start: solve the IV equations with B free and A fixed at den0 (one pass)
        theta = np.r_[d0[1:], np.zeros(m + 1)]
        fden, _ = _stabilize(np.r_[1.0, theta[:n]], prep.t_max)
        blocks = []
        for e, exp in enumerate(exps):
            bank = _input_bank(_filter_bank(fden, exp.dt, intersample), fden, exp.dt, intersample, delay)
            ucols = (apply_bank(bank, prep.u[e], range(m, -1, -1))
                     + ([None] if prep.k_off >= 1 else [])
                     + ([prep.t[e]] if prep.k_off == 2 else []))
            blocks.append(_blocks(ucols, ucols, prep.y[e], exp.n_samples))
        # B-only LS (output error given A): psi = [b; nuisance]
        Pb = m + 1 + prep.k_off * len(exps)
        R, r, Pm, sq = _accumulate(blocks, m + 1, prep.k_off, len(exps))
        scale = np.sqrt(np.where(sq > 0, sq, 1.0))
        consb = None
        if constraint is not None:
            # substitute the fixed a's into the constraint
            Ab = np.zeros((constraint.A.shape[0], Pb))
            Ab[:, :m + 1] = constraint.A[:, n:]
            bb = constraint.b - constraint.A[:, :n] @ theta[:n]
            keep = np.linalg.norm(Ab, axis=1) > 0
            consb = (Ab[keep], bb[keep]) if np.any(keep) else None
        psi_b, _, _ = _solve(R, r, Pm, consb, scale, what="numerator start (den0)", names=names,
                          hint=_excitation_hint(n, m), exc=DataError)
        theta[n:] = psi_b[:m + 1]
    else:
        theta, _, lam = _ls_svf_start(prep, n, m, lam, intersample, cons, names,
                                      auto=lambda_svf is None, delay=delay)

    ws = lam  # frequency scale of the change measure: the data bandwidth (SVF pole)
    converged = False
    iters = 0
    change = float("inf")
    history: list[float] = []
    reflected_any = False
    cov_unit = None
    message = ""
    nuis = np.zeros((len(exps), prep.k_off))
    if prep.k_off:
        _, xh0, _ = _srivc_pass(prep, theta, n, m, intersample, need_solve=False, delay=delay)
        o0, d0_, _ = _nuisance_fit(prep, xh0)
        nuis[:, 0] = o0
        if prep.k_off == 2:
            nuis[:, 1] = d0_
    for it in range(1, int(max_iter) + 1):
        blocks, _, reflected = _srivc_pass(prep, theta, n, m, intersample, nuis, delay=delay)
        reflected_any |= reflected
        R, r, Pm, sq = _accumulate(blocks, p, prep.k_off, len(exps))
        scale = np.sqrt(np.where(sq > 0, sq, 1.0))
        psi, cov_unit, rcond_it = _solve(R, r, Pm, cons_full, scale, what=f"SRIVC iteration {it}", names=names,
                               hint=hint_iter, exc=ConvergenceError)
        new = psi[:p]
        if prep.k_off:
            nuis = nuis + psi[p:].reshape(len(exps), prep.k_off)
        if not np.all(np.isfinite(new)):
            raise ConvergenceError(f"{names}: SRIVC iteration {it} produced non-finite parameters; "
                                   f"{hint_iter}")
        a_old = _freq_scale(theta, n, m, ws)
        a_new = _freq_scale(new, n, m, ws)
        change = float(np.linalg.norm(a_new - a_old) / max(np.linalg.norm(a_new), 1e-300))
        theta = new
        iters = it
        history.append(change)
        report(progress, "srivc", it, max_iter)
        if change < tol:
            converged = True
            message = f"converged in {it} iterations (relative change {change:.1e} < tol {tol:.0e})"
            break
        # round-off floor: small changes that no longer decrease; the floor grows with the
        # condition number of the normal equations (round-off in the filtered signals is
        # amplified by it)
        floor = max(1e-8, np.finfo(float).eps / max(rcond_it, 1e-300))
        if it >= 4 and change < floor and min(history[-4:-1]) <= change:
            converged = True
            message = (f"converged in {it} iterations at the round-off level (relative change "
                       f"{change:.1e} stopped decreasing above tol {tol:.0e}")
            if floor > 1e-8:
                message += (f"; the normal equations are ill-conditioned (condition "
                            f"{1 / rcond_it:.1e}), so round-off limits the relative accuracy to "
                            f"about {floor:.0e}")
            message += ")"
            break
    if not converged:
        message = (f"did not converge in {iters} iterations (last relative parameter change "
                   f"{change:.1e} > tol {tol:.0e}); increase max_iter, check the orders n={n}, m={m} "
                   f"and the excitation")
        if rcond_it < 1e-9:
            message += (f" (the normal equations are ill-conditioned, condition {1 / rcond_it:.1e}: "
                        f"round-off alone moves the parameters; a lower order or a wider input band "
                        f"helps)")
    if reflected_any:
        message += "; unstable iterates were stabilised by root reflection"
    message += _remove_note(prep)

    # final auxiliary model, offsets, residual variance, covariance at the final estimate
    instruments: list = []
    blocks, xhat_all, reflected = _srivc_pass(prep, theta, n, m, intersample, nuis, delay=delay,
                                              instruments=instruments)
    R, r, Pm, sq = _accumulate(blocks, p, prep.k_off, len(exps))
    scale = np.sqrt(np.where(sq > 0, sq, 1.0))
    try:
        _, cov_unit, _ = _solve(R, r, Pm, cons_full, scale, what="final covariance", names=names,
                             hint=hint_iter, exc=ConvergenceError)
    except ConvergenceError:
        cov_unit = np.full((P, P), np.nan)
    den = np.r_[1.0, theta[:n]]
    stable = bool(np.all(np.roots(den).real < 0))
    if stable:
        xh = xhat_all
    else:
        # x_hat above used the reflected filter; simulate the estimated model itself instead
        xh = [lsim_delayed(theta[n:], den, prep.u[e], ex.dt, intersample=intersample, delay=delay)
              for e, ex in enumerate(exps)]
        message += _stability_note(den, lam)
    offs, drs, ss = _nuisance_fit(prep, xh)
    n_free = P - (0 if constraint is None else constraint.A.shape[0])
    sigma2 = ss / max(prep.N - n_free, 1)
    cov_white = cov_unit * sigma2
    cov, noise = _iv_covariance(prep, xh, offs, drs, instruments, R, cons_full, scale, p, n_free,
                                covariance)
    if not np.all(np.isfinite(cov)):
        cov = cov_white
    nuis_std = None
    if prep.k_off:
        d = np.sqrt(np.clip(np.diag(cov)[p:], 0.0, None)).reshape(len(exps), prep.k_off)
        nuis_std = (d[:, 0], d[:, 1] if prep.k_off == 2 else None)
    report(progress, "srivc", iters, iters)
    res = _make_result(prep, exps, theta, cov[:p, :p], nuis_std, offs, drs, sigma2, ss / prep.N,
                       iters, converged, message, intersample, offset, "srivc", lam, n, m,
                       1.0 / rcond_it if rcond_it > 0 else float("inf"), delay=delay)
    return dataclasses.replace(res, covariance=covariance, noise=noise,
                               cov_white=np.array(cov_white[:p, :p]))


def _residuals(prep: _Prepared, xh, offs, drs) -> list[np.ndarray]:
    """Simulation residuals ``y - x_hat - offset (- drift t)`` per experiment."""
    out = []
    for e in range(len(prep.exps)):
        v = prep.y[e] - xh[e]
        if prep.k_off:
            v = v - offs[e]
            if prep.k_off == 2:
                v = v - drs[e] * prep.t[e]
        out.append(v)
    return out


def _iv_covariance(prep, xh, offs, drs, instruments, R, cons_full, scale, p, n_free, method):
    """Sandwich covariance of ``psi`` and the noise model (:mod:`mmtool.sysid.covariance`)."""
    k = prep.k_off
    P = R.shape[0]
    Smat = np.zeros((P, P))
    orders, ars, s2s, ratios = [], [], [], []
    for e, v in enumerate(_residuals(prep, xh, offs, drs)):
        idx = np.r_[np.arange(p), p + k * e + np.arange(k)].astype(int)
        Se, D, s2, ratio = _noise_gram(instruments[e], v, n_free * v.size / prep.N, method)
        Smat[np.ix_(idx, idx)] += Se
        orders.append(D.size - 1)
        ars.append(tuple(float(c) for c in D))
        s2s.append(float(s2))
        ratios.append(float(ratio))
    cov = _sandwich(R, Smat, cons_full, scale)
    return cov, NoiseModel(tuple(orders), tuple(ars), tuple(s2s), tuple(ratios))
