"""The thesis's controller campaign (Table 6.1, §4.4): cases, one-case runner, result tables.

Chapter 6 compares five controllers on four references (§2.4: y_d1 = 1 Hz, y_d2 = 10 Hz,
y_d3 = 30 Hz, y_d4 = 5 Hz + 0.5 Hz). AMPC runs with N_p = 3 (§4.3.2.1) and N_p = 5
(§4.3.2.2), so there are six controller variants and 24 cases.

A case is a picklable description (:class:`CampaignCase`, plain fields), never a live
controller or rig: the pipeline's trials stage sends cases to a process pool and each worker
builds its own rig and controller with :func:`run_case`.

Thesis settings used by the variants (each controller module documents its own readings):

========== ========================================================================
variant    settings
========== ========================================================================
feedforward inverse PI of Table 2.1 by Eqs. (2.2)–(2.4) (ERRATA 1), §2.3
pi         K_p = 0.926, K_i = 1819 1/s applied as K_i·T_s (ERRATA 4), §3.4
mpc        Table 3.1 ARX (a₂ = −0.01666, ERRATA 2), N_p = 3, ρ = 0.1, ω = 1, §4.2.2
ampc_np3   RLS + MPC, θ̂(0) = 0.2, P = 0.1 I, N_p = 3, ρ = 0.1, §4.3.2
ampc_np5   as ampc_np3 with N_p = 5, §4.3.2.2
mrac       Table 5.1 per reference (Γ, θ̂(0), λ, ϑ; Δt = 0.0005 s, ERRATA 8), §5.5
ff_pi      beyond the thesis (§6.3): feedforward (as above) + PI (as above)
ff_asym    beyond the thesis: feedforward by the asymmetric PI model's numerical inverse
ff_asym_pi beyond the thesis: ff_asym + PI
========== ========================================================================
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench.metrics import DEFAULT_STEADY_STATE_START_S, trial_metrics
from workbench.validation import check_int, check_positive

__all__ = [
    "CONTROLLER_VARIANTS",
    "REFERENCES",
    "CampaignCase",
    "compute_time_table",
    "frame_markdown",
    "mrac_sensitivity_cases",
    "default_rig",
    "make_controller",
    "run_campaign",
    "run_case",
    "table_6_1",
    "table_6_1_markdown",
    "thesis_campaign",
]

#: The four references of §2.4 and the Table 6.1 column each one fills.
REFERENCES: dict[str, str] = {
    "yd1": "yd1_1Hz",
    "yd2": "yd2_10Hz",
    "yd3": "yd3_30Hz",
    "yd4": "yd4_multi",
}

#: Controller variant -> Table 6.1 row it is compared with.
CONTROLLER_VARIANTS: dict[str, str] = {
    "feedforward": "feedforward_inverse_pi",
    "pi": "pi_control",
    "mpc": "mpc",
    "ampc_np3": "ampc",
    "ampc_np5": "ampc",
    "mrac": "mrac",
    # Beyond the thesis (§6.3 future work): feedforward + PI feedback; no Table 6.1 row.
    "ff_pi": "feedforward_plus_pi",
    # Beyond the thesis: the same two with the asymmetric PI model's numerical inverse.
    "ff_asym": "feedforward_asymmetric_pi",
    "ff_asym_pi": "feedforward_asymmetric_pi_plus_pi",
}
#: Variants that go beyond the thesis (no Table 6.1 row).
BEYOND_VARIANTS: tuple[str, ...] = ("ff_pi", "ff_asym", "ff_asym_pi")
#: The six variants the thesis compares (Table 6.1 with AMPC at N_p = 3 and 5).
THESIS_VARIANTS: tuple[str, ...] = tuple(v for v in CONTROLLER_VARIANTS if v not in BEYOND_VARIANTS)

#: Numbers the thesis's text gives beside Table 6.1 (ERRATA 9), percent:
#: (variant, reference) -> (value, where).
THESIS_TEXT_PERCENT: dict[tuple[str, str], tuple[float, str]] = {
    ("ampc_np3", "yd1"): (0.4, "§4.3.2.1"),
    ("ampc_np3", "yd2"): (2.0, "§4.3.2.1"),
    ("ampc_np3", "yd3"): (8.0, "§4.3.2.1"),
    ("ampc_np3", "yd4"): (0.8, "§4.3.2.1"),
    ("mpc", "yd3"): (8.0, "§4.4"),
    # §5.5 in µm of the 10 µm amplitude: 0.02, 0.1, 0.2, 0.05 µm.
    ("mrac", "yd1"): (0.2, "§5.5"),
    ("mrac", "yd2"): (1.0, "§5.5"),
    ("mrac", "yd3"): (2.0, "§5.5"),
    ("mrac", "yd4"): (0.5, "§5.5"),
}

#: §4.4 mean computation times, ms (AMPC N_p = 5 is one number for all references).
THESIS_COMPUTE_MS: dict[tuple[str, str], float] = {
    ("ampc_np3", "yd1"): 0.3644,
    ("ampc_np3", "yd2"): 0.3661,
    ("ampc_np3", "yd3"): 0.3661,
    ("ampc_np5", "yd1"): 0.3794,
    ("ampc_np5", "yd2"): 0.3794,
    ("ampc_np5", "yd3"): 0.3794,
}


@dataclass(frozen=True)
class CampaignCase:
    """One (controller variant, reference) trial, as plain picklable data.

    Parameters
    ----------
    controller : str
        Variant key of :data:`CONTROLLER_VARIANTS`.
    reference : str
        "yd1" .. "yd4" (§2.4).
    duration_s : float
        Trial length, s (default 10 s; the thesis does not state it).
    dt_s : float
        Sampling period, s (0.0005 s, §2.4).
    seed : int
        Rig noise seed.
    rig_file : str or None
        Rig TOML file; ``None`` = the default simulated bench (``hw/pft1110-sim.toml``).
    rig_overrides : dict
        ``BenchParams`` fields to change from the rig file (sweeps of the rig, e.g.
        ``{"sensor_noise_um": 0.01}``).
    options : dict
        Overrides of the controller's parameters (plain values), e.g. ``{"kp": 100.0}`` for
        "pi" or ``{"a_m": 0.0}`` for "mrac".
    stop_on_saturation_s : float
        Passed to :func:`workbench.trials.run_trial`.
    steady_state_start_s : float
        Passed to :func:`workbench.metrics.trial_metrics`.
    label : str
        Extra tag for the case id (e.g. "unstable").
    """

    controller: str
    reference: str
    duration_s: float = 10.0
    dt_s: float = 0.0005
    seed: int = 0
    rig_file: str | None = None
    options: dict = field(default_factory=dict)
    rig_overrides: dict = field(default_factory=dict)
    stop_on_saturation_s: float = 0.5
    steady_state_start_s: float = DEFAULT_STEADY_STATE_START_S
    label: str = ""

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLER_VARIANTS:
            raise ValueError(
                f"controller: must be one of {sorted(CONTROLLER_VARIANTS)}, got {self.controller!r}"
            )
        if self.reference not in REFERENCES:
            raise ValueError(
                f"reference: must be one of {sorted(REFERENCES)}, got {self.reference!r}"
            )
        check_positive(self.duration_s, "duration_s")
        check_positive(self.dt_s, "dt_s")
        check_int(self.seed, "seed", minimum=0)
        check_positive(self.stop_on_saturation_s, "stop_on_saturation_s")
        check_positive(self.steady_state_start_s, "steady_state_start_s", allow_zero=True)
        if not isinstance(self.options, dict):
            raise ValueError(f"options: must be a dict, got {type(self.options).__name__}")
        object.__setattr__(self, "options", dict(self.options))
        if not isinstance(self.rig_overrides, dict):
            raise ValueError(
                f"rig_overrides: must be a dict, got {type(self.rig_overrides).__name__}"
            )
        object.__setattr__(self, "rig_overrides", dict(self.rig_overrides))

    @property
    def case_id(self) -> str:
        """``"<controller>-<reference>"`` plus ``-<label>`` when labelled."""
        base = f"{self.controller}-{self.reference}"
        return f"{base}-{self.label}" if self.label else base

    def to_dict(self) -> dict:
        """Plain dict of the case (``options`` may hold model objects; see :meth:`to_json_dict`)."""
        return asdict(self)

    def to_json_dict(self) -> dict:
        """Like :meth:`to_dict` with non-JSON option values (e.g. a PIModel) as their repr."""
        d = asdict(self)
        d["options"] = {k: _json_value(v) for k, v in self.options.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CampaignCase:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)


def _json_value(v: Any) -> Any:
    if v is None or isinstance(v, bool | int | float | str):
        return v
    if isinstance(v, list | tuple):
        return [_json_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    return repr(v)


def thesis_campaign(
    *,
    duration_s: float = 10.0,
    seed: int = 0,
    rig_file: str | None = None,
    controllers: Sequence[str] | None = None,
    references: Sequence[str] | None = None,
) -> list[CampaignCase]:
    """The Table 6.1 campaign: six variants × four references with thesis settings.

    Parameters
    ----------
    duration_s : float
        Trial length, s (default 10 s).
    seed : int
        Rig noise seed shared by all cases.
    rig_file : str or None
        Rig file; default the simulated bench.
    controllers, references : sequence of str, optional
        Subsets (default all six variants and all four references).
    """
    ctrls = list(THESIS_VARIANTS) if controllers is None else list(controllers)
    refs = list(REFERENCES) if references is None else list(references)
    return [
        CampaignCase(c, r, duration_s=duration_s, seed=seed, rig_file=rig_file)
        for c in ctrls
        for r in refs
    ]


def make_controller(
    variant: str, reference: str, options: dict | None = None, limits: Any = None
) -> Any:
    """Build a fresh controller for ``variant`` on ``reference`` (thesis settings + options).

    ``limits`` (a :class:`~workbench.controllers.base.CommandLimits`, default [−30, 120] V)
    are the rig's command limits, so that anti-windup and the saturation-aware states act on
    the command the rig applies. Raises ``ValueError`` naming ``controller`` for an unknown
    variant; the controllers' own parameter classes validate ``options``.
    """
    from workbench.controllers.base import CommandLimits

    lim = limits if limits is not None else CommandLimits()
    opts = dict(options or {})
    if variant != "mrac":
        opts.setdefault("limits", lim)
    if variant in ("feedforward", "ff_asym"):
        from workbench.controllers.feedforward import FeedforwardInversePI, FeedforwardParams

        return FeedforwardInversePI(FeedforwardParams(**opts))
    if variant == "pi":
        from workbench.controllers.pi import PIController, PIParams

        return PIController(PIParams(**opts))
    if variant == "mpc":
        from workbench.controllers.mpc import MPC, MPCParams

        opts.setdefault("n_p", 3)
        return MPC(MPCParams(**opts))
    if variant in ("ampc_np3", "ampc_np5"):
        from workbench.controllers.ampc import AMPC, AMPCParams

        if "n_p" in opts:
            raise ValueError(f"options: n_p is fixed by the variant {variant!r}")
        return AMPC(AMPCParams(n_p=3 if variant == "ampc_np3" else 5, **opts))
    if variant == "mrac":
        from workbench.controllers.mrac import MRACController, table_5_1_settings

        return MRACController(table_5_1_settings(reference, **opts), lim)
    if variant in ("ff_pi", "ff_asym_pi"):
        from workbench.controllers.feedforward import FeedforwardParams
        from workbench.controllers.ff_feedback import FeedforwardFeedback, FeedforwardFeedbackParams
        from workbench.controllers.pi import PIParams

        ff_keys = ("model", "table", "printed_sign", "target", "u_range_V")
        ff = {k: v for k, v in opts.items() if k in ff_keys}
        fb = {k: v for k, v in opts.items() if k not in ff}
        return FeedforwardFeedback(
            FeedforwardFeedbackParams(FeedforwardParams(**ff), PIParams(**fb))
        )
    raise ValueError(f"controller: must be one of {sorted(CONTROLLER_VARIANTS)}, got {variant!r}")


def default_rig(case: CampaignCase) -> Any:
    """The rig of ``case``: ``SimulatedBench.from_toml(case.rig_file or hw/pft1110-sim.toml)``
    with ``case.rig_overrides`` (BenchParams fields, e.g. ``sensor_noise_um``) applied.

    Falls back to the ``BenchParams`` defaults (the same values) when the default file is
    absent.
    """
    from workbench.rigs.sim import DEFAULT_RIG_FILE, BenchParams, SimulatedBench, params_from_toml

    path = case.rig_file if case.rig_file is not None else DEFAULT_RIG_FILE
    params = params_from_toml(path) if Path(path).exists() else BenchParams()
    if case.rig_overrides:
        params = params.replace(**case.rig_overrides)
    return SimulatedBench(params, source=str(path))


def _case_row(case: CampaignCase) -> dict:
    return {
        "case_id": case.case_id,
        "controller": case.controller,
        "reference": case.reference,
        "thesis_row": CONTROLLER_VARIANTS[case.controller],
        "label": case.label,
        "seed": case.seed,
        "duration_s_planned": case.duration_s,
        "options": repr(case.options) if case.options else "",
    }


def run_case(
    case: CampaignCase, rig_factory: Callable[[CampaignCase], Any] | None = None
) -> tuple[pd.DataFrame, dict]:
    """Run one case: build rig and controller, close the loop, compute the metrics.

    Never raises for a failing case: a controller that cannot be built, a trial that
    diverges or a rig that raises gives ``status`` "failed"/"diverged" and a ``reason``.

    Parameters
    ----------
    case : CampaignCase
        What to run.
    rig_factory : callable, optional
        ``rig_factory(case) -> Rig`` (module-level, so it pickles); default
        :func:`default_rig`.

    Returns
    -------
    trace : pandas.DataFrame
        The trial trace (:func:`workbench.trials.run_trial`); ``attrs`` carry the case.
    metrics : dict
        Case fields, ``status``, ``reason``, ``n_steps``, ``wall_s`` and the
        :func:`workbench.metrics.trial_metrics` figures.
    """
    from workbench.signals import reference, reference_amplitude_um
    from workbench.trials import run_trial

    if not isinstance(case, CampaignCase):
        raise ValueError(f"case: must be a CampaignCase, got {type(case).__name__}")
    row = _case_row(case)
    t0 = time.perf_counter()
    try:
        rig = (rig_factory or default_rig)(case)
        from workbench.trials import command_limits_of

        ctrl = make_controller(
            case.controller, case.reference, case.options, command_limits_of(rig)
        )
        sig = reference(case.reference, dt_s=case.dt_s, duration_s=case.duration_s)
    except Exception as exc:  # noqa: BLE001 - a bad case is recorded, the campaign goes on
        row.update(status="failed", reason=f"setup raised {type(exc).__name__}: {exc}")
        row.update(n_steps=0, wall_s=time.perf_counter() - t0)
        trace = pd.DataFrame()
        trace.attrs.update(case=case.to_json_dict(), status="failed", reason=row["reason"])
        return trace, row
    try:
        res = run_trial(
            rig, ctrl, sig, seed=case.seed, stop_on_saturation_s=case.stop_on_saturation_s
        )
    except Exception as exc:  # noqa: BLE001 - e.g. a rig whose dt_s does not match
        row.update(status="failed", reason=f"run_trial raised {type(exc).__name__}: {exc}")
        row.update(n_steps=0, wall_s=time.perf_counter() - t0)
        trace = pd.DataFrame()
        trace.attrs.update(case=case.to_json_dict(), status="failed", reason=row["reason"])
        return trace, row
    finally:
        close = getattr(rig, "close", None)
        if callable(close):
            close()
    amp = reference_amplitude_um(case.reference)
    m = trial_metrics(res.trace, amp, case.steady_state_start_s)
    row.update(
        controller_name=res.controller,
        status=res.status,
        reason=res.reason,
        n_steps=res.n_steps,
        wall_s=time.perf_counter() - t0,
        loop_wall_s=res.wall_s,
        amplitude_um=amp,
    )
    row.update(m)
    trace = res.trace
    trace.attrs["case"] = case.to_json_dict()
    describe = getattr(ctrl, "describe", None)
    if callable(describe):
        try:
            trace.attrs["controller_settings"] = describe()
        except Exception:  # noqa: BLE001 - metadata only
            pass
    trace.attrs["rig"] = res.info.get("rig", {})
    return trace, row


def _run_case_worker(args: tuple) -> tuple[str, pd.DataFrame, dict]:
    case, rig_factory = args
    trace, row = run_case(case, rig_factory)
    return case.case_id, trace, row


def run_campaign(
    cases: Sequence[CampaignCase],
    *,
    rig_factory: Callable[[CampaignCase], Any] | None = None,
    max_workers: int | None = None,
) -> tuple[dict[str, pd.DataFrame], pd.DataFrame]:
    """Run cases in a process pool (``max_workers=1`` runs them in this process).

    Returns ``(traces by case_id, metrics DataFrame one row per case in input order)``.
    """
    cases = list(cases)
    for c in cases:
        if not isinstance(c, CampaignCase):
            raise ValueError(f"cases: every entry must be a CampaignCase, got {type(c).__name__}")
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        raise ValueError("cases: case ids must be unique (use label to tell them apart)")
    workers = max_workers if max_workers is not None else min(len(cases), os.cpu_count() or 1)
    workers = check_int(workers, "max_workers", minimum=1) if cases else 1
    jobs = [(c, rig_factory) for c in cases]
    if workers == 1:
        out = [_run_case_worker(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            out = list(pool.map(_run_case_worker, jobs))
    traces = {cid: tr for cid, tr, _ in out}
    metrics = pd.DataFrame([row for _, _, row in out])
    return traces, metrics


def _thesis_table_6_1() -> pd.DataFrame:
    from workbench.reference import load_table

    return load_table("table_6_1_max_error_percent").set_index("controller")


def table_6_1(metrics: pd.DataFrame) -> pd.DataFrame:
    """Table 6.1 analogue in long form: measured max steady-state error next to the thesis's.

    Parameters
    ----------
    metrics : pandas.DataFrame
        :func:`run_campaign` metrics (columns ``controller``, ``reference``, ``status``,
        ``max_ss_error_percent``).

    Returns
    -------
    pandas.DataFrame
        One row per (controller, reference): ``measured_percent``, ``thesis_percent`` (Table
        6.1), ``ratio`` (measured / thesis), ``thesis_text_percent`` and ``thesis_text_where``
        (the number the text gives, ERRATA 9; NaN where it gives none), ``status``.
    """
    for col in ("controller", "reference", "status", "max_ss_error_percent"):
        if col not in metrics.columns:
            raise ValueError(f"metrics: missing column {col!r}")
    thesis = _thesis_table_6_1()
    rows = []
    for _, m in metrics.iterrows():
        variant, ref = m["controller"], m["reference"]
        th_row = CONTROLLER_VARIANTS.get(variant)
        th = float(thesis.loc[th_row, REFERENCES[ref]]) if th_row in thesis.index else math.nan
        meas = float(m["max_ss_error_percent"])
        txt, where = THESIS_TEXT_PERCENT.get((variant, ref), (math.nan, ""))
        rows.append(
            {
                "controller": variant,
                "reference": ref,
                "status": m["status"],
                "measured_percent": meas,
                "thesis_percent": th,
                "ratio": meas / th if th and math.isfinite(th) else math.nan,
                "thesis_text_percent": txt,
                "thesis_text_where": where,
            }
        )
    return pd.DataFrame(rows)


def compute_time_table(metrics: pd.DataFrame) -> pd.DataFrame:
    """§4.4 comparison: per-step compute time of every case, with the thesis's mean.

    Returns one row per case with ``mean_us``, ``median_us``, ``p99_us``, ``max_us``,
    ``deadline_misses`` and ``thesis_mean_us`` (§4.4, AMPC only; NaN elsewhere) and
    ``ratio_mean`` (measured mean / thesis mean).
    """
    for col in ("controller", "reference", "compute_mean_ns"):
        if col not in metrics.columns:
            raise ValueError(f"metrics: missing column {col!r}")
    out = pd.DataFrame(
        {
            "controller": metrics["controller"],
            "reference": metrics["reference"],
            "status": metrics.get("status", "ok"),
            "mean_us": metrics["compute_mean_ns"] / 1e3,
            "median_us": metrics["compute_median_ns"] / 1e3,
            "p99_us": metrics["compute_p99_ns"] / 1e3,
            "max_us": metrics["compute_max_ns"] / 1e3,
            "deadline_misses": metrics["deadline_misses"],
        }
    )
    th = [
        THESIS_COMPUTE_MS.get((c, r), math.nan) * 1e3
        for c, r in zip(out["controller"], out["reference"], strict=True)
    ]
    out["thesis_mean_us"] = th
    out["ratio_mean"] = out["mean_us"] / out["thesis_mean_us"]
    return out.reset_index(drop=True)


def table_6_1_markdown(table: pd.DataFrame, digits: int = 2) -> str:
    """Wide Markdown rendering of :func:`table_6_1`: "measured (thesis, ×ratio)" per cell."""
    refs = [r for r in REFERENCES if r in set(table["reference"])]
    head = "| controller | " + " | ".join(REFERENCES[r] for r in refs) + " |"
    sep = "|---|" + "---|" * len(refs)
    lines = [head, sep]
    for variant in [v for v in CONTROLLER_VARIANTS if v in set(table["controller"])]:
        cells = []
        for r in refs:
            sel = table[(table["controller"] == variant) & (table["reference"] == r)]
            if sel.empty:
                cells.append("")
                continue
            x = sel.iloc[0]
            meas = x["measured_percent"]
            txt = f"{meas:.{digits}g}" if np.isfinite(meas) else "n/a"
            if x["status"] != "ok":
                txt += f" ({x['status']})"
            extra = f"{x['thesis_percent']:g}"
            if np.isfinite(x["thesis_text_percent"]) and (
                x["thesis_text_percent"] != x["thesis_percent"]
            ):
                extra += f"; text {x['thesis_text_percent']:g}"
            ratio = x["ratio"]
            rtxt = f", ×{ratio:.{digits}g}" if np.isfinite(ratio) else ""
            cells.append(f"{txt} ({extra}{rtxt})")
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: MRAC settings the thesis leaves open (ERRATA 6, 8), varied one at a time around the
#: defaults for the sensitivity table of docs/chapter6.md.
MRAC_SENSITIVITY: dict[str, dict] = {
    "default": {},
    "a_m=0": {"a_m": 0.0},
    "a_m=0.9": {"a_m": 0.9},
    "a_m=0.99": {"a_m": 0.99},
    "alpha0=1e-5": {"alpha0": 1e-5},
    "alpha0=1e-3": {"alpha0": 1e-3},
    "recursion=printed": {"recursion": "printed"},
    "target=current": {"target": "current"},
    "sampling=as_printed": {"sampling": "as_printed"},
    "dt_s=1": {"dt_s": 1.0},
    "dt_s=1, a_m=0": {"dt_s": 1.0, "a_m": 0.0},
}


def mrac_sensitivity_cases(*, duration_s: float = 10.0, seed: int = 0) -> list[CampaignCase]:
    """MRAC on every reference for each entry of :data:`MRAC_SENSITIVITY` (labelled cases)."""
    return [
        CampaignCase("mrac", r, duration_s=duration_s, seed=seed, options=dict(o), label=lab)
        for lab, o in MRAC_SENSITIVITY.items()
        for r in REFERENCES
    ]


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m workbench.campaign``: run the campaign and print the Markdown tables."""
    import argparse

    ap = argparse.ArgumentParser(description="Run the Table 6.1 campaign on the default rig.")
    ap.add_argument("--duration", type=float, default=10.0, help="trial length, s")
    ap.add_argument("--workers", type=int, default=None, help="process-pool size")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mrac-sensitivity", action="store_true", help="also vary MRAC's settings")
    ap.add_argument("--csv", default=None, help="write the metrics table to this CSV file")
    args = ap.parse_args(argv)

    cases = thesis_campaign(duration_s=args.duration, seed=args.seed)
    _, m = run_campaign(cases, max_workers=args.workers)
    print("## Max steady-state error, % of 10 µm: measured (thesis Table 6.1, ×ratio)\n")
    print(table_6_1_markdown(table_6_1(m)))
    cols = ["case_id", "status", "max_ss_error_percent", "rms_ss_error_um", "settling_s"]
    cols += ["transient_s", "reason"]
    print("\n## Per case\n")
    print(frame_markdown(m[cols]))
    ct = compute_time_table(m)
    print("\n## Compute time per step (µs)\n")
    print(frame_markdown(ct))
    if args.mrac_sensitivity:
        _, ms = run_campaign(
            mrac_sensitivity_cases(duration_s=args.duration, seed=args.seed),
            max_workers=args.workers,
        )
        ms["setting"] = ms["label"]
        piv = ms.pivot(index="setting", columns="reference", values="max_ss_error_percent")
        piv = piv.reindex(list(MRAC_SENSITIVITY))
        print("\n## MRAC sensitivity: max steady-state error, %\n")
        print(frame_markdown(piv.reset_index()))
        m = pd.concat([m, ms], ignore_index=True)
    if args.csv:
        m.to_csv(args.csv, index=False)


def frame_markdown(df: pd.DataFrame, digits: int = 3) -> str:
    """A DataFrame as a Markdown table, floats with ``digits`` significant digits."""

    def fmt(v: Any) -> str:
        if isinstance(v, float | np.floating):
            return "nan" if not np.isfinite(v) else f"{v:.{digits}g}"
        return str(v).replace("|", "/")

    head = "| " + " | ".join(str(c) for c in df.columns) + " |"
    sep = "|" + "---|" * len(df.columns)
    body = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep, *body])


if __name__ == "__main__":
    main()
