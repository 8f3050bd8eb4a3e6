"""Emulator: linear behaviour against python-control, contact, end stops, limits, timing, noise."""

from __future__ import annotations

import sys
from pathlib import Path
import math
from dataclasses import replace

import control
import numpy as np
import pytest

from mmtool.errors import OptionError
from mmtool.models import Flexure
from mmtool.emulator.controllers import CommandPlayer, make_controller
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig, State
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_axis  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

DT = 1e-3
LINEAR = EmulatorConfig(dt=DT, end_stops=False, velocity_limit=False)


@pytest.fixture(scope="module")
def ax():
    return paper_axis("x")


def _sine_fit(t, y, f):
    """Amplitude and phase [rad] of y = a sin + b cos + offset."""
    w = 2 * np.pi * f
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(A, y, rcond=None)[0]
    return math.hypot(a, b), math.atan2(b, a)


def _dfr(G, f, dt):
    Gd = control.c2d(G, dt, "zoh")
    return complex(Gd(np.exp(1j * 2 * np.pi * f * dt)))


def _angle_diff(a, b):
    return (a - b + np.pi) % (2 * np.pi) - np.pi


CASES = {
    # name: (input, output, in contact, transfer function builder)
    "macro u_M->vM": ("u_M", "vM", False, lambda ax: ax.macro.tf()),
    "micro u_a->va": ("u_a", "va", False, lambda ax: ax.micro_active.tf()),
    "micro u_a->xp contact": ("u_a", "xp", True, lambda ax: ax.micro_tf()),
    "macro u_M->F contact": ("u_M", "F", True,
                             lambda ax: ax.env.k_env * ax.flexure.tf(ax.k_env) * ax.macro.tf()
                             * control.tf([1], [1, 0])),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
@pytest.mark.parametrize("f", [2.0, 10.0, 25.0, 50.0], ids=lambda f: f"{f:g}Hz")
def test_sinusoidal_steady_state_matches_transfer_function(ax, case, f):
    inp, out, contact, build = CASES[case]
    em = AxisEmulator(ax, LINEAR)
    n = 4000
    t = np.arange(n) * DT
    amp = 1e-3 if contact else 0.05
    u = amp * np.sin(2 * np.pi * f * t)
    surface = em.surface_for_preload(30.0) if contact else None
    uM, ua = (u, 0.0) if inp == "u_M" else (0.0, u)
    rec = em.run_open_loop(uM, ua, surface=surface, seed=None)
    if contact:
        assert rec.true["contact"].all()
    y = rec.true[out]
    last = slice(n - 1000, n)  # an integer number of periods of every tested frequency
    mag, ph = _sine_fit(t[last], y[last], f)
    H = _dfr(build(ax), f, DT)
    assert mag / amp == pytest.approx(abs(H), rel=1e-7)
    assert abs(_angle_diff(ph, np.angle(H))) < 1e-7
    # and the continuous model, up to the half-sample delay of the hold
    Hc = complex(build(ax)(2j * np.pi * f))
    assert mag / amp == pytest.approx(abs(Hc), rel=2e-2 * max(1.0, f / 10))
    assert abs(_angle_diff(ph + np.pi * f * DT, np.angle(Hc))) < 2e-2


@pytest.mark.parametrize("which", ["macro", "micro_active"])
def test_step_response_matches_control(ax, which):
    em = AxisEmulator(ax, LINEAR)
    n = 600
    T = np.arange(n) * DT
    if which == "macro":
        rec = em.run_open_loop(np.ones(n), 0.0, seed=None)
        y, G = rec.true["vM"], ax.macro.tf()
    else:
        rec = em.run_open_loop(0.0, np.ones(n), seed=None)
        y, G = rec.true["va"], ax.micro_active.tf()
    ref = control.step_response(G, T).outputs
    assert np.max(np.abs(y - ref)) < 1e-10 * np.max(np.abs(ref))


def test_micro_step_in_contact_matches_control(ax):
    em = AxisEmulator(ax, LINEAR)
    n = 800
    T = np.arange(n) * DT
    surface = em.surface_for_preload(20.0)
    rec = em.run_open_loop(0.0, np.full(n, 0.002), surface=surface, seed=None)
    assert rec.true["contact"].all()
    ref = control.step_response(ax.micro_tf(), T).outputs * 0.002
    y = rec.true["xp"] - rec.true["xp"][0]
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


def test_scan_and_stepping_loop_agree(ax):
    em = AxisEmulator(ax, replace(LINEAR, noise_F=0.1, noise_xp=1e-6))
    rng = np.random.default_rng(3)
    uM, ua = 0.01 * rng.standard_normal(1500), 0.01 * rng.standard_normal(1500)
    surface = em.surface_for_preload(25.0)
    fast = em.run_open_loop(uM, ua, surface=surface, seed=7)
    slow = em.run(CommandPlayer(uM, ua), 1.5, surface=surface, seed=7)
    for k in ("xM", "xp", "xa", "vp", "F"):
        np.testing.assert_allclose(fast.true[k], slow.true[k], rtol=0, atol=1e-12 * (1 + np.abs(slow.true[k]).max()))
    np.testing.assert_allclose(fast.measured["F"], slow.measured["F"], atol=1e-9)


def _energy(ax, rec, surface):
    m, k, ke = ax.flexure.m, ax.flexure.k, ax.k_env
    pen = np.maximum(rec.true["xM"] + rec.true["xp"] - surface, 0.0)
    return 0.5 * m * rec.true["vp"] ** 2 + 0.5 * k * (rec.true["xp"] - rec.true["xa"]) ** 2 + 0.5 * ke * pen ** 2


def test_bounce_conserves_energy_without_damping_and_locates_contact(ax):
    axc = replace(ax, flexure=Flexure(m=1.8, c=0.0, k=15e3))
    em = AxisEmulator(axc, LINEAR)
    v0, d = 0.2, 0.5e-3
    surface = d
    rec = em.run(CommandPlayer(0.0, 0.0), 2.0, surface=surface, initial=State(xp=0.0, vp=v0), seed=None)
    c = rec.true["contact"]
    assert 20 < np.count_nonzero(np.diff(c.astype(int)) == 1) < 40  # many bounces
    E = _energy(axc, rec, surface)
    assert np.max(np.abs(E / E[0] - 1)) < 1e-9
    # force: zero out of contact, k_env * penetration in contact
    pen = rec.true["xM"] + rec.true["xp"] - surface
    assert np.all(rec.true["F"][~c] == 0.0) and np.all(pen[~c] <= 1e-15)
    np.testing.assert_allclose(rec.true["F"][c], axc.k_env * pen[c], rtol=1e-12)
    assert np.all(rec.true["F"] >= 0.0)
    # first contact instant and the motion in contact agree with the analytic solution
    w1 = math.sqrt(15e3 / 1.8)
    tc = math.asin(d * w1 / v0) / w1
    vc = v0 * math.cos(w1 * tc)
    w2 = math.sqrt((15e3 + axc.k_env) / 1.8)
    xeq = axc.k_env * d / (15e3 + axc.k_env)
    i0 = int(np.argmax(c))
    i1 = i0 + int(np.argmax(~c[i0:]))
    tt = rec.t[i0:i1] - tc
    x_ref = xeq + (d - xeq) * np.cos(w2 * tt) + vc / w2 * np.sin(w2 * tt)
    np.testing.assert_allclose(rec.true["xp"][i0:i1], x_ref, rtol=0, atol=1e-12)


def test_bounce_with_damping_never_gains_energy(ax):
    em = AxisEmulator(ax, LINEAR)
    surface = 0.3e-3
    rec = em.run(CommandPlayer(0.0, 0.0), 1.5, surface=surface, initial=State(xp=0.0, vp=0.25), seed=None)
    assert np.count_nonzero(np.diff(rec.true["contact"].astype(int)) == 1) >= 3
    E = _energy(ax, rec, surface)
    assert np.all(np.diff(E) <= 1e-12 * E[0])
    assert E[-1] < 0.5 * E[0]


def test_contact_and_release_with_the_macro(ax):
    em = AxisEmulator(ax, EmulatorConfig(dt=DT))
    n = 2500
    t = np.arange(n) * DT
    uM = 0.004 * np.sin(2 * np.pi * 0.5 * t) * (t < 2.0)  # forward, then back
    rec = em.run_open_loop(uM, 0.0, surface=1.0e-3, seed=None)
    c = rec.true["contact"]
    assert c.any() and (~c).any() and not c[-1]
    pen = rec.true["xM"] + rec.true["xp"] - 1.0e-3
    assert np.array_equal(c, pen > 0)
    assert np.all(rec.true["F"][~c] == 0)
    np.testing.assert_allclose(rec.true["F"][c], ax.k_env * pen[c], rtol=1e-12)
    assert rec.true["F"].max() > 10.0


def test_end_stops_saturate_position_and_velocity(ax):
    em = AxisEmulator(ax, EmulatorConfig(dt=DT))
    n = 400
    k = np.arange(n)
    ua = np.where(k < 200, 0.1, np.where(k < 220, -0.05, 0.0))
    rec = em.run_open_loop(0.0, ua, seed=None)
    xa, va, stop = rec.true["xa"], rec.true["va"], rec.true["end_stop"]
    rom = ax.rom_m
    assert np.all(np.abs(xa) <= rom * (1 + 1e-12))
    assert np.any(stop == 1)
    assert np.all(xa[stop == 1] == rom) and np.all(va[stop == 1] == 0.0)
    assert stop[-1] == 0 and xa[-1] < rom  # left the stop when the command reversed
    # the stop is inelastic: hitting it removes energy from the active side, never adds
    free = AxisEmulator(ax, replace(EmulatorConfig(dt=DT), end_stops=False)).run_open_loop(0.0, ua, seed=None)
    assert np.max(np.abs(va)) <= np.max(np.abs(free.true["va"])) + 1e-15


def test_velocity_limit_clips_micro_command(ax):
    em = AxisEmulator(ax, EmulatorConfig(dt=DT, end_stops=False))
    rec = em.run_open_loop(0.0, np.full(500, 0.5), seed=None)
    assert np.all(rec.commands["u_a_applied"] == ax.v_max)
    assert np.all(rec.commands["u_a"] == 0.5)
    assert rec.true["va"][-1] == pytest.approx(ax.micro_active.K * ax.v_max, rel=1e-6)
    em2 = AxisEmulator(ax, EmulatorConfig(dt=DT, macro_v_max=0.05))
    r2 = em2.run_open_loop(np.full(100, 0.2), 0.0, seed=None)
    assert np.all(r2.commands["u_M_applied"][1:] == 0.05)


def test_robot_period_and_delay(ax):
    cfg = EmulatorConfig(dt=DT, substeps=2, robot_period=4e-3, robot_delay=2.5e-3)
    em = AxisEmulator(ax, cfg)
    n = 300
    rng = np.random.default_rng(0)
    u = rng.standard_normal(n) * 0.01
    fast = em.run_open_loop(u, 0.0, seed=None)
    slow = em.run(CommandPlayer(u, 0.0), n * DT, seed=None)
    np.testing.assert_allclose(fast.true["vM"], slow.true["vM"], atol=1e-15)
    np.testing.assert_array_equal(fast.commands["u_M_applied"], slow.commands["u_M_applied"])
    # reference: command sampled every 4 ms, applied 2.5 ms later, held, through G_M (exact, h = 0.5 ms)
    h = 0.5e-3
    steps = np.arange(2 * n)
    tick = ((steps - 5) // 8) * 8
    u_app = np.where(steps >= 5, u[np.clip(tick, 0, None) // 2], 0.0)
    ref = control.forced_response(control.c2d(ax.macro.tf(), h, "zoh"), T=steps * h, U=u_app).outputs
    np.testing.assert_allclose(fast.true["vM"], ref[::2], atol=1e-12)
    with pytest.raises(OptionError, match="robot_delay.*not a multiple"):
        EmulatorConfig(dt=DT, robot_delay=0.3e-3)


def test_noise_quantization_and_seeds(ax):
    cfg = EmulatorConfig(dt=DT, noise_F=0.1, lsb_F=0.01, noise_xp=2e-6, lsb_x=1e-7, noise_vM=1e-3, lsb_v=1e-5)
    em = AxisEmulator(ax, cfg)
    surface = em.surface_for_preload(10.0)
    a = em.run_open_loop(0.0, 0.0, duration=5.0, surface=surface, seed=1)
    b = em.run_open_loop(0.0, 0.0, duration=5.0, surface=surface, seed=1)
    c = em.run_open_loop(0.0, 0.0, duration=5.0, surface=surface, seed=2)
    np.testing.assert_array_equal(a.measured["F"], b.measured["F"])
    assert not np.array_equal(a.measured["F"], c.measured["F"])
    err = a.measured["F"] - a.true["F"]
    assert np.std(err) == pytest.approx(0.1, rel=0.05)
    q = a.measured["F"] / 0.01
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)
    qx = a.measured["xp"] / 1e-7
    np.testing.assert_allclose(qx, np.round(qx), atol=1e-6)
    assert np.std(a.measured["xp"] - a.true["xp"]) == pytest.approx(2e-6, rel=0.05)


def test_rb_closed_loop_matches_sampled_data_model(ax):
    """Timing semantics: measurement at t_k, command held over [t_k, t_k+1)."""
    cF = 3000.0
    em = AxisEmulator(ax, LINEAR)
    surface = em.surface_for_preload(5.0)
    ctrl = make_controller("rb", {"c_F": cF}, dt=DT, F_des=15.0)
    rec = em.run(ctrl, 2.0, surface=surface, seed=None)
    assert rec.true["contact"].all()
    P = ax.env.k_env * ax.flexure.tf(ax.k_env) * ax.macro.tf() * control.tf([1], [1, 0])
    Pd = control.c2d(P, DT, "zoh")
    T = control.feedback(Pd / cF, 1)
    ref = 5.0 + 10.0 * control.step_response(T, rec.t).outputs
    np.testing.assert_allclose(rec.true["F"], ref, atol=1e-8)
    assert rec.true["F"][-1] == pytest.approx(15.0, abs=1e-3)


@pytest.mark.parametrize("arch,g", [
    ("unified", {"c_F_M": 3000.0, "c_F_mu": 1000.0, "k_x": 10.0, "c_x": 0.05, "T_filter": 0.01}),
    ("lf", {"c_F": 1000.0, "k_p": 2.0, "k_d": 0.2, "T_filter": 0.01}),
], ids=["unified", "lf"])
def test_closed_loop_matches_discrete_linear_model(ax, arch, g):
    """The discrete controllers + emulator equal python-control's sampled-data closed loop
    (plant c2d zoh, controller built independently from the contract gains)."""
    em = AxisEmulator(ax, LINEAR)
    surface = em.surface_for_preload(10.0)
    x0 = em.rest_state(surface=surface)
    ctrl = make_controller(arch, g, dt=DT, F_des=lambda t: 15.0, xp_des=x0.xp)
    rec = em.run(ctrl, 1.5, surface=surface, seed=None)
    assert rec.true["contact"].all()
    A, B = em._continuous(True, 0)
    C = np.zeros((2, 8))
    C[0, 2] = C[0, 6] = ax.k_env  # F (deviation from the preload)
    C[1, 6] = 1.0                  # xp
    Pd = control.c2d(control.ss(A, B[:, :2], C, np.zeros((2, 2))), DT, "zoh")
    D = control.c2d(control.tf([1, 0], [g["T_filter"], 1]), DT, "tustin")
    one, zero = control.tf([1.0], [1.0], DT), control.tf([0.0], [1.0], DT)
    if arch == "unified":  # u = K [e_F; xp_des - xp]
        K = [[one * (1 / g["c_F_M"]), zero], [one * (1 / g["c_F_mu"]), one * g["k_x"] + D * g["c_x"]]]
    else:
        K = [[zero, -(one * g["k_p"] + D * g["k_d"])], [one * (1 / g["c_F"]), zero]]
    T = control.feedback(Pd * control.ss(control.combine_tf(K)), np.eye(2))
    ref = np.asarray(control.step_response(T, T=rec.t, input=0).outputs).reshape(2, -1)
    np.testing.assert_allclose(rec.true["F"], 10.0 + 5.0 * ref[0], atol=1e-9)
    np.testing.assert_allclose(rec.true["xp"], x0.xp + 5.0 * ref[1], atol=1e-13)


@pytest.mark.parametrize("arch,gains", [
    ("unified", {"c_F_M": 3000.0, "c_F_mu": 1000.0, "k_x": 10.0, "c_x": 0.05, "T_filter": 0.01}),
    ("lf", {"c_F": 1000.0, "k_p": 2.0, "k_d": 0.2, "T_filter": 0.01}),
    ("rb", {"c_F": 3000.0}),
], ids=["unified", "lf", "rb"])
def test_closed_loop_reaches_force_and_centres_micro(ax, arch, gains):
    cfg = EmulatorConfig(dt=DT, noise_F=0.02, noise_xp=0.5e-6)
    em = AxisEmulator(ax, cfg)
    ctrl = make_controller(arch, gains, dt=DT, F_des=20.0, xp_des=0.0)
    rec = em.run(ctrl, 6.0, surface=1.0e-3, seed=0)  # collision inside the ROM
    F = rec.true["F"][-500:]
    assert abs(np.mean(F) - 20.0) < 0.2
    if arch != "rb":
        assert abs(np.mean(rec.true["xp"][-500:])) < 1e-4
    assert np.all(np.abs(rec.true["xa"]) <= ax.rom_m * (1 + 1e-12))


def test_pdt1_block_is_tustin_of_the_continuous_law():
    """The emulator's PDT1 difference equation is python-control's Tustin map of k + c s/(T s + 1)."""
    g = {"c_F": 1000.0, "k_p": 2.0, "k_d": 0.2, "T_filter": 0.01}
    ctrl = make_controller("lf", g, dt=DT)
    blk = {b.name: b for b in ctrl.discrete.blocks}["position_macro"]
    ref = control.c2d(control.tf([g["k_p"] * g["T_filter"] + g["k_d"], g["k_p"]], [g["T_filter"], 1]), DT, "tustin")
    z = np.exp(1j * np.array([1.0, 30.0, 300.0]) * DT)
    np.testing.assert_allclose(np.polyval(blk.b, z) / np.polyval(blk.a, z), ref(z), rtol=1e-12)


def test_controller_errors():
    with pytest.raises(OptionError, match="gains: unified gains miss key 'k_x'"):
        make_controller("unified", {"c_F_M": 1.0, "c_F_mu": 1.0, "c_x": 0.0, "T_filter": 0.01}, dt=DT)
    with pytest.raises(OptionError, match="architecture 'pid' unknown"):
        make_controller("pid", {}, dt=DT)
    with pytest.raises(OptionError, match="'c_F' = 0 is not allowed"):
        make_controller("rb", {"c_F": 0.0}, dt=DT)
    with pytest.raises(OptionError, match="'T_filter' must be a finite time constant > 0 s"):
        make_controller("lf", {"c_F": 1.0, "k_p": 1.0, "k_d": 0.1, "T_filter": 0.0}, dt=DT)
    ctrl = make_controller("rb", {"c_F": math.inf}, dt=DT)
    from mmtool.emulator.plant import Measurement
    assert ctrl(0.0, Measurement(0, 5.0, 0, 0, 0, 0, 0)) == (0.0, 0.0)


def test_config_and_run_errors(ax):
    with pytest.raises(OptionError, match="dt: must be a positive"):
        EmulatorConfig(dt=0.0)
    with pytest.raises(OptionError, match="substeps"):
        EmulatorConfig(substeps=0)
    with pytest.raises(OptionError, match="noise_F"):
        EmulatorConfig(noise_F=-1.0)
    em = AxisEmulator(ax)
    with pytest.raises(OptionError, match="duration must be a positive"):
        em.run(CommandPlayer(), -1.0)
    with pytest.raises(OptionError, match="outside the range of motion"):
        em.run(CommandPlayer(), 0.1, initial=State(xa=0.01))
    with pytest.raises(OptionError, match="equally long"):
        em.run_open_loop(np.zeros(10), np.zeros(11))
    with pytest.raises(OptionError, match="non-finite commands .* at t = 0.002 s"):
        em.run(lambda t, m: (0.0, math.nan if t > 1.5e-3 else 0.0), 0.01)
    rec = em.run(CommandPlayer(), 0.01)
    with pytest.raises(ValueError):
        rec.true["xp"][0] = 1.0  # recordings are read-only


def test_recording_csv_is_atomic_and_deterministic(ax, tmp_path):
    em = AxisEmulator(ax, EmulatorConfig(noise_vM=1e-3))
    rec = em.run_open_loop(np.full(50, 0.01), 0.0, seed=4)
    p1 = rec.to_csv(tmp_path / "a.csv.gz", columns={"u": "u_M", "v": "vM"})
    p2 = rec.to_csv(tmp_path / "b.csv.gz", columns={"u": "u_M", "v": "vM"})
    assert p1.read_bytes() == p2.read_bytes()
    import gzip
    lines = gzip.decompress(p1.read_bytes()).decode().splitlines()
    assert lines[0] == "u,v" and len(lines) == 51
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(OptionError, match="no channel 'nope'"):
        rec.to_csv(tmp_path / "c.csv", columns=["nope"])
