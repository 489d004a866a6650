"""Repetitive control within one trial: learning from the previous period, without RESET.

Beyond the thesis (§6.3). For a reference of period ``T`` (``N = T / T_s`` samples) a
correction of the reference, learned one period earlier, is fed to a base closed loop
(Tomizuka, Tsao and Chew 1989, the prototype repetitive controller, in its plug-in form at the
reference):

    y_d'(t) = y_d(t) + r(t)                                     (the base loop tracks y_d')
    r(t)    = r(t-N) + γ Σ_{i=-M..M} q_i e(t-N+i),   e = y_d - y     (correction, µm)
    u(k)    = base.step(y(k), [y_d'(k), ..., y_d'(k+P)], k)

- The base is the dynamics-inverting feedforward of :mod:`workbench.controllers.zpetc`
  (ZPETC of the lag then the inverse PI model), by itself (:class:`ZPETCFeedforward`,
  ``base_feedback=None``) or with a PI through the inverse
  (:class:`~workbench.controllers.zpetc.ZPETCInverseLoopPI`, ``base_feedback`` its
  :class:`PIParams`): its map ``T`` from y_d' to y is close to 1 over the band of the
  references, and the base itself is the learning filter (its ZPETC inverse and preview P are
  the phase lead). For a linear plant the error contracts from period to period by
  ``|1 - γ Q(ω) T(ω)|``. A base with the §3.4 PI on the *command* is lightly damped on the
  slow rig (a peak near 60 Hz, where ``|1 - γT| > 1``) and learning through it grew the
  error there. The PI through the inverse, at a gain margin of 2, is not: the ``repetitive``
  variant uses it (:func:`workbench.campaign.variants.build_repetitive`; measured in issue
  13's second session: default rig y_d1/y_d2/y_d4 0.07/0.07/0.09 % against 0.07/0.07/0.37 %
  with the open-loop base; slow rig 1.4-3.7 % against 12-14 %, stalled in both).
- The stabilising filter ``q`` is a zero-phase (symmetric) FIR low-pass, by default
  ``[1/4, 1/2, 1/4]`` (``|Q(ω)| = cos²(ω/2)``: 0.998 at 30 Hz, 1/2 at 500 Hz, 0 at Nyquist),
  which keeps the unmodelled sensor lag and stage resonance out of the learning. ``r(t)``
  needs ``e`` up to ``t - N + M``; the base reads ``r`` P samples ahead, so ``N >= P + M``.
- The command limits are the base's: it clips the total command, and because the correction
  is a reference correction nothing beyond the limits is integrated.
- **Status.** Learning that stops improving (the slow rig: the error stays at 8-15 %,
  bounded) is reported: the trial's status is "stalled" when none of the last 3 whole
  periods improved by 5 % on the best period before them while the error is above 0.02 µm
  (0.2 % of 10 µm, issue 13's target for repetitive control).
- The error before ``learn_after_s`` (default 0.1 s: the start-up transient, e.g. y_d4's
  initial 3 µm, is not periodic) is not learned.

**Period.** From the catalogue (``REFERENCES[name].period_s``; y_d4's is 2 s). When ``T/T_s``
is not an integer (y_d3: 66.7 samples), the smallest multiple ``m T`` (``m <= 100``) that is
an integer number of samples is used (y_d3: 3 periods, 200 samples). A reference with no
period, a period that is no whole number of samples within 100 periods, or one longer than
:data:`MAX_PERIOD_SAMPLES` (the memory limit: two buffers of N floats) is refused with one
``ValueError`` line.

**Compiled step.** With the inverse-loop base the controller has a fused kernel
(:mod:`workbench.fused_loop`; bitwise the step loop's trace, tests/test_fused_loop.py and
tests/test_controllers_repetitive.py); the stall record is kept in O(1) memory
(:func:`track_period_kernel`) by both, so a fused run without the replay pass reports the
same status. The open-loop base runs in the step loop.

Defaults (``γ = 1``, q above), one set for both rigs: chosen on the slow rig
``hw/pft1110-slow.toml`` (calibration), validated unchanged on ``hw/pft1110-fast.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from workbench.controllers.pi import PIParams
from workbench.controllers.zpetc import (
    INVERSE_LOOP_DIAGNOSTICS,
    ZPETCFeedbackParams,
    ZPETCFeedforward,
    ZPETCInverseLoopPI,
    ZPETCParams,
    _zpetc_inverse_loop_fused,
)
from workbench.validation import as_1d_finite, check_int, check_positive

#: Memory limit of the period buffers, samples (two float64 buffers of this length: 16 MB).
MAX_PERIOD_SAMPLES = 1_000_000
#: Largest multiple of the period tried to get a whole number of samples.
MAX_PERIOD_MULTIPLE = 100
DEFAULT_GAIN = 1.0
DEFAULT_Q_TAPS = (0.25, 0.5, 0.25)
#: The start-up transient (not periodic) is not learned: e counts as 0 before this time, s.
DEFAULT_LEARN_AFTER_S = 0.1


def period_samples(period_s: float | None, dt_s: float) -> int:
    """Samples per (multiple of the) period; ``ValueError`` naming ``period_s`` otherwise."""
    dt_s = check_positive(dt_s, "dt_s")
    if period_s is None or not isinstance(period_s, int | float) or not math.isfinite(period_s):
        raise ValueError(f"period_s: the reference has no period ({period_s!r}); cannot repeat")
    if period_s <= 0:
        raise ValueError(f"period_s: must be > 0, got {period_s}")
    for m in range(1, MAX_PERIOD_MULTIPLE + 1):
        n = m * period_s / dt_s
        if abs(n - round(n)) < 1e-6 * max(1.0, n):
            n = int(round(n))
            if n > MAX_PERIOD_SAMPLES:
                raise ValueError(
                    f"period_s: {m} x {period_s} s = {n} samples exceeds the memory limit "
                    f"{MAX_PERIOD_SAMPLES} samples"
                )
            return n
        if n > MAX_PERIOD_SAMPLES:
            break
    raise ValueError(
        f"period_s: {period_s} s is no whole number of {dt_s} s samples within "
        f"{MAX_PERIOD_MULTIPLE} periods (or exceeds {MAX_PERIOD_SAMPLES} samples)"
    )


@numba.njit(cache=True)
def rc_step_kernel(e_now, k, n, p, gain, q, e_buf, r_buf, out):  # pragma: no cover - numba
    """Store e(k), compute r(k+p) into the ring ``r_buf``; write r(k..k+p) into ``out``."""
    size = e_buf.shape[0]
    e_buf[k % size] = e_now
    m = (q.shape[0] - 1) // 2
    t = k + p
    acc = 0.0
    for i in range(-m, m + 1):
        ti = t - n + i
        if ti >= 0:
            acc += q[i + m] * e_buf[ti % size]
    prev = r_buf[(t - n) % size] if t >= n else 0.0
    r_buf[t % size] = prev + gain * acc
    for j in range(p + 1):
        out[j] = r_buf[(k + j) % size]


@numba.njit(cache=True)
def track_period_kernel(e_now, k, k_learn, n, track, ring):  # pragma: no cover - numba
    """The stall record in O(1) memory: ``track = [running max |e| of the current period,
    periods completed, min of the periods' maxima before the last len(ring)]`` and ``ring``
    the last ``len(ring)`` periods' maxima (period j at ``ring[j % len(ring)]``)."""
    if k < k_learn:
        return
    a = abs(e_now)
    if a > track[0]:
        track[0] = a
    if (k - k_learn + 1) % n == 0:
        size = ring.shape[0]
        count = int(track[1])
        slot = count % size
        if count >= size and ring[slot] < track[2]:
            track[2] = ring[slot]
        ring[slot] = track[0]
        track[1] = count + 1
        track[0] = 0.0


@numba.njit(cache=True)
def _repetitive_inverse_loop_fused(state, y, window, k, diag):  # pragma: no cover - numba
    """:meth:`RepetitiveController.step` on the inverse-loop base, compiled (same operations,
    same order): the correction, the stall record, then the base's kernel on y_d + r."""
    base, e_buf, r_buf, win, q, rp, track, ring, wbuf, dbase = state
    e = window[0] - y
    k_learn = int(rp[0])
    learned = e if k >= k_learn else 0.0
    rc_step_kernel(learned, k, int(rp[1]), int(rp[2]), rp[3], q, e_buf, r_buf, win)
    track_period_kernel(e, k, k_learn, int(rp[1]), track, ring)
    for j in range(wbuf.shape[0]):
        wbuf[j] = window[j] + win[j]
    u = _zpetc_inverse_loop_fused(base, y, wbuf, k, dbase)
    diag[0] = win[0]
    diag[1] = dbase[2]  # the base's e_um (of y_d + r) overrides the controller's own
    diag[2] = dbase[0]
    diag[3] = dbase[1]
    for i in range(3, 7):
        diag[i + 1] = dbase[i]
    return u


@dataclass(frozen=True)
class RepetitiveParams:
    """Parameters of the repetitive controller (module docstring).

    Attributes
    ----------
    period_s : float or None
        Period of the reference, s (from the catalogue; ``None`` is refused).
    base : ZPETCParams
        The base loop's parameters (:class:`ZPETCFeedforward`, which sees y_d + r); its
        ``limits`` are the command limits.
    gain : float
        Learning gain γ in (0, 2).
    q_taps : tuple of float
        Symmetric FIR taps of the stabilising filter (odd length, sum 1).
    dt_s : float
        Sampling period, s.
    learn_after_s : float
        The error before this time (the start-up transient, not periodic) is not learned.
    stall_patience : int
        Periods over which learning must improve (default 3).
    stall_improvement : float
        Relative improvement that counts (default 0.05).
    stall_error_um : float
        Errors at or below this are not "stalled" (default 0.02 µm = 0.2 % of 10 µm, issue
        13's target for repetitive control: a trial that stops improving above it says so).
    base_feedback : PIParams or None
        ``None``: the open-loop base :class:`ZPETCFeedforward`; else the PI (µm/µm, 1/s) of
        a :class:`~workbench.controllers.zpetc.ZPETCInverseLoopPI` base.
    """

    period_s: float | None
    base: ZPETCParams = field(default_factory=ZPETCParams)
    gain: float = DEFAULT_GAIN
    q_taps: tuple[float, ...] = DEFAULT_Q_TAPS
    dt_s: float = 0.0005
    learn_after_s: float = DEFAULT_LEARN_AFTER_S
    stall_patience: int = 3
    stall_improvement: float = 0.05
    stall_error_um: float = 0.02
    base_feedback: PIParams | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.base, ZPETCParams):
            raise ValueError("base: must be a ZPETCParams")
        if self.base_feedback is not None and not isinstance(self.base_feedback, PIParams):
            raise ValueError("base_feedback: must be a PIParams or None")
        g = check_positive(self.gain, "gain")
        if g >= 2.0:
            raise ValueError(f"gain: must be in (0, 2), got {g}")
        q = as_1d_finite(self.q_taps, "q_taps")
        if q.size % 2 == 0 or not np.allclose(q, q[::-1]) or not math.isclose(q.sum(), 1.0):
            raise ValueError("q_taps: must be symmetric, of odd length and sum to 1")
        check_positive(self.learn_after_s, "learn_after_s", allow_zero=True)
        check_int(self.stall_patience, "stall_patience", minimum=1)
        check_positive(self.stall_improvement, "stall_improvement")
        check_positive(self.stall_error_um, "stall_error_um", allow_zero=True)


class RepetitiveController:
    """Plug-in repetitive controller on a ZPETC base loop (module docstring).

    :attr:`status` reports ``("stalled", reason)`` when learning did not reduce the error
    (:attr:`RepetitiveParams.stall_fraction`), read by the campaign runner into the trial's
    status; ``("ok", "")`` otherwise.
    """

    name = "repetitive"

    def __init__(self, params: RepetitiveParams) -> None:
        if not isinstance(params, RepetitiveParams):
            raise ValueError("params: must be a RepetitiveParams")
        self.params = p = params
        dt_s = check_positive(p.dt_s, "dt_s")
        self.n = period_samples(p.period_s, dt_s)
        self._k_learn = int(round(p.learn_after_s / dt_s))
        self.period_s = float(p.period_s)
        self.gain = float(p.gain)
        self.q = q = np.asarray(p.q_taps, dtype=np.float64)
        if p.base_feedback is None:
            self.base = ZPETCFeedforward(p.base)
        else:
            self.base = ZPETCInverseLoopPI(ZPETCFeedbackParams(p.base, p.base_feedback))
        self.preview = int(self.base.preview)
        if self.n < self.preview + (q.size - 1) // 2:
            raise ValueError(f"period_s: {self.n} samples is shorter than preview + filter")
        size = self.n + self.preview + q.size + 1
        self._e = np.zeros(size)
        self._r = np.zeros(size)
        self._win = np.zeros(self.preview + 1)
        self._track = np.zeros(3)
        self._ring = np.zeros(p.stall_patience)
        self.reset()

    def reset(self) -> None:
        """Forget the learned correction, the period record and the base's state."""
        self._e[:] = 0.0
        self._r[:] = 0.0
        self.base.reset()
        self._err = 0.0
        self._track[:] = (0.0, 0.0, math.inf)
        self._ring[:] = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        """Return the base's u(k) for the corrected reference y_d + r, V."""
        y = float(y_um)
        if not math.isfinite(y):
            raise ValueError(f"y_um: must be finite, got {y_um}")
        yd = np.asarray(yd_preview_um, dtype=np.float64)
        e = float(yd[0]) - y
        learned = e if k >= self._k_learn else 0.0
        rc_step_kernel(
            learned, int(k), self.n, self.preview, self.gain, self.q, self._e, self._r, self._win
        )
        self._err = e
        track_period_kernel(e, int(k), self._k_learn, self.n, self._track, self._ring)
        return self.base.step(y, yd[: self.preview + 1] + self._win, k)

    @property
    def fused_kernel(self):
        """:meth:`kernel` with the inverse-loop base (the variant's default); ``None`` with
        the open-loop base, which has no compiled step (the trial runs the step loop)."""
        return self.kernel if isinstance(self.base, ZPETCInverseLoopPI) else None

    def kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (from the current state; the
        stall record is the controller's own arrays, so :attr:`status` reads the fused run)."""
        from workbench.fused_loop import ControllerKernel

        rp = np.array([float(self._k_learn), float(self.n), float(self.preview), self.gain])
        state = (
            self.base.fused_kernel().state,
            self._e.copy(),
            self._r.copy(),
            self._win.copy(),
            self.q,
            rp,
            self._track,
            self._ring,
            np.zeros(self.preview + 1),
            np.zeros(len(INVERSE_LOOP_DIAGNOSTICS)),
        )
        return ControllerKernel(_repetitive_inverse_loop_fused, state, tuple(self.diagnostics))

    @property
    def status(self) -> tuple[str, str]:
        """``("stalled", reason)`` when none of the last ``stall_patience`` whole periods'
        max errors improved by ``stall_improvement`` on the best period before them while
        above ``stall_error_um``; ``("ok", "")`` otherwise (also with too few periods)."""
        p = self.params
        count = int(self._track[1])
        if count < p.stall_patience + 1:
            return "ok", ""
        recent, best_before = float(self._ring.min()), float(self._track[2])
        last = float(self._ring[(count - 1) % p.stall_patience])
        if last <= p.stall_error_um or recent < (1.0 - p.stall_improvement) * best_before:
            return "ok", ""
        return "stalled", (
            f"repetitive control stopped improving: max |e| {last:.3g} um in period {count}, "
            f"best of the last {p.stall_patience} {recent:.3g} um vs {best_before:.3g} um before"
        )

    @property
    def diagnostics(self) -> dict[str, float]:
        """``r_um`` (reference correction), ``e_um`` and the base's diagnostics."""
        return {"r_um": float(self._win[0]), "e_um": self._err} | dict(self.base.diagnostics)

    def describe(self) -> dict[str, Any]:
        """Parameters for trace metadata."""
        return {
            "controller": self.name,
            "period_s": self.period_s,
            "period_samples": self.n,
            "gain": self.gain,
            "q_taps": self.q.tolist(),
            "stall_patience": self.params.stall_patience,
            "base": self.base.describe(),
        }


def for_reference(name: str, base: ZPETCParams, **kwargs: Any) -> RepetitiveController:
    """A repetitive controller with the period of catalogue reference ``name``."""
    from workbench.reference.catalogue import reference_info

    return RepetitiveController(RepetitiveParams(reference_info(name).period_s, base, **kwargs))


__all__ = [
    "MAX_PERIOD_SAMPLES",
    "RepetitiveController",
    "RepetitiveParams",
    "for_reference",
    "period_samples",
    "rc_step_kernel",
    "track_period_kernel",
]
