"""Fixed-structure H-infinity optimizer: blocks, LFT, derivatives, SISO optimum, COMPleib SOF problems."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.optimize

from mmtool.errors import DataError, OptionError, UnstableError
from mmtool.io import read_json
from mmtool.tuning.hinfnorm import hinf_norm
from mmtool.architectures.blocks import PDT1, PID, Gain, StaticGain, UserBlock
from mmtool.architectures.controller import Controller
from mmtool.architectures.params import TunableParam
from mmtool.tuning.compleib import load_sof_problems
from mmtool.tuning.generalized import GeneralizedPlant, closed_loop, closed_loop_norm
from mmtool.tuning.hinfstruct import _Objective, _Problem, hinfstruct
from mmtool.tuning.transform import BoundedTransform

s = control.tf("s")


def freq(sys, w):
    """Complex frequency response array (outputs, inputs, len(w))."""
    return np.asarray(control.ss(sys)(1j * np.asarray(w)))


# --------------------------------------------------------------------------- a SISO loop

def siso_plant(G=None, ws=None, wu=0.1):
    """z = [W_s (r - G u); wu u], y = r - G u (error feedback u = K e)."""
    G = G if G is not None else 4 / ((s + 1) * (0.5 * s + 1) * (0.1 * s + 1))
    ws = ws if ws is not None else 0.5 * (s + 2) / (s + 0.2)
    one = control.tf(1, 1)
    P = control.tf([[ws.num[0][0], (-ws * G).num[0][0]], [[0], [wu]], [one.num[0][0], (-G).num[0][0]]],
                   [[ws.den[0][0], (ws * G).den[0][0]], [[1], [1]], [one.den[0][0], G.den[0][0]]])
    return GeneralizedPlant(control.ss(P), nw=1, nu=1, ny=1, name="siso")


def pdt1_controller(T_fixed=True, k=1.0, c=0.0):
    blk = PDT1("C", k=k, c=c, T=TunableParam("T", 0.05, lower=1e-3, fixed=T_fixed, log=True))
    return Controller([(blk, 0, 0)], ny=1, nu=1)


# --------------------------------------------------------------------------- structure

def test_pdt1_and_pid_realizations_match_their_transfer_functions():
    w = np.logspace(-2, 3, 50)
    b = PDT1("G", k=2.0, c=-0.3, T=0.02)
    ref = 2.0 + (-0.3) * s / (0.02 * s + 1)
    np.testing.assert_allclose(freq(b.to_ss(), w).ravel(), freq(ref, w).ravel(), rtol=1e-10)
    p = PID("P", kp=1.5, ki=0.7, kd=0.2, Tf=0.01)
    ref = 1.5 + 0.7 / s + 0.2 * s / (0.01 * s + 1)
    np.testing.assert_allclose(freq(p.to_ss(), w).ravel(), freq(ref, w).ravel(), rtol=1e-9)


def test_controller_is_the_sum_of_placed_blocks():
    """K(s) from y (3) to u (2): each block reads its y-indices and adds to its u-indices."""
    g = Gain("g", 0.5)
    pd = PDT1("pd", k=1.0, c=0.1, T=0.01)
    K2 = StaticGain("M", 2, 2, value=[[1.0, 2.0], [3.0, 4.0]])
    ctrl = Controller([(g, 0, 1), (pd, 2, 1), (K2, [1, 2], [0, 1]), (pd, 0, 0)], ny=3, nu=2)
    assert [p.name for p in ctrl.params] == ["g", "pd.k", "pd.c", "pd.T", "M[0,0]", "M[0,1]", "M[1,0]", "M[1,1]"]
    assert ctrl.n_states == 2
    w = np.array([0.3, 7.0, 90.0])
    H = freq(ctrl.to_ss(), w)
    pdw = freq(pd.to_ss(), w).ravel()
    expect = np.zeros((2, 3, w.size), complex)
    expect[1, 0] += 0.5
    expect[1, 2] += pdw
    expect[0, 1] += 1.0
    expect[0, 2] += 2.0
    expect[1, 1] += 3.0
    expect[1, 2] += 4.0
    expect[0, 0] += pdw
    np.testing.assert_allclose(H, expect, rtol=1e-10, atol=1e-12)
    # values override, unknown names are refused
    H2 = freq(ctrl.to_ss({"g": -1.0}), w)
    assert H2[1, 0, 0] == pytest.approx(-1.0)
    with pytest.raises(OptionError, match="unknown parameter 'gg'"):
        ctrl.to_ss({"gg": 1.0})


@pytest.mark.parametrize("with_d22", [False, True], ids=["D22=0", "D22!=0"])
def test_lower_lft_matches_frequency_response_formula(with_d22):
    """T = P11 + P12 K (I - P22 K)^-1 P21 at test frequencies, D22 = 0 and D22 != 0."""
    rng = np.random.default_rng(3)
    n, nw, nu, nz, ny = 4, 2, 2, 3, 2
    A = rng.normal(size=(n, n)) - 3 * np.eye(n)
    B = rng.normal(size=(n, nw + nu))
    C = rng.normal(size=(nz + ny, n))
    D = rng.normal(size=(nz + ny, nw + nu)) * 0.3
    if not with_d22:
        D[nz:, nw:] = 0.0
    gp = GeneralizedPlant(control.ss(A, B, C, D), nw=nw, nu=nu, ny=ny)
    ctrl = Controller([(PDT1("a", k=0.3, c=0.05, T=0.1), 0, 0), (StaticGain("K", 2, 2, value=[[0.1, -0.2], [0.05, 0.2]]),
                                                                   [0, 1], [0, 1])], ny=ny, nu=nu)
    Kss = ctrl.to_ss()
    Acl, Bcl, Ccl, Dcl = closed_loop(gp.partition(), (Kss.A, Kss.B, Kss.C, Kss.D))
    for w in (0.0, 0.7, 11.0):
        Pw = freq(gp.P, [w])[..., 0]
        Kw = freq(Kss, [w])[..., 0]
        P11, P12, P21, P22 = Pw[:nz, :nw], Pw[:nz, nw:], Pw[nz:, :nw], Pw[nz:, nw:]
        T = P11 + P12 @ Kw @ np.linalg.solve(np.eye(ny) - P22 @ Kw, P21)
        Tcl = Ccl @ np.linalg.solve(1j * w * np.eye(Acl.shape[0]) - Acl, Bcl) + Dcl
        np.testing.assert_allclose(Tcl, T, rtol=1e-9, atol=1e-12)


def test_casadi_gradient_matches_finite_differences():
    """The objective's gradient (casadi LFT derivatives + singular vectors at the ab13dd peak)."""
    gp = siso_plant()
    ctrl = pdt1_controller(T_fixed=False, k=2.0, c=0.1)
    prob = _Problem([gp], ctrl)
    tr = BoundedTransform(ctrl.free)
    obj = _Objective(prob, tr, -0.05)
    obj.phase = 2
    x = tr.to_x(np.array([2.0, 0.1, 0.05]))
    f, g, st = obj(x)
    assert st["alpha"] < -0.05
    h = 1e-6
    fd = np.array([(obj(x + h * e)[0] - obj(x - h * e)[0]) / (2 * h) for e in np.eye(x.size)])
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-7 * abs(f))
    # phase 1: gradient of the spectral abscissa
    obj.phase = 1
    a, ga, _ = obj(x)
    fd = np.array([(obj(x + h * e)[0] - obj(x - h * e)[0]) / (2 * h) for e in np.eye(x.size)])
    np.testing.assert_allclose(ga, fd, rtol=1e-4, atol=1e-8)


def test_transform_respects_bounds_and_round_trips():
    ps = [TunableParam("a", 0.3, -1.0, 2.0), TunableParam("b", 5.0, lower=1.0), TunableParam("c", -4.0, upper=0.0),
          TunableParam("d", 0.01, lower=1e-4, upper=1.0, log=True), TunableParam("e", 7.0), TunableParam("f", 2.0, log=True)]
    tr = BoundedTransform(ps)
    v0 = np.array([p.value for p in ps])
    v, dv = tr.to_v(tr.to_x(v0))
    np.testing.assert_allclose(v, v0, rtol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.normal(size=len(ps)) * 10
        v, dv = tr.to_v(x)
        assert -1 <= v[0] <= 2 and v[1] >= 1 and v[2] <= 0 and 1e-4 * (1 - 1e-12) <= v[3] <= 1 + 1e-12 and v[5] > 0
        h = 1e-6
        fd = (tr.to_v(x + h)[0] - tr.to_v(x - h)[0]) / (2 * h)
        np.testing.assert_allclose(dv, fd, rtol=1e-4, atol=1e-8)


# --------------------------------------------------------------------------- optimum of a SISO PDT1 loop

def _grid_optimum(gp, ctrl, amax):
    """Dense grid over (k, c) with T fixed, polished by Nelder-Mead on the exact norm."""
    def f(kc):
        v = {"C.k": kc[0], "C.c": kc[1]}
        r = closed_loop_norm(gp, ctrl, v)
        return r.gamma if r.abscissa <= amax else math.inf

    ks, cs = np.linspace(-2, 30, 65), np.linspace(-1.5, 3, 46)
    vals = np.array([[f((k, c)) for c in cs] for k in ks])
    i, j = np.unravel_index(np.argmin(vals), vals.shape)
    res = scipy.optimize.minimize(f, [ks[i], cs[j]], method="Nelder-Mead",
                                  options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
    return min(res.fun, vals[i, j]), vals


def test_siso_pdt1_reaches_grid_search_optimum():
    gp, ctrl = siso_plant(), pdt1_controller()
    best, vals = _grid_optimum(gp, ctrl, -0.05)
    r = hinfstruct(gp, ctrl, starts=3, seed=1, abscissa_max=-0.05)
    assert r.stable and r.margin_met
    assert r.gamma <= best * (1 + 1e-4)
    assert r.gamma >= best * (1 - 1e-3)  # the grid + polish is a true local search: no large gap
    assert r.values["T"] == 0.05  # fixed parameter untouched
    # the reported gamma is the exact norm of the returned controller
    assert r.gamma == pytest.approx(closed_loop_norm(gp, ctrl, r.values).gamma, rel=1e-12)
    d = r.to_dict()
    assert d["gamma"] == r.gamma and set(d["values"]) == {"C.k", "C.c", "T"}


def test_warm_start_determinism_and_userblock():
    gp, ctrl = siso_plant(), pdt1_controller(T_fixed=False)
    r1 = hinfstruct(gp, ctrl, starts=2, seed=5)
    r2 = hinfstruct(gp, ctrl, starts=2, seed=5)
    assert r1.values == r2.values and r1.gamma == r2.gamma
    warm = hinfstruct(gp, ctrl, starts=1, init=r1.values)
    assert warm.gamma <= r1.gamma * (1 + 1e-7)  # the optimizer evaluates the norm to 1e-8
    assert warm.iterations <= r1.iterations

    # the same PDT1 written as a user block (one function for numpy and casadi) gives the same optimum
    def fn(th):
        k, c, T = th[0], th[1], th[2]
        return [[-1 / T]], [[1]], [[-c / T ** 2]], [[k + c / T]]

    ub = UserBlock("U", ctrl.params, fn, n_in=1, n_out=1, n_states=1)
    ru = hinfstruct(gp, Controller([(ub, 0, 0)], 1, 1), starts=1, init=r1.values)
    assert ru.gamma == pytest.approx(warm.gamma, rel=1e-6)


def test_parallel_starts_give_the_serial_result(monkeypatch):
    """jobs only spreads the starts over processes: every start and the pick are the same."""
    import multiprocessing.process

    import mmtool.tuning.hinfstruct as hs

    gp, ctrl = siso_plant(), pdt1_controller(T_fixed=False)
    monkeypatch.setattr(hs, "_START_SECONDS", {})
    r1 = hinfstruct(gp, ctrl, starts=4, seed=3, jobs=1)
    monkeypatch.setattr(hs, "FORK_COST_S", 0.0)  # fork whatever a start costs
    started = []
    real_start = multiprocessing.process.BaseProcess.start

    def counting(self):
        started.append(self)
        real_start(self)

    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", counting)
    r2 = hinfstruct(gp, ctrl, starts=4, seed=3, jobs=2)
    assert len(started) == 1  # one worker process shared the starts with this one
    assert r1.values == r2.values and r1.gamma == r2.gamma and r1.starts == r2.starts
    assert r1.iterations == r2.iterations and r1.message == r2.message
    with pytest.raises(OptionError, match="jobs"):
        hinfstruct(gp, ctrl, starts=2, jobs=-1)


def test_pid_loop_with_bounds_and_worst_case_over_models():
    """Two plants (gain 4 and 8): the worst case is the max, no lower than either single design."""
    gpa = siso_plant(G=4 / ((s + 1) * (0.5 * s + 1) * (0.1 * s + 1)))
    gpb = siso_plant(G=8 / ((s + 1) * (0.5 * s + 1) * (0.1 * s + 1)))
    pid = PID("pid", kp=TunableParam("kp", 0.5, lower=0.0, upper=5.0), ki=TunableParam("ki", 0.1, lower=0.0),
              kd=0.0, Tf=TunableParam("Tf", 0.02, lower=0.01, upper=1.0, log=True))
    ctrl = Controller([(pid, 0, 0)], 1, 1)
    both = hinfstruct([gpa, gpb], ctrl, starts=3, seed=0, abscissa_max=-0.01)
    assert both.stable and len(both.gammas) == 2
    assert both.gamma == pytest.approx(max(both.gammas))
    for gp, g in zip([gpa, gpb], both.gammas):
        assert g == pytest.approx(closed_loop_norm(gp, ctrl, both.values).gamma, rel=1e-9)
    assert 0.0 <= both.values["kp"] <= 5.0 and both.values["ki"] >= 0 and 0.01 <= both.values["Tf"] <= 1.0
    for gp in (gpa, gpb):
        single = hinfstruct(gp, ctrl, starts=2, seed=0, abscissa_max=-0.01, init=both.values)
        assert single.gamma <= both.gamma * (1 + 1e-6)


# --------------------------------------------------------------------------- errors

def test_error_messages():
    with pytest.raises(OptionError, match=r"value=5.0 lies outside \[0.0, 1.0\]"):
        TunableParam("a", 5.0, 0.0, 1.0)
    with pytest.raises(OptionError, match=r"value=-1.0 lies outside \[0.0, inf\]"):
        TunableParam("T", -1.0, log=True)  # log-scaled: positive
    with pytest.raises(OptionError, match="log scaling needs value > 0 and lower >= 0"):
        TunableParam("T", 1.0, lower=-1.0, log=True)
    with pytest.raises(OptionError, match="lower=2.0 > upper=1.0"):
        TunableParam("a", 1.5, 2.0, 1.0)
    with pytest.raises(OptionError, match="needs 1 y-indices and 1 u-indices"):
        Controller([(Gain("g"), [0, 1], 0)], ny=2, nu=1)
    with pytest.raises(OptionError, match="out of range"):
        Controller([(Gain("g"), 3, 0)], ny=2, nu=1)
    with pytest.raises(OptionError, match="defined twice"):
        Controller([(Gain("g", 1.0), 0, 0), (Gain("g", 2.0), 0, 0)], ny=1, nu=1)
    with pytest.raises(DataError, match="P has 3 inputs but nw \\+ nu = 1 \\+ 1"):
        GeneralizedPlant(control.ss(-np.eye(1), np.ones((1, 3)), np.ones((2, 1)), np.zeros((2, 3))), nw=1, nu=1)
    gp, ctrl = siso_plant(), pdt1_controller()
    with pytest.raises(OptionError, match="abscissa_max=0.1"):
        hinfstruct(gp, ctrl, abscissa_max=0.1)
    with pytest.raises(OptionError, match="starts=-1"):
        hinfstruct(gp, ctrl, starts=-1)
    with pytest.raises(DataError, match="nu=1 controls but the controller drives 2"):
        hinfstruct(gp, Controller([(StaticGain("K", 2, 1), 0, [0, 1])], ny=1, nu=2))


def test_unstabilizable_plant_raises():
    """An unstable mode the control cannot reach: no start meets the margin."""
    A = np.diag([1.0, -1.0])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])  # w drives mode 1, u only mode 2
    C = np.array([[1.0, 1.0], [0.0, 1.0]])
    gp = GeneralizedPlant(control.ss(A, B, C, np.zeros((2, 2))), nw=1, nu=1, ny=1)
    with pytest.raises(UnstableError, match="no start found a controller with spectral abscissa <= -0.05"):
        hinfstruct(gp, Controller([(Gain("k", 0.0), 0, 0)], 1, 1), starts=2, max_iter=50)


def test_sof_loader_errors(tmp_path):
    with pytest.raises(DataError, match="'problems' object"):
        load_sof_problems({"x": 1}, source="f.json")
    good = {"A": [[-1.0]], "B1": [[1.0]], "B": [[1.0]], "C1": [[1.0]], "C": [[1.0]], "D11": [[0.0]],
            "D12": [[1.0]], "D21": [[0.0]]}
    assert load_sof_problems({"problems": {"P": good}})["P"].nu == 1
    bad = dict(good, B=[[1.0], [2.0]])
    with pytest.raises(DataError, match=r"f.json: problem 'P': B has shape \(2, 1\), expected \(1, 1\)"):
        load_sof_problems({"problems": {"P": bad}}, source="f.json")
    with pytest.raises(DataError, match=r"missing matrices \['D21'\]"):
        load_sof_problems({"problems": {"P": {k: v for k, v in good.items() if k != "D21"}}}, source="f.json")
    with pytest.raises(DataError, match="C1 is not a numeric matrix"):
        load_sof_problems({"problems": {"P": dict(good, C1=[["a"]])}}, source="f.json")


# --------------------------------------------------------------------------- COMPleib SOF problems

# Fast problems (seconds each); HE4 (24 gains, ~10 s) is run by benchmarks/hinfstruct_compleib.py.
FAST = {"AC2": 5, "HE1": 5, "AC15": 5, "REA1": 3, "HF2D11": 5}


def best_published(pr):
    vals = [v for v in pr.published.values() if isinstance(v, (int, float))]
    return min(vals) if vals else None


@pytest.mark.parametrize("name", list(FAST))
def test_compleib_sof_within_one_percent_of_published(shared_benchmarks, name):
    probs = load_sof_problems(read_json(shared_benchmarks / "sof_compleib.json"), source="sof_compleib.json")
    pr = probs[name]
    gp, ctrl = pr.plant(), pr.controller()
    r = hinfstruct(gp, ctrl, starts=FAST[name], seed=0, abscissa_max=-1e-3, max_iter=1000)
    assert r.stable and r.abscissa <= -1e-3 * (1 - 1e-6)
    # the reported gamma is the exact norm of the returned K, checked with the numpy bisection too
    K = ctrl.placements[0][0].matrix(r.values)
    M = pr.matrices
    Acl = M["A"] + M["B"] @ K @ M["C"]
    Bcl = M["B1"] + M["B"] @ K @ M["D21"]
    Ccl = M["C1"] + M["D12"] @ K @ M["C"]
    Dcl = M["D11"] + M["D12"] @ K @ M["D21"]
    from mmtool.tuning.hinfnorm import hinf_norm_bisection
    # (HE1 drives |K| towards infinity, closed-loop poles near -1e12: both methods lose digits)
    assert hinf_norm_bisection((Acl, Bcl, Ccl, Dcl)).gamma == pytest.approx(r.gamma, rel=1e-4)
    ref = best_published(pr)
    if ref is None:  # REA1: no value in the file; HIFOO / hinfstruct papers report about 0.90
        assert r.gamma < 0.95
    else:
        assert r.gamma <= 1.01 * ref


def _force_loop_plant(wco: float) -> GeneralizedPlant:
    """A 9-state, two-input force loop (macro + micro velocity actuators, flexure, contact) with a
    force-error weight of high-frequency gain 10: its optimum has several equal peaks."""
    wa, wm = 2 * np.pi * 27.0, 2 * np.pi * 3.2
    G1 = 1.3 * wa ** 2 / (s ** 2 + 2 * 0.45 * wa * s + wa ** 2)
    Gf = (30 * s + 15000) / (1.8 * s ** 2 + 30 * s + 15000 + 40000)
    Pm = control.append(control.ss(1.25 * wm ** 2 / (s + wm) ** 2 / s), control.ss(G1 * Gf / s))
    A, B, C = (np.asarray(M) for M in (Pm.A, Pm.B, Pm.C))
    n = A.shape[0]
    Fc = 40000.0 * (C[0] + C[1])
    P = control.ss(A, np.hstack([np.zeros((n, 1)), B]), np.vstack([-Fc / 20, np.zeros((1, n)), -Fc, C[1]]),
                   np.array([[1, 0, 0], [0, 0, 0.1], [20, 0, 0], [0, 0, 0]]))
    one = control.ss([], [], [], [[1.0]])
    Wf = control.ss((10 * s + wco) / (s + wco / 100))
    return GeneralizedPlant(control.append(Wf, one, one, one) * P, nw=1, nu=2, ny=2)


def test_multi_peak_optimum_matches_derivative_free_polish():
    """Several equal peaks at the optimum: Nelder-Mead on the exact norm does not improve the result."""
    gp = _force_loop_plant(2 * np.pi * 3.0)
    ctrl = Controller([(Gain("g_F_M", 1e-5), 0, 0), (Gain("g_F_mu", 6e-5), 0, 1),
                       (PDT1("G_x", k=-0.5, c=0.3, T=0.006, T_lower=1e-4, T_upper=1.0,
                             k_name="k_x", c_name="c_x", T_name="T_filter"), 1, 1)], ny=2, nu=2)
    r = hinfstruct(gp, ctrl, starts=1, abscissa_max=-0.05)
    assert r.stable and r.margin_met
    names = [p.name for p in ctrl.free]

    def f(x):
        q = closed_loop_norm(gp, ctrl, dict(zip(names, x)))
        return q.gamma if q.abscissa <= -0.05 else 1e30

    nm = scipy.optimize.minimize(f, [r.values[k] for k in names], method="Nelder-Mead",
                                 options={"maxfev": 1500, "xatol": 1e-12, "fatol": 1e-12})
    assert r.gamma <= nm.fun * (1 + 2e-5)
    # the optimum has three equal peaks (near 0.11, 13 and 121 rad/s) and an active margin; the
    # polish reaches it (10.279961 with casadi 3.7.2 and 3.8.2 alike).  Without a second-order
    # correction of the margin rows it stopped at 10.2850 or 10.2851 (depending on the casadi
    # version), where Nelder-Mead from that point may stall too, so the check above alone can miss it.
    assert r.abscissa == pytest.approx(-0.05, abs=1e-6)
    assert r.gamma < 10.2800
