"""Real ``wb`` processes on copies of the checkout, for the benchmarks that time whole
pipelines (``bench_pipeline.py``, ``bench_fetch.py``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path


def checkout_files(root: Path) -> list[str]:
    """The checkout's files as git sees them: tracked, plus untracked ones not ignored."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root,
        check=True,
        capture_output=True,
    ).stdout
    return sorted({f for f in out.decode().split("\0") if f and (root / f).is_file()})


def fresh_copy(root: Path, dest: Path, files: list[str]) -> Path:
    """Copy the checkout's ``files`` (:func:`checkout_files`) to ``dest``, keeping file times."""
    for rel in files:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)
    return dest


def run_wb(checkout: Path, args: list[str]) -> tuple[float, str]:
    """Wall time and output of a real ``wb`` process running ``checkout``'s code there."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "MPLBACKEND": "Agg"}
    env.pop("WB_DEBUG", None)
    env.pop("WB_CACHE_STORE", None)  # a cold run fetches nothing from a configured store
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", *args]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"wb {' '.join(args)} failed in {checkout}:\n{r.stdout}\n{r.stderr}")
    return wall, r.stdout
