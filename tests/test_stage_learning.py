"""The learning stage (workbench.stages.learning), the lag artifacts, and the issue-13
variants through the campaign runner: a replayed learned feedforward reproduces the final
iteration's error; a learning that stopped improving says so in the trial's status."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lag_plant import LagStepper

from workbench.artifact_models import decode_artifacts
from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import run_case
from workbench.controllers.repetitive import RepetitiveController, RepetitiveParams
from workbench.controllers.zpetc import ZPETCParams
from workbench.ident.arx import ARXModel
from workbench.ident.lag import fit_lag, lag_excitation, lag_time_constant_s
from workbench.pipeline.executors import SerialExecutor
from workbench.rigs.loader import load_rig_spec
from workbench.rigs.model_rig import ModelRig
from workbench.signals import Signal
from workbench.stages.acquire import acquire
from workbench.stages.identify import _lag_outputs
from workbench.stages.learning import learning
from workbench.trials import run_trial

ROOT = Path(__file__).resolve().parents[1]
DT = 0.0005
PARAMS = {
    "rig": "hw/pft1110-slow.toml",
    "rig_overrides": {},
    "references": ["yd2"],
    "duration_s": 1.0,
    "iterations": 4,
    "seed": 1,
    "replay_seed": 1_000_000,
    "settle_s": 0.0,
    "steady_state_start_s": 0.5,
}


class Ctx:
    root = ROOT
    seed = 0

    def map(self, fn, items, what="items"):
        return SerialExecutor().map(fn, items)


def test_fit_lag_recovers_a_known_lag_from_its_prbs_record():
    sig = lag_excitation(DT)
    plant = LagStepper(-0.959, 0.049)
    y = np.empty(sig.values.size)
    y_k = 0.0
    for k, u in enumerate(sig.values):
        y[k] = y_k
        y_k = plant.step(u)
    m = fit_lag(sig.values, y, DT)
    np.testing.assert_allclose(
        [m.a[0], m.b[0]], [-0.959, 0.049], rtol=1e-6
    )  # means removed: exact up to the rest start
    assert lag_time_constant_s(m) == pytest.approx(-DT / np.log(0.959))


def test_fit_lag_refuses_a_record_that_is_no_lag():
    sig = lag_excitation(DT)
    with pytest.raises(ValueError, match="lag: the fit"):
        fit_lag(sig.values, -np.roll(sig.values, 1), DT)


@pytest.fixture(scope="module")
def stage_outputs():
    ctx = Ctx()
    acq = acquire(
        {},
        {"rig": PARAMS["rig"], "pi_duration_s": 1.0, "arx_duration_s": 1.0, "lag_duration_s": 4.0},
        ctx,
    )
    lag = _lag_outputs(acq["lag_ident_run"])
    return lag, learning(lag, PARAMS, ctx)


def test_the_lag_model_artifact_is_a_driver_lag(stage_outputs):
    lag, _ = stage_outputs
    frame = lag["lag_model"]
    assert frame.attrs["units"]["tau_s"] == "s"
    tau = float(frame["tau_s"].iloc[0])
    assert 0.005 < tau < 0.05  # the slow rig's driver (tau = 11.9 ms) plus the sensor lag


def test_learning_artifacts_carry_the_convergence_the_floor_and_the_status(stage_outputs):
    _, out = stage_outputs
    conv = out["learning_convergence"]
    assert list(conv["iteration"]) == [1, 2, 3, 4]
    assert list(conv["seed"]) == [1, 2, 3, 4]  # a new seed every iteration
    assert conv["max_error_percent"].iloc[-1] < conv["max_error_percent"].iloc[0]
    assert (conv["sensor_floor_um"] > 0).all()
    assert set(conv["status"]) <= {"converged", "stalled", "stopped", "running"}
    assert np.isfinite(conv["replay_max_error_percent"]).all()
    ff = out["learned_feedforward"]
    assert set(ff.columns) >= {"reference", "k", "t_s", "yd_um", "u_ff_V"}
    assert ff.attrs["meta"]["status"]["yd2"] == conv["status"].iloc[-1]


def test_the_ilc_variant_replays_the_final_iteration_exactly(stage_outputs):
    lag, out = stage_outputs
    conv = out["learning_convergence"]
    models = decode_artifacts(out, ["learned_feedforward"])
    spec = load_rig_spec(PARAMS["rig"], {}, root=ROOT)
    # the final iteration's seed: the replay sees the same noise and must give the same error
    case = CampaignCase(
        "ilc",
        "yd2",
        duration_s=1.0,
        seed=int(conv["seed"].iloc[-1]),
        rig=spec,
        models=models,
        steady_state_start_s=0.5,
    )
    _, row = run_case(case)
    assert row["max_ss_error_percent"] == pytest.approx(conv["max_error_percent"].iloc[-1])
    # ... and the learning's status reaches the trial's status when it stopped improving
    stalled = models["learned_feedforward"]["yd2"]
    models_stalled = {
        "learned_feedforward": {"yd2": type(stalled)(stalled.u_ff_V, "stalled", "no progress")}
    }
    _, row = run_case(CampaignCase("ilc", "yd2", duration_s=1.0, rig=spec, models=models_stalled))
    assert row["status"] == "stalled" and "no progress" in row["reason"]


def test_the_zpetc_and_repetitive_variants_run_on_the_identified_models(stage_outputs):
    lag, _ = stage_outputs
    spec = load_rig_spec(PARAMS["rig"], {}, root=ROOT)
    acq = acquire(
        {},
        {"rig": PARAMS["rig"], "pi_duration_s": 3.0, "arx_duration_s": 1.0, "lag_duration_s": 4.0},
        Ctx(),
    )
    from workbench.stages.identify import _pi_outputs

    pi = _pi_outputs(
        acq["pi_ident_run"],
        {
            "thresholds_V": list(np.arange(1.0, 17.0)),
            "method": "nnls",
            "skip_s": 0.1,
            "lm_max_nfev": 20,
            "asym_degree": 2,
        },
    )
    models = decode_artifacts(pi | lag, ["pi_model", "lag_model"])
    for key in ("zpetc_ff_pi", "zpetc_inv_pi", "zpetc_ff_ampc", "repetitive"):
        _, row = run_case(
            CampaignCase(
                key, "yd1", duration_s=1.0, rig=spec, models=models, steady_state_start_s=0.5
            )
        )
        assert row["status"] in ("ok", "stalled"), row["reason"]
        assert np.isfinite(row["max_ss_error_percent"])


def test_repetitive_control_that_does_not_reduce_the_error_says_stalled():
    """γ = 0.001: the correction barely moves, so the error stays as the base's (T = 1/1.3);
    with the default γ the error contracts every period (no stall)."""
    plant = ARXModel(a=(-0.959,), b=(0.049,))
    wrong = ARXModel(a=plant.a, b=(plant.b[0] * 1.3,))
    t = np.arange(1000) * DT
    ref = Signal("yd", t, 10 * np.sin(2 * np.pi * 20 * t), "um")
    rig = ModelRig(LagStepper(-0.959, 0.049), DT)
    slow = RepetitiveController(
        RepetitiveParams(0.05, ZPETCParams(dynamics=wrong), gain=0.001, learn_after_s=0.0)
    )
    run_trial(rig, slow, ref)
    assert slow.status[0] == "stalled" and "stopped improving" in slow.status[1]
    learning_rc = RepetitiveController(
        RepetitiveParams(0.05, ZPETCParams(dynamics=wrong), learn_after_s=0.0)
    )
    run_trial(rig, learning_rc, ref)
    assert learning_rc.status == ("ok", "")
