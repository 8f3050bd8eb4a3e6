"""The ``mmtool`` command line.

Each command parses its options, calls one library function, renders the
result (summary on stdout, JSON file on request) and lets :func:`handled` map
exceptions to exit statuses in one place (see :mod:`mmtool.errors`).
Progress goes to stderr through :func:`progress_renderer`; ``--quiet`` silences it.
"""

from __future__ import annotations

import functools
import sys
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import typer

from .errors import EXIT_INTERNAL, EXIT_INTERRUPTED, MMToolError

app = typer.Typer(
    name="mmtool",
    help="System identification and fixed-structure H-infinity tuning of macro-micro manipulators.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # help texts hold units like [s], [m/s]: plain text, not rich markup
)


class _State:
    quiet: bool = False
    debug: bool = False


STATE = _State()


@app.callback()
def _root(
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
    debug: bool = typer.Option(False, "--debug", help="Show the Python traceback of an error."),
) -> None:
    """mmtool: from recorded sine sweeps to controller gains."""
    STATE.quiet = quiet
    STATE.debug = debug


def error_line(message: str) -> None:
    """Print one error line on stderr."""
    typer.echo(f"mmtool: error: {message}", err=True)


def handled(func: Callable[..., Any]) -> Callable[..., Any]:
    """Map exceptions of a command to one stderr line and an exit status.

    :class:`MMToolError` -> its ``exit_code``; Ctrl-C -> 130 (previous outputs
    are intact because every write is atomic); anything else is a bug -> 4.
    ``--debug`` prints the traceback too.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            _check_ranges(kwargs)
            return func(*args, **kwargs)
        except typer.Exit:
            raise
        except MMToolError as e:
            if STATE.debug:
                traceback.print_exc()
            error_line(str(e))
            raise typer.Exit(e.exit_code) from None
        except KeyboardInterrupt:
            from .processes import interrupt_reported

            if STATE.debug:
                traceback.print_exc()
            error_line("interrupted; outputs written before the interruption are intact, "
                       "the interrupted one was not written")
            interrupt_reported()
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except Exception as e:  # a bug: say so in one line, traceback only with --debug
            if STATE.debug:
                traceback.print_exc()
            error_line(f"internal error {type(e).__name__}: {e}; rerun with --debug and report it")
            raise typer.Exit(EXIT_INTERNAL) from None

    return wrapper


def warning_line(message: str) -> None:
    """Print one warning line on stderr (every warning goes there, never to stdout)."""
    typer.echo(f"mmtool: warning: {message}", err=True)


def _check_ranges(kwargs: dict[str, Any]) -> None:
    """Every numeric option of the running command against its plausible range
    (:data:`mmtool.limits.OPTIONS`, docs/errors.md): refused -> :class:`OptionError`, else a warning."""
    try:  # typer's own (vendored) click, else the click it depends on
        from typer._click.globals import get_current_context
    except ImportError:  # pragma: no cover - typer versions that use click itself
        from click import get_current_context

    from .limits import check_option

    ctx = get_current_context(silent=True)
    if ctx is None:
        return
    command = ctx.command_path.split()[-1]
    if ctx.parent is not None and ctx.parent.command_path.split()[-1] == "identify":
        command = "identify"
    for p in ctx.command.params:
        if p.name in kwargs and getattr(p, "opts", None) and any(o.startswith("--") for o in p.opts):
            flag = max((o for o in p.opts if o.startswith("--")), key=len)
            w = check_option(command, flag, kwargs[p.name])
            if w:
                warning_line(w)


def _plant_warnings(plant: Any, source: Any) -> Any:
    """``plant`` (from ``source``), its implausible values warned about on stderr (limits.py)."""
    from .limits import check_plant

    for w in check_plant(plant, str(source)):
        warning_line(w)
    return plant


@contextmanager
def progress_renderer(quiet: Optional[bool] = None) -> Iterator[Optional[Callable[[str, int, Optional[int]], None]]]:
    """A progress callback rendered with rich on stderr (``None`` when quiet).

    One bar per stage label, complete when the stage reports ``done == total``
    (:mod:`mmtool.progress` describes the protocol).
    """
    if quiet is None:
        quiet = STATE.quiet
    if quiet:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), console=console, transient=False)
    tasks: dict[str, Any] = {}   # one bar per stage label (progress.py: the protocol)
    last: dict[str, int] = {}

    def callback(stage: str, done: int, total: Optional[int]) -> None:
        if not tasks:  # the display starts with the first stage: no empty line for work without progress
            bar.start()
        task = tasks.get(stage)
        if task is None:
            task = tasks[stage] = bar.add_task(stage, total=total)
        elif done < last[stage]:  # the stage runs again (the next hinfstruct solve): start over
            bar.reset(task, total=total)
        last[stage] = done
        bar.update(task, completed=done, total=total)

    try:
        yield callback
    finally:
        if tasks:
            bar.stop()


def _lock_outputs(command: str, *paths: Optional[Path]):
    """The locks (:class:`mmtool.io.folder_lock`) of every folder that gets two or more of a
    command's output files: a second command writing a set of files into that folder meanwhile
    is refused (docs/errors.md, "Nothing is lost").  A context manager."""
    from contextlib import ExitStack
    import os

    from .io import folder_lock

    per: dict[str, int] = {}
    for p in paths:
        if p is not None:
            folder = os.path.realpath(Path(p).parent if str(Path(p).parent) else ".")
            per[folder] = per.get(folder, 0) + 1
    stack = ExitStack()
    try:
        for folder in sorted(f for f, n in per.items() if n > 1):
            stack.enter_context(folder_lock(folder, command))
    except BaseException:
        stack.close()
        raise
    return stack


def echo(text: str = "") -> None:
    """Write a line of the human-readable summary to stdout.

    A reader that closed stdout early (``mmtool ... | head``) cuts the summary, not the
    command: the rest of the summary goes to the null device and the outputs are written.
    """
    try:
        typer.echo(text)
    except BrokenPipeError:
        try:  # also keeps Python's final flush of stdout from failing at exit
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass


# --------------------------------------------------------------------------- commands
# Each section below belongs to one area; keep them self-contained.

# ---- excitation ----------------------------------------------------------------------

@app.command("chirp")
@handled
def chirp_cmd(
    out: Path = typer.Argument(..., help="Output file (.csv or .csv.gz), columns t,u."),
    f0: float = typer.Option(..., "--f0", help="Start frequency [Hz]."),
    f1: float = typer.Option(..., "--f1", help="End frequency [Hz], below rate/2."),
    duration: float = typer.Option(..., "--duration", help="Sweep duration [s] (rest segments come on top)."),
    rate: float = typer.Option(..., "--rate", help="Sample rate [Hz]."),
    amplitude: float = typer.Option(..., "--amplitude", help="Peak amplitude (e.g. 0.1 m/s)."),
    method: str = typer.Option("linear", "--method", help="linear | logarithmic."),
    offset: float = typer.Option(0.0, "--offset", help="Constant added everywhere (value at rest)."),
    fade: Optional[float] = typer.Option(None, "--fade", help="Raised-cosine fade-in/out [s] (default 5 % of --duration)."),
    rest: float = typer.Option(1.0, "--rest", help="Rest segment before and after the sweep [s]."),
) -> None:
    """Write a sine sweep (excitation for the real-time target) as columns t,u."""
    from .io import write_table
    from .sysid.excitation import chirp

    c = chirp(f0_hz=f0, f1_hz=f1, duration=duration, rate_hz=rate, amplitude=amplitude,
              offset=offset, method=method, fade=fade, rest=rest)
    write_table(out, c.table())
    echo(f"wrote {out}: {c.summary()}")


# ---- identification ------------------------------------------------------------------

from typer.core import TyperGroup as _TyperGroup  # noqa: E402


class _IdentifyGroup(_TyperGroup):
    """``mmtool identify``: a model name (``lowpass2 | flexure | stiffness``) or a manifest.

    ``mmtool identify MANIFEST.toml ...`` resolves to the hidden ``manifest`` command.
    A data file given without a model gets a usage error that says which form to use.
    """

    def resolve_command(self, ctx, args):  # type: ignore[override]
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            first = args[0]
            if first.lower().endswith(".toml"):
                return "manifest", self.commands["manifest"], list(args)
            if first.lower().endswith((".csv", ".csv.gz", ".mat", ".mcap", ".db3")) or \
                    Path(first, "metadata.yaml").is_file():
                ctx.fail(f"{first}: give the model first: mmtool identify lowpass2|flexure|stiffness "
                         f"{first} ... (or a manifest .toml)")
        return super().resolve_command(ctx, args)


identify_app = typer.Typer(
    cls=_IdentifyGroup, no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Identify surrogate models: `mmtool identify lowpass2|flexure|stiffness FILE ...`, or every "
         "dataset of a manifest: `mmtool identify MANIFEST.toml [--json PLANT.json] [--jobs N] "
         "[--report-json RESULTS.json] [--ignore-expect] [--quiet]` (a failed expect check of the manifest: exit status 1).")
app.add_typer(identify_app, name="identify")

_TIME_HELP = "Time column [s] (or give --rate)."
_RATE_HELP = "Sample rate [Hz] (instead of a time column)."
_RESAMPLE_HELP = ("Interpolate a non-uniform time column linearly onto a uniform grid (stated in the output); "
                  "bags: accept stamp jitter beyond the bag tolerance (receive-time stamps).")
_SCALE_HELP = "Factor on the signal (unit and sign: 1e-3 for mm -> m, -1 for a reversed sensor axis)."


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _param_lines(result: Any) -> list[str]:
    lines = []
    width = max(len(n) for n in result.params)
    for name, p in result.params.items():
        unit = f" {p.unit}" if p.unit else ""
        if p.fixed:
            val = f"{_fmt(p.value)}{unit} (fixed)"
        else:
            rel = f" ({100 * p.rel_std:.2g} %)" if p.value != 0 and p.std == p.std else ""
            val = f"{_fmt(p.value)} +- {p.std:.3g}{unit}{rel}"
            if p.at_bound:
                val += "  [at bound]"
        lines.append(f"  {name:<{width}} = {val}")
    return lines


def _covariance_line(result: Any) -> str:
    """``std`` provenance: the AR-sandwich with its noise orders and the white-noise ratio."""
    if getattr(result, "covariance", "") != "ar-sandwich" or result.noise_model is None:
        return ""
    orders = sorted(set(result.noise_model.orders))
    ratios = [p.std / result.std_white[k] for k, p in result.params.items()
              if not p.fixed and result.std_white and result.std_white.get(k, 0) > 0]
    n_exp = len(result.noise_model.orders)
    if orders == [0]:
        return "  std: residuals white to the AR order test (order 0): the white-noise formula"
    line = f"  std: sandwich with an AR noise model (order {', '.join(str(o) for o in orders)}"
    line += ")" if n_exp == 1 else f" over {n_exp} experiments)"
    if ratios:
        line += f", {max(ratios):.2g}x the white-noise std"
    return line


def _render_ident(result: Any, what: str, notes: list[str]) -> None:
    m = result.metrics
    echo(f"{result.model} fit of {what}")
    for line in _param_lines(result):
        echo(line)
    conv = "converged" if result.converged else f"NOT converged ({result.message})"
    echo(f"  Fit {m.fit_percent:.2f} %, MSE {m.mse:.4g}, R^2 {m.r2:.5f}, {m.n_samples} samples, "
         f"{result.iterations} iterations, {conv}")
    if result.model != "stiffness":
        echo(f"  intersample {result.intersample}, offset {result.offset}"
             + (f" ({', '.join(_fmt(o) for o in result.offsets)})" if result.offsets else ""))
    cov_line = _covariance_line(result)
    if cov_line:
        echo(cov_line)
    if getattr(result, "residuals", None) is not None:
        echo(f"  {result.residuals.verdict}")
    for n in notes:
        echo(f"  note: {n}")
    for w in result.warnings:
        warning_line(f"{result.model} fit of {what}: {w}")
    if not result.converged:  # stdout may be redirected or ignored; a JSON pipeline must still see it
        typer.echo(f"mmtool: warning: {result.model} fit of {what} did not converge: {result.message}",
                   err=True)


# ---- ROS 2 bags (mmtool.bag; docs/contract.md "ROS 2 bags"): the options every identify command takes

_BAG_HELP = {
    "time_source": "Bags: stamps from the message header or the receive time (default: header where a "
                   "message has one).",
    "window": "Bags: keep START,END seconds from the grid topic's first stamp.",
    "msg_dir": "Bags: folder of .msg files for message types the bag does not embed.",
    "time_offset": "Bags: /topic=S adds S seconds to the topic's stamps (a clock offset; repeatable).",
    "grid": "Bags: topic whose stamps give the time grid (default: the slowest; among equal rates the command's).",
}


def _bag_cli_options():
    """The ROS 2 bag options of every identify command (one definition; docs/contract.md 1.1)."""
    return (typer.Option(None, "--time-source", metavar="header|receive", help=_BAG_HELP["time_source"]),
            typer.Option(None, "--window", metavar="START,END", help=_BAG_HELP["window"]),
            typer.Option(None, "--msg-dir", help=_BAG_HELP["msg_dir"]),
            typer.Option(None, "--time-offset", metavar="/TOPIC=S", help=_BAG_HELP["time_offset"]),
            typer.Option(None, "--grid", metavar="/TOPIC", help=_BAG_HELP["grid"]))


def _bag_options(time_source: Optional[str], window: Optional[str], msg_dir: Optional[Path],
                 time_offset: Optional[list[str]], grid: Optional[str]) -> dict[str, Any]:
    """The bag options validated (``load_bag_signals`` keywords); {} when none is given."""
    import math

    from .bag import TIME_SOURCES, parse_time_offsets
    from .errors import OptionError

    out: dict[str, Any] = {}
    if time_source is not None:
        if time_source not in TIME_SOURCES:
            raise OptionError(f"--time-source: unknown value {time_source!r}; use header or receive")
        out["time_source"] = time_source
    if window is not None:
        try:
            a, b = (float(x) for x in window.split(","))
        except ValueError:
            raise OptionError(f"--window {window!r}: expected START,END in seconds, e.g. 2.5,14") from None
        if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
            raise OptionError(f"--window {window!r}: need 0 <= START < END seconds (from the grid topic's "
                              f"first stamp), e.g. 2.5,14")
        out["window"] = (a, b)
    if msg_dir is not None:
        out["msg_dir"] = msg_dir
    if time_offset:
        out["time_offsets"] = parse_time_offsets(time_offset)
    if grid is not None:
        out["grid"] = grid
    return out


def _bag_option_name(bag: dict[str, Any]) -> str:
    """The CLI option of the first key of :func:`_bag_options`' result (for "applies to bags only")."""
    return "--" + next(iter(bag)).replace("time_offsets", "time_offset").replace("_", "-")


def _load_recording(f: Path, *, names: dict[str, str], holds: list[str], time: Optional[str],
                    rate: Optional[float], resample: bool, scales: dict[str, Optional[float]],
                    bag: dict[str, Any]) -> Any:
    """One recording's signals: a ROS 2 bag through :func:`mmtool.bag.load_bag_signals` (fields onto
    one grid), a CSV/MAT file through :func:`mmtool.io.load_signals`; scaled by ``scales``."""
    import math
    from dataclasses import replace as _replace
    from types import MappingProxyType

    from .bag import is_bag, load_bag_signals
    from .errors import OptionError
    from .io import load_signals

    sc = {k: v for k, v in scales.items() if v is not None}
    for k, v in sc.items():
        if not (math.isfinite(v) and v != 0):
            raise OptionError(f"--{names[k]}-scale {v:g}: must be a finite non-zero factor (e.g. 1e-3 for "
                              f"mm -> m, -1 for a reversed sensor axis)")
    if is_bag(f):
        for opt, v in (("--time", time), ("--rate", rate)):
            if v is not None:
                raise OptionError(f"{opt}: does not apply to the ROS 2 bag {f}: its time base is the message "
                                  f"stamps (--time-source header|receive); drop {opt}")
        return load_bag_signals(f, fields=list(names), holds=holds, scales=sc, resample=resample,
                                options={k: f"--{v}" for k, v in names.items()}, **bag)
    if bag:
        raise OptionError(f"{_bag_option_name(bag)}: applies to "
                          f"ROS 2 bags only, and {f} is not one (a folder with metadata.yaml)")
    s = load_signals(f, columns=list(names), time=time, rate_hz=rate, resample=resample)
    if not sc:
        return s
    cols = {k: (v * sc[k] if k in sc else v) for k, v in s.columns.items()}
    note = "; ".join(x for x in (s.note, ", ".join(f"{k} x {v:g}" for k, v in sc.items())) if x)
    return _replace(s, columns=MappingProxyType(cols), note=note)


def _load_experiments(files: list[Path], *, input: str, output: str, time: Optional[str],
                      rate: Optional[float], resample: bool, hold_input: bool = True,
                      input_scale: Optional[float] = None, output_scale: Optional[float] = None,
                      bag: Optional[dict[str, Any]] = None) -> tuple[list[Any], list[dict], list[str]]:
    from .sysid.experiment import Experiment

    exps, data, notes = [], [], []
    names = {input: "input", output: "output"}
    for f in files:
        s = _load_recording(f, names=names, holds=[input] if hold_input else [], time=time,
                            rate=rate, resample=resample, scales={input: input_scale, output: output_scale},
                            bag=bag or {})
        exps.append(Experiment(u=s[input], y=s[output], dt=s.dt,
                               name=f"{f} (input {input!r}, output {output!r})"))
        data.append({**s.to_dict(), "input": input, "output": output})
        if s.note:
            notes.append(f"{f}: {s.note}")
    return exps, data, notes


def _what(files: list[Path], cols: str) -> str:
    names = ", ".join(str(f) for f in files)
    return f"{names} ({cols})"


def _frf_check(result: Any, exps: list[Any]) -> list[dict]:
    """Nonparametric cross-check: the identified model against the H1 FRF of every experiment
    over its coherent band (coherence >= 0.9); printed and returned for the JSON."""
    from .errors import DataError
    from .sysid.frf import compare_frf, frf

    out = []
    for e in exps:
        try:
            est = frf(e.u, e.y, dt=e.dt, name=e.name)
            c = compare_frf(est, result.num_den(), min_coherence=0.9, intersample=result.intersample,
                            delay=result.params["delay_s"].value if "delay_s" in result.params else 0.0)
        except DataError as err:
            echo(f"  FRF check of {e.name}: not available ({str(err).split(': ', 1)[-1]})")
            out.append({"experiment": e.name, "available": False, "reason": str(err)})
            continue
        echo(f"  FRF check (H1, coherence >= 0.9, {c.band_hz[0]:.3g}-{c.band_hz[1]:.3g} Hz, "
             f"{c.n_points} lines): magnitude error max {c.mag_error_db_max:.2g} dB "
             f"(rms {c.mag_error_db_rms:.2g}), phase error max {c.phase_error_deg_max:.2g} deg "
             f"(rms {c.phase_error_deg_rms:.2g})" + (f" [{e.name}]" if len(exps) > 1 else ""))
        out.append({"experiment": e.name, "available": True, **c.to_dict()})
    return out


def _write_ident_json(json_out: Optional[Path], result: Any, data: list[dict], notes: list[str],
                      frf_check: Optional[list[dict]] = None, mat_out: Optional[Path] = None) -> None:
    if json_out is None and mat_out is None:
        return
    from .contract import identify_fit_document
    from .io import write_json

    doc = identify_fit_document(result, data=data, notes=notes, frf_check=frf_check)
    for o in (json_out, mat_out):  # every output writable before the first is written
        _check_mat(o)
    with _lock_outputs("mmtool identify", json_out, mat_out):
        if json_out is not None:
            write_json(json_out, doc)
            echo(f"wrote {json_out}")
        _write_mat(mat_out, doc)


_MAT_HELP = "Also write the JSON's content as a MATLAB .mat file here (structs; docs/contract.md)."


def _check_mat(mat_out: Optional[Path]) -> None:
    """Refuse an unwritable ``--mat`` before any output is written."""
    if mat_out is not None:
        from .io import check_writable

        check_writable(mat_out)


def _write_mat(mat_out: Optional[Path], doc: Any, quiet: bool = False) -> None:
    """``--mat``: the JSON document as a .mat file (:func:`mmtool.export.mat.write_mat`)."""
    if mat_out is None:
        return
    from .export.mat import write_mat

    write_mat(mat_out, doc)
    if not quiet:
        echo(f"wrote {mat_out}")


@identify_app.command("lowpass2")
@handled
def identify_lowpass2_cmd(
    files: list[Path] = typer.Argument(..., help="Recording(s) (.csv, .csv.gz, .mat); several are fitted jointly."),
    input: str = typer.Option(..., "--input", help="Input column (command, e.g. velocity command)."),
    output: str = typer.Option(..., "--output", help="Output column (measured response)."),
    time: Optional[str] = typer.Option(None, "--time", help=_TIME_HELP),
    rate: Optional[float] = typer.Option(None, "--rate", help=_RATE_HELP),
    zeta: Optional[float] = typer.Option(None, "--zeta", help="Fix the damping ratio (the paper: 1 for the macro)."),
    intersample: str = typer.Option("zoh", "--intersample", help="zoh (held command) | foh."),
    offset: str = typer.Option("estimate", "--offset", help="Output offsets: estimate | estimate+drift | remove | none."),
    resample: bool = typer.Option(False, "--resample", help=_RESAMPLE_HELP),
    delay: Optional[str] = typer.Option(
        None, "--delay", metavar="auto|SECONDS",
        help="Input delay of the model: auto (estimated with the fit, e.g. a robot's latency) or a known "
             "delay in seconds; default none."),
    max_delay: Optional[float] = typer.Option(
        None, "--max-delay", metavar="S",
        help="Upper end of the --delay auto search [s] (default min(0.1 s, 10 % of the shortest record))."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result as JSON here."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat", help=_MAT_HELP),
    input_scale: Optional[float] = typer.Option(None, "--input-scale", help=_SCALE_HELP),
    output_scale: Optional[float] = typer.Option(None, "--output-scale", help=_SCALE_HELP),
    time_source: Optional[str] = _bag_cli_options()[0],
    window: Optional[str] = _bag_cli_options()[1],
    msg_dir: Optional[Path] = _bag_cli_options()[2],
    time_offset: Optional[list[str]] = _bag_cli_options()[3],
    grid: Optional[str] = _bag_cli_options()[4],
) -> None:
    """Identify K wc^2 / (s^2 + 2 zeta wc s + wc^2) (macro or micro active side), optionally with an
    input delay (--delay).  FILES may be ROS 2 bags: --input/--output are then /topic.field paths."""
    import math

    from .errors import OptionError
    from .sysid.delay import check_delay_option
    from .sysid.lowpass2 import identify_lowpass2

    delay_v = check_delay_option(delay, "--delay")
    if max_delay is not None and delay_v != "auto":
        raise OptionError(f"--max-delay: only used with --delay auto (the delay search), got --max-delay "
                          f"{max_delay:g} with --delay {delay or 'none'}; add --delay auto or drop --max-delay")
    if max_delay is not None and not (math.isfinite(max_delay) and max_delay > 0):
        raise OptionError(f"--max-delay: expected a finite search range > 0 s, got {max_delay!r}; e.g. 0.1")
    bag = _bag_options(time_source, window, msg_dir, time_offset, grid)
    exps, data, notes = _load_experiments(files, input=input, output=output, time=time, rate=rate,
                                          resample=resample, hold_input=intersample == "zoh",
                                          input_scale=input_scale, output_scale=output_scale, bag=bag)
    with progress_renderer() as cb:
        try:
            res = identify_lowpass2(exps if len(exps) > 1 else exps[0], zeta=zeta, intersample=intersample,
                                    offset=offset, progress=cb, delay=delay_v, max_delay=max_delay)
        except OptionError as e:  # the library names its keyword; the user typed the flag
            if str(e).startswith("max_delay:"):
                raise OptionError("--max-delay:" + str(e)[len("max_delay:"):]) from None
            raise
    _render_ident(res, _what(files, f"input {input!r}, output {output!r}"), notes)
    _write_ident_json(json_out, res, data, notes, _frf_check(res, exps), mat_out)


@identify_app.command("flexure")
@handled
def identify_flexure_cmd(
    files: list[Path] = typer.Argument(..., help="Recording(s) (.csv, .csv.gz, .mat); several are fitted jointly."),
    input: str = typer.Option(..., "--input", help="Active-side position column [m]."),
    output: str = typer.Option(..., "--output", help="Passive-side position column [m]."),
    k_env: float = typer.Option(..., "--k-env", help="Environment stiffness during the experiment [N/m] (0: free air)."),
    mass: Optional[float] = typer.Option(None, "--mass", help="Known moving mass [kg] (required if --k-env 0)."),
    time: Optional[str] = typer.Option(None, "--time", help=_TIME_HELP),
    rate: Optional[float] = typer.Option(None, "--rate", help=_RATE_HELP),
    intersample: str = typer.Option("zoh", "--intersample", help="zoh | foh."),
    offset: str = typer.Option("estimate", "--offset", help="Output offsets: estimate | estimate+drift | remove | none."),
    resample: bool = typer.Option(False, "--resample", help=_RESAMPLE_HELP),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result as JSON here."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat", help=_MAT_HELP),
    input_scale: Optional[float] = typer.Option(None, "--input-scale", help=_SCALE_HELP),
    output_scale: Optional[float] = typer.Option(None, "--output-scale", help=_SCALE_HELP),
    time_source: Optional[str] = _bag_cli_options()[0],
    window: Optional[str] = _bag_cli_options()[1],
    msg_dir: Optional[Path] = _bag_cli_options()[2],
    time_offset: Optional[list[str]] = _bag_cli_options()[3],
    grid: Optional[str] = _bag_cli_options()[4],
) -> None:
    """Identify the passive side (c s + k) / (m s^2 + c s + k + k_env): m, c, k.  FILES may be ROS 2
    bags (--input/--output /topic.field paths)."""
    from .errors import OptionError
    from .sysid.flexure import identify_flexure

    if k_env == 0 and mass is None:
        raise OptionError("--mass: required with --k-env 0 (free air): only c/m and k/m are identifiable "
                          "then; give the moving mass (payload + passive side) in kg, or identify in contact")
    bag = _bag_options(time_source, window, msg_dir, time_offset, grid)
    exps, data, notes = _load_experiments(files, input=input, output=output, time=time, rate=rate,
                                          resample=resample, hold_input=intersample == "zoh",
                                          input_scale=input_scale, output_scale=output_scale, bag=bag)
    with progress_renderer() as cb:
        res = identify_flexure(exps if len(exps) > 1 else exps[0], k_env=k_env, mass=mass,
                               intersample=intersample, offset=offset, progress=cb)
    _render_ident(res, _what(files, f"input {input!r}, output {output!r}") + f", k_env {k_env:g} N/m", notes)
    _write_ident_json(json_out, res, data, notes, _frf_check(res, exps), mat_out)


@identify_app.command("stiffness")
@handled
def identify_stiffness_cmd(
    file: Path = typer.Argument(..., help="Probing record (.csv, .csv.gz, .mat)."),
    force: str = typer.Option(..., "--force", help="Force column [N] (>= 0 pushing)."),
    position: str = typer.Option(..., "--position", help="Position column [m]."),
    threshold: Optional[float] = typer.Option(None, "--threshold", help="Contact threshold [N] (default: automatic)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result as JSON here."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat", help=_MAT_HELP),
    force_scale: Optional[float] = typer.Option(None, "--force-scale", help=_SCALE_HELP),
    position_scale: Optional[float] = typer.Option(None, "--position-scale", help=_SCALE_HELP),
    time_source: Optional[str] = _bag_cli_options()[0],
    window: Optional[str] = _bag_cli_options()[1],
    msg_dir: Optional[Path] = _bag_cli_options()[2],
    time_offset: Optional[list[str]] = _bag_cli_options()[3],
    grid: Optional[str] = _bag_cli_options()[4],
    resample: bool = typer.Option(False, "--resample", help="Bags: accept stamp jitter beyond the bag "
                                                            "tolerance (receive-time stamps)."),
) -> None:
    """Identify the environment stiffness k_env [N/m] by regression of F on position (FILE may be a
    ROS 2 bag: --force/--position /topic.field paths, onto the force topic's grid)."""
    import math

    from .bag import is_bag
    from .io import load_table
    from .sysid.stiffness import identify_stiffness

    what = f"{file} (force {force!r}, position {position!r})"
    bag = _bag_options(time_source, window, msg_dir, time_offset, grid)
    notes: list[str] = []
    scales = {force: force_scale, position: position_scale}
    if is_bag(file):
        s = _load_recording(file, names={force: "force", position: "position"}, holds=[],
                            time=None, rate=None, resample=resample, scales=scales, bag=bag)
        F, x, data = s[force], s[position], {**s.to_dict(), "force": force, "position": position}
        notes = [f"{file}: {s.note}"] if s.note else []
    else:
        from .errors import OptionError

        if bag or resample:
            raise OptionError(f"{'--resample' if resample and not bag else _bag_option_name(bag)}: "
                              f"applies to ROS 2 bags only, and {file} is not one (a folder with metadata.yaml)")
        table = load_table(file, columns=[force, position])
        F, x = table[force], table[position]
        for name, sc in scales.items():
            if sc is not None:
                if not (math.isfinite(sc) and sc != 0):
                    raise OptionError(f"--{'force' if name == force else 'position'}-scale {sc:g}: must be a "
                                      f"finite non-zero factor (e.g. 1e-3 for mm -> m, -1 for a reversed axis)")
                if name == force:
                    F = F * sc
                else:
                    x = x * sc
        data = {"path": str(file), "force": force, "position": position, "n_samples": int(F.shape[0])}
    res = identify_stiffness(F, x, name=what, threshold=threshold)
    _render_ident(res, what, notes)
    _write_ident_json(json_out, res, [data], notes, mat_out=mat_out)


def _render_manifest(res: Any) -> None:
    m = res.manifest
    echo(f"manifest {m.path}: {len(m.datasets)} datasets"
         + (f" (setup {m.setup.get('name')!r}{', EMULATED' if m.setup.get('emulated') else ''})"
            if m.setup.get("name") else ""))
    for g in res.groups:
        who = "/".join(x for x in (g.axis, g.role, g.variant) if x)
        parts = []
        for name, s in g.params.items():
            if name == "wc":
                continue
            unit = f" {g.units.get(name)}" if g.units.get(name) else ""
            parts.append(f"{name} {_fmt(s.mean)}{unit}" if s.std == 0 and name == "zeta"
                         else f"{name} {_fmt(s.mean)} +- {s.std:.3g}{unit}")
        fit, mse = g.metrics["fit_percent"], g.metrics["mse"]
        echo(f"  {who} (n={g.n}): {', '.join(parts)}; Fit {fit.mean:.1f} +- {fit.std:.2g} %, "
             f"MSE {mse.mean:.3g} +- {mse.std:.2g}")
    not_conv = [i for i, r in res.results.items() if not r.converged]
    iters = [r.iterations for r in res.results.values()]
    echo(f"  {len(res.results) - len(not_conv)} of {len(res.results)} fits converged"
         f" (iterations {min(iters)}-{max(iters)})")
    for w in res.warnings:
        warning_line(f"{m.path}: {w}")
    for n in res.notes:
        echo(f"  note: {n}")
    worst = res.max_truth_error
    if worst is not None:
        who = "/".join(x for x in (worst["axis"], worst["role"], worst["variant"]) if x)
        echo(f"truth ({m.setup.get('truth')}): largest relative error {worst['rel_error']:+.3g} "
             f"({who} {worst['param']}: {_fmt(worst['identified'])} vs {_fmt(worst['truth'])}) "
             f"over {len(res.truth_errors)} parameters")
    if res.checks:
        echo(f"checks: {sum(c.passed for c in res.checks)} of {len(res.checks)} [[expect]] passed")
        for c in res.checks:
            if not c.passed:
                echo(f"  {c.describe()}")


@identify_app.command("manifest", hidden=True)
@handled
def identify_manifest_cmd(
    manifest: Path = typer.Argument(..., help="Manifest TOML listing the recordings."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the identified plant JSON here."),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Parallel worker processes (0: one per CPU)."),
    report_json: Optional[Path] = typer.Option(None, "--report-json",
                                               help="Write every per-dataset result, the groups and checks here."),
    ignore_expect: bool = typer.Option(False, "--ignore-expect",
                                       help="Exit 0 even if expect checks of the manifest fail (they are still listed)."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat",
                                           help="Also write the --report-json content as a MATLAB .mat file here."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Identify every dataset of MANIFEST.toml and aggregate the plant (mean +- std over positions).

    Failed expect checks are listed and give exit status 1 (outputs still written); see --ignore-expect.
    """
    for o in (json_out, report_json, mat_out):  # every output writable before the computation
        _check_mat(o)
    with _lock_outputs("mmtool identify", json_out, report_json, mat_out):
        _identify_manifest_locked(manifest, json_out, jobs, report_json, ignore_expect, mat_out, quiet)


def _identify_manifest_locked(manifest, json_out, jobs, report_json, ignore_expect, mat_out, quiet) -> None:
    from .contract import save_plant, write_identify_results
    from .errors import DataError, PlantError
    from .sysid.manifest import identify_manifest

    with progress_renderer(True if quiet else None) as cb:
        res = identify_manifest(manifest, jobs=jobs, progress=cb)
    _render_manifest(res)
    if json_out is not None:
        if res.plant is None:
            raise PlantError(f"{manifest}: no axis has macro, micro_active, flexure and env datasets, so "
                             f"there is no plant to write ({'; '.join(res.notes)}); add the missing "
                             f"datasets or drop --json (use --report-json for the per-dataset results)")
        save_plant(json_out, res.plant)
        echo(f"wrote {json_out}")
    if report_json is not None:
        write_identify_results(report_json, res)
        echo(f"wrote {report_json}")
    _write_mat(mat_out, res.to_dict())
    failed = res.failed_checks
    if failed and not ignore_expect:
        raise DataError(f"{manifest}: {len(failed)} of {len(res.checks)} [[expect]] checks failed (listed "
                        f"above; outputs were written); check the recordings and the expectations, or "
                        f"pass --ignore-expect")

# ---- emulator ------------------------------------------------------------------------

emulate_app = typer.Typer(help="Emulate the lab: recordings made with the time-domain emulator.",
                          no_args_is_help=True)
app.add_typer(emulate_app, name="emulate")


@emulate_app.command("identification")
@handled
def emulate_identification_cmd(
    plant: Path = typer.Argument(..., help="Plant JSON to emulate (e.g. a tune/identify output or the default plant)."),
    out: Path = typer.Option(..., "--out", help="Output folder: CSV.gz recordings, manifest.toml, truth.json."),
    seed: int = typer.Option(0, "--seed", help="Seed of the parameter scatter and the sensor noise."),
    positions: int = typer.Option(9, "--positions", help="Workspace positions for macro sweeps and stiffness probes (1..27)."),
    repetitions: int = typer.Option(1, "--repetitions", help="Repetitions of every sweep."),
    axes: Optional[str] = typer.Option(None, "--axes", help="Comma-separated axes to record (default: all of the plant)."),
    name: Optional[str] = typer.Option(None, "--name", help="Setup name in the manifest (default: the --out folder's name)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
    file_format: str = typer.Option("csv", "--format", metavar="csv|mcap",
                                    help="csv: one CSV.gz per dataset; mcap: one ROS 2 bag per dataset as a "
                                         "ROS 2 driver records it (docs/contract.md)."),
    clock_jitter: float = typer.Option(0.0, "--clock-jitter", metavar="S",
                                       help="mcap: std of the robot clock's stamp jitter [s] (at most a "
                                            "twelfth of the robot period)."),
) -> None:
    """Emulate the identification recordings of a lab (macro, micro, flexure sweeps, stiffness probes)."""
    from .contract import load_plant
    from .errors import OptionError
    from .emulator.recordings import RecordingPlan, make_identification_recordings

    p = _plant_warnings(load_plant(plant), plant)
    ax = None
    if axes is not None:
        ax = tuple(a.strip() for a in axes.split(",") if a.strip())
        if not ax:
            raise OptionError(f"--axes {axes!r}: give comma-separated axis names, e.g. x,y,z")
        for a in ax:
            if a not in p.axes:
                raise OptionError(f"--axes: axis {a!r} not in {plant} (have: {', '.join(p.axes)})")
    if positions < 1 or positions > 27:
        raise OptionError(f"--positions {positions}: must be in 1..27 (a 3 x 3 x 3 workspace grid)")
    if repetitions < 1:
        raise OptionError(f"--repetitions {repetitions}: must be >= 1")
    if seed < 0:
        raise OptionError(f"--seed {seed}: must be >= 0")
    plan = RecordingPlan(axes=ax, positions=positions, repetitions=repetitions)
    from .io import folder_lock

    with folder_lock(out, "mmtool emulate identification", create=True), \
            progress_renderer(quiet or STATE.quiet) as progress:
        r = make_identification_recordings(p, out, seed=seed, plan=plan, progress=progress,
                                           name=name or out.resolve().name, file_format=file_format,
                                           clock_jitter=clock_jitter)
    echo(f"wrote {r.n_datasets} emulated recordings{' as ROS 2 bags' if file_format == 'mcap' else ''} "
         f"({r.n_samples} samples, {r.bytes / 1e6:.2f} MB) "
         f"to {r.out_dir}; manifest {r.manifest}, truth {r.truth} (seed {seed})")

# ---- tuning --------------------------------------------------------------------------

ROBOT_SOURCE = "--robot-period/--robot-delay"


def _check_robot_options(robot_period: Optional[float], robot_delay: Optional[float]) -> None:
    import math

    from .errors import OptionError

    for name, v, lo in (("--robot-period", robot_period, "> 0"), ("--robot-delay", robot_delay, ">= 0")):
        if v is not None and not (math.isfinite(v) and (v > 0 if lo == "> 0" else v >= 0)):
            raise OptionError(f"{name} {v:g}: must be a finite time {lo} s, e.g. "
                              f"{'0.008 (a 125 Hz interface)' if name == '--robot-period' else '0.004'}")


def _robot_override(plant, robot_period: Optional[float], robot_delay: Optional[float]):
    """``plant`` with every axis's robot interface overridden by the options (unchanged without them)."""
    _check_robot_options(robot_period, robot_delay)
    if robot_period is None and robot_delay is None:
        return plant
    return plant.with_robot(... if robot_period is None else robot_period, robot_delay)


def _robot_options():
    return (typer.Option(None, "--robot-period", metavar="S", help="Robot command period [s] (default: the "
                         "plant's robot interface; none declared: every controller sample)."),
            typer.Option(None, "--robot-delay", metavar="S", help="Robot command latency [s] (default: the "
                         "plant's robot interface; none declared: 0)."))

def _contact_options():
    return (typer.Option(None, "--contact-states", metavar="LIST",
                         help="Contact states the design must hold in: a comma list of free, contact (the "
                              "nominal alone: the paper's one model), all (default: free air, soft, the "
                              "environment map's range, nominal, wall, stiff) and multiples of the nominal "
                              "k_env; every design is certified in all of them either way."),
            typer.Option(None, "--min-disk-margin", metavar="ALPHA",
                         help="Require this balanced disk margin at every loop in every contact state "
                              "(exit 3 when no design meets it; default: warn below 0.4)."))


def _warn_states(warnings) -> None:
    """The certificate's warnings, on stderr (docs/tuning.md section 10)."""
    for w in warnings:
        typer.echo(f"mmtool: warning: {w}", err=True)


@app.command("tune")
@handled
def tune_cmd(
    plant_file: Path = typer.Argument(..., metavar="PLANT.json", help="Plant JSON (mmtool identify MANIFEST --json)."),
    arch: str = typer.Option(..., "--arch", help="Architecture: unified | lf | rb."),
    axis: str = typer.Option("x", "--axis", help="Axis to tune (x, y, z, ...) or 'all'."),
    method: str = typer.Option("hinf", "--method", help="hinf (weight loop) | manual (the paper's lf recipe)."),
    scaling: str = typer.Option("B", "--scaling", help="Reference scaling: A (F_ref = F_norm = 20 N) | "
                                "B (F_ref = 1 N, F_norm = 20 N)."),
    physical_signs: bool = typer.Option(False, "--physical-signs", help="Bound every gain >= 0 "
                                        "(default: free signs)."),
    abscissa: float = typer.Option(-0.05, "--abscissa", help="Stability margin: closed-loop spectral "
                                   "abscissa <= this [1/s] (< 0)."),
    robust: bool = typer.Option(False, "--robust", help="One controller for all macro_variants x "
                                "flexure_variants of the axis."),
    wco_x_hz: Optional[float] = typer.Option(None, "--wco-x", help="Fix w_co,x [Hz] (default: tied to w_co,F)."),
    k_hf_f: Optional[float] = typer.Option(None, "--k-hf-f", help="High-frequency gain K_hf,F of the force "
                                           "weight (default: the paper's 10; scaling A needs < 1, e.g. 0.5)."),
    export_rate: Optional[float] = typer.Option(None, "--export-rate", metavar="HZ",
                                                help="Add the blocks discretized at this rate (Tustin)."),
    starts: int = typer.Option(8, "--starts", help="Multistart size of the H-infinity solves."),
    tol: float = typer.Option(0.01, "--tol", help="Relative width at which the w_co,F bisection stops."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random starts."),
    robot_period: Optional[float] = _robot_options()[0],
    robot_delay: Optional[float] = _robot_options()[1],
    min_delay_margin: Optional[float] = typer.Option(None, "--min-delay-margin", metavar="S",
                                                     help="Delay margin the macro loop must keep on the sampled "
                                                          "loop [s] (default: one robot period; the micro loop: "
                                                          "one controller period)."),
    contact_states: Optional[str] = _contact_options()[0],
    min_disk_margin: Optional[float] = _contact_options()[1],
    jobs: int = typer.Option(0, "--jobs", "-j", help="Worker processes for the starts of each H-infinity "
                             "solve (0: one per CPU); the result does not depend on it."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result as JSON here."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat", help=_MAT_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Tune the force controller of one architecture (fixed-structure H-infinity or the manual lf recipe)."""
    import math

    from .architectures.registry import get as get_arch
    from .contract import load_plant, write_tune
    from .errors import OptionError
    from .tuning.tune import METHODS, tune

    units = get_arch(arch).units
    if method not in METHODS:
        raise OptionError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if scaling not in ("A", "B"):
        raise OptionError(f"--scaling: must be A or B, got {scaling!r}")
    if export_rate is not None and not (math.isfinite(export_rate) and export_rate > 0):
        raise OptionError(f"--export-rate: must be a sample rate > 0 Hz, got {export_rate:g}")
    if starts < 1:
        raise OptionError(f"--starts: need at least 1 start, got {starts}")
    if jobs < 0:
        raise OptionError(f"--jobs: give a number of worker processes >= 1, or 0 for one per CPU; got {jobs}")
    if not 0 < tol < 1:
        raise OptionError(f"--tol: must lie in (0, 1), got {tol:g}; e.g. 0.01")
    for o in (json_out, mat_out):  # every output writable before the computation
        _check_mat(o)
    plant = _plant_warnings(load_plant(plant_file), plant_file)
    overridden = robot_period is not None or robot_delay is not None
    plant = _robot_override(plant, robot_period, robot_delay)
    axes = list(plant.axes) if axis == "all" else [axis]
    for a in axes:
        plant.axis(a)
    results = {}
    with progress_renderer(True if quiet else None) as progress:
        for a in axes:
            results[a] = tune(plant, arch=arch, axis=a, method=method, scaling=scaling,
                              physical_signs=physical_signs, abscissa=abscissa, robust=robust,
                              wco_x_hz=wco_x_hz, export_rate_hz=export_rate, starts=starts,
                              rel_tol=tol, seed=seed, K_hf_F=k_hf_f, min_delay_margin=min_delay_margin,
                              robot=plant.axis(a).robot if overridden else None, robot_source=ROBOT_SOURCE,
                              contact_states=contact_states, min_disk_margin=min_disk_margin,
                              jobs=jobs, progress=progress)
    with _lock_outputs("mmtool tune", json_out, mat_out):
        if json_out is not None:
            write_tune(json_out, results, arch=arch, method=method, all_axes=axis == "all")
        if mat_out is not None:
            from .contract import tune_document

            _write_mat(mat_out, tune_document(results, arch=arch, method=method, all_axes=axis == "all"))
    for a, r in results.items():
        d = r.to_dict()
        wco = (f"{r.wco_F_hz:.4g} Hz" if r.wco_F_hz is not None else
               f"{r.weights.F.wco_hz:g} Hz (the design meets the weights at no w_co,F)")
        echo(f"{arch} ({r.method}), axis {a}: bandwidth {r.bandwidth_hz:.4g} Hz (resonance peak "
             f"{d['peak_db']:.2f} dB), gamma {r.gamma:.4g} at w_co,F = {wco}, "
             f"{'stable' if r.stable else 'UNSTABLE'}, {r.seconds:.1f} s")
        if r.certificate is not None:
            echo(f"  contact states: {r.certificate.summary()}; tuned for {', '.join(r.tuned_states)}, "
                 f"synthesis on {', '.join(r.synthesis_states)}")
        for k, v in r.gains.items():
            sign = r.signs.get(k, "")
            unit = "[-]" if units[k] == "-" else units[k]
            echo(f"  {k:9s} = {v:.6g} {unit}" + (f"  ({sign})" if sign else ""))
        echo(f"  binding: {', '.join(d['binding'])}; channel norms: "
             + ", ".join(f"{k} {v:.3g}" for k, v in d["channel_norms"].items())
             + f"; F_ref = {r.weights.F_ref:g} N, F_norm = {r.weights.F_norm:g} N (scaling {r.weights.scaling})")
        if r.margins is not None:
            req = r.min_delay_margin
            need = ("; required delay margin: none, tuned without the interface" if req is None else
                    "; required delay margin " + ", ".join(f"{k} {req[k] * 1e3:g} ms" for k in r.margins.loops))
            echo(f"  margins on the sampled loop ({'stable' if r.margins.stable else 'UNSTABLE'}{need}):")
            for loop, m in r.margins.loops.items():
                echo(f"    {loop:5s}: gain {m.gain_db:.3g} dB, phase {m.phase_deg:.3g} deg, delay "
                     f"{m.delay_s * 1e3:.3g} ms, disk alpha {m.disk_alpha:.3g} "
                     f"(+-{m.disk_gain_db:.3g} dB, +-{m.disk_phase_deg:.3g} deg)")
        for note in r.notes:
            echo(f"  note: {note}")
        if r.robust:
            for row in r.robust:
                echo(f"  {row['label']}: gamma {row['gamma']:.4g}, bandwidth {row['bandwidth_hz']:.4g} Hz, "
                     f"{'stable' if row['stable'] else 'UNSTABLE'}")
    _warn_states([w for r in results.values() for w in r.warnings])
    if json_out is not None:
        echo(f"wrote {json_out}")


@app.command("export")
@handled
def export_cmd(
    tune_file: Path = typer.Argument(..., metavar="TUNE.json", help="mmtool tune --json result (one axis or "
                                     "--axis all) or a gains file {arch, gains}."),
    rate: float = typer.Option(..., "--rate", metavar="HZ", help="Controller sample rate [Hz] of the real-time target."),
    out: Path = typer.Option(..., "--out", "-o", metavar="PATH", help="Output file (c: PATH.h and PATH.c)."),
    fmt: Optional[str] = typer.Option(None, "--format", metavar="json|csv|mat|c",
                                      help="Output format (default: from the --out suffix)."),
    axis: Optional[str] = typer.Option(None, "--axis", help="Export this axis only (default: every axis of the file)."),
    mat_out: Optional[Path] = typer.Option(None, "--mat", metavar="OUT.mat", help="Also write the export JSON's "
                                           "content as a MATLAB .mat file here."),
) -> None:
    """Discretize the tuned controller of every block (Tustin, from rest) for a real-time target."""
    from .errors import OptionError
    from .export.controller import FORMATS, export_controller, write_export

    if fmt is None:
        suffix = out.suffix.lower().lstrip(".")
        fmt = "c" if suffix == "h" else suffix
        if fmt not in FORMATS:
            raise OptionError(f"--format: not given and --out {out} has no known suffix; give --format "
                              f"{'|'.join(FORMATS)} or an --out ending in .json, .csv, .mat or .c")
    elif fmt not in FORMATS:
        raise OptionError(f"--format {fmt!r}: unknown; use one of {', '.join(FORMATS)}")
    ex = export_controller(tune_file, rate, axis=axis)
    for o in (out, mat_out):  # an unwritable --mat must not leave the main output written
        _check_mat(o)
    lock = _lock_outputs("mmtool export", out, out if fmt == "c" else None, mat_out)  # c: PATH.h and PATH.c
    with lock:
        files = write_export(ex, out, fmt)
        _write_mat(mat_out, ex.to_dict(), quiet=True)
    blocks = sum(len(c.blocks) for c in ex.axes.values())
    echo(f"{ex.arch}: {blocks} blocks, {'axis' if len(ex.axes) == 1 else 'axes'} {', '.join(ex.axes)}, "
         f"at {ex.rate_hz:g} Hz (Tustin; every block starts from rest)")
    for a, c in ex.axes.items():
        for b in c.blocks:
            echo(f"  {a} {b.name}: {b.input} -> {b.output}, order {len(b.a) - 1}")
    for w in ex.warnings:
        warning_line(f"{tune_file}: {w}")
    echo("wrote " + " and ".join(str(f) for f in files))
    if mat_out is not None:
        echo(f"wrote {mat_out}")


@app.command("hinfstruct")
@handled
def hinfstruct_cmd(
    problems: Path = typer.Argument(..., help="Problems file (JSON, format of sof_compleib.json)."),
    problem: str = typer.Option(..., "--problem", help="Name of the problem in the file."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the result as JSON here."),
    starts: int = typer.Option(0, "--starts", help="Number of starts (first from K = 0, the others random); "
                               "0: from the problem's size (12 for small problems, else 8)."),
    restarts: int = typer.Option(-1, "--restarts", help="Rounds of restarts while the starts disagree "
                                 "(-1: from the problem's size, at most 2; 0: none)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random starts."),
    abscissa_max: float = typer.Option(-1e-3, "--abscissa-max",
                                       help="Required closed-loop spectral abscissa [1/s] (< 0)."),
    max_iter: int = typer.Option(1000, "--max-iter", help="BFGS iterations per start."),
    jobs: int = typer.Option(0, "--jobs", "-j", help="Worker processes for the starts (0: one per CPU); "
                             "the result does not depend on it."),
) -> None:
    """Static output feedback H-infinity synthesis u = K y for one problem of a COMPleib-style file."""
    from .errors import OptionError
    from .io import read_json, write_json
    from .tuning.compleib import load_sof_problems
    from .tuning.hinfstruct import hinfstruct

    if starts < 0:
        raise OptionError(f"--starts={starts}: need at least 1 start, or 0 to choose from the problem")
    if restarts < -1:
        raise OptionError(f"--restarts={restarts}: give a number of rounds >= 0, or -1 to choose from the problem")
    if max_iter < 1:
        raise OptionError(f"--max-iter={max_iter}: need at least 1 iteration")
    if jobs < 0:
        raise OptionError(f"--jobs={jobs}: give a number of worker processes >= 1, or 0 for one per CPU")
    if not abscissa_max < 0:
        raise OptionError(f"--abscissa-max={abscissa_max}: the stability margin must be negative, e.g. -1e-3")
    probs = load_sof_problems(read_json(problems, "problems file"), source=str(problems))
    if problem not in probs:
        raise OptionError(f"--problem {problem!r}: not in {problems}; available: {', '.join(probs)}")
    pr = probs[problem]
    ctrl = pr.controller()
    with progress_renderer() as progress:
        r = hinfstruct(pr.plant(), ctrl, starts=starts, seed=seed, abscissa_max=abscissa_max,
                       max_iter=max_iter, jobs=jobs, restarts=restarts, progress=progress)
    K = ctrl.placements[0][0].matrix(r.values)
    out = {"problem": problem, "gamma": r.gamma, "gamma_ab13dd": r.gamma_ab13dd, "certified": r.certified,
           "K": K.tolist(), "stable": r.stable,
           "seconds": r.seconds, "published": dict(pr.published), "abscissa": r.abscissa,
           "abscissa_max": abscissa_max, "margin_met": r.margin_met, "peak_hz": r.peak_hz,
           "starts": len(r.starts), "seed": seed, "start_gammas": list(r.starts), "message": r.message,
           "method": "nonsmooth BFGS on the exact norm (SLICOT ab13dd, certified by the Hamiltonian), "
                     "casadi derivatives"}
    if json_out is not None:
        write_json(json_out, out)
    pub = ", ".join(f"{k} {v:g}" for k, v in pr.published.items() if isinstance(v, (int, float)))
    echo(f"{problem}: gamma = {r.gamma:.6g} ({'stable' if r.stable else 'UNSTABLE'}, abscissa "
         f"{r.abscissa:.3g} 1/s), {r.seconds:.2f} s, {len(r.starts)} starts" + (f"; published: {pub}" if pub else ""))
    if json_out is not None:
        echo(f"wrote {json_out}")


# ---- experiments and report ----------------------------------------------------------


_EXPERIMENT_KINDS = ("bandwidth", "collision", "trajectory", "peg-in-hole", "gear", "board", "free-air-hold",
                     "free-air-step", "all")


def _fmt_cell(v: Any, unit: str) -> str:
    if v is None:
        return "-"
    if unit == "m":
        return f"{v:.3g}"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def _free_air_line(fa: Any) -> str:
    """One line per architecture of a free-air result: per axis the end stop (when first reached
    in some run), and for the step the time into the band or why not (first run)."""
    parts = []
    for a, r in fa.axes.items():
        stop = [x.t_end_stop for x in r.runs if x.t_end_stop is not None]
        p = f"{a}: |xp| <= {max(x.max_xp for x in r.runs) * 1e3:.3g} mm, " + (
            f"end stop in {len(stop)} of {len(r.runs)} runs (first at {min(stop):.3g} s)" if stop else "no end stop")
        if fa.experiment == "free-air-step":
            x0 = r.runs[0]
            p += f", in band after {x0.t_band:.3g} s" if x0.t_band is not None else f", never in band: {x0.reason}"
        div = [x.t_diverged for x in r.runs if x.t_diverged is not None]
        if div:
            p += f", diverged in {len(div)} runs (first at {min(div):.3g} s)"
        parts.append(p)
    return f"{fa.experiment} {fa.arch}: " + "; ".join(parts)


@app.command("experiment")
@handled
def experiment_cmd(
    kind: str = typer.Argument(..., help="bandwidth | collision | trajectory | peg-in-hole | gear | board | "
                               "free-air-hold | free-air-step | all."),
    plant_file: Path = typer.Argument(..., metavar="PLANT.json", help="Plant JSON (the emulated axes)."),
    gains_files: list[Path] = typer.Argument(..., metavar="GAINS.json...",
                                             help="One tune JSON per architecture (mmtool tune --json)."),
    json_out: Path = typer.Option(..., "--json", help="Write every result and the comparison table here."),
    csv_out: Optional[Path] = typer.Option(None, "--csv", help="Write the comparison table as CSV here "
                                           "(default for 'all': the --json path with suffix .csv)."),
    axis: str = typer.Option("x", "--axis", help="Axis of bandwidth/collision/trajectory (the assembly tasks "
                             "peg-in-hole, gear, board use x, y and z; free-air-hold and free-air-step run on "
                             "this axis and every other one with gains)."),
    seed: int = typer.Option(0, "--seed", help="First noise seed; repetition i uses seed + i."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Repetitions of every experiment (default: the "
                                       "paper's: collision 10, trajectory 5, peg-in-hole 10, gear 3, board 3, "
                                       "bandwidth 3; free-air-hold and free-air-step 3)."),
    friction: Optional[float] = typer.Option(None, "--friction", metavar="MU",
                                             help="Coulomb friction coefficient tool/part of the assembly tasks "
                                                  "(default 0.3)."),
    quick: bool = typer.Option(False, "--quick", help="Shortened runs (smoke test, not the paper's settings)."),
    robot_period: Optional[float] = _robot_options()[0],
    robot_delay: Optional[float] = _robot_options()[1],
    macro_v_max: Optional[float] = typer.Option(None, "--macro-v-max", metavar="M_PER_S",
                                                help="Clip the robot's velocity command [m/s] (default: none)."),
    spiral_speed: Optional[float] = typer.Option(None, "--spiral-speed", metavar="M_PER_S",
                                                 help="Path speed of the assembly search spiral [m/s] (default 0.005)."),
    spiral_pitch: Optional[float] = typer.Option(None, "--spiral-pitch", metavar="M",
                                                 help="Distance between the spiral's turns [m] (default 0.0005)."),
    pose_radius: Optional[float] = typer.Option(None, "--pose-radius", metavar="M",
                                                help="The part's opening lies uniformly in a disc of this radius "
                                                     "around the search's start [m] (default 0.0015)."),
    payload: float = typer.Option(0.0, "--payload", metavar="KG", help="Mass added to every axis's passive "
                                  "side [kg] (default 0: the plant's)."),
    noise_scale: float = typer.Option(1.0, "--noise-scale", metavar="X", help="Factor on every sensor noise "
                                      "(default 1: 0.05 N force, 1 um position)."),
    k_env_factor: float = typer.Option(1.0, "--k-env-factor", metavar="X", help="Factor on every axis's "
                                       "contact stiffness k_env (default 1)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Run the paper's closed-loop experiments on the emulator and build the comparison table."""
    from dataclasses import replace

    from .contract import load_plant, read_gains, write_experiments
    from .emulator.experiments.common import DEFAULT_CONFIG
    from .emulator.experiments.runner import EXPERIMENTS, run_experiments
    from .errors import OptionError, PlantError
    from .io import atomic_write_text

    if kind not in _EXPERIMENT_KINDS:
        raise OptionError(f"experiment {kind!r} unknown; use one of {', '.join(_EXPERIMENT_KINDS)}")
    if runs is not None and runs < 1:
        raise OptionError(f"--runs {runs}: need at least 1 repetition")
    if seed < 0:
        raise OptionError(f"--seed {seed}: must be >= 0")
    kinds = EXPERIMENTS if kind == "all" else (kind,)
    from .emulator.experiments.assembly import DEFAULT_SPIRAL
    from .emulator.variation import check_range, with_k_env_factor, with_noise_scale, with_payload

    if csv_out is None and kind == "all":
        csv_out = json_out.with_suffix(".csv")
    for o in (json_out, csv_out):  # both writable before either is written (and before the runs)
        _check_mat(o)
    spiral = None
    if spiral_speed is not None or spiral_pitch is not None:
        spiral = replace(DEFAULT_SPIRAL,
                         speed=DEFAULT_SPIRAL.speed if spiral_speed is None
                         else check_range("spiral_speed", spiral_speed, option="--spiral-speed"),
                         pitch=DEFAULT_SPIRAL.pitch if spiral_pitch is None
                         else check_range("spiral_pitch", spiral_pitch, option="--spiral-pitch"))
    if pose_radius is not None:
        check_range("pose_radius", pose_radius, option="--pose-radius")
    check_range("payload", payload, option="--payload")
    check_range("noise_scale", noise_scale, option="--noise-scale")
    check_range("k_env_factor", k_env_factor, option="--k-env-factor")
    config = with_noise_scale(replace(DEFAULT_CONFIG,
                                      macro_v_max=DEFAULT_CONFIG.macro_v_max if macro_v_max is None else macro_v_max),
                              noise_scale)
    plant = _robot_override(_plant_warnings(load_plant(plant_file), plant_file), robot_period, robot_delay)
    if axis not in plant.axes:  # the plant lacks it: a plant error (exit 1), as in tune
        raise PlantError(f"{plant_file}: axis {axis!r} (--axis) not in the plant (have: {', '.join(plant.axes)}); "
                         f"choose one of them or add the axis to the plant")
    plant = with_k_env_factor(with_payload(plant, payload), k_env_factor)
    plants = {a: plant.axis(a) for a in plant.axes}
    gains: dict[str, dict[str, dict[str, float]]] = {}
    for f in gains_files:
        gf = read_gains(f)
        if gf.arch in gains:
            raise OptionError(f"{f}: a second gains file for {gf.arch!r}; give one file per architecture")
        gains[gf.arch] = gf.for_axes(list(plants))  # hand-written gains without an axis: every axis
    with progress_renderer(True if quiet else None) as progress:
        out = run_experiments(plants, gains, kinds=kinds, axis=axis, runs=runs, seed=seed, quick=quick,
                              config=config, friction=friction, spiral=spiral, pose_radius=pose_radius,
                              progress=progress)
    table = out["table"]
    with _lock_outputs("mmtool experiment", json_out, csv_out):
        write_experiments(json_out, experiment=kind, plant=plant_file, axis=axis, seed=seed, runs=runs, quick=quick,
                          config=config, gains_files=gains_files, results=out["results"], table=table,
                          variations={k: v for k, v in (("payload", payload), ("k_env_factor", k_env_factor))
                                      if v != (0.0 if k == "payload" else 1.0)})
        if csv_out is not None:
            atomic_write_text(csv_out, table.to_csv())
    from .architectures.paper import PAPER_NAMES

    done = set(out["results"])
    echo(f"{'experiment':18s} {'metric':28s} {'unified':>9s} {'lf':>9s} {'rb':>9s}   {'vs lf':>7s} {'vs rb':>7s}"
         f"   paper: unified / lf / rb")
    for r in table.rows:
        if r.experiment not in done:
            continue
        v = [_fmt_cell(r.values.get(a), r.unit) for a in PAPER_NAMES]
        im = [("-" if r.improvement.get(o) is None else f"{r.improvement[o]:.0f} %") for o in PAPER_NAMES[1:]]
        pp = " / ".join(_fmt_cell(r.paper.get(a), r.unit) for a in PAPER_NAMES)
        echo(f"{r.experiment:18s} {r.label + ' [' + r.unit + ']':28s} {v[0]:>9s} {v[1]:>9s} {v[2]:>9s}   "
             f"{im[0]:>7s} {im[1]:>7s}   {pp}")
    for kind_fa in ("free-air-hold", "free-air-step"):
        for arch, fa in out["results"].get(kind_fa, {}).items():
            echo(_free_air_line(fa))
    for arch, b in out["results"].get("bandwidth", {}).items():
        fr = b.frf_cutoff_hz.mean
        echo(f"bandwidth {arch}: model order {b.order[0]}/{b.order[1]} (first run), -3 dB "
             f"{_fmt_cell(b.cutoff_hz.mean, 'Hz')} Hz; H1 FRF -3 dB {_fmt_cell(fr, 'Hz')} Hz")
    echo(f"wrote {json_out}" + (f" and {csv_out}" if csv_out is not None else ""))


@app.command("report")
@handled
def report_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Output PDF."),
    plant_file: Optional[Path] = typer.Option(None, "--plant", metavar="PLANT.json",
                                              help="Plant JSON (default: the plant in --identify)."),
    identify_file: Optional[Path] = typer.Option(None, "--identify", metavar="RESULTS.json",
                                                 help="mmtool identify MANIFEST.toml --report-json RESULTS.json."),
    tune_files: Optional[list[Path]] = typer.Option(None, "--tune", metavar="TUNE.json",
                                                    help="mmtool tune --json output; repeat per architecture."),
    experiments_file: Optional[Path] = typer.Option(None, "--experiments", metavar="EXPERIMENTS.json",
                                                    help="mmtool experiment ... --json output."),
    title: str = typer.Option("mmtool report", "--title", help="Title of the report."),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Processes that build the pages (0: one per CPU; the "
                                                      "PDF is the same; pays only with a core to spare)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Assemble one PDF with every figure and table of the given results (missing parts are listed)."""
    from .errors import OptionError
    from .reports.pdf import build_report, load_report_inputs

    if out.suffix.lower() != ".pdf":
        raise OptionError(f"--out {out}: the report is a PDF; give a path ending in .pdf")
    if jobs < 0:
        raise OptionError(f"--jobs {jobs}: give 0 (one per CPU) or a number of processes >= 1")
    if plant_file is None and identify_file is None and not tune_files and experiments_file is None:
        raise OptionError("nothing to report: give at least one of --identify RESULTS.json, --plant PLANT.json, "
                          "--tune TUNE.json, --experiments EXPERIMENTS.json")
    inp = load_report_inputs(plant=plant_file, identify=identify_file, tunes=tune_files or (),
                             experiments=experiments_file)
    if plant_file is not None and inp["plant"] is not None:  # its implausible values, as tune and experiment
        _plant_warnings(inp["plant"], plant_file)
    with progress_renderer(True if quiet else None) as progress:
        r = build_report(out, plant=inp["plant"], identify=inp["identify"], tunes=inp["tunes"],
                         experiments=inp["experiments"], sources=inp["sources"], title=title, progress=progress,
                         jobs=jobs)
    echo(f"wrote {out}: {r.pages} pages, {r.n_bytes / 1e6:.2f} MB")
    for m in r.missing:
        echo(f"  not provided: {m}")


# ---- studies ------------------------------------------------------------------------

@app.command("study")
@handled
def study_cmd(
    study_file: Path = typer.Argument(..., metavar="STUDY.toml", help="Study file (docs/experiments.md, "
                                      "'Studies'; shipped ones in data/default/studies/)."),
    out: Path = typer.Option(..., "--out", help="Output folder: results.parquet, results.csv, summary.json, "
                             "report.pdf, chunks/ (and failures.csv)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help="A running dask "
                                            "scheduler, e.g. tcp://HOST:8786 (default: a local cluster)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Workers of the local cluster (default 0: one "
                                       "per CPU), one thread each; the results do not depend on it."),
    resume: bool = typer.Option(False, "--resume", help="Go on from the chunk files in --out (same study files, "
                                "same mmtool version)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Sweeps and Monte Carlo of emulated experiments on a dask cluster, with summaries and a report."""
    from .errors import EXIT_NUMERICAL
    from .study.execute import StudyInterrupted, require_extra, run_study
    from .study.spec import read_study

    require_extra()
    study = read_study(study_file)

    def started(s) -> None:
        def fmt(x: float) -> str:
            return f"{x:.0f} s" if x < 120 else f"{x / 60:.1f} min"

        rng = fmt(s.high_s) if abs(s.high_s - s.low_s) < 0.05 * max(s.high_s, 1e-9) else \
            f"{fmt(s.low_s)} to {fmt(s.high_s)}"
        resumed = f", {s.n_done} done already" if s.n_done else ""
        from .emulator.experiments.assembly import TASKS

        why = " (the high end: every assembly run to its time limit)" if set(study.kinds) & set(TASKS) else ""
        typer.echo(f"study {study.name}: {s.n_tasks} tasks ({s.points}){resumed}; on {s.scheduler}; "
                   f"estimate {rng}{why}", err=True)

    try:
        with progress_renderer(True if quiet else None) as progress:
            res = run_study(study, out, scheduler=scheduler, jobs=jobs, resume=resume, progress=progress,
                            on_start=started)
    except StudyInterrupted as e:
        error_line(str(e))
        raise typer.Exit(EXIT_INTERRUPTED) from None
    from .reports.study_pages import build_study_report

    rep = build_study_report(out / "report.pdf", res.summary, out / "results.parquet")
    echo(f"study {study.name}: {res.n_rows} of {res.n_tasks} runs in {res.seconds:.1f} s on {res.n_workers} "
         f"worker(s){f' ({res.resumed} resumed)' if res.resumed else ''}")
    for line in _study_lines(res.summary):
        echo(line)
    echo(f"wrote {', '.join(str(p) for p in res.files.values())}, {rep}")
    if res.failures:
        for f in res.failures[:20]:
            error_line(f.line())
        more = f" (the first 20 above)" if len(res.failures) > 20 else ""
        error_line(f"{len(res.failures)} task(s) failed{more}; every one is in {out / 'failures.csv'} with its "
                   f"parameters")
        raise typer.Exit(EXIT_NUMERICAL)


def _study_lines(summary) -> list[str]:
    """Success with its Wilson interval per experiment and architecture, pooled over the points."""
    from collections import defaultdict

    pooled: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    for p in summary.get("points", []):
        if "successes" in p:
            pooled[(p["experiment"], p["arch"])][0] += p["successes"]
            pooled[(p["experiment"], p["arch"])][1] += p["n"]
    if not pooled:
        return []
    from .study.stats import wilson

    out = ["success over all points (95 % Wilson interval):"]
    for (k, a), (s, n) in sorted(pooled.items()):
        w = wilson(s, n)
        out.append(f"  {k:12s} {a:8s} {s:5d} of {n:5d}  {100 * w.estimate:5.1f} % [{100 * w.low:.1f}, {100 * w.high:.1f}]")
    return out


@app.command("run")
@handled
def run_cmd(
    manifest: Path = typer.Argument(..., metavar="MANIFEST.toml", help="Manifest of the recordings "
                                    "(e.g. data/default/manifest.toml)."),
    out: Path = typer.Option(..., "--out", help="Output folder: plant.json, identify.json, tune_<arch>.json, "
                             "experiments.json, comparison.csv, report.pdf."),
    quick: bool = typer.Option(False, "--quick", help="Reduced settings (smoke test; not the paper's settings)."),
    jobs: int = typer.Option(0, "--jobs", "-j", help="Parallel processes (default 0: one per CPU): the "
                             "identification, the tunes, and each architecture's experiments once it is tuned; "
                             "1: one after the other (same results)."),
    axis: str = typer.Option("x", "--axis", help="Axis tuned and used by bandwidth/collision/trajectory."),
    lf_method: str = typer.Option("manual", "--lf-method", help="manual (the paper's recipe) | hinf."),
    no_experiments: bool = typer.Option(False, "--no-experiments", help="Identify, tune and report only."),
    runs: Optional[int] = typer.Option(None, "--runs", help="Repetitions of every experiment (default: the paper's)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the tuner's starts and the experiments' noise."),
    robot_period: Optional[float] = _robot_options()[0],
    robot_delay: Optional[float] = _robot_options()[1],
    contact_states: Optional[str] = _contact_options()[0],
    min_disk_margin: Optional[float] = _contact_options()[1],
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output on stderr."),
) -> None:
    """Identify -> tune (unified, lf, rb) -> experiments -> report, in one command."""
    from .pipeline import run_pipeline

    _check_robot_options(robot_period, robot_delay)
    with progress_renderer(True if quiet else None) as progress:
        r = run_pipeline(manifest, out, quick=quick, jobs=jobs, axis=axis, seed=seed, lf_method=lf_method,
                         experiments=() if no_experiments else None, runs=runs, robot_period=robot_period,
                         robot_delay=robot_delay, contact_states=contact_states,
                         min_disk_margin=min_disk_margin, progress=progress)
    bw = ", ".join(f"{a} {v:.3g} Hz" for a, v in r.bandwidth_hz.items())
    echo(f"tuned bandwidth (axis {axis}, linear model): {bw}")
    if r.experiment_cutoff_hz:
        echo("emulated bandwidth experiment: " + ", ".join(
            f"{a} {'-' if v is None else f'{v:.3g} Hz'}" for a, v in r.experiment_cutoff_hz.items()))
    for n in r.notes:
        echo(f"  note: {n}")
    _warn_states(r.warnings)
    echo(f"wrote {len(r.files)} files to {r.out_dir} ({', '.join(r.files)}); report {r.pages} pages; "
         + ", ".join(f"{k} {v:.1f} s" for k, v in r.seconds.items()))


def _is_click_error(e: BaseException) -> bool:
    """True for the command-line parser's own errors (typer vendors click privately)."""
    return any(c.__name__ == "ClickException" for c in type(e).__mro__)


def main() -> None:
    """Console-script entry point (called by :func:`mmtool.__main__.main`).

    Its first statement installs the interrupt handlers (:mod:`mmtool.processes`; again, when
    run as ``python -m mmtool.cli``).  The parser's own usage errors (unknown option, missing
    argument, bad value) become one line on stderr like every other error, with their exit
    status (2 for usage).
    """
    from .processes import command_finished, exit_interrupted, install_interrupt_handlers, interrupt_reported

    install_interrupt_handlers()
    try:
        status = app(prog_name="mmtool", standalone_mode=False)
        if status == EXIT_INTERRUPTED and not interrupt_reported(False):
            raise KeyboardInterrupt  # typer's silent exit 130 for a Ctrl-C while it parsed
    except (typer.Abort, KeyboardInterrupt):  # Ctrl-C while the parser ran (or prompted)
        error_line("interrupted; nothing was written")
        interrupt_reported()
        exit_interrupted(EXIT_INTERRUPTED)
    except Exception as e:
        if not _is_click_error(e):
            raise
        if type(e).__name__ == "NoArgsIsHelpError":  # `mmtool` or a group without a command
            typer.echo(e.format_message(), err=True)
            sys.exit(e.exit_code)
        ctx = getattr(e, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else ""
        hint = f"; see '{ctx.command_path} --help'" if ctx is not None else ""
        error_line(f"{where}{e.format_message().rstrip('.')}{hint}")
        sys.exit(e.exit_code)
    finally:
        command_finished()
    if status == EXIT_INTERRUPTED:
        exit_interrupted(EXIT_INTERRUPTED)  # not sys.exit: processes.exit_interrupted says why
    sys.exit(status if isinstance(status, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
