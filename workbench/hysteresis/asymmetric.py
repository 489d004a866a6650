"""An asymmetric Prandtl-Ishlinskii model and its numerical inverse (beyond the thesis).

The thesis's future work (§6.3): "classical PI model can be modified so that it has ability to
describe asymmetric hysteresis". The classical model (1.10) is odd-symmetric about the centre
of every loop. Replacing its linear term A·u by a polynomial input function gives the
*modified* (polynomial-input) PI model

    y(k) = P(u(k)) + Σ_{i=1..N} μ_i F_{r_i}[u](k),     P(u) = c_1 u + c_2 u² + ... + c_d u^d,

which is asymmetric as soon as an even coefficient is non-zero. With ``c = (A,)`` it *is*
Eq. (1.10), bit for bit (same kernel arithmetic, see the tests).

The inverse has no closed form like Eqs. (2.2)-(2.4). But if P is strictly increasing on the
command range and μ_i ≥ 0, the output at sample k is a strictly increasing function of u(k)
given the operator states w(k−1) (each play output is non-decreasing in u). So each sample of
the inverse is a one-dimensional root find, done here by bisection to 1e-12 V on the command
range, followed by the operators' update with the root: the composition with the forward
model is the identity to that tolerance wherever y_d is reachable within the range.

An optional output offset (bias) b, µm, is added to y; the inverse solves for ``y_d - b``.
A fitted model carries the command range it was fitted on (``u_range_V``); its inverse
searches that range unless told otherwise (issue 12: a ±150 V record inverted on the thesis's
−30..120 V would silently saturate at 120 V).

Units: u in V (relative to the 30 V offset, §2.4), thresholds in V, μ_i and c_1 in µm/V,
c_j in µm/V^j, y and b in µm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.hysteresis.pi_model import PIModel
from workbench.hysteresis.play import check_thresholds, initial_states
from workbench.validation import as_1d_finite, check_finite_scalar

#: Bisection stops when the bracket is narrower than this, V.
INVERSE_TOL_V = 1e-12


@dataclass(frozen=True, eq=False)
class AsymmetricPIModel:
    """Polynomial-input PI model. ``poly = (c_1, ..., c_d)``; the constant is ``bias``.

    Parameters
    ----------
    thresholds : array_like, shape (N,)
        Play thresholds, V, strictly increasing, ≥ 0.
    weights : array_like, shape (N,)
        μ_i ≥ 0, µm/V (the inverse needs a monotone model).
    poly : array_like, shape (d,)
        c_1 .. c_d of P(u), µm/V^j; d ≥ 1.
    bias : float, default 0.0
        Output offset b, µm.
    u_range_V : (float, float) or None
        The command range the model was fitted on (and is invertible on), V; the default
        search range of its inverse. None: not known (the inverse then needs a range).
    """

    thresholds: np.ndarray
    weights: np.ndarray
    poly: np.ndarray
    bias: float = 0.0
    u_range_V: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        r = check_thresholds(self.thresholds, "thresholds").copy()
        mu = as_1d_finite(self.weights, "weights").copy()
        if mu.size != r.size:
            raise ValueError(f"weights: need one weight per threshold ({r.size}), got {mu.size}")
        if np.any(mu < 0):
            raise ValueError("weights: must be non-negative for a monotone, invertible model")
        c = as_1d_finite(self.poly, "poly").copy()
        for arr in (r, mu, c):
            arr.setflags(write=False)
        object.__setattr__(self, "thresholds", r)
        object.__setattr__(self, "weights", mu)
        object.__setattr__(self, "poly", c)
        object.__setattr__(self, "bias", check_finite_scalar(self.bias, "bias"))
        if self.u_range_V is not None:
            object.__setattr__(self, "u_range_V", _range_pair(self.u_range_V))

    @classmethod
    def from_pi(cls, model: PIModel) -> AsymmetricPIModel:
        """The classical model (1.10) as the special case ``poly = (A,)``."""
        return cls(model.thresholds, model.weights, np.array([model.A]))

    @property
    def n_operators(self) -> int:
        """N, the number of play operators."""
        return int(self.thresholds.size)

    def slope_min(self, u_min_V: float, u_max_V: float, n: int = 2001) -> float:
        """Smallest P'(u) on [u_min_V, u_max_V] (sampled on ``n`` points), µm/V."""
        u = np.linspace(u_min_V, u_max_V, n)
        powers = np.arange(1, self.poly.size + 1)
        dp = sum(j * c * u ** (j - 1) for j, c in zip(powers, self.poly, strict=True))
        return float(np.min(dp))


@njit(cache=True)
def _poly(c, u):
    """Horner evaluation of c_1 u + ... + c_d u^d."""
    acc = 0.0
    for j in range(c.shape[0] - 1, -1, -1):
        acc = (acc + c[j]) * u
    return acc


@njit(cache=True)
def asym_step_kernel(uk, r, mu, c, w):
    """One forward sample; updates the play states ``w`` in place. For use in njit code."""
    acc = _poly(c, uk)
    for i in range(r.shape[0]):
        wi = max(uk - r[i], min(uk + r[i], w[i]))
        w[i] = wi
        acc += mu[i] * wi
    return acc


@njit(cache=True)
def _forward_kernel(u, r, mu, c, w, y):
    for k in range(u.shape[0]):
        y[k] = asym_step_kernel(u[k], r, mu, c, w)


@njit(cache=True)
def _output_given_state(uk, r, mu, c, w):
    acc = _poly(c, uk)
    for i in range(r.shape[0]):
        acc += mu[i] * max(uk - r[i], min(uk + r[i], w[i]))
    return acc


@njit(cache=True)
def inverse_step_kernel(yd, r, mu, c, w, u_lo, u_hi, tol):
    """One inverse sample: the u in [u_lo, u_hi] whose output given ``w`` is ``yd``
    (bisection), then the play update with it. Saturates at the range ends."""
    lo = u_lo
    hi = u_hi
    if _output_given_state(lo, r, mu, c, w) >= yd:
        hi = lo
    elif _output_given_state(hi, r, mu, c, w) <= yd:
        lo = hi
    else:
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if _output_given_state(mid, r, mu, c, w) < yd:
                lo = mid
            else:
                hi = mid
    uk = 0.5 * (lo + hi)
    for i in range(r.shape[0]):
        w[i] = max(uk - r[i], min(uk + r[i], w[i]))
    return uk


@njit(cache=True)
def _inverse_kernel(yd, r, mu, c, w, u_lo, u_hi, tol, u):
    for k in range(yd.shape[0]):
        u[k] = inverse_step_kernel(yd[k], r, mu, c, w, u_lo, u_hi, tol)


def _check(model: AsymmetricPIModel) -> AsymmetricPIModel:
    if not isinstance(model, AsymmetricPIModel):
        raise ValueError(f"model: must be an AsymmetricPIModel, got {type(model).__name__}")
    return model


def asym_pi_output(
    model: AsymmetricPIModel, u: ArrayLike, w0: ArrayLike | float | None = None
) -> np.ndarray:
    """Forward model over a whole input sequence (µm), play states starting at ``w0``."""
    m = _check(model)
    uu = as_1d_finite(u, "u")
    w = initial_states(w0, m.n_operators)
    y = np.empty_like(uu)
    _forward_kernel(uu, m.thresholds, m.weights, m.poly, w, y)
    if m.bias != 0.0:
        y += m.bias
    return y


def _range_pair(u_range_V) -> tuple[float, float]:
    try:
        lo, hi = (check_finite_scalar(v, "u_range_V") for v in u_range_V)
    except (TypeError, ValueError):
        raise ValueError("u_range_V: must be a pair (u_min_V, u_max_V) of numbers") from None
    if not lo < hi:
        raise ValueError(f"u_range_V: must be increasing, got ({lo}, {hi})")
    return lo, hi


def _check_range(
    model: AsymmetricPIModel, u_range_V: tuple[float, float] | None
) -> tuple[float, float]:
    if u_range_V is None:
        if model.u_range_V is None:
            raise ValueError(
                "u_range_V: the model carries no fitted command range; give the range to "
                "search (e.g. the command limits)"
            )
        u_range_V = model.u_range_V
    lo, hi = _range_pair(u_range_V)
    if model.slope_min(lo, hi) <= 0.0:
        raise ValueError(
            f"poly: P(u) is not strictly increasing on [{lo}, {hi}] V, so the model has no "
            "inverse there"
        )
    return lo, hi


def asym_pi_inverse(
    model: AsymmetricPIModel,
    yd: ArrayLike,
    u_range_V: tuple[float, float] | None = None,
    w0: ArrayLike | float | None = None,
) -> np.ndarray:
    """Commands u (V) that make the forward model output ``yd`` (µm), sample by sample.

    ``u_range_V`` bounds the search (default the model's fitted range ``model.u_range_V``;
    a controller passes its command limits, e.g. [−30, 120] V, §2.4 and Table 1.1); a ``yd``
    outside the reachable range gives the nearest end.
    """
    m = _check(model)
    lo, hi = _check_range(m, u_range_V)
    y = as_1d_finite(yd, "yd")
    if m.bias != 0.0:
        y = y - m.bias
    w = initial_states(w0, m.n_operators)
    u = np.empty_like(y)
    _inverse_kernel(y, m.thresholds, m.weights, m.poly, w, lo, hi, INVERSE_TOL_V, u)
    return u


class AsymmetricPIStepper:
    """Per-sample forward model: ``reset``, ``step(u) -> y``, ``state``."""

    def __init__(self, model: AsymmetricPIModel, w0: ArrayLike | float | None = None) -> None:
        self.model = _check(model)
        self._w0 = initial_states(w0, model.n_operators)
        self.reset()

    def reset(self) -> None:
        """Back to the initial play states."""
        self._w = self._w0.copy()

    def step(self, u: float) -> float:
        """Output (µm) for input ``u`` (V)."""
        m = self.model
        u = check_finite_scalar(u, "u")
        y = float(asym_step_kernel(u, m.thresholds, m.weights, m.poly, self._w))
        return y + m.bias if m.bias != 0.0 else y

    @property
    def state(self) -> np.ndarray:
        """The play states, a copy."""
        return self._w.copy()


class AsymmetricPIInverseStepper:
    """Per-sample inverse: ``reset``, ``step(yd) -> u``; equals :func:`asym_pi_inverse`."""

    def __init__(
        self,
        model: AsymmetricPIModel,
        u_range_V: tuple[float, float] | None = None,
        w0: ArrayLike | float | None = None,
    ) -> None:
        self.model = _check(model)
        self.u_range_V = _check_range(model, u_range_V)
        self._w0 = initial_states(w0, model.n_operators)
        self.reset()

    def reset(self) -> None:
        """Back to the initial play states."""
        self._w = self._w0.copy()

    def step(self, yd: float) -> float:
        """Command (V) for the desired output ``yd`` (µm)."""
        m = self.model
        lo, hi = self.u_range_V
        yd = check_finite_scalar(yd, "yd")
        if m.bias != 0.0:
            yd -= m.bias
        return float(
            inverse_step_kernel(yd, m.thresholds, m.weights, m.poly, self._w, lo, hi, INVERSE_TOL_V)
        )
