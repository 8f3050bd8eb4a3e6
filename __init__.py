"""mmtool: identification and fixed-structure H-infinity tuning of macro-micro manipulators.

Layers (imports flow one way)::

    cli -> pipeline -> reports -> tuning / emulator -> sysid -> contract
        -> architectures -> lti, models, io -> errors, progress

(enforced by ``tests/test_layers.py``).

SI units everywhere inside; frequencies in Hz only in names ending ``_hz``.
"""

__version__ = "0.1.0"
