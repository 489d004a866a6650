"""Cold ``wb pipeline all`` versus a fully cached re-run, on any pipeline declaration.

Usage::

    python benchmarks/bench_pipeline.py [--config pipelines/thesis.toml] [--repeats 3]
        [--executor local|serial|dask] [--jobs N] [--set KEY=VALUE ...] [--cli]

Each repeat builds the whole pipeline into a fresh temporary store (so the project's own
``data/`` and ``reports/`` are never touched), then re-runs it with nothing changed. It
prints the median cold time, the median cached time and their ratio. With ``--cli`` the
times are of real ``wb pipeline all`` subprocesses (interpreter start-up and imports
included); the store then goes to a temporary copy of the declaration with ``data_dir`` set.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from workbench.pipeline import (
    Reporter,
    Runner,
    check_determinism,
    load_pipeline,
    make_executor,
)


def run_api(args, tmp: Path) -> tuple[float, float, int]:
    p = load_pipeline(args.config, args.overrides)
    data, files = tmp / "data", tmp / "files"
    with make_executor(args.executor, args.jobs, args.scheduler) as ex:
        out = io.StringIO()
        kw = dict(reporter=Reporter(stream=out, live=False), data_dir=data, files_root=files)
        t0 = time.perf_counter()
        cold = Runner(p, ex, **kw).run(["all"])
        t1 = time.perf_counter()
        warm = Runner(p, ex, **kw).run(["all"])
        t2 = time.perf_counter()
    if warm.ran:
        why = {s.name: s.reasons for s in warm.stages if s.status == "ran"}
        print(f"warning: cached re-run still ran {why} (code edited meanwhile?)", file=sys.stderr)
    return t1 - t0, t2 - t1, len(cold.ran)


def run_cli(args, tmp: Path) -> tuple[float, float, int]:
    cfg = Path(args.config).resolve()
    raw = cfg.read_text()
    data = tomllib.loads(raw)
    if "data_dir" in data.get("pipeline", {}):
        raise SystemExit("--cli: the declaration already sets data_dir; use the API mode")
    # same directory as the original so the project root (and relative deps) stay the same
    copy = cfg.with_name(f".bench-{os.getpid()}-{cfg.name}")
    rel = os.path.relpath(tmp / "data", start=_root(cfg))
    copy.write_text(raw.replace("[pipeline]", f'[pipeline]\ndata_dir = "{rel}"', 1))
    cmd = [
        sys.executable,
        "-c",
        "from workbench.cli import main; main()",
        "pipeline",
        "all",
        "--config",
        str(copy),
        "-q",
        "--executor",
        args.executor,
    ]
    if args.jobs:
        cmd += ["--jobs", str(args.jobs)]
    for o in args.overrides:
        cmd += ["--set", o]
    try:
        times, outs = [], []
        for _ in range(2):
            t0 = time.perf_counter()
            r = subprocess.run(cmd, check=True, capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            outs.append(r.stdout.strip().splitlines()[-1])
    finally:
        copy.unlink(missing_ok=True)
    if not outs[1].startswith("0 ran"):
        print(f"warning: cached re-run said {outs[1]!r} (code edited meanwhile?)", file=sys.stderr)
    return times[0], times[1], int(outs[0].split()[0])


def _root(cfg: Path) -> Path:
    for d in cfg.parents:
        if (d / "pyproject.toml").is_file():
            return d
    return cfg.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="pipelines/thesis.toml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--executor", default="local", choices=["local", "serial", "dask"])
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--cli", action="store_true", help="time real `wb` subprocesses")
    ap.add_argument(
        "--check-determinism",
        action="store_true",
        help="also build twice from cold (serial, then the chosen executor) and compare bytes",
    )
    args = ap.parse_args()
    if not Path(args.config).is_file():
        raise SystemExit(f"config not found: {args.config}")
    cold, warm = [], []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="wb-bench-") as tmp:
            c, w, n = (run_cli if args.cli else run_api)(args, Path(tmp))
        cold.append(c)
        warm.append(w)
        print(f"repeat {i + 1}: cold {c:.3f} s, cached {w:.4f} s" + f" ({n} stages ran)")
    mc, mw = statistics.median(cold), statistics.median(warm)
    mode = "wb subprocess" if args.cli else "in-process Runner"
    print(f"config {args.config}, executor {args.executor}, jobs {args.jobs or 'all'}, {mode}")
    print(f"median cold   {mc:.3f} s")
    print(f"median cached {mw:.4f} s")
    print(f"cold / cached ratio {mc / mw:.1f}x")
    if args.check_determinism:
        p = load_pipeline(args.config, args.overrides)
        execs = iter(
            [
                lambda: make_executor("serial"),
                lambda: make_executor(args.executor, args.jobs, args.scheduler),
            ]
        )
        rep = check_determinism(p, lambda: next(execs)())
        print(
            f"determinism: {len(rep.identical)} identical, {len(rep.differing)} differing"
            f" {rep.details}, {len(rep.skipped)} skipped (deterministic = false) {rep.skipped}"
        )


if __name__ == "__main__":
    main()
