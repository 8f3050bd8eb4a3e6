"""Tests of `mmtool tune` (CliRunner): outputs, JSON contract, and every error path."""

import sys
from pathlib import Path
import json

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.contract import save_plant
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

runner = CliRunner()


@pytest.fixture(scope="module")
def plant_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("tune") / "plant.json"
    save_plant(p, paper_plant())
    return p


def test_tune_rb_writes_the_contract_json_and_export(plant_file, tmp_path):
    out = tmp_path / "rb.json"
    res = runner.invoke(app, ["tune", str(plant_file), "--arch", "rb", "--json", str(out), "--quiet",
                              "--export-rate", "1000", "--tol", "0.05", "--starts", "3"])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert {"arch", "axis", "gains", "gamma", "wco_F_hz", "bandwidth_hz", "stable", "weights"} <= set(d)
    assert d["arch"] == "rb" and d["axis"] == "x" and d["method"] == "hinf" and d["stable"]
    assert set(d["gains"]) == {"c_F"} and d["units"] == {"c_F": "N s/m"} and d["signs"] == {"c_F": "+"}
    assert set(d["weights"]) >= {"F", "x", "v", "F_ref", "F_norm", "x_max"}
    assert set(d["weights"]["F"]) == {"K_lf", "K_hf", "wco_hz"} and d["weights"]["v"] == {"K": 10.0}
    assert d["weights"]["F_ref"] == 1.0 and d["weights"]["F_norm"] == 20.0
    assert d["gamma"] < 1 and 1.0 < d["bandwidth_hz"] < 2.0
    assert d["export"]["blocks"]["force_macro"]["b"] == [pytest.approx(1 / d["gains"]["c_F"])]
    c = d["curves"]  # what the report draws: rb has the force channel only
    assert set(c) == {"f_hz", "F", "channels", "step", "loops"} and set(c["channels"]) == {"e_F"}
    assert set(c["loops"]) == {"macro"} and set(d["margins"]) == {"macro"}  # rb: no micro loop
    assert len(c["f_hz"]) == len(c["F"]["mag"]) == 400 and c["F"]["bandwidth_hz"] == pytest.approx(d["bandwidth_hz"], rel=1e-5)
    assert c["step"]["F_step"] == 20.0 and c["step"]["F"][-1] == pytest.approx(20.0, rel=1e-3)
    assert "rb (hinf), axis x: bandwidth" in res.stdout and "c_F" in res.stdout and "wrote" in res.stdout


def test_tune_manual_lf_all_axes(plant_file, tmp_path):
    out = tmp_path / "lf.json"
    res = runner.invoke(app, ["tune", str(plant_file), "--arch", "lf", "--method", "manual", "--axis", "all",
                              "--json", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["arch"] == "lf" and set(d["axes"]) == {"x", "y", "z"}
    for a, r in d["axes"].items():
        assert r["axis"] == a and r["method"] == "manual" and r["stable"]
        assert r["gains"]["T_filter"] == 0.01
        assert set(r["curves"]["channels"]) == {"e_F", "x_err", "u_a"}
    assert res.stdout.count("lf (manual), axis") == 3


@pytest.mark.parametrize("args, code, match", [
    (["--arch", "ff"], 2, r"--arch: architecture 'ff' unknown; use one of unified, lf, rb"),
    (["--arch", "unified", "--method", "manual"], 2, r"--method manual: .*--arch lf only"),
    (["--arch", "lf", "--method", "fast"], 2, r"--method: must be one of hinf, manual, got 'fast'"),
    (["--arch", "rb", "--scaling", "C"], 2, r"--scaling: must be A or B, got 'C'"),
    (["--arch", "rb", "--scaling", "A"], 3, r"K_hf,F = 10 is infeasible.*use K_hf,F < 1"),
    (["--arch", "rb", "--abscissa", "0.2"], 2, r"error: --abscissa 0.2: outside \[-10000, 0\) 1/s.*below 0 \(stable\)"),
    (["--arch", "rb", "--export-rate", "-3"], 2, r"--export-rate -3: outside \(0, 1e\+06\] Hz"),
    (["--arch", "rb", "--axis", "w"], 1, r"axis 'w' not in the plant \(have: x, y, z\)"),
    (["--arch", "rb", "--robust", "--tol", "2"], 2, r"--tol 2: outside \(0, 1\)"),
    (["--arch", "unified", "--wco-x", "0.5"], 3, r"fixed w_co,x = 0.5 Hz puts the pole of W_x"),
], ids=["arch", "manual-unified", "method", "scaling", "scalingA-infeasible", "abscissa", "export-rate",
        "axis", "tol", "wco-x"])
def test_tune_errors_are_one_line_with_exit_status(plant_file, args, code, match):
    res = runner.invoke(app, ["tune", str(plant_file), *args, "--quiet"])
    assert res.exit_code == code, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("mmtool: error: ")
    import re

    assert re.search(match, lines[0]), lines[0]
    assert "Traceback" not in res.output


def test_tune_bad_plant_files(tmp_path):
    res = runner.invoke(app, ["tune", str(tmp_path / "missing.json"), "--arch", "rb"])
    assert res.exit_code == 1 and "plant JSON not found" in res.stderr
    bad = tmp_path / "bad.json"
    bad.write_text('{"axes": {"x": {"macro": {"K": 1}}}}')
    res = runner.invoke(app, ["tune", str(bad), "--arch", "rb"])
    assert res.exit_code == 1 and "missing key" in res.stderr


def test_tune_robust_needs_variants(tmp_path):
    d = paper_plant().to_dict()
    d["axes"]["x"].pop("flexure_variants")
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d))
    res = runner.invoke(app, ["tune", str(p), "--arch", "rb", "--robust", "--quiet"])
    assert res.exit_code == 2 and "--robust: axis 'x' has no macro_variants or flexure_variants" in res.stderr


def test_tune_does_not_import_python_control_scipy_signal_or_optimize(plant_file, tmp_path):
    """`mmtool tune` starts in about a second: the tuning path needs numpy, scipy.linalg, casadi
    and slycot only (python-control pulls in matplotlib.pyplot, scipy.signal scipy.stats; 1.4 s
    of start-up together, issue "Tuning in seconds")."""
    import subprocess

    code = ("import sys\nfrom mmtool.cli import main\n"
            f"sys.argv = ['mmtool', 'tune', {str(plant_file)!r}, '--arch', 'rb', '--axis', 'x', '--quiet',\n"
            f"            '--tol', '0.05', '--starts', '2', '--jobs', '1', '--json', {str(tmp_path / 'rb.json')!r}]\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "heavy = [m for m in ('control', 'scipy.signal', 'scipy.optimize', 'scipy.stats', 'matplotlib', "
            "'pandas', 'numba') if m in sys.modules]\n"
            "print('HEAVY', heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "HEAVY []" in out.stdout, out.stdout[-500:]
    assert json.loads((tmp_path / "rb.json").read_text())["stable"]
