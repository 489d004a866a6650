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

Prints medians over the repeats and the ratio measured / target (< 1 meets the target).
The first, untimed repeat absorbs numba compilation / cache loading.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from workbench.campaign import BuildContext, build_controller
from workbench.reference.catalogue import variant as catalogue_variant
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trials import command_limits, run_trial

TRIAL_TARGET_S = 0.5
FUSED_TARGET_S = 0.03
MRAC_STEP_TARGET_NS = 10_000.0


def _trial(
    variant: str, ref: str, fused: bool = False, timing: bool = True
) -> tuple[float, float, np.ndarray, str, object]:
    rig = SimulatedBench.from_toml()
    v = catalogue_variant(variant)
    ctrl = build_controller(BuildContext(v, ref, command_limits(rig), options=dict(v.options)))
    sig = reference(ref, dt_s=rig.dt_s, duration_s=10.0)
    t0 = time.perf_counter()
    res = run_trial(rig, ctrl, sig, fused=fused, timing=timing)
    wall = time.perf_counter() - t0
    c = res.trace["compute_ns"].to_numpy()
    return wall, float(c.sum()) / 1e9, c, res.status, res.trace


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
    med = statistics.median(walls)
    medf = statistics.median(fused_w)
    print(f"10 s trial, SimulatedBench + AMPC N_p=5 on yd1 ({args.repeats} repeats, {status}):")
    print(f"  step loop  wall median {med:.3f} s  (min {min(walls):.3f}, max {max(walls):.3f})")
    print(f"    of which controller.step {statistics.median(ctrl_s):.3f} s")
    print(f"    target {TRIAL_TARGET_S} s -> ratio {med / TRIAL_TARGET_S:.2f}")
    print(f"  fused loop wall median {medf:.4f} s  step/fused {med / medf:.1f}x  bitwise: {same}")
    print(f"    target {FUSED_TARGET_S} s -> ratio {medf / FUSED_TARGET_S:.2f}")
    print(f"  run_trial default (fused + replay timing) {statistics.median(default_w):.3f} s")

    # Where the fused trial's time goes, in CPU time of this process (less sensitive than wall
    # time to the other jobs on a shared machine): the PI's kernel is a few operations, so its
    # fused trial is the rig kernel's floor; AMPC minus that is the AMPC kernel.
    cpu = {}
    for key in ("pi", "ampc_np5"):
        runs = []
        for _ in range(args.repeats):
            c0 = time.process_time()
            _trial(key, "yd1", True, False)
            runs.append(time.process_time() - c0)
        cpu[key] = statistics.median(runs)
    print("  fused trial CPU time (process_time, rig and controller built inside), median:")
    print(f"    PI (rig kernel floor) {cpu['pi']:.4f} s, AMPC N_p=5 {cpu['ampc_np5']:.4f} s")
    print(f"    AMPC kernel ~ {cpu['ampc_np5'] - cpu['pi']:.4f} s; rig floor / target "
          f"{cpu['pi'] / FUSED_TARGET_S:.2f}")  # fmt: skip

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
