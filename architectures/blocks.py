"""The block library: each control law's continuous state space, defined once.

Every block is ``(A(theta), B(theta), C(theta), D(theta))`` with ``theta`` its parameters;
:meth:`Block.ss` works for a numpy vector and for a casadi ``SX`` vector alike, so the
same definition gives the numeric controller (analysis, discretization, emulation) and
the symbolic one the tuner differentiates.  See ``docs/architectures.md``.

================ ============================== ========
block            transfer function               states
================ ============================== ========
:class:`Gain`    ``k``                           0
:class:`StaticGain` a matrix ``K``               0
:class:`PDT1`    ``k + c s / (T s + 1)``          1
:class:`PI`      ``kp + ki / s``                  1
:class:`PID`     ``kp + ki/s + kd s/(Tf s + 1)``  2
:class:`UserBlock` any ``fn(theta)``             any
================ ============================== ========
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import OptionError
from .params import TunableParam, as_param

__all__ = ["Block", "StaticGain", "Gain", "PDT1", "PI", "PID", "UserBlock", "is_casadi", "matrix"]


def is_casadi(theta: Any) -> bool:
    try:
        import casadi as ca
    except ImportError:  # pragma: no cover
        return False
    return isinstance(theta, (ca.SX, ca.MX, ca.DM))


def matrix(rows: Sequence[Sequence[Any]], nr: int, nc: int, sym: bool) -> Any:
    """A matrix from nested lists of scalars (numpy or casadi, as ``sym`` says)."""
    if sym:
        import casadi as ca

        if nr == 0 or nc == 0:
            return ca.SX(nr, nc)
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])
    if nr == 0 or nc == 0:
        return np.zeros((nr, nc))
    return np.array([[float(e) for e in row] for row in rows], dtype=float)


class Block:
    """A tunable LTI block ``(A(theta), B(theta), C(theta), D(theta))``.

    Subclasses define ``name``, ``params`` (tuple of :class:`TunableParam`),
    ``n_in``, ``n_out``, ``n_states`` and :meth:`ss`, which must work for a
    numpy vector AND a casadi ``SX`` vector ``theta`` (this block's parameters
    in the order of ``params``): use only ``+ - * /``, ``**`` and casadi-aware
    functions, and build matrices with the ``sym`` flag given by the caller.
    """

    name: str
    params: tuple[TunableParam, ...]
    n_in: int
    n_out: int
    n_states: int

    def ss(self, theta: Any) -> tuple[Any, Any, Any, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_ss(self, values: Mapping[str, float] | None = None):
        """The block as a ``control.StateSpace`` for parameter values (default: initial values)."""
        import control

        theta = np.array([(values or {}).get(p.name, p.value) for p in self.params], float)
        A, B, C, D = (np.asarray(M, float) for M in self.ss(theta))
        return control.ss(A.reshape(self.n_states, self.n_states), B.reshape(self.n_states, self.n_in),
                          C.reshape(self.n_out, self.n_states), D.reshape(self.n_out, self.n_in))

    def __repr__(self) -> str:
        ps = ", ".join(f"{p.name}={p.value:g}" for p in self.params)
        return f"{type(self).__name__}({self.name!r}: {ps})"


class StaticGain(Block):
    """A static gain matrix ``u = K y`` (``n_out x n_in``), every entry tunable.

    Parameters
    ----------
    name : str
        Block name; entries are named ``"{name}[i,j]"``.
    n_out, n_in : int
        Shape of ``K``.
    value : array_like, optional
        Initial matrix (default zeros).
    lower, upper : float or array_like
        Bounds per entry.
    fixed : array_like of bool, optional
        Entries that are not tuned (structure: fixed zeros, for instance).
    """

    def __init__(self, name: str, n_out: int, n_in: int, *, value: Any = None,
                 lower: Any = -math.inf, upper: Any = math.inf, fixed: Any = False):
        if n_out < 1 or n_in < 1:
            raise OptionError(f"StaticGain {name!r}: n_out={n_out}, n_in={n_in} must be >= 1")
        K0 = np.zeros((n_out, n_in)) if value is None else np.asarray(value, float).reshape(n_out, n_in)
        lo = np.broadcast_to(np.asarray(lower, float), (n_out, n_in))
        hi = np.broadcast_to(np.asarray(upper, float), (n_out, n_in))
        fx = np.broadcast_to(np.asarray(fixed, bool), (n_out, n_in))
        self.name, self.n_out, self.n_in, self.n_states = name, n_out, n_in, 0
        self.params = tuple(TunableParam(f"{name}[{i},{j}]", K0[i, j], lo[i, j], hi[i, j], bool(fx[i, j]))
                            for i in range(n_out) for j in range(n_in))

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        rows = [[theta[i * self.n_in + j] for j in range(self.n_in)] for i in range(self.n_out)]
        return (matrix([], 0, 0, sym), matrix([], 0, self.n_in, sym), matrix([], self.n_out, 0, sym),
                matrix(rows, self.n_out, self.n_in, sym))

    def matrix(self, values: Mapping[str, float]) -> np.ndarray:
        """The gain matrix for the given parameter values."""
        return np.array([values.get(p.name, p.value) for p in self.params], float).reshape(self.n_out, self.n_in)


class Gain(Block):
    """A scalar tunable gain ``u = k y``; its parameter is called ``name`` itself.

    Parameters
    ----------
    name : str
        Parameter name.
    value : float or TunableParam
        Initial value (or a full parameter definition).
    lower, upper, fixed, log :
        As in :class:`TunableParam` (used when ``value`` is a float).
    """

    def __init__(self, name: str, value: TunableParam | float = 0.0, *, lower: float = -math.inf,
                 upper: float = math.inf, fixed: bool = False, log: bool = False):
        self.name, self.n_in, self.n_out, self.n_states = name, 1, 1, 0
        self.params = (as_param(value, name, 0.0, lower=lower, upper=upper, fixed=fixed, log=log),)

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        return (matrix([], 0, 0, sym), matrix([], 0, 1, sym), matrix([], 1, 0, sym),
                matrix([[theta[0]]], 1, 1, sym))


class PDT1(Block):
    """``G(s) = k + c s / (T s + 1)``: proportional + filtered derivative (SISO, one state).

    Realization ``A = -1/T, B = 1, C = -c/T^2, D = k + c/T``.

    Parameters
    ----------
    name : str
        Block name; default parameter names ``"{name}.k"``, ``"{name}.c"``, ``"{name}.T"``
        (or ``k_name``, ``c_name``, ``T_name``).
    k : float or TunableParam
        Proportional gain [output unit / input unit].
    c : float or TunableParam
        Derivative gain [output unit * s / input unit].
    T : float or TunableParam
        Filter time constant [s] (> 0; log-scaled).
    k_lower, k_upper, c_lower, c_upper, T_lower, T_upper : float
        Bounds used when ``k``, ``c``, ``T`` are floats (``T_lower`` defaults to 1e-6 s).
    k_fixed, c_fixed, T_fixed : bool
        Keep that parameter at its value.
    k_name, c_name, T_name : str, optional
        Parameter names (e.g. ``"k_x"``, ``"c_x"``, ``"T_filter"``).
    """

    def __init__(self, name: str, *, k: TunableParam | float = 0.0, c: TunableParam | float = 0.0,
                 T: TunableParam | float = 0.01,
                 k_lower: float = -math.inf, k_upper: float = math.inf,
                 c_lower: float = -math.inf, c_upper: float = math.inf,
                 T_lower: float = 1e-6, T_upper: float = math.inf,
                 k_fixed: bool = False, c_fixed: bool = False, T_fixed: bool = False,
                 k_name: str | None = None, c_name: str | None = None, T_name: str | None = None):
        self.name, self.n_in, self.n_out, self.n_states = name, 1, 1, 1
        self.params = (as_param(k, k_name or f"{name}.k", 0.0, lower=k_lower, upper=k_upper, fixed=k_fixed),
                       as_param(c, c_name or f"{name}.c", 0.0, lower=c_lower, upper=c_upper, fixed=c_fixed),
                       as_param(T, T_name or f"{name}.T", 0.01, lower=T_lower, upper=T_upper, fixed=T_fixed,
                              log=True))

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        k, c, T = theta[0], theta[1], theta[2]
        return (matrix([[-1 / T]], 1, 1, sym), matrix([[1]], 1, 1, sym),
                matrix([[-c / (T * T)]], 1, 1, sym), matrix([[k + c / T]], 1, 1, sym))


class PI(Block):
    """``G(s) = kp + ki / s``: proportional + integral (SISO, one state).

    Realization ``A = 0, B = 1, C = ki, D = kp``.

    Parameters
    ----------
    name : str
        Block name; default parameter names ``"{name}.kp"``, ``"{name}.ki"``
        (or ``kp_name``, ``ki_name``).
    kp : float or TunableParam
        Proportional gain [output unit / input unit].
    ki : float or TunableParam
        Integral gain [output unit / (input unit s)].
    kp_name, ki_name : str, optional
        Parameter names.
    """

    def __init__(self, name: str, *, kp: TunableParam | float = 0.0, ki: TunableParam | float = 0.0,
                 kp_name: str | None = None, ki_name: str | None = None):
        self.name, self.n_in, self.n_out, self.n_states = name, 1, 1, 1
        self.params = (as_param(kp, kp_name or f"{name}.kp", 0.0), as_param(ki, ki_name or f"{name}.ki", 0.0))

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        kp, ki = theta[0], theta[1]
        return (matrix([[0]], 1, 1, sym), matrix([[1]], 1, 1, sym), matrix([[ki]], 1, 1, sym),
                matrix([[kp]], 1, 1, sym))


class PID(Block):
    """``G(s) = kp + ki / s + kd s / (Tf s + 1)`` (SISO, two states).

    Parameters
    ----------
    name : str
        Block name; parameter names ``"{name}.kp"``, ``.ki``, ``.kd``, ``.Tf``.
    kp, ki, kd : float or TunableParam
        Proportional, integral [1/s] and derivative [s] gains (unbounded when floats).
    Tf : float or TunableParam
        Derivative filter time constant [s] (> 0, log-scaled; ``Tf_lower`` default 1e-6 s).
    Tf_lower, Tf_upper : float
        Bounds of ``Tf`` when it is a float.
    """

    def __init__(self, name: str, *, kp: TunableParam | float = 0.0, ki: TunableParam | float = 0.0,
                 kd: TunableParam | float = 0.0, Tf: TunableParam | float = 0.01,
                 Tf_lower: float = 1e-6, Tf_upper: float = math.inf):
        self.name, self.n_in, self.n_out, self.n_states = name, 1, 1, 2
        self.params = (as_param(kp, f"{name}.kp", 0.0), as_param(ki, f"{name}.ki", 0.0),
                       as_param(kd, f"{name}.kd", 0.0),
                       as_param(Tf, f"{name}.Tf", 0.01, lower=Tf_lower, upper=Tf_upper, log=True))

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        kp, ki, kd, Tf = theta[0], theta[1], theta[2], theta[3]
        return (matrix([[0, 0], [0, -1 / Tf]], 2, 2, sym), matrix([[1], [1]], 2, 1, sym),
                matrix([[ki, -kd / (Tf * Tf)]], 1, 2, sym), matrix([[kp + kd / Tf]], 1, 1, sym))


class UserBlock(Block):
    """A block defined by a function ``fn(theta) -> (A, B, C, D)``.

    ``fn`` receives this block's parameter vector (numpy array or casadi SX, in
    the order of ``params``) and must return the four matrices as nested lists
    of scalar expressions or as numpy / casadi matrices; it must use only
    arithmetic (and casadi-aware functions such as ``casadi.exp``) so that the
    same code serves numpy and casadi.

    Parameters
    ----------
    name : str
        Block name.
    params : sequence of TunableParam
        The block's parameters.
    fn : callable
        ``fn(theta) -> (A, B, C, D)``.
    n_in, n_out, n_states : int
        Dimensions.
    """

    def __init__(self, name: str, params: Sequence[TunableParam], fn: Callable[[Any], tuple],
                 *, n_in: int, n_out: int, n_states: int):
        self.name, self.n_in, self.n_out, self.n_states = name, n_in, n_out, n_states
        self.params = tuple(params)
        self.fn = fn

    def ss(self, theta: Any):
        sym = is_casadi(theta)
        shapes = [(self.n_states, self.n_states), (self.n_states, self.n_in),
                  (self.n_out, self.n_states), (self.n_out, self.n_in)]
        out = []
        for M, (r, c) in zip(self.fn(theta), shapes):
            if isinstance(M, (list, tuple)):
                M = matrix(M, r, c, sym)
            elif sym:
                import casadi as ca

                M = ca.SX(M) if not isinstance(M, ca.SX) else M
                if M.shape != (r, c):
                    M = ca.reshape(M, r, c)
            else:
                M = np.asarray(M, float).reshape(r, c)
            out.append(M)
        return tuple(out)

