"""The simulated bench's I/O delay (issue 10 item 1): ``io_delay_samples`` whole periods
between command and measurement, beyond the one period of Eq. (3.2), in every path."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from workbench.campaign.variants import (
    BuildContext,
    Knobs,
    build_controller,
    merge_options,
    stand_in_models,
)
from workbench.cli import main
from workbench.reference.catalogue import VARIANTS
from workbench.rigs import load_rig_spec
from workbench.rigs.sim import (
    DEFAULT_RIG_FILE,
    MAX_IO_DELAY_SAMPLES,
    BenchParams,
    SimulatedBench,
    params_from_toml,
)
from workbench.signals import reference
from workbench.trials import command_limits, run_trial

#: A 2 V command step after 10 samples at rest, held for 300 samples.
STEP_U_V = np.r_[np.zeros(10), np.full(300, 2.0)]


def _bench(n_delay: int) -> SimulatedBench:
    return SimulatedBench(BenchParams(io_delay_samples=n_delay))


def test_a_delay_of_two_shifts_the_step_response_by_exactly_two_samples():
    plain, late = _bench(0), _bench(2)
    y0_plain, y0_late = plain.reset(5), late.reset(5)
    y_plain, _ = plain.simulate(STEP_U_V)
    y_late, _ = late.simulate(STEP_U_V)
    assert y0_late == y0_plain
    # same noise seed: the delayed readings are the undelayed ones, two periods later
    assert y_late[2:].tobytes() == y_plain[:-2].tobytes()
    # before them the register holds the rest reading that reset returned
    assert y_late[:2].tolist() == [y0_plain, y0_plain]
    assert np.ptp(y_plain[:-2]) > 1.0  # the step really moved the stage


def test_per_step_and_whole_sequence_agree_bitwise_with_a_delay():
    a, b = _bench(3), _bench(3)
    a.reset(2)
    b.reset(2)
    ya, _ = a.simulate(STEP_U_V)
    yb = np.array([b.step(u) for u in STEP_U_V])
    assert ya.tobytes() == yb.tobytes()
    # reset refills the register: the same run again gives the same bytes
    a.reset(2)
    assert a.simulate(STEP_U_V)[0].tobytes() == ya.tobytes()


def _pi(rig):
    v = VARIANTS["pi"]
    models = stand_in_models()
    ctx = BuildContext(
        v,
        "yd1",
        command_limits(rig),
        {n: models[n] for n in v.needs if n in models},
        merge_options(v, None),
        Knobs(feedforward_inverse="identified"),
    )
    return build_controller(ctx)


def _trial(n_delay: int, fused: bool):
    sig = reference("yd1", dt_s=0.0005, duration_s=0.3)
    rig = _bench(n_delay)
    return run_trial(rig, _pi(rig), sig, seed=3, fused=fused, timing=False)


def test_the_fused_loop_is_bitwise_the_step_loop_with_a_delay():
    step, fused = _trial(2, fused=False), _trial(2, fused=True)
    assert (step.status, step.reason) == (fused.status, fused.reason) == ("ok", "")
    assert list(step.trace.columns) == list(fused.trace.columns)
    for col in step.trace.columns:
        if col != "compute_ns":
            a, b = step.trace[col].to_numpy(), fused.trace[col].to_numpy()
            assert a.tobytes() == b.tobytes(), col
    # the delay reached the loop: the first two readings after reset are the rest reading
    y = fused.trace["y_um"].to_numpy()
    assert y[1] == y[0] and y[2] == y[0]
    y_plain = _trial(0, fused=True).trace["y_um"].to_numpy()
    assert y_plain[1] != y_plain[0]


@pytest.mark.parametrize("bad", [-1, MAX_IO_DELAY_SAMPLES + 1, 1.5, True, "2"])
def test_bad_delays_are_refused_with_one_line(bad):
    with pytest.raises(ValueError, match="^io_delay_samples: ") as err:
        BenchParams(io_delay_samples=bad)
    assert "\n" not in str(err.value)


def test_the_upper_bound_is_accepted():
    assert _bench(MAX_IO_DELAY_SAMPLES).reset() == _bench(0).reset()


def test_rig_overrides_and_rig_files_set_the_delay(tmp_path):
    spec = load_rig_spec(DEFAULT_RIG_FILE, {"io_delay_samples": 1})
    assert spec.params.io_delay_samples == 1
    assert params_from_toml(DEFAULT_RIG_FILE).io_delay_samples == 0
    y_late, _ = spec.build().simulate(STEP_U_V)
    y_plain, _ = load_rig_spec(DEFAULT_RIG_FILE).build().simulate(STEP_U_V)
    assert y_late[1:].tobytes() == y_plain[:-1].tobytes()
    with pytest.raises(ValueError, match="^io_delay_samples: must be >= 0, got -2$"):
        load_rig_spec(DEFAULT_RIG_FILE, {"io_delay_samples": -2})


_DELAY_ENTRY = "io_delay_samples = {{ value = {},"


def test_wb_rig_serve_refuses_a_bad_delay_in_the_rig_file_with_one_line(tmp_path):
    text = DEFAULT_RIG_FILE.read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(_DELAY_ENTRY.format(0), _DELAY_ENTRY.format(2.5)))
    assert bad.read_text() != text
    result = CliRunner().invoke(main, ["rig", "serve", "--rig", str(bad), "--duration", "0.1"])
    assert result.exit_code != 0
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and "io_delay_samples: must be an integer, got 2.5" in lines[0]
