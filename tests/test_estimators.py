"""Tests of the physical-parameter estimators (lowpass2, flexure, stiffness).

Known parameters are recovered from seeded synthetic data: to round-off without noise,
within their reported standard deviations with noise (few seeds, but enough to fail
if the std were wrong by a factor of two).
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmtool.errors import DataError, OptionError
from mmtool.io import to_jsonable
from mmtool.models import Environment, Flexure, LowPass2
from mmtool.sysid.excitation_check import check_excitation
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.flexure import identify_flexure
from mmtool.sysid.ident_result import IdentResult, Parameter
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.simulate import lsim_ct
from mmtool.sysid.stiffness import identify_stiffness

TWO_PI = 2 * math.pi


def chirp(f0, f1, duration, dt, amplitude=0.1):
    """Linear sine sweep f0 -> f1 [Hz] with zero start (a held velocity command)."""
    t = np.arange(int(round(duration / dt))) * dt
    return amplitude * np.sin(TWO_PI * (f0 * t + 0.5 * (f1 - f0) / duration * t * t))


def lowpass_data(K, zeta, fc_hz, u, dt, *, intersample="zoh", offset=0.0, noise=0.0, seed=0, name="run"):
    w = TWO_PI * fc_hz
    y = lsim_ct([K * w * w], [1.0, 2 * zeta * w, w * w], u, dt, intersample=intersample) + offset
    if noise:
        y = y + noise * np.random.default_rng(seed).standard_normal(y.size)
    return Experiment(u, y, dt, name)


def flexure_data(m, c, k, k_env, u, dt, *, offset=0.0, noise=0.0, seed=0, name="flex"):
    y = lsim_ct([c, k], [m, c, k + k_env], u, dt) + offset
    if noise:
        y = y + noise * np.random.default_rng(seed).standard_normal(y.size)
    return Experiment(u, y, dt, name)


# --------------------------------------------------------------------------- lowpass2

@pytest.mark.parametrize("intersample", ["zoh", "foh"])
@pytest.mark.parametrize("offset", ["estimate", "none"])
def test_lowpass2_zeta_free_noise_free_round_off(intersample, offset):
    dt = 1e-3
    u = chirp(5, 100, 4.0, dt)
    off = 0.013 if offset == "estimate" else 0.0
    exp = lowpass_data(1.29, 0.45, 26.87, u, dt, intersample=intersample, offset=off)
    r = identify_lowpass2(exp, intersample=intersample, offset=offset)
    assert r.converged and r.method == "srivc"
    assert r.value("K") == pytest.approx(1.29, rel=1e-10)
    assert r.value("zeta") == pytest.approx(0.45, rel=1e-10)
    assert r.value("fc_hz") == pytest.approx(26.87, rel=1e-10)
    assert r.value("wc") == pytest.approx(TWO_PI * 26.87, rel=1e-10)
    assert r.offsets[0] == pytest.approx(off, abs=1e-12)
    assert r.metrics.fit_percent > 100 - 1e-6
    assert not r.params["zeta"].fixed
    assert r.intersample == intersample and r.offset == offset


@pytest.mark.parametrize("intersample", ["zoh", "foh"])
def test_lowpass2_zeta_fixed_one_noise_free_round_off(intersample):
    """The paper fixes zeta_M = 1 (nonlinear constraint -> output-error refinement)."""
    dt = 1e-3
    u = chirp(1, 20, 8.0, dt)
    exp = lowpass_data(1.25, 1.0, 3.20, u, dt, intersample=intersample, offset=-0.02)
    r = identify_lowpass2(exp, zeta=1.0, intersample=intersample)
    assert r.converged and r.method == "srivc+oe"
    assert r.value("K") == pytest.approx(1.25, rel=1e-10)
    assert r.value("fc_hz") == pytest.approx(3.20, rel=1e-10)
    z = r.params["zeta"]
    assert z.fixed and z.value == 1.0 and z.std == 0.0
    assert r.offsets[0] == pytest.approx(-0.02, abs=1e-12)


def test_lowpass2_zeta_fixed_wrong_value_is_the_best_constrained_fit():
    """True zeta 0.7 but fixed to 1: the OE fit must beat the SRIVC start projected on zeta = 1."""
    dt = 1e-3
    u = chirp(1, 20, 6.0, dt)
    exp = lowpass_data(1.25, 0.7, 3.2, u, dt)
    r = identify_lowpass2(exp, zeta=1.0)
    w0 = TWO_PI * 3.2
    naive = lsim_ct([1.25 * w0 * w0], [1, 2 * w0, w0 * w0], u, dt)
    e_naive = exp.y - naive
    assert r.metrics.mse < float(e_naive @ e_naive) / u.size
    assert r.params["zeta"].value == 1.0


def test_lowpass2_std_matches_monte_carlo():
    """Reported std (delta method on the SRIVC covariance / OE Jacobian) vs the spread over seeds."""
    dt = 2e-3
    u = chirp(1, 40, 6.0, dt, amplitude=1.0)
    K, zeta, fc = 1.3, 0.45, 8.0
    noise = 0.05
    free, fixed = [], []
    for seed in range(12):
        exp = lowpass_data(K, zeta, fc, u, dt, noise=noise, seed=seed, offset=0.1)
        free.append(identify_lowpass2(exp))
        exp1 = lowpass_data(K, 1.0, fc, u, dt, noise=noise, seed=100 + seed, offset=0.1)
        fixed.append(identify_lowpass2(exp1, zeta=1.0))
    for results, truth in ((free, {"K": K, "zeta": zeta, "fc_hz": fc}), (fixed, {"K": K, "fc_hz": fc})):
        for name, true in truth.items():
            vals = np.array([r.value(name) for r in results])
            stds = np.array([r.std(name) for r in results])
            spread = vals.std(ddof=1)
            assert 0.5 < spread / stds.mean() < 2.0, (name, spread, stds.mean())
            # unbiased: mean error within 4 standard errors of the mean
            assert abs(vals.mean() - true) < 4 * stds.mean() / math.sqrt(len(vals)), name


def test_lowpass2_joint_fit_of_positions():
    """Several positions, different lengths and offsets, fitted jointly (one offset each)."""
    dt = 1e-3
    exps = [lowpass_data(1.25, 1.0, 3.2, chirp(1, 20, T, dt), dt, offset=o, name=f"p{i}")
            for i, (T, o) in enumerate([(5.0, 0.01), (6.0, -0.03), (4.0, 0.0)])]
    for zeta in (None, 1.0):
        r = identify_lowpass2(exps, zeta=zeta)
        assert r.value("K") == pytest.approx(1.25, rel=1e-9)
        assert r.value("fc_hz") == pytest.approx(3.2, rel=1e-9)
        assert r.offsets == pytest.approx((0.01, -0.03, 0.0), abs=1e-10)
        assert len(r.per_experiment) == 3
        assert r.metrics.n_samples == sum(e.n_samples for e in exps)


def test_lowpass2_joint_fit_averages_noise():
    """Two noisy positions fitted jointly: smaller std than either alone."""
    dt = 2e-3
    u = chirp(1, 40, 5.0, dt, amplitude=1.0)
    e1 = lowpass_data(1.3, 0.45, 8.0, u, dt, noise=0.05, seed=1, name="p1")
    e2 = lowpass_data(1.3, 0.45, 8.0, u, dt, noise=0.05, seed=2, name="p2")
    rj, r1 = identify_lowpass2([e1, e2]), identify_lowpass2(e1)
    assert rj.std("fc_hz") < 0.85 * r1.std("fc_hz")


def test_lowpass2_remove_offset_mode_records_means():
    dt = 1e-3
    u = chirp(1, 20, 5.0, dt)
    exp = lowpass_data(1.25, 1.0, 3.2, u, dt, offset=0.2)
    r = identify_lowpass2(exp, offset="remove", zeta=1.0)
    assert r.offset == "remove"
    assert r.offsets[0] == pytest.approx(float(exp.y.mean()))


def test_lowpass2_drift_estimate():
    dt = 1e-3
    u = chirp(1, 20, 6.0, dt)
    exp = lowpass_data(1.25, 1.0, 3.2, u, dt, offset=0.05)
    y = exp.y + 0.01 * np.arange(u.size) * dt
    r = identify_lowpass2(Experiment(u, y, dt, "drifting"), zeta=1.0, offset="estimate+drift")
    assert r.value("K") == pytest.approx(1.25, rel=1e-9)
    assert r.value("fc_hz") == pytest.approx(3.2, rel=1e-9)


# --------------------------------------------------------------------------- excitation

def test_constant_input_is_refused_with_the_experiment_name():
    dt = 1e-3
    exp = Experiment(np.full(2000, 0.1), np.linspace(0, 1, 2000), dt, "run7.csv (input 'u', output 'v')")
    with pytest.raises(DataError, match=r"run7\.csv \(input 'u', output 'v'\): the input is constant"):
        identify_lowpass2(exp)


def test_single_sine_does_not_excite_three_coefficients():
    dt = 1e-3
    t = np.arange(5000) * dt
    u = 0.1 * np.sin(TWO_PI * 5.37 * t)
    exp = lowpass_data(1.25, 1.0, 3.2, u, dt, name="sine.csv")
    with pytest.raises(DataError, match=r"sine\.csv: the input spectrum is too narrow .* 1 distinct "
                                        r"frequency line.* need at least 2 .*sine sweep"):
        identify_lowpass2(exp)
    # ... but two well separated sines are enough (persistent excitation of order 4)
    u2 = u + 0.1 * np.sin(TWO_PI * 11.0 * t)
    r = identify_lowpass2(lowpass_data(1.25, 1.0, 3.2, u2, dt), zeta=None)
    assert r.value("fc_hz") == pytest.approx(3.2, rel=1e-8)


def test_non_exciting_record_in_a_joint_fit_is_named():
    dt = 1e-3
    good = lowpass_data(1.25, 1.0, 3.2, chirp(1, 20, 4.0, dt), dt, name="p01.csv")
    t = np.arange(4000) * dt
    bad = lowpass_data(1.25, 1.0, 3.2, 0.1 * np.sin(TWO_PI * 2.0 * t), dt, name="p02.csv")
    with pytest.raises(DataError, match=r"^p02\.csv: the input spectrum is too narrow"):
        identify_lowpass2([good, bad], zeta=1.0)


def test_single_sine_is_enough_for_flexure_in_free_air():
    """Free air leaves two coefficients (c/m, k/m): one sinusoid excites them."""
    dt = 5e-4
    t = np.arange(8000) * dt
    u = 1e-3 * np.sin(TWO_PI * 30 * t)
    info = check_excitation(Experiment(u, u, dt), 2, model="flexure")
    assert info.lines == 1 and info.required == 1


def test_short_record_refused():
    with pytest.raises(DataError, match="only 5 samples"):
        identify_lowpass2(Experiment(np.arange(5.0), np.arange(5.0) ** 2, 1e-3, "tiny"))


# --------------------------------------------------------------------------- flexure

FLEX = dict(m=1.8, c=30.0, k=15e3)


@pytest.mark.parametrize("k_env", [40e3, 30e3], ids=["k_env=40N/mm", "k_env=30N/mm"])
def test_flexure_in_contact_recovers_m_c_k(k_env):
    dt = 5e-4
    u = chirp(5, 100, 3.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=k_env, u=u, dt=dt, offset=2e-5)
    r = identify_flexure(exp, k_env=k_env)
    assert r.value("m") == pytest.approx(FLEX["m"], rel=1e-9)
    assert r.value("c") == pytest.approx(FLEX["c"], rel=1e-9)
    assert r.value("k") == pytest.approx(FLEX["k"], rel=1e-9)
    assert r.k_env == k_env
    assert r.info["c_over_m"] == pytest.approx(30 / 1.8, rel=1e-9)
    f = r.to_model()
    assert isinstance(f, Flexure)
    num, den = r.num_den()
    np.testing.assert_allclose(den, [1.8, 30.0, 15e3 + k_env], rtol=1e-9)


def test_flexure_free_air_with_mass():
    dt = 5e-4
    u = chirp(5, 100, 3.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=0.0, u=u, dt=dt)
    r = identify_flexure(exp, k_env=0.0, mass=1.8)
    assert r.params["m"].fixed and r.value("m") == 1.8
    assert r.value("c") == pytest.approx(30.0, rel=1e-9)
    assert r.value("k") == pytest.approx(15e3, rel=1e-9)
    assert "free air" in r.message


def test_flexure_free_air_without_mass_says_how_to_fix():
    dt = 5e-4
    u = chirp(5, 100, 1.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=0.0, u=u, dt=dt, name="flex_low.csv")
    with pytest.raises(DataError, match=r"flex_low\.csv.*free air \(k_env = 0\) only c/m and k/m are "
                                        r"identifiable.*--mass KG \(payload \+ passive side"):
        identify_flexure(exp, k_env=0.0)


def test_flexure_mass_given_in_contact_is_a_check():
    dt = 5e-4
    u = chirp(5, 100, 2.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=40e3, u=u, dt=dt)
    ok = identify_flexure(exp, k_env=40e3, mass=1.8)
    assert ok.info["mass_check"] == "ok" and not ok.warnings
    assert ok.value("m") == pytest.approx(1.8, rel=1e-9) and not ok.params["m"].fixed
    bad = identify_flexure(exp, k_env=40e3, mass=1.2)
    assert bad.info["mass_check"] == "mismatch"
    assert any("differs from the given --mass 1.2 kg" in w for w in bad.warnings)
    assert bad.value("m") == pytest.approx(1.8, rel=1e-9)   # the data decide, not the check


@pytest.mark.parametrize("k_env, mass, names", [(40e3, None, ("m", "c", "k")), (0.0, 1.8, ("c", "k"))],
                         ids=["contact", "free-air"])
def test_flexure_std_matches_monte_carlo(k_env, mass, names):
    dt = 1e-3
    u = chirp(5, 100, 3.0, dt, amplitude=1e-3)
    res = [identify_flexure(flexure_data(**FLEX, k_env=k_env, u=u, dt=dt, noise=2e-6, seed=s),
                            k_env=k_env, mass=mass)
           for s in range(10)]
    for name in names:
        vals = np.array([r.value(name) for r in res])
        stds = np.array([r.std(name) for r in res])
        assert 0.5 < vals.std(ddof=1) / stds.mean() < 2.0, name
        assert abs(vals.mean() - FLEX[name]) < 4 * stds.mean() / math.sqrt(len(vals)), name


def test_flexure_k_env_std_propagates():
    dt = 5e-4
    u = chirp(5, 100, 2.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=40e3, u=u, dt=dt)
    r = identify_flexure(exp, k_env=40e3, k_env_std=400.0)   # 1 %
    assert r.std("m") == pytest.approx(0.018, rel=1e-3)
    assert r.std("k") == pytest.approx(150.0, rel=1e-3)


@pytest.mark.parametrize("noise", [0.0, 2e-6], ids=["noise-free", "noisy"])
def test_flexure_free_air_data_with_k_env_claimed(noise):
    """Free-air data fitted as if in contact: (k + k_env)/m - k/m is not significantly > 0."""
    dt = 5e-4
    u = chirp(5, 100, 2.0, dt, amplitude=1e-3)
    exp = flexure_data(**FLEX, k_env=0.0, u=u, dt=dt, name="air.csv", noise=noise, seed=4)
    with pytest.raises(DataError, match=r"air\.csv.*do not show an environment stiffness of 40000 N/m.*"
                                        r"--k-env 0 with --mass"):
        identify_flexure(exp, k_env=40e3)


# --------------------------------------------------------------------------- stiffness

def probe(k_env=40e3, x_surf=1.0e-3, f_offset=0.7, n=4000, noise_F=0.0, noise_x=0.0, seed=0):
    """Slow push into a surface: free air, then contact up to 2 mm past the surface."""
    x = np.linspace(-1e-3, 3e-3, n)
    F = k_env * np.clip(x - x_surf, 0, None) + f_offset
    rng = np.random.default_rng(seed)
    return F + noise_F * rng.standard_normal(n), x + noise_x * rng.standard_normal(n)


def test_stiffness_noise_free_with_offset():
    F, x = probe()
    F_before, x_before = F.copy(), x.copy()
    r = identify_stiffness(F, x, name="probe.csv (force 'F', position 'x')")
    assert r.value("k_env") == pytest.approx(40e3, rel=1e-10)
    assert r.value("F0") == pytest.approx(0.7 - 40e3 * 1e-3, rel=1e-10)
    assert r.metrics.fit_percent > 100 - 1e-6
    assert r.info["n_contact"] < F.size and "F >" in r.message
    np.testing.assert_array_equal(F, F_before)   # never mutates its input
    np.testing.assert_array_equal(x, x_before)
    assert isinstance(r.to_model(), Environment)
    assert r.to_model().k_env == pytest.approx(40e3)


def test_stiffness_std_matches_monte_carlo():
    vals, stds = [], []
    for s in range(30):
        r = identify_stiffness(*probe(noise_F=0.2, seed=s))
        vals.append(r.value("k_env"))
        stds.append(r.std("k_env"))
        assert not r.warnings
    vals, stds = np.array(vals), np.array(stds)
    assert 0.6 < vals.std(ddof=1) / stds.mean() < 1.5
    assert abs(vals.mean() - 40e3) < 4 * stds.mean() / math.sqrt(vals.size)


def test_stiffness_errors_in_variables_warning():
    """Position noise comparable with the probing range biases OLS low; the warning says so."""
    F, x = probe(noise_x=2e-4, noise_F=0.05, seed=3)
    r = identify_stiffness(F, x, threshold=5.0)
    assert any("errors in variables" in w for w in r.warnings)
    assert r.value("k_env") < 40e3 * 0.95                      # attenuated
    att = r.info["attenuation"]
    assert att == pytest.approx(1 - r.value("k_env") / 40e3, rel=0.5)
    assert abs(r.info["k_env_deming"] - 40e3) < abs(r.value("k_env") - 40e3)


@pytest.mark.parametrize(
    "F, x, match",
    [
        pytest.param(np.zeros(100), np.linspace(0, 1e-3, 100), r"only 0 samples with F >", id="no-contact"),
        pytest.param(-probe()[0], probe()[1], r"force does not increase|only \d+ samples", id="wrong-sign"),
        pytest.param(np.ones(10), np.ones(11), r"force has 10 samples but position has 11", id="lengths"),
        pytest.param(np.r_[np.nan, np.ones(99)], np.ones(100), r"force has 1 non-finite", id="nan"),
    ],
)
def test_stiffness_errors(F, x, match):
    with pytest.raises(DataError, match=match):
        identify_stiffness(F, x, name="probe.csv")


def test_stiffness_negative_slope_is_explained():
    x = np.linspace(0, 2e-3, 500)
    F = 10.0 - 5e3 * x
    with pytest.raises(DataError, match=r"probe\.csv: the force does not increase .*sign convention"):
        identify_stiffness(F, x, name="probe.csv", threshold=-100.0)


# --------------------------------------------------------------------------- options, results

@pytest.mark.parametrize(
    "kwargs, match",
    [
        pytest.param(dict(intersample="linear"), r"intersample: unknown value 'linear'", id="intersample"),
        pytest.param(dict(offset="mean"), r"offset: unknown value 'mean'", id="offset"),
        pytest.param(dict(zeta=-1.0), r"--zeta: .* > 0, got -1.0", id="zeta"),
    ],
)
def test_lowpass2_option_errors(kwargs, match):
    dt = 1e-3
    exp = lowpass_data(1.0, 1.0, 3.0, chirp(1, 20, 2.0, dt), dt)
    with pytest.raises(OptionError, match=match):
        identify_lowpass2(exp, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        pytest.param(dict(k_env=-5.0), r"--k-env: .* >= 0 N/m, got -5.0", id="k_env"),
        pytest.param(dict(k_env=4e4, mass=0.0), r"--mass: .* > 0 kg, got 0.0", id="mass"),
    ],
)
def test_flexure_option_errors(kwargs, match):
    dt = 5e-4
    exp = flexure_data(**FLEX, k_env=4e4, u=chirp(5, 100, 1.0, dt, 1e-3), dt=dt)
    with pytest.raises(OptionError, match=match):
        identify_flexure(exp, **kwargs)


def test_to_dict_contract_keys_and_json():
    dt = 1e-3
    lp = identify_lowpass2(lowpass_data(1.25, 1.0, 3.2, chirp(1, 20, 5.0, dt), dt), zeta=1.0)
    u = chirp(5, 100, 2.0, 5e-4, amplitude=1e-3)
    fx = identify_flexure(flexure_data(**FLEX, k_env=4e4, u=u, dt=5e-4), k_env=4e4)
    st = identify_stiffness(*probe())
    contract = {"model", "params", "std", "fit_percent", "mse", "n_samples", "converged",
                "r2", "iterations", "message", "warnings", "intersample", "offset"}
    for r, keys in ((lp, {"K", "zeta", "fc_hz"}), (fx, {"m", "c", "k"}), (st, {"k_env"})):
        d = r.to_dict()
        assert contract <= set(d)
        assert keys <= set(d["params"]) and set(d["params"]) == set(d["std"])
        json.dumps(to_jsonable(d), allow_nan=False)
    assert lp.to_dict()["model"] == "lowpass2" and lp.to_dict()["fixed"] == ["zeta"]
    assert isinstance(lp.to_model(), LowPass2)
    assert lp.to_model().fc_hz == pytest.approx(3.2)
    with pytest.raises(KeyError, match="no parameter 'q'"):
        lp.value("q")


def test_result_is_frozen_and_parameter_bounds():
    p = Parameter("wc", 0.0, 0.1, "rad/s", bounds=(0.0, math.inf))
    assert p.at_bound
    assert not Parameter("zeta", 1.0, 0.0, fixed=True, bounds=(0.0, math.inf)).at_bound
    dt = 1e-3
    r = identify_lowpass2(lowpass_data(1.25, 0.5, 3.2, chirp(1, 20, 3.0, dt), dt))
    assert isinstance(r, IdentResult)
    with pytest.raises(AttributeError):
        r.converged = False


def test_validate_on_new_data_places_the_offset():
    dt = 1e-3
    r = identify_lowpass2(lowpass_data(1.25, 1.0, 3.2, chirp(1, 20, 5.0, dt), dt, offset=0.1), zeta=1.0)
    val = lowpass_data(1.25, 1.0, 3.2, chirp(2, 15, 4.0, dt), dt, offset=-0.3)
    assert r.validate(val).fit_percent > 100 - 1e-6          # offset of new data fitted
    assert r.validate(val, offset=0.1).fit_percent < 90.0     # the fit's offset is wrong there
    with pytest.raises(ValueError, match="no dynamics"):
        identify_stiffness(*probe()).simulate(val)


# --------------------------------------------------------------------------- property tests

@settings(max_examples=12, deadline=None, derandomize=True)
@given(K=st.floats(0.2, 3.0), zeta=st.floats(0.1, 2.5), log_fc=st.floats(0.0, 1.5),
       fixed=st.booleans(), offset=st.floats(-1.0, 1.0))
def test_lowpass2_recovers_any_parameters_noise_free(K, zeta, log_fc, fixed, offset):
    """Under- and over-damped, any gain and offset: round-off recovery, zeta free or fixed."""
    fc = 10 ** log_fc
    dt = 1e-3
    u = chirp(fc / 5, min(5 * fc, 400.0), 6.0, dt)
    r = identify_lowpass2(lowpass_data(K, zeta, fc, u, dt, offset=offset), zeta=zeta if fixed else None)
    assert r.value("K") == pytest.approx(K, rel=1e-8)
    assert r.value("zeta") == pytest.approx(zeta, rel=1e-8)
    assert r.value("fc_hz") == pytest.approx(fc, rel=1e-8)


@settings(max_examples=10, deadline=None, derandomize=True)
@given(m=st.floats(0.3, 5.0), c=st.floats(1.0, 200.0), k=st.floats(5e3, 60e3), k_env=st.floats(5e3, 80e3))
def test_flexure_recovers_any_parameters_noise_free(m, c, k, k_env):
    dt = 2e-4
    fn = math.sqrt((k + k_env) / m) / TWO_PI
    u = chirp(fn / 6, min(6 * fn, 2000.0), 1.5, dt, amplitude=1e-3)
    r = identify_flexure(flexure_data(m, c, k, k_env, u, dt), k_env=k_env)
    for name, true in (("m", m), ("c", c), ("k", k)):
        assert r.value(name) == pytest.approx(true, rel=1e-7), name


def test_progress_is_reported_and_library_is_silent(capsys):
    calls = []
    dt = 1e-3
    exp = lowpass_data(1.25, 1.0, 3.2, chirp(1, 20, 4.0, dt), dt)
    identify_lowpass2(exp, zeta=1.0, progress=lambda stage, done, total: calls.append((stage, done, total)))
    stages = {c[0] for c in calls}
    assert any(s.startswith("srivc") for s in stages) and "output-error refinement" in stages
    assert capsys.readouterr() == ("", "")
