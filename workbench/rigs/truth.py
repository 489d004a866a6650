"""The truth model of the simulated PFT-1110 bench: one numba kernel for every sample.

The simulator is deliberately *not* the controllers' own model (Table 2.1's PI model or
Table 3.1's ARX model). Per sampling period the kernel does, in this order:

1. **DAQ output** (§1.6, 16-bit): command u (relative to the 30 V offset, §2.4) -> absolute
   drive clipped to [0, 150] V (Table 1.1), optional slew limit, DAC quantisation
   (:func:`workbench.rigs.limits.limit_drive`); held for the period (zero-order hold).
2. ``n_sub`` sub-steps of length h = dt / n_sub, each:

   a. **driver**: piezo voltage v_p follows the DAC through the driver output resistance
      R_out and the stack capacitance C = 10.8 µF (Table 1.1): first-order lag, time
      constant R_out·C, exact for the held DAC value.
   b. **hysteresis** (rate independent, generalised Prandtl-Ishlinskii, not Table 2.1):
      z = a0·v_p + Σ μ_i F_{r_i}[v_p] with play operators (Eq. 1.8) on the *absolute*
      voltage, thresholds and weights from a smooth density; then a saturating envelope
      x_h = X_sat·tanh((z + c)/X_sat) (Kuhnen's modified PI), which makes the loop
      asymmetric (a classical PI loop is point-symmetric) and bends the stroke over 0-150 V.
   c. **creep** (optional): c = Σ c_j, each c_j a slow first-order term following κ_j·z with
      time constant T_j; a few decades of T_j approximate log-type creep.
   d. **mechanics**: second-order stage at the resonance f_n (Table 1.1, 5 kHz) with damping
      ratio ζ, driven by x_h, discretised exactly for x_h held over the sub-step (ZOH
      matrix exponential, so a step response is the analytic one at the sub-step instants).
   e. **sensor** (Table 1.2, DC-1 kHz): first-order low-pass of the position, exact ZOH.

3. **ADC** (§1.6, 16-bit): sensor reading + Gaussian noise (seeded, supplied by the caller),
   quantised to the ADC step, minus the zero taken at reset (the sensor is zeroed at the
   offset voltage, docs/CONTRACTS.md).
4. **I/O delay** (optional, ``io_delay_samples`` = n of hw/pft1110-sim.toml): the reading
   returned is the one of n periods earlier, beyond the one period of Eq. (3.2) (u(k) acts
   on y(k+1)). The last n readings wait in a shift register at the end of the state vector;
   the bench's ``reset`` fills it with the rest reading. n = 0 (the default, §1.6: the
   board converts at up to 500 kHz) skips the step, so the readings are those without it.

The per-step and the whole-sequence forms of :class:`workbench.rigs.sim.SimulatedBench` call
:func:`run_truth` with n = 1 and n = len(u): the same code, bitwise identical results.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit
from scipy.linalg import expm

from workbench.hot_kernel import hot_kernel
from workbench.hysteresis.play import play_update
from workbench.rigs.limits import limit_drive

# ----------------------------------------------------------------- state-vector layout
S_VDAC = 0  # DAC output (applied absolute drive), V
S_VP = 1  # piezo voltage after the driver RC lag, V
S_X = 2  # stage position (absolute, from the 0 V virgin rest), um
S_XD = 3  # stage velocity, um/s
S_S = 4  # sensor filter state, um
S_ZERO = 5  # quantised sensor reading taken at reset, um
S_XH = 6  # last quasi-static (hysteresis+creep+envelope) displacement, um
N_FIXED = 7  # creep states c_j follow, then play states w_i, then the I/O delay register

# ----------------------------------------------------------------- parameter-vector layout
P_OFFSET = 0
P_VMIN = 1
P_VMAX = 2
P_MAXDV = 3  # slew limit per period, V (<= 0: off)
P_DACLSB = 4  # V (<= 0: off)
P_NSUB = 5
P_EDRV = 6  # exp(-h / (R C)); 0 = ideal driver
P_A0 = 7  # um/V
P_XSAT = 8  # um (<= 0: no envelope)
P_M00 = 9
P_M01 = 10
P_M10 = 11
P_M11 = 12
P_G0 = 13
P_G1 = 14
P_ES = 15  # exp(-h 2 pi f_s); 0 = sensor filter bypassed
P_ADCLSB = 16  # um (<= 0: off)
P_NOISE = 17  # um RMS
P_DELAY = 18  # I/O delay n, whole sampling periods (0: none)
N_PARAMS = 19


def state_size(n_creep: int, n_play: int, n_delay: int) -> int:
    """Length of the state vector: the ``S_*`` slots, the creep and play states, then the
    ``n_delay`` readings of the I/O delay register (oldest first)."""
    return N_FIXED + n_creep + n_play + n_delay


@hot_kernel
def delay_base(ck, thr):
    """Index of the I/O delay register (the oldest waiting reading) in the state vector."""
    return N_FIXED + ck.shape[0] + thr.shape[0]


def mech_zoh(resonance_Hz: float, zeta: float, h_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of x'' + 2ζω x' + ω² x = ω² x_h over one sub-step.

    Memoised by its arguments (every rig a campaign builds has the same mechanics); each
    call returns fresh arrays.

    Parameters
    ----------
    resonance_Hz : float
        Undamped natural frequency f_n, Hz (Table 1.1: 5 ± 3 kHz). ``inf`` bypasses the
        mechanics (x = x_h).
    zeta : float
        Damping ratio (assumption, see hw/pft1110-sim.toml).
    h_s : float
        Sub-step, s.

    Returns
    -------
    Phi : ndarray (2, 2)
        State transition for [x, x'] (µm, µm/s).
    Gamma : ndarray (2,)
        Input vector for x_h held over the sub-step.
    """
    phi, gamma = _mech_zoh(float(resonance_Hz), float(zeta), float(h_s))
    return phi.copy(), gamma.copy()


@functools.lru_cache(maxsize=64)
def _mech_zoh(resonance_Hz: float, zeta: float, h_s: float) -> tuple[np.ndarray, np.ndarray]:
    if not math.isfinite(resonance_Hz):
        return np.zeros((2, 2)), np.array([1.0, 0.0])
    w = 2.0 * math.pi * resonance_Hz
    a = np.array([[0.0, 1.0], [-(w**2), -2.0 * zeta * w]])
    b = np.array([0.0, w**2])
    m = np.zeros((3, 3))
    m[:2, :2] = a * h_s
    m[:2, 2] = b * h_s
    e = expm(m)
    return e[:2, :2].copy(), e[:2, 2].copy()


def analytic_step(t_s: np.ndarray, resonance_Hz: float, zeta: float) -> np.ndarray:
    """Analytic unit-step response of the underdamped second-order stage (0 <= ζ < 1)."""
    w = 2.0 * math.pi * resonance_Hz
    wd = w * math.sqrt(1.0 - zeta**2)
    t = np.asarray(t_s, dtype=float)
    return 1.0 - np.exp(-zeta * w * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t)
    )


@hot_kernel
def _hysteresis(vp, p, thr, wts, st, base):
    """Step 2b's z = a0·v_p + Σ μ_i F_{r_i}[v_p] (Eq. 1.8 per operator); updates the play
    states ``st[base:]``."""
    z = p[P_A0] * vp
    for i in range(thr.shape[0]):
        w = play_update(vp, thr[i], st[base + i])
        st[base + i] = w
        z += wts[i] * w
    return z


@hot_kernel
def _envelope(zc, xs):
    """Step 2b's saturating envelope X_sat·tanh(zc / X_sat) (``xs <= 0``: none)."""
    if xs > 0.0:
        return xs * math.tanh(zc / xs)
    return zc


@njit(cache=True)
def init_state(st, p, thr, wts, ck, ce, v_rest, centred):
    """Rest state at absolute drive ``v_rest``.

    ``centred``: every play operator sits at the centre of its band (w_i = v_rest), the state
    a decaying sine about the offset leaves behind (the PI model's w0 = 0 of Eq. 1.7);
    otherwise the rest is reached by a quasi-static ramp from the de-energised virgin
    state at 0 V (w_i = max(v_rest - r_i, 0)). Each creep term starts settled at κ_j·z.
    """
    n_creep = ck.shape[0]
    for i in range(st.shape[0]):
        st[i] = 0.0
    if centred:
        for i in range(thr.shape[0]):
            st[N_FIXED + n_creep + i] = v_rest
    st[S_VDAC] = v_rest
    st[S_VP] = v_rest
    z = _hysteresis(v_rest, p, thr, wts, st, N_FIXED + n_creep)
    c = 0.0
    for j in range(n_creep):
        cj = ck[j] * z
        st[N_FIXED + j] = cj
        c += cj
    xh = _envelope(z + c, p[P_XSAT])
    st[S_XH] = xh
    st[S_X] = xh
    st[S_XD] = 0.0
    st[S_S] = xh
    q = p[P_ADCLSB]
    if q > 0.0:
        st[S_ZERO] = math.floor(xh / q + 0.5) * q
    else:
        st[S_ZERO] = xh
    return st[S_S] - st[S_ZERO]


@hot_kernel
def _quasi_static_substeps(st, p, thr, wts, ck, ce, v, work):
    """Steps 2a-2c over the period's sub-steps for the held DAC value ``v``: the driver lag
    v_p, the hysteresis z and the creep; ``work[k]`` = z + c of sub-step k.

    Within a period v_p only approaches ``v``, and in floating point it reaches it after
    some sub-steps; a sub-step whose v_p equals the last one leaves every play state (Eq.
    1.8 is idempotent for a repeated input) and so z exactly as they are, so the operators
    are not re-evaluated then.
    """
    n_creep = ck.shape[0]
    base = N_FIXED + n_creep
    edrv = p[P_EDRV]
    vp = st[S_VP]
    z = 0.0
    vp_played = math.nan  # the v_p the play operators last saw in this period (none yet)
    for k in range(int(p[P_NSUB])):
        vp = v + (vp - v) * edrv
        if vp != vp_played:
            z = _hysteresis(vp, p, thr, wts, st, base)
            vp_played = vp
        c = 0.0
        for j in range(n_creep):
            target = ck[j] * z
            cj = target + (st[N_FIXED + j] - target) * ce[j]
            st[N_FIXED + j] = cj
            c += cj
        work[k] = z + c
    st[S_VP] = vp


@hot_kernel
def truth_sample(st, p, thr, wts, ck, ce, work, u, noise):
    """Advance the bench one sampling period with command ``u`` (V, relative to the offset)
    and standard-normal draw ``noise``; returns (measured displacement µm, after the I/O
    delay of step 4; applied absolute drive V; clipped). The only per-sample physics code:
    :func:`run_truth` loops over it and the fused closed loop (:mod:`workbench.fused_loop`)
    calls it per step.

    ``work`` (>= n_sub entries) is scratch. The sub-steps run in three passes, each the
    module docstring's operations in their order: the quasi-static part (2a-2c), the
    envelope (2b), then the mechanics and the sensor (2d-2e); the envelope does not feed
    back into 2a-2c, so this gives the values of one pass per sub-step, and it keeps the
    libm ``tanh`` calls out of the mechanics' loop.
    """
    nsub = int(p[P_NSUB])
    xs = p[P_XSAT]
    m00 = p[P_M00]
    m01 = p[P_M01]
    m10 = p[P_M10]
    m11 = p[P_M11]
    g0 = p[P_G0]
    g1 = p[P_G1]
    es = p[P_ES]
    q = p[P_ADCLSB]
    sigma = p[P_NOISE]
    v, clipped = limit_drive(
        u, st[S_VDAC], p[P_OFFSET], p[P_VMIN], p[P_VMAX], p[P_MAXDV], p[P_DACLSB]
    )
    st[S_VDAC] = v
    _quasi_static_substeps(st, p, thr, wts, ck, ce, v, work)
    for k in range(nsub):
        work[k] = _envelope(work[k], xs)
    x = st[S_X]
    xd = st[S_XD]
    s = st[S_S]
    xh = st[S_XH]
    for k in range(nsub):
        xh = work[k]
        xn = m00 * x + m01 * xd + g0 * xh
        xd = m10 * x + m11 * xd + g1 * xh
        x = xn
        s = x + (s - x) * es
    st[S_X] = x
    st[S_XD] = xd
    st[S_S] = s
    st[S_XH] = xh
    r = s + sigma * noise
    if q > 0.0:
        r = math.floor(r / q + 0.5) * q
    r = r - st[S_ZERO]
    n_delay = int(p[P_DELAY])
    if n_delay > 0:
        r = _delayed(st, delay_base(ck, thr), n_delay, r)
    return r, v, clipped


@hot_kernel
def _delayed(st, base, n_delay, r):
    """Step 4: push reading ``r`` into the register ``st[base : base + n_delay]`` and
    return the oldest one, taken ``n_delay`` periods earlier."""
    oldest = st[base]
    for i in range(n_delay - 1):
        st[base + i] = st[base + i + 1]
    st[base + n_delay - 1] = r
    return oldest


@hot_kernel
def run_truth(st, p, thr, wts, ck, ce, work, u, noise, y_out, v_out, c_out):
    """Advance the bench len(u) sampling periods (:func:`truth_sample` per sample).

    Parameters
    ----------
    st : ndarray
        State vector (layout ``S_*``, creep, play states, I/O delay register:
        :func:`state_size`), updated in place.
    p : ndarray
        Parameter vector (layout ``P_*``).
    thr, wts : ndarray
        Play thresholds (V, absolute drive) and weights (µm/V).
    ck, ce : ndarray
        Creep gains κ_j (-) and per-sub-step decay factors exp(-h/T_j).
    work : ndarray
        Scratch, at least n_sub entries.
    u : ndarray
        Commands relative to the driver offset, V (finite; checked by the caller).
    noise : ndarray
        Standard-normal draws, one per sample (scaled by the noise RMS here).
    y_out, v_out, c_out : ndarray
        Outputs: measured displacement µm, applied absolute drive V, clipped flags.
    """
    for k in range(u.shape[0]):
        y, v, clipped = truth_sample(st, p, thr, wts, ck, ce, work, u[k], noise[k])
        y_out[k] = y
        v_out[k] = v
        c_out[k] = clipped


@hot_kernel
def fused_step(state, u, k):
    """The rig side of the fused closed loop: ``state = (st, p, thr, wts, ck, ce, work,
    noise)`` with ``noise[k]`` the draw of step k (:meth:`SimulatedBench.fused_kernel`)."""
    st, p, thr, wts, ck, ce, work, noise = state
    return truth_sample(st, p, thr, wts, ck, ce, work, u, noise[k])
