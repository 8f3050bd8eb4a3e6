"""Tests of the closed-loop analysis, the weight loop, the manual lf recipe, tune() and the export."""

import sys
from pathlib import Path
import math

import numpy as np
import pytest

from mmtool.errors import InfeasibleError, OptionError
from mmtool.architectures.discrete import discretize
from mmtool.architectures.registry import get
from mmtool.tuning.loops import closed_loop_matrices
from mmtool.tuning.synthesis import synthesis_plant
from mmtool.tuning.hinfnorm import hinf_norm
from mmtool.tuning.analysis import analyse, step_overshoot
from mmtool.tuning.manual import MANUAL_RECIPE
from mmtool.tuning.tune import tune
from mmtool.tuning.weightloop import design_wco, weight_loop
from mmtool.tuning.weights import paper_weights
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

PLANT = paper_plant()
AX = PLANT.axis("x")
UNIFIED = {"c_F_M": 1652.0, "c_F_mu": 560.3, "k_x": 1.0, "c_x": -0.985, "T_filter": 0.00908}


def _ss2(wn, zeta, K=1.0):
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    return A, np.array([[0.0], [K * wn * wn]]), np.array([[1.0, 0.0]]), np.array([[0.0]])


def test_step_overshoot_of_a_second_order_system():
    z = 0.3
    os_ = step_overshoot(*_ss2(2 * math.pi * 8.0, z))
    assert os_ == pytest.approx(math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-4)
    assert step_overshoot(*_ss2(2 * math.pi * 8.0, 1.2)) == pytest.approx(0.0, abs=1e-9)


def _every_point_max(t, lam, r, D):
    return float(np.max(D + np.real(((np.exp(np.outer(t, lam)) - 1.0) / lam) @ r)))


@pytest.mark.parametrize("stride", [2, 16, 64], ids=lambda s: f"stride{s}")
def test_grid_max_of_a_modal_step_equals_the_every_point_maximum(stride):
    """The coarse pass with its slope bound skips only points that cannot hold the maximum: the
    result equals evaluating every point, also where the peak is a narrow ripple between two
    coarse points (a fast, lightly damped mode on a slow step) and on a monotone step."""
    from mmtool.tuning.analysis import _modal_grid_max

    rng = np.random.default_rng(3)
    t = np.arange(0.0, 2.0 + 1e-4, 1e-4)
    for _ in range(30):
        lam = np.concatenate([-rng.uniform(0.5, 50.0, 3),
                              (lambda p: np.array([p, np.conj(p)]))(complex(-rng.uniform(0.5, 30.0),
                                                                            rng.uniform(50.0, 3000.0)))])
        r = np.concatenate([rng.standard_normal(3) * lam[:3].real,
                            (lambda c: np.array([c, np.conj(c)]))(complex(*rng.standard_normal(2)) * 50.0)])
        got = _modal_grid_max(t, lam, r, 0.1, stride=stride)
        assert got == _every_point_max(t, lam, r, 0.1)
    lam = np.array([-3.0, -40.0])
    r = np.array([3.0, 40.0]) * 0.5
    assert _modal_grid_max(t, lam, r, 0.0, stride=stride) == _every_point_max(t, lam, r, 0.0)


def test_analyse_rebuilds_the_norm_independently_and_names_the_binding_channel():
    ws = paper_weights(wco_F=2 * math.pi * 123.0)
    an = analyse(AX, "unified", UNIFIED, ws)
    sp = synthesis_plant(AX, "unified", ws)
    ref = hinf_norm(sp.close(*get("unified").matrices(UNIFIED)))
    assert an.gamma == pytest.approx(ref.gamma, rel=1e-9)
    # gamma is the norm of the stacked outputs: between the largest channel and their root-sum-square
    norms = np.array(list(an.channel_norms.values()))
    assert norms.max() * (1 - 1e-9) <= an.gamma <= math.sqrt((norms ** 2).sum()) * (1 + 1e-9)
    assert set(an.binding) <= {"p_F", "p_x", "p_v"} and an.binding
    assert an.stable and an.loop_abscissa < 0


def test_design_wco_is_the_level_of_a_fixed_design():
    ws = paper_weights()
    gains = {"c_F": 2400.0}
    w, g = design_wco(AX, "rb", gains, ws)
    assert g < 1.0
    above = analyse(AX, "rb", gains, ws.with_wco(w * 1.01)).gamma
    assert above >= 1.0


def test_weight_loop_rb_brackets_gamma_one_and_is_verified_by_the_exact_norm():
    ws = paper_weights()
    r = weight_loop([AX], "rb", ws, rel_tol=0.02, starts=4)
    assert r.gamma < 1.0
    gains = {"c_F": 1.0 / r.theta["g_F"]}
    an = analyse(AX, "rb", gains, r.weights)
    assert an.gamma == pytest.approx(r.gamma, rel=1e-6) and an.stable
    # the bracket: a solve 2 % above the reported w_co,F was infeasible
    infeasible = [h for h in r.history if not h["feasible"]]
    assert min(h["wco_F_hz"] for h in infeasible) <= r.wco_F / (2 * math.pi) * 1.0201
    # the infeasible end of the final bracket, the one the result rests on, was solved again
    top = min(infeasible, key=lambda h: h["wco_F_hz"])
    assert top["retried"]


def test_secant_trial_stays_inside_the_bracket_and_closes_it():
    from mmtool.tuning.weightloop import _next_trial

    tol = 0.01
    tau = math.log1p(tol)
    # a linear gamma(log w) with the level at 100: the trial is a quarter tolerance below it
    lo, hi = 50.0, 200.0
    g = lambda w: 1.0 + 0.5 * math.log(w / 100.0)  # noqa: E731
    t = _next_trial(lo, hi, g(lo), g(hi), tol)
    assert t == pytest.approx(100.0 * math.exp(-0.25 * tau), rel=1e-9)
    # level just above lo: one tolerance above lo (an infeasible outcome ends the search)
    t = _next_trial(99.9, 200.0, g(99.9), g(200.0), tol)
    assert t == pytest.approx(99.9 * (1 + tol), rel=1e-6)
    # a bracket narrower than two tolerances: the trial is within one of both ends
    lo, hi = 99.5, 101.0
    t = _next_trial(lo, hi, g(lo), g(hi), tol)
    assert hi / (1 + tol) <= t * (1 + 1e-12) and t <= lo * (1 + tol) * (1 + 1e-12)
    # far from the secant's reach, the 5 % guard keeps the bracket shrinking
    g_hi = 0.9 + 0.1 * math.log(1e4) / 0.1  # the secant's level at log w = 0.1, inside the 5 % guard
    t = _next_trial(1.0, 1e4, 0.9, g_hi, tol)
    assert math.log(t) == pytest.approx(0.05 * math.log(1e4), rel=1e-9)
    # no usable gamma at hi (no stabilizing design, or refused for the delay margin): bisection
    assert _next_trial(10.0, 40.0, 0.5, math.inf, tol) == pytest.approx(20.0)
    assert _next_trial(10.0, 40.0, 0.5, 0.9, tol) == pytest.approx(20.0)


def test_weight_loop_with_two_jobs_is_the_serial_result(monkeypatch):
    import mmtool.tuning.hinfstruct as hs

    monkeypatch.setattr(hs, "FORK_COST_S", 0.0)  # rb's starts are too short to fork otherwise
    ws = paper_weights()
    r1 = weight_loop([AX], "rb", ws, rel_tol=0.05, starts=2, warm_starts=2, jobs=1)
    r2 = weight_loop([AX], "rb", ws, rel_tol=0.05, starts=2, warm_starts=2, jobs=2)
    assert r1.theta == r2.theta and r1.wco_F == r2.wco_F and r1.history == r2.history


def test_manual_lf_recipe_meets_its_overshoot_targets_and_says_so():
    r = tune(PLANT, arch="lf", method="manual")
    gains, d = r.gains, r.to_dict()
    assert d["method"] == "manual" and d["arch"] == "lf" and d["axis"] == "x"
    assert set(gains) == {"c_F", "k_p", "k_d", "T_filter"}
    assert d["signs"] == {"c_F": "+", "k_p": "+", "k_d": "+"}
    assert gains["T_filter"] == MANUAL_RECIPE["T_filter"]
    assert gains["k_d"] == pytest.approx(0.1 * gains["k_p"])
    # step 1: macro held, force gain at the 1 % overshoot threshold
    # (on the model the recipe ran on: the plant with the interface's command delays)
    assert r.lag is not None and r.lag.micro_s == pytest.approx(5e-4)
    A, B, C, D = closed_loop_matrices(AX, "lf", {"c_F": gains["c_F"], "k_p": 0, "k_d": 0, "T_filter": 0.01},
                                      outputs=["F"], macro=False, lag=r.lag)
    assert step_overshoot(A, B[:, [0]], C, D[:, [0]]) == pytest.approx(0.01, abs=2e-4)
    # step 2: 10 % force overshoot with the macro's PD
    A, B, C, D = closed_loop_matrices(AX, "lf", gains, outputs=["F"], lag=r.lag)
    assert step_overshoot(A, B[:, [0]], C, D[:, [0]]) == pytest.approx(0.10, abs=2e-3)
    assert any("macro held" in n for n in r.notes) and any("k_d = 0.1 s x k_p" in n for n in r.notes)
    assert any("T_filter = 10 ms" in n for n in r.notes)
    assert 3.0 < d["bandwidth_hz"] < 9.0 and d["stable"]


@pytest.mark.parametrize("kw, err, match", [
    (dict(arch="unified", method="manual"), OptionError, r"--method manual: .* --arch lf only"),
    (dict(arch="lf", method="fast"), OptionError, r"--method: must be one of hinf, manual, got 'fast'"),
    (dict(arch="rb", abscissa=0.1), OptionError, r"--abscissa: the stability margin must be a negative"),
    (dict(arch="rb", scaling="A"), InfeasibleError, r"K_hf,F = 10 is infeasible"),
    (dict(arch="rb", axis="q"), Exception, r"axis 'q' not in the plant"),
    (dict(arch="unified", wco_x_hz=0.5), InfeasibleError, r"fixed w_co,x = 0.5 Hz puts the pole of W_x"),
], ids=["manual-unified", "method", "abscissa", "scalingA", "axis", "wco_x-margin"])
def test_tune_refuses_bad_options(kw, err, match):
    with pytest.raises(err, match=match):
        tune(PLANT, **kw)


def test_robust_rb_covers_both_flexure_variants():
    r = tune(PLANT, arch="rb", robust=True, rel_tol=0.05, starts=3)
    assert [row["label"] for row in r.robust] == ["macro/flexure low", "macro/flexure high"]
    assert r.gamma == pytest.approx(max(row["gamma"] for row in r.robust))
    assert r.gamma < 1.0 and r.stable


@pytest.mark.parametrize("arch, gains", [
    ("unified", UNIFIED),
    ("lf", {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01}),
    ("rb", {"c_F": 2400.0}),
], ids=["unified", "lf", "rb"])
def test_export_blocks_match_the_continuous_controller_below_nyquist_over_10(arch, gains):
    rate = 1000.0
    dc = discretize(arch, gains, rate)
    Ak, Bk, Ck, Dk = get(arch).matrices(gains)
    f = np.linspace(0.1, rate / 20.0, 40)
    for blk in dc.blocks:
        Hd = blk.freqresp(f, rate)
        if blk.name.startswith("force"):
            assert np.allclose(Hd, Hd[0]) and blk.a == (1.0,)
            continue
        k, c, T = ((gains["k_x"], gains["c_x"], gains["T_filter"]) if arch == "unified"
                   else (gains["k_p"], gains["k_d"], gains["T_filter"]))
        s = 2j * math.pi * f
        Hc = k + c * s / (T * s + 1)
        # Tustin's frequency warping: relative error <= (w h)^2 / 12 ~ 0.8 % at Nyquist/10
        assert np.max(np.abs(Hd - Hc) / np.abs(Hc)) < 0.01


def test_export_sampled_loop_matches_the_continuous_loop():
    """Plant discretized exactly (ZOH), controller by the exported difference equations."""
    import scipy.linalg

    rate = 5000.0
    h = 1.0 / rate
    dc = discretize("unified", UNIFIED, rate)
    # discrete controller as one state-space from the exported blocks: y = [e_F, x_err], u = [u_M, u_a]
    b = {blk.name: blk for blk in dc.blocks}
    g_M, g_mu = b["force_macro"].b[0], b["force_micro"].b[0]
    b0, b1 = b["position_micro"].b
    a1 = b["position_micro"].a[1]
    Akd, Bkd = np.array([[-a1]]), np.array([[0.0, 1.0]])
    Ckd, Dkd = np.array([[0.0], [b1 - a1 * b0]]), np.array([[g_M, 0.0], [g_mu, b0]])
    from mmtool.tuning.plant import PLANT_INPUTS, physical_plant

    pp = physical_plant(AX)
    n = pp.A.shape[0]
    Bu = pp.B[:, [PLANT_INPUTS.index("u_M"), PLANT_INPUTS.index("u_a")]]
    Bw = pp.B[:, [PLANT_INPUTS.index("F_des")]]
    M = scipy.linalg.expm(np.block([[pp.A, Bu, Bw], [np.zeros((3, n + 3))]]) * h)
    Ad, Bud, Bwd = M[:n, :n], M[:n, n:n + 2], M[:n, n + 2:]
    C2, D2 = pp.signal_rows(get("unified").measurements)
    D2w = D2[:, [PLANT_INPUTS.index("F_des")]]
    CF, _ = pp.rows(["F"])
    # u[k] = Ck xk[k] + Dk (C2 x[k] + D2w w[k]); x[k+1] = Ad x + Bud u + Bwd w; xk[k+1] = Ak xk + Bk y
    Acl = np.block([[Ad + Bud @ Dkd @ C2, Bud @ Ckd], [Bkd @ C2, Akd]])
    Bcl = np.vstack([Bwd + Bud @ Dkd @ D2w, Bkd @ D2w])
    Ccl = np.hstack([CF, np.zeros((1, 1))])
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0
    f = np.array([0.5, 2.0, 8.0, 17.0, 30.0, 60.0, 120.0, 250.0])  # up to Nyquist/10
    z = np.exp(2j * math.pi * f * h)
    Hd = np.array([(Ccl @ np.linalg.solve(zk * np.eye(n + 1) - Acl, Bcl))[0, 0] for zk in z])
    A, B, C, D = closed_loop_matrices(AX, "unified", UNIFIED, outputs=["F"])
    Hc = np.array([(C @ np.linalg.solve(2j * math.pi * fk * np.eye(A.shape[0]) - A, B[:, [0]]))[0, 0] for fk in f])
    # the ZOH's half-sample delay: phase error 180 f h degrees; magnitude within 2 %
    np.testing.assert_allclose(np.abs(Hd), np.abs(Hc), rtol=0.02)
    assert np.max(np.abs(np.angle(Hd / Hc, deg=True))) < 2 * 180 * f[-1] * h + 1.0


def test_export_refuses_a_filter_pole_above_nyquist_and_warns_near_it():
    g = {"c_F": 900.0, "k_p": 1.2, "k_d": 14.7, "T_filter": 0.001}  # pole 159 Hz
    with pytest.raises(OptionError, match=r"--export-rate 200 Hz: the PDT1 filter pole .* 159.2 Hz .* "
                                          r"use T_filter >= 0.00159 s or --export-rate > 318.3 Hz"):
        discretize("lf", g, 200.0)
    dc = discretize("lf", g, 1000.0)
    assert any("warps it by" in w for w in dc.warnings)
    assert not discretize("lf", g, 20000.0).warnings
    with pytest.raises(OptionError, match=r"--export-rate: must be a sample rate > 0 Hz"):
        discretize("rb", {"c_F": 1.0}, -5.0)


@pytest.mark.slow
def test_paper_ranking_on_the_default_plant():
    """The three architectures under the same weights (scaling B), default plant, X axis.

    Paper: 17.34 Hz (unified), 8.13 Hz (lf, manual), 1.39 Hz (rb).  Loose bands: the unified
    -3 dB bandwidth sits next to a -2.9 dB shoulder at ~17.7 Hz and is 17-29 Hz depending on
    which side of -3 dB that shoulder falls (docs/tuning.md); lf manual dips to -3.05 dB at 5 Hz.
    The paper's one-model formulation (``contact_states="contact"``): a design that must also hold
    in free air ranks otherwise (docs/tuning.md section 10; test_contact_states.py).
    """
    uni = tune(PLANT, arch="unified", rel_tol=0.02, contact_states="contact")
    lf = tune(PLANT, arch="lf", method="manual", contact_states="contact")
    rb = tune(PLANT, arch="rb", rel_tol=0.02, contact_states="contact")
    assert uni.stable and lf.stable and rb.stable
    assert uni.gamma < 1 and rb.gamma < 1
    assert uni.signs["c_x"] == "-"  # the design the study found: a negative derivative gain
    assert 15.0 < uni.bandwidth_hz < 32.0
    assert 3.5 < lf.bandwidth_hz < 8.5
    assert 1.2 < rb.bandwidth_hz < 1.8
    assert uni.bandwidth_hz > 2 * lf.bandwidth_hz and lf.bandwidth_hz > 2 * rb.bandwidth_hz
    # the w_co,F bracket was closed: a solve just above w_co,F was infeasible
    assert any(not h["feasible"] and h["wco_F_hz"] <= uni.wco_F_hz * 1.03 for h in uni.history)
