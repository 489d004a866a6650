"""The rig interface: what every bench (simulated, networked, real) offers a controller.

A rig advances one sampling period per :meth:`Rig.step` call (ARCHITECTURE, "the step
interface"). The command ``u_V`` is relative to the driver offset (thesis §2.4, 30 V); the rig
adds the offset and enforces the absolute drive limits [0, 150] V (Table 1.1) at its boundary,
whatever the controller asks (see :mod:`workbench.rigs.limits`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from workbench.validation import check_finite_scalar

#: Absolute drive limits of the PFT-1110 stack, V (Table 1.1: maximum operating voltage 150 V).
V_MIN_ABS_V = 0.0
V_MAX_ABS_V = 150.0
#: Driver offset voltage, V (thesis §2.4: "The offset voltage of the driver is set to 30V").
OFFSET_V = 30.0

SAFE_MODES = ("offset", "zero")


@dataclass(frozen=True)
class VoltageLimits:
    """Drive limits enforced at the rig boundary.

    Parameters
    ----------
    v_min_V, v_max_V : float
        Absolute drive limits in V (default [0, 150] V, Table 1.1).
    offset_V : float
        Driver offset in V added to every command (default 30 V, §2.4).
    slew_V_per_s : float
        Maximum rate of change of the absolute drive in V/s; 0 disables the limit
        (default 0: the thesis states none).
    safe : {"offset", "zero"}
        Safe voltage the rig drives on a refused command or a watchdog trip: ``"offset"``
        (absolute = ``offset_V``, i.e. u = 0, the rest position at which the sensor is zeroed;
        default) or ``"zero"`` (absolute 0 V, the de-energised stack).
    """

    v_min_V: float = V_MIN_ABS_V
    v_max_V: float = V_MAX_ABS_V
    offset_V: float = OFFSET_V
    slew_V_per_s: float = 0.0
    safe: str = "offset"

    def __post_init__(self) -> None:
        lo = check_finite_scalar(self.v_min_V, "v_min_V")
        hi = check_finite_scalar(self.v_max_V, "v_max_V")
        if not lo < hi:
            raise ValueError(f"v_min_V: must be below v_max_V, got {lo} >= {hi}")
        off = check_finite_scalar(self.offset_V, "offset_V")
        if not lo <= off <= hi:
            raise ValueError(f"offset_V: must lie in [{lo}, {hi}], got {off}")
        slew = check_finite_scalar(self.slew_V_per_s, "slew_V_per_s")
        if slew < 0:
            raise ValueError(f"slew_V_per_s: must be >= 0 (0 = no limit), got {slew}")
        if self.safe not in SAFE_MODES:
            raise ValueError(f"safe: must be one of {SAFE_MODES}, got {self.safe!r}")

    @property
    def u_min_V(self) -> float:
        """Lowest command relative to the offset, V (default -30 V)."""
        return self.v_min_V - self.offset_V

    @property
    def u_max_V(self) -> float:
        """Highest command relative to the offset, V (default +120 V)."""
        return self.v_max_V - self.offset_V

    @property
    def safe_V(self) -> float:
        """The safe absolute drive voltage, V."""
        return self.offset_V if self.safe == "offset" else max(self.v_min_V, 0.0)

    @property
    def safe_u_V(self) -> float:
        """The safe voltage as a command relative to the offset, V."""
        return self.safe_V - self.offset_V

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready) for metadata."""
        return asdict(self)


@dataclass(frozen=True)
class StepRecord:
    """What the rig did with the last command.

    Attributes
    ----------
    u_cmd_V : float
        Command as asked, relative to the offset, V (NaN for a refused non-finite command).
    v_abs_V : float
        Absolute drive actually applied (after clipping, slew limit, DAC quantisation), V.
    clipped : bool
        True when the limits changed the command (range or slew), or it was refused.
    safe : bool
        True when the rig was driving its safe voltage (refused command, watchdog).
    """

    u_cmd_V: float = 0.0
    v_abs_V: float = OFFSET_V
    clipped: bool = False
    safe: bool = False


@runtime_checkable
class Rig(Protocol):
    """A bench: one sampling period per :meth:`step` (docs/CONTRACTS.md)."""

    dt_s: float
    limits: VoltageLimits

    def reset(self, seed: int | None = None) -> float: ...

    def step(self, u_V: float) -> float: ...

    def close(self) -> None: ...

    @property
    def last_step(self) -> StepRecord: ...

    def describe(self) -> dict: ...


def check_command(u_V: float, name: str = "u_V") -> float:
    """Return ``u_V`` as a float, or raise ``ValueError`` for a non-number / NaN / inf."""
    try:
        val = float(u_V)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: command must be a number, got {u_V!r}") from None
    if not math.isfinite(val):
        raise ValueError(f"{name}: command must be finite, got {val}; rig driven to safe voltage")
    return val


def json_ready(obj):
    """A plain-JSON copy of ``obj`` for metadata (rig descriptions, Parquet schemas).

    Dict keys become strings, tuples and lists become lists, NumPy scalars and arrays become
    Python numbers and lists, and a non-finite float becomes its string (``"inf"``,
    ``"-inf"``, ``"nan"``), which strict JSON cannot hold. Anything else is returned as is.
    """
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj
