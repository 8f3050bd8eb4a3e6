"""A JSON document of mmtool as a MATLAB ``.mat`` file (the ``--mat OUT.mat`` option).

The ``.mat`` file holds the same content as the JSON file the command writes
(``docs/contract.md``, "MATLAB files"), mapped one to one:

- a JSON object is a MATLAB struct; its keys become field names by :func:`field_name`
  (characters other than letters, digits and ``_`` become ``_``; a name not starting with
  a letter gets the prefix ``x_``; at most 63 characters; a clash gets a suffix ``_2``...);
- a list of numbers is a row vector of doubles (``null`` in it is ``NaN``), a list of equal
  length lists of numbers a matrix; any other list a cell array;
- a string is a char array, ``true``/``false`` are logical (uint8 in the file), and a lone
  ``null`` is an empty matrix ``[]``.

The document is first passed through :func:`mmtool.io.to_jsonable`, so an infinite damper
is ``[]`` exactly where the JSON has ``null``.  Files are written atomically, and equal
documents give byte-identical files (the header's descriptive text is fixed, no date).
"""

from __future__ import annotations

import io as _io
import os
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..io import atomic_write_bytes, to_jsonable

__all__ = ["field_name", "mat_value", "write_mat"]

_MAX_NAME = 63


def field_name(key: str) -> str:
    """The MATLAB field name of the JSON key ``key`` (before clash suffixes; see the module docstring)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", str(key))
    if not name or not name[0].isalpha():
        name = "x_" + name
    return name[:_MAX_NAME]


def _fields(d: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = base = field_name(k)
        i = 2
        while name in out:
            suffix = f"_{i}"
            name = base[:_MAX_NAME - len(suffix)] + suffix
            i += 1
        out[name] = mat_value(v)
    return out


def _is_number(v: Any) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


def mat_value(v: Any) -> Any:
    """The value :func:`scipy.io.savemat` writes for the JSON value ``v``."""
    if isinstance(v, Mapping):
        return _fields(v)
    if isinstance(v, list):
        if v and all(_is_number(x) for x in v):
            return np.array([np.nan if x is None else float(x) for x in v], dtype=float)
        if (v and all(isinstance(r, list) and r and all(_is_number(x) for x in r) for r in v)
                and len({len(r) for r in v}) == 1):
            return np.array([[np.nan if x is None else float(x) for x in r] for r in v], dtype=float)
        cell = np.empty((len(v),), dtype=object)
        for i, x in enumerate(v):
            cell[i] = mat_value(x)
        return cell
    if v is None:
        return np.zeros((0, 0))
    if isinstance(v, bool):
        return np.bool_(v)
    if isinstance(v, (int, float)):
        return float(v)
    return v


def write_mat(path: str | os.PathLike, document: Mapping[str, Any]) -> Path:
    """Write ``document`` (a JSON object) as a ``.mat`` file (MATLAB 5 format), atomically.

    Parameters
    ----------
    path : path-like
        Output file (``.mat``).
    document : mapping
        The JSON document (result objects are taken by their ``to_dict()``); its top-level
        keys become the file's variables.

    Raises
    ------
    DataError
        The output cannot be written (the message names the file and the fix).
    """
    import scipy.io

    doc = to_jsonable(document)
    buf = _io.BytesIO()
    scipy.io.savemat(buf, _fields(doc), long_field_names=True, do_compression=True, oned_as="row")
    data = bytearray(buf.getvalue())
    # the 116-byte descriptive text of the MAT 5 header holds the creation time: a fixed text
    # keeps equal inputs byte-identical (docs/errors.md, "Determinism")
    data[:_HEADER_TEXT_BYTES] = _HEADER_TEXT.ljust(_HEADER_TEXT_BYTES)
    return atomic_write_bytes(path, bytes(data))


_HEADER_TEXT_BYTES = 116
_HEADER_TEXT = b"MATLAB 5.0 MAT-file, written by mmtool (docs/contract.md section 4.10)"
