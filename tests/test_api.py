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
