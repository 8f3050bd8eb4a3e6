"""Tasks per second per worker of ``mmtool study`` on dask.distributed, against a plain loop.

Run: ``.venv/bin/python benchmarks/study_speed.py [--runs 1000] [--batch N]``

Scenario: ``--runs`` peg-in-hole runs on the shipped plant (``data/default/source_plant.json``)
with the gains of ``mmtool tune --axis all`` (tuned here first: unified by H-infinity, rb by
H-infinity; half the runs each), the study's default friction 0.3 and 5 mm/s spiral: one point,
``runs / 2`` repetitions, seeds by SeedSequence as in every study.  Printed, from the same run:

- the baseline: the same tasks in a plain loop in this process (``run_tasks_locally``);
- ``run_study`` on a LocalCluster of 1 and of 2 workers (one thread each), the task phase only
  (from submitting the batches to the last result; the cluster's start and the calibration
  runs are printed apart): tasks per second, and per worker;
- the plain loop again (the machine's load drifts: the two loop figures bracket it), the load
  average (``os.getloadavg``), and whether the three tables are identical (they must be).

Figures of 2026-12-24 (shared 2-core machine, load average 13.6 -> 18.5, no core free): loop
35.05 s (28.5 tasks/s), 1 worker 49.03 s (20.4 tasks/s per worker), 2 workers 54.57 s (9.1 per
worker), loop again 40.38 s; tables identical.  On the idle machine (load 0.82 -> 1.05, same
day): loop 11.51 s (86.9 tasks/s), 1 worker 14.25 s (70.0), 2 workers 7.69 s (129.8 tasks/s, 64.9
per worker), loop again 11.87 s; tables identical (docs/experiments.md, "Studies").
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=None, help="tasks per dask task (default: the study's choice)")
    args = ap.parse_args()

    import pandas as pd

    from mmtool.study.execute import _frame, prepare_context, read_table, run_study, run_tasks_locally
    from mmtool.study.spec import read_study
    from mmtool.study.task import tune_gains
    from mmtool.contract import load_plant

    d = Path(tempfile.mkdtemp(prefix="study_speed_"))
    plant = load_plant(ROOT / "data" / "default" / "source_plant.json")
    t0 = time.perf_counter()
    for arch in ("unified", "rb"):
        g = tune_gains(plant, arch, ("x", "y", "z"))
        (d / f"{arch}.json").write_text(json.dumps({"arch": arch, "axes": {a: {"gains": v} for a, v in g.items()}}))
    print(f"tuned unified and rb on x, y, z in {time.perf_counter() - t0:.1f} s")
    (d / "bench.toml").write_text(f"""
plant = "{ROOT / 'data' / 'default' / 'source_plant.json'}"
architectures = ["unified", "rb"]
experiments = ["peg-in-hole"]
repetitions = {args.runs // 2}
[gains]
unified = "unified.json"
rb = "rb.json"
""")
    study = read_study(d / "bench.toml")
    ctx, _ = prepare_context(study)
    tasks = study.tasks()
    run_tasks_locally(ctx, tasks[:2])  # load the compiled kernels before timing

    def loop():
        t = time.perf_counter()
        res = run_tasks_locally(ctx, tasks)
        return time.perf_counter() - t, _frame(res["rows"])

    print(f"{len(tasks)} peg-in-hole runs; load average {os.getloadavg()[0]:.2f} at start")
    s_loop1, ref = loop()
    print(f"plain loop (baseline):   {s_loop1:7.2f} s  {len(tasks) / s_loop1:7.1f} tasks/s")
    tables = {}
    for w in (1, 2):
        t = time.perf_counter()
        res = run_study(study, d / f"w{w}", jobs=w, batch_size=args.batch)
        total = time.perf_counter() - t
        n = len(tasks) - 2 * 1  # the calibration ran one task per architecture in this process
        rate = n / res.task_seconds
        print(f"LocalCluster {w} worker{'s' if w > 1 else ' '}: {res.task_seconds:7.2f} s  {rate:7.1f} tasks/s  "
              f"{rate / w:7.1f} tasks/s per worker  (whole call {total:.1f} s with the cluster's start)")
        tables[w] = read_table(d / f"w{w}" / "results.parquet")
    s_loop2, _ = loop()
    print(f"plain loop again:        {s_loop2:7.2f} s  {len(tasks) / s_loop2:7.1f} tasks/s")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    same = all(tables[w].equals(ref) for w in tables)
    print(f"tables identical (loop, 1 worker, 2 workers): {same}")
    pd.testing.assert_frame_equal(tables[1], ref)
    pd.testing.assert_frame_equal(tables[2], ref)


if __name__ == "__main__":
    main()
