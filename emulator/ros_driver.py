"""An emulated recording as a ROS 2 lab records it: one rosbag2 bag (MCAP) per experiment.

What ``mmtool emulate identification --format mcap`` writes (``docs/contract.md``, "ROS 2
bags").  Two computers, two clocks:

- the **end-effector's real-time computer** (the controller, period ``dt``, an exact clock)
  publishes at the controller rate ``/arcc/cmd_vel`` (geometry_msgs/TwistStamped: the micro
  velocity command on the recorded axis), ``/arcc/joint_states`` (sensor_msgs/JointState,
  joints ``active`` and ``passive``: measured positions ``xa``, ``xp``; velocities: the drive's
  measured ``va`` and the backward difference of ``xp``, as a driver computes it) and
  ``/arcc/wrench`` (geometry_msgs/WrenchStamped: the measured contact force), and, at the
  robot period, the robot's velocity command ``/robot/cmd_vel`` (TwistStamped: the command
  the robot takes at that instant);
- the **robot controller** publishes ``/robot/joint_states`` (JointState, one joint named
  after the axis: measured TCP position ``xM`` and velocity ``vM``) at the robot period,
  stamped by its own clock: the controller's plus ``clock_offset`` plus a jitter (normal,
  std ``clock_jitter``, truncated at 3 std).

MCAP with zstd-compressed chunks (what ros2 bag's zstd storage presets write).
The header stamps are the sample instants on the publisher's clock; the receive time (the
bag's log time) is the controller clock's instant plus 0.1 ms for the robot's messages (the
network) and equal to it for the controller's own.  Stamps start at ``start_ns`` (an epoch
time, so the reader's integer-nanosecond handling is exercised).  Axes other than the
recorded one are at rest (0) in the Twist and Wrench messages.
"""

from __future__ import annotations

import math
from pathlib import Path


import numpy as np

from ..errors import OptionError
from .plant import Recording

__all__ = ["ROBOT_CMD", "ROBOT_STATE", "EE_CMD", "EE_STATE", "EE_WRENCH", "NETWORK_NS", "fields",
           "check_clock_jitter", "write_recording_bag"]

ROBOT_CMD = "/robot/cmd_vel"
ROBOT_STATE = "/robot/joint_states"
EE_CMD = "/arcc/cmd_vel"
EE_STATE = "/arcc/joint_states"
EE_WRENCH = "/arcc/wrench"
#: Transport latency of the robot's messages to the recording computer [ns].
NETWORK_NS = 100_000


def fields(kind: str, axis: str) -> dict[str, str]:
    """The manifest keys of a dataset ``kind`` (macro, micro_active, flexure, env) for ``axis``."""
    if axis not in ("x", "y", "z"):
        raise OptionError(f"the ROS 2 recordings name axes x, y, z (geometry_msgs vectors), got axis {axis!r}; "
                          f"record such a plant as CSV")
    if kind == "macro":
        return {"input": f"{ROBOT_CMD}.twist.linear.{axis}", "output": f"{ROBOT_STATE}.velocity[0]"}
    if kind == "micro_active":
        return {"input": f"{EE_CMD}.twist.linear.{axis}", "output": f"{EE_STATE}.velocity[0]"}
    if kind == "flexure":
        return {"input": f"{EE_STATE}.position[0]", "output": f"{EE_STATE}.position[1]"}
    if kind == "env":
        return {"force": f"{EE_WRENCH}.wrench.force.{axis}",
                "position": f"{ROBOT_STATE}.position[0] + {EE_STATE}.position[1]"}
    raise OptionError(f"unknown dataset kind {kind!r}")


def check_clock_jitter(clock_jitter: float, robot_period: float) -> float:
    """``clock_jitter`` [s] validated: finite, >= 0 and at most a twelfth of the robot period (the
    stamps, truncated at 3 std, then stay in order and inside the bag's 50 % jitter tolerance)."""
    if isinstance(clock_jitter, bool) or not isinstance(clock_jitter, (int, float)) or \
            not math.isfinite(clock_jitter) or clock_jitter < 0:
        raise OptionError(f"--clock-jitter: must be a finite time >= 0 s, got {clock_jitter!r}; e.g. 0.0002")
    if clock_jitter > robot_period / 12:
        raise OptionError(f"--clock-jitter {clock_jitter:g}: at most a twelfth of the robot period "
                          f"{robot_period:g} s ({robot_period / 12:.3g} s), so that the robot's stamps stay in "
                          f"order and inside the bag jitter tolerance (50 %); lower it")
    return float(clock_jitter)


def _typestore():
    from ..bag import typestore

    return typestore()


def write_recording_bag(rec: Recording, path: str | Path, *, axis: str, robot_period: float,
                        start_ns: int, clock_jitter: float = 0.0, clock_offset: float = 0.0,
                        rng: np.random.Generator | None = None) -> Path:
    """Write ``rec`` as the bag folder ``path`` (module docstring: topics, clocks, stamps).

    Parameters
    ----------
    rec : Recording
        One emulated run at the controller period ``rec.dt`` [s].
    axis : {"x", "y", "z"}
        The recorded axis (its component in the Twist and Wrench messages).
    robot_period : float
        The robot's command and state period [s], a multiple of ``rec.dt``.
    start_ns : int
        The controller clock at the first sample [ns since the epoch].
    clock_jitter, clock_offset : float
        The robot clock's stamp jitter (std) and offset against the controller's [s].
    rng : numpy Generator
        Source of the jitter (needed when ``clock_jitter > 0``).
    """
    from ..bag import BagStream, write_bag

    fields("macro", axis)  # validates the axis name
    ts = _typestore()
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    V3, Twist, Wrench = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Wrench"]
    TwistStamped, WrenchStamped = T["geometry_msgs/msg/TwistStamped"], T["geometry_msgs/msg/WrenchStamped"]
    JointState = T["sensor_msgs/msg/JointState"]
    n = len(rec)
    dt_ns = int(round(rec.dt * 1e9))
    r = int(round(robot_period / rec.dt))
    if r < 1 or abs(r * rec.dt - robot_period) > 1e-9 * robot_period:
        raise OptionError(f"robot period {robot_period:g} s is not a multiple of the controller period {rec.dt:g} s")
    ctrl_ns = start_ns + np.arange(n, dtype=np.int64) * dt_ns
    take = np.arange(0, n, r)
    jit = np.zeros(take.size, dtype=np.int64)
    if clock_jitter > 0:
        if rng is None:
            raise OptionError("write_recording_bag: clock_jitter > 0 needs rng")
        jit = np.round(np.clip(rng.standard_normal(take.size), -3.0, 3.0) * clock_jitter * 1e9).astype(np.int64)
    robot_ns = ctrl_ns[take] + int(round(clock_offset * 1e9)) + jit
    empty = np.zeros(0)

    def hdr(ns: int, frame: str):
        return Header(stamp=Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)), frame_id=frame)

    def vec(v: float):
        c = {"x": 0.0, "y": 0.0, "z": 0.0}
        c[axis] = float(v)
        return V3(**c)

    zero = V3(x=0.0, y=0.0, z=0.0)
    m, c = rec.measured, rec.commands
    uM, ua = np.asarray(c["u_M"], dtype=float), np.asarray(c["u_a"], dtype=float)
    xp = np.asarray(m["xp"], dtype=float)
    vp = np.concatenate([[0.0], np.diff(xp) / rec.dt])
    streams = [
        BagStream(ROBOT_CMD, "geometry_msgs/msg/TwistStamped", ctrl_ns[take],
                  [TwistStamped(header=hdr(int(ctrl_ns[k]), "base"), twist=Twist(linear=vec(uM[k]), angular=zero))
                   for k in take]),
        BagStream(ROBOT_STATE, "sensor_msgs/msg/JointState", ctrl_ns[take] + NETWORK_NS,
                  [JointState(header=hdr(int(robot_ns[i]), "base"), name=[axis],
                              position=np.array([m["xM"][k]], dtype=float),
                              velocity=np.array([m["vM"][k]], dtype=float), effort=empty)
                   for i, k in enumerate(take)]),
        BagStream(EE_CMD, "geometry_msgs/msg/TwistStamped", ctrl_ns,
                  [TwistStamped(header=hdr(int(ctrl_ns[k]), "arcc"), twist=Twist(linear=vec(ua[k]), angular=zero))
                   for k in range(n)]),
        BagStream(EE_STATE, "sensor_msgs/msg/JointState", ctrl_ns,
                  [JointState(header=hdr(int(ctrl_ns[k]), "arcc"), name=["active", "passive"],
                              position=np.array([m["xa"][k], xp[k]], dtype=float),
                              velocity=np.array([m["va"][k], vp[k]], dtype=float), effort=empty)
                   for k in range(n)]),
        BagStream(EE_WRENCH, "geometry_msgs/msg/WrenchStamped", ctrl_ns,
                  [WrenchStamped(header=hdr(int(ctrl_ns[k]), "arcc_sensor"), wrench=Wrench(force=vec(m["F"][k]),
                                                                                           torque=zero))
                   for k in range(n)]),
    ]
    return write_bag(path, streams, storage="mcap", compression="storage")
