"""The thesis pipeline's stage functions (wired by ``pipelines/thesis.toml``).

Each stage is a pure function ``fn(inputs, params, ctx) -> dict[str, DataFrame]`` of named
input artifacts and parameters (docs/pipeline.md). Stages are glue: they read artifacts,
call the library and shape its results into unit-carrying tables. They hold no model logic.

The engine imports every stage module when the pipeline loads (to check signatures), so the
modules import the library inside their functions: a cached ``wb pipeline all`` then loads
only the engine (benchmarks/bench_pipeline.py).
"""
