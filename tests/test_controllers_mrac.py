"""MRAC on the pseudo discrete-time Bouc-Wen model (thesis §5.3-§5.5, Table 5.1, ERRATA 6-8)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.base import CommandLimits, Controller
from workbench.controllers.mrac import (
    MRACController,
    MRACParams,
    mrac_replay,
    section_5_4_reference,
    section_5_4_settings,
    table_5_1,
    table_5_1_settings,
)
from workbench.hysteresis.bouc_wen import PseudoBoucWenParams, PseudoBoucWenStepper

WIDE = CommandLimits(-1e9, 1e9)


def _closed_loop(settings, plant, n, y0, limits=WIDE, amplitude=None):
    """MRAC around the model (5.10): call k sees y(k) and aims the next output at y_d(k+1)."""
    ctrl = MRACController(replace(settings, limits=limits))
    stepper = PseudoBoucWenStepper(plant, y0=y0)
    yd = section_5_4_reference(n + 1)
    y = y0
    ys, us, es, est = np.empty(n), np.empty(n), np.empty(n), np.empty((n, 3))
    meas = np.empty(n)
    for k in range(n):
        meas[k] = y
        u = ctrl.step(y, yd[k : k + 2], k)
        y = stepper.step(u)
        ys[k], us[k], es[k] = y, u, yd[k + 1] - y
        d = ctrl.diagnostics
        est[k] = (d["est_alpha"], d["est_beta"], d["est_gamma"])
    return dict(y=ys, u=us, e=es, est=est, meas=meas, yd=yd, ctrl=ctrl)


def test_section_5_4_simulation_converges_and_stays_bounded():
    # §5.4: α = 0.007, β = 0.001, γ = −0.0015, λ = ϑ = 0.9995, y_d = 4 sin(2π·0.001 k),
    # y(0) = 1.2, θ̂(0) = (0.5, 0.5, −0.55). Γ = 0.5 (not printed, ERRATA 6), projected recursion.
    plant = PseudoBoucWenParams.section_5_4()
    n = 20000
    r = _closed_loop(section_5_4_settings(), plant, n, y0=1.2)
    # Error below 1e-3 over the second half (10 periods of the 1000-sample sine).
    assert np.max(np.abs(r["e"][n // 2 :])) < 1e-3
    # All closed-loop signals bounded (Theorem 1): finite, not growing (the second half stays
    # within the first half's envelope) and within the reference's scale: |y| ≤ 4 µm + the
    # initial 1.2 µm, |u| ≤ 1 V (α = 0.007 µm·s/V needs ≈ 0.45 V for 4 µm at Δt = 1 ms).
    h = n // 2
    for key in ("y", "u", "est"):
        x = np.abs(r[key])
        assert np.all(np.isfinite(x)), key
        assert x[h:].max() <= x[:h].max() + 1e-12, key
    assert np.max(np.abs(r["y"])) < 4.0 + 1.2
    assert np.max(np.abs(r["u"])) < 1.0
    # The estimates converge to the plant's parameters (persistently exciting sine).
    np.testing.assert_allclose(r["est"][-1], [plant.alpha, plant.beta, plant.gamma], atol=1e-9)
    # Projections held at every step: α̂ ≥ α₀ (5.22b), γ̂ ≤ −|β̂| (5.24b).
    assert np.all(r["est"][:, 0] >= 1e-4)
    assert np.all(r["est"][:, 2] <= -np.abs(r["est"][:, 1]) + 1e-15)


def test_section_5_4_printed_recursion_stalls_where_projected_converges():
    # ERRATA 6: continuing (5.22a)/(5.24a) from the unprojected estimates (as printed) stalls;
    # from the projected ones the error converges. Γ = 0.05, Table 5.1's y_d1 gain.
    plant = PseudoBoucWenParams.section_5_4()
    n = 20000
    proj = _closed_loop(section_5_4_settings(gain=0.05), plant, n, y0=1.2)
    printed = _closed_loop(section_5_4_settings(gain=0.05, recursion="printed"), plant, n, 1.2)
    e_proj = np.max(np.abs(proj["e"][-1000:]))
    e_printed = np.max(np.abs(printed["e"][-1000:]))
    assert e_proj < 1e-3
    assert e_printed > 1e-3


def test_exact_parameters_give_dead_beat_tracking():
    # With θ̂(0) equal to the plant's parameters and a_m = 0, the law (5.28)-(5.31) solves
    # (5.15) exactly: the next output equals y_d(k+1) from the first step, and ε stays 0.
    plant = PseudoBoucWenParams.section_5_4()
    st = section_5_4_settings(theta_hat0=(plant.alpha, plant.beta, plant.gamma), a_m=0.0)
    r = _closed_loop(st, plant, 3000, y0=1.2)
    assert np.max(np.abs(r["e"])) < 1e-12
    np.testing.assert_allclose(r["est"][-1], [plant.alpha, plant.beta, plant.gamma], atol=1e-15)


def test_reference_model_pole_sets_error_decay():
    # With exact parameters and a_m ≠ 0 the error obeys e(k) = a_m e(k−1) (proof of
    # Theorem 1, ε(k) = e(k) − a_m e(k−1) = 0): the initial error 1.2 µm decays by a_m a step.
    plant = PseudoBoucWenParams.section_5_4()
    a_m = 0.5
    st = section_5_4_settings(theta_hat0=(plant.alpha, plant.beta, plant.gamma), a_m=a_m)
    r = _closed_loop(st, plant, 40, y0=1.2)
    e0 = 0.0 - 1.2  # y_d(0) − y(0)
    expected = e0 * a_m ** np.arange(1, 41)
    np.testing.assert_allclose(r["e"], expected, atol=1e-12)


def test_replay_matches_per_step_exactly():
    plant = PseudoBoucWenParams.section_5_4()
    st = section_5_4_settings()
    r = _closed_loop(st, plant, 5000, y0=1.2)
    u, diag = mrac_replay(replace(st, limits=WIDE), r["meas"], r["yd"])
    np.testing.assert_array_equal(u, r["u"])
    np.testing.assert_array_equal(diag["est_alpha"], r["est"][:, 0])
    np.testing.assert_array_equal(diag["est_gamma"], r["est"][:, 2])


def test_sign_split_and_positive_denominator():
    # (5.28)-(5.31): u_x has the sign of r(k) − (ϑ − a_m) y(k−1), r(k) = y_d(k) − a_m y_d(k−1),
    # and the denominator is at
    # least α₀ (5.29) for any y when γ̂ ≤ −|β̂|. Drive the controller with random measurements.
    rng = np.random.default_rng(1)
    st = MRACParams(gain=0.3, a_m=0.6)
    c = MRACController(replace(st, limits=WIDE))
    for k in range(2000):
        y = float(rng.uniform(-15, 15))
        yd = rng.uniform(-10, 10, size=2)
        c.step(y, yd, k)
        s = c.state
        num = yd[1] - st.a_m * yd[0] - (st.vartheta - st.a_m) * y  # r(k) − (ϑ − a_m) y(k−1)
        ux = c.diagnostics["u_x"]
        assert ux == 0.0 or math.copysign(1.0, ux) == math.copysign(1.0, num)
        sgn = 1.0 if num >= 0 else -1.0
        den = s.alpha_hat - s.beta_hat * sgn * y - s.gamma_hat * abs(y)
        assert den >= st.alpha0 - 1e-15
        assert ux == pytest.approx(num / den, rel=1e-12)


def test_command_saturates_and_estimator_sees_applied_input():
    lim = CommandLimits(-1.0, 1.0)
    st = MRACParams(theta_hat0=(1e-3, 0.0, 0.0), gain=0.05)
    c = MRACController(replace(st, limits=lim))
    u = c.step(0.0, np.array([0.0, 10.0]), 0)  # asks for 10 µm at 1e-3 µm·s/V: ≫ 1 V
    assert u == 1.0
    assert c.diagnostics["saturated"] == 1.0
    # The recorded u_x is what the plant got: (1 − λ·0) / Δt.
    assert c.diagnostics["u_x"] == pytest.approx(1.0 / st.dt_s, rel=1e-12)
    for k in range(1, 200):
        u = c.step(0.0, np.array([0.0, -10.0]), k)
        assert -1.0 <= u <= 1.0


def test_saturated_flag_is_signed_like_the_other_controllers():
    """+1 at the upper limit, -1 at the lower, 0 inside (as PI, MPC, AMPC, feedforward)."""
    lim = CommandLimits(-1.0, 1.0)
    st = MRACParams(theta_hat0=(1e-3, 0.0, 0.0), gain=0.05)  # step 0 of each run: no update
    c = MRACController(replace(st, limits=lim))
    assert c.step(0.0, np.array([0.0, 10.0]), 0) == 1.0
    assert c.diagnostics["saturated"] == 1.0
    c.reset()
    assert c.step(0.0, np.array([0.0, -10.0]), 0) == -1.0
    assert c.diagnostics["saturated"] == -1.0
    # The applied u_x at the lower limit, too: (−1 − λ·0) / Δt.
    assert c.diagnostics["u_x"] == pytest.approx(-1.0 / st.dt_s, rel=1e-12)
    c.reset()
    u = c.step(0.0, np.array([0.0, 1e-9]), 0)
    assert -1.0 < u < 1.0
    assert c.diagnostics["saturated"] == 0.0


def test_table_5_1_settings():
    rows = table_5_1()
    assert sorted(rows) == ["yd1", "yd2", "yd3", "yd4"]
    gains = {ref: table_5_1_settings(ref).gain for ref in rows}
    assert gains == {"yd1": 0.05, "yd2": 0.015, "yd3": 0.01, "yd4": 0.02}
    for ref in rows:
        st = table_5_1_settings(ref)
        assert st.theta_hat0 == (0.5, 0.5, -0.7)
        assert st.lam == 0.9995 and st.vartheta == 0.9995
        assert st.dt_s == 0.0005  # ERRATA 8 default
    assert table_5_1_settings("yd3", sampling="as_printed").dt_s == 0.005
    assert table_5_1_settings("yd4", sampling="as_printed").dt_s == 0.005
    assert table_5_1_settings("yd1", sampling="as_printed").dt_s == 0.0005
    assert table_5_1_settings("yd2", alpha0=1e-5).alpha0 == 1e-5


def test_protocol_reset_and_diagnostics():
    c = MRACController()
    assert isinstance(c, Controller)
    assert c.preview == 1 and MRACController(MRACParams(target="current")).preview == 0
    first = [c.step(0.1 * k, np.array([0.2 * k, 0.2 * (k + 1)]), k) for k in range(50)]
    c.reset()
    again = [c.step(0.1 * k, np.array([0.2 * k, 0.2 * (k + 1)]), k) for k in range(50)]
    assert first == again
    assert set(c.diagnostics) >= {"est_alpha", "est_beta", "est_gamma", "epsilon", "u_x"}


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(gain=2.0), "gain"),
        (dict(gain=0.0), "gain"),
        (dict(a_m=1.0), "a_m"),
        (dict(alpha0=0.0), "alpha0"),
        (dict(recursion="raw"), "recursion"),
        (dict(target="later"), "target"),
        (dict(theta_hat0=(0.5, 0.5)), "theta_hat0"),
        (dict(lam=1.0), "lam"),
    ],
)
def test_settings_validation(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}"):
        MRACParams(**kwargs)


def test_bad_inputs_raise_named_errors():
    c = MRACController()
    with pytest.raises(ValueError, match="^y_um"):
        c.step(math.nan, np.array([0.0, 0.0]), 0)
    with pytest.raises(ValueError, match="^yd_preview_um"):
        c.step(0.0, np.array([0.0]), 0)
    with pytest.raises(ValueError, match="^reference"):
        table_5_1_settings("yd9")
    with pytest.raises(ValueError, match="^yd_um"):
        mrac_replay(MRACParams(), np.zeros(5), np.zeros(3))


# ---------------------------------------------------------------- Lemma 1: the projections
_coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@given(_coord, _coord, _coord, _coord)
@settings(max_examples=300, deadline=None)
def test_orthogonal_projection_is_the_nearest_point_of_the_cone(b, g, cb, cg):
    from workbench.controllers.mrac import project_beta_gamma

    pb, pg = project_beta_gamma(b, g, True)
    assert pg <= -abs(pb) + 1e-12  # inside C = {γ ≤ −|β|}
    assert project_beta_gamma(pb, pg, True) == pytest.approx((pb, pg), abs=1e-12)  # idempotent
    # Any point of C is at least as far from (b, g) as the projection.
    cg = min(cg, -abs(cb))
    assert math.hypot(pb - b, pg - g) <= math.hypot(cb - b, cg - g) + 1e-9


@given(_coord, _coord)
@settings(max_examples=200, deadline=None)
def test_the_printed_projection_moves_gamma_alone(b, g):
    from workbench.controllers.mrac import project_beta_gamma

    pb, pg = project_beta_gamma(b, g, False)
    assert pb == b and pg == (g if g < -abs(b) else -abs(b))


def test_the_orthogonal_projection_keeps_the_lyapunov_function_non_increasing():
    """§5.4 (Lemma 1): with the orthogonal projection L(k) of Eq. (5.25) never grows beyond
    rounding; with the printed (5.24b) it grows at some steps (module docstring)."""
    from workbench.stages.simulate import _section_5_4

    df = _section_5_4(20000, 1.2, 0.5)
    lt, lo = df["lyapunov_thesis"].to_numpy(), df["lyapunov_orthogonal"].to_numpy()
    assert lt[0] == lo[0] > 0
    assert (np.diff(lo) <= 1e-12 * lo[0]).all()
    assert (np.diff(lt) > 1e-12 * lt[0]).any()
    assert lt[-1] < 1e-20 and lo[-1] < 1e-20  # both converge (Theorem 1)


def test_lyapunov_5_25_is_the_squared_distance_to_the_truth():
    from workbench.controllers.mrac import lyapunov_5_25

    truth = {"alpha": 1.0, "beta": 2.0, "gamma": -3.0}
    L = lyapunov_5_25(np.array([1.0, 2.0]), np.array([2.0, 2.0]), np.array([-3.0, -1.0]), truth)
    np.testing.assert_array_equal(L, [0.0, 1.0 + 4.0])


def test_an_unknown_projection_is_refused():
    from workbench.controllers.mrac import MRACParams

    with pytest.raises(ValueError, match="^projection:"):
        MRACParams(projection="oblique")


def test_estimate_units_follow_eq_5_10():
    from workbench.controllers.mrac import ESTIMATE_UNITS

    # y [um] = alpha u_x - beta |u_x| y - gamma u_x |y| with u_x in V/s (Eq. 5.8).
    assert ESTIMATE_UNITS == {"alpha": "um*s/V", "beta": "s/V", "gamma": "s/V"}
