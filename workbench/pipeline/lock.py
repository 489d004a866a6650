"""The run lock: one ``wb`` run per pipeline data directory at a time.

``fcntl.flock`` on ``<data_dir>/.run.lock``. The kernel drops the lock when its holder exits,
however it exits (including ``kill -9``), so a crashed run never leaves a stale lock. The
holder writes its pid, host and start time into the file so that a waiting run can say who
it is waiting for.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path

from .errors import LockTimeout


class RunLock:
    """Exclusive, process-wide lock on a pipeline's data directory.

    Parameters
    ----------
    path : path-like
        The lock file (created if missing; never deleted, so every run locks the same inode).
    timeout_s : float
        How long to wait for another run to finish before raising :class:`LockTimeout`.
        0 refuses at once; a negative value waits forever.
    notify : callable, optional
        Called once with a message when the lock is busy and we start waiting.
    poll_s : float
        Polling interval while waiting (s).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        timeout_s: float = 60.0,
        notify: Callable[[str], None] | None = None,
        poll_s: float = 0.1,
    ):
        self.path = Path(path)
        self.timeout_s = timeout_s
        self.notify = notify
        self.poll_s = poll_s
        self._fd: int | None = None

    def holder(self) -> str:
        """Who holds the lock, from the file's content (best effort)."""
        try:
            info = json.loads(self.path.read_text() or "{}")
        except (OSError, ValueError):
            return "another wb run"
        if not info:
            return "another wb run"
        return (
            f"another wb run (pid {info.get('pid')} on {info.get('host')},"
            f" started {info.get('started')})"
        )

    def acquire(self) -> None:
        """Take the lock, waiting up to ``timeout_s``; raise :class:`LockTimeout` otherwise."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        start = time.monotonic()
        told = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                waited = time.monotonic() - start
                if self.timeout_s >= 0 and waited >= self.timeout_s:
                    who = self.holder()
                    os.close(fd)
                    raise LockTimeout(
                        f"{who} holds {self.path}; gave up after {self.timeout_s:g} s"
                        " (wait longer with --lock-timeout SECONDS, or try again when it"
                        " finishes)"
                    ) from None
                if not told and self.notify is not None:
                    limit = "forever" if self.timeout_s < 0 else f"up to {self.timeout_s:g} s"
                    self.notify(f"waiting for {self.holder()} to release {self.path} ({limit})")
                    told = True
                time.sleep(self.poll_s)
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Release the lock (idempotent)."""
        if self._fd is not None:
            try:
                os.ftruncate(self._fd, 0)
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
