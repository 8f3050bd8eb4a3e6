"""Controller architectures, defined once (``docs/architectures.md``).

Modules, bottom up:

- :mod:`.params`: tunable parameters (value, bounds, ``fixed``, log scaling);
- :mod:`.blocks`: the block library, each law's continuous state space (numpy and casadi);
- :mod:`.controller`: a controller as a sum of placed blocks;
- :mod:`.spec`: an architecture's gains, blocks and connections, and the gains validator;
- :mod:`.paper`: the paper's unified, lf and rb architectures;
- :mod:`.registry`: the known architectures by name;
- :mod:`.discrete`: the Tustin difference equations the export and the emulator run.

Tuning (closed loops, the tunable structure), the export and the emulator's controller
all derive from these; adding an architecture is one :class:`.spec.Architecture`.
"""
