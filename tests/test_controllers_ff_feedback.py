"""Feedforward + PI feedback (thesis §6.3 future work; workbench.controllers.ff_feedback)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.controllers.base import CommandLimits
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.ff_feedback import FeedforwardFeedback, FeedforwardFeedbackParams
from workbench.controllers.pi import PIController, PIParams
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trial_metrics import trial_metrics
from workbench.trials import run_trial


def test_is_the_sum_of_its_parts():
    # With zero PI gains the command is the feedforward's, bit for bit; with the §3.4 gains
    # (and no saturation) it is the feedforward's plus the PI's on the same measurements.
    yd = reference("yd1", duration_s=1.0).values
    rng = np.random.default_rng(3)
    y = yd + rng.normal(0.0, 0.05, yd.size)
    ff = FeedforwardInversePI(FeedforwardParams())
    pi = PIController(PIParams())
    off = FeedforwardFeedback(FeedforwardFeedbackParams(feedback=PIParams(kp=0.0, ki=0.0)))
    both = FeedforwardFeedback()
    for k in range(yd.size):
        w = yd[k : k + 1]
        u_ff = ff.step(y[k], w, k)
        u_pi = pi.step(y[k], w, k)
        assert off.step(y[k], w, k) == u_ff
        assert -30.0 < u_ff + u_pi < 120.0  # no saturation on this record
        assert both.step(y[k], w, k) == pytest.approx(u_ff + u_pi, abs=1e-12)
        assert both.diagnostics["u_ff_V"] == u_ff


def test_beats_feedforward_and_pi_alone_on_the_default_rig():
    # The §6.3 claim, measured: on the simulated bench the combination tracks y_d1 and y_d2
    # better than either part alone (same rig, seed and reference).
    for name in ("yd1", "yd2"):
        errs = {}
        for label, ctrl in {
            "ff": FeedforwardInversePI(FeedforwardParams()),
            "pi": PIController(PIParams()),
            "ff+pi": FeedforwardFeedback(),
        }.items():
            res = run_trial(SimulatedBench(), ctrl, reference(name, duration_s=6.0))
            assert res.ok, res.reason
            errs[label] = trial_metrics(res.trace, 10.0, 3.0)["max_ss_error_percent"]
        assert errs["ff+pi"] < min(errs["ff"], errs["pi"]), (name, errs)


def test_total_command_stays_within_limits_and_integrator_does_not_wind_up():
    lim = CommandLimits(-5.0, 5.0)
    params = FeedforwardFeedbackParams(FeedforwardParams(limits=lim), PIParams(limits=lim))
    ctrl = FeedforwardFeedback(params)
    u = [ctrl.step(0.0, np.array([50.0]), k) for k in range(2000)]
    assert max(u) <= 5.0 and min(u) >= -5.0
    # Conditional integration on the total: the sum stops growing once the total saturates.
    s1 = ctrl.diagnostics["sum_e_um"]
    ctrl.step(0.0, np.array([50.0]), 2000)
    assert ctrl.diagnostics["sum_e_um"] == s1
    assert ctrl.step(0.0, np.array([-50.0]), 2001) == -5.0


def test_bad_parameters_name_the_argument():
    with pytest.raises(ValueError, match="feedback"):
        FeedforwardFeedbackParams(feedback="pi")
    with pytest.raises(ValueError, match="feedforward"):
        FeedforwardFeedbackParams(feedforward=None)


def test_feedforward_limits_must_equal_the_feedbacks():
    # The total is limited by feedback.limits; other feedforward limits would be ignored.
    lim = CommandLimits(-5.0, 5.0)
    with pytest.raises(ValueError, match=r"^feedforward: limits \[-5.0, 5.0\] V differ"):
        FeedforwardFeedbackParams(FeedforwardParams(limits=lim), PIParams())
    with pytest.raises(ValueError, match="^feedforward: limits"):
        FeedforwardFeedbackParams(
            FeedforwardParams(limits=lim), PIParams(limits=CommandLimits(-4.0, 5.0))
        )
    # Default feedforward limits (as the campaign builds it) or equal ones are accepted.
    FeedforwardFeedbackParams(FeedforwardParams(), PIParams(limits=lim))
    FeedforwardFeedbackParams(FeedforwardParams(limits=lim), PIParams(limits=lim))


def test_asymmetric_inverse_searches_the_feedback_limits_by_default():
    from workbench.hysteresis.asymmetric import AsymmetricPIModel
    from workbench.hysteresis.pi_model import PIModel

    base = PIModel.table_2_1()
    # P'(u) = 0.22 - 0.0086 u > 0 only below 25.6 V: invertible on [-5, 20] V, not beyond.
    model = AsymmetricPIModel(base.thresholds, base.weights, np.array([0.22, -0.0043]))
    lim = CommandLimits(-5.0, 20.0)
    ctrl = FeedforwardFeedback(
        FeedforwardFeedbackParams(
            FeedforwardParams(model=model, limits=lim), PIParams(kp=0.0, ki=0.0, limits=lim)
        )
    )
    ff = FeedforwardInversePI(FeedforwardParams(model=model, limits=lim))
    for k, yd in enumerate(np.linspace(0.0, 3.0, 50)):
        w = np.array([yd])
        assert ctrl.step(0.0, w, k) == ff.step(0.0, w, k)
