"""The three architectures tuned with and without the robot interface, side by side, and run at it.

For the shipped default plant (X axis, plus y and z for the assembly tasks) and each interface (the
plant's declared one, then 4 ms / 8 ms and 8 ms / 16 ms period / latency), this prints per
architecture:

- the design tuned WITHOUT the interface (the continuous model, ``model_interface=False``):
  bandwidth, and its delay margins and stability on the sampled loop AT the interface;
- the design tuned WITH it: gains, bandwidth, gamma, the margins per loop;

then runs every experiment (bandwidth, both collisions, trajectory, peg-in-hole, gear, board; the paper's
repetitions) at that interface with the designs tuned with it, and prints the comparison
table (unified / lf / rb), or the divergence that stopped it.  docs/tuning.md
section 9 quotes its table.

    .venv/bin/python benchmarks/robot_interface.py [--interfaces plant 4/8 8/16] [--no-experiments] [--quick]
"""

from __future__ import annotations

import argparse
import time

from mmtool.architectures.paper import PAPER_NAMES
from mmtool.emulator.experiments.common import DEFAULT_CONFIG
from mmtool.emulator.experiments.runner import EXPERIMENTS, run_experiments
from mmtool.errors import MMToolError
from mmtool.models import RobotInterface, default_plant
from mmtool.tuning.tune import tune


def _interface(spec: str, plant):
    if spec == "plant":
        return {a: ax.robot for a, ax in plant.axes.items()}, "declared by the plant"
    per, lat = (float(v) * 1e-3 for v in spec.split("/"))
    return {a: RobotInterface(per, lat) for a in plant.axes}, f"{per * 1e3:g} ms / {lat * 1e3:g} ms"


def _dm(r) -> str:
    return ", ".join(f"{k} {v.delay_s * 1e3:.3g} ms" for k, v in r.margins.loops.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--interfaces", nargs="+", default=["plant", "4/8", "8/16"],
                    help="'plant' or PERIOD_MS/LATENCY_MS")
    ap.add_argument("--no-experiments", action="store_true")
    ap.add_argument("--quick", action="store_true", help="one start, coarse weight loop, quick experiments")
    args = ap.parse_args()
    plant = default_plant()
    opts = dict(starts=1, warm_starts=1, rel_tol=0.25) if args.quick else {}
    for spec in args.interfaces:
        robots, label = _interface(spec, plant)
        print(f"\n=== interface {label}: {robots['x'].describe() if robots['x'] else 'none declared'}", flush=True)
        print(f"{'arch':8s} | {'without: bw Hz':>14s} {'sampled loop at the interface':38s} | "
              f"{'with: bw Hz':>11s} {'gamma':>7s} {'delay margins':28s} {'gains'}")
        tuned = {}
        for arch in PAPER_NAMES:
            method = "manual" if arch == "lf" else "hinf"
            kw = {} if method == "manual" else opts
            axes = ["x", "y", "z"] if not args.no_experiments else ["x"]
            per = {}
            for a in axes:
                t0 = time.perf_counter()
                r1 = tune(plant, arch=arch, axis=a, method=method, robot=robots[a], **kw)
                per[a] = r1
                if a != "x":
                    continue
                r0 = tune(plant, arch=arch, axis=a, method=method, robot=robots[a], model_interface=False, **kw)
                s0 = ("stable, " + _dm(r0)) if r0.margins.stable else \
                    f"UNSTABLE (pole modulus {r0.margins.spectral_radius:.4f})"
                g = ", ".join(f"{k} {v:.4g}" for k, v in r1.gains.items())
                print(f"{arch:8s} | {r0.bandwidth_hz:14.3f} {s0:38s} | {r1.bandwidth_hz:11.3f} {r1.gamma:7.4f} "
                      f"{_dm(r1):28s} {g}   ({time.perf_counter() - t0:.0f} s)", flush=True)
            tuned[arch] = per
        if args.no_experiments:
            continue
        plants = {a: plant.axis(a) if robots[a] is None else plant.axis(a).with_robot(robots[a].period_s,
                                                                                    robots[a].delay_s)
                  for a in ("x", "y", "z")}
        gains = {arch: {a: dict(r.gains) for a, r in per.items()} for arch, per in tuned.items()}
        t0 = time.perf_counter()
        try:
            out = run_experiments(plants, gains, kinds=EXPERIMENTS, axis="x", config=DEFAULT_CONFIG,
                                  quick=args.quick)
        except MMToolError as e:
            print(f"  experiments FAILED: {e}")
            continue
        print(f"  every experiment completed for {', '.join(PAPER_NAMES)} at this interface "
              f"({time.perf_counter() - t0:.0f} s; the paper's repetitions):")
        for row in out["table"].rows:
            vals = " / ".join("-" if row.values.get(a) is None else f"{row.values[a]:.4g}" for a in PAPER_NAMES)
            print(f"    {row.experiment:18s} {row.label + ' [' + row.unit + ']':30s} {vals}")

if __name__ == "__main__":
    main()
