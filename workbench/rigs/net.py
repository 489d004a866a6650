"""The network rig: any rig behind a small binary protocol on loopback (UDP or TCP).

:class:`RigServer` serves one rig on ``127.0.0.1`` only, paced in real time at the rig's
sample period, with sequence numbers, late/lost-packet accounting and a watchdog that drives
the safe voltage when the client stops sending. :class:`NetworkRig` is the client; it
implements the :class:`~workbench.rigs.protocol.Rig` protocol, so controllers and
:func:`workbench.trials.run_trial` run on it unchanged. The wire format is specified in
``hw/README.md`` (precise enough for a C server on the bench computer, §1.6).

Pacing (hw/README.md, "Pacing"): the server owns the sample clock. The first STEP after a
RESET (or after the clock stopped) starts it; at each tick t0 + j·dt the server applies the
pending command (or, if none arrived, holds the previous one and counts a missed tick),
advances the rig one period and answers the command. A command that arrives after the tick
it was due for is *late*: it is applied at the next tick and its reply says how many periods
the rig advanced (``ticks`` > 1). After ``watchdog_periods`` missed ticks in a row the server
drives the safe voltage, then stops the clock once the drive has reached it.
"""

from __future__ import annotations

import json
import math
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

from workbench.rigs.protocol import Rig, StepRecord, VoltageLimits, check_command, json_ready
from workbench.validation import check_int, check_positive

# --------------------------------------------------------------------------- wire format
MAGIC = b"PZRG"
VERSION = 1
HEADER = struct.Struct("<4sBBHII")  # magic, version, type, flags, seq, payload length
HEADER_SIZE = HEADER.size  # 16 bytes
MAX_PAYLOAD = 65000

HELLO, RESET, STEP, STATS, CLOSE, SAFE = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
REPLY = 0x80
ERROR = 0x7F

HELLO_ACK = struct.Struct("<6dI")  # dt, v_min, v_max, offset, slew, safe_V, watchdog; + JSON
RESET_REQ = struct.Struct("<q")  # seed (-1: the rig's default)
RESET_ACK = struct.Struct("<d")  # first y_um
STEP_REQ = struct.Struct("<d")  # u_V
STEP_ACK = struct.Struct("<dddIHH")  # y_um, u_cmd_V, v_abs_V, ticks, status, reserved
STATS_ACK = struct.Struct("<7QdI")  # counters..., last v_abs_V, clock state
SAFE_ACK = struct.Struct("<d")  # applied v_abs_V
ERROR_MSG = struct.Struct("<H")  # code; + UTF-8 text

ST_CLIPPED, ST_SAFE, ST_LATE, ST_DUPLICATE = 0x1, 0x2, 0x4, 0x8
E_BAD_MESSAGE, E_BAD_VERSION, E_REFUSED, E_RIG = 1, 2, 3, 4

STATS_FIELDS = (
    "steps",
    "ticks",
    "late_packets",
    "missed_ticks",
    "lost_packets",
    "stale_packets",
    "watchdog_trips",
)

#: The drive counts as "at the safe voltage" within this, V (covers the DAC step, 2.3 mV).
SAFE_TOL_V = 0.01

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 47110


def check_loopback(host: str) -> str:
    """Return ``"127.0.0.1"`` for ``127.0.0.1``/``localhost``; refuse every other address."""
    if host in (LOOPBACK, "localhost"):
        return LOOPBACK
    raise ValueError(f"host: the network rig binds and connects to 127.0.0.1 only, got {host!r}")


def pack(msg_type: int, seq: int, payload: bytes = b"", flags: int = 0) -> bytes:
    """One message: 16-byte header + payload (hw/README.md, "Messages")."""
    return HEADER.pack(MAGIC, VERSION, msg_type, flags, seq & 0xFFFFFFFF, len(payload)) + payload


def unpack_header(data: bytes) -> tuple[int, int, int, int]:
    """(type, flags, seq, payload length) of a message; ValueError if malformed."""
    if len(data) < HEADER_SIZE:
        raise ValueError(f"message: {len(data)} bytes is shorter than the 16-byte header")
    magic, ver, mtype, flags, seq, n = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"message: bad magic {magic!r}")
    if ver != VERSION:
        raise ValueError(f"message: protocol version {ver}, expected {VERSION}")
    if n > MAX_PAYLOAD:
        raise ValueError(f"message: payload length {n} too large")
    return mtype, flags, seq, n


def _seq_newer(a: int, b: int) -> int:
    """Signed distance a - b in modulo-2^32 sequence arithmetic."""
    d = (a - b) & 0xFFFFFFFF
    return d - 0x100000000 if d >= 0x80000000 else d


# --------------------------------------------------------------------------- server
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

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in STATS_FIELDS}


@dataclass
class _Peer:
    """Per-client transport state."""

    addr: tuple | None = None
    conn: socket.socket | None = None
    buf: bytearray = field(default_factory=bytearray)


class RigServer:
    """Serve ``rig`` on 127.0.0.1 over UDP or TCP, paced at ``rig.dt_s``.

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
        Missed ticks in a row after which the safe voltage is driven (>= 1).
    max_duration_s : float, optional
        Stop serving after this long (tests, benchmarks).
    idle_exit_s : float, optional
        Stop after this long without any message.
    """

    def __init__(
        self,
        rig: Rig,
        host: str = LOOPBACK,
        port: int = DEFAULT_PORT,
        transport: str = "udp",
        watchdog_periods: int = 20,
        *,
        max_duration_s: float | None = None,
        idle_exit_s: float | None = None,
    ) -> None:
        self.host = check_loopback(host)
        port = check_int(port, "port", minimum=0)
        if port > 65535:
            raise ValueError(f"port: must be <= 65535, got {port}")
        if transport not in ("udp", "tcp"):
            raise ValueError(f"transport: must be 'udp' or 'tcp', got {transport!r}")
        self.watchdog_periods = check_int(watchdog_periods, "watchdog_periods", minimum=1)
        if max_duration_s is not None:
            max_duration_s = check_positive(max_duration_s, "max_duration_s")
        if idle_exit_s is not None:
            idle_exit_s = check_positive(idle_exit_s, "idle_exit_s")
        self.rig = rig
        self.dt_s = float(rig.dt_s)
        self.transport = transport
        self.max_duration_s = max_duration_s
        self.idle_exit_s = idle_exit_s
        self.stats = ServerStats()
        kind = socket.SOCK_DGRAM if transport == "udp" else socket.SOCK_STREAM
        self._sock = socket.socket(socket.AF_INET, kind)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((self.host, port))
        if transport == "tcp":
            self._sock.listen(1)
        self._sock.setblocking(False)
        self._peer = _Peer()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._describe = json.dumps(json_ready(rig.describe())).encode()
        self._reset_clock()
        self._last_seq: int | None = None
        self._held_u = 0.0
        self._last_reply: bytes | None = None
        self._last_step_seq: int | None = None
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
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                if self.max_duration_s is not None and now - start >= self.max_duration_s:
                    break
                if self.idle_exit_s is not None and now - self._last_rx >= self.idle_exit_s:
                    break
                if self._running:
                    timeout = max(0.0, self._t_next - now)
                else:
                    timeout = 0.02
                self._wait_and_read(min(timeout, 0.02))
                if self._running and time.perf_counter() >= self._t_next:
                    self._tick()
        finally:
            self._drive_safe_now()
            self._close_peer()
            self._sock.close()
            self.final_stats = self.stats.as_dict()
        return self.final_stats

    # ------------------------------------------------------------------ clock
    def _reset_clock(self) -> None:
        self._running = False
        self._t0 = 0.0
        self._j = 0
        self._t_next = math.inf
        self._pending: tuple[int, float] | None = None
        self._missed_since_reply = 0
        self._restarted = False
        self._idle_ticks = 0
        self._safe_mode = False

    def _start_clock(self) -> None:
        # Ticks run before a watchdog stop stay in ``_missed_since_reply`` (the next reply's
        # ``ticks`` must cover them for a replay), but the command that restarts the clock
        # is applied at the first tick of the new grid: it is not late.
        self._restarted = True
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
                self._send(ERROR, seq, _error(E_RIG, f"rig: {exc}"))
                self._advance()
                return
            ticks = 1 + self._missed_since_reply
            self._missed_since_reply = 0
            status = 0
            if ticks > 1 and not restarted:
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
        else:
            st.missed_ticks += 1
            self._missed_since_reply += 1
            self._idle_ticks += 1
            if self._idle_ticks == self.watchdog_periods:
                st.watchdog_trips += 1
                self._safe_mode = True
                self._held_u = self.rig.limits.safe_u_V
            try:
                self.rig.step(self._held_u)  # the DAC holds; the plant keeps evolving
            except Exception:
                self._drive_safe_now()
            if self._safe_mode and (
                abs(self.rig.last_step.v_abs_V - self.rig.limits.safe_V) <= SAFE_TOL_V
                or self._idle_ticks > self.watchdog_periods + 100_000
            ):
                self._running = False  # at the safe voltage: stop the clock
                self._t_next = math.inf
                return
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
        if self._peer.conn is not None:
            socks.append(self._peer.conn)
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
        for _ in range(64):  # bounded drain
            try:
                data, addr = self._sock.recvfrom(MAX_PAYLOAD + HEADER_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if addr != self._peer.addr:  # a new client: a new sequence space
                self._last_seq = None
                self._peer.addr = addr
            self._handle(data)

    def _accept(self) -> None:
        try:
            conn, _ = self._sock.accept()
        except OSError:
            return
        if self._peer.conn is not None:  # one client at a time
            conn.close()
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._peer = _Peer(conn=conn)

    def _read_tcp(self) -> None:
        conn = self._peer.conn
        try:
            chunk = conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            chunk = b""
        if not chunk:  # client went away: safe voltage now
            self._drive_safe_now()
            self._reset_clock()
            self._close_peer()
            return
        buf = self._peer.buf
        buf.extend(chunk)
        while len(buf) >= HEADER_SIZE:
            try:
                _, _, _, n = unpack_header(bytes(buf[:HEADER_SIZE]))
            except ValueError as exc:
                self._send(ERROR, 0, _error(E_BAD_MESSAGE, str(exc)))
                self._close_peer()
                return
            if len(buf) < HEADER_SIZE + n:
                return
            msg = bytes(buf[: HEADER_SIZE + n])
            del buf[: HEADER_SIZE + n]
            self._handle(msg)

    def _close_peer(self) -> None:
        if self._peer.conn is not None:
            try:
                self._peer.conn.close()
            except OSError:
                pass
        self._peer = _Peer()

    def _send(self, msg_type: int, seq: int, payload: bytes = b"") -> None:
        data = pack(msg_type, seq, payload)
        try:
            if self.transport == "udp":
                if self._peer.addr is not None:
                    self._sock.sendto(data, self._peer.addr)
            elif self._peer.conn is not None:
                self._peer.conn.sendall(data)
        except OSError:
            pass

    # ------------------------------------------------------------------ messages
    def _handle(self, data: bytes) -> None:
        self._last_rx = time.perf_counter()
        try:
            mtype, _, seq, n = unpack_header(data)
            if len(data) != HEADER_SIZE + n:
                raise ValueError(f"message: length {len(data)} != 16 + payload {n}")
        except ValueError as exc:
            code = E_BAD_VERSION if "version" in str(exc) else E_BAD_MESSAGE
            self._send(ERROR, 0, _error(code, str(exc)))
            return
        payload = data[HEADER_SIZE:]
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
                self.watchdog_periods,
            )
            self._send(HELLO | REPLY, seq, head + self._describe)
        elif mtype == RESET:
            if len(payload) != RESET_REQ.size:
                self._send(ERROR, seq, _error(E_BAD_MESSAGE, "RESET: payload must be 8 bytes"))
                return
            (seed,) = RESET_REQ.unpack(payload)
            self._reset_clock()
            self.stats = ServerStats()
            self._last_reply = None
            self._last_step_seq = None
            try:
                y0 = self.rig.reset(None if seed < 0 else int(seed))
            except Exception as exc:
                self._send(ERROR, seq, _error(E_RIG, f"rig: {exc}"))
                return
            self._held_u = 0.0
            self._send(RESET | REPLY, seq, RESET_ACK.pack(y0))
        elif mtype == STATS:
            st = self.stats
            state = 2 if self._safe_mode else (1 if self._running else 0)
            body = STATS_ACK.pack(
                *(getattr(st, k) for k in STATS_FIELDS), self.rig.last_step.v_abs_V, state
            )
            self._send(STATS | REPLY, seq, body)
        elif mtype == SAFE:
            self._drive_safe_now()
            self._reset_clock()
            self._send(SAFE | REPLY, seq, SAFE_ACK.pack(self.rig.last_step.v_abs_V))
        elif mtype == CLOSE:
            self._drive_safe_now()
            self._reset_clock()
            self._send(CLOSE | REPLY, seq)
            if self.transport == "tcp":
                self._close_peer()
        else:
            self._send(ERROR, seq, _error(E_BAD_MESSAGE, f"message: unknown type 0x{mtype:02x}"))

    def _track_seq(self, seq: int) -> int:
        """Count lost packets from sequence gaps; return the signed distance to the last."""
        if self._last_seq is None:
            self._last_seq = seq
            return 1
        d = _seq_newer(seq, self._last_seq)
        if d > 1:
            self.stats.lost_packets += d - 1
        if d > 0:
            self._last_seq = seq
        return d

    def _on_step(self, seq: int, payload: bytes) -> None:
        if len(payload) != STEP_REQ.size:
            self._send(ERROR, seq, _error(E_BAD_MESSAGE, "STEP: payload must be 8 bytes"))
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
            self._send(ERROR, seq, _error(E_REFUSED, str(exc)))
            return
        self._pending = (seq, u)
        if not self._running:
            self._start_clock()


def _error(code: int, text: str) -> bytes:
    return ERROR_MSG.pack(code) + " ".join(text.split()).encode("utf-8")[:1000]


# --------------------------------------------------------------------------- client
class RigError(RuntimeError):
    """The server answered with an ERROR message."""

    def __init__(self, code: int, text: str) -> None:
        super().__init__(f"rig server error {code}: {text}")
        self.code = code
        self.text = text


class NetworkRig:
    """Client for :class:`RigServer`: a :class:`~workbench.rigs.protocol.Rig` on loopback.

    Parameters
    ----------
    host : str
        ``127.0.0.1`` only.
    port : int
        Server port.
    transport : {"udp", "tcp"}
    timeout_s : float, optional
        How long to wait for one reply (default max(0.25 s, 200 periods)).
    retries : int
        UDP only: resends of the same request (same sequence number) after a timeout.

    Notes
    -----
    ``step(u)`` blocks until the server's next tick (real-time pacing), so a loop of steps
    runs at the rig's sample rate. Since the last ``reset``, client-side round-trip times
    are kept in :attr:`rtt_ns` and the periods each reply covered in :attr:`ticks` (1, or
    more for a late command), one entry per step.
    """

    def __init__(
        self,
        host: str = LOOPBACK,
        port: int = DEFAULT_PORT,
        transport: str = "udp",
        *,
        timeout_s: float | None = None,
        retries: int = 3,
    ) -> None:
        self.host = check_loopback(host)
        self.port = check_int(port, "port", minimum=1)
        if transport not in ("udp", "tcp"):
            raise ValueError(f"transport: must be 'udp' or 'tcp', got {transport!r}")
        self.transport = transport
        self.retries = check_int(retries, "retries", minimum=0)
        self._seq = 0
        self._buf = bytearray()
        self.rtt_ns: list[int] = []
        self.ticks: list[int] = []
        self.retransmits = 0
        if timeout_s is not None:
            timeout_s = check_positive(timeout_s, "timeout_s")
        self._timeout = 1.0 if timeout_s is None else timeout_s
        if transport == "udp":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.connect((self.host, self.port))
        else:
            self._sock = socket.create_connection((self.host, self.port), timeout=self._timeout)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._closed = False
        payload = self._request(HELLO, b"")
        dt, vmin, vmax, off, slew, safe_v, wd = HELLO_ACK.unpack_from(payload)
        self.dt_s = dt
        self.watchdog_periods = wd
        self.limits = VoltageLimits(
            v_min_V=vmin,
            v_max_V=vmax,
            offset_V=off,
            slew_V_per_s=slew,
            safe="offset" if safe_v == off else "zero",
        )
        try:
            self.server_describe = json.loads(payload[HELLO_ACK.size :].decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            self.server_describe = {}
        if timeout_s is None:
            self._timeout = max(0.25, 200 * dt)
        self._last = StepRecord(0.0, off, False, False)
        self.last_status = 0

    # ------------------------------------------------------------------ transport
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return self._seq

    def _recv_msg(self, deadline: float) -> bytes | None:
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return None
            if self.transport == "udp":
                self._sock.settimeout(remaining)
                try:
                    return self._sock.recv(MAX_PAYLOAD + HEADER_SIZE)
                except TimeoutError:
                    return None
                except ConnectionRefusedError:
                    raise ConnectionError(
                        f"rig server at udp://{self.host}:{self.port} is not running"
                    ) from None
            if len(self._buf) >= HEADER_SIZE:
                _, _, _, n = unpack_header(bytes(self._buf[:HEADER_SIZE]))
                if len(self._buf) >= HEADER_SIZE + n:
                    msg = bytes(self._buf[: HEADER_SIZE + n])
                    del self._buf[: HEADER_SIZE + n]
                    return msg
            self._sock.settimeout(remaining)
            try:
                chunk = self._sock.recv(65536)
            except TimeoutError:
                return None
            if not chunk:
                raise ConnectionError("rig server closed the connection")
            self._buf.extend(chunk)

    def _request(self, msg_type: int, payload: bytes) -> bytes:
        if self._closed:
            raise ConnectionError("rig: the network rig is closed")
        seq = self._next_seq()
        data = pack(msg_type, seq, payload)
        attempts = 1 + (self.retries if self.transport == "udp" else 0)
        for attempt in range(attempts):
            if attempt:
                self.retransmits += 1
            if self.transport == "tcp":
                self._sock.sendall(data)
            else:
                self._sock.send(data)
            deadline = time.perf_counter() + self._timeout
            for _ in range(1000):  # bounded: skip stale replies to earlier requests
                msg = self._recv_msg(deadline)
                if msg is None:
                    break
                rtype, _, rseq, n = unpack_header(msg)
                if rseq != seq:
                    continue
                body = msg[HEADER_SIZE : HEADER_SIZE + n]
                if rtype == ERROR:
                    (code,) = ERROR_MSG.unpack_from(body)
                    text = body[ERROR_MSG.size :].decode("utf-8", "replace")
                    if code == E_REFUSED:
                        raise ValueError(text)
                    raise RigError(code, text)
                if rtype != (msg_type | REPLY):
                    raise RigError(E_BAD_MESSAGE, f"unexpected reply type 0x{rtype:02x}")
                return body
        raise TimeoutError(
            f"rig: no reply from {self.transport}://{self.host}:{self.port} within "
            f"{self._timeout:.3g} s ({attempts} attempt(s))"
        )

    # ------------------------------------------------------------------ Rig protocol
    def reset(self, seed: int | None = None) -> float:
        """Reset the served rig (``seed=None``: its default); return the first y, µm."""
        s = -1 if seed is None else check_int(seed, "seed", minimum=0)
        (y0,) = RESET_ACK.unpack(self._request(RESET, RESET_REQ.pack(s)))
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        self.rtt_ns.clear()
        self.ticks.clear()
        return y0

    def step(self, u_V: float) -> float:
        """Send command ``u_V`` (V, relative to the offset); return y one period later, µm.

        A non-finite command is refused: the server is told to drive its safe voltage first,
        then ``ValueError`` is raised.
        """
        try:
            u = check_command(u_V)
        except ValueError:
            self.go_safe()
            raise
        t0 = time.perf_counter_ns()
        body = self._request(STEP, STEP_REQ.pack(u))
        self.rtt_ns.append(time.perf_counter_ns() - t0)
        y, u_cmd, v_abs, ticks, status, _ = STEP_ACK.unpack(body)
        self.ticks.append(ticks)
        self.last_status = status
        self._last = StepRecord(u_cmd, v_abs, bool(status & ST_CLIPPED), bool(status & ST_SAFE))
        return y

    def go_safe(self) -> float:
        """Drive the safe voltage now; returns the applied absolute drive, V."""
        (v,) = SAFE_ACK.unpack(self._request(SAFE, b""))
        self._last = StepRecord(float("nan"), v, True, True)
        return v

    def server_stats(self) -> dict:
        """The server's counters since the last RESET, plus its last drive and clock state."""
        vals = STATS_ACK.unpack(self._request(STATS, b""))
        out = dict(zip(STATS_FIELDS, vals[:7], strict=True))
        out["v_abs_V"] = vals[7]
        out["state"] = {0: "idle", 1: "running", 2: "safe"}.get(vals[8], str(vals[8]))
        return out

    def close(self) -> None:
        """Tell the server to drive the safe voltage, then close the socket."""
        if self._closed:
            return
        try:
            self._request(CLOSE, b"")
        except (OSError, TimeoutError, RigError):
            pass
        finally:
            self._closed = True
            self._sock.close()

    def __enter__(self) -> NetworkRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def last_step(self) -> StepRecord:
        """What the served rig's limits did with the last command."""
        return self._last

    def describe(self) -> dict:
        """Client settings plus the served rig's own ``describe()``."""
        return {
            "rig": "NetworkRig",
            "address": f"{self.transport}://{self.host}:{self.port}",
            "dt_s": self.dt_s,
            "limits": self.limits.to_dict(),
            "watchdog_periods": self.watchdog_periods,
            "server": self.server_describe,
        }
