"""The per-sample controller interface shared by every controller.

A controller never learns which rig it drives (ARCHITECTURE: the step interface). Each call
to :meth:`Controller.step` takes the measured displacement y(k) in µm, the reference preview
``yd_preview_um`` (``[0]`` is y_d(k), ``[j]`` is y_d(k+j) for ``j <= preview``) and the sample
index k, and returns the command u(k) in V relative to the driver offset (thesis §2.4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from workbench.validation import check_finite_scalar

#: Default command limits relative to the 30 V driver offset (§2.4): absolute [0, 150] V
#: (Table 1.1, maximum operating voltage 150 V).
DEFAULT_U_MIN_V = -30.0
DEFAULT_U_MAX_V = 120.0


@runtime_checkable
class Controller(Protocol):
    """Per-sample controller: ``reset``, ``step``, ``diagnostics`` and ``describe``.

    ``name`` is a plain name of the controller (``"pi"``, ``"mpc"``); which table row a
    variant fills is the catalogue's business (:mod:`workbench.reference.catalogue`).
    ``describe()`` returns the JSON-ready settings recorded with the trace.
    """

    name: str
    preview: int

    def reset(self) -> None: ...

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float: ...

    @property
    def diagnostics(self) -> dict[str, float]: ...

    def describe(self) -> dict: ...


@dataclass(frozen=True)
class CommandLimits:
    """Command limits in V relative to the driver offset (default absolute [0, 150] V)."""

    u_min_V: float = DEFAULT_U_MIN_V
    u_max_V: float = DEFAULT_U_MAX_V

    def __post_init__(self) -> None:
        lo = check_finite_scalar(self.u_min_V, "u_min_V")
        hi = check_finite_scalar(self.u_max_V, "u_max_V")
        if not lo < hi:
            raise ValueError(f"u_min_V: must be below u_max_V, got {lo} >= {hi}")
