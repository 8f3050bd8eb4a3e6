"""Real-time factor of the three-axis assembly emulator (x, y, z at 1 kHz, unified gains).

Run: ``.venv/bin/python benchmarks/assembly_speed.py [--duration 60] [--repeat 3]``

Scenario: peg-in-hole on the default plant (each axis with its robot interface, 8 ms / 1 ms),
pressing with 20 N on the top surface with Coulomb friction 0.3 while the spiral search runs
on ``xp_des``; the hole is out of reach (5 mm away), so the run lasts the whole ``--duration``
(the slowest case: the time limit of a run not inserted).  Sensor noise on.

Printed, from the same run:

- the first call (import of the compiled loop: numba compiles it, or loads it from its cache,
  ``cache=True``; both counted) and the best of ``--repeat`` steady calls, as simulated seconds
  per wall-clock second (real-time factor);
- the baselines: the single-axis emulator (``AxisEmulator.run``, one axis, with its compiled
  stepping loop and with its Python reference loop) on the z axis for the same duration with the same controller, its real-time
  factor, and the ratio of the two -- the three-axis loop does three axes, contact and friction.
"""

from __future__ import annotations

import argparse
import time

from mmtool.emulator.controllers import make_controller
from mmtool.emulator.experiments.common import DEFAULT_CONFIG, in_contact_state
from mmtool.emulator.plant import AxisEmulator
from mmtool.models import default_plant

GAINS = {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    plant = default_plant()
    plants = {a: plant.axis(a) for a in "xyz"}
    t0 = time.perf_counter()
    from mmtool.emulator.assembly.emulator3 import Spiral, ThreeAxisEmulator
    from mmtool.emulator.assembly.geometry import peg_hole_part

    part = peg_hole_part(peg_diameter=16e-3, hole_diameter=16.8e-3, chamfer=0.5e-3, depth=10e-3, centre=(5e-3, 0.0))
    emu = ThreeAxisEmulator(plants, DEFAULT_CONFIG, mu=0.3)
    g = {a: GAINS for a in "xyz"}
    sp = Spiral(0.5e-3, 5e-3)
    rec = emu.run("unified", g, part, duration=args.duration, search=sp, seed=0)
    first = time.perf_counter() - t0
    assert not rec.inserted and rec.t.size == int(round(args.duration / DEFAULT_CONFIG.dt))
    best = float("inf")
    for i in range(args.repeat):
        t0 = time.perf_counter()
        emu.run("unified", g, part, duration=args.duration, search=sp, seed=i)
        best = min(best, time.perf_counter() - t0)
    print(f"three-axis emulator: {args.duration:g} s simulated (3 axes, 1 kHz, contact + friction)")
    print(f"  first call (compile or load the numba cache, matrices, run): {first:.2f} s "
          f"-> {args.duration / first:.0f}x real time")
    print(f"  steady (best of {args.repeat}): {best * 1e3:.1f} ms -> {args.duration / best:.0f}x real time")
    # baseline: the single-axis emulator on z, same controller, same duration
    az = plants["z"]
    init, surf = in_contact_state(az, 20.0)
    em1 = AxisEmulator(az, DEFAULT_CONFIG)
    saved = AxisEmulator.compiled
    for compiled, label in ((True, "compiled loop"), (False, "Python loop")):
        AxisEmulator.compiled = compiled
        em1.run(make_controller("unified", GAINS, dt=1e-3, F_des=20.0), 1.0, surface=surf, initial=init)  # matrices
        b1 = float("inf")
        for i in range(args.repeat):
            t0 = time.perf_counter()
            em1.run(make_controller("unified", GAINS, dt=1e-3, F_des=20.0), args.duration, surface=surf,
                    initial=init, seed=i)
            b1 = min(b1, time.perf_counter() - t0)
        print(f"baseline, single-axis emulator (z only, {label}): best {b1:.2f} s -> "
              f"{args.duration / b1:.0f}x real time; three-axis / single-axis speed: {b1 / best:.2f}x "
              f"(per axis: {3 * b1 / best:.2f}x)")
    AxisEmulator.compiled = saved
    ok = args.duration / best >= 100.0
    print(f"target >= 100x real time: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
