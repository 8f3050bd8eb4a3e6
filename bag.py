"""ROS 2 bags (rosbag2: MCAP and sqlite3 storage): message fields onto one time grid, and the writer.

The one home of the bag format in mmtool (``docs/contract.md``, "ROS 2 bags").  Reading and
writing use the pure-Python ``rosbags`` library (no ROS installation).

Reading (:func:`load_bag_signals`)
----------------------------------
A *field* names a number in a message by topic and path: ``/robot/cmd_vel.twist.linear.x``,
``/arcc/joint_states.velocity[0]`` (nested fields with ``.``, sequence or array elements with
``[i]``); a sum of fields, ``/robot/joint_states.position[0] + /arcc/joint_states.position[1]``,
adds them on the grid (e.g. the tool position = the robot's plus the passive side's).

Time base per topic: the message's ``header.stamp`` (``time_source="header"``, the default for
messages with a header) or the time the recorder received it (``"receive"``, the default for
messages without one).  A constant clock offset of a topic is corrected with
``time_offsets={"/topic": S}`` (``S`` seconds added to its stamps).  Stamps are kept as integer
nanoseconds until the common origin is subtracted, so 1.7e9 s epoch stamps lose no precision.

Every topic's stamps are checked: equal (duplicated) or decreasing (backward) stamps are errors
naming the topic and the time; a step longer than :data:`BAG_MAX_GAP` times the topic's median
period is a gap (an error: mmtool does not fill gaps); a step deviating from the median period
by more than :data:`BAG_MAX_JITTER` (50 %) is refused unless ``resample=True``.  Header stamps
of a real-time clock stay far inside; receive stamps on an ordinary computer often do not
(bunched deliveries), so receive-time bags usually need ``resample=True``.

The grid rule (always applied, stated in :attr:`BagSignals.note` and :attr:`BagSignals.grid`):
the grid is uniform, from the first to the last stamp of the grid topic with its mean period;
the grid topic is ``grid``, else the slowest of the fields' topics (among topics of one rate,
within 1 %, a command's, else the first field's: a command and a measurement at the robot period
on two clocks are put on the command's stamps, so the command is exact and only the measurement
is interpolated; a 1 kHz command and a 125 Hz measurement on the measurement's, so nothing is
interpolated up from 125 Hz); **commands** (``holds``) are
evaluated by zero-order hold (the latest message at or before each grid instant, as the robot
or drive takes it), **measurements** by linear interpolation between their stamps.  The grid
is cut to the span where every field is defined (a command holds for one of its periods after
its last message).  Without jitter and with one rate the grid instants are the stamps and the
values are the recorded ones, bit for bit.

Writing (:func:`write_bag`) is what ``mmtool emulate identification --format mcap`` uses.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .errors import DataError, OptionError
from .io import Signals

__all__ = ["BAG_MAX_JITTER", "BAG_MAX_GAP", "TIME_SOURCES", "FieldRef", "parse_field", "is_bag",
           "BagSignals", "load_bag_signals", "bag_topics", "BagStream", "write_bag", "typestore",
           "parse_time_offsets"]

#: Largest relative deviation of a topic's stamp step from its median period accepted without
#: ``resample=True`` (50 %: a real-time clock's jitter, even at the truncated 3 std of
#: ``--clock-jitter`` up to a twelfth of the period, stays inside; a dropped message, a 100 %
#: step, does not).  Separate from the CSV files' 1 % (:data:`mmtool.io.MAX_DT_DEVIATION`):
#: the bag's values are interpolated onto the grid at their stamps in any case.
BAG_MAX_JITTER = 0.5

#: A stamp step longer than this many median periods is a gap (refused even with resample).
BAG_MAX_GAP = 2.5

#: Values of ``time_source`` (``None``: the header stamp where a message has one).
TIME_SOURCES = ("header", "receive")

_NUMERIC = {"float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32",
            "uint64", "bool", "byte", "char", "octet"}
_TOPIC = re.compile(r"^/?[A-Za-z0-9_~{}/]+$")
_STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:  # pragma: no cover - rosbags is a dependency (pyproject)
        raise DataError("reading ROS 2 bags needs the 'rosbags' package; pip install rosbags") from None


# --------------------------------------------------------------------------- fields

@dataclass(frozen=True)
class FieldRef:
    """A field expression: a sum of ``(sign, topic, path)`` terms (``path`` of str and int)."""

    text: str
    terms: tuple[tuple[float, str, tuple[str | int, ...]], ...]

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(t for _, t, _ in self.terms))


def parse_field(text: str, option: str = "field") -> FieldRef:
    """Parse ``/topic.path`` (``.name`` steps and ``[i]`` indices), or a sum ``a + b - c`` of them.

    Raises
    ------
    OptionError
        Not of that form (the message echoes ``text`` and gives an example).
    """
    example = "e.g. /robot/cmd_vel.twist.linear.x or /arcc/joint_states.velocity[0]"
    if not isinstance(text, str) or not text.strip():
        raise OptionError(f"{option}: expected a bag field /topic.path, got {text!r}; {example}")
    terms = []
    for k, raw in enumerate(re.split(r"\s+(?=[+-]\s)", text.strip())):
        raw = raw.strip()
        sign = 1.0
        if raw[:1] in "+-" and (k > 0 or raw[:2] in ("+ ", "- ")):
            sign = -1.0 if raw[0] == "-" else 1.0
            raw = raw[1:].strip()
        dot = raw.find(".")
        topic, rest = (raw, "") if dot < 0 else (raw[:dot], raw[dot:])
        if not topic.startswith("/") or not _TOPIC.match(topic) or topic.endswith("/"):
            raise OptionError(f"{option}: {text!r}: {topic!r} is not a topic name (it starts with /); {example}")
        if not rest:
            raise OptionError(f"{option}: {text!r}: no message field after the topic {topic!r}; {example}")
        path: list[str | int] = []
        pos = 0
        for m in _STEP.finditer(rest):
            if m.start() != pos:
                break
            path.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
            pos = m.end()
        if pos != len(rest) or not path or isinstance(path[0], int):
            raise OptionError(f"{option}: {text!r}: cannot read the field path {rest!r} (names joined by "
                              f"'.', indices as [i]); {example}")
        terms.append((sign, topic, tuple(path)))
    return FieldRef(text=text.strip(), terms=tuple(terms))


def _path_text(path: Sequence[str | int]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


def parse_time_offsets(items: Iterable[str] | Mapping[str, float] | None,
                       option: str = "--time-offset") -> dict[str, float]:
    """``["/topic=S", ...]`` (or a mapping) -> ``{topic: S}`` [s], validated (finite, |S| <= 1 day)."""
    out: dict[str, float] = {}
    if items is None:
        return out
    pairs = items.items() if isinstance(items, Mapping) else []
    if not isinstance(items, Mapping):
        for it in items:
            if not isinstance(it, str) or "=" not in it:
                raise OptionError(f"{option} {it!r}: expected /topic=SECONDS, e.g. /robot/joint_states=0.0021")
            k, v = it.split("=", 1)
            pairs.append((k.strip(), v.strip()))  # type: ignore[union-attr]
    for k, v in pairs:
        if not isinstance(k, str) or not k.startswith("/") or not _TOPIC.match(k):
            raise OptionError(f"{option}: {k!r} is not a topic name (it starts with /); give /topic=SECONDS")
        try:
            s = float(v) if not isinstance(v, bool) else math.nan
        except (TypeError, ValueError):
            s = math.nan
        if not (math.isfinite(s) and abs(s) <= 86400.0):
            raise OptionError(f"{option}: {k}={v!r}: the offset must be a number of seconds with |S| <= 86400, "
                              f"e.g. {k}=0.0021")
        if k in out:
            raise OptionError(f"{option}: topic {k} given twice; give one offset per topic")
        out[k] = s
    return out


# --------------------------------------------------------------------------- bag files

def is_bag(path: str | os.PathLike) -> bool:
    """True for a rosbag2 bag: a folder with ``metadata.yaml``, or an ``.mcap`` / ``.db3`` file
    (possibly ``.zstd``-compressed) inside one."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    name = p.name.lower()
    return name.endswith((".mcap", ".db3", ".mcap.zstd", ".db3.zstd"))


def _bag_folder(path: Path) -> Path:
    if not path.exists():
        raise DataError(f"{path}: bag not found; check the path (a rosbag2 bag is a folder with "
                        f"metadata.yaml and .mcap or .db3 files)")
    folder = path if path.is_dir() else path.parent
    if not (folder / "metadata.yaml").is_file():
        raise DataError(f"{path}: no metadata.yaml in {folder}; give the bag folder that ros2 bag record "
                        f"wrote (metadata.yaml with its .mcap/.db3 files)")
    return folder


def typestore(msg_dir: str | os.PathLike | None = None):
    """The message types mmtool knows: ROS 2's standard ones (rosbags' latest store) plus the
    ``.msg`` files under ``msg_dir`` (``<package>/msg/<Name>.msg``)."""
    _rosbags()
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.LATEST)
    if msg_dir is None:
        return ts
    d = Path(msg_dir)
    if not d.is_dir():
        raise DataError(f"{d}: message definition folder (--msg-dir) not found; give a folder holding "
                        f"<package>/msg/<Name>.msg files")
    files = sorted(d.rglob("*.msg"))
    if not files:
        raise DataError(f"{d}: no .msg files under the --msg-dir folder; give a folder holding "
                        f"<package>/msg/<Name>.msg files")
    types: dict[str, Any] = {}
    for f in files:
        pkg = f.parent.parent.name if f.parent.name == "msg" else f.parent.name
        name = f"{pkg}/msg/{f.stem}"
        try:
            types.update(get_types_from_msg(f.read_text(encoding="utf-8"), name))
        except Exception as e:  # rosbags raises its own parse errors
            raise DataError(f"{f}: not a readable .msg definition ({type(e).__name__}: "
                            f"{str(e).splitlines()[0] if str(e) else ''}); fix the file") from None
    try:
        ts.register(types)
    except Exception as e:
        raise DataError(f"{d}: the .msg definitions conflict with ROS 2's standard types ({e}); remove "
                        f"the copies of standard messages from --msg-dir") from None
    return ts


class _Bag:
    """An open bag: connections by topic, the typestore, clear errors."""

    def __init__(self, path: Path, msg_dir: str | os.PathLike | None):
        _rosbags()
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import get_types_from_idl, get_types_from_msg

        self.path = path
        folder = _bag_folder(path)
        try:
            self.reader = Reader(folder)
            self.reader.open()
        except Exception as e:  # rosbags: ReaderError, yaml errors, sqlite/mcap errors
            raise DataError(f"{path}: not a readable rosbag2 bag ({type(e).__name__}: "
                            f"{str(e).splitlines()[0] if str(e) else 'damaged'}); check metadata.yaml and the "
                            f"storage files, or re-record") from None
        base = typestore(msg_dir)
        self.msg_dir = msg_dir
        self.topics: dict[str, Any] = {}
        embedded: dict[str, Any] = {}
        for c in self.reader.connections:
            self.topics.setdefault(c.topic, c)
            fmt = c.msgdef.format if c.msgdef is not None else MessageDefinitionFormat.NONE
            try:
                if fmt == MessageDefinitionFormat.MSG and c.msgdef.data:
                    embedded.update(get_types_from_msg(c.msgdef.data, c.msgtype))
                elif fmt == MessageDefinitionFormat.IDL and c.msgdef.data:
                    embedded.update(get_types_from_idl(c.msgdef.data))
            except Exception:  # a definition rosbags cannot parse: fall back to the known types
                pass
        # the bag's own definitions win (a bag of another ROS 2 release may define a standard
        # type differently); the standard and --msg-dir types fill in the rest
        from rosbags.typesys import Stores, get_typestore

        differ = {k for k, v in embedded.items() if k in base.fielddefs and base.fielddefs[k] != v}
        if not differ:  # the usual case: the bag embeds what the standard types say, or new types
            try:
                base.register({k: v for k, v in embedded.items() if k not in base.fielddefs})
                self.ts = base
                return
            except Exception:
                base = typestore(msg_dir)
        self.ts = get_typestore(Stores.EMPTY)
        try:
            self.ts.register(embedded)
        except Exception:  # inconsistent embedded definitions: use the known types only
            self.ts = get_typestore(Stores.EMPTY)
        self.ts.register({k: v for k, v in base.fielddefs.items() if k not in self.ts.fielddefs})

    def close(self) -> None:
        self.reader.close()

    def listing(self) -> str:
        return ", ".join(f"{t} ({c.msgtype}, {c.msgcount} msgs)" for t, c in sorted(self.topics.items()))

    def connection(self, topic: str, option: str):
        c = self.topics.get(topic)
        if c is None:
            close = difflib.get_close_matches(topic, list(self.topics), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise DataError(f"{self.path}: {option}: topic {topic} is not in the bag{hint}; the bag has: "
                            f"{self.listing() or 'no topics'}")
        if c.msgtype not in self.ts.fielddefs:
            raise DataError(f"{self.path}: topic {topic}: message type {c.msgtype} is neither embedded in the "
                            f"bag nor a standard ROS 2 type; give its .msg files with --msg-dir (manifest: "
                            f"msg_dir)")
        if c.msgcount == 0:
            raise DataError(f"{self.path}: topic {topic} ({c.msgtype}) has no messages; record the experiment "
                            f"again or choose another topic")
        return c

    def fields_of(self, msgtype: str) -> list[tuple[str, Any]]:
        return list(self.ts.fielddefs[msgtype][1])

    def check_path(self, ref: FieldRef, topic: str, path: Sequence[str | int], option: str) -> None:
        """Walk ``path`` through the type definitions; one line listing the fields where it fails."""
        from rosbags.interfaces import Nodetype

        c = self.topics[topic]
        typ: Any = (Nodetype.NAME, c.msgtype)
        done: list[str | int] = []
        for step in path:
            kind, detail = typ
            if isinstance(step, int):
                if kind not in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                    raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} is not an array, "
                                    f"it cannot take [{step}]; drop the index")
                sub, size = detail
                if kind == Nodetype.ARRAY and step >= size:
                    raise DataError(f"{self.path}: {option} {ref.text}: index [{step}] out of range, "
                                    f"{topic}{_path_text(done)} has {size} elements")
                typ = sub
            else:
                if kind != Nodetype.NAME:
                    what = "an array (index it with [i])" if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) \
                        else f"a {detail[0]}"
                    raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} is {what}, "
                                    f"it has no field {step!r}")
                names = [n for n, _ in self.fields_of(detail)]
                hit = dict(self.fields_of(detail)).get(step)
                if hit is None:
                    close = difflib.get_close_matches(step, names, n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} ({detail}) has no "
                                    f"field {step!r}{hint}; its fields: {', '.join(names)}")
                typ = hit
            done.append(step)
        kind, detail = typ
        if kind == Nodetype.NAME:
            names = [n for n, _ in self.fields_of(detail)]
            raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} is a message ({detail}), "
                            f"not a number; name one of its fields: {', '.join(names)}")
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} is an array; give an "
                            f"element, e.g. {ref.text}[0]")
        if detail[0] not in _NUMERIC:
            raise DataError(f"{self.path}: {option} {ref.text}: {topic}{_path_text(done)} is a {detail[0]}, "
                            f"not a number")

    def has_header(self, topic: str) -> bool:
        return any(n == "header" and t[1] == "std_msgs/msg/Header"
                   for n, t in self.fields_of(self.topics[topic].msgtype))


def bag_topics(path: str | os.PathLike, *, msg_dir: str | os.PathLike | None = None) -> dict[str, dict[str, Any]]:
    """``{topic: {"type", "messages", "header"}}`` of a bag (what ``mmtool`` lists in its errors)."""
    b = _Bag(Path(path), msg_dir)
    try:
        return {t: {"type": c.msgtype, "messages": int(c.msgcount),
                    "header": c.msgtype in b.ts.fielddefs and b.has_header(t)}
                for t, c in sorted(b.topics.items())}
    finally:
        b.close()


# --------------------------------------------------------------------------- reading

@dataclass(frozen=True)
class BagSignals(Signals):
    """:class:`mmtool.io.Signals` read from a bag, with the grid rule applied.

    Attributes (beyond :class:`~mmtool.io.Signals`)
    ----------
    grid : mapping
        ``topic`` (the grid's), ``dt`` [s], ``n``, ``start_stamp_ns`` (the origin of ``t``),
        ``rule`` (one line), ``fields``: per field its topics, ``hold`` or ``linear``, and
        ``topics``: per topic its time source, offset [s], messages, median period [s] and
        largest relative jitter of its stamp steps.
    """

    grid: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d["format"] = "rosbag2"
        d["grid"] = _plain(self.grid)
        return d


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def _extract(msg: Any, path: Sequence[str | int]) -> Any:
    v = msg
    for p in path:
        v = v[p] if isinstance(p, int) else getattr(v, p)
    return v


def _fmt_stamp(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d} s"


def load_bag_signals(path: str | os.PathLike, *, fields: Sequence[str], holds: Sequence[str] = (),
                     grid: str | None = None, time_source: str | None = None,
                     scales: Mapping[str, float] | None = None,
                     window: tuple[float, float] | None = None, msg_dir: str | os.PathLike | None = None,
                     time_offsets: Mapping[str, float] | None = None, resample: bool = False,
                     min_samples: int = 20, options: Mapping[str, str] | None = None) -> BagSignals:
    """Read message fields of a rosbag2 bag onto one uniform time grid (module docstring: the rule).

    Parameters
    ----------
    path : path-like
        The bag folder (``metadata.yaml`` and its ``.mcap``/``.db3`` files, split or compressed),
        or one of its storage files.
    fields : sequence of str
        Field expressions (:func:`parse_field`); the columns of the result are named by them.
    holds : sequence of str
        The fields that are commands (zero-order hold onto the grid); the others are
        measurements (linear interpolation).
    grid : str, optional
        Topic whose stamps define the grid (default: the slowest of the fields' topics; among
        equal rates a command's, else the first field's).
    time_source : {"header", "receive"}, optional
        Stamps of every topic: header stamps or receive times.  Default: the header stamp for
        messages with a header, the receive time for the others.
    scales : mapping field -> float, optional
        Factor applied to a field's values (unit and sign: mm -> m is 1e-3, a reversed sensor
        axis -1); must be finite and non-zero.
    window : (start, end), optional
        Keep the grid instants ``start <= t <= end`` [s], ``t`` counted from the grid topic's first
        stamp (after its offset).
    msg_dir : path-like, optional
        Folder of ``.msg`` files for message types the bag does not embed.
    time_offsets : mapping topic -> float, optional
        Seconds added to a topic's stamps (a constant clock offset).
    resample : bool
        Accept stamp jitter beyond :data:`BAG_MAX_JITTER` (gaps stay errors).
    min_samples : int
        Fewest grid samples accepted.
    options : mapping field -> str, optional
        The option or manifest key that gave each field (for the error messages).

    Raises
    ------
    OptionError
        Malformed field expressions, scales, window, time source, offsets.
    DataError
        Unreadable bag, unknown topic or field (the bag's topics or the message's fields listed),
        a type neither embedded nor standard (use ``msg_dir``), duplicated/backward stamps, gaps,
        jitter beyond the tolerance, too few samples, non-finite values.
    """
    path = Path(path)
    fields = list(dict.fromkeys(fields))
    if not fields:
        raise OptionError("load_bag_signals: fields is empty; name at least one /topic.field")
    opts = dict(options or {})
    refs = {f: parse_field(f, opts.get(f, "field")) for f in fields}
    holds = set(holds)
    for h in holds:
        if h not in refs:
            raise OptionError(f"load_bag_signals: hold {h!r} is not one of the fields")
    if time_source is not None and time_source not in TIME_SOURCES:
        raise OptionError(f"time_source (--time-source): unknown value {time_source!r}; use header or receive")
    scales = dict(scales or {})
    for f, s in scales.items():
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s == 0:
            raise OptionError(f"scale of {f} (--input-scale/--output-scale): must be a finite non-zero factor "
                              f"(e.g. 1e-3 for mm -> m, -1 for a reversed axis), got {s!r}")
    if window is not None:
        if (not isinstance(window, (tuple, list)) or len(window) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in window)
                or not 0 <= window[0] < window[1]):
            raise OptionError(f"window (--window): expected START,END seconds with 0 <= START < END, got {window!r}")
    offsets = parse_time_offsets(time_offsets or {}, "time_offset (--time-offset)")
    b = _Bag(path, msg_dir)
    try:
        conns = {}
        for f, ref in refs.items():
            for _, topic, p in ref.terms:
                conns[topic] = b.connection(topic, opts.get(f, "field"))
                b.check_path(ref, topic, p, opts.get(f, "field"))
        for topic in offsets:
            if topic not in b.topics:
                raise DataError(f"{path}: time offset for topic {topic}, which is not in the bag; the bag has: "
                                f"{b.listing()}")
        if grid is not None and grid not in conns:
            raise DataError(f"{path}: grid topic {grid} is not a topic of the fields ({', '.join(conns)}); "
                            f"name one of them")
        sources = {}
        for topic in conns:
            hdr = b.has_header(topic)
            if time_source == "header" and not hdr:
                raise DataError(f"{path}: topic {topic} ({conns[topic].msgtype}) has no header stamp; use "
                                f"time_source receive (--time-source receive) or another topic")
            sources[topic] = time_source or ("header" if hdr else "receive")
        # ---- read every wanted topic once
        paths_of: dict[str, list[tuple[str | int, ...]]] = {t: [] for t in conns}
        for ref in refs.values():
            for _, topic, p in ref.terms:
                if p not in paths_of[topic]:
                    paths_of[topic].append(p)
        stamps: dict[str, list[int]] = {t: [] for t in conns}
        values: dict[tuple[str, tuple], list[float]] = {(t, p): [] for t in conns for p in paths_of[t]}
        try:
            for c, log_ns, raw in b.reader.messages(connections=list(conns.values())):
                topic = c.topic
                try:
                    msg = b.ts.deserialize_cdr(raw, c.msgtype)
                except Exception as e:
                    raise DataError(f"{path}: topic {topic}: a message at receive time {_fmt_stamp(log_ns)} cannot "
                                    f"be decoded as {c.msgtype} ({type(e).__name__}); the bag's type definition "
                                    f"does not match the data: check --msg-dir") from None
                if sources[topic] == "header":
                    st = msg.header.stamp
                    stamps[topic].append(int(st.sec) * 1_000_000_000 + int(st.nanosec))
                else:
                    stamps[topic].append(int(log_ns))
                for p in paths_of[topic]:
                    try:
                        values[(topic, p)].append(float(_extract(msg, p)))
                    except (IndexError, TypeError):
                        raise DataError(f"{path}: {topic}{_path_text(p)}: the message at stamp "
                                        f"{_fmt_stamp(stamps[topic][-1])} has no element there (message "
                                        f"{len(stamps[topic])}); check the index or the recording") from None
        except DataError:
            raise
        except Exception as e:  # damaged storage files
            raise DataError(f"{path}: reading the bag failed ({type(e).__name__}: "
                            f"{str(e).splitlines()[0] if str(e) else 'damaged'}); the bag is damaged or "
                            f"incomplete: re-record it or run ros2 bag reindex") from None
    finally:
        b.close()
    # ---- stamps per topic: order, gaps, jitter
    info: dict[str, dict[str, Any]] = {}
    st_ns: dict[str, np.ndarray] = {}
    for topic, s in stamps.items():
        a = np.asarray(s, dtype=np.int64) + int(round(offsets.get(topic, 0.0) * 1e9))
        # in message (receive) order: a header stamp older than its predecessor is an error below
        st_ns[topic] = a
        n = a.size
        if n < 2:
            raise DataError(f"{path}: topic {topic} has {n} message(s); at least 2 are needed for a time base")
        d = np.diff(a)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = int(bad[0])
            kind = "duplicated" if d[i] == 0 else "backward"
            raise DataError(f"{path}: topic {topic}: {kind} {sources[topic]} stamp at t = "
                            f"{(a[i + 1] - a[0]) / 1e9:.9g} s after its first message (message {i + 2}, stamp "
                            f"{_fmt_stamp(int(a[i + 1]))}, previous {_fmt_stamp(int(a[i]))}; {bad.size} such "
                            f"step{'s' if bad.size > 1 else ''}); stamps must increase: fix the publisher's clock "
                            f"or use --time-source {'receive' if sources[topic] == 'header' else 'header'}")
        med = float(np.median(d))
        big = np.flatnonzero(d > BAG_MAX_GAP * med)
        if big.size:
            i = int(big[0])
            raise DataError(f"{path}: topic {topic}: gap of {d[i] / 1e9:.6g} s ({d[i] / med:.3g} periods of "
                            f"{med / 1e9:.6g} s) at t = {(a[i] - a[0]) / 1e9:.9g} s after its first message "
                            f"({big.size} gap{'s' if big.size > 1 else ''} longer than {BAG_MAX_GAP:g} periods); "
                            f"mmtool does not fill gaps: choose a window without it (--window) or re-record")
        dev = np.abs(d - med) / med
        worst = int(np.argmax(dev))
        if dev[worst] > BAG_MAX_JITTER and not resample:
            raise DataError(f"{path}: topic {topic}: {sources[topic]} stamps jitter by up to "
                            f"{100 * dev[worst]:.3g} % of the median period {med / 1e9:.6g} s (step "
                            f"{d[worst] / 1e9:.6g} s at t = {(a[worst] - a[0]) / 1e9:.9g} s; bag tolerance "
                            f"{100 * BAG_MAX_JITTER:g} %); receive-time stamps usually do: pass resample "
                            f"(--resample) to accept them, or use header stamps (--time-source header)")
        info[topic] = {"type": conns[topic].msgtype, "time_source": sources[topic],
                       "offset_s": offsets.get(topic, 0.0), "messages": int(n), "period_s": med / 1e9,
                       "jitter": float(dev[worst])}
    # ---- the grid: the slowest topic; among topics of one rate (within 1 %) a command's, else the
    # first field's
    if grid is None:
        order = [t for f in fields if f in holds for t in refs[f].topics]
        order += [t for f in fields for t in refs[f].topics]
        order = list(dict.fromkeys(order))
        slowest = max(info[t]["period_s"] for t in order)
        gtopic = next(t for t in order if info[t]["period_s"] >= slowest / 1.01)
    else:
        gtopic = grid
    g = st_ns[gtopic]
    n_g = g.size
    span = int(g[-1] - g[0])
    # integer ns; for uniform stamps the step is their period exactly and k * step is exact
    # below 2**53 ns (104 days), so the grid instants are the stamps
    inst = g[0] + np.round(np.arange(n_g) * (span / (n_g - 1))).astype(np.int64)
    lo, hi = int(inst[0]), int(inst[-1])
    for f, ref in refs.items():
        for _, topic, _ in ref.terms:
            a = st_ns[topic]
            lo = max(lo, int(a[0]))
            hi = min(hi, int(a[-1]) + (int(round(info[topic]["period_s"] * 1e9)) - 1 if f in holds else 0))
    n_cut = 0
    if window is not None:
        w0 = int(g[0]) + int(round(window[0] * 1e9))
        w1 = int(g[0]) + int(round(window[1] * 1e9))
        if w0 >= int(g[-1]):
            raise DataError(f"{path}: window {window[0]:g}-{window[1]:g} s starts after the end of {gtopic} "
                            f"({span / 1e9:.6g} s after its first message); choose a window inside the recording")
        lo, hi = max(lo, w0), min(hi, w1)
    keep = (inst >= lo) & (inst <= hi)
    n_cut = int(n_g - keep.sum())
    inst = inst[keep]
    if inst.size < max(min_samples, 2):
        raise DataError(f"{path}: only {inst.size} grid samples where every field is defined"
                        f"{' inside the window' if window is not None else ''}, at least {max(min_samples, 2)} are "
                        f"needed; give a longer recording or window")
    origin = int(inst[0])
    tg = (inst - origin).astype(np.float64)
    cols: dict[str, np.ndarray] = {}
    rules: dict[str, Any] = {}
    for f, ref in refs.items():
        total = np.zeros(inst.size)
        for sign, topic, p in ref.terms:
            a = st_ns[topic]
            v = np.asarray(values[(topic, p)], dtype=np.float64)
            if f in holds:
                idx = np.searchsorted(a, inst, side="right") - 1
                x = v[idx]
            else:
                x = np.interp(tg, (a - origin).astype(np.float64), v)
            total = x.copy() if len(ref.terms) == 1 and sign > 0 else total + sign * x
        sc = float(scales.get(f, 1.0))
        if sc != 1.0:
            total = total * sc
        bad = np.flatnonzero(~np.isfinite(total))
        if bad.size:
            raise DataError(f"{path}: field {f} is NaN/inf at t = {tg[bad[0]] / 1e9:.9g} s ({bad.size} grid samples); "
                            f"mmtool does not fill gaps: choose a window without them (--window)")
        cols[f] = total
        rules[f] = {"topics": list(ref.topics), "rule": "hold" if f in holds else "linear", "scale": sc}
    t = tg / 1e9
    dt = float((inst[-1] - inst[0]) / 1e9 / (inst.size - 1))
    gi = info[gtopic]
    parts = []
    for f, r in rules.items():
        src = ", ".join(f"{tp} ({1.0 / info[tp]['period_s']:.4g} Hz)" for tp in r["topics"])
        how = "zero-order hold" if r["rule"] == "hold" else "linear interpolation"
        parts.append(f"{f}: {how} of {src}" + (f" x {r['scale']:g}" if r["scale"] != 1.0 else ""))
    parts += [f"{tp} stamps + {o:g} s" for tp, o in offsets.items() if tp in info]
    cut = ""
    if n_cut:
        cut = (f" ({n_cut} of {n_g} cut to where every field is defined"
               f"{' and to the window' if window is not None else ''})")
    rule = (f"grid {gtopic} ({gi['time_source']} stamps): {inst.size} samples at dt = {dt:.9g} s{cut}; "
            + "; ".join(parts))
    jitter = max(x["jitter"] for x in info.values())
    gridinfo = {"topic": gtopic, "dt": dt, "n": int(inst.size), "start_stamp_ns": origin,
                "window": list(window) if window is not None else None, "rule": rule,
                "fields": rules, "topics": info, "max_jitter": jitter, "jitter_tolerance": BAG_MAX_JITTER,
                "resample": bool(resample)}
    frozen = {}
    for c, v in cols.items():
        v = np.ascontiguousarray(v, dtype=np.float64)
        v.setflags(write=False)
        frozen[c] = v
    t = np.ascontiguousarray(t)
    t.setflags(write=False)
    return BagSignals(path=str(path), t=t, dt=dt, columns=MappingProxyType(frozen), resampled=True,
                      dt_deviation=jitter, n_recorded=int(n_g), note=rule, grid=MappingProxyType(gridinfo))


# --------------------------------------------------------------------------- writing

@dataclass(frozen=True)
class BagStream:
    """One topic to write: its type, receive times [ns] and messages (rosbags message objects)."""

    topic: str
    msgtype: str
    receive_ns: np.ndarray
    messages: Sequence[Any]


def write_bag(path: str | os.PathLike, streams: Sequence[BagStream], *, storage: str = "mcap",
              compression: str | None = None) -> Path:
    """Write a rosbag2 bag folder atomically (temporary folder + rename), messages in receive order.

    Parameters
    ----------
    path : path-like
        The bag folder to create (replaced if it exists).
    streams : sequence of BagStream
    storage : {"mcap", "sqlite3"}
    compression : {None, "file", "message", "storage"}
        zstd compression of the storage files, of every message, or of the MCAP chunks
        (``"storage"``, MCAP only: what ros2 bag's zstd storage presets write).
    """
    _rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    if storage not in ("mcap", "sqlite3"):
        raise OptionError(f"storage: unknown value {storage!r}; use mcap or sqlite3")
    modes = {None: None, "file": CompressionMode.FILE, "message": CompressionMode.MESSAGE,
             "storage": CompressionMode.STORAGE}
    if compression not in modes or (compression == "storage" and storage != "mcap"):
        raise OptionError(f"compression: unknown value {compression!r} for {storage}; use file, message, none "
                          f"(or storage with mcap)")
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise DataError(f"{path}: folder {parent} does not exist; create it or choose another output path")
    ts = typestore()
    tmp_root = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    tmp = tmp_root / path.name
    try:
        w = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
        if compression is not None:
            w.set_compression(modes[compression], CompressionFormat.ZSTD)
        with w:
            conns = [w.add_connection(s.topic, s.msgtype, typestore=ts) for s in streams]
            order = []
            for j, s in enumerate(streams):
                r = np.asarray(s.receive_ns, dtype=np.int64)
                if r.size != len(s.messages):
                    raise OptionError(f"write_bag: topic {s.topic}: {r.size} receive times for "
                                      f"{len(s.messages)} messages")
                order.append(np.stack([r, np.full(r.size, j), np.arange(r.size)], axis=1))
            allm = np.concatenate(order) if order else np.zeros((0, 3), dtype=np.int64)
            allm = allm[np.lexsort((allm[:, 2], allm[:, 1], allm[:, 0]))]
            ser = ts.serialize_cdr
            for r, j, i in allm:
                s = streams[int(j)]
                w.write(conns[int(j)], int(r), ser(s.messages[int(i)], s.msgtype))
        old = None
        if path.exists():
            old = parent / f".{path.name}.old.{os.getpid()}"
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()
    except OSError as e:
        raise DataError(f"{path}: writing the bag failed ({e.strerror or e}); the previous bag, if any, is "
                        f"intact; free space or choose another output path") from None
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return path
