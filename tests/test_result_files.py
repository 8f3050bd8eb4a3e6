"""Identify and tune results as files other tools use: num/den and covariance in the identify
JSON, the `--mat` twin of every JSON (read back with scipy.io.loadmat), and a python-control
user who rebuilds the identified plant and the tuned closed loop from the files alone."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import read_identify_fit, read_identify_results, save_plant
from mmtool.errors import DataError
from mmtool.models import AxisPlant, Environment, Flexure, LowPass2, Plant

sys.path.insert(0, str(Path(__file__).parent))
from manifest_fixtures import make_setup  # noqa: E402
from mat_compare import assert_mat_matches_json  # noqa: E402

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "data" / "default" / "x"
K_ENV = 40e3  # N/m: the environment of the flexure recording (data/default/truth.json, axis x)


def _identify(tmp: Path, name: str, args: list[str]) -> Path:
    out = tmp / f"{name}.json"
    res = runner.invoke(app, ["--quiet", "identify", *args, "--json", str(out), "--mat", str(tmp / f"{name}.mat")])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    """Identify JSONs (and their .mat twins) of the macro, micro active side and flexure of axis x."""
    tmp = tmp_path_factory.mktemp("fits")
    return {
        "macro": _identify(tmp, "macro", ["lowpass2", str(DATA / "macro_p01_r1.csv.gz"), "--time", "t", "--input",
                                          "u", "--output", "v", "--zeta", "1"]),
        "micro_active": _identify(tmp, "micro_active", ["lowpass2", str(DATA / "micro_active_r1.csv.gz"), "--time",
                                                        "t", "--input", "u", "--output", "v"]),
        "flexure": _identify(tmp, "flexure", ["flexure", str(DATA / "flexure_low_r1.csv.gz"), "--time", "t",
                                              "--input", "xa", "--output", "xp", "--k-env", str(K_ENV),
                                              "--intersample", "foh"]),
        "env": _identify(tmp, "env", ["stiffness", str(DATA / "env_p01.csv.gz"), "--force", "F",
                                      "--position", "x"]),
    }


def test_identify_json_has_num_den_and_covariance(fits):
    for role, path in fits.items():
        d = read_identify_fit(path)
        p = d["params"]
        names = d["param_cov"]["names"]
        C = np.array(d["param_cov"]["matrix"])
        assert names == list(p) and C.shape == (len(names), len(names)) and np.allclose(C, C.T)
        assert np.allclose(np.sqrt(np.diag(C)), [d["std"][n] for n in names], rtol=1e-9, atol=0)
        assert d["param_cov"]["units"] == [d["units"][n] for n in names]
        assert np.all(np.linalg.eigvalsh(C) > -1e-12 * np.max(np.abs(C)))
        if d["model"] == "lowpass2":
            w = p["wc"]
            assert d["num"] == pytest.approx([p["K"] * w * w], rel=1e-12)
            assert d["den"] == pytest.approx([1.0, 2 * p["zeta"] * w, w * w], rel=1e-12)
        elif d["model"] == "flexure":
            assert d["num"] == pytest.approx([p["c"], p["k"]]) and d["den"] == pytest.approx([p["m"], p["c"], p["k"] + K_ENV])
        else:
            assert d["num"] == [p["k_env"]] and d["den"] == [1.0]
    macro = read_identify_fit(fits["macro"])
    i = macro["param_cov"]["names"].index("zeta")
    assert macro["fixed"] == ["zeta"] and not any(macro["param_cov"]["matrix"][i])  # fixed: a zero row


def test_identify_mat_matches_the_json(fits):
    for path in fits.values():
        assert_mat_matches_json(path.with_suffix(".mat"), json.loads(path.read_text()))


def test_contract_refuses_a_bad_covariance(fits, tmp_path):
    d = json.loads(fits["macro"].read_text())
    d["param_cov"]["matrix"] = d["param_cov"]["matrix"][:2]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(DataError, match=r"bad\.json: param_cov\.matrix: must be a list of 4 rows"):
        read_identify_fit(bad)


def test_manifest_results_have_tf_and_covariance_per_dataset_group_and_axis(tmp_path):
    manifest = make_setup(tmp_path / "setup")
    rj, mat = tmp_path / "results.json", tmp_path / "results.mat"
    res = runner.invoke(app, ["identify", str(manifest), "--report-json", str(rj), "--mat", str(mat), "--quiet",
                              "--ignore-expect"])  # the fixture has one failing expect on purpose
    assert res.exit_code == 0, res.output
    d = read_identify_results(rj)
    for ds in d["datasets"]:
        assert {"num", "den", "param_cov"} <= set(ds["result"])
    macro = next(g for g in d["groups"] if g["role"] == "macro")
    assert macro["n"] == 3 and macro["param_cov"]["names"] == list(macro["params"])
    C = np.array(macro["param_cov"]["matrix"])
    assert np.sqrt(C[0, 0]) == pytest.approx(macro["params"]["K"]["std"], rel=1e-9)  # std over the positions
    w = macro["params"]["wc"]["mean"]
    assert macro["den"] == pytest.approx([1.0, 2 * macro["params"]["zeta"]["mean"] * w, w * w])
    ax = d["axes_tf"]["x"]
    assert ax["macro"]["input"] == "u_M" and ax["flexure"]["output"] == "xp"
    pm = d["plant"]["axes"]["x"]["macro"]
    wp = 2 * math.pi * pm["fc_hz"]
    assert ax["macro"]["num"] == pytest.approx([pm["K"] * wp * wp])
    assert_mat_matches_json(mat, json.loads(rj.read_text()))


def _plant_from(fits) -> Plant:
    p = {r: read_identify_fit(f)["params"] for r, f in fits.items()}
    ax = AxisPlant(macro=LowPass2(K=p["macro"]["K"], zeta=p["macro"]["zeta"], wc=p["macro"]["wc"]),
                   micro_active=LowPass2(K=p["micro_active"]["K"], zeta=p["micro_active"]["zeta"],
                                         wc=p["micro_active"]["wc"]),
                   flexure=Flexure(m=p["flexure"]["m"], c=p["flexure"]["c"], k=p["flexure"]["k"]),
                   env=Environment(k_env=K_ENV))
    return Plant(axes={"x": ax})


@pytest.fixture(scope="module")
def tuned(fits, tmp_path_factory):
    """A tune JSON (and .mat) of the lf recipe on the plant identified from the files."""
    tmp = tmp_path_factory.mktemp("tuned")
    plant = tmp / "plant.json"
    save_plant(plant, _plant_from(fits))
    out = tmp / "lf.json"
    res = runner.invoke(app, ["tune", str(plant), "--arch", "lf", "--method", "manual", "--json", str(out),
                              "--mat", str(tmp / "lf.mat"), "--export-rate", "1000", "--quiet"])
    assert res.exit_code == 0, res.output
    return out


def test_tune_mat_matches_the_json(tuned):
    assert_mat_matches_json(tuned.with_suffix(".mat"), json.loads(tuned.read_text()))


def test_export_of_a_tune_file_is_the_tunes_own_export(tuned, tmp_path):
    """One discretization: `mmtool export --rate R` gives the blocks `tune --export-rate R` stored."""
    out = tmp_path / "lf_export.json"
    res = runner.invoke(app, ["export", str(tuned), "--rate", "1000", "--out", str(out)])
    assert res.exit_code == 0, res.output
    t = json.loads(tuned.read_text())["export"]
    e = json.loads(out.read_text())
    assert e["axes"]["x"]["blocks"] == t["blocks"] and e["initial_state"] == t["initial_state"]


# The whole script a python-control user writes: numpy, control and json, no mmtool.
_REBUILD = textwrap.dedent('''
    import json, sys
    import numpy as np
    import control

    fit = {r: json.load(open(sys.argv[i + 1])) for i, r in enumerate(["macro", "micro_active", "flexure"])}
    tune = json.load(open(sys.argv[4]))
    s = control.tf("s")
    G_M = control.tf(fit["macro"]["num"], fit["macro"]["den"])          # u_M -> v_M [m/s per m/s]
    G_a = control.tf(fit["micro_active"]["num"], fit["micro_active"]["den"])  # u_a -> v_a
    num_f, den_f = fit["flexure"]["num"], fit["flexure"]["den"]         # xa -> xp: (c s + k)/(m s^2 + c s + k + k_env)
    m, c, k = den_f[0], num_f[0], num_f[1]
    k_env = den_f[2] - k
    # in contact (docs/api.md): xp = ((c s + k) xa - (m s^2 + k_env) x_M) / den, F = k_env (x_M + xp)
    x_M = control.ss(G_M / s, inputs="u_M", outputs="x_M")
    x_a = control.ss(G_a / s, inputs="u_a", outputs="xa")
    flex = control.ss(control.tf([[num_f, [-v for v in [m, 0.0, k_env]]]], [[den_f, den_f]]),
                      inputs=["xa", "x_M"], outputs="xp")
    force = control.ss([], [], [], [[k_env, k_env]], inputs=["x_M", "xp"], outputs="F")
    g = tune["gains"]
    e_F = control.summing_junction(inputs=["F_des", "-F"], output="e_F")
    x_err = control.summing_junction(inputs=["xp", "-xp_des"], output="x_err")  # lf reads xp - xp_des
    K_F = control.ss([], [], [], [[1.0 / g["c_F"]]], inputs="e_F", outputs="u_a")
    K_x = control.ss(control.tf([g["k_d"] + g["k_p"] * g["T_filter"], g["k_p"]], [g["T_filter"], 1.0]),
                     inputs="x_err", outputs="u_M")
    loop = control.interconnect([x_M, x_a, flex, force, e_F, x_err, K_F, K_x],
                                inputs=["F_des", "xp_des"], outputs=["F", "xp"])
    T = loop[0, 0]
    f = np.logspace(-1, 3, 20001)
    mag = np.abs(T(2j * np.pi * f))
    dc = abs(T(0.0))
    below = np.nonzero(mag < dc / np.sqrt(2.0))[0]
    print(json.dumps({"bandwidth_hz": float(f[below[0]]), "dc": float(dc),
                      "T_5hz": [float(T(2j * np.pi * 5.0).real), float(T(2j * np.pi * 5.0).imag)],
                      "poles_max_real": float(max(loop.poles().real))}))
    assert not any(name.split(".")[0] == "mmtool" for name in sys.modules)
''')


def test_python_control_user_rebuilds_the_loop_from_the_files_alone(fits, tuned, tmp_path):
    script = tmp_path / "rebuild.py"
    script.write_text(_REBUILD)
    args = [str(fits["macro"]), str(fits["micro_active"]), str(fits["flexure"]), str(tuned)]
    r = subprocess.run([sys.executable, "-I", str(script), *args], capture_output=True, text=True, cwd=tmp_path,
                       env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    t = json.loads(tuned.read_text())
    assert got["poles_max_real"] < 0 and got["dc"] == pytest.approx(1.0, rel=1e-9)
    # the -3 dB point of the rebuilt F_des -> F on a grid of 5000 points per decade
    assert got["bandwidth_hz"] == pytest.approx(t["bandwidth_hz"], rel=1e-3)
    # and its frequency response is mmtool's tuned closed loop (TuneResult.to_control(plant))
    from mmtool.tuning.loops import closed_loop

    ref = closed_loop(_plant_from(fits).axis("x"), "lf", t["gains"])["F", "F_des"](2j * np.pi * 5.0)
    assert complex(*got["T_5hz"]) == pytest.approx(complex(ref), rel=1e-9)


def test_an_unwritable_mat_is_refused_before_anything_is_written(tmp_path, fits):
    j, m = tmp_path / "env.json", tmp_path / "missing" / "env.mat"
    res = runner.invoke(app, ["identify", "stiffness", str(DATA / "env_p01.csv.gz"), "--force", "F", "--position",
                              "x", "--json", str(j), "--mat", str(m)])
    assert res.exit_code == 1 and not j.exists()
    assert res.stderr.strip().splitlines() == [f"mmtool: error: {m}: folder {m.parent} does not exist; create it "
                                               f"or choose another output path"]
    plant = tmp_path / "plant.json"
    save_plant(plant, _plant_from(fits))
    res = runner.invoke(app, ["tune", str(plant), "--arch", "rb", "--json", str(tmp_path / "rb.json"),
                              "--mat", str(m), "--quiet"])
    assert res.exit_code == 1 and "does not exist" in res.stderr and not (tmp_path / "rb.json").exists()
