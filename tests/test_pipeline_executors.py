"""Executors: a real process pool and a real Dask LocalCluster give what serial gives."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from pipeline_toy.project import ToyProject
from pipeline_toy.toy import fail_chunk, square_chunk

from workbench.pipeline import (
    DaskExecutor,
    LocalPoolExecutor,
    SerialExecutor,
    StageError,
    make_executor,
)

ITEMS = [(i, np.linspace(-1.0, 1.0, 50 + i), 3) for i in range(9)]


def _values(results):
    return [(i, out.tobytes()) for i, out, _ns in results]


def test_process_pool_map_equals_serial_in_order():
    serial = SerialExecutor().map(square_chunk, ITEMS)
    seen = []
    with LocalPoolExecutor(2) as pool:
        pooled = pool.map(square_chunk, ITEMS, progress=lambda d, t: seen.append((d, t)))
        assert pool.map(square_chunk, []) == []
    assert _values(pooled) == _values(serial)
    assert [r[0] for r in pooled] == list(range(9))
    assert seen and seen[-1] == (9, 9)


def test_process_pool_reraises_worker_value_error():
    with LocalPoolExecutor(2) as pool:
        assert pool.map(fail_chunk, [1, 2, 3]) == [2, 4, 6]
        with pytest.raises(ValueError, match="item: must be non-negative, got -1"):
            pool.map(fail_chunk, [1, -1, 2, -5])


def test_make_executor_choices():
    assert isinstance(make_executor("local", 1), SerialExecutor)
    assert isinstance(make_executor("serial"), SerialExecutor)
    assert make_executor("local", 3).jobs == 3
    with pytest.raises(ValueError, match="executor: must be"):
        make_executor("cloud")
    with pytest.raises(ValueError, match="jobs: must be >= 1"):
        make_executor("local", 0)


def test_pipeline_artifacts_identical_under_serial_pool_and_dask(tmp_path):
    from distributed import LocalCluster

    ser = ToyProject(tmp_path / "serial")
    ser.run(executor=SerialExecutor())
    ref = ser.parquet_bytes()

    pool = ToyProject(tmp_path / "pool")
    with LocalPoolExecutor(2) as ex:
        res, _ = pool.run(executor=ex)
    assert res.ran == ["make", "square", "summarize", "report"]

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        dask = ToyProject(tmp_path / "dask")
        with DaskExecutor(cluster.scheduler_address) as ex:
            dask.run(executor=ex)
            # the Dask executor re-raises a stage's worker error as the stage's failure
            with pytest.raises(ValueError, match="item: must be non-negative"):
                ex.map(fail_chunk, [0, -1])
            assert ex.map(fail_chunk, [4, 5]) == [8, 10]

    for other in (pool.parquet_bytes(), dask.parquet_bytes()):
        assert set(other) == set(ref)
        for name in ref:
            if name != "square/timing.parquet":  # measured compute times differ by design
                assert other[name] == ref[name], name


def test_stage_error_under_pool_keeps_upstream_and_writes_nothing(tmp_path):
    proj = ToyProject(tmp_path / "p")
    proj.raw["stages"]["square"]["params"]["chunks"] = 0  # np.array_split: ValueError
    proj.save()
    with LocalPoolExecutor(2) as ex, pytest.raises(StageError, match="stage 'square' failed"):
        proj.run(executor=ex)
    assert not proj.artifact("square", "squared").exists()
    assert proj.artifact("make", "raw").exists()


def test_cli_with_dask_scheduler_address(tmp_path):
    from click.testing import CliRunner
    from distributed import LocalCluster

    from workbench.cli import main

    ref = ToyProject(tmp_path / "ref")
    ref.run(executor=SerialExecutor())
    proj = ToyProject(tmp_path / "p")
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        dashboard_address=None,
    ) as cluster:
        addr = cluster.scheduler_address
        assert addr.startswith("tcp://")
        r = CliRunner().invoke(
            main, ["pipeline", "--config", str(proj.config), "--scheduler", addr]
        )
    assert r.exit_code == 0, r.output
    assert f"executor dask ({addr})" in r.output and "4 ran" in r.output
    assert (
        proj.parquet_bytes()["square/squared.parquet"]
        == ref.parquet_bytes()["square/squared.parquet"]
    )


class _PrestartLog(SerialExecutor):
    """The serial executor, noting what the runner asks it to prestart."""

    def __init__(self):
        self.prestarts = []

    def prestart(self, modules=()):
        self.prestarts.append(list(modules))


def test_the_runner_prestarts_the_executor_once_when_a_stage_runs_and_not_when_cached(tmp_path):
    proj = ToyProject(tmp_path / "p")
    cold = _PrestartLog()
    proj.run(executor=cold)
    later = [s.module for s in list(proj.pipeline().stages.values())[1:]]
    assert cold.prestarts == [later]  # at the first stage, with the later stages' modules
    cached = _PrestartLog()
    proj.run(executor=cached)
    assert cached.prestarts == []  # a fully cached run starts nothing


def _worker_pid(_item) -> int:
    time.sleep(0.05)  # long enough for both workers to take items
    return os.getpid()


def _gone(pids, timeout_s=5.0):
    from workbench.pipeline.shutdown import process_alive

    t_end = time.monotonic() + timeout_s
    while any(process_alive(p) for p in pids) and time.monotonic() < t_end:
        time.sleep(0.05)
    return not any(process_alive(p) for p in pids)


def test_a_prestarted_pool_maps_like_serial_and_its_workers_end_with_it():
    serial = SerialExecutor().map(square_chunk, ITEMS)
    pool = LocalPoolExecutor(2)
    pool.prestart(["pipeline_toy.toy"])
    pool.prestart(["ignored"])  # once started, a second call changes nothing
    with pool:
        pooled = pool.map(square_chunk, ITEMS)
        pids = set(pool.map(_worker_pid, range(8)))
    assert _values(pooled) == _values(serial)
    assert pids and os.getpid() not in pids
    assert _gone(pids)
    with LocalPoolExecutor(2) as later:  # a later pool of this process (a sweep, a test)
        assert _values(later.map(square_chunk, ITEMS)) == _values(serial)


def test_aborting_a_pool_that_is_still_starting_stops_it():
    pool = LocalPoolExecutor(2)
    pool.prestart()
    pool.abort()  # Ctrl-C while the first worker starts
    assert pool._pool is None and pool._starting is None
