"""Parameter sweeps: N variants of one declaration, each run up to a stage, results stacked.

A sweep takes a grid (``--grid trials.mrac.gamma=0.01,0.02,0.05``, several ``--grid`` make
a Cartesian product). Each grid point is the base declaration plus those ``--set``
overrides. Every variant runs the stages up to ``until`` in its own store
``data/<pipeline>/sweeps/<variant-id>/``; stages the overrides do not touch are built once
in the main store and shared (a variant stage whose key matches the main store's entry is
reused, not rerun). The ``collect`` artifacts of all variants are concatenated, with one
leading column per grid key, and written to
``data/<pipeline>/sweeps/sweep-<grid-id>/<artifact>.parquet``.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .config import convert, lookup, split_override
from .declaration import parse_pipeline, read_toml
from .errors import ConfigError
from .executors import Executor
from .hashing import canonical_json, hash_bytes
from .progress import Reporter
from .runner import Runner
from .spec import Pipeline
from .store import read_artifact, write_frame


@dataclass
class SweepResult:
    """Concatenated tables (artifact name -> DataFrame) and where they were written."""

    tables: dict[str, pd.DataFrame]
    paths: dict[str, Path]
    variants: list[dict[str, object]]


def parse_grid(raw: dict, grid: Iterable[str]) -> dict[str, list]:
    """``["a.b=1,2", "c.d=x,y"] -> {"a.b": [1, 2], "c.d": ["x", "y"]}``, typed like the TOML."""
    out: dict[str, list] = {}
    for text in grid:
        key, values = split_override(text)
        current = lookup(raw, key)
        if isinstance(current, (list, dict)):
            raise ConfigError(f"--grid {key}: only scalar parameters can be swept")
        items = [v.strip() for v in values.split(",")]
        if not items or any(v == "" for v in items):
            raise ConfigError(f"--grid {key}: give comma-separated values, e.g. {key}=1,2,3")
        if key in out:
            raise ConfigError(f"--grid {key}: given twice")
        out[key] = [convert(f"--grid {key}", v, current) for v in items]
    if not out:
        raise ConfigError("--grid: give at least one KEY=V1,V2,...")
    return out


def _fmt(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def _sets(point: dict[str, object]) -> list[str]:
    """A grid point as ``--set`` strings."""
    return [f"{k}={_fmt(v)}" for k, v in point.items()]


def run_sweep(
    config: str | Path,
    grid: Iterable[str],
    overrides: Iterable[str] = (),
    collect: Iterable[str] | None = None,
    until: str | None = None,
    executor: Executor | None = None,
    reporter: Reporter | None = None,
    lock_timeout_s: float = 60.0,
) -> SweepResult:
    """Run a sweep (see the module docstring).

    Parameters
    ----------
    config : path
        The pipeline TOML.
    grid : iterable of str
        ``KEY=V1,V2,...`` strings; keys as for ``--set``.
    overrides : iterable of str
        ``--set`` strings applied to every variant.
    collect : iterable of str, optional
        Artifacts to concatenate (default ``[sweep].collect`` in the TOML).
    until : str, optional
        Last stage each variant runs (default ``[sweep].until``, else the last producer of the
        collected artifacts).

    Returns
    -------
    SweepResult
    """
    path = Path(config)
    raw = read_toml(path)
    overrides = tuple(overrides)
    base_p: Pipeline = parse_pipeline(raw, path, overrides)
    grid_values = parse_grid(base_p.raw, grid)
    collect = tuple(collect or (base_p.sweep.collect if base_p.sweep else ()))
    if not collect:
        raise ConfigError(
            "sweep: nothing to collect; declare [sweep] collect = [...] or pass --collect"
        )
    for a in collect:
        if a not in base_p.producer:
            raise ConfigError(f"--collect: unknown artifact {a!r}")
    until = until or (base_p.sweep.until if base_p.sweep else None)
    producers = [base_p.producer[a] for a in collect]
    if until is None:
        until = max(producers, key=list(base_p.stages).index)
    if until not in base_p.stages:
        raise ConfigError(f"--until: unknown stage {until!r}")
    needed = base_p.closure([until])
    for a, s in zip(collect, producers, strict=True):
        if s not in needed:
            raise ConfigError(f"sweep: artifact {a!r} (stage {s!r}) is not built up to {until!r}")

    touched = {k.split(".")[0] for k in grid_values}
    affected = set(base_p.stages) if "pipeline" in touched else set(base_p.downstream(touched))
    shared = [s for s in needed if s not in affected]

    reporter = reporter or Reporter()
    base = Runner(base_p, executor, reporter, lock_timeout_s)
    keys = list(grid_values)
    points = [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid_values.values())
    ]
    for point in points:  # every variant's [[pipeline.checks]] pass before anything runs
        parse_pipeline(raw, path, (*overrides, *_sets(point))).run_checks()
    sweep_id = hash_bytes(
        canonical_json({"grid": grid_values, "overrides": overrides, "until": until}).encode()
    )[:12]
    sweeps_dir = base_p.data_dir / "sweeps"
    frames: dict[str, list[pd.DataFrame]] = {a: [] for a in collect}
    with base.lock():
        base.store.tidy()
        if shared:
            reporter.message(f"shared stages (main store): {', '.join(shared)}")
            base.use_lock = False
            base.run(shared)
        done: list[Runner] = []
        for i, point in enumerate(points, start=1):
            sets = _sets(point)
            label = ", ".join(sets)
            reporter.message(f"variant {i}/{len(points)}: {label}")
            vp = parse_pipeline(raw, path, (*overrides, *sets))
            vid = hash_bytes(canonical_json(point).encode())[:12]
            vdir = sweeps_dir / vid
            runner = Runner(
                vp,
                executor,
                reporter,
                data_dir=vdir,
                base=[base, *done],
                files_root=vdir / "files",
                use_lock=False,
            )
            result = runner.run([until])
            done.append(runner)
            for a in collect:
                df = read_artifact(result.artifacts[a])
                units = df.attrs.get("units", {})
                df = df.copy()
                for j, (k, v) in enumerate(point.items()):
                    df.insert(j, k, v)
                df.attrs = {"units": units}
                frames[a].append(df)
        out_dir = sweeps_dir / f"sweep-{sweep_id}"
        tables: dict[str, pd.DataFrame] = {}
        paths: dict[str, Path] = {}
        for a in collect:
            units = frames[a][0].attrs.get("units", {}) if frames[a] else {}
            table = pd.concat(frames[a], ignore_index=True)
            table.attrs = {"units": units}
            p = out_dir / f"{a}.parquet"
            write_frame(
                p,
                table,
                {
                    "pipeline": base_p.name,
                    "sweep": {"grid": grid_values, "overrides": list(overrides), "until": until},
                    "artifact": a,
                    "deterministic": base_p.output_spec(a).deterministic,
                },
            )
            tables[a] = table
            paths[a] = p
    return SweepResult(tables, paths, points)
