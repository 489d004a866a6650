"""The paced bench behind the protocol: the sample clock, the watchdog and the owner's requests.

:class:`PacedBench` is what a session's owner talks to once :class:`.server.RigServer` has
checked that a message is the owner's (hw/README.md, "Sessions"). It knows nothing of
sockets: it answers through the ``send`` callback it is given.

Pacing (hw/README.md, "Pacing"): the bench owns the sample clock. The first STEP after a
RESET (or after the clock stopped) starts it; at each tick t0 + j·dt it applies the pending
command (or, if none arrived, holds the previous one and counts a missed tick), advances the
rig one period and answers the command. A command that arrives after the tick it was due
for is *late*: it is applied at the next tick and its reply says how many periods the rig
advanced (``ticks`` > 1); the command that restarts a clock the watchdog stopped is a
*restart* instead, so late + restarts = replies with ticks > 1. After ``watchdog_periods``
missed ticks in a row the safe voltage is driven, and the clock stops once the drive has
reached it. A SAFE request while the clock runs is applied at the next tick (it replaces a
pending STEP, which is never applied), answered then, and logged with the tick it arrived
after and the tick it was applied at; with the clock stopped it is applied at once. The
first STEP that starts the clock is logged too (``clock start``), so the log shows whether
any STEP followed a SAFE.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from workbench.rigs.net.events import EventLog
from workbench.rigs.net.wire import (
    CLOSE,
    E_BAD_MESSAGE,
    E_REFUSED,
    E_RIG,
    ERROR,
    HELLO,
    HELLO_ACK,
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
    error_payload,
    seq_distance,
)
from workbench.rigs.protocol import Rig, check_command, json_ready

#: The drive counts as "at the safe voltage" within this, V (covers the DAC step, 2.3 mV).
SAFE_TOL_V = 0.01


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


class PacedBench:
    """One rig, paced at ``rig.dt_s``, answering the session owner's requests via ``send``.

    ``send(msg_type, seq, payload)`` delivers a reply to the owner. The server calls
    :meth:`tick` when :attr:`running` and the clock has reached :attr:`t_next`, and
    :meth:`handle` for each of the owner's requests.
    """

    def __init__(
        self,
        rig: Rig,
        watchdog_periods: int,
        session_timeout_s: float,
        log: EventLog,
        send: Callable[[int, int, bytes], None],
    ) -> None:
        self.rig = rig
        self.dt_s = float(rig.dt_s)
        self.watchdog_periods = watchdog_periods
        self.session_timeout_s = session_timeout_s
        self.log = log
        self.send = send
        self.stats = ServerStats()
        self._describe = json.dumps(json_ready(rig.describe())).encode()
        self.reset_clock()
        self._last_seq: int | None = None
        self._held_u = 0.0
        self._last_reply: bytes | None = None
        self._last_step_seq: int | None = None

    @property
    def has_pending(self) -> bool:
        """Whether the command (a STEP or a SAFE) for the next tick has arrived."""
        return self._pending is not None or self._pending_safe is not None

    def end(self) -> None:
        """Safe voltage and the clock stopped (the session is over, or the server stops)."""
        self.drive_safe_now()
        self.reset_clock()

    # ------------------------------------------------------------------ clock
    def reset_clock(self) -> None:
        self.running = False
        self._t0 = 0.0
        self._j = 0
        self.t_next = math.inf
        self._pending: tuple[int, float] | None = None
        self._pending_safe: tuple[int, int] | None = None  # (seq, ticks when it arrived)
        self._missed_since_reply = 0
        self._restarted = False
        self._stopped_by_watchdog = False
        self._idle_ticks = 0
        self.safe_mode = False

    def _start_clock(self) -> None:
        # Ticks run before a watchdog stop stay in ``_missed_since_reply`` (the next reply's
        # ``ticks`` must cover them for a replay), but the command that restarts the clock
        # is applied at the first tick of the new grid: it is a restart, not late.
        self._restarted = self._stopped_by_watchdog
        self._stopped_by_watchdog = False
        self.running = True
        self._t0 = time.perf_counter()
        self._j = 1
        self.t_next = self._t0 + self.dt_s
        self._idle_ticks = 0
        self.safe_mode = False
        seq = self._pending[0] if self._pending is not None else "?"
        kind = "restart after a watchdog stop" if self._restarted else "after a stopped clock"
        self.log(f"clock start: STEP seq {seq} ({kind}), steps {self.stats.steps}")

    def tick(self) -> None:
        """Run the sample period due at :attr:`t_next`; the next is due one period later."""
        st = self.stats
        st.ticks += 1
        if self._pending_safe is not None:
            self._apply_safe()
            return
        if self._pending is not None:
            self._apply_pending()
        else:
            st.missed_ticks += 1
            self._missed_since_reply += 1
            self._idle_ticks += 1
            if self._idle_ticks == self.watchdog_periods:
                st.watchdog_trips += 1
                self.safe_mode = True
                self._held_u = self.rig.limits.safe_u_V
                self.log(
                    f"watchdog trip: {self.watchdog_periods} periods without a STEP, "
                    f"driving the safe voltage {self.rig.limits.safe_V} V"
                )
            try:
                self.rig.step(self._held_u)  # the DAC holds; the plant keeps evolving
            except Exception:
                self.drive_safe_now()
            if self.safe_mode and (
                abs(self.rig.last_step.v_abs_V - self.rig.limits.safe_V) <= SAFE_TOL_V
                or self._idle_ticks > self.watchdog_periods + 100_000
            ):
                self.running = False  # at the safe voltage: stop the clock
                self._stopped_by_watchdog = True
                self.t_next = math.inf
                return
        self._advance()

    def _apply_safe(self) -> None:
        """Run this tick at the safe command and answer the pending SAFE (hw/README.md)."""
        seq, arrived_after = self._pending_safe
        self._pending_safe = None
        lim = self.rig.limits
        self._held_u = lim.safe_u_V
        try:
            self.rig.step(self._held_u)
        except Exception:
            self.drive_safe_now()
        v = self.rig.last_step.v_abs_V
        self.log(
            f"safe: SAFE seq {seq} arrived after tick {arrived_after}, applied at tick "
            f"{self.stats.ticks} (drive {v:.6g} V), steps {self.stats.steps}"
        )
        self.send(SAFE | REPLY, seq, SAFE_ACK.pack(v))
        if abs(v - lim.safe_V) <= SAFE_TOL_V:
            self.reset_clock()  # at the safe voltage: the clock stops
            return
        self.safe_mode = True  # a slew limit: keep ticking towards the safe voltage
        self._idle_ticks = self.watchdog_periods
        self._advance()

    def _apply_pending(self) -> None:
        """Apply the pending command at this tick and answer it (the caller advances)."""
        st = self.stats
        seq, u = self._pending
        self._pending = None
        restarted, self._restarted = self._restarted, False
        self._held_u = u
        self._idle_ticks = 0
        self.safe_mode = False
        try:
            y = self.rig.step(u)
        except Exception as exc:  # the rig refused: report it, hold safe
            self.drive_safe_now()
            self.send(ERROR, seq, error_payload(E_RIG, f"rig: {exc}"))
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
        self.send(STEP | REPLY, seq, payload)

    def _advance(self) -> None:
        """The next tick: exactly one period later on the grid t0 + j·dt."""
        self._j += 1
        self.t_next = self._t0 + self._j * self.dt_s

    def drive_safe_now(self) -> None:
        go_safe = getattr(self.rig, "go_safe", None)
        try:
            if callable(go_safe):
                go_safe()
            else:
                self.rig.step(self.rig.limits.safe_u_V)
        except Exception:
            pass
        self._held_u = self.rig.limits.safe_u_V

    # ------------------------------------------------------------------ requests
    def handle(self, mtype: int, seq: int, payload: bytes) -> bool:
        """Answer one of the owner's requests (already authenticated); True after CLOSE."""
        if mtype == STEP:
            self._on_step(seq, payload)
            return False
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
            self.send(HELLO | REPLY, seq, head + self._describe)
        elif mtype == RESET:
            self._on_reset(seq, payload)
        elif mtype == STATS:
            st = self.stats
            state = 2 if self.safe_mode else int(self.running)
            body = STATS_ACK.pack(
                *(getattr(st, k) for k in STATS_FIELDS), self.rig.last_step.v_abs_V, state
            )
            self.send(STATS | REPLY, seq, body)
        elif mtype == SAFE:
            self._on_safe(seq)
        elif mtype == CLOSE:
            self.send(CLOSE | REPLY, seq)
            return True
        else:
            self._malformed_request(seq, f"message: unknown type 0x{mtype:02x}")
        return False

    def _on_safe(self, seq: int) -> None:
        """SAFE: at the next tick while the clock runs (a pending STEP is dropped), else now."""
        if self.running:
            if self._pending is not None:
                self.stats.stale_packets += 1  # superseded by SAFE: never applied
                self._pending = None
            self._pending_safe = (seq, self.stats.ticks)
            return
        self.drive_safe_now()
        self.reset_clock()
        v = self.rig.last_step.v_abs_V
        self.log(f"safe: SAFE seq {seq} with the clock stopped, applied at once (drive {v:.6g} V)")
        self.send(SAFE | REPLY, seq, SAFE_ACK.pack(v))

    def _malformed_request(self, seq: int, text: str) -> None:
        """The owner's well-framed request is wrong: counted, answered with ERROR code 1."""
        self.stats.malformed_packets += 1
        self.send(ERROR, seq, error_payload(E_BAD_MESSAGE, text))

    def _on_reset(self, seq: int, payload: bytes) -> None:
        if len(payload) != RESET_REQ.size:
            self._malformed_request(seq, "RESET: payload must be 8 bytes")
            return
        (seed,) = RESET_REQ.unpack(payload)
        self.reset_clock()
        self.stats = ServerStats()
        self._last_reply = None
        self._last_step_seq = None
        try:
            y0 = self.rig.reset(None if seed < 0 else int(seed))
        except Exception as exc:
            self.send(ERROR, seq, error_payload(E_RIG, f"rig: {exc}"))
            return
        self._held_u = 0.0
        self.send(RESET | REPLY, seq, RESET_ACK.pack(y0))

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
                self.send(STEP | REPLY, seq, STEP_ACK.pack(y, u, v, t, s | ST_DUPLICATE, r))
            return
        if self._pending is not None and seq == self._pending[0]:
            self.stats.stale_packets += 1  # retransmitted before its tick: already queued
            return
        if self._pending_safe is not None:
            self.stats.stale_packets += 1  # a SAFE is due at the next tick: no STEP before it
            return
        d = self._track_seq(seq)
        if d <= 0:
            self.stats.stale_packets += 1  # older than what we have: drop
            return
        (u,) = STEP_REQ.unpack(payload)
        try:
            u = check_command(u)
        except ValueError as exc:
            self.drive_safe_now()
            self.reset_clock()
            self.send(ERROR, seq, error_payload(E_REFUSED, str(exc)))
            return
        self._pending = (seq, u)
        if not self.running:
            self._start_clock()
