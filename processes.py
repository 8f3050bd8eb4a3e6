"""Worker processes and interrupts: how mmtool's processes start, are interrupted and stop.

One home for what ``docs/errors.md`` ("Interrupts") promises:

- :func:`install_interrupt_handlers` (called first by the ``mmtool`` entry point, before the
  heavy imports): SIGINT and SIGTERM raise :class:`KeyboardInterrupt` in the main process, which
  the CLI turns into one line and exit status 130.  A second signal while that exit is under
  way ends the process at once (the workers killed, exit 130), and so does the exit itself when
  it has not finished :data:`EXIT_GRACE_S` seconds after the first signal (e.g. a long compiled
  call that Python cannot interrupt): an interrupted command ends within that time.
- :func:`process_pool` starts worker processes (forked where the platform can) that ignore
  SIGINT (Ctrl-C reaches the whole process group: the parent decides and stops them) and die at
  once on SIGTERM; :func:`stop_pool` ends them without waiting for their running tasks, which
  :meth:`concurrent.futures.Executor.shutdown` would do (also at interpreter exit).
- :func:`worker_init` is the same start-up for a worker that is not a pool's
  (:func:`mmtool.tuning.hinfstruct.hinfstruct`'s forked start workers), forked inside
  :class:`signals_held` as the pools' are.

The library raises no signal and exits nowhere; only the handlers installed by the entry point
turn a signal into :class:`KeyboardInterrupt`.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any

__all__ = ["EXIT_GRACE_S", "install_interrupt_handlers", "interrupt_reported", "command_finished", "exit_interrupted", "worker_init",
           "signals_held", "parent_only", "process_pool", "stop_pool"]

#: Seconds after the first SIGINT/SIGTERM within which the process has ended: past them (or on a
#: second signal) the workers are killed and the process exits 130 at once.
EXIT_GRACE_S = 1.5

_INTERRUPTED_LINE = ("mmtool: error: interrupted; outputs written before the interruption are intact, "
                     "the interrupted one was not written\n")


class _State:
    main_pid: int | None = None
    interrupted: bool = False
    reported: bool = False
    finishing: bool = False


_STATE = _State()


def interrupt_reported(now: bool = True) -> bool:
    """``now``: the CLI has written its "interrupted" line (a forced exit does not write it again).
    Returns whether it has been written."""
    if now:
        _STATE.reported = True
    return _STATE.reported


def _kill_children() -> None:
    """Kill this process's worker processes (multiprocessing's; nothing else is started here)."""
    mp = sys.modules.get("multiprocessing")
    if mp is None:
        return
    try:
        children = mp.active_children()
    except Exception:  # noqa: BLE001 - best effort on the way out
        return
    for p in children:
        try:
            p.kill()
        except Exception:  # noqa: BLE001
            pass


def _force_exit() -> None:
    _kill_children()
    if not _STATE.reported:
        try:
            os.write(2, _INTERRUPTED_LINE.encode())
        except OSError:
            pass
    os._exit(130)


def exit_interrupted(code: int = 130) -> None:
    """End the process with ``code`` after an interrupt whose line has been written: the exit
    functions run, the streams are flushed, the workers (if any are left) are killed.

    Not :func:`sys.exit`: once a KeyboardInterrupt has passed through code that Python ran from
    C (an extension module's start-up, an import), CPython 3.11 ends the process by SIGINT at exit
    whatever status was asked for (``_Py_UnhandledKeyboardInterrupt``), so 130 becomes -2."""
    import atexit

    try:
        atexit._run_exitfuncs()
    except BaseException:  # noqa: BLE001 - on the way out
        pass
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except BaseException:  # noqa: BLE001 - a closed pipe
            pass
    _kill_children()
    os._exit(code)


def _watchdog() -> None:
    import time

    time.sleep(EXIT_GRACE_S)
    _force_exit()


def _on_signal(signum: int, frame: Any) -> None:
    if os.getpid() != _STATE.main_pid:  # a forked child before its own start-up: die of the signal
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _STATE.interrupted or _STATE.finishing:  # a second signal while the exit is under way, or
        _force_exit()                              # the command is done and Python is closing: end now
    _STATE.interrupted = True
    threading.Thread(target=_watchdog, name="mmtool-exit-watchdog", daemon=True).start()
    raise KeyboardInterrupt


def command_finished() -> None:
    """The command has returned: a signal from now on (Python's exit, e.g. joining threads) ends the
    process at once with exit 130 instead of raising in the middle of the interpreter's clean-up."""
    _STATE.finishing = True


def install_interrupt_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`KeyboardInterrupt` in this (the main) process.

    Idempotent.  Forked children that have not run :func:`worker_init` yet die of the signal."""
    _STATE.main_pid = os.getpid()
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class signals_held:
    """Context manager: SIGINT and SIGTERM held back (blocked) in this thread while processes are
    forked, and delivered when it ends.

    A signal handled in the middle of a fork lands in Python's at-fork hooks, where an exception
    is printed and dropped instead of interrupting the command; held back, it interrupts the
    command right after the fork.  The children start with the signals blocked;
    :func:`worker_init` unblocks them."""

    def __enter__(self):
        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        return self

    def __exit__(self, *exc):
        signal.pthread_sigmask(signal.SIG_SETMASK, self._old)
        return False


#: File descriptors a forked worker closes first (:func:`parent_only`): the output folders' locks
#: (:class:`mmtool.io.folder_lock`), which must end with the process that took them.
_PARENT_ONLY_FDS: set[int] = set()


def parent_only(fd: int, keep: bool = True) -> None:
    """``fd`` is closed in every worker forked from now on (``keep=False``: no longer)."""
    (_PARENT_ONLY_FDS.add if keep else _PARENT_ONLY_FDS.discard)(fd)


def _die_with_parent() -> None:
    """Linux: this process gets SIGTERM when its parent ends, however it ends (``kill -9``
    included), so that no worker outlives the command (prctl ``PR_SET_PDEATHSIG``)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except Exception:  # noqa: BLE001 - best effort: the parent still stops its workers
        pass


def worker_init() -> None:
    """Start-up of a worker process: SIGINT ignored (the parent, which gets Ctrl-C too, stops the
    workers), SIGTERM kills it at once, and so does the end of the parent; the parent's folder
    locks closed here; then the signals held back by the fork (:class:`signals_held`) are
    unblocked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    for fd in list(_PARENT_ONLY_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _PARENT_ONLY_FDS.clear()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


def process_pool(workers: int):
    """A :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers`` processes started by
    :func:`worker_init`, forked where the platform can (nothing is re-imported; works from
    scripts without an ``if __name__ == "__main__"`` guard), spawned elsewhere.  End it with
    :func:`stop_pool` when it is left early (an exception, an interrupt)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method), initializer=worker_init)
    try:
        with signals_held():  # the first task starts the processes (all of them, when forked)
            pool.submit(int)
    except BaseException:
        stop_pool(pool)
        raise
    return pool


def stop_pool(pool, *, timeout: float = 1.0) -> None:
    """End ``pool`` now: queued tasks cancelled, running ones abandoned, its processes terminated
    (SIGTERM; SIGKILL after ``timeout`` seconds) and joined, so that neither this call nor the
    interpreter's exit waits for a running task."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            if p.is_alive():
                p.terminate()
        except Exception:  # noqa: BLE001 - already gone
            pass
    for p in procs:
        try:
            p.join(timeout)
            if p.is_alive():
                p.kill()
                p.join(timeout)
        except Exception:  # noqa: BLE001
            pass
