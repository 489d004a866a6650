"""Learning across trials on any rig, the sensor floor, and the learned-feedforward artifact.

Beyond the thesis (§6.3). :func:`learn` repeats one reference on a rig (only the Rig protocol
is used: ``reset``, ``step``, ``dt_s``, ``limits``; simulated or network rig) and updates the
feedforward command between iterations with a law from :mod:`workbench.controllers.ilc`:

    for j = 1 .. iterations:
        prepare:  y = rig.reset(seed_j); hold the safe command for settle_s
                  (``prepare="wipe"``: then a decaying sine, :func:`wiping_excitation`)
        run:      y_j = rig response to u_j (open loop), e_j = y_d - y_j
        u_{j+1} = clip(law.update(u_j, e_j), rig limits)   (never learns beyond the limits)

- Every iteration sees new sensor noise: ``seed_j = seed + j`` (otherwise the law learns the
  noise and appears to beat the floor).
- The score is the **final** iteration, not the best one. :func:`replay` runs a learned
  command on an unseen seed without learning; the benchmark reports it beside the score.
- Where the rig exposes its true displacement (``rig.position_um``, the simulator), the error
  of the true displacement is recorded for the final (scored) iteration and the replay; the
  iterations before it run the simulator's whole-sequence ``simulate`` (bitwise the same
  readings, ~20 times faster than stepping) and record NaN there.
- **Reset and hysteresis.** The simulator's RESET restores the stack's state (play operators
  centred, creep at rest), so ``prepare="reset"`` (default) starts every iteration from the
  same state. Real hardware cannot: its plays remember the last extremum. ``prepare="wipe"``
  then drives a decaying sine about the offset before the settle period (a wiping excitation:
  each half period is smaller than the last, so every play operator ends centred, the state
  the PI model's w₀ = 0 of Eq. 1.7 assumes).
- **Status.** ``"converged"`` when the last iteration is within ``floor_factor`` × the sensor
  floor (measured on the rig first, :func:`sensor_floor`); ``"stalled"`` when the RMS error
  improved by less than ``stall_improvement`` over the last ``patience`` iterations while above
  that; ``"stopped"`` when an iteration's RMS error grew beyond ``growth_limit`` × the best so
  far: learning stops at once and the last command is kept as run (it never diverges further);
  ``"running"`` otherwise (more iterations would help).
- **Gain decay at the noise.** An iteration whose RMS error is not ``stall_improvement``
  below the best so far multiplies the law's gain by ``gain_decay`` (down to
  ``min_gain_scale``). Near the floor the update is mostly sensor noise, and the fraction
  ``γ/(2-γ)`` of the noise variance that a gain γ writes into the command (for an exact model)
  then shrinks: with γ = 0.6 the measured error's RMS is √(2/(2-γ)) = 1.20 × the noise, with
  γ/8 it is 1.02 ×. ``gain_decay = 1`` turns this off.

The learned feedforward is saved as Parquet (:func:`write_feedforward`): columns ``k``,
``t_s``, ``yd_um``, ``u_ff_V``, metadata with the law, the rig, the reference and the
convergence record; :func:`read_feedforward` returns it for a later trial to replay
(:class:`LearnedFeedforward` is the Controller-protocol form for
:func:`workbench.trials.run_trial`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numba import njit

from workbench.controllers.base import CommandLimits
from workbench.controllers.saturation import saturate, saturate_nb
from workbench.hot_kernel import hot_kernel
from workbench.ident.arx import ARXModel
from workbench.ident.lag import fit_lag, lag_excitation
from workbench.rigs.protocol import json_ready
from workbench.rigs.truth import S_X, S_ZERO, fused_step, truth_sample
from workbench.trials import command_limits
from workbench.validation import check_int, check_positive

PREPARE_MODES = ("reset", "wipe")
#: :func:`learn`'s statuses (module docstring).
LEARNING_STATUSES = ("converged", "stalled", "stopped", "running")
#: Percent errors are of the 10 µm amplitude of §2.4 (Table 6.1).
AMPLITUDE_UM = 10.0
#: Defaults: every thesis trial is 10 s, and Table 6.1's steady state starts at 5 s.
DEFAULT_SETTLE_S = 0.5
DEFAULT_STEADY_START_S = 5.0
DEFAULT_ITERATIONS = 20


# ---------------------------------------------------------------------------- rig helpers
def _limits(rig: Any) -> tuple[float, float]:
    lim = command_limits(rig)
    return lim.u_min_V, lim.u_max_V


def _safe_u(rig: Any) -> float:
    lim = getattr(rig, "limits", None)
    return float(getattr(lim, "safe_u_V", 0.0)) if lim is not None else 0.0


def wiping_excitation(
    dt_s: float, amplitude_V: float = 20.0, frequency_hz: float = 5.0, duration_s: float = 2.0
) -> np.ndarray:
    """Decaying sine ``A (1 - t/T) sin(2π f t)`` about the offset, V: wipes the hysteresis.

    Each extremum is smaller than the previous one, so the play operators (Eq. 1.4) forget
    the past and end centred. Default 20 V at 5 Hz over 2 s (slow beside every driver τ).
    """
    dt_s = check_positive(dt_s, "dt_s")
    n = int(round(check_positive(duration_s, "duration_s") / dt_s))
    t = np.arange(n) * dt_s
    return amplitude_V * (1.0 - t / (n * dt_s)) * np.sin(2.0 * np.pi * frequency_hz * t)


def prepare(rig: Any, seed: int, settle_s: float, mode: str = "reset") -> float:
    """RESET the rig with ``seed``, optionally wipe, hold the safe command; return the last y."""
    if mode not in PREPARE_MODES:
        raise ValueError(f"prepare: must be one of {PREPARE_MODES}, got {mode!r}")
    y = float(rig.reset(seed))
    safe = _safe_u(rig)
    hold = np.full(int(round(settle_s / rig.dt_s)), safe)
    u = np.concatenate([safe + wiping_excitation(rig.dt_s), hold]) if mode == "wipe" else hold
    if u.size == 0:
        return y
    simulate = getattr(rig, "simulate", None)
    if callable(simulate):  # the same kernel as step: bitwise the same readings, one call
        return float(simulate(u)[0][-1])
    for uk in u:
        y = float(rig.step(float(uk)))
    return y


@hot_kernel
def _run_with_truth(st, p, thr, wts, ck, ce, work, u, noise, y0, y_out, x_out):
    """:func:`run_open_loop`'s step loop for the simulator, compiled: ``x_out[k]`` is
    :attr:`SimulatedBench.position_um` (``st[S_X] - st[S_ZERO]``) and ``y_out[k]`` the
    reading before command ``u[k]``; the rig's state vector advances as ``rig.step`` would
    advance it (:func:`workbench.rigs.truth.truth_sample`, the noise draws of
    :meth:`SimulatedBench.fused_kernel`)."""
    y = y0
    for k in range(u.shape[0]):
        y_out[k] = y
        x_out[k] = st[S_X] - st[S_ZERO]
        y, _, _ = truth_sample(st, p, thr, wts, ck, ce, work, u[k], noise[k])


def run_open_loop(
    rig: Any,
    u_V: np.ndarray,
    seed: int,
    settle_s: float = DEFAULT_SETTLE_S,
    mode: str = "reset",
    *,
    truth: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """One iteration: prepare, then apply ``u_V``; return (y_um, true_um) before each command.

    ``y[k]`` is the measurement the command ``u[k]`` follows (the trace convention of
    :mod:`workbench.trials`); ``true[k]`` the rig's true displacement at the same instant
    (NaN when the rig does not expose ``position_um``, or with ``truth=False``). With
    ``truth=False`` a rig with a whole-sequence ``simulate`` (the simulator: the same kernel,
    bitwise the same readings as ``step``) runs the sequence in one call; with ``truth=True``
    the simulator's truth kernel runs in one compiled loop (:func:`_run_with_truth`) that
    records ``position_um`` before each command, bitwise what stepping gives.
    """
    lo, hi = _limits(rig)
    u = np.clip(np.asarray(u_V, dtype=np.float64), lo, hi)
    n = u.size
    x = np.full(n, math.nan)
    y_k = prepare(rig, seed, settle_s, mode)
    simulate = getattr(rig, "simulate", None)
    if not truth and callable(simulate):
        yy, _ = simulate(u)
        return np.concatenate([[y_k], yy[:-1]]), x
    y = np.empty(n)
    has_truth = truth and hasattr(rig, "position_um")
    kernel = getattr(rig, "fused_kernel", None)
    if has_truth and callable(kernel):
        rk = kernel(n)
        if rk.step is fused_step:  # the simulator: its truth kernel, in one compiled loop
            st, p, thr, wts, ck, ce, work, noise = rk.state
            _run_with_truth(st, p, thr, wts, ck, ce, work, u, noise, y_k, y, x)
            return y, x
    for k in range(n):
        y[k] = y_k
        if has_truth:
            x[k] = rig.position_um
        y_k = float(rig.step(float(u[k])))
    return y, x


def sensor_floor(
    rig: Any,
    *,
    seed: int = 0,
    settle_s: float = 5.0,
    window_s: float = 5.0,
    mode: str = "reset",
) -> float:
    """Largest ``|y - mean(y)|`` over ``window_s`` at the safe command after RESET and a
    ``settle_s`` settle (creep's slowest term is 5 s in the rig files): noise and
    quantisation only. µm."""
    n = int(round(check_positive(window_s, "window_s") / rig.dt_s))
    y, _ = run_open_loop(rig, np.full(n, _safe_u(rig)), seed, settle_s, mode, truth=False)
    return float(np.max(np.abs(y - y.mean())))


def identify_lag(rig: Any, *, seed: int = 10_000) -> ARXModel:
    """The first-order lag of :mod:`workbench.ident.lag` identified directly on ``rig``: its
    :func:`lag_excitation` run open loop (RESET with ``seed``, no settle), then
    :func:`fit_lag`. The pipeline does the same in two stages (acquire: ``lag_ident_run``;
    identify: ``lag_model``)."""
    sig = lag_excitation(rig.dt_s, seed=seed)
    y, _ = run_open_loop(rig, sig.values, seed, settle_s=0.0)
    return fit_lag(sig.values, y, rig.dt_s)


# ---------------------------------------------------------------------------- learning
@dataclass
class LearningResult:
    """Outcome of :func:`learn`.

    Attributes
    ----------
    u_V : ndarray
        The command of the FINAL iteration (the one scored).
    history : DataFrame
        One row per iteration: ``iteration``, ``seed``, ``max_error_um``, ``max_error_percent``
        (steady state, % of 10 µm), ``rms_error_um``, ``max_true_error_um`` and
        ``max_true_error_percent`` (true displacement, NaN if not exposed), ``u_max_abs_V``.
    status : str
        "converged" / "stalled" / "stopped" / "running" (module docstring).
    reason : str
        One line explaining ``status``.
    last_y_um, last_true_um : ndarray
        Measured and true displacement of the final iteration.
    floor_um : float
        Sensor floor used for the status, µm.
    info : dict
        Law, reference and rig descriptions.
    """

    u_V: np.ndarray
    history: pd.DataFrame
    status: str
    reason: str
    last_y_um: np.ndarray
    last_true_um: np.ndarray
    floor_um: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def final_max_error_percent(self) -> float:
        return float(self.history["max_error_percent"].iloc[-1])


def steady_max(e_um: np.ndarray, t_s: np.ndarray, start_s: float) -> float:
    """max |e| for ``t >= start_s`` (the Table 6.1 metric), µm."""
    sel = t_s >= start_s - 1e-12
    return float(np.max(np.abs(e_um[sel]))) if np.any(sel) else math.nan


def learn(
    rig: Any,
    reference: Any,
    law: Any,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    seed: int = 1,
    settle_s: float = DEFAULT_SETTLE_S,
    mode: str = "reset",
    steady_start_s: float = DEFAULT_STEADY_START_S,
    floor_um: float | None = None,
    floor_factor: float = 1.5,
    patience: int = 3,
    stall_improvement: float = 0.05,
    growth_limit: float = 2.0,
    gain_decay: float = 0.5,
    min_gain_scale: float = 0.125,
) -> LearningResult:
    """Learn a feedforward for ``reference`` on ``rig`` with ``law`` (module docstring).

    ``floor_um`` defaults to :func:`sensor_floor` measured on the rig with seed ``seed - 1``.
    Iteration j uses seed ``seed + j`` (j = 0 .. iterations - 1).
    """
    iterations = check_int(iterations, "iterations", minimum=1)
    patience = check_int(patience, "patience", minimum=1)
    if mode not in PREPARE_MODES:
        raise ValueError(f"prepare: must be one of {PREPARE_MODES}, got {mode!r}")
    try:
        t = np.asarray(reference.t_s, dtype=np.float64)
        yd = np.asarray(reference.values, dtype=np.float64)
    except AttributeError:
        raise ValueError("reference: must be a Signal with t_s and values") from None
    if yd.ndim != 1 or yd.size < 2 or not np.all(np.isfinite(yd)):
        raise ValueError("reference: values must be a finite 1-D array of >= 2 samples")
    if not math.isclose(float(t[1] - t[0]), float(rig.dt_s), rel_tol=1e-6):
        raise ValueError(f"reference: sampling period does not match rig.dt_s = {rig.dt_s} s")
    if floor_um is None:
        floor_um = sensor_floor(rig, seed=max(seed - 1, 0))
    lo, hi = _limits(rig)
    u = np.clip(law.initial(yd), lo, hi)  # what the rig cannot apply is never learned
    rows: list[dict] = []
    status, reason = "running", f"{iterations} iterations done, still improving"
    y = x = np.zeros(0)
    best_rms = math.inf
    scale = 1.0
    for j in range(iterations):
        s = seed + j
        y, x = run_open_loop(rig, u, s, settle_s, mode, truth=j == iterations - 1)
        e = yd - y
        emax = steady_max(e, t, steady_start_s)
        xmax = steady_max(yd - x, t, steady_start_s)
        sel = t >= steady_start_s - 1e-12
        rms = float(np.sqrt(np.mean(e[sel] ** 2)))
        rows.append(
            {
                "iteration": j + 1,
                "seed": s,
                "max_error_um": emax,
                "max_error_percent": 100.0 * emax / AMPLITUDE_UM,
                "rms_error_um": rms,
                "max_true_error_um": xmax,
                "max_true_error_percent": 100.0 * xmax / AMPLITUDE_UM,
                "u_max_abs_V": float(np.max(np.abs(u))),
            }
        )
        if not math.isfinite(rms) or rms > growth_limit * best_rms:
            status = "stopped"
            reason = (
                f"iteration {j + 1}: RMS error {rms:.3g} um grew beyond {growth_limit} x the best "
                f"{best_rms:.3g} um; learning stopped"
            )
            break
        if rms > (1.0 - stall_improvement) * best_rms:
            scale = max(min_gain_scale, scale * gain_decay)
        best_rms = min(best_rms, rms)
        rows[-1]["gain_scale"] = scale
        if j == iterations - 1:
            break
        u = np.clip(law.update(u, e, scale), lo, hi)
    hist = pd.DataFrame(rows)
    hist.attrs["units"] = {
        "max_error_um": "um",
        "max_error_percent": "% of 10 um",
        "rms_error_um": "um",
        "max_true_error_um": "um",
        "max_true_error_percent": "% of 10 um",
        "u_max_abs_V": "V",
    }
    if status != "stopped":
        last = float(hist["max_error_um"].iloc[-1])
        rms_hist = hist["rms_error_um"].to_numpy()
        if last <= floor_factor * floor_um:
            status = "converged"
            reason = (
                f"final max error {last:.3g} um <= {floor_factor} x sensor floor {floor_um:.3g} um"
            )
        elif rms_hist.size > patience and rms_hist[-1] > (1.0 - stall_improvement) * np.min(
            rms_hist[:-patience]
        ):
            status = "stalled"
            reason = (
                f"RMS error improved by < {100 * stall_improvement:.0f} % over the last "
                f"{patience} iterations; final max error {last:.3g} um, floor {floor_um:.3g} um"
            )
    describe = getattr(law, "describe", None)
    info = {
        "law": describe() if callable(describe) else {"law": type(law).__name__},
        "reference": str(getattr(reference, "label", "") or getattr(reference, "name", "")),
        "rig": rig.describe() if callable(getattr(rig, "describe", None)) else {},
        "settle_s": settle_s,
        "prepare": mode,
        "steady_start_s": steady_start_s,
    }
    return LearningResult(u, hist, status, reason, y, x, float(floor_um), info)


def replay(
    rig: Any,
    u_V: np.ndarray,
    reference: Any,
    *,
    seed: int,
    settle_s: float = DEFAULT_SETTLE_S,
    mode: str = "reset",
    steady_start_s: float = DEFAULT_STEADY_START_S,
) -> dict[str, float]:
    """Run a learned command once without learning; max steady-state errors (measured, true)."""
    t = np.asarray(reference.t_s, dtype=np.float64)
    yd = np.asarray(reference.values, dtype=np.float64)
    y, x = run_open_loop(rig, np.asarray(u_V, dtype=np.float64), seed, settle_s, mode)
    emax = steady_max(yd - y, t, steady_start_s)
    xmax = steady_max(yd - x, t, steady_start_s)
    return {
        "max_error_um": emax,
        "max_error_percent": 100.0 * emax / AMPLITUDE_UM,
        "max_true_error_um": xmax,
        "max_true_error_percent": 100.0 * xmax / AMPLITUDE_UM,
    }


# ---------------------------------------------------------------------------- artifact I/O
def feedforward_frame(result: LearningResult, reference: Any) -> pd.DataFrame:
    """The learned command as a frame: ``k``, ``t_s``, ``yd_um``, ``u_ff_V``."""
    t = np.asarray(reference.t_s, dtype=np.float64)
    return pd.DataFrame(
        {
            "k": np.arange(t.size, dtype=np.int64),
            "t_s": t,
            "yd_um": np.asarray(reference.values, dtype=np.float64),
            "u_ff_V": result.u_V,
        }
    )


def write_feedforward(path: str | Path, result: LearningResult, reference: Any) -> None:
    """Write the learned feedforward (Parquet, atomically) with the learning record."""
    df = feedforward_frame(result, reference)
    meta = {
        "units": {"k": "sample", "t_s": "s", "yd_um": "um", "u_ff_V": "V (relative to offset)"},
        "status": result.status,
        "reason": result.reason,
        "floor_um": result.floor_um,
        "history": result.history.to_dict(orient="list"),
        "info": result.info,
    }
    table = pa.Table.from_pandas(df, preserve_index=False)
    schema_meta = dict(table.schema.metadata or {})
    schema_meta[b"workbench"] = json.dumps(json_ready(meta)).encode()
    table = table.replace_schema_metadata(schema_meta)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)


def read_feedforward(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """Read a learned feedforward written by :func:`write_feedforward`: (frame, metadata)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no learned feedforward at {path}")
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(b"workbench")
    if raw is None:
        raise ValueError(f"path: {path} is not a learned feedforward (no workbench metadata)")
    df = table.to_pandas()
    missing = {"k", "t_s", "yd_um", "u_ff_V"} - set(df.columns)
    if missing:
        raise ValueError(f"path: {path} lacks columns {sorted(missing)}")
    return df, json.loads(raw)


@dataclass(frozen=True)
class LearnedFeedforwardParams:
    """Parameters of a replayed learned command.

    Attributes
    ----------
    u_ff_V : ndarray
        The learned command per sample, V relative to the offset (``u_ff_V`` of the
        ``learned_feedforward`` artifact).
    limits : CommandLimits
        Command limits relative to the offset, V.
    learning_status, learning_reason : str
        The learning's status and its reason (:func:`learn`); a "stalled" or "stopped"
        learning makes the replayed trial's status say so (:attr:`LearnedFeedforward.status`).
    """

    u_ff_V: np.ndarray
    limits: CommandLimits = field(default_factory=CommandLimits)
    learning_status: str = "converged"
    learning_reason: str = ""

    def __post_init__(self) -> None:
        u = np.asarray(self.u_ff_V, dtype=np.float64)
        if u.ndim != 1 or u.size == 0 or not np.all(np.isfinite(u)):
            raise ValueError("u_ff_V: must be a non-empty finite 1-D array")
        object.__setattr__(self, "u_ff_V", u)
        if not isinstance(self.limits, CommandLimits):
            raise ValueError("limits: must be a CommandLimits")
        if self.learning_status not in LEARNING_STATUSES:
            raise ValueError(
                f"learning_status: must be one of {LEARNING_STATUSES}, got {self.learning_status!r}"
            )


@njit(cache=True)
def _replay_fused(state, y, window, k, diag):  # pragma: no cover - compiled
    """:meth:`LearnedFeedforward.step` compiled: ``state = (u_ff_V, [u_min, u_max])``."""
    u_arr, lim = state
    u, _ = saturate_nb(u_arr[min(k, u_arr.shape[0] - 1)], lim[0], lim[1])
    diag[0] = u
    return u


class LearnedFeedforward:
    """Replay a learned command through the Controller protocol: ``u(k) = u_ff[k]`` (clipped).

    Samples past the end of the learned sequence hold its last value. :attr:`status` carries
    a learning that stopped improving ("stalled") or was stopped ("stopped") into the trial.
    """

    name = "ilc_replay"
    preview = 0

    def __init__(self, params: LearnedFeedforwardParams) -> None:
        if not isinstance(params, LearnedFeedforwardParams):
            raise ValueError("params: must be a LearnedFeedforwardParams")
        self.params = params
        self._u = params.u_ff_V
        self._lo, self._hi = params.limits.u_min_V, params.limits.u_max_V
        self._last = 0.0

    def reset(self) -> None:
        self._last = 0.0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        u = self._u[min(int(k), self._u.size - 1)]
        self._last = saturate(u, self._lo, self._hi)[0]
        return self._last

    def fused_kernel(self):
        """The compiled step for :mod:`workbench.fused_loop` (the replay has no state)."""
        from workbench.fused_loop import ControllerKernel

        state = (np.ascontiguousarray(self._u), np.array([self._lo, self._hi]))
        return ControllerKernel(_replay_fused, state, ("u_ff_V",))

    @property
    def status(self) -> tuple[str, str]:
        """``(learning status, reason)`` for "stalled"/"stopped"; ``("ok", "")`` otherwise."""
        p = self.params
        if p.learning_status in ("stalled", "stopped"):
            return p.learning_status, f"learning {p.learning_status}: {p.learning_reason}"
        return "ok", ""

    @property
    def diagnostics(self) -> dict[str, float]:
        return {"u_ff_V": self._last}

    def describe(self) -> dict[str, Any]:
        return {
            "controller": self.name,
            "samples": int(self._u.size),
            "learning_status": self.params.learning_status,
            "u_min_V": self._lo,
            "u_max_V": self._hi,
        }


__all__ = [
    "LEARNING_STATUSES",
    "LearnedFeedforward",
    "LearnedFeedforwardParams",
    "LearningResult",
    "identify_lag",
    "learn",
    "prepare",
    "read_feedforward",
    "replay",
    "run_open_loop",
    "sensor_floor",
    "steady_max",
    "wiping_excitation",
    "write_feedforward",
]
