"""The issue-15 time budget: cold ``wb pipeline all`` and a cached re-run, as real ``wb`` processes.

Usage::

    python benchmarks/bench_pipeline.py [--repeats 3] [--jobs N] [--set KEY=VALUE ...]
        [--keep DIR] [--check-determinism]

What it measures, in one run (issue 15, "the time budget"):

1. **A fresh copy of the checkout** (the files git tracks or would track: no ``data/``
   artifacts, no ``reports/``, no ``__pycache__``) in a temporary directory.
2. **One warm-up run** of ``wb pipeline all`` there, printed as the one-time cost: numba
   compiles its kernels and writes its on-disk cache (``__pycache__`` beside the sources).
3. **``--repeats`` cold runs**, each in a new copy of the warmed checkout with its
   ``data/`` and ``reports/`` emptied (numba's cache kept, as "one earlier run leaves it";
   file times are kept, so numba's cache stays valid): the median of their wall times, and
   the median of each stage's time (the ``[x s]`` of its line).
4. **A cached re-run** after each cold run, in the same copy: nothing to do, every stage
   ``cached``; its median and the ratio cached / cold.
5. **CPU time** of each run, over ``wb`` and the forkserver and workers it starts
   (:func:`wb_process.run_wb_cpu`): on a shared machine it grows far less with the load
   than the wall time.

It prints both against the targets (cold <= 20 s, cached <= 3 % of cold) and the machine
load (``os.getloadavg``) before and after: on a shared machine the times grow with the load,
the ratio less so. Every time is of a real ``wb`` process (interpreter start-up and imports
included), run as ``python -c "from workbench.cli import main; main()"`` with the copy first
on ``PYTHONPATH``, so the copy's code runs whatever is pip-installed.

``--check-determinism`` also builds the pipeline twice from cold in-process (serially, then
with the local pool) and compares the bytes of every deterministic artifact.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

from wb_process import checkout_files, fresh_copy, run_wb, run_wb_cpu

ROOT = Path(__file__).resolve().parents[1]
COLD_TARGET_S = 20.0
CACHED_TARGET_RATIO = 0.03
#: A stage's line in ``wb pipeline`` output: name, what happened, its time.
STAGE_LINE = re.compile(r"^\s+(\S+)\s+(ran|cached|fetched)\b.*\[([0-9.]+) s\]$")


def copy_warmed(warm: Path, dest: Path, files: list[str]) -> Path:
    """``warm`` (a copy after one run) without its artifacts: ``data/`` and ``reports/`` keep
    only the checkout's ``files`` there; ``__pycache__`` (numba's cache) is kept."""
    tracked = set(files)

    def ignore(directory: str, names: list[str]) -> set[str]:
        rel = Path(directory).relative_to(warm)
        if rel.parts[:1] not in (("data",), ("reports",)):
            return set()
        return {
            n
            for n in names
            if (rel / n).as_posix() not in tracked
            and not any(t.startswith(f"{(rel / n).as_posix()}/") for t in tracked)
        }

    shutil.copytree(warm, dest, symlinks=True, ignore=ignore)
    return dest


def stage_times(output: str) -> dict[str, tuple[str, float]]:
    """Stage -> (what happened, seconds) from ``wb pipeline`` output."""
    out = {}
    for line in output.splitlines():
        m = STAGE_LINE.match(line)
        if m:
            out[m.group(1)] = (m.group(2), float(m.group(3)))
    return out


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def measure(args) -> None:
    wb_args = ["pipeline", "all"]
    if args.jobs:
        wb_args += ["--jobs", str(args.jobs)]
    for o in args.overrides:
        wb_args += ["--set", o]
    scratch = Path(args.keep or tempfile.mkdtemp(prefix="wb-bench-pipeline-"))
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        print(f"checkout {ROOT} -> copies in {scratch}; {os.cpu_count()} cores, {_load()}")
        files = checkout_files(ROOT)
        warm = fresh_copy(ROOT, scratch / "warm", files)
        t_warm, _ = run_wb(warm, wb_args)
        print(f"warm-up (numba compiles and caches; one-time): {t_warm:.2f} s")
        cold, cached, stages, cpu_cold, cpu_cached = [], [], [], [], []
        for i in range(args.repeats):
            copy = copy_warmed(warm, scratch / f"cold-{i + 1}", files)
            t_cold, c_cold, out = run_wb_cpu(copy, wb_args)
            st = stage_times(out)
            if any(what != "ran" for what, _ in st.values()):
                raise SystemExit(f"cold run {i + 1} did not run every stage:\n{out}")
            t_cached, c_cached, out2 = run_wb_cpu(copy, wb_args)
            st2 = stage_times(out2)
            if any(what != "cached" for what, _ in st2.values()):
                print(f"warning: re-run {i + 1} was not all cached:\n{out2}", file=sys.stderr)
            cold.append(t_cold)
            cached.append(t_cached)
            cpu_cold.append(c_cold)
            cpu_cached.append(c_cached)
            stages.append(st)
            print(
                f"repeat {i + 1}: cold {t_cold:.2f} s ({c_cold:.1f} CPU-s, all processes),"
                f" cached re-run {t_cached:.3f} s ({c_cached:.2f} CPU-s); {_load()}"
            )
            if not args.keep:
                shutil.rmtree(copy, ignore_errors=True)
        print("median stage times of the cold runs (s):")
        for name in stages[0]:
            times = [s[name][1] for s in stages if name in s]
            print(f"  {name:10s} {statistics.median(times):7.2f}")
        mc, mw = statistics.median(cold), statistics.median(cached)
        ok_c = "meets" if mc <= COLD_TARGET_S else "misses"
        ok_w = "meets" if mw / mc <= CACHED_TARGET_RATIO else "misses"
        print(f"median cold `wb pipeline all`: {mc:.2f} s ({ok_c} the {COLD_TARGET_S:g} s target)")
        print(
            f"median cached re-run: {mw:.3f} s = {100 * mw / mc:.1f} % of cold "
            f"({ok_w} the {100 * CACHED_TARGET_RATIO:g} % target)"
        )
        print(
            "median CPU (user + system, wb and its workers): cold"
            f" {statistics.median(cpu_cold):.1f} s, cached re-run"
            f" {statistics.median(cpu_cached):.2f} s"
        )
        print(f"after: {_load()}")
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)


def check_determinism_twice(args) -> None:
    from workbench.pipeline import check_determinism, load_pipeline, make_executor

    p = load_pipeline(ROOT / "pipelines" / "thesis.toml", args.overrides)
    execs = iter([lambda: make_executor("serial"), lambda: make_executor("local", args.jobs)])
    rep = check_determinism(p, lambda: next(execs)())
    print(
        f"determinism: {len(rep.identical)} identical, {len(rep.differing)} differing"
        f" {rep.details}, {len(rep.skipped)} skipped (deterministic = false) {rep.skipped}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--keep", default=None, help="build the copies here and keep them")
    ap.add_argument(
        "--check-determinism",
        action="store_true",
        help="also build twice from cold (serial, then the local pool) and compare bytes",
    )
    args = ap.parse_args()
    if args.repeats < 1:
        raise SystemExit("--repeats: must be >= 1")
    measure(args)
    if args.check_determinism:
        check_determinism_twice(args)


if __name__ == "__main__":
    main()
