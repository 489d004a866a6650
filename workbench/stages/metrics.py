"""Stage 5, metrics: the Table 6.1 analogue and the §4.4 computation-time comparison.

The one owner of both tables (:mod:`workbench.comparison`); the report renders them.
"""

from __future__ import annotations

import pandas as pd

from workbench.frames import require_columns, with_units


def _per_case(
    traces: pd.DataFrame, times: pd.DataFrame, status: pd.DataFrame, params: dict
) -> pd.DataFrame:
    from workbench.signals import reference_amplitude_um
    from workbench.trial_metrics import trial_metrics

    rows = []
    dt_s = float(traces.attrs.get("meta", {}).get("dt_s", 0.0005))
    by_case = dict(tuple(traces.groupby("case_id", sort=False)))
    # one pass over the 1.2 M rows, not one comparison of every case_id per case
    ns_by_case = {c: g.to_numpy() for c, g in times.groupby("case_id", sort=False)["compute_ns"]}
    for st in status.itertuples(index=False):
        row = {
            "case_id": st.case_id,
            "controller": st.controller,
            "reference": st.reference,
            "label": st.label,
            "status": st.status,
            "reason": st.reason,
            "amplitude_um": reference_amplitude_um(st.reference),
        }
        row |= {k: v for k, v in st._asdict().items() if k.startswith("bench_")}  # a bench run
        tr = by_case.get(st.case_id)
        if tr is None:  # a case that failed before its first sample: a row with no numbers
            rows.append(row)
            continue
        trace = tr.reset_index(drop=True)  # a new frame (copy-on-write): tr stays as it is
        if st.case_id in ns_by_case:  # a timed case (workbench.campaign.timing)
            trace["compute_ns"] = ns_by_case[st.case_id]
        trace.attrs["dt_s"] = dt_s
        m = trial_metrics(trace, row["amplitude_um"], float(params["steady_state_start_s"]))
        rows.append(row | m)
    return pd.DataFrame(rows)


def metrics(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Max steady-state error as % of the reference amplitude (Table 6.1; the steady-state
    window starts at ``steady_state_start_s``), RMS error and settling time per case, and the
    per-step compute-time statistics (§4.4) against the 0.5 ms sample period, one row per
    timed case (the trials stage's ``timing_reference`` and ``timing_controllers``,
    :mod:`workbench.campaign.timing`; a case without ``compute_times`` rows is not measured
    and has no row).
    """
    from workbench.comparison import compute_time_table, table_6_1
    from workbench.reference.catalogue import main_campaign

    traces, times, status = inputs["traces"], inputs["compute_times"], inputs["trial_status"]
    require_columns(traces, "traces", ["case_id", "t_s", "e_um"])
    per_case = _per_case(traces, times, status, params)
    main = main_campaign(per_case)
    t61 = table_6_1(main)
    with_units(
        t61,
        {"measured_percent": "%", "thesis_percent": "%", "ratio": "-", "thesis_text_percent": "%"},
        steady_state_start_s=float(params["steady_state_start_s"]),
    )
    timing_cols = [c for c in per_case.columns if c.startswith(("compute_", "deadline_m"))]
    errors = per_case[[c for c in per_case.columns if c not in timing_cols]]
    with_units(
        errors,
        {
            "max_ss_error_um": "um",
            "max_ss_error_percent": "%",
            "rms_error_um": "um",
            "settling_s": "s",
            "transient_s": "s",
            "amplitude_um": "um",
        },
    )
    require_columns(main, "case_metrics", ["compute_mean_ns"])
    timed = main["compute_mean_ns"].notna()
    ct = compute_time_table(main[timed])  # the timed cases only: the others are not measured
    with_units(
        ct,
        {
            "mean_us": "us",
            "median_us": "us",
            "p99_us": "us",
            "max_us": "us",
            "thesis_mean_us": "us",
            "ratio_mean": "-",
        },
        not_measured=[str(c) for c in main.loc[~timed, "case_id"]],
    )
    return {
        "table_6_1": t61,
        "case_metrics": errors.reset_index(drop=True),
        "compute_time": ct.reset_index(drop=True),
    }
