"""Issue 16 on the thesis pipeline: two copies of this working tree at different paths, each
running ``wb`` on its own sources, share a short build through a directory store.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_pipeline_thesis import SHORT

from workbench.pipeline.cache_store import open_store
from workbench.pipeline.store import read_metadata

ROOT = Path(__file__).resolve().parents[1]
SETS = [x for s in SHORT for x in ("--set", s)]


def clone(dest: Path) -> Path:
    """The working tree's tracked and new files (what a clone of it holds), copied to ``dest``."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    for f in filter(None, out.split(b"\0")):
        src = ROOT / os.fsdecode(f)
        if src.is_file() and not os.fsdecode(f).startswith(("data/", "reports/")):
            (dest / os.fsdecode(f)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / os.fsdecode(f))
    return dest


def wb(where: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(where), "MPLBACKEND": "Agg"}
    env.pop("WB_CACHE_STORE", None)
    cmd = [sys.executable, "-c", "from workbench.cli import main; main()", *args]
    return subprocess.run(cmd, cwd=where, env=env, capture_output=True, text=True, timeout=900)


def tree_bytes(root: Path, sub: str) -> dict[str, bytes]:
    top = root / sub
    return {str(p.relative_to(top)): p.read_bytes() for p in sorted(top.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def two_clones(tmp_path_factory):
    base = tmp_path_factory.mktemp("clones")
    a = clone(base / "first" / "piezo-workbench")
    b = clone(base / "second" / "somewhere" / "else" / "piezo-workbench")
    store = base / "store"
    r = wb(a, "pipeline", "all", "--jobs", "2", *SETS)
    assert r.returncode == 0, r.stdout + r.stderr
    r = wb(a, "cache", "push", "--to", str(store), *SETS)
    assert r.returncode == 0 and "9 pushed" in r.stdout, r.stdout + r.stderr
    return a, b, store


def test_the_second_clone_fetches_every_stage_byte_identical_and_runs_none(two_clones):
    a, b, store = two_clones
    r = wb(b, "pipeline", "all", "--jobs", "2", "--cache-from", str(store), *SETS)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 ran, 0 cached, 9 fetched" in r.stdout, r.stdout
    assert " ran (" not in r.stdout
    data_a = tree_bytes(a, "data/thesis")
    data_b = tree_bytes(b, "data/thesis")
    # the artifacts (<stage>/<name>.parquet); a stage's own cache (trials/cases/, seeds/rows/,
    # report/figures/) is local to the machine and not fetched
    parquet = [k for k in data_a if k.endswith(".parquet") and k.count("/") == 1]
    assert len(parquet) >= 20
    for k in parquet:
        assert data_b[k] == data_a[k], k
    assert tree_bytes(b, "reports/thesis") == tree_bytes(a, "reports/thesis")
    # the fetched timings keep the label of the machine that measured them, and the report
    # says where they were measured
    label = read_metadata(b / "data/thesis/trials/compute_times.parquet")["measured_on"]
    assert label == read_metadata(a / "data/thesis/trials/compute_times.parquet")["measured_on"]
    table = (b / "reports/thesis/tables/compute_time.md").read_text()
    assert f"Measured on {label['description']}." in table and label["host"] in table
    (rec,) = [r for r in open_store(store).records()[0] if r.stage == "trials"]
    assert rec.measured_on == label and rec.outputs["compute_times"].deterministic is False
    r = wb(b, "status", "--check", *SETS)
    assert r.returncode == 0, r.stdout


def test_a_cold_build_of_the_second_clone_is_byte_identical_too(two_clones, tmp_path):
    # the premise of sharing: the stage keys, and the deterministic artifacts, do not depend
    # on where the checkout is
    a, _, _ = two_clones
    c = clone(tmp_path / "third" / "piezo-workbench")
    r = wb(c, "pipeline", "simulate", "identify", "--jobs", "2", *SETS)
    assert r.returncode == 0, r.stdout + r.stderr
    for stage in ("acquire", "identify", "simulate"):
        for p in sorted((c / "data/thesis" / stage).glob("*.parquet")):
            assert p.read_bytes() == (a / "data/thesis" / stage / p.name).read_bytes(), p
