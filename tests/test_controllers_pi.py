"""PI control of thesis §3.4 (K_p = 0.926, K_i = 1819): the K_i·T_s discretisation is stable on
the Table 3.1 model and the literal per-sample reading diverges (ERRATA 4); anti-windup;
limits; validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.controllers.base import CommandLimits, Controller
from workbench.controllers.pi import PIController, PIParams
from workbench.ident.arx import ARXModel

PLANT = ARXModel.table_3_1(a2_sign=-1)  # ERRATA 2
WIDE = CommandLimits(-1e300, 1e300)


def _closed_loop_spectral_radius(kp, ki_disc, plant=PLANT):
    """Largest |pole| of the loop C(z)G(z), C = K_p + K/(1 - z⁻¹) (sum includes e(k))."""
    a1, a2 = plant.a
    b1, b2 = plant.b
    den = np.polymul([1.0, a1, a2], [1.0, -1.0])
    num = np.polymul([0.0, b1, b2], [kp + ki_disc, -kp])
    return float(np.abs(np.roots(np.polyadd(den, num))).max())


def _run(ctrl, yd, plant=PLANT):
    a1, a2 = plant.a
    b1, b2 = plant.b
    y1 = y2 = u1 = u2 = 0.0
    ys = np.empty(yd.size)
    us = np.empty(yd.size)
    for k in range(yd.size):
        y = -a1 * y1 - a2 * y2 + b1 * u1 + b2 * u2
        u = ctrl.step(y, yd[k : k + 1], k)
        ys[k] = y
        us[k] = u
        y2, y1, u2, u1 = y1, y, u1, u
    return ys, us


def test_defaults_cite_thesis():
    p = PIParams()
    assert (p.kp, p.ki, p.ts_s) == (0.926, 1819.0, 0.0005)
    assert p.discretisation == "ts"
    assert p.ki_discrete == pytest.approx(0.9095, rel=1e-12)
    assert PIParams(discretisation="per_sample").ki_discrete == 1819.0
    c = PIController()
    assert isinstance(c, Controller)
    assert c.preview == 0


def test_closed_loop_poles_errata_4():
    """ERRATA 4 by the characteristic polynomial: K_i·T_s stable, K_i per sample not."""
    assert _closed_loop_spectral_radius(0.926, 1819 * 0.0005) < 1.0
    assert _closed_loop_spectral_radius(0.926, 1819.0) > 1.0


def test_ts_reading_is_stable_and_tracks():
    """u = K_p e + K_i T_s Σe on the Table 3.1 plant: the error to a constant reference decays
    to rounding level, and y_d1 (1 Hz) is tracked within 1 % of 10 µm."""
    yd = np.full(4000, 5.0)
    ys, _ = _run(PIController(PIParams(limits=WIDE)), yd)
    # Slowest pole |z| ≈ 0.973: after 4000 samples the error is at rounding level.
    assert abs(yd[-1] - ys[-1]) < 1e-9
    t = np.arange(20000) * 0.0005
    yd1 = 10 * np.sin(2 * np.pi * t)
    ys, us = _run(PIController(), yd1)
    assert np.abs(yd1 - ys)[10000:].max() < 0.1
    assert np.all(np.abs(us) < 30.0)


def test_per_sample_reading_diverges():
    """u = K_p e + K_i Σe: unbounded without limits (|y| grows ~45× per sample, the
    closed-loop pole near -45). With the default limits it never tracks y_d1: without
    anti-windup it bangs between the limits; with conditional integration every integration
    step would saturate, so the sum freezes and the loop sticks far from the reference."""
    yd = np.full(60, 1.0)
    ys, _ = _run(PIController(PIParams(discretisation="per_sample", limits=WIDE)), yd)
    assert np.abs(ys[-1]) > 1e50
    t = np.arange(4000) * 0.0005
    yd1 = 10 * np.sin(2 * np.pi * t)
    for aw in ("none", "conditional"):
        ys, us = _run(PIController(PIParams(discretisation="per_sample", anti_windup=aw)), yd1)
        assert np.abs(yd1 - ys)[1000:].max() > 10.0  # error larger than the amplitude
        at_limit = (us == 120.0) | (us == -30.0)
        if aw == "none":
            assert at_limit[1000:].mean() > 0.5


def test_law_matches_formula_when_unsaturated():
    """u(k) = K_p e(k) + K_i T_s Σ_{i<=k} e(i) exactly (no saturation)."""
    rng = np.random.default_rng(1)
    e = rng.normal(0, 3, 500)
    ctrl = PIController(PIParams(limits=WIDE))
    u = np.array([ctrl.step(0.0, np.array([ek]), k) for k, ek in enumerate(e)])
    expected = 0.926 * e + 1819 * 0.0005 * np.cumsum(e)
    np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12)


def test_conditional_integration_anti_windup():
    """An unreachable reference saturates the command; with conditional integration the sum
    stops growing (integral term stays at the limit) and the loop leaves the limit as soon as
    the reference comes back, unlike unconditional integration."""
    lim = CommandLimits(-30.0, 120.0)
    yd = np.concatenate([np.full(2000, 500.0), np.full(2000, 0.0)])
    out = {}
    for mode in ("conditional", "none"):
        ctrl = PIController(PIParams(anti_windup=mode, limits=lim))
        ys, us = _run(ctrl, yd)
        out[mode] = (ys, us, ctrl)
    ys, us, ctrl = out["conditional"]
    # During saturation the integral term never exceeds the limit by more than one sample.
    assert us[1999] == 120.0
    # After the reference drops, the command leaves +120 V at once (K_p e is large negative).
    assert us[2000] < 120.0
    # Unconditional integration holds the command at the limit long after the drop.
    _, us_none, _ = out["none"]
    assert np.all(us_none[2000:2100] == 120.0)
    assert np.abs(ys[3000:]).max() < np.abs(out["none"][0][3000:]).max()


def test_diagnostics_report_hold_and_saturation():
    ctrl = PIController(PIParams(limits=CommandLimits(-1.0, 1.0)))
    for k in range(5):
        ctrl.step(0.0, np.array([100.0]), k)
    d = ctrl.diagnostics
    assert d["saturated"] == 1.0
    assert d["integration_held"] == 1.0
    assert d["e_um"] == 100.0
    assert d["u_unsat_V"] > 1.0


@settings(max_examples=80, deadline=None)
@given(
    disc=st.sampled_from(["ts", "per_sample"]),
    aw=st.sampled_from(["conditional", "none"]),
    lo=st.floats(-50.0, 0.0),
    width=st.floats(0.1, 200.0),
    ys=st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=40),
    yds=st.lists(st.floats(-1e6, 1e6), min_size=40, max_size=40),
)
def test_never_leaves_limits(disc, aw, lo, width, ys, yds):
    lim = CommandLimits(lo, lo + width)
    ctrl = PIController(PIParams(discretisation=disc, anti_windup=aw, limits=lim))
    for k, y in enumerate(ys):
        u = ctrl.step(y, np.array([yds[k]]), k)
        assert lim.u_min_V <= u <= lim.u_max_V


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"kp": math.nan}, "kp"),
        ({"ki": math.nan}, "ki"),
        ({"ki": math.inf}, "ki"),
        ({"ts_s": 0.0}, "ts_s"),
        ({"ts_s": -0.0005}, "ts_s"),
        ({"discretisation": "tustin"}, "discretisation"),
        ({"anti_windup": "backcalc"}, "anti_windup"),
        ({"limits": None}, "limits"),
    ],
)
def test_bad_parameters_raise_naming_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}:"):
        PIParams(**kwargs)


def test_bad_step_inputs_raise():
    ctrl = PIController()
    with pytest.raises(ValueError, match=r"^y_um:"):
        ctrl.step(math.nan, np.array([0.0]), 0)
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.array([math.inf]), 0)
    with pytest.raises(ValueError, match=r"^yd_preview_um:"):
        ctrl.step(0.0, np.array([]), 0)


def test_tracks_y_d1_on_default_rig():
    """Closed loop on the default simulated bench (hw/pft1110-sim.toml) via run_trial: max
    steady-state error under 20 % of the amplitude (Table 6.1 reports 1 % for PI at 1 Hz)."""
    from workbench.rigs.sim import SimulatedBench
    from workbench.signals import reference, reference_amplitude_um
    from workbench.trial_metrics import trial_metrics
    from workbench.trials import run_trial

    res = run_trial(SimulatedBench.from_toml(), PIController(), reference("yd1"))
    assert res.status == "ok", res.reason
    m = trial_metrics(res.trace, reference_amplitude_um("yd1"))
    assert m["max_ss_error_percent"] < 20.0
