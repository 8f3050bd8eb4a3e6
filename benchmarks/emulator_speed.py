"""Real-time factor of the emulator: a 10 s closed-loop experiment at 1 kHz (unified gains),
and (``--all``) every experiment of ``mmtool run`` plus the identification recordings.

Run: ``.venv/bin/python benchmarks/emulator_speed.py [--duration 10] [--repeat 3] [--no-baseline]``
``.venv/bin/python benchmarks/emulator_speed.py --all [--cold]``

Scenario: X axis of the default plant, in contact under a 10 N preload, force step
to 20 N at t = 0.1 s and a 15 N +- 5 N, 2 Hz sine from t = 5 s, unified controller
(``c_F_M = 3000, c_F_mu = 1000 N s/m, k_x = 10 1/s, c_x = 0.05, T_filter = 10 ms``),
force and position sensor noise on.  Printed: the emulator's real-time factor
(simulated seconds per wall-clock second; best of ``--repeat`` runs, the one-off
matrix exponentials excluded and reported separately), and the baseline from the
same run: the naive approach, ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8) over
every controller period with the piecewise contact force in the right-hand side,
same controller, same noise -- plus the largest force difference between the two.

``--all``: the experiments of ``mmtool run data/default/manifest.toml`` (bandwidth,
collision inside and outside, trajectory, peg-in-hole; the paper's repetitions; the three
architectures with the gains that run tunes, :data:`RUN_GAINS`) and the identification
recordings of ``data/default`` (``mmtool emulate identification``), first with the compiled
loop (:mod:`mmtool.emulator.kernel`; its numba import and cache load, or with ``--cold`` its
compilation into an empty cache, are inside the timed emulator calls), then with the Python
loop (``AxisEmulator.compiled = False``, the baseline, same run).  Printed per pass: the
simulated time, the wall and CPU time spent inside the emulator's ``run`` and
``run_open_loop`` and their ratio (the real-time factor), and whether both passes give
identical experiment results and recording bytes.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from mmtool.emulator.controllers import make_controller
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig, Measurement
from mmtool.models import default_axis

GAINS = {"c_F_M": 3000.0, "c_F_mu": 1000.0, "k_x": 10.0, "c_x": 0.05, "T_filter": 0.01}
DT = 1e-3


def F_des(t: float) -> float:
    if t < 0.1:
        return 10.0
    if t < 5.0:
        return 20.0
    return 15.0 + 5.0 * math.sin(2 * math.pi * 2.0 * (t - 5.0))


def baseline(em: AxisEmulator, duration: float, surface: float, noise: np.ndarray) -> tuple[float, np.ndarray]:
    """solve_ivp per controller period; returns (seconds, true force at the samples)."""
    ax = em.plant
    A_free, B = em._continuous(False, 0)
    ke, m = ax.k_env, ax.flexure.m
    vmax = ax.v_max

    def rhs(t, x, u):
        dx = A_free @ x + B @ u
        pen = x[2] + x[6] - surface
        if pen > 0:
            dx[7] -= ke / m * pen
        return dx

    ctrl = make_controller("unified", GAINS, dt=DT, F_des=F_des)
    ctrl.reset()
    x = em.rest_state(surface=surface).vector()
    n = int(round(duration / DT))
    F = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        t = k * DT
        Ft = max(ke * (x[2] + x[6] - surface), 0.0)
        F[k] = Ft
        nz = noise[k]
        meas = Measurement(t, Ft + nz[0], x[6] + nz[1], x[5] + nz[2], x[2] + nz[3], x[0] + nz[4], x[3] + nz[5])
        uM, ua = ctrl(t, meas)
        u = np.array([uM, min(max(ua, -vmax), vmax), surface])
        sol = solve_ivp(rhs, (t, t + DT), x, args=(u,), rtol=1e-8, atol=1e-12)
        x = sol.y[:, -1]
    return time.perf_counter() - t0, F


#: Gains that ``mmtool run data/default/manifest.toml`` tuned (seed 0), per architecture and axis.
# The assembly tasks (peg-in-hole, gear, board) run on the three-axis emulator
# (mmtool.emulator.assembly), not on AxisEmulator: benchmarks/assembly_speed.py measures it.
SINGLE_AXIS = ("bandwidth", "collision", "trajectory")

RUN_GAINS = {
    "unified": {"x": {"c_F_M": 1574.61, "c_F_mu": 562.567, "k_x": 1.24195, "c_x": -0.910227, "T_filter": 0.00854435},
                "z": {"c_F_M": 3631.94, "c_F_mu": 714.890, "k_x": 9.18926, "c_x": -0.712288, "T_filter": 0.0165569}},
    "lf": {"x": {"c_F": 999.910, "k_p": 33.1276, "k_d": 3.31276, "T_filter": 0.01},
           "z": {"c_F": 606.593, "k_p": 14.3532, "k_d": 1.43532, "T_filter": 0.01}},
    "rb": {"x": {"c_F": 2263.01}, "z": {"c_F": 3132.75}},
}


class _EmulatorClock:
    """Sums the simulated time and the wall / CPU time inside ``AxisEmulator.run`` and
    ``run_open_loop`` while installed."""

    def __init__(self):
        self.sim = self.wall = self.cpu = 0.0
        self.calls = 0

    def __enter__(self):
        self._saved = {name: getattr(AxisEmulator, name) for name in ("run", "run_open_loop")}
        clock = self

        def timed(fn):
            def wrapper(em, *args, **kw):
                t0, c0 = time.perf_counter(), time.process_time()
                rec = fn(em, *args, **kw)
                clock.wall += time.perf_counter() - t0
                clock.cpu += time.process_time() - c0
                clock.sim += len(rec) * rec.dt
                clock.calls += 1
                return rec
            return wrapper

        for name, fn in self._saved.items():
            setattr(AxisEmulator, name, timed(fn))
        return self

    def __exit__(self, *exc):
        for name, fn in self._saved.items():
            setattr(AxisEmulator, name, fn)


def _all_experiments(compiled: bool, out_dir: str) -> tuple[_EmulatorClock, _EmulatorClock, str, float]:
    import json

    from mmtool.emulator.experiments.common import DEFAULT_CONFIG
    from mmtool.emulator.experiments.runner import run_experiments
    from mmtool.emulator.recordings import make_identification_recordings
    from mmtool.models import default_plant

    AxisEmulator.compiled = compiled
    plant = default_plant()
    plants = {a: plant.axis(a) for a in plant.axes}
    t0 = time.perf_counter()
    with _EmulatorClock() as exp_clock:
        res = run_experiments(plants, RUN_GAINS, kinds=SINGLE_AXIS, config=DEFAULT_CONFIG)
    total = time.perf_counter() - t0
    with _EmulatorClock() as rec_clock:
        make_identification_recordings(plant, out_dir, seed=0)
    results = json.dumps({k: {a: r.to_dict() for a, r in v.items()} for k, v in res["results"].items()},
                         sort_keys=True, default=str)
    return exp_clock, rec_clock, results, total


def main_all(cold: bool) -> None:
    import filecmp
    import os
    import tempfile

    tmp = tempfile.mkdtemp(prefix="mmtool-emu-")
    if cold:  # compile into an empty cache (numba is imported lazily, at the first compiled run)
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(tmp, "numba-cache")
    passes = {}
    for name, compiled in (("compiled", True), ("python loop (baseline)", False)):
        out = os.path.join(tmp, "compiled" if compiled else "python", "default")
        passes[name] = _all_experiments(compiled, out)
    print("emulator over every single-axis experiment of mmtool run (" + ", ".join(SINGLE_AXIS)
          + "; paper repetitions, 3 architectures) and the identification recordings of data/default; "
          "the assembly tasks run on the three-axis emulator: benchmarks/assembly_speed.py")
    for name, (e, r, _, total) in passes.items():
        for what, c in (("experiments", e), ("recordings", r), ("all", None)):
            if c is None:
                sim, wall, cpu = e.sim + r.sim, e.wall + r.wall, e.cpu + r.cpu
                calls = e.calls + r.calls
            else:
                sim, wall, cpu, calls = c.sim, c.wall, c.cpu, c.calls
            print(f"  {name:23s} {what:11s}: {sim:7.0f} s simulated in {calls:4d} runs, emulator "
                  f"{wall:6.2f} s wall / {cpu:6.2f} s CPU -> {sim / wall:6.0f}x real time "
                  f"({sim / cpu:6.0f}x per CPU second)")
        print(f"  {name:23s} experiments incl. fits and metrics: {total:.1f} s wall")
    (_, _, res_c, _), (_, _, res_p, _) = passes.values()
    cmp = filecmp.dircmp(os.path.join(tmp, "compiled", "default"), os.path.join(tmp, "python", "default"))
    same_files = not (cmp.diff_files or cmp.left_only or cmp.right_only) and all(
        not sub.diff_files for sub in cmp.subdirs.values())
    print(f"  identical experiment results: {res_c == res_p}; identical recording bytes: {same_files}"
          + (" (cold numba cache: compile time included)" if cold else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--all", action="store_true", help="every experiment of mmtool run and the recordings")
    ap.add_argument("--cold", action="store_true", help="with --all: compile the kernel into an empty cache")
    a = ap.parse_args()
    if a.all:
        main_all(a.cold)
        return

    ax = default_axis("x")
    cfg = EmulatorConfig(dt=DT, noise_F=0.05, lsb_F=0.005, noise_xp=1e-6, noise_xa=0.5e-6, lsb_x=1e-7)
    t0 = time.perf_counter()
    em = AxisEmulator(ax, cfg)
    surface = em.surface_for_preload(10.0)
    for contact in (False, True):  # the one-off matrix exponentials (all event levels)
        mode = em._mode(contact, 0)
        for j in range(cfg.event_bits + 1):
            mode.level(j)
    setup = time.perf_counter() - t0
    ctrl = make_controller("unified", GAINS, dt=DT, F_des=F_des)
    times, cpu = [], []
    for _ in range(max(1, a.repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        rec = em.run(ctrl, a.duration, surface=surface, seed=0)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    best = min(times)
    n = len(rec)
    print(f"emulator: {a.duration:g} s closed loop (unified) at {1 / DT:g} Hz, {n} samples")
    print(f"  run {best * 1e3:.1f} ms wall (best of {len(times)}; all: "
          f"{', '.join(f'{x * 1e3:.0f}' for x in times)} ms) -> real-time factor {a.duration / best:.0f}x, "
          f"{best / n * 1e6:.1f} us per controller sample")
    print(f"  CPU time {min(cpu) * 1e3:.1f} ms (best) -> real-time factor {a.duration / min(cpu):.0f}x "
          f"per CPU second (less sensitive to a loaded machine)")
    print(f"  one-off setup (matrix exponentials of the contact modes, 2 x {cfg.event_bits + 1} levels): "
          f"{setup * 1e3:.1f} ms")
    err = rec.true["F"][int(1.0 / DT):] - 20.0
    print(f"  force at 1-5 s: mean error {np.mean(err[:int(4 / DT)]):.3g} N, contact kept: "
          f"{bool(rec.true['contact'].all())}, end stop hit: {bool(np.any(rec.true['end_stop']))}")
    if a.no_baseline:
        return
    noise = em._noise(n, 0)
    c0 = time.process_time()
    tb, Fb = baseline(em, a.duration, surface, noise)
    cb = time.process_time() - c0
    print(f"baseline: scipy.integrate.solve_ivp (RK45, rtol 1e-8) per controller period, same run")
    print(f"  run {tb:.2f} s wall, {cb:.2f} s CPU -> real-time factor {a.duration / tb:.2f}x; "
          f"emulator is {tb / best:.0f}x faster (wall), {cb / min(cpu):.0f}x (CPU)")
    print(f"  max |F_emulator - F_solve_ivp| = {np.max(np.abs(Fb - rec.true['F'])):.2e} N "
          f"(peak force {rec.true['F'].max():.1f} N)")


if __name__ == "__main__":
    main()
