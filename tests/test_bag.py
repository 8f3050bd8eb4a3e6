"""ROS 2 bags (mmtool.bag): fields by path onto one grid, stamps checked, bags written by hand with
rosbags' own writer, split/compressed/sqlite3 storage, --msg-dir, the CLI and the manifest."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool import bag as mbag
from mmtool.cli import app
from mmtool.errors import DataError, OptionError, PlantError

pytest.importorskip("rosbags")

T0 = 1_767_225_600 * 1_000_000_000  # an epoch stamp: float seconds would lose ~0.2 us here
runner = CliRunner()


def _ts():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.LATEST)


def _header(T, ns: int, frame: str = "base"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                    frame_id=frame)


def _write_by_hand(path: Path, streams, *, storage: str = "mcap", msgdefs: bool = True, ts=None):
    """A bag written with rosbags' own Writer: ``streams`` = [(topic, msgtype, [(log_ns, msg)])]."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = ts or _ts()
    plug = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plug) as w:
        conns = []
        for topic, msgtype, _ in streams:
            if msgdefs:
                conns.append(w.add_connection(topic, msgtype, typestore=ts))
            else:  # a bag without message definitions (as older recorders wrote them)
                conns.append(w.add_connection(topic, msgtype, msgdef="", rihs01="RIHS01_" + "0" * 64))
        msgs = sorted((log, j, i) for j, (_, _, ms) in enumerate(streams) for i, (log, _) in enumerate(ms))
        for log, j, i in msgs:
            w.write(conns[j], log, ts.serialize_cdr(streams[j][2][i][1], streams[j][1]))
    return path


def _lowpass2_bag(path: Path, *, storage="mcap", rate_cmd=1000, rate_meas=1000, output_mm=False,
                  noise=0.0, seed=0):
    """A known K wc^2/(s^2 + 2 zeta wc s + wc^2) driven by a held chirp command (TwistStamped),
    measured as JointState (velocity[1]; position[0] a ramp), stamps by hand."""
    import scipy.signal as sig

    ts = _ts()
    T = ts.types
    K, zeta, fc = 1.2, 0.7, 5.0
    wc = 2 * np.pi * fc
    fs = 1000.0
    n = 8000
    t = np.arange(n) / fs
    u = 0.1 * sig.chirp(t, 0.5, t[-1], 40.0) * np.clip(t / 0.5, 0, 1) * np.clip((t[-1] - t) / 0.5, 0, 1)
    step = int(fs / rate_cmd)
    u_held = np.repeat(u[::step], step)[:n]
    sysd = sig.cont2discrete(sig.tf2ss([K * wc**2], [1, 2 * zeta * wc, wc**2]), 1 / fs, method="zoh")
    y = sig.dlsim(sysd, u_held)[1].ravel()
    y = y + noise * np.random.default_rng(seed).standard_normal(n)
    V3, Tw, TwS = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistStamped"]
    JS = T["sensor_msgs/msg/JointState"]
    z = V3(x=0.0, y=0.0, z=0.0)
    cmd = [(T0 + k * 10**6 + 50_000, TwS(header=_header(T, T0 + k * 10**6),
                                          twist=Tw(linear=V3(x=float(u[k]), y=0.0, z=0.0), angular=z)))
           for k in range(0, n, step)]
    mstep = int(fs / rate_meas)
    scale = 1e3 if output_mm else 1.0
    meas = [(T0 + k * 10**6 + 80_000, JS(header=_header(T, T0 + k * 10**6), name=["a", "b"],
                                          position=np.array([k * 1e-3, 0.0]),
                                          velocity=np.array([0.0, -scale * y[k]]), effort=np.zeros(0)))
            for k in range(0, n, mstep)]
    _write_by_hand(path, [("/robot/cmd_vel", "geometry_msgs/msg/TwistStamped", cmd),
                          ("/robot/joint_states", "sensor_msgs/msg/JointState", meas)], storage=storage)
    return {"K": K, "zeta": zeta, "fc_hz": fc, "u": u, "y": y}


CMD = "/robot/cmd_vel.twist.linear.x"
VEL = "/robot/joint_states.velocity[1]"


# --------------------------------------------------------------------------- fields

@pytest.mark.parametrize("text, terms", [
    ("/a/b.c", ((1.0, "/a/b", ("c",)),)),
    ("/arcc/joint_states.velocity[0]", ((1.0, "/arcc/joint_states", ("velocity", 0)),)),
    ("/x.a[2].b[10].c", ((1.0, "/x", ("a", 2, "b", 10, "c")),)),
    ("/r.p[0] + /e.p[1]", ((1.0, "/r", ("p", 0)), (1.0, "/e", ("p", 1)))),
    ("/r.p[0] - /e.p[1]", ((1.0, "/r", ("p", 0)), (-1.0, "/e", ("p", 1)))),
], ids=["simple", "index", "nested", "sum", "difference"])
def test_parse_field(text, terms):
    assert mbag.parse_field(text).terms == terms


@pytest.mark.parametrize("text, match", [
    ("robot.x", "not a topic name"), ("/robot", "no message field"), ("/robot.", "cannot read"),
    ("/robot.a[x]", "cannot read"), ("/robot.[0]", "cannot read"), ("", "expected a bag field"),
], ids=["no-slash", "no-field", "empty-path", "bad-index", "index-first", "empty"])
def test_parse_field_refuses(text, match):
    with pytest.raises(OptionError, match=match):
        mbag.parse_field(text, "--input")


# --------------------------------------------------------------------------- a bag written by hand

def test_bag_written_by_rosbags_writer_grid_rule_exact(tmp_path):
    """Types and stamps by hand (epoch stamps): the 125 Hz command is held onto the 125 Hz grid
    (the slowest topic; the command's among equals), the 1 kHz measurement is interpolated there;
    without jitter the grid instants are the stamps and the values the recorded ones, bit for bit."""
    truth = _lowpass2_bag(tmp_path / "b", rate_cmd=125, rate_meas=1000)
    s = mbag.load_bag_signals(tmp_path / "b", fields=[CMD, VEL], holds=[CMD])
    assert s.grid["topic"] == "/robot/cmd_vel"
    assert s.dt == 0.008 and s.n_samples == 1000
    np.testing.assert_array_equal(s[CMD], truth["u"][::8])
    np.testing.assert_array_equal(s[VEL], -truth["y"][::8])
    assert s.t[0] == 0.0 and s.grid["start_stamp_ns"] == T0
    assert "zero-order hold of /robot/cmd_vel (125 Hz)" in s.note
    assert "linear interpolation of /robot/joint_states (1000 Hz)" in s.note
    # forcing the 1 kHz grid: the command held between its stamps
    s2 = mbag.load_bag_signals(tmp_path / "b", fields=[CMD, VEL], holds=[CMD], grid="/robot/joint_states")
    np.testing.assert_array_equal(s2[CMD], np.repeat(truth["u"][::8], 8)[:s2.n_samples])
    # receive times (50 / 80 us after the stamps): the same samples, a shifted origin
    s3 = mbag.load_bag_signals(tmp_path / "b", fields=[CMD, VEL], holds=[CMD], time_source="receive")
    assert s3.grid["topics"]["/robot/cmd_vel"]["time_source"] == "receive"
    # the measurement is received later (80 us against 50 us): the grid's first instant is cut
    assert s3.grid["start_stamp_ns"] == T0 + 8_050_000 and s3.n_samples == 999


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_identify_lowpass2_from_hand_written_bag_cli(tmp_path, storage):
    """A known lowpass2 recovered through the CLI from a bag whose output is in mm with a reversed
    sign (--output-scale -1e-3)."""
    truth = _lowpass2_bag(tmp_path / "b", storage=storage, output_mm=True, noise=1e-5)
    out = tmp_path / "fit.json"
    r = runner.invoke(app, ["-q", "identify", "lowpass2", str(tmp_path / "b"), "--input", CMD, "--output", VEL,
                            "--output-scale", "-1e-3", "--json", str(out)])
    assert r.exit_code == 0, r.output
    import json

    d = json.loads(out.read_text())
    assert d["params"]["K"] == pytest.approx(truth["K"], rel=2e-3)
    assert d["params"]["zeta"] == pytest.approx(truth["zeta"], rel=5e-3)
    assert d["params"]["fc_hz"] == pytest.approx(truth["fc_hz"], rel=2e-3)
    assert d["data"][0]["format"] == "rosbag2" and d["data"][0]["grid"]["fields"][VEL]["scale"] == -1e-3
    assert "x -0.001" in r.output  # the scale is stated


# --------------------------------------------------------------------------- errors naming what the bag has

@pytest.fixture(scope="module")
def handbag(tmp_path_factory):
    p = tmp_path_factory.mktemp("bag") / "b"
    _lowpass2_bag(p, rate_cmd=125)
    return p


@pytest.mark.parametrize("field, match", [
    ("/robot/joint_state.velocity[1]", r"topic /robot/joint_state is not in the bag \(did you mean "
                                       r"/robot/joint_states\?\); the bag has: /robot/cmd_vel \(geometry_msgs"),
    ("/robot/cmd_vel.twist.linear.q", r"has no field 'q'; its fields: x, y, z"),
    ("/robot/cmd_vel.twst.linear.x", r"has no field 'twst' \(did you mean 'twist'\?\); its fields: header, twist"),
    ("/robot/joint_states.velocity", r"is an array; give an element, e.g. /robot/joint_states.velocity\[0\]"),
    ("/robot/joint_states.header", r"is a message \(std_msgs/msg/Header\), not a number"),
    ("/robot/joint_states.name[0]", r"is a string, not a number"),
    ("/robot/cmd_vel.twist[0]", r"is not an array"),
    ("/robot/joint_states.velocity[5]", r"has no element there"),
], ids=["topic", "leaf", "middle", "array", "message", "string", "index-on-message", "index-range"])
def test_unknown_topic_or_field_lists_what_the_bag_has(handbag, field, match):
    with pytest.raises(DataError, match=match):
        mbag.load_bag_signals(handbag, fields=[CMD, field], holds=[CMD])


def test_not_a_bag_and_missing_bag(tmp_path):
    with pytest.raises(DataError, match="bag not found"):
        mbag.load_bag_signals(tmp_path / "nope", fields=[CMD])
    (tmp_path / "x.mcap").write_bytes(b"garbage")
    with pytest.raises(DataError, match="no metadata.yaml"):
        mbag.load_bag_signals(tmp_path / "x.mcap", fields=[CMD])
    (tmp_path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(DataError, match="not a readable rosbag2 bag"):
        mbag.load_bag_signals(tmp_path / "x.mcap", fields=[CMD])


def _stamped_bag(path, stamps_ns, *, topic="/s", log=None):
    ts = _ts()
    T = ts.types
    Wr, WrS, V3 = T["geometry_msgs/msg/Wrench"], T["geometry_msgs/msg/WrenchStamped"], T["geometry_msgs/msg/Vector3"]
    msgs = [(int(log[i] if log is not None else T0 + i * 10**6),
             WrS(header=_header(T, int(s)), wrench=Wr(force=V3(x=float(i), y=0.0, z=0.0), torque=V3(x=0.0, y=0.0, z=0.0))))
            for i, s in enumerate(stamps_ns)]
    return _write_by_hand(path, [(topic, "geometry_msgs/msg/WrenchStamped", msgs)])


@pytest.mark.parametrize("case, match", [
    ("duplicated", r"topic /s: duplicated header stamp at t = 0.05 s after its first message \(message 52"),
    ("backward", r"topic /s: backward header stamp at t = 0.0495 s"),
    ("gap", r"topic /s: gap of 0.005 s \(5 periods of 0.001 s\) at t = 0.05 s"),
    ("jitter", r"topic /s: header stamps jitter by up to 60 % .*bag tolerance 50 %.*resample"),
], ids=lambda x: x if len(x) < 12 else "")
def test_stamps_duplicated_backward_gap_jitter_name_topic_and_time(tmp_path, case, match):
    s = T0 + np.arange(100, dtype=np.int64) * 10**6
    if case == "duplicated":
        s[51] = s[50]
    elif case == "backward":
        s[51] = s[50] - 500_000
    elif case == "gap":
        s[51:] += 4 * 10**6
    else:
        s[51] += 600_000
    _stamped_bag(tmp_path / "b", s)
    with pytest.raises(DataError, match=match):
        mbag.load_bag_signals(tmp_path / "b", fields=["/s.wrench.force.x"])
    if case == "jitter":  # accepted with resample, the grid stated; the jitter reported
        r = mbag.load_bag_signals(tmp_path / "b", fields=["/s.wrench.force.x"], resample=True)
        assert r.grid["max_jitter"] == pytest.approx(0.6)
        # linear interpolation at the uniform instants: sample 51 is at 51.6 ms, value 51
        assert r["/s.wrench.force.x"][51] == pytest.approx(50 + 1 / 1.6)


def test_receive_time_jitter_needs_resample_header_does_not(tmp_path):
    """Receive times bunched by an ordinary computer (0.2-1.8 ms steps) are refused without
    resample; the header stamps of the same messages are exact."""
    n = 200
    s = T0 + np.arange(n, dtype=np.int64) * 10**6
    rng = np.random.default_rng(1)
    log = s + 300_000 + rng.integers(0, 800_000, n)
    log = np.maximum.accumulate(log + np.arange(n))  # increasing, as the recorder writes them
    _stamped_bag(tmp_path / "b", s, log=log)
    f = "/s.wrench.force.x"
    h = mbag.load_bag_signals(tmp_path / "b", fields=[f])
    np.testing.assert_array_equal(h[f], np.arange(n, dtype=float))
    with pytest.raises(DataError, match="receive stamps jitter.*receive-time stamps usually do"):
        mbag.load_bag_signals(tmp_path / "b", fields=[f], time_source="receive")
    r = mbag.load_bag_signals(tmp_path / "b", fields=[f], time_source="receive", resample=True)
    assert r.grid["topics"]["/s"]["time_source"] == "receive" and r.n_samples == n


def test_header_time_source_on_a_message_without_header(tmp_path):
    ts = _ts()
    F64 = ts.types["std_msgs/msg/Float64"]
    msgs = [(T0 + i * 10**6, F64(data=float(i))) for i in range(50)]
    _write_by_hand(tmp_path / "b", [("/f", "std_msgs/msg/Float64", msgs)])
    s = mbag.load_bag_signals(tmp_path / "b", fields=["/f.data"])  # default: receive time
    assert s.grid["topics"]["/f"]["time_source"] == "receive" and s.dt == 0.001
    with pytest.raises(DataError, match="topic /f .*has no header stamp; use time_source receive"):
        mbag.load_bag_signals(tmp_path / "b", fields=["/f.data"], time_source="header")


def test_window_and_time_offset(handbag):
    full = mbag.load_bag_signals(handbag, fields=[CMD, VEL], holds=[CMD])
    w = mbag.load_bag_signals(handbag, fields=[CMD, VEL], holds=[CMD], window=(1.0, 3.0))
    assert w.n_samples == 251 and w.grid["start_stamp_ns"] == T0 + 10**9
    np.testing.assert_array_equal(w[CMD], full[CMD][125:376])
    # the measurement's clock 16 ms late: its samples 2 grid steps later
    o = mbag.load_bag_signals(handbag, fields=[CMD, VEL], holds=[CMD], time_offsets={"/robot/joint_states": 0.016})
    np.testing.assert_array_equal(o[VEL], full[VEL][:o.n_samples])
    np.testing.assert_array_equal(o[CMD], full[CMD][2:])
    assert "/robot/joint_states stamps + 0.016 s" in o.note
    with pytest.raises(DataError, match="time offset for topic /nope, which is not in the bag"):
        mbag.load_bag_signals(handbag, fields=[CMD], time_offsets={"/nope": 1.0})
    with pytest.raises(DataError, match="window 100-200 s starts after the end"):
        mbag.load_bag_signals(handbag, fields=[CMD], window=(100.0, 200.0))
    with pytest.raises(OptionError, match="window"):
        mbag.load_bag_signals(handbag, fields=[CMD], window=(3.0, 1.0))


@pytest.mark.parametrize("items, match", [
    (["/a"], "expected /topic=SECONDS"), (["a=1"], "not a topic name"), (["/a=x"], "must be a number"),
    (["/a=1e9"], "86400"), (["/a=1", "/a=2"], "given twice"),
], ids=["no-value", "no-slash", "not-number", "huge", "twice"])
def test_time_offset_option_refused(items, match):
    with pytest.raises(OptionError, match=match):
        mbag.parse_time_offsets(items)


# --------------------------------------------------------------------------- storage variants

@pytest.mark.parametrize("storage, compression", [("mcap", None), ("sqlite3", None), ("sqlite3", "file"),
                                                  ("sqlite3", "message"), ("mcap", "message"),
                                                  ("mcap", "storage")])
def test_storage_and_compression_round_trip(tmp_path, storage, compression):
    ts = mbag.typestore()
    T = ts.types
    F = T["geometry_msgs/msg/WrenchStamped"]
    V3, Wr = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Wrench"]
    n = 300
    st = T0 + np.arange(n, dtype=np.int64) * 10**6
    vals = np.sin(np.arange(n) * 0.1)
    msgs = [F(header=_header(T, int(s)), wrench=Wr(force=V3(x=float(v), y=0.0, z=0.0),
                                                   torque=V3(x=0.0, y=0.0, z=0.0))) for s, v in zip(st, vals)]
    mbag.write_bag(tmp_path / "b", [mbag.BagStream("/w", "geometry_msgs/msg/WrenchStamped", st, msgs)],
                   storage=storage, compression=compression)
    s = mbag.load_bag_signals(tmp_path / "b", fields=["/w.wrench.force.x"])
    np.testing.assert_array_equal(s["/w.wrench.force.x"], vals)


def test_split_bag(tmp_path):
    """A bag split into two storage files (ros2 bag record --max-bag-duration): metadata.yaml
    lists both; the reader joins them."""
    from ruamel.yaml import YAML

    s = T0 + np.arange(400, dtype=np.int64) * 10**6
    _stamped_bag(tmp_path / "p0", s[:200], log=s[:200])
    _stamped_bag(tmp_path / "p1", s[200:], log=s[200:])
    dest = tmp_path / "split"
    dest.mkdir()
    shutil.move(str(tmp_path / "p0" / "p0.mcap"), dest / "split_0.mcap")
    shutil.move(str(tmp_path / "p1" / "p1.mcap"), dest / "split_1.mcap")
    y = YAML()
    m0 = y.load((tmp_path / "p0" / "metadata.yaml").read_text())
    m1 = y.load((tmp_path / "p1" / "metadata.yaml").read_text())
    info = m0["rosbag2_bagfile_information"]
    f0, f1 = info["files"][0], m1["rosbag2_bagfile_information"]["files"][0]
    f0["path"], f1["path"] = "split_0.mcap", "split_1.mcap"
    info["files"] = [f0, f1]
    info["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
    info["message_count"] = 400
    info["duration"]["nanoseconds"] = int(s[-1] - s[0])
    info["topics_with_message_count"][0]["message_count"] = 400
    with open(dest / "metadata.yaml", "w") as fh:
        y.dump(m0, fh)
    r = mbag.load_bag_signals(dest, fields=["/s.wrench.force.x"])
    assert r.n_samples == 400
    np.testing.assert_array_equal(r["/s.wrench.force.x"], np.r_[np.arange(200.0), np.arange(200.0)])


def test_msg_dir_for_bags_without_definitions(tmp_path):
    """A custom message type the bag does not embed: a one-line error naming the type and
    --msg-dir; with the .msg files the fields are read."""
    from rosbags.typesys import get_types_from_msg

    text = "std_msgs/Header header\nfloat64[3] force\nfloat64 temperature\n"
    ts = _ts()
    ts.register(get_types_from_msg(text, "arcc_msgs/msg/Sensor"))
    S = ts.types["arcc_msgs/msg/Sensor"]
    msgs = [(T0 + i * 10**6, S(header=_header(ts.types, T0 + i * 10**6), force=np.array([i, 2.0 * i, 0.0]),
                                temperature=20.0)) for i in range(60)]
    _write_by_hand(tmp_path / "b", [("/arcc/sensor", "arcc_msgs/msg/Sensor", msgs)], storage="sqlite3",
                   msgdefs=False, ts=ts)
    with pytest.raises(DataError, match=r"arcc_msgs/msg/Sensor is neither embedded in the bag nor a standard "
                                        r"ROS 2 type; give its .msg files with --msg-dir"):
        mbag.load_bag_signals(tmp_path / "b", fields=["/arcc/sensor.force[1]"])
    d = tmp_path / "msgs" / "arcc_msgs" / "msg"
    d.mkdir(parents=True)
    (d / "Sensor.msg").write_text(text)
    s = mbag.load_bag_signals(tmp_path / "b", fields=["/arcc/sensor.force[1]"], msg_dir=tmp_path / "msgs")
    np.testing.assert_array_equal(s["/arcc/sensor.force[1]"], 2.0 * np.arange(60))
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no .msg files"):
        mbag.load_bag_signals(tmp_path / "b", fields=["/arcc/sensor.force[1]"], msg_dir=tmp_path / "empty")


# --------------------------------------------------------------------------- CLI error paths

def test_cli_bag_options_refused(tmp_path, handbag):
    csv = tmp_path / "r.csv"
    csv.write_text("t,u,y\n" + "\n".join(f"{i * 1e-3},{i},{i}" for i in range(50)) + "\n")
    cases = [
        (["identify", "lowpass2", str(handbag), "--input", CMD, "--output", VEL, "--time", "t"],
         "--time: does not apply to the ROS 2 bag"),
        (["identify", "lowpass2", str(csv), "--input", "u", "--output", "y", "--time", "t",
          "--time-source", "header"], "--time-source: applies to ROS 2 bags only"),
        (["identify", "lowpass2", str(handbag), "--input", CMD, "--output", VEL, "--time-source", "gps"],
         "--time-source: unknown value 'gps'"),
        (["identify", "lowpass2", str(handbag), "--input", CMD, "--output", VEL, "--window", "3"],
         "--window '3': expected START,END"),
        (["identify", "lowpass2", str(handbag), "--input", CMD, "--output", VEL, "--input-scale", "0"],
         "--input-scale 0: must be a finite non-zero factor"),
        (["identify", "lowpass2", str(handbag), "--input", CMD, "--output", VEL, "--time-offset", "x"],
         "--time-offset 'x': expected /topic=SECONDS"),
        (["identify", "stiffness", str(csv), "--force", "u", "--position", "y", "--window", "0,1"],
         "--window: applies to ROS 2 bags only"),
        (["identify", str(handbag)], "give the model first"),
    ]
    for args, match in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert match in r.output and "Traceback" not in r.output, (args, r.output)
        if "model first" not in match:  # that one is the command-line parser's usage error
            assert len(r.output.strip().splitlines()) == 1


def test_csv_scale_option(tmp_path):
    """--input-scale/--output-scale apply to CSV files too (stated in the notes)."""
    import json

    t = np.arange(4000) * 1e-3
    u = np.sign(np.sin(2 * np.pi * 0.7 * t))
    import scipy.signal as sig

    y = sig.lsim(([2.0 * 400.0], [1, 2 * 0.5 * 20.0, 400.0]), u, t)[1]
    from mmtool.io import write_table

    write_table(tmp_path / "r.csv", {"t": t, "u": u, "y": -1e3 * y})
    r = runner.invoke(app, ["-q", "identify", "lowpass2", str(tmp_path / "r.csv"), "--input", "u", "--output", "y",
                            "--time", "t", "--output-scale", "-1e-3", "--json", str(tmp_path / "o.json")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "o.json").read_text())["params"]["K"] == pytest.approx(2.0, rel=1e-3)
    assert "y x -0.001" in r.output


# --------------------------------------------------------------------------- manifests

def test_manifest_bag_keys_validated(tmp_path, handbag):
    from mmtool.sysid.manifest import read_manifest

    shutil.copytree(handbag, tmp_path / "b")
    (tmp_path / "r.csv").write_text("t,u,y\n0,0,0\n")

    def man(extra: str, file: str = "b", io: str = f'input = "{CMD}"\noutput = "{VEL}"\n'):
        p = tmp_path / "m.toml"
        p.write_text(f'[[dataset]]\nid = "d"\nmodel = "lowpass2"\naxis = "x"\nrole = "macro"\nfile = "{file}"\n'
                     + io + extra)
        return p

    d = read_manifest(man('window = [1.0, 3.0]\ntime_offset = {"/robot/joint_states" = 0.002}\n'
                          'output_scale = -1.0\ntime_source = "header"\n')).datasets[0]
    assert d.bag and d.window == (1.0, 3.0) and d.time_offset == (("/robot/joint_states", 0.002),)
    assert d.to_dict()["time_offset"] == {"/robot/joint_states": 0.002}
    # [setup] offsets and message folder apply to every bag dataset; a dataset's entries win per topic
    (tmp_path / "msgs").mkdir()
    p = man('time_offset = {"/robot/cmd_vel" = -0.001}\n')
    p.write_text('[setup]\nmsg_dir = "msgs"\ntime_source = "receive"\n'
                 'time_offset = {"/robot/joint_states" = 0.5, "/robot/cmd_vel" = 0.25}\n' + p.read_text())
    d = read_manifest(p).datasets[0]
    assert d.time_offset == (("/robot/cmd_vel", -0.001), ("/robot/joint_states", 0.5))
    assert d.msg_dir == str(tmp_path / "msgs") and d.time_source == "receive"
    for extra, file, io, match in [
        ('time = "t"\n', "b", None, "key 'time': does not apply to a ROS 2 bag"),
        ('rate_hz = 100.0\n', "b", None, "key 'rate_hz': does not apply to a ROS 2 bag"),
        ('time = "t"\nwindow = [0.0, 1.0]\n', "r.csv", 'input = "u"\noutput = "y"\n',
         "key 'window': applies to ROS 2 bags only"),
        ('', "b", 'input = "robot.x"\noutput = "y"\n', "key 'input': .*not a topic name"),
        ('window = [2.0, 1.0]\n', "b", None, "key 'window': expected \\[start, end\\]"),
        ('time_source = "gps"\n', "b", None, "key 'time_source': unknown value 'gps'"),
        ('time_offset = {"/a" = "x"}\n', "b", None, "key 'time_offset': .*must be a number"),
        ('output_scale = 0.0\n', "b", None, "key 'output_scale': must be a non-zero factor"),
        ('msg_dir = "nope"\n', "b", None, "key 'msg_dir': folder 'nope' not found"),
        ('grid = "robot"\n', "b", None, "key 'grid': expected a topic name"),
    ]:
        with pytest.raises(PlantError, match=match):
            read_manifest(man(extra, file, io) if io else man(extra, file))


def test_embedded_definition_wins_over_the_standard_one(tmp_path):
    """A bag of another release may define a standard type differently: its own definition is
    used (here std_msgs/Float64 recorded as float32, with a second field)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.EMPTY)
    ts.register(get_types_from_msg("float32 data\nint32 count\n", "std_msgs/msg/Float64"))
    F = ts.types["std_msgs/msg/Float64"]
    msgs = [(T0 + i * 10**6, F(data=np.float32(0.5 * i), count=i)) for i in range(40)]
    _write_by_hand(tmp_path / "b", [("/f", "std_msgs/msg/Float64", msgs)], ts=ts)
    s = mbag.load_bag_signals(tmp_path / "b", fields=["/f.data", "/f.count"])
    np.testing.assert_array_equal(s["/f.data"], 0.5 * np.arange(40))
    np.testing.assert_array_equal(s["/f.count"], np.arange(40.0))
