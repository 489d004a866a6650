"""Prediction matrices and the unconstrained MPC gain shared by MPC and AMPC (thesis §4.2).

The nominal model is the second-order ARX model (3.1)/(4.10)

    y(k) = -a1 y(k-1) - a2 y(k-2) + b1 u(k-1) + b2 u(k-2),

written in the incremental state-space form (4.11)-(4.12) with state
``x(k) = [x1(k), x2(k), x3(k)] = [y(k-1), y(k), u(k-1)]`` and input ``Δu(k) = u(k) - u(k-1)``:

    M = [[0, 1, 0], [-a2, -a1, b1 + b2], [0, 0, 1]],  N = [0, b1, n3]^T,  Q = [0, 1, 0].

The input vector ``N`` (new finding, not in ERRATA): Eq. (4.12) prints ``N = [0, b1, 0]^T``,
but the third state is ``x3(k+1) = u(k) = u(k-1) + Δu(k)`` (the line above (4.12)), and the
general incremental form (4.3) has ``[B; I]`` there, so consistency needs ``n3 = 1``.
With ``n3 = 0`` the predictor treats each ``Δu`` as a one-sample pulse whose effect on ``u``
vanishes after one step, which is not the system the receding-horizon law then drives
(``u(k) = u(k-1) + Δu(k)`` persists). ``n3 = 1`` ("consistent") is the default;
``n3 = 0`` ("printed") reproduces (4.12)-(4.13) as typeset. Only with ``n3 = 1`` do the
predictions ``F x + H ΔU`` equal running (4.10) forward.

The predictions (4.5)-(4.7) over ``N_p`` steps are ``Ŷ = F x + H ΔU`` with (4.13)

    F[j, :] = Q M^(j+1),   H[j, i] = Q M^(j-i) N  (j >= i, else 0),   j, i = 0 .. N_p-1,

and the minimiser of the cost (4.1)/(4.8) with ``ω(i) = ω`` and ``ρ(i) = ρ`` is (4.9)/(4.14)

    ΔU = (ω HᵀH + ρ I)⁻¹ ω Hᵀ (Y_d - F x).

Only ``Δu(k)`` is applied (receding horizon), so a step needs only the first row
``K = e1ᵀ (ω HᵀH + ρ I)⁻¹ ω Hᵀ`` (length ``N_p``) and ``K_x = Fᵀ K`` (length 3):

    Δu(k) = K · Y_d - K_x · x(k).

Because ``G = ω HᵀH + ρ I`` is symmetric, ``K = ω H z`` with ``G z = e1``; ``z`` is found by a
Cholesky factorisation of the ``N_p × N_p`` matrix ``G`` (positive definite when ``ρ > 0`` or
``QN ≠ 0``). Every function here is a numba kernel (:func:`workbench.hot_kernel.hot_kernel`)
that writes into preallocated arrays, so the adaptive controller can rebuild the gain every
sample without allocating (§4.3.2, §4.4).
"""

from __future__ import annotations

import numpy as np

from workbench.hot_kernel import hot_kernel

#: Third entry of N for each reading of Eq. (4.12) (see the module docstring).
N_FORMS = {"consistent": 1.0, "printed": 0.0}

#: Relative pivot threshold below which the Cholesky factorisation of ``G`` is declared
#: singular (the gain is then not updated; see :func:`mpc_gain`).
PIVOT_RTOL = 1e-12


@hot_kernel
def build_prediction(a1, a2, b1, b2, n3, n_p, H, F):  # pragma: no cover - numba
    """Fill ``H`` (``n_p × n_p``) and ``F`` (``n_p × 3``) of Eq. (4.13) for the model (4.12).

    Parameters
    ----------
    a1, a2, b1, b2 : float
        ARX coefficients of Eq. (4.10) (``a`` dimensionless, ``b`` in µm/V).
    n3 : float
        Third entry of ``N`` (1 "consistent", 0 "printed"; :data:`N_FORMS`).
    n_p : int
        Prediction horizon ``N_p`` (≥ 1).
    H : ndarray, shape (>= n_p, >= n_p)
        Output: lower-triangular Toeplitz matrix with ``H[j, i] = Q M^(j-i) N`` (µm/V).
    F : ndarray, shape (>= n_p, 3)
        Output: rows ``Q M^(j+1)`` (µm/µm, µm/µm, µm/V).
    """
    # r = Q M^j as a row vector, starting from Q = [0, 1, 0].
    r0 = 0.0
    r1 = 1.0
    r2 = 0.0
    bsum = b1 + b2
    for j in range(n_p):
        # h_j = Q M^j N = r1 * b1 + r2 * n3 (N = [0, b1, n3]).
        h = r1 * b1 + r2 * n3
        for i in range(n_p - j):
            H[i + j, i] = h
        # r <- r M  (M = [[0, 1, 0], [-a2, -a1, b1 + b2], [0, 0, 1]]).
        n0 = -a2 * r1
        n1 = r0 - a1 * r1
        n2 = bsum * r1 + r2
        r0 = n0
        r1 = n1
        r2 = n2
        F[j, 0] = r0
        F[j, 1] = r1
        F[j, 2] = r2
    # Strict upper triangle is zero (Eq. 4.13).
    for j in range(n_p):
        for i in range(j + 1, n_p):
            H[j, i] = 0.0


@hot_kernel
def mpc_gain(H, F, n_p, rho, omega, G, z, K, Kx):  # pragma: no cover - numba
    """First-row gain of Eq. (4.14): ``K = e1ᵀ (ω HᵀH + ρI)⁻¹ ω Hᵀ`` and ``K_x = Fᵀ K``.

    Parameters
    ----------
    H, F : ndarray
        Prediction matrices from :func:`build_prediction`.
    n_p : int
        Prediction horizon ``N_p``.
    rho : float
        Input-increment weight ``ρ`` of Eq. (4.1) (µm²/V²), ``ρ >= 0``.
    omega : float
        Output weight ``ω`` of Eq. (4.1), ``ω > 0``.
    G : ndarray, shape (>= n_p, >= n_p)
        Work array; on return holds the Cholesky factor ``L`` (lower triangle) of ``G``.
    z : ndarray, shape (>= n_p,)
        Work array; on return ``G⁻¹ e1``.
    K : ndarray, shape (>= n_p,)
        Output: gain on ``Y_d`` (V/µm). Written only on success.
    Kx : ndarray, shape (>= 3,)
        Output: gain on the state ``x(k)``. Written only on success.

    Returns
    -------
    bool
        ``True`` on success; ``False`` if ``G`` is numerically singular or not finite (then
        ``K`` and ``Kx`` keep their previous values).
    """
    # G = omega H^T H + rho I (symmetric; fill the lower triangle and diagonal).
    scale = 0.0
    for i in range(n_p):
        for j in range(i + 1):
            s = 0.0
            for m in range(i, n_p):  # H is lower triangular: H[m, i] = 0 for m < i
                s += H[m, i] * H[m, j]
            G[i, j] = omega * s
        G[i, i] += rho
        if G[i, i] > scale:
            scale = G[i, i]
    if not (scale > 0.0) or not np.isfinite(scale):
        return False
    # In-place Cholesky G = L L^T (lower triangle).
    for j in range(n_p):
        d = G[j, j]
        for m in range(j):
            d -= G[j, m] * G[j, m]
        if not (d > PIVOT_RTOL * scale):
            return False
        d = np.sqrt(d)
        G[j, j] = d
        for i in range(j + 1, n_p):
            s = G[i, j]
            for m in range(j):
                s -= G[i, m] * G[j, m]
            G[i, j] = s / d
    # Solve L w = e1, then L^T z = w.
    for i in range(n_p):
        s = 1.0 if i == 0 else 0.0
        for m in range(i):
            s -= G[i, m] * z[m]
        z[i] = s / G[i, i]
    for i in range(n_p - 1, -1, -1):
        s = z[i]
        for m in range(i + 1, n_p):
            s -= G[m, i] * z[m]
        z[i] = s / G[i, i]
    # K = omega H z  (row e1^T G^-1 omega H^T, transposed), Kx = F^T K. First check that
    # every entry is finite so that a failure leaves K and Kx untouched.
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for j in range(n_p):
        s = 0.0
        for i in range(j + 1):
            s += H[j, i] * z[i]
        if not np.isfinite(s):
            return False
        c0 += F[j, 0] * s
        c1 += F[j, 1] * s
        c2 += F[j, 2] * s
    if not (np.isfinite(c0) and np.isfinite(c1) and np.isfinite(c2)):
        return False
    k0 = 0.0
    k1 = 0.0
    k2 = 0.0
    for j in range(n_p):
        s = 0.0
        for i in range(j + 1):
            s += H[j, i] * z[i]
        s *= omega
        K[j] = s
        k0 += F[j, 0] * s
        k1 += F[j, 1] * s
        k2 += F[j, 2] * s
    Kx[0] = k0
    Kx[1] = k1
    Kx[2] = k2
    return True


@hot_kernel
def mpc_increment(K, Kx, yd, n_p, hold, x0, x1, x2):  # pragma: no cover - numba
    """``Δu(k) = K · Y_d - K_x · x(k)`` (first element of Eq. 4.14), in V.

    ``Y_d = [y_d(k+1), ..., y_d(k+N_p)] = yd[1 : n_p + 1]`` when ``hold`` is false
    ("preview", the literal Eq. 4.1), or ``y_d(k)`` repeated ``N_p`` times (``yd[0]``) when
    ``hold`` is true ("hold", ERRATA 5). ``x = [y(k-1), y(k), u(k-1)]``.
    """
    s = 0.0
    if hold:
        ksum = 0.0
        for j in range(n_p):
            ksum += K[j]
        s = ksum * yd[0]
    else:
        for j in range(n_p):
            s += K[j] * yd[j + 1]
    return s - (Kx[0] * x0 + Kx[1] * x1 + Kx[2] * x2)


def prediction_matrices(
    a1: float, a2: float, b1: float, b2: float, n_p: int, n_form: str = "consistent"
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(H, F)`` of Eq. (4.13) as new arrays (convenience wrapper, not for hot loops).

    Parameters
    ----------
    a1, a2, b1, b2 : float
        ARX coefficients of Eq. (4.10).
    n_p : int
        Prediction horizon ``N_p`` (≥ 1).
    n_form : {"consistent", "printed"}
        Reading of ``N`` in Eq. (4.12) (module docstring).

    Returns
    -------
    H : ndarray, shape (n_p, n_p)
    F : ndarray, shape (n_p, 3)
    """
    if n_form not in N_FORMS:
        raise ValueError(f"n_form: must be one of {tuple(N_FORMS)}, got {n_form!r}")
    H = np.zeros((n_p, n_p))
    F = np.zeros((n_p, 3))
    build_prediction(float(a1), float(a2), float(b1), float(b2), N_FORMS[n_form], int(n_p), H, F)
    return H, F
