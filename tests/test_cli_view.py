"""``wb view``: the viewer listens on 127.0.0.1 unless told otherwise; no display means a
one-line pointer to ``--web`` (issue 11 item 8). The web viewer is the real ``rerun``
process, stopped as soon as its sockets are seen; ports are free ones."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rerun as rr
from click.testing import CliRunner

from workbench.cli import main


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "recording.rrd"
    rec = rr.RecordingStream("wb_view_test")
    rec.save(str(path))
    rec.log("y_um", rr.Scalars(1.0))
    rec.flush()
    rec.disconnect()
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp) listening on ``port``."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            addr, hexport = fields[1].rsplit(":", 1)
            if fields[3] == "0A" and int(hexport, 16) == port:
                out.add(addr)
    return out


def test_no_display_points_to_web(recording, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = CliRunner().invoke(main, ["view", str(recording)])
    assert res.exit_code == 1
    assert "--web" in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_bad_bind_address_is_one_line(recording):
    res = CliRunner().invoke(main, ["view", str(recording), "--web", "--bind", "everywhere"])
    assert res.exit_code == 2 and "must be an IP address" in res.output


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun executable is not installed")
def test_web_viewer_listens_on_loopback_only(recording):
    grpc, web = _free_port(), _free_port()
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", "view"]
    cmd += [str(recording), "--web", "--port", str(grpc), "--web-port", str(web)]
    # its own process group, so the rerun process it starts is stopped with it
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        seen = {}
        for _ in range(200):  # bounded: up to 20 s for the viewer to bind both ports
            seen = {p: _listening(p) for p in (grpc, web)}
            if all(seen.values()):
                break
            time.sleep(0.1)
        assert seen[grpc] == {"0100007F"} and seen[web] == {"0100007F"}, seen
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
