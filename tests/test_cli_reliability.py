"""CLI-wide reliability: ``--debug`` tracebacks, one-line errors with the documented exit
status for every command, outputs that survive failures and Ctrl-C, byte-identical reruns.

The rules tested here are written down in ``docs/errors.md``.
"""

from __future__ import annotations

import sys
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.emulator.recordings import RecordingPlan, make_identification_recordings
from mmtool.contract import save_plant
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

runner = CliRunner()

SMALL = dict(axes=("x",), positions=2, macro_duration=6.0, micro_duration=4.0,
             flexure_duration=4.0, probe_duration=1.0, rest=0.2, fade=0.3)
CHIRP = ["--f0", "1", "--f1", "20", "--duration", "2", "--rate", "1000", "--amplitude", "0.1"]
OLD = '{"previous": "result"}\n'


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A plant JSON, a small emulated manifest (axis x, 2 positions) and a problems file."""
    d = tmp_path_factory.mktemp("rel")
    save_plant(d / "plant.json", paper_plant())
    make_identification_recordings(paper_plant(), d / "rec", seed=3, plan=RecordingPlan(**SMALL))
    tiny = {"problems": {"T1": {"A": [[-1.0]], "B1": [[1.0]], "B": [[1.0]], "C1": [[1.0], [0.0]],
                                "C": [[1.0]], "D11": [[0.0], [0.0]], "D12": [[0.0], [1.0]], "D21": [[0.0]]}}}
    (d / "problems.json").write_text(json.dumps(tiny))
    (d / "rb.json").write_text(json.dumps({"arch": "rb", "axis": "x", "gains": {"c_F": 2400.0}}))
    return d


def one_line(res) -> str:
    """The single line on stderr (asserted), without a traceback."""
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("mmtool: error: "), lines[0]
    assert "Traceback" not in res.output
    return lines[0]


# ---------------------------------------------------------------- 1. --debug


def test_data_error_traceback_only_with_debug(tmp_path):
    out = tmp_path / "s.txt"  # unsupported suffix: DataError, exit 1
    res = runner.invoke(app, ["chirp", str(out), *CHIRP])
    assert res.exit_code == 1
    assert re.search(r"s\.txt: cannot write a '\.txt' file; name the output \.csv or \.csv\.gz", one_line(res))
    res = runner.invoke(app, ["--debug", "chirp", str(out), *CHIRP])
    assert res.exit_code == 1
    assert "Traceback (most recent call last)" in res.stderr and "DataError" in res.stderr
    assert res.stderr.rstrip().splitlines()[-1].startswith("mmtool: error: ")
    assert "Traceback" not in res.stdout


def test_internal_error_is_exit_4_and_traceback_only_with_debug(tmp_path, monkeypatch):
    import mmtool.sysid.excitation as excitation

    def broken(**kwargs):
        return 1 / 0

    monkeypatch.setattr(excitation, "chirp", broken)
    out = tmp_path / "s.csv"
    res = runner.invoke(app, ["chirp", str(out), *CHIRP])
    assert res.exit_code == 4
    line = one_line(res)
    assert "internal error ZeroDivisionError: division by zero; rerun with --debug and report it" in line
    res = runner.invoke(app, ["--debug", "chirp", str(out), *CHIRP])
    assert res.exit_code == 4
    assert "Traceback (most recent call last)" in res.stderr and "in broken" in res.stderr
    assert not out.exists()


# ---------------------------------------------------------------- 2. exit statuses per command


ERRORS = [
    pytest.param(["chirp", "{d}/nope/s.csv", *CHIRP], 1, r"nope/s\.csv: folder .*nope does not exist",
                 id="chirp-folder"),
    pytest.param(["chirp", "{d}/s.csv", *CHIRP, "--f1", "600"], 2, r"--f1.*Nyquist", id="chirp-nyquist"),
    pytest.param(["identify", "lowpass2", "{d}/rec/x/macro_p01_r1.csv.gz", "--input", "u", "--output", "w",
                  "--time", "t"], 1, r"macro_p01_r1\.csv\.gz: column 'w' not found", id="lowpass2-column"),
    pytest.param(["identify", "lowpass2", "{d}/rec/x/macro_p01_r1.csv.gz", "--input", "u", "--output", "v"], 2,
                 r"--time COL.*--rate HZ", id="lowpass2-no-time"),
    pytest.param(["identify", "flexure", "{d}/rec/x/flexure_low_r1.csv.gz", "--input", "xa", "--output", "xp",
                  "--time", "t", "--k-env", "0"], 2, r"--mass: required with --k-env 0", id="flexure-mass"),
    pytest.param(["identify", "stiffness", "{d}/missing.csv", "--force", "F", "--position", "x"], 1,
                 r"missing\.csv: file not found", id="stiffness-missing"),
    pytest.param(["identify", "{d}/missing.toml"], 1, r"missing\.toml: manifest not found", id="manifest-missing"),
    pytest.param(["emulate", "identification", "{d}/missing.json", "--out", "{d}/e"], 1,
                 r"missing\.json: plant JSON not found", id="emulate-missing-plant"),
    pytest.param(["emulate", "identification", "{d}/plant.json", "--out", "{d}/e", "--positions", "0"], 2,
                 r"--positions 0: outside \[1, 27\]", id="emulate-positions"),
    pytest.param(["tune", "{d}/missing.json", "--arch", "rb"], 1, r"missing\.json: plant JSON not found",
                 id="tune-missing-plant"),
    pytest.param(["tune", "{d}/plant.json", "--arch", "ff"], 2, r"--arch: architecture 'ff' unknown; use one of", id="tune-arch"),
    pytest.param(["tune", "{d}/plant.json", "--arch", "rb", "--scaling", "A"], 3, r"scaling A.*K_hf,F = 10 is infeasible",
                 id="tune-infeasible"),
    pytest.param(["hinfstruct", "{d}/missing.json", "--problem", "T1"], 1, r"missing\.json: problems file not found",
                 id="hinfstruct-missing"),
    pytest.param(["hinfstruct", "{d}/problems.json", "--problem", "T9"], 2, r"--problem 'T9': not in .*problems\.json",
                 id="hinfstruct-problem"),
    pytest.param(["experiment", "collision", "{d}/missing.json", "{d}/rb.json", "--json", "{d}/x.json"], 1,
                 r"missing\.json: plant JSON not found", id="experiment-missing-plant"),
    pytest.param(["experiment", "spin", "{d}/plant.json", "{d}/rb.json", "--json", "{d}/x.json"], 2,
                 r"experiment 'spin' unknown", id="experiment-kind"),
    pytest.param(["report", "--plant", "{d}/missing.json", "-o", "{d}/r.pdf"], 1, r"missing\.json: .*not found",
                 id="report-missing-plant"),
    pytest.param(["report", "--plant", "{d}/plant.json", "-o", "{d}/r.txt"], 2, r"--out .*r\.txt: the report is a PDF",
                 id="report-suffix"),
    pytest.param(["run", "{d}/missing.toml", "--out", "{d}/o"], 1, r"missing\.toml: manifest not found",
                 id="run-missing-manifest"),
    pytest.param(["run", "{d}/rec/manifest.toml", "--out", "{d}/o", "--lf-method", "magic"], 2, r"--lf-method",
                 id="run-lf-method"),
    pytest.param(["run", "{d}/rec/manifest.toml", "--out", "{d}/plant.json"], 2,
                 r"--out .*plant\.json: exists and is not a folder", id="run-out-is-a-file"),
]


@pytest.mark.parametrize("args, code, pattern", ERRORS)
def test_every_command_error_is_one_line_with_its_exit_status(setup, args, code, pattern):
    res = runner.invoke(app, ["-q", *[a.format(d=setup) for a in args]])
    assert res.exit_code == code, res.output
    assert re.search(pattern, one_line(res)), res.stderr


@pytest.mark.parametrize("args", [
    pytest.param(["chirp", "s.csv", "--f0", "1"], id="chirp-missing-option"),
    pytest.param(["tune", "plant.json", "--arch", "rb", "--starts", "many"], id="tune-not-an-int"),
    pytest.param(["identify", "lowpass2"], id="identify-missing-file"),
    pytest.param(["emulate", "identification", "plant.json", "--out", "o", "--bogus"], id="emulate-unknown-option"),
    pytest.param(["frobnicate"], id="unknown-command"),
])
def test_click_usage_errors_are_exit_2(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and "Usage:" in res.stderr


# ---------------------------------------------------------------- 3. nothing is lost


def _interrupting(real, exc):
    """Run the real library call, but raise ``exc`` at its second progress report (mid-way)."""
    calls = []

    def wrapper(*args, **kwargs):
        shown = kwargs.get("progress")  # the CLI's progress bar (None with -q)

        def progress(stage, done, total):
            calls.append(stage)
            if shown is not None:
                shown(stage, done, total)
            if len(calls) == 2:
                raise exc

        return real(*args, **{**kwargs, "progress": progress})

    return wrapper, calls


@pytest.mark.parametrize("exc, code, message", [
    pytest.param(RuntimeError("solver blew up"), 4, r"internal error RuntimeError: solver blew up", id="crash"),
    pytest.param(KeyboardInterrupt(), 130, r"interrupted; outputs written before the interruption are intact",
                 id="ctrl-c"),
])
@pytest.mark.parametrize("command", ["tune", "identify-lowpass2", "identify-manifest"])
def test_failure_mid_way_leaves_existing_output_intact(setup, tmp_path, monkeypatch, command, exc, code, message):
    import mmtool.sysid.lowpass2 as lowpass2
    import mmtool.sysid.manifest as manifest
    import mmtool.tuning.tune as tune_module

    out = tmp_path / "out.json"
    out.write_text(OLD)
    if command == "tune":
        mod, name = tune_module, "tune"
        args = ["tune", str(setup / "plant.json"), "--arch", "rb", "--json", str(out), "--starts", "1"]
    elif command == "identify-lowpass2":
        mod, name = lowpass2, "identify_lowpass2"
        args = ["identify", "lowpass2", str(setup / "rec/x/macro_p01_r1.csv.gz"), "--input", "u", "--output", "v",
                "--time", "t", "--json", str(out)]
    else:
        mod, name = manifest, "identify_manifest"
        args = ["identify", str(setup / "rec/manifest.toml"), "--json", str(out), "--ignore-expect"]
    wrapper, calls = _interrupting(getattr(mod, name), exc)
    monkeypatch.setattr(mod, name, wrapper)
    res = runner.invoke(app, ["-q", *args])
    assert len(calls) == 2, "the library call did not get mid-way"
    assert res.exit_code == code, res.output
    assert re.search(message, one_line(res))
    assert out.read_text() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"], "temporary file left behind"


def test_with_progress_bars_the_error_is_the_last_stderr_line(setup, tmp_path, monkeypatch):
    import mmtool.tuning.tune as tune_module

    wrapper, calls = _interrupting(tune_module.tune, KeyboardInterrupt())
    monkeypatch.setattr(tune_module, "tune", wrapper)
    out = tmp_path / "out.json"
    out.write_text(OLD)
    res = runner.invoke(app, ["tune", str(setup / "plant.json"), "--arch", "rb", "--json", str(out),
                              "--starts", "1"])
    assert res.exit_code == 130 and len(calls) == 2
    lines = res.stderr.rstrip().splitlines()
    assert "weight loop" in res.stderr and len(lines) >= 2  # the progress bar was shown
    assert lines[-1].startswith("mmtool: error: interrupted; outputs written before the interruption are intact")
    assert sum(ln.startswith("mmtool: error:") for ln in lines) == 1 and "Traceback" not in res.output
    assert out.read_text() == OLD


def test_output_path_that_is_a_folder_is_a_data_error(tmp_path):
    (tmp_path / "s.csv").mkdir()
    res = runner.invoke(app, ["chirp", str(tmp_path / "s.csv"), *CHIRP])
    assert res.exit_code == 1
    assert re.search(r"s\.csv: is a folder; give the output a file name", one_line(res))


def test_disk_full_is_a_data_error_and_keeps_the_previous_file(tmp_path, monkeypatch):
    import errno
    import os

    out = tmp_path / "s.csv"
    out.write_text(OLD)

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    res = runner.invoke(app, ["chirp", str(out), *CHIRP])
    assert res.exit_code == 1
    assert re.search(r"s\.csv: writing failed \(No space left on device\); the previous file, if any, is intact",
                     one_line(res))
    assert out.read_text() == OLD
    assert [p.name for p in tmp_path.iterdir()] == ["s.csv"], "temporary file left behind"


def test_closed_stdout_cuts_the_summary_not_the_command(tmp_path):
    """``mmtool ... | head``: the reader has gone before the summary is printed; the file is still
    written, exit 0, nothing on stderr (no 'internal error BrokenPipeError')."""
    import subprocess
    import sys

    out = tmp_path / "s.csv"
    p = subprocess.Popen([sys.executable, "-m", "mmtool.cli", "chirp", str(out), *CHIRP],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read()
    assert p.wait(timeout=60) == 0, err
    assert err == b""
    assert out.read_text().startswith("t,u\n")


def test_interrupted_run_keeps_previous_outputs(setup, tmp_path, monkeypatch):
    """Ctrl-C in the tuning stage of ``mmtool run``: exit 130; the finished identification files are
    complete, every file of an earlier run that the run had not reached yet is untouched."""
    import mmtool.tuning.tune as tune_module
    from mmtool.contract import load_plant
    from mmtool.pipeline import OUTPUT_FILES

    out = tmp_path / "out"
    out.mkdir()
    for name in OUTPUT_FILES:  # the previous run's results
        (out / name).write_text(f"previous {name}\n")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tune_module, "tune", interrupted)
    res = runner.invoke(app, ["-q", "run", str(setup / "rec/manifest.toml"), "--out", str(out), "--quick",
                              "--no-experiments"])
    assert res.exit_code == 130, res.output
    assert "outputs written before the interruption are intact" in one_line(res)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES), "temporary file left behind"
    load_plant(out / "plant.json")  # rewritten by the finished stage, complete
    assert len(json.loads((out / "identify.json").read_text())["datasets"]) == 7
    for name in OUTPUT_FILES[2:]:
        assert (out / name).read_text() == f"previous {name}\n", name


# ---------------------------------------------------------------- 4. determinism


def _strip_seconds(text: str) -> str:
    """Drop the wall-clock ``"seconds"`` lines, the one documented non-deterministic key."""
    return re.sub(r'^\s*"seconds": [0-9.e+-]+,?\n', "", text, flags=re.M)


def test_same_inputs_and_seed_give_identical_bytes(setup, tmp_path, monkeypatch):
    runs = []
    for i in (1, 2):
        d = tmp_path / f"run{i}"
        d.mkdir()
        for args in (
            ["chirp", str(d / "sweep.csv.gz"), *CHIRP, "--method", "logarithmic"],
            ["identify", str(setup / "rec/manifest.toml"), "--json", str(d / "plant.json"),
             "--report-json", str(d / "identify.json"), "--ignore-expect"],
            ["tune", str(setup / "plant.json"), "--arch", "rb", "--json", str(d / "tune_rb.json"),
             "--starts", "2", "--seed", "4"],
            ["emulate", "identification", str(setup / "plant.json"), "--out", str(d / "rec"), "--axes", "x",
             "--positions", "1", "--seed", "7"],
            ["hinfstruct", str(setup / "problems.json"), "--problem", "T1", "--json", str(d / "sof.json"),
             "--starts", "2"],
            ["experiment", "collision", str(setup / "plant.json"), str(setup / "rb.json"), "--json",
             str(d / "experiments.json"), "--csv", str(d / "comparison.csv"), "--quick", "--runs", "1", "--seed", "2"],
        ):
            res = runner.invoke(app, ["-q", *args])
            assert res.exit_code == 0, (args, res.output)
        # the report names its sources: the same relative names in both runs (and each run's own
        # tune JSON, whose wall-clock "seconds" differ: the PDF must not depend on them)
        monkeypatch.chdir(d)
        res = runner.invoke(app, ["-q", "report", "--plant", "plant.json", "--tune", "tune_rb.json", "-o", "r.pdf"])
        assert res.exit_code == 0, res.output
        runs.append({str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()})
    a, b = runs
    assert sorted(a) == sorted(b) and len(a) == 8 + 7  # 7 = manifest, truth and 5 recordings
    timed = {"tune_rb.json", "sof.json"}
    for name in a:
        if name in timed:
            assert isinstance(json.loads(a[name])["seconds"], float)
            assert _strip_seconds(a[name].decode()) == _strip_seconds(b[name].decode()), name
            assert a[name].decode().count('"seconds"') == 1, name
        else:
            assert a[name] == b[name], name


# --------------------------------------------------------------------------- parser errors, console script
@pytest.mark.parametrize(
    "argv, match",
    [
        pytest.param(["tune", "--foo"], r"mmtool tune: No such option: --foo", id="unknown-option"),
        pytest.param(["tune"], r"mmtool tune: Missing argument 'PLANT\.json'; see 'mmtool tune --help'",
                     id="missing-argument"),
        pytest.param(["chirp", "o.csv", "--f0", "x"], r"mmtool chirp: Invalid value for '--f0'", id="bad-number"),
        pytest.param(["frobnicate"], r"No such command 'frobnicate'", id="unknown-command"),
    ],
)
def test_console_script_usage_errors_are_one_line(argv, match, tmp_path):
    """The real entry point (``mmtool.cli:main``) turns the parser's usage errors into one line, exit 2."""
    import re
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mmtool.cli", *argv], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("mmtool: error: ")
    assert re.search(match, lines[0])
    assert "Traceback" not in r.stderr and not list(tmp_path.iterdir())


def test_console_script_help_and_success_exit_zero(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mmtool.cli", "tune", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "--arch" in r.stdout
    out = tmp_path / "c.csv"
    r = subprocess.run([sys.executable, "-m", "mmtool.cli", "chirp", str(out), "--f0", "1", "--f1", "20",
                        "--duration", "2", "--rate", "500", "--amplitude", "0.1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("t,u\n")


def test_sigterm_takes_the_interrupt_path_and_keeps_the_previous_output(tmp_path):
    """SIGTERM during a long tune: exit 130, the existing JSON untouched, no temporary file left."""
    import os
    import signal
    import subprocess
    import sys
    import time

    plant = tmp_path / "plant.json"
    plant.write_bytes((Path(__file__).resolve().parents[1] / "data" / "default" / "truth.json").read_bytes())
    out = tmp_path / "tune.json"
    out.write_text('{"previous": true}\n')
    # the robust tune over the 18 models (about 30 s on an idle 2-core machine): long enough to be
    # interrupted on any machine (the single-model unified tune now ends in about 3 s)
    p = subprocess.Popen([sys.executable, "-m", "mmtool.cli", "-q", "tune", str(plant), "--arch", "unified",
                          "--robust", "--json", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # imports + the first solves of the weight loop
    assert p.poll() is None, "tune finished before it could be interrupted"
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("mmtool: error: interrupted")
    assert out.read_text() == '{"previous": true}\n'
    assert sorted(f.name for f in tmp_path.iterdir()) == ["plant.json", "tune.json"]
