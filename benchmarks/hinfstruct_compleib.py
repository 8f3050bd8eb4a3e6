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

Part W (``--wide``, issue 22): both files, ``sof_compleib.json`` and the 55 problems of
``sof_compleib_wide.json``, through ``mmtool hinfstruct`` at its defaults in a fresh process,
this tree and the baseline revision alternately per problem; every returned K is verified
without AB13DD (eigenvalue stability; the norm as the larger of the numpy Bruinsma-Steinbuch
iteration and a dense ``sigma_max`` sweep, :func:`verify`), and the table gives the reported
gamma, the verified one, AB13DD's alone, the reference (the six: best published; the wide set:
``best_known_with_abscissa_le_-1e-3``, AC1 and UWV with an absolute tolerance of 1e-9), the
ratio verified / reference and the seconds of both trees, then the counts within 1.01x and
above 1.05x and the total time.  A ``!`` marks a reported gamma below the verified norm.
Figures: ``docs/tuning.md``, changelog "hinfstruct beyond its six problems".

Run: ``.venv/bin/python benchmarks/hinfstruct_compleib.py [--starts 8] [--problems AC2,HE4]
[--cli [--jobs 0] [--baseline-rev 522d187]]`` or ``... --wide [--baseline-rev 47784f6 |
--no-baseline] [--problems ...] [--extra '--starts 8 --restarts 0']``.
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


WIDE = ROOT.parent / "shared" / "benchmarks" / "sof_compleib_wide.json"
WIDE_REF = "best_known_with_abscissa_le_-1e-3"
#: Relative shortfall of a reported gamma below the verified norm that counts as too low: the norms
#: of loops with gains of 1e7 (NN1, HE1) differ by a few 1e-6 between methods (rounding in G(jw)).
LOW_TOL = 1e-5


def _reference(pr) -> float:
    """The value a problem is compared with: the best published one (``sof_compleib.json``), or the wide
    file's best known with the default margin (``nan``: none, REA4)."""
    ref = getattr(pr, "_wide_ref", None)
    if ref is not None:
        return ref
    pub = [v for v in pr.published.values() if isinstance(v, (int, float))]
    return min(pub) if pub else math.nan


def verify(pr, K: np.ndarray) -> tuple[float, bool, float]:
    """The closed loop of ``K`` checked without AB13DD: (norm, stable, abscissa).  The norm is the larger of
    the numpy Bruinsma-Steinbuch iteration (:func:`hinf_norm_bisection`, its own test frequencies) and a
    dense sweep of ``sigma_max`` (4000 log-spaced points over the poles' range plus the poles' frequencies)."""
    from mmtool.lti.freqresp import sigma_max

    M = pr.matrices
    cl = (M["A"] + M["B"] @ K @ M["C"], M["B1"] + M["B"] @ K @ M["D21"],
          M["C1"] + M["D12"] @ K @ M["C"], M["D11"] + M["D12"] @ K @ M["D21"])
    lam = np.linalg.eigvals(cl[0])
    alpha = float(lam.real.max())
    if alpha >= 0:
        return math.inf, False, alpha
    b = hinf_norm_bisection(cl, tol=1e-10).gamma
    mag = np.abs(lam[np.abs(lam) > 0])
    lo, hi = (mag.min() / 100, mag.max() * 100) if mag.size else (1e-3, 1e3)
    w = np.concatenate([[0.0], np.logspace(np.log10(lo), np.log10(hi), 4000), np.abs(lam.imag)])
    sw = float(np.max(sigma_max(*cl, w)))
    return max(b, sw, float(np.linalg.norm(cl[3], 2))), True, alpha


def load_wide(only: list[str] | None):
    """Both files' problems, in order: (file, name, problem with its reference)."""
    out = []
    for f in (FILE, WIDE):
        if not f.is_file():
            print(f"{f} is absent: skipped")
            continue
        data = read_json(f)
        probs = load_sof_problems(data, source=str(f))
        for name, pr in probs.items():
            if only and name not in only:
                continue
            if f == WIDE:
                ref = (data["problems"][name].get("reference") or {}).get(WIDE_REF)
                object.__setattr__(pr, "_wide_ref", math.nan if ref is None else float(ref))
            out.append((f, name, pr))
    return out


def part_wide(only: list[str] | None, jobs: int, rev: str | None, extra: list[str]) -> None:
    """Both problem files through ``mmtool hinfstruct`` (defaults), this tree and, interleaved per problem,
    the baseline revision; every K verified by :func:`verify`."""
    from _baseline import checkout, load, run_cli

    base = checkout(rev) if rev else None
    rows = load_wide(only)
    print(f"mmtool hinfstruct at its defaults (starts and restarts from the problem, seed 0, abscissa <= -1e-3, "
          f"--jobs {jobs}"
          f"{' ' + ' '.join(extra) if extra else ''}), both files; baseline {rev or '(none)'} interleaved; "
          f"ratio = verified gamma / reference (six: best published; wide: {WIDE_REF})")
    hdr = (f"{'problem':8} {'n':>3} {'gamma':>12} {'verified':>12} {'ab13dd':>12} {'reference':>12} {'ratio':>7} "
           f"{'t [s]':>6} | {'base gamma':>12} {'base verif.':>12} {'ratio':>7} {'t [s]':>6} | load")
    print(hdr)
    print("-" * len(hdr))
    tot = {"new": [0.0, 0.0], "base": [0.0, 0.0]}
    stats = {"new": [], "base": []}
    for f, name, pr in rows:
        args = ["hinfstruct", str(f), "--problem", name, "--jobs", str(jobs)]
        ld = load()
        cells = {}
        for who, pp, a in (("new", None, args + extra), ("base", base, args)):
            if who == "base" and base is None:
                continue
            try:
                wall, d = run_cli(pp, a)
            except Exception:  # noqa: BLE001 - a failure (e.g. not stabilized) is a row, not the end
                cells[who] = (math.inf, math.inf, math.nan, math.nan)
                stats[who].append((name, math.nan))
                continue
            K = np.array(d["K"], float)
            g_ver, stable, _ = verify(pr, K)
            ref = _reference(pr)
            if not stable:
                ratio = math.inf
            elif math.isfinite(ref) and ref < 1e-6:   # AC1, UWV: infimum 0, absolute tolerance
                ratio = 1.0 if g_ver <= ref + 1e-9 else math.inf
            else:
                ratio = g_ver / ref if math.isfinite(ref) else math.nan
            cells[who] = (d["gamma"], g_ver, d.get("gamma_ab13dd", d["gamma"]), ratio, d["seconds"])
            tot[who][0] += d["seconds"]
            tot[who][1] += wall
            stats[who].append((name, ratio))
        n, ref = pr.n, _reference(pr)
        line = f"{name:8} {n:>3}"
        for who in ("new", "base"):
            if who not in cells:
                continue
            c = cells[who]
            if len(c) == 4:
                line += f" {'failed':>12} {'':>12}" + (f" {'':>12} {ref:12.7g}" if who == "new" else "") + f" {'':>7} {'':>6}"
            else:
                g, gv, gab, ratio, sec = c
                flag = "!" if g < gv * (1 - LOW_TOL) else " "
                if who == "new":
                    line += f" {g:12.7g}{flag}{gv:11.7g} {gab:12.7g} {ref:12.7g} {ratio:7.4f} {sec:6.2f}"
                else:
                    line += f" | {g:12.7g}{flag}{gv:11.7g} {ratio:7.4f} {sec:6.2f}"
        print(line + f" | {ld}", flush=True)
    print(f"! = the reported gamma is more than {LOW_TOL:g} (relative) below the verified norm: a too low result")
    for who in ("new", "base"):
        if not stats[who]:
            continue
        wide = [r for nm, r in stats[who] if nm in {x[1] for x in rows if x[0] == WIDE}
                and math.isfinite(_reference(next(x[2] for x in rows if x[1] == nm)))]
        six = [r for nm, r in stats[who] if nm in {x[1] for x in rows if x[0] == FILE}]
        ok = sum(1 for r in wide if r <= 1.01)
        bad = sum(1 for r in wide if not r <= 1.05)
        print(f"{who:4}: wide {ok} of {len(wide)} within 1.01x, {bad} above 1.05x (or not stabilized); six "
              f"within 1.01x: {sum(1 for r in six if r <= 1.01)} of {len(six)}; worst "
              f"{max([r for r in wide + six if math.isfinite(r)] or [math.nan]):.4f}; total hinfstruct seconds "
              f"{tot[who][0]:.1f}, wall with process start {tot[who][1]:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--problems", type=str, default="")
    ap.add_argument("--skip-weightloop", action="store_true")
    ap.add_argument("--cli", action="store_true", help="part 0 only: the CLI against the baseline revision")
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--baseline-rev", default="522d187")
    ap.add_argument("--wide", action="store_true",
                    help="both problem files at the defaults, every K verified, against --baseline-rev")
    ap.add_argument("--no-baseline", action="store_true", help="--wide without the baseline")
    ap.add_argument("--extra", default="", help="--wide: further CLI options for this tree, e.g. '--starts 16'")
    a = ap.parse_args()
    if a.wide:
        part_wide([p for p in a.problems.split(",") if p] or None, a.jobs,
                  None if a.no_baseline else a.baseline_rev, a.extra.split())
        return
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
