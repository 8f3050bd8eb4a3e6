"""A reference checkout for the benchmarks that compare this tree with an older revision in one run.

:func:`checkout` extracts ``git archive REV`` of this repository into a temporary directory as
a package ``mmtool`` (nothing in the repository or its worktrees changes); :func:`run_cli` runs
``mmtool`` from it or from the tree this benchmark imports, in a fresh process, and returns its
wall time and JSON output.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_CLI = "from mmtool.cli import main; main()"


def checkout(rev: str) -> Path:
    """A directory holding revision ``rev`` of this repository as the package ``mmtool`` (PYTHONPATH root)."""
    out = Path(tempfile.mkdtemp(prefix=f"mmtool-{rev[:12]}-"))
    pkg = out / "mmtool"
    pkg.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(pkg)], input=archive, check=True)
    return out


def run_cli(pythonpath: Path | None, args: list[str]) -> tuple[float, dict]:
    """Run ``mmtool ARGS --json TMP`` in a fresh process, with ``PYTHONPATH=pythonpath`` (``None``: this
    process's environment, i.e. the mmtool this benchmark imports); (wall seconds, the JSON written)."""
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "out.json"
        env = dict(os.environ) if pythonpath is None else dict(os.environ, PYTHONPATH=str(pythonpath))
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", _CLI, *args, "--json", str(js)], env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sec = time.perf_counter() - t
        return sec, json.loads(js.read_text())


def load() -> str:
    """The 1-minute load average, for the printout (timings on a shared machine are noisy)."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:  # pragma: no cover
        return "?"
