"""A controller ``u = K(s) y`` as a sum of blocks, each placed between measurements and commands.

:class:`Controller` composes :mod:`~mmtool.architectures.blocks` into one state space
(numpy or casadi).  An architecture (:mod:`mmtool.architectures.spec`) builds one for its
gains; the tuner builds one from tunable parameters.  See ``docs/architectures.md``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import OptionError
from .blocks import Block, is_casadi
from .params import TunableParam

__all__ = ["Controller"]



class Controller:
    """A controller ``u = K(s) y`` as a sum of tunable blocks.

    Parameters
    ----------
    placements : sequence of (Block, y_indices, u_indices)
        Each block reads the measurements ``y[y_indices]`` (``len == block.n_in``)
        and adds its output to ``u[u_indices]`` (``len == block.n_out``).
    ny, nu : int
        Number of measurements and controls.

    Parameters of the same name in several blocks are one tuned parameter
    (their definitions must agree).
    """

    def __init__(self, placements: Sequence[tuple[Block, Sequence[int], Sequence[int]]], ny: int, nu: int):
        if ny < 1 or nu < 1:
            raise OptionError(f"Controller: ny={ny}, nu={nu} must be >= 1")
        self.ny, self.nu = int(ny), int(nu)
        self.placements: list[tuple[Block, tuple[int, ...], tuple[int, ...]]] = []
        names: dict[str, TunableParam] = {}
        for blk, yi, ui in placements:
            yi = (yi,) if isinstance(yi, (int, np.integer)) else tuple(int(i) for i in yi)
            ui = (ui,) if isinstance(ui, (int, np.integer)) else tuple(int(i) for i in ui)
            if len(yi) != blk.n_in or len(ui) != blk.n_out:
                raise OptionError(f"block {blk.name!r}: needs {blk.n_in} y-indices and {blk.n_out} u-indices, "
                                  f"got y={list(yi)}, u={list(ui)}")
            if any(not 0 <= i < self.ny for i in yi) or any(not 0 <= i < self.nu for i in ui):
                raise OptionError(f"block {blk.name!r}: indices y={list(yi)} u={list(ui)} out of range "
                                  f"(ny={self.ny}, nu={self.nu}; indices start at 0)")
            for p in blk.params:
                if p.name in names and names[p.name] != p:
                    raise OptionError(f"parameter {p.name!r} is defined twice with different settings "
                                      f"({names[p.name]} vs {p}); give one of them another name")
                names[p.name] = p
            self.placements.append((blk, yi, ui))
        self.params: tuple[TunableParam, ...] = tuple(names.values())
        self._index = {p.name: k for k, p in enumerate(self.params)}
        self.n_states = sum(b.n_states for b, _, _ in self.placements)

    @property
    def free(self) -> tuple[TunableParam, ...]:
        """The tuned (not fixed) parameters."""
        return tuple(p for p in self.params if not p.fixed)

    def values(self, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
        """Parameter values: initial values updated by ``overrides`` (unknown names are refused)."""
        out = {p.name: p.value for p in self.params}
        for k, v in (overrides or {}).items():
            if k not in out:
                raise OptionError(f"unknown parameter {k!r}; the controller has {sorted(out)}")
            out[k] = float(v)
        return out

    def ss(self, theta: Any) -> tuple[Any, Any, Any, Any]:
        """``(Ak, Bk, Ck, Dk)`` for the full parameter vector ``theta`` (order of :attr:`params`),
        numpy or casadi."""
        sym = is_casadi(theta)
        nk, ny, nu = self.n_states, self.ny, self.nu
        if sym:
            import casadi as ca

            Ak, Bk, Ck, Dk = ca.SX(nk, nk), ca.SX(nk, ny), ca.SX(nu, nk), ca.SX(nu, ny)
        else:
            Ak, Bk, Ck, Dk = np.zeros((nk, nk)), np.zeros((nk, ny)), np.zeros((nu, nk)), np.zeros((nu, ny))
        off = 0
        for blk, yi, ui in self.placements:
            idx = [self._index[p.name] for p in blk.params]
            if sym:
                import casadi as ca

                th = ca.vertcat(*[theta[i] for i in idx]) if idx else ca.SX(0, 1)
            else:
                th = np.asarray(theta, float)[idx]
            A, B, C, D = blk.ss(th)
            ns = blk.n_states
            for a in range(blk.n_out):
                for b in range(blk.n_in):
                    Dk[ui[a], yi[b]] = Dk[ui[a], yi[b]] + D[a, b]
            for r in range(ns):
                for q in range(ns):
                    Ak[off + r, off + q] = A[r, q]
                for b in range(blk.n_in):
                    Bk[off + r, yi[b]] = Bk[off + r, yi[b]] + B[r, b]
            for a in range(blk.n_out):
                for q in range(ns):
                    Ck[ui[a], off + q] = Ck[ui[a], off + q] + C[a, q]
            off += ns
        return Ak, Bk, Ck, Dk

    def theta(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        v = self.values(values)
        return np.array([v[p.name] for p in self.params], float)

    def to_ss(self, values: Mapping[str, float] | None = None):
        """``control.StateSpace`` of ``K(s)`` (``nu`` outputs, ``ny`` inputs) for the given values."""
        import control

        Ak, Bk, Ck, Dk = self.ss(self.theta(values))
        return control.ss(Ak, Bk, Ck, Dk)

    def __repr__(self) -> str:
        return f"Controller(ny={self.ny}, nu={self.nu}, blocks={[b for b, _, _ in self.placements]})"

