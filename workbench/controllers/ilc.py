"""Iterative learning control laws: the update of a feedforward from one trial to the next.

Beyond the thesis (§6.3 future work). The four references of §2.4 are periodic and known in
advance, so a trial can be repeated and the feedforward command learned from the previous
trial's error (Arimoto et al. 1984; Bristow, Tharayil and Alleyne, IEEE CSM 2006, the review
whose notation this follows). With ``u_j`` the command sequence of iteration j and
``e_j = y_d - y_j`` its measured error,

    u_{j+1} = u_j + Q[ L[e_j] ],                                                    (ILC)

where ``Q`` is a **zero-phase** low-pass (a Butterworth filter run forwards and backwards,
:func:`scipy.signal.filtfilt`, cut-off ``q_cutoff_hz``) applied to the update, and ``L`` one
of:

- :class:`PTypeILC` (P/PD type): ``L[e](k) = k_p e(k+d) + k_d (e(k+d) - e(k+d-1))``, d the
  plant delay (the phase lead that makes the law causal on the plant's response).
- :class:`InverseModelILC`: ``L[e] = γ Ĝ⁻¹[e]``, the stable inverse (ZPETC,
  :mod:`workbench.controllers.zpetc`) of an identified linear model Ĝ. For a linear plant G
  the error then contracts at every frequency ω by

      ρ(ω) = |1 - γ Q(ω) G(ω) / Ĝ(ω)|                                   (:func:`contraction`)

  (Bristow et al. 2006, Eq. 18 with Q on the update), i.e. by ``|1 - γ|`` when Ĝ = G, Q = 1.

Q acts on the update, not on ``u_j + L e_j``: filtering the whole command every iteration
re-applies filtfilt's edge transient to the large command each time, and on the simulated
rigs that grew an oscillation at the last samples of the trial. Likewise the error beyond
the end of the trial counts as zero (the last d commands act after the last measurement, so
nothing can be learned for them). Above the Q cut-off nothing is learned and nothing is
forgotten (ρ → 1, never > 1).

The learned command is clipped to the command limits after every update (a projection, the
ILC form of anti-windup on the total command: what the rig cannot apply is never learned).

Defaults (ONE set, both rigs): ``γ = 0.6`` (noise: an exact-model law with gain γ leaves
``√(2/(2-γ))`` × the noise RMS in the measured error, 1.20 × at 0.6, while contracting the
rest by 0.4 per iteration) and, for :class:`InverseModelILC`, **no Q-filter** (Q = 1; the
update is still the zero-phase, non-causal ZPETC filtering of the whole previous error).
The model is a first-order lag with static gain identified on each rig by least squares
(Eqs. 3.2-3.5, :func:`workbench.learning.identify_lag`); the ``arx_models`` of the identify
stage come from the §3.2 1 Hz record, which does not see the driver lag (issue 10). The
P-type law keeps its 950 Hz Q (it has no model to trust at high frequency).

History of the defaults (which rig calibrated what):

1. γ (issue 13, second session), calibration rig the slow rig ``hw/pft1110-slow.toml``
   (τ = 11.9 ms): a sweep γ ∈ {0.5, 0.6, 0.7, 0.8}, all four references, 20 iterations,
   settle 0 s, seeds from 1; criterion: the worst reference's first iteration at ≤ 0.1 %,
   ties to the smaller γ (less noise). It gave 8 / 7 / 7 / 11 iterations, so γ = 0.6, then
   with a 950 Hz Q (the cut-off of the issue's feasibility check, not swept). (Honest note:
   the two structural fixes above and the gain decay of :func:`workbench.learning.learn`
   were made while looking at y_d3 runs on both rigs.)
2. A harmonic gain schedule picked on the slow rig (issue 13, third session; ``python
   benchmarks/bench_learning.py --schedule-sweep``) failed validation on the default rig
   ``hw/pft1110-sim.toml`` and was rejected. With the 950 Hz Q the defaults themselves
   also FAILED the default rig's 1.5 × sensor-floor must-show: final (iteration 20) max
   error / floor 1.36 / 1.51 / 2.08 / 1.41 × for y_d1..y_d4, against 1.08-1.30 × on the slow
   rig.
3. The Q-filter removed (issue 13, fourth session). **Calibration rig for this choice: the
   default rig** (the mechanism was found there); **held-out rig: the slow rig**, run only
   after the choice. The mechanism, from noise-free runs on the default rig (no sensor noise,
   no ADC or DAC quantisation, constant γ; ``benchmarks/bench_learning.py --mechanism``):
   with the 950 Hz Q the y_d3 error stalls at 6.1 nm, all of its power at ≥ 950 Hz and its
   maximum in the last 10 ms of the trial; without Q it falls geometrically to 0.01 nm. A
   digital Butterworth (bilinear) has a zero at Nyquist, so Q blocks learning in 950-1000 Hz,
   where the inverse hysteresis's reversal kinks and the ringing of the initial command's
   last sample (the held reference) put error, and ρ = 1 there keeps it for ever. Removing
   the 5 kHz resonance changes nothing (the residue was not the aliased resonance that an
   earlier note suspected). Robustness without Q follows from the contraction
   ρ(ω) = |1 - γ r G/Ĝ|: the linear dynamics of each rig (driver, stage, sensor) against the
   identified lag keep |arg G/Ĝ| ≤ 1.6° (default), 21° (slow) and 15°
   (``hw/pft1110-fast.toml``) up to Nyquist, with |G/Ĝ| normalised at DC in 0.99-1.04,
   0.68-1.50 and 0.74-1.28; the hysteresis's incremental gain is r ≤ 2.4 (default) and 1.5
   (slow) × Ĝ's DC gain (a0 + Σ weights of the rig file), so γ r |G/Ĝ| ≤ 1.5 and 1.3, below
   2 cos(arg G/Ĝ) = 2.0 and 1.87: ρ < 1 at every frequency. Nothing else changed (γ, the
   gain decay of :func:`workbench.learning.learn`). Also tried on the default rig (seeds
   from 1) and rejected there: a noise-aware gain s_j = P̂/(P̂ + σ²), P̂ = mean(e_j²) - σ²
   (σ² the variance of the floor's record), the averaging gain of a Kalman view; error that
   no law can learn (the first sample, the DAC steps) inflates P̂, and y_d4 ended at 2.13 ×
   the floor. Honest note on the hold-out: the third session's schedule sweep had already
   run Q = none on the slow rig (1.25-1.30 × there), so for "no Q" the slow rig is held out
   from this choice but not unseen.

   Outcome (docs/learning.md): the slow rig (held out) passes, 1.05-1.26 × the floor at
   iteration 20. The default rig reaches 1.28 / 1.51 / 1.36 / 1.33 × (seeds 1-20), so issue 13's
   1.5 × target is NOT met there at y_d2 (nor at y_d2 and y_d3 by the learning stage's own 12
   iterations: 1.63 / 1.52 ×): y_d3 is fixed, and the rest is the 16-bit DAC (2.29 mV, about 0.9
   nm RMS of quantisation error at the hysteresis's gain; the floor, measured at rest, has the
   DAC code fixed): without DAC quantisation the same law gives 1.08-1.27 × (y_d2 1.17 ×;
   `bench_learning.py --mechanism`). Noise accumulation is not the limit: a constant γ would
   leave an error RMS of √(2/(2 - γ r G/Ĝ)) × the noise RMS, 1.45-1.51 × measured on the default
   rig with the DAC off (r up to 2.4), and the gain decay brings it to 1.06-1.07 ×.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import butter, filtfilt

from workbench.controllers.zpetc import zpetc_filter, zpetc_sequence
from workbench.ident.arx import ARXModel
from workbench.validation import as_1d_finite, check_int, check_positive

#: Defaults of the learning laws (module docstring: γ tuned on the slow rig; the inverse-model
#: law's Q removed on the default rig and validated on the slow rig).
DEFAULT_GAIN = 0.6
#: The P-type law's γ (its default k_p = γ / 1.2 µm/V; not re-tuned: the comparison law).
DEFAULT_P_GAIN = 0.5
#: The P-type law's Q cut-off (and :class:`QFilter`'s default).
DEFAULT_Q_CUTOFF_HZ = 950.0
#: The inverse-model law's Q cut-off: none (module docstring, item 3).
DEFAULT_INVERSE_Q_CUTOFF_HZ = None
DEFAULT_Q_ORDER = 4


@dataclass(frozen=True)
class QFilter:
    """Zero-phase Butterworth low-pass ``Q`` (forwards and backwards: |Q| = |H|², phase 0).

    ``cutoff_hz = None`` or at/above Nyquist disables it (Q = 1).
    """

    cutoff_hz: float | None = DEFAULT_Q_CUTOFF_HZ
    order: int = DEFAULT_Q_ORDER
    dt_s: float = 0.0005

    def __post_init__(self) -> None:
        if self.cutoff_hz is not None:
            check_positive(self.cutoff_hz, "q_cutoff_hz")
        check_int(self.order, "q_order", minimum=1)
        check_positive(self.dt_s, "dt_s")

    @property
    def active(self) -> bool:
        return self.cutoff_hz is not None and self.cutoff_hz < 0.5 / self.dt_s

    def _ba(self) -> tuple[np.ndarray, np.ndarray]:
        return butter(self.order, self.cutoff_hz, fs=1.0 / self.dt_s)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Filter ``x`` with zero phase (scipy filtfilt, odd padding)."""
        if not self.active:
            return np.asarray(x, dtype=np.float64).copy()
        b, a = self._ba()
        return filtfilt(b, a, x)

    def gain(self, omega_rad: ArrayLike) -> np.ndarray:
        """|Q(ω)| at ``omega_rad`` (rad/sample): the squared Butterworth magnitude."""
        w = np.asarray(omega_rad, dtype=np.float64)
        if not self.active:
            return np.ones_like(w)
        b, a = self._ba()
        zi = np.exp(-1j * w)
        h = np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)
        return np.abs(h) ** 2


def _clip(u: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    return np.clip(u, limits[0], limits[1])


def _advance(e: np.ndarray, d: int) -> np.ndarray:
    """``e(k+d)``; zero beyond the end (the last d commands act after the trial: no update)."""
    if d == 0:
        return e.copy()
    return np.concatenate([e[d:], np.zeros(d)])


@dataclass(frozen=True)
class PTypeILC:
    """P/PD-type law ``u_{j+1} = Q[u_j + k_p e_j(k+d) + k_d Δe_j(k+d)]`` (module docstring).

    ``k_p`` in V/µm: a guessed gain, not a model (default ``γ_P / 1.2 µm/V``, γ_P = 0.5,
    1.2 µm/V the static gain of Table 2.1's PI model). ``k_d`` (V/µm) adds the derivative
    term (PD type; default 0).
    """

    kp_V_per_um: float = DEFAULT_P_GAIN / 1.2
    kd_V_per_um: float = 0.0
    delay: int = 1
    q: QFilter = field(default_factory=QFilter)
    limits: tuple[float, float] = (-30.0, 120.0)
    name: str = "ilc_p"

    def initial(self, yd_um: np.ndarray) -> np.ndarray:
        """The first iteration's command: the P-law applied to the reference (u_0 = 0)."""
        return self.update(np.zeros_like(yd_um), yd_um)

    def update(self, u_V: np.ndarray, e_um: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """``u_{j+1}`` from ``u_j`` and ``e_j`` (same length); ``scale`` multiplies the gains."""
        e = _advance(as_1d_finite(e_um, "e_um"), self.delay)
        de = np.diff(e, prepend=e[0])
        step = self.kp_V_per_um * e + self.kd_V_per_um * de
        return _clip(u_V + self.q.apply(scale * step), self.limits)

    def describe(self) -> dict[str, Any]:
        return {
            "law": self.name,
            "kp_V_per_um": self.kp_V_per_um,
            "kd_V_per_um": self.kd_V_per_um,
            "delay": self.delay,
            "q_cutoff_hz": self.q.cutoff_hz,
            "q_order": self.q.order,
        }


@dataclass(frozen=True)
class InverseModelILC:
    """Inverse-model law ``u_{j+1} = u_j + Q[γ Ĝ⁻¹ e_j]`` with ZPETC as the stable inverse.

    ``q`` defaults to no filter (Q = 1, :data:`DEFAULT_INVERSE_Q_CUTOFF_HZ`; module
    docstring, item 3); pass ``QFilter(950.0)`` for the earlier default.
    """

    model: ARXModel
    gain: float = DEFAULT_GAIN
    q: QFilter = field(default_factory=lambda: QFilter(DEFAULT_INVERSE_Q_CUTOFF_HZ))
    limits: tuple[float, float] = (-30.0, 120.0)
    name: str = "ilc_inverse"

    def __post_init__(self) -> None:
        if not isinstance(self.model, ARXModel):
            raise ValueError("model: must be an ARXModel")
        g = check_positive(self.gain, "gain")
        if g >= 2.0:
            raise ValueError(f"gain: must be in (0, 2) for |1 - gain| < 1, got {g}")

    def inverse(self, e_um: np.ndarray, future: str = "zero") -> np.ndarray:
        """``Ĝ⁻¹ e`` by ZPETC (non-causal by the preview; zero phase if Ĝ has NMP zeros).

        Beyond the end the error is taken as zero (not measured; the last ``preview``
        commands act after the trial), so those commands are never updated from it.
        """
        return zpetc_sequence(zpetc_filter(self.model), e_um, future=future)

    def initial(self, yd_um: np.ndarray) -> np.ndarray:
        """The first iteration's command: the full model inverse of the reference."""
        return _clip(self.q.apply(self.inverse(yd_um, future="hold")), self.limits)

    def update(self, u_V: np.ndarray, e_um: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """``u_{j+1}`` from ``u_j`` and ``e_j``; ``scale`` multiplies ``γ``."""
        e = as_1d_finite(e_um, "e_um")
        return _clip(u_V + self.q.apply(scale * self.gain * self.inverse(e)), self.limits)

    def describe(self) -> dict[str, Any]:
        return {
            "law": self.name,
            "gain": self.gain,
            "model_a": list(self.model.a),
            "model_b": list(self.model.b),
            "model_nk": self.model.nk,
            "model_source": self.model.source,
            "q_cutoff_hz": self.q.cutoff_hz,
            "q_order": self.q.order,
        }


def frequency_response(model: ARXModel, omega_rad: ArrayLike) -> np.ndarray:
    """``G(e^{jω})`` of an ARX model (Eq. 3.1) at ``omega_rad`` (rad/sample)."""
    w = np.asarray(omega_rad, dtype=np.float64)
    zi = np.exp(-1j * w)
    num = np.polyval(np.asarray(model.b)[::-1], zi) * zi ** int(model.nk)
    den = np.polyval(np.concatenate([[1.0], model.a])[::-1], zi)
    return num / den


def contraction(law: InverseModelILC, plant: ARXModel, omega_rad: ArrayLike) -> np.ndarray:
    """Predicted per-iteration error contraction ρ(ω) = |1 - γ Q G/Ĝ| on a linear plant."""
    w = np.asarray(omega_rad, dtype=np.float64)
    ratio = frequency_response(plant, w) / frequency_response(law.model, w)
    return np.abs(1.0 - law.gain * law.q.gain(w) * ratio)


__all__ = [
    "DEFAULT_GAIN",
    "DEFAULT_INVERSE_Q_CUTOFF_HZ",
    "DEFAULT_Q_CUTOFF_HZ",
    "InverseModelILC",
    "PTypeILC",
    "QFilter",
    "contraction",
    "frequency_response",
]
