"""`mmtool hinfstruct`: static output feedback on COMPleib-style problem files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.tuning.hinfnorm import hinf_norm

runner = CliRunner()

# A tiny problem with a closed-form optimum: x' = -x + w + u, z = [x; u], y = x, u = k y:
# T_zw = [1; k] / (s + 1 - k), stable for k < 1, peak at w = 0: gamma(k) = sqrt(1 + k^2) / (1 - k),
# minimal at k = -1 with gamma = 1/sqrt(2).
TINY = {"problems": {"T1": {"A": [[-1.0]], "B1": [[1.0]], "B": [[1.0]], "C1": [[1.0], [0.0]], "C": [[1.0]],
                            "D11": [[0.0], [0.0]], "D12": [[0.0], [1.0]], "D21": [[0.0]],
                            "n": 1, "nu": 1, "ny": 1, "published": {"note": "test problem"}}}}


def write(tmp_path, obj, name="p.json"):
    p = tmp_path / name
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return p


def test_tiny_problem_json(tmp_path):
    p = write(tmp_path, TINY)
    out = tmp_path / "r.json"
    res = runner.invoke(app, ["hinfstruct", str(p), "--problem", "T1", "--json", str(out), "--starts", "2"])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert set(d) >= {"problem", "gamma", "K", "stable", "seconds", "published"}
    assert d["problem"] == "T1" and d["stable"] is True
    assert d["K"][0][0] == pytest.approx(-1.0, abs=1e-4)
    assert d["gamma"] == pytest.approx(1 / np.sqrt(2), rel=1e-8)
    assert "T1: gamma =" in res.output


def test_compleib_ac2(shared_benchmarks, tmp_path):
    out = tmp_path / "ac2.json"
    res = runner.invoke(app, ["hinfstruct", str(shared_benchmarks / "sof_compleib.json"), "--problem", "AC2",
                              "--json", str(out), "--starts", "2", "--seed", "3"])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["stable"] and d["gamma"] <= 1.01 * d["published"]["reference_gamma"]
    # rebuild the closed loop from the file and check the reported gamma
    pr = json.loads((shared_benchmarks / "sof_compleib.json").read_text())["problems"]["AC2"]
    A, B1, B, C1, C, D11, D12, D21 = (np.array(pr[k]) for k in ("A", "B1", "B", "C1", "C", "D11", "D12", "D21"))
    K = np.array(d["K"])
    r = hinf_norm((A + B @ K @ C, B1 + B @ K @ D21, C1 + D12 @ K @ C, D11 + D12 @ K @ D21))
    assert r.stable and r.gamma == pytest.approx(d["gamma"], rel=1e-9)
    # the certified gamma, AB13DD's alone kept as a diagnostic (they agree where AB13DD is right)
    assert d["certified"] is True and d["gamma_ab13dd"] == pytest.approx(d["gamma"], rel=1e-9)
    assert d["starts"] == len(d["start_gammas"]) >= 2


@pytest.mark.parametrize("content, args, code, pattern", [
    (TINY, ["--problem", "NOPE"], 2, r"--problem 'NOPE': not in .*p.json; available: T1"),
    ("{not json", ["--problem", "T1"], 1, r"p.json: invalid JSON at line 1"),
    ({"foo": 1}, ["--problem", "T1"], 1, r"p.json: expected a JSON object with a 'problems' object"),
    ({"problems": {"T1": {k: v for k, v in TINY["problems"]["T1"].items() if k != "C"}}}, ["--problem", "T1"], 1,
     r"problem 'T1': missing matrices \['C'\]"),
    ({"problems": {"T1": dict(TINY["problems"]["T1"], B=[[1.0, 2.0], [3.0, 4.0]])}}, ["--problem", "T1"], 1,
     r"problem 'T1': B has shape \(2, 2\), expected \(1, 2\)"),
    (TINY, ["--problem", "T1", "--starts", "-1"], 2, r"--starts=-1: need at least 1 start, or 0 to choose"),
    (TINY, ["--problem", "T1", "--restarts", "-2"], 2, r"--restarts=-2: give a number of rounds >= 0, or -1"),
    (TINY, ["--problem", "T1", "--abscissa-max", "0.5"], 2, r"--abscissa-max=0.5: the stability margin must be negative"),
], ids=["unknown-problem", "malformed-json", "no-problems", "missing-matrix", "bad-shape", "bad-starts", "bad-restarts",
        "bad-margin"])
def test_errors(tmp_path, content, args, code, pattern):
    p = write(tmp_path, content)
    res = runner.invoke(app, ["hinfstruct", str(p), *args])
    assert res.exit_code == code, res.output
    import re
    err = res.stderr if hasattr(res, "stderr") else res.output
    lines = [ln for ln in err.splitlines() if ln.startswith("mmtool: error:")]
    assert len(lines) == 1 and re.search(pattern, lines[0]), err
    assert "Traceback" not in res.output


def test_missing_file(tmp_path):
    res = runner.invoke(app, ["hinfstruct", str(tmp_path / "none.json"), "--problem", "X"])
    assert res.exit_code == 1
    assert "none.json: problems file not found" in (res.stderr if hasattr(res, "stderr") else res.output)


def test_unstabilizable_problem_exit_3(tmp_path):
    # the unstable mode is not reachable from u
    bad = {"problems": {"U": {"A": [[1.0, 0.0], [0.0, -1.0]], "B1": [[1.0], [0.0]], "B": [[0.0], [1.0]],
                              "C1": [[1.0, 1.0]], "C": [[1.0, 1.0]], "D11": [[0.0]], "D12": [[1.0]], "D21": [[0.0]]}}}
    p = write(tmp_path, bad)
    out = tmp_path / "u.json"
    res = runner.invoke(app, ["hinfstruct", str(p), "--problem", "U", "--starts", "2", "--max-iter", "30",
                              "--json", str(out)])
    assert res.exit_code == 3
    assert "no start found a controller with spectral abscissa" in (res.stderr if hasattr(res, "stderr") else res.output)
    assert not out.exists()
