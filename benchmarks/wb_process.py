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
    wall, _cpu, out = run_wb_cpu(checkout, args)
    return wall, out


def run_wb_cpu(checkout: Path, args: list[str]) -> tuple[float, float, str]:
    """Wall time, CPU time (user + system, s) and output of a real ``wb`` process, the CPU
    counted over the process and everything it started: its forkserver and pool workers
    outlive it by a moment and are not its waited children, so this process becomes their
    reaper (Linux ``PR_SET_CHILD_SUBREAPER``; elsewhere only waited children count) and
    waits for them before reading ``RUSAGE_CHILDREN``. On a shared machine CPU time grows
    far less with the load than wall time does."""
    subreaper = _become_subreaper()
    env = {**os.environ, "PYTHONPATH": str(checkout), "MPLBACKEND": "Agg"}
    env.pop("WB_DEBUG", None)
    env.pop("WB_CACHE_STORE", None)  # a cold run fetches nothing from a configured store
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", *args]
    before = _children_cpu()
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if subreaper:
        _reap_orphans()
    cpu = _children_cpu() - before
    if r.returncode != 0:
        raise SystemExit(f"wb {' '.join(args)} failed in {checkout}:\n{r.stdout}\n{r.stderr}")
    return wall, cpu, r.stdout


def _children_cpu() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _become_subreaper() -> bool:
    """Adopt orphaned descendants (Linux); False where unavailable."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(36, 1, 0, 0, 0) == 0  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


def _reap_orphans(timeout_s: float = 10.0) -> None:
    """Wait for adopted descendants (a ``wb`` run's pool ends within a second of it)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            pid, _status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return  # none left
        if pid == 0:
            time.sleep(0.02)
