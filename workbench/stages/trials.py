"""Stage 4, trials: every controller on every reference on the rig (Table 6.1 campaign)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from workbench.stages._frames import TRACE_UNITS, require_columns, with_units

if TYPE_CHECKING:  # type names only: stage modules import the library lazily
    from workbench.campaign import CampaignCase
    from workbench.ident.arx import ARXModel


def _arx_from_table(table: pd.DataFrame, label: str) -> ARXModel:
    from workbench.ident.arx import ARXModel

    require_columns(table, "arx_models", ["model", "a1", "a2", "b1", "b2"])
    rows = table[table["model"] == label]
    if rows.empty:
        raise ValueError(f"trials.mpc_model: no ARX model {label!r} in arx_models")
    r = rows.iloc[0]
    return ARXModel(a=(float(r["a1"]), float(r["a2"])), b=(float(r["b1"]), float(r["b2"])))


#: trials.mpc_model value -> row of the ``arx_models`` artifact.
MPC_MODELS = {
    "table_3_1": "thesis_table_3_1_a2_minus",
    "least_squares": "least_squares",
    "output_error": "output_error",
}
#: trials.feedforward_inverse value -> FeedforwardParams options.
FEEDFORWARD_SOURCES = ("identified", "table_2_1", "printed")


def _options(controller: str, reference: str, params: dict, inputs: dict) -> dict:
    """Controller options the pipeline sets (model sources, sweep scales)."""
    from workbench.controllers.mrac import table_5_1_settings
    from workbench.stages.invert import pi_model_from_frame
    from workbench.validation import check_positive

    opts: dict = {}
    if controller == "mrac" and float(params["mrac_gain_scale"]) != 1.0:
        scale = check_positive(params["mrac_gain_scale"], "trials.mrac_gain_scale")
        opts["gain"] = table_5_1_settings(reference).gain * scale
    if controller in ("ff_asym", "ff_asym_pi"):
        opts["model"], opts["u_range_V"] = asym_model_from_frame(inputs["asym_pi_model"])
    if controller in ("feedforward", "ff_pi"):
        src = params["feedforward_inverse"]
        if src not in FEEDFORWARD_SOURCES:
            raise ValueError(f"trials.feedforward_inverse: must be one of {FEEDFORWARD_SOURCES}")
        if src == "identified":
            opts["model"] = pi_model_from_frame(inputs["pi_model"])
        elif src == "printed":
            opts["table"] = "printed"
    if controller in ("mpc",):
        label = params["mpc_model"]
        if label not in MPC_MODELS:
            raise ValueError(f"trials.mpc_model: must be one of {sorted(MPC_MODELS)}")
        opts["model"] = _arx_from_table(inputs["arx_models"], MPC_MODELS[label])
    return opts


def _rig_overrides(params: dict, rig_file: str) -> dict:
    """Rig changes for sweeps: ``sensor_noise_scale`` multiplies the rig file's noise."""
    from workbench.rigs.sim import params_from_toml
    from workbench.validation import check_positive

    scale = check_positive(
        params["sensor_noise_scale"], "trials.sensor_noise_scale", allow_zero=True
    )
    if scale == 1.0:
        return {}
    return {"sensor_noise_um": params_from_toml(rig_file).sensor_noise_um * scale}


def asym_model_from_frame(df: pd.DataFrame):
    """Rebuild the asymmetric PI model and its invertible command range from the artifact."""
    from workbench.hysteresis.asymmetric import AsymmetricPIModel

    require_columns(df, "asym_pi_model", ["r_V", "mu"])
    meta = df.attrs.get("meta", {})
    if "poly" not in meta or "u_range_V" not in meta:
        raise ValueError("asym_pi_model: metadata has no poly/u_range_V")
    model = AsymmetricPIModel(df["r_V"].to_numpy(), df["mu"].to_numpy(), np.array(meta["poly"]))
    return model, tuple(float(v) for v in meta["u_range_V"])


def build_cases(inputs: dict, params: dict, rig_file: str) -> list[CampaignCase]:
    """The campaign cases: ``controllers`` × ``references`` plus the ``extra`` cases."""
    from workbench.campaign import CampaignCase

    common = {
        "duration_s": float(params["duration_s"]),
        "seed": int(params["seed"]),
        "rig_file": rig_file,
        "rig_overrides": _rig_overrides(params, rig_file),
    }
    cases = [
        CampaignCase(c, r, options=_options(c, r, params, inputs), **common)
        for c in params["controllers"]
        for r in params["references"]
    ]
    for extra in params.get("extra", []):
        c, r = extra["controller"], extra["reference"]
        opts = _options(c, r, params, inputs) | dict(extra.get("options", {}))
        cases.append(CampaignCase(c, r, options=opts, label=extra["label"], **common))
    return cases


def _run(case: CampaignCase) -> tuple[pd.DataFrame, dict]:
    """Worker: one case. Module level so the process pool can pickle it; it imports the
    campaign lazily like the rest of this module (see workbench.stages)."""
    from workbench.campaign import run_case

    return run_case(case)


def _run_streaming(ctx, cases: list[CampaignCase], address: str) -> list:
    """Run the cases a batch (one per core) at a time and stream each finished trial to the
    rerun viewer at ``address``. Results are the same as ``ctx.map`` (item order)."""
    from workbench.trace.rerun_sink import RerunSink

    sink = RerunSink().connect(address)
    batch = max(1, os.cpu_count() or 1)
    results: list = []
    try:
        for i in range(0, len(cases), batch):
            chunk = cases[i : i + batch]
            done = ctx.map(_run, chunk, what=f"trials {i + 1}-{i + len(chunk)}/{len(cases)}")
            for case, (trace, _row) in zip(chunk, done, strict=True):
                if not trace.empty:
                    label = case.controller + (f"_{case.label}" if case.label else "")
                    sink.log_trial(label, case.reference, trace)
            results.extend(done)
        sink.send_blueprint()
    finally:
        sink.close()
    return results


def _tidy(trace: pd.DataFrame, case: CampaignCase) -> pd.DataFrame:
    df = trace.copy()
    for col in df.columns:
        if col.startswith("est_") and df[col].dtype == bool:
            df[col] = df[col].astype(np.float64)
    df.insert(0, "case_id", case.case_id)
    df.insert(1, "controller", case.controller)
    df.insert(2, "reference", case.reference)
    return df


def trials(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Run the campaign through the executor and split the results.

    Outputs: ``traces`` (every sample of every case; ``est_*`` columns NaN where a controller
    has no such estimate), ``compute_times`` (the measured ``compute_ns`` per step: not
    deterministic) and ``trial_status`` (one row per case: status and reason of a diverged or
    failed trial, ARCHITECTURE: a diverging trial does not crash the run).
    """
    rig_file = Path(params["rig"])
    if not rig_file.is_absolute():
        rig_file = Path(ctx.root) / rig_file
    cases = build_cases(inputs, params, str(rig_file))
    address = getattr(ctx, "rerun_connect", None)
    results = _run_streaming(ctx, cases, address) if address else ctx.map(_run, cases, "trials")
    traces, times, status = [], [], []
    for case, (trace, row) in zip(cases, results, strict=True):
        status.append(
            {
                "case_id": case.case_id,
                "controller": case.controller,
                "reference": case.reference,
                "label": case.label,
                "status": row["status"],
                "reason": row.get("reason", "") or "",
                "n_steps": int(row.get("n_steps", 0)),
                "options": ", ".join(f"{k}={v!r}" for k, v in case.options.items() if k != "model"),
            }
        )
        if trace.empty:
            continue
        traces.append(_tidy(trace.drop(columns=["compute_ns"]), case))
        times.append(
            pd.DataFrame(
                {
                    "case_id": case.case_id,
                    "k": trace["k"].to_numpy(),
                    "compute_ns": trace["compute_ns"].to_numpy(),
                }
            )
        )
    if not traces:
        raise ValueError("trials: no case produced a trace")
    units = TRACE_UNITS | {
        c: "see controller" for t in traces for c in t.columns if c.startswith("est_")
    }
    out_traces = with_units(
        pd.concat(traces, ignore_index=True),
        units,
        dt_s=float(cases[0].dt_s),
    )
    out_times = with_units(pd.concat(times, ignore_index=True), {"k": "-", "compute_ns": "ns"})
    out_status = with_units(pd.DataFrame(status), {"n_steps": "-"})
    return {"traces": out_traces, "compute_times": out_times, "trial_status": out_status}
