"""The file contract (``mmtool.contract``, ``docs/contract.md`` section 4): every file an
mmtool command writes is accepted by every command that reads that kind of file -- designs
with an infinite damper (a zero force gain, JSON ``null``) included -- and the readers refuse
a malformed file in one line naming the file and the key.

The files of ``mmtool run`` are checked the same way in ``tests/test_cli_run.py`` (it runs the
pipeline once anyway).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))
from manifest_fixtures import make_setup  # noqa: E402

from mmtool.cli import app  # noqa: E402
from mmtool.contract import (load_plant, read_experiments, read_gains, read_identify_fit,  # noqa: E402
                             read_identify_results, read_tune, save_plant, tune_document, write_tune)
from mmtool.emulator.experiments.common import DEFAULT_CONFIG  # noqa: E402
from mmtool.errors import DataError, OptionError  # noqa: E402
from mmtool.models import Plant, default_plant  # noqa: E402
from mmtool.tuning.analysis import analyse, tune_curves  # noqa: E402
from mmtool.tuning.weights import paper_weights  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data" / "default"
runner = CliRunner()

#: unified with the macro force path switched off: c_F_M = inf (JSON null), u_M = 0
UNIFIED_NO_MACRO = {"c_F_M": math.inf, "c_F_mu": 579.0, "k_x": 0.3715, "c_x": -0.9664, "T_filter": 0.00862}
RB = {"c_F": 2400.0}

#: keys of an experiments JSON, whichever command wrote it
EXPERIMENT_KEYS = ["experiment", "plant", "axis", "seed", "runs", "quick", "config", "gains_files",
                   "results", "table"]


def ok(*args) -> str:
    r = runner.invoke(app, ["-q", *map(str, args)])
    assert r.exit_code == 0, r.output
    assert "Traceback" not in r.output
    return r.output


def _tune_doc(plant: Plant, arch: str, gains: dict, wco_hz: float = 30.0) -> dict:
    """A tune result of given gains (the keys of ``mmtool tune --json``), without tuning."""
    ws = paper_weights().with_wco(2 * math.pi * wco_hz)
    an = analyse(plant.axis("x"), arch, gains, ws)
    return {"arch": arch, "axis": "x", "method": "hinf", "gains": dict(gains), "gamma": an.gamma,
            "wco_F_hz": wco_hz, "bandwidth_hz": an.bandwidth_hz, "stable": an.stable, "weights": ws.to_dict(),
            "peak_db": an.peak_db, "binding": list(an.binding), "channel_norms": an.channel_norms,
            "curves": tune_curves(plant.axis("x"), arch, gains, ws, bandwidth_hz=an.bandwidth_hz)}


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict[str, Path]:
    """Every kind of file, written by the commands (and one tune JSON by the library writer)."""
    d = tmp_path_factory.mktemp("contract")
    rec = d / "rec"
    manifest = make_setup(rec, expects="")
    f = {k: d / f"{k}.json" for k in ("plant", "identify", "fit_lowpass2", "fit_flexure", "fit_stiffness",
                                       "tune_rb", "tune_lf_all", "tune_unified", "experiments", "gains_rb")}
    ok("identify", manifest, "--json", f["plant"], "--report-json", f["identify"])
    ok("identify", "lowpass2", rec / "x/macro_p01.csv.gz", "--input", "u", "--output", "v", "--time", "t",
       "--json", f["fit_lowpass2"])
    ok("identify", "flexure", rec / "x/flexure_low.csv", "--input", "xa", "--output", "xp", "--time", "t",
       "--k-env", "40000", "--json", f["fit_flexure"])
    ok("identify", "stiffness", rec / "x/env_p01.csv", "--force", "F", "--position", "x",
       "--json", f["fit_stiffness"])
    ok("emulate", "identification", f["plant"], "--out", d / "emu", "--positions", "1")
    f["truth"] = d / "emu" / "truth.json"
    ok("tune", f["plant"], "--arch", "rb", "--starts", "1", "--tol", "0.25", "--json", f["tune_rb"])
    ok("tune", f["plant"], "--arch", "lf", "--method", "manual", "--axis", "all", "--json", f["tune_lf_all"])
    plant = load_plant(f["plant"])
    write_tune(f["tune_unified"], {"x": _tune_doc(plant, "unified", UNIFIED_NO_MACRO)}, arch="unified",
               method="hinf")
    f["gains_rb"].write_text(json.dumps({"arch": "rb", "gains": RB}))  # hand-written, no axis
    ok("experiment", "collision", f["plant"], f["tune_unified"], f["tune_lf_all"], f["tune_rb"],
       "--json", f["experiments"], "--quick", "--runs", "1")
    return f


# --------------------------------------------------------------------------- plant JSON

@pytest.mark.parametrize("which", ["plant", "truth", "shipped source_plant", "shipped truth"])
def test_every_plant_file_is_read_by_every_plant_reader(made, which, tmp_path):
    """plant.json of identify MANIFEST, truth.json of emulate, the shipped data: tune, experiment,
    emulate identification and report all take them."""
    path = {"plant": made["plant"], "truth": made["truth"], "shipped source_plant": DATA / "source_plant.json",
            "shipped truth": DATA / "truth.json"}[which]
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    assert "x" in load_plant(path).axes
    ok("tune", path, "--arch", "rb", "--starts", "1", "--tol", "0.5", "--json", tmp_path / "t.json")
    assert read_tune(tmp_path / "t.json").results["x"]["arch"] == "rb"
    ok("emulate", "identification", path, "--out", tmp_path / "emu", "--positions", "1", "--axes", "x")
    ok("experiment", "collision", path, made["gains_rb"], "--json", tmp_path / "e.json", "--quick", "--runs", "1")
    assert read_experiments(tmp_path / "e.json")["results"]["collision_inside"]["rb"]["settings"]["gains"] == RB
    ok("report", "--plant", path, "-o", tmp_path / "r.pdf")


def test_save_plant_round_trip(tmp_path):
    p = default_plant()
    save_plant(tmp_path / "p.json", p)
    assert load_plant(tmp_path / "p.json").to_dict() == p.to_dict()


# --------------------------------------------------------------------------- identify JSON

def test_identify_files(made):
    for model in ("lowpass2", "flexure", "stiffness"):
        d = read_identify_fit(made[f"fit_{model}"])
        assert d["model"] == model and d["params"] and d["data"] and "notes" in d
    assert "frf_check" in read_identify_fit(made["fit_lowpass2"])
    ident = read_identify_results(made["identify"])
    assert len(ident["datasets"]) == 9
    # the plant inside the results is the plant file, and readable as one
    assert Plant.from_dict(ident["plant"]).to_dict() == load_plant(made["plant"]).to_dict()


# --------------------------------------------------------------------------- tune and gains

def test_tune_files_one_axis_all_axes_and_infinite_damper(made):
    raw = json.loads(made["tune_unified"].read_text())
    assert raw["gains"]["c_F_M"] is None  # inf is written as null ...
    assert read_tune(made["tune_unified"]).results["x"]["gains"]["c_F_M"] == math.inf  # ... read back as inf
    assert read_gains(made["tune_unified"]).gains["x"]["c_F_M"] == math.inf
    rb, lf = read_tune(made["tune_rb"]), read_tune(made["tune_lf_all"])
    assert (rb.arch, rb.axes_form, list(rb.results)) == ("rb", False, ["x"])
    assert (lf.arch, lf.method, lf.axes_form, list(lf.results)) == ("lf", "manual", True, ["x"])
    assert lf.results["x"]["axis"] == "x" and "weights" in lf.results["x"]
    assert read_gains(made["tune_lf_all"]).gains["x"] == lf.results["x"]["gains"]
    assert read_gains(made["gains_rb"]).for_axes(["x", "z"]) == {"x": RB, "z": RB}


def test_tune_curves_are_read_back(made, tmp_path):
    rb, lf, uni = (read_tune(made[k]) for k in ("tune_rb", "tune_lf_all", "tune_unified"))
    assert set(rb.results["x"]["curves"]["channels"]) == {"e_F"}
    assert set(lf.results["x"]["curves"]["channels"]) == {"e_F", "x_err", "u_a"}
    c = uni.results["x"]["curves"]  # the library writer's (an infinite damper's design)
    assert len(c["f_hz"]) == len(c["channels"]["x_err"]["bound"]) and c["step"]["F_step"] == 20.0
    raw = json.loads(made["tune_rb"].read_text())
    old = {k: v for k, v in raw.items() if k != "curves"}  # an older mmtool's file: still accepted
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert "curves" not in read_tune(tmp_path / "old.json").results["x"]


def test_tune_interface_and_margins_are_read_back(made, tmp_path):
    rb, lf = read_tune(made["tune_rb"]).results["x"], read_tune(made["tune_lf_all"]).results["x"]
    for r in (rb, lf):
        assert {"period_s", "delay_s", "declared", "source", "controller_rate_hz"} <= set(r["robot"])
        assert isinstance(r["interface_model"]["sampled"], bool) and isinstance(r["margins_stable"], bool)
    assert set(rb["margins"]) == set(rb["curves"]["loops"]) == {"macro"}  # rb holds the micro
    assert set(lf["margins"]) == set(lf["curves"]["loops"]) == {"macro", "micro"}
    assert lf["min_delay_margin_micro_s"] == 1.0 / lf["robot"]["controller_rate_hz"]  # one controller period
    assert "min_delay_margin_micro_s" not in rb
    assert set(lf["margins"]["micro"]) == {"gain_db", "phase_deg", "delay_s", "disk_alpha", "disk_gain_db",
                                           "disk_phase_deg", "disk_hz", "crossover_hz", "phase_crossover_hz"}
    for t in (lf, rb):  # certified in every contact state (docs/tuning.md section 10)
        assert t["contact_states"][0]["label"] == "free air" and t["stable_all_states"] is True
        assert t["stable_k_env_range"][0][0] == 0.0
    loop = lf["curves"]["loops"]["micro"]
    assert len(loop["f_hz"]) == len(loop["re"]) == len(loop["im"]) > 2
    raw = json.loads(made["tune_rb"].read_text())
    old = {k: v for k, v in raw.items() if k not in ("robot", "interface_model", "margins", "margins_stable",
                                                     "margins_spectral_radius", "min_delay_margin_s",
                                                     "min_delay_margin_micro_s")}
    old["curves"] = {k: v for k, v in old["curves"].items() if k != "loops"}  # an older mmtool's file
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert "margins" not in read_tune(tmp_path / "old.json").results["x"]


@pytest.mark.parametrize("change,match", [
    (lambda d: d["curves"]["loops"]["macro"]["im"].pop(), r"curves\.loops\.macro\.im: has \d+ values, expected"),
    (lambda d: d["curves"]["loops"]["macro"].pop("re"), r"curves\.loops\.macro: missing key\(s\) re"),
    (lambda d: d["curves"]["loops"].update(other=d["curves"]["loops"]["macro"]),
     r"curves\.loops: unknown loop 'other'; use macro, micro"),
    (lambda d: d["curves"]["loops"]["macro"].__setitem__("f_hz", [1.0]), r"loops\.macro\.f_hz: needs at least 2"),
    (lambda d: d["curves"].__setitem__("loops", []), r"curves\.loops: must be an object;"),
    (lambda d: d["margins"]["macro"].__setitem__("gain_db", "big"), r"margins\.macro\.gain_db: must be a number or null"),
    (lambda d: d["margins"]["macro"].__setitem__("delay_s", True), r"margins\.macro\.delay_s: must be a number"),
    (lambda d: d["margins"].__setitem__("macro", 1.0), r"margins\.macro: must be an object"),
    (lambda d: d["margins"].update(u_M={}), r"margins: unknown loop 'u_M'"),
    (lambda d: d["robot"].pop("period_s"), r"robot: missing key\(s\) period_s"),
    (lambda d: d["robot"].__setitem__("delay_s", None), r"robot\.delay_s: must be a number, got None"),
    (lambda d: d["robot"].__setitem__("declared", "yes"), r"robot\.declared: must be true or false"),
    (lambda d: d["interface_model"].pop("sampled"), r"interface_model: missing key\(s\) sampled"),
    (lambda d: d["interface_model"].__setitem__("pade_order", {"macro": "one"}),
     r"interface_model\.pade_order\.macro: must be a number"),
    (lambda d: d.__setitem__("margins_stable", None), r"margins_stable: must be true or false"),
    (lambda d: d.__setitem__("min_delay_margin_s", "8 ms"), r"min_delay_margin_s: must be a number or null"),
    (lambda d: d.__setitem__("min_delay_margin_micro_s", [0.001]), r"min_delay_margin_micro_s: must be a number"),
], ids=["short-loop", "loop-without-re", "unknown-loop", "one-frequency", "loops-not-object", "margin-not-number",
        "margin-bool", "margins-loop-not-object", "margins-unknown-loop", "robot-no-period", "robot-null-delay",
        "declared-not-bool", "model-no-sampled", "pade-order", "stable-null", "required-text",
        "required-micro-list"])
def test_read_tune_refuses_malformed_interface_and_margins(made, tmp_path, change, match):
    d = json.loads(made["tune_rb"].read_text())
    change(d)
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    with pytest.raises(DataError, match=match) as e:
        read_tune(p)
    assert str(e.value).startswith(str(p)) and "\n" not in str(e.value) and "rerun mmtool tune" in str(e.value)


def test_read_tune_names_the_axis_of_a_malformed_margin(made, tmp_path):
    d = json.loads(made["tune_lf_all"].read_text())
    d["axes"]["x"]["margins"]["micro"]["phase_deg"] = [1.0]
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    with pytest.raises(DataError, match=r"t\.json: axes\.x\.margins\.micro\.phase_deg: must be a number or null"):
        read_tune(p)


@pytest.mark.parametrize("change,match", [
    (lambda c: c.pop("step"), r"curves: missing key\(s\) step"),
    (lambda c: c["F"]["mag"].pop(), r"curves\.F\.mag: has 399 values, expected 400"),
    (lambda c: c["channels"].update(p_F=c["channels"]["e_F"]), "unknown channel 'p_F'"),
    (lambda c: c["step"]["xp"].__setitem__(0, "x"), r"curves\.step\.xp: must be a list of numbers"),
    (lambda c: c.__setitem__("f_hz", [1.0]), "needs at least 2 frequencies"),
], ids=["no-step", "short-mag", "unknown-channel", "not-a-number", "one-frequency"])
def test_read_tune_refuses_malformed_curves(made, tmp_path, change, match):
    d = json.loads(made["tune_rb"].read_text())
    change(d["curves"])
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    with pytest.raises(DataError, match=match) as e:
        read_tune(p)
    assert str(e.value).startswith(str(p)) and "\n" not in str(e.value) and "rerun mmtool tune" in str(e.value)


def test_writer_refuses_what_the_readers_refuse(tmp_path):
    doc = {"arch": "rb", "axis": "x", "gains": {"c_F": 0.0}}
    with pytest.raises(OptionError, match="damping 'c_F' = 0 is not allowed"):
        write_tune(tmp_path / "t.json", {"x": doc}, arch="rb", method="hinf")
    assert not (tmp_path / "t.json").exists()
    both = tune_document({"x": {**doc, "gains": RB}, "z": {**doc, "gains": RB}}, arch="rb", method="hinf")
    assert set(both) == {"arch", "method", "axes"} and set(both["axes"]) == {"x", "z"}
    one = tune_document({"x": {**doc, "gains": RB}}, arch="rb", method="hinf", all_axes=True)
    assert list(one["axes"]) == ["x"]


# moved from tests/test_experiments.py (emulator.experiments.gains_file.load_gains_file -> contract.read_gains)
@pytest.mark.parametrize("doc,expected", [
    ({"arch": "rb", "axis": "x", "gains": {"c_F": 2.0}}, ("rb", {"x": {"c_F": 2.0}})),
    ({"arch": "rb", "gains": {"c_F": 2.0}}, ("rb", {"*": {"c_F": 2.0}})),
    ({"arch": "rb", "axes": {"x": {"gains": {"c_F": 2.0}}, "z": {"gains": {"c_F": 3.0}}}},
     ("rb", {"x": {"c_F": 2.0}, "z": {"c_F": 3.0}})),
    ({"arch": "rb", "gains": {"c_F": None}}, ("rb", {"*": {"c_F": math.inf}})),
], ids=["tune-json", "hand-written", "tune-all-axes", "infinite-damper"])
def test_read_gains_forms(tmp_path, doc, expected):
    p = tmp_path / "g.json"
    p.write_text(json.dumps(doc))
    g = read_gains(p)
    assert (g.arch, g.gains) == expected


@pytest.mark.parametrize("doc,match", [
    ({"arch": "rb", "gains": {"cF": 2.0}}, r"g\.json \(gains\): rb gains miss key 'c_F'"),
    ({"arch": "mpc", "gains": {}}, "key 'arch' must be one of"),
    ({"arch": "rb"}, "missing key 'gains'"),
    ([1, 2], "expected a JSON object"),
    ({"arch": "rb", "gains": {"c_F": 0}}, r"g\.json \(gains\): rb damping 'c_F' = 0 is not allowed"),
    ({"arch": "lf", "axes": {"x": {"gains": {"c_F": 1.0, "k_p": 1.0, "k_d": None, "T_filter": 0.01}}}},
     r"g\.json \(axes\.x\.gains\): lf gain 'k_d' must be a number, got None"),
], ids=["wrong-key", "bad-arch", "no-gains", "not-object", "zero-damping", "null-not-a-damping"])
def test_read_gains_errors(tmp_path, doc, match):
    p = tmp_path / "g.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=match) as e:
        read_gains(p)
    assert "\n" not in str(e.value)


# --------------------------------------------------------------------------- experiments JSON

def test_experiments_file(made):
    raw = json.loads(made["experiments"].read_text())
    assert list(raw) == EXPERIMENT_KEYS
    assert raw["config"] == json.loads(json.dumps({**DEFAULT_CONFIG.to_dict(), "macro_v_max": None}))
    unified = raw["results"]["collision_inside"]["unified"]["settings"]
    assert unified["gains"]["c_F_M"] is None and unified["config"]["macro_v_max"] is None
    d = read_experiments(made["experiments"])
    assert d["config"] == {**DEFAULT_CONFIG.to_dict(), "macro_v_max": math.inf}  # null -> inf
    s = d["results"]["collision_inside"]["unified"]["settings"]
    assert s["gains"]["c_F_M"] == math.inf and s["config"]["macro_v_max"] == math.inf
    assert set(d["results"]["collision_inside"]) == {"unified", "lf", "rb"}


@pytest.mark.parametrize("change,match", [
    (lambda d: d.pop("results"), "not an experiments file"),
    (lambda d: d["results"].update(collision_inside=[]), "results.collision_inside must be an object"),
    (lambda d: d["results"]["collision_inside"]["rb"]["settings"]["gains"].update(c_F=0),
     r"\(results\.collision_inside\.rb\.settings\.gains\): rb damping 'c_F' = 0"),
    (lambda d: d.update(config=3), "key 'config' must be an object"),
], ids=["no-results", "not-an-object", "zero-damping", "bad-config"])
def test_read_experiments_errors(made, tmp_path, change, match):
    d = json.loads(made["experiments"].read_text())
    change(d)
    p = tmp_path / "e.json"
    p.write_text(json.dumps(d))
    with pytest.raises(DataError, match=match) as e:
        read_experiments(p)
    assert str(e.value).startswith(str(p)) and "\n" not in str(e.value)


@pytest.mark.parametrize("name,doc,reader,match", [
    ("i.json", {"datasets": [], "plant": {"axes": {}}}, read_identify_results, r"i\.json: plant: 'axes' must be"),
    ("i.json", {"datasets": 3}, read_identify_results, "key 'datasets' must be a list"),
    ("i.json", {"datasets": [], "report_traces": 3}, read_identify_results, "key 'report_traces' must be a list"),
    ("i.json", {"datasets": [], "report_traces": [{"dataset": "a"}]}, read_identify_results,
     r"i\.json: report_traces\[0\]: key 'axis' missing; rerun mmtool identify"),
    ("f.json", {"model": "lowpass2"}, read_identify_fit, "no 'params' key"),
    ("t.json", {"arch": "rb", "axis": "x", "gains": RB}, read_tune, "needs 'gains' and 'weights'"),
], ids=["identify-bad-plant", "identify-datasets", "identify-traces-not-list", "identify-trace-key",
       "fit-no-params", "tune-no-weights"])
def test_other_readers_refuse_in_one_line(tmp_path, name, doc, reader, match):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=match) as e:
        reader(p)
    assert str(e.value).startswith(str(p)) and "\n" not in str(e.value)


# --------------------------------------------------------------------------- report inputs

def test_report_reads_every_input(made, tmp_path):
    out = ok("report", "--plant", made["plant"], "--identify", made["identify"], "--tune", made["tune_unified"],
             "--tune", made["tune_lf_all"], "--tune", made["tune_rb"], "--experiments", made["experiments"],
             "-o", tmp_path / "r.pdf")
    assert "not provided: tune" not in out and "stores no time series" not in out
    assert (tmp_path / "r.pdf").read_bytes().startswith(b"%PDF-")
