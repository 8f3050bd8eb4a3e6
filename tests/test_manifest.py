"""Manifest -> per-dataset fits -> aggregated plant (mmtool.sysid.manifest)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from manifest_fixtures import FLEX, K_ENV, LOCS, MACRO, MICRO, make_setup  # noqa: E402

from mmtool.errors import DataError, OptionError, PlantError  # noqa: E402
from mmtool.models import Plant  # noqa: E402
from mmtool.sysid.ident_result import IdentResult, Parameter  # noqa: E402
from mmtool.sysid.manifest import (aggregate_results, evaluate_checks, identify_manifest,  # noqa: E402
                                   read_manifest)
from mmtool.sysid.metrics import FitMetrics  # noqa: E402


@pytest.fixture(scope="module")
def setup_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("setup")
    make_setup(root)
    return root


@pytest.fixture(scope="module")
def result(setup_dir):
    calls = []
    res = identify_manifest(setup_dir / "manifest.toml", progress=lambda s, d, t: calls.append((s, d, t)))
    return res, calls


# ---------------------------------------------------------------- end to end

def test_recovers_known_parameters(result):
    res, _ = result
    g = res.group("x", "macro")
    assert g.n == 3
    assert g.mean("fc_hz") == pytest.approx(np.mean([m.fc_hz for m in MACRO]), rel=2e-3)
    assert g.mean("K") == pytest.approx(1.25, rel=2e-3)
    assert g.params["zeta"].mean == 1.0
    # std over positions equals the sample std of the per-dataset estimates
    per = [res.results[f"x_macro_p0{i}"].value("fc_hz") for i in (1, 2, 3)]
    assert g.std("fc_hz") == pytest.approx(np.std(per, ddof=1), rel=1e-12)
    assert g.std("fc_hz") == pytest.approx(0.02, rel=0.1)
    mic = res.group("x", "micro_active")
    assert mic.mean("fc_hz") == pytest.approx(MICRO.fc_hz, rel=2e-3)
    assert mic.mean("zeta") == pytest.approx(0.45, rel=5e-3)
    assert mic.metrics["fit_percent"].mean > 95
    for v, f in FLEX.items():
        fg = res.group("x", "flexure", v)
        # k_env comes from x_env_p01's fit (noise on F): m, c, k within a few per cent
        assert fg.mean("k") == pytest.approx(f.k, rel=0.03)
        assert fg.mean("m") == pytest.approx(f.m, rel=0.03)
    env = res.group("x", "env")
    assert env.mean("k_env") == pytest.approx(np.mean(K_ENV), rel=0.01)


def test_k_env_from_resolution(result):
    res, _ = result
    ref = res.results["x_env_p01"]
    for v in FLEX:
        assert res.results[f"x_flexure_{v}"].k_env == ref.value("k_env")


def test_plant_contract_and_extras(result):
    res, _ = result
    p = res.plant
    d = p.to_dict()
    ax = d["axes"]["x"]
    assert set(ax["macro"]) == {"K", "zeta", "fc_hz"} and set(ax["flexure"]) == {"m", "c", "k"}
    assert ax["env"]["k_env"] == res.results["x_env_p01"].value("k_env")  # k_env_from: working location
    assert ax["flexure"] == ax["flexure_variants"]["low"]  # default_flexure
    assert set(ax["flexure_variants"]) == {"low", "high"}
    assert len(ax["macro_variants"]) == 3 and ax["macro_locations"] == LOCS
    assert ax["macro_variants"][1]["fc_hz"] == pytest.approx(res.results["x_macro_p02"].value("fc_hz"))
    assert set(ax["std"]) == {"macro", "micro_active", "flexure", "flexure_variants", "env"}
    assert ax["std"]["macro"]["fc_hz"] == pytest.approx(res.group("x", "macro").std("fc_hz"))
    # single dataset per flexure variant: the estimator's standard error
    assert ax["std"]["flexure"]["k"] == res.results["x_flexure_low"].std("k")
    assert [e["location"] for e in ax["env_map"]] == LOCS[:2]
    assert ax["env_map"][1]["k_env"] == res.results["x_env_p02"].value("k_env")
    again = Plant.from_dict(d)
    assert again.axis("x").macro.fc_hz == pytest.approx(p.axis("x").macro.fc_hz)


def test_checks(result):
    res, _ = result
    outcomes = {(c.expect.role, c.expect.param): c for c in res.checks}
    assert outcomes[("macro", "fc_hz")].passed
    assert outcomes[("flexure", "k")].passed and outcomes[("flexure", "k")].expect.variant == "high"
    bad = outcomes[("micro_active", "zeta")]
    assert not bad.passed and bad.actual == pytest.approx(0.45, rel=5e-3)
    assert res.failed_checks == (bad,)
    assert bad.describe().startswith("FAIL x/micro_active zeta = 0.4") and "expected 0.9 (abs_tol 0.05" in bad.describe()


def test_progress_and_order(result):
    res, calls = result
    assert calls[0] == ("identify datasets", 0, 9) and calls[-1] == ("identify datasets", 9, 9)
    assert list(res.results) == [d.id for d in res.manifest.datasets]


def test_to_dict_is_json(result, tmp_path):
    from mmtool.io import read_json, write_json

    res, _ = result
    write_json(tmp_path / "r.json", res)
    d = read_json(tmp_path / "r.json")
    assert d["checks_failed"] == 1 and len(d["datasets"]) == 9
    assert d["datasets"][0]["result"]["model"] == "lowpass2"


def test_report_traces_one_per_dynamic_group(result, setup_dir, tmp_path):
    """The first dataset of each (axis, role, variant) of lowpass2/flexure stores what the report
    draws: a min/max envelope of its time series, a full-rate zoom, the FRF band, the group's models."""
    from mmtool.contract import ReportTrace, read_identify_results, write_identify_results
    from mmtool.io import load_signals
    from mmtool.sysid.report_trace import N_BUCKETS

    res, _ = result
    groups = {}
    for d in res.manifest.datasets:
        if d.model != "stiffness":
            groups.setdefault(d.group, []).append(d.id)
    assert [(t.axis, t.role, t.variant) for t in res.traces] == list(groups)
    for tr in res.traces:
        ids = groups[(tr.axis, tr.role, tr.variant)]
        assert tr.dataset == ids[0] and tr.n_datasets == len(ids) and [m[0] for m in tr.models] == ids
        for (_, num, den), i in zip(tr.models, ids):
            n2, d2 = res.results[i].num_den()
            assert np.array_equal(num, n2) and np.array_equal(den, d2)
        assert tr.t.size == tr.y.size == tr.y_sim.size <= 2 * N_BUCKETS
        spec = res.manifest.dataset(tr.dataset)
        y = load_signals(spec.file, columns=[spec.input, spec.output], time=spec.time,
                         rate_hz=spec.rate_hz)[spec.output]
        assert tr.y.min() == pytest.approx(y.min(), rel=1e-5) and tr.y.max() == pytest.approx(y.max(), rel=1e-5)
        assert tr.zoom_t.size == round(0.25 / tr.dt) and np.all(np.diff(tr.zoom_t) > 0)
        lo, hi = tr.f_range_hz
        assert tr.f_hz[1] >= lo * (1 - 1e-5) and tr.f_hz[-2] <= hi * (1 + 1e-5) and np.all((tr.coherence >= 0) & (tr.coherence <= 1))
    write_identify_results(tmp_path / "r.json", res)
    back = read_identify_results(tmp_path / "r.json")["report_traces"]
    assert [ReportTrace.from_dict(b).to_dict() for b in back] == [t.to_dict() for t in res.traces]


def test_jobs_give_identical_results(setup_dir, result):
    res1, _ = result
    res2 = identify_manifest(setup_dir / "manifest.toml", jobs=2)
    assert res2.to_dict() == res1.to_dict()


def test_dataset_error_names_manifest_and_id(setup_dir):
    m = setup_dir / "bad.toml"
    m.write_text('''
[[dataset]]
id = "x_macro_bad"
model = "lowpass2"
axis = "x"
role = "macro"
file = "x/macro_p01.csv.gz"
time = "t"
input = "u"
output = "vv"
''')
    with pytest.raises(DataError, match=r"bad.toml: dataset 'x_macro_bad': .*macro_p01.csv.gz.*"
                                        r"column 'vv' not found \(did you mean 'v'\?\)"):
        identify_manifest(m)


def test_jobs_validation(setup_dir):
    with pytest.raises(OptionError, match=r"jobs \(--jobs\): expected an integer >= 0"):
        identify_manifest(setup_dir / "manifest.toml", jobs=-1)


# ---------------------------------------------------------------- aggregation on fake results

def fake(model, **vals):
    units = {"K": "", "zeta": "", "fc_hz": "Hz", "wc": "rad/s", "m": "kg", "c": "N s/m", "k": "N/m",
             "k_env": "N/m", "F0": "N"}
    params = {k: Parameter(k, v, 0.1 * abs(v), units[k]) for k, v in vals.items()}
    fm = FitMetrics(fit_percent=90.0 + vals.get("K", 0), mse=1e-5, r2=0.99, n_samples=100)
    return IdentResult(model=model, params=params, metrics=fm, per_experiment=(fm,), iterations=3,
                       converged=True, message="", intersample="zoh", offset="estimate")


def test_aggregate_fake_results(setup_dir):
    m = read_manifest(setup_dir / "manifest.toml")
    rs = []
    for d in m.datasets:
        if d.model == "lowpass2":
            i = int(d.id[-1])
            rs.append(fake("lowpass2", K=1.0 + 0.1 * i, zeta=1.0, fc_hz=3.0 + i, wc=2 * np.pi * (3.0 + i)))
        elif d.model == "flexure":
            rs.append(fake("flexure", m=1.8, c=30.0, k=15e3 if d.variant == "low" else 30e3))
        else:
            rs.append(fake("stiffness", k_env=40e3 + 1e3 * int(d.id[-1]), F0=0.0))
    groups = {(g.axis, g.role, g.variant): g for g in aggregate_results(m.datasets, rs)}
    assert list(groups) == [("x", "macro", ""), ("x", "micro_active", ""), ("x", "env", ""),
                            ("x", "flexure", "low"), ("x", "flexure", "high")]
    mac = groups[("x", "macro", "")]
    assert mac.mean("fc_hz") == pytest.approx(5.0) and mac.std("fc_hz") == pytest.approx(1.0)
    assert mac.mean("fit_percent") == pytest.approx(91.2)
    mic = groups[("x", "micro_active", "")]
    assert mic.mean("K") == pytest.approx(1.15) and mic.std("K") == pytest.approx(np.std([1.1, 1.2], ddof=1))
    low = groups[("x", "flexure", "low")]
    assert low.n == 1 and low.std("k") == pytest.approx(1.5e3)  # the estimator's std for one dataset
    checks = evaluate_checks(m.expects, tuple(groups.values()))
    assert [c.passed for c in checks] == [False, True, False]  # fc 5.0 vs 3.22; k 30e3; zeta 1 vs 0.9


# ---------------------------------------------------------------- validation of the manifest

GOOD_DS = '''[[dataset]]
id = "d1"
model = "lowpass2"
axis = "x"
role = "macro"
file = "r.csv"
time = "t"
input = "u"
output = "v"
'''


def _write(tmp_path, text, data=True):
    if data:
        (tmp_path / "r.csv").write_text("t,u,v\n0,0,0\n")
    p = tmp_path / "manifest.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, match", [
    pytest.param("[setup\nname=1", r"invalid TOML", id="toml-syntax"),
    pytest.param("[setup]\nname = 'a'\n", r"no \[\[dataset\]\] tables", id="no-datasets"),
    pytest.param("[setup]\nnmae = 'a'\n" + GOOD_DS, r"\[setup\]: key 'nmae': unknown key \(did you mean 'name'\?\)",
                 id="setup-typo"),
    pytest.param("[setup]\nintersample = 'spline'\n" + GOOD_DS,
                 r"\[setup\]: key 'intersample': unknown value 'spline'; use one of zoh, foh", id="setup-intersample"),
    pytest.param("[setup]\ntruth = 'truth.json'\n" + GOOD_DS, r"key 'truth': file 'truth.json' not found",
                 id="truth-missing"),
    pytest.param(GOOD_DS.replace('output = "v"', 'ouput = "v"'),
                 r"dataset 'd1' \(#1\): key 'ouput': unknown key \(did you mean 'output'\?\)", id="dataset-typo"),
    pytest.param(GOOD_DS.replace('output = "v"\n', ''), r"dataset 'd1' \(#1\): key 'output': missing \(required\)",
                 id="missing-output"),
    pytest.param(GOOD_DS.replace('"lowpass2"', '"lowpass3"'),
                 r"key 'model': unknown value 'lowpass3'; use one of lowpass2, flexure, stiffness", id="model"),
    pytest.param(GOOD_DS.replace('"macro"', '"env"'),
                 r"key 'role': role 'env' needs model 'stiffness', the dataset says model 'lowpass2'", id="role"),
    pytest.param(GOOD_DS.replace('"r.csv"', '"nope.csv"'), r"key 'file': 'nope.csv' not found", id="file"),
    pytest.param(GOOD_DS.replace('time = "t"', 'time = "t"\nrate_hz = 100.0'),
                 r"key 'rate_hz': give either time \(a column\) or rate_hz, not both", id="time-and-rate"),
    pytest.param(GOOD_DS.replace('time = "t"\n', ''), r"key 'time': missing: give the time column", id="no-time"),
    pytest.param(GOOD_DS.replace('time = "t"', 'rate_hz = -1.0'), r"key 'rate_hz': must be > 0 Hz, got -1",
                 id="rate"),
    pytest.param(GOOD_DS + 'zeta = "one"\n', r"key 'zeta': expected a finite number, got 'one'", id="zeta-type"),
    pytest.param(GOOD_DS + "location = [0.1, 'a']\n", r"key 'location': expected a list of 1 to 3 numbers",
                 id="location"),
    pytest.param(GOOD_DS + "repetition = 0\n", r"key 'repetition': expected an integer >= 1", id="repetition"),
    pytest.param(GOOD_DS + "k_env = 1.0\n", r"key 'k_env': unknown key for a lowpass2 dataset", id="key-for-model"),
    pytest.param(GOOD_DS + GOOD_DS, r"dataset 'd1' \(#2\): key 'id': duplicate id \(also dataset #1\)", id="dup-id"),
    pytest.param(GOOD_DS.replace('"lowpass2"', '"flexure"').replace('"macro"', '"flexure"'),
                 r"key 'k_env': give exactly one of k_env \(N/m\) and k_env_from", id="flexure-no-kenv"),
    pytest.param(GOOD_DS.replace('"lowpass2"', '"flexure"').replace('"macro"', '"flexure"') + "k_env = 0.0\n",
                 r"key 'mass': missing: in free air \(k_env = 0\) only c/m and k/m are identifiable",
                 id="free-air-no-mass"),
    pytest.param(GOOD_DS.replace('"lowpass2"', '"flexure"').replace('"macro"', '"flexure"')
                 + 'k_env_from = "d9"\n', r"key 'k_env_from': 'd9' is no dataset id \(stiffness datasets: none\)",
                 id="k_env_from"),
    pytest.param(GOOD_DS + '\n[[expect]]\naxis = "x"\nrole = "macro"\nparam = "k"\nvalue = 1.0\nrel_tol = 0.1\n',
                 r"\[\[expect\]\] \(#1\): key 'param': 'k' is not a parameter of role 'macro'", id="expect-param"),
    pytest.param(GOOD_DS + '\n[[expect]]\naxis = "y"\nrole = "macro"\nparam = "K"\nvalue = 1.0\nrel_tol = 0.1\n',
                 r"\[\[expect\]\] \(#1\): no dataset has axis 'y', role 'macro' \(have: x/macro\)", id="expect-group"),
    pytest.param(GOOD_DS + '\n[[expect]]\naxis = "x"\nrole = "macro"\nparam = "K"\nvalue = 1.0\n',
                 r"key 'rel_tol': missing: give rel_tol or abs_tol", id="expect-tol"),
    pytest.param(GOOD_DS + '\n[extra]\na = 1\n', r"manifest: key 'extra': unknown key", id="top-level"),
])
def test_manifest_validation(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(PlantError, match=match) as ei:
        read_manifest(p)
    msg = str(ei.value)
    assert msg.startswith(str(p)) and "\n" not in msg


def test_manifest_not_found(tmp_path):
    with pytest.raises(PlantError, match=r"manifest not found"):
        read_manifest(tmp_path / "m.toml")


# ---------------------------------------------------------------- with the emulator's recordings

def test_emulated_recordings_pass_their_checks(tmp_path):
    """End to end: the emulator writes recordings + manifest + truth; every [[expect]] passes
    and the identified plant is within 1 % of the truth (the emulator's sensor noise)."""
    from mmtool.emulator.recordings import RecordingPlan, make_identification_recordings
    from mmtool.models import default_plant

    plant = default_plant()  # through its robot interface: the manifest identifies the delay
    rec = make_identification_recordings(plant, tmp_path, seed=1, interface_keys=True,
                                         plan=RecordingPlan(axes=["x"], positions=3))
    res = identify_manifest(rec.manifest)
    assert res.checks and not res.failed_checks, [c.describe() for c in res.failed_checks]
    assert len(res.truth_errors) == 13  # macro 3 + micro 3 + 2 flexure variants x 3 + env 1
    worst = res.max_truth_error
    assert abs(worst["rel_error"]) < 0.01, worst
    assert len(res.plant.axis("x").to_dict()["macro_variants"]) == 3
    assert res.plant.axis("x").robot == plant.axis("x").robot  # 8 ms, 1 ms, identified


def test_env_from_given_k_env_without_stiffness_datasets(setup_dir):
    text = (setup_dir / "manifest.toml").read_text()
    blocks = text.split("[[dataset]]")
    keep = [b for b in blocks[1:] if 'model = "stiffness"' not in b]
    keep = [b.replace('k_env_from = "x_env_p01"', "k_env = 40000.0") for b in keep]
    m = setup_dir / "no_env.toml"
    m.write_text(blocks[0] + "".join("[[dataset]]" + b for b in keep).split("[[expect]]")[0])
    res = identify_manifest(m)
    ax = res.plant.axis("x")
    assert ax.k_env == 40000.0 and ax.extra["env_map"] == []
    assert "no stiffness dataset" in ax.extra["env_source"]
    assert res.results["x_flexure_low"].value("k") == pytest.approx(15e3, rel=1e-3)


def test_setup_contact_states_reach_the_plant(setup_dir):
    """``[setup] contact_states`` and its per-axis override are written into the plant's axes
    (docs/tuning.md section 10), and the tuner's contact states follow them."""
    from mmtool.tuning.contact import contact_states

    text = (setup_dir / "manifest.toml").read_text()
    m = setup_dir / "contact.toml"
    m.write_text(text.replace("[setup]\n", "[setup]\ncontact_states = \"free,2\"\n", 1).split("[[expect]]")[0])
    ax = identify_manifest(m).plant.axis("x")
    assert ax.extra["contact_states"] == ["free", 2.0]
    assert [s.label for s in contact_states(ax, "x")] == ["free air", "nominal", "2 x"]
    assert "contact_states" in ax.to_dict() and ax.to_dict()["contact_states"] == ["free", 2.0]
