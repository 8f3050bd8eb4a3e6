"""The linear in-contact plant of one axis, with named inputs and outputs.

Model and sign conventions: ``docs/models.md`` and ``docs/conventions.md``.
``+x`` points toward the environment, ``F >= 0`` is the pushing force,
``e_F = F_des - F``, ``xp`` is the passive side relative to the robot flange
(``+`` = extended).  The commands are velocities: ``u_M`` to the macro, ``u_a`` to
the micro active side.

In-contact linear plant (the paper's eqs. (1)-(6) with the macro moving)::

    v_M = G_M u_M,  x_M' = v_M            macro, commanded -> actual velocity
    v_a = G_mua u_a, xa' = v_a            micro active side (relative to the flange)
    m (x_M'' + xp'') = -k_env (x_M + xp) - c (xp' - xa') - k (xp - xa)
    F = k_env (x_M + xp)

(linearized about the contact point: ``x_surf = 0``).  States, in this order
(a held manipulator drops its three states):
``v_M, v_M', x_M, v_a, v_a', xa, xp, xp'``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import PlantError
from ..models import AxisPlant, LowPass2

__all__ = ["PLANT_INPUTS", "PLANT_OUTPUTS", "PhysicalPlant", "physical_plant", "plant_variants"]

#: Physical-plant inputs and outputs (column / row names).
PLANT_INPUTS = ("F_des", "xp_des", "u_M", "u_a")
PLANT_OUTPUTS = ("F", "xp", "e_F", "x_err", "x_M", "xa", "v_M", "v_a", "u_M", "u_a")


@dataclass(frozen=True)
class PhysicalPlant:
    """Linear in-contact plant of one axis with named inputs and outputs.

    Inputs are :data:`PLANT_INPUTS` (``F_des`` [N], ``xp_des`` [m], ``u_M``, ``u_a`` [m/s]),
    outputs :data:`PLANT_OUTPUTS` (``F`` [N], ``xp`` [m], ``e_F`` [N], ``x_err = xp_des - xp`` [m],
    ``x_M``, ``xa`` [m], ``v_M``, ``v_a`` [m/s], and the commands ``u_M``, ``u_a`` passed through).
    A held manipulator (``macro=False`` / ``micro=False``) has no states and its command is
    ignored (zero columns).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    macro: bool
    micro: bool

    def rows(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        idx = [PLANT_OUTPUTS.index(n) for n in names]
        return self.C[idx], self.D[idx]

    def signal_rows(self, signals: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``(C, D)`` of measured signals (keys of
        :data:`mmtool.architectures.spec.SIGNALS`, e.g. ``"e_F"``, ``"xp - xp_des"``): each is a
        combination of the outputs ``F``, ``xp`` and the reference inputs ``F_des``, ``xp_des``."""
        from ..architectures.spec import SIGNALS

        n, m = self.A.shape[0], len(PLANT_INPUTS)
        C, D = np.zeros((len(signals), n)), np.zeros((len(signals), m))
        for r, name in enumerate(signals):
            for src, coef in SIGNALS[name][1].items():
                if src in PLANT_INPUTS and src not in PLANT_OUTPUTS:
                    D[r, PLANT_INPUTS.index(src)] += coef
                else:
                    Cs, Ds = self.rows([src])
                    C[r] += coef * Cs[0]
                    D[r] += coef * Ds[0]
        return C, D

    def cols(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        idx = [PLANT_INPUTS.index(n) for n in names]
        return self.B[:, idx], self.D[:, idx]

    def ss(self):
        """The plant as a :class:`control.StateSpace` with signal names."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=list(PLANT_INPUTS),
                          outputs=list(PLANT_OUTPUTS), states=list(self.states))


def _lowpass_block(g: LowPass2) -> tuple[np.ndarray, np.ndarray]:
    """States (v, v') of ``v = K wc^2/(s^2 + 2 zeta wc s + wc^2) u``: returns (A2, b2)."""
    w = g.wc
    return (np.array([[0.0, 1.0], [-w * w, -2.0 * g.zeta * w]]), np.array([0.0, g.K * w * w]))


def physical_plant(axis: AxisPlant, *, macro: bool = True, micro: bool = True, lag=None) -> PhysicalPlant:
    """The in-contact linear plant of one axis (module docstring for the equations).

    Parameters
    ----------
    axis : AxisPlant
        Macro, micro active side, flexure (m [kg], c [N s/m], k [N/m]) and k_env [N/m].
    macro, micro : bool
        ``False`` holds that manipulator (its position stays 0 and its states are dropped).
    lag : CommandLag, optional
        Delays of the commands (:class:`mmtool.tuning.interface.CommandLag`): each command
        reaches its manipulator through a Padé approximant (states ``dM1..``, ``da1..``
        appended).  The outputs ``u_M``, ``u_a`` stay the controller's commands.
    """
    if not (math.isfinite(axis.k_env) and axis.k_env >= 0):
        raise PlantError(f"env.k_env = {axis.k_env:g} N/m: the plant needs a finite k_env >= 0 "
                         f"(0 = free air); give the identified contact stiffness")
    fx = axis.flexure
    m, c, k, ke = fx.m, fx.c, fx.k, axis.k_env
    names: list[str] = []
    if macro:
        names += ["v_M", "a_M", "x_M"]
    if micro:
        names += ["v_a", "a_a", "xa"]
    names += ["xp", "vp"]
    n = len(names)
    ix = {s: i for i, s in enumerate(names)}
    A = np.zeros((n, n))
    B = np.zeros((n, len(PLANT_INPUTS)))
    if macro:
        A2, b2 = _lowpass_block(axis.macro)
        i = ix["v_M"]
        A[i:i + 2, i:i + 2] = A2
        B[i:i + 2, PLANT_INPUTS.index("u_M")] = b2
        A[ix["x_M"], ix["v_M"]] = 1.0
    if micro:
        A2, b2 = _lowpass_block(axis.micro_active)
        i = ix["v_a"]
        A[i:i + 2, i:i + 2] = A2
        B[i:i + 2, PLANT_INPUTS.index("u_a")] = b2
        A[ix["xa"], ix["v_a"]] = 1.0
    ip, iv = ix["xp"], ix["vp"]
    A[ip, iv] = 1.0
    # m xp'' = -ke (x_M + xp) - c (vp - v_a) - k (xp - xa) - m a_M
    A[iv, ip] = -(ke + k) / m
    A[iv, iv] = -c / m
    if macro:
        A[iv, ix["x_M"]] = -ke / m
        A[iv, ix["a_M"]] = -1.0
    if micro:
        A[iv, ix["v_a"]] = c / m
        A[iv, ix["xa"]] = k / m

    no = len(PLANT_OUTPUTS)
    C = np.zeros((no, n))
    D = np.zeros((no, len(PLANT_INPUTS)))
    o = {s: i for i, s in enumerate(PLANT_OUTPUTS)}
    C[o["F"], ip] = ke
    if macro:
        C[o["F"], ix["x_M"]] = ke
        C[o["x_M"], ix["x_M"]] = 1.0
        C[o["v_M"], ix["v_M"]] = 1.0
        D[o["u_M"], PLANT_INPUTS.index("u_M")] = 1.0
    if micro:
        C[o["xa"], ix["xa"]] = 1.0
        C[o["v_a"], ix["v_a"]] = 1.0
        D[o["u_a"], PLANT_INPUTS.index("u_a")] = 1.0
    C[o["xp"], ip] = 1.0
    if lag is not None:
        for cmd, used, prefix in (("u_M", macro, "dM"), ("u_a", micro, "da")):
            blk = lag.block(cmd) if used else None
            if blk is None:
                continue
            Ap, Bp, Cp, Dp = blk
            j = PLANT_INPUTS.index(cmd)
            b = B[:, [j]].copy()
            n0, npd = A.shape[0], Ap.shape[0]
            A = np.block([[A, b @ Cp], [np.zeros((npd, n0)), Ap]])
            B = np.vstack([B, np.zeros((npd, B.shape[1]))])
            B[:n0, j] = (b @ Dp)[:, 0]
            B[n0:, j] = Bp[:, 0]
            C = np.hstack([C, np.zeros((C.shape[0], npd))])
            names += [f"{prefix}{i + 1}" for i in range(npd)]
    pp = PhysicalPlant(A=A, B=B, C=C, D=D, states=tuple(names), macro=macro, micro=micro)
    # the error outputs are the architectures' measured signals (one definition of their signs)
    for out, signal in (("e_F", "e_F"), ("x_err", "xp_des - xp")):
        C[o[out]], D[o[out]] = (M[0] for M in pp.signal_rows([signal]))
    return pp


def plant_variants(axis: AxisPlant) -> list[tuple[str, AxisPlant]]:
    """All ``macro_variants x flexure_variants`` of an axis (for robust tuning), labelled.

    Missing variants fall back to the nominal model; the nominal alone gives one entry.
    """
    from dataclasses import replace

    macros = list(enumerate(axis.macro_variants)) or [(None, axis.macro)]
    flex = list(axis.flexure_variants.items()) or [(None, axis.flexure)]
    out = []
    for i, mac in macros:
        for name, fx in flex:
            label = "/".join(s for s in (f"macro[{i}]" if i is not None else "macro",
                                          f"flexure {name}" if name is not None else "flexure"))
            out.append((label, replace(axis, macro=mac, flexure=fx)))
    return out
