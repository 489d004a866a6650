"""Model predictive control on the second-order ARX model (thesis §4.2, Eqs. 4.1-4.14).

The controller minimises the cost (4.1) with ``ω(i) = ω`` and ``ρ(i) = ρ`` over ``N_p`` steps
using the incremental state-space model (4.11)-(4.12) with state
``x̂(k) = [y(k-1), y(k), u(k-1)]`` built from the measured displacement and the last applied
(saturated) command. The analytic minimiser (4.14) is
``ΔU = (HᵀH + ρI)⁻¹Hᵀ(Y_d − F x̂)``; only ``Δu(k)`` is applied and ``u(k) = u(k-1) + Δu(k)``
is saturated to the command limits. For a fixed model the first row ``K`` of
``(HᵀH + ρI)⁻¹Hᵀ`` and ``K_x = FᵀK`` are precomputed once, so a step is ``2 N_p + 3`` flops
(see :mod:`workbench.controllers.mpc_core`).

Reference vector (ERRATA 5)
---------------------------
The thesis does not say what ``Y_d`` holds. ``reference="preview"`` (default) uses
``Y_d = [y_d(k+1), ..., y_d(k+N_p)]``, the literal reading of Eq. (4.1) where the cost compares
``ŷ(k+i|k)`` with ``y_d(k+i|k)``; the controller then asks the trial loop for ``N_p`` samples of
preview (``preview = N_p``). ``reference="hold"`` repeats ``y_d(k)`` across the horizon
(``preview = 0``). ERRATA 5 notes that the thesis's reported 10 Hz and 30 Hz errors are close to
what "hold" gives; we keep "preview" as the default because it is what the printed equations
define and the workbench reproduces equations first, and report "hold" beside it as the
reading that matches the thesis's numbers.

Input vector N (new finding)
----------------------------
Eq. (4.12) prints ``N = [0, b1, 0]ᵀ``, which contradicts its own third state
``u(k) = u(k-1) + Δu(k)`` and the general form (4.3). ``n_form="consistent"`` (default) uses
``N = [0, b1, 1]ᵀ``; ``n_form="printed"`` keeps the typeset matrix. See
:mod:`workbench.controllers.mpc_core`.

Saturation
----------
The state uses the *applied* command ``u(k-1)`` (after clipping), so the incremental form
cannot wind up: after a clipped step the next increment starts from the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.controllers.base import CommandLimits
from workbench.controllers.mpc_core import N_FORMS, build_prediction, mpc_gain, mpc_increment
from workbench.controllers.saturation import saturate, saturate_nb
from workbench.hot_kernel import hot_kernel
from workbench.validation import check_int, check_positive

REFERENCE_MODES = ("preview", "hold")
_F64 = np.dtype(np.float64)


def default_arx_model() -> Any:
    """Table 3.1 ARX model with ``a2 = -0.01666`` (§4.2.2; ERRATA 2)."""
    from workbench.ident.arx import ARXModel

    return ARXModel.table_3_1(a2_sign=-1)


def arx_coefficients(model: Any, name: str = "model") -> tuple[float, float, float, float]:
    """Return ``(a1, a2, b1, b2)`` of a second-order ARX model with one-sample delay.

    Parameters
    ----------
    model : ARXModel
        Any object with ``a`` (length 2), ``b`` (length 2) and ``nk`` (must be 1), the
        structure of Eq. (3.1)/(4.10).
    name : str
        Argument name used in error messages.

    Raises
    ------
    ValueError
        If the model is not ``na = 2, nb = 2, nk = 1`` or has non-finite coefficients.
    """
    try:
        a = tuple(float(v) for v in model.a)
        b = tuple(float(v) for v in model.b)
        nk = int(getattr(model, "nk", 1))
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"{name}: must be an ARXModel with a, b and nk, got {model!r}") from None
    if len(a) != 2 or len(b) != 2 or nk != 1:
        raise ValueError(
            f"{name}: MPC needs a 2nd-order ARX model (na=2, nb=2, nk=1, Eq. 4.10), "
            f"got na={len(a)}, nb={len(b)}, nk={nk}"
        )
    if not all(math.isfinite(v) for v in a + b):
        raise ValueError(f"{name}: coefficients must be finite, got a={a}, b={b}")
    return a[0], a[1], b[0], b[1]


def validate_horizon(
    n_p: int, rho: float, omega: float, reference: str, n_form: str = "consistent"
) -> None:
    """Check ``n_p >= 1``, ``rho >= 0``, ``omega > 0``, the reference mode and ``n_form``."""
    check_int(n_p, "n_p", minimum=1)
    check_positive(rho, "rho", allow_zero=True)
    check_positive(omega, "omega")
    if reference not in REFERENCE_MODES:
        raise ValueError(f"reference: must be one of {REFERENCE_MODES}, got {reference!r}")
    if n_form not in N_FORMS:
        raise ValueError(f"n_form: must be one of {tuple(N_FORMS)}, got {n_form!r}")


@dataclass(frozen=True)
class MPCParams:
    """Parameters of the MPC of §4.2.2.

    Attributes
    ----------
    model : ARXModel or None
        Nominal 2nd-order ARX model (Eq. 4.10). ``None`` means Table 3.1 with
        ``a2 = -0.01666`` as written in §4.2.2 (ERRATA 2).
    n_p : int
        Prediction horizon ``N_p`` in samples (§4.2.2: 3).
    rho : float
        Input-increment weight ``ρ`` of Eq. (4.1) in µm²/V² (§4.2.2: 0.1), ``>= 0``.
    omega : float
        Output weight ``ω`` of Eq. (4.1) (§4.2.2: 1), ``> 0``.
    reference : {"preview", "hold"}
        Reference vector ``Y_d`` of Eq. (4.14) (ERRATA 5; see the module docstring).
    n_form : {"consistent", "printed"}
        Input vector of Eq. (4.12): ``N = [0, b1, 1]ᵀ`` (default, consistent with (4.3) and
        ``u(k) = u(k-1) + Δu(k)``) or ``[0, b1, 0]ᵀ`` as printed; see
        :mod:`workbench.controllers.mpc_core`.
    limits : CommandLimits
        Command limits in V relative to the 30 V driver offset (default [-30, 120] V).
    """

    model: Any = None
    n_p: int = 3
    rho: float = 0.1
    omega: float = 1.0
    reference: str = "preview"
    n_form: str = "consistent"
    limits: CommandLimits = field(default_factory=CommandLimits)

    def __post_init__(self) -> None:
        validate_horizon(self.n_p, self.rho, self.omega, self.reference, self.n_form)
        if not isinstance(self.limits, CommandLimits):
            raise ValueError(f"limits: must be a CommandLimits, got {self.limits!r}")
        if self.model is None:
            object.__setattr__(self, "model", default_arx_model())
        arx_coefficients(self.model, "model")


#: Diagnostics of :class:`MPC`, in order.
MPC_DIAGNOSTICS = ("du_V", "u_unsat_V", "saturated", "y_pred_um", "pred_err_um")


@hot_kernel
def _mpc_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    """Compiled twin of :meth:`MPC.step`. ``s = [started, y(k-1), u(k-1), ŷ(k|k-1)]``,
    ``par = [N_p, hold, u_min_V, u_max_V, F[0,0], F[0,1], F[0,2], H[0,0]]``; a non-finite
    command returns NaN (where the Python step raises)."""
    s, K, Kx, par = state
    if s[0] < 0.5:
        s[1] = y
        s[0] = 1.0
    y_prev = s[1]
    u_prev = s[2]
    pred_err = y - s[3]
    du = mpc_increment(K, Kx, window, int(par[0]), par[1] > 0.5, y_prev, y, u_prev)
    u_unsat = u_prev + du
    if not math.isfinite(u_unsat):
        return math.nan
    u, sat = saturate_nb(u_unsat, par[2], par[3])
    y_pred = par[4] * y_prev + par[5] * y + par[6] * u_prev + par[7] * (u - u_prev)
    diag[0] = u - u_prev
    diag[1] = u_unsat
    diag[2] = sat
    diag[3] = y_pred
    diag[4] = pred_err
    s[1] = y
    s[2] = u
    s[3] = y_pred
    return u


class MPC:
    """Unconstrained receding-horizon MPC with saturated output (§4.2, Eqs. 4.1-4.14).

    Parameters
    ----------
    params : MPCParams, optional
        Defaults: Table 3.1 model with ``a2 = -0.01666``, ``N_p = 3``, ``ρ = 0.1``, ``ω = 1``,
        ``reference = "preview"``.

    Notes
    -----
    ``step(y_um, yd_preview_um, k)`` needs ``yd_preview_um`` of length ``>= preview + 1``
    (``[0]`` is ``y_d(k)``). At the first step after :meth:`reset` ``y(k-1)`` is taken equal to
    ``y(k)`` and ``u(k-1) = 0`` V (the rig rests at the offset voltage).
    """

    name = "mpc"

    def __init__(self, params: MPCParams | None = None) -> None:
        self.params = params if params is not None else MPCParams()
        p = self.params
        self.a1, self.a2, self.b1, self.b2 = arx_coefficients(p.model)
        self.n_p = p.n_p
        self._hold = p.reference == "hold"
        self.preview = 0 if self._hold else p.n_p
        self._need = self.preview + 1
        self._H = np.zeros((p.n_p, p.n_p))
        self._F = np.zeros((p.n_p, 3))
        n3 = N_FORMS[p.n_form]
        build_prediction(self.a1, self.a2, self.b1, self.b2, n3, p.n_p, self._H, self._F)
        self._K = np.zeros(p.n_p)
        self._Kx = np.zeros(3)
        ok = mpc_gain(
            self._H,
            self._F,
            p.n_p,
            float(p.rho),
            float(p.omega),
            np.zeros((p.n_p, p.n_p)),
            np.zeros(p.n_p),
            self._K,
            self._Kx,
        )
        if not ok:
            raise ValueError(
                "model: H^T H + rho I is singular (b1 = 0 with rho = 0); use rho > 0 or b1 != 0"
            )
        # One-step prediction y(k+1|k) = F[0] . x + H[0, 0] du  (Eq. 4.13, first row).
        self._f0 = (float(self._F[0, 0]), float(self._F[0, 1]), float(self._F[0, 2]))
        self._h00 = float(self._H[0, 0])
        self._u_min = p.limits.u_min_V
        self._u_max = p.limits.u_max_V
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the past: ``u(k-1) = 0`` V, ``y(k-1)`` taken from the next measurement."""
        self._started = False
        self._y_prev = 0.0
        self._u_prev = 0.0
        self._du = 0.0
        self._u_unsat = 0.0
        self._sat = 0.0
        self._y_pred = math.nan  # y(k+1|k) predicted at the last step
        self._pred_err = math.nan

    @property
    def gain(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K, K_x)``: first row of ``(HᵀH+ρI)⁻¹Hᵀ`` and ``FᵀK`` (Eq. 4.14), copies."""
        return self._K.copy(), self._Kx.copy()

    @property
    def prediction_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H, F)`` of Eq. (4.13), copies."""
        return self._H.copy(), self._F.copy()

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return the saturated command ``u(k)`` in V (Eq. 4.14, receding horizon).

        Parameters
        ----------
        y_um : float
            Measured displacement ``y(k)`` in µm.
        yd_preview_um : ndarray
            ``[y_d(k), ..., y_d(k + preview)]`` in µm.
        k : int
            Sample index (unused; the model is time-invariant).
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
        if not self._started:
            self._y_prev = y
            self._started = True
        self._pred_err = y - self._y_pred
        du = mpc_increment(
            self._K, self._Kx, yd, self.n_p, self._hold, self._y_prev, y, self._u_prev
        )
        u_unsat = self._u_prev + du
        if not math.isfinite(u_unsat):
            if not math.isfinite(y):
                raise ValueError(f"y_um: must be finite, got {y_um}")
            raise ValueError("yd_preview_um: must be finite")
        u = u_unsat
        u, sat = saturate(u, self._u_min, self._u_max)
        f0 = self._f0
        self._y_pred = (
            f0[0] * self._y_prev + f0[1] * y + f0[2] * self._u_prev + self._h00 * (u - self._u_prev)
        )
        self._du = u - self._u_prev
        self._u_unsat = u_unsat
        self._sat = sat
        self._y_prev = y
        self._u_prev = u
        return u

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.fused_loop import ControllerKernel

        s = np.array([1.0 if self._started else 0.0, self._y_prev, self._u_prev, self._y_pred])
        f0 = self._f0
        par = np.array(
            [self.n_p, self._hold, self._u_min, self._u_max, f0[0], f0[1], f0[2], self._h00],
            dtype=np.float64,
        )
        return ControllerKernel(_mpc_fused, (s, self._K, self._Kx, par), MPC_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """Per-step intermediates of the last :meth:`step`.

        ``du_V`` applied increment, ``u_unsat_V`` command before clipping, ``saturated``
        (+1 upper, -1 lower, 0 none), ``y_pred_um`` one-step prediction ``ŷ(k+1|k)``,
        ``pred_err_um`` ``y(k) - ŷ(k|k-1)`` (NaN at the first step).
        """
        return {
            "du_V": self._du,
            "u_unsat_V": self._u_unsat,
            "saturated": self._sat,
            "y_pred_um": self._y_pred,
            "pred_err_um": self._pred_err,
        }

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        p = self.params
        return {
            "controller": self.name,
            "a1": self.a1,
            "a2": self.a2,
            "b1": self.b1,
            "b2": self.b2,
            "n_p": p.n_p,
            "rho": float(p.rho),
            "omega": float(p.omega),
            "reference": p.reference,
            "n_form": p.n_form,
            "u_min_V": p.limits.u_min_V,
            "u_max_V": p.limits.u_max_V,
        }


__all__ = ["MPC", "MPCParams", "REFERENCE_MODES", "arx_coefficients", "default_arx_model"]
