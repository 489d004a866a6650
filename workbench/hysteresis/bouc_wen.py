"""Bouc-Wen hysteresis: continuous model (5.1)-(5.2) and pseudo discrete-time model (5.10).

Continuous Bouc-Wen model, thesis §5.2, Eqs. (5.1)-(5.2)::

    y(t)  = mu k u(t) + (1 - mu) k z(t)                                    (5.1)
    dz/dt = alpha_m du/dt - beta_m |du/dt| |z|^(n-1) z - gamma_m du/dt |z|^n  (5.2)

Pseudo discrete-time Bouc-Wen model, Eqs. (5.7)-(5.10)::

    u_x(k) = (u(k) - lambda u(k-1)) / dt                                   (5.7)
    y(k)   = alpha u_x(k) - beta |u_x(k)| y(k-1) - gamma u_x(k) |y(k-1)|
             + vartheta y(k-1)                                             (5.10)

with alpha = dt alpha_m, beta = dt beta_m, gamma = dt gamma_m (text after Eq. 5.9), and
0 < lambda < 1, 0 < vartheta < 1 (text after Eq. 5.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.reference.catalogue import table_5_1_forgetting
from workbench.validation import (
    as_1d_finite,
    check_finite_scalar,
    check_in_range,
    check_increasing,
    check_int,
    check_positive,
)

# --------------------------------------------------------------------------------------------
# Pseudo discrete-time model, Eq. (5.10)
# --------------------------------------------------------------------------------------------


#: λ and ϑ of Table 5.1 (also the values of Fig. 5.1 and §5.4), read from the shipped CSV.
_LAMBDA, _VARTHETA = table_5_1_forgetting()


@dataclass(frozen=True)
class PseudoBoucWenParams:
    """Parameters of the pseudo discrete-time Bouc-Wen model, Eq. (5.10).

    Parameters
    ----------
    alpha : float
        alpha = dt alpha_m > 0 (the thesis assumes alpha >= alpha_0 > 0 after Eq. 5.10), in
        output unit per (input unit / s) -- e.g. µm·s/V.
    beta : float
        beta = dt beta_m, in s/V (multiplies |u_x| y).
    gamma : float
        gamma = dt gamma_m, in s/V (multiplies u_x |y|).
    lam : float, default 0.9995
        lambda of Eq. (5.5)/(5.7), in (0, 1). Default from Fig. 5.1 and Table 5.1.
    vartheta : float, default 0.9995
        vartheta of Eq. (5.5), in (0, 1). Default from Fig. 5.1 and Table 5.1.
    dt_s : float, default 0.0005
        Sampling period Delta t in s of Eq. (5.7). Default: the 0.5 ms period of the
        chapter 5 experiments (Table 5.1, ERRATA 8). Fig. 5.1 uses 0.001 s
        (:meth:`figure_5_1`).
    """

    alpha: float
    beta: float
    gamma: float
    lam: float = _LAMBDA
    vartheta: float = _VARTHETA
    dt_s: float = 0.0005

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", check_positive(self.alpha, "alpha"))
        object.__setattr__(self, "beta", check_finite_scalar(self.beta, "beta"))
        object.__setattr__(self, "gamma", check_finite_scalar(self.gamma, "gamma"))
        object.__setattr__(
            self, "lam", check_in_range(self.lam, "lam", 0.0, 1.0, lo_open=True, hi_open=True)
        )
        object.__setattr__(
            self,
            "vartheta",
            check_in_range(self.vartheta, "vartheta", 0.0, 1.0, lo_open=True, hi_open=True),
        )
        object.__setattr__(self, "dt_s", check_positive(self.dt_s, "dt_s"))

    @classmethod
    def figure_5_1(cls) -> PseudoBoucWenParams:
        """Fig. 5.1 parameters: alpha=0.0009, beta=0.0005, gamma=-0.0001, lambda=vartheta=0.9995.

        The thesis does not state Delta t for Fig. 5.1; its input is written in 0.001·k, so
        Delta t = 0.001 s is the natural reading (used here).
        """
        return cls(
            alpha=0.0009, beta=0.0005, gamma=-0.0001, lam=_LAMBDA, vartheta=_VARTHETA, dt_s=0.001
        )

    @classmethod
    def section_5_4(cls) -> PseudoBoucWenParams:
        """§5.4 simulation plant: alpha=0.007, beta=0.001, gamma=-0.0015, lambda=vartheta=0.9995.

        §5.4 writes "beta = 0.9995" for vartheta (ERRATA typos). Its reference
        4 sin(2 pi 0.001 k) is written in 0.001·k, so Delta t = 0.001 s is used here.
        """
        return cls(
            alpha=0.007, beta=0.001, gamma=-0.0015, lam=_LAMBDA, vartheta=_VARTHETA, dt_s=0.001
        )


def figure_5_1_input(n_samples: int = 4000) -> np.ndarray:
    """Input of Fig. 5.1: u(k) = 0.75 sin(2 pi 5 0.001 k) / (1 + 0.001 k), k = 0..n-1.

    A 5 Hz sine at 1 ms sampling with decaying amplitude (unitless in the thesis). The figure
    length is not stated; the default 4000 samples (4 s, 20 periods) is an assumption.
    """
    n = check_int(n_samples, "n_samples", minimum=1)
    k = np.arange(n, dtype=np.float64)
    return 0.75 * np.sin(2.0 * np.pi * 5.0 * 0.001 * k) / (1.0 + 1.0 * k * 0.001)


@njit(cache=True)
def pseudo_bouc_wen_update(u, u_prev, y_prev, alpha, beta, gamma, lam, vartheta, dt):
    """One sample of Eq. (5.10) with u_x from Eq. (5.7); njit scalar kernel, no validation.

    Returns y(k) given u(k), u(k-1), y(k-1).
    """
    ux = (u - lam * u_prev) / dt
    return pseudo_bouc_wen_from_ux(ux, y_prev, alpha, beta, gamma, vartheta)


@njit(cache=True)
def pseudo_bouc_wen_from_ux(ux, y_prev, alpha, beta, gamma, vartheta):
    """Eq. (5.10) given the pseudo-derivative u_x(k) of Eq. (5.7); returns y(k)."""
    return alpha * ux - beta * abs(ux) * y_prev - gamma * ux * abs(y_prev) + vartheta * y_prev


@njit(cache=True)
def _pseudo_bw_kernel(u, y_prev, u_prev, alpha, beta, gamma, lam, vartheta, dt, y):
    for k in range(u.shape[0]):
        yk = pseudo_bouc_wen_update(u[k], u_prev, y_prev, alpha, beta, gamma, lam, vartheta, dt)
        y[k] = yk
        y_prev = yk
        u_prev = u[k]


def _check_pbw_params(params: PseudoBoucWenParams) -> PseudoBoucWenParams:
    if not isinstance(params, PseudoBoucWenParams):
        raise ValueError(f"params: must be PseudoBoucWenParams, got {type(params).__name__}")
    return params


def pseudo_derivative(u: ArrayLike, lam: float, dt_s: float, u_prev: float = 0.0) -> np.ndarray:
    """u_x(k) = (u(k) - lambda u(k-1)) / dt, Eq. (5.7), with u(-1) = ``u_prev``.

    Returns the (n,) array of u_x in input unit per s.
    """
    uu = as_1d_finite(u, "u")
    la = check_in_range(lam, "lam", 0.0, 1.0, lo_open=True, hi_open=True)
    dt = check_positive(dt_s, "dt_s")
    up = check_finite_scalar(u_prev, "u_prev")
    prev = np.concatenate(([up], uu[:-1]))
    return (uu - la * prev) / dt


def pseudo_bouc_wen(
    params: PseudoBoucWenParams, u: ArrayLike, y0: float = 0.0, u_prev: float = 0.0
) -> np.ndarray:
    """Output of the pseudo discrete-time Bouc-Wen model (5.10) over a whole sequence.

    Parameters
    ----------
    params : PseudoBoucWenParams
        Model parameters.
    u : array_like, shape (n,)
        Input u(0..n-1).
    y0 : float, default 0.0
        Initial state y(-1), the output before the first sample (the §5.4 "y(0) = 1.2" is
        this state).
    u_prev : float, default 0.0
        Input u(-1) before the first sample, used in u_x(0) (Eq. 5.7).

    Returns
    -------
    numpy.ndarray, shape (n,)
        y(k) for k = 0..n-1.
    """
    p = _check_pbw_params(params)
    uu = as_1d_finite(u, "u")
    yp = check_finite_scalar(y0, "y0")
    up = check_finite_scalar(u_prev, "u_prev")
    y = np.empty_like(uu)
    _pseudo_bw_kernel(uu, yp, up, p.alpha, p.beta, p.gamma, p.lam, p.vartheta, p.dt_s, y)
    return y


class PseudoBoucWenStepper:
    """Per-sample form of Eq. (5.10): ``reset`` / ``step`` / ``state`` / ``diagnostics``.

    Uses the same njit scalar kernel as :func:`pseudo_bouc_wen` (Eq. 5.10 from u_x); outputs
    agree bitwise.

    Parameters
    ----------
    params : PseudoBoucWenParams
        Model parameters.
    y0 : float, default 0.0
        Initial state y(-1).
    u_prev : float, default 0.0
        Initial input u(-1).
    """

    def __init__(self, params: PseudoBoucWenParams, y0: float = 0.0, u_prev: float = 0.0) -> None:
        self.params = _check_pbw_params(params)
        self._y0 = check_finite_scalar(y0, "y0")
        self._u0 = check_finite_scalar(u_prev, "u_prev")
        self._args = (
            params.alpha,
            params.beta,
            params.gamma,
            params.lam,
            params.vartheta,
            params.dt_s,
        )
        self.reset()

    def reset(self, y0: float | None = None, u_prev: float | None = None) -> None:
        """Restore the initial state (values given here replace those given at creation)."""
        if y0 is not None:
            self._y0 = check_finite_scalar(y0, "y0")
        if u_prev is not None:
            self._u0 = check_finite_scalar(u_prev, "u_prev")
        self.y = self._y0
        self.u_prev = self._u0
        self.u_x = math.nan

    def step(self, u: float) -> float:
        """Advance one sample with input u(k); return y(k)."""
        u = check_finite_scalar(u, "u")
        u = float(u)
        a, b, g, la, vt, dt = self._args
        self.u_x = (u - la * self.u_prev) / dt  # Eq. (5.7), computed once
        self.y = pseudo_bouc_wen_from_ux(self.u_x, self.y, a, b, g, vt)
        self.u_prev = u
        return self.y

    @property
    def state(self) -> tuple[float, float]:
        """(y(k), u(k)) after the last step: the model's memory."""
        return (self.y, self.u_prev)

    @property
    def diagnostics(self) -> dict[str, float]:
        """Last ``u_x`` (Eq. 5.7) and ``y``."""
        return {"u_x": self.u_x, "y": self.y}


# --------------------------------------------------------------------------------------------
# Continuous model, Eqs. (5.1)-(5.2)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContinuousBoucWenParams:
    """Parameters of the continuous Bouc-Wen model, Eqs. (5.1)-(5.2).

    The thesis gives no numbers for the continuous model; there are no defaults except
    ``n = 1`` (the case §5.2 goes on to discretise).

    Parameters
    ----------
    mu : float
        Weight between the linear and hysteretic parts, in [0, 1].
    k : float
        Gain k > 0 (output unit per input unit, e.g. µm/V).
    alpha_m, beta_m, gamma_m : float
        Shape parameters of Eq. (5.2) (alpha_m unitless; beta_m, gamma_m in 1/(input unit)
        for n = 1).
    n : float, default 1.0
        Exponent n > 0 of Eq. (5.2).
    """

    mu: float
    k: float
    alpha_m: float
    beta_m: float
    gamma_m: float
    n: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", check_in_range(self.mu, "mu", 0.0, 1.0))
        object.__setattr__(self, "k", check_positive(self.k, "k"))
        object.__setattr__(self, "alpha_m", check_finite_scalar(self.alpha_m, "alpha_m"))
        object.__setattr__(self, "beta_m", check_finite_scalar(self.beta_m, "beta_m"))
        object.__setattr__(self, "gamma_m", check_finite_scalar(self.gamma_m, "gamma_m"))
        object.__setattr__(self, "n", check_positive(self.n, "n"))


@njit(cache=True)
def _bw_rhs(z, ud, a, b, g, n):
    """dz/dt of Eq. (5.2) for constant du/dt = ud."""
    az = abs(z)
    zn = az if n == 1.0 else az**n
    szn = zn if z >= 0.0 else -zn  # |z|^(n-1) z = sign(z) |z|^n
    return a * ud - b * abs(ud) * szn - g * ud * zn


@njit(cache=True)
def _bw_rk4_kernel(t, u, z0, a, b, g, n, substeps, z_out):
    z = z0
    z_out[0] = z
    for k in range(t.shape[0] - 1):
        dt = t[k + 1] - t[k]
        ud = (u[k + 1] - u[k]) / dt
        h = dt / substeps
        for _ in range(substeps):
            k1 = _bw_rhs(z, ud, a, b, g, n)
            k2 = _bw_rhs(z + 0.5 * h * k1, ud, a, b, g, n)
            k3 = _bw_rhs(z + 0.5 * h * k2, ud, a, b, g, n)
            k4 = _bw_rhs(z + h * k3, ud, a, b, g, n)
            z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        z_out[k + 1] = z


def simulate_bouc_wen(
    params: ContinuousBoucWenParams,
    t_s: ArrayLike,
    u: ArrayLike,
    z0: float = 0.0,
    *,
    substeps: int = 20,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the continuous Bouc-Wen model (5.1)-(5.2) for a sampled input.

    Integration method: the input is taken piecewise linear between the samples, so du/dt is
    constant on each interval [t_k, t_{k+1}]; on each interval Eq. (5.2) is integrated with
    classical fixed-step fourth-order Runge-Kutta (RK4) using ``substeps`` equal steps. The
    tests check it against an adaptive high-order reference (scipy DOP853, rtol 1e-12,
    interval by interval) and, for n = 1, against the closed-form solution, to 1e-6.
    Measured with the default 20 substeps at 1 ms sampling (3 V, 2 Hz input): max |z error|
    about 6e-9 for n = 1 (limited by the kink of |z| at z = 0), 5e-11 for n = 1.5, 4e-12 for
    n = 2. For 0 < n < 1 the right-hand side is not Lipschitz at z = 0 and the error is about
    1e-6; raise ``substeps`` there.

    Parameters
    ----------
    params : ContinuousBoucWenParams
        Model parameters.
    t_s : array_like, shape (n,)
        Sample times in s, strictly increasing.
    u : array_like, shape (n,)
        Input samples (e.g. V).
    z0 : float, default 0.0
        Initial hysteretic state z(t_0).
    substeps : int, default 20
        RK4 steps per sample interval (>= 1).

    Returns
    -------
    y : numpy.ndarray, shape (n,)
        Output y(t_k) of Eq. (5.1).
    z : numpy.ndarray, shape (n,)
        Hysteretic state z(t_k).
    """
    if not isinstance(params, ContinuousBoucWenParams):
        raise ValueError(f"params: must be ContinuousBoucWenParams, got {type(params).__name__}")
    t = as_1d_finite(t_s, "t_s")
    uu = as_1d_finite(u, "u")
    if uu.size != t.size:
        raise ValueError(f"u: must have the same length as t_s ({t.size}), got {uu.size}")
    check_increasing(t, "t_s")
    zz0 = check_finite_scalar(z0, "z0")
    ns = check_int(substeps, "substeps", minimum=1)
    z = np.empty_like(uu)
    _bw_rk4_kernel(t, uu, zz0, params.alpha_m, params.beta_m, params.gamma_m, params.n, ns, z)
    y = params.mu * params.k * uu + (1.0 - params.mu) * params.k * z
    return y, z


__all__ = [
    "ContinuousBoucWenParams",
    "PseudoBoucWenParams",
    "PseudoBoucWenStepper",
    "figure_5_1_input",
    "pseudo_bouc_wen",
    "pseudo_bouc_wen_update",
    "pseudo_derivative",
    "simulate_bouc_wen",
]
