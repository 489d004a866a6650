"""The network rig on loopback: round trip, watchdog, late/lost/stale accounting, a trial.

Servers are real and bounded by ``--duration``/``max_duration_s``, so they stop by themselves:
subprocesses of both kinds (`wb rig serve` and the C reference server, hw/bench-server) for
the protocol tests, in-process threads for the pacing details of the Python server. Request
loops are bounded.
Assertions are functional facts of hw/README.md, never timings: on a loaded machine any
reply may be late or follow a watchdog stop, so the tests assert the documented accounting
(late + restarts = replies with ticks > 1) and replay whatever the replies reported.
"""

from __future__ import annotations

import math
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
from workbench.rigs.net import EventLog, NetworkRig, RigServer
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import SimulatedBench

DT = 0.0005


#: What each server says it serves in its HELLO description (the only difference a client
#: can see).
DESCRIBED_RIG = {"python": "SimulatedBench", "c": "bench-server"}


@pytest.fixture(scope="module", params=SERVER_KINDS)
def udp_served(request):
    """A server (`wb rig serve`, or the C bench server) on a free UDP port, watchdog 10
    periods = 5 ms."""
    served = serve(request.param, "udp", watchdog=10, duration=90)
    try:
        yield served
    finally:
        served.stop()


@pytest.fixture
def udp_server(udp_served):
    return udp_served.port


def _thread_server(transport="tcp", watchdog=50, dt_s=DT, duration=20.0, **kw):
    bench = SimulatedBench(SimulatedBench().params.replace(dt_s=dt_s))
    srv = RigServer(
        bench, port=0, transport=transport, watchdog_periods=watchdog, log=EventLog(()), **kw
    )
    srv.max_duration_s = duration
    return srv.start()


def _trial_equal_to_local(rig, n=200):
    """Step a sine through ``rig``; the readings equal the in-process plant's bitwise
    (replaying any late ticks the reply reported)."""
    u = 8 * np.sin(np.arange(n) * 0.05)
    y0 = rig.reset(7)
    rig.ticks.clear()
    y = np.array([rig.step(x) for x in u])
    stats = rig.server_stats()
    assert stats["steps"] == n and stats["lost_packets"] == 0
    assert_documented_accounting(rig, stats)
    l0, yl = replay_locally(u, rig.ticks, rig.watchdog_periods, plant=local_plant(rig))
    assert y0 == l0
    assert y.tobytes() == yl.tobytes()
    return True


def test_udp_round_trip_matches_local_simulator(udp_served):
    with NetworkRig("127.0.0.1", udp_served.port, "udp") as rig:
        assert isinstance(rig, Rig)
        assert rig.dt_s == DT and rig.limits.offset_V == 30.0 and rig.watchdog_periods == 10
        assert rig.describe()["server"]["rig"] == DESCRIBED_RIG[udp_served.kind]
        assert _trial_equal_to_local(rig)
        assert len(rig.rtt_ns) == 200 and sum(rig.ticks) <= rig.server_stats()["ticks"]


@pytest.mark.parametrize("kind", SERVER_KINDS)
def test_tcp_round_trip_matches_local_simulator(kind):
    served = serve(kind, "tcp", watchdog=50, duration=30)
    try:
        with NetworkRig("127.0.0.1", served.port, "tcp") as rig:
            assert rig.describe()["server"]["rig"] == DESCRIBED_RIG[kind]
            assert _trial_equal_to_local(rig)
            rig.step(500.0)  # clipped at the rig boundary
            assert rig.last_step.clipped and rig.last_step.v_abs_V == 150.0
    finally:
        served.stop()


def test_watchdog_drives_safe_voltage(udp_server):
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        rig.reset(0)
        for _ in range(20):
            rig.step(40.0)
        assert abs(rig.last_step.v_abs_V - 70.0) < 0.01
        time.sleep(0.05)  # 100 periods of silence > 10-period watchdog
        st = rig.server_stats()
        # a loaded machine may trip it between steps too; each such trip stopped the clock,
        # so the next step was a restart: exactly one trip more than restarts (the silence)
        restarts = sum(bool(s & net.ST_RESTART) for s in rig.statuses)
        assert st["watchdog_trips"] == restarts + 1
        assert st["state"] == "safe"
        assert abs(st["v_abs_V"] - 30.0) < 0.01  # the offset: u = 0
        assert st["missed_ticks"] >= 10
        # the rig works again afterwards
        rig.step(1.0)
        assert abs(rig.last_step.v_abs_V - 31.0) < 0.01


def test_safe_stops_the_clock_at_the_safe_voltage_and_the_next_step_starts_afresh(udp_server):
    """hw/README.md: SAFE while the clock runs is applied at the next tick (with the clock
    stopped, at once: a loaded machine may let the watchdog stop it first); either way the
    drive is the safe voltage, the clock is stopped, no STEP was applied for it, and the next
    STEP starts the clock afresh (ticks = 1, not a restart)."""
    with NetworkRig("127.0.0.1", udp_server, "udp") as rig:
        rig.reset(0)
        for _ in range(20):
            rig.step(40.0)
        v = rig.go_safe()
        st = rig.server_stats()
        assert abs(v - 30.0) < 0.01 and abs(st["v_abs_V"] - 30.0) < 0.01
        assert st["state"] == "idle" and st["steps"] == 20
        rig.step(1.0)
        assert rig.ticks[-1] == 1 and not rig.statuses[-1] & (net.ST_RESTART | net.ST_LATE)
        assert abs(rig.last_step.v_abs_V - 31.0) < 0.01


def test_every_tick_moves_the_grid_by_exactly_one_period():
    """hw/README.md "Pacing": ticks at t0 + j·dt, j = 1, 2, ...: an applied command and a
    missed tick each advance the grid by one period (driven tick by tick, no sockets)."""
    replies = []
    bench = net.PacedBench(
        SimulatedBench(), 1000, 10.0, EventLog(()), lambda t, q, p: replies.append((t, q))
    )
    bench.handle(net.RESET, 1, net.RESET_REQ.pack(0))
    bench.handle(net.STEP, 2, net.STEP_REQ.pack(1.0))  # starts the clock
    t1 = bench.t_next
    for k in range(1, 6):
        if k % 2:
            bench.handle(net.STEP, 2 + k, net.STEP_REQ.pack(1.0))
        bench.tick()
        # 1 ns: far below the period, above the rounding of a monotonic clock's seconds
        # (one ulp of t is ~4e-12 s after a few hours of uptime)
        assert bench.t_next == pytest.approx(t1 + k * DT, abs=1e-9)
    assert bench.stats.ticks == 5 and bench.stats.steps == 3 and bench.stats.missed_ticks == 2
    assert [t for t, _ in replies] == [net.RESET | net.REPLY] + [net.STEP | net.REPLY] * 3


def test_late_packets_are_counted_and_flagged():
    srv = _thread_server("tcp", watchdog=4000)  # 2 s watchdog: lateness without a trip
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
            assert rig.last_status & net.ST_RESTART
            st = rig.server_stats()
            assert st["late_packets"] == base["late_packets"]
            assert st["restarts"] == base["restarts"] + 1
            assert_documented_accounting(rig, st)
            l0, yl = replay_locally(u, rig.ticks, rig.watchdog_periods)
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
    """(type, seq, token, payload) of the next datagram."""
    return net.unpack_datagram(sock.recv(70000))


def _no_reply(sock, wait_s=0.2):
    sock.settimeout(wait_s)
    try:
        return sock.recv(70000) is None
    except TimeoutError:
        return True
    finally:
        sock.settimeout(1.0)


def _raw_stats(sock, seq, token):
    sock.send(net.pack(net.STATS, seq, token=token))
    t, _, _, body = _reply(sock)
    assert t == net.STATS | net.REPLY
    vals = net.STATS_ACK.unpack(body)
    n = len(net.STATS_FIELDS)
    return dict(zip(net.STATS_FIELDS, vals[:n], strict=True)) | {"v_abs_V": vals[n]}


def test_sequence_gaps_duplicates_and_bad_messages(udp_server):
    s = _raw_udp(udp_server)
    try:
        s.send(net.pack(net.HELLO, 1))
        t, seq, tok, _ = _reply(s)
        assert t == net.HELLO | net.REPLY and seq == 1 and tok != 0
        s.send(net.pack(net.RESET, 2, net.RESET_REQ.pack(0), tok))
        assert _reply(s)[0] == net.RESET | net.REPLY
        s.send(net.pack(net.STEP, 5, net.STEP_REQ.pack(2.0), tok))  # seq 3, 4 never sent
        t, seq, rtok, body = _reply(s)
        assert t == net.STEP | net.REPLY and seq == 5 and rtok == tok
        first = net.STEP_ACK.unpack(body)
        s.send(net.pack(net.STEP, 5, net.STEP_REQ.pack(2.0), tok))  # a retransmission
        dup = net.STEP_ACK.unpack(_reply(s)[3])
        assert dup[4] & net.ST_DUPLICATE and dup[:3] == first[:3]
        st = _raw_stats(s, 6, tok)
        assert st["lost_packets"] == 2 and st["stale_packets"] == 1 and st["steps"] == 1
        # malformed headers are dropped unanswered, even from the owner's address
        s.send(b"XXXX" + bytes(20))
        s.send(net.pack(net.STEP, 7, net.STEP_REQ.pack(1.0), tok)[:-1])  # size != 24 + length
        assert _no_reply(s)
        # the owner's well-framed but wrong requests are answered with an ERROR
        s.send(net.pack(net.STEP, 8, b"\x00" * 3, tok))
        t, _, _, body = _reply(s)
        assert t == net.ERROR and net.parse_error(body)[0] == net.E_BAD_MESSAGE
        s.send(net.pack(net.STEP, 9, net.STEP_REQ.pack(math.nan), tok))
        t, _, _, body = _reply(s)
        assert t == net.ERROR and net.parse_error(body)[0] == net.E_REFUSED
        st = _raw_stats(s, 10, tok)
        assert abs(st["v_abs_V"] - 30.0) < 0.01  # refused command -> safe voltage
        assert st["malformed_packets"] == 3 and st["foreign_packets"] == 0
        s.send(net.pack(net.CLOSE, 11, token=tok))
        assert _reply(s)[0] == net.CLOSE | net.REPLY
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
    python_server = rig.server_describe["rig"] == DESCRIBED_RIG["python"]
    e_net = np.abs(res.trace["e_um"].to_numpy()[len(ref) // 2 :]).max()
    if python_server and all(k == 1 for k in rig.ticks):
        # The tracking claim is about the simulated PFT-1110 (not the C plant), and only for an
        # on-time run: a late reply holds the command (after 10 periods the safe offset), which
        # on the 0.013 ms default driver moves the stage at once; the replay below checks such
        # a run bitwise instead. 1 µm = 10 % of the 10 µm amplitude.
        assert e_net < 1.0
    # the trace is the in-process simulator's, replaying any late ticks the replies reported
    u = res.trace["u_V"].to_numpy()
    y0, y = replay_locally(u, rig.ticks, rig.watchdog_periods, seed=0, plant=local_plant(rig))
    y_net = res.trace["y_um"].to_numpy()
    assert y_net[0] == y0
    assert y_net[1:].tobytes() == y[:-1].tobytes()
    if python_server and all(k == 1 for k in rig.ticks):  # exactly the in-process trial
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
