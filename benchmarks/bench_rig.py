"""Rig speed: simulator throughput and the network rig's timing at 2 kHz on loopback.

Run:  python benchmarks/bench_rig.py [--repeats 5] [--net-steps 4000] [--net-repeats 3]
      [--c-server hw/bench-server/build/bench-server] [--net-only]

Prints
- the simulated bench's whole-sequence rate (steps/s, median over repeats) and its ratio to
  the 200,000 steps/s target, plus the per-step (Python call per sample) rate for reference;
- for the network rig (`wb rig serve` in a subprocess, UDP and TCP, dt = 0.5 ms = 2 kHz):
  median / p99 / max client round-trip time and the deadline-miss rate (periods in which the
  next command had not arrived by the tick, hw/README.md "Pacing");
- UDP again while another process floods the server's port with junk at
  ``--flood-rate`` datagrams/s (default 10,000; half random bytes, half well-formed requests
  with wrong tokens): the server's foreign/malformed counters against the number of
  datagrams sent, and the median over ``--net-repeats`` interleaved runs of the owner's
  deadline-miss rate quiet and flooded, with their ratio (target <= 5 % under the flood);
- with ``--c-server PATH``, the same UDP runs against the C reference server.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import textwrap
import time

import numpy as np

from workbench.rigs.net import NetworkRig
from workbench.rigs.sim import SimulatedBench

TARGET_STEPS_PER_S = 200_000
FLOOD_TARGET_MISS_PERCENT = 5.0

#: The flooder: a separate process sending junk at a paced rate until killed; prints its count.
FLOODER = textwrap.dedent(
    """
    import signal, socket, sys, time
    import numpy as np
    from workbench.rigs import net
    port, rate = int(sys.argv[1]), float(sys.argv[2])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    sent, stop = 0, False
    def _stop(*_):
        global stop
        stop = True
    signal.signal(signal.SIGTERM, _stop)
    t0 = time.perf_counter()
    while not stop:
        due = int((time.perf_counter() - t0) * rate)
        while sent < due:
            if sent % 2:
                data = b"J" + rng.bytes(int(rng.integers(0, 64)))
            else:
                tok = int(rng.integers(1, 2**63))
                data = net.pack(net.STEP, sent, net.STEP_REQ.pack(110.0), tok)
            s.sendto(data, ("127.0.0.1", port))
            sent += 1
        time.sleep(0.0005)
    print(sent, flush=True)
    """
)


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


def server_cmd(server: str, transport: str) -> list[str]:
    """`wb rig serve`, or the C reference server (``--c-server PATH``, built with make)."""
    if server == "python":
        cmd = [sys.executable, "-c", "from workbench.cli import main; main()", "rig", "serve"]
        cmd += ["--idle-exit", "20"]
    else:
        cmd = [server]
    return cmd + ["--port", "0", "--transport", transport, "--duration", "120"]


def bench_net(transport: str, steps: int, flood_rate: float = 0.0, server: str = "python"):
    cmd = server_cmd(server, transport)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    flooder = None
    try:
        line = proc.stdout.readline()
        port = int(line.split("127.0.0.1:")[1].split()[0])
        rig = NetworkRig("127.0.0.1", port, transport)
        rig.reset(0)
        for _ in range(200):  # warm-up
            rig.step(0.0)
        if flood_rate:
            flooder = subprocess.Popen(
                [sys.executable, "-c", FLOODER, str(port), str(flood_rate)],
                stdout=subprocess.PIPE,
                text=True,
            )
            time.sleep(0.5)  # the flood is running before the trial starts
        rig.reset(0)
        u = 10 * np.sin(2 * np.pi * np.arange(steps) * rig.dt_s)
        t0 = time.perf_counter()
        for x in u:
            rig.step(float(x))
        wall = time.perf_counter() - t0
        stats = rig.server_stats()
        sent = None
        if flooder is not None:
            flooder.terminate()
            sent = int(flooder.communicate(timeout=10)[0].split()[-1])
            flooder = None
            time.sleep(0.2)
            after = rig.server_stats()
        rtt_us = np.array(rig.rtt_ns) / 1e3
        ticks = np.array(rig.ticks)
        missed = int((ticks - 1).sum())
        rig.close()
        label = f"network rig {transport}" + (" (C server)" if server != "python" else "")
        label += f" + flood {flood_rate:,.0f}/s" if flood_rate else ""
        pct = 100 * missed / ticks.sum()
        print(
            f"{label} @ {1 / rig.dt_s:.0f} Hz, {steps} steps: "
            f"rate {steps / wall:,.0f} steps/s; RTT median {np.median(rtt_us):.0f} us, "
            f"p99 {np.percentile(rtt_us, 99):.0f} us, max {rtt_us.max():.0f} us; "
            f"deadline misses {missed}/{int(ticks.sum())} periods = {pct:.2f} % "
            f"(late packets {stats['late_packets']}, restarts {stats['restarts']}, "
            f"watchdog trips {stats['watchdog_trips']}, lost {stats['lost_packets']})"
        )
        if sent is not None:
            dropped = after["foreign_packets"] + after["malformed_packets"]
            print(
                f"  flood: {sent} datagrams sent, server dropped {dropped} "
                f"(foreign {after['foreign_packets']}, malformed {after['malformed_packets']}; "
                f"the rest were lost by the kernel or sent before the last RESET)"
            )
        return pct
    finally:
        if flooder is not None:
            flooder.kill()
            flooder.wait(10)
        proc.terminate()
        proc.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--net-steps", type=int, default=4000)
    ap.add_argument("--flood-rate", type=float, default=10_000.0)
    ap.add_argument("--net-repeats", type=int, default=3)
    ap.add_argument("--net-only", action="store_true", help="Skip the simulator benchmark.")
    ap.add_argument(
        "--c-server",
        default=None,
        help="Also time hw/bench-server (path to its binary: make -C hw/bench-server).",
    )
    args = ap.parse_args()
    if not args.net_only:
        bench_sim(args.repeats)
    servers = ["python"] + ([args.c_server] if args.c_server else [])
    bench_net("tcp", args.net_steps)
    for server in servers:
        quiet, flooded = [], []
        for _ in range(args.net_repeats):  # interleaved, so both see the same machine load
            quiet.append(bench_net("udp", args.net_steps, server=server))
            flooded.append(
                bench_net("udp", args.net_steps, flood_rate=args.flood_rate, server=server)
            )
        q, f = statistics.median(quiet), statistics.median(flooded)
        name = "C server" if server != "python" else "wb rig serve"
        verdict = "meets" if f <= FLOOD_TARGET_MISS_PERCENT else "misses"
        print(
            f"{name}: median deadline misses over {args.net_repeats} runs: {q:.2f} % quiet, "
            f"{f:.2f} % under a {args.flood_rate:,.0f}/s flood (ratio "
            f"{f / q if q else float('inf'):.2f}; {verdict} the "
            f"<= {FLOOD_TARGET_MISS_PERCENT:g} % target)"
        )


if __name__ == "__main__":
    main()
