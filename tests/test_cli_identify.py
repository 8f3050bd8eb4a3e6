"""``mmtool identify``: single-model commands and the manifest form; every error path is one line."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))
from manifest_fixtures import FLEX, MACRO, MICRO, make_setup  # noqa: E402

from mmtool.cli import app  # noqa: E402
from mmtool.contract import load_plant  # noqa: E402

runner = CliRunner()


def run(*args):
    r = runner.invoke(app, ["-q", *map(str, args)])
    assert "Traceback" not in r.output
    return r


def one_error(r, code, pattern):
    assert r.exit_code == code, r.output
    lines = [ln for ln in r.output.splitlines() if ln.startswith("mmtool: error:")]
    assert len(lines) == 1, r.output
    assert re.search(pattern, lines[0]), lines[0]


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    make_setup(d)
    return d


# ---------------------------------------------------------------- single models

def test_lowpass2_json_contract(root, tmp_path):
    out = tmp_path / "lp.json"
    r = run("identify", "lowpass2", root / "x/macro_p01.csv.gz", "--input", "u", "--output", "v",
            "--time", "t", "--zeta", "1", "--json", out)
    assert r.exit_code == 0, r.output
    assert "zeta  = 1 (fixed)" in r.output and "converged" in r.output and "Fit 99." in r.output
    d = json.loads(out.read_text())
    for key in ("model", "params", "std", "fit_percent", "mse", "n_samples", "converged"):
        assert key in d
    assert d["model"] == "lowpass2" and {"K", "zeta", "fc_hz"} <= set(d["params"]) <= set(d["std"]) | {"wc"}
    assert d["params"]["fc_hz"] == pytest.approx(MACRO[0].fc_hz, rel=1e-3)
    assert d["params"]["zeta"] == 1.0 and d["std"]["zeta"] == 0.0
    assert d["data"][0]["resampled"] is False
    # nonparametric cross-check against the H1 FRF over the coherent band
    assert "FRF check (H1, coherence >= 0.9" in r.output
    chk = d["frf_check"][0]
    assert chk["available"] and chk["n_points"] > 10
    assert chk["mag_error_db_rms"] < 0.5 and chk["phase_error_deg_rms"] < 4.0


def test_lowpass2_rate_and_joint_fit(root):
    files = [root / "x/micro_r1.csv", root / "x/micro_r2.csv"]
    r = run("identify", "lowpass2", *files, "--input", "u", "--output", "v", "--rate", "2000")
    assert r.exit_code == 0, r.output
    assert re.search(r"zeta\s+= 0\.44\d+ \+- ", r.output)
    assert "13602 samples" in r.output  # 2 x 6801


def test_flexure_and_stiffness(root, tmp_path):
    r = run("identify", "flexure", root / "x/flexure_high.csv", "--input", "xa", "--output", "xp",
            "--time", "t", "--k-env", "40000", "--json", tmp_path / "f.json")
    assert r.exit_code == 0, r.output
    d = json.loads((tmp_path / "f.json").read_text())
    assert d["params"]["k"] == pytest.approx(FLEX["high"].k, rel=1e-3) and d["k_env"] == 40000
    r = run("identify", "stiffness", root / "x/env_p02.csv", "--force", "F", "--position", "x",
            "--json", tmp_path / "s.json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "s.json").read_text())["params"]["k_env"] == pytest.approx(42e3, rel=0.01)


def test_resample_option(tmp_path):
    rng = np.random.default_rng(3)
    n = 3000
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    t -= t[0]
    u = np.sin(2 * np.pi * (1 + 5 * t) * t)
    from mmtool.sysid.simulate import lsim_ct
    tu = np.arange(0, t[-1], 1e-3)
    y = np.interp(t, tu, lsim_ct(*MICRO.num_den(), np.interp(tu, t, u), 1e-3))
    p = tmp_path / "jit.csv"
    pd.DataFrame({"t": t, "u": u, "v": y}).to_csv(p, index=False)
    base = ["identify", "lowpass2", p, "--input", "u", "--output", "v", "--time", "t"]
    one_error(run(*base), 1, r"not uniformly sampled: .* by up to [\d.]+ % .*--resample")
    r = run(*base, "--resample", "--json", tmp_path / "j.json")
    assert r.exit_code == 0, r.output
    assert "note: " in r.output and "resampled linearly" in r.output
    d = json.loads((tmp_path / "j.json").read_text())
    assert d["data"][0]["resampled"] is True and "resampled linearly" in d["notes"][0]


@pytest.mark.parametrize("args, code, pattern", [
    pytest.param(["lowpass2", "{root}/x/nope.csv", "--input", "u", "--output", "v", "--time", "t"], 1,
                 r"nope.csv: file not found", id="missing-file"),
    pytest.param(["lowpass2", "{root}/x/micro_r1.csv", "--input", "u", "--output", "w", "--rate", "2000"], 1,
                 r"column 'w' not found; available columns: u, v", id="unknown-column"),
    pytest.param(["lowpass2", "{root}/x/macro_p01.csv.gz", "--input", "u", "--output", "v"], 2,
                 r"give exactly one of the time column \(--time COL\) and the sample rate \(--rate HZ\); got neither",
                 id="no-time"),
    pytest.param(["lowpass2", "{root}/x/macro_p01.csv.gz", "--input", "u", "--output", "v", "--time", "t",
                  "--rate", "500"], 2, r"got both", id="time-and-rate"),
    pytest.param(["lowpass2", "{root}/x/macro_p01.csv.gz", "--input", "u", "--output", "v", "--time", "t",
                  "--intersample", "spline"], 2, r"intersample.*'spline'", id="intersample"),
    pytest.param(["lowpass2", "{root}/x/macro_p01.csv.gz", "--input", "u", "--output", "v", "--time", "t",
                  "--offset", "guess"], 2, r"offset.*'guess'", id="offset"),
    pytest.param(["flexure", "{root}/x/flexure_low.csv", "--input", "xa", "--output", "xp", "--time", "t",
                  "--k-env", "0"], 2, r"--mass: required with --k-env 0 \(free air\)", id="free-air-mass"),
    pytest.param(["stiffness", "{root}/x/env_p01.csv", "--force", "Fz", "--position", "x"], 1,
                 r"column 'Fz' not found \(did you mean 'F'\?\); available columns: t, F, x", id="stiffness-column"),
    pytest.param(["{root}/manifest_bad.toml"], 1, r"manifest_bad.toml: dataset 'x_macro_p01' \(#1\): key 'ouput'",
                 id="manifest-key"),
    pytest.param(["{root}/missing.toml"], 1, r"missing.toml: manifest not found", id="manifest-missing"),
])
def test_error_paths(root, args, code, pattern):
    bad = (root / "manifest.toml").read_text().replace('output = "v"', 'ouput = "v"', 1)
    (root / "manifest_bad.toml").write_text(bad)
    r = run("identify", *[a.format(root=root) for a in args])
    one_error(r, code, pattern)


def test_data_file_without_model(root):
    r = run("identify", root / "x/env_p01.csv")
    flat = " ".join(r.output.replace("\u2502", " ").split())  # usage errors come in a rich box
    assert r.exit_code == 2 and "give the model first: mmtool identify lowpass2|flexure|stiffness" in flat


# ---------------------------------------------------------------- manifest form

def test_manifest_failed_check_exit_1_outputs_written(root, tmp_path):
    plant, rep = tmp_path / "plant.json", tmp_path / "results.json"
    r = run("identify", root / "manifest.toml", "--json", plant, "--report-json", rep)
    one_error(r, 1, r"1 of 3 \[\[expect\]\] checks failed .*--ignore-expect")
    assert "checks: 2 of 3 [[expect]] passed" in r.output
    assert "FAIL x/micro_active zeta" in r.output
    assert re.search(r"x/macro \(n=3\): K 1\.2\d+ \+- [\d.e-]+, zeta 1, fc_hz 3\.2\d+ \+- 0\.02", r.output)
    p = load_plant(plant)
    assert set(p.axis("x").flexure_variants) == {"low", "high"}
    d = json.loads(plant.read_text())["axes"]["x"]
    for key in ("macro", "micro_active", "flexure", "env", "rom_m", "v_max", "macro_variants",
                "flexure_variants", "std", "env_map"):
        assert key in d
    res = json.loads(rep.read_text())
    assert res["checks_failed"] == 1 and len(res["datasets"]) == 9


def test_manifest_ignore_expect_and_jobs(root, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    r = run("identify", root / "manifest.toml", "--json", a, "--ignore-expect")
    assert r.exit_code == 0, r.output
    r = run("identify", "manifest", root / "manifest.toml", "--json", b, "--ignore-expect", "--jobs", "2")
    assert r.exit_code == 0, r.output
    assert a.read_text() == b.read_text()


def test_manifest_without_complete_axis(root, tmp_path):
    text = (root / "manifest.toml").read_text()
    head = text.split("[[dataset]]")[0]
    first = "[[dataset]]" + text.split("[[dataset]]")[1]
    m = root / "only_macro.toml"
    m.write_text(head + first)
    r = run("identify", m)
    assert r.exit_code == 0 and "no micro_active, flexure, env dataset(s)" in r.output
    one_error(run("identify", m, "--json", tmp_path / "p.json"), 1, r"no axis has macro, micro_active, flexure "
                                                                    r"and env datasets")
    assert not (tmp_path / "p.json").exists()
