"""Honest standard deviations under coloured noise and the residual tests (issue 14).

A reduced version of ``benchmarks/uncertainty.py``: 30 seeds, one noise model per estimator.
``z = (estimate - truth) / std`` must have a spread (sample std) in 0.8-1.25 and ``|z| < 2`` in at
least 90 % of the runs; the white-noise std (``std_white``) fails the same check.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mmtool.errors import OptionError
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.simulate import lsim_ct
from mmtool.sysid.srivc import srivc

sys.path.insert(0, str(Path(__file__).parent))
from uncertainty_cases import recording, summary, zscores  # noqa: E402

SEEDS = range(30)


@pytest.mark.parametrize("model,noise", [("lowpass2", "ar0.9"), ("flexure", "arma2"),
                                         ("lowpass2-fixed", "ar0.5")])
def test_std_is_honest_under_coloured_noise(model, noise):
    z = zscores(model, noise, SEEDS)
    for name, zn in z["honest"].items():
        spread, inside = summary(zn)
        assert 0.8 <= spread <= 1.25, f"{model} {noise} {name}: spread of z {spread:.2f}"
        assert inside >= 0.9, f"{model} {noise} {name}: |z| < 2 in {100 * inside:.0f} % of runs"
    # the white-noise formula is too small by a factor > 1.5 with this noise
    assert max(summary(zn)[0] for zn in z["white"].values()) > 1.5


def _fourth_order(seed: int = 1):
    dt = 1e-3
    t = np.arange(20000) * dt
    u = 0.1 * np.sin(2 * np.pi * (5 * t + 0.5 * 95 / 20 * t * t))
    w, w2 = 2 * np.pi * 26.87, 2 * np.pi * 60.0
    den = np.convolve([1, 2 * 0.45 * w, w * w], [1, 2 * 0.5 * w2, w2 * w2])
    y = lsim_ct([1.3 * w * w * w2 * w2], den, u, dt)
    y = y + 0.05 * np.std(y) * np.random.default_rng(seed).standard_normal(t.size)
    return Experiment(u, y, dt, "4th-order plant")


def test_residual_tests_flag_a_model_order_too_low_and_pass_a_correct_fit():
    bad = identify_lowpass2(_fourth_order()).residuals
    assert not bad.independent and "leaves dynamics out" in bad.verdict
    good = identify_lowpass2(recording("lowpass2", "white", 0)).residuals
    assert good.white and good.independent
    coloured = identify_lowpass2(recording("lowpass2", "ar0.9", 0)).residuals
    assert not coloured.white and coloured.independent and "coloured noise" in coloured.verdict
    assert good.auto.size == 25 and good.cross.size == 51 and good.max_lag == 25


def test_identify_json_records_covariance_noise_model_and_residuals_compactly():
    r = identify_lowpass2(recording("lowpass2", "ar0.9", 0))
    d = json.loads(json.dumps(r.to_dict()))
    assert d["covariance"]["method"] == "ar-sandwich"
    assert d["covariance"]["noise_model"]["orders"][0] >= 1
    assert d["covariance"]["std_white"]["K"] < d["std"]["K"]
    res = d["residuals"]
    assert len(res["auto"]) == 25 and len(res["cross"]) == 51
    assert {"auto_band", "cross_band", "auto_outside", "cross_outside", "white", "independent",
            "verdict"} <= set(res)
    assert len(json.dumps(res)) + len(json.dumps(d["covariance"])) < 2500


def test_srivc_white_covariance_option_and_joint_fit_noise_models():
    exps = [recording("lowpass2", "white", 1), recording("lowpass2", "ar0.9", 2)]
    r = srivc(exps, n=2, m=0)
    assert r.covariance == "ar-sandwich" and len(r.noise.orders) == 2
    assert r.noise.orders[1] >= 1 and r.noise.variance_ratio[1] > 10
    w = srivc(exps[0], n=2, m=0, covariance="white")
    assert np.allclose(w.std, w.to_dict()["std"])
    assert np.allclose(w.std, np.sqrt(np.diag(w.cov_white)), rtol=0.02)
    with pytest.raises(OptionError, match="covariance"):
        srivc(exps[0], n=2, m=0, covariance="hac")
