"""ZPETC feedforward (workbench.controllers.zpetc): against a direct frequency-domain inverse,
zero phase for non-minimum-phase zeros, per-step = whole-sequence, and closed loops on a model
plant within the command limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.base import CommandLimits
from workbench.controllers.ilc import frequency_response
from workbench.controllers.pi import PIParams
from workbench.controllers.zpetc import (
    ZPETCFeedbackParams,
    ZPETCFeedforward,
    ZPETCFeedforwardPI,
    ZPETCInverseLoopPI,
    ZPETCParams,
    ZPETCStepper,
    zpetc_filter,
    zpetc_sequence,
)
from workbench.hysteresis.pi_model import PIModel
from workbench.ident.arx import ARXModel
from workbench.rigs.model_rig import ModelRig
from workbench.signals import Signal
from workbench.trials import run_trial

DT = 0.0005
LAG = ARXModel(a=(-0.959,), b=(0.041 * 1.2,))  # 11.9 ms driver lag, 1.2 um/V
NMP = ARXModel(a=(-1.5, 0.56), b=(-0.2, 0.26))  # zero at z = 1.3 (non-minimum phase)


class ARXStepper:
    """An ARX model (Eq. 3.1) as a per-sample plant: step(u(k)) returns y(k+1)."""

    def __init__(self, model: ARXModel) -> None:
        self.a = np.asarray(model.a)
        self.b = np.concatenate([np.zeros(model.nk - 1), model.b])
        self.reset()

    def reset(self) -> None:
        self.y = np.zeros(self.a.size)
        self.u = np.zeros(self.b.size)

    def step(self, u: float) -> float:
        self.u = np.roll(self.u, 1)
        self.u[0] = u
        y = -self.a @ self.y + self.b @ self.u
        self.y = np.roll(self.y, 1)
        if self.y.size:
            self.y[0] = y
        return float(y)


def _periodic(n_per: int, periods: int, harmonics=(1, 3, 7)) -> np.ndarray:
    k = np.arange(n_per * periods)
    return sum(np.sin(2 * np.pi * h * k / n_per + h) for h in harmonics)


def test_minimum_phase_zpetc_is_the_exact_inverse_in_the_frequency_domain():
    """Independent computation: U = FFT(y_d) / G(e^{jω}) over one period of a periodic y_d."""
    n_per = 400
    yd = _periodic(n_per, 6)
    u = zpetc_sequence(zpetc_filter(LAG), yd)
    one = yd[:n_per]
    w = 2 * np.pi * np.fft.rfftfreq(n_per)
    u_fft = np.fft.irfft(np.fft.rfft(one) / frequency_response(LAG, w), n_per)
    steady = u[3 * n_per : 4 * n_per]  # periodic steady state, away from both ends
    np.testing.assert_allclose(steady, u_fft, atol=1e-9 * np.max(np.abs(u_fft)))


def test_nonminimum_phase_zpetc_has_zero_phase_and_unit_dc_gain():
    f = zpetc_filter(NMP)
    assert f.preview == 2  # d = 1 plus one uncancelled zero
    w = np.linspace(0.0, np.pi * 0.99, 50)
    loop = frequency_response(NMP, w) * f.frequency_response(w)
    np.testing.assert_allclose(loop.imag, 0.0, atol=1e-12)
    assert loop.real[0] == pytest.approx(1.0)
    # time domain: the model driven by the ZPETC of a sine gives a sine with no phase lag
    n_per = 400
    yd = _periodic(n_per, 5, harmonics=(2,))
    plant = ARXStepper(NMP)
    u = zpetc_sequence(f, yd)
    y = np.array([0.0] + [plant.step(v) for v in u[:-1]])
    s = slice(3 * n_per, 4 * n_per)
    gain = np.dot(y[s], yd[s]) / np.dot(yd[s], yd[s])
    resid = y[s] - gain * yd[s]
    assert np.max(np.abs(resid)) < 1e-9
    w0 = np.array([2 * np.pi * 2 / n_per])
    expected = (frequency_response(NMP, w0) * f.frequency_response(w0)).real[0]
    assert gain == pytest.approx(expected, rel=1e-6)
    assert expected > 1.0  # ZPETC's known high-frequency gain error, |B_u|^2 / B_u(1)^2


@settings(max_examples=30, deadline=None)
@given(
    pole=st.floats(0.0, 0.98),
    zero=st.floats(-2.0, 2.0).filter(lambda z: abs(abs(z) - 1.0) > 0.05),
    seed=st.integers(0, 1000),
)
def test_stepper_equals_whole_sequence_and_inverts_the_model(pole, zero, seed):
    model = ARXModel(a=(-pole,), b=(1.0, -zero))
    f = zpetc_filter(model)
    x = np.cumsum(np.random.default_rng(seed).standard_normal(300)) * 0.1
    u = zpetc_sequence(f, x)
    ff = ZPETCFeedforward(ZPETCParams(dynamics=model, limits=CommandLimits(-1e9, 1e9)))
    xp = np.concatenate([x, np.full(ff.preview, x[-1])])
    stepped = [ff.step(0.0, xp[k : k + ff.preview + 1], k) for k in range(x.size)]
    np.testing.assert_allclose(stepped, u, rtol=1e-12, atol=1e-12)
    if abs(zero) < 1.0:  # minimum phase: the model reproduces x exactly (one-sample delay)
        plant = ARXStepper(model)
        plant.y[:] = x[0]  # the steady state the filter starts from (x(0) held before)
        plant.u[:] = x[0] * (1.0 - pole) / (1.0 - zero)
        y = [plant.step(v) for v in u[:-1]]  # y(1) .. y(n-1)
        np.testing.assert_allclose(y, x[1:], atol=1e-8 * (1 + np.max(np.abs(x))))


def _sine_reference(f_hz: float, seconds: float, amp: float = 10.0) -> Signal:
    t = np.arange(int(round(seconds / DT))) * DT
    return Signal("yd", t, amp * np.sin(2 * np.pi * f_hz * t), "um", label="test")


def test_zpetc_with_pi_tracks_a_model_plant_and_keeps_the_limits():
    rig = ModelRig(ARXStepper(LAG), DT)
    ctrl = ZPETCFeedforwardPI(ZPETCFeedbackParams(ZPETCParams(dynamics=LAG)))
    res = run_trial(rig, ctrl, _sine_reference(30.0, 1.0))
    assert res.ok
    e = np.abs(res.trace["e_um"].to_numpy())
    assert np.max(e) < 1e-9  # exact model, no noise: the feedforward does everything
    # with a hysteresis model in front and narrow limits the command still stays inside
    pim = PIModel(thresholds=[0.0, 2.0, 5.0], weights=[0.2, 0.1, 0.05], A=0.85)
    lim = CommandLimits(-5.0, 5.0)
    ctrl = ZPETCFeedforwardPI(
        ZPETCFeedbackParams(ZPETCParams(dynamics=LAG, hysteresis=pim, limits=lim))
    )
    res = run_trial(rig, ctrl, _sine_reference(30.0, 0.3), stop_on_saturation_s=10.0)
    u = res.trace["u_V"].to_numpy()
    assert np.all((u >= -5.0) & (u <= 5.0)) and np.any(np.abs(u) == 5.0)


def test_bad_models_are_refused_in_one_line():
    with pytest.raises(ValueError, match="model: numerator"):
        zpetc_filter(ARXModel(a=(-0.5,), b=(0.0, 0.0)))
    with pytest.raises(ValueError, match="model: a zero at z = 1"):
        zpetc_filter(ARXModel(a=(-0.5,), b=(1.0, -1.0)))
    ff = ZPETCFeedforward(ZPETCParams(dynamics=NMP))
    with pytest.raises(ValueError, match="yd_preview_um: needs 3 samples"):
        ff.step(0.0, np.zeros(2), 0)


def test_zpetc_with_ampc_leaves_an_exact_feedforward_alone_and_keeps_the_limits():
    from workbench.controllers.zpetc import ZPETCFeedforwardAMPC

    rig = ModelRig(ARXStepper(LAG), DT)
    res = run_trial(
        rig,
        ZPETCFeedforwardAMPC(ZPETCFeedbackParams(ZPETCParams(dynamics=LAG))),
        _sine_reference(10, 0.5),
    )
    assert res.ok
    assert np.max(np.abs(res.trace["e_um"].to_numpy())) < 1e-6  # no deviation to regulate
    lim = CommandLimits(-5.0, 5.0)
    ctrl = ZPETCFeedforwardAMPC(ZPETCFeedbackParams(ZPETCParams(dynamics=LAG, limits=lim)))
    res = run_trial(rig, ctrl, _sine_reference(30.0, 0.3), stop_on_saturation_s=10.0)
    u = res.trace["u_V"].to_numpy()
    assert np.all((u >= -5.0) & (u <= 5.0)) and np.any(np.abs(u) == 5.0)


# ------------------------------------------------------- the PI through the inverse PI model
def _inverse_loop(kp: float, ki: float, hysteresis: PIModel, limits=None) -> ZPETCInverseLoopPI:
    lim = limits if limits is not None else CommandLimits()
    ff = ZPETCParams(dynamics=LAG, hysteresis=hysteresis, limits=lim)
    return ZPETCInverseLoopPI(ZPETCFeedbackParams(ff, PIParams(kp=kp, ki=ki, limits=lim)))


def test_inverse_loop_is_the_zpetc_plus_pi_correction_through_a_linear_inverse():
    # A PI model with its one operator at weight 0 is y = A u; its inverse is u = w / A.
    # Then u(k) = (ZPETC{G_n}[y_d](k) + K_p e(k) + K_i T_s Σ e) / A, computed here on whole
    # sequences (zpetc_sequence, cumsum) for recorded measurements: no saturation.
    lin = PIModel([1.0], [0.0], 1.25)
    ctrl = _inverse_loop(0.3, 600.0, lin)
    n = 400
    t = np.arange(n) * DT
    yd = 3.0 * np.sin(2 * np.pi * 5 * t) + 1.0
    y = yd + np.random.default_rng(4).normal(0.0, 0.05, n)
    p = ctrl.preview
    pad = np.concatenate([yd, np.full(p, yd[-1])])
    u = np.array([ctrl.step(y[k], pad[k : k + p + 1], k) for k in range(n)])
    e = yd - y
    wd = zpetc_sequence(zpetc_filter(LAG, unit_dc_gain=True), yd, future="hold")
    expected = (wd + 0.3 * e + 600.0 * DT * np.cumsum(e)) / 1.25
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)
    assert ctrl.diagnostics["correction_um"] == pytest.approx(0.3 * e[-1] + 0.3 * np.sum(e))


def test_inverse_loop_keeps_the_limits_and_holds_the_sum_when_saturated():
    lim = CommandLimits(-5.0, 5.0)
    ctrl = _inverse_loop(0.3, 600.0, PIModel.table_2_1(), lim)
    window = np.full(ctrl.preview + 1, 40.0)
    u = [ctrl.step(0.0, window, k) for k in range(300)]
    assert max(u) == 5.0 and min(u) >= -5.0
    s = ctrl.diagnostics["sum_e_um"]
    ctrl.step(0.0, window, 300)
    assert ctrl.diagnostics["sum_e_um"] == s and ctrl.diagnostics["integration_held"] == 1.0
    assert ctrl.step(100.0, np.full(ctrl.preview + 1, -40.0), 301) == -5.0


def test_inverse_loop_gains_have_a_gain_margin_of_two_at_unit_gain():
    from workbench.controllers.ff_feedback import gain_margin, inverse_loop_pi_params

    pi = inverse_loop_pi_params("gain_margin", LAG, {}, CommandLimits())
    assert gain_margin(pi, LAG, 1.0) == pytest.approx(2.0, rel=1e-6)
    assert pi.ki / pi.kp == pytest.approx(PIParams().ki / PIParams().kp)
    assert inverse_loop_pi_params("gain_margin", LAG, {"kp": 0.2}, CommandLimits()).kp == 0.2
    with pytest.raises(ValueError, match="^feedback_gains: 'thesis' has no meaning"):
        inverse_loop_pi_params("thesis", LAG, {}, CommandLimits())
    with pytest.raises(ValueError, match="^feedforward: needs a hysteresis model"):
        ZPETCInverseLoopPI(ZPETCFeedbackParams(ZPETCParams(dynamics=LAG), pi))


def test_the_single_trial_controller_beats_the_thesis_best_at_every_reference_on_the_default_rig():
    """Issue 13's must-show: ``zpetc_inv_pi`` with its defaults (MIGO gains, M_s chosen on the
    slow rig), on models identified on the default rig as the pipeline identifies them, one
    10 s trial per reference, max steady-state error (t >= 5 s) below Table 6.1's best row
    (MRAC) at every reference; the command stays within the limits."""
    import tomllib
    from pathlib import Path

    from workbench.campaign.variants import BuildContext, Knobs, build_controller
    from workbench.learning import identify_lag
    from workbench.reference.catalogue import VARIANTS, table_6_1_thesis
    from workbench.rigs.acquire import acquire
    from workbench.rigs.sim import SimulatedBench, params_from_toml
    from workbench.signals import pi_identification_excitation
    from workbench.signals import reference as make_reference
    from workbench.stages.identify import _pi_outputs
    from workbench.stages.invert import pi_model_from_frame
    from workbench.trials import command_limits

    root = Path(__file__).resolve().parents[1]
    params = tomllib.loads((root / "pipelines/thesis.toml").read_text())["stages"]["identify"]
    rig = SimulatedBench(params_from_toml(root / "hw/pft1110-sim.toml"))
    pi_run, _ = acquire(rig, pi_identification_excitation())
    models = {
        "pi_model": pi_model_from_frame(_pi_outputs(pi_run, params["params"])["pi_model"]),
        "lag_model": identify_lag(rig),
    }
    lim = command_limits(rig)
    best = table_6_1_thesis().min()
    for name in ("yd1", "yd2", "yd3", "yd4"):
        ctx = BuildContext(VARIANTS["zpetc_inv_pi"], name, lim, models, {}, Knobs("identified"))
        tr = run_trial(rig, build_controller(ctx), make_reference(name, rig.dt_s)).trace
        e = tr["e_um"].to_numpy()[tr["t_s"].to_numpy() >= 5.0]
        assert 100.0 * np.max(np.abs(e)) / 10.0 <= best[name], name
        u = tr["u_V"].to_numpy()
        assert lim.u_min_V <= u.min() and u.max() <= lim.u_max_V


@pytest.mark.parametrize("future", ["hold", "zero"])
def test_the_compiled_sequence_is_bitwise_the_stepper(future):
    # zpetc_sequence runs the stepper's kernel in one compiled loop (the learning stage's
    # ILC filters a whole trial per iteration): the same outputs, bit for bit.
    for model in (LAG, NMP):
        f = zpetc_filter(model)
        x = np.cumsum(np.random.default_rng(7).standard_normal(500)) * 0.1
        tail = x[-1] if future == "hold" else 0.0
        xp = np.concatenate([x, np.full(f.preview, tail)])
        stepper = ZPETCStepper(f)
        stepped = np.array([stepper.step(xp[k : k + f.preview + 1]) for k in range(x.size)])
        assert zpetc_sequence(f, x, future=future).tobytes() == stepped.tobytes()
