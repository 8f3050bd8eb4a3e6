"""Surrogate models of one axis of a macro-micro manipulator (``docs/models.md``).

All quantities are SI inside: m, s, kg, N, rad/s.  Frequencies in Hz appear only
in names ending ``_hz`` (and in the JSON keys ``fc_hz`` of the interface contract).

- :class:`LowPass2` -- second-order velocity loop ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)``
  of the macro (commanded -> actual Cartesian velocity) and of the micro active side.
- :class:`Flexure` -- passive side ``(c s + k) / (m s^2 + c s + k + k_env)``,
  active -> passive relative position.
- :class:`Environment` -- contact stiffness, ``F = k_env * x``.
- :class:`RobotInterface` -- how the robot takes the controller's macro command: a new
  command every ``period_s``, applied ``delay_s`` later (``docs/models.md`` section 9).
- :class:`AxisPlant` -- one axis: macro, micro active side, flexure, environment,
  range of motion and velocity limit, plus optional per-position / per-variant models.
- :class:`Plant` -- the axes of a setup; reads and writes the plant JSON of the contract.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import PlantError

__all__ = [
    "CONTACT_STATE_WORDS",
    "parse_contact_states",
    "LowPass2",
    "Flexure",
    "Environment",
    "RobotInterface",
    "IDEAL_INTERFACE",
    "AxisPlant",
    "Plant",
    "PAPER_TABLE",
    "PAPER_MACRO_FIT",
    "TRUE_MACRO_TABLE",
    "DEFAULT_ROBOT",
    "default_plant",
    "AXES",
]

AXES = ("x", "y", "z")

#: Identified values of the paper (``docs/models.md`` section 7), per axis.  Stiffnesses in N/m.
PAPER_TABLE: dict[str, dict[str, float]] = {
    "x": dict(K_M=1.25, zeta_M=1.0, fc_M_hz=3.20, K_mua=1.29, zeta_mua=0.45, fc_mua_hz=26.87,
              k_low=15e3, k_high=30e3, k_env=40e3),
    "y": dict(K_M=1.26, zeta_M=1.0, fc_M_hz=3.19, K_mua=1.30, zeta_mua=0.45, fc_mua_hz=27.05,
              k_low=15e3, k_high=30e3, k_env=30e3),
    "z": dict(K_M=1.25, zeta_M=1.0, fc_M_hz=3.19, K_mua=1.30, zeta_mua=0.42, fc_mua_hz=20.71,
              k_low=20e3, k_high=40e3, k_env=60e3),
}

#: The paper's model fit of its macro table (simulation fit %, mean and std over the workspace
#: positions); its table is a delay-free lowpass2 fit with zeta = 1 (``docs/models.md`` section 7).
PAPER_MACRO_FIT: dict[str, float] = {"fit_percent": 91.6, "std": 0.6}

#: The TRUE macro velocity loop of the shipped default plant, per axis: the K_M, fc_M (zeta_M = 1)
#: whose emulated macro sweeps, through :data:`DEFAULT_ROBOT`, give back the paper's
#: :data:`PAPER_TABLE` macro values under the paper's delay-free lowpass2 fit with zeta = 1
#: (inferred by :func:`mmtool.emulator.interface_inference.infer_interface`; ``docs/models.md``
#: section 7, ``benchmarks/infer_interface.py``).  The paper's values are that fit, so its lag is
#: not counted twice: the plant's macro is this one and its delay-free fit is the paper's.
TRUE_MACRO_TABLE: dict[str, dict[str, float]] = {
    "x": dict(K_M=1.1614, zeta_M=1.0, fc_M_hz=3.4935),
    "y": dict(K_M=1.1707, zeta_M=1.0, fc_M_hz=3.4819),
    "z": dict(K_M=1.1614, zeta_M=1.0, fc_M_hz=3.4819),
}

#: Labelled assumptions of the shipped default plant (not in the paper; ``docs/models.md`` section 7).
PAYLOAD_KG = 1.5
PASSIVE_MASS_KG = 0.3  # assumption: passive side without payload
FLEXURE_DAMPING = 30.0  # assumption: N s/m
ROM_M = 2.5e-3
V_MAX = 0.1


def _number(d: Mapping[str, Any], key: str, where: str, *, positive: bool = False,
            nonnegative: bool = False, unit: str = "") -> float:
    """Fetch ``d[key]`` as a finite float, with a one-line error naming ``where.key``."""
    if not isinstance(d, Mapping):
        raise PlantError(f"{where}: expected an object with key {key!r}, got {type(d).__name__}; "
                         f"fix the plant description")
    if key not in d:
        raise PlantError(f"{where}: missing key {key!r} (have: {', '.join(map(str, d)) or 'none'}); "
                         f"add it to the plant description")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PlantError(f"{where}.{key}: expected a number{f' in {unit}' if unit else ''}, "
                         f"got {v!r}; fix the plant description")
    v = float(v)
    if not math.isfinite(v):
        raise PlantError(f"{where}.{key}: must be finite, got {v}; fix the plant description")
    if positive and v <= 0:
        raise PlantError(f"{where}.{key}: must be > 0{f' {unit}' if unit else ''}, got {v:g}; "
                         f"fix the plant description")
    if nonnegative and v < 0:
        raise PlantError(f"{where}.{key}: must be >= 0{f' {unit}' if unit else ''}, got {v:g}; "
                         f"fix the plant description")
    return v


@dataclass(frozen=True)
class LowPass2:
    """Second-order low-pass ``K wc^2 / (s^2 + 2 zeta wc s + wc^2)``.

    Parameters
    ----------
    K : float
        Static gain [-] (velocity in / velocity out).
    zeta : float
        Damping ratio [-], > 0.
    wc : float
        Cut-off (natural) angular frequency [rad/s], > 0.
    """

    K: float
    zeta: float
    wc: float

    def __post_init__(self) -> None:
        for name in ("K", "zeta", "wc"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise PlantError(f"LowPass2.{name}: must be finite, got {v}")
        if self.zeta <= 0:
            raise PlantError(f"LowPass2.zeta: must be > 0 (a stable loop), got {self.zeta:g}")
        if self.wc <= 0:
            raise PlantError(f"LowPass2.wc: must be > 0 rad/s, got {self.wc:g}")

    @classmethod
    def from_fc_hz(cls, K: float, zeta: float, fc_hz: float) -> "LowPass2":
        """Build from the cut-off frequency in Hz."""
        return cls(K=float(K), zeta=float(zeta), wc=2.0 * math.pi * float(fc_hz))

    @property
    def fc_hz(self) -> float:
        """Cut-off frequency [Hz]."""
        return self.wc / (2.0 * math.pi)

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients, descending powers of s."""
        w = self.wc
        return np.array([self.K * w * w]), np.array([1.0, 2.0 * self.zeta * w, w * w])

    def tf(self):
        """The model as a :class:`control.TransferFunction`."""
        import control

        return control.tf(*self.num_den())

    def to_control(self, *, input: str = "u", output: str = "v"):
        """The model as a :class:`control.TransferFunction` with named signals
        (e.g. ``input="u_M", output="v_M"`` for the macro)."""
        import control

        return control.tf(*self.num_den(), inputs=[input], outputs=[output])

    def to_dict(self) -> dict[str, float]:
        """JSON keys of the contract: ``K``, ``zeta``, ``fc_hz``."""
        return {"K": self.K, "zeta": self.zeta, "fc_hz": self.fc_hz}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "lowpass2") -> "LowPass2":
        """Read ``{"K", "zeta", "fc_hz"}``; errors name ``where``."""
        K = _number(d, "K", where)
        zeta = _number(d, "zeta", where, positive=True)
        fc = _number(d, "fc_hz", where, positive=True, unit="Hz")
        return cls.from_fc_hz(K, zeta, fc)


@dataclass(frozen=True)
class Flexure:
    """Passive side of the micro: flexure hinge and end-effector mass.

    ``G_mup(s) = (c s + k) / (m s^2 + c s + k + k_env)`` (active -> passive
    relative position).

    Parameters
    ----------
    m : float
        Moving mass of the passive side including payload [kg], > 0.
    c : float
        Flexure damping [N s/m], >= 0.
    k : float
        Flexure stiffness [N/m], > 0.
    """

    m: float
    c: float
    k: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m) and self.m > 0):
            raise PlantError(f"Flexure.m: must be > 0 kg, got {self.m:g}")
        if not (math.isfinite(self.c) and self.c >= 0):
            raise PlantError(f"Flexure.c: must be >= 0 N s/m, got {self.c:g}")
        if not (math.isfinite(self.k) and self.k > 0):
            raise PlantError(f"Flexure.k: must be > 0 N/m, got {self.k:g}")

    def num_den(self, k_env: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of ``G_mup`` for environment stiffness ``k_env`` [N/m]."""
        return (np.array([self.c, self.k]),
                np.array([self.m, self.c, self.k + float(k_env)]))

    def tf(self, k_env: float = 0.0):
        """``G_mup`` as a :class:`control.TransferFunction` (``k_env`` in N/m)."""
        import control

        return control.tf(*self.num_den(k_env))

    def to_control(self, k_env: float = 0.0, *, input: str = "xa", output: str = "xp"):
        """``G_mup`` for ``k_env`` [N/m] as a :class:`control.TransferFunction` with named
        signals (active -> passive position, both relative to the flange [m])."""
        import control

        return control.tf(*self.num_den(k_env), inputs=[input], outputs=[output])

    def natural_frequency(self, k_env: float = 0.0) -> float:
        """Undamped natural frequency sqrt((k + k_env)/m) [rad/s]."""
        return math.sqrt((self.k + k_env) / self.m)

    def to_dict(self) -> dict[str, float]:
        return {"m": self.m, "c": self.c, "k": self.k}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "flexure") -> "Flexure":
        return cls(m=_number(d, "m", where, positive=True, unit="kg"),
                   c=_number(d, "c", where, nonnegative=True, unit="N s/m"),
                   k=_number(d, "k", where, positive=True, unit="N/m"))


@dataclass(frozen=True)
class Environment:
    """Contact stiffness ``k_env`` [N/m] (includes the robot arm's compliance), >= 0."""

    k_env: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.k_env) and self.k_env >= 0):
            raise PlantError(f"Environment.k_env: must be >= 0 N/m, got {self.k_env:g}")

    def to_dict(self) -> dict[str, float]:
        return {"k_env": self.k_env}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "env") -> "Environment":
        return cls(k_env=_number(d, "k_env", where, nonnegative=True, unit="N/m"))


@dataclass(frozen=True)
class RobotInterface:
    """How the robot takes the controller's velocity command (``docs/models.md`` section 9).

    The robot samples the controller's latest macro command every ``period_s`` seconds,
    holds it, and applies it ``delay_s`` seconds later.  The micro takes its command at
    every controller sample.

    Parameters
    ----------
    period_s : float or None
        Command period of the robot interface [s], > 0 (e.g. 0.008 for a 125 Hz streaming
        interface); ``None``: the robot takes every controller sample.
    delay_s : float
        Latency between the robot sampling a command and applying it [s], >= 0.
    """

    period_s: float | None = None
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        p = self.period_s
        if p is not None and (isinstance(p, bool) or not isinstance(p, (int, float))
                              or not math.isfinite(p) or p <= 0):
            raise PlantError(f"robot.period_s: must be a positive period in s (or null: every controller "
                             f"sample), got {p!r}; e.g. 0.008 for a 125 Hz interface")
        d = self.delay_s
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d < 0:
            raise PlantError(f"robot.delay_s: must be a latency >= 0 s, got {d!r}; e.g. 0.004")

    def period(self, controller_period: float) -> float:
        """The robot's command period [s]: ``period_s``, or the controller's when ``None``."""
        return float(controller_period) if self.period_s is None else float(self.period_s)

    def macro_delay(self, controller_period: float) -> float:
        """Equivalent delay of the macro command path [s]: the latency plus half the robot's
        hold period (the zero-order hold's mean delay; ``docs/models.md`` section 9)."""
        return float(self.delay_s) + 0.5 * self.period(controller_period)

    def to_dict(self) -> dict[str, Any]:
        return {"period_s": self.period_s, "delay_s": self.delay_s}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "robot") -> "RobotInterface":
        """Read ``{"period_s": S or null, "delay_s": S}``; errors name ``where``."""
        if not isinstance(d, Mapping):
            raise PlantError(f"{where}: expected an object {{\"period_s\": S or null, \"delay_s\": S}}, "
                             f"got {type(d).__name__}; fix the plant description")
        unknown = [k for k in d if k not in ("period_s", "delay_s")]
        if unknown:
            raise PlantError(f"{where}: unknown key {unknown[0]!r} (allowed: period_s, delay_s); "
                             f"fix the plant description")
        if "period_s" not in d:
            raise PlantError(f"{where}: missing key 'period_s' (a period in s, or null for every "
                             f"controller sample); add it to the plant description")
        period = d["period_s"]
        if period is not None:
            period = _number(d, "period_s", where, positive=True, unit="s")
        delay = _number(d, "delay_s", where, nonnegative=True, unit="s")
        return cls(period_s=period, delay_s=delay)

    def describe(self) -> str:
        """One line for the output, e.g. ``"robot interface: 8 ms period, 2 ms latency"``."""
        per = "every controller sample" if self.period_s is None else f"{self.period_s * 1e3:g} ms period"
        return f"robot interface: {per}, {self.delay_s * 1e3:g} ms latency"


#: The interface assumed when a plant declares none: every controller sample, no latency.
IDEAL_INTERFACE = RobotInterface(period_s=None, delay_s=0.0)

#: The robot interface of the shipped default plant: a 125 Hz streaming interface (8 ms command
#: period) and the latency inferred from the paper's macro fit, 1 ms (``docs/models.md`` section 7;
#: ``benchmarks/infer_interface.py`` recomputes it, with :data:`TRUE_MACRO_TABLE`).
DEFAULT_ROBOT = RobotInterface(period_s=0.008, delay_s=0.001)


#: The words of a contact-state list (``--contact-states``, a plant axis's ``"contact_states"``,
#: a manifest's ``[setup] contact_states``); numbers are multiples of the nominal ``k_env``
#: (docs/tuning.md section 10).
CONTACT_STATE_WORDS = ("free", "contact", "all")


def parse_contact_states(spec: str | Sequence[Any], *, source: str = "--contact-states",
                         error: type[Exception] | None = None) -> tuple[Any, ...]:
    """Tokens of a contact-state list: ``"free"``, ``"contact"``, ``"all"`` or positive numbers
    (multiples of the nominal ``k_env``), as a comma string or a list.

    Raises
    ------
    OptionError
        An unknown token, a number that is not finite and > 0, or an empty list (``error``
        instead, e.g. :class:`PlantError` for a plant file's key).
    """
    from .errors import OptionError

    err = error or OptionError
    if not isinstance(spec, (str, list, tuple)):
        raise err(f"{source}: expected a comma list or a list of contact states, got {type(spec).__name__}; "
                  f"give e.g. \"all\" or [\"free\", \"contact\", 3]")
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    out: list[Any] = []
    for it in items:
        if isinstance(it, str) and it.strip().lower() in CONTACT_STATE_WORDS:
            out.append(it.strip().lower())
            continue
        try:
            if isinstance(it, bool):
                raise TypeError
            v = float(it)
        except (TypeError, ValueError):
            raise err(f"{source}: {it!r} is not a contact state; give a comma list of free, contact, all "
                              f"or multiples of the nominal k_env, e.g. free,0.1,contact,3") from None
        if not (math.isfinite(v) and v > 0):
            raise err(f"{source}: {it!r}: a multiple of the nominal k_env must be finite and > 0 "
                              f"(free air is 'free'), e.g. 0.1 or 3")
        out.append(v)
    if not out:
        raise err(f"{source}: empty list; give e.g. all, or contact for the paper's one model")
    return tuple(out)



@dataclass(frozen=True)
class AxisPlant:
    """One axis of the macro-micro manipulator.

    Parameters
    ----------
    macro : LowPass2
        Macro velocity loop (nominal, e.g. mean over workspace positions).
    micro_active : LowPass2
        Micro active-side velocity loop.
    flexure : Flexure
        Passive side (nominal variant).
    env : Environment
        Environment stiffness at the working location.
    rom_m : float
        Micro range of motion, +- [m].
    v_max : float
        Micro active-side velocity limit [m/s].
    macro_variants : tuple of LowPass2
        Macro models at other workspace positions (for robust tuning), may be empty.
    flexure_variants : mapping str -> Flexure
        Named flexure variants (``"low"``, ``"high"`` stiffness), may be empty.
    extra : mapping
        Further JSON keys of this axis, kept verbatim (positions, std, stiffness map...).
    robot : RobotInterface or None
        The robot's command interface; ``None``: not declared (every controller sample, no
        latency; :attr:`interface` gives that, and the outputs say so).
    """

    macro: LowPass2
    micro_active: LowPass2
    flexure: Flexure
    env: Environment
    rom_m: float = ROM_M
    v_max: float = V_MAX
    macro_variants: tuple[LowPass2, ...] = ()
    flexure_variants: Mapping[str, Flexure] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    robot: RobotInterface | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rom_m) and self.rom_m > 0):
            raise PlantError(f"AxisPlant.rom_m: must be > 0 m, got {self.rom_m:g}")
        if not (math.isfinite(self.v_max) and self.v_max > 0):
            raise PlantError(f"AxisPlant.v_max: must be > 0 m/s, got {self.v_max:g}")

    @property
    def k_env(self) -> float:
        return self.env.k_env

    @property
    def interface(self) -> RobotInterface:
        """The robot interface: the declared one, or :data:`IDEAL_INTERFACE`."""
        return IDEAL_INTERFACE if self.robot is None else self.robot

    def with_robot(self, period_s: float | None = ..., delay_s: float | None = None) -> "AxisPlant":
        """A copy with the robot interface overridden (``...``/``None``: keep that value)."""
        cur = self.interface
        return replace(self, robot=RobotInterface(period_s=cur.period_s if period_s is ... else period_s,
                                                  delay_s=cur.delay_s if delay_s is None else delay_s))

    def with_flexure(self, variant: str) -> "AxisPlant":
        """A copy whose nominal flexure is the named variant."""
        if variant not in self.flexure_variants:
            raise PlantError(f"flexure variant {variant!r} not in the plant "
                             f"(have: {', '.join(self.flexure_variants) or 'none'})")
        return replace(self, flexure=self.flexure_variants[variant])

    def transfer_functions(self) -> dict[str, dict[str, Any]]:
        """The axis's blocks as JSON-ready transfer functions (descending powers of s, SI units).

        ``{"macro": {input "u_M", output "v_M"}, "micro_active": {"u_a" -> "v_a"},
        "flexure": {"xa" -> "xp", with this axis's k_env}}``, each with ``num``, ``den``, and
        for every flexure variant ``"flexure_<name>"``; ``docs/models.md`` has the models.
        """
        out: dict[str, dict[str, Any]] = {}
        for name, model, inp, outp in (("macro", self.macro, "u_M", "v_M"),
                                       ("micro_active", self.micro_active, "u_a", "v_a")):
            num, den = model.num_den()
            out[name] = {"input": inp, "output": outp, "num": num.tolist(), "den": den.tolist()}
        flex = {"flexure": self.flexure, **{f"flexure_{k}": f for k, f in self.flexure_variants.items()}}
        for name, f in flex.items():
            num, den = f.num_den(self.k_env)
            out[name] = {"input": "xa", "output": "xp", "num": num.tolist(), "den": den.tolist(),
                         "k_env": self.k_env}
        return out

    def to_control(self) -> dict[str, Any]:
        """The blocks of :meth:`transfer_functions` as :class:`control.TransferFunction`
        with named input and output (e.g. ``to_control()["macro"]`` is ``u_M -> v_M``)."""
        import control

        return {name: control.tf(t["num"], t["den"], inputs=[t["input"]], outputs=[t["output"]])
                for name, t in self.transfer_functions().items()}

    def micro_tf(self):
        """``G_mu = G_mup * (1/s) * G_mua`` (commanded active velocity -> passive position)."""
        import control

        s = control.tf("s")
        return self.flexure.tf(self.k_env) * (1 / s) * self.micro_active.tf()

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(self.extra)
        d.update({
            "macro": self.macro.to_dict(),
            "micro_active": self.micro_active.to_dict(),
            "flexure": self.flexure.to_dict(),
            "env": self.env.to_dict(),
            "rom_m": self.rom_m,
            "v_max": self.v_max,
        })
        if self.macro_variants:
            d["macro_variants"] = [m.to_dict() for m in self.macro_variants]
        if self.flexure_variants:
            d["flexure_variants"] = {k: f.to_dict() for k, f in self.flexure_variants.items()}
        if self.robot is not None:
            d["robot"] = self.robot.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "axis") -> "AxisPlant":
        if not isinstance(d, Mapping):
            raise PlantError(f"{where}: expected an object, got {type(d).__name__}; fix the plant description")
        for key in ("macro", "micro_active", "flexure", "env"):
            if key not in d:
                raise PlantError(f"{where}: missing key {key!r} (have: {', '.join(map(str, d)) or 'none'}); "
                                 f"add it to the plant description")
        known = {"macro", "micro_active", "flexure", "env", "rom_m", "v_max",
                 "macro_variants", "flexure_variants", "robot"}
        variants = d.get("macro_variants", [])
        if not isinstance(variants, list):
            raise PlantError(f"{where}.macro_variants: expected a list of {{K, zeta, fc_hz}}, "
                             f"got {type(variants).__name__}")
        fvars = d.get("flexure_variants", {})
        if not isinstance(fvars, Mapping):
            raise PlantError(f"{where}.flexure_variants: expected an object name -> {{m, c, k}}, "
                             f"got {type(fvars).__name__}")
        return cls(
            macro=LowPass2.from_dict(d["macro"], f"{where}.macro"),
            micro_active=LowPass2.from_dict(d["micro_active"], f"{where}.micro_active"),
            flexure=Flexure.from_dict(d["flexure"], f"{where}.flexure"),
            env=Environment.from_dict(d["env"], f"{where}.env"),
            rom_m=_number(d, "rom_m", where, positive=True, unit="m") if "rom_m" in d else ROM_M,
            v_max=_number(d, "v_max", where, positive=True, unit="m/s") if "v_max" in d else V_MAX,
            macro_variants=tuple(LowPass2.from_dict(v, f"{where}.macro_variants[{i}]")
                                 for i, v in enumerate(variants)),
            flexure_variants={str(k): Flexure.from_dict(v, f"{where}.flexure_variants.{k}")
                              for k, v in fvars.items()},
            extra={k: (list(parse_contact_states(v, source=f"{where}.contact_states", error=PlantError))
                       if k == "contact_states" else v) for k, v in d.items() if k not in known},
            robot=RobotInterface.from_dict(d["robot"], f"{where}.robot") if "robot" in d else None,
        )


@dataclass(frozen=True)
class Plant:
    """The axes of a macro-micro setup (the plant JSON of the interface contract)."""

    axes: Mapping[str, AxisPlant]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def axis(self, name: str) -> AxisPlant:
        """The named axis, with a clear error if it is not in the plant."""
        if name not in self.axes:
            raise PlantError(f"axis {name!r} not in the plant (have: {', '.join(self.axes) or 'none'}); "
                             f"use --axis with one of those")
        return self.axes[name]

    def with_robot(self, period_s: float | None = ..., delay_s: float | None = None) -> "Plant":
        """A copy whose every axis has its robot interface overridden (:meth:`AxisPlant.with_robot`)."""
        return replace(self, axes={k: a.with_robot(period_s, delay_s) for k, a in self.axes.items()})

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(self.meta)
        d["axes"] = {k: a.to_dict() for k, a in self.axes.items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "plant") -> "Plant":
        """Validate and read a plant description; errors start with ``source``."""
        if not isinstance(d, Mapping) or "axes" not in d:
            raise PlantError(f"{source}: missing top-level key 'axes' (expected "
                             f'{{"axes": {{"x": {{...}}}}}}); fix the plant file')
        axes = d["axes"]
        if not isinstance(axes, Mapping) or not axes:
            raise PlantError(f"{source}: 'axes' must be a non-empty object of axis name -> model; fix the plant file")
        return cls(axes={str(k): AxisPlant.from_dict(v, f"{source}: axes.{k}") for k, v in axes.items()},
                   meta={k: v for k, v in d.items() if k != "axes"})


def default_axis(axis: str = "x", *, stiffness: str = "low") -> AxisPlant:
    """The shipped default plant's ``axis``: the paper's identified values, its robot interface
    and the labelled assumptions (``docs/models.md`` section 7).

    The macro is the TRUE one (:data:`TRUE_MACRO_TABLE`) behind the paper's delay-free fit
    (:data:`PAPER_TABLE`), with the robot interface :data:`DEFAULT_ROBOT` (8 ms period, 1 ms
    latency) inferred with it.  Micro, flexure stiffnesses and ``k_env`` are the paper's.
    Passive-side mass 0.3 kg + 1.5 kg payload (m = 1.8 kg) and flexure damping
    c = 30 N s/m are assumptions (not in the paper).
    """
    if axis not in PAPER_TABLE:
        raise PlantError(f"axis {axis!r} unknown (have: {', '.join(PAPER_TABLE)})")
    if stiffness not in ("low", "high"):
        raise PlantError(f"flexure stiffness {stiffness!r} unknown (use 'low' or 'high')")
    p = PAPER_TABLE[axis]
    t = TRUE_MACRO_TABLE[axis]
    m = PASSIVE_MASS_KG + PAYLOAD_KG
    variants = {v: Flexure(m=m, c=FLEXURE_DAMPING, k=p[f"k_{v}"]) for v in ("low", "high")}
    return AxisPlant(
        macro=LowPass2.from_fc_hz(t["K_M"], t["zeta_M"], t["fc_M_hz"]),
        micro_active=LowPass2.from_fc_hz(p["K_mua"], p["zeta_mua"], p["fc_mua_hz"]),
        flexure=variants[stiffness],
        env=Environment(p["k_env"]),
        rom_m=ROM_M,
        v_max=V_MAX,
        flexure_variants=variants,
        robot=DEFAULT_ROBOT,
    )


def default_plant(*, stiffness: str = "low") -> Plant:
    """The shipped default plant: FANUC LR Mate 200iD/7L + ARCC, all three axes."""
    return Plant(
        axes={a: default_axis(a, stiffness=stiffness) for a in AXES},
        meta={
            "setup": "FANUC LR Mate 200iD/7L + ARCC (paper values)",
            "assumptions": {
                "passive_mass_kg": PASSIVE_MASS_KG,
                "payload_kg": PAYLOAD_KG,
                "flexure_damping_Ns_per_m": FLEXURE_DAMPING,
                "note": "passive-side mass and flexure damping are not in the paper",
            },
            "inferred": {
                "robot": DEFAULT_ROBOT.to_dict(),
                "macro": {a: {"K": v["K_M"], "zeta": v["zeta_M"], "fc_hz": v["fc_M_hz"]}
                          for a, v in TRUE_MACRO_TABLE.items()},
                "paper_macro_fit": {a: {"K": v["K_M"], "zeta": v["zeta_M"], "fc_hz": v["fc_M_hz"]}
                                    for a, v in PAPER_TABLE.items()},
                "note": ("robot interface (125 Hz streaming, latency) and the true macro inferred so "
                         "that the paper's delay-free macro fit (paper_macro_fit, fit 91.6 +- 0.6 %) "
                         "is reproduced; docs/models.md section 7"),
            },
            "default_flexure": stiffness,
        },
    )
