"""ARX model, its least-squares fit and an output-error refinement (thesis §3.2).

Model (Eqs. 3.1-3.2, generalised to any orders and delay)::

    y(k) = -sum_{i=1..na} a_i y(k-i) + sum_{j=1..nb} b_j u(k-nk-j+1)

    G(z) = z^{-nk} (b_1 + b_2 z^{-1} + ... + b_nb z^{-nb+1}) / (1 + a_1 z^{-1} + ... + a_na z^{-na})

With ``na = nb = 2, nk = 1`` this is exactly Eq. (3.1). ``u`` is in V (relative to the driver
offset, see CONTRACTS), ``y`` in µm.

Parameter vector convention (used by :attr:`ARXModel.theta`, :meth:`ARXModel.from_theta`,
:func:`arx_regressors` and the RLS of :mod:`workbench.ident.rls`)::

    phi(k)  = [y(k-1), ..., y(k-na), u(k-nk), ..., u(k-nk-nb+1)]
    theta   = [-a_1, ..., -a_na, b_1, ..., b_nb]
    y(k)    = phi(k)^T theta

This is the ordering of §4.3.2 (Eq. 4.22, ``phi = [y(k-1), y(k-2), u(k-1), u(k-2)]``), so the
thesis's "a" in Eq. (4.22) are the *negated* a of Eq. (3.1). Eq. (3.2) orders the same entries
as ``[b_1, b_2, -a_1, -a_2]``; only the order differs.

Warm-up: the first ``n0 = max(na, nk + nb - 1)`` samples of a record are needed as past
values and yield no regression row. (Eq. 3.4 also stacks a row phi(0), which needs y(-1) and
u(-1); the thesis leaves those unstated, so we drop such rows rather than assume zeros.)

ERRATA 2: Table 3.1 prints a2 = +0.01666 while §4.2.2 uses a2 = -0.01666;
:meth:`ARXModel.table_3_1` defaults to -0.01666 and records the sign in ``source``.
ERRATA 3: Table 3.1 was "manually refined"; :func:`refine_output_error` is the honest
automation (minimise the free-run simulation error, starting from least squares).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal
from numba import njit
from numpy.typing import ArrayLike

from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, rmse
from workbench.validation import as_1d_finite, check_finite_scalar, check_int, check_positive

__all__ = [
    "ARXModel",
    "ARXFit",
    "ARXValidation",
    "arx_regressors",
    "fit_arx_ls",
    "validate_arx",
    "refine_output_error",
]

#: Default sampling period of the ARX identification (§3.2: 0.0005 s).
DT_ARX_S = 0.0005


# ----------------------------------------------------------------------------------------------
# kernel
# ----------------------------------------------------------------------------------------------


@njit(cache=True)
def _arx_recursion(a, b, nk, u, y_meas, y_past, u_past, simulate, out):  # pragma: no cover
    """Evaluate Eq. (3.2) sample by sample, in the order written.

    ``y_past`` holds [y(-na) .. y(-1)], ``u_past`` holds [u(-m) .. u(-1)] with
    ``m = nk + nb - 1``. If ``simulate`` the model's own past outputs are fed back (free run),
    otherwise the measured ``y_meas`` (one-step-ahead prediction).
    """
    na = a.shape[0]
    nb = b.shape[0]
    m = u_past.shape[0]
    n = u.shape[0]
    for k in range(n):
        acc = 0.0
        for i in range(1, na + 1):
            j = k - i
            if j >= 0:
                yi = out[j] if simulate else y_meas[j]
            else:
                yi = y_past[na + j]
            acc -= a[i - 1] * yi
        for jj in range(1, nb + 1):
            idx = k - nk - jj + 1
            uj = u[idx] if idx >= 0 else u_past[m + idx]
            acc += b[jj - 1] * uj
        out[k] = acc
    return out


# ----------------------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------------------


def _as_coef_tuple(x: Any, name: str, *, min_len: int) -> tuple[float, ...]:
    arr = np.asarray(x, dtype=np.float64) if np.size(x) else np.zeros(0)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name}: must be one-dimensional, got shape {arr.shape}")
    if arr.size < min_len:
        raise ValueError(f"{name}: needs at least {min_len} coefficients, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class ARXModel:
    """Linear ARX model of the piezo actuator, Eqs. (3.1)-(3.2).

    ``y(k) = -sum_i a_i y(k-i) + sum_j b_j u(k-nk-j+1)``, u in V, y in µm.

    Parameters
    ----------
    a : tuple of float
        Denominator coefficients ``(a_1, ..., a_na)`` (``na >= 0``; ``na = 0`` is an FIR model).
    b : tuple of float
        Numerator coefficients ``(b_1, ..., b_nb)`` in µm/V (``nb >= 1``).
    nk : int
        Input delay in samples, ``nk >= 1`` (Eq. 3.1 has ``nk = 1``).
    dt_s : float
        Sampling period in s (§3.2: 0.0005 s).
    source : str
        Free-text provenance (e.g. which sign of a2 was used for Table 3.1, ERRATA 2). Not part
        of equality.
    """

    a: tuple
    b: tuple
    nk: int = 1
    dt_s: float = DT_ARX_S
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _as_coef_tuple(self.a, "a", min_len=0))
        object.__setattr__(self, "b", _as_coef_tuple(self.b, "b", min_len=1))
        object.__setattr__(self, "nk", check_int(self.nk, "nk", minimum=1))
        object.__setattr__(self, "dt_s", check_positive(self.dt_s, "dt_s"))
        if not isinstance(self.source, str):
            raise ValueError(f"source: must be a string, got {type(self.source).__name__}")

    # -- construction ---------------------------------------------------------------------------

    @classmethod
    def table_3_1(cls, a2_sign: int = -1, dt_s: float = DT_ARX_S) -> ARXModel:
        """The thesis's identified model, Table 3.1, read from the shipped CSV
        (``workbench.reference.load_table("table_3_1_arx")``).

        Parameters
        ----------
        a2_sign : {-1, +1}
            Sign given to ``|a2| = 0.01666``. Default -1: §4.2.2 writes a2 = -0.01666, which
            gives DC gain 1.19 µm/V in line with the Table 2.1 PI model; Table 3.1 prints +
            (DC gain 0.55 µm/V). See ERRATA 2. The sign used is recorded in ``source``.
        dt_s : float
            Sampling period in s (§3.2: 0.0005 s).
        """
        if isinstance(a2_sign, bool) or a2_sign not in (-1, 1):
            raise ValueError(f"a2_sign: must be -1 or +1, got {a2_sign!r}")
        from workbench.reference import load_table

        df = load_table("table_3_1_arx")
        vals = dict(zip(df["parameter"], df["value"].astype(float), strict=True))
        a2 = a2_sign * abs(vals["a2"])
        src = (
            f"thesis Table 3.1 with a2 = {a2:+.5f} (a2_sign={a2_sign:+d}; "
            f"{'§4.2.2 reading, ERRATA 2 default' if a2_sign < 0 else 'as printed in Table 3.1'})"
        )
        return cls(a=(vals["a1"], a2), b=(vals["b1"], vals["b2"]), nk=1, dt_s=dt_s, source=src)

    @classmethod
    def from_theta(
        cls,
        theta: ArrayLike,
        na: int = 2,
        nb: int = 2,
        nk: int = 1,
        dt_s: float = DT_ARX_S,
        source: str = "",
    ) -> ARXModel:
        """Build a model from ``theta = [-a_1..-a_na, b_1..b_nb]`` (the regressor convention).

        With the defaults this maps the AMPC/RLS vector of Eq. (4.22),
        ``[theta_1, theta_2, theta_3, theta_4]`` on ``phi = [y(k-1), y(k-2), u(k-1), u(k-2)]``,
        to Eq. (3.1): ``a_1 = -theta_1, a_2 = -theta_2, b_1 = theta_3, b_2 = theta_4``.
        """
        na = check_int(na, "na", minimum=0)
        nb = check_int(nb, "nb", minimum=1)
        theta = as_1d_finite(theta, "theta")
        if theta.size != na + nb:
            raise ValueError(f"theta: needs na + nb = {na + nb} entries, got {theta.size}")
        return cls(a=tuple(-theta[:na]), b=tuple(theta[na:]), nk=nk, dt_s=dt_s, source=source)

    # -- derived quantities ---------------------------------------------------------------------

    @property
    def na(self) -> int:
        """Denominator order."""
        return len(self.a)

    @property
    def nb(self) -> int:
        """Number of numerator coefficients."""
        return len(self.b)

    @property
    def n_warmup(self) -> int:
        """Samples of past needed before the first regression row: ``max(na, nk + nb - 1)``."""
        return max(self.na, self.nk + self.nb - 1)

    @property
    def theta(self) -> np.ndarray:
        """Parameter vector ``[-a_1..-a_na, b_1..b_nb]`` (regressor convention, module doc)."""
        return np.concatenate([-np.asarray(self.a, dtype=float), np.asarray(self.b, dtype=float)])

    @property
    def dc_gain(self) -> float:
        """Static gain ``G(1) = sum(b) / (1 + sum(a))`` in µm/V (``inf`` for a pole at z = 1)."""
        den = 1.0 + math.fsum(self.a)
        num = math.fsum(self.b)
        if den == 0.0:
            return math.copysign(math.inf, num) if num != 0 else math.nan
        return num / den

    @property
    def poles(self) -> np.ndarray:
        """Roots in z of ``z^na + a_1 z^(na-1) + ... + a_na`` (complex array, length na)."""
        if self.na == 0:
            return np.zeros(0, dtype=complex)
        return np.roots(np.concatenate([[1.0], self.a])).astype(complex)

    @property
    def zeros(self) -> np.ndarray:
        """Finite zeros in z of ``b_1 z^(nb-1) + ... + b_nb`` (complex array)."""
        b = np.trim_zeros(np.asarray(self.b, dtype=float), "f")
        if b.size <= 1:
            return np.zeros(0, dtype=complex)
        return np.roots(b).astype(complex)

    @property
    def is_stable(self) -> bool:
        """True if every pole lies strictly inside the unit circle."""
        return bool(self.na == 0 or np.max(np.abs(self.poles)) < 1.0)

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` in ascending powers of z^-1, for ``scipy.signal.lfilter``/``dlti``.

        ``num = [0]*nk + [b_1..b_nb]``, ``den = [1, a_1..a_na]``.
        """
        num = np.concatenate([np.zeros(self.nk), np.asarray(self.b, dtype=float)])
        den = np.concatenate([[1.0], np.asarray(self.a, dtype=float)])
        return num, den

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for Parquet metadata / JSON)."""
        return {
            "a": list(self.a),
            "b": list(self.b),
            "nk": self.nk,
            "dt_s": self.dt_s,
            "dc_gain_um_per_V": self.dc_gain,
            "source": self.source,
        }

    # -- sequences ------------------------------------------------------------------------------

    def _past(self, y0: ArrayLike | None, u0: ArrayLike | None) -> tuple[np.ndarray, np.ndarray]:
        m = self.nk + self.nb - 1
        if y0 is None:
            yp = np.zeros(self.na)
        else:
            yp = np.asarray(y0, dtype=np.float64).reshape(-1)
            if yp.shape != (self.na,):
                raise ValueError(f"y0: needs na = {self.na} past outputs, got shape {yp.shape}")
            if not np.all(np.isfinite(yp)):
                raise ValueError("y0: must be finite")
        if u0 is None:
            up = np.zeros(m)
        else:
            up = np.asarray(u0, dtype=np.float64).reshape(-1)
            if up.shape != (m,):
                raise ValueError(f"u0: needs nk + nb - 1 = {m} past inputs, got shape {up.shape}")
            if not np.all(np.isfinite(up)):
                raise ValueError("u0: must be finite")
        return yp, up

    def simulate(
        self, u: ArrayLike, y0: ArrayLike | None = None, u0: ArrayLike | None = None
    ) -> np.ndarray:
        """Free-run simulation of Eq. (3.2): the model's own outputs are fed back.

        Evaluated literally, sample by sample, by a numba kernel (agrees with
        ``scipy.signal.lfilter`` to rounding; see the tests).

        Parameters
        ----------
        u : array_like, shape (n,)
            Input in V.
        y0 : array_like, shape (na,), optional
            Outputs before the first sample, oldest first: ``[y(-na), ..., y(-1)]`` in µm.
            Default zeros (at rest).
        u0 : array_like, shape (nk + nb - 1,), optional
            Inputs before the first sample, oldest first. Default zeros.

        Returns
        -------
        ndarray, shape (n,)
            Simulated displacement in µm.
        """
        u = as_1d_finite(u, "u")
        yp, up = self._past(y0, u0)
        out = np.empty_like(u)
        return _arx_recursion(
            np.asarray(self.a, dtype=np.float64),
            np.asarray(self.b, dtype=np.float64),
            self.nk,
            u,
            u,  # unused in simulate mode
            yp,
            up,
            True,
            out,
        )

    def predict_one_step(
        self,
        u: ArrayLike,
        y: ArrayLike,
        y0: ArrayLike | None = None,
        u0: ArrayLike | None = None,
    ) -> np.ndarray:
        """One-step-ahead prediction ``y_hat(k) = phi(k)^T theta`` from measured past outputs.

        Parameters
        ----------
        u : array_like, shape (n,)
            Input in V.
        y : array_like, shape (n,)
            Measured output in µm (only ``y(k-1), y(k-2), ...`` enter ``y_hat(k)``).
        y0, u0 : array_like, optional
            Past before the first sample, as in :meth:`simulate`. Default zeros.

        Returns
        -------
        ndarray, shape (n,)
            Predicted displacement in µm.
        """
        u = as_1d_finite(u, "u")
        y = as_1d_finite(y, "y")
        if y.size != u.size:
            raise ValueError(f"y: length {y.size} differs from u's length {u.size}")
        yp, up = self._past(y0, u0)
        out = np.empty_like(u)
        return _arx_recursion(
            np.asarray(self.a, dtype=np.float64),
            np.asarray(self.b, dtype=np.float64),
            self.nk,
            u,
            y,
            yp,
            up,
            False,
            out,
        )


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


def _check_record(u: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    u = as_1d_finite(u, "u")
    y = as_1d_finite(y, "y")
    if y.size != u.size:
        raise ValueError(f"y: length {y.size} differs from u's length {u.size}")
    return u, y


def _check_orders(na: int, nb: int, nk: int) -> tuple[int, int, int]:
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
    u, y = _check_record(u, y)
    na, nb, nk = _check_orders(na, nb, nk)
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


def _cov_from_svd(sigma2: float, s: np.ndarray, vt: np.ndarray) -> np.ndarray:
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
    cov = _cov_from_svd(sigma2, sv, vt)
    model = ARXModel.from_theta(
        theta, na, nb, nk, dt_s=dt_s, source=f"ARX least squares (na={na}, nb={nb}, nk={nk})"
    )
    u_arr, y_arr = _check_record(u, y)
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
    u, y = _check_record(u, y)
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
    u, y = _check_record(u, y)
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
        return _arx_recursion(a, b, nk, us, us, y0, u0, True, out)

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
    cov = _cov_from_svd(sigma2, s, vt)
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
