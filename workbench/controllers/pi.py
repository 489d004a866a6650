"""Discrete PI control (thesis §3.3-3.4) with conditional-integration anti-windup.

Control law (ERRATA 4: ``K_i`` multiplies the sampling period)

    e(k) = y_d(k) - y(k)
    u(k) = K_p e(k) + K_i T_s Σ_{i=0..k} e(i),

with ``K_p = 0.926`` and ``K_i = 1819`` 1/s (§3.4, Ziegler-Nichols and trial and error) and
``T_s = 0.0005`` s. ``K_i T_s ≈ 0.91``; on the Table 3.1 model (``a2 = -0.01666``) the closed
loop then has spectral radius ≈ 0.973 (stable).

``discretisation="per_sample"`` applies ``K_i`` to the raw sum, ``u = K_p e + K_i Σ e``, the
literal reading of the printed gains. It exists **only** to demonstrate ERRATA 4: that loop has
a closed-loop pole near ``z = -45`` on the Table 3.1 model and diverges. Inside the voltage
limits it cannot track either: with ``anti_windup="none"`` it bangs between the limits; with
conditional integration every integration step would saturate, so the sum freezes and the
loop sticks tens of µm from the reference (tests/test_controllers_pi.py).

Anti-windup: **conditional integration** (clamping). The error is added to the sum only if the
resulting unsaturated command lies inside the limits, or if adding it moves the command back
towards the inside (the integral term's increment has the opposite sign to the violated limit).
``anti_windup="none"`` integrates unconditionally (for comparison).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from workbench.controllers.base import CommandLimits
from workbench.controllers.saturation import saturate, saturate_nb
from workbench.reference.catalogue import thesis_number
from workbench.validation import check_finite_scalar, check_positive

DISCRETISATIONS = ("ts", "per_sample")
ANTI_WINDUP_MODES = ("conditional", "none")

#: Thesis §3.4 gains and the chapter 2-5 sampling period (other_reported_figures.csv).
KP_THESIS = thesis_number("pi_gains_kp")
KI_THESIS_PER_S = thesis_number("pi_gains_ki")
TS_THESIS_S = thesis_number("sampling_period")


@dataclass(frozen=True)
class PIParams:
    """Parameters of the discrete PI controller of §3.4.

    Attributes
    ----------
    kp : float
        Proportional gain ``K_p`` in V/µm (§3.4: 0.926).
    ki : float
        Integral gain ``K_i`` in V/(µm·s) (§3.4: 1819).
    ts_s : float
        Sampling period ``T_s`` in s (§3.4: 0.0005).
    discretisation : {"ts", "per_sample"}
        ``"ts"``: integral term ``K_i T_s Σe`` (ERRATA 4, default). ``"per_sample"``: ``K_i Σe``,
        the literal reading that diverges; for demonstrating ERRATA 4 only.
    anti_windup : {"conditional", "none"}
        Conditional integration at the command limits (default) or none.
    limits : CommandLimits
        Command limits in V relative to the 30 V driver offset (default [-30, 120] V).
    """

    kp: float = KP_THESIS
    ki: float = KI_THESIS_PER_S
    ts_s: float = TS_THESIS_S
    discretisation: str = "ts"
    anti_windup: str = "conditional"
    limits: CommandLimits = field(default_factory=CommandLimits)

    def __post_init__(self) -> None:
        check_finite_scalar(self.kp, "kp")
        check_finite_scalar(self.ki, "ki")
        check_positive(self.ts_s, "ts_s")
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(
                f"discretisation: must be one of {DISCRETISATIONS}, got {self.discretisation!r}"
            )
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise ValueError(
                f"anti_windup: must be one of {ANTI_WINDUP_MODES}, got {self.anti_windup!r}"
            )
        if not isinstance(self.limits, CommandLimits):
            raise ValueError(f"limits: must be a CommandLimits, got {self.limits!r}")

    @property
    def ki_discrete(self) -> float:
        """Gain on the error sum: ``K_i T_s`` ("ts") or ``K_i`` ("per_sample"), in V/µm."""
        return self.ki * self.ts_s if self.discretisation == "ts" else self.ki


#: Diagnostics of :class:`PIController`, in order (the compiled kernel writes them so).
PI_DIAGNOSTICS = ("e_um", "sum_e_um", "u_i_V", "u_unsat_V", "saturated", "integration_held")


@njit(cache=True)
def pi_biased_kernel(s, p, y, yd0, bias, diag, off):  # pragma: no cover - compiled
    """Compiled twin of :meth:`PIController.step_biased` (same operations, same order).

    ``s = [Σe]``, ``p = [K_p, K_i T_s, conditional, u_min_V, u_max_V]``; writes the
    :data:`PI_DIAGNOSTICS` into ``diag[off:off + 6]`` and returns ``u`` (V).
    """
    kp = p[0]
    kis = p[1]
    lo = p[3]
    hi = p[4]
    e = yd0 - y
    s_new = s[0] + e
    u_unsat = bias + kp * e + kis * s_new
    held = 0.0
    if p[2] > 0.5:
        di = kis * e
        if (u_unsat > hi and di > 0.0) or (u_unsat < lo and di < 0.0):
            s_new = s[0]
            u_unsat = bias + kp * e + kis * s_new
            held = 1.0
    s[0] = s_new
    u, sat = saturate_nb(u_unsat, lo, hi)
    if not math.isfinite(u_unsat):
        u = hi if u_unsat > 0 else lo
    diag[off] = e
    diag[off + 1] = s_new
    diag[off + 2] = kis * s_new
    diag[off + 3] = u_unsat
    diag[off + 4] = sat
    diag[off + 5] = held
    return u


@njit(cache=True)
def _pi_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    s, p = state
    return pi_biased_kernel(s, p, y, window[0], 0.0, diag, 0)


class PIController:
    """Discrete PI controller ``u = K_p e + K_i T_s Σe`` (§3.4, ERRATA 4), saturated.

    Parameters
    ----------
    params : PIParams, optional
        Defaults: ``K_p = 0.926``, ``K_i = 1819`` 1/s, ``T_s = 0.0005`` s, conditional
        integration.
    """

    name = "pi"
    preview = 0

    def __init__(self, params: PIParams | None = None) -> None:
        self.params = params if params is not None else PIParams()
        p = self.params
        self._kp = float(p.kp)
        self._kis = float(p.ki_discrete)
        self._cond = p.anti_windup == "conditional"
        self._u_min = p.limits.u_min_V
        self._u_max = p.limits.u_max_V
        self.reset()

    def reset(self) -> None:
        """Zero the error sum."""
        self._sum = 0.0
        self._e = 0.0
        self._u_unsat = 0.0
        self._sat = 0.0
        self._held = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return ``u(k)`` in V from ``y(k)`` (µm) and ``y_d(k) = yd_preview_um[0]`` (µm)."""
        return self.step_biased(y_um, yd_preview_um, k, 0.0)

    def step_biased(self, y_um: float, yd_preview_um: np.ndarray, k: int, bias_V: float) -> float:
        """PI step on top of a feedforward command ``bias_V``: returns ``bias_V + u_PI(k)``.

        The anti-windup and the limits act on the total command, so a feedforward that
        already uses most of the range leaves the integrator only what remains (thesis §6.3,
        future work: feedforward combined with feedback; see
        :mod:`workbench.controllers.ff_feedback`).
        """
        try:
            e = float(yd_preview_um[0]) - float(y_um)
        except (IndexError, TypeError):
            raise ValueError("yd_preview_um: needs at least 1 sample (y_d(k))") from None
        if not math.isfinite(e):
            if not math.isfinite(float(y_um)):
                raise ValueError(f"y_um: must be finite, got {y_um}")
            raise ValueError("yd_preview_um: must be finite")
        kp = self._kp
        kis = self._kis
        s_new = self._sum + e
        u_unsat = bias_V + kp * e + kis * s_new
        held = 0.0
        if self._cond:
            di = kis * e  # change of the integral term if we integrate
            if (u_unsat > self._u_max and di > 0.0) or (u_unsat < self._u_min and di < 0.0):
                s_new = self._sum
                u_unsat = bias_V + kp * e + kis * s_new
                held = 1.0
        self._sum = s_new
        u = u_unsat
        u, sat = saturate(u, self._u_min, self._u_max)
        if not math.isfinite(u_unsat):
            # The per-sample reading can overflow the sum with anti_windup="none".
            u = self._u_max if u_unsat > 0 else self._u_min
        self._e = e
        self._u_unsat = u_unsat
        self._sat = sat
        self._held = held
        return u

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(s, p)`` of :func:`pi_biased_kernel` for the current state."""
        p = np.array([self._kp, self._kis, 1.0 if self._cond else 0.0, self._u_min, self._u_max])
        return np.array([self._sum]), p

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.fused_loop import ControllerKernel

        return ControllerKernel(_pi_fused, self.kernel_arrays(), PI_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """``e_um`` error, ``sum_e_um`` error sum, ``u_i_V`` integral term, ``u_unsat_V``,
        ``saturated`` (+1/-1/0) and ``integration_held`` (1 when anti-windup held the sum)."""
        return {
            "e_um": self._e,
            "sum_e_um": self._sum,
            "u_i_V": self._kis * self._sum,
            "u_unsat_V": self._u_unsat,
            "saturated": self._sat,
            "integration_held": self._held,
        }

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        p = self.params
        return {
            "controller": self.name,
            "kp": float(p.kp),
            "ki": float(p.ki),
            "ts_s": float(p.ts_s),
            "discretisation": p.discretisation,
            "anti_windup": p.anti_windup,
            "u_min_V": p.limits.u_min_V,
            "u_max_V": p.limits.u_max_V,
        }


__all__ = ["PIController", "PIParams", "DISCRETISATIONS", "ANTI_WINDUP_MODES"]
