"""Bench servers for the network-rig tests, started for real on loopback and bounded in time.

Not a test module; imported as ``from net_servers import ...`` (pytest puts ``tests/`` on
``sys.path``). :func:`serve` starts ``wb rig serve`` in a subprocess and returns a
:class:`Served` (its port; ``stop()`` ends it). Every server here stops by itself after
``duration`` seconds, whatever the test does. :func:`replay_locally` and
:func:`assert_documented_accounting` check a client's record against hw/README.md.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass

import numpy as np

from workbench.rigs import net
from workbench.rigs.sim import SimulatedBench


@dataclass
class Served:
    """A running server process and the port it bound."""

    proc: subprocess.Popen
    port: int
    kind: str

    def stop(self) -> str:
        """Stop the server (SIGTERM, then SIGKILL after 5 s); return its stderr (the log)."""
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=5)
        return err


def python_server_cmd(transport: str, watchdog: int, session_timeout: float, duration: float):
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", "rig", "serve"]
    cmd += ["--port", "0", "--transport", transport, "--watchdog-periods", str(watchdog)]
    cmd += ["--session-timeout", str(session_timeout), "--duration", str(duration)]
    return cmd


def serve(
    kind: str = "python",
    transport: str = "udp",
    *,
    watchdog: int = 10,
    session_timeout: float = 10.0,
    duration: float = 60.0,
    extra: tuple[str, ...] = (),
) -> Served:
    """Start a ``kind`` server; its first stdout line names the address it bound."""
    if kind != "python":
        raise ValueError(f"kind: unknown server {kind!r}")
    cmd = python_server_cmd(transport, watchdog, session_timeout, duration) + list(extra)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # "serving NAME on udp://127.0.0.1:PORT (...)"
    marker = f"{transport}://127.0.0.1:"
    if marker not in line:
        proc.kill()
        _, err = proc.communicate(timeout=5)
        raise RuntimeError(f"{kind} server did not start: {line!r} {err}")
    port = int(line.split(marker)[1].split()[0])
    return Served(proc=proc, port=port, kind=kind)


def replay_locally(u, ticks, watchdog, seed=7):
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


def assert_documented_accounting(rig, stats):
    """hw/README.md "Pacing": every reply with ticks > 1 is either late (status 0x4, counted
    in ``late_packets``) or restarts a clock the watchdog stopped (0x10, ``restarts``)."""
    late = sum(bool(s & net.ST_LATE) for s in rig.statuses)
    restarts = sum(bool(s & net.ST_RESTART) for s in rig.statuses)
    assert stats["late_packets"] == late
    assert stats["restarts"] == restarts
    assert late + restarts == sum(t > 1 for t in rig.ticks)
    assert not any(s & net.ST_LATE and s & net.ST_RESTART for s in rig.statuses)
