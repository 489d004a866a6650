"""The report's provenance (issue 14, item 2): gathered from a real git checkout and the
artifacts' metadata, written to run.json and read back, shown at the top of the index and
stored in a real rerun recording's properties."""

from __future__ import annotations

import json
import re
import subprocess
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from workbench.report.index import write_index
from workbench.report.provenance import (
    RunRecord,
    gather_run_record,
    git_state,
    read_run_record,
    write_run_record,
)
from workbench.trace import build_recording, read_recording_properties

RIG_SHA = "ab" * 32


def _git(repo: Path, *args: str) -> str:
    cfg = ["-c", "user.email=t@example.invalid", "-c", "user.name=t", "-c", "commit.gpgsign=false"]
    done = subprocess.run(
        ["git", "-C", str(repo), *cfg, *args], capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    r = tmp_path / "checkout"
    r.mkdir()
    _git(r, "init", "-q")
    (r / "code.py").write_text("x = 1\n")
    _git(r, "add", "code.py")
    _git(r, "commit", "-q", "-m", "one")
    return r


def _artifact(stage: str, seed: int, rig: str | None = None) -> pd.DataFrame:
    df = pd.DataFrame({"t_s": [0.0]})
    wb = {"stage": stage, "seed": seed, "params": {}, "deps": {}}
    if rig is not None:
        wb["params"]["rig"] = rig
        wb["deps"][rig] = RIG_SHA
    df.attrs = {"units": {}, "meta": {}, "workbench": wb}
    return df


def test_git_state_names_the_commit_and_whether_the_tree_is_dirty(repo: Path, tmp_path: Path):
    head = _git(repo, "rev-parse", "HEAD")
    assert git_state(repo) == (head, False)
    (repo / "code.py").write_text("x = 2\n")
    assert git_state(repo) == (head, True)
    _git(repo, "commit", "-q", "-am", "two")
    (repo / "new.py").write_text("")  # an untracked file makes it dirty too
    assert git_state(repo) == (_git(repo, "rev-parse", "HEAD"), True)
    elsewhere = tmp_path / "not-a-checkout"
    elsewhere.mkdir()
    assert git_state(elsewhere) == (None, None)
    untracked = repo / "venv" / "site-packages"  # inside the checkout but tracked by nobody
    untracked.mkdir(parents=True)
    assert git_state(untracked) == (None, None)


def test_the_record_gathers_rig_seeds_overrides_and_the_date(repo: Path):
    artifacts = {
        "pi_ident_run": _artifact("acquire", 0, "hw/pft1110-sim.toml"),
        "trial_status": _artifact("trials", 3, "hw/pft1110-sim.toml"),
        "table_6_1": _artifact("metrics", 0),
    }
    when = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
    rec = gather_run_record(
        run="thesis",
        artifacts=artifacts,
        overrides={"trials.seed": 3},
        executor="serial",
        code_dir=repo,
        now=when,
    )
    from workbench import __version__

    assert rec.package_version == __version__
    assert rec.git_commit == _git(repo, "rev-parse", "HEAD") and rec.git_dirty is False
    assert rec.date_utc == "2026-01-02T03:04:05+00:00"
    assert rec.rig_files == {"hw/pft1110-sim.toml": RIG_SHA}
    assert rec.seeds == {"acquire": 0, "trials": 3, "metrics": 0}
    assert rec.seeds_text() == "acquire 0, trials 3, metrics 0"
    rows = dict(rec.rows())
    assert rows["--set overrides"] == "trials.seed=3"
    assert rows["rig file"] == f"hw/pft1110-sim.toml (sha256 {RIG_SHA})"
    assert rows["executor"] == "serial"


def _record(**kw) -> RunRecord:
    base = dict(
        run="thesis",
        package_version="0.1.0",
        git_commit="0123456789abcdef0123456789abcdef01234567",
        git_dirty=True,
        date_utc="2026-01-02T03:04:05+00:00",
        rig_files={"hw/pft1110-sim.toml": RIG_SHA},
        overrides={"trials.duration_s": 2.0, "trials.references": ["yd1"]},
        executor="local process pool (2 workers)",
        seeds={"acquire": 0, "trials": 0},
    )
    return RunRecord(**(base | kw))


def test_run_json_round_trips_and_bad_files_are_one_clear_error(tmp_path: Path):
    rec = _record()
    path = write_run_record(tmp_path / "run" / "run.json", rec)
    d = json.loads(path.read_text(encoding="utf-8"))
    assert d["schema"] == 1 and list(d)[1:] == list(RunRecord.__dataclass_fields__)
    assert read_run_record(path) == rec
    assert read_run_record(path.parent) == rec  # a report directory works too
    with pytest.raises(ValueError, match="run record: no "):
        read_run_record(tmp_path / "nowhere")
    path.write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        read_run_record(path)
    path.write_text(json.dumps(d | {"schema": 2}))
    with pytest.raises(ValueError, match="not a schema 1 run record"):
        read_run_record(path)
    path.write_text(json.dumps({k: v for k, v in d.items() if k != "seeds"}))
    with pytest.raises(ValueError, match=r"lacks \['seeds'\]"):
        read_run_record(path)


def test_the_provenance_block_opens_the_index(tmp_path: Path):
    rec = _record()
    md, ht = write_index(tmp_path / "run", provenance=rec)
    text = md.read_text(encoding="utf-8")
    assert f"| git commit | {rec.git_commit} (dirty: uncommitted changes) |" in text
    assert '| --set overrides | trials.duration_s=2.0; trials.references=["yd1"] |' in text
    assert "| seed | 0 (every stage) |" in text
    page = ht.read_text(encoding="utf-8")
    # Provenance, then the contents, then the first (collapsed) section.
    order = [page.index(x) for x in ('id="provenance"', '<nav class="toc">', "<details id=")]
    assert order == sorted(order)
    assert not re.search(r"<details[^>]* open", page)


def test_the_recording_carries_the_provenance_as_properties(tmp_path: Path):
    rec = _record()
    t = np.arange(50) * 0.0005
    trace = pd.DataFrame(
        {"t_s": t, "yd_um": np.sin(t), "y_um": np.sin(t), "e_um": 0.0 * t, "u_V": np.cos(t)}
    )
    path = build_recording(
        tmp_path / "r.rrd",
        {("pi", "yd1"): trace},
        {},
        recording_name="thesis",
        properties=rec.properties(),
    )
    props = read_recording_properties(path)
    assert props["name"] == "thesis"
    assert props["git_commit"] == rec.git_commit and props["git_dirty"] is True
    assert props["date_utc"] == rec.date_utc
    assert json.loads(props["overrides"]) == rec.overrides
    assert json.loads(props["rig_files"]) == rec.rig_files
    assert props["executor"] == rec.executor
