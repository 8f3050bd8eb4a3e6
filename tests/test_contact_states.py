"""Contact states: the set of states, the rigid-body modes of free air, the certificate, tuning across
states, the disk-margin floor (docs/tuning.md section 10)."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.architectures.registry import get
from mmtool.cli import app
from mmtool.contract import load_plant
from mmtool.errors import OptionError, PlantError
from mmtool.models import Environment, Plant, parse_contact_states
from mmtool.tuning.contact import (LATERAL_AXES, RIGID_CONSEQUENCES, SOFT_FACTOR,
                                   STIFF_FACTOR, WALL_FACTOR, certify, contact_states, rigid_states)
from mmtool.tuning.interface import SampledInterface
from mmtool.tuning.margins import sampled_loop
from mmtool.tuning.plant import PLANT_INPUTS, physical_plant
from mmtool.tuning.tune import tune

sys.path.insert(0, str(Path(__file__).parent))
from outside_rebuild import FACTORS, rebuilt_poles as _rebuilt_poles  # noqa: E402 -- python-control only

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "data" / "default" / "source_plant.json"
PLANT = load_plant(SOURCE)
AX = PLANT.axis("x")
IFACE = SampledInterface.of(AX.robot, 1000.0, source="test")

#: The unified design mmtool wrote for x before contact states were part of the problem (main 47784f6,
#: `mmtool run data/default/manifest.toml`): stable in contact, unstable in free air.
UNIFIED_CONTACT_ONLY = {"c_F_M": 1574.3247346667247, "c_F_mu": 562.4246369898301, "k_x": 1.2434820493361542,
                        "c_x": -0.9102055962649156, "T_filter": 0.008544410129583038}
LF_MANUAL = {"c_F": 999.9102987690751, "k_p": 33.12762302415479, "k_d": 3.3127623024154795, "T_filter": 0.01}
RB = {"c_F": 2424.0}


# ----------------------------------------------------------------------------- the set of states

@pytest.mark.parametrize("spec, expected", [
    ("all", ("all",)), ("free,contact", ("free", "contact")), (" FREE , 3 ", ("free", 3.0)),
    (["free", 0.1, "contact"], ("free", 0.1, "contact")),
], ids=["all", "free-contact", "spaces-case", "list"])
def test_parse_contact_states(spec, expected):
    assert parse_contact_states(spec) == expected


@pytest.mark.parametrize("spec, match", [
    ("freee", r"--contact-states: 'freee' is not a contact state; give a comma list of free, contact, all"),
    ("0", r"'0': a multiple of the nominal k_env must be finite and > 0 \(free air is 'free'\)"),
    ("-2", r"'-2': a multiple"), ("nan", r"'nan': a multiple"), ("free,,contact", r"'' is not a contact state"),
    ([True], r"True is not a contact state"), (7, r"expected a comma list or a list"),
], ids=["typo", "zero", "negative", "nan", "empty-item", "bool", "int"])
def test_parse_contact_states_refuses(spec, match):
    with pytest.raises(OptionError, match=match):
        parse_contact_states(spec)


def test_default_states_from_physics_and_the_environment_map():
    env_map = [{"k_env": 0.9 * AX.k_env}, {"k_env": 1.2 * AX.k_env}, {"k_env": "bad"}]
    ax = replace(AX, extra={"env_map": env_map})
    st = contact_states(ax, "x")
    assert [s.label for s in st] == ["free air", "soft", "map min", "nominal", "map max", "wall", "stiff"]
    assert [s.factor for s in st] == pytest.approx([0.0, SOFT_FACTOR, 0.9, 1.0, 1.2, WALL_FACTOR, STIFF_FACTOR])
    assert st[0].free and not st[1].free
    # the pressing axis has no wall state; "contact" is the nominal alone; numbers are multiples
    assert "wall" not in [s.label for s in contact_states(AX, "z")] and "z" not in LATERAL_AXES
    assert [s.label for s in contact_states(AX, "x", "contact")] == ["nominal"]
    assert [(s.label, s.k_env) for s in contact_states(AX, "x", "free,5")] == [
        ("free air", 0.0), ("nominal", AX.k_env), ("5 x", 5 * AX.k_env)]


def test_plant_file_and_manifest_carry_contact_states(tmp_path):
    d = json.loads(SOURCE.read_text())
    d["axes"]["x"]["contact_states"] = "free,contact"
    assert [s.label for s in contact_states(Plant.from_dict(d).axis("x"), "x")] == ["free air", "nominal"]
    d["axes"]["x"]["contact_states"] = ["free", -1]
    with pytest.raises(PlantError, match=r"x.contact_states: -1: a multiple of the nominal k_env"):
        Plant.from_dict(d, "p.json")
    from mmtool.sysid.manifest import _parse_setup

    s = _parse_setup({"contact_states": "free,2", "axes": {"z": {"contact_states": "contact"}}}, tmp_path / "m.toml")
    assert s["contact_states"] == ["free", 2.0] and s["axes"]["z"]["contact_states"] == ["contact"]
    with pytest.raises(PlantError, match=r"contact_states.*'hard' is not a contact state"):
        _parse_setup({"contact_states": "hard"}, tmp_path / "m.toml")


# ----------------------------------------------------------------------------- rigid-body modes

@pytest.mark.parametrize("arch, gains, rigid", [
    ("unified", UNIFIED_CONTACT_ONLY, ("x_M",)), ("lf", LF_MANUAL, ("x_M", "xa")), ("rb", RB, ("x_M",)),
], ids=["unified", "lf", "rb"])
def test_rigid_body_modes_of_free_air(arch, gains, rigid):
    spec = get(arch)
    free = replace(AX, env=Environment(0.0))
    for ax, want in ((free, rigid), (AX, ())):
        pp = physical_plant(ax, micro=spec.uses_micro)
        cols = [PLANT_INPUTS.index(c) for c in spec.commands]
        Cy, _ = pp.signal_rows(spec.measurements)
        assert rigid_states(pp.A, pp.B[:, cols], Cy, spec.matrices(gains), pp.states) == want
    # taking them out removes exactly their poles at z = 1: the rest of the spectrum is unchanged
    sl = sampled_loop(free, arch, gains, IFACE)
    assert sl.rigid == rigid
    full = _rebuilt_poles(free, arch, gains)
    near1 = np.abs(full - 1.0) < 1e-6
    assert near1.sum() == len(rigid)
    mine = sl.closed_loop_poles()
    big = lambda p: np.sort_complex(p[np.abs(p) > 0.1])  # noqa: E731 -- the delay line's poles at 0 split numerically
    np.testing.assert_allclose(big(full[~near1]), big(mine), atol=1e-8)
    assert set(rigid) <= set(RIGID_CONSEQUENCES)


# ----------------------------------------------------------------------------- an outside rebuild



@pytest.mark.parametrize("arch, gains, rigid", [("lf", LF_MANUAL, 2), ("rb", RB, 1)], ids=["lf-manual", "rb"])
def test_outside_rebuild_agrees_with_the_certificate(arch, gains, rigid):
    cert = certify(AX, arch, gains, IFACE, [s for s in contact_states(AX, "x")])
    for f in FACTORS:
        p = _rebuilt_poles(replace(AX, env=Environment(f * AX.k_env)), arch, gains)
        at1 = np.abs(p - 1.0) < 1e-6
        assert at1.sum() == (rigid if f == 0 else 0), f
        assert np.max(np.abs(p[~at1])) < 1.0, f
    for sc in cert.states:
        p = _rebuilt_poles(sc.state.axis(AX), arch, gains)
        rest = p[np.abs(p - 1.0) >= 1e-6]
        assert np.max(np.abs(rest)) == pytest.approx(sc.spectral_radius, abs=1e-9)


# ----------------------------------------------------------------------------- the certificate

def test_unified_design_of_the_paper_formulation_is_flagged_unstable_in_free_air():
    cert = certify(AX, "unified", UNIFIED_CONTACT_ONLY, IFACE, contact_states(AX, "x"))
    free = cert.states[0]
    assert free.state.free and not free.stable and free.spectral_radius > 1.003
    assert free.rigid_modes == ("x_M",)
    assert all(s.stable for s in cert.states[1:])
    # the outside rebuild sees the same unstable pole
    p = _rebuilt_poles(replace(AX, env=Environment(0.0)), "unified", UNIFIED_CONTACT_ONLY)
    assert np.max(np.abs(p)) == pytest.approx(free.spectral_radius, abs=1e-9)
    assert not free.margins.stable and all(m.disk_alpha == 0.0 for m in free.margins.loops.values())
    # the stable range starts above free air and reaches the top of the sweep
    (lo, hi), = cert.stable_k_env_range
    assert 0 < lo < SOFT_FACTOR * AX.k_env and hi == pytest.approx(100 * AX.k_env)
    assert "UNSTABLE in free air" in cert.summary()
    d = cert.to_dict()
    assert d["contact_states"][0]["stable"] is False and d["contact_states"][0]["rigid_modes"][0]["state"] == "x_M"


@pytest.mark.slow
def test_default_tuning_holds_in_every_state_and_the_paper_formulation_does_not():
    paper = tune(PLANT, arch="unified", axis="x", contact_states="contact", rel_tol=0.05)
    assert paper.synthesis_states == ("nominal",) and paper.tuned_states == ("nominal",)
    assert not paper.certificate.stable                      # certified in every state all the same
    assert any("UNSTABLE in free air" in w for w in paper.warnings)
    r = tune(PLANT, arch="unified", axis="x", rel_tol=0.05)
    assert r.synthesis_states[:2] == ("nominal", "free air")
    assert r.certificate.stable and r.stable and r.gamma < 1
    assert r.certificate.stable_k_env_range == ((0.0, pytest.approx(100 * AX.k_env)),)
    assert any("entered the synthesis" in n for n in r.notes)
    for f in FACTORS:                                        # the outside rebuild agrees
        p = _rebuilt_poles(replace(AX, env=Environment(f * AX.k_env)), "unified", r.gains)
        at1 = np.abs(p - 1.0) < 1e-6
        assert at1.sum() == (1 if f == 0 else 0) and np.max(np.abs(p[~at1])) < 1.0
    d = r.to_dict()
    assert [s["label"] for s in d["contact_states"]] == ["free air", "soft", "nominal", "wall", "stiff"]
    assert d["stable_all_states"] is True and d["synthesis_contact_states"][0] == "nominal"


# ----------------------------------------------------------------------------- the disk-margin floor

def test_manual_lf_is_warned_about_never_refused():
    r = tune(PLANT, arch="lf", axis="x", method="manual", min_disk_margin=0.9)
    assert r.gains == pytest.approx(tune(PLANT, arch="lf", axis="x", method="manual", contact_states="contact").gains)
    low = [w for w in r.warnings if "macro loop's disk margin is below 0.4" in w]
    assert low and "nominal" in low[0]


def test_the_disk_margin_floor_is_a_requirement_of_the_tuning(tmp_path):
    # no design meets an alpha this close to 2 (no feedback at all): exit 3, the loop named, no file
    res = CliRunner().invoke(app, ["tune", str(SOURCE), "--arch", "rb", "--min-disk-margin", "1.99", "--tol", "0.2",
                                   "--quiet", "--json", str(tmp_path / "t.json")])
    assert res.exit_code == 3, res.output
    assert "macro loop's disk margin" in res.output and "--min-disk-margin 1.99" in res.output
    assert "relax it (--min-disk-margin)" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "t.json").exists()


@pytest.mark.parametrize("args, match", [
    (["--contact-states", "sliding"], r"--contact-states: 'sliding' is not a contact state"),
    (["--min-disk-margin", "2.5"], r"--min-disk-margin 2.5: outside \[0, 2\)"),
    (["--min-disk-margin", "0"], r"--min-disk-margin 0.0: the balanced disk margin"),
], ids=["bad-state", "alpha-too-large", "alpha-zero"])
def test_cli_refuses_bad_contact_options(args, match):
    res = CliRunner().invoke(app, ["tune", str(SOURCE), "--arch", "rb", "--quiet"] + args)
    assert res.exit_code == 2 and "Traceback" not in res.output
    import re

    assert re.search(match, res.output), res.output


def test_cli_summary_and_warnings_on_stderr(tmp_path):
    res = CliRunner().invoke(app, ["tune", str(SOURCE), "--arch", "lf", "--method", "manual", "--quiet",
                                   "--json", str(tmp_path / "lf.json")])
    assert res.exit_code == 0, res.output
    assert "contact states: stable in all 5 contact states" in res.stdout
    assert "mmtool: warning: lf on axis x: the macro loop's disk margin is below 0.4" in res.stderr
    d = json.loads((tmp_path / "lf.json").read_text())
    a = d["axes"]["x"] if "axes" in d else d
    assert [s["label"] for s in a["contact_states"]][0] == "free air"
    assert {r["state"] for r in a["contact_states"][0]["rigid_modes"]} == {"x_M", "xa"}
