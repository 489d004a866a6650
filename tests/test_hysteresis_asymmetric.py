"""Asymmetric (polynomial-input) PI model, its numerical inverse and fit (beyond the thesis,
§6.3 future work: "classical PI model can be modified ... to describe asymmetric hysteresis")."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.hysteresis.asymmetric import (
    AsymmetricPIInverseStepper,
    AsymmetricPIModel,
    AsymmetricPIStepper,
    asym_pi_inverse,
    asym_pi_output,
)
from workbench.hysteresis.pi_model import PIModel, pi_output
from workbench.ident.asym_pi_fit import fit_asymmetric_pi
from workbench.rigs.model_rig import ModelRig
from workbench.signals import pi_identification_excitation, reference
from workbench.trials import run_trial

R = np.arange(1.0, 17.0)
#: A model of the kind fitted on the simulated rig: P(u) = 0.22 u - 0.0043 u² (asymmetric).
ASYM = AsymmetricPIModel(R, PIModel.table_2_1().weights, np.array([0.22, -0.0043]))
RANGE = (-22.0, 24.0)  # P' = 0.22 - 0.0086 u > 0 here


def _decaying_sine(n=6000, amp=20.0):
    k = np.arange(n)
    return amp * (1 - k / n) * np.sin(2 * np.pi * k / 1000.0) + 1.1


def test_reduces_to_the_classical_model_bit_for_bit():
    m = PIModel.table_2_1()
    u = _decaying_sine()
    assert np.array_equal(asym_pi_output(AsymmetricPIModel.from_pi(m), u), pi_output(m, u))


def test_stepper_equals_whole_sequence_exactly():
    u = _decaying_sine()
    s = AsymmetricPIStepper(ASYM)
    assert np.array_equal([s.step(x) for x in u], asym_pi_output(ASYM, u))
    inv = AsymmetricPIInverseStepper(ASYM, RANGE)
    yd = 8.0 * np.sin(np.linspace(0, 20, 3000))
    assert np.array_equal([inv.step(x) for x in yd], asym_pi_inverse(ASYM, yd, RANGE))


def test_the_model_is_asymmetric():
    # Same excursion up and down from the demagnetised state: |y(+a)| != |y(-a)| once c2 != 0,
    # while the classical model is odd-symmetric.
    up = asym_pi_output(ASYM, np.linspace(0, 15, 200))[-1]
    down = asym_pi_output(ASYM, np.linspace(0, -15, 200))[-1]
    assert abs(up + down) > 0.5
    sym = AsymmetricPIModel(R, ASYM.weights, ASYM.poly[:1])
    assert asym_pi_output(sym, np.linspace(0, 15, 200))[-1] == pytest.approx(
        -asym_pi_output(sym, np.linspace(0, -15, 200))[-1], abs=1e-12
    )


@settings(max_examples=40, deadline=None)
@given(
    knots=st.lists(st.floats(-20.0, 22.0), min_size=2, max_size=12),
    c2=st.floats(-0.004, 0.004),
    mu=st.lists(st.floats(0.0, 0.3), min_size=16, max_size=16),
)
def test_inverse_composed_with_forward_is_the_identity_both_ways(knots, c2, mu):
    model = AsymmetricPIModel(R, np.array(mu), np.array([0.3, c2]))  # P' ≥ 0.3-0.008·24 > 0
    u = np.concatenate([np.linspace(a, b, 50) for a, b in zip(knots[:-1], knots[1:], strict=True)])
    y = asym_pi_output(model, u)
    # PI⁻¹ ∘ PI: the commands come back (to the bisection tolerance).
    assert np.max(np.abs(asym_pi_inverse(model, y, RANGE) - u)) < 1e-9
    # PI ∘ PI⁻¹: a reachable reference is reproduced.
    yd = 0.8 * y
    assert np.max(np.abs(asym_pi_output(model, asym_pi_inverse(model, yd, RANGE)) - yd)) < 1e-9


def test_fit_recovers_a_known_model_from_noise_free_data():
    sig = pi_identification_excitation()
    y = asym_pi_output(ASYM, sig.values)
    fit = fit_asymmetric_pi(sig.values, y, R, degree=2)
    np.testing.assert_allclose(fit.model.poly, ASYM.poly, atol=1e-9)
    np.testing.assert_allclose(fit.model.weights, ASYM.weights, atol=1e-9)
    assert fit.fit_error_percent < 1e-7 and fit.min_slope_um_per_V > 0


def test_feedforward_with_the_asymmetric_inverse_on_its_own_model_is_exact():
    params = FeedforwardParams(model=ASYM, target="next", u_range_V=RANGE)
    rig = ModelRig(AsymmetricPIStepper(ASYM), dt_s=0.0005)
    res = run_trial(rig, FeedforwardInversePI(params), reference("yd4", duration_s=2.0))
    assert res.ok
    e = res.trace["e_um"].to_numpy()[1:]  # y(0) = 0 is the rig's reading before any command
    assert np.max(np.abs(e)) < 1e-9


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="^weights"):
        AsymmetricPIModel(R, -np.ones(16), np.array([0.3]))
    with pytest.raises(ValueError, match="^poly"):
        asym_pi_inverse(
            AsymmetricPIModel(R, np.zeros(16), np.array([0.2, -0.01])), [1.0], (-30.0, 120.0)
        )
    with pytest.raises(ValueError, match="^u_range_V: the model carries no fitted"):
        asym_pi_inverse(ASYM, [1.0])  # no range given, none fitted
    with pytest.raises(ValueError, match="^u_range_V"):
        asym_pi_inverse(ASYM, [1.0], (5.0, -5.0))
    with pytest.raises(ValueError, match="^yd"):
        asym_pi_inverse(ASYM, [1.0, np.nan], RANGE)
    with pytest.raises(ValueError, match="^table"):
        FeedforwardParams(model=ASYM, table="printed")


# --- issue 12: bias, invertible by construction, the inverse's range from the fit --------


def test_bias_forward_and_inverse():
    m = AsymmetricPIModel(R, ASYM.weights, ASYM.poly, bias=2.5, u_range_V=RANGE)
    u = _decaying_sine()
    u = np.clip(u, *RANGE)
    np.testing.assert_allclose(asym_pi_output(m, u), asym_pi_output(ASYM, u) + 2.5, atol=1e-12)
    y = asym_pi_output(m, u)
    assert np.max(np.abs(asym_pi_inverse(m, y) - u)) < 1e-9  # the fitted range by default
    s = AsymmetricPIStepper(m)
    assert np.array_equal([s.step(x) for x in u], y)
    inv = AsymmetricPIInverseStepper(m)
    assert np.array_equal([inv.step(x) for x in y], asym_pi_inverse(m, y))


def _bad_curvature_record():
    """A record whose least-squares P bends over inside the measured range (P' < 0 there)."""
    u = 150.0 * np.sin(2 * np.pi * np.arange(6000) / 2000.0)
    y = 0.1 * u - 4e-4 * np.abs(u) * u + 0.02 * np.sin(u / 7.0)  # P' = 0.1 - 8e-4 |u|
    return u, y


def test_default_fit_is_invertible_where_the_old_fit_is_not():
    from workbench.ident.pi_fit import NonInvertibleFitWarning

    u, y = _bad_curvature_record()
    r = np.arange(1, 17) * 300.0 / 34.0
    with pytest.warns(NonInvertibleFitWarning, match="not increasing"):
        old = fit_asymmetric_pi(u, y, r, degree=3, constraint="none")
    assert not old.invertible and old.min_slope_um_per_V < 0
    fit = fit_asymmetric_pi(u, y, r, degree=3)
    assert fit.invertible and fit.constraint == "monotone"
    assert fit.model.u_range_V == pytest.approx((u.min(), u.max()))
    assert fit.min_slope_um_per_V > 0
    # the inverse searches the fitted ±150 V range, not the thesis's -30..120 V
    yd = asym_pi_output(fit.model, u)
    assert np.max(np.abs(asym_pi_inverse(fit.model, yd) - u)) < 1e-6


def test_monotone_fit_keeps_a_feasible_least_squares_solution_unchanged():
    sig = pi_identification_excitation()
    y = asym_pi_output(ASYM, sig.values)
    a = fit_asymmetric_pi(sig.values, y, R, degree=2)
    b = fit_asymmetric_pi(sig.values, y, R, degree=2, constraint="none")
    assert np.array_equal(a.model.poly, b.model.poly)
    assert np.array_equal(a.model.weights, b.model.weights)


def test_asymmetric_fit_with_bias_and_window():
    m = AsymmetricPIModel(R, ASYM.weights, ASYM.poly, bias=-1.5)
    u = _decaying_sine()
    y = asym_pi_output(m, u)
    fit = fit_asymmetric_pi(u, y, R, bias=True, start=1000, stop=5000)
    assert fit.model.bias == pytest.approx(-1.5, abs=1e-8)
    np.testing.assert_allclose(fit.model.poly, ASYM.poly, atol=1e-9)
    assert fit.rms_error_percent < 1e-7 and (fit.start, fit.stop) == (1000, 5000)
