"""The closed loop: one controller on one rig over one reference, with per-step timing.

When the rig and the controller both expose a compiled step kernel (the simulated bench and
every workbench controller), :func:`run_trial` runs the loop below in one compiled call
(:mod:`workbench.fused_loop`, bitwise the same trace) and then times ``controller.step`` in
a replay pass on the recorded inputs; otherwise (the network rig, a controller without a
kernel, ``fused=False``) it runs the Python step loop as written here.

:func:`run_trial` advances the rig and the controller one sample per iteration (ARCHITECTURE:
the step interface)::

    y(0) = rig.reset(seed)
    for k = 0 .. n-1:
        u(k) = controller.step(y(k), [y_d(k), ..., y_d(k+preview)], k)   # timed
        y(k+1) = rig.step(clip(u(k)))

Row k of the trace holds the measurement y(k) the controller saw, the reference y_d(k), the
error e(k) = y_d(k) − y(k) (the thesis's sign convention for the tracking error in the
figures, state convention of CONTRACTS.md), the command u(k) and what the rig applied.
``compute_ns`` is measured with :func:`time.perf_counter_ns` around ``controller.step`` only,
the quantity the thesis reports as computation time (§4.4, Fig. 5.8).

A trial never raises because the loop misbehaved: a non-finite or out-of-bound output, a
non-finite command, a command held at the voltage limits for longer than
``stop_on_saturation_s``, or an exception from the controller or the rig ends it early with
``status`` "diverged" (the loop went unstable) or "failed" (something raised) and a ``reason``.
The command handed to the rig never leaves the limits.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from workbench.controllers.base import CommandLimits, Controller
from workbench.frames import TRACE_UNITS
from workbench.fused_loop import NOT_TIMED, FusedRun, fused_kernels, run_fused
from workbench.rigs.protocol import Rig
from workbench.signals import Signal
from workbench.validation import check_int, check_positive

__all__ = ["TRACE_UNITS", "TrialResult", "command_limits", "run_trial"]

#: |y| beyond this bound (µm) counts as divergence: the actuator's range is ≥ 83 µm
#: (Table 1.1), so a larger measured displacement means the loop has left the physical range.
DEFAULT_Y_BOUND_UM = 200.0


@dataclass(frozen=True)
class TrialResult:
    """Outcome of :func:`run_trial`.

    Attributes
    ----------
    trace : pandas.DataFrame
        One row per completed step: ``k, t_s, yd_um, y_um, e_um, u_V, v_abs_V, clipped,
        compute_ns`` and one ``est_<name>`` column per controller diagnostic.
    status : str
        "ok" (ran to the end), "diverged" (output or command left the admissible set) or
        "failed" (the controller or the rig raised).
    reason : str
        Empty when ``status == "ok"``, else what stopped the trial and at which sample.
    controller : str
        ``controller.name``.
    reference : str
        ``reference.label`` (e.g. "yd1"), else ``reference.name``.
    n_planned : int
        Samples in the reference.
    wall_s : float
        Wall-clock duration of the loop, s.
    info : dict
        ``rig`` (``rig.describe()`` if available), ``seed``, ``limits_V``, ``dt_s``,
        ``last_y_um`` (the measurement after the final step, or the offending one).
    """

    trace: pd.DataFrame
    status: str
    reason: str
    controller: str
    reference: str
    n_planned: int
    wall_s: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the trial ran to the end."""
        return self.status == "ok"

    @property
    def n_steps(self) -> int:
        """Completed steps (rows of the trace)."""
        return len(self.trace)


def command_limits(rig: Rig) -> CommandLimits:
    """The controller-side command limits of ``rig``: its absolute drive limits minus the
    driver offset (``rig.limits``, a :class:`~workbench.rigs.protocol.VoltageLimits`; default
    [0, 150] V − 30 V = [−30, 120] V, Table 1.1 and §2.4)."""
    return CommandLimits(rig.limits.u_min_V, rig.limits.u_max_V)


def _diag_column(key: str) -> str:
    return key if key.startswith("est_") else f"est_{key}"


def _replay_timing(
    controller: Controller,
    run: FusedRun,
    yd_pad: np.ndarray,
    preview: int,
    warmup_steps: int,
    disable_gc: bool,
) -> np.ndarray | None:
    """``compute_ns`` of a fused run: ``controller.step`` timed on the recorded inputs.

    From ``reset`` (after the same warm-up as the step loop), each call gets the measurement
    y(k) and the reference window the fused loop gave the kernel at step k, so each timed call
    does the work it did in the loop (§4.4). Returns ``None`` when a command differs from the
    fused trace's (the kernel and the Python step disagree) or the step raises.
    """
    cns = np.full(yd_pad.shape[0] - preview, NOT_TIMED, dtype=np.int64)
    u_lo, u_hi = run.limits
    perf = time.perf_counter_ns
    ctrl_step = controller.step
    y_rec, u_rec = run.y_um, run.u_V
    gc_was_enabled = gc.isenabled()
    if disable_gc:
        gc.disable()
    try:
        controller.reset()
        if warmup_steps and run.done:
            w0 = yd_pad[: preview + 1]
            for _ in range(warmup_steps):
                ctrl_step(float(y_rec[0]), w0, 0)
            controller.reset()
        for k in range(run.done):
            window = yd_pad[k : k + preview + 1]
            t0 = perf()
            u = ctrl_step(float(y_rec[k]), window, k)
            t1 = perf()
            cns[k] = t1 - t0
            u = float(u)
            if u >= u_hi:
                u = u_hi
            elif u <= u_lo:
                u = u_lo
            if u != u_rec[k]:
                return None
    except Exception:  # noqa: BLE001 - the step loop then runs the trial and records why
        return None
    finally:
        if disable_gc and gc_was_enabled:
            gc.enable()
    return cns


def run_trial(
    rig: Rig,
    controller: Controller,
    reference: Signal,
    *,
    seed: int | None = 0,
    stop_on_saturation_s: float = 0.5,
    y_bound_um: float = DEFAULT_Y_BOUND_UM,
    limits: CommandLimits | None = None,
    record_diagnostics: bool = True,
    warmup_steps: int = 1,
    disable_gc: bool = True,
    fused: bool = True,
    timing: bool = True,
) -> TrialResult:
    """Close the loop of ``controller`` around ``rig`` over the ``reference`` signal.

    Parameters
    ----------
    rig : Rig
        The :class:`~workbench.rigs.protocol.Rig` protocol: ``dt_s``, ``limits``,
        ``reset(seed) -> y_um``, ``step(u_V) -> y_um``, ``last_step``, ``describe()``.
    controller : Controller
        The :class:`~workbench.controllers.base.Controller` protocol: ``name``, ``preview``,
        ``reset()``, ``step(y_um, yd_preview_um, k)``, ``diagnostics``, ``describe()``.
    reference : Signal
        Reference y_d in µm (``t_s``, ``values``, ``name``); its sampling period must match
        ``rig.dt_s`` when the rig exposes one.
    seed : int or None, optional
        Passed to ``rig.reset`` (sensor noise); default 0.
    stop_on_saturation_s : float, optional
        Stop as "diverged" once the command has sat at a voltage limit (or the rig reported
        clipping) for this long without a break, s; default 0.5 s (1000 samples at 0.5 ms).
    y_bound_um : float, optional
        Stop as "diverged" when |y| exceeds this, µm; default 200 µm (twice the actuator's
        ≥ 83 µm range, Table 1.1).
    limits : CommandLimits, optional
        Command limits relative to the offset; default :func:`command_limits` of the rig.
    record_diagnostics : bool, optional
        Record ``controller.diagnostics`` as ``est_*`` columns (default True).
    warmup_steps : int, optional
        Controller steps run on the first measurement and reference window before the trial,
        followed by ``controller.reset()`` (default 1). They absorb one-off costs (numba
        compilation or cache loading, first allocations) that are not part of the per-step
        computation time the thesis reports; the rig is not touched. 0 disables.
    disable_gc : bool, optional
        Suspend Python's cyclic garbage collector during the loop (default True) so that its
        pauses do not land in ``compute_ns``; it is re-enabled afterwards.
    fused : bool, optional
        When both the rig and the controller expose a compiled step kernel (default True):
        run the whole loop in one compiled call (:mod:`workbench.fused_loop`), bitwise the
        step loop's trace. False, or a rig or controller without a kernel: the step loop.
    timing : bool, optional
        Measure ``compute_ns`` (default True). After a fused run this is a replay pass:
        ``controller.step`` is called again from ``reset`` on the recorded measurements and
        reference windows (the inputs it had in the loop) and timed per call; its commands
        must equal the fused trace's, else the trial is re-run by the step loop. False
        skips the pass (``compute_ns`` = :data:`~workbench.fused_loop.NOT_TIMED` after a
        fused run).

    Returns
    -------
    TrialResult
    """
    if not isinstance(rig, Rig):
        raise ValueError(
            "rig: does not implement the Rig protocol (dt_s, limits, reset, step, close, "
            "last_step, describe)"
        )
    if not isinstance(controller, Controller):
        raise ValueError(
            "controller: does not implement the Controller protocol (name, preview, reset, "
            "step, diagnostics, describe)"
        )
    try:
        t_ref = np.asarray(reference.t_s, dtype=np.float64)
        yd = np.asarray(reference.values, dtype=np.float64)
    except AttributeError:
        raise ValueError("reference: must be a Signal with t_s and values") from None
    if yd.ndim != 1 or yd.size < 1 or t_ref.shape != yd.shape:
        raise ValueError("reference: t_s and values must be 1-D arrays of the same length")
    if not np.all(np.isfinite(yd)):
        raise ValueError("reference: values must be finite")
    stop_on_saturation_s = check_positive(stop_on_saturation_s, "stop_on_saturation_s")
    y_bound_um = check_positive(y_bound_um, "y_bound_um")
    preview = check_int(controller.preview, "controller.preview", minimum=0)
    warmup_steps = check_int(warmup_steps, "warmup_steps", minimum=0)
    lim = limits if limits is not None else command_limits(rig)
    if not isinstance(lim, CommandLimits):
        raise ValueError("limits: must be a CommandLimits")

    n = yd.size
    dt = float(rig.dt_s)
    dt_ref = float(t_ref[1] - t_ref[0]) if n > 1 else dt
    if not math.isclose(dt, dt_ref, rel_tol=1e-6):
        raise ValueError(f"reference: sampling period {dt_ref} s does not match rig.dt_s = {dt} s")
    n_sat_max = max(1, int(round(stop_on_saturation_s / dt)))
    ref_name = str(getattr(reference, "label", "") or getattr(reference, "name", "reference"))
    ctrl_name = str(controller.name)

    yd_pad = np.concatenate([yd, np.full(preview, yd[-1])]) if preview else yd
    y_arr = np.empty(n)
    u_arr = np.empty(n)
    v_arr = np.empty(n)
    clip_arr = np.zeros(n, dtype=bool)
    cns_arr = np.empty(n, dtype=np.int64)
    diag: dict[str, np.ndarray] = {}

    u_lo, u_hi = lim.u_min_V, lim.u_max_V
    status, reason = "ok", ""
    perf = time.perf_counter_ns
    isfinite = math.isfinite
    ctrl_step = controller.step
    sat_run = 0
    done = 0
    y = math.nan
    t_wall0 = time.perf_counter()
    try:
        y = float(rig.reset(seed))
        controller.reset()
        if warmup_steps and math.isfinite(y):
            w0 = yd_pad[: preview + 1]
            for _ in range(warmup_steps):
                ctrl_step(y, w0, 0)
            controller.reset()
    except Exception as exc:  # noqa: BLE001 - recorded, the run must go on
        status, reason = "failed", f"reset or warm-up raised {type(exc).__name__}: {exc}"
        n = 0
    run = None
    if fused and status == "ok" and fused_kernels(rig, controller):
        run = run_fused(
            rig, controller, yd_pad, n, preview, y, (u_lo, u_hi), y_bound_um, n_sat_max, dt
        )
        if run is not None and timing:
            cns_arr = _replay_timing(controller, run, yd_pad, preview, warmup_steps, disable_gc)
        elif run is not None:
            cns_arr = np.full(n, NOT_TIMED, dtype=np.int64)
        if run is None or cns_arr is None:  # the step loop decides this trial
            return run_trial(
                rig,
                controller,
                reference,
                seed=seed,
                stop_on_saturation_s=stop_on_saturation_s,
                y_bound_um=y_bound_um,
                limits=limits,
                record_diagnostics=record_diagnostics,
                warmup_steps=warmup_steps,
                disable_gc=disable_gc,
                fused=False,
            )
        status, reason, done, y = run.status, run.reason, run.done, run.last_y_um
        y_arr, u_arr, v_arr, clip_arr = run.y_um, run.u_V, run.v_abs_V, run.clipped
        if record_diagnostics and done:
            diag = run.diagnostics
        n = 0  # the step loop below has nothing left to do
    gc_was_enabled = gc.isenabled()
    if disable_gc:
        gc.disable()
    rig_step = rig.step
    try:
        for k in range(n):
            if not isfinite(y):
                status, reason = "diverged", f"non-finite output y = {y} at k = {k}"
                break
            if abs(y) > y_bound_um:
                status, reason = "diverged", f"|y| = {abs(y):.4g} um > {y_bound_um} um at k = {k}"
                break
            window = yd_pad[k : k + preview + 1]
            try:
                t0 = perf()
                u = ctrl_step(y, window, k)
                t1 = perf()
                u = float(u)
            except Exception as exc:  # noqa: BLE001 - recorded, the run must go on
                status, reason = (
                    "failed",
                    f"controller raised {type(exc).__name__}: {exc} at k = {k}",
                )
                break
            if not isfinite(u):
                status, reason = "diverged", f"non-finite command u = {u} V at k = {k}"
                break
            at_limit = False
            if u >= u_hi:
                u, at_limit = u_hi, True
            elif u <= u_lo:
                u, at_limit = u_lo, True
            try:
                y_next = float(rig_step(u))
            except Exception as exc:  # noqa: BLE001 - recorded, the run must go on
                status, reason = "failed", f"rig raised {type(exc).__name__}: {exc} at k = {k}"
                break
            rec = rig.last_step
            v_abs, rig_clipped = float(rec.v_abs_V), bool(rec.clipped)
            y_arr[k] = y
            u_arr[k] = u
            v_arr[k] = v_abs
            clip_arr[k] = rig_clipped
            cns_arr[k] = t1 - t0
            if record_diagnostics:
                try:
                    items = controller.diagnostics.items()
                except Exception:  # noqa: BLE001 - diagnostics are optional
                    items = ()
                for key, val in items:
                    col = diag.get(key)
                    if col is None:
                        col = np.full(n, math.nan)
                        diag[key] = col
                    try:
                        col[k] = float(val)
                    except (TypeError, ValueError):
                        pass
            done = k + 1
            y = y_next
            sat_run = sat_run + 1 if (at_limit or rig_clipped) else 0
            if sat_run >= n_sat_max:
                status = "diverged"
                reason = (
                    f"command held at the voltage limits for {sat_run} samples "
                    f"({sat_run * dt:.3g} s) up to k = {k}"
                )
                break
    finally:
        if disable_gc and gc_was_enabled:
            gc.enable()
    wall_s = time.perf_counter() - t_wall0

    yd_used = yd[:done]
    y_used = y_arr[:done]
    data: dict[str, np.ndarray] = {
        "k": np.arange(done, dtype=np.int64),
        "t_s": t_ref[:done],
        "yd_um": yd_used,
        "y_um": y_used,
        "e_um": yd_used - y_used,
        "u_V": u_arr[:done],
        "v_abs_V": v_arr[:done],
        "clipped": clip_arr[:done],
        "compute_ns": cns_arr[:done],
    }
    units = dict(TRACE_UNITS)
    for key, col in diag.items():
        cname = _diag_column(key)
        if cname in data:
            continue
        data[cname] = col[:done]
        units[cname] = "controller diagnostic"
    trace = pd.DataFrame(data, copy=True)  # the one copy of the loop's arrays (views above)
    try:
        rig_info = rig.describe()
    except Exception as exc:  # noqa: BLE001
        rig_info = {"describe_error": f"{type(exc).__name__}: {exc}"}
    info = {
        "rig": rig_info,
        "seed": seed,
        "limits_V": (u_lo, u_hi),
        "dt_s": dt,
        "last_y_um": y,
        "stop_on_saturation_s": stop_on_saturation_s,
        "y_bound_um": y_bound_um,
    }
    trace.attrs.update(
        {
            "units": units,
            "controller": ctrl_name,
            "reference": ref_name,
            "status": status,
            "reason": reason,
            "dt_s": dt,
        }
    )
    return TrialResult(
        trace=trace,
        status=status,
        reason=reason,
        controller=ctrl_name,
        reference=ref_name,
        n_planned=int(yd.size),
        wall_s=wall_s,
        info=info,
    )
