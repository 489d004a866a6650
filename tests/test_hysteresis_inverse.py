"""Analytic inverse PI model, Eqs. (2.1)-(2.4), Table 2.2, ERRATA 1."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hysteresis_strategies import decaying_sine, pi_models, piecewise_monotone

from workbench.hysteresis.inverse import (
    compare_to_printed,
    errata_printed_recipe,
    inverse_initial_state,
    inverse_pi,
    inverse_table,
    thesis_table_2_2_as_printed,
)
from workbench.hysteresis.pi_model import PIModel, pi_output
from workbench.hysteresis.play import play_operators
from workbench.reference import load_table
from workbench.signals import reference

TOL = 1e-9  # exact algebra (ARCHITECTURE: identities 1e-12..1e-9)

# Eqs. (2.2)-(2.4) applied to Table 2.1 (A = 0.5), rounded to 4 decimals. Checked by hand:
# r_hat_1 = 0.5*1 = 0.5; r_hat_2 = 0.5*2 + 0.3209*(2-1) = 1.3209;
# r_hat_3 = 1.5 + 0.3209*2 + 0.0011*1 = 2.1429;
# mu_hat_1 = -0.3209/((0.5+0.3209)*0.5) = -0.78182; mu_hat_2 = -0.0011/(0.8220*0.8209) = -0.00163.
PINNED_R_HAT = [
    0.5000, 1.3209, 2.1429, 2.9821, 3.8418, 4.7188, 5.6116, 6.5202,
    7.4476, 8.3861, 9.3256, 10.3812, 11.9959, 13.6116, 15.2283, 16.8460,
]  # fmt: skip
PINNED_MU_HAT = [
    -0.7818, -0.0016, -0.0249, -0.0284, -0.0229, -0.0202, -0.0195, -0.0223,
    -0.0128, -0.0011, -0.1171, -0.3280, -0.0004, -0.0004, -0.0004, -0.0004,
]  # fmt: skip


def test_inverse_table_pinned():
    df = inverse_table(PIModel.table_2_1())
    assert list(df.columns) == ["i", "r_hat", "mu_hat"]
    assert df["i"].tolist() == list(range(1, 17))
    np.testing.assert_allclose(df["r_hat"], PINNED_R_HAT, rtol=0, atol=5e-5)
    np.testing.assert_allclose(df["mu_hat"], PINNED_MU_HAT, rtol=0, atol=5e-5)
    assert df.attrs["A_hat"] == 2.0  # Eq. (2.3), 1/0.5


def test_inverse_by_hand_formulas():
    """Independent evaluation of (2.2) and (2.4) for the first and last rows."""
    m = PIModel.table_2_1()
    inv = inverse_pi(m)
    r, mu, A = m.thresholds, m.weights, m.A
    assert abs(inv.thresholds[1] - (A * 2 + mu[0] * (2 - 1))) < 1e-15
    r16 = A * r[15] + sum(mu[i] * (r[15] - r[i]) for i in range(16))
    assert abs(inv.thresholds[15] - r16) < 1e-12
    s15 = A + sum(mu[:15])
    s16 = A + sum(mu[:16])
    assert abs(inv.weights[15] - (-mu[15] / (s16 * s15))) < 1e-15
    assert abs(inv.weights[0] - (-mu[0] / ((A + mu[0]) * A))) < 1e-15
    assert np.all(inv.weights < 0)  # Eq. (2.4) has a minus sign


def test_compare_to_printed_reports_errata_1():
    df = compare_to_printed()  # Table 2.1 vs printed Table 2.2, sign -1
    assert len(df) == 16
    for col in ("r_hat_computed", "r_hat_printed", "r_hat_diff", "mu_hat_computed"):
        assert col in df.columns
    np.testing.assert_allclose(df["r_hat_diff"], df["r_hat_computed"] - df["r_hat_printed"])
    # computed values are the pinned ones, not the printed ones
    np.testing.assert_allclose(df["r_hat_computed"], PINNED_R_HAT, atol=5e-5)
    np.testing.assert_allclose(df["mu_hat_computed"], PINNED_MU_HAT, atol=5e-5)
    row1, row2 = df.iloc[0], df.iloc[1]
    # ERRATA 1: (2.2) gives r_hat_2 = 1.3209, the table prints 1.0011
    assert row2["r_hat_printed"] == 1.0011 and not row2["r_hat_agrees_4dp"]
    assert abs(row2["r_hat_diff"] - (1.3209 - 1.0011)) < 1e-4
    # ERRATA 1: (2.4) gives mu_hat_1 = -0.7818, the table prints (+/-) 0.4762
    assert row1["mu_hat_printed"] == -0.4762 and not row1["mu_hat_agrees_4dp"]
    assert row1["r_hat_agrees_4dp"]  # r_hat_1 = A r_1 = 0.5 agrees
    # every threshold from j = 2 on disagrees
    assert not df["r_hat_agrees_4dp"].iloc[1:].any()
    assert df.attrs["A_hat_computed"] == df.attrs["A_hat_printed"] == 2.0
    assert compare_to_printed(sign=1).iloc[0]["mu_hat_printed"] == 0.4762


def test_printed_table_option():
    df = load_table("table_2_2_inverse_pi_as_printed")
    neg = thesis_table_2_2_as_printed()
    pos = thesis_table_2_2_as_printed(sign=1)
    np.testing.assert_array_equal(neg.thresholds, df["threshold_r_hat"])
    np.testing.assert_array_equal(neg.weights, -df["weight_mu_hat"])
    np.testing.assert_array_equal(pos.weights, df["weight_mu_hat"])
    assert neg.A == 2.0
    with pytest.raises(ValueError, match=r"^sign:"):
        thesis_table_2_2_as_printed(sign=0)


def test_errata_recipe_reproduces_printed_table():
    """ERRATA 1: all 32 printed entries follow, to 4 decimals, from the recipe."""
    rec = errata_printed_recipe(PIModel.table_2_1())
    printed = thesis_table_2_2_as_printed(sign=1)
    np.testing.assert_allclose(rec.thresholds, printed.thresholds, rtol=0, atol=5e-5 + 1e-12)
    np.testing.assert_allclose(rec.weights, printed.weights, rtol=0, atol=5e-5 + 1e-12)


def test_printed_inverse_misses_by_10_to_15_percent_at_1hz():
    """ERRATA 1: the printed table used with negative weights misses by 10-15 % at 1 Hz,
    while the computed inverse is exact."""
    m = PIModel.table_2_1()
    yd = reference("yd1", duration_s=3.0).values
    err_printed = np.abs(pi_output(m, pi_output(thesis_table_2_2_as_printed(), yd)) - yd)
    pct = 100 * err_printed[2000:].max() / 10.0
    assert 10.0 <= pct <= 15.0
    err = np.abs(pi_output(m, pi_output(inverse_pi(m), yd)) - yd)
    assert err.max() <= TOL


@pytest.mark.parametrize("amp", [22.0, 8.0])
def test_table_2_1_composition_identity_decaying_sine(amp):
    m = PIModel.table_2_1()
    inv = inverse_pi(m)
    u = decaying_sine(6000, amp=amp)
    assert np.abs(pi_output(inv, pi_output(m, u)) - u).max() <= TOL  # PI^-1 o PI
    yd = 10.0 * (1 - np.arange(6000) / 7000) * np.sin(2 * np.pi * np.arange(6000) * 0.001)
    assert np.abs(pi_output(m, pi_output(inv, yd)) - yd).max() <= TOL  # PI o PI^-1


@settings(max_examples=150, deadline=None)
@given(piecewise_monotone())
def test_table_2_1_composition_identity_random_inputs(u):
    m = PIModel.table_2_1()
    inv = inverse_pi(m)
    assert np.abs(pi_output(inv, pi_output(m, u)) - u).max() <= TOL
    assert np.abs(pi_output(m, pi_output(inv, u)) - u).max() <= TOL


@settings(max_examples=150, deadline=None)
@given(pi_models(), piecewise_monotone())
def test_random_model_composition_identity_both_ways(model, u):
    inv = inverse_pi(model)
    assert np.abs(pi_output(inv, pi_output(model, u)) - u).max() <= TOL
    assert np.abs(pi_output(model, pi_output(inv, u)) - u).max() <= TOL


@settings(max_examples=100, deadline=None)
@given(pi_models(), piecewise_monotone(), piecewise_monotone(max_turns=5))
def test_composition_identity_from_nonzero_consistent_state(model, u, pre):
    """Initial-state mapping (*) of inverse.py: forward states reached by driving the plays
    map to inverse states that make both compositions the identity from sample 0."""
    inv = inverse_pi(model)
    w = play_operators(pre, model.thresholds)[-1]
    q = inverse_initial_state(model, w)
    assert np.abs(pi_output(inv, pi_output(model, u, w), q) - u).max() <= TOL
    # other order: inverse state q, forward state recovered by (*) applied to the inverse
    w_back = inverse_initial_state(inv, q)
    np.testing.assert_allclose(w_back, w, rtol=0, atol=1e-12 * (1 + np.abs(w).max()))
    assert np.abs(pi_output(model, pi_output(inv, u, q), w_back) - u).max() <= TOL


def test_zero_state_maps_to_zero_state():
    m = PIModel.table_2_1()
    np.testing.assert_array_equal(inverse_initial_state(m), np.zeros(16))
    with pytest.raises(ValueError, match=r"^w0:"):
        inverse_initial_state(m, np.r_[5.0, np.zeros(15)])  # |w1 - w0| > r2 - r1


@settings(max_examples=100, deadline=None)
@given(pi_models())
def test_inverse_of_inverse_is_the_model(model):
    back = inverse_pi(inverse_pi(model), require_nonnegative_weights=False)
    assert back.allclose(model, rtol=1e-9, atol=1e-9)


def test_inverse_validation():
    with pytest.raises(ValueError, match=r"^A:"):
        inverse_pi(PIModel([1.0, 2.0], [0.1, 0.1], A=0.0))
    with pytest.raises(ValueError, match=r"^A:"):
        inverse_pi(PIModel([1.0, 2.0], [0.1, 0.1], A=-1.0))
    with pytest.raises(ValueError, match=r"^weights:"):
        inverse_pi(PIModel([1.0, 2.0], [0.1, -0.05], A=1.0))
    with pytest.raises(ValueError, match=r"^weights:"):  # slope 1 - 0.6 - 0.6 < 0
        inverse_pi(PIModel([1.0, 2.0], [-0.6, -0.6], A=1.0), require_nonnegative_weights=False)
    with pytest.raises(ValueError, match=r"^model:"):
        inverse_pi({"A": 1.0})
    with pytest.raises(ValueError, match=r"^model:"):
        compare_to_printed(PIModel([1.0, 2.0], [0.1, 0.1], A=1.0))


# --- the bias (output offset) term, beyond the thesis ----------------------------------


@settings(max_examples=40, deadline=None)
@given(model=pi_models(), bias=st.floats(-5.0, 5.0), u=piecewise_monotone())
def test_inverse_with_bias_is_the_identity_both_ways(model, bias, u):
    m = PIModel(model.thresholds, model.weights, model.A, bias=bias)
    inv = inverse_pi(m)
    assert inv.bias == pytest.approx(-bias / m.cumulative_slopes()[-1], rel=1e-12, abs=1e-15)
    y = pi_output(m, u)
    q0 = inverse_initial_state(m)  # the zero forward state: every inverse play at b
    np.testing.assert_allclose(q0, np.full(m.n_operators, bias), rtol=0, atol=1e-12)
    scale = 1.0 + np.max(np.abs(u))
    assert np.max(np.abs(pi_output(inv, y, q0) - u)) < 1e-9 * scale


def test_zero_bias_changes_nothing():
    m = PIModel.table_2_1()
    inv = inverse_pi(m)
    assert inv.bias == 0.0 and "bias_hat" not in inverse_table(m).attrs
    assert "bias" not in m.to_frame().attrs
    with_b = PIModel(m.thresholds, m.weights, m.A, bias=0.25)
    assert PIModel.from_frame(with_b.to_frame()).allclose(with_b)
    assert not with_b.allclose(m)
