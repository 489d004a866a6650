"""Artifact store: atomic writes, metadata, byte-identical Parquet across cold runs."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from pipeline_toy.project import TOY_RIG, ToyProject

from workbench.pipeline import StageError, read_artifact, read_metadata
from workbench.pipeline.store import atomic_write, frame_to_table, write_frame


class Boom(RuntimeError):
    pass


def test_crash_inside_atomic_write_keeps_previous_file_and_no_temp(tmp_path):
    path = tmp_path / "a" / "x.parquet"
    df = pd.DataFrame({"t_s": [0.0, 1.0]})
    write_frame(path, df, {"stage": "s"})
    good = path.read_bytes()

    def half_then_crash(f):
        f.write(good[:10])
        raise Boom("disk on fire")

    with pytest.raises(Boom):
        atomic_write(path, half_then_crash)
    assert path.read_bytes() == good
    assert sorted(p.name for p in path.parent.iterdir()) == ["x.parquet"]


def test_failed_output_conversion_writes_nothing_and_keeps_manifest(tmp_path, monkeypatch):
    proj = ToyProject(tmp_path / "p")
    proj.run()
    before = proj.parquet_bytes()
    manifest = (proj.data / "wb.lock.json").read_bytes()
    # a stage whose second output cannot be converted: the first must not be written either
    mod = tmp_path / "mods"
    mod.mkdir()
    (mod / "badout_mod.py").write_text(
        "import pandas as pd\n"
        "def square(inputs, params, ctx):\n"
        "    return {'squared': pd.DataFrame({'k': [1]}),\n"
        "            'timing': pd.DataFrame({'x': [object()]})}\n"
    )
    monkeypatch.syspath_prepend(str(mod))
    proj.raw["stages"]["square"]["fn"] = "badout_mod:square"
    proj.save()
    with pytest.raises(StageError, match="stage 'square' failed.*output 'timing'"):
        proj.run()
    assert proj.parquet_bytes() == before
    assert (proj.data / "wb.lock.json").read_bytes() == manifest
    assert not list(proj.data.rglob(".*.tmp-*"))


def test_leftover_temp_files_are_ignored_and_removed(tmp_path):
    proj = ToyProject(tmp_path / "p")
    proj.run()
    junk = proj.data / "make" / ".raw.parquet.tmp-abc123"
    junk.write_bytes(b"half a parquet file")
    (proj.data / ".staging" / "report-x").mkdir(parents=True)
    res = proj.run()[0]
    assert res.ran == []
    assert not junk.exists() and not (proj.data / ".staging").exists()


def test_metadata_records_provenance_and_units(tmp_path):
    proj = ToyProject(tmp_path / "p")
    proj.run()
    path = proj.artifact("make", "raw")
    meta = read_metadata(path)
    assert meta["stage"] == "make" and meta["artifact"] == "raw" and meta["pipeline"] == "toy"
    assert meta["params"]["n"] == 2000 and meta["seed"] == 7
    assert meta["units"] == {"t_s": "s", "y_um": "um"}
    assert meta["meta"] == {"generator": "standard_normal", "rig": "toy-rig.toml", "rig_lines": 2}
    assert meta["deps"] == {"toy-rig.toml": hashlib.sha256(TOY_RIG.encode()).hexdigest()}
    # the import closure of the stage module (the engine itself is not part of it)
    assert set(meta["code"]) == {"pipeline_toy", "pipeline_toy.toy", "workbench"}
    toy_src = Path(__file__).parent / "pipeline_toy" / "toy.py"
    assert meta["code"]["pipeline_toy.toy"] == hashlib.sha256(toy_src.read_bytes()).hexdigest()
    assert meta["package_version"]
    down = read_metadata(proj.artifact("summarize", "summary"))
    manifest = json.loads((proj.data / "wb.lock.json").read_text())
    assert down["inputs"] == {
        "squared": manifest["stages"]["square"]["outputs"]["squared"]["sha256"]
    }
    schema_keys = list(pq.read_schema(path).metadata)
    assert schema_keys == sorted(schema_keys)
    df = read_artifact(path)
    assert df.attrs["units"]["y_um"] == "um" and list(df.columns) == ["k", "t_s", "y_um"]
    assert isinstance(df.index, pd.RangeIndex)


def test_meaningful_index_is_kept_and_default_index_dropped():
    df = pd.DataFrame({"y_um": [1.0, 2.0]}, index=pd.Index(["a", "b"], name="case"))
    t = frame_to_table(df, {})
    assert "case" in t.column_names
    t2 = frame_to_table(pd.DataFrame({"y_um": [1.0, 2.0]}), {})
    assert t2.column_names == ["y_um"]
    bad = pd.DataFrame({"y_um": [1.0]})
    bad.attrs["units"] = {"nope": "m"}
    with pytest.raises(TypeError, match="units.*nope"):
        frame_to_table(bad, {})


def test_two_checkouts_at_different_paths_give_byte_identical_artifacts(tmp_path):
    """No absolute path reaches an artifact: two copies of a project, at different depths,
    one naming the rig file by an absolute path, build byte-identical deterministic artifacts
    and manifest hashes (issue 11: checkout-independent bytes)."""
    a = ToyProject(tmp_path / "one")
    b = ToyProject(tmp_path / "two" / "levels" / "deeper")
    ra = a.wb("pipeline", "--config", "toy.toml", "--jobs", "2")
    rb = b.wb(
        "pipeline", "--config", "toy.toml", "--jobs", "2",
        "--set", f"make.rig={b.root / 'toy-rig.toml'}",
    )  # fmt: skip
    assert ra.returncode == 0 and rb.returncode == 0, ra.stderr + rb.stderr
    ba, bb = a.parquet_bytes(), b.parquet_bytes()
    assert set(ba) == set(bb) and len(ba) == 4
    for name in ba:
        if name != "square/timing.parquet":  # declared deterministic = false
            assert ba[name] == bb[name], name
    for p in (a, b):
        for path in p.data.rglob("*.parquet"):
            assert str(p.root) not in json.dumps(read_metadata(path)), path
    ma, mb = (json.loads((p.data / "wb.lock.json").read_text())["stages"] for p in (a, b))
    for stage in ma:  # what each stage was built from and what it wrote, not when or how fast
        for k in ("fn", "code", "params", "params_hash", "inputs", "deps", "files"):
            assert ma[stage][k] == mb[stage][k], (stage, k)
    assert ma["make"]["params"]["rig"] == "toy-rig.toml"
    assert (a.root / "reports/toy/summary.md").read_bytes() == (
        b.root / "reports/toy/summary.md"
    ).read_bytes()


def test_two_cold_runs_are_byte_identical_for_deterministic_artifacts(tmp_path):
    a = ToyProject(tmp_path / "a")
    b = ToyProject(tmp_path / "b")
    a.run()
    b.run()
    ba, bb = a.parquet_bytes(), b.parquet_bytes()
    assert (
        set(ba)
        == set(bb)
        == {
            "make/raw.parquet",
            "square/squared.parquet",
            "square/timing.parquet",
            "summarize/summary.parquet",
        }
    )
    for name in ba:
        if name != "square/timing.parquet":  # declared deterministic = false
            assert ba[name] == bb[name], name
    # same data written twice by the store gives the same bytes (no timestamps)
    df = pd.DataFrame({"x": np.arange(5.0)})
    write_frame(tmp_path / "1.parquet", df, {"b": 1, "a": 2})
    write_frame(tmp_path / "2.parquet", df, {"a": 2, "b": 1})
    assert (tmp_path / "1.parquet").read_bytes() == (tmp_path / "2.parquet").read_bytes()


def test_check_determinism_serial_then_pool(tmp_path):
    from workbench.pipeline import LocalPoolExecutor, SerialExecutor, check_determinism

    proj = ToyProject(tmp_path / "p")
    makers = iter([SerialExecutor, lambda: LocalPoolExecutor(2)])
    rep = check_determinism(proj.pipeline(), lambda: next(makers)(), tmp_dir=tmp_path)
    assert rep.ok, rep.differing
    assert rep.identical == ["raw", "squared", "summary"] and rep.skipped == ["timing"]
    assert not proj.data.exists()  # the project's own store is untouched


def test_a_full_disk_during_an_artifact_write_is_one_line_and_keeps_the_old_state(tmp_path):
    """A real write failure: the file-size limit (RLIMIT_FSIZE) makes the kernel refuse the
    write past 64 KiB with EFBIG, as a full disk refuses it with ENOSPC; both reach the engine
    as the same OSError from the write."""
    import resource

    proj = ToyProject(tmp_path / "p")
    assert proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial").returncode == 0
    good = proj.parquet_bytes()
    manifest = (proj.data / "wb.lock.json").read_bytes()

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = proj.wb(
        "pipeline", "--config", "toy.toml", "--executor", "serial", "--set", "make.n=40000",
        preexec_fn=small_files,
    )  # fmt: skip
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        "error: cannot write data/toy/make/raw.parquet: File too large [errno 27]; the previous"
        " state is kept and the stage rebuilds next run"
    ]
    assert proj.parquet_bytes() == good
    assert (proj.data / "wb.lock.json").read_bytes() == manifest
    assert not list(proj.data.rglob(".*.tmp-*")) and not (proj.data / ".staging").exists()
    r = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial", "--set", "make.n=40000")
    assert r.returncode == 0 and "make       ran (params changed: n)" in r.stdout


def test_an_artifact_read_from_memory_is_the_frame_read_from_its_file(tmp_path):
    """``frame_from_table`` of the table the runner encoded (what a later stage gets when the
    stage's own frame does not round-trip, shared copy-on-write) is the frame the file gives:
    the same frame, dtypes, index and attrs, and a stage writing into its copy changes neither
    the held frame nor a file."""
    from workbench.pipeline.store import frame_from_table, shared_frame, table_bytes

    df = pd.DataFrame(
        {
            "case_id": ["a/b", "a/b", "c/d"],
            "k": np.array([0, 1, 2], dtype=np.int64),
            "y_um": [1.5, np.nan, -0.0],
            "flag": [True, False, True],
            "n": np.array([1, 2, 3], dtype=np.int32),
        },
        index=pd.Index([10, 20, 30], name="row"),
    )
    df.attrs = {"units": {"y_um": "um"}, "meta": {"A": 1.2}}
    table = frame_to_table(df, {"stage": "s"})
    path = tmp_path / "x.parquet"
    path.write_bytes(table_bytes(table))
    from_file, held = read_artifact(path), frame_from_table(table)
    pd.testing.assert_frame_equal(held, from_file, check_exact=True)
    assert held.attrs == from_file.attrs and list(held.dtypes) == list(from_file.dtypes)
    mine = shared_frame(held)
    mine.loc[10, "y_um"] = 99.0
    mine.attrs["meta"]["A"] = 0.0
    assert held.loc[10, "y_um"] == 1.5 and held.attrs["meta"]["A"] == 1.2


@pytest.mark.parametrize(
    "extra, trips",
    [
        ({}, True),  # str, int64, float64 with NaN and -0.0, bool, int32: the trial traces' kinds
        ({"obj": [b"a", None, b"c"]}, False),  # object (bytes): not a numpy or str dtype
        ({"cat": pd.Categorical(["x", "y", "x"])}, False),
        ({"nullable": pd.array([1, None, 3], dtype="Int64")}, False),
        ({"when": pd.to_datetime(["2026-01-01", "2026-01-02", "2026-01-03"])}, False),
    ],
)
def test_the_held_frame_is_the_frame_read_from_the_file(tmp_path, extra, trips):
    """``_Held.frame()`` (what a later stage of the run gets) equals ``read_artifact`` of the
    bytes written, attrs included: the stage's own frame where ``round_trips`` says it comes
    back unchanged, else the table converted; a write into it leaves the stage's frame."""
    from workbench.pipeline.runner import _Held
    from workbench.pipeline.store import round_trips, table_bytes

    df = pd.DataFrame(
        {
            "case_id": pd.Series(["a/b", "a/b", "c/d"], dtype="str"),
            "k": np.array([0, 1, 2], dtype=np.int64),
            "y_um": np.array([1.5, np.inf - np.inf, -0.0]),  # x86's 0/0: the negative NaN
            "flag": [True, False, True],
            "n": np.array([1, 2, 3], dtype=np.int32),
        }
        | extra
    )
    df.attrs = {"units": {"y_um": "um"}, "meta": {"A": 1.2}}
    assert round_trips(df) is trips
    table = frame_to_table(df, {"stage": "s"})
    path = tmp_path / "x.parquet"
    path.write_bytes(table_bytes(table))
    held = _Held(table, df).frame()
    from_file = read_artifact(path)
    pd.testing.assert_frame_equal(held, from_file, check_exact=True)
    assert held.attrs == from_file.attrs and list(held.dtypes) == list(from_file.dtypes)
    for c in ("y_um", "k", "n"):  # bit for bit: the file's NaN, the sign of zero
        got, want = held[c].to_numpy(), from_file[c].to_numpy()
        assert got.view(f"u{got.itemsize}").tolist() == want.view(f"u{want.itemsize}").tolist()
    # the stage's own column where the frame round-trips, not a conversion of the table
    assert np.shares_memory(held["k"].to_numpy(), df["k"].to_numpy()) is trips
    assert (held is not df) and held.attrs is not df.attrs
    held.loc[0, "y_um"] = 99.0
    assert df.loc[0, "y_um"] == 1.5


def test_frames_whose_index_or_column_axis_would_come_back_otherwise_do_not_round_trip():
    """An index, duplicate, named or non-string column labels, no column at all: each comes
    back from the file as something else, so ``round_trips`` says no (and the runner
    converts the table instead)."""
    from workbench.pipeline.store import round_trips

    assert round_trips(pd.DataFrame({"x": [1.0, 2.0]}))
    assert not round_trips(pd.DataFrame({"x": [1.0, 2.0]}, index=[5, 6]))
    assert not round_trips(pd.DataFrame([[1.0, 2.0]], columns=["x", "x"]))
    named = pd.DataFrame({"x": [1.0, 2.0]})
    named.columns.name = "var"
    assert not round_trips(named)
    assert not round_trips(pd.DataFrame([[1.0]], columns=pd.Index(["x"], dtype=object)))
    assert not round_trips(pd.DataFrame(index=range(3)))


def test_a_later_stage_gets_the_written_frame_without_reading_the_file(tmp_path, monkeypatch):
    """On the toy pipeline: stages after ``make`` read nothing from Parquet in a cold run, and
    the artifacts are the bytes of a run that reads every input from its file."""
    import workbench.pipeline.runner as runner_mod

    reads: list[str] = []
    real = runner_mod.read_artifact

    def counting(path):
        reads.append(Path(path).name)
        return real(path)

    monkeypatch.setattr(runner_mod, "read_artifact", counting)
    a = ToyProject(tmp_path / "a")
    a.run(executor=None)
    assert reads == []
    monkeypatch.setattr(runner_mod.Runner, "_read_input", lambda self, p, sha: real(p))
    b = ToyProject(tmp_path / "b")
    b.run(executor=None)
    deterministic = {k: v for k, v in a.parquet_bytes().items() if "timing" not in k}
    assert deterministic == {k: v for k, v in b.parquet_bytes().items() if "timing" not in k}
    assert len(deterministic) == 3  # raw, squared, summary (timing is not deterministic)


def test_synced_once_syncs_each_directory_once_after_the_block(tmp_path, monkeypatch):
    """Inside ``synced_once`` a directory's rename sync is deferred to the block's end and
    made once; each file's own data is still synced before its rename."""
    import os

    from workbench.pipeline.store import atomic_write_bytes, synced_once

    real_fsync = os.fsync
    synced: list[str] = []

    def recording_fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", recording_fsync)
    out = tmp_path / "figs"
    with synced_once():
        for i in range(5):
            atomic_write_bytes(out / f"f{i}.png", b"x" * i)
        assert str(out) not in synced  # deferred
    assert synced.count(str(out)) == 1
    assert sum(".f" in s and ".tmp-" in s for s in synced) == 5  # every file's data
    assert sorted(p.name for p in out.iterdir()) == [f"f{i}.png" for i in range(5)]
    synced.clear()
    atomic_write_bytes(out / "later.png", b"y")  # outside the block: at once, as before
    assert synced.count(str(out)) == 1


def test_an_artifacts_provenance_is_read_only_and_shared_by_the_frames_derived_from_it(tmp_path):
    """``attrs["workbench"]`` copies as itself (pandas deep-copies attrs into every Series),
    refuses changes at any depth, and pickles and compares as the plain record."""
    import copy
    import pickle

    from workbench.pipeline.store import FrozenRecord, write_frame

    path = tmp_path / "a.parquet"
    meta = {"params": {"gains": [1.0, 2.0], "name": "x"}, "code": {"m": "0" * 64}}
    write_frame(path, pd.DataFrame({"y_um": [1.0, 2.0]}), meta)
    df = read_artifact(path)
    wb = df.attrs["workbench"]
    assert isinstance(wb, FrozenRecord) and wb["params"] == meta["params"]
    assert df["y_um"].attrs["workbench"] is wb  # a column shares it, no copy
    assert copy.deepcopy(df.attrs)["workbench"] is wb
    for change in (
        lambda: wb.__setitem__("x", 1),
        lambda: wb["params"].update(name="y"),
        lambda: wb["params"]["gains"].append(3.0),
    ):
        with pytest.raises(TypeError, match="read-only"):
            change()
    again = pickle.loads(pickle.dumps(df))
    assert again.attrs["workbench"] == wb and json.dumps(again.attrs["workbench"]) == json.dumps(
        dict(wb)
    )
