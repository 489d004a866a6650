"""Excitations and references (thesis §2.2, §2.4, §3.2) and general test signals.

Every generator takes a sample period ``dt_s`` (s) and a duration ``duration_s`` (s) and
returns a :class:`Signal` sampled at t_k = k dt_s, k = 0..n-1 with n = round(duration_s/dt_s)
(so the last sample is at duration_s - dt_s). Bad arguments raise ``ValueError`` naming the
argument.

Voltages are commands relative to the 30 V driver offset (§2.4, docs/CONTRACTS.md);
displacements are in µm relative to the rest position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from workbench.reference.catalogue import REFERENCES
from workbench.validation import (
    as_1d_finite,
    check_finite_scalar,
    check_increasing,
    check_positive,
)

#: Default durations of the identification excitations, s. ASSUMPTION: the thesis does not
#: state them (§2.2, §3.2). The amplitude 20(1.1 - 0.06 t) falls from 22 V to zero at
#: t = 18.33 s; 15 s keeps the decaying nested (minor) loops down to a 4 V amplitude without
#: reaching the degenerate end.
DEFAULT_EXCITATION_DURATION_S: float = 15.0


@dataclass(frozen=True, eq=False)
class Signal:
    """A uniformly sampled signal with a unit.

    Parameters
    ----------
    name : str
        Quantity name used in column names, e.g. ``"u"`` or ``"yd"``.
    t_s : array_like, shape (n,)
        Sample times in s, strictly increasing.
    values : array_like, shape (n,)
        Sample values in ``unit``.
    unit : str
        Unit suffix for column names, e.g. ``"V"`` or ``"um"``.
    label : str, default ""
        Free-form identifier, e.g. ``"yd1"`` or ``"pi_identification_excitation"``
        (defaults to ``name``).

    Notes
    -----
    Arrays are stored as read-only float64 copies; instances compare by identity.
    """

    name: str
    t_s: np.ndarray
    values: np.ndarray
    unit: str
    label: str = field(default="")

    def __post_init__(self) -> None:
        for attr in ("name", "unit"):
            v = getattr(self, attr)
            if not isinstance(v, str) or not v:
                raise ValueError(f"{attr}: must be a non-empty string, got {v!r}")
        if not isinstance(self.label, str):
            raise ValueError(f"label: must be a string, got {self.label!r}")
        t = as_1d_finite(self.t_s, "t_s").copy()
        x = as_1d_finite(self.values, "values").copy()
        if x.size != t.size:
            raise ValueError(f"values: must have the same length as t_s ({t.size}), got {x.size}")
        check_increasing(t, "t_s")
        t.setflags(write=False)
        x.setflags(write=False)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", x)
        if not self.label:
            object.__setattr__(self, "label", self.name)

    def __len__(self) -> int:
        return int(self.t_s.size)

    @property
    def dt_s(self) -> float:
        """Sample period in s, (t_last - t_first) / (n - 1); NaN for a single sample."""
        n = self.t_s.size
        if n < 2:
            return math.nan
        return float((self.t_s[-1] - self.t_s[0]) / (n - 1))

    @property
    def column(self) -> str:
        """Column name of the values, ``f"{name}_{unit}"`` (e.g. ``u_V``, ``yd_um``)."""
        return f"{self.name}_{self.unit}"

    def to_frame(self) -> pd.DataFrame:
        """DataFrame with columns ``t_s`` and ``<name>_<unit>``; ``attrs`` hold label/unit."""
        df = pd.DataFrame({"t_s": np.array(self.t_s), self.column: np.array(self.values)})
        df.attrs["label"] = self.label
        df.attrs["units"] = {"t_s": "s", self.column: self.unit}
        return df

    def __repr__(self) -> str:
        return (
            f"Signal({self.label!r}, n={len(self)}, dt_s={self.dt_s:g}, unit={self.unit!r}, "
            f"range=[{self.values.min():.4g}, {self.values.max():.4g}])"
        )


def time_grid(dt_s: float, duration_s: float) -> np.ndarray:
    """Sample times k dt_s, k = 0..n-1, n = round(duration_s / dt_s) >= 1, in s."""
    dt = check_positive(dt_s, "dt_s")
    dur = check_positive(duration_s, "duration_s")
    n = int(round(dur / dt))
    if n < 1:
        raise ValueError(
            f"duration_s: must be at least half a sample period ({dt / 2} s), got {dur}"
        )
    if n > 500_000_000:
        raise ValueError(f"duration_s: {dur} s at dt_s={dt} gives too many samples ({n})")
    return np.arange(n, dtype=np.float64) * dt


def _decaying_identification_sine(t: np.ndarray) -> np.ndarray:
    # §2.2 / §3.2: u(k) = 20 (-0.06 k dt + 1.1) sin(2 pi k dt + 3 pi / 2) + 1.1
    return 20.0 * (-0.06 * t + 1.1) * np.sin(2.0 * np.pi * t + 3.0 * np.pi / 2.0) + 1.1


def pi_identification_excitation(
    dt_s: float = 0.001, duration_s: float = DEFAULT_EXCITATION_DURATION_S
) -> Signal:
    """PI identification input of §2.2, in V (command relative to the driver offset).

    u(k) = 20 (-0.06 k dt + 1.1) sin(2 pi k dt + 3 pi/2) + 1.1 V, dt = 0.001 s (§2.2): a 1 Hz
    sine whose amplitude decays from 22 V. The duration is not given in the thesis; the
    default 15 s (:data:`DEFAULT_EXCITATION_DURATION_S`) is an assumption.
    """
    t = time_grid(dt_s, duration_s)
    return Signal("u", t, _decaying_identification_sine(t), "V", label="pi_identification")


def arx_identification_excitation(
    dt_s: float = 0.0005, duration_s: float = DEFAULT_EXCITATION_DURATION_S
) -> Signal:
    """ARX identification input of §3.2 (same formula as §2.2 at dt = 0.0005 s), in V.

    u(k) = 20 (-0.06 k dt + 1.1) sin(2 pi k dt + 3 pi/2) + 1.1 V. Default duration 15 s is
    an assumption (not stated in §3.2).
    """
    t = time_grid(dt_s, duration_s)
    return Signal("u", t, _decaying_identification_sine(t), "V", label="arx_identification")


def _check_reference_name(name: str) -> str:
    if not isinstance(name, str) or name not in REFERENCES:
        raise ValueError(f"name: must be one of {', '.join(REFERENCES)}, got {name!r}")
    return name


def reference(name: str, dt_s: float = 0.0005, duration_s: float = 10.0) -> Signal:
    """Reference trajectory y_d1..y_d4 of §2.4, in µm (column ``yd_um``).

    - ``yd1``: 10 sin(2 pi 1 t) µm
    - ``yd2``: 10 sin(2 pi 10 t) µm
    - ``yd3``: 10 sin(2 pi 30 t) µm
    - ``yd4``: 7 sin(2 pi 5 t) + 3 cos(2 pi 0.5 t) µm

    with t = k dt, dt = 0.0005 s (§2.4). The default duration 10 s is not from the thesis.

    Parameters
    ----------
    name : {"yd1", "yd2", "yd3", "yd4"}
        Which reference.
    dt_s : float, default 0.0005
        Sample period in s (§2.4).
    duration_s : float, default 10.0
        Duration in s.
    """
    nm = _check_reference_name(name)
    t = time_grid(dt_s, duration_s)
    if nm == "yd1":
        v = 10.0 * np.sin(2.0 * np.pi * 1.0 * t)
    elif nm == "yd2":
        v = 10.0 * np.sin(2.0 * np.pi * 10.0 * t)
    elif nm == "yd3":
        v = 10.0 * np.sin(2.0 * np.pi * 30.0 * t)
    else:
        v = 7.0 * np.sin(2.0 * np.pi * 5.0 * t) + 3.0 * np.cos(2.0 * np.pi * 0.5 * t)
    return Signal("yd", t, v, "um", label=nm)


def reference_amplitude_um(name: str) -> float:
    """Amplitude (µm) used to express errors of reference ``name`` in percent (Table 6.1).

    10 µm for all four references. For y_d1..y_d3 it is the sine amplitude; for y_d4 it is
    the bound 7 + 3 on |y_d4|, which the signal nearly reaches (peak about 9.96 µm at
    t = 0.05 s). The thesis does not state the normalisation; this is the reading used.
    """
    _check_reference_name(name)
    return 10.0


def multisine(
    frequencies_hz: ArrayLike,
    amplitudes: ArrayLike,
    phases_rad: ArrayLike | None = None,
    *,
    dt_s: float,
    duration_s: float,
    offset: float = 0.0,
    name: str = "u",
    unit: str = "V",
) -> Signal:
    """Sum of sines: offset + sum_i a_i sin(2 pi f_i t + phi_i).

    Parameters
    ----------
    frequencies_hz : array_like, shape (m,)
        Frequencies in Hz, each >= 0 and below the Nyquist frequency 1/(2 dt_s).
    amplitudes : array_like, shape (m,)
        Amplitudes in ``unit``.
    phases_rad : array_like of shape (m,) or None
        Phases in rad (None -> zeros).
    dt_s, duration_s : float
        Sample period and duration in s.
    offset : float
        Constant added, in ``unit``.
    name, unit : str
        Column naming (``f"{name}_{unit}"``).
    """
    f = as_1d_finite(frequencies_hz, "frequencies_hz")
    a = as_1d_finite(amplitudes, "amplitudes")
    if a.size != f.size:
        raise ValueError(f"amplitudes: must match frequencies_hz ({f.size}), got {a.size}")
    ph = np.zeros_like(f) if phases_rad is None else as_1d_finite(phases_rad, "phases_rad")
    if ph.size != f.size:
        raise ValueError(f"phases_rad: must match frequencies_hz ({f.size}), got {ph.size}")
    off = check_finite_scalar(offset, "offset")
    t = time_grid(dt_s, duration_s)
    nyq = 0.5 / float(dt_s)
    if np.any(f < 0) or np.any(f >= nyq):
        raise ValueError(f"frequencies_hz: must lie in [0, {nyq}) Hz (Nyquist for dt_s)")
    v = off + np.sum(a[:, None] * np.sin(2.0 * np.pi * f[:, None] * t[None, :] + ph[:, None]), 0)
    return Signal(name, t, v, unit, label="multisine")


def chirp(
    f0_hz: float,
    f1_hz: float,
    amplitude: float,
    *,
    dt_s: float,
    duration_s: float,
    method: str = "linear",
    offset: float = 0.0,
    name: str = "u",
    unit: str = "V",
) -> Signal:
    """Swept sine offset + a sin(phase(t)) from f0_hz at t = 0 to f1_hz at the last sample.

    ``method="linear"``: f(t) = f0 + (f1 - f0) t / T; ``"logarithmic"``: f(t) = f0 (f1/f0)^(t/T)
    (needs f0, f1 > 0), with T the time of the last sample. Both frequencies must be below
    the Nyquist frequency.
    """
    f0 = check_positive(f0_hz, "f0_hz", allow_zero=True)
    f1 = check_positive(f1_hz, "f1_hz", allow_zero=True)
    a = check_finite_scalar(amplitude, "amplitude")
    off = check_finite_scalar(offset, "offset")
    if method not in ("linear", "logarithmic"):
        raise ValueError(f"method: must be 'linear' or 'logarithmic', got {method!r}")
    t = time_grid(dt_s, duration_s)
    nyq = 0.5 / float(dt_s)
    for nm, f in (("f0_hz", f0), ("f1_hz", f1)):
        if f >= nyq:
            raise ValueError(f"{nm}: must be below the Nyquist frequency {nyq} Hz, got {f}")
    T = t[-1] if t.size > 1 else float(dt_s)
    if method == "linear":
        phase = 2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / T)
    else:
        if f0 <= 0 or f1 <= 0:
            raise ValueError("f0_hz: logarithmic chirp needs f0_hz > 0 and f1_hz > 0")
        if f0 == f1:
            phase = 2.0 * np.pi * f0 * t
        else:
            k = math.log(f1 / f0) / T
            phase = 2.0 * np.pi * f0 * (np.exp(k * t) - 1.0) / k
    return Signal(name, t, off + a * np.sin(phase), unit, label=f"chirp_{method}")


def triangle(
    frequency_hz: float,
    amplitude: float,
    *,
    dt_s: float,
    duration_s: float,
    offset: float = 0.0,
    name: str = "u",
    unit: str = "V",
) -> Signal:
    """Symmetric triangle wave offset + a tri(f t), starting at 0 and rising to +a at 1/(4f).

    tri has period 1/f, peaks +1 at t = 1/(4f) and -1 at t = 3/(4f) (piecewise monotone:
    the natural input for the rate-independent operators).
    """
    f = check_positive(frequency_hz, "frequency_hz")
    a = check_finite_scalar(amplitude, "amplitude")
    off = check_finite_scalar(offset, "offset")
    t = time_grid(dt_s, duration_s)
    if f >= 0.5 / float(dt_s):
        raise ValueError(f"frequency_hz: must be below the Nyquist frequency, got {f}")
    x = (f * t + 0.25) % 1.0  # phase so that tri(0) = 0 rising
    tri = 4.0 * np.abs(x - 0.5) - 1.0
    return Signal(name, t, off - a * tri, unit, label="triangle")


def step(
    amplitude: float,
    *,
    dt_s: float,
    duration_s: float,
    t_step_s: float = 0.0,
    initial: float = 0.0,
    name: str = "u",
    unit: str = "V",
) -> Signal:
    """Step from ``initial`` to ``initial + amplitude`` at the first sample with t >= t_step_s."""
    a = check_finite_scalar(amplitude, "amplitude")
    t0 = check_positive(t_step_s, "t_step_s", allow_zero=True)
    v0 = check_finite_scalar(initial, "initial")
    t = time_grid(dt_s, duration_s)
    v = np.where(t >= t0 - 1e-12 * max(1.0, t0), v0 + a, v0)
    return Signal(name, t, v, unit, label="step")


__all__ = [
    "DEFAULT_EXCITATION_DURATION_S",
    "Signal",
    "arx_identification_excitation",
    "chirp",
    "multisine",
    "pi_identification_excitation",
    "reference",
    "reference_amplitude_um",
    "step",
    "time_grid",
    "triangle",
]
