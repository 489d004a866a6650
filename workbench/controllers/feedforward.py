"""Open-loop feedforward by the inverse Prandtl-Ishlinskii model (thesis §2.3, Eq. 2.1).

    u(k) = Â y_d(k) + Σ_{i=1..N} μ̂(r̂_i) F_{r̂_i}[y_d](k)                      (2.1)

The inverse model ``(r̂, μ̂, Â)`` is itself a PI model (play operators on the reference), so
the command is produced by :class:`workbench.hysteresis.pi_model.PIStepper` running on the
inverse parameters. Two sources for the inverse (ERRATA 1):

- ``table="computed"`` (default): Eqs. (2.2)-(2.4) applied to a forward :class:`PIModel`
  (default Table 2.1, or an identified one) by :func:`workbench.hysteresis.inverse.inverse_pi`.
  Composed with the forward model this is the identity to rounding error.
- ``table="printed"``: the thesis's Table 2.2 as printed, with the weight sign a setting
  (default negative, ERRATA 1), from
  :func:`workbench.hysteresis.inverse.thesis_table_2_2_as_printed`. It does not follow from
  Table 2.1 by (2.2)-(2.4); on the Table 2.1 model it misses by about 10-15 % at 1 Hz.

The controller ignores the measured ``y`` for control (open loop) but reports the tracking
error in :attr:`FeedforwardInversePI.diagnostics`.

Beyond the thesis (§6.3 future work): ``model`` may also be an
:class:`workbench.hysteresis.asymmetric.AsymmetricPIModel` (polynomial-input PI model). Its
inverse has no closed form; each sample is solved numerically (bisection on
``u_range_V``, :class:`~workbench.hysteresis.asymmetric.AsymmetricPIInverseStepper`).

Timing (``target``): Eq. (2.1) maps ``y_d(k)`` to ``u(k)`` (``target="current"``, default,
``preview = 0``). On a rig whose ``step(u(k))`` returns ``y(k+1)`` this lags the reference by
one sample (≈ 2π f T_s of the amplitude: 0.3 % at 1 Hz, 9 % at 30 Hz).
``target="next"`` (``preview = 1``) feeds ``y_d(k+1)`` instead, which removes that lag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from workbench.controllers.base import CommandLimits
from workbench.controllers.pi import pi_biased_kernel
from workbench.controllers.saturation import saturate, saturate_nb
from workbench.hysteresis.asymmetric import inverse_step_kernel
from workbench.hysteresis.pi_model import pi_step_kernel
from workbench.validation import as_1d_finite

TABLE_SOURCES = ("computed", "printed")
TARGETS = ("current", "next")


@dataclass(frozen=True)
class FeedforwardParams:
    """Parameters of the inverse-PI feedforward of §2.3.

    Attributes
    ----------
    model : PIModel, AsymmetricPIModel or None
        Forward PI model (Eq. 1.10) to invert by Eqs. (2.2)-(2.4). ``None`` means Table 2.1.
        An :class:`~workbench.hysteresis.asymmetric.AsymmetricPIModel` is inverted
        numerically instead (beyond the thesis).
        Must be ``None`` when ``table="printed"`` (Table 2.2 belongs to Table 2.1).
    table : {"computed", "printed"}
        Source of the inverse table (ERRATA 1); see the module docstring.
    printed_sign : {-1, 1}
        Sign of the printed Table 2.2 weights when ``table="printed"`` (ERRATA 1: the thesis
        must have used them negative; default -1).
    target : {"current", "next"}
        Feed ``y_d(k)`` (Eq. 2.1 literally) or ``y_d(k+1)`` to the inverse.
    limits : CommandLimits
        Command limits in V relative to the 30 V driver offset (default [-30, 120] V).
    u_range_V : tuple or None
        Asymmetric model only: the command range the numerical inverse searches, V (default
        the limits). Keep it where the model was identified and is increasing.
    """

    model: Any = None
    table: str = "computed"
    printed_sign: int = -1
    target: str = "current"
    limits: CommandLimits = field(default_factory=CommandLimits)
    u_range_V: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.table not in TABLE_SOURCES:
            raise ValueError(f"table: must be one of {TABLE_SOURCES}, got {self.table!r}")
        if self.printed_sign not in (-1, 1) or isinstance(self.printed_sign, bool):
            raise ValueError(f"printed_sign: must be -1 or 1, got {self.printed_sign!r}")
        if self.target not in TARGETS:
            raise ValueError(f"target: must be one of {TARGETS}, got {self.target!r}")
        if not isinstance(self.limits, CommandLimits):
            raise ValueError(f"limits: must be a CommandLimits, got {self.limits!r}")
        from workbench.hysteresis.asymmetric import AsymmetricPIModel
        from workbench.hysteresis.pi_model import PIModel

        if isinstance(self.model, AsymmetricPIModel):
            if self.table != "computed":
                raise ValueError("table: an asymmetric model's inverse is always computed")
            return
        if self.table == "printed":
            if self.model is not None:
                raise ValueError(
                    "model: the printed Table 2.2 is the thesis's inverse of Table 2.1; "
                    "pass model=None with table='printed'"
                )
        elif self.model is None:
            object.__setattr__(self, "model", PIModel.table_2_1())
        elif not isinstance(self.model, PIModel):
            raise ValueError(f"model: must be a PIModel, got {type(self.model).__name__}")

    @property
    def asymmetric(self) -> bool:
        """True when ``model`` is an asymmetric PI model (numerical inverse)."""
        from workbench.hysteresis.asymmetric import AsymmetricPIModel

        return isinstance(self.model, AsymmetricPIModel)

    def inverse_stepper(self) -> Any:
        """A per-sample ``reset``/``step(yd) -> u`` object for the inverse."""
        if self.asymmetric:
            from workbench.hysteresis.asymmetric import AsymmetricPIInverseStepper

            rng = self.u_range_V or (self.limits.u_min_V, self.limits.u_max_V)
            return AsymmetricPIInverseStepper(self.model, rng)
        from workbench.hysteresis.pi_model import PIStepper

        return PIStepper(self.inverse_model())

    def inverse_model(self) -> Any:
        """The inverse PI model ``(r̂, μ̂, Â)`` used by Eq. (2.1), as a :class:`PIModel`."""
        from workbench.hysteresis.inverse import inverse_pi, thesis_table_2_2_as_printed

        if self.asymmetric:
            raise ValueError("model: an asymmetric PI model has no closed-form inverse table")
        if self.table == "printed":
            return thesis_table_2_2_as_printed(sign=self.printed_sign)
        return inverse_pi(self.model)


#: Diagnostics of :class:`FeedforwardInversePI`, in order.
FF_DIAGNOSTICS = ("u_unsat_V", "saturated", "e_um")

# Compiled twins of the two inverse steppers. ``fp = [A_hat, target index, u_range lo,
# u_range hi, tolerance, u_min_V, u_max_V]``; ``w`` the inverse's play states.


@njit(cache=True)
def _inverse_pi_u(w, r, mu, c, fp, window):  # pragma: no cover - compiled
    """Eq. (2.1): the inverse PI model (``c`` unused), :class:`PIStepper` on the inverse."""
    return pi_step_kernel(window[int(fp[1])], r, mu, fp[0], w)


@njit(cache=True)
def _inverse_asym_u(w, r, mu, c, fp, window):  # pragma: no cover - compiled
    """The asymmetric model's bisection inverse (:class:`AsymmetricPIInverseStepper`)."""
    return inverse_step_kernel(window[int(fp[1])], r, mu, c, w, fp[2], fp[3], fp[4])


@njit(cache=True)
def _ff_out(u, y, window, fp, diag):  # pragma: no cover - compiled
    diag[0] = u
    u, sat = saturate_nb(u, fp[5], fp[6])
    diag[1] = sat
    diag[2] = window[0] - y
    return u


@njit(cache=True)
def _ff_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    w, r, mu, c, fp = state
    return _ff_out(_inverse_pi_u(w, r, mu, c, fp, window), y, window, fp, diag)


@njit(cache=True)
def _ff_asym_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    w, r, mu, c, fp = state
    return _ff_out(_inverse_asym_u(w, r, mu, c, fp, window), y, window, fp, diag)


@njit(cache=True)
def _ff_pi_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    """Feedforward + PI (:class:`~workbench.controllers.ff_feedback.FeedforwardFeedback`)."""
    w, r, mu, c, fp, s, pp = state
    u_ff, _ = saturate_nb(_inverse_pi_u(w, r, mu, c, fp, window), fp[5], fp[6])
    diag[0] = u_ff
    return pi_biased_kernel(s, pp, y, window[0], u_ff, diag, 1)


@njit(cache=True)
def _ff_asym_pi_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    w, r, mu, c, fp, s, pp = state
    u_ff, _ = saturate_nb(_inverse_asym_u(w, r, mu, c, fp, window), fp[5], fp[6])
    diag[0] = u_ff
    return pi_biased_kernel(s, pp, y, window[0], u_ff, diag, 1)


class FeedforwardInversePI:
    """Inverse-PI feedforward controller, Eq. (2.1), saturated to the command limits.

    Parameters
    ----------
    params : FeedforwardParams, optional
        Default: computed inverse of Table 2.1, ``target="current"``.
    """

    name = "feedforward"

    def __init__(self, params: FeedforwardParams | None = None) -> None:
        self.params = params if params is not None else FeedforwardParams()
        p = self.params
        self.inverse = None if p.asymmetric else p.inverse_model()
        self._stepper = p.inverse_stepper()
        self._idx = 1 if p.target == "next" else 0
        self.preview = self._idx
        self._u_min = p.limits.u_min_V
        self._u_max = p.limits.u_max_V
        self.reset()

    def reset(self) -> None:
        """Return the inverse operators to the zero (demagnetised) state."""
        self._stepper.reset()
        self._u_unsat = 0.0
        self._sat = 0.0
        self._e = math.nan

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return ``u(k)`` in V from the reference (µm); ``y_um`` is only reported."""
        try:
            yd = float(yd_preview_um[self._idx])
        except (IndexError, TypeError):
            raise ValueError(
                f"yd_preview_um: needs {self._idx + 1} samples (preview={self.preview})"
            ) from None
        if not math.isfinite(yd):
            raise ValueError("yd_preview_um: must be finite")
        u = self._stepper.step(yd)
        self._u_unsat = u
        self._e = float(yd_preview_um[0]) - float(y_um)
        u, sat = saturate(u, self._u_min, self._u_max)
        self._sat = sat
        return u

    def kernel_state(self) -> tuple:
        """``(w, r, mu, c, fp)`` of the compiled inverse for the current state (``w`` is the
        stepper's own play-state array)."""
        p = self.params
        st = self._stepper
        if p.asymmetric:
            m = st.model
            lo, hi = st.u_range_V
            arrays = (st._w, m.thresholds, m.weights, np.asarray(m.poly, dtype=np.float64))
            a_hat = 0.0
        else:
            arrays = (st._w, st._r, st._mu, np.zeros(1))
            lo, hi, a_hat = 0.0, 0.0, st._a
        from workbench.hysteresis.asymmetric import INVERSE_TOL_V

        fp = np.array([a_hat, self._idx, lo, hi, INVERSE_TOL_V, self._u_min, self._u_max])
        return tuple(np.asarray(a, dtype=np.float64) for a in arrays) + (fp,)

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.fused_loop import ControllerKernel

        step = _ff_asym_fused if self.params.asymmetric else _ff_fused
        return ControllerKernel(step, self.kernel_state(), FF_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """``u_unsat_V`` inverse-model output, ``saturated`` (+1/-1/0), ``e_um`` measured
        tracking error ``y_d(k) - y(k)`` (not used for control)."""
        return {"u_unsat_V": self._u_unsat, "saturated": self._sat, "e_um": self._e}

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata (inverse table included)."""
        p = self.params
        if p.asymmetric:
            m = p.model
            return {
                "controller": self.name,
                "model": "asymmetric PI (numerical inverse)",
                "target": p.target,
                "poly": [float(v) for v in m.poly],
                "r": [float(v) for v in m.thresholds],
                "mu": [float(v) for v in m.weights],
                "u_range_V": list(p.u_range_V or (p.limits.u_min_V, p.limits.u_max_V)),
            }
        return {
            "controller": self.name,
            "table": p.table,
            "printed_sign": p.printed_sign if p.table == "printed" else None,
            "target": p.target,
            "A_hat": float(self.inverse.A),
            "r_hat": [float(v) for v in self.inverse.thresholds],
            "mu_hat": [float(v) for v in self.inverse.weights],
            "u_min_V": p.limits.u_min_V,
            "u_max_V": p.limits.u_max_V,
        }


def feedforward_command(yd_um: ArrayLike, params: FeedforwardParams | None = None) -> np.ndarray:
    """Whole-sequence form of Eq. (2.1): the saturated command for a reference sequence.

    Equals the per-step :class:`FeedforwardInversePI` with ``target="current"`` exactly
    (same kernel operations, from the zero state). With ``target="next"`` the reference is
    shifted one sample ahead (the last value repeated), as the trial loop pads the preview.

    Parameters
    ----------
    yd_um : array_like, shape (n,)
        Reference ``y_d(k)`` in µm.
    params : FeedforwardParams, optional

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``u(k)`` in V relative to the driver offset.
    """
    from workbench.hysteresis.pi_model import pi_output

    p = params if params is not None else FeedforwardParams()
    yd = as_1d_finite(yd_um, "yd_um")
    if p.target == "next":
        yd = np.concatenate((yd[1:], yd[-1:]))
    if p.asymmetric:
        from workbench.hysteresis.asymmetric import asym_pi_inverse

        rng = p.u_range_V or (p.limits.u_min_V, p.limits.u_max_V)
        return np.clip(asym_pi_inverse(p.model, yd, rng), p.limits.u_min_V, p.limits.u_max_V)
    u = pi_output(p.inverse_model(), yd)
    return np.clip(u, p.limits.u_min_V, p.limits.u_max_V)


__all__ = ["FeedforwardInversePI", "FeedforwardParams", "feedforward_command", "TABLE_SOURCES"]
