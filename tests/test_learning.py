"""The learning loop (workbench.learning): new noise every iteration, replay reproduces the last
iteration, the Parquet artifact round-trips, statuses are stated, wiping restores the rest."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from workbench.controllers.ilc import InverseModelILC, PTypeILC
from workbench.ident.arx import ARXModel
from workbench.learning import (
    LearnedFeedforward,
    LearnedFeedforwardParams,
    identify_lag,
    learn,
    prepare,
    read_feedforward,
    replay,
    run_open_loop,
    wiping_excitation,
    write_feedforward,
)
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trials import run_trial

DT = 0.0005


@pytest.fixture(scope="module")
def rig():
    return SimulatedBench.from_toml("hw/pft1110-fast.toml")


@pytest.fixture(scope="module")
def short_run(rig):
    lag = identify_lag(rig)
    ref = reference("yd2", DT, duration_s=1.0)
    res = learn(rig, ref, InverseModelILC(lag), iterations=8, floor_um=0.004, steady_start_s=0.5)
    return lag, ref, res


def test_learning_converges_on_the_rig_with_a_new_seed_every_iteration(short_run):
    _, _, res = short_run
    h = res.history
    assert h["seed"].is_unique and len(h) == 8
    pct = h["max_error_percent"].to_numpy()
    assert pct[-1] < 0.01 * pct[0]  # 25 % -> below 0.25 % in 8 iterations
    assert res.status in ("converged", "stalled", "running") and res.reason
    assert np.isfinite(h["max_true_error_percent"].iloc[-1])  # the simulator exposes the truth


def test_replay_with_the_same_seed_reproduces_the_last_iteration(rig, short_run):
    _, ref, res = short_run
    last = res.history.iloc[-1]
    y, _ = run_open_loop(rig, res.u_V, int(last["seed"]))
    np.testing.assert_array_equal(y, res.last_y_um)
    again = replay(rig, res.u_V, ref, seed=int(last["seed"]), steady_start_s=0.5)
    assert again["max_error_um"] == last["max_error_um"]
    other = replay(rig, res.u_V, ref, seed=123_456, steady_start_s=0.5)  # unseen noise
    assert other["max_error_um"] != last["max_error_um"]
    assert other["max_error_um"] < 2 * last["max_error_um"]


def test_parquet_artifact_round_trips_and_replays_through_run_trial(tmp_path, rig, short_run):
    _, ref, res = short_run
    path = tmp_path / "ilc.parquet"
    write_feedforward(path, res, ref)
    df, meta = read_feedforward(path)
    assert list(df.columns) == ["k", "t_s", "yd_um", "u_ff_V"]
    assert meta["units"]["u_ff_V"].startswith("V") and meta["status"] == res.status
    np.testing.assert_array_equal(df["u_ff_V"].to_numpy(), res.u_V)
    assert len(meta["history"]["iteration"]) == 8
    # a later trial replays it without learning (no settle: run_trial resets and starts)
    seed = int(res.history["seed"].iloc[-1])
    y, _ = run_open_loop(rig, res.u_V, seed, settle_s=0.0)
    tr = run_trial(
        rig, LearnedFeedforward(LearnedFeedforwardParams(df["u_ff_V"].to_numpy())), ref, seed=seed
    )
    np.testing.assert_array_equal(tr.trace["y_um"].to_numpy(), y)


def test_bad_artifacts_are_refused_in_one_line(tmp_path):
    with pytest.raises(ValueError, match="path: no learned feedforward"):
        read_feedforward(tmp_path / "missing.parquet")
    other = tmp_path / "other.parquet"
    pd.DataFrame({"x": [1.0]}).to_parquet(other)
    with pytest.raises(ValueError, match="not a learned feedforward"):
        read_feedforward(other)
    with pytest.raises(ValueError, match="u_ff_V: must be"):
        LearnedFeedforwardParams(np.array([np.nan]))


def test_a_diverging_law_is_stopped_with_its_status(rig):
    """A P-type law with the wrong sign: the error grows, learning stops at once."""
    ref = reference("yd1", DT, duration_s=1.0)
    res = learn(rig, ref, PTypeILC(kp_V_per_um=-0.5), iterations=10, floor_um=0.004)
    assert res.status == "stopped" and "grew" in res.reason
    assert len(res.history) < 10


def test_the_reference_must_match_the_rig_period(rig):
    ref = reference("yd1", 0.001, duration_s=0.5)
    with pytest.raises(ValueError, match="reference: sampling period"):
        learn(rig, ref, PTypeILC(), iterations=1, floor_um=0.004)
    with pytest.raises(ValueError, match="prepare: must be one of"):
        learn(rig, reference("yd1", DT, 0.5), PTypeILC(), iterations=1, floor_um=1, mode="x")


def test_wiping_excitation_decays_and_leaves_the_stack_near_rest(rig):
    u = wiping_excitation(DT)
    assert abs(u[0]) == 0.0 and np.max(np.abs(u[-20:])) < 0.01 * np.max(np.abs(u))
    # drive the stack far off first, then prepare with the wipe: back near the rest position
    rig.reset(0)
    for _ in range(2000):
        rig.step(40.0)
    assert rig.position_um > 20.0
    y = prepare(rig, 1, settle_s=1.0, mode="wipe")
    assert abs(y) < 0.5 and abs(rig.position_um) < 0.5


def test_identify_lag_finds_a_stable_first_order_lag(rig):
    m = identify_lag(rig)
    assert isinstance(m, ARXModel) and len(m.a) == 1
    assert -1.0 < m.a[0] < 0.0 and 0.8 < m.dc_gain < 1.5


def test_the_learned_command_never_leaves_the_rig_limits():
    """A reference that needs ~8.3 V on a rig limited to ±5 V: the law learns up to the limits
    (projection after every update) and never beyond."""
    from workbench.rigs.model_rig import ModelRig
    from workbench.rigs.protocol import VoltageLimits

    class Lag:
        def reset(self):
            self.y = 0.0

        def step(self, u):
            self.y = 0.959 * self.y + 0.041 * 1.2 * u
            return self.y

    rig = ModelRig(Lag(), DT, limits=VoltageLimits(v_min_V=-5.0, v_max_V=5.0, offset_V=0.0))
    law = InverseModelILC(ARXModel(a=(-0.959,), b=(0.041 * 1.2,)), limits=(-1e3, 1e3))
    ref = reference("yd1", DT, duration_s=1.0)
    res = learn(rig, ref, law, iterations=4, floor_um=0.004, steady_start_s=0.0)
    assert np.all(np.abs(res.u_V) <= 5.0) and np.isclose(np.max(np.abs(res.u_V)), 5.0)
    assert res.status in ("stalled", "running")  # 10 um is out of reach: stated, not hidden


class _SteppedOnly:
    """The simulator seen through the bare Rig protocol (no ``simulate``, no ``fused_kernel``):
    :func:`run_open_loop` then steps it one Python call per sample."""

    def __init__(self, bench: SimulatedBench) -> None:
        self._bench = bench
        self.dt_s, self.limits = bench.dt_s, bench.limits

    def reset(self, seed=None):
        return self._bench.reset(seed)

    def step(self, u_V):
        return self._bench.step(u_V)

    @property
    def position_um(self):
        return self._bench.position_um


@pytest.mark.parametrize(("mode", "settle_s"), [("reset", 0.0), ("reset", 0.2), ("wipe", 0.1)])
def test_compiled_open_loop_is_bitwise_the_step_loop(rig, mode, settle_s):
    """The simulator's compiled paths (the settle and the wipe by ``simulate``, the scored
    iteration's truth by the truth kernel) give exactly the readings, true displacements and
    final state that stepping the same bench through the Rig protocol gives."""
    u = 5.0 * np.random.default_rng(3).standard_normal(3000)
    y, x = run_open_loop(rig, u, 17, settle_s, mode)
    state = rig.state
    stepped = _SteppedOnly(SimulatedBench(rig.params))
    y_s, x_s = run_open_loop(stepped, u, 17, settle_s, mode)
    np.testing.assert_array_equal(y, y_s)
    np.testing.assert_array_equal(x, x_s)
    assert np.isfinite(x).all()
    np.testing.assert_array_equal(state, stepped._bench.state)
