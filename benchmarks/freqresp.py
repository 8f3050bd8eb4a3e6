"""Speed and accuracy of state-space frequency responses: mmtool.lti against python-control.

For each system: time per call (from (A, B, C, D) to the response, min of ``--repeat``
calls) for 600 and 4000 log-spaced frequencies (1 mHz - 1 kHz), and the accuracy: the
largest relative error ``||G(j w) - G_ref(j w)||_F / ||G_ref(j w)||_F`` over the 4000
frequencies, with ``G_ref`` a per-frequency ``scipy.linalg.solve`` of
``(j w I - A) x = B`` refined iteratively with residuals, ``x`` and ``C x + D`` in
extended precision (``numpy.longdouble``, eps 1.1e-19).

Methods (the baseline of the same run is python-control and the previous mmtool code):

* ``control``: ``control.frequency_response`` (python-control; SLICOT TB05AD via slycot,
  one Hessenberg reduction and a loop over the frequencies).
* ``hessenberg-loop``: mmtool's previous ``tuning.hinfnorm.freqresp`` (one Hessenberg
  reduction, then ``numpy.linalg.solve`` per frequency), kept here as the baseline.
* ``modal-unbalanced``: the modal form without the balancing step (why it is needed).
* ``lti modal``, ``lti schur``, ``lti auto``: :class:`mmtool.lti.freqresp.StateSpaceResponse`
  with ``method=`` (auto: modal if ``kappa(V) <= COND_MAX`` after balancing, else schur).

Systems: the closed loops ``[F_des, xp_des] -> 7 outputs`` of the three architectures on
the default X axis (gains from ``mmtool tune`` on the identified default plant), the
SISO loop ``F_des -> F`` of the unified design, the unified synthesis closed loop
(weights included, what the exact norm sees), COMPleib HE4 (open loop ``B1 -> C1``,
if ``../shared/benchmarks/sof_compleib.json`` is there), a 60-state 4 x 4 flexible
structure with badly scaled states (COMPleib-like, synthetic, seed 0), and 6-state
systems with a near-defective 2 x 2 Jordan-like block (eigenvalue split ``delta``),
down to an exactly defective one.

Run: ``.venv/bin/python benchmarks/freqresp.py [--repeat 7] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import control
import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from mmtool.architectures.registry import get
from mmtool.io import read_json
from mmtool.lti.freqresp import COND_MAX, StateSpaceResponse
from mmtool.models import default_axis
from mmtool.tuning.loops import closed_loop_matrices
from mmtool.tuning.synthesis import synthesis_plant
from mmtool.tuning.weights import paper_weights

ROOT = Path(__file__).resolve().parents[1]
COMPLEIB = ROOT.parent / "shared" / "benchmarks" / "sof_compleib.json"

#: Gains of ``mmtool tune data/default -> plant.json --arch A`` (hinf, seed 0).
GAINS = {
    "unified": {"c_F_M": 1639.16, "c_F_mu": 566.408, "k_x": 0.482638, "c_x": -0.964738, "T_filter": 0.00862869},
    "lf": {"c_F": 868.056, "k_p": 0.77327, "k_d": 14.6709, "T_filter": 0.001},
    "rb": {"c_F": 2431.5},
}


# --------------------------------------------------------------------------- methods

def hessenberg_loop(A, B, C, D, w):
    """mmtool's previous tuning.hinfnorm.freqresp (the code this benchmark replaced)."""
    n = A.shape[0]
    out = np.empty((w.size,) + D.shape, dtype=complex)
    H, Q = scipy.linalg.hessenberg(A, calc_q=True)
    Bh, Ch, eye = Q.T @ B, C @ Q, np.eye(n)
    for k, wk in enumerate(w):
        out[k] = Ch @ np.linalg.solve(1j * wk * eye - H, Bh) + D
    return out


def modal_unbalanced(A, B, C, D, w):
    lam, V = np.linalg.eig(A)
    CV, VB = C @ V, np.linalg.solve(V, B.astype(complex))
    n, (p, m) = A.shape[0], D.shape
    res = (CV.T[:, :, None] * VB[:, None, :]).reshape(n, p * m)
    return ((1.0 / (1j * w[:, None] - lam[None, :])) @ res).reshape(w.size, p, m) + D


def python_control(A, B, C, D, w):
    fr = control.frequency_response(control.ss(A, B, C, D), w, squeeze=False)
    return np.moveaxis(np.asarray(fr.frdata), -1, 0)


def lti(method):
    return lambda A, B, C, D, w: StateSpaceResponse(A, B, C, D, method=method)(w)


METHODS = {
    "control": python_control,
    "hessenberg-loop": hessenberg_loop,
    "modal-unbalanced": modal_unbalanced,
    "lti modal": lti("modal"),
    "lti schur": lti("schur"),
    "lti auto": lti("auto"),
}


def reference(A, B, C, D, w, iters: int = 3):
    """Per-frequency LU solve with ``iters`` refinement steps in extended precision."""
    n = A.shape[0]
    Al, Bl, Cl, Dl = (M.astype(np.longdouble) for M in (A, B, C, D))
    out = np.empty((w.size,) + D.shape, dtype=complex)
    eye = np.eye(n)
    for k, wk in enumerate(w):
        lu = scipy.linalg.lu_factor(1j * wk * eye - A)
        x = scipy.linalg.lu_solve(lu, B.astype(complex)).astype(np.clongdouble)
        for _ in range(iters):
            r = Bl - (1j * np.longdouble(wk) * x - Al @ x)
            x = x + scipy.linalg.lu_solve(lu, r.astype(complex))
        out[k] = (Cl @ x + Dl).astype(complex)
    return out


# --------------------------------------------------------------------------- systems

def flexible_structure(n_modes: int = 30, p: int = 4, m: int = 4, seed: int = 0):
    """Lightly damped modes 1-500 Hz (zeta 0.5-5 %), made dense by a well-conditioned random
    similarity, then states scaled by 10^U(-3, 3) (physical units)."""
    rng = np.random.default_rng(seed)
    wn = 2 * np.pi * np.geomspace(1.0, 500.0, n_modes)
    zeta = rng.uniform(0.005, 0.05, n_modes)
    Am = scipy.linalg.block_diag(*[np.array([[0.0, 1.0], [-x * x, -2 * z * x]]) for x, z in zip(wn, zeta)])
    n = Am.shape[0]
    S = np.diag(10.0 ** rng.uniform(-3, 3, n)) @ (np.eye(n) + 0.3 * rng.standard_normal((n, n)) / math.sqrt(n))
    Si = np.linalg.inv(S)
    return S @ Am @ Si, S @ rng.standard_normal((n, m)), rng.standard_normal((p, n)) @ Si, np.zeros((p, m))


def near_defective(delta: float, seed: int = 1):
    """8 states: a lightly damped pair (20 Hz, zeta 0.01) coupled to a copy of itself split by
    ``delta`` (``delta = 0``: a defective double pair), next to 4 simple modes, mixed orthogonally."""
    rng = np.random.default_rng(seed)
    wn, z = 2 * np.pi * 20.0, 0.01
    sig, om = -z * wn, wn * math.sqrt(1 - z * z)
    L1 = np.array([[sig, om], [-om, sig]])
    J = np.block([[L1, wn * np.eye(2)], [np.zeros((2, 2)), L1 * (1 + delta)]])
    rest = scipy.linalg.block_diag(np.array([[0.0, 1.0], [-(2 * np.pi * 3) ** 2, -2 * 0.3 * 2 * np.pi * 3]]),
                                   np.diag([-2.0, -900.0]))
    Q, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    A = Q @ scipy.linalg.block_diag(J, rest) @ Q.T
    return A, rng.standard_normal((8, 2)), rng.standard_normal((2, 8)), np.zeros((2, 2))


def systems():
    ax = default_axis("x")
    out = []
    for arch, g in GAINS.items():
        out.append((f"{arch} closed loop", closed_loop_matrices(ax, arch, g)))
    A, B, C, D = closed_loop_matrices(ax, "unified", GAINS["unified"], outputs=["F"])
    out.append(("unified F_des -> F", (A, B[:, [0]], C, D[:, [0]])))
    sp = synthesis_plant(ax, "unified", paper_weights(wco_F=2 * np.pi * 123.3))
    out.append(("unified + weights", sp.close(*get("unified").matrices(GAINS["unified"]))))
    if COMPLEIB.exists():
        M = read_json(COMPLEIB)["problems"]["HE4"]
        mats = [np.atleast_2d(np.asarray(M[k], float)) for k in ("A", "B1", "C1", "D11")]
        out.append(("COMPleib HE4 open loop", tuple(mats)))
    out.append(("flexible structure 60", flexible_structure()))
    for d in (1e-2, 1e-4, 1e-6, 1e-8, 0.0):
        out.append((f"near-defective delta={d:g}", near_defective(d)))
    return out


# --------------------------------------------------------------------------- run

def best_time(fun, args, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fun(*args)
        best = min(best, time.perf_counter() - t)
    return best


def rel_err(G, R, *, band_db: float | None = None) -> float:
    """Largest ``||G - R||_F / ||R||_F`` over the frequencies (with ``band_db``: only where
    ``||R||_F`` is within ``band_db`` dB of its largest value)."""
    num = np.linalg.norm((G - R).reshape(G.shape[0], -1), axis=1)
    den = np.linalg.norm(R.reshape(R.shape[0], -1), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(np.isfinite(num / den), num / den, np.inf)
    if band_db is not None:
        e = e[den >= den.max() * 10 ** (-band_db / 20)]
    return float(np.max(e))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="calls per timing (the minimum is printed)")
    ap.add_argument("--quick", action="store_true", help="skip the near-defective cases")
    args = ap.parse_args()
    grids = {nw: 2 * np.pi * np.geomspace(1e-3, 1e3, nw) for nw in (600, 4000)}
    print(f"python-control {control.__version__}, numpy {np.__version__}, scipy {scipy.__version__}; "
          f"COND_MAX = {COND_MAX:g}; times: min of {args.repeat} calls [ms]; error: max relative over 4000 "
          f"frequencies 1 mHz - 1 kHz")
    with threadpool_limits(limits=1):  # one BLAS thread for every method (python-control's is single-threaded)
        run(args, grids)


def run(args, grids) -> None:
    w4 = grids[4000]
    hdr = (f"  {'method':18s} {'600 [ms]':>9s} {'4000 [ms]':>10s} {'x control':>10s} {'max rel err':>12s} "
           f"{'within 40 dB':>12s}")
    for name, (A, B, C, D) in systems():
        t_ctrl = None
        if args.quick and name.startswith("near-defective"):
            continue
        A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
        R = reference(A, B, C, D, w4)
        drift = rel_err(reference(A, B, C, D, w4[::40], iters=6), R[::40])
        rs = StateSpaceResponse(A, B, C, D)
        raw = float(np.linalg.cond(np.linalg.eig(A)[1]))
        print(f"\n{name}: n = {A.shape[0]}, {D.shape[0]} x {D.shape[1]}; kappa(V) {raw:.3g} unbalanced, "
              f"{rs.cond:.3g} balanced -> auto uses {rs.method}; reference self-check {drift:.1e}")
        print(hdr)
        for mname, fun in METHODS.items():
            try:
                t6 = best_time(fun, (A, B, C, D, grids[600]), args.repeat)
                t4 = best_time(fun, (A, B, C, D, w4), max(1, args.repeat // 2))
                with np.errstate(all="ignore"):
                    G = fun(A, B, C, D, w4)
                err, err40 = rel_err(G, R), rel_err(G, R, band_db=40.0)
            except (np.linalg.LinAlgError, ValueError) as e:
                print(f"  {mname:18s} failed: {type(e).__name__}: {e}")
                continue
            if t_ctrl is None:
                t_ctrl = t4
            print(f"  {mname:18s} {1e3 * t6:9.3f} {1e3 * t4:10.3f} {t_ctrl / t4:10.1f} {err:12.2e} {err40:12.2e}")
    print("\nx control: speed-up over control.frequency_response at 4000 frequencies; within 40 dB: the error "
          "only where ||G||_F is within 40 dB of its peak (the high-frequency roll-off excluded).")


if __name__ == "__main__":
    main()
