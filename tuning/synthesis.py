"""The H-infinity synthesis problem of one axis: the generalized plant and the tunable structure.

Formulation (``docs/tuning.md``): one unit of the reference ``r`` is ``F_ref`` newtons of
``F_des``; the performance outputs are ``p_F = W_F e_F / F_norm``,
``p_x = W_x (xp_des - xp) / x_max`` and ``p_v = W_v u_a``.  The tunable structure is the
architecture's own (:meth:`mmtool.architectures.spec.Architecture.structure`) with the
tuning's bounds: force gains as ``g = 1/c`` [m/(N s)], time constants log-scaled within
:data:`T_FILTER_BOUNDS`, signs free unless ``physical_signs``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..architectures.controller import Controller
from ..architectures.params import TunableParam
from ..architectures.registry import get
from ..architectures.spec import Architecture, GainKey
from ..models import AxisPlant
from .plant import PLANT_INPUTS, physical_plant
from .generalized import closed_loop as lft

__all__ = ["SynthesisPlant", "synthesis_plant", "generalized_plant", "free_air_plant", "T_FILTER_BOUNDS",
           "controller_structure"]


@dataclass(frozen=True)
class SynthesisPlant:
    """Generalized plant ``[r; u] -> [z; y]`` for the H-infinity tuning (``docs/tuning.md`` section 2).

    ``r`` [-]: one unit is ``F_ref`` newtons of ``F_des`` (``xp_des = 0``).
    ``z = [p_F, p_x, p_v]`` (rb: ``[p_F]``), ``y`` and ``u`` as :data:`MEASUREMENTS` /
    :attr:`~mmtool.architectures.spec.Architecture.measurements` /
    :attr:`~mmtool.architectures.spec.Architecture.commands` of the architecture.  ``D22 = 0``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    nw: int
    nu: int
    nz: int
    ny: int
    arch: str
    z_names: tuple[str, ...]

    def ss(self):
        import control

        return control.ss(self.A, self.B, self.C, self.D)

    def close(self, Ak, Bk, Ck, Dk) -> tuple[np.ndarray, ...]:
        """Closed loop ``r -> z`` with the controller (A, B, C, D)."""
        nw, nz = self.nw, self.nz
        parts = {"A": self.A, "B1": self.B[:, :nw], "B2": self.B[:, nw:], "C1": self.C[:nz],
                 "C2": self.C[nz:], "D11": self.D[:nz, :nw], "D12": self.D[:nz, nw:],
                 "D21": self.D[nz:, :nw], "D22": self.D[nz:, nw:]}
        return lft(parts, (Ak, Bk, Ck, Dk))


def synthesis_plant(axis: AxisPlant, arch: str | Architecture, weights, *, lag=None) -> SynthesisPlant:
    """The generalized plant of ``arch`` with :class:`~mmtool.tuning.weights.WeightSet` ``weights``.

    ``p_F = W_F e_F / F_norm``, ``p_x = W_x (xp_des - xp) / x_max``, ``p_v = W_v u_a``
    (an architecture that holds the micro, like rb: ``p_F`` only), ``F_des = F_ref r``.
    ``lag`` (:class:`~mmtool.tuning.interface.CommandLag`) delays the commands (the robot
    interface and the controller's sampling, docs/tuning.md section 9).
    """
    spec = get(arch)
    pp = physical_plant(axis, micro=spec.uses_micro, lag=lag)
    n = pp.A.shape[0]
    ucols = [PLANT_INPUTS.index(u) for u in spec.commands]
    nu = len(ucols)
    fcol = PLANT_INPUTS.index("F_des")
    # physical signals as functions of [x; r; u]
    def sig(name):
        C, D = pp.rows([name])
        return C, np.hstack([D[:, [fcol]] * weights.F_ref, D[:, ucols]])

    CeF, DeF = sig("e_F")
    Cxe, Dxe = sig("x_err")
    blocks = [("p_F", weights.F, 1.0 / weights.F_norm, CeF, DeF)]
    if spec.uses_micro:
        blocks.append(("p_x", weights.x, 1.0 / weights.x_max, Cxe, Dxe))
    nwst = len(blocks)
    N = n + nwst
    A = np.zeros((N, N))
    A[:n, :n] = pp.A
    Bfull = np.zeros((N, 1 + nu))
    Bfull[:n, 1:] = pp.B[:, ucols]
    Bfull[:n, 0] = pp.B[:, fcol] * weights.F_ref
    Cz, Dz = [], []
    for j, (_, W, scale, Cs, Ds) in enumerate(blocks):
        Aw, Bw, Cw, Dw = W.ss()
        i = n + j
        A[i, i] = Aw[0, 0]
        A[i, :n] += Bw[0, 0] * scale * Cs[0]
        Bfull[i] += Bw[0, 0] * scale * Ds[0]
        row = np.zeros(N)
        row[:n] = Dw[0, 0] * scale * Cs[0]
        row[i] = Cw[0, 0]
        Cz.append(row)
        Dz.append(Dw[0, 0] * scale * Ds[0])
    names = [b[0] for b in blocks]
    if spec.uses_micro:
        Cua, Dua = sig("u_a")
        Cz.append(np.hstack([weights.v * Cua[0], np.zeros(nwst)]))
        Dz.append(weights.v * Dua[0])
        names.append("p_v")
    C2, D2 = pp.signal_rows(spec.measurements)
    Cy = np.hstack([C2, np.zeros((C2.shape[0], nwst))])
    Dy = np.hstack([D2[:, [fcol]] * weights.F_ref, np.zeros((C2.shape[0], nu))])
    C = np.vstack([np.array(Cz), Cy])
    D = np.vstack([np.array(Dz), Dy])
    return SynthesisPlant(A=A, B=Bfull, C=C, D=D, nw=1, nu=nu, nz=len(names), ny=C2.shape[0],
                          arch=spec.name, z_names=tuple(names))


def generalized_plant(axis: AxisPlant, arch: str | Architecture, weights, *, lag=None):
    """:func:`synthesis_plant` as a :class:`mmtool.tuning.generalized.GeneralizedPlant` (its ``P`` the
    matrices ``(A, B, C, D)``; :meth:`SynthesisPlant.ss` gives the python-control system)."""
    from .generalized import GeneralizedPlant

    sp = synthesis_plant(axis, arch, weights, lag=lag)
    return GeneralizedPlant(P=(sp.A, sp.B, sp.C, sp.D), nw=sp.nw, nu=sp.nu)


def free_air_plant(axis: AxisPlant, arch: str | Architecture, *, lag=None):
    """The free-air model of the synthesis (``docs/tuning.md`` section 10), or ``None`` when the
    architecture closes no loop in free air (rb: its only command reads the force error).

    The axis at ``k_env = 0`` with its rigid-body states taken out
    (:func:`mmtool.tuning.contact.rigid_states`: poles at ``s = 0`` that no gain moves), so that
    the synthesis's abscissa margin applies to every other pole.  There is no force, so no force
    goal: the exogenous input is the centring reference, one unit of ``w`` = ``x_max`` of
    ``xp_des``, and the one performance output ``p_x = (xp_des - xp) / (x_max
    FREE_AIR_SENSITIVITY_PEAK)``, so that ``||T_wz|| < 1`` is the centring loop's sensitivity
    peak below :data:`~mmtool.tuning.contact.FREE_AIR_SENSITIVITY_PEAK`.

    Returns
    -------
    GeneralizedPlant or None
        ``None`` also when the controller itself has a rigid-body mode in free air (an integrator
        of the force error alone): the synthesis cannot exempt a pole of the controller from its
        abscissa margin, so free air is certified (the mode reported) but not synthesized.
    """
    from dataclasses import replace

    from ..models import Environment
    from .contact import FREE_AIR_SENSITIVITY_PEAK, rigid_states
    from .generalized import GeneralizedPlant

    spec = get(arch)
    if not spec.uses_micro:
        return None
    pp = physical_plant(replace(axis, env=Environment(0.0)), micro=True, lag=lag)
    ucols = [PLANT_INPUTS.index(u) for u in spec.commands]
    xcol = PLANT_INPUTS.index("xp_des")
    Cy, Dy = pp.signal_rows(spec.measurements)
    generic = {g.name: (0.01 if g.kind == "time" else 1.0) for g in spec.gains}
    rigid = rigid_states(pp.A, pp.B[:, ucols], Cy, spec.matrices(generic), pp.states)
    if any(r not in pp.states for r in rigid):  # a controller integrator the synthesis cannot exempt
        return None
    keep = [i for i, n in enumerate(pp.states) if n not in rigid]
    A = pp.A[np.ix_(keep, keep)]
    B1 = pp.B[keep][:, [xcol]] * axis.rom_m
    B2 = pp.B[keep][:, ucols]
    Ce, De = pp.rows(["x_err"])
    scale = 1.0 / (axis.rom_m * FREE_AIR_SENSITIVITY_PEAK)
    C1 = Ce[:, keep] * scale
    D11 = De[:, [xcol]] * axis.rom_m * scale
    D12 = De[:, ucols] * scale
    C2 = Cy[:, keep]
    D21 = Dy[:, [xcol]] * axis.rom_m
    D22 = np.zeros((Cy.shape[0], len(ucols)))
    P = (A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]]))
    return GeneralizedPlant(P=P, nw=1, nu=len(ucols), name="free air")


#: Bounds of T_filter [s] in the H-infinity tuning (1 ms: the PDT1 pole stays below 160 Hz,
#: well inside the Nyquist band of a 1 kHz real-time target; see docs/tuning.md).
T_FILTER_BOUNDS = (1e-3, 1.0)


def controller_structure(arch: str | Architecture, *, physical_signs: bool = False,
                         init: Mapping[str, float] | None = None, T_filter_fixed: bool = False) -> Controller:
    """The tunable controller of ``arch`` (:meth:`~mmtool.architectures.spec.Architecture.structure`).

    Parameters
    ----------
    arch : str or Architecture
        Architecture name or specification.
    physical_signs : bool
        Bound every gain ``>= 0`` (dampers, centring springs); otherwise the signs are free.
    init : mapping, optional
        Start values by tuned-parameter name (``g_F`` [m/(N s)], ``k_x`` [1/s], ``T_filter``
        [s], ...); default the specification's ``init``.
    T_filter_fixed : bool
        Keep every time constant at its start value.
    """
    spec = get(arch)
    init = dict(init or {})
    lo = 0.0 if physical_signs else -math.inf

    def param(k: GainKey) -> TunableParam:
        v = float(init.get(k.param, k.init))
        if k.kind == "time":
            v = min(max(v, T_FILTER_BOUNDS[0]), T_FILTER_BOUNDS[1])
            return TunableParam(k.param, v, lower=T_FILTER_BOUNDS[0], upper=T_FILTER_BOUNDS[1], log=True,
                                fixed=T_filter_fixed)
        return TunableParam(k.param, max(v, 0.0) if physical_signs else v, lower=lo)

    return spec.structure(param)
