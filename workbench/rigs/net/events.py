"""The rig server's event log: one line per event, to stderr and optionally to a file.

Events are the server's start and stop, session open and close, watchdog trips, and traffic
it drops (foreign or malformed datagrams). Dropped traffic can arrive in floods, so it is not
logged per datagram: the first one after a quiet second gets a line with its source and
reason, and while more keep coming, one summary line per second gives their count
(:class:`DroppedTraffic`).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from datetime import UTC, datetime
from typing import TextIO

#: How often a continuing flood of dropped datagrams is summarised, s.
SUMMARY_INTERVAL_S = 1.0


class EventLog:
    """Write timestamped one-line events to ``streams``; keep the last ``keep`` in memory.

    ``streams=None`` means stderr only; pass ``()`` for no output (the lines are still kept
    in :attr:`lines`).
    """

    def __init__(self, streams: tuple[TextIO, ...] | None = None, keep: int = 1000) -> None:
        self.streams = (sys.stderr,) if streams is None else tuple(streams)
        self.lines: deque[str] = deque(maxlen=keep)

    def __call__(self, text: str) -> None:
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
        line = f"{stamp} rig-server: {' '.join(text.split())}"
        self.lines.append(line)
        for s in self.streams:
            try:
                s.write(line + "\n")
                s.flush()
            except (OSError, ValueError):
                pass  # a closed or full log stream must not stop the bench


class DroppedTraffic:
    """Counts of dropped datagrams by kind ("foreign", "malformed"), logged without flooding."""

    def __init__(self, log: EventLog) -> None:
        self.log = log
        self.total: dict[str, int] = {}
        self._window: dict[str, int] = {}
        self._window_start: dict[str, float] = {}

    def count(self, kind: str, source: str, reason: str) -> None:
        """One dropped datagram of ``kind`` from ``source`` for ``reason``."""
        self.total[kind] = self.total.get(kind, 0) + 1
        if kind not in self._window:  # the first after a quiet interval: say what it was
            self.log(f"{kind} traffic: dropped a datagram from {source}: {reason}")
            self._window[kind] = 0
            self._window_start[kind] = time.monotonic()
        else:
            self._window[kind] += 1

    def flush(self, now: float | None = None) -> None:
        """Log one summary line per kind whose interval is over (call it from the loop)."""
        now = time.monotonic() if now is None else now
        for kind in list(self._window):
            start = self._window_start[kind]
            if now - start < SUMMARY_INTERVAL_S:
                continue
            n = self._window[kind]
            if not n:  # quiet for a whole interval: the next one is logged in full again
                del self._window[kind], self._window_start[kind]
                continue
            self.log(
                f"{kind} traffic: {n} more datagrams dropped in {now - start:.1f} s "
                f"(total {self.total[kind]})"
            )
            self._window[kind], self._window_start[kind] = 0, now
