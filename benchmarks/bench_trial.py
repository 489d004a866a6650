"""Speed of the closed loop: a 10 s trial on the simulated rig, and MRAC's per-step cost.

Targets (task brief):

* a 10 s trial (20 000 samples at 0.5 ms) of ``SimulatedBench`` + AMPC with N_p = 5 in at
  most 0.5 s wall time by the Python step loop (``run_trial(..., fused=False)``), and the
  same trial by the fused compiled loop (``fused=True, timing=False``; issue 15: ≤ 0.03 s),
  the traces compared bitwise; the default ``run_trial`` (fused loop + replay timing pass)
  is printed too;
* MRAC per-step compute time (``compute_ns`` around ``controller.step``) median ≤ 10 µs.

Run::

    python benchmarks/bench_trial.py [--repeats 7]

Prints medians over the repeats and the ratio measured / target (< 1 meets the target),
then where the fused trial's time goes: the rig kernel, the AMPC kernel, the fused loop's
driver and ``run_trial``'s own work, each part alone on the trial's inputs (interleaved
repeats, so a shared machine's load hits all parts alike), and the load average.
The first, untimed repeat absorbs numba compilation / cache loading.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
from numba import njit

from workbench.campaign import BuildContext, build_controller
from workbench.fused_loop import run_fused
from workbench.reference.catalogue import variant as catalogue_variant
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trials import DEFAULT_Y_BOUND_UM, command_limits, run_trial

TRIAL_TARGET_S = 0.5
FUSED_TARGET_S = 0.03
MRAC_STEP_TARGET_NS = 10_000.0


def _parts(variant: str, ref: str) -> tuple[SimulatedBench, object, object]:
    """The default simulated rig, the variant's controller and the 10 s reference."""
    rig = SimulatedBench.from_toml()
    v = catalogue_variant(variant)
    ctrl = build_controller(BuildContext(v, ref, command_limits(rig), options=dict(v.options)))
    return rig, ctrl, reference(ref, dt_s=rig.dt_s, duration_s=10.0)


def _trial(
    variant: str, ref: str, fused: bool = False, timing: bool = True
) -> tuple[float, float, np.ndarray, str, object]:
    rig, ctrl, sig = _parts(variant, ref)
    t0 = time.perf_counter()
    res = run_trial(rig, ctrl, sig, fused=fused, timing=timing)
    wall = time.perf_counter() - t0
    c = res.trace["compute_ns"].to_numpy()
    return wall, float(c.sum()) / 1e9, c, res.status, res.trace


@njit
def _controller_only(step, state, y, yd_pad, preview, diag, u_out):  # pragma: no cover
    """The controller side of the fused loop alone, on recorded measurements."""
    for k in range(y.shape[0]):
        u_out[k] = step(state, y[k], yd_pad[k : k + preview + 1], k, diag)


def _breakdown(repeats: int) -> None:
    """Where the fused AMPC trial's time goes, each part alone on the trial's own inputs.

    The rig kernel: the trial's commands through ``SimulatedBench.simulate`` (one compiled
    call, the same noise draws); the AMPC kernel: its compiled step in a compiled loop over
    the trial's measurements and reference windows; the fused loop: ``run_fused`` (both
    kernels and the driver); ``run_trial``: all of it with the checks and the trace frame.
    Both parts are checked bitwise against the trial; repeats interleave the four.
    """
    rig, ctrl, sig = _parts("ampc_np5", "yd1")
    res = run_trial(rig, ctrl, sig, fused=True, timing=False)
    tr = res.trace
    u, y = tr["u_V"].to_numpy(), tr["y_um"].to_numpy()
    n = u.shape[0]
    yd_pad = np.concatenate([sig.values, np.full(ctrl.preview, sig.values[-1])])
    lim = command_limits(rig)
    times: dict[str, list[float]] = {"rig": [], "ctrl": [], "fused": [], "trial": []}
    same = True
    for r in range(repeats + 1):  # the first round loads the compiled code
        rig.reset(0)
        t0 = time.perf_counter()
        y_sim, _ = rig.simulate(u)
        t_rig = time.perf_counter() - t0
        ck = ctrl.fused_kernel()
        ctrl.reset()
        u_ctrl = np.empty(n)
        diag = np.zeros(len(ck.diag_names))
        t0 = time.perf_counter()
        _controller_only(ck.step, ck.state, y, yd_pad, ctrl.preview, diag, u_ctrl)
        t_ctrl = time.perf_counter() - t0
        y0 = rig.reset(0)
        ctrl.reset()
        t0 = time.perf_counter()
        run_fused(rig, ctrl, yd_pad, n, ctrl.preview, y0, (lim.u_min_V, lim.u_max_V),
                  DEFAULT_Y_BOUND_UM, 1000, rig.dt_s)  # fmt: skip
        t_fused = time.perf_counter() - t0
        rig2, ctrl2, _ = _parts("ampc_np5", "yd1")
        t0 = time.perf_counter()
        run_trial(rig2, ctrl2, sig, fused=True, timing=False)
        t_trial = time.perf_counter() - t0
        same = same and y_sim[:-1].tobytes() == y[1:].tobytes()
        same = same and u_ctrl.tobytes() == u.tobytes()
        if r:
            for key, t in zip(times, (t_rig, t_ctrl, t_fused, t_trial), strict=True):
                times[key].append(t)
    med = {key: statistics.median(v) for key, v in times.items()}
    driver = med["fused"] - med["rig"] - med["ctrl"]
    glue = med["trial"] - med["fused"]
    print(f"  where the fused trial's time goes (wall medians, {repeats} interleaved repeats, "
          f"each part alone on the trial's inputs, bitwise: {same}):")  # fmt: skip
    for label, t in (
        ("rig kernel (SimulatedBench.simulate)", med["rig"]),
        ("AMPC kernel (compiled loop)", med["ctrl"]),
        ("driver (run_fused - both kernels)", driver),
        ("run_trial glue (run_trial - run_fused)", glue),
    ):
        print(f"    {label:40s} {t * 1e3:6.2f} ms  {100 * t / med['trial']:4.0f} %")
    print(f"    run_trial fused, untimed               {med['trial'] * 1e3:6.2f} ms  "
          f"target {FUSED_TARGET_S} s -> ratio {med['trial'] / FUSED_TARGET_S:.2f}")  # fmt: skip


def _bitwise(a, b) -> bool:
    cols = [c for c in a.columns if c != "compute_ns"]
    return list(a.columns) == list(b.columns) and all(
        a[c].to_numpy().tobytes() == b[c].to_numpy().tobytes() for c in cols
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()

    for fused in (False, True):  # warm-up: numba caches
        _trial("ampc_np5", "yd1", fused)
        _trial("mrac", "yd1", fused)

    walls, ctrl_s, fused_w, default_w = [], [], [], []
    same = True
    for _ in range(args.repeats):
        w, cs, _, status, tr_step = _trial("ampc_np5", "yd1")
        walls.append(w)
        ctrl_s.append(cs)
        wf, _, _, status_f, tr_fused = _trial("ampc_np5", "yd1", True, False)
        fused_w.append(wf)
        same = same and status_f == status and _bitwise(tr_step, tr_fused)
        default_w.append(_trial("ampc_np5", "yd1", True, True)[0])
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} (1, 5, 15 min)")
    med = statistics.median(walls)
    medf = statistics.median(fused_w)
    print(f"10 s trial, SimulatedBench + AMPC N_p=5 on yd1 ({args.repeats} repeats, {status}):")
    print(f"  step loop  wall median {med:.3f} s  (min {min(walls):.3f}, max {max(walls):.3f})")
    print(f"    of which controller.step {statistics.median(ctrl_s):.3f} s")
    print(f"    target {TRIAL_TARGET_S} s -> ratio {med / TRIAL_TARGET_S:.2f}")
    print(f"  fused loop wall median {medf:.4f} s  step/fused {med / medf:.1f}x  bitwise: {same}")
    print(f"    target {FUSED_TARGET_S} s -> ratio {medf / FUSED_TARGET_S:.2f}")
    print(f"  run_trial default (fused + replay timing) {statistics.median(default_w):.3f} s")

    _breakdown(args.repeats)

    meds, p99s, walls_m = [], [], []
    for _ in range(args.repeats):
        w, _, c, status, _ = _trial("mrac", "yd1")
        meds.append(float(np.median(c)))
        p99s.append(float(np.percentile(c, 99)))
        walls_m.append(w)
    mmed = statistics.median(meds)
    print(f"MRAC per-step compute_ns over a 10 s yd1 trial ({args.repeats} repeats, {status}):")
    print(f"  median {mmed:.0f} ns, p99 {statistics.median(p99s):.0f} ns")
    print(f"  target median {MRAC_STEP_TARGET_NS:.0f} ns -> ratio {mmed / MRAC_STEP_TARGET_NS:.3f}")
    print(f"  trial wall median {statistics.median(walls_m):.3f} s")


if __name__ == "__main__":
    main()
