"""The specification of a controller architecture: its gains, its blocks and where they connect.

An :class:`Architecture` is data: the contract gain keys with their units and kinds
(:class:`GainKey`), and the blocks (:class:`BlockSpec`) with the control law of each, the
measured signal it reads and the velocity command it adds to.  Everything else is derived
from it:

* the gains validator (:meth:`Architecture.check_gains`), the only one in mmtool;
* the LTI controller ``u = K(s) y`` (:meth:`Architecture.controller`,
  :meth:`Architecture.matrices`), from which the tuning closes its loops;
* the tunable structure handed to the H-infinity tuner (:meth:`Architecture.structure`);
* the discretized blocks of the export and of the emulator
  (:func:`mmtool.architectures.discrete.discretize`).

Signals and sign conventions (``docs/conventions.md``): ``e_F = F_des - F`` [N];
``xp`` is the passive side relative to the robot flange [m]; the commands are velocities
[m/s], ``u_M`` to the macro (the robot) and ``u_a`` to the micro's active side.  The
measurement vector ``y`` of the LTI controller lists the distinct block inputs in the order
the blocks first read them; the command vector ``u`` lists the commands used, in the
order of :data:`COMMANDS`.

Gain kinds
----------
``"damping"``
    A damping constant ``c`` [N s/m] whose inverse ``1/c`` is the controller gain.
    ``c = inf`` (JSON ``null``) is an infinite damper: that path is off (gain 0).
    ``c = 0`` is refused.  Internally (tuning) the parameter is ``g = 1/c``.
``"gain"``
    A finite gain, any sign.
``"time"``
    A filter time constant [s], finite and ``> 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import OptionError
from .blocks import PDT1, PI, Block, Gain
from .controller import Controller
from .params import TunableParam

__all__ = ["SIGNALS", "COMMANDS", "GAIN_KINDS", "Law", "LAWS", "GainKey", "BlockSpec", "Architecture"]

#: Measured signals a block can read: name -> (unit, {source signal: coefficient}).
#: Source signals are the measurements ``F`` [N], ``xp`` [m] and the references
#: ``F_des`` [N], ``xp_des`` [m].
SIGNALS: dict[str, tuple[str, dict[str, float]]] = {
    "e_F": ("N", {"F_des": 1.0, "F": -1.0}),
    "xp_des - xp": ("m", {"xp_des": 1.0, "xp": -1.0}),
    "xp - xp_des": ("m", {"xp": 1.0, "xp_des": -1.0}),
}

#: Velocity commands [m/s] a block can drive, in the order of the command vector.
COMMANDS: tuple[str, ...] = ("u_M", "u_a")

GAIN_KINDS = ("damping", "gain", "time")


@dataclass(frozen=True)
class Law:
    """A control law of the block library: its parameter roles and its block constructor.

    ``build(name, params)`` returns a :class:`~mmtool.architectures.blocks.Block` whose
    parameters are ``params`` (one :class:`TunableParam` per role, in role order).
    """

    name: str
    roles: tuple[str, ...]
    formula: str
    build: Callable[[str, Sequence[TunableParam]], Block] = field(repr=False, compare=False)


#: The control laws an architecture may place (``docs/architectures.md``).
LAWS: dict[str, Law] = {
    "gain": Law("gain", ("k",), "{k}", lambda n, p: Gain(n, p[0])),
    "pdt1": Law("pdt1", ("k", "c", "T"), "{k} + {c} s/({T} s + 1)", lambda n, p: PDT1(n, k=p[0], c=p[1], T=p[2])),
    "pi": Law("pi", ("kp", "ki"), "{kp} + {ki}/s", lambda n, p: PI(n, kp=p[0], ki=p[1])),
}


@dataclass(frozen=True)
class GainKey:
    """One contract gain of an architecture.

    Parameters
    ----------
    name : str
        Contract key (the JSON key in tune and gains files), e.g. ``"c_F_M"``.
    unit : str
        SI unit, e.g. ``"N s/m"``.
    kind : {"damping", "gain", "time"}
        See the module docstring.
    init : float
        Start value of the tuned parameter (a damping's is ``1/c`` [m/(N s)]): of the right
        order of magnitude, since the tuner scales unbounded parameters by it.
    description : str
        One line for documentation and reports.
    """

    name: str
    unit: str
    kind: str
    init: float
    description: str = ""

    def __post_init__(self) -> None:
        if self.kind not in GAIN_KINDS:
            raise OptionError(f"gain {self.name!r}: kind must be one of {', '.join(GAIN_KINDS)}, "
                              f"got {self.kind!r}")

    @property
    def param(self) -> str:
        """Name of the tuned parameter: ``g...`` (= 1/c) for a damping ``c...``, else the key."""
        if self.kind == "damping":
            return "g" + self.name[1:] if self.name.startswith("c") else "1/" + self.name
        return self.name

    def to_value(self, gain: float) -> float:
        """Contract gain -> tuned parameter value (a damping's inverse; inf -> 0)."""
        if self.kind == "damping":
            return 0.0 if math.isinf(gain) else 1.0 / gain
        return float(gain)

    def from_value(self, value: float) -> float:
        """Tuned parameter value -> contract gain (a zero inverse damping -> inf)."""
        if self.kind == "damping":
            return math.inf if value == 0.0 else 1.0 / value
        return float(value)


@dataclass(frozen=True)
class BlockSpec:
    """One block of an architecture.

    Parameters
    ----------
    name : str
        Block name (export and reports), e.g. ``"position_micro"``.
    law : str
        Key of :data:`LAWS` (``"gain"``, ``"pdt1"``, ``"pi"``).
    input : str
        Measured signal, a key of :data:`SIGNALS`.
    output : str
        Command it adds to, one of :data:`COMMANDS`.
    keys : tuple of str
        Contract gain keys giving the law's parameters, in the order of its roles.
    """

    name: str
    law: str
    input: str
    output: str
    keys: tuple[str, ...]


def _number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.floating, np.integer))


@dataclass(frozen=True)
class Architecture:
    """A controller architecture of one axis (see the module docstring).

    Parameters
    ----------
    name : str
        Architecture name (``--arch``), e.g. ``"unified"``.
    title : str
        Human-readable name.
    gains : tuple of GainKey
        The contract gains, in contract order.
    blocks : tuple of BlockSpec
        The blocks; the commands are the sums of their outputs.
    description : str
        The control law in one or two lines.
    """

    name: str
    title: str
    gains: tuple[GainKey, ...]
    blocks: tuple[BlockSpec, ...]
    description: str = ""

    def __post_init__(self) -> None:
        where = f"architecture {self.name!r}"
        if not self.name or not isinstance(self.name, str):
            raise OptionError(f"architecture name must be a non-empty string, got {self.name!r}")
        keys = [g.name for g in self.gains]
        if len(set(keys)) != len(keys):
            raise OptionError(f"{where}: gain keys must be unique, got {keys}")
        if not self.blocks:
            raise OptionError(f"{where}: needs at least one block")
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise OptionError(f"{where}: block names must be unique, got {names}")
        used: set[str] = set()
        for b in self.blocks:
            if b.law not in LAWS:
                raise OptionError(f"{where}: block {b.name!r} law {b.law!r} unknown; use one of "
                                  f"{', '.join(LAWS)}")
            if b.input not in SIGNALS:
                raise OptionError(f"{where}: block {b.name!r} input {b.input!r} unknown; use one of "
                                  f"{', '.join(SIGNALS)}")
            if b.output not in COMMANDS:
                raise OptionError(f"{where}: block {b.name!r} output {b.output!r} unknown; use one of "
                                  f"{', '.join(COMMANDS)}")
            roles = LAWS[b.law].roles
            if len(b.keys) != len(roles):
                raise OptionError(f"{where}: block {b.name!r} ({b.law}: {', '.join(roles)}) needs "
                                  f"{len(roles)} gain keys, got {list(b.keys)}")
            for k in b.keys:
                if k not in keys:
                    raise OptionError(f"{where}: block {b.name!r} uses gain {k!r}, which is not among "
                                      f"its gains {keys}")
            used.update(b.keys)
        unused = [k for k in keys if k not in used]
        if unused:
            raise OptionError(f"{where}: gains {unused} are used by no block")

    # ------------------------------------------------------------------ structure

    @property
    def keys(self) -> tuple[str, ...]:
        """Contract gain keys, in contract order."""
        return tuple(g.name for g in self.gains)

    @property
    def units(self) -> dict[str, str]:
        """SI unit of every contract gain."""
        return {g.name: g.unit for g in self.gains}

    def gain(self, key: str) -> GainKey:
        """The :class:`GainKey` named ``key``."""
        for g in self.gains:
            if g.name == key:
                return g
        raise OptionError(f"{self.name} has no gain {key!r}; its gains are {', '.join(self.keys)}")

    @property
    def params(self) -> tuple[str, ...]:
        """Tuned parameter names (a damping ``c`` becomes ``g = 1/c``), in contract order."""
        return tuple(g.param for g in self.gains)

    @property
    def measurements(self) -> tuple[str, ...]:
        """The measured signals ``y`` (distinct block inputs, in the order first read)."""
        out: list[str] = []
        for b in self.blocks:
            if b.input not in out:
                out.append(b.input)
        return tuple(out)

    @property
    def commands(self) -> tuple[str, ...]:
        """The commands ``u`` driven by some block, in the order of :data:`COMMANDS`."""
        return tuple(c for c in COMMANDS if any(b.output == c for b in self.blocks))

    @property
    def uses_micro(self) -> bool:
        """True if some block drives the micro's active side (``u_a``); otherwise it is held."""
        return "u_a" in self.commands

    def law(self, block: BlockSpec) -> str:
        """The block's transfer function in its gain keys, e.g. ``"1/c_F_M"`` or
        ``"k_x + c_x s/(T_filter s + 1)"``."""
        law = LAWS[block.law]
        names = {r: ("1/" + k if self.gain(k).kind == "damping" else k) for r, k in zip(law.roles, block.keys)}
        return law.formula.format(**names)

    # ------------------------------------------------------------------ gains

    def check_gains(self, gains: Any, *, source: str = "gains") -> dict[str, float]:
        """Validate contract gains; returns them as floats in contract order (extra keys ignored).

        ``None`` (JSON ``null``) for a damping means ``inf``, an infinite damper (gain 0).

        Raises
        ------
        OptionError
            A missing key, a non-number, a zero damping, a non-finite gain or a time constant
            that is not ``> 0``; the message names ``source``, the key and the fix.
        """
        if not isinstance(gains, Mapping):
            raise OptionError(f"{source}: gains must be an object with keys {', '.join(self.keys)}, "
                              f"got {type(gains).__name__}")
        out: dict[str, float] = {}
        for g in self.gains:
            key = g.name
            if key not in gains:
                raise OptionError(f"{source}: {self.name} gains miss key {key!r} (need {', '.join(self.keys)}; "
                                  f"have {', '.join(map(str, gains)) or 'none'}); give the tune JSON of "
                                  f"that architecture")
            v = gains[key]
            if v is None and g.kind == "damping":
                out[key] = math.inf
                continue
            if not _number(v) or math.isnan(float(v)):
                extra = " (null means an infinite damper only for a damping)" if v is None else ""
                raise OptionError(f"{source}: {self.name} gain {key!r} must be a number, got {v!r}{extra}")
            v = float(v)
            if g.kind == "damping":
                if v == 0.0:
                    raise OptionError(f"{source}: {self.name} damping {key!r} = 0 is not allowed (the gain is "
                                      f"1/{key}); use inf (JSON null) to switch that path off")
            elif g.kind == "time":
                if not (math.isfinite(v) and v > 0.0):
                    raise OptionError(f"{source}: {self.name} gain {key!r} must be a finite time constant > 0 s "
                                      f"(a proper filter), got {v!r}; with a zero derivative gain any "
                                      f"positive value, e.g. 0.01, gives the same controller")
            elif not math.isfinite(v):
                raise OptionError(f"{source}: {self.name} gain {key!r} must be finite, got {v!r}")
            out[key] = v
        return out

    def values(self, gains: Mapping[str, Any], *, source: str = "gains") -> dict[str, float]:
        """Validated contract gains -> tuned parameter values (:attr:`params`)."""
        g = self.check_gains(gains, source=source)
        return {k.param: k.to_value(g[k.name]) for k in self.gains}

    def gains_from_values(self, values: Mapping[str, float]) -> dict[str, float]:
        """Tuned parameter values -> contract gains (``g = 0`` gives ``c = inf``)."""
        missing = [k.param for k in self.gains if k.param not in values]
        if missing:
            raise OptionError(f"{self.name}: parameter values miss {', '.join(missing)} "
                              f"(need {', '.join(self.params)})")
        return {k.name: k.from_value(float(values[k.param])) for k in self.gains}

    def signs(self, gains: Mapping[str, float]) -> dict[str, str]:
        """Sign of every gain of the control law: ``"+"``, ``"-"`` or ``"0"`` (time constants
        are left out; an infinite damper is ``"0"``)."""
        out = {}
        for k in self.gains:
            if k.kind == "time":
                continue
            v = float(gains[k.name])
            if k.kind == "damping" and math.isinf(v):
                out[k.name] = "0"
            else:
                out[k.name] = "+" if v > 0 else "-" if v < 0 else "0"
        return out

    # ------------------------------------------------------------------ controllers

    def structure(self, param: Callable[[GainKey], TunableParam] | None = None) -> Controller:
        """The controller as :class:`~mmtool.architectures.controller.Controller` of tunable blocks.

        Parameters
        ----------
        param : callable, optional
            ``param(gain_key) -> TunableParam`` named ``gain_key.param`` (the tuner's bounds and
            start values); default: unbounded at ``gain_key.init``.  Called once per gain.
        """
        made: dict[str, TunableParam] = {}
        for k in self.gains:
            p = param(k) if param is not None else TunableParam(k.param, k.init)
            if p.name != k.param:
                raise OptionError(f"{self.name}: the parameter of gain {k.name!r} must be named "
                                  f"{k.param!r}, got {p.name!r}")
            made[k.name] = p
        ys, us = self.measurements, self.commands
        placements = [(LAWS[b.law].build(b.name, [made[k] for k in b.keys]), ys.index(b.input),
                       us.index(b.output)) for b in self.blocks]
        return Controller(placements, ny=len(ys), nu=len(us))

    def controller(self, gains: Mapping[str, Any], *, source: str = "gains") -> Controller:
        """The LTI controller ``u = K(s) y`` with every parameter fixed at ``gains``."""
        v = self.values(gains, source=source)
        return self.structure(lambda k: TunableParam(k.param, v[k.param], fixed=True))

    def matrices(self, gains: Mapping[str, Any], *, source: str = "gains") -> tuple[np.ndarray, ...]:
        """``(A, B, C, D)`` of the LTI controller ``u = K(s) y`` (:attr:`measurements` ->
        :attr:`commands`), from contract gains."""
        K = self.controller(gains, source=source)
        A, B, C, D = (np.asarray(M, float) for M in K.ss(K.theta()))
        n = K.n_states
        return A.reshape(n, n), B.reshape(n, K.ny), C.reshape(K.nu, n), D.reshape(K.nu, K.ny)

    def to_control(self, gains: Mapping[str, Any], *, source: str = "gains"):
        """The LTI controller ``u = K(s) y`` as a :class:`control.StateSpace` whose inputs are
        :attr:`measurements` (e.g. ``"e_F"`` [N], ``"xp_des - xp"`` [m]) and whose outputs are
        :attr:`commands` (``"u_M"``, ``"u_a"`` [m/s]), from contract gains (SI units)."""
        import control

        A, B, C, D = self.matrices(gains, source=source)
        return control.ss(A, B, C, D, inputs=list(self.measurements), outputs=list(self.commands),
                          name=f"K_{self.name}")

    def block_matrices(self, gains: Mapping[str, Any], *,
                       source: str = "gains") -> list[tuple[BlockSpec, tuple[np.ndarray, ...]]]:
        """Each block with the ``(A, B, C, D)`` of its law at ``gains`` (SISO)."""
        K = self.controller(gains, source=source)
        out = []
        for spec, (blk, _, _) in zip(self.blocks, K.placements):
            theta = np.array([p.value for p in blk.params], float)
            A, B, C, D = (np.asarray(M, float) for M in blk.ss(theta))
            n = blk.n_states
            out.append((spec, (A.reshape(n, n), B.reshape(n, 1), C.reshape(1, n), D.reshape(1, 1))))
        return out
