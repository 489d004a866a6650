"""Analytic inverse of the PI model, thesis §2.3, Eqs. (2.1)-(2.4).

The inverse is again a PI model (Eq. 2.1),

    u(k) = A_hat y_d(k) + sum_j mu_hat_j F_{r_hat_j}[y_d](k),

with, for j = 1..N and S_j = A + sum_{i<=j} mu_i (S_0 = A),

    r_hat_j  = A r_j + sum_{i<=j} mu_i (r_j - r_i)                          (2.2)
    A_hat    = 1 / A                                                       (2.3)
    mu_hat_j = -mu_j / (S_j S_{j-1}).                                      (2.4)

ERRATA 1: the printed Table 2.2 does not follow from Table 2.1 by these equations (e.g. Eq.
(2.2) gives r_hat_2 = 1.3209, the table prints 1.0011; Eq. (2.4) gives mu_hat_1 = -0.7818, the
table prints +0.4762). :func:`inverse_pi` computes by the equations; the printed table is
available as :func:`thesis_table_2_2_as_printed` (its sign a setting), the recipe that
reproduces its numbers as :func:`errata_printed_recipe`, and :func:`compare_to_printed` puts
the computed and printed entries side by side.

Initial states
--------------
For the composition to be the identity the inverse's play operators must start in the state
that corresponds to the forward model's. If the forward plays (thresholds r_i) hold states
p_i and the inverse plays (thresholds r_hat_j) hold q_j, the correspondence is linear and
does not involve the input:

    q_j = S_{j-1} p_j + sum_{i>=j} mu_i p_i                                 (*)

Proof sketch: with (*), A_hat y + sum_j mu_hat_j q_j = u identically (because
A_hat + sum_{j<=i} mu_hat_j = 1/S_i telescopes), and y - q_j = A (u - p_j) +
sum_{i<j} mu_i (p_i - p_j), whose bound is exactly r_hat_j of (2.2); the j-th inverse play is
then moving exactly when forward plays 1..j are, so (*) is preserved by every sample. It
requires consistent forward states, |p_{i+1} - p_i| <= r_{i+1} - r_i (true for the zero state
and for any state reached by driving the operators); :func:`inverse_initial_state`
implements (*). Zero forward states map to zero inverse states (the default everywhere). For
the other order (PI after PI^-1) apply (*) to the inverse model: the forward state is
``inverse_initial_state(inverse_pi(model), q)``.

Bias (beyond the thesis)
------------------------
A forward model with an output offset b (``PIModel.bias``) is inverted by inverting the
model without it on ``y - b``. The play operator commutes with a shift (F_r[y - b; q] =
F_r[y; q + b] - b), so the inverse is again a PI model, with the thresholds and weights of
(2.2)-(2.4), the bias

    b_hat = -b (A_hat + sum_j mu_hat_j) = -b / S_N,

and play states shifted by b: the states matching the forward model's zero state are all b,
not 0. :func:`inverse_initial_state` includes that shift. With b = 0 nothing changes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from workbench.hysteresis.pi_model import PIModel
from workbench.hysteresis.play import initial_states


def _check_invertible(model: PIModel, require_nonnegative_weights: bool) -> np.ndarray:
    if not isinstance(model, PIModel):
        raise ValueError(f"model: must be a PIModel, got {type(model).__name__}")
    if not model.A > 0:
        raise ValueError(f"A: must be positive for inversion (Eq. 2.3, A_hat = 1/A), got {model.A}")
    if require_nonnegative_weights and np.any(model.weights < 0):
        j = int(np.flatnonzero(model.weights < 0)[0]) + 1
        raise ValueError(
            f"weights: must be non-negative for the inverse of Eqs. (2.2)-(2.4) "
            f"(Eq. 1.9, p(r) >= 0); mu_{j} = {model.weights[j - 1]}"
        )
    s = model.cumulative_slopes()
    if np.any(s <= 0):
        j = int(np.flatnonzero(s <= 0)[0])
        raise ValueError(
            f"weights: the loading-curve slope A + mu_1 + ... + mu_{j} = {s[j]} must be "
            "positive for the model to be invertible"
        )
    return s


def inverse_pi(model: PIModel, *, require_nonnegative_weights: bool = True) -> PIModel:
    """Analytic inverse PI model, Eqs. (2.2)-(2.4) (inverse weights are negative).

    Parameters
    ----------
    model : PIModel
        Forward model: thresholds r_i (V), weights mu_i (µm/V), A > 0 (µm/V).
    require_nonnegative_weights : bool, default True
        The thesis's model (Eq. 1.9) has mu_i >= 0. Set False to invert a model with
        negative weights, e.g. to invert an inverse again; then only the loading-curve slopes
        S_j = A + sum_{i<=j} mu_i must be positive.

    Returns
    -------
    PIModel
        Thresholds r_hat_j (µm), weights mu_hat_j (V/µm) and A_hat = 1/A (V/µm). Drive it with
        the desired displacement y_d (µm) to get u (V), Eq. (2.1).

    Raises
    ------
    ValueError
        ``A: ...`` if A <= 0; ``weights: ...`` if a weight is negative (when required) or a
        slope S_j <= 0.
    """
    s = _check_invertible(model, require_nonnegative_weights)
    r = np.asarray(model.thresholds)
    mu = np.asarray(model.weights)
    # (2.2): r_hat_j = A r_j + sum_{i<=j} mu_i (r_j - r_i) = S_j r_j - sum_{i<=j} mu_i r_i
    r_hat = model.A * r + np.array(
        [np.dot(mu[: j + 1], r[j] - r[: j + 1]) for j in range(r.size)], dtype=np.float64
    )
    mu_hat = -mu / (s[1:] * s[:-1])  # (2.4)
    bias_hat = -model.bias / s[-1] if model.bias != 0.0 else 0.0  # module docstring
    return PIModel(thresholds=r_hat, weights=mu_hat, A=1.0 / model.A, bias=bias_hat)  # (2.3)


def inverse_table(model: PIModel, *, require_nonnegative_weights: bool = True) -> pd.DataFrame:
    """The inverse parameters as a table like Table 2.2 (computed by Eqs. 2.2-2.4).

    Returns
    -------
    pandas.DataFrame
        Columns ``i`` (1..N), ``r_hat`` (µm), ``mu_hat`` (V/µm); ``df.attrs["A_hat"]`` (V/µm).
    """
    inv = inverse_pi(model, require_nonnegative_weights=require_nonnegative_weights)
    df = pd.DataFrame(
        {
            "i": np.arange(1, inv.n_operators + 1),
            "r_hat": np.array(inv.thresholds),
            "mu_hat": np.array(inv.weights),
        }
    )
    df.attrs["A_hat"] = inv.A
    if inv.bias != 0.0:
        df.attrs["bias_hat"] = inv.bias
    df.attrs["source"] = "computed by Eqs. (2.2)-(2.4)"
    return df


def inverse_initial_state(
    model: PIModel, w0: ArrayLike | float | None = None, *, check_consistent: bool = True
) -> np.ndarray:
    """Initial states of the inverse's plays that match the forward model's states, Eq. (*).

    ``q_j = S_{j-1} p_j + sum_{i>=j} mu_i p_i`` (module docstring), plus the model's bias b
    when it has one (module docstring, "Bias"). With these states
    ``pi_output(inverse_pi(model), pi_output(model, u, w0), q0) == u`` up to rounding.

    Parameters
    ----------
    model : PIModel
        The model being inverted (weights may be negative if its slopes are positive).
    w0 : array_like of shape (N,), float or None
        Its initial play states p_i (None -> zeros, which map to zeros).
    check_consistent : bool, default True
        Require |w0_{i+1} - w0_i| <= r_{i+1} - r_i (with 1e-12 slack), the condition under
        which the mapping is exact from the first sample on.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Initial states q_j of the inverse's plays.
    """
    s = _check_invertible(model, require_nonnegative_weights=False)
    p = initial_states(w0, model.n_operators)
    if check_consistent and p.size > 1:
        gap = np.abs(np.diff(p)) - np.diff(model.thresholds)
        if np.any(gap > 1e-12 * (1.0 + np.abs(p[1:]))):
            raise ValueError(
                "w0: inconsistent play states, need |w0[i+1] - w0[i]| <= r[i+1] - r[i] "
                "(states reachable by driving the operators)"
            )
    mu = np.asarray(model.weights)
    tail = np.cumsum((mu * p)[::-1])[::-1]  # sum_{i>=j} mu_i p_i
    q = s[:-1] * p + tail
    return q + model.bias if model.bias != 0.0 else q


def thesis_table_2_2_as_printed(sign: int = -1) -> PIModel:
    """Table 2.2 exactly as printed, as a PIModel ("thesis as printed" option, ERRATA 1).

    Parameters
    ----------
    sign : {-1, +1}, default -1
        Sign applied to the printed weight magnitudes. The table prints all weights
        positive, but Eq. (2.4) has a minus sign and ERRATA 1 concludes the thesis used them
        negative, so -1 is the default.

    Returns
    -------
    PIModel
        Printed thresholds r_hat (µm), ``sign`` x printed weights (V/µm), printed A_hat = 2.
    """
    if isinstance(sign, bool) or sign not in (-1, 1):
        raise ValueError(f"sign: must be -1 or +1, got {sign!r}")
    from workbench.reference import TABLE_2_2_A_HAT, load_table

    df = load_table("table_2_2_inverse_pi_as_printed")
    return PIModel(
        thresholds=df["threshold_r_hat"].to_numpy(dtype=np.float64),
        weights=float(sign) * df["weight_mu_hat"].to_numpy(dtype=np.float64),
        A=TABLE_2_2_A_HAT,
    )


def errata_printed_recipe(model: PIModel) -> PIModel:
    """The calculation that reproduces the printed Table 2.2 (ERRATA 1), signs all +.

    Not Eqs. (2.2)-(2.4): r_hat_j = A r_j + sum_{i=2..j} mu_i; |mu_hat_j| = mu_j/(S_j T_j)
    for j >= 3 with T_j = A + sum_{2<=i<=j} mu_i; row 1 = mu_1/S_1^2; row 2 = mu_2/(S_2 S_1);
    A_hat = 1/A. Provided to document where the printed numbers come from.
    """
    s = _check_invertible(model, require_nonnegative_weights=True)
    r = np.asarray(model.thresholds)
    mu = np.asarray(model.weights)
    n = r.size
    tail_mu = np.concatenate(([0.0], np.cumsum(mu[1:])))  # sum_{i=2..j} mu_i, j = 1..N
    r_hat = model.A * r + tail_mu
    t = model.A + tail_mu
    mu_hat = mu / (s[1:] * t)
    mu_hat[0] = mu[0] / s[1] ** 2
    if n > 1:
        mu_hat[1] = mu[1] / (s[2] * s[1])
    return PIModel(thresholds=r_hat, weights=mu_hat, A=1.0 / model.A)


def compare_to_printed(model: PIModel | None = None, *, sign: int = -1) -> pd.DataFrame:
    """Computed inverse (Eqs. 2.2-2.4) of ``model`` next to Table 2.2 as printed (ERRATA 1).

    Parameters
    ----------
    model : PIModel or None, default None
        The forward model to invert; None means Table 2.1. Must have 16 operators, like the
        printed table.
    sign : {-1, +1}, default -1
        Sign given to the printed weight magnitudes (see
        :func:`thesis_table_2_2_as_printed`).

    Returns
    -------
    pandas.DataFrame
        One row per operator: ``i, r_hat_computed, r_hat_printed, r_hat_diff,
        mu_hat_computed, mu_hat_printed, mu_hat_diff`` (diff = computed - printed) and
        ``r_hat_agrees_4dp``, ``mu_hat_agrees_4dp`` (the entry agrees with the printed one
        to its 4 decimals, |diff| <= 5e-5).
        ``attrs``: ``A_hat_computed``, ``A_hat_printed``, ``A_hat_diff``, ``sign``.
    """
    fwd = PIModel.table_2_1() if model is None else model
    inv = inverse_pi(fwd)
    printed = thesis_table_2_2_as_printed(sign)
    if inv.n_operators != printed.n_operators:
        raise ValueError(
            f"model: must have {printed.n_operators} operators like Table 2.2, "
            f"got {inv.n_operators}"
        )
    tol = 5e-5 + 1e-12
    df = pd.DataFrame(
        {
            "i": np.arange(1, inv.n_operators + 1),
            "r_hat_computed": np.array(inv.thresholds),
            "r_hat_printed": np.array(printed.thresholds),
            "mu_hat_computed": np.array(inv.weights),
            "mu_hat_printed": np.array(printed.weights),
        }
    )
    df["r_hat_diff"] = df["r_hat_computed"] - df["r_hat_printed"]
    df["mu_hat_diff"] = df["mu_hat_computed"] - df["mu_hat_printed"]
    df["r_hat_agrees_4dp"] = df["r_hat_diff"].abs() <= tol
    df["mu_hat_agrees_4dp"] = df["mu_hat_diff"].abs() <= tol
    df = df[
        [
            "i",
            "r_hat_computed",
            "r_hat_printed",
            "r_hat_diff",
            "mu_hat_computed",
            "mu_hat_printed",
            "mu_hat_diff",
            "r_hat_agrees_4dp",
            "mu_hat_agrees_4dp",
        ]
    ]
    df.attrs.update(
        {
            "A_hat_computed": inv.A,
            "A_hat_printed": printed.A,
            "A_hat_diff": inv.A - printed.A,
            "sign": sign,
            "source": "Eqs. (2.2)-(2.4) vs Table 2.2 as printed (ERRATA 1)",
        }
    )
    return df


__all__ = [
    "compare_to_printed",
    "errata_printed_recipe",
    "inverse_initial_state",
    "inverse_pi",
    "inverse_table",
    "thesis_table_2_2_as_printed",
]
