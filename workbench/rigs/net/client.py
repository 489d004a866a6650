"""The bench client: :class:`NetworkRig`, a :class:`~workbench.rigs.protocol.Rig` on loopback.

It opens a session with HELLO (hw/README.md, "Sessions"), carries the session's token on
every request, runs in lock-step with the server's sample clock and resends a lost UDP
request with the same sequence number.
"""

from __future__ import annotations

import json
import socket
import time

from workbench.rigs.net.wire import (
    CLOCK_STATES,
    CLOSE,
    DEFAULT_PORT,
    E_BAD_MESSAGE,
    E_REFUSED,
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
    ST_SAFE,
    STATS,
    STATS_ACK,
    STATS_FIELDS,
    STEP,
    STEP_ACK,
    STEP_REQ,
    check_loopback,
    pack,
    parse_error,
    unpack_header,
)
from workbench.rigs.protocol import StepRecord, VoltageLimits, check_command
from workbench.validation import check_int, check_positive


class RigError(RuntimeError):
    """The server answered with an ERROR message (``code`` as in hw/README.md)."""

    def __init__(self, code: int, text: str) -> None:
        super().__init__(f"rig server error {code}: {text}")
        self.code = code
        self.text = text


class NetworkRig:
    """Client for a bench server (hw/README.md): a :class:`~workbench.rigs.protocol.Rig`.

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
    runs at the rig's sample rate. Since the last ``reset``, one entry per step: client-side
    round-trip times in :attr:`rtt_ns`, the periods each reply covered in :attr:`ticks`
    (1, or more for a late command or a restart after a watchdog stop) and the reply's
    status bits in :attr:`statuses`. A server that is busy with another client's session
    refuses the HELLO: ``RigError`` with code 5.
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
        self._token = 0
        self._buf = bytearray()
        self.rtt_ns: list[int] = []
        self.ticks: list[int] = []
        self.statuses: list[int] = []
        self.retransmits = 0
        if timeout_s is not None:
            timeout_s = check_positive(timeout_s, "timeout_s")
        self._timeout = 1.0 if timeout_s is None else timeout_s
        self.session_timeout_s = float("inf")
        if transport == "udp":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.connect((self.host, self.port))  # the kernel drops others' datagrams
        else:
            self._sock = socket.create_connection((self.host, self.port), timeout=self._timeout)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._closed = False
        try:
            payload = self._request(HELLO, b"")
        except BaseException:
            self._closed = True
            self._sock.close()
            raise
        self._read_hello(payload)
        if timeout_s is None:
            self._timeout = max(0.25, 200 * self.dt_s)
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        self.last_status = 0

    def _read_hello(self, payload: bytes) -> None:
        dt, vmin, vmax, off, slew, safe_v, session_s, wd = HELLO_ACK.unpack_from(payload)
        self.dt_s = dt
        self.watchdog_periods = wd
        self.session_timeout_s = session_s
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

    # ------------------------------------------------------------------ transport
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return self._seq

    def _recv_udp(self, deadline: float) -> bytes | None:
        # one read even when the deadline has passed: a reply that arrived while this
        # process was descheduled is in the socket buffer, not lost
        remaining = max(deadline - time.perf_counter(), 0.0)
        self._sock.settimeout(remaining if remaining > 0 else 0.0)
        try:
            return self._sock.recv(MAX_DATAGRAM + 1)
        except (TimeoutError, BlockingIOError):
            return None
        except ConnectionRefusedError:
            raise ConnectionError(
                f"rig server at udp://{self.host}:{self.port} is not running"
            ) from None

    def _recv_tcp(self, deadline: float) -> bytes | None:
        while True:
            if len(self._buf) >= HEADER_SIZE:
                try:
                    _, _, n, _ = unpack_header(bytes(self._buf[:HEADER_SIZE]))
                except ValueError as exc:
                    raise RigError(E_BAD_MESSAGE, f"reply: {exc}") from None
                if len(self._buf) >= HEADER_SIZE + n:
                    msg = bytes(self._buf[: HEADER_SIZE + n])
                    del self._buf[: HEADER_SIZE + n]
                    return msg
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return None
            self._sock.settimeout(remaining)
            try:
                chunk = self._sock.recv(65536)
            except TimeoutError:
                return None
            if not chunk:
                raise ConnectionError("rig server closed the connection")
            self._buf.extend(chunk)

    def _reply_for(self, msg: bytes, msg_type: int, seq: int) -> bytes | None:
        """The payload of the reply to (``msg_type``, ``seq``), or None if ``msg`` is not it."""
        try:
            rtype, rseq, n, token = unpack_header(msg)
        except ValueError:
            return None
        connection_error = rtype == ERROR and rseq == 0 and self.transport == "tcp"
        if (rseq != seq and not connection_error) or len(msg) < HEADER_SIZE + n:
            return None
        if self._token and token != self._token and rtype != ERROR:
            return None
        body = msg[HEADER_SIZE : HEADER_SIZE + n]
        if rtype == ERROR:
            code, text = parse_error(body)
            if code == E_REFUSED:
                raise ValueError(text)
            raise RigError(code, text)
        if rtype != (msg_type | REPLY):
            raise RigError(E_BAD_MESSAGE, f"unexpected reply type 0x{rtype:02x}")
        if msg_type == HELLO:
            self._token = token
        return body

    def _request(self, msg_type: int, payload: bytes) -> bytes:
        if self._closed:
            raise ConnectionError("rig: the network rig is closed")
        seq = self._next_seq()
        data = pack(msg_type, seq, payload, self._token)
        attempts = 1 + (self.retries if self.transport == "udp" else 0)
        recv = self._recv_udp if self.transport == "udp" else self._recv_tcp
        for attempt in range(attempts):
            if attempt:
                self.retransmits += 1
            if self.transport == "tcp":
                self._sock.sendall(data)
            else:
                self._sock.send(data)
            deadline = time.perf_counter() + self._timeout
            for _ in range(1000):  # bounded: skip stale replies to earlier requests
                msg = recv(deadline)
                if msg is None:
                    break
                body = self._reply_for(msg, msg_type, seq)
                if body is not None:
                    return body
        raise TimeoutError(
            f"rig: no reply from {self.transport}://{self.host}:{self.port} within "
            f"{self._timeout:.3g} s ({attempts} attempt(s)); a session expires after "
            f"{self.session_timeout_s:g} s without a request"
        )

    # ------------------------------------------------------------------ Rig protocol
    def reset(self, seed: int | None = None) -> float:
        """Reset the served rig (``seed=None``: its default); return the first y, µm."""
        s = -1 if seed is None else check_int(seed, "seed", minimum=0)
        (y0,) = RESET_ACK.unpack(self._request(RESET, RESET_REQ.pack(s)))
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        self.rtt_ns.clear()
        self.ticks.clear()
        self.statuses.clear()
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
        self.statuses.append(status)
        self.last_status = status
        self._last = StepRecord(u_cmd, v_abs, bool(status & ST_CLIPPED), bool(status & ST_SAFE))
        return y

    def go_safe(self) -> float:
        """Send SAFE; returns the applied absolute drive, V. The server applies it at its
        next tick while its clock runs (at once when stopped) and answers then."""
        (v,) = SAFE_ACK.unpack(self._request(SAFE, b""))
        self._last = StepRecord(float("nan"), v, True, True)
        return v

    def server_stats(self) -> dict:
        """The server's counters since the last RESET, plus its last drive and clock state."""
        vals = STATS_ACK.unpack(self._request(STATS, b""))
        n = len(STATS_FIELDS)
        out = dict(zip(STATS_FIELDS, vals[:n], strict=True))
        out["v_abs_V"] = vals[n]
        out["state"] = CLOCK_STATES.get(vals[n + 1], str(vals[n + 1]))
        return out

    def close(self) -> None:
        """Tell the server to drive the safe voltage and end the session; close the socket."""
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
            "session_timeout_s": self.session_timeout_s,
            "server": self.server_describe,
        }
