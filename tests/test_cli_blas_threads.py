"""``wb`` gives itself and its workers one BLAS thread each and Arrow's system allocator, unless
the user chose otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

from workbench.cli import BLAS_THREAD_VARIABLES, one_blas_thread


def test_one_blas_thread_fills_in_only_what_the_user_left_unset(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"  # the user's count wins
    assert os.environ["MKL_NUM_THREADS"] == "1"


def test_a_real_wb_process_passes_one_thread_to_what_it_starts(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    code = (
        "import os, sys; from workbench.cli import main; "
        "sys.argv = ['wb', '--version']; "
        "import atexit; atexit.register(lambda: print(os.environ.get('OPENBLAS_NUM_THREADS'),"
        " os.environ.get('MKL_NUM_THREADS'))); main()"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "1 1"


_ARROW_PROBE = (
    "from workbench.cli import main\n"
    "main(['--version'], standalone_mode=False)\n"
    "import pyarrow as pa\n"
    "from workbench.pipeline.executors import LocalPoolExecutor\n"
    "with LocalPoolExecutor(1) as pool:\n"
    "    worker = pool.map(eval, ['__import__(\"pyarrow\").default_memory_pool().backend_name'])\n"
    "print(pa.default_memory_pool().backend_name, worker[0])\n"
)


def test_a_real_wb_process_and_its_workers_allocate_arrow_memory_with_the_system_allocator(
    tmp_path,
):
    """``wb`` (and every worker it starts) uses Arrow's system allocator, not mimalloc
    (``system_arrow_allocator``), unless the user chose one: then that one."""
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    for chosen, want in ((None, "system system"), ("mimalloc", "mimalloc mimalloc")):
        run_env = env if chosen is None else env | {"ARROW_DEFAULT_MEMORY_POOL": chosen}
        out = subprocess.run(
            [sys.executable, "-c", _ARROW_PROBE],
            env=run_env,
            capture_output=True,
            text=True,
            cwd=tmp_path,
        )
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip().splitlines()[-1] == want
