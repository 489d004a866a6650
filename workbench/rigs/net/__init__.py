"""The network rig: any rig behind a small binary protocol on loopback (UDP or TCP).

The protocol (version 2) is specified in ``hw/README.md``, precisely enough for a C server
on the bench computer (§1.6; ``hw/bench-server/`` is one). One concept per module:

- :mod:`.wire` — the bytes: header, payload layouts, types, status bits, error codes;
- :mod:`.server` — :class:`RigServer`: sockets and sessions (one owner; everything else is
  dropped, counted and logged by :mod:`.events`);
- :mod:`.bench` — :class:`PacedBench`: the rig behind it, paced in real time, with the
  watchdog that drives the safe voltage, answering the owner's requests;
- :mod:`.client` — :class:`NetworkRig`: a :class:`~workbench.rigs.protocol.Rig` that
  controllers and :func:`workbench.trials.run_trial` use unchanged.
"""

from workbench.rigs.net.bench import PacedBench, ServerStats
from workbench.rigs.net.client import NetworkRig, RigError
from workbench.rigs.net.events import EventLog
from workbench.rigs.net.server import RigServer
from workbench.rigs.net.wire import *  # noqa: F403  (the wire names, for callers and tests)
from workbench.rigs.net.wire import __all__ as _wire_all

__all__ = [
    "EventLog",
    "NetworkRig",
    "PacedBench",
    "RigError",
    "RigServer",
    "ServerStats",
    *_wire_all,
]
