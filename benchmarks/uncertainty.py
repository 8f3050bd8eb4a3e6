"""Benchmark: are the reported standard deviations honest under coloured noise? (issue 14)

For each model (``lowpass2`` zeta free, ``lowpass2-fixed`` zeta fixed, ``flexure`` in
contact, ``lowpass2-joint`` a joint fit of two recordings) and noise (white, AR(1) poles
0.5 / 0.8 / 0.9, a second-order ARMA), ``--seeds`` seeded 20 s recordings
(``tests/uncertainty_cases.py``) are identified and each parameter's
``z = (estimate - truth) / std`` is formed with the reported ``std`` (the AR-sandwich
covariance of :mod:`mmtool.sysid.covariance`) and with ``std_white`` (the white-noise formula
used before).  Printed: spread ``std(z)`` and the fraction of runs with ``|z| < 2``, and the
number of fits whose residual test calls the residual correlated with the input (a false
alarm here: every model is the right one).  Target: spread 0.8-1.25, ``|z| < 2`` in >= 90 %.

Run: ``python benchmarks/uncertainty.py [--seeds 40] [--models lowpass2,flexure]``.

Measured 2026-12-17 (40 seeds, 120 for the joint fit; shared 2-core machine under load,
about 10 min): all rows within the target; the table is in docs/identification.md
section 6.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from uncertainty_cases import NOISES, TRUTH, data, fit, summary  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--joint-seeds", type=int, default=120,
                    help="seeds of lowpass2-joint (with 40 its white-noise fc_hz spread is 1.26 for both "
                         "formulas, a Monte-Carlo fluctuation: 240 seeds give 1.07)")
    ap.add_argument("--models", default="lowpass2,lowpass2-fixed,flexure,lowpass2-joint")
    ap.add_argument("--noises", default=",".join(NOISES))
    a = ap.parse_args(argv)
    print(f"{'model':<15} {'noise':<6} {'param':<6} {'spread new':>10} {'|z|<2 new':>9} "
          f"{'spread old':>10} {'|z|<2 old':>9}  resid-flag")
    ok = True
    t0 = time.perf_counter()
    for model in a.models.split(","):
        for noise in a.noises.split(","):
            names = list(TRUTH[model])
            zn = {n: [] for n in names}
            zw = {n: [] for n in names}
            flagged = 0
            seeds = a.joint_seeds if model == "lowpass2-joint" else a.seeds
            for s in range(seeds):
                r = fit(model, data(model, noise, s))
                flagged += not r.residuals.independent
                for n in names:
                    err = r.value(n) - TRUTH[model][n]
                    zn[n].append(err / r.std(n))
                    zw[n].append(err / r.std_white[n])
            for n in names:
                sn, fn = summary(np.array(zn[n]))
                sw, fw = summary(np.array(zw[n]))
                good = 0.8 <= sn <= 1.25 and fn >= 0.9
                ok &= good
                print(f"{model:<15} {noise:<6} {n:<6} {sn:>10.2f} {100 * fn:>8.0f}% {sw:>10.2f} "
                      f"{100 * fw:>8.0f}%  {flagged}/{seeds}{'' if good else '  <- outside target'}")
    print(f"{'all within target' if ok else 'SOME OUTSIDE TARGET'} ({time.perf_counter() - t0:.0f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
