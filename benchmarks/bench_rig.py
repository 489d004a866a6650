"""Rig speed: simulator throughput and the network rig's timing at 2 kHz on loopback.

Run:  python benchmarks/bench_rig.py [--repeats 5] [--net-steps 4000]

Prints
- the simulated bench's whole-sequence rate (steps/s, median over repeats) and its ratio to
  the 200,000 steps/s target, plus the per-step (Python call per sample) rate for reference;
- for the network rig (`wb rig serve` in a subprocess, UDP and TCP, dt = 0.5 ms = 2 kHz):
  median / p99 / max client round-trip time and the deadline-miss rate (periods in which the
  next command had not arrived by the tick, hw/README.md "Pacing").
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

from workbench.rigs.net import NetworkRig
from workbench.rigs.sim import SimulatedBench

TARGET_STEPS_PER_S = 200_000


def bench_sim(repeats: int, n: int = 200_000) -> None:
    bench = SimulatedBench()
    u = 20 * np.sin(2 * np.pi * np.arange(n) * bench.dt_s) + 1.1
    bench.reset(0)
    bench.simulate(u[:1000])  # load the compiled kernel
    rates = []
    for r in range(repeats):
        bench.reset(r)
        t0 = time.perf_counter()
        bench.simulate(u)
        rates.append(n / (time.perf_counter() - t0))
    med = statistics.median(rates)
    print(
        f"simulator whole-sequence: median {med:,.0f} steps/s over {repeats} x {n:,} steps "
        f"(n_sub = {bench.params.n_sub}); ratio to target {TARGET_STEPS_PER_S:,}: "
        f"{med / TARGET_STEPS_PER_S:.2f}"
    )
    m = 20_000
    bench.reset(0)
    t0 = time.perf_counter()
    for x in u[:m]:
        bench.step(x)
    print(f"simulator per-step (Python loop): {m / (time.perf_counter() - t0):,.0f} steps/s")


def bench_net(transport: str, steps: int) -> None:
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", "rig", "serve"]
    cmd += ["--port", "0", "--transport", transport, "--duration", "120", "--idle-exit", "20"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        port = int(line.split("127.0.0.1:")[1].split()[0])
        rig = NetworkRig("127.0.0.1", port, transport)
        rig.reset(0)
        for _ in range(200):  # warm-up
            rig.step(0.0)
        rig.reset(0)
        u = 10 * np.sin(2 * np.pi * np.arange(steps) * rig.dt_s)
        t0 = time.perf_counter()
        for x in u:
            rig.step(float(x))
        wall = time.perf_counter() - t0
        rtt_us = np.array(rig.rtt_ns) / 1e3
        ticks = np.array(rig.ticks)
        missed = int((ticks - 1).sum())
        stats = rig.server_stats()
        rig.close()
        print(
            f"network rig {transport} @ {1 / rig.dt_s:.0f} Hz, {steps} steps: "
            f"rate {steps / wall:,.0f} steps/s; RTT median {np.median(rtt_us):.0f} us, "
            f"p99 {np.percentile(rtt_us, 99):.0f} us, max {rtt_us.max():.0f} us; "
            f"deadline misses {missed}/{int(ticks.sum())} periods = "
            f"{100 * missed / ticks.sum():.2f} % (late packets {stats['late_packets']}, "
            f"lost {stats['lost_packets']})"
        )
    finally:
        proc.terminate()
        proc.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--net-steps", type=int, default=4000)
    args = ap.parse_args()
    bench_sim(args.repeats)
    for tr in ("udp", "tcp"):
        bench_net(tr, args.net_steps)


if __name__ == "__main__":
    main()
