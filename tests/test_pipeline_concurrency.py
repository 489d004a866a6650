"""Real ``wb`` subprocesses: two runs at once, ``kill -9``, Ctrl-C and SIGTERM mid-stage."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
import uuid
from pathlib import Path

import pytest
from pipeline_toy.project import ToyProject


def wait_for(path, timeout_s=30.0):
    t0 = time.monotonic()
    while not path.exists():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"{path} did not appear")
        time.sleep(0.02)


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "p")


def slow_run(proj, flag, sleep_s, *extra):
    return proj.wb(
        "pipeline",
        "--config",
        "toy.toml",
        "--executor",
        "serial",
        "--set",
        f"make.sleep_s={sleep_s}",
        "--set",
        f"make.started_flag={flag}",
        *extra,
        background=True,
    )


def test_second_run_refuses_clearly_then_waits_and_succeeds(proj):
    flag, release = proj.root / "started", proj.root / "release"
    first = slow_run(proj, flag, 60, "--set", f"make.release_flag={release}")
    waiter = None
    try:
        wait_for(flag)  # the first run holds the lock and sits inside the make stage
        refused = proj.wb(
            "pipeline", "--config", "toy.toml", "--executor", "serial", "--lock-timeout", "0.3"
        )
        assert refused.returncode == 3, refused.stderr
        msg = refused.stderr.strip().splitlines()
        assert len(msg) == 1
        assert msg[0].startswith(f"error: another wb run (pid {first.pid} on ")
        assert ".run.lock; gave up after 0.3 s" in msg[0]
        assert "Traceback" not in refused.stderr
        waiter = proj.wb(
            "pipeline",
            "--config",
            "toy.toml",
            "--executor",
            "serial",
            "--set",
            "make.sleep_s=60",
            "--set",
            f"make.started_flag={flag}",
            "--set",
            f"make.release_flag={release}",
            "--lock-timeout",
            "60",
            background=True,
        )
        line = waiter.stdout.readline()  # click.echo flushes: this is the first thing it says
        assert line.startswith(f"note: waiting for another wb run (pid {first.pid}"), line
        assert "(up to 60 s)" in line
        assert waiter.poll() is None  # still waiting
        release.write_text("go")
        out, err = first.communicate(timeout=60)
        assert first.returncode == 0, err
        assert "4 ran" in out
        rest, werr = waiter.communicate(timeout=60)
        assert waiter.returncode == 0, werr
        # the first run finished, so the waiter (same params) found everything cached
        assert "0 ran, 4 cached" in rest
    finally:
        release.write_text("go")
        for p in (first, waiter):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()


def test_kill_9_mid_stage_then_clean_rerun(proj):
    assert proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial").returncode == 0
    good = proj.parquet_bytes()
    manifest = (proj.data / "wb.lock.json").read_text()
    flag = proj.root / "started"
    victim = slow_run(proj, flag, 30, "--set", "make.n=300")
    wait_for(flag)
    os.kill(victim.pid, signal.SIGKILL)
    victim.communicate(timeout=30)
    assert victim.returncode == -signal.SIGKILL
    # nothing the killed run touched is trusted: old artifacts and manifest are intact
    assert proj.parquet_bytes() == good
    assert (proj.data / "wb.lock.json").read_text() == manifest
    # the lock died with the process; the interrupted change is rebuilt on the next run
    rerun = proj.wb(
        "pipeline",
        "--config",
        "toy.toml",
        "--executor",
        "serial",
        "--set",
        "make.n=300",
        "--lock-timeout",
        "0",
    )
    assert rerun.returncode == 0, rerun.stderr
    assert "make       ran (params changed: n)" in rerun.stdout
    entry = json.loads((proj.data / "wb.lock.json").read_text())["stages"]["make"]
    assert entry["outputs"]["raw"]["rows"] == 300
    assert not list(proj.data.rglob(".*.tmp-*")) and not (proj.data / ".staging").exists()


def test_kill_9_during_first_build_leaves_nothing_trusted(proj):
    flag = proj.root / "started"
    victim = slow_run(proj, flag, 30)
    wait_for(flag)
    os.kill(victim.pid, signal.SIGKILL)
    victim.communicate(timeout=30)
    st = proj.wb("status", "--config", "toy.toml")
    assert "make       stale (never built)" in st.stdout
    rerun = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert rerun.returncode == 0, rerun.stderr
    assert "4 ran, 0 cached" in rerun.stdout


def test_ctrl_c_mid_stage_exits_130_and_keeps_previous_state(proj):
    assert proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial").returncode == 0
    good = proj.parquet_bytes()
    flag = proj.root / "started"
    victim = slow_run(proj, flag, 30, "--set", "make.n=300")
    wait_for(flag)
    os.kill(victim.pid, signal.SIGINT)
    out, err = victim.communicate(timeout=30)
    assert victim.returncode == 130
    assert err.strip().splitlines()[-1].startswith("error: interrupted")
    assert "Traceback" not in err
    assert proj.parquet_bytes() == good


def marked_processes(mark: str) -> list[int]:
    """Pids of live processes whose environment carries ``WB_TEST_MARK=<mark>``."""
    needle = f"WB_TEST_MARK={mark}".encode()
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            env = (proc / "environ").read_bytes()
            state = (proc / "stat").read_bytes().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue
        if needle in env.split(b"\0") and state not in (b"Z", b"X"):
            pids.append(int(proc.name))
    return pids


def pool_run(proj, hold_dir, mark, *extra):
    hold_dir.mkdir()
    return proj.wb(
        "pipeline",
        "--config",
        "toy.toml",
        "--jobs",
        "2",
        "--set",
        "square.hold_s=60",
        "--set",
        f"square.hold_dir={hold_dir}",
        *extra,
        env={"WB_TEST_MARK": mark},
        background=True,
    )


def wait_for_workers(hold_dir, n, timeout_s=60.0):
    t0 = time.monotonic()
    while len(list(hold_dir.iterdir())) < n:
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"{n} workers did not start")
        time.sleep(0.05)


def survivors_after(mark, seconds):
    t_end = time.monotonic() + seconds
    alive = marked_processes(mark)
    while alive and time.monotonic() < t_end:
        time.sleep(0.1)
        alive = marked_processes(mark)
    return alive


def kill_all(pids):
    for pid in pids:  # only processes this test started (they carry its mark)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")
def test_kill_9_of_a_pool_run_leaves_no_worker_alive(proj):
    mark = uuid.uuid4().hex
    hold = proj.root / "hold"
    victim = pool_run(proj, hold, mark)
    alive = []
    try:
        wait_for_workers(hold, 2)  # both workers are inside a 60 s item
        assert len(marked_processes(mark)) >= 3  # wb, the forkserver, the workers
        os.kill(victim.pid, signal.SIGKILL)
        victim.communicate(timeout=30)
        alive = survivors_after(mark, 5.0)
        assert alive == [], f"still alive 5 s after kill -9 of wb: {alive}"
    finally:
        if victim.poll() is None:
            victim.kill()
            victim.communicate()
        kill_all(marked_processes(mark))


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")
def test_sigterm_unwinds_like_ctrl_c_and_exits_143(proj):
    assert proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial").returncode == 0
    good = proj.parquet_bytes()
    mark = uuid.uuid4().hex
    hold = proj.root / "hold"
    victim = pool_run(proj, hold, mark, "--set", "square.chunks=2")
    try:
        wait_for_workers(hold, 2)
        os.kill(victim.pid, signal.SIGTERM)
        out, err = victim.communicate(timeout=30)
        assert victim.returncode == 143, err
        lines = err.strip().splitlines()
        assert lines == [
            "error: terminated (SIGTERM); completed stages are kept, nothing half-written is"
            " trusted"
        ], err
        assert "square     FAILED" in out
        assert survivors_after(mark, 5.0) == []  # the pool was stopped, not waited for
    finally:
        if victim.poll() is None:
            victim.kill()
            victim.communicate()
        kill_all(marked_processes(mark))
    assert proj.parquet_bytes() == good
    assert not list(proj.data.rglob(".*.tmp-*")) and not (proj.data / ".staging").exists()
    # the lock was released: a run that refuses to wait gets it at once
    again = proj.wb(
        "pipeline", "--config", "toy.toml", "--executor", "serial", "--lock-timeout", "0"
    )
    assert again.returncode == 0, again.stderr
