"""The curves a tune result stores for the report (``mmtool.tuning.analysis.tune_curves``,
the tune JSON's ``curves``): they agree with an independent python-control computation of
the same closed loop, the bounds are the weights', and the stored numbers are rounded
deterministically."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from mmtool.models import default_plant
from mmtool.tuning.analysis import CURVE_DIGITS, STEP_GRID_S, analyse, tune_curves
from mmtool.tuning.loops import closed_loop
from mmtool.tuning.weights import paper_weights

#: Fixed designs of the default X axis (as in tests/test_figures.py).
GAINS = {
    "unified": {"c_F_M": 1665.0, "c_F_mu": 579.0, "k_x": 0.3715, "c_x": -0.9664, "T_filter": 0.00862},
    "lf": {"c_F": 1046.0, "k_p": 61.69, "k_d": 6.169, "T_filter": 0.01},
    "rb": {"c_F": 2478.0},
}
AX = default_plant().axis("x")
WS = paper_weights().with_wco(2 * math.pi * 10.0)
SIGNALS = {"e_F": "e_F", "x_err": "xp", "u_a": "u_a"}


@pytest.fixture(scope="module", params=list(GAINS))
def design(request):
    arch = request.param
    an = analyse(AX, arch, GAINS[arch], WS)
    return arch, an, tune_curves(AX, arch, GAINS[arch], WS, bandwidth_hz=an.bandwidth_hz)


def _close(got: np.ndarray, ref: np.ndarray, tol: float = 1e-9) -> float:
    """Largest deviation relative to the curve's scale (its largest magnitude)."""
    err = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    assert err <= tol, err
    return err


def test_frequency_curves_match_python_control(design):
    arch, an, c = design
    cl = closed_loop(AX, arch, GAINS[arch])
    H = control.frequency_response(cl, 2 * math.pi * c.f_hz).complex  # (outputs, inputs, frequencies)
    out = list(cl.output_labels)
    HF = H[out.index("F"), 0]
    _close(c.F_mag * np.exp(1j * np.radians(c.F_phase_deg)), HF)  # magnitude and phase together
    assert set(c.channels) == ({"e_F", "x_err", "u_a"} if arch != "rb" else {"e_F"})
    for name, (resp, _) in c.channels.items():
        _close(resp, np.abs(H[out.index(SIGNALS[name]), 0]))
    bw = control.frequency_response(cl["F", "F_des"], [2 * math.pi * an.bandwidth_hz]).magnitude.ravel()[0]
    assert c.bandwidth_hz == an.bandwidth_hz and c.bandwidth_mag == pytest.approx(bw, rel=1e-9)


def test_step_matches_python_control(design):
    arch, _, c = design
    cl = closed_loop(AX, arch, GAINS[arch])
    n = int(np.searchsorted(c.t_s, STEP_GRID_S[0] * (1 + 1e-12), side="right"))  # the uniform first piece
    y = control.forced_response(cl[["F", "xp"], "F_des"], T=c.t_s[:n], U=np.full(n, c.F_step)).outputs
    _close(c.step_F[:n], y[0])
    _close(c.step_xp[:n], y[1])
    assert c.t_s[0] == 0.0 and c.t_s[-1] == pytest.approx(STEP_GRID_S[2]) and np.all(np.diff(c.t_s) > 0)


def test_bounds_are_the_weights(design):
    _, _, c = design
    s = 2j * math.pi * c.f_hz
    WF, Wx = (np.abs(w.tf()(s)) for w in (WS.F, WS.x))  # python-control evaluates the weights
    np.testing.assert_allclose(c.channels["e_F"][1], WS.F_norm / (WS.F_ref * WF), rtol=1e-12)
    if "x_err" in c.channels:
        np.testing.assert_allclose(c.channels["x_err"][1], WS.x_max / (WS.F_ref * Wx), rtol=1e-12)
        np.testing.assert_allclose(c.channels["u_a"][1], 1.0 / (WS.F_ref * WS.v), rtol=1e-12)


def test_stored_curves_are_rounded_and_deterministic(design):
    _, _, c = design
    d = c.to_dict()
    assert json.dumps(d) == json.dumps(c.to_dict())
    for got, ref in ((d["F"]["mag"], c.F_mag), (d["step"]["xp"], c.step_xp), (d["f_hz"], c.f_hz),
                     (d["channels"]["e_F"]["response"], c.channels["e_F"][0])):
        got = np.asarray(got)
        assert all(float(f"{v:.{CURVE_DIGITS}g}") == v for v in got)
        np.testing.assert_allclose(got, ref, rtol=0.5 * 10.0 ** (1 - CURVE_DIGITS), atol=0)
