"""Toy stages for the engine's own tests and docs (not part of the thesis pipeline).

Worker processes (process pool, Dask) and ``wb`` subprocesses import them by name as
``pipeline_toy.toy``: pytest puts ``tests/`` on ``sys.path`` and
:class:`pipeline_toy.project.ToyProject` passes it on in ``PYTHONPATH``.
``tests/pipeline_toy/toy.toml`` wires them:

    make -> raw -> square -> squared, timing -> summarize -> summary -> report -> files
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.pipeline import stage


@stage(inputs=[], outputs=["raw"], params=["n", "scale"])
def make(inputs, params, ctx):
    """Random samples ``y_um = scale * N(0, 1)`` on ``t_s = k * dt_s`` (seeded by ``ctx.seed``).

    ``rig`` is a path parameter (``path_params``): the stage reads the file and records its
    path with ``ctx.relative``. Optional params: ``sleep_s`` (sleep first, for interruption
    tests), ``started_flag`` (path of a file to create once the stage has started),
    ``release_flag`` (with it, sleep only until that file exists, at most ``sleep_s``),
    ``fail`` (raise ValueError).
    """
    n = params["n"]
    if params.get("started_flag"):
        Path(params["started_flag"]).write_text(str(os.getpid()))
    if params.get("release_flag"):  # hold until the test creates this file (at most sleep_s)
        t_end = time.monotonic() + params.get("sleep_s", 0.0)
        while not Path(params["release_flag"]).exists() and time.monotonic() < t_end:
            time.sleep(0.02)
    elif params.get("sleep_s", 0.0) > 0:
        time.sleep(params["sleep_s"])
    if params.get("fail", False) or n <= 0:
        raise ValueError(f"n: must be positive, got {n}")
    rng = ctx.rng()
    rig = ctx.root / params["rig"]  # a path parameter: hashed, and given relative to the root
    rig_text = rig.read_text()
    dt_s = params.get("dt_s", 0.001)
    df = pd.DataFrame(
        {
            "k": np.arange(n, dtype=np.int64),
            "t_s": np.arange(n) * dt_s,
            "y_um": params["scale"] * rng.standard_normal(n),
        }
    )
    df.attrs["units"] = {"t_s": "s", "y_um": "um"}
    df.attrs["meta"] = {
        "generator": "standard_normal",
        "rig": ctx.relative(rig),
        "rig_lines": len(rig_text.splitlines()),
    }
    return {"raw": df}


def square_chunk(item: tuple[int, np.ndarray, int]) -> tuple[int, np.ndarray, int]:
    """Worker: ``(index, y, seed) -> (index, y**2 + tiny seeded noise, elapsed_ns)``."""
    idx, y, seed = item
    t0 = time.perf_counter_ns()
    rng = np.random.default_rng([seed, idx])
    out = y**2 + 1e-9 * rng.standard_normal(y.size)
    return idx, out, time.perf_counter_ns() - t0


def hold_chunk(item: tuple[str, float]) -> int:
    """Worker: write ``<dir>/<pid>`` (so a test sees which workers started), then sleep."""
    directory, sleep_s = item
    Path(directory, str(os.getpid())).write_text("started")
    time.sleep(sleep_s)
    return os.getpid()


def fail_chunk(item):
    """Worker that rejects negative items (tests error propagation through executors)."""
    if item < 0:
        raise ValueError(f"item: must be non-negative, got {item}")
    return item * 2


@stage(inputs=["raw"], outputs=["squared", "timing"], params=["chunks"])
def square(inputs, params, ctx):
    """Square ``y_um`` chunk by chunk through ``ctx.map`` (fan-out), plus per-chunk timings.

    Optional params: ``hold_s`` and ``hold_dir``: first hold every worker for ``hold_s``
    seconds (:func:`hold_chunk`), for shutdown tests.
    """
    if params.get("hold_s", 0.0) > 0:
        ctx.map(hold_chunk, [(params["hold_dir"], params["hold_s"])] * params["chunks"])
    raw = inputs["raw"]
    y = raw["y_um"].to_numpy()
    pieces = np.array_split(y, params["chunks"])
    results = ctx.map(square_chunk, [(i, p, ctx.seed) for i, p in enumerate(pieces)], "chunks")
    sq = np.concatenate([r[1] for r in results])
    df = pd.DataFrame({"k": raw["k"], "y2_um2": sq})
    df.attrs["units"] = {"y2_um2": "um^2"}
    timing = pd.DataFrame({"chunk": [r[0] for r in results], "compute_ns": [r[2] for r in results]})
    return {"squared": df, "timing": timing}


@stage(inputs=["squared"], outputs=["summary"])
def summarize(inputs, params, ctx):
    """One-row summary: mean and max of ``y2_um2``, times ``params['gain']`` if given."""
    s = inputs["squared"]["y2_um2"] * params.get("gain", 1.0)
    df = pd.DataFrame({"mean_um2": [float(s.mean())], "max_um2": [float(s.max())]})
    df.attrs["units"] = {"mean_um2": "um^2", "max_um2": "um^2"}
    return {"summary": df}


@stage(inputs=["summary"], outputs=[])
def report(inputs, params, ctx):
    """Writes ``summary.md`` and ``data/summary.csv`` into ``ctx.output_dir`` (tracked files)."""
    s = inputs["summary"]
    (ctx.output_dir / "summary.md").write_text(
        f"# Toy report\n\nmean = {s['mean_um2'].iloc[0]:.6g} um^2\n"
    )
    (ctx.output_dir / "data").mkdir()
    s.to_csv(ctx.output_dir / "data" / "summary.csv", index=False)
    return {}


def enough_samples_per_chunk(params: dict[str, dict]) -> None:
    """A ``[[pipeline.checks]]`` function: ``make.n`` must give every square chunk a sample."""
    n, chunks = params["make"]["n"], params["square"]["chunks"]
    if n < chunks:
        raise ValueError(f"make.n: {n} samples cannot fill square.chunks = {chunks} chunks")
