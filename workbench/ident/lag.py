"""A first-order lag with static gain, identified on a broadband (PRBS) record.

Beyond the thesis: the model the dynamics-inverting feedforward (:mod:`workbench.controllers.zpetc`)
and the inverse-model ILC (:mod:`workbench.controllers.ilc`) invert,

    y(k) = -a y(k-1) + b u(k-1)             (Eq. 3.1 with n_a = n_b = 1, d = 1)

fitted by the least squares of Eqs. 3.2-3.5 (:func:`workbench.ident.arx.fit_arx_ls`). The §3.2
record behind ``arx_models`` is one decaying 1 Hz sine, which cannot see the driver lag
(issue 10: Table 3.1's dominant pole is hysteresis and creep); this record can:
:func:`lag_excitation` is a random ±``amplitude_V`` binary sequence (switching every
``hold_s`` = 2 ms) about ``centre_V`` = +20 V, after a ``ramp_s`` = 0.5 s ramp from 0 V;
:func:`fit_lag` fits the record after the ramp with the means removed (the hysteresis'
local offset), pairing u(k) with y(k+1) as :func:`workbench.rigs.acquire.acquire` records.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.ident.arx import ARXModel
from workbench.ident.arx_fit import fit_arx_ls
from workbench.signals import Signal
from workbench.validation import as_1d_finite, check_positive

__all__ = ["DEFAULT_RAMP_S", "fit_lag", "lag_excitation", "lag_time_constant_s"]

#: The ramp before the binary sequence (left out of the fit), s.
DEFAULT_RAMP_S = 0.5


def lag_excitation(
    dt_s: float = 0.0005,
    *,
    seed: int = 10_000,
    amplitude_V: float = 5.0,
    centre_V: float = 20.0,
    duration_s: float = 4.0,
    hold_s: float = 0.002,
    ramp_s: float = DEFAULT_RAMP_S,
) -> Signal:
    """The PRBS record's command, V relative to the offset (module docstring)."""
    dt_s = check_positive(dt_s, "dt_s")
    n = int(round(check_positive(duration_s, "duration_s") / dt_s))
    n_ramp = int(round(check_positive(ramp_s, "ramp_s", allow_zero=True) / dt_s))
    if n_ramp >= n - 10:
        raise ValueError(f"ramp_s: leaves fewer than 10 samples of the {duration_s} s record")
    rng = np.random.default_rng(seed)
    hold = max(1, int(round(check_positive(hold_s, "hold_s") / dt_s)))
    levels = rng.choice([-amplitude_V, amplitude_V], n // hold + 1)
    u = centre_V + np.repeat(levels, hold)[:n]
    u[:n_ramp] = np.linspace(0.0, centre_V, n_ramp)
    return Signal("u", np.arange(n) * dt_s, u, "V", label="lag_identification")


def fit_lag(
    u_V: np.ndarray, y_um: np.ndarray, dt_s: float, *, ramp_s: float = DEFAULT_RAMP_S
) -> ARXModel:
    """Least-squares first-order lag on the record after ``ramp_s`` (means removed).

    ``y_um[k]`` is the reading before ``u_V[k]`` is applied (so ``y(k+1)`` follows ``u(k)``).
    ``ValueError`` when the fit is not stable (|a| < 1) with positive gain.
    """
    u = as_1d_finite(u_V, "u_V")
    y = as_1d_finite(y_um, "y_um")
    if u.size != y.size:
        raise ValueError(f"y_um: {y.size} samples, u_V has {u.size}")
    n_ramp = int(round(check_positive(ramp_s, "ramp_s", allow_zero=True) / dt_s))
    if u.size - n_ramp < 10:
        raise ValueError(f"u_V: fewer than 10 samples after the {ramp_s} s ramp")
    uu, yy = u[n_ramp:], y[n_ramp:]
    m = fit_arx_ls(uu - uu.mean(), yy - yy.mean(), na=1, nb=1, nk=1).model
    if not (-1.0 < float(m.a[0]) < 1.0) or float(m.b[0]) <= 0.0:
        raise ValueError(
            f"lag: the fit a = {float(m.a[0]):.4g}, b = {float(m.b[0]):.4g} is not stable "
            "with positive gain"
        )
    return ARXModel(a=m.a, b=m.b, nk=1, dt_s=dt_s, source="fit_lag: LS on a PRBS record")


def lag_time_constant_s(model: ARXModel) -> float:
    """τ = -T_s / ln(-a) of a first-order lag, s (0 for a >= 0: no lag to speak of)."""
    a = float(model.a[0])
    return -float(model.dt_s) / math.log(-a) if a < 0.0 else 0.0
