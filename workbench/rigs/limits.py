"""Drive limits at the rig boundary (Table 1.1: absolute drive within [0, 150] V).

Whatever a controller asks, a rig applies ``v_abs = u + offset`` (thesis §2.4) clipped to the
absolute range, optionally slew-rate limited, and quantised by the 16-bit DAC (§1.6). The
scalar kernel :func:`limit_drive` is compiled with numba and called from the simulator's
per-sample kernel, so the per-step and whole-sequence forms share it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from workbench.rigs.protocol import VoltageLimits
from workbench.validation import as_1d_finite, check_positive


@njit(cache=True)
def limit_drive(u_V, v_prev_V, offset_V, v_min_V, v_max_V, max_dv_V, dac_lsb_V):
    """Absolute drive for command ``u_V`` (relative to the offset): clip, slew, quantise.

    Parameters
    ----------
    u_V : float
        Command relative to the driver offset, V (must be finite; not checked here).
    v_prev_V : float
        Absolute drive applied in the previous period, V (for the slew limit).
    offset_V, v_min_V, v_max_V : float
        Driver offset and absolute range, V (§2.4, Table 1.1).
    max_dv_V : float
        Largest change per period, V (slew rate x period); <= 0 disables the slew limit.
    dac_lsb_V : float
        DAC step in V referred to the drive; <= 0 disables quantisation. Codes count from
        ``v_min_V``, so both range ends are exact when the span is a whole number of steps.

    Returns
    -------
    v_abs_V : float
        Applied absolute drive, V.
    clipped : bool
        True when the range or the slew limit changed the request (quantisation alone is not
        clipping).
    """
    v_req = u_V + offset_V
    v = min(max(v_req, v_min_V), v_max_V)
    clipped = v != v_req
    if max_dv_V > 0.0:
        dv = v - v_prev_V
        if dv > max_dv_V:
            v = v_prev_V + max_dv_V
            clipped = True
        elif dv < -max_dv_V:
            v = v_prev_V - max_dv_V
            clipped = True
    if dac_lsb_V > 0.0:
        code = math.floor((v - v_min_V) / dac_lsb_V + 0.5)
        v = min(max(v_min_V + code * dac_lsb_V, v_min_V), v_max_V)
    return v, clipped


@njit(cache=True)
def _limit_sequence(u, v_prev, offset, vmin, vmax, max_dv, lsb, v_out, c_out):
    v = v_prev
    for k in range(u.shape[0]):
        v, c = limit_drive(u[k], v, offset, vmin, vmax, max_dv, lsb)
        v_out[k] = v
        c_out[k] = c
    return v


def apply_limits(
    u_V: np.ndarray,
    limits: VoltageLimits,
    dt_s: float,
    *,
    v_prev_V: float | None = None,
    dac_lsb_V: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Whole-sequence form of :func:`limit_drive`.

    Parameters
    ----------
    u_V : array_like
        Commands relative to the offset, V (finite).
    limits : VoltageLimits
        Range, offset and slew limit.
    dt_s : float
        Sampling period, s (turns the slew rate into a per-period step).
    v_prev_V : float, optional
        Absolute drive before the first sample, V (default the offset).
    dac_lsb_V : float
        DAC step, V (0 = no quantisation).

    Returns
    -------
    v_abs_V : ndarray
        Applied absolute drive, V.
    clipped : ndarray of bool
        Per-sample clip flags.
    """
    u = as_1d_finite(u_V, "u_V")
    dt = check_positive(dt_s, "dt_s")
    lsb = check_positive(dac_lsb_V, "dac_lsb_V", allow_zero=True)
    v0 = limits.offset_V if v_prev_V is None else float(v_prev_V)
    v_out = np.empty_like(u)
    c_out = np.empty(u.shape[0], dtype=np.bool_)
    _limit_sequence(
        u,
        v0,
        limits.offset_V,
        limits.v_min_V,
        limits.v_max_V,
        limits.slew_V_per_s * dt,
        lsb,
        v_out,
        c_out,
    )
    return v_out, c_out
