"""Output-error refinement of the ARX model (ERRATA 3: automating "manually refined", §3.2)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import fit_arx_ls, validate_arx
from workbench.ident.arx_output_error import refine_output_error
from workbench.ident.fit_metrics import rmse

SIGMA_UM = 0.05


@pytest.fixture(scope="module")
def oe_data():
    """Output-error plant: y = B/A u + e with white e (noise on the measured output only).
    Plant = Table 3.1 (a2 = -0.01666, ERRATA 2); input white noise 5 V rms; 10 000 samples."""
    plant = ARXModel.table_3_1()
    rng = np.random.default_rng(2026)
    u = 5.0 * rng.standard_normal(10_000)
    y = plant.simulate(u) + SIGMA_UM * rng.standard_normal(u.size)
    ls = fit_arx_ls(u, y)
    oe = refine_output_error(ls.model, u, y)
    return plant, u, y, ls, oe


def test_oe_reduces_simulation_error_and_reaches_noise_floor(oe_data):
    plant, u, y, ls, oe = oe_data
    assert oe.method == "output_error"
    assert oe.initial == ls.model
    assert oe.sim_rmse_before_um == pytest.approx(ls.validation.sim_rmse_um, rel=1e-12)
    assert oe.sim_rmse_after_um < oe.sim_rmse_before_um
    assert oe.info["converged"] and not oe.info["pole_at_bound"]
    # it minimises the simulation error, so it can do no worse than the true plant itself
    true_rmse = validate_arx(plant, u, y).sim_rmse_um
    assert oe.sim_rmse_after_um <= true_rmse * (1 + 1e-9)
    # and the true plant's simulation error is the noise: rms of 10^4 draws, 4 sigma bound
    assert abs(true_rmse / SIGMA_UM - 1) < 4 / np.sqrt(2 * y.size)


def test_oe_recovers_plant_within_four_standard_errors(oe_data):
    """The OE estimate is the prediction-error estimate for an output-error plant: consistent
    with covariance sigma^2 (S^T S)^-1 (S = sensitivity of y_sim). Each parameter lies within
    4 of its standard errors; least squares on the same data is biased far beyond that."""
    plant, u, y, ls, oe = oe_data
    z_oe = (oe.theta - plant.theta) / oe.theta_std
    assert np.all(np.abs(z_oe) < 4.0), z_oe
    z_ls = (ls.theta - plant.theta) / oe.theta_std
    assert np.max(np.abs(z_ls)) > 10.0, z_ls  # the LS bias the refinement removes
    assert oe.model.dc_gain == pytest.approx(plant.dc_gain, rel=0.01)
    assert oe.sigma2 == pytest.approx(SIGMA_UM**2, rel=4 * np.sqrt(2 / oe.n_used))


def test_oe_residuals_are_simulation_errors(oe_data):
    _, u, y, _, oe = oe_data
    v = oe.validation
    n0 = v.n_warmup
    np.testing.assert_allclose(oe.residuals_um, y[n0:] - v.y_sim_um[n0:], rtol=0, atol=1e-12)
    assert rmse(y[n0:], v.y_sim_um[n0:]) == pytest.approx(oe.sim_rmse_after_um, rel=1e-12)


def test_oe_keeps_model_stable_from_unstable_start():
    """Reflection-coefficient parametrisation: every iterate has |poles| < max_pole_radius;
    an unstable starting model is first projected inside."""
    plant = ARXModel(a=(-1.5, 0.7), b=(0.2, 0.1), nk=1)
    rng = np.random.default_rng(3)
    u = rng.standard_normal(4000)
    y = plant.simulate(u) + 0.01 * rng.standard_normal(u.size)
    start = ARXModel(a=(-2.1, 1.2), b=(0.2, 0.1))  # poles 1.05 +/- 0.33j: unstable
    assert not start.is_stable
    fit = refine_output_error(start, u, y, max_pole_radius=0.99)
    assert fit.info["initial_projected"]
    assert np.max(np.abs(fit.model.poles)) < 0.99
    np.testing.assert_allclose(fit.theta, plant.theta, atol=4 * fit.theta_std.max())


def test_oe_bad_input():
    u = np.random.default_rng(0).standard_normal(300)
    m = ARXModel.table_3_1()
    y = m.simulate(u)
    with pytest.raises(ValueError, match="^model:"):
        refine_output_error(None, u, y)
    with pytest.raises(ValueError, match="^y:"):
        refine_output_error(m, u, y[:-3])
    with pytest.raises(ValueError, match="^max_pole_radius:"):
        refine_output_error(m, u, y, max_pole_radius=1.5)
    with pytest.raises(ValueError, match="^y:"):
        refine_output_error(m, u[:5], y[:5])
    with pytest.raises(ValueError, match="^method:"):
        refine_output_error(m, u, y, method="nelder-mead")


def test_oe_lm_and_trf_agree(oe_data):
    """Both least_squares methods reach the same minimum (the problem is smooth and the
    parametrisation unconstrained); agreement to well within a standard error."""
    _, u, y, ls, oe = oe_data
    trf = refine_output_error(ls.model, u, y, method="trf")
    assert np.all(np.abs(trf.theta - oe.theta) < 1e-3 * oe.theta_std)
