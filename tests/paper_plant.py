"""The default plant as it was before it declared its robot interface (``docs/models.md`` section 7.1).

The shipped default plant's macro is the TRUE loop behind the paper's delay-free fit, and every
axis declares the inferred robot interface (8 ms period, 1 ms latency).  Tests that check the
emulator or the tuner on their own (linear-model agreement, segmenting, the manual recipe, the
interface options) and whose numbers were computed on the plant before that use this one: the
paper's macro table as the macro and no interface declared (every controller sample, no latency).
"""

from __future__ import annotations

from dataclasses import replace

from mmtool.models import PAPER_TABLE, AxisPlant, LowPass2, Plant, default_axis, default_plant


def paper_axis(axis: str = "x", *, stiffness: str = "low") -> AxisPlant:
    """``default_axis`` with the paper's (delay-free) macro and no robot interface."""
    p = PAPER_TABLE[axis]
    return replace(default_axis(axis, stiffness=stiffness),
                   macro=LowPass2.from_fc_hz(p["K_M"], p["zeta_M"], p["fc_M_hz"]), robot=None)


def paper_plant(*, stiffness: str = "low") -> Plant:
    """``default_plant`` with :func:`paper_axis` on every axis (and no ``"inferred"`` block)."""
    d = default_plant(stiffness=stiffness)
    return Plant(axes={a: paper_axis(a, stiffness=stiffness) for a in d.axes},
                 meta={k: v for k, v in d.meta.items() if k != "inferred"})
