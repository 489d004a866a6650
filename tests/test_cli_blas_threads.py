"""``wb`` gives itself and its workers one BLAS thread each, unless the user chose a count."""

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
