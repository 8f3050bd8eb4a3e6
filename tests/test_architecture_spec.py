"""One definition per architecture: the LTI controller, the export and the emulator agree.

The LTI controller is the specification's continuous state space, discretized by
python-control's Tustin map and simulated from a zero state; the export is the
specification's difference equations run by ``scipy.signal.lfilter``; the emulator's
controller runs the same difference equations sample by sample.  A small architecture
defined here alone (macro-only PI force control) is tuned, exported and emulated.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from mmtool.architectures.discrete import INITIAL_STATE, discretize
from mmtool.architectures.paper import PAPER_NAMES
from mmtool.architectures.registry import check_gains, get, names, register, unregister
from mmtool.architectures.spec import Architecture, BlockSpec, GainKey
from mmtool.emulator.controllers import make_controller
from mmtool.emulator.plant import Measurement
from mmtool.errors import OptionError
from mmtool.models import default_plant

DT = 1e-3

#: Macro-only force control with a PI: the extra architecture, defined in this file alone.
PI_MACRO = Architecture(
    name="pi_macro",
    title="macro PI force control",
    description="u_M = (k_pF + k_iF/s) e_F; the micro is held",
    gains=(GainKey("k_pF", "m/(N s)", "gain", 3e-4, "proportional force gain"),
           GainKey("k_iF", "m/(N s^2)", "gain", 1e-3, "integral force gain")),
    blocks=(BlockSpec("force_macro", "pi", "e_F", "u_M", ("k_pF", "k_iF")),),
)

GAINS = {
    "unified": {"c_F_M": 1650.0, "c_F_mu": 560.0, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009},
    "lf": {"c_F": 1045.0, "k_p": 61.7, "k_d": 6.17, "T_filter": 0.01},
    "rb": {"c_F": 2400.0},
    "pi_macro": {"k_pF": 4e-4, "k_iF": 2e-3},
}


@pytest.fixture
def pi_macro():
    register(PI_MACRO)
    yield PI_MACRO
    unregister(PI_MACRO.name)


def _random_run(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"F_des": 20.0 + 5.0 * rng.standard_normal(n), "F": 15.0 * rng.random(n),
            "xp_des": 1e-3 * rng.standard_normal(n), "xp": 2e-3 * rng.standard_normal(n)}


def _signals(run: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {"e_F": run["F_des"] - run["F"], "xp_des - xp": run["xp_des"] - run["xp"],
            "xp - xp_des": run["xp"] - run["xp_des"]}


@pytest.mark.parametrize("arch", list(PAPER_NAMES) + ["pi_macro"])
def test_lti_export_and_emulator_agree_sample_by_sample(arch, pi_macro):
    n = 400
    run = _random_run(n, seed=7)
    sig = _signals(run)
    spec = get(arch)
    assert abs(sig["e_F"][0]) > 1.0  # a non-zero first error: the first sample is tested too
    # 1. the LTI controller: python-control's Tustin map of the continuous K(s), from x = 0
    Kd = control.c2d(control.ss(*spec.matrices(GAINS[arch])), DT, method="tustin")
    Y = np.vstack([sig[m] for m in spec.measurements])
    U = np.atleast_2d(control.forced_response(Kd, T=np.arange(n) * DT, U=Y, X0=0).outputs)
    lti = {c: U[i] for i, c in enumerate(spec.commands)}
    # 2. the export: each block's b/a through lfilter, from rest
    export = discretize(arch, GAINS[arch], 1.0 / DT).simulate(sig)
    # 3. the emulator's controller, called once per sample
    ctrl = make_controller(arch, GAINS[arch], dt=DT, F_des=run["F_des"], xp_des=run["xp_des"])
    emu = np.array([ctrl(k * DT, Measurement(k * DT, run["F"][k], run["xp"][k], 0.0, 0.0,
                                              0.0, 0.0)) for k in range(n)])
    emulated = {"u_M": emu[:, 0], "u_a": emu[:, 1]}
    for c in ("u_M", "u_a"):
        ref = lti.get(c, np.zeros(n))
        np.testing.assert_allclose(export[c], ref, rtol=0, atol=1e-9, err_msg=f"export {c}")
        np.testing.assert_allclose(emulated[c], ref, rtol=0, atol=1e-9, err_msg=f"emulator {c}")
    scale = max(np.max(np.abs(v)) for v in lti.values())
    assert scale > 1e-3  # the comparison is not between zeros
    # reset() returns the emulator's controller to rest
    ctrl.reset()
    first = ctrl(0.0, Measurement(0.0, run["F"][0], run["xp"][0], 0.0, 0.0, 0.0, 0.0))
    assert first == pytest.approx(tuple(emulated[c][0] for c in ("u_M", "u_a")), abs=1e-15)


def test_initial_state_is_stated_in_the_export():
    d = discretize("lf", GAINS["lf"], 1000.0).to_dict()
    assert d["initial_state"] == INITIAL_STATE and INITIAL_STATE.startswith("zero")
    assert d["blocks"]["position_macro"]["law"] == "k_p + k_d s/(T_filter s + 1)"
    assert d["blocks"]["force_micro"]["law"] == "1/c_F"


@pytest.mark.parametrize("gains,match", [
    ({"c_F": 0.0}, r"damping 'c_F' = 0 is not allowed .* use inf \(JSON null\)"),
    ({"c_F": "fast"}, r"gain 'c_F' must be a number, got 'fast'"),
    ({"c_F": float("nan")}, r"gain 'c_F' must be a number"),
    ({}, r"rb gains miss key 'c_F'"),
], ids=["zero-damping", "string", "nan", "missing"])
def test_one_gains_validator_for_every_consumer(gains, match):
    """Tuning's LTI controller, the export and the emulator refuse the same gains alike."""
    for call in (lambda: get("rb").matrices(gains), lambda: discretize("rb", gains, 1000.0),
                 lambda: make_controller("rb", gains, dt=DT)):
        with pytest.raises(OptionError, match=match):
            call()


def test_null_is_an_infinite_damper_everywhere():
    g = {"c_F_M": None, "c_F_mu": 560.0, "k_x": 1.0, "c_x": 0.0, "T_filter": 0.01}
    assert check_gains("unified", g)["c_F_M"] == math.inf
    A, B, C, D = get("unified").matrices(g)
    assert D[0, 0] == 0.0
    assert {b.name: b.b for b in discretize("unified", g, 1000.0).blocks}["force_macro"] == (0.0,)
    assert make_controller("unified", g, dt=DT)(0.0, Measurement(0, 5.0, 0, 0, 0, 0, 0))[0] == 0.0


def test_lf_without_derivative_still_needs_a_positive_filter_constant():
    """The T_filter rule is one rule: > 0 s, for every consumer (it used to be accepted by the
    emulator, refused by the LTI controller and crash the export)."""
    g = {"c_F": 1000.0, "k_p": 2.0, "k_d": 0.0, "T_filter": 0.0}
    for call in (lambda: get("lf").matrices(g), lambda: discretize("lf", g, 1000.0),
                 lambda: make_controller("lf", g, dt=DT)):
        with pytest.raises(OptionError, match=r"'T_filter' must be a finite time constant > 0 s .* e\.g\. 0\.01"):
            call()


def test_unknown_architecture_is_one_message():
    for call in (lambda: get("pid"), lambda: check_gains("pid", {}), lambda: make_controller("pid", {}, dt=DT),
                 lambda: discretize("pid", {}, 1000.0)):
        with pytest.raises(OptionError, match=r"architecture 'pid' unknown; use one of unified, lf, rb"):
            call()


@pytest.mark.parametrize("bad,match", [
    (dict(blocks=(BlockSpec("b", "pid7", "e_F", "u_M", ("k",)),)), r"law 'pid7' unknown"),
    (dict(blocks=(BlockSpec("b", "gain", "F", "u_M", ("k",)),)), r"input 'F' unknown"),
    (dict(blocks=(BlockSpec("b", "gain", "e_F", "u_x", ("k",)),)), r"output 'u_x' unknown"),
    (dict(blocks=(BlockSpec("b", "pdt1", "e_F", "u_M", ("k",)),)), r"needs 3 gain keys"),
    (dict(blocks=(BlockSpec("b", "gain", "e_F", "u_M", ("q",)),)), r"uses gain 'q', which is not among"),
], ids=["law", "input", "output", "arity", "key"])
def test_a_malformed_specification_is_refused(bad, match):
    kw = dict(name="x", title="x", gains=(GainKey("k", "-", "gain", 1.0),))
    with pytest.raises(OptionError, match=match):
        Architecture(**{**kw, **bad})


def test_registry_refuses_duplicates_and_protects_the_papers(pi_macro):
    assert names()[:3] == PAPER_NAMES and "pi_macro" in names()
    with pytest.raises(OptionError, match="registered already"):
        register(PI_MACRO)
    with pytest.raises(OptionError, match="cannot be unregistered"):
        unregister("lf")


@pytest.mark.slow
def test_an_architecture_defined_here_alone_is_tuned_exported_and_emulated(pi_macro):
    """One new specification entry, nothing else: tune (H-infinity weight loop), export, emulate."""
    from mmtool.emulator.experiments.collision import collision_experiment
    from mmtool.tuning.tune import tune

    plant = default_plant()
    r = tune(plant, arch="pi_macro", axis="x", export_rate_hz=1000.0, starts=1, rel_tol=0.05, seed=0)
    assert r.stable and r.gamma < 1.0 and r.bandwidth_hz > 0.5
    assert set(r.gains) == {"k_pF", "k_iF"}
    d = r.to_dict()
    assert d["units"] == {"k_pF": "m/(N s)", "k_iF": "m/(N s^2)"}
    assert d["export"]["blocks"]["force_macro"]["a"] == pytest.approx([1.0, -1.0])  # the integrator
    res = collision_experiment(plant.axis("x"), "pi_macro", r.gains, gap=2e-3, runs=1, seed=0)
    run = res.runs[0]
    assert run.t_contact is not None and run.t_force is not None  # reaches contact and F_des


def test_a_copied_controller_carries_its_state_and_runs_apart():
    """The emulator copies controllers mid-run (segmented runs): a copy continues from the same
    state and does not share it with the original."""
    import copy
    import pickle

    run = _random_run(50, seed=3)
    ctrl = make_controller("unified", GAINS["unified"], dt=DT, F_des=run["F_des"], xp_des=run["xp_des"])
    m = [Measurement(k * DT, run["F"][k], run["xp"][k], 0.0, 0.0, 0.0, 0.0) for k in range(50)]
    for k in range(20):
        ctrl(k * DT, m[k])
    twin = copy.deepcopy(ctrl)
    pickled = pickle.loads(pickle.dumps(ctrl))
    assert twin._rt.state == ctrl._rt.state != (0.0,)
    a = [ctrl(k * DT, m[k]) for k in range(20, 50)]
    assert [twin(k * DT, m[k]) for k in range(20, 50)] == a
    assert [pickled(k * DT, m[k]) for k in range(20, 50)] == a


def test_a_filter_the_emulator_cannot_sample_is_refused_naming_the_gain():
    """A PDT1 pole above the emulator's Nyquist frequency: refused, naming T_filter and its bound."""
    g = {"c_F": 1000.0, "k_p": 2.0, "k_d": 0.2, "T_filter": 3e-4}
    with pytest.raises(OptionError, match=r"emulator controller rate 1000 Hz: .* 530.5 Hz .* "
                                          r"\(T_filter = 0.0003 s: use T_filter >= 0.000318 s"):
        make_controller("lf", g, dt=DT)
