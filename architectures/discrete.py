"""The discretized controller: the difference equations a real-time target runs.

Every block of an architecture (:mod:`~mmtool.architectures.spec`) is a SISO transfer
function from a measured signal to a velocity command.  :func:`discretize` maps each
with the bilinear (Tustin) transform ``s = (2/h) (z - 1)/(z + 1)`` and gives it as

    ``y[k] = b0 x[k] + b1 x[k-1] + ... - a1 y[k-1] - ...``

(``b``, ``a`` in powers of ``z^-1``, ``a[0] = 1``: the form of ``scipy.signal.lfilter``
and of Simulink's *Discrete Transfer Fcn*).  Commands sum over the blocks that drive them.

Initial-condition convention (one for the export, the emulator and the tests): **every
block starts from rest**, ``x[k] = 0`` and ``y[k] = 0`` for ``k < 0``.  So a non-zero first
error gives a PDT1 its full derivative kick on the first sample, exactly as ``lfilter``
with zero initial conditions and as the sampled LTI controller started at a zero state.

:class:`DiscreteRuntime` runs those difference equations (direct form II transposed):
the emulator's controller is a runtime of the same :class:`DiscreteController` that the
export writes, so both execute identical arithmetic.

Tustin maps the left half-plane into the unit disc (a stable filter stays stable) but
warps frequencies, ``w_d = (2/h) tan(w h / 2)``.  A real filter pole at or above the
Nyquist frequency cannot be represented and is refused; one above a fifth of Nyquist is
warped by more than about 3 % and gives a warning.  See ``docs/architectures.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.signal

from ..errors import OptionError
from ..lti.freqresp import dtf_freqresp
from .registry import get
from .spec import COMMANDS, SIGNALS, Architecture

__all__ = ["INITIAL_STATE", "DiscreteBlock", "DiscreteController", "DiscreteRuntime", "discretize", "tustin"]

#: The stated initial-condition convention (also written into every export).
INITIAL_STATE = "zero: x[k] = 0 and y[k] = 0 for k < 0 in every block (the controller starts from rest)"


def tustin(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
           h: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Tustin discretization of a SISO state space at sample period ``h`` [s].

    Returns ``(b, a)`` in powers of ``z^-1`` with ``a[0] = 1``.
    """
    D = np.asarray(D, float).reshape(1, 1)
    if np.asarray(A).size == 0:
        return (float(D[0, 0]),), (1.0,)
    num, den = scipy.signal.ss2tf(A, B, C, D)
    b, a = scipy.signal.bilinear(num[0], den, fs=1.0 / h)
    b = np.atleast_1d(b)
    a = np.atleast_1d(a)
    if b.size < a.size:  # strictly proper: pad the leading z^0 coefficients
        b = np.concatenate([np.zeros(a.size - b.size), b])
    return tuple(float(x) for x in b), tuple(float(x) for x in a)


@dataclass(frozen=True)
class DiscreteBlock:
    """One discretized block ``Y(z)/X(z) = (b0 + b1 z^-1 + ...) / (1 + a1 z^-1 + ...)``.

    Attributes
    ----------
    name, law : str
        Block name and its continuous law in gain keys (e.g. ``"k_x + c_x s/(T_filter s + 1)"``).
    input, output : str
        Measured signal (N or m) and the command it adds to (m/s).
    b, a : tuple of float
        Coefficients in powers of ``z^-1`` (``a[0] = 1``).
    """

    name: str
    law: str
    input: str
    output: str
    b: tuple[float, ...]
    a: tuple[float, ...]

    def freqresp(self, f_hz: np.ndarray, rate_hz: float) -> np.ndarray:
        """Frequency response at ``f_hz`` [Hz] for the sample rate ``rate_hz`` [Hz]."""
        return dtf_freqresp(self.b, self.a, f_hz, rate_hz)

    def to_control(self, rate_hz: float):
        """The block as a discrete :class:`control.TransferFunction` at ``rate_hz`` [Hz]
        (``dt = 1/rate_hz``) with its named input and output (``b``, ``a`` have equal length,
        so the powers of ``z^-1`` are those of ``z``)."""
        import control

        return control.tf(list(self.b), list(self.a), 1.0 / rate_hz, inputs=[self.input],
                          outputs=[self.output], name=self.name)

    def to_dict(self) -> dict[str, Any]:
        return {"input": self.input, "output": self.output, "law": self.law,
                "b": list(self.b), "a": list(self.a)}


@dataclass(frozen=True)
class DiscreteController:
    """All blocks of one architecture at one sample rate ``rate_hz`` [Hz]."""

    arch: str
    rate_hz: float
    blocks: tuple[DiscreteBlock, ...]
    warnings: tuple[str, ...]
    method: str = "tustin"

    def runtime(self) -> "DiscreteRuntime":
        """A fresh runtime (at rest) executing these difference equations."""
        return DiscreteRuntime(self)

    def simulate(self, signals: Mapping[str, Sequence[float]]) -> dict[str, np.ndarray]:
        """Commands for whole sequences of the measured signals (``{signal name: array}``),
        from rest; for tests and offline checks (``scipy.signal.lfilter`` per block)."""
        n = len(next(iter(signals.values())))
        out = {c: np.zeros(n) for c in COMMANDS}
        for blk in self.blocks:
            if blk.input not in signals:
                raise OptionError(f"simulate: block {blk.name!r} reads {blk.input!r}; give that signal")
            out[blk.output] += scipy.signal.lfilter(blk.b, blk.a, np.asarray(signals[blk.input], float))
        return out

    def to_control(self):
        """The whole discrete controller as a :class:`control.StateSpace` (``dt = 1/rate_hz``):
        inputs the measured signals in the order first read, outputs the driven commands
        (:data:`~mmtool.architectures.spec.COMMANDS` order); blocks on one command add up."""
        import control

        ins = list(dict.fromkeys(b.input for b in self.blocks))
        outs = [c for c in COMMANDS if any(b.output == c for b in self.blocks)]
        dt = 1.0 / self.rate_hz
        parts = [[control.tf([0.0], [1.0], dt) for _ in ins] for _ in outs]
        for b in self.blocks:
            i, o = ins.index(b.input), outs.index(b.output)
            parts[o][i] = parts[o][i] + b.to_control(self.rate_hz)
        sys = control.ss(control.combine_tf(parts))
        return control.ss(sys.A, sys.B, sys.C, sys.D, dt, inputs=ins, outputs=outs, name=f"Kd_{self.arch}")

    def to_dict(self) -> dict[str, Any]:
        return {"rate_hz": self.rate_hz, "method": self.method,
                "form": "y[k] = b0 x[k] + b1 x[k-1] + ... - a1 y[k-1] - ... (b, a in powers of z^-1)",
                "initial_state": INITIAL_STATE,
                "blocks": {blk.name: blk.to_dict() for blk in self.blocks},
                "warnings": list(self.warnings)}


class DiscreteRuntime:
    """Executes a :class:`DiscreteController` sample by sample (direct form II transposed).

    :meth:`step` takes the references and measurements of one controller sample and returns
    ``(u_M, u_a)`` [m/s] (a command no block drives is 0).  :meth:`reset` returns to rest.

    The difference equations are compiled into one Python function with the coefficients
    as literals (``repr`` of a float is exact, so the arithmetic is that of the exported
    coefficients); :attr:`source` holds its text.  This keeps a controller sample at the
    cost of a few multiplications, since the emulator calls it every sample.
    """

    def __init__(self, controller: DiscreteController):
        self.controller = controller
        meas: list[str] = []
        for blk in controller.blocks:
            if blk.input not in meas:
                meas.append(blk.input)
        lines = ["def step(F_des, F, xp_des, xp):", "    z = _z"]
        for i, m in enumerate(meas):
            lines.append(f"    x{i} = " + _linear(SIGNALS[m][1].items()))
        outs: dict[str, list[str]] = {c: [] for c in COMMANDS}
        off = 0
        for j, blk in enumerate(controller.blocks):
            x, b, a, n = f"x{meas.index(blk.input)}", blk.b, blk.a, len(blk.a) - 1
            if n == 0:
                lines.append(f"    y{j} = {b[0]!r} * {x}")
            else:
                lines.append(f"    y{j} = {b[0]!r} * {x} + z[{off}]")
                for i in range(1, n + 1):
                    rhs = _linear([(x, b[i]), (f"y{j}", -a[i])] + ([(f"z[{off + i}]", 1.0)] if i < n else []))
                    lines.append(f"    z[{off + i - 1}] = {rhs}")
            outs[blk.output].append(f"y{j}")
            off += n
        lines.append("    return " + ", ".join(" + ".join(outs[c]) if outs[c] else "0.0" for c in COMMANDS))
        self.source = "\n".join(lines) + "\n"
        self._z = [0.0] * off
        namespace: dict[str, Any] = {"_z": self._z}
        exec(compile(self.source, f"<discrete controller {controller.arch}>", "exec"), namespace)
        self.step = namespace["step"]

    def reset(self) -> None:
        """Back to rest: every block's past inputs and outputs are zero."""
        self._z[:] = [0.0] * len(self._z)

    @property
    def state(self) -> tuple[float, ...]:
        """The blocks' internal states (direct form II transposed), in block order."""
        return tuple(self._z)

    def __reduce__(self):
        # copy, deepcopy and pickle rebuild the compiled function around a copy of the state
        return (_restore_runtime, (self.controller, tuple(self._z)))

    def step(self, F_des: float, F: float, xp_des: float, xp: float) -> tuple[float, float]:  # replaced in __init__
        """One sample: references ``F_des`` [N], ``xp_des`` [m], measurements ``F`` [N], ``xp`` [m]."""
        raise NotImplementedError  # pragma: no cover


def _restore_runtime(controller: DiscreteController, state: Sequence[float]) -> DiscreteRuntime:
    rt = DiscreteRuntime(controller)
    rt._z[:] = list(state)
    return rt


def _linear(terms) -> str:
    """Python text of ``sum(c * name)``; signs folded (``-1.0 * F`` -> ``- F``), which is exact."""
    out = ""
    for name, c in terms:
        if c == 0.0:
            continue
        sign, mag = ("-", -c) if c < 0 else ("+", c)
        term = name if mag == 1.0 else f"{mag!r} * {name}"
        out += (f" {sign} " if out else ("-" if sign == "-" else "")) + term
    return out or "0.0"


def _check_rate(rate_hz: Any, source: str) -> float:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not (
            math.isfinite(rate_hz) and rate_hz > 0):
        raise OptionError(f"{source}: must be a sample rate > 0 Hz, got {rate_hz!r}")
    return float(rate_hz)


def discretize(arch: str | Architecture, gains: Mapping[str, Any], rate_hz: float, *,
               bandwidth_hz: float | None = None, source: str = "--export-rate",
               gains_source: str = "gains") -> DiscreteController:
    """Discretize the blocks of ``arch`` at ``rate_hz`` (Tustin; see the module docstring).

    Parameters
    ----------
    arch : str or Architecture
        Architecture (a registered name or a specification).
    gains : mapping
        Contract gains (SI units; ``None`` for a damping is an infinite damper).
    rate_hz : float
        Controller sample rate [Hz], > 0.
    bandwidth_hz : float, optional
        Closed-loop bandwidth [Hz]; a warning is added when it exceeds a tenth of Nyquist.
    source : str
        What the rate is called in messages (the CLI option, or "controller rate").
    gains_source : str
        What the gains are called in messages (a file name, for instance).

    Raises
    ------
    OptionError
        Invalid gains or rate, a real filter pole at or above the Nyquist frequency, or a
        Nyquist frequency below ``bandwidth_hz``.
    """
    spec = get(arch)
    rate = _check_rate(rate_hz, source)
    h = 1.0 / rate
    nyq = rate / 2.0
    if bandwidth_hz is not None and math.isfinite(bandwidth_hz) and bandwidth_hz > nyq:
        raise OptionError(f"{source} {rate:g} Hz: its Nyquist frequency {nyq:g} Hz lies below the design's closed-loop "
                          f"bandwidth {bandwidth_hz:.3g} Hz, which a controller sampled that slowly cannot reach; "
                          f"use {source} >= {20 * bandwidth_hz:.3g} Hz (20 x the bandwidth)")
    warnings: list[str] = []
    blocks = []
    for bspec, (A, B, C, D) in spec.block_matrices(gains, source=gains_source):
        law = bspec.law.upper()
        for p in np.linalg.eigvals(A) if A.size else ():
            f_pole = abs(p) / (2.0 * math.pi)
            if f_pole == 0.0:
                continue
            if f_pole >= nyq:
                tk = [k for k in bspec.keys if spec.gain(k).kind == "time"]
                gsrc = f"{gains_source}: " if gains_source != "gains" else ""
                via = (f" ({', '.join(f'{k} = {float(gains[k]):.4g} s' for k in tk)}: use "
                       f"{' and '.join(tk)} >= {1.0 / (math.pi * rate):.3g} s or ") if tk else " (use "
                raise OptionError(
                    f"{gsrc}{source} {rate:g} Hz: the {law} filter pole of block {bspec.name!r} at {f_pole:.4g} Hz "
                    f"lies at or above the Nyquist frequency {nyq:g} Hz and cannot be represented{via}"
                    f"{source} > {2 * f_pole:.4g} Hz, better >= {10 * f_pole:.4g} Hz)")
            if f_pole > nyq / 5.0:
                warp = math.tan(math.pi * f_pole / rate) / (math.pi * f_pole / rate) - 1.0
                warnings.append(f"{bspec.name}: the {law} filter pole {f_pole:.4g} Hz is above a fifth of the "
                                f"Nyquist frequency {nyq:g} Hz; Tustin warps it by {100 * warp:.1f} %; "
                                f"a rate >= {10 * f_pole:.4g} Hz keeps it accurate")
        b, a = tustin(A, B, C, D, h)
        blocks.append(DiscreteBlock(name=bspec.name, law=spec.law(bspec), input=bspec.input,
                                    output=bspec.output, b=b, a=a))
    if bandwidth_hz is not None and math.isfinite(bandwidth_hz) and bandwidth_hz > nyq / 10.0:
        warnings.append(f"closed-loop bandwidth {bandwidth_hz:.3g} Hz exceeds a tenth of the Nyquist frequency "
                        f"({nyq / 10:g} Hz): the sampled loop will differ from the continuous design; "
                        f"use a rate >= {20 * bandwidth_hz:.3g} Hz")
    return DiscreteController(arch=spec.name, rate_hz=rate, blocks=tuple(blocks), warnings=tuple(warnings))
