"""An example controller from outside the workbench: a lead-lag compensator with integral action.

    C(s) = K · (1 + s/ω_z) / (1 + s/ω_p) · (1 + ω_i/s)

discretised by Tustin's rule at the rig's sampling period. Nothing here is from the thesis:
it shows how a researcher puts their own controller on the bench without editing the
workbench. The pipeline file next to this module names it ``lead_lag:LeadLag`` and puts this
directory on the path (``python_path``), so the trials stage builds it in every worker, runs
it on every reference, and the metrics, the report and the recording pick it up like the
thesis's controllers.

The factory contract (:mod:`workbench.campaign.variants`): a callable taking one
``BuildContext`` (the reference, the rig's command limits, the decoded artifacts it
``needs``, its options) and returning an object with ``name``, ``preview``, ``reset()``,
``step(y_um, yd_preview_um, k) -> u_V``, ``diagnostics`` and ``describe()``. The class
attributes ``key``, ``label``, ``needs`` and ``options`` describe the variant.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from workbench.campaign.variants import BuildContext
from workbench.controllers.saturation import saturate


@dataclass(frozen=True)
class LeadLagParams:
    """Gains of the lead-lag + integral compensator (units in the names).

    Parameters
    ----------
    k_V_per_um : float
        Proportional gain K, V/µm.
    zero_hz, pole_hz : float
        Lead zero ω_z / 2π and pole ω_p / 2π, Hz (a lead when zero < pole).
    integral_hz : float
        Integral corner ω_i / 2π, Hz.
    dt_s : float
        Sampling period, s.

    The defaults keep the high-frequency gain K·pole/zero = 0.8 V/µm under the ultimate gain
    of the default rig's P loop (K_u = 2.06, ``workbench.rigs.derivation``); a short sweep of
    (K, zero) on ``hw/pft1110-sim.toml`` and ``hw/pft1110-slow.toml`` found them stable on
    both (the earlier 0.5 V/µm with a 30 Hz zero, 5 V/µm at high frequency, diverges on the
    default rig). They are an example's settings, not tuned for accuracy.
    """

    k_V_per_um: float = 0.4
    zero_hz: float = 150.0
    pole_hz: float = 300.0
    integral_hz: float = 60.0
    dt_s: float = 0.0005


class LeadLag:
    """Lead-lag + integral feedback on the tracking error e = y_d − y, saturated with
    anti-windup (the integrator holds while the command sits at a limit)."""

    key = "lead_lag"
    label = "lead-lag + integral (example)"
    needs: tuple[str, ...] = ()
    options: dict = {}
    name = "lead_lag"
    preview = 0

    def __init__(self, context: BuildContext) -> None:
        self.params = LeadLagParams(**context.options)
        self.limits = context.limits
        p = self.params
        # Tustin: s = (2/T)(z − 1)/(z + 1) on the lead-lag part.
        wz, wp = 2 * math.pi * p.zero_hz, 2 * math.pi * p.pole_hz
        c = 2.0 / p.dt_s
        a0 = 1 + c / wp
        self._b = (p.k_V_per_um * (1 + c / wz) / a0, p.k_V_per_um * (1 - c / wz) / a0)
        self._a1 = (1 - c / wp) / a0
        self._ki_dt = 2 * math.pi * p.integral_hz * p.dt_s
        self.reset()

    def reset(self) -> None:
        self._e1 = 0.0
        self._v1 = 0.0
        self._i = 0.0
        self._sat = 0

    def step(self, y_um: float, yd_preview_um: np.ndarray, k: int) -> float:
        e = float(yd_preview_um[0]) - y_um
        v = self._b[0] * e + self._b[1] * self._e1 - self._a1 * self._v1
        self._e1, self._v1 = e, v
        i_next = self._i + self._ki_dt * v
        u, self._sat = saturate(v + i_next, self.limits.u_min_V, self.limits.u_max_V)
        if self._sat == 0:
            self._i = i_next
        return u

    @property
    def diagnostics(self) -> dict[str, float]:
        return {"integral_V": self._i, "saturated": float(self._sat)}

    def describe(self) -> dict:
        return {"controller": self.name, **asdict(self.params)}
