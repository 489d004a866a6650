"""Stage seeds: Table 6.1 over sensor-noise seeds, judged by the median (issue 10, item 9).

Near the sensor floor one seed can decide a verdict. This stage re-runs the Table 6.1 cells
(the thesis's six variants, :func:`workbench.reference.catalogue.thesis_variants`, on the
references the trials stage ran) with the extra trial seeds ``trials.seed + o`` for ``o`` in
``seed_offsets`` (default 1-4, so seeds 1-4 beside the default ``trials.seed = 0``; read from
``case_metrics``), and writes each cell's median and min–max over all of them.

The cases are the trials stage's: its recorded parameters (the ``trial_status`` artifact's
metadata, after ``--set``) go through its own case builder
(:func:`workbench.stages.trials.build_cases`) with the same models, and only the seed
changes. So ``--set trials.rig=...`` or a sweep's rig overrides reach this stage without a
parameter of its own. Each case runs through :func:`workbench.campaign.runner.run_case` (the
fused loop) with no timing pass and no trace kept: only the runner's row (the
:func:`workbench.trial_metrics.trial_metrics` figures with the metrics stage's
``steady_state_start_s``). Rows are cached per case key
(:func:`workbench.campaign.case_cache.case_key`) in ``<stage cache>/rows/``, shared by every
sweep variant, so a sweep point that repeats a case does not run it again. The identification
(acquire, identify) is the pipeline's: the seeds are the trials' sensor noise only.

On a bench on the network no extra seed is run (a trial on hardware is not repeated behind
the user's back): the table then has the trials stage's one seed.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pandas as pd

from workbench.campaign.batches import by_variant
from workbench.campaign.case_cache import CaseCache, case_key
from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import run_case, use_python_path
from workbench.comparison import table_6_1
from workbench.frames import with_units
from workbench.reference.catalogue import main_campaign, thesis_variants
from workbench.stages.trials import build_cases, resolve_rig
from workbench.validation import check_int

#: The per-case figures kept from every seed (the runner's row).
KEPT = ("max_ss_error_percent", "max_ss_error_um", "rms_error_um", "settling_s", "transient_s")
#: Units of :data:`KEPT`.
KEPT_UNITS = {
    "max_ss_error_percent": "%",
    "max_ss_error_um": "um",
    "rms_error_um": "um",
    "settling_s": "s",
    "transient_s": "s",
}


def _rows(jobs: list[tuple[CampaignCase, str | None, str | None]]) -> list[dict]:
    """Worker: one variant's cases' runner rows, without the timing pass (module level: it
    pickles; one variant per task, :func:`workbench.campaign.batches.by_variant`), each job
    ``(case, key, cache directory)``; a case with a key is stored in the row cache by the
    worker, so that the stage's process does not write a file per case."""
    out = []
    for case, key, directory in jobs:
        row = run_case(case, timing=False)[1]
        if key is not None:
            CaseCache(directory).store(key, pd.DataFrame(), row)
        out.append(row)
    return out


def _stage_params(artifact: pd.DataFrame, what: str) -> dict:
    params = artifact.attrs.get("workbench", {}).get("params")
    if not isinstance(params, dict):
        raise ValueError(f"seeds: {what} carries no stage parameters (not a pipeline artifact)")
    return params


def seed_cases(inputs: dict, trials_params: dict, seeds: list[int], root: Path, ss_s: float):
    """The Table 6.1 cases of the trials stage (thesis variants it ran, no extra cases), once
    per seed of ``seeds``, with the steady-state window ``ss_s`` (s); and the rig."""
    python_path = tuple(str(root / p) for p in trials_params.get("python_path", []))
    use_python_path(python_path)
    ran = [c for c in thesis_variants() if c in trials_params["controllers"]]
    params = dict(trials_params, controllers=ran, extra=[])
    rig = resolve_rig(params, root)
    base = build_cases(inputs, params, rig, python_path) if ran else []
    cases = [
        dataclasses.replace(c, seed=s, steady_state_start_s=ss_s, timed=False)
        for s in seeds
        for c in base
    ]
    return cases, rig


def _cached_rows(ctx, cases: list[CampaignCase]) -> list[dict]:
    cache_dir = getattr(ctx, "cache_dir", None)
    cache = CaseCache(Path(cache_dir) / "rows") if cache_dir is not None else None
    keys = [case_key(c) for c in cases] if cache is not None else [None] * len(cases)
    rows: list = [cache.load(k) if cache is not None else None for k in keys]
    rows = [r[1] if r is not None else None for r in rows]
    todo = [i for i, r in enumerate(rows) if r is None]
    groups = by_variant([cases[i] for i in todo])
    directory = str(cache.dir) if cache is not None else None
    jobs = [[(cases[todo[j]], keys[todo[j]], directory) for j in g] for g in groups]
    done = ctx.map(_rows, jobs, "variants") if todo else []
    for g, batch in zip(groups, done, strict=True):
        for j, row in zip(g, batch, strict=True):
            rows[todo[j]] = row
    if hasattr(ctx, "log"):
        ctx.log(f"{len(todo)} of {len(cases)} seed cases run, {len(cases) - len(todo)} cached")
    return rows


def median_table(per_seed: pd.DataFrame) -> pd.DataFrame:
    """Table 6.1 judged by the median over seeds, from the long per-seed frame.

    One row per (controller, reference) in ``per_seed``'s order: the columns of
    :func:`workbench.comparison.table_6_1` with ``measured_percent`` the **median** of the
    ok seeds' ``max_ss_error_percent`` (and ``ratio`` its ratio to the thesis), then
    ``min_percent``, ``max_percent``, ``transient_s`` (median), ``n_seeds`` and ``n_ok``.
    A cell where any seed did not run ok takes that seed's status (one seed that is not ok
    marks the cell; with several such statuses, the first in alphabetical order); with no ok
    seed its figures are NaN ("not measured").
    """
    rows = []
    for (c, r), g in per_seed.groupby(["controller", "reference"], sort=False):
        ok = g[g["status"] == "ok"]
        bad = sorted(set(g["status"]) - {"ok"})
        err = ok["max_ss_error_percent"].astype(float)
        rows.append(
            {
                "controller": c,
                "reference": r,
                "status": bad[0] if bad else "ok",
                "max_ss_error_percent": float(err.median()) if len(ok) else math.nan,
                "min_percent": float(err.min()) if len(ok) else math.nan,
                "max_percent": float(err.max()) if len(ok) else math.nan,
                "transient_s": float(ok["transient_s"].astype(float).median())
                if len(ok)
                else math.nan,
                "n_seeds": int(g["seed"].nunique()),
                "n_ok": int(len(ok)),
            }
        )
    med = pd.DataFrame(rows)
    if med.empty:
        return med
    extra = med[["min_percent", "max_percent", "transient_s", "n_seeds", "n_ok"]]
    return pd.concat([table_6_1(med).reset_index(drop=True), extra], axis=1)


def _seed0_rows(case_metrics: pd.DataFrame, seed: int) -> pd.DataFrame:
    main = main_campaign(case_metrics)
    main = main[main["controller"].isin(thesis_variants())]
    return main.assign(seed=seed)


def seeds(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Run the Table 6.1 cases with the trial seeds ``trials.seed + seed_offsets`` (module
    docstring).

    Inputs: ``trial_status`` (its metadata: the trials stage's parameters), ``case_metrics``
    (the trials seed's figures and the metrics stage's ``steady_state_start_s``) and the
    models the thesis variants take (``pi_model``, ``arx_models``).

    Outputs: ``seed_metrics`` (one row per seed and case: ``seed``, ``case_id``,
    ``controller``, ``reference``, ``status`` and :data:`KEPT`) and ``table_6_1_seeds``
    (:func:`median_table`: Table 6.1 by the median over the seeds, with min and max).
    """
    trials_params = _stage_params(inputs["trial_status"], "trial_status")
    metrics_params = _stage_params(inputs["case_metrics"], "case_metrics")
    ss_s = float(metrics_params["steady_state_start_s"])
    base_seed = int(trials_params["seed"])
    if not isinstance(params["seed_offsets"], list):
        raise ValueError(
            f"seeds.seed_offsets: must be a list of integers, got {params['seed_offsets']!r}"
        )
    offsets = [check_int(s, "seeds.seed_offsets", minimum=1) for s in params["seed_offsets"]]
    if len(set(offsets)) != len(offsets):
        raise ValueError(f"seeds.seed_offsets: {offsets} must be distinct")
    extra = [base_seed + o for o in offsets]
    cases, rig = seed_cases(inputs, trials_params, extra, Path(ctx.root), ss_s)
    if rig.is_hardware:
        cases = []
        if hasattr(ctx, "log"):
            ctx.log("a bench on the network: no extra seed is run (the trials' seed only)")
    rows = _cached_rows(ctx, cases) if cases else []
    columns = ["seed", "case_id", "controller", "reference", "status", *KEPT]
    fresh = pd.DataFrame(
        [
            {k: row.get(k) for k in columns} | {"seed": c.seed}
            for c, row in zip(cases, rows, strict=True)
        ],
        columns=columns,
    )
    seed0 = _seed0_rows(inputs["case_metrics"], base_seed).reindex(columns=columns)
    per_seed = pd.concat([seed0, fresh], ignore_index=True) if len(fresh) else seed0
    per_seed[list(KEPT)] = per_seed[list(KEPT)].astype(float)
    with_units(per_seed, {"seed": "-"} | KEPT_UNITS)
    table = median_table(per_seed)
    with_units(
        table,
        {
            "measured_percent": "%",
            "thesis_percent": "%",
            "ratio": "-",
            "thesis_text_percent": "%",
            "min_percent": "%",
            "max_percent": "%",
            "transient_s": "s",
            "n_seeds": "-",
            "n_ok": "-",
        },
        steady_state_start_s=ss_s,
        seeds=[base_seed, *([] if rig.is_hardware else extra)],
    )
    return {"seed_metrics": per_seed.reset_index(drop=True), "table_6_1_seeds": table}
