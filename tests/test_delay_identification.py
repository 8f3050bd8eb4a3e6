"""Input-delay identification with the SRIVC fit (``docs/identification.md``, the delay section).

Seeded synthetic lowpass2 sweeps with known input delays (whole and fractional samples): the
exact delayed simulation, the recovery of the delay (noise-free and under noise, against its
std), the other parameters, the CLI option and the manifest's robot interface.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from mmtool.cli import app
from mmtool.errors import ConvergenceError, OptionError, PlantError
from mmtool.models import RobotInterface, default_plant
from mmtool.sysid.delay import srivc_delay
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.fractional_delay import lsim_delayed
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.simulate import lsim_ct

from .manifest_fixtures import make_setup

runner = CliRunner()

# (name, K, zeta, fc_hz, rate_hz, chirp band [Hz], duration [s], noise std)
SYSTEMS = {
    "macro": (1.2, 1.0, 3.5, 1000.0, (1.0, 20.0), 20.0, 0.002),
    "micro": (1.29, 0.45, 26.87, 2000.0, (5.0, 100.0), 4.0, 0.002),
}
DELAYS = [0.0, 1.0, 2.5, 4.3]  # samples


def _sweep(name: str, delay_samples: float, *, noise: float = 0.0, seed: int = 0) -> tuple[Experiment, tuple]:
    K, zeta, fc, fs, (f0, f1), T, _ = SYSTEMS[name]
    dt = 1.0 / fs
    t = np.arange(int(round(T * fs))) * dt
    u = 0.1 * np.sin(2 * np.pi * (f0 * t + (f1 - f0) / (2 * T) * t ** 2)) * np.sin(np.pi * t / T) ** 2
    wc = 2 * np.pi * fc
    y = lsim_delayed([K * wc ** 2], [1.0, 2 * zeta * wc, wc ** 2], u, dt, delay=delay_samples * dt)
    y = y + 0.01 + noise * np.random.default_rng(seed).standard_normal(t.size)
    return Experiment(u, y, dt, f"{name} tau={delay_samples:g}"), (K, zeta, fc, dt)


def _fine_reference(num, den, u, dt, hold, delay_samples, q=10):
    """Independent reference: the hold on a grid q times finer, delayed by whole fine samples."""
    N = u.size
    uf = np.repeat(u, q) if hold == "zoh" else np.interp(np.arange(N * q) / q, np.arange(N), u)
    kd = int(round(delay_samples * q))
    ufd = np.r_[np.zeros(kd), uf[:N * q - kd]]
    return lsim_ct(num, den, ufd, dt / q, intersample=hold)[::q]


@pytest.mark.parametrize("hold", ["zoh", "foh"])
@pytest.mark.parametrize("delay", [0.0, 0.3, 1.0, 2.5, 4.3], ids=lambda d: f"{d:g}samples")
@pytest.mark.parametrize("order", [2, 3], ids=["order2", "order3"])
def test_delayed_simulation_is_exact(hold, delay, order):
    rng = np.random.default_rng(3)
    u = rng.standard_normal(800)
    u[0] = 0.0
    if order == 2:
        num, den = [1.2 * 190.0 ** 2], [1.0, 190.0, 190.0 ** 2]
    else:
        num, den = [1.0, 3.0, 50.0], np.real(np.poly([-20.0, -30 + 40j, -30 - 40j]))
    y = lsim_delayed(num, den, u, 1e-3, intersample=hold, delay=delay * 1e-3)
    ref = _fine_reference(num, den, u, 1e-3, hold, delay)
    assert np.max(np.abs(y - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_zero_delay_is_the_plain_simulation():
    u = np.random.default_rng(0).standard_normal(500)
    np.testing.assert_array_equal(lsim_delayed([4.0], [1.0, 2.0, 4.0], u, 0.01),
                                  lsim_ct([4.0], [1.0, 2.0, 4.0], u, 0.01))


@pytest.mark.parametrize("name", list(SYSTEMS))
@pytest.mark.parametrize("delay", DELAYS, ids=lambda d: f"{d:g}samples")
def test_delay_recovered_without_noise(name, delay):
    exp, (K, zeta, fc, dt) = _sweep(name, delay)
    res = identify_lowpass2(exp, delay="auto")
    assert abs(res.value("delay_s") / dt - delay) < 0.1
    assert res.value("K") == pytest.approx(K, rel=1e-3)
    assert res.value("zeta") == pytest.approx(zeta, rel=1e-3)
    assert res.value("fc_hz") == pytest.approx(fc, rel=1e-3)
    assert res.std("delay_s") >= 0 and not res.params["delay_s"].fixed
    assert res.metrics.fit_percent > 99.9


@pytest.mark.parametrize("name", list(SYSTEMS))
@pytest.mark.parametrize("delay", [1.0, 4.3], ids=lambda d: f"{d:g}samples")
def test_delay_within_3_std_under_noise(name, delay):
    z, stds = [], []
    for seed in range(4):
        exp, (K, zeta, fc, dt) = _sweep(name, delay, noise=SYSTEMS[name][6], seed=seed)
        res = identify_lowpass2(exp, delay="auto")
        err = res.value("delay_s") / dt - delay
        sd = res.std("delay_s") / dt
        assert abs(err) < 3 * sd, (seed, err, sd)
        z.append(err / sd)
        stds.append(sd)
        # K, zeta, fc as accurate as the delay-free fit of the same noise on undelayed data
        plain = identify_lowpass2(_sweep(name, 0.0, noise=SYSTEMS[name][6], seed=seed)[0])
        for p, true in (("K", K), ("zeta", zeta), ("fc_hz", fc)):
            assert abs(res.value(p) - true) < 3 * res.std(p) + 1e-12
            assert res.std(p) < 3 * plain.std(p)
    # the std describes the errors: neither absurdly large (errors of a few % of it) nor small
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.2 < rms < 2.5, z
    assert max(stds) < 0.5


def test_joint_fit_shares_one_delay():
    e1, (K, zeta, fc, dt) = _sweep("macro", 2.5)
    e2 = Experiment(e1.u * 0.5, (e1.y - 0.01) * 0.5 - 0.02, e1.dt, "half")
    res = identify_lowpass2([e1, e2], delay="auto")
    assert abs(res.value("delay_s") / dt - 2.5) < 0.1
    assert len(res.per_experiment) == 2 and min(m.fit_percent for m in res.per_experiment) > 99.9


def test_zeta_fixed_with_delay():
    exp, (K, zeta, fc, dt) = _sweep("macro", 4.3, noise=0.0)
    res = identify_lowpass2(exp, zeta=1.0, delay="auto")
    assert abs(res.value("delay_s") / dt - 4.3) < 0.1
    assert res.value("K") == pytest.approx(K, rel=1e-3)
    assert res.value("fc_hz") == pytest.approx(fc, rel=1e-3)
    assert res.method == "srivc+oe"


def test_fixed_delay_and_none_unchanged():
    exp, (K, zeta, fc, dt) = _sweep("macro", 2.5, noise=0.002)
    base = identify_lowpass2(exp).to_dict()
    assert identify_lowpass2(exp, delay=None).to_dict() == base
    assert identify_lowpass2(exp, delay=0).to_dict() == base
    assert "delay_s" not in base["params"]
    fixed = identify_lowpass2(exp, delay=2.5 * dt)
    assert fixed.params["delay_s"].fixed and fixed.value("delay_s") == 2.5 * dt
    assert fixed.metrics.fit_percent > identify_lowpass2(exp).metrics.fit_percent


@pytest.mark.parametrize("bad", ["abc", -0.001, float("nan"), True], ids=["text", "negative", "nan", "bool"])
def test_bad_delay_option(bad):
    exp, _ = _sweep("macro", 1.0)
    with pytest.raises(OptionError, match=r"delay: expected 'auto'.*seconds >= 0"):
        identify_lowpass2(exp, delay=bad)


def test_no_minimum_in_range():
    exp, (_, _, _, dt) = _sweep("macro", 8.0)
    with pytest.raises(ConvergenceError, match=r"no minimum inside 0 \.\. 0\.004 s.*larger --max-delay"):
        srivc_delay(exp, n=2, m=0, max_delay=0.004)


def test_max_delay_too_small():
    exp, _ = _sweep("macro", 1.0)
    with pytest.raises(OptionError, match="below two samples"):
        identify_lowpass2(exp, delay="auto", max_delay=0.0015)


# ------------------------------------------------------------------------------------- CLI
def _csv(tmp_path, delay):
    exp, _ = _sweep("macro", delay, noise=0.002)
    t = np.arange(exp.n_samples) * exp.dt
    path = tmp_path / "sweep.csv"
    np.savetxt(path, np.c_[t, exp.u, exp.y], delimiter=",", header="t,u,y", comments="")
    return path


def test_cli_delay_auto_json(tmp_path):
    path = _csv(tmp_path, 4.3)
    out = tmp_path / "fit.json"
    r = runner.invoke(app, ["identify", "lowpass2", str(path), "--input", "u", "--output", "y", "--time", "t",
                            "--delay", "auto", "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "delay_s = 0.004" in r.output and "+- " in r.output
    d = json.loads(out.read_text())
    assert abs(d["params"]["delay_s"] - 4.3e-3) < 3 * d["std"]["delay_s"]
    assert d["std"]["delay_s"] > 0


@pytest.mark.parametrize("args,msg", [
    (["--delay", "soon"], "--delay: expected 'auto'"),
    (["--delay", "-1"], "--delay: expected 'auto'"),
    (["--delay", "0.004", "--max-delay", "0.1"], "--max-delay: only used with --delay auto"),
], ids=["word", "negative", "max-without-auto"])
def test_cli_bad_delay_exit_2(tmp_path, args, msg):
    path = _csv(tmp_path, 1.0)
    out = tmp_path / "fit.json"
    r = runner.invoke(app, ["identify", "lowpass2", str(path), "--input", "u", "--output", "y", "--time", "t",
                            *args, "--json", str(out)])
    assert r.exit_code == 2, r.output
    assert msg in r.output
    assert not out.exists()


def test_cli_no_minimum_exit_3(tmp_path):
    path = _csv(tmp_path, 8.0)
    out = tmp_path / "fit.json"
    r = runner.invoke(app, ["identify", "lowpass2", str(path), "--input", "u", "--output", "y", "--time", "t",
                            "--delay", "auto", "--max-delay", "0.004", "--json", str(out)])
    assert r.exit_code == 3, r.output
    assert "no minimum inside 0 .. 0.004 s" in r.output
    assert not out.exists()


# ------------------------------------------------------------------------------------ manifest
def _emulated_macro(root, robot_period, robot_delay):
    """Replace the fixture's macro sweeps by emulator recordings behind a robot interface."""
    from mmtool.emulator.plant import AxisEmulator, EmulatorConfig
    from mmtool.sysid.excitation import chirp

    ax = next(iter(default_plant().axes.values()))
    cfg = EmulatorConfig(dt=1e-3, robot_period=robot_period, robot_delay=robot_delay)
    ch = chirp(f0_hz=1, f1_hz=20, duration=8, rate_hz=1000, amplitude=0.1, rest=0.5)
    for i in range(3):
        rec = AxisEmulator(ax, cfg).run_open_loop(ch.u, 0.0, seed=i)
        rec.to_csv(root / f"x/macro_p{i + 1:02d}.csv.gz", columns={"t": "t", "u": "u_M", "v": "vM"})


def test_manifest_robot_delay_auto(tmp_path):
    from mmtool.sysid.manifest import identify_manifest

    mpath = make_setup(tmp_path)
    _emulated_macro(tmp_path, 0.008, 0.002)
    text = mpath.read_text().replace('intersample = "zoh"\n',
                                     'intersample = "zoh"\nrobot_period_s = 0.008\nrobot_delay_s = "auto"\n', 1)
    mpath.write_text(text)
    res = identify_manifest(mpath)
    ax = res.plant.axes["x"]
    assert ax.robot == RobotInterface(0.008, 0.002)
    lat = ax.extra["std"]["robot_latency"]
    assert abs(lat["delay_s"] - 0.002) < 0.5e-3 and lat["rounded_s"] == 0.002 and lat["std_s"] > 0
    assert any("rounded to 2 ms" in n for n in res.notes)
    assert "delay_s" in res.group("x", "macro").params


def test_manifest_delay_without_robot_keys(tmp_path):
    from mmtool.sysid.manifest import identify_manifest

    mpath = make_setup(tmp_path)
    text = mpath.read_text().replace('role = "macro"\nfile', 'role = "macro"\ndelay = "auto"\nfile')
    mpath.write_text(text)
    res = identify_manifest(mpath)
    assert res.plant.axes["x"].robot is None
    assert "delay_s" in res.group("x", "macro").params
    assert any("declares no robot interface" in n for n in res.notes)


@pytest.mark.parametrize("extra,msg", [
    ('robot_delay_s = "soon"\n', "robot_delay_s"),
    ('robot_period_s = -0.008\n', "robot_period_s"),
    ('[setup.axes.x]\nrobot_latency_s = 0.002\n', r"robot_latency_s.*unknown key"),
], ids=["delay-word", "negative-period", "axis-unknown-key"])
def test_manifest_robot_keys_validated(tmp_path, extra, msg):
    from mmtool.sysid.manifest import read_manifest

    mpath = make_setup(tmp_path)
    text = mpath.read_text().replace('intersample = "zoh"\n', 'intersample = "zoh"\n' + extra, 1)
    mpath.write_text(text)
    with pytest.raises(PlantError, match=msg):
        read_manifest(mpath)


def test_manifest_axis_override(tmp_path):
    from mmtool.sysid.manifest import identify_manifest

    mpath = make_setup(tmp_path)
    text = mpath.read_text().replace('intersample = "zoh"\n', 'intersample = "zoh"\nrobot_period_s = 0.004\n'
                                     '[setup.axes.x]\nrobot_period_s = 0.008\nrobot_delay_s = 0.003\n', 1)
    mpath.write_text(text)
    res = identify_manifest(mpath)
    assert res.plant.axes["x"].robot == RobotInterface(0.008, 0.003)


def test_delay_fit_std_is_honest_under_coloured_noise():
    """zeta free, delay estimated, AR(1) noise with pole 0.9: the z-scores of K, fc and the
    delay have a spread near 1 (the Gauss-Newton covariance is a sandwich with an AR noise model)."""
    import scipy.signal as sg

    from mmtool.sysid.fractional_delay import lsim_delayed
    from mmtool.sysid.lowpass2 import identify_lowpass2

    K, zeta, fc, tau, dt = 1.2, 1.0, 3.5, 2.5e-3, 1e-3
    t = np.arange(0.0, 20.0, dt)
    u = 0.1 * sg.chirp(t, 1.0, 20.0, 20.0)
    wc = 2 * np.pi * fc
    y0 = lsim_delayed(np.array([K * wc * wc]), np.array([1.0, 2 * zeta * wc, wc * wc]), u, dt,
                      intersample="zoh", delay=tau)
    truth = {"K": K, "fc_hz": fc, "delay_s": tau}
    z = {k: [] for k in truth}
    for seed in range(12):
        e = sg.lfilter([1.0], [1.0, -0.9], np.random.default_rng(seed).standard_normal(t.size))
        e *= 0.05 * np.std(y0) / np.std(e)
        r = identify_lowpass2(Experiment(u=u, y=y0 + e, dt=dt), delay="auto")
        for k in truth:
            z[k].append((r.params[k].value - truth[k]) / r.params[k].std)
    for k, v in z.items():
        v = np.asarray(v)
        assert 0.6 < np.std(v) < 1.6, (k, v)
        assert np.all(np.abs(v) < 3.5), (k, v)
