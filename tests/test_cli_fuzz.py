"""Fuzz test of the command line (hypothesis): every command's options given numbers across many
orders of magnitude, nan, inf, negative, empty, wrong types, and output paths that are folders or
cannot be written.  The rules of docs/errors.md must hold for every example:

- a documented exit status (0, 1, 2, 3; 4 is a bug), no traceback;
- on an error exit one ``mmtool: error:`` line on stderr, the last one, after at most warning lines;
- on an error exit no new or changed file, apart from the recordings ``emulate identification``
  writes as it goes (docs/errors.md, "Nothing is lost").

The real entry point (:func:`mmtool.cli.main`, which turns the parser's usage errors into one
line) runs in this process, so an example costs milliseconds to seconds; generated values that
are accepted are kept to those whose run is short (counts small), so the examples stay within a
time limit each.  Marked slow; the README's test command runs it too.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "data" / "default" / "truth.json"

# every kind of bad value, and numbers over 600 orders of magnitude
_WEIRD = st.sampled_from(["nan", "inf", "-inf", "", "abc", "1e", "--", "0x10", "1,5", "True", "-0", "0"])
_MAGNITUDE = st.builds(lambda sign, e, m: f"{sign * m * 10.0 ** e:g}", st.sampled_from([-1, 1]),
                       st.integers(-300, 300), st.floats(1.0, 9.99))
_FLOATS = st.one_of(_WEIRD, _MAGNITUDE, st.floats(allow_nan=True, allow_infinity=True).map(repr))
_COUNTS = st.one_of(_WEIRD, st.integers(-10**12, 3).map(str), st.sampled_from(["1.5", "1e3", "99999999999999999999"]))
_PATHS = st.sampled_from(["{d}", "{d}/missing/o.json", "/proc/mmtool-fuzz.json", "{d}/inputs/rb.json", ""])

# command -> (base arguments, {option: strategy}); {d} is the work folder, {i} the inputs
COMMANDS = {
    "chirp": (["chirp", "{d}/c.csv", "--f0", "1", "--f1", "20", "--duration", "2", "--rate", "1000",
               "--amplitude", "0.1"],
              {"--f0": _FLOATS, "--f1": _FLOATS, "--duration": _FLOATS, "--rate": _FLOATS, "--amplitude": _FLOATS,
               "--offset": _FLOATS, "--fade": _FLOATS, "--rest": _FLOATS}),
    "export": (["export", "{i}/rb.json", "--rate", "1000", "--out", "{d}/e.json"],
               {"--rate": _FLOATS, "--out": _PATHS, "--mat": _PATHS}),
    "hinfstruct": (["hinfstruct", "{i}/problems.json", "--problem", "T1", "--starts", "1", "--max-iter", "20",
                    "--jobs", "1"],
                   {"--starts": _COUNTS, "--max-iter": _COUNTS, "--seed": _COUNTS, "--abscissa-max": _FLOATS,
                    "--jobs": _COUNTS, "--json": _PATHS}),
    "stiffness": (["identify", "stiffness", "{i}/probe.csv", "--force", "F", "--position", "x"],
                  {"--threshold": _FLOATS, "--json": _PATHS, "--mat": _PATHS}),
    "emulate": (["emulate", "identification", str(TRUTH), "--out", "{d}/rec", "--positions", "1", "--axes", "x"],
                {"--positions": _COUNTS, "--repetitions": _COUNTS, "--seed": _COUNTS, "--out": _PATHS}),
    "tune": (["tune", str(TRUTH), "--arch", "rb", "--starts", "1", "--tol", "0.25", "--jobs", "1"],
             {"--abscissa": _FLOATS, "--k-hf-f": _FLOATS, "--tol": _FLOATS, "--seed": _COUNTS,
              "--export-rate": _FLOATS, "--starts": _COUNTS, "--json": _PATHS, "--mat": _PATHS}),
    "experiment": (["experiment", "collision", str(TRUTH), "{i}/rb.json", "--quick", "--runs", "1", "--json",
                    "{d}/x.json"],
                   {"--friction": _FLOATS, "--macro-v-max": _FLOATS, "--seed": _COUNTS, "--runs": _COUNTS,
                    "--json": _PATHS, "--csv": _PATHS}),
    "report": (["report", "--plant", str(TRUTH), "-o", "{d}/r.pdf"], {"--jobs": _COUNTS, "-o": _PATHS}),
}


@st.composite
def invocations(draw):
    name = draw(st.sampled_from(sorted(COMMANDS)))
    base, options = COMMANDS[name]
    picked = draw(st.lists(st.sampled_from(sorted(options)), min_size=1, max_size=2, unique=True))
    args = list(base)
    for opt in picked:
        args += [opt, draw(options[opt])]
    return name, args


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz-inputs")
    (d / "rb.json").write_text(json.dumps({"arch": "rb", "axis": "x", "gains": {"c_F": 2400.0}}))
    tiny = {"problems": {"T1": {"A": [[-1.0]], "B1": [[1.0]], "B": [[1.0]], "C1": [[1.0], [0.0]],
                                "C": [[1.0]], "D11": [[0.0], [0.0]], "D12": [[0.0], [1.0]], "D21": [[0.0]]}}}
    (d / "problems.json").write_text(json.dumps(tiny))
    x = [i * 1e-5 for i in range(400)]
    (d / "probe.csv").write_text("x,F\n" + "".join(f"{v!r},{max(0.0, (v - 1e-3) * 4e4)!r}\n" for v in x))
    return d


def _run_main(argv: list[str], capsys, cwd: Path) -> tuple[int, str, str]:
    """``mmtool ARGV`` through the console script's :func:`mmtool.cli.main`, in this process, in
    the folder ``cwd`` (an empty path is the current folder)."""
    import mmtool.processes as processes
    from mmtool.cli import main

    old_cwd = os.getcwd()
    os.chdir(cwd)

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    old_argv = sys.argv
    sys.argv = ["mmtool", *argv]
    try:
        main()
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        os.chdir(old_cwd)
        sys.argv = old_argv
        for s, h in handlers.items():
            signal.signal(s, h)
        processes._STATE.finishing = processes._STATE.interrupted = processes._STATE.reported = False
    out, err = capsys.readouterr()
    return code, out, err


#: Examples per run: few enough for the suite's budget (a few seconds), seeded (the same each run);
#: MMTOOL_FUZZ_EXAMPLES=N MMTOOL_FUZZ_RANDOM=1 explores further with fresh examples.
EXAMPLES = int(os.environ.get("MMTOOL_FUZZ_EXAMPLES", "60"))


@pytest.mark.slow
@settings(max_examples=EXAMPLES, deadline=60_000, derandomize=not os.environ.get("MMTOOL_FUZZ_RANDOM"), database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(inv=invocations())
def test_every_invocation_keeps_the_rules(tmp_path_factory, inputs, capsys, inv):
    name, args = inv
    d = tmp_path_factory.mktemp("fuzz")
    argv = ["-q", *[a.replace("{d}", str(d)).replace("{i}", str(inputs)) for a in args]]
    before, inputs_before = _snapshot(d), _snapshot(inputs)
    code, out, err = _run_main(argv, capsys, d)
    assert code in (0, 1, 2, 3), (argv, code, err)
    assert "Traceback" not in out + err, (argv, err)
    lines = err.strip().splitlines()
    if code != 0:
        assert lines and lines[-1].startswith("mmtool: error: "), (argv, err)
        assert all(line.startswith("mmtool: warning: ") for line in lines[:-1]), (argv, err)
        after = _snapshot(d)
        if name == "emulate":  # writes each recording as soon as it is emulated (docs/errors.md)
            after = {k: v for k, v in after.items() if not k.startswith("rec/")}
            before = {k: v for k, v in before.items() if not k.startswith("rec/")}
        assert after == before, (argv, sorted(set(after) ^ set(before)))
    else:
        assert all(line.startswith("mmtool: warning: ") for line in lines), (argv, err)
    assert _snapshot(inputs) == inputs_before, argv
    assert not math.isnan(code)
