"""Adaptive MPC: RLS-estimated ARX model feeding the MPC of §4.2 every sample (thesis §4.3).

Each sample ``k``:

1. **Estimate** (Eqs. 4.20-4.22, standard RLS per ERRATA): regressor
   ``φ(k) = [y(k-1), y(k-2), u(k-1), u(k-2)]`` and parameter vector
   ``θ = [-a1, -a2, b1, b2]`` so that ``y(k) = φ(k)ᵀθ`` is Eq. (4.10). (The thesis writes
   ``θ = [a1, a2, b1, b2]`` in Eq. 4.22, which with ``y = φᵀθ`` can only mean the regression
   coefficients; ``θ̂(0) = [0.2, 0.2, 0.2, 0.2]`` (§4.3.2) is taken in these regression
   coordinates, i.e. ``â1 = â2 = -0.2``, ``b̂1 = b̂2 = 0.2``.) With ``e(k) = y(k) - φᵀθ̂(k-1)``:

       g = P φ / (λ + φᵀ P φ),   θ̂(k) = θ̂(k-1) + g e(k),   P ← (P - g φᵀ P) / λ,

   ``P(-1) = P0 = 0.1 I`` (§4.3.2) and ``λ = 1`` (no forgetting; the thesis uses none).
   Updates start once two past samples exist (``k >= 2`` after :meth:`AMPC.reset`).
2. **Rebuild** ``H`` and ``F`` of Eq. (4.13) from ``θ̂(k)`` and the first-row gain of
   Eq. (4.14) (the "(4.16)" of §4.3.2 is a typo for (4.14), ERRATA).
3. **Control** ``u(k) = sat(u(k-1) + Δu(k))`` as in :class:`workbench.controllers.mpc.MPC`
   (same ``reference="preview"|"hold"`` setting, ERRATA 5).

All three run in one numba kernel on preallocated arrays; :meth:`AMPC.step` only unpacks.

Degenerate estimates (guard) and the per-step accept/reject record
-------------------------------------------------------------------
The RLS can, early on or under poor excitation, produce an estimate that the MPC cannot use.
A new estimate is **accepted for control** only if every ``θ̂`` entry is finite,
``b̂1 >= b1_min_um_per_V`` (default 1e-6 µm/V: the actuator expands with voltage, and with
``b̂1 <= 0`` the one-step gain ``QN = b̂1`` has the wrong sign or vanishes) and the Cholesky
factorisation of ``HᵀH + ρI`` succeeds (pivot above ``1e-12`` of its largest diagonal).
Otherwise the estimate is **rejected**: the controller keeps the last accepted model and gain
and sets ``degenerate = 1`` in the diagnostics for that step (``n_degenerate`` counts such
samples), so the trace records every step's accept (0) or reject (1) as ``est_degenerate``.
A trial whose steady state rejects more than half of its estimates has its adaptation
**frozen**: it runs a fixed model (the report marks such cells, issue 10). If the RLS update
itself produces a non-finite ``θ̂`` or ``P`` (overflow on wild data) that update is discarded
(``θ̂``, ``P`` keep their previous values). The RLS keeps running on every other sample.

Two options replace the freeze (beyond the thesis, which states no guard at all):

* ``b1_guard = "project"``: an estimate with ``b̂1 < b1_min`` is projected orthogonally onto
  the half-space ``{b̂1 >= b1_min}`` (``b̂1 := b1_min``, the other entries unchanged; the
  standard parameter projection of RLS, e.g. Goodwin & Sin §3.7), and the projected estimate
  is used for control and kept in the RLS. ``projected = 1`` marks the step; such a step is
  accepted, not rejected.
* ``forgetting = λ < 1``: the RLS with exponential forgetting (the standard form in
  :mod:`workbench.ident.rls`), so old data stop pinning the estimate. ``"table_5_1"`` takes
  Table 5.1's λ (the one forgetting-type constant the thesis prints, used by Eq. 5.27;
  :func:`workbench.reference.catalogue.table_5_1_forgetting`), not a tuned value.

θ̂ signs against the thesis's figures: Figs. 4.11-4.26 plot θ̂₁..θ̂₄ of Eq. (4.22), which
start at +0.2; the diagnostics give the ARX coefficients of Eq. (4.10), ``est_a1 = −θ̂₁``,
``est_a2 = −θ̂₂`` (start −0.2), ``est_b1 = θ̂₃``, ``est_b2 = θ̂₄``, so the a-panels of the
report's figures are the thesis's mirrored about zero (:data:`ESTIMATE_NOTE`).

Observed behaviour with the thesis settings (tests/test_controllers_ampc.py): starting from
``θ̂(0) = 0.2`` each, ``b̂1`` dips below zero for a few tens of samples early on (around
k ≈ 13-37 on the Table 3.1 plant), and the guard holds the previous gain there. With
``P0 = 0.1 I`` the RLS acts as ridge regression towards ``θ̂(0)`` with weight 10, so on the
slow plant (pole 0.972, ``y(k-1) ≈ y(k-2)``) the estimates stay far from the plant's
parameters for seconds even under white-noise excitation, while the one-step prediction and
the tracking are good; a large ``P0`` (e.g. 1e6) converges to the plant under persistent
excitation. (§4.3.1: "the convergence of θ̂(k) to θ is not proven or claimed".)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.controllers.base import CommandLimits
from workbench.controllers.mpc import validate_horizon
from workbench.controllers.mpc_core import N_FORMS, build_prediction, mpc_gain, mpc_increment
from workbench.controllers.saturation import saturate_nb
from workbench.hot_kernel import hot_kernel
from workbench.ident.rls import rls_update_kernel  # the njit RLS kernel (Eqs. 4.20-4.21)
from workbench.reference.catalogue import table_5_1_forgetting
from workbench.validation import as_1d_finite, check_finite_scalar, check_in_range, check_positive

_F64 = np.dtype(np.float64)

# Layout of the 1-D history/state vector ``hist``.
_Y1, _Y2, _U1, _U2, _NHIST = 0, 1, 2, 3, 4
# Layout of the 1-D output vector ``out``.
_O_U, _O_DU, _O_UUNSAT, _O_SAT, _O_PERR, _O_DEGEN, _O_NDEGEN, _O_UPDATED, _O_PROJ = range(9)
_N_OUT = 9
#: ``b1_guard`` settings and their kernel codes.
B1_GUARDS = {"freeze": 0.0, "project": 1.0}
#: Units of the estimates (Eq. 4.10: y in µm, u in V).
ESTIMATE_UNITS = {"a1": "-", "a2": "-", "b1": "um/V", "b2": "um/V"}
#: How the report's AMPC estimate figures relate to the thesis's (module docstring).
ESTIMATE_NOTE = (
    "Plotted as the ARX coefficients of Eq. (4.10): â₁ = −θ̂₁ and â₂ = −θ̂₂ start at −0.2, where "
    "the thesis's θ̂₁, θ̂₂ of Eq. (4.22) start at +0.2 (same estimate, the sign of Eq. 3.1). "
    "Shaded: steps whose estimate was rejected (the model held, 'adaptation frozen')."
)


@hot_kernel
def ampc_step_kernel(
    y, yd, n_p, hold, fpar, hist, theta, P, bak, H, F, G, z, K, Kx, out
):  # pragma: no cover - numba
    """One AMPC sample (RLS Eqs. 4.20-4.22, then Eqs. 4.13-4.14), all in place.

    ``fpar = [rho, omega, u_min_V, u_max_V, b1_min, lam, n3, b1_guard]`` (``b1_guard``: 0
    freeze, 1 project); ``hist = [y(k-1), y(k-2), u(k-1), u(k-2), n_hist]``; ``bak`` (>= 27)
    holds the pre-update ``θ̂`` and ``P``, then ``φ`` and the RLS kernel's ``[e, d, trace P]``;
    ``out`` receives ``[u, du, u_unsat, sat, pred_err, degenerate, n_degenerate, updated,
    projected]``.
    """
    rho = fpar[0]
    omega = fpar[1]
    lo = fpar[2]
    hi = fpar[3]
    b1_min = fpar[4]
    lam = fpar[5]
    n3 = fpar[6]
    project = fpar[7] > 0.5
    nh = hist[_NHIST]
    if nh < 1.0:
        hist[_Y1] = y  # no y(k-1) yet: take y(k)
    pred_err = np.nan
    updated = 0.0
    degen = 0.0
    projected = 0.0
    if nh >= 2.0:
        for i in range(4):
            bak[i] = theta[i]
            for j in range(4):
                bak[4 + 4 * i + j] = P[i, j]
        phi = bak[20:24]
        phi[0] = hist[_Y1]
        phi[1] = hist[_Y2]
        phi[2] = hist[_U1]
        phi[3] = hist[_U2]
        work = z  # z is free until the gain is rebuilt (length >= 4 guaranteed by caller)
        diag = bak[24:27]
        finite = rls_update_kernel(theta, P, phi, y, lam, work, diag)
        pred_err = diag[0] if finite else np.nan
        for i in range(4):
            if not np.isfinite(theta[i]):
                finite = False
            for j in range(4):
                if not np.isfinite(P[i, j]):
                    finite = False
        if not finite:
            for i in range(4):
                theta[i] = bak[i]
                for j in range(4):
                    P[i, j] = bak[4 + 4 * i + j]
            degen = 1.0
        else:
            updated = 1.0
            if project and theta[2] < b1_min:
                theta[2] = b1_min  # orthogonal projection onto {b1 >= b1_min}
                projected = 1.0
            a1 = -theta[0]
            a2 = -theta[1]
            b1 = theta[2]
            b2 = theta[3]
            if b1 >= b1_min:
                build_prediction(a1, a2, b1, b2, n3, n_p, H, F)
                if not mpc_gain(H, F, n_p, rho, omega, G, z, K, Kx):
                    degen = 1.0
            else:
                degen = 1.0
    du = mpc_increment(K, Kx, yd, n_p, hold, hist[_Y1], y, hist[_U1])
    if not np.isfinite(du):
        return np.nan  # non-finite reference: leave the loop state as it was
    u_unsat = hist[_U1] + du
    u = u_unsat
    u, sat = saturate_nb(u, lo, hi)
    out[_O_U] = u
    out[_O_DU] = u - hist[_U1]
    out[_O_UUNSAT] = u_unsat
    out[_O_SAT] = sat
    out[_O_PERR] = pred_err
    out[_O_DEGEN] = degen
    out[_O_NDEGEN] += degen
    out[_O_UPDATED] = updated
    out[_O_PROJ] = projected
    hist[_Y2] = hist[_Y1]
    hist[_Y1] = y
    hist[_U2] = hist[_U1]
    hist[_U1] = u
    hist[_NHIST] = nh + 1.0 if nh < 2.0 else 2.0
    return u


#: Diagnostics of :class:`AMPC`, in order.
AMPC_DIAGNOSTICS = (
    "est_a1",
    "est_a2",
    "est_b1",
    "est_b2",
    "pred_err_um",
    "du_V",
    "u_unsat_V",
    "saturated",
    "degenerate",
    "n_degenerate",
    "rls_updated",
    "projected",
)


@hot_kernel
def _ampc_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    """:func:`ampc_step_kernel` on the controller's own arrays, then its diagnostics."""
    n_p, hold, fpar, hist, theta, P, bak, H, F, G, z, K, Kx, out = state
    u = ampc_step_kernel(y, window, n_p, hold, fpar, hist, theta, P, bak, H, F, G, z, K, Kx, out)
    diag[0] = -theta[0]
    diag[1] = -theta[1]
    diag[2] = theta[2]
    diag[3] = theta[3]
    diag[4] = out[_O_PERR]
    diag[5] = out[_O_DU]
    diag[6] = out[_O_UUNSAT]
    diag[7] = out[_O_SAT]
    diag[8] = out[_O_DEGEN]
    diag[9] = out[_O_NDEGEN]
    diag[10] = out[_O_UPDATED]
    diag[11] = out[_O_PROJ]
    return u


#: §4.3.2 initial estimate (regression coordinates [-a1, -a2, b1, b2]) and covariance scale.
THETA0_THESIS = (0.2, 0.2, 0.2, 0.2)
P0_SCALE_THESIS = 0.1


@dataclass(frozen=True)
class AMPCParams:
    """Parameters of the adaptive MPC of §4.3.2.

    Attributes
    ----------
    n_p : int
        Prediction horizon ``N_p`` (§4.3.2: 3 and 5; default 3).
    rho : float
        Input-increment weight ``ρ`` (µm²/V², §4.3.2: 0.1), ``>= 0``.
    omega : float
        Output weight ``ω`` (§4.3.2: 1), ``> 0``.
    reference : {"preview", "hold"}
        Reference vector of Eq. (4.14), as for :class:`workbench.controllers.mpc.MPC`
        (ERRATA 5; default "preview", the literal Eq. 4.1).
    n_form : {"consistent", "printed"}
        Input vector ``N`` of Eq. (4.12), as for :class:`workbench.controllers.mpc.MPC`
        (default ``[0, b1, 1]ᵀ``; "printed" ``[0, b1, 0]ᵀ``).
    theta0 : tuple of 4 floats
        ``θ̂(0)`` in regression coordinates ``[-a1, -a2, b1, b2]`` (§4.3.2: 0.2 each).
    p0 : float
        ``P(-1) = p0 · I`` (§4.3.2: 0.1).
    forgetting : float or "table_5_1"
        RLS forgetting factor ``λ`` in (0, 1] (thesis: none, i.e. 1); ``"table_5_1"`` is
        Table 5.1's λ from the catalogue (module docstring; stored resolved).
    b1_min_um_per_V : float or None
        Smallest ``b̂1`` accepted for control (default 1e-6 µm/V); ``None`` disables this
        check (the finiteness and singularity guards stay).
    b1_guard : {"freeze", "project"}
        What happens to an estimate with ``b̂1 < b1_min``: rejected, the last accepted model
        kept (``"freeze"``, default), or projected onto ``b̂1 = b1_min`` and used
        (``"project"``; module docstring).
    limits : CommandLimits
        Command limits in V relative to the 30 V driver offset (default [-30, 120] V).
    """

    n_p: int = 3
    rho: float = 0.1
    omega: float = 1.0
    reference: str = "preview"
    n_form: str = "consistent"
    theta0: tuple[float, float, float, float] = THETA0_THESIS
    p0: float = P0_SCALE_THESIS
    forgetting: float | str = 1.0
    b1_min_um_per_V: float | None = 1e-6
    b1_guard: str = "freeze"
    limits: CommandLimits = field(default_factory=CommandLimits)

    def __post_init__(self) -> None:
        validate_horizon(self.n_p, self.rho, self.omega, self.reference, self.n_form)
        th = as_1d_finite(self.theta0, "theta0")
        if th.size != 4:
            raise ValueError(f"theta0: must have 4 entries [-a1, -a2, b1, b2], got {th.size}")
        object.__setattr__(self, "theta0", tuple(float(v) for v in th))
        check_positive(self.p0, "p0")
        if self.forgetting == "table_5_1":
            object.__setattr__(self, "forgetting", table_5_1_forgetting()[0])
        elif isinstance(self.forgetting, str):
            raise ValueError(f"forgetting: a number or 'table_5_1', got {self.forgetting!r}")
        check_in_range(self.forgetting, "forgetting", 0.0, 1.0, lo_open=True)
        if self.b1_guard not in B1_GUARDS:
            raise ValueError(f"b1_guard: must be one of {sorted(B1_GUARDS)}, got {self.b1_guard!r}")
        if self.b1_guard == "project" and self.b1_min_um_per_V is None:
            raise ValueError("b1_guard: 'project' needs a b1_min_um_per_V")
        if self.b1_min_um_per_V is not None:
            check_finite_scalar(self.b1_min_um_per_V, "b1_min_um_per_V")
        if not isinstance(self.limits, CommandLimits):
            raise ValueError(f"limits: must be a CommandLimits, got {self.limits!r}")


class AMPC:
    """Adaptive MPC (§4.3): RLS on the ARX parameters, MPC gain rebuilt every sample.

    Parameters
    ----------
    params : AMPCParams, optional
        Defaults from §4.3.2: ``N_p = 3``, ``ρ = 0.1``, ``θ̂(0) = 0.2`` each, ``P0 = 0.1 I``.

    Notes
    -----
    :attr:`name` is ``"ampc"`` whatever ``N_p`` (the variants ``ampc_np3``/``ampc_np5`` of
    the catalogue tell the §4.3.2.1 and §4.3.2.2 runs apart).
    """

    name = "ampc"

    def __init__(self, params: AMPCParams | None = None) -> None:
        self.params = params if params is not None else AMPCParams()
        p = self.params
        n = p.n_p
        self.n_p = n
        self._hold = p.reference == "hold"
        self.preview = 0 if self._hold else n
        self._need = self.preview + 1
        b1_min = -math.inf if p.b1_min_um_per_V is None else float(p.b1_min_um_per_V)
        self._fpar = np.array(
            [
                float(p.rho),
                float(p.omega),
                p.limits.u_min_V,
                p.limits.u_max_V,
                b1_min,
                float(p.forgetting),
                N_FORMS[p.n_form],
                B1_GUARDS[p.b1_guard],
            ]
        )
        self._hist = np.zeros(5)
        self._theta = np.zeros(4)
        self._P = np.zeros((4, 4))
        self._bak = np.zeros(27)
        self._H = np.zeros((n, n))
        self._F = np.zeros((n, 3))
        self._G = np.zeros((n, n))
        self._z = np.zeros(max(n, 4))
        self._K = np.zeros(n)
        self._Kx = np.zeros(3)
        self._out = np.zeros(_N_OUT)
        self.reset()

    def reset(self) -> None:
        """``θ̂ = θ̂(0)``, ``P = P0``, empty history, gain rebuilt from ``θ̂(0)``.

        Raises
        ------
        ValueError
            If ``θ̂(0)`` itself gives a degenerate MPC (``theta0``).
        """
        p = self.params
        self._hist[:] = 0.0
        self._theta[:] = p.theta0
        self._P[:] = 0.0
        for i in range(4):
            self._P[i, i] = p.p0
        self._out[:] = 0.0
        self._out[_O_PERR] = math.nan
        th = self._theta
        build_prediction(-th[0], -th[1], th[2], th[3], self._fpar[6], self.n_p, self._H, self._F)
        ok = mpc_gain(
            self._H,
            self._F,
            self.n_p,
            self._fpar[0],
            self._fpar[1],
            self._G,
            self._z,
            self._K,
            self._Kx,
        )
        if not ok or th[2] < self._fpar[4]:
            raise ValueError(f"theta0: gives a degenerate initial MPC model, got {p.theta0}")

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """RLS update with ``y(k)``, gain rebuild, and the saturated command ``u(k)`` in V.

        Parameters
        ----------
        y_um : float
            Measured displacement ``y(k)`` in µm.
        yd_preview_um : ndarray
            ``[y_d(k), ..., y_d(k + preview)]`` in µm.
        k : int
            Sample index (unused).
        """
        yd = yd_preview_um
        if type(yd) is not np.ndarray or yd.dtype is not _F64:
            yd = np.asarray(yd, dtype=np.float64)
        if yd.ndim != 1 or yd.shape[0] < self._need:
            raise ValueError(
                f"yd_preview_um: needs {self._need} samples (preview={self.preview}), "
                f"got shape {yd.shape}"
            )
        y = float(y_um)
        if not math.isfinite(y):
            raise ValueError(f"y_um: must be finite, got {y_um}")
        u = ampc_step_kernel(y, yd, *self._kernel_state())
        if not math.isfinite(u):
            raise ValueError("yd_preview_um: must be finite")
        return u

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (on this controller's arrays)."""
        from workbench.fused_loop import ControllerKernel

        return ControllerKernel(_ampc_fused, self._kernel_state(), AMPC_DIAGNOSTICS)

    def _kernel_state(self) -> tuple:
        """The kernel's arguments after (y, yd): the settings and the state arrays, in order."""
        return (
            self.n_p,
            self._hold,
            self._fpar,
            self._hist,
            self._theta,
            self._P,
            self._bak,
            self._H,
            self._F,
            self._G,
            self._z,
            self._K,
            self._Kx,
            self._out,
        )

    @property
    def theta_hat(self) -> np.ndarray:
        """Current ``θ̂ = [-â1, -â2, b̂1, b̂2]`` (regression coordinates of Eq. 4.22), a copy."""
        return self._theta.copy()

    @property
    def P(self) -> np.ndarray:
        """Current RLS covariance ``P`` (4×4), a copy."""
        return self._P.copy()

    @property
    def gain(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K, K_x)`` currently used (Eq. 4.14 first row), copies."""
        return self._K.copy(), self._Kx.copy()

    @property
    def diagnostics(self) -> dict[str, float]:
        """``est_a1, est_a2, est_b1, est_b2`` (ARX coordinates of Eq. 4.10), ``pred_err_um``
        a-priori RLS error ``y(k) - φᵀθ̂(k-1)`` (NaN before updates start), ``du_V``,
        ``u_unsat_V``, ``saturated`` (+1/-1/0), ``degenerate`` (1 if this sample's estimate
        was rejected, see the module docstring), ``n_degenerate``, ``rls_updated``,
        ``projected`` (1 if ``b1_guard = "project"`` moved this sample's b̂1)."""
        th = self._theta
        o = self._out
        return {
            "est_a1": -float(th[0]),
            "est_a2": -float(th[1]),
            "est_b1": float(th[2]),
            "est_b2": float(th[3]),
            "pred_err_um": float(o[_O_PERR]),
            "du_V": float(o[_O_DU]),
            "u_unsat_V": float(o[_O_UUNSAT]),
            "saturated": float(o[_O_SAT]),
            "degenerate": float(o[_O_DEGEN]),
            "n_degenerate": float(o[_O_NDEGEN]),
            "rls_updated": float(o[_O_UPDATED]),
            "projected": float(o[_O_PROJ]),
        }

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        p = self.params
        return {
            "controller": self.name,
            "n_p": p.n_p,
            "rho": float(p.rho),
            "omega": float(p.omega),
            "reference": p.reference,
            "n_form": p.n_form,
            "theta0": list(p.theta0),
            "theta_coordinates": "[-a1, -a2, b1, b2]",
            "p0": float(p.p0),
            "forgetting": float(p.forgetting),
            "b1_min_um_per_V": p.b1_min_um_per_V,
            "b1_guard": p.b1_guard,
            "u_min_V": p.limits.u_min_V,
            "u_max_V": p.limits.u_max_V,
        }


__all__ = [
    "AMPC",
    "AMPCParams",
    "B1_GUARDS",
    "ESTIMATE_NOTE",
    "ESTIMATE_UNITS",
    "P0_SCALE_THESIS",
    "THETA0_THESIS",
    "ampc_step_kernel",
]
