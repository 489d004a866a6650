"""Session ownership on the bench protocol (hw/README.md "Sessions", issue 11 item 1).

Only the owner of the session drives the rig. A second socket's STEP (even one carrying the
owner's token), malformed datagrams, a stranger's HELLO and a flood of junk from another
socket change neither the owner's applied commands nor where replies go: the owner's trial
completes and its readings equal the in-process simulator's for the owner's own commands,
and the server's foreign and malformed counters are exact. All on loopback, bounded in time;
assertions are functional facts, not timings. Every test runs against both servers, the
Python one (`wb rig serve`) and the C reference server (hw/bench-server).
"""

from __future__ import annotations

import os
import socket
import time

import numpy as np
import pytest
from net_servers import (
    SERVER_KINDS,
    assert_documented_accounting,
    local_plant,
    replay_locally,
    serve,
)

from workbench.rigs import net
from workbench.rigs.net import NetworkRig, RigError

N_STEPS = 200


@pytest.fixture(scope="module", params=SERVER_KINDS)
def udp_port(request):
    served = serve(request.param, "udp", watchdog=10, duration=90)
    try:
        yield served.port
    finally:
        served.stop()


def _stranger(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect(("127.0.0.1", port))
    return s


def _nothing_received(sock, wait_s=0.2) -> bool:
    sock.settimeout(wait_s)
    try:
        sock.recv(70000)
    except TimeoutError:
        return True
    return False


def _owner_trial(rig, between):
    """Run the owner's trial, calling ``between(k)`` before its k-th step; check that the
    readings are the simulator's for the owner's commands (replaying reported late ticks)."""
    u = 8 * np.sin(np.arange(N_STEPS) * 0.05)
    y0 = rig.reset(7)
    y = []
    for k, x in enumerate(u):
        between(k)
        y.append(rig.step(float(x)))
        assert rig.last_step.u_cmd_V == float(x)  # the reply is for the owner's command
    stats = rig.server_stats()
    l0, yl = replay_locally(u, rig.ticks, rig.watchdog_periods, plant=local_plant(rig))
    assert y0 == l0 and np.array(y).tobytes() == yl.tobytes()
    assert stats["steps"] == N_STEPS and stats["lost_packets"] == 0
    assert_documented_accounting(rig, stats)
    return stats


def test_second_sockets_step_is_dropped_and_counted(udp_port):
    stranger = _stranger(udp_port)
    sent = 0
    with NetworkRig("127.0.0.1", udp_port) as rig:

        def intrude(k):
            nonlocal sent
            if k % 20 == 10:  # 140 V absolute, with a guessed, a zero and the real token
                for tok in (0, 0x1234, rig._token):
                    seq = rig._seq + 1  # even the owner's next sequence number
                    stranger.send(net.pack(net.STEP, seq, net.STEP_REQ.pack(110.0), tok))
                    sent += 1

        stats = _owner_trial(rig, intrude)
        assert stats["foreign_packets"] == sent == 30
        assert stats["malformed_packets"] == 0
    assert _nothing_received(stranger)  # the stranger never got a reply
    stranger.close()


def test_malformed_datagrams_are_dropped_and_counted(udp_port):
    stranger = _stranger(udp_port)
    junk = [b"", b"PZRG", b"XXXX" + bytes(20), net.pack(net.STEP, 1, net.STEP_REQ.pack(1.0))[:-1]]
    junk.append(net.HEADER.pack(net.MAGIC, 1, net.STEP, 0, 1, 8, 0) + bytes(8))  # version 1
    with NetworkRig("127.0.0.1", udp_port) as rig:

        def garble(k):
            if k in (50, 150):
                for j in junk:
                    stranger.send(j)
                    rig._sock.send(j)  # from the owner's own address too

        stats = _owner_trial(rig, garble)
        assert stats["malformed_packets"] == 4 * len(junk)
        assert stats["foreign_packets"] == 0
    assert _nothing_received(stranger)
    stranger.close()


def test_strangers_hello_gets_busy_and_changes_nothing(udp_port):
    stranger = _stranger(udp_port)
    stranger.settimeout(2.0)
    with NetworkRig("127.0.0.1", udp_port) as rig:
        busy = []

        def knock(k):
            if k == 100:
                stranger.send(net.pack(net.HELLO, 1))
                mtype, seq, tok, body = net.unpack_datagram(stranger.recv(70000))
                busy.append((mtype, seq, tok, net.parse_error(body)[0]))
                with pytest.raises(RigError) as exc:
                    NetworkRig("127.0.0.1", udp_port, timeout_s=2.0)
                busy.append(exc.value.code)

        stats = _owner_trial(rig, knock)
        assert busy == [(net.ERROR, 1, 0, net.E_BUSY), net.E_BUSY]
        assert stats["foreign_packets"] == 2
    stranger.close()
    with NetworkRig("127.0.0.1", udp_port) as again:  # CLOSE ended the session: free again
        assert again.server_stats()["state"] in ("idle", "running", "safe")


def test_junk_flood_from_another_socket(udp_port):
    """Bursts of random bytes and well-formed foreign requests between every owner step:
    each is counted exactly (a burst fits the socket buffer, so the kernel drops none)."""
    stranger = _stranger(udp_port)
    rng = np.random.default_rng(0)
    sent = {"foreign": 0, "malformed": 0}
    with NetworkRig("127.0.0.1", udp_port) as rig:

        def flood(k):
            for _ in range(25):
                stranger.send(b"J" + rng.bytes(int(rng.integers(0, 64))))  # never the magic
                tok = int(rng.integers(1, 2**63))
                stranger.send(net.pack(int(rng.choice(net.REQUEST_TYPES[1:])), k, bytes(8), tok))
            sent["malformed"] += 25
            sent["foreign"] += 25

        stats = _owner_trial(rig, flood)
    assert stats["malformed_packets"] == sent["malformed"] == N_STEPS * 25
    assert stats["foreign_packets"] == sent["foreign"] == N_STEPS * 25
    assert _nothing_received(stranger)
    stranger.close()


@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_silent_owner_expires_then_a_new_hello_opens_a_session(kind, tmp_path):
    log_file = tmp_path / "rig.log"
    served = serve(
        kind, "udp", watchdog=10, session_timeout=0.5, duration=20,
        extra=("--log", str(log_file)),
    )  # fmt: skip
    try:
        old = NetworkRig("127.0.0.1", served.port, timeout_s=0.2, retries=0)
        old.reset(0)
        for _ in range(10):
            old.step(40.0)
        new = None
        for _ in range(40):  # bounded: the session expires 0.5 s after the owner fell silent
            time.sleep(0.05)
            try:
                new = NetworkRig("127.0.0.1", served.port, timeout_s=1.0)
                break
            except RigError as exc:
                assert exc.code == net.E_BUSY
        assert new is not None
        st = new.server_stats()  # counters since the old owner's RESET
        # the watchdog drove the safe voltage before the session expired (a loaded machine
        # may also have tripped it between the old owner's steps)
        assert st["watchdog_trips"] >= 1 and abs(st["v_abs_V"] - 30.0) < 0.01
        new.reset(0)
        with pytest.raises(TimeoutError):  # the old owner's request is foreign now
            old.step(1.0)
        assert new.server_stats()["foreign_packets"] == 1
        new.close()
    finally:
        err = served.stop()
    events = [line.split("rig-server: ", 1)[1] for line in err.splitlines() if "rig-server" in line]
    assert events[0].startswith("start: udp://127.0.0.1:")
    assert any(e.startswith("watchdog trip") for e in events)
    assert sum(e.startswith("session open") for e in events) == 2
    assert any(e.startswith("session close: expired") for e in events)
    assert any(e.startswith("foreign traffic") for e in events)
    assert events[-1].startswith("stop: ")
    assert log_file.read_text().splitlines() == [
        ln for ln in err.splitlines() if "rig-server" in ln
    ]


# --------------------------------------------------------------------------- TCP
@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_tcp_second_client_gets_busy(kind):
    served = serve(kind, "tcp", watchdog=50, duration=20)
    try:
        with NetworkRig("127.0.0.1", served.port, "tcp") as owner:
            owner.reset(0)
            owner.step(1.0)
            with pytest.raises(RigError) as exc:
                NetworkRig("127.0.0.1", served.port, "tcp", timeout_s=2.0)
            assert exc.value.code == net.E_BUSY
            owner.step(2.0)
            assert owner.last_step.u_cmd_V == 2.0
            assert owner.server_stats()["foreign_packets"] == 1
    finally:
        served.stop()


@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_tcp_idle_owner_times_out(kind):
    served = serve(kind, "tcp", watchdog=50, session_timeout=0.3, duration=20)
    try:
        idle = NetworkRig("127.0.0.1", served.port, "tcp", timeout_s=2.0)
        idle.reset(0)
        idle.step(10.0)
        new = None
        for _ in range(40):  # bounded
            time.sleep(0.05)
            try:
                new = NetworkRig("127.0.0.1", served.port, "tcp", timeout_s=2.0)
                break
            except RigError as exc:
                assert exc.code == net.E_BUSY
        assert new is not None
        assert abs(new.server_stats()["v_abs_V"] - 30.0) < 0.01
        with pytest.raises(ConnectionError):
            idle.step(1.0)
        new.close()
    finally:
        log = served.stop()
    assert "session close: expired" in log


@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_tcp_malformed_header_drives_safe_voltage_at_once(kind):
    served = serve(kind, "tcp", watchdog=4000, duration=20)  # 2 s: not the watchdog's doing
    try:
        owner = NetworkRig("127.0.0.1", served.port, "tcp", timeout_s=2.0)
        owner.reset(0)
        owner.step(50.0)
        assert owner.last_step.v_abs_V == 80.0
        owner._sock.sendall(b"XXXX" + bytes(20))
        with pytest.raises((RigError, ConnectionError)):
            owner.step(50.0)
        with NetworkRig("127.0.0.1", served.port, "tcp", timeout_s=2.0) as new:
            st = new.server_stats()
        assert abs(st["v_abs_V"] - 30.0) < 0.01
        assert st["watchdog_trips"] == 0 and st["malformed_packets"] == 1
        owner.close()
    finally:
        log = served.stop()
    assert "session close: malformed header" in log


def test_absurd_settings_get_one_line():
    from click.testing import CliRunner

    from workbench.cli import main

    for args in (
        ["--watchdog-periods", "5000000000"],
        ["--watchdog-periods", "0"],
        ["--watchdog-periods", "40000", "--session-timeout", "1"],
        ["--session-timeout", "-1"],
        ["--log", os.devnull + "/x"],
    ):
        res = CliRunner().invoke(main, ["rig", "serve", "--port", "0", "--duration", "1", *args])
        assert res.exit_code == 1, args
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output
        assert "Traceback" not in res.output
