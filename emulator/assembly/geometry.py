"""Part geometry of the assembly tasks: a flat top surface with stacked, chamfered holes.

A :class:`Part` is a sequence of :class:`Stage` s the tool passes one after the other
(``docs/experiments.md``, "Assembly tasks").  Stage ``s`` has its top surface at depth
``z_s`` below the part's top (``z_0 = 0``, ``z_{s+1} = z_s + depth_s``) and one opening: a
disc of radial clearance ``clearance`` around ``centre`` (the lateral offset at which the
tool's axis fits through: peg in hole, bore over shaft, board holes over pins), with a 45 deg
chamfer of width ``chamfer`` around it.  A *clip* stage (``snap_force``) has no opening: its
floor gives way once the normal force exceeds ``snap_force``.

:meth:`Part.contact` maps the tool tip's lateral position ``(X, Y)`` [m] and depth ``Z`` [m]
(positive down, from the part's top) to what the three-axis emulator needs: the depth of
the supporting surface under the tool (or none), the chamfer's lateral slope there, and the
lateral wall penetration of every stage whose opening the tool is in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ...errors import DataError

__all__ = ["Stage", "Part", "Contact", "peg_hole_part", "gear_part", "board_part"]


@dataclass(frozen=True)
class Stage:
    """One stage of a part.

    Parameters
    ----------
    name : str
        What the stage is (``"hole"``, ``"shaft"``, ``"teeth"``, ``"pins"``, ``"clip"``).
    depth : float
        Travel through the stage to the next stage's top surface [m], > 0.
    clearance : float
        Radial clearance of the opening [m] (hole radius minus peg radius), > 0; ignored for a clip.
    chamfer : float
        Width of the 45 deg chamfer around the opening [m], >= 0 and < ``depth``.
    centre : tuple of float
        Lateral position of the opening's axis [m] (relative to the start of the search).
    snap_force : float or None
        A clip: the floor gives way when the normal force reaches ``snap_force`` [N].
    """

    name: str
    depth: float
    clearance: float = 0.0
    chamfer: float = 0.0
    centre: tuple[float, float] = (0.0, 0.0)
    snap_force: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "depth": self.depth, "clearance": self.clearance, "chamfer": self.chamfer,
                "centre": list(self.centre), "snap_force": self.snap_force}


@dataclass(frozen=True)
class Contact:
    """The geometry seen by the tool at one instant.

    ``support``: depth of the supporting surface under the tool [m] (``None``: none);
    ``slope``: ``(sx, sy)``, lateral force on the tool per newton of normal force (the
    chamfer pushes towards the opening's axis), 0 on a flat surface; ``wall``: lateral
    penetration ``(px, py)`` [m] into the walls of the openings the tool is inside (the walls
    push back with ``-k_env p`` per axis); ``stage``: index of the stage the tool is at.
    """

    support: float | None
    slope: tuple[float, float]
    wall: tuple[float, float]
    stage: int


@dataclass(frozen=True)
class Part:
    """A part: its stages, top to bottom (see the module docstring).

    ``catch_depth`` [m]: the search stops (the tool is *engaged*) once the tip is this far
    past the last opening's chamfer; the task ends (*inserted*) at the bottom of the last stage.
    """

    name: str
    stages: tuple[Stage, ...]
    catch_depth: float = 0.2e-3

    def __post_init__(self) -> None:
        if not self.stages:
            raise DataError(f"part {self.name}: no stages; give at least one opening")
        for i, s in enumerate(self.stages):
            where = f"part {self.name} stage {i} ({s.name})"
            if not (math.isfinite(s.depth) and s.depth > 0):
                raise DataError(f"{where}: depth {s.depth!r} m must be > 0; give the travel to the next stage")
            if s.snap_force is None:
                if not (math.isfinite(s.clearance) and s.clearance > 0):
                    raise DataError(f"{where}: radial clearance {s.clearance!r} m must be > 0 (the part "
                                    f"cannot be assembled); make the opening larger than the part entering it")
                if not (math.isfinite(s.chamfer) and 0 <= s.chamfer < s.depth):
                    raise DataError(f"{where}: chamfer {s.chamfer!r} m must be >= 0 and below the stage "
                                    f"depth {s.depth!r} m")
            elif not (math.isfinite(s.snap_force) and s.snap_force > 0):
                raise DataError(f"{where}: snap force {s.snap_force!r} N must be > 0")
        if not self.catch_depth > 0:
            raise DataError(f"part {self.name}: catch depth {self.catch_depth!r} m must be > 0")

    @property
    def tops(self) -> tuple[float, ...]:
        """Depth of every stage's top surface [m] (the first is 0)."""
        z, out = 0.0, []
        for s in self.stages:
            out.append(z)
            z += s.depth
        return tuple(out)

    @property
    def total_depth(self) -> float:
        """Depth at which the tool is inserted [m]."""
        return sum(s.depth for s in self.stages)

    @property
    def engage_depth(self) -> float:
        """Depth at which the search stops [m]: ``catch_depth`` past the last opening's chamfer."""
        i = max(j for j, s in enumerate(self.stages) if s.snap_force is None or j == 0)
        st = self.stages[i]
        return self.tops[i] + (0.0 if st.snap_force is not None else st.chamfer) + self.catch_depth

    def contact(self, X: float, Y: float, Z: float, snapped: int) -> Contact:
        """What the tool at lateral ``(X, Y)`` [m], depth ``Z`` [m] meets; ``snapped``: number of
        clip stages that have given way (from the top)."""
        tops = self.tops
        s = 0
        while s + 1 < len(self.stages) and Z >= tops[s + 1]:
            s += 1
        px = py = 0.0
        for j in range(s):  # openings already passed: their walls guide the tool
            st = self.stages[j]
            if st.snap_force is None:
                ex, ey = X - st.centre[0], Y - st.centre[1]
                d = math.hypot(ex, ey)
                if d > st.clearance:
                    px += ex * (d - st.clearance) / d
                    py += ey * (d - st.clearance) / d
        st = self.stages[s]
        z0 = tops[s]
        if st.snap_force is not None:
            nclip = sum(1 for q in self.stages[:s + 1] if q.snap_force is not None)
            support = None if snapped >= nclip else z0
            return Contact(support, (0.0, 0.0), (px, py), s)
        ex, ey = X - st.centre[0], Y - st.centre[1]
        d = math.hypot(ex, ey)
        c, b = st.clearance, st.chamfer
        if Z >= z0 + b:  # inside the opening, below its chamfer
            if d > c:
                px += ex * (d - c) / d
                py += ey * (d - c) / d
            return Contact(None, (0.0, 0.0), (px, py), s)
        if d <= c:
            return Contact(None, (0.0, 0.0), (px, py), s)
        if d >= c + b:
            return Contact(z0, (0.0, 0.0), (px, py), s)
        # on the chamfer: the tool's edge rests at depth c + b - d; the 45 deg face pushes it
        # towards the axis with the normal force (tan 45 deg = 1)
        return Contact(z0 + c + b - d, (-ex / d, -ey / d), (px, py), s)

    def arrays(self) -> tuple:
        """The stages as arrays for the compiled loop: depth, clearance, chamfer, centre x,
        centre y, snap force (NaN: an opening), top depths [m, N]."""
        import numpy as np

        st = self.stages
        snap = [math.nan if s.snap_force is None else s.snap_force for s in st]
        return (np.array([s.depth for s in st]), np.array([s.clearance for s in st]),
                np.array([s.chamfer for s in st]), np.array([s.centre[0] for s in st]),
                np.array([s.centre[1] for s in st]), np.array(snap), np.array(self.tops))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "stages": [s.to_dict() for s in self.stages], "catch_depth": self.catch_depth,
                "total_depth": self.total_depth}


def _positive(what: str, name: str, v: float, unit: str) -> float:
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise DataError(f"{what}: {name} must be > 0 {unit}, got {v!r}")
    return float(v)


def peg_hole_part(*, peg_diameter: float, hole_diameter: float, chamfer: float, depth: float,
                  centre: tuple[float, float] = (0.0, 0.0), catch_depth: float = 0.2e-3) -> Part:
    """A peg of ``peg_diameter`` [m] into a hole of ``hole_diameter`` [m] with a 45 deg chamfer
    of width ``chamfer`` [m]; inserted ``depth`` [m] below the top surface.

    Raises
    ------
    DataError
        The peg does not fit (``peg_diameter >= hole_diameter``) or a size is not positive.
    """
    what = "peg-in-hole geometry"
    _positive(what, "peg diameter", peg_diameter, "m")
    _positive(what, "hole diameter", hole_diameter, "m")
    if peg_diameter >= hole_diameter:
        raise DataError(f"{what}: peg diameter {peg_diameter * 1e3:g} mm >= hole diameter "
                        f"{hole_diameter * 1e3:g} mm cannot be assembled; give a hole larger than the peg")
    return Part("peg-in-hole", (Stage("hole", depth, 0.5 * (hole_diameter - peg_diameter), chamfer, centre),),
                catch_depth)


def gear_part(*, shaft_diameter: float, bore_diameter: float, chamfer: float, lead_depth: float,
              tooth_window: float, face_width: float, centre: tuple[float, float],
              tooth_offset: tuple[float, float], catch_depth: float = 0.2e-3) -> Part:
    """A gear (bore ``bore_diameter`` [m]) onto a shaft (``shaft_diameter`` [m], tip chamfer
    ``chamfer`` [m]), then its teeth into the mating gear.

    Stage 1: the bore finds the shaft at ``centre`` and slides ``lead_depth`` [m] down to the
    mating gear's tooth face.  Stage 2: tooth alignment, modelled as a lateral window of radial
    clearance ``tooth_window`` [m] at ``centre + tooth_offset`` (the phase the search must find,
    inside the shaft's clearance); then the gear slides ``face_width`` [m] into mesh.
    """
    what = "gear geometry"
    for n, v in (("shaft diameter", shaft_diameter), ("bore diameter", bore_diameter),
                 ("tooth window", tooth_window), ("lead depth", lead_depth), ("face width", face_width)):
        _positive(what, n, v, "m")
    if shaft_diameter >= bore_diameter:
        raise DataError(f"{what}: shaft diameter {shaft_diameter * 1e3:g} mm >= bore diameter "
                        f"{bore_diameter * 1e3:g} mm cannot be assembled; give a bore larger than the shaft")
    c = 0.5 * (bore_diameter - shaft_diameter)
    if math.hypot(*tooth_offset) + tooth_window > c + 1e-12:
        raise DataError(f"{what}: tooth window (offset {math.hypot(*tooth_offset) * 1e3:.3g} mm, radius "
                        f"{tooth_window * 1e3:g} mm) lies outside the bore's clearance {c * 1e3:g} mm; "
                        f"the teeth could never align")
    t = (centre[0] + tooth_offset[0], centre[1] + tooth_offset[1])
    return Part("gear", (Stage("shaft", lead_depth, c, chamfer, centre),
                         Stage("teeth", face_width, tooth_window, 0.0, t)), catch_depth)


def board_part(*, pin_diameter: float, hole_diameter: float, chamfer: float, pins: tuple[tuple[float, float], ...],
               board_size: tuple[float, float], pin_length: float, clip_travel: float, snap_force: float,
               centre: tuple[float, float] = (0.0, 0.0), catch_depth: float = 0.2e-3) -> Part:
    """A board (holes ``hole_diameter`` [m]) onto pins (``pin_diameter`` [m], tip chamfer
    ``chamfer`` [m]) at ``pins`` [m] (relative to the board centre, inside ``board_size``
    [m, m]); the board slides ``pin_length`` [m] to the clips, which give way at a total
    normal force of ``len(pins) * snap_force`` [N] and let it travel ``clip_travel`` [m].

    All pins sit on the one rigid board, so its holes are over their pins at the same lateral
    offsets: the pins are one opening of the board's offset (the intersection of equal discs).

    Raises
    ------
    DataError
        A pin outside the board, a pin not smaller than its hole, or a size not positive.
    """
    what = "circuit-board geometry"
    for n, v in (("pin diameter", pin_diameter), ("hole diameter", hole_diameter), ("pin length", pin_length),
                 ("clip travel", clip_travel), ("snap force", snap_force)):
        _positive(what, n, v, "N" if n == "snap force" else "m")
    if not pins:
        raise DataError(f"{what}: no pins; give the pin positions")
    w, h = board_size
    _positive(what, "board width", w, "m")
    _positive(what, "board height", h, "m")
    for i, (px, py) in enumerate(pins):
        r = 0.5 * hole_diameter
        if abs(px) + r > 0.5 * w or abs(py) + r > 0.5 * h:
            raise DataError(f"{what}: pin {i} at ({px * 1e3:g}, {py * 1e3:g}) mm lies outside the "
                            f"{w * 1e3:g} x {h * 1e3:g} mm board (its hole must be on the board); "
                            f"move the pin or enlarge the board")
    if pin_diameter >= hole_diameter:
        raise DataError(f"{what}: pin diameter {pin_diameter * 1e3:g} mm >= hole diameter "
                        f"{hole_diameter * 1e3:g} mm cannot be assembled; give holes larger than the pins")
    c = 0.5 * (hole_diameter - pin_diameter)
    return Part("board", (Stage("pins", pin_length, c, chamfer, centre),
                          Stage("clip", clip_travel, snap_force=snap_force * len(pins))), catch_depth)
