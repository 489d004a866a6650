"""Cache stores (issue 16) on the toy pipeline: real directory stores, real ``wb`` processes,
two projects at different paths (the toy's stage code is the same file for both, as in two
clones of one commit).
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from pipeline_toy.project import ToyProject

from workbench.pipeline.cache_store import RECORD, open_store
from workbench.pipeline.store import read_metadata

CFG = ("--config", "toy.toml")
STAGES = ("make", "square", "summarize", "report")


def wb(proj: ToyProject, *args: str, timeout: float = 120):
    return proj.wb(*args, *CFG, timeout=timeout)


def lines_of(out: str) -> dict[str, str]:
    """Stage -> its status text on a run's per-stage lines."""
    res = {}
    for line in out.splitlines():
        parts = line.split()
        if (
            line.startswith("  ")
            and parts
            and parts[0] in ("make", "square", "summarize", "report")
        ):
            res[parts[0]] = " ".join(parts[1:]).split("  [")[0].rsplit(" [", 1)[0]
    return res


@pytest.fixture
def clones(tmp_path):
    """Two toy projects at unrelated paths, and a store outside both."""
    a = ToyProject(tmp_path / "one" / "a")
    b = ToyProject(tmp_path / "elsewhere" / "deeper" / "b")
    return a, b, tmp_path / "shared-store"


def built_and_pushed(a: ToyProject, store: Path, *sets: str) -> None:
    r = wb(a, "pipeline", "--executor", "serial", *sets)
    assert r.returncode == 0, r.stderr
    r = wb(a, "cache", "push", "--to", str(store), *sets)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 pushed, 0 exist, 0 not pushed" in r.stdout


def files_of(p: ToyProject) -> dict[str, bytes]:
    rep = p.root / "reports" / "toy"
    return {str(f.relative_to(rep)): f.read_bytes() for f in sorted(rep.rglob("*")) if f.is_file()}


def test_pull_reproduces_the_bytes_and_the_second_clone_runs_no_stage(clones):
    a, b, store = clones
    built_and_pushed(a, store)
    r = wb(b, "cache", "pull", "--from", str(store))
    assert r.returncode == 0, r.stdout + r.stderr
    assert all(s.startswith("fetched (never built; from") for s in lines_of(r.stdout).values())
    assert "0 ran, 0 cached, 4 fetched" in r.stdout
    # every artifact, the non-deterministic timing included, and every report file
    assert b.parquet_bytes() == a.parquet_bytes()
    assert files_of(b) == files_of(a)
    assert "0 ran, 4 cached" in wb(b, "pipeline", "--executor", "serial").stdout
    # the fetched timing names the machine that measured it, as the store's record does
    meta = read_metadata(b.artifact("square", "timing"))
    assert meta["deterministic"] is False
    assert set(meta["measured_on"]) >= {"host", "cpu", "description"}
    (rec,) = [r for r in open_store(store).records()[0] if r.stage == "square"]
    assert rec.measured_on == meta["measured_on"]
    assert rec.outputs["timing"].deterministic is False


def test_pipeline_cache_from_fetches_instead_of_running(clones):
    a, b, store = clones
    built_and_pushed(a, store)
    r = wb(b, "pipeline", "--executor", "serial", "--cache-from", str(store))
    assert r.returncode == 0, r.stderr
    assert " ran (" not in r.stdout and "4 fetched" in r.stdout
    # a parameter the store has not seen runs, and what it does not change is still fetched
    r = wb(b, "pipeline", "--executor", "serial", "--cache-from", str(store), "--set",
           "summarize.gain=3")  # fmt: skip
    st = lines_of(r.stdout)
    assert st["summarize"].startswith("ran (params changed: gain)")
    assert st["make"].startswith("cached")


def _object_of(store: Path, stage: str, artifact: str) -> Path:
    (rec,) = [r for r in open_store(store).records()[0] if r.stage == stage]
    return store / "entries" / rec.key[:2] / rec.key / "objects" / rec.outputs[artifact].sha256


def _record_of(store: Path, stage: str) -> Path:
    return _object_of(store, stage, "raw" if stage == "make" else "squared").parents[1] / RECORD


DAMAGE = {
    "flipped byte": lambda o, r: o.write_bytes(o.read_bytes()[:-20] + b"X" + o.read_bytes()[-19:]),
    "truncated": lambda o, r: o.write_bytes(o.read_bytes()[: o.stat().st_size // 2]),
    "missing object": lambda o, r: o.unlink(),
    "partial record": lambda o, r: r.write_bytes(r.read_bytes()[:100]),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_corrupted_or_truncated_entry_is_refused_in_one_line_and_the_stage_rebuilds(
    clones, damage
):
    a, b, store = clones
    built_and_pushed(a, store)
    DAMAGE[damage](_object_of(store, "make", "raw"), _record_of(store, "make"))
    r = wb(b, "pipeline", "--executor", "serial", "--cache-from", str(store))
    assert r.returncode == 0, r.stderr
    refusals = [x for x in r.stdout.splitlines() if "refused the entry of 'make'" in x]
    assert len(refusals) == 1, r.stdout
    assert refusals[0].endswith("not used")
    st = lines_of(r.stdout)
    assert st["make"].startswith("ran (never built)")
    # make rebuilt the same bytes, so everything downstream still comes from the store
    assert all(st[s].startswith("fetched") for s in ("square", "summarize", "report"))
    assert b.artifact("make", "raw").read_bytes() == a.artifact("make", "raw").read_bytes()


def test_an_entry_of_an_unknown_schema_is_skipped_in_one_line(clones):
    a, b, store = clones
    built_and_pushed(a, store)
    rec = _record_of(store, "make")
    data = json.loads(rec.read_text())
    data["schema"] = 99
    rec.write_text(json.dumps(data))
    r = wb(b, "pipeline", "--executor", "serial", "--cache-from", str(store))
    skipped = [x for x in r.stdout.splitlines() if "skipped the entry of 'make'" in x]
    assert len(skipped) == 1 and "schema version 99" in skipped[0]
    assert lines_of(r.stdout)["make"].startswith("ran (never built)")


def _kill_mid_push(a: ToyProject, store: Path, url: str, sets: tuple[str, ...]) -> bool:
    """Start `wb cache push`, SIGKILL it once an object of make is being written; True if the
    kill landed before the push finished."""
    proc = a.wb("cache", "push", "--to", url, *CFG, *sets, background=True)
    entries = store / "entries"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            partial = [p for p in entries.glob("*/*/objects/*")] if entries.is_dir() else []
            if partial:
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.001)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode == -signal.SIGKILL


@pytest.mark.parametrize("kind", ["directory", "fsspec file:// URL"])
def test_a_push_killed_with_kill_9_leaves_no_trusted_entry(clones, kind):
    a, b, store = clones
    big = ("--set", "make.n=3000000")  # a make artifact of tens of MB: the push takes a while
    assert wb(a, "pipeline", "--executor", "serial", *big).returncode == 0
    url = str(store) if kind == "directory" else f"file://{store}"
    # the toy's make entry is pushed first; retry if a push ever outran the kill
    assert any(_kill_mid_push(a, store, url, big) for _ in range(5)), (
        "the push always finished first"
    )
    assert not open_store(url).records()[0], "a killed push left a record"
    r = wb(b, "pipeline", "--executor", "serial", "--cache-from", url, *big)
    assert r.returncode == 0, r.stderr
    assert "fetched" not in r.stdout and "refused" not in r.stdout
    assert lines_of(r.stdout)["make"].startswith("ran (never built)")
    # the next push completes, and a pull of it is trusted
    r = wb(a, "cache", "push", "--to", url, *big)
    assert r.returncode == 0 and "4 pushed" in r.stdout, r.stdout + r.stderr
    if kind == "directory":  # the killed push's temporary directory, once old, is collected
        (tmp,) = list(store.glob("entries/*/.*.tmp-*"))
        os.utime(tmp, (time.time() - 7200, time.time() - 7200))
        r = wb(a, "cache", "gc", "--store", str(store), "--keep-last", "5")
        assert r.returncode == 0 and not tmp.exists()
    c = ToyProject(b.root.parent / "c")
    r = wb(c, "cache", "pull", "--from", url, *big)
    assert r.returncode == 0 and "4 fetched" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("kind", ["directory", "fsspec file:// URL"])
def test_two_concurrent_pushes_of_one_key_both_succeed_or_one_says_exists(clones, kind):
    a, b, store = clones
    big = ("--set", "make.n=1000000")
    for p in (a, b):
        assert wb(p, "pipeline", "--executor", "serial", *big).returncode == 0
    url = str(store) if kind == "directory" else f"file://{store}"
    procs = [p.wb("cache", "push", "--to", url, *CFG, *big, background=True) for p in (a, b)]
    outs = [p.communicate(timeout=120) for p in procs]
    for proc, (out, err) in zip(procs, outs, strict=True):
        assert proc.returncode == 0, out + err
        assert set(lines_of(out).values()) <= {"pushed", "exists"}, out
    for stage in ("make", "square", "summarize", "report"):
        said = [lines_of(out)[stage] for out, _ in outs]
        assert "pushed" in said, (stage, said)
    records, bad = open_store(url).records()
    assert len(records) == 4 and not bad
    c = ToyProject(b.root.parent / "c")
    r = wb(c, "cache", "pull", "--from", url, *big)
    assert r.returncode == 0 and "4 fetched" in r.stdout, r.stdout + r.stderr
    assert c.artifact("make", "raw").read_bytes() == a.artifact("make", "raw").read_bytes()


def test_switching_a_parameter_back_runs_no_stage(clones):
    a, _, _ = clones
    runs = [
        wb(a, "pipeline", "--executor", "serial", "--set", f"make.n={n}") for n in (500, 700, 500)
    ]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    assert "4 ran, 0 cached" in runs[1].stdout
    third = lines_of(runs[2].stdout)
    assert len(third) == 4 and " ran (" not in runs[2].stdout
    assert all(s.startswith(("fetched", "cached")) for s in third.values()), third
    assert third["make"] == "fetched (params changed: n; from the run cache)"


def test_a_corrupted_run_cache_entry_is_refused_removed_and_rebuilt(clones):
    a, _, _ = clones
    for n in (500, 700):
        assert wb(a, "pipeline", "--executor", "serial", "--set", f"make.n={n}").returncode == 0
    cache = a.data / ".store"
    (rec,) = [
        r
        for r in open_store(cache).records()[0]
        if r.stage == "make" and r.stage_key["params"]["n"] == 500
    ]
    # the run cache links its objects; damage a copy so the project's artifact stays intact
    victim = cache / "entries" / rec.key[:2] / rec.key / "objects" / rec.outputs["raw"].sha256
    data = victim.read_bytes()
    victim.unlink()
    victim.write_bytes(data[:-30])
    r = wb(a, "pipeline", "--executor", "serial", "--set", "make.n=500")
    assert "refused the entry of 'make' (removed)" in r.stdout
    assert lines_of(r.stdout)["make"].startswith("ran (params changed: n)")
    r = wb(a, "pipeline", "--executor", "serial", "--set", "make.n=700")
    r = wb(a, "pipeline", "--executor", "serial", "--set", "make.n=500")
    assert lines_of(r.stdout)["make"].startswith("fetched"), r.stdout


def test_gc_keeps_the_entries_a_kept_entry_was_built_from(clones):
    a, b, store = clones
    for sets in (("make.n=500", "summarize.gain=1"), ("make.n=700", "summarize.gain=1"),
                 ("make.n=500", "summarize.gain=5")):  # fmt: skip
        args = [x for s in sets for x in ("--set", s)]
        assert wb(a, "pipeline", "--executor", "serial", *args).returncode == 0
        time.sleep(0.05)  # distinct push times
    cache = a.data / ".store"
    assert len(open_store(cache).records()[0]) == 2 + 2 + 3 + 3
    r = wb(a, "cache", "gc", "--keep-last", "1")
    assert r.returncode == 0, r.stderr
    kept = open_store(cache).records()[0]
    by_stage = {}
    for rec in kept:
        by_stage.setdefault(rec.stage, []).append(rec)
    # the newest summarize (n = 500, gain = 5) keeps make and square of n = 500, though the
    # newest make and square are those of n = 700
    assert {r.stage_key["params"]["n"] for r in by_stage["make"]} == {500, 700}
    assert len(by_stage["square"]) == 2 and len(by_stage["summarize"]) == 1
    assert "removed" in r.stdout
    # every kept chain still builds a fresh clone with no stage run
    for sets in (("make.n=500", "summarize.gain=5"),):
        args = [x for s in sets for x in ("--set", s)]
        r = wb(b, "cache", "pull", "--from", str(cache), *args)
        assert r.returncode == 0 and "4 fetched" in r.stdout, r.stdout + r.stderr
    r = wb(a, "cache", "gc", "--older-than", "1h", "--dry-run")
    assert "would remove 0 entr" in r.stdout
    r = wb(a, "cache", "gc", "--older-than", "0s")
    assert r.returncode == 0 and not open_store(cache).records()[0]
    r = wb(a, "cache", "gc", "--older-than", "soon")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--older-than" in r.stderr


def test_pull_of_a_store_without_the_stages_says_so_and_fails(clones):
    a, b, store = clones
    built_and_pushed(a, store)
    r = wb(b, "cache", "pull", "--from", str(store), "--set", "square.chunks=3")
    assert r.returncode == 1
    st = lines_of(r.stdout)
    assert st["make"].startswith("fetched") and st["square"].startswith("not in any store")
    assert st["summarize"] == "skipped (needs squared)"
    assert " ran (" not in r.stdout and "error: 3 stage(s) not in" in r.stderr


def test_gc_collects_an_fsspec_push_that_left_objects_without_a_record(tmp_path):
    """A killed fsspec push writes objects and no record: untrusted, and once older than the
    leftover age, ``wb cache gc`` removes it; a young one (a push in progress) is kept."""
    pytest.importorskip("fsspec")
    store = open_store(f"file://{tmp_path / 'store'}")
    old, young = "a" * 64, "b" * 64
    for key in (old, young):
        obj = tmp_path / "store" / "entries" / key[:2] / key / "objects" / ("c" * 64)
        obj.parent.mkdir(parents=True)
        obj.write_bytes(b"partial")
    stale = tmp_path / "store" / "entries" / old[:2] / old / "objects" / ("c" * 64)
    os.utime(stale, (time.time() - 7200, time.time() - 7200))
    assert store.backend.keys() == []  # neither is an entry anyone trusts
    assert store.backend.remove_leftovers() == 1
    assert not (tmp_path / "store" / "entries" / old[:2] / old).exists()
    assert (tmp_path / "store" / "entries" / young[:2] / young).exists()
