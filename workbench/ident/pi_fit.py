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

  LM iterates on the problem reduced by the thin QR factorisation X = Q R
  (:func:`_reduced_lm_problem`): residuals ``R x - Q^T y`` and one constant entry
  ``||y - Q Q^T y||``, N + 2 rows instead of one per sample. Their sum of squares, the
  Jacobian's normal matrix ``J^T J``, its gradient ``J^T f`` and its column norms are those
  of the full problem, so MINPACK takes the same steps and applies the same stopping tests;
  only rounding differs (LM stops at ``max_nfev`` unconverged either way on the thesis data, so
  its weights move by rounding: A by ~4e-5 relative), at a small fraction
  of the cost (each iteration factorised the n x (N+1) Jacobian before).

- ``method="ls"``: plain (unconstrained) least squares, weights of any sign; the fit may
  not be invertible, and then says so (below).

Beyond the thesis (docs/measured-data.md)
-----------------------------------------
- **Bias.** ``bias=True`` adds an output offset b (``PIModel.bias``, µm) as a free parameter.
  It is eliminated exactly by centring X and y (the optimal b for given weights is
  ``mean(y - X x)``), so the constraints above apply unchanged to the other parameters.
- **Invertibility by construction.** With ``method="nnls"`` the gain is held at
  ``A >= min_A``, by default :data:`MIN_GAIN_FRACTION` of the record's mean slope
  ``ptp(y)/ptp(u)``. A = 0 satisfies Eq. (1.9) but has no inverse (Eq. 2.3, A_hat = 1/A).
  The floor is imposed by solving with the plain non-negativity first and, only if A came out
  below it, again with A = min_A + A' (A' >= 0): the problem is convex, so a solution that
  already satisfies the floor is the constrained optimum.
- **Honesty.** Every fit reports ``invertible`` (A > 0 and every loading-curve slope
  S_j = A + mu_1 + ... + mu_j > 0, the conditions of
  :func:`workbench.hysteresis.inverse.inverse_pi`);
  a fit that is not invertible emits a :class:`NonInvertibleFitWarning`.
- **Rank deficiency** is refused with the offending thresholds named, and why each offends.
- **A fit window inside a record.** ``start``/``stop`` fit rows ``[start, stop)`` while the
  play operators run over the whole record from its start, so their states at ``start``
  are the ones the record put them in (the operator-state "carry in"), not zero.
- **Thresholds from the data.** :func:`auto_thresholds` (the rule of ``wb identify``).

Units: u in V (relative to the driver offset), y in µm, thresholds in V, A and mu in µm/V.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike

from workbench.hysteresis.pi_model import PIModel
from workbench.hysteresis.play import check_thresholds, initial_states, play_operators
from workbench.ident.fit_metrics import error_percent_of_range, fit_percent, rmse
from workbench.validation import as_1d_finite, check_int, check_positive

__all__ = [
    "AUTO_N_THRESHOLDS",
    "MIN_GAIN_FRACTION",
    "NonInvertibleFitWarning",
    "PIFit",
    "auto_thresholds",
    "fit_pi",
    "pi_regressors",
    "play_states_at",
]

#: Floor of the gain A in a constrained fit, as a fraction of the mean slope ptp(y)/ptp(u):
#: the inverse's small-signal gain 1/A is then at most 100 times the mean inverse slope.
MIN_GAIN_FRACTION = 0.01

#: Number of thresholds :func:`auto_thresholds` chooses (as many as Table 2.1).
AUTO_N_THRESHOLDS = 16


class NonInvertibleFitWarning(UserWarning):
    """A fitted hysteresis model has no inverse (a gain or loading-curve slope <= 0)."""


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
    invertible : bool
        A > 0 and every slope S_j > 0 (the fitted model has the inverse of Eqs. 2.2-2.4).
    start, stop : int
        The fitted rows ``[start, stop)`` of the record (residuals are for these rows).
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
    invertible: bool = True
    start: int = 0
    stop: int = 0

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


def play_states_at(
    u: ArrayLike, thresholds: ArrayLike, index: int, w0: ArrayLike | float | None = None
) -> np.ndarray:
    """The play operators' states just before sample ``index`` of a record, shape (N,).

    They are what the record's input ``u[:index]`` left them in, starting from ``w0`` (None
    -> zeros): the initial states of a model run or fit that starts at ``index``.
    """
    uu = as_1d_finite(u, "u")
    r = check_thresholds(thresholds, "thresholds")
    i = check_int(index, "index", minimum=0)
    if i > uu.size:
        raise ValueError(f"index: must be at most the record length {uu.size}, got {i}")
    w = initial_states(w0, r.size, "w0")
    return play_operators(uu[:i], r, w)[-1] if i > 0 else w


def auto_thresholds(u: ArrayLike, n: int = AUTO_N_THRESHOLDS) -> np.ndarray:
    """Thresholds from the excited input range: ``r_i = i R / (2 (n + 1))``, i = 1..n, V.

    R = max(u) - min(u) is the input range of the fitted window. The rule is fixed (no
    search per record): n thresholds equally spaced strictly inside (0, R/2). r = 0 would
    duplicate the linear term (F_0[u] = u) and a play with r >= R/2 never moves once the
    input cycles within R, so both ends are left out.
    """
    uu = as_1d_finite(u, "u", min_len=2)
    k = check_int(n, "n", minimum=1)
    rng = float(np.ptp(uu))
    if not rng > 0:
        raise ValueError("u: the input is constant, so no threshold is ever excited")
    return np.arange(1, k + 1) * rng / (2.0 * (k + 1))


def _rank_problems(X: np.ndarray, r: np.ndarray, bias: bool, u: np.ndarray) -> list[str]:
    """Why the fit's regressors are rank deficient: one phrase per offending threshold."""
    problems = []
    excited = float(np.ptp(u))
    scale = 1e-12 * max(1.0, float(np.max(np.abs(u))))
    flat = [j for j in range(r.size) if float(np.ptp(X[:, j + 1])) <= scale]
    for j in range(r.size):
        if r[j] == 0.0:
            problems.append("r = 0 V duplicates the linear term A u (F_0[u] = u)")
        elif j in flat and (bias or len(flat) > 1 or not np.any(X[:, j + 1])):
            problems.append(
                f"r = {r[j]:.6g} V never moves in the fit window (the input's excited range "
                f"there is {excited:.6g} V; a play moves only where the input travels more than "
                "2r, so r beyond half the range is never excited)"
            )
    if not problems:
        cols = np.column_stack([X, np.ones(X.shape[0])]) if bias else X
        _, rr, piv = scipy.linalg.qr(cols, mode="economic", pivoting=True)
        d = np.abs(np.diag(rr))
        tail = [int(c) for c, v in zip(piv, d, strict=True) if v <= d[0] * cols.shape[0] * 1e-13]
        names = [
            "A u" if c == 0 else "bias" if c == r.size + 1 else f"r = {r[c - 1]:.6g} V"
            for c in tail
        ]
        problems.append(
            f"{', '.join(names)}: a linear combination of the other regressors over the fit "
            "window (the plays move together there)"
        )
    return problems


def _solve_nnls(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    # ||X x - y||^2 = ||R x - Q^T y||^2 + const (economic QR): same minimiser, and the
    # active-set iterations work on a (N+1)x(N+1) system instead of n x (N+1).
    Q, Rm = np.linalg.qr(X)
    x, _ = scipy.optimize.nnls(Rm, Q.T @ y)
    return x


def _reduced_lm_problem(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(R, Q^T y, ||y - Q Q^T y||)`` of the thin QR X = Q R: for any x,
    ``||X x - y||^2 = ||R x - Q^T y||^2 + ||y - Q Q^T y||^2`` and ``X^T X = R^T R`` (the
    reduced LM problem of the module docstring)."""
    Q, R = np.linalg.qr(X)
    c = Q.T @ y
    return R, c, float(np.linalg.norm(y - Q @ c))


def is_invertible(model: PIModel) -> bool:
    """A > 0 and every loading-curve slope S_j > 0 (Eqs. 2.2-2.4 then give the inverse)."""
    return bool(model.A > 0 and np.all(model.cumulative_slopes() > 0))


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
    bias: bool = False,
    min_A: float | str = "auto",
    start: int = 0,
    stop: int | None = None,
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
    method : {"nnls", "lm", "ls"}
        Non-negative least squares, Levenberg-Marquardt (Appendix A) or unconstrained least
        squares; see module docstring.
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
    bias : bool, default False
        Fit an output offset b too (beyond the thesis; False is Eq. 1.10 as printed).
    min_A : float or "auto", default "auto"
        NNLS only: floor of A, µm/V; "auto" is :data:`MIN_GAIN_FRACTION` x ptp(y)/ptp(u) of
        the fitted rows; 0 is the plain non-negativity of Eq. (1.9).
    start, stop : int
        Fit the rows ``[start, stop)`` (default the whole record); the operators run from
        the record's start (``w0``), so the window starts in the state the record left.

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
    if method not in ("nnls", "lm", "ls"):
        raise ValueError(f"method: must be 'nnls', 'lm' or 'ls', got {method!r}")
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
    i0 = check_int(start, "start", minimum=0)
    i1 = uu.size if stop is None else check_int(stop, "stop", minimum=1)
    if not i0 < i1 <= uu.size:
        raise ValueError(f"stop: need 0 <= start < stop <= {uu.size}, got [{i0}, {i1})")
    p = r.size + 1 + int(bool(bias))
    if i1 - i0 <= p:
        raise ValueError(f"u: needs more than {p} samples (the parameters) to fit, got {i1 - i0}")
    w_init = initial_states(w0, r.size, "w0")
    X = pi_regressors(uu, r, w_init)
    if i0 != 0 or i1 != uu.size:
        X, uu, yy = X[i0:i1], uu[i0:i1], yy[i0:i1]
    cols = np.column_stack([X, np.ones(X.shape[0])]) if bias else X
    rank = int(np.linalg.matrix_rank(cols))
    if rank < p:
        why = "; ".join(_rank_problems(X, r, bool(bias), uu))
        raise ValueError(
            f"thresholds: the regressors are rank deficient (rank {rank} < {p}): {why}"
        )
    if bias:  # the optimal offset for any x is mean(y - X x): centre and solve for x alone
        X_mean, y_mean = X.mean(axis=0), float(yy.mean())
        Xs, ys = X - X_mean, yy - y_mean
    else:
        Xs, ys = X, yy

    info: dict = {"rank": rank}
    if method == "nnls":
        x = _solve_nnls(Xs, ys)
        floor = _gain_floor(min_A, uu, yy)
        if x[0] < floor:  # convex problem: re-solve only when the floor is active
            x = _solve_nnls(Xs, ys - floor * Xs[:, 0])
            x[0] += floor
        info["min_A"] = floor
        info["rnorm"] = float(np.linalg.norm(Xs @ x - ys))
    elif method == "ls":
        x = np.linalg.lstsq(Xs, ys, rcond=None)[0]
        info["rnorm"] = float(np.linalg.norm(Xs @ x - ys))
    else:
        X, yy_fit = Xs, ys
        if x0 is None:
            s = X.sum(axis=1)
            c = float(s @ yy_fit) / float(s @ s)
            xs = np.full(p, c if c > 0 else 1e-3)
        else:
            xs = as_1d_finite(x0, "x0")
            if xs.size != p:
                raise ValueError(f"x0: needs N + 1 = {p} entries (A, mu_1..mu_N), got {xs.size}")
        kw = {} if max_nfev is None else {"max_nfev": max_nfev}
        Rx, c_fit, rest = _reduced_lm_problem(X, yy_fit)
        if lm_nonnegative == "square":
            if np.any(xs <= 0):
                # x = p**2 has a zero Jacobian column at p = 0: a zero start never moves
                raise ValueError(
                    "x0: must be positive with lm_nonnegative='square' (an entry 0 has a zero "
                    "Jacobian column in x = p**2 and would stay 0)"
                )
            sol = scipy.optimize.least_squares(
                lambda q: np.append(Rx @ (q * q) - c_fit, rest),
                np.sqrt(xs),
                jac=lambda q: np.vstack([Rx * (2.0 * q), np.zeros(q.size)]),
                method="lm",
                ftol=tol,
                xtol=tol,
                gtol=tol,
                **kw,
            )
            x = sol.x * sol.x
        else:
            J = np.vstack([Rx, np.zeros(p)])
            sol = scipy.optimize.least_squares(
                lambda q: np.append(Rx @ q - c_fit, rest),
                xs,
                jac=lambda q: J,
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

    b = y_mean - float(X_mean @ x) if bias else 0.0
    model = PIModel(thresholds=r, weights=x[1:], A=float(x[0]), bias=b)
    y_model = Xs @ x + y_mean if bias else X @ x
    res = yy - y_model
    invertible = is_invertible(model)
    if not invertible:
        warnings.warn(
            NonInvertibleFitWarning(
                f"fit_pi: the fitted model has no inverse (A = {model.A:.6g} µm/V, smallest "
                f"loading-curve slope {float(model.cumulative_slopes().min()):.6g} µm/V); "
                "use method='nnls' (A held above min_A)"
            ),
            stacklevel=2,
        )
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
        invertible=invertible,
        start=i0,
        stop=i1,
    )


def _gain_floor(min_A: float | str, u: np.ndarray, y: np.ndarray) -> float:
    if isinstance(min_A, str):
        if min_A != "auto":
            raise ValueError(f"min_A: must be a number >= 0 or 'auto', got {min_A!r}")
        du = float(np.ptp(u))
        return MIN_GAIN_FRACTION * float(np.ptp(y)) / du if du > 0 else 0.0
    floor = float(min_A)
    if not (np.isfinite(floor) and floor >= 0):
        raise ValueError(f"min_A: must be a number >= 0 or 'auto', got {min_A!r}")
    return floor
