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


# --- beyond the thesis (issue 12): bias, invertibility by construction, honest errors -----

R16 = np.arange(1.0, 17.0)


def _sine(amp=20.0, n=4000):
    k = np.arange(n)
    return amp * (1 - 0.5 * k / n) * np.sin(2 * np.pi * k / 1000.0)


def test_bias_is_recovered_exactly_on_noise_free_data():
    plant = PIModel(R16, PIModel.table_2_1().weights, 0.5, bias=3.0)
    u = _sine()
    y = pi_output(plant, u)
    fit = fit_pi(u, y, R16, bias=True)
    assert fit.model.bias == pytest.approx(3.0, abs=1e-9)
    np.testing.assert_allclose(_x(fit.model), _x(plant), rtol=0, atol=1e-9)
    assert fit.rms_error_um < 1e-9 and fit.invertible
    without = fit_pi(u, y, R16)
    assert without.model.bias == 0.0 and without.rms_error_um > 0.1


def test_nnls_gain_floor_makes_the_fit_invertible_and_zero_floor_warns():
    """A plant whose best non-negative fit has A = 0 (issue 12: "returns A = 0 without a
    word"): with the default floor A sits exactly on it; with min_A = 0 the fit is not
    invertible and says so."""
    from workbench.hysteresis.inverse import inverse_pi
    from workbench.ident.pi_fit import MIN_GAIN_FRACTION, NonInvertibleFitWarning

    plant = PIModel(R16, PIModel.table_2_1().weights + 0.05, -0.05)
    u = _sine()
    y = pi_output(plant, u)
    with pytest.warns(NonInvertibleFitWarning, match="no inverse"):
        plain = fit_pi(u, y, R16, min_A=0.0)
    assert plain.model.A == 0.0 and not plain.invertible
    floor = MIN_GAIN_FRACTION * np.ptp(y) / np.ptp(u)
    fit = fit_pi(u, y, R16)
    assert fit.model.A == pytest.approx(floor, rel=1e-12)
    assert fit.invertible and fit.info["min_A"] == pytest.approx(floor)
    inverse_pi(fit.model)  # has an inverse
    assert fit.rms_error_um >= plain.rms_error_um  # the constraint costs a little fit


def test_unconstrained_fit_stays_available_and_warns_when_not_invertible():
    from workbench.ident.pi_fit import NonInvertibleFitWarning

    plant = PIModel(R16, PIModel.table_2_1().weights + 0.05, -0.05)
    u = _sine()
    y = pi_output(plant, u)
    with pytest.warns(NonInvertibleFitWarning):
        free = fit_pi(u, y, R16, method="ls")
    assert free.model.A == pytest.approx(-0.05, abs=1e-9) and not free.invertible
    with pytest.warns(NonInvertibleFitWarning):
        biased = fit_pi(u, y, R16, method="ls", bias=True)  # A < 0 is what the data say
    assert not biased.invertible and biased.model.bias == pytest.approx(0.0, abs=1e-9)


def test_rank_deficiency_names_each_offending_threshold_and_why():
    u = 150.0 * np.sin(2 * np.pi * np.arange(5000) / 1000.0)
    y = pi_output(PIModel(R16, PIModel.table_2_1().weights, 0.5), u / 10)
    with pytest.raises(ValueError) as err:
        fit_pi(u, y, np.linspace(0.0, 150.0, 16), bias=True)
    msg = str(err.value)
    assert msg.startswith("thresholds: the regressors are rank deficient")
    assert "r = 0 V duplicates the linear term" in msg
    assert "r = 150 V never moves in the fit window" in msg
    assert "r beyond half the range is never excited" in msg
    assert "r = 10 V" not in msg and "\n" not in msg


def test_fit_window_carries_the_operator_states_in():
    from workbench.ident.pi_fit import play_states_at

    plant = PIModel(R16, PIModel.table_2_1().weights, 0.5, bias=-1.0)
    u = _sine()
    y = pi_output(plant, u) + 0.01 * np.random.default_rng(3).standard_normal(u.size)
    i0, i1 = 1000, 3100  # u = 0 rising: the carried states differ from zeros
    win = fit_pi(u, y, R16, bias=True, start=i0, stop=i1)
    w0 = play_states_at(u, R16, i0)
    sliced = fit_pi(u[i0:i1], y[i0:i1], R16, bias=True, w0=w0)
    np.testing.assert_allclose(_x(win.model), _x(sliced.model), rtol=0, atol=1e-10)
    assert win.model.bias == pytest.approx(sliced.model.bias, abs=1e-10)
    assert (win.start, win.stop) == (i0, i1) and win.residuals_um.size == i1 - i0
    cold = fit_pi(u[i0:i1], y[i0:i1], R16, bias=True)  # the states forgotten: a worse fit
    assert cold.rms_error_um > win.rms_error_um
    with pytest.raises(ValueError, match="^stop:"):
        fit_pi(u, y, R16, start=10, stop=5)


def test_auto_thresholds_rule():
    from workbench.ident.pi_fit import auto_thresholds

    u = 150.0 * np.sin(np.linspace(0, 20, 3000))
    r = auto_thresholds(u)
    np.testing.assert_allclose(r, np.arange(1, 17) * np.ptp(u) / 34.0, rtol=1e-12)
    assert 0 < r[0] and r[-1] < np.ptp(u) / 2
    assert auto_thresholds(u + 40.0).tolist() == r.tolist()  # the range, not the level
    with pytest.raises(ValueError, match="^u: the input is constant"):
        auto_thresholds(np.ones(10))


def test_the_reduced_lm_problem_has_the_full_problems_squares_normal_matrix_and_gradient():
    """LM iterates on (R x - Q^T y, ||y_perp||) (module docstring): for any x its sum of
    squares, J^T J and J^T f are the full problem's, to rounding."""
    from workbench.ident.pi_fit import _reduced_lm_problem

    rng = np.random.default_rng(3)
    X = rng.standard_normal((4000, 9))
    y = X @ rng.uniform(0.1, 1.0, 9) + 0.3 * rng.standard_normal(4000)
    R, c, rest = _reduced_lm_problem(X, y)
    assert R.shape == (9, 9) and c.shape == (9,)
    for x in (np.zeros(9), rng.uniform(0.0, 2.0, 9)):
        full = X @ x - y
        reduced = np.append(R @ x - c, rest)
        np.testing.assert_allclose(reduced @ reduced, full @ full, rtol=1e-12)
        J, Jr = X, np.vstack([R, np.zeros(9)])
        np.testing.assert_allclose(Jr.T @ Jr, J.T @ J, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(Jr.T @ reduced, J.T @ full, rtol=1e-10, atol=1e-8)


def test_unconstrained_lm_reaches_the_least_squares_solution(table_2_1_data):
    """A linear model: LM on the reduced problem converges to lstsq's x of the full X."""
    model, u, y = table_2_1_data
    rng = np.random.default_rng(0)
    yn = y + SIGMA_UM * rng.standard_normal(y.size)
    free = fit_pi(u, yn, model.thresholds, "lm", lm_nonnegative="none")
    ls = fit_pi(u, yn, model.thresholds, "ls")
    np.testing.assert_allclose(_x(free.model), _x(ls.model), rtol=1e-9, atol=1e-12)
