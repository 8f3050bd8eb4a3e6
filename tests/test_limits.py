"""Plausible ranges (mmtool/limits.py, docs/errors.md "Plausible ranges"): the docs table is the
code's table, every numeric option has a row, refused values exit 2 (options) or 1 (plant files)
with one line starting with the option or key, warnings go to stderr."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.limits import OPTIONS, PLANT, CONTROLLER_NYQUIST_HZ, check_option, markdown_rows, option_limit

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "data" / "default" / "truth.json"
runner = CliRunner()


def _docs_rows() -> list[str]:
    text = (ROOT / "docs" / "errors.md").read_text()
    sec = text.split("## Plausible ranges", 1)[1].split("\n## ", 1)[0]
    return [line for line in sec.splitlines() if line.startswith("| `")]


def test_the_docs_table_is_the_code_table():
    assert _docs_rows() == markdown_rows()


def test_the_nyquist_frequency_is_the_tuners_controller():
    from mmtool.tuning.interface import CONTROLLER_RATE_HZ

    assert CONTROLLER_NYQUIST_HZ == CONTROLLER_RATE_HZ / 2


def _is_number(p) -> bool:
    import typing

    ann = getattr(getattr(p, "type_descriptor", None), "annotation", None)
    if ann is None:  # click's own parameter types
        return getattr(getattr(p, "type", None), "name", "") in ("float", "integer")
    args = [a for a in typing.get_args(ann) if a is not type(None)] or [ann]
    return all(a in (int, float) for a in args)


def _numeric_options():
    """(command name as the CLI checks it, flag) of every int/float option of every command."""
    from typer.main import get_command

    root = get_command(app)
    out = []

    def walk(cmd, name, parent):
        sub = getattr(cmd, "commands", None)
        if sub:
            for n, c in sub.items():
                walk(c, n, name)
            return
        command = "identify" if parent == "identify" else name
        for p in cmd.params:
            if getattr(p, "is_flag", False) or not any(o.startswith("--") for o in p.opts):
                continue
            if _is_number(p):
                out.append((command, max((o for o in p.opts if o.startswith("--")), key=len)))

    walk(root, "mmtool", None)
    return out


def test_every_numeric_option_has_a_row():
    opts = _numeric_options()
    assert len(opts) > 40
    missing = sorted({f"{c} {f}" for c, f in opts if option_limit(c, f) is None})
    assert not missing, f"give these options a row in mmtool/limits.py OPTIONS and docs/errors.md: {missing}"


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_each_option_row_refuses_nan_and_its_outside(name):
    lim = OPTIONS[name]
    flag = name.split()[-1]
    command = name.split()[0] if " " in name else "tune"
    with pytest.raises(ValueError, match=rf"^{re.escape(flag)} nan: not a finite number"):
        check_option(command, flag, float("nan"))
    if lim.hi != float("inf"):
        with pytest.raises(ValueError, match=rf"^{re.escape(flag)} .*: outside .*{re.escape(lim.reason[:20])}"):
            check_option(command, flag, lim.hi * 10 + 1)
    assert check_option(command, flag, (lim.warn_lo if lim.warn_lo is not None else lim.lo) + (
        0 if not lim.lo_open or lim.warn_lo is not None else 1e-3)) is None


CLI = [
    pytest.param(["experiment", "collision", "{truth}", "{rb}", "--robot-delay", "1e9", "--quick", "--json", "{d}/o.json"],
                 r"^--robot-delay 1e\+09: outside \[0, 1\] s", id="robot-delay"),
    pytest.param(["experiment", "gear", "{truth}", "{rb}", "--friction", "1e9", "--quick", "--json", "{d}/o.json"],
                 r"^--friction 1e\+09: outside \[0, 2\]", id="friction-huge"),
    pytest.param(["experiment", "gear", "{truth}", "{rb}", "--friction", "-0.1", "--quick", "--json", "{d}/o.json"],
                 r"^--friction -0\.1: outside \[0, 2\]", id="friction-negative"),
    pytest.param(["tune", "{truth}", "--arch", "rb", "--robot-period", "1e9"], r"^--robot-period 1e\+09: outside",
                 id="robot-period"),
    pytest.param(["chirp", "{d}/c.csv", "--f0", "1", "--f1", "nan", "--duration", "1", "--rate", "1000",
                  "--amplitude", "1"], r"^--f1 nan: not a finite number", id="chirp-nan"),
    pytest.param(["hinfstruct", "{d}/p.json", "--problem", "T1", "--starts", "-1"], r"^--starts -1: outside \[0, 10000\]",
                 id="hinfstruct-starts"),
    pytest.param(["export", "{rb}", "--rate", "inf", "--out", "{d}/c.json"], r"^--rate inf: not a finite number",
                 id="export-rate-inf"),
]


@pytest.mark.parametrize("args, pattern", CLI)
def test_a_refused_option_is_exit_2_with_one_line_starting_with_it(tmp_path, args, pattern):
    rb = tmp_path / "rb.json"
    rb.write_text(json.dumps({"arch": "rb", "axis": "x", "gains": {"c_F": 2400.0}}))
    res = runner.invoke(app, ["-q", *[a.format(truth=TRUTH, rb=rb, d=tmp_path) for a in args]])
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mmtool: error: "), res.stderr
    assert re.search(pattern, lines[0][len("mmtool: error: "):]), lines[0]
    assert sorted(f.name for f in tmp_path.iterdir()) == ["rb.json"]


PLANTS = [
    pytest.param("env", "k_env", 1e12, r"^env\.k_env \(.*p\.json, axis x\) 1e\+12: outside \[0, 1e\+10\] N/m", id="k_env"),
    pytest.param("flexure", "m", 1e-9, r"^flexure\.m \(.*p\.json, axis x\) 1e-09: outside \[0\.0001, 1000\] kg",
                 id="passive-mass"),
    pytest.param("macro", "fc_hz", 1e4, r"^macro\.fc_hz \(.*, axis x\) 10000: outside \(0, 5000\] Hz.*Nyquist",
                 id="macro-cutoff"),
    pytest.param("micro_active", "fc_hz", 1e4, r"^micro_active\.fc_hz .*10000: outside", id="micro-cutoff"),
    pytest.param("flexure", "k", 1e-6, r"^flexure\.k \(.*p\.json, axis x\) 1e-06: outside \[1, 1e\+09\] N/m",
                 id="flexure-k"),
]


@pytest.mark.parametrize("group, key, value, pattern", PLANTS)
@pytest.mark.parametrize("command", ["tune", "emulate"])
def test_an_implausible_plant_is_refused_naming_file_and_key(tmp_path, group, key, value, pattern, command):
    d = json.loads(TRUTH.read_text())
    d["axes"]["x"][group][key] = value
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d))
    args = {"tune": ["tune", str(p), "--arch", "rb"],
            "emulate": ["emulate", "identification", str(p), "--out", str(tmp_path / "rec")]}[command]
    res = runner.invoke(app, ["-q", *args])
    assert res.exit_code == 1, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert re.search(pattern, lines[0][len("mmtool: error: "):]), lines[0]
    assert lines[0].endswith("; fix the plant file")
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json"]


def test_a_merely_implausible_value_is_warned_on_stderr(tmp_path):
    d = json.loads(TRUTH.read_text())
    d["axes"]["x"]["env"]["k_env"] = 5e9
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d))
    rb = tmp_path / "rb.json"
    rb.write_text(json.dumps({"arch": "rb", "axis": "x", "gains": {"c_F": 2400.0}}))
    res = runner.invoke(app, ["-q", "experiment", "collision", str(p), str(rb), "--quick", "--runs", "1",
                              "--macro-v-max", "5", "--json", str(tmp_path / "o.json")])
    warnings = [line for line in res.stderr.splitlines() if line.startswith("mmtool: warning: ")]
    assert any(w.startswith("mmtool: warning: --macro-v-max 5: outside the plausible range [0.001, 2] m/s "
                            "(accepted)") for w in warnings), res.stderr
    assert any(w.startswith("mmtool: warning: env.k_env (") and "5e+09" in w for w in warnings), res.stderr
    assert "warning" not in res.stdout


def test_the_shipped_plants_are_plausible():
    from mmtool.contract import load_plant
    from mmtool.limits import check_plant

    for f in (TRUTH, ROOT / "data" / "default" / "source_plant.json"):
        assert check_plant(load_plant(f), str(f)) == []
    assert set(PLANT) >= {"env.k_env", "flexure.m", "flexure.k", "macro.fc_hz", "micro_active.fc_hz"}


def test_report_warns_about_an_implausible_plant(tmp_path):
    """``mmtool report --plant`` prints the plant file's warnings on stderr, as tune and experiment do."""
    src = Path(__file__).resolve().parents[1] / "data" / "default" / "source_plant.json"
    d = json.loads(src.read_text())
    d["axes"]["x"]["macro"]["fc_hz"] = 600.0
    p = tmp_path / "p.json"
    p.write_text(json.dumps(d))
    r = runner.invoke(app, ["report", "--plant", str(p), "-o", str(tmp_path / "r.pdf"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert "mmtool: warning: macro.fc_hz" in r.stderr and "axis x" in r.stderr and "600" in r.stderr
