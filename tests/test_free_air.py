"""The free-air experiments (hold, centring step; docs/experiments.md, "Free air"), the assembly
tasks' lateral force RMS, their comparison rows, report page and CLI paths."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import load_plant, read_experiments
from mmtool.emulator.assembly.emulator3 import AssemblyRecord
from mmtool.emulator.assembly.geometry import gear_part, peg_hole_part
from mmtool.emulator.experiments.assembly import entered_depth, lateral_force_rms, peg_in_hole_experiment
from mmtool.emulator.experiments.comparison import comparison_table
from mmtool.emulator.experiments.free_air import (free_air_hold_experiment, free_air_run,
                                                  free_air_step_experiment)
from mmtool.emulator.experiments.runner import run_experiments
from mmtool.errors import OptionError

PLANT_FILE = "data/default/source_plant.json"
PLANT = load_plant(PLANT_FILE)
PLANTS = {a: PLANT.axis(a) for a in PLANT.axes}
AX = PLANTS["x"]
#: The unified x gains `mmtool run data/default/manifest.toml` wrote on 2026-12-24, before issue 21's
#: contact states entered the tuning: unstable in free air (sampled loop's spectral radius 1.0055).
UNIFIED_X_2026_12_24 = {"c_F_M": 1574.3247346667247, "c_F_mu": 562.4246369898301, "k_x": 1.2434820493361542,
                        "c_x": -0.9102055962649156, "T_filter": 0.008544410129583038}
#: A unified design stable in free air: no derivative term, so the micro's position loop alone is
#: xp' = K_mua k_x (xp_des - xp) with the micro's velocity loop (27 Hz) far faster.
UNIFIED_STABLE = {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 5.0, "c_x": 0.0, "T_filter": 0.009}
#: Constructed unstable in free air: a negative centring stiffness (xp' = +K_mua |k_x| (xp - xp_des)).
UNIFIED_NEGATIVE_KX = {**UNIFIED_STABLE, "k_x": -5.0}
RB = {"c_F": 2400.0}
LF = {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01}


# --------------------------------------------------------------------------- the runs
def test_rb_holds_within_the_noise_in_free_air():
    r = free_air_run(AX, "rb", RB, seed=0)
    assert r.t_end_stop is None and not r.end_stop and r.end_stop_fraction == 0.0 and r.t_diverged is None
    assert r.max_xp < 10e-6  # 1 um sensor noise, the micro held: xp moves only with the flange's accelerations
    assert r.max_travel < 50e-6  # u_M = -noise / c_F: the robot random-walks by microns in 10 s


def test_a_stable_unified_design_settles_the_step_as_the_first_order_loop_predicts():
    r = free_air_run(AX, "unified", UNIFIED_STABLE, step=1e-3, seed=0)
    K = AX.micro_active.K
    assert r.t_band == pytest.approx(math.log(50) / (K * UNIFIED_STABLE["k_x"]), abs=0.02)
    assert r.reason is None and r.t_end_stop is None and r.overshoot < 0.02
    assert r.t_band_first <= r.t_band and abs(r.final_error) <= 0.02e-3
    h = free_air_run(AX, "unified", UNIFIED_STABLE, seed=0)
    assert h.max_xp < 20e-6 and h.t_end_stop is None


def test_todays_unified_x_design_runs_into_its_end_stop_in_free_air():
    r = free_air_run(AX, "unified", UNIFIED_X_2026_12_24, seed=0)
    assert r.end_stop and 0.3 < r.t_end_stop < 5.0  # a growth of about 5.5 1/s from the noise
    assert r.max_xp > AX.rom_m  # the active side at its stop, the flexure's deflection on top
    s = free_air_run(AX, "unified", UNIFIED_X_2026_12_24, step=1e-3, seed=0)
    assert s.t_band is None and "end stop" in s.reason and s.t_end_stop < 0.1


def test_a_constructed_unstable_design_reaches_the_stop_when_the_exponential_does():
    s = free_air_run(AX, "unified", UNIFIED_NEGATIVE_KX, step=1e-3, seed=0)
    # xp = 1 mm (1 - exp(K |k_x| t)) reaches -rom at ln(1 + rom / 1 mm) / (K |k_x|), plus the micro's lag
    lam = AX.micro_active.K * 5.0
    assert s.t_end_stop == pytest.approx(math.log(1 + AX.rom_m / 1e-3) / lam, abs=0.03)
    assert s.t_band is None and s.reason.startswith("the micro ran into an end stop")
    h = free_air_hold_experiment({"x": AX}, "unified", {"x": UNIFIED_NEGATIVE_KX}, runs=2)
    assert h.summary["end_stop_runs"].mean == 2 and h.summary["end_stop_axes"].mean == 1


def test_a_divergence_is_a_result_with_the_metrics_up_to_it():
    """lf in free air: its micro is a force loop (nothing to push), so xp stays at 0 while its macro
    u_M = k_p (xp - xp_des) drives the robot at K_M k_p 1 mm: 1 m (the emulator's bound) after
    1 m / (K_M k_p 1 mm) plus the macro loop's lag 2 zeta / omega_c."""
    g = {"c_F": 1000.0, "k_p": 200.0, "k_d": 0.0, "T_filter": 0.01}
    r = free_air_run(AX, "lf", g, step=1e-3, seed=0)
    m = AX.macro
    lag = 2 * m.zeta / (2 * math.pi * m.fc_hz)
    assert r.t_diverged == pytest.approx(1.0 / (m.K * 200.0 * 1e-3) + lag, abs=0.03)
    assert r.t_band is None and r.reason.startswith("the loop diverged")
    assert 0.99 < r.max_travel < 1.0  # measured up to the last sample inside the bound
    assert free_air_run(AX, "lf", g, seed=0).t_diverged is None  # the hold does not diverge


def test_lf_never_centres_and_rb_has_no_xp_path():
    lf = free_air_run(AX, "lf", LF, step=1e-3, seed=0)
    assert lf.t_band is None and lf.reason.startswith("outside the 2% band") and lf.max_travel > 0.1
    rb = free_air_run(AX, "rb", RB, step=1e-3, seed=0)
    assert rb.t_band is None and rb.t_band_first is None and "does not read xp" in rb.reason


def test_free_air_runs_are_deterministic_per_seed():
    a = free_air_step_experiment({"x": AX}, "unified", {"x": UNIFIED_X_2026_12_24}, runs=2, seed=3)
    b = free_air_step_experiment({"x": AX}, "unified", {"x": UNIFIED_X_2026_12_24}, runs=2, seed=3)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert [r.seed for r in a.axes["x"].runs] == [3, 4]
    assert a.axes["x"].runs[0].max_xp != a.axes["x"].runs[1].max_xp  # the noise differs


def test_every_axis_is_run_and_the_first_is_the_summary():
    g = {"x": UNIFIED_X_2026_12_24, "y": UNIFIED_STABLE, "z": UNIFIED_STABLE}
    r = free_air_hold_experiment(PLANTS, "unified", g, axis="y", runs=1, duration=3.0)
    assert list(r.axes) == ["y", "x", "z"] and r.axis == "y"
    assert r.summary["end_stop_runs"].mean == 0 and r.summary["end_stop_axes"].mean == 1
    assert r.axes["x"].runs[0].end_stop
    d = r.to_dict()
    assert "step" not in d and "t_band" not in d["axes"]["x"]["runs"][0]
    assert len(d["axes"]["x"]["trace"]["t"]) == 600  # every 5 ms of 3 s


@pytest.mark.parametrize("kw,match", [
    (dict(step=5e-3), "not inside the range of motion"),
    (dict(step=1e-3, band=0.0), "band must be a fraction"),
    (dict(duration=-1.0), "duration"),
    (dict(step=math.nan), "finite position"),
], ids=["step-beyond-rom", "zero-band", "negative-duration", "nan-step"])
def test_bad_options_are_refused(kw, match):
    with pytest.raises(OptionError, match=match):
        free_air_run(AX, "unified", UNIFIED_STABLE, **kw)


def test_missing_axis_gains_are_refused():
    with pytest.raises(OptionError, match="no unified gains for axis 'y'"):
        free_air_hold_experiment({"x": AX, "y": PLANTS["y"]}, "unified", {"x": UNIFIED_STABLE})
    with pytest.raises(OptionError, match="non-zero position"):
        free_air_step_experiment({"x": AX}, "unified", {"x": UNIFIED_STABLE}, step=0.0)


# --------------------------------------------------------------------------- table rows
def test_comparison_rows_of_mmtool_and_the_unchanged_paper_rows():
    gains = {"unified": {"x": UNIFIED_X_2026_12_24}, "lf": {"x": LF}, "rb": {"x": RB}}
    out = run_experiments({"x": AX}, gains, kinds=("free-air-hold", "free-air-step"), runs=2, quick=True)
    tab = out["table"]
    keys = [(r.experiment, r.metric) for r in tab.rows]
    assert keys[0] == ("bandwidth", "cutoff_hz") and keys[24] == ("board", "inserted")  # the earlier rows first
    row = tab.row("free-air-hold", "end_stop_runs")
    assert row.values == {"unified": 2.0, "lf": 0.0, "rb": 0.0} and row.label.endswith("(mmtool)")
    assert row.paper == {"unified": None, "lf": None, "rb": None}
    assert tab.row("free-air-hold", "max_xp").values["unified"] > AX.rom_m
    assert tab.row("free-air-step", "t_band").values == {"unified": None, "lf": None, "rb": None}
    csv = tab.to_csv().splitlines()
    assert any(line.startswith("free-air-hold,end_stop_runs,-,2,0,0,") for line in csv)
    assert tab.row("peg-in-hole", "lateral_rms_engaged").values["unified"] is None  # not run


# --------------------------------------------------------------------------- lateral forces
def _record(t, force, Z):
    n = len(t)
    tip = np.zeros((n, 3))
    tip[:, 2] = Z
    return AssemblyRecord(t=np.asarray(t, float), tip=tip, force=np.asarray(force, float), flange=np.zeros((n, 3)),
                          xp=np.zeros((n, 3)), t_engage=None, t_insert=None)


def test_lateral_rms_counts_from_the_entry_into_the_first_opening():
    peg = peg_hole_part(peg_diameter=16e-3, hole_diameter=16.8e-3, chamfer=0.5e-3, depth=10e-3)
    assert entered_depth(peg) == pytest.approx(0.5e-3 + 0.2e-3) == pytest.approx(peg.engage_depth)
    t = np.arange(6) * 1e-3
    F = np.array([[3.0, 4.0, 20.0]] * 3 + [[1.0, 0.0, 20.0]] * 3)  # |F_xy| 5 N, then 1 N
    Z = [0.0, 0.0, 0.0, 0.8e-3, 2e-3, 3e-3]  # entered at sample 3
    t_in, rms, rms_eng = lateral_force_rms([_record(t, F, Z)], [peg])
    assert t_in == (pytest.approx(3e-3),)
    assert rms == pytest.approx(math.sqrt((3 * 25 + 3 * 1) / 6)) and rms_eng == pytest.approx(1.0)
    t_in, rms, rms_eng = lateral_force_rms([_record(t, F, [0.0] * 6)], [peg])
    assert t_in == (None,) and rms_eng is None and rms == pytest.approx(math.sqrt(13))
    gear = gear_part(shaft_diameter=10e-3, bore_diameter=10.6e-3, chamfer=0.5e-3, lead_depth=2e-3,
                     tooth_window=0.1e-3, face_width=5e-3, centre=(0.0, 0.0), tooth_offset=(0.0, 0.0))
    assert entered_depth(gear) < gear.engage_depth  # on the shaft before the teeth align


def test_peg_in_hole_reports_its_lateral_forces():
    r = peg_in_hole_experiment(PLANTS, "rb", RB, runs=2, seed=5, timeout=20.0)
    for run in r.runs:
        assert run.t_entered == pytest.approx(run.t_engage)  # one stage: entering it is the engagement
        assert run.lateral_rms > 0 and run.lateral_rms_engaged > 0
        assert max(run.max_force[:2]) >= run.lateral_rms_engaged
    assert r.summary["lateral_rms_engaged"].n == 2
    d = r.to_dict()["runs"][0]
    assert {"t_entered", "lateral_rms", "lateral_rms_engaged"} <= set(d)


# --------------------------------------------------------------------------- CLI
runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("freeair")
    (d / "unified.json").write_text(json.dumps({"arch": "unified", "axis": "x", "gains": UNIFIED_X_2026_12_24}))
    (d / "unified_all.json").write_text(json.dumps({"arch": "unified", "gains": UNIFIED_STABLE}))
    (d / "lf.json").write_text(json.dumps({"arch": "lf", "gains": LF}))
    (d / "rb.json").write_text(json.dumps({"arch": "rb", "axis": "x", "gains": RB}))
    return d


def test_cli_free_air_hold_writes_json_csv_and_says_which_axes_hit_a_stop(files, tmp_path):
    out, csv = tmp_path / "h.json", tmp_path / "h.csv"
    res = runner.invoke(app, ["experiment", "free-air-hold", PLANT_FILE, str(files / "unified.json"),
                              str(files / "lf.json"), str(files / "rb.json"), "--json", str(out), "--csv", str(csv),
                              "--runs", "2", "--quick", "-q"])
    assert res.exit_code == 0, res.output
    d = read_experiments(out)
    u = d["results"]["free-air-hold"]["unified"]
    assert list(u["axes"]) == ["x"]  # its file has only x
    assert list(d["results"]["free-air-hold"]["lf"]["axes"]) == ["x", "y", "z"]  # gains for every axis
    assert u["summary"]["end_stop_runs"]["mean"] == 2
    assert "free-air-hold unified: x:" in res.stdout and "end stop in 2 of 2 runs" in res.stdout
    assert "runs at an end stop" in res.stdout and "bandwidth" not in res.stdout
    assert "free-air-hold,end_stop_runs" in csv.read_text()


def test_cli_free_air_step_and_the_report_page(files, tmp_path):
    out = tmp_path / "s.json"
    res = runner.invoke(app, ["experiment", "free-air-step", PLANT_FILE, str(files / "unified_all.json"),
                              str(files / "rb.json"), "--json", str(out), "--runs", "1", "--quick", "-q"])
    assert res.exit_code == 0, res.output
    assert "in band after" in res.stdout and "does not read xp" in res.stdout
    pdf = tmp_path / "r.pdf"
    res = runner.invoke(app, ["report", "--experiments", str(out), "--out", str(pdf), "-q"])
    assert res.exit_code == 0, res.output
    from mmtool.reports.pdf import render_report

    _, rep = render_report(experiments=read_experiments(out))
    assert "experiments: free air" in rep.titles and "comparison table (2)" in rep.titles


@pytest.mark.parametrize("args,match", [
    (["free-air-holt"], "experiment 'free-air-holt' unknown"),
    (["free-air-hold", "--axis", "w"], "--axis 'w'"),
    (["free-air-hold", "--axis", "y", "UNIFIED_X"], "no unified gains for axis 'y'"),
    (["free-air-step", "--runs", "0"], "--runs 0"),
], ids=["unknown-kind", "unknown-axis", "no-gains-for-axis", "zero-runs"])
def test_cli_errors_are_one_line(files, tmp_path, args, match):
    kind, *rest = args
    gains = [str(files / "unified.json")] if "UNIFIED_X" in rest else [str(files / "rb.json")]
    rest = [a for a in rest if a != "UNIFIED_X"]
    res = runner.invoke(app, ["experiment", kind, PLANT_FILE, *gains, "--json", str(tmp_path / "o.json"), *rest])
    assert res.exit_code == 2, res.output  # an option the rules refuse (docs/errors.md)
    msg = res.output.strip().splitlines()
    assert len(msg) == 1 and match in msg[0] and "Traceback" not in res.output
    assert not (tmp_path / "o.json").exists()
