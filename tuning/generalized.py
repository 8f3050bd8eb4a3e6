"""Generalized plants and their lower-LFT closed loops.

A :class:`GeneralizedPlant` ``P`` has inputs ``[w; u]`` and outputs ``[z; y]``; a
:class:`~mmtool.architectures.controller.Controller` closes ``u = K y`` (lower LFT,
:func:`closed_loop`) and :func:`closed_loop_norm` gives the exact ``||T_zw||_inf`` of the
result (SLICOT AB13DD, :func:`~mmtool.tuning.hinfnorm.hinf_norm`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from ..architectures.blocks import is_casadi
from ..architectures.controller import Controller
from ..errors import DataError
from ..lti.freqresp import check_abcd
from .hinfnorm import as_abcd, hinf_norm

__all__ = ["GeneralizedPlant", "closed_loop", "closed_loop_norm", "with_ny"]


@dataclass(frozen=True)
class GeneralizedPlant:
    """A generalized plant ``P``: inputs ``[w; u]``, outputs ``[z; y]``.

    Parameters
    ----------
    P : control.StateSpace, control.TransferFunction or tuple (A, B, C, D)
        Continuous-time plant with ``nw + nu`` inputs (a tuple of matrices is kept as float
        arrays; python-control is then not needed).
    nw : int
        Number of exogenous inputs ``w`` (the first inputs).
    nu : int
        Number of controls ``u`` (the last inputs).
    ny : int, optional
        Number of measurements ``y`` (the last outputs); if omitted it is taken
        from the controller in :func:`hinfstruct`.
    name : str
        Used in messages (e.g. ``"nominal"``, ``"k_env=40 N/mm"``).
    """

    P: Any
    nw: int
    nu: int
    ny: int | None = None
    name: str = ""

    def __post_init__(self) -> None:
        P = self.P
        if isinstance(P, (tuple, list)):
            if len(P) != 4:
                raise DataError(f"generalized plant {self.name!r}: give P as (A, B, C, D), got {len(P)} matrices")
            P = check_abcd(*P)
            object.__setattr__(self, "P", P)
            n_in, n_out = P[1].shape[1], P[2].shape[0]
        else:
            import control

            if isinstance(P, control.TransferFunction):
                P = control.ss(P)
                object.__setattr__(self, "P", P)
            if not isinstance(P, control.StateSpace):
                raise DataError(f"generalized plant {self.name!r}: P must be a control.StateSpace or a tuple "
                                f"(A, B, C, D), got {type(P).__name__}")
            n_in, n_out = P.ninputs, P.noutputs
        if n_in != self.nw + self.nu:
            raise DataError(f"generalized plant {self.name!r}: P has {n_in} inputs but nw + nu = "
                            f"{self.nw} + {self.nu}; inputs must be [w; u]")
        if self.nw < 1 or self.nu < 1:
            raise DataError(f"generalized plant {self.name!r}: nw={self.nw}, nu={self.nu} must be >= 1")
        if self.ny is not None and not 1 <= self.ny < n_out:
            raise DataError(f"generalized plant {self.name!r}: ny={self.ny} must lie in [1, {n_out - 1}] "
                            "(outputs are [z; y], z non-empty)")

    @property
    def noutputs(self) -> int:
        """Number of outputs ``[z; y]``."""
        return self.P[2].shape[0] if isinstance(self.P, tuple) else self.P.noutputs

    @property
    def nz(self) -> int:
        """Number of performance outputs (needs ``ny``)."""
        if self.ny is None:
            raise DataError(f"generalized plant {self.name!r}: ny is not set")
        return self.noutputs - self.ny

    def partition(self) -> dict[str, np.ndarray]:
        """``A, B1, B2, C1, C2, D11, D12, D21, D22`` as float arrays."""
        A, B, C, D = as_abcd(self.P)
        nw, ny = self.nw, self.ny
        if ny is None:
            raise DataError(f"generalized plant {self.name!r}: ny is not set; give ny or pass the plant "
                            "to hinfstruct with its controller")
        nz = C.shape[0] - ny
        return {"A": A, "B1": B[:, :nw], "B2": B[:, nw:], "C1": C[:nz], "C2": C[nz:],
                "D11": D[:nz, :nw], "D12": D[:nz, nw:], "D21": D[nz:, :nw], "D22": D[nz:, nw:]}


def closed_loop(parts: Mapping[str, Any], K: tuple[Any, Any, Any, Any]) -> tuple[Any, Any, Any, Any]:
    """Lower LFT ``F_l(P, K)``: closed-loop ``(A, B, C, D)`` from ``w`` to ``z``.

    ``u = Ck xk + Dk y``, ``y = C2 x + D21 w + D22 u``; with
    ``E = (I - Dk D22)^-1`` (identity when ``D22 = 0``).  Works with numpy
    arrays and casadi matrices (``K``) alike.
    """
    Ak, Bk, Ck, Dk = K
    A, B1, B2, C1, C2 = parts["A"], parts["B1"], parts["B2"], parts["C1"], parts["C2"]
    D11, D12, D21, D22 = parts["D11"], parts["D12"], parts["D21"], parts["D22"]
    sym = is_casadi(Dk)
    if sym:
        import casadi as ca

        mm, cat_r, cat_c = ca.mtimes, ca.vertcat, ca.horzcat
    else:
        mm = np.dot
        cat_r = lambda *a: np.vstack(a)  # noqa: E731
        cat_c = lambda *a: np.hstack(a)  # noqa: E731
    if np.any(D22):
        nu = Dk.shape[0]
        if sym:
            import casadi as ca

            E = ca.inv(ca.SX.eye(nu) - mm(Dk, D22))
        else:
            E = np.linalg.inv(np.eye(nu) - Dk @ D22)
        EDk = mm(E, Dk)
        ECk = mm(E, Ck)
        Y_x = C2 + mm(D22, mm(EDk, C2))
        Y_k = mm(D22, ECk)
        Y_w = D21 + mm(D22, mm(EDk, D21))
    else:
        EDk, ECk = Dk, Ck
        Y_x, Y_k, Y_w = C2, None, D21
    Acl_11 = A + mm(B2, mm(EDk, C2))
    Acl_12 = mm(B2, ECk)
    Acl_21 = mm(Bk, Y_x)
    Acl_22 = Ak + (mm(Bk, Y_k) if Y_k is not None else 0)
    Acl = cat_r(cat_c(Acl_11, Acl_12), cat_c(Acl_21, Acl_22))
    Bcl = cat_r(B1 + mm(B2, mm(EDk, D21)), mm(Bk, Y_w))
    Ccl = cat_c(C1 + mm(D12, mm(EDk, C2)), mm(D12, ECk))
    Dcl = D11 + mm(D12, mm(EDk, D21))
    return Acl, Bcl, Ccl, Dcl


def closed_loop_norm(plant: GeneralizedPlant, controller: Controller,
                     values: Mapping[str, float] | None = None, *, tol: float = 1e-10):
    """Exact norm (:class:`~mmtool.tuning.hinfnorm.NormResult`) of ``T_zw`` for given parameter values,
    with the closed loop built in numpy."""
    plant = with_ny(plant, controller)
    K = controller.ss(controller.theta(values))
    return hinf_norm(closed_loop(plant.partition(), K), tol=tol)


def with_ny(plant: GeneralizedPlant, controller: Controller) -> GeneralizedPlant:
    """``plant`` with ``ny`` taken from ``controller`` when unset; checks ``nu`` and ``ny`` agree.

    Raises
    ------
    DataError
        The plant's ``nu`` or ``ny`` differs from the controller's.
    """
    if plant.nu != controller.nu:
        raise DataError(f"generalized plant {plant.name!r} has nu={plant.nu} controls but the controller "
                        f"drives {controller.nu}")
    if plant.ny is None:
        return replace(plant, ny=controller.ny)
    if plant.ny != controller.ny:
        raise DataError(f"generalized plant {plant.name!r} has ny={plant.ny} measurements but the controller "
                        f"reads {controller.ny}")
    return plant
