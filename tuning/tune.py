"""Tune one architecture on one axis (:func:`tune`, :func:`tune_axes`): the entry point of ``mmtool tune``.

``method="hinf"`` runs the weight loop (:mod:`~mmtool.tuning.weightloop`), ``"manual"``
the paper's lf recipe (:mod:`~mmtool.tuning.manual`); either way the design is judged by
:func:`~mmtool.tuning.analysis.analyse` and returned as a :class:`TuneResult`
(docs/tuning.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

from ..architectures.registry import get
from ..errors import InfeasibleError, OptionError
from ..lti.blas import single_blas_thread
from ..models import AxisPlant, Plant, RobotInterface
from .analysis import LoopAnalysis, TuneCurves, analyse, tune_curves
from .interface import CONTROLLER_RATE_HZ, PADE_PHASE_TOL_DEG, CommandLag, SampledInterface, pade_order, pade_phase_error_deg
from .manual import manual_lf
from .margins import Margins, loop_margins, worst_margins
from .contact import (MIN_DISK_MARGIN_WARN, Certificate, ContactState, certify, contact_states as states_of,
                      merge_states, state_radius, sweep_failure)
from .plant import plant_variants
from .synthesis import T_FILTER_BOUNDS, free_air_plant
from .weightloop import RestartWeightLoop, design_wco, weight_loop
from .weights import WeightSet, paper_weights

__all__ = ["METHODS", "TuneResult", "tune", "tune_axes"]

METHODS = ("hinf", "manual")

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class TuneResult:
    """Tuned gains of one architecture on one axis, with the figures that judge them.

    Attributes
    ----------
    arch, axis, method : str
        Architecture, axis name, ``"hinf"`` or ``"manual"``.
    gains : dict
        Contract gains in SI units (:attr:`~mmtool.architectures.spec.Architecture.units`):
        ``c_F*`` [N s/m] (the controller gain is ``1/c``; ``inf`` = zero gain),
        ``k_x``/``k_p`` [1/s], ``c_x``/``k_d`` [-], ``T_filter`` [s].
    signs : dict
        ``"+"``/``"-"``/``"0"`` per gain (free signs by default: a negative gain is not an error).
    gamma : float
        Exact worst-case ``||T_{r -> z}||_inf`` at ``wco_F_hz`` (AB13DD, closed loop rebuilt
        from ``gains``); for the manual method, the same norm under the same weights.
    wco_F_hz, wco_x_hz : float or None
        Crossovers of the force / position weights [Hz] (manual: the weights gamma refers to).
    analysis : LoopAnalysis
        Nominal-plant figures (bandwidth, resonance peak, channel norms, binding channel).
    weights : WeightSet
        The weights at ``wco_F_hz``.
    physical_signs : bool
        Whether the gains were bounded ``>= 0``.
    abscissa_max : float
        Required stability margin [1/s] (H-infinity method).
    robust : tuple of dict
        Per plant variant (robust tuning): label, gamma, bandwidth_hz, peak_db, stable.
    history : tuple of dict
        The weight loop's solves.
    notes : tuple of str
        Choices and caveats, for the output.
    seconds : float
        Wall time [s].
    export : DiscreteController or None
        Discretized blocks (``--export-rate``).
    curves : TuneCurves or None
        The curves the report draws (nominal plant, the weights at ``wco_F_hz``): the JSON's ``curves``.
    interface : SampledInterface or None
        The robot interface and controller rate the design was checked at (JSON ``"robot"``).
    lag : CommandLag or None
        The command delays of the synthesis model (``None``: the continuous model without
        the interface).
    margins : Margins or None
        Stability margins on the sampled loop with the interface (worst over the variants
        when robust; JSON ``"margins"``).
    min_delay_margin : dict or None
        The delay margin each loop was required to meet [s]: ``"macro"`` (the loop through
        the robot interface: ``--min-delay-margin``, default one robot period) and
        ``"micro"`` (one controller period); ``None``: not required.
    pade_error_deg : dict
        Per delayed command, the Padé approximant's largest phase error at its loop's
        crossovers [deg].
    certificate : Certificate or None
        The design in every contact state of the axis (:func:`mmtool.tuning.contact.certify`):
        the tuned states and the default set (JSON ``"contact_states"``,
        ``"stable_k_env_range"``, ``"k_env_sweep"``).
    tuned_states : tuple of str
        Labels of the contact states the design is required to hold in (``--contact-states``).
    synthesis_states : tuple of str
        Labels of the states that entered the synthesis (the active set; ``"nominal"`` first).
    warnings : tuple of str
        What a user must read before loading the gains: states in which the loop is unstable,
        disk margins below :data:`~mmtool.tuning.contact.MIN_DISK_MARGIN_WARN` (stderr).
    """

    arch: str
    axis: str
    method: str
    gains: dict[str, float]
    signs: dict[str, str]
    gamma: float
    wco_F_hz: float | None
    wco_x_hz: float | None
    analysis: LoopAnalysis
    weights: WeightSet
    physical_signs: bool
    abscissa_max: float
    robust: tuple[dict[str, Any], ...] = ()
    history: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    export: Any = None
    curves: TuneCurves | None = None
    interface: SampledInterface | None = None
    lag: CommandLag | None = None
    margins: Margins | None = None
    min_delay_margin: dict[str, float] | None = None
    pade_error_deg: dict[str, float] | None = None
    certificate: Certificate | None = None
    tuned_states: tuple[str, ...] = ()
    synthesis_states: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    @property
    def bandwidth_hz(self) -> float:
        """-3 dB bandwidth of ``F_des -> F`` on the nominal plant [Hz] (first crossing)."""
        return self.analysis.bandwidth_hz

    @property
    def stable(self) -> bool:
        """Stable on every model: the continuous loop and, when checked, the sampled loop with the interface."""
        return (self.analysis.stable and all(r["stable"] for r in self.robust)
                and (self.margins is None or self.margins.stable))

    def to_control(self, plant: Plant | AxisPlant | None = None, *, outputs: Sequence[str] | None = None):
        """The tuned controller, or with ``plant`` the tuned closed loop, in python-control.

        Parameters
        ----------
        plant : Plant or AxisPlant, optional
            Without it: the controller ``u = K(s) y`` (:meth:`Architecture.to_control`,
            inputs the measured signals, outputs the commands [m/s]).  With it: the
            continuous closed loop of this result's axis (a :class:`Plant`) or of the given
            :class:`AxisPlant`, inputs ``F_des`` [N], ``xp_des`` [m]
            (:func:`mmtool.tuning.loops.closed_loop`, with the Padé command delays the design
            was tuned with, :attr:`lag`; e.g. ``["F", "F_des"]`` is the force response whose
            -3 dB point is :attr:`bandwidth_hz`).
        outputs : sequence of str, optional
            Closed-loop outputs (default :data:`mmtool.tuning.loops.CLOSED_LOOP_OUTPUTS`).
        """
        if plant is None:
            return get(self.arch).to_control(self.gains)
        from .loops import CLOSED_LOOP_OUTPUTS, closed_loop

        ax = plant.axis(self.axis) if isinstance(plant, Plant) else plant
        return closed_loop(ax, self.arch, self.gains, outputs=outputs or CLOSED_LOOP_OUTPUTS, lag=self.lag)

    def to_dict(self) -> dict[str, Any]:
        """Contract JSON (``docs/contract.md`` section 4) plus the figures behind it."""
        an = self.analysis
        d: dict[str, Any] = {
            "arch": self.arch,
            "axis": self.axis,
            "gains": dict(self.gains),
            "gamma": self.gamma,
            "wco_F_hz": self.wco_F_hz,
            "bandwidth_hz": an.bandwidth_hz,
            "stable": self.stable,
            "weights": self.weights.to_dict(),
            "method": self.method,
            "units": {k: get(self.arch).units[k] for k in self.gains},
            "signs": dict(self.signs),
            "physical_signs": self.physical_signs,
            "peak_db": an.peak_db,
            "peak_hz": an.bandwidth.peak_hz,
            "crossings_hz": list(an.bandwidth.crossings_hz),
            "shoulder_db": an.bandwidth.shoulder_db,
            "shoulder_hz": an.bandwidth.shoulder_hz,
            "binding": list(an.binding),
            "channel_norms": dict(an.channel_norms),
            "abscissa": an.abscissa,
            "loop_abscissa": an.loop_abscissa,
            "abscissa_max": self.abscissa_max,
            "wco_x_hz": self.wco_x_hz,
            "notes": list(self.notes),
            "seconds": self.seconds,
            "history": [dict(h) for h in self.history],
        }
        if self.robust:
            d["robust"] = [dict(r) for r in self.robust]
        if self.export is not None:
            d["export"] = self.export.to_dict()
        if self.interface is not None:
            d["robot"] = self.interface.to_dict()
            model = {"sampled": self.lag is not None}
            if self.lag is not None:
                model.update(self.lag.to_dict())
                model["pade_tol_deg"] = PADE_PHASE_TOL_DEG
                model["pade_error_deg"] = dict(self.pade_error_deg or {})
            d["interface_model"] = model
        if self.margins is not None:
            d["margins"] = self.margins.to_dict()
            d["margins_stable"] = self.margins.stable
            d["margins_spectral_radius"] = self.margins.spectral_radius
            if self.margins.label is not None:
                d["margins_worst_variant"] = self.margins.label
            req = self.min_delay_margin or {}
            d["min_delay_margin_s"] = req.get("macro")
            if "micro" in self.margins.loops:
                d["min_delay_margin_micro_s"] = req.get("micro")
        if self.certificate is not None:
            d.update(self.certificate.to_dict())
            d["stable_all_states"] = self.certificate.stable
            d["tuned_contact_states"] = list(self.tuned_states)
            d["synthesis_contact_states"] = list(self.synthesis_states)
            d["warnings"] = list(self.warnings)
        if self.curves is not None:
            d["curves"] = self.curves.to_dict()
            if self.margins is not None and all(m.f_hz.size for m in self.margins.loops.values()):
                d["curves"]["loops"] = self.margins.curves()
        return d


@single_blas_thread
def tune(plant: Plant | AxisPlant, *, arch: str, axis: str = "x", method: str = "hinf", scaling: str = "B",
         physical_signs: bool = False, abscissa: float = -0.05, robust: bool = False,
         wco_x_hz: float | None = None, export_rate_hz: float | None = None, starts: int = 8,
         warm_starts: int = 3, seed: int = 0, rel_tol: float = 0.01, K_hf_F: float | None = None,
         weights: WeightSet | None = None, robot: RobotInterface | None = None, robot_source: str = "options",
         controller_rate_hz: float | None = None, min_delay_margin: float | None = None,
         model_interface: bool = True, contact_states: str | Sequence[Any] | None = None,
         min_disk_margin: float | None = None, jobs: int = 1, progress=None) -> TuneResult:
    """Tune ``arch`` on one axis of ``plant`` (``docs/tuning.md``).

    Parameters
    ----------
    plant : Plant or AxisPlant
        The plant (the axis named ``axis`` is used) or one axis directly.
    arch : {"unified", "lf", "rb"}
        Architecture.
    axis : str
        Axis name in the plant, default ``"x"``.
    method : {"hinf", "manual"}
        ``"hinf"``: weight loop with fixed-structure H-infinity; ``"manual"``: the paper's
        manual recipe (lf only).
    scaling : {"A", "B"}
        Reference scaling (:mod:`~mmtool.tuning.weights`), default B.
    physical_signs : bool
        Bound every gain ``>= 0`` (default: free signs).
    abscissa : float
        Stability margin: every closed-loop pole (weights included) has ``Re <= abscissa`` [1/s].
    robust : bool
        One controller for all ``macro_variants x flexure_variants`` of the axis (worst case).
    wco_x_hz : float or None
        Fix ``w_co,x`` [Hz] instead of tying it to ``w_co,F``.
    export_rate_hz : float or None
        Also discretize the blocks at this rate [Hz] (:func:`~mmtool.architectures.discrete.discretize`).
    starts, warm_starts, seed, rel_tol :
        Weight-loop options (:func:`weight_loop`).
    K_hf_F : float or None
        High-frequency gain of the force weight (default: the paper's 10; scaling A needs < 1).
    weights : WeightSet, optional
        Custom weights (overrides ``scaling``, ``wco_x_hz`` and ``K_hf_F``).
    robot : RobotInterface, optional
        The robot interface, instead of the plant's (``robot_source`` names where it comes
        from, e.g. ``"--robot-period/--robot-delay"``).  A plant without one and no ``robot``:
        every controller sample, no latency (the result says so).
    controller_rate_hz : float, optional
        Rate of the real-time controller [Hz] (default ``export_rate_hz``, else 1 kHz).
    min_delay_margin : float, optional
        Delay margin the macro loop (through the robot interface) must keep on the sampled
        loop [s] (default: one robot period); the micro loop must keep one controller period.
        The weight loop only accepts designs that meet both (docs/tuning.md section 9).
    model_interface : bool
        ``True`` (default): the synthesis model has the interface's command delays
        (docs/tuning.md section 9); ``False``: the continuous model without them (the
        margins are still taken at the interface, and not required).
    contact_states : str or sequence, optional
        The contact states the design must hold in (``--contact-states``: a comma list of
        ``free``, ``contact``, ``all`` and multiples of the nominal ``k_env``; default the plant
        axis's ``"contact_states"``, else ``"all"``; :func:`mmtool.tuning.contact.contact_states`).
        A state enters the synthesis only when a design fails it (an active set); ``"contact"``
        is the paper's one-model formulation.  Every design is certified in these and the
        default set either way (:attr:`TuneResult.certificate`).
    min_disk_margin : float, optional
        Require a balanced disk margin of at least this alpha at every loop in every tuned state
        (``--min-disk-margin``; the manual recipe is only warned about).
    jobs : int
        Worker processes for the starts of every H-infinity solve (``0``: one per CPU); the
        result does not depend on it.
    progress : callable, optional
        Progress callback.

    Notes
    -----
    Runs with one BLAS thread (:mod:`mmtool.lti.blas`): its matrices are tiny, and a multi-threaded
    BLAS made each sampled-loop check of the contact states 60x slower on a loaded machine.

    Raises
    ------
    OptionError
        Unknown arch / method / scaling, manual with another arch, robust without variants.
    InfeasibleError
        Infeasible weights, no ``w_co,F`` reaches ``gamma < 1``, or no design meets the
        delay margin (the message names the loop).
    """
    t0 = time.perf_counter()
    spec = get(arch)
    arch = spec.name
    if method not in METHODS:
        raise OptionError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "manual" and arch != "lf":
        raise OptionError(f"--method manual: the paper's manual recipe is for --arch lf only, got --arch {arch}; "
                          f"use --method hinf")
    if method == "manual" and robust:
        raise OptionError("--robust: the manual lf recipe tunes one plant; use --method hinf for robust tuning")
    if not (isinstance(abscissa, (int, float)) and math.isfinite(abscissa) and abscissa < 0):
        raise OptionError(f"--abscissa: the stability margin must be a negative number [1/s], got {abscissa!r}; "
                          f"use e.g. -0.05")
    if wco_x_hz is not None and not (math.isfinite(wco_x_hz) and wco_x_hz > 0):
        raise OptionError(f"--wco-x: must be > 0 Hz, got {wco_x_hz!r}")
    ax = plant.axis(axis) if isinstance(plant, Plant) else plant
    src = f"{axis}: plant robot" if robot is None else robot_source
    rate = controller_rate_hz or export_rate_hz or CONTROLLER_RATE_HZ
    iface = SampledInterface.of(ax.robot if robot is None else robot, rate, source=src)
    if min_delay_margin is None:
        min_dm = iface.period_s
    elif isinstance(min_delay_margin, (int, float)) and math.isfinite(min_delay_margin) and min_delay_margin >= 0:
        min_dm = float(min_delay_margin)
    else:
        shown = f"{min_delay_margin:g}" if isinstance(min_delay_margin, (int, float)) else repr(min_delay_margin)
        raise OptionError(f"--min-delay-margin {shown}: must be a delay >= 0 s, e.g. 0.008 (default: one "
                          f"robot period)")
    lag = iface.lag() if model_interface else None
    if weights is None:
        kw = {} if K_hf_F is None else {"K_hf_F": float(K_hf_F)}
        weights = paper_weights(scaling=scaling, x_max=ax.rom_m, v_max=ax.v_max,
                                wco_x=None if wco_x_hz is None else _TWO_PI * wco_x_hz, **kw)
    else:
        from .weights import check_feasible

        check_feasible(weights)
    variants = plant_variants(ax) if robust else []
    if robust and len(variants) < 2:
        raise OptionError(f"--robust: axis {axis!r} has no macro_variants or flexure_variants to tune against "
                          f"(got {len(variants)} model); identify per position (mmtool identify MANIFEST) or drop --robust")
    notes: list[str] = [iface.describe()]
    models = [("nominal", ax)] + ([] if not robust else variants)
    required = {"macro": min_dm, "micro": iface.controller_period} if model_interface else None
    tuned = states_of(ax, axis, contact_states)
    certified = merge_states(tuned, states_of(ax, axis, "all"))
    if min_disk_margin is not None and not (isinstance(min_disk_margin, (int, float))
                                            and math.isfinite(min_disk_margin) and 0 < min_disk_margin < 2):
        raise OptionError(f"--min-disk-margin {min_disk_margin!r}: the balanced disk margin alpha must lie in "
                          f"(0, 2), e.g. 0.4 (about +-3.5 dB and +-23 deg)")
    # the contact models the design must hold in: (variant label, axis) x tuned states
    checked = variants if robust else [("nominal", ax)]
    active: list[tuple[str, ContactState]] = [(lab, st) for lab, _ in checked for st in tuned if st.factor == 1.0]

    def margins_of(gains: dict[str, float], disk: bool) -> Margins:
        per = {label: loop_margins(a, arch, gains, iface, disk=disk) for label, a in models}
        return per["nominal"] if len(per) == 1 else worst_margins(per)

    def shortfall(gains: dict[str, float]) -> str | None:
        """Why a design misses the requirements: the delay margins on the tuned models, stability in
        every (variant, contact state), the disk-margin floor; a failing state that is not yet in
        the synthesis raises :class:`_EnterState` (the active set)."""
        if required is not None:
            why = margins_of(gains, False).shortfall(required)
            if why:
                return why
        if method == "manual":
            return None  # the paper's recipe: checked in every state and warned about, never refused
        for lab, a in checked:
            for st in tuned:
                if (lab, st) in active and st.factor == 1.0:
                    continue  # the tuned model itself: its stability is the margins' check above
                rho = state_radius(a, spec, gains, iface, st.k_env)
                if not rho < 1.0:
                    why = (f"the sampled loop is unstable in {st.label} (k_env {st.k_env:.4g} N/m, pole modulus "
                           f"{rho:.6g}{'' if lab == 'nominal' else ', ' + lab})")
                    if (lab, st) not in active:
                        raise _EnterState(lab, st, why)
                    return why
        if not robust and len(tuned) > 1:  # every k_env up to REQUIRED_SWEEP_MAX_FACTOR x, between the states
            st = sweep_failure(ax, spec, gains, iface)
            if st is not None:
                why = f"the sampled loop is unstable at k_env {st.k_env:.4g} N/m ({st.factor:.3g} x nominal)"
                if ("nominal", st) not in active:
                    raise _EnterState("nominal", st, why)
                return why
        if min_disk_margin is not None:
            for st in tuned:
                m = loop_margins(st.axis(ax), spec, gains, iface, disk=True)
                for name, lm in m.loops.items():
                    if not lm.disk_alpha >= min_disk_margin:
                        why = (f"the {name} loop's disk margin {lm.disk_alpha:.3f} is below --min-disk-margin "
                               f"{min_disk_margin:g} in {st.label}")
                        if ("nominal", st) not in active and not robust:
                            raise _EnterState("nominal", st, why)
                        return why
        return None

    needs_accept = required is not None or len(tuned) > 1 or min_disk_margin is not None
    pade_err = None
    restart: dict[str, Any] = {}
    for attempt in range(3):
        while True:
            synth_axes = [st.axis(dict(checked)[lab]) for lab, st in active if not st.free]
            fixed = [p for p in (free_air_plant(dict(checked)[lab], arch, lag=lag) for lab, st in active if st.free)
                     if p is not None]
            try:
                design = _design(ax, spec, arch, method, weights, synth_axes, fixed, physical_signs, abscissa,
                                 starts, warm_starts, seed, rel_tol, lag, shortfall if needs_accept else None,
                                 jobs, progress, restart)
                break
            except _EnterState as e:
                active.append((e.label, e.state))
                # the next loop starts at the highest point this one found feasible in every state
                restart = {} if e.lower_hz is None else {"wco_start_hz": e.lower_hz, "start_theta": e.lower_theta}
                notes.append(f"{e.why}: that contact state entered the synthesis (active set) and the weight "
                             f"loop started again")
        margins = margins_of(design[0], True)
        if lag is None:
            break
        pade_err, orders = _pade_check(lag, margins)
        if (orders["macro"], orders["micro"]) == (lag.macro_order, lag.micro_order) or attempt == 2:
            break  # the orders the design was tuned with (and their errors) are the ones reported
        notes.append(f"Padé orders raised from {lag.macro_order}/{lag.micro_order} to {orders['macro']}/"
                     f"{orders['micro']} (macro/micro): the phase error at the crossover exceeded "
                     f"{PADE_PHASE_TOL_DEG:g} deg; tuned again")
        lag = lag.with_orders(orders["macro"], orders["micro"])
    gains, wl_wco, ws_eval, history, dnotes = design
    notes.extend(dnotes)
    cert = certify(ax, spec, gains, iface, certified)
    warnings = _state_warnings(cert, tuned, arch, axis)
    if required is not None:
        why = margins.shortfall(required)
        if why:
            raise InfeasibleError(f"{arch} on axis {axis} ({method}): {why} (--min-delay-margin "
                                  f"{required['macro'] * 1e3:g} ms for the macro loop, default one robot "
                                  f"period; one controller period for the micro loop); "
                                  + ("lower the recipe's overshoot targets or use --method hinf"
                                     if method == "manual" else "relax the weights or --min-delay-margin"))
    elif not margins.stable:
        notes.append("the sampled loop with the robot interface is UNSTABLE: this design was tuned "
                     "without the interface's delays")
    if min_disk_margin is not None:
        low = [(lab, loop, a) for lab, loop, a in cert.disk_below(min_disk_margin)
               if lab in {st.label for st in tuned}]
        if low and method != "manual":
            lab, loop, a = min(low, key=lambda t: t[2])
            raise InfeasibleError(f"{arch} on axis {axis}: no design meets --min-disk-margin {min_disk_margin:g}: "
                                  f"the {loop} loop's disk margin is {a:.3f} in {lab}; relax --min-disk-margin "
                                  f"or the weights")
    an = analyse(ax, arch, gains, ws_eval, lag=lag)
    bwr = an.bandwidth
    if len(bwr.crossings_hz) > 1:
        notes.append(f"|F/F_des| falls below -3 dB at {bwr.bandwidth_hz:.4g} Hz and rises above it again "
                     f"(crossings at {', '.join(f'{c:.4g}' for c in bwr.crossings_hz)} Hz; resonance peak "
                     f"{bwr.peak_db:.2f} dB at {bwr.peak_hz:.3g} Hz)")
    if bwr.shoulder_db is not None and bwr.shoulder_db < -2.0:
        notes.append(f"|F/F_des| has a shoulder at {bwr.shoulder_db:.2f} dB near {bwr.shoulder_hz:.3g} Hz, "
                     f"above the -3 dB level: a slightly different design would have its -3 dB bandwidth "
                     f"there instead of at {bwr.bandwidth_hz:.4g} Hz")
    robust_rows = []
    if robust:
        for label, a in variants:
            r = analyse(a, arch, gains, ws_eval, lag=lag)
            robust_rows.append({"label": label, "gamma": r.gamma, "bandwidth_hz": r.bandwidth_hz,
                                "peak_db": r.peak_db, "stable": r.stable})
    gamma = max([an.gamma] + [r["gamma"] for r in robust_rows])
    export = None
    if export_rate_hz is not None:
        from ..architectures.discrete import discretize

        export = discretize(arch, gains, export_rate_hz, bandwidth_hz=an.bandwidth_hz)
        notes.extend(export.warnings)
    curves = tune_curves(ax, arch, gains, ws_eval, bandwidth_hz=an.bandwidth_hz, lag=lag)
    return TuneResult(arch=arch, axis=axis, method=method, gains=gains, signs=spec.signs(gains),
                      gamma=gamma, wco_F_hz=None if wl_wco is None else wl_wco / _TWO_PI,
                      wco_x_hz=None if wl_wco is None else (ws_eval.x.wco_hz),
                      analysis=an, weights=ws_eval, physical_signs=physical_signs, abscissa_max=abscissa,
                      robust=tuple(robust_rows), history=history, notes=tuple(notes),
                      seconds=time.perf_counter() - t0, export=export, curves=curves, interface=iface,
                      lag=lag, margins=margins, min_delay_margin=required, pade_error_deg=pade_err,
                      certificate=cert, tuned_states=tuple(st.label for st in tuned),
                      synthesis_states=tuple(dict.fromkeys(st.label for _, st in active)),
                      warnings=tuple(warnings))


class _EnterState(RestartWeightLoop):
    """A design fails a contact state that is not in the synthesis yet: the tuner adds it and starts
    the weight loop again from the highest feasible point of the loop it ends."""

    def __init__(self, label: str, state: ContactState, why: str):
        super().__init__(why)
        self.label, self.state, self.why = label, state, why


def _state_warnings(cert: Certificate, tuned: Sequence[ContactState], arch: str, axis: str) -> list[str]:
    """The certificate's findings a user must read (docs/tuning.md section 10)."""
    out = []
    tuned_labels = {st.label for st in tuned}
    for sc in cert.states:
        if not sc.stable:
            kind = "a tuned state" if sc.state.label in tuned_labels else "not a tuned state (--contact-states)"
            out.append(f"{arch} on axis {axis} is UNSTABLE in {sc.state.label} (k_env {sc.state.k_env:.4g} N/m; "
                       f"sampled loop pole modulus {sc.spectral_radius:.5g}; {kind}): do not load these gains "
                       f"where the tool can be in that state")
    by_label = {sc.state.label: sc for sc in cert.states}
    low: dict[str, list[tuple[str, float]]] = {}
    for lab, loop, a in cert.disk_below(MIN_DISK_MARGIN_WARN):
        if by_label[lab].stable:
            low.setdefault(loop, []).append((lab, a))
    for loop, items in low.items():
        lab, a = min(items, key=lambda t: t[1])
        lm = by_label[lab].margins.loops[loop]
        out.append(f"{arch} on axis {axis}: the {loop} loop's disk margin is below {MIN_DISK_MARGIN_WARN:g} in "
                   f"{len(items)} of {len(cert.states)} contact states, worst alpha {a:.3f} in {lab} "
                   f"(+-{lm.disk_gain_db:.2g} dB and +-{lm.disk_phase_deg:.2g} deg together; "
                   + ", ".join(f"{lb} {al:.3f}" for lb, al in items) + ")")
    return out


def _design(ax, spec, arch, method, weights, synth_axes, fixed_plants, physical_signs, abscissa, starts,
            warm_starts, seed, rel_tol, lag, shortfall, jobs, progress, restart=None):
    """One design on the model with the command delays ``lag``: ``(gains, wco_F [rad/s] or None,
    the weights it is judged by, weight-loop history, notes)``.  ``shortfall(gains) -> None | str``
    is the delay-margin requirement (``None``: none)."""
    notes: list[str] = []
    history: tuple = ()
    if method == "manual":
        gains, notes = manual_lf(ax, lag=lag, accept=shortfall)
        wl_wco, _ = design_wco(ax, arch, gains, weights, lag=lag)
        ws_eval = weights.with_wco(wl_wco) if wl_wco is not None else weights
        notes.append("gamma and wco_F_hz of the manual design: the largest w_co,F at which this fixed design "
                     "meets the same weights (gamma < 1); the recipe itself does not use them"
                     if wl_wco is not None else
                     f"the manual design meets the weights at no w_co,F >= 0.01 Hz (its force sensitivity peak "
                     f"exceeds F_norm/(K_hf,F F_ref)); gamma is given at w_co,F = {weights.F.wco_hz:g} Hz")
        return gains, wl_wco, ws_eval, history, notes
    wl = weight_loop(synth_axes, arch, weights, physical_signs=physical_signs, abscissa_max=abscissa,
                     starts=starts, warm_starts=warm_starts, seed=seed, rel_tol=rel_tol, lag=lag,
                     accept=None if shortfall is None else (lambda th: shortfall(spec.gains_from_values(th))),
                     fixed_plants=fixed_plants, jobs=jobs, progress=progress, **(restart or {}))
    gains = spec.gains_from_values(wl.theta)
    if wl.hit_upper:
        notes.append(f"gamma < 1 up to the top of the search range ({wl.wco_F / _TWO_PI:.4g} Hz): "
                     f"the weights do not limit this design")
    rejected = [h for h in wl.history if h.get("rejected")]
    if rejected:
        notes.append(f"{len(rejected)} weight-loop solve(s) with gamma < 1 were refused for the delay margin "
                     f"(last: {rejected[-1]['rejected']})")
    T = gains.get("T_filter")
    if T is not None and (abs(T - T_FILTER_BOUNDS[0]) <= 1e-6 * T_FILTER_BOUNDS[0] or T >= T_FILTER_BOUNDS[1] * (1 - 1e-6)):
        notes.append(f"T_filter = {T:.4g} s sits at its bound {T_FILTER_BOUNDS}: the optimizer wants a "
                     f"{'faster' if T < 0.5 else 'slower'} derivative filter")
    neg = [k for k, v in spec.signs(gains).items() if v == "-"]
    if neg:
        notes.append("negative gains (allowed: free signs): " + ", ".join(neg)
                     + "; --physical-signs bounds every gain >= 0")
    return gains, wl.wco_F, wl.weights, wl.history, notes


def _pade_check(lag: CommandLag, margins: Margins) -> tuple[dict[str, float], dict[str, int]]:
    """Per delayed command the Padé phase error at its loop's gain crossovers [deg], and the
    orders that bring it within :data:`PADE_PHASE_TOL_DEG`."""
    errors: dict[str, float] = {}
    orders = {"macro": lag.macro_order, "micro": lag.micro_order}
    for name, tau in (("macro", lag.macro_s), ("micro", lag.micro_s)):
        m = margins.loops.get(name)
        if m is None or tau <= 0:
            continue
        ws = [2 * math.pi * f for f in m.crossovers_hz]
        errors[name] = max((pade_phase_error_deg(tau, orders[name], w) for w in ws), default=0.0)
        need = max((pade_order(tau, w) for w in ws), default=1)
        orders[name] = max(orders[name], need)
    return errors, orders


def tune_axes(plant: Plant, axes: Sequence[str] | None = None, **options: Any) -> dict[str, TuneResult]:
    """:func:`tune` on several axes (default: all axes of the plant), same options."""
    names = list(plant.axes) if axes is None else list(axes)
    return {a: tune(plant, axis=a, **options) for a in names}
