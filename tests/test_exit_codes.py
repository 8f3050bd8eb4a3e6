"""docs/errors.md has one table of exit statuses and one of error classes; walk both against
mmtool.errors (and the statuses the CLI uses for what is not an MMToolError)."""

from __future__ import annotations

import re
from pathlib import Path

import mmtool.errors as errors

DOC = (Path(__file__).resolve().parents[1] / "docs" / "errors.md").read_text()


def _table(title: str) -> list[list[str]]:
    sec = DOC.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in sec.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows[1:]]  # without the header


def test_the_exit_status_table_is_the_code():
    rows = _table("Exit statuses")
    documented = {int(r[0]): re.findall(r"`(\w+)`", r[2]) for r in rows}
    constants = {getattr(errors, n): n for n in errors.__all__ if n.startswith("EXIT_")}
    assert set(documented) == {0} | set(constants), "a status in the code or the docs only"
    for status, classes in documented.items():
        for name in classes:
            if name == "KeyboardInterrupt":
                assert status == errors.EXIT_INTERRUPTED
            elif name != "OptionError" or status == 2:
                assert getattr(errors, name).exit_code == status, (name, status)
    classes = [getattr(errors, n) for n in errors.__all__ if isinstance(getattr(errors, n), type)]
    raised = {n for names in documented.values() for n in names}
    assert {c.__name__ for c in classes if c is not errors.MMToolError} <= raised


def test_the_error_class_table_is_the_code():
    rows = _table("Error classes (`mmtool.errors`)")
    seen = set()
    for name, bases, code, _ in (r[:4] for r in rows):
        cls = getattr(errors, name.strip("`"))
        seen.add(cls)
        assert int(code) == cls.exit_code, name
        want = [b.strip("` ") for b in bases.split(",")]
        assert [b.__name__ for b in cls.__bases__] == want, name
    assert seen == {getattr(errors, n) for n in errors.__all__ if isinstance(getattr(errors, n), type)}


import pytest  # noqa: E402


@pytest.mark.parametrize("exc, status", [(errors.DataError, 1), (errors.PlantError, 1), (errors.OptionError, 2),
                                         (errors.ConvergenceError, 3), (errors.InfeasibleError, 3),
                                         (errors.UnstableError, 3), (ZeroDivisionError, 4), (KeyboardInterrupt, 130)],
                         ids=lambda v: getattr(v, "__name__", str(v)))
def test_each_exception_gives_its_documented_status(tmp_path, monkeypatch, exc, status):
    from typer.testing import CliRunner

    import mmtool.sysid.excitation as excitation
    from mmtool.cli import app

    documented = {int(r[0]) for r in _table("Exit statuses")}
    assert status in documented

    def broken(**kwargs):
        raise exc("boom")

    monkeypatch.setattr(excitation, "chirp", broken)
    res = CliRunner().invoke(app, ["-q", "chirp", str(tmp_path / "s.csv"), "--f0", "1", "--f1", "20", "--duration", "2",
                                   "--rate", "1000", "--amplitude", "0.1"])
    assert res.exit_code == status, res.output
    assert len(res.stderr.splitlines()) == 1 and res.stderr.startswith("mmtool: error: ")
