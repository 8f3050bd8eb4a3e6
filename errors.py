"""Exceptions of mmtool.

Every exception subclasses a builtin (so ``except ValueError`` keeps working for
callers that do not know mmtool) and :class:`MMToolError`, and carries the exit
status that ``mmtool`` returns for it.  Messages are one line that names the
file, column or option, the rule that was broken, the offending value and the fix.

Exit statuses (the table in docs/errors.md, which tests/test_exit_codes.py walks against this module):

====  =====================================================================
1     bad data: a file, column, value or plant description is unusable
2     usage: an option or argument is invalid (also click's own usage errors)
3     numerical: no convergence, infeasible specification, no stabilizing design
4     internal error (a bug): rerun with ``--debug`` and report it
130   interrupted (Ctrl-C); previous outputs are left intact
====  =====================================================================
"""

from __future__ import annotations

__all__ = [
    "MMToolError",
    "DataError",
    "PlantError",
    "OptionError",
    "ConvergenceError",
    "InfeasibleError",
    "UnstableError",
    "EXIT_DATA",
    "EXIT_USAGE",
    "EXIT_NUMERICAL",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
]

EXIT_DATA = 1
EXIT_USAGE = 2
EXIT_NUMERICAL = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130


class MMToolError(Exception):
    """Base class of all errors mmtool raises on purpose."""

    exit_code: int = EXIT_INTERNAL


class DataError(MMToolError, ValueError):
    """A data file, column or value breaks a rule (exit status 1)."""

    exit_code = EXIT_DATA


class PlantError(DataError):
    """A plant description (plant JSON, manifest) is incomplete or unphysical."""


class OptionError(MMToolError, ValueError):
    """An option or argument has an invalid value (exit status 2)."""

    exit_code = EXIT_USAGE


class ConvergenceError(MMToolError, RuntimeError):
    """An iterative method did not converge (exit status 3)."""

    exit_code = EXIT_NUMERICAL


class InfeasibleError(MMToolError, ValueError):
    """A specification cannot be met by any admissible design (exit status 3)."""

    exit_code = EXIT_NUMERICAL


class UnstableError(MMToolError, RuntimeError):
    """A model or closed loop is unstable where stability is required (exit status 3)."""

    exit_code = EXIT_NUMERICAL
