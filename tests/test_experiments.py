"""Tests of the emulated experiments: metric functions on signals with known answers, the
experiments against closed-form / linear-model answers, the comparison table (the assembly
tasks: tests/test_assembly.py)."""

from __future__ import annotations

import sys
from pathlib import Path
import json
import math

import control
import numpy as np
import pytest

from mmtool.architectures.registry import check_gains
from mmtool.emulator.controllers import make_controller
from mmtool.emulator.experiments.bandwidth import BandwidthResult, bandwidth_experiment
from mmtool.emulator.experiments.collision import CollisionResult, collision_experiment, collision_metrics
from mmtool.emulator.experiments.common import Summary, in_contact_state
from mmtool.emulator.experiments.comparison import PAPER, comparison_table
from mmtool.emulator.experiments.trajectory import force_trajectory, trajectory_experiment, trajectory_metrics
from mmtool.emulator.metrics import (cutoff_hz, first_time, quintic, relative_improvement, rmse,
                                     settling_time, spiral)
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig
from mmtool.errors import DataError, OptionError
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

#: Hand-picked gains, stable on the default X plant (checked below with the emulator's linear model).
GAINS = {
    "unified": {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009},
    "lf": {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01},
    "rb": {"c_F": 2400.0},
}
AX = paper_plant().axis("x")
AZ = paper_plant().axis("z")
QUIET = EmulatorConfig(dt=1e-3)  # noise-free


def _closed_loop(axis, arch, g):
    """Continuous F_des -> F closed loop built from the emulator's linear in-contact model."""
    emu = AxisEmulator(axis, QUIET)
    P = emu.linear_ss(contact=True)  # inputs u_M, u_a, x_surf; outputs the state
    ke = axis.env.k_env
    C = np.zeros((2, 8))
    C[0, 2] = C[0, 6] = ke  # F = ke (xM + xp)   (surface at 0)
    C[1, 6] = 1.0           # xp
    A, B = P.A, P.B[:, :2]
    if arch == "rb":  # micro held: its (uncontrolled, unexcited) integrator mode is left out
        keep = [0, 1, 2, 6, 7]
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
    # controller: inputs [e_F, xp], outputs [u_M, u_a]; derivative filter s/(T s + 1) as one state
    if arch == "rb":
        Ak, Bk, Ck = np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0))
        Dk = np.array([[1 / g["c_F"], 0.0], [0.0, 0.0]])
    elif arch == "unified":
        T = g["T_filter"]
        Ak, Bk = np.array([[-1 / T]]), np.array([[0.0, -1 / T]])
        Ck = np.array([[0.0], [-g["c_x"] / T]])
        Dk = np.array([[1 / g["c_F_M"], 0.0], [1 / g["c_F_mu"], -g["k_x"] - g["c_x"] / T]])
    else:
        T = g["T_filter"]
        Ak, Bk = np.array([[-1 / T]]), np.array([[0.0, 1 / T]])
        Ck = np.array([[-g["k_d"] / T], [0.0]])
        Dk = np.array([[0.0, g["k_p"] + g["k_d"] / T], [1 / g["c_F"], 0.0]])
    # closed loop by hand: x' = A x + B u, u = K([F_des - F, xp])
    M = np.array([[-1.0, 0.0], [0.0, 1.0]])  # [e_F, xp] = M y + [F_des, 0]
    n, nk = A.shape[0], Ak.shape[0]
    Acl = np.block([[A + B @ Dk @ M @ C, B @ Ck], [Bk @ M @ C, Ak]])
    r = np.array([[1.0], [0.0]])
    Bcl = np.vstack([B @ Dk @ r, Bk @ r])
    Ccl = np.hstack([C[[0]], np.zeros((1, nk))])
    return control.ss(Acl, Bcl, Ccl, [[0.0]])


# --------------------------------------------------------------------------- metric functions
def test_first_order_step_times_and_rmse_match_closed_form():
    tau, dt = 0.2, 1e-4
    t = np.arange(0, 3, dt)
    y = 1 - np.exp(-t / tau)
    assert first_time(t, y, 0.95) == pytest.approx(tau * math.log(20), abs=dt)
    assert settling_time(t, y, 1.0, 0.05) == pytest.approx(tau * math.log(20), abs=dt)
    assert first_time(t, y, 1.5) is None
    assert first_time(t, -y, -0.5, above=False) == pytest.approx(tau * math.log(2), abs=dt)
    w = np.sin(2 * np.pi * 5 * t)
    assert rmse(3 * w) == pytest.approx(3 / math.sqrt(2), rel=1e-4)


def test_settling_time_counts_the_last_exit_and_unsettled_records():
    t = np.arange(10) * 0.1
    y = np.array([0, 0.5, 1.2, 0.97, 1.06, 1.0, 0.99, 1.01, 1.0, 1.0])
    assert settling_time(t, y, 1.0, 0.05) == pytest.approx(0.5)  # last outside at index 4
    assert settling_time(t, y, 1.0, 0.05, start=0.7) == pytest.approx(0.7)
    assert settling_time(t, np.r_[y[:-1], 2.0], 1.0, 0.05) is None
    with pytest.raises(OptionError, match="band must be > 0"):
        settling_time(t, y, 1.0, 0.0)


@pytest.mark.parametrize("num,den,expected", [
    ([1.0], [0.05, 1.0], 1 / (2 * math.pi * 0.05)),                              # first order
    ([(2 * math.pi * 7) ** 2], [1, math.sqrt(2) * 2 * math.pi * 7, (2 * math.pi * 7) ** 2], 7.0),  # Butterworth
    ([3.0], [1.0, 3.0], 3 / (2 * math.pi)),                                      # gain 1, pole 3 rad/s
], ids=["first-order", "butterworth-7Hz", "pole-3rad"])
def test_cutoff_of_known_transfer_functions(num, den, expected):
    assert cutoff_hz(num, den) == pytest.approx(expected, rel=1e-9)


def test_cutoff_rejects_an_integrator():
    with pytest.raises(DataError, match="DC gain"):
        cutoff_hz([1.0], [1.0, 0.0])


def test_relative_improvement_reproduces_the_papers_table():
    assert relative_improvement(0.11, 0.90, higher_is_better=False) == pytest.approx(87.8, abs=0.1)  # paper 88
    assert relative_improvement(17.34, 8.13, higher_is_better=True) == pytest.approx(113.3, abs=0.1)  # 113
    assert relative_improvement(1.51, 1.25, higher_is_better=False) == pytest.approx(-20.8, abs=0.1)  # -21
    assert relative_improvement(None, 1.0, higher_is_better=False) is None
    assert relative_improvement(1.0, 0.0, higher_is_better=False) is None


def test_quintic_and_force_profile():
    t = np.linspace(0, 1, 1001)
    y = quintic(t, 0.0, 1.0, 10.0, 20.0)
    assert y[0] == 10 and y[-1] == 20 and y[500] == pytest.approx(15.0)
    d = np.gradient(y, t)
    assert abs(d[0]) < 1e-3 and abs(d[-1]) < 1e-3 and np.max(d) == pytest.approx(18.75, rel=1e-3)
    tt = np.array([0.0, 0.99, 1.25, 2.0, 2.75, 3.0, 3.5])
    F = force_trajectory(tt, low=10, high=20, hold=1.5, transition=0.25, start=1.0)
    np.testing.assert_allclose(F, [10, 10, 20, 20, 20, 20 - 10 * quintic(0.25, 0, 0.25, 0, 1), 10], atol=1e-12)


def test_spiral_radius_and_speed():
    t = np.linspace(0, 20, 200001)
    x, y = spiral(t, pitch=0.5e-3, speed=2e-3)
    r = np.hypot(x, y)
    th = np.sqrt(4 * np.pi * 2e-3 * t / 0.5e-3)
    np.testing.assert_allclose(r, 0.5e-3 * th / (2 * np.pi), rtol=1e-12)
    v = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    assert v[-1000:].mean() == pytest.approx(2e-3, rel=1e-3)


def test_collision_metrics_on_a_synthetic_first_order_contact():
    dt, tau, t0 = 1e-4, 0.1, 0.3
    t = np.arange(0, 4, dt)
    F = np.where(t < t0, 0.0, 20.0 * (1 - np.exp(-(t - t0) / tau)))
    xp = np.where(t < 1.0, 1e-3, 1e-3 * np.exp(-(t - 1.0) / 0.2))
    m = collision_metrics(t, F, xp, F_des=20.0, rom_m=2.5e-3)
    assert m["t_contact"] == pytest.approx(t0 + tau * math.log(20 / 19.5), abs=dt)
    assert m["t_force"] == pytest.approx(t0 + tau * math.log(20), abs=dt)
    assert m["t_force_settled"] == pytest.approx(t0 + tau * math.log(20), abs=dt)
    # xp band 5 % of the ROM = 0.125 mm: xp reaches it at 1 + 0.2 ln 8; measured from t_force
    assert m["t_xp"] == pytest.approx(1.0 + 0.2 * math.log(8) - m["t_force"], abs=dt)
    e = 20.0 - F
    assert m["force_rmse"] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert collision_metrics(t, F, xp, F_des=20.0, rom_m=2.5e-3, has_xp=False)["t_xp"] is None


def test_trajectory_metrics_known_values():
    t = np.arange(0, 1, 1e-4)
    Fd = np.full_like(t, 10.0)
    F = Fd + np.sin(2 * np.pi * 10 * t)
    m = trajectory_metrics(Fd, F, 2e-5 * np.ones_like(t))
    assert m["max_force_error"] == pytest.approx(1.0, abs=1e-6)
    assert m["force_rmse"] == pytest.approx(1 / math.sqrt(2), rel=1e-6)
    assert m["xp_rmse"] == pytest.approx(2e-5) and m["overshoot"] == pytest.approx(1.0, abs=1e-6)
    assert trajectory_metrics(Fd, F, t, has_xp=False)["xp_rmse"] is None


def test_summary_ignores_missing_values():
    s = Summary.of([1.0, None, 3.0])
    assert (s.mean, s.n, s.n_missing) == (2.0, 2, 1) and s.std == pytest.approx(math.sqrt(2))
    assert Summary.of([None]).mean is None


# --------------------------------------------------------------------------- gains
def test_check_gains_names_the_missing_key():
    with pytest.raises(OptionError, match=r"g\.json: unified gains miss key 'c_x'"):
        check_gains("unified", {k: 1.0 for k in ("c_F_M", "c_F_mu", "k_x", "T_filter")}, source="g.json")
    with pytest.raises(OptionError, match="'c_F' must be a number"):
        check_gains("rb", {"c_F": "fast"})
    with pytest.raises(OptionError, match="architecture 'pid' unknown"):
        check_gains("pid", {})


# the gains-file tests moved to tests/test_file_contract.py (mmtool.contract.read_gains)


# --------------------------------------------------------------------------- experiments
@pytest.mark.parametrize("arch", ["unified", "lf", "rb"])
def test_hand_picked_gains_are_stable_on_the_linear_model(arch):
    cl = _closed_loop(AX, arch, GAINS[arch])
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert control.dcgain(cl) == pytest.approx(1.0, rel=1e-6)


def test_bandwidth_of_rb_matches_the_linear_closed_loop():
    cl = control.ss2tf(_closed_loop(AX, "rb", GAINS["rb"]))
    truth = cutoff_hz(cl.num[0][0], cl.den[0][0])
    r = bandwidth_experiment(AX, "rb", GAINS["rb"], runs=1, duration=20.0, order=(3, 2))
    assert isinstance(r, BandwidthResult) and r.order == (3, 2)
    assert r.runs[0].cutoff_hz == pytest.approx(truth, rel=0.02)
    assert r.runs[0].frf_cutoff_hz == pytest.approx(truth, rel=0.05)
    assert r.runs[0].fit_percent > 90
    d = r.to_dict()
    assert d["cutoff_hz"]["mean"] == r.runs[0].cutoff_hz and len(d["frf"]["f_hz"]) == len(d["frf"]["mag_db"])
    assert max(d["frf"]["f_hz"]) <= 50.0
    json.dumps(d)


def test_bandwidth_auto_order_picks_an_acceptable_model():
    r = bandwidth_experiment(AX, "rb", GAINS["rb"], runs=1, duration=15.0, order="auto", max_order=3)
    c = r.runs[0].candidates
    assert [x["n"] for x in c] == [1, 2, 3]
    best = max(x["fit_percent"] for x in c if x["acceptable"])
    chosen = next(x for x in c if (x["n"], x["m"]) == r.order)
    assert chosen["acceptable"] and chosen["fit_percent"] >= best - 0.5
    assert all(x["fit_percent"] < best - 0.5 for x in c if x["acceptable"] and x["n"] < r.order[0])


def test_bandwidth_rejects_bad_options():
    with pytest.raises(OptionError, match="amplitude 20 N must stay below the offset"):
        bandwidth_experiment(AX, "rb", GAINS["rb"], amplitude=20.0, offset=15.0)
    with pytest.raises(OptionError, match="order: give 'auto'"):
        bandwidth_experiment(AX, "rb", GAINS["rb"], order=(2, 2))


def _rb_free_contact_time(gap, cF, K, wc, F_des=20.0):
    """Closed form: the robot's critically damped velocity loop under the constant command F_des/c_F."""
    v = K * F_des / cF
    x = lambda t: v * (t - 2 / wc + math.exp(-wc * t) * (t + 2 / wc))  # noqa: E731
    from scipy.optimize import brentq
    return brentq(lambda t: x(t) - gap, 1e-6, 100.0)


@pytest.mark.parametrize("gap", [2e-3, 10e-3], ids=["inside-rom", "outside-rom"])
def test_rb_time_to_contact_matches_closed_form(gap):
    r = collision_experiment(AX, "rb", GAINS["rb"], gap=gap, runs=1, duration=1.5 if gap < 5e-3 else 2.0)
    tc = _rb_free_contact_time(gap, GAINS["rb"]["c_F"], AX.macro.K, AX.macro.wc)
    # the lagging flexure (micrometres) shifts contact by well under 3 ms
    assert r.runs[0].t_contact == pytest.approx(tc, abs=3e-3)
    assert r.runs[0].t_xp is None and r.summary["t_xp"].mean is None


def test_collision_runs_for_every_architecture_deterministically():
    res = {}
    for arch, g in GAINS.items():
        r = collision_experiment(AX, arch, g, gap=2e-3, runs=2, seed=3, duration=1.0)
        assert isinstance(r, CollisionResult) and [x.seed for x in r.runs] == [3, 4]
        assert r.inside_rom and r.summary["t_contact"].n == 2
        run = r.runs[0]
        assert 0 < run.t_contact <= run.t_force <= 1.0 and run.force_rmse > 0
        assert run.impact_velocity > 0
        res[arch] = r
    tr = res["rb"].trace  # first run, every TRACE_EVERY = 2nd sample (2 ms), the signals the report draws
    assert set(tr) == {"t", "F", "F_des", "xp"} and all(len(tr[k]) == 500 for k in ("t", "F", "F_des"))
    assert tr["xp"] == () and len(res["unified"].trace["xp"]) == 500  # rb holds its micro: no xp drawn
    assert tr["t"][1] == pytest.approx(2e-3) and set(tr["F_des"]) == {20.0}
    for a in GAINS:  # the drawn impact peak is the run's (within 1 %)
        assert max(res[a].trace["F"]) == pytest.approx(res[a].runs[0].max_force, rel=0.01)
    again = collision_experiment(AX, "lf", GAINS["lf"], gap=2e-3, runs=2, seed=3, duration=1.0)
    assert again.to_dict() == res["lf"].to_dict()
    json.dumps(res["unified"].to_dict())
    assert res["unified"].runs[0].t_contact < res["rb"].runs[0].t_contact


def test_trajectory_runs_and_rb_lags_most():
    out = {a: trajectory_experiment(AX, a, g, runs=1, cycles=1, hold=0.5) for a, g in GAINS.items()}
    assert out["rb"].runs[0].xp_rmse is None and out["unified"].runs[0].xp_rmse > 0
    assert max(out["lf"].trace["F_des"]) == pytest.approx(20.0) and min(out["lf"].trace["F_des"]) == 10.0
    for a in GAINS:
        s = out[a].summary
        assert 0 < s["force_rmse"].mean < s["max_force_error"].mean < 10.0
    assert out["rb"].summary["max_force_error"].mean > 2 * out["unified"].summary["max_force_error"].mean


def test_in_contact_state_is_at_rest_for_every_architecture():
    init, surf = in_contact_state(AX, 15.0)
    emu = AxisEmulator(AX, QUIET)
    for arch, g in GAINS.items():
        rec = emu.run(make_controller(arch, g, dt=1e-3, F_des=15.0), 0.2, surface=surf, initial=init)
        np.testing.assert_allclose(rec.true["F"], 15.0, atol=1e-9)


def test_comparison_table_from_results():
    col = {a: collision_experiment(AX, a, g, gap=2e-3, runs=1, duration=1.0) for a, g in GAINS.items()}
    tab = comparison_table({"collision_inside": col})
    row = tab.row("collision_inside", "t_contact")
    vals = {a: col[a].summary["t_contact"].mean for a in GAINS}
    assert row.values == vals
    assert row.improvement["rb"] == pytest.approx(100 * (vals["rb"] - vals["unified"]) / vals["rb"])
    assert row.paper == {"unified": 0.11, "lf": 0.33, "rb": 0.90}
    assert tab.row("bandwidth", "cutoff_hz").values == {"unified": None, "lf": None, "rb": None}
    lines = tab.to_csv().splitlines()
    assert len(lines) == 1 + len(PAPER) and lines[0].startswith("experiment,metric,unit,unified,lf,rb")
    xp_row = next(ln for ln in lines if ln.startswith("collision_inside,t_xp"))
    assert xp_row.split(",")[5] == ""  # rb has no xp
    json.dumps(tab.to_dict())
