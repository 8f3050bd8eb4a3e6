"""Files in and out: recorded data (CSV, CSV.gz, MAT), atomic writes, JSON.

Loading (:func:`load_signals`, :func:`load_table`) validates and refuses; it never
repairs silently.  The one explicit repair, linear resampling of a non-uniform
time column, happens only on request (``resample=True``) and is recorded in the
result (:attr:`Signals.resampled`, :attr:`Signals.note`).

Every output is written to a temporary file in the destination folder and then
renamed over the destination, so an existing output is never left half-written,
whatever interrupts the write.

The JSON documents mmtool writes and reads (plant, identify, tune, gains, experiments)
are in :mod:`mmtool.contract`.
"""

from __future__ import annotations

import difflib
import gzip
import json
import math
import os
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import DataError, OptionError

__all__ = ["atomic_write_bytes", "atomic_write_text", "write_json", "read_json", "to_jsonable",
           "LOCK_NAME", "folder_lock", "check_writable",
           "Signals", "load_signals", "load_table", "DATA_SUFFIXES",
           "MAX_DT_DEVIATION", "write_table"]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise DataError(f"{path}: folder {folder} does not exist; create it or choose another output path")
    if not folder.is_dir():
        raise DataError(f"{path}: {folder} is a file, not a folder; choose another output path")
    if path.is_dir():
        raise DataError(f"{path}: is a folder; give the output a file name, e.g. {path / 'out'}")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise DataError(f"{path}: cannot write in {folder} ({e.strerror or e}); choose a writable "
                        f"output folder") from None
    try:
        # mkstemp creates the file 0600; give the output the mode an ordinary write would
        # (the existing file's mode, else 0666 less the umask).
        try:
            mode = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(e, OSError):  # disk full, quota, permissions: not a bug, and the old file is intact
            raise DataError(f"{path}: writing failed ({e.strerror or e}); the previous file, if any, is "
                            f"intact; free space or choose another output path") from None
        raise
    return path


#: The lock file of an output folder (:func:`folder_lock`); it exists only while a command holds it.
LOCK_NAME = ".mmtool.lock"


class folder_lock:
    """Context manager: this process writes a set of files into ``folder``; another mmtool
    process that tries the same meanwhile gets a :class:`DataError` naming the folder and the
    holder's command, host and PID.

    The lock is ``flock`` on ``folder/.mmtool.lock`` (:data:`LOCK_NAME`), which holds the
    holder's ``{"command", "host", "pid", "since"}``: the kernel releases it when the process
    ends however it ends (a crash or ``kill -9`` leaves no stuck lock, at most the file, which
    the next command takes over), and the file is removed on release.  Re-entrant within a
    process (a nested lock of the same folder is a no-op).  Where ``fcntl`` is missing (not
    POSIX) there is no lock.

    Parameters
    ----------
    folder : path-like
        The folder (it must exist, unless ``create``).
    command : str
        What holds it, for the other process's message (e.g. ``"mmtool run"``).
    create : bool
        Create a missing folder first (removed again on release if it is still empty).  A path that is a file is left alone,
        without a lock, for the caller's own error.
    """

    _held: dict[str, int] = {}  # real path -> nesting depth, in this process

    def __init__(self, folder: str | os.PathLike, command: str = "mmtool", *, create: bool = False):
        self.folder, self.command, self.fd, self.key, self.create = Path(folder), command, None, "", create
        self.created = False

    def __enter__(self) -> "folder_lock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        if self.create and not self.folder.exists():
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                self.created = True
            except OSError as e:
                raise DataError(f"{self.folder}: cannot create the folder ({e.strerror or e}); choose a "
                                f"writable output folder") from None
        if not self.folder.is_dir():
            return self
        self.key = os.path.realpath(self.folder)
        if self._held.get(self.key):
            self._held[self.key] += 1
            return self
        path = os.path.join(self.key, LOCK_NAME)
        for _ in range(20):  # the holder may remove the file between our open and our flock
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as e:
                raise DataError(f"{self.folder}: cannot create the lock file {LOCK_NAME} ({e.strerror or e}); "
                                f"choose a writable output folder") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = self._holder(fd)
                os.close(fd)
                raise DataError(f"{self.folder}: another mmtool process is writing into this folder ({holder}); "
                                f"wait for it to end or choose another output folder") from None
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # we locked a file its holder had just removed: take the new one
        else:  # pragma: no cover - 20 holders in a row
            raise DataError(f"{self.folder}: the lock file {LOCK_NAME} keeps changing; another mmtool process "
                            f"is writing into this folder")
        import datetime
        import socket

        info = {"command": self.command, "host": socket.gethostname(), "pid": os.getpid(),
                "since": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}
        os.ftruncate(fd, 0)
        os.write(fd, (json.dumps(info) + "\n").encode())
        from .processes import parent_only

        parent_only(fd)  # a forked worker must not keep the lock after this process ends
        self.fd = fd
        self._held[self.key] = 1
        return self

    @staticmethod
    def _holder(fd: int) -> str:
        import time

        for _ in range(10):  # the holder writes its line right after taking the lock
            try:
                os.lseek(fd, 0, 0)
                info = json.loads(os.read(fd, 4096).decode() or "null")
            except (OSError, ValueError):
                info = None
            if isinstance(info, dict):
                return (f"{info.get('command', 'mmtool')} on host {info.get('host', '?')}, PID {info.get('pid', '?')}, "
                        f"since {info.get('since', '?')}")
            time.sleep(0.02)
        return "host and PID not known yet"

    def __exit__(self, *exc) -> bool:
        if not self.key:
            return False
        self._held[self.key] -= 1
        if self._held[self.key] or self.fd is None:
            return False
        del self._held[self.key]
        try:  # removed while still locked: a process that opened it meanwhile retries (__enter__)
            os.unlink(os.path.join(self.key, LOCK_NAME))
        except OSError:
            pass
        from .processes import parent_only

        parent_only(self.fd, keep=False)
        os.close(self.fd)
        self.fd = None
        if self.created:  # made by this lock and left empty (e.g. an option refused): not left behind
            try:
                os.rmdir(self.key)
            except OSError:
                pass
        return False


def check_writable(path: str | os.PathLike) -> None:
    """Refuse an output that cannot be written (missing folder, a folder, no permission) before
    anything is written; :class:`~mmtool.errors.DataError` naming the file and the fix."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise DataError(f"{path}: folder {folder} does not exist; create it or choose another output path")
    if path.is_dir():
        raise DataError(f"{path}: is a folder; give the output a file name")
    if not os.access(folder, os.W_OK):
        raise DataError(f"{path}: cannot write in {folder} (permission denied); choose a writable output folder")
    import tempfile

    try:  # what the atomic write will do first (root passes os.access where the file system refuses)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise DataError(f"{path}: cannot write in {folder} ({e.strerror or e}); choose a writable output "
                        f"folder") from None
    os.close(fd)
    os.unlink(tmp)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, dataclasses with ``to_dict`` and non-finite floats for JSON.

    Non-finite floats become ``null`` (JSON has no NaN); callers that must keep
    them should say so in the value's documentation.
    """
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return to_jsonable(obj.to_dict())
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps_json(obj: Any) -> str:
    """``obj`` as JSON text: objects and lists of containers indented by 2, a list of scalars
    (a curve, a trace, a coefficient vector) on one line; keys in insertion order."""

    def dump(v: Any, ind: str) -> str:
        inner = ind + "  "
        if isinstance(v, dict):
            if not v:
                return "{}"
            items = (f"{inner}{json.dumps(k)}: {dump(x, inner)}" for k, x in v.items())
            return "{\n" + ",\n".join(items) + "\n" + ind + "}"
        if isinstance(v, list):
            if all(not isinstance(x, (dict, list)) for x in v):
                return "[" + ", ".join(json.dumps(x) for x in v) + "]"
            return "[\n" + ",\n".join(inner + dump(x, inner) for x in v) + "\n" + ind + "]"
        return json.dumps(v)

    return dump(to_jsonable(obj), "") + "\n"


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as JSON (:func:`dumps_json`) atomically (deterministic: keys in insertion order)."""
    return atomic_write_text(path, dumps_json(obj))


def read_json(path: str | os.PathLike, what: str = "JSON file") -> Any:
    """Read a JSON file with one-line errors for a missing or malformed file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: {what} not found; check the path")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise DataError(f"{path}: not UTF-8 text (byte {e.start}); give a JSON {what}") from None
    if not text.strip():
        raise DataError(f"{path}: {what} is empty; give a JSON file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}; "
                        f"fix the file") from None


# --------------------------------------------------------------------------- recorded data

#: File types :func:`load_signals` reads (by suffix).
DATA_SUFFIXES = (".csv", ".csv.gz", ".mat")

#: Largest relative deviation of the sample period from its median that still counts as
#: uniform sampling (1 %: the jitter of a real-time target's clock and the rounding of time
#: stamps printed with 9 significant digits, e.g. 1e-6 s at t = 1000 s for dt = 1 ms, stay
#: well inside; a dropped or repeated sample, 100 %, does not).  Beyond it, loading refuses
#: unless ``resample=True``.
MAX_DT_DEVIATION = 1e-2


@dataclass(frozen=True)
class Signals:
    """Uniformly sampled signals of one recording (returned by :func:`load_signals`).

    Attributes
    ----------
    path : str
        The file the signals come from.
    t : ndarray, shape (N,)
        Time [s].  From the time column (or ``arange(N) / rate_hz``); after resampling,
        the uniform grid ``t[0] + k dt``.
    dt : float
        Sample period [s]: ``(t[-1] - t[0]) / (N - 1)`` of the (possibly resampled) time.
    columns : mapping str -> ndarray, shape (N,)
        The requested columns (read-only float64 arrays), in the order requested.
    resampled : bool
        True if the samples were linearly interpolated onto a uniform grid (``resample=True``).
    dt_deviation : float
        Largest relative deviation of the recorded sample period from its median
        (0 when the time comes from ``rate_hz``).
    n_recorded : int
        Number of samples in the file (differs from ``len(t)`` after resampling).
    note : str
        What was done to the data, one line ("" when nothing was done).
    """

    path: str
    t: np.ndarray
    dt: float
    columns: Mapping[str, np.ndarray]
    resampled: bool = False
    dt_deviation: float = 0.0
    n_recorded: int = 0
    note: str = ""

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.shape[0])

    @property
    def rate_hz(self) -> float:
        """Sample rate 1/dt [Hz]."""
        return 1.0 / self.dt

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise DataError(f"{self.path}: column {name!r} was not loaded (loaded: "
                            f"{', '.join(self.columns)}); request it in columns=") from None

    def to_dict(self) -> dict[str, Any]:
        """Metadata (no samples): path, columns, N, dt, rate, resampling."""
        return {"path": self.path, "columns": list(self.columns), "n_samples": self.n_samples,
                "dt": self.dt, "rate_hz": self.rate_hz, "resampled": self.resampled,
                "dt_deviation": self.dt_deviation, "n_recorded": self.n_recorded, "note": self.note}


def _suffix(path: Path) -> str:
    name = path.name.lower()
    for suf in (".csv.gz", ".csv", ".mat"):
        if name.endswith(suf):
            return suf
    return "".join(path.suffixes[-2:]) or "(none)"


def _check_file(path: Path) -> str:
    if not path.exists():
        hint = ""
        if path.parent.is_dir():
            close = difflib.get_close_matches(path.name, [p.name for p in path.parent.iterdir()], n=1)
            if close:
                hint = f" (did you mean {close[0]}?)"
        raise DataError(f"{path}: file not found{hint}; check the path")
    if not path.is_file():
        raise DataError(f"{path}: not a file; give a .csv, .csv.gz or .mat data file")
    suf = _suffix(path)
    if suf not in DATA_SUFFIXES:
        raise DataError(f"{path}: unsupported file type {suf!r}; give a .csv (header row of column "
                        f"names), .csv.gz or MATLAB v5 .mat file")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: file is empty (0 bytes); give a recording with a header row and data")
    return suf


def _list_rows(rows: np.ndarray, what: str, limit: int = 5) -> str:
    """``"lines 3, 7, 9 (and 12 more)"`` for 1-based positions ``rows``."""
    shown = ", ".join(str(int(r)) for r in rows[:limit])
    more = f" (and {len(rows) - limit} more)" if len(rows) > limit else ""
    return f"{what}{'s' if len(rows) > 1 else ''} {shown}{more}"


# ---- CSV ----

def _csv_header(path: Path, suf: str) -> list[str]:
    import pandas as pd

    try:
        head = pd.read_csv(path, nrows=1, header=None, dtype=str, keep_default_na=False,
                           compression="gzip" if suf == ".csv.gz" else None, encoding="utf-8-sig")
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file is empty (no header row); give a recording with a header "
                        f"row of column names and data") from None
    except pd.errors.ParserError as e:  # e.g. an unterminated quote in the header
        msg = str(e).replace("Error tokenizing data. C error: ", "").strip()
        raise DataError(f"{path}: malformed CSV header: {msg}; the first line must be the "
                        f"comma-separated column names: fix the file") from None
    except (EOFError, gzip.BadGzipFile, zlib.error, OSError) as e:
        raise DataError(f"{path}: not a readable gzip file ({e}); the file is truncated or not "
                        f"gzip-compressed, rewrite it or rename it to .csv") from None
    except UnicodeDecodeError as e:
        raise DataError(f"{path}: not UTF-8 text (byte {e.start}); give a text CSV file") from None
    names = [str(c).strip() for c in head.iloc[0]]
    broken = [i + 1 for i, n in enumerate(names) if "\n" in n or "\r" in n]
    if broken:
        raise DataError(f"{path}: header column {broken[0]} contains a line break (an unterminated quote "
                        f"'\"'?); the first line must be the comma-separated column names: fix the header")
    if names and names[0].startswith(("#", "%")):
        raise DataError(f"{path}: the first line is a comment ({names[0][:40]!r}); the first line must "
                        f"be the header row of column names: remove the comment lines")
    if len(names) == 1:
        only = names[0]
        for sep, label in ((";", "semicolon"), ("\t", "tab"), (" ", "space")):
            if sep in only.strip():
                raise DataError(
                    f"{path}: the header {only!r} is one column containing {label}s: the file looks "
                    f"{label}-separated{' (perhaps with decimal commas)' if sep == ';' else ''}; mmtool "
                    f"reads comma-separated files with '.' as decimal point: convert it, e.g. "
                    f"pandas.read_csv(f, sep={sep!r}, decimal=',').to_csv(out, index=False)")
    numeric = 0
    for n in names:
        try:
            float(n)
            numeric += 1
        except ValueError:
            pass
    if numeric == len(names):
        raise DataError(f"{path}: the first row ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''}) "
                        f"is numbers, not column names; add a header row of column names, e.g. "
                        f"'{','.join(f'c{i}' for i in range(len(names)))}'")
    empty = [i + 1 for i, n in enumerate(names) if not n]
    if empty:
        raise DataError(f"{path}: header column {empty[0]} has no name (a trailing or doubled comma?); "
                        f"give every column a name")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"{path}: duplicate column name(s) {', '.join(map(repr, dup))} in the header; "
                        f"make every column name unique")
    return names


def _csv_columns(path: Path, suf: str, names: list[str], wanted: Sequence[str]) -> dict[str, np.ndarray]:
    """Read columns ``wanted`` (validated names) as float64, refusing non-numeric cells."""
    import pandas as pd

    keep = set(wanted)
    try:
        df = pd.read_csv(path, usecols=None if keep >= set(names) else (lambda c: str(c).strip() in keep),
                         compression="gzip" if suf == ".csv.gz" else None, encoding="utf-8-sig",
                         engine="c")
    except pd.errors.ParserError as e:
        msg = str(e).replace("Error tokenizing data. C error: ", "").strip()
        raise DataError(f"{path}: malformed CSV: {msg} (the header has {len(names)} columns); a "
                        f"row with more fields often means decimal commas (1,5 instead of 1.5) or a "
                        f"stray separator: fix the file") from None
    except (EOFError, gzip.BadGzipFile, zlib.error) as e:
        raise DataError(f"{path}: gzip data is truncated or corrupt ({e}); rewrite the file") from None
    except UnicodeDecodeError as e:
        raise DataError(f"{path}: not UTF-8 text (byte {e.start}); give a text CSV file") from None
    df.columns = [str(c).strip() for c in df.columns]
    if len(df) == 0:
        raise DataError(f"{path}: the file has a header ({', '.join(names)}) but no data rows; "
                        f"give a recording with data")
    out: dict[str, np.ndarray] = {}
    for name in wanted:
        col = df[name]
        if pd.api.types.is_bool_dtype(col.dtype) or not pd.api.types.is_numeric_dtype(col.dtype):
            num = pd.to_numeric(col, errors="coerce")
            bad = np.flatnonzero((num.isna() & col.notna()).to_numpy())
            if bad.size == 0:  # e.g. booleans
                bad = np.arange(len(col))
            sample = str(col.iloc[int(bad[0])])
            hint = ""
            try:
                float(sample.replace(",", "."))
                hint = " (a decimal comma? use '.' as decimal point)" if "," in sample else ""
            except ValueError:
                if bad.size == 1 and bad[0] == 0:
                    hint = " (a units row under the header? remove it)"
            raise DataError(f"{path}: column {name!r} has non-numeric cells at "
                            f"{_list_rows(bad + 2, 'line')} (first: {sample!r}{hint}); "
                            f"every cell must be a number: fix the file")
        out[name] = np.ascontiguousarray(col.to_numpy(dtype=np.float64))
    return out


# ---- MAT ----

def _mat_variables(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Vectors of a MATLAB file and a description of the variables that are not columns."""
    import scipy.io

    try:
        raw = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=True)
    except NotImplementedError:
        raise DataError(f"{path}: MATLAB v7.3 (HDF5) files are not supported; save it as v7 or v6 "
                        f"(save(f, ..., '-v7'))") from None
    except Exception as e:  # scipy raises ValueError/TypeError/OSError... for damaged files
        raise DataError(f"{path}: not a readable MATLAB v5 .mat file ({type(e).__name__}: "
                        f"{str(e).splitlines()[0] if str(e) else 'truncated'}); the file is "
                        f"truncated or not a .mat file: rewrite it") from None
    vectors: dict[str, np.ndarray] = {}
    others: dict[str, str] = {}
    for name, v in raw.items():
        if name.startswith("__"):
            continue
        if not isinstance(v, np.ndarray) or v.dtype.kind not in "biuf":
            kind = getattr(getattr(v, "dtype", None), "kind", "")
            others[name] = {"U": "a char array", "S": "a char array", "O": "a cell/struct",
                            "V": "a struct", "c": "complex"}.get(kind, "not numeric")
            continue
        if v.size == 1:
            others[name] = "a scalar"
            continue
        if v.ndim == 2 and 1 in v.shape or v.ndim == 1:
            vectors[name] = np.ascontiguousarray(v.ravel(), dtype=np.float64)
        else:
            others[name] = f"a {'x'.join(map(str, v.shape))} array"
    return vectors, others


def _mat_columns(path: Path, wanted: Sequence[str] | None) -> dict[str, np.ndarray]:
    vectors, others = _mat_variables(path)
    if not vectors and not others:
        raise DataError(f"{path}: the .mat file holds no variables; give a recording")
    if wanted is None:
        wanted = list(vectors)
        if not wanted:
            raise DataError(f"{path}: no vector variables (have: "
                            f"{', '.join(f'{k} ({v})' for k, v in others.items())}); save each "
                            f"signal as a numeric vector")
    for name in wanted:
        if name not in vectors:
            if name in others:
                raise DataError(f"{path}: variable {name!r} is {others[name]}, not a signal "
                                f"vector; signals are numeric vectors (columns: "
                                f"{', '.join(vectors) or 'none'})")
            raise _unknown_column(path, name, list(vectors), "variable")
    lengths = {name: vectors[name].shape[0] for name in wanted}
    if len(set(lengths.values())) > 1:
        raise DataError(f"{path}: the vectors have different lengths "
                        f"({', '.join(f'{k}: {n}' for k, n in lengths.items())}); signals of one "
                        f"recording must have one length")
    return {name: vectors[name] for name in wanted}


# ---- shared validation ----

def _unknown_column(path: Path, name: str, available: Sequence[str], what: str = "column") -> DataError:
    close = difflib.get_close_matches(name, available, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return DataError(f"{path}: {what} {name!r} not found{hint}; available {what}s: "
                     f"{', '.join(available) or 'none'}")


def _read_columns(path: Path, suf: str, wanted: Sequence[str] | None) -> tuple[dict[str, np.ndarray], str]:
    """Columns ``wanted`` (all when None) as float64 arrays + the word for a row position."""
    if suf == ".mat":
        return _mat_columns(path, wanted), "sample"
    names = _csv_header(path, suf)
    if wanted is None:
        wanted = names
    for name in wanted:
        if name not in names:
            raise _unknown_column(path, name, names)
    return _csv_columns(path, suf, names, wanted), "line"


def _position(idx: np.ndarray, unit: str) -> np.ndarray:
    """1-based position in the file: CSV line (header = line 1) or .mat sample."""
    return idx + (2 if unit == "line" else 1)


def _check_finite(path: Path, cols: Mapping[str, np.ndarray], unit: str) -> None:
    for name, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            kinds = sorted({"NaN/empty" if np.isnan(v[i]) else "inf" for i in bad[:50]})
            raise DataError(f"{path}: column {name!r} has {'/'.join(kinds)} values at "
                            f"{_list_rows(_position(bad, unit), unit)} ({bad.size} in all); "
                            f"mmtool does not fill gaps: cut the recording or fix those samples")


def load_table(path: str | os.PathLike, *, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Read the numeric columns of a data file (all of them, or ``columns``), without a time base.

    Parameters
    ----------
    path : str or path-like
        ``.csv`` (header row of column names, comma-separated, '.' decimal point),
        ``.csv.gz`` or MATLAB v5 ``.mat`` (numeric vectors are columns; scalars and
        matrices are not).
    columns : sequence of str, optional
        Only these columns (in this order); the others are not read or validated.

    Returns
    -------
    dict of str -> ndarray
        Column name -> float64 samples, in file order, all of one length, all finite.

    Raises
    ------
    DataError
        Missing, empty, truncated or malformed file, unknown column (the available ones are
        listed), non-numeric cells, NaN/inf values (with their line or sample numbers), vectors
        of different lengths.
    """
    path = Path(path)
    if isinstance(columns, str):
        columns = [columns]
    for c in columns or ():
        if not isinstance(c, str) or not c:
            raise OptionError(f"load_table: column names must be non-empty strings, got {c!r}; "
                              f"give the names of the header row (or .mat variables)")
    suf = _check_file(path)
    cols, unit = _read_columns(path, suf, None if columns is None else list(dict.fromkeys(columns)))
    _check_finite(path, cols, unit)
    return cols


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def load_signals(path: str | os.PathLike, *, columns: Sequence[str], time: str | None = None,
                 rate_hz: float | None = None, resample: bool = False, min_samples: int = 20,
                 max_dt_deviation: float = MAX_DT_DEVIATION) -> Signals:
    """Load uniformly sampled signals from a recording, validated.

    Parameters
    ----------
    path : str or path-like
        ``.csv`` / ``.csv.gz`` (header row) or MATLAB v5 ``.mat`` file.
    columns : sequence of str
        Names of the columns (variables) to load.
    time : str, optional
        Name of the time column [s].  Exactly one of ``time`` and ``rate_hz`` must be given.
    rate_hz : float, optional
        Sample rate [Hz]; the time is then ``arange(N) / rate_hz``.
    resample : bool, default False
        If the time column is not uniformly sampled, interpolate every column linearly onto
        the uniform grid of the median sample period (recorded in the result) instead of
        refusing.
    min_samples : int, default 20
        Fewest samples accepted.
    max_dt_deviation : float, default :data:`MAX_DT_DEVIATION`
        Largest relative deviation ``max |dt_i - median(dt)| / median(dt)`` accepted as uniform.

    Returns
    -------
    Signals

    Raises
    ------
    OptionError
        Both or neither of ``time`` / ``rate_hz``, a bad ``rate_hz``, no columns.
    DataError
        Missing/empty/truncated file, unknown column (the available ones are listed),
        non-numeric cells, NaN/inf (line numbers), time not strictly increasing, non-uniform
        sampling (without ``resample``), fewer than ``min_samples`` samples.
    """
    path = Path(path)
    if isinstance(columns, str):
        columns = [columns]
    columns = list(columns)
    if not columns:
        raise OptionError("load_signals: columns is empty; name at least one column to load")
    for c in columns + ([] if time is None else [time]):
        if not isinstance(c, str) or not c:
            raise OptionError(f"load_signals: column names must be non-empty strings, got {c!r}; "
                              f"give the names of the header row (or .mat variables)")
    if (time is None) == (rate_hz is None):
        raise OptionError(f"{path}: give exactly one of the time column (--time COL) and the sample "
                          f"rate (--rate HZ); got {'both' if time is not None else 'neither'}")
    if rate_hz is not None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or \
                not math.isfinite(rate_hz) or rate_hz <= 0 or not math.isfinite(1.0 / rate_hz):
            raise OptionError(f"rate_hz (--rate): must be a positive sample rate in Hz, got {rate_hz!r}")
    if isinstance(max_dt_deviation, bool) or not isinstance(max_dt_deviation, (int, float)) or \
            not (math.isfinite(max_dt_deviation) and max_dt_deviation >= 0):
        raise OptionError(f"max_dt_deviation: must be >= 0, got {max_dt_deviation!r}")
    suf = _check_file(path)
    wanted = list(dict.fromkeys(([time] if time is not None else []) + columns))
    cols, unit = _read_columns(path, suf, wanted)
    _check_finite(path, cols, unit)
    n = next(iter(cols.values())).shape[0]
    if n < max(min_samples, 2):
        raise DataError(f"{path}: only {n} samples, at least {max(min_samples, 2)} are needed; "
                        f"give a longer recording")
    note = ""
    deviation = 0.0
    resampled = False
    if time is None:
        t = np.arange(n, dtype=np.float64) / float(rate_hz)
        dt = 1.0 / float(rate_hz)
        data = {c: cols[c] for c in columns}
    else:
        t = cols[time]
        d = np.diff(t)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = int(bad[0])
            raise DataError(f"{path}: time column {time!r} is not strictly increasing at "
                            f"{unit} {int(_position(np.array([i + 1]), unit)[0])} "
                            f"({t[i]:.9g} s -> {t[i + 1]:.9g} s, {bad.size} such step"
                            f"{'s' if bad.size > 1 else ''}); sort the recording or remove "
                            f"repeated time stamps")
        dt_med = float(np.median(d))
        dev = np.abs(d - dt_med) / dt_med
        worst = int(np.argmax(dev))
        deviation = float(dev[worst])
        data = {c: cols[c] for c in columns}
        if deviation > max_dt_deviation:
            where = (f"{unit}s {int(_position(np.array([worst]), unit)[0])}-"
                     f"{int(_position(np.array([worst + 1]), unit)[0])}")
            if not resample:
                raise DataError(
                    f"{path}: time column {time!r} is not uniformly sampled: the sample period "
                    f"deviates from its median {dt_med:.6g} s by up to {100 * deviation:.3g} % "
                    f"({where}: {d[worst]:.6g} s; tolerance {100 * max_dt_deviation:.3g} %); "
                    f"pass resample=True (CLI --resample) to interpolate linearly onto a uniform "
                    f"grid, or fix the recording")
            span = float((t[-1] - t[0]) / dt_med)
            if not span <= 2.0 * n:  # also catches an overflow to inf
                gap = int(np.argmax(d))
                raise DataError(
                    f"{path}: resampling time column {time!r} onto dt = {dt_med:.6g} s would make "
                    f"{span:.3g} samples out of {n} recorded (more than twice: the largest gap, "
                    f"{d[gap]:.6g} s at {unit}s {int(_position(np.array([gap]), unit)[0])}-"
                    f"{int(_position(np.array([gap + 1]), unit)[0])}, would be filled by interpolation); "
                    f"cut the recording at the gap or fix its time stamps")
            n_new = int(math.floor(span * (1 + 1e-12))) + 1
            if n_new < max(min_samples, 2):
                raise DataError(f"{path}: only {n_new} samples after resampling, at least "
                                f"{max(min_samples, 2)} are needed; give a longer recording")
            t_new = t[0] + dt_med * np.arange(n_new)
            data = {c: np.interp(t_new, t, v) for c, v in data.items()}
            note = (f"resampled linearly from {n} non-uniform samples (dt deviated by up to "
                    f"{100 * deviation:.3g} % from its median) onto {n_new} samples at dt = "
                    f"{dt_med:.6g} s")
            t, dt, resampled = t_new, dt_med, True
        else:
            dt = float((t[-1] - t[0]) / (n - 1))
    return Signals(path=str(path), t=_frozen(t), dt=float(dt),
                   columns=MappingProxyType({c: _frozen(v) for c, v in data.items()}),
                   resampled=resampled, dt_deviation=deviation, n_recorded=int(n), note=note)


def write_table(path: str | os.PathLike, columns: Mapping[str, np.ndarray]) -> Path:
    """Write columns as a CSV (``.csv``) or gzip CSV (``.csv.gz``) file atomically.

    Floats are written with round-trip precision (what :func:`load_signals` reads back is
    bit-identical); the gzip header carries no time stamp, so the output is deterministic.
    """
    import pandas as pd

    path = Path(path)
    suf = _suffix(path)
    if suf not in (".csv", ".csv.gz"):
        raise DataError(f"{path}: cannot write a {suf!r} file; name the output .csv or .csv.gz")
    lengths = {k: np.shape(v)[0] for k, v in columns.items()}
    if len(set(lengths.values())) > 1:
        raise DataError(f"{path}: columns of different lengths {lengths}; cannot write one table")
    text = pd.DataFrame({k: np.asarray(v) for k, v in columns.items()}).to_csv(index=False, lineterminator="\n")
    data = text.encode("utf-8")
    if suf == ".csv.gz":
        data = gzip.compress(data, compresslevel=6, mtime=0)
    return atomic_write_bytes(path, data)
