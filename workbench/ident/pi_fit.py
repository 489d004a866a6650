"""Weight fit of the Prandtl-Ishlinskii model with fixed thresholds (thesis §2.2, Appendix A).

The PI model (1.10), ``y(k) = A u(k) + sum_i mu_i F_{r_i}[u](k)``, is *linear* in
``x = (A, mu_1, ..., mu_N)`` once the thresholds are fixed::

    y = X x,   X = [u, F_{r_1}[u], ..., F_{r_N}[u]]   (n, N+1)

with the play-operator outputs from :func:`workbench.hysteresis.play.play_operators`. Two
solvers:

- ``method="nnls"``: ``min ||X x - y||`` subject to ``x >= 0`` (Eq. 1.9 asks p(r) >= 0;
  A >= 0 too) by ``scipy.optimize.nnls`` (applied to the triangular factor of X = QR, which
  has the same minimiser). Exact active-set solution; the recommended method.
- ``method="lm"``: Levenberg-Marquardt (Appendix A, what MATLAB's curve-fitting toolbox used
  in §2.2) by ``scipy.optimize.least_squares(method="lm")``. LM is unconstrained, so
  non-negativity is handled by ``lm_nonnegative``:

  * ``"square"`` (default): parametrise ``x = p**2`` - every iterate and the result are
    >= 0. The problem becomes nonlinear (the situation Appendix A describes; its residuals
    are small near the solution, so the Gauss-Newton Hessian J^T J of (A5) is good). A weight
    whose optimum is 0 is approached slowly (the gradient vanishes at p = 0).
  * ``"none"``: fit ``x`` unconstrained and report how many entries came out negative
    (``PIFit.n_negative``); for a linear model LM then converges to the plain LS solution.

  LM starts from ``x0`` if given, else from equal weights ``A = mu_i = c`` with c the
  least-squares scale of ``X @ 1`` to y (a data-driven start, not the answer).

Units: u in V (relative to the driver offset), y in µm, thresholds in V, A and mu in µm/V.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from workbench.hysteresis.pi_model import PIModel
from workbench.hysteresis.play import check_thresholds, initial_states, play_operators
from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, rmse
from workbench.validation import as_1d_finite, check_int, check_positive

__all__ = ["PIFit", "fit_pi", "pi_regressors"]


@dataclass(frozen=True, eq=False)
class PIFit:
    """Result of :func:`fit_pi`.

    Attributes
    ----------
    model : PIModel
        Fitted model (the given thresholds, fitted weights and A).
    residuals_um : ndarray, shape (n,)
        ``y - y_model`` in µm (thesis Fig. 2.2 plots this difference).
    fit_error_percent : float
        ``100 max|y - y_model| / (max y - min y)``: peak error as % of the output range.
    rms_error_um : float
        RMS of the residuals, µm.
    rms_error_percent : float
        ``100 rms / (max y - min y)``, %.
    fit_percent : float
        ``100 (1 - ||y - y_model|| / ||y - mean y||)``, %.
    method : str
        ``"nnls"`` or ``"lm"``.
    n_negative : int
        Entries of ``(A, mu)`` below zero (only possible with ``lm_nonnegative="none"``).
    y_model_um : ndarray, shape (n,)
        Model output, µm.
    info : dict
        Solver details.
    """

    model: PIModel
    residuals_um: np.ndarray = field(repr=False)
    fit_error_percent: float
    rms_error_um: float
    rms_error_percent: float
    fit_percent: float
    method: str
    n_negative: int
    y_model_um: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)

    @property
    def A(self) -> float:
        """Fitted linear gain A, µm/V."""
        return self.model.A

    @property
    def weights(self) -> np.ndarray:
        """Fitted weights mu_i, µm/V."""
        return np.array(self.model.weights)


def pi_regressors(
    u: ArrayLike, thresholds: ArrayLike, w0: ArrayLike | float | None = None
) -> np.ndarray:
    """The PI regressor matrix ``X = [u, F_{r_1}[u], ..., F_{r_N}[u]]``, shape (n, N+1).

    Eq. (1.10) is ``y = X @ (A, mu_1..mu_N)``. ``w0`` are the play operators' initial states
    (None -> zeros), as in :func:`~workbench.hysteresis.play.play_operators`.
    """
    uu = as_1d_finite(u, "u")
    F = play_operators(uu, thresholds, w0)
    return np.column_stack([uu, F])


def fit_pi(
    u: ArrayLike,
    y: ArrayLike,
    thresholds: ArrayLike,
    method: str = "nnls",
    w0: ArrayLike | float | None = None,
    *,
    lm_nonnegative: str = "square",
    x0: ArrayLike | None = None,
    max_nfev: int | None = None,
    tol: float = 1e-14,
) -> PIFit:
    """Fit A and the weights mu_i of the PI model (1.10) for fixed thresholds (§2.2).

    Parameters
    ----------
    u : array_like, shape (n,)
        Input in V (§2.2 excitation: :func:`workbench.signals.pi_identification_excitation`).
    y : array_like, shape (n,)
        Measured displacement in µm.
    thresholds : array_like, shape (N,)
        Play thresholds r_1 < ... < r_N (>= 0), V. Table 2.1 uses 1, 2, ..., 16.
    method : {"nnls", "lm"}
        Non-negative least squares, or Levenberg-Marquardt (Appendix A); see module docstring.
    w0 : array_like (N,), float or None
        Initial play-operator states (None -> zeros, the actuator at rest).
    lm_nonnegative : {"square", "none"}
        LM only: ``x = p**2`` (default, non-negative) or unconstrained (negatives reported).
    x0 : array_like, shape (N+1,), optional
        LM only: starting ``(A, mu_1..mu_N)``; default equal weights (module docstring). With
        ``lm_nonnegative="square"`` every entry must be > 0 (an entry 0 would stay 0).
    max_nfev : int, optional
        LM only: maximum function evaluations (default scipy's).
    tol : float
        LM only: ``ftol = xtol = gtol``.

    Returns
    -------
    PIFit

    Raises
    ------
    ValueError
        Naming ``u``, ``y``, ``thresholds``, ``method``, ``w0``, ``lm_nonnegative``, ``x0``,
        ``max_nfev`` or ``tol``: wrong shapes/lengths, non-finite values, thresholds not
        strictly increasing or negative, too few samples (need more than N + 1), or an input
        that does not excite every operator independently (rank-deficient X).
    """
    if method not in ("nnls", "lm"):
        raise ValueError(f"method: must be 'nnls' or 'lm', got {method!r}")
    if lm_nonnegative not in ("square", "none"):
        raise ValueError(f"lm_nonnegative: must be 'square' or 'none', got {lm_nonnegative!r}")
    tol = check_positive(tol, "tol")
    if max_nfev is not None:
        max_nfev = check_int(max_nfev, "max_nfev", minimum=1)
    uu = as_1d_finite(u, "u")
    yy = as_1d_finite(y, "y")
    if yy.size != uu.size:
        raise ValueError(f"y: length {yy.size} differs from u's length {uu.size}")
    r = check_thresholds(thresholds, "thresholds")
    p = r.size + 1
    if uu.size <= p:
        raise ValueError(f"u: needs more than N + 1 = {p} samples, got {uu.size}")
    w_init = initial_states(w0, r.size, "w0")
    X = pi_regressors(uu, r, w_init)
    rank = int(np.linalg.matrix_rank(X))
    if rank < p:
        raise ValueError(
            f"u: the regressors [u, F_r1(u), ..., F_rN(u)] are rank deficient (rank {rank} < "
            f"{p}); the input does not exercise every threshold (e.g. its amplitude stays "
            "below some r_i)"
        )

    info: dict = {"rank": rank}
    if method == "nnls":
        # ||X x - y||^2 = ||R x - Q^T y||^2 + const (economic QR): same minimiser, and the
        # active-set iterations work on a (N+1)x(N+1) system instead of n x (N+1).
        Q, Rm = np.linalg.qr(X)
        x, _ = scipy.optimize.nnls(Rm, Q.T @ yy)
        info["rnorm"] = float(np.linalg.norm(X @ x - yy))
    else:
        if x0 is None:
            s = X.sum(axis=1)
            c = float(s @ yy) / float(s @ s)
            xs = np.full(p, c if c > 0 else 1e-3)
        else:
            xs = as_1d_finite(x0, "x0")
            if xs.size != p:
                raise ValueError(f"x0: needs N + 1 = {p} entries (A, mu_1..mu_N), got {xs.size}")
        kw = {} if max_nfev is None else {"max_nfev": max_nfev}
        if lm_nonnegative == "square":
            if np.any(xs <= 0):
                # x = p**2 has a zero Jacobian column at p = 0: a zero start never moves
                raise ValueError(
                    "x0: must be positive with lm_nonnegative='square' (an entry 0 has a zero "
                    "Jacobian column in x = p**2 and would stay 0)"
                )
            sol = scipy.optimize.least_squares(
                lambda q: X @ (q * q) - yy,
                np.sqrt(xs),
                jac=lambda q: X * (2.0 * q),
                method="lm",
                ftol=tol,
                xtol=tol,
                gtol=tol,
                **kw,
            )
            x = sol.x * sol.x
        else:
            sol = scipy.optimize.least_squares(
                lambda q: X @ q - yy,
                xs,
                jac=lambda q: X,
                method="lm",
                ftol=tol,
                xtol=tol,
                gtol=tol,
                **kw,
            )
            x = sol.x.copy()
        info.update(
            status=int(sol.status),
            message=str(sol.message),
            nfev=int(sol.nfev),
            cost=float(sol.cost),
            lm_nonnegative=lm_nonnegative,
            x_start=xs,
        )

    model = PIModel(thresholds=r, weights=x[1:], A=float(x[0]))
    y_model = X @ x
    res = yy - y_model
    return PIFit(
        model=model,
        residuals_um=res,
        fit_error_percent=error_percent_of_range(yy, y_model, "max"),
        rms_error_um=rmse(yy, y_model),
        rms_error_percent=error_percent_of_range(yy, y_model, "rms"),
        fit_percent=fit_percent(yy, y_model),
        method=method,
        n_negative=int(np.sum(x < 0)),
        y_model_um=y_model,
        info=info,
    )
