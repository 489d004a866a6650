"""The rerun sink writes real .rrd files that rerun's own reader reads back.

Uses the installed rerun-sdk 0.41.0 (no mocks): ``rerun.chunk.RrdReader`` streams the chunks
of the written file; entity paths, sample counts and values are checked against the input
DataFrames.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from workbench.trace import (
    RerunSink,
    build_recording,
    read_recording_series,
    read_recording_summary,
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


def _trace(n: int, freq_hz: float, est: tuple[str, ...] = ()) -> pd.DataFrame:
    k = np.arange(n)
    t = k * DT_S
    yd = 10.0 * np.sin(2 * np.pi * freq_hz * t)
    y = 10.0 * np.sin(2 * np.pi * freq_hz * (t - 0.002))
    u = y / 1.2
    d = {
        "k": k,
        "t_s": t,
        "yd_um": yd,
        "y_um": y,
        "e_um": yd - y,
        "u_V": u,
        "v_abs_V": u + 30.0,
        "clipped": np.zeros(n, dtype=bool),
        "compute_ns": np.full(n, 2500, dtype=np.int64),
    }
    for i, name in enumerate(est):
        d[f"est_{name}"] = np.linspace(0.5, 0.1 * i, n)
    return pd.DataFrame(d)


def _ident(n: int) -> pd.DataFrame:
    t = np.arange(n) * 0.001
    u = 20.0 * np.sin(2 * np.pi * t)
    y = 0.5 * u + 0.3 * _play(u, 2.0) + 0.4 * _play(u, 8.0)
    ym = 0.52 * u + 0.29 * _play(u, 2.0) + 0.4 * _play(u, 8.0)
    return pd.DataFrame({"t_s": t, "u_V": u, "y_um": y, "y_model_um": ym})


def _chunks(path):
    out: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        names = chunk.to_record_batch().schema.names
        if "Scalars:scalars" in names:
            ent = chunk.entity_path.lstrip("/")
            out[ent] = out.get(ent, 0) + chunk.num_rows
    return out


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

    rows = _chunks(path)
    for ch in ("yd_um", "y_um", "e_um", "u_V", "v_abs_V", "clipped", "compute_us"):
        assert rows[f"trials/mpc/yd1/{ch}"] == 1200
        assert rows[f"trials/ampc_np3/yd2/{ch}"] == 900
    for est in ("a1", "a2", "b1", "b2"):
        assert rows[f"trials/ampc_np3/yd2/est/{est}"] == 900
    assert not any(p.startswith("trials/mpc/yd1/est") for p in rows)
    for ch in ("u_V", "y_measured_um", "y_model_um", "error_um"):
        assert rows[f"identification/pi/{ch}"] == 700

    summary = read_recording_summary(path)
    assert summary["identification/pi/loop/measured"] == 700
    assert summary["identification/pi/loop/model"] == 700


def test_values_and_time_axis_survive(tmp_path):
    df = _trace(800, 30.0, est=("alpha",))
    path = build_recording(tmp_path / "r.rrd", {"mrac": {"yd3": df}}, {})
    t, y = read_recording_series(path, "trials/mrac/yd3/y_um")
    # Durations are stored as integer nanoseconds: t is exact to 1 ns.
    np.testing.assert_allclose(t, df["t_s"].to_numpy(), atol=1e-9, rtol=0)
    np.testing.assert_array_equal(y, df["y_um"].to_numpy())
    _, us = read_recording_series(path, "trials/mrac/yd3/compute_us")
    np.testing.assert_allclose(us, df["compute_ns"].to_numpy() / 1000.0, rtol=0, atol=1e-12)
    _, a = read_recording_series(path, "trials/mrac/yd3/est/alpha")
    np.testing.assert_array_equal(a, df["est_alpha"].to_numpy())


def test_loop_points_are_u_against_y(tmp_path):
    ident = _ident(300)
    path = tmp_path / "loop.rrd"
    with RerunSink(flip_loop_y=False).open_file(path) as sink:
        logged = sink.log_identification("pi", ident)
        sink.send_blueprint()
    assert logged["identification/pi/loop/measured"] == 300
    pos = None
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.strip("/") == "identification/pi/loop/measured":
            b = chunk.to_record_batch()
            if "Points2D:positions" in b.schema.names:
                col = b.column(b.schema.names.index("Points2D:positions"))
                pos = np.asarray(col.to_pylist()[0], dtype=float)
    assert pos is not None and pos.shape == (300, 2)
    np.testing.assert_array_equal(pos[:, 0], ident["u_V"].to_numpy(dtype=np.float32))
    np.testing.assert_array_equal(pos[:, 1], ident["y_um"].to_numpy(dtype=np.float32))


def test_default_loop_is_stored_with_y_up(tmp_path):
    ident = _ident(50)
    path = tmp_path / "flip.rrd"
    with RerunSink().open_file(path) as sink:
        sink.log_identification("pi", ident)
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.strip("/") == "identification/pi/loop/measured":
            b = chunk.to_record_batch()
            if "Points2D:positions" in b.schema.names:
                col = b.column(b.schema.names.index("Points2D:positions"))
                pos = np.asarray(col.to_pylist()[0], dtype=float)
    np.testing.assert_array_equal(pos[:, 1], -ident["y_um"].to_numpy(dtype=np.float32))


def _blueprint_names(path) -> list[str]:
    reader = RrdReader(str(path))
    names: list[str] = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        b = chunk.to_record_batch()
        for nm in b.schema.names:
            if nm.endswith("Blueprint:display_name"):
                for v in b.column(b.schema.names.index(nm)).to_pylist():
                    if v is not None:
                        names += list(v) if isinstance(v, list) else [v]
    return names


def test_blueprint_lays_out_every_trial(tmp_path):
    trials = {
        ("pi", "yd1"): _trace(50, 1.0),
        ("pi", "yd2"): _trace(50, 10.0),
        ("mrac", "yd1"): _trace(50, 1.0, est=("alpha", "beta", "gamma", "epsilon")),
    }
    path = build_recording(tmp_path / "bp.rrd", trials, {"pi": _ident(40)})
    names = _blueprint_names(path)
    # One view per channel group per trial; estimates only where est_* columns exist.
    assert names.count("tracking: y_d and y (µm)") == 3
    assert names.count("error (µm)") == 3
    assert names.count("command u (V rel. offset)") == 3
    assert names.count("compute time (µs)") == 3
    assert names.count("estimated parameters") == 1
    assert names.count("controller diagnostics (est_*)") == 1
    assert sum("loop u (V) vs y (µm)" in n for n in names) == 1
    # Containers: a tab per controller, a tab per reference inside it.
    assert {"pi", "mrac", "identification"} <= set(names)
    assert names.count("yd1") == 2 and names.count("yd2") == 1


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


def test_nan_samples_are_kept_as_gaps(tmp_path):
    df = _trace(20, 1.0, est=("alpha",))
    df.loc[:4, "est_alpha"] = np.nan  # undefined before the first update
    path = build_recording(tmp_path / "nan.rrd", {("mrac", "yd1"): df}, {})
    _, a = read_recording_series(path, "trials/mrac/yd1/est/alpha")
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
    rows = _chunks(path)
    assert "trials/mrac/yd1/est/alpha" in rows and "trials/mrac/yd1/est/a1" not in rows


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
    np.testing.assert_allclose(e, df.y_um * 0.1, rtol=0, atol=1e-12)
