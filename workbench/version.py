"""Which code is running: the package version and, from a git checkout, the commit.

:func:`source_commit` is the one place that asks git; ``wb --version`` prints
:func:`version_text`. Neither goes into a stage artifact (those must stay byte-identical
across clones and dates): only run records and the command line use them.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

from workbench import __version__

#: How long a git query may take before the commit is reported unknown, s.
GIT_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class Commit:
    """A checkout's HEAD: the abbreviated hash, and whether tracked files have changes."""

    sha: str
    dirty: bool

    def __str__(self) -> str:
        return f"{self.sha}, dirty" if self.dirty else self.sha


def checkout_root(package_dir: Path | None = None) -> Path | None:
    """The git work tree the package is imported from: the directory above ``workbench/``
    when it holds ``.git`` (a directory, or a file in a linked worktree); None for an
    installed copy."""
    pkg = Path(package_dir) if package_dir else Path(__file__).resolve().parent
    root = pkg.parent
    return root if (root / ".git").exists() else None


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            timeout=GIT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def source_commit(root: Path | None = None) -> Commit | None:
    """HEAD of the checkout at ``root`` (default :func:`checkout_root`); "dirty" when a tracked
    file differs from it (untracked files do not count). None outside a checkout, or where
    git is absent or fails."""
    root = checkout_root() if root is None else root
    if root is None:
        return None
    sha = _git(root, "rev-parse", "--short=12", "HEAD")
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    if not sha or status is None:
        return None
    return Commit(sha, bool(status))


def version_text(root: Path | None = None) -> str:
    """``piezo-workbench 0.1.0 (commit 1a2b3c4d5e6f, dirty)`` from a checkout, else
    ``piezo-workbench 0.1.0``."""
    commit = source_commit(root)
    tail = f" (commit {commit})" if commit else ""
    return f"piezo-workbench {__version__}{tail}"


__all__ = ["Commit", "checkout_root", "source_commit", "version_text"]
