"""SRIVC: recovery of known CT transfer functions from seeded synthetic data (mmtool.sysid.srivc)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.signal

from mmtool.errors import ConvergenceError, DataError, OptionError
from mmtool.sysid.constraint import LinearConstraint
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.simulate import lsim_ct
from mmtool.sysid.srivc import ls_svf, srivc
from mmtool.sysid.srivc_result import SrivcResult


def chirp(fs: float, T: float, f0_hz: float, f1_hz: float, amp: float = 0.1) -> np.ndarray:
    """Linear sweep with a sin^2 fade in/out (starts and ends at rest)."""
    t = np.arange(int(round(T * fs))) / fs
    return amp * scipy.signal.chirp(t, f0_hz, T, f1_hz) * np.sin(np.pi * t / T) ** 2


def lowpass2(K=1.25, zeta=0.45, fc_hz=26.87):
    wc = 2 * np.pi * fc_hz
    return np.array([K * wc**2]), np.array([1.0, 2 * zeta * wc, wc**2])


def flexure(m=1.8, c=30.0, k=15e3, k_env=40e3):
    return np.array([c, k]) / m, np.array([m, c, k + k_env]) / m


def two_resonances():
    w1, w2, z1, z2 = 2 * np.pi * 30, 2 * np.pi * 80, 0.1, 0.05
    den = np.polymul([1, 2 * z1 * w1, w1**2], [1, 2 * z2 * w2, w2**2])
    num = np.array([2.0 * w2**2, w1**2 * w2**2])
    return num, den


def truth(num, den):
    return np.r_[den[1:], num]


FLEX_CONSTRAINT = LinearConstraint(A=[[1.0, 0.0, -1.0, 0.0]], b=[0.0])  # a_1 = b_0 = c/m

CASES = {
    # id: (num, den, n, m, intersample, constraint, input, fs)
    "lowpass2-zoh": (*lowpass2(), 2, 0, "zoh", None, (4, 5, 100, 0.1), 1000.0),
    "lowpass2-foh": (*lowpass2(), 2, 0, "foh", None, (4, 5, 100, 0.1), 1000.0),
    "flexure-constrained-zoh": (*flexure(), 2, 1, "zoh", FLEX_CONSTRAINT, (4, 5, 100, 1e-3), 1000.0),
    "flexure-constrained-foh": (*flexure(), 2, 1, "foh", FLEX_CONSTRAINT, (4, 5, 100, 1e-3), 1000.0),
    "first-order-zoh": (np.array([60.0]), np.array([1.0, 30.0]), 1, 0, "zoh", None, (4, 1, 50, 0.1), 1000.0),
    "lead-lag-biproper-foh": (np.array([2.0, 30.0]), np.array([1.0, 90.0]), 1, 1, "foh", None, (4, 1, 100, 0.1), 1000.0),
    "fourth-order-zoh": (*two_resonances(), 4, 1, "zoh", None, (8, 2, 200, 0.1), 1000.0),
    "fourth-order-foh": (*two_resonances(), 4, 1, "foh", None, (8, 2, 200, 0.1), 1000.0),
    "fourth-order-zoh-20kHz": (*two_resonances(), 4, 1, "zoh", None, (3, 2, 200, 0.1), 20000.0),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_noise_free_recovery_to_round_off(case):
    num, den, n, m, hold, cons, (T, f0, f1, amp), fs = CASES[case]
    u = chirp(fs, T, f0, f1, amp)
    y = lsim_ct(num, den, u, 1 / fs, intersample=hold)
    res = srivc(Experiment(u, y, 1 / fs, case), n=n, m=m, intersample=hold, constraint=cons)
    rel = np.max(np.abs(res.theta - truth(num, den)) / np.abs(truth(num, den)))
    assert res.converged, res.message
    assert rel < 1e-8, f"{case}: relative error {rel:.2e}"
    assert res.loss < 1e-20 * np.mean(y**2) + 1e-30
    np.testing.assert_allclose(res.simulate(Experiment(u, y, 1 / fs)), y, rtol=0, atol=1e-9 * np.max(np.abs(y)))
    if cons is not None:
        assert abs(res.theta[0] - res.theta[2]) <= 1e-12 * abs(res.theta[0])  # a_1 = b_0 exactly
        # covariance mapped through the constraint: var(a_1 - b_0) = 0
        d = np.array([1.0, 0.0, -1.0, 0.0])
        assert abs(d @ res.cov @ d) <= 1e-10 * res.cov[0, 0]


@pytest.mark.parametrize(
    "data_hold,fit_hold", [("zoh", "zoh"), ("zoh", "foh"), ("foh", "foh"), ("foh", "zoh")],
    ids=["zoh-data-zoh-fit", "zoh-data-foh-fit", "foh-data-foh-fit", "foh-data-zoh-fit"])
def test_intersample_assumption_matters_at_low_rate(data_hold, fit_hold):
    """At fs = 200 Hz (7.4 samples per period of fc = 26.87 Hz) the right hold is exact, the
    wrong one is visibly biased (> 5 % on some coefficient)."""
    fs = 200.0
    num, den = lowpass2()
    u = chirp(fs, 6, 5, 60)
    y = lsim_ct(num, den, u, 1 / fs, intersample=data_hold)
    res = srivc(Experiment(u, y, 1 / fs), n=2, m=0, intersample=fit_hold)
    rel = np.max(np.abs(res.theta / truth(num, den) - 1))
    if data_hold == fit_hold:
        assert rel < 1e-8
    else:
        assert rel > 0.05, f"wrong hold gave only {rel:.2e} bias"


def _coloured_noise_runs(n_seeds: int):
    fs = 1000.0
    num, den = lowpass2()
    th = truth(num, den)
    u = chirp(fs, 4, 5, 100)
    x = lsim_ct(num, den, u, 1 / fs)
    iv, ls = [], []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        v = scipy.signal.lfilter([1.0, 0.5], [1.0, -0.9], rng.standard_normal(x.size))  # ARMA(1,1)
        v *= np.std(x) / np.std(v) * 10 ** (-15 / 20)  # SNR 15 dB
        e = Experiment(u, x + v, 1 / fs, f"seed{seed}")
        r = srivc(e, n=2, m=0)
        assert r.converged, r.message
        iv.append(r.theta / th - 1)
        ls.append(ls_svf(e, n=2, m=0).theta / th - 1)
    return np.array(iv), np.array(ls)


def test_coloured_noise_iv_unbiased_ls_biased():
    """Monte-Carlo, 30 seeds, ARMA(1,1) output noise at 15 dB SNR: the mean SRIVC error is
    within 3 Monte-Carlo standard errors of 0 for every coefficient; the LS-SVF start is
    biased by more than 10 standard errors on the denominator coefficients."""
    n_seeds = 30
    iv, ls = _coloured_noise_runs(n_seeds)
    names = ["a_1", "a_2", "b_0"]
    iv_bias, iv_se = iv.mean(0), iv.std(0, ddof=1) / math.sqrt(n_seeds)
    ls_bias, ls_se = ls.mean(0), ls.std(0, ddof=1) / math.sqrt(n_seeds)
    print("\nrelative bias over 30 seeds (mean +- MC standard error)")
    for i, nm in enumerate(names):
        print(f"  {nm}: SRIVC {iv_bias[i]:+.4f} +- {iv_se[i]:.4f}   LS-SVF {ls_bias[i]:+.4f} +- {ls_se[i]:.4f}")
    assert np.all(np.abs(iv_bias) < 3 * iv_se), (iv_bias, iv_se)
    # the denominator (damping and natural frequency) of plain LS is clearly biased
    assert np.all(np.abs(ls_bias[:2]) > 10 * ls_se[:2]), (ls_bias, ls_se)
    assert np.all(np.abs(ls_bias[:2]) > 5 * np.abs(iv_bias[:2]))


def test_covariance_covers_true_error():
    """White output noise (SNR 20 dB) and an offset: |theta - truth| < 2 std in >= 85 % of
    30 seeds pooled over the coefficients (>= 80 % each), and the offset's std covers too."""
    fs = 1000.0
    num, den = lowpass2()
    th = truth(num, den)
    u = chirp(fs, 4, 5, 100)
    x = lsim_ct(num, den, u, 1 / fs)
    z, zo = [], []
    for seed in range(30):
        rng = np.random.default_rng(100 + seed)
        y = x + 0.1 * np.std(x) * rng.standard_normal(x.size) + 0.02
        r = srivc(Experiment(u, y, 1 / fs), n=2, m=0)
        z.append((r.theta - th) / r.std)
        zo.append((r.offsets[0] - 0.02) / r.offset_std[0])
    hits = np.abs(np.array(z)) < 2
    print(f"\ncoverage |err| < 2 std per coefficient: {hits.mean(0)}, offset: {np.mean(np.abs(zo) < 2):.2f}")
    assert hits.mean() >= 0.85
    assert np.all(hits.mean(0) >= 0.8)
    assert np.mean(np.abs(zo) < 2) >= 0.8
    # and the std is not grossly conservative either
    assert np.all(np.std(np.array(z), axis=0) > 0.6)


def _three_experiments(drift=0.0, hold="zoh"):
    num, den = lowpass2()
    offsets = [0.5, -1.2, 3.0]
    exps = []
    for i, (fs, c) in enumerate(zip([1000.0, 500.0, 2000.0], offsets)):
        u = chirp(fs, 3 + i, 5, 100) + 0.02 * i  # the third input has a nonzero mean
        t = np.arange(u.size) / fs
        y = lsim_ct(num, den, u, 1 / fs, intersample=hold) + c + drift * t
        exps.append(Experiment(u, y, 1 / fs, f"run{i + 1}.csv"))
    return num, den, offsets, exps


@pytest.mark.parametrize("offset,drift,hold", [("estimate", 0.0, "zoh"), ("estimate", 0.0, "foh"),
                                               ("estimate+drift", 0.1, "zoh")],
                         ids=["offsets-zoh", "offsets-foh", "offsets+drift-zoh"])
def test_joint_fit_three_experiments_with_offsets(offset, drift, hold):
    """Different dt (1, 2, 0.5 ms), offsets 25x the signal amplitude: truth and offsets to round-off."""
    num, den, offsets, exps = _three_experiments(drift, hold)
    res = srivc(exps, n=2, m=0, offset=offset, intersample=hold)
    assert res.converged, res.message
    assert np.max(np.abs(res.theta / truth(num, den) - 1)) < 1e-8
    np.testing.assert_allclose(res.offsets, offsets, rtol=1e-9)
    if drift:
        np.testing.assert_allclose(res.drifts, [drift] * 3, rtol=1e-8)
    for i, e in enumerate(exps):
        np.testing.assert_allclose(res.simulate(e), e.y, rtol=0, atol=1e-8)
    assert res.n_samples == sum(e.n_samples for e in exps)


def test_offset_modes_none_and_remove():
    num, den, offsets, exps = _three_experiments()
    # "none" with large offsets is wrong on purpose: it cannot fit
    bad = srivc(exps, n=2, m=0, offset="none", max_iter=10)
    assert np.max(np.abs(bad.theta / truth(num, den) - 1)) > 0.1
    # "remove" subtracts means: reported offsets are the output means, gain close to truth
    rem = srivc(exps, n=2, m=0, offset="remove")
    np.testing.assert_allclose(rem.offsets, [e.y.mean() for e in exps])
    np.testing.assert_allclose(rem.input_means, [e.u.mean() for e in exps])
    assert np.max(np.abs(rem.theta / truth(num, den) - 1)) < 1e-4
    assert "run3.csv: mean 0.04" in rem.message and "prefer offset='estimate'" in rem.message
    assert "run1.csv" not in rem.message
    # zero-offset data: "none" is exact
    clean = [Experiment(e.u, e.y - c, e.dt) for e, c in zip(exps, offsets)]
    ok = srivc(clean, n=2, m=0, offset="none")
    assert np.max(np.abs(ok.theta / truth(num, den) - 1)) < 1e-8
    assert ok.offsets == (0.0, 0.0, 0.0)


def test_joint_fit_is_not_concatenation():
    """Summing normal equations per experiment keeps one transient per experiment: the joint
    fit of two noise-free runs is exact, whereas the concatenated signal (one filter run over
    the seam) is not a valid experiment of the model."""
    num, den = lowpass2()
    fs = 1000.0
    u1, u2 = chirp(fs, 2, 5, 100) + 0.05, chirp(fs, 2, 10, 80) - 0.03
    e1 = Experiment(u1, lsim_ct(num, den, u1, 1 / fs), 1 / fs)
    e2 = Experiment(u2, lsim_ct(num, den, u2, 1 / fs), 1 / fs)
    joint = srivc([e1, e2], n=2, m=0, offset="none")
    assert np.max(np.abs(joint.theta / truth(num, den) - 1)) < 1e-8
    cat = srivc(Experiment(np.r_[u1, u2], np.r_[e1.y, e2.y], 1 / fs), n=2, m=0, offset="none")
    assert np.max(np.abs(cat.theta / truth(num, den) - 1)) > 1e-6


def test_den0_start_and_root_reflection():
    """An unstable den0 is reflected before it is used as a prefilter; the fit still converges."""
    num, den = lowpass2()
    fs = 1000.0
    u = chirp(fs, 4, 5, 100)
    y = lsim_ct(num, den, u, 1 / fs)
    d0 = np.array([1.0, -0.8 * den[1], 1.3 * den[2]])  # right-half-plane poles
    res = srivc(Experiment(u, y, 1 / fs), n=2, m=0, den0=d0)
    assert res.converged
    assert "stabilised by root reflection" in res.message
    assert np.max(np.abs(res.theta / truth(num, den) - 1)) < 1e-8


def test_non_convergence_is_a_result():
    num, den = lowpass2()
    fs = 1000.0
    u = chirp(fs, 4, 5, 100)
    rng = np.random.default_rng(0)
    y = lsim_ct(num, den, u, 1 / fs) + 0.01 * rng.standard_normal(u.size)
    res = srivc(Experiment(u, y, 1 / fs), n=2, m=0, max_iter=2, tol=1e-14)
    assert not res.converged
    assert res.iterations == 2
    assert "did not converge in 2 iterations" in res.message
    assert np.all(np.isfinite(res.theta)) and np.all(np.isfinite(res.cov))


def test_not_exciting_input_raises_data_error():
    fs = 1000.0
    t = np.arange(4000) / fs
    u = np.sin(2 * np.pi * 10 * t)
    y = 1.3 * np.sin(2 * np.pi * 10 * t - 0.4)  # steady state only: one frequency, no transient
    with pytest.raises(DataError, match=r"sine\.csv: .*singular.*not exciting enough.*n=4, m=1"):
        srivc(Experiment(u, y, 1 / fs, "sine.csv"), n=4, m=1)


def test_singular_iteration_raises_convergence_error():
    """Normal equations that become singular during the iterations raise ConvergenceError:
    a numerator fixed to zero by the constraint leaves x_hat = 0, so the instruments vanish."""
    num, den = lowpass2()
    fs = 1000.0
    u = chirp(fs, 4, 5, 100)
    y = lsim_ct(num, den, u, 1 / fs)
    cons = LinearConstraint(A=[[0.0, 0.0, 1.0]], b=[0.0])  # b_0 = 0
    with pytest.raises(ConvergenceError, match=r"SRIVC iteration 1 normal equations are singular.*lower n/m"):
        srivc(Experiment(u, y, 1 / fs, "run.csv"), n=2, m=0, constraint=cons, offset="none")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(intersample="linear"), r"intersample: expected 'zoh'.*got 'linear'"),
        (dict(offset="mean"), r"offset: expected one of .*got 'mean'"),
        (dict(n=0), r"n: denominator order must be >= 1, got 0"),
        (dict(n=2, m=3), r"m: numerator order must satisfy 0 <= m <= n = 2, got 3"),
        (dict(n=2.0), r"n: model order must be an integer, got 2.0"),
        (dict(max_iter=0), r"max_iter: expected an integer >= 1, got 0"),
        (dict(tol=0.0), r"tol: expected a relative tolerance in \(0, 1\), got 0.0"),
        (dict(lambda_svf=-5.0), r"lambda_svf: expected a finite SVF pole > 0 rad/s, got -5.0"),
        (dict(den0=[1.0, 2.0]), r"den0: expected 3 finite coefficients"),
        (dict(constraint=LinearConstraint(A=[[1.0, 0.0]], b=[0.0])), r"constraint: A must have n\+m\+1 = 3 columns"),
        (dict(constraint=LinearConstraint(A=[[1, 0, 0], [2, 0, 0]], b=[0, 0])), r"linearly dependent"),
        (dict(constraint="a1=b0"), r"constraint: expected a LinearConstraint"),
    ],
    ids=["intersample", "offset", "n-zero", "m-gt-n", "n-float", "max-iter", "tol", "lambda", "den0",
         "constraint-shape", "constraint-rank", "constraint-type"],
)
def test_bad_options(kwargs, match):
    fs = 1000.0
    num, den = lowpass2()
    u = chirp(fs, 1, 5, 100)
    e = Experiment(u, lsim_ct(num, den, u, 1 / fs), 1 / fs)
    args = dict(n=2, m=0)
    args.update(kwargs)
    with pytest.raises(OptionError, match=match):
        srivc(e, **args)


@pytest.mark.parametrize(
    "u,y,dt,match",
    [
        (np.ones(10), np.ones(9), 0.1, r"run\.csv: input u has 10 samples but output y has 9"),
        (np.r_[1.0, np.nan, 2.0], np.ones(3), 0.1, r"run\.csv: input u has 1 non-finite samples \(first at index 1"),
        (np.ones(10), np.ones(10), 0.0, r"run\.csv: sample period dt must be a finite number > 0 s, got 0.0"),
        (np.ones((5, 2)), np.ones(5), 0.1, r"run\.csv: input u must be 1-D"),
    ],
    ids=["length", "nan", "dt", "2d"],
)
def test_bad_experiment(u, y, dt, match):
    with pytest.raises(DataError, match=match):
        Experiment(u, y, dt, "run.csv")


def test_constant_input_is_data_error():
    e = Experiment(np.ones(100), np.arange(100.0), 1e-3, "flat.csv")
    with pytest.raises(DataError, match=r"flat\.csv: input u is constant"):
        srivc(e, n=2, m=0)


def test_result_interfaces_and_no_mutation():
    fs = 1000.0
    num, den = lowpass2()
    u = chirp(fs, 2, 5, 100)
    y = lsim_ct(num, den, u, 1 / fs) + 0.1
    u_keep, y_keep = u.copy(), y.copy()
    calls = []
    res = srivc(Experiment(u, y, 1 / fs), n=2, m=0, progress=lambda s, d, t: calls.append((s, d, t)))
    np.testing.assert_array_equal(u, u_keep)
    np.testing.assert_array_equal(y, y_keep)
    assert isinstance(res, SrivcResult) and calls and calls[-1][0] == "srivc"
    with pytest.raises(AttributeError):
        res.iterations = 3  # frozen
    d = json.loads(json.dumps(res.to_dict()))
    assert d["converged"] is True and d["n"] == 2 and len(d["theta"]) == 3
    G = res.tf()
    np.testing.assert_allclose(G.num[0][0], num, rtol=1e-9)
    np.testing.assert_allclose(G.den[0][0], den, rtol=1e-9)
    # a new experiment (not fitted): its offset is fitted given the model
    u2 = chirp(fs, 1, 10, 50)
    new = Experiment(u2, lsim_ct(num, den, u2, 1 / fs) - 0.7, 1 / fs)
    np.testing.assert_allclose(res.simulate(new), new.y, atol=1e-9)
    assert res.stable


def test_ls_svf_given_lambda_and_bandwidth_default():
    fs = 1000.0
    num, den = lowpass2()
    u = chirp(fs, 4, 5, 100)
    e = Experiment(u, lsim_ct(num, den, u, 1 / fs, intersample="foh"), 1 / fs)
    auto = ls_svf(e, n=2, m=0, intersample="foh")
    given = ls_svf(e, n=2, m=0, intersample="foh", lambda_svf=300.0)
    assert auto.method == "ls-svf" and auto.iterations == 0
    assert 2 * np.pi * 5 < auto.lambda_svf < 2 * np.pi * 200
    assert given.lambda_svf == 300.0
    for r in (auto, given):  # a decent start, not round-off (the SVF relation is approximate)
        assert np.max(np.abs(r.theta / truth(num, den) - 1)) < 0.05


def test_ls_svf_respects_constraint():
    fs = 1000.0
    num, den = flexure()
    u = chirp(fs, 4, 5, 100, 1e-3)
    e = Experiment(u, lsim_ct(num, den, u, 1 / fs) + 1e-4, 1 / fs)
    r = ls_svf(e, n=2, m=1, constraint=FLEX_CONSTRAINT)
    assert abs(r.theta[0] - r.theta[2]) <= 1e-12 * abs(r.theta[0])
    assert np.max(np.abs(r.theta / truth(num, den) - 1)) < 0.05


def test_two_constraints_with_nonzero_right_hand_side():
    """Flexure with known mass: a_1 = b_0 and a_2 - b_1 = k_env/m (inhomogeneous), noisy data;
    the constraints hold exactly and the free parameters stay close to the truth."""
    m_, k_env = 1.8, 40e3
    num, den = flexure(m=m_, k_env=k_env)
    fs = 1000.0
    u = chirp(fs, 4, 5, 100, 1e-3)
    rng = np.random.default_rng(7)
    x = lsim_ct(num, den, u, 1 / fs)
    y = x + 0.05 * np.std(x) * rng.standard_normal(x.size)
    cons = LinearConstraint(A=[[1, 0, -1, 0], [0, 1, 0, -1]], b=[0.0, k_env / m_])
    r = srivc(Experiment(u, y, 1 / fs), n=2, m=1, constraint=cons)
    assert r.converged
    np.testing.assert_allclose(cons.A @ r.theta, cons.b, rtol=0, atol=1e-9 * k_env / m_)
    assert np.all(np.abs(r.theta - truth(num, den)) < 4 * r.std + 1e-12)
    # 2 free parameters: the covariance has rank 2
    assert np.linalg.matrix_rank(r.cov, tol=1e-9 * np.max(np.abs(r.cov))) == 2


def _random_system(rng):
    n = int(rng.integers(1, 5))
    m = int(rng.integers(0, n + 1))
    poles = []
    while len(poles) < n:
        w = 2 * np.pi * rng.uniform(2, 60)
        if n - len(poles) >= 2 and rng.random() < 0.6:
            z = rng.uniform(0.1, 0.9)
            poles += [complex(-z * w, w * np.sqrt(1 - z * z)), complex(-z * w, -w * np.sqrt(1 - z * z))]
        else:
            poles.append(-w)
    den = np.real(np.poly(poles))
    pz = np.atleast_1d(np.real(np.poly(-2 * np.pi * rng.uniform(1, 80, size=m))))
    return n, m, pz * den[-1] / pz[-1] * rng.uniform(0.5, 2), den


def test_random_systems_noise_free():
    """20 seeded random stable systems (n = 1..4, m <= n, poles 2-60 Hz, zeros 1-80 Hz), zoh
    and foh, with an offset: every fit converges and is accurate to round-off, i.e. to
    max(1e-8, 10 eps cond) where cond is the reported condition of the normal equations."""
    rng = np.random.default_rng(42)
    fs = 1000.0
    u = chirp(fs, 6, 0.5, 150) + 0.3 * np.sin(2 * np.pi * 0.2 * np.arange(6000) / fs)
    for i in range(20):
        n, m, num, den = _random_system(rng)
        hold = ("zoh", "foh")[i % 2]
        y = lsim_ct(num, den, u, 1 / fs, intersample=hold) + rng.normal()
        r = srivc(Experiment(u, y, 1 / fs, f"random{i}"), n=n, m=m, intersample=hold)
        err = np.max(np.abs(r.theta / truth(num, den) - 1))
        assert r.converged, (i, r.message)
        assert err < max(1e-8, 10 * np.finfo(float).eps * r.condition), (i, n, m, err, r.condition)


@pytest.mark.parametrize("offset", ["none", "estimate"])
def test_integrating_system(offset):
    """Velocity -> position 2/s and a low-pass times an integrator (a_n = 0): recovered to
    round-off in frequency-normalised terms (the pole at the origin is not pushed away by the
    stabilisation of the prefilter); a pole on the wrong side within round-off is named so."""
    fs = 1000.0
    u = chirp(fs, 4, 2, 100)
    lp_num, lp_den = lowpass2()
    for num, den in [(np.array([2.0]), np.array([1.0, 0.0])), (lp_num, np.r_[lp_den, 0.0])]:
        n = den.size - 1
        y = lsim_ct(num, den, u, 1 / fs) + (0.2 if offset == "estimate" else 0.0)
        r = srivc(Experiment(u, y, 1 / fs), n=n, m=0, offset=offset)
        ws = 2 * np.pi * 26.87
        scale = np.r_[ws ** np.arange(1, n + 1), ws**n]
        assert r.converged
        assert np.max(np.abs(r.theta - truth(num, den)) / scale) < 1e-9
        if np.max(np.roots(r.den).real) >= 0:
            assert "on the imaginary axis within round-off" in r.message
        else:
            assert "denominator is unstable" not in r.message


def test_normal_equation_signs_equal_negated_columns_to_the_bit():
    """`_blocks` with column signs gives exactly the blocks of the negated copies it avoids."""
    from mmtool.sysid.normal_equations import _blocks

    rng = np.random.default_rng(3)
    N = 3001
    y = [rng.standard_normal(N) for _ in range(3)]
    x = [rng.standard_normal(N) for _ in range(3)]
    u = [rng.standard_normal(N) for _ in range(2)]
    target = rng.standard_normal(N)
    sign = [-1.0] * 3 + [1.0] * 3
    ref = _blocks([-c for c in x] + u + [None], [-c for c in y] + u + [None], target, N)
    new = _blocks(x + u + [None], y + u + [None], target, N, sign)
    for r, n in zip(ref, new):
        assert np.array_equal(r, n)
