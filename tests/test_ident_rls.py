"""Recursive least squares, Eqs. (4.20)-(4.21) in standard form (ERRATA), §4.3.2 defaults."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import arx_regressors, fit_arx_ls
from workbench.ident.rls import RLS, rls_run


def _noisy_arx_record(n: int = 4000, seed: int = 2):
    """Table 3.1 plant with white equation error (so batch LS is the natural target)."""
    m = ARXModel.table_3_1()
    rng = np.random.default_rng(seed)
    u = 5.0 * rng.standard_normal(n)
    num, den = m.transfer_function()
    y = scipy.signal.lfilter(num, den, u) + scipy.signal.lfilter(
        [1.0], den, 0.05 * rng.standard_normal(n)
    )
    return m, u, y


def test_stepper_equals_whole_sequence_exactly():
    """The per-sample RLS and rls_run share one njit kernel: identical bit for bit."""
    _, u, y = _noisy_arx_record(1500)
    Phi, Y, _ = arx_regressors(u, y)
    for lam in (1.0, 0.97):
        est = RLS.thesis_ampc(forgetting=lam)
        hist, errs, traces = [], [], []
        for k in range(Y.size):
            hist.append(est.update(Phi[k], Y[k]))
            errs.append(est.diagnostics["prediction_error"])
            traces.append(est.diagnostics["trace_P"])
        run = rls_run(Phi, Y, [0.2] * 4, 0.1, forgetting=lam)
        assert np.array_equal(np.array(hist), run.theta_hat)
        assert np.array_equal(np.array(errs), run.prediction_error)
        assert np.array_equal(np.array(traces), run.trace_P)
        assert np.array_equal(est.P, run.P)


def test_rls_is_regularised_least_squares():
    """With lambda = 1, RLS after N samples is exactly the minimiser of
    ||Y - Phi theta||^2 + (theta - theta0)^T P0^-1 (theta - theta0), i.e.
    theta_N = (P0^-1 + Phi^T Phi)^-1 (P0^-1 theta0 + Phi^T Y). Exact algebra: only rounding
    accumulated over 4000 recursions separates them (observed ~1e-13 relative)."""
    _, u, y = _noisy_arx_record()
    Phi, Y, _ = arx_regressors(u, y)
    th0 = np.full(4, 0.2)
    for p0 in (0.1, 1.0, 1e3, 1e6):
        run = rls_run(Phi, Y, th0, p0)
        reg = np.linalg.solve(np.eye(4) / p0 + Phi.T @ Phi, th0 / p0 + Phi.T @ Y)
        assert np.linalg.norm(run.theta_final - reg) <= 1e-10 * np.linalg.norm(reg)
        P_exact = np.linalg.inv(np.eye(4) / p0 + Phi.T @ Phi)
        np.testing.assert_allclose(run.P, P_exact, rtol=1e-8, atol=0)


def test_rls_converges_to_batch_ls_with_derived_bound():
    """From the identity above, theta_RLS - theta_LS = (I/p0 + G)^-1 (theta0 - theta_LS) / p0
    with G = Phi^T Phi, so ||theta_RLS - theta_LS|| <= ||theta0 - theta_LS|| / (1 + p0
    lambda_min(G)): the whole difference is due to the prior P0 = p0 I. With p0 = 1e6 the
    bound is ~1e-7 here; rounding adds ~1e-13 (the 1e-10 relative tolerance of the identity
    test above)."""
    _, u, y = _noisy_arx_record()
    Phi, Y, _ = arx_regressors(u, y)
    ls = fit_arx_ls(u, y).theta
    th0 = np.full(4, 0.2)
    G = Phi.T @ Phi
    lam_min = np.linalg.eigvalsh(G)[0]
    for p0 in (1e3, 1e6):
        bound = np.linalg.norm(th0 - ls) / (1 + p0 * lam_min)
        delta = rls_run(Phi, Y, th0, p0).theta_final - ls
        assert np.linalg.norm(delta) <= bound + 1e-12
        # the difference is exactly the prior's pull, (I/p0 + G)^-1 (theta0 - theta_LS) / p0
        pull = np.linalg.solve(np.eye(4) / p0 + G, (th0 - ls) / p0)
        assert np.linalg.norm(delta - pull) <= 1e-10 * np.linalg.norm(ls)
    assert bound < 1e-6


def test_forgetting_tracks_a_parameter_jump():
    """theta switches at k = 2000 (noise-free data). With lambda = 0.98 the old data's weight
    after m samples is 0.98^m (1.7e-9 at m = 1000), so the estimate is within 1e-6 of the new
    parameters; lambda = 1 keeps averaging and stays visibly off."""
    before = ARXModel(a=(-0.9549, -0.01666), b=(0.02623, 0.007647))
    after = ARXModel(a=(-0.9, -0.05), b=(0.04, 0.01))
    rng = np.random.default_rng(8)
    u = 5.0 * rng.standard_normal(3000)
    y1 = before.simulate(u[:2000])
    y2 = after.simulate(u[2000:], y0=y1[-2:], u0=u[1998:2000])
    u_all, y_all = u, np.concatenate([y1, y2])
    Phi, Y, n0 = arx_regressors(u_all, y_all)
    jump = 2000 - n0
    tracked = rls_run(Phi, Y, [0.2] * 4, 1e3, forgetting=0.98)
    frozen = rls_run(Phi, Y, [0.2] * 4, 1e3, forgetting=1.0)
    np.testing.assert_allclose(tracked.theta_hat[jump - 1], before.theta, atol=1e-6)
    np.testing.assert_allclose(tracked.theta_hat[jump + 998], after.theta, atol=1e-6)
    assert np.max(np.abs(frozen.theta_hat[-1] - after.theta)) > 1e-3


def test_thesis_ampc_defaults_and_reset():
    """§4.3.2: theta_hat(0) = [0.2]*4, P(-1) = 0.1 I, lambda = 1."""
    est = RLS.thesis_ampc()
    np.testing.assert_array_equal(est.theta_hat, [0.2] * 4)
    np.testing.assert_array_equal(est.P, 0.1 * np.eye(4))
    assert est.forgetting == 1.0
    phi = np.array([1.0, 0.5, 2.0, -1.0])
    th = est.update(phi, 3.0)
    d = est.diagnostics
    assert d["prediction_error"] == pytest.approx(3.0 - phi @ np.full(4, 0.2), rel=1e-15)
    assert d["denominator"] == pytest.approx(1.0 + 0.1 * phi @ phi, rel=1e-15)
    assert d["trace_P"] == pytest.approx(np.trace(est.P), rel=1e-15)
    # Eq. (4.20) by hand
    np.testing.assert_allclose(th, 0.2 + 0.1 * phi * d["prediction_error"] / d["denominator"])
    th[0] = 99.0  # update returned a copy
    assert est.theta_hat[0] != 99.0
    est.reset()
    np.testing.assert_array_equal(est.theta_hat, [0.2] * 4)
    np.testing.assert_array_equal(est.P, 0.1 * np.eye(4))
    assert est.k == 0


def test_as_arx_sign_mapping():
    """phi = [y(k-1), y(k-2), u(k-1), u(k-2)] (Eq. 4.22) estimates [-a1, -a2, b1, b2] of
    Eq. (3.1): on noise-free Table 3.1 data with a large P0, RLS returns Table 3.1."""
    m = ARXModel.table_3_1()
    u = 5.0 * np.random.default_rng(4).standard_normal(2000)
    Phi, Y, _ = arx_regressors(u, m.simulate(u))
    est = RLS(np.zeros(4), 1e8)
    for k in range(Y.size):
        est.update(Phi[k], Y[k])
    got = est.as_arx()
    np.testing.assert_allclose(got.a, m.a, atol=1e-7)
    np.testing.assert_allclose(got.b, m.b, atol=1e-7)
    np.testing.assert_allclose(est.theta_hat, [0.9549, 0.01666, 0.02623, 0.007647], atol=1e-7)


def test_bad_input_names_the_argument_and_keeps_state():
    est = RLS.thesis_ampc()
    with pytest.raises(ValueError, match="^phi:"):
        est.update(np.ones(3), 1.0)
    with pytest.raises(ValueError, match="^phi:"):
        est.update([1.0, np.nan, 0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="^y:"):
        est.update(np.ones(4), np.inf)
    np.testing.assert_array_equal(est.theta_hat, [0.2] * 4)
    np.testing.assert_array_equal(est.P, 0.1 * np.eye(4))
    with pytest.raises(ValueError, match="^forgetting:"):
        RLS(np.zeros(2), 1.0, forgetting=0.0)
    with pytest.raises(ValueError, match="^forgetting:"):
        RLS(np.zeros(2), 1.0, forgetting=1.5)
    with pytest.raises(ValueError, match="^P0:"):
        RLS(np.zeros(2), -1.0)
    with pytest.raises(ValueError, match="^P0:"):
        RLS(np.zeros(2), np.eye(3))
    with pytest.raises(ValueError, match="^P0:"):
        RLS(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]))  # indefinite
    with pytest.raises(ValueError, match="^theta0:"):
        RLS([0.0, np.nan], 1.0)
    with pytest.raises(ValueError, match="^Phi:"):
        rls_run(np.ones((5, 3)), np.ones(5), np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="^y:"):
        rls_run(np.ones((5, 4)), np.ones(4), np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="^Phi:"):
        rls_run(np.full((5, 4), np.nan), np.ones(5), np.zeros(4), 1.0)
