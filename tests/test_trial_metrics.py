"""Metrics on synthetic traces with known answers (workbench.trial_metrics)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.trial_metrics import (
    compute_time_stats,
    limit_cycle_reason,
    loop_status,
    max_steady_state_error,
    oscillation_amplitudes,
    settling_time,
    steady_state_mask,
    trial_metrics,
)

DT = 0.0005


def _trace(e_um, compute_ns=None, dt=DT):
    n = len(e_um)
    t = np.arange(n) * dt
    if compute_ns is None:
        compute_ns = np.full(n, 1000, dtype=np.int64)
    df = pd.DataFrame({"t_s": t, "e_um": np.asarray(e_um, float), "compute_ns": compute_ns})
    df.attrs["dt_s"] = dt
    return df


def test_sine_error_of_known_amplitude():
    # e = 0.3 sin(2π·10 t) µm over 10 s at 0.5 ms: 200 samples per period, so a sample sits on
    # each crest; max = 0.3 µm = 3 % of 10 µm, RMS = 0.3/√2.
    n = 20000
    t = np.arange(n) * DT
    e = 0.3 * np.sin(2 * np.pi * 10 * t)
    m = trial_metrics(_trace(e), amplitude_um=10.0)
    assert m["max_ss_error_um"] == pytest.approx(0.3, abs=1e-12)
    assert m["max_ss_error_percent"] == pytest.approx(3.0, abs=1e-10)
    assert m["rms_ss_error_um"] == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    assert m["rms_error_um"] == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    assert m["steady_state_start_s"] == pytest.approx(5.0, abs=1e-12)
    assert m["n_ss_samples"] == 10000
    assert m["duration_s"] == pytest.approx(10.0, abs=1e-12)


def test_steady_state_window_excludes_transient():
    # A 5 µm spike at t = 1 s, then a 0.1 µm sine: the spike must not count at t ≥ 5 s,
    # but must with the window starting at 0.
    n = 20000
    t = np.arange(n) * DT
    e = 0.1 * np.sin(2 * np.pi * 1 * t)
    e[2000] = 5.0
    tr = _trace(e)
    assert trial_metrics(tr, 10.0)["max_ss_error_um"] == pytest.approx(0.1, abs=1e-12)
    assert trial_metrics(tr, 10.0, 0.0)["max_ss_error_um"] == pytest.approx(5.0, abs=1e-12)
    last = trial_metrics(tr, 10.0, steady_state_last_s=2.0)
    assert last["n_ss_samples"] == 4000
    assert last["steady_state_start_s"] == pytest.approx(8.0, abs=1e-12)


def test_decaying_transient_settling_time():
    # e = 4 exp(-t/τ) with τ = 0.5 s enters the 2 % band (0.2 µm of 10 µm) at
    # t* = τ ln(4/0.2) = 1.4979 s; the metric returns the first sample at or after t*.
    n = 20000
    t = np.arange(n) * DT
    tau = 0.5
    e = 4.0 * np.exp(-t / tau)
    t_star = tau * math.log(4.0 / 0.2)
    ts = trial_metrics(_trace(e), 10.0)["settling_s"]
    assert t_star <= ts < t_star + DT
    assert settling_time(t, e, 0.2) == ts
    # Sign does not matter.
    assert settling_time(t, -e, 0.2) == ts


def test_settling_never_and_always():
    t = np.arange(10) * DT
    assert math.isnan(settling_time(t, np.ones(10), 0.5))
    assert settling_time(t, np.zeros(10), 0.5) == 0.0
    e = np.zeros(10)
    e[6] = 1.0
    assert settling_time(t, e, 0.5) == pytest.approx(7 * DT, abs=1e-15)


def test_transient_relative_to_own_steady_state():
    # Transient 2 exp(-t/0.2) plus a steady 0.5 µm sine; steady-state max ≈ 0.5 µm, band 0.75:
    # 2 exp(-t/0.2) + 0.5 |sin| ≤ 0.75 for good once 2 exp(-t/0.2) ≤ 0.25 → t ≤ 0.2 ln 8.
    n = 20000
    t = np.arange(n) * DT
    e = 2.0 * np.exp(-t / 0.2) + 0.5 * np.sin(2 * np.pi * 1 * t)
    m = trial_metrics(_trace(e), 10.0)
    assert m["max_ss_error_um"] == pytest.approx(0.5, abs=1e-6)
    assert 0.0 < m["transient_s"] <= 0.2 * math.log(8.0) + DT


def test_compute_time_stats_known_arrays():
    c = np.arange(1, 101, dtype=np.int64) * 1000  # 1..100 µs
    s = compute_time_stats(c, deadline_ns=90_000)
    assert s["compute_mean_ns"] == pytest.approx(50_500.0, abs=1e-9)
    assert s["compute_median_ns"] == pytest.approx(50_500.0, abs=1e-9)
    assert s["compute_p99_ns"] == pytest.approx(99_010.0, abs=1e-6)  # linear interpolation
    assert s["compute_max_ns"] == 100_000.0
    assert s["deadline_misses"] == 10
    assert s["deadline_miss_fraction"] == pytest.approx(0.1, abs=1e-15)


def test_deadline_defaults_to_sample_period():
    c = np.full(100, 100_000, dtype=np.int64)
    c[[3, 7]] = 600_000  # over the 0.5 ms period
    m = trial_metrics(_trace(np.zeros(100), c), 10.0, 0.0)
    assert m["deadline_ns"] == pytest.approx(500_000.0)
    assert m["deadline_misses"] == 2


def test_short_trace_gives_nan_steady_state():
    m = trial_metrics(_trace(np.ones(100)), 10.0)  # 0.05 s < 5 s
    assert math.isnan(m["max_ss_error_percent"]) and m["n_ss_samples"] == 0
    assert m["rms_error_um"] == pytest.approx(1.0)


def test_validation_messages_name_the_argument():
    tr = _trace(np.zeros(10))
    with pytest.raises(ValueError, match="^amplitude_um"):
        trial_metrics(tr, 0.0)
    with pytest.raises(ValueError, match="^trace"):
        trial_metrics(tr.drop(columns="e_um"), 10.0)
    with pytest.raises(ValueError, match="^band_um"):
        settling_time(tr["t_s"].to_numpy(), np.zeros(10), -1.0)
    with pytest.raises(ValueError, match="^mask"):
        max_steady_state_error(np.zeros(3), np.ones(2, bool), 10.0)
    with pytest.raises(ValueError, match="^steady_state_last_s"):
        steady_state_mask(np.arange(3.0), steady_state_last_s=-1.0)


@settings(max_examples=200, deadline=None)
@given(
    e=st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=60),
    band=st.floats(0.01, 4.0),
)
def test_settling_time_definition(e, band):
    # Property: t* is the first sample of the final in-band stretch, or NaN if the last
    # sample is out of band.
    t = np.arange(len(e)) * DT
    ea = np.asarray(e)
    ts = settling_time(t, ea, band)
    if abs(ea[-1]) > band:
        assert math.isnan(ts)
        return
    i = int(round(ts / DT))
    assert np.all(np.abs(ea[i:]) <= band)
    assert i == 0 or abs(ea[i - 1]) > band


@settings(max_examples=100, deadline=None)
@given(
    e=st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=60),
    scale=st.floats(0.1, 10.0),
)
def test_max_error_percent_scales_with_amplitude(e, scale):
    ea = np.asarray(e)
    mask = np.ones(ea.size, dtype=bool)
    mx, pct = max_steady_state_error(ea, mask, 10.0)
    mx2, pct2 = max_steady_state_error(scale * ea, mask, 10.0 * scale)
    assert mx == np.max(np.abs(ea))
    assert pct2 == pytest.approx(pct, rel=1e-12, abs=1e-12)


# ---------------------------------------------------------------- limit-cycle rule
def _lc(e, amp=10.0, start=5.0):
    tr = _trace(e)
    t = tr["t_s"].to_numpy()
    return limit_cycle_reason(t, tr["e_um"].to_numpy(), steady_state_mask(t, start), amp)


def test_sustained_nyquist_oscillation_is_a_limit_cycle():
    # ±40 µm alternating every sample over the whole 10 s (the ff_pi y_d4 bug's shape):
    # oscillation amplitude √2 · 40 µm > 2 × 10 µm in all 10 steady-state blocks.
    e = 40.0 * (-1.0) ** np.arange(20000)
    reason = _lc(e)
    assert reason.startswith("limit cycle:")
    assert "10 consecutive blocks from t = 5.00 s" in reason
    status, why = loop_status(_trace(e), 10.0)
    assert (status, why) == ("limit_cycle", reason)


def test_large_but_ordinary_tracking_errors_are_not():
    t = np.arange(20000) * DT
    # 30 % of the amplitude at 30 Hz (the thesis's worst Table 6.1 cells are ~20 %).
    assert _lc(3.0 * np.sin(2 * np.pi * 30 * t)) == ""
    # A loop that does nothing: e = y_d, amplitude 10 µm = 1 × the reference amplitude.
    assert _lc(10.0 * np.sin(2 * np.pi * 1 * t)) == ""
    # y_d4's two sines (5 Hz + 0.5 Hz, 10 µm in all), also left untracked.
    assert _lc(3.0 * np.sin(2 * np.pi * 5 * t) + 7.0 * np.sin(2 * np.pi * 0.5 * t)) == ""
    # A sustained offset far from the reference is not an oscillation (documented).
    assert _lc(np.full(20000, 50.0)) == ""
    assert loop_status(_trace(np.zeros(20000)), 10.0) == ("ok", "")


def test_oscillation_must_last_min_blocks():
    # ±25 µm alternating (oscillation amplitude √2 · 25 > 20 µm) for 1.5 s = 3 blocks is a
    # transient; for 2 s = 4 blocks (y_d4's period) it is sustained. Blocks start at 5 s.
    n = 20000
    base = (-1.0) ** np.arange(n)
    three = np.where((np.arange(n) >= 12000) & (np.arange(n) < 15000), 25.0 * base, 0.0)
    four = np.where((np.arange(n) >= 12000) & (np.arange(n) < 16000), 25.0 * base, 0.0)
    assert _lc(three) == ""
    assert "4 consecutive blocks from t = 6.00 s" in _lc(four)
    # A sine of amplitude just below 2 × 10 µm is nowhere above the threshold; just above is.
    t = np.arange(n) * DT
    assert _lc(19.9 * np.sin(2 * np.pi * 10 * t)) == ""
    assert _lc(20.1 * np.sin(2 * np.pi * 10 * t)) != ""


def test_oscillation_amplitude_of_a_sine_is_its_amplitude():
    t = np.arange(20000) * DT
    e = 4.0 * np.sin(2 * np.pi * 10 * t) + 1.0  # 5 periods per 0.5 s block, offset removed
    starts, amp = oscillation_amplitudes(t, e, steady_state_mask(t, 5.0), 0.5)
    assert starts == pytest.approx(5.0 + 0.5 * np.arange(10), abs=1e-9)
    assert amp == pytest.approx(np.full(10, 4.0), rel=1e-9)
    # A window shorter than one block has no block: never a limit cycle.
    assert oscillation_amplitudes(t[:500], e[:500], np.ones(500, bool), 0.5)[1].size == 0
    with pytest.raises(ValueError, match="^min_blocks"):
        limit_cycle_reason(t, e, np.ones(t.size, bool), 10.0, min_blocks=0)
