"""Stage 6, report: figures, tables, the rerun recording and the index (reports/<run>/)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from workbench.reference.catalogue import REFERENCES


def mrac_settings_frame() -> pd.DataFrame:
    """The Table 5.1 settings the campaign's MRAC uses, with the open constants (ERRATA 6, 8)."""
    from workbench.controllers.mrac import table_5_1_settings

    rows = []
    for ref in REFERENCES:
        s = table_5_1_settings(ref)
        rows.append(
            {
                "reference": ref,
                "alpha_hat_0": s.theta_hat0[0],
                "beta_hat_0": s.theta_hat0[1],
                "gamma_hat_0": s.theta_hat0[2],
                "sampling_time_s": s.dt_s,
                "adaptive_gain": s.gain,
                "lambda": s.lam,
                "vartheta": s.vartheta,
                "alpha_0": s.alpha0,
                "a_m": s.a_m,
                "recursion": s.recursion,
            }
        )
    return pd.DataFrame(rows)


def report(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Write ``reports/<pipeline>/``: every figure of the thesis that the run can rebuild
    (Figs. 2.1-5.20), Tables 2.1, 2.2, 3.1, 5.1 and 6.1 beside the thesis's, the rerun
    recording of every trial and identification run, and index.md/index.html with the
    "Does it reproduce?" section. The figures (most of the stage's time) are drawn a few
    per task through ``ctx.map``. The index lists the run's ``--set`` overrides
    (``ctx.overrides``; the stage declares ``uses_overrides = true``, so they are part of its
    cache key). The provenance (package version, git commit, date, rig files, overrides,
    executor, seeds) is gathered here, when the stage runs, and goes to the index, ``run.json``
    and the recording: never into the ``report_index`` artifact, which stays the same across
    clones and dates. A cached report keeps the record of the run that built it
    (:mod:`workbench.report.provenance` says why that run's commit is the right one). Each
    figure is drawn only when its data or drawing code changed: the others come from the
    figure cache in ``ctx.cache_dir/figures`` (:mod:`workbench.report.figure_cache`), so a
    sweep or a ``--set`` that changes some trials re-draws only their figures. Returns the
    list of written files.
    """
    from workbench.report.inputs import ReportInputs
    from workbench.report.provenance import gather_run_record
    from workbench.report.write import ReportOptions, write_report

    run_dir = ctx.output_dir / ctx.pipeline
    record = gather_run_record(
        run=ctx.pipeline,
        artifacts=inputs,
        overrides=ctx.overrides,
        executor=ctx.executor.describe(),
    )
    out = write_report(
        run_dir,
        ReportInputs.from_artifacts(inputs, mrac_settings_frame()),
        ReportOptions(
            formats=tuple(params["formats"]),
            recording=bool(params["recording"]),
            run_name=ctx.pipeline,
            settings=dict(params),
            overrides=dict(ctx.overrides),
            provenance=record,
            conclusion_map=ctx.root / params["conclusion_map"]
            if params.get("conclusion_map")
            else None,
            seed_spread=ctx.root / params["seed_spread"] if params.get("seed_spread") else None,
            monte_carlo=ctx.root / params["monte_carlo"] if params.get("monte_carlo") else None,
            figure_cache=Path(ctx.cache_dir) / "figures" if ctx.cache_dir is not None else None,
        ),
        map_fn=lambda fn, items: ctx.map(fn, items, what="figure tasks"),
    )
    files = sorted(
        p.relative_to(ctx.output_dir).as_posix() for p in run_dir.rglob("*") if p.is_file()
    )
    index = pd.DataFrame({"file": files})
    index.attrs["meta"] = {
        "n_claims": len(out.claims),
        "n_figures": len(out.figures.written),
        "figures_not_produced": len(out.figures.missing),
    }
    return {"report_index": index}
