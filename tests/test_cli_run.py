"""``mmtool run --quick`` on the shipped data: every file written, consistent, and the report
command reproduces the report from them; an interruption keeps the finished stages' files."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import load_plant, read_experiments, read_gains, read_identify_results, read_tune
from mmtool.pipeline import OUTPUT_FILES, run_pipeline

MANIFEST = Path(__file__).resolve().parents[1] / "data" / "default" / "manifest.toml"
runner = CliRunner()


def pdf_pages(data: bytes) -> int:
    return len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", data))


def test_run_quick(tmp_path):
    """One test (one run) so that pytest-xdist does not repeat the run on every worker."""
    if not MANIFEST.is_file():
        pytest.skip("data/default/manifest.toml is absent")
    out = tmp_path / "out"
    res = runner.invoke(app, ["run", str(MANIFEST), "--out", str(out), "--quick", "--quiet"])
    assert res.exit_code == 0, res.output
    check_files(out, res.output)
    check_consistent(out)
    check_contract(out, tmp_path)
    check_report_command(out, tmp_path)


def check_files(out, output):
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    assert "wrote 8 files" in output
    pdf = (out / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF-")
    m = re.search(r"report (\d+) pages", output)
    assert m and int(m.group(1)) == pdf_pages(pdf) >= 15


def check_consistent(out):
    plant = load_plant(out / "plant.json")
    assert set(plant.axes) == {"x", "y", "z"}
    ident = json.loads((out / "identify.json").read_text())
    assert len(ident["datasets"]) == 63 and ident["checks_failed"] == 0
    bws = {}
    for arch in ("unified", "lf", "rb"):
        t = json.loads((out / f"tune_{arch}.json").read_text())
        assert t["arch"] == arch and t["axis"] == "x" and t["stable"]
        assert t["method"] == ("manual" if arch == "lf" else "hinf")
        bws[arch] = t["bandwidth_hz"]
        # certified in every contact state (docs/tuning.md section 10)
        assert t["stable_all_states"] and t["contact_states"][0]["label"] == "free air"
    # unified must hold in free air too, which costs it the paper's lead over lf (docs/tuning.md
    # section 10); both stay well ahead of rb
    assert min(bws["unified"], bws["lf"]) > 2 * bws["rb"] > 0
    exp = json.loads((out / "experiments.json").read_text())
    assert set(exp["results"]) == {"bandwidth", "collision_inside", "collision_outside", "trajectory",
                                   "free-air-hold", "free-air-step"}
    for arch in ("unified", "lf", "rb"):  # quick tunes axis x only: the free-air experiments run there
        assert list(exp["results"]["free-air-hold"][arch]["axes"]) == ["x"]
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    assert len(rows) == len(exp["table"]["rows"]) and rows[0]["metric"] == "cutoff_hz"
    assert min(float(rows[0]["unified"]), float(rows[0]["lf"])) > float(rows[0]["rb"])


def check_contract(out, tmp_path):
    """The run's files are those of the single commands (tests/test_file_contract.py): the readers
    take them, and mmtool experiment runs on its plant and tune files and writes the same keys
    (the emulator "config" included) as the run's experiments.json."""
    assert read_identify_results(out / "identify.json")["plant"] is not None
    tunes = [out / f"tune_{arch}.json" for arch in ("unified", "lf", "rb")]
    for t in tunes:
        assert list(read_tune(t).results) == ["x"] and "x" in read_gains(t).gains
    assert read_experiments(out / "experiments.json")["config"]["macro_v_max"] == float("inf")
    e = tmp_path / "e.json"
    res = runner.invoke(app, ["experiment", "collision", str(out / "plant.json"), *map(str, tunes), "--json", str(e),
                              "--quick", "--runs", "1", "-q"])
    assert res.exit_code == 0, res.output
    single, run = json.loads(e.read_text()), json.loads((out / "experiments.json").read_text())
    assert list(single) == list(run) and "config" in run and single["config"] == run["config"]
    assert single["gains_files"] == run["gains_files"]


def check_report_command(out, tmp_path):
    """mmtool report rebuilds the same report from the files mmtool run wrote."""
    args = ["report", "--plant", str(out / "plant.json"), "--identify", str(out / "identify.json"),
            "--experiments", str(out / "experiments.json"), "-o", str(tmp_path / "r.pdf"), "-q"]
    for arch in ("unified", "lf", "rb"):
        args += ["--tune", str(out / f"tune_{arch}.json")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "not provided" not in res.output
    assert pdf_pages((tmp_path / "r.pdf").read_bytes()) == pdf_pages((out / "report.pdf").read_bytes())


def test_interrupt_keeps_finished_stages(tmp_path):
    if not MANIFEST.is_file():
        pytest.skip("data/default/manifest.toml is absent")

    def progress(stage, done, total):
        if stage.startswith("tune"):
            raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_pipeline(MANIFEST, out, quick=True, progress=progress)
    assert sorted(p.name for p in out.iterdir()) == ["identify.json", "plant.json"]
    load_plant(out / "plant.json")
    json.loads((out / "identify.json").read_text())


@pytest.mark.parametrize("args, code, message", [
    (["missing.toml"], 1, "missing.toml"),
    ([str(MANIFEST), "--lf-method", "magic"], 2, "--lf-method"),
], ids=["missing-manifest", "bad-lf-method"])
def test_run_errors(tmp_path, args, code, message):
    res = runner.invoke(app, ["run", *args, "--out", str(tmp_path / "o"), "-q"])
    assert res.exit_code == code, res.output
    assert message in res.output and "Traceback" not in res.output


@pytest.mark.slow
def test_parallel_jobs_give_the_results_of_one_job(tmp_path, monkeypatch):
    # jobs > 1: tunes in worker processes, each architecture's experiments as soon as it is tuned,
    # its chirp runs one task each (merged by merge_bandwidth_results), the rest in one task
    # and the report pages built while waiting for the workers (PagesAhead) give the bytes of a
    # report built from scratch from the same inputs
    import mmtool.reports.pdf as pdf

    real, seen = pdf.render_report, []

    def render_twice(**kw):
        ahead = kw.pop("ahead")
        if ahead is not None:
            built = sum(len(sec[3]) for sec in ahead._sections.values())
            seen.append((built, real(**kw)[0]))
        data, res = real(**kw, ahead=ahead)
        if ahead is not None:
            assert data == seen[-1][1] and not ahead._sections
        return data, res

    monkeypatch.setattr(pdf, "render_report", render_twice)
    docs = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        res = run_pipeline(MANIFEST, out, quick=True, jobs=jobs, experiments=("bandwidth", "collision", "free-air-hold"),
                           runs=2)
        assert set(res.seconds) == {"identify", "tune", "experiments", "report"}
        docs[jobs] = {name: _without(json.loads((out / name).read_text()), ("seconds", "plant", "gains_files"))
                      for name in ("tune_unified.json", "tune_lf.json", "tune_rb.json", "experiments.json")}
        docs[jobs]["comparison.csv"] = (out / "comparison.csv").read_text()
    for name in docs[1]:
        assert docs[1][name] == docs[2][name], name
    assert len(seen) == 1 and seen[0][0] > 0  # jobs 2 only, and it built pages ahead


def _without(d, keys):
    """``d`` without the (timing, path) entries ``keys`` at any depth."""
    if isinstance(d, dict):
        return {k: _without(v, keys) for k, v in d.items() if k not in keys}
    if isinstance(d, list):
        return [_without(v, keys) for v in d]
    return d


def test_an_implausible_identified_plant_is_refused_before_tuning(tmp_path, monkeypatch):
    """The plant run identifies meets the plausible ranges of a plant file (mmtool.limits): a macro
    cut-off of 1e4 Hz (ten times the 1 kHz controller's Nyquist frequency) cannot come from 1 kHz
    recordings; run stops with the key, the axis and the bound, and tunes nothing."""
    from dataclasses import replace

    import mmtool.sysid.manifest as man
    from mmtool.models import LowPass2

    real = man.identify_manifest

    def implausible(*a, **kw):
        res = real(*a, **kw)
        ax = res.plant.axis("x")
        bad = replace(res.plant, axes={**res.plant.axes, "x": replace(ax, macro=LowPass2.from_fc_hz(1.0, 1.0, 1e4))})
        return replace(res, plant=bad)

    if not MANIFEST.is_file():
        pytest.skip("data/default/manifest.toml is absent")
    monkeypatch.setattr(man, "identify_manifest", implausible)
    res = runner.invoke(app, ["run", str(MANIFEST), "--out", str(tmp_path / "o"), "--quick", "-q"])
    assert res.exit_code == 1, res.output
    assert "macro" in res.stderr and "identified plant" in res.stderr and "axis x" in res.stderr
    assert "check the recordings" in res.stderr and "Traceback" not in res.output
    assert not (tmp_path / "o" / "tune_unified.json").exists()
