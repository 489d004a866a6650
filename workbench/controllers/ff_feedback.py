"""Inverse-PI feedforward combined with PI feedback: the thesis's first future-work item.

§2.5 and §6.3: "To improve the performance of PEAs, a combination of feedback control and
feedforward compensation is desired" (Fig. 1.8, inverse feedforward based feedback control).
This controller adds the thesis's two simplest pieces:

    u(k) = u_ff(k) + K_p e(k) + K_i T_s Σ e(i),      u_ff(k) = PI⁻¹[y_d](k)   (Eq. 2.1)

The feedforward linearises the hysteresis (Eqs. 2.1–2.4 on a PI model, by default the one
identified on the rig), and the PI loop (§3.4 gains, ERRATA 4) removes what the inverse gets
wrong: model mismatch, creep and drift. Anti-windup acts on the total command
(:meth:`workbench.controllers.pi.PIController.step_biased`).

Feedback gains on a hysteretic plant (:func:`feedback_pi_params`)
------------------------------------------------------------------
The PI's correction is added to the command *after* the inverse, so the loop sees the
stack's raw incremental gain dy/du, and a PI model says how far that varies (Eq. 1.10 with
the play operator F_r[u] = max(u − r, min(u + r, w))): right after a reversal only ``A`` (and
any r = 0 operator) moves, ``g_small = A + Σ_{r_i = 0} μ_i``; once the command has travelled
2 r_i, operator i moves too, up to ``g_max = A + max_j Σ_{i ≤ j} μ_i`` on a long branch (for
the asymmetric model, ``A`` is P'(u), taken at its smallest and largest on the command range;
:func:`incremental_gain_range`). A linear loop margin computed at the small-signal gain
therefore says nothing about a large motion (a jump of the reference, the feedforward's first
command), where the gain is up to ``g_max / g_small`` times larger.

On the derived rig ``hw/pft1110-sim.toml`` (τ = 0.013 ms) this is the y_d4 bug of issue 13:
with the identified lag (``lag_model``) and PI model, the §3.4 PI's gain margin
(:func:`gain_margin`) is above 1 at ``g_small`` but below 1 at ``g_max``: the phase crosses
−180° at half the sampling rate, and the loop has a second, large-amplitude equilibrium, a
self-sustained oscillation of tens of µm at 1 kHz that a 5 V kick starts (all three
asserted by tests/test_controllers_ff_feedback.py). On the slow rig (τ = 11.9 ms) the lag
filters that frequency and the margin of a stand-in slow lag is above 20 (tested).

The variants' default rule, ``feedback_gains = "gain_margin"`` (:data:`FEEDBACK_GAIN_RULES`),
keeps the §3.4 gains where the loop has a gain margin of at least
:data:`REQUIRED_GAIN_MARGIN` = 2 (6 dB, the usual minimum, e.g. Skogestad & Postlethwaite,
*Multivariable Feedback Control*, 2nd ed., §2.4.3; also the margin the §3.4 gains have at the
small-signal gain of the derived rig) at the *largest* incremental gain, and otherwise scales
K_p and K_i together (so K_i/K_p, the Z-N integral time, is kept) until it has exactly that
margin. Everything comes from the identified models, never from a tracking result.
``"thesis"`` keeps the §3.4 gains.

``"max_integral"`` (:func:`max_integral_pi`) drops the Z-N ratio and designs the PI for the
identified loop: the largest integral gain K_i (the low-frequency disturbance rejection, a
load disturbance's integrated error is 1/K_i) subject to a maximum sensitivity
``max |1/(1 + L)| <= M_s`` (MIGO: Åström, Panagopoulos & Hägglund, "Design of PI controllers
based on non-convex optimization", *Automatica* 34 (1998) 585-601; Åström & Hägglund,
*Advanced PID Control*, 2006, §6.8). M_s bounds both margins, GM >= M_s / (M_s - 1) and
PM >= 2 arcsin(1 / (2 M_s)). The default :data:`MAX_SENSITIVITY` = 1.7 was chosen on the
slow rig from the three values 1.4, 1.7 and 2.0 of the range those authors recommend
(1.2-2): the lowest largest max steady-state error of ``zpetc_inv_pi`` over the four
references there (2.01, 1.44 and 1.50 %; ``python benchmarks/bench_learning.py --ms-sweep
--rigs hw/pft1110-slow.toml``); the default rig validates it unchanged. (Disclosure: before
this rule existed, a few integral-only gains were tried on the default rig to see how much
feedback could help there; the rule and M_s were then fixed on the slow rig as stated, and
each of the three M_s values meets the single-trial target on the default rig.) On a loop that is
nearly a one-sample delay (the derived rig, lag pole 0.03) the design is an integrator,
K_p = 0, K_i T_s = 2 − 2/M_s: the deadbeat u(k) = u(k-1) + e(k) would be M_s = 2.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from workbench.controllers.base import CommandLimits
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.pi import PIController, PIParams
from workbench.validation import check_positive

#: ``feedback_gains`` of the feedforward + PI variants (module docstring).
FEEDBACK_GAIN_RULES = ("gain_margin", "thesis", "max_integral")
#: Gain margin the "gain_margin" rule keeps at the largest incremental gain (6 dB).
REQUIRED_GAIN_MARGIN = 2.0
#: Maximum sensitivity of the "max_integral" rule (module docstring: chosen on the slow rig).
MAX_SENSITIVITY = 1.7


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


def gain_margin(pi: PIParams, dynamics: Any, gain_um_per_V: float, n: int = 8192) -> float:
    """Gain margin of the PI loop ``L = C(z) · g · G(z) / G(1)`` (``inf`` if it never crosses).

    ``C(z) = K_p + K_i T_s / (1 − z⁻¹)`` (the PI of :class:`PIParams`, its sum including e(k)),
    ``G`` the linear dynamics (an :class:`~workbench.ident.arx.ARXModel`, Eq. 3.1, delay
    included) at unit DC gain and ``g = gain_um_per_V``. The margin is ``1 / |L|`` at the
    frequencies where L crosses the negative real axis, the smallest of them, on ``n``
    frequencies up to half the sampling rate (a crossing between two is interpolated).
    """
    g = check_positive(gain_um_per_V, "gain_um_per_V")
    zi = np.exp(-1j * np.linspace(np.pi / n, np.pi, n))
    loop = (pi.kp + pi.ki_discrete / (1.0 - zi)) * _loop_response(dynamics, g, n)
    im, re = loop.imag, loop.real
    margins = [1.0 / abs(re[-1])] if re[-1] < 0.0 and abs(im[-1]) < 1e-9 * abs(re[-1]) else []
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        f = im[i] / (im[i] - im[i + 1])
        x = re[i] + f * (re[i + 1] - re[i])
        if x < 0.0:
            margins.append(-1.0 / x)
    return min(margins) if margins else math.inf


def _loop_response(dynamics: Any, gain: float, n: int) -> np.ndarray:
    """``g · G(z) / G(1)`` on ``n`` frequencies in (0, π] rad/sample (delay included)."""
    w = np.linspace(np.pi / n, np.pi, n)
    zi = np.exp(-1j * w)
    a = np.concatenate([[1.0], np.asarray(dynamics.a, dtype=np.float64)])
    b = np.asarray(dynamics.b, dtype=np.float64)
    big_g = np.polyval(b[::-1], zi) * zi ** int(dynamics.nk) / np.polyval(a[::-1], zi)
    return gain * big_g / float(dynamics.dc_gain)


@functools.lru_cache(maxsize=64)
def max_integral_pi(
    dynamics: Any, gain: float = 1.0, ms_max: float = MAX_SENSITIVITY, n: int = 1024
) -> tuple[float, float]:
    """``(K_p, K_i T_s)`` of the PI ``C(z) = K_p + K_i T_s / (1 − z⁻¹)`` with the largest
    ``K_i T_s`` such that ``max |1 / (1 + C · g · G/G(1))| <= ms_max`` (MIGO, module
    docstring) on ``n`` frequencies up to half the sampling rate.

    With ``c = 1 + K_p g G`` and ``h = g G / (1 − z⁻¹)`` the constraint at one frequency,
    ``|c + k h| >= 1 / ms_max``, fails for ``k`` between the two roots of
    ``|h|² k² + 2 Re(c h̄) k + |c|² − ms_max⁻² = 0``; so for each K_p the largest feasible
    ``k = K_i T_s`` growing from 0 is the smallest positive lower root over frequency
    (closed form, every frequency at once). K_p runs over 201 points from 0 to the
    proportional-only limit; the pair with the largest ``K_i T_s`` is returned. Along that
    path (K_p, then K_i T_s, grown from 0) ``|1 + L| >= 1/M_s`` holds throughout, so the
    Nyquist curve never crosses −1 and the loop stays stable: a sensitivity bound alone
    also admits loops that encircle −1 (tests/test_controllers_ff_feedback.py). Cached by
    its (hashable) arguments: the trials build one controller per reference on one lag.
    """
    g = check_positive(gain, "gain")
    ms_max = float(ms_max)
    if not (math.isfinite(ms_max) and ms_max > 1.0):
        raise ValueError(f"ms_max: must be a finite number > 1, got {ms_max}")
    r2 = ms_max**-2
    big_g = _loop_response(dynamics, g, n)
    h = big_g / (1.0 - np.exp(-1j * np.linspace(np.pi / n, np.pi, n)))
    # proportional-only limit: |1 + K_p G| >= 1/ms_max fails first at the lower root in K_p
    kp_limit = float(np.min(_lower_roots(np.ones(n, dtype=complex), big_g, r2)))
    if not math.isfinite(kp_limit):
        kp_limit = 1e6
    kp = np.linspace(0.0, kp_limit, 201)[:-1]
    c = 1.0 + kp[:, None] * big_g[None, :]
    kis = np.min(_lower_roots(c, np.broadcast_to(h, c.shape), r2), axis=1)
    feasible = np.all(np.abs(c) ** 2 >= r2, axis=1) & np.isfinite(kis) & (kis > 0.0)
    if not feasible.any():
        raise ValueError(f"dynamics: no PI reaches a maximum sensitivity of {ms_max}")
    best = int(np.argmax(np.where(feasible, kis, -np.inf)))
    return float(kp[best]), float(kis[best])


def _lower_roots(c: np.ndarray, h: np.ndarray, r2: float) -> np.ndarray:
    """Per frequency, the smallest ``k > 0`` at which ``|c + k h|² = r2`` (``inf`` if none):
    where the sensitivity constraint starts to fail as ``k`` grows from 0."""
    qa = np.abs(h) ** 2
    qb = 2.0 * np.real(c * np.conj(h))
    qc = np.abs(c) ** 2 - r2
    disc = qb**2 - 4.0 * qa * qc
    with np.errstate(invalid="ignore", divide="ignore"):
        root = (-qb - np.sqrt(disc)) / (2.0 * qa)
    return np.where((disc > 0.0) & (root > 0.0), root, np.inf)


def feedback_pi_params(
    rule: str,
    hysteresis: Any,
    dynamics: Any,
    u_range_V: tuple[float, float] | None,
    options: dict,
    limits: CommandLimits,
) -> PIParams:
    """The PI of a feedforward + PI variant under ``feedback_gains = rule`` (module docstring).

    ``options`` are the PI's own (``kp``, ``ki``, ...); given ``kp`` or ``ki`` are used as
    they are. Otherwise ``"gain_margin"`` scales the §3.4 gains by
    ``min(1, gain_margin / REQUIRED_GAIN_MARGIN)``, the margin taken with ``dynamics`` at the
    largest incremental gain of ``hysteresis`` (the PI model the feedforward inverts, on
    ``u_range_V``, default ``limits``); ``"max_integral"`` designs them by
    :func:`max_integral_pi` at that largest incremental gain; ``"thesis"`` keeps them.
    """
    if rule not in FEEDBACK_GAIN_RULES:
        raise ValueError(f"feedback_gains: must be one of {FEEDBACK_GAIN_RULES}, got {rule!r}")
    opts = {"limits": limits} | dict(options)
    pi = PIParams(**opts)
    if rule == "thesis" or "kp" in opts or "ki" in opts:
        return pi
    _, g_max = incremental_gain_range(hysteresis, u_range_V or (limits.u_min_V, limits.u_max_V))
    if rule == "max_integral":
        return _with_discrete_gains(pi, *max_integral_pi(dynamics, g_max))
    scale = min(1.0, gain_margin(pi, dynamics, g_max) / REQUIRED_GAIN_MARGIN)
    return replace(pi, kp=pi.kp * scale, ki=pi.ki * scale)


def _with_discrete_gains(pi: PIParams, kp: float, ki_discrete: float) -> PIParams:
    """``pi`` with K_p and the K_i whose discrete form (:attr:`PIParams.ki_discrete`) is
    ``ki_discrete``."""
    return replace(pi, kp=kp, ki=ki_discrete * pi.ki / pi.ki_discrete)


def inverse_loop_pi_params(
    rule: str, dynamics: Any, options: dict, limits: CommandLimits
) -> PIParams:
    """The PI of a feedback *through* the inverse
    (:class:`~workbench.controllers.zpetc.ZPETCInverseLoopPI`; K_p in µm/µm, K_i in 1/s).

    The inverse linearises the hysteresis, so the loop's gain is that of ``dynamics`` at
    unit DC gain, and §3.4's volts have no meaning there. ``"gain_margin"`` keeps §3.4's
    ratio K_i/K_p (the Z-N integral time) and sets the level so that :func:`gain_margin`
    with ``dynamics`` at gain 1 is :data:`REQUIRED_GAIN_MARGIN`; given ``kp`` or ``ki`` are
    used as they are. ``"max_integral"`` is :func:`max_integral_pi` with ``dynamics`` at
    gain 1 and :data:`MAX_SENSITIVITY`. ``"thesis"`` is refused (no §3.4 gain in µm/µm).
    """
    if rule not in FEEDBACK_GAIN_RULES:
        raise ValueError(f"feedback_gains: must be one of {FEEDBACK_GAIN_RULES}, got {rule!r}")
    opts = {"limits": limits} | dict(options)
    if "kp" in opts or "ki" in opts:
        return PIParams(**opts)
    if rule == "thesis":
        raise ValueError("feedback_gains: 'thesis' has no meaning through the inverse (um/um)")
    if rule == "max_integral":
        return _with_discrete_gains(PIParams(**opts), *max_integral_pi(dynamics))
    thesis = PIParams()
    unit = PIParams(**(opts | {"kp": 1.0, "ki": thesis.ki / thesis.kp}))
    level = gain_margin(unit, dynamics, 1.0) / REQUIRED_GAIN_MARGIN
    if not math.isfinite(level):
        raise ValueError("dynamics: the loop never crosses -180 deg; no gain-margin level")
    return replace(unit, kp=level, ki=unit.ki * level)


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
