"""The rerun sink writes real .rrd files that rerun's own reader reads back.

Uses the installed rerun-sdk 0.41.0 (no mocks): ``rerun.chunk.RrdReader`` streams the chunks
of the written file (``read_recording_*`` are built on it); entity layout, every trial, the
values (float32 of the input, exactly), the loop sign and the blueprint's views are checked
against the input DataFrames.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from workbench.trace import (
    RerunSink,
    build_recording,
    read_recording_loop,
    read_recording_series,
    read_recording_summary,
    read_recording_trials,
    trial_controller_part,
)
from workbench.trace.rerun_sink import _normalise_address

DT_S = 0.0005


def _play(u: np.ndarray, r: float) -> np.ndarray:
    """Test-only play operator (backlash), w(k) = max(u - r, min(u + r, w(k-1)))."""
    w = np.empty_like(u)
    prev = 0.0
    for i, x in enumerate(u):
        prev = max(x - r, min(x + r, prev))
        w[i] = prev
    return w


def _trace(n: int, freq_hz: float, est: tuple[str, ...] = (), lag_s: float = 0.002):
    k = np.arange(n)
    t = k * DT_S
    yd = 10.0 * np.sin(2 * np.pi * freq_hz * t)
    y = 10.0 * np.sin(2 * np.pi * freq_hz * (t - lag_s)) + 1e-3 * np.cos(7.0 * t)
    u = y / 1.2
    d = {
        "k": k,
        "t_s": t,
        "yd_um": yd,
        "y_um": y,
        "e_um": yd - y,
        "u_V": u,
        "v_abs_V": u + 30.0,
        "clipped": np.abs(u) > 8.2,
        "compute_ns": 2000 + (k * 37) % 900,
    }
    for i, name in enumerate(est):
        d[f"est_{name}"] = np.linspace(0.5, 0.1 * i, n) + 1e-4 * np.sin(t)
    return pd.DataFrame(d)


def _ident(n: int) -> pd.DataFrame:
    t = np.arange(n) * 0.001
    u = 20.0 * np.sin(2 * np.pi * t)
    y = 0.5 * u + 0.3 * _play(u, 2.0) + 0.4 * _play(u, 8.0)
    ym = 0.52 * u + 0.29 * _play(u, 2.0) + 0.4 * _play(u, 8.0)
    return pd.DataFrame({"t_s": t, "u_V": u, "y_um": y, "y_model_um": ym})


def test_build_recording_round_trip(tmp_path):
    trials = {
        ("mpc", "yd1"): _trace(1200, 1.0),
        ("ampc_np3", "yd2"): _trace(900, 10.0, est=("a1", "a2", "b1", "b2")),
    }
    ident = {"pi": _ident(700)}
    path = build_recording(tmp_path / "rec.rrd", trials, ident, parameters={"rig": "sim"})
    assert path.is_file() and path.stat().st_size > 0

    reader = RrdReader(str(path))
    rec = reader.recordings()
    assert len(rec) == 1 and rec[0].application_id == "piezo-workbench"
    assert len(reader.blueprints()) == 1  # send_blueprint() reached the file

    rows = read_recording_summary(path)
    for ch in ("y_um", "e_um", "u_V", "v_abs_V", "clipped", "compute_ns"):
        assert rows[f"trials/yd1/mpc/{ch}"] == 1200
        assert rows[f"trials/yd2/ampc_np3/{ch}"] == 900
    for est in ("a1", "a2", "b1", "b2"):
        assert rows[f"trials/yd2/ampc_np3/est_{est}"] == 900
    assert not any(p.startswith("trials/yd1/mpc/est") for p in rows)
    # the reference is stored once per reference, not in each trial
    assert rows["trials/yd1/yd_um"] == 1200 and "trials/yd1/mpc/yd_um" not in rows
    for ch in ("u_V", "y_measured_um", "y_model_um", "error_um"):
        assert rows[f"identification/pi/{ch}"] == 700
    assert rows["identification/pi/loop/measured"] == 700
    assert rows["identification/pi/loop/model"] == 700


def _stored_fields(path, entity: str, component: str) -> set[str]:
    """The struct fields of ``component`` in the raw chunks of ``entity`` (rerun's reader)."""
    fields: set[str] = set()
    for chunk in RrdReader(str(path)).stream():
        b = chunk.to_record_batch()
        if chunk.entity_path.strip("/") == entity and component in b.schema.names:
            fields |= {f.name for f in b.schema.field(component).type.value_type}
    return fields


def test_every_trial_reads_back_at_float32_precision(tmp_path):
    # main trials, a labelled extra that stops early (the unstable PI's shape), an estimate
    # equal to a channel (stored once), and a trial whose reference differs (kept its own)
    pi = _trace(2000, 1.0, est=("sum_e_um",))
    pi["est_e_um"] = pi["e_um"]
    unstable = _trace(2000, 1.0, lag_s=0.01).iloc[:301].copy()
    shifted = _trace(2000, 1.0)
    shifted["yd_um"] = shifted["yd_um"] + 0.5
    trials = {
        ("pi", "yd1"): pi,
        ("mrac", "yd1"): _trace(2000, 1.0, est=("alpha", "beta", "gamma")),
        (trial_controller_part("pi", "unstable"), "yd1"): unstable,
        ("ff_shift", "yd1"): shifted,
        ("pi", "yd3"): _trace(1500, 30.0),
    }
    path = build_recording(tmp_path / "all.rrd", trials, {})
    back = read_recording_trials(path)
    assert set(back) == set(trials)
    assert ("pi_unstable", "yd1") in back
    for key, df in trials.items():
        got = back[key]
        assert len(got) == len(df), key
        # durations are integer nanoseconds: t is exact to 1 ns
        np.testing.assert_allclose(got["t_s"], df["t_s"], atol=1e-9, rtol=0)
        for col in df.columns.drop(["k", "t_s", "clipped", "compute_ns"]):
            x = df[col].to_numpy(dtype=np.float64)
            np.testing.assert_array_equal(got[col].to_numpy(), x.astype(np.float32), err_msg=col)
            # the stated precision: float32 rounding, |error| <= 2**-24 |x|
            err = np.abs(got[col].to_numpy(dtype=np.float64) - x)
            assert np.all(err <= 2.0**-24 * np.abs(x)), (key, col)
        np.testing.assert_array_equal(got["compute_ns"], df["compute_ns"])  # exact ns
        np.testing.assert_array_equal(got["clipped"], df["clipped"])
    rows = read_recording_summary(path)
    assert rows["trials/yd1/pi/est_e_um"] == 2000  # listed, but stored once, as e_um:
    assert "est_e_um" not in _stored_fields(path, "trials/yd1", "trial:pi")
    assert "est_sum_e_um" in _stored_fields(path, "trials/yd1", "trial:pi")
    assert rows["trials/yd1/ff_shift/yd_um"] == 2000  # its reference differs: kept
    assert rows["trials/yd1/yd_um"] == 2000 and rows["trials/yd3/yd_um"] == 1500


def test_a_live_sink_extends_a_reference_first_seen_shorter(tmp_path):
    # the live path logs one trial at a time: a short trial first, then a full one
    path = tmp_path / "live.rrd"
    full = _trace(800, 10.0)
    with RerunSink().open_file(path) as sink:
        sink.log_trial("pi_unstable", "yd2", full.iloc[:100])
        sink.log_trial("pi", "yd2", full)
        sink.send_blueprint()
    back = read_recording_trials(path)
    np.testing.assert_array_equal(back[("pi", "yd2")]["yd_um"], full["yd_um"].astype(np.float32))
    assert len(back[("pi_unstable", "yd2")]) == 100
    assert read_recording_summary(path)["trials/yd2/yd_um"] == 800


def test_loop_points_have_the_measured_sign_and_are_drawn_y_up(tmp_path):
    ident = _ident(300)
    path = tmp_path / "loop.rrd"
    with RerunSink().open_file(path) as sink:
        logged = sink.log_identification("pi", ident)
        sink.send_blueprint()
    assert logged["identification/pi/loop/measured"] == 300
    pos, scale = read_recording_loop(path, "identification/pi/loop/measured")
    assert pos.shape == (300, 2)
    np.testing.assert_array_equal(pos[:, 0], ident["u_V"].to_numpy(dtype=np.float32))
    np.testing.assert_array_equal(pos[:, 1], ident["y_um"].to_numpy(dtype=np.float32))
    # the loop rises with u (positive slope), as measured: the sign is not flipped
    assert np.polyfit(pos[:, 0], pos[:, 1], 1)[0] > 0
    # the display transform above the loops draws +y up in rerun's y-down 2D view
    np.testing.assert_array_equal(scale, [1.0, -1.0, 1.0])


def _blueprint(path) -> tuple[list[str], list[tuple[str, str, str]]]:
    """Display names, and (entity, source component, selector) of every mapped series."""
    reader = RrdReader(str(path))
    names: list[str] = []
    mapped: list[tuple[str, str, str]] = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        b = chunk.to_record_batch()
        for nm in b.schema.names:
            col = b.column(b.schema.names.index(nm)).to_pylist()
            if nm.endswith(":display_name"):
                for v in col:
                    if v is not None:
                        names += list(v) if isinstance(v, list) else [v]
            if nm == "VisualizerInstruction:component_map":
                entity = chunk.entity_path.split("/overrides/")[1].split("/visualizers/")[0]
                for rows in col:
                    for m in rows or []:
                        mapped.append((entity, m["source_component"], m["selector"]))
    return names, mapped


def test_blueprint_compares_controllers_per_reference_and_lays_out_every_trial(tmp_path):
    trials = {
        ("pi", "yd1"): _trace(50, 1.0),
        ("pi", "yd2"): _trace(50, 10.0),
        ("mrac", "yd1"): _trace(50, 1.0, est=("alpha", "beta", "gamma", "epsilon")),
        ("mpc_hold", "yd1"): _trace(50, 1.0),
    }
    path = build_recording(tmp_path / "bp.rrd", trials, {"pi": _ident(40)})
    names, mapped = _blueprint(path)
    # one comparison tab per reference, all its controllers in one plot
    assert names.count("compare yd1") == 1 and names.count("compare yd2") == 1
    assert names.count("yd1: y_d and y of every controller (µm)") == 1
    assert names.count("yd1: error e of every controller (µm)") == 1
    for c in ("pi", "mrac", "mpc_hold"):
        assert mapped.count(("trials/yd1", f"trial:{c}", ".e_um")) == 2  # compare + own tab
    assert ("trials/yd1", "reference:samples", ".yd_um") in mapped
    # one view per channel group per trial; estimates only where est_* columns exist
    assert names.count("tracking: y_d and y (µm)") == 4
    assert names.count("error (µm)") == 4
    assert names.count("command u (V rel. offset)") == 4
    assert names.count("compute time (ns)") == 4
    assert names.count("estimated parameters") == 1
    assert names.count("controller diagnostics (est_*)") == 1
    assert ("trials/yd1", "trial:mrac", ".est_epsilon") in mapped
    assert sum("loop u (V) vs y (µm)" in n for n in names) == 1
    # a tab per controller, a tab per reference inside it
    assert {"pi", "mrac", "mpc_hold", "identification"} <= set(names)
    assert names.count("yd1") == 3 and names.count("yd2") == 1
    # every mapped series exists in the recording
    rows = read_recording_summary(path)
    for entity, source, selector in mapped:
        arch, _, name = source.partition(":")
        prefix = f"{entity}/{name}" if arch == "trial" else entity
        assert f"{prefix}/{selector[1:]}" in rows, (entity, source, selector)


def test_bad_inputs_raise_named_errors(tmp_path):
    df = _trace(10, 1.0)
    sink = RerunSink()
    with pytest.raises(ValueError, match="^sink:"):
        sink.log_trial("pi", "yd1", df)
    sink.open_file(tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="^trace_df: missing columns"):
        sink.log_trial("pi", "yd1", df.drop(columns=["e_um"]))
    bad_t = df.copy()
    bad_t.loc[3, "t_s"] = np.nan
    with pytest.raises(ValueError, match="^trace_df: column 't_s' must be finite"):
        sink.log_trial("pi", "yd1", bad_t)
    back = df.copy()
    back.loc[5, "t_s"] = -1.0
    with pytest.raises(ValueError, match="non-decreasing"):
        sink.log_trial("pi", "yd1", back)
    inf = df.copy()
    inf.loc[2, "u_V"] = np.inf
    with pytest.raises(ValueError, match="^trace_df: column 'u_V' contains infinity"):
        sink.log_trial("pi", "yd1", inf)
    big = df.copy()
    big.loc[2, "u_V"] = 1e39
    with pytest.raises(ValueError, match="^trace_df: column 'u_V' exceeds the float32 range"):
        sink.log_trial("pi", "yd1", big)
    neg = df.copy()
    neg.loc[2, "compute_ns"] = -5
    with pytest.raises(ValueError, match="^trace_df: column 'compute_ns'"):
        sink.log_trial("pi", "yd1", neg)
    with pytest.raises(ValueError, match="^controller:"):
        sink.log_trial("a/b", "yd1", df)
    with pytest.raises(ValueError, match="^df_measured_vs_model: missing"):
        sink.log_identification("pi", df)
    sink.close()
    with pytest.raises(ValueError, match="^sink: already closed"):
        sink.log_trial("pi", "yd1", df)
    with pytest.raises(ValueError, match="^path: must end in .rrd"):
        RerunSink().open_file(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="^trials:"):
        build_recording(tmp_path / "y.rrd", {"pi": 3}, {})
    with pytest.raises(ValueError, match="^path: no such recording"):
        read_recording_summary(tmp_path / "missing.rrd")
    # a bad trial after good ones: no partial file, an earlier recording left as it was
    good = build_recording(tmp_path / "keep.rrd", {("pi", "yd1"): df}, {})
    before = good.read_bytes()
    with pytest.raises(ValueError, match="^trace_df: column 'u_V' contains infinity"):
        build_recording(good, {("pi", "yd1"): df, ("pi", "yd2"): inf}, {})
    assert good.read_bytes() == before
    assert sorted(q.name for q in tmp_path.iterdir()) == ["keep.rrd", "x.rrd"]


def test_nan_samples_are_kept_as_gaps(tmp_path):
    df = _trace(20, 1.0, est=("alpha",))
    df.loc[:4, "est_alpha"] = np.nan  # undefined before the first update
    path = build_recording(tmp_path / "nan.rrd", {("mrac", "yd1"): df}, {})
    _, a = read_recording_series(path, "trials/yd1/mrac/est_alpha")
    assert a.size == 20 and np.isnan(a[:5]).all() and np.isfinite(a[5:]).all()


@pytest.mark.parametrize(
    ("given", "url"),
    [
        ("127.0.0.1:9876", "rerun+http://127.0.0.1:9876/proxy"),
        ("9877", "rerun+http://127.0.0.1:9877/proxy"),
        ("rerun+http://10.0.0.2:9876/proxy", "rerun+http://10.0.0.2:9876/proxy"),
    ],
)
def test_connect_address_forms(given, url):
    assert _normalise_address(given) == url


@pytest.mark.parametrize("bad", ["", "http://x:1/proxy", "host", "host:port"])
def test_connect_address_rejects(bad):
    with pytest.raises(ValueError, match="^address:"):
        _normalise_address(bad)


def test_all_nan_estimates_of_other_controllers_are_skipped(tmp_path):
    df = _trace(30, 1.0, est=("alpha", "a1"))
    df["est_a1"] = np.nan  # an AMPC estimate column in an MRAC trace of the long artifact
    path = build_recording(tmp_path / "skip.rrd", {("mrac", "yd1"): df}, {})
    rows = read_recording_summary(path)
    assert "trials/yd1/mrac/est_alpha" in rows and "trials/yd1/mrac/est_a1" not in rows


def test_identification_with_several_models(tmp_path):
    df = _ident(200).rename(columns={"y_model_um": "y_least_squares_um"})
    df["y_output_error_um"] = df["y_um"] * 0.9
    path = build_recording(tmp_path / "arx.rrd", {}, {"arx": df})
    s = read_recording_summary(path)
    for ent in (
        "identification/arx/y_least_squares_um",
        "identification/arx/y_output_error_um",
        "identification/arx/error_least_squares_um",
        "identification/arx/error_output_error_um",
        "identification/arx/loop/least_squares",
        "identification/arx/loop/output_error",
        "identification/arx/loop/measured",
    ):
        assert s[ent] == 200, ent
    _, e = read_recording_series(path, "identification/arx/error_output_error_um")
    np.testing.assert_array_equal(e, (df.y_um - df.y_output_error_um).to_numpy().astype(np.float32))
