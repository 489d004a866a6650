"""Repetitive control (workbench.controllers.repetitive): periods from the catalogue, refusals,
the predicted period-to-period contraction on a model plant, and a run on the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest
from lag_plant import LagStepper

from workbench.controllers.repetitive import (
    MAX_PERIOD_SAMPLES,
    RepetitiveController,
    RepetitiveParams,
    for_reference,
    period_samples,
)
from workbench.controllers.zpetc import ZPETCParams
from workbench.ident.arx import ARXModel
from workbench.learning import identify_lag
from workbench.rigs.model_rig import ModelRig
from workbench.rigs.sim import SimulatedBench
from workbench.signals import Signal, reference
from workbench.trials import run_trial

DT = 0.0005
PLANT = ARXModel(a=(-0.959,), b=(0.041 * 1.2,))


def test_periods_come_from_the_catalogue():
    assert period_samples(1.0, DT) == 2000
    assert for_reference("yd4", ZPETCParams()).n == 4000  # y_d4: 2 s
    assert for_reference("yd3", ZPETCParams()).n == 200  # 3 x (1/30 s)


@pytest.mark.parametrize(
    ("period", "match"),
    [
        (None, "period_s: the reference has no period"),
        (float("nan"), "period_s: the reference has no period"),
        (-1.0, "period_s: must be > 0"),
        ((MAX_PERIOD_SAMPLES + 2) * DT, "exceeds the memory limit"),
        (np.pi / 100, "no whole number"),
    ],
)
def test_a_reference_without_a_usable_period_is_refused_in_one_line(period, match):
    with pytest.raises(ValueError, match=match) as info:
        RepetitiveController(RepetitiveParams(period))
    assert "\n" not in str(info.value)


def test_period_to_period_contraction_matches_the_theory():
    """Base = ZPETC of a model whose gain is 30 % high: T = 1/1.3 at every frequency, so with
    γ = 1 and Q ≈ 1 at 20 Hz the error shrinks by |1 - Q T| per period."""
    wrong = ARXModel(a=PLANT.a, b=(PLANT.b[0] * 1.3,))
    ctrl = RepetitiveController(
        RepetitiveParams(0.05, ZPETCParams(dynamics=wrong), learn_after_s=0.0)
    )
    t = np.arange(1000) * DT
    ref = Signal("yd", t, 10 * np.sin(2 * np.pi * 20 * t), "um")
    res = run_trial(ModelRig(LagStepper.of(PLANT), DT), ctrl, ref)
    e = res.trace["e_um"].to_numpy().reshape(-1, 100)  # one row per period
    w = 2 * np.pi * 20 * DT
    amp = np.abs(e @ np.exp(-1j * w * np.arange(100)))  # the 20 Hz component per period
    predicted = abs(1 - np.cos(w / 2) ** 2 / 1.3)  # |1 - γ Q(ω) T(ω)|
    # (the last period is left out: there the preview reads past the end of the reference)
    np.testing.assert_allclose(amp[1:-1] / amp[:-2], predicted, rtol=2e-3)


def test_repetitive_control_learns_within_one_trial_on_the_fast_rig():
    rig = SimulatedBench.from_toml("hw/pft1110-fast.toml")
    lag = identify_lag(rig)
    ctrl = for_reference("yd2", ZPETCParams(dynamics=lag))
    res = run_trial(rig, ctrl, reference("yd2", DT, duration_s=1.0))
    assert res.ok
    e = np.abs(res.trace["e_um"].to_numpy()).reshape(-1, 200)
    first, last = e[0].max(), e[-1].max()
    assert last < 0.1 * first
    u = res.trace["u_V"].to_numpy()
    assert np.all((u >= -30.0) & (u <= 120.0))


def test_inverse_loop_base_learns_within_one_trial_on_the_default_rig():
    # The variant's base: the PI through the inverse (gain margin 2 with the rig's own lag).
    # On the derived default rig, with Table 2.1's inverse (far from the rig's hysteresis),
    # the error of the last 0.1 s period falls below a tenth of the first's and the command
    # stays within the limits.
    from workbench.controllers.base import CommandLimits
    from workbench.controllers.ff_feedback import inverse_loop_pi_params
    from workbench.hysteresis.pi_model import PIModel

    rig = SimulatedBench.from_toml()
    lag = identify_lag(rig)
    base = ZPETCParams(dynamics=lag, hysteresis=PIModel.table_2_1())
    pi = inverse_loop_pi_params("gain_margin", lag, {}, CommandLimits())
    ctrl = for_reference("yd2", base, base_feedback=pi)
    assert type(ctrl.base).__name__ == "ZPETCInverseLoopPI"
    res = run_trial(rig, ctrl, reference("yd2", DT, duration_s=1.0))
    assert res.ok and ctrl.status[0] == "ok"
    e = np.abs(res.trace["e_um"].to_numpy()).reshape(-1, 200)
    assert e[-1].max() < 0.1 * e[0].max()
    u = res.trace["u_V"].to_numpy()
    assert np.all((u >= -30.0) & (u <= 120.0))


def test_the_variant_builds_the_inverse_loop_base_by_default():
    from workbench.campaign.variants import BuildContext, build_controller, stand_in_models
    from workbench.controllers.base import CommandLimits
    from workbench.controllers.zpetc import ZPETCFeedforward, ZPETCInverseLoopPI
    from workbench.reference.catalogue import VARIANTS

    v, models = VARIANTS["repetitive"], stand_in_models()
    needed = {n: models[n] for n in v.needs}

    def build(options):
        return build_controller(BuildContext(v, "yd1", CommandLimits(), needed, options))

    assert isinstance(build({}).base, ZPETCInverseLoopPI)
    assert isinstance(build({"base": "open_loop"}).base, ZPETCFeedforward)
    with pytest.raises(ValueError, match="^base: must be one of"):
        build({"base": "pid"})


@pytest.mark.parametrize(("gain", "status"), [(1.0, "ok"), (0.001, "stalled")])
def test_fused_kernel_is_bitwise_the_step_loop_and_keeps_the_stall_record(gain, status):
    # Ten 0.1 s periods of y_d2 on the default rig, inverse-loop base: the compiled step
    # (workbench.fused_loop, no replay pass) gives the step loop's trace bit for bit, and the
    # stall record it leaves gives the same status (gamma = 0.001 barely learns: "stalled").
    from workbench.controllers.base import CommandLimits
    from workbench.controllers.ff_feedback import inverse_loop_pi_params
    from workbench.hysteresis.pi_model import PIModel

    lag = ARXModel(a=(-0.0275,), b=(0.631,))  # the default rig's identified lag (rounded)
    base = ZPETCParams(dynamics=lag, hysteresis=PIModel.table_2_1())
    pi = inverse_loop_pi_params("gain_margin", lag, {}, CommandLimits())
    sig = reference("yd2", DT, duration_s=1.0)
    runs = []
    for fused in (False, True):
        ctrl = for_reference("yd2", base, base_feedback=pi, gain=gain)
        res = run_trial(SimulatedBench.from_toml(), ctrl, sig, fused=fused, timing=False)
        runs.append((res, ctrl.status))
    (step, step_status), (fast, fast_status) = runs
    assert step_status == fast_status and step_status[0] == status
    assert (fast.trace["compute_ns"] < 0).all()  # the fused loop ran (it times no step)
    for col in step.trace.columns.drop("compute_ns"):
        assert step.trace[col].to_numpy().tobytes() == fast.trace[col].to_numpy().tobytes(), col


def test_the_open_loop_base_has_no_compiled_step():
    ctrl = for_reference("yd1", ZPETCParams(dynamics=PLANT))
    assert ctrl.fused_kernel is None
