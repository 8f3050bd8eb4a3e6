"""Read the gains of one architecture from a JSON file (:func:`load_gains_file`)."""

from __future__ import annotations

from typing import Mapping

from ...architectures.registry import check_gains, names as known_architectures
from ...errors import DataError, OptionError

__all__ = ["load_gains_file"]


def load_gains_file(path) -> tuple[str, dict[str, dict[str, float]]]:
    """Read the gains of one architecture from a JSON file.

    Accepted forms: a ``mmtool tune`` result (``{"arch", "axis", "gains"}``), a
    ``mmtool tune --axis all`` result (``{"arch", "axes": {axis: {"gains"}}}``), or a hand-written
    ``{"arch", "gains"}`` (no axis: the gains apply to every axis, key ``"*"``).

    Returns
    -------
    arch : str
    gains : dict
        ``{axis or "*": gains dict}``, validated (:func:`check_gains`).
    """
    from ...io import read_json

    d = read_json(path, "gains file")
    src = str(path)
    if not isinstance(d, Mapping):
        raise DataError(f"{src}: expected a JSON object with 'arch' and 'gains' (a mmtool tune result), "
                        f"got {type(d).__name__}")
    arch = d.get("arch")
    if arch not in known_architectures():
        raise DataError(f"{src}: key 'arch' must be one of {', '.join(known_architectures())}, got {arch!r}; "
                        f"give a mmtool tune result")
    try:
        if "axes" in d and "gains" not in d:
            axes = d["axes"]
            if not isinstance(axes, Mapping) or not axes:
                raise DataError(f"{src}: 'axes' must map axis names to tune results")
            out = {}
            for ax, r in axes.items():
                if not isinstance(r, Mapping) or "gains" not in r:
                    raise DataError(f"{src}: axes.{ax} has no 'gains'; give a mmtool tune result")
                out[str(ax)] = check_gains(arch, r["gains"], source=f"{src} (axes.{ax}.gains)")
            return arch, out
        if "gains" not in d:
            raise DataError(f"{src}: missing key 'gains' (have: {', '.join(map(str, d))}); give a mmtool "
                            f"tune result or {{\"arch\": ..., \"gains\": {{...}}}}")
        ax = d.get("axis", "*")
        return arch, {str(ax): check_gains(arch, d["gains"], source=f"{src} (gains)")}
    except OptionError as e:  # bad file content: a data error naming the file and the key
        raise DataError(str(e)) from None
