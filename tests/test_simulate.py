"""Exact sampled-data simulation of CT transfer functions (mmtool.sysid.simulate)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from mmtool.errors import DataError, OptionError
from mmtool.sysid.simulate import discretize_tf, lsim_ct

SYSTEMS = {
    "first-order": ([2.0], [1.0, 3.0]),
    "lowpass2": ([1.25 * (2 * np.pi * 26.87) ** 2], [1.0, 2 * 0.45 * 2 * np.pi * 26.87, (2 * np.pi * 26.87) ** 2]),
    "flexure": ([30 / 1.8, 15e3 / 1.8], [1.0, 30 / 1.8, 55e3 / 1.8]),
    "biproper": ([0.5, 1.0, 2.0], [1.0, 1.0, 2.0]),
    "fourth-order": ([3e6], [1.0, 40.0, 2.0e4, 2.0e5, 4.0e7]),
    "integrator": ([1.0], [1.0, 0.0]),
}


@pytest.mark.parametrize("intersample,interp", [("zoh", False), ("foh", True)], ids=["zoh", "foh"])
@pytest.mark.parametrize("name", list(SYSTEMS), ids=list(SYSTEMS))
def test_matches_scipy_lsim(name, intersample, interp):
    """Same samples as scipy.signal.lsim (expm-based, zero initial state), incl. u[0] != 0."""
    num, den = SYSTEMS[name]
    rng = np.random.default_rng(1)
    dt = 1e-3
    u = rng.standard_normal(600)
    t = np.arange(u.size) * dt
    y = lsim_ct(num, den, u, dt, intersample=intersample)
    _, yref, _ = scipy.signal.lsim((num, den), u, t, interp=interp)
    assert np.max(np.abs(y - yref)) <= 1e-9 * np.max(np.abs(yref))


@pytest.mark.parametrize("intersample", ["zoh", "foh"])
def test_first_order_closed_form(intersample):
    """Step (zoh) and ramp (foh) responses of 1/(s+1) against their closed forms."""
    dt = 0.1
    t = np.arange(50) * dt
    if intersample == "zoh":
        y = lsim_ct([1.0], [1.0, 1.0], np.ones(t.size), dt, intersample="zoh")
        exact = 1 - np.exp(-t)
    else:
        y = lsim_ct([1.0], [1.0, 1.0], t, dt, intersample="foh")  # u(t) = t, exactly piecewise linear
        exact = t - 1 + np.exp(-t)
    np.testing.assert_allclose(y, exact, rtol=0, atol=1e-14)


def test_zoh_and_foh_differ_by_hold():
    """The hold matters: a staircase and a ramp through the same samples give different outputs."""
    dt = 0.05
    u = np.sin(np.arange(200) * dt * 7)
    yz = lsim_ct([1.0], [1.0, 2.0, 10.0], u, dt, intersample="zoh")
    yf = lsim_ct([1.0], [1.0, 2.0, 10.0], u, dt, intersample="foh")
    assert np.max(np.abs(yz - yf)) > 1e-3 * np.max(np.abs(yf))


def test_linear_and_does_not_mutate_input():
    rng = np.random.default_rng(2)
    u1, u2 = rng.standard_normal(300), rng.standard_normal(300)
    keep = u1.copy()
    num, den = SYSTEMS["flexure"]
    for hold in ("zoh", "foh"):
        y = lsim_ct(num, den, 2 * u1 - 3 * u2, 1e-3, intersample=hold)
        y12 = 2 * lsim_ct(num, den, u1, 1e-3, intersample=hold) - 3 * lsim_ct(num, den, u2, 1e-3, intersample=hold)
        np.testing.assert_allclose(y, y12, rtol=0, atol=1e-12 * np.max(np.abs(y)))
    np.testing.assert_array_equal(u1, keep)


def test_discretize_tf_static_gain():
    f = discretize_tf([3.0], [2.0], 0.1)
    np.testing.assert_allclose(f.apply(np.array([1.0, 2.0])), [1.5, 3.0])


@pytest.mark.parametrize("bad", ["linear", "ZOH", None, 0], ids=["linear", "upper", "none", "int"])
def test_bad_intersample_message(bad):
    with pytest.raises(OptionError, match=r"intersample: expected 'zoh'.*got " + repr(bad).replace("(", r"\(")):
        lsim_ct([1.0], [1.0, 1.0], np.ones(5), 0.1, intersample=bad)


@pytest.mark.parametrize(
    "num,den,u,dt,match",
    [
        ([1.0, 0.0, 1.0], [1.0, 1.0], np.ones(5), 0.1, "improper"),
        ([1.0], [0.0, 0.0], np.ones(5), 0.1, "den is all zeros"),
        ([1.0], [1.0, 1.0], np.ones(5), 0.0, "dt must be"),
        ([1.0], [1.0, 1.0], np.ones((5, 2)), 0.1, "1-D"),
        ([np.nan], [1.0, 1.0], np.ones(5), 0.1, "non-finite"),
    ],
    ids=["improper", "zero-den", "dt-zero", "2d-input", "nan-coef"],
)
def test_bad_arguments(num, den, u, dt, match):
    with pytest.raises(DataError, match=match):
        lsim_ct(num, den, u, dt)


@pytest.mark.parametrize("intersample,interp", [("zoh", False), ("foh", True)], ids=["zoh", "foh"])
def test_high_order_at_high_sample_rate(intersample, interp):
    """Two resonances (30 and 80 Hz) at 20 kHz: the poles cluster near z = 1; the modal form
    keeps round-off accuracy (a direct-form polynomial loses ~7 digits here)."""
    w1, w2 = 2 * np.pi * 30, 2 * np.pi * 80
    den = np.polymul([1, 2 * 0.1 * w1, w1**2], [1, 2 * 0.05 * w2, w2**2])
    num = [2.0 * w2**2, w1**2 * w2**2]
    dt = 1 / 20000.0
    t = np.arange(20000) * dt
    u = scipy.signal.chirp(t, 2, t[-1], 200) + 0.1
    y = lsim_ct(num, den, u, dt, intersample=intersample)
    _, yref, _ = scipy.signal.lsim((num, den), u, t, interp=interp)
    assert np.max(np.abs(y - yref)) <= 1e-11 * np.max(np.abs(yref))


@pytest.mark.parametrize("intersample", ["zoh", "foh"])
@pytest.mark.parametrize("fs", [1e3, 2e4], ids=["1kHz", "20kHz"])
def test_filter_bank_shared_poles_matches_single_filters(intersample, fs):
    """apply_bank (shared all-pole sections + FIR numerators) = filters applied one by one."""
    from mmtool.sysid.simulate import apply_bank, discretize_ss

    w1, w2 = 2 * np.pi * 30, 2 * np.pi * 80
    den = np.polymul([1, 2 * 0.1 * w1, w1**2], [1, 2 * 0.05 * w2, w2**2])
    n = den.size - 1
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = np.vstack([np.eye(n), -den[:0:-1]])
    D = np.r_[np.zeros(n), 1.0]
    bank = discretize_ss(A, B, C, D, 1 / fs, intersample)
    assert all(f.modal is not None for f in bank)
    u = np.random.default_rng(3).standard_normal(5000) + 0.3  # u[0] != 0 exercises the foh start
    many = apply_bank(bank, u)
    for f, y in zip(bank, many):
        one = f.apply(u)
        assert np.max(np.abs(y - one)) <= 1e-9 * np.max(np.abs(one))
    assert len(apply_bank(bank, u, [0, 4])) == 2


def _apply_bank_numpy(filters, u):
    """apply_bank as it was before its compiled FIR pass (one numpy pass per FIR term): the
    reference of the bit-identity test below."""
    from mmtool.lti.lfilter import lfilter

    ref = filters[0].modal[1]
    N = u.shape[0]
    outs = [f.modal[0] * u for f in filters]
    need_free = u[0] != 0 and any(sec[2] is not None for f in filters for sec in f.modal[1])
    delta = np.zeros(N)
    delta[0] = 1.0
    for s, (_, a, _) in enumerate(ref):
        w = lfilter([1.0], a, u)
        h = lfilter([1.0], a, delta)
        for j, f in enumerate(filters):
            b, _, zi = f.modal[1][s]
            y = outs[j]
            for lag in range(1, b.size):
                if b[lag] != 0.0:
                    y[lag:] += b[lag] * w[:N - lag]
            if zi is not None and need_free:
                for lag in range(zi.size):
                    if zi[lag] != 0.0:
                        y[lag:] += (zi[lag] * u[0]) * h[:N - lag]
    return outs


@pytest.mark.parametrize("intersample", ["zoh", "foh"])
@pytest.mark.parametrize("u0", [0.0, 0.7], ids=["u0-zero", "u0-nonzero"])
@pytest.mark.parametrize("poles", [[-40 + 190j, -40 - 190j, -300.0],
                                   [-19 + 188j, -19 - 188j, -25 + 502j, -25 - 502j],
                                   [-19 + 188j, -19 - 188j, -25 + 502j, -25 - 502j, -80 + 940j, -80 - 940j]],
                         ids=["pair-real", "two-pairs", "three-pairs"])  # the modal form is for order >= 3
def test_filter_bank_is_the_numpy_bank_to_the_bit(intersample, u0, poles):
    """The compiled sections and FIR sums of apply_bank add the same terms in the same order as
    the numpy bank they replaced: identical outputs, also for 2 samples and lags beyond N."""
    from mmtool.sysid.simulate import apply_bank, discretize_ss

    order = len(poles)
    rng = np.random.default_rng(order)
    den = np.real(np.poly(poles))
    A = np.zeros((order, order))
    A[:-1, 1:] = np.eye(order - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((order, 1))
    B[-1, 0] = 1.0
    C = np.vstack([np.eye(order), -den[:0:-1], rng.standard_normal((1, order))])
    D = np.r_[np.zeros(order), 1.0, 0.3]
    bank = discretize_ss(A, B, C, D, 1e-3, intersample)
    assert all(f.modal is not None for f in bank)
    for N in (9001, 2):
        u = rng.standard_normal(N)
        u[0] = u0
        for got, ref in zip(apply_bank(bank, u), _apply_bank_numpy(bank, u)):
            assert np.array_equal(got, ref)
