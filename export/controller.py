"""The discretized controller of a tune (or gains) JSON: ``mmtool export``.

:func:`export_controller` reads the gains of every axis of a tune JSON (one axis, the
``--axis all`` form, or a hand-written gains file) and discretizes each axis's blocks at
one sample rate with :func:`mmtool.architectures.discrete.discretize` (Tustin, started
from rest: :data:`~mmtool.architectures.discrete.INITIAL_STATE`).  The result,
:class:`ControllerExport`, is written as JSON, CSV, ``.mat`` or C by :func:`write_export`
(``docs/contract.md``, ``mmtool export``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..architectures.discrete import INITIAL_STATE, DiscreteController, discretize
from ..architectures.registry import get
from ..architectures.spec import COMMANDS, SIGNALS
from ..io import check_writable  # noqa: F401 - part of this module's interface (its home: mmtool.io)
from ..contract import read_gains
from ..errors import OptionError
from ..io import atomic_write_text, read_json, write_json

__all__ = ["FORMATS", "ControllerExport", "export_controller", "write_export", "output_paths", "check_writable"]

#: Formats of :func:`write_export`.
FORMATS = ("json", "csv", "mat", "c")

#: The difference equation every block runs (``b``, ``a`` in powers of ``z^-1``, ``a[0] = 1``).
FORM = "y[k] = b0 x[k] + b1 x[k-1] + ... - a1 y[k-1] - ... (b, a in powers of z^-1)"


@dataclass(frozen=True)
class ControllerExport:
    """The discretized controller of every exported axis.

    Attributes
    ----------
    source : str
        The tune or gains JSON it came from.
    arch : str
        Architecture.
    rate_hz : float
        Controller sample rate [Hz].
    gains : mapping str -> dict
        Axis -> contract gains (SI units; ``inf`` is an infinite damper).
    axes : mapping str -> DiscreteController
        Axis -> its discretized blocks (axis ``"*"``: a gains file without an axis).
    """

    source: str
    arch: str
    rate_hz: float
    gains: Mapping[str, Mapping[str, float]]
    axes: Mapping[str, DiscreteController]

    @property
    def warnings(self) -> tuple[str, ...]:
        """Every axis's discretization warnings, prefixed with the axis."""
        return tuple(f"axis {a}: {w}" for a, c in self.axes.items() for w in c.warnings)

    def signals(self) -> dict[str, dict[str, Any]]:
        """The measured signals the blocks read: ``{name: {unit, formula}}`` (``docs/conventions.md``)."""
        used = dict.fromkeys(b.input for c in self.axes.values() for b in c.blocks)
        out = {}
        for name in used:
            unit, terms = SIGNALS[name]
            formula = " ".join(("+ " if c > 0 else "- ") + s for s, c in terms.items()).removeprefix("+ ")
            out[name] = {"unit": unit, "formula": formula}
        return out

    def to_dict(self) -> dict[str, Any]:
        """The export JSON (``docs/contract.md``, ``mmtool export``)."""
        units = get(self.arch).units
        return {
            "source": self.source,
            "arch": self.arch,
            "rate_hz": self.rate_hz,
            "period_s": 1.0 / self.rate_hz,
            "method": "tustin",
            "form": FORM,
            "initial_state": INITIAL_STATE,
            "signals": self.signals(),
            "commands": {c: {"unit": "m/s"} for c in COMMANDS},
            "axes": {a: {"gains": dict(self.gains[a]), "units": {k: units[k] for k in self.gains[a]},
                         "blocks": {b.name: b.to_dict() for b in c.blocks},
                         "warnings": list(c.warnings)}
                     for a, c in self.axes.items()},
        }

    def to_csv(self) -> str:
        """One row per block: ``axis, block, input, output, law, rate_hz, order, b0.., a0..``
        (coefficients beyond a block's order are empty)."""
        rows = [(a, b) for a, c in self.axes.items() for b in c.blocks]
        n = max((len(b.a) for _, b in rows), default=1)
        head = ["axis", "block", "input", "output", "law", "rate_hz", "order"]
        head += [f"b{i}" for i in range(n)] + [f"a{i}" for i in range(n)]

        def cell(v: Any) -> str:
            s = repr(v) if isinstance(v, float) else str(v)
            return f'"{s}"' if any(ch in s for ch in ',"') else s

        lines = [",".join(head)]
        for a, b in rows:
            pad = [""] * (n - len(b.a))
            vals = [a, b.name, b.input, b.output, b.law, self.rate_hz, len(b.a) - 1]
            vals += list(b.b) + pad + list(b.a) + pad
            lines.append(",".join(cell(v) for v in vals))
        return "\n".join(lines) + "\n"


def export_controller(path: str | os.PathLike, rate_hz: float, *, axis: str | None = None) -> ControllerExport:
    """Discretize the controller of every axis of a tune or gains JSON at ``rate_hz``.

    Parameters
    ----------
    path : path-like
        A ``mmtool tune --json`` result (one axis or ``--axis all``) or a gains file
        ``{"arch", "gains"}`` (``docs/contract.md`` section 4.6).
    rate_hz : float
        Controller sample rate [Hz], > 0; every filter pole must lie below its Nyquist
        frequency ``rate_hz / 2``.
    axis : str, optional
        Export this axis only; ``None`` or ``"all"``: every axis of the file.

    Raises
    ------
    DataError
        Not a tune or gains file, or no gains in it (the message names the file and key).
    OptionError
        A rate that is not > 0, a filter pole at or above its Nyquist frequency (a discrete
        pole would alias), an axis not in the file.
    """
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not (
            math.isfinite(rate_hz) and rate_hz > 0):
        raise OptionError(f"--rate: must be a sample rate > 0 Hz, got {rate_hz!r}; e.g. --rate 1000")
    gf = read_gains(path)
    src = str(path)
    if axis is None or axis == "all":
        gains = dict(gf.gains)
    elif axis in gf.gains:
        gains = {axis: gf.gains[axis]}
    elif "*" in gf.gains:  # a gains file without an axis: its gains apply to every axis
        gains = {axis: gf.gains["*"]}
    else:
        raise OptionError(f"--axis {axis!r}: not in {src} (have: {', '.join(gf.gains)}); "
                          "use one of those or --axis all")
    bandwidth = _bandwidths(path)
    axes = {a: discretize(gf.arch, g, float(rate_hz), bandwidth_hz=bandwidth.get(a), source="--rate",
                          gains_source=src if a == "*" else f"{src} (axis {a})")
            for a, g in gains.items()}
    return ControllerExport(source=src, arch=gf.arch, rate_hz=float(rate_hz),
                            gains={a: dict(g) for a, g in gains.items()}, axes=axes)


def _bandwidths(path: str | os.PathLike) -> dict[str, float]:
    """``{axis: bandwidth_hz}`` of a tune JSON (empty for a gains file); for the warnings only."""
    d = read_json(path, "tune JSON")
    entries = d.get("axes", {}) if "gains" not in d else {str(d.get("axis", "*")): d}
    out = {}
    for a, r in entries.items() if isinstance(entries, Mapping) else ():
        bw = r.get("bandwidth_hz") if isinstance(r, Mapping) else None
        if isinstance(bw, (int, float)) and not isinstance(bw, bool) and math.isfinite(bw):
            out[str(a)] = float(bw)
    return out


def output_paths(out: str | os.PathLike, fmt: str) -> tuple[Path, ...]:
    """The files :func:`write_export` writes for ``--out out`` in format ``fmt``.

    ``c`` writes a header and a source file: ``out`` with the suffixes ``.h`` and ``.c``
    (a given ``.c`` or ``.h`` suffix is replaced); the other formats write ``out``.
    """
    out = Path(out)
    if fmt not in FORMATS:
        raise OptionError(f"--format {fmt!r}: unknown; use one of {', '.join(FORMATS)}")
    if fmt == "c":
        base = out.with_suffix("") if out.suffix.lower() in (".c", ".h") else out
        return (base.with_name(base.name + ".h"), base.with_name(base.name + ".c"))
    return (out,)


def write_export(export: ControllerExport, out: str | os.PathLike, fmt: str) -> tuple[Path, ...]:
    """Write ``export`` to ``out`` as ``fmt`` (:data:`FORMATS`), atomically; returns the files.

    Every file's content is built before the first one is written.

    Raises
    ------
    OptionError
        An unknown format.
    DataError
        An output that cannot be written (missing folder, no permission, a folder).
    """
    paths = output_paths(out, fmt)
    if fmt == "json":
        return (write_json(paths[0], export.to_dict()),)
    if fmt == "csv":
        return (atomic_write_text(paths[0], export.to_csv()),)
    if fmt == "mat":
        from .mat import write_mat

        return (write_mat(paths[0], export.to_dict()),)
    from .c_code import c_sources

    header, source = c_sources(export, header_name=paths[0].name)
    for p in paths:  # both in one folder: check it before writing either
        check_writable(p)
    return (atomic_write_text(paths[0], header), atomic_write_text(paths[1], source))


