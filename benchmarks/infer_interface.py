"""The default plant's robot interface, inferred from the paper's delay-free macro fit.

Run: ``.venv/bin/python benchmarks/infer_interface.py [--period 0.008] [--sweeps 9] [--seed 0]``

For a 125 Hz streaming interface (8 ms command period) and every latency from 0 to 8 ms in
controller samples (1 ms), per axis: the true macro ``K``, ``fc`` (``zeta = 1``) whose emulated
macro sweeps -- the recordings' generator, ``data/default``'s chirp and sensors -- give back the
paper's table under the delay-free ``lowpass2`` fit with ``zeta = 1``, and that fit's fit % with
and without the sensor noise (``mmtool.emulator.interface_inference``).  The latency chosen is the
one whose fit % (mean over the axes) is nearest the paper's 91.6 +- 0.6 %.  Printed: the table,
the choice, and the values for ``mmtool.models.TRUE_MACRO_TABLE`` / ``DEFAULT_ROBOT``
(``docs/models.md`` section 7).  About 1.5 s per (latency, axis) on one core.
"""

from __future__ import annotations

import argparse
import time

from mmtool.emulator.interface_inference import infer_interface
from mmtool.models import AXES, PAPER_MACRO_FIT, PAPER_TABLE, LowPass2, default_axis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--period", type=float, default=0.008, help="robot command period [s]")
    ap.add_argument("--sweeps", type=int, default=9, help="noisy sweeps per (latency, axis)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    ap.add_argument("--axes", default=",".join(AXES), help="comma-separated axes")
    args = ap.parse_args()
    axes = [a.strip() for a in args.axes.split(",") if a.strip()]
    targets = {a: LowPass2.from_fc_hz(PAPER_TABLE[a]["K_M"], 1.0, PAPER_TABLE[a]["fc_M_hz"]) for a in axes}
    t0 = time.perf_counter()
    res = infer_interface(targets, {a: default_axis(a) for a in axes}, period_s=args.period,
                          target_fit_percent=PAPER_MACRO_FIT["fit_percent"],
                          target_fit_std=PAPER_MACRO_FIT["std"], sweeps=args.sweeps, seed=args.seed)
    wall = time.perf_counter() - t0
    print(f"robot command period {res.period_s * 1e3:g} ms; target: the paper's delay-free fit "
          + ", ".join(f"{a} K {t.K:g} fc {t.fc_hz:g} Hz" for a, t in targets.items())
          + f", fit {res.target_fit_percent:g} +- {res.target_fit_std:g} %")
    print(f"{'latency':>8} {'axis':>4} {'true K':>8} {'true fc':>9} {'fit K':>7} {'fit fc':>7} "
          f"{'fit % no noise':>14} {'fit % noise':>16} {'axes mean':>10}")
    last = None
    for r in res.rows:
        mean = f"{res.mean_fit(r.delay_s):10.2f}" if r.delay_s != last else ""
        mark = " <- chosen" if r.delay_s == res.delay_s and r.delay_s != last else ""
        print(f"{r.delay_s * 1e3:6.0f} ms {r.axis:>4} {r.K:8.4f} {r.fc_hz:7.4f} Hz {r.K_fit:7.4f} {r.fc_fit_hz:7.4f} "
              f"{r.fit_noise_free:14.2f} {r.fit_percent:9.2f} +- {r.fit_std:4.2f} {mean:>10}{mark}")
        last = r.delay_s
    print(f"chosen latency: {res.delay_s * 1e3:g} ms (fit {res.mean_fit(res.delay_s):.2f} % vs the paper's "
          f"{res.target_fit_percent:g} +- {res.target_fit_std:g} %)")
    print("TRUE_MACRO_TABLE = {")
    for a, r in res.chosen.items():
        print(f'    "{a}": dict(K_M={r.K:.4f}, zeta_M=1.0, fc_M_hz={r.fc_hz:.4f}),')
    print("}")
    print(f"DEFAULT_ROBOT = RobotInterface(period_s={res.period_s:g}, delay_s={res.delay_s:g})")
    print(f"({len(res.rows)} solves, {sum(r.fits for r in res.rows)} fits, {wall:.1f} s)")


if __name__ == "__main__":
    main()
