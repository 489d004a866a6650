"""Drive limits at the rig boundary (Table 1.1: absolute [0, 150] V; §2.4: 30 V offset)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.rigs.limits import apply_limits, limit_drive
from workbench.rigs.protocol import VoltageLimits, check_command
from workbench.rigs.sim import BenchParams, SimulatedBench

LSB = 150.0 / 65535


@settings(max_examples=200, deadline=None)
@given(
    u=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=50),
    slew=st.sampled_from([0.0, 1e3, 2e4]),
)
def test_any_finite_command_stays_in_range_and_within_slew(u, slew):
    lim = VoltageLimits(slew_V_per_s=slew)
    v, clipped = apply_limits(np.array(u), lim, 5e-4, dac_lsb_V=LSB)
    assert np.all((v >= 0.0) & (v <= 150.0))
    if slew:
        dv = np.abs(np.diff(np.concatenate([[30.0], v])))
        assert np.all(dv <= slew * 5e-4 + LSB)
    req = np.array(u) + 30.0
    outside = (req < 0) | (req > 150)
    assert np.all(clipped[outside])  # every out-of-range request is flagged


def test_sequence_form_equals_kernel_in_the_simulator():
    lim = dataclasses.replace(BenchParams().limits, slew_V_per_s=3e4)
    b = SimulatedBench(BenchParams(limits=lim))
    b.reset(0)
    u = np.array([0.0, 200.0, 200.0, -100.0, 5.0, 5.0, 5.0, 119.0])
    _, rec = b.simulate(u)
    v, c = apply_limits(u, lim, b.dt_s, dac_lsb_V=b.params.dac_lsb_V)
    assert rec.v_abs_V.tobytes() == v.tobytes()
    assert np.array_equal(rec.clipped, c)


def test_limit_drive_scalar_cases():
    assert limit_drive(0.0, 30.0, 30.0, 0.0, 150.0, 0.0, 0.0) == (30.0, False)
    assert limit_drive(121.0, 30.0, 30.0, 0.0, 150.0, 0.0, 0.0) == (150.0, True)
    assert limit_drive(-31.0, 30.0, 30.0, 0.0, 150.0, 0.0, 0.0) == (0.0, True)
    assert limit_drive(10.0, 30.0, 30.0, 0.0, 150.0, 4.0, 0.0) == (34.0, True)
    v, c = limit_drive(120.0, 30.0, 30.0, 0.0, 150.0, 0.0, LSB)
    assert v == 150.0 and not c  # both range ends are on the DAC grid


def test_controller_side_limits_and_safe_voltage():
    lim = VoltageLimits()
    assert (lim.u_min_V, lim.u_max_V) == (-30.0, 120.0)
    assert lim.safe_V == 30.0 and lim.safe_u_V == 0.0
    assert VoltageLimits(safe="zero").safe_V == 0.0
    with pytest.raises(ValueError, match="^safe"):
        VoltageLimits(safe="maybe")
    with pytest.raises(ValueError, match="^offset_V"):
        VoltageLimits(offset_V=200.0)
    with pytest.raises(ValueError, match="^slew_V_per_s"):
        VoltageLimits(slew_V_per_s=-1.0)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "1.0x", None])
def test_check_command_refuses(bad):
    with pytest.raises(ValueError, match="^u_V: command must be"):
        check_command(bad)


def test_a_rig_file_cannot_raise_the_actuator_limits():
    # Table 1.1: the PFT-1110 takes at most 150 V; a rig whose limits exceed it is refused.
    from workbench.rigs.protocol import VoltageLimits
    from workbench.rigs.sim import BenchParams

    with pytest.raises(ValueError, match="^limits: the PFT-1110"):
        BenchParams(limits=VoltageLimits(v_min_V=-50.0, v_max_V=300.0))


def test_model_rig_applies_the_slew_limit_like_the_bench():
    from workbench.hysteresis.pi_model import PIModel, PIStepper
    from workbench.rigs.model_rig import ModelRig
    from workbench.rigs.protocol import VoltageLimits

    lim = VoltageLimits(slew_V_per_s=100.0)  # 0.05 V per 0.5 ms period
    rig = ModelRig(PIStepper(PIModel.table_2_1()), dt_s=0.0005, limits=lim)
    rig.reset()
    rig.step(50.0)
    assert rig.last_step.v_abs_V == pytest.approx(30.05, abs=1e-12)
    assert rig.last_step.clipped
