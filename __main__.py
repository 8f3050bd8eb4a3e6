"""The ``mmtool`` console script (and ``python -m mmtool``).

Its first statement installs the interrupt handlers (:mod:`mmtool.processes`), before the
command line's own imports (typer, :mod:`mmtool.cli`) and the command's (numpy, scipy, ...):
from here on SIGINT and SIGTERM end the command with one line and exit status 130.  Before it,
during the interpreter's start-up (a few hundredths of a second), a signal ends the process the
way Python does (docs/errors.md, "Interrupts").
"""

from __future__ import annotations


def main() -> None:
    """Entry point: handlers first, then :func:`mmtool.cli.main`."""
    from .processes import exit_interrupted, install_interrupt_handlers, interrupt_reported

    install_interrupt_handlers()
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:  # during the imports of the command line: nothing was read or written
        import os

        os.write(2, b"mmtool: error: interrupted; nothing was written\n")
        interrupt_reported()
        exit_interrupted()
    cli_main()


if __name__ == "__main__":  # pragma: no cover
    main()
