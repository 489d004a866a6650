"""The one-case runner: build the rig and the controller of a case, close the loop, measure.

The pipeline's executors are the one runner of many cases (the trials stage maps
:func:`run_case` over them); this module runs one. On a bench on the network the cases are
not mapped: :func:`run_cases_on_bench` runs them one at a time, in this process, in real
time, over one session (the hardware path of the trials stage).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import pandas as pd

from workbench.campaign.cases import CampaignCase
from workbench.campaign.variants import BuildContext, build_controller, merge_options
from workbench.rigs.loader import load_rig
from workbench.rigs.protocol import Rig
from workbench.rigs.sim import DEFAULT_RIG_FILE
from workbench.signals import reference, reference_amplitude_um
from workbench.trial_metrics import loop_status, trial_metrics
from workbench.trials import command_limits, run_trial

if TYPE_CHECKING:
    from workbench.hardware_checks import LoopCheck
    from workbench.ident.arx import ARXModel
    from workbench.rigs.guarded import GuardedBench
    from workbench.rigs.loader import RigSpec

__all__ = ["bench_loop_checks", "case_rig", "run_case", "run_cases_on_bench", "use_python_path"]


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
    timing: bool | None = None,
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
        Measure ``compute_ns`` per step (§4.4; default the case's ``timed``). The loop itself
        is the fused compiled one wherever rig and controller have kernels
        (:func:`workbench.trials.run_trial`); False skips the timing pass (sweeps, benchmarks,
        the campaign's untimed cases: :mod:`workbench.campaign.timing`).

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
            timing=case.timed if timing is None else bool(timing),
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


# ---------------------------------------------------------------------- on a bench
def bench_loop_checks(cases: list[CampaignCase], model: ARXModel, label: str) -> list[LoopCheck]:
    """The model-based check of every case before the first trial on a bench: each case's
    controller, built as for its trial with its limits widened, closed around ``model``
    (:func:`workbench.hardware_checks.check_loop`)."""
    from workbench.hardware_checks import WIDE_LIMITS, check_loop

    out = []
    for case in cases:
        use_python_path(case.python_path)
        context = BuildContext(
            case.variant,
            case.reference,
            WIDE_LIMITS,
            case.models,
            merge_options(case.variant, case.options),
            case.knobs,
        )
        yd = reference(case.reference, dt_s=case.dt_s, duration_s=case.duration_s).values
        out.append(
            check_loop(case.case_id, lambda c=context: build_controller(c), model, label, yd)
        )
    return out


class _TrialOnBench:
    """The campaign's bench lent to one trial: SAFE right after its last planned step (so the
    server's clock stops and counts no miss while the trial is written up), and ``close``
    reads the trial's deadline statistics instead of ending the session."""

    def __init__(self, bench: GuardedBench, n_steps: int) -> None:
        self._bench = bench
        self._n = n_steps
        self._done = 0
        self._safe_sent = False
        self._record = bench.last_step
        self.dt_s = bench.dt_s
        self.limits = bench.limits
        self.stats: dict = {}

    def reset(self, seed: int | None = None) -> float:
        self._done = 0
        self._safe_sent = False
        return self._bench.reset(seed)

    def step(self, u_V: float) -> float:
        y = self._bench.step(u_V)
        self._record = self._bench.last_step  # what the bench did with u_V, not the SAFE
        self._done += 1
        if self._done == self._n:
            self._bench.go_safe()
            self._safe_sent = True
        return y

    def close(self) -> None:
        try:
            if not self._safe_sent:
                self._bench.go_safe()
                self._safe_sent = True
            self.stats = self._bench.trial_stats()
        except (OSError, TimeoutError, RuntimeError, ValueError) as exc:  # the bench is gone
            self._bench.abort_reason = self._bench.abort_reason or f"bench lost: {exc}"

    @property
    def last_step(self):
        return self._record

    def describe(self) -> dict:
        return self._bench.describe()


def _not_run(case: CampaignCase, status: str, reason: str) -> tuple[pd.DataFrame, dict]:
    row = _case_row(case)
    row.update(status=status, reason=reason, n_steps=0, wall_s=0.0)
    trace = pd.DataFrame()
    trace.attrs.update(case=case.to_json_dict(), status=status, reason=reason)
    return trace, row


def run_cases_on_bench(
    cases: list[CampaignCase],
    spec: RigSpec,
    checks: list[LoopCheck],
    *,
    force_unstable: bool = False,
    log: Callable[[str], None] = print,
) -> list[tuple[pd.DataFrame, dict]]:
    """Run ``cases`` on the bench of ``spec`` one at a time, in real time, in this process.

    - A case whose check (``checks``, one per case, :func:`bench_loop_checks`) is unstable
      is not run (status "refused", the check's line as reason) unless ``force_unstable``.
    - One session for the campaign (the HELLO limits checked once, before anything moves);
      before each trial the safe voltage for the rig file's ``safe_settle_s``.
    - Every command is checked against the bench's limits before it is sent, and every reply
      for a server clamp or a watchdog stop (:class:`~workbench.rigs.guarded.GuardedBench`).
      Ctrl-C, a limit violation, a clamp or a watchdog trip stop the trial at once (SAFE sent
      first): status "aborted" with the reason, and the campaign stops there (the cases not
      run are "aborted" too, saying so).
    - Each row gets the server's deadline statistics of its trial (``bench_ticks``,
      ``bench_missed_ticks``, ``bench_late_packets``, ``bench_lost_packets``,
      ``bench_watchdog_trips``, ``bench_miss_fraction``), the clamp count ``bench_clamps``
      (0 in a normal run) and the rig file's ``bench_flag_fraction``.
    """
    from workbench.rigs.guarded import collector_paused

    results: list[tuple[pd.DataFrame, dict] | None] = [None] * len(cases)
    for i, (case, check) in enumerate(zip(cases, checks, strict=True)):
        log(check.line())
        if not check.stable and not force_unstable:
            results[i] = _not_run(
                case,
                "refused",
                f"not run on the bench: {check.line()} (trials.bench_force_unstable = true "
                "runs it)",
            )
    bench = spec.build()
    stopped = ""
    try:
        with bench.interrupt_to_safe():
            for i, case in enumerate(cases):
                if results[i] is not None:
                    continue
                if stopped:
                    results[i] = _not_run(case, "aborted", f"not run: {stopped}")
                    continue
                try:
                    bench.rest()
                except Exception as exc:  # noqa: BLE001 - Ctrl-C while settling, or the bench
                    stopped = f"the campaign stopped before {case.case_id}: {exc}"
                    results[i] = _not_run(case, "aborted", str(exc))
                    continue
                n = int(round(case.duration_s / case.dt_s))
                lent = _TrialOnBench(bench, n)
                with collector_paused():  # as the acquisition: no collector pause mid-trial
                    trace, row = run_case(case, lambda _c, r=lent: r)
                row.update(lent.stats)
                row["bench_flag_fraction"] = spec.bench.deadline_flag_fraction
                if bench.abort_reason:
                    row.update(status="aborted", reason=bench.abort_reason)
                    trace.attrs.update(status="aborted", reason=bench.abort_reason)
                    stopped = f"the campaign stopped at {case.case_id}: {bench.abort_reason}"
                log(_trial_line(case, row))
                results[i] = (trace, row)
    finally:
        try:
            bench.go_safe()
        except Exception:  # noqa: BLE001 - the server's watchdog drives safe without us
            pass
        bench.close()
    return results


def _trial_line(case: CampaignCase, row: dict) -> str:
    frac = row.get("bench_miss_fraction", float("nan"))
    why = f" ({row['reason']})" if row.get("reason") else ""
    return (
        f"{case.case_id}: {row['status']}{why}, "
        f"{row.get('n_steps', 0)} steps; bench missed {row.get('bench_missed_ticks', '?')} of "
        f"{row.get('bench_ticks', '?')} ticks ({100 * frac:.2f} %), late "
        f"{row.get('bench_late_packets', '?')}, lost {row.get('bench_lost_packets', '?')}, "
        f"server clamps {row.get('bench_clamps', '?')}"
    )
