"""Three-axis assembly emulation (``docs/experiments.md``, "Assembly tasks").

- :mod:`.geometry` -- part geometry: stacked chamfered openings and clips (``Part``, ``Stage``),
  the peg-in-hole, gear and circuit-board parts.
- :mod:`.emulator3` -- the three-axis emulator coupling x, y, z through contact and friction.
"""
