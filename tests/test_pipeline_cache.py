"""Engine caching on the toy pipeline: hits, and misses on code, params, inputs, outputs, files."""

from __future__ import annotations

import json
import uuid

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline import read_artifact


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "proj")


def statuses(res):
    return {s.name: (s.status, s.reasons) for s in res.stages}


def test_second_run_is_all_cached_and_outputs_untouched(proj):
    res, text = proj.run()
    assert res.ran == ["make", "square", "summarize", "report"]
    assert all(s.reasons == ["never built"] for s in res.stages)
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in proj.data.rglob("*.parquet")}
    res2, text2 = proj.run()
    assert res2.ran == [] and res2.cached == ["make", "square", "summarize", "report"]
    assert "make" in text2 and "cached" in text2 and "0 ran, 4 cached" in text2
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in proj.data.rglob("*.parquet")}
    assert before == after
    assert all(s.fresh for s in proj.status().values())


def test_param_change_reruns_stage_and_downstream_only(proj):
    proj.run()
    res, text = proj.run(overrides=["summarize.gain=2"])
    st = statuses(res)
    assert st["make"][0] == "cached" and st["square"][0] == "cached"
    assert st["summarize"] == ("ran", ["params changed: gain"])
    assert st["report"] == ("ran", ["input changed: summary"])
    assert "ran (params changed: gain)" in text
    # nested parameter and seed changes are named too
    res = proj.run(overrides=["summarize.gain=2", "summarize.nested.level=4", "summarize.seed=3"])[
        0
    ]
    assert statuses(res)["summarize"] == ("ran", ["params changed: nested.level, seed"])
    # going back to the declared value changes the manifest's one slot again, and the run
    # cache, which kept that build, supplies it
    res = proj.run()[0]
    assert statuses(res)["summarize"] == (
        "fetched",
        ["params changed: gain, nested.level, seed", "from the run cache"],
    )
    assert proj.run(run_cache=False, force=["summarize"])[0].ran == ["summarize"]


def test_seed_change_reruns(proj):
    proj.run()
    res = proj.run(overrides=["pipeline.seed=8"])[0]
    st = statuses(res)
    assert st["make"] == ("ran", ["params changed: seed"])
    # square has its own seed (11) so only its input changed
    assert st["square"] == ("ran", ["input changed: raw"])


def test_code_change_of_stage_module_and_declared_module(proj, tmp_path, monkeypatch):
    mod = f"toystage_{uuid.uuid4().hex[:8]}"
    extra = f"toyextra_{uuid.uuid4().hex[:8]}"
    src = tmp_path / "mods"
    src.mkdir()
    (src / f"{mod}.py").write_text(
        "from pipeline_toy.toy import summarize as _s\n"
        "def summarize(inputs, params, ctx):\n    return _s(inputs, params, ctx)\n"
    )
    (src / f"{extra}.py").write_text("FACTOR = 1\n")
    monkeypatch.syspath_prepend(str(src))
    proj.raw["stages"]["summarize"]["fn"] = f"{mod}:summarize"
    proj.raw["stages"]["summarize"]["code"] = [extra]
    proj.save()
    assert proj.run()[0].ran == ["make", "square", "summarize", "report"]
    assert proj.run()[0].ran == []
    (src / f"{extra}.py").write_text("FACTOR = 2\n")
    res = proj.run()[0]
    assert statuses(res)["summarize"] == ("ran", [f"code changed: {extra}"])
    # the summary's metadata records the code hash, so its bytes and its reader change too
    assert statuses(res)["report"] == ("ran", ["input changed: summary"])
    assert read_artifact(proj.artifact("summarize", "summary")).attrs["workbench"]["code"][extra]
    with open(src / f"{mod}.py", "a") as f:
        f.write("# edited\n")
    res = proj.run()[0]
    assert statuses(res)["summarize"] == ("ran", [f"code changed: {mod}"])
    assert proj.status()["summarize"].fresh


def test_input_change_and_early_cutoff(proj):
    proj.run()
    # forcing make reproduces identical bytes -> downstream stays cached
    res = proj.run(force=["make"])[0]
    assert statuses(res)["make"] == ("ran", ["forced"])
    assert res.ran == ["make"]
    # a real upstream change propagates as "input changed"
    res = proj.run(overrides=["make.n=500"])[0]
    assert statuses(res)["square"] == ("ran", ["input changed: raw"])
    assert len(read_artifact(proj.artifact("square", "squared"))) == 500


def test_dependency_file_change(proj):
    (proj.root / "rig.toml").write_text("gain = 1\n")
    proj.raw["stages"]["make"]["deps"] = ["rig.toml"]
    proj.save()
    proj.run()
    assert proj.run()[0].ran == []
    (proj.root / "rig.toml").write_text("gain = 2\n")
    assert proj.status()["make"].reasons == ["dependency changed: rig.toml"]
    res = proj.run()[0]
    assert statuses(res)["make"] == ("ran", ["dependency changed: rig.toml"])


def test_corrupted_and_deleted_artifacts_are_rebuilt(proj):
    proj.run()
    path = proj.artifact("square", "squared")
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])  # truncated
    st = proj.status()
    assert not st["square"].fresh and st["square"].reasons == [
        "output modified or corrupted: squared"
    ]
    res = proj.run()[0]
    assert statuses(res)["square"] == ("ran", ["output modified or corrupted: squared"])
    assert path.read_bytes() == good
    assert res.ran == ["square"]  # rebuilt bytes equal the recorded ones -> readers cached
    # a hand edit that keeps the file valid Parquet is caught too
    df = read_artifact(path)
    df.loc[0, "y2_um2"] = 1e9
    df.to_parquet(path)
    assert statuses(proj.run()[0])["square"][0] == "ran"
    assert path.read_bytes() == good
    proj.artifact("make", "raw").unlink()
    res = proj.run()[0]
    assert statuses(res)["make"] == ("ran", ["output missing: raw"])


def test_the_stored_file_hashes_see_an_edit_that_keeps_size_and_mtime(proj):
    """A cached run takes each unchanged file's hash from ``.file-hashes.json`` (keyed by its
    stat); an edit of the same size with the modification time set back is still seen (the
    ctime moves), and the stage is rebuilt."""
    import os

    proj.run()
    assert (proj.data / ".file-hashes.json").is_file()
    assert proj.run()[0].ran == []
    path = proj.artifact("summarize", "summary")
    good = path.read_bytes()
    st = path.stat()
    bad = bytearray(good)
    bad[len(bad) // 2] ^= 0xFF  # same size
    path.write_bytes(bytes(bad))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_mtime_ns == st.st_mtime_ns and path.stat().st_size == st.st_size
    res = proj.run()[0]
    assert statuses(res)["summarize"] == ("ran", ["output modified or corrupted: summary"])
    assert path.read_bytes() == good


def test_tracked_files_missing_or_edited_make_stage_stale(proj):
    proj.run()
    md = proj.root / "reports" / "toy" / "summary.md"
    csv = proj.root / "reports" / "toy" / "data" / "summary.csv"
    assert md.is_file() and csv.is_file()
    manifest = json.loads((proj.data / "wb.lock.json").read_text())
    assert set(manifest["stages"]["report"]["files"]) == {
        "reports/toy/summary.md",
        "reports/toy/data/summary.csv",
    }
    original = md.read_text()
    md.write_text("edited by hand\n")
    res = proj.run()[0]
    assert statuses(res)["report"] == ("ran", ["file modified: reports/toy/summary.md"])
    assert md.read_text() == original
    csv.unlink()
    res = proj.run()[0]
    assert statuses(res)["report"] == ("ran", ["file missing: reports/toy/data/summary.csv"])
    assert csv.is_file()
    csv.unlink()
    md.unlink()  # two at once: one reason, the first file and how many more
    res = proj.run()[0]
    assert statuses(res)["report"] == (
        "ran",
        ["file missing: reports/toy/data/summary.csv and 1 more"],
    )


def test_nondeterministic_output_is_cached_and_flagged(proj):
    proj.run()
    manifest = json.loads((proj.data / "wb.lock.json").read_text())
    outs = manifest["stages"]["square"]["outputs"]
    assert outs["timing"]["deterministic"] is False and outs["squared"]["deterministic"] is True
    assert proj.run()[0].ran == []  # caching still works for it
    meta = read_artifact(proj.artifact("square", "timing")).attrs["workbench"]
    assert meta["deterministic"] is False


def test_targets_build_only_what_is_needed(proj):
    res = proj.run(targets=["square"])[0]
    assert [s.name for s in res.stages] == ["make", "square"]
    assert not proj.artifact("summarize", "summary").exists()
    res = proj.run(targets=["summarize"])[0]
    assert statuses(res) == {
        "make": ("cached", []),
        "square": ("cached", []),
        "summarize": ("ran", ["never built"]),
    }


def test_report_only_uses_cached_inputs_and_refuses_missing(proj):
    from workbench.pipeline import MissingInputError

    with pytest.raises(MissingInputError, match="summary.*has not been built"):
        proj.run(targets=["report"], only=True)
    proj.run()
    res, text = proj.run(targets=["report"], only=True, overrides=["summarize.gain=3"])
    assert [s.name for s in res.stages] == ["report"]
    assert "upstream stage 'summarize' is stale (params changed: gain)" in text
    proj.artifact("summarize", "summary").write_bytes(b"garbage")
    with pytest.raises(MissingInputError, match="modified or corrupted"):
        proj.run(targets=["report"], only=True)
