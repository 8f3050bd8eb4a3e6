"""Seeded synthetic recordings with coloured noise and the z-scores of the reported std.

Shared by ``tests/test_uncertainty.py`` (a reduced run) and ``benchmarks/uncertainty.py``
(the full table of issue 14).  For each run and parameter ``z = (estimate - truth) / std``;
an honest std gives ``std(z)`` near 1 and ``|z| < 2`` in about 95 % of the runs.

Models (1 kHz, 20 s, chirp 5-100 Hz, output noise 5 % of the output rms):

- ``lowpass2``: the micro active loop ``K 1.3, zeta 0.45, fc 26.87 Hz`` (SRIVC, zeta free);
- ``lowpass2-fixed``: the macro-like loop ``K 1.25, zeta 1, fc 3.2 Hz`` with ``zeta`` fixed
  (SRIVC + output error), chirp 0.5-20 Hz;
- ``flexure``: ``m 1.8 kg, c 30 N s/m, k 15000 N/m`` in contact with ``k_env 20000 N/m``;
- ``lowpass2-joint``: the ``lowpass2`` loop fitted jointly on two 20 s recordings, one with the
  given noise, one with white noise of the same level (one offset and noise model each).

Noise: ``white``, ``ar0.5``, ``ar0.8``, ``ar0.9`` (first-order autoregressive, pole given),
``arma2`` (``(1 + 0.5 q^-1) / (1 - 1.5 q^-1 + 0.7 q^-2)``, a resonant second-order ARMA).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from mmtool.sysid.experiment import Experiment
from mmtool.sysid.flexure import identify_flexure
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.simulate import lsim_ct

NOISES = {"white": ([1.0], [1.0]), "ar0.5": ([1.0], [1.0, -0.5]), "ar0.8": ([1.0], [1.0, -0.8]),
          "ar0.9": ([1.0], [1.0, -0.9]), "arma2": ([1.0, 0.5], [1.0, -1.5, 0.7])}
TRUTH = {"lowpass2": {"K": 1.3, "zeta": 0.45, "fc_hz": 26.87},
         "lowpass2-fixed": {"K": 1.25, "fc_hz": 3.2},
         "flexure": {"m": 1.8, "c": 30.0, "k": 15000.0},
         "lowpass2-joint": {"K": 1.3, "zeta": 0.45, "fc_hz": 26.87}}
K_ENV = 20000.0


def recording(model: str, noise: str, seed: int, *, duration: float = 20.0,
              rate_hz: float = 1000.0, noise_rel: float = 0.05) -> Experiment:
    """One seeded recording of ``model`` with ``noise`` (5 % of the output rms by default)."""
    dt = 1.0 / rate_hz
    t = np.arange(int(round(duration * rate_hz))) * dt
    f0, f1 = (0.5, 20.0) if model == "lowpass2-fixed" else (5.0, 100.0)
    u = np.sin(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t))
    tr = TRUTH[model]
    if model == "flexure":
        u = 1e-3 * u
        num, den = [tr["c"], tr["k"]], [tr["m"], tr["c"], tr["k"] + K_ENV]
    else:
        w = 2 * np.pi * tr["fc_hz"]
        zeta = 1.0 if model == "lowpass2-fixed" else tr["zeta"]
        u = 0.1 * u
        num, den = [tr["K"] * w * w], [1.0, 2 * zeta * w, w * w]
    y = lsim_ct(num, den, u, dt)
    rng = np.random.default_rng(seed)
    b, a = NOISES[noise]
    e = rng.standard_normal(t.size + 2000)
    v = lfilter(b, a, e)[2000:]
    v *= noise_rel * float(np.std(y)) / float(np.std(v))
    return Experiment(u, y + 0.01 * float(np.std(y)) + v, dt, f"{model} {noise} seed {seed}")


def data(model: str, noise: str, seed: int, **kw):
    """The recording(s) one run of ``model`` fits."""
    if model == "lowpass2-joint":
        return [recording("lowpass2", noise, seed, **kw),
                recording("lowpass2", "white", seed + 10_000, **kw)]
    return recording(model, noise, seed, **kw)


def fit(model: str, exp):
    if model == "flexure":
        return identify_flexure(exp, k_env=K_ENV)
    if model == "lowpass2-fixed":
        return identify_lowpass2(exp, zeta=1.0)
    return identify_lowpass2(exp)


def zscores(model: str, noise: str, seeds, **kw) -> dict[str, dict[str, np.ndarray]]:
    """``{"honest": {param: z}, "white": {param: z}}`` over ``seeds``."""
    names = list(TRUTH[model])
    z = {"honest": {n: [] for n in names}, "white": {n: [] for n in names}}
    for s in seeds:
        r = fit(model, data(model, noise, s, **kw))
        for n in names:
            err = r.value(n) - TRUTH[model][n]
            z["honest"][n].append(err / r.std(n))
            z["white"][n].append(err / r.std_white[n])
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in z.items()}


def summary(z: np.ndarray) -> tuple[float, float]:
    """``(spread, fraction with |z| < 2)``: spread is the sample std of ``z``."""
    return float(np.std(z, ddof=1)), float(np.mean(np.abs(z) < 2.0))


__all__ = ["NOISES", "TRUTH", "K_ENV", "recording", "data", "fit", "zscores", "summary"]
