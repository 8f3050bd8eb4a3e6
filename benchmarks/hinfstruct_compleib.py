"""hinfstruct on the COMPleib static-output-feedback problems, and warm-start speed.

Part 1: every problem of ``../shared/benchmarks/sof_compleib.json``: gamma of mmtool's
optimizer (exact norm of the returned K, stability), time, next to the published
values (MATLAB hinfstruct, HIFOO) and, as the baseline of the same run, the result of
the first start alone (from K = 0) and scipy's Nelder-Mead on the exact norm from the
same K = 0 start (same objective, derivative-free, same stability margin).

Part 2: the case of the tuning weight loop: a ~10-state plant, 5 parameters
(two gains + PDT1), one cold multistart solve and warm-started re-solves after a
small change of the plant, next to Nelder-Mead warm-started from the same point.

Part 0 (``--cli``): ``mmtool hinfstruct FILE --problem P`` end to end in a fresh process, from
this tree (``--jobs``) and from a baseline revision (``git archive``, :mod:`benchmarks._baseline`)
in the same run: wall seconds and gamma of both.  Target (issue "Tuning in seconds"): HE4 in
10 s or less with gamma 22.84 or better, and no problem's gamma worse than the baseline's.
Baseline, main 522d187, 8 starts, seed 0 (CLI wall seconds at load ~3-5, gamma):
AC2 4.8 s 0.111489, HE1 4.9 s 0.153821, AC15 9.0 s 15.1687, REA1 4.5 s 0.897242,
HE4 88.2 s 22.8382 (28.6 s on an idle machine, the issue), HF2D11 42.9 s 76961.2.
On an idle 2-core machine, 2026-12-24, new / baseline in the same run: AC2 0.71 / 1.59 s,
HE1 0.55 / 1.62 s, AC15 1.06 / 3.46 s, REA1 0.57 / 1.78 s, HE4 4.95 / 17.08 s (gamma
22.83817 both), HF2D11 1.78 / 4.42 s (76943.07 vs 76961.6); gamma ratios new / baseline
1.0000000 (AC2, AC15), 1.0000001 (HE1, REA1: the baseline went 4-6x further out in gain
along the ray where their gamma keeps falling, docs/tuning.md), 0.9999997 (HE4),
0.99976 (HF2D11).

Run: ``.venv/bin/python benchmarks/hinfstruct_compleib.py [--starts 8] [--problems AC2,HE4]
[--cli [--jobs 0] [--baseline-rev 522d187]]``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import control
import numpy as np
import scipy.optimize

from mmtool.io import read_json
from mmtool.tuning.hinfnorm import hinf_norm, hinf_norm_bisection
from mmtool.architectures.blocks import PDT1, Gain
from mmtool.architectures.controller import Controller
from mmtool.architectures.params import TunableParam
from mmtool.tuning.compleib import load_sof_problems
from mmtool.tuning.generalized import GeneralizedPlant, closed_loop, closed_loop_norm
from mmtool.tuning.hinfstruct import hinfstruct

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT.parent / "shared" / "benchmarks" / "sof_compleib.json"
AMAX = -1e-3


def nelder_mead(gp, ctrl, x0, amax, maxfev=4000):
    names = [p.name for p in ctrl.free]

    def f(x):
        r = closed_loop_norm(gp, ctrl, dict(zip(names, x)))
        return r.gamma if r.abscissa <= amax else 1e30

    t0 = time.perf_counter()
    res = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                                  options={"maxfev": maxfev, "xatol": 1e-10, "fatol": 1e-12})
    return res.fun, time.perf_counter() - t0


def part1(starts: int, only: list[str] | None) -> None:
    probs = load_sof_problems(read_json(FILE), source=str(FILE))
    print(f"COMPleib SOF, {starts} starts, seed 0, abscissa <= {AMAX}")
    hdr = (f"{'problem':8} {'n':>2} {'nu':>2} {'ny':>2} {'gamma':>12} {'published':>12} {'ratio':>7} "
           f"{'stable':>6} {'t [s]':>7} | {'1st start':>12} {'NM(K=0)':>12} {'t_NM':>6}")
    print(hdr)
    print("-" * len(hdr))
    for name, pr in probs.items():
        if only and name not in only:
            continue
        gp, ctrl = pr.plant(), pr.controller()
        r = hinfstruct(gp, ctrl, starts=starts, seed=0, abscissa_max=AMAX, max_iter=1000)
        K = ctrl.placements[0][0].matrix(r.values)
        M = pr.matrices
        cl = (M["A"] + M["B"] @ K @ M["C"], M["B1"] + M["B"] @ K @ M["D21"],
              M["C1"] + M["D12"] @ K @ M["C"], M["D11"] + M["D12"] @ K @ M["D21"])
        g_check = hinf_norm_bisection(cl).gamma
        assert abs(g_check - r.gamma) <= 1e-4 * r.gamma, (name, g_check, r.gamma)
        pub = [v for v in pr.published.values() if isinstance(v, (int, float))]
        ref = min(pub) if pub else math.nan
        ratio = r.gamma / ref if pub else math.nan
        nm, t_nm = nelder_mead(gp, ctrl, np.zeros(len(ctrl.free)), AMAX)
        print(f"{name:8} {pr.n:>2} {pr.nu:>2} {pr.ny:>2} {r.gamma:12.6g} {ref:12.6g} {ratio:7.4f} "
              f"{str(r.stable):>6} {r.seconds:7.2f} | {r.starts[0]:12.6g} {nm:12.6g} {t_nm:6.1f}")
    print("published: the best of MATLAB hinfstruct and HIFOO in the file (AC2, HE1: the commonly cited "
          "optimum); REA1 has none there. 1st start: the K = 0 start alone; NM: Nelder-Mead on the exact "
          "norm from K = 0 (inf = did not stabilize).")


def weightloop_plant(k_env: float, wco: float) -> GeneralizedPlant:
    """A 9-state two-input force loop in the style of the unified architecture."""
    s = control.tf("s")
    wa = 2 * np.pi * 27.0
    G1 = 1.3 * wa ** 2 / (s ** 2 + 2 * 0.45 * wa * s + wa ** 2)
    Gf = (30 * s + 15000) / (1.8 * s ** 2 + 30 * s + 15000 + k_env)
    wm = 2 * np.pi * 3.2
    Pm = control.append(control.ss(1.25 * wm ** 2 / (s + wm) ** 2 / s), control.ss(G1 * Gf / s))
    A, B, C = (np.asarray(M) for M in (Pm.A, Pm.B, Pm.C))
    n = A.shape[0]
    Fc = k_env * (C[0] + C[1])
    P = control.ss(A, np.hstack([np.zeros((n, 1)), B]), np.vstack([-Fc / 20, np.zeros((1, n)), -Fc, C[1]]),
                   np.array([[1, 0, 0], [0, 0, 0.1], [20, 0, 0], [0, 0, 0]]))
    Wf = control.ss((10 * s + wco) / (s + wco / 100))
    one = control.ss([], [], [], [[1.0]])
    return GeneralizedPlant(control.append(Wf, one, one, one) * P, nw=1, nu=2, ny=2)


def part2() -> None:
    ctrl = Controller([(Gain("g_F_M", 1e-4), 0, 0), (Gain("g_F_mu", 1e-4), 0, 1),
                       (PDT1("G_x", k=1.0, c=0.0, T=0.01, T_lower=1e-4, T_upper=1.0,
                             k_name="k_x", c_name="c_x", T_name="T_filter"), 1, 1)], ny=2, nu=2)
    gp = weightloop_plant(40000.0, 2 * np.pi * 2.0)
    print(f"\nweight-loop case: {gp.P.nstates} states, {len(ctrl.free)} parameters, abscissa <= -0.05")
    r = hinfstruct(gp, ctrl, starts=8, seed=0, abscissa_max=-0.05)
    print(f"cold, 8 starts: gamma {r.gamma:.6g}, {r.seconds:.2f} s")
    init = r.values
    tot, tot_nm = 0.0, 0.0
    for k, f_hz in enumerate(np.linspace(2.2, 5.0, 15)):
        gp = weightloop_plant(40000.0, 2 * np.pi * f_hz)
        w = hinfstruct(gp, ctrl, starts=1, init=init, abscissa_max=-0.05)
        names = [p.name for p in ctrl.free]
        nm, t_nm = nelder_mead(gp, ctrl, np.array([init[n] for n in names]), -0.05, maxfev=2000)
        tot += w.seconds
        tot_nm += t_nm
        print(f"  wco_F {f_hz:4.2f} Hz: warm gamma {w.gamma:9.6g} in {w.seconds:5.2f} s ({w.iterations:3d} it) | "
              f"Nelder-Mead {nm:9.6g} in {t_nm:5.2f} s")
        init = w.values
    print(f"15 warm solves: {tot:.2f} s in total (Nelder-Mead baseline {tot_nm:.2f} s)")
    hn = weightloop_plant(40000.0, 2 * np.pi * 3.0)
    Kss = ctrl.to_ss(init)
    cl = closed_loop(hn.partition(), (Kss.A, Kss.B, Kss.C, Kss.D))
    t0 = time.perf_counter()
    for _ in range(200):
        hinf_norm(cl)
    print(f"one exact norm (ab13dd) of the {cl[0].shape[0]}-state closed loop: "
          f"{(time.perf_counter() - t0) / 200 * 1e3:.2f} ms")


def part0(only: list[str] | None, jobs: int, rev: str) -> None:
    from _baseline import checkout, load, run_cli

    base = checkout(rev)
    names = [n for n in read_json(FILE)["problems"] if not only or n in only]
    print(f"mmtool hinfstruct (8 starts, seed 0): this tree with --jobs {jobs} against {rev}, same run")
    hdr = f"{'problem':8} {'load':>5} {'new [s]':>8} {'base [s]':>8} {'speedup':>7} {'new gamma':>12} {'base gamma':>12} {'ratio':>10}"
    print(hdr)
    print("-" * len(hdr))
    for name in names:
        args = ["hinfstruct", str(FILE), "--problem", name]
        ld = load()
        t_new, d_new = run_cli(None, args + ["--jobs", str(jobs)])
        t_base, d_base = run_cli(base, args)
        print(f"{name:8} {ld:>5} {t_new:8.2f} {t_base:8.2f} {t_base / t_new:6.1f}x {d_new['gamma']:12.7g} "
              f"{d_base['gamma']:12.7g} {d_new['gamma'] / d_base['gamma']:10.7f}", flush=True)
    print("ratio: new gamma / baseline gamma (<= 1: as good or better)\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--problems", type=str, default="")
    ap.add_argument("--skip-weightloop", action="store_true")
    ap.add_argument("--cli", action="store_true", help="part 0 only: the CLI against the baseline revision")
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--baseline-rev", default="522d187")
    a = ap.parse_args()
    if a.cli:
        if not FILE.is_file():
            raise SystemExit(f"{FILE} is absent")
        part0([p for p in a.problems.split(",") if p] or None, a.jobs, a.baseline_rev)
        return
    if FILE.is_file():
        part1(a.starts, [p for p in a.problems.split(",") if p] or None)
    else:
        print(f"{FILE} is absent: COMPleib part skipped")
    if not a.skip_weightloop:
        part2()


if __name__ == "__main__":
    main()
