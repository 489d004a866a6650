"""The fused closed loop (workbench.fused_loop): bitwise the step loop's trace, every variant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from workbench.campaign.variants import (
    BuildContext,
    Knobs,
    build_controller,
    kernel_variants,
    merge_options,
    stand_in_models,
)
from workbench.controllers.pi import PIController, PIParams
from workbench.fused_loop import NOT_TIMED, ControllerKernel
from workbench.reference.catalogue import REFERENCES, VARIANTS
from workbench.rigs.sim import SimulatedBench
from workbench.signals import reference
from workbench.trials import command_limits, run_trial

#: The catalogue's variants with a compiled kernel, and the stand-in models they are built on.
KERNEL_VARIANTS = kernel_variants()
MODELS = stand_in_models()


def _controller(key: str, ref: str, rig, options: dict | None = None):
    v = VARIANTS[key]
    ctx = BuildContext(
        v,
        ref,
        command_limits(rig),
        {n: MODELS[n] for n in v.needs if n in MODELS},  # no arx_models: Table 3.1
        merge_options(v, options),
        Knobs(feedforward_inverse="identified"),
    )
    return build_controller(ctx)


def _both(key: str, ref: str, duration_s: float = 0.4, options: dict | None = None):
    sig = reference(ref, dt_s=0.0005, duration_s=duration_s)
    out = []
    for fused, timing in ((False, True), (True, True), (True, False)):
        rig = SimulatedBench()
        ctrl = _controller(key, ref, rig, options)
        out.append(run_trial(rig, ctrl, sig, seed=3, fused=fused, timing=timing))
    return out


def _assert_bitwise(step, fused):
    assert (step.status, step.reason) == (fused.status, fused.reason)
    a, b = step.trace, fused.trace
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b)
    for col in a.columns:
        if col == "compute_ns":
            continue
        x, y = a[col].to_numpy(), b[col].to_numpy()
        assert x.dtype == y.dtype, col
        assert x.tobytes() == y.tobytes(), col
    assert step.info["last_y_um"] == fused.info["last_y_um"] or (
        math.isnan(step.info["last_y_um"]) and math.isnan(fused.info["last_y_um"])
    )


def test_every_workbench_variant_has_a_kernel():
    # The thesis's six and every beyond-the-thesis variant (the AMPC-fed ZPETC included).
    assert set(VARIANTS) - set(KERNEL_VARIANTS) == set()
    rig = SimulatedBench()
    assert callable(getattr(rig, "fused_kernel", None))
    for key in KERNEL_VARIANTS:
        ctrl = _controller(key, "yd1", rig)
        assert isinstance(ctrl.fused_kernel(), ControllerKernel), key
        assert ctrl.fused_kernel().diag_names == tuple(ctrl.diagnostics), key


@pytest.mark.parametrize("key", KERNEL_VARIANTS)
@pytest.mark.parametrize("ref", list(REFERENCES))
def test_fused_trace_is_bitwise_the_step_loops(key, ref):
    step, fused, untimed = _both(key, ref)
    assert step.status == "ok"
    _assert_bitwise(step, fused)
    _assert_bitwise(step, untimed)
    assert (step.trace["compute_ns"] > 0).all()
    assert (fused.trace["compute_ns"] > 0).all()  # the replay pass timed every step
    assert (untimed.trace["compute_ns"] == NOT_TIMED).all()


@pytest.mark.parametrize(
    ("key", "ref", "options"),
    [
        ("pi", "yd1", {"discretisation": "per_sample", "anti_windup": "none"}),
        ("mpc", "yd2", {"reference": "hold"}),
        ("pi", "yd1", {"kp": 40.0}),
    ],
)
def test_the_extra_and_diverging_cases_stop_alike(key, ref, options):
    step, fused, untimed = _both(key, ref, duration_s=1.5, options=options)
    _assert_bitwise(step, fused)
    _assert_bitwise(step, untimed)


def test_a_diverging_case_really_stops_early():
    step, fused, _ = _both(
        "pi", "yd1", 1.5, {"discretisation": "per_sample", "anti_windup": "none"}
    )
    assert step.status == "diverged" and step.n_steps < step.n_planned
    _assert_bitwise(step, fused)


@njit
def _nan_at_5(state, y, window, k, diag):  # pragma: no cover - compiled
    diag[0] = y
    return math.nan if k == 5 else 0.0


class _RaisingAtFive(PIController):
    """A controller whose kernel gives up at k = 5, where its Python step raises."""

    def step(self, y_um, yd_preview_um, k):
        if k == 5:
            raise ValueError("yd_preview_um: must be finite")
        self._e = y_um
        return 0.0

    @property
    def diagnostics(self):
        return {"e_um": self._e}

    def fused_kernel(self):
        return ControllerKernel(_nan_at_5, (np.zeros(1),), ("e_um",))


def test_a_non_finite_kernel_command_hands_the_trial_to_the_step_loop():
    sig = reference("yd1", dt_s=0.0005, duration_s=0.1)
    res = run_trial(SimulatedBench(), _RaisingAtFive(PIParams()), sig, timing=False)
    assert res.status == "failed" and "at k = 5" in res.reason
    assert res.n_steps == 5 and (res.trace["compute_ns"] != NOT_TIMED).all()


class _DisagreesWithItsKernel(_RaisingAtFive):
    """A kernel that gives 0 V where the Python step gives 1 V from k = 3 on."""

    def step(self, y_um, yd_preview_um, k):
        self._e = y_um
        return 1.0 if k >= 3 else 0.0

    def fused_kernel(self):
        return ControllerKernel(_zero, (np.zeros(1),), ("e_um",))


@njit
def _zero(state, y, window, k, diag):  # pragma: no cover - compiled
    diag[0] = y
    return 0.0


def test_the_replay_pass_catches_a_kernel_that_disagrees_with_its_step():
    sig = reference("yd1", dt_s=0.0005, duration_s=0.05)
    res = run_trial(SimulatedBench(), _DisagreesWithItsKernel(PIParams()), sig)
    assert res.ok and res.trace["u_V"].iloc[3:].eq(1.0).all()  # the step loop's trace


def test_a_controller_without_kernel_runs_the_step_loop():
    class NoKernel:
        name = "zero"
        preview = 0
        diagnostics: dict = {}

        def reset(self):
            pass

        def step(self, y_um, yd_preview_um, k):
            return 0.0

        def describe(self):
            return {}

    sig = reference("yd1", dt_s=0.0005, duration_s=0.05)
    res = run_trial(SimulatedBench(), NoKernel(), sig, timing=False)
    assert res.ok and (res.trace["compute_ns"] >= 0).all()
