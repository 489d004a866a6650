"""Output-error (simulation-error) refinement of an ARX model (ERRATA 3).

Table 3.1 is not a plain least-squares result: the thesis says its values were "manually
refined". :func:`refine_output_error` minimises the free-run simulation error of the model of
:mod:`workbench.ident.arx`, starting from a least-squares fit (:mod:`workbench.ident.arx_fit`).
"""

from __future__ import annotations

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike

from workbench.ident.arx import ARXModel, arx_recursion
from workbench.ident.arx_fit import ARXFit, check_record, cov_from_svd, validate_arx
from workbench.validation import check_finite_scalar, check_int, check_positive

__all__ = ["refine_output_error"]

# ----------------------------------------------------------------------------------------------
# output-error refinement (ERRATA 3)
# ----------------------------------------------------------------------------------------------


def _step_up(k: np.ndarray) -> np.ndarray:
    """Reflection coefficients -> monic polynomial [a_1..a_n] (Levinson step-up).

    All roots lie strictly inside the unit circle iff every |k_m| < 1. Works on complex input
    (used for complex-step derivatives).
    """
    a = np.zeros(0, dtype=k.dtype)
    for km in k:
        a = np.concatenate([a + km * a[::-1], [km]])
    return a


def _step_down(a: np.ndarray) -> np.ndarray:
    """Monic polynomial [a_1..a_n] -> reflection coefficients (inverse of :func:`_step_up`)."""
    a = np.asarray(a, dtype=float).copy()
    n = a.size
    k = np.zeros(n)
    for m in range(n, 0, -1):
        km = a[m - 1]
        k[m - 1] = km
        if m > 1:
            prev = a[: m - 1]
            a = (prev - km * prev[::-1]) / (1.0 - km * km)
    return k


def _project_poles(a: tuple, radius: float) -> tuple[np.ndarray, bool]:
    """Move poles with ``|p| >= radius`` radially to ``0.999 * radius``."""
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return a, False
    p = np.roots(np.concatenate([[1.0], a]))
    bad = np.abs(p) >= radius
    if not np.any(bad):
        return a, False
    p = np.where(bad, 0.999 * radius * p / np.abs(p), p)
    return np.real(np.poly(p))[1:], True


def refine_output_error(
    model: ARXModel,
    u: ArrayLike,
    y: ArrayLike,
    *,
    max_pole_radius: float = 0.9999,
    max_nfev: int = 1000,
    tol: float = 1e-12,
    method: str = "lm",
) -> ARXFit:
    """Refine an ARX model by minimising the free-run simulation error (output error).

    ERRATA 3: Table 3.1 was "manually refined" after least squares; this is the honest
    automation. Minimises ``sum_k (y(k) - y_sim(k; a, b))^2`` over ``k >= n_warmup`` with
    ``scipy.optimize.least_squares`` (Levenberg-Marquardt by default, analytic Jacobian), starting
    from ``model`` (normally the LS estimate). Orders and ``nk`` are kept.

    Stability: the denominator is parametrised by reflection coefficients
    ``kappa_m = tanh(rho_m)`` of ``a_i / R^i`` (``R = max_pole_radius``), so every iterate has
    all poles strictly inside ``|z| < R`` - the optimiser cannot leave the stable set. If the
    starting model has poles at or beyond R they are first moved radially to 0.999 R
    (``info["initial_projected"]``). ``info["pole_at_bound"]`` says whether the result sits on
    the bound (on hysteretic/creeping data a pole is pulled towards z = 1, ERRATA 3).

    With an output-error plant ``y = B/A u + e`` (white e) this is the prediction-error
    estimate for that structure: consistent, with covariance about ``sigma2 (S^T S)^-1``
    where S is the sensitivity of y_sim to ``theta`` (returned in ``theta_cov``).

    Parameters
    ----------
    model : ARXModel
        Starting model (orders, delay, dt_s are kept).
    u, y : array_like, shape (n,)
        Input (V) and measured output (µm).
    max_pole_radius : float
        Bound R on the pole radius, in (0, 1]. Default 0.9999.
    max_nfev : int
        Maximum residual evaluations (default 1000; on the §3.2 sinusoidal excitation, where
        the fast pole-zero pair is weakly identifiable, convergence takes ~200-300).
    tol : float
        ``ftol = xtol = gtol`` of ``least_squares``.
    method : {"lm", "trf"}
        ``least_squares`` method. Default ``"lm"`` (MINPACK Levenberg-Marquardt): the
        parametrisation is unconstrained, and it is several times faster than ``"trf"`` here.

    Returns
    -------
    ARXFit
        ``method="output_error"``, with ``initial``/``initial_validation`` (before) and
        ``validation`` (after); ``sim_rmse_before_um`` / ``sim_rmse_after_um``.
    """
    if not isinstance(model, ARXModel):
        raise ValueError(f"model: must be an ARXModel, got {type(model).__name__}")
    u, y = check_record(u, y)
    R = check_finite_scalar(max_pole_radius, "max_pole_radius")
    if not 0.0 < R <= 1.0:
        raise ValueError(f"max_pole_radius: must lie in (0, 1], got {R}")
    max_nfev = check_int(max_nfev, "max_nfev", minimum=1)
    tol = check_positive(tol, "tol")
    if method not in ("lm", "trf"):
        raise ValueError(f"method: must be 'lm' or 'trf', got {method!r}")
    na, nb, nk = model.na, model.nb, model.nk
    n0 = model.n_warmup
    p = na + nb
    N = y.size - n0
    if N <= p:
        raise ValueError(f"y: needs more than n_warmup + na + nb = {n0 + p} samples, got {y.size}")
    initial_validation = validate_arx(model, u, y)

    m = nk + nb - 1
    y0 = y[n0 - na : n0]
    u0 = u[n0 - m : n0]
    ys, us = y[n0:], u[n0:]
    scale_i = R ** np.arange(1, na + 1)

    a_start, projected = _project_poles(model.a, R)
    kappa0 = _step_down(a_start / scale_i) if na else np.zeros(0)
    rho0 = np.arctanh(np.clip(kappa0, -1 + 1e-15, 1 - 1e-15))
    x0 = np.concatenate([rho0, np.asarray(model.b, dtype=float)])

    def a_of(rho: np.ndarray) -> np.ndarray:
        return _step_up(np.tanh(rho)) * scale_i if na else np.zeros(0)

    def sim(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.empty_like(us)
        return arx_recursion(a, b, nk, us, us, y0, u0, True, out)

    def resid(x: np.ndarray) -> np.ndarray:
        return sim(a_of(x[:na]), x[na:]) - ys

    def sens_ab(a: np.ndarray, b: np.ndarray, ysim: np.ndarray) -> np.ndarray:
        """d y_sim / d [a, b], exact for the recursion with fixed initial conditions."""
        yext = np.concatenate([y0 if na else np.zeros(0), ysim])
        uext = np.concatenate([u0, us])
        den = np.concatenate([[1.0], a])
        S = np.empty((N, p))
        for i in range(1, na + 1):
            S[:, i - 1] = scipy.signal.lfilter([1.0], den, -yext[na - i : na - i + N])
        for j in range(1, nb + 1):
            s = nk + j - 1
            S[:, na + j - 1] = scipy.signal.lfilter([1.0], den, uext[m - s : m - s + N])
        return S

    def da_drho(rho: np.ndarray) -> np.ndarray:
        """Jacobian of a(rho), by complex-step (exact to rounding: a is analytic in rho)."""
        h = 1e-30
        D = np.empty((na, na))
        for i in range(na):
            r = rho.astype(complex)
            r[i] += 1j * h
            D[:, i] = np.imag(_step_up(np.tanh(r)) * scale_i) / h
        return D

    def jac(x: np.ndarray) -> np.ndarray:
        rho, b = x[:na], x[na:]
        a = a_of(rho)
        S = sens_ab(a, b, sim(a, b))
        if na:
            S[:, :na] = S[:, :na] @ da_drho(rho)
        return S

    sol = scipy.optimize.least_squares(
        resid,
        x0,
        jac=jac,
        method=method,
        x_scale="jac",
        ftol=tol,
        xtol=tol,
        gtol=tol,
        max_nfev=max_nfev,
    )
    a_hat = a_of(sol.x[:na])
    b_hat = sol.x[na:].copy()
    new = ARXModel(
        a=tuple(a_hat),
        b=tuple(b_hat),
        nk=nk,
        dt_s=model.dt_s,
        source=f"output-error refinement (max pole radius {R}) of: {model.source or 'user'}",
    )
    e = ys - sim(a_hat, b_hat)
    sigma2 = float(e @ e) / (N - p)
    S_ab = sens_ab(a_hat, b_hat, sim(a_hat, b_hat))
    S_theta = np.concatenate([-S_ab[:, :na], S_ab[:, na:]], axis=1)  # theta = [-a, b]
    _, s, vt = np.linalg.svd(S_theta, full_matrices=False)
    cov = cov_from_svd(sigma2, s, vt)
    max_abs_pole = float(np.max(np.abs(new.poles))) if na else 0.0
    return ARXFit(
        model=new,
        validation=validate_arx(new, u, y),
        method="output_error",
        theta=new.theta,
        theta_cov=cov,
        theta_std=np.sqrt(np.diag(cov)),
        sigma2=sigma2,
        residuals_um=e,
        n_used=N,
        initial=model,
        initial_validation=initial_validation,
        info={
            "converged": bool(sol.status > 0),
            "status": int(sol.status),
            "message": str(sol.message),
            "nfev": int(sol.nfev),
            "cost": float(sol.cost),
            "max_pole_radius": R,
            "initial_projected": bool(projected),
            "max_abs_pole": max_abs_pole,
            # the stability bound is active: the data pull a pole towards |z| = R
            "pole_at_bound": bool(max_abs_pole > R * (1.0 - 1e-6)),
        },
    )
