"""The architectures mmtool knows, by name: the paper's three, and any registered later.

Adding an architecture is one :class:`~mmtool.architectures.spec.Architecture` passed to
:func:`register`; tuning, export, emulation and the file formats derive from it.
"""

from __future__ import annotations

from typing import Any, Mapping

from ..errors import OptionError
from .paper import PAPER_ARCHITECTURES
from .spec import Architecture

__all__ = ["register", "unregister", "get", "names", "check_gains"]

_REGISTRY: dict[str, Architecture] = {a.name: a for a in PAPER_ARCHITECTURES}


def register(arch: Architecture, *, replace: bool = False) -> Architecture:
    """Make ``arch`` known by its name (``replace=True`` overwrites one of the same name)."""
    if not isinstance(arch, Architecture):
        raise OptionError(f"register: expected an Architecture, got {type(arch).__name__}")
    if arch.name in _REGISTRY and not replace:
        raise OptionError(f"architecture {arch.name!r} is registered already; pass replace=True")
    _REGISTRY[arch.name] = arch
    return arch


def unregister(name: str) -> None:
    """Forget a registered architecture (the paper's three cannot be removed)."""
    if name in {a.name for a in PAPER_ARCHITECTURES}:
        raise OptionError(f"architecture {name!r} is one of the paper's and cannot be unregistered")
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """Names of the known architectures, the paper's first."""
    return tuple(_REGISTRY)


def get(arch: str | Architecture, *, source: str = "--arch") -> Architecture:
    """The architecture named ``arch`` (an :class:`Architecture` is returned as is).

    Raises
    ------
    OptionError
        Unknown name; the message names ``source`` and lists the known ones.
    """
    if isinstance(arch, Architecture):
        return arch
    if not isinstance(arch, str) or arch not in _REGISTRY:
        raise OptionError(f"{source}: architecture {arch!r} unknown; use one of {', '.join(_REGISTRY)}")
    return _REGISTRY[arch]


def check_gains(arch: str | Architecture, gains: Any, *, source: str = "gains") -> dict[str, float]:
    """Validate the contract gains of ``arch`` (:meth:`Architecture.check_gains`); an unknown
    architecture is refused naming ``source``."""
    return get(arch, source=source).check_gains(gains, source=source)
