"""Issue 15's time budget in one run: the three figures it asks for, each against its target.

Usage::

    python benchmarks/bench_scale.py [--repeats 3]

Runs, one after the other on this machine:

1. ``benchmarks/bench_sweep.py``: the 10 s trial (simulated bench + AMPC N_p = 5) in the fused
   loop against the step loop, bitwise compared (target <= 0.03 s), the trials per second per
   core, and the 1008-trial Monte-Carlo sweep on the process pool (target <= 60 s);
2. ``benchmarks/bench_pipeline.py --repeats N``: cold ``wb pipeline all`` as the median of N
   real ``wb`` processes, each in a fresh copy with numba's cache as one earlier run leaves it
   (target <= 20 s), and the cached re-run (target <= 3 % of cold).

It prints both benchmarks' own output, then one summary line per figure with its ratio to the
target, read from those outputs (a figure it cannot find is reported as missing, and the script
exits 1; so does a missed target).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: (name, benchmark, pattern of its printed figure, target, unit).
FIGURES = (
    ("fused 10 s trial", "sweep", r"fused loop ([0-9.]+) s .*bitwise equal: True", 0.03, "s"),
    ("1008-trial Monte-Carlo sweep", "sweep", r"wall ([0-9.]+) s \(measured", 60.0, "s"),
    (
        "cold `wb pipeline all`",
        "pipeline",
        r"median cold `wb pipeline all`: ([0-9.]+) s",
        20.0,
        "s",
    ),
    (
        "cached re-run / cold",
        "pipeline",
        r"median cached re-run: .* = ([0-9.]+) % of cold",
        3.0,
        "%",
    ),
)


def _run(script: str, *args: str) -> str:
    """``script``'s standard output (also printed); a failing benchmark stops this one."""
    out = subprocess.run(
        [sys.executable, str(HERE / script), *args], capture_output=True, text=True
    )
    print(out.stdout, end="")
    if out.returncode != 0:
        raise SystemExit(f"{script} failed (exit {out.returncode}):\n{out.stderr}")
    return out.stdout


def summary(outputs: dict[str, str]) -> list[tuple[str, float | None, float, str]]:
    """``(name, value or None, target, unit)`` of each figure in ``outputs``."""
    rows = []
    for name, bench, pattern, target, unit in FIGURES:
        m = re.search(pattern, outputs.get(bench, ""))
        rows.append((name, float(m.group(1)) if m else None, target, unit))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="cold pipeline runs (median)")
    args = ap.parse_args()
    outputs = {
        "sweep": _run("bench_sweep.py"),
        "pipeline": _run("bench_pipeline.py", "--repeats", str(args.repeats)),
    }
    print("issue 15's time budget (this run):")
    ok = True
    for name, value, target, unit in summary(outputs):
        if value is None:
            print(f"  {name:32s} missing from the benchmark's output")
            ok = False
            continue
        met = value <= target
        ok &= met
        verdict = "met" if met else "MISSED"
        print(
            f"  {name:32s} {value:9.4g} {unit}  target <= {target:g} {unit}"
            f"  ratio {value / target:.2f}  {verdict}"
        )
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
