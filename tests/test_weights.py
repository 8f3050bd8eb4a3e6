"""Tests of the performance weights and their feasibility check (docs/tuning.md section 2)."""

import math

import numpy as np
import pytest

from mmtool.errors import InfeasibleError, OptionError
from mmtool.tuning.weights import SCALINGS, Weight, check_feasible, hf_floor, paper_weights


@pytest.mark.parametrize("K_lf, K_hf, wco", [(100.0, 10.0, 2 * math.pi * 5), (1000.0, 1.0, 30.0), (100.0, 0.5, 1.0)],
                         ids=["force", "position", "scalingA-force"])
def test_weight_gains_and_realization(K_lf, K_hf, wco):
    W = Weight(K_lf, K_hf, wco)
    assert abs(W(0.0)) == pytest.approx(K_lf)
    assert abs(W(1e12j)) == pytest.approx(K_hf, rel=1e-6)
    A, B, C, D = W.ss()
    w = np.array([0.0, 0.3 * wco, wco, 7 * wco])
    ss_resp = (C @ np.linalg.solve(1j * w[:, None, None] * np.eye(1) - A, B)).ravel() + D[0, 0]
    np.testing.assert_allclose(ss_resp, W(1j * w), rtol=1e-12)
    np.testing.assert_allclose(W.tf()(1j * w), W(1j * w), rtol=1e-12)
    assert W.to_dict() == {"K_lf": K_lf, "K_hf": K_hf, "wco_hz": pytest.approx(wco / (2 * math.pi))}


def test_paper_values_and_scalings():
    ws = paper_weights()
    assert (ws.F.K_lf, ws.F.K_hf, ws.x.K_lf, ws.x.K_hf, ws.v) == (100.0, 10.0, 1000.0, 1.0, 10.0)
    assert (ws.F_ref, ws.F_norm, ws.x_max, ws.scaling) == (1.0, 20.0, 2.5e-3, "B")
    assert SCALINGS["A"] == (20.0, 20.0)
    assert hf_floor(ws) == pytest.approx(0.5)
    d = ws.to_dict()
    assert set(d) >= {"F", "x", "v", "F_ref", "F_norm", "x_max"}
    assert d["v"] == {"K": 10.0}


def test_wco_x_tied_or_fixed():
    ws = paper_weights(wco_F=10.0)
    assert ws.with_wco(50.0).x.wco == 50.0 and ws.with_wco(50.0).F.wco == 50.0
    fixed = paper_weights(wco_F=10.0, wco_x=3.0)
    assert not fixed.tie_x
    assert fixed.with_wco(50.0).x.wco == 3.0 and fixed.with_wco(50.0).F.wco == 50.0


def test_scaling_A_with_paper_K_hf_is_refused_with_the_reason_and_the_fix():
    with pytest.raises(InfeasibleError, match=r"K_hf,F = 10 is infeasible.*>= K_hf,F F_ref/F_norm = 10.*"
                                              r"use K_hf,F < 1 .*scaling B"):
        paper_weights(scaling="A")
    ws = paper_weights(scaling="A", K_hf_F=0.5)
    assert hf_floor(ws) == pytest.approx(0.5)
    check_feasible(ws)


@pytest.mark.parametrize("kw, match", [
    (dict(scaling="C"), r"--scaling: must be one of A, B, got 'C'"),
    (dict(K_lf_F=0.0), r"K_lf: must be > 0"),
    (dict(K_hf_F=-1.0), r"K_hf: must be >= 0"),
    (dict(wco_F=-1.0), r"wco: must be > 0"),
    (dict(v_max=0.0), r"v_max: must be > 0"),
], ids=["scaling", "K_lf", "K_hf", "wco", "v_max"])
def test_bad_weights(kw, match):
    with pytest.raises(OptionError, match=match):
        paper_weights(**kw)
