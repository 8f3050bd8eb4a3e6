"""Speed of the full weight loop per architecture on the shipped default plant (X axis).

Prints, per architecture: wall seconds, achieved w_co,F, gamma, bandwidth and the number of
hinfstruct solves; the baseline from the same run is one hinfstruct solve (8 starts) of the
unified problem at the final w_co,F, so the loop's cost can be read as "solves per loop".
Target: < 60 s per architecture.

    .venv/bin/python benchmarks/tune_speed.py [--arch unified lf rb] [--manual]
"""

from __future__ import annotations

import argparse
import math
import time

from mmtool.models import default_plant
from mmtool.tuning.synthesis import controller_structure, generalized_plant
from mmtool.tuning.hinfstruct import hinfstruct
from mmtool.tuning.tune import tune


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", nargs="+", default=["unified", "lf", "rb"])
    ap.add_argument("--manual", action="store_true", help="also time the manual lf recipe")
    args = ap.parse_args()
    plant = default_plant()
    print(f"{'arch':8s} {'method':6s} {'seconds':>8s} {'wco_F_hz':>9s} {'gamma':>7s} {'bw_hz':>7s} {'solves':>6s}")
    rows = {}
    for arch in args.arch:
        t = time.perf_counter()
        r = tune(plant, arch=arch)
        sec = time.perf_counter() - t
        rows[arch] = r
        print(f"{arch:8s} {'hinf':6s} {sec:8.1f} {r.wco_F_hz:9.3f} {r.gamma:7.4f} {r.bandwidth_hz:7.3f} "
              f"{len(r.history):6d}", flush=True)
    if args.manual:
        t = time.perf_counter()
        r = tune(plant, arch="lf", method="manual")
        print(f"{'lf':8s} {'manual':6s} {time.perf_counter() - t:8.1f} {'-':>9s} {'-':>7s} "
              f"{r.bandwidth_hz:7.3f} {'-':>6s}")
    # baseline: one 8-start solve of the unified problem at its final crossover
    ax = plant.axis("x")
    w = 2 * math.pi * (rows["unified"].wco_F_hz if "unified" in rows else 120.0)
    from mmtool.tuning.weights import paper_weights

    gp = generalized_plant(ax, "unified", paper_weights(wco_F=w))
    t = time.perf_counter()
    b = hinfstruct(gp, controller_structure("unified"), starts=8, seed=0)
    print(f"baseline: one hinfstruct solve (unified, 8 cold starts, w_co,F = {w / 2 / math.pi:.2f} Hz): "
          f"{time.perf_counter() - t:.1f} s, gamma {b.gamma:.4f}")


if __name__ == "__main__":
    main()
