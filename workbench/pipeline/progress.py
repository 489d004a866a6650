"""What a run prints: one line per stage (status, reason, time) and, on a TTY, live progress.

On a terminal the current stage shows a live status line (``[trials] 12/20 cases``) that is
overwritten in place; without a TTY (CI, pipes, logs) nothing but the per-stage lines and the
final summary is printed.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

import click


class Reporter:
    """Prints run progress.

    Parameters
    ----------
    stream : text stream, optional
        Defaults to stdout.
    live : bool, optional
        Show the live status line; default: whether ``stream`` is a TTY.
    quiet : bool
        Only errors and the final summary.
    """

    def __init__(self, stream: TextIO | None = None, live: bool | None = None, quiet: bool = False):
        self.stream = stream or sys.stdout
        isatty = getattr(self.stream, "isatty", lambda: False)
        self.live = bool(isatty()) if live is None else live
        self.quiet = quiet
        self._width = 10
        self._stage: str | None = None
        self._last_draw = 0.0
        self._line_len = 0

    def _echo(self, text: str) -> None:
        self._clear()
        click.echo(text, file=self.stream)

    def _clear(self) -> None:
        if self.live and self._line_len:
            self.stream.write("\r" + " " * self._line_len + "\r")
            self.stream.flush()
            self._line_len = 0

    def begin(self, pipeline: str, stages: list[str], executor: str) -> None:
        """Start of a run over ``stages``."""
        self._width = max([len(s) for s in stages] + [5])
        if not self.quiet:
            self._echo(f"pipeline {pipeline}: {len(stages)} stage(s), executor {executor}")

    def message(self, text: str) -> None:
        """A side note (lock wait, manifest warning)."""
        self._echo(f"note: {text}")

    def stage_start(self, stage: str, reason: str) -> None:
        """A stage begins running."""
        self._stage = stage
        if self.live and not self.quiet:
            self._draw(f"[{stage}] running ({reason})")

    def progress(self, done: int, total: int, what: str = "items") -> None:
        """Fan-out progress inside the running stage (throttled to 10 Hz on a TTY)."""
        if not self.live or self.quiet or self._stage is None:
            return
        now = time.monotonic()
        if done < total and now - self._last_draw < 0.1:
            return
        self._last_draw = now
        width = 24
        filled = int(width * done / total) if total else width
        bar = "#" * filled + "-" * (width - filled)
        self._draw(f"[{self._stage}] [{bar}] {done}/{total} {what}")

    def _draw(self, text: str) -> None:
        self._clear()
        self.stream.write(text)
        self.stream.flush()
        self._line_len = len(text)

    def stage_end(self, stage: str, status: str, seconds: float) -> None:
        """One line per stage: name, ``ran (why)``, ``cached`` or ``fetched (...)``, time."""
        self._stage = None
        if not self.quiet:
            self._echo(f"  {stage:<{self._width}}  {status}  [{seconds:.2f} s]")

    def summary(self, ran: int, cached: int, seconds: float, failed: str | None = None,
                fetched: int = 0, missing: int = 0) -> None:  # fmt: skip
        """Final line of a run (``fetched``: stages taken from a cache store)."""
        tail = f", {fetched} fetched" if fetched else ""
        tail += f", {missing} not in any store" if missing else ""
        tail += f", failed at {failed}" if failed else ""
        self._echo(f"{ran} ran, {cached} cached{tail} in {seconds:.2f} s")
