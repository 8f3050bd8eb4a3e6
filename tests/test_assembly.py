"""The three-axis assembly emulator and the assembly tasks (docs/experiments.md, "Assembly tasks")."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmtool.contract import load_plant
from mmtool.emulator.assembly.emulator3 import DEFAULT_FRICTION, Spiral, ThreeAxisEmulator, check_friction
from mmtool.emulator.assembly.geometry import Part, Stage, board_part, gear_part, peg_hole_part
from mmtool.emulator.controllers import make_controller
from mmtool.emulator.experiments.assembly import (board_experiment, gear_experiment, peg_in_hole_experiment)
from mmtool.emulator.experiments.common import DEFAULT_CONFIG
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig, State
from mmtool.errors import DataError, OptionError

PLANT = load_plant("data/default/source_plant.json")
PLANTS = {a: PLANT.axis(a) for a in PLANT.axes}
QUIET = EmulatorConfig(dt=1e-3)  # no sensor noise; each axis takes its plant's robot interface
GAINS = {
    "unified": {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009},
    "lf": {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01},
    "rb": {"c_F": 2400.0},
}


def _all(g):
    return {a: g for a in "xyz"}


def _peg(centre=(0.0, 0.0), depth=10e-3):
    return peg_hole_part(peg_diameter=16e-3, hole_diameter=16.8e-3, chamfer=0.5e-3, depth=depth, centre=centre)


@pytest.mark.parametrize("arch", sorted(GAINS))
def test_peg_exactly_above_the_hole_drops_without_lateral_motion(arch):
    emu = ThreeAxisEmulator(PLANTS, QUIET)
    rec = emu.run(arch, _all(GAINS[arch]), _peg(), duration=5.0, search=None)
    assert rec.inserted and rec.t_engage is not None and rec.t_insert < 5.0
    assert np.max(np.abs(rec.tip[:, :2])) == 0.0  # nothing pushes it sideways
    assert np.max(np.abs(rec.force[:, :2])) == 0.0
    # with sensor noise and the spiral (frozen at engagement) it still drops in: the tip stays
    # within the clearance plus the wall's elastic give (< 6 N / k_env)
    rec = ThreeAxisEmulator(PLANTS, DEFAULT_CONFIG).run(arch, _all(GAINS[arch]), _peg(), duration=5.0,
                                                        search=Spiral(0.5e-3, 5e-3), seed=3)
    assert rec.inserted and np.max(np.hypot(rec.tip[:, 0], rec.tip[:, 1])) < 0.4e-3 + 6.0 / 30000.0


def test_zero_lateral_gains_on_a_surface_with_friction_do_not_slide():
    """rb with its lateral force paths off (c_F = inf) moves its flange along a small spiral: the
    flexure pulls the tip with at most k r_max = 3 N < mu N = 6 N, so the tip sticks: it moves only
    by the tangential contact spring's elastic deflection F / k_env (the anchor stays put)."""
    g = {"x": {"c_F": None}, "y": {"c_F": None}, "z": GAINS["rb"]}
    part = _peg(centre=(5e-3, 0.0))  # the hole is far away: a flat surface
    sp = Spiral(0.1e-3, 1e-3, r_max=0.2e-3)
    rec = ThreeAxisEmulator(PLANTS, QUIET, mu=0.3).run("rb", g, part, duration=2.0, search=sp)
    kx, ky = PLANTS["x"].env.k_env, PLANTS["y"].env.k_env
    assert np.max(np.abs(rec.flange[:, 0])) > 0.15e-3  # the robot did move
    np.testing.assert_allclose(rec.tip[:, 0], rec.force[:, 0] / kx, atol=1e-12)
    np.testing.assert_allclose(rec.tip[:, 1], rec.force[:, 1] / ky, atol=1e-12)
    assert np.max(np.hypot(rec.force[:, 0], rec.force[:, 1])) < 0.3 * 20.0
    # with little friction the same motion makes it slide
    rec = ThreeAxisEmulator(PLANTS, QUIET, mu=0.02).run("rb", g, part, duration=2.0, search=sp)
    assert np.max(np.abs(rec.tip[:, 0] - rec.force[:, 0] / kx)) > 0.05e-3
    assert np.max(np.hypot(rec.force[:, 0], rec.force[:, 1])) <= 0.02 * np.max(rec.force[:, 2]) * 1.05


@pytest.mark.parametrize("arch", sorted(GAINS))
def test_pressing_against_the_hole_wall_gives_the_force_set_point(arch):
    """Inside the hole (2 mm deep, no normal force) x pushes with F_des = 5 N: in steady state
    the wall force is 5 N, the peg at the clearance plus the wall's deflection 5 N / k_env."""
    emu = ThreeAxisEmulator(PLANTS, QUIET)
    init = {"x": State(xp=0.0), "y": State(xp=0.0), "z": State(xM=2e-3, xp=0.0)}
    rec = emu.run(arch, _all(GAINS[arch]), _peg(depth=50e-3), duration=20.0, F_des={"x": 5.0, "z": 0.0},
                  initial=init, top=0.0)
    last = rec.t > 19.0
    np.testing.assert_allclose(rec.force[last, 0], 5.0, atol=0.01)
    np.testing.assert_allclose(rec.tip[last, 0], 0.4e-3 + 5.0 / PLANTS["x"].env.k_env, atol=1e-6)
    assert np.max(np.abs(rec.force[last, 2])) == 0.0


@pytest.mark.parametrize("arch", sorted(GAINS))
def test_three_axes_agree_with_the_single_axis_emulator_without_lateral_contact(arch):
    """Frictionless flat surface: z presses (20 N -> 25 N set-point), x starts with its micro
    displaced; each axis must be exactly its single-axis emulation (z in contact, x in free air;
    the hole is 100 mm away, beyond lf's free-air drift of its macro)."""
    g = GAINS[arch]
    emu = ThreeAxisEmulator(PLANTS, QUIET, mu=0.0)
    st, top = emu.pressing_state(20.0)
    st = {**st, "x": State(xa=0.3e-3, xp=0.3e-3)}
    rec = emu.run(arch, _all(g), _peg(centre=(0.1, 0.0)), duration=1.0, F_des={"x": 0.0, "z": 25.0},
                  initial=st, top=top)
    z1 = AxisEmulator(PLANTS["z"], QUIET).run(make_controller(arch, g, dt=1e-3, F_des=25.0), 1.0, surface=top,
                                              initial=st["z"])
    np.testing.assert_allclose(rec.force[:, 2], z1.true["F"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rec.flange[:, 2], z1.true["xM"], rtol=1e-9, atol=1e-12)
    x1 = AxisEmulator(PLANTS["x"], QUIET).run(make_controller(arch, g, dt=1e-3), 1.0, initial=st["x"])
    # unified's micro centring loop (c_x < 0) is tuned in contact; in free air it drives the micro to
    # its end stop, which the single-axis emulator locates within the step and this one at its end
    stop = np.nonzero(x1.true["end_stop"])[0]
    n = int(stop[0]) if stop.size else x1.t.size
    assert arch != "unified" or 10 < n < 1000
    np.testing.assert_allclose(rec.xp[:n, 0], x1.true["xp"][:n], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rec.flange[:n, 0], x1.true["xM"][:n], rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(rec.force[:, :2])) == 0.0


def test_chamfer_guides_the_peg_into_the_hole():
    """Frictionless, no search: a peg resting on the chamfer (0.6 mm off, clearance 0.4 mm,
    chamfer 0.5 mm) is pushed into the hole by the 45 deg face."""
    rec = ThreeAxisEmulator(PLANTS, QUIET, mu=0.0).run("rb", _all(GAINS["rb"]), _peg(centre=(0.6e-3, 0.0)),
                                                       duration=10.0)
    assert rec.inserted
    assert rec.tip[-1, 0] > 0.6e-3 - 0.4e-3 - 1e-5  # within the clearance of the hole's axis
    # on the flat top (1 mm off) nothing moves it
    rec = ThreeAxisEmulator(PLANTS, QUIET, mu=0.0).run("rb", _all(GAINS["rb"]), _peg(centre=(1.0e-3, 0.0)),
                                                       duration=2.0)
    assert not rec.inserted and np.max(np.abs(rec.tip[:, 0])) == 0.0


def test_clip_snaps_at_its_force():
    part = board_part(pin_diameter=3e-3, hole_diameter=3.4e-3, chamfer=0.5e-3, pins=((0.0, 0.0),),
                      board_size=(0.1, 0.1), pin_length=3e-3, clip_travel=1e-3, snap_force=6.0)
    emu = ThreeAxisEmulator(PLANTS, QUIET)
    rec = emu.run("rb", _all(GAINS["rb"]), part, duration=10.0, F_des={"z": 10.0})
    assert rec.inserted and len(rec.snaps) == 1
    k = int(round(rec.snaps[0] / 1e-3))
    on_clip = rec.tip[:k, 2] > 3e-3 - 1e-4
    assert on_clip.any() and np.all(rec.force[:k, 2][on_clip] < 6.0)  # it held below the clip force
    assert rec.force[k, 2] == 0.0 and rec.tip[-1, 2] >= 4e-3  # gave way at 6 N, then travelled 1 mm
    rec = emu.run("rb", _all(GAINS["rb"]), part, duration=5.0, F_des={"z": 5.0})  # below the clip force
    assert not rec.inserted and not rec.snaps


def test_geometry_errors_name_the_rule():
    with pytest.raises(DataError, match=r"peg diameter 17 mm >= hole diameter 16\.8 mm cannot be assembled"):
        peg_hole_part(peg_diameter=17e-3, hole_diameter=16.8e-3, chamfer=0.5e-3, depth=1e-2)
    with pytest.raises(DataError, match=r"pin 1 at \(60, 0\) mm lies outside the 100 x 80 mm board"):
        board_part(pin_diameter=3e-3, hole_diameter=3.4e-3, chamfer=0.5e-3, pins=((0.0, 0.0), (60e-3, 0.0)),
                   board_size=(0.1, 0.08), pin_length=3e-3, clip_travel=1e-3, snap_force=2.0)
    with pytest.raises(DataError, match="shaft diameter .* bore diameter"):
        gear_part(shaft_diameter=10e-3, bore_diameter=9e-3, chamfer=0.5e-3, lead_depth=2e-3, tooth_window=1e-4,
                  face_width=5e-3, centre=(0, 0), tooth_offset=(0, 0))
    with pytest.raises(DataError, match="tooth window .* outside the bore's clearance"):
        gear_part(shaft_diameter=10e-3, bore_diameter=10.6e-3, chamfer=0.5e-3, lead_depth=2e-3, tooth_window=1e-4,
                  face_width=5e-3, centre=(0, 0), tooth_offset=(0.25e-3, 0))
    with pytest.raises(DataError, match="radial clearance"):
        Part("p", (Stage("hole", 1e-2, 0.0),))
    for bad in (-0.1, math.nan, "x"):
        with pytest.raises(DataError, match="friction coefficient mu .* must be a finite number >= 0"):
            check_friction(bad)
    with pytest.raises(DataError, match="friction coefficient"):
        peg_in_hole_experiment(PLANTS, "rb", GAINS["rb"], runs=1, mu=-0.3)
    with pytest.raises(DataError, match="cannot be assembled"):
        peg_in_hole_experiment(PLANTS, "rb", GAINS["rb"], runs=1, peg_diameter=17e-3)
    with pytest.raises(DataError, match="clips need 4 x 3 N = 12 N, not below the pressing force"):
        board_experiment(PLANTS, "rb", GAINS["rb"], runs=1, snap_force=3.0)
    with pytest.raises(OptionError, match="spiral pitch 2 mm exceeds the capture diameter 1.8 mm"):
        peg_in_hole_experiment(PLANTS, "rb", GAINS["rb"], runs=1, spiral=Spiral(2e-3, 5e-3))
    assert DEFAULT_FRICTION == 0.3


def test_spiral_reaches_r_max_and_comes_back():
    sp = Spiral(0.5e-3, 5e-3, r_max=2e-3)
    T = sp.period
    assert math.isclose(math.hypot(*sp.at(T)), 2e-3, rel_tol=1e-12)
    assert math.hypot(*sp.at(2 * T)) < 1e-9 and math.isclose(math.hypot(*sp.at(0.5 * T)), 2e-3 / math.sqrt(2))
    r = [math.hypot(*sp.at(t)) for t in np.linspace(0, 5 * T, 2001)]
    assert max(r) <= 2e-3 * (1 + 1e-12)


def test_peg_in_hole_task_engages_inside_the_clearance_and_is_reproducible():
    r = peg_in_hole_experiment(PLANTS, "rb", GAINS["rb"], runs=3, seed=5, timeout=20.0)
    assert r.inserted == 3
    for run in r.runs:
        assert math.hypot(*run.offsets[0]) <= 1.5e-3
        assert run.t_insert[0] > run.t_engage[0]
    r2 = peg_in_hole_experiment(PLANTS, "rb", GAINS["rb"], runs=3, seed=5, timeout=20.0)
    assert json.dumps(r.to_dict()) == json.dumps(r2.to_dict())
    assert r.summary["t_insert"].n == 3 and r.trace["t"] and len(r.trace["X"]) == len(r.trace["t"])
    assert r.settings["search_by"] == "robot set-point"


def test_engagement_happens_inside_the_clearance():
    emu = ThreeAxisEmulator(PLANTS, DEFAULT_CONFIG)
    for centre in ((0.9e-3, -0.5e-3), (-1.2e-3, 0.3e-3)):
        rec = emu.run("rb", _all(GAINS["rb"]), _peg(centre=centre), duration=20.0, search=Spiral(0.5e-3, 5e-3))
        assert rec.inserted
        k = int(round(rec.t_engage / 1e-3))
        assert math.hypot(rec.tip[k, 0] - centre[0], rec.tip[k, 1] - centre[1]) <= 0.4e-3 + 6.0 / 30000.0
        assert rec.tip[k, 2] >= 0.5e-3 + 0.2e-3  # past the chamfer by the catch depth


def test_run_not_finishing_in_its_time_limit_is_not_inserted():
    r = peg_in_hole_experiment(PLANTS, "unified", GAINS["unified"], runs=1, seed=0, timeout=0.3)
    assert r.inserted == 0 and r.runs[0].t_insert == (None,)
    assert r.summary["t_insert"].mean is None and r.summary["t_insert"].n_missing == 1
    assert r.settings["search_by"] == "micro xp_des"


def test_gear_and_board_tasks_report_per_part_times():
    g = gear_experiment(PLANTS, "rb", GAINS["rb"], runs=1, seed=1, timeout=20.0)
    run = g.runs[0]
    assert len(run.t_insert) == 2 and run.inserted
    assert math.isclose(g.summary["t_total_best"].mean, run.t_task + g.settings["transfer_s"])
    assert math.isclose(g.summary["t_gear1_best"].mean, run.t_insert[0])
    b = board_experiment(PLANTS, "lf", GAINS["lf"], runs=1, seed=1, timeout=20.0)
    assert b.runs[0].inserted
    assert math.isclose(b.summary["t_total_best"].mean, b.runs[0].t_task + b.settings["transfer_s"])
    json.dumps(g.to_dict())
    json.dumps(b.to_dict())
