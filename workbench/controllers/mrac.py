"""Model reference adaptive control on the pseudo discrete-time Bouc-Wen model (thesis §5.3).

The plant is modelled by Eq. (5.10),

    y(k) = α u_x(k) − β |u_x(k)| y(k−1) − γ u_x(k) |y(k−1)| + ϑ y(k−1),
    u_x(k) = (u(k) − λ u(k−1)) / Δt                                   (Eqs. 5.7–5.8),

with α, β, γ unknown. The controller estimates them by the normalised projection algorithm
(5.16)–(5.24) and computes the command from the certainty-equivalence law (5.27)–(5.31).

One concept, over 500 lines: the law's settings, its compiled kernel (estimator and control
law share one state vector), the per-step controller, its whole-sequence replay and the
thesis's Table 5.1 / §5.4 settings that parametrise it.

Readings of the thesis (each one a setting of :class:`MRACParams`, see ERRATA.md):

* **ERRATA 7** — (5.16) and (5.20) lost their absolute values in print. This module uses the
  forms consistent with (5.10) and (5.14):
  ŷ(k) = α̂ u_x(k) − β̂ |u_x(k)| y(k−1) − γ̂ u_x(k) |y(k−1)| + ϑ y(k−1)  (5.16),
  ε(k) = ŷ(k) − y(k) = α̃ u_x − β̃ |u_x| y(k−1) − γ̃ u_x |y(k−1)|       (5.17, 5.20).
  The adaptive laws (5.22)–(5.24) as printed already carry these absolute values, and
  D²(k) = 1 + u_x² + 2 (u_x y(k−1))² (5.21) is exactly one plus the squared norm of the regressor
  [u_x, −|u_x| y, −u_x |y|], so the Lyapunov bound (5.26) holds for these forms.
* **ERRATA 6** — constants the thesis leaves open:

  - ``alpha0`` (α₀ of Eq. 5.22b, lower bound on α̂): default 1e-4, robust to sensor noise;
    1e-5 lets α̂ collapse and the command burst.
  - ``a_m`` (reference-model pole of Eq. 5.11) and the reference input: the sinusoidal
    reference y_d is turned into r(k) = y_d(k) − a_m y_d(k−1) (as in the proof of Theorem 1),
    so that the reference model output equals y_d and the error obeys
    ε(k) = e(k) − a_m e(k−1). Rule: the reference model asks for error dynamics no faster
    than the actuator's own dominant linear pole, a_m = exp(−T_s/τ). The earlier default 0.97
    took that pole from Table 3.1 (z ≈ 0.972, τ ≈ 17.6 ms), but that pole is hysteresis and
    creep absorbed by the ARX fit, not a driver lag (issue 10). On the derived rig
    (hw/pft1110-sim.toml, τ = R·C from §3.4's Z–N gain, workbench.rigs.derivation) the pole
    is exp(−0.5 ms / 0.013 ms) ≈ 0 (the 1 kHz sensor's is 0.04), so the default is
    ``a_m = 0``: the dead-beat reading (ŷ(k) = y_d(k) in one step, Eq. 5.15).
    tests/test_rig_derivation.py checks the default against the rig file. On a slow rig
    (hw/pft1110-slow.toml, τ = 11.9 ms) the same rule gives a_m ≈ 0.96
    (``wb sweep --from pipelines/sweeps/mrac_sensitivity.toml`` varies a_m on the simulated rig).
  - Γ (``gain``) for the §5.4 simulation, which the thesis does not print:
    :func:`section_5_4_settings` uses Γ = 0.5 (any 0 < Γ < 2 is admissible, Lemma 1).
  - ``recursion``: whether (5.22a)/(5.24a) continue from the projected estimates α̂(k−1),
    γ̂(k−1) (``"projected"``, default: the §5.4 error converges and Lemma 1's proof needs it) or
    from the unprojected α̂'(k−1), γ̂'(k−1) exactly as printed (``"printed"``; it can stall
    for a long time while α̂' or γ̂' sit outside the projection set).
* Δt of Eq. (5.27) (``dt_s``): the thesis defines u_x with the division by Δt (Eq. 5.8) and
  Δt = 0.0005 s (§5.5), which is the default. Then α is in µm·s/V and of order
  (plant gain)·Δt ≈ 6e-4 on a 1.2 µm/V actuator, three decades below Table 5.1's α̂(0) = 0.5.
  ``dt_s = 1`` reads u_x as the per-sample difference u(k) − λ u(k−1) (α̂ in µm/V, the scale
  of α̂(0) = 0.5); it is offered for comparison only (the MRAC sensitivity sweep, docs/chapter6.md).
* **ERRATA 8** — Table 5.1 prints a 0.005 s sampling time for y_d3 and y_d4; everything else in
  chapter 5 uses 0.0005 s. :func:`table_5_1_settings` uses 0.0005 s by default and offers the
  printed value with ``sampling="as_printed"``. The value enters the controller as the Δt of
  Eq. (5.27).

Note on Lemma 1 (``projection``): the projection (5.24b) moves γ̂ alone onto −|β̂|
(``projection="thesis"``, default); it is not the orthogonal projection onto the convex cone
C = {(β, γ): γ ≤ −|β|}, so L(k) = α̃² + β̃² + γ̃² (5.25) can grow while it is active (in the
§5.4 simulation with a_m = 0.97, L rises from 0.79 to 2.4 before it converges to 0). The
estimates stay bounded there; the monotone bound (5.26) holds only between projections.
``projection="orthogonal"`` (beyond the thesis) uses the Euclidean projection onto C
(:func:`project_beta_gamma`): C is convex and holds the true (β, γ) whenever (5.29) can hold
for every y, so the projection never increases the distance to the truth and L(k) keeps
the non-increasing bound (5.26) through projections too (the projection algorithm the
proof cites, Goodwin & Sin). α̂'s projection (5.22b) onto α ≥ α₀ is orthogonal already. With
``recursion="printed"`` β̂ continues from its projected value (the printed (5.23) has no
projection of its own). :func:`lyapunov_5_25` evaluates L; the report plots both (§5.4).

Indexing on the rig (``target``): in Eq. (5.10) y(k) is the output *after* u(k) is applied,
i.e. the measurement a rig returns one period later. At controller call k the newest
measurement is therefore the thesis's y(k−1), and the command u(k) decides the *next*
measurement. With ``target="next"`` (default, ``preview = 1``) the law aims that next
measurement at y_d(k+1) of the reference, so the trace compares y and y_d at the same instant;
with ``target="current"`` (``preview = 0``) it aims at y_d(k), which adds a one-sample lag.

Saturation: the command is clamped to the limits, and the u_x that the estimator sees is the
one actually applied, (u_sat(k) − λ u(k−1)) / Δt, so the estimator never adapts on a command
that the plant did not receive (anti-windup for the recursion (5.27)).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from numba import njit

from workbench.controllers.base import CommandLimits
from workbench.controllers.saturation import saturate_nb
from workbench.reference.catalogue import table_5_1_forgetting
from workbench.validation import as_1d_finite, check_in_range, check_positive

__all__ = [
    "ESTIMATE_UNITS",
    "PROJECTIONS",
    "MRACController",
    "MRACParams",
    "MRACState",
    "lyapunov_5_25",
    "mrac_replay",
    "project_beta_gamma",
    "section_5_4_reference",
    "section_5_4_settings",
    "table_5_1",
    "table_5_1_settings",
]

#: Table 5.1: λ and ϑ used in every MRAC experiment.
TABLE_5_1_LAMBDA, TABLE_5_1_VARTHETA = table_5_1_forgetting()
#: Units of the estimates, from Eq. (5.10) with y in µm and u_x = (u(k) − λu(k−1))/Δt in V/s
#: (Eq. 5.8): α u_x is µm, so α is µm·s/V; β |u_x| y(k−1) and γ u_x |y(k−1)| are µm, so β
#: and γ are s/V (α = Δt α_m, Eq. 5.10, with α_m in µm/V).
ESTIMATE_UNITS = {"alpha": "um*s/V", "beta": "s/V", "gamma": "s/V"}
#: Default reference-model pole (ERRATA 6; module docstring).
DEFAULT_A_M = 0.0
#: §5.5: sampling time 0.0005 s (ERRATA 8 for y_d3, y_d4).
THESIS_DT_S = 0.0005

# State vector layout of the njit kernel.
_S_ALPHA, _S_BETA, _S_GAMMA, _S_ALPHA_RAW, _S_GAMMA_RAW = 0, 1, 2, 3, 4
_S_U_PREV, _S_UX_PREV, _S_Y_PREV, _S_YD_PREV, _S_EPS, _S_STARTED, _S_SAT = 5, 6, 7, 8, 9, 10, 11
_N_STATE = 12
# Parameter vector layout.
_P_GAIN, _P_LAM, _P_VARTHETA, _P_DT, _P_ALPHA0, _P_AM, _P_PROJ, _P_UMIN, _P_UMAX = range(9)
_P_ORTHO = 9
_N_PARAM = 10
#: ``projection`` settings (Lemma 1; module docstring).
PROJECTIONS = ("thesis", "orthogonal")


@dataclass(frozen=True)
class MRACParams:
    """Settings of the MRAC law, Eqs. (5.11)–(5.31).

    Parameters
    ----------
    theta_hat0 : tuple of float
        Initial estimates (α̂(0), β̂(0), γ̂(0)); Table 5.1: (0.5, 0.5, −0.7). α̂ in µm·s/V,
        β̂ in s/V, γ̂ in s/V (u_x is in V/s, y in µm).
    gain : float
        Adaptation gain Γ of Eqs. (5.22)–(5.24), 0 < Γ < 2 (Lemma 1); Table 5.1 for y_d1: 0.05.
    lam : float
        λ of Eqs. (5.7), (5.27), in (0, 1); Table 5.1: 0.9995.
    vartheta : float
        ϑ of Eqs. (5.10), (5.16), (5.28), in (0, 1); Table 5.1: 0.9995.
    dt_s : float
        Δt of Eq. (5.27) in s; §5.5: 0.0005 s (ERRATA 8).
    alpha0 : float
        α₀ of Eq. (5.22b), the lower bound on α̂ (ERRATA 6); default 1e-4.
    a_m : float
        Reference-model pole of Eq. (5.11), |a_m| < 1 (ERRATA 6); default 0, the derived
        driver pole exp(−T_s/τ) (module docstring).
    recursion : {"projected", "printed"}
        Whether (5.22a)/(5.24a) continue from the projected estimates (default) or from the
        unprojected ones as printed (ERRATA 6).
    target : {"next", "current"}
        Which reference sample the command aims the next measurement at (module docstring).
    projection : {"thesis", "orthogonal"}
        The projection of (β̂, γ̂) onto {γ ≤ −|β|}: γ̂ alone onto −|β̂| as (5.24b) prints it
        (default), or the orthogonal projection (Lemma 1; module docstring).
    limits : CommandLimits
        Command limits in V relative to the 30 V driver offset (default [−30, 120] V).
    """

    theta_hat0: tuple[float, float, float] = (0.5, 0.5, -0.7)
    gain: float = 0.05
    lam: float = TABLE_5_1_LAMBDA
    vartheta: float = TABLE_5_1_VARTHETA
    dt_s: float = THESIS_DT_S
    alpha0: float = 1e-4
    a_m: float = DEFAULT_A_M
    recursion: str = "projected"
    target: str = "next"
    projection: str = "thesis"
    limits: CommandLimits = field(default_factory=CommandLimits)

    def __post_init__(self) -> None:
        if not isinstance(self.limits, CommandLimits):
            raise ValueError(f"limits: must be a CommandLimits, got {self.limits!r}")
        th = as_1d_finite(self.theta_hat0, "theta_hat0")
        if th.size != 3:
            raise ValueError(f"theta_hat0: needs 3 values (alpha, beta, gamma), got {th.size}")
        object.__setattr__(self, "theta_hat0", tuple(float(v) for v in th))
        check_in_range(self.gain, "gain", 0.0, 2.0, lo_open=True, hi_open=True)
        check_in_range(self.lam, "lam", 0.0, 1.0, lo_open=True, hi_open=True)
        check_in_range(self.vartheta, "vartheta", 0.0, 1.0, lo_open=True, hi_open=True)
        check_positive(self.dt_s, "dt_s")
        check_positive(self.alpha0, "alpha0")
        check_in_range(self.a_m, "a_m", -1.0, 1.0, lo_open=True, hi_open=True)
        if self.recursion not in ("projected", "printed"):
            raise ValueError(f"recursion: must be 'projected' or 'printed', got {self.recursion!r}")
        if self.target not in ("next", "current"):
            raise ValueError(f"target: must be 'next' or 'current', got {self.target!r}")
        if self.projection not in PROJECTIONS:
            raise ValueError(f"projection: must be one of {PROJECTIONS}, got {self.projection!r}")

    @property
    def preview(self) -> int:
        """Reference samples beyond y_d(k) that the law needs (1 for ``target="next"``)."""
        return 1 if self.target == "next" else 0


@dataclass(frozen=True)
class MRACState:
    """A snapshot of the controller state (estimates after the latest step)."""

    alpha_hat: float
    beta_hat: float
    gamma_hat: float
    alpha_hat_raw: float
    gamma_hat_raw: float
    u_prev_V: float
    u_x_prev_V_per_s: float
    y_prev_um: float
    epsilon_um: float
    started: bool


def _param_vector(settings: MRACParams) -> np.ndarray:
    p = np.empty(_N_PARAM)
    p[_P_GAIN] = settings.gain
    p[_P_LAM] = settings.lam
    p[_P_VARTHETA] = settings.vartheta
    p[_P_DT] = settings.dt_s
    p[_P_ALPHA0] = settings.alpha0
    p[_P_AM] = settings.a_m
    p[_P_PROJ] = 1.0 if settings.recursion == "projected" else 0.0
    p[_P_UMIN] = settings.limits.u_min_V
    p[_P_UMAX] = settings.limits.u_max_V
    p[_P_ORTHO] = 1.0 if settings.projection == "orthogonal" else 0.0
    return p


def _initial_state(settings: MRACParams) -> np.ndarray:
    s = np.zeros(_N_STATE)
    a0, b0, g0 = settings.theta_hat0
    s[_S_ALPHA_RAW] = a0
    s[_S_GAMMA_RAW] = g0
    # The initial estimates are passed through the projections (5.22b), (5.24b) so that
    # (5.29) holds from the first step.
    s[_S_ALPHA] = a0 if a0 > settings.alpha0 else settings.alpha0
    s[_S_BETA], s[_S_GAMMA] = project_beta_gamma(b0, g0, settings.projection == "orthogonal")
    return s


@njit(cache=True)
def project_beta_gamma(beta, gamma, orthogonal):  # pragma: no cover - compiled
    """(β̂, γ̂) projected onto C = {γ ≤ −|β|} (Eqs. 5.24b, 5.29; Lemma 1).

    ``orthogonal=False``: γ̂ alone onto −|β̂| as (5.24b) prints it. ``orthogonal=True``: the
    Euclidean projection onto the cone C (edges along (1, −1) and (−1, −1)): a point inside
    C stays; one in the polar cone {γ ≥ |β|} goes to the apex (0, 0); any other goes to the
    nearer edge, ((β − γ)/2, (γ − β)/2) for β ≥ 0 and ((β + γ)/2, (β + γ)/2) for β < 0.
    """
    if gamma < -abs(beta):
        return beta, gamma
    if not orthogonal:
        return beta, -abs(beta)
    if gamma >= abs(beta):
        return 0.0, 0.0
    if beta >= 0.0:
        return 0.5 * (beta - gamma), 0.5 * (gamma - beta)
    return 0.5 * (beta + gamma), 0.5 * (beta + gamma)


def lyapunov_5_25(
    alpha_hat: np.ndarray,
    beta_hat: np.ndarray,
    gamma_hat: np.ndarray,
    truth: dict[str, float],
) -> np.ndarray:
    """L(k) = α̃² + β̃² + γ̃² of Eq. (5.25), with θ̃ = θ̂ − θ and ``truth`` holding
    ``alpha``, ``beta``, ``gamma`` (e.g. :data:`SECTION_5_4_PLANT`). The terms are in
    (µm·s/V)² and (s/V)² (:data:`ESTIMATE_UNITS`): the thesis adds them as numbers."""
    a = np.asarray(alpha_hat, dtype=float) - truth["alpha"]
    b = np.asarray(beta_hat, dtype=float) - truth["beta"]
    g = np.asarray(gamma_hat, dtype=float) - truth["gamma"]
    return a * a + b * b + g * g


@njit(cache=True)
def _mrac_step(s, p, y, yd_next, yd_now):  # pragma: no cover - compiled
    """One MRAC step, Eqs. (5.16)–(5.31); updates ``s`` in place and returns u (V).

    ``y`` is the newest measurement (the thesis's y(k−1)), ``yd_next`` the reference the next
    measurement should reach (y_d(k)) and ``yd_now`` the one before it (y_d(k−1)).
    """
    gain = p[0]
    lam = p[1]
    vartheta = p[2]
    dt = p[3]
    alpha0 = p[4]
    a_m = p[5]
    projected = p[6] > 0.5
    u_min = p[7]
    u_max = p[8]
    orthogonal = p[9] > 0.5

    alpha = s[0]
    beta = s[1]
    gamma = s[2]
    if s[10] > 0.5:
        ux1 = s[6]
        y2 = s[7]
        # Eqs. (5.16)-(5.17) with the absolute values of (5.10) (ERRATA 7).
        eps = alpha * ux1 - beta * abs(ux1) * y2 - gamma * ux1 * abs(y2) + vartheta * y2 - y
        d2 = 1.0 + ux1 * ux1 + 2.0 * (ux1 * y2) * (ux1 * y2)  # Eq. (5.21)
        g = gain * eps / d2
        base_a = alpha if projected else s[3]
        a_raw = abs(base_a - g * ux1)  # Eq. (5.22a)
        alpha = a_raw if a_raw > alpha0 else alpha0  # Eq. (5.22b)
        beta = beta + g * abs(ux1) * y2  # Eq. (5.23)
        base_g = gamma if projected else s[4]
        g_raw = base_g + g * ux1 * abs(y2)  # Eq. (5.24a)
        beta, gamma = project_beta_gamma(beta, g_raw, orthogonal)  # Eq. (5.24b) / Lemma 1
        s[0] = alpha
        s[1] = beta
        s[2] = gamma
        s[3] = a_raw
        s[4] = g_raw
        s[9] = eps
    # Reference input r(k) = y_d(k) - a_m y_d(k-1) (ERRATA 6), control law (5.28)-(5.31).
    r = yd_next - a_m * yd_now
    num = r - (vartheta - a_m) * y
    if num >= 0.0:
        den = alpha - beta * y - gamma * abs(y)  # Eq. (5.30)
    else:
        den = alpha + beta * y - gamma * abs(y)  # Eq. (5.31)
    ux = num / den
    u_prev = s[5]
    u = lam * u_prev + ux * dt  # Eq. (5.27)
    u, sat = saturate_nb(
        u, u_min, u_max
    )  # +1 at the upper limit, -1 at the lower, as the other controllers
    if sat != 0.0:
        ux = (u - lam * u_prev) / dt  # the u_x the plant actually receives
    s[5] = u
    s[6] = ux
    s[7] = y
    s[8] = yd_next
    s[10] = 1.0
    s[11] = sat
    return u


@njit(cache=True)
def _mrac_replay(s, p, y, yd, preview):  # pragma: no cover - compiled
    n = y.shape[0]
    nd = yd.shape[0]
    u = np.empty(n)
    diag = np.empty((n, 5))
    for k in range(n):
        if preview == 1:
            yd_next = yd[k + 1] if k + 1 < nd else yd[nd - 1]
            yd_now = yd[k]
        else:
            yd_next = yd[k]
            yd_now = s[8] if s[10] > 0.5 else yd[k]
        u[k] = _mrac_step(s, p, y[k], yd_next, yd_now)
        diag[k, 0] = s[0]
        diag[k, 1] = s[1]
        diag[k, 2] = s[2]
        diag[k, 3] = s[9]
        diag[k, 4] = s[6]
    return u, diag


#: Diagnostics of :class:`MRACController`, in order.
MRAC_DIAGNOSTICS = ("est_alpha", "est_beta", "est_gamma", "epsilon", "u_x", "saturated")


@njit(cache=True)
def _mrac_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    """Compiled twin of :meth:`MRACController.step`: ``state = (s, p, preview)``."""
    s, p, preview = state
    if preview == 1:
        yd_next = window[1]
        yd_now = window[0]
    else:
        yd_next = window[0]
        yd_now = s[_S_YD_PREV] if s[_S_STARTED] > 0.5 else yd_next
    u = _mrac_step(s, p, y, yd_next, yd_now)
    diag[0] = s[_S_ALPHA]
    diag[1] = s[_S_BETA]
    diag[2] = s[_S_GAMMA]
    diag[3] = s[_S_EPS]
    diag[4] = s[_S_UX_PREV]
    diag[5] = s[_S_SAT]
    return u


class MRACController:
    """MRAC on the pseudo discrete-time Bouc-Wen model, Eqs. (5.16)–(5.31).

    Parameters
    ----------
    params : MRACParams, optional
        Law settings and command limits; default Table 5.1 for y_d1 with the ERRATA 6
        defaults.

    Notes
    -----
    ``diagnostics`` holds ``est_alpha``, ``est_beta``, ``est_gamma`` (α̂, β̂, γ̂ after the
    update of this step, Eqs. 5.22–5.24), ``epsilon`` (ε in µm, Eq. 5.17, of the previous
    step's prediction), ``u_x`` (V/s, the applied u_x of Eq. 5.27) and ``saturated`` (+1 if
    the command was clamped to the upper limit, −1 to the lower, 0 otherwise).
    """

    name = "mrac"

    def __init__(self, params: MRACParams | None = None) -> None:
        self.params = params if params is not None else MRACParams()
        if not isinstance(self.params, MRACParams):
            raise ValueError("params: must be an MRACParams")
        self.preview = self.params.preview
        self._p = _param_vector(self.params)
        self._s = _initial_state(self.params)

    def reset(self) -> None:
        """Return to the initial estimates θ̂(0) and zero command history."""
        self._s[:] = _initial_state(self.params)

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Compute u(k) in V (relative to the driver offset) from the newest measurement.

        Parameters
        ----------
        y_um : float
            Newest measured displacement in µm (the thesis's y(k−1) in Eq. 5.28).
        yd_preview_um : ndarray
            Reference preview in µm; ``[0]`` is y_d(k), ``[1]`` y_d(k+1) (needed when
            ``preview == 1``).
        k : int
            Sample index (unused by the law; kept for the protocol).
        """
        y = float(y_um)
        if not math.isfinite(y):
            raise ValueError(f"y_um: must be finite, got {y}")
        s = self._s
        if self.preview == 1:
            if len(yd_preview_um) < 2:
                raise ValueError("yd_preview_um: needs 2 samples (y_d(k), y_d(k+1))")
            yd_next = float(yd_preview_um[1])
            yd_now = float(yd_preview_um[0])
        else:
            yd_next = float(yd_preview_um[0])
            yd_now = s[_S_YD_PREV] if s[_S_STARTED] > 0.5 else yd_next
        return _mrac_step(s, self._p, y, yd_next, yd_now)

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (on this controller's state)."""
        from workbench.fused_loop import ControllerKernel

        state = (self._s, self._p, int(self.preview))
        return ControllerKernel(_mrac_fused, state, MRAC_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """Per-step intermediates: estimates, ε (µm), applied u_x (V/s), saturation flag."""
        s = self._s
        return {
            "est_alpha": float(s[_S_ALPHA]),
            "est_beta": float(s[_S_BETA]),
            "est_gamma": float(s[_S_GAMMA]),
            "epsilon": float(s[_S_EPS]),
            "u_x": float(s[_S_UX_PREV]),
            "saturated": float(s[_S_SAT]),
        }

    def describe(self) -> dict:
        """Settings for trace metadata."""
        st = self.params
        return {
            "controller": self.name,
            "theta_hat0": list(st.theta_hat0),
            "gain": st.gain,
            "lam": st.lam,
            "vartheta": st.vartheta,
            "dt_s": st.dt_s,
            "alpha0": st.alpha0,
            "a_m": st.a_m,
            "recursion": st.recursion,
            "target": st.target,
            "projection": st.projection,
            "u_min_V": st.limits.u_min_V,
            "u_max_V": st.limits.u_max_V,
        }

    @property
    def state(self) -> MRACState:
        """A copy of the current state."""
        s = self._s
        return MRACState(
            alpha_hat=float(s[_S_ALPHA]),
            beta_hat=float(s[_S_BETA]),
            gamma_hat=float(s[_S_GAMMA]),
            alpha_hat_raw=float(s[_S_ALPHA_RAW]),
            gamma_hat_raw=float(s[_S_GAMMA_RAW]),
            u_prev_V=float(s[_S_U_PREV]),
            u_x_prev_V_per_s=float(s[_S_UX_PREV]),
            y_prev_um=float(s[_S_Y_PREV]),
            epsilon_um=float(s[_S_EPS]),
            started=bool(s[_S_STARTED] > 0.5),
        )


def mrac_replay(
    settings: MRACParams,
    y_um: np.ndarray,
    yd_um: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Whole-sequence form of :class:`MRACController`: replay the law on a measured sequence.

    Feeding the measurements ``y_um[k]`` that a closed loop produced gives exactly the commands
    that the per-step controller issued (same kernel, Eqs. 5.16–5.31).

    Parameters
    ----------
    settings : MRACParams
        Law settings and command limits.
    y_um : ndarray, shape (n,)
        Measurement passed at each call k, µm.
    yd_um : ndarray, shape (m,)
        Reference y_d in µm, m ≥ n; padded with its last value beyond its end.
    Returns
    -------
    u_V : ndarray, shape (n,)
        Commands, V relative to the offset.
    diagnostics : dict of ndarray
        ``est_alpha``, ``est_beta``, ``est_gamma``, ``epsilon``, ``u_x`` per step.
    """
    if not isinstance(settings, MRACParams):
        raise ValueError("settings: must be an MRACParams")
    y = as_1d_finite(y_um, "y_um")
    yd = as_1d_finite(yd_um, "yd_um")
    if yd.size < y.size:
        raise ValueError(f"yd_um: needs at least {y.size} samples, got {yd.size}")
    s = _initial_state(settings)
    u, diag = _mrac_replay(s, _param_vector(settings), y, yd, settings.preview)
    names = ("est_alpha", "est_beta", "est_gamma", "epsilon", "u_x")
    return u, {n: diag[:, i].copy() for i, n in enumerate(names)}


# --------------------------------------------------------------------------------------------
# Table 5.1 and the §5.4 simulation settings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Table51Row:
    """One column of Table 5.1 (as printed)."""

    reference: str
    theta_hat0: tuple[float, float, float]
    dt_s_as_printed: float
    gain: float
    lam: float
    vartheta: float


def table_5_1() -> dict[str, Table51Row]:
    """Table 5.1 as transcribed in ``workbench/reference/table_5_1_mrac_settings.csv``."""
    text = (
        resources.files("workbench.reference")
        .joinpath("table_5_1_mrac_settings.csv")
        .read_text(encoding="utf-8")
    )
    rows = {}
    for rec in csv.DictReader(text.splitlines()):
        rows[rec["reference"]] = Table51Row(
            reference=rec["reference"],
            theta_hat0=(
                float(rec["alpha_hat_0"]),
                float(rec["beta_hat_0"]),
                float(rec["gamma_hat_0"]),
            ),
            dt_s_as_printed=float(rec["sampling_time_s_as_printed"]),
            gain=float(rec["adaptive_gain"]),
            lam=float(rec["lambda"]),
            vartheta=float(rec["vartheta"]),
        )
    return rows


def table_5_1_settings(reference: str, *, sampling: str = "corrected", **overrides) -> MRACParams:
    """MRAC settings of Table 5.1 for ``reference`` in {"yd1", "yd2", "yd3", "yd4"}.

    Parameters
    ----------
    reference : str
        Reference name.
    sampling : {"corrected", "as_printed"}
        ``"corrected"`` (default) uses Δt = 0.0005 s for every reference (§5.5 text, ERRATA 8);
        ``"as_printed"`` uses the table's 0.005 s for y_d3 and y_d4.
    **overrides
        Any other :class:`MRACParams` field (``alpha0``, ``a_m``, ``recursion``, ``target``).
    """
    rows = table_5_1()
    if reference not in rows:
        raise ValueError(f"reference: must be one of {sorted(rows)}, got {reference!r}")
    if sampling not in ("corrected", "as_printed"):
        raise ValueError(f"sampling: must be 'corrected' or 'as_printed', got {sampling!r}")
    row = rows[reference]
    dt = THESIS_DT_S if sampling == "corrected" else row.dt_s_as_printed
    kw = dict(theta_hat0=row.theta_hat0, gain=row.gain, lam=row.lam, vartheta=row.vartheta, dt_s=dt)
    kw.update(overrides)
    return MRACParams(**kw)


#: §5.4 simulation: true plant parameters of Eq. (5.10).
SECTION_5_4_PLANT = {
    "alpha": 0.007,
    "beta": 0.001,
    "gamma": -0.0015,
    "lam": TABLE_5_1_LAMBDA,
    "vartheta": TABLE_5_1_VARTHETA,
}
#: §5.4 simulation: initial output y(0) in µm and the reference amplitude / normalised frequency.
SECTION_5_4_Y0_UM = 1.2
SECTION_5_4_AMPLITUDE_UM = 4.0
SECTION_5_4_CYCLES_PER_SAMPLE = 0.001


def section_5_4_settings(**overrides) -> MRACParams:
    """Settings of the §5.4 simulation: θ̂(0) = (0.5, 0.5, −0.55), λ = ϑ = 0.9995.

    Γ is not printed (ERRATA 6); the default here is Γ = 0.5. Δt = 0.001 s, the sampling
    period for which y_d(k) = 4 sin(2π·0.001·k) is a 1 Hz sine (Δt only scales u against u_x;
    the closed loop in u_x does not depend on it).
    """
    kw = dict(
        theta_hat0=(0.5, 0.5, -0.55),
        gain=0.5,
        lam=TABLE_5_1_LAMBDA,
        vartheta=TABLE_5_1_VARTHETA,
        dt_s=0.001,
    )
    kw.update(overrides)
    return MRACParams(**kw)


def section_5_4_reference(n: int) -> np.ndarray:
    """y_d(k) = 4 sin(2π·0.001·k) µm for k = 0..n−1 (§5.4)."""
    k = np.arange(n, dtype=np.float64)
    return SECTION_5_4_AMPLITUDE_UM * np.sin(2.0 * np.pi * SECTION_5_4_CYCLES_PER_SAMPLE * k)
