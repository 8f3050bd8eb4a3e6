"""Closed loops of one axis: the in-contact plant with an architecture's LTI controller.

The controller is the one the architecture specification derives
(:meth:`mmtool.architectures.spec.Architecture.matrices`); the loop is closed with the
lower LFT of :func:`mmtool.tuning.generalized.closed_loop`.  Signals and signs:
``docs/conventions.md``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..architectures.registry import get
from ..architectures.spec import Architecture
from ..models import AxisPlant
from .plant import PLANT_INPUTS, physical_plant
from .generalized import closed_loop as lft

__all__ = ["CLOSED_LOOP_OUTPUTS", "closed_loop_matrices", "closed_loop"]

#: Default closed-loop outputs: ``F`` [N], ``xp`` [m], ``e_F`` [N], ``u_M``, ``u_a`` [m/s], ``x_M``, ``xa`` [m].
CLOSED_LOOP_OUTPUTS = ("F", "xp", "e_F", "u_M", "u_a", "x_M", "xa")


def closed_loop_matrices(axis: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any], *,
                         outputs: Sequence[str] = CLOSED_LOOP_OUTPUTS,
                         macro: bool = True, lag=None) -> tuple[np.ndarray, ...]:
    """Closed loop ``[F_des, xp_des] -> outputs`` of ``arch`` with ``gains`` as (A, B, C, D).

    Parameters
    ----------
    axis : AxisPlant
        The axis (in contact: ``k_env > 0`` [N/m]).
    arch : str or Architecture
        Architecture name or specification.
    gains : mapping
        Contract gains (SI units).
    outputs : sequence of str
        Plant outputs (:data:`mmtool.tuning.plant.PLANT_OUTPUTS`).
    macro : bool
        ``False`` holds the macro (the manual lf recipe's first step).
    lag : CommandLag, optional
        Command delays of the robot interface (:class:`mmtool.tuning.interface.CommandLag`).
    """
    spec = get(arch)
    pp = physical_plant(axis, macro=macro, micro=spec.uses_micro, lag=lag)
    ucols = [PLANT_INPUTS.index(u) for u in spec.commands]
    wcols = [PLANT_INPUTS.index("F_des"), PLANT_INPUTS.index("xp_des")]
    C2, D2 = pp.signal_rows(spec.measurements)
    C1, D1 = pp.rows(outputs)
    parts = {"A": pp.A, "B1": pp.B[:, wcols], "B2": pp.B[:, ucols], "C1": C1, "C2": C2,
             "D11": D1[:, wcols], "D12": D1[:, ucols], "D21": D2[:, wcols], "D22": D2[:, ucols]}
    return lft(parts, spec.matrices(gains))


def closed_loop(axis: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any], *,
                outputs: Sequence[str] = CLOSED_LOOP_OUTPUTS, macro: bool = True, lag=None):
    """Closed loop as a :class:`control.StateSpace`: inputs ``F_des`` [N], ``xp_des`` [m].

    Outputs (default) ``F`` [N], ``xp`` [m], ``e_F`` [N], ``u_M``, ``u_a`` [m/s], ``x_M``, ``xa`` [m];
    e.g. ``closed_loop(ax, "unified", g)["F", "F_des"]`` is ``F_des -> F``.
    """
    import control

    A, B, C, D = closed_loop_matrices(axis, arch, gains, outputs=outputs, macro=macro, lag=lag)
    return control.ss(A, B, C, D, inputs=["F_des", "xp_des"], outputs=list(outputs))
