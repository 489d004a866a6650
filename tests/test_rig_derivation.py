"""The default rig's driver and hysteresis follow from the fixed procedures of
workbench.rigs.derivation (issue 10: §3.4 Z–N ultimate gain, Table 1.1 loop width).

The procedures run on the shipped rig file and must give back the file's values, so the file
cites a committed computation; the K_u procedure is first checked on linear plants whose
ultimate gain and period are known in closed form.
"""

from __future__ import annotations

import math

import pytest

from workbench.controllers.mrac import DEFAULT_A_M
from workbench.rigs import derivation as D
from workbench.rigs.sim import DEFAULT_RIG_FILE, params_from_toml


class LinearLag:
    """y(k+1) = a y(k) + b u(k − delay): a first-order lag sampled as run_trial samples it."""

    dt_s = 0.0005

    def __init__(self, a: float, b: float, delay: int = 0) -> None:
        self.a, self.b, self.delay = a, b, delay

    def reset(self, seed=None) -> float:
        self.y = 0.0
        self.u = [0.0] * (self.delay + 1)
        return 0.0

    def step(self, u_V: float) -> float:
        self.u = [float(u_V), *self.u[:-1]]
        self.y = self.a * self.y + self.b * self.u[self.delay]
        return self.y


@pytest.mark.parametrize("a", [0.2, 0.6, 0.959])
def test_ultimate_gain_of_a_first_order_lag(a):
    """Pole a − bK crosses −1 at K_u = (1 + a)/b, oscillating at 2 samples (root locus)."""
    b = 0.87 * (1 - a)
    res = D.ultimate_gain(LinearLag(a, b))
    assert res.k_u == pytest.approx((1 + a) / b, rel=2 * D.KU_REL_TOL)
    assert res.p_u_samples == pytest.approx(2.0, rel=0.02)


@pytest.mark.parametrize("a", [0.3, 0.8])
def test_ultimate_gain_with_one_more_sample_of_delay(a):
    """z² − a z + bK: Jury gives K_u = 1/b, poles on the unit circle at arccos(a/2)."""
    b = 0.6 * (1 - a)
    res = D.ultimate_gain(LinearLag(a, b, delay=1))
    assert res.k_u == pytest.approx(1 / b, rel=2 * D.KU_REL_TOL)
    assert res.p_u_samples == pytest.approx(2 * math.pi / math.acos(a / 2), rel=0.03)
    assert res.p_u_s == pytest.approx(res.p_u_samples * LinearLag.dt_s)


def test_ku_targets_follow_the_thesis_kp():
    low, centre, high = D.ku_targets()
    assert centre == pytest.approx(0.926 / 0.45)
    assert low == pytest.approx(0.926 / 0.5)
    assert high / centre == pytest.approx(centre / low)


def test_rig_file_hysteresis_is_what_the_procedure_gives():
    """Table 1.1 width 15 % at Table 3.1's DC gain; the stroke stays >= 83 µm; the driver
    adds less than 1 point to the width."""
    p = params_from_toml(DEFAULT_RIG_FILE)
    h = D.derive_hysteresis(p, 15.0)
    assert p.thresholds_V == D.BASE_THRESHOLDS_V
    assert p.a0_um_per_V == pytest.approx(h.a0_um_per_V, abs=1e-4)
    for w, w0 in zip(p.weights_um_per_V, D.BASE_WEIGHTS_UM_PER_V, strict=True):
        assert w == pytest.approx(h.s * w0, abs=1e-4)
    width, gain = D.loop_width(p)
    assert width == pytest.approx(15.0, abs=0.02)
    assert gain == pytest.approx(D.gain_target_um_per_V(), abs=1e-3)
    assert h.stroke_um >= 83.0
    assert abs(D.driver_lag_width_points(p)) < 1.0


def test_rig_file_driver_is_what_the_procedure_gives():
    """R from K_u = K_p / 0.45 (§3.4 Z–N) by bisection, C = 10.8 µF (Table 1.1)."""
    p = params_from_toml(DEFAULT_RIG_FILE)
    low, centre, high = D.ku_targets()
    drv = D.derive_driver_R(p, centre)
    assert not drv.at_bound
    assert p.driver_R_ohm == pytest.approx(drv.R_ohm, abs=2 * D.R_TOL_OHM)
    assert D.ultimate_gain_of(p).k_u == pytest.approx(centre, rel=0.01)


def test_mrac_reference_pole_is_the_derived_driver_pole():
    """ERRATA 6: a_m = the actuator's dominant linear pole exp(−T_s/τ) on the derived rig."""
    p = params_from_toml(DEFAULT_RIG_FILE)
    assert DEFAULT_A_M == pytest.approx(math.exp(-p.dt_s / p.driver_tau_s), abs=0.01)
