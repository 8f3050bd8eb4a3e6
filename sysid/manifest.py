"""Identification of every dataset a manifest lists, aggregated into a plant.

A manifest (TOML, written by :mod:`mmtool.emulator.recordings` or by hand for lab
recordings) has a ``[setup]`` table, one ``[[dataset]]`` table per recording and optional
``[[expect]]`` checks (format: ``/tmp/TEAM.md`` / README).  :func:`read_manifest`
validates every key (errors name the manifest, the dataset id and the key);
:func:`identify_manifest` then

1. identifies the stiffness and lowpass2 datasets, then the flexure datasets, which can
   take ``k_env_from = "<stiffness dataset id>"`` (value and standard deviation) -- in
   parallel processes with ``jobs > 1`` (results identical to ``jobs = 1``, in manifest
   order);
2. aggregates per ``(axis, role, variant)`` the mean +- sample std over positions and
   repetitions, as in the paper's tables;
3. builds the :class:`~mmtool.models.Plant` (per axis: nominal models = means; extra keys
   ``macro_variants`` one per location, ``flexure_variants``, ``std``, ``env_map``);
4. evaluates the ``[[expect]]`` checks against the aggregated means.

Rules that the paper leaves open (stated in the result's ``notes`` too):

- the plant's ``env.k_env`` of an axis is the mean over the stiffness datasets that its
  flexure datasets reference with ``k_env_from`` (the place where the micro works), or over
  all its stiffness datasets if none is referenced; ``env_map`` lists every location;
- the nominal flexure is the variant ``[setup] default_flexure`` (else the first variant);
- ``std`` is the sample standard deviation (ddof = 1) over datasets; a group of one
  dataset reports the estimator's standard error instead.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import MMToolError, OptionError, PlantError
from ..models import ROM_M, V_MAX, AxisPlant, Environment, Flexure, LowPass2, Plant, RobotInterface, parse_contact_states
from ..progress import Progress, report

__all__ = ["DatasetSpec", "ExpectSpec", "Manifest", "read_manifest", "CheckOutcome", "GroupSummary",
           "ManifestResult", "identify_manifest", "aggregate_results", "build_plant", "evaluate_checks",
           "compare_with_truth",
           "MODELS", "ROLES"]

MODELS = ("lowpass2", "flexure", "stiffness")
ROLES = {"macro": "lowpass2", "micro_active": "lowpass2", "flexure": "flexure", "env": "stiffness"}
PARAMS = {"lowpass2": ("K", "zeta", "fc_hz", "wc", "delay_s"), "flexure": ("m", "c", "k"), "stiffness": ("k_env", "F0")}
METRICS = ("fit_percent", "mse", "r2")
PLANT_KEYS = {"lowpass2": ("K", "zeta", "fc_hz"), "flexure": ("m", "c", "k"), "stiffness": ("k_env",)}

_SETUP_KEYS = {"name": str, "description": str, "emulated": bool, "truth": str, "default_flexure": str,
               "intersample": str, "offset": str, "rom_m": float, "v_max": float,
               "robot_period_s": float, "robot_delay_s": float, "contact_states": str, "axes": dict,
               "controller_period_s": float, "time_source": str, "msg_dir": str, "time_offset": dict}
_ROBOT_KEYS = ("robot_period_s", "robot_delay_s")
_AXIS_SETUP_KEYS = _ROBOT_KEYS + ("contact_states",)
_COMMON = ("id", "model", "axis", "role", "file", "time", "rate_hz", "location", "repetition", "variant",
           "intersample", "offset", "resample", "description")
#: Keys that apply to ROS 2 bags only (docs/contract.md, "ROS 2 bags").
_BAG_KEYS = ("grid", "time_source", "window", "msg_dir", "time_offset")
_DATASET_KEYS = {
    "lowpass2": _COMMON + _BAG_KEYS + ("input", "output", "input_scale", "output_scale", "zeta", "delay"),
    "flexure": _COMMON + _BAG_KEYS + ("input", "output", "input_scale", "output_scale", "k_env", "k_env_from",
                                      "mass"),
    "stiffness": _COMMON + _BAG_KEYS + ("force", "position", "force_scale", "position_scale"),
}
_EXPECT_KEYS = ("axis", "role", "param", "value", "rel_tol", "abs_tol", "variant")
_INTERSAMPLE = ("zoh", "foh")
_OFFSET = ("estimate", "estimate+drift", "remove", "none")


# --------------------------------------------------------------------------- manifest

@dataclass(frozen=True)
class DatasetSpec:
    """One ``[[dataset]]`` of a manifest, validated (paths resolved against the manifest)."""

    id: str
    model: str
    axis: str
    role: str
    file: str
    time: str | None = None
    rate_hz: float | None = None
    input: str | None = None
    output: str | None = None
    zeta: float | None = None
    delay: float | str | None = None
    location: tuple[float, ...] | None = None
    repetition: int | None = None
    variant: str = ""
    k_env: float | None = None
    k_env_from: str | None = None
    mass: float | None = None
    force: str | None = None
    position: str | None = None
    intersample: str = "zoh"
    offset: str = "estimate"
    resample: bool = False
    description: str = ""
    #: ROS 2 bag (``file`` a rosbag2 folder): fields instead of columns, and the bag keys
    bag: bool = False
    grid: str | None = None
    time_source: str | None = None
    window: tuple[float, float] | None = None
    msg_dir: str | None = None
    time_offset: tuple[tuple[str, float], ...] = ()
    input_scale: float | None = None
    output_scale: float | None = None
    force_scale: float | None = None
    position_scale: float | None = None

    @property
    def group(self) -> tuple[str, str, str]:
        """Aggregation key ``(axis, role, variant)``."""
        return (self.axis, self.role, self.variant)

    @property
    def label(self) -> str:
        """Name used in error messages and as ``Experiment.name``."""
        cols = (f"force {self.force!r}, position {self.position!r}" if self.model == "stiffness"
                else f"input {self.input!r}, output {self.output!r}")
        return f"dataset {self.id!r}: {self.file} ({cols})"

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["location"] = list(self.location) if self.location is not None else None
        d["window"] = list(self.window) if self.window is not None else None
        d["time_offset"] = dict(self.time_offset) or None
        d["bag"] = self.bag or None
        return {k: v for k, v in d.items() if v is not None and v != ""}


@dataclass(frozen=True)
class ExpectSpec:
    """One ``[[expect]]`` check: the aggregated ``param`` of ``(axis, role, variant)``."""

    axis: str
    role: str
    param: str
    value: float
    rel_tol: float | None = None
    abs_tol: float | None = None
    variant: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "role": self.role, "variant": self.variant, "param": self.param,
                "value": self.value, "rel_tol": self.rel_tol, "abs_tol": self.abs_tol}


@dataclass(frozen=True)
class Manifest:
    """A validated manifest: setup, datasets (in file order), checks."""

    path: str
    setup: Mapping[str, Any]
    datasets: tuple[DatasetSpec, ...]
    expects: tuple[ExpectSpec, ...] = ()

    def dataset(self, id: str) -> DatasetSpec:
        for d in self.datasets:
            if d.id == id:
                return d
        raise KeyError(id)

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "setup": dict(self.setup),
                "datasets": [d.to_dict() for d in self.datasets],
                "expect": [e.to_dict() for e in self.expects]}


class _Where:
    """Builds error messages ``<manifest>: dataset 'id' (#3): key 'x': ...``."""

    def __init__(self, path: Path, table: str, index: int | None = None, id: str | None = None):
        self.path, self.table, self.index, self.id = path, table, index, id

    def __call__(self, key: str | None, msg: str) -> PlantError:
        who = self.table
        if self.id is not None:
            who += f" {self.id!r}"
        if self.index is not None:
            who += f" (#{self.index + 1})"
        k = f" key {key!r}:" if key else ""
        return PlantError(f"{self.path}: {who}:{k} {msg}; fix the manifest")


def _unknown_keys(table: Mapping[str, Any], allowed: Sequence[str], where: _Where, what: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(k, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise where(k, f"unknown key{hint} for {what}; allowed: {', '.join(allowed)}")


def _get_str(t: Mapping[str, Any], key: str, where: _Where, *, required: bool = False,
             choices: Sequence[str] | None = None, default: str | None = None) -> str | None:
    if key not in t:
        if required:
            raise where(key, "missing (required)")
        return default
    v = t[key]
    if not isinstance(v, str) or not v.strip():
        raise where(key, f"expected a non-empty string, got {v!r}")
    if choices is not None and v not in choices:
        raise where(key, f"unknown value {v!r}; use one of {', '.join(choices)}")
    return v


def _get_num(t: Mapping[str, Any], key: str, where: _Where, *, positive: bool = False,
             nonnegative: bool = False, unit: str = "") -> float | None:
    if key not in t:
        return None
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise where(key, f"expected a finite number{f' in {unit}' if unit else ''}, got {v!r}")
    v = float(v)
    if positive and v <= 0:
        raise where(key, f"must be > 0{f' {unit}' if unit else ''}, got {v:g}")
    if nonnegative and v < 0:
        raise where(key, f"must be >= 0{f' {unit}' if unit else ''}, got {v:g}")
    return v


def _parse_setup(t: Any, path: Path) -> dict[str, Any]:
    where = _Where(path, "[setup]")
    if not isinstance(t, Mapping):
        raise where(None, f"expected a table, got {type(t).__name__}")
    _unknown_keys(t, list(_SETUP_KEYS), where, "[setup]")
    s: dict[str, Any] = {"name": _get_str(t, "name", where, default=path.parent.name) or "",
                         "description": t.get("description", "")}
    if not isinstance(s["description"], str):
        raise where("description", f"expected a string, got {s['description']!r}")
    emulated = t.get("emulated", False)
    if not isinstance(emulated, bool):
        raise where("emulated", f"expected true or false, got {emulated!r}")
    s["emulated"] = emulated
    truth = _get_str(t, "truth", where)
    if truth is not None:
        tp = (path.parent / truth)
        if not tp.is_file():
            raise where("truth", f"file {truth!r} not found next to the manifest ({tp})")
        s["truth"] = str(tp)
    s["default_flexure"] = _get_str(t, "default_flexure", where, default="")
    s["intersample"] = _get_str(t, "intersample", where, choices=_INTERSAMPLE, default="zoh")
    s["offset"] = _get_str(t, "offset", where, choices=_OFFSET, default="estimate")
    s["rom_m"] = _get_num(t, "rom_m", where, positive=True, unit="m") or ROM_M
    s["v_max"] = _get_num(t, "v_max", where, positive=True, unit="m/s") or V_MAX
    s.update(_parse_robot(t, where))
    s.update(_parse_contact(t, where))
    cp = _get_num(t, "controller_period_s", where, positive=True, unit="s")
    if cp is not None:
        s["controller_period_s"] = cp
    s.update(_parse_bag_keys(t, where, path, {}))
    axes = t.get("axes", {})
    if not isinstance(axes, Mapping):
        raise where("axes", f"expected tables [setup.axes.NAME] with {' / '.join(_ROBOT_KEYS)}, got {axes!r}")
    s["axes"] = {}
    for name, at in axes.items():
        aw = _Where(path, f"[setup.axes.{name}]")
        if not isinstance(at, Mapping):
            raise aw(None, f"expected a table with {' / '.join(_ROBOT_KEYS)}, got {at!r}")
        _unknown_keys(at, list(_AXIS_SETUP_KEYS), aw, f"[setup.axes.{name}]")
        s["axes"][str(name)] = {**_parse_robot(at, aw), **_parse_contact(at, aw)}
    if not s["axes"]:
        del s["axes"]
    return s


def _parse_bag_keys(t: Mapping[str, Any], where: _Where, path: Path, setup: Mapping[str, Any]) -> dict[str, Any]:
    """``time_source``, ``msg_dir``, ``time_offset`` of ``[setup]`` or a bag dataset (over the setup's)."""
    from ..bag import TIME_SOURCES, parse_time_offsets

    out: dict[str, Any] = {}
    ts = _get_str(t, "time_source", where, choices=TIME_SOURCES, default=setup.get("time_source"))
    if ts is not None:
        out["time_source"] = ts
    md = _get_str(t, "msg_dir", where)
    if md is not None:
        mp = path.parent / md
        if not mp.is_dir():
            raise where("msg_dir", f"folder {md!r} not found next to the manifest ({mp})")
        out["msg_dir"] = str(mp)
    elif setup.get("msg_dir"):
        out["msg_dir"] = setup["msg_dir"]
    offsets = dict(setup.get("time_offset", {}))
    if "time_offset" in t:
        raw = t["time_offset"]
        if not isinstance(raw, Mapping):
            raise where("time_offset", f'expected a table {{"/topic" = seconds}}, got {raw!r}')
        try:
            offsets.update(parse_time_offsets(dict(raw), "time_offset"))
        except OptionError as e:
            raise where("time_offset", str(e).split(": ", 1)[1]) from None
    if offsets:
        out["time_offset"] = offsets
    return out


def _parse_robot(t: Mapping[str, Any], where: _Where) -> dict[str, Any]:
    """``robot_period_s`` (> 0 s) and ``robot_delay_s`` (>= 0 s or "auto") of a setup table."""
    out: dict[str, Any] = {}
    per = _get_num(t, "robot_period_s", where, positive=True, unit="s")
    if per is not None:
        out["robot_period_s"] = per
    if "robot_delay_s" in t:
        d = t["robot_delay_s"]
        if d == "auto":
            out["robot_delay_s"] = "auto"
        else:
            if isinstance(d, str):
                raise where("robot_delay_s", f"expected \"auto\" (from the macro sweeps) or a latency in s, "
                            f"got {d!r}")
            out["robot_delay_s"] = _get_num(t, "robot_delay_s", where, nonnegative=True, unit="s")
    return out


def _parse_contact(t: Mapping[str, Any], where: _Where) -> dict[str, Any]:
    """``contact_states`` of a setup table (a comma string or a list: free, contact, all, multiples of
    the nominal k_env; docs/tuning.md section 10), checked here and written into the plant's axes."""
    if "contact_states" not in t:
        return {}
    try:
        return {"contact_states": list(parse_contact_states(t["contact_states"], source="contact_states"))}
    except OptionError as e:
        raise where("contact_states", str(e).removeprefix("contact_states: ")) from None


def _axis_contact(setup: Mapping[str, Any], axis: str) -> list[Any] | None:
    """The contact states that apply to ``axis``: ``[setup.axes.AXIS]``, else ``[setup]``, else none."""
    per = setup.get("axes", {}).get(axis, {})
    return per.get("contact_states", setup.get("contact_states"))


def _axis_robot(setup: Mapping[str, Any], axis: str) -> dict[str, Any]:
    """The robot keys that apply to ``axis``: ``[setup]``, overridden by ``[setup.axes.AXIS]``."""
    r = {k: setup[k] for k in _ROBOT_KEYS if k in setup}
    r.update({k: v for k, v in setup.get("axes", {}).get(axis, {}).items() if k in _ROBOT_KEYS})
    return r


def _parse_dataset(t: Any, i: int, path: Path, setup: Mapping[str, Any]) -> DatasetSpec:
    if not isinstance(t, Mapping):
        raise _Where(path, "[[dataset]]", i)(None, f"expected a table, got {type(t).__name__}")
    where = _Where(path, "dataset", i, t.get("id") if isinstance(t.get("id"), str) else None)
    id_ = _get_str(t, "id", where, required=True)
    model = _get_str(t, "model", where, required=True, choices=MODELS)
    _unknown_keys(t, _DATASET_KEYS[model], where, f"a {model} dataset")
    axis = _get_str(t, "axis", where, required=True)
    role = _get_str(t, "role", where, required=True, choices=list(ROLES))
    if ROLES[role] != model:
        raise where("role", f"role {role!r} needs model {ROLES[role]!r}, the dataset says model {model!r}")
    file = _get_str(t, "file", where, required=True)
    fp = path.parent / file
    from ..bag import is_bag

    bag = is_bag(fp) and fp.exists()
    if not (fp.is_file() or bag):
        raise where("file", f"{file!r} not found (looked for {fp}; a data file, or a ROS 2 bag folder with "
                            f"metadata.yaml)")
    time = _get_str(t, "time", where)
    rate = _get_num(t, "rate_hz", where, positive=True, unit="Hz")
    kw: dict[str, Any] = {}
    if bag:
        for k in ("time", "rate_hz"):
            if k in t:
                raise where(k, "does not apply to a ROS 2 bag: its time base is the message stamps "
                               "(time_source = \"header\" | \"receive\"); remove it")
        kw.update(_parse_bag_dataset(t, where, path, setup, model))
    else:
        for k in _BAG_KEYS:
            if k in t:
                raise where(k, f"applies to ROS 2 bags only, and {file!r} is not one (a folder with "
                               f"metadata.yaml, or an .mcap/.db3 file in one)")
        if rate is not None and not math.isfinite(1.0 / rate):
            raise where("rate_hz", f"must be a sample rate whose period 1/rate_hz is finite, got {rate:g}")
        if time is not None and rate is not None:
            raise where("rate_hz", "give either time (a column) or rate_hz, not both")
        if model != "stiffness" and time is None and rate is None:
            raise where("time", "missing: give the time column (time = \"t\") or the sample rate (rate_hz = ...)")
    if model in ("lowpass2", "flexure"):
        kw["input"] = _get_str(t, "input", where, required=True)
        kw["output"] = _get_str(t, "output", where, required=True)
        sig = ("input", "output")
    else:
        kw["force"] = _get_str(t, "force", where, required=True)
        kw["position"] = _get_str(t, "position", where, required=True)
        sig = ("force", "position")
    for k in sig:
        sc = _get_num(t, f"{k}_scale", where)
        if sc is not None:
            if sc == 0:
                raise where(f"{k}_scale", "must be a non-zero factor (e.g. 1e-3 for mm -> m, -1 for a reversed axis)")
            kw[f"{k}_scale"] = sc
        if bag:
            from ..bag import parse_field

            try:
                parse_field(kw[k], k)
            except OptionError as e:
                raise where(k, str(e).split(": ", 1)[1]) from None
    if model == "lowpass2":
        if "delay" in t:
            from .delay import check_delay_option

            try:
                kw["delay"] = check_delay_option(t["delay"], "delay")
            except OptionError as e:
                raise where("delay", str(e).split(": ", 1)[1]) from None
            if kw["delay"] is None:
                kw["delay"] = 0.0
        elif role == "macro" and _axis_robot(setup, axis).get("robot_delay_s") == "auto":
            kw["delay"] = "auto"  # the axis's robot latency comes from its macro sweeps
        kw["zeta"] = _get_num(t, "zeta", where, positive=True)
        if kw["zeta"] is not None and kw["zeta"] > 100:
            raise where("zeta", f"must be <= 100 (a second-order loop), got {kw['zeta']:g}")
    if model == "flexure":
        k_env = _get_num(t, "k_env", where, nonnegative=True, unit="N/m")
        k_from = _get_str(t, "k_env_from", where)
        if (k_env is None) == (k_from is None):
            raise where("k_env", "give exactly one of k_env (N/m) and k_env_from (a stiffness dataset id)"
                        + ("; got both" if k_env is not None else ""))
        mass = _get_num(t, "mass", where, positive=True, unit="kg")
        if k_env == 0 and mass is None:
            raise where("mass", "missing: in free air (k_env = 0) only c/m and k/m are identifiable, "
                        "give the moving mass (payload + passive side) in kg")
        kw.update(k_env=k_env, k_env_from=k_from, mass=mass)
    loc = t.get("location")
    if loc is not None:
        if (not isinstance(loc, list) or not 1 <= len(loc) <= 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                           for x in loc)):
            raise where("location", f"expected a list of 1 to 3 numbers in m, got {loc!r}")
        loc = tuple(float(x) for x in loc)
    rep = t.get("repetition")
    if rep is not None and (isinstance(rep, bool) or not isinstance(rep, int) or rep < 1):
        raise where("repetition", f"expected an integer >= 1, got {rep!r}")
    variant = _get_str(t, "variant", where, default="")
    if model == "flexure" and not variant:
        variant = setup.get("default_flexure") or "default"
    resample = t.get("resample", False)
    if not isinstance(resample, bool):
        raise where("resample", f"expected true or false, got {resample!r}")
    desc = t.get("description", "")
    if not isinstance(desc, str):
        raise where("description", f"expected a string, got {desc!r}")
    return DatasetSpec(
        id=id_, model=model, axis=axis, role=role, file=str(fp), time=time, rate_hz=rate,
        location=loc, repetition=rep, variant=variant,
        intersample=_get_str(t, "intersample", where, choices=_INTERSAMPLE, default=setup["intersample"]),
        offset=_get_str(t, "offset", where, choices=_OFFSET, default=setup["offset"]),
        resample=resample, description=desc, **kw)


def _parse_bag_dataset(t: Mapping[str, Any], where: _Where, path: Path, setup: Mapping[str, Any],
                       model: str) -> dict[str, Any]:
    """The bag keys of a dataset: grid, window and those of :func:`_parse_bag_keys`."""
    kw: dict[str, Any] = {"bag": True}
    keys = _parse_bag_keys(t, where, path, setup)
    kw["time_source"] = keys.get("time_source")
    kw["msg_dir"] = keys.get("msg_dir")
    kw["time_offset"] = tuple(sorted(keys.get("time_offset", {}).items()))
    grid = _get_str(t, "grid", where)
    if grid is not None and not grid.startswith("/"):
        raise where("grid", f"expected a topic name (starting with /), got {grid!r}")
    kw["grid"] = grid
    if "window" in t:
        w = t["window"]
        if (not isinstance(w, list) or len(w) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in w)
                or not 0 <= w[0] < w[1]):
            raise where("window", f"expected [start, end] in s with 0 <= start < end (from the grid topic's "
                                  f"first stamp), got {w!r}")
        kw["window"] = (float(w[0]), float(w[1]))
    return kw


def _parse_expect(t: Any, i: int, path: Path, datasets: Sequence[DatasetSpec],
                  setup: Mapping[str, Any]) -> ExpectSpec:
    where = _Where(path, "[[expect]]", i)
    if not isinstance(t, Mapping):
        raise where(None, f"expected a table, got {type(t).__name__}")
    _unknown_keys(t, _EXPECT_KEYS, where, "[[expect]]")
    axis = _get_str(t, "axis", where, required=True)
    role = _get_str(t, "role", where, required=True, choices=list(ROLES))
    param = _get_str(t, "param", where, required=True)
    allowed = PARAMS[ROLES[role]] + METRICS
    if param not in allowed:
        raise where("param", f"{param!r} is not a parameter of role {role!r}; use one of {', '.join(allowed)}")
    if "value" not in t:
        raise where("value", "missing (required)")
    value = _get_num(t, "value", where)
    rel = _get_num(t, "rel_tol", where, nonnegative=True)
    abs_ = _get_num(t, "abs_tol", where, nonnegative=True)
    if rel is None and abs_ is None:
        raise where("rel_tol", "missing: give rel_tol or abs_tol (or both: the check passes if either holds)")
    variant = _get_str(t, "variant", where, default="")
    if role == "flexure" and not variant:
        variant = setup.get("default_flexure") or "default"
    groups = {d.group for d in datasets}
    if (axis, role, variant) not in groups:
        have = ", ".join(sorted("/".join(x for x in g if x) for g in groups))
        raise where(None, f"no dataset has axis {axis!r}, role {role!r}"
                    f"{f', variant {variant!r}' if variant else ''} (have: {have})")
    return ExpectSpec(axis=axis, role=role, param=param, value=float(value), rel_tol=rel, abs_tol=abs_,
                      variant=variant)


def read_manifest(path: str | os.PathLike) -> Manifest:
    """Read and validate a manifest TOML file.

    Raises
    ------
    PlantError (a DataError)
        Missing/unreadable/invalid TOML, unknown or missing keys, wrong types or values,
        duplicate ids, data files not found, a ``k_env_from`` that names no stiffness dataset,
        an ``[[expect]]`` that matches no dataset.  The message names the manifest, the dataset
        id (and position) and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise PlantError(f"{path}: manifest not found; check the path")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise PlantError(f"{path}: invalid TOML: {e}; fix the manifest") from None
    except UnicodeDecodeError as e:
        raise PlantError(f"{path}: not UTF-8 text (byte {e.start}); give a TOML manifest") from None
    top = _Where(path, "manifest")
    _unknown_keys(raw, ["setup", "dataset", "expect"], top, "the top level")
    setup = _parse_setup(raw.get("setup", {}), path)
    tables = raw.get("dataset")
    if not isinstance(tables, list) or not tables:
        raise PlantError(f"{path}: no [[dataset]] tables; list at least one recording")
    datasets = tuple(_parse_dataset(t, i, path, setup) for i, t in enumerate(tables))
    seen: dict[str, int] = {}
    for i, d in enumerate(datasets):
        if d.id in seen:
            raise _Where(path, "dataset", i, d.id)("id", f"duplicate id (also dataset #{seen[d.id] + 1}); "
                                                   f"ids must be unique")
        seen[d.id] = i
    by_id = {d.id: d for d in datasets}
    for i, d in enumerate(datasets):
        if d.k_env_from is not None:
            ref = by_id.get(d.k_env_from)
            if ref is None or ref.model != "stiffness":
                stiff = [x.id for x in datasets if x.model == "stiffness"]
                raise _Where(path, "dataset", i, d.id)(
                    "k_env_from", f"{d.k_env_from!r} is {'not a stiffness dataset' if ref else 'no dataset id'}"
                                  f" (stiffness datasets: {', '.join(stiff) or 'none'})")
    ex = raw.get("expect", [])
    if not isinstance(ex, list):
        raise top("expect", "expected an array of tables [[expect]]")
    expects = tuple(_parse_expect(t, i, path, datasets, setup) for i, t in enumerate(ex))
    return Manifest(path=str(path), setup=setup, datasets=datasets, expects=expects)


# --------------------------------------------------------------------------- identification

def _load_and_identify(spec: DatasetSpec, k_env: float | None, k_env_std: float, trace: bool = False):
    """Identify one dataset (runs in a worker process with jobs > 1); returns ``(result, trace)``,
    ``trace`` the dataset's :class:`~mmtool.contract.ReportTrace` if asked for, else None."""
    from ..io import load_signals, load_table
    from .experiment import Experiment
    from .flexure import identify_flexure
    from .lowpass2 import identify_lowpass2
    from .stiffness import identify_stiffness

    if spec.bag:
        s = _load_bag(spec)
        if spec.model == "stiffness":
            return _with_grid(identify_stiffness(s[spec.force], s[spec.position], name=spec.label), s), None
    elif spec.model == "stiffness":
        cols = [spec.force, spec.position]
        if spec.time is None and spec.rate_hz is None:
            table = load_table(spec.file, columns=cols)
            F, x = table[spec.force], table[spec.position]
        else:
            s = load_signals(spec.file, columns=cols, time=spec.time, rate_hz=spec.rate_hz,
                             resample=spec.resample)
            F, x = s[spec.force], s[spec.position]
        return identify_stiffness(_scaled(F, spec.force_scale), _scaled(x, spec.position_scale),
                                  name=spec.label), None
    else:
        s = load_signals(spec.file, columns=[spec.input, spec.output], time=spec.time, rate_hz=spec.rate_hz,
                         resample=spec.resample)
    u, y = s[spec.input], s[spec.output]
    if not spec.bag:  # a bag's scales are applied (and stated) by the bag reader
        u, y = _scaled(u, spec.input_scale), _scaled(y, spec.output_scale)
    exp = Experiment(u=u, y=y, dt=s.dt, name=spec.label)
    if spec.model == "lowpass2":
        res = identify_lowpass2(exp, zeta=spec.zeta, intersample=spec.intersample, offset=spec.offset,
                                delay=spec.delay or None)
    else:
        assert k_env is not None
        res = identify_flexure(exp, k_env=k_env, mass=spec.mass, k_env_std=k_env_std,
                               intersample=spec.intersample, offset=spec.offset)
    if spec.bag:
        res = _with_grid(res, s)
    if not trace:
        return res, None
    from .report_trace import report_trace

    return res, report_trace(exp, res, dataset=spec.id, axis=spec.axis, role=spec.role, variant=spec.variant)


def _with_grid(res, s):
    """``res`` with the bag's grid and rule in ``info["data"]`` (the result states how the
    topics were put on one grid)."""
    return replace(res, info={**dict(res.info), "data": s.to_dict()})


def _scaled(x, scale: float | None):
    """``x * scale`` (a unit or sign of the recording, the manifest's ``*_scale``); ``x`` itself without one."""
    return x if scale is None or scale == 1.0 else x * scale


def _load_bag(spec: DatasetSpec):
    """The dataset's fields from its ROS 2 bag on one grid (:func:`mmtool.bag.load_bag_signals`):
    the input held when it is a command (``intersample = "zoh"``), everything else interpolated
    linearly; the grid is ``grid``, else the bag reader's rule (the slowest topic)."""
    from ..bag import load_bag_signals, parse_field

    if spec.model == "stiffness":
        names, holds = {spec.force: "force", spec.position: "position"}, []
        scales = {spec.force: spec.force_scale, spec.position: spec.position_scale}
    else:
        names = {spec.input: "input", spec.output: "output"}
        holds = [spec.input] if spec.intersample == "zoh" else []
        scales = {spec.input: spec.input_scale, spec.output: spec.output_scale}
    # a [setup] time_offset names the topics of the whole folder; a dataset reads some of them
    topics = {t for f in names for t in parse_field(f).topics}
    return load_bag_signals(spec.file, fields=list(names), holds=holds, grid=spec.grid,
                            time_source=spec.time_source, window=spec.window, msg_dir=spec.msg_dir,
                            scales={k: v for k, v in scales.items() if v is not None},
                            time_offsets={t: o for t, o in spec.time_offset if t in topics},
                            resample=spec.resample,
                            options={k: f"key {v!r}" for k, v in names.items()})


def _one_blas_thread():
    """Context limiting BLAS/OpenMP to one thread: the same arithmetic (bit for bit) in the
    main process (jobs = 1) and in every worker (jobs > 1), and no oversubscription."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def _worker(args: tuple[DatasetSpec, float | None, float, bool]):
    """Identify one dataset, in the main process (jobs = 1) or a worker: one BLAS thread and
    warnings silenced in both (same arithmetic; the estimators put their warnings in the
    result).  Errors come back as values, so they are raised in manifest order."""
    import warnings

    with _one_blas_thread(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return ("ok", _load_and_identify(*args))
        except MMToolError as e:
            return ("error", type(e), str(e))


def _run(tasks: list[tuple[DatasetSpec, float | None, float, bool]], pool: ProcessPoolExecutor | None,
         manifest: Path, progress: Progress | None, done0: int, total: int) -> list:
    """Identify ``tasks`` (in ``pool`` if given); ``(result, trace or None)`` in task order; the
    first error in task order is raised with the manifest and dataset id."""
    out: list = [None] * len(tasks)
    if pool is None or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            out[i] = _worker(task)
            report(progress, "identify datasets", done0 + i + 1, total)
    else:
        futures = [pool.submit(_worker, task) for task in tasks]
        for n_done, _ in enumerate(_as_completed(futures), start=1):
            report(progress, "identify datasets", done0 + n_done, total)
        out = [f.result() for f in futures]
    for (spec, *_), r in zip(tasks, out):
        if r[0] == "error":
            cls, msg = r[1], r[2]
            if issubclass(cls, OptionError):  # the options came from the manifest's values: fix the file
                cls, msg = PlantError, f"a value of the manifest is refused: {msg}"
            raise cls(f"{manifest}: {spec.label}: {msg}")
    return [r[1] for r in out]


def _pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes, forked where the platform can (fast: nothing is re-imported, and it
    works from scripts without an ``if __name__ == "__main__"`` guard), spawned elsewhere.

    Forking a process that runs threads (e.g. a progress bar's refresh thread) is safe here
    because a worker touches no lock the parent's threads may hold: it writes nothing to
    stdout/stderr (warnings are silenced in :func:`_worker`; the estimators report theirs in
    the result) and uses no logging.
    """
    import multiprocessing as mp

    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method))


def _as_completed(futures):
    from concurrent.futures import as_completed

    return as_completed(futures)


# --------------------------------------------------------------------------- aggregation

@dataclass(frozen=True)
class GroupSummary:
    """Mean +- std of the parameters and metrics of one ``(axis, role, variant)`` group."""

    axis: str
    role: str
    variant: str
    model: str
    ids: tuple[str, ...]
    params: Mapping[str, Any]      # name -> metrics.Summary
    metrics: Mapping[str, Any]     # fit_percent, mse, r2 -> Summary
    units: Mapping[str, str]
    #: Transfer function of the mean parameters (descending powers of s, SI units; a flexure
    #: with the mean k_env of its datasets; stiffness: the static gain k_env)
    num: tuple[float, ...] = ()
    den: tuple[float, ...] = ()
    #: Covariance of the parameters over the group ``{"names", "matrix"}``: the sample
    #: covariance over the datasets (ddof 1, as ``std``), the estimator's for a single dataset
    param_cov: Mapping[str, Any] | None = None

    @property
    def n(self) -> int:
        return len(self.ids)

    def mean(self, name: str) -> float:
        src = self.params if name in self.params else self.metrics
        return src[name].mean

    def std(self, name: str) -> float:
        """Sample std over the datasets (the estimator's std for a single dataset)."""
        src = self.params if name in self.params else self.metrics
        return src[name].std

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis, "role": self.role, "variant": self.variant, "model": self.model,
                "n": self.n, "ids": list(self.ids),
                "params": {k: s.to_dict() for k, s in self.params.items()},
                "metrics": {k: s.to_dict() for k, s in self.metrics.items()},
                "units": dict(self.units),
                "num": list(self.num), "den": list(self.den),
                "param_cov": None if self.param_cov is None else {
                    "names": list(self.param_cov["names"]),
                    "matrix": [list(r) for r in self.param_cov["matrix"]],
                    "units": [self.units.get(n, "") for n in self.param_cov["names"]]}}


def _summary(values: Sequence[float], single_std: float):
    from .metrics import Summary, summarize

    s = summarize(values)
    if s.n == 1:
        return Summary(s.mean, float(single_std), 1, s.min, s.max)
    return s


def aggregate_results(specs: Sequence[DatasetSpec], results: Sequence[Any]) -> tuple[GroupSummary, ...]:
    """Mean +- std per ``(axis, role, variant)`` over the datasets (groups in manifest order)."""
    from .metrics import summarize

    groups: dict[tuple[str, str, str], list[int]] = {}
    for i, s in enumerate(specs):
        groups.setdefault(s.group, []).append(i)
    out = []
    for (axis, role, variant), idx in groups.items():
        rs = [results[i] for i in idx]
        model = rs[0].model
        names = [n for n in PARAMS[model] if n in rs[0].params]
        params = {n: _summary([r.value(n) for r in rs], rs[0].std(n)) for n in names}
        mets = {m: summarize(getattr(r.metrics, m) for r in rs) for m in METRICS}
        units = {n: rs[0].params[n].unit for n in names}
        num, den = _group_tf(model, params, rs)
        out.append(GroupSummary(axis=axis, role=role, variant=variant, model=model,
                                ids=tuple(specs[i].id for i in idx), params=params, metrics=mets,
                                units=units, num=num, den=den, param_cov=_group_cov(names, rs)))
    return tuple(out)


def _group_tf(model: str, params: Mapping[str, Any], rs: Sequence[Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """num/den (descending powers of s, SI) of a group's mean parameters."""
    v = {k: s.mean for k, s in params.items()}
    if model == "lowpass2":
        w = v["wc"]
        return (v["K"] * w * w,), (1.0, 2.0 * v["zeta"] * w, w * w)
    if model == "flexure":
        k_env = float(np.mean([r.k_env for r in rs]))
        return (v["c"], v["k"]), (v["m"], v["c"], v["k"] + k_env)
    return (v["k_env"],), (1.0,)


def _group_cov(names: Sequence[str], rs: Sequence[Any]) -> Mapping[str, Any] | None:
    """Sample covariance of ``names`` over the group's results (the estimator's for one result)."""
    if len(rs) == 1:
        pc = rs[0].param_cov
        if pc is None:
            return None
        idx = [list(pc["names"]).index(n) for n in names if n in pc["names"]]
        M = np.asarray(pc["matrix"], dtype=float)[np.ix_(idx, idx)]
        kept = tuple(n for n in names if n in pc["names"])
        return {"names": kept, "matrix": tuple(tuple(float(x) for x in r) for r in M)}
    X = np.array([[r.value(n) for n in names] for r in rs], dtype=float)
    C = np.atleast_2d(np.cov(X, rowvar=False, ddof=1))
    return {"names": tuple(names), "matrix": tuple(tuple(float(x) for x in r) for r in C)}


def _by_location(specs: Sequence[DatasetSpec], results: Sequence[Any], idx: Sequence[int]):
    """Datasets of ``idx`` grouped by location (datasets without a location stand alone)."""
    groups: dict[Any, list[int]] = {}
    for i in idx:
        key = specs[i].location if specs[i].location is not None else ("id", specs[i].id)
        groups.setdefault(key, []).append(i)
    return groups


def build_plant(manifest: Manifest, results: Sequence[Any]) -> tuple[Plant | None, tuple[str, ...]]:
    """The plant of every axis that has macro, micro_active, flexure and env datasets.

    Returns the plant (``None`` if no axis is complete) and notes about incomplete axes.
    """
    specs = manifest.datasets
    setup = manifest.setup
    notes: list[str] = []
    axes: dict[str, AxisPlant] = {}
    axis_names = list(dict.fromkeys(s.axis for s in specs))

    def mean_std(idx, keys, model):
        rs = [results[i] for i in idx]
        m = {k: float(np.mean([r.value(k) for r in rs])) for k in keys}
        if len(rs) > 1:
            s = {k: float(np.std([r.value(k) for r in rs], ddof=1)) for k in keys}
        else:
            s = {k: float(rs[0].std(k)) for k in keys}
        return m, s

    for ax in axis_names:
        idx = {role: [i for i, s in enumerate(specs) if s.axis == ax and s.role == role] for role in ROLES}
        given_k_env = [specs[i].k_env for i in idx["flexure"] if specs[i].k_env]
        missing = [r for r in ROLES if not idx[r] and not (r == "env" and given_k_env)]
        if missing:
            notes.append(f"axis {ax!r}: no {', '.join(missing)} dataset(s); the axis is not in the plant")
            continue
        std: dict[str, Any] = {}
        try:
            mac, std["macro"] = mean_std(idx["macro"], ("K", "zeta", "fc_hz"), "lowpass2")
            mic, std["micro_active"] = mean_std(idx["micro_active"], ("K", "zeta", "fc_hz"), "lowpass2")
            macro = LowPass2.from_fc_hz(mac["K"], mac["zeta"], mac["fc_hz"])
            micro = LowPass2.from_fc_hz(mic["K"], mic["zeta"], mic["fc_hz"])
            variants_idx: dict[str, list[int]] = {}
            for i in idx["flexure"]:
                variants_idx.setdefault(specs[i].variant, []).append(i)
            fvars: dict[str, Flexure] = {}
            std["flexure_variants"] = {}
            for v, vi in variants_idx.items():
                fm, fs = mean_std(vi, ("m", "c", "k"), "flexure")
                fvars[v] = Flexure(**fm)
                std["flexure_variants"][v] = fs
            nominal = setup.get("default_flexure") if setup.get("default_flexure") in fvars else next(iter(fvars))
            std["flexure"] = std["flexure_variants"][nominal]
            referenced = list(dict.fromkeys(
                specs[i].k_env_from for i in idx["flexure"] if specs[i].k_env_from is not None))
            env_idx = [i for i in idx["env"] if specs[i].id in referenced] or idx["env"]
            if env_idx:
                em, std["env"] = mean_std(env_idx, ("k_env",), "stiffness")
                env_source = (f"mean of k_env_from datasets {', '.join(specs[i].id for i in env_idx)}"
                              if referenced else f"mean over all {len(env_idx)} stiffness dataset(s) of the axis")
            else:  # no stiffness dataset: the k_env the flexure datasets were identified with
                em = {"k_env": float(np.mean(given_k_env))}
                std["env"] = {"k_env": float(np.std(given_k_env, ddof=1)) if len(given_k_env) > 1 else 0.0}
                env_source = "mean of the k_env given to the flexure datasets (no stiffness dataset)"
            env = Environment(em["k_env"])
            macro_variants = []
            macro_locations = []
            for key, li in _by_location(specs, results, idx["macro"]).items():
                m, _ = mean_std(li, ("K", "zeta", "fc_hz"), "lowpass2")
                macro_variants.append(LowPass2.from_fc_hz(m["K"], m["zeta"], m["fc_hz"]))
                macro_locations.append(list(specs[li[0]].location) if specs[li[0]].location else None)
            env_map = []
            for key, li in _by_location(specs, results, idx["env"]).items():
                m, s = mean_std(li, ("k_env",), "stiffness")
                env_map.append({"location": list(specs[li[0]].location) if specs[li[0]].location else None,
                                "k_env": m["k_env"], "std": s["k_env"], "n": len(li),
                                "ids": [specs[i].id for i in li]})
            robot, robot_extra = _robot_interface(ax, setup, [results[i] for i in idx["macro"]], notes)
            if robot_extra:
                std["robot_latency"] = robot_extra
            axes[ax] = AxisPlant(
                robot=robot,
                macro=macro, micro_active=micro, flexure=fvars[nominal], env=env,
                rom_m=float(setup.get("rom_m", ROM_M)), v_max=float(setup.get("v_max", V_MAX)),
                macro_variants=tuple(macro_variants), flexure_variants=fvars,
                extra={"std": std, "env_map": env_map, "macro_locations": macro_locations,
                       "nominal_flexure": nominal, "env_source": env_source,
                       "n_datasets": {r: len(idx[r]) for r in ROLES},
                       **({} if _axis_contact(setup, ax) is None else {"contact_states": _axis_contact(setup, ax)})})
            notes.append(f"axis {ax!r}: env.k_env = {env_source}; nominal flexure {nominal!r}; "
                         f"std over datasets (estimator std for single datasets)")
        except PlantError as e:
            notes.append(f"axis {ax!r}: the identified values are not a physical plant ({e}); "
                         f"the axis is not in the plant")
    if not axes:
        return None, tuple(notes)
    meta = {"setup": setup.get("name", ""), "source": "mmtool identify",
            "manifest": manifest.path, "emulated": bool(setup.get("emulated", False)),
            "default_flexure": setup.get("default_flexure", "")}
    return Plant(axes=axes, meta=meta), tuple(notes)


def _robot_interface(axis: str, setup: Mapping[str, Any], macro: Sequence[Any],
                     notes: list[str]) -> tuple[RobotInterface | None, dict[str, Any]]:
    """The axis's robot interface from ``[setup]`` (``docs/identification.md``, the delay section).

    ``robot_delay_s = "auto"``: the latency is the mean over the macro sweeps of
    ``tau - (T_r - T_c) / 2`` (``tau`` the identified input delay, ``T_r`` the robot period,
    ``T_c`` the recordings' sample period; ``T_rec`` in its place when ``[setup] controller_period_s``
    differs from it, as for macro sweeps recorded on the robot's grid in a ROS 2 bag), rounded to
    whole ``T_c`` (``controller_period_s`` where given; the emulator and the
    tuner represent latencies in whole controller samples); the unrounded value and its std
    are returned for the summary.  No declared period or delay: ``None``.
    """
    decl = _axis_robot(setup, axis)
    taus = [(r.value("delay_s"), r.std("delay_s"), float(r.info.get("delay", {}).get("dt", math.nan)))
            for r in macro if "delay_s" in r.params]
    if not decl:
        if taus:
            notes.append(f"axis {axis!r}: the macro input delay was identified (mean "
                         f"{1e3 * float(np.mean([t[0] for t in taus])):.3g} ms) but [setup] declares no "
                         f"robot interface (robot_period_s, robot_delay_s): the plant has no robot "
                         f"interface; declare it to use the delay")
        return None, {}
    period = decl.get("robot_period_s")
    delay = decl.get("robot_delay_s", 0.0)
    if delay != "auto":
        return RobotInterface(period_s=period, delay_s=float(delay)), {}
    if not taus:
        raise PlantError(f"axis {axis!r}: robot_delay_s = \"auto\" needs macro datasets with an identified "
                         f"delay (delay = \"auto\"); give robot_delay_s in s or identify the macro delay")
    Trec = float(np.mean([t[2] for t in taus]))
    # the controller period latencies are rounded to: [setup] controller_period_s, else the
    # macro recordings' own period (a bag records the macro on the robot's grid, not the controller's)
    Tc = float(setup.get("controller_period_s", Trec))
    Tr = period if period is not None else Trec
    lat = [t[0] - 0.5 * (Tr - Trec) for t in taus]
    mean = float(np.mean(lat))
    sd = float(np.std(lat, ddof=1)) if len(lat) > 1 else float(taus[0][1])
    rounded = max(0.0, round(mean / Tc)) * Tc
    rec = "" if Trec == Tc else f", recorded at T_rec {1e3 * Trec:g} ms"
    formula = "tau - (T_r - T_c)/2" if Trec == Tc else "tau - (T_r - T_rec)/2"
    notes.append(f"axis {axis!r}: robot latency from {len(lat)} macro sweep(s): mean of {formula} = "
                 f"{1e3 * mean:.4g} +- {1e3 * sd:.2g} ms (T_r {1e3 * Tr:g} ms{rec}, T_c {1e3 * Tc:g} ms), rounded "
                 f"to {1e3 * rounded:g} ms (whole controller samples of {1e3 * Tc:g} ms: the emulator and the "
                 f"tuner represent latencies so)")
    return (RobotInterface(period_s=period, delay_s=rounded),
            {"delay_s": mean, "std_s": sd, "rounded_s": rounded, "controller_period_s": Tc,
             "robot_period_s": Tr, "n": len(lat)})


@dataclass(frozen=True)
class CheckOutcome:
    """Result of one ``[[expect]]`` check."""

    expect: ExpectSpec
    actual: float
    passed: bool

    @property
    def error(self) -> float:
        return self.actual - self.expect.value

    @property
    def rel_error(self) -> float:
        return self.error / abs(self.expect.value) if self.expect.value != 0 else float("inf")

    def describe(self) -> str:
        e = self.expect
        tol = " or ".join(x for x in (f"rel_tol {e.rel_tol:g}" if e.rel_tol is not None else "",
                                      f"abs_tol {e.abs_tol:g}" if e.abs_tol is not None else "") if x)
        who = "/".join(x for x in (e.axis, e.role, e.variant) if x)
        return (f"{'PASS' if self.passed else 'FAIL'} {who} {e.param} = {self.actual:.6g}, expected "
                f"{e.value:.6g} ({tol}; relative error {self.rel_error:+.3g})")

    def to_dict(self) -> dict[str, Any]:
        d = self.expect.to_dict()
        d.update(actual=self.actual, error=self.error, rel_error=self.rel_error, passed=self.passed)
        return d


def evaluate_checks(expects: Sequence[ExpectSpec], groups: Sequence[GroupSummary]) -> tuple[CheckOutcome, ...]:
    """Compare each expectation with the aggregated mean of its group."""
    by = {(g.axis, g.role, g.variant): g for g in groups}
    out = []
    for e in expects:
        g = by[(e.axis, e.role, e.variant)]
        actual = g.mean(e.param)
        err = abs(actual - e.value)
        ok = ((e.abs_tol is not None and err <= e.abs_tol)
              or (e.rel_tol is not None and err <= e.rel_tol * abs(e.value)))
        out.append(CheckOutcome(expect=e, actual=float(actual), passed=bool(ok and math.isfinite(actual))))
    return tuple(out)


def compare_with_truth(plant: Plant, truth: Plant) -> tuple[dict[str, Any], ...]:
    """Relative errors of the identified plant against the truth, per axis/role/variant/parameter."""
    out: list[dict[str, Any]] = []

    def add(axis, role, variant, values, ref):
        for k, t in ref.items():
            if k in values:
                v = values[k]
                out.append({"axis": axis, "role": role, "variant": variant, "param": k, "truth": t,
                            "identified": v, "rel_error": (v - t) / t if t != 0 else float("nan")})

    for name, ax in plant.axes.items():
        if name not in truth.axes:
            continue
        tr = truth.axes[name]
        add(name, "macro", "", ax.macro.to_dict(), tr.macro.to_dict())
        add(name, "micro_active", "", ax.micro_active.to_dict(), tr.micro_active.to_dict())
        for v, f in ax.flexure_variants.items():
            if v in tr.flexure_variants:
                add(name, "flexure", v, f.to_dict(), tr.flexure_variants[v].to_dict())
        add(name, "env", "", ax.env.to_dict(), tr.env.to_dict())
    return tuple(out)


@dataclass(frozen=True)
class ManifestResult:
    """Everything :func:`identify_manifest` found.

    Attributes
    ----------
    manifest : Manifest
    results : mapping dataset id -> IdentResult (manifest order)
    groups : tuple of GroupSummary (mean +- std per (axis, role, variant))
    plant : Plant or None (None if no axis has all four roles)
    checks : tuple of CheckOutcome
    notes : tuple of str (incomplete axes, rules applied)
    truth_errors : tuple of dict
        With ``[setup] truth`` (emulated data): identified plant vs the truth per parameter,
        ``{axis, role, variant, param, truth, identified, rel_error}``.
    traces : tuple of mmtool.contract.ReportTrace
        What the report draws of each ``(axis, role, variant)`` group of dynamic models (its
        first dataset's decimated time series, H1 FRF, and the group's models), in group order
        (:mod:`mmtool.sysid.report_trace`).
    """

    manifest: Manifest
    results: Mapping[str, Any]
    groups: tuple[GroupSummary, ...]
    plant: Plant | None
    checks: tuple[CheckOutcome, ...] = ()
    notes: tuple[str, ...] = ()
    truth_errors: tuple[Mapping[str, Any], ...] = ()
    traces: tuple[Any, ...] = ()

    @property
    def max_truth_error(self) -> Mapping[str, Any] | None:
        """The entry of :attr:`truth_errors` with the largest |relative error| (None without truth)."""
        if not self.truth_errors:
            return None
        return max(self.truth_errors, key=lambda e: abs(e["rel_error"]))

    @property
    def failed_checks(self) -> tuple[CheckOutcome, ...]:
        return tuple(c for c in self.checks if not c.passed)

    @property
    def warnings(self) -> tuple[str, ...]:
        """Warnings of every dataset, prefixed with its id, and non-convergence."""
        out = []
        for id_, r in self.results.items():
            if not r.converged:
                out.append(f"{id_}: did not converge ({r.message})")
            out.extend(f"{id_}: {w}" for w in r.warnings)
        return tuple(out)

    def group(self, axis: str, role: str, variant: str = "") -> GroupSummary:
        for g in self.groups:
            if (g.axis, g.role, g.variant) == (axis, role, variant):
                return g
        raise KeyError((axis, role, variant))

    def to_dict(self) -> dict[str, Any]:
        specs = {d.id: d for d in self.manifest.datasets}
        return {
            "manifest": self.manifest.path,
            "setup": dict(self.manifest.setup),
            "datasets": [{**specs[i].to_dict(), "result": r.to_dict()} for i, r in self.results.items()],
            "groups": [g.to_dict() for g in self.groups],
            "checks": [c.to_dict() for c in self.checks],
            "checks_passed": sum(c.passed for c in self.checks),
            "checks_failed": len(self.failed_checks),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "truth_errors": [dict(e) for e in self.truth_errors],
            "plant": self.plant.to_dict() if self.plant is not None else None,
            "axes_tf": ({a: ax.transfer_functions() for a, ax in self.plant.axes.items()}
                        if self.plant is not None else {}),
            "report_traces": [t.to_dict() for t in self.traces],
        }


def identify_manifest(path: str | os.PathLike, *, jobs: int = 1,
                      progress: Progress | None = None) -> ManifestResult:
    """Identify every dataset of a manifest, aggregate, build the plant, evaluate the checks.

    Parameters
    ----------
    path : str or path-like
        The manifest TOML.
    jobs : int, default 1
        Worker processes (``0``: one per CPU).  Results are identical for any ``jobs``.
    progress : callable, optional
        ``progress("identify datasets", done, total)``.

    Raises
    ------
    PlantError
        An invalid manifest (see :func:`read_manifest`).
    DataError, ConvergenceError, ...
        The first failing dataset in manifest order, its message prefixed with the manifest
        and the dataset id.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise OptionError(f"jobs (--jobs): expected an integer >= 0 (0 = one per CPU), got {jobs!r}")
    if jobs == 0:
        jobs = os.cpu_count() or 1
    m = read_manifest(path)
    total = len(m.datasets)
    report(progress, "identify datasets", 0, total)
    # phase 1: stiffness and lowpass2 datasets (independent); phase 2: flexure datasets, which
    # may take k_env (and its std) from a stiffness dataset of phase 1
    first = [d for d in m.datasets if d.model != "flexure"]
    flex = [d for d in m.datasets if d.model == "flexure"]
    results: dict[str, Any] = {}
    traces: dict[str, Any] = {}
    # the first dataset of each group of dynamic models carries what the report draws
    firsts: dict[tuple[str, str, str], str] = {}
    for d in m.datasets:
        if d.model in ("lowpass2", "flexure"):
            firsts.setdefault(d.group, d.id)
    want = set(firsts.values())
    pool = _pool(min(jobs, total)) if jobs > 1 and total > 1 else None
    try:
        rs1 = _run([(d, None, 0.0, d.id in want) for d in first], pool, Path(m.path), progress, 0, total)
        results.update((d.id, r) for d, (r, _) in zip(first, rs1))
        traces.update((d.id, tr) for d, (_, tr) in zip(first, rs1) if tr is not None)
        tasks = []
        for d in flex:
            if d.k_env_from is not None:
                ref = results[d.k_env_from]
                tasks.append((d, ref.value("k_env"), float(ref.std("k_env")), d.id in want))
            else:
                tasks.append((d, d.k_env, 0.0, d.id in want))
        rs2 = _run(tasks, pool, Path(m.path), progress, len(first), total)
        results.update((d.id, r) for d, (r, _) in zip(flex, rs2))
        traces.update((d.id, tr) for d, (_, tr) in zip(flex, rs2) if tr is not None)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    ordered = {d.id: results[d.id] for d in m.datasets}
    rs = list(ordered.values())
    groups = aggregate_results(m.datasets, rs)
    plant, notes = build_plant(m, rs)
    checks = evaluate_checks(m.expects, groups)
    truth_errors: tuple[dict[str, Any], ...] = ()
    if plant is not None and m.setup.get("truth"):
        from ..contract import load_plant

        truth_errors = compare_with_truth(plant, load_plant(m.setup["truth"]))
    group_traces = []
    for g, id_ in firsts.items():
        members = [d.id for d in m.datasets if d.group == g]
        models = tuple((i, *(np.asarray(c, dtype=float) for c in ordered[i].num_den())) for i in members)
        group_traces.append(replace(traces[id_], n_datasets=len(members), models=models))
    return ManifestResult(manifest=m, results=ordered, groups=groups, plant=plant, checks=checks,
                          notes=notes, truth_errors=truth_errors, traces=tuple(group_traces))
