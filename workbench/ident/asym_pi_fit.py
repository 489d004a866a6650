"""Least-squares fit of the asymmetric (polynomial-input) PI model (beyond the thesis, §6.3).

The model ``y = c_1 u + ... + c_d u^d + Σ μ_i F_{r_i}[u]`` (:mod:`workbench.hysteresis.asymmetric`)
is linear in (c, μ), like Eq. (1.10), so the fit is a bounded linear least-squares problem
(``scipy.optimize.lsq_linear``): μ_i ≥ 0 and c_1 ≥ 0, the higher coefficients free. The fit is
then checked for invertibility on the command range (P strictly increasing).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import lsq_linear

from workbench.hysteresis.asymmetric import AsymmetricPIModel, asym_pi_output
from workbench.hysteresis.play import check_thresholds, play_operators
from workbench.validation import as_1d_finite, check_int


@dataclass(frozen=True)
class AsymmetricPIFit:
    """Result of :func:`fit_asymmetric_pi`.

    Attributes
    ----------
    model : AsymmetricPIModel
    y_model_um : ndarray
        Model output on the fitted record, µm.
    fit_error_percent, rms_error_percent : float
        Peak and RMS |y − y_model| as % of the output range (as in ``PIFit``).
    invertible_on_V : tuple
        The command range on which P was checked to be increasing.
    min_slope_um_per_V : float
        Smallest P'(u) on that range (> 0 means invertible).
    """

    model: AsymmetricPIModel
    y_model_um: np.ndarray = field(repr=False)
    fit_error_percent: float
    rms_error_percent: float
    invertible_on_V: tuple[float, float]
    min_slope_um_per_V: float


def fit_asymmetric_pi(
    u: ArrayLike,
    y: ArrayLike,
    thresholds: ArrayLike,
    degree: int = 2,
    w0: ArrayLike | float | None = None,
    u_range_V: tuple[float, float] | None = None,
) -> AsymmetricPIFit:
    """Fit (c_1..c_degree, μ) to a record ``u`` (V) → ``y`` (µm) for fixed thresholds (V).

    ``w0`` are the operators' states before the record (as in
    :func:`workbench.ident.pi_fit.fit_pi`); ``u_range_V`` (default the record's input range)
    is where the fitted P must be increasing.
    """
    uu = as_1d_finite(u, "u", min_len=2)
    yy = as_1d_finite(y, "y", min_len=2)
    if uu.size != yy.size:
        raise ValueError(f"y: must have the same length as u ({uu.size}), got {yy.size}")
    r = check_thresholds(thresholds, "thresholds")
    d = check_int(degree, "degree", minimum=1)
    if uu.size < d + r.size + 1:
        raise ValueError(f"u: needs more than {d + r.size} samples for {d + r.size} parameters")
    F = play_operators(uu, r, w0)
    X = np.column_stack([uu**j for j in range(1, d + 1)] + [F])
    lb = np.concatenate([[0.0], np.full(d - 1, -np.inf), np.zeros(r.size)])
    sol = lsq_linear(X, yy, bounds=(lb, np.full(X.shape[1], np.inf)), method="bvls", tol=1e-12)
    model = AsymmetricPIModel(r, np.maximum(sol.x[d:], 0.0), sol.x[:d])
    y_model = asym_pi_output(model, uu, w0)
    rng = float(np.ptp(yy)) or 1.0
    e = yy - y_model
    lo, hi = u_range_V if u_range_V is not None else (float(uu.min()), float(uu.max()))
    return AsymmetricPIFit(
        model=model,
        y_model_um=y_model,
        fit_error_percent=100.0 * float(np.max(np.abs(e))) / rng,
        rms_error_percent=100.0 * float(np.sqrt(np.mean(e * e))) / rng,
        invertible_on_V=(float(lo), float(hi)),
        min_slope_um_per_V=model.slope_min(lo, hi),
    )
