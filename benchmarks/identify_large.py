"""Benchmark: identify a second-order low-pass from 10^6 noisy samples, end to end.

Writes a CSV (columns ``t, u, v``) of a 5-100 Hz sine sweep through the micro active side
of the paper (K = 1.29, zeta = 0.45, fc = 26.87 Hz, zoh command at 5 kHz) with white
output noise (5 % of the output rms) and an output offset, to a temporary folder; then

- **mmtool**: ``mmtool.io.load_signals`` + ``identify_lowpass2`` (SRIVC, zeta free) and,
  as a second figure, with ``zeta`` fixed at the truth (SRIVC + output-error refinement);
- **baseline**: plain scipy output error - ``scipy.optimize.least_squares`` (finite-difference
  Jacobian) over ``scipy.signal.lsim`` (zoh) in ``K, zeta, wc, offset`` from a typical
  engineer's start (K = 1, zeta = 0.7, fc = 20 Hz), data read with ``pandas.read_csv``;

and prints wall time, peak memory (tracemalloc, in a second traced run so that tracing
does not distort the timings; plus the process ``ru_maxrss``) and the parameter errors of
both.  Targets: mmtool < 5 s, faster and at least as accurate as the baseline, peak < 1 GB.

Run: ``python benchmarks/identify_large.py [--samples N] [--skip-baseline]``.

``--processes [--repeat 3]``: end to end, each run its own process (imports included), the
way a user runs it: ``mmtool identify lowpass2 FILE --input u --output v --time t`` against
the plain scipy output-error fit (:data:`BASELINE_OE`: ``pandas.read_csv``, then
``scipy.optimize.least_squares`` over ``scipy.signal.lfilter`` of the zoh-discretized model,
from the same start), alternating; prints each one's wall time and peak RSS (the child's
``ru_maxrss``), best and median.

Measured 2026-12-13 on the shared 2-core build machine (load average 5-6, other jobs
running): mmtool 3.2-4.6 s with zeta free, 3.1-6.3 s with zeta fixed (about 1.3 s and
1.7 s incl. the 0.14 s CSV load, in a quieter moment), traced peak 153-214 MiB (259 MiB); baseline 213 s
(41 residual evaluations of 5-7 s each); both reach the same optimum (relative errors
K 5.4e-5, zeta 7.6e-5, fc 1.0e-5; fit 95.003 %); process peak RSS about 0.5 GB.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

TRUTH = {"K": 1.29, "zeta": 0.45, "fc_hz": 26.87}
RATE_HZ = 5000.0
OFFSET = 0.004
NOISE_REL = 0.05


def make_csv(folder: Path, n: int, seed: int = 0) -> Path:
    """Write the benchmark recording; returns its path."""
    from mmtool.io import write_table
    from mmtool.sysid.simulate import lsim_ct

    dt = 1.0 / RATE_HZ
    t = np.arange(n) * dt
    T = n * dt
    f0, f1 = 5.0, 100.0
    u = 0.1 * np.sin(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / T * t * t))
    w = 2 * np.pi * TRUTH["fc_hz"]
    y = lsim_ct([TRUTH["K"] * w * w], [1.0, 2 * TRUTH["zeta"] * w, w * w], u, dt)
    rng = np.random.default_rng(seed)
    v = y + OFFSET + NOISE_REL * float(np.std(y)) * rng.standard_normal(n)
    path = folder / "sweep_1e6.csv"
    write_table(path, {"t": t, "u": u, "v": v})
    return path


def run_mmtool(path: Path, zeta: float | None = None) -> dict:
    from mmtool.io import load_signals
    from mmtool.sysid.experiment import Experiment
    from mmtool.sysid.lowpass2 import identify_lowpass2

    sig = load_signals(path, columns=["u", "v"], time="t")
    exp = Experiment(sig.columns["u"], sig.columns["v"], sig.dt, f"{path.name} (input 'u', output 'v')")
    r = identify_lowpass2(exp, zeta=zeta)
    return {"K": r.value("K"), "zeta": r.value("zeta"), "fc_hz": r.value("fc_hz"),
            "std": {k: r.std(k) for k in ("K", "zeta", "fc_hz")}, "fit": r.metrics.fit_percent,
            "converged": r.converged, "iterations": r.iterations}


def run_baseline(path: Path) -> dict:
    import pandas as pd
    import scipy.optimize
    import scipy.signal

    df = pd.read_csv(path)
    t, u, v = (df[c].to_numpy(dtype=float) for c in ("t", "u", "v"))
    nfev = [0]

    def residual(x):
        K, zeta, wc, off = x
        nfev[0] += 1
        _, yhat, _ = scipy.signal.lsim(([K * wc * wc], [1.0, 2 * zeta * wc, wc * wc]), u, t, interp=False)
        return yhat + off - v

    x0 = [1.0, 0.7, 2 * np.pi * 20.0, 0.0]
    sol = scipy.optimize.least_squares(residual, x0, x_scale="jac", method="lm")
    K, zeta, wc, off = sol.x
    r = sol.fun
    fit = 100 * (1 - np.linalg.norm(r) / np.linalg.norm(v - v.mean()))
    return {"K": K, "zeta": zeta, "fc_hz": wc / (2 * np.pi), "fit": fit, "converged": bool(sol.success),
            "iterations": nfev[0]}


#: The plain scipy output-error fit of ``--processes`` (run as ``python -c BASELINE_OE FILE``).
BASELINE_OE = """
import sys
import numpy as np, pandas as pd, scipy.optimize, scipy.signal
df = pd.read_csv(sys.argv[1])
t, u, v = (df[c].to_numpy(dtype=float) for c in ("t", "u", "v"))
dt = t[1] - t[0]
def residual(x):
    K, zeta, wc, off = x
    b, a, _ = scipy.signal.cont2discrete(([K * wc * wc], [1.0, 2 * zeta * wc, wc * wc]), dt, method="zoh")
    return scipy.signal.lfilter(np.ravel(b), a, u) + off - v
sol = scipy.optimize.least_squares(residual, [1.0, 0.7, 2 * np.pi * 20.0, 0.0], x_scale="jac", method="lm")
K, zeta, wc, off = sol.x
print(f"K {K:.6g} zeta {zeta:.6g} fc {wc / (2 * np.pi):.6g} Hz, {sol.nfev} evaluations")
"""


def run_process(argv: list[str]) -> tuple[float, float, str]:
    """Run ``argv`` as its own process; returns (wall [s], peak RSS [MiB], stdout)."""
    import os
    import subprocess

    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode:
        raise RuntimeError(f"{argv[:4]}... exited {p.returncode}")
    return wall, ru.ru_maxrss / 1024, out


def main_processes(n: int, repeat: int) -> int:
    import os

    with tempfile.TemporaryDirectory() as tmp:
        path = make_csv(Path(tmp), n)
        print(f"data: {n} samples, CSV {path.stat().st_size / 2**20:.1f} MiB; each run its own process; "
              f"load {os.getloadavg()[0]:.2f}")
        mm = [sys.executable, "-c", "from mmtool.cli import main; main()", "-q", "identify", "lowpass2",
              str(path), "--input", "u", "--output", "v", "--time", "t"]
        base = [sys.executable, "-c", BASELINE_OE, str(path)]
        runs: dict[str, list[tuple[float, float]]] = {"mmtool identify lowpass2": [], "scipy output error": []}
        lines = {}
        for _ in range(max(1, repeat)):
            for name, argv in (("mmtool identify lowpass2", mm), ("scipy output error", base)):
                wall, rss, out = run_process(argv)
                runs[name].append((wall, rss))
                lines[name] = next((ln.strip() for ln in out.splitlines() if "K" in ln), "")
        for name, r in runs.items():
            walls = sorted(w for w, _ in r)
            print(f"{name:25s}: wall best {walls[0]:.2f} s, median {walls[len(walls) // 2]:.2f} s "
                  f"(all {', '.join(f'{w:.2f}' for w, _ in r)}); peak RSS {max(m for _, m in r):.0f} MiB; "
                  f"{lines[name]}")
        print(f"load at the end {os.getloadavg()[0]:.2f}")
    return 0


def measure(fn, *args, trace: bool = True) -> tuple[dict, float, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    wall = time.perf_counter() - t0
    peak = float("nan")
    if trace:
        tracemalloc.start()
        fn(*args)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    return out, wall, peak


def errors(out: dict) -> str:
    return ", ".join(f"{k} {out[k]:.6g} (err {abs(out[k] - v) / v:.2e})" for k, v in TRUTH.items())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10**6)
    ap.add_argument("--skip-baseline", action="store_true")
    ap.add_argument("--processes", action="store_true", help="end to end, each run its own process")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.processes:
        return main_processes(args.samples, args.repeat)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = make_csv(Path(tmp), args.samples)
        print(f"data: {args.samples} samples at {RATE_HZ:g} Hz, CSV {path.stat().st_size / 2**20:.1f} MiB "
              f"written in {time.perf_counter() - t0:.1f} s (not timed); truth {TRUTH}, noise "
              f"{100 * NOISE_REL:g} % of output rms")
        rows = []
        out, wall, peak = measure(run_mmtool, path)
        rows.append(("mmtool (load_signals + SRIVC, zeta free)", out, wall, peak))
        out, wall, peak = measure(run_mmtool, path, TRUTH["zeta"])
        rows.append(("mmtool (zeta fixed: SRIVC + output error)", out, wall, peak))
        if not args.skip_baseline:
            out, wall, peak = measure(run_baseline, path, trace=False)
            rows.append(("baseline (pandas + least_squares over scipy.signal.lsim)", out, wall, peak))
        for name, out, wall, peak in rows:
            print(f"{name}:\n  wall {wall:.2f} s, peak traced memory "
                  f"{'n/a (not traced, see maxrss)' if math.isnan(peak) else f'{peak:.0f} MiB'}, "
                  f"converged {out['converged']}, iterations/evaluations {out['iterations']}, "
                  f"fit {out['fit']:.3f} %\n  {errors(out)}")
            if "std" in out:
                print("  reported std: " + ", ".join(f"{k} {v:.2g}" for k, v in out["std"].items()))
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"process peak RSS (all runs): {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
