"""Running a study on dask.distributed (``mmtool study``; ``docs/experiments.md``, "Studies").

The tasks (:mod:`.task`) go to the workers in batches; every finished batch is written at once
as a chunk file ``DIR/chunks/chunk-NNNNNNNN.parquet`` (its first task) (atomically), so an interrupted study keeps
what was finished and ``--resume`` goes on from it after checking that the study (its file and
the files it names) and mmtool's version are the same.  A failing task is recorded with its
parameters and does not stop the others.  At the end the chunks become the tidy table
``results.parquet`` and ``results.csv`` (one row per run, ordered by task), ``summary.json``
(:mod:`.summary`) and, if any failed, ``failures.csv``.

dask, distributed and pyarrow are the ``study`` extra (``pip install mmtool[study]``).
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..errors import DataError, MMToolError, OptionError
from ..io import atomic_write_bytes, atomic_write_text, dumps_json
from ..progress import Progress, report
from .spec import PARAMETERS, Study, Task
from .task import Context, metric_columns, nan_row, run_task, tune_gains

__all__ = ["StudyStart", "Failure", "StudyOutcome", "StudyInterrupted", "require_extra", "check_versions",
           "prepare_context", "run_tasks_locally", "run_study", "read_table", "STATE_FILE"]

STATE_FILE = "study_state.json"
_EXTRA = ("dask", "distributed", "pyarrow")
#: One BLAS, OpenMP and numba thread per worker process.
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "NUMBA_NUM_THREADS": "1"}


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: the finished chunks are on disk (``str()`` says where)."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class StudyStart:
    """What a study is about to do: ``n_tasks`` in all, ``n_done`` already in chunk files
    (``--resume``), ``n_calibration`` run here to calibrate the estimate, ``n_workers``, the time
    estimate ``[low_s, high_s]`` of the rest [s]."""

    n_tasks: int
    n_done: int
    n_calibration: int
    n_workers: int
    low_s: float
    high_s: float
    points: str
    scheduler: str


@dataclass(frozen=True)
class Failure:
    """A task that raised: its parameters and the one-line message."""

    task: int
    point: int
    rep: int
    arch: str
    experiment: str
    seed: int
    params: Mapping[str, Any]
    message: str

    def line(self) -> str:
        ps = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.params.items())
        return (f"task {self.task} ({self.experiment} {self.arch}, point {self.point}"
                f"{' ' + ps if ps else ''}, repetition {self.rep}, seed {self.seed}): {self.message}")


@dataclass(frozen=True)
class StudyOutcome:
    """A finished study: the files written, the rows, the failures, the wall time [s]."""

    out: Path
    n_tasks: int
    n_rows: int
    failures: tuple[Failure, ...]
    files: Mapping[str, Path]
    seconds: float
    n_workers: int
    resumed: int = 0
    summary: Mapping[str, Any] = field(default_factory=dict)
    #: Wall time from submitting the batches to the last result [s] (no cluster start, no calibration)
    task_seconds: float = 0.0


def require_extra() -> None:
    """An OptionError in one line if dask, distributed or pyarrow is missing."""
    import importlib.util

    missing = [m for m in _EXTRA if importlib.util.find_spec(m) is None]
    if missing:
        raise OptionError(f"mmtool study needs {', '.join(missing)} (the study extra): "
                          f"pip install 'mmtool[study]'")


def check_versions(versions: Mapping[str, str], mine: str) -> None:
    """Refuse, in one line, workers whose mmtool version differs from ``mine``."""
    bad = {w: v for w, v in versions.items() if v != mine}
    if bad:
        w, v = next(iter(sorted(bad.items())))
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise OptionError(f"worker {w} runs mmtool {v}, this mmtool is {mine}{more}; install mmtool {mine} "
                          f"on every worker of the cluster")


def _worker_version() -> str:
    from .. import __version__

    return __version__


# ---------------------------------------------------------------------- context

def _identify_doc(path: Path, progress: Progress | None) -> Mapping[str, Any]:
    if path.suffix.lower() == ".toml":
        from ..io import to_jsonable
        from ..sysid.manifest import identify_manifest

        return to_jsonable(identify_manifest(path, progress=progress).to_dict())
    from ..contract import read_identify_results

    return read_identify_results(path)


def prepare_context(study: Study, *, progress: Progress | None = None) -> tuple[Context, dict[str, tuple]]:
    """The shared context of ``study`` (plant, gains read from files, draw model) and the
    architectures still to tune ``{arch: (plant, axes)}`` (no gains file, gains fixed)."""
    from .. import __version__
    from ..contract import load_plant, read_gains
    from ..emulator.assembly.emulator3 import AXES
    from ..emulator.experiments.assembly import TASKS
    from ..models import Plant
    from .draws import draw_model

    dm = None
    if study.monte_carlo is not None:
        doc = _identify_doc(study.monte_carlo.identify, progress)
        dm = draw_model(doc, study.monte_carlo.source, src=str(study.monte_carlo.identify))
        plant = Plant.from_dict(doc["plant"], source=f"{study.monte_carlo.identify}: plant")
    else:
        plant = load_plant(study.plant)
    axes = tuple(dict.fromkeys((AXES if any(k in TASKS for k in study.kinds) else ())
                               + ((study.axis,) if any(k not in TASKS for k in study.kinds) else ())))
    for a in axes:
        if a not in plant.axes:
            raise DataError(f"{study.path}: the plant has no axis {a!r} (have: {', '.join(plant.axes)})")
    retune = study.monte_carlo is not None and study.monte_carlo.gains == "retune"
    gains: dict[str, dict[str, dict[str, float]]] = {}
    todo: dict[str, tuple] = {}
    if not retune:
        for arch in study.architectures:
            if arch in study.gains:
                gf = read_gains(study.gains[arch])
                if gf.arch != arch:
                    raise DataError(f"{study.gains[arch]}: gains of {gf.arch!r}, named for {arch!r} in {study.path}")
                gains[arch] = gf.for_axes(list(plant.axes))
            else:
                todo[arch] = (plant, axes)
    ctx = Context(digest=study.digest, plant=plant, gains=gains, points=tuple(study.points()), fixed=dict(study.fixed),
                  seed=study.seed, axis=study.axis, quick=study.quick, timeout=study.timeout, draw_model=dm,
                  retune=retune, version=__version__)
    return ctx, todo


def _with_gains(ctx: Context, tuned: Mapping[str, Mapping[str, Mapping[str, float]]]) -> Context:
    from dataclasses import replace

    return replace(ctx, gains={**ctx.gains, **tuned})


# ---------------------------------------------------------------------- batches

def run_batch(ctx: Context, tasks: Sequence[Task]) -> dict[str, list]:
    """Run ``tasks`` one after the other: their rows, and a failure entry for each that raised."""
    rows, failed = [], []
    for t in tasks:
        try:
            rows.append(run_task(ctx, t))
        except MMToolError as e:
            failed.append((t, str(e)))
        except Exception as e:  # a bug in one task must not stop the study: reported with its parameters
            failed.append((t, f"internal error {type(e).__name__}: {e}"))
    return {"rows": rows, "failed": failed}


def run_tasks_locally(ctx: Context, tasks: Sequence[Task]) -> dict[str, list]:
    """The same tasks in a plain loop in this process (the benchmark's baseline)."""
    return run_batch(ctx, tasks)


def _failure(ctx: Context, t: Task, msg: str) -> Failure:
    from .spec import run_seed

    v = {**ctx.fixed, **ctx.points[t.point]}
    return Failure(task=t.task, point=t.point, rep=t.rep, arch=t.arch, experiment=t.kind,
                   seed=run_seed(ctx.seed, t.point, t.rep), params={k: v[k] for k in v if k in PARAMETERS or k == "draw"},
                   message=msg)


# ---------------------------------------------------------------------- table

_INT = ("task", "point", "rep", "seed", "draw")


def _frame(rows: Sequence[Mapping[str, Any]]):
    """The rows as a table with a fixed column order and dtypes."""
    import pandas as pd

    rows = [nan_row(r) for r in rows]
    cols = list(_INT[:3]) + ["seed", "arch", "experiment", "draw"]
    present = {k for r in rows for k in r}
    cols += [p for p in PARAMETERS if p in present]
    cols += [c for c in ("robot_period_snapped", "robot_delay_snapped") if c in present]
    cols += sorted(c for c in present if c.startswith("mc_"))
    cols += [m for m in metric_columns() if m in present]
    df = pd.DataFrame.from_records(rows, columns=cols)
    for c in _INT:
        df[c] = df[c].astype("int64")
    if "success" in df:
        df["success"] = df["success"].astype("boolean")
    if "parts_inserted" in df:
        df["parts_inserted"] = df["parts_inserted"].astype("Int64")
    for c in df.columns:
        if c not in _INT and c not in ("arch", "experiment", "success", "parts_inserted"):
            df[c] = df[c].astype("float64")
    return df.sort_values("task", kind="stable").reset_index(drop=True)


def _parquet_bytes(df) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def read_table(path: str | os.PathLike):
    """A study's ``results.parquet`` (or a chunk file) as a DataFrame."""
    import pandas as pd

    try:
        return pd.read_parquet(path)
    except FileNotFoundError:
        raise DataError(f"{path}: no such study table; run mmtool study first") from None
    except Exception as e:  # pyarrow's errors for a damaged file
        raise DataError(f"{path}: not a readable Parquet table ({type(e).__name__}: {e})") from None


def _read_chunks(chunks: Path) -> tuple[list[dict[str, Any]], set[int]]:
    rows: list[dict[str, Any]] = []
    for f in sorted(chunks.glob("chunk-*.parquet")):
        df = read_table(f)
        rows += [{k: v for k, v in r.items()} for r in df.to_dict("records")]
    return rows, {int(r["task"]) for r in rows}


def _state(study: Study) -> dict[str, Any]:
    from .. import __version__

    return {"study_file": str(study.path.resolve()), "digest": study.digest, "mmtool_version": __version__,
            "n_tasks": len(study.tasks())}


def _check_resume(out: Path, study: Study, resume: bool) -> None:
    st = out / STATE_FILE
    has = any((out / "chunks").glob("chunk-*.parquet"))
    if not resume:
        if has:
            raise OptionError(f"--out {out}: holds an earlier study's chunks; add --resume to go on from them, or "
                              f"give an empty folder")
        return
    if not st.exists():
        raise OptionError(f"--resume: {out} has no {STATE_FILE}; nothing to resume (run without --resume)")
    try:
        old = json.loads(st.read_text())
    except (OSError, ValueError) as e:
        raise DataError(f"{st}: not readable ({e}); run the study again in an empty folder") from None
    new = _state(study)
    if old.get("mmtool_version") != new["mmtool_version"]:
        raise OptionError(f"--resume: {out} was started by mmtool {old.get('mmtool_version')}, this is "
                          f"{new['mmtool_version']}; finish it with that version or start in an empty folder")
    if old.get("digest") != new["digest"]:
        raise OptionError(f"--resume: {study.path} (or a file it names) differs from the study {out} was started "
                          f"with ({old.get('study_file')}); resume with the same files or start in an empty folder")


# ---------------------------------------------------------------------- running

def _batches(tasks: Sequence[Task], n_workers: int, size: int | None) -> list[list[Task]]:
    if size is None:  # about 20 batches per worker, at most 200 tasks each
        size = max(1, min(200, math.ceil(len(tasks) / max(1, 20 * n_workers))))
    return [list(tasks[i:i + size]) for i in range(0, len(tasks), size)]


def _estimate(ctx: Context, study: Study, todo: Sequence[Task], calib: Mapping[tuple[str, str], float],
              n_workers: int) -> tuple[float, float]:
    """[low, high] wall time [s] of ``todo`` on ``n_workers``: the calibration run's time per task
    kind and architecture; high: every assembly run to its time limit at the same speed."""
    from ..emulator.experiments.assembly import TASKS

    lo = hi = 0.0
    for t in todo:
        sec, observed = calib.get((t.kind, t.arch), (0.0, 0.0))
        lo += sec
        if t.kind in TASKS and observed > 0:
            limit = (study.timeout or (20.0 if study.quick else 60.0)) * (2 if t.kind == "gear" else 1)
            hi += sec * max(1.0, limit / observed)
        else:
            hi += sec
    return lo / n_workers, hi / n_workers


def run_study(study: Study, out: str | os.PathLike, *, scheduler: str | None = None, jobs: int | None = None,
              resume: bool = False, batch_size: int | None = None, progress: Progress | None = None,
              on_start: Callable[[StudyStart], None] | None = None) -> StudyOutcome:
    """Run every task of ``study`` and write its outputs into the folder ``out``.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://HOST:8786``); default a LocalCluster.
    jobs : int, optional
        Worker processes of the LocalCluster (0 or None: one per CPU); one thread each.
    resume : bool
        Go on from the chunk files in ``out`` (same study files, same mmtool version).
    batch_size : int, optional
        Tasks per dask task (default: about 20 batches per worker, at most 200 tasks each);
        the results do not depend on it.
    progress : callable, optional
        ``progress("study tasks", done, total)``.
    on_start : callable, optional
        Called once with a :class:`StudyStart` before the tasks start.

    Raises
    ------
    StudyInterrupted
        Ctrl-C: the futures are cancelled, the finished chunks stay in ``out/chunks``.
    OptionError
        A worker with another mmtool version, ``out`` with an earlier study's chunks and no
        ``resume``, or a resume of a different study.
    """
    require_extra()
    from .. import __version__

    t_start = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DataError(f"--out {out}: is a file; give a folder for the study's outputs")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0):
        raise OptionError(f"--jobs {jobs!r}: give 0 (one worker per CPU) or a number of workers >= 1")
    if scheduler is not None and jobs:
        raise OptionError("--jobs sizes the local cluster; a --scheduler cluster has its own workers: drop --jobs")
    out.mkdir(parents=True, exist_ok=True)
    _check_resume(out, study, resume)
    chunks = out / "chunks"
    chunks.mkdir(exist_ok=True)
    atomic_write_text(out / STATE_FILE, dumps_json({**_state(study), "study": study.to_dict()}))
    ctx, to_tune = prepare_context(study, progress=progress)
    all_tasks = study.tasks()
    done_rows, done = _read_chunks(chunks) if resume else ([], set())
    n_resumed = len(done)

    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    n_workers = 0
    if scheduler is None:
        n_workers = jobs or (os.cpu_count() or 1)
        # dashboard on any free port: no clash with another cluster on the machine
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR, env=dict(_ONE_THREAD))
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as e:
            raise OptionError(f"--scheduler {scheduler}: cannot connect ({e}); start the scheduler "
                              f"(dask scheduler) or check the address") from None
    futures: list = []
    failures: list[Failure] = []
    try:
        versions = client.run(_worker_version)
        if not versions:
            raise OptionError(f"--scheduler {scheduler}: the cluster has no workers; start some (dask worker ...)")
        check_versions(versions, __version__)
        n_workers = n_workers or len(versions)
        if to_tune:  # the architectures without a gains file, tuned on the workers at once
            report(progress, "study: tune", 0, len(to_tune))
            tf = {a: client.submit(tune_gains, p, a, axes, pure=False) for a, (p, axes) in to_tune.items()}
            ctx = _with_gains(ctx, {a: f.result() for a, f in tf.items()})
            report(progress, "study: tune", len(to_tune), len(to_tune))
        todo = [t for t in all_tasks if t.task not in done]
        # calibration: the first task of each kind and architecture, run here (its rows count)
        calib: dict[tuple[str, str], tuple[float, float]] = {}
        calib_rows: list[dict[str, Any]] = []
        first: dict[tuple[str, str], Task] = {}
        for t in todo:
            first.setdefault((t.kind, t.arch), t)
        for key, t in first.items():
            try:  # twice, timing the second: the first loads the compiled kernels (and re-tunes, once per draw)
                run_task(ctx, t)
                t0 = time.perf_counter()
                row = run_task(ctx, t)
            except MMToolError:
                continue  # it fails again on the cluster and is reported there
            calib[key] = (time.perf_counter() - t0, float(row.get("observed_s") or 0.0))
            calib_rows.append(row)
        if calib_rows:
            first_task = min(int(r["task"]) for r in calib_rows)  # unique: a chunk's tasks were not done before
            atomic_write_bytes(chunks / f"chunk-c{first_task:08d}.parquet", _parquet_bytes(_frame(calib_rows)))
            done_rows += calib_rows
            done |= {int(r["task"]) for r in calib_rows}
        todo = [t for t in todo if t.task not in done]
        lo, hi = _estimate(ctx, study, todo, calib, n_workers)
        if on_start is not None:
            from .spec import describe_points

            on_start(StudyStart(n_tasks=len(all_tasks), n_done=n_resumed, n_calibration=len(calib_rows),
                                n_workers=n_workers, low_s=lo, high_s=hi, points=describe_points(study, ctx.points),
                                scheduler=scheduler or f"LocalCluster ({n_workers} workers x 1 thread)"))
        total = len(all_tasks)
        report(progress, "study tasks", len(done), total)
        t_tasks = time.perf_counter()
        [cfut] = client.scatter([ctx], broadcast=True)
        batches = _batches(todo, n_workers, batch_size)
        futures = [client.submit(run_batch, cfut, b, pure=False, key=f"mmtool-study-{study.digest[:12]}-{b[0].task}")
                   for b in batches]
        owner = {f.key: b for f, b in zip(futures, batches)}
        n = len(done)
        for fut in as_completed(futures):
            res = fut.result()
            b = owner[fut.key]
            if res["rows"]:
                # named by the batch's first task: unique across resumes (its tasks were not done before)
                atomic_write_bytes(chunks / f"chunk-{b[0].task:08d}.parquet", _parquet_bytes(_frame(res["rows"])))
                done_rows += res["rows"]
            failures += [_failure(ctx, t, m) for t, m in res["failed"]]
            n += len(b)
            report(progress, "study tasks", n, total)
        t_tasks = time.perf_counter() - t_tasks
    except KeyboardInterrupt:
        if futures:
            client.cancel(futures)
        nd = len(list(chunks.glob("chunk-*.parquet")))
        raise StudyInterrupted(f"interrupted; the {nd} finished chunk file(s) are in {chunks} (the study's "
                               f"exception to 'the interrupted output is not written'); add --resume to go on "
                               f"from them") from None
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return _finish(study, out, done_rows, failures, len(all_tasks), n_workers, n_resumed, t_start, t_tasks)


def _finish(study: Study, out: Path, rows: list[dict[str, Any]], failures: list[Failure], n_tasks: int,
            n_workers: int, n_resumed: int, t_start: float, t_tasks: float) -> StudyOutcome:
    from .summary import summarize

    df = _frame(rows)
    if df["task"].duplicated().any():  # a task in two chunks (a calibration row also in a batch): same row
        df = df.drop_duplicates("task").reset_index(drop=True)
    files = {"results.parquet": out / "results.parquet", "results.csv": out / "results.csv",
             "summary.json": out / "summary.json"}
    atomic_write_bytes(files["results.parquet"], _parquet_bytes(df))
    atomic_write_text(files["results.csv"], df.to_csv(index=False))
    summ = summarize(df) if len(df) else {}
    summ = {"study": study.to_dict(), "n_tasks": n_tasks, "n_rows": int(len(df)), "n_failed": len(failures), **summ}
    atomic_write_text(files["summary.json"], dumps_json(summ))
    fpath = out / "failures.csv"
    failures = sorted(failures, key=lambda f: f.task)
    if failures:
        import pandas as pd

        fr = pd.DataFrame([{**{k: v for k, v in asdict(f).items() if k != "params"}, **f.params} for f in failures])
        atomic_write_text(fpath, fr.to_csv(index=False))
        files["failures.csv"] = fpath
    elif fpath.exists():
        fpath.unlink()
    return StudyOutcome(out=out, n_tasks=n_tasks, n_rows=int(len(df)), failures=tuple(failures), files=files,
                        seconds=time.perf_counter() - t_start, n_workers=n_workers, resumed=n_resumed, summary=summ,
                        task_seconds=t_tasks)
