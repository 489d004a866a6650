"""Trials per second per core: step loop, fused loop, process pool and Dask, in one run.

Issue 15, items 1 and 6. Prints, as medians and ratios:

1. **A 10 s trial** (20 000 samples at 0.5 ms) with the simulated bench and AMPC N_p = 5 on
   y_d1: the step loop (``run_trial(..., fused=False)``) against the fused compiled loop
   (``fused=True, timing=False``), the traces compared bitwise (all columns but
   ``compute_ns``); target ≤ 0.03 s for the fused loop.
2. **Trials per second per core** of one Monte-Carlo mix (below): serial step loop, serial
   fused loop, the workbench's process pool (``LocalPoolExecutor``, 2 workers) and Dask (a
   real ``LocalCluster`` with 2 single-threaded workers), all running
   :func:`workbench.campaign.run_case` with ``timing=False``; per core = trials/s divided by
   the workers used (1 for the serial loops). The parallel runs are timed after one warm-up
   map over the same executor, so numba's per-process compilation of the fused driver
   (about 1 s per controller kind and process, not cacheable on disk) is reported apart.
3. **A real Monte-Carlo sweep** through the code path of ``wb sweep --from
   pipelines/sweeps/monte_carlo.toml`` (:func:`workbench.pipeline.monte_carlo.
   run_monte_carlo`): its cases raised to at least ``--mc`` trials (default 1000: 42 cases ×
   6 controllers × 4 references = 1008), on a fresh pool with 2 workers (or ``--mc-executor
   dask``: a LocalCluster with 2 workers), into a fresh directory (no case from a cache), the
   nominal models' stages brought up to date first in the main store (``data/thesis``) and
   timed apart. Wall time from the call to the written Parquet (pool start-up, imports and
   numba's cache loads in the workers included); target ≤ 60 s. Also the trials' CPU time
   per trial (the sum over the workers), a figure that does not depend on the machine's load,
   and the load average before and after (``os.getloadavg``). ``--mc-measure M`` runs only
   M trials and extrapolates linearly (printed as such).

The Monte-Carlo mix of part 2: every workbench variant with a compiled kernel
(:func:`workbench.campaign.variants.kernel_variants`) on every reference, in turn; each case's rig
is the default bench with the driver resistance (τ = R·C), hysteresis scale ``a0``, creep
gains and sensor noise drawn uniformly within ±20 % (noise 0.5-2 nm) from ``--seed``;
identification models are the printed tables (:func:`~workbench.campaign.variants.
stand_in_models`) and the lag identified once on the nominal rig (:func:`nominal_models`;
no per-case re-identification).

Run::

    python benchmarks/bench_sweep.py [--repeats 5] [--rate-cases 72] [--mc 1000]
        [--mc-measure M] [--mc-executor local|dask] [--duration 10] [--skip-rates]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from pathlib import Path

import numpy as np

from workbench.campaign import BuildContext, CampaignCase, build_controller, run_case
from workbench.campaign.variants import kernel_variants, stand_in_models
from workbench.pipeline.executors import DaskExecutor, LocalPoolExecutor
from workbench.reference.catalogue import REFERENCES, VARIANTS
from workbench.rigs.loader import load_rig_spec
from workbench.rigs.sim import DEFAULT_RIG_FILE, SimulatedBench
from workbench.signals import reference
from workbench.trials import command_limits, run_trial

ROOT = Path(__file__).resolve().parents[1]
FUSED_TRIAL_TARGET_S = 0.03
MC_TARGET_S = 60.0
WORKERS = 2
#: The variants with a compiled kernel.
KERNEL_VARIANTS = kernel_variants()


def nominal_models() -> dict:
    """The printed-table stand-ins, with the lag identified on the nominal default rig (the
    feedback gains of the ZPETC and feedforward + PI variants are set from it; Table 3.1's
    slow pole would give them gains for another plant)."""
    from workbench.learning import identify_lag

    return stand_in_models() | {"lag_model": identify_lag(SimulatedBench.from_toml())}


def _one_trial(fused: bool, duration_s: float):
    rig = SimulatedBench.from_toml()
    v = VARIANTS["ampc_np5"]
    ctrl = build_controller(BuildContext(v, "yd1", command_limits(rig), options=dict(v.options)))
    sig = reference("yd1", dt_s=rig.dt_s, duration_s=duration_s)
    gc.collect()  # the previous trial's garbage is not charged to this one (as timeit does)
    t0 = time.perf_counter()
    res = run_trial(rig, ctrl, sig, fused=fused, timing=not fused)
    return time.perf_counter() - t0, res


def _bitwise(a, b) -> bool:
    cols = [c for c in a.columns if c != "compute_ns"]
    return list(a.columns) == list(b.columns) and all(
        a[c].to_numpy().tobytes() == b[c].to_numpy().tobytes() for c in cols
    )


def mc_cases(n: int, seed: int, duration_s: float) -> list[CampaignCase]:
    """``n`` Monte-Carlo cases (module docstring): variant and reference in turn, rig drawn."""
    base = load_rig_spec(DEFAULT_RIG_FILE, root=ROOT).params
    rng = np.random.default_rng(seed)
    models = nominal_models()
    combos = [(v, r) for v in KERNEL_VARIANTS for r in REFERENCES]
    cases = []
    for i in range(n):
        key, ref = combos[i % len(combos)]
        f = rng.uniform(0.8, 1.2, size=3)
        overrides = {
            "driver_R_ohm": base.driver_R_ohm * f[0],
            "a0_um_per_V": base.a0_um_per_V * f[1],
            "creep_gains": [g * f[2] for g in base.creep_gains],
            "sensor_noise_um": float(rng.uniform(0.0005, 0.002)),
        }
        v = VARIANTS[key]
        cases.append(
            CampaignCase(
                key,
                ref,
                duration_s=duration_s,
                seed=i,
                rig=load_rig_spec(DEFAULT_RIG_FILE, overrides, root=ROOT),
                models={m: models[m] for m in v.needs if m in models},
                label=f"mc{i}",
            )
        )
    return cases


def _untimed(case: CampaignCase):
    """Worker: one case, fused where it applies, no timing pass; returns (status, n)."""
    _, row = run_case(case, timing=False)
    return row["status"], row["n_steps"]


def _step_loop(case: CampaignCase):
    """Worker: one case by the Python step loop (for the serial step-loop rate)."""
    rig = case.rig.build()
    v = case.variant
    ctx = BuildContext(v, case.reference, command_limits(rig), case.models, dict(v.options))
    sig = reference(case.reference, dt_s=case.dt_s, duration_s=case.duration_s)
    res = run_trial(rig, build_controller(ctx), sig, seed=case.seed, fused=False)
    return res.status, res.n_steps


def _rate(fn, cases, executor=None) -> float:
    t0 = time.perf_counter()
    if executor is None:
        out = [fn(c) for c in cases]
    else:
        out = executor.map(fn, cases)
    wall = time.perf_counter() - t0
    assert len(out) == len(cases)
    return len(cases) / wall


def trial_and_rates(args) -> None:
    """Parts 1 and 2 (module docstring)."""
    d = args.duration
    # 1. One trial, step loop against fused loop.
    _one_trial(True, d)
    _one_trial(False, d)
    steps, fuseds = [], []
    same = True
    for _ in range(args.repeats):
        ws, rs = _one_trial(False, d)
        wf, rf = _one_trial(True, d)
        steps.append(ws)
        fuseds.append(wf)
        same = same and _bitwise(rs.trace, rf.trace) and rs.status == rf.status
    ms, mf = statistics.median(steps), statistics.median(fuseds)
    print(f"{d:g} s trial, SimulatedBench + AMPC N_p=5 on yd1, median of {args.repeats}:")
    print(f"  step loop  {ms:.4f} s")
    print(f"  fused loop {mf:.4f} s   step/fused = {ms / mf:.1f}x   bitwise equal: {same}")
    print(f"  target {FUSED_TRIAL_TARGET_S} s -> ratio {mf / FUSED_TRIAL_TARGET_S:.2f}")

    # 2. Throughput per core.
    cases = mc_cases(args.rate_cases, args.seed, d)
    rates: dict[str, float] = {}
    small = cases[: max(len(KERNEL_VARIANTS), args.rate_cases // 4)]
    rates["step loop (serial)"] = _rate(_step_loop, small)
    [_untimed(c) for c in cases[: len(KERNEL_VARIANTS) * len(REFERENCES)]]  # compile
    rates["fused loop (serial)"] = _rate(_untimed, cases)
    compile_s = {}
    for name, ex in (
        ("process pool", LocalPoolExecutor(WORKERS)),
        ("dask LocalCluster", DaskExecutor(None, WORKERS)),
    ):
        with ex:
            t0 = time.perf_counter()
            ex.map(_untimed, cases)  # warm-up: start workers, compile per worker
            compile_s[name] = time.perf_counter() - t0
            rates[f"{name} ({WORKERS} workers)"] = _rate(_untimed, cases, ex) / WORKERS
    base = rates["step loop (serial)"]
    print(f"trials per second per core ({d:g} s trials, Monte-Carlo mix of {len(cases)} cases):")
    for name, r in rates.items():
        print(f"  {name:32s} {r:8.2f} /s/core   x{r / base:5.1f} vs step loop")
    for name, s in compile_s.items():
        print(f"  {name}: first map (start-up + compilation) {s:.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="trial length, s")
    ap.add_argument("--rate-cases", type=int, default=72, help="cases per throughput run")
    ap.add_argument("--mc", type=int, default=1000, help="Monte-Carlo trials (at least)")
    ap.add_argument("--mc-measure", type=int, default=None, help="trials to run (default --mc)")
    ap.add_argument("--mc-executor", choices=("local", "dask"), default="local")
    ap.add_argument("--skip-rates", action="store_true", help="only part 3")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not args.skip_rates:
        trial_and_rates(args)

    # 3. A real Monte-Carlo sweep through wb sweep's code path.
    mc_sweep(args.mc, args.mc_measure, args.mc_executor)


def mc_sweep(n_trials: int, n_measure: int | None, executor: str) -> None:
    """Part 3 (module docstring)."""
    import dataclasses
    import math
    import os
    import shutil
    import tempfile

    from workbench.pipeline import Reporter, Runner
    from workbench.pipeline.monte_carlo import pipeline_of, run_monte_carlo
    from workbench.pipeline.sweep import parse_sweep

    decl = parse_sweep(ROOT / "pipelines" / "sweeps" / "monte_carlo.toml")
    mc = decl.monte_carlo
    per_case = len(mc.controllers) * len(mc.references)
    want = n_trials if n_measure is None else min(n_measure, n_trials)
    decl.monte_carlo = dataclasses.replace(mc, cases=math.ceil(want / per_case))
    p = pipeline_of(decl)
    t0 = time.perf_counter()
    Runner(p, reporter=Reporter(quiet=True)).run(["identify"])
    models_s = time.perf_counter() - t0
    out = Path(tempfile.mkdtemp(prefix="bench_mc_"))
    ex = LocalPoolExecutor(WORKERS) if executor == "local" else DaskExecutor(None, WORKERS)
    load0 = os.getloadavg()
    try:
        with ex:
            t0 = time.perf_counter()
            res = run_monte_carlo(decl, ex, Reporter(quiet=True), out_dir=out)
            wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    load1 = os.getloadavg()
    ok = int((res.table["status"] == "ok").sum())
    measured = res.trials_run >= n_trials
    est = wall if measured else wall * n_trials / res.trials_run
    how = "measured" if measured else f"extrapolated to {n_trials} from {res.trials_run}"
    print(
        f"Monte-Carlo sweep (wb sweep --from pipelines/sweeps/monte_carlo.toml), "
        f"{decl.monte_carlo.cases} cases x {per_case} = {res.trials_run} trials of "
        f"{_duration(p):g} s on {ex.describe()}:"
    )
    print(f"  nominal models' stages (main store, before the clock): {models_s:.1f} s")
    print(
        f"  wall {est:.1f} s ({how}; {ok}/{len(res.table)} trials ok)  "
        f"target {MC_TARGET_S:.0f} s -> ratio {est / MC_TARGET_S:.2f}"
    )
    print(
        f"  trials' CPU time {res.cpu_s:.1f} s = {res.cpu_s / res.trials_run * 1e3:.1f} ms per "
        f"trial (sum over the workers; CPU-bound ideal on {WORKERS} idle cores: "
        f"{res.cpu_s / WORKERS:.1f} s + start-up)"
    )
    print(f"  load average (1, 5, 15 min) before {_load(load0)}, after {_load(load1)}")


def _duration(p) -> float:
    return float(
        next(s for s in p.stages.values() if s.fn_ref.endswith(":trials")).params["duration_s"]
    )


def _load(avg: tuple[float, float, float]) -> str:
    return ", ".join(f"{x:.2f}" for x in avg)


if __name__ == "__main__":
    main()
