"""One writer per output folder (docs/errors.md, "Nothing is lost"): a command that writes several
files into a folder refuses, with one line naming the folder and the other process's host and
PID, while another holds it; a holder that crashed leaves no stuck lock."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.errors import DataError
from mmtool.io import LOCK_NAME, folder_lock

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

_HOLDER = """
import sys, time
from mmtool.io import folder_lock
with folder_lock(sys.argv[1], "mmtool run"):
    print("locked", flush=True)
    time.sleep(120)
"""


@pytest.fixture
def holder(tmp_path):
    """Another process holding the lock of tmp_path/'o' (killed with SIGKILL at the end)."""
    d = tmp_path / "o"
    d.mkdir()
    p = subprocess.Popen([sys.executable, "-c", _HOLDER, str(d)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    yield d, p
    p.kill()
    p.wait()


def _listing(d: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(d.iterdir())}


def _refused(res, d: Path, pid: int) -> None:
    assert res.exit_code == 1, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"mmtool: error: {d}: another mmtool process is writing into this folder "
                               f"(mmtool run on host {socket.gethostname()}, PID {pid}, since ")
    assert lines[0].endswith("; wait for it to end or choose another output folder")


@pytest.mark.parametrize("command", ["run", "emulate", "identify"])
def test_a_second_command_into_a_held_folder_is_refused_and_writes_nothing(holder, command):
    d, p = holder
    (d / "plant.json").write_text('{"previous": true}\n')
    before = _listing(d)
    manifest = str(ROOT / "data" / "default" / "manifest.toml")
    args = {"run": ["run", manifest, "--out", str(d), "--quick"],
            "emulate": ["emulate", "identification", str(ROOT / "data" / "default" / "truth.json"), "--out", str(d),
                        "--positions", "1", "--axes", "x"],
            "identify": ["identify", manifest, "--json", str(d / "plant.json"),
                         "--report-json", str(d / "results.json")]}[command]
    res = runner.invoke(app, ["-q", *args])
    _refused(res, d, p.pid)
    assert _listing(d) == before


def test_the_lock_names_its_holder_and_ends_with_it(tmp_path):
    d = tmp_path / "o"
    d.mkdir()
    p = subprocess.Popen([sys.executable, "-c", _HOLDER, str(d)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    info = json.loads((d / LOCK_NAME).read_text())
    assert info["pid"] == p.pid and info["host"] == socket.gethostname() and info["command"] == "mmtool run"
    with pytest.raises(DataError, match=rf"^{d}: another mmtool process .*PID {p.pid},"):
        with folder_lock(d):
            pass
    os.kill(p.pid, signal.SIGKILL)  # a crash: no clean-up ran; the lock file is still there
    p.wait()
    assert (d / LOCK_NAME).exists()
    with folder_lock(d, "test"):  # the kernel released the lock with the process
        assert json.loads((d / LOCK_NAME).read_text())["pid"] == os.getpid()
        with folder_lock(d):  # re-entrant in one process
            pass
        assert (d / LOCK_NAME).exists()
    assert not (d / LOCK_NAME).exists()  # removed on release


def test_a_finished_command_leaves_no_lock_file(tmp_path):
    out = tmp_path / "rec"
    res = runner.invoke(app, ["-q", "emulate", "identification", str(ROOT / "data" / "default" / "truth.json"),
                              "--out", str(out), "--positions", "1", "--axes", "x"])
    assert res.exit_code == 0, res.output
    assert not (out / LOCK_NAME).exists()
    assert (out / "manifest.toml").exists()
