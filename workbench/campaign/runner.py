"""The one-case runner: build the rig and the controller of a case, close the loop, measure.

The pipeline's executors are the one runner of many cases (the trials stage maps
:func:`run_case` over them); this module runs one.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import pandas as pd

from workbench.campaign.cases import CampaignCase
from workbench.campaign.variants import BuildContext, build_controller, merge_options
from workbench.rigs.loader import load_rig
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import DEFAULT_RIG_FILE
from workbench.signals import reference, reference_amplitude_um
from workbench.trial_metrics import loop_status, trial_metrics
from workbench.trials import command_limits, run_trial

__all__ = ["case_rig", "run_case", "use_python_path"]


def use_python_path(paths: tuple[str, ...]) -> None:
    """Put ``paths`` (directories of external variants' modules) first on ``sys.path``."""
    for p in reversed(paths):
        if p not in sys.path:
            sys.path.insert(0, p)


def case_rig(case: CampaignCase) -> Rig:
    """A fresh rig for ``case``: its resolved rig spec, else the default simulated bench."""
    return case.rig.build() if case.rig is not None else load_rig(DEFAULT_RIG_FILE)


def _case_row(case: CampaignCase) -> dict:
    return {
        "case_id": case.case_id,
        "controller": case.controller,
        "reference": case.reference,
        "table_6_1_row": case.variant.table_6_1_row,
        "label": case.label,
        "seed": case.seed,
        "duration_s_planned": case.duration_s,
        "options": repr(case.options) if case.options else "",
    }


def _failed(case: CampaignCase, row: dict, reason: str, t0: float) -> tuple[pd.DataFrame, dict]:
    row.update(status="failed", reason=reason, n_steps=0, wall_s=time.perf_counter() - t0)
    trace = pd.DataFrame()
    trace.attrs.update(case=case.to_json_dict(), status="failed", reason=reason)
    return trace, row


def _learning_status(ctrl, status: str, reason: str) -> tuple[str, str]:
    """A completed trial's status, or the controller's own when it reports one (a learning
    controller's ``status`` property, e.g. ``("stalled", reason)``: issue 13)."""
    own = getattr(ctrl, "status", None)
    if status == "ok" and isinstance(own, tuple) and own[0] != "ok":
        return str(own[0]), str(own[1])
    return status, reason


def run_case(
    case: CampaignCase,
    rig_factory: Callable[[CampaignCase], Rig] | None = None,
    *,
    timing: bool = True,
) -> tuple[pd.DataFrame, dict]:
    """Run one case: build rig and controller, close the loop, compute the metrics.

    Never raises for a failing case: a controller that cannot be built, a trial that
    diverges or a rig that raises gives ``status`` "failed"/"diverged" and a ``reason``; a
    trial that ran to the end in a sustained oscillation gives "limit_cycle"
    (:func:`workbench.trial_metrics.loop_status`).

    Parameters
    ----------
    case : CampaignCase
        What to run.
    rig_factory : callable, optional
        ``rig_factory(case) -> Rig`` (module-level, so it pickles); default :func:`case_rig`.
    timing : bool, optional
        Measure ``compute_ns`` per step (default True; §4.4). The loop itself is the fused
        compiled one wherever rig and controller have kernels
        (:func:`workbench.trials.run_trial`); False skips the timing pass (sweeps, benchmarks).

    Returns
    -------
    trace : pandas.DataFrame
        The trial trace (:func:`workbench.trials.run_trial`); ``attrs`` carry the case, the
        controller's ``describe()`` and the rig's.
    metrics : dict
        Case fields, ``status``, ``reason``, ``n_steps``, ``wall_s`` and the
        :func:`workbench.trial_metrics.trial_metrics` figures.
    """
    if not isinstance(case, CampaignCase):
        raise ValueError(f"case: must be a CampaignCase, got {type(case).__name__}")
    row = _case_row(case)
    t0 = time.perf_counter()
    rig = None
    try:
        use_python_path(case.python_path)
        rig = (rig_factory or case_rig)(case)
        context = BuildContext(
            case.variant,
            case.reference,
            command_limits(rig),
            case.models,
            merge_options(case.variant, case.options),
            case.knobs,
        )
        ctrl = build_controller(context)
        sig = reference(case.reference, dt_s=case.dt_s, duration_s=case.duration_s)
    except Exception as exc:  # noqa: BLE001 - a bad case is recorded, the campaign goes on
        if rig is not None:
            rig.close()
        return _failed(case, row, f"setup raised {type(exc).__name__}: {exc}", t0)
    try:
        res = run_trial(
            rig,
            ctrl,
            sig,
            seed=case.seed,
            stop_on_saturation_s=case.stop_on_saturation_s,
            timing=timing,
        )
    except Exception as exc:  # noqa: BLE001 - e.g. a rig whose dt_s does not match
        return _failed(case, row, f"run_trial raised {type(exc).__name__}: {exc}", t0)
    finally:
        rig.close()
    amp = reference_amplitude_um(case.reference)
    status, reason = _learning_status(ctrl, res.status, res.reason)
    if status == "ok":
        status, reason = loop_status(res.trace, amp, case.steady_state_start_s)
    row.update(
        controller_name=res.controller,
        status=status,
        reason=reason,
        n_steps=res.n_steps,
        wall_s=time.perf_counter() - t0,
        loop_wall_s=res.wall_s,
        amplitude_um=amp,
    )
    row.update(trial_metrics(res.trace, amp, case.steady_state_start_s))
    trace = res.trace
    trace.attrs["case"] = case.to_json_dict()
    trace.attrs["controller_settings"] = ctrl.describe()
    trace.attrs["rig"] = res.info.get("rig", {})
    return trace, row
