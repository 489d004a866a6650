"""Dynamics-inverting feedforward with preview: ZPETC composed with the inverse PI model.

Beyond the thesis (§6.3 future work: "a combination of feedback control and feedforward
compensation"). The composite of :mod:`workbench.controllers.ff_feedback` inverts the
hysteresis but not the dynamics; this one inverts both.

**Zero-phase-error tracking controller** (Tomizuka 1987). An identified linear model (the ARX
model of Eq. 3.1, ``y(k) = -Σ a_i y(k-i) + Σ b_j u(k-d-j+1)``, d = ``nk``)

    G(q⁻¹) = q⁻ᵈ B(q⁻¹) / A(q⁻¹),       B = B_s B_u,

is split into the zeros that can be cancelled (B_s, ``|z| < zero_radius``) and those that
cannot (B_u: non-minimum-phase zeros, or zeros too close to the unit circle). With
``s = deg B_u`` and the reversed polynomial ``B_u*(q⁻¹) = q⁻ˢ B_u(q)``,

    u(k) = A(q⁻¹) B_u*(q⁻¹) / (B_s(q⁻¹) B_u(1)²) · y_d(k + d + s)                  (ZPETC)

so that G·ZPETC = B_u(q⁻¹) B_u(q) / B_u(1)²: zero phase at every frequency and unit gain at
DC (exactly the inverse when B_u = 1). It needs ``preview = d + s`` samples of the reference,
which the Controller protocol provides (``yd_preview_um[j] = y_d(k+j)``).

**Composition with the hysteresis inverse** (Hammerstein reading: hysteresis, then linear
dynamics). The dynamics are used with unit DC gain, ``G_n = G / G(1)``, because the static
gain is the hysteresis model's; then

    w_d(k) = ZPETC{G_n}[y_d](k)          (µm: what the hysteresis must output)
    u_ff(k) = PI⁻¹[w_d](k)               (V: Eqs. 2.1-2.4, :func:`inverse_pi`)

Which identified model. The identify stage's ``arx_models`` artifact holds ``least_squares``,
``output_error`` and Table 3.1, all fitted to (or for) the §3.2 record: one decaying 1 Hz
sine, in which the rate-independent hysteresis makes most of the phase lag (issue 10), so
their dominant pole is not the driver's. Composed with the PI inverse they count that lag
twice, and on the slow rig the output-error model has a zero at z = 1.04 (b₁ < 0) whose
ZPETC gain error is large. The recommended model is the broadband first-order lag of
:func:`workbench.learning.identify_lag` (least squares, Eqs. 3.2-3.5, on a PRBS record of the
same rig); benchmarks/bench_learning.py runs both it and ``arx_models`` ``least_squares``.
Without a model the default is Table 3.1 (a₂ = -0.01666, ERRATA 2), for model-plant use.

**Feedback** (one :class:`ZPETCFeedbackParams`: the feedforward's and the feedback's
parameters). :class:`ZPETCFeedforwardPI` adds the §3.4 PI (K_p = 0.926, K_i = 1819 1/s,
ERRATA 4) through :meth:`PIController.step_biased`, so the limits and the conditional-
integration anti-windup act on the total command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike

from workbench.controllers.ampc import _ampc_fused
from workbench.controllers.base import CommandLimits
from workbench.controllers.ff_feedback import FeedforwardFeedbackComposite
from workbench.controllers.pi import PIController, PIParams, pi_biased_kernel
from workbench.controllers.saturation import saturate, saturate_nb
from workbench.hysteresis.inverse import inverse_pi
from workbench.hysteresis.pi_model import PIModel, pi_step_kernel
from workbench.ident.arx import ARXModel
from workbench.validation import as_1d_finite, check_positive

#: Zeros with |z| >= this are not cancelled (the default keeps every zero strictly inside).
DEFAULT_ZERO_RADIUS = 1.0


@dataclass(frozen=True)
class ZPETCFilter:
    """The ZPETC polynomials of one linear model (all in powers of q⁻¹, index = power).

    Attributes
    ----------
    a : ndarray
        ``A(q⁻¹) = 1 + a_1 q⁻¹ + ...``.
    bs : ndarray
        ``B_s(q⁻¹)``, the cancelled part of the numerator (carries the gain).
    c : ndarray
        ``B_u*(q⁻¹) / B_u(1)²``: the reversed uncancelled zeros, normalised.
    preview : int
        ``d + s`` samples of reference the filter reads ahead.
    """

    a: np.ndarray
    bs: np.ndarray
    c: np.ndarray
    preview: int

    def frequency_response(self, omega_rad: ArrayLike) -> np.ndarray:
        """The filter's response ``u/y_d`` at ``omega_rad`` (rad/sample), preview included."""
        w = np.asarray(omega_rad, dtype=np.float64)
        zi = np.exp(-1j * w)  # q⁻¹ on the unit circle
        num = np.polyval(self.a[::-1], zi) * np.polyval(self.c[::-1], zi)
        return num / np.polyval(self.bs[::-1], zi) * np.exp(1j * w * self.preview)


def zpetc_filter(
    model: ARXModel, *, unit_dc_gain: bool = False, zero_radius: float = DEFAULT_ZERO_RADIUS
) -> ZPETCFilter:
    """ZPETC polynomials for ``model`` (module docstring).

    Parameters
    ----------
    model : ARXModel
        Identified linear dynamics (Eq. 3.1), u in V, y in µm.
    unit_dc_gain : bool
        Invert ``G / G(1)`` instead of ``G`` (for composition with the hysteresis inverse).
    zero_radius : float
        Zeros with modulus ``>= zero_radius`` are treated as uncancellable (default 1.0).
    """
    if not isinstance(model, ARXModel):
        raise ValueError(f"model: must be an ARXModel, got {type(model).__name__}")
    zero_radius = check_positive(zero_radius, "zero_radius")
    b = np.asarray(model.b, dtype=np.float64)
    nz = np.flatnonzero(b)
    if nz.size == 0:
        raise ValueError("model: numerator b is all zero; the model cannot be inverted")
    lead = int(nz[0])  # leading zero coefficients are extra delay
    b = b[lead:]
    zeros = np.roots(b) if b.size > 1 else np.zeros(0)
    unstable = zeros[np.abs(zeros) >= zero_radius]
    stable = zeros[np.abs(zeros) < zero_radius]
    bu = np.real(np.poly(unstable)) if unstable.size else np.ones(1)
    bs = b[0] * (np.real(np.poly(stable)) if stable.size else np.ones(1))
    bu1 = float(np.sum(bu))
    if abs(bu1) < 1e-12:
        raise ValueError("model: a zero at z = 1 (no DC gain); the model cannot be inverted")
    c = bu[::-1] / bu1**2
    a = np.concatenate([[1.0], np.asarray(model.a, dtype=np.float64)])
    if unit_dc_gain:
        dc = float(model.dc_gain)
        if not math.isfinite(dc) or abs(dc) < 1e-12:
            raise ValueError(f"model: DC gain {dc} cannot be normalised")
        bs = bs / dc
    preview = int(model.nk) + lead + int(unstable.size)
    return ZPETCFilter(a=a, bs=bs, c=c, preview=preview)


def zpetc_sequence(filt: ZPETCFilter, x: ArrayLike, *, future: str = "hold") -> np.ndarray:
    """Apply ``filt`` to a whole sequence ``x``.

    Runs :class:`ZPETCStepper`'s kernel over ``x`` in one compiled loop (so the two agree
    sample by sample, bitwise): the past of
    ``x`` and of the output is at rest at the steady state of ``x(0)`` (held before the
    start). Beyond the end,
    ``future="hold"`` holds the last value (a reference that stops); ``"zero"`` reads zeros (an
    error that is not measured there, as in learning control: the last ``preview`` commands
    act after the trial ends, so nothing can be learned for them).
    """
    x = as_1d_finite(x, "x")
    if future not in ("hold", "zero"):
        raise ValueError(f"future: must be 'hold' or 'zero', got {future!r}")
    p = filt.preview
    xp = np.concatenate([x, np.full(p, x[-1] if future == "hold" else 0.0)])
    c, a, bs, v_hist, u_hist, zs = ZPETCStepper(filt).kernel_state()
    out = np.empty(x.size)
    _zpetc_run(xp, p, c, a, bs, v_hist, u_hist, zs, out)
    return out


@numba.njit(cache=True)
def _zpetc_run(xp, p, c, a, bs, v_hist, u_hist, zs, out):  # pragma: no cover - numba
    """:func:`zpetc_sequence`'s loop compiled: ``out[k]`` = the stepper's output on the window
    ``xp[k : k + p + 1]`` (the same kernel as :class:`ZPETCStepper`, bitwise the same)."""
    for k in range(out.shape[0]):
        out[k] = zpetc_started_step(xp[k : k + p + 1], c, a, bs, v_hist, u_hist, zs)


@numba.njit(cache=True)
def zpetc_step_kernel(window, c, a, bs, v_hist, u_hist):  # pragma: no cover - numba
    """One ZPETC sample: ``window[j] = x(k+j)``; ``v_hist``/``u_hist`` hold past v and u
    (index 0 = newest) and are shifted in place. Returns u(k)."""
    p = window.shape[0] - 1
    v = 0.0
    for i in range(c.shape[0]):
        v += c[i] * window[p - i]
    xi = v
    for i in range(1, a.shape[0]):
        xi += a[i] * v_hist[i - 1]
    acc = xi
    for i in range(1, bs.shape[0]):
        acc -= bs[i] * u_hist[i - 1]
    u = acc / bs[0]
    for i in range(v_hist.shape[0] - 1, 0, -1):
        v_hist[i] = v_hist[i - 1]
    if v_hist.shape[0] > 0:
        v_hist[0] = v
    for i in range(u_hist.shape[0] - 1, 0, -1):
        u_hist[i] = u_hist[i - 1]
    if u_hist.shape[0] > 0:
        u_hist[0] = u
    return u


@numba.njit(cache=True)
def zpetc_started_step(window, c, a, bs, v_hist, u_hist, zs):  # pragma: no cover - numba
    """:meth:`ZPETCStepper.step` compiled: ``zs = [started, Σc, Σa, Σbs]``; the first call
    sets the rest state from ``window[0]`` (same operations, same order)."""
    if zs[0] < 0.5:
        v0 = window[0] * zs[1]
        for i in range(v_hist.shape[0]):
            v_hist[i] = v0
        u0 = v0 * zs[2] / zs[3]
        for i in range(u_hist.shape[0]):
            u_hist[i] = u0
        zs[0] = 1.0
    return zpetc_step_kernel(window, c, a, bs, v_hist, u_hist)


@numba.njit(cache=True)
def _zpetc_ff_pi_fused(state, y, window, k, diag):  # pragma: no cover - numba
    """:class:`ZPETCFeedforwardPI`'s step: ZPETC, the inverse PI model, then the PI."""
    c, a, bs, vh, uh, zs, r, mu, hp, w, s, pp = state
    u_ff = zpetc_started_step(window, c, a, bs, vh, uh, zs)
    if hp[1] > 0.5:
        u_ff = pi_step_kernel(u_ff, r, mu, hp[0], w)
    diag[0] = u_ff
    return pi_biased_kernel(s, pp, y, window[0], u_ff, diag, 1)


class ZPETCStepper:
    """Per-sample form of :func:`zpetc_sequence` (same initial rest, same outputs)."""

    def __init__(self, filt: ZPETCFilter) -> None:
        self.filt = filt
        self._v = np.zeros(max(filt.a.size - 1, 0))
        self._u = np.zeros(max(filt.bs.size - 1, 0))
        self._started = False

    def reset(self) -> None:
        """Forget the past (the next sample sets the rest state)."""
        self._started = False

    def step(self, window: np.ndarray) -> float:
        """``window[j] = x(k+j)``, ``j = 0..preview``; returns the filter output at k."""
        f = self.filt
        if not self._started:
            x0 = float(window[0])
            v0 = x0 * float(np.sum(f.c))
            self._v[:] = v0
            self._u[:] = v0 * float(np.sum(f.a)) / float(np.sum(f.bs))
            self._started = True
        return zpetc_step_kernel(window, f.c, f.a, f.bs, self._v, self._u)

    def kernel_state(self) -> tuple[np.ndarray, ...]:
        """``(c, a, bs, v_hist, u_hist, zs)`` of :func:`zpetc_started_step`, current state."""
        f = self.filt
        sums = [float(np.sum(f.c)), float(np.sum(f.a)), float(np.sum(f.bs))]
        zs = np.array([1.0 if self._started else 0.0] + sums)
        return (f.c, f.a, f.bs, self._v.copy(), self._u.copy(), zs)


@dataclass(frozen=True)
class ZPETCParams:
    """Parameters of the dynamics-inverting feedforward.

    Attributes
    ----------
    dynamics : ARXModel
        Identified linear dynamics (default Table 3.1 with a₂ = -0.01666, ERRATA 2; on a rig
        pass :func:`workbench.learning.identify_lag`'s model, module docstring).
    hysteresis : PIModel or None
        Forward PI model whose inverse (Eqs. 2.2-2.4) follows the dynamics inverse; ``None``
        inverts the dynamics alone, with their own DC gain (no hysteresis compensation).
    zero_radius : float
        Zeros with ``|z| >= zero_radius`` are not cancelled (default 1.0).
    limits : CommandLimits
        Command limits relative to the offset, V (default [-30, 120] V).
    """

    dynamics: ARXModel = field(default_factory=lambda: ARXModel.table_3_1(a2_sign=-1))
    hysteresis: PIModel | None = None
    zero_radius: float = DEFAULT_ZERO_RADIUS
    limits: CommandLimits = field(default_factory=CommandLimits)

    def __post_init__(self) -> None:
        if not isinstance(self.dynamics, ARXModel):
            raise ValueError("dynamics: must be an ARXModel")
        if self.hysteresis is not None and not isinstance(self.hysteresis, PIModel):
            raise ValueError("hysteresis: must be a PIModel or None")
        if not isinstance(self.limits, CommandLimits):
            raise ValueError("limits: must be a CommandLimits")


class ZPETCFeedforward:
    """Open-loop ``u_ff = PI⁻¹[ZPETC{G_n}[y_d]]`` with ``preview = d + s`` (module docstring)."""

    name = "zpetc_ff"

    def __init__(self, params: ZPETCParams | None = None) -> None:
        self.params = p = params if params is not None else ZPETCParams()
        self.filter = zpetc_filter(
            p.dynamics, unit_dc_gain=p.hysteresis is not None, zero_radius=p.zero_radius
        )
        self.preview = self.filter.preview
        self._zp = ZPETCStepper(self.filter)
        if p.hysteresis is not None:
            inv = inverse_pi(p.hysteresis)
            self._r = np.array(inv.thresholds, dtype=np.float64)
            self._mu = np.array(inv.weights, dtype=np.float64)
            self._a_hat = float(inv.A)
            self._w = np.zeros(self._r.size)
        self._u_min, self._u_max = p.limits.u_min_V, p.limits.u_max_V
        self.reset()

    def reset(self) -> None:
        """Rest state: filter history and the inverse's plays at zero (centred, Eq. 1.7)."""
        self._zp.reset()
        if self.params.hysteresis is not None:
            self._w[:] = 0.0
        self._wd = 0.0
        self._u = 0.0
        self._e = 0.0

    def kernel_state(self) -> tuple[np.ndarray, ...]:
        """The ZPETC's :meth:`ZPETCStepper.kernel_state`, then ``(r, mu, [Â, hysteresis?], w)``
        of the inverse PI model (empty arrays without hysteresis), current state."""
        if self.params.hysteresis is None:
            inv = (np.zeros(0), np.zeros(0), np.array([0.0, 0.0]), np.zeros(0))
        else:
            inv = (self._r, self._mu, np.array([self._a_hat, 1.0]), self._w.copy())
        return self._zp.kernel_state() + inv

    def feedforward(self, yd_preview_um: np.ndarray) -> float:
        """The unclipped feedforward command u_ff(k), V."""
        window = np.asarray(yd_preview_um, dtype=np.float64)
        if window.shape[0] < self.preview + 1:
            raise ValueError(f"yd_preview_um: needs {self.preview + 1} samples (preview)")
        wd = self._zp.step(window[: self.preview + 1])
        self._wd = wd
        if self.params.hysteresis is None:
            return wd
        return pi_step_kernel(wd, self._r, self._mu, self._a_hat, self._w)

    def through_inverse(self, yd_preview_um: np.ndarray, correction_um: float) -> float:
        """``PI⁻¹[ZPETC{G_n}[y_d](k) + correction_um]``, V (unclipped; needs the hysteresis)."""
        window = np.asarray(yd_preview_um, dtype=np.float64)
        if window.shape[0] < self.preview + 1:
            raise ValueError(f"yd_preview_um: needs {self.preview + 1} samples (preview)")
        wd = self._zp.step(window[: self.preview + 1])
        self._wd = wd
        return pi_step_kernel(wd + correction_um, self._r, self._mu, self._a_hat, self._w)

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return the clipped feedforward command u(k), V (``y_um`` only for diagnostics)."""
        u = self.feedforward(yd_preview_um)
        self._e = float(yd_preview_um[0]) - float(y_um)
        self._u = saturate(u, self._u_min, self._u_max)[0]
        return self._u

    @property
    def diagnostics(self) -> dict[str, float]:
        """``wd_um`` (dynamics-inverted reference), ``e_um`` (tracking error)."""
        return {"wd_um": self._wd, "e_um": self._e}

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        f = self.filter
        return {
            "controller": self.name,
            "dynamics_a": list(self.params.dynamics.a),
            "dynamics_b": list(self.params.dynamics.b),
            "dynamics_source": self.params.dynamics.source,
            "zpetc_bs": f.bs.tolist(),
            "zpetc_c": f.c.tolist(),
            "preview": self.preview,
            "hysteresis_inverse": self.params.hysteresis is not None,
            "u_min_V": self._u_min,
            "u_max_V": self._u_max,
        }


@dataclass(frozen=True)
class ZPETCFeedbackParams:
    """Parameters of a ZPETC feedforward with feedback: the feedforward's and the feedback's.

    Attributes
    ----------
    feedforward : ZPETCParams
        The dynamics-inverting feedforward; its ``limits`` limit the total command.
    feedback : PIParams or AMPCParams or None
        The feedback's parameters (``None``: the class's default, built on
        ``feedforward.limits``). For :class:`ZPETCFeedforwardPI` a :class:`PIParams` whose
        limits must equal the feedforward's (the PI limits the total, with anti-windup).
    """

    feedforward: ZPETCParams = field(default_factory=ZPETCParams)
    feedback: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.feedforward, ZPETCParams):
            raise ValueError("feedforward: must be a ZPETCParams")


class ZPETCFeedforwardPI(FeedforwardFeedbackComposite):
    """ZPETC + inverse-PI feedforward plus §3.4 PI feedback; anti-windup on the total."""

    name = "zpetc_ff_pi"

    def __init__(self, params: ZPETCFeedbackParams | None = None) -> None:
        self.params = p = params if params is not None else ZPETCFeedbackParams()
        self._ff = ZPETCFeedforward(p.feedforward)
        fb = p.feedback if p.feedback is not None else PIParams(limits=p.feedforward.limits)
        if not isinstance(fb, PIParams):
            raise ValueError("feedback: must be a PIParams")
        if fb.limits != p.feedforward.limits:
            raise ValueError("feedback: limits differ from the feedforward's (give the same)")
        self._fb = PIController(fb)
        self.preview = self._ff.preview
        self._u_ff = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """``u(k) = u_ff(k) + u_PI(k)``, limited, with conditional integration on the total."""
        self._u_ff = self._ff.feedforward(yd_preview_um)
        return self._fb.step_biased(y_um, yd_preview_um, k, self._u_ff)

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.controllers.pi import PI_DIAGNOSTICS
        from workbench.fused_loop import ControllerKernel

        state = self._ff.kernel_state() + self._fb.kernel_arrays()
        return ControllerKernel(_zpetc_ff_pi_fused, state, ("u_ff_V",) + PI_DIAGNOSTICS)


@numba.njit(cache=True)
def _zpetc_inverse_loop_fused(state, y, window, k, diag):  # pragma: no cover - numba
    """:meth:`ZPETCInverseLoopPI.step` compiled (same operations, same order)."""
    c, a, bs, vh, uh, zs, r, mu, hp, w, s, pp, last = state
    kp = pp[0]
    kis = pp[1]
    e = window[0] - y
    di = kis * e
    held = 0.0
    if pp[2] > 0.5 and ((last[0] > 0.0 and di > 0.0) or (last[0] < 0.0 and di < 0.0)):
        s_new = s[0]
        held = 1.0
    else:
        s_new = s[0] + e
    s[0] = s_new
    corr = kp * e + kis * s_new
    wd = zpetc_started_step(window, c, a, bs, vh, uh, zs)
    u_unsat = pi_step_kernel(wd + corr, r, mu, hp[0], w)
    u, sat = saturate_nb(u_unsat, pp[3], pp[4])
    last[0] = sat
    diag[0] = wd
    diag[1] = corr
    diag[2] = e
    diag[3] = s_new
    diag[4] = u_unsat
    diag[5] = sat
    diag[6] = held
    return u


#: Diagnostics of :class:`ZPETCInverseLoopPI`, in order (the compiled kernel writes them so).
INVERSE_LOOP_DIAGNOSTICS = (
    "wd_um",
    "correction_um",
    "e_um",
    "sum_e_um",
    "u_unsat_V",
    "saturated",
    "integration_held",
)


class ZPETCInverseLoopPI:
    """ZPETC feedforward with the PI feedback *through* the inverse PI model.

    Beyond the thesis (issue 13). :class:`ZPETCFeedforwardPI` adds the PI's volts after the
    inverse, so its loop sees the stack's raw incremental gain, which varies 3.5-fold on the
    derived rig (:mod:`workbench.controllers.ff_feedback`). Here the PI corrects the
    displacement the inverse is asked for (cf. Fig. 1.8, inverse-feedforward-based feedback):

        e(k)   = y_d(k) − y(k)
        c(k)   = K_p e(k) + K_i T_s Σ_{i ≤ k} e(i)                              (µm)
        w_d(k) = ZPETC{G_n}[y_d](k)                      (the dynamics inverse, µm)
        u(k)   = sat( PI⁻¹[w_d(k) + c(k)] )              (Eqs. 2.1-2.4, V)

    so the loop sees hysteresis ∘ inverse ≈ 1 µm/µm, whatever the amplitude, times the
    linear dynamics. ``K_p`` is in µm/µm, ``K_i`` in 1/s. The variant's gains
    (:func:`workbench.controllers.ff_feedback.inverse_loop_pi_params`, ``feedback_gains``):
    by default ``"max_integral"``, the largest K_i at a maximum sensitivity of 1.7 with the
    identified lag at unit gain (MIGO, :func:`~workbench.controllers.ff_feedback.max_integral_pi`;
    an integrator with K_i T_s = 0.87 on the derived rig); ``"gain_margin"``, the §3.4 ratio
    K_i/K_p (the Z-N integral time) at the level that gives a gain margin of 2.

    Anti-windup on the total command: the error is not added to the sum while the previous
    command sat at a limit and adding it would push further out (conditional integration on
    the last sample's saturation: the inverse has state, so the command cannot be tried
    twice). The inverse's operators follow the unclipped command.
    """

    name = "zpetc_inverse_loop_pi"

    def __init__(self, params: ZPETCFeedbackParams) -> None:
        if not isinstance(params, ZPETCFeedbackParams):
            raise ValueError("params: must be a ZPETCFeedbackParams")
        self.params = p = params
        if p.feedforward.hysteresis is None:
            raise ValueError("feedforward: needs a hysteresis model (the PI acts through it)")
        if not isinstance(p.feedback, PIParams):
            raise ValueError("feedback: must be a PIParams (gains in um/um and 1/s)")
        self._ff = ZPETCFeedforward(p.feedforward)
        self._pi = p.feedback
        self._kp = float(p.feedback.kp)
        self._kis = float(p.feedback.ki_discrete)
        self._cond = p.feedback.anti_windup == "conditional"
        self._u_min, self._u_max = p.feedforward.limits.u_min_V, p.feedforward.limits.u_max_V
        self.preview = self._ff.preview
        self.reset()

    def reset(self) -> None:
        """Rest state of the feedforward; the PI's sum at zero."""
        self._ff.reset()
        self._sum = self._e = self._corr = self._u_unsat = 0.0
        self._sat = self._held = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """``u(k) = sat(PI⁻¹[w_d(k) + c(k)])`` in V (class docstring)."""
        e = float(yd_preview_um[0]) - float(y_um)
        if not math.isfinite(e):
            raise ValueError(f"y_um: must be finite, got {y_um}")
        di = self._kis * e
        held = 0.0
        if self._cond and ((self._sat > 0.0 and di > 0.0) or (self._sat < 0.0 and di < 0.0)):
            s_new = self._sum
            held = 1.0
        else:
            s_new = self._sum + e
        self._sum = s_new
        corr = self._kp * e + self._kis * s_new
        u_unsat = self._ff.through_inverse(yd_preview_um, corr)
        u, sat = saturate(u_unsat, self._u_min, self._u_max)
        self._e, self._corr, self._u_unsat, self._sat, self._held = e, corr, u_unsat, sat, held
        return u

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.fused_loop import ControllerKernel

        pp = np.array([self._kp, self._kis, 1.0 if self._cond else 0.0, self._u_min, self._u_max])
        state = self._ff.kernel_state() + (np.array([self._sum]), pp, np.array([self._sat]))
        return ControllerKernel(_zpetc_inverse_loop_fused, state, INVERSE_LOOP_DIAGNOSTICS)

    @property
    def diagnostics(self) -> dict[str, float]:
        """:data:`INVERSE_LOOP_DIAGNOSTICS`: the dynamics-inverted reference, the PI's
        correction and error sum, the inverse's output, saturation and anti-windup flags."""
        values = (self._ff._wd, self._corr, self._e, self._sum, self._u_unsat, self._sat)
        return dict(zip(INVERSE_LOOP_DIAGNOSTICS, values + (self._held,), strict=True))

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        pi = self._pi
        return {
            "controller": self.name,
            "feedforward": self._ff.describe(),
            "feedback": {"kp_um_per_um": pi.kp, "ki_per_s": pi.ki, "ts_s": pi.ts_s,
                         "anti_windup": pi.anti_windup, "path": "through the inverse"},
        }  # fmt: skip


class ZPETCFeedforwardAMPC(FeedforwardFeedbackComposite):
    """ZPETC + inverse-PI feedforward plus AMPC feedback on the feedforward's deviation.

    The AMPC of §4.3 (RLS + MPC, :class:`workbench.controllers.ampc.AMPC`) regulates the
    deviation ``y(k) - y_d(k)`` to zero with the correction ``v(k)``, and the rig receives
    ``u(k) = sat(u_ff(k) + v(k))``. With a good feedforward, ``v -> y - y_d`` is the plant's
    incremental (locally linear) dynamics, the model class the AMPC's RLS identifies (Eq. 4.10);
    its reference preview is then zero. Limits: the total is clipped to ``limits``; the AMPC's
    own command (its ``u(k-1)``, incremental form) is limited to ±(u_max - u_min), so a
    clipped total cannot wind it up beyond one command range.
    """

    name = "zpetc_ff_ampc"

    def __init__(self, params: ZPETCFeedbackParams | None = None) -> None:
        from workbench.controllers.ampc import AMPC, AMPCParams

        self.params = p = params if params is not None else ZPETCFeedbackParams()
        self._ff = ZPETCFeedforward(p.feedforward)
        lim = p.feedforward.limits
        span = lim.u_max_V - lim.u_min_V
        fb = p.feedback if p.feedback is not None else AMPCParams(limits=CommandLimits(-span, span))
        self._fb = AMPC(fb)
        self.preview = max(self._ff.preview, self._fb.preview)
        self._zeros = np.zeros(self._fb.preview + 1)
        self._u_min, self._u_max = lim.u_min_V, lim.u_max_V
        self._u_ff = 0.0
        self._v = 0.0

    def reset(self) -> None:
        """Reset both parts."""
        super().reset()
        self._v = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """``u(k) = sat(u_ff(k) + v(k))``, v the AMPC's command on the deviation."""
        self._u_ff = self._ff.feedforward(yd_preview_um)
        self._v = self._fb.step(float(y_um) - float(yd_preview_um[0]), self._zeros, k)
        return saturate(self._u_ff + self._v, self._u_min, self._u_max)[0]

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state)."""
        from workbench.controllers.ampc import AMPC_DIAGNOSTICS
        from workbench.fused_loop import ControllerKernel

        state = self._ff.kernel_state() + (
            self._ff.preview,
            self._zeros,
            np.array([self._u_min, self._u_max]),
            self._fb.fused_kernel().state,
        )
        names = ("u_ff_V", "v_V") + AMPC_DIAGNOSTICS
        return ControllerKernel(_zpetc_ff_ampc_fused, state, names)

    @property
    def diagnostics(self) -> dict[str, float]:
        """``u_ff_V``, ``v_V`` (the AMPC's correction) and the AMPC's diagnostics."""
        return {"u_ff_V": self._u_ff, "v_V": self._v} | dict(self._fb.diagnostics)


@numba.njit(cache=True)
def _zpetc_ff_ampc_fused(state, y, window, k, diag):  # pragma: no cover - numba
    """:meth:`ZPETCFeedforwardAMPC.step` compiled: the feedforward on its own preview, the
    AMPC on the deviation with a zero reference, then the limited total (same operations,
    same order); the AMPC's diagnostics follow ``u_ff_V`` and ``v_V``."""
    c, a, bs, vh, uh, zs, r, mu, hp, w, ff_preview, zeros, lim, ampc = state
    u_ff = zpetc_started_step(window[: ff_preview + 1], c, a, bs, vh, uh, zs)
    if hp[1] > 0.5:
        u_ff = pi_step_kernel(u_ff, r, mu, hp[0], w)
    v = _ampc_fused(ampc, y - window[0], zeros, k, diag[2:])
    diag[0] = u_ff
    diag[1] = v
    u, _flag = saturate_nb(u_ff + v, lim[0], lim[1])
    return u


__all__ = [
    "ZPETCFeedbackParams",
    "ZPETCFeedforward",
    "ZPETCFeedforwardAMPC",
    "ZPETCFeedforwardPI",
    "ZPETCFilter",
    "ZPETCInverseLoopPI",
    "ZPETCParams",
    "ZPETCStepper",
    "zpetc_filter",
    "zpetc_sequence",
]
