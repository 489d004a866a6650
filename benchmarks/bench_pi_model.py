"""Speed of the PI model (Eq. 1.10): whole-sequence kernel and per-sample PIStepper.

Run:  python benchmarks/bench_pi_model.py [--repeats 7]

Targets (issue): 16-operator model over 1e6 samples in <= 0.2 s (JIT compile excluded), and
< 5 µs per PIStepper.step. Prints medians over repeats and the ratio measured / target
(< 1 meets the target). Not a test.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np

from workbench.hysteresis import PIModel, PIStepper, inverse_pi, pi_output
from workbench.signals import pi_identification_excitation

SEQ_TARGET_S = 0.2
STEP_TARGET_US = 5.0


def _input(n: int) -> np.ndarray:
    """The §2.2 excitation (1 kHz, decaying 1 Hz sine, 15 s), repeated to n samples."""
    return np.resize(pi_identification_excitation(dt_s=0.001, duration_s=15.0).values, n)


def _pure_python_step_us(model: PIModel, u: list[float]) -> float:
    """Reference: the same loop in plain Python (what PIStepper does not use)."""
    pairs = list(zip(model.thresholds.tolist(), model.weights.tolist(), strict=True))
    w = [0.0] * len(pairs)
    a = model.A
    t0 = time.perf_counter()
    for x in u:
        acc = a * x
        for i, (r, mu) in enumerate(pairs):
            wi = max(x - r, min(x + r, w[i]))
            w[i] = wi
            acc += mu * wi
    return (time.perf_counter() - t0) / len(u) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--steps", type=int, default=200_000)
    args = ap.parse_args()

    model = PIModel.table_2_1()
    inv = inverse_pi(model)
    u = _input(args.samples)
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}"
    )
    print(f"# model: Table 2.1, N = {model.n_operators} play operators")

    # whole sequence (compile first, excluded)
    pi_output(model, u[:10])
    pi_output(inv, u[:10])
    for label, m in (("forward PI", model), ("inverse PI", inv)):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            pi_output(m, u)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        print(
            f"pi_output ({label}), {args.samples:.0e} samples: median {med * 1e3:.1f} ms "
            f"(min {min(times) * 1e3:.1f} ms), {med / args.samples * 1e9:.1f} ns/sample; "
            f"target {SEQ_TARGET_S * 1e3:.0f} ms, ratio {med / SEQ_TARGET_S:.3f}"
        )

    # per-sample stepper
    us = u[: args.steps].tolist()
    stepper = PIStepper(model)
    stepper.step(0.0)
    per = []
    for _ in range(args.repeats):
        stepper.reset()
        step = stepper.step
        t0 = time.perf_counter()
        for x in us:
            step(x)
        per.append((time.perf_counter() - t0) / len(us) * 1e6)
    med = statistics.median(per)
    print(
        f"PIStepper.step, {args.steps} steps: median {med:.3f} us/step (min {min(per):.3f}); "
        f"target {STEP_TARGET_US:.0f} us, ratio {med / STEP_TARGET_US:.3f}"
    )
    py = statistics.median(_pure_python_step_us(model, us[:50_000]) for _ in range(3))
    print(f"(for comparison, the same loop in pure Python: {py:.3f} us/step)")
    assert math.isfinite(stepper.y)


if __name__ == "__main__":
    main()
