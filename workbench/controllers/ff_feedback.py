"""Inverse-PI feedforward combined with PI feedback: the thesis's first future-work item.

§2.5 and §6.3: "To improve the performance of PEAs, a combination of feedback control and
feedforward compensation is desired" (Fig. 1.8, inverse feedforward based feedback control).
This controller adds the thesis's two simplest pieces:

    u(k) = u_ff(k) + K_p e(k) + K_i T_s Σ e(i),      u_ff(k) = PI⁻¹[y_d](k)   (Eq. 2.1)

The feedforward linearises the hysteresis (Eqs. 2.1–2.4 on a PI model, by default the one
identified on the rig), and the PI loop (§3.4 gains, ERRATA 4) removes what the inverse gets
wrong: model mismatch, creep and drift. Anti-windup acts on the total command
(:meth:`workbench.controllers.pi.PIController.step_biased`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.controllers.base import CommandLimits
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.pi import PIController, PIParams


@dataclass(frozen=True)
class FeedforwardFeedbackParams:
    """Parameters: the feedforward's (:class:`FeedforwardParams`) and the PI's (:class:`PIParams`).

    The total command is limited by ``feedback.limits`` (default [−30, 120] V relative to the
    30 V offset), with anti-windup on the total; the feedforward's own clipping is disabled.
    ``feedforward.limits`` must therefore be left at its default or equal ``feedback.limits``
    (anything else raises ``ValueError``, rather than being silently ignored). For an
    asymmetric PI model without ``feedforward.u_range_V``, the numerical inverse searches
    ``feedback.limits``.
    """

    feedforward: FeedforwardParams = field(default_factory=FeedforwardParams)
    feedback: PIParams = field(default_factory=PIParams)

    def __post_init__(self) -> None:
        if not isinstance(self.feedforward, FeedforwardParams):
            raise ValueError("feedforward: must be a FeedforwardParams")
        if not isinstance(self.feedback, PIParams):
            raise ValueError("feedback: must be a PIParams")
        ff, fb = self.feedforward.limits, self.feedback.limits
        if ff != CommandLimits() and ff != fb:
            raise ValueError(
                f"feedforward: limits [{ff.u_min_V}, {ff.u_max_V}] V differ from the feedback's "
                f"[{fb.u_min_V}, {fb.u_max_V}] V; the total command is limited by "
                "feedback.limits, so give the same limits to both (or leave the feedforward's "
                "at the default)"
            )


def _wide(p: FeedforwardParams, limits: CommandLimits) -> FeedforwardParams:
    """The feedforward without its own limits (the sum is limited to ``limits`` instead).

    An asymmetric model's numerical inverse keeps searching ``u_range_V``, by default
    ``limits`` (not the widened ones, where the model is not invertible).
    """
    from dataclasses import replace

    u_range = p.u_range_V
    if u_range is None and p.asymmetric:
        u_range = (limits.u_min_V, limits.u_max_V)
    return replace(p, limits=CommandLimits(-1e12, 1e12), u_range_V=u_range)


class FeedforwardFeedback:
    """``reset`` / ``step`` / ``diagnostics`` controller: inverse-PI feedforward + PI feedback."""

    name = "feedforward_pi"

    def __init__(self, params: FeedforwardFeedbackParams | None = None) -> None:
        self.params = params if params is not None else FeedforwardFeedbackParams()
        self._ff = FeedforwardInversePI(_wide(self.params.feedforward, self.params.feedback.limits))
        self._fb = PIController(self.params.feedback)
        self.preview = max(int(self._ff.preview), int(self._fb.preview))
        self._u_ff = 0.0

    def reset(self) -> None:
        """Reset both parts."""
        self._ff.reset()
        self._fb.reset()
        self._u_ff = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return ``u(k) = u_ff(k) + u_PI(k)`` in V, limited with anti-windup on the total."""
        self._u_ff = float(self._ff.step(y_um, yd_preview_um, k))
        return self._fb.step_biased(y_um, yd_preview_um, k, self._u_ff)

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.controllers.feedforward import _ff_asym_pi_fused, _ff_pi_fused
        from workbench.controllers.pi import PI_DIAGNOSTICS
        from workbench.fused_loop import ControllerKernel

        step = _ff_asym_pi_fused if self._ff.params.asymmetric else _ff_pi_fused
        state = self._ff.kernel_state() + self._fb.kernel_arrays()
        return ControllerKernel(step, state, ("u_ff_V",) + PI_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """``u_ff_V`` (feedforward part) and the PI's diagnostics."""
        return {"u_ff_V": self._u_ff} | self._fb.diagnostics

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        return {
            "controller": self.name,
            "feedforward": self._ff.describe(),
            "feedback": self._fb.describe(),
        }
