"""PI weight fit with fixed thresholds (thesis §2.2, Table 2.1, Appendix A)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from workbench.hysteresis import PIModel, pi_output
from workbench.ident.pi_fit import fit_pi, pi_regressors
from workbench.signals import pi_identification_excitation

SIGMA_UM = 0.01  # displacement-sensor noise for the noisy case


@pytest.fixture(scope="module")
def table_2_1_data():
    """Table 2.1 model driven by the §2.2 excitation (1 ms sampling), from rest."""
    model = PIModel.table_2_1()
    u = pi_identification_excitation().values
    return model, u, pi_output(model, u)


def _x(m: PIModel) -> np.ndarray:
    return np.concatenate([[m.A], m.weights])


@pytest.mark.parametrize("method", ["nnls", "lm"])
def test_recovers_table_2_1_noise_free(table_2_1_data, method):
    """Noise-free data: y = X x_true exactly, every true weight is > 0, so both NNLS and LM
    (mu = p^2) reach x_true; exact algebra up to conditioning (cond X ~ 3e2)."""
    model, u, y = table_2_1_data
    fit = fit_pi(u, y, model.thresholds, method=method)
    assert np.max(np.abs(fit.weights - model.weights)) < 0.005  # the task's criterion
    np.testing.assert_allclose(_x(fit.model), _x(model), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fit.model.thresholds, model.thresholds)
    assert fit.fit_error_percent < 1e-9
    assert fit.n_negative == 0


@pytest.mark.parametrize("method", ["nnls", "lm"])
def test_recovers_table_2_1_with_sensor_noise(table_2_1_data, method):
    """White noise sigma = 0.01 µm on y. With G = X^T X, ||X x - y||^2 = ||x - x_LS||_G^2 +
    const, so NNLS is the G-metric projection of x_LS onto x >= 0; x_true lies in that set,
    so ||x_NNLS - x_true||_G <= ||x_LS - x_true||_G (non-expansive projection). And
    ||x_LS - x_true||_G^2 / sigma^2 ~ chi^2(17). Hence each |x_i - x_true,i| <=
    sqrt(chi2_{1-1e-6}(17)) sigma sqrt((G^-1)_ii) = 7.75 * SE_i <= 0.0049 < 0.005."""
    model, u, y0 = table_2_1_data
    y = y0 + SIGMA_UM * np.random.default_rng(21).standard_normal(y0.size)
    X = pi_regressors(u, model.thresholds)
    G = X.T @ X
    x_true = _x(model)
    x_ls = np.linalg.lstsq(X, y, rcond=None)[0]
    crit = chi2.ppf(1 - 1e-6, df=x_true.size)
    d_ls = x_ls - x_true
    assert d_ls @ G @ d_ls / SIGMA_UM**2 < crit
    comp_bound = np.sqrt(crit) * SIGMA_UM * np.sqrt(np.diag(np.linalg.inv(G)))
    assert comp_bound.max() < 0.005

    fit = fit_pi(u, y, model.thresholds, method=method)
    d = _x(fit.model) - x_true
    assert d @ G @ d <= d_ls @ G @ d_ls * (1 + 1e-9)
    assert np.all(np.abs(d) <= comp_bound)
    assert np.max(np.abs(fit.weights - model.weights)) < 0.005
    assert abs(fit.A - model.A) < 0.005
    assert np.all(_x(fit.model) >= 0)
    # residual rms is the noise level (4 sigma bound on the rms of 15 000 draws)
    assert abs(fit.rms_error_um / SIGMA_UM - 1) < 4 / np.sqrt(2 * y.size) + 17 / y.size


def test_residuals_match_pi_output(table_2_1_data):
    """The returned model reproduces the fit's own prediction through pi_output (Eq. 1.10)."""
    model, u, y0 = table_2_1_data
    y = y0 + SIGMA_UM * np.random.default_rng(5).standard_normal(y0.size)
    fit = fit_pi(u, y, model.thresholds)
    np.testing.assert_allclose(fit.residuals_um, y - pi_output(fit.model, u), rtol=0, atol=1e-12)
    ptp = np.ptp(y)
    assert fit.fit_error_percent == pytest.approx(100 * np.max(np.abs(fit.residuals_um)) / ptp)


def test_nonnegativity_handling_with_a_negative_true_weight(table_2_1_data):
    """A plant with one negative weight: NNLS and LM (mu = p^2) keep every weight >= 0 and
    approach the same constrained optimum; unconstrained LM recovers the negative weight and
    reports it in n_negative."""
    base, u, _ = table_2_1_data
    w = np.array(base.weights)
    w[3] = -0.05
    plant = PIModel(base.thresholds, w, base.A)
    y = pi_output(plant, u)
    nn = fit_pi(u, y, base.thresholds, "nnls")
    sq = fit_pi(u, y, base.thresholds, "lm", lm_nonnegative="square", max_nfev=200)
    free = fit_pi(u, y, base.thresholds, "lm", lm_nonnegative="none")
    assert nn.n_negative == 0 and sq.n_negative == 0
    assert np.all(nn.weights >= 0) and np.all(sq.weights >= 0)
    assert nn.weights[3] == 0.0
    cost_nn = np.sum(nn.residuals_um**2)
    cost_sq = np.sum(sq.residuals_um**2)
    assert cost_sq >= cost_nn * (1 - 1e-9)  # NNLS is the constrained optimum
    # LM(p^2) gets there, slowly at the bound (gradient ~ p -> 0): ~3e-6 after 200 evaluations
    assert cost_sq <= cost_nn * (1 + 1e-4)
    assert free.n_negative == 1
    np.testing.assert_allclose(_x(free.model), _x(plant), rtol=0, atol=1e-9)


def test_bad_input_names_the_argument(table_2_1_data):
    model, u, y = table_2_1_data
    r = model.thresholds
    with pytest.raises(ValueError, match="^thresholds:"):
        fit_pi(u, y, r[::-1])
    with pytest.raises(ValueError, match="^thresholds:"):
        fit_pi(u, y, np.array([1.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match="^thresholds:"):
        fit_pi(u, y, np.array([-1.0, 1.0]))
    with pytest.raises(ValueError, match="^y:"):
        fit_pi(u, y[:-1], r)
    u_nan = u.copy()
    u_nan[10] = np.nan
    with pytest.raises(ValueError, match="^u:"):
        fit_pi(u_nan, y, r)
    with pytest.raises(ValueError, match="^u:"):
        fit_pi(u.reshape(-1, 5), y.reshape(-1, 5), r)
    with pytest.raises(ValueError, match="^method:"):
        fit_pi(u, y, r, method="gauss-newton")
    with pytest.raises(ValueError, match="^u:"):
        fit_pi(u[:10], y[:10], r)  # fewer samples than parameters
    with pytest.raises(ValueError, match="^thresholds: .*rank deficient.*r = 3 V never moves"):
        fit_pi(0.1 * u, 0.1 * y, r)  # amplitude 2.2 V never reaches r >= 3: rank deficient
    with pytest.raises(ValueError, match="^w0:"):
        fit_pi(u, y, r, w0=np.zeros(3))
    with pytest.raises(ValueError, match="^x0:"):
        fit_pi(u, y, r, method="lm", x0=np.ones(5))
    x0 = np.ones(r.size + 1)
    x0[2] = 0.0  # x = p**2: a zero start has a zero Jacobian column and would stay 0
    with pytest.raises(ValueError, match="^x0: must be positive"):
        fit_pi(u, y, r, method="lm", x0=x0)
    with pytest.raises(ValueError, match="^lm_nonnegative:"):
        fit_pi(u, y, r, method="lm", lm_nonnegative="abs")
