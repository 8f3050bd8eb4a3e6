"""Contact states of one axis, and the certificate of a design in every one of them (``docs/tuning.md`` section 10).

A design is tuned on the in-contact plant at the identified ``k_env``, but the tool spends
part of its life elsewhere: in free air before it touches, sliding while its tip slips (the
lateral loop then sees no stiffness either), pressed against a softer or a stiffer part, or
stuck in a hole with a wall on the other side.  This module names those states
(:class:`ContactState`, :func:`contact_states`), builds each one's plant (the same axis with
another ``k_env``), and certifies a design in all of them (:func:`certify`): stability of the
sampled loop with the robot interface, the margins of every loop, and over a sweep of
``k_env`` from 0 to :data:`SWEEP_MAX_FACTOR` times the nominal value the set on which the
loop is stable.

**Rigid-body modes.**  In free air some closed-loop poles sit at ``s = 0`` (``z = 1``) whatever
the gains: an integrator whose input no feedback path reaches.  With ``F = 0`` nothing reads
the robot's own position ``x_M``; an architecture whose micro command reads only the force
error (lf) drives the micro's active side open loop, so ``xa`` integrates ``u_a = e_F / c_F``.
:func:`rigid_states` finds them structurally (a state that is a strongly connected component
of its own in the closed loop's signal graph, with no self-loop, is a pure integrator of
signals the loop does not feed back); they are taken out of the loop that is certified (the
closed loop is block-triangular in those components, so the other poles are exactly the rest
of the spectrum) and reported as marginal, each with its consequence
(:data:`RIGID_CONSEQUENCES`), neither hidden nor called an instability.

The certificate says nothing about switching between states (impact, stick and slip): the
emulator's collision, free-air and assembly experiments are the evidence for the transitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..architectures.registry import get
from ..architectures.spec import Architecture
from ..errors import PlantError
from ..lti.blas import single_blas_thread
from ..models import CONTACT_STATE_WORDS, AxisPlant, Environment, parse_contact_states

__all__ = ["ContactState", "contact_states", "rigid_states", "RIGID_CONSEQUENCES",
           "rigid_consequence", "CONTROLLER_STATE", "StateCertificate", "Certificate", "certify", "merge_states", "SOFT_FACTOR", "STIFF_FACTOR",
           "WALL_FACTOR", "LATERAL_AXES", "state_radius", "SWEEP_MAX_FACTOR", "REQUIRED_SWEEP_MAX_FACTOR",
           "REQUIRED_SWEEP_N", "sweep_failure", "MIN_DISK_MARGIN_WARN", "DEFAULT_CONTACT_STATES",
           "FREE_AIR_SENSITIVITY_PEAK"]

#: The soft bound: a contact ten times softer than the identified one (a plastic part, a compliant
#: fixture); softer contacts down to free air are covered by the ``k_env`` sweep.
SOFT_FACTOR = 0.1

#: The stiff bound.  ``k_env`` is the series stiffness of the part and the robot arm
#: (``1/k_env = 1/k_part + 1/k_arm``), so a stiffer part cannot make the contact stiffer than the
#: arm: three times the identified value allows for an arm twice as stiff as the identified
#: contact with a rigid part, beyond anything a stiffer part can give when the identified contact
#: is already dominated by the arm (docs/tuning.md section 10).
STIFF_FACTOR = 3.0

#: A stuck tip that also touches a wall: the three-axis emulator's two lateral contact springs.
WALL_FACTOR = 2.0

#: Axes whose contact can be lateral (stuck tip against a wall); ``z`` is the pressing axis.
LATERAL_AXES = ("x", "y")

#: Upper end of the stability sweep, as a multiple of the nominal ``k_env``.
SWEEP_MAX_FACTOR = 100.0

#: The tuner requires stability for every ``k_env`` from 0 to this multiple of the nominal (on
#: :data:`REQUIRED_SWEEP_N` log-spaced points from ``1e-3 x``, and free air): the stiff bound with a
#: factor of three for an arm stiffer than estimated; beyond it the sweep is reported, not required.
REQUIRED_SWEEP_MAX_FACTOR = 10.0
REQUIRED_SWEEP_N = 25

#: Disk margin below which a design is warned about (about +-3.5 dB and +-23 deg together).
MIN_DISK_MARGIN_WARN = 0.4

#: The free-air centring goal: the centring loop's sensitivity ``(xp_des - xp)/xp_des`` peaks
#: below this (a modulus margin of 1/2, 6 dB).
FREE_AIR_SENSITIVITY_PEAK = 2.0

#: ``--contact-states`` when neither the option nor the plant says otherwise.
DEFAULT_CONTACT_STATES = "all"
assert DEFAULT_CONTACT_STATES in CONTACT_STATE_WORDS

#: What a rigid-body mode means, by plant state.
RIGID_CONSEQUENCES = {
    "x_M": ("the robot's own position: with F = 0 nothing reads it, so a force command in free air "
            "moves the robot at a constant velocity toward the part until contact"),
    "xa": ("the micro's active side: its force loop has nothing to push against, so a force command in "
           "free air drives it into its end stop (and the macro, which follows the micro, with it)"),
}


#: Prefix of a controller state in :func:`rigid_states` (``"K0"``: the first state of ``Ak``).
CONTROLLER_STATE = "K"


@dataclass(frozen=True)
class ContactState:
    """One contact state of an axis.

    Attributes
    ----------
    label : str
        Name in outputs (``"free air"``, ``"soft"``, ``"map min"``, ``"nominal"``, ...).
    factor : float
        ``k_env`` as a multiple of the axis's nominal ``k_env`` [-] (0: free air).
    k_env : float
        Contact stiffness [N/m].
    """

    label: str
    factor: float
    k_env: float

    @property
    def free(self) -> bool:
        """No contact stiffness (free air, or a tip sliding under Coulomb friction)."""
        return self.k_env == 0.0

    def axis(self, ax: AxisPlant) -> AxisPlant:
        """``ax`` with this state's ``k_env``."""
        return replace(ax, env=Environment(self.k_env))

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "factor": self.factor, "k_env": self.k_env}


def _map_range(ax: AxisPlant) -> tuple[float, float] | None:
    """Smallest and largest ``k_env`` of the axis's environment map [N/m] (``None``: no map)."""
    env_map = ax.extra.get("env_map")
    if not isinstance(env_map, list):
        return None
    ks = [float(e["k_env"]) for e in env_map if isinstance(e, Mapping) and isinstance(e.get("k_env"), (int, float))
          and math.isfinite(e["k_env"]) and e["k_env"] > 0]
    return (min(ks), max(ks)) if ks else None


def contact_states(ax: AxisPlant, axis: str = "x", spec: str | Sequence[Any] | None = None, *,
                   source: str = "--contact-states") -> tuple[ContactState, ...]:
    """The contact states of an axis.

    Parameters
    ----------
    ax : AxisPlant
        The axis; its nominal ``k_env`` [N/m] must be > 0.
    axis : str
        Its name (``"x"``, ``"y"`` are lateral: they get the wall state).
    spec : str or sequence, optional
        ``--contact-states`` (:func:`parse_contact_states`); default the plant axis's
        ``"contact_states"``, else :data:`DEFAULT_CONTACT_STATES`.  ``"all"`` is: free air,
        the soft bound (:data:`SOFT_FACTOR`), the smallest and largest ``k_env`` of the axis's
        environment map (when it has one), the nominal, the wall state (lateral axes,
        :data:`WALL_FACTOR`) and the stiff bound (:data:`STIFF_FACTOR`).
    source : str
        Where ``spec`` comes from, for messages.

    Returns
    -------
    tuple of ContactState
        Sorted by ``k_env``, duplicates removed, the nominal always included.
    """
    if spec is None and "contact_states" in ax.extra:
        spec, source = ax.extra["contact_states"], f"{axis}.contact_states"
    tokens = parse_contact_states(DEFAULT_CONTACT_STATES if spec is None else spec, source=source)
    k0 = ax.k_env
    if not (math.isfinite(k0) and k0 > 0):
        raise PlantError(f"{axis}.env.k_env = {k0:g} N/m: the nominal contact stiffness must be > 0 (the "
                         f"contact states are multiples of it); give the identified stiffness")
    states: list[ContactState] = [ContactState("nominal", 1.0, k0)]
    for t in tokens:
        if t == "free":
            states.append(ContactState("free air", 0.0, 0.0))
        elif t == "contact":
            pass
        elif t == "all":
            states.append(ContactState("free air", 0.0, 0.0))
            states.append(ContactState("soft", SOFT_FACTOR, SOFT_FACTOR * k0))
            rng = _map_range(ax)
            if rng is not None:
                states.append(ContactState("map min", rng[0] / k0, rng[0]))
                states.append(ContactState("map max", rng[1] / k0, rng[1]))
            if axis in LATERAL_AXES:
                states.append(ContactState("wall", WALL_FACTOR, WALL_FACTOR * k0))
            states.append(ContactState("stiff", STIFF_FACTOR, STIFF_FACTOR * k0))
        else:
            states.append(ContactState(f"{t:g} x", float(t), float(t) * k0))
    return merge_states(states)  # the first label given to a stiffness wins ("nominal" first)


def merge_states(*groups: Sequence[ContactState]) -> tuple[ContactState, ...]:
    """The union of state lists by ``k_env``, the first label of a stiffness kept, by increasing ``k_env``."""
    seen: dict[float, ContactState] = {}
    for g in groups:
        for st in g:
            seen.setdefault(st.k_env, st)
    return tuple(sorted(seen.values(), key=lambda st: st.k_env))


def rigid_consequence(state: str) -> str:
    """What a rigid-body mode of :func:`rigid_states` means (:data:`RIGID_CONSEQUENCES`)."""
    if state in RIGID_CONSEQUENCES:
        return RIGID_CONSEQUENCES[state]
    if state.startswith(CONTROLLER_STATE) and state[len(CONTROLLER_STATE):].isdigit():
        return ("an integrator of the controller outside every feedback path: in free air it integrates the "
                "force command, so its command ramps until contact")
    return "a pure integrator outside every feedback path"


def rigid_states(A: np.ndarray, B: np.ndarray, Cy: np.ndarray, K: tuple[np.ndarray, ...],
                 names: Sequence[str]) -> tuple[str, ...]:
    """Plant states that are pure integrators outside every feedback path of the closed loop.

    The closed loop ``x' = A x + B u``, ``y = Cy x``, ``u = K(s) y`` (controller ``K = (Ak, Bk,
    Ck, Dk)``) as a directed graph of its nonzero couplings; a plant state that is a strongly
    connected component of its own and has no self-coupling (``A[i, i] = 0``) contributes a
    closed-loop pole at exactly ``s = 0`` that no gain moves.

    Parameters
    ----------
    A, B : ndarray
        Plant state and command matrices (continuous time).
    Cy : ndarray
        Rows of the measured signals (they have no feedthrough of the commands).
    K : tuple of ndarray
        The controller's ``(Ak, Bk, Ck, Dk)`` (measurements -> commands).
    names : sequence of str
        The plant states' names.

    Returns
    -------
    tuple of str
        The plant states by name, then the controller's by ``"K<j>"`` (:data:`CONTROLLER_STATE`,
        ``j`` its index in ``Ak``: e.g. an integrator of the force error, which in free air
        integrates a constant).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(M, float)) for M in K)
    n, nu, ny, nk = A.shape[0], B.shape[1], Cy.shape[0], Ak.shape[0] if Ak.size else 0
    # nodes: plant states [0, n), controller states [n, n + nk), measurements, commands
    iy, iu = n + nk, n + nk + ny
    N = iu + nu
    G = np.zeros((N, N), bool)  # G[i, j]: an edge i -> j
    G[:n, :n] = (A != 0).T
    G[:n, iy:iu] = (Cy != 0).T
    if nk:
        G[iy:iu, n:n + nk] = (Bk != 0).T
        G[n:n + nk, n:n + nk] = (Ak != 0).T
        G[n:n + nk, iu:] = (Ck != 0).T
    G[iy:iu, iu:] = (Dk != 0).T
    G[iu:, :n] = (B != 0).T
    _, comp = connected_components(csr_matrix(G), directed=True, connection="strong")
    sizes = np.bincount(comp)
    plant = [names[i] for i in range(n) if sizes[comp[i]] == 1 and A[i, i] == 0.0]
    ctrl = [f"{CONTROLLER_STATE}{j}" for j in range(nk) if sizes[comp[n + j]] == 1 and Ak[j, j] == 0.0]
    return tuple(plant + ctrl)


@dataclass(frozen=True)
class StateCertificate:
    """A design in one contact state.

    Attributes
    ----------
    state : ContactState
        The state.
    margins : Margins
        Sampled loop with the robot interface: stability, spectral radius (the rigid-body
        modes taken out) and the margins of every loop.
    """

    state: ContactState
    margins: Any

    @property
    def stable(self) -> bool:
        return bool(self.margins.stable)

    @property
    def spectral_radius(self) -> float:
        return float(self.margins.spectral_radius)

    @property
    def rigid_modes(self) -> tuple[str, ...]:
        """States whose pole stays at ``z = 1`` (:func:`rigid_consequence`), from the margins' loop."""
        return tuple(self.margins.rigid_modes)

    def to_dict(self) -> dict[str, Any]:
        d = self.state.to_dict()
        d.update({"stable": self.stable, "spectral_radius": self.spectral_radius,
                  "margins": self.margins.to_dict()})
        if self.rigid_modes:
            d["rigid_modes"] = [{"state": s, "z": 1.0, "consequence": rigid_consequence(s)} for s in self.rigid_modes]
        return d


@dataclass(frozen=True)
class Certificate:
    """A design certified in the contact states of its axis.

    Attributes
    ----------
    states : tuple of StateCertificate
        One per contact state, by increasing ``k_env``.
    stable_k_env_range : tuple of (float, float)
        The ``k_env`` intervals [N/m] within ``[0, SWEEP_MAX_FACTOR x nominal]`` on which the
        sampled loop is stable (boundaries refined to 1e-6 relative); free air counts as stable
        when only rigid-body modes sit on the unit circle.
    sweep_k_env, sweep_radius : tuple of float
        The sweep's ``k_env`` [N/m] and spectral radius [-] (the report's figure).
    nominal_k_env : float
        The axis's nominal ``k_env`` [N/m].
    """

    states: tuple[StateCertificate, ...]
    stable_k_env_range: tuple[tuple[float, float], ...]
    sweep_k_env: tuple[float, ...]
    sweep_radius: tuple[float, ...]
    nominal_k_env: float

    @property
    def stable(self) -> bool:
        """Stable in every state (rigid-body modes aside)."""
        return all(s.stable for s in self.states)

    def unstable_states(self) -> tuple[StateCertificate, ...]:
        return tuple(s for s in self.states if not s.stable)

    def disk_below(self, alpha: float) -> list[tuple[str, str, float]]:
        """``(state label, loop, alpha)`` of every loop whose disk margin is below ``alpha``."""
        out = []
        for s in self.states:
            for name, m in s.margins.loops.items():
                if m.disk_alpha < alpha:
                    out.append((s.state.label, name, float(m.disk_alpha)))
        return out

    def summary(self) -> str:
        """One line: the states and which are unstable, the stable ``k_env`` range."""
        bad = [f"{s.state.label} (radius {s.spectral_radius:.5g})" for s in self.states if not s.stable]
        rng = ", ".join(f"[{lo / self.nominal_k_env:.3g}, {hi / self.nominal_k_env:.3g}]"
                        for lo, hi in self.stable_k_env_range) or "none"
        head = (f"stable in all {len(self.states)} contact states" if not bad else
                f"UNSTABLE in {', '.join(bad)}")
        return f"{head}; stable for k_env/nominal in {rng} (swept 0-{SWEEP_MAX_FACTOR:g})"

    def to_dict(self) -> dict[str, Any]:
        return {"contact_states": [s.to_dict() for s in self.states],
                "stable_k_env_range": [[lo, hi] for lo, hi in self.stable_k_env_range],
                "k_env_sweep": {"k_env": [float(f"{k:.6g}") for k in self.sweep_k_env],
                                "spectral_radius": [float(f"{r:.9g}") for r in self.sweep_radius]}}


def state_radius(ax: AxisPlant, spec: Architecture, gains: Mapping[str, Any], iface, k_env: float) -> float:
    """Spectral radius of the sampled loop of ``ax`` at ``k_env`` [N/m] (rigid-body modes taken out)."""
    from .margins import sampled_loop

    sl = sampled_loop(replace(ax, env=Environment(k_env)), spec, gains, iface)
    p = sl.closed_loop_poles()
    return float(np.max(np.abs(p))) if p.size else 0.0


def sweep_failure(ax: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any], iface) -> ContactState | None:
    """The first ``k_env`` of the required sweep (``1e-3`` to :data:`REQUIRED_SWEEP_MAX_FACTOR` times
    the nominal, :data:`REQUIRED_SWEEP_N` log-spaced points) at which the sampled loop is unstable,
    as a contact state labelled by its factor, or ``None``."""
    spec = get(arch)
    for f in np.logspace(-3, math.log10(REQUIRED_SWEEP_MAX_FACTOR), REQUIRED_SWEEP_N):
        k = float(f) * ax.k_env
        if not state_radius(ax, spec, gains, iface, k) < 1.0:
            return ContactState(f"{f:.3g} x (sweep)", float(f), k)
    return None


@single_blas_thread
def certify(ax: AxisPlant, arch: str | Architecture, gains: Mapping[str, Any], iface,
            states: Sequence[ContactState], *, disk: bool = True, sweep: bool = True,
            n_sweep: int = 49) -> Certificate:
    """Certify a design in every contact state (module docstring).

    Parameters
    ----------
    ax : AxisPlant
        The axis at its nominal ``k_env`` [N/m].
    arch : str or Architecture
        Architecture.
    gains : mapping
        Contract gains (SI units).
    iface : SampledInterface
        Controller period and robot interface (the margins' loop).
    states : sequence of ContactState
        The states (:func:`contact_states`).
    disk : bool
        Also the disk margins (refined, certified) and the loop responses.
    sweep : bool
        Also the stability sweep over ``k_env`` in ``[0, SWEEP_MAX_FACTOR x nominal]``:
        ``n_sweep`` log-spaced points from ``1e-4 x`` nominal plus free air, each change of
        stability refined by bisection on ``log k_env`` to 1e-6 relative.
    """
    from .margins import loop_margins

    spec = get(arch)
    certs = []
    for s in states:
        certs.append(StateCertificate(state=s, margins=loop_margins(s.axis(ax), spec, gains, iface, disk=disk)))
    k0 = ax.k_env
    ks: list[float] = []
    rho: list[float] = []
    ranges: list[tuple[float, float]] = []
    if sweep:
        grid = [0.0] + list(k0 * np.logspace(-4, math.log10(SWEEP_MAX_FACTOR), n_sweep))
        ks = list(grid)
        rho = [state_radius(ax, spec, gains, iface, k) for k in grid]
        ok = [r < 1.0 for r in rho]
        edges = []
        for i in range(len(grid) - 1):
            if ok[i] != ok[i + 1]:
                lo, hi = (grid[i] if grid[i] > 0 else grid[i + 1] * 1e-3), grid[i + 1]
                ok_lo = ok[i]
                for _ in range(60):
                    if hi / lo - 1 < 1e-6:
                        break
                    mid = math.sqrt(lo * hi)
                    if (state_radius(ax, spec, gains, iface, mid) < 1.0) == ok_lo:
                        lo = mid
                    else:
                        hi = mid
                edges.append(0.5 * (lo + hi))
        start = 0.0 if ok[0] else None
        for e in edges:
            if start is None:
                start = e
            else:
                ranges.append((start, e))
                start = None
        if start is not None:
            ranges.append((start, grid[-1]))
    return Certificate(states=tuple(certs), stable_k_env_range=tuple(ranges), sweep_k_env=tuple(ks),
                       sweep_radius=tuple(rho), nominal_k_env=k0)
