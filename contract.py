"""The file contract: every JSON file an mmtool command writes, and how commands read it back.

One place for the formats (``docs/contract.md`` section 4), so that whatever one command
writes the next one accepts:

=================  =======================================  ========================================
file               written by                               read by
=================  =======================================  ========================================
plant JSON         ``identify MANIFEST --json``, ``run``,   ``tune``, ``experiment``, ``report``,
                   ``emulate identification`` (truth.json)  ``emulate``, a manifest's ``truth``:
                                                            :func:`load_plant`
identify JSON      ``identify lowpass2|flexure|stiffness``  :func:`read_identify_fit`
(one fit)          ``--json``
identify JSON      ``identify MANIFEST --report-json``,     ``report --identify``:
(manifest)         ``run`` (identify.json)                  :func:`read_identify_results`
tune JSON          ``tune --json`` (one axis or ``--axis``  ``report --tune``: :func:`read_tune`;
                   ``all``), ``run``                        ``experiment``: :func:`read_gains`
gains JSON         a tune JSON, or by hand                  ``experiment``: :func:`read_gains`
experiments JSON   ``experiment --json``, ``run``           ``report --experiments``:
                                                            :func:`read_experiments`
=================  =======================================  ========================================

Infinite values: JSON has no ``inf``.  In memory a damping of an infinite damper (a zero
force gain) is ``inf``; the writers here (through :func:`mmtool.io.write_json`) write it as
``null``, and the readers turn ``null`` back into ``inf`` through the one gains validator,
:func:`mmtool.architectures.registry.check_gains`.  The emulator option ``macro_v_max``
(:data:`CONFIG_INF_KEYS`) is read back the same way: ``null`` = no clip = ``inf``.  Nowhere
else does mmtool turn ``null`` into ``inf``.

Every reader refuses a malformed file with one-line :class:`~mmtool.errors.DataError`
naming the file and the key.  The writers validate the gains they write, so a file they
write is one the readers accept.

Layer: above :mod:`mmtool.models`, :mod:`mmtool.io` and :mod:`mmtool.architectures`, below
:mod:`mmtool.sysid`, :mod:`mmtool.tuning`, :mod:`mmtool.emulator` and :mod:`mmtool.reports`;
result objects are taken by their ``to_dict()``.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .architectures.registry import check_gains, names as known_architectures
from .errors import DataError, OptionError, PlantError
from .io import read_json, write_json
from .models import Plant

__all__ = ["load_plant", "save_plant",
           "write_identify_fit", "read_identify_fit", "write_identify_results", "read_identify_results",
           "identify_fit_document",
           "tune_document", "write_tune", "TuneFile", "read_tune", "GainsFile", "read_gains",
           "experiments_document", "write_experiments", "read_experiments", "CONFIG_INF_KEYS", "ReportTrace"]

#: Keys of the emulator options (``"config"`` of an experiments JSON and of every result's
#: ``settings``) whose ``null`` means ``inf``.
CONFIG_INF_KEYS = ("macro_v_max",)


def _as_dict(obj: Any) -> Any:
    """``obj.to_dict()`` for a result object, the object itself otherwise."""
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return obj.to_dict()
    return obj


def _object(d: Any, src: str, what: str, fix: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise DataError(f"{src}: expected a JSON object ({what}), got {type(d).__name__}; {fix}")
    return d


def _gains(arch: str, gains: Any, source: str) -> dict[str, float]:
    """Validated gains (``null`` damping -> ``inf``); a bad file content is a DataError."""
    try:
        return check_gains(arch, gains, source=source)
    except OptionError as e:
        raise DataError(str(e)) from None


def _restored(raw: Mapping[str, Any], valid: Mapping[str, float]) -> dict[str, Any]:
    """``raw`` with its contract keys replaced by their validated values (order and extra keys kept)."""
    return {k: valid.get(k, v) for k, v in raw.items()}


# --------------------------------------------------------------------------- plant JSON

def load_plant(path: str | os.PathLike) -> Plant:
    """Read and validate a plant JSON file (:meth:`mmtool.models.Plant.from_dict`).

    Parameters
    ----------
    path : path-like
        ``{"axes": {axis: {...}}, ...}``; other top-level keys are kept as ``Plant.meta``.

    Raises
    ------
    DataError
        Missing, empty or malformed file.
    PlantError
        An incomplete or unphysical plant, or a value refused by the plausible ranges
        (:data:`mmtool.limits.PLANT`, docs/errors.md); the message names the key.
    """
    from .limits import check_plant

    d = read_json(path, "plant JSON")
    try:
        plant = Plant.from_dict(d, source=str(path))
    except PlantError:
        raise
    except (TypeError, ValueError) as e:  # pragma: no cover - defensive
        raise PlantError(f"{path}: {e}") from None
    check_plant(plant, str(path))  # a value outside the plausible ranges that no design can mean (limits.py)
    return plant


def save_plant(path: str | os.PathLike, plant: Plant) -> Path:
    """Write a plant JSON atomically (``plant.to_dict()``)."""
    return write_json(path, plant.to_dict())


# --------------------------------------------------------------------------- identify JSON

def write_identify_fit(path: str | os.PathLike, result: Any, *, data: Sequence[Mapping[str, Any]],
                       notes: Sequence[str], frf_check: Sequence[Mapping[str, Any]] | None = None) -> Path:
    """Write the JSON of one ``mmtool identify lowpass2|flexure|stiffness`` fit.

    Parameters
    ----------
    result : IdentResult or its ``to_dict()``
        The fit: ``model``, ``params``, ``std``, metrics, ...
    data : sequence of mapping
        One entry per recording (path, columns, samples, sample period [s]).
    notes : sequence of str
        What was done to the data (e.g. resampling).
    frf_check : sequence of mapping, optional
        The nonparametric cross-check per recording (key left out when None).
    """
    return write_json(path, identify_fit_document(result, data=data, notes=notes, frf_check=frf_check))


def identify_fit_document(result: Any, *, data: Sequence[Mapping[str, Any]], notes: Sequence[str],
                          frf_check: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The JSON document :func:`write_identify_fit` writes (also the content of ``--mat``)."""
    d = dict(_as_dict(result))
    d["data"] = list(data)
    d["notes"] = list(notes)
    if frf_check is not None:
        d["frf_check"] = list(frf_check)
    return d


class IdentifyFitDocument(dict):
    """The JSON document of one identify fit as read back (:func:`read_identify_fit`): a ``dict``
    of its keys (section 4.2 of ``docs/contract.md``) that also converts, like the fit it was
    written from (:meth:`mmtool.sysid.ident_result.IdentResult.to_control`)."""

    def to_control(self, *, input: str = "u", output: str = "y"):
        """The identified model (``num`` / ``den``, SI units) as a :class:`control.TransferFunction`
        with named signals.  A fitted input delay (``params.delay_s``) is not part of it; a
        stiffness fit gives its static gain ``k_env`` [N/m]."""
        import control

        if "num" in self and "den" in self:
            num, den = self["num"], self["den"]
        elif self.get("model") == "stiffness" and "k_env" in self["params"]:
            num, den = [float(self["params"]["k_env"])], [1.0]
        else:
            raise DataError("identify fit: no 'num'/'den' to convert (written by an mmtool before they were "
                            "added); rerun mmtool identify ... --json")
        return control.tf([float(v) for v in num], [float(v) for v in den], inputs=[input], outputs=[output])


def read_identify_fit(path: str | os.PathLike) -> IdentifyFitDocument:
    """Read the JSON of one identify fit (:func:`write_identify_fit`); checks ``model`` and ``params``.

    Returns a dict of the document's keys with :meth:`~IdentifyFitDocument.to_control`."""
    src = str(path)
    fix = "give the file of mmtool identify lowpass2|flexure|stiffness --json"
    d = _object(read_json(path, "identify JSON"), src, "one identify fit", fix)
    for key in ("model", "params"):
        if key not in d:
            raise DataError(f"{src}: not an identify fit (no {key!r} key); {fix}")
    if not isinstance(d["params"], Mapping):
        raise DataError(f"{src}: key 'params' must be an object of parameter -> value; {fix}")
    _check_tf_keys(d, f"{src}: ", fix)
    return IdentifyFitDocument(d)


def _check_tf_keys(d: Mapping[str, Any], pre: str, fix: str) -> None:
    """The optional ``num``, ``den`` (lists of numbers, ``den`` non-empty) and ``param_cov``
    (``{names, matrix, units}``, a square matrix over ``names``) of an identify result."""
    for key in ("num", "den"):
        if key in d and (_numbers(d[key], f"{pre}{key}", None, fix) == 0 and key == "den"):
            raise DataError(f"{pre}den: must not be empty; {fix}")
    if d.get("param_cov") is not None:
        pc = _keyed_object(d["param_cov"], f"{pre}param_cov", ("names", "matrix"), fix)
        names = pc["names"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise DataError(f"{pre}param_cov.names: must be a list of parameter names; {fix}")
        m = pc["matrix"]
        if not isinstance(m, list) or len(m) != len(names):
            raise DataError(f"{pre}param_cov.matrix: must be a list of {len(names)} rows (one per name); {fix}")
        for i, row in enumerate(m):
            _numbers(row, f"{pre}param_cov.matrix[{i}]", len(names), fix)


def write_identify_results(path: str | os.PathLike, result: Any) -> Path:
    """Write the per-dataset results of a manifest (``ManifestResult.to_dict()``):
    ``manifest, setup, datasets, groups, checks, ..., plant``."""
    return write_json(path, _as_dict(result))


def read_identify_results(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``mmtool identify MANIFEST --report-json`` output (:func:`write_identify_results`).

    Checks ``datasets`` (a list of objects), the ``plant`` it carries (a plant JSON, or null)
    and, if present, ``report_traces`` (a list of
    :class:`ReportTrace` JSON objects; a file without the key, an
    older mmtool's, is accepted and its report says the traces are missing).

    Raises
    ------
    DataError, PlantError
        Not such a file; the message names the file and the key.
    """
    src = str(path)
    fix = "give the file of mmtool identify MANIFEST.toml --report-json RESULTS.json"
    d = read_json(path, "identification results JSON")
    if not isinstance(d, Mapping) or "datasets" not in d:
        raise DataError(f"{src}: not an identification results file (no 'datasets' key); {fix}")
    ds = d["datasets"]
    if not isinstance(ds, list) or not all(isinstance(x, Mapping) for x in ds):
        raise DataError(f"{src}: key 'datasets' must be a list of objects (one per dataset); {fix}")
    if d.get("plant") is not None:
        Plant.from_dict(d["plant"], source=f"{src}: plant")
    for i, x in enumerate(ds):
        if isinstance(x.get("result"), Mapping):
            _check_tf_keys(x["result"], f"{src}: datasets[{i}].result.", fix)
    for i, g in enumerate(d.get("groups") or []):
        if isinstance(g, Mapping):
            _check_tf_keys(g, f"{src}: groups[{i}].", fix)
    if "axes_tf" in d:
        axes = d["axes_tf"]
        if not isinstance(axes, Mapping):
            raise DataError(f"{src}: key 'axes_tf' must be an object of axis -> blocks; {fix}")
        for a, blocks in axes.items():
            if not isinstance(blocks, Mapping):
                raise DataError(f"{src}: axes_tf.{a} must be an object of block -> {{input, output, num, den}}; {fix}")
            for name, t in blocks.items():
                t = _keyed_object(t, f"{src}: axes_tf.{a}.{name}", ("input", "output", "num", "den"), fix)
                _check_tf_keys(t, f"{src}: axes_tf.{a}.{name}.", fix)
    if "report_traces" in d:
        tr = d["report_traces"]
        if not isinstance(tr, list):
            raise DataError(f"{src}: key 'report_traces' must be a list of objects (one per group); {fix}")
        for i, t in enumerate(tr):
            ReportTrace.from_dict(t, source=f"{src}: report_traces[{i}]")
    return dict(d)


# --------------------------------------------------------------------------- report traces

_TRACE_ARRAYS = ("t", "y", "y_sim", "zoom_t", "zoom_y", "zoom_y_sim", "f_hz", "H_abs", "phase_deg", "coherence")


def _ro(a: Any) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ReportTrace:
    """The stored signals and models of one identified group, as the report draws them
    (``report_traces`` of the manifest results JSON; built by
    :func:`mmtool.sysid.report_trace.report_trace`, which describes how).

    Attributes
    ----------
    dataset : str
        Id of the dataset the signals are from (the group's first in manifest order).
    axis, role, variant, model : str
        The group (``role`` and ``model`` as in the manifest).
    n_datasets : int
        Datasets in the group.
    dt : float
        Sample period of the recording [s].
    intersample : str
        ``"zoh"`` / ``"foh"``: how the models are sampled to compare with the FRF.
    fit_percent : float
        Simulation Fit% of this dataset [%].
    t : ndarray
        Times of the envelope points [s] (two per bucket).
    y, y_sim : ndarray
        Envelope of the measured and of the simulated output (output unit).
    zoom_t, zoom_y, zoom_y_sim : ndarray
        The zoom window at the full rate: times [s], measured and simulated output.
    f_hz : ndarray
        FRF frequencies inside ``f_range_hz`` [Hz].
    H_abs : ndarray
        ``|H1|`` (output unit per input unit).
    phase_deg : ndarray
        Phase of H1 on the model's branch [deg].
    coherence : ndarray
        Magnitude-squared coherence [-].
    min_coherence : float
        Coherence threshold of the band.
    f_range_hz : (float, float)
        Frequency range the Bode figure shows [Hz].
    models : tuple of (str, ndarray, ndarray)
        ``(dataset id, num, den)`` of every dataset of the group, this one first.
    """

    dataset: str
    axis: str
    role: str
    variant: str
    model: str
    n_datasets: int
    dt: float
    intersample: str
    fit_percent: float
    t: np.ndarray
    y: np.ndarray
    y_sim: np.ndarray
    zoom_t: np.ndarray
    zoom_y: np.ndarray
    zoom_y_sim: np.ndarray
    f_hz: np.ndarray
    H_abs: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray
    min_coherence: float
    f_range_hz: tuple[float, float]
    models: tuple[tuple[str, np.ndarray, np.ndarray], ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {k: getattr(self, k) for k in ("dataset", "axis", "role", "variant", "model",
                                                           "n_datasets", "dt", "intersample", "fit_percent")}
        d.update({k: getattr(self, k).tolist() for k in _TRACE_ARRAYS})
        d["min_coherence"] = self.min_coherence
        d["f_range_hz"] = list(self.f_range_hz)
        d["models"] = [{"id": i, "num": n.tolist(), "den": de.tolist()} for i, n, de in self.models]
        return d

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "report trace") -> "ReportTrace":
        """Rebuild from :meth:`to_dict` JSON.

        Raises
        ------
        DataError
            A key is missing or of the wrong type, or arrays that belong together differ in length;
            the message names ``source`` and the key.
        """
        fix = "rerun mmtool identify MANIFEST.toml --report-json RESULTS.json"
        if not isinstance(d, Mapping):
            raise DataError(f"{source}: expected an object, got {type(d).__name__}; {fix}")

        def get(key, kind):
            if key not in d:
                raise DataError(f"{source}: key {key!r} missing; {fix}")
            v = d[key]
            try:
                if kind == "array":
                    a = np.asarray([math.nan if x is None else x for x in v], dtype=float)
                    if a.ndim != 1:
                        raise ValueError
                    return _ro(a)
                if kind == "float":
                    return math.nan if v is None else float(v)
                if kind == "int":
                    return int(v)
                return str(v)
            except (TypeError, ValueError):
                raise DataError(f"{source}: key {key!r}: expected {'a list of numbers' if kind == 'array' else 'a ' + kind}"
                                f", got {v!r:.60}; {fix}") from None

        kw: dict[str, Any] = {k: get(k, "str") for k in ("dataset", "axis", "role", "variant", "model",
                                                          "intersample")}
        kw.update(n_datasets=get("n_datasets", "int"), dt=get("dt", "float"), fit_percent=get("fit_percent", "float"),
                  min_coherence=get("min_coherence", "float"))
        kw.update({k: get(k, "array") for k in _TRACE_ARRAYS})
        fr = get("f_range_hz", "array")
        if fr.size != 2:
            raise DataError(f"{source}: key 'f_range_hz': expected [f_lo, f_hi] in Hz; {fix}")
        kw["f_range_hz"] = (float(fr[0]), float(fr[1]))
        for keys in (("t", "y", "y_sim"), ("zoom_t", "zoom_y", "zoom_y_sim"),
                     ("f_hz", "H_abs", "phase_deg", "coherence")):
            n = {kw[k].size for k in keys}
            if len(n) != 1:
                raise DataError(f"{source}: keys {', '.join(keys)} must have one length, got "
                                f"{', '.join(str(kw[k].size) for k in keys)}; {fix}")
        if not (kw["dt"] > 0):
            raise DataError(f"{source}: key 'dt': must be a positive sample period in s; {fix}")
        ms = d.get("models", [])
        if not isinstance(ms, list) or not all(isinstance(m, Mapping) for m in ms):
            raise DataError(f"{source}: key 'models': expected a list of {{id, num, den}}; {fix}")
        models = []
        for j, m in enumerate(ms):
            try:
                num = _ro(np.asarray(m["num"], dtype=float))
                den = _ro(np.asarray(m["den"], dtype=float))
            except (KeyError, TypeError, ValueError):
                raise DataError(f"{source}: models[{j}]: expected {{id, num, den}} with lists of numbers; "
                                f"{fix}") from None
            models.append((str(m.get("id", "")), num, den))
        kw["models"] = tuple(models)
        return cls(**kw)



# --------------------------------------------------------------------------- tune JSON

def tune_document(results: Mapping[str, Any], *, arch: str, method: str, all_axes: bool = False) -> dict[str, Any]:
    """The tune JSON of ``results`` (axis -> TuneResult or its ``to_dict()``).

    One axis (and ``all_axes`` False): that result's JSON ``{"arch", "axis", "gains", ...}``.
    Otherwise the ``--axis all`` form ``{"arch", "method", "axes": {axis: result}}``.

    Raises
    ------
    OptionError
        No result, or gains the validator refuses (a file the readers would refuse is not written).
    """
    if not results:
        raise OptionError(f"tune JSON of {arch!r}: no tune result to write")
    docs = {str(a): _as_dict(r) for a, r in results.items()}
    for a, r in docs.items():
        check_gains(arch, r.get("gains"), source=f"tune result of {arch!r}, axis {a} (gains)")
    if len(docs) == 1 and not all_axes:
        return next(iter(docs.values()))
    return {"arch": arch, "method": method, "axes": docs}


def write_tune(path: str | os.PathLike, results: Mapping[str, Any], *, arch: str, method: str,
               all_axes: bool = False) -> Path:
    """Write :func:`tune_document` atomically (an infinite damper as ``null``)."""
    return write_json(path, tune_document(results, arch=arch, method=method, all_axes=all_axes))


def _tune_entries(d: Any, src: str, *, fix: str) -> tuple[str, bool, dict[str, Mapping[str, Any]],
                                                         dict[str, dict[str, float]]]:
    """Of a tune or gains JSON: ``(arch, axes form?, {axis or "*": entry}, {axis or "*": gains})``,
    each entry with its gains validated (``null`` damping -> ``inf``)."""
    d = _object(d, src, "with 'arch' and 'gains', a mmtool tune result", fix)
    if "arch" not in d:
        raise DataError(f"{src}: not a tune result (no 'arch' key); {fix}")
    arch = d["arch"]
    if arch not in known_architectures():
        raise DataError(f"{src}: key 'arch' must be one of {', '.join(known_architectures())}, got {arch!r}; {fix}")
    if "axes" in d and "gains" not in d:
        axes = d["axes"]
        if not isinstance(axes, Mapping) or not axes:
            raise DataError(f"{src}: 'axes' must map axis names to tune results; {fix}")
        raw = {}
        for ax, r in axes.items():
            if not isinstance(r, Mapping) or "gains" not in r:
                raise DataError(f"{src}: axes.{ax} has no 'gains'; {fix}")
            raw[str(ax)] = (r, f"{src} (axes.{ax}.gains)")
        axes_form = True
    elif "gains" not in d:
        raise DataError(f"{src}: missing key 'gains' (have: {', '.join(map(str, d))}); {fix}")
    else:
        raw = {str(d.get("axis", "*")): (d, f"{src} (gains)")}
        axes_form = False
    entries, gains = {}, {}
    for ax, (r, where) in raw.items():
        gains[ax] = _gains(arch, r["gains"], where)
        entries[ax] = {**r, "gains": _restored(r["gains"], gains[ax])}
    return arch, axes_form, entries, gains


@dataclass(frozen=True)
class TuneFile:
    """A tune JSON as read by :func:`read_tune`.

    Attributes
    ----------
    path : str
        The file.
    arch : str
        Architecture.
    method : str
        ``"hinf"`` or ``"manual"`` (of the first axis when the axes differ).
    axes_form : bool
        True for the ``--axis all`` form.
    results : mapping str -> dict
        Axis -> tune result JSON with its gains validated (``null`` damping -> ``inf``); in
        the axes form each result has its ``axis`` key.
    """

    path: str
    arch: str
    method: str
    axes_form: bool
    results: Mapping[str, Mapping[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "arch": self.arch, "method": self.method, "axes_form": self.axes_form,
                "results": {a: dict(r) for a, r in self.results.items()}}


def read_tune(path: str | os.PathLike) -> TuneFile:
    """Read a ``mmtool tune --json`` result (one axis or ``--axis all``) with its weights, as the
    report needs it.

    Raises
    ------
    DataError
        Not a tune result, an unknown architecture, gains the validator refuses, an entry
        without ``weights``; the message names the file and the key.
    """
    src = str(path)
    fix = "give the file of mmtool tune --json"
    d = read_json(path, "tune JSON")
    arch, axes_form, entries, _ = _tune_entries(d, src, fix=fix)
    results: dict[str, Mapping[str, Any]] = {}
    for ax, r in entries.items():
        where = f"axes.{ax}" if axes_form else "the result"
        if "weights" not in r:
            raise DataError(f"{src}: a tune result needs 'gains' and 'weights' ({where} has: "
                            f"{', '.join(map(str, r))}); {fix}")
        pre = f"{src}: {'axes.' + ax + '.' if axes_form else ''}"
        if r.get("curves") is not None:
            _check_curves(r["curves"], f"{pre}curves",
                          "rerun mmtool tune to rewrite the file (or delete the key 'curves')")
        _check_interface_keys(r, pre, "rerun mmtool tune to rewrite the file")
        results[ax] = dict(r, axis=r.get("axis", ax)) if axes_form else r
    first = next(iter(results.values()))
    method = str(d.get("method", first.get("method", "hinf")))
    return TuneFile(path=src, arch=arch, method=method, axes_form=axes_form, results=results)


#: Channels a tune JSON's ``curves`` may have (``e_F`` always; ``x_err``, ``u_a`` with a micro).
CURVE_CHANNELS = ("e_F", "x_err", "u_a")

#: Loops of a tune JSON's ``margins`` and ``curves.loops``: broken at the macro command ``u_M``
#: (``macro``) and at the micro command ``u_a`` (``micro``, not for an architecture that holds the micro).
MARGIN_LOOPS = ("macro", "micro")


def _numbers(v: Any, where: str, n: int | None, fix: str) -> int:
    """Check a list of numbers (``null`` allowed: a non-finite value) of length ``n``; its length."""
    if not isinstance(v, list) or not all(x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))
                                          for x in v):
        raise DataError(f"{where}: must be a list of numbers; {fix}")
    if n is not None and len(v) != n:
        raise DataError(f"{where}: has {len(v)} values, expected {n} (one per point of its grid); {fix}")
    return len(v)


def _keyed_object(v: Any, where: str, keys: Sequence[str], fix: str) -> Mapping[str, Any]:
    """``v`` if it is an object with every one of ``keys``; else one line naming ``where``."""
    if not isinstance(v, Mapping):
        raise DataError(f"{where}: must be an object{' with ' + ', '.join(keys) if keys else ''}; {fix}")
    miss = [k for k in keys if k not in v]
    if miss:
        raise DataError(f"{where}: missing key(s) {', '.join(miss)}; {fix}")
    return v


def _check_curves(c: Any, where: str, fix: str) -> None:
    """Validate the ``curves`` of a tune result (written by ``TuneCurves.to_dict``): keys and
    lengths.  A file without ``curves`` (an older mmtool's) is accepted; the report says so."""
    def obj(v: Any, w: str, keys: Sequence[str]) -> Mapping[str, Any]:
        return _keyed_object(v, w, keys, fix)

    c = obj(c, where, ("f_hz", "F", "channels", "step"))
    n = _numbers(c["f_hz"], f"{where}.f_hz", None, fix)
    if n < 2:
        raise DataError(f"{where}.f_hz: needs at least 2 frequencies, got {n}; {fix}")
    F = obj(c["F"], f"{where}.F", ("mag", "phase_deg", "bandwidth_hz", "bandwidth_mag"))
    for k in ("mag", "phase_deg"):
        _numbers(F[k], f"{where}.F.{k}", n, fix)
    for k in ("bandwidth_hz", "bandwidth_mag"):
        _numbers([F[k]], f"{where}.F.{k}", 1, fix)
    ch = obj(c["channels"], f"{where}.channels", ("e_F",))
    for k, v in ch.items():
        if k not in CURVE_CHANNELS:
            raise DataError(f"{where}.channels: unknown channel {k!r}; use {', '.join(CURVE_CHANNELS)}; {fix}")
        v = obj(v, f"{where}.channels.{k}", ("response", "bound"))
        for part in ("response", "bound"):
            _numbers(v[part], f"{where}.channels.{k}.{part}", n, fix)
    st = obj(c["step"], f"{where}.step", ("F_step", "t_s", "F", "xp"))
    _numbers([st["F_step"]], f"{where}.step.F_step", 1, fix)
    nt = _numbers(st["t_s"], f"{where}.step.t_s", None, fix)
    for k in ("F", "xp"):
        _numbers(st[k], f"{where}.step.{k}", nt, fix)
    if c.get("loops") is not None:  # the sampled loops' frequency responses (absent in older files)
        loops = obj(c["loops"], f"{where}.loops", ())
        for k, v in loops.items():
            if k not in MARGIN_LOOPS:
                raise DataError(f"{where}.loops: unknown loop {k!r}; use {', '.join(MARGIN_LOOPS)}; {fix}")
            v = obj(v, f"{where}.loops.{k}", ("f_hz", "re", "im"))
            nl = _numbers(v["f_hz"], f"{where}.loops.{k}.f_hz", None, fix)
            if nl < 2:
                raise DataError(f"{where}.loops.{k}.f_hz: needs at least 2 frequencies, got {nl}; {fix}")
            for part in ("re", "im"):
                _numbers(v[part], f"{where}.loops.{k}.{part}", nl, fix)


def _check_interface_keys(r: Mapping[str, Any], pre: str, fix: str) -> None:
    """Validate the robot interface and margin keys of a tune result when present (``robot``,
    ``interface_model``, ``margins``, ``margins_stable``, ``margins_spectral_radius``,
    ``min_delay_margin_s``, ``min_delay_margin_micro_s``, ``margins_worst_variant``; written by ``TuneResult.to_dict``).  A file
    without them (an older mmtool's) is accepted; the report says so.  ``pre`` is
    ``"FILE: "`` or ``"FILE: axes.AXIS."``."""
    def number(v: Any, key: str, *, null: bool = True) -> None:
        ok = (v is None and null) or (isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and (v is None or math.isfinite(v)))
        if not ok:
            raise DataError(f"{pre}{key}: must be a number{' or null' if null else ''}, got {v!r}; {fix}")

    def boolean(v: Any, key: str) -> None:
        if not isinstance(v, bool):
            raise DataError(f"{pre}{key}: must be true or false, got {v!r}; {fix}")

    def obj(v: Any, key: str, keys: Sequence[str] = ()) -> Mapping[str, Any]:
        return _keyed_object(v, f"{pre}{key}", keys, fix)

    if r.get("robot") is not None:
        rob = obj(r["robot"], "robot", ("period_s", "delay_s"))
        for k in ("period_s", "delay_s", "controller_rate_hz"):
            if k in rob:
                number(rob[k], f"robot.{k}", null=False)
        if "declared" in rob:
            boolean(rob["declared"], "robot.declared")
    if r.get("interface_model") is not None:
        im = obj(r["interface_model"], "interface_model", ("sampled",))
        boolean(im["sampled"], "interface_model.sampled")
        for k in ("macro_delay_s", "micro_delay_s", "pade_tol_deg"):
            if k in im:
                number(im[k], f"interface_model.{k}")
        for k in ("pade_order", "pade_error_deg"):
            if im.get(k) is not None:
                for loop, v in obj(im[k], f"interface_model.{k}").items():
                    number(v, f"interface_model.{k}.{loop}")
    if r.get("margins") is not None:
        for loop, m in obj(r["margins"], "margins").items():
            if loop not in MARGIN_LOOPS:
                raise DataError(f"{pre}margins: unknown loop {loop!r}; use {', '.join(MARGIN_LOOPS)}; {fix}")
            for k, v in obj(m, f"margins.{loop}").items():
                number(v, f"margins.{loop}.{k}")
    if "margins_stable" in r:
        boolean(r["margins_stable"], "margins_stable")
    for k in ("margins_spectral_radius", "min_delay_margin_s", "min_delay_margin_micro_s"):
        if k in r:
            number(r[k], k)
    if r.get("margins_worst_variant") is not None and not isinstance(r["margins_worst_variant"], str):
        raise DataError(f"{pre}margins_worst_variant: must be a string (the plant variant); {fix}")
    if r.get("contact_states") is not None:
        states = r["contact_states"]
        if not isinstance(states, list):
            raise DataError(f"{pre}contact_states: must be a list of states, got {type(states).__name__}; {fix}")
        for i, st in enumerate(states):
            st = obj(st, f"contact_states[{i}]", ("label", "k_env", "stable", "spectral_radius"))
            if not isinstance(st["label"], str):
                raise DataError(f"{pre}contact_states[{i}].label: must be a string, got {st['label']!r}; {fix}")
            number(st["k_env"], f"contact_states[{i}].k_env", null=False)
            number(st["spectral_radius"], f"contact_states[{i}].spectral_radius", null=False)
            boolean(st["stable"], f"contact_states[{i}].stable")
    if r.get("stable_k_env_range") is not None:
        rng = r["stable_k_env_range"]
        if not (isinstance(rng, list) and all(isinstance(iv, list) and len(iv) == 2 for iv in rng)):
            raise DataError(f"{pre}stable_k_env_range: must be a list of [low, high] intervals [N/m]; {fix}")
        for i, (lo, hi) in enumerate(rng):
            number(lo, f"stable_k_env_range[{i}][0]", null=False)
            number(hi, f"stable_k_env_range[{i}][1]", null=False)


# --------------------------------------------------------------------------- gains

@dataclass(frozen=True)
class GainsFile:
    """The gains of one architecture from a JSON file (:func:`read_gains`).

    Attributes
    ----------
    path : str
        The file.
    arch : str
        Architecture.
    gains : mapping str -> dict
        ``{axis or "*": gains}`` validated by the architecture (``inf`` for an infinite
        damper); ``"*"`` (a hand-written file without an axis) applies to every axis.
    """

    path: str
    arch: str
    gains: Mapping[str, Mapping[str, float]]

    def for_axes(self, axes: Sequence[str]) -> dict[str, dict[str, float]]:
        """``{axis: gains}``: the ``"*"`` gains copied to every one of ``axes``, else as in the file."""
        if "*" in self.gains:
            return {a: dict(self.gains["*"]) for a in axes}
        return {a: dict(g) for a, g in self.gains.items()}

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "arch": self.arch, "gains": {a: dict(g) for a, g in self.gains.items()}}


def read_gains(path: str | os.PathLike) -> GainsFile:
    """Read the gains of one architecture from any tune JSON or a hand-written file.

    Accepted: a ``mmtool tune --json`` result (``{"arch", "axis", "gains", ...}``), a
    ``--axis all`` result (``{"arch", "axes": {axis: {"gains"}}}``), or ``{"arch", "gains"}``
    (no axis: key ``"*"``, the gains apply to every axis).  A damping of ``null`` is an
    infinite damper (``inf``, zero gain).

    Raises
    ------
    DataError
        Missing or malformed file, unknown ``arch``, missing ``gains``, gains the validator
        refuses; one line naming the file and the key.
    """
    src = str(path)
    fix = 'give a mmtool tune result or {"arch": ..., "gains": {...}}'
    arch, _, _, gains = _tune_entries(read_json(path, "gains file"), src, fix=fix)
    return GainsFile(path=src, arch=arch, gains=gains)


# --------------------------------------------------------------------------- experiments JSON

def experiments_document(*, experiment: str, plant: str, axis: str, seed: int, runs: int | None, quick: bool,
                         config: Any, gains_files: Sequence[str | os.PathLike],
                         results: Mapping[str, Mapping[str, Any]], table: Any,
                         variations: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The experiments JSON (``mmtool experiment --json``, ``experiments.json`` of ``mmtool run``).

    Parameters
    ----------
    experiment : str
        What was run (``"all"``, one kind, or kinds joined by commas).
    plant : str
        The plant JSON's path, as given.
    axis : str
        Axis of bandwidth, collision and trajectory.
    seed : int
        First noise seed.
    runs : int or None
        Repetitions (None: the paper's).
    quick : bool
        Shortened runs.
    config : EmulatorConfig or its ``to_dict()``
        The emulator options the experiments ran with.
    gains_files : sequence of path-like
        The gains files, as given.
    results : mapping
        ``{experiment key: {arch: result}}`` (results or their ``to_dict()``).
    table : ComparisonTable or its ``to_dict()``
    variations : mapping, optional
        Changes made to the plant file's plant (``payload`` [kg], ``k_env_factor``); written as
        ``"variations"`` when given.
    """
    d = {"experiment": experiment, "plant": str(plant), "axis": axis, "seed": seed, "runs": runs,
         "quick": quick, "config": dict(_as_dict(config)), "gains_files": [str(f) for f in gains_files],
         "results": {k: {a: _as_dict(r) for a, r in per.items()} for k, per in results.items()},
         "table": _as_dict(table)}
    if variations:
        d["variations"] = dict(variations)
    return d


def write_experiments(path: str | os.PathLike, **document: Any) -> Path:
    """Write :func:`experiments_document` (same keyword arguments) atomically."""
    return write_json(path, experiments_document(**document))


def _config(cfg: Any, src: str, where: str) -> dict[str, Any]:
    if not isinstance(cfg, Mapping):
        raise DataError(f"{src}: {where} must be an object of emulator options, got {type(cfg).__name__}; "
                        f"give the file of mmtool experiment --json")
    out = dict(cfg)
    for k in CONFIG_INF_KEYS:
        if k in out and out[k] is None:
            out[k] = math.inf
    return out


def read_experiments(path: str | os.PathLike) -> dict[str, Any]:
    """Read ``mmtool experiment --json`` (or ``mmtool run``'s ``experiments.json``).

    Returns the document with every result's ``settings.gains`` validated by its
    architecture (``null`` damping -> ``inf``) and ``null`` :data:`CONFIG_INF_KEYS` of
    ``config`` and ``settings.config`` -> ``inf``.

    Raises
    ------
    DataError
        No ``results`` object, a result that is not an object, gains or options that are not
        valid; the message names the file and the key.
    """
    src = str(path)
    fix = "give the file of mmtool experiment ... --json"
    d = read_json(path, "experiments JSON")
    if not isinstance(d, Mapping) or "results" not in d:
        raise DataError(f"{src}: not an experiments file (no 'results' key); {fix}")
    doc = copy.deepcopy(dict(d))
    if not isinstance(doc["results"], Mapping):
        raise DataError(f"{src}: key 'results' must be an object {{experiment: {{arch: result}}}}; {fix}")
    if "config" in doc:
        doc["config"] = _config(doc["config"], src, "key 'config'")
    for kind, per in doc["results"].items():
        if not isinstance(per, Mapping):
            raise DataError(f"{src}: results.{kind} must be an object of architecture -> result; {fix}")
        for arch, r in per.items():
            key = f"results.{kind}.{arch}"
            if not isinstance(r, Mapping):
                raise DataError(f"{src}: {key} must be an object (one experiment result); {fix}")
            st = r.get("settings")
            if st is None:
                continue
            if not isinstance(st, Mapping):
                raise DataError(f"{src}: {key}.settings must be an object; {fix}")
            if "gains" in st:
                g = _gains(arch, st["gains"], f"{src} ({key}.settings.gains)")
                st["gains"] = _restored(st["gains"], g)
            if "config" in st:
                st["config"] = _config(st["config"], src, f"{key}.settings.config")
    table = doc.get("table")
    if table is not None and not (isinstance(table, Mapping) and isinstance(table.get("rows", []), list)):
        raise DataError(f"{src}: key 'table' must be an object with a list 'rows'; {fix}")
    return doc
