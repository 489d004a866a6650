"""The real thesis pipeline (pipelines/thesis.toml) on a short configuration.

Runs the real ``wb`` CLI in a scratch project (a copy of the pipeline declaration and the rig
file), so the repository's data/ and reports/ are never touched.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.pipeline import LocalPoolExecutor, SerialExecutor, check_determinism, read_artifact
from workbench.pipeline.declaration import load_pipeline

ROOT = Path(__file__).resolve().parents[1]
#: A short campaign: 2 s trials of three controllers on two references.
SHORT = [
    "trials.duration_s=2.0",
    "metrics.steady_state_start_s=1.0",
    'trials.controllers=["pi", "mpc", "mrac"]',
    'trials.references=["yd1", "yd3"]',
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
    "simulate.sec_5_4_samples=4000",
    "learning.duration_s=2.0",
    "learning.iterations=2",
    'learning.references=["yd1"]',
    "learning.steady_state_start_s=1.0",
]


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("thesis")
    (root / "pipelines").mkdir()
    (root / "hw").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", root / "pipelines" / "thesis.toml")
    for rig in ("pft1110-sim.toml", "pft1110-fast.toml"):
        shutil.copy(ROOT / "hw" / rig, root / "hw" / rig)
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    return root


def _wb(project: Path, *args: str):
    sets = [x for s in SHORT for x in ("--set", s)]
    cfg = ["--config", str(project / "pipelines" / "thesis.toml")]
    return CliRunner().invoke(main, [args[0], *cfg, *args[1:], *sets])


@pytest.fixture(scope="module")
def built(project: Path) -> Path:
    r = _wb(project, "pipeline", "all", "--jobs", "2")
    assert r.exit_code == 0, r.output
    assert "9 ran, 0 cached" in r.output
    return project


def test_second_run_does_no_work(built: Path):
    r = _wb(built, "pipeline", "all", "--jobs", "2")
    assert r.exit_code == 0, r.output
    assert "0 ran, 9 cached" in r.output


def test_artifacts_carry_units_and_provenance(built: Path):
    run = read_artifact(built / "data" / "thesis" / "acquire" / "pi_ident_run.parquet")
    assert list(run.columns[:4]) == ["t_s", "u_V", "v_abs_V", "y_um"]
    wb_meta = run.attrs["workbench"]
    assert wb_meta["stage"] == "acquire" and wb_meta["units"]["y_um"] == "um"
    assert wb_meta["meta"]["rig"]["params"]["capacitance_uF"] == 10.8
    # The rig file is recorded relative to the project root: two clones write the same bytes.
    assert wb_meta["meta"]["rig"]["source"] == "hw/pft1110-sim.toml"
    traces = read_artifact(built / "data" / "thesis" / "trials" / "traces.parquet")
    assert set(traces["case_id"]) >= {"pi-yd1", "mpc-yd3", "mrac-yd1"}
    assert traces.groupby("case_id").size().min() > 0


def test_unstable_case_is_recorded_and_the_campaign_completes(built: Path):
    status = read_artifact(built / "data" / "thesis" / "trials" / "trial_status.parquet")
    bad = status[status["label"] == "unstable"].iloc[0]
    assert bad["status"] == "diverged" and "voltage limits" in bad["reason"]
    assert (status[status["label"] == ""]["status"] == "ok").all()
    traces = read_artifact(built / "data" / "thesis" / "trials" / "traces.parquet")
    u = traces[traces["case_id"] == bad["case_id"]]["u_V"]
    assert u.max() <= 120.0 and u.min() >= -30.0


def test_report_figures_exist_and_table_6_1_matches_the_metrics(built: Path):
    run_dir = built / "reports" / "thesis"
    index = (run_dir / "index.md").read_text(encoding="utf-8")
    pngs = [
        line.split("](")[1].split(")")[0] for line in index.splitlines() if "](figures/" in line
    ]
    assert pngs, "the index links no figure"
    for rel in pngs:
        data = (run_dir / rel).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", rel
        width, height = struct.unpack(">II", data[16:24])
        assert width > 100 and height > 100, rel
    ours = pd.read_csv(run_dir / "tables" / "table_6_1.csv")
    metrics = read_artifact(built / "data" / "thesis" / "metrics" / "case_metrics.parquet")
    seeds = read_artifact(built / "data" / "thesis" / "seeds" / "table_6_1_seeds.parquet")
    median = {(r.controller, r.reference): r.measured_percent for r in seeds.itertuples()}
    main_cases = metrics[metrics["label"] == ""]
    value_col = next(c for c in ours.columns if c.startswith("ours"))
    for rec in main_cases.itertuples():
        sel = ours[(ours["controller"] == rec.controller) & (ours["reference"] == rec.reference)]
        assert len(sel) == 1
        # A thesis cell is the seeds stage's median over the seeds, the others this seed's.
        want = median.get((rec.controller, rec.reference), rec.max_ss_error_percent)
        assert sel[value_col].iloc[0] == pytest.approx(want, rel=1e-12)
    assert (run_dir / "recording.rrd").stat().st_size > 0


def test_the_recording_holds_every_trial_at_float32_precision(built: Path):
    # every case of the trials stage, the labelled extras included, read back with rerun's
    # own reader (read_recording_trials streams the file with rerun.chunk.RrdReader)
    import numpy as np

    from workbench.trace.columns import trial_controller_part
    from workbench.trace.rerun_sink import read_recording_trials

    data = built / "data" / "thesis" / "trials"
    status = read_artifact(data / "trial_status.parquet")
    traces = read_artifact(data / "traces.parquet")
    back = read_recording_trials(built / "reports" / "thesis" / "recording.rrd")
    logged = status[status["case_id"].isin(set(traces["case_id"]))]
    assert (logged["label"] != "").any()  # the extras are part of what is checked
    want = {
        (trial_controller_part(r.controller, r.label), r.reference): r.case_id
        for r in logged.itertuples()
    }
    assert set(back) == set(want)
    for key, case_id in want.items():
        trace = traces[traces["case_id"] == case_id].sort_values("k")
        got = back[key]
        assert len(got) == len(trace), key
        for col in ("yd_um", "y_um", "e_um", "u_V"):
            x = trace[col].to_numpy(dtype=np.float64)
            np.testing.assert_array_equal(got[col], x.astype(np.float32), err_msg=str(key))


def test_the_seeds_stage_runs_the_trials_cases_with_four_more_seeds(built: Path):
    """Issue 10, item 9: the thesis cells the trials ran (pi, mpc, mrac on yd1 and yd3 in this
    short run) with trial seeds 1-4 beside seed 0, whose rows are the metrics stage's."""
    data = built / "data" / "thesis"
    per_seed = read_artifact(data / "seeds" / "seed_metrics.parquet")
    table = read_artifact(data / "seeds" / "table_6_1_seeds.parquet")
    metrics = read_artifact(data / "metrics" / "case_metrics.parquet").set_index("case_id")
    cells = {(c, r) for c in ("pi", "mpc", "mrac") for r in ("yd1", "yd3")}
    assert set(zip(table["controller"], table["reference"], strict=True)) == cells
    assert sorted(set(per_seed["seed"])) == [0, 1, 2, 3, 4] and len(per_seed) == 5 * len(cells)
    zero = per_seed[per_seed["seed"] == 0].set_index("case_id")
    assert zero["max_ss_error_percent"].to_dict() == pytest.approx(
        metrics.loc[zero.index, "max_ss_error_percent"].to_dict(), rel=1e-12
    )
    # Another seed is another noise realisation, through the same cases and steady state.
    other = per_seed[per_seed["seed"] == 1].set_index("case_id")["max_ss_error_percent"]
    assert (other != zero["max_ss_error_percent"].loc[other.index]).any()
    for rec in table.itertuples():
        got = per_seed[
            (per_seed.controller == rec.controller) & (per_seed.reference == rec.reference)
        ]
        assert rec.measured_percent == pytest.approx(got["max_ss_error_percent"].median())
        assert rec.n_seeds == 5 and table.attrs["meta"]["steady_state_start_s"] == 1.0


def test_two_cold_builds_are_byte_identical(project: Path):
    # Serial build, then a 2-process build, both from cold in scratch stores; every
    # deterministic Parquet artifact must come out byte-identical.
    pipe = load_pipeline(project / "pipelines" / "thesis.toml", SHORT)
    makers = iter([SerialExecutor, lambda: LocalPoolExecutor(2)])
    rep = check_determinism(pipe, lambda: next(makers)(), targets=("metrics",))
    assert rep.ok, rep.details
    assert "traces" in rep.identical and "table_6_1" in rep.identical
    assert set(rep.skipped) == {"compute_times", "compute_time"}


def test_bad_override_is_one_clear_line(project: Path):
    r = CliRunner().invoke(
        main,
        [
            "pipeline",
            "--config",
            str(project / "pipelines" / "thesis.toml"),
            "--set",
            "trials.duration_s=ten",
        ],
    )
    assert r.exit_code == 2
    assert "trials.duration_s" in r.output and "Traceback" not in r.output


def test_sweep_of_a_rig_and_a_controller_parameter_gives_one_table(built: Path, tmp_path):
    # Issue 5: a grid of rig (sensor noise) and controller (MRAC's Γ) parameters through the
    # same trials stage, collected into one metrics table.
    csv = tmp_path / "sweep.csv"
    r = _wb(
        built,
        "sweep",
        "--grid",
        "trials.sensor_noise_scale=0,1",
        "--grid",
        "trials.mrac_gain_scale=1,2",
        "--jobs",
        "2",
        "--csv",
        str(csv),
    )
    assert r.exit_code == 0, r.output
    table = pd.read_csv(csv)
    assert {"trials.sensor_noise_scale", "trials.mrac_gain_scale"} <= set(table.columns)
    assert len(table) == 4 * 13  # 4 grid points x (3 controllers x 2 references + 7 extras)
    pi = table[(table["case_id"] == "pi-yd1")].set_index(
        ["trials.sensor_noise_scale", "trials.mrac_gain_scale"]
    )
    # Noise changes the PI trial; MRAC's gain does not.
    assert pi.loc[(0, 1), "rms_error_um"] != pi.loc[(1, 1), "rms_error_um"]
    assert pi.loc[(1, 1), "rms_error_um"] == pi.loc[(1, 2), "rms_error_um"]
    mrac = table[(table["case_id"] == "mrac-yd1")].set_index(
        ["trials.sensor_noise_scale", "trials.mrac_gain_scale"]
    )
    assert mrac.loc[(1, 1), "rms_error_um"] != mrac.loc[(1, 2), "rms_error_um"]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_rerun_connect_streams_every_trial_live(built: Path, tmp_path):
    # A real rerun process receiving on loopback and saving what it gets (`rerun --save`).
    import signal
    import subprocess
    import time

    from workbench.trace.rerun_sink import read_recording_summary

    port = _free_port()
    saved = tmp_path / "live.rrd"
    receiver = subprocess.Popen(
        ["rerun", "--port", str(port), "--save", str(saved)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(2.0)
        r = _wb(
            built,
            "pipeline",
            "trials",
            "--force",
            "trials",
            "--jobs",
            "2",
            "--rerun-connect",
            f"127.0.0.1:{port}",
        )
        assert r.exit_code == 0, r.output
        time.sleep(1.0)
    finally:
        receiver.send_signal(signal.SIGINT)  # lets rerun finish the file
        receiver.wait(timeout=20)
    summary = read_recording_summary(saved)
    steps = int(2.0 / 0.0005)
    for c in ("pi", "mpc", "mrac"):
        for ref in ("yd1", "yd3"):
            assert summary[f"trials/{ref}/{c}/y_um"] == steps, (c, ref)
    assert 0 < summary["trials/yd1/pi_unstable/y_um"] < steps


def test_a_rig_file_chosen_with_set_is_a_tracked_dependency(tmp_path_factory):
    # path_params: the file a `rig` parameter points to is hashed after --set, so editing it
    # makes the stage stale.
    root = tmp_path_factory.mktemp("rigdep")
    (root / "pipelines").mkdir()
    (root / "hw").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", root / "pipelines" / "thesis.toml")
    shutil.copy(ROOT / "hw" / "pft1110-sim.toml", root / "hw" / "custom.toml")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    cfg = ["--config", str(root / "pipelines" / "thesis.toml")]
    sets = [
        "--set",
        "acquire.rig=hw/custom.toml",
        "--set",
        "acquire.pi_duration_s=1.0",
        "--set",
        "acquire.arx_duration_s=1.0",
        "--set",
        "trials.rig=hw/custom.toml",
        "--set",
        "learning.rig=hw/custom.toml",
    ]
    r = CliRunner().invoke(main, ["pipeline", "acquire", *cfg, *sets, "--jobs", "1"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["status", "acquire", *cfg, *sets])
    assert "acquire  fresh" in r.output, r.output
    with open(root / "hw" / "custom.toml", "a") as f:
        f.write("\n# edited\n")
    r = CliRunner().invoke(main, ["status", "acquire", *cfg, *sets])
    assert "dependency changed: hw/custom.toml" in r.output, r.output
    r = CliRunner().invoke(main, ["pipeline", *cfg, "--set", "acquire.rig=hw/missing.toml"])
    assert r.exit_code == 2 and "hw/missing.toml" in r.output
