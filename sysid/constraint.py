"""Linear equality constraints on the transfer-function coefficients (:class:`LinearConstraint`).

:func:`mmtool.sysid.srivc.srivc` and :func:`~mmtool.sysid.srivc.ls_svf` impose
``A @ theta = b`` exactly, in the null space of ``A`` (:mod:`mmtool.sysid.normal_equations`);
the flexure estimator uses it for the shared ``c/m`` of its numerator and denominator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OptionError

__all__ = ["LinearConstraint"]


@dataclass(frozen=True)
class LinearConstraint:
    """Linear equality constraints ``A @ theta = b`` on ``theta = [a_1..a_n, b_0..b_m]``.

    Parameters
    ----------
    A : array_like, shape (q, n + m + 1)
    b : array_like, shape (q,)

    Example: the flexure ``(c s + k)/(m s^2 + c s + k + k_env)`` normalised has
    ``a_1 = c/m = b_0``, i.e. ``LinearConstraint(A=[[1, 0, -1, 0]], b=[0])`` for ``n=2, m=1``.
    """

    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.array(self.A, dtype=float))
        b = np.atleast_1d(np.array(self.b, dtype=float)).reshape(-1)
        if A.ndim != 2 or A.shape[0] != b.shape[0]:
            raise OptionError(f"constraint: A must be (q, n+m+1) and b (q,), got A {A.shape} and b "
                              f"{b.shape}; one row of A per entry of b")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise OptionError("constraint: A and b must be finite; fix the constraint")
        A.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"A": self.A.tolist(), "b": self.b.tolist()}


def _constraint_basis(constraint: LinearConstraint | None, p: int, P: int, where: str):
    """``(Afull, bfull)`` on psi = [theta; nuisance] (None without constraints)."""
    if constraint is None:
        return None
    if constraint.A.shape[1] != p:
        raise OptionError(f"constraint: A must have n+m+1 = {p} columns (theta = [a_1..a_n, b_0..b_m]), "
                          f"got {constraint.A.shape[1]}")
    sv = np.linalg.svd(constraint.A, compute_uv=False)
    rank = int(np.sum(sv > sv[0] * 1e-12)) if sv.size and sv[0] > 0 else 0
    if rank < constraint.A.shape[0]:
        raise OptionError(f"constraint: the {constraint.A.shape[0]} rows of A are linearly dependent "
                          f"(rank {rank}); drop redundant rows")
    if rank >= p:
        raise OptionError(f"constraint: {rank} independent constraints fix all {p} parameters; "
                          f"nothing is left to identify")
    Af = np.zeros((constraint.A.shape[0], P))
    Af[:, :p] = constraint.A
    return Af, constraint.b.copy()
