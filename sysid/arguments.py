"""Argument checks shared by the physical-parameter estimators (lowpass2, flexure, IdentResult.validate).

Option strings against their allowed values, the ``data`` argument (one
:class:`~mmtool.sysid.experiment.Experiment` or a sequence of them), and the name of an
experiment in messages.
"""

from __future__ import annotations

from typing import Sequence

from ..errors import DataError, OptionError
from .experiment import Experiment

__all__: list[str] = []  # internal to the estimators


def _choice(value: str, allowed: Sequence[str], option: str) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise OptionError(f"{option}: unknown value {value!r}; use one of {', '.join(allowed)}")
    return value


def _experiments(data: Experiment | Sequence[Experiment], model: str) -> list[Experiment]:
    """One Experiment or a sequence of them as a list (Experiment validates its samples and
    holds read-only copies, so nothing here can modify the caller's arrays)."""
    exps = [data] if isinstance(data, Experiment) else list(data) if isinstance(data, (list, tuple)) else None
    if exps is None:
        raise OptionError(f"identify {model}: data must be an Experiment or a sequence of Experiments, "
                          f"got {type(data).__name__}")
    if not exps:
        raise DataError(f"identify {model}: no experiments given; pass at least one recording")
    for i, e in enumerate(exps):
        if not isinstance(e, Experiment):
            raise OptionError(f"identify {model}: item {i} is a {type(e).__name__}, not an Experiment")
    return exps


def _name(e: Experiment, i: int) -> str:
    return e.name or f"experiment {i + 1}"
