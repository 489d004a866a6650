"""The bench protocol's wire format, version 2 (hw/README.md, "Messages").

Pure data: the header and payload layouts, the message types, status bits and error codes,
and the few helpers that pack and parse them. Both ends (:mod:`.server`, :mod:`.client`) and
the tests use these names; a C server implements the same bytes from hw/README.md alone.
"""

from __future__ import annotations

import struct

MAGIC = b"PZRG"
#: Protocol version 2 adds the session token to the header (hw/README.md, "Sessions").
VERSION = 2
HEADER = struct.Struct("<4sBBHIIQ")  # magic, version, type, flags, seq, payload length, token
HEADER_SIZE = HEADER.size  # 24 bytes
MAX_PAYLOAD = 65000
MAX_DATAGRAM = HEADER_SIZE + MAX_PAYLOAD

HELLO, RESET, STEP, STATS, CLOSE, SAFE = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
REPLY = 0x80
ERROR = 0x7F
REQUEST_TYPES = (HELLO, RESET, STEP, STATS, CLOSE, SAFE)

# dt, v_min, v_max, offset, slew, safe_V, session_timeout_s, watchdog periods; then JSON
HELLO_ACK = struct.Struct("<7dI")
RESET_REQ = struct.Struct("<q")  # seed (-1: the rig's default)
RESET_ACK = struct.Struct("<d")  # first y_um
STEP_REQ = struct.Struct("<d")  # u_V
STEP_ACK = struct.Struct("<dddIHH")  # y_um, u_cmd_V, v_abs_V, ticks, status, reserved
SAFE_ACK = struct.Struct("<d")  # applied v_abs_V
ERROR_MSG = struct.Struct("<H")  # code; then UTF-8 text

STATS_FIELDS = (
    "steps",
    "ticks",
    "late_packets",
    "missed_ticks",
    "lost_packets",
    "stale_packets",
    "watchdog_trips",
    "restarts",
    "foreign_packets",
    "malformed_packets",
)
STATS_ACK = struct.Struct(f"<{len(STATS_FIELDS)}QdI")  # counters, last v_abs_V, clock state
CLOCK_STATES = {0: "idle", 1: "running", 2: "safe"}

ST_CLIPPED, ST_SAFE, ST_LATE, ST_DUPLICATE, ST_RESTART = 0x1, 0x2, 0x4, 0x8, 0x10
E_BAD_MESSAGE, E_BAD_VERSION, E_REFUSED, E_RIG, E_BUSY = 1, 2, 3, 4, 5

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 47110
UINT32_MAX = 0xFFFFFFFF


def check_loopback(host: str) -> str:
    """Return ``"127.0.0.1"`` for ``127.0.0.1``/``localhost``; refuse every other address."""
    if host in (LOOPBACK, "localhost"):
        return LOOPBACK
    raise ValueError(f"host: the network rig binds and connects to 127.0.0.1 only, got {host!r}")


def pack(msg_type: int, seq: int, payload: bytes = b"", token: int = 0) -> bytes:
    """One message: the 24-byte header (with the session ``token``) and the payload."""
    head = HEADER.pack(MAGIC, VERSION, msg_type, 0, seq & UINT32_MAX, len(payload), token)
    return head + payload


def unpack_header(data: bytes) -> tuple[int, int, int, int]:
    """(type, seq, payload length, token) of a message; ``ValueError`` if malformed.

    Checks the magic, the version and the payload-length bound; the caller checks that the
    message is complete (``len(data) == HEADER_SIZE + length`` for a datagram).
    """
    if len(data) < HEADER_SIZE:
        raise ValueError(f"message: {len(data)} bytes is shorter than the header ({HEADER_SIZE})")
    magic, ver, mtype, _flags, seq, n, token = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"message: bad magic {magic!r}")
    if ver != VERSION:
        raise ValueError(f"message: protocol version {ver}, expected {VERSION}")
    if n > MAX_PAYLOAD:
        raise ValueError(f"message: payload length {n} too large")
    return mtype, seq, n, token


def unpack_datagram(data: bytes) -> tuple[int, int, int, bytes]:
    """(type, seq, token, payload) of one whole datagram; ``ValueError`` if malformed."""
    mtype, seq, n, token = unpack_header(data)
    if len(data) != HEADER_SIZE + n:
        raise ValueError(f"message: {len(data)} bytes != {HEADER_SIZE} + payload length {n}")
    return mtype, seq, token, data[HEADER_SIZE:]


def seq_distance(a: int, b: int) -> int:
    """Signed distance ``a - b`` in modulo-2³² sequence arithmetic (> 0: a is newer)."""
    d = (a - b) & UINT32_MAX
    return d - 0x100000000 if d >= 0x80000000 else d


def error_payload(code: int, text: str) -> bytes:
    """An ERROR payload: the code, then the message on one line (at most 1000 bytes)."""
    return ERROR_MSG.pack(code) + " ".join(text.split()).encode("utf-8")[:1000]


def parse_error(body: bytes) -> tuple[int, str]:
    """(code, text) of an ERROR payload."""
    (code,) = ERROR_MSG.unpack_from(body)
    return code, body[ERROR_MSG.size :].decode("utf-8", "replace")


__all__ = [
    "MAGIC",
    "VERSION",
    "HEADER",
    "HEADER_SIZE",
    "MAX_PAYLOAD",
    "MAX_DATAGRAM",
    "HELLO",
    "RESET",
    "STEP",
    "STATS",
    "CLOSE",
    "SAFE",
    "REPLY",
    "ERROR",
    "REQUEST_TYPES",
    "HELLO_ACK",
    "RESET_REQ",
    "RESET_ACK",
    "STEP_REQ",
    "STEP_ACK",
    "SAFE_ACK",
    "ERROR_MSG",
    "STATS_FIELDS",
    "STATS_ACK",
    "CLOCK_STATES",
    "ST_CLIPPED",
    "ST_SAFE",
    "ST_LATE",
    "ST_DUPLICATE",
    "ST_RESTART",
    "E_BAD_MESSAGE",
    "E_BAD_VERSION",
    "E_REFUSED",
    "E_RIG",
    "E_BUSY",
    "LOOPBACK",
    "DEFAULT_PORT",
    "UINT32_MAX",
    "check_loopback",
    "pack",
    "unpack_header",
    "unpack_datagram",
    "seq_distance",
    "error_payload",
    "parse_error",
]
