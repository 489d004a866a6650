"""Inverse-PI feedforward combined with PI feedback: the thesis's first future-work item.

§2.5 and §6.3: "To improve the performance of PEAs, a combination of feedback control and
feedforward compensation is desired" (Fig. 1.8, inverse feedforward based feedback control).
This controller adds the thesis's two simplest pieces:

    u(k) = u_ff(k) + K_p e(k) + K_i T_s Σ e(i),      u_ff(k) = PI⁻¹[y_d](k)   (Eq. 2.1)

The feedforward linearises the hysteresis (Eqs. 2.1–2.4 on a PI model, by default the one
identified on the rig), and the PI loop (§3.4 gains, ERRATA 4) removes what the inverse gets
wrong: model mismatch, creep and drift. Anti-windup acts on the total command
(:meth:`workbench.controllers.pi.PIController.step_biased`).

Feedback gains on a hysteretic plant (:func:`sector_gain_scale`)
-----------------------------------------------------------------
The PI's correction is added to the command *after* the inverse, so the loop sees the
stack's raw incremental gain dy/du, and a PI model says how far that varies (Eq. 1.10 with
the play operator F_r[u] = max(u − r, min(u + r, w))): right after a reversal only ``A`` (and
any r = 0 operator) moves, ``g_small = A + Σ_{r_i = 0} μ_i``; once the command has travelled
2 r_i, operator i moves too, up to ``g_max = A + max_j Σ_{i ≤ j} μ_i`` on a long branch (for
the asymmetric model, ``A`` is P'(u), taken at its smallest and largest on the command range).
The §3.4 gains were tuned by Ziegler-Nichols at the small-signal gain (the derived rig's K_u
of issue 10 is the ultimate gain of a 0.1 µm step). A loop that meets a large motion (a jump
of the reference, the feedforward's first command) sees up to ``g_max / g_small`` times more
gain: on the derived rig ``hw/pft1110-sim.toml`` that is ~2.8, the PI's gain at the Nyquist
frequency (K_p + K_i T_s / 2 = 1.38 V/µm) is then above the large-signal ultimate gain
(~0.73 V/µm), and the loop has a second, large-amplitude equilibrium: a self-sustained
±40 µm oscillation at half the sampling rate that a 5 V kick starts (tests/
test_controllers_ff_feedback.py). The variants' default, ``feedback_gains = "sector"``
(:data:`FEEDBACK_GAIN_RULES`), keeps the Z-N margin at the largest incremental gain instead:
K_p and K_i are the §3.4 gains times ``g_small / g_max`` of the model the feedforward
inverts (the ratio comes from the identified model, never from a tracking result);
``"thesis"`` keeps the §3.4 gains.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.controllers.base import CommandLimits
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.pi import PIController, PIParams

#: ``feedback_gains`` of the feedforward + PI variants (module docstring).
FEEDBACK_GAIN_RULES = ("sector", "thesis")


def incremental_gain_range(model: Any, u_range_V: tuple[float, float]) -> tuple[float, float]:
    """``(g_small, g_max)`` in µm/V: the smallest and largest incremental gain dy/du of a PI
    model (module docstring), P'(u) of an asymmetric model taken on ``u_range_V``."""
    from workbench.hysteresis.asymmetric import AsymmetricPIModel
    from workbench.hysteresis.pi_model import PIModel

    if isinstance(model, PIModel):
        lin_lo = lin_hi = float(model.A)
    elif isinstance(model, AsymmetricPIModel):
        u = np.linspace(float(u_range_V[0]), float(u_range_V[1]), 2001)
        dp = sum((j + 1) * c * u**j for j, c in enumerate(model.poly))
        lin_lo, lin_hi = float(np.min(dp)), float(np.max(dp))
    else:
        raise ValueError(
            f"model: must be a PIModel or AsymmetricPIModel, got {type(model).__name__}"
        )
    r = np.asarray(model.thresholds, dtype=np.float64)
    mu = np.asarray(model.weights, dtype=np.float64)
    order = np.argsort(r, kind="stable")
    g_small = lin_lo + float(np.sum(mu[r == 0.0]))
    g_max = lin_hi + max(0.0, float(np.max(np.cumsum(mu[order])))) if mu.size else lin_hi
    if not (g_small > 0.0 and g_max >= g_small):
        raise ValueError(
            f"model: incremental gains {g_small:.4g}..{g_max:.4g} um/V are not a positive range"
        )
    return g_small, g_max


def sector_gain_scale(model: Any, u_range_V: tuple[float, float]) -> float:
    """``g_small / g_max`` of :func:`incremental_gain_range` (≤ 1; module docstring)."""
    g_small, g_max = incremental_gain_range(model, u_range_V)
    return g_small / g_max


def feedback_pi_params(
    rule: str,
    model: Any,
    u_range_V: tuple[float, float] | None,
    options: dict,
    limits: CommandLimits,
) -> PIParams:
    """The PI of a feedforward + PI variant under ``feedback_gains = rule``.

    ``options`` are the PI's own (``kp``, ``ki``, ...); given ``kp`` or ``ki`` are used as
    they are. Otherwise ``"sector"`` scales the §3.4 gains by :func:`sector_gain_scale` of
    ``model`` (the PI model the feedforward inverts) on ``u_range_V`` (default ``limits``);
    ``"thesis"`` keeps them.
    """
    if rule not in FEEDBACK_GAIN_RULES:
        raise ValueError(f"feedback_gains: must be one of {FEEDBACK_GAIN_RULES}, got {rule!r}")
    opts = {"limits": limits} | dict(options)
    if rule == "sector" and "kp" not in opts and "ki" not in opts:
        scale = sector_gain_scale(model, u_range_V or (limits.u_min_V, limits.u_max_V))
        base = PIParams()
        opts |= {"kp": base.kp * scale, "ki": base.ki * scale}
    return PIParams(**opts)


class FeedforwardFeedbackComposite:
    """What every feedforward + feedback composite shares: its parts ``_ff`` and ``_fb``,
    the last feedforward command ``_u_ff``, ``reset``, ``diagnostics`` and ``describe``."""

    name = "composite"
    _ff: Any
    _fb: Any
    _u_ff: float = 0.0

    def reset(self) -> None:
        """Reset both parts."""
        self._ff.reset()
        self._fb.reset()
        self._u_ff = 0.0

    @property
    def diagnostics(self) -> dict[str, float]:
        """``u_ff_V`` (feedforward part) and the feedback's diagnostics."""
        return {"u_ff_V": self._u_ff} | dict(self._fb.diagnostics)

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        return {
            "controller": self.name,
            "feedforward": self._ff.describe(),
            "feedback": self._fb.describe(),
        }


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


class FeedforwardFeedback(FeedforwardFeedbackComposite):
    """``reset`` / ``step`` / ``diagnostics`` controller: inverse-PI feedforward + PI feedback."""

    name = "feedforward_pi"

    def __init__(self, params: FeedforwardFeedbackParams | None = None) -> None:
        self.params = params if params is not None else FeedforwardFeedbackParams()
        self._ff = FeedforwardInversePI(_wide(self.params.feedforward, self.params.feedback.limits))
        self._fb = PIController(self.params.feedback)
        self.preview = max(int(self._ff.preview), int(self._fb.preview))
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
