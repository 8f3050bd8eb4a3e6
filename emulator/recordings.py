"""The identification recordings a lab makes, emulated: CSV files, ``manifest.toml``, ``truth.json``.

:func:`make_identification_recordings` runs, per axis (X, Y, Z independent):

- **macro sweeps** -- linear chirp 1-20 Hz, 0.1 m/s velocity command to the robot,
  measured robot velocity, at a grid of positions in the 200 x 600 x 300 mm
  workspace; per position the macro parameters scatter a little like in the paper
  (normal, std 0.013 Hz on ``fc_M`` and 0.005 on ``K_M``; ``zeta_M = 1``);
- **micro active sweeps** -- chirp 5-100 Hz on the micro velocity command,
  measured active velocity, at the working location.  Amplitude 0.05 m/s: the
  paper's 0.1 m/s would need +-4.1 mm of travel at 5 Hz, beyond the +-2.5 mm range
  of motion (a fade-in keeps the integrated position centred);
- **passive-side sweeps** for both flexure variants ("low", "high"), payload
  included, in contact with the surface under a preload (20 N), so that
  ``m, c, k`` are identifiable with ``k_env`` known: chirp 5-100 Hz on the micro
  velocity command, its amplitude chosen per axis and variant so that the
  steady-state force swing peaks at 60 % of the preload (contact is never lost);
  recorded input the measured active position ``xa``, output the measured
  passive position ``xp``.  The input is smooth (the integral of the active
  velocity), so these datasets say ``intersample = "foh"``; the macro and micro
  sweeps are held commands (``zoh``, the setup default);
- **stiffness probes** -- the robot pushes slowly into the surface (force from
  2 N to about 30 N), recording force and end-effector position ``x = x_M + x_p``,
  at every position (a ``k_env`` map, relative scatter 2 % around the plant's
  value, which holds exactly at the working location).

Every recording goes through the axis's robot interface (``AxisPlant.interface``: the robot
takes a new command every ``period_s`` and applies it ``delay_s`` later; ``docs/models.md``
section 9), as a real lab's would; ``truth.json`` records it per axis.

Sensor noise and quantization (see :data:`LAB_SENSORS`) give signal-to-noise
ratios of about 30-40 dB on the swept outputs; every dataset's SNR is stored in
``truth.json``.  Everything is seeded: equal seeds give byte-identical files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .. import io as mio
from ..errors import OptionError
from ..models import AXES, AxisPlant, Environment, Flexure, LowPass2, Plant, RobotInterface
from ..progress import Progress, report
from .plant import AxisEmulator, EmulatorConfig, Recording

__all__ = ["LAB_SENSORS", "WORKSPACE_CENTER", "WORKSPACE_SIZE", "MANIFEST_INTERFACE_KEYS", "RecordingPlan",
           "RecordingsResult", "workspace_positions", "lab_config", "macro_chirp", "macro_sweep",
           "make_identification_recordings"]

#: Sensor noise (std) and quantization of the emulated lab (SI units).
LAB_SENSORS = EmulatorConfig(
    dt=1e-3,
    noise_F=0.05, lsb_F=0.005,            # force-torque sensor [N]
    noise_xp=1.0e-6, noise_xa=0.5e-6,     # micro position sensors [m]
    lsb_x=0.1e-6,
    noise_xM=2.0e-6, lsb_xM=1.0e-6,       # robot position [m]
    noise_vM=5.0e-4, noise_va=5.0e-4,     # robot / drive velocity [m/s]
    lsb_v=1.0e-5,
)

#: Centre of the identification workspace [m] (the working location of the paper's
#: force-controlled experiments, X = 0.45 m, Y = 0.1 m) and its size (200 x 600 x 300 mm).
WORKSPACE_CENTER = (0.45, 0.10, 0.30)
WORKSPACE_SIZE = (0.20, 0.60, 0.30)

#: Whether the generated manifest asks identification for the robot interface: ``[setup]
#: robot_period_s`` (the axes' common command period) and ``robot_delay_s = "auto"``, ``delay =
#: "auto"`` on every macro dataset, and ``[[expect]]`` entries for the macro input delay
#: (``docs/models.md`` section 9).  ``make_identification_recordings(interface_keys=False)``
#: leaves them out.
MANIFEST_INTERFACE_KEYS = True

#: The controller clock at the first emulated bag's first sample [ns since the epoch]
#: (2026-01-01 00:00 UTC); each further recording starts 10 s after the previous one ends.
SESSION_START_NS = 1_767_225_600 * 1_000_000_000


def workspace_positions(n: int) -> list[tuple[float, float, float]]:
    """``n`` (1..27) positions of a 3 x 3 x 3 grid over the workspace, centre first, then the
    8 corners, the 6 face centres and the 12 edge centres [m]."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 27:
        raise OptionError(f"positions (--positions): must be an integer in 1..27, got {n!r}")
    pts = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)]
    pts.sort(key=lambda p: ({0: 0, 3: 1, 1: 2, 2: 3}[sum(abs(c) for c in p)], p))
    out = []
    for p in pts[:n]:
        out.append(tuple(round(c + s / 2 * d, 6) for c, s, d in zip(WORKSPACE_CENTER, WORKSPACE_SIZE, p)))
    return out


@dataclass(frozen=True)
class RecordingPlan:
    """What the emulated lab records (SI units; frequencies in Hz where named ``_hz``).

    Parameters
    ----------
    axes : sequence of str
        Axes to record (those of the plant by default).
    positions : int
        Workspace positions for the macro sweeps and stiffness probes (1..27).
    repetitions : int
        Repetitions of every sweep.
    rate_hz : float
        Sample rate of the real-time target (controller and recording) [Hz].
    macro_f_hz, macro_duration, macro_amplitude
        Macro chirp band [Hz], sweep duration [s], amplitude [m/s].
    micro_f_hz, micro_duration, micro_amplitude
        Micro active chirp.
    flexure_duration, flexure_amplitude, flexure_preload, flexure_swing
        Passive-side chirp (band ``micro_f_hz``): duration [s], amplitude [m/s] (``None``:
        per axis and variant, so that the steady-state force swing peaks at
        ``flexure_swing`` times the preload force [N]), preload.
    probe_duration, probe_force
        Stiffness probe: duration [s] and (start, end) force [N].
    rest, fade
        Rest before/after each sweep [s] and raised-cosine fade [s].
    spread_fc_hz, spread_K, spread_k_env
        Scatter over positions: std of ``fc_M`` [Hz], of ``K_M`` [-], relative std of ``k_env``.
    variants : sequence of str
        Flexure variants swept (must be in the plant's ``flexure_variants``; the nominal
        flexure is used as "nominal" when the plant has none).
    sensors : EmulatorConfig
        Sensor noise and quantization (its ``dt`` is replaced by ``1/rate_hz``).
    """

    axes: Sequence[str] | None = None
    positions: int = 9
    repetitions: int = 1
    rate_hz: float = 1000.0
    macro_f_hz: tuple[float, float] = (1.0, 20.0)
    macro_duration: float = 12.0
    macro_amplitude: float = 0.1
    micro_f_hz: tuple[float, float] = (5.0, 100.0)
    micro_duration: float = 8.0
    micro_amplitude: float = 0.05
    flexure_duration: float = 8.0
    flexure_amplitude: float | None = None
    flexure_preload: float = 20.0
    flexure_swing: float = 0.6
    probe_duration: float = 2.0
    probe_force: tuple[float, float] = (2.0, 30.0)
    rest: float = 0.5
    fade: float = 0.5
    spread_fc_hz: float = 0.013
    spread_K: float = 0.005
    spread_k_env: float = 0.02
    variants: Sequence[str] = ("low", "high")
    sensors: EmulatorConfig = LAB_SENSORS

    def __post_init__(self) -> None:
        workspace_positions(self.positions)
        if isinstance(self.repetitions, bool) or not isinstance(self.repetitions, int) or self.repetitions < 1:
            raise OptionError(f"repetitions: must be an integer >= 1, got {self.repetitions!r}")
        if self.flexure_amplitude is not None and not (
                isinstance(self.flexure_amplitude, (int, float)) and self.flexure_amplitude > 0):
            raise OptionError(f"recording plan flexure_amplitude: must be > 0 m/s or None, "
                              f"got {self.flexure_amplitude!r}")
        if not 0 < self.flexure_swing < 1:
            raise OptionError(f"recording plan flexure_swing: must be in (0, 1), got {self.flexure_swing!r}")
        for name in ("rate_hz", "macro_duration", "macro_amplitude", "micro_duration", "micro_amplitude",
                     "flexure_duration", "flexure_preload", "probe_duration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"recording plan {name}: must be a positive number, got {v!r}")
        for name in ("rest", "fade", "spread_fc_hz", "spread_K", "spread_k_env"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionError(f"recording plan {name}: must be a number >= 0, got {v!r}")
        f0, f1 = self.probe_force
        if not 0 < f0 < f1:
            raise OptionError(f"recording plan probe_force: need 0 < start < end N, got {self.probe_force!r}")

    def to_dict(self) -> dict[str, Any]:
        d = {f: getattr(self, f) for f in self.__dataclass_fields__ if f != "sensors"}
        d["axes"] = list(self.axes) if self.axes is not None else None
        d["variants"] = list(self.variants)
        d["sensors"] = self.sensors.to_dict()
        return mio.to_jsonable(d)


@dataclass(frozen=True)
class RecordingsResult:
    """What :func:`make_identification_recordings` wrote."""

    out_dir: Path
    manifest: Path
    truth: Path
    files: tuple[Path, ...]
    n_datasets: int
    n_samples: int
    bytes: int
    seed: int

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "manifest": str(self.manifest), "truth": str(self.truth),
                "files": [str(f) for f in self.files], "n_datasets": self.n_datasets,
                "n_samples": self.n_samples, "bytes": self.bytes, "seed": self.seed}


def _snr_db(measured: np.ndarray, true: np.ndarray) -> float:
    sig = true - np.mean(true)
    err = measured - true
    ps, pn = float(np.mean(sig ** 2)), float(np.mean(err ** 2))
    if pn == 0:
        return math.inf
    return 10.0 * math.log10(ps / pn) if ps > 0 else -math.inf


def _smooth_pulse(n: int) -> np.ndarray:
    """Raised-cosine bump of ``n`` samples (0 at both ends), unit mean."""
    k = np.arange(n)
    w = 0.5 * (1.0 - np.cos(2.0 * np.pi * (k + 0.5) / n))
    return w / w.mean()


def lab_config(plan: RecordingPlan, interface: RobotInterface) -> EmulatorConfig:
    """The emulator options of a recording: the plan's sensors at its sample rate, through the
    robot interface ``interface`` (period and latency [s])."""
    return replace(plan.sensors, dt=1.0 / float(plan.rate_hz), robot_period=interface.period_s,
                   robot_delay=interface.delay_s)


def macro_chirp(plan: RecordingPlan):
    """The macro sweep's velocity command of ``plan`` (a :class:`~mmtool.sysid.excitation.Chirp`, m/s)."""
    from ..sysid.excitation import chirp

    return chirp(f0_hz=plan.macro_f_hz[0], f1_hz=plan.macro_f_hz[1], duration=plan.macro_duration,
                 rate_hz=float(plan.rate_hz), amplitude=plan.macro_amplitude, method="linear",
                 fade=plan.fade, rest=plan.rest)


def macro_sweep(axis: AxisPlant, plan: RecordingPlan | None = None, *,
                seed: int | np.random.SeedSequence = 0) -> Recording:
    """One macro sweep of ``axis`` as the recordings make it: the plan's chirp on the robot's
    velocity command, through the axis's robot interface, with the plan's sensors.

    Parameters
    ----------
    axis : AxisPlant
        The axis (its ``macro`` and ``interface`` matter).
    plan : RecordingPlan, optional
        Chirp and sensors (default :class:`RecordingPlan()`).
    seed : int or SeedSequence
        Seed of the sensor noise.

    Returns
    -------
    Recording
        Commands ``u_M`` [m/s], measured robot velocity ``vM`` [m/s] among the channels.
    """
    plan = plan if plan is not None else RecordingPlan()
    em = AxisEmulator(axis, lab_config(plan, axis.interface))
    return em.run_open_loop(macro_chirp(plan).u, 0.0, seed=seed)


def make_identification_recordings(plant: Plant, out_dir: str | Path, *, seed: int = 0,
                                   plan: RecordingPlan | None = None, name: str = "emulated",
                                   description: str | None = None, csv_digits: int = 9,
                                   progress: Progress | None = None,
                                   interface_keys: bool | None = None, file_format: str = "csv",
                                   clock_jitter: float = 0.0) -> RecordingsResult:
    """Emulate the identification experiments of a lab and write them with a manifest.

    Parameters
    ----------
    plant : Plant
        The plant to emulate (e.g. :func:`mmtool.models.default_plant`).
    out_dir : path
        Output folder (created if missing); gets ``manifest.toml``, ``truth.json``
        and one ``<axis>/<dataset>.csv.gz`` per dataset.
    seed : int
        Seed of the parameter scatter and of the sensor noise (byte-identical output
        for equal seeds).
    plan : RecordingPlan, optional
        Experiment design (default :class:`RecordingPlan()`).
    name, description : str
        ``[setup]`` name and description of the manifest.
    csv_digits : int
        Significant digits in the CSV files.
    progress : callable, optional
        ``progress("emulate recordings", done, total)`` after every recording.
    interface_keys : bool, optional
        Write the robot-interface keys of the manifest (see :data:`MANIFEST_INTERFACE_KEYS`,
        the default).
    file_format : {"csv", "mcap"}
        ``"csv"``: one ``.csv.gz`` per dataset (every channel at the controller rate).  ``"mcap"``:
        one rosbag2 bag folder (MCAP) per dataset as a ROS 2 lab records it
        (:mod:`mmtool.emulator.ros_driver`: the robot's topics at its period on its own clock, the
        end-effector's at the controller rate), and a manifest that reads them: the macro
        datasets on the robot command's grid (their input delay is then the robot's latency
        alone, and ``[setup] controller_period_s`` says the period latencies are rounded to).
        The same seed gives the same samples in both formats.
    clock_jitter : float
        Std [s] of the robot clock's stamp jitter (``"mcap"`` only; at most a twelfth of the
        robot period; drawn from its own seed stream, so the samples do not change).

    Returns
    -------
    RecordingsResult
    """
    import tomli_w

    plan = plan if plan is not None else RecordingPlan()
    interface_keys = MANIFEST_INTERFACE_KEYS if interface_keys is None else bool(interface_keys)
    if file_format not in ("csv", "mcap"):
        raise OptionError(f"--format: unknown value {file_format!r}; use csv or mcap")
    if file_format == "csv" and clock_jitter != 0:
        raise OptionError(f"--clock-jitter {clock_jitter!r}: applies to --format mcap only (a CSV recording has "
                          f"one clock, the controller's); add --format mcap or drop --clock-jitter")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptionError(f"seed (--seed): must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    axes = list(plan.axes) if plan.axes is not None else list(plant.axes)
    for a in axes:
        plant.axis(a)
    if file_format == "mcap":
        from .ros_driver import check_clock_jitter, fields as bag_fields

        for a in axes:
            bag_fields("macro", a)
            check_clock_jitter(clock_jitter, plant.axis(a).interface.period(1.0 / float(plan.rate_hz)))
    robot_period = None
    if interface_keys:
        periods = sorted({plant.axis(a).interface.period(1.0 / float(plan.rate_hz)) for a in axes})
        if len(periods) != 1:
            raise OptionError(f"the recorded axes have different robot periods ({', '.join(f'{p:g}' for p in periods)} s); "
                              f"the manifest's [setup] robot_period_s takes one: record them separately (--axes)")
        robot_period = periods[0]
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OptionError(f"--out {out}: exists and is not a folder; choose a folder")
    out.mkdir(parents=True, exist_ok=True)
    from ..sysid.excitation import chirp

    fs = float(plan.rate_hz)
    positions = workspace_positions(plan.positions)
    work_loc = positions[0]
    ss = np.random.SeedSequence(seed)
    param_ss, noise_ss = ss.spawn(2)
    prng = np.random.default_rng(param_ss)
    noise_seeds = iter(noise_ss.spawn(10_000))
    # the robot clock's jitter has its own stream: the samples are the same in both formats
    jitter_rng = np.random.default_rng(ss.spawn(1)[0])
    session_ns = [SESSION_START_NS]

    def sweep(f_hz, duration, amplitude):
        return chirp(f0_hz=f_hz[0], f1_hz=f_hz[1], duration=duration, rate_hz=fs, amplitude=amplitude,
                     method="linear", fade=plan.fade, rest=plan.rest)

    macro_ch = macro_chirp(plan)
    micro_ch = sweep(plan.micro_f_hz, plan.micro_duration, plan.micro_amplitude)

    datasets: list[dict[str, Any]] = []
    expects: list[dict[str, Any]] = []
    truth_axes: dict[str, Any] = {}
    truth_datasets: dict[str, Any] = {}
    files: list[Path] = []
    n_total = 0
    n_jobs = sum(plan.positions * (plan.repetitions + 1)   # one per recording (an axis without
                 + plan.repetitions * (1 + (len(plan.variants) if plant.axis(a).flexure_variants else 1))
                 for a in axes)                              # flexure variants sweeps "nominal" only)
    done = 0

    def write(rec: Recording, rel: str, columns: Mapping[str, str], ds: dict[str, Any], kind: str,
              ax: AxisPlant) -> dict[str, Any]:
        """Write the recording; the dataset's file and signal keys (CSV columns or bag fields)."""
        nonlocal n_total
        n_total += len(rec)
        if file_format == "csv":
            path = out / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            rec.to_csv(path, columns={"t": "t", **columns}, digits=csv_digits)
            files.append(path)
            return {**ds, "file": rel}
        from .ros_driver import fields as bag_fields, write_recording_bag

        rel = rel.removesuffix(".csv.gz")
        path = out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        write_recording_bag(rec, path, axis=ds["axis"], robot_period=ax.interface.period(rec.dt),
                            start_ns=session_ns[0], clock_jitter=clock_jitter, rng=jitter_rng)
        session_ns[0] += (len(rec) + 10_000) * int(round(rec.dt * 1e9))  # the next experiment 10 s later
        files.extend(sorted(p for p in path.iterdir()))
        d = {k: v for k, v in ds.items() if k not in ("time", "input", "output", "force", "position")}
        d["file"] = rel
        d.update(bag_fields(kind, ds["axis"]))
        return d

    def tick() -> None:
        nonlocal done
        done += 1
        report(progress, "emulate recordings", done, n_jobs)

    for ax_name in axes:
        ax = plant.axis(ax_name)
        cfg = lab_config(plan, ax.interface)  # the robot takes every command through its interface
        variants = dict(ax.flexure_variants) or {"nominal": ax.flexure}
        sel = [v for v in plan.variants if v in variants] if ax.flexure_variants else ["nominal"]
        missing = [v for v in plan.variants if ax.flexure_variants and v not in variants]
        if missing:
            raise OptionError(f"axis {ax_name}: flexure variant(s) {', '.join(missing)} not in the plant "
                              f"(have: {', '.join(variants)}); add them or change the plan's variants")
        # ---- parameter scatter over positions (drawn first: independent of the noise)
        macro_vars = []
        for i, _loc in enumerate(positions):
            dK = prng.normal(0.0, plan.spread_K)
            dfc = prng.normal(0.0, plan.spread_fc_hz)
            macro_vars.append(LowPass2.from_fc_hz(ax.macro.K + dK, ax.macro.zeta, ax.macro.fc_hz + dfc))
        kenv = [ax.k_env] + [ax.k_env * (1.0 + prng.normal(0.0, plan.spread_k_env))
                             for _ in positions[1:]]
        # ---- macro sweeps
        # input delay a fit of these sweeps should find: the latency plus the robot's hold
        # beyond the controller's own zero-order hold (docs/models.md section 9)
        tau = round(ax.interface.delay_s + 0.5 * (ax.interface.period(cfg.dt) - cfg.dt), 12)
        # a bag records the command as the robot takes it, at the robot period: its hold is in
        # the data and the input delay is the latency alone
        tau_rec = tau if file_format == "csv" else round(ax.interface.delay_s, 12)
        for i, loc in enumerate(positions):
            em = AxisEmulator(replace(ax, macro=macro_vars[i]), cfg)
            for r in range(1, plan.repetitions + 1):
                did = f"{ax_name}_macro_p{i + 1:02d}_r{r}"
                rec = em.run_open_loop(macro_ch.u, 0.0, seed=next(noise_seeds))
                rel = f"{ax_name}/macro_p{i + 1:02d}_r{r}.csv.gz"
                ds = {"id": did, "model": "lowpass2", "axis": ax_name, "role": "macro",
                      "file": rel, "time": "t", "input": "u", "output": "v",
                      "zeta": float(ax.macro.zeta), "location": list(loc), "repetition": r}
                if interface_keys:
                    ds["delay"] = "auto"
                datasets.append(write(rec, rel, {"u": "u_M", "v": "vM"}, ds, "macro", ax))
                truth_datasets[did] = {"model": "lowpass2", "params": macro_vars[i].to_dict(),
                                       "robot": ax.interface.to_dict(), "input_delay_s": tau_rec,
                                       "snr_db": _snr_db(rec.measured["vM"], rec.true["vM"])}
                tick()
        # ---- micro active sweeps (working location, free air)
        em = AxisEmulator(ax, cfg)
        for r in range(1, plan.repetitions + 1):
            did = f"{ax_name}_micro_active_r{r}"
            rec = em.run_open_loop(0.0, micro_ch.u, seed=next(noise_seeds))
            if np.any(rec.true["end_stop"] != 0):
                raise OptionError(f"micro sweep of axis {ax_name} hits the range of motion "
                                  f"+-{ax.rom_m:g} m; lower micro_amplitude or raise micro_f_hz[0]")
            rel = f"{ax_name}/micro_active_r{r}.csv.gz"
            datasets.append(write(rec, rel, {"u": "u_a", "v": "va"},
                                  {"id": did, "model": "lowpass2", "axis": ax_name, "role": "micro_active",
                                   "file": rel, "time": "t", "input": "u", "output": "v",
                                   "location": list(work_loc), "repetition": r}, "micro_active", ax))
            truth_datasets[did] = {"model": "lowpass2", "params": ax.micro_active.to_dict(),
                                   "snr_db": _snr_db(rec.measured["va"], rec.true["va"])}
            tick()
        # ---- stiffness probes (k_env map)
        env_map = []
        for i, loc in enumerate(positions):
            axp = replace(ax, env=Environment(kenv[i]))
            em = AxisEmulator(axp, cfg)
            F0, F1 = plan.probe_force
            surf = em.surface_for_preload(F0)
            k, ke = axp.flexure.k, kenv[i]
            travel = (F1 - F0) * (k + ke) / (k * ke)  # flange travel for the force rise [m]
            n = int(round(plan.probe_duration * fs))
            n_rest = int(round(plan.rest * fs))
            u = np.zeros(n + 2 * n_rest)
            u[n_rest:n_rest + n] = travel / (ax.macro.K * n / fs) * _smooth_pulse(n)
            did = f"{ax_name}_env_p{i + 1:02d}"
            rec = em.run_open_loop(u, 0.0, surface=surf, seed=next(noise_seeds))
            if not np.all(rec.true["contact"]):
                raise OptionError(f"stiffness probe {did} lost contact; raise probe_force[0]")
            rec = _with_position(rec)
            rel = f"{ax_name}/env_p{i + 1:02d}.csv.gz"
            datasets.append(write(rec, rel, {"F": "F", "x": "x"},
                                  {"id": did, "model": "stiffness", "axis": ax_name, "role": "env",
                                   "file": rel, "time": "t", "force": "F", "position": "x",
                                   "location": list(loc)}, "env", ax))
            truth_datasets[did] = {"model": "stiffness", "params": {"k_env": kenv[i],
                                                                    "F0": -kenv[i] * surf},
                                   "snr_db": _snr_db(rec.measured["F"], rec.true["F"])}
            env_map.append({"location": list(loc), "k_env": kenv[i]})
            tick()
        env_work = f"{ax_name}_env_p01"
        # ---- passive-side sweeps, per flexure variant, in contact under preload
        for v in sel:
            axv = replace(ax, flexure=variants[v])
            em = AxisEmulator(axv, cfg)
            surf = em.surface_for_preload(plan.flexure_preload)
            amp = plan.flexure_amplitude or (plan.flexure_swing * plan.flexure_preload
                                             / _peak_force_per_velocity(axv, plan.micro_f_hz))
            flex_ch = sweep(plan.micro_f_hz, plan.flexure_duration, amp)
            for r in range(1, plan.repetitions + 1):
                did = f"{ax_name}_flexure_{v}_r{r}"
                rec = em.run_open_loop(0.0, flex_ch.u, surface=surf, seed=next(noise_seeds))
                if not np.all(rec.true["contact"]):
                    raise OptionError(f"passive-side sweep {did} lost contact (min force "
                                      f"{rec.true['F'].min():.3g} N); lower flexure_amplitude or "
                                      f"raise flexure_preload")
                rel = f"{ax_name}/flexure_{v}_r{r}.csv.gz"
                ds = {"id": did, "model": "flexure", "axis": ax_name, "role": "flexure", "file": rel,
                      "time": "t", "input": "xa", "output": "xp", "variant": v,
                      "intersample": "foh",
                      "k_env_from": env_work, "location": list(work_loc), "repetition": r}
                datasets.append(write(rec, rel, {"xa": "xa", "xp": "xp"}, ds, "flexure", ax))
                truth_datasets[did] = {"model": "flexure", "params": variants[v].to_dict(),
                                       "k_env": ax.k_env,
                                       "snr_db": _snr_db(rec.measured["xp"], rec.true["xp"]),
                                       "amplitude_m_per_s": amp,
                                       "force_range_N": [float(rec.true["F"].min()),
                                                         float(rec.true["F"].max())]}
                tick()
        # ---- truth of this axis (plant JSON of the parameters actually used)
        mean_macro = LowPass2.from_fc_hz(float(np.mean([m.K for m in macro_vars])), ax.macro.zeta,
                                         float(np.mean([m.fc_hz for m in macro_vars])))
        t_ax = AxisPlant(macro=mean_macro, micro_active=ax.micro_active,
                         flexure=variants[sel[0]], env=ax.env, rom_m=ax.rom_m, v_max=ax.v_max,
                         macro_variants=tuple(macro_vars),
                         flexure_variants={v: variants[v] for v in sel}, robot=ax.interface,
                         extra={"macro_locations": [list(p) for p in positions],
                                "env_map": env_map, "location": list(work_loc)}).to_dict()
        truth_axes[ax_name] = t_ax
        # ---- expectations checked by the test suite
        def expect(role, param, value, rel_tol, variant=None):
            e = {"axis": ax_name, "role": role, "param": param, "value": float(value), "rel_tol": rel_tol}
            if variant is not None:
                e["variant"] = variant
            expects.append(e)

        expect("macro", "fc_hz", mean_macro.fc_hz, 0.01)
        expect("macro", "K", mean_macro.K, 0.02)
        if interface_keys:
            # within a quarter of a controller sample: the hold is not exactly its mean delay
            # (noise-free, integer delays fit the x axis best near 4.4 ms for tau = 4.5 ms)
            expects.append({"axis": ax_name, "role": "macro", "param": "delay_s", "value": float(tau_rec),
                            "abs_tol": 0.25 * cfg.dt})
        expect("micro_active", "fc_hz", ax.micro_active.fc_hz, 0.01)
        expect("micro_active", "zeta", ax.micro_active.zeta, 0.03)
        expect("micro_active", "K", ax.micro_active.K, 0.02)
        for v in sel:
            for pn in ("m", "c", "k"):
                expect("flexure", pn, getattr(variants[v], pn), 0.05, v)
        expect("env", "k_env", float(np.mean(kenv)), 0.05)

    setup = {
        "name": name,
        "description": description or (
            f"EMULATED by mmtool (mmtool.emulator.recordings, seed {seed}): identification "
            f"recordings of axes {', '.join(axes)} -- macro sweeps at {plan.positions} workspace "
            f"positions, micro active sweeps, passive-side sweeps ({', '.join(sel)} flexure) in "
            f"contact under {plan.flexure_preload:g} N preload, stiffness probes."
            + ("" if file_format == "csv" else
               f" Written as ROS 2 bags (MCAP; robot topics at the robot period on the robot clock, "
               f"stamp jitter std {clock_jitter:g} s; end-effector topics at {fs:g} Hz).")),
        "emulated": True,
        "truth": "truth.json",
        "default_flexure": sel[0],
        "intersample": "zoh",
    }
    if interface_keys:
        setup["robot_period_s"] = robot_period
        setup["robot_delay_s"] = "auto"
        if file_format == "mcap":
            setup["controller_period_s"] = 1.0 / fs
    manifest = {"setup": setup, "dataset": datasets, "expect": expects}
    truth = {"axes": truth_axes,
             "meta": {"emulated": True, "generator": "mmtool.emulator.recordings.make_identification_recordings",
                      "seed": seed, "plan": plan.to_dict(), "sensors": replace(plan.sensors, dt=1.0 / fs).to_dict(),
                      "robot": {a: plant.axis(a).interface.to_dict() for a in axes},
                      "source_plant": plant.to_dict()},
             "datasets": truth_datasets}
    if file_format == "mcap":
        truth["meta"]["format"] = {"format": "mcap", "clock_jitter_s": float(clock_jitter),
                                   "network_latency_s": 1e-4, "session_start_ns": SESSION_START_NS}
    mpath = mio.atomic_write_text(out / "manifest.toml", tomli_w.dumps(mio.to_jsonable(manifest)))
    tpath = mio.write_json(out / "truth.json", truth)
    size = sum(p.stat().st_size for p in files if p.is_file()) + mpath.stat().st_size + tpath.stat().st_size
    return RecordingsResult(out_dir=out, manifest=mpath, truth=tpath, files=tuple(files),
                            n_datasets=len(datasets), n_samples=n_total, bytes=size, seed=seed)


def _peak_force_per_velocity(ax: AxisPlant, band_hz: tuple[float, float]) -> float:
    """Peak over the band of ``|k_env G_mup(jw) G_mua(jw) / (jw)|`` [N per m/s of micro command]."""
    w = 2 * np.pi * np.geomspace(band_hz[0], band_hz[1], 4000)
    s = 1j * w
    n1, d1 = ax.flexure.num_den(ax.k_env)
    n2, d2 = ax.micro_active.num_den()
    g = ax.k_env * np.polyval(n1, s) / np.polyval(d1, s) * np.polyval(n2, s) / np.polyval(d2, s) / s
    return float(np.max(np.abs(g)))


def _with_position(rec: Recording) -> Recording:
    """Add the end-effector position channel ``x = xM + xp`` (measured and true)."""
    measured = dict(rec.measured)
    measured["x"] = rec.measured["xM"] + rec.measured["xp"]
    true = dict(rec.true)
    true["x"] = rec.true["xM"] + rec.true["xp"]
    return replace(rec, measured=measured, true=true)
