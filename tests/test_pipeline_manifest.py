"""The manifest is a validated record: the engine deletes and trusts only its own files."""

from __future__ import annotations

import json

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline import ManifestEntry, ManifestError


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "p")


def manifest(proj) -> dict:
    return json.loads((proj.data / "wb.lock.json").read_text())


def write_manifest(proj, data) -> None:
    (proj.data / "wb.lock.json").write_text(json.dumps(data))


def one_line(text: str, needle: str) -> None:
    hits = [line for line in text.splitlines() if needle in line]
    assert len(hits) == 1, text
    assert "Traceback" not in text


def test_entry_round_trips_and_names_a_bad_field(proj):
    proj.run()
    raw = manifest(proj)["stages"]["make"]
    entry = ManifestEntry.from_dict(raw, "stages.make")
    assert entry.to_dict() == raw
    assert entry.outputs["raw"].path == "data/toy/make/raw.parquet"
    with pytest.raises(ManifestError, match=r"stages\.make\.outputs\.raw\.rows: expected an int"):
        ManifestEntry.from_dict(
            {**raw, "outputs": {"raw": {**raw["outputs"]["raw"], "rows": "many"}}}, "stages.make"
        )
    with pytest.raises(ManifestError, match=r"stages\.make: missing field\(s\) \['code'\]"):
        ManifestEntry.from_dict({k: v for k, v in raw.items() if k != "code"}, "stages.make")


@pytest.mark.parametrize("absolute", [False, True])
def test_entry_pointing_outside_the_project_is_refused(proj, tmp_path, absolute):
    proj.run()
    victim = tmp_path / "victim.txt"  # outside the project root (proj.root = tmp_path / "p")
    victim.write_text("precious")
    data = manifest(proj)
    bad = str(victim) if absolute else "../victim.txt"
    data["stages"]["make"]["outputs"]["raw"]["path"] = bad
    data["stages"]["report"]["files"][bad] = "0" * 64
    write_manifest(proj, data)

    r = proj.wb("status", "--config", "toy.toml")
    assert r.returncode == 0
    one_line(r.stdout, "refused stages.make.outputs.raw")
    assert "make       stale (manifest entry refused)" in r.stdout

    r = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert r.returncode == 0, r.stderr
    one_line(r.stdout, f"refused stages.make.outputs.raw: path {bad!r} is not the store's")
    one_line(r.stdout, f"refused stages.report.files: {bad!r} is outside the stage's files_dir")
    # the stage's own paths are refilled from the run cache, which kept the earlier build
    assert "make       fetched (manifest entry refused; from the run cache)" in r.stdout
    assert victim.read_text() == "precious"
    assert proj.run()[0].ran == []  # the rewritten manifest is trusted again

    data = manifest(proj)
    data["stages"]["make"]["outputs"]["raw"]["path"] = bad
    write_manifest(proj, data)
    for args in (["clean", "make"], ["clean", "--all"]):
        r = proj.wb(*args, "--config", "toy.toml")
        assert r.returncode == 0, r.stderr
        assert victim.read_text() == "precious"


def test_clean_leaves_a_users_files_in_stage_directories(proj):
    proj.run()
    notes = proj.data / "make" / "notes.md"
    notes.write_text("mine")
    mine = proj.root / "reports" / "toy" / "mine.txt"
    mine.write_text("mine too")
    r = proj.wb("clean", "make", "--config", "toy.toml")
    assert r.returncode == 0, r.stderr
    assert not proj.artifact("make", "raw").exists() and notes.read_text() == "mine"
    assert proj.artifact("square", "squared").exists()
    r = proj.wb("clean", "--config", "toy.toml")
    assert r.returncode == 0, r.stderr
    assert not list(proj.data.rglob("*.parquet"))
    assert not (proj.root / "reports" / "toy" / "summary.md").exists()
    assert not (proj.root / "reports" / "toy" / "data").exists()  # emptied, so removed
    assert notes.read_text() == "mine" and mine.read_text() == "mine too"
    assert not (proj.data / "square").exists()  # emptied stage directories go


def test_data_dir_dot_and_a_stage_named_docs(tmp_path):
    """Issue 11's case: `wb clean` with data_dir = "." used to delete docs/important.md."""
    proj = ToyProject(tmp_path / "p")
    proj.raw["pipeline"]["data_dir"] = "."
    stages = proj.raw["stages"]
    proj.raw["stages"] = {"docs": stages.pop("make"), **stages}
    proj.save()
    important = proj.root / "docs" / "important.md"
    important.parent.mkdir()
    important.write_text("keep me")
    proj.run()
    assert (proj.root / "docs" / "raw.parquet").is_file()
    for args in (["clean", "docs"], ["clean", "--all"]):
        r = proj.wb(*args, "--config", "toy.toml")
        assert r.returncode == 0, r.stderr
        assert important.read_text() == "keep me"
    assert not (proj.root / "docs" / "raw.parquet").exists()
    assert (proj.root / "toy.toml").is_file()


@pytest.mark.parametrize(
    "content",
    [
        "[]",
        '"a string"',
        '{"format": 1, "stages": []}',
        '{"format": 99, "stages": {}}',
        '{"format": 1, "stages": {"make": 5}}',
        '{"format": 1, "stages": {"make": {"fn": 1}}}',
        "{truncated",
    ],
)
def test_wrong_shaped_manifest_is_one_line_in_every_command(proj, content):
    assert proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial").returncode == 0
    notes = proj.data / "make" / "notes.md"
    notes.write_text("mine")
    (proj.data / "wb.lock.json").write_text(content)

    r = proj.wb("status", "--config", "toy.toml")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    one_line(r.stdout, "note: manifest")
    r = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    one_line(r.stdout, "note: manifest")
    assert "4 cached" not in r.stdout  # nothing trusted: make at least rebuilt
    (proj.data / "wb.lock.json").write_text(content)
    r = proj.wb("clean", "--all", "--config", "toy.toml")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert not list(proj.data.rglob("*.parquet"))  # the store's own artifact paths
    assert not (proj.data / "wb.lock.json").exists()
    assert notes.read_text() == "mine"


def test_clean_all_removes_sweeps_through_their_manifests(proj):
    r = proj.wb("sweep", "--config", "toy.toml", "--executor", "serial", "--grid", "make.n=50,60")
    assert r.returncode == 0, r.stderr
    sweeps = proj.data / "sweeps"
    assert len(list(sweeps.glob("*/wb.lock.json"))) == 2 and list(sweeps.glob("sweep-*/*.parquet"))
    mine = sweeps / "my-notes.txt"
    mine.write_text("mine")
    r = proj.wb("clean", "--all", "--config", "toy.toml")
    assert r.returncode == 0, r.stderr
    assert [p.name for p in sweeps.iterdir()] == ["my-notes.txt"]
    mine.unlink()
    proj.wb("sweep", "--config", "toy.toml", "--executor", "serial", "--grid", "make.n=50")
    assert proj.wb("clean", "--all", "--config", "toy.toml").returncode == 0
    assert not sweeps.exists()  # emptied, so removed
