"""The numerical problem :func:`~mmtool.tuning.hinfstruct.hinfstruct` optimizes, and its balancing.

:class:`ClosedLoopProblem` holds the closed-loop matrices of every plant and their Jacobian with
respect to the free parameters (casadi, written into numpy buffers); the optimizer
(:mod:`~mmtool.tuning.hinfstruct`) and its SQP polish (:mod:`~mmtool.tuning.polish`) both use it,
so it has its own home here rather than in either of them.

:func:`parameter_scales` is the balancing: the unit in which each parameter without an initial
value of its own (a gain starting at 0) is tuned, taken from the problem itself so that the
optimizer's starts and steps do not depend on the units of the plant's signals
(``docs/tuning.md`` section 3, "Scale-invariant starts").
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from ..architectures.controller import Controller
from .generalized import GeneralizedPlant, closed_loop

__all__ = ["ClosedLoopProblem", "parameter_scales"]


class ClosedLoopProblem:
    """Numerical closed-loop matrices and their parameter derivatives for all plants (casadi)."""

    def __init__(self, plants: Sequence[GeneralizedPlant], controller: Controller,
                 values: Mapping[str, float] | None = None):
        import casadi as ca

        self.controller = controller
        self.free_idx = [k for k, p in enumerate(controller.params) if not p.fixed]
        fixed_values = controller.values(values)
        nf = len(self.free_idx)
        xs = ca.SX.sym("theta", nf)
        th = []
        j = 0
        for k, p in enumerate(controller.params):
            if p.fixed:
                th.append(ca.SX(fixed_values[p.name]))
            else:
                th.append(xs[j])
                j += 1
        theta = ca.vertcat(*th) if th else ca.SX(0, 1)
        K = controller.ss(theta)
        self.plants = plants
        self.parts = [p.partition() for p in plants]
        self.shapes = []
        self._buffers = []
        self._arg = np.zeros(nf)
        for parts in self.parts:
            Acl, Bcl, Ccl, Dcl = closed_loop(parts, K)
            mats = [ca.SX(M) for M in (Acl, Bcl, Ccl, Dcl)]
            vec = ca.vertcat(*[ca.vec(M) for M in mats])
            jac = ca.jacobian(vec, xs)
            self.shapes.append([M.shape for M in mats])
            # dense outputs written straight into numpy arrays (casadi's FunctionBuffer): converting
            # the DM results element by element cost more than evaluating them
            dense = ca.Function("cl_dense", [xs], [ca.densify(vec), ca.densify(jac)])
            buf, run = dense.buffer()
            out_vec, out_jac = np.zeros(vec.shape[0]), np.zeros((nf, vec.shape[0]))
            buf.set_arg(0, memoryview(self._arg))
            buf.set_res(0, memoryview(out_vec))
            buf.set_res(1, memoryview(out_jac))  # column-major (nvec x nf) = row-major (nf x nvec)
            self._buffers.append((dense, buf, run, out_vec, out_jac))

    def matrices(self, v: np.ndarray) -> list[tuple[list[np.ndarray], np.ndarray]]:
        out = []
        self._arg[:] = v
        for (_, _, run, out_vec, out_jac), shapes in zip(self._buffers, self.shapes):
            run()
            vec, jac = out_vec.copy(), out_jac.T.copy()
            mats, off = [], 0
            for r, c in shapes:
                mats.append(vec[off:off + r * c].reshape(c, r).T)  # casadi vec is column-major
                off += r * c
            out.append((mats, jac))
        return out


def parameter_scales(prob: ClosedLoopProblem, v0: np.ndarray) -> np.ndarray:
    """Natural unit of every free parameter at ``v0``: the change that moves the closed loop by its own size.

    The closed loop ``(A_cl, B_cl, C_cl, D_cl)`` of every plant is evaluated at ``v0`` with its
    Jacobian; its state coordinates are balanced (``T^-1 A_cl T`` with ``T`` the diagonal of
    powers of 2 of LAPACK's balancing, so that no state's units dominate), and for parameter
    ``k`` the relative sensitivity ``r_k = max_M ||dM/dtheta_k|| / ||M||`` over the four balanced
    matrices (Frobenius norms, matrices that are zero skipped) and over the plants is taken.  The
    scale is ``1/r_k`` rounded to a power of 2: a unit step of the scaled parameter changes the
    closed loop by about its own size.  Scaling an input or output of the plant by ``c`` (``B``
    and ``D12`` by ``c``, say) scales ``r_k`` by ``c`` exactly; for a power of 2 the scaled
    problem is the same optimization to the last bit, and otherwise it differs by rounding
    only.  A parameter the closed loop does not depend on at ``v0`` gets 1.

    Returns
    -------
    ndarray
        One positive scale per free parameter (the units of the parameter).
    """
    import scipy.linalg

    nf = len(prob.free_idx)
    r = np.zeros(nf)
    for (mats, jac), shapes in zip(prob.matrices(np.asarray(v0, float)), prob.shapes):
        A = mats[0]
        if A.size:
            _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        else:
            sc = np.ones(0)
        left = [1.0 / sc[:, None], 1.0 / sc[:, None], np.ones((shapes[2][0], 1)), np.ones((shapes[3][0], 1))]
        right = [sc[None, :], np.ones((1, shapes[1][1])), sc[None, :], np.ones((1, shapes[3][1]))]
        off = 0
        for M, (rows, cols), L, R in zip(mats, shapes, left, right):
            size = rows * cols
            if size:
                Mb = M * L * R
                nM = float(np.linalg.norm(Mb))
                if nM > 0 and math.isfinite(nM):
                    for k in range(nf):
                        dM = jac[off:off + size, k].reshape(cols, rows).T * L * R
                        r[k] = max(r[k], float(np.linalg.norm(dM)) / nM)
            off += size
    out = np.ones(nf)
    ok = (r > 0) & np.isfinite(r)
    out[ok] = np.exp2(-np.round(np.log2(r[ok])))
    return out
