"""The bench server: one rig on ``127.0.0.1``, owned by one session, over UDP or TCP.

Sessions (hw/README.md, "Sessions"): HELLO opens a session and returns a random token; the
server then answers only the owner's address (UDP) or connection (TCP) carrying that token.
Everything else is dropped before it touches any state, counted (``foreign_packets``,
``malformed_packets``) and logged (:mod:`.events`); a stranger's HELLO gets ERROR "busy". A
session whose owner is silent for ``session_timeout_s`` expires. The owner's requests go to
the paced bench (:class:`.bench.PacedBench`: the sample clock, the watchdog, the replies).
"""

from __future__ import annotations

import json
import secrets
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from workbench.rigs.net.bench import PacedBench, ServerStats
from workbench.rigs.net.events import DroppedTraffic, EventLog
from workbench.rigs.net.wire import (
    DEFAULT_PORT,
    E_BAD_MESSAGE,
    E_BUSY,
    ERROR,
    HEADER_SIZE,
    HELLO,
    LOOPBACK,
    MAGIC,
    MAX_DATAGRAM,
    UINT32_MAX,
    check_loopback,
    error_payload,
    pack,
    unpack_datagram,
    unpack_header,
)
from workbench.rigs.protocol import Rig
from workbench.validation import check_int, check_positive

#: Default time an owner may stay silent before its session expires, s (hw/README.md).
SESSION_TIMEOUT_S = 10.0
#: At most this many datagrams are read per pass of the loop before the clock is checked.
DRAIN_BATCH = 256
#: UDP receive buffer asked for, bytes.
RCVBUF_BYTES = 1 << 22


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
        self.bench = PacedBench(
            rig, self.watchdog_periods, self.session_timeout_s, self.log, self._send
        )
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
                bench = self.bench
                if bench.running and bench.has_pending:
                    # the next tick's command is here: nothing to wait for but the tick
                    # (a flood of junk queues meanwhile and is drained after it)
                    time.sleep(max(0.0, min(bench.t_next - now, 0.02)))
                else:
                    timeout = max(0.0, bench.t_next - now) if bench.running else 0.02
                    self._wait_and_read(min(timeout, 0.02))
                if bench.running and time.perf_counter() >= bench.t_next:
                    bench.tick()
        finally:
            self.bench.end()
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
        self.bench.end()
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

    @property
    def stats(self) -> ServerStats:
        """Counters since the last RESET (hw/README.md, "Accounting")."""
        return self.bench.stats

    def _drop(self, kind: str, source: str, reason: str) -> None:
        """Count and log a datagram or message that is not the owner's."""
        if kind == "foreign":
            self.stats.foreign_packets += 1
        else:
            self.stats.malformed_packets += 1
        self.dropped.count(kind, source, reason)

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
        if data[:4] != MAGIC:  # the cheap test first: junk is dropped without parsing
            self._drop("malformed", _source(addr), "message: bad magic")
            return
        try:
            mtype, seq, token, payload = unpack_datagram(data)
        except ValueError as exc:
            self._drop("malformed", _source(addr), str(exc))
            return
        s = self._session
        if s is not None and addr == s.addr and token == s.token:
            s.last_rx = self._last_rx = time.perf_counter()
            self._owner_request(mtype, seq, payload)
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
        self._owner_request(mtype, seq, payload)

    def _accept(self) -> None:
        try:
            conn, addr = self._sock.accept()
        except OSError:
            return
        if self._conn is not None:  # one client at a time: say so, then close
            self._drop("foreign", _source(addr), "connection during another client's session")
            busy = error_payload(E_BUSY, "busy: another client owns the rig's session")
            try:  # a few bytes into a fresh socket's empty buffer: never blocks
                conn.send(pack(ERROR, 0, busy), socket.MSG_DONTWAIT)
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
        self._owner_request(mtype, seq, payload)

    def _owner_request(self, mtype: int, seq: int, payload: bytes) -> None:
        if self.bench.handle(mtype, seq, payload):  # CLOSE: answered; the session ends
            self._close_session("CLOSE from the owner")
            if self.transport == "tcp":
                self._drop_connection()

    def _end_connection(self, why: str) -> None:
        if self._session is not None:
            self._close_session(why)
        else:
            self.bench.end()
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
