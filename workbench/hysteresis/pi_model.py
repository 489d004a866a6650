"""Classical Prandtl-Ishlinskii (PI) model with play operators, thesis Eq. (1.10).

    y(k) = A u(k) + sum_{i=1..N} mu(r_i) F_{r_i}[u; w_i](k)                   (1.10)

with F_r the play operator of Eqs. (1.7)-(1.8) (:mod:`workbench.hysteresis.play`).

Beyond the thesis, an optional output offset (bias) b, µm: ``y(k) = (1.10) + b``. A measured
displacement is rarely zeroed exactly at the state the model starts in, so a fit to a
measured record needs one (docs/measured-data.md). ``b = 0`` (the default) is Eq. (1.10) as
printed, computed by exactly the same operations.

Two forms that agree bitwise (same operations in the same order):

- :func:`pi_output` -- whole sequence, a numba kernel;
- :class:`PIStepper` -- per sample, ``reset`` / ``step`` / ``state``.

Units: the thesis identifies the model from volts (command relative to the 30 V driver
offset, §2.4) to micrometres, so thresholds r_i are in V, A and mu_i in µm/V, y in µm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit
from numpy.typing import ArrayLike

from workbench.hysteresis.play import check_thresholds, initial_states
from workbench.validation import as_1d_finite, check_finite_scalar


@dataclass(frozen=True, eq=False)
class PIModel:
    """Parameters of the PI model (1.10). State (the play outputs) is kept apart.

    Parameters
    ----------
    thresholds : array_like, shape (N,)
        Play thresholds r_1 < r_2 < ... < r_N, all >= 0 (§2.2), in V.
    weights : array_like, shape (N,)
        Weights mu(r_i) in µm/V. Eq. (1.9) asks p(r) >= 0 for a physical model; negative
        weights are allowed here because the inverse model of Eq. (2.4) has them.
    A : float
        The linear gain A of Eq. (1.10), in µm/V.
    bias : float, default 0.0
        Output offset b added to Eq. (1.10), µm (beyond the thesis; 0 = Eq. 1.10 as printed).

    Notes
    -----
    The arrays are stored as read-only float64 copies. Instances compare by identity
    (``eq=False``); use :meth:`allclose` to compare values.
    """

    thresholds: np.ndarray
    weights: np.ndarray
    A: float
    bias: float = 0.0

    def __post_init__(self) -> None:
        r = check_thresholds(self.thresholds, "thresholds").copy()
        mu = as_1d_finite(self.weights, "weights").copy()
        if mu.size != r.size:
            raise ValueError(
                f"weights: must have one weight per threshold ({r.size}), got {mu.size}"
            )
        a = check_finite_scalar(self.A, "A")
        r.setflags(write=False)
        mu.setflags(write=False)
        object.__setattr__(self, "thresholds", r)
        object.__setattr__(self, "weights", mu)
        object.__setattr__(self, "A", a)
        object.__setattr__(self, "bias", check_finite_scalar(self.bias, "bias"))

    @property
    def n_operators(self) -> int:
        """Number N of play operators."""
        return int(self.thresholds.size)

    @classmethod
    def table_2_1(cls) -> PIModel:
        """The PI model identified in the thesis, Table 2.1 (N = 16, A = 0.5)."""
        from workbench.reference import TABLE_2_1_A, load_table

        df = load_table("table_2_1_pi_model")
        return cls(
            thresholds=df["threshold_r"].to_numpy(dtype=np.float64),
            weights=df["weight_mu"].to_numpy(dtype=np.float64),
            A=TABLE_2_1_A,
        )

    def cumulative_slopes(self) -> np.ndarray:
        """Slopes S_j = A + sum_{i<=j} mu_i of the initial loading curve, shape (N+1,).

        ``S[0] = A`` (for |u| < r_1), ``S[j] = A + mu_1 + ... + mu_j``. These are the factors of
        the denominators in Eq. (2.4).
        """
        return self.A + np.concatenate(([0.0], np.cumsum(self.weights)))

    def loading_curve(self, u: ArrayLike) -> np.ndarray:
        """Initial loading curve phi(u) = A u + sum_i mu_i max(u - r_i, 0) for u >= 0.

        This is the model's response to a monotone increase from the zero state; it is
        extended as an odd function for u < 0.
        """
        uu = as_1d_finite(u, "u")
        a = np.abs(uu)
        phi = self.A * a + (np.maximum(a[:, None] - self.thresholds[None, :], 0.0)) @ self.weights
        return np.sign(uu) * phi

    def to_frame(self) -> pd.DataFrame:
        """Table like Table 2.1: columns ``i, r, mu``; ``df.attrs["A"]``."""
        df = pd.DataFrame(
            {
                "i": np.arange(1, self.n_operators + 1),
                "r": np.array(self.thresholds),
                "mu": np.array(self.weights),
            }
        )
        df.attrs["A"] = self.A
        if self.bias != 0.0:
            df.attrs["bias"] = self.bias
        return df

    @classmethod
    def from_frame(cls, df: pd.DataFrame, A: float | None = None) -> PIModel:
        """Build a model from a table written by :meth:`to_frame` or ``inverse_table``.

        Accepted column pairs: ``(r, mu)`` with ``attrs["A"]``, ``(r_hat, mu_hat)`` with
        ``attrs["A_hat"]`` (an inverse table) or ``(threshold_r, weight_mu)`` (the shipped
        Table 2.1 CSV, which has no A). ``A`` given here overrides the attrs.
        """
        if not isinstance(df, pd.DataFrame):
            raise ValueError(f"df: must be a pandas DataFrame, got {type(df).__name__}")
        for rc, mc, ak in (
            ("r", "mu", "A"),
            ("r_hat", "mu_hat", "A_hat"),
            ("threshold_r", "weight_mu", None),
        ):
            if rc in df.columns and mc in df.columns:
                if A is None:
                    if ak is None or ak not in df.attrs:
                        raise ValueError(f"A: not in df.attrs[{ak!r}]; pass A explicitly")
                    A = df.attrs[ak]
                return cls(
                    thresholds=df[rc].to_numpy(dtype=np.float64),
                    weights=df[mc].to_numpy(dtype=np.float64),
                    A=A,
                    bias=float(df.attrs.get("bias", 0.0)),
                )
        raise ValueError(
            "df: needs columns (r, mu), (r_hat, mu_hat) or (threshold_r, weight_mu), "
            f"got {list(df.columns)}"
        )

    def allclose(self, other: PIModel, *, rtol: float = 1e-12, atol: float = 1e-12) -> bool:
        """True if both models have the same N and numerically equal parameters."""
        return (
            self.n_operators == other.n_operators
            and bool(np.allclose(self.thresholds, other.thresholds, rtol=rtol, atol=atol))
            and bool(np.allclose(self.weights, other.weights, rtol=rtol, atol=atol))
            and bool(np.isclose(self.A, other.A, rtol=rtol, atol=atol))
            and bool(np.isclose(self.bias, other.bias, rtol=rtol, atol=atol))
        )

    def __repr__(self) -> str:
        return (
            f"PIModel(N={self.n_operators}, A={self.A!r}, "
            f"thresholds={np.array2string(self.thresholds, precision=4)}, "
            f"weights={np.array2string(self.weights, precision=4)}"
            + (f", bias={self.bias!r})" if self.bias != 0.0 else ")")
        )


@njit(cache=True)
def _pi_kernel(u, r, mu, a, w, y):
    """Whole-sequence Eq. (1.10); ``w`` (N,) is the play state, updated in place."""
    n = u.shape[0]
    m = r.shape[0]
    for k in range(n):
        uk = u[k]
        acc = a * uk
        for i in range(m):
            wi = max(uk - r[i], min(uk + r[i], w[i]))
            w[i] = wi
            acc += mu[i] * wi
        y[k] = acc


@njit(cache=True)
def pi_step_kernel(uk, r, mu, a, w):
    """One sample of Eq. (1.10) for use inside other njit kernels; updates ``w`` in place.

    Same operations in the same order as the whole-sequence kernel, hence bitwise equal.
    """
    acc = a * uk
    for i in range(r.shape[0]):
        wi = max(uk - r[i], min(uk + r[i], w[i]))
        w[i] = wi
        acc += mu[i] * wi
    return acc


def _check_model(model: PIModel, name: str = "model") -> PIModel:
    if not isinstance(model, PIModel):
        raise ValueError(f"{name}: must be a PIModel, got {type(model).__name__}")
    return model


def pi_output(model: PIModel, u: ArrayLike, w0: ArrayLike | float | None = None) -> np.ndarray:
    """Output of the PI model (1.10) over a whole input sequence.

    Parameters
    ----------
    model : PIModel
        Thresholds (V), weights (µm/V) and A (µm/V).
    u : array_like, shape (n,)
        Input samples in V.
    w0 : array_like of shape (N,), float or None, default None
        Initial play states w_{-1} (V) of Eq. (1.7); None means all zero (the demagnetised
        state; §2.2 does not state the initial state).

    Returns
    -------
    numpy.ndarray, shape (n,)
        y(k) in µm (with the model's bias added when it is not 0).
    """
    m = _check_model(model)
    uu = as_1d_finite(u, "u")
    w = initial_states(w0, m.n_operators)
    y = np.empty_like(uu)
    _pi_kernel(uu, m.thresholds, m.weights, m.A, w, y)
    if m.bias != 0.0:
        y += m.bias
    return y


class PIStepper:
    """Per-sample form of the PI model (1.10): ``reset`` / ``step`` / ``state``.

    ``step`` calls :func:`pi_step_kernel`, which performs the operations of
    :func:`pi_output` in the same order, so a sequence of steps equals the whole-sequence
    output bitwise. The state lives in a preallocated array updated in place; calling the
    numba kernel was measured about 10x faster than a pure-Python loop for N = 16 (see
    ``benchmarks/bench_pi_model.py``).

    Parameters
    ----------
    model : PIModel
        The model.
    w0 : array_like of shape (N,), float or None, default None
        Initial play states (V); None means zeros.
    """

    def __init__(self, model: PIModel, w0: ArrayLike | float | None = None) -> None:
        self.model = _check_model(model)
        self._r = np.array(model.thresholds, dtype=np.float64)
        self._mu = np.array(model.weights, dtype=np.float64)
        self._a = float(model.A)
        self._w0 = initial_states(w0, model.n_operators)
        self._w = self._w0.copy()
        self.y = math.nan
        self.reset()

    def reset(self, w0: ArrayLike | float | None = None) -> None:
        """Restore the initial play states (those given here, else those given at creation)."""
        if w0 is not None:
            self._w0 = initial_states(w0, self.model.n_operators)
        self._w[:] = self._w0
        self.y = math.nan

    def step(self, u: float) -> float:
        """Advance one sample with input ``u`` (V); return y (µm)."""
        u = check_finite_scalar(u, "u")
        y = pi_step_kernel(float(u), self._r, self._mu, self._a, self._w)
        if self.model.bias != 0.0:
            y += self.model.bias
        self.y = y
        return y

    @property
    def state(self) -> np.ndarray:
        """Current play outputs (V), shape (N,) (a copy)."""
        return self._w.copy()

    @property
    def diagnostics(self) -> dict[str, float]:
        """Last output ``y_um``."""
        return {"y_um": self.y}


__all__ = ["PIModel", "PIStepper", "pi_output", "pi_step_kernel"]
