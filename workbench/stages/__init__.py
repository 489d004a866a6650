"""The thesis pipeline's stage functions (wired by ``pipelines/thesis.toml``).

Each stage is a pure function ``fn(inputs, params, ctx) -> dict[str, DataFrame]`` of named
input artifacts and parameters (docs/pipeline.md). Stages are glue: they read artifacts,
call the library and shape its results into unit-carrying tables. They hold no model logic.
"""
