"""Speed and quality of ``mmtool tune`` on the shipped default plant (X axis), next to a baseline revision.

Every case runs ``mmtool tune PLANT --arch A --axis x --json`` end to end in a fresh process,
once from the tree this benchmark imports and once from the baseline revision (``git archive``
into a temporary directory, :mod:`benchmarks._baseline`), alternately, in the same run; it
prints wall seconds, w_co,F, gamma, bandwidth and the number of weight-loop solves of both,
and the changes.  Cases: ``unified``, ``lf``, ``rb`` on ``data/default/source_plant.json``,
and ``robust``: unified ``--robust`` over the 18 models (9 positions x 2 flexures) of
``data/default/truth.json``.

Targets (issue "Tuning in seconds"): unified and lf <= 10 s, rb <= 2 s, robust <= 60 s, with
w_co,F and gamma no more than 0.5 % worse and the bandwidth within 1 %.

Baseline, main 522d187 (before the change), measured with this benchmark's commands (load in
brackets; the machine has 2 cores shared with other sessions):

=========  =======  ==========  ========  =========  ======
case       seconds  w_co,F Hz   gamma     bw Hz      solves
=========  =======  ==========  ========  =========  ======
unified    64       120.62      0.99738   28.679     11      (the lead, load 0.3; 73.6 s at load 1.9)
lf         59.6     56.21       0.99937   4.531      --      (load ~1.5)
rb         10.2     14.28       0.99877   1.5218     11      (load 1.7)
robust     see the docstring of the commit / docs/tuning.md
=========  =======  ==========  ========  =========  ======

The same run on an idle 2-core machine, 2026-12-24 (load ~1; docs/tuning.md, changelog
"Tuning in seconds, part 3"): unified 3.3 s (baseline 25.7 s), lf 3.4 s (22.1 s), rb 0.8 s
(3.8 s), robust 32.1 s (dabbb1c: 103.9 s); w_co,F +0.10 / -0.16 / -0.03 / 0.00 %.

    .venv/bin/python benchmarks/tune_speed.py [--cases unified lf rb robust] [--jobs 0]
        [--baseline-rev 522d187] [--robust-baseline-rev dabbb1c] [--no-baseline]
"""

from __future__ import annotations

import argparse

from _baseline import ROOT, checkout, load, run_cli

PLANT = ROOT / "data" / "default" / "source_plant.json"
TRUTH = ROOT / "data" / "default" / "truth.json"
CASES = {"unified": (PLANT, ["--arch", "unified"]), "lf": (PLANT, ["--arch", "lf"]),
         "rb": (PLANT, ["--arch", "rb"]), "robust": (TRUTH, ["--arch", "unified", "--robust"])}
TARGET_S = {"unified": 10.0, "lf": 10.0, "rb": 2.0, "robust": 60.0}


def _row(d: dict) -> dict:
    x = d["axes"]["x"] if "axes" in d else d
    return {"wco": x["wco_F_hz"], "gamma": x["gamma"], "bw": x["bandwidth_hz"], "solves": len(x["history"]),
            "stable": x["stable"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["unified", "lf", "rb", "robust"], choices=list(CASES))
    ap.add_argument("--jobs", type=int, default=0, help="--jobs of the new tree (the baseline has none)")
    ap.add_argument("--baseline-rev", default="522d187")
    ap.add_argument("--robust-baseline-rev", default="dabbb1c",
                    help="baseline of the robust case (522d187 takes over an hour there; dabbb1c is the "
                         "revision before the second speed change)")
    ap.add_argument("--no-baseline", action="store_true")
    a = ap.parse_args()
    bases = {} if a.no_baseline else {rev: checkout(rev) for rev in {a.baseline_rev, a.robust_baseline_rev}}
    print(f"mmtool tune, X axis; new: this tree (--jobs {a.jobs}); baseline: {a.baseline_rev} "
          f"(robust: {a.robust_baseline_rev})")
    hdr = (f"{'case':8} {'tree':8} {'load':>5} {'seconds':>8} {'target':>6} {'wco_F_hz':>9} {'gamma':>8} "
           f"{'bw_hz':>8} {'solves':>6} {'stable':>6}")
    print(hdr)
    print("-" * len(hdr))
    for case in a.cases:
        plant, opts = CASES[case]
        args = ["tune", str(plant), *opts, "--axis", "x", "-q"]
        rows = {}
        base = bases.get(a.robust_baseline_rev if case == "robust" else a.baseline_rev)
        runs = [("new", None, args + ["--jobs", str(a.jobs)])] + ([] if base is None else [("baseline", base, args)])
        for tree, path, argv in runs:
            ld = load()
            sec, d = run_cli(path, argv)
            r = rows[tree] = dict(_row(d), sec=sec)
            print(f"{case:8} {tree:8} {ld:>5} {sec:8.1f} {TARGET_S[case]:6.0f} {r['wco']:9.3f} {r['gamma']:8.5f} "
                  f"{r['bw']:8.4f} {r['solves']:6d} {str(r['stable']):>6}", flush=True)
        if "baseline" in rows:
            n, b = rows["new"], rows["baseline"]
            print(f"{case:8} {'change':8} {'':>5} {b['sec'] / n['sec']:7.1f}x {'':6} "
                  f"{100 * (n['wco'] / b['wco'] - 1):+8.2f}% {100 * (n['gamma'] / b['gamma'] - 1):+7.3f}% "
                  f"{100 * (n['bw'] / b['bw'] - 1):+7.2f}%", flush=True)
    print("w_co,F / gamma / bandwidth changes in %: new against baseline (w_co,F higher is better, "
          "gamma lower is better at the same w_co,F; the weight loop reports the last w_co,F with gamma < 1)")


if __name__ == "__main__":
    main()
