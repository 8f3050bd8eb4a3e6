"""Emulated identification recordings: manifest format, truth, determinism, identifiability, CLI."""

from __future__ import annotations

import gzip
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.errors import OptionError
from mmtool.contract import save_plant
from mmtool.models import Plant, default_plant
from mmtool.emulator.plant import EmulatorConfig
from mmtool.emulator.recordings import (RecordingPlan, make_identification_recordings,
                                        workspace_positions)

SMALL = dict(axes=("x",), positions=2, macro_duration=6.0, micro_duration=4.0,
             flexure_duration=4.0, probe_duration=1.0, rest=0.2, fade=0.3)


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _csv(path: Path) -> dict[str, np.ndarray]:
    text = gzip.decompress(path.read_bytes()).decode()
    head, *rows = text.splitlines()
    a = np.array([[float(v) for v in r.split(",")] for r in rows])
    return {h: a[:, i] for i, h in enumerate(head.split(","))}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    res = make_identification_recordings(default_plant(), out, seed=5, plan=RecordingPlan(**SMALL))
    return out, res


def test_manifest_format_and_truth(small):
    out, res = small
    man = tomllib.loads((out / "manifest.toml").read_text())
    assert man["setup"]["emulated"] is True and "EMULATED" in man["setup"]["description"]
    assert man["setup"]["truth"] == "truth.json"
    roles = [d["role"] for d in man["dataset"]]
    assert roles.count("macro") == 2 and roles.count("env") == 2
    assert roles.count("micro_active") == 1 and roles.count("flexure") == 2
    ids = {d["id"] for d in man["dataset"]}
    for d in man["dataset"]:
        assert (out / d["file"]).is_file()
        cols = _csv(out / d["file"])
        assert "t" in cols and np.allclose(np.diff(cols["t"]), 1e-3)
        if d["model"] in ("lowpass2", "flexure"):
            assert {d["input"], d["output"]} <= set(cols)
        else:
            assert {d["force"], d["position"]} <= set(cols)
        if d["model"] == "flexure":
            assert d["k_env_from"] in ids and d["variant"] in ("low", "high")
    truth = json.loads((out / "truth.json").read_text())
    plant = Plant.from_dict(truth)  # the truth is a valid plant JSON
    assert plant.axis("x").micro_active.fc_hz == pytest.approx(26.87)
    assert set(truth["datasets"]) == ids
    assert len(truth["axes"]["x"]["macro_variants"]) == 2
    # the macro scatter and the env map are in the truth, env exact at the working location
    assert truth["axes"]["x"]["env_map"][0]["k_env"] == 40e3
    for e in man["expect"]:
        if e["param"] == "delay_s":  # the macro input delay: within a quarter sample
            assert e["abs_tol"] == pytest.approx(2.5e-4) and "rel_tol" not in e
        else:
            assert e["rel_tol"] in (0.01, 0.02, 0.03, 0.05)
    assert res.n_datasets == len(man["dataset"]) and res.bytes > 0


def test_signal_to_noise_is_realistic(small):
    out, _ = small
    truth = json.loads((out / "truth.json").read_text())
    for did, d in truth["datasets"].items():
        if d["model"] != "stiffness":
            assert 30.0 <= d["snr_db"] <= 40.0, did
    # passive-side sweeps stay in contact with margin
    for did, d in truth["datasets"].items():
        if d["model"] == "flexure":
            assert d["force_range_N"][0] > 5.0


def test_same_seed_identical_bytes_different_seed_differs(small, tmp_path):
    out, _ = small
    again = tmp_path / "again"
    make_identification_recordings(default_plant(), again, seed=5, plan=RecordingPlan(**SMALL))
    assert _tree(out) == _tree(again)
    other = tmp_path / "other"
    make_identification_recordings(default_plant(), other, seed=6, plan=RecordingPlan(**SMALL))
    a, b = _tree(out), _tree(other)
    assert a.keys() == b.keys()
    assert all(a[k] != b[k] for k in a if k.endswith(".csv.gz"))


def test_noise_free_recordings_identify_to_round_off(tmp_path):
    from mmtool.sysid.experiment import Experiment
    from mmtool.sysid.flexure import identify_flexure
    from mmtool.sysid.lowpass2 import identify_lowpass2
    from mmtool.sysid.stiffness import identify_stiffness

    plan = RecordingPlan(**{**SMALL, "positions": 1}, sensors=EmulatorConfig())
    # an ideal robot interface: the delay-free fit is then exact (through the default plant's
    # interface it is biased, as the paper's is: tests/test_interface_inference.py)
    ideal = default_plant().with_robot(period_s=None, delay_s=0.0)
    make_identification_recordings(ideal, tmp_path, seed=0, plan=plan, csv_digits=17)
    man = tomllib.loads((tmp_path / "manifest.toml").read_text())
    truth = json.loads((tmp_path / "truth.json").read_text())["datasets"]
    byid = {d["id"]: d for d in man["dataset"]}
    env = _csv(tmp_path / byid["x_env_p01"]["file"])
    k_env = identify_stiffness(env["F"], env["x"]).value("k_env")
    assert k_env == pytest.approx(truth["x_env_p01"]["params"]["k_env"], rel=1e-9)
    for did in ("x_macro_p01_r1", "x_micro_active_r1"):
        c = _csv(tmp_path / byid[did]["file"])
        r = identify_lowpass2(Experiment(u=c["u"], y=c["v"], dt=1e-3, name=did), zeta=byid[did].get("zeta"))
        for p in ("K", "zeta", "fc_hz"):
            assert r.value(p) == pytest.approx(truth[did]["params"][p], rel=1e-6), (did, p)
    # passive side: smooth input, recorded at 1 kHz -> foh, still a small intersample error
    c = _csv(tmp_path / byid["x_flexure_low_r1"]["file"])
    r = identify_flexure(Experiment(u=c["xa"], y=c["xp"], dt=1e-3), k_env=k_env, intersample="foh")
    for p in ("m", "c", "k"):
        assert r.value(p) == pytest.approx(truth["x_flexure_low_r1"]["params"][p], rel=5e-3), p


def test_workspace_positions():
    pts = workspace_positions(27)
    assert pts[0] == (0.45, 0.10, 0.30) and len(set(pts)) == 27
    a = np.array(pts)
    assert np.allclose(a.max(0) - a.min(0), [0.2, 0.6, 0.3])
    with pytest.raises(OptionError, match="positions.*1..27"):
        workspace_positions(0)


def test_plan_errors(tmp_path):
    with pytest.raises(OptionError, match="macro_duration"):
        RecordingPlan(macro_duration=-1.0)
    with pytest.raises(OptionError, match="variant.*medium"):
        make_identification_recordings(default_plant(), tmp_path, plan=RecordingPlan(**SMALL, variants=("medium",)))
    with pytest.raises(OptionError, match="seed"):
        make_identification_recordings(default_plant(), tmp_path, seed=-1)
    with pytest.raises(OptionError, match="hits the range of motion"):
        make_identification_recordings(default_plant(), tmp_path,
                                       plan=RecordingPlan(**{**SMALL, "positions": 1}, micro_amplitude=0.2))


def test_cli_emulate_identification(tmp_path):
    plant = tmp_path / "plant.json"
    save_plant(plant, default_plant())
    runner = CliRunner()
    r = runner.invoke(app, ["emulate", "identification", str(plant), "--out", str(tmp_path / "o"),
                            "--positions", "1", "--axes", "z", "--quiet"])
    assert r.exit_code == 0, r.output
    assert "wrote 5 emulated recordings" in r.output
    assert (tmp_path / "o" / "manifest.toml").is_file()
    r = runner.invoke(app, ["emulate", "identification", str(plant), "--out", str(tmp_path / "o"),
                            "--positions", "40"])
    assert r.exit_code == 2 and "--positions 40" in r.output
    r = runner.invoke(app, ["emulate", "identification", str(plant), "--out", str(tmp_path / "o"),
                            "--axes", "w"])
    assert r.exit_code == 2 and "axis 'w' not in" in r.output
    r = runner.invoke(app, ["emulate", "identification", str(tmp_path / "missing.json"), "--out", str(tmp_path)])
    assert r.exit_code == 1 and "not found" in r.output and "Traceback" not in r.output


def test_recordings_go_through_the_axis_robot_interface(tmp_path):
    """The robot takes every command through the axis's interface; truth.json records it; the
    manifest asks identification for it when told to (MANIFEST_INTERFACE_KEYS)."""
    from dataclasses import replace

    from mmtool.emulator.recordings import lab_config, macro_sweep
    from mmtool.models import DEFAULT_ROBOT, LowPass2, RobotInterface

    plan = RecordingPlan(**{**SMALL, "positions": 1}, sensors=EmulatorConfig())
    plant = default_plant()
    make_identification_recordings(plant, tmp_path / "a", seed=0, plan=plan, csv_digits=17,
                                   interface_keys=False)
    truth = json.loads((tmp_path / "a" / "truth.json").read_text())
    assert truth["axes"]["x"]["robot"] == DEFAULT_ROBOT.to_dict() == {"period_s": 0.008, "delay_s": 0.001}
    assert truth["meta"]["robot"]["x"] == DEFAULT_ROBOT.to_dict()
    d = truth["datasets"]["x_macro_p01_r1"]
    assert d["robot"] == DEFAULT_ROBOT.to_dict()
    assert d["input_delay_s"] == pytest.approx(0.001 + 0.5 * (0.008 - 0.001))
    man = tomllib.loads((tmp_path / "a" / "manifest.toml").read_text())
    assert "robot_period_s" not in man["setup"] and "robot_delay_s" not in man["setup"]
    assert all("delay" not in ds for ds in man["dataset"])
    # the macro CSV is the sweep through the interface: held for 8 ms, applied 1 ms later
    c = _csv(tmp_path / "a" / "x/macro_p01_r1.csv.gz")
    ax = replace(plant.axis("x"), macro=LowPass2.from_dict(truth["axes"]["x"]["macro_variants"][0]))
    rec = macro_sweep(ax, plan, seed=0)
    assert np.allclose(c["v"], rec.measured["vM"], rtol=0, atol=1e-12)
    u, applied = rec.commands["u_M"], rec.commands["u_M_applied"]
    k = np.arange(1, len(u))
    assert applied[0] == 0.0 and np.array_equal(applied[1:], u[(k - 1) // 8 * 8])
    cfg = lab_config(plan, DEFAULT_ROBOT)
    assert (cfg.robot_period, cfg.robot_delay, cfg.dt) == (0.008, 0.001, 1e-3)
    ideal = macro_sweep(ax.with_robot(period_s=None, delay_s=0.0), plan, seed=0)
    assert not np.allclose(ideal.measured["vM"], rec.measured["vM"], atol=1e-4)
    # with the interface keys: [setup] robot_period_s / robot_delay_s, delay = "auto", expects
    make_identification_recordings(plant, tmp_path / "b", seed=0, plan=plan, interface_keys=True)
    man = tomllib.loads((tmp_path / "b" / "manifest.toml").read_text())
    assert man["setup"]["robot_period_s"] == 0.008 and man["setup"]["robot_delay_s"] == "auto"
    assert all(ds.get("delay") == "auto" for ds in man["dataset"] if ds["role"] == "macro")
    assert all("delay" not in ds for ds in man["dataset"] if ds["role"] != "macro")
    (e,) = [e for e in man["expect"] if e["param"] == "delay_s"]
    assert e["role"] == "macro" and e["value"] == pytest.approx(0.0045) and e["abs_tol"] == pytest.approx(2.5e-4)
    # axes with different periods cannot share [setup] robot_period_s
    two = Plant(axes={"x": plant.axis("x"),
                      "y": plant.axis("y").with_robot(period_s=0.004)}, meta=plant.meta)
    with pytest.raises(OptionError, match="different robot periods"):
        make_identification_recordings(two, tmp_path / "c", seed=0, interface_keys=True,
                                       plan=RecordingPlan(**{**SMALL, "axes": ("x", "y"), "positions": 1}))
    assert not (tmp_path / "c").exists()  # nothing written
    assert RobotInterface(0.008, 0.001) == DEFAULT_ROBOT
