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
3. **A Monte-Carlo sweep estimate**: ``--mc N`` cases (default 1000) on the pool with
   2 workers, wall time from start to the last result, compilation included; target ≤ 60 s.
   With ``--mc-measure M < N`` only M cases run and the time is extrapolated linearly
   (printed as such).

The Monte-Carlo mix: every workbench variant with a compiled kernel
(:func:`workbench.campaign.variants.kernel_variants`) on every reference, in turn; each case's rig
is the default bench with the driver resistance (τ = R·C), hysteresis scale ``a0``, creep
gains and sensor noise drawn uniformly within ±20 % (noise 0.5-2 nm) from ``--seed``;
identification models are the printed tables (:func:`~workbench.campaign.variants.
stand_in_models`) and the lag identified once on the nominal rig (:func:`nominal_models`;
no per-case re-identification).

Run::

    python benchmarks/bench_sweep.py [--repeats 5] [--rate-cases 72] [--mc 1000]
        [--mc-measure 1000] [--duration 10]
"""

from __future__ import annotations

import argparse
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="trial length, s")
    ap.add_argument("--rate-cases", type=int, default=72, help="cases per throughput run")
    ap.add_argument("--mc", type=int, default=1000, help="Monte-Carlo cases to estimate")
    ap.add_argument("--mc-measure", type=int, default=None, help="cases to run (default --mc)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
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

    # 3. Monte-Carlo sweep on the pool, compilation included.
    n_run = args.mc if args.mc_measure is None else min(args.mc_measure, args.mc)
    mc = mc_cases(n_run, args.seed + 1, d)
    with LocalPoolExecutor(WORKERS) as ex:
        t0 = time.perf_counter()
        out = ex.map(_untimed, mc)
        wall = time.perf_counter() - t0
    ok = sum(1 for s, _ in out if s == "ok")
    est = wall * args.mc / n_run
    how = "measured" if n_run == args.mc else f"extrapolated from {n_run} cases"
    print(f"Monte-Carlo sweep, {args.mc} cases of {d:g} s on the pool ({WORKERS} workers):")
    print(
        f"  {est:.1f} s ({how}; {ok}/{n_run} ok)  target {MC_TARGET_S:.0f} s -> ratio "
        f"{est / MC_TARGET_S:.2f}"
    )


if __name__ == "__main__":
    main()
