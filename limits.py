"""Plausible ranges of every numeric command-line option and plant value: one table.

``docs/errors.md`` ("Plausible ranges") prints this table, and ``tests/test_limits.py`` checks
that the two agree row by row.  Each :class:`Limit` has a range outside which the value is
refused (an option: :class:`~mmtool.errors.OptionError`, exit 2; a plant file's value:
:class:`~mmtool.errors.PlantError`, exit 1) and a narrower plausible range outside which it is
accepted with a warning on stderr; both messages start with the option or key, give the range
and the physical reason.

Adding an option (e.g. a new option of ``mmtool tune``): add a row to :data:`OPTIONS` keyed by
the flag (``"--min-disk-margin"``), or by ``"COMMAND --flag"`` where the same flag means
something else in another command (``"export --rate"``); add the same row to the table in
``docs/errors.md``.  The CLI checks every numeric option of every command against it (in
:func:`mmtool.cli.handled`), so nothing else is needed; ``tests/test_limits.py`` fails until the
docs row is there.  A numeric option without a row fails ``tests/test_limits.py`` too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

from .errors import OptionError, PlantError

__all__ = ["Limit", "OPTIONS", "PLANT", "CONTROLLER_NYQUIST_HZ", "option_limit", "check_option", "check_plant",
           "markdown_rows"]

#: Nyquist frequency of the 1 kHz controller the plant models serve (``tuning.interface.CONTROLLER_RATE_HZ``
#: / 2; a test keeps them equal).
CONTROLLER_NYQUIST_HZ = 500.0

INF = math.inf


@dataclass(frozen=True)
class Limit:
    """Refused outside ``[lo, hi]`` (``lo_open``/``hi_open``: the bound itself refused too); warned
    outside ``[warn_lo, warn_hi]``.  ``unit`` as printed; ``reason``: why, physically."""

    lo: float
    hi: float
    unit: str
    reason: str
    warn_lo: float | None = None
    warn_hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def refused_range(self) -> str:
        lo = "-inf" if self.lo == -INF else f"{self.lo:g}"
        hi = "inf" if self.hi == INF else f"{self.hi:g}"
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def plausible_range(self) -> str:
        lo = self.lo if self.warn_lo is None else self.warn_lo
        hi = self.hi if self.warn_hi is None else self.warn_hi
        lo_s = "-inf" if lo == -INF else f"{lo:g}"
        hi_s = "inf" if hi == INF else f"{hi:g}"
        return f"[{lo_s}, {hi_s}]"

    def judge(self, v: float) -> str | None:
        """``"refused"``, ``"warned"`` or ``None`` (plausible) for the value ``v``."""
        if not math.isfinite(v) and not (v == INF and self.hi == INF and not self.hi_open):
            return "refused"
        if v < self.lo or v > self.hi or (self.lo_open and v == self.lo) or (self.hi_open and v == self.hi):
            return "refused"
        if (self.warn_lo is not None and v < self.warn_lo) or (self.warn_hi is not None and v > self.warn_hi):
            return "warned"
        return None

    def message(self, name: str, v: float, verdict: str) -> str:
        unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
        if verdict == "refused":
            where = "not a finite number" if not math.isfinite(v) else f"outside {self.refused_range()}{unit}"
            return f"{name} {v:g}: {where}, the range that can mean anything here: {self.reason}"
        return (f"{name} {v:g}: outside the plausible range {self.plausible_range()}{unit} (accepted): "
                f"{self.reason}")


_ROBOT_PERIOD = Limit(1e-4, 1.0, "s", "robot interfaces stream commands every 1-100 ms (e.g. 0.008 s = 125 Hz); "
                      "faster than the 1 kHz controller changes nothing, slower than 1 s is no streaming interface",
                      warn_lo=1e-3, warn_hi=0.1)
_ROBOT_DELAY = Limit(0.0, 1.0, "s", "robot interfaces add 1-50 ms of latency; a delay of seconds leaves the macro "
                     "loop no bandwidth and the emulator would hold every 1 ms command of it", warn_hi=0.1)
_SEED = Limit(0, INF, "-", "a seed of numpy's generators is an integer >= 0")
_JOBS = Limit(0, 1024, "-", "worker processes (0: one per CPU); more than the CPUs only adds memory and start-up",
              warn_hi=64)
_STARTS = Limit(1, 10_000, "-", "multistart size; each start costs one local solve (the default 8 finds the "
                "paper's optima)", warn_hi=200)
_MARGIN = Limit(-1e4, 0.0, "1/s", "a closed-loop spectral abscissa below 0 (stable); faster than -1e4 1/s is "
                "beyond the 1 kHz controller's reach", hi_open=True, warn_lo=-100.0)
_SAMPLE_RATE = Limit(0.0, 1e6, "Hz", "data loggers and real-time targets sample at 10 Hz-100 kHz (a force "
                     "loop at 1 kHz)", lo_open=True, warn_lo=10.0, warn_hi=1e5)
_K_ENV = Limit(0.0, 1e10, "N/m", "0 is free air; contact stiffnesses lie between foam (1e2 N/m) and steel on "
               "steel (1e8-1e9 N/m): stiffer, 1 N compresses it by less than 1e-10 m, below any position "
               "sensor, and the contact's poles leave every band the controller sees", warn_hi=1e9)

_SCALE = Limit(-1e6, 1e6, "-", "a factor on a recorded signal: a unit change (1e-3 for mm -> m) and a sign; "
               "beyond 1e3 in size no unit change of a force or position", warn_lo=-1e3, warn_hi=1e3)

#: Numeric options: ``"--flag"`` (every command that has it) or ``"COMMAND --flag"`` (that command's).
OPTIONS: dict[str, Limit] = {
    "--robot-period": _ROBOT_PERIOD,
    "--robot-delay": _ROBOT_DELAY,
    "--min-delay-margin": Limit(0.0, 10.0, "s", "a delay margin of the sampled loop: one robot period (ms) is "
                                "the default; seconds leave no bandwidth", warn_hi=0.1),
    "--abscissa": _MARGIN,
    "--abscissa-max": _MARGIN,
    "--wco-x": Limit(0.0, CONTROLLER_NYQUIST_HZ, "Hz", "a position-loop crossover of the weights must lie below "
                     "the 1 kHz controller's Nyquist frequency 500 Hz (the paper's lie at 1-20 Hz)",
                     lo_open=True, warn_lo=0.1, warn_hi=100.0),
    "--k-hf-f": Limit(0.0, 1e3, "-", "the high-frequency gain of the force weight bounds the sensitivity peak "
                      "(1/K_hf,F); the paper uses 10, scaling A needs < 1", lo_open=True, warn_lo=0.1, warn_hi=100.0),
    "--export-rate": _SAMPLE_RATE,
    "--starts": _STARTS,
    "hinfstruct --starts": Limit(0, 10_000, "-", "multistart size (0: chosen from the problem's size); each start "
                                 "costs one local solve", warn_hi=200),
    "--restarts": Limit(-1, 100, "-", "rounds of restarts while the starts disagree (-1: chosen from the problem)",
                        warn_hi=20),
    "--tol": Limit(0.0, 1.0, "-", "the relative width at which the w_co,F bisection stops", lo_open=True,
                   hi_open=True, warn_lo=1e-4, warn_hi=0.25),
    "--seed": _SEED,
    "--jobs": _JOBS,
    "--max-iter": Limit(1, 1_000_000, "-", "BFGS iterations per start (the default 1000 converges on COMPleib)",
                        warn_hi=100_000),
    "--runs": Limit(1, 1000, "-", "repetitions of an experiment (the paper: 3-10)", warn_hi=100),
    "--spiral-speed": Limit(1e-5, 0.1, "m/s", "the search spiral's speed along its path, in m/s (5 mm/s is 0.005): "
                            "below 10 um/s it finds no hole within a task's time limit, above 0.1 m/s it outruns "
                            "the micro's velocity limit"),
    "--spiral-pitch": Limit(1e-5, 5e-3, "m", "the spiral's radial step per turn, in m (0.5 mm is 0.0005): a step "
                            "above 5 mm jumps over a hole's capture radius"),
    "--pose-radius": Limit(1e-6, 0.02, "m", "the radius of the part's pose uncertainty, in m (1.5 mm is 0.0015): "
                           "beyond 20 mm the search does not reach the part within a task's time limit"),
    "--payload": Limit(0.0, 50.0, "kg", "mass added to the passive side of the end-effector; 50 kg is beyond any "
                       "macro-micro end-effector's payload"),
    "--noise-scale": Limit(0.0, 100.0, "-", "a factor on the emulator's default sensor noise; 100 times it is "
                           "below any usable force or position sensor"),
    "--k-env-factor": Limit(1e-3, 1e3, "-", "a factor on every axis's contact stiffness; outside 1e-3-1e3 the "
                            "contact is free air or rigid, beyond what k_env (arm and part in series) can be"),
    "--friction": Limit(0.0, 2.0, "-", "Coulomb coefficients of dry contacts lie in 0.05-1 (steel on steel about "
                        "0.6; rubber up to about 1.5)", warn_lo=0.01, warn_hi=1.2),
    "--macro-v-max": Limit(0.0, 10.0, "m/s", "industrial robots move their tool at up to about 2 m/s",
                           lo_open=True, warn_lo=1e-3, warn_hi=2.0),
    "--positions": Limit(1, 27, "-", "workspace positions of a 3 x 3 x 3 grid"),
    "--repetitions": Limit(1, 100, "-", "repetitions of every sweep (each one a recording)", warn_hi=10),
    # chirp
    "--f0": Limit(0.0, 1e5, "Hz", "a sweep's start frequency; the rate's Nyquist frequency bounds it "
                  "(checked with --rate)"),
    "--f1": Limit(0.0, 1e5, "Hz", "a sweep's end frequency; below the rate's Nyquist frequency (checked with "
                  "--rate)", lo_open=True),
    "--duration": Limit(0.0, 86_400.0, "s", "a sweep of up to a day (at 1 kHz, 86.4 million samples); "
                        "identification sweeps last 10 s-10 min", lo_open=True, warn_hi=3600.0),
    "chirp --rate": _SAMPLE_RATE,
    "--amplitude": Limit(0.0, 1e6, "-", "the peak of the command in its own unit (e.g. 0.1 m/s)", lo_open=True),
    "--offset": Limit(-1e6, 1e6, "-", "the command at rest in its own unit"),
    "--fade": Limit(0.0, 86_400.0, "s", "a raised-cosine fade of at most half the sweep (checked with "
                    "--duration)"),
    "--rest": Limit(0.0, 3600.0, "s", "rest before and after the sweep"),
    # identify
    "identify --rate": _SAMPLE_RATE,
    "--zeta": Limit(0.0, 100.0, "-", "a damping ratio of a stable second-order model (the paper fixes 1 for "
                    "the macro); 0.05-5 covers real drives", lo_open=True, warn_lo=0.05, warn_hi=5.0),
    "--max-delay": Limit(0.0, 10.0, "s", "the input-delay search: robot latencies are ms; the search cannot "
                         "exceed the record", lo_open=True, warn_hi=1.0),
    "--k-env": _K_ENV,
    "--mass": Limit(0.0, 1e3, "kg", "the moving mass of an end-effector's passive side (grams to kilograms; "
                    "the paper's 1.8 kg)", lo_open=True, warn_lo=1e-3, warn_hi=100.0),
    "--threshold": Limit(0.0, 1e5, "N", "a contact-detection force (the probes push 2-20 N)", warn_hi=1e3),
    # export
    "export --rate": _SAMPLE_RATE,
    # ROS 2 bags and mcap recordings
    "--input-scale": _SCALE,
    "--output-scale": _SCALE,
    "--force-scale": _SCALE,
    "--position-scale": _SCALE,
    "--clock-jitter": Limit(0.0, 1.0, "s", "the std of a robot clock's stamp jitter: microseconds to a millisecond "
                            "(at most a twelfth of the robot period, checked with it)", warn_hi=0.01),
    # contact states (tune, run)
    "--min-disk-margin": Limit(0.0, 2.0, "-", "a balanced disk margin alpha: 0.4 (+-3.7 dB, +-22 deg) is the usual "
                               "floor; 2 would be an infinite gain margin, which no loop has", hi_open=True,
                               warn_hi=1.0),
}

#: Plant values (keys of the plant JSON, docs/contract.md; ``macro`` covers ``macro_variants``,
#: ``flexure`` covers ``flexure_variants``, ``env.k_env`` covers ``env_map``).
PLANT: dict[str, Limit] = {
    "macro.K": Limit(0.0, 1e3, "-", "the robot's velocity gain (measured / commanded, the paper's 1.16); a gain "
                     "far from 1 means a unit or scaling error", lo_open=True, warn_lo=0.1, warn_hi=10.0),
    "macro.zeta": Limit(0.0, 100.0, "-", "a damping ratio (the paper's macro: 1)", lo_open=True, warn_lo=0.05,
                        warn_hi=5.0),
    "macro.fc_hz": Limit(0.0, 10 * CONTROLLER_NYQUIST_HZ, "Hz",
                         "a cutoff above the 1 kHz controller's Nyquist frequency 500 Hz cannot have been "
                         "identified from 1 kHz recordings, and the design model and the sampled loop part ways "
                         "(ten times it: refused)", lo_open=True, warn_lo=0.01, warn_hi=CONTROLLER_NYQUIST_HZ),
    "micro_active.K": Limit(0.0, 1e3, "-", "the active side's velocity gain (the paper's 1.29)", lo_open=True,
                            warn_lo=0.1, warn_hi=10.0),
    "micro_active.zeta": Limit(0.0, 100.0, "-", "a damping ratio (the paper's micro: 0.45)", lo_open=True,
                               warn_lo=0.05, warn_hi=5.0),
    "micro_active.fc_hz": Limit(0.0, 10 * CONTROLLER_NYQUIST_HZ, "Hz",
                                "a cutoff above the 1 kHz controller's Nyquist frequency 500 Hz cannot have been "
                                "identified from 1 kHz recordings, and the design model and the sampled loop "
                                "part ways (ten times it: refused)", lo_open=True, warn_lo=0.01,
                                warn_hi=CONTROLLER_NYQUIST_HZ),
    "flexure.m": Limit(1e-4, 1e3, "kg", "the passive side's moving mass: grams to kilograms (the paper's 1.8 kg); "
                       "below 0.1 g no end-effector, and the flexure's resonance sqrt(k/m) leaves every band the "
                       "controller sees", warn_lo=1e-2, warn_hi=100.0),
    "flexure.c": Limit(0.0, 1e6, "N s/m", "the flexure's damping (the paper's 30 N s/m)", warn_hi=1e4),
    "flexure.k": Limit(1.0, 1e9, "N/m", "the flexure's stiffness (the paper's 15000 N/m): below 1 N/m it cannot "
                       "carry a contact force within the range of motion (a 15 N preload would need 15 m)",
                       warn_lo=1e2, warn_hi=1e7),
    "env.k_env": _K_ENV,
    "rom_m": Limit(0.0, 1.0, "m", "the micro's range of motion: millimetres (the paper's 2.5 mm)", lo_open=True,
                   warn_lo=1e-4, warn_hi=0.1),
    "v_max": Limit(0.0, 100.0, "m/s", "the micro's speed limit (the paper's 0.1 m/s)", lo_open=True,
                   warn_lo=1e-3, warn_hi=2.0),
    "robot.period_s": _ROBOT_PERIOD,
    "robot.delay_s": _ROBOT_DELAY,
}


def option_limit(command: str, flag: str) -> Limit | None:
    """The row of ``flag`` in ``command`` (its last word, e.g. ``"tune"``, ``"lowpass2"`` -> ``identify``)."""
    return OPTIONS.get(f"{command} {flag}") or OPTIONS.get(flag)


def check_option(command: str, flag: str, value: Any) -> str | None:
    """Raise :class:`OptionError` for a refused ``value`` of ``flag``; return the warning (or ``None``)."""
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    lim = option_limit(command, flag)
    if lim is None:
        return None
    verdict = lim.judge(float(value))
    if verdict == "refused":
        raise OptionError(lim.message(flag, value, verdict))
    return lim.message(flag, value, verdict) if verdict else None


def _plant_values(plant) -> Iterable[tuple[str, str, float]]:
    """``(axis and variant, key, value)`` of every value :data:`PLANT` covers."""
    for a in plant.axes:
        ax = plant.axis(a)
        for role in ("macro", "micro_active"):
            lp = getattr(ax, role)
            for key, v in (("K", lp.K), ("zeta", lp.zeta), ("fc_hz", lp.fc_hz)):
                yield f"axis {a}", f"{role}.{key}", v
        for i, lp in enumerate(ax.macro_variants or ()):
            for key, v in (("K", lp.K), ("zeta", lp.zeta), ("fc_hz", lp.fc_hz)):
                yield f"axis {a}, macro_variants[{i}]", f"macro.{key}", v
        flex = [("", ax.flexure)] + [(f", flexure_variants.{n}", f) for n, f in dict(ax.flexure_variants or {}).items()]
        for where, f in flex:
            for key, v in (("m", f.m), ("c", f.c), ("k", f.k)):
                yield f"axis {a}{where}", f"flexure.{key}", v
        yield f"axis {a}", "env.k_env", ax.env.k_env
        env_map = ax.extra.get("env_map") if isinstance(ax.extra, dict) or hasattr(ax.extra, "get") else None
        for i, e in enumerate(env_map if isinstance(env_map, list) else ()):
            k = e.get("k_env") if isinstance(e, dict) else getattr(e, "k_env", None)
            if k is not None:
                yield f"axis {a}, env_map[{i}]", "env.k_env", float(k)
        yield f"axis {a}", "rom_m", ax.rom_m
        yield f"axis {a}", "v_max", ax.v_max
        if ax.robot is not None:
            if ax.robot.period_s is not None:
                yield f"axis {a}", "robot.period_s", ax.robot.period_s
            yield f"axis {a}", "robot.delay_s", ax.robot.delay_s


def check_plant(plant, source: str) -> list[str]:
    """Raise :class:`PlantError` for the first refused value of ``plant`` (read from ``source``);
    return the warnings, each starting with the key."""
    warnings = []
    for where, key, v in _plant_values(plant):
        lim = PLANT[key]
        verdict = lim.judge(float(v))
        if verdict is None:
            continue
        msg = lim.message(key, float(v), verdict)
        name, rest = msg.split(" ", 1)
        line = f"{name} ({source}, {where}) {rest}"
        if verdict == "refused":
            raise PlantError(f"{line}; fix the plant file")
        warnings.append(line)
    return warnings


def markdown_rows() -> list[str]:
    """The rows of the table in docs/errors.md ("Plausible ranges"), from :data:`OPTIONS` and :data:`PLANT`."""
    rows = []
    for kind, table in (("option", OPTIONS), ("plant", PLANT)):
        for name, lim in table.items():
            unit = "" if lim.unit == "-" else lim.unit
            warn = lim.plausible_range() if (lim.warn_lo is not None or lim.warn_hi is not None) else "-"
            refused = "exit 2" if kind == "option" else "exit 1"
            rows.append(f"| `{name}` | {unit} | {lim.refused_range()} | {warn} | {refused} | {lim.reason} |")
    return rows
