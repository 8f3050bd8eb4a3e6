"""Progress reporting (``mmtool.progress``): what a tune reports, and how the CLI renders it."""

import math
import re

import pytest
from typer.testing import CliRunner

from mmtool.cli import app, progress_renderer
from mmtool.contract import save_plant
from mmtool.models import default_plant
from mmtool.tuning.tune import tune
from mmtool.tuning.weightloop import _bisections, _expansions, _search_bound

runner = CliRunner()


def _runs(calls):
    """Split one stage's ``(done, total)`` reports into runs (a run starts again where done falls back)."""
    runs, prev = [], math.inf
    for done, total in calls:
        if done < prev:
            runs.append([])
        runs[-1].append((done, total))
        prev = done
    return runs


def test_a_tune_reports_the_weight_loop_with_its_bound_and_every_hinfstruct_start():
    calls = []
    r = tune(default_plant(), arch="rb", rel_tol=0.05, starts=3, warm_starts=2,
             progress=lambda stage, done, total: calls.append((stage, done, total)))
    assert {c[0] for c in calls} == {"weight loop rb", "hinfstruct start"}
    assert calls[0][0] == "weight loop rb"  # its bar comes first
    loop = [(d, t) for s, d, t in calls if s == "weight loop rb"]
    n = len(r.history)
    # 0 before the first solve, one report per solve, then (n, n): the stage is finished
    assert [d for d, _ in loop] == list(range(n + 1)) + [n] and loop[-1] == (n, n)
    assert all(t is not None and d <= t for d, t in loop)
    totals = [t for _, t in loop]
    assert totals == sorted(totals, reverse=True)  # a bound that only tightens
    assert totals[0] == 1 + max(_expansions(2 * math.pi, 2 * math.pi * 2000.0),
                                _expansions(2 * math.pi, 2 * math.pi * 0.01)) + _search_bound(4.0, 0.05)
    # every hinfstruct solve reports 0, 1, ..., k of its k starts (k = 3 cold, 2 warm, 1 upper-end re-check)
    runs = _runs([(d, t) for s, d, t in calls if s == "hinfstruct start"])
    assert len(runs) >= n
    for run in runs:
        k = run[0][1]
        assert k in (3, 2, 1) and run == [(j, k) for j in range(k + 1)]


def test_weight_loop_bounds_count_the_solves_of_its_search():
    w = 2 * math.pi
    assert _expansions(w, w) == 0 and _expansions(w, 64 * w) == 3 and _expansions(w, 65 * w) == 4
    assert _expansions(w, w / 4) == 1 and _expansions(w, w / 5) == 2
    assert _bisections(4.0, 0.01) == 8  # 4 ** (1/2**7) = 1.0109 > 1.01 >= 4 ** (1/2**8)
    assert _bisections(4.0, 3.0) == 0 and _bisections(4.0, 2.0) == 1
    # the secant search: at most four solves per halving of the bracket, fewer after slow steps
    assert _search_bound(4.0, 0.01) == 32 and _search_bound(4.0, 0.01, slow=2) == 30
    assert _search_bound(1.005, 0.01) == 0


def _bars(text):
    """``{stage: (done, total)}`` of the final rendering (one line per bar: label, bar, done/total, time)."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"^(\S.*?)\s+\S+\s+(\d+)/(\d+|\?)\s+\d+:\d\d:\d\d\s*$", line)
        if m:
            assert m.group(1) not in out, f"two bars for {m.group(1)!r}"
            out[m.group(1)] = (int(m.group(2)), None if m.group(3) == "?" else int(m.group(3)))
    return out


def test_renderer_draws_one_bar_per_stage_and_finishes_each(capsys):
    with progress_renderer(False) as cb:
        for stage in ("collision unified gap 1 mm", "collision rb gap 1 mm"):  # same first word
            for i in range(4):
                cb(stage, i, 3)
        cb("weight loop rb", 0, 14)
        for k in (3, 1, 3):  # hinfstruct runs again for every solve: its bar starts over
            for j in range(k + 1):
                cb("hinfstruct start", j, k)
            cb("weight loop rb", 1, 12)
        cb("weight loop rb", 3, 3)  # the bound was not reached: the stage ends with done == total
        cb("tune rb axis x", 0, None)
        cb("tune rb axis x", 1, 1)
    err = capsys.readouterr().err
    assert _bars(err) == {"collision unified gap 1 mm": (3, 3), "collision rb gap 1 mm": (3, 3),
                          "weight loop rb": (3, 3), "hinfstruct start": (3, 3), "tune rb axis x": (1, 1)}


@pytest.fixture(scope="module")
def plant_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("progress") / "plant.json"
    save_plant(p, default_plant())
    return p


def test_cli_tune_shows_finished_bars_and_quiet_shows_none(plant_file):
    args = ["tune", str(plant_file), "--arch", "rb", "--tol", "0.25", "--starts", "1"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    bars = _bars(res.stderr)
    assert set(bars) == {"weight loop rb", "hinfstruct start"}
    assert all(done == total for done, total in bars.values()), bars
    res = runner.invoke(app, args + ["--quiet"])
    assert res.exit_code == 0 and res.stderr == ""


def test_identify_manifest_takes_quiet_like_every_command(tmp_path):
    """``-q`` works on ``identify MANIFEST`` too (it used to be a usage error there)."""
    from pathlib import Path

    manifest = Path(__file__).resolve().parents[1] / "data" / "default" / "manifest.toml"
    res = runner.invoke(app, ["identify", str(manifest), "--json", str(tmp_path / "p.json"), "-q"])
    assert res.exit_code == 0, res.output
    assert res.stderr == "" and (tmp_path / "p.json").is_file()


def test_an_error_before_any_progress_is_exactly_one_stderr_line(plant_file):
    """No progress display is started for work that reports none (it left an empty line on a
    non-terminal stderr before the error line)."""
    res = runner.invoke(app, ["tune", str(plant_file), "--arch", "rb", "--method", "manual"])
    assert res.exit_code == 2
    assert res.stderr.startswith("mmtool: error: --method manual") and res.stderr.count("\n") == 1, repr(res.stderr)
