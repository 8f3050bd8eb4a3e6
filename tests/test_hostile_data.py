"""Hostile data: random and corrupted files and signals either load / fit or raise mmtool's own
errors (never a bare numpy/pandas/scipy exception), and the refusals the user meets first are one
line naming the file, rule, value and fix - in the library and through ``mmtool identify``.

The property tests use hypothesis (``derandomize=True``: the same examples on every run, so a
failure reproduces); the file loaders get 100 examples per test, the estimators 60, and the
whole file takes well under 30 s.  ``MMTOOL_FUZZ=2000 pytest tests/test_hostile_data.py -k
random`` hunts longer with fresh random examples; the tests named "found by ..." below are
the escapes such hunts found, kept as explicit regressions.

Plausibility rule for units off by 1000 (see :mod:`mmtool.sysid.plausibility`): a warning in
the result, printed by the CLI and collected by the manifest - never a silent repair.
"""

from __future__ import annotations

import gzip
import io as _io
import math
import os
import re
import warnings

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from mmtool.errors import MMToolError
from mmtool.io import load_signals, load_table
from mmtool.sysid.experiment import Experiment
from mmtool.sysid.flexure import identify_flexure
from mmtool.sysid.lowpass2 import identify_lowpass2
from mmtool.sysid.stiffness import identify_stiffness

# MMTOOL_FUZZ=N runs N random (not derandomized) examples per test: a longer hunt for escapes.
_HUNT = int(os.environ.get("MMTOOL_FUZZ", "0"))
_HC = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
FUZZ = settings(max_examples=_HUNT or 100, deadline=None, derandomize=not _HUNT, suppress_health_check=_HC)
FIT = settings(max_examples=_HUNT or 60, deadline=None, derandomize=not _HUNT, suppress_health_check=_HC)


def only_own_errors(fn, *args, **kwargs):
    """Call ``fn``; success or an :class:`MMToolError` with a one-line message are fine."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # RuntimeWarnings of hostile arithmetic are not the point
        try:
            out = fn(*args, **kwargs)
        except MMToolError as e:
            msg = str(e)
            assert msg and "\n" not in msg, repr(msg)
            event(f"{fn.__name__}: {type(e).__name__}")
            return e
        event(f"{fn.__name__}: ok")
        return out


# ------------------------------------------------------------------ random file contents

@FUZZ
@given(data=st.binary(min_size=1, max_size=600), suffix=st.sampled_from([".csv", ".csv.gz", ".mat"]))
def test_random_bytes(tmp_path_factory, data, suffix):
    p = tmp_path_factory.mktemp("b") / f"r{suffix}"
    p.write_bytes(data)
    only_own_errors(load_table, p)
    only_own_errors(load_signals, p, columns=["u"], time="t")


_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1e3, 1e3).map(lambda x: f"{x:.4f}".replace(".", ",")),      # decimal comma
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e308", "1e-320", "1e400", "NA", "null",
                     "True", "0x10", "1_000", " 3 ", "--1", "1.2.3", "\u00a0", '"1,5"', "'", '"']),
)
_name = st.one_of(st.sampled_from(["t", "u", "v", "T", " t", "t ", "", "#t", "%", "1", "u.1"]),
                  st.text(min_size=0, max_size=6))
_delim = st.sampled_from([",", ";", "\t", " ", "|", ",,", ", "])


@st.composite
def text_tables(draw):
    names = draw(st.lists(_name, min_size=1, max_size=4))
    ncol = len(names)
    nrow = draw(st.integers(0, 40))
    delim = draw(_delim)
    rows = [delim.join(names)]
    for _ in range(nrow):
        width = draw(st.sampled_from([ncol, ncol, ncol, max(ncol - 1, 1), ncol + 1]))
        rows.append(delim.join(draw(st.lists(_number, min_size=width, max_size=width))))
    text = draw(st.sampled_from(["\n", "\r\n"])).join(rows) + draw(st.sampled_from(["", "\n"]))
    return text


@FUZZ
@given(text=text_tables(), gz=st.booleans())
def test_random_text_tables(tmp_path_factory, text, gz):
    d = tmp_path_factory.mktemp("t")
    p = d / ("r.csv.gz" if gz else "r.csv")
    p.write_bytes(gzip.compress(text.encode("utf-8", "surrogatepass")) if gz
                  else text.encode("utf-8", "surrogatepass"))
    only_own_errors(load_table, p)
    only_own_errors(load_signals, p, columns=["u"], time="t", min_samples=2)
    only_own_errors(load_signals, p, columns=["u", "v"], rate_hz=1000.0, min_samples=2)


@st.composite
def numeric_tables(draw):
    """Well-formed CSV whose *values* are hostile: duplicated/missing/decreasing stamps, huge/tiny."""
    n = draw(st.integers(2, 60))
    dt = draw(st.sampled_from([1e-3, 1.0, 1e-9, 1e6]))
    t = np.arange(n) * dt
    kind = draw(st.sampled_from(["ok", "dup", "gap", "reverse", "swap", "const", "jitter"]))
    i = draw(st.integers(1, n - 1))
    if kind == "dup":
        t[i] = t[i - 1]
    elif kind == "gap":
        t[i:] += dt * draw(st.sampled_from([1, 2, 5, 100, 1e12, 1e300]))
    elif kind == "reverse":
        t = t[::-1].copy()
    elif kind == "swap":
        t[i - 1], t[i] = t[i], t[i - 1]
    elif kind == "const":
        t[:] = 1.0
    elif kind == "jitter":
        t = t + np.random.default_rng(i).uniform(-0.4, 0.4, n) * dt
    scale = draw(st.sampled_from([1.0, 1e300, 1e-300, 1e-320]))
    u = np.random.default_rng(n).standard_normal(n) * scale
    return t, u, kind


@FUZZ
@given(tab=numeric_tables(), resample=st.booleans(), fmt=st.sampled_from([".csv", ".mat"]))
def test_hostile_time_columns(tmp_path_factory, tab, resample, fmt):
    t, u, kind = tab
    p = tmp_path_factory.mktemp("n") / f"r{fmt}"
    if fmt == ".mat":
        scipy.io.savemat(p, {"t": t, "u": u})
    else:
        p.write_text("t,u\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, u)))
    r = only_own_errors(load_signals, p, columns=["u"], time="t", resample=resample, min_samples=2)
    if not isinstance(r, MMToolError):
        # what loads is uniform, finite and strictly increasing
        assert np.all(np.isfinite(r.t)) and np.all(np.diff(r.t) > 0) and 0 < r.dt < math.inf
        assert r.dt_deviation <= 1e-2 or r.resampled
    if kind in ("dup", "reverse", "swap", "const"):
        assert isinstance(r, MMToolError) and "not strictly increasing" in str(r)


def _table_bytes(n=400):
    t = np.arange(n) * 1e-3
    return "t,u,v\n" + "".join(f"{a!r},{np.sin(a)!r},{np.cos(a)!r}\n" for a in t)


@FUZZ
@given(cut=st.floats(0.0, 1.0, exclude_max=True), flip=st.one_of(st.none(), st.integers(0, 10**6)))
def test_truncated_or_damaged_gzip(tmp_path_factory, cut, flip):
    blob = bytearray(gzip.compress(_table_bytes().encode()))
    if flip is not None:
        blob[flip % len(blob)] ^= 0xFF
    else:
        blob = blob[:max(1, int(cut * len(blob)))]
    p = tmp_path_factory.mktemp("g") / "r.csv.gz"
    p.write_bytes(bytes(blob))
    only_own_errors(load_table, p)
    only_own_errors(load_signals, p, columns=["u", "v"], time="t")


def _mat_bytes(version):
    buf = _io.BytesIO()
    n = 300
    extra = {"label": "rig 2", "s": {"a": np.arange(3.0)}} if version == "5" else {}
    scipy.io.savemat(buf, {"t": np.arange(n) * 1e-3, "u": np.sin(np.arange(n)), "gain": 2.0,
                           "M": np.eye(3), **extra}, format=version, do_compression=version == "5")
    return buf.getvalue()


MAT = {v: _mat_bytes(v) for v in ("4", "5")}


@FUZZ
@given(version=st.sampled_from(["4", "5"]), cut=st.floats(0.0, 1.0, exclude_max=True),
       flip=st.one_of(st.none(), st.integers(0, 10**6)))
def test_truncated_or_damaged_mat(tmp_path_factory, version, cut, flip):
    blob = bytearray(MAT[version])
    if flip is not None:
        blob[flip % len(blob)] ^= 0xFF
    else:
        blob = blob[:max(1, int(cut * len(blob)))]
    p = tmp_path_factory.mktemp("m") / "r.mat"
    p.write_bytes(bytes(blob))
    only_own_errors(load_table, p)
    only_own_errors(load_signals, p, columns=["u"], time="t")


# ------------------------------------------------------------------ random signals and plants

_scale = st.sampled_from([1.0, 1e-300, 1e-12, 1e6, 1e150, 1e300])


@st.composite
def signals(draw, n_max=400):
    n = draw(st.integers(0, n_max))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["noise", "sweep", "sweep", "sine", "const", "step", "zeros", "spikes"]))
    k = np.arange(n)
    u = {"noise": rng.standard_normal(n), "sweep": np.sin(1e-3 * k * k), "sine": np.sin(0.05 * k),
         "const": np.full(n, 3.0), "step": (k > n // 2).astype(float), "zeros": np.zeros(n),
         "spikes": (k % 97 == 0).astype(float)}[kind] * draw(_scale)
    if n and draw(st.integers(0, 3)) == 0:
        u[draw(st.integers(0, n - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e308]))
    return u


@st.composite
def lowpass_experiments(draw):
    """An input and the response of a random (possibly absurd) low-pass, or of pure noise."""
    from mmtool.sysid.simulate import lsim_ct

    u = draw(signals())
    dt = draw(st.sampled_from([1e-3, 1e-3, 1.0, 1e-7, 3e3]))
    K = draw(st.sampled_from([1.0, 1.0, -2.0, 0.0, 1e-9, 1e9]))
    zeta = draw(st.sampled_from([0.01, 0.7, 1.0, 30.0]))
    fc = draw(st.sampled_from([1e-4, 0.02 / dt, 0.02 / dt, 0.49 / dt, 1e5]))
    wc = 2 * math.pi * fc
    noise = draw(st.sampled_from([0.0, 1e-3, 10.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if u.size and np.all(np.isfinite(u)) and draw(st.integers(0, 3)) > 0:
            y = lsim_ct(np.array([K * wc * wc]), np.array([1.0, 2 * zeta * wc, wc * wc]), u, dt)
        else:
            y = np.random.default_rng(u.size).standard_normal(u.size)
        y = y + noise * np.random.default_rng(1).standard_normal(u.size)
    return u, y, dt


def _exp(u, y, dt, name="fuzz"):
    return Experiment(u=u, y=y, dt=dt, name=name)


@FIT
@given(ex=lowpass_experiments(), zeta=st.sampled_from([None, 1.0]),
       offset=st.sampled_from(["estimate", "remove", "none"]))
def test_identify_lowpass2_random(ex, zeta, offset):
    u, y, dt = ex
    e = only_own_errors(_exp, u, y, dt)
    if isinstance(e, MMToolError):
        return
    r = only_own_errors(identify_lowpass2, e, zeta=zeta, offset=offset, max_iter=20)
    if not isinstance(r, MMToolError):
        assert np.isfinite(r.value("wc")) and r.value("wc") > 0
        r.to_dict()


@FIT
@given(a=lowpass_experiments(), b=lowpass_experiments(), model=st.sampled_from(["lowpass2", "flexure"]))
def test_joint_fits_of_mismatched_experiments(a, b, model):
    """Two recordings of different lengths, rates and scales fitted jointly."""
    exps = [only_own_errors(_exp, *a, name="a.csv"), only_own_errors(_exp, *b, name="b.csv")]
    if any(isinstance(e, MMToolError) for e in exps):
        return
    if model == "lowpass2":
        r = only_own_errors(identify_lowpass2, exps, max_iter=20)
    else:
        r = only_own_errors(identify_flexure, exps, k_env=4e4, max_iter=20)
    if not isinstance(r, MMToolError):
        assert len(r.per_experiment) == 2
        r.to_dict()


@FIT
@given(ex=lowpass_experiments(), k_env=st.sampled_from([0.0, 4e4, 1e-6, 1e12]),
       mass=st.sampled_from([None, 1.8, 1e-9]))
def test_identify_flexure_random(ex, k_env, mass):
    u, y, dt = ex
    if k_env == 0 and mass is None:
        mass = 1.8
    e = only_own_errors(_exp, u, y, dt)
    if isinstance(e, MMToolError):
        return
    r = only_own_errors(identify_flexure, e, k_env=k_env, mass=mass, max_iter=20)
    if not isinstance(r, MMToolError):
        r.to_dict()


@st.composite
def probing(draw):
    """A probing record (free, then pushing into a spring of random stiffness), or random signals."""
    if draw(st.booleans()):
        F, x = draw(signals()), draw(signals())
        return (np.abs(F) if draw(st.booleans()) else F), x
    n = draw(st.integers(0, 400))
    rng = np.random.default_rng(n)
    x = np.linspace(-1.0, 1.0, n) * draw(st.sampled_from([1e-3, 1e-3, 5.0, 1e-15, 1e120]))
    k_env = draw(st.sampled_from([4e4, 4e4, -4e4, 0.0, 1e-12, 1e90]))
    F = k_env * np.maximum(x, 0.0) + draw(st.sampled_from([0.0, 0.1, 1e3])) * rng.standard_normal(n)
    return F, x


@FIT
@given(rec=probing(), lag=st.integers(-3, 3))
def test_identify_stiffness_random(rec, lag):
    F, x = rec
    r = only_own_errors(identify_stiffness, F, np.roll(x, lag), name="probe.csv")
    if not isinstance(r, MMToolError):
        assert math.isfinite(r.value("k_env"))
        r.to_dict()


# ------------------------------------------------------------------ explicit refusals (library)

def _recording(n=4000, dt=1e-3, scale=1.0):
    """A 1 kHz sweep through the macro velocity loop of the paper (K 1.25, zeta 1, 3.2 Hz)."""
    from mmtool.models import LowPass2
    from mmtool.sysid.simulate import lsim_ct

    t = np.arange(n) * dt
    u = 0.1 * np.sin(2 * np.pi * (0.5 + 1.5 * t) * t)
    y = lsim_ct(*LowPass2.from_fc_hz(1.25, 1.0, 3.2).num_den(), u, dt)
    return t, scale * u, scale * y


def _csv(path, t, u, y):
    path.write_text("t,u,v\n" + "".join(f"{float(a)!r},{float(b)!r},{float(c)!r}\n"
                                          for a, b, c in zip(t, u, y)))
    return path


def test_unterminated_quote_in_header(tmp_path):
    p = tmp_path / "q.csv"
    p.write_text('"t,u\n0,1\n')
    with pytest.raises(MMToolError, match=r"q.csv: malformed CSV header: EOF inside string.*fix the file"):
        load_table(p)


def test_line_break_in_a_quoted_header_name(tmp_path):
    """Found by test_random_text_tables: a quote opened in the header swallowed the next lines
    into a column name, and the messages that list column names spanned several lines."""
    p = tmp_path / "q.csv"
    p.write_text('t,",t\n0.0,0.0,0.0\n0.0,0.0,"1,5"\n')
    with pytest.raises(MMToolError, match=r"q.csv: header column 2 contains a line break \(an unterminated "
                                          r"quote '\"'\?\).*fix the header$"):
        load_table(p)


def test_resampling_refuses_to_fill_a_long_gap(tmp_path):
    """Found by hunting: one time stamp far off (1e308 s) made resampling allocate 1e308 samples
    (numpy ValueError); 1e6 s would have asked for 1e9 samples per column."""
    t, u, y = _recording(200)
    t[150:] += 1e6
    p = _csv(tmp_path / "g.csv", t, u, y)
    with pytest.raises(MMToolError, match=r"g.csv: resampling time column 't' onto dt = 0.001 s would make "
                                          r"1e\+09 samples out of 200 recorded .*1e\+06 s at lines 151-152.*"
                                          r"cut the recording at the gap"):
        load_signals(p, columns=["u"], time="t", resample=True)
    t[150:] -= 1e6 - 0.05                   # a 50-sample gap: still mostly recorded, resampled
    s = load_signals(_csv(tmp_path / "g.csv", t, u, y), columns=["u"], time="t", resample=True)
    assert s.resampled and s.n_samples == 250


def test_truncated_csv_last_row(tmp_path):
    t, u, y = _recording(100)
    text = _csv(tmp_path / "c.csv", t, u, y).read_text()
    (tmp_path / "c.csv").write_text(text[: text.rindex(",")])   # cut inside the last row
    with pytest.raises(MMToolError, match=r"column 'v' has NaN/empty values at line 101 \(1 in all\)"):
        load_signals(tmp_path / "c.csv", columns=["u", "v"], time="t")


def test_values_beyond_any_unit_refused_by_the_estimators():
    t, u, y = _recording(2000)
    e = Experiment(u=u, y=y * 1e200, dt=1e-3, name="run.csv (input 'u', output 'v')")
    with pytest.raises(MMToolError, match=r"run.csv \(input 'u', output 'v'\): the output has a value of "
                                          r"[-\d.]+e\+199 at sample \d+ \(\|value\| must be <= 1e\+100\)"):
        identify_lowpass2(e)
    with pytest.raises(MMToolError, match=r"probe.csv: the force has a value of 1e\+300"):
        identify_stiffness(np.r_[np.zeros(50), np.full(50, 1e300)], np.linspace(0, 1e-3, 100), name="probe.csv")


def test_plausibility_rules_warn_on_units_off_by_1000():
    t, u, y = _recording()
    ok = identify_lowpass2(Experiment(u=u, y=y, dt=1e-3, name="ok"), zeta=1.0)
    assert ok.warnings == () and ok.value("fc_hz") == pytest.approx(3.2, rel=1e-6)
    # time column in ms: dt reads 1 "s"; the fit is the same, 1000 x slower - said, not repaired
    ms = identify_lowpass2(Experiment(u=u, y=y, dt=1.0, name="ms.csv"), zeta=1.0)
    assert ms.value("fc_hz") == pytest.approx(3.2e-3, rel=1e-6)
    assert any(re.match(r"ms.csv: sample period dt = 1 s \(1 Hz\) is implausibly long .* if the time column "
                        r"is in ms .*convert it to s", w) for w in ms.warnings), ms.warnings
    # velocities in mm/s: K, zeta, fc unaffected, but the units are flagged
    mm = identify_lowpass2(Experiment(u=1e3 * u, y=1e3 * y, dt=1e-3, name="mm.csv"), zeta=1.0)
    assert mm.value("K") == pytest.approx(1.25, rel=1e-6)
    assert any(re.match(r"mm.csv: velocities up to 1\d\d(\.\d+)? m/s are implausible .*in mm/s", w)
               for w in mm.warnings), mm.warnings
    assert "velocities up to" in " ".join(mm.to_dict()["warnings"])
    # flexure: k_env given in N/mm (40 instead of 40000) makes m, c, k 1000 x too small
    from mmtool.models import Flexure
    from mmtool.sysid.simulate import lsim_ct

    fl = Flexure(m=1.8, c=30.0, k=15e3)
    xp = lsim_ct(np.array([fl.c, fl.k]) / fl.m, np.array([1.0, fl.c / fl.m, (fl.k + 4e4) / fl.m]), 1e-3 * u, 1e-3)
    ef = Experiment(u=1e-3 * u, y=xp, dt=1e-3, name="f.csv")
    good = identify_flexure(ef, k_env=4e4)
    assert good.warnings == () and good.value("m") == pytest.approx(1.8, rel=1e-6)
    bad = identify_flexure(ef, k_env=40.0)
    assert bad.value("m") == pytest.approx(1.8e-3, rel=1e-6)
    assert any(re.match(r"identified moving mass m = 0.0018 kg is implausible .*is it in N/m \(not N/mm\)\?", w)
               for w in bad.warnings), bad.warnings
    # stiffness: position in mm makes k_env 1000 x too small
    x = np.linspace(-2e-3, 2e-3, 400)
    F = 4e4 * np.maximum(x, 0) + 0.01 * np.random.default_rng(0).standard_normal(400)
    assert identify_stiffness(F, x, name="p.csv").warnings == ()
    r = identify_stiffness(F, 1e3 * x, name="p.csv")
    assert r.value("k_env") == pytest.approx(40.0, rel=0.02)
    assert any(re.match(r"p.csv: the position spans [\d.]+ m in contact, implausible .* in mm, convert it to m", w)
               for w in r.warnings), r.warnings


# ------------------------------------------------------------------ the same through the CLI

from typer.testing import CliRunner  # noqa: E402

from mmtool.cli import app  # noqa: E402

runner = CliRunner()


def _cli(*args):
    r = runner.invoke(app, ["-q", *map(str, args)])
    assert "Traceback" not in r.output and "internal error" not in r.output, r.output
    return r


def _one_error(r, code, pattern):
    assert r.exit_code == code, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mmtool: error: "), r.stderr
    assert re.search(pattern, lines[0]), lines[0]


def _lp2(p, *more):
    return _cli("identify", "lowpass2", p, "--input", "u", "--output", "v", "--time", "t", *more)


def _mutated(kind, tmp_path):
    t, u, y = _recording(300)
    if kind == "semicolon-decimal-comma":
        p = tmp_path / "r.csv"
        p.write_text("t;u;v\n" + "".join(f"{a:.4f};{b:.6f};{c:.6f}\n".replace(".", ",")
                                         for a, b, c in zip(t, u, y)))
        return p
    if kind == "decimal-comma":
        p = tmp_path / "r.csv"
        p.write_text("t,u,v\n" + "".join(f"{a:.3f},{b:.6f},{c:.6f}\n".replace(".", ",", 1 if i == 5 else 0)
                                         for i, (a, b, c) in enumerate(zip(t, u, y))))
        return p
    if kind == "truncated-gz":
        p = tmp_path / "r.csv.gz"
        blob = gzip.compress(_csv(tmp_path / "full.csv", t, u, y).read_bytes())
        p.write_bytes(blob[: len(blob) // 2])
        return p
    if kind == "truncated-mat":
        p = tmp_path / "r.mat"
        scipy.io.savemat(p, {"t": t, "u": u, "v": y})
        p.write_bytes(p.read_bytes()[:-700])
        return p
    if kind == "random-bytes":
        p = tmp_path / "r.mat"
        p.write_bytes(np.random.default_rng(0).bytes(3000))
        return p
    if kind == "binary-csv":
        p = tmp_path / "r.csv"
        p.write_bytes(b"t,u,v\n0,1,\xff\xfe\n")
        return p
    if kind == "duplicated-time":
        t = t.copy()
        t[120] = t[119]
    elif kind == "missing-samples":
        keep = np.r_[0:150, 153:300]          # 3 samples lost: a 4 ms step in a 1 ms record
        t, u, y = t[keep], u[keep], y[keep]
    elif kind == "empty-cell":
        y = y.copy()
        y[40] = np.nan
    return _csv(tmp_path / "r.csv", t, u, y)


@pytest.mark.parametrize("kind, pattern", [
    pytest.param("semicolon-decimal-comma", r"r.csv: the header 't;u;v' is one column containing semicolons: "
                 r"the file looks semicolon-separated \(perhaps with decimal commas\)", id="wrong-delimiter"),
    pytest.param("decimal-comma", r"r.csv: malformed CSV: Expected 3 fields in line 7, saw 4 .*decimal commas",
                 id="decimal-comma"),
    pytest.param("truncated-gz", r"r.csv.gz: not a readable gzip file \(Compressed file ended before the end-of-stream "
                 r"marker was reached\); the file is truncated", id="truncated-gzip"),
    pytest.param("truncated-mat", r"r.mat: not a readable MATLAB v5 .mat file .*truncated", id="truncated-mat"),
    pytest.param("random-bytes", r"r.mat: not a readable MATLAB v5 .mat file", id="random-bytes-mat"),
    pytest.param("binary-csv", r"r.csv: not UTF-8 text \(byte \d+\); give a text CSV file", id="binary-csv"),
    pytest.param("duplicated-time", r"r.csv: time column 't' is not strictly increasing at line 122 "
                 r"\(0.119 s -> 0.119 s, 1 such step\); sort the recording or remove repeated time stamps",
                 id="duplicated-time"),
    pytest.param("missing-samples", r"r.csv: time column 't' is not uniformly sampled: .* by up to 300 % "
                 r"\(lines 151-152: 0.004 s; .*\(CLI --resample\)", id="missing-samples"),
    pytest.param("empty-cell", r"r.csv: column 'v' has NaN/empty values at line 42 \(1 in all\)", id="empty-cell"),
])
def test_cli_identify_refuses_hostile_files(tmp_path, kind, pattern):
    _one_error(_lp2(_mutated(kind, tmp_path)), 1, pattern)


def test_cli_missing_samples_resample_is_explicit(tmp_path):
    r = _lp2(_mutated("missing-samples", tmp_path), "--resample", "--zeta", "1")
    assert r.exit_code == 0, r.output
    assert "note: " in r.output and "resampled linearly from 297 non-uniform samples" in r.output


def test_cli_units_off_by_1000_warn(tmp_path):
    t, u, y = _recording()
    r = _lp2(_csv(tmp_path / "ms.csv", 1e3 * t, u, y), "--zeta", "1")
    assert r.exit_code == 0, r.output
    assert re.search(r"warning: .*ms.csv .*sample period dt = 1 s \(1 Hz\) is implausibly long", r.output)
    assert re.search(r"fc_hz\s+= 0\.0032", r.output)
    r = _lp2(_csv(tmp_path / "mm.csv", t, 1e3 * u, 1e3 * y), "--zeta", "1")
    assert r.exit_code == 0 and re.search(r"warning: .*mm.csv .*velocities up to \d+(\.\d+)? m/s", r.output)
    r = _lp2(_csv(tmp_path / "si.csv", t, u, y), "--zeta", "1")
    assert r.exit_code == 0 and "warning" not in r.output


# ------------------------------------------------------------------ hostile plant JSON

def _plant_file(tmp_path, mutate):
    import json

    from mmtool.models import default_plant

    d = default_plant().to_dict()
    mutate(d)
    p = tmp_path / "plant.json"
    p.write_text(json.dumps(d))
    return p


PLANTS = [
    pytest.param(lambda d: d["axes"]["x"].pop("micro_active"), r"axes\.x: missing key 'micro_active'",
                 id="missing-micro"),
    pytest.param(lambda d: d["axes"]["x"]["flexure"].pop("k"), r"flexure: missing key 'k'", id="missing-k"),
    pytest.param(lambda d: d["axes"]["x"]["flexure"].update(m=-1.8), r"flexure\.m: must be > 0 kg, got -1\.8",
                 id="negative-mass"),
    pytest.param(lambda d: d["axes"]["x"]["flexure"].update(m=0), r"flexure\.m: must be > 0 kg, got 0",
                 id="zero-mass"),
    pytest.param(lambda d: d["axes"]["x"]["flexure"].update(k=0.0), r"flexure\.k: must be > 0 N/m, got 0",
                 id="zero-stiffness"),
    pytest.param(lambda d: d["axes"]["x"]["env"].update(k_env=-4e4), r"env\.k_env: must be >= 0 N/m",
                 id="negative-k-env"),
]


@pytest.mark.parametrize("mutate, pattern", PLANTS)
def test_cli_tune_hostile_plant(tmp_path, mutate, pattern):
    _one_error(_cli("tune", _plant_file(tmp_path, mutate), "--arch", "rb"), 1, r"plant.json.*" + pattern)


@pytest.mark.parametrize("mutate, pattern", PLANTS)
def test_cli_emulate_identification_hostile_plant(tmp_path, mutate, pattern):
    r = _cli("emulate", "identification", _plant_file(tmp_path, mutate), "--out", tmp_path / "o")
    _one_error(r, 1, r"plant.json.*" + pattern)
    assert not (tmp_path / "o" / "manifest.toml").exists()


def test_manifest_surfaces_the_plausibility_warning(tmp_path):
    """A manifest that gives the sample rate in kHz (2.0 instead of 2000.0): the fit runs, the
    result is 1000 x slow, and the manifest result says so for that dataset (not silently)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from manifest_fixtures import MICRO, make_setup

    from mmtool.sysid.manifest import identify_manifest

    m = make_setup(tmp_path)
    text = m.read_text()
    assert text.count("rate_hz = 2000.0") >= 2
    m.write_text(text.replace("rate_hz = 2000.0", "rate_hz = 2.0", 1))
    r = identify_manifest(m)
    flagged = [w for w in r.warnings if "implausibly long" in w]
    assert len(flagged) == 1 and flagged[0].startswith("x_micro_r1: ") and "dt = 0.5 s (2 Hz)" in flagged[0]
    fc = r.results["x_micro_r1"].value("fc_hz")
    assert fc == pytest.approx(MICRO.fc_hz / 1000, rel=1e-2)


@pytest.mark.parametrize("force, position, kw, pattern", [
    pytest.param("abc", [1.0, 2.0], {}, r"probe: force must be numeric samples, got str", id="string"),
    pytest.param(np.array([1 + 1j, 2.0]), [1.0, 2.0], {}, r"probe: force is complex; give the real", id="complex"),
    pytest.param(np.zeros((10, 10)), np.zeros((10, 10)), {}, r"probe: force must be one signal \(1-D\), got "
                 r"shape \(10, 10\)", id="matrix"),
    pytest.param(np.ones(20), np.ones(20), {"min_samples": 0}, r"min_samples: must be an integer >= 3 "
                 r"\(a line through noisy points\), got 0", id="min-samples"),
])
def test_stiffness_refuses_non_signals(force, position, kw, pattern):
    """Found by probing: a string escaped as numpy's ValueError, a matrix was silently flattened,
    a complex force silently lost its imaginary part."""
    with pytest.raises(MMToolError, match=pattern):
        identify_stiffness(force, position, name="probe", **kw)
    col = np.linspace(0, 1, 40).reshape(-1, 1)          # a MATLAB column vector is one signal
    assert identify_stiffness(4e4 * col, col).value("k_env") == pytest.approx(4e4)


@pytest.mark.parametrize("zeta", [0.0, -1.0, 1e300, math.nan, math.inf])
def test_lowpass2_absurd_fixed_zeta_refused(zeta):
    t, u, y = _recording(2000)
    with pytest.raises(MMToolError, match=r"--zeta: the damping ratio must be <= 100 .* and a finite number > 0, got"):
        identify_lowpass2(Experiment(u=u, y=y, dt=1e-3), zeta=zeta)


@pytest.mark.parametrize("kw, pattern", [
    pytest.param({"columns": [123], "time": "t"}, r"column names must be non-empty strings, got 123", id="int-column"),
    pytest.param({"columns": [None], "time": "t"}, r"column names must be non-empty strings, got None", id="none-column"),
    pytest.param({"columns": ["u"], "time": 5}, r"column names must be non-empty strings, got 5", id="int-time"),
    pytest.param({"columns": ["u"], "rate_hz": 1e-320}, r"rate_hz \(--rate\): must be a positive sample rate "
                 r"in Hz, got 1e-320", id="denormal-rate"),
    pytest.param({"columns": ["u"], "time": "t", "max_dt_deviation": "1%"}, r"max_dt_deviation: must be >= 0, "
                 r"got '1%'", id="string-tolerance"),
])
def test_load_signals_hostile_options(tmp_path, kw, pattern):
    """Found by probing: these escaped as TypeError, or (rate 1e-320) gave dt = inf."""
    t, u, y = _recording(50)
    p = _csv(tmp_path / "r.csv", t, u, y)
    with pytest.raises(MMToolError, match=pattern):
        load_signals(p, **kw)
    with pytest.raises(MMToolError, match=r"load_table: column names must be non-empty strings, got 1"):
        load_table(p, columns=["t", 1])


@pytest.mark.parametrize("old, new, pattern", [
    pytest.param("zeta = 1.0", "zeta = 1000.0", r"dataset 'x_macro_p01' \(#1\): key 'zeta': must be <= 100 "
                 r"\(a second-order loop\), got 1000; fix the manifest", id="zeta"),
    pytest.param("rate_hz = 2000.0", "rate_hz = 1e-320", r"dataset 'x_micro_r1' \(#4\): key 'rate_hz': must be "
                 r"a sample rate whose period 1/rate_hz is finite, got [\d.]+e-3\d\d", id="denormal-rate"),
    pytest.param('time = "t"', 'time = "time_ms"', r"manifest.toml: dataset 'x_macro_p01': .*column 'time_ms' not found; available columns: t, u, v",
                 id="unknown-time-column"),
])
def test_cli_manifest_hostile_values(tmp_path, old, new, pattern):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from manifest_fixtures import make_setup

    m = make_setup(tmp_path)
    m.write_text(m.read_text().replace(old, new, 1))
    _one_error(_cli("identify", m), 1, pattern)


def test_srivc_nan_offset_does_not_reach_the_refinement():
    """Found by hunting: a step input and a pure-noise output make SRIVC return a NaN offset;
    with zeta fixed it reached scipy's least_squares as a ValueError ("Initial guess is
    outside of provided bounds")."""
    u = (np.arange(207) > 103).astype(float)
    y = 10 * np.random.default_rng(1).standard_normal(207)
    with pytest.raises(MMToolError, match=r"identify lowpass2 \(s.csv\): SRIVC returned non-finite parameters or "
                                          r"offsets .*check the input/output columns and the sample rate$"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            identify_lowpass2(Experiment(u=u, y=y, dt=1.0, name="s.csv"), zeta=1.0, max_iter=20)


@pytest.mark.parametrize("which", ["u", "y"])
def test_complex_samples_are_refused_not_truncated(which):
    """np.asarray(..., float) would silently drop an imaginary part; the experiment refuses it."""
    from mmtool.errors import DataError

    sig = {"u": np.ones(50), "y": np.ones(50)}
    sig[which] = sig[which] + 1e-3j
    with pytest.raises(DataError, match=r"run\.csv: (input u|output y) is complex; give real samples"):
        Experiment(u=sig["u"], y=sig["y"], dt=1e-3, name="run.csv")
