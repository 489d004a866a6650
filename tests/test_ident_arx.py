"""ARX model and least squares (thesis §3.2, Eqs. 3.1-3.5, Table 3.1; ERRATA 2)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import arx_regressors, fit_arx_ls, validate_arx

# (na, nb, nk, a, b): stable true models of several orders and delays.
TRUE_MODELS = [
    (2, 2, 1, (-0.9549, -0.01666), (0.02623, 0.007647)),  # Table 3.1 (ERRATA 2 sign)
    (1, 1, 1, (-0.8,), (0.5,)),
    (3, 2, 2, (-1.2, 0.5, -0.06), (0.3, -0.1)),
    (2, 3, 3, (-1.5, 0.7), (0.2, 0.1, -0.05)),
    (0, 3, 1, (), (0.4, 0.2, 0.1)),  # FIR
]


def _white_input(n: int, seed: int) -> np.ndarray:
    return 5.0 * np.random.default_rng(seed).standard_normal(n)


@pytest.mark.parametrize(("na", "nb", "nk", "a", "b"), TRUE_MODELS)
def test_ls_recovers_noise_free_parameters(na, nb, nk, a, b):
    """Eq. (3.5): noise-free ARX data satisfy Phi theta = Y exactly, so LS returns theta."""
    true = ARXModel(a=a, b=b, nk=nk)
    u = _white_input(3000, seed=na * 100 + nb * 10 + nk)
    y = true.simulate(u)
    fit = fit_arx_ls(u, y, na=na, nb=nb, nk=nk)
    np.testing.assert_allclose(fit.theta, true.theta, rtol=0, atol=1e-9)
    assert fit.model.nk == nk and fit.model.na == na and fit.model.nb == nb
    assert fit.validation.sim_rmse_um < 1e-9 * np.std(y)
    assert fit.info["rank"] == na + nb


def _equation_error_data(model: ARXModel, u: np.ndarray, e: np.ndarray) -> np.ndarray:
    """A(q) y = B(q) u + e: the white equation error e makes LS unbiased."""
    num, den = model.transfer_function()
    return scipy.signal.lfilter(num, den, u) + scipy.signal.lfilter([1.0], den, e)


@pytest.mark.parametrize(("na", "nb", "nk", "a", "b"), TRUE_MODELS[:4])
def test_ls_noisy_within_four_standard_errors(na, nb, nk, a, b):
    """Equation-error noise (white e in A y = B u + e): LS is unbiased with covariance
    sigma^2 (Phi^T Phi)^-1; each parameter lies within 4 standard errors (fixed seed)."""
    true = ARXModel(a=a, b=b, nk=nk)
    rng = np.random.default_rng(7 + na + nb + nk)
    u = 5.0 * rng.standard_normal(5000)
    e = 0.05 * rng.standard_normal(5000)
    y = _equation_error_data(true, u, e)
    fit = fit_arx_ls(u, y, na=na, nb=nb, nk=nk)
    z = (fit.theta - true.theta) / fit.theta_std
    assert np.all(np.abs(z) < 4.0), z
    # the residual variance estimates the equation-error variance: chi^2 bound, 4 sigma
    N = fit.n_used
    assert abs(fit.sigma2 / 0.05**2 - 1.0) < 4.0 * np.sqrt(2.0 / N)


def test_ls_standard_errors_are_calibrated():
    """Monte Carlo: the spread of LS estimates over 200 noise draws matches the reported
    standard error. The sample std of 200 draws has relative std ~ 1/sqrt(400) = 5 %, so the
    ratio must lie within 1 +/- 0.2 (4 sigma)."""
    true = ARXModel.table_3_1()
    rng = np.random.default_rng(11)
    u = 5.0 * rng.standard_normal(2000)
    est, se = [], []
    for _ in range(200):
        y = _equation_error_data(true, u, 0.05 * rng.standard_normal(u.size))
        fit = fit_arx_ls(u, y)
        est.append(fit.theta)
        se.append(fit.theta_std)
    ratio = np.std(est, axis=0, ddof=1) / np.mean(se, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.2), ratio


def test_simulate_matches_lfilter_and_initial_conditions():
    """simulate() evaluates Eq. (3.2) literally; lfilter (direct form II transposed) agrees to
    rounding, including non-zero past values via lfiltic."""
    m = ARXModel(a=(-1.2, 0.5, -0.06), b=(0.3, -0.1), nk=2)
    u = _white_input(2000, 3)
    num, den = m.transfer_function()
    y = m.simulate(u)
    np.testing.assert_allclose(y, scipy.signal.lfilter(num, den, u), rtol=0, atol=1e-12)
    y0 = np.array([0.3, -0.2, 0.7])  # y(-3), y(-2), y(-1)
    u0 = np.array([0.5, 1.0, -2.0])  # u(-3), u(-2), u(-1)
    zi = scipy.signal.lfiltic(num, den, y0[::-1], u0[::-1])
    ref, _ = scipy.signal.lfilter(num, den, u, zi=zi)
    np.testing.assert_allclose(m.simulate(u, y0=y0, u0=u0), ref, rtol=0, atol=1e-12)


def test_predict_one_step_equals_regression():
    """One-step prediction is phi(k)^T theta (Eq. 3.2) with the measured past."""
    m = ARXModel(a=(-1.5, 0.7), b=(0.2, 0.1, -0.05), nk=3)
    rng = np.random.default_rng(5)
    u = rng.standard_normal(500)
    y = rng.standard_normal(500)
    Phi, Y, n0 = arx_regressors(u, y, 2, 3, 3)
    assert n0 == m.n_warmup == 5
    yp = m.predict_one_step(u, y)
    np.testing.assert_allclose(yp[n0:], Phi @ m.theta, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(Y, y[n0:])


def test_table_3_1_and_errata_2_sign():
    """Table 3.1; ERRATA 2: a2 = -0.01666 by default (DC gain 1.19 µm/V), +0.01666 as printed
    (0.55 µm/V); the sign is recorded in ``source``."""
    m = ARXModel.table_3_1()
    assert m.a == (-0.9549, -0.01666) and m.b == (0.02623, 0.007647) and m.nk == 1
    assert m.dt_s == 0.0005
    assert "a2_sign=-1" in m.source
    assert m.dc_gain == pytest.approx(0.033877 / 0.02844, rel=1e-12)
    assert round(m.dc_gain, 2) == 1.19
    p = ARXModel.table_3_1(a2_sign=+1)
    assert p.a[1] == 0.01666 and "a2_sign=+1" in p.source
    assert round(p.dc_gain, 2) == 0.55
    # both are stable; the default's poles are 0.972 and -0.0171
    np.testing.assert_allclose(np.sort(m.poles.real), [-0.017139, 0.972039], atol=1e-6)
    assert m.is_stable and p.is_stable
    with pytest.raises(ValueError, match="^a2_sign:"):
        ARXModel.table_3_1(a2_sign=0)


def test_dc_gain_equals_step_response_limit():
    m = ARXModel.table_3_1()
    y = m.simulate(np.ones(4000))  # time constant ~ 35 samples: settled to 1e-40
    assert y[-1] == pytest.approx(m.dc_gain, rel=1e-12)


def test_theta_mapping_roundtrip():
    """theta = [-a, b] (the Eq. 4.22 ordering); from_theta inverts .theta exactly."""
    m = ARXModel.table_3_1()
    np.testing.assert_array_equal(m.theta, [0.9549, 0.01666, 0.02623, 0.007647])
    assert ARXModel.from_theta(m.theta) == m


def test_validate_arx_metrics_on_known_offset():
    """validate_arx: simulation from the data's own first samples; a constant offset c in
    the data gives an RMSE of exactly |c| for an FIR model (no feedback of the offset)."""
    m = ARXModel(a=(), b=(0.5, 0.25), nk=1)
    u = _white_input(1000, 9)
    y = m.simulate(u) + 0.1
    v = validate_arx(m, u, y)
    assert v.n_warmup == 2
    assert v.sim_rmse_um == pytest.approx(0.1, rel=1e-12)
    assert v.one_step_rmse_um == pytest.approx(0.1, rel=1e-12)
    yy = y[2:]
    assert v.sim_max_error_percent_range == pytest.approx(10.0 / np.ptp(yy), rel=1e-12)
    np.testing.assert_array_equal(v.y_sim_um[:2], y[:2])


def test_validation_starts_from_data_initial_conditions():
    """A record that does not start at rest is still reproduced exactly by the true model."""
    m = ARXModel.table_3_1()
    u = _white_input(3000, 4)
    y_full = m.simulate(u)
    v = validate_arx(m, u[1000:], y_full[1000:])
    assert v.sim_rmse_um < 1e-12
    assert v.fit_percent > 100 - 1e-9


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


def test_bad_input_names_the_argument():
    u = _white_input(200, 1)
    y = ARXModel.table_3_1().simulate(u)
    with pytest.raises(ValueError, match="^u:"):
        fit_arx_ls(u.reshape(20, 10), y)
    y_nan = y.copy()
    y_nan[5] = np.nan
    with pytest.raises(ValueError, match="^y:"):
        fit_arx_ls(u, y_nan)
    with pytest.raises(ValueError, match="^y:"):
        fit_arx_ls(u, y[:-1])
    with pytest.raises(ValueError, match="^na:"):
        fit_arx_ls(u, y, na=-1)
    with pytest.raises(ValueError, match="^nb:"):
        fit_arx_ls(u, y, nb=0)
    with pytest.raises(ValueError, match="^nk:"):
        fit_arx_ls(u, y, nk=0)
    with pytest.raises(ValueError, match="^nk:"):
        fit_arx_ls(u, y, nk=1.5)
    with pytest.raises(ValueError, match="^y:"):
        fit_arx_ls(u[:6], y[:6])  # 4 rows for 4 parameters: no residual degree of freedom
    with pytest.raises(ValueError, match="^u:"):
        fit_arx_ls(np.zeros(200), y)  # not persistently exciting
    with pytest.raises(ValueError, match="^dt_s:"):
        fit_arx_ls(u, y, dt_s=0.0)
    with pytest.raises(ValueError, match="^b:"):
        ARXModel(a=(0.1,), b=())
    with pytest.raises(ValueError, match="^a:"):
        ARXModel(a=(np.nan,), b=(1.0,))
    with pytest.raises(ValueError, match="^nk:"):
        ARXModel(a=(0.1,), b=(1.0,), nk=0)
    with pytest.raises(ValueError, match="^y0:"):
        ARXModel.table_3_1().simulate(u, y0=[1.0])
    with pytest.raises(ValueError, match="^u0:"):
        ARXModel.table_3_1().simulate(u, u0=[1.0])
    with pytest.raises(ValueError, match="^model:"):
        validate_arx("table 3.1", u, y)
    with pytest.raises(ValueError, match="^theta:"):
        ARXModel.from_theta([1.0, 2.0, 3.0])
