"""``python -m workbench`` is ``wb``, and ``--version`` names the git commit from a checkout
(with "dirty" when a tracked file has changes) and only the version otherwise (issue 14
item 6). Real subprocesses and a real git repository."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import workbench
from workbench.cli import main
from workbench.version import Commit, checkout_root, source_commit, version_text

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
    sha = _git(ROOT, "rev-parse", "--short=12", "HEAD")
    dirty = bool(_git(ROOT, "status", "--porcelain", "--untracked-files=no"))
    tail = ", dirty" if dirty else ""
    assert r.stdout == f"piezo-workbench {workbench.__version__} (commit {sha}{tail})\n"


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
    assert checkout_root(site / "workbench") is None
    r = _python_m("--version", pythonpath=site, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"piezo-workbench {workbench.__version__}\n"


@needs_git
def test_dirty_means_a_tracked_file_changed(tmp_path):
    repo = tmp_path / "repo"
    (repo / "workbench").mkdir(parents=True)
    (repo / "tracked.txt").write_text("one\n")
    _git(repo, "init", "-q")
    _git(repo, "add", "tracked.txt")
    _git(repo, "commit", "-q", "-m", "first")
    assert checkout_root(repo / "workbench") == repo
    sha = _git(repo, "rev-parse", "--short=12", "HEAD")
    assert source_commit(repo) == Commit(sha, dirty=False)
    (repo / "untracked.txt").write_text("new\n")
    assert source_commit(repo) == Commit(sha, dirty=False)
    (repo / "tracked.txt").write_text("two\n")
    assert source_commit(repo) == Commit(sha, dirty=True)
    assert version_text(repo).endswith(f"(commit {sha}, dirty)")


def test_a_directory_git_cannot_read_has_no_commit(tmp_path):
    (tmp_path / ".git").write_text("gitdir: /nonexistent\n")  # a broken worktree link
    assert source_commit(tmp_path) is None
    assert version_text(tmp_path) == f"piezo-workbench {workbench.__version__}"
