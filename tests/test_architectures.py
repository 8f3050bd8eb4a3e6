"""Tests of the axis plant, the three closed loops and the generalized plants."""

import math

import numpy as np
import pytest

from mmtool.errors import OptionError, PlantError
from mmtool.models import default_plant
from mmtool.architectures.paper import PAPER_NAMES as ARCHS
from mmtool.architectures.registry import get
from mmtool.tuning.loops import closed_loop, closed_loop_matrices
from mmtool.tuning.plant import physical_plant, plant_variants
from mmtool.tuning.synthesis import controller_structure, generalized_plant, synthesis_plant
from mmtool.tuning.hinfnorm import hinf_norm, spectral_abscissa
from mmtool.tuning.weights import paper_weights

AX = default_plant().axis("x")
GAINS = {
    "unified": {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009},
    "lf": {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01},
    "rb": {"c_F": 2400.0},
}
W = 2 * math.pi * np.array([0.3, 3.0, 10.0, 27.0, 80.0])


def _resp(sys, w):
    return np.array([complex(sys(1j * x)) for x in w])


def test_micro_path_is_the_papers_G_mu_and_macro_path_integrates_G_M():
    ss = physical_plant(AX).ss()
    np.testing.assert_allclose(_resp(ss["xp", "u_a"], W), _resp(AX.micro_tf(), W), rtol=1e-9)
    import control

    s = control.tf("s")
    np.testing.assert_allclose(_resp(ss["x_M", "u_M"], W), _resp(AX.macro.tf() / s, W), rtol=1e-9)
    # F = k_env (x_M + xp): with the macro moving, the passive mass is base-excited:
    # m (x_M + xp)'' = -k_env (x_M + xp) - c xp' - k xp  ->  (x_M + xp)/x_M = (c s + k)/(m s^2 + c s + k + k_env)
    fx = AX.flexure
    G_abs = _resp(ss["F", "u_M"], W) / AX.k_env / _resp(ss["x_M", "u_M"], W)
    expect = (fx.c * 1j * W + fx.k) / (fx.m * (1j * W) ** 2 + fx.c * 1j * W + fx.k + AX.k_env)
    np.testing.assert_allclose(G_abs, expect, rtol=1e-9)


def test_held_manipulators_drop_their_states():
    assert physical_plant(AX).A.shape == (8, 8)
    assert physical_plant(AX, micro=False).states == ("v_M", "a_M", "x_M", "xp", "vp")
    assert physical_plant(AX, macro=False).states == ("v_a", "a_a", "xa", "xp", "vp")


def test_free_air_plant_has_no_force_and_nothing_reads_the_robot_position():
    from dataclasses import replace

    from mmtool.models import Environment

    pp = physical_plant(replace(AX, env=Environment(0.0)))
    iF, ixM = 0, pp.states.index("x_M")
    assert not pp.C[iF].any() and not pp.D[iF].any()        # F = k_env (x_M + xp) = 0
    assert not pp.A[:, ixM].any()                            # x_M is read by no state ...
    assert not pp.C[[0, 1, 2, 3], ixM].any()                 # ... and by no measured signal


@pytest.mark.parametrize("arch", ARCHS)
def test_closed_loops_track_force_and_centre_the_micro(arch):
    cl = closed_loop(AX, arch, GAINS[arch])
    assert spectral_abscissa(cl.A) < 0
    assert float(np.real(cl["F", "F_des"].dcgain())) == pytest.approx(1.0, abs=1e-9)
    if arch != "rb":  # the macro re-centres the passive side
        assert abs(float(np.real(cl["xp", "F_des"].dcgain()))) < 1e-12
    else:
        assert float(np.real(cl["xa", "F_des"].dcgain())) == 0.0


def test_unified_control_law_signs():
    """u_a = e_F/c_F_mu + G_x (xp_des - xp): a static check of every path's sign."""
    g = dict(GAINS["unified"], c_x=0.0)
    Ak, Bk, Ck, Dk = get("unified").matrices(g)
    assert get("unified").measurements == ("e_F", "xp_des - xp") and get("unified").commands == ("u_M", "u_a")
    K0 = Dk - Ck @ np.linalg.solve(Ak, Bk)
    np.testing.assert_allclose(K0, [[1 / 1650.0, 0.0], [1 / 560.0, 1.0]])
    Ak, Bk, Ck, Dk = get("lf").matrices(GAINS["lf"])
    np.testing.assert_allclose(Dk - Ck @ np.linalg.solve(Ak, Bk), [[0.0, 20.0], [1 / 1045.0, 0.0]])
    # lf: +xp (extended) drives the macro toward the environment (+u_M): a closed-loop DC check
    cl = closed_loop(AX, "lf", GAINS["lf"], outputs=["x_M"])
    assert float(np.real(cl["x_M", "xp_des"].dcgain())) < 0  # xp_des > 0 -> macro retracts


def test_gains_theta_round_trip_and_signs():
    th = get("unified").values(GAINS["unified"])
    assert th["g_F_M"] == pytest.approx(1 / 1650.0)
    assert get("unified").gains_from_values(th) == pytest.approx(GAINS["unified"])
    assert get("rb").gains_from_values({"g_F": 0.0}) == {"c_F": math.inf}
    assert get("unified").signs(GAINS["unified"]) == {"c_F_M": "+", "c_F_mu": "+", "k_x": "+", "c_x": "-"}
    with pytest.raises(OptionError, match=r"gains: lf gains miss key 'k_d'"):
        get("lf").values({"c_F": 1.0, "k_p": 1.0, "T_filter": 0.01})
    with pytest.raises(OptionError, match=r"--arch: architecture 'ff' unknown; use one of unified, lf, rb"):
        closed_loop(AX, "ff", {})


@pytest.mark.parametrize("arch", ARCHS)
def test_generalized_plant_channels(arch):
    ws = paper_weights(wco_F=2 * math.pi * 20)
    sp = synthesis_plant(AX, arch, ws)
    assert sp.z_names == (("p_F",) if arch == "rb" else ("p_F", "p_x", "p_v"))
    A, B, C, D = sp.close(*get(arch).matrices(GAINS[arch]))
    # at high frequency e_F -> F_ref r, so |p_F| -> K_hf,F F_ref / F_norm = 0.5
    assert abs(D[0, 0]) == pytest.approx(0.5)
    hf = C[0] @ np.linalg.solve(1j * 1e7 * np.eye(A.shape[0]) - A, B[:, 0]) + D[0, 0]
    assert abs(hf) == pytest.approx(0.5, rel=1e-3)
    # p_F at 1 rad/s: W_F(j) e_F(j)/F_norm with e_F from the physical closed loop
    cl = closed_loop(AX, arch, GAINS[arch], outputs=["e_F", "xp", "u_a"])
    w = 2 * math.pi * 3.0
    T = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
    eF = complex(cl["e_F", "F_des"](1j * w))
    assert T[0, 0] == pytest.approx(ws.F(1j * w) * eF / 20.0, rel=1e-9)
    if arch != "rb":
        xp = complex(cl["xp", "F_des"](1j * w))
        assert T[1, 0] == pytest.approx(-ws.x(1j * w) * xp / 2.5e-3, rel=1e-9)
        ua = complex(cl["u_a", "F_des"](1j * w))
        assert T[2, 0] == pytest.approx(10.0 * ua, rel=1e-9)


@pytest.mark.parametrize("arch", ARCHS)
def test_structured_controller_matches_the_independent_one(arch):
    """The tunable structure handed to hinfstruct, at the gains' values, and the fixed LTI
    controller give the same closed-loop norm."""
    from mmtool.tuning.generalized import closed_loop_norm

    th = get(arch).values(GAINS[arch])
    ctrl = controller_structure(arch, init=th)
    ws = paper_weights(wco_F=2 * math.pi * 30)
    ref = hinf_norm(synthesis_plant(AX, arch, ws).close(*get(arch).matrices(GAINS[arch])))
    got = closed_loop_norm(generalized_plant(AX, arch, ws), ctrl, th)
    assert got.gamma == pytest.approx(ref.gamma, rel=1e-8)
    assert set(ctrl.values()) == set(th)


def test_physical_signs_bound_the_gains():
    ctrl = controller_structure("unified", physical_signs=True)
    assert all(p.lower == 0.0 for p in ctrl.params if p.name != "T_filter")
    free = controller_structure("unified")
    assert all(p.lower == -math.inf for p in free.params if p.name != "T_filter")
    assert set(p.name for p in free.params) == {"g_F_M", "g_F_mu", "k_x", "c_x", "T_filter"}
    assert get("lf").keys == ("c_F", "k_p", "k_d", "T_filter")


def test_plant_variants():
    v = plant_variants(AX)
    assert [label for label, _ in v] == ["macro/flexure low", "macro/flexure high"]
    assert v[1][1].flexure.k == 30e3
    assert closed_loop_matrices(v[1][1], "rb", GAINS["rb"])[0].shape == (5, 5)
