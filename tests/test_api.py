"""The public Python API (docs/api.md): lazy names, and the documentation's examples as doctests."""

from __future__ import annotations

import doctest
import subprocess
import sys
from pathlib import Path

import pytest

import mmtool

ROOT = Path(__file__).resolve().parents[1]


def test_every_public_name_resolves_and_is_listed():
    assert mmtool.__all__ == sorted(mmtool.__all__)
    for name in mmtool.__all__:
        assert getattr(mmtool, name) is not None, name
    assert set(mmtool.__all__) <= set(dir(mmtool))
    with pytest.raises(AttributeError, match="module 'mmtool' has no attribute 'nope'"):
        mmtool.nope  # noqa: B018


def test_import_mmtool_is_cheap_and_loads_names_on_first_use():
    code = ("import sys, mmtool; heavy = [m for m in ('numpy', 'scipy', 'control', 'casadi', 'mmtool.tuning') "
            "if m in sys.modules]; print(heavy); mmtool.default_plant; print('mmtool.models' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.split("\n")[:2] == ["[]", "True"], r.stdout + r.stderr


def test_the_api_names_are_the_library_objects():
    from mmtool.contract import load_plant
    from mmtool.tuning.tune import tune

    assert mmtool.tune is tune and mmtool.load_plant is load_plant


def test_docs_api_examples_run():
    """Every example of docs/api.md (a few seconds: one rb tune)."""
    res = doctest.testfile(str(ROOT / "docs" / "api.md"), module_relative=False,
                           optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert res.attempted > 30 and res.failed == 0, f"{res.failed} of {res.attempted} examples of docs/api.md failed"


def test_to_control_of_models_controllers_and_discrete_blocks():
    import numpy as np

    ax = mmtool.default_plant().axis("x")
    G = ax.macro.to_control(input="u_M", output="v_M")
    assert G.input_labels == ["u_M"] and G.output_labels == ["v_M"]
    assert np.allclose(G.num[0][0], ax.macro.num_den()[0]) and np.allclose(G.den[0][0], ax.macro.num_den()[1])
    tfs = ax.transfer_functions()
    assert tfs["flexure"]["den"] == [ax.flexure.m, ax.flexure.c, ax.flexure.k + ax.k_env]
    gains = {"c_F": 1000.0, "k_p": 30.0, "k_d": 3.0, "T_filter": 0.01}
    K = mmtool.architecture("lf").to_control(gains)
    assert K.input_labels == ["e_F", "xp - xp_des"] and K.output_labels == ["u_M", "u_a"]
    w = 2j * np.pi * 7.0
    Kw = K(w)
    assert Kw[1, 0] == pytest.approx(1e-3) and Kw[0, 1] == pytest.approx(30.0 + 3.0 * w / (0.01 * w + 1.0))
    d = mmtool.discretize("lf", gains, 1000.0)
    Kd = d.to_control()
    assert Kd.dt == 1e-3 and Kd.input_labels == K.input_labels and Kd.output_labels == K.output_labels
    f = np.array([0.5, 7.0, 120.0])
    z = np.exp(2j * np.pi * f / 1000.0)
    for b in d.blocks:
        i, o = Kd.input_labels.index(b.input), Kd.output_labels.index(b.output)
        assert np.allclose([Kd(zk)[o, i] for zk in z], b.freqresp(f, 1000.0), rtol=1e-10)
        blk = b.to_control(1000.0)
        assert blk.input_labels == [b.input] and np.allclose([blk(zk) for zk in z], b.freqresp(f, 1000.0))
