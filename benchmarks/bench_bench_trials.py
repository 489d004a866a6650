"""Deadline statistics of closed-loop trials on a bench: the hardware path of the trials stage.

Run:  python benchmarks/bench_bench_trials.py --c-server hw/bench-server/build/bench-server
      [--repeats 5] [--duration 1.0] [--controllers pi,feedforward,mpc]

Starts the C reference server (its simulated plant) on a free loopback UDP port and runs each
controller on y_d1 ``--repeats`` times through :func:`workbench.campaign.runner.
run_cases_on_bench` (the model-based check on Table 3.1, the safe voltage between trials, every
command checked, one session), then prints per controller the median and the worst of the
server's missed-tick fraction (``missed_ticks / ticks``), the late and lost packets and the
server's clamps, and how many trials exceed the flag fraction of ``hw/bench-network.toml``
(Table 6.1's ``deadline_flag``). The machine's load average is printed with them: a Python
client paced at 0.5 ms misses ticks under load, and the numbers say how many.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--c-server", required=True, help="the built hw/bench-server binary")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=1.0, help="trial length, s")
    ap.add_argument("--controllers", default="pi,feedforward,mpc")
    ap.add_argument("--watchdog-periods", type=int, default=2000)
    args = ap.parse_args()

    from workbench.campaign.cases import CampaignCase
    from workbench.campaign.runner import bench_loop_checks, run_cases_on_bench
    from workbench.hysteresis.pi_model import PIModel
    from workbench.ident.arx import ARXModel
    from workbench.reference.catalogue import variant
    from workbench.rigs import load_rig_spec

    server = subprocess.Popen(
        [args.c_server, "--port", "0", "--watchdog-periods", str(args.watchdog_periods),
         "--duration", "3600"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        port = int(server.stdout.readline().split("udp://127.0.0.1:")[1].split()[0])
        spec = load_rig_spec(ROOT / "hw" / "bench-network.toml", {"port": port})
        model = ARXModel.table_3_1(a2_sign=-1)
        pi_model = PIModel.table_2_1()
        cases = [
            CampaignCase(
                key,
                "yd1",
                variant=variant(key),
                duration_s=args.duration,
                rig=spec,
                models={"pi_model": pi_model, "arx_models": {"thesis_table_3_1_a2_minus": model}},
                label=f"r{i}",
            )
            for key in args.controllers.split(",")
            for i in range(args.repeats)
        ]
        checks = bench_loop_checks(cases, model, "table_3_1")
        rows = [row for _, row in run_cases_on_bench(cases, spec, checks, log=lambda s: None)]
    finally:
        server.terminate()
        server.wait(timeout=10)
    load = os.getloadavg()
    flag = spec.bench.deadline_flag_fraction
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {args.repeats} trials of "
          f"{args.duration:g} s at {spec.bench.dt_s * 1e3:g} ms per controller; flag > "
          f"{100 * flag:g} % missed ticks")  # fmt: skip
    print(f"{'controller':<12} {'status':<8} {'median miss %':>14} {'max miss %':>11} "
          f"{'late':>6} {'lost':>5} {'clamps':>7} {'flagged':>8}")  # fmt: skip
    for key in args.controllers.split(","):
        mine = [r for r in rows if r["controller"] == key]
        fr = [100 * r["bench_miss_fraction"] for r in mine if "bench_miss_fraction" in r]
        status = ",".join(sorted({r["status"] for r in mine}))
        if not fr:
            print(f"{key:<12} {status:<8} (no trial ran: {mine[0]['reason']})")
            continue
        late = sum(r["bench_late_packets"] for r in mine if "bench_late_packets" in r)
        lost = sum(r["bench_lost_packets"] for r in mine if "bench_lost_packets" in r)
        clamps = sum(r["bench_clamps"] for r in mine if "bench_clamps" in r)
        flagged = sum(f > 100 * flag for f in fr)
        print(f"{key:<12} {status:<8} {statistics.median(fr):>14.2f} {max(fr):>11.2f} "
              f"{late:>6} {lost:>5} {clamps:>7} {flagged:>5}/{len(fr)}")  # fmt: skip


if __name__ == "__main__":
    main()
