"""A rig file for a bench on the network (``kind = "network"``, e.g. ``hw/bench-network.toml``).

The file says where the bench server is (``[bench]``: host, port, transport), what the bench's
own limits are (``[limits]``: they must equal the server's HELLO reply, or nothing moves) and
how the workbench treats it between and during trials (``[safety]``). It is read by the one
rig loader (:func:`workbench.rigs.loader.load_rig_spec`) into :class:`NetworkBenchParams`;
:meth:`NetworkBenchParams.connect` opens the session and checks the limits
(:mod:`workbench.rigs.guarded`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from workbench.rigs.net.wire import DEFAULT_PORT, check_loopback
from workbench.rigs.protocol import VoltageLimits
from workbench.validation import check_int, check_positive

__all__ = ["NetworkBenchParams", "network_params_from_toml"]

#: The sections of a network rig file and their keys (anything else is refused).
SECTIONS = {
    "bench": ("description", "host", "port", "transport", "timeout_s"),
    "limits": ("dt_s", "v_min_V", "v_max_V", "offset_V", "slew_V_per_s", "safe"),
    "safety": ("safe_settle_s", "deadline_flag_fraction"),
}


@dataclass(frozen=True)
class NetworkBenchParams:
    """A bench server and the limits it must announce (all plain, picklable data).

    Attributes
    ----------
    description : str
        What the bench is (recorded in the artifacts' metadata).
    host : str
        ``127.0.0.1`` only (hw/README.md: the protocol is spoken on loopback).
    port : int
        The server's port (default 47110).
    transport : {"udp", "tcp"}
    timeout_s : float or None
        Reply timeout of the client (None: max(0.25 s, 200 periods), hw/README.md).
    dt_s : float
        Sample period the bench must announce, s (§2.4: 0.0005 s).
    limits : VoltageLimits
        Absolute range, offset, slew limit and safe mode the bench must announce
        (Table 1.1: [0, 150] V; §2.4: 30 V offset).
    safe_settle_s : float
        Time the bench is held at its safe voltage between two trials and before the
        first, s (the stage settles at the rest position before each trial).
    deadline_flag_fraction : float
        A trial whose server missed more than this fraction of its ticks
        (``missed_ticks / ticks``) is flagged in Table 6.1.
    """

    description: str
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    transport: str = "udp"
    timeout_s: float | None = None
    dt_s: float = 0.0005
    limits: VoltageLimits = field(default_factory=VoltageLimits)
    safe_settle_s: float = 0.2
    deadline_flag_fraction: float = 0.05

    def __post_init__(self) -> None:
        check_loopback(self.host)
        port = check_int(self.port, "port", minimum=1)
        if port > 65535:
            raise ValueError(f"port: must be <= 65535, got {port}")
        if self.transport not in ("udp", "tcp"):
            raise ValueError(f"transport: must be 'udp' or 'tcp', got {self.transport!r}")
        if self.timeout_s is not None:
            check_positive(self.timeout_s, "timeout_s")
        check_positive(self.dt_s, "dt_s")
        check_positive(self.safe_settle_s, "safe_settle_s", allow_zero=True)
        f = self.deadline_flag_fraction
        if not (isinstance(f, int | float) and math.isfinite(f) and 0.0 <= f <= 1.0):
            raise ValueError(f"deadline_flag_fraction: must lie in [0, 1], got {f!r}")

    @property
    def address(self) -> str:
        """``udp://127.0.0.1:47110``."""
        return f"{self.transport}://{self.host}:{self.port}"

    def to_dict(self) -> dict:
        """Plain dict for metadata."""
        d = dataclasses.asdict(self)
        d["limits"] = self.limits.to_dict()
        return d


def _flat(data: dict, source: str) -> dict:
    out = {}
    for section, body in data.items():
        if section == "kind":
            continue
        if section not in SECTIONS or not isinstance(body, dict):
            raise ValueError(
                f"rig: {source}: unknown section [{section}] (a network rig file has "
                f"{', '.join(f'[{s}]' for s in SECTIONS)})"
            )
        for key, value in body.items():
            if key not in SECTIONS[section]:
                raise ValueError(
                    f"rig: {source}: unknown key {section}.{key} (known: "
                    f"{', '.join(SECTIONS[section])})"
                )
            out[key] = value
    return out


def network_params_from_toml(
    path: str | Path, overrides: dict | None = None, *, source: str | None = None
) -> NetworkBenchParams:
    """Read a ``kind = "network"`` rig file; ``overrides`` are keys of its sections
    (``{"port": 47111}``, ``{"safe_settle_s": 0}``).

    Raises
    ------
    ValueError
        One line naming the file: an unknown section or key, a missing description, a bad
        value, an unknown override.
    """
    source = source or Path(path).as_posix()
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"rig: cannot read rig file {source}: {exc}") from None
    flat = _flat(data, source)
    known = {k for keys in SECTIONS.values() for k in keys}
    unknown = sorted(set(overrides or {}) - known)
    if unknown:
        raise ValueError(f"rig overrides: unknown network rig key(s) {unknown} for {source}")
    flat.update(overrides or {})
    if not isinstance(flat.get("description"), str) or not flat["description"].strip():
        raise ValueError(f"rig: {source}: [bench] needs a description (what the bench is)")
    lim_keys = ("v_min_V", "v_max_V", "offset_V", "slew_V_per_s", "safe")
    limits = {k: flat.pop(k) for k in lim_keys if k in flat}
    try:
        return NetworkBenchParams(limits=VoltageLimits(**limits), **flat)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rig: {source}: {exc}") from None
