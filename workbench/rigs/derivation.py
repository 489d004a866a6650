"""Fixed procedures that derive the simulated bench's driver and hysteresis (issue 10).

Table 6.1 is held out: no rig parameter is chosen by looking at it. The default rig file
``hw/pft1110-sim.toml`` takes its driver resistance and its hysteresis scale from the
procedures below, run on the rig itself; ``tests/test_rig_derivation.py`` re-runs them on the
file and checks that the file holds what they give. The procedures were written down (and
committed) before any Table 6.1 result on the derived rig was computed.

Evidence and procedures
-----------------------
**Hysteresis, Table 1.1 (15 ± 3 %).** :func:`loop_width`: one sine of the §2.2 excitation's
first-cycle amplitude and centre (22 V about +1.1 V, relative to the 30 V offset, §2.4), at
0.1 Hz (quasi-static), sampled at the rig's period; three cycles from the centred rest, the
second cycle (minimum to minimum) is measured. The width is the largest vertical distance
between the ascending and the descending branch as % of the output range of that cycle
(max − min), the gain is output range / input range
(:func:`workbench.rigs.sim.loop_width_percent`). Sensor noise, ADC and DAC quantisation are
off. At 0.1 Hz the driver lag adds less than 1 point to the width for any τ ≤ 12 ms (0.8
point at τ = 11.9 ms, 0.01 point at τ ≤ 0.2 ms; :func:`driver_lag_width_points` measures it);
creep is part of the actuator and stays on. Reading: the width is taken on the thesis's own
operating range (the §2.2 loop of Fig. 2.4), not over 0–150 V, which Table 1.1 does not
state; over 0–150 V the same truth is narrower (the report quotes both).

:func:`derive_hysteresis` scales the truth's rate-independent hysteresis inside one family:
the play weights μ_i = s·μ⁰_i of the smooth density μ⁰(r) ∝ exp(−r / 6 V)
(:data:`BASE_THRESHOLDS_V`, :data:`BASE_WEIGHTS_UM_PER_V`, the earlier rig's density; the
r = 0 operator is the identity, so it is part of the linear term), and the linear term a0.
Two conditions fix (s, a0): the width equals the target (15 %; 12 % and 18 % are the ends of
Table 1.1's interval) and the gain equals Table 3.1's DC gain with a₂ = −0.01666,
1.191 µm/V (ERRATA 2; Table 2.1 averages ≈ 1.2 µm/V over the same range). Nested Brent root
finding: a0 for the gain at each s, then s for the width. The stroke (Table 1.1: ≥ 83 µm) is
checked, not fitted.

**Driver, §3.4 Ziegler–Nichols.** :func:`ultimate_gain` closes a pure P loop
u(k) = K·(r − y(k)) on the rig exactly as :func:`workbench.trials.run_trial` does (the rig's
``step`` returns y one period after u(k)), with a reference step r = :data:`KU_STEP_UM`
(0.1 µm) from rest, sensor noise, ADC and DAC quantisation off (a quantised loop has limit
cycles that are not the loop's stability), for :data:`KU_SAMPLES` samples. The oscillation
is the first difference d(k) = y(k) − y(k−1) (it removes the P loop's offset and the creep
level); the loop **grows** when the largest |d| of the last quarter exceeds that of the third
quarter, or when the command leaves ±:data:`KU_ABORT_V` (a stable P loop on a 0.1 µm step
never commands 25 V below K = 250). K_u is found by doubling K from 0.5 until the loop grows,
then bisection to a relative width of :data:`KU_REL_TOL`. P_u is measured at the stable end
of the final bracket from the sign changes of d over the second half (two per period).
The amplitude matters because the hysteresis makes the loop amplitude dependent: with the
0.1 µm step the drive stays inside the smallest play threshold (1.5 V), so K_u is the
small-signal ultimate gain, the one at which a Z–N experiment sees the oscillation start
from small perturbations; on the derived rig it is 2.058–2.063 for steps of 0.01–1 µm
and falls to 1.64 for 3 µm. :func:`ultimate_gain` is checked against a linear first-order lag
(K_u = (1 + a)/b, P_u = 2 samples) and the same lag with one more sample of delay
(K_u = 1/b, P_u = 2π / arccos(a/2) samples, Jury) in tests/test_rig_derivation.py.

:func:`derive_driver_R` bisects the driver output resistance R (C = 10.8 µF, Table 1.1;
τ = R·C) on [0, :data:`R_MAX_OHM`] to :data:`R_TOL_OHM` so that K_u(R) equals the target.
K_u rises with R. When even the ideal driver (R = 0) has K_u above the target, the
procedure returns R = 0 and says so (``at_bound``).

The evidence for the target: K_p = 0.926 (§3.4) with the Z–N PI rule K_p = 0.45·K_u gives
K_u = 2.058 (:func:`ku_targets`, the derived point). The thesis adds "and by trial and
error", so the interval is the spread of Z–N's own rules applied both ways: the P rule
K_p = 0.5·K_u gives K_u = 1.852, and the same ratio (0.5 / 0.45) the other way gives
K_u = 2.286. K_i is not evidence: with Z–N's T_i = P_u / 1.2, K_i = 1819 /s would need
P_u = 1.2·K_p / K_i = 0.61 ms, shorter than the two samples (1 ms) of the fastest
oscillation a loop sampled at 0.5 ms can have.

**Coupling.** The width at 0.1 Hz hardly depends on R, while K_u depends on the hysteresis
(its small-signal gain is the linear term a0 times the envelope slope). :func:`derive_rig`
therefore alternates: the hysteresis at the current R, then R for the target, until R moves
by less than the bisection tolerance.

**I/O delay.** Not derived: the rig's ``io_delay_samples`` (whole periods beyond the one
of Eq. (3.2), u(k) acts on y(k+1)) keeps its cited value 0, since the AIO board converts at
up to 500 kHz (§1.6), so any further command-to-measurement delay is below 2 µs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from workbench.rigs.sim import BenchParams, SimulatedBench, loop_width_percent, stroke_um
from workbench.validation import check_positive

__all__ = [
    "BASE_THRESHOLDS_V",
    "BASE_WEIGHTS_UM_PER_V",
    "DerivedRig",
    "DriverDerivation",
    "HysteresisScale",
    "UltimateGain",
    "derive_driver_R",
    "derive_hysteresis",
    "derive_rig",
    "driver_lag_width_points",
    "gain_target_um_per_V",
    "ku_targets",
    "loop_width",
    "quiet",
    "scaled_hysteresis",
    "ultimate_gain",
    "ultimate_gain_of",
]

#: Play thresholds of the truth hysteresis (absolute drive, V), r > 0 (the r = 0 operator is
#: the identity and belongs to the linear term a0).
BASE_THRESHOLDS_V = (1.5, 3.0, 5.0, 7.5, 10.5, 14.0, 18.0, 23.0, 30.0, 40.0, 55.0)
#: Shape of the hysteresis density μ⁰(r) ∝ exp(−r / 6 V) on those thresholds, µm/V (the
#: earlier rig's weights; :func:`derive_hysteresis` scales them by s).
BASE_WEIGHTS_UM_PER_V = (
    0.1667,
    0.1298,
    0.093,
    0.0613,
    0.0372,
    0.0208,
    0.0107,
    0.0046,
    0.0014,
    0.0003,
    0.0001,
)

#: Loop-width measurement (Table 1.1): §2.2 first-cycle amplitude and centre, quasi-static.
WIDTH_AMPLITUDE_V = 22.0
WIDTH_CENTRE_V = 1.1
WIDTH_FREQUENCY_HZ = 0.1
#: Table 1.1: hysteresis 15 ± 3 %.
WIDTH_TARGETS_PERCENT = (12.0, 15.0, 18.0)

#: P-loop test (§3.4 Z–N): step, record length, abort band, bisection tolerance.
KU_STEP_UM = 0.1
KU_SAMPLES = 1000
KU_ABORT_V = 25.0
KU_REL_TOL = 1e-3
#: Bisection on the driver resistance.
R_MAX_OHM = 2000.0
R_TOL_OHM = 0.05
#: Z–N ratios K_p / K_u: PI rule (derived point) and P rule (interval end).
ZN_PI_RATIO = 0.45
ZN_P_RATIO = 0.5


def ku_targets() -> tuple[float, float, float]:
    """(low, centre, high) ultimate gains from §3.4's K_p = 0.926 (module docstring).

    centre = K_p / 0.45 (Z–N PI rule), low = K_p / 0.5 (Z–N P rule), high = centre·0.5/0.45.
    """
    from workbench.reference.catalogue import thesis_number

    kp = thesis_number("pi_gains_kp")
    centre = kp / ZN_PI_RATIO
    return kp / ZN_P_RATIO, centre, centre * ZN_P_RATIO / ZN_PI_RATIO


def gain_target_um_per_V() -> float:
    """Table 3.1's DC gain (b₁ + b₂)/(1 + a₁ + a₂) with a₂ = −0.01666 (ERRATA 2), µm/V."""
    from workbench.reference import load_table

    t = load_table("table_3_1_arx").set_index("parameter")["value"]
    b1, b2, a1, a2 = (float(t[k]) for k in ("b1", "b2", "a1", "a2"))
    return (b1 + b2) / (1.0 + a1 - abs(a2))


def quiet(params: BenchParams) -> BenchParams:
    """``params`` with sensor noise, ADC and DAC quantisation off (for the derivations)."""
    return params.replace(sensor_noise_um=0.0, adc_lsb_um=0.0, dac_bits=0)


# ------------------------------------------------------------------ Z–N ultimate gain
@dataclass(frozen=True)
class UltimateGain:
    """Result of :func:`ultimate_gain`.

    Attributes
    ----------
    k_u : float
        Ultimate gain, V/µm (centre of the final bracket).
    p_u_s, p_u_samples : float
        Ultimate period, s and samples (NaN if the loop grew at the first gain tried).
    n_evaluations : int
        P-loop runs made.
    """

    k_u: float
    p_u_s: float
    p_u_samples: float
    n_evaluations: int


def _p_loop(rig: Any, gain: float, step_um: float, n: int) -> np.ndarray | None:
    """y(0..n) of u(k) = K (r − y(k)) from rest; None once |u| leaves the abort band."""
    y = float(rig.reset(0))
    out = np.empty(n + 1)
    out[0] = y
    for k in range(n):
        u = gain * (step_um - y)
        if abs(u) > KU_ABORT_V:
            return None
        y = float(rig.step(u))
        out[k + 1] = y
    return out


def _grows(y: np.ndarray | None) -> bool:
    if y is None:
        return True
    d = np.abs(np.diff(y))
    q = d.shape[0] // 4
    return bool(d[3 * q :].max() > d[2 * q : 3 * q].max())


def _period_samples(y: np.ndarray) -> float:
    d = np.diff(y)
    half = d[d.shape[0] // 2 :]
    s = np.sign(half)
    s = s[s != 0]
    changes = int(np.count_nonzero(s[1:] != s[:-1]))
    return 2.0 * s.shape[0] / changes if changes else math.inf


def ultimate_gain(
    rig: Any,
    *,
    step_um: float = KU_STEP_UM,
    n_samples: int = KU_SAMPLES,
    rel_tol: float = KU_REL_TOL,
    k_max: float = 1e4,
) -> UltimateGain:
    """Ultimate gain K_u and period P_u of the P loop on ``rig`` (§3.4; module docstring).

    Parameters
    ----------
    rig : Rig
        ``reset(seed) -> y_um`` and ``step(u_V) -> y_um`` one period later; ``dt_s``.
    step_um : float
        Reference step, µm (default 0.1 µm).
    n_samples : int
        Samples per loop run (default 1000 = 0.5 s at 0.5 ms).
    rel_tol : float
        Relative width of the final bracket on K.
    k_max : float
        Give up (``ValueError``) when the loop is still stable at this gain, V/µm.
    """
    check_positive(step_um, "step_um")
    runs = 0
    lo, hi = 0.0, 0.5
    y_lo = None
    while True:
        y = _p_loop(rig, hi, step_um, n_samples)
        runs += 1
        if _grows(y):
            break
        lo, y_lo = hi, y
        hi *= 2.0
        if hi > k_max:
            raise ValueError(f"rig: the P loop is still stable at K = {k_max:g} V/um")
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        y = _p_loop(rig, mid, step_um, n_samples)
        runs += 1
        if _grows(y):
            hi = mid
        else:
            lo, y_lo = mid, y
    p_samples = _period_samples(y_lo) if y_lo is not None else math.nan
    dt = float(getattr(rig, "dt_s", math.nan))
    return UltimateGain(0.5 * (lo + hi), p_samples * dt, p_samples, runs)


def ultimate_gain_of(params: BenchParams, **kw) -> UltimateGain:
    """:func:`ultimate_gain` on a quiet :class:`SimulatedBench` of ``params``."""
    return ultimate_gain(SimulatedBench(quiet(params)), **kw)


@dataclass(frozen=True)
class DriverDerivation:
    """Result of :func:`derive_driver_R`: R (Ω), τ = R·C (s), the target, K_u at R, and
    whether R sits on the R = 0 bound."""

    R_ohm: float
    tau_s: float
    k_u_target: float
    ultimate: UltimateGain
    at_bound: bool


def derive_driver_R(
    params: BenchParams,
    k_u_target: float,
    *,
    r_max_ohm: float = R_MAX_OHM,
    r_tol_ohm: float = R_TOL_OHM,
) -> DriverDerivation:
    """Driver resistance whose rig has ultimate gain ``k_u_target`` (bisection on R).

    R = 0 with ``at_bound=True`` when the ideal driver's K_u already exceeds the target.
    """
    check_positive(k_u_target, "k_u_target")

    def ku(r: float) -> UltimateGain:
        return ultimate_gain_of(params.replace(driver_R_ohm=r))

    at0 = ku(0.0)
    if at0.k_u >= k_u_target:
        return DriverDerivation(0.0, 0.0, k_u_target, at0, True)
    lo, hi = 0.0, r_max_ohm
    if ku(hi).k_u < k_u_target:
        raise ValueError(f"k_u_target: {k_u_target:g} not reached with R <= {r_max_ohm:g} ohm")
    while hi - lo > r_tol_ohm:
        mid = 0.5 * (lo + hi)
        if ku(mid).k_u < k_u_target:
            lo = mid
        else:
            hi = mid
    r = 0.5 * (lo + hi)
    return DriverDerivation(r, r * params.capacitance_uF * 1e-6, k_u_target, ku(r), False)


# ------------------------------------------------------------------ Table 1.1 hysteresis
def loop_width(
    params: BenchParams, frequency_Hz: float = WIDTH_FREQUENCY_HZ
) -> tuple[float, float]:
    """(width %, gain µm/V) of the Table 1.1 measurement (module docstring) on ``params``."""
    f = check_positive(frequency_Hz, "frequency_Hz")
    dt = params.dt_s
    n = int(round(3.0 / f / dt))
    t = np.arange(n) * dt
    u = WIDTH_CENTRE_V + WIDTH_AMPLITUDE_V * np.sin(2.0 * math.pi * f * t + 1.5 * math.pi)
    bench = SimulatedBench(quiet(params))
    bench.reset(0)
    y, _ = bench.simulate(u)
    return loop_width_percent(u, y, dt, t0_s=1.0 / f, t1_s=2.0 / f)


def driver_lag_width_points(params: BenchParams) -> float:
    """What the driver lag adds to the :func:`loop_width` width, percentage points."""
    return loop_width(params)[0] - loop_width(params.replace(driver_R_ohm=0.0))[0]


def scaled_hysteresis(params: BenchParams, s: float, a0_um_per_V: float) -> BenchParams:
    """``params`` with weights s·μ⁰ on :data:`BASE_THRESHOLDS_V` and linear term a0."""
    w = tuple(float(s) * w0 for w0 in BASE_WEIGHTS_UM_PER_V)
    return params.replace(
        thresholds_V=BASE_THRESHOLDS_V, weights_um_per_V=w, a0_um_per_V=float(a0_um_per_V)
    )


@dataclass(frozen=True)
class HysteresisScale:
    """Result of :func:`derive_hysteresis`: scale s, linear term a0 and what they give."""

    s: float
    a0_um_per_V: float
    width_percent: float
    gain_um_per_V: float
    stroke_um: float


def derive_hysteresis(
    params: BenchParams,
    width_percent: float = 15.0,
    gain_um_per_V: float | None = None,
    *,
    s_bracket: tuple[float, float] = (0.5, 3.0),
    xtol: float = 1e-6,
) -> HysteresisScale:
    """(s, a0) giving ``width_percent`` at ``gain_um_per_V`` (default Table 3.1's DC gain)."""
    check_positive(width_percent, "width_percent")
    g_target = gain_target_um_per_V() if gain_um_per_V is None else gain_um_per_V

    def a0_for(s: float) -> float:
        return brentq(
            lambda a0: loop_width(scaled_hysteresis(params, s, a0))[1] - g_target,
            0.0,
            2.0,
            xtol=xtol,
        )

    def width_minus_target(s: float) -> float:
        return loop_width(scaled_hysteresis(params, s, a0_for(s)))[0] - width_percent

    s = brentq(width_minus_target, *s_bracket, xtol=xtol)
    a0 = a0_for(s)
    p = scaled_hysteresis(params, s, a0)
    w, g = loop_width(p)
    return HysteresisScale(s, a0, w, g, stroke_um(p))


# ------------------------------------------------------------------ both together
@dataclass(frozen=True)
class DerivedRig:
    """Result of :func:`derive_rig`: the parameters and the numbers behind them."""

    params: BenchParams
    hysteresis: HysteresisScale
    driver: DriverDerivation
    width_lag_points: float


def derive_rig(
    params: BenchParams,
    k_u_target: float,
    width_percent: float = 15.0,
    *,
    max_rounds: int = 4,
    progress: Callable[[str], None] | None = None,
) -> DerivedRig:
    """Alternate the hysteresis (at the current R) and R (for ``k_u_target``) until R moves
    by less than :data:`R_TOL_OHM` (at most ``max_rounds`` rounds)."""
    say = progress or (lambda _msg: None)
    p = params
    for _ in range(max_rounds):
        hyst = derive_hysteresis(p, width_percent)
        p = scaled_hysteresis(p, hyst.s, hyst.a0_um_per_V)
        say(f"hysteresis: s = {hyst.s:.5f}, a0 = {hyst.a0_um_per_V:.5f} um/V")
        drv = derive_driver_R(p, k_u_target)
        say(f"driver: R = {drv.R_ohm:.3f} ohm (K_u = {drv.ultimate.k_u:.4f})")
        moved = abs(drv.R_ohm - p.driver_R_ohm)
        p = p.replace(driver_R_ohm=drv.R_ohm)
        if moved < R_TOL_OHM:
            break
    return DerivedRig(p, hyst, drv, driver_lag_width_points(p))
