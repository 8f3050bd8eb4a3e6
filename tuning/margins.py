"""Stability margins of a design on the sampled loop with the robot interface (``docs/tuning.md`` section 9).

The loop is the one the real-time target closes, at the controller period ``T_c``:

- the in-contact plant (:func:`mmtool.tuning.plant.physical_plant`) under a zero-order hold
  at ``T_c`` (exact discretization);
- the architecture's controller discretized by Tustin at ``T_c`` -- the difference equations
  :func:`mmtool.architectures.discrete.discretize` exports and the emulator runs;
- on the macro command, the robot's latency ``z^-D`` (``D = d / T_c``) and its hold of
  ``n = T_r / T_c`` samples as the baseband response ``(1/n) sum_{i<n} z^-i`` (the linear
  time-invariant part of sampling every ``n``-th command and holding it; the aliasing it
  leaves out is checked by the emulator).

Each margin is taken with the loop broken at one actuator command (``u_M``: ``"macro"``,
``u_a``: ``"micro"``), the other loops closed, as the negative-feedback loop transfer
``L = -(command out / command in)``: the balanced disk margin by :func:`disk_margins` (the
formulas of python-control's :func:`control.disk_margins`, which the tests compare with), the
classical margins from crossovers located on a dense grid and refined on the exact response,
which the tests check against :func:`control.stability_margins`.  The delay margin is the
smallest ``phase margin / crossover frequency`` over the gain crossovers: the extra
latency at that command the loop tolerates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from ..architectures.registry import get
from ..architectures.spec import Architecture
from ..lti.hold import tustin, zoh
from ..models import AxisPlant
from .interface import SampledInterface
from .plant import PLANT_INPUTS, physical_plant

__all__ = ["LOOP_NAMES", "LoopMargins", "Margins", "SampledLoop", "sampled_loop", "loop_margins",
           "worst_margins", "margin_grid", "NYQUIST_N_FREQ", "MARGIN_N_FREQ", "MARGIN_F_MIN_HZ"]

#: Name of the loop broken at each command.
LOOP_NAMES = {"u_M": "macro", "u_a": "micro"}

#: Points of each stored loop frequency response (log-spaced, 0.1 Hz to the Nyquist frequency).
NYQUIST_N_FREQ = 300


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop (broken at one command).

    Attributes
    ----------
    gain_db : float
        Gain margin [dB] (``inf``: no phase crossover).
    phase_deg : float
        Phase margin [deg] (``inf``: no gain crossover).
    delay_s : float
        Delay margin [s]: the extra latency at this command that the loop tolerates (0 when
        the sampled loop is unstable).
    disk_alpha : float
        Balanced disk margin alpha [-] (skew 0).
    disk_gain_db, disk_phase_deg : float
        The gain [dB] and phase [deg] variations the disk margin guarantees together.
    crossover_hz : float or None
        Gain crossover of the smallest delay margin [Hz].
    phase_crossover_hz : float or None
        Phase crossover of the gain margin [Hz].
    crossovers_hz : tuple of float
        Every gain crossover below the Nyquist frequency [Hz].
    f_hz, re, im : ndarray
        The loop's frequency response ``L(e^{j w T_c})`` (the report's Nyquist figure).
    disk_hz : float or None
        Frequency of the disk margin's minimum [Hz] (:func:`disk_alpha`).
    """

    gain_db: float
    phase_deg: float
    delay_s: float
    disk_alpha: float
    disk_gain_db: float
    disk_phase_deg: float
    crossover_hz: float | None
    phase_crossover_hz: float | None
    crossovers_hz: tuple[float, ...] = ()
    f_hz: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros(0))
    re: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros(0))
    im: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.zeros(0))
    disk_hz: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """``{"gain_db", "phase_deg", "delay_s", "disk_alpha", ...}`` (no curves)."""
        return {"gain_db": self.gain_db, "phase_deg": self.phase_deg, "delay_s": self.delay_s,
                "disk_alpha": self.disk_alpha, "disk_gain_db": self.disk_gain_db,
                "disk_phase_deg": self.disk_phase_deg, "disk_hz": self.disk_hz,
                "crossover_hz": self.crossover_hz, "phase_crossover_hz": self.phase_crossover_hz}

    def curve(self, digits: int = 6) -> dict[str, list[float]]:
        r = lambda a: [float(f"{v:.{digits}g}") for v in np.asarray(a, float)]  # noqa: E731
        return {"f_hz": r(self.f_hz), "re": r(self.re), "im": r(self.im)}


@dataclass(frozen=True)
class Margins:
    """Margins of every loop of a design, and the sampled loop's stability.

    Attributes
    ----------
    loops : dict
        ``"macro"`` / ``"micro"`` -> :class:`LoopMargins` (no ``"micro"`` for an architecture
        that holds the micro).
    stable : bool
        Every pole of the sampled closed loop strictly inside the unit circle.
    spectral_radius : float
        Largest pole modulus of the sampled closed loop [-].
    interface : SampledInterface
        The interface the loop was built with.
    label : str or None
        The plant variant of the worst margin (robust tuning).
    rigid_modes : tuple of str
        Plant states whose pole stays at ``z = 1`` whatever the gains (free air), taken out of
        the loop before ``stable`` and ``spectral_radius`` (:mod:`mmtool.tuning.contact`).
    """

    loops: dict[str, LoopMargins]
    stable: bool
    spectral_radius: float
    interface: SampledInterface
    label: str | None = None
    rigid_modes: tuple[str, ...] = ()

    @property
    def delay_s(self) -> float:
        """Smallest delay margin over the loops [s]."""
        return min(m.delay_s for m in self.loops.values())

    def to_dict(self) -> dict[str, Any]:
        """The tune JSON's ``"margins"``: ``{"macro": {...}, "micro": {...}}``."""
        return {k: m.to_dict() for k, m in self.loops.items()}

    def curves(self) -> dict[str, dict[str, list[float]]]:
        return {k: m.curve() for k, m in self.loops.items()}

    def shortfall(self, min_delay_s: float | Mapping[str, float]) -> str | None:
        """Why the margins miss the required delay margins [s] (one for every loop, or per loop
        name), naming the first loop that does; ``None`` when they are met."""
        if not self.stable:
            return (f"the sampled loop with the robot interface is unstable (pole modulus "
                    f"{self.spectral_radius:.4g})")
        for k, m in self.loops.items():
            need = min_delay_s.get(k, 0.0) if isinstance(min_delay_s, Mapping) else min_delay_s
            if not m.delay_s >= need:
                return (f"the {k} loop's delay margin {m.delay_s * 1e3:.3g} ms is below the required "
                        f"{need * 1e3:.3g} ms")
        return None


@dataclass(frozen=True)
class SampledLoop:
    """The open loop at the plant's command inputs, sampled at ``T_c``.

    ``G = (A, B, C)``: command in (plant side) -> command out (controller side), ``D = 0``;
    the loop closes with ``in = out``.  ``rigid`` names the plant states taken out of it: pure
    integrators outside every feedback path, whose poles stay at ``z = 1`` whatever the gains
    (free air; :func:`mmtool.tuning.contact.rigid_states`).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt: float
    commands: tuple[str, ...]
    rigid: tuple[str, ...] = ()

    def closed_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A + self.B @ self.C)

    def broken_matrices(self, command: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the negative-feedback loop transfer ``L`` broken at ``command``,
        the other loops closed (discrete, period ``dt``)."""
        i = self.commands.index(command)
        others = [j for j in range(len(self.commands)) if j != i]
        A = self.A + self.B[:, others] @ self.C[others] if others else self.A
        return A, self.B[:, [i]], -self.C[[i]], np.zeros((1, 1))

    def broken_at(self, command: str):
        """:meth:`broken_matrices` as a :class:`control.StateSpace` (discrete, ``dt = T_c``)."""
        import control

        return control.ss(*self.broken_matrices(command), self.dt)


def sampled_loop(axis: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any],
                 interface: SampledInterface) -> SampledLoop:
    """The sampled open loop of ``arch`` with ``gains`` on ``axis`` (module docstring).

    Parameters
    ----------
    axis : AxisPlant
        The axis (in contact, ``k_env > 0`` [N/m]).
    arch : str or Architecture
        Architecture.
    gains : mapping
        Contract gains (SI units).
    interface : SampledInterface
        Controller period and robot interface.
    """
    from .contact import CONTROLLER_STATE, rigid_states

    spec = get(arch)
    T = interface.controller_period
    pp = physical_plant(axis, micro=spec.uses_micro)
    cmds = tuple(spec.commands)
    cols = [PLANT_INPUTS.index(c) for c in cmds]
    Cy, Dy = pp.signal_rows(spec.measurements)
    if np.any(Dy[:, cols]):
        raise AssertionError("measurements with direct feedthrough of a command")
    Ak, Bk, Ck, Dk = spec.matrices(gains)
    Ac, Bc = pp.A, pp.B[:, cols]
    rigid = rigid_states(Ac, Bc, Cy, (Ak, Bk, Ck, Dk), pp.states) if axis.k_env == 0 else ()
    if rigid:
        keep = [i for i, n in enumerate(pp.states) if n not in rigid]
        Ac, Bc, Cy = Ac[np.ix_(keep, keep)], Bc[keep], Cy[:, keep]
        kk = [j for j in range(Ak.shape[0]) if f"{CONTROLLER_STATE}{j}" not in rigid]
        Ak, Bk, Ck = Ak[np.ix_(kk, kk)], Bk[kk], Ck[:, kk]
    Ap, Bp = zoh(Ac, Bc, T)
    npl, nu = Ap.shape[0], len(cmds)
    # the macro command's latency and hold: a shift register of the last L commands
    L = interface.delay_samples + interface.hold_samples - 1 if "u_M" in cmds else 0
    iM = cmds.index("u_M") if "u_M" in cmds else None
    nx = npl + L
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nu))
    A[:npl, :npl] = Ap
    if iM is not None:
        w = np.zeros(L + 1)  # weights of u[k], u[k-1], ..., u[k-L] in the applied command
        w[interface.delay_samples:] = 1.0 / interface.hold_samples
        bM = Bp[:, [iM]]
        for j in range(nu):
            if j != iM:
                B[:npl, j] = Bp[:, j]
        B[:npl, iM] = bM[:, 0] * w[0]
        if L:
            A[:npl, npl:] = bM @ w[1:].reshape(1, L)
            B[npl, iM] = 1.0
            A[npl + 1:, npl:-1] = np.eye(L - 1)
    else:
        B[:npl] = Bp
    Cyp = np.hstack([Cy, np.zeros((Cy.shape[0], L))])
    nk = Ak.shape[0]
    if nk:
        Akd, Bkd, Ckd, Dkd = tustin(Ak, Bk, Ck, Dk, T)
    else:
        Akd, Bkd, Ckd, Dkd = Ak, Bk, Ck, Dk
    G_A = np.block([[A, np.zeros((nx, nk))], [Bkd @ Cyp, Akd]])
    G_B = np.vstack([B, np.zeros((nk, nu))])
    G_C = np.hstack([Dkd @ Cyp, Ckd])
    return SampledLoop(A=G_A, B=G_B, C=G_C, dt=T, commands=cmds, rigid=tuple(rigid))


#: Dense grid on which the crossovers are located: ``MARGIN_N_FREQ`` log-spaced points
#: from ``MARGIN_F_MIN_HZ`` to just below the Nyquist frequency.
MARGIN_N_FREQ = 20000
MARGIN_F_MIN_HZ = 1e-4


def margin_grid(T: float) -> np.ndarray:
    """The frequencies [rad/s] of :data:`MARGIN_N_FREQ` for controller period ``T`` [s]."""
    return 2 * math.pi * np.logspace(math.log10(MARGIN_F_MIN_HZ), math.log10(0.5 / T * 0.9999), MARGIN_N_FREQ)


def _roots(fun, w: np.ndarray, v: np.ndarray, ok=None) -> np.ndarray:
    """Zeros of ``fun`` [rad/s] between the grid points ``w`` where its samples ``v`` change sign
    (and ``ok`` holds at either end), refined by Brent's method to machine precision."""
    from ..lti.roots import find_root

    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    if ok is not None:
        idx = idx[ok[idx] | ok[idx + 1]]
    return np.array([find_root(fun, w[k], w[k + 1], xtol=1e-14 * w[k], rtol=4 * np.finfo(float).eps)
                     for k in idx])


def _one_loop(L: tuple[np.ndarray, ...], T: float, n_freq: int, *, disk: bool = True,
              stable: bool = True) -> LoopMargins:
    """Margins of the loop ``L = (A, B, C, D)`` (discrete, period ``T`` [s]); ``stable`` says
    whether the closed loop is (an unstable one has no disk margin: 0)."""
    from ..lti.freqresp import StateSpaceResponse

    resp = StateSpaceResponse(*L)
    H_at = lambda x: resp.at(np.exp(1j * np.atleast_1d(x) * T))[:, 0, 0]  # noqa: E731
    A, B, C, D = L
    eye = np.eye(A.shape[0])

    def H1(x: float) -> complex:
        """L at one frequency by one LU solve (the root finder's evaluations: the vectorized
        Schur evaluation costs a Python loop over the states per call)."""
        z = complex(np.exp(1j * x * T))
        return complex((C @ np.linalg.solve(z * eye - A, B) + D)[0, 0])

    w_all = margin_grid(T)
    H_all = H_at(w_all)
    # gain crossovers |L| = 1 and phase crossovers (L on the negative real axis), located on the
    # dense grid and refined on the exact response (a loop that is identically zero -- nothing
    # fed back, as in free air -- has neither)
    if np.any(H_all != 0):
        with np.errstate(divide="ignore"):
            wgc = _roots(lambda x: math.log(abs(H1(x))), w_all, np.log(np.abs(H_all)))
    else:
        wgc = np.zeros(0)
    wpc = _roots(lambda x: H1(x).imag, w_all, H_all.imag, ok=H_all.real < 0)
    if wpc.size:
        wpc = wpc[H_at(wpc).real < 0]
    if wgc.size:
        pm = 180.0 + np.degrees(np.angle(H_at(wgc)))
        # the extra delay that turns crossover k onto -1: its phase distance to -180 deg, going
        # clockwise (a delay only lags), over its frequency
        dm = np.radians(np.mod(pm, 360.0)) / wgc
        k = int(np.argmin(dm))
        wrapped = (pm + 180.0) % 360.0 - 180.0
        j = int(np.argmin(np.abs(wrapped)))
        delay, pm_min, f_gc = float(dm[k]), float(wrapped[j]), float(wgc[k] / (2 * math.pi))
    else:
        delay, pm_min, f_gc = math.inf, math.inf, None
    if wpc.size:
        gdb = -20.0 * np.log10(np.abs(H_at(wpc)))
        k = int(np.argmin(np.abs(gdb)))
        g_db, f_pc = float(gdb[k]), float(wpc[k] / (2 * math.pi))
    else:
        g_db, f_pc = math.inf, None
    if not disk:
        return LoopMargins(gain_db=g_db, phase_deg=pm_min, delay_s=delay, disk_alpha=math.nan,
                           disk_gain_db=math.nan, disk_phase_deg=math.nan, crossover_hz=f_gc,
                           phase_crossover_hz=f_pc, crossovers_hz=tuple(wgc / (2 * math.pi)))
    w = 2 * math.pi * np.logspace(-1.0, math.log10(0.5 / T * 0.999), n_freq)
    H = H_at(w)
    if stable:
        alpha, f_disk = disk_alpha(L, T, w_all, H_all, H1)
        dgm, dpm = disk_gain_phase(alpha)
    else:
        alpha, dgm, dpm, f_disk = 0.0, 0.0, 0.0, None
    return LoopMargins(gain_db=g_db, phase_deg=pm_min, delay_s=delay, disk_alpha=float(alpha),
                       disk_gain_db=float(dgm), disk_phase_deg=float(dpm), crossover_hz=f_gc,
                       phase_crossover_hz=f_pc, crossovers_hz=tuple(wgc / (2 * math.pi)),
                       f_hz=w / (2 * math.pi), re=H.real, im=H.imag, disk_hz=f_disk)


#: Relative accuracy of the certified disk margin: the reported alpha lies in
#: ``[(1 - 4 DISK_TOL) alpha_true, alpha_true]``.
DISK_TOL = 1e-8


def disk_alpha(L: tuple[np.ndarray, ...], T: float, w_grid: np.ndarray, H_grid: np.ndarray,
               H1) -> tuple[float, float | None]:
    """Certified balanced disk margin ``alpha = 1 / max_w |S - 1/2|`` of a stable sampled loop over
    the whole band ``[0, pi/T]``, and the frequency of its minimum [Hz].

    The largest ``|S - 1/2|`` on the dense grid and at ``w = 0`` and the Nyquist frequency,
    each local maximum refined by golden section, is a lower bound ``b`` of the peak; the
    Bruinsma-Steinbuch iteration (:func:`~mmtool.tuning.hinfnorm.hinf_norm_bisection`) on the
    bilinear (Cayley, ``z = (1 + s)/(1 - s)``, norm-preserving) image of ``S - 1/2`` raises it
    to the peak wherever the grid missed one, and stops when the Hamiltonian at
    ``(1 + 2 DISK_TOL) b`` has no imaginary eigenvalue: then ``max |S - 1/2| < (1 + 2 DISK_TOL)
    b``, and ``1 / ((1 + 2 DISK_TOL) b)`` is returned -- never above the true minimum.

    Parameters
    ----------
    L : tuple of ndarray
        ``(A, B, C, D)`` of the negative-feedback loop transfer (discrete, ``D = 0``).
    T : float
        Sample period [s].
    w_grid, H_grid : ndarray
        The dense grid [rad/s] and ``L`` on it.
    H1 : callable
        ``L`` at one frequency [rad/s].
    """
    from ..lti.roots import golden_max
    from .hinfnorm import hinf_norm_bisection

    A, B, C, D = (np.asarray(M, float) for M in L)
    d = lambda x: abs(1.0 / (1.0 + H1(x)) - 0.5)  # noqa: E731
    v = np.abs(1.0 / (1.0 + H_grid) - 0.5)
    best, w_best = float(np.max(v)), float(w_grid[int(np.argmax(v))])
    # local maxima of the grid, the largest first, each refined between its neighbours
    inner = np.nonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    for k in inner[np.argsort(-v[inner])][:8]:
        x, fx = golden_max(d, w_grid[k - 1], w_grid[k + 1], xtol=1e-10 * w_grid[k])
        if fx > best:
            best, w_best = fx, x
    try:  # the Nyquist frequency itself (z = -1), just past the grid's end
        f_nyq = d(math.pi / T)
    except np.linalg.LinAlgError:
        f_nyq = -math.inf
    if f_nyq > best:
        best, w_best = f_nyq, math.pi / T
    # S - 1/2 = (A - B C, B, -C, 1/2) (C already carries the loop's minus sign: L = C (zI - A)^-1 B)
    Am, Bm, Cm, Dm = A - B @ C, B, -C, np.array([[0.5]]) - D
    eye = np.eye(Am.shape[0])
    P = np.linalg.inv(Am + eye)
    Ac, Bc, Cc = (Am - eye) @ P, math.sqrt(2.0) * P @ Bm, math.sqrt(2.0) * Cm @ P
    Dc = Dm - Cm @ P @ Bm
    r = hinf_norm_bisection((Ac, Bc, Cc, Dc), tol=DISK_TOL)
    if r.gamma > best:
        best = r.gamma
        w_best = 2.0 / T * math.atan(r.peak_w) if math.isfinite(r.peak_w) else math.pi / T
    upper = (1.0 + 2.0 * DISK_TOL) * best
    return (2.0 if upper <= 0.5 else 1.0 / upper), w_best / (2 * math.pi)


def disk_gain_phase(alpha: float) -> tuple[float, float]:
    """The gain [dB] and phase [deg] variations a balanced disk margin ``alpha`` guarantees together:
    ``g_max = (1 + alpha/2)/(1 - alpha/2)`` (infinite for ``alpha >= 2``), ``20 log10 g_max`` and
    ``arccos((1 + g_min g_max)/(g_min + g_max))`` with ``g_min = 1/g_max`` (the formulas of
    :func:`disk_margins`, at one alpha)."""
    if alpha >= 2.0:
        return math.inf, 90.0
    if alpha <= 0.0:
        return 0.0, 0.0
    g_max = (1 + 0.5 * alpha) / (1 - 0.5 * alpha)
    g_min = 1.0 / g_max
    return 20.0 * math.log10(g_max), math.degrees(math.acos(min(1.0, (1 + g_min * g_max) / (g_min + g_max))))


def disk_margins(H: np.ndarray) -> tuple[float, float, float]:
    """Balanced (skew 0) disk margin of a SISO loop from its response ``H`` on a frequency grid:
    ``(alpha, gain margin [dB], phase margin [deg])``.

    ``alpha = min_w 1 / |S - 1/2|`` with ``S = 1/(1 + L)``; at each frequency the disk meets the
    real axis at ``g_min = (1 - alpha/2)/(1 + alpha/2)`` and ``g_max = (1 + alpha/2)/(1 - alpha/2)``,
    the gain margin is ``min(1/g_min, g_max)`` in dB (infinite where ``alpha >= 2``) and the phase
    margin ``arccos((1 + g_min g_max)/(g_min + g_max))``; each is the worst over the grid (P. Seiler,
    A. Packard and P. Gahinet, "An introduction to disk margins", IEEE Control Systems Magazine
    40(5), 78-95, 2020; python-control's ``disk_margins`` with ``skew = 0`` on the same grid gives
    the same numbers, checked in tests/test_robot_interface.py).

    Parameters
    ----------
    H : ndarray of complex
        ``L`` at the grid frequencies (for a sampled loop at ``z = exp(j w T)``).
    """
    H = np.asarray(H, complex).ravel()
    if H.size == 0:
        return math.inf, math.inf, math.inf
    dm = 1.0 / np.abs(1.0 / (1.0 + H) - 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        g_min = (1 - 0.5 * dm) / (1 + 0.5 * dm)
        g_max = (1 + 0.5 * dm) / (1 - 0.5 * dm)
        dgm = 20.0 * np.log10(np.minimum(1 / g_min, g_max))
        dgm[np.isnan(dgm)] = math.inf
        c = (1 + g_min * g_max) / (g_min + g_max)
        dpm = np.where(np.abs(c) >= 1.0, math.inf, np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    dpm[np.isinf(g_max)] = 90.0
    gm = float(np.min(dgm)) if not np.isinf(dgm).all() else math.inf
    return float(np.min(dm)), gm, float(np.min(dpm))


def loop_margins(axis: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any],
                 interface: SampledInterface, *, n_freq: int = NYQUIST_N_FREQ, disk: bool = True) -> Margins:
    """Margins of every loop of a design on the sampled loop with the robot interface.

    Parameters
    ----------
    axis : AxisPlant
        The axis (in contact).
    arch : str or Architecture
        Architecture.
    gains : mapping
        Contract gains (SI units).
    interface : SampledInterface
        Controller period and robot interface.
    n_freq : int
        Points of the disk-margin grid and of the stored loop responses.
    disk : bool
        Also the disk margins and the loop responses (``False``: the classical margins only,
        for the tuner's requirement check).
    """
    sl = sampled_loop(axis, arch, gains, interface)
    poles = sl.closed_loop_poles()
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    loops = {LOOP_NAMES[c]: _one_loop(sl.broken_matrices(c), sl.dt, n_freq, disk=disk, stable=rho < 1.0)
             for c in sl.commands}
    if rho >= 1.0:  # already unstable: no extra delay keeps it stable
        loops = {k: replace(m, delay_s=0.0) for k, m in loops.items()}
    return Margins(loops=loops, stable=bool(rho < 1.0), spectral_radius=rho, interface=interface,
                   rigid_modes=sl.rigid)


def worst_margins(items: Mapping[str, Margins]) -> Margins:
    """Per loop the variant with the smallest delay margin (robust tuning); its label is kept."""
    labels = list(items)
    first = items[labels[0]]
    loops = {}
    worst_label = labels[0]
    worst_dm = math.inf
    for name in first.loops:
        lab = min(labels, key=lambda k: items[k].loops[name].delay_s)
        loops[name] = items[lab].loops[name]
        if loops[name].delay_s < worst_dm:
            worst_dm, worst_label = loops[name].delay_s, lab
    stable = all(m.stable for m in items.values())
    rho = max(m.spectral_radius for m in items.values())
    return Margins(loops=loops, stable=stable, spectral_radius=rho, interface=first.interface,
                   label=worst_label)
