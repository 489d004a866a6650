"""ILC laws (workbench.controllers.ilc): the predicted contraction on a model plant, the
zero-phase Q-filter against scipy's own response, robustness to a 30 % wrong lag model."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from lag_plant import LagStepper
from scipy.signal import butter, freqz

from workbench.controllers.ilc import InverseModelILC, PTypeILC, QFilter, contraction
from workbench.ident.arx import ARXModel
from workbench.learning import learn
from workbench.rigs.model_rig import ModelRig
from workbench.rigs.sim import SimulatedBench
from workbench.signals import Signal, reference

DT = 0.0005
PLANT = ARXModel(a=(-0.959,), b=(0.041 * 1.2,))  # 11.9 ms lag, 1.2 um/V (the slow driver)


def _ref(seconds: float = 0.5) -> Signal:
    t = np.arange(int(round(seconds / DT))) * DT
    return Signal("yd", t, 10 * np.sin(2 * np.pi * 10 * t) + 3 * np.sin(2 * np.pi * 70 * t), "um")


def _rms_ratios(history) -> np.ndarray:
    r = history["rms_error_um"].to_numpy()
    return r[1:] / r[:-1]


@pytest.mark.parametrize("gain_error", [0.7, 1.3])
def test_inverse_model_ilc_contracts_at_the_predicted_rate(gain_error):
    """Model gain off by a factor: G/Ĝ = 1/gain_error at every ω, so with Q = 1 the error
    contracts by exactly |1 - γ/gain_error| per iteration (Bristow et al. 2006, Eq. 18)."""
    model = ARXModel(a=PLANT.a, b=(PLANT.b[0] * gain_error,))
    law = InverseModelILC(model, gain=0.5, q=QFilter(cutoff_hz=None))
    w = np.linspace(0.01, np.pi, 64)
    predicted = contraction(law, PLANT, w)
    np.testing.assert_allclose(predicted, abs(1 - 0.5 / gain_error), rtol=1e-12)
    rig = ModelRig(LagStepper.of(PLANT), DT)
    res = learn(rig, _ref(), law, iterations=6, floor_um=1e-12, steady_start_s=0.0, gain_decay=1)
    np.testing.assert_allclose(_rms_ratios(res.history), predicted[0], rtol=1e-6)


def test_wrong_lag_contraction_is_bounded_by_the_worst_frequency():
    """30 % wrong lag (τ̂ = 1.3 τ): ρ(ω) varies with ω; the observed contraction of a
    two-tone error lies inside [min ρ, max ρ] and the law converges."""
    tau = -DT / np.log(0.959)
    a_hat = np.exp(-DT / (1.3 * tau))
    model = ARXModel(a=(-a_hat,), b=(1.2 * (1 - a_hat),))
    law = InverseModelILC(model, q=QFilter(cutoff_hz=None))
    rho = contraction(law, PLANT, np.linspace(1e-3, np.pi, 2000))
    assert rho.max() < 1.0
    rig = ModelRig(LagStepper.of(PLANT), DT)
    res = learn(rig, _ref(), law, iterations=8, floor_um=1e-12, steady_start_s=0.0, gain_decay=1)
    ratios = _rms_ratios(res.history)
    assert np.all(ratios <= rho.max() + 1e-6) and np.all(ratios >= rho.min() - 1e-6)
    assert res.status in ("running", "converged")


def test_p_type_on_a_static_gain_plant_contracts_by_one_minus_kp_b():
    plant = ARXModel(a=(0.0,), b=(1.2,))  # y(k+1) = 1.2 u(k)
    law = PTypeILC(kp_V_per_um=0.5, q=QFilter(cutoff_hz=None))
    rig = ModelRig(LagStepper.of(plant), DT)
    res = learn(rig, _ref(), law, iterations=5, floor_um=1e-12, steady_start_s=0.0, gain_decay=1)
    np.testing.assert_allclose(_rms_ratios(res.history), abs(1 - 0.5 * 1.2), rtol=1e-6)


def test_q_filter_is_zero_phase_with_the_squared_butterworth_gain():
    q = QFilter(cutoff_hz=200.0, order=4, dt_s=DT)
    b, a = butter(4, 200.0, fs=1 / DT)
    w, h = freqz(b, a, worN=np.linspace(0.01, 3.0, 40))
    np.testing.assert_allclose(q.gain(w), np.abs(h) ** 2, rtol=1e-10)
    k = np.arange(8000)
    f = 150.0
    x = np.sin(2 * np.pi * f * k * DT)
    y = q.apply(x)[2000:6000]
    g = q.gain(np.array([2 * np.pi * f * DT]))[0]
    np.testing.assert_allclose(y, g * x[2000:6000], atol=1e-6)  # no phase shift


@pytest.mark.parametrize("rig_file", ["hw/pft1110-sim.toml", "hw/pft1110-slow.toml"])
@pytest.mark.parametrize("tau_factor", [0.7, 1.3])
def test_thirty_percent_wrong_lag_on_the_simulated_rig_never_diverges(rig_file, tau_factor):
    """The default law (no Q) with a lag model 30 % off on the default and the slow simulated
    rigs: converges or stops with a stated status; no iteration's error exceeds the first."""
    rig = SimulatedBench.from_toml(rig_file)
    tau = rig.params.driver_tau_s * tau_factor
    a_hat = np.exp(-DT / tau)
    model = ARXModel(a=(-a_hat,), b=(1.2 * (1 - a_hat),))
    ref = reference("yd3", DT, duration_s=1.0)
    res = learn(rig, ref, InverseModelILC(model), iterations=6, floor_um=0.004, steady_start_s=0.5)
    pct = res.history["max_error_percent"].to_numpy()
    assert res.status in ("running", "converged", "stalled", "stopped") and res.reason
    assert np.all(pct <= pct[0])
    if res.status != "stopped":
        assert pct[-1] < 0.25 * pct[0]


def test_gains_outside_the_convergent_range_are_refused():
    with pytest.raises(ValueError, match="gain: must be in"):
        InverseModelILC(PLANT, gain=2.0)
    with pytest.raises(ValueError, match="model: must be an ARXModel"):
        InverseModelILC("lag")


def _bench_learning():
    """``benchmarks/bench_learning.py`` as a module (its ``--schedule-sweep`` experiment)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_learning.py"
    spec = importlib.util.spec_from_file_location("bench_learning", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up there
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


@pytest.mark.parametrize("gain_error", [0.7, 1.3])
def test_harmonic_schedule_scales_the_gain_and_never_diverges_on_a_model_plant(gain_error):
    """The swept (and rejected) schedule of the benchmark: with J = 2 the update from
    iteration j's error is scaled by s_j = 1, 1, 1/2, 1/3, 1/4, so with the model gain off by
    a factor (Q = 1, γ = 0.5) the error contracts by exactly |1 - γ s_j / gain_error| < 1."""
    model = ARXModel(a=PLANT.a, b=(PLANT.b[0] * gain_error,))
    law = InverseModelILC(model, gain=0.5, q=QFilter(cutoff_hz=None))
    sched = _bench_learning().HarmonicSchedule(law, decay_after=2)
    rig = ModelRig(LagStepper.of(PLANT), DT)
    res = learn(rig, _ref(), sched, iterations=6, floor_um=1e-12, steady_start_s=0.0, gain_decay=1)
    ratios = _rms_ratios(res.history)
    assert sched.updates == 5
    scales = np.array([1, 1, 1 / 2, 1 / 3, 1 / 4])
    np.testing.assert_allclose(ratios, np.abs(1 - 0.5 * scales / gain_error), rtol=1e-6)
    assert np.all(ratios < 1.0) and res.status in ("running", "converged")


@pytest.mark.parametrize("gain_error", [1.0, 0.5])
def test_constant_gain_learns_a_filtered_copy_of_past_noise(gain_error):
    """A new noise seed every iteration and a constant gain: with λ = γ G/Ĝ (flat here), the
    learned command carries λ Σ (1-λ)^i n_{j-1-i}, so the measured error's variance settles at
    σ² (1 + λ²/(1 - (1-λ)²)) = σ² · 2/(2 - λ): 1.43 σ² at λ = 0.6 and 2.5 σ² at λ = 1.2 (the
    default rig's incremental hysteresis gain makes λ reach 1.4; docs/learning.md)."""
    sigma = 0.01
    model = ARXModel(a=PLANT.a, b=(PLANT.b[0] * gain_error,))
    law = InverseModelILC(model, gain=0.6, q=QFilter(cutoff_hz=None))
    lam = 0.6 / gain_error
    rig = ModelRig(LagStepper.of(PLANT), DT, noise_rms_um=sigma)
    t = np.arange(1000) * DT
    ref = Signal("yd", t, np.sin(2 * np.pi * 10 * t), "um")  # starts at 0: e(0) is noise only
    res = learn(rig, ref, law, iterations=60, floor_um=1e-12, steady_start_s=0.0, gain_decay=1)
    var = np.mean(res.history["rms_error_um"].to_numpy()[15:] ** 2)
    assert var / sigma**2 == pytest.approx(2.0 / (2.0 - lam), rel=0.08)


@pytest.mark.parametrize("future", ["hold", "zero"])
def test_the_inverse_is_bitwise_the_zpetc_stepper(future):
    """``InverseModelILC.inverse`` (``zpetc_sequence``, one compiled loop) gives exactly what
    stepping :class:`ZPETCStepper` over the padded sequence gives, for a lag and for a model
    with a non-minimum-phase zero (two samples of preview)."""
    from workbench.controllers.zpetc import ZPETCStepper, zpetc_filter

    x = np.random.default_rng(5).standard_normal(3000)
    for model in (PLANT, ARXModel(a=(-1.5, 0.56), b=(-0.2, 0.26))):
        f = zpetc_filter(model)
        xp = np.concatenate([x, np.full(f.preview, x[-1] if future == "hold" else 0.0)])
        st = ZPETCStepper(f)
        stepped = np.array([st.step(xp[k : k + f.preview + 1]) for k in range(x.size)])
        law = InverseModelILC(model)
        np.testing.assert_array_equal(law.inverse(x, future=future), stepped)
