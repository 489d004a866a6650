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


# ------------------------------------------ gains on a hysteretic plant (the y_d4 limit cycle)
def test_incremental_gain_range_of_a_known_pi_model():
    # Eq. 1.10 with A = 0.5 and weights 0.2 (r = 0), 0.3 (r = 2), -0.1 (r = 4), 0.4 (r = 6):
    # after a reversal A + 0.2 moves; the largest partial sum is 0.2 + 0.3 - 0.1 + 0.4.
    from workbench.controllers.ff_feedback import incremental_gain_range
    from workbench.hysteresis.pi_model import PIModel, pi_output

    model = PIModel([0.0, 2.0, 4.0, 6.0], [0.2, 0.3, -0.1, 0.4], 0.5)
    assert incremental_gain_range(model, (-30.0, 120.0)) == pytest.approx((0.7, 1.3))
    # Independent check on the model itself: slopes of a ramp after a reversal at 20 V.
    u = np.concatenate([np.linspace(0.0, 20.0, 2001), np.linspace(20.0, -20.0, 4001)[1:]])
    down = (np.diff(pi_output(model, u)) / np.diff(u))[2000:]
    assert down[:10] == pytest.approx(np.full(10, 0.7))
    assert down[-10:] == pytest.approx(np.full(10, 1.3))


def test_gain_margin_against_the_nyquist_gain_of_a_delay():
    # G = z⁻¹ (unit DC gain): L = C(z) g z⁻¹ is real and negative at ω = π, where
    # C(-1) = K_p + K_i T_s / 2, so the margin is 1 / ((K_p + K_i T_s / 2) g).
    from workbench.controllers.ff_feedback import gain_margin
    from workbench.ident.arx import ARXModel

    delay = ARXModel(a=(), b=(1.0,), nk=1, dt_s=0.0005)
    pi = PIParams()
    expected = 1.0 / ((pi.kp + pi.ki_discrete / 2.0) * 1.5)
    assert gain_margin(pi, delay, 1.5) == pytest.approx(expected, rel=1e-9)
    assert gain_margin(PIParams(ki=0.0), delay, 2.0) == pytest.approx(1.0 / (pi.kp * 2.0))
    # A slow lag (pole 0.97) attenuates that frequency 65-fold: a large margin.
    slow = ARXModel(a=(-0.97,), b=(0.03,), nk=1, dt_s=0.0005)
    assert gain_margin(pi, slow, 1.5) > 20.0


def _kicked_pi(pi: PIParams, kick_V: float) -> float:
    """Largest |y - 3 µm| over the last 0.25 s of a PI loop on the default rig holding 3 µm,
    kicked by ``kick_V`` for one sample at 0.5 s."""
    rig = SimulatedBench()
    y = rig.reset(0)
    ctrl = PIController(pi)
    tail = []
    for k in range(2000):
        u = ctrl.step(y, np.array([3.0]), k) + (kick_V if k == 1000 else 0.0)
        y = rig.step(min(max(u, -30.0), 120.0))
        if k >= 1500:
            tail.append(abs(y - 3.0))
    return max(tail)


def test_section_3_4_gains_have_a_large_signal_limit_cycle_on_the_derived_rig():
    # The cause of the ff_pi y_d4 bug. With the lag identified on the default rig and the rig's
    # own hysteresis, the §3.4 PI has a margin above 1 at the small-signal gain but below 1 at
    # the largest incremental gain; and indeed it holds 3 µm, but one 5 V kick starts a
    # self-sustained oscillation of tens of µm. The "gain_margin" rule's gains stay put.
    from workbench.controllers.ff_feedback import (
        feedback_pi_params,
        gain_margin,
        incremental_gain_range,
    )
    from workbench.hysteresis.pi_model import PIModel
    from workbench.learning import identify_lag
    from workbench.rigs.sim import BenchParams

    b = BenchParams()
    rig_model = PIModel(b.thresholds_V, b.weights_um_per_V, b.a0_um_per_V)
    lag = identify_lag(SimulatedBench())
    g_small, g_max = incremental_gain_range(rig_model, (-30.0, 120.0))
    assert gain_margin(PIParams(), lag, g_small) > 1.0 > gain_margin(PIParams(), lag, g_max)
    assert _kicked_pi(PIParams(), 0.0) < 0.05
    assert _kicked_pi(PIParams(), 5.0) > 20.0
    derived = feedback_pi_params("gain_margin", rig_model, lag, None, {}, CommandLimits())
    assert gain_margin(derived, lag, g_max) == pytest.approx(2.0, rel=1e-6)
    assert derived.ki / derived.kp == pytest.approx(PIParams().ki / PIParams().kp)
    for kick in (5.0, 40.0):
        assert _kicked_pi(derived, kick) < 0.05


def test_ff_pi_on_yd4_thesis_gains_limit_cycle_and_derived_gains_do_not():
    # The bug as found (default rig, y_d4), now with the status that says so; the default
    # "gain_margin" gains track. Table 2.1's inverse (the knobs' default) with the lag
    # identified on the rig.
    from workbench.campaign import run_case
    from workbench.campaign.cases import CampaignCase
    from workbench.learning import identify_lag

    models = {"lag_model": identify_lag(SimulatedBench())}
    thesis = CampaignCase("ff_pi", "yd4", models=models, options={"feedback_gains": "thesis"})
    _, bad = run_case(thesis, timing=False)
    assert bad["status"] == "limit_cycle", bad["reason"]
    assert bad["max_ss_error_percent"] > 100.0
    _, good = run_case(CampaignCase("ff_pi", "yd4", models=models), timing=False)
    assert good["status"] == "ok", good["reason"]
    assert good["max_ss_error_percent"] < 5.0


def test_feedback_gains_rule_is_checked_and_explicit_gains_win():
    from workbench.controllers.ff_feedback import feedback_pi_params
    from workbench.hysteresis.pi_model import PIModel
    from workbench.ident.arx import ARXModel

    lim, t21, lag = CommandLimits(), PIModel.table_2_1(), ARXModel.table_3_1()
    with pytest.raises(ValueError, match="^feedback_gains: must be one of"):
        feedback_pi_params("zn", t21, lag, None, {}, lim)
    assert feedback_pi_params("gain_margin", t21, lag, None, {"kp": 0.5}, lim).kp == 0.5
    thesis = feedback_pi_params("thesis", t21, lag, None, {}, lim)
    assert (thesis.kp, thesis.ki) == (PIParams().kp, PIParams().ki)


def _max_sensitivity(kp, kis, lag, n=20000):
    """Independent |S| on a finer grid, by the textbook formula S = 1 / (1 + C G)."""
    zi = np.exp(-1j * np.linspace(1e-4, np.pi, n))
    big_g = lag.b[0] * zi / (1.0 + lag.a[0] * zi) / lag.dc_gain
    return float(np.max(np.abs(1.0 / (1.0 + (kp + kis / (1.0 - zi)) * big_g))))


def _stable(kp, kis, pole):
    """Closed-loop poles of the PI on (1 - p) z^-1 / (1 - p z^-1), inside the unit circle:
    (z - 1)(z - p) + (1 - p)(K_p (z - 1) + K_i T_s z) = 0."""
    g = 1.0 - pole
    roots = np.roots([1.0, -1.0 - pole + g * (kp + kis), pole - g * kp])
    return bool(np.all(np.abs(roots) < 1.0))


@pytest.mark.parametrize("ms", [1.4, 1.7, 2.0])
def test_max_integral_on_a_one_sample_delay_is_the_analytic_integrator(ms):
    # G = z^-1: with C = k / (1 - z^-1), S = (z - 1) / (z - 1 + k), largest at z = -1,
    # |S(-1)| = 2 / (2 - k), so the largest k at max |S| = ms is 2 - 2 / ms (and K_p = 0)
    from workbench.controllers.ff_feedback import max_integral_pi
    from workbench.ident.arx import ARXModel

    delay = ARXModel(a=(0.0,), b=(1.0,))
    kp, kis = max_integral_pi(delay, 1.0, ms)
    assert kp == 0.0
    assert kis == pytest.approx(2.0 - 2.0 / ms, rel=1e-9)


@pytest.mark.parametrize("pole", [0.03, 0.5, 0.97])
def test_max_integral_meets_its_sensitivity_bound_and_a_brute_force_grid_finds_no_better(pole):
    from workbench.controllers.ff_feedback import max_integral_pi
    from workbench.ident.arx import ARXModel

    lag = ARXModel(a=(-pole,), b=(1.0 - pole,))
    kp, kis = max_integral_pi(lag, 1.0, 1.7)
    assert _stable(kp, kis, pole)
    assert _max_sensitivity(kp, kis, lag) <= 1.7 * (1 + 1e-3)
    # brute force: no stable pair on a (K_p, K_i T_s) grid with a larger K_i T_s meets the
    # bound (a sensitivity bound alone admits loops that encircle -1: stability is checked)
    for kp_try in np.linspace(0.0, 2.0 * max(kp, 1.0), 41):
        for kis_try in kis * np.array([1.02, 1.1, 1.5]):
            ms = _max_sensitivity(kp_try, kis_try, lag, 4000)
            assert not (_stable(kp_try, kis_try, pole) and ms <= 1.7)


def test_max_integral_rule_through_the_inverse_and_its_errors():
    from workbench.controllers.ff_feedback import (
        MAX_SENSITIVITY,
        inverse_loop_pi_params,
        max_integral_pi,
    )
    from workbench.ident.arx import ARXModel

    lag = ARXModel(a=(-0.9,), b=(0.1,))
    pi = inverse_loop_pi_params("max_integral", lag, {}, CommandLimits())
    kp, kis = max_integral_pi(lag, 1.0, MAX_SENSITIVITY)
    assert (pi.kp, pi.ki_discrete) == pytest.approx((kp, kis))
    with pytest.raises(ValueError, match="^ms_max: must be a finite number > 1"):
        max_integral_pi(lag, 1.0, 1.0)
    with pytest.raises(ValueError, match="^gain"):
        max_integral_pi(lag, -1.0)


def test_max_integral_rule_in_volts_designs_at_the_largest_incremental_gain():
    from workbench.controllers.ff_feedback import (
        feedback_pi_params,
        incremental_gain_range,
        max_integral_pi,
    )
    from workbench.hysteresis.pi_model import PIModel
    from workbench.ident.arx import ARXModel

    lag, model, lim = ARXModel(a=(-0.9,), b=(0.1,)), PIModel.table_2_1(), CommandLimits()
    pi = feedback_pi_params("max_integral", model, lag, None, {}, lim)
    _, g_max = incremental_gain_range(model, (lim.u_min_V, lim.u_max_V))
    assert (pi.kp, pi.ki_discrete) == pytest.approx(max_integral_pi(lag, g_max))
    assert feedback_pi_params("max_integral", model, lag, None, {"kp": 0.3}, lim).kp == 0.3
