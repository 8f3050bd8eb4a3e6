"""``mmtool chirp``: file written atomically with columns t,u; errors as one line, exit status 2."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.io import load_signals, load_table
from mmtool.sysid.excitation import chirp

runner = CliRunner()
BASE = ["--f0", "1", "--f1", "20", "--duration", "5", "--rate", "1000", "--amplitude", "0.1"]


@pytest.mark.parametrize("name", ["sweep.csv", "sweep.csv.gz"])
@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_writes_t_u(tmp_path, name, method):
    out = tmp_path / name
    r = runner.invoke(app, ["chirp", str(out), *BASE, "--method", method, "--offset", "0.05",
                            "--fade", "0.5", "--rest", "0.25"])
    assert r.exit_code == 0, r.output
    assert r.output.count("\n") == 1 and f"{method} chirp 1-20 Hz" in r.output
    d = load_table(out)
    assert list(d) == ["t", "u"]
    ref = chirp(f0_hz=1, f1_hz=20, duration=5, rate_hz=1000, amplitude=0.1, method=method,
                offset=0.05, fade=0.5, rest=0.25)
    np.testing.assert_array_equal(d["u"], ref.u)  # round-trip precision
    np.testing.assert_array_equal(d["t"], ref.t)
    s = load_signals(out, columns=["u"], time="t")  # uniformly sampled for the loader
    assert s.dt == pytest.approx(1e-3)


def test_chirp_gz_is_deterministic(tmp_path):
    a, b = tmp_path / "a.csv.gz", tmp_path / "b.csv.gz"
    for p in (a, b):
        assert runner.invoke(app, ["chirp", str(p), *BASE]).exit_code == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("args, match", [
    pytest.param(["--f1", "600"], r"not below the Nyquist frequency 500 Hz", id="nyquist"),
    pytest.param(["--f0", "30"], r"--f1\): the end frequency must be above", id="f1<f0"),
    pytest.param(["--method", "sine"], r"unknown chirp method 'sine'", id="method"),
    pytest.param(["--fade", "3"], r"two fades of 3 s do not fit", id="fade"),
])
def test_chirp_errors(tmp_path, args, match):
    out = tmp_path / "sweep.csv"
    out.write_text("previous\n")
    argv = list(BASE)
    for k, v in zip(args[::2], args[1::2]):
        if k in argv:
            argv[argv.index(k) + 1] = v
        else:
            argv += [k, v]
    r = runner.invoke(app, ["chirp", str(out), *argv])
    assert r.exit_code == 2
    assert "Traceback" not in r.output
    import re
    assert re.search(match, r.output), r.output
    assert r.output.count("mmtool: error:") == 1
    assert out.read_text() == "previous\n"  # untouched


def test_chirp_missing_folder(tmp_path):
    r = runner.invoke(app, ["chirp", str(tmp_path / "nope" / "s.csv"), *BASE])
    assert r.exit_code == 1 and "does not exist" in r.output


def test_chirp_bad_suffix(tmp_path):
    r = runner.invoke(app, ["chirp", str(tmp_path / "s.txt"), *BASE])
    assert r.exit_code == 1 and "name the output .csv or .csv.gz" in r.output


def test_help_keeps_the_units_in_brackets():
    """Units such as [s] and [Hz] are plain text, not rich markup that would swallow them."""
    out = runner.invoke(app, ["chirp", "--help"]).output
    assert "Sweep duration [s]" in out and "Start frequency [Hz]" in out
