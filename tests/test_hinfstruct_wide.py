"""hinfstruct beyond its six problems: certified norms, scale invariance, and a handful of the wide COMPleib set.

The certified norm (:func:`mmtool.tuning.hinfnorm.certify_norm`) is checked on a system with two
peaks given a value that misses the higher one, and on COMPleib DIS5 at the gain the optimizer
used to report (AB13DD says 1004.28, the closed loop's norm is 1035.57).  The scale invariance:
a problem and its twin with ``B`` and ``D12`` scaled by ``2^-17`` give the same gamma, and AC10
(stabilizing gains about 2.5e-5) is stabilized at the defaults.  ``docs/tuning.md`` section 3.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmtool.lti.freqresp import sigma_max
from mmtool.tuning.compleib import SofProblem, load_sof_problems
from mmtool.tuning.hinfnorm import certify_norm, hinf_norm, hinf_norm_bisection
from mmtool.tuning.hinfstruct import hinfstruct

AMAX = -1e-3  # mmtool hinfstruct's default margin; the wide file's reference keeps it
REF = "best_known_with_abscissa_le_-1e-3"


def _wide(shared_benchmarks):
    data = json.loads((shared_benchmarks / "sof_compleib_wide.json").read_text())
    return data, load_sof_problems(data, source="sof_compleib_wide.json")


def _closed(pr: SofProblem, K: np.ndarray):
    M = pr.matrices
    return (M["A"] + M["B"] @ K @ M["C"], M["B1"] + M["B"] @ K @ M["D21"],
            M["C1"] + M["D12"] @ K @ M["C"], M["D11"] + M["D12"] @ K @ M["D21"])


def _sweep(cl) -> float:
    lam = np.linalg.eigvals(cl[0])
    mag = np.abs(lam)
    w = np.concatenate([[0.0], np.logspace(np.log10(mag.min() / 100), np.log10(mag.max() * 100), 20000),
                        np.abs(lam.imag)])
    return float(np.max(sigma_max(*cl, w)))


def _two_peaks():
    """Two lightly damped modes, the higher peak (about 50) at 10 rad/s, the lower (about 25) at 1 rad/s."""
    def mode(wn, zeta, k):
        return np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]]), np.array([[0.0], [k]])
    A1, B1 = mode(1.0, 0.02, 1.0)
    A2, B2 = mode(10.0, 0.01, 100.0)
    A = np.block([[A1, np.zeros((2, 2))], [np.zeros((2, 2)), A2]])
    B = np.vstack([B1, B2])
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    return A, B, C, np.zeros((1, 1))


def test_certificate_confirms_a_right_value_and_raises_one_that_missed_the_higher_peak():
    A, B, C, D = _two_peaks()
    exact = hinf_norm_bisection((A, B, C, D), tol=1e-12).gamma
    low_w = 1.0
    low = float(sigma_max(A, B, C, D, np.array([low_w]))[0])  # the lower peak's height
    assert low < 0.7 * exact
    c = certify_norm(A, B, C, D, low, low_w)
    assert c.raised and c.checked == low
    assert c.gamma == pytest.approx(exact, rel=1e-6) and c.gamma <= exact * (1 + 1e-12)
    assert c.bound == pytest.approx(c.gamma * (1 + c.tol)) and c.bound >= exact
    assert abs(c.peak_w - 10.0) < 0.1
    ok = certify_norm(A, B, C, D, exact, 10.0)
    assert not ok.raised and ok.gamma == exact and ok.hamiltonians == 1
    r = hinf_norm((A, B, C, D))
    assert r.certified and r.gamma == pytest.approx(exact, rel=1e-9)


def test_certificate_needs_a_positive_margin():
    with pytest.raises(Exception, match="tol=0"):
        certify_norm(*_two_peaks(), 1.0, tol=0.0)


#: The K that mmtool hinfstruct reported for DIS5 before the certificate (8 starts, seed 0): AB13DD
#: gave 1004.28 for its closed loop, whose norm is 1035.57.
DIS5_K = [[-851.0491514961982, -459.1651628662229], [121.24444878374572, 330.50225821456473]]


def test_dis5_the_certified_norm_is_not_fooled_where_ab13dd_is(shared_benchmarks):
    _, probs = _wide(shared_benchmarks)
    cl = _closed(probs["DIS5"], np.array(DIS5_K))
    raw = hinf_norm(cl, certify=False).gamma
    r = hinf_norm(cl)
    truth = max(hinf_norm_bisection(cl).gamma, _sweep(cl))
    assert truth == pytest.approx(1035.5656, rel=1e-5)
    assert r.certified and r.gamma == pytest.approx(truth, rel=1e-6)
    assert r.gamma_ab13dd == raw
    if raw < 0.99 * truth:  # the slycot of this environment is fooled (as it was when the issue was filed)
        assert r.gamma > 1.03 * r.gamma_ab13dd


def test_dis5_hinfstruct_reports_a_certified_gamma_and_goes_on_from_the_true_value(shared_benchmarks):
    data, probs = _wide(shared_benchmarks)
    pr = probs["DIS5"]
    r = hinfstruct(pr.plant(), pr.controller(), starts=8, seed=0, abscissa_max=AMAX, max_iter=1000, jobs=1)
    K = pr.controller().placements[0][0].matrix(r.values)
    cl = _closed(pr, K)
    truth = max(hinf_norm_bisection(cl).gamma, _sweep(cl))
    assert r.stable and r.certified
    assert r.gamma >= truth * (1 - 1e-6)                     # never below the closed loop's norm
    assert r.gamma <= 1.01 * data["problems"]["DIS5"]["reference"][REF]
    assert r.gamma_ab13dd <= r.gamma


def _scaled(pr: SofProblem, c: float) -> SofProblem:
    M = dict(pr.matrices)
    M["B"], M["D12"] = M["B"] * c, M["D12"] * c
    return SofProblem(pr.name + "-scaled", M, pr.published)


@pytest.mark.parametrize("name", ["AC4", "HE2", "AC17"])
def test_a_problem_and_its_2_pow_minus_17_twin_give_the_same_gamma(shared_benchmarks, name):
    _, probs = _wide(shared_benchmarks)
    pr = probs[name]
    a = hinfstruct(pr.plant(), pr.controller(), starts=4, seed=0, abscissa_max=AMAX, max_iter=1000, jobs=1)
    tw = _scaled(pr, 2.0 ** -17)
    b = hinfstruct(tw.plant(), tw.controller(), starts=4, seed=0, abscissa_max=AMAX, max_iter=1000, jobs=1)
    assert a.stable and b.stable
    assert b.gamma == pytest.approx(a.gamma, rel=1e-6)
    Ka = pr.controller().placements[0][0].matrix(a.values)
    Kb = tw.controller().placements[0][0].matrix(b.values)
    np.testing.assert_allclose(Kb * 2.0 ** -17, Ka, rtol=1e-6, atol=1e-9 * np.abs(Ka).max())


@pytest.mark.parametrize("name", ["AC4", "AC17"])
def test_a_1e_minus_5_scaled_twin_stays_within_the_goal(shared_benchmarks, name):
    data, probs = _wide(shared_benchmarks)
    tw = _scaled(probs[name], 1e-5)
    r = hinfstruct(tw.plant(), tw.controller(), starts=8, seed=0, abscissa_max=AMAX, max_iter=1000, jobs=1)
    assert r.stable and r.gamma <= 1.01 * data["problems"][name]["reference"][REF]


@pytest.mark.parametrize("name", ["NN2", "AC4", "AC17", "PSM", "EB1", "AC10", "DIS5"])
def test_wide_problems_at_the_defaults_end_within_1_01_of_the_reference(shared_benchmarks, name):
    """A handful of the wide set (fast ones, plus AC10, n = 55 and badly scaled, and DIS5).  AC10 runs
    4 of its 8 default starts (every one of them reaches the reference) to keep the suite short."""
    data, probs = _wide(shared_benchmarks)
    pr = probs[name]
    r = hinfstruct(pr.plant(), pr.controller(), starts=4 if name == "AC10" else 8, seed=0, abscissa_max=AMAX,
                   max_iter=1000, jobs=1)
    ref = data["problems"][name]["reference"][REF]
    K = pr.controller().placements[0][0].matrix(r.values)
    cl = _closed(pr, K)
    assert r.stable and r.margin_met and r.certified
    assert np.linalg.eigvals(cl[0]).real.max() <= AMAX * (1 - 1e-6)
    truth = max(hinf_norm_bisection(cl).gamma, _sweep(cl))
    assert r.gamma >= truth * (1 - 1e-5)
    assert r.gamma <= 1.01 * ref, (r.gamma, ref, r.gamma / ref)
    assert math.isfinite(r.gamma_ab13dd)


def test_starts_agree_only_when_two_end_within_a_tenth_of_a_percent_of_the_best():
    from mmtool.tuning.hinfstruct import _agree, _restart_rounds

    assert _agree([1.0, 1.0005, 2.0])
    assert not _agree([1.0, 1.01, 2.0])
    assert not _agree([math.inf, math.inf])          # none met the margin: restart
    assert _agree([3.0])                             # a single start agrees with itself
    assert _restart_rounds(0, 1.0) == 0 and _restart_rounds(3, 1e9) == 3
    assert _restart_rounds(-1, 1.0) == 2 and _restart_rounds(-1, 10.0) == 1 and _restart_rounds(-1, 1e4) == 0


def test_restarts_run_where_the_starts_disagree_and_stay_deterministic(shared_benchmarks):
    probs = load_sof_problems(json.loads((shared_benchmarks / "sof_compleib.json").read_text()))
    pr = probs["REA1"]  # its starts end in different places
    kw = dict(starts=4, seed=0, abscissa_max=AMAX, max_iter=300)
    plain = hinfstruct(pr.plant(), pr.controller(), **kw, jobs=1)
    more = hinfstruct(pr.plant(), pr.controller(), **kw, restarts=1, jobs=1)
    again = hinfstruct(pr.plant(), pr.controller(), **kw, restarts=1, jobs=2)
    assert more.starts[:4] == plain.starts                # the first round is the same
    assert len(more.starts) == 8 and more.gamma <= plain.gamma
    assert again.starts == more.starts and again.values == more.values
