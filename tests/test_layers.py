"""The folder listing is the architecture: imports flow one way.

``cli -> pipeline -> reports -> study -> tuning | emulator -> sysid | export -> contract ->
architectures | bag -> lti | models | io -> errors | progress`` (README, "Layout").  A module
may import its own component and components of a lower layer only; tuning and emulator
are siblings and do not import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYER = {"errors": 0, "progress": 0, "processes": 0,
         "limits": 1, "io": 1, "models": 1, "lti": 1, "architectures": 2, "bag": 2,
         "contract": 3, "sysid": 4, "export": 4, "tuning": 5, "emulator": 5,
         "study": 6, "reports": 7, "pipeline": 8, "cli": 9, "__main__": 10}


def _sources() -> list[Path]:
    out = []
    for name in LAYER:
        p = ROOT / name
        out += sorted(p.rglob("*.py")) if p.is_dir() else [ROOT / f"{name}.py"]
    return [p for p in out if p.exists()]


def _imports(path: Path) -> set[str]:
    """Top-level mmtool components imported by ``path`` (relative and absolute imports)."""
    rel = path.relative_to(ROOT)
    pkg = list(rel.parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = pkg[: len(pkg) - (node.level - 1)]
            parts = base + (node.module.split(".") if node.module else [])
            found.add(parts[0] if parts else node.names[0].name)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mmtool."):
            found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("mmtool."))
    return found


def test_every_component_has_a_layer():
    components = {p.stem for p in ROOT.glob("*.py") if p.stem != "__init__"}
    components |= {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()
                   and p.name not in ("tests", "benchmarks")}
    assert components <= set(LAYER), f"give {sorted(components - set(LAYER))} a layer in this test and the README"


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_flow_one_way(path):
    src = path.relative_to(ROOT).parts[0].removesuffix(".py")
    wrong = sorted(t for t in _imports(path) - {src} if t in LAYER and LAYER[t] >= LAYER[src])
    assert not wrong, f"{path.relative_to(ROOT)} (layer {LAYER[src]}) imports {wrong} of a layer at or above it"


def test_package_init_imports_no_component_at_import_time():
    """``mmtool/__init__.py`` (the public API, ``docs/api.md``) names modules of every layer but
    loads them only on first use (PEP 562 ``__getattr__``), so importing mmtool imports none."""
    tree = ast.parse((ROOT / "__init__.py").read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert all(isinstance(n, ast.ImportFrom) and n.module == "__future__" for n in top), \
        "mmtool/__init__.py imports at module level; load names in __getattr__"
    import mmtool

    assert {m.split(".")[0] for m, _ in mmtool._API.values()} <= set(LAYER)
