"""Classical PI model with play operators, Eq. (1.10); Table 2.1 parameters."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hysteresis_strategies import decaying_sine, pi_models, piecewise_monotone
from numba import njit

from workbench.hysteresis.pi_model import PIModel, PIStepper, pi_output, pi_step_kernel
from workbench.hysteresis.play import play_operators


def test_table_2_1_loaded():
    m = PIModel.table_2_1()
    assert m.n_operators == 16
    assert m.A == 0.5
    np.testing.assert_array_equal(m.thresholds, np.arange(1.0, 17.0))
    assert m.weights[0] == 0.3209 and m.weights[11] == 0.5591 and m.weights[15] == 0.0010
    assert not m.thresholds.flags.writeable and not m.weights.flags.writeable


@settings(max_examples=100, deadline=None)
@given(pi_models(nonnegative=False), piecewise_monotone(), st.floats(-5, 5))
def test_stepper_equals_whole_sequence_bitwise(model, u, w_scalar):
    """Procedure form == whole-sequence form, exactly (ARCHITECTURE: the step interface)."""
    w0 = w_scalar * np.ones(model.n_operators)
    y = pi_output(model, u, w0)
    s = PIStepper(model, w0)
    ys = np.array([s.step(float(x)) for x in u])
    assert np.all(ys == y)
    # and the state after the run is the play operators' last row
    np.testing.assert_array_equal(s.state, play_operators(u, model.thresholds, w0)[-1])
    # reset restores the initial state: a second run is identical
    s.reset()
    assert np.all(np.array([s.step(float(x)) for x in u]) == y)


def test_stepper_reset_with_new_state():
    m = PIModel.table_2_1()
    u = decaying_sine(2000)
    w0 = play_operators(np.array([5.0, -3.0]), m.thresholds)[-1]
    s = PIStepper(m)
    s.reset(w0)
    np.testing.assert_array_equal(s.state, w0)
    ys = np.array([s.step(x) for x in u])
    assert np.all(ys == pi_output(m, u, w0))


@settings(max_examples=100, deadline=None)
@given(pi_models(), piecewise_monotone())
def test_output_is_linear_in_play_outputs(model, u):
    """Eq. (1.10): y = A u + sum_i mu_i F_{r_i}[u]."""
    y = pi_output(model, u)
    P = play_operators(u, model.thresholds)
    expected = model.A * u + P @ model.weights
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-12 * (1 + np.abs(expected).max()))


def test_loading_curve_from_zero_state():
    """Monotone rise from the zero state follows phi(u) = A u + sum mu_i (u - r_i)^+."""
    m = PIModel.table_2_1()
    u = np.linspace(0.0, 22.0, 2201)
    np.testing.assert_allclose(pi_output(m, u), m.loading_curve(u), rtol=0, atol=1e-12)
    # Hand value at u = 3: 0.5*3 + 0.3209*2 + 0.0011*1 = 2.1429
    assert abs(pi_output(m, [1.0, 2.0, 3.0])[-1] - 2.1429) < 1e-12


def test_hysteresis_loop_of_table_2_1():
    """On the §2.2 excitation the model is hysteretic: branches differ at the same input."""
    m = PIModel.table_2_1()
    u = decaying_sine(1001)
    y = pi_output(m, u)
    # one full cycle: u(250) ~ u(750) ~ 1.1 V on the rising and falling branches
    k_up, k_dn = 250, 750
    assert abs(u[k_up] - u[k_dn]) < 0.5
    assert y[k_dn] - y[k_up] > 1.0  # descending branch above ascending (counter-clockwise)


def test_pi_step_kernel_callable_from_njit():
    m = PIModel.table_2_1()

    @njit
    def run(u, r, mu, a):
        w = np.zeros(r.shape[0])
        out = np.empty_like(u)
        for k in range(u.shape[0]):
            out[k] = pi_step_kernel(u[k], r, mu, a, w)
        return out

    u = decaying_sine(500)
    r = np.array(m.thresholds)
    mu = np.array(m.weights)
    assert np.all(run(u, r, mu, m.A) == pi_output(m, u))


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        ({"thresholds": [2.0, 1.0], "weights": [0.1, 0.1], "A": 1.0}, "thresholds"),
        ({"thresholds": [-1.0, 1.0], "weights": [0.1, 0.1], "A": 1.0}, "thresholds"),
        ({"thresholds": [1.0, np.nan], "weights": [0.1, 0.1], "A": 1.0}, "thresholds"),
        ({"thresholds": [1.0, 2.0], "weights": [0.1], "A": 1.0}, "weights"),
        ({"thresholds": [1.0, 2.0], "weights": [0.1, np.inf], "A": 1.0}, "weights"),
        ({"thresholds": [1.0, 2.0], "weights": [0.1, 0.1], "A": np.nan}, "A"),
    ],
)
def test_pimodel_validation(kwargs, arg):
    with pytest.raises(ValueError, match=rf"^{arg}:"):
        PIModel(**kwargs)


def test_pi_output_and_stepper_validation():
    m = PIModel.table_2_1()
    with pytest.raises(ValueError, match=r"^u:"):
        pi_output(m, [0.0, np.nan])
    with pytest.raises(ValueError, match=r"^w0:"):
        pi_output(m, [0.0], w0=np.zeros(3))
    with pytest.raises(ValueError, match=r"^model:"):
        pi_output("not a model", [0.0])
    s = PIStepper(m)
    with pytest.raises(ValueError, match=r"^u:"):
        s.step(float("nan"))
    with pytest.raises(ValueError, match=r"^w0:"):
        PIStepper(m, w0=[1.0, 2.0])


def test_frame_round_trip(tmp_path):
    from workbench.hysteresis.inverse import inverse_table
    from workbench.reference import load_table

    m = PIModel.table_2_1()
    assert PIModel.from_frame(m.to_frame()).allclose(m, rtol=0, atol=0)
    inv_df = inverse_table(m)
    path = tmp_path / "inverse.parquet"
    inv_df.to_parquet(path)
    import pandas as pd

    back = pd.read_parquet(path)
    inv = PIModel.from_frame(back, A=inv_df.attrs["A_hat"])
    assert inv.allclose(PIModel.from_frame(inv_df), rtol=0, atol=0)
    assert PIModel.from_frame(load_table("table_2_1_pi_model"), A=0.5).allclose(m)
    with pytest.raises(ValueError, match=r"^A:"):
        PIModel.from_frame(load_table("table_2_1_pi_model"))
    with pytest.raises(ValueError, match=r"^df:"):
        PIModel.from_frame(pd.DataFrame({"x": [1.0]}))
