"""The robot interface in the loop: the plant's interface, the synthesis model's command delays,
margins on the sampled loop, the delay-margin requirement, the emulator's default (docs/tuning.md
section 9, docs/models.md section 9)."""

from __future__ import annotations

import sys
from pathlib import Path

import json
import math

import control
import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.architectures.registry import get
from mmtool.cli import app
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig
from mmtool.errors import InfeasibleError, OptionError, PlantError
from mmtool.models import AxisPlant, Plant, RobotInterface
from mmtool.tuning.interface import (CommandLag, SampledInterface, pade_order, pade_phase_error_deg,
                                     pade_ss)
from mmtool.tuning.margins import loop_margins, sampled_loop
from mmtool.tuning.plant import PLANT_INPUTS, PLANT_OUTPUTS, physical_plant
from mmtool.tuning.tune import tune
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

RUNNER = CliRunner()


@pytest.fixture(scope="module")
def ax():
    return paper_plant().axis("x")


# ----------------------------------------------------------------------------- the plant's interface

def test_plant_json_round_trip_and_default(ax):
    a = ax.with_robot(0.008, 0.002)
    d = a.to_dict()
    assert d["robot"] == {"period_s": 0.008, "delay_s": 0.002}
    assert AxisPlant.from_dict(d).robot == RobotInterface(0.008, 0.002)
    plain = {k: v for k, v in d.items() if k != "robot"}
    b = AxisPlant.from_dict(plain)
    assert b.robot is None and b.interface == RobotInterface(None, 0.0)
    assert AxisPlant.from_dict(dict(plain, robot={"period_s": None, "delay_s": 0.0})).robot.period_s is None


@pytest.mark.parametrize("robot, match", [
    ({"period_s": -0.008, "delay_s": 0.0}, r"axes\.x\.robot\.period_s: must be > 0 s, got -0\.008"),
    ({"period_s": 0.008, "delay_s": float("nan")}, r"robot\.delay_s: must be finite"),
    ({"period_s": 0.008, "delay_s": -1e-3}, r"robot\.delay_s: must be >= 0 s"),
    ({"period_s": 0.008}, r"robot: missing key 'delay_s'"),
    ({"period_s": 0.008, "delay_s": 0, "latency": 1}, r"robot: unknown key 'latency'"),
    ("8 ms", r"robot: expected an object"),
], ids=["negative-period", "nan-delay", "negative-delay", "missing-delay", "unknown-key", "not-an-object"])
def test_bad_interface_in_plant_json(ax, robot, match):
    d = paper_plant().to_dict()
    d["axes"]["x"]["robot"] = robot
    with pytest.raises(PlantError, match=match):
        Plant.from_dict(d, "p.json")


# ----------------------------------------------------------------------------- Padé and the delayed plant

@pytest.mark.parametrize("order", [1, 2, 3, 5])
def test_pade_state_space_is_the_approximant(order):
    tau = 6e-3
    A, B, C, D = pade_ss(tau, order)
    num, den = control.pade(tau, order)
    w = np.array([1.0, 30.0, 300.0, 3000.0])
    ref = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    got = np.array([(C @ np.linalg.solve(1j * x * np.eye(order) - A, B) + D)[0, 0] for x in w])
    np.testing.assert_allclose(got, ref, rtol=1e-9)
    np.testing.assert_allclose(np.abs(got), 1.0, rtol=1e-9)  # all-pass


def test_pade_order_meets_the_bound():
    tau, w = 6e-3, 2 * math.pi * 40.0
    n = pade_order(tau, w, tol_deg=1.0)
    assert pade_phase_error_deg(tau, n, w) <= 1.0
    assert n == 1 or pade_phase_error_deg(tau, n - 1, w) > 1.0
    assert pade_phase_error_deg(tau, 1, 2 * math.pi * 1.0) < 1e-3


def test_delayed_plant_is_the_plant_times_the_pade(ax):
    lag = CommandLag(macro_s=6e-3, micro_s=5e-4, macro_order=3, micro_order=2)
    p0, p1 = physical_plant(ax), physical_plant(ax, lag=lag)
    assert p1.A.shape[0] == p0.A.shape[0] + 5
    w = 2 * math.pi * np.array([0.5, 5.0, 50.0])
    for cmd, out, (tau, n) in (("u_M", "v_M", (6e-3, 3)), ("u_a", "v_a", (5e-4, 2))):
        i, o = PLANT_INPUTS.index(cmd), PLANT_OUTPUTS.index(out)
        num, den = control.pade(tau, n)
        for x in w:
            h0 = (p0.C[o] @ np.linalg.solve(1j * x * np.eye(p0.A.shape[0]) - p0.A, p0.B[:, i]))
            h1 = (p1.C[o] @ np.linalg.solve(1j * x * np.eye(p1.A.shape[0]) - p1.A, p1.B[:, i]))
            assert h1 == pytest.approx(h0 * np.polyval(num, 1j * x) / np.polyval(den, 1j * x), rel=1e-8)
        # the command output stays the controller's command
        assert p1.D[PLANT_OUTPUTS.index(cmd), i] == 1.0


# ----------------------------------------------------------------------------- the sampled loop

def _python_control_loop(axis, arch, gains, period, delay, T=1e-3, command="u_M"):
    """The sampled loop rebuilt with python-control alone: ZOH plant, Tustin controller, z^-D and
    the hold's baseband response on the macro command; broken at ``command``."""
    spec = get(arch)
    pp = physical_plant(axis, micro=spec.uses_micro)
    cols = [PLANT_INPUTS.index(c) for c in spec.commands]
    Cy, _ = pp.signal_rows(spec.measurements)
    P = control.c2d(control.ss(pp.A, pp.B[:, cols], Cy, np.zeros((Cy.shape[0], len(cols)))), T, "zoh")
    K = control.c2d(control.ss(*spec.matrices(gains)), T, "tustin")
    n, D = int(round(period / T)), int(round(delay / T))
    hold = control.tf([1.0 / n] * n, [1.0] + [0.0] * (n - 1), T)
    lagd = control.tf([1.0], [1.0] + [0.0] * D, T) if D else control.tf([1.0], [1.0], T)
    mac = control.ss(lagd * hold)
    nu = len(cols)
    iM = list(spec.commands).index("u_M")
    W = control.append(*[mac if j == iM else control.ss([], [], [], [[1.0]], T) for j in range(nu)])
    Tsys = K * P * W  # command in -> command out
    i = list(spec.commands).index(command)
    if nu == 1:
        return -Tsys
    E = np.zeros((nu, nu))
    for j in range(nu):
        if j != i:
            E[j, j] = 1.0
    Tc = control.feedback(Tsys, control.ss([], [], [], E, T), sign=1)
    return -Tc[i, i]


def _delay_margin(L):
    w = 2 * math.pi * np.logspace(-4, math.log10(0.5 / L.dt * 0.9999), 3000)
    H = np.asarray(L(np.exp(1j * w * L.dt))).ravel()
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(H, w), returnall=True)
    pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
    keep = (wgc > 0) & (wgc < math.pi / L.dt)
    return float(np.min(np.radians(np.mod(pm[keep], 360.0)) / wgc[keep])) if keep.any() else math.inf


LF_MANUAL = {"c_F": 1045.15, "k_p": 61.85, "k_d": 6.185, "T_filter": 0.01}
UNIFIED = {"c_F_M": 1668.1, "c_F_mu": 563.1, "k_x": 0.956, "c_x": -0.920, "T_filter": 0.0086}


@pytest.mark.parametrize("arch, gains, period, delay, command", [
    ("lf", LF_MANUAL, 1e-3, 0.0, "u_M"),
    ("lf", LF_MANUAL, 1e-3, 0.0, "u_a"),
    ("unified", UNIFIED, 8e-3, 2e-3, "u_M"),
    ("unified", UNIFIED, 8e-3, 2e-3, "u_a"),
    ("rb", {"c_F": 2664.8}, 8e-3, 16e-3, "u_M"),
], ids=["lf-ideal-macro", "lf-ideal-micro", "unified-8ms-2ms-macro", "unified-8ms-2ms-micro", "rb-8ms-16ms"])
def test_margins_agree_with_python_control(ax, arch, gains, period, delay, command):
    si = SampledInterface.of(RobotInterface(period, delay))
    m = loop_margins(ax, arch, gains, si)
    L = _python_control_loop(ax, arch, gains, period, delay, command=command)
    name = {"u_M": "macro", "u_a": "micro"}[command]
    w = 2 * math.pi * np.array([0.3, 3.0, 30.0, 300.0])
    sl = sampled_loop(ax, arch, gains, si).broken_at(command)
    np.testing.assert_allclose(np.asarray(sl(np.exp(1j * w * 1e-3))).ravel(),
                               np.asarray(L(np.exp(1j * w * 1e-3))).ravel(), rtol=1e-6, atol=1e-9)
    if m.stable:
        assert m.loops[name].delay_s == pytest.approx(_delay_margin(L), rel=1e-3)
        # the reported disk margin is the certified minimum over the whole band: never above what
        # python-control finds on a grid, and within 1e-4 of it on a dense one
        dense = 2 * math.pi * np.logspace(-5, math.log10(499.9999), 200_000)
        alpha, _, _ = control.disk_margins(L, dense)
        coarse, _, _ = control.disk_margins(L, 2 * math.pi * np.logspace(-1, math.log10(499.5), 300))
        assert m.loops[name].disk_alpha <= float(alpha) * (1 + 1e-12)
        assert m.loops[name].disk_alpha <= float(coarse) * (1 + 1e-12)
        assert m.loops[name].disk_alpha == pytest.approx(float(alpha), rel=1e-4)
    assert ("micro" in m.loops) == (arch != "rb")


def test_the_continuous_lf_design_has_almost_no_margin_and_fails_a_real_interface(ax):
    ideal = loop_margins(ax, "lf", LF_MANUAL, SampledInterface.of(None))
    assert ideal.stable and ideal.loops["macro"].delay_s < 1.5e-3 and ideal.loops["macro"].phase_deg < 4.0
    real = loop_margins(ax, "lf", LF_MANUAL, SampledInterface.of(RobotInterface(4e-3, 4e-3)))
    assert not real.stable and real.spectral_radius > 1.0
    assert real.shortfall(4e-3).startswith("the sampled loop with the robot interface is unstable")


def test_unrepresentable_interface_names_the_nearest_value():
    with pytest.raises(PlantError, match=r"robot latency 0.0025 s is not a whole number of controller periods "
                                         r"\(0.001 s\); the nearest value .* is 0.002 s"):
        SampledInterface.of(RobotInterface(8e-3, 2.5e-3))
    with pytest.raises(OptionError, match=r"--robot-period.*robot period 0.0005 s is not a whole number.* is 0.001 s"):
        SampledInterface.of(RobotInterface(5e-4, 0.0), source="--robot-period/--robot-delay")


# ----------------------------------------------------------------------------- tuning with the interface

def test_manual_lf_on_the_interface_model_keeps_a_robot_period_of_margin(ax):
    rob = RobotInterface(8e-3, 4e-3)
    r = tune(ax, arch="lf", method="manual", robot=rob)
    d = r.to_dict()
    assert d["robot"]["period_s"] == 0.008 and d["robot"]["delay_s"] == 0.004 and d["robot"]["declared"]
    assert d["interface_model"]["sampled"] and d["interface_model"]["macro_delay_s"] == pytest.approx(0.008)
    assert d["margins_stable"] and set(d["margins"]) == {"macro", "micro"}
    assert d["margins"]["macro"]["delay_s"] >= 0.008 == d["min_delay_margin_s"]
    assert d["margins"]["micro"]["delay_s"] >= 0.001 == d["min_delay_margin_micro_s"]
    assert max(d["interface_model"]["pade_error_deg"].values()) <= 1.0
    assert set(d["curves"]["loops"]["macro"]) == {"f_hz", "re", "im"}
    # the same recipe on the continuous model is unstable at this interface
    r0 = tune(ax, arch="lf", method="manual", robot=rob, model_interface=False)
    assert not r0.stable and not r0.margins.stable and r0.min_delay_margin is None


def test_undeclared_interface_is_said(ax):
    r = tune(ax, arch="lf", method="manual")
    assert not r.interface.declared
    assert r.notes[0].startswith("robot interface not declared in the plant: every controller sample (1 ms)")
    assert r.to_dict()["robot"]["period_s"] == pytest.approx(1e-3)


def test_rb_hinf_with_the_interface_meets_the_delay_margin(ax):
    rob = RobotInterface(8e-3, 16e-3)
    r = tune(ax, arch="rb", robot=rob, starts=1, warm_starts=1, rel_tol=0.25)
    d = r.to_dict()
    assert r.stable and r.gamma < 1 and list(d["margins"]) == ["macro"]
    assert d["margins"]["macro"]["delay_s"] >= 0.008
    assert d["min_delay_margin_s"] == 0.008 and "min_delay_margin_micro_s" not in d
    # an unreachable requirement: exit 3, naming the loop
    with pytest.raises(InfeasibleError, match=r"the macro loop's delay margin .* is below the required 5e\+03 ms"):
        tune(ax, arch="rb", robot=rob, starts=1, warm_starts=1, rel_tol=0.25, min_delay_margin=5.0)


# ----------------------------------------------------------------------------- emulator default

def test_emulator_takes_the_plant_interface(ax):
    emu = AxisEmulator(ax.with_robot(8e-3, 2e-3), EmulatorConfig())
    assert (emu.config.robot_period, emu.config.robot_delay) == (8e-3, 2e-3)
    emu = AxisEmulator(ax.with_robot(8e-3, 2e-3), EmulatorConfig(robot_period=4e-3))
    assert (emu.config.robot_period, emu.config.robot_delay) == (4e-3, 0.0)  # explicit options win
    assert AxisEmulator(ax, EmulatorConfig()).config.robot_period is None
    with pytest.raises(PlantError, match=r"plant robot interface .*robot_delay: 0.0025 s is not a multiple .*"
                                         r"nearest value the emulator can represent is 0.002 s"):
        AxisEmulator(ax.with_robot(8e-3, 2.5e-3), EmulatorConfig())


# ----------------------------------------------------------------------------- CLI

@pytest.fixture(scope="module")
def plant_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("iface") / "plant.json"
    p.write_text(json.dumps(paper_plant().to_dict()))
    return p


@pytest.mark.parametrize("args, code, match", [
    (["--robot-delay", "-0.001"], 2, r"--robot-delay -0.001: must be a finite time >= 0 s"),
    (["--robot-period", "0"], 2, r"--robot-period 0: must be a finite time > 0 s"),
    (["--robot-period", "0.008", "--robot-delay", "0.0025"], 2, r"nearest value .* is 0.002 s"),
    (["--min-delay-margin", "-1"], 2, r"--min-delay-margin -1: must be a delay >= 0 s"),
], ids=["negative-delay", "zero-period", "fractional-delay", "negative-margin"])
def test_cli_bad_interface_options(plant_file, tmp_path, args, code, match):
    out = tmp_path / "t.json"
    r = RUNNER.invoke(app, ["tune", str(plant_file), "--arch", "lf", "--method", "manual", "--json", str(out),
                            "-q", *args])
    assert r.exit_code == code, r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output
    import re
    assert re.search(match, r.output), r.output
    assert not out.exists()


def test_cli_tune_reports_margins_and_the_interface(plant_file, tmp_path):
    out = tmp_path / "t.json"
    r = RUNNER.invoke(app, ["tune", str(plant_file), "--arch", "lf", "--method", "manual", "--robot-period",
                            "0.008", "--robot-delay", "0.004", "--json", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert "margins on the sampled loop (stable; required delay margin macro 8 ms, micro 1 ms)" in r.output
    assert "robot interface: 8 ms period, 4 ms latency (from --robot-period/--robot-delay)" in r.output
    d = json.loads(out.read_text())
    assert d["robot"]["source"] == "--robot-period/--robot-delay"


def test_cli_unmet_delay_margin_exits_3_and_writes_nothing(plant_file, tmp_path):
    out = tmp_path / "t.json"
    r = RUNNER.invoke(app, ["tune", str(plant_file), "--arch", "rb", "--robot-period", "0.008", "--robot-delay",
                            "0.004", "--min-delay-margin", "5", "--starts", "1", "--tol", "0.25", "--json",
                            str(out), "-q"])
    assert r.exit_code == 3, r.output
    assert "the macro loop's delay margin" in r.output and "below the required 5e+03 ms" in r.output
    assert len(r.output.strip().splitlines()) == 1 and not out.exists()


def test_robust_margins_are_the_worst_variant_per_loop(ax):
    from mmtool.tuning.margins import worst_margins

    si = SampledInterface.of(RobotInterface(8e-3, 2e-3))
    per = {"low": loop_margins(ax, "lf", LF_MANUAL, si, disk=False),
           "high": loop_margins(ax.with_flexure("high"), "lf", LF_MANUAL, si, disk=False)}
    w = worst_margins(per)
    for loop in ("macro", "micro"):
        assert w.loops[loop].delay_s == min(m.loops[loop].delay_s for m in per.values())
    assert w.label in per and w.stable == all(m.stable for m in per.values())
    assert w.spectral_radius == max(m.spectral_radius for m in per.values())


def test_manual_recipe_stops_where_the_delay_margin_binds(ax):
    rob = RobotInterface(8e-3, 4e-3)
    free = tune(ax, arch="lf", method="manual", robot=rob, min_delay_margin=0.0)
    need = 1.5 * free.margins.loops["macro"].delay_s  # more than the recipe's own design keeps
    r = tune(ax, arch="lf", method="manual", robot=rob, min_delay_margin=need)
    assert r.gains["k_p"] < free.gains["k_p"]
    assert need <= r.margins.loops["macro"].delay_s < 1.05 * need
    assert any(n.startswith("step 2 stopped below the 10 % overshoot target by a requirement") for n in r.notes)


@pytest.mark.parametrize("order", range(1, 9))
def test_pade_coefficients_are_python_controls_exact_integers(order):
    from mmtool.tuning.interface import _pade_unit

    num, den = _pade_unit(order)
    n_ref, d_ref = (np.asarray(v, float) for v in control.pade(1.0, order))
    np.testing.assert_allclose(num, n_ref, rtol=1e-14)
    np.testing.assert_allclose(den, d_ref, rtol=1e-14)
    assert den[0] == 1.0 and np.all(num == np.round(num)) and np.all(den == np.round(den))
