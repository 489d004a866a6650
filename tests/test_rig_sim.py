"""Simulated PFT-1110 bench (thesis §1.6, Tables 1.1-1.2): physics, calibration, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from workbench.rigs import truth as T
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import (
    DEFAULT_RIG_FILE,
    BenchParams,
    SimulatedBench,
    loop_width_percent,
    params_from_toml,
    stroke_um,
)
from workbench.signals import pi_identification_excitation

#: Only the mechanics: ideal driver, no hysteresis/creep/envelope, sensor and ADC bypassed.
MECH_ONLY = dict(
    driver_R_ohm=0.0,
    a0_um_per_V=1.0,
    weights_um_per_V=tuple(0.0 for _ in BenchParams().thresholds_V),
    envelope_xsat_um=0.0,
    creep_gains=(),
    creep_tau_s=(),
    sensor_bandwidth_Hz=math.inf,
    sensor_noise_um=0.0,
    adc_lsb_um=0.0,
    dac_bits=0,
)


def test_rig_file_matches_defaults_and_documents_every_parameter():
    assert params_from_toml(DEFAULT_RIG_FILE) == BenchParams()
    import tomllib

    data = tomllib.loads(DEFAULT_RIG_FILE.read_text())
    n = 0
    for table in data.values():
        for entry in table.values():
            assert set(entry) == {"value", "unit", "source"}
            assert entry["source"].strip() and entry["unit"].strip()
            n += 1
    n_fields = len(dataclasses.fields(BenchParams)) - 1 + 5  # limits has 5 fields
    assert n == n_fields


def test_is_a_rig():
    assert isinstance(SimulatedBench(), Rig)


def test_step_response_matches_analytic_second_order():
    """Sub-step integrator vs the analytic underdamped step response (exact ZOH)."""
    fn, zeta = 5000.0, 0.05
    p = BenchParams(dt_s=1e-5, max_substep_s=1e-5, resonance_Hz=fn, damping_ratio=zeta, **MECH_ONLY)
    bench = SimulatedBench(p)
    assert bench.reset() == 0.0
    n = 400
    y, _ = bench.simulate(np.full(n, 2.0))  # 2 V step -> 2 µm static (a0 = 1 µm/V)
    t = (np.arange(n) + 1) * 1e-5
    expect = 2.0 * T.analytic_step(t, fn, zeta)
    np.testing.assert_allclose(y, expect, rtol=0, atol=1e-9)
    # sub-steps inside a 0.5 ms period give the same samples as the analytic response
    p2 = p.replace(dt_s=5e-4, max_substep_s=2e-5)
    b2 = SimulatedBench(p2)
    b2.reset()
    y2, _ = b2.simulate(np.full(20, 2.0))
    t2 = (np.arange(20) + 1) * 5e-4
    np.testing.assert_allclose(y2, 2.0 * T.analytic_step(t2, fn, zeta), rtol=0, atol=1e-9)


def test_frequency_sweep_peaks_at_the_resonance():
    """Amplitude response of the stage peaks at f_n sqrt(1 - 2 zeta^2) (Table 1.1: 5 kHz)."""
    fn, zeta, dt = 5000.0, 0.05, 1e-6
    p = BenchParams(dt_s=dt, max_substep_s=dt, resonance_Hz=fn, damping_ratio=zeta, **MECH_ONLY)
    freqs = np.arange(4000.0, 6001.0, 100.0)
    gains = []
    for f in freqs:
        b = SimulatedBench(p)
        b.reset()
        n = int(round(0.01 / dt))
        t = np.arange(n) * dt
        y, _ = b.simulate(np.sin(2 * np.pi * f * t))
        tail = y[n // 2 :]  # after the transient (decay time 1/(zeta w) = 0.6 ms)
        gains.append(0.5 * (tail.max() - tail.min()))
    f_peak = freqs[int(np.argmax(gains))]
    assert abs(f_peak - fn * math.sqrt(1 - 2 * zeta**2)) <= 100.0
    assert max(gains) == pytest.approx(1 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=0.03)


def test_driver_rc_lag_time_constant():
    """Ideal stage and sensor: a small step follows 1 - exp(-t / RC) (R_out x 10.8 µF)."""
    p = BenchParams(**{**MECH_ONLY, "driver_R_ohm": 1100.0}, resonance_Hz=math.inf)
    b = SimulatedBench(p)
    b.reset()
    y, _ = b.simulate(np.full(200, 1.0))
    tau = 1100.0 * 10.8e-6
    t = (np.arange(200) + 1) * p.dt_s
    np.testing.assert_allclose(y, 1.0 - np.exp(-t / tau), rtol=0, atol=1e-12)


def test_calibration_hysteresis_width_gain_and_stroke():
    """Table 1.1: hysteresis 15 +/- 3 %, stroke >= 83 µm; ~1.2 µm/V over ±22 V (Table 2.1)."""
    sig = pi_identification_excitation()
    b = SimulatedBench(BenchParams(dt_s=sig.dt_s))
    b.reset(0)
    y, rec = b.simulate(sig.values)
    width, gain = loop_width_percent(sig.values, y, sig.dt_s)
    assert 12.0 <= width <= 18.0
    assert 1.1 <= gain <= 1.3
    assert not rec.clipped.any()
    assert stroke_um() >= 83.0  # quasi-static 0 -> 150 V from the virgin state


def test_truth_loop_is_asymmetric_unlike_a_classical_pi():
    """A classical PI loop is point-symmetric about its centre; the truth's is not."""
    sig = pi_identification_excitation()
    b = SimulatedBench(BenchParams(dt_s=sig.dt_s, driver_R_ohm=0.0, creep_gains=(), creep_tau_s=()))
    b.reset(0)
    y, _ = b.simulate(sig.values)
    i0, i1 = 1000, 2000
    uu, yy = sig.values[i0 : i1 + 1], y[i0 : i1 + 1]
    im = int(np.argmax(uu))
    c_u, c_y = 0.5 * (uu.max() + uu.min()), 0.5 * (yy.max() + yy.min())
    ua, ya = uu[: im + 1], yy[: im + 1]
    ud, yd = uu[im:][::-1], yy[im:][::-1]
    g = np.linspace(-15, 15, 61)
    asc = np.interp(c_u + g, ua, ya) - c_y
    dsc_mirror = -(np.interp(c_u - g, ud, yd) - c_y)
    assert np.max(np.abs(asc - dsc_mirror)) > 0.5  # µm; a classical PI gives ~0


def test_per_step_and_whole_sequence_agree_bitwise():
    rng = np.random.default_rng(3)
    u = np.concatenate([rng.uniform(-40, 130, 300), 20 * np.sin(np.arange(700) * 0.02)])
    for p in (
        BenchParams(),
        BenchParams(limits=dataclasses.replace(BenchParams().limits, slew_V_per_s=2e4)),
    ):
        a = SimulatedBench(p)
        a.reset(11)
        ya, rec = a.simulate(u)
        b = SimulatedBench(p)
        b.reset(11)
        yb = np.array([b.step(x) for x in u])
        vb = []
        cb = []
        b.reset(11)
        for x in u:
            b.step(x)
            vb.append(b.last_step.v_abs_V)
            cb.append(b.last_step.clipped)
        assert ya.tobytes() == yb.tobytes()
        assert rec.v_abs_V.tobytes() == np.array(vb).tobytes()
        assert np.array_equal(rec.clipped, cb)
        assert a.state.tobytes() == b.state.tobytes()
    # mixing forms mid-run changes nothing either
    c = SimulatedBench()
    c.reset(11)
    yc = [c.step(x) for x in u[:123]]
    yc2, _ = c.simulate(u[123:])
    d = SimulatedBench()
    d.reset(11)
    yd, _ = d.simulate(u)
    assert np.concatenate([yc, yc2]).tobytes() == yd.tobytes()


def _one_pass_reference(
    bench: SimulatedBench, u: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The truth model as the module docstring states it, in plain Python: per period the
    DAQ output, then per sub-step a-e in one pass (every play operator evaluated every
    sub-step), then the ADC; returns the readings and the final state vector. The compiled
    kernel's three passes must give the same bits."""
    p, thr, wts, ck, ce = bench.params.kernel_arrays()
    st = bench.state
    n_c = ck.shape[0]
    base = T.N_FIXED + n_c
    out = []
    for uk, nk in zip(u, noise, strict=True):
        v, _ = T.limit_drive.py_func(
            float(uk), st[T.S_VDAC], p[T.P_OFFSET], p[T.P_VMIN], p[T.P_VMAX], p[T.P_MAXDV],
            p[T.P_DACLSB],
        )  # fmt: skip
        st[T.S_VDAC] = v
        vp, x, xd, s = st[T.S_VP], st[T.S_X], st[T.S_XD], st[T.S_S]
        for _ in range(int(p[T.P_NSUB])):
            vp = v + (vp - v) * p[T.P_EDRV]
            z = p[T.P_A0] * vp
            for i in range(thr.shape[0]):
                w = max(vp - thr[i], min(vp + thr[i], st[base + i]))  # Eq. (1.8)
                st[base + i] = w
                z += wts[i] * w
            c = 0.0
            for j in range(n_c):
                target = ck[j] * z
                st[T.N_FIXED + j] = target + (st[T.N_FIXED + j] - target) * ce[j]
                c += st[T.N_FIXED + j]
            xs = p[T.P_XSAT]
            xh = xs * math.tanh((z + c) / xs) if xs > 0.0 else z + c
            x, xd = (
                p[T.P_M00] * x + p[T.P_M01] * xd + p[T.P_G0] * xh,
                p[T.P_M10] * x + p[T.P_M11] * xd + p[T.P_G1] * xh,
            )
            s = x + (s - x) * p[T.P_ES]
        st[T.S_VP], st[T.S_X], st[T.S_XD], st[T.S_S], st[T.S_XH] = vp, x, xd, s, xh
        r = s + p[T.P_NOISE] * nk
        q = p[T.P_ADCLSB]
        if q > 0.0:
            r = math.floor(r / q + 0.5) * q
        out.append(r - st[T.S_ZERO])
    return np.array(out), st


@pytest.mark.parametrize(
    "changes",
    [{}, {"driver_R_ohm": 0.0}, {"creep_gains": (), "creep_tau_s": ()}, {"envelope_xsat_um": 0.0},
     {"rest_state": "virgin", "driver_R_ohm": 12.0}],
)  # fmt: skip
def test_kernel_is_bitwise_the_one_pass_truth_model(changes):
    """The kernel's three passes and its skipping of unchanged play operators change no bit."""
    rng = np.random.default_rng(7)
    u = np.concatenate(
        [rng.uniform(-40, 130, 60), np.repeat(rng.uniform(-20, 60, 8), 10), np.zeros(30),
         25 * np.sin(np.arange(120) * 0.05)]
    )  # fmt: skip
    bench = SimulatedBench(BenchParams().replace(**changes))
    bench.reset(4)
    ref = SimulatedBench(BenchParams().replace(**changes))
    ref.reset(4)
    noise = np.random.default_rng(4).standard_normal(u.shape[0] + 1)[1:]  # after reset's draw
    y, _ = bench.simulate(u)
    y_ref, state_ref = _one_pass_reference(ref, u, noise)
    assert y.tobytes() == y_ref.tobytes()
    assert bench.state.tobytes() == state_ref.tobytes()  # every sub-step value, not only the ADC


def test_determinism_same_seed_same_bytes_different_seed_different_noise():
    u = 10 * np.sin(np.arange(2000) * 0.01)
    runs = []
    for seed in (5, 5, 6):
        b = SimulatedBench()
        b.reset(seed)
        runs.append(b.simulate(u)[0])
    assert runs[0].tobytes() == runs[1].tobytes()
    diff = runs[0] - runs[2]
    assert np.any(diff != 0)
    # the difference is sensor noise + quantisation only: a few nm, nothing systematic
    assert np.max(np.abs(diff)) < 0.02
    assert abs(np.mean(diff)) < 1e-3


def test_noise_and_quantisation_levels():
    """ADC step 2 nm (Table 1.2 resolution); noise 1 nm RMS at rest."""
    b = SimulatedBench()
    b.reset(0)
    y, _ = b.simulate(np.zeros(20000))
    steps = np.unique(np.round(np.diff(np.unique(y)) / 0.002, 9))
    assert steps.min() == 1.0  # readings sit on the 2 nm grid
    assert 0.0008 < np.std(y[5000:]) < 0.0016  # 1 nm noise + 2 nm quantisation (0.58 nm)
    off = SimulatedBench(BenchParams(sensor_noise_um=0.0, adc_lsb_um=0.0))
    off.reset(0)
    assert np.all(off.simulate(np.zeros(100))[0] == 0.0)  # rest is exactly zero


def test_limits_clip_and_record():
    b = SimulatedBench()
    b.reset(0)
    u = np.array([0.0, 130.0, -45.0, 119.0, 120.0, 121.0, -30.0, -31.0])
    _, rec = b.simulate(u)
    assert rec.clipped.tolist() == [False, True, True, False, False, True, False, True]
    assert rec.v_abs_V.max() == 150.0 and rec.v_abs_V.min() == 0.0
    assert np.all((rec.v_abs_V >= 0) & (rec.v_abs_V <= 150))
    lsb = 150.0 / 65535
    np.testing.assert_allclose(rec.v_abs_V, np.clip(u + 30, 0, 150), atol=lsb / 2 + 1e-12)
    b.step(500.0)
    assert b.last_step.clipped and b.last_step.v_abs_V == 150.0 and b.last_step.u_cmd_V == 500.0


def test_slew_limit():
    lim = dataclasses.replace(BenchParams().limits, slew_V_per_s=10_000.0)  # 5 V per 0.5 ms
    b = SimulatedBench(BenchParams(limits=lim, dac_bits=0))
    b.reset(0)
    _, rec = b.simulate(np.array([20.0, 20.0, 20.0, 20.0, 20.0, -30.0]))
    np.testing.assert_allclose(rec.v_abs_V, [35, 40, 45, 50, 50, 45], atol=1e-12)
    assert rec.clipped.tolist() == [True, True, True, False, False, True]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_goes_safe_then_raises(bad):
    b = SimulatedBench()
    b.reset(0)
    b.step(50.0)
    assert b.last_step.v_abs_V > 79
    with pytest.raises(ValueError, match=r"^u_V: .*finite"):
        b.step(bad)
    assert b.last_step.safe and b.last_step.v_abs_V == 30.0
    assert b.state[T.S_VDAC] == 30.0
    with pytest.raises(ValueError, match=r"^u_V: .*index 2"):
        b.simulate([1.0, 2.0, bad])
    zero = SimulatedBench(
        BenchParams(limits=dataclasses.replace(BenchParams().limits, safe="zero"))
    )
    zero.reset(0)
    with pytest.raises(ValueError):
        zero.step(bad)
    assert zero.last_step.v_abs_V == 0.0


def test_bad_parameters_name_the_argument():
    with pytest.raises(ValueError, match="^weights_um_per_V"):
        BenchParams(weights_um_per_V=(1.0,))
    with pytest.raises(ValueError, match="^damping_ratio"):
        BenchParams(damping_ratio=1.5)
    with pytest.raises(ValueError, match="^v_min_V"):
        BenchParams(limits=dataclasses.replace(BenchParams().limits, v_min_V=200.0))
    with pytest.raises(ValueError, match="^seed"):
        SimulatedBench().reset(-1)


@pytest.mark.parametrize("bad", [0.0, -0.001, math.nan])
def test_loop_width_percent_checks_dt(bad):
    u = np.sin(np.linspace(0, 6, 3000))
    with pytest.raises(ValueError, match="^dt_s:"):
        loop_width_percent(u, u, bad)


def test_describe_is_json_ready():
    import json

    d = SimulatedBench().describe()
    s = json.dumps(d, allow_nan=False)
    assert "pft1110-sim" in s and d["limits"]["offset_V"] == 30.0 and d["dt_s"] == 0.0005
