"""Compare a ``--mat`` file with the JSON document it mirrors (the mapping of mmtool.export.mat)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from mmtool.export.mat import field_name


def _same(m: Any, j: Any, where: str) -> None:
    if isinstance(j, dict):
        assert isinstance(m, dict), f"{where}: expected a struct, got {type(m).__name__}"
        seen = set()
        for k, v in j.items():
            name = field_name(k)
            assert name not in seen, f"{where}: clashing field {name}"  # no clash in mmtool's JSON
            seen.add(name)
            assert name in m, f"{where}: field {name} ({k!r}) missing"
            _same(m[name], v, f"{where}.{k}")
        assert set(m) == seen, f"{where}: extra fields {set(m) - seen}"
        return
    if j is None:
        assert np.size(m) == 0, f"{where}: null must be an empty matrix, got {m!r}"
        return
    if isinstance(j, bool):
        assert bool(m) is j, f"{where}: {m!r} != {j!r}"
        return
    if isinstance(j, (int, float)):
        assert float(m) == float(j), f"{where}: {m!r} != {j!r}"
        return
    if isinstance(j, str):
        if j == "":  # an empty char array reads back as an empty array
            assert np.size(m) == 0, f"{where}: {m!r} != ''"
            return
        assert isinstance(m, str) and m == j, f"{where}: {m!r} != {j!r}"
        return
    assert isinstance(j, list)
    nums = all(x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in j)
    if j and nums:
        got = np.atleast_1d(np.asarray(m, dtype=float)).ravel()
        want = np.array([math.nan if x is None else float(x) for x in j])
        assert got.shape == want.shape and np.array_equal(got, want, equal_nan=True), f"{where}: {got} != {want}"
        return
    if j and all(isinstance(r, list) and r and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                   for x in r) for r in j) and len({len(r) for r in j}) == 1:
        got = np.asarray(m, dtype=float).reshape(len(j), len(j[0]))
        assert np.array_equal(got, np.array(j, dtype=float)), f"{where}: matrix differs"
        return
    if not j:
        assert np.size(m) == 0, f"{where}: empty list must be empty, got {m!r}"
        return
    items = list(m) if isinstance(m, (list, np.ndarray)) and not (len(j) == 1 and isinstance(m, (dict, str))) else [m]
    assert len(items) == len(j), f"{where}: {len(items)} cells, expected {len(j)}"
    for i, (a, b) in enumerate(zip(items, j)):
        _same(a, b, f"{where}[{i}]")


def assert_mat_matches_json(path: str | Path, doc: dict) -> None:
    """Every key and value of ``doc`` is in the .mat file ``path`` (read with ``simplify_cells``)."""
    mat = scipy.io.loadmat(path, simplify_cells=True)
    mat = {k: v for k, v in mat.items() if not k.startswith("__")}
    _same(mat, doc, Path(path).name)
