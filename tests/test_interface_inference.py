"""The default plant's true macro and robot interface are derived from the paper's delay-free fit.

``docs/models.md`` section 7; ``benchmarks/infer_interface.py`` prints the whole table.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mmtool.emulator.interface_inference import infer_interface, true_macro
from mmtool.emulator.recordings import RecordingPlan, macro_sweep
from mmtool.errors import OptionError
from mmtool.models import (DEFAULT_ROBOT, PAPER_TABLE, TRUE_MACRO_TABLE, LowPass2, RobotInterface,
                           default_axis, default_plant)
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.lowpass2 import identify_lowpass2

QUIET = dict(noise_F=0.0, noise_xp=0.0, noise_xa=0.0, noise_xM=0.0, noise_vM=0.0, noise_va=0.0,
             lsb_F=0.0, lsb_x=0.0, lsb_xM=0.0, lsb_v=0.0)


def _delay_free_fit(ax, plan, seed=0):
    rec = macro_sweep(ax, plan, seed=seed)
    return identify_lowpass2(Experiment(u=rec.commands["u_M"], y=rec.measured["vM"], dt=rec.dt),
                             zeta=1.0, intersample="zoh", offset="estimate")


def test_default_plant_declares_the_inferred_interface_and_the_true_macro():
    p = default_plant()
    for a, ax in p.axes.items():
        assert ax.robot == DEFAULT_ROBOT == RobotInterface(period_s=0.008, delay_s=0.001)
        t = TRUE_MACRO_TABLE[a]
        assert (ax.macro.K, ax.macro.zeta, ax.macro.fc_hz) == pytest.approx((t["K_M"], 1.0, t["fc_M_hz"]))
        # the true loop is faster and has a lower gain than the paper's delay-free fit of it
        assert ax.macro.fc_hz > PAPER_TABLE[a]["fc_M_hz"] and ax.macro.K < PAPER_TABLE[a]["K_M"]
    assert PAPER_TABLE["x"]["K_M"] == 1.25 and PAPER_TABLE["x"]["fc_M_hz"] == 3.20
    assert p.to_dict()["inferred"]["robot"] == {"period_s": 0.008, "delay_s": 0.001}


@pytest.mark.parametrize("axis", ["x", "z"])
def test_delay_free_fit_of_the_default_macro_returns_the_paper(axis):
    """Noise-free sweeps of the default plant's true macro, through its interface, give the
    paper's K, fc under the paper's fit: the table's numbers are derived, not chosen."""
    plan = replace(RecordingPlan(), sensors=replace(RecordingPlan().sensors, **QUIET))
    r = _delay_free_fit(default_axis(axis), plan)
    assert r.value("K") == pytest.approx(PAPER_TABLE[axis]["K_M"], rel=3e-4)
    assert r.value("fc_hz") == pytest.approx(PAPER_TABLE[axis]["fc_M_hz"], rel=3e-4)
    # ... and a fit % near the paper's 91.6 +- 0.6 % (noise-free, so a little higher)
    assert 91.6 - 0.6 < r.metrics.fit_percent < 92.6
    # without the interface the true macro is fitted exactly: the bias is the interface's
    ideal = _delay_free_fit(default_axis(axis).with_robot(period_s=None, delay_s=0.0), plan)
    assert ideal.value("fc_hz") == pytest.approx(TRUE_MACRO_TABLE[axis]["fc_M_hz"], rel=1e-5)


def test_true_macro_solves_a_short_plan():
    plan = RecordingPlan(macro_duration=4.0, rest=0.2, fade=0.3)
    tgt = LowPass2.from_fc_hz(1.25, 1.0, 3.2)
    r = true_macro(tgt, RobotInterface(0.004, 0.002), axis=default_axis("x"), plan=plan, sweeps=2, seed=1)
    assert (r.K_fit, r.fc_fit_hz) == pytest.approx((1.25, 3.2), rel=1e-4)
    assert r.K < 1.25 and r.fc_hz > 3.2 and r.sweeps == 2 and r.fits >= 3
    assert np.isfinite(r.fit_std) and r.fit_percent < r.fit_noise_free
    # the emulated sweeps of the result really fit back to the target
    ax = replace(default_axis("x"), macro=r.macro, robot=RobotInterface(0.004, 0.002))
    quiet = replace(plan, sensors=replace(plan.sensors, **QUIET))
    assert _delay_free_fit(ax, quiet).value("fc_hz") == pytest.approx(3.2, rel=1e-4)
    assert set(r.to_dict()) >= {"K", "fc_hz", "fit_percent", "fit_noise_free", "delay_s", "period_s"}
    with pytest.raises(OptionError, match="zeta must be 1"):
        true_macro(LowPass2.from_fc_hz(1.25, 0.7, 3.2), DEFAULT_ROBOT, axis=default_axis("x"))


def test_infer_interface_chooses_the_latency_nearest_the_fit():
    plan = RecordingPlan(macro_duration=4.0, rest=0.2, fade=0.3)
    tgt = {"x": LowPass2.from_fc_hz(1.25, 1.0, 3.2)}
    res = infer_interface(tgt, {"x": default_axis("x")}, period_s=0.008, delays_s=[0.0, 0.004],
                          target_fit_percent=86.0, plan=plan, sweeps=0)
    fits = {r.delay_s: r.fit_percent for r in res.rows}
    assert fits[0.0] > fits[0.004]  # more latency, worse delay-free fit
    assert res.delay_s == min(fits, key=lambda d: abs(fits[d] - 86.0))
    assert res.interface == RobotInterface(0.008, res.delay_s)
    assert set(res.chosen) == {"x"} and res.to_dict()["delay_s"] == res.delay_s
