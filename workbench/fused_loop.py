"""The fused closed loop: a whole trial in one compiled call (issue 15, item 1).

:func:`workbench.trials.run_trial` advances rig and controller one Python call each per
sample. When both sides expose a numba step kernel, :func:`run_fused` runs the same loop
(same order of operations, same stop rules) inside one ``@njit`` driver, so the trace is
bitwise equal to the step loop's (``tests/test_fused_loop.py`` checks every variant).

The two kernel interfaces, one method each (no switch on names):

- ``controller.fused_kernel() -> ControllerKernel``: ``step(state, y_um, window, k, diag) ->
  u_V`` (an ``@njit`` function), ``state`` (a tuple of arrays and scalars it updates in
  place, the controller's state right after ``reset()``) and ``diag_names`` (the keys of
  ``controller.diagnostics``, in order; ``step`` writes their values into ``diag``).
- ``rig.fused_kernel(n) -> RigKernel``: ``step(state, u_V, k) -> (y_um, v_abs_V, clipped)``
  and ``state``, for the next ``n`` samples after ``reset()`` (the simulated bench takes its
  ``n`` noise draws at once: the same values the per-step form draws one by one).

What the fused loop does not do, by design:

- **No per-step timing.** ``compute_ns`` (§4.4) is measured around ``controller.step`` in
  Python: :func:`workbench.trials.run_trial` follows a fused run with a replay pass that
  calls ``controller.step`` from ``reset`` on the recorded measurements and reference
  windows (the inputs it had in the loop), times each call, and checks that its commands
  equal the fused trace's. So ``compute_times`` keeps its meaning, per case and per step;
  without the pass (``timing=False``, sweeps and benchmarks) a fused trace's ``compute_ns``
  is :data:`NOT_TIMED` (−1).
- **No exceptions inside the kernel.** When the controller's kernel returns a non-finite
  command (where its Python ``step`` would raise or the step loop would stop), the fused run
  is discarded and the trial is re-run by the step loop from ``reset``, so the status and
  the reason are the step loop's own.

Compilation: the step kernels are cached on disk (``cache=True``); the driver takes them as
first-class function arguments, which numba compiles once per (controller kernel, rig
kernel) pair and process and cannot cache on disk (about 1 s each, measured by
``benchmarks/bench_sweep.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = ["NOT_TIMED", "ControllerKernel", "RigKernel", "fused_kernels", "run_fused"]

#: ``compute_ns`` of a step that the fused loop ran (it times no step).
NOT_TIMED = -1

# Stop codes of the driver.
_OK, _Y_NONFINITE, _Y_BOUND, _U_NONFINITE, _SATURATED = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class ControllerKernel:
    """A controller's compiled step: ``step(state, y_um, window, k, diag) -> u_V``."""

    step: Any
    state: tuple
    diag_names: tuple[str, ...]


@dataclass(frozen=True)
class RigKernel:
    """A rig's compiled step: ``step(state, u_V, k) -> (y_um, v_abs_V, clipped)``."""

    step: Any
    state: tuple


def fused_kernels(rig: Any, controller: Any) -> bool:
    """True when both ``rig`` and ``controller`` expose a ``fused_kernel`` method."""
    return callable(getattr(rig, "fused_kernel", None)) and callable(
        getattr(controller, "fused_kernel", None)
    )


@njit
def _drive(
    cstep, cstate, rstep, rstate, yd_pad, n, preview, y0, u_lo, u_hi, y_bound, n_sat_max, diag, out
):  # pragma: no cover - compiled
    """The loop of :func:`workbench.trials.run_trial`, compiled; fills ``out`` arrays."""
    y_arr, u_arr, v_arr, clip_arr, diag_mat = out
    y = y0
    sat_run = 0
    done = 0
    code = _OK
    for k in range(n):
        if not math.isfinite(y):
            code = _Y_NONFINITE
            break
        if abs(y) > y_bound:
            code = _Y_BOUND
            break
        window = yd_pad[k : k + preview + 1]
        u = cstep(cstate, y, window, k, diag)
        if not math.isfinite(u):
            code = _U_NONFINITE
            break
        at_limit = False
        if u >= u_hi:
            u = u_hi
            at_limit = True
        elif u <= u_lo:
            u = u_lo
            at_limit = True
        y_next, v_abs, rig_clipped = rstep(rstate, u, k)
        y_arr[k] = y
        u_arr[k] = u
        v_arr[k] = v_abs
        clip_arr[k] = rig_clipped
        for j in range(diag.shape[0]):
            diag_mat[k, j] = diag[j]
        done = k + 1
        y = y_next
        if at_limit or rig_clipped:
            sat_run += 1
        else:
            sat_run = 0
        if sat_run >= n_sat_max:
            code = _SATURATED
            break
    return done, code, y, sat_run


@dataclass(frozen=True)
class FusedRun:
    """Raw outcome of :func:`run_fused`: arrays of the completed steps and the stop."""

    done: int
    limits: tuple[float, float]
    status: str
    reason: str
    last_y_um: float
    y_um: np.ndarray
    u_V: np.ndarray
    v_abs_V: np.ndarray
    clipped: np.ndarray
    diagnostics: dict[str, np.ndarray]


def run_fused(
    rig: Any,
    controller: Any,
    yd_pad: np.ndarray,
    n: int,
    preview: int,
    y0: float,
    limits: tuple[float, float],
    y_bound_um: float,
    n_sat_max: int,
    dt_s: float,
) -> FusedRun | None:
    """Run ``n`` steps of the closed loop in one compiled call, after ``rig.reset`` and
    ``controller.reset`` (``y0`` is the first measurement).

    Returns ``None`` when the controller's kernel gave a non-finite command: the caller then
    runs the step loop, whose status and reason for that case are authoritative.
    """
    ck = controller.fused_kernel()
    rk = rig.fused_kernel(n)
    diag = np.zeros(len(ck.diag_names))
    y_arr = np.empty(n)
    u_arr = np.empty(n)
    v_arr = np.empty(n)
    clip_arr = np.zeros(n, dtype=np.bool_)
    diag_mat = np.full((n, diag.shape[0]), math.nan)
    u_lo, u_hi = float(limits[0]), float(limits[1])
    done, code, y, sat_run = _drive(
        ck.step,
        ck.state,
        rk.step,
        rk.state,
        np.ascontiguousarray(yd_pad, dtype=np.float64),
        int(n),
        int(preview),
        float(y0),
        u_lo,
        u_hi,
        float(y_bound_um),
        int(n_sat_max),
        diag,
        (y_arr, u_arr, v_arr, clip_arr, diag_mat),
    )
    if code == _U_NONFINITE:
        return None
    status, reason = "ok", ""
    if code == _Y_NONFINITE:
        status, reason = "diverged", f"non-finite output y = {y} at k = {done}"
    elif code == _Y_BOUND:
        status, reason = "diverged", f"|y| = {abs(y):.4g} um > {y_bound_um} um at k = {done}"
    elif code == _SATURATED:
        status = "diverged"
        reason = (
            f"command held at the voltage limits for {sat_run} samples "
            f"({sat_run * dt_s:.3g} s) up to k = {done - 1}"
        )
    return FusedRun(
        done=int(done),
        limits=(u_lo, u_hi),
        status=status,
        reason=reason,
        last_y_um=float(y),
        y_um=y_arr,
        u_V=u_arr,
        v_abs_V=v_arr,
        clipped=clip_arr,
        diagnostics={name: diag_mat[:, j] for j, name in enumerate(ck.diag_names)},
    )
