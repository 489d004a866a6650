"""Stage 6, report: figures, tables, the rerun recording and the index (reports/<run>/)."""

from __future__ import annotations

import pandas as pd

REFERENCES = ("yd1", "yd2", "yd3", "yd4")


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


def _parameters(a: dict, params: dict) -> dict:
    meta = a["pi_ident_run"].attrs.get("meta", {})
    return {
        "rig": meta.get("rig", {}),
        "trials": a["trial_status"].attrs.get("meta", {})
        | {
            "cases": int(len(a["trial_status"])),
            "diverged_or_failed": ", ".join(
                f"{r.case_id}: {r.reason}"
                for r in a["trial_status"].itertuples()
                if r.status != "ok"
            )
            or "none",
        },
        "steady_state_start_s": a["table_6_1"].attrs.get("meta", {}).get("steady_state_start_s"),
        "report": dict(params),
    }


def report(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Write ``reports/<pipeline>/``: every figure of the thesis that the run can rebuild
    (Figs. 2.1-5.20), Tables 2.1, 2.2, 3.1, 5.1 and 6.1 beside the thesis's, the rerun
    recording of every trial and identification run, and index.md/index.html with the
    "Does it reproduce?" section. Returns the list of written files.
    """
    from workbench.report.figures import figure_tasks, render_figure_task, write_rendered
    from workbench.report.index import trials_from_artifacts, write_report
    from workbench.stages import claims as C

    a = inputs
    trials = trials_from_artifacts(
        a["traces"], compute_times=a["compute_times"], trial_status=a["trial_status"]
    )
    identification = {"pi": a["pi_fit_trace"], "arx": a["arx_fit_trace"]}
    run_dir = ctx.output_dir / ctx.pipeline
    # The figures (most of the stage's time) are drawn per family through the executor,
    # each task with only its family's data; the files come back as bytes, in order.
    tasks = figure_tasks(
        trials=trials,
        identification=identification,
        simulations={"bouc_wen_loop": a["bouc_wen_loop"], "mrac_simulation": a["mrac_simulation"]},
        formats=tuple(params["formats"]),
    )
    figures = write_rendered(
        run_dir / "figures", ctx.map(render_figure_task, tasks, what="figure families")
    )
    claims = (
        C.errata_claims(a["inverse_table_2_2"], a["arx_models"])
        + C.chapter_6_claims(a["case_metrics"])
        + C.mpc_reference_claims(a["case_metrics"])
        + C.timing_claims(a["compute_time"])
        + C.simulation_claims(a["mrac_simulation"])
        + C.asymmetric_fit_claims(a["pi_fit_summary"])
        + C.beyond_claims(a["case_metrics"])
    )
    out = write_report(
        run_dir,
        trials=trials,
        identification=identification,
        simulations={"bouc_wen_loop": a["bouc_wen_loop"], "mrac_simulation": a["mrac_simulation"]},
        pi_model=a["pi_model"],
        pi_A=float(a["pi_model"].attrs.get("meta", {}).get("A_um_per_V")),
        inverse=a["inverse_table_2_2"],
        identified_inverse=a["inverse_pi"],
        arx=a["arx_models"],
        mrac_settings=mrac_settings_frame(),
        metrics=a["case_metrics"],
        compute_time=a["compute_time"],
        parameters=_parameters(a, params),
        claims=claims,
        formats=tuple(params["formats"]),
        recording=bool(params["recording"]),
        run_name=ctx.pipeline,
        figures=figures,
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
