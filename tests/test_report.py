"""The report PDF: valid, page count as built, deterministic bytes, missing parts listed,
atomic writes, and the ``mmtool report`` command with its error paths."""

from __future__ import annotations

import json
import math
import re

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import save_plant
from mmtool.io import dumps_json, write_json
from mmtool.models import RobotInterface, default_plant
from mmtool.reports.pdf import NO_TRACES, PagesAhead, build_report, render_report
from mmtool.tuning.analysis import analyse, tune_curves
from mmtool.tuning.interface import SampledInterface
from mmtool.tuning.margins import loop_margins
from mmtool.tuning.weights import paper_weights

GAINS = {
    "unified": {"c_F_M": 1665.0, "c_F_mu": 579.0, "k_x": 0.3715, "c_x": -0.9664, "T_filter": 0.00862},
    "rb": {"c_F": 2478.0},
}

runner = CliRunner()


def _tune(arch: str, wco_hz: float, axis: str = "x") -> dict:
    """A tune result of fixed gains as an older mmtool wrote it: no robot interface, no margins."""
    ws = paper_weights().with_wco(2 * math.pi * wco_hz)
    an = analyse(default_plant().axis(axis), arch, GAINS[arch], ws)
    return {"arch": arch, "axis": axis, "method": "hinf", "gains": GAINS[arch], "gamma": an.gamma,
            "wco_F_hz": wco_hz, "bandwidth_hz": an.bandwidth_hz, "peak_db": an.peak_db, "stable": an.stable,
            "weights": ws.to_dict(), "channel_norms": an.channel_norms, "binding": list(an.binding),
            "curves": tune_curves(default_plant().axis(axis), arch, GAINS[arch], ws,
                                  bandwidth_hz=an.bandwidth_hz).to_dict()}


#: The robot interface of the margin tests: 8 ms period (125 Hz streaming), 2 ms latency.
ROBOT = RobotInterface(0.008, 0.002)


def _with_margins(t: dict) -> dict:
    """``t`` with the robot interface, the margins and the loop curves a current tune JSON has (the
    keys of ``TuneResult.to_dict``, margins by the library at :data:`ROBOT`), as read from a file."""
    iface = SampledInterface.of(ROBOT, source="--robot-period/--robot-delay")
    mg = loop_margins(default_plant().axis(t["axis"]), t["arch"], t["gains"], iface)
    d = dict(t, robot=iface.to_dict(), interface_model={"sampled": True, **iface.lag().to_dict()},
             margins=mg.to_dict(), margins_stable=mg.stable, margins_spectral_radius=mg.spectral_radius,
             min_delay_margin_s=ROBOT.period_s)
    if "micro" in mg.loops:
        d["min_delay_margin_micro_s"] = iface.controller_period
    d["curves"] = dict(t["curves"], loops=mg.curves())
    return json.loads(dumps_json(d))  # non-finite values as null, as in a file


def _identify() -> dict:
    ds = [{"id": f"x_macro_p0{i}", "model": "lowpass2", "axis": "x", "role": "macro", "file": "missing.csv",
           "input": "u", "output": "v", "time": "t", "location": [0.4, 0.1 * i, 0.3],
           "result": {"model": "lowpass2", "params": {"K": 1.25, "zeta": 1.0, "wc": 20.1, "fc_hz": 3.2 + 0.01 * i},
                      "std": {"K": 0.001, "zeta": 0.0, "wc": 0.01, "fc_hz": 0.001}}} for i in range(1, 4)]
    ds += [{"id": f"x_env_p0{i}", "model": "stiffness", "axis": "x", "role": "env", "location": [0.4, 0.1 * i, 0.3],
            "result": {"params": {"k_env": 40e3 + 200 * i, "F0": 5.0}, "std": {"k_env": 100.0, "F0": 0.1}}}
           for i in range(1, 4)]
    return {"manifest": "nowhere/manifest.toml", "setup": {"name": "unit"}, "datasets": ds, "groups": []}


def pdf_pages(data: bytes) -> int:
    """Page objects in a PDF (``/Type /Page``, not ``/Pages``)."""
    return len(re.findall(rb"/Type\s*/Page(?![a-zA-Z])", data))


@pytest.fixture(scope="module")
def inputs() -> dict:
    return {"plant": default_plant(), "identify": _identify(),
            "tunes": [_tune("unified", 100.0), _tune("rb", 13.0)]}


@pytest.fixture(scope="module")
def margin_tunes(inputs) -> list[dict]:
    """The tunes of ``inputs`` with their robot interface and margins (current tune JSON)."""
    return [_with_margins(t) for t in inputs["tunes"]]


def test_pdf_valid_pages_and_missing_parts(inputs, tmp_path):
    r = build_report(tmp_path / "r.pdf", **inputs)
    data = (tmp_path / "r.pdf").read_bytes()
    assert data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF")
    # title + boxplots + stiffness map + parameter table + weights + Bode + steps + a margins page per
    # design (2) + gains table + interface and margins table
    assert r.pages == 11 == pdf_pages(data) == len(r.titles)
    assert r.titles[0] == "title page" and "tuning x: weights" in r.titles
    assert r.n_bytes == len(data)
    joined = " ".join(r.missing)
    assert "experiment results" in joined and "'lf'" in joined and NO_TRACES in joined


def test_deterministic_bytes(inputs):
    a, _ = render_report(**inputs)
    b, _ = render_report(**inputs)
    assert a == b
    assert b"CreationDate" not in a


def test_pages_built_in_worker_processes_give_the_same_bytes(inputs):
    """jobs > 1: the figures are built and laid out in forked workers and arrive pickled; the
    PDF must not change by a byte (nor by the layout computed outside savefig)."""
    a, ra = render_report(**inputs)
    b, rb = render_report(**inputs, jobs=2)
    assert a == b and ra == rb


@pytest.mark.parametrize("n_ahead, jobs", [(0, 1), (3, 1), (100, 1), (3, 2)],
                         ids=["registered-none-built", "three-built", "all-built", "three-built-jobs-2"])
def test_pages_built_ahead_give_the_same_bytes(inputs, n_ahead, jobs):
    """PagesAhead (mmtool run builds pages while it waits for its workers): any number of its
    pages built beforehand, the rest by render_report, the PDF does not change by a byte."""
    a, ra = render_report(**inputs)
    ahead = PagesAhead()
    ahead.add_identification(inputs["identify"])
    ahead.add_tuning(inputs["tunes"])
    total = ahead.pending
    built = sum(ahead.build_one() for _ in range(n_ahead))
    assert built == min(n_ahead, total) and ahead.pending == total - built
    b, rb = render_report(**inputs, jobs=jobs, ahead=ahead)
    assert a == b and ra == rb
    assert ahead.pending == 0 and not ahead.build_one()  # render_report took the sections out


def test_a_page_failing_ahead_fails_in_render_report(inputs, monkeypatch):
    """An error while building ahead drops the section quietly; render_report rebuilds the
    section and raises the error where it would have without PagesAhead."""
    import mmtool.reports.pdf as pdf

    def broken(*a, **kw):
        raise ValueError("parameter table: boom")

    monkeypatch.setattr(pdf, "parameter_table", broken)
    ahead = PagesAhead()
    ahead.add_identification(inputs["identify"])
    ahead.add_tuning(inputs["tunes"])
    while ahead.build_one():  # does not raise
        pass
    assert list(ahead._sections) == ["tuning"]
    with pytest.raises(ValueError, match="parameter table: boom"):
        render_report(**inputs, ahead=ahead)


def test_pages_ahead_of_other_inputs_are_not_used(inputs):
    """A section registered for other objects (equal or not) is ignored: the report builds its own."""
    a, _ = render_report(**inputs)
    ahead = PagesAhead()
    ahead.add_identification(dict(inputs["identify"]))  # equal, but not the object given below
    ahead.add_tuning(inputs["tunes"][:1])
    while ahead.build_one():
        pass
    b, _ = render_report(**inputs, ahead=ahead)
    assert a == b
    assert len(ahead._sections) == 2  # neither section was taken


def test_layout_once_gives_the_bytes_of_a_plain_savefig(inputs):
    """The layout engine run once before savefig (reports.pdf._laid_out) writes the same page
    as matplotlib's own savefig of the constrained-layout figure."""
    import io

    from matplotlib.backends.backend_pdf import PdfPages

    from mmtool.reports.figures import step_responses
    from mmtool.reports.pdf import _laid_out

    def page(prepare):
        buf = io.BytesIO()
        with PdfPages(buf, metadata={"CreationDate": None}) as pdf:
            pdf.savefig(prepare(step_responses(inputs["tunes"])))
        return buf.getvalue()

    assert step_responses(inputs["tunes"]).get_layout_engine() is not None
    assert page(_laid_out) == page(lambda fig: fig)


def test_nothing_but_the_title_page():
    data, r = render_report()
    assert r.pages == 1 == pdf_pages(data)
    assert any("identification results" in m for m in r.missing)


def test_failure_leaves_existing_output(tmp_path):
    out = tmp_path / "r.pdf"
    out.write_bytes(b"old")
    bad = {"arch": "rb", "axis": "x", "gains": {"c_F": 1.0}, "weights": {},
           "curves": {"f_hz": [1.0, 2.0]}}  # curves without their keys
    with pytest.raises(KeyError):
        build_report(out, plant=default_plant(), tunes=[bad])
    assert out.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.pdf"]  # no temporary file left


def test_tuning_pages_draw_the_stored_curves(inputs, monkeypatch):
    """The tuning pages need neither the plant nor the tuning layer: with every closed-loop
    builder patched to raise, the report still draws them (from the tune results' curves)."""
    import mmtool.tuning.analysis as an
    import mmtool.tuning.generalized as gen
    import mmtool.tuning.loops as loops

    def boom(*a, **kw):
        raise AssertionError("the report must not re-derive the tuning curves")

    for mod, name in ((loops, "closed_loop_matrices"), (loops, "closed_loop"), (an, "closed_loop_matrices"),
                      (an, "tune_curves"), (an, "step_response"), (gen, "closed_loop")):
        monkeypatch.setattr(mod, name, boom)
    data, r = render_report(tunes=inputs["tunes"])  # no plant given
    assert [t for t in r.titles if t.startswith("tuning")] == [
        "tuning x: weights", "tuning x: force Bode", "tuning x: step responses", "tuning x: unified (hinf) margins",
        "tuning x: rb (hinf) margins", "tuning: results and gains table", "tuning: robot interface and margins table"]
    assert pdf_pages(data) == r.pages == 8
    assert not any("curves of the" in m for m in r.missing)


def test_margins_pages_draw_the_stored_interface_and_loops(margin_tunes, monkeypatch):
    """One Nyquist page per design and the interface and margins table get the tune results as
    stored; neither the sampled loop nor python-control's margins are recomputed."""
    import control

    import mmtool.reports.pdf as pdf
    import mmtool.tuning.margins as margins

    def boom(*a, **kw):
        raise AssertionError("the report must not recompute the margins")

    for mod, name in ((margins, "loop_margins"), (margins, "sampled_loop"), (control, "stability_margins"),
                      (control, "disk_margins")):
        monkeypatch.setattr(mod, name, boom)
    seen: dict[str, list] = {"nyquist": [], "table": []}
    for name, key in (("margins_nyquist", "nyquist"), ("interface_table", "table")):
        real = getattr(pdf, name)
        monkeypatch.setattr(pdf, name, lambda t, *a, _real=real, _key=key, **kw: (seen[_key].append(t),
                                                                                   _real(t, *a, **kw))[1])
    data, r = render_report(tunes=margin_tunes)
    assert pdf_pages(data) == r.pages == 8
    assert [t for t in r.titles if t.endswith("margins")] == ["tuning x: unified (hinf) margins",
                                                              "tuning x: rb (hinf) margins"]
    assert [t["arch"] for t in seen["nyquist"]] == ["unified", "rb"]
    for got, stored in zip(seen["nyquist"], margin_tunes):
        assert got["curves"]["loops"] == stored["curves"]["loops"] and got["margins"] == stored["margins"]
        assert got["robot"] == stored["robot"]
    assert set(seen["nyquist"][0]["curves"]["loops"]) == {"macro", "micro"}
    assert set(seen["nyquist"][1]["curves"]["loops"]) == {"macro"}  # rb holds the micro
    assert len(seen["table"]) == 1 and [t["margins"] for t in seen["table"][0]] == [
        t["margins"] for t in margin_tunes]
    assert not any("margins" in m or "curves" in m for m in r.missing)


def test_title_page_has_the_interface_and_smallest_delay_margin(margin_tunes):
    from mmtool.reports.pdf import _title_lines

    lines = _title_lines(None, None, margin_tunes, None, {}, [])
    uni = next(line for line in lines if line.startswith("unified"))
    m = margin_tunes[0]["margins"]
    assert (f"robot 8 ms / 2 ms, delay margins macro {m['macro']['delay_s'] * 1e3:.3g} ms (required 8 ms), "
            f"micro {m['micro']['delay_s'] * 1e3:.3g} ms (required 1 ms)") in uni


def test_tune_without_margins_is_named_on_the_title_page(inputs, margin_tunes):
    """An older tune file (no interface, no margins) and one with margins but no loop curves: the
    report still builds, with the same pages, and says what is missing."""
    no_loops = dict(margin_tunes[1], curves={k: v for k, v in margin_tunes[1]["curves"].items() if k != "loops"})
    data, r = render_report(tunes=[inputs["tunes"][0], no_loops])
    assert r.pages == pdf_pages(data) == 8 and "tuning x: unified (hinf) margins" in r.titles
    old = [m for m in r.missing if "robot interface and margins of the" in m]
    assert len(old) == 1 and "unified" in old[0] and "rerun mmtool tune" in old[0]
    part = [m for m in r.missing if "curves.loops" in m]
    assert len(part) == 1 and "rb" in part[0] and "margins only" in part[0]


def test_all_axes_tune_files_get_a_margins_page_per_axis(tmp_path):
    """A --axis all tune file: one Nyquist page per axis, every axis in the table."""
    from mmtool.contract import write_tune
    from mmtool.reports.pdf import load_report_inputs

    res = {ax: _with_margins(_tune("rb", 13.0, axis=ax)) for ax in ("x", "y")}
    write_tune(tmp_path / "rb_all.json", res, arch="rb", method="hinf", all_axes=True)
    write_json(tmp_path / "uni.json", _with_margins(_tune("unified", 100.0)))
    inp = load_report_inputs(tunes=[tmp_path / "rb_all.json", tmp_path / "uni.json"])
    data, r = render_report(tunes=inp["tunes"])
    assert [t for t in r.titles if t.endswith("margins")] == [
        "tuning x: unified (hinf) margins", "tuning x: rb (hinf) margins", "tuning y: rb (hinf) margins"]
    # title + (weights, Bode, steps) per axis + 3 margins pages + gains table + interface table
    assert r.pages == pdf_pages(data) == 1 + 6 + 3 + 2
    assert not any("margins" in m for m in r.missing)


def test_tune_without_curves_is_named_on_the_title_page(inputs):
    old = [{k: v for k, v in t.items() if k != "curves"} for t in inputs["tunes"]]
    _, r = render_report(tunes=old)
    assert "tuning x: force Bode" in r.titles
    note = [m for m in r.missing if "curves of the" in m]
    assert len(note) == 2 and "rerun mmtool tune" in note[0] and "unified" in note[0]


def test_cli_report(inputs, tmp_path):
    plant = tmp_path / "plant.json"
    save_plant(plant, inputs["plant"])
    tunes = []
    for t in inputs["tunes"]:
        p = tmp_path / f"tune_{t['arch']}.json"
        write_json(p, t)
        tunes += ["--tune", str(p)]
    res = runner.invoke(app, ["report", "--plant", str(plant), *tunes, "-o", str(tmp_path / "r.pdf"), "-q"])
    assert res.exit_code == 0, res.output
    assert "8 pages" in res.output and "not provided: identification results" in res.output
    assert (tmp_path / "r.pdf").read_bytes().startswith(b"%PDF")


@pytest.mark.parametrize("args, code, message", [
    ([], 2, "nothing to report"),
    (["--plant", "PLANT"], 2, "ending in .pdf"),
    (["--tune", "BADTUNE"], 1, "not a tune result"),
    (["--identify", "BADTUNE"], 1, "not an identification results file"),
    (["--experiments", "BADTUNE"], 1, "not an experiments file"),
    (["--plant", "NOFILE"], 1, "not found"),
], ids=["no-inputs", "not-pdf", "bad-tune", "bad-identify", "bad-experiments", "missing-plant"])
def test_cli_report_errors(tmp_path, args, code, message):
    plant = tmp_path / "plant.json"
    save_plant(plant, default_plant())
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"something": 1}))
    args = [{"PLANT": str(plant), "BADTUNE": str(bad), "NOFILE": str(tmp_path / "no.json")}.get(a, a) for a in args]
    out = str(tmp_path / ("r.txt" if message == "ending in .pdf" else "r.pdf"))
    res = runner.invoke(app, ["report", *args, "-o", out])
    assert res.exit_code == code, res.output
    assert message in res.output
    assert "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def experiments() -> dict:
    """Short collision and trajectory experiments (unified and rb) as their JSON document."""
    from mmtool.emulator.experiments.collision import collision_experiment
    from mmtool.emulator.experiments.trajectory import trajectory_experiment

    ax = default_plant().axis("x")
    res: dict = {}
    for arch, g in GAINS.items():
        res.setdefault("collision_inside", {})[arch] = collision_experiment(ax, arch, g, runs=1, duration=0.6)
        res.setdefault("trajectory", {})[arch] = trajectory_experiment(ax, arch, g, runs=1, cycles=1, hold=0.3)
    return {"axis": "x", "results": {k: {a: r.to_dict() for a, r in per.items()} for k, per in res.items()}}


def _no_emulator(monkeypatch):
    from mmtool.emulator.plant import AxisEmulator

    def boom(*a, **kw):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(AxisEmulator, "run", boom)


def test_experiment_time_series_are_the_stored_traces(experiments, monkeypatch):
    from mmtool.reports.pdf import experiment_traces

    _no_emulator(monkeypatch)
    traces, notes = experiment_traces(experiments)
    assert notes == [] and set(traces) == {"collision_inside", "trajectory"}
    for key, trs in traces.items():
        assert [tr.arch for tr in trs] == ["unified", "rb"]
        for tr in trs:
            stored = experiments["results"][key][tr.arch]["trace"]
            assert tr.t.tolist() == stored["t"] and tr.F.tolist() == stored["F"]
            assert tr.F_des.tolist() == stored["F_des"]
            assert tr.xp is None if tr.arch == "rb" else tr.xp.tolist() == stored["xp"]
    data, r = render_report(experiments=experiments)  # no plant needed for the experiments pages
    assert "experiments: time series" in r.titles and pdf_pages(data) == r.pages


def test_experiments_without_traces_are_named_not_simulated(experiments, monkeypatch):
    _no_emulator(monkeypatch)
    old = json.loads(json.dumps(experiments))
    for per in old["results"].values():
        for d in per.values():
            d.pop("trace")
    _, r = render_report(plant=default_plant(), experiments=old)
    assert "experiments: time series" not in r.titles and "experiments: runs" in r.titles
    note = next(m for m in r.missing if "no time series" in m)
    assert "collision_inside unified" in note and "trajectory rb" in note and "rerun mmtool experiment" in note


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> dict:
    """The results JSON of a small emulated manifest (tests/manifest_fixtures.py), as read back."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from manifest_fixtures import make_setup

    from mmtool.contract import read_identify_results, write_identify_results
    from mmtool.sysid.manifest import identify_manifest

    root = tmp_path_factory.mktemp("ident")
    make_setup(root)
    write_identify_results(root / "identify.json", identify_manifest(root / "manifest.toml"))
    return read_identify_results(root / "identify.json")


def test_identification_pages_are_drawn_from_the_stored_traces(identified, monkeypatch):
    """No recording is read, no model simulated, no FRF estimated: the report draws what is stored."""
    import mmtool.io
    import mmtool.sysid.frf
    from mmtool.sysid.ident_result import IdentResult

    def boom(*a, **k):
        raise AssertionError("the report re-derived what the identification stored")

    monkeypatch.setattr(mmtool.io, "load_signals", boom)
    monkeypatch.setattr(IdentResult, "simulate", boom)
    monkeypatch.setattr(mmtool.sysid.frf, "frf", boom)
    monkeypatch.setattr("mmtool.sysid.simulate.lsim_ct", boom)
    data, r = render_report(identify=identified)
    assert "identification x: time series" in r.titles and "identification x: Bode" in r.titles
    assert "identification x: residuals" in r.titles
    assert not any(NO_TRACES in m for m in r.missing) and pdf_pages(data) == r.pages


def test_residual_figure_draws_the_stored_residual_tests(identified):
    """One row (autocorrelation, cross-correlation) per dynamic group, from ``result.residuals``;
    results without them get a note, not a computation."""
    from mmtool.reports.figures import identification_residuals
    from mmtool.reports.pdf import identification_traces

    traces, _ = identification_traces(identified)
    trs = traces["x"]
    fig = identification_residuals(trs, identified)
    assert len(fig.axes) == 2 * len(trs)
    first = next(ds for ds in identified["datasets"] if ds["id"] == trs[0].stored.dataset)
    stored = first["result"]["residuals"]
    line = fig.axes[0].collections[0]  # the autocorrelation stems, as stored
    assert [float(s[1][1]) for s in line.get_segments()] == stored["auto"]
    old = {**identified, "datasets": [{**ds, "result": {k: v for k, v in ds["result"].items() if k != "residuals"}}
                                      for ds in identified["datasets"]]}
    fig = identification_residuals(trs, old)
    assert len(fig.axes) == 1 and "no residual tests" in fig.axes[0].texts[0].get_text()


def test_results_without_traces_get_a_note_not_computation(identified, monkeypatch):
    import mmtool.io
    from mmtool.sysid.ident_result import IdentResult

    def boom(*a, **k):
        raise AssertionError("computed instead of noting the missing traces")

    monkeypatch.setattr(mmtool.io, "load_signals", boom)
    monkeypatch.setattr(IdentResult, "simulate", boom)
    old = {k: v for k, v in identified.items() if k != "report_traces"}
    _, r = render_report(identify=old)
    assert NO_TRACES in r.missing
    assert not any("time series" in t or "Bode" in t for t in r.titles)
    assert "identification: parameter table" in r.titles
