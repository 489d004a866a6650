"""A rig made of a model: any per-sample model stepper behind the :class:`Rig` protocol.

The thesis checks its MRAC on the model (5.10) itself (§5.4). Wrapping a model stepper as a
rig lets the same trial runner and controller objects run on a model plant, on the simulated
bench, on the network rig or on a replay (ARCHITECTURE: controllers never learn which rig
they drive).
"""

from __future__ import annotations

import math
from typing import Any

from workbench.rigs.limits import limit_drive
from workbench.rigs.protocol import StepRecord, VoltageLimits, check_command
from workbench.validation import check_finite_scalar, check_positive

#: Limits for a pure model plant, which has no driver: effectively unlimited, offset 0 V.
UNLIMITED = VoltageLimits(v_min_V=-1e9, v_max_V=1e9, offset_V=0.0)


class ModelRig:
    """Run a model stepper (``reset(...)``, ``step(u) -> y``) as a rig.

    Parameters
    ----------
    stepper : object
        A per-sample model, e.g. :class:`workbench.hysteresis.bouc_wen.PseudoBoucWenStepper`
        or :class:`workbench.hysteresis.pi_model.PIStepper`. Its ``reset()`` is called with no
        arguments, so it must restore its own initial state.
    dt_s : float
        Sample period, s.
    y0_um : float
        The first measurement returned by :meth:`reset` (the model's initial output), µm.
    limits : VoltageLimits
        Limits applied to the command before it reaches the model, range and slew rate, as at
        the simulated bench (:func:`workbench.rigs.limits.limit_drive`; default none: a model
        plant has no driver; the offset is 0 V so the command is the model input).
    name : str
        Label for :meth:`describe`.
    """

    def __init__(
        self,
        stepper: Any,
        dt_s: float,
        y0_um: float = 0.0,
        limits: VoltageLimits = UNLIMITED,
        name: str = "model",
    ) -> None:
        for attr in ("reset", "step"):
            if not callable(getattr(stepper, attr, None)):
                raise ValueError(f"stepper: must have a callable {attr}()")
        if not isinstance(limits, VoltageLimits):
            raise ValueError("limits: must be a VoltageLimits")
        self.stepper = stepper
        self.dt_s = check_positive(dt_s, "dt_s")
        self.y0_um = check_finite_scalar(y0_um, "y0_um")
        self.limits = limits
        self.name = str(name)
        self._last = StepRecord(0.0, limits.offset_V, False, False)

    def reset(self, seed: int | None = None) -> float:
        """Reset the model; ``seed`` is ignored (a model plant has no noise)."""
        self.stepper.reset()
        self._last = StepRecord(0.0, self.limits.offset_V, False, False)
        return self.y0_um

    def step(self, u_V: float) -> float:
        """Apply ``u_V`` (clipped to the limits) to the model; return its next output."""
        u = check_command(u_V)
        lim = self.limits
        max_dv = lim.slew_V_per_s * self.dt_s
        v, clipped = limit_drive(
            u, self._last.v_abs_V, lim.offset_V, lim.v_min_V, lim.v_max_V, max_dv, 0.0
        )
        v = float(v)
        self._last = StepRecord(u, v, bool(clipped), False)
        y = float(self.stepper.step(v - lim.offset_V))
        if not math.isfinite(y):
            raise ValueError(f"stepper: model output is not finite ({y})")
        return y

    def close(self) -> None:
        """Nothing to release."""

    @property
    def last_step(self) -> StepRecord:
        """What the rig did with the last command."""
        return self._last

    def describe(self) -> dict:
        """Metadata for artifacts."""
        return {
            "kind": "model",
            "name": self.name,
            "dt_s": self.dt_s,
            "stepper": type(self.stepper).__name__,
            "limits": self.limits.to_dict(),
        }
