"""Exit latency of ``mmtool run --quick --jobs 2`` after SIGINT or SIGTERM, sent to the main PID
or to its process group (as Ctrl-C does), at random moments of the run.

Each trial starts ``mmtool -q run data/default/manifest.toml --quick --jobs 2 --out DIR`` in a
new session (its own process group), waits a random time in ``[0, --max-delay]`` seconds,
sends the signal and measures the wall time until the main process has exited; then it checks
that no process of the group is left (the worker processes included) and that stderr is one
line ``mmtool: error: interrupted ...`` with exit 130 (or, for a signal that came before the
handlers were installed, death by the signal: rc 128 + n, docs/errors.md).  A trial whose run
ended before the signal is counted as such.

Target (issue "mmtool run under interrupts"): every exit within 2 s at a load of up to 2 on
2 cores, no process left.  The load (``os.getloadavg``) is printed with the figures.

    .venv/bin/python benchmarks/interrupts.py [--trials 20] [--max-delay 30] [--seed 0]
        [--mmtool PATH]   # e.g. the baseline tree's .venv/bin/mmtool, for a comparison
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "data" / "default" / "manifest.toml"


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def trial(cmd: list[str], delay: float, sig: int, to_group: bool, out: Path) -> dict:
    p = subprocess.Popen([*cmd, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         start_new_session=True, text=True)
    time.sleep(delay)
    if p.poll() is not None:
        _, err = p.communicate()
        return {"finished_before": True, "rc": p.returncode, "stderr": err.strip()[-300:]}
    t0 = time.perf_counter()
    if to_group:
        os.killpg(p.pid, sig)
    else:
        os.kill(p.pid, sig)
    try:
        _, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate()
    dt = time.perf_counter() - t0
    left = False
    t1 = time.perf_counter()
    while group_alive(p.pid) and time.perf_counter() - t1 < 5:  # a worker still exiting?
        time.sleep(0.05)
    if group_alive(p.pid):
        left = True
        os.killpg(p.pid, signal.SIGKILL)
    lines = err.strip().splitlines()
    ok_line = (p.returncode == 130 and len(lines) == 1 and lines[0].startswith("mmtool: error: interrupted"))
    early = p.returncode == -sig and not lines  # died by the signal before the handlers
    return {"finished_before": False, "seconds": dt, "rc": p.returncode, "left": left,
            "ok": ok_line or early, "early": early, "stderr": err.strip()[-300:]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--max-delay", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mmtool", default=str(Path(sys.executable).with_name("mmtool")))
    a = ap.parse_args()
    rng = random.Random(a.seed)
    cmd = [a.mmtool, "-q", "run", str(MANIFEST), "--quick", "--jobs", "2"]
    tmp = Path(tempfile.mkdtemp(prefix="mmtool-interrupts-"))
    rows = []
    try:
        for i in range(a.trials):
            # the first trials hit the start-up (imports, the handlers), the others anywhere
            delay = rng.uniform(0.0, 0.4) if i < a.trials // 4 else rng.uniform(0.0, a.max_delay)
            sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
            to_group = (i // 2) % 2 == 0
            load = os.getloadavg()[0]
            r = trial(cmd, delay, sig, to_group, tmp / f"o{i}")
            r.update(delay=delay, sig=signal.Signals(sig).name, to="group" if to_group else "pid", load=load)
            rows.append(r)
            if r["finished_before"]:
                print(f"{i:3d} {r['sig']:7s} {r['to']:5s} at {delay:6.2f} s: the run had ended (exit {r['rc']}"
                      f"{'' if r['rc'] == 0 else ': ' + repr(r['stderr'])})", flush=True)
            else:
                print(f"{i:3d} {r['sig']:7s} {r['to']:5s} at {delay:6.2f} s: exit {r['rc']} after "
                      f"{r['seconds']:.3f} s{' PROCESSES LEFT' if r['left'] else ''}"
                      f"{'' if r['ok'] else ' BAD STDERR: ' + repr(r['stderr'])} (load {load:.2f})", flush=True)
            shutil.rmtree(tmp / f"o{i}", ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    hit = [r for r in rows if not r["finished_before"]]
    if hit:
        worst = max(r["seconds"] for r in hit)
        slow = sum(r["seconds"] > 2.0 for r in hit)
        print(f"{len(hit)} interrupted trials: worst {worst:.3f} s, {slow} above 2 s, "
              f"{sum(r['left'] for r in hit)} with processes left, {sum(not r['ok'] for r in hit)} with a bad "
              f"exit/stderr, {sum(r['early'] for r in hit)} before the handlers; load "
              f"{min(r['load'] for r in hit):.2f}-{max(r['load'] for r in hit):.2f}")


if __name__ == "__main__":
    main()
