"""The measured-data pipeline (pipelines/measured.toml) on a generated record.

Runs the real ``wb`` CLI in a scratch project (a copy of the pipeline declaration), so the
repository's data/ and reports/ are never touched.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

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
        ["identify", "--from", str(project / "m.parquet"), "--start-s", "2"]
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
