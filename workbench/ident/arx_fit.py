"""ARX least squares (thesis Eqs. 3.2-3.5) and its validation on a record.

The model and the parameter-vector convention are :mod:`workbench.ident.arx`. ERRATA 3: the
least-squares result is reported beside Table 3.1 (the thesis "manually refined" its values);
:mod:`workbench.ident.arx_output_error` is the honest automation of that refinement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from workbench.ident.arx import DT_ARX_S, ARXModel
from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, rmse
from workbench.validation import as_1d_finite, check_int, check_positive

__all__ = [
    "ARXFit",
    "ARXValidation",
    "arx_regressors",
    "check_record",
    "cov_from_svd",
    "fit_arx_ls",
    "validate_arx",
]

# ----------------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ARXValidation:
    """How well an ARX model reproduces a record (thesis Fig. 3.2 compares the simulation).

    The first ``n_warmup`` samples serve as initial conditions and are excluded from every
    metric; in ``y_pred_um`` / ``y_sim_um`` they are copies of the measured values.

    Attributes
    ----------
    one_step_rmse_um : float
        RMSE of the one-step-ahead prediction (measured past outputs), µm.
    sim_rmse_um : float
        RMSE of the free-run simulation (model's own past outputs), µm.
    fit_percent : float
        Simulation fit ``100 (1 - ||y - y_sim|| / ||y - mean y||)``, %.
    one_step_fit_percent : float
        The same for the one-step prediction, %.
    sim_max_error_percent_range : float
        ``100 max|y - y_sim| / (max y - min y)``, %.
    sim_rms_error_percent_range : float
        ``100 rms(y - y_sim) / (max y - min y)``, %.
    n_warmup : int
        Samples used as initial conditions.
    y_pred_um, y_sim_um : ndarray, shape (n,)
        The one-step prediction and the simulation, µm.
    """

    one_step_rmse_um: float
    sim_rmse_um: float
    fit_percent: float
    one_step_fit_percent: float
    sim_max_error_percent_range: float
    sim_rms_error_percent_range: float
    n_warmup: int
    y_pred_um: np.ndarray = field(repr=False)
    y_sim_um: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, float]:
        """The scalar metrics as a dict."""
        return {
            "one_step_rmse_um": self.one_step_rmse_um,
            "sim_rmse_um": self.sim_rmse_um,
            "fit_percent": self.fit_percent,
            "one_step_fit_percent": self.one_step_fit_percent,
            "sim_max_error_percent_range": self.sim_max_error_percent_range,
            "sim_rms_error_percent_range": self.sim_rms_error_percent_range,
        }


@dataclass(frozen=True, eq=False)
class ARXFit:
    """Result of :func:`fit_arx_ls` or :func:`refine_output_error`.

    Attributes
    ----------
    model : ARXModel
        The estimate.
    validation : ARXValidation
        The estimate validated on the identification record.
    method : str
        ``"ls"`` (Eqs. 3.2-3.5 solved by the SVD of Phi) or ``"output_error"``.
    theta : ndarray, shape (na + nb,)
        ``[-a_1..-a_na, b_1..b_nb]``.
    theta_cov : ndarray, shape (p, p)
        Estimated covariance of ``theta``: ``sigma2 (Phi^T Phi)^-1`` for LS,
        ``sigma2 (S^T S)^-1`` with the output sensitivity S for output error.
    theta_std : ndarray, shape (p,)
        Standard errors, ``sqrt(diag(theta_cov))``.
    sigma2 : float
        Residual variance ``RSS / (N - p)`` in µm².
    residuals_um : ndarray, shape (N,)
        Equation errors ``y - Phi theta`` (LS) or simulation errors ``y - y_sim`` (OE) over the
        used samples.
    n_used : int
        Number of residuals N.
    initial : ARXModel or None
        Starting model (output error only).
    initial_validation : ARXValidation or None
        Validation of the starting model (output error only).
    info : dict
        Solver details (rank, condition number; or nfev, status, message).
    """

    model: ARXModel
    validation: ARXValidation
    method: str
    theta: np.ndarray
    theta_cov: np.ndarray
    theta_std: np.ndarray
    sigma2: float
    residuals_um: np.ndarray = field(repr=False)
    n_used: int = 0
    initial: ARXModel | None = None
    initial_validation: ARXValidation | None = field(default=None, repr=False)
    info: dict = field(default_factory=dict)

    @property
    def sim_rmse_before_um(self) -> float | None:
        """Simulation RMSE of the starting model (output error), else None."""
        return None if self.initial_validation is None else self.initial_validation.sim_rmse_um

    @property
    def sim_rmse_after_um(self) -> float:
        """Simulation RMSE of the estimate, µm."""
        return self.validation.sim_rmse_um


# ----------------------------------------------------------------------------------------------
# least squares
# ----------------------------------------------------------------------------------------------


def check_record(u: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    u = as_1d_finite(u, "u")
    y = as_1d_finite(y, "y")
    if y.size != u.size:
        raise ValueError(f"y: length {y.size} differs from u's length {u.size}")
    return u, y


def check_orders(na: int, nb: int, nk: int) -> tuple[int, int, int]:
    return (
        check_int(na, "na", minimum=0),
        check_int(nb, "nb", minimum=1),
        check_int(nk, "nk", minimum=1),
    )


def arx_regressors(
    u: ArrayLike, y: ArrayLike, na: int = 2, nb: int = 2, nk: int = 1
) -> tuple[np.ndarray, np.ndarray, int]:
    """Regression matrix and target of Eqs. (3.2)-(3.4).

    Parameters
    ----------
    u, y : array_like, shape (n,)
        Input (V) and output (µm).
    na, nb, nk : int
        Orders and delay (``na >= 0, nb >= 1, nk >= 1``).

    Returns
    -------
    Phi : ndarray, shape (n - n0, na + nb)
        Rows ``phi(k)^T = [y(k-1)..y(k-na), u(k-nk)..u(k-nk-nb+1)]`` for ``k = n0..n-1``
        (chronological; Eq. 3.4 stacks them newest first, which does not change LS).
    Y : ndarray, shape (n - n0,)
        ``y(n0..n-1)``.
    n0 : int
        ``max(na, nk + nb - 1)``, the warm-up samples.
    """
    u, y = check_record(u, y)
    na, nb, nk = check_orders(na, nb, nk)
    n0 = max(na, nk + nb - 1)
    n = y.size
    if n <= n0:
        raise ValueError(f"y: needs more than n0 = {n0} samples for na={na}, nb={nb}, nk={nk}")
    rows = n - n0
    Phi = np.empty((rows, na + nb))
    for i in range(1, na + 1):
        Phi[:, i - 1] = y[n0 - i : n - i]
    for j in range(1, nb + 1):
        s = nk + j - 1
        Phi[:, na + j - 1] = u[n0 - s : n - s]
    return Phi, y[n0:].copy(), n0


def cov_from_svd(sigma2: float, s: np.ndarray, vt: np.ndarray) -> np.ndarray:
    """``sigma2 (J^T J)^-1 = sigma2 V S^-2 V^T`` from the thin SVD ``J = U S V^T``, symmetrised."""
    cov = sigma2 * (vt.T / s**2) @ vt
    return 0.5 * (cov + cov.T)


def fit_arx_ls(
    u: ArrayLike,
    y: ArrayLike,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    dt_s: float = DT_ARX_S,
) -> ARXFit:
    """Least-squares ARX estimate, Eqs. (3.2)-(3.5).

    Solves ``min ||Y - Phi theta||`` from the SVD ``Phi = U S V^T`` (``theta = V S^-1 U^T Y``,
    what ``numpy.linalg.lstsq`` computes); Eq. (3.5)'s explicit ``(A^T A)^-1 A^T Y`` is
    mathematically the same but numerically worse, so it is not formed. The covariance
    ``sigma2 (Phi^T Phi)^-1 = sigma2 V S^-2 V^T`` comes from the same SVD.
    Under an equation-error noise structure ``y = phi^T theta + e`` with white e, LS is
    consistent and that covariance is its (asymptotic) covariance; with noise added to the
    output (output-error plant) LS is biased - see :func:`refine_output_error` and ERRATA 3.

    Parameters
    ----------
    u, y : array_like, shape (n,)
        Input (V) and measured output (µm).
    na, nb, nk : int
        Orders and delay; Eq. (3.1) is ``na = nb = 2, nk = 1``.
    dt_s : float
        Sampling period in s, stored in the model (§3.2: 0.0005 s).

    Returns
    -------
    ARXFit
        ``method="ls"``; ``info`` holds ``rank`` and ``cond`` of Phi.

    Raises
    ------
    ValueError
        Shapes/lengths/finiteness (``u``, ``y``), orders below minimum (``na``, ``nb``,
        ``nk``), too few samples (``y``: needs more rows than parameters), or an input that is
        not persistently exciting (``u``: regressor matrix rank deficient).
    """
    dt_s = check_positive(dt_s, "dt_s")
    Phi, Y, n0 = arx_regressors(u, y, na, nb, nk)
    p = Phi.shape[1]
    N = Phi.shape[0]
    if N <= p:
        raise ValueError(
            f"y: needs more than n0 + na + nb = {n0 + p} samples to estimate {p} parameters "
            f"and the noise variance, got {N + n0}"
        )
    # one SVD gives the minimum-norm LS solution (as numpy.linalg.lstsq, same rank cut-off
    # rcond = eps * max(N, p)) and the covariance
    U, sv, vt = np.linalg.svd(Phi, full_matrices=False)
    rank = int(np.count_nonzero(sv > np.finfo(float).eps * max(N, p) * sv[0]))
    if rank < p:
        raise ValueError(
            f"u: regressor matrix is rank deficient (rank {rank} < {p} parameters); the data "
            "are not persistently exciting for these orders"
        )
    theta = vt.T @ ((U.T @ Y) / sv)
    resid = Y - Phi @ theta
    sigma2 = float(resid @ resid) / (N - p)
    cov = cov_from_svd(sigma2, sv, vt)
    model = ARXModel.from_theta(
        theta, na, nb, nk, dt_s=dt_s, source=f"ARX least squares (na={na}, nb={nb}, nk={nk})"
    )
    u_arr, y_arr = check_record(u, y)
    return ARXFit(
        model=model,
        validation=validate_arx(model, u_arr, y_arr),
        method="ls",
        theta=theta,
        theta_cov=cov,
        theta_std=np.sqrt(np.diag(cov)),
        sigma2=sigma2,
        residuals_um=resid,
        n_used=N,
        info={"rank": int(rank), "cond": float(sv[0] / sv[-1])},
    )


def validate_arx(model: ARXModel, u: ArrayLike, y: ArrayLike) -> ARXValidation:
    """Validate an ARX model on a record: one-step prediction and free-run simulation.

    The first ``model.n_warmup`` samples provide the initial conditions (past y and u); the
    metrics cover the rest. For a record that starts at rest this equals simulating from rest.
    If the free run overflows (an unstable model), the simulation metrics are ``inf``
    (``fit_percent = -inf``).

    Parameters
    ----------
    model : ARXModel
    u, y : array_like, shape (n,)
        Input (V) and measured output (µm), ``n > n_warmup + 1``.

    Returns
    -------
    ARXValidation
    """
    if not isinstance(model, ARXModel):
        raise ValueError(f"model: must be an ARXModel, got {type(model).__name__}")
    u, y = check_record(u, y)
    n0 = model.n_warmup
    if y.size < n0 + 2:
        raise ValueError(f"y: needs at least n_warmup + 2 = {n0 + 2} samples, got {y.size}")
    m = model.nk + model.nb - 1
    y0 = y[n0 - model.na : n0]
    u0 = u[n0 - m : n0]
    ys, us = y[n0:], u[n0:]
    with np.errstate(over="ignore", invalid="ignore"):
        y_sim = model.simulate(us, y0=y0, u0=u0)
        y_pred = model.predict_one_step(us, ys, y0=y0, u0=u0)
        err = ys - y_sim
        sim_ok = bool(np.all(np.isfinite(err)) and np.isfinite(err @ err))
    if sim_ok:
        sim_metrics = (
            rmse(ys, y_sim),
            fit_percent(ys, y_sim),
            error_percent_of_range(ys, y_sim, "max"),
            error_percent_of_range(ys, y_sim, "rms"),
        )
    else:  # an unstable model's free run overflows: report it as infinitely bad
        sim_metrics = (math.inf, -math.inf, math.inf, math.inf)
    return ARXValidation(
        one_step_rmse_um=rmse(ys, y_pred),
        sim_rmse_um=sim_metrics[0],
        fit_percent=sim_metrics[1],
        one_step_fit_percent=fit_percent(ys, y_pred),
        sim_max_error_percent_range=sim_metrics[2],
        sim_rms_error_percent_range=sim_metrics[3],
        n_warmup=n0,
        y_pred_um=np.concatenate([y[:n0], y_pred]),
        y_sim_um=np.concatenate([y[:n0], y_sim]),
    )
