"""Stage learning (beyond the thesis): inverse-model ILC per reference on the rig.

For every reference, :func:`workbench.learning.learn` runs the inverse-model law of
:class:`workbench.controllers.ilc.InverseModelILC` (its defaults: γ = 0.6 chosen on the slow
rig; no Q-filter, chosen on the default rig and validated on the slow one: docs/learning.md)
on the identified driver lag (``lag_model``), one worker per reference (``ctx.map``, the
process pool; a reference costs about 0.23 s of CPU: 13 whole-trial simulations). Every
iteration starts from RESET with a new noise seed (``seed + j``); the score is the final
iteration; the learned command is then replayed once on an unseen seed (``replay_seed``).

Outputs:

- ``learned_feedforward``: ``reference``, ``k``, ``t_s``, ``yd_um``, ``u_ff_V`` (the final
  iteration's command, V relative to the offset), with each reference's status and reason in
  the metadata; the trials stage's ``ilc`` variant replays it.
- ``learning_convergence``: one row per (reference, iteration): the max steady-state error
  (t ≥ ``steady_state_start_s``, µm and % of 10 µm), the RMS error, the true displacement's
  max error, the sensor floor (:func:`workbench.learning.sensor_floor`, measured on the rig
  first), and per reference the final and replay scores, the final/floor ratio, the status
  ("converged" / "stalled" / "stopped" / "running") and its reason.

``settle_s`` defaults to 0: the trials stage starts every trial at RESET without a settle,
so the command is learned in the conditions in which it is replayed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from workbench.artifact_models import lag_model_from_frame
from workbench.frames import with_units
from workbench.ident.arx import ARXModel
from workbench.reference.catalogue import reference_info
from workbench.rigs.loader import RigSpec, load_rig_spec
from workbench.validation import check_int, check_positive


@dataclass(frozen=True)
class LearningTask:
    """One reference's learning, as plain picklable data (a worker's item)."""

    reference: str
    rig: RigSpec
    lag: ARXModel
    duration_s: float
    iterations: int
    seed: int
    replay_seed: int
    settle_s: float
    steady_state_start_s: float


def learn_reference(task: LearningTask) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Worker: learn one reference; (feedforward frame, convergence frame, status)."""
    from workbench.controllers.ilc import InverseModelILC
    from workbench.learning import (
        feedforward_frame,
        learn,
        replay,
        sensor_floor,
    )
    from workbench.signals import reference, reference_amplitude_um
    from workbench.trials import command_limits

    rig = task.rig.build()
    try:
        ref = reference(task.reference, dt_s=rig.dt_s, duration_s=task.duration_s)
        lim = command_limits(rig)
        floor = sensor_floor(rig, seed=max(task.seed - 1, 0))
        law = InverseModelILC(task.lag, limits=(lim.u_min_V, lim.u_max_V))
        res = learn(
            rig,
            ref,
            law,
            iterations=task.iterations,
            seed=task.seed,
            settle_s=task.settle_s,
            steady_start_s=task.steady_state_start_s,
            floor_um=floor,
        )
        rep = replay(
            rig,
            res.u_V,
            ref,
            seed=task.replay_seed,
            settle_s=task.settle_s,
            steady_start_s=task.steady_state_start_s,
        )
    finally:
        rig.close()
    ff = feedforward_frame(res, ref)
    ff.insert(0, "reference", task.reference)
    h = res.history
    conv = pd.DataFrame(
        {
            "reference": task.reference,
            "iteration": h["iteration"].to_numpy(np.int64),
            "seed": h["seed"].to_numpy(np.int64),
            "max_error_um": h["max_error_um"].to_numpy(),
            "max_error_percent": h["max_error_percent"].to_numpy(),
            "rms_error_um": h["rms_error_um"].to_numpy(),
            "max_true_error_percent": h["max_true_error_percent"].to_numpy(),
            "sensor_floor_um": floor,
            "sensor_floor_percent": 100.0 * floor / reference_amplitude_um(task.reference),
            "final_max_error_percent": res.final_max_error_percent,
            "final_floor_ratio": float(h["max_error_um"].iloc[-1]) / floor,
            "final_max_true_error_percent": float(h["max_true_error_percent"].iloc[-1]),
            "replay_seed": task.replay_seed,
            "replay_max_error_percent": rep["max_error_percent"],
            "replay_max_true_error_percent": rep["max_true_error_percent"],
            "status": res.status,
            "reason": res.reason,
        }
    )
    return ff, conv, {"status": res.status, "reason": res.reason}


_CONVERGENCE_UNITS = {
    "iteration": "-",
    "seed": "-",
    "max_error_um": "um",
    "max_error_percent": "% of 10 um",
    "rms_error_um": "um",
    "max_true_error_percent": "% of 10 um",
    "sensor_floor_um": "um",
    "sensor_floor_percent": "% of 10 um",
    "final_max_error_percent": "% of 10 um",
    "final_floor_ratio": "-",
    "final_max_true_error_percent": "% of 10 um",
    "replay_seed": "-",
    "replay_max_error_percent": "% of 10 um",
    "replay_max_true_error_percent": "% of 10 um",
}


def learning(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Learn a feedforward for every reference (module docstring).

    Parameters (``[stages.learning.params]``): ``rig``, ``rig_overrides`` (as the trials
    stage), ``references``, ``duration_s`` (of each iteration; the trials' duration, so the
    replay covers the trial), ``iterations``, ``seed`` (iteration j uses ``seed + j``; the
    sensor floor ``seed - 1``), ``replay_seed`` (unseen by the learning), ``settle_s``,
    ``steady_state_start_s`` (Table 6.1's steady state, as the metrics stage).
    """
    refs = [reference_info(r).name for r in params["references"]]
    if not refs or len(set(refs)) != len(refs):
        raise ValueError("learning.references: must be distinct reference names")
    iterations = check_int(params["iterations"], "learning.iterations", minimum=1)
    seed = check_int(params["seed"], "learning.seed", minimum=1)
    replay_seed = check_int(params["replay_seed"], "learning.replay_seed", minimum=0)
    if seed <= replay_seed < seed + iterations:
        raise ValueError("learning.replay_seed: is one of the learning iterations' seeds")
    rig = load_rig_spec(params["rig"], params.get("rig_overrides", {}), root=ctx.root)
    lag = lag_model_from_frame(inputs["lag_model"])
    tasks = [
        LearningTask(
            r,
            rig,
            lag,
            check_positive(params["duration_s"], "learning.duration_s"),
            iterations,
            seed,
            replay_seed,
            check_positive(params["settle_s"], "learning.settle_s", allow_zero=True),
            check_positive(params["steady_state_start_s"], "learning.steady_state_start_s"),
        )
        for r in refs
    ]
    results = ctx.map(learn_reference, tasks, "learning")
    ff = pd.concat([r[0] for r in results], ignore_index=True)
    conv = pd.concat([r[1] for r in results], ignore_index=True)
    status = {t.reference: r[2]["status"] for t, r in zip(tasks, results, strict=True)}
    reason = {t.reference: r[2]["reason"] for t, r in zip(tasks, results, strict=True)}
    units = {"k": "sample", "t_s": "s", "yd_um": "um", "u_ff_V": "V"}
    return {
        "learned_feedforward": with_units(
            ff, units, status=status, reason=reason, law="InverseModelILC", lag=lag.source
        ),
        "learning_convergence": with_units(conv, _CONVERGENCE_UNITS),
    }
