"""Play operator (Eqs. 1.7-1.8) and stop operator (Eqs. 1.3-1.4), thesis §1.3.2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from workbench.hysteresis.play import play_operator, play_operators, play_update
from workbench.hysteresis.stop import stop_operator, stop_update

finite = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False, allow_infinity=False)
thresh = st.floats(min_value=0.0, max_value=10.0, allow_nan=False, allow_infinity=False)
signal = st.lists(finite, min_size=1, max_size=60)


def refine(u: np.ndarray, extra: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Insert extra[i] points linearly between u[i] and u[i+1]; return (fine, knot indices).

    The inserted points are clipped into [min, max] of their interval so that the refined
    input is monotone between the original samples (and the knots are bit-identical).
    """
    pieces = [u[:1]]
    knots = [0]
    for i in range(u.size - 1):
        m = extra[i % len(extra)] if extra else 0
        a, b = u[i], u[i + 1]
        s = np.arange(1, m + 1) / (m + 1)
        mid = np.clip(a + (b - a) * s, min(a, b), max(a, b))
        pieces.append(mid)
        pieces.append(u[i + 1 : i + 2])
        knots.append(knots[-1] + m + 1)
    return np.concatenate(pieces), np.array(knots)


def test_play_hand_example():
    # r = 1, w0 = 0: rise to 3 (pushed up to 2), back to 2 (inside the gap), down to -1 (-> 0).
    u = np.array([0.5, 3.0, 2.0, 1.5, -1.0, 0.0])
    expected = np.array([0.0, 2.0, 2.0, 2.0, 0.0, 0.0])
    np.testing.assert_array_equal(play_operator(u, 1.0), expected)


def test_play_initial_state_eq_1_7():
    # F(0) = f_r(u(0), w_{-1}): w0 inside the band stays, outside is pulled to the band edge.
    assert play_operator([0.0], 1.0, w0=0.7)[0] == 0.7
    assert play_operator([0.0], 1.0, w0=5.0)[0] == 1.0
    assert play_operator([0.0], 1.0, w0=-5.0)[0] == -1.0


def test_zero_threshold_play_is_identity():
    u = np.sin(np.linspace(0, 20, 300))
    np.testing.assert_array_equal(play_operator(u, 0.0, w0=3.0), u)


@settings(max_examples=200, deadline=None)
@given(signal, thresh, finite)
def test_play_output_within_band(u, r, w0):
    u = np.array(u)
    y = play_operator(u, r, w0)
    assert np.all(y >= u - r) and np.all(y <= u + r)


@settings(max_examples=200, deadline=None)
@given(signal, thresh, finite, st.lists(st.integers(0, 5), min_size=1, max_size=10))
def test_play_rate_independence(u, r, w0, extra):
    """Re-sampling a piecewise-monotone input (linear between samples) changes nothing at
    the knots: the play operator is rate independent (§1.3.2.2)."""
    u = np.array(u)
    fine, knots = refine(u, extra)
    np.testing.assert_array_equal(fine[knots], u)
    np.testing.assert_array_equal(play_operator(fine, r, w0)[knots], play_operator(u, r, w0))


@settings(max_examples=100, deadline=None)
@given(signal, st.lists(thresh, min_size=1, max_size=6, unique=True), finite)
def test_play_operators_matrix_matches_single(u, rs, w0):
    u = np.array(u)
    r = np.sort(np.array(rs))
    w = w0 + np.arange(r.size)  # arbitrary per-operator initial states
    P = play_operators(u, r, w)
    assert P.shape == (u.size, r.size)
    for i in range(r.size):
        np.testing.assert_array_equal(P[:, i], play_operator(u, r[i], w[i]))


def test_play_update_scalar_and_njit_callable():
    @njit
    def run(u, r):
        w = 0.0
        out = np.empty_like(u)
        for k in range(u.shape[0]):
            w = play_update(u[k], r, w)
            out[k] = w
        return out

    u = 5.0 * np.sin(np.linspace(0, 12, 200))
    np.testing.assert_array_equal(run(u, 1.5), play_operator(u, 1.5))
    assert play_update(3.0, 1.0, 0.0) == 2.0
    assert play_update(0.5, 1.0, 0.2) == 0.2


@settings(max_examples=200, deadline=None)
@given(signal, thresh, finite)
def test_stop_is_complement_of_play(u, r, w0):
    """E_r[u; w] = u - F_r[u; w] (Eqs. 1.3-1.4 vs 1.7-1.8) up to rounding."""
    u = np.array(u)
    e = stop_operator(u, r, w0)
    assert np.all(np.abs(e) <= r)
    scale = 1.0 + np.max(np.abs(u)) + abs(w0) + r
    np.testing.assert_allclose(e, u - play_operator(u, r, w0), rtol=0, atol=1e-12 * scale * u.size)


def test_stop_hand_example():
    u = np.array([0.5, 3.0, 2.0, -1.0])
    # E(0) = e_1(0.5 - 0) = 0.5; E(1) = e_1(2.5 + 0.5) = 1; E(2) = e_1(-1 + 1) = 0; E(3) = -1
    np.testing.assert_array_equal(stop_operator(u, 1.0), [0.5, 1.0, 0.0, -1.0])
    assert stop_update(2.5, 1.0, 0.5) == 1.0


@pytest.mark.parametrize(
    ("call", "arg"),
    [
        (lambda: play_operator([0.0, np.nan], 1.0), "u"),
        (lambda: play_operator(np.zeros((2, 2)), 1.0), "u"),
        (lambda: play_operator([], 1.0), "u"),
        (lambda: play_operator([0.0], -1.0), "r"),
        (lambda: play_operator([0.0], 1.0, w0=np.inf), "w0"),
        (lambda: play_operators([0.0], [2.0, 1.0]), "thresholds"),
        (lambda: play_operators([0.0], [1.0, 1.0]), "thresholds"),
        (lambda: play_operators([0.0], [-1.0, 1.0]), "thresholds"),
        (lambda: play_operators([0.0], [1.0, 2.0], w0=[0.0]), "w0"),
        (lambda: stop_operator([0.0], -0.5), "r"),
        (lambda: stop_operator([np.inf], 0.5), "u"),
    ],
)
def test_bad_input_names_argument(call, arg):
    with pytest.raises(ValueError, match=rf"^{arg}:"):
        call()
