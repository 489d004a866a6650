"""Bouc-Wen models: pseudo discrete-time (5.7)/(5.10), continuous (5.1)-(5.2), Fig. 5.1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from workbench.hysteresis.bouc_wen import (
    ContinuousBoucWenParams,
    PseudoBoucWenParams,
    PseudoBoucWenStepper,
    figure_5_1_input,
    pseudo_bouc_wen,
    pseudo_bouc_wen_update,
    pseudo_derivative,
    simulate_bouc_wen,
)

# ---------------------------------------------------------------- pseudo discrete-time


def test_hand_computed_first_samples():
    """Eq. (5.10) with u_x(k) = (u(k) - lambda u(k-1))/dt (Eq. 5.7), evaluated by hand."""
    p = PseudoBoucWenParams(alpha=0.5, beta=0.2, gamma=-0.1, lam=0.9, vartheta=0.8, dt_s=0.1)
    u = [1.0, 0.5]
    y = pseudo_bouc_wen(p, u, y0=2.0, u_prev=0.0)
    ux0 = (1.0 - 0.9 * 0.0) / 0.1  # 10
    y0 = 0.5 * ux0 - 0.2 * abs(ux0) * 2.0 + 0.1 * ux0 * 2.0 + 0.8 * 2.0  # 5 - 4 + 2 + 1.6
    ux1 = (0.5 - 0.9 * 1.0) / 0.1  # -4
    y1 = 0.5 * ux1 - 0.2 * abs(ux1) * y0 + 0.1 * ux1 * abs(y0) + 0.8 * y0
    assert abs(y[0] - 4.6) < 1e-12 and abs(y0 - 4.6) < 1e-12
    assert abs(y[1] - y1) < 1e-12
    np.testing.assert_allclose(pseudo_derivative(u, 0.9, 0.1), [ux0, ux1], rtol=1e-14)


@st.composite
def pbw_params(draw):
    return PseudoBoucWenParams(
        alpha=draw(st.floats(1e-5, 0.01)),
        beta=draw(st.floats(-0.002, 0.002)),
        gamma=draw(st.floats(-0.002, 0.002)),
        lam=draw(st.floats(0.9, 0.99999)),
        vartheta=draw(st.floats(0.9, 0.99999)),
        dt_s=draw(st.sampled_from([0.0005, 0.001])),
    )


@settings(max_examples=100, deadline=None)
@given(
    pbw_params(),
    st.lists(st.floats(-2, 2), min_size=1, max_size=200),
    st.floats(-1, 1),
    st.floats(-1, 1),
)
def test_stepper_equals_whole_sequence_bitwise(p, u, y0, u_prev):
    y = pseudo_bouc_wen(p, u, y0=y0, u_prev=u_prev)
    s = PseudoBoucWenStepper(p, y0=y0, u_prev=u_prev)
    ys = np.array([s.step(x) for x in u])
    assert np.all(ys == y)
    assert s.state == (y[-1], u[-1])
    ux = pseudo_derivative(u, p.lam, p.dt_s, u_prev)
    assert s.diagnostics["u_x"] == ux[-1]
    s.reset()
    assert np.all(np.array([s.step(x) for x in u]) == y)


def test_update_kernel_matches():
    p = PseudoBoucWenParams.figure_5_1()
    u = figure_5_1_input(50)
    y = pseudo_bouc_wen(p, u)
    y_prev, u_prev = 0.0, 0.0
    for k in range(u.size):
        y_prev = pseudo_bouc_wen_update(
            u[k], u_prev, y_prev, p.alpha, p.beta, p.gamma, p.lam, p.vartheta, p.dt_s
        )
        u_prev = u[k]
        assert y_prev == y[k]


def _shoelace(x: np.ndarray, y: np.ndarray) -> float:
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


@pytest.mark.parametrize("period", [10, 15, 19])
def test_figure_5_1_closed_hysteresis_loop(period):
    """Fig. 5.1: alpha=0.0009, beta=0.0005, gamma=-0.0001, lambda=vartheta=0.9995, 5 Hz input
    at dt = 0.001 s (200 samples a period). Over one late period the (u, y) curve
    (i) returns to its start within the input's own decay over that period (<= 7 % of the
    output range: 1/(1 + 0.001 k) drops by 5-7 % over 200 samples at k = 2000..3800),
    (ii) encloses a non-zero area (>= 1 % of its bounding box), and (iii) has different
    ascending and descending branches at u = 0 (gap >= 1 % of the output range)."""
    p = PseudoBoucWenParams.figure_5_1()
    assert p.dt_s == 0.001
    u = figure_5_1_input(4000)
    y = pseudo_bouc_wen(p, u)
    a = 200 * period
    uu, yy = u[a : a + 201], y[a : a + 201]
    span = np.ptp(yy)
    assert span > 0.1  # a real response, not a flat line
    assert abs(yy[-1] - yy[0]) <= 0.07 * span  # (i)
    area = _shoelace(uu, yy)
    assert abs(area) >= 0.01 * np.ptp(uu) * span  # (ii)
    # (iii) u(a) = u(a + 100) = 0 (sin of multiples of pi): rising vs falling branch
    assert abs(uu[0]) < 1e-12 and abs(uu[100]) < 1e-12
    assert abs(yy[0] - yy[100]) >= 0.01 * span
    # the output stays bounded (the model is stable for these parameters)
    assert np.abs(y).max() < 1.0


def test_pseudo_bouc_wen_validation():
    ok = dict(alpha=0.001, beta=0.0005, gamma=-0.0001)
    for bad, arg in [
        (dict(lam=0.0), "lam"),
        (dict(lam=1.0), "lam"),
        (dict(vartheta=1.2), "vartheta"),
        (dict(vartheta=0.0), "vartheta"),
        (dict(dt_s=0.0), "dt_s"),
        (dict(dt_s=-0.001), "dt_s"),
        (dict(alpha=0.0), "alpha"),
        (dict(beta=np.nan), "beta"),
        (dict(gamma=np.inf), "gamma"),
    ]:
        with pytest.raises(ValueError, match=rf"^{arg}:"):
            PseudoBoucWenParams(**{**ok, **bad})
    p = PseudoBoucWenParams(**ok)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.alpha = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match=r"^u:"):
        pseudo_bouc_wen(p, [0.0, np.nan])
    with pytest.raises(ValueError, match=r"^y0:"):
        pseudo_bouc_wen(p, [0.0], y0=np.inf)
    with pytest.raises(ValueError, match=r"^params:"):
        pseudo_bouc_wen({"alpha": 1}, [0.0])
    with pytest.raises(ValueError, match=r"^u:"):
        PseudoBoucWenStepper(p).step(float("nan"))
    with pytest.raises(ValueError, match=r"^n_samples:"):
        figure_5_1_input(0)


# ---------------------------------------------------------------- continuous


def _reference_solution(params, t, u, z0):
    """DOP853, rtol 1e-12, interval by interval with du/dt constant (piecewise-linear u)."""
    z = np.empty_like(u)
    z[0] = z0
    a, b, g, n = params.alpha_m, params.beta_m, params.gamma_m, params.n

    for k in range(t.size - 1):
        ud = (u[k + 1] - u[k]) / (t[k + 1] - t[k])

        def rhs(_t, zz, ud=ud):
            s = zz[0]
            zn = abs(s) ** n
            return [a * ud - b * abs(ud) * np.sign(s) * zn - g * ud * zn]

        sol = solve_ivp(rhs, (t[k], t[k + 1]), [z[k]], method="DOP853", rtol=1e-12, atol=1e-14)
        z[k + 1] = sol.y[0, -1]
    return z


@pytest.mark.parametrize("n", [1.0, 2.0, 1.5])
def test_continuous_rk4_matches_fine_reference(n):
    params = ContinuousBoucWenParams(mu=0.4, k=1.2, alpha_m=1.0, beta_m=0.3, gamma_m=0.1, n=n)
    t = np.arange(0.0, 0.6, 0.001)
    u = 3.0 * np.sin(2 * np.pi * 2.0 * t) * (1 - 0.5 * t)
    y, z = simulate_bouc_wen(params, t, u, z0=0.1)
    z_ref = _reference_solution(params, t, u, 0.1)
    assert np.abs(z - z_ref).max() <= 1e-6
    np.testing.assert_allclose(y, 0.4 * 1.2 * u + 0.6 * 1.2 * z, rtol=1e-15, atol=1e-15)


def test_continuous_n1_closed_form_on_rising_input():
    """n = 1, du/dt > 0, z >= 0: dz/du = alpha - (beta + gamma) z, so
    z(u) = alpha/c + (z0 - alpha/c) exp(-c (u - u0)), c = beta + gamma."""
    a, b, g = 1.0, 0.6, 0.2
    params = ContinuousBoucWenParams(mu=0.5, k=1.0, alpha_m=a, beta_m=b, gamma_m=g)
    t = np.arange(0.0, 1.0, 0.001)
    u = 5.0 * t**2  # rising (non-uniform rate)
    _, z = simulate_bouc_wen(params, t, u, z0=0.2)
    c = b + g
    exact = a / c + (0.2 - a / c) * np.exp(-c * (u - u[0]))
    assert np.abs(z - exact).max() <= 1e-6


def test_continuous_rate_independence():
    """Bouc-Wen is rate independent: a time-warped input gives the same z at the knots."""
    params = ContinuousBoucWenParams(mu=0.3, k=1.0, alpha_m=1.0, beta_m=0.4, gamma_m=0.2)
    t = np.arange(0.0, 1.0, 0.001)
    u = 2.0 * np.sin(2 * np.pi * 3 * t)
    _, z1 = simulate_bouc_wen(params, t, u)
    _, z2 = simulate_bouc_wen(params, 7.0 * t**1.5 + 0.1 * t, u)  # same path, other timing
    assert np.abs(z1 - z2).max() <= 1e-6
    # and it is hysteretic: rising and falling branches differ at u = 0
    assert abs(z1[0] - z1[166]) > 1e-2


def test_continuous_validation():
    ok = dict(mu=0.5, k=1.0, alpha_m=1.0, beta_m=0.5, gamma_m=0.1)
    for bad, arg in [
        (dict(mu=1.5), "mu"),
        (dict(k=0.0), "k"),
        (dict(n=0.0), "n"),
        (dict(alpha_m=np.nan), "alpha_m"),
    ]:
        with pytest.raises(ValueError, match=rf"^{arg}:"):
            ContinuousBoucWenParams(**{**ok, **bad})
    p = ContinuousBoucWenParams(**ok)
    with pytest.raises(ValueError, match=r"^t_s:"):
        simulate_bouc_wen(p, [0.0, 0.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match=r"^u:"):
        simulate_bouc_wen(p, [0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match=r"^substeps:"):
        simulate_bouc_wen(p, [0.0, 1.0], [0.0, 1.0], substeps=0)
    with pytest.raises(ValueError, match=r"^params:"):
        simulate_bouc_wen(None, [0.0, 1.0], [0.0, 1.0])
