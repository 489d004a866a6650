"""``python -m workbench`` is ``wb``, and ``--version`` names the git commit from a checkout
(with "dirty" when the tree has changes; the report's rule,
:func:`workbench.report.provenance.git_state`, tested in tests/test_report_provenance.py) and
only the version otherwise (issue 14 item 6). Real subprocesses."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import workbench
from workbench.cli import main, version_text

ROOT = Path(__file__).resolve().parents[1]
needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def _python_m(*args: str, pythonpath: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run(
        [sys.executable, "-m", "workbench", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip()


@needs_git
def test_python_m_workbench_version_names_this_checkouts_commit(tmp_path):
    r = _python_m("--version", pythonpath=ROOT, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    sha = _git(ROOT, "rev-parse", "HEAD")
    dirty = ", dirty" if _git(ROOT, "status", "--porcelain") else ""
    assert r.stdout == f"piezo-workbench {workbench.__version__} (commit {sha}{dirty})\n"


def test_python_m_workbench_runs_the_same_commands_as_wb(tmp_path):
    r = _python_m("status", "--help", pythonpath=ROOT, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    ours = CliRunner().invoke(main, ["status", "--help"], prog_name="python -m workbench")
    assert r.stdout.split() == ours.output.split()  # the same text (wrapped to its terminal)
    assert r.stdout.startswith("Usage: python -m workbench status [OPTIONS]")
    bad = _python_m("statsu", pythonpath=ROOT, cwd=tmp_path)
    assert bad.returncode == 2 and "error: No such command 'statsu'." in bad.stderr


def test_an_installed_copy_outside_a_checkout_prints_only_the_version(tmp_path):
    site = tmp_path / "site"
    shutil.copytree(ROOT / "workbench", site / "workbench", ignore=shutil.ignore_patterns("*.pyc"))
    r = _python_m("--version", pythonpath=site, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"piezo-workbench {workbench.__version__}\n"


@needs_git
def test_a_dirty_checkout_says_so(tmp_path):
    repo = tmp_path / "repo"
    (repo / "workbench").mkdir(parents=True)
    (repo / "workbench" / "mod.py").write_text("x = 1\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "first")
    sha = _git(repo, "rev-parse", "HEAD")
    assert version_text(repo / "workbench").endswith(f"(commit {sha})")
    (repo / "workbench" / "mod.py").write_text("x = 2\n")
    assert version_text(repo / "workbench").endswith(f"(commit {sha}, dirty)")
