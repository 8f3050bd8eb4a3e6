"""`mmtool export`: the discretized controller as JSON, CSV, .mat and C (docs/contract.md, "mmtool export").

The C code is compiled (when a C compiler is present), driven with the measurements an
emulator run recorded, and must give the commands the emulator's controller gave, to 1e-12.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from mmtool.architectures.discrete import INITIAL_STATE, discretize
from mmtool.cli import app
from mmtool.emulator.controllers import ArchitectureController
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig
from mmtool.errors import DataError, OptionError
from mmtool.export.c_code import c_prefix
from mmtool.export.controller import export_controller, write_export
from mmtool.export.mat import field_name
from mmtool.models import default_plant

sys.path.insert(0, str(Path(__file__).parent))
from mat_compare import assert_mat_matches_json  # noqa: E402

runner = CliRunner()

GAINS = {
    "unified": {"c_F_M": 2000.0, "c_F_mu": 300.0, "k_x": 20.0, "c_x": 0.5, "T_filter": 0.004},
    "lf": {"c_F": 999.0646055706571, "k_p": 33.20901034056699, "k_d": 3.3209010340566993, "T_filter": 0.01},
    "rb": {"c_F": 2243.2921807013086},
}


def _gains_file(tmp_path: Path, arch: str, axis: str | None = "x") -> Path:
    p = tmp_path / f"{arch}.json"
    d = {"arch": arch, "gains": GAINS[arch]}
    if axis:
        d["axis"] = axis
    p.write_text(json.dumps(d))
    return p


def _all_axes_file(tmp_path: Path) -> Path:
    p = tmp_path / "unified_all.json"
    g = GAINS["unified"]
    axes = {a: {"arch": "unified", "axis": a, "gains": {**g, "k_x": g["k_x"] * (1 + i)}, "bandwidth_hz": 5.0}
            for i, a in enumerate("xyz")}
    p.write_text(json.dumps({"arch": "unified", "method": "hinf", "axes": axes}))
    return p


def test_export_json_has_every_block_with_signals_rate_and_initial_state(tmp_path):
    out = tmp_path / "ctrl.json"
    res = runner.invoke(app, ["export", str(_gains_file(tmp_path, "unified")), "--rate", "1000", "--out", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["rate_hz"] == 1000.0 and d["period_s"] == 1e-3 and d["method"] == "tustin"
    assert d["initial_state"] == INITIAL_STATE
    assert d["signals"]["e_F"] == {"unit": "N", "formula": "F_des - F"}
    blocks = d["axes"]["x"]["blocks"]
    assert list(blocks) == ["force_macro", "force_micro", "position_micro"]
    assert blocks["position_micro"]["input"] == "xp_des - xp" and blocks["position_micro"]["output"] == "u_a"
    ref = discretize("unified", GAINS["unified"], 1000.0)
    for b in ref.blocks:
        assert blocks[b.name]["b"] == list(b.b) and blocks[b.name]["a"] == list(b.a)
    assert d["axes"]["x"]["gains"] == GAINS["unified"]
    assert "3 blocks" in res.stdout and "wrote" in res.stdout


def test_export_all_axes_exports_every_axis_and_one_axis_on_request(tmp_path):
    src = _all_axes_file(tmp_path)
    ex = export_controller(src, 2000.0)
    assert list(ex.axes) == ["x", "y", "z"]
    assert ex.axes["y"].blocks[2].b != ex.axes["x"].blocks[2].b  # each axis its own gains
    one = export_controller(src, 2000.0, axis="z")
    assert list(one.axes) == ["z"] and one.axes["z"] == ex.axes["z"]
    out = tmp_path / "all.csv"
    res = runner.invoke(app, ["export", str(src), "--rate", "2000", "--format", "csv", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = out.read_text().splitlines()
    assert rows[0] == "axis,block,input,output,law,rate_hz,order,b0,b1,a0,a1"
    assert len(rows) == 1 + 3 * 3 and rows[1].startswith("x,force_macro,e_F,u_M,")
    last = rows[-1].split(",")
    zb = ex.axes["z"].blocks[2]
    assert last[:2] == ["z", "position_micro"] and [float(v) for v in last[7:]] == [*zb.b, *zb.a]


def test_export_mat_round_trip_matches_the_json(tmp_path):
    src = _all_axes_file(tmp_path)
    j, m = tmp_path / "c.json", tmp_path / "c.mat"
    res = runner.invoke(app, ["export", str(src), "--rate", "1000", "--out", str(j), "--mat", str(m)])
    assert res.exit_code == 0, res.output
    doc = json.loads(j.read_text())
    assert_mat_matches_json(m, doc)
    mat = scipy.io.loadmat(m, simplify_cells=True)
    blk = mat["axes"]["y"]["blocks"]["position_micro"]
    assert np.array_equal(blk["b"], doc["axes"]["y"]["blocks"]["position_micro"]["b"])
    assert mat["signals"][field_name("xp_des - xp")]["formula"] == "xp_des - xp"
    # --format mat writes the same file content as --mat
    m2 = tmp_path / "c2.mat"
    assert runner.invoke(app, ["export", str(src), "--rate", "1000", "--out", str(m2)]).exit_code == 0
    assert_mat_matches_json(m2, doc)


@pytest.mark.parametrize("args, code, match", [
    (["--rate", "60"], 2, r"filter pole of block 'position_micro' at 39\.79 Hz lies at or above the Nyquist "
                          r"frequency 30 Hz"),
    (["--rate", "0"], 2, r"--rate 0: outside \(0, 1e\+06\] Hz"),
    (["--rate", "1000", "--format", "xml"], 2, r"--format 'xml': unknown; use one of json, csv, mat, c"),
    (["--rate", "1000", "--axis", "q"], 2, r"--axis 'q': not in .*have: x"),
])
def test_export_bad_options_one_line_and_nothing_written(tmp_path, args, code, match):
    out = tmp_path / "ctrl.json"
    res = runner.invoke(app, ["export", str(_gains_file(tmp_path, "unified")), "--out", str(out), *args])
    assert res.exit_code == code, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mmtool: error: ")
    assert re.search(match, lines[0]), lines[0]
    assert list(tmp_path.iterdir()) == [tmp_path / "unified.json"]


def test_export_bad_files_and_outputs(tmp_path):
    nog = tmp_path / "nog.json"
    nog.write_text(json.dumps({"arch": "rb", "axis": "x", "bandwidth_hz": 1.5}))
    with pytest.raises(DataError, match=r"nog\.json: missing key 'gains'"):
        export_controller(nog, 1000.0)
    res = runner.invoke(app, ["export", str(nog), "--rate", "1000", "--out", str(tmp_path / "o.c")])
    assert res.exit_code == 1 and "missing key 'gains'" in res.stderr
    src = _gains_file(tmp_path, "lf")
    with pytest.raises(OptionError, match=r"lies at or above the Nyquist frequency 10 Hz"):
        export_controller(src, 20.0)
    ex = export_controller(src, 1000.0)
    with pytest.raises(DataError, match=r"folder .*missing does not exist; create it"):
        write_export(ex, tmp_path / "missing" / "ctrl", "c")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not (ro / "probe").parent.stat().st_mode & 0o200:
            res = runner.invoke(app, ["export", str(src), "--rate", "1000", "--format", "c", "--out", str(ro / "k")])
            if res.exit_code != 0:  # root may write anyway
                assert res.exit_code == 1 and "cannot write" in res.stderr and not list(ro.iterdir())
        res = runner.invoke(app, ["export", str(src), "--rate", "1000", "--out", str(tmp_path / "k.json"),
                                  "--mat", str(tmp_path / "nowhere" / "k.mat")])
        assert res.exit_code == 1 and "nowhere does not exist" in res.stderr
        assert not (tmp_path / "k.json").exists()  # an unwritable --mat: nothing written
    finally:
        ro.chmod(0o700)
    res = runner.invoke(app, ["export", str(src), "--rate", "1000", "--out", str(tmp_path / "k.txt")])
    assert res.exit_code == 2 and "has no known suffix" in res.stderr


# --------------------------------------------------------------------------- C code

_DRIVER = r"""
#include <stdio.h>
#include "ctrl.h"
int main(void)
{
    %(T)s c;
    double F_des, F, xp_des, xp, u_M, u_a;
    %(P)s_init(&c);
    while (scanf("%%lf %%lf %%lf %%lf", &F_des, &F, &xp_des, &xp) == 4) {
        %(P)s_step(&c, F_des, F, xp_des, xp, &u_M, &u_a);
        printf("%%.17g %%.17g\n", u_M, u_a);
    }
    return 0;
}
"""


def _recorded_run(arch: str, gains: dict, rate_hz: float):
    """An emulated closed-loop contact run: what the controller measured and what it commanded."""
    ax = default_plant().axis("x")
    em = AxisEmulator(ax, EmulatorConfig(dt=1.0 / rate_hz, noise_F=0.05, noise_xp=2e-7))
    n = int(0.4 * rate_hz)
    t = np.arange(n) / rate_hz
    F_des = 10.0 + 5.0 * (t > 0.1) + 2.0 * np.sin(2 * np.pi * 7 * t)
    xp_des = 1e-4 * np.sin(2 * np.pi * 3 * t)
    ctrl = ArchitectureController(arch, gains, dt=1.0 / rate_hz, F_des=F_des, xp_des=xp_des)
    rec = em.run(ctrl, n / rate_hz, surface=em.surface_for_preload(10.0), seed=3)
    m = rec.measured
    return np.column_stack([F_des, m["F"], xp_des, m["xp"]]), np.column_stack([rec.commands["u_M"], rec.commands["u_a"]])


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler")
@pytest.mark.parametrize("arch, rate_hz", [("unified", 2000.0), ("lf", 1000.0), ("rb", 1000.0)])
def test_compiled_c_matches_the_emulators_controller(tmp_path, arch, rate_hz):
    cc = shutil.which("gcc") or shutil.which("cc")
    src = _gains_file(tmp_path, arch)
    res = runner.invoke(app, ["export", str(src), "--rate", f"{rate_hz:g}", "--format", "c",
                              "--out", str(tmp_path / "ctrl")])
    assert res.exit_code == 0, res.output
    header = (tmp_path / "ctrl.h").read_text()
    assert "malloc" not in header + (tmp_path / "ctrl.c").read_text() and "#include <" not in header
    pre = c_prefix(arch, "x")
    (tmp_path / "main.c").write_text(_DRIVER % {"T": pre + "_t", "P": pre})
    exe = tmp_path / "ctrl_test"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe),
                    str(tmp_path / "main.c"), str(tmp_path / "ctrl.c")], check=True, capture_output=True)
    inputs, commands = _recorded_run(arch, GAINS[arch], rate_hz)
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in inputs) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    got = np.array([[float(v) for v in line.split()] for line in out.splitlines()])
    assert got.shape == commands.shape
    scale = max(np.max(np.abs(commands)), 1e-300)
    print(f"{arch}: max abs difference C vs emulator {np.max(np.abs(got - commands)):.3g} m/s (scale {scale:.3g})")
    assert np.max(np.abs(got - commands)) <= 1e-12 * scale
    assert np.max(np.abs(commands)) > 0  # the run did drive the commands


def test_c_code_for_every_axis_of_an_all_axes_file(tmp_path):
    ex = export_controller(_all_axes_file(tmp_path), 1000.0)
    files = write_export(ex, tmp_path / "all.c", "c")
    assert [f.name for f in files] == ["all.h", "all.c"]
    h = files[0].read_text()
    for a in "xyz":
        assert f"void mmtool_unified_{a}_step(mmtool_unified_{a}_t *c," in h
        assert f"#define MMTOOL_UNIFIED_{a.upper()}_RATE_HZ 1000.0" in h
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc:
        subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-c", "-o", str(tmp_path / "all.o"), str(files[1])],
                       check=True, capture_output=True)


def test_mat_files_are_byte_identical_for_equal_content(tmp_path):
    import time

    from mmtool.export.mat import write_mat

    doc = export_controller(_all_axes_file(tmp_path), 1000.0).to_dict()
    a = write_mat(tmp_path / "a.mat", doc)
    time.sleep(1.1)  # the MAT header's default text holds the time in seconds
    b = write_mat(tmp_path / "b.mat", doc)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes()[:116].rstrip() == b"MATLAB 5.0 MAT-file, written by mmtool (docs/contract.md section 4.10)"
    assert_mat_matches_json(a, json.loads(json.dumps(doc)))
