"""The closed-loop trial runner and the one-case runner (workbench.trials, workbench.campaign)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from workbench.campaign import CampaignCase, run_case, thesis_campaign
from workbench.comparison import compute_time_table, table_6_1
from workbench.controllers.base import CommandLimits
from workbench.controllers.mrac import MRACController, table_5_1_settings
from workbench.controllers.pi import PIController, PIParams
from workbench.hysteresis.bouc_wen import PseudoBoucWenParams, PseudoBoucWenStepper
from workbench.rigs.protocol import StepRecord, VoltageLimits
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trials import TRACE_UNITS, run_trial

DT = 0.0005
FIXED_COLUMNS = ["k", "t_s", "yd_um", "y_um", "e_um", "u_V", "v_abs_V", "clipped", "compute_ns"]


class PseudoBoucWenRig:
    """The model (5.10) as a tiny rig (A's stepper), with the rig-boundary clip of §2.4."""

    def __init__(self, params: PseudoBoucWenParams, y0: float = 0.0) -> None:
        self.dt_s = params.dt_s
        self.limits = VoltageLimits()
        self._stepper = PseudoBoucWenStepper(params, y0=y0)
        self._y0 = y0
        self.last_step = StepRecord()

    def reset(self, seed=None) -> float:
        self._stepper.reset()
        return self._y0

    def step(self, u_V: float) -> float:
        lim = self.limits
        u = min(max(u_V, lim.u_min_V), lim.u_max_V)
        self.last_step = StepRecord(u_V, u + lim.offset_V, u != u_V, False)
        return self._stepper.step(u)

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        return {"rig": "pseudo Bouc-Wen (5.10)"}


class ConstantCommand:
    """A controller that always asks for the same voltage (real, trivial)."""

    def __init__(self, u_V: float, preview: int = 0) -> None:
        self.name = "constant"
        self.preview = preview
        self.u = u_V
        self.windows: list[np.ndarray] = []
        self.diagnostics = {"flag": 1.0}

    def reset(self) -> None:
        self.windows.clear()

    def step(self, y_um, yd_preview_um, k):
        self.windows.append(np.array(yd_preview_um))
        return self.u

    def describe(self) -> dict:
        return {"controller": self.name, "u_V": self.u}


class RaisesAt:
    """A controller that raises at a given sample."""

    name = "raises"
    preview = 0
    diagnostics: dict = {}

    def __init__(self, k_fail: int) -> None:
        self.k_fail = k_fail

    def reset(self) -> None:
        pass

    def step(self, y_um, yd_preview_um, k):
        if k == self.k_fail:
            raise RuntimeError("boom")
        return 0.0

    def describe(self) -> dict:
        return {"controller": self.name}


@pytest.fixture(scope="module")
def yd1_1s():
    return reference("yd1", dt_s=DT, duration_s=1.0)


def test_trace_columns_units_and_timing(yd1_1s):
    rig = SimulatedBench()
    res = run_trial(rig, PIController(), yd1_1s)
    tr = res.trace
    assert res.status == "ok" and res.reason == ""
    assert list(tr.columns[: len(FIXED_COLUMNS)]) == FIXED_COLUMNS
    assert len(tr) == len(yd1_1s) == res.n_planned
    assert tr.attrs["units"]["t_s"] == "s" and tr.attrs["units"]["e_um"] == "um"
    assert set(TRACE_UNITS) <= set(tr.attrs["units"])
    assert tr.attrs["reference"] == "yd1" and tr.attrs["controller"] == "pi"
    # Error convention e = y_d − y, exactly.
    np.testing.assert_array_equal(tr["e_um"], tr["yd_um"] - tr["y_um"])
    np.testing.assert_array_equal(tr["yd_um"], yd1_1s.values)
    np.testing.assert_array_equal(tr["k"], np.arange(len(tr)))
    # Applied drive = command + 30 V offset within one 16-bit DAC step of the 150 V span.
    lsb = 150.0 / 2**16
    assert np.max(np.abs(tr["v_abs_V"] - (tr["u_V"] + 30.0))) <= lsb
    assert tr["compute_ns"].dtype == np.int64 and (tr["compute_ns"] > 0).all()
    # PI diagnostics arrive as est_* columns.
    assert {"est_e_um", "est_sum_e_um", "est_saturated"} <= set(tr.columns)


def test_first_measurement_is_the_reset_reading(yd1_1s):
    rig = SimulatedBench()
    y0 = rig.reset(7)
    res = run_trial(SimulatedBench(), ConstantCommand(0.0), yd1_1s, seed=7)
    assert res.trace["y_um"].iloc[0] == y0


def test_mrac_diagnostics_columns(yd1_1s):
    res = run_trial(SimulatedBench(), MRACController(table_5_1_settings("yd1")), yd1_1s)
    for col in ("est_alpha", "est_beta", "est_gamma", "est_epsilon", "est_u_x"):
        assert col in res.trace.columns
        assert np.all(np.isfinite(res.trace[col]))


def test_preview_window_padded_with_last_value():
    sig = reference("yd1", dt_s=DT, duration_s=0.01)  # 20 samples
    c = ConstantCommand(0.0, preview=3)
    run_trial(SimulatedBench(), c, sig)
    assert len(c.windows) == 20
    np.testing.assert_array_equal(c.windows[0], sig.values[:4])
    np.testing.assert_array_equal(c.windows[-1], np.full(4, sig.values[-1]))
    v = sig.values
    np.testing.assert_array_equal(c.windows[-2], [v[-2], v[-1], v[-1], v[-1]])


def test_unstable_pi_stops_with_reason_and_command_stays_in_limits(yd1_1s):
    # K_p = 500 V/µm: far beyond the stable range of the loop; the command bangs between
    # the limits and the runner stops it.
    unstable = PIController(PIParams(kp=500.0, ki=1e6))
    res = run_trial(SimulatedBench(), unstable, yd1_1s, stop_on_saturation_s=0.05)
    assert res.status == "diverged"
    assert res.reason
    assert len(res.trace) < len(yd1_1s)
    u = res.trace["u_V"].to_numpy()
    assert u.min() >= -30.0 and u.max() <= 120.0
    assert (res.trace["v_abs_V"] >= 0.0).all() and (res.trace["v_abs_V"] <= 150.0).all()


def test_held_at_limit_stops_after_stated_time(yd1_1s):
    res = run_trial(SimulatedBench(), ConstantCommand(1e6), yd1_1s, stop_on_saturation_s=0.1)
    assert res.status == "diverged" and "voltage limits" in res.reason
    assert len(res.trace) == round(0.1 / DT)  # stops on the 200th clipped sample
    assert (res.trace["u_V"] == 120.0).all()


def test_output_beyond_bound_and_non_finite_command(yd1_1s):
    # On the model (5.10) a constant large u_x step makes |y| grow without bound.
    plant = PseudoBoucWenParams(alpha=0.007, beta=0.001, gamma=-0.0015, dt_s=DT)
    res = run_trial(PseudoBoucWenRig(plant), ConstantCommand(100.0), yd1_1s, y_bound_um=50.0)
    assert res.status == "diverged" and "um >" in res.reason
    res = run_trial(SimulatedBench(), ConstantCommand(math.nan), yd1_1s)
    assert res.status == "diverged" and "non-finite command" in res.reason
    assert len(res.trace) == 0


def test_controller_exception_is_recorded(yd1_1s):
    res = run_trial(SimulatedBench(), RaisesAt(5), yd1_1s)
    assert res.status == "failed"
    assert "RuntimeError" in res.reason and "boom" in res.reason and "k = 5" in res.reason
    assert len(res.trace) == 5


def test_command_limits_from_rig_and_explicit(yd1_1s):
    res = run_trial(
        SimulatedBench(), ConstantCommand(50.0), yd1_1s, limits=CommandLimits(-5.0, 5.0)
    )
    assert res.trace["u_V"].max() == 5.0 and res.status == "diverged"
    assert res.info["limits_V"] == (-5.0, 5.0)


def test_bad_arguments_raise_named_errors(yd1_1s):
    with pytest.raises(ValueError, match="^reference"):
        run_trial(SimulatedBench(), PIController(), reference("yd1", dt_s=0.001, duration_s=0.1))
    with pytest.raises(ValueError, match="^controller"):
        run_trial(SimulatedBench(), object(), yd1_1s)
    with pytest.raises(ValueError, match="^stop_on_saturation_s"):
        run_trial(SimulatedBench(), PIController(), yd1_1s, stop_on_saturation_s=0.0)


def test_cases_pickle_and_round_trip():
    cases = thesis_campaign()
    assert len(cases) == 24
    assert {c.controller for c in cases} == {
        "feedforward",
        "pi",
        "mpc",
        "ampc_np3",
        "ampc_np5",
        "mrac",
    }
    c = cases[5]
    assert pickle.loads(pickle.dumps(c)) == c
    assert CampaignCase.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="^controller"):
        CampaignCase("lqr", "yd1")
    with pytest.raises(ValueError, match="^reference"):
        CampaignCase("pi", "yd7")


def _built(key: str, ref: str, **options):
    from workbench.campaign import BuildContext, build_controller
    from workbench.campaign.variants import merge_options
    from workbench.reference.catalogue import variant

    v = variant(key)
    return build_controller(BuildContext(v, ref, CommandLimits(), {}, merge_options(v, options)))


def test_variants_are_built_with_thesis_settings():
    from workbench.reference import load_table
    from workbench.reference.catalogue import thesis_number

    t51 = load_table("table_5_1_mrac_settings").set_index("reference")
    assert _built("mrac", "yd2").params.gain == t51.loc["yd2", "adaptive_gain"]  # Table 5.1
    assert _built("ampc_np5", "yd1").n_p == 5
    assert _built("pi", "yd1").params.kp == thesis_number("pi_gains_kp")  # §3.4
    with pytest.raises(ValueError, match="^options: n_p is fixed"):
        _built("ampc_np3", "yd1", n_p=5)


def test_campaign_with_an_unstable_case_completes():
    short = dict(duration_s=0.5)
    cases = [
        CampaignCase("pi", "yd1", **short),
        CampaignCase("mrac", "yd2", **short),
        CampaignCase("ampc_np3", "yd1", **short),
        CampaignCase(
            "pi", "yd1", options={"kp": 500.0}, label="unstable", stop_on_saturation_s=0.05, **short
        ),
        CampaignCase("pi", "yd3", options={"kp": "bad"}, label="badopt", **short),
    ]
    from concurrent.futures import ProcessPoolExecutor

    import pandas as pd

    with ProcessPoolExecutor(max_workers=2) as pool:  # a real pool, as the pipeline's executor
        out = list(pool.map(run_case, cases))
    traces = {c.case_id: tr for c, (tr, _) in zip(cases, out, strict=True)}
    m = pd.DataFrame([row for _, row in out])
    assert list(m["case_id"]) == [c.case_id for c in cases]
    st = dict(zip(m["case_id"], m["status"], strict=True))
    assert st["pi-yd1"] == "ok" and st["mrac-yd2"] == "ok" and st["ampc_np3-yd1"] == "ok"
    assert st["pi-yd1-unstable"] == "diverged"
    assert (
        st["pi-yd3-badopt"] == "failed"
        and "kp" in m.set_index("case_id").loc["pi-yd3-badopt", "reason"]
    )
    assert len(traces["pi-yd1"]) == 1000
    tab = table_6_1(m)
    assert {"measured_percent", "thesis_percent", "ratio"} <= set(tab.columns)
    row = tab[(tab.controller == "mrac") & (tab.reference == "yd2")].iloc[0]
    assert row["thesis_percent"] == 1.0  # Table 6.1, MRAC at 10 Hz
    ct = compute_time_table(m)
    amp = ct[ct.controller == "ampc_np3"].iloc[0]
    assert amp["thesis_mean_us"] == pytest.approx(364.4)  # §4.4, 1 Hz


def test_run_case_in_process_returns_trace_with_case_metadata():
    case = CampaignCase("mpc", "yd4", duration_s=0.2)
    trace, m = run_case(case)
    assert m["status"] == "ok" and m["n_steps"] == 400
    assert trace.attrs["case"]["controller"] == "mpc"
    assert m["table_6_1_row"] == "mpc"


@pytest.mark.parametrize(
    "variant",
    [
        "pi",
        "mpc",
        "ampc_np3",
        "ampc_np5",
        "mrac",
        "ff_pi",
    ],
)
def test_each_controller_tracks_yd1_on_default_rig(variant):
    # Feedforward is checked with the inverse of the PI model identified on the rig in
    # tests/test_controllers_feedforward.py (with Table 2.1's inverse it misses this rig).
    # 10 s on y_d1 (1 Hz, 10 µm), steady state t ≥ 5 s: max error under 20 % of the amplitude.
    _, m = run_case(CampaignCase(variant, "yd1"))
    assert m["status"] == "ok", m["reason"]
    assert m["max_ss_error_percent"] < 20.0


def test_trace_attrs_are_json_ready_with_model_options():
    # The pipeline passes identified models to the cases; the trace metadata must still
    # serialise (Parquet schema metadata is JSON).
    import json

    from workbench.campaign import Knobs
    from workbench.hysteresis.pi_model import PIModel

    case = CampaignCase(
        "feedforward",
        "yd1",
        duration_s=0.05,
        models={"pi_model": PIModel.table_2_1()},
        knobs=Knobs(feedforward_inverse="identified"),
        options={"target": "current"},
    )
    trace, m = run_case(case)
    assert m["status"] == "ok"
    text = json.dumps(trace.attrs)
    assert "pi_model" in text and trace.attrs["case"]["controller"] == "feedforward"
    assert trace.attrs["controller_settings"]["controller"] == "feedforward"


def test_controllers_get_the_rigs_command_limits():
    # Anti-windup and saturation-aware states must act on what the rig applies.
    from workbench.campaign import BuildContext, build_controller
    from workbench.controllers.base import CommandLimits
    from workbench.reference.catalogue import VARIANTS

    lim = CommandLimits(-10.0, 40.0)
    for key in ("feedforward", "pi", "mpc", "ampc_np3", "mrac"):
        ctrl = build_controller(BuildContext(VARIANTS[key], "yd1", lim, {}, VARIANTS[key].options))
        assert ctrl.params.limits == lim, key
    ff_pi = build_controller(BuildContext(VARIANTS["ff_pi"], "yd1", lim))
    assert ff_pi.params.feedback.limits == lim
