"""The paper's three architectures: unified (its contribution) and the two baselines.

======== ================== ======================= ==========================================
arch     block              input -> output         law
======== ================== ======================= ==========================================
unified  ``force_macro``    ``e_F -> u_M``          ``1/c_F_M``
unified  ``force_micro``    ``e_F -> u_a``          ``1/c_F_mu``
unified  ``position_micro`` ``xp_des - xp -> u_a``  ``k_x + c_x s/(T_filter s + 1)``
lf       ``force_micro``    ``e_F -> u_a``          ``1/c_F``
lf       ``position_macro`` ``xp - xp_des -> u_M``  ``k_p + k_d s/(T_filter s + 1)``
rb       ``force_macro``    ``e_F -> u_M``          ``1/c_F`` (the micro is held)
======== ================== ======================= ==========================================

Signs and units: ``docs/conventions.md``.  The ``init`` values are the tuner's start
values (a damping's as its inverse, m/(N s)).
"""

from __future__ import annotations

from .spec import Architecture, BlockSpec, GainKey

__all__ = ["UNIFIED", "LF", "RB", "PAPER_ARCHITECTURES", "PAPER_NAMES"]

UNIFIED = Architecture(
    name="unified",
    title="unified",
    description="u_M = e_F/c_F_M; u_a = e_F/c_F_mu + (k_x + c_x s/(T_filter s + 1)) (xp_des - xp)",
    gains=(GainKey("c_F_M", "N s/m", "damping", 1e-4, "macro force damping"),
           GainKey("c_F_mu", "N s/m", "damping", 1e-3, "micro force damping"),
           GainKey("k_x", "1/s", "gain", 1.0, "micro centring stiffness"),
           GainKey("c_x", "-", "gain", 0.0, "micro centring damping"),
           GainKey("T_filter", "s", "time", 0.01, "derivative filter time constant")),
    blocks=(BlockSpec("force_macro", "gain", "e_F", "u_M", ("c_F_M",)),
            BlockSpec("force_micro", "gain", "e_F", "u_a", ("c_F_mu",)),
            BlockSpec("position_micro", "pdt1", "xp_des - xp", "u_a", ("k_x", "c_x", "T_filter"))),
)

LF = Architecture(
    name="lf",
    title="leader-follower (lf)",
    description="u_a = e_F/c_F; u_M = (k_p + k_d s/(T_filter s + 1)) (xp - xp_des)",
    gains=(GainKey("c_F", "N s/m", "damping", 1e-3, "micro force damping"),
           GainKey("k_p", "1/s", "gain", 1.0, "macro following gain"),
           GainKey("k_d", "-", "gain", 0.1, "macro following damping"),
           GainKey("T_filter", "s", "time", 0.01, "derivative filter time constant")),
    blocks=(BlockSpec("force_micro", "gain", "e_F", "u_a", ("c_F",)),
            BlockSpec("position_macro", "pdt1", "xp - xp_des", "u_M", ("k_p", "k_d", "T_filter"))),
)

RB = Architecture(
    name="rb",
    title="robot-based (rb)",
    description="u_M = e_F/c_F; the micro's active side is held",
    gains=(GainKey("c_F", "N s/m", "damping", 1e-4, "macro force damping"),),
    blocks=(BlockSpec("force_macro", "gain", "e_F", "u_M", ("c_F",)),),
)

PAPER_ARCHITECTURES = (UNIFIED, LF, RB)

#: Their names, in the order of the paper's comparison table.
PAPER_NAMES = tuple(a.name for a in PAPER_ARCHITECTURES)
