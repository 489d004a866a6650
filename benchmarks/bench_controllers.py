"""Per-sample compute time of the feedforward, PI, MPC and AMPC controllers (thesis §4.4),
and of the beyond-the-thesis ZPETC, repetitive and ILC-replay controllers (issue 13).

Each controller runs in closed loop on the Table 3.1 ARX plant (a2 = -0.01666, ERRATA 2), or
with ``--rig`` on the default simulated bench (``hw/pft1110-sim.toml``), and every call to
``controller.step`` is timed with :func:`time.perf_counter_ns` (the plant is outside the timed
region). Numba kernels are compiled (or loaded from cache) and warmed up before timing, and
the garbage collector is off in the timed loop (as in :func:`workbench.trials.run_trial`).
Prints median, p99, mean and max per controller, with the thesis's mean AMPC computation times
(§4.4: 0.3644 ms for N_p = 3 at 1 Hz, 0.3794 ms for N_p = 5) beside ours.

Targets (lead's brief): median <= 10 µs and p99 <= 50 µs for every controller.

Run::

    python benchmarks/bench_controllers.py            # 20000 steps of y_d1 per controller
    python benchmarks/bench_controllers.py --steps 60000 --reference yd3 --rig
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

from workbench.controllers.ampc import AMPC, AMPCParams
from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams
from workbench.controllers.mpc import MPC, MPCParams
from workbench.controllers.pi import PIController
from workbench.controllers.repetitive import for_reference
from workbench.controllers.zpetc import (
    ZPETCFeedbackParams,
    ZPETCFeedforward,
    ZPETCFeedforwardAMPC,
    ZPETCFeedforwardPI,
    ZPETCInverseLoopPI,
    ZPETCParams,
)
from workbench.ident.arx import ARXModel
from workbench.learning import LearnedFeedforward, LearnedFeedforwardParams
from workbench.reference.catalogue import thesis_compute_ms
from workbench.signals import reference

#: §4.4 mean computation times (catalogue, read from the shipped CSV), by the row label below.
THESIS_MS = {
    "ampc N_p=3": thesis_compute_ms()[("ampc_np3", "yd1")],
    "ampc N_p=5": thesis_compute_ms()[("ampc_np5", "yd1")],
}
TARGET_MEDIAN_NS = 10_000
TARGET_P99_NS = 50_000


def controllers():
    """(label, factory) for every controller variant benchmarked."""
    return [
        ("feedforward (computed)", lambda: FeedforwardInversePI()),
        ("feedforward (printed)", lambda: FeedforwardInversePI(FeedforwardParams(table="printed"))),
        ("pi_control", lambda: PIController()),
        ("mpc N_p=3 preview", lambda: MPC()),
        ("mpc N_p=3 hold", lambda: MPC(MPCParams(reference="hold"))),
        ("mpc N_p=5 preview", lambda: MPC(MPCParams(n_p=5))),
        ("ampc N_p=3", lambda: AMPC()),
        ("ampc N_p=5", lambda: AMPC(AMPCParams(n_p=5))),
        ("ampc N_p=3 hold", lambda: AMPC(AMPCParams(reference="hold"))),
        # beyond the thesis (issue 13): dynamics-inverting feedforward, repetitive, ILC replay
        ("zpetc_ff (T3.1 + Table 2.1)", lambda: ZPETCFeedforward(_zpetc_params())),
        ("zpetc_ff_pi", lambda: ZPETCFeedforwardPI(ZPETCFeedbackParams(_zpetc_params()))),
        (
            "zpetc_inv_pi",
            lambda: ZPETCInverseLoopPI(
                ZPETCFeedbackParams(_zpetc_params(), _inv_pi("max_integral"))
            ),
        ),
        ("zpetc_ff_ampc", lambda: ZPETCFeedforwardAMPC(ZPETCFeedbackParams(_zpetc_params()))),
        (
            "repetitive (yd1 period)",
            lambda: for_reference("yd1", _zpetc_params()),
        ),
        (
            "repetitive (yd1, inverse-loop base)",
            lambda: for_reference("yd1", _zpetc_params(), base_feedback=_inv_pi()),
        ),
        ("ilc_replay", lambda: LearnedFeedforward(LearnedFeedforwardParams(np.zeros(200_000)))),
    ]


def _inv_pi(rule: str = "gain_margin"):
    """The PI through the inverse on the Table 3.1 model: by default at a gain margin of 2
    (the repetitive variant's base), ``"max_integral"`` the zpetc_inv_pi variant's MIGO PI."""
    from workbench.controllers.base import CommandLimits
    from workbench.controllers.ff_feedback import inverse_loop_pi_params

    return inverse_loop_pi_params(rule, _zpetc_params().dynamics, {}, CommandLimits())


def _zpetc_params() -> ZPETCParams:
    """ZPETC of the Table 3.1 model (a2 = -0.01666) composed with Table 2.1's inverse."""
    from workbench.hysteresis.pi_model import PIModel

    return ZPETCParams(dynamics=ARXModel.table_3_1(a2_sign=-1), hysteresis=PIModel.table_2_1())


class ARXPlant:
    """Table 3.1 ARX plant as a minimal rig (reset/step)."""

    def __init__(self) -> None:
        m = ARXModel.table_3_1(a2_sign=-1)
        self.a1, self.a2 = m.a
        self.b1, self.b2 = m.b
        self.reset()

    def reset(self, seed=None) -> float:
        self.y1 = self.y2 = self.u1 = 0.0
        return 0.0

    def step(self, u: float) -> float:
        y = -self.a1 * self.y1 - self.a2 * self.y2 + self.b1 * u + self.b2 * self.u1
        self.y2, self.y1, self.u1 = self.y1, y, u
        return y


def time_controller(ctrl, plant, yd: np.ndarray) -> np.ndarray:
    """Closed loop over ``yd``; returns the per-step compute times in ns."""
    pad = np.concatenate([yd, np.full(ctrl.preview, yd[-1])])
    npv = ctrl.preview + 1
    # Warm-up: compile / load numba kernels, fill caches.
    ctrl.reset()
    y = plant.reset(0)
    for k in range(200):
        y = plant.step(ctrl.step(y, pad[k : k + npv], k))
    ctrl.reset()
    y = plant.reset(0)
    out = np.empty(yd.size, dtype=np.int64)
    perf = time.perf_counter_ns
    step = ctrl.step
    gc_was_enabled = gc.isenabled()
    gc.disable()  # as workbench.trials.run_trial does while timing
    try:
        for k in range(yd.size):
            window = pad[k : k + npv]
            t0 = perf()
            u = step(y, window, k)
            t1 = perf()
            out[k] = t1 - t0
            y = plant.step(u)
    finally:
        if gc_was_enabled:
            gc.enable()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--reference", default="yd1", choices=["yd1", "yd2", "yd3", "yd4"])
    ap.add_argument("--rig", action="store_true", help="use the default SimulatedBench")
    args = ap.parse_args()

    yd = reference(args.reference, duration_s=args.steps * 0.0005).values[: args.steps]
    if args.rig:
        from workbench.rigs.sim import SimulatedBench

        plant = SimulatedBench.from_toml()
        plant_name = "SimulatedBench (hw/pft1110-sim.toml)"
    else:
        plant = ARXPlant()
        plant_name = "Table 3.1 ARX (a2 = -0.01666)"

    # perf_counter_ns overhead (an empty timed region).
    perf = time.perf_counter_ns
    empty = np.empty(20000, dtype=np.int64)
    for i in range(empty.size):
        t0 = perf()
        t1 = perf()
        empty[i] = t1 - t0

    print(f"plant: {plant_name}; reference {args.reference}; {yd.size} timed steps each")
    print(f"timer overhead (empty region): median {np.median(empty):.0f} ns")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cpus {os.cpu_count()}, 1-min load average {load:.2f} (max spikes are preemption)")
    hdr = (
        f"{'controller':26s} {'median µs':>10s} {'p99 µs':>8s} {'mean µs':>8s} "
        f"{'max µs':>8s}  {'thesis mean':>11s}  {'ratio':>6s}  target"
    )
    print(hdr)
    print("-" * len(hdr))
    for label, make in controllers():
        ctrl = make()
        ns = time_controller(ctrl, plant, yd)
        med, p99 = np.median(ns), np.percentile(ns, 99)
        mean, mx = ns.mean(), ns.max()
        thesis = THESIS_MS.get(label)
        if thesis is not None:
            th_s = f"{thesis * 1000:8.1f} µs"
            ratio = f"{thesis * 1e6 / mean:5.0f}×"
        else:
            th_s, ratio = f"{'-':>11s}", f"{'-':>6s}"
        ok = "ok" if (med <= TARGET_MEDIAN_NS and p99 <= TARGET_P99_NS) else "MISS"
        print(
            f"{label:26s} {med / 1e3:10.2f} {p99 / 1e3:8.2f} {mean / 1e3:8.2f} {mx / 1e3:8.1f}  "
            f"{th_s}  {ratio}  {ok}"
        )
    print(
        "thesis: §4.4 mean AMPC computation time 0.3644 ms (N_p = 3, 1 Hz), 0.3794 ms (N_p = 5);"
        " ratio = thesis mean / our mean"
    )


if __name__ == "__main__":
    main()
