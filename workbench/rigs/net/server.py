"""The bench server: one rig on ``127.0.0.1``, paced in real time, owned by one session.

Pacing (hw/README.md, "Pacing"): the server owns the sample clock. The first STEP after a
RESET (or after the clock stopped) starts it; at each tick t0 + j·dt the server applies the
pending command (or, if none arrived, holds the previous one and counts a missed tick),
advances the rig one period and answers the command. A command that arrives after the tick
it was due for is *late*: it is applied at the next tick and its reply says how many periods
the rig advanced (``ticks`` > 1). After ``watchdog_periods`` missed ticks in a row the server
drives the safe voltage, then stops the clock once the drive has reached it.

Sessions (hw/README.md, "Sessions"): HELLO opens a session and returns a random token; the
server then answers only the owner's address (UDP) or connection (TCP) carrying that token.
Everything else is dropped before it touches any state, counted (``foreign_packets``,
``malformed_packets``) and logged (:mod:`.events`); a stranger's HELLO gets ERROR "busy". A
session whose owner is silent for ``session_timeout_s`` expires.
"""

from __future__ import annotations

import json
import math
import secrets
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from workbench.rigs.net.events import DroppedTraffic, EventLog
from workbench.rigs.net.wire import (
    CLOSE,
    DEFAULT_PORT,
    E_BAD_MESSAGE,
    E_BUSY,
    E_REFUSED,
    E_RIG,
    ERROR,
    HEADER_SIZE,
    HELLO,
    HELLO_ACK,
    LOOPBACK,
    MAX_DATAGRAM,
    REPLY,
    RESET,
    RESET_ACK,
    RESET_REQ,
    SAFE,
    SAFE_ACK,
    ST_CLIPPED,
    ST_DUPLICATE,
    ST_LATE,
    ST_RESTART,
    ST_SAFE,
    STATS,
    STATS_ACK,
    STATS_FIELDS,
    STEP,
    STEP_ACK,
    STEP_REQ,
    UINT32_MAX,
    check_loopback,
    error_payload,
    pack,
    seq_distance,
    unpack_datagram,
    unpack_header,
)
from workbench.rigs.protocol import Rig, check_command, json_ready
from workbench.validation import check_int, check_positive

#: The drive counts as "at the safe voltage" within this, V (covers the DAC step, 2.3 mV).
SAFE_TOL_V = 0.01
#: Default time an owner may stay silent before its session expires, s (hw/README.md).
SESSION_TIMEOUT_S = 10.0
#: At most this many datagrams are read per pass of the loop before the clock is checked.
DRAIN_BATCH = 256
#: UDP receive buffer asked for, bytes.
RCVBUF_BYTES = 1 << 22


@dataclass
class ServerStats:
    """Counters since the last RESET (hw/README.md, "Accounting")."""

    steps: int = 0
    ticks: int = 0
    late_packets: int = 0
    missed_ticks: int = 0
    lost_packets: int = 0
    stale_packets: int = 0
    watchdog_trips: int = 0
    restarts: int = 0
    foreign_packets: int = 0
    malformed_packets: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in STATS_FIELDS}


@dataclass
class Session:
    """The owner: its address (UDP) or connection (TCP), its token and when it last spoke."""

    token: int
    addr: tuple | None = None
    last_rx: float = 0.0


@dataclass
class _Connection:
    """The one accepted TCP connection (before and during its session)."""

    conn: socket.socket
    peer: str
    buf: bytearray = field(default_factory=bytearray)
    last_rx: float = 0.0


def _source(addr: tuple | None) -> str:
    return "?" if addr is None else f"{addr[0]}:{addr[1]}"


class RigServer:
    """Serve ``rig`` on 127.0.0.1 over UDP or TCP, paced at ``rig.dt_s``, to one session.

    Parameters
    ----------
    rig : Rig
        The rig to serve (the simulator by default in ``wb rig serve``).
    host : str
        Must be ``127.0.0.1`` (or ``localhost``); anything else raises ``ValueError``.
    port : int
        Port; 0 picks a free one (see :attr:`address`).
    transport : {"udp", "tcp"}
    watchdog_periods : int
        Missed ticks in a row after which the safe voltage is driven (1 … 2³²−1, and shorter
        than the session timeout).
    session_timeout_s : float
        Silence after which the owner's session expires (default 10 s).
    max_duration_s : float, optional
        Stop serving after this long (tests, benchmarks).
    idle_exit_s : float, optional
        Stop after this long without a message from a session.
    log : EventLog, optional
        Where events go (default: stderr only).
    """

    def __init__(
        self,
        rig: Rig,
        host: str = LOOPBACK,
        port: int = DEFAULT_PORT,
        transport: str = "udp",
        watchdog_periods: int = 20,
        *,
        session_timeout_s: float = SESSION_TIMEOUT_S,
        max_duration_s: float | None = None,
        idle_exit_s: float | None = None,
        log: EventLog | None = None,
    ) -> None:
        self.host = check_loopback(host)
        port = check_int(port, "port", minimum=0)
        if port > 65535:
            raise ValueError(f"port: must be <= 65535, got {port}")
        if transport not in ("udp", "tcp"):
            raise ValueError(f"transport: must be 'udp' or 'tcp', got {transport!r}")
        self.dt_s = float(rig.dt_s)
        self.session_timeout_s = check_positive(session_timeout_s, "session_timeout_s")
        self.watchdog_periods = _check_watchdog(watchdog_periods, self.dt_s, session_timeout_s)
        if max_duration_s is not None:
            max_duration_s = check_positive(max_duration_s, "max_duration_s")
        if idle_exit_s is not None:
            idle_exit_s = check_positive(idle_exit_s, "idle_exit_s")
        self.rig = rig
        self.transport = transport
        self.max_duration_s = max_duration_s
        self.idle_exit_s = idle_exit_s
        self.log = EventLog() if log is None else log
        self.dropped = DroppedTraffic(self.log)
        self.stats = ServerStats()
        kind = socket.SOCK_DGRAM if transport == "udp" else socket.SOCK_STREAM
        self._sock = socket.socket(socket.AF_INET, kind)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((self.host, port))
        if transport == "tcp":
            self._sock.listen(4)
        else:  # room for a burst of foreign datagrams (the kernel caps it at rmem_max)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self._sock.setblocking(False)
        self._session: Session | None = None
        self._conn: _Connection | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._describe = json.dumps(json_ready(rig.describe())).encode()
        self._reset_clock()
        self._last_seq: int | None = None
        self._held_u = 0.0
        self._last_reply: bytes | None = None
        self._last_step_seq: int | None = None
        self._stopped_by_watchdog = False
        self.final_stats: dict | None = None

    # ------------------------------------------------------------------ public
    @property
    def address(self) -> tuple[str, int]:
        """(host, port) actually bound."""
        return self._sock.getsockname()[:2]

    def start(self) -> RigServer:
        """Serve in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.serve, name="rig-server", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the loop to stop and wait for it (bounded by ``timeout_s``)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def serve(self) -> dict:
        """Run the loop until :meth:`stop`, ``max_duration_s`` or ``idle_exit_s``.

        Returns the final counters (also in :attr:`final_stats`). The rig is left at its
        safe voltage and the socket closed.
        """
        start = time.perf_counter()
        self._last_rx = start
        h, p = self.address
        self.log(
            f"start: {self.transport}://{h}:{p}, dt {self.dt_s} s, watchdog "
            f"{self.watchdog_periods} periods, session timeout {self.session_timeout_s} s"
        )
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                if self.max_duration_s is not None and now - start >= self.max_duration_s:
                    break
                if self.idle_exit_s is not None and now - self._last_rx >= self.idle_exit_s:
                    break
                self._expire(now)
                self.dropped.flush()
                timeout = max(0.0, self._t_next - now) if self._running else 0.02
                self._wait_and_read(min(timeout, 0.02))
                if self._running and time.perf_counter() >= self._t_next:
                    self._tick()
        finally:
            self._drive_safe_now()
            if self._session is not None:
                self._close_session("server stopping")
            self._drop_connection()
            self._sock.close()
            self.final_stats = self.stats.as_dict()
            self.log("stop: " + json.dumps(self.final_stats))
        return self.final_stats

    # ------------------------------------------------------------------ sessions
    def _open_session(self, addr: tuple | None) -> Session:
        token = 0
        while token == 0:  # 0 is "no session" on the wire
            token = secrets.randbits(64)
        self._session = Session(token=token, addr=addr, last_rx=time.perf_counter())
        peer = self._conn.peer if self._conn is not None else _source(addr)
        self.log(f"session open: {self.transport} {peer}")
        return self._session

    def _close_session(self, why: str) -> None:
        """End the session: safe voltage, clock stopped, nobody owns the rig."""
        self._drive_safe_now()
        self._reset_clock()
        self._session = None
        self.log(f"session close: {why}")

    def _expire(self, now: float) -> None:
        """Expire a silent owner (the watchdog drove the safe voltage long before)."""
        silent_since = None
        if self._session is not None:
            silent_since = self._session.last_rx
        elif self._conn is not None:
            silent_since = self._conn.last_rx
        if silent_since is None or now - silent_since < self.session_timeout_s:
            return
        why = f"expired after {self.session_timeout_s} s without a request"
        if self._session is not None:
            self._close_session(why)
        else:
            self.log(f"connection closed: {why}")
        self._drop_connection()

    def _drop(self, kind: str, source: str, reason: str) -> None:
        """Count and log a datagram or message that is not the owner's."""
        if kind == "foreign":
            self.stats.foreign_packets += 1
        else:
            self.stats.malformed_packets += 1
        self.dropped.count(kind, source, reason)

    # ------------------------------------------------------------------ clock
    def _reset_clock(self) -> None:
        self._running = False
        self._t0 = 0.0
        self._j = 0
        self._t_next = math.inf
        self._pending: tuple[int, float] | None = None
        self._missed_since_reply = 0
        self._restarted = False
        self._stopped_by_watchdog = False
        self._idle_ticks = 0
        self._safe_mode = False

    def _start_clock(self) -> None:
        # Ticks run before a watchdog stop stay in ``_missed_since_reply`` (the next reply's
        # ``ticks`` must cover them for a replay), but the command that restarts the clock
        # is applied at the first tick of the new grid: it is a restart, not late.
        self._restarted = self._stopped_by_watchdog
        self._stopped_by_watchdog = False
        self._running = True
        self._t0 = time.perf_counter()
        self._j = 1
        self._t_next = self._t0 + self.dt_s
        self._idle_ticks = 0
        self._safe_mode = False

    def _tick(self) -> None:
        st = self.stats
        st.ticks += 1
        if self._pending is not None:
            self._apply_pending()
        else:
            st.missed_ticks += 1
            self._missed_since_reply += 1
            self._idle_ticks += 1
            if self._idle_ticks == self.watchdog_periods:
                st.watchdog_trips += 1
                self._safe_mode = True
                self._held_u = self.rig.limits.safe_u_V
                self.log(
                    f"watchdog trip: {self.watchdog_periods} periods without a STEP, "
                    f"driving the safe voltage {self.rig.limits.safe_V} V"
                )
            try:
                self.rig.step(self._held_u)  # the DAC holds; the plant keeps evolving
            except Exception:
                self._drive_safe_now()
            if self._safe_mode and (
                abs(self.rig.last_step.v_abs_V - self.rig.limits.safe_V) <= SAFE_TOL_V
                or self._idle_ticks > self.watchdog_periods + 100_000
            ):
                self._running = False  # at the safe voltage: stop the clock
                self._stopped_by_watchdog = True
                self._t_next = math.inf
                return
        self._advance()

    def _apply_pending(self) -> None:
        st = self.stats
        seq, u = self._pending
        self._pending = None
        restarted, self._restarted = self._restarted, False
        self._held_u = u
        self._idle_ticks = 0
        self._safe_mode = False
        try:
            y = self.rig.step(u)
        except Exception as exc:  # the rig refused: report it, hold safe
            self._drive_safe_now()
            self._send(ERROR, seq, error_payload(E_RIG, f"rig: {exc}"))
            self._advance()
            return
        ticks = 1 + self._missed_since_reply
        self._missed_since_reply = 0
        status = 0
        if ticks > 1:  # every reply with ticks > 1 is either a restart or late
            if restarted:
                st.restarts += 1
                status |= ST_RESTART
            else:
                st.late_packets += 1
                status |= ST_LATE
        rec = self.rig.last_step
        if rec.clipped:
            status |= ST_CLIPPED
        if rec.safe:
            status |= ST_SAFE
        st.steps += 1
        payload = STEP_ACK.pack(y, rec.u_cmd_V, rec.v_abs_V, ticks, status, 0)
        self._last_reply = payload
        self._last_step_seq = seq
        self._send(STEP | REPLY, seq, payload)
        self._advance()

    def _advance(self) -> None:
        self._j += 1
        self._t_next = self._t0 + self._j * self.dt_s

    def _drive_safe_now(self) -> None:
        go_safe = getattr(self.rig, "go_safe", None)
        try:
            if callable(go_safe):
                go_safe()
            else:
                self.rig.step(self.rig.limits.safe_u_V)
        except Exception:
            pass
        self._held_u = self.rig.limits.safe_u_V

    # ------------------------------------------------------------------ transport
    def _wait_and_read(self, timeout: float) -> None:
        socks = [self._sock]
        if self._conn is not None:
            socks.append(self._conn.conn)
        try:
            ready, _, _ = select.select(socks, [], [], timeout)
        except (OSError, ValueError):
            return
        for s in ready:
            if self.transport == "udp":
                self._read_udp()
            elif s is self._sock:
                self._accept()
            else:
                self._read_tcp()

    def _read_udp(self) -> None:
        """Drain the socket without blocking (bounded per pass, so the clock keeps time)."""
        for _ in range(DRAIN_BATCH):
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._on_datagram(data, addr)

    def _on_datagram(self, data: bytes, addr: tuple) -> None:
        """Route one datagram: the owner's is handled; nothing else touches any state."""
        try:
            mtype, seq, token, payload = unpack_datagram(data)
        except ValueError as exc:
            self._drop("malformed", _source(addr), str(exc))
            return
        s = self._session
        if s is not None and addr == s.addr and token == s.token:
            s.last_rx = self._last_rx = time.perf_counter()
            self._handle(mtype, seq, payload)
            return
        if mtype != HELLO:
            why = "no session is open" if s is None else "not the session's owner or token"
            self._drop("foreign", _source(addr), f"type 0x{mtype:02x}: {why}")
            return
        if s is not None:
            self._drop("foreign", _source(addr), "HELLO during another client's session")
            busy = error_payload(E_BUSY, "busy: another client owns the rig's session")
            self._send_raw(pack(ERROR, seq, busy), addr)
            return
        self._last_rx = time.perf_counter()
        self._open_session(addr)
        self._handle(mtype, seq, payload)

    def _accept(self) -> None:
        try:
            conn, addr = self._sock.accept()
        except OSError:
            return
        if self._conn is not None:  # one client at a time: say so, then close
            self._drop("foreign", _source(addr), "connection during another client's session")
            try:
                conn.setblocking(True)
                conn.settimeout(0.1)
                busy = error_payload(E_BUSY, "busy: another client owns the rig's session")
                conn.sendall(pack(ERROR, 0, busy))
            except OSError:
                pass
            finally:
                conn.close()
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._conn = _Connection(conn=conn, peer=_source(addr), last_rx=time.perf_counter())

    def _read_tcp(self) -> None:
        c = self._conn
        try:
            chunk = c.conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:  # the client went away: safe voltage now
            self._end_connection("the client closed the connection")
            return
        c.buf.extend(chunk)
        while self._conn is c and len(c.buf) >= HEADER_SIZE:
            try:
                mtype, seq, n, token = unpack_header(bytes(c.buf[:HEADER_SIZE]))
            except ValueError as exc:  # the stream cannot be re-synchronised: safe now
                self._drop("malformed", c.peer, str(exc))
                self._send(ERROR, 0, error_payload(E_BAD_MESSAGE, str(exc)))
                self._end_connection(f"malformed header ({exc})")
                return
            if len(c.buf) < HEADER_SIZE + n:
                return
            payload = bytes(c.buf[HEADER_SIZE : HEADER_SIZE + n])
            del c.buf[: HEADER_SIZE + n]
            c.last_rx = self._last_rx = time.perf_counter()
            self._on_tcp_message(mtype, seq, token, payload)

    def _on_tcp_message(self, mtype: int, seq: int, token: int, payload: bytes) -> None:
        s = self._session
        if s is None and mtype == HELLO:
            self._open_session(None)
        elif s is None or token != s.token:
            why = "no HELLO yet" if s is None else "wrong session token"
            self._drop("malformed", self._conn.peer, f"type 0x{mtype:02x}: {why}")
            self._send(ERROR, seq, error_payload(E_BAD_MESSAGE, f"message: {why}"))
            self._end_connection(why)
            return
        self._session.last_rx = self._conn.last_rx
        self._handle(mtype, seq, payload)

    def _end_connection(self, why: str) -> None:
        if self._session is not None:
            self._close_session(why)
        else:
            self._drive_safe_now()
            self._reset_clock()
        self._drop_connection()

    def _drop_connection(self) -> None:
        if self._conn is not None:
            try:
                self._conn.conn.close()
            except OSError:
                pass
        self._conn = None

    def _send(self, msg_type: int, seq: int, payload: bytes = b"") -> None:
        """Send to the owner, with its token."""
        token = self._session.token if self._session is not None else 0
        data = pack(msg_type, seq, payload, token)
        if self.transport == "udp":
            if self._session is not None:
                self._send_raw(data, self._session.addr)
            return
        if self._conn is not None:
            try:
                self._conn.conn.sendall(data)
            except OSError:
                pass

    def _send_raw(self, data: bytes, addr: tuple) -> None:
        try:
            self._sock.sendto(data, addr)
        except OSError:
            pass

    # ------------------------------------------------------------------ messages
    def _handle(self, mtype: int, seq: int, payload: bytes) -> None:
        """One of the owner's requests (already authenticated)."""
        if mtype == STEP:
            self._on_step(seq, payload)
            return
        if mtype in (HELLO, RESET):
            self._last_seq = seq  # a new session or trial: sequence tracking restarts here
        else:
            self._track_seq(seq)
        if mtype == HELLO:
            lim = self.rig.limits
            head = HELLO_ACK.pack(
                self.dt_s,
                lim.v_min_V,
                lim.v_max_V,
                lim.offset_V,
                lim.slew_V_per_s,
                lim.safe_V,
                self.session_timeout_s,
                self.watchdog_periods,
            )
            self._send(HELLO | REPLY, seq, head + self._describe)
        elif mtype == RESET:
            self._on_reset(seq, payload)
        elif mtype == STATS:
            st = self.stats
            state = 2 if self._safe_mode else int(self._running)
            body = STATS_ACK.pack(
                *(getattr(st, k) for k in STATS_FIELDS), self.rig.last_step.v_abs_V, state
            )
            self._send(STATS | REPLY, seq, body)
        elif mtype == SAFE:
            self._drive_safe_now()
            self._reset_clock()
            self._send(SAFE | REPLY, seq, SAFE_ACK.pack(self.rig.last_step.v_abs_V))
        elif mtype == CLOSE:
            self._send(CLOSE | REPLY, seq)
            self._close_session("CLOSE from the owner")
            if self.transport == "tcp":
                self._drop_connection()
        else:
            self._malformed_request(seq, f"message: unknown type 0x{mtype:02x}")

    def _malformed_request(self, seq: int, text: str) -> None:
        """The owner's well-framed request is wrong: counted, answered with ERROR code 1."""
        self.stats.malformed_packets += 1
        self._send(ERROR, seq, error_payload(E_BAD_MESSAGE, text))

    def _on_reset(self, seq: int, payload: bytes) -> None:
        if len(payload) != RESET_REQ.size:
            self._malformed_request(seq, "RESET: payload must be 8 bytes")
            return
        (seed,) = RESET_REQ.unpack(payload)
        self._reset_clock()
        self.stats = ServerStats()
        self._last_reply = None
        self._last_step_seq = None
        try:
            y0 = self.rig.reset(None if seed < 0 else int(seed))
        except Exception as exc:
            self._send(ERROR, seq, error_payload(E_RIG, f"rig: {exc}"))
            return
        self._held_u = 0.0
        self._send(RESET | REPLY, seq, RESET_ACK.pack(y0))

    def _track_seq(self, seq: int) -> int:
        """Count lost packets from sequence gaps; return the signed distance to the last."""
        if self._last_seq is None:
            self._last_seq = seq
            return 1
        d = seq_distance(seq, self._last_seq)
        if d > 1:
            self.stats.lost_packets += d - 1
        if d > 0:
            self._last_seq = seq
        return d

    def _on_step(self, seq: int, payload: bytes) -> None:
        if len(payload) != STEP_REQ.size:
            self._malformed_request(seq, "STEP: payload must be 8 bytes")
            return
        if self._last_step_seq is not None and seq == self._last_step_seq:
            # a retransmission of a command already applied: resend its reply
            self.stats.stale_packets += 1
            if self._last_reply is not None:
                y, u, v, t, s, r = STEP_ACK.unpack(self._last_reply)
                self._send(STEP | REPLY, seq, STEP_ACK.pack(y, u, v, t, s | ST_DUPLICATE, r))
            return
        if self._pending is not None and seq == self._pending[0]:
            self.stats.stale_packets += 1  # retransmitted before its tick: already queued
            return
        d = self._track_seq(seq)
        if d <= 0:
            self.stats.stale_packets += 1  # older than what we have: drop
            return
        (u,) = STEP_REQ.unpack(payload)
        try:
            u = check_command(u)
        except ValueError as exc:
            self._drive_safe_now()
            self._reset_clock()
            self._send(ERROR, seq, error_payload(E_REFUSED, str(exc)))
            return
        self._pending = (seq, u)
        if not self._running:
            self._start_clock()


def _check_watchdog(periods: int, dt_s: float, session_timeout_s: float) -> int:
    """The watchdog must fit the wire (uint32) and trip before the session expires."""
    n = check_int(periods, "watchdog_periods", minimum=1)
    if n > UINT32_MAX:
        raise ValueError(f"watchdog_periods: must be <= {UINT32_MAX} (uint32), got {n}")
    if n * dt_s >= session_timeout_s:
        raise ValueError(
            f"watchdog_periods: {n} periods of {dt_s} s = {n * dt_s:.6g} s must be shorter "
            f"than the session timeout ({session_timeout_s} s)"
        )
    return n
