"""A generated stand-in for a measured piezo record (not a real data set).

The shape of the record in issue 12: a headerless CSV with four columns, a blank index, t in
s at 5 kHz, displacement in µm and voltage in V over ±150 V; a step, then a 1 Hz sine.

The displacement comes from a model that is *not* the PI model the workbench fits: the
continuous Bouc-Wen model (thesis Eqs. 5.1-5.2,
:func:`workbench.hysteresis.bouc_wen.simulate_bouc_wen`) plus a little creep (a slow
first-order mode, 2 % of the linear gain, time constant 1 s) and white sensor noise (5 nm
RMS). The parameters are plausible for a 150 V stack (about 0.1 µm/V,
hysteresis of the order of 10 % of the stroke).

Sign convention: a piezo stack's loop lags its input, with the small slope just after a
reversal (play-like). Bouc-Wen with positive alpha, beta, gamma gives the opposite, stop-like
loop (steepest at a reversal). The piezo form is y = d u - h (Low and Guo, 1995); in the
notation of Eqs. (5.1)-(5.2) that is z = -h, i.e. alpha_m < 0 and gamma_m < 0 with
beta_m > 0. (A first version had all three positive: its loop had the wrong curvature
for a piezo, which no PI model with non-negative weights can follow.)

Usage: ``python tests/measured_record.py rec.csv`` writes the record (seed 0).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

#: Sample rate of the record, Hz.
RATE_HZ = 5000.0
#: Step: 0 V until STEP_AT_S, then STEP_V until SINE_AT_S; then SINE_V sin(2 pi f (t - SINE_AT_S)).
STEP_AT_S, STEP_V = 0.2, 60.0
SINE_AT_S, SINE_V, SINE_HZ = 1.0, 150.0, 1.0
DURATION_S = 6.0
#: Bouc-Wen (Eqs. 5.1-5.2): k in µm/V, beta and gamma in 1/V, n = 1.
BOUC_WEN = {"mu": 0.8, "k": 0.1, "alpha_m": -1.0, "beta_m": 0.008, "gamma_m": -0.002, "n": 1.0}
#: Creep: a first-order mode of gain CREEP_FRACTION * k and time constant CREEP_TAU_S.
CREEP_FRACTION, CREEP_TAU_S = 0.02, 1.0
#: Sensor noise, µm RMS.
NOISE_UM = 0.005


def excitation(rate_hz: float = RATE_HZ, duration_s: float = DURATION_S):
    """(t_s, u_V): a step, then a 1 Hz sine over ±150 V."""
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    u = np.where(t >= STEP_AT_S, STEP_V, 0.0)
    u = np.where(t >= SINE_AT_S, SINE_V * np.sin(2 * np.pi * SINE_HZ * (t - SINE_AT_S)), u)
    return t, u


def displacement(t: np.ndarray, u: np.ndarray, seed: int = 0) -> np.ndarray:
    """Bouc-Wen hysteresis + creep + sensor noise, µm."""
    from workbench.hysteresis.bouc_wen import ContinuousBoucWenParams, simulate_bouc_wen

    y, _ = simulate_bouc_wen(ContinuousBoucWenParams(**BOUC_WEN), t, u)
    dt = float(t[1] - t[0])
    a = np.exp(-dt / CREEP_TAU_S)
    creep = np.empty_like(u)
    c = 0.0
    for k, uk in enumerate(u):  # discretised first-order lag (zero-order hold)
        creep[k] = c
        c = a * c + (1.0 - a) * CREEP_FRACTION * BOUC_WEN["k"] * uk
    noise = np.random.default_rng(seed).normal(0.0, NOISE_UM, u.size)
    return y + creep + noise


def write_record(path: str | Path, seed: int = 0) -> Path:
    """Write the headerless four-column CSV (blank index, t_s, y_um, u_V); return its path."""
    t, u = excitation()
    y = displacement(t, u, seed)
    lines = [f",{tk:.10g},{yk:.6f},{uk:.6f}" for tk, yk, uk in zip(t, y, u, strict=True)]
    out = Path(path)
    out.write_text("\n".join(lines) + "\n")
    return out


if __name__ == "__main__":
    print(write_record(sys.argv[1] if len(sys.argv) > 1 else "rec.csv"))
