"""Before a trial on a bench: is the controller's closed loop stable on the identified model?

The check closes each controller's loop around an identified ARX model (Eqs. 3.1–3.2, ``y(k) =
−Σ a_i y(k−i) + Σ b_j u(k−nk−j+1)``; by default the output-error refinement of the §3.2
least-squares fit, ERRATA 3, identified on the bench's own measurement) and measures how a
small perturbation of the loop grows or decays: the **spectral radius of the loop linearised
about the trial's trajectory**. The controller is built as for the trial, with its command
limits widened so that the check sees the control law and not the saturation; two runs from
``reset`` follow the trial's reference, one with the model's output perturbed by ``delta_um``
at sample ``K0``, and the envelope of their difference (|Δy| + |Δu|, block maxima) decays like
ρᵏ. For a linear time-invariant controller ρ is the largest closed-loop pole modulus (the PI
loop of §3.4 on Table 3.1: 0.973, ERRATA 4; with the literal per-sample K_i: ≈ 45). The method
needs nothing from the controller but its step, so it covers the adaptive and learning
controllers too (for those it is the loop frozen around the trajectory, not a proof).

Two margins are measured the same way: the **gain margin** (the factor on the model's gain
``b`` at which ρ reaches 1, bisected on a log scale up to 40 dB) and the **delay margin** (the
extra samples of input delay the loop tolerates before ρ reaches 1, up to 20 samples: the
late ticks of a network bench are such delays). A case with ρ ≥ 1 is refused on the bench
unless forced.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workbench.controllers.base import CommandLimits, Controller
from workbench.ident.arx import ARXModel

__all__ = ["WIDE_LIMITS", "LoopCheck", "check_loop", "loop_spectral_radius"]

#: The command limits a controller is built with for the check: wide enough that no command
#: of a run that has not escaped (|y| ≤ 1e150 µm) saturates.
WIDE_LIMITS = CommandLimits(-1e200, 1e200)

#: Sample of the measurement impulse (after the trial's first 0.1 s at 0.5 ms).
K0 = 200
#: Samples after the impulse over which the envelope is fitted.
N_AFTER = 600
#: Block length of the envelope (its maxima smooth oscillating modes), samples.
BLOCK = 5
#: Largest gain factor tried (40 dB) and largest extra delay tried, samples.
MAX_GAIN = 100.0
MAX_DELAY = 20


@dataclass(frozen=True)
class LoopCheck:
    """The model-based check of one case: stability and margins of its linearised loop."""

    case_id: str
    model: str
    spectral_radius: float
    gain_margin_dB: float
    delay_margin_samples: int

    @property
    def stable(self) -> bool:
        """ρ < 1: a perturbation decays."""
        return self.spectral_radius < 1.0

    def line(self) -> str:
        """One line for the log: ρ, the margins, the verdict."""
        gm = (
            f"> {20 * math.log10(MAX_GAIN):.0f} dB"
            if math.isinf(self.gain_margin_dB)
            else f"{self.gain_margin_dB:.1f} dB"
        )
        dm = (
            f"> {MAX_DELAY}"
            if self.delay_margin_samples > MAX_DELAY
            else str(self.delay_margin_samples)
        )
        verdict = "stable" if self.stable else "UNSTABLE"
        return (
            f"{self.case_id}: linearised loop on ARX '{self.model}': spectral radius "
            f"{self.spectral_radius:.4g} ({verdict}), gain margin {gm}, delay margin {dm} samples"
        )


def _run(
    make_controller: Callable[[], Controller],
    model: ARXModel,
    yd: np.ndarray,
    gain: float,
    delay: int,
    impulse: float,
) -> tuple[np.ndarray, int | None]:
    """|y| + |u| of one closed-loop run from ``reset`` (the model's output perturbed by
    ``impulse`` at :data:`K0`) and the sample where it escaped (|y| > 1e150), if it did."""
    n = min(len(yd), K0 + N_AFTER)
    a = np.asarray(model.a, dtype=float)
    b = gain * np.asarray(model.b, dtype=float)
    lag = model.nk + delay
    ctrl = make_controller()
    ctrl.reset()
    preview = int(ctrl.preview)
    yd_pad = np.concatenate([yd, np.full(preview, yd[-1])]) if preview else yd
    y = np.zeros(n + 1)
    u = np.zeros(n)
    with np.errstate(all="ignore"):
        for k in range(n):
            if k == K0:
                y[k] += impulse  # a perturbation of the plant's output (its state)
            u[k] = float(ctrl.step(y[k], yd_pad[k : k + preview + 1], k))
            # y(k+1) = -Σ a_i y(k+1-i) + Σ b_j u(k+1-lag-j+1)   (Eq. 3.1, extra delay)
            acc = 0.0
            for i, ai in enumerate(a, start=1):
                if k + 1 - i >= 0:
                    acc -= ai * y[k + 1 - i]
            for j, bj in enumerate(b, start=1):
                m = k + 1 - lag - j + 1
                if m >= 0:
                    acc += bj * u[m]
            y[k + 1] = acc
            if not (math.isfinite(acc) and math.isfinite(u[k])) or abs(acc) > 1e150:
                return np.stack([y[: k + 1], u[: k + 1]]), k
    return np.stack([y[:n], u]), None


def loop_spectral_radius(
    make_controller: Callable[[], Controller],
    model: ARXModel,
    yd: np.ndarray,
    *,
    gain: float = 1.0,
    delay: int = 0,
    delta_um: float = 1e-6,
) -> float:
    """ρ of the loop of ``make_controller()`` on ``model`` (gain × b, ``delay`` extra
    samples), linearised about the trajectory on reference ``yd`` (µm).

    The envelope d = |Δy| + |Δu| of the perturbed run against the nominal one, as block
    maxima m_j (blocks of :data:`BLOCK` samples) between the numerical floor (1e-9 of the
    impulse) and 1e4 times the impulse, gives log ρ as the slope of log m_j (least squares,
    the first block left out as the fast modes' transient). A difference that leaves that
    band within two blocks gives ρ = (d(k)/δ)^(1/k) at the escaping sample. A nominal run
    that itself escapes (|y| > 1e150) is unstable about any trajectory: ρ is its growth per
    sample over its last :data:`BLOCK` × 2 samples.
    """
    nominal, escaped = _run(make_controller, model, yd, gain, delay, 0.0)
    if escaped is not None:
        env = np.abs(nominal).sum(axis=0)
        k0 = max(escaped - 2 * BLOCK, 0)
        lo = max(float(env[k0]), 1e-300)
        return float(math.exp(math.log(max(float(env[escaped]), lo) / lo) / max(escaped - k0, 1)))
    perturbed, _ = _run(make_controller, model, yd, gain, delay, delta_um)
    n = min(nominal.shape[1], perturbed.shape[1])
    d = np.abs(perturbed[:, :n] - nominal[:, :n]).sum(axis=0)[K0:]
    if perturbed.shape[1] < nominal.shape[1]:  # the perturbed run escaped: growth to there
        d = np.append(d, np.inf)
    d = np.where(np.isfinite(d), d, 1e300)
    lo, hi = 1e-9 * delta_um, 1e4 * delta_um
    nb = len(d) // BLOCK
    m = d[: nb * BLOCK].reshape(nb, BLOCK).max(axis=1)
    k_hi = np.flatnonzero(m > hi)
    if k_hi.size and k_hi[0] <= 2:  # grows fast: from the impulse to the escaping sample
        k = max(int(np.flatnonzero(d > hi)[0]), 1)
        return float(math.exp(math.log(float(d[k]) / delta_um) / k))
    end = int(k_hi[0]) if k_hi.size else nb
    usable = [j for j in range(1, end) if m[j] > lo]
    if len(usable) < 2:
        return 0.0  # decayed below the floor within two blocks: deadbeat-fast
    j = np.asarray(usable, dtype=float)
    slope = np.polyfit(j * BLOCK, np.log(m[usable]), 1)[0]
    return float(math.exp(slope))


def check_loop(
    case_id: str,
    make_controller: Callable[[], Controller],
    model: ARXModel,
    model_label: str,
    yd: np.ndarray,
) -> LoopCheck:
    """ρ, gain margin and delay margin of one case's loop on ``model`` (module docstring)."""
    rho = loop_spectral_radius(make_controller, model, yd)
    gm_db, dm = -math.inf, 0
    if rho < 1.0:
        lo_g, hi_g = 1.0, MAX_GAIN
        if loop_spectral_radius(make_controller, model, yd, gain=hi_g) < 1.0:
            gm_db = math.inf
        else:
            for _ in range(8):  # bisection on log g
                mid = math.sqrt(lo_g * hi_g)
                if loop_spectral_radius(make_controller, model, yd, gain=mid) < 1.0:
                    lo_g = mid
                else:
                    hi_g = mid
            gm_db = 20 * math.log10(math.sqrt(lo_g * hi_g))
        dm = MAX_DELAY + 1
        for extra in range(1, MAX_DELAY + 1):
            if loop_spectral_radius(make_controller, model, yd, delay=extra) >= 1.0:
                dm = extra - 1
                break
    return LoopCheck(case_id, model_label, rho, gm_db, dm)
