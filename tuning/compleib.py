"""Static-output-feedback H-infinity problems in the COMPleib format (``sof_compleib.json``).

Used to check :func:`~mmtool.tuning.hinfstruct.hinfstruct` against published values
(MATLAB hinfstruct, HIFOO).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..architectures.blocks import StaticGain
from ..architectures.controller import Controller
from ..errors import DataError
from .generalized import GeneralizedPlant

__all__ = ["SofProblem", "load_sof_problems"]


_SOF_KEYS = ("A", "B1", "B", "C1", "C", "D11", "D12", "D21")


@dataclass(frozen=True)
class SofProblem:
    """A static-output-feedback H-infinity problem (COMPleib format, see ``sof_compleib.json``).

    ``x' = A x + B1 w + B u``, ``z = C1 x + D11 w + D12 u``, ``y = C x + D21 w (+ D22 u)``,
    ``u = K y`` with ``K`` of shape ``(nu, ny)``.
    """

    name: str
    matrices: Mapping[str, np.ndarray]
    published: Mapping[str, Any]

    @property
    def n(self) -> int:
        return self.matrices["A"].shape[0]

    @property
    def nu(self) -> int:
        return self.matrices["B"].shape[1]

    @property
    def ny(self) -> int:
        return self.matrices["C"].shape[0]

    def plant(self) -> GeneralizedPlant:
        """The generalized plant (inputs ``[w; u]``, outputs ``[z; y]``; ``P`` as matrices)."""
        M = self.matrices
        D22 = M.get("D22", np.zeros((self.ny, self.nu)))
        P = (M["A"], np.hstack([M["B1"], M["B"]]), np.vstack([M["C1"], M["C"]]),
             np.block([[M["D11"], M["D12"]], [M["D21"], D22]]))
        return GeneralizedPlant(P, nw=M["B1"].shape[1], nu=self.nu, ny=self.ny, name=self.name)

    def controller(self) -> Controller:
        """A full static gain ``K`` (``nu x ny``, block ``"K"``, starting at zero)."""
        return Controller([(StaticGain("K", self.nu, self.ny), range(self.ny), range(self.nu))],
                          ny=self.ny, nu=self.nu)


def load_sof_problems(data: Mapping[str, Any], *, source: str = "problems file") -> dict[str, SofProblem]:
    """Validate the contents of a ``sof_compleib.json``-style file and return its problems by name.

    Parameters
    ----------
    data : mapping
        The parsed JSON: ``{"problems": {NAME: {"A": [[...]], "B1", "B", "C1", "C", "D11",
        "D12", "D21", optional "D22", optional "published": {...}}}}``.
    source : str
        File name used in error messages.

    Raises
    ------
    DataError
        A missing key, a non-numeric or non-finite entry, or inconsistent shapes (the message
        names the file, the problem and the matrix).
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("problems"), Mapping):
        raise DataError(f"{source}: expected a JSON object with a 'problems' object "
                        "(name -> {A, B1, B, C1, C, D11, D12, D21}); fix the file")
    out: dict[str, SofProblem] = {}
    for name, pr in data["problems"].items():
        where = f"{source}: problem {name!r}"
        if not isinstance(pr, Mapping):
            raise DataError(f"{where}: expected an object of matrices, got {type(pr).__name__}; fix the file")
        missing = [k for k in _SOF_KEYS if k not in pr]
        if missing:
            raise DataError(f"{where}: missing matrices {missing}; each problem needs {list(_SOF_KEYS)}")
        M: dict[str, np.ndarray] = {}
        for k in _SOF_KEYS + (("D22",) if "D22" in pr else ()):
            try:
                arr = np.array(pr[k], dtype=float)
            except (TypeError, ValueError):
                raise DataError(f"{where}: {k} is not a numeric matrix (list of rows of numbers); "
                                "fix the file") from None
            if arr.ndim != 2:
                raise DataError(f"{where}: {k} must be a matrix (list of rows), got {arr.ndim} dimension(s); "
                                "fix the file")
            if not np.all(np.isfinite(arr)):
                raise DataError(f"{where}: {k} contains NaN or inf; fix the file")
            M[k] = arr
        n, nw, nu = M["A"].shape[0], M["B1"].shape[1], M["B"].shape[1]
        nz, ny = M["C1"].shape[0], M["C"].shape[0]
        expect = {"A": (n, n), "B1": (n, nw), "B": (n, nu), "C1": (nz, n), "C": (ny, n),
                  "D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
        for k, arr in M.items():
            if arr.shape != expect[k]:
                raise DataError(f"{where}: {k} has shape {arr.shape}, expected {expect[k]} "
                                f"(n={n}, nw={nw}, nu={nu}, nz={nz}, ny={ny}); fix the file")
        for k, v in (("n", n), ("nu", nu), ("ny", ny)):
            if k in pr and pr[k] != v:
                raise DataError(f"{where}: '{k}' says {pr[k]} but the matrices give {v}; fix the file")
        pub = pr.get("published", {})
        out[str(name)] = SofProblem(str(name), M, dict(pub) if isinstance(pub, Mapping) else {})
    if not out:
        raise DataError(f"{source}: 'problems' is empty; add at least one problem")
    return out
