"""Cross-stage checks: the thesis pipeline refuses a trial too short for Table 6.1's window."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from pipeline_toy.project import ToyProject, run_wb

from workbench.stages.checks import duration_exceeds_steady_state

ROOT = Path(__file__).resolve().parents[1]


def test_duration_must_exceed_the_steady_state_start():
    duration_exceeds_steady_state(
        {"trials": {"duration_s": 10.0}, "metrics": {"steady_state_start_s": 5.0}}
    )
    for duration in (5.0, 2.0):
        with pytest.raises(ValueError, match=r"^trials\.duration_s: .* leaves no steady state"):
            duration_exceeds_steady_state(
                {"trials": {"duration_s": duration}, "metrics": {"steady_state_start_s": 5.0}}
            )
    with pytest.raises(ValueError, match="needs trials.duration_s"):
        duration_exceeds_steady_state({"trials": {}})


@pytest.fixture
def thesis_project(tmp_path) -> Path:
    """A scratch copy of the thesis declaration and rig files (nothing of the repo's data)."""
    root = tmp_path / "thesis"
    (root / "pipelines").mkdir(parents=True)
    (root / "hw").mkdir()
    shutil.copy(ROOT / "pipelines" / "thesis.toml", root / "pipelines" / "thesis.toml")
    for rig in ROOT.glob("hw/*.toml"):
        shutil.copy(rig, root / "hw" / rig.name)
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    return root


@pytest.mark.parametrize("command", ["pipeline", "report"])
def test_thesis_refuses_a_trial_shorter_than_the_window_before_anything_runs(
    thesis_project, command
):
    r = run_wb(thesis_project, command, "--set", "trials.duration_s=5", timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.strip().splitlines() == [
        "error: trials.duration_s: 5 s leaves no steady state to measure: Table 6.1's window"
        " starts at metrics.steady_state_start_s = 5 s; set trials.duration_s above it or"
        " lower metrics.steady_state_start_s"
        " (check workbench.stages.checks:duration_exceeds_steady_state)"
    ]
    assert r.stdout == ""  # no stage line: nothing ran
    assert not (thesis_project / "data").exists()


def test_a_sweep_checks_every_variant_before_running_any(tmp_path):
    proj = ToyProject(tmp_path / "p")
    proj.raw["pipeline"]["checks"] = [{"fn": "pipeline_toy.toy:enough_samples_per_chunk"}]
    proj.save()
    r = proj.wb("sweep", "--config", "toy.toml", "--executor", "serial", "--grid", "make.n=100,4")
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("error: make.n: 4 samples")
    assert not proj.data.exists()
    r = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert r.returncode == 0 and "4 ran" in r.stdout
