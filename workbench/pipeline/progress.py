"""What a run prints: one line per stage (status, reason, time) and progress while it runs.

On a terminal the current stage shows a live status line (``[trials] 12/20 cases``) that is
overwritten in place. Without a TTY (CI, pipes, logs) progress is printed line by line,
flushed as it happens, so a log shows what is running::

    pipeline thesis: 8 stage(s), executor local process pool (2 workers)
      acquire   started (never built)
      acquire   ran (never built)  [3.10 s]
      trials    started (never built)
      trials    12/52 trials  [5.0 s]
      trials    ran (never built)  [14.20 s]
    8 ran, 0 cached in 41.30 s

A stage's ``k/N`` line is printed at most every ``progress_interval_s`` (5 s), so a short stage
prints only its ``started`` and result lines. ``quiet`` prints only errors and the summary.

The words of a stage's outcomes are :data:`STATUS_WORDS`: an outcome is one entry there, and
the summary line counts it (``summary(..., fetched=2)``).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

import click

#: Outcome -> the word a stage line or the summary says for it. ``ran`` and ``cached`` are the
#: runner's results (their lines are ``ran (why)`` and ``cached``, and CI greps them);
#: ``fetched`` a stage taken from a cache store (``--cache-from``), ``missing`` one asked of
#: the stores and not in any; ``started`` begins a running stage's log line without a TTY.
STATUS_WORDS: dict[str, str] = {
    "started": "started",
    "ran": "ran",
    "cached": "cached",
    "fetched": "fetched",
    "missing": "not in any store",
}

#: Least time between two ``k/N`` progress lines of a stage without a TTY, s.
PROGRESS_INTERVAL_S = 5.0


class Reporter:
    """Prints run progress.

    Parameters
    ----------
    stream : text stream, optional
        Defaults to stdout.
    live : bool, optional
        Show the live status line; default: whether ``stream`` is a TTY. Without it, progress
        is printed as lines (see the module docstring).
    quiet : bool
        Only errors and the final summary.
    progress_interval_s : float
        Without a TTY, the least time between two ``k/N`` lines of one stage.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        live: bool | None = None,
        quiet: bool = False,
        progress_interval_s: float = PROGRESS_INTERVAL_S,
    ):
        self.stream = stream or sys.stdout
        isatty = getattr(self.stream, "isatty", lambda: False)
        self.live = bool(isatty()) if live is None else live
        self.quiet = quiet
        self.progress_interval_s = progress_interval_s
        self._width = 10
        self._stage: str | None = None
        self._stage_t0 = 0.0
        self._last_draw = 0.0
        self._logged_progress = False
        self._line_len = 0

    def _echo(self, text: str) -> None:
        self._clear()
        click.echo(text, file=self.stream)  # click.echo flushes: a pipe sees each line at once

    def _clear(self) -> None:
        if self.live and self._line_len:
            self.stream.write("\r" + " " * self._line_len + "\r")
            self.stream.flush()
            self._line_len = 0

    def _line(self, stage: str, text: str) -> str:
        return f"  {stage:<{self._width}}  {text}"

    def begin(self, pipeline: str, stages: list[str], executor: str) -> None:
        """Start of a run over ``stages``."""
        self._width = max([len(s) for s in stages] + [5])
        if not self.quiet:
            self._echo(f"pipeline {pipeline}: {len(stages)} stage(s), executor {executor}")

    def message(self, text: str) -> None:
        """A side note (lock wait, manifest warning)."""
        self._echo(f"note: {text}")

    def stage_start(self, stage: str, reason: str) -> None:
        """A stage begins running: the live line on a TTY, a ``started (why)`` line without."""
        self._stage = stage
        self._stage_t0 = self._last_draw = time.monotonic()
        self._logged_progress = False
        if self.quiet:
            return
        if self.live:
            self._draw(f"[{stage}] running ({reason})")
        else:
            self._echo(self._line(stage, f"{STATUS_WORDS['started']} ({reason})"))

    def progress(self, done: int, total: int, what: str = "items") -> None:
        """Fan-out progress inside the running stage: the live bar (at most 10 Hz) on a TTY, a
        ``k/N what [elapsed]`` line at most every ``progress_interval_s`` without (and the
        last one, once a stage has printed one)."""
        if self.quiet or self._stage is None:
            return
        now = time.monotonic()
        if not self.live:
            finished = done >= total and self._logged_progress
            if finished or (done < total and now - self._last_draw >= self.progress_interval_s):
                self._last_draw = now
                self._logged_progress = done < total
                elapsed = now - self._stage_t0
                self._echo(self._line(self._stage, f"{done}/{total} {what}  [{elapsed:.1f} s]"))
            return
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
            self._echo(self._line(stage, f"{status}  [{seconds:.2f} s]"))

    def summary(
        self, ran: int, cached: int, seconds: float, failed: str | None = None, **more: int
    ) -> None:
        """Final line of a run: ``N ran, M cached in X s``; ``more`` adds the non-zero counts of
        other outcomes (``fetched=2`` -> ``, 2 fetched``; ``missing`` counts stages asked of a
        cache store and not in any), each by its word in :data:`STATUS_WORDS` (else its name)."""
        counts = {"ran": ran, "cached": cached, **{k: n for k, n in more.items() if n}}
        text = ", ".join(f"{n} {STATUS_WORDS.get(k, k)}" for k, n in counts.items())
        tail = f", failed at {failed}" if failed else ""
        self._echo(f"{text}{tail} in {seconds:.2f} s")
