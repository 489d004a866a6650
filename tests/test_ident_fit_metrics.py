"""Validation metrics of workbench.ident.fit_metrics (definitions in its module docstring)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, output_range, rmse


def test_known_values():
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y_hat = y + np.array([0.1, -0.1, 0.1, -0.1, 0.2])
    assert rmse(y, y_hat) == pytest.approx(np.sqrt((4 * 0.01 + 0.04) / 5), rel=1e-14)
    # ||y - mean|| = sqrt(10); ||err|| = sqrt(0.08)
    assert fit_percent(y, y_hat) == pytest.approx(100 * (1 - np.sqrt(0.08 / 10)), rel=1e-14)
    assert output_range(y) == 4.0
    assert error_percent_of_range(y, y_hat) == pytest.approx(100 * 0.2 / 4, rel=1e-14)
    assert error_percent_of_range(y, y_hat, "rms") == pytest.approx(
        100 * rmse(y, y_hat) / 4, rel=1e-14
    )


def test_limits():
    y = np.sin(np.linspace(0, 6, 100))
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0, abs=1e-12)
    assert fit_percent(y, -y) < 0
    assert rmse(y, y) == 0.0


def test_bad_input():
    y = np.arange(5.0)
    with pytest.raises(ValueError, match="^y_hat:"):
        rmse(y, y[:-1])
    with pytest.raises(ValueError, match="^y:"):
        fit_percent(np.ones(5), y)  # constant y: fit undefined
    with pytest.raises(ValueError, match="^y:"):
        error_percent_of_range(np.ones(5), y)
    with pytest.raises(ValueError, match="^kind:"):
        error_percent_of_range(y, y, "mean")
    with pytest.raises(ValueError, match="^y_hat:"):
        rmse(y, [0, 1, np.nan, 3, 4])
