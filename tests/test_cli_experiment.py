"""Tests of `mmtool experiment` (CliRunner): outputs on small settings and every error path."""

from __future__ import annotations

import sys
from pathlib import Path
import json

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import save_plant
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

runner = CliRunner()

GAINS = {
    "unified": {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009},
    "lf": {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01},
    "rb": {"c_F": 2400.0},
}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp")
    save_plant(d / "plant.json", paper_plant())
    for arch, g in GAINS.items():  # the shape of a `mmtool tune --json` result (axis x)
        (d / f"{arch}.json").write_text(json.dumps({"arch": arch, "axis": "x", "gains": g, "gamma": 0.9}))
    (d / "rb_all.json").write_text(json.dumps({"arch": "rb", "axes": {a: {"gains": GAINS["rb"]} for a in "xyz"}}))
    return d


def _run(*args):
    return runner.invoke(app, ["experiment", *map(str, args)])


def test_collision_writes_json_csv_and_a_table(files, tmp_path):
    out, csv = tmp_path / "col.json", tmp_path / "col.csv"
    res = _run("collision", files / "plant.json", files / "unified.json", files / "rb.json",
               "--json", out, "--csv", csv, "--runs", "2", "--seed", "4", "--quick", "--quiet")
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert set(d["results"]) == {"collision_inside", "collision_outside"}
    assert set(d["results"]["collision_inside"]) == {"unified", "rb"}
    runs = d["results"]["collision_inside"]["unified"]["runs"]
    assert [r["seed"] for r in runs] == [4, 5]
    row = next(r for r in d["table"]["rows"] if r["experiment"] == "collision_inside" and r["metric"] == "t_contact")
    assert row["values"]["lf"] is None and row["values"]["unified"] > 0 and row["paper"]["rb"] == 0.90
    assert csv.read_text().startswith("experiment,metric,unit,unified,lf,rb")
    assert "contact established" in res.stdout and "wrote" in res.stdout
    assert "trajectory" not in res.stdout  # only the experiments that ran are listed


def test_trajectory_and_peg_in_hole_with_all_axes_gains(files, tmp_path):
    out = tmp_path / "t.json"
    res = _run("peg-in-hole", files / "plant.json", files / "rb_all.json", "--json", out, "--runs", "1",
               "--quick", "-q")
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    peg = d["results"]["peg-in-hole"]["rb"]
    assert peg["settings"]["axis_gains"]["y"] == GAINS["rb"] and peg["runs"][0]["seed"] == 0
    assert peg["settings"]["mu"] == 0.3 and peg["settings"]["timeout"] == 20.0  # --quick
    assert set(peg["trace"]) == {"t", "X", "Y", "Z", "Fx", "Fy", "Fz"}
    res = _run("trajectory", files / "plant.json", files / "lf.json", "--json", out, "--runs", "1", "-q")
    assert res.exit_code == 0, res.output
    tr = json.loads(out.read_text())["results"]["trajectory"]["lf"]
    assert tr["summary"]["xp_rmse"]["mean"] > 0 and tr["settings"]["transition"] == 0.25


def test_gear_and_board_commands_and_friction_option(files, tmp_path):
    out = tmp_path / "g.json"
    for kind in ("gear", "board"):
        res = _run(kind, files / "plant.json", files / "rb_all.json", "--json", out, "--runs", "1", "--quick",
                   "--friction", "0.1", "-q")
        assert res.exit_code == 0, res.output
        r = json.loads(out.read_text())["results"][kind]["rb"]
        assert r["settings"]["mu"] == 0.1 and r["runs"][0]["inserted"] in (True, False)
        row = next(x for x in json.loads(out.read_text())["table"]["rows"]
                   if x["experiment"] == kind and x["metric"] == "t_total_best")
        assert row["paper"]["unified"] in (63.5, 26.7)
    res = _run("peg-in-hole", files / "plant.json", files / "rb_all.json", "--json", out, "--friction", "-0.2", "-q")
    assert res.exit_code == 2  # an option error (issue 23 item 6: it was exit 1, not naming the option first)
    assert res.stderr.startswith("mmtool: error: --friction -0.2: outside [0, 2]")
    assert len(res.stderr.strip().splitlines()) == 1


def test_peg_in_hole_needs_the_gains_of_every_axis(files, tmp_path):
    res = _run("peg-in-hole", files / "plant.json", files / "rb.json", "--json", tmp_path / "o.json", "-q")
    assert res.exit_code == 2
    assert "no rb gains for axis 'y'" in res.stderr and "mmtool tune --axis y" in res.stderr


@pytest.mark.parametrize("content,code,match", [
    (None, 1, "gains file not found"),
    ({"arch": "unified", "gains": {"c_F_M": 1.0, "c_F_mu": 1.0, "k_x": 1.0, "T_filter": 0.01}}, 1,
     "unified gains miss key 'c_x'"),
    ({"arch": "pid", "gains": {}}, 1, "key 'arch' must be one of unified, lf, rb"),
    ("{not json", 1, "g.json"),
], ids=["missing-file", "wrong-keys", "bad-arch", "malformed"])
def test_gains_file_errors_are_one_line(files, tmp_path, content, code, match):
    g = tmp_path / "g.json"
    if isinstance(content, dict):
        g.write_text(json.dumps(content))
    elif isinstance(content, str):
        g.write_text(content)
    out = tmp_path / "o.json"
    res = _run("collision", files / "plant.json", g, "--json", out, "-q")
    assert res.exit_code == code, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and match in err and "g.json" in err and "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.parametrize("args,match", [
    (["swing"], "experiment 'swing' unknown"),
    (["collision", "--runs", "0"], "--runs 0"),
    (["collision", "--seed", "-1"], "--seed -1"),
    (["collision", "--robot-delay", "-0.0005"], "--robot-delay -0.0005: outside [0, 1] s"),
    (["collision", "--macro-v-max", "0"], "--macro-v-max 0: outside (0, 10] m/s"),
], ids=["kind", "runs", "seed", "robot-delay", "macro-v-max"])
def test_option_errors(files, tmp_path, args, match):
    kind, rest = args[0], args[1:]
    res = _run(kind, files / "plant.json", files / "rb.json", "--json", tmp_path / "o.json", *rest, "-q")
    assert res.exit_code == 2, res.output
    assert match in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_an_axis_the_plant_lacks_is_a_plant_error(files, tmp_path):
    res = _run("collision", files / "plant.json", files / "rb.json", "--json", tmp_path / "o.json", "--axis", "q", "-q")
    assert res.exit_code == 1, res.output  # as in tune: the plant lacks it (issue 23 item 6)
    assert "axis 'q' (--axis) not in the plant" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_unrepresentable_robot_delay_names_the_nearest_value(files, tmp_path):
    res = _run("collision", files / "plant.json", files / "rb.json", "--json", tmp_path / "o.json",
               "--robot-delay", "0.0005", "-q")
    assert res.exit_code == 1, res.output  # the plant's interface, as overridden, cannot be emulated
    assert "robot_delay: 0.0005 s is not a multiple" in res.stderr and "nearest value the emulator can " \
        "represent is 0 s" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.json").exists()


def test_duplicate_architecture_is_refused(files, tmp_path):
    res = _run("collision", files / "plant.json", files / "rb.json", files / "rb_all.json",
               "--json", tmp_path / "o.json", "-q")
    assert res.exit_code == 2 and "a second gains file for 'rb'" in res.stderr


def test_robot_period_and_delay_reach_the_emulator(files, tmp_path):
    out = tmp_path / "o.json"
    res = _run("collision", files / "plant.json", files / "rb.json", "--json", out, "--runs", "1", "--quick",
               "--robot-period", "0.008", "--robot-delay", "0.004", "-q")
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    cfg = d["results"]["collision_inside"]["rb"]["settings"]["config"]  # the interface the run used
    assert cfg["robot_period"] == 0.008 and cfg["robot_delay"] == 0.004
    slow = d["results"]["collision_inside"]["rb"]["runs"][0]["t_contact"]
    res = _run("collision", files / "plant.json", files / "rb.json", "--json", out, "--runs", "1", "--quick", "-q")
    fast = json.loads(out.read_text())["results"]["collision_inside"]["rb"]["runs"][0]["t_contact"]
    assert slow > fast  # the robot starts later
    res = _run("collision", files / "plant.json", files / "rb.json", "--json", out, "--runs", "1", "--quick",
               "--macro-v-max", "0.005", "-q")
    d = json.loads(out.read_text())
    assert d["config"]["macro_v_max"] == 0.005
    # 2 mm at <= 5 mm/s (x K_M = 1.25) takes at least 0.32 s
    assert d["results"]["collision_inside"]["rb"]["runs"][0]["t_contact"] >= 2e-3 / (1.25 * 0.005)


def test_bandwidth_prints_model_and_frf_cutoffs(files, tmp_path):
    out = tmp_path / "bw.json"
    res = _run("bandwidth", files / "plant.json", files / "rb.json", "--json", out, "--runs", "1", "--quick", "-q")
    assert res.exit_code == 0, res.output
    b = json.loads(out.read_text())["results"]["bandwidth"]["rb"]
    assert 1.3 < b["cutoff_hz"]["mean"] < 1.7 and b["settings"]["duration"] == 20.0
    assert "bandwidth rb: model order" in res.stdout and "H1 FRF -3 dB" in res.stdout
