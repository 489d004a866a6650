"""Stage progress without a terminal (issue 14 item 6): a ``started`` line when a stage begins,
``k/N`` lines at a modest rate with the elapsed time, the per-stage result lines and the
summary that ``.ci/run`` greps. The subprocess test reads a real ``python -m workbench`` pipe
while a stage is still running, with no PYTHONUNBUFFERED: the lines must be flushed."""

from __future__ import annotations

import io
import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline import Reporter, Runner, SerialExecutor

ROOT = Path(__file__).resolve().parents[1]
#: The two patterns .ci/run greps in the second run's output.
CI_RAN = re.compile(r"^[[:space:]]+[a-z_0-9]+[[:space:]]+ran \(".replace("[:space:]", r"\s"))
CI_ALL_CACHED = re.compile(r"^0 ran, [0-9]+ cached")


@pytest.fixture
def toy(tmp_path) -> ToyProject:
    return ToyProject(tmp_path / "p")


def _run(toy: ToyProject, overrides=(), **reporter) -> list[str]:
    out = io.StringIO()
    rep = Reporter(stream=out, live=False, **reporter)
    Runner(toy.pipeline(overrides), SerialExecutor(), rep).run()
    return out.getvalue().splitlines()


def test_without_a_tty_each_running_stage_logs_start_progress_and_result(toy):
    lines = _run(toy, progress_interval_s=0.0)
    assert lines[0].startswith("pipeline toy: 4 stage(s)")
    square = [x for x in lines if x.startswith("  square ")]
    assert square[0] == "  square     started (never built)"
    steps = [re.fullmatch(r"  square     (\d)/8 chunks  \[\d+\.\d s\]", x) for x in square[1:-1]]
    assert all(steps) and [int(m.group(1)) for m in steps] == list(range(1, 9))
    assert re.fullmatch(r"  square     ran \(never built\)  \[\d+\.\d\d s\]", square[-1])
    # The lines .ci/run counts: one result line per stage that ran, none for a start or a step.
    assert sum(bool(CI_RAN.match(x)) for x in lines) == 4
    assert re.fullmatch(r"4 ran, 0 cached in \d+\.\d\d s", lines[-1])

    again = _run(toy, progress_interval_s=0.0)
    assert not any(CI_RAN.match(x) or "started" in x for x in again)
    assert CI_ALL_CACHED.match(again[-1])


def test_progress_lines_come_at_most_every_interval(toy):
    lines = _run(toy, progress_interval_s=3600.0)
    assert not any("chunks" in x for x in lines)  # a short stage: only started and the result
    assert "  square     started (never built)" in lines


def test_quiet_prints_only_the_summary(toy):
    (line,) = _run(toy, quiet=True, progress_interval_s=0.0)
    assert line.startswith("4 ran, 0 cached")


def test_the_summary_counts_other_outcomes_by_their_words():
    out = io.StringIO()
    Reporter(stream=out, live=False).summary(1, 2, 0.5, fetched=3, other=0)
    Reporter(stream=out, live=False).summary(0, 4, 0.25, failed="trials")
    assert out.getvalue() == (
        "1 ran, 2 cached, 3 fetched in 0.50 s\n0 ran, 4 cached, failed at trials in 0.25 s\n"
    )


def _reader(pipe, lines: queue.Queue) -> None:
    for line in iter(pipe.readline, ""):
        lines.put(line.rstrip("\n"))
    lines.put(None)


def _next_line(lines: queue.Queue, want: str, timeout_s: float = 60.0) -> list[str]:
    """Lines read until one containing ``want`` (fails after ``timeout_s``)."""
    seen, t_end = [], time.monotonic() + timeout_s
    while True:
        line = lines.get(timeout=max(0.01, t_end - time.monotonic()))
        assert line is not None, f"{want!r} never came; got {seen}"
        seen.append(line)
        if want in line:
            return seen


def test_a_piped_run_shows_a_stage_start_while_the_stage_still_runs(toy):
    started, release = toy.root / "started", toy.root / "release"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONUNBUFFERED", "WB_DEBUG")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tests")])
    cmd = [sys.executable, "-m", "workbench", "pipeline", "--config", "toy.toml", "--executor",
           "serial", "--set", "make.sleep_s=60", "--set", f"make.started_flag={started}",
           "--set", f"make.release_flag={release}"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=toy.root, env=env, stdout=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_reader, args=(proc.stdout, lines), daemon=True).start()
    try:
        head = _next_line(lines, "make       started")
        # The stage is held until the release file exists: the line came while it ran.
        assert release.exists() is False and proc.poll() is None
        assert head[0].startswith("pipeline toy: 4 stage(s)")
        release.write_text("go")
        rest = _next_line(lines, " cached in ")
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert re.fullmatch(r"  make       ran \(never built\)  \[\d+\.\d\d s\]", rest[0])
    assert re.fullmatch(r"4 ran, 0 cached in \d+\.\d\d s", rest[-1])
