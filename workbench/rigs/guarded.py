"""A bench on the network, guarded: the rig a ``kind = "network"`` rig file gives.

:class:`GuardedBench` is a :class:`~workbench.rigs.protocol.Rig` around the protocol client
(:class:`~workbench.rigs.net.client.NetworkRig`, hw/README.md) that refuses to move a bench it
cannot vouch for and stops at once when something is wrong:

- **before anything moves**: the server's HELLO reply (sample period, drive range, offset,
  slew limit, safe voltage) must equal the rig file's ``[limits]``; a mismatch closes the
  session and raises ``ValueError`` naming every difference (no RESET or STEP was sent);
- **before every command is sent**: it must lie within the bench's range (relative to the
  offset) and, with a slew limit, within one period's slew of the last applied drive; a
  command outside is not sent: SAFE is, and the trial stops (:class:`BenchAbort`);
- **the watchdog**: a command due after the bench's watchdog interval has passed since the
  last reply (the server has driven its safe voltage) is not sent; SAFE is;
- **after every reply**: a reply whose status says the server clamped the command (bit 0x1)
  or restarted a clock its watchdog had stopped (bit 0x10) stops the trial the same way;
  :attr:`clamps` counts the server's clamps and must stay 0 in a normal run;
- **Ctrl-C**: inside :meth:`interrupt_to_safe` the first SIGINT only sets a flag. The command
  already on the wire gets its reply; the next :meth:`step` sends SAFE instead of a STEP and
  raises :class:`BenchAbort` ("interrupted (SIGINT)"). The server applies SAFE at its next
  tick (hw/README.md, "Watchdog and safe voltage"). A second Ctrl-C raises
  ``KeyboardInterrupt`` at once (the server's watchdog then drives the safe voltage).

:meth:`trial_stats` reads the server's counters after a trial: its deadline statistics
(ticks, missed ticks, late and lost packets) and the clamp count.
"""

from __future__ import annotations

import contextlib
import gc
import math
import signal
import threading
import time
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime

from workbench.rigs.net.client import NetworkRig, RigError
from workbench.rigs.net.wire import ST_CLIPPED, ST_RESTART
from workbench.rigs.network_file import NetworkBenchParams
from workbench.rigs.protocol import StepRecord, VoltageLimits

__all__ = ["BenchAbort", "GuardedBench", "collector_paused", "hello_mismatches", "new_measurement"]

#: Numerical slack of the limit checks, V (far below the 16-bit DAC step of 2.3 mV).
LIMIT_TOL_V = 1e-9


class BenchAbort(RuntimeError):
    """The bench was sent to its safe voltage and the trial stopped; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"aborted: {reason}")
        self.reason = reason


def hello_mismatches(params: NetworkBenchParams, dt_s: float, limits: VoltageLimits) -> list[str]:
    """Differences between the rig file's limits and what the bench announced in HELLO."""
    out = []
    if not math.isclose(dt_s, params.dt_s, rel_tol=1e-12, abs_tol=0.0):
        out.append(f"dt_s {dt_s:g} s (bench) != {params.dt_s:g} s (file)")
    want = params.limits
    for name in ("v_min_V", "v_max_V", "offset_V", "slew_V_per_s"):
        got, exp = getattr(limits, name), getattr(want, name)
        if not math.isclose(got, exp, rel_tol=1e-12, abs_tol=1e-12):
            out.append(f"{name} {got:g} (bench) != {exp:g} (file)")
    if not math.isclose(limits.safe_V, want.safe_V, abs_tol=1e-12):
        out.append(f"safe voltage {limits.safe_V:g} V (bench) != {want.safe_V:g} V (file)")
    return out


class GuardedBench:
    """The bench of a network rig file, checked before it moves and at every command.

    Parameters
    ----------
    params : NetworkBenchParams
        The rig file's settings.
    source : str
        The rig file as recorded in metadata.

    Raises
    ------
    ValueError
        The bench's HELLO limits differ from the file's (nothing was sent but HELLO and
        CLOSE), or the server refused the session (busy).
    ConnectionError, TimeoutError
        No server answers at the file's address.
    """

    def __init__(self, params: NetworkBenchParams, source: str = "") -> None:
        self.params = params
        self.source = source
        try:
            self.client = NetworkRig(
                params.host, params.port, params.transport, timeout_s=params.timeout_s
            )
        except TimeoutError as exc:
            raise ConnectionError(f"rig: {source}: no bench server answers: {exc}") from None
        except RigError as exc:  # e.g. busy: another client owns the bench's session
            raise ValueError(f"rig: {source}: {exc}") from None
        diffs = hello_mismatches(params, self.client.dt_s, self.client.limits)
        if diffs:
            self.client.close()
            raise ValueError(
                f"rig: {source}: the bench at {params.address} announces other limits than "
                f"the rig file ({'; '.join(diffs)}); refused before anything moved"
            )
        self.dt_s = self.client.dt_s
        self.limits = self.client.limits
        self.clamps = 0
        self.abort_reason = ""
        self._interrupted = False
        self._last_v = self.limits.offset_V
        self._last_reply_s: float | None = None
        self._watchdog_s = self.client.watchdog_periods * self.dt_s

    # ------------------------------------------------------------------ Rig protocol
    def reset(self, seed: int | None = None) -> float:
        """RESET the bench (counters cleared); the next STEP starts its clock."""
        self._check_interrupt()
        y0 = self.client.reset(seed)
        self.clamps = 0
        self.abort_reason = ""
        self._last_v = self.limits.offset_V
        self._last_reply_s = None  # the clock starts with the next STEP
        return y0

    def step(self, u_V: float) -> float:
        """Check ``u_V`` against the bench's limits, send it, check the reply; y in µm.

        Raises
        ------
        BenchAbort
            Ctrl-C was pressed, the command lies outside the limits, the watchdog interval has
            passed since the last reply, or the reply says the server clamped the command or
            its watchdog had stopped the clock. SAFE was sent first.
        """
        self._check_interrupt()
        u = float(u_V)
        lim = self.limits
        v = lim.offset_V + u
        if not (math.isfinite(u) and lim.u_min_V - LIMIT_TOL_V <= u <= lim.u_max_V + LIMIT_TOL_V):
            self._abort(
                f"limit violation: command {u:.6g} V outside the bench's range "
                f"[{lim.u_min_V:g}, {lim.u_max_V:g}] V (relative to the offset); not sent"
            )
        if lim.slew_V_per_s > 0:
            max_dv = lim.slew_V_per_s * self.dt_s
            if abs(v - self._last_v) > max_dv + LIMIT_TOL_V:
                self._abort(
                    f"limit violation: drive step {v - self._last_v:+.6g} V exceeds the "
                    f"bench's slew limit ({max_dv:g} V per period); not sent"
                )
        if self._last_reply_s is not None:
            silent_s = time.perf_counter() - self._last_reply_s
            if silent_s >= self._watchdog_s:
                self._abort(
                    f"watchdog trip: {silent_s * 1e3:.1f} ms since the last reply, longer than "
                    f"the bench's watchdog ({self.client.watchdog_periods} periods); "
                    f"command {u:.6g} V not sent"
                )
        y = self.client.step(u)
        self._last_reply_s = time.perf_counter()
        status = self.client.last_status
        self._last_v = self.client.last_step.v_abs_V
        if status & ST_CLIPPED:
            self.clamps += 1
            self._abort(
                f"the server clamped command {u:.6g} V to {self._last_v - lim.offset_V:.6g} V "
                "(a limit the client did not know)"
            )
        if status & ST_RESTART:
            self._abort(
                f"watchdog trip: {self.client.ticks[-1] - 1} periods passed without a command "
                f"(watchdog {self.client.watchdog_periods} periods); the bench had gone safe"
            )
        return y

    def close(self) -> None:
        """CLOSE the session (the server drives the safe voltage)."""
        self.client.close()

    @property
    def last_step(self) -> StepRecord:
        return self.client.last_step

    def describe(self) -> dict:
        """The rig file's settings and the bench's HELLO reply."""
        c = self.client
        return {
            "rig": "network",
            "source": self.source,
            "bench": self.params.to_dict(),
            "hello": {
                "dt_s": c.dt_s,
                "limits": c.limits.to_dict(),
                "watchdog_periods": c.watchdog_periods,
                "session_timeout_s": c.session_timeout_s,
                "description": c.server_describe,
            },
        }

    # ------------------------------------------------------------------ safety
    def go_safe(self) -> float:
        """SAFE now; the applied absolute drive, V."""
        v = self.client.go_safe()
        self._last_v = v
        return v

    def rest(self, settle_s: float | None = None) -> None:
        """Safe voltage, then wait ``settle_s`` (default the rig file's ``safe_settle_s``)."""
        self.go_safe()
        wait = self.params.safe_settle_s if settle_s is None else settle_s
        deadline = time.monotonic() + wait
        while not self._interrupted and time.monotonic() < deadline:
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        self._check_interrupt()

    def trial_stats(self) -> dict:
        """The server's deadline statistics since the last RESET and the clamp count."""
        st = self.client.server_stats()
        ticks = int(st["ticks"])
        return {
            "bench_ticks": ticks,
            "bench_missed_ticks": int(st["missed_ticks"]),
            "bench_late_packets": int(st["late_packets"]),
            "bench_lost_packets": int(st["lost_packets"]),
            "bench_watchdog_trips": int(st["watchdog_trips"]),
            "bench_miss_fraction": st["missed_ticks"] / ticks if ticks else math.nan,
            "bench_clamps": int(self.clamps),
        }

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C was pressed inside :meth:`interrupt_to_safe`."""
        return self._interrupted

    @contextlib.contextmanager
    def interrupt_to_safe(self) -> Iterator[GuardedBench]:
        """Within this block, Ctrl-C makes the next :meth:`step` send SAFE and abort.

        A second Ctrl-C raises ``KeyboardInterrupt`` at once. Outside the main thread (where
        no signal handler can be set) Ctrl-C keeps its default behaviour.
        """
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def on_sigint(signum, frame):
            if self._interrupted:
                raise KeyboardInterrupt
            self._interrupted = True

        previous = signal.signal(signal.SIGINT, on_sigint)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)

    def _check_interrupt(self) -> None:
        if self._interrupted:
            self._abort("interrupted (SIGINT)")

    def _abort(self, reason: str) -> None:
        self.abort_reason = self.abort_reason or reason
        try:
            self.go_safe()
        except (OSError, TimeoutError, RuntimeError, ValueError):
            pass  # the server's watchdog drives the safe voltage if SAFE cannot reach it
        raise BenchAbort(reason)


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off while the bench is paced (an acquisition, a
    trial): one collector pause longer than the watchdog would trip it and abort for nothing.
    Restored on exit, whatever happens."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def new_measurement(bench: GuardedBench) -> dict:
    """A new measurement's record for the metadata of what is acquired on ``bench``: a random
    ``id``, the UTC time ``measured_at``, ``deterministic = False`` (a measurement is data,
    not a function of the code: two acquisitions never give the same bytes) and the bench's
    HELLO reply."""
    return {
        "id": uuid.uuid4().hex[:12],
        "measured_at": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "deterministic": False,
        "bench": bench.params.address,
        "hello": bench.describe()["hello"],
    }
