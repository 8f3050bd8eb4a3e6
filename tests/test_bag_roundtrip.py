"""emulate -> ROS 2 bag -> identify: the bag route against the CSV route, the robot clock's jitter,
and a clock offset moving the identified delay (docs/contract.md, "ROS 2 bags")."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("rosbags")

from mmtool.cli import app  # noqa: E402
from mmtool.emulator.recordings import RecordingPlan, make_identification_recordings, macro_sweep  # noqa: E402
from mmtool.models import default_plant  # noqa: E402
from mmtool.sysid.manifest import identify_manifest  # noqa: E402

runner = CliRunner()
PLAN = RecordingPlan(axes=("x",), positions=1, repetitions=1)


def _params(res):
    return {(i, k): (r.value(k), r.std(k)) for i, r in res.results.items() for k in r.params
            if not r.params[k].fixed}


@pytest.fixture(scope="module")
def one_rate(tmp_path_factory):
    """A plant whose robot runs at the controller period (1 ms): every topic of the bag then has
    the CSV's samples, so the two routes must agree to rounding."""
    plant = default_plant().with_robot(0.001, 0.002)
    root = tmp_path_factory.mktemp("roundtrip")
    csv = make_identification_recordings(plant, root / "csv", seed=5, plan=PLAN, csv_digits=17)
    return plant, root, identify_manifest(csv.manifest)


@pytest.mark.slow
def test_bag_route_equals_csv_route_without_jitter(one_rate):
    plant, root, csv_res = one_rate
    bag = make_identification_recordings(plant, root / "mcap", seed=5, plan=PLAN, file_format="mcap")
    bag_res = identify_manifest(bag.manifest)
    a, b = _params(csv_res), _params(bag_res)
    assert a.keys() == b.keys() and len(a) >= 15
    for k in a:
        assert b[k][0] == pytest.approx(a[k][0], rel=1e-12, abs=1e-15), k
        assert b[k][1] == pytest.approx(a[k][1], rel=1e-9), k
    assert bag_res.plant.axes["x"].interface == csv_res.plant.axes["x"].interface
    assert all(c.passed for c in bag_res.checks)


@pytest.mark.slow
def test_bag_route_with_clock_jitter_within_two_std(one_rate):
    plant, root, csv_res = one_rate
    bag = make_identification_recordings(plant, root / "jitter", seed=5, plan=PLAN, file_format="mcap",
                                         clock_jitter=5e-5)  # 50 us on a 1 ms robot period
    res = identify_manifest(bag.manifest)
    a, b = _params(csv_res), _params(res)
    moved = 0
    for k in a:
        assert abs(b[k][0] - a[k][0]) <= 2 * a[k][1], (k, a[k], b[k])
        moved += b[k][0] != a[k][0]
    assert moved >= 3  # the jitter did reach the macro datasets (robot topics)
    grid = json.loads(json.dumps(res.to_dict()["datasets"][0]))
    assert grid["id"] == "x_macro_p01_r1"


@pytest.mark.slow
def test_emulate_mcap_cli_then_identify_manifest(tmp_path):
    """The default plant (robot at 8 ms, the end-effector at 1 kHz), jittered robot clock: the
    written manifest reads the bags and its checks pass; the robot latency is recovered."""
    plant = tmp_path / "plant.json"
    from mmtool.contract import save_plant

    save_plant(plant, default_plant())
    out = tmp_path / "lab"
    r = runner.invoke(app, ["-q", "emulate", "identification", str(plant), "--out", str(out), "--axes", "x",
                            "--positions", "1", "--format", "mcap", "--clock-jitter", "1e-4"])
    assert r.exit_code == 0, r.output
    assert (out / "x" / "macro_p01_r1" / "metadata.yaml").is_file()
    text = (out / "manifest.toml").read_text()
    assert 'input = "/robot/cmd_vel.twist.linear.x"' in text and "controller_period_s = 0.001" in text
    r = runner.invoke(app, ["-q", "identify", str(out / "manifest.toml"), "--json", str(tmp_path / "p.json"),
                            "--report-json", str(tmp_path / "r.json")])
    assert r.exit_code == 0, r.output
    p = json.loads((tmp_path / "p.json").read_text())
    assert p["axes"]["x"]["robot"] == {"period_s": 0.008, "delay_s": 0.001}
    rep = json.loads((tmp_path / "r.json").read_text())
    macro = next(d for d in rep["datasets"] if d["id"] == "x_macro_p01_r1")
    assert macro["bag"] is True and "time" not in macro
    assert macro["result"]["info"]["data"]["grid"]["topic"] == "/robot/cmd_vel"


@pytest.mark.slow
def test_default_plant_bag_route_against_csv_route(tmp_path):
    """The default plant (robot at 8 ms): the micro sweeps (1 kHz topics on the controller's
    clock) have the CSV's samples, so their parameters are the CSV route's to the bit; the
    stiffness probes read the robot's position at 8 ms (interpolated), and the flexure takes its
    k_env from them: within 2 std of the CSV route; the macro sweeps are recorded at the robot
    period (their own experiment: the checks of the manifest hold). With a robot clock jitter of
    0.1 ms every parameter stays within 2 std of the jitter-free bag's."""
    plant = default_plant()
    csv = identify_manifest(make_identification_recordings(plant, tmp_path / "csv", seed=2, plan=PLAN,
                                                           csv_digits=17).manifest)
    bag = identify_manifest(make_identification_recordings(plant, tmp_path / "bag", seed=2, plan=PLAN,
                                                           file_format="mcap").manifest)
    jit = identify_manifest(make_identification_recordings(plant, tmp_path / "jit", seed=2, plan=PLAN,
                                                           file_format="mcap", clock_jitter=1e-4).manifest)
    a, b, c = _params(csv), _params(bag), _params(jit)
    micro = [k for k in a if "micro" in k[0]]
    assert len(micro) == 4
    for k in micro:
        assert b[k][0] == a[k][0], k
    for k in a:
        if "flexure" in k[0] or "env" in k[0]:
            assert abs(b[k][0] - a[k][0]) <= 2 * a[k][1], (k, a[k], b[k])
    assert all(ch.passed for ch in bag.checks) and all(ch.passed for ch in jit.checks)
    for k in b:
        assert abs(c[k][0] - b[k][0]) <= 2 * b[k][1], (k, b[k], c[k])
    assert bag.plant.axes["x"].interface == csv.plant.axes["x"].interface  # 8 ms, 1 ms


@pytest.mark.parametrize("args, match", [
    (["--format", "mcap", "--clock-jitter", "-1e-4"], "--clock-jitter: must be a finite time >= 0"),
    (["--format", "mcap", "--clock-jitter", "0.001"], "at most a twelfth of the robot period"),
    (["--clock-jitter", "1e-4"], "applies to --format mcap only"),
    (["--format", "rosbag"], "--format: unknown value 'rosbag'; use csv or mcap"),
], ids=["negative", "too-large", "csv", "format"])
def test_emulate_bag_options_refused(tmp_path, args, match):
    from mmtool.contract import save_plant

    save_plant(tmp_path / "p.json", default_plant())
    r = runner.invoke(app, ["emulate", "identification", str(tmp_path / "p.json"), "--out", str(tmp_path / "o"),
                            "--axes", "x", "--positions", "1"] + args)
    assert r.exit_code == 2 and match in r.output, r.output
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- clock offsets

def _delay(path, **kw):
    from mmtool.bag import load_bag_signals
    from mmtool.sysid.experiment import Experiment
    from mmtool.sysid.lowpass2 import identify_lowpass2

    u, y = "/robot/cmd_vel.twist.linear.x", "/robot/joint_states.velocity[0]"
    s = load_bag_signals(path, fields=[u, y], holds=[u], **kw)
    res = identify_lowpass2(Experiment(u=s[u], y=s[y], dt=s.dt), zeta=1.0, delay="auto")
    return res.value("delay_s"), res.std("delay_s")


@pytest.mark.slow
def test_clock_offset_moves_the_delay_by_exactly_that_amount(tmp_path):
    """The robot clock 16 ms late (two robot periods) puts 16 ms into the identified delay;
    --time-offset corrects it back to the same samples and the same delay, bit for bit."""
    from mmtool.emulator.ros_driver import write_recording_bag
    from mmtool.emulator.recordings import SESSION_START_NS

    ax = default_plant().axis("x")
    rec = macro_sweep(ax, RecordingPlan(macro_duration=8.0), seed=11)
    for name, off in (("ref", 0.0), ("late", 0.016)):
        write_recording_bag(rec, tmp_path / name, axis="x", robot_period=0.008, start_ns=SESSION_START_NS,
                            clock_offset=off)
    tau0, sd = _delay(tmp_path / "ref")
    tau_late, _ = _delay(tmp_path / "late")
    tau_fixed, _ = _delay(tmp_path / "late", time_offsets={"/robot/joint_states": -0.016})
    assert tau0 == pytest.approx(ax.interface.delay_s, abs=3 * sd + 1e-4)
    # the delayed record loses its last two robot samples (in the rest at the end): 1e-6 s of 16 ms
    assert tau_late - tau0 == pytest.approx(0.016, abs=1e-6)
    assert tau_fixed == tau0
