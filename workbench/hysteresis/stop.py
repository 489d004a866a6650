"""The stop (elastic-plastic) operator, thesis §1.3.2.1, Eqs. (1.3)-(1.4).

    E_r[u; w_{-1}](0) = e_r(u(0) - w_{-1}),
    E_r[u; w_{-1}](k) = e_r(u(k) - u(k-1) + E_r[u; w_{-1}](k-1)),
    e_r(v)            = min(r, max(-r, v)).                               (1.4)

Eq. (1.3) states the recursion from the last turning point k_i; for sampled input joined
linearly each sample is a knot, which gives the per-sample recursion above. The initial state
w_{-1} has the same meaning as for the play operator (Eq. 1.7), so that, in exact arithmetic,
E_r[u; w] = u - F_r[u; w] (the stop is the complement of the play). In floating point the two
recursions may differ by rounding (a few ulp).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.validation import as_1d_finite, check_finite_scalar, check_positive


@njit(cache=True)
def stop_update(du: float, r: float, e: float) -> float:
    """One step of the stop operator, e_r(du + e) = min(r, max(-r, du + e)), Eq. (1.3)-(1.4).

    Parameters
    ----------
    du : float
        Input increment u(k) - u(k-1) (for k = 0: u(0) - w_{-1} with ``e = 0``).
    r : float
        Threshold r >= 0.
    e : float
        Previous output of the stop operator.
    """
    return min(r, max(-r, du + e))


@njit(cache=True)
def _stop_sequence(u, r, w0, out):
    e = min(r, max(-r, u[0] - w0))
    out[0] = e
    for k in range(1, u.shape[0]):
        e = min(r, max(-r, u[k] - u[k - 1] + e))
        out[k] = e


def stop_operator(u: ArrayLike, r: float, w0: float = 0.0) -> np.ndarray:
    """Output of one stop operator over a whole input sequence, Eqs. (1.3)-(1.4).

    Parameters
    ----------
    u : array_like, shape (n,)
        Input samples.
    r : float
        Threshold (yield level) r >= 0, same unit as ``u``.
    w0 : float, default 0.0
        Initial state w_{-1} of Eq. (1.3): E(0) = e_r(u(0) - w0). It is the play operator's
        initial state, so ``stop_operator(u, r, w0) == u - play_operator(u, r, w0)`` up to
        rounding.

    Returns
    -------
    numpy.ndarray, shape (n,)
        E_r[u; w0](k), always within [-r, r].
    """
    uu = as_1d_finite(u, "u")
    rr = check_positive(r, "r", allow_zero=True)
    w = check_finite_scalar(w0, "w0")
    out = np.empty_like(uu)
    _stop_sequence(uu, rr, w, out)
    return out


__all__ = ["stop_operator", "stop_update"]
