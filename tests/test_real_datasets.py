"""mmtool's estimators on measurements recorded by others on real hardware.

The files live in ``../shared/datasets`` (not in the repository); every test is skipped
when that folder is absent (fixture ``shared_datasets``).  Read-only; nothing is written.

Datasets (see ``../shared/datasets/README.md``):

- EMPS: A. Janot, M. Gautier, M. Brunot, "Data Set and Reference Models of EMPS",
  Workshop on Nonlinear System Identification Benchmarks, Eindhoven, 2019.
- Silverbox: T. Wigren, J. Schoukens, "Three free data sets for development and
  benchmarking in nonlinear system identification", ECC 2013, pp. 2933-2938.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
import scipy.io

from mmtool.sysid.experiment import Experiment
from mmtool.sysid.lowpass2 import identify_lowpass2

SHA256 = {
    "DATA_EMPS.mat": "6cf6814ae14618795da0101aae2bb97ff0c6351b0501b5492751b02b07facf7e",
    "DATA_EMPS_PULSES.mat": "0eab75bb1f6b16228ee78791343a88bf9bfd9a51036ac9807d7b5fc11c0e1704",
    "SNLS80mV.csv": "f71836152adec4613ff8987b2711c10a8b7164a0d41217b7657948ede0a56c54",
}

EMPS_DT = 1e-3                      # sample index x 1 ms is exact (the t vector jitters)
SILVERBOX_DT = 2.0 ** 14 / 1e7      # fs = 1e7 / 2^14 = 610.35 Hz


def _checked(folder, name):
    path = folder / name
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert digest == SHA256[name], f"{name}: SHA-256 differs from the README; the file is not the published one"
    return path


def _emps(folder, name):
    d = scipy.io.loadmat(_checked(folder, name))
    scalars = {k: float(np.ravel(d[k])[0]) for k in ("kp", "kv", "gtau")}
    return Experiment(np.ravel(d["qg"]), np.ravel(d["qm"]), EMPS_DT, f"{name} (qg -> qm)"), scalars


def test_emps_position_loop_is_a_second_order_lowpass(shared_datasets):
    """EMPS (Janot, Gautier & Brunot 2019): reference qg -> measured position qm.

    Under ``v = kp kv (qg - qm) - kv dqm/dt`` and ``M qm'' + Fv qm' = gtau v`` (Coulomb
    friction neglected) the loop is ``K wc^2/(s^2 + 2 zeta wc s + wc^2)`` with ``K = 1``,
    ``wc^2 = gtau kv kp / M`` and ``2 zeta wc = (Fv + gtau kv) / M``; with the README's
    kp = 160.18 1/s, kv = 243.45 V s/m, gtau = 35.15 N/V and the published IDIM-LS values
    M = 95.1089 kg, Fv = 203.5034 N s/m: wc = 120.05 rad/s (19.11 Hz), zeta = 0.384.

    Measured with mmtool (SRIVC, zoh, offset estimated; 24,841 samples, ~0.1 s):
    K = 1.000014, zeta = 0.3914, fc = 20.613 Hz (wc = 129.52 rad/s, 7.9 % above the
    physical prediction, zeta 2.0 % above: the effective linear model absorbs the Coulomb
    friction and the velocity estimate of the real loop).  Simulation fit on the estimation
    record 99.992 % (relative simulation error ||e||/||y|| = 0.0045 %, the published figure
    for this loop is about 0.005 %); validation on DATA_EMPS_PULSES.mat (force pulses as an
    unmodelled disturbance) 99.920 % (relative error 0.044 %).
    """
    est, sc = _emps(shared_datasets, "DATA_EMPS.mat")
    val, _ = _emps(shared_datasets, "DATA_EMPS_PULSES.mat")
    r = identify_lowpass2(est, intersample="zoh", offset="estimate")
    assert r.converged
    assert r.value("K") == pytest.approx(1.0, abs=1e-4)
    assert r.value("fc_hz") == pytest.approx(20.61, abs=0.05)
    assert r.value("zeta") == pytest.approx(0.391, abs=0.005)
    assert r.metrics.fit_percent > 99.99
    rel_err = math.sqrt(r.metrics.mse * est.n_samples / float(est.y @ est.y))
    assert rel_err < 1e-4                           # < 0.01 % (published: about 0.005 %)
    m_val = r.validate(val)
    assert m_val.fit_percent > 99.9
    # physical prediction from the controller gains and the published inertia / friction
    M, Fv = 95.1089, 203.5034
    wc_pred = math.sqrt(sc["gtau"] * sc["kv"] * sc["kp"] / M)
    zeta_pred = (Fv + sc["gtau"] * sc["kv"]) / M / (2 * wc_pred)
    assert r.value("wc") / wc_pred == pytest.approx(1.0, abs=0.10)
    assert r.value("zeta") / zeta_pred == pytest.approx(1.0, abs=0.05)


def test_silverbox_as_mass_spring_damper(shared_datasets):
    """Silverbox (Wigren & Schoukens 2013): V1 -> V2 of an electronic Duffing oscillator.

    Linear mass-spring-damper ``K wc^2/(s^2 + 2 zeta wc s + wc^2)`` identified from the odd
    multisine part: estimation on rows 40,650..80,649 (40,000 samples), validation on rows
    80,650..127,399 (46,750 samples).  The input is a smooth band-limited signal, so foh is
    the right intersample assumption (zoh fits 73 %: half a sample of apparent delay at
    610 Hz matters for a 70 Hz resonance).

    Measured with mmtool (SRIVC, foh, ~0.3 s): resonance fc = 69.54 Hz, zeta = 0.0490,
    K = 1.025; simulation fit 87.0 % on the estimation part, 87.6 % on the validation part
    (rms error 6.7 mV).  The rest is the cubic spring: on the low-amplitude start of the
    "arrow" part (rows 0..9,999, input rms 5.7 mV vs 22 mV) the linear model fits 95.2 %
    with fc = 68.4 Hz - a hardening spring resonates higher at larger amplitude.
    """
    d = np.loadtxt(_checked(shared_datasets, "SNLS80mV.csv"), delimiter=",")
    assert d.shape == (131072, 2)
    ms = d[40650:127400]
    est = Experiment(ms[:40000, 0], ms[:40000, 1], SILVERBOX_DT, "SNLS80mV.csv rows 40650-80649")
    val = Experiment(ms[40000:, 0], ms[40000:, 1], SILVERBOX_DT, "SNLS80mV.csv rows 80650-127399")
    r = identify_lowpass2(est, intersample="foh")
    assert r.converged
    assert r.value("fc_hz") == pytest.approx(69.54, abs=0.1)
    assert r.value("zeta") == pytest.approx(0.049, abs=0.002)
    assert r.value("K") == pytest.approx(1.025, abs=0.01)
    assert r.metrics.fit_percent > 86.0
    m_val = r.validate(val)
    assert m_val.fit_percent > 86.5
    low = Experiment(d[:10000, 0], d[:10000, 1], SILVERBOX_DT, "SNLS80mV.csv rows 0-9999")
    r_low = identify_lowpass2(low, intersample="foh")
    assert r_low.metrics.fit_percent > 94.0
    assert r_low.value("fc_hz") < r.value("fc_hz") - 0.5     # hardening spring
