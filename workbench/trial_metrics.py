"""Tracking and timing metrics of one trial trace (thesis Table 6.1, §4.3.2.1, §4.4, §5.5).

All functions are pure: they read the trace DataFrame written by
:func:`workbench.trials.run_trial` (columns ``t_s``, ``yd_um``, ``y_um``, ``e_um``,
``compute_ns``) and return numbers.

Steady-state window
-------------------
The thesis reads the "maximum error at steady state" off the error plots (§4.3.2.1: "the
maximum error at steady state is about 0.4 %"; §5.5: "within ±0.02 µm when the system is at
steady state") and Table 6.1 gives it in percent of the reference amplitude (10 µm, §2.4). It
does not say where steady state begins. Here the window is ``t ≥ steady_state_start_s`` with
default :data:`DEFAULT_STEADY_STATE_START_S` = 5 s, i.e. the second half of the 10 s trials:

* it lies well past the slowest transient the thesis reports, MRAC's 1–2 s (§5.6);
* it still holds 5 periods of y_d1 (1 Hz) and 2.5 periods of the 0.5 Hz part of y_d4.

``steady_state_last_s`` selects "the last N seconds" instead. A trace that ends before the
window starts (a trial stopped early) gives NaN for the steady-state figures.

Settling
--------
``settling_s`` is the first time after which |e| stays within a fixed band,
``settling_band_percent`` of the amplitude (default 2 %). ``transient_s`` is the first time
after which |e| stays within ``transient_factor`` (default 1.5) times the trial's own
steady-state maximum error: it measures how long the transient lasts whatever the final
accuracy, which is how §5.6 compares MRAC's slow transient with the other controllers.
Both are NaN when the trace never enters its band for good.

Limit cycle
-----------
A loop can run to the end, inside every bound, and still not track: it oscillates by
itself. :func:`limit_cycle_reason` flags that by one rule, fixed before any campaign result
was looked at. The steady-state window is cut into consecutive blocks of ``block_s``
(default :data:`DEFAULT_LIMIT_CYCLE_BLOCK_S` = 0.5 s; a last, shorter block is left out);
in each block the error's *oscillation amplitude* is ``√2 · std(e)``, the amplitude of a
sine with that RMS about the block's mean. The trial is a limit cycle when that amplitude
exceeds ``factor`` × the reference amplitude (default :data:`DEFAULT_LIMIT_CYCLE_FACTOR` = 2)
in at least ``min_blocks`` consecutive blocks (default
:data:`DEFAULT_LIMIT_CYCLE_MIN_BLOCKS` = 4, i.e. 2 s, the longest reference period, y_d4's).
Why 2: a loop that applies no command at all has ``e = y_d``, whose oscillation amplitude is
at most the reference amplitude (the sum of y_d4's two sines included), so an error
oscillating at twice that can only be made by the loop itself. A sustained *offset* is not
an oscillation and is not flagged by this rule.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from workbench.fused_loop import NOT_TIMED
from workbench.validation import as_1d_finite, check_positive

__all__ = [
    "DEFAULT_LIMIT_CYCLE_BLOCK_S",
    "DEFAULT_LIMIT_CYCLE_FACTOR",
    "DEFAULT_LIMIT_CYCLE_MIN_BLOCKS",
    "DEFAULT_SETTLING_BAND_PERCENT",
    "DEFAULT_STEADY_STATE_START_S",
    "DEFAULT_TRANSIENT_FACTOR",
    "compute_time_stats",
    "limit_cycle_reason",
    "loop_status",
    "max_steady_state_error",
    "oscillation_amplitudes",
    "rms",
    "settling_time",
    "steady_state_mask",
    "trial_metrics",
]

#: Start of the steady-state window in s (module docstring; §5.6 transient 1–2 s).
DEFAULT_STEADY_STATE_START_S = 5.0
#: Settling band in percent of the reference amplitude.
DEFAULT_SETTLING_BAND_PERCENT = 2.0
#: ``transient_s`` band as a multiple of the steady-state maximum |e|.
DEFAULT_TRANSIENT_FACTOR = 1.5
#: Limit-cycle rule (module docstring): block length, s ...
DEFAULT_LIMIT_CYCLE_BLOCK_S = 0.5
#: ... oscillation amplitude above this multiple of the reference amplitude ...
DEFAULT_LIMIT_CYCLE_FACTOR = 2.0
#: ... in at least this many consecutive blocks (4 × 0.5 s = y_d4's 2 s period).
DEFAULT_LIMIT_CYCLE_MIN_BLOCKS = 4


def steady_state_mask(
    t_s: np.ndarray,
    steady_state_start_s: float | None = DEFAULT_STEADY_STATE_START_S,
    steady_state_last_s: float | None = None,
) -> np.ndarray:
    """Boolean mask of the steady-state samples.

    Parameters
    ----------
    t_s : ndarray
        Sample times, s (non-decreasing).
    steady_state_start_s : float or None
        Window is ``t ≥ steady_state_start_s`` (default 5 s). Ignored if
        ``steady_state_last_s`` is given.
    steady_state_last_s : float or None
        If given, the window is the last ``steady_state_last_s`` seconds of the trace, i.e.
        ``t ≥ t_end + dt − steady_state_last_s`` (dt from the last two samples).
    """
    t = as_1d_finite(t_s, "t_s", min_len=0) if len(t_s) else np.zeros(0)
    if steady_state_last_s is not None:
        last = check_positive(steady_state_last_s, "steady_state_last_s")
        if t.size == 0:
            return np.zeros(0, dtype=bool)
        dt = float(t[-1] - t[-2]) if t.size > 1 else 0.0
        return t >= t[-1] + dt - last - 1e-12
    if steady_state_start_s is None:
        raise ValueError("steady_state_start_s: give it or steady_state_last_s")
    start = check_positive(steady_state_start_s, "steady_state_start_s", allow_zero=True)
    return t >= start - 1e-12


def max_steady_state_error(e_um: np.ndarray, mask: np.ndarray, amplitude_um: float) -> tuple:
    """Maximum |e| over the masked samples, in µm and in % of ``amplitude_um`` (Table 6.1).

    Returns ``(max_um, max_percent)``; both NaN when the mask selects nothing.
    """
    amp = check_positive(amplitude_um, "amplitude_um")
    e = np.asarray(e_um, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if m.shape != e.shape:
        raise ValueError(f"mask: shape {m.shape} does not match e_um {e.shape}")
    if not m.any():
        return math.nan, math.nan
    mx = float(np.max(np.abs(e[m])))
    return mx, 100.0 * mx / amp


def rms(x: np.ndarray) -> float:
    """Root mean square (NaN for an empty array)."""
    a = np.asarray(x, dtype=np.float64)
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def settling_time(t_s: np.ndarray, e_um: np.ndarray, band_um: float) -> float:
    """First time after which |e| stays within ``band_um`` until the end of the trace.

    Parameters
    ----------
    t_s, e_um : ndarray
        Times (s) and errors (µm), same length.
    band_um : float
        Band half-width, µm (> 0).

    Returns
    -------
    float
        t_s of the first sample of the final in-band stretch; ``t_s[0]`` if |e| never leaves
        the band; NaN if the last sample is outside the band (never settles) or the trace is
        empty.
    """
    band = check_positive(band_um, "band_um")
    t = np.asarray(t_s, dtype=np.float64)
    e = np.asarray(e_um, dtype=np.float64)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError(f"e_um: shape {e.shape} does not match t_s {t.shape}")
    if t.size == 0:
        return math.nan
    outside = ~(np.abs(e) <= band)  # NaN counts as outside
    if outside[-1]:
        return math.nan
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return float(t[0])
    return float(t[idx[-1] + 1])


def compute_time_stats(compute_ns: np.ndarray, deadline_ns: float | None = None) -> dict:
    """Statistics of the per-step computation time (§4.4 reports the mean).

    Parameters
    ----------
    compute_ns : ndarray
        Per-step controller time, ns.
    deadline_ns : float, optional
        Budget per step, ns (the sample period, 0.5 ms = 500 000 ns in the thesis). A step
        misses the deadline when it takes strictly longer.

    Returns
    -------
    dict
        ``compute_mean_ns``, ``compute_median_ns``, ``compute_p99_ns`` (linear-interpolated
        99th percentile), ``compute_max_ns``, ``deadline_ns``, ``deadline_misses`` and
        ``deadline_miss_fraction`` (NaN / 0 for an empty array).
    """
    c = np.asarray(compute_ns, dtype=np.float64)
    if c.ndim != 1:
        raise ValueError(f"compute_ns: must be one-dimensional, got shape {c.shape}")
    out = {
        "compute_mean_ns": math.nan,
        "compute_median_ns": math.nan,
        "compute_p99_ns": math.nan,
        "compute_max_ns": math.nan,
        "deadline_ns": math.nan if deadline_ns is None else float(deadline_ns),
        "deadline_misses": 0,
        "deadline_miss_fraction": math.nan,
    }
    if deadline_ns is not None:
        check_positive(deadline_ns, "deadline_ns")
    if c.size == 0:
        return out
    out.update(
        compute_mean_ns=float(np.mean(c)),
        compute_median_ns=float(np.median(c)),
        compute_p99_ns=float(np.percentile(c, 99)),
        compute_max_ns=float(np.max(c)),
    )
    if deadline_ns is not None:
        misses = int(np.count_nonzero(c > float(deadline_ns)))
        out.update(deadline_misses=misses, deadline_miss_fraction=misses / c.size)
    return out


def oscillation_amplitudes(
    t_s: np.ndarray, e_um: np.ndarray, mask: np.ndarray, block_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(block_start_s, amplitude_um)``: ``√2 · std(e)`` in consecutive ``block_s`` blocks of
    the masked samples (module docstring, "Limit cycle"); a last, shorter block is left out."""
    block = check_positive(block_s, "block_s")
    t = np.asarray(t_s, dtype=np.float64)[np.asarray(mask, dtype=bool)]
    e = np.asarray(e_um, dtype=np.float64)[np.asarray(mask, dtype=bool)]
    if t.size < 2:
        return np.zeros(0), np.zeros(0)
    dt = float(t[1] - t[0])
    per_block = int(round(block / dt)) if dt > 0 else 0
    n_blocks = t.size // per_block if per_block > 0 else 0
    if n_blocks == 0:
        return np.zeros(0), np.zeros(0)
    blocks = e[: n_blocks * per_block].reshape(n_blocks, per_block)
    return t[: n_blocks * per_block : per_block], math.sqrt(2.0) * blocks.std(axis=1)


def limit_cycle_reason(
    t_s: np.ndarray,
    e_um: np.ndarray,
    mask: np.ndarray,
    amplitude_um: float,
    *,
    factor: float = DEFAULT_LIMIT_CYCLE_FACTOR,
    block_s: float = DEFAULT_LIMIT_CYCLE_BLOCK_S,
    min_blocks: int = DEFAULT_LIMIT_CYCLE_MIN_BLOCKS,
) -> str:
    """Why the masked error is a sustained oscillation (module docstring), or ``""``.

    Flags ``min_blocks`` or more consecutive ``block_s`` blocks whose oscillation amplitude
    ``√2 · std(e)`` exceeds ``factor × amplitude_um``.
    """
    amp = check_positive(amplitude_um, "amplitude_um")
    check_positive(factor, "factor")
    if int(min_blocks) < 1:
        raise ValueError(f"min_blocks: must be >= 1, got {min_blocks}")
    starts, osc = oscillation_amplitudes(t_s, e_um, mask, block_s)
    over = osc > factor * amp
    run = best = first = 0
    for i, flag in enumerate(over):
        run = run + 1 if flag else 0
        if run > best:
            best, first = run, i - run + 1
    if best < int(min_blocks):
        return ""
    worst = float(np.min(osc[first : first + best]))
    return (
        f"limit cycle: error oscillation amplitude (sqrt(2)*std per {block_s:g} s block) "
        f">= {worst:.3g} um, above {factor:g} x the {amp:g} um reference amplitude, in "
        f"{best} consecutive blocks from t = {starts[first]:.2f} s"
    )


def _trace_dt(trace: pd.DataFrame) -> float:
    dt = trace.attrs.get("dt_s") if hasattr(trace, "attrs") else None
    if dt is not None:
        return float(dt)
    t = trace["t_s"].to_numpy()
    return float(t[1] - t[0]) if t.size > 1 else math.nan


def loop_status(
    trace: pd.DataFrame,
    amplitude_um: float,
    steady_state_start_s: float | None = DEFAULT_STEADY_STATE_START_S,
) -> tuple[str, str]:
    """``("limit_cycle", reason)`` when :func:`limit_cycle_reason` flags the trace's
    steady-state error (default rule), else ``("ok", "")``. For a trial that ran to the end;
    the runner keeps a "diverged" or "failed" status as it is."""
    t = trace["t_s"].to_numpy(dtype=np.float64)
    e = trace["e_um"].to_numpy(dtype=np.float64)
    reason = limit_cycle_reason(t, e, steady_state_mask(t, steady_state_start_s), amplitude_um)
    return ("limit_cycle", reason) if reason else ("ok", "")


def trial_metrics(
    trace: pd.DataFrame,
    amplitude_um: float,
    steady_state_start_s: float | None = DEFAULT_STEADY_STATE_START_S,
    *,
    steady_state_last_s: float | None = None,
    settling_band_percent: float = DEFAULT_SETTLING_BAND_PERCENT,
    transient_factor: float = DEFAULT_TRANSIENT_FACTOR,
    deadline_s: float | None = None,
) -> dict:
    """Metrics of one trial (Table 6.1 max steady-state error, RMS, settling, compute time).

    Parameters
    ----------
    trace : pandas.DataFrame
        Columns ``t_s``, ``e_um`` and, where the trial was timed, ``compute_ns``
        (``run_trial`` output). Without ``compute_ns``, or where it is
        :data:`~workbench.fused_loop.NOT_TIMED` (a fused run without the timing pass), the
        compute-time figures are "not measured" (NaN; :func:`compute_time_stats` of nothing).
    amplitude_um : float
        Reference amplitude, µm (10 µm for y_d1..y_d4, §2.4); the percentages divide by it.
    steady_state_start_s : float or None
        Start of the steady-state window, s (default 5 s; module docstring).
    steady_state_last_s : float or None
        Use the last N seconds as the window instead.
    settling_band_percent : float
        Band for ``settling_s``, % of the amplitude (default 2 %).
    transient_factor : float
        Band for ``transient_s`` as a multiple of the steady-state max |e| (default 1.5).
    deadline_s : float or None
        Per-step compute budget, s; default the sample period (``trace.attrs["dt_s"]`` or
        the ``t_s`` spacing).

    Returns
    -------
    dict
        ``max_ss_error_um``, ``max_ss_error_percent``, ``rms_ss_error_um``, ``rms_error_um``
        (whole trace), ``settling_s``, ``transient_s``, ``steady_state_start_s`` (the first
        time in the window), ``n_samples``, ``n_ss_samples``, ``duration_s`` and the
        :func:`compute_time_stats` keys.
    """
    if not isinstance(trace, pd.DataFrame):
        raise ValueError("trace: must be a pandas DataFrame")
    for col in ("t_s", "e_um"):
        if col not in trace.columns:
            raise ValueError(f"trace: missing column {col!r}")
    amp = check_positive(amplitude_um, "amplitude_um")
    band_pct = check_positive(settling_band_percent, "settling_band_percent")
    factor = check_positive(transient_factor, "transient_factor")
    t = trace["t_s"].to_numpy(dtype=np.float64)
    e = trace["e_um"].to_numpy(dtype=np.float64)
    dt = _trace_dt(trace)
    if deadline_s is None:
        deadline_ns = dt * 1e9 if math.isfinite(dt) else None
    else:
        deadline_ns = check_positive(deadline_s, "deadline_s") * 1e9

    mask = steady_state_mask(t, steady_state_start_s, steady_state_last_s)
    mx_um, mx_pct = max_steady_state_error(e, mask, amp)
    out: dict = {
        "max_ss_error_um": mx_um,
        "max_ss_error_percent": mx_pct,
        "rms_ss_error_um": rms(e[mask]),
        "rms_error_um": rms(e),
        "settling_s": settling_time(t, e, band_pct / 100.0 * amp) if t.size else math.nan,
        "transient_s": (
            settling_time(t, e, factor * mx_um) if math.isfinite(mx_um) and mx_um > 0 else math.nan
        ),
        "steady_state_start_s": float(t[mask][0]) if mask.any() else math.nan,
        "n_samples": int(t.size),
        "n_ss_samples": int(np.count_nonzero(mask)),
        "duration_s": float(t[-1] - t[0] + dt) if t.size and math.isfinite(dt) else math.nan,
    }
    ns = trace["compute_ns"].to_numpy() if "compute_ns" in trace.columns else np.zeros(0)
    out.update(compute_time_stats(ns[ns != NOT_TIMED], deadline_ns))
    return out
