"""Wall seconds of the identify, experiments and report phases of ``mmtool run`` on the shipped
manifest, this tree next to a baseline revision in the same run, with their outputs compared.

Each phase runs as its own command in a fresh process, alternately from this tree and from the
baseline (``git archive`` into a temporary directory, :mod:`benchmarks._baseline`):

``identify``     ``mmtool identify data/default/manifest.toml --jobs J --json --report-json``
``bandwidth``    ``mmtool experiment bandwidth PLANT tune_unified tune_lf tune_rb --json`` (one
                 process: the SRIVC fits that are ~95 % of the experiments phase)
``report``       ``mmtool report`` of the 40-page main job (this tree with ``--jobs R``,
                 ``--report-jobs``, default 1 as in ``mmtool run``)

The tune files come from ``--inputs DIR`` (the folder of an earlier ``mmtool run``), or from one
``mmtool run data/default/manifest.toml --jobs J`` of this tree first (about 2 minutes), whose
phase seconds are printed too; ``--run`` also times the whole ``mmtool run`` of both trees.
Every output of the two trees must be identical (identify results and plant, the experiment
results, the PDF's bytes); a difference is printed as ``DIFFERENT``.

Targets (issue "Tuning in seconds, and the whole run in under a minute", idle 2-core machine):
identify <= 5 s, experiments <= 5 s, report <= 8 s of a run of 45 s or less.

    .venv/bin/python benchmarks/run_phases.py [--inputs DIR] [--jobs 2] [--baseline-rev main]
        [--report-jobs 1] [--phases identify bandwidth report] [--run] [--repeat 1]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _baseline import ROOT, checkout, load

MANIFEST = ROOT / "data" / "default" / "manifest.toml"
ARCHS = ("unified", "lf", "rb")
_CLI = "from mmtool.cli import main; main()"


def _mmtool(pythonpath: Path | None, args: list[str]) -> tuple[float, str]:
    """Run ``mmtool ARGS`` in a fresh process (``pythonpath`` None: the mmtool this benchmark
    imports); (wall seconds, stdout)."""
    env = dict(os.environ) if pythonpath is None else dict(os.environ, PYTHONPATH=str(pythonpath))
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CLI, *args], env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t, p.stdout


def _without(d, keys=("seconds", "plant", "gains_files", "path", "source", "sources")):
    if isinstance(d, dict):
        return {k: _without(v, keys) for k, v in d.items() if k not in keys}
    if isinstance(d, list):
        return [_without(v, keys) for v in d]
    return d


def _phase(name: str, tree: str, path: Path | None, inputs: Path, out: Path, jobs: int,
           report_jobs: int = 1) -> tuple[float, object]:
    """Run phase ``name`` with ``tree``'s mmtool; (seconds, what must be equal between trees)."""
    out.mkdir(parents=True, exist_ok=True)
    if name == "identify":
        sec, _ = _mmtool(path, ["identify", str(MANIFEST), "--jobs", str(jobs), "--json", str(out / "plant.json"),
                                "--report-json", str(out / "identify.json"), "-q"])
        return sec, ((out / "plant.json").read_bytes(), (out / "identify.json").read_bytes())
    if name == "bandwidth":
        sec, _ = _mmtool(path, ["experiment", "bandwidth", str(inputs / "plant.json"),
                                *[str(inputs / f"tune_{a}.json") for a in ARCHS], "--json", str(out / "bw.json"), "-q"])
        return sec, _without(json.loads((out / "bw.json").read_text()))
    if name == "report":
        args = ["report", "-o", str(out / "report.pdf"), "--plant", str(inputs / "plant.json"),
                "--identify", str(inputs / "identify.json"), *sum((["--tune", str(inputs / f"tune_{a}.json")]
                                                                  for a in ARCHS), []),
                "--experiments", str(inputs / "experiments.json"), "--title", "mmtool report: default", "-q"]
        sec, _ = _mmtool(path, args + (["--jobs", str(report_jobs)] if tree == "new" else []))
        return sec, (out / "report.pdf").read_bytes()
    raise SystemExit(f"unknown phase {name}")


def _run_seconds(path: Path | None, out: Path, jobs: int) -> tuple[float, dict[str, float]]:
    sec, stdout = _mmtool(path, ["run", str(MANIFEST), "--out", str(out), "--jobs", str(jobs), "-q"])
    m = re.search(r"identify ([\d.]+) s, tune ([\d.]+) s, experiments ([\d.]+) s, report ([\d.]+) s", stdout)
    phases = dict(zip(("identify", "tune", "experiments", "report"), map(float, m.groups()))) if m else {}
    return sec, phases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=Path, help="folder of an earlier mmtool run (plant, identify, tune_*, "
                                                 "experiments JSON); default: one mmtool run of this tree first")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--report-jobs", type=int, default=1, help="mmtool report --jobs of this tree")
    ap.add_argument("--baseline-rev", default="main")
    ap.add_argument("--phases", nargs="*", default=["identify", "bandwidth", "report"],
                    choices=["identify", "bandwidth", "report"])
    ap.add_argument("--run", action="store_true", help="also time the whole mmtool run of both trees")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    base = checkout(a.baseline_rev)
    tmp = Path(tempfile.mkdtemp(prefix="mmtool-run-phases-"))
    inputs = a.inputs
    if inputs is None:
        inputs = tmp / "run-new"
        ld = load()
        sec, ph = _run_seconds(None, inputs, a.jobs)
        print(f"mmtool run (new, --jobs {a.jobs}, load {ld}): {sec:.1f} s wall; phases {ph}", flush=True)
    print(f"phases of mmtool run; new: this tree; baseline: {a.baseline_rev}; inputs {inputs}; --jobs {a.jobs}")
    print(f"{'phase':10} {'tree':8} {'load':>5} {'seconds':>8}")
    for name in a.phases:
        for rep in range(a.repeat):
            got = {}
            for tree, path in (("new", None), ("baseline", base)):
                ld = load()
                sec, val = _phase(name, tree, path, inputs, tmp / f"{name}-{tree}-{rep}", a.jobs, a.report_jobs)
                got[tree] = (sec, val)
                print(f"{name:10} {tree:8} {ld:>5} {sec:8.1f}", flush=True)
            n, b = got["new"], got["baseline"]
            print(f"{name:10} {'change':8} {'':>5} {b[0] / n[0]:7.1f}x  outputs "
                  f"{'identical' if n[1] == b[1] else 'DIFFERENT'}", flush=True)
    if a.run:  # --repeat pairs, alternating: the first run of a fresh checkout compiles its numba caches
        for rep in range(a.repeat):
            for tree, path in (("new", None), ("baseline", base)):
                ld = load()
                sec, ph = _run_seconds(path, tmp / f"run-{tree}-{rep}", a.jobs)
                print(f"mmtool run ({tree}, --jobs {a.jobs}, load {ld}, run {rep + 1}): {sec:.1f} s wall; "
                      f"phases {ph}", flush=True)


if __name__ == "__main__":
    main()
