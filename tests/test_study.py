"""Studies (`mmtool study`): the statistics against hand-computed values, the study file's rules,
the seeds, the Monte Carlo draws' covariance, and tiny studies on a LocalCluster of two workers
(1 and 2 workers give the same table; interrupt and resume; failing tasks; the CLI's errors)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mmtool.errors import DataError, OptionError
from mmtool.study.spec import read_study, run_seed
from mmtool.study.stats import km_median, paired, wilson

ROOT = Path(__file__).resolve().parents[1]
PLANT = ROOT / "data" / "default" / "source_plant.json"

#: `mmtool tune data/default/source_plant.json --axis all` (unified, rb), rounded.
GAINS = {
    "unified": {"x": {"c_F_M": 1571.99, "c_F_mu": 562.038, "k_x": 1.2547, "c_x": -0.911428, "T_filter": 0.00854777},
                "y": {"c_F_M": 1098.43, "c_F_mu": 563.698, "k_x": 0.080674, "c_x": -0.811815, "T_filter": 0.00898118},
                "z": {"c_F_M": 3623.52, "c_F_mu": 712.548, "k_x": 9.24717, "c_x": -0.714615, "T_filter": 0.0165571}},
    "rb": {"x": {"c_F": 2243.69}, "y": {"c_F": 2084.64}, "z": {"c_F": 3108.97}},
}


# ---------------------------------------------------------------------- statistics

@pytest.mark.parametrize("k, n, low, high", [(0, 10, 0.0, 0.27753), (5, 10, 0.23659, 0.76341),
                                             (10, 10, 0.72247, 1.0), (45, 50, 0.78639, 0.95653)],
                         ids=["none", "half", "all", "45-of-50"])
def test_wilson_interval_matches_the_closed_form(k, n, low, high):
    w = wilson(k, n)
    assert w.estimate == k / n
    assert w.low == pytest.approx(low, abs=1e-5) and w.high == pytest.approx(high, abs=1e-5)


def test_wilson_of_no_runs_has_no_estimate_and_bad_counts_are_refused():
    assert wilson(0, 0).estimate is None
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson(3, 2)


def test_kaplan_meier_median_with_censoring():
    # events at 1, 2, 4; censored at 3 and 10: S = 4/5 after 1, 3/5 after 2, 3/5 * 1/2 = 0.3 after 4
    assert km_median([1, 2, 3, 4, 10], [True, True, False, True, False]) == 4.0
    # uncensored: the usual (lower) median
    assert km_median([3, 1, 2, 4], [True] * 4) == 2.0
    # fewer than half succeed: the median is beyond the time limit
    assert km_median([1, 60, 60], [True, False, False]) is None


def test_paired_comparison_counts_ties_and_both_failed_apart():
    ta = [1.0, 2.0, np.nan, 3.0, np.nan, 5.0]
    tb = [2.0, 2.0, 4.0, np.nan, np.nan, 1.0]
    sa = [True, True, False, True, False, True]
    sb = [True, True, True, False, False, True]
    p = paired("a", "b", "time_s", ta, tb, "lower", sa=sa, sb=sb)
    assert (p.a_better, p.b_better, p.ties, p.both_failed) == (2, 2, 1, 1)
    assert p.p_a_better.estimate == 0.5
    q = paired("a", "b", "cutoff_hz", [10, 12, np.nan], [11, 11, 11], "higher")
    assert (q.a_better, q.b_better, q.one_missing) == (1, 1, 1)


# ---------------------------------------------------------------------- the study file

def _study(tmp_path, text: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _gains_files(d: Path) -> None:
    for arch, g in GAINS.items():
        (d / f"{arch}.json").write_text(json.dumps({"arch": arch, "axes": {a: {"gains": v} for a, v in g.items()}}))


BASE = f"""
plant = "{PLANT}"
architectures = ["unified", "rb"]
experiments = ["peg-in-hole"]
repetitions = 3
quick = true
timeout = 10
[gains]
unified = "unified.json"
rb = "rb.json"
"""


def test_grid_and_latin_hypercube_points(tmp_path):
    _gains_files(tmp_path)
    s = read_study(_study(tmp_path, BASE + "[sweep]\nfriction = [0.1, 0.2]\nspiral_speed = {from = 0.001, to = 0.01, n = 3}\n"))
    pts = s.points()
    assert len(pts) == 6 and pts[1] == {"friction": 0.1, "spiral_speed": 0.0055, "draw": 0}
    assert len(s.tasks()) == 6 * 3 * 2
    lhs = read_study(_study(tmp_path, BASE.replace("quick = true", "quick = true\ndesign = \"lhs\"\nsamples = 8")
                            + "[sweep]\nfriction = {from = 0.0, to = 0.4}\npose_radius = {from = 0.001, to = 0.002}\n",
                            "l.toml"))
    pts = lhs.points()
    assert len(pts) == 8
    for name, lo, hi in (("friction", 0.0, 0.4), ("pose_radius", 0.001, 0.002)):  # one value per stratum
        bins = sorted(int((p[name] - lo) / (hi - lo) * 8) for p in pts)
        assert bins == list(range(8))
    assert lhs.points() == pts  # seeded


def test_seeds_are_common_across_architectures_and_independent_across_points(tmp_path):
    _gains_files(tmp_path)
    s = read_study(_study(tmp_path, BASE + "[sweep]\nfriction = [0.1, 0.2]\n"))
    seeds = {}
    for t in s.tasks():
        seeds.setdefault((t.point, t.rep), set()).add(run_seed(s.seed, t.point, t.rep))
    assert all(len(v) == 1 for v in seeds.values())
    assert len({next(iter(v)) for v in seeds.values()}) == len(seeds)


@pytest.mark.parametrize("extra, match", [
    ("[sweep]\nfrictoin = [0.1]\n", r"sweep\.frictoin: unknown parameter"),
    ("[sweep]\nspiral_speed = [5]\n", r"s\.toml: sweep\.spiral_speed\[0\] = 5: must be in \[1e-05, 0.1\] m/s \(in m/s"),
    ("[sweep]\nfriction = {from = 0.3, to = 0.1, n = 3}\n", r"to = 0.1 must be above from = 0.3"),
    ("[sweep]\nfriction = {from = 0.1, to = 0.3}\n", r"a range needs n"),
    ("[sweep]\nfriction = [0.1]\n[fixed]\nfriction = 0.2\n", r"also swept"),
    ("[monte_carlo]\nsource = \"both\"\n", r"monte_carlo.source = 'both': use \"estimation\""),
    ("bogus = 1\n", r"unknown key\(s\) bogus"),
], ids=["unknown-parameter", "unit-slip", "empty-range", "range-without-n", "swept-and-fixed", "mc-source", "top-key"])
def test_bad_study_files_are_refused_in_one_line(tmp_path, extra, match):
    _gains_files(tmp_path)
    text = BASE.replace("[gains]", extra.split("\n[")[0] + "\n[gains]") if extra.startswith("bogus") else BASE + extra
    with pytest.raises(DataError, match=match):
        read_study(_study(tmp_path, text))


def test_assembly_parameters_without_an_assembly_task_are_refused(tmp_path):
    _gains_files(tmp_path)
    with pytest.raises(DataError, match="friction only change the assembly tasks"):
        read_study(_study(tmp_path, BASE.replace('["peg-in-hole"]', '["collision"]') + "[sweep]\nfriction = [0.1]\n"))


def test_shipped_studies_parse():
    for f in sorted((ROOT / "data" / "default" / "studies").glob("*.toml")):
        s = read_study(f)
        assert s.tasks(), f


# ---------------------------------------------------------------------- Monte Carlo draws

def _identify_doc():
    from mmtool.models import default_plant

    plant = default_plant()
    C = np.diag([1e-6, 0.0, 4e-4])  # K, zeta (fixed: a zero row), fc_hz
    ds = [{"id": f"m{i}", "axis": "x", "role": "macro",
           "result": {"param_cov": {"names": ["K", "zeta", "fc_hz"], "matrix": (C * (i + 1)).tolist()}}}
          for i in range(3)]
    groups = [{"axis": "x", "role": "macro", "variant": "",
               "param_cov": {"names": ["K", "zeta", "fc_hz"], "matrix": (C * 100).tolist()}}]
    return {"plant": plant.to_dict(), "datasets": ds, "groups": groups}, plant


@pytest.mark.parametrize("source, scale", [("estimation", (1 + 2 + 3) / 9), ("workspace", 100.0)])
def test_monte_carlo_draws_have_the_named_covariance(source, scale):
    from mmtool.study.draws import draw_model, draw_plant

    doc, plant = _identify_doc()
    dm = draw_model(doc, source)
    assert list(dm.factors) == [("x", "macro")]
    d = np.array([[v for k, v in sorted(draw_plant(plant, dm, np.random.SeedSequence([0, i]))[1].items())]
                  for i in range(2000)])  # columns K, fc_hz, zeta
    nom = plant.axes["x"].macro
    assert np.all(d[:, 2] == nom.zeta)  # the fixed parameter stays nominal
    assert np.var(d[:, 0]) == pytest.approx(1e-6 * scale, rel=0.1)
    assert np.var(d[:, 1]) == pytest.approx(4e-4 * scale, rel=0.1)
    assert np.mean(d[:, 1]) == pytest.approx(nom.wc / (2 * math.pi), abs=4 * math.sqrt(4e-4 * scale / 2000))


def test_a_fit_without_param_cov_is_refused():
    from mmtool.study.draws import draw_model

    doc, _ = _identify_doc()
    del doc["datasets"][1]["result"]["param_cov"]
    with pytest.raises(DataError, match="axis x macro dataset m1: no param_cov"):
        draw_model(doc, "estimation")


# ---------------------------------------------------------------------- execution

def test_worker_versions_are_checked():
    from mmtool.study.execute import check_versions

    check_versions({"tcp://a": "1.0", "tcp://b": "1.0"}, "1.0")
    with pytest.raises(OptionError, match=r"worker tcp://b runs mmtool 0\.9, this mmtool is 1\.0; install"):
        check_versions({"tcp://a": "1.0", "tcp://b": "0.9"}, "1.0")


TINY = BASE + "[sweep]\nfriction = [0.05, 0.3]\nspiral_speed = [0.003, 0.006]\n"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study run on 1 and on 2 workers (one LocalCluster each)."""
    from mmtool.study.execute import read_table, run_study

    d = tmp_path_factory.mktemp("study")
    _gains_files(d)
    s = read_study(_study(d, TINY))
    starts = []
    one = run_study(s, d / "one", jobs=1, batch_size=3, on_start=starts.append)
    from distributed import LocalCluster  # an existing cluster of two workers (--scheduler ADDRESS)

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster:
        two = run_study(s, d / "two", scheduler=cluster.scheduler_address, batch_size=2, on_start=starts.append)
    return {"dir": d, "study": s, "one": one, "two": two, "starts": starts,
            "t1": read_table(d / "one" / "results.parquet"), "t2": read_table(d / "two" / "results.parquet")}


def test_one_and_two_workers_give_the_same_table(tiny):
    import pandas as pd

    t1, t2 = tiny["t1"], tiny["t2"]
    assert len(t1) == len(tiny["study"].tasks()) == 24
    assert tiny["one"].n_workers == 1 and tiny["two"].n_workers == 2
    pd.testing.assert_frame_equal(t1, t2)
    assert (tiny["dir"] / "two" / "results.csv").read_text() == (tiny["dir"] / "one" / "results.csv").read_text()
    st, st2 = tiny["starts"]
    assert st.n_tasks == 24 and st.n_workers == 1 and 0 < st.low_s <= st.high_s
    assert st2.n_workers == 2 and st2.scheduler.startswith("tcp://")


def test_the_table_has_one_row_per_run_with_paired_seeds(tiny):
    t = tiny["t1"]
    assert list(t["task"]) == list(range(24))
    by = t.groupby(["point", "rep"])["seed"].nunique()
    assert (by == 1).all()  # common random numbers: both architectures see the same seed
    assert set(t["experiment"]) == {"peg-in-hole"} and t["success"].dtype == "boolean"
    ok = t[t["success"]]
    assert (ok["time_s"] == ok["observed_s"]).all()
    assert (t[~t["success"]]["observed_s"] == 10.0).all()  # censored at the time limit


def test_summary_holds_wilson_km_and_pairs(tiny):
    s = json.loads((tiny["dir"] / "one" / "summary.json").read_text())
    p = s["points"][0]
    assert {"success_rate", "success_low", "success_high", "km_median_s", "median_time_successes_s"} <= set(p)
    assert "time_s_mean" not in p  # never a mean over the successes alone
    assert s["swept"] == ["friction", "spiral_speed"]
    pair = s["pairs"][0]
    assert pair["a_better"] + pair["b_better"] + pair["ties"] + pair["both_failed"] == pair["n"] == 12
    assert {c["arch"] for c in s["crossings_90"]} == {"unified", "rb"}


def test_report_pages_are_drawn(tiny):
    from mmtool.reports.study_pages import build_study_report

    out = tiny["dir"] / "report.pdf"
    build_study_report(out, tiny["one"].summary, tiny["dir"] / "one" / "results.parquet")
    assert out.read_bytes()[:5] == b"%PDF-" and out.stat().st_size > 10_000


def test_interrupt_keeps_chunks_and_resume_finishes_the_same_table(tiny, tmp_path):
    import pandas as pd

    from mmtool.study.execute import StudyInterrupted, read_table, run_study

    calls = []

    def stop(stage, done, total):
        calls.append(done)
        if stage == "study tasks" and len(calls) > 3:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted, match="add --resume"):
        run_study(tiny["study"], tmp_path / "r", jobs=2, batch_size=2, progress=stop)
    kept = list((tmp_path / "r" / "chunks").glob("chunk-*.parquet"))
    assert kept and not (tmp_path / "r" / "results.parquet").exists()
    with pytest.raises(OptionError, match="add --resume to go on"):
        run_study(tiny["study"], tmp_path / "r", jobs=2)
    res = run_study(tiny["study"], tmp_path / "r", jobs=2, batch_size=2, resume=True)
    assert 0 < res.resumed < 24
    pd.testing.assert_frame_equal(read_table(tmp_path / "r" / "results.parquet"), tiny["t1"])


def test_resume_of_a_changed_study_is_refused(tiny, tmp_path):
    from mmtool.study.execute import run_study

    d = tiny["dir"]
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "study_state.json").write_text((d / "one" / "study_state.json").read_text())
    changed = read_study(_study(d, TINY.replace("repetitions = 3", "repetitions = 4"), "changed.toml"))
    with pytest.raises(OptionError, match=r"--resume: .*changed\.toml \(or a file it names\) differs"):
        run_study(changed, tmp_path / "o", jobs=1, resume=True)


def test_failing_tasks_are_reported_with_their_parameters_and_exit_3(tmp_path):
    from typer.testing import CliRunner

    from mmtool.cli import app

    _gains_files(tmp_path)
    # a 1.5 mm pitch passes over the board's 1.4 mm capture diameter: those tasks fail, the peg's run
    text = BASE.replace('["peg-in-hole"]', '["peg-in-hole", "board"]').replace("repetitions = 3", "repetitions = 1") \
        + "[sweep]\nspiral_pitch = [0.0005, 0.0015]\n"
    r = CliRunner().invoke(app, ["study", str(_study(tmp_path, text)), "--out", str(tmp_path / "o"), "--jobs", "2",
                                 "-q"])
    assert r.exit_code == 3, r.output
    assert "2 task(s) failed" in r.stderr
    assert "board unified, point 1 spiral_pitch=0.0015" in r.stderr and "exceeds the capture diameter" in r.stderr
    fails = (tmp_path / "o" / "failures.csv").read_text().splitlines()
    assert len(fails) == 3 and "spiral_pitch" in fails[0]
    import pandas as pd

    t = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(t) == 6  # the other runs finished


def test_cli_says_in_one_line_when_the_study_extra_is_missing(tmp_path, monkeypatch):
    import importlib.util

    from typer.testing import CliRunner

    from mmtool.cli import app

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a))
    r = CliRunner().invoke(app, ["study", str(tmp_path / "x.toml"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert r.stderr.strip() == "mmtool: error: mmtool study needs distributed (the study extra): pip install 'mmtool[study]'"


@pytest.mark.parametrize("opt, value, match", [
    # the one table of plausible ranges (mmtool.limits, docs/errors.md) checks them first
    ("--spiral-speed", "5", r"--spiral-speed 5: outside \[1e-05, 0.1\] m/s, .*5 mm/s is 0.005"),
    ("--spiral-pitch", "-1", r"--spiral-pitch -1: outside \[1e-05, 0.005\] m"),
    ("--pose-radius", "1.5", r"--pose-radius 1.5: outside \[1e-06, 0.02\] m"),
    ("--payload", "-0.1", r"--payload -0.1: outside \[0, 50\] kg"),
    ("--noise-scale", "nan", r"--noise-scale nan: not a finite number"),
], ids=["speed-unit-slip", "pitch-negative", "pose-unit-slip", "payload-negative", "noise-nan"])
def test_experiment_refuses_implausible_new_options(tmp_path, opt, value, match):
    from typer.testing import CliRunner

    from mmtool.cli import app

    _gains_files(tmp_path)
    r = CliRunner().invoke(app, ["experiment", "peg-in-hole", str(PLANT), str(tmp_path / "rb.json"), "--json",
                                 str(tmp_path / "e.json"), opt, value, "-q"])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    assert __import__("re").search(match, r.stderr), r.stderr


def test_experiment_options_change_the_run(tmp_path):
    from typer.testing import CliRunner

    from mmtool.cli import app

    _gains_files(tmp_path)
    out = {}
    for name, extra in (("base", []), ("slow", ["--spiral-speed", "0.002", "--pose-radius", "0.001",
                                                 "--payload", "0.5", "--noise-scale", "2"])):
        r = CliRunner().invoke(app, ["experiment", "peg-in-hole", str(PLANT), str(tmp_path / "rb.json"), "--json",
                                     str(tmp_path / f"{name}.json"), "--runs", "2", "--quick", "-q", *extra])
        assert r.exit_code == 0, r.output
        out[name] = json.loads((tmp_path / f"{name}.json").read_text())["results"]["peg-in-hole"]["rb"]
    s = out["slow"]["settings"]
    assert s["spiral"]["speed"] == 0.002 and s["offset_max"] == 0.001
    assert s["config"]["noise_F"] == pytest.approx(0.1)
    assert out["slow"]["runs"] != out["base"]["runs"]
    doc = json.loads((tmp_path / "slow.json").read_text())
    assert doc["variations"] == {"payload": 0.5} and "variations" not in json.loads((tmp_path / "base.json").read_text())


def test_retune_per_draw_is_a_pure_function_of_the_draw(tmp_path):
    """gains = "retune": each draw is tuned again (rb: fast); the row does not depend on what the
    worker ran before (the per-worker cache of tunings is cleared in between here)."""
    from mmtool.study import task as task_mod
    from mmtool.study.execute import prepare_context

    doc, _ = _identify_doc()
    (tmp_path / "identify.json").write_text(json.dumps(doc))
    s = read_study(_study(tmp_path, """
architectures = ["rb"]
experiments = ["collision"]
quick = true
[monte_carlo]
source = "workspace"
identify = "identify.json"
draws = 2
gains = "retune"
"""))
    ctx, to_tune = prepare_context(s)
    assert ctx.retune and not to_tune and not ctx.gains
    tasks = [t for t in s.tasks() if t.kind == "collision_inside"]
    rows = [task_mod.run_task(ctx, t) for t in tasks]
    tuned = dict(task_mod._TUNED)
    assert len(tuned) == 3  # nominal + 2 draws, one tuning each
    assert len({json.dumps(g, sort_keys=True) for g in tuned.values()}) == 3
    task_mod._TUNED.clear()
    again = task_mod.run_task(ctx, tasks[2])
    assert again == rows[2]
    assert rows[1]["mc_x_macro_fc_hz"] != rows[2]["mc_x_macro_fc_hz"] and "mc_x_macro_fc_hz" not in rows[0]


def test_cli_maps_an_interrupted_study_to_130_with_the_chunks_named(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from mmtool.cli import app
    from mmtool.study import execute

    def interrupted(*a, **k):
        raise execute.StudyInterrupted("interrupted; the 3 finished chunk file(s) are in o/chunks (...); add --resume")

    monkeypatch.setattr(execute, "run_study", interrupted)
    _gains_files(tmp_path)
    r = CliRunner().invoke(app, ["study", str(_study(tmp_path, TINY)), "--out", str(tmp_path / "o"), "-q"])
    assert r.exit_code == 130
    assert r.stderr.strip() == ("mmtool: error: interrupted; the 3 finished chunk file(s) are in o/chunks (...); "
                                "add --resume")


def test_jobs_with_a_scheduler_is_refused(tmp_path):
    from typer.testing import CliRunner

    from mmtool.cli import app

    _gains_files(tmp_path)
    r = CliRunner().invoke(app, ["study", str(_study(tmp_path, TINY)), "--out", str(tmp_path / "o"),
                                 "--scheduler", "tcp://127.0.0.1:1", "--jobs", "2", "-q"])
    assert r.exit_code == 2
    assert "--jobs sizes the local cluster; a --scheduler cluster has its own workers: drop --jobs" in r.stderr


def test_robot_period_and_latency_are_snapped_to_whole_controller_periods_and_recorded(tmp_path):
    from mmtool.emulator.variation import snap_to_period
    from mmtool.study.execute import prepare_context
    from mmtool.study.task import run_task

    assert snap_to_period("robot_period", 0.0083, 1e-3, minimum=1) == (0.008, 8)
    assert snap_to_period("robot_period", 0.0002, 1e-3, minimum=1) == (0.001, 1)
    assert snap_to_period("robot_delay", 0.0004, 1e-3, minimum=0) == (0.0, 0)
    _gains_files(tmp_path)
    s = read_study(_study(tmp_path, BASE.replace('["unified", "rb"]', '["rb"]').replace("repetitions = 3", "")
                          .replace('unified = "unified.json"\n', "")
                          + "[sweep]\nrobot_period = [0.0083]\nrobot_delay = [0.0026]\n"))
    ctx, _ = prepare_context(s)
    row = run_task(ctx, s.tasks()[0])
    assert (row["robot_period"], row["robot_period_snapped"]) == (0.0083, 0.008)
    assert (row["robot_delay"], row["robot_delay_snapped"]) == (0.0026, 0.003)


def test_monte_carlo_page_marks_the_nominal_value():
    import pandas as pd

    from mmtool.reports.study_pages import mc_figure

    rng = np.random.default_rng(0)
    df = pd.DataFrame({"draw": np.repeat(np.arange(21), 2), "arch": ["unified", "rb"] * 21,
                       "experiment": "bandwidth", "cutoff_hz": rng.normal(10, 0.1, 42),
                       "frf_cutoff_hz": rng.normal(10, 0.1, 42), "fit_percent": rng.normal(97, 0.1, 42)})
    fig = mc_figure(df, "bandwidth")
    ax = fig.axes[0]  # rb, cutoff_hz
    nominal = df[(df.draw == 0) & (df.arch == "rb")]["cutoff_hz"].iloc[0]
    assert [ln.get_xdata()[0] for ln in ax.lines] == [nominal]
    assert f"nominal {nominal:.4g}" in ax.texts[0].get_text()


@pytest.mark.parametrize("kind", ["free-air-hold", "free-air-step", "trajectory"])
def test_every_experiment_of_mmtool_experiment_is_a_study_task(tmp_path, kind):
    from mmtool.study.execute import prepare_context
    from mmtool.study.task import METRICS, run_task

    _gains_files(tmp_path)
    s = read_study(_study(tmp_path, BASE.replace('["unified", "rb"]', '["rb"]').replace("repetitions = 3", "")
                          .replace('unified = "unified.json"\n', "").replace('["peg-in-hole"]', f'["{kind}"]')))
    ctx, _ = prepare_context(s)
    row = run_task(ctx, s.tasks()[0])
    assert row["experiment"] == kind and all(m in row for m, _, _ in METRICS[kind])
