"""Real ``wb`` subprocesses: two runs at once, and ``kill -9`` in the middle of a stage."""

from __future__ import annotations

import json
import os
import signal
import time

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
