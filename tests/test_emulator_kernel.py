"""The compiled stepping loop (mmtool.emulator.kernel) against the Python reference loop."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from mmtool.architectures.discrete import discretize
from mmtool.architectures.spec import SIGNALS
from mmtool.emulator.controllers import ArchitectureController, CommandPlayer, make_controller
from mmtool.emulator.kernel import block_program
from mmtool.emulator.plant import AxisEmulator, EmulatorConfig, Measurement, State
from mmtool.errors import OptionError, UnstableError
from mmtool.models import default_axis

AX = default_axis("x")
UNIFIED = {"c_F_M": 3000.0, "c_F_mu": 1000.0, "k_x": 10.0, "c_x": 0.05, "T_filter": 0.01}
LF = {"c_F": 1045.0, "k_p": 20.0, "k_d": 2.0, "T_filter": 0.01}


class _Opaque:
    """Hides the controller's linear program: the emulator runs its Python loop."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self):
        self.inner.reset()

    def __call__(self, t, m):
        return self.inner(t, m)


def _assert_same(a, b, tol=1e-12):
    ca, cb = a.columns(), b.columns()
    assert ca.keys() == cb.keys()
    for k in ca:
        x, y = np.asarray(ca[k], dtype=float), np.asarray(cb[k], dtype=float)
        scale = max(1.0, float(np.max(np.abs(y)))) if y.size else 1.0
        assert np.max(np.abs(x - y), initial=0.0) <= tol * scale, k


def _both(em, make, duration, **kw):
    fast = em.run(make(), duration, **kw)
    ref = em.run(_Opaque(make()), duration, **kw)
    return fast, ref


@pytest.mark.parametrize("arch, gains", [("unified", UNIFIED), ("lf", LF)])
def test_collision_with_many_contact_and_end_stop_switches_equals_the_python_loop(arch, gains):
    # 10 mm gap (outside the range of motion): bouncing contact and end-stop hits
    em = AxisEmulator(AX, EmulatorConfig(noise_F=0.05, noise_xp=1e-6, noise_xa=1e-6))
    assert em.config.robot_steps == 8 and em.config.delay_steps == 1  # the default robot interface
    fast, ref = _both(em, lambda: make_controller(arch, gains, dt=1e-3, F_des=20.0), 6.0, surface=10e-3,
                      initial=State(xM=0.0, xa=0.0, xp=0.0), seed=3)
    switches = np.count_nonzero(np.diff(ref.true["contact"].astype(int)))
    assert switches >= (20 if arch == "unified" else 1)
    if arch == "unified":
        assert np.count_nonzero(np.diff(ref.true["end_stop"])) >= 20
    _assert_same(fast, ref)
    # same arithmetic in the same order: in practice identical to the bit
    assert all(np.array_equal(fast.columns()[k], ref.columns()[k]) for k in fast.columns())


def test_substeps_quantization_limits_and_callable_references_equal_the_python_loop():
    cfg = EmulatorConfig(dt=1e-3, substeps=3, robot_period=6e-3, robot_delay=2e-3, noise_F=0.05,
                         lsb_F=0.01, noise_xp=1e-6, lsb_x=1e-7, noise_xM=2e-6, lsb_xM=1e-6, noise_vM=1e-4,
                         noise_va=1e-4, lsb_v=1e-5, macro_v_max=0.005)
    em = AxisEmulator(replace(AX, v_max=0.01), cfg)
    surf = em.surface_for_preload(5.0)

    def F_des(t):
        return 5.0 + 20.0 * math.sin(2 * math.pi * 2.0 * t)  # leaves the surface at the troughs

    fast, ref = _both(em, lambda: make_controller("unified", UNIFIED, dt=1e-3, F_des=F_des,
                                                  xp_des=np.full(3000, 1e-4)), 3.0, surface=surf, seed=5)
    assert np.count_nonzero(np.diff(ref.true["contact"].astype(int))) >= 10
    assert np.any(np.abs(ref.commands["u_M"]) > 0.005) and np.any(np.abs(ref.commands["u_a"]) > 0.01)  # both clip
    _assert_same(fast, ref)


def test_open_loop_fallback_with_events_equals_the_python_loop():
    em = AxisEmulator(AX, EmulatorConfig(substeps=2, noise_F=0.05, lsb_F=0.01))
    n = 4000
    k = np.arange(n)
    uM = 0.02 * np.sin(2 * np.pi * 3e-3 * k)
    ua = 0.05 * np.sign(np.sin(2 * np.pi * 2e-3 * k))
    fast = em.run_open_loop(uM, ua, surface=0.0, seed=2)
    ref_em = AxisEmulator(AX, em.config)
    ref_em.compiled = False
    ref = ref_em.run_open_loop(uM, ua, surface=0.0, seed=2)
    assert np.count_nonzero(np.diff(ref.true["contact"].astype(int))) >= 10
    assert np.count_nonzero(np.diff(ref.true["end_stop"])) >= 10
    _assert_same(fast, ref)
    player, ref2 = _both(em, lambda: CommandPlayer(uM, ua), n * 1e-3, surface=0.0, seed=2)
    _assert_same(player, ref2)
    _assert_same(player, ref)


def test_controller_state_after_a_compiled_run_is_that_of_the_calls():
    em = AxisEmulator(AX)
    surf = em.surface_for_preload(10.0)
    a = make_controller("lf", LF, dt=1e-3, F_des=np.linspace(10, 20, 500))
    b = make_controller("lf", LF, dt=1e-3, F_des=np.linspace(10, 20, 500))
    em.run(a, 0.3, surface=surf, seed=1)
    em.run(_Opaque(b), 0.3, surface=surf, seed=1)
    assert a._k == b._k == 300
    assert a._rt.state == b._rt.state
    # the references continue from sample 300 in both
    m = Measurement(0.3, 12.0, 1e-5, 0.0, 0.0, 0.0, 0.0)
    assert a(0.3, m) == b(0.3, m)


def test_block_program_is_the_runtime_term_by_term():
    # every architecture's difference equations, compiled, against DiscreteRuntime.step
    from mmtool.architectures.registry import names

    rng = np.random.default_rng(0)
    for arch in names():
        try:
            ctrl = ArchitectureController(arch, {**UNIFIED, **LF, "c_F": 2400.0}, dt=1e-3)
        except OptionError:
            continue
        em = AxisEmulator(AX, EmulatorConfig(noise_F=0.5, noise_xp=1e-5))
        surf = em.surface_for_preload(10.0)
        ref = copy.deepcopy(ctrl)
        seed = int(rng.integers(1000))
        try:
            fast = em.run(ctrl, 0.5, surface=surf, seed=seed)
        except UnstableError:
            continue
        slow = em.run(_Opaque(ref), 0.5, surface=surf, seed=seed)
        _assert_same(fast, slow)


def test_errors_are_those_of_the_python_loop():
    em = AxisEmulator(AX)
    surf = em.surface_for_preload(10.0)
    bad = {**UNIFIED, "c_F_M": -3.0}
    with pytest.raises(UnstableError) as fast:
        em.run(make_controller("unified", bad, dt=1e-3, F_des=20.0), 5.0, surface=surf)
    with pytest.raises(UnstableError) as ref:
        em.run(_Opaque(make_controller("unified", bad, dt=1e-3, F_des=20.0)), 5.0, surface=surf)
    assert str(fast.value) == str(ref.value) and fast.value.t == ref.value.t
    inf = make_controller("unified", UNIFIED, dt=1e-3, F_des=lambda t: math.inf if t > 0.01 else 10.0)
    with pytest.raises(OptionError, match=r"non-finite commands .* at t = 0.011 s"):
        em.run(inf, 1.0, surface=surf)


def test_short_array_reference_runs_the_python_loop_and_raises_there():
    em = AxisEmulator(AX)
    ctrl = make_controller("rb", {"c_F": 2400.0}, dt=1e-3, F_des=np.full(10, 5.0))
    assert ctrl.linear_program(20, 1e-3) is None
    with pytest.raises(OptionError, match="array has 10 samples"):
        em.run(ctrl, 0.02)


def test_block_program_layout():
    d = discretize("unified", UNIFIED, 1000.0)
    p = block_program(d.blocks, SIGNALS, np.zeros((3, 2)), d.runtime().state, lambda h: None)
    assert p.blk_in.size == len(d.blocks) and p.z0.size == len(d.runtime().state)
    assert not p.direct


def test_experiments_give_identical_results_with_the_python_loop(monkeypatch):
    from mmtool.emulator.experiments.collision import collision_experiment
    from mmtool.emulator.experiments.trajectory import trajectory_experiment

    def both():
        return (collision_experiment(AX, "lf", LF, gap=10e-3, runs=2, duration=3.0).to_dict(),
                trajectory_experiment(AX, "unified", UNIFIED, runs=1, cycles=1).to_dict())

    fast = both()
    monkeypatch.setattr(AxisEmulator, "compiled", False)
    assert both() == fast
