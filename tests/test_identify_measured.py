"""Measured data in, model out (issue 12): ``wb acquire --from`` then ``wb identify``.

The record is generated (tests/measured_record.py): the issue's shape, headerless, a blank
index, t in s at 5 kHz, y in µm, u in V over ±150 V, a step then a 1 Hz sine, from the
continuous Bouc-Wen model plus creep and sensor noise: not the PI model that is fitted.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from measured_record import NOISE_UM, write_record

from workbench.cli import main
from workbench.pipeline.store import read_artifact

ACQUIRE = ["--no-header", "--columns", "-,t_s,y_um,u_V", "--offset-V", "0", "--limits-V"]
#: Fit window: ``auto`` starts one period after the input's periodic part begins
#: (workbench.ident.measured.periodic_start_s: here the sine from 1 s, so at 2 s, after the
#: start-up transient that no rate-independent model follows); the last two periods held out.
START_S, HOLDOUT_S = "auto", "4"


def _wb(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.fixture(scope="module")
def measured(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("measured")
    rec = write_record(d / "rec.csv")
    res = _wb("acquire", "--from", str(rec), *ACQUIRE, "-150,150", "--out", str(d / "m.parquet"))
    assert res.exit_code == 0, res.output
    return d / "m.parquet"


def _identify_json(measured: Path, out: Path, *extra: str) -> dict:
    res = _wb("identify", "--from", str(measured), "--out", str(out), "--json", *extra)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_the_issue_record_gives_an_invertible_pi_model_in_two_commands(measured, tmp_path):
    out = tmp_path / "pi"
    doc = _identify_json(
        measured, out, "--model", "pi", "--start-s", START_S, "--holdout-s", HOLDOUT_S
    )
    assert doc["invertible"] is True
    assert doc["holdout_rms_percent_of_range"] <= 0.25  # the issue's target
    for key in ("rms_percent_of_range", "max_percent_of_range", "holdout_max_percent_of_range"):
        assert np.isfinite(doc[key])
    assert Path(doc["model"]) == out / "model.parquet" and Path(doc["model"]).is_file()
    names = {p.name for p in out.iterdir()}
    assert names >= {"model.parquet", "fit_summary.parquet", "fit_trace.parquet"}
    assert names >= {"loop.png", "error.png", "inverse.png"}
    model = read_artifact(out / "model.parquet")
    assert model.attrs["meta"]["A_um_per_V"] > 0 and np.all(model["mu"] >= 0)
    assert doc["thresholds_V"] == pytest.approx((np.arange(1, 17) * 300.0 / 34.0).tolist())
    # the record's noise level is found (a statistical estimate: within 20 %)
    assert doc["noise_rms_um"] == pytest.approx(NOISE_UM, rel=0.2)
    trace = read_artifact(out / "fit_trace.parquet")
    assert set(trace["window"]) == {"before", "fit", "holdout"}
    summary = read_artifact(out / "fit_summary.parquet").iloc[0]
    assert summary["holdout_rms_percent_of_range"] == doc["holdout_rms_percent_of_range"]


def test_summary_fits_one_screen(measured, tmp_path):
    res = _wb("identify", "--from", str(measured), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert 3 <= len(lines) <= 24 and "inverse:  invertible" in res.output


def test_explicit_thresholds_and_the_in_sample_trap(measured, tmp_path):
    """In-sample error always falls with more thresholds; the held-out score need not."""
    few = _identify_json(measured, tmp_path / "a", "--thresholds", "20,60,100", "--start-s", "2")
    assert few["thresholds_V"] == [20.0, 60.0, 100.0]
    assert "holdout_rms_percent_of_range" not in few
    many = _identify_json(measured, tmp_path / "b", "--start-s", "2")
    assert many["rms_percent_of_range"] < few["rms_percent_of_range"]


def test_rank_deficient_thresholds_refused_naming_each(measured, tmp_path):
    out = tmp_path / "rank"
    spec = ",".join(str(v) for v in np.linspace(0.0, 150.0, 16))
    res = _wb("identify", "--from", str(measured), "--thresholds", spec, "--out", str(out))
    assert res.exit_code != 0
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: thresholds: "), res.output
    assert "r = 0 V duplicates the linear term" in lines[0]
    assert "r = 150 V never moves" in lines[0]
    assert not out.exists()


def test_asym_pi_and_arx(measured, tmp_path):
    asym = _identify_json(
        measured, tmp_path / "a", "--model", "asym_pi", "--start-s", "2", "--holdout-s", "4"
    )
    assert asym["invertible"] is True and asym["holdout_rms_percent_of_range"] < 1.0
    meta = read_artifact(tmp_path / "a" / "model.parquet").attrs["meta"]
    assert meta["u_range_V"] == pytest.approx([-150.0, 150.0], abs=0.1)  # the fitted range
    arx = _identify_json(
        measured, tmp_path / "x", "--model", "arx", "--start-s", "2", "--holdout-s", "4"
    )
    assert isinstance(arx["invertible"], bool) and np.isfinite(arx["rms_percent_of_range"])
    assert "thresholds_V" not in arx


def _non_invertible_record(tmp_path: Path) -> Path:
    """A plant whose least-squares PI fit has A < 0 (not invertible)."""
    from workbench.hysteresis.pi_model import PIModel, pi_output

    plant = PIModel(np.arange(1.0, 17.0), PIModel.table_2_1().weights + 0.05, -0.05)
    k = np.arange(4000)
    u = 20.0 * (1 - 0.5 * k / k.size) * np.sin(2 * np.pi * k / 1000.0)
    src = tmp_path / "plant.csv"
    pd.DataFrame({"t_s": k * 1e-3, "u_V": u, "y_um": pi_output(plant, u)}).to_csv(
        src, index=False, float_format="%.17g"
    )
    out = tmp_path / "plant.parquet"
    assert _wb("acquire", "--from", str(src), "--out", str(out)).exit_code == 0
    return out


def test_a_non_invertible_fit_is_never_silent(tmp_path):
    rec = _non_invertible_record(tmp_path)
    res = _wb(
        "identify", "--from", str(rec), "--unconstrained", "--json", "--out", str(tmp_path / "u")
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["invertible"] is False and doc["warnings"]
    assert "warning: " in res.stderr and "no inverse" in res.stderr
    assert doc["inverse_rms_percent_of_input_range"] is None
    ok = _identify_json(rec, tmp_path / "c")  # the default fit: invertible by construction
    assert ok["invertible"] is True and ok["warnings"] == []


def test_refusals_write_nothing(measured, tmp_path):
    out = tmp_path / "none"
    cases = [
        (["--holdout-s", "99"], "holdout_s"),
        (["--start-s", "3", "--holdout-s", "2"], "holdout_s"),
        (["--thresholds", "5,3"], "thresholds"),
        (["--thresholds", "a,b"], "thresholds"),
        (["--start-s", "soon"], "start_s"),
    ]
    for extra, needle in cases:
        res = _wb("identify", "--from", str(measured), "--out", str(out), *extra)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code != 0 and len(lines) == 1 and needle in lines[0], (extra, res.output)
        assert not out.exists()
    csv = tmp_path / "r.csv"
    csv.write_text("t_s,u_V,y_um\n0,0,0\n")
    res = _wb("identify", "--from", str(csv), "--out", str(out))
    assert res.exit_code != 0 and "import it first" in res.output and not out.exists()


def test_a_model_rig_runs_a_short_campaign(measured, tmp_path):
    """``--rig-out`` writes a ``kind = "model"`` rig: the fitted hysteresis, the identified
    lag and the record's noise. Two controllers run on it through ``run_trial`` (the trial
    runner the campaign's stage uses)."""
    from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
    from workbench.controllers.pi import PIController, PIParams
    from workbench.ident.measured import model_from_frame
    from workbench.rigs.model_rig import rig_from_toml
    from workbench.signals import reference
    from workbench.trials import command_limits, run_trial

    rig_file = tmp_path / "twin.toml"
    out = tmp_path / "pi"
    doc = _identify_json(measured, out, "--start-s", "2", "--rig-out", str(rig_file))
    assert doc["rig"] == str(rig_file)
    rig = rig_from_toml(rig_file)
    desc = rig.describe()
    assert desc["kind"] == "model" and desc["noise_rms_um"] == pytest.approx(doc["noise_rms_um"])
    assert rig.dt_s == pytest.approx(2e-4, rel=1e-9)
    limits = command_limits(rig)
    assert (limits.u_min_V, limits.u_max_V) == (-150.0, 150.0)  # the record's bench
    model = model_from_frame(read_artifact(out / "model.parquet"))
    ref = reference("yd1", dt_s=rig.dt_s, duration_s=2.0)
    controllers = {
        "pi": PIController(PIParams(ts_s=rig.dt_s, limits=limits)),
        "feedforward": FeedforwardInversePI(
            FeedforwardParams(model=model, limits=limits, target="next")
        ),
    }
    errors = {}
    for name, ctl in controllers.items():
        res = run_trial(rig, ctl, ref, seed=1)
        assert res.status == "ok", (name, res.reason)
        tr = res.trace
        errors[name] = float(tr.loc[tr["t_s"] > 1.0, "e_um"].abs().max())
    # The inverse of the twin's own hysteresis: what is left is the lag and the sensor noise
    # (5 nm RMS: 10 sigma is 0.05 µm).
    assert errors["feedforward"] < 10 * NOISE_UM
    # the same seed gives the same noise: a rig, not a random source
    a = run_trial(rig, controllers["pi"], ref, seed=3).trace["y_um"].to_numpy()
    b = run_trial(rig, controllers["pi"], ref, seed=3).trace["y_um"].to_numpy()
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="^overrides: unknown key"):
        rig_from_toml(rig_file, {"sensor_noise_gain": 2.0})
    quiet = rig_from_toml(rig_file, {"sensor_noise_scale": 0.0})
    assert "noise_rms_um" not in quiet.describe()


def test_start_auto_is_one_period_after_the_periodic_part_begins(measured, tmp_path):
    """The rule reads the input only: the sine starts at 1 s with a 1 s period."""
    doc = _identify_json(measured, tmp_path / "a", "--start-s", "auto", "--holdout-s", "4")
    assert doc["fit_window_s"][0] == pytest.approx(2.0, abs=0.002)
    assert doc["start_rule"].startswith("auto: one period (1 s)")
    given = _identify_json(measured, tmp_path / "b", "--start-s", "2", "--holdout-s", "4")
    assert given["start_rule"] == "given"


def test_periodic_start_rule():
    from workbench.ident.measured import input_period_s, periodic_start_s

    t = np.arange(15000) / 5000.0
    sine = 10.0 * np.sin(2 * np.pi * 2.0 * t)  # 2 Hz from t = 0: periodic from the start
    assert input_period_s(t, sine) == pytest.approx(0.5, abs=2e-4)
    assert periodic_start_s(t, sine) == pytest.approx(0.5, abs=2e-4)
    # a rest, then the sine from 0.7 s, with input noise of 1 % of the range
    late = np.where(t >= 0.7, 10.0 * np.sin(2 * np.pi * 2.0 * (t - 0.7)), 3.0)
    noisy = late + np.random.default_rng(0).normal(0.0, 0.2, t.size)
    assert periodic_start_s(t, noisy) == pytest.approx(1.2, abs=0.01)
    # not periodic (a ramp), or too little of it: one line naming start_s
    with pytest.raises(ValueError, match="^start_s: 'auto' needs a periodic input"):
        periodic_start_s(t, t)
    with pytest.raises(ValueError, match="^start_s: 'auto' needs a periodic input.*found 0"):
        periodic_start_s(t, np.where(t >= 2.0, sine, 0.0))  # one crossing counted: no period
    glitch = np.where((t >= 2.6) & (t < 2.7), 3.0, sine)  # periodic only after 2.5 s
    with pytest.raises(ValueError, match="^start_s: 'auto' found the periodic part"):
        periodic_start_s(t, glitch)


def test_wb_acquire_runs_the_excitations_on_a_model_rig(measured, tmp_path):
    """``wb acquire --rig`` takes the twin (``kind = "model"``) through the rig loader."""
    rig_file = tmp_path / "twin.toml"
    doc = _identify_json(
        measured, tmp_path / "pi", "--rig-out", str(rig_file), "--rig-dt-s", "0.0005"
    )
    gain = read_artifact(Path(doc["model"])).attrs["meta"]["A_um_per_V"]
    for signal, dt in (("pi", 0.001), ("arx", 0.0005)):
        out = tmp_path / f"{signal}.parquet"
        res = _wb("acquire", "--rig", str(rig_file), "--signal", signal, "--out", str(out))
        assert res.exit_code == 0, res.output
        run = read_artifact(out)
        meta = run.attrs["workbench"]
        assert meta["rig"]["kind"] == "model" and meta["signal"]["dt_s"] == dt
        # the twin moves at least with its linear gain A (the play weights are >= 0)
        assert np.ptp(run["y_um"]) >= 0.9 * gain * np.ptp(run["v_abs_V"])


def test_bad_rig_files_refused_on_one_line(tmp_path):
    from workbench.rigs.model_rig import rig_from_toml

    bad = tmp_path / "bad.toml"
    for text, needle in [
        ("kind = 'model'\n", "missing table [hysteresis]"),
        ("kind = 'sim'\n", "kind must be 'model'"),
        ("kind = \n", "not valid TOML"),
    ]:
        bad.write_text(text)
        with pytest.raises(ValueError, match="^rig: bad.toml: ") as err:
            rig_from_toml(bad)
        assert needle in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match="file not found"):
        rig_from_toml(tmp_path / "nope.toml")


def test_a_model_rig_at_the_campaign_period(measured, tmp_path):
    """``--rig-dt-s 0.0005``: the twin at the thesis campaign's 0.5 ms (§2.4); the lag keeps
    its time constant, so the same rig resampled by the ``dt_s`` override is the same rig."""
    import tomllib

    from workbench.rigs.model_rig import resample_pole, rig_from_toml

    fast, slow = tmp_path / "fast.toml", tmp_path / "slow.toml"
    base = ["--start-s", "2", "--out", str(tmp_path / "o")]
    _identify_json(measured, tmp_path / "o", *base[2:], "--rig-out", str(fast))
    _identify_json(
        measured, tmp_path / "o", *base[2:], "--rig-out", str(slow), "--rig-dt-s", "5e-4"
    )
    f, s = (tomllib.loads(p.read_text()) for p in (fast, slow))
    assert s["dt_s"] == 5e-4
    assert s["dynamics"]["pole"] == pytest.approx(
        resample_pole(f["dynamics"]["pole"], f["dt_s"], 5e-4), rel=1e-12
    )
    assert s["hysteresis"] == f["hysteresis"]
    a, b = rig_from_toml(slow), rig_from_toml(fast, {"dt_s": 5e-4})
    assert a.dt_s == b.dt_s == 5e-4
    u = 100 * np.sin(np.linspace(0, 6, 400))
    a.reset(2), b.reset(2)
    assert np.allclose([a.step(x) for x in u], [b.step(x) for x in u], rtol=0, atol=1e-12)
    res = _wb(
        "identify", "--from", str(measured), "--rig-dt-s", "5e-4", "--out", str(tmp_path / "x")
    )
    assert res.exit_code != 0 and "needs --rig-out" in res.output


def test_no_bias_and_degree_options(measured, tmp_path):
    plain = _identify_json(measured, tmp_path / "a", "--start-s", "2", "--no-bias")
    assert plain["bias_um"] == 0.0
    biased = _identify_json(measured, tmp_path / "b", "--start-s", "2")
    assert biased["bias_um"] != 0.0
    assert biased["rms_percent_of_range"] <= plain["rms_percent_of_range"]  # one more parameter
    cubic = _identify_json(measured, tmp_path / "c", "--model", "asym_pi", "--degree", "3")
    meta = read_artifact(tmp_path / "c" / "model.parquet").attrs["meta"]
    assert len(meta["poly"]) == 3 and cubic["invertible"] is True
