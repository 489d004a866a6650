"""The play (backlash) operator, thesis §1.3.2.2, Eqs. (1.7)-(1.8).

For a threshold r >= 0 and an initial state w_{-1}, the discrete play operator is

    F_r[u; w_{-1}](0) = f_r(u(0), w_{-1}),
    F_r[u; w_{-1}](k) = f_r(u(k), F_r[u; w_{-1}](k-1)),
    f_r(u, w)         = max(u - r, min(u + r, w)).                         (1.8)

The thesis prints the first line of (1.7) as ``f_r(u(0) - w_{-1})``; with the two-argument
f_r of (1.8) the only reading is f_r(u(0), w_{-1}), which is what is implemented. Evaluating
f_r once per sample is exact for the piecewise-monotone input obtained by joining the samples
linearly, because the operator is rate independent: only the values at the knots (the
samples) matter.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.validation import (
    as_1d_finite,
    check_finite_scalar,
    check_increasing,
    check_positive,
)


@njit(cache=True)
def play_update(u: float, r: float, w: float) -> float:
    """One step of the play operator, f_r(u, w) = max(u - r, min(u + r, w)), Eq. (1.8).

    A numba-compiled scalar kernel, callable from other ``@njit`` kernels (e.g. the rig
    simulator). It does not validate its arguments.

    Parameters
    ----------
    u : float
        Input at this sample (any unit; the output has the same unit).
    r : float
        Threshold r >= 0 (same unit as ``u``).
    w : float
        Previous output (state) of the operator.

    Returns
    -------
    float
        The new output, which lies in [u - r, u + r].
    """
    return max(u - r, min(u + r, w))


@njit(cache=True)
def _play_sequence(u, r, w0, out):
    w = w0
    for k in range(u.shape[0]):
        w = max(u[k] - r, min(u[k] + r, w))
        out[k] = w
    return w


@njit(cache=True)
def _play_matrix(u, thresholds, w, out):
    """Fill out[k, i] = F_{r_i}[u](k); ``w`` (N,) holds the state and is updated in place."""
    n = u.shape[0]
    m = thresholds.shape[0]
    for k in range(n):
        uk = u[k]
        for i in range(m):
            r = thresholds[i]
            wi = max(uk - r, min(uk + r, w[i]))
            w[i] = wi
            out[k, i] = wi


def check_thresholds(thresholds: ArrayLike, name: str = "thresholds") -> np.ndarray:
    """Validate play/stop thresholds: 1-D, finite, >= 0, strictly increasing (§2.2)."""
    r = as_1d_finite(thresholds, name)
    if np.any(r < 0):
        raise ValueError(f"{name}: must be non-negative, got min {r.min()}")
    return check_increasing(r, name)  # r_1 < r_2 < ... < r_N (§2.2)


def initial_states(w0: ArrayLike | float | None, n_ops: int, name: str = "w0") -> np.ndarray:
    """Return the (N,) float64 array of initial operator states (None -> zeros).

    A scalar is broadcast to every operator.
    """
    if w0 is None:
        return np.zeros(n_ops)
    if np.ndim(w0) == 0:
        return np.full(n_ops, check_finite_scalar(w0, name))
    w = as_1d_finite(w0, name)
    if w.size != n_ops:
        raise ValueError(f"{name}: must have one state per operator ({n_ops}), got {w.size}")
    return w.copy()


def play_operator(u: ArrayLike, r: float, w0: float = 0.0) -> np.ndarray:
    """Output of one play operator over a whole input sequence, Eqs. (1.7)-(1.8).

    Parameters
    ----------
    u : array_like, shape (n,)
        Input samples (e.g. V).
    r : float
        Threshold r >= 0, same unit as ``u``.
    w0 : float, default 0.0
        Initial state w_{-1} of Eq. (1.7) (the output "before" sample 0).

    Returns
    -------
    numpy.ndarray, shape (n,)
        F_r[u; w0](k) for k = 0..n-1; always within u(k) +/- r.
    """
    uu = as_1d_finite(u, "u")
    rr = check_positive(r, "r", allow_zero=True)
    w = check_finite_scalar(w0, "w0")
    out = np.empty_like(uu)
    _play_sequence(uu, rr, w, out)
    return out


def play_operators(
    u: ArrayLike, thresholds: ArrayLike, w0: ArrayLike | float | None = None
) -> np.ndarray:
    """Outputs of N play operators driven by the same input, Eq. (1.8) for each threshold.

    This is the regressor matrix of the PI model (1.10): y = A u + P @ mu.

    Parameters
    ----------
    u : array_like, shape (n,)
        Input samples (e.g. V).
    thresholds : array_like, shape (N,)
        Thresholds r_1 < ... < r_N, all >= 0, same unit as ``u``.
    w0 : array_like of shape (N,), float or None, default None
        Initial states w_{-1} of each operator (None -> zeros; a scalar is broadcast).

    Returns
    -------
    numpy.ndarray, shape (n, N)
        ``P[k, i] = F_{r_i}[u; w0_i](k)``.
    """
    uu = as_1d_finite(u, "u")
    r = check_thresholds(thresholds)
    w = initial_states(w0, r.size)
    out = np.empty((uu.size, r.size))
    _play_matrix(uu, r, w, out)
    return out


__all__ = ["check_thresholds", "initial_states", "play_operator", "play_operators", "play_update"]
