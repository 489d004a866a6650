"""Least-squares fit of the asymmetric (polynomial-input) PI model (beyond the thesis, §6.3).

The model ``y = c_1 u + ... + c_d u^d + Σ μ_i F_{r_i}[u] (+ b)``
(:mod:`workbench.hysteresis.asymmetric`) is linear in (c, μ, b), like Eq. (1.10), so the fit
is a bounded linear least-squares problem (``scipy.optimize.lsq_linear``, BVLS), μ_i ≥ 0.

Constraints on P (``constraint``)
---------------------------------
- ``"monotone"`` (default): invertible by construction. P'(u) ≥ s_min on the fitted command
  range [lo, hi], with s_min = :data:`workbench.ident.pi_fit.MIN_GAIN_FRACTION` x
  ptp(y)/ptp(u) (the same floor as the PI fit's gain A). P' is written in the Bernstein
  basis of degree d − 1 on [lo, hi], P'(u) = Σ_k β_k B_k((u − lo)/(hi − lo)), and each
  β_k ≥ s_min; since the B_k are non-negative and sum to 1, P' ≥ s_min on the whole range.
  For d = 2 (P' linear) this is exactly P'(lo), P'(hi) ≥ s_min; for d ≥ 3 it is sufficient,
  slightly conservative. The fit first solves the looser problem of ``"none"``; if that
  solution already satisfies the constraint it is the optimum and is kept as it is.
- ``"none"``: c_1 ≥ 0, the higher coefficients free (the fit used before; it can return a
  model with no inverse on the range, and then warns).

The fit reports ``invertible`` (P' > 0 on the range, sampled) and emits a
:class:`~workbench.ident.pi_fit.NonInvertibleFitWarning` when it is False. The fitted model
carries its range (``model.u_range_V``), which its inverse searches by default.

``bias=True`` adds an output offset b, eliminated by centring as in
:func:`workbench.ident.pi_fit.fit_pi`; ``start``/``stop`` fit a window of the record with the
operators' states carried in from its start, as there.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import ArrayLike
from scipy.optimize import lsq_linear

from workbench.hysteresis.asymmetric import AsymmetricPIModel, asym_pi_output
from workbench.hysteresis.play import check_thresholds, initial_states, play_operators
from workbench.ident.pi_fit import MIN_GAIN_FRACTION, NonInvertibleFitWarning
from workbench.validation import as_1d_finite, check_int

CONSTRAINTS = ("monotone", "none")


@dataclass(frozen=True)
class AsymmetricPIFit:
    """Result of :func:`fit_asymmetric_pi`.

    Attributes
    ----------
    model : AsymmetricPIModel
    y_model_um : ndarray
        Model output on the fitted rows, µm.
    fit_error_percent, rms_error_percent : float
        Peak and RMS |y − y_model| as % of the output range (as in ``PIFit``).
    invertible_on_V : tuple
        The command range on which P was checked to be increasing.
    min_slope_um_per_V : float
        Smallest P'(u) on that range (> 0 means invertible).
    invertible : bool
        ``min_slope_um_per_V > 0``.
    constraint : str
        ``"monotone"`` or ``"none"``.
    start, stop : int
        The fitted rows ``[start, stop)``.
    """

    model: AsymmetricPIModel
    y_model_um: np.ndarray = field(repr=False)
    fit_error_percent: float
    rms_error_percent: float
    invertible_on_V: tuple[float, float]
    min_slope_um_per_V: float
    invertible: bool = True
    constraint: str = "none"
    start: int = 0
    stop: int = 0


def monotone_basis(lo: float, hi: float, degree: int) -> np.ndarray:
    """Matrix C (d, d) with ``c = C β``: P's coefficients from P''s Bernstein coefficients.

    Column k holds c_1..c_d of G_k(u) = ∫_0^u B_k^{d−1}((s − lo)/(hi − lo)) ds.
    """
    span = hi - lo
    t = Polynomial([-lo / span, 1.0 / span])
    n = degree - 1
    cols = []
    for k in range(degree):
        g = (math.comb(n, k) * t**k * (1 - t) ** (n - k)).integ(lbnd=0.0)
        coef = np.zeros(degree + 1)
        coef[: g.coef.size] = g.coef
        cols.append(coef[1:])
    return np.column_stack(cols)


def fit_asymmetric_pi(
    u: ArrayLike,
    y: ArrayLike,
    thresholds: ArrayLike,
    degree: int = 2,
    w0: ArrayLike | float | None = None,
    u_range_V: tuple[float, float] | None = None,
    *,
    constraint: str = "monotone",
    bias: bool = False,
    start: int = 0,
    stop: int | None = None,
) -> AsymmetricPIFit:
    """Fit (c_1..c_degree, μ[, b]) to a record ``u`` (V) → ``y`` (µm) for fixed thresholds (V).

    ``w0`` are the operators' states before the record (as in
    :func:`workbench.ident.pi_fit.fit_pi`); ``u_range_V`` (default the fitted rows' input
    range) is where the fitted P must be increasing; ``constraint`` and ``bias``: module
    docstring; ``start``/``stop``: the fitted rows.
    """
    if constraint not in CONSTRAINTS:
        raise ValueError(f"constraint: must be one of {CONSTRAINTS}, got {constraint!r}")
    u_all = as_1d_finite(u, "u", min_len=2)
    y_all = as_1d_finite(y, "y", min_len=2)
    if u_all.size != y_all.size:
        raise ValueError(f"y: must have the same length as u ({u_all.size}), got {y_all.size}")
    r = check_thresholds(thresholds, "thresholds")
    d = check_int(degree, "degree", minimum=1)
    i0 = check_int(start, "start", minimum=0)
    i1 = u_all.size if stop is None else check_int(stop, "stop", minimum=1)
    if not i0 < i1 <= u_all.size:
        raise ValueError(f"stop: need 0 <= start < stop <= {u_all.size}, got [{i0}, {i1})")
    w_init = initial_states(w0, r.size, "w0")
    windowed = i0 != 0 or i1 != u_all.size
    uu, yy = (u_all[i0:i1], y_all[i0:i1]) if windowed else (u_all, y_all)
    n_par = d + r.size + int(bool(bias))
    if uu.size < n_par + 1:
        raise ValueError(f"u: needs more than {n_par} samples for {n_par} parameters")
    F = play_operators(u_all, r, w_init)
    if windowed:
        F = F[i0:i1]
    X = np.column_stack([uu**j for j in range(1, d + 1)] + [F])
    if bias:
        X_mean, y_mean = X.mean(axis=0), float(yy.mean())
        Xs, ys = X - X_mean, yy - y_mean
    else:
        Xs, ys = X, yy
    lo, hi = u_range_V if u_range_V is not None else (float(uu.min()), float(uu.max()))
    lo, hi = float(lo), float(hi)
    if not lo < hi:
        raise ValueError(f"u_range_V: must be increasing (a constant input?), got ({lo}, {hi})")
    lb = np.concatenate([[0.0], np.full(d - 1, -np.inf), np.zeros(r.size)])
    sol = lsq_linear(Xs, ys, bounds=(lb, np.full(X.shape[1], np.inf)), method="bvls", tol=1e-12)
    x = sol.x
    if constraint == "monotone":
        floor = MIN_GAIN_FRACTION * float(np.ptp(yy)) / max(float(np.ptp(uu)), 1e-300)
        C = monotone_basis(lo, hi, d)
        beta = np.linalg.solve(C, x[:d])
        if not (lo <= 0.0 <= hi and np.all(beta >= floor)):
            G = Xs[:, :d] @ C
            lbm = np.concatenate([np.full(d, floor), np.zeros(r.size)])
            sol = lsq_linear(
                np.column_stack([G, Xs[:, d:]]),
                ys,
                bounds=(lbm, np.full(X.shape[1], np.inf)),
                method="bvls",
                tol=1e-12,
            )
            x = np.concatenate([C @ sol.x[:d], sol.x[d:]])
    b = y_mean - float(X_mean @ x) if bias else 0.0
    model = AsymmetricPIModel(
        r, np.maximum(x[d:], 0.0), x[:d], bias=b, u_range_V=(lo, hi) if lo < hi else None
    )
    y_model = asym_pi_output(model, u_all, w_init)
    if windowed:
        y_model = y_model[i0:i1]
    rng = float(np.ptp(yy)) or 1.0
    e = yy - y_model
    min_slope = model.slope_min(lo, hi)
    if not min_slope > 0:
        warnings.warn(
            NonInvertibleFitWarning(
                f"fit_asymmetric_pi: P(u) is not increasing on [{lo:.6g}, {hi:.6g}] V "
                f"(smallest slope {min_slope:.6g} µm/V): the model has no inverse there; "
                "use constraint='monotone'"
            ),
            stacklevel=2,
        )
    return AsymmetricPIFit(
        model=model,
        y_model_um=y_model,
        fit_error_percent=100.0 * float(np.max(np.abs(e))) / rng,
        rms_error_percent=100.0 * float(np.sqrt(np.mean(e * e))) / rng,
        invertible_on_V=(lo, hi),
        min_slope_um_per_V=min_slope,
        invertible=bool(min_slope > 0),
        constraint=constraint,
        start=i0,
        stop=i1,
    )
