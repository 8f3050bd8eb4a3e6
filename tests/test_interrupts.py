"""Interrupts of the ``mmtool`` console script (docs/errors.md, "Interrupts"): SIGINT or SIGTERM,
to the main PID or to the process group, end the command with exit 130 and one stderr line, with
no worker process left; a signal during the interpreter's start-up (before the handlers) kills
the process the way Python does, with nothing written.

The exit latency itself (the 2 s target at a load of up to 2) is measured by
``benchmarks/interrupts.py``; the bounds here are generous so that a loaded machine does not fail them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "data" / "default" / "manifest.toml"
ENTRY = [sys.executable, "-m", "mmtool"]  # the console script's module (mmtool.__main__)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _interrupt(args, cwd, delay, sig, to_group, ready=None):
    p = subprocess.Popen([*ENTRY, *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    if ready is not None:  # wait for a file of the run: the signal then comes while workers compute
        t_end = time.monotonic() + 120
        while not ready.exists() and p.poll() is None and time.monotonic() < t_end:
            time.sleep(0.05)
    time.sleep(delay)
    assert p.poll() is None, "the command ended before the signal"
    t0 = time.monotonic()
    (os.killpg if to_group else os.kill)(p.pid, sig)
    _, err = p.communicate(timeout=60)
    dt = time.monotonic() - t0
    t1 = time.monotonic()
    while _group_alive(p.pid) and time.monotonic() - t1 < 5:
        time.sleep(0.05)
    left = _group_alive(p.pid)
    if left:
        os.killpg(p.pid, signal.SIGKILL)
    return p.returncode, err, dt, left


@pytest.mark.slow
@pytest.mark.parametrize("sig, to_group, stage", [
    pytest.param(signal.SIGINT, True, "plant.json", id="ctrl-c-group-while-tuning"),
    pytest.param(signal.SIGINT, False, "tune_rb.json", id="sigint-pid-during-experiments"),
    pytest.param(signal.SIGTERM, False, "plant.json", id="sigterm-pid-while-tuning"),
])
def test_run_with_workers_ends_at_once_and_leaves_no_process(tmp_path, sig, to_group, stage):
    out = tmp_path / "o"
    rc, err, dt, left = _interrupt(["-q", "run", str(MANIFEST), "--quick", "--jobs", "2", "--out", str(out)],
                                   tmp_path, 0.3, sig, to_group, ready=out / stage)
    assert rc == 130, err
    assert err.strip().splitlines() == [
        "mmtool: error: interrupted; outputs written before the interruption are intact, "
        "the interrupted one was not written"]
    assert not left, "a worker process outlived the command"
    assert dt < 10.0  # the 2 s target is the benchmark's (benchmarks/interrupts.py)
    assert not [f.name for f in out.iterdir() if f.name.endswith(".tmp")]
    assert "report.pdf" not in {f.name for f in out.iterdir()}


def _started_by_python(rc, err, sig):
    """What a signal before the handlers gives: Python's own ending (docs/errors.md, "Interrupts")."""
    if rc == -sig and not err.strip():  # the default disposition (SIGTERM, or SIGINT before Python's handler)
        return True
    if err.startswith("Fatal Python error: init_import_site"):  # SIGINT while Python imports `site`
        return rc != 0
    # SIGINT in the small modules before the handlers (the package, __main__.py, processes.py): a
    # traceback, but none through the handler or the command line
    return (err.rstrip().endswith("KeyboardInterrupt") and rc in (-signal.SIGINT, 1)
            and "_on_signal" not in err and "cli.py" not in err)


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 2.0])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_at_start_up_is_one_line_or_pythons_own_ending(tmp_path, sig, delay):
    """After the handlers: 130 and one line; before them (the first hundredths of a second): Python's
    own ending; never 130 without a line, never a traceback through mmtool's code; nothing written."""
    rc, err, _, left = _interrupt(["-q", "chirp", "c.csv", "--f0", "1", "--f1", "20", "--duration", "600",
                                   "--rate", "5000", "--amplitude", "0.1"], tmp_path, delay, sig, False)
    lines = err.strip().splitlines()
    if rc == 130 or delay >= 2.0:  # 2 s: well inside the command, even on a loaded machine
        assert rc == 130, err
        assert len(lines) == 1 and lines[0].startswith("mmtool: error: interrupted"), err
    else:
        assert _started_by_python(rc, err, sig), (rc, err)
    assert not left
    assert not list(tmp_path.iterdir())
