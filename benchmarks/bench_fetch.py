"""A fetched ``wb pipeline all`` on a fresh clone against a cold one (issue 16's <= 10 %).

Usage::

    python benchmarks/bench_fetch.py [--repeats 3] [--jobs 2] [--set KEY=VALUE ...]

Every measurement is a real ``wb`` process in a fresh copy of this working tree (its tracked
and new files, as a clone of it would have them, snapshotted once at the start) at its own
path, with ``PYTHONPATH`` on that
copy, so each run also pays what a fresh clone pays (imports, numba's first compilation in a
cold run). Cold: ``wb pipeline all`` in a fresh copy. Then the first cold copy pushes to a
cache store in the scratch directory, and each fetched run is
``wb pipeline all --cache-from STORE`` in another fresh copy; it must say ``fetched`` for
every stage and run none. Prints each time, the medians and their ratio.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

from wb_process import checkout_files, fresh_copy, run_wb

ROOT = Path(__file__).resolve().parents[1]


def fresh_clone(source: Path, dest: Path) -> Path:
    """A copy of the snapshot at ``dest`` (a clone at its own path)."""
    shutil.copytree(source, dest, symlinks=True)
    return dest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    sets = [x for s in args.sets for x in ("--set", s)]
    run = ["pipeline", "all", "--jobs", str(args.jobs), *sets]
    with tempfile.TemporaryDirectory(prefix="wb-bench-fetch-") as tmp:
        scratch = Path(tmp)
        store = scratch / "store"
        source = fresh_copy(ROOT, scratch / "snapshot", checkout_files(ROOT))
        cold, fetched = [], []
        for i in range(args.repeats):
            clone = fresh_clone(source, scratch / f"cold-{i}" / "piezo-workbench")
            dt, out = run_wb(clone, [*run])
            if " ran (" not in out:
                sys.exit(f"the cold run in {clone} ran nothing:\n{out}")
            cold.append(dt)
            print(f"cold     {i + 1}/{args.repeats}: {dt:7.2f} s", flush=True)
            if i == 0:
                run_wb(clone, ["cache", "push", "--to", str(store), *sets])
            shutil.rmtree(clone.parent)
        for i in range(args.repeats):
            clone = fresh_clone(source, scratch / "fetch" / f"path-{i}" / "piezo-workbench")
            dt, out = run_wb(clone, [*run, "--cache-from", str(store)])
            if " ran (" in out or " 0 fetched" in out or "fetched" not in out.splitlines()[-1]:
                sys.exit(f"the fetched run in {clone} ran a stage:\n{out}")
            fetched.append(dt)
            print(f"fetched  {i + 1}/{args.repeats}: {dt:7.2f} s", flush=True)
            shutil.rmtree(clone.parent)
    mc, mf = statistics.median(cold), statistics.median(fetched)
    ratio = mf / mc
    print(f"median cold    {mc:7.2f} s  ({args.repeats} runs, --jobs {args.jobs})")
    print(f"median fetched {mf:7.2f} s")
    verdict = "met" if ratio <= 0.10 else "NOT met"
    print(f"ratio fetched / cold = {ratio:.3f} (target <= 0.10: {verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
