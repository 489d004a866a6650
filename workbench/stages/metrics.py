"""Stage 5, metrics: the Table 6.1 analogue and the §4.4 computation-time comparison.

The one owner of both tables (:mod:`workbench.comparison`); the report renders them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from workbench.frames import require_columns, with_units


def _blocks(frame: pd.DataFrame, ids: list[str], lengths: list[int]) -> dict[str, slice]:
    """Each case's rows of ``frame``: ``ids[i]``'s are the next ``lengths[i]`` rows when the
    frame is the cases' blocks in that order (as the trials stage writes ``traces`` and
    ``compute_times``; checked row by row in Arrow), else found by grouping."""
    if len(frame) == sum(lengths):
        got = pa.array(frame["case_id"])
        want = pa.array(ids, type=got.type).take(pa.array(np.repeat(np.arange(len(ids)), lengths)))
        if pc.all(pc.equal(got, want)).as_py() in (True, None):  # None: no rows
            ends = np.cumsum(lengths)
            return {
                c: slice(int(e - n), int(e)) for c, n, e in zip(ids, lengths, ends, strict=True)
            }
    return dict(frame.groupby("case_id", sort=False).indices)  # positions, in row order


def _per_case(
    traces: pd.DataFrame, times: pd.DataFrame, status: pd.DataFrame, params: dict
) -> pd.DataFrame:
    from workbench.signals import reference_amplitude_um
    from workbench.trial_metrics import trial_metrics

    rows = []
    dt_s = float(traces.attrs.get("meta", {}).get("dt_s", 0.0005))
    # plain copies: pandas deep-copies a frame's attrs (here the provenance) on every access
    traces, times = (f.copy(deep=False) for f in (traces, times))
    traces.attrs = times.attrs = {}
    ran = status[status["n_steps"] > 0] if "n_steps" in status else status.iloc[:0]
    ids, lengths = list(ran["case_id"]), [int(n) for n in ran["n_steps"]]
    in_traces = _blocks(traces, ids, lengths)
    timed = set(times["case_id"].unique())
    in_times = _blocks(
        times,
        [c for c in ids if c in timed],
        [n for c, n in zip(ids, lengths, strict=True) if c in timed],
    )
    t_s, e_um = traces["t_s"].to_numpy(), traces["e_um"].to_numpy()
    ns = times["compute_ns"].to_numpy()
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
        rows_of = in_traces.get(st.case_id)
        if rows_of is None:  # a case that failed before its first sample: a row with no numbers
            rows.append(row)
            continue
        trace = pd.DataFrame({"t_s": t_s[rows_of], "e_um": e_um[rows_of]})
        if st.case_id in in_times:  # a timed case (workbench.campaign.timing)
            trace["compute_ns"] = ns[in_times[st.case_id]]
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
