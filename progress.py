"""Progress reporting: the library calls a callback, the CLI renders it.

A progress callback has the signature ``progress(stage, done, total)`` where
``stage`` is a short human-readable label (``"identify datasets"``), ``done``
the number of finished units and ``total`` the number of units (``None`` when
unknown).  Library functions take ``progress: Progress | None = None`` as a
keyword-only argument and never print.

The protocol:

* a stage is named by its whole label, and a renderer shows one bar per distinct
  label (``"collision unified gap 1 mm"`` and ``"collision rb gap 1 mm"`` are two
  stages), so the label must not carry a changing detail such as the current item;
* ``total`` may be an upper bound that tightens between reports (the weight loop's
  maximum number of solves);
* a stage is finished by a report with ``done == total``: every stage that ends
  normally reports it last (a bound not reached ends as ``(stage, n, n)``);
* a stage may run again (``"hinfstruct start"``, once per solve): its ``done``
  falls back, and the renderer starts its bar over.
"""

from __future__ import annotations

from typing import Callable, Optional

Progress = Callable[[str, int, Optional[int]], None]


def report(progress: Progress | None, stage: str, done: int, total: int | None = None) -> None:
    """Call ``progress`` if it is set (a no-op otherwise)."""
    if progress is not None:
        progress(stage, done, total)
