"""The §4.4 timing pass per variant (workbench.campaign.timing): which cases are timed, and an
untimed case is "not measured" through the metrics stage and the report, never a number."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.campaign.cases import CampaignCase
from workbench.campaign.timing import is_timed, select_timed
from workbench.pipeline.context import StageContext
from workbench.pipeline.executors import SerialExecutor
from workbench.report.campaign_tables import compute_time_table
from workbench.report.figure_specs import REPORT_FIGURES
from workbench.report.inputs import trials_from_artifacts
from workbench.report.render import FigureData
from workbench.rigs import load_rig_spec
from workbench.stages.metrics import metrics
from workbench.stages.trials import build_cases, timed_cases, trials

ROOT = Path(__file__).resolve().parents[1]
PARAMS = {
    "rig": "hw/pft1110-sim.toml",
    "sensor_noise_scale": 1.0,
    "controllers": ["pi", "ampc_np3", "mrac"],
    "references": ["yd1", "yd2"],
    "duration_s": 0.1,
    "seed": 0,
    "feedforward_inverse": "table_2_1",
    "mpc_model": "table_3_1",
    "mrac_gain_scale": 1.0,
    "extra": [{"controller": "pi", "reference": "yd1", "label": "x", "options": {"kp": 0.5}}],
    "timing_reference": "yd1",
    "timing_controllers": ["ampc_np3"],
}


def _cases(params: dict):
    rig = load_rig_spec(params["rig"], {}, root=ROOT)
    return timed_cases(build_cases({}, params, rig), params)


def test_every_variant_on_the_reference_and_the_named_variants_everywhere():
    timed = {c.case_id for c in _cases(PARAMS) if c.timed}
    # pi and mrac on yd1 only, AMPC on both references; the labelled extra is not timed
    assert timed == {"pi-yd1", "ampc_np3-yd1", "ampc_np3-yd2", "mrac-yd1"}


def test_the_thesis_pipeline_times_the_cases_its_figures_show():
    import tomllib

    declared = tomllib.loads((ROOT / "pipelines" / "thesis.toml").read_text())
    params = declared["stages"]["trials"]["params"]
    refs, variants = params["references"], params["controllers"]
    cases = select_timed(
        [CampaignCase(v, r) for v in variants for r in refs],
        params["timing_reference"],
        params["timing_controllers"],
        references=refs,
        variants=variants,
    )
    timed = {(c.controller, c.reference) for c in cases if c.timed}
    # every compute-time figure of the registry (Figs. 4.14-4.37, 5.8) is a timed case
    shown = {(s.controller, s.reference) for s in REPORT_FIGURES if s.kind == "compute"}
    assert len(shown) == 9 and shown <= timed
    assert {c for c, _ in timed} == set(variants)  # the §4.4 table: one row per variant at least
    assert len(timed) == len(variants) + 2 * (len(refs) - 1) < len(cases)


def test_no_timing_parameters_times_every_case():
    params = {k: v for k, v in PARAMS.items() if not k.startswith("timing_")}
    assert all(c.timed for c in _cases(params))


@pytest.mark.parametrize(
    ("reference", "controllers", "message"),
    [
        ("yd9", [], "trials.timing_reference: 'yd9' is not a reference"),
        ("yd1", ["ampc_np4"], "trials.timing_controllers: ['ampc_np4'] are not variant keys"),
        ("yd1", "ampc_np3", "trials.timing_controllers: must be a list of variant keys"),
    ],
)
def test_bad_timing_parameters_name_the_problem(reference, controllers, message):
    cases = _cases({k: v for k, v in PARAMS.items() if not k.startswith("timing_")})
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        select_timed(
            cases, reference, controllers, references=["yd1", "yd2"], variants=["pi", "ampc_np3"]
        )


def test_a_run_without_the_timing_reference_times_each_variant_on_its_first_reference():
    # --set trials.references=["yd2"] and controllers without AMPC: the §4.4 table still
    # gets one row per controller, and naming a variant the run lacks times nothing
    params = PARAMS | {"references": ["yd2"], "controllers": ["pi", "mrac"], "extra": []}
    params["timing_controllers"] = ["ampc_np3", "ampc_np5"]
    assert {c.case_id for c in _cases(params) if c.timed} == {"pi-yd2", "mrac-yd2"}


def test_is_timed_leaves_labelled_cases_out():
    cases = _cases(PARAMS)
    extra = next(c for c in cases if c.label)
    assert not is_timed(extra, "yd1", ["pi"])


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("timing")
    ctx = StageContext(
        stage="trials",
        seed=0,
        executor=SerialExecutor(),
        output_dir=tmp,
        pipeline="test",
        root=ROOT,
    )
    out = trials({}, PARAMS, ctx)
    status = out["trial_status"]
    status.attrs.setdefault("workbench", {})["params"] = PARAMS
    m = metrics(
        {"traces": out["traces"], "compute_times": out["compute_times"], "trial_status": status},
        {"steady_state_start_s": 0.05},
        ctx,
    )
    return out, m


def test_untimed_cases_have_no_compute_times_and_no_compute_time_row(outputs):
    out, m = outputs
    times = out["compute_times"]
    assert set(times["case_id"]) == {"pi-yd1", "ampc_np3-yd1", "ampc_np3-yd2", "mrac-yd1"}
    assert (times["compute_ns"] > 0).all()  # measured, never the fused loop's -1
    assert set(out["traces"]["case_id"]) == set(out["trial_status"]["case_id"])  # all traced
    ct = m["compute_time"]
    assert {tuple(r) for r in ct[["controller", "reference"]].to_numpy()} == {
        ("pi", "yd1"),
        ("ampc_np3", "yd1"),
        ("ampc_np3", "yd2"),
        ("mrac", "yd1"),
    }
    assert np.isfinite(ct["mean_us"]).all()
    assert sorted(ct.attrs["meta"]["not_measured"]) == ["mrac-yd2", "pi-yd2"]
    assert "compute_mean_ns" not in m["case_metrics"].columns  # the error table is as before


def test_the_report_says_not_measured_instead_of_drawing_nothing(outputs, tmp_path):
    out, m = outputs
    table = compute_time_table(m["compute_time"], tmp_path)
    note = next(n for n in table.notes if n.startswith("Not measured"))
    assert "mrac-yd2" in note and "pi-yd2" in note
    split = trials_from_artifacts(
        out["traces"], compute_times=out["compute_times"], trial_status=out["trial_status"]
    )
    assert "compute_ns" in split[("mrac", "yd1")].columns
    assert "compute_ns" not in split[("mrac", "yd2")].columns  # no NaN column: not measured
    data = FigureData(trials=split)
    fig_5_8 = next(s for s in REPORT_FIGURES if s.number == "5.8")  # MRAC on yd1: timed
    assert data.lookup(fig_5_8)[0] is not None
    untimed = next(s for s in REPORT_FIGURES if s.kind == "compute" and s.controller == "ampc_np3")
    moved = dataclasses.replace(untimed, controller="mrac", reference="yd2")
    df, why = data.lookup(moved)
    assert df is None and "not measured" in why
    other = next(s for s in REPORT_FIGURES if s.kind == "error" and s.controller == "mrac")
    assert data.lookup(dataclasses.replace(other, reference="yd2"))[0] is not None


def test_metrics_find_the_cases_in_any_row_order(outputs):
    out, _ = outputs
    traces, times, status = out["traces"], out["compute_times"], out["trial_status"]
    shuffled = traces.sample(frac=1.0, random_state=0).sort_values(["case_id", "k"])
    shuffled.attrs = traces.attrs
    inputs = {"traces": traces, "compute_times": times, "trial_status": status}
    a = metrics(inputs, {"steady_state_start_s": 0.05}, None)["case_metrics"]
    inputs["traces"] = shuffled.reset_index(drop=True)
    b = metrics(inputs, {"steady_state_start_s": 0.05}, None)["case_metrics"]
    key = ["case_id"]
    pd.testing.assert_frame_equal(
        a.sort_values(key).reset_index(drop=True), b.sort_values(key).reset_index(drop=True)
    )
