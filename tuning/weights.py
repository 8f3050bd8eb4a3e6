"""Performance weights of the fixed-structure H-infinity tuning (``docs/tuning.md`` section 2).

The paper (section "Controller Synthesis") shapes three performance outputs of the
loop driven by the force reference ``r``::

    p_F = W_F(s) e_F / F_norm            e_F = F_des - F     (force tracking)
    p_x = W_x(s) (xp_des - xp) / x_max   x_max = ROM         (micro centring)
    p_v = W_v u_a                        W_v = 1 / v_max     (micro velocity command)

with the first-order weight ``W(s) = (K_hf s + w_co) / (s + w_co / K_lf)`` (gain
``K_lf`` below ``w_co``, ``K_hf`` above).  One unit of ``r`` stands for ``F_ref``
newtons of ``F_des``.  The paper leaves the scaling open; two readings exist:

- **A**: ``F_ref = F_norm = 20 N`` (errors relative to a 20 N step).  Then the
  paper's ``K_hf,F = 10`` cannot be met: any strictly proper loop has
  ``e_F -> F_des`` at high frequency, so ``||p_F||_inf >= K_hf,F F_ref / F_norm = 10``.
- **B** (default): ``F_ref = 1 N``, ``F_norm = 20 N`` (r in newtons, the error
  divided by 20 N).  ``K_hf,F = 10`` is feasible (high-frequency floor 0.5).

Scaling B with the paper's weights reproduces the paper's bandwidth ranking
(``docs/tuning.md`` sections 2 and 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import InfeasibleError, OptionError

__all__ = [
    "Weight",
    "WeightSet",
    "SCALINGS",
    "PAPER_K_LF_F",
    "PAPER_K_HF_F",
    "PAPER_K_LF_X",
    "PAPER_K_HF_X",
    "PAPER_W_V",
    "PAPER_F_DES",
    "paper_weights",
    "check_feasible",
    "hf_floor",
]

#: The paper's weight gains (section "Controller Synthesis").
PAPER_K_LF_F = 100.0   # 1 % force error below w_co,F
PAPER_K_HF_F = 10.0    # 10 % force error above w_co,F
PAPER_K_LF_X = 1000.0  # 0.1 % of the ROM below w_co,x
PAPER_K_HF_X = 1.0     # 100 % of the ROM above w_co,x
PAPER_W_V = 10.0       # 1 / (0.1 m/s)  [s/m]
PAPER_F_DES = 20.0     # desired force [N]

#: Scalings of the reference: name -> (F_ref [N], F_norm [N]).
SCALINGS: dict[str, tuple[float, float]] = {"A": (20.0, 20.0), "B": (1.0, 20.0)}


@dataclass(frozen=True)
class Weight:
    """First-order performance weight ``W(s) = (K_hf s + w_co) / (s + w_co / K_lf)``.

    Parameters
    ----------
    K_lf : float
        Low-frequency gain ``W(0)`` [-], > 0.
    K_hf : float
        High-frequency gain ``W(inf)`` [-], >= 0.
    wco : float
        Crossover angular frequency [rad/s], > 0.
    """

    K_lf: float
    K_hf: float
    wco: float

    def __post_init__(self) -> None:
        for name in ("K_lf", "K_hf", "wco"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise OptionError(f"weight {name}: must be a finite number, got {v!r}")
        if self.K_lf <= 0:
            raise OptionError(f"weight K_lf: must be > 0, got {self.K_lf:g}; use e.g. the paper's 100 (force) "
                              f"or 1000 (position)")
        if self.K_hf < 0:
            raise OptionError(f"weight K_hf: must be >= 0, got {self.K_hf:g}")
        if self.wco <= 0:
            raise OptionError(f"weight wco: must be > 0 rad/s, got {self.wco:g}")

    @property
    def wco_hz(self) -> float:
        """Crossover frequency [Hz]."""
        return self.wco / (2.0 * math.pi)

    def with_wco(self, wco: float) -> "Weight":
        """A copy with crossover ``wco`` [rad/s]."""
        return replace(self, wco=float(wco))

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One-state realization ``(A, B, C, D)``: ``W = K_hf + w_co (1 - K_hf/K_lf) / (s + w_co/K_lf)``."""
        p = self.wco / self.K_lf
        return (np.array([[-p]]), np.array([[1.0]]),
                np.array([[self.wco * (1.0 - self.K_hf / self.K_lf)]]), np.array([[self.K_hf]]))

    def tf(self):
        """The weight as a :class:`control.TransferFunction`."""
        import control

        return control.tf([self.K_hf, self.wco], [1.0, self.wco / self.K_lf])

    def __call__(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Evaluate ``W(s)`` (vectorized)."""
        return (self.K_hf * s + self.wco) / (s + self.wco / self.K_lf)

    def to_dict(self) -> dict[str, float]:
        """Contract keys ``K_lf``, ``K_hf``, ``wco_hz``."""
        return {"K_lf": self.K_lf, "K_hf": self.K_hf, "wco_hz": self.wco_hz}


@dataclass(frozen=True)
class WeightSet:
    """All weights of one tuning problem.

    Parameters
    ----------
    F : Weight
        Force-error weight ``W_F``.
    x : Weight
        Passive-side position-error weight ``W_x``.
    v : float
        Static micro velocity-command weight ``W_v = 1 / v_max`` [s/m].
    F_ref : float
        Newtons of ``F_des`` per unit of the reference ``r`` [N].
    F_norm : float
        Force that normalizes ``e_F`` in ``p_F`` [N].
    x_max : float
        Position that normalizes ``xp_des - xp`` in ``p_x`` (the ROM) [m].
    scaling : str
        Name of the scaling (``"A"``, ``"B"`` or ``"custom"``), for the record.
    tie_x : bool
        Whether ``w_co,x`` follows ``w_co,F`` in the weight loop.
    """

    F: Weight
    x: Weight
    v: float
    F_ref: float
    F_norm: float
    x_max: float
    scaling: str = "B"
    tie_x: bool = True

    def __post_init__(self) -> None:
        for name in ("v", "F_ref", "F_norm", "x_max"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise OptionError(f"weights {name}: must be a finite number > 0, got {val!r}")

    def with_wco(self, wco_F: float) -> "WeightSet":
        """Set ``w_co,F`` [rad/s]; ``w_co,x`` follows it when ``tie_x``."""
        x = self.x.with_wco(wco_F) if self.tie_x else self.x
        return replace(self, F=self.F.with_wco(wco_F), x=x)

    def bounds(self, w: np.ndarray) -> dict[str, np.ndarray]:
        """The bound of each channel from ``F_des`` that ``gamma = 1`` allows, at ``w`` [rad/s].

        ``|p_i| <= 1`` reads, per newton of ``F_des`` (``r = F_des / F_ref``):

        - ``"e_F"``: ``|e_F / F_des| <= F_norm / (F_ref |W_F(j w)|)`` [-]
        - ``"x_err"``: ``|(xp_des - xp) / F_des| <= x_max / (F_ref |W_x(j w)|)`` [m/N]
        - ``"u_a"``: ``|u_a / F_des| <= 1 / (F_ref W_v)`` [(m/s)/N]
        """
        s = 1j * np.asarray(w, dtype=float)
        return {"e_F": self.F_norm / (self.F_ref * np.abs(self.F(s))),
                "x_err": self.x_max / (self.F_ref * np.abs(self.x(s))),
                "u_a": np.full(s.shape, 1.0 / (self.F_ref * self.v))}

    def to_dict(self) -> dict[str, Any]:
        """Contract JSON: ``{"F": {...}, "x": {...}, "v": {"K"}, "F_ref", "F_norm", "x_max"}`` (+ scaling, tie_x)."""
        return {"F": self.F.to_dict(), "x": self.x.to_dict(), "v": {"K": self.v},
                "F_ref": self.F_ref, "F_norm": self.F_norm, "x_max": self.x_max,
                "scaling": self.scaling, "wco_x_tied": self.tie_x}


def paper_weights(*, scaling: str = "B", wco_F: float = 2 * math.pi * 1.0, wco_x: float | None = None,
                  x_max: float = 2.5e-3, v_max: float = 0.1,
                  K_lf_F: float = PAPER_K_LF_F, K_hf_F: float = PAPER_K_HF_F,
                  K_lf_x: float = PAPER_K_LF_X, K_hf_x: float = PAPER_K_HF_X,
                  check: bool = True) -> WeightSet:
    """The paper's weights with the chosen scaling.

    Parameters
    ----------
    scaling : {"A", "B"}
        ``"A"``: ``F_ref = F_norm = 20 N``; ``"B"`` (default): ``F_ref = 1 N``, ``F_norm = 20 N``.
    wco_F : float
        Force-weight crossover [rad/s].
    wco_x : float or None
        Position-weight crossover [rad/s]; ``None`` ties it to ``wco_F`` (default).
    x_max : float
        Micro range of motion [m] (normalizes ``p_x``).
    v_max : float
        Micro velocity limit [m/s]; ``W_v = 1 / v_max`` [s/m].
    K_lf_F, K_hf_F, K_lf_x, K_hf_x : float
        Weight gains [-] (defaults: the paper's 100, 10, 1000, 1).
    check : bool
        Refuse infeasible weights (:func:`check_feasible`), default True.

    Raises
    ------
    OptionError
        Unknown scaling or invalid numbers.
    InfeasibleError
        The weights cannot be met by any strictly proper loop.
    """
    if scaling not in SCALINGS:
        raise OptionError(f"--scaling: must be one of {', '.join(SCALINGS)}, got {scaling!r}")
    F_ref, F_norm = SCALINGS[scaling]
    if not (math.isfinite(v_max) and v_max > 0):
        raise OptionError(f"v_max: must be > 0 m/s, got {v_max!r}")
    tie = wco_x is None
    ws = WeightSet(F=Weight(K_lf_F, K_hf_F, wco_F), x=Weight(K_lf_x, K_hf_x, wco_F if tie else wco_x),
                   v=1.0 / v_max, F_ref=F_ref, F_norm=F_norm, x_max=x_max, scaling=scaling, tie_x=tie)
    if check:
        check_feasible(ws)
    return ws


def hf_floor(ws: WeightSet) -> float:
    """Lower bound of ``||p_F||_inf`` for any strictly proper loop: ``K_hf,F F_ref / F_norm``.

    At high frequency a strictly proper plant gives ``F -> 0``, hence
    ``e_F -> F_des = F_ref r`` and ``|p_F| -> K_hf,F F_ref / F_norm``.
    """
    return ws.F.K_hf * ws.F_ref / ws.F_norm


def check_feasible(ws: WeightSet) -> None:
    """Refuse weights that no strictly proper loop can meet (gamma < 1 impossible).

    Raises
    ------
    InfeasibleError
        With the reason and what to use instead.
    """
    floor = hf_floor(ws)
    if floor >= 1.0:
        k_max = ws.F_norm / ws.F_ref
        raise InfeasibleError(
            f"weights (scaling {ws.scaling}: F_ref = {ws.F_ref:g} N, F_norm = {ws.F_norm:g} N): "
            f"K_hf,F = {ws.F.K_hf:g} is infeasible, because e_F -> F_des at high frequency for any "
            f"strictly proper loop, so ||p_F||_inf >= K_hf,F F_ref/F_norm = {floor:g} >= 1; "
            f"use K_hf,F < {k_max:g} (e.g. {0.5 * k_max:g}: sensitivity peak <= 2) or scaling B "
            f"(F_ref = 1 N, F_norm = 20 N) with the paper's K_hf,F = 10")
