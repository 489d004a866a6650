"""The network rig on loopback: round trip, watchdog, late/lost/stale accounting, a trial.

Servers are real (a `wb rig serve` subprocess for UDP, in-process threads for TCP), bounded
by ``max_duration_s``/``--duration`` so they stop by themselves; request loops are bounded.
"""

from __future__ import annotations

import math
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from workbench.rigs import net
from workbench.rigs.net import NetworkRig, RigServer
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import SimulatedBench

DT = 0.0005


@pytest.fixture(scope="module")
def udp_server():
    """`wb rig serve` in a subprocess on a free UDP port (watchdog 10 periods = 5 ms)."""
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", "rig", "serve"]
    cmd += ["--port", "0", "--watchdog-periods", "10", "--duration", "60", "--idle-exit", "30"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # "serving pft1110-sim on udp://127.0.0.1:PORT (...)"
        assert "udp://127.0.0.1:" in line, line + proc.stderr.read()
        port = int(line.split("udp://127.0.0.1:")[1].split()[0])
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def _thread_server(transport="tcp", watchdog=50, dt_s=DT, duration=20.0):
    bench = SimulatedBench(SimulatedBench().params.replace(dt_s=dt_s))
    srv = RigServer(bench, port=0, transport=transport, watchdog_periods=watchdog)
    srv.max_duration_s = duration
    return srv.start()


def _replay_locally(u, ticks, watchdog, seed=7):
    """Reproduce the server's real-time record in-process: a reply with ``ticks = t`` means
    the rig first ran t - 1 missed periods holding the previous command (the safe command
    from the watchdog-th missed period on), then applied the new one (hw/README.md)."""
    local = SimulatedBench()
    y0 = local.reset(seed)
    held, out = 0.0, []
    for uk, tk in zip(u, ticks, strict=True):
        for m in range(tk - 1):
            local.step(held if m < watchdog - 1 else local.limits.safe_u_V)
        out.append(local.step(uk))
        held = uk
    return y0, np.array(out)


def _trial_equal_to_local(rig, n=200):
    """Step a sine through ``rig``; the readings equal the in-process simulator's bitwise
    (replaying any late ticks the reply reported)."""
    u = 8 * np.sin(np.arange(n) * 0.05)
    y0 = rig.reset(7)
    rig.ticks.clear()
    y = np.array([rig.step(x) for x in u])
    stats = rig.server_stats()
    assert stats["steps"] == n and stats["lost_packets"] == 0
    assert stats["late_packets"] == sum(t > 1 for t in rig.ticks)
    l0, yl = _replay_locally(u, rig.ticks, rig.watchdog_periods)
    assert y0 == l0
    assert y.tobytes() == yl.tobytes()
    return True


def test_udp_round_trip_matches_local_simulator(udp_server):
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        assert isinstance(rig, Rig)
        assert rig.dt_s == DT and rig.limits.offset_V == 30.0 and rig.watchdog_periods == 10
        assert rig.describe()["server"]["rig"] == "SimulatedBench"
        assert _trial_equal_to_local(rig)
        rtt = np.array(rig.rtt_ns) * 1e-9
        assert np.median(rtt) < 5 * DT  # paced: about one period per step


def test_tcp_round_trip_matches_local_simulator():
    srv = _thread_server("tcp")
    try:
        with NetworkRig("127.0.0.1", srv.address[1], "tcp") as rig:
            assert _trial_equal_to_local(rig)
            rig.step(500.0)  # clipped at the rig boundary
            assert rig.last_step.clipped and rig.last_step.v_abs_V == 150.0
    finally:
        srv.stop()


def test_watchdog_drives_safe_voltage(udp_server):
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        rig.reset(0)
        for _ in range(20):
            rig.step(40.0)
        assert abs(rig.last_step.v_abs_V - 70.0) < 0.01
        before = rig.server_stats()["watchdog_trips"]  # a loaded machine may trip it earlier
        time.sleep(0.05)  # 100 periods of silence > 10-period watchdog
        st = rig.server_stats()
        assert st["watchdog_trips"] == before + 1
        assert st["state"] == "safe"
        assert abs(st["v_abs_V"] - 30.0) < 0.01  # the offset: u = 0
        assert st["missed_ticks"] >= 10
        # the rig works again afterwards
        rig.step(1.0)
        assert abs(rig.last_step.v_abs_V - 31.0) < 0.01


def test_late_packets_are_counted_and_flagged():
    srv = _thread_server("tcp", watchdog=200)  # 100 ms watchdog: lateness without a trip
    try:
        with NetworkRig("127.0.0.1", srv.address[1], "tcp") as rig:
            rig.reset(0)
            for _ in range(5):
                rig.step(0.0)
            base = rig.server_stats()
            time.sleep(0.01)  # ~20 periods late
            rig.step(1.0)
            assert rig.ticks[-1] > 5
            assert rig.last_status & net.ST_LATE
            st = rig.server_stats()
            assert st["late_packets"] == base["late_packets"] + 1
            assert st["missed_ticks"] >= base["missed_ticks"] + 5
            assert st["watchdog_trips"] == 0
    finally:
        srv.stop()


def test_command_after_watchdog_stop_is_not_late():
    """The STEP that restarts a clock stopped by the watchdog is applied at the first tick of
    the new grid: its reply covers the ticks run before the stop (for the replay) but it is
    neither flagged late nor counted in ``late_packets``."""
    srv = _thread_server("tcp", watchdog=20)
    try:
        with NetworkRig("127.0.0.1", srv.address[1], "tcp") as rig:
            y0 = rig.reset(7)
            u = [2.0, 3.0, 4.0, 5.0, 6.0]
            y = [rig.step(x) for x in u]
            for _ in range(100):  # bounded: wait for the watchdog to stop the clock
                time.sleep(0.01)
                base = rig.server_stats()
                if base["state"] == "safe":
                    break
            assert base["state"] == "safe" and base["watchdog_trips"] >= 1
            u.append(1.0)
            y.append(rig.step(1.0))
            assert rig.ticks[-1] == 1 + rig.watchdog_periods  # ran before the stop
            assert not rig.last_status & net.ST_LATE
            st = rig.server_stats()
            assert st["late_packets"] == base["late_packets"]
            assert st["late_packets"] == sum(t > 1 for t in rig.ticks[:-1])
            l0, yl = _replay_locally(u, rig.ticks, rig.watchdog_periods)
            assert y0 == l0
            assert np.array(y).tobytes() == yl.tobytes()
    finally:
        srv.stop()


def _raw_udp(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect(("127.0.0.1", port))
    s.settimeout(1.0)
    return s


def _reply(sock):
    data = sock.recv(70000)
    mtype, _, seq, n = net.unpack_header(data)
    return mtype, seq, data[net.HEADER_SIZE : net.HEADER_SIZE + n]


def test_sequence_gaps_duplicates_and_bad_messages(udp_server):
    s = _raw_udp(udp_server)
    try:
        s.send(net.pack(net.RESET, 1, net.RESET_REQ.pack(0)))
        assert _reply(s)[0] == net.RESET | net.REPLY
        s.send(net.pack(net.STEP, 4, net.STEP_REQ.pack(2.0)))  # seq 2, 3 never sent
        t, seq, body = _reply(s)
        assert t == net.STEP | net.REPLY and seq == 4
        first = net.STEP_ACK.unpack(body)
        s.send(net.pack(net.STEP, 4, net.STEP_REQ.pack(2.0)))  # a retransmission
        t, seq, body = _reply(s)
        dup = net.STEP_ACK.unpack(body)
        assert dup[4] & net.ST_DUPLICATE and dup[:3] == first[:3]
        s.send(net.pack(net.STATS, 5))
        vals = net.STATS_ACK.unpack(_reply(s)[2])
        st = dict(zip(net.STATS_FIELDS, vals[:7], strict=True))
        assert st["lost_packets"] == 2 and st["stale_packets"] == 1 and st["steps"] == 1
        # malformed: bad magic, wrong size, NaN command
        s.send(b"XXXX" + bytes(12))
        t, _, body = _reply(s)
        assert t == net.ERROR and struct.unpack_from("<H", body)[0] == net.E_BAD_MESSAGE
        s.send(net.pack(net.STEP, 6, b"\x00" * 3))
        assert _reply(s)[0] == net.ERROR
        s.send(net.pack(net.STEP, 7, net.STEP_REQ.pack(math.nan)))
        t, _, body = _reply(s)
        assert t == net.ERROR and struct.unpack_from("<H", body)[0] == net.E_REFUSED
        s.send(net.pack(net.STATS, 8))
        vals = net.STATS_ACK.unpack(_reply(s)[2])
        assert abs(vals[7] - 30.0) < 0.01  # refused command -> safe voltage
    finally:
        s.close()


def test_non_finite_command_through_client_goes_safe(udp_server):
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        rig.reset(0)
        rig.step(50.0)
        with pytest.raises(ValueError, match="^u_V"):
            rig.step(math.inf)
        assert rig.last_step.safe and rig.last_step.v_abs_V == 30.0
        assert abs(rig.server_stats()["v_abs_V"] - 30.0) < 0.01


def test_whole_short_trial_over_the_network(udp_server):
    """A closed loop (§3.4 PI controller, ERRATA 4) through workbench.trials.run_trial."""
    from workbench.controllers.pi import PIController
    from workbench.signals import reference
    from workbench.trials import run_trial

    ref = reference("yd1", duration_s=0.5)
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        res = run_trial(rig, PIController(), ref, seed=0)
        st = rig.server_stats()
    assert res.status == "ok", res.reason
    assert len(res.trace) == len(ref) and st["steps"] == len(ref)
    e_net = np.abs(res.trace["e_um"].to_numpy()[len(ref) // 2 :]).max()
    if all(k == 1 for k in rig.ticks):
        # 10 % of the 10 µm amplitude. Only for an on-time run: a late reply holds the command
        # (after 10 periods the safe offset), which on the 0.013 ms default driver moves the
        # stage at once; the replay below checks such a run bitwise instead.
        assert e_net < 1.0
    # the trace is the in-process simulator's, replaying any late ticks the replies reported
    u = res.trace["u_V"].to_numpy()
    y0, y = _replay_locally(u, rig.ticks, rig.watchdog_periods, seed=0)
    y_net = res.trace["y_um"].to_numpy()
    assert y_net[0] == y0
    assert y_net[1:].tobytes() == y[:-1].tobytes()
    if all(k == 1 for k in rig.ticks):  # no late tick: exactly the in-process trial
        local = run_trial(SimulatedBench(), PIController(), ref, seed=0)
        np.testing.assert_array_equal(res.trace["y_um"], local.trace["y_um"])


def test_loopback_only():
    with pytest.raises(ValueError, match="^host"):
        RigServer(SimulatedBench(), host="0.0.0.0", port=0)
    with pytest.raises(ValueError, match="^host"):
        NetworkRig("10.0.0.1", 47110)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "x"])
def test_bad_timeouts_and_durations_name_the_argument(bad):
    with pytest.raises(ValueError, match="^timeout_s:"):
        NetworkRig("127.0.0.1", 47110, "udp", timeout_s=bad)
    for name in ("max_duration_s", "idle_exit_s"):
        with pytest.raises(ValueError, match=f"^{name}:"):
            RigServer(SimulatedBench(), port=0, **{name: bad})


def test_server_stops_by_itself_and_leaves_rig_safe():
    bench = SimulatedBench()
    srv = RigServer(bench, port=0, transport="udp", idle_exit_s=0.2)
    bench.step(60.0)
    t0 = time.perf_counter()
    stats = srv.serve()
    assert time.perf_counter() - t0 < 2.0
    assert stats["steps"] == 0
    assert bench.last_step.v_abs_V == 30.0 and bench.last_step.safe


def test_client_times_out_when_no_server():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a port nobody answers on
    port = s.getsockname()[1]
    try:
        t0 = time.perf_counter()
        with pytest.raises((TimeoutError, ConnectionError)):
            NetworkRig("127.0.0.1", port, "udp", timeout_s=0.05, retries=2)
        assert time.perf_counter() - t0 < 1.0
    finally:
        s.close()


def test_cli_serve_refuses_other_hosts():
    from click.testing import CliRunner

    from workbench.cli import main

    res = CliRunner().invoke(main, ["rig", "serve", "--host", "0.0.0.0", "--duration", "1"])
    assert res.exit_code != 0
    assert "127.0.0.1 only" in res.output and "Traceback" not in res.output
