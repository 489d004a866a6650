"""The simulated PFT-1110 bench (thesis §1.6, Tables 1.1-1.2).

:class:`SimulatedBench` implements the :class:`~workbench.rigs.protocol.Rig` protocol around
the truth-model kernel :func:`workbench.rigs.truth.run_truth`. Its parameters live in a frozen
:class:`BenchParams`; the default rig file ``hw/pft1110-sim.toml`` gives every value with its
unit and its source (a thesis table, or "assumption: ...").

One concept, over 500 lines: the bench's parameters, their rig-file reader and the bench
object that steps them (per sample and as a whole sequence) belong together; the kernel
itself is in :mod:`workbench.rigs.truth`, the loader of any rig kind in
:mod:`workbench.rigs.loader`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.rigs import truth as T
from workbench.rigs.protocol import (
    V_MAX_ABS_V,
    V_MIN_ABS_V,
    StepRecord,
    VoltageLimits,
    check_command,
    json_ready,
)
from workbench.validation import as_1d_finite, check_increasing, check_int, check_positive

#: Largest I/O delay a rig file may give, in sampling periods (50 ms at the 0.5 ms of §2.4):
#: far beyond the < 2 µs of the §1.6 board; it bounds the kernel's shift register.
MAX_IO_DELAY_SAMPLES = 100

#: The default rig file shipped in the repository.
DEFAULT_RIG_FILE = Path(__file__).resolve().parents[2] / "hw" / "pft1110-sim.toml"

#: Thresholds of the truth hysteresis (absolute drive, V): a smooth grid, denser at small r
#: (the identity r = 0 operator is part of a0).
_THR = (1.5, 3.0, 5.0, 7.5, 10.5, 14.0, 18.0, 23.0, 30.0, 40.0, 55.0)
#: Weights, µm/V: 1.919 × the density μ(r) ∝ exp(−r / 6 V), derived so that the Table 1.1
#: loop is 15 % wide at Table 3.1's DC gain (workbench.rigs.derivation, hw/pft1110-sim.toml).
_WTS = (
    0.3199,
    0.24909,
    0.17847,
    0.11764,
    0.07139,
    0.03992,
    0.02053,
    0.00883,
    0.00269,
    0.00058,
    0.00019,
)


@dataclass(frozen=True)
class BenchParams:
    """Parameters of the simulated bench (units in the names; sources in hw/pft1110-sim.toml).

    Parameters
    ----------
    name : str
        Rig name recorded in metadata.
    dt_s : float
        Sampling period, s (default 0.5 ms, §2.4).
    seed : int
        Default seed of the noise generator (used when ``reset(seed=None)``).
    io_delay_samples : int
        Extra transport delay between command and measurement, in whole sampling periods,
        beyond the one period of Eq. (3.2) (u(k) acts on y(k+1)): the reading returned after
        period k is the one of period k − n (the rest reading before the first n). 0 to
        :data:`MAX_IO_DELAY_SAMPLES`; default 0 (§1.6: the board converts at up to 500 kHz,
        so any further delay is below 2 µs, far under one 0.5 ms period).
    limits : VoltageLimits
        Absolute [0, 150] V (Table 1.1), offset 30 V (§2.4), optional slew, safe mode.
    dac_bits : int
        DAC resolution over the absolute drive span (§1.6: 16 bit); 0 disables.
    max_substep_s : float
        Longest integration sub-step, s (n_sub = ceil(dt / max_substep)).
    driver_R_ohm : float
        Driver output resistance, Ω; R·C is the drive low-pass (derived: 1.205 Ω, τ = 0.013 ms,
        from §3.4's Z–N K_u = K_p / 0.45; workbench.rigs.derivation); 0 = ideal.
    capacitance_uF : float
        Stack capacitance, µF (Table 1.1: 10.8 µF).
    resonance_Hz : float
        Mechanical resonance f_n, Hz (Table 1.1: 5 ± 3 kHz); ``inf`` bypasses the stage.
    damping_ratio : float
        ζ of the mechanical resonance (assumption).
    a0_um_per_V : float
        Linear (elastic) part of the hysteresis, µm/V (derived: 0.5529, the Table 3.1 DC gain
        at a 15 % loop; workbench.rigs.derivation).
    thresholds_V, weights_um_per_V : tuple of float
        Play thresholds (absolute drive) and weights of the truth PI part.
    envelope_xsat_um : float
        Saturation of the output envelope X_sat·tanh(z/X_sat), µm (0 = linear envelope).
    rest_state : {"centred", "virgin"}
        Hysteresis state at ``reset``: every play operator centred at the offset (as left by
        a decaying sine about it; the PI model's w0 = 0, Eq. 1.7; default) or reached by a
        quasi-static ramp from a virgin 0 V.
    creep_gains, creep_tau_s : tuple of float
        Creep terms κ_j (-) and time constants T_j (s); empty = no creep.
    sensor_bandwidth_Hz : float
        First-order sensor low-pass, Hz (Table 1.2: DC-1 kHz); ``inf`` bypasses it.
    sensor_noise_um : float
        Gaussian sensor noise, µm RMS (assumption, below the 2 nm resolution).
    adc_lsb_um : float
        ADC step referred to displacement, µm (Table 1.2 resolution 2 nm, §1.6 16 bit);
        0 disables.
    """

    name: str = "pft1110-sim"
    dt_s: float = 0.0005
    seed: int = 0
    io_delay_samples: int = 0
    limits: VoltageLimits = field(default_factory=VoltageLimits)
    dac_bits: int = 16
    max_substep_s: float = 20e-6
    driver_R_ohm: float = 1.205
    capacitance_uF: float = 10.8
    resonance_Hz: float = 5000.0
    damping_ratio: float = 0.05
    a0_um_per_V: float = 0.5529
    thresholds_V: tuple[float, ...] = _THR
    weights_um_per_V: tuple[float, ...] = _WTS
    envelope_xsat_um: float = 140.0
    rest_state: str = "centred"
    creep_gains: tuple[float, ...] = (0.01, 0.01, 0.01)
    creep_tau_s: tuple[float, ...] = (0.05, 0.5, 5.0)
    sensor_bandwidth_Hz: float = 1000.0
    sensor_noise_um: float = 0.001
    adc_lsb_um: float = 0.002

    def __post_init__(self) -> None:
        check_positive(self.dt_s, "dt_s")
        check_int(self.seed, "seed", minimum=0)
        n_delay = check_int(self.io_delay_samples, "io_delay_samples", minimum=0)
        if n_delay > MAX_IO_DELAY_SAMPLES:
            raise ValueError(
                f"io_delay_samples: must be <= {MAX_IO_DELAY_SAMPLES} sampling periods, "
                f"got {n_delay}"
            )
        if not isinstance(self.limits, VoltageLimits):
            raise ValueError("limits: must be a VoltageLimits")
        if self.limits.v_min_V < V_MIN_ABS_V or self.limits.v_max_V > V_MAX_ABS_V:
            raise ValueError(
                f"limits: the PFT-1110 takes [{V_MIN_ABS_V:g}, {V_MAX_ABS_V:g}] V (Table 1.1), "
                f"got [{self.limits.v_min_V:g}, {self.limits.v_max_V:g}] V"
            )
        check_int(self.dac_bits, "dac_bits", minimum=0)
        check_positive(self.max_substep_s, "max_substep_s")
        check_positive(self.driver_R_ohm, "driver_R_ohm", allow_zero=True)
        check_positive(self.capacitance_uF, "capacitance_uF")
        if not (self.resonance_Hz > 0):
            raise ValueError(f"resonance_Hz: must be > 0 (inf = bypass), got {self.resonance_Hz}")
        if not 0.0 <= self.damping_ratio < 1.0:
            raise ValueError(f"damping_ratio: must lie in [0, 1), got {self.damping_ratio}")
        check_positive(self.a0_um_per_V, "a0_um_per_V", allow_zero=True)
        thr = as_1d_finite(self.thresholds_V, "thresholds_V")
        wts = as_1d_finite(self.weights_um_per_V, "weights_um_per_V")
        if thr.shape != wts.shape:
            raise ValueError("weights_um_per_V: must have one weight per threshold")
        if np.any(thr < 0):
            raise ValueError("thresholds_V: must be non-negative")
        check_increasing(thr, "thresholds_V")
        if np.any(wts < 0):
            raise ValueError("weights_um_per_V: must be non-negative")
        check_positive(self.envelope_xsat_um, "envelope_xsat_um", allow_zero=True)
        if self.rest_state not in ("centred", "virgin"):
            raise ValueError(f"rest_state: must be 'centred' or 'virgin', got {self.rest_state!r}")
        if len(self.creep_gains) != len(self.creep_tau_s):
            raise ValueError("creep_tau_s: must have one time constant per creep gain")
        for g in self.creep_gains:
            check_positive(g, "creep_gains", allow_zero=True)
        for t in self.creep_tau_s:
            check_positive(t, "creep_tau_s")
        if not (self.sensor_bandwidth_Hz > 0):
            raise ValueError(
                f"sensor_bandwidth_Hz: must be > 0 (inf = bypass), got {self.sensor_bandwidth_Hz}"
            )
        check_positive(self.sensor_noise_um, "sensor_noise_um", allow_zero=True)
        check_positive(self.adc_lsb_um, "adc_lsb_um", allow_zero=True)

    # ------------------------------------------------------------------ derived values
    @property
    def n_sub(self) -> int:
        """Sub-steps per sampling period."""
        return max(1, math.ceil(self.dt_s / self.max_substep_s - 1e-9))

    @property
    def substep_s(self) -> float:
        """Integration sub-step h = dt / n_sub, s."""
        return self.dt_s / self.n_sub

    @property
    def driver_tau_s(self) -> float:
        """Drive low-pass time constant R_out·C, s."""
        return self.driver_R_ohm * self.capacitance_uF * 1e-6

    @property
    def dac_lsb_V(self) -> float:
        """DAC step referred to the absolute drive, V (0 = no quantisation)."""
        if self.dac_bits == 0:
            return 0.0
        return (self.limits.v_max_V - self.limits.v_min_V) / (2**self.dac_bits - 1)

    def replace(self, **changes) -> BenchParams:
        """A copy with some fields changed (``limits`` fields may be given as a dict)."""
        if isinstance(changes.get("limits"), dict):
            changes["limits"] = dataclasses.replace(self.limits, **changes["limits"])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain, JSON-ready dict (inf as the string "inf"; see
        :func:`workbench.rigs.protocol.json_ready`)."""
        return json_ready(dataclasses.asdict(self))

    # ------------------------------------------------------------------ kernel arrays
    def kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """(p, thr, wts, ck, ce) for :func:`workbench.rigs.truth.run_truth`."""
        h = self.substep_s
        p = np.zeros(T.N_PARAMS)
        lim = self.limits
        p[T.P_OFFSET] = lim.offset_V
        p[T.P_VMIN] = lim.v_min_V
        p[T.P_VMAX] = lim.v_max_V
        p[T.P_MAXDV] = lim.slew_V_per_s * self.dt_s if lim.slew_V_per_s > 0 else 0.0
        p[T.P_DACLSB] = self.dac_lsb_V
        p[T.P_NSUB] = self.n_sub
        tau = self.driver_tau_s
        p[T.P_EDRV] = math.exp(-h / tau) if tau > 0 else 0.0
        p[T.P_A0] = self.a0_um_per_V
        p[T.P_XSAT] = self.envelope_xsat_um
        phi, gam = T.mech_zoh(self.resonance_Hz, self.damping_ratio, h)
        p[T.P_M00], p[T.P_M01], p[T.P_M10], p[T.P_M11] = phi.ravel()
        p[T.P_G0], p[T.P_G1] = gam
        fs = self.sensor_bandwidth_Hz
        p[T.P_ES] = math.exp(-h * 2.0 * math.pi * fs) if math.isfinite(fs) else 0.0
        p[T.P_ADCLSB] = self.adc_lsb_um
        p[T.P_NOISE] = self.sensor_noise_um
        p[T.P_DELAY] = self.io_delay_samples
        thr = np.asarray(self.thresholds_V, dtype=float)
        wts = np.asarray(self.weights_um_per_V, dtype=float)
        ck = np.asarray(self.creep_gains, dtype=float)
        ce = np.exp(-h / np.asarray(self.creep_tau_s, dtype=float))
        return p, thr, wts, ck, ce


# ---------------------------------------------------------------------- TOML rig files
_SECTIONS = ("rig", "limits", "daq", "driver", "actuator", "hysteresis", "creep", "sensor")
_LIMIT_KEYS = {"v_min_V", "v_max_V", "offset_V", "slew_V_per_s", "safe"}


def _value(entry, where: str):
    if isinstance(entry, dict):
        if "value" not in entry:
            raise ValueError(f"{where}: entry needs a 'value' (and 'unit', 'source')")
        return entry["value"]
    return entry


def params_from_toml(path: str | Path, skip: tuple[str, ...] = ("kind",)) -> BenchParams:
    """Read a rig file (sections ``[rig] [limits] [daq] [driver] [actuator] [hysteresis]
    [creep] [sensor]``, each key ``{ value = ..., unit = "...", source = "..." }``).

    Top-level keys in ``skip`` (default the rig ``kind``, read by
    :func:`workbench.rigs.loader.load_rig_spec`) are ignored.

    Raises
    ------
    FileNotFoundError
        ``rig: no rig file ...`` when ``path`` does not exist.
    ValueError
        ``path: ...`` for an unreadable file or an unknown key.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"rig: no rig file {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"path: cannot read rig file {path}: {exc}") from None
    fields = {f.name for f in dataclasses.fields(BenchParams)} - {"limits"}
    kw: dict = {}
    lim: dict = {}
    for section, table in data.items():
        if section in skip:
            continue
        if section not in _SECTIONS or not isinstance(table, dict):
            raise ValueError(f"path: unknown section [{section}] in {path}")
        for key, entry in table.items():
            val = _value(entry, f"path: [{section}].{key}")
            if section == "limits" and key in _LIMIT_KEYS:
                lim[key] = val
            elif key in fields:
                kw[key] = tuple(float(x) for x in val) if isinstance(val, list) else val
            else:
                raise ValueError(f"path: unknown key [{section}].{key} in {path}")
    kw["limits"] = VoltageLimits(**lim)
    return BenchParams(**kw)


# ---------------------------------------------------------------------- noise source
class _NoiseStream:
    """Standard-normal draws from a seeded PCG64 Generator in fixed chunks.

    Per-step and whole-sequence use consume the same buffer, so both see the same values.
    """

    CHUNK = 8192

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self._buf = np.empty(0)
        self._pos = 0

    def take(self, n: int) -> np.ndarray:
        out = np.empty(n)
        filled = 0
        while filled < n:
            if self._pos >= self._buf.shape[0]:
                self._buf = self._rng.standard_normal(self.CHUNK)
                self._pos = 0
            m = min(n - filled, self._buf.shape[0] - self._pos)
            out[filled : filled + m] = self._buf[self._pos : self._pos + m]
            self._pos += m
            filled += m
        return out


@dataclass(frozen=True)
class SequenceRecord:
    """Per-sample record of a whole-sequence run (what the limits did)."""

    u_cmd_V: np.ndarray
    v_abs_V: np.ndarray
    clipped: np.ndarray


class SimulatedBench:
    """Simulated PFT-1110 bench: driver, actuator, sensor, DAQ (§1.6, Tables 1.1-1.2).

    Parameters
    ----------
    params : BenchParams, optional
        Defaults to the values of ``hw/pft1110-sim.toml``.
    source : str, optional
        Where the parameters came from (recorded by :meth:`describe`).

    Notes
    -----
    ``reset(seed)`` puts the stack at the offset voltage (reached quasi-statically from a
    de-energised virgin state), zeroes the sensor, fills the I/O delay register
    (``params.io_delay_samples``) with the rest reading and returns it. ``seed=None``
    uses ``params.seed`` so runs are reproducible by default. A non-finite command raises
    ``ValueError`` after the DAC is set to the safe voltage (``limits.safe``; default the
    offset, u = 0), with no time advanced.
    """

    def __init__(self, params: BenchParams | None = None, *, source: str | None = None) -> None:
        self.params = params if params is not None else BenchParams()
        self.source = source or "BenchParams defaults"
        self.dt_s = self.params.dt_s
        self.limits = self.params.limits
        self._p, self._thr, self._wts, self._ck, self._ce = self.params.kernel_arrays()
        self._state = np.zeros(
            T.state_size(self._ck.shape[0], self._thr.shape[0], self.params.io_delay_samples)
        )
        self._work = np.zeros(self.params.n_sub)
        self._u1 = np.zeros(1)
        self._y1 = np.zeros(1)
        self._v1 = np.zeros(1)
        self._c1 = np.zeros(1, dtype=np.bool_)
        self._closed = False
        self.reset()

    @classmethod
    def from_toml(cls, path: str | Path = DEFAULT_RIG_FILE) -> SimulatedBench:
        """Build a bench from a simulated rig file (default ``hw/pft1110-sim.toml``); a
        missing file raises ``FileNotFoundError`` (:func:`workbench.rigs.load_rig` is the
        loader for any rig kind, with overrides)."""
        return cls(params_from_toml(path), source=str(path))

    # ------------------------------------------------------------------ Rig protocol
    def reset(self, seed: int | None = None) -> float:
        """Rest at the offset, zero the sensor, reseed the noise; return the first y, µm."""
        seed = self.params.seed if seed is None else check_int(seed, "seed", minimum=0)
        self.seed = seed
        self._noise = _NoiseStream(seed)
        T.init_state(
            self._state,
            self._p,
            self._thr,
            self._wts,
            self._ck,
            self._ce,
            self.limits.offset_V,
            self.params.rest_state == "centred",
        )
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        n = self._noise.take(1)
        y0 = self._state[T.S_S] + self.params.sensor_noise_um * n[0]
        q = self.params.adc_lsb_um
        if q > 0:
            y0 = math.floor(y0 / q + 0.5) * q
        y0 -= self._state[T.S_ZERO]
        self._state[T.delay_base(self._ck, self._thr) :] = y0  # the I/O delay register
        return float(y0)

    def step(self, u_V: float) -> float:
        """Apply command ``u_V`` (V, relative to the offset) for one period; return y, µm."""
        if self._closed:
            raise ValueError("rig: the bench is closed")
        try:
            u = check_command(u_V)
        except ValueError:
            self.go_safe()
            raise
        self._u1[0] = u
        T.run_truth(
            self._state,
            self._p,
            self._thr,
            self._wts,
            self._ck,
            self._ce,
            self._work,
            self._u1,
            self._noise.take(1),
            self._y1,
            self._v1,
            self._c1,
        )
        self._last = StepRecord(u, float(self._v1[0]), bool(self._c1[0]), False)
        return float(self._y1[0])

    def simulate(self, u_V: np.ndarray) -> tuple[np.ndarray, SequenceRecord]:
        """Whole-sequence form of :meth:`step` (same kernel, bitwise the same results).

        Parameters
        ----------
        u_V : array_like
            Commands relative to the offset, V. A non-finite entry raises ``ValueError``
            (naming its index) before anything runs, after driving the safe voltage.

        Returns
        -------
        y_um : ndarray
            Measured displacement after each period, µm.
        record : SequenceRecord
            Commands, applied absolute drive (V) and clip flags.
        """
        try:
            u = as_1d_finite(u_V, "u_V")
        except ValueError:
            self.go_safe()
            raise
        n = u.shape[0]
        y = np.empty(n)
        v = np.empty(n)
        c = np.empty(n, dtype=np.bool_)
        T.run_truth(
            self._state,
            self._p,
            self._thr,
            self._wts,
            self._ck,
            self._ce,
            self._work,
            u,
            self._noise.take(n),
            y,
            v,
            c,
        )
        self._last = StepRecord(float(u[-1]), float(v[-1]), bool(c[-1]), False)
        return y, SequenceRecord(u.copy(), v, c)

    def fused_kernel(self, n: int):
        """The compiled step of the next ``n`` samples for :mod:`workbench.fused_loop`.

        Takes the ``n`` noise draws now (the values :meth:`step` would draw one by one); the
        kernel advances this bench's own state vector.
        """
        from workbench.fused_loop import RigKernel

        if self._closed:
            raise ValueError("rig: the bench is closed")
        state = (self._state, self._p, self._thr, self._wts, self._ck, self._ce, self._work)
        return RigKernel(T.fused_step, state + (self._noise.take(n),))

    def go_safe(self) -> None:
        """Set the DAC to the safe voltage now (no time advances; the range still applies)."""
        self._state[T.S_VDAC] = self.limits.safe_V
        self._last = StepRecord(float("nan"), self.limits.safe_V, True, True)

    def close(self) -> None:
        """Drive the safe voltage; the simulator holds no other resources."""
        self.go_safe()
        self._closed = True

    @property
    def last_step(self) -> StepRecord:
        """What the limits did with the last command."""
        return self._last

    def describe(self) -> dict:
        """JSON-ready description for Parquet metadata."""
        return {
            "rig": "SimulatedBench",
            "name": self.params.name,
            "source": self.source,
            "dt_s": self.dt_s,
            "seed": self.seed,
            "limits": self.limits.to_dict(),
            "n_sub": self.params.n_sub,
            "driver_tau_s": self.params.driver_tau_s,
            "params": self.params.to_dict(),
            "truth_model": (
                "DAC(16 bit, clip, slew) -> RC driver lag -> generalised PI on absolute drive "
                "(play operators, smooth weights) + creep -> tanh envelope -> 2nd-order stage "
                "(sub-steps, exact ZOH) -> 1st-order sensor -> noise -> ADC -> I/O delay "
                f"({self.params.io_delay_samples} periods)"
            ),
        }

    # ------------------------------------------------------------------ inspection
    @property
    def state(self) -> np.ndarray:
        """A copy of the kernel state vector (layout in :mod:`workbench.rigs.truth`)."""
        return self._state.copy()

    @property
    def position_um(self) -> float:
        """True stage position relative to the zeroed rest, µm (no sensor, no noise)."""
        return float(self._state[T.S_X] - self._state[T.S_ZERO])


# ---------------------------------------------------------------------- calibration measures
def loop_width_percent(
    u_V: np.ndarray, y_um: np.ndarray, dt_s: float, t0_s: float = 1.0, t1_s: float = 2.0
) -> tuple[float, float]:
    """Hysteresis width and gain of one input cycle (Table 1.1's "hysteresis 15 ± 3 %").

    Takes the samples in [t0_s, t1_s] (by default the second cycle of the §2.2 excitation,
    minimum to minimum), splits them at the input maximum into the ascending and the
    descending branch, and returns

    - the largest vertical distance between the branches as % of the output range, and
    - the output range over the input range, µm/V.
    """
    u = as_1d_finite(u_V, "u_V")
    y = as_1d_finite(y_um, "y_um")
    dt_s = check_positive(dt_s, "dt_s")
    if u.shape != y.shape:
        raise ValueError("y_um: must have the same length as u_V")
    i0, i1 = int(round(t0_s / dt_s)), int(round(t1_s / dt_s))
    if not 0 <= i0 < i1 < u.shape[0]:
        raise ValueError(f"t1_s: window [{t0_s}, {t1_s}] s is outside the record")
    uu, yy = u[i0 : i1 + 1], y[i0 : i1 + 1]
    im = int(np.argmax(uu))
    if im == 0 or im == uu.shape[0] - 1:
        raise ValueError("u_V: the window must hold one rising and one falling half-cycle")
    ua, ya = uu[: im + 1], yy[: im + 1]
    ud, yd = uu[im:][::-1], yy[im:][::-1]
    g = np.linspace(max(ua.min(), ud.min()), min(ua.max(), ud.max()), 400)
    d = np.interp(g, ud, yd) - np.interp(g, ua, ya)
    y_range = float(yy.max() - yy.min())
    return 100.0 * float(d.max()) / y_range, y_range / float(uu.max() - uu.min())


def stroke_um(params: BenchParams | None = None) -> float:
    """Quasi-static stroke over 0-150 V from the de-energised virgin state, µm (Table 1.1:
    ≥ 83 µm). Driver lag and creep are switched off; the ramp takes 3000 samples."""
    p = params if params is not None else BenchParams()
    q = SimulatedBench(p.replace(driver_R_ohm=0.0, creep_gains=(), creep_tau_s=()))
    lim = p.limits
    T.init_state(q._state, q._p, q._thr, q._wts, q._ck, q._ce, lim.v_min_V, False)
    x0 = q.position_um
    q.simulate(np.linspace(lim.u_min_V, lim.u_max_V, 3000))
    return q.position_um - x0
