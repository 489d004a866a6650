"""The thesis pipeline's stage functions (wired by ``pipelines/thesis.toml``).

Each stage is a pure function ``fn(inputs, params, ctx) -> dict[str, DataFrame]`` of named
input artifacts and parameters (docs/pipeline.md). Stages are glue: they read artifacts,
call the library and shape its results into unit-carrying tables. They hold no model logic.

The engine imports a stage module only when that stage is about to run (docs/pipeline.md:
its code hash comes from reading the sources), so a stage module may import the library at
the top; a cached ``wb pipeline all`` imports none of them.
"""
