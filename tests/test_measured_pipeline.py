"""The measured-data pipeline (pipelines/measured.toml) on a generated record.

Runs the real ``wb`` CLI in a scratch project (a copy of the pipeline declaration), so the
repository's data/ and reports/ are never touched.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from measured_record import write_record

from workbench.cli import main
from workbench.pipeline.store import read_artifact

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("measured")
    (root / "pipelines").mkdir()
    shutil.copy(ROOT / "pipelines" / "measured.toml", root / "pipelines" / "measured.toml")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    write_record(root / "rec.csv", seed=0)
    write_record(root / "rec2.csv", seed=1)
    return root


def _pipeline(project: Path, path: str, *extra: str):
    cfg = ["--config", str(project / "pipelines" / "measured.toml")]
    args = ["pipeline", "all", *cfg, "--set", f"acquire.path={path}", *extra]
    return CliRunner().invoke(main, args)


def test_two_runs_then_a_changed_file(project: Path):
    first = _pipeline(project, "rec.csv")
    assert first.exit_code == 0, first.output
    assert "4 ran, 0 cached" in first.output
    again = _pipeline(project, "rec.csv")
    assert again.exit_code == 0 and "0 ran, 4 cached" in again.output, again.output
    data = project / "data" / "measured"
    summary = read_artifact(data / "identify" / "fit_summary.parquet").iloc[0]
    assert bool(summary["invertible"]) and summary["holdout_rms_percent_of_range"] <= 0.25
    record = read_artifact(data / "acquire" / "record.parquet")
    assert record.attrs["meta"]["rig"]["path"] == "rec.csv"  # no absolute path
    report = project / "reports" / "measured"
    assert {p.name for p in report.iterdir()} >= {"index.md", "loop.png", "error.png"}
    assert "holdout_rms_percent_of_range" in (report / "index.md").read_text()
    inv = read_artifact(data / "invert" / "inverse_model.parquet")
    assert inv.attrs["meta"]["A_hat_V_per_um"] > 0

    # the same numbers as the command line (one library behind both)
    out = project / "cli"
    acq = CliRunner().invoke(
        main,
        ["acquire", "--from", str(project / "rec.csv"), "--no-header", "--columns"]
        + ["-,t_s,y_um,u_V", "--offset-V", "0", "--limits-V", "-150,150"]
        + ["--out", str(project / "m.parquet")],
    )
    assert acq.exit_code == 0, acq.output
    res = CliRunner().invoke(
        main,
        ["identify", "--from", str(project / "m.parquet"), "--start-s", "auto"]
        + ["--holdout-s", "4", "--json", "--out", str(out)],
    )
    doc = json.loads(res.stdout)
    assert doc["holdout_rms_percent_of_range"] == summary["holdout_rms_percent_of_range"]

    # the asymmetric model: the record is cached, identify and what follows re-run
    asym = _pipeline(project, "rec.csv", "--set", 'identify.model="asym_pi"')
    assert asym.exit_code == 0 and "3 ran, 1 cached" in asym.output, asym.output
    inv = read_artifact(data / "invert" / "inverse_model.parquet")
    assert inv["u_min_V"].iloc[0] == pytest.approx(-150.0, abs=0.1)  # the fitted range

    # a different file (its hash is a dependency) re-runs every stage
    other = _pipeline(project, "rec2.csv")
    assert other.exit_code == 0 and "4 ran, 0 cached" in other.output, other.output


def test_missing_file_refused_on_one_line(project: Path):
    res = _pipeline(project, "nope.csv")
    assert res.exit_code != 0
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "nope.csv" in lines[0], res.output


#: A short thesis campaign (the lead-lag example's shortening): 1 s trials, steady state from
#: 0.5 s, two controllers on one reference, 3 s identification runs.
SHORT_CAMPAIGN = [
    "trials.duration_s=1.0",
    "metrics.steady_state_start_s=0.5",
    'trials.controllers=["feedforward", "pi"]',
    'trials.references=["yd1"]',
    "trials.extra=[]",
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
    "simulate.sec_5_4_samples=4000",
    "report.recording=false",
]


def test_a_model_rig_from_identify_runs_the_thesis_campaign(tmp_path: Path):
    """``wb identify --rig-out`` then the thesis pipeline with ``acquire.rig`` and
    ``trials.rig`` set to the twin: Table 6.1 gets its cells, and the artifacts record the
    model rig without any absolute path (issue 11, item 5)."""
    root = tmp_path / "proj"
    (root / "pipelines").mkdir(parents=True)
    shutil.copy(ROOT / "pipelines" / "thesis.toml", root / "pipelines" / "thesis.toml")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    write_record(root / "rec.csv", seed=0)
    run = CliRunner().invoke
    acq = run(
        main,
        ["acquire", "--from", str(root / "rec.csv"), "--no-header", "--columns"]
        + ["-,t_s,y_um,u_V", "--offset-V", "0", "--limits-V", "-150,150"]
        + ["--out", str(root / "m.parquet")],
    )
    assert acq.exit_code == 0, acq.output
    ident = run(
        main,
        ["identify", "--from", str(root / "m.parquet"), "--start-s", "auto", "--holdout-s"]
        + ["4", "--out", str(root / "m_pi"), "--rig-out", str(root / "twin.toml")]
        + ["--rig-dt-s", "0.0005"],
    )
    assert ident.exit_code == 0, ident.output
    sets = ["acquire.rig=twin.toml", "trials.rig=twin.toml", "learning.rig=twin.toml"]
    sets += [*SHORT_CAMPAIGN, "learning.duration_s=1.0", "learning.iterations=2"]
    sets += ['learning.references=["yd1"]', "learning.steady_state_start_s=0.5"]
    cfg = ["--config", str(root / "pipelines" / "thesis.toml")]
    res = run(main, ["pipeline", *cfg, "metrics", *[x for s in sets for x in ("--set", s)]])
    assert res.exit_code == 0, res.output
    data = root / "data" / "thesis"
    t61 = read_artifact(data / "metrics" / "table_6_1.parquet")
    cells = t61.set_index(["controller", "reference"])["measured_percent"]
    assert set(cells.index) == {("feedforward", "yd1"), ("pi", "yd1")}
    assert np.isfinite(cells.to_numpy()).all()
    status = read_artifact(data / "trials" / "trial_status.parquet")
    assert set(status["status"]) == {"ok"}
    for name in ("pi_ident_run", "arx_ident_run"):
        frame = read_artifact(data / "acquire" / f"{name}.parquet")
        meta = frame.attrs["workbench"]["meta"]
        assert meta["rig"]["kind"] == "model" and meta["rig"]["dt_s"] == 0.0005
        assert str(tmp_path) not in json.dumps(meta, default=str)
