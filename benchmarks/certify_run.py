"""Every design of a run folder checked outside mmtool in free air and at 0.01-10 x the nominal ``k_env``.

``python benchmarks/certify_run.py RESULTS_DIR`` (the folder ``mmtool run`` wrote) rebuilds each
design's sampled loop with python-control alone (``tests/outside_rebuild.py``: the plant from the
equations of docs/models.md under a ZOH, the controller from docs/architectures.md by Tustin, the
robot's hold and latency) at ``k_env`` = 0, 0.01, 0.1, 0.3, 1, 3 and 10 x nominal, and prints per
design and factor the largest pole modulus apart from the poles at ``z = 1`` and their count,
next to the spectral radius and rigid-body modes the tune file states (docs/tuning.md section 10).
It exits 1 when a design has a pole with ``|z| > 1 + 1e-9`` apart from the rigid-body modes, or when
the count at ``z = 1`` is not the tune file's (a tune file of an mmtool before the contact states
has no count to compare with; only the moduli are checked then).

On main 47784f6's default run the same script finds what the certificate now reports: unified x
1.005469 in free air and 1.004800 at 0.01 x, unified y 1.001756 and 1.001115.

Run on 2026-12-24 on the default run: every one of the 9 designs, at all 7 factors, has
``max |z| < 1`` apart from its rigid-body modes (1 at ``z = 1`` for unified and rb, 2 for lf, in
free air only); the largest moduli are 0.99995 (unified x and y in contact, the abscissa margin
of -0.05 1/s) and 0.99965 (unified x in free air).
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from outside_rebuild import FACTORS, rebuilt_poles  # noqa: E402

from mmtool.contract import load_plant  # noqa: E402
from mmtool.models import Environment  # noqa: E402


def main(folder: str) -> int:
    out = Path(folder)
    plant = load_plant(out / "plant.json")
    bad = 0
    print(f"{'design':14s} " + " ".join(f"{f:>13g}x" for f in FACTORS))
    for arch in ("unified", "lf", "rb"):
        doc = json.loads((out / f"tune_{arch}.json").read_text())
        for axis, t in doc["axes"].items():
            ax = plant.axis(axis)
            gains = {k: (float("inf") if v is None else v) for k, v in t["gains"].items()}
            free = next((s for s in t.get("contact_states", []) if s["k_env"] == 0.0), None)
            n_rigid = None if free is None else len(free.get("rigid_modes", []))  # None: an older tune file
            cells = []
            for f in FACTORS:
                p = rebuilt_poles(replace(ax, env=Environment(f * ax.k_env)), arch, gains)
                at1 = np.abs(p - 1.0) < 1e-6
                rho = float(np.max(np.abs(p[~at1])))
                ok = rho <= 1.0 + 1e-9 and (n_rigid is None or at1.sum() == (n_rigid if f == 0 else 0))
                bad += not ok
                cells.append(f"{rho:.6f}+{int(at1.sum())}{'' if ok else '!'}")
            print(f"{arch + ' ' + axis:14s} " + " ".join(f"{c:>14s}" for c in cells))
    print("every design stable at every factor (rigid-body modes aside)" if not bad else
          f"{bad} design/factor pairs FAIL")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "results"))
