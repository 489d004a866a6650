"""Bench servers for the network-rig tests, started for real on loopback and bounded in time.

Not a test module; imported as ``from net_servers import ...`` (pytest puts ``tests/`` on
``sys.path``). :func:`serve` starts a server in a subprocess and returns a :class:`Served`
(its port; ``stop()`` ends it and returns its event log):

- ``"python"``: ``wb rig serve`` (the simulated PFT-1110 bench);
- ``"c"``: ``hw/bench-server`` with its simulated plant, built with ``make`` on first use
  into ``hw/bench-server/build/`` (git-ignored). Without a C compiler or ``make`` the
  tests that need it are skipped, and the reason is also issued as a warning so that it is
  printed in pytest's summary.

Every server stops by itself after ``duration`` seconds, whatever the test does.
:func:`replay_locally` reproduces a client's record in-process (the plant chosen by the
server's HELLO description, the only way a client can tell the servers apart) and
:func:`assert_documented_accounting` checks it against hw/README.md.
"""

from __future__ import annotations

import functools
import math
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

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


SERVER_KINDS = ("python", "c")
BENCH_SERVER_DIR = Path(__file__).resolve().parent.parent / "hw" / "bench-server"


@functools.cache
def _build_c_server() -> tuple[Path | None, str]:
    """Build hw/bench-server once per session: (binary, "") or (None, why not)."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None or shutil.which("make") is None:
        return None, "no C compiler or make on PATH: the C bench server's tests are skipped"
    res = subprocess.run(
        ["make", "-C", str(BENCH_SERVER_DIR), f"CC={cc}", "BUILD=build"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if res.returncode != 0:  # a build that fails where a compiler exists is a failure
        raise RuntimeError(f"hw/bench-server: make failed:\n{res.stdout}{res.stderr}")
    return BENCH_SERVER_DIR / "build" / "bench-server", ""


def c_server_binary() -> Path:
    """The built C bench server; skips the calling test (with a warning) if it cannot be."""
    binary, why = _build_c_server()
    if binary is None:
        warnings.warn(why, stacklevel=2)
        pytest.skip(why)
    return binary


def server_cmd(kind, transport, watchdog, session_timeout, duration):
    """The command line of a ``kind`` server on a free port."""
    if kind == "python":
        return python_server_cmd(transport, watchdog, session_timeout, duration)
    if kind == "c":
        cmd = [str(c_server_binary()), "--port", "0", "--transport", transport]
        cmd += ["--watchdog-periods", str(watchdog), "--session-timeout", str(session_timeout)]
        return cmd + ["--duration", str(duration)]
    raise ValueError(f"kind: unknown server {kind!r}")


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
    cmd = server_cmd(kind, transport, watchdog, session_timeout, duration) + list(extra)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # "serving NAME on udp://127.0.0.1:PORT (...)"
    marker = f"{transport}://127.0.0.1:"
    if marker not in line:
        proc.kill()
        _, err = proc.communicate(timeout=5)
        raise RuntimeError(f"{kind} server did not start: {line!r} {err}")
    port = int(line.split(marker)[1].split()[0])
    return Served(proc=proc, port=port, kind=kind)


class CPlantTwin:
    """hw/bench-server's simulated plant, in Python, from its HELLO description: the range
    limits of the server, a play operator of half-width r, then a first-order lag."""

    def __init__(self, describe: dict, limits) -> None:
        plant = describe["plant"]
        self.gain = plant["gain_um_per_V"]
        self.r = plant["play_half_width_V"]
        self.a = math.exp(-describe["dt_s"] / plant["tau_s"])
        self.limits = limits

    def reset(self, seed=None) -> float:
        self.p = self.y = 0.0
        return self.y

    def step(self, u: float) -> float:
        lim = self.limits
        v = min(max(lim.offset_V + u, lim.v_min_V), lim.v_max_V)
        x = v - lim.offset_V
        self.p = max(x - self.r, min(x + self.r, self.p))
        self.y = self.a * self.y + (1.0 - self.a) * (self.gain * self.p)
        return self.y


def local_plant(rig):
    """The in-process twin of the plant behind ``rig``, chosen by its HELLO description."""
    if rig.server_describe.get("rig") == "bench-server":
        return CPlantTwin(rig.server_describe, rig.limits)
    return SimulatedBench()


def replay_locally(u, ticks, watchdog, seed=7, plant=None):
    """Reproduce the server's real-time record in-process: a reply with ``ticks = t`` means
    the rig first ran t - 1 missed periods holding the previous command (the safe command
    from the watchdog-th missed period on), then applied the new one (hw/README.md)."""
    local = SimulatedBench() if plant is None else plant
    safe_u = local.limits.safe_u_V
    y0 = local.reset(seed)
    held, out = 0.0, []
    for uk, tk in zip(u, ticks, strict=True):
        for m in range(tk - 1):
            local.step(held if m < watchdog - 1 else safe_u)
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
