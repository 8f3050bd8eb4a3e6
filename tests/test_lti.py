"""Frequency responses (modal / Schur forms, transfer functions) and the -3 dB crossing analysis."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from mmtool.errors import DataError, OptionError
from mmtool.lti.bandwidth import Bandwidth, bandwidth
from mmtool.lti.freqresp import (COND_MAX, StateSpaceResponse, check_abcd, dtf_freqresp, sigma_max, ss_freqresp,
                                 tf_freqresp)
from mmtool.models import default_axis
from mmtool.tuning.loops import closed_loop_matrices

UNIFIED = {"c_F_M": 1639.16, "c_F_mu": 566.408, "k_x": 0.482638, "c_x": -0.964738, "T_filter": 0.00862869}


def _solve(A, B, C, D, w):
    """Per-frequency dense solve (the definition)."""
    n = A.shape[0]
    return np.stack([C @ scipy.linalg.solve(1j * x * np.eye(n) - A, B) + D for x in w])


def _same_set(p, q, rtol):
    """Every eigenvalue of ``p`` has one of ``q`` within ``rtol`` (relative to the largest)."""
    scale = float(np.max(np.abs(q)))
    return len(p) == len(q) and all(np.min(np.abs(q - x)) <= rtol * scale for x in p)


def _ss2(wn, zeta, K=1.0):
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    return A, np.array([[0.0], [K * wn * wn]]), np.array([[1.0, 0.0]]), np.array([[0.0]])


def _near_defective(delta):
    """A lightly damped 20 Hz pair coupled to a copy split by ``delta`` (0: defective), mixed orthogonally."""
    rng = np.random.default_rng(1)
    wn = 2 * np.pi * 20.0
    L = np.array([[-0.01 * wn, wn], [-wn, -0.01 * wn]])
    J = np.block([[L, wn * np.eye(2)], [np.zeros((2, 2)), L * (1 + delta)]])
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    A = Q @ scipy.linalg.block_diag(J, np.diag([-2.0, -900.0])) @ Q.T
    return A, rng.standard_normal((6, 2)), rng.standard_normal((2, 6)), np.zeros((2, 2))


@pytest.mark.parametrize("method", ["auto", "modal", "schur"])
def test_freqresp_matches_python_control_and_gives_D_at_infinity(method):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((5, 5)) - 6.0 * np.eye(5)
    B, C, D = rng.standard_normal((5, 3)), rng.standard_normal((2, 5)), rng.standard_normal((2, 3))
    sys = control.ss(A, B, C, D)
    w = np.array([0.0, 0.3, 2.0, 17.0])
    G = ss_freqresp(A, B, C, D, np.append(w, np.inf), method=method)
    ref = np.moveaxis(np.asarray(sys(1j * w)), -1, 0)  # (ny, nu, nw) -> (nw, ny, nu)
    np.testing.assert_allclose(G[:-1], ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(G[-1], D)


def test_badly_scaled_closed_loop_is_accurate_after_balancing():
    """The unified loop mixes N, m and m/s states: kappa(V) ~ 1e7 unbalanced, ~ 1e2-1e3 balanced."""
    A, B, C, D = closed_loop_matrices(default_axis("x"), "unified", UNIFIED)
    r = StateSpaceResponse(A, B, C, D)
    assert r.method == "modal" and r.cond < 1e4 < np.linalg.cond(np.linalg.eig(A)[1])
    assert _same_set(r.poles, np.linalg.eigvals(A), 1e-9)
    w = 2 * np.pi * np.geomspace(1e-3, 30.0, 60)
    ref = _solve(A, B, C, D, w)
    for method in ("modal", "schur"):
        G = ss_freqresp(A, B, C, D, w, method=method)
        err = np.linalg.norm(G - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))
        assert err.max() < 1e-9, method


@pytest.mark.parametrize("delta", [1e-8, 0.0], ids=["near-defective", "defective"])
def test_ill_conditioned_eigenvectors_fall_back_to_the_schur_form(delta):
    A, B, C, D = _near_defective(delta)
    r = StateSpaceResponse(A, B, C, D)
    assert r.cond > COND_MAX and r.method == "schur"
    assert _same_set(r.poles, np.linalg.eigvals(A), 1e-6)
    w = 2 * np.pi * np.linspace(19.0, 21.0, 81)  # through the (nearly) double resonance
    ref = _solve(A, B, C, D, w)
    err = np.linalg.norm(r(w) - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))
    assert err.max() < 1e-11
    assert StateSpaceResponse(A, B, C, D, method="modal").method == "modal"  # forced: allowed


def test_sigma_max_is_the_largest_singular_value():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((6, 6)) - 5 * np.eye(6)
    for p, m in ((3, 2), (2, 3), (12, 8), (1, 4), (4, 1)):
        B, C, D = rng.standard_normal((6, m)), rng.standard_normal((p, 6)), rng.standard_normal((p, m))
        w = np.array([0.0, 1.0, 10.0])
        ref = [np.linalg.svd(G, compute_uv=False)[0] for G in _solve(A, B, C, D, w)]
        np.testing.assert_allclose(sigma_max(A, B, C, D, w), ref, rtol=1e-12)
    # rank one plus 1e-9: the largest singular value from the Gram matrix stays exact
    B, C = rng.standard_normal((6, 1)) @ np.ones((1, 3)), rng.standard_normal((4, 6))
    D = 1e-9 * rng.standard_normal((4, 3))
    ref = [np.linalg.svd(G, compute_uv=False)[0] for G in _solve(A, B, C, D, w)]
    np.testing.assert_allclose(sigma_max(A, B, C, D, w), ref, rtol=1e-13)
    np.testing.assert_array_equal(sigma_max(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                                            [[3.0, 4.0]], [0.0, 1.0]), [5.0, 5.0])
    assert sigma_max(A, np.zeros((6, 0)), np.zeros((2, 6)), np.zeros((2, 0)), [1.0]).tolist() == [0.0]


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1.0], ids=["huge", "tiny", "unit"])
def test_sigma_max_beyond_the_gram_matrix_range_and_at_a_pole(scale):
    """Responses whose Gram matrix would overflow or underflow take the SVD (the same value);
    a pole on the grid (a non-finite response) raises LinAlgError, as the SVD always did."""
    rng = np.random.default_rng(2)
    A = rng.standard_normal((5, 5)) - 5 * np.eye(5)
    B, C, D = rng.standard_normal((5, 3)), rng.standard_normal((4, 5)), rng.standard_normal((4, 3))
    w = np.array([0.0, 1.0, 10.0])
    ref = [np.linalg.svd(G, compute_uv=False)[0] for G in _solve(A, scale * B, C, scale * D, w)]
    np.testing.assert_allclose(sigma_max(A, scale * B, C, scale * D, w), ref, rtol=1e-13)
    osc = np.array([[0.0, 1.0], [-1.0, 0.0]])  # poles at +-1j: w = 1 rad/s is on a pole
    with pytest.raises(np.linalg.LinAlgError):
        sigma_max(osc, np.eye(2), np.eye(2), np.zeros((2, 2)), [0.5, 1.0])


def test_transfer_functions_continuous_and_discrete():
    num, den = [2.0, 3.0], [1.0, 0.4, 25.0]
    w = np.array([0.0, 1.0, 5.0, 40.0])
    np.testing.assert_allclose(tf_freqresp(num, den, w), np.asarray(control.tf(num, den)(1j * w)), rtol=1e-13)
    b, a, rate = [0.3, -0.1, 0.05], [1.0, -0.6, 0.08], 1000.0
    f = np.array([0.0, 10.0, 250.0, 499.0])
    _, H = scipy.signal.freqz(b, a, worN=f, fs=rate)
    np.testing.assert_allclose(dtf_freqresp(b, a, f, rate), H, rtol=1e-13)
    with pytest.raises(OptionError, match="sample rate"):
        dtf_freqresp(b, a, f, 0.0)


def test_input_errors_are_one_line():
    with pytest.raises(DataError, match="inconsistent shapes"):
        check_abcd(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), 0.0)
    with pytest.raises(DataError, match="NaN"):
        StateSpaceResponse([[np.nan]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(OptionError, match="method="):
        StateSpaceResponse([[-1.0]], [[1.0]], [[1.0]], [[0.0]], method="eig")


def test_bandwidth_of_known_systems():
    a = 2 * math.pi * 5.0  # first order a/(s+a): -3 dB exactly at 5 Hz, no peak
    for sys in ((np.array([[-a]]), np.array([[a]]), np.array([[1.0]]), np.array([[0.0]])), ([a], [1.0, a])):
        bw = bandwidth(sys)
        assert bw.bandwidth_hz == pytest.approx(5.0, rel=1e-10)
        assert bw.peak_db == pytest.approx(0.0, abs=1e-9) and bw.crossings_hz == pytest.approx((5.0,))
        assert bw.peak_hz == 0.0 and bw.shoulder_db is None
    # second order, zeta = 0.2: -3 dB at wn sqrt(1 - 2z^2 + sqrt(4z^4 - 4z^2 + 2)), peak 1/(2 z sqrt(1-z^2))
    # at wn sqrt(1 - 2 z^2)
    z, wn = 0.2, 2 * math.pi * 10.0
    bw = bandwidth(_ss2(wn, z, K=3.0))
    f3 = wn * math.sqrt(1 - 2 * z * z + math.sqrt(4 * z ** 4 - 4 * z * z + 2)) / (2 * math.pi)
    assert bw.bandwidth_hz == pytest.approx(f3, rel=1e-10)
    assert bw.peak_db == pytest.approx(20 * math.log10(1 / (2 * z * math.sqrt(1 - z * z))), rel=1e-12)
    assert bw.peak_hz == pytest.approx(wn * math.sqrt(1 - 2 * z * z) / (2 * math.pi), rel=1e-7)
    assert bw.shoulder_db is None
    given = bandwidth(_ss2(wn, z, K=3.0), peak=(3.0 * 2.0, 12.5))  # an exact peak from the caller wins
    assert given.peak_db == pytest.approx(20 * math.log10(2.0)) and given.peak_hz == 12.5
    assert given.bandwidth_hz == bw.bandwidth_hz
    d = bw.to_dict()
    assert set(d) == {"bandwidth_hz", "crossings_hz", "peak_db", "peak_hz", "shoulder_db", "shoulder_hz"}
    assert isinstance(bw, Bandwidth)


def test_every_crossing_and_the_shoulder():
    """1 Hz low-pass times a 10 Hz resonance (zeta 0.01): below -3 dB at ~1 Hz, above again near 10 Hz."""
    a, wn, z = 2 * math.pi * 1.0, 2 * math.pi * 10.0, 0.01
    num = [a * wn * wn]
    den = np.polymul([1.0, a], [1.0, 2 * z * wn, wn * wn])
    bw = bandwidth((num, den))
    assert len(bw.crossings_hz) == 3 and bw.bandwidth_hz == bw.crossings_hz[0]
    assert 0.9 < bw.crossings_hz[0] < 1.1 and all(9.0 < c < 11.0 for c in bw.crossings_hz[1:])
    for c in bw.crossings_hz:
        assert abs(tf_freqresp(num, den, [2 * math.pi * c])[0]) == pytest.approx(1 / math.sqrt(2), rel=1e-10)
    assert bw.peak_db > 10.0 and bw.peak_hz == pytest.approx(10.0, rel=0.01)
    # a shallow 1 Hz notch (depth 0.4/0.5 = -1.9 dB) before a 10 Hz low-pass: a shoulder above -3 dB
    w1, w2 = 2 * math.pi, 2 * math.pi * 10.0
    sh = bandwidth(([1 / w1 ** 2, 0.8 / w1, 1.0], np.polymul([1 / w1 ** 2, 1.0 / w1, 1.0], [1 / w2, 1.0])))
    assert -2.1 < sh.shoulder_db < -1.8 and sh.shoulder_hz == pytest.approx(1.0, rel=0.01)
    assert sh.crossings_hz == (sh.bandwidth_hz,) and 9.0 < sh.bandwidth_hz < 11.0


def test_bandwidth_edges_and_errors():
    a = 2 * math.pi * 1e-4  # pole below the grid: already below -3 dB at f_min
    bw = bandwidth(([a], [1.0, a]), f_min_hz=1e-3)
    assert bw.bandwidth_hz == 1e-3 and bw.crossings_hz[0] == 1e-3
    assert bandwidth(([1.0], [1e-6, 1.0]), f_max_hz=10.0).bandwidth_hz == math.inf  # never below up to 10 Hz
    with pytest.raises(DataError, match="DC gain"):
        bandwidth(([1.0], [1.0, 0.0]))                # integrator
    with pytest.raises(DataError, match="DC gain"):
        bandwidth(([1.0, 0.0], [1.0, 1.0]))           # zero at s = 0
    with pytest.raises(DataError, match="select one"):
        bandwidth((np.eye(2) * -1, np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(DataError, match="tuple"):
        bandwidth(control.tf([1.0], [1.0, 1.0]))


@pytest.mark.parametrize("case", ["linear", "cubic", "atan", "log-magnitude"])
def test_find_root_agrees_with_scipy_brentq(case):
    from scipy.optimize import brentq

    from mmtool.lti.roots import find_root

    f = {"linear": lambda x: 3.0 * x - 1.0,
         "cubic": lambda x: (x - 0.3) ** 3 + 0.01 * (x - 0.3),
         "atan": lambda x: math.atan(4.0 * (x - 2.0)) * math.exp(0.1 * x),
         "log-magnitude": lambda lf: math.log(abs(1.0 / (1.0 + 1j * math.exp(lf) / 30.0))) + 0.5 * math.log(2.0)}[case]
    a, b = {"log-magnitude": (0.0, 8.0)}.get(case, (-1.0, 3.0))
    x = find_root(f, a, b, xtol=1e-13)
    assert x == pytest.approx(brentq(f, a, b, xtol=1e-13), abs=1e-12)
    assert abs(f(x)) < 1e-10


def test_find_root_needs_a_bracket_and_golden_max_finds_a_peak():
    from mmtool.lti.roots import find_root, golden_max

    with pytest.raises(DataError, match="same sign.*bracket"):
        find_root(lambda x: x * x + 1.0, -1.0, 1.0, xtol=1e-12)
    assert find_root(lambda x: x - 2.0, 2.0, 5.0, xtol=1e-12) == 2.0  # a zero at an end
    x, v = golden_max(lambda x: -(x - 0.37) ** 2 + 5.0, 0.0, 1.0, xtol=1e-9)
    assert x == pytest.approx(0.37, abs=1e-7) and v == pytest.approx(5.0, abs=1e-14)  # x to sqrt(eps): flat top


def test_tustin_is_scipy_cont2discrete_bilinear():
    from mmtool.lti.hold import tustin

    rng = np.random.default_rng(4)
    A = rng.normal(size=(4, 4)) - 3 * np.eye(4)
    B, C, D = rng.normal(size=(4, 2)), rng.normal(size=(3, 4)), rng.normal(size=(3, 2))
    ref = scipy.signal.cont2discrete((A, B, C, D), 1e-3, method="bilinear")[:4]
    for M, R in zip(tustin(A, B, C, D, 1e-3), ref):
        np.testing.assert_allclose(M, R, rtol=1e-13, atol=1e-15)
