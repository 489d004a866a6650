"""Recursive least squares, Eqs. (4.20)-(4.21) in the standard form (ERRATA).

The printed (4.20)-(4.21) mix the indices k and k-1 inconsistently (ERRATA, "typos"). This
module implements standard RLS with exponential forgetting lambda (lambda = 1 is the thesis)::

    e(k)     = y(k) - phi(k)^T theta_hat(k-1)                       (a-priori prediction error)
    d(k)     = lambda + phi(k)^T P(k-1) phi(k)
    theta_hat(k) = theta_hat(k-1) + P(k-1) phi(k) e(k) / d(k)        (4.20)
    P(k)     = (P(k-1) - P(k-1) phi(k) phi(k)^T P(k-1) / d(k)) / lambda   (4.21)

AMPC use (§4.3.2, Eq. 4.22): ``phi(k) = [y(k-1), y(k-2), u(k-1), u(k-2)]``,
``theta_hat(0) = [0.2, 0.2, 0.2, 0.2]``, ``P(-1) = P0 = 0.1 I`` - see :meth:`RLS.thesis_ampc`.

Sign convention: with that phi, ``y(k) = phi^T theta`` means
``theta = [theta_1, theta_2, theta_3, theta_4] = [-a_1, -a_2, b_1, b_2]`` in the notation of
Eq. (3.1)/(4.10) (the thesis writes "[a_1, a_2, b_1, b_2]" in Eq. 4.22, i.e. its estimated
"a" are -a of Eq. 3.1). So Table 3.1 corresponds to ``theta = [0.9549, 0.01666, 0.02623,
0.007647]`` (with a2 = -0.01666). :meth:`RLS.as_arx` / :meth:`ARXModel.from_theta` do the
mapping; :attr:`ARXModel.theta` goes the other way.

Implementation: one ``numba.njit`` kernel updates preallocated ``theta``/``P`` arrays in place;
the per-step :class:`RLS` and the whole-sequence :func:`rls_run` both call it, so they agree
exactly (tested with ``==``). ``P`` is updated as ``P_ij - (P phi)_i (P phi)_j / d`` which keeps
it exactly symmetric. Timing: ``benchmarks/bench_ident.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.hot_kernel import hot_kernel
from workbench.ident.arx import DT_ARX_S
from workbench.validation import as_1d_finite, check_in_range

__all__ = ["RLS", "RLSRun", "rls_run", "rls_update_kernel", "THESIS_AMPC_THETA0", "THESIS_AMPC_P0"]

#: theta_hat(0) of §4.3.2.
THESIS_AMPC_THETA0 = (0.2, 0.2, 0.2, 0.2)
#: P(-1) = P0 = 0.1 I of §4.3.2 (the scalar multiplying I).
THESIS_AMPC_P0 = 0.1


@hot_kernel
def rls_update_kernel(theta, P, phi, y, lam, work, diag):  # pragma: no cover - compiled
    """One RLS step in place. Returns False (state untouched) if phi or y is not finite.

    ``work`` is a length-p scratch array (receives P phi); ``diag`` receives
    ``[e, d, trace P]``.
    """
    n = theta.shape[0]
    if not math.isfinite(y):
        return False
    for i in range(n):
        if not math.isfinite(phi[i]):
            return False
    e = y
    for i in range(n):
        e -= phi[i] * theta[i]
    d = lam
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += P[i, j] * phi[j]
        work[i] = s
    for i in range(n):
        d += phi[i] * work[i]
    for i in range(n):
        theta[i] += work[i] / d * e
    tr = 0.0
    for i in range(n):
        for j in range(n):
            P[i, j] = (P[i, j] - work[i] * work[j] / d) / lam
        tr += P[i, i]
    diag[0] = e
    diag[1] = d
    diag[2] = tr
    return True


@njit(cache=True)
def _rls_run(theta, P, Phi, y, lam, theta_hist, e_hist, tr_hist):  # pragma: no cover
    n, p = Phi.shape
    work = np.empty(p)
    diag = np.empty(3)
    for k in range(n):
        rls_update_kernel(theta, P, Phi[k], y[k], lam, work, diag)
        for i in range(p):
            theta_hist[k, i] = theta[i]
        e_hist[k] = diag[0]
        tr_hist[k] = diag[2]


def _check_theta0_P0(theta0: ArrayLike, P0: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    theta0 = as_1d_finite(theta0, "theta0")
    p = theta0.size
    P0a = np.asarray(P0, dtype=np.float64)
    if P0a.ndim == 0:
        if not np.isfinite(P0a) or P0a <= 0:
            raise ValueError(f"P0: a scalar P0 (meaning P0*I) must be positive, got {P0a}")
        P0a = float(P0a) * np.eye(p)
    if P0a.shape != (p, p):
        raise ValueError(f"P0: must be a scalar or shape ({p}, {p}), got {P0a.shape}")
    if not np.all(np.isfinite(P0a)):
        raise ValueError("P0: must be finite")
    if not np.array_equal(P0a, P0a.T):
        raise ValueError("P0: must be symmetric")
    try:
        np.linalg.cholesky(P0a)
    except np.linalg.LinAlgError:
        raise ValueError("P0: must be positive definite") from None
    return theta0, np.ascontiguousarray(P0a)


class RLS:
    """Per-sample recursive least-squares estimator, Eqs. (4.20)-(4.21) (standard form).

    Parameters
    ----------
    theta0 : array_like, shape (p,)
        Initial estimate theta_hat(0).
    P0 : float or array_like, shape (p, p)
        Initial covariance P(-1): a positive scalar (meaning ``P0 * I``) or a symmetric
        positive-definite matrix.
    forgetting : float
        Forgetting factor lambda in (0, 1]; 1 (default) is the thesis's RLS.

    Notes
    -----
    State (``theta_hat``, ``P``) is held apart from the parameters and restored by
    :meth:`reset`. :meth:`update` returns a copy of the new estimate. See the module docstring
    for the mapping to :class:`~workbench.ident.arx.ARXModel` coefficients.
    """

    def __init__(self, theta0: ArrayLike, P0: ArrayLike, forgetting: float = 1.0) -> None:
        self._theta0, self._P0 = _check_theta0_P0(theta0, P0)
        self.forgetting = check_in_range(forgetting, "forgetting", 0.0, 1.0, lo_open=True)
        p = self._theta0.size
        self._theta = np.empty(p)
        self._P = np.empty((p, p))
        self._work = np.empty(p)
        self._diag = np.empty(3)
        self.reset()

    @classmethod
    def thesis_ampc(cls, forgetting: float = 1.0) -> RLS:
        """The AMPC estimator of §4.3.2: theta_hat(0) = 0.2 each, P0 = 0.1 I, lambda = 1.

        The regressor is ``phi(k) = [y(k-1), y(k-2), u(k-1), u(k-2)]`` (Eq. 4.22); the estimate
        is ``[-a_1, -a_2, b_1, b_2]`` of Eq. (3.1) (use :meth:`as_arx`).
        """
        return cls(THESIS_AMPC_THETA0, THESIS_AMPC_P0, forgetting)

    @property
    def n_params(self) -> int:
        """Number of parameters p."""
        return self._theta.size

    def reset(self) -> None:
        """Restore theta_hat(0) and P(-1) given at construction; clear the diagnostics."""
        self._theta[:] = self._theta0
        self._P[:, :] = self._P0
        self._diag[:] = (math.nan, math.nan, float(np.trace(self._P0)))
        self.k = 0

    def update(self, phi: ArrayLike, y: float) -> np.ndarray:
        """Fold in one sample: regressor phi(k) and measurement y(k); Eqs. (4.20)-(4.21).

        Parameters
        ----------
        phi : array_like, shape (p,)
            Regressor phi(k) (e.g. ``[y(k-1), y(k-2), u(k-1), u(k-2)]`` in µm and V).
        y : float
            Measured output y(k) (µm).

        Returns
        -------
        ndarray, shape (p,)
            A copy of the updated estimate theta_hat(k).

        Raises
        ------
        ValueError
            ``phi`` of the wrong shape, or ``phi``/``y`` not finite (the state is unchanged).
        """
        if not (
            type(phi) is np.ndarray
            and phi.dtype == np.float64
            and phi.shape == self._theta.shape
            and phi.flags.c_contiguous
        ):
            phi = np.ascontiguousarray(phi, dtype=np.float64)
            if phi.shape != self._theta.shape:
                raise ValueError(f"phi: must have shape {self._theta.shape}, got {phi.shape}")
        try:
            yv = float(y)
        except (TypeError, ValueError):
            raise ValueError(f"y: must be a number, got {y!r}") from None
        if not rls_update_kernel(
            self._theta, self._P, phi, yv, self.forgetting, self._work, self._diag
        ):
            if not math.isfinite(yv):
                raise ValueError(f"y: must be finite, got {yv}")
            raise ValueError("phi: must be finite")
        self.k += 1
        return self._theta.copy()

    @property
    def theta_hat(self) -> np.ndarray:
        """Current estimate theta_hat(k) (a copy)."""
        return self._theta.copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance matrix P(k) (a copy)."""
        return self._P.copy()

    @property
    def diagnostics(self) -> dict[str, float]:
        """Last step's intermediates.

        ``prediction_error``: a-priori error e(k) = y(k) - phi^T theta_hat(k-1) (unit of y);
        ``denominator``: d(k) = lambda + phi^T P phi; ``trace_P``: trace of P(k). NaN before
        the first update (``trace_P`` is then trace P0).
        """
        return {
            "prediction_error": float(self._diag[0]),
            "denominator": float(self._diag[1]),
            "trace_P": float(self._diag[2]),
        }

    def as_arx(self, na: int = 2, nb: int = 2, nk: int = 1, dt_s: float = DT_ARX_S):
        """The current estimate as an :class:`~workbench.ident.arx.ARXModel`.

        Assumes the regressor layout ``[y(k-1)..y(k-na), u(k-nk)..u(k-nk-nb+1)]`` (defaults:
        Eq. 4.22), so ``a_i = -theta_i`` and ``b_j = theta_{na+j}``.
        """
        from workbench.ident.arx import ARXModel

        return ARXModel.from_theta(self._theta, na, nb, nk, dt_s=dt_s, source="RLS estimate")


@dataclass(frozen=True, eq=False)
class RLSRun:
    """Whole-sequence RLS result (:func:`rls_run`).

    Attributes
    ----------
    theta_hat : ndarray, shape (n, p)
        Row k is theta_hat after folding in sample k.
    prediction_error : ndarray, shape (n,)
        A-priori prediction errors e(k).
    trace_P : ndarray, shape (n,)
        Trace of P after sample k.
    P : ndarray, shape (p, p)
        Final covariance.
    """

    theta_hat: np.ndarray = field(repr=False)
    prediction_error: np.ndarray = field(repr=False)
    trace_P: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)

    @property
    def theta_final(self) -> np.ndarray:
        """The last estimate."""
        return self.theta_hat[-1].copy()


def rls_run(
    Phi: ArrayLike,
    y: ArrayLike,
    theta0: ArrayLike,
    P0: ArrayLike,
    forgetting: float = 1.0,
) -> RLSRun:
    """Run RLS over a whole record; identical (bit for bit) to stepping :class:`RLS`.

    Parameters
    ----------
    Phi : array_like, shape (n, p)
        Regressors, row k = phi(k) (e.g. from :func:`workbench.ident.arx.arx_regressors`).
    y : array_like, shape (n,)
        Measurements y(k).
    theta0, P0, forgetting
        As for :class:`RLS`.

    Returns
    -------
    RLSRun
    """
    theta0, P0a = _check_theta0_P0(theta0, P0)
    lam = check_in_range(forgetting, "forgetting", 0.0, 1.0, lo_open=True)
    try:
        Phi = np.ascontiguousarray(Phi, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"Phi: must be numeric ({exc})") from None
    p = theta0.size
    if Phi.ndim != 2 or Phi.shape[1] != p:
        raise ValueError(f"Phi: must have shape (n, {p}), got {Phi.shape}")
    if Phi.shape[0] < 1:
        raise ValueError("Phi: needs at least 1 row")
    if not np.all(np.isfinite(Phi)):
        raise ValueError("Phi: must be finite")
    y = as_1d_finite(y, "y")
    if y.size != Phi.shape[0]:
        raise ValueError(f"y: length {y.size} differs from Phi's {Phi.shape[0]} rows")
    n = y.size
    theta = theta0.copy()
    P = P0a.copy()
    th = np.empty((n, p))
    e = np.empty(n)
    tr = np.empty(n)
    _rls_run(theta, P, Phi, y, lam, th, e, tr)
    return RLSRun(theta_hat=th, prediction_error=e, trace_P=tr, P=P)
