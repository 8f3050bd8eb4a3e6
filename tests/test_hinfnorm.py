"""Exact H-infinity norm: published peer cases, the numpy cross-check and dense frequency sweeps."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from mmtool.errors import DataError, OptionError
from mmtool.lti.freqresp import sigma_max
from mmtool.tuning.hinfnorm import NormResult, as_abcd, hinf_norm, hinf_norm_bisection, spectral_abscissa

s = control.tf("s")

# --- published cases ---------------------------------------------------------------------------
# python-control, control/tests/sysnorm_test.py (H. Sandberg, 2024; values "computed in MATLAB").
PC_A = np.array([[-1.017041847539126, -0.224182952826418, 0.042538079149249],
                 [-0.310374015319095, -0.516461581407780, -0.119195790221750],
                 [-1.452723568727942, 1.7995860837102088, -1.491935830615152]])
PC_B = np.array([[0.312858596637428, -0.164879019209038],
                 [-0.864879917324456, 0.627707287528727],
                 [-0.030051296196269, 1.093265669039484]])
PC_C = np.array([[1.109273297614398, 0.077359091130425, -1.113500741486764],
                 [-0.863652821988714, -1.214117043615409, -0.006849328103348]])

# ControlSystems.jl, test/test_linalg.jl ("Test Hinfinity norm computations").
CS_A732 = np.array([[-0.81, 0.47, -0.43, 1.58, 0.25, -0.40, 0.92],
                    [-0.61, -1.89, 0.80, -1.59, 2.01, 0.98, -0.90],
                    [0.50, -1.18, -2.12, -1.56, -1.14, 0.14, -0.87],
                    [-1.28, 2.12, 0.47, -1.16, 3.65, -1.23, -1.26],
                    [-0.24, -0.08, 1.58, -3.58, -1.26, 1.72, -2.59],
                    [1.28, -0.96, -1.28, -0.57, -2.43, -2.43, -0.36],
                    [-0.16, 1.53, -0.99, 1.47, 0.61, -2.22, -3.27]])
CS_B732 = np.array([[0.49, -0.80, 0.10], [-0.18, 0.70, 0.72], [0.00, 0.83, 2.58], [1.42, 0.00, 0.00],
                    [0.00, 0.22, 0.19], [0.00, 0.00, -0.08], [0.00, -1.15, -1.93]])
CS_C732 = np.array([[0.00, 0.84, 0.10, 0.30, 0.49, 1.71, 0.00],
                    [-1.79, -0.89, -0.54, -0.60, 0.74, -0.19, 0.00]])
CS_D732 = np.array([[1.36, 0.96, 1.44], [-1.07, 0.00, -1.96]])
CS_A2 = np.array([[-5.0, -3.0], [2.0, -9.0]])

# SLICOT AB13DD documentation example (DICO='C', JOBE='I', JOBD='D'): three lightly damped
# oscillators; the documented result is L-infinity norm 0.500000D+06 at frequency 1.414214.
SL_A = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                 [-0.5, -0.0002, 0.0, 0.0, 0.0, 0.0],
                 [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                 [0.0, 0.0, -1.0, -0.00002, 0.0, 0.0],
                 [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                 [0.0, 0.0, 0.0, 0.0, -2.0, -0.000002]])
SL_B = np.array([[1.0], [0.0], [1.0], [0.0], [1.0], [0.0]])
SL_C = np.array([[1.0, 0.0, 1.0, 0.0, 1.0, 0.0]])

PUBLISHED = [
    # (id, system, gamma, peak_w or None, stable)
    ("python-control 1/(s+1)", 1 / (s + 1), 1.0, 0.0, True),
    ("python-control 1/(1-s) unstable", 1 / (1 - s), 1.0, None, False),
    ("python-control 3rd-order MIMO", (PC_A, PC_B, PC_C, np.zeros((2, 2))), 4.276759162964244, None, True),
    ("ControlSystems.jl C_212", (CS_A2, np.array([[1.0], [2.0]]), np.eye(2), np.zeros((2, 1))),
     0.242535625036333, None, True),
    ("ControlSystems.jl C_222", (CS_A2, np.diag([1.0, 2.0]), np.eye(2), np.zeros((2, 2))),
     0.242535625036333, None, True),
    ("ControlSystems.jl C_732 (D != 0)", (CS_A732, CS_B732, CS_C732, CS_D732), 4.899135403568278,
     6.112977387441163, True),
    ("ControlSystems.jl (s+2)(s+3)/((s+4)(s+5))", (s + 2) * (s + 3) / ((s + 4) * (s + 5)), 1.0, None, True),
    ("ControlSystems.jl biquad w0=52 Q=10", (s / (10 * 52.0)) / ((s / 52.0) ** 2 + s / (10 * 52.0) + 1),
     1.0, 52.0, True),
    ("ControlSystems.jl 2x2 tf", control.tf([[[0], [3, 0]], [[1, 1], [2]]], [[[1], [1, 1, 10]], [[1, 5], [1, 6]]]),
     3.014974550173459, 3.162123338668049, True),
    ("ControlSystems.jl 1/(s-1) unstable", 1 / (s - 1), 1.0, None, False),
    ("SLICOT AB13DD doc example", (SL_A, SL_B, SL_C, np.zeros((1, 1))), 5.0e5, 1.414214, True),
]


@pytest.mark.parametrize("sys, gamma, peak_w, stable", [c[1:] for c in PUBLISHED],
                         ids=[c[0] for c in PUBLISHED])
def test_published_values(sys, gamma, peak_w, stable):
    r = hinf_norm(sys, tol=1e-12)
    assert isinstance(r, NormResult)
    assert r.gamma == pytest.approx(gamma, rel=2e-6 if gamma == 5.0e5 else 1e-9)
    if peak_w is not None:
        assert r.peak_w == pytest.approx(peak_w, rel=1e-5, abs=1e-6)
        assert r.peak_hz == pytest.approx(r.peak_w / (2 * math.pi))
    assert r.stable is stable
    assert (r.abscissa < 0) is stable
    # the independent numpy implementation agrees
    b = hinf_norm_bisection(sys, tol=1e-12)
    assert b.gamma == pytest.approx(r.gamma, rel=1e-7)
    assert b.method == "bisection"


def test_imaginary_axis_pole_gives_infinite_norm():
    """python-control sysnorm_test: 1/(s^2 + 1) has an infinite norm (MATLAB: Inf)."""
    r = hinf_norm(1 / (s ** 2 + 1))
    assert math.isinf(r.gamma)
    assert not r.stable
    assert math.isinf(hinf_norm_bisection(1 / (s ** 2 + 1)).gamma)


def test_unstable_norm_is_finite_but_flagged():
    """The L-infinity norm of an unstable system is finite and says nothing; `stable` says so."""
    r = hinf_norm(10 / ((s - 2) * (s + 3)))
    assert math.isfinite(r.gamma) and r.gamma == pytest.approx(10 / 6)
    assert r.stable is False and r.abscissa == pytest.approx(2.0)


def test_static_system_and_d_term_peak_at_infinity():
    D = np.array([[3.0, 4.0]])
    r = hinf_norm((np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), D))
    assert r.gamma == pytest.approx(5.0) and r.stable
    # high-pass: the peak is the D term at infinite frequency
    r = hinf_norm(2 * s / (s + 1))
    assert r.gamma == pytest.approx(2.0, rel=1e-9)
    assert r.peak_w > 1e3 or math.isinf(r.peak_w)


def test_spectral_abscissa():
    assert spectral_abscissa(np.diag([-1.0, -3.0])) == pytest.approx(-1.0)
    assert spectral_abscissa(np.array([[0.1, 5.0], [-5.0, 0.1]])) == pytest.approx(0.1)
    assert spectral_abscissa(np.zeros((0, 0))) == -math.inf


@pytest.mark.parametrize("seed", range(12), ids=lambda k: f"seed{k}")
def test_random_stable_systems_against_dense_sweep(seed):
    """The exact norm bounds a dense log sweep from above and the sweep refined at the peak matches."""
    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(1, 9)), int(rng.integers(1, 4)), int(rng.integers(1, 4))
    A = rng.normal(size=(n, n))
    A -= (max(np.linalg.eigvals(A).real) + rng.uniform(0.01, 1.0)) * np.eye(n)
    B, C = rng.normal(size=(n, m)), rng.normal(size=(p, n))
    D = rng.normal(size=(p, m)) if seed % 2 else np.zeros((p, m))
    r = hinf_norm((A, B, C, D))
    assert r.stable
    w = np.concatenate([[0.0], np.logspace(-4, 4, 20000)])
    sweep = sigma_max(A, B, C, D, w)
    assert r.gamma >= sweep.max() * (1 - 1e-9)
    if math.isfinite(r.peak_w):
        assert sigma_max(A, B, C, D, [r.peak_w])[0] == pytest.approx(r.gamma, rel=1e-7)
        wf = r.peak_w * (1 + np.linspace(-1e-3, 1e-3, 2001)) if r.peak_w > 0 else np.linspace(0, 1e-3, 100)
        assert r.gamma <= max(sweep.max(), sigma_max(A, B, C, D, wf).max()) * (1 + 1e-7)
    b = hinf_norm_bisection((A, B, C, D))
    assert b.gamma == pytest.approx(r.gamma, rel=1e-7)


def test_conversions_and_errors():
    A, B, C, D = as_abcd(control.ss(1 / (s + 1)))
    assert A.shape == (1, 1) and D.shape == (1, 1)
    with pytest.raises(DataError, match="inconsistent shapes"):
        hinf_norm((np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1))))
    with pytest.raises(DataError, match="continuous-time"):
        hinf_norm(control.ss(0.5, 1, 1, 0, 0.1))
    with pytest.raises(DataError, match="cannot compute a norm of a str"):
        hinf_norm("G")
    with pytest.raises(OptionError, match="tol=2"):
        hinf_norm(1 / (s + 1), tol=2)
    with pytest.raises(DataError, match="NaN"):
        hinf_norm((np.array([[np.nan]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))))
    d = hinf_norm(1 / (s + 1)).to_dict()
    assert set(d) == {"gamma", "peak_w", "peak_hz", "stable", "abscissa", "method", "certified", "gamma_ab13dd"}
    assert d["certified"] and d["gamma"] == d["gamma_ab13dd"]
