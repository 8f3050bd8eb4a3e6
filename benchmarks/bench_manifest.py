"""Time of ``identify_manifest`` on emulated recordings, jobs = 1 (baseline) vs jobs = 2.

Makes the identification recordings of the default plant (axis x: 9 positions, 21 datasets)
with :func:`mmtool.emulator.recordings.make_identification_recordings` in a temporary folder,
then identifies them.  Also checks that both runs give the same plant.
Run: ``.venv/bin/python benchmarks/bench_manifest.py [AXES]`` (e.g. ``x,y,z``).

``.venv/bin/python benchmarks/bench_manifest.py --run [MANIFEST]``: ``mmtool run`` on the
shipped manifest (default ``data/default/manifest.toml``), each its own process: ``--jobs 1``
(everything one after the other: the baseline, same run) and the default ``--jobs 0`` (one
process per CPU); prints each phase's time (``identify``, ``tune``, ``experiments``,
``report``; with jobs > 1 the experiments overlap the tuning and ``experiments`` is the time
after the last tune), the total wall time of the process (imports and the emulator's JIT
load or compile included) and whether both give the same tune and experiment results.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from mmtool.emulator.recordings import make_identification_recordings
from mmtool.models import default_plant
from mmtool.sysid.manifest import identify_manifest


def main(axes: str = "x") -> None:
    plant = default_plant()
    keep = axes.split(",")
    plant = type(plant)(axes={a: plant.axes[a] for a in keep}, meta=plant.meta)
    with tempfile.TemporaryDirectory() as d:
        rec = make_identification_recordings(plant, Path(d), seed=0)
        identify_manifest(rec.manifest, jobs=1)  # warm-up: imports, caches
        times, dicts = {}, {}
        for jobs in (1, 2):
            t0 = time.perf_counter()
            res = identify_manifest(rec.manifest, jobs=jobs)
            times[jobs] = time.perf_counter() - t0
            dicts[jobs] = res.to_dict()
        n = len(res.results)
        samples = sum(r.n_samples for r in res.results.values())
        print(f"{n} datasets, {samples} samples, axes {axes}")
        print(f"identify_manifest jobs=1 (baseline) {times[1]:6.2f} s")
        print(f"identify_manifest jobs=2            {times[2]:6.2f} s  (speed-up {times[1] / times[2]:.2f}x)")
        print(f"identical results: {dicts[1] == dicts[2]}; checks passed "
              f"{sum(c.passed for c in res.checks)} of {len(res.checks)}")


def main_run(manifest: str) -> None:
    import json
    import os
    import re
    import subprocess

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in ("seconds", "plant", "gains_files")}
        if isinstance(d, list):
            return [strip(v) for v in d]
        return d

    with tempfile.TemporaryDirectory() as d:
        docs = {}
        print(f"mmtool run {manifest}; load average {os.getloadavg()[0]:.2f} at the start")
        for jobs in ("1", "0"):
            out = Path(d) / f"jobs{jobs}"
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-c", "from mmtool.cli import main; main()", "run", manifest,
                                "--out", str(out), "--jobs", jobs, "--quiet"], capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if p.returncode:
                raise SystemExit(f"mmtool run --jobs {jobs} failed ({p.returncode}): {p.stderr[-2000:]}")
            m = re.search(r"identify ([\d.]+) s, tune ([\d.]+) s, experiments ([\d.]+) s, report ([\d.]+) s",
                          p.stdout)
            phases = ", ".join(f"{k} {v} s" for k, v in zip(("identify", "tune", "experiments", "report"),
                                                         m.groups())) if m else "(no phase times)"
            label = "--jobs 1 (baseline)" if jobs == "1" else "--jobs 0 (default)"
            print(f"  {label:20s}: total {wall:6.1f} s wall; {phases}")
            docs[jobs] = {n: strip(json.loads((out / n).read_text())) for n in
                          ("tune_unified.json", "tune_lf.json", "tune_rb.json", "experiments.json")}
        print(f"  same tune and experiment results: {docs['1'] == docs['0']}; load average "
              f"{os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--run":
        main_run(sys.argv[2] if len(sys.argv) > 2 else
                 str(Path(__file__).resolve().parents[1] / "data" / "default" / "manifest.toml"))
    else:
        main(sys.argv[1] if len(sys.argv) > 1 else "x")
