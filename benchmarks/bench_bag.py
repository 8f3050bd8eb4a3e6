"""Reading speed of mmtool.bag.load_bag_signals against a bare rosbags loop, in the same run.

An emulated macro sweep written as a ROS 2 bag (``mmtool.emulator.ros_driver``: 13001
messages on each of three 1 kHz topics, 1626 on each of two robot topics; MCAP, zstd chunks),
read three ways, best of 3:

- baseline: ``rosbags.rosbag2.Reader`` + ``deserialize_cdr`` of every message of the two
  wanted topics, their header stamps and one field each appended to lists (what a script does);
- mmtool: :func:`mmtool.bag.load_bag_signals` of the same two fields (stamp checks, the grid rule);
- mmtool, one rate: the micro sweep's two 1 kHz fields.

Run: ``.venv/bin/python benchmarks/bench_bag.py``.

Measured 2026-12-24 on the shared 2-core machine at load 17 (same run): robot topics, bare
loop 0.133 s, load_bag_signals 0.142 s (1.07x); end-effector topics 0.475 s against 0.520 s
(1.09x), about 20 us per message, nearly all of it rosbags' deserialization.  Before the
standard typestore was used as it is (every type re-registered per bag): 1.88x and 1.32x.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bench_io import best_of  # the benchmarks folder is the script's own (sys.path[0])
from mmtool.bag import load_bag_signals, typestore
from mmtool.emulator.recordings import SESSION_START_NS, RecordingPlan, macro_sweep
from mmtool.emulator.ros_driver import write_recording_bag
from mmtool.models import default_plant


def bare(path: Path, topics: dict[str, tuple]) -> None:
    from rosbags.rosbag2 import Reader

    ts = typestore()
    out = {t: ([], []) for t in topics}
    with Reader(path) as r:
        conns = [c for c in r.connections if c.topic in topics]
        for c, _, raw in r.messages(connections=conns):
            m = ts.deserialize_cdr(raw, c.msgtype)
            st, vals = out[c.topic]
            st.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            v = m
            for p in topics[c.topic]:
                v = v[p] if isinstance(p, int) else getattr(v, p)
            vals.append(float(v))


def main() -> None:
    rec = macro_sweep(default_plant().axis("x"), RecordingPlan(), seed=1)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "macro"
        write_recording_bag(rec, p, axis="x", robot_period=0.008, start_ns=SESSION_START_NS)
        size = sum(f.stat().st_size for f in p.iterdir())
        print(f"bag {size / 1e6:.2f} MB, load {os.getloadavg()[0]:.1f}")
        robot = {"/robot/cmd_vel": ("twist", "linear", "x"), "/robot/joint_states": ("velocity", 0)}
        ee = {"/arcc/cmd_vel": ("twist", "linear", "x"), "/arcc/joint_states": ("velocity", 0)}
        u, y = "/robot/cmd_vel.twist.linear.x", "/robot/joint_states.velocity[0]"
        ua, va = "/arcc/cmd_vel.twist.linear.x", "/arcc/joint_states.velocity[0]"
        for name, topics, fields, n in (("robot topics (2 x 1626 msgs)", robot, [u, y], 2 * 1626),
                                        ("end-effector topics (2 x 13001 msgs)", ee, [ua, va], 2 * 13001)):
            t_bare = best_of(lambda: bare(p, topics))
            t_mm = best_of(lambda: load_bag_signals(p, fields=fields, holds=fields[:1]))
            print(f"{name}: bare rosbags loop {t_bare:.3f} s ({1e6 * t_bare / n:.1f} us/msg), "
                  f"load_bag_signals {t_mm:.3f} s ({1e6 * t_mm / n:.1f} us/msg), ratio {t_mm / t_bare:.2f}")


if __name__ == "__main__":
    main()
