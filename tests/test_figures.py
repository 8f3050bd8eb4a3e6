"""Report figures: every function returns a Figure whose every visible axes carries data.

Inputs are small and synthetic (a simulated lowpass2 recording, hand-made identification
JSON, the default plant with fixed gains, short emulated experiments), so the test can fail
on an empty or missing panel and stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path

import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from mmtool.reports import figures as F
from mmtool.sysid.simulate import lsim_ct
from mmtool.tuning.analysis import analyse, tune_curves
from mmtool.tuning.weights import paper_weights
sys.path.insert(0, str(Path(__file__).parent))
from paper_plant import paper_plant  # noqa: E402 -- the plant before its interface (docs/models.md 7.1)

#: Fixed designs of the default X axis (from mmtool tune / the manual recipe; values rounded).
GAINS = {
    "unified": {"c_F_M": 1665.0, "c_F_mu": 579.0, "k_x": 0.3715, "c_x": -0.9664, "T_filter": 0.00862},
    "lf": {"c_F": 1046.0, "k_p": 61.69, "k_d": 6.169, "T_filter": 0.01},
    "rb": {"c_F": 2478.0},
}
WCO_HZ = {"unified": 100.0, "lf": 1.0, "rb": 13.0}


def artists(ax) -> int:
    return (len(ax.lines) + len(ax.collections) + len(ax.patches) + len(ax.images) + len(ax.texts)
            + len(ax.tables) + len(ax.artists))


def assert_filled(fig) -> None:
    assert isinstance(fig, Figure)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert visible, "figure without axes"
    for ax in visible:
        assert artists(ax) > 0, f"empty axes {ax.get_title()!r} / {ax.get_ylabel()!r}"
    fig.canvas.draw()  # renders (Agg) without error


def data_axes(fig) -> list:
    """Visible axes that are not colorbars and carry lines or collections."""
    return [ax for ax in fig.axes if ax.get_visible() and (ax.lines or ax.collections)]


@pytest.fixture(scope="module")
def trace() -> F.IdentTrace:
    """A synthetic chirp recording, identified, stored as the manifest stores it (plus a second model)."""
    from dataclasses import replace

    from mmtool.sysid.experiment import Experiment
    from mmtool.sysid.lowpass2 import identify_lowpass2
    from mmtool.sysid.report_trace import report_trace

    dt = 1e-3
    t = np.arange(6000) * dt
    u = 0.1 * np.sin(2 * np.pi * (1.0 + 1.5 * t) * t)  # linear chirp 1 -> 19 Hz
    wc = 2 * np.pi * 3.2
    num, den = np.array([1.25 * wc * wc]), np.array([1.0, 2 * wc, wc * wc])
    y = lsim_ct(num, den, u, dt, intersample="zoh") + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    exp = Experiment(u=u, y=y, dt=dt, name="synthetic")
    res = identify_lowpass2(exp, zeta=1.0)
    st = report_trace(exp, res, dataset="synthetic", axis="x", role="macro")
    st = replace(st, n_datasets=2, models=st.models + (("other", st.models[0][1] * 1.01, st.models[0][2]),))
    return F.IdentTrace(label="synthetic", stored=st, input_unit="m/s", output_unit="m/s")


def _identify_json() -> dict:
    rng = np.random.default_rng(1)
    datasets = []
    for axis, kenv in (("x", 40e3), ("y", 30e3)):
        for i in range(5):
            loc = [0.35 + 0.05 * i, -0.2 + 0.1 * i, 0.15 + 0.05 * (i % 3)]
            fc, K = 3.2 + 0.01 * rng.standard_normal(), 1.25 + 0.005 * rng.standard_normal()
            datasets.append({"id": f"{axis}_macro_p0{i + 1}", "model": "lowpass2", "axis": axis, "role": "macro",
                             "location": loc, "result": {"params": {"K": K, "zeta": 1.0, "fc_hz": fc},
                                                         "std": {"K": 1e-3, "zeta": 0.0, "fc_hz": 1e-3}}})
            datasets.append({"id": f"{axis}_env_p0{i + 1}", "model": "stiffness", "axis": axis, "role": "env",
                             "location": loc,
                             "result": {"params": {"k_env": kenv * (1 + 0.02 * rng.standard_normal()), "F0": 5.0},
                                        "std": {"k_env": 300.0, "F0": 0.1}}})
    groups = [{"axis": "x", "role": "macro", "variant": "", "model": "lowpass2", "n": 5,
               "params": {"K": {"mean": 1.25, "std": 0.004}, "zeta": {"mean": 1.0, "std": 0.0},
                          "fc_hz": {"mean": 3.2, "std": 0.01}},
               "metrics": {"fit_percent": {"mean": 97.6, "std": 0.02}, "mse": {"mean": 2.5e-7, "std": 4e-9}},
               "units": {"K": "", "zeta": "", "fc_hz": "Hz"}},
              {"axis": "x", "role": "flexure", "variant": "low", "model": "flexure", "n": 1,
               "params": {"m": {"mean": 1.8, "std": 5e-4}, "c": {"mean": 30.0, "std": 0.02},
                          "k": {"mean": 15e3, "std": 8.0}},
               "metrics": {"fit_percent": {"mean": 97.8, "std": 0.0}, "mse": {"mean": 1e-12, "std": 0.0}},
               "units": {"m": "kg", "c": "N s/m", "k": "N/m"}}]
    return {"manifest": "none.toml", "setup": {"name": "t", "emulated": True}, "datasets": datasets,
            "groups": groups, "checks": [{"passed": True}], "checks_passed": 1,
            "truth_errors": [{"axis": "x", "role": "macro", "variant": "", "param": "fc_hz", "rel_error": 0.001}]}


def _tune_json(arch: str) -> dict:
    ax = paper_plant().axis("x")
    ws = paper_weights(scaling="B").with_wco(2 * math.pi * WCO_HZ[arch])
    an = analyse(ax, arch, GAINS[arch], ws)
    return {"arch": arch, "axis": "x", "method": "manual" if arch == "lf" else "hinf", "gains": GAINS[arch],
            "gamma": an.gamma, "wco_F_hz": WCO_HZ[arch], "bandwidth_hz": an.bandwidth_hz, "peak_db": an.peak_db,
            "stable": an.stable, "weights": ws.to_dict(), "channel_norms": an.channel_norms,
            "binding": list(an.binding), "signs": {}, "notes": ["a note"],
            "curves": tune_curves(ax, arch, GAINS[arch], ws, bandwidth_hz=an.bandwidth_hz).to_dict()}


@pytest.fixture(scope="module")
def tunes() -> list[dict]:
    return [_tune_json(a) for a in ("unified", "lf", "rb")]


@pytest.fixture(scope="module")
def experiments() -> dict:
    from mmtool.emulator.experiments.bandwidth import bandwidth_experiment
    from mmtool.emulator.experiments.collision import collision_experiment
    from mmtool.emulator.experiments.comparison import comparison_table
    from mmtool.emulator.experiments.trajectory import trajectory_experiment

    ax = paper_plant().axis("x")
    res: dict = {}
    for arch, g in GAINS.items():
        res.setdefault("bandwidth", {})[arch] = bandwidth_experiment(ax, arch, g, duration=8.0, f1_hz=30.0,
                                                                      order=(2, 1))
        res.setdefault("collision_inside", {})[arch] = collision_experiment(ax, arch, g, runs=2, duration=0.6)
        res.setdefault("trajectory", {})[arch] = trajectory_experiment(ax, arch, g, runs=1, cycles=1, hold=0.3)
    table = comparison_table(res)
    return {"axis": "x", "results": {k: {a: r.to_dict() for a, r in per.items()} for k, per in res.items()},
            "table": table.to_dict()}


def test_time_series(trace):
    fig = F.identification_time_series([trace, trace])
    assert_filled(fig)
    assert len(data_axes(fig)) == 4
    ax = fig.axes[0]
    assert "[m/s]" in ax.get_ylabel() and fig.axes[-1].get_xlabel() == "time [s]"
    # the stored envelope and zoom window, drawn as they are
    st = trace.stored
    assert np.array_equal(ax.lines[0].get_xdata(), st.t) and np.array_equal(ax.lines[1].get_ydata(), st.y_sim)
    assert np.array_equal(fig.axes[1].lines[0].get_ydata(), st.zoom_y)


def test_bode_overlays_frf_coherence_and_models(trace):
    fig = F.identification_bode([trace])
    assert_filled(fig)
    mag, phase, coh = fig.axes[:3]
    labels = [l.get_label() for l in mag.lines]
    assert "identified model" in labels and "H1 FRF" in labels and any("other positions" in s for s in labels)
    assert coh.get_ylabel() == "coherence [-]" and mag.get_xscale() == "log"
    # the H1 estimate of a 1e-3 noise on a clean chirp follows the model within 1 dB in the band
    f = mag.lines[-2].get_xdata()
    m = mag.lines[-2].get_ydata()
    sel = (f > 2) & (f < 15)
    wc = 2 * np.pi * 3.2
    G = 1.25 * wc ** 2 / ((2j * np.pi * f[sel]) ** 2 + 2 * wc * 2j * np.pi * f[sel] + wc ** 2)
    assert np.max(np.abs(m[sel] - 20 * np.log10(np.abs(G)))) < 1.0


def test_identification_summary_figures():
    d = _identify_json()
    for fn in (F.cutoff_boxplots, F.stiffness_map, F.parameter_table):
        assert_filled(fn(d))
    box = F.cutoff_boxplots(d)
    assert box.axes[0].get_ylabel() == "cut-off frequency fc [Hz]"
    assert len(box.axes[0].get_xticklabels()) == 2  # one box per axis
    smap = F.stiffness_map(d)
    assert any(getattr(ax, "name", "") == "3d" for ax in smap.axes)


def test_tuning_figures(tunes):
    fig = F.tuning_weights(tunes)
    assert_filled(fig)
    # 3 archs x 3 channels: rb's x and v channels are explained, not drawn
    assert len(data_axes(fig)) == 7
    for fn in (F.force_bode, F.step_responses):
        assert_filled(fn(tunes))
    assert_filled(F.tuning_table(tunes))
    steps = F.step_responses(tunes)
    F_final = [ln.get_ydata()[-1] for ln in steps.axes[0].lines if ln.get_label() in
               ("unified (H∞)", "lf (manual)", "rb (H∞)")]
    assert len(F_final) == 3 and all(abs(v - 20.0) < 1.0 for v in F_final)


def test_weights_bound_holds_where_gamma_below_one(tunes):
    """The achieved force error of a design with gamma < 1 stays under 1/|W_F| everywhere."""
    t = tunes[0]
    assert t["gamma"] < 1.0
    fig = F.tuning_weights([t])
    ax = fig.axes[0]
    achieved, bound = ax.lines[0].get_ydata(), ax.lines[1].get_ydata()
    assert np.all(achieved <= bound * (1 + 1e-5))  # both stored to 6 significant digits


def _no_tuning(monkeypatch):
    """Every closed-loop builder, response and weight formula of the tuning layer raises."""
    import mmtool.lti.freqresp as fr
    import mmtool.tuning.analysis as an
    import mmtool.tuning.generalized as gen
    import mmtool.tuning.loops as loops
    import mmtool.tuning.synthesis as syn
    from mmtool.tuning.weights import Weight, WeightSet

    def boom(*a, **kw):
        raise AssertionError("the report must draw the stored curves, not re-derive them")

    for mod, name in ((loops, "closed_loop_matrices"), (loops, "closed_loop"), (an, "closed_loop_matrices"),
                      (an, "tune_curves"), (an, "analyse"), (an, "step_response"), (gen, "closed_loop"),
                      (syn, "synthesis_plant"), (fr, "ss_freqresp"), (fr, "StateSpaceResponse")):
        monkeypatch.setattr(mod, name, boom)
    monkeypatch.setattr(Weight, "__call__", boom)
    monkeypatch.setattr(WeightSet, "bounds", boom)


def test_tuning_figures_draw_the_stored_curves_only(tunes, monkeypatch):
    _no_tuning(monkeypatch)
    fig = F.tuning_weights(tunes)
    assert len(data_axes(fig)) == 7
    c = tunes[0]["curves"]
    sel = [(f >= 0.01) and (f <= 1000.0) for f in c["f_hz"]]
    assert fig.axes[0].lines[0].get_ydata().tolist() == [v for v, s in zip(c["channels"]["e_F"]["response"], sel) if s]
    bode = F.force_bode(tunes)
    assert_filled(bode)
    f_drawn = bode.axes[0].lines[0].get_xdata()
    assert f_drawn.min() >= 0.1 and f_drawn.max() <= 500.0
    steps = F.step_responses(tunes)
    assert_filled(steps)
    t_drawn = steps.axes[0].lines[0].get_xdata()
    assert t_drawn.tolist() == [t for t in tunes[0]["curves"]["step"]["t_s"] if t <= t_drawn[-1]]


@pytest.mark.parametrize("fn", [F.tuning_weights, F.force_bode, F.step_responses], ids=lambda f: f.__name__)
def test_tune_without_curves_gets_a_note(tunes, fn, monkeypatch):
    _no_tuning(monkeypatch)
    old = [{k: v for k, v in t.items() if k != "curves"} for t in tunes]
    fig = fn(old)
    assert_filled(fig)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(F.NO_CURVES in s for s in texts)
    assert not any(ax.lines for ax in fig.axes if ax.get_visible())
    mixed = fn([tunes[0], old[1]])  # one with, one without: the one is drawn, the other named
    texts = [t.get_text() for ax in mixed.axes for t in ax.texts]
    assert any(F.NO_CURVES in s for s in texts) and data_axes(mixed)


@pytest.fixture(scope="module")
def margin_tunes(tunes) -> list[dict]:
    """``tunes`` with the keys of a current tune JSON (robot interface, margins, loop curves) at an
    8 ms / 2 ms robot interface, margins by the library, as read from a file (``null`` for inf).
    The paper's lf gains are unstable there (a sampled-loop pole outside the unit circle)."""
    import json

    from mmtool.io import dumps_json
    from mmtool.models import RobotInterface
    from mmtool.tuning.interface import SampledInterface
    from mmtool.tuning.margins import loop_margins

    iface = SampledInterface.of(RobotInterface(0.008, 0.002), source="--robot-period/--robot-delay")
    out = []
    for t in tunes:
        mg = loop_margins(paper_plant().axis("x"), t["arch"], t["gains"], iface)
        d = dict(t, robot=iface.to_dict(), interface_model={"sampled": True, **iface.lag().to_dict()},
                 margins=mg.to_dict(), margins_stable=mg.stable, margins_spectral_radius=mg.spectral_radius,
                 min_delay_margin_s=0.008)
        if "micro" in mg.loops:
            d["min_delay_margin_micro_s"] = 0.001
        d["curves"] = dict(t["curves"], loops=mg.curves())
        out.append(json.loads(dumps_json(d)))
    assert [t["margins_stable"] for t in out] == [True, False, True]
    return out


def _no_margins(monkeypatch):
    import control

    import mmtool.tuning.margins as margins

    def boom(*a, **kw):
        raise AssertionError("the report must draw the stored margins, not recompute them")

    for mod, name in ((margins, "loop_margins"), (margins, "sampled_loop"), (control, "stability_margins"),
                      (control, "disk_margins"), (control, "nyquist_plot")):
        monkeypatch.setattr(mod, name, boom)


def test_disk_margin_circle_is_the_region_the_disk_margin_excludes(margin_tunes):
    """Every stored loop curve stays outside the disk (the disk margin is the certified minimum over
    the whole band, docs/tuning.md section 10, so the 300 stored points come close to it but never
    inside), and the disk crosses the real axis at the disk gain margin."""
    for t in margin_tunes:
        for loop, m in t["margins"].items():
            if not 0.0 < m["disk_alpha"] < 2.0:  # nothing fed back, or an unstable loop (alpha 0): no disk
                assert F.disk_margin_circle(m["disk_alpha"]) is None
                assert m["disk_alpha"] >= 2.0 or not t["margins_stable"]
                continue
            c = t["curves"]["loops"][loop]
            L = np.asarray(c["re"]) + 1j * np.asarray(c["im"])
            center, radius = F.disk_margin_circle(m["disk_alpha"])
            # L outside the disk (curves stored to 6 digits), and close to it near the worst frequency
            d = np.min(np.abs(L - center))
            assert d >= radius * (1 - 1e-4) - 1e-5
            assert d <= radius * 1.25 + 1e-3
            assert 20 * math.log10(1 / abs(center + radius)) == pytest.approx(m["disk_gain_db"], rel=1e-9)
    assert F.disk_margin_circle(2.0) is None and F.disk_margin_circle(math.nan) is None


def test_margins_nyquist_draws_the_stored_loops(margin_tunes, monkeypatch):
    from matplotlib.patches import Circle

    _no_margins(monkeypatch)
    for t in margin_tunes:
        fig = F.margins_nyquist(t)
        assert_filled(fig)
        panels = [ax for ax in fig.axes if ax.lines]
        assert [ax.get_title(loc="left").split(",")[0] for ax in panels] == [
            f"{k} loop" for k in ("macro", "micro") if k in t["margins"]]
        for ax, loop in zip(panels, t["margins"]):
            c = t["curves"]["loops"][loop]
            curve = next(ln for ln in ax.lines if ln.get_label().startswith("L(e^jωT)"))
            assert curve.get_xdata().tolist() == c["re"] and curve.get_ydata().tolist() == c["im"]
            assert ax.get_xlim() == (-3.0, 1.0) and ax.get_ylim() == (-2.0, 2.0)
            disks = [p for p in ax.patches if isinstance(p, Circle)]
            if t["margins_stable"]:
                assert len(disks) == 1
                assert disks[0].center[0] == pytest.approx(F.disk_margin_circle(t["margins"][loop]["disk_alpha"])[0])
            else:  # no disk margin holds on an unstable loop: not drawn, said instead
                assert not disks and any("UNSTABLE" in x.get_text() for x in ax.texts)
        text = " ".join(x.get_text() for ax in fig.axes for x in ax.texts)
        m = t["margins"]["macro"]
        assert f"gain margin {m['gain_db']:.3g} dB" in text and f"α = {m['disk_alpha']:.3g}" in text
        header = " ".join(x.get_text() for x in fig.texts)
        assert "8 ms period, 2 ms latency" in header and "controller 1000 Hz" in header


def test_interface_table_has_the_interface_and_margins(margin_tunes, tunes, monkeypatch):
    _no_margins(monkeypatch)
    fig = F.interface_table(margin_tunes)
    assert_filled(fig)
    cells = [c.get_text().get_text() for ax in fig.axes for tab in ax.tables for c in tab.get_celld().values()]
    for t in margin_tunes:
        for m in t["margins"].values():
            ms = m["delay_s"] * 1e3  # in ms, whole ms from 1 s on
            for v in (f"{m['gain_db']:.3g}", f"{m['phase_deg']:.3g}", f"{ms:.0f}" if ms >= 1e3 else f"{ms:.3g}",
                      f"{m['disk_alpha']:.3g}"):
                assert v in cells
    # required: 8 ms of the macro loops, 1 ms of the micro loops; lf is unstable (delay margins 0)
    assert (cells.count("8 (met)"), cells.count("1 (met)"), cells.count("8 (MISSED)"), cells.count("1 (MISSED)")) \
        == (2, 1, 1, 1)
    assert sum("UNSTABLE" in c for c in cells) == 1 and cells.count("yes (--robot-period/--robot-delay)") == 3
    # an older file (no interface, no margins): a row that says so and a note
    old = F.interface_table(tunes)
    assert_filled(old)
    cells = [c.get_text().get_text() for ax in old.axes for tab in ax.tables for c in tab.get_celld().values()]
    assert cells.count("not stored") == 3
    assert any(F.NO_MARGINS in x.get_text() for ax in old.axes for x in ax.texts)


def test_margins_nyquist_of_an_older_file_says_so(tunes, margin_tunes, monkeypatch):
    _no_margins(monkeypatch)
    fig = F.margins_nyquist(tunes[0])
    assert_filled(fig)
    assert any(F.NO_MARGINS in x.get_text() for ax in fig.axes for x in ax.texts)
    no_loops = dict(margin_tunes[0], curves={k: v for k, v in margin_tunes[0]["curves"].items() if k != "loops"})
    fig = F.margins_nyquist(no_loops)
    assert_filled(fig)
    texts = " ".join(x.get_text() for ax in fig.axes for x in ax.texts)
    assert "no stored loop response" in texts and "gain margin" in texts


def test_experiment_figures(experiments):
    assert_filled(F.bandwidth_experiment_figure(experiments))
    assert_filled(F.experiment_runs_figure(experiments))
    assert_filled(F.comparison_table_figure(experiments["table"]))
    tr = F.ExperimentTrace(arch="unified", t=np.linspace(0, 1, 50), F=np.ones(50), F_des=np.ones(50),
                           xp=np.zeros(50))
    assert_filled(F.experiment_traces_figure({"collision_inside": [tr]}))


@pytest.mark.parametrize("fn", [F.cutoff_boxplots, F.stiffness_map, F.parameter_table,
                                F.bandwidth_experiment_figure, F.experiment_runs_figure],
                         ids=lambda f: f.__name__)
def test_missing_data_says_so(fn):
    fig = fn({})
    assert_filled(fig)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(texts), "an empty figure must say why"


def test_no_pyplot_state():
    import sys

    F.text_page("t", ["a", "## b"])
    assert "matplotlib.pyplot" not in sys.modules or not __import__("matplotlib.pyplot").pyplot.get_fignums()
