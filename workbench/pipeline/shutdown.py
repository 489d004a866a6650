"""Clean shutdown: SIGTERM unwinds like Ctrl-C, and no worker outlives the ``wb`` process.

- :func:`sigterm_raises` makes SIGTERM raise :class:`~workbench.pipeline.errors.Terminated`
  (a ``KeyboardInterrupt``) in the main thread, so a terminated run unwinds exactly as an
  interrupted one: the stage's scratch directory is removed, nothing half-written is
  committed, the run lock is released, and ``wb`` exits with 143 and one line.
- :func:`watch_parent` runs in every process-pool worker. It exits the worker within
  :data:`POLL_S` seconds once the ``wb`` process is gone, however it went (``kill -9``
  included, when no ``finally`` runs). On Linux it also asks the kernel for SIGKILL when the
  worker's own parent (the forkserver) dies (``prctl(PR_SET_PDEATHSIG)``).
- :func:`guard_forkserver` does the same for the forkserver, which the multiprocessing
  module starts on the first pool: it is imported there (``set_forkserver_preload``) before
  any worker is forked.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

from .errors import Terminated

#: How often a worker checks that the ``wb`` process is still alive (s).
POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """While active (main thread only), SIGTERM raises :class:`Terminated`."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def die_with_parent() -> bool:
    """Linux: SIGKILL this process when its parent exits. False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return False


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, killed but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - someone else's process took the pid
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
        return state not in (b"Z", b"X")
    except (OSError, IndexError):  # no /proc: os.kill said it exists
        return True


def watch_parent(pid: int, poll_s: float = POLL_S) -> None:
    """Exit this process soon after process ``pid`` is gone (a daemon thread polls it)."""
    die_with_parent()

    def watch() -> None:
        while process_alive(pid):
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="wb-parent-watch", daemon=True).start()


def guard_forkserver() -> None:
    """In the forkserver: die with the ``wb`` process that started it (Linux), and exit at
    once if it is already gone. No thread: the forkserver forks the workers."""
    die_with_parent()
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)
