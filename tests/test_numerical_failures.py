"""Numerical failure is reported, never hidden (the "Reliability" issue).

Every case below asserts the project's own exception (or the documented result flag) *and* the
message: the cause and a hint.  CLI paths go through ``CliRunner`` and check the exit status
(3 = numerical, see ``mmtool.errors``), one ``mmtool: error:`` line and no traceback.

Cases already covered elsewhere (not repeated here):
``test_srivc.py`` (one-sine input n=4/m=1 -> DataError; b_0 = 0 constraint -> ConvergenceError;
max_iter=2 -> converged=False), ``test_structured.py`` / ``test_cli_hinfstruct.py`` (an unstable
mode that u cannot reach -> UnstableError, exit 3), ``test_weightloop.py`` / ``test_cli_tune.py``
(scaling A with K_hf,F = 10 and --wco-x 0.5 -> InfeasibleError, exit 3).

Exit-status decision for a non-converged fit: a non-converged SRIVC fit is a *result*
(interface contract: ``converged=False`` + message, no exception), so ``mmtool identify`` exits 0,
prints ``NOT converged (<message>)`` and writes ``"converged": false`` plus the message into the
JSON.
"""

from __future__ import annotations

import functools
import json
import re

import control
import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.architectures.blocks import Gain
from mmtool.architectures.controller import Controller
from mmtool.cli import app
from mmtool.emulator import plant as emu_plant
from mmtool.emulator.experiments.bandwidth import bandwidth_experiment
from mmtool.emulator.experiments.collision import collision_experiment
from mmtool.emulator.experiments.assembly import peg_in_hole_experiment
from mmtool.emulator.experiments.trajectory import trajectory_experiment
from mmtool.emulator.plant import AxisEmulator
from mmtool.errors import ConvergenceError, DataError, InfeasibleError, UnstableError
from mmtool.contract import save_plant
from mmtool.io import write_table
from mmtool.models import default_plant
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.simulate import lsim_ct
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.srivc import srivc
from mmtool.tuning.generalized import GeneralizedPlant
from mmtool.tuning.hinfstruct import hinfstruct
from mmtool.tuning.tune import tune

runner = CliRunner()
FS = 1000.0


def _cli(*args):
    r = runner.invoke(app, ["-q", *map(str, args)])
    assert "Traceback" not in r.output, r.output
    return r


def _one_error(r, code: int, pattern: str) -> str:
    assert r.exit_code == code, r.output
    lines = [ln for ln in r.output.splitlines() if ln.startswith("mmtool: error:")]
    assert len(lines) == 1, r.output
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def _chirp(T: float = 4.0, f0: float = 1.0, f1: float = 60.0) -> np.ndarray:
    t = np.arange(int(T * FS)) / FS
    return 0.1 * np.sin(2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / T * t ** 2))


def _lowpass(K=1.25, zeta=0.45, fc_hz=26.87):
    wc = 2 * np.pi * fc_hz
    return np.array([K * wc ** 2]), np.array([1.0, 2 * zeta * wc, wc ** 2])


@pytest.fixture(scope="module")
def plant_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("num") / "plant.json"
    save_plant(p, default_plant())
    return p


# ----------------------------------------------------------------- 1. singular IV equations

def test_two_sines_cannot_identify_six_parameters():
    """n=3, m=2 has 6 parameters and needs >= 3 frequencies; two sines give a singular start."""
    t = np.arange(4000) / FS
    u = np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 20 * t)
    num, den = [1.0, 30.0, 900.0], [1.0, 40.0, 1200.0, 9000.0]
    y = lsim_ct(num, den, u, 1 / FS)
    with pytest.raises(DataError, match=r"two_sines\.csv: least-squares \(SVF start\) normal equations are "
                                         r"singular .*at least 3 distinct frequencies.*lower order"):
        srivc(Experiment(u, y, 1 / FS, "two_sines.csv"), n=3, m=2, offset="none")


def test_two_sines_steady_state_does_not_pass_as_converged():
    """The same input cut to its steady state: the filters' start-up transients make the start
    solvable, but the fit cannot settle; it must say so (converged=False + message)."""
    t = np.arange(4000) / FS
    u = np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 20 * t)
    y = lsim_ct([1.0, 30.0, 900.0], [1.0, 40.0, 1200.0, 9000.0], u, 1 / FS)
    res = srivc(Experiment(u[2000:], y[2000:], 1 / FS, "two_sines.csv"), n=3, m=2, offset="none")
    assert res.converged is False
    assert re.search(r"did not converge in 50 iterations .*check the orders n=3, m=2 and the excitation",
                     res.message)


def test_singular_iteration_with_den0():
    """One sine cannot fix the 5 parameters of n=2, m=2: with den0 given the start passes (filter
    transients), the first IV iteration is singular, and the hint does not ask for den0 again."""
    t = np.arange(3000) / FS
    u = np.sin(2 * np.pi * 10 * t)
    y = 0.7 * np.sin(2 * np.pi * 10 * t - 0.3)
    with pytest.raises(ConvergenceError, match=r"sine\.csv: SRIVC iteration 1 normal equations are singular "
                                               r"\(reciprocal condition .*lower n/m, try another den0, or use "
                                               r"a richer input$"):
        srivc(Experiment(u, y, 1 / FS, "sine.csv"), n=2, m=2, den0=[1.0, 30.0, 900.0], offset="none")


def test_max_iter_one_is_a_flagged_result():
    num, den = _lowpass()
    u = _chirp()
    y = lsim_ct(num, den, u, 1 / FS) + 0.01 * np.random.default_rng(3).standard_normal(u.size)
    res = srivc(Experiment(u, y, 1 / FS, "run.csv"), n=2, m=0, max_iter=1)
    assert res.converged is False and res.iterations == 1
    assert re.search(r"did not converge in 1 iterations .*increase max_iter", res.message)
    assert res.to_dict()["converged"] is False
    lp = identify_lowpass2(Experiment(u, y, 1 / FS, "run.csv"), max_iter=1)
    assert not lp.converged
    assert any(w.startswith("SRIVC did not converge: did not converge in 1 iterations") for w in lp.warnings)
    assert lp.to_dict()["converged"] is False


@pytest.fixture()
def noisy_csv(tmp_path):
    num, den = _lowpass()
    u = _chirp()
    y = lsim_ct(num, den, u, 1 / FS) + 0.01 * np.random.default_rng(5).standard_normal(u.size)
    f = tmp_path / "run.csv"
    write_table(f, {"t": np.arange(u.size) / FS, "u": u, "v": y})
    return f


def test_cli_non_converged_fit_is_visible(noisy_csv, tmp_path, monkeypatch):
    """A fit stopped by max_iter: exit 0 (it is a result), 'NOT converged' with the cause on the
    summary, and converged=false + the message in the JSON (not a JSON that looks fine)."""
    import mmtool.sysid.lowpass2 as est

    monkeypatch.setattr(est, "identify_lowpass2", functools.partial(est.identify_lowpass2, max_iter=1))
    out = tmp_path / "lp.json"
    r = _cli("identify", "lowpass2", noisy_csv, "--input", "u", "--output", "v", "--time", "t", "--json", out)
    assert r.exit_code == 0, r.output
    assert re.search(r"NOT converged \(SRIVC \(n=2, m=0\), 1 iterations: did not converge in 1 iterations",
                     r.stdout)
    assert "mmtool: warning: lowpass2 fit of" in r.stderr and "SRIVC did not converge" in r.stderr
    assert "warning" not in r.stdout  # every warning on stderr (docs/errors.md)
    d = json.loads(out.read_text())
    assert d["converged"] is False and "did not converge" in d["message"]
    assert any("did not converge" in w for w in d["warnings"])


def test_cli_non_converged_fit_warns_on_stderr(noisy_csv, tmp_path, monkeypatch):
    import mmtool.sysid.lowpass2 as est

    monkeypatch.setattr(est, "identify_lowpass2", functools.partial(est.identify_lowpass2, max_iter=1))
    r = _cli("identify", "lowpass2", noisy_csv, "--input", "u", "--output", "v", "--time", "t",
             "--json", tmp_path / "lp.json")
    assert "not converge" in r.stderr.lower()


# ----------------------------------------------------------------- 2. unstable identified models

def test_unstable_system_is_flagged_not_reflected():
    """Data of a system with a pole at +1 rad/s: the estimate keeps the unstable pole (reflection
    is used for the prefilter only, and the message says so) and ``stable`` is False."""
    u = np.random.default_rng(1).standard_normal(3000)
    y = lsim_ct([2.0], [1.0, 3.0, -4.0], u, 1 / FS)  # poles +1 and -4
    res = srivc(Experiment(u, y, 1 / FS, "unstable.csv"), n=2, m=0, offset="none")
    assert res.stable is False
    assert np.max(np.roots(res.den).real) == pytest.approx(1.0, rel=1e-2)
    assert "stabilised by root reflection" in res.message
    assert re.search(r"the estimated denominator is unstable \(pole with real part 1(\.\d+)? rad/s\)",
                     res.message)


def test_non_minimum_phase_zero_is_kept():
    """A right-half-plane zero is identified as such (nothing is silently reflected)."""
    u = np.random.default_rng(2).standard_normal(3000)
    num, den = [-1.0, 10.0], [1.0, 4.0, 40.0]
    res = srivc(Experiment(u, lsim_ct(num, den, u, 1 / FS), 1 / FS, "nmp.csv"), n=2, m=1, offset="none")
    assert res.converged and res.stable
    np.testing.assert_allclose(res.num, num, rtol=1e-7)
    assert np.roots(res.num)[0] == pytest.approx(10.0, rel=1e-7)
    assert "reflection" not in res.message


def test_lowpass2_on_unstable_data_raises():
    u = _chirp()
    y = lsim_ct([2.0], [1.0, 3.0, -4.0], u, 1 / FS)
    with pytest.raises(ConvergenceError, match=r"identify lowpass2 \(unstable\.csv\): the SRIVC estimate "
                                               r"s\^2 \+ .* is not a stable second-order low-pass .*"
                                               r"check the input/output columns, their sign"):
        identify_lowpass2(Experiment(u, y, 1 / FS, "unstable.csv"))


# ----------------------------------------------------------------- 3. no stabilizing controller

def test_margin_blocked_by_a_mode_the_controller_cannot_move():
    """A stable but slow mode (-0.01 1/s) that u cannot reach: no controller meets -0.05 1/s."""
    A = np.diag([-0.01, -1.0])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])  # w drives mode 1, u only mode 2
    C = np.array([[1.0, 1.0], [0.0, 1.0]])
    gp = GeneralizedPlant(control.ss(A, B, C, np.zeros((2, 2))), nw=1, nu=1, ny=1)
    with pytest.raises(UnstableError, match=r"no start found a controller with spectral abscissa <= -0\.05 "
                                            r"\(2 starts, seed 0; the best reached -0\.01 1/s\); give a "
                                            r"stabilizing init, more starts, or a smaller margin"):
        hinfstruct(gp, Controller([(Gain("k", 0.0), 0, 0)], 1, 1), starts=2, max_iter=30)


def test_cli_hinfstruct_unreachable_unstable_mode_names_cause_and_hint(tmp_path):
    bad = {"problems": {"U2": {"A": [[0.5, 0.0], [0.0, -2.0]], "B1": [[1.0], [1.0]], "B": [[0.0], [1.0]],
                               "C1": [[1.0, 0.0]], "C": [[1.0, 1.0]], "D11": [[0.0]], "D12": [[1.0]],
                               "D21": [[0.0]]}}}
    p = tmp_path / "p.json"
    p.write_text(json.dumps(bad))
    out = tmp_path / "r.json"
    r = _cli("hinfstruct", p, "--problem", "U2", "--starts", "2", "--max-iter", "30", "--json", out)
    _one_error(r, 3, r"no start found a controller with spectral abscissa <= -0\.001 .*best reached "
                     r"0\.5 1/s.*give a stabilizing init, more starts, or a smaller margin")
    assert not out.exists()


# ----------------------------------------------------------------- 4. emulator divergence

UNIFIED_HUGE = {"c_F_M": 1e-4, "c_F_mu": 1e-4, "k_x": 1.0, "c_x": -0.98, "T_filter": 0.009}


def test_emulator_run_raises_on_divergence():
    emu = AxisEmulator(default_plant().axis("x"))
    with pytest.raises(UnstableError, match=r"the closed loop diverged at t = 0\.00\d+ s: robot (position|velocity) "
                                            r".* = .* exceeds the physical bound .*; .*retune it .* "
                                            r"check the gain signs"):
        emu.run(lambda t, m: (1e200, 0.0), 0.05)  # finite but absurd: the state overflows


def test_emulator_slow_drift_beyond_workspace():
    emu = AxisEmulator(default_plant().axis("x"))
    with pytest.raises(UnstableError, match=r"diverged at t = 0\.2\d* s: robot position x_M - x_M\(0\) = "
                                            r"1 m exceeds the physical bound \+-1 m"):
        emu.run(lambda t, m: (5.0, 0.0), 1.0)  # 5 m/s for 1 s leaves any workspace


def test_emulator_non_finite_state_is_unstable_error():
    err = emu_plant.AxisEmulator._divergence_error(0.125, [np.nan] * 8, 0.0)
    assert isinstance(err, UnstableError) and err.t == 0.125
    assert re.search(r"diverged at t = 0\.125 s: robot position x_M - x_M\(0\) became non-finite \(nan\)", str(err))


@pytest.mark.parametrize("func,axis,arch,gains,what", [
    (trajectory_experiment, "x", "unified", UNIFIED_HUGE, r"trajectory \(seed 0\)"),
    (trajectory_experiment, "x", "lf", {"c_F": 1045.0, "k_p": -200.0, "k_d": 2.0, "T_filter": 0.01},
     r"trajectory \(seed 0\)"),
    (collision_experiment, "x", "rb", {"c_F": 1e-5}, r"collision \(gap 2 mm, seed 0\)"),
    (peg_in_hole_experiment, "z", "rb", {"c_F": 1e-5}, r"peg-in-hole \(run 1\)"),
    (bandwidth_experiment, "x", "rb", {"c_F": 1e-5}, r"bandwidth \(seed 0\)"),
], ids=["trajectory-unified-huge-force-gain", "trajectory-lf-wrong-sign-kp", "collision-rb-huge",
        "peg-rb-huge", "bandwidth-rb-huge"])
def test_experiment_divergence_names_arch_gain_and_time(func, axis, arch, gains, what):
    kw = {"duration": 2.0} if func is bandwidth_experiment else {}
    g = ", ".join(f"{k}={v:.4g}" for k, v in gains.items())
    with pytest.raises(UnstableError, match=rf"{what}: {arch} with gains {re.escape(g)} diverged at "
                                            rf"t = [\d.]+ s \(.*exceeds the physical bound.*\); retune {arch} "
                                            rf"\(mmtool tune --arch {arch}\) or check the gain signs"):
        plant = ({a: default_plant().axis(a) for a in "xyz"} if func is peg_in_hole_experiment
                 else default_plant().axis(axis))
        func(plant, arch, gains, runs=1, **kw)


def test_cli_experiment_divergence_exit_3(plant_file, tmp_path):
    gf = tmp_path / "unified.json"
    gf.write_text(json.dumps({"arch": "unified", "axis": "x", "gains": UNIFIED_HUGE}))
    out = tmp_path / "e.json"
    r = _cli("experiment", "trajectory", plant_file, gf, "--json", out, "--runs", "1", "--quick")
    _one_error(r, 3, r"trajectory \(seed 0\): unified with gains c_F_M=0\.0001, .* diverged at t = [\d.]+ s "
                     r"\(robot velocity .*\); retune unified")
    assert not out.exists()


# ----------------------------------------------------------------- 5. weights that cannot be met

def test_abscissa_margin_no_design_meets():
    with pytest.raises(InfeasibleError, match=r"weight loop: the stability margin -100000 1/s needs w_co,F >= "
                                              r".* Hz \(weight poles -w_co/K_lf\), above the search range .*"
                                              r"use a smaller margin"):
        tune(default_plant(), arch="rb", abscissa=-1e5)


def test_cli_tune_absurd_margin_exit_3(plant_file, tmp_path):
    out = tmp_path / "t.json"
    r = _cli("tune", plant_file, "--arch", "unified", "--abscissa", "-5e3", "--json", out)  # -1e5: outside the range
    _one_error(r, 3, r"stability margin -5000 1/s needs w_co,F >= .*use a smaller margin")
    assert not out.exists()


def test_cli_tune_absurd_wco_x_exit_3(plant_file):
    r = _cli("tune", plant_file, "--arch", "lf", "--wco-x", "1e-4")
    _one_error(r, 3, r"fixed w_co,x = 0\.0001 Hz puts the pole of W_x at .* slower than the stability margin "
                     r"-0\.05 1/s.*use w_co,x >= .* Hz or a smaller margin \(--abscissa\)")
