"""Parameter sweeps: N variants of one declaration, each run up to a stage, results stacked.

One sweep format, a declaration file (TOML; ``wb sweep --from FILE``)::

    [sweep]
    pipeline = "../thesis.toml"        # the pipeline, relative to this file
    until = "metrics"                  # optional: last stage each variant runs
    name = "my_study"                  # optional: the result directory (default sweep-<id>)
    collect = ["case_metrics"]         # optional: default [sweep].collect of the pipeline
    set = ['trials.references=["yd1"]']   # optional: --set strings for every variant

    [rig]                              # optional: rig overrides for every variant
    sensor_noise_um = 0.002

    [grid]                             # either a grid: the Cartesian product of the axes
    "trials.mrac_gain_scale" = [0.5, 1.0, 2.0]
    [grid."trials.options"]            # an axis of named values (the label is the column)
    default = {}
    "a_m=0.9" = { mrac = { a_m = 0.9 } }

    [sample]                           # or sampled distributions: n cases from a seed
    n = 20
    seed = 1
    [sample.params."rig.sensor_noise_um"]
    dist = "log_uniform"               # "uniform" | "log_uniform" | "normal"
    low = 1e-4                         # bounds (normal: optional, resampled until inside)
    high = 1e-2                        # normal: mean = ..., std = ...

    [monte_carlo]                      # or a Monte-Carlo study: rigs drawn per case, the
    cases = 42                         # campaign on each, nominal models, small metric rows
    seed = 15                          # (workbench.campaign.monte_carlo describes the table;
    [monte_carlo.params]               # workbench.pipeline.monte_carlo runs it)
    driver_tau_ms = { dist = "lognormal", median = 0.013, sigma = 0.5, low = 0.002, high = 0.1 }

Keys are ``--set`` keys (``stage.param[.sub]``: the value replaces the parameter, a table
for a table) or ``rig.<BenchParams field>``, which goes into ``rig_overrides`` of every stage
that has one (acquire and trials: :func:`workbench.rigs.load_rig`); the key ``rig`` takes a
table of such fields, set together (``[grid.rig]`` ``"12" = { a0_um_per_V = 0.71, ... }``).
``wb sweep --grid KEY=V1,V2`` is the same format with one grid axis per ``--grid``.

Each variant runs the stages up to ``until`` in its own store
``data/<pipeline>/sweeps/<variant-id>/``; stages the variant does not touch are built once in
the main store and shared (a variant stage whose key matches the main store's entry is reused,
not rerun). The ``collect`` artifacts of all variants are concatenated, with one leading
column per axis (the value, or the label of a named value), and written to
``data/<pipeline>/sweeps/sweep-<id>/<artifact>.parquet`` (``<name>/`` when ``[sweep] name``
is given, a stable place for a reader such as the report).
"""

from __future__ import annotations

import copy
import itertools
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .config import convert, lookup, split_override
from .declaration import Pipeline, parse_pipeline, read_toml
from .errors import ConfigError
from .executors import Executor
from .hashing import canonical_json, hash_bytes
from .progress import Reporter
from .runner import RUN_CACHE_DIR, Runner
from .store import read_artifact, write_frame

#: Distributions of a ``[sample]`` parameter.
DISTRIBUTIONS = ("uniform", "log_uniform", "normal")
#: The kinds of sweep (one table each): a grid, sampled pipeline variants, Monte-Carlo.
_KINDS = ("grid", "sample", "monte_carlo")
#: Key prefix of a rig override.
RIG_PREFIX = "rig."
#: A ``[sweep] name``: one directory name.
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


@dataclass
class SweepResult:
    """Concatenated tables (artifact name -> DataFrame) and where they were written."""

    tables: dict[str, pd.DataFrame]
    paths: dict[str, Path]
    variants: list[dict[str, object]]


@dataclass(frozen=True)
class Point:
    """One variant of a sweep: the columns it gets and the values it assigns, by key."""

    columns: dict[str, Any]
    assign: dict[str, Any]


@dataclass
class SweepDeclaration:
    """A parsed sweep (see the module docstring): the pipeline, the points, what to collect."""

    pipeline: Path
    points: list[Point]
    overrides: tuple[str, ...] = ()
    rig: dict[str, Any] = field(default_factory=dict)
    collect: tuple[str, ...] = ()
    until: str | None = None
    describe: dict[str, Any] = field(default_factory=dict)
    name: str | None = None
    #: A Monte-Carlo study (``[monte_carlo]``; :mod:`workbench.campaign.monte_carlo`), run
    #: by :func:`workbench.pipeline.monte_carlo.run_monte_carlo` instead of the points.
    monte_carlo: Any = None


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


def _label(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict | list):
        return canonical_json(v)
    return repr(v) if isinstance(v, float) else str(v)


def rig_stages(raw: dict) -> list[str]:
    """Stages whose parameters have ``rig_overrides`` (where ``rig.*`` keys go)."""
    return [
        name
        for name, body in raw.get("stages", {}).items()
        if isinstance(body, dict) and "rig_overrides" in body.get("params", {})
    ]


def _typed(key: str, value: Any, current: Any) -> Any:
    """``value`` (a TOML value) checked against the type of the current ``current``."""
    if isinstance(current, dict) or isinstance(value, dict):
        if not (isinstance(current, dict) and isinstance(value, dict)):
            raise ConfigError(f"sweep {key}: expects {type(current).__name__}, got {value!r}")
        return value
    if isinstance(current, list):
        if not isinstance(value, list):
            raise ConfigError(f"sweep {key}: expects a list, got {value!r}")
        return value
    if isinstance(current, bool) != isinstance(value, bool):
        raise ConfigError(f"sweep {key}: expects {type(current).__name__}, got {value!r}")
    if isinstance(current, float) and isinstance(value, int):
        return float(value)
    if type(value) is not type(current):
        raise ConfigError(f"sweep {key}: expects {type(current).__name__}, got {value!r}")
    return value


def assign(raw: dict, key: str, value: Any) -> None:
    """Set ``key`` (a ``--set`` key, ``rig.<field>``, or ``rig`` with a table of fields) to
    ``value`` in ``raw`` (in place)."""
    if key == RIG_PREFIX[:-1]:  # one axis value sets several rig fields together
        if not isinstance(value, dict) or not value:
            raise ConfigError(f"sweep {key}: give a table of rig fields, got {value!r}")
        for name, v in value.items():
            assign(raw, RIG_PREFIX + name, v)
        return
    if key.startswith(RIG_PREFIX):
        name = key[len(RIG_PREFIX) :]
        stages = rig_stages(raw)
        if not name or not stages:
            raise ConfigError(f"sweep {key}: no stage of the pipeline has rig_overrides")
        for stage in stages:
            raw["stages"][stage]["params"]["rig_overrides"][name] = value
        return
    current = lookup(raw, key)  # raises ConfigError naming an unknown key
    value = _typed(key, value, current)
    parts = key.split(".")
    if parts[0] == "pipeline":
        raw["pipeline"][parts[1]] = value
        return
    node = raw["stages"][parts[0]]
    node = node["params"] if len(parts) > 2 or parts[1] in node.get("params", {}) else node
    for p in parts[1:-1]:
        node = node[p]
    node[parts[-1]] = value


def _grid_points(grid: dict[str, Any]) -> list[Point]:
    axes: list[list[tuple[str, Any, Any]]] = []
    for key, values in grid.items():
        if isinstance(values, dict):
            axis = [(key, label, v) for label, v in values.items()]
        elif isinstance(values, list):
            axis = [(key, v if not isinstance(v, dict | list) else _label(v), v) for v in values]
        else:
            raise ConfigError(f"sweep [grid] {key}: give a list of values or a table of them")
        if not axis:
            raise ConfigError(f"sweep [grid] {key}: no values")
        axes.append(axis)
    if not axes:
        raise ConfigError("sweep [grid]: give at least one axis")
    return [
        Point({k: col for k, col, _ in combo}, {k: v for k, _, v in combo})
        for combo in itertools.product(*axes)
    ]


def _draw(rng: np.random.Generator, key: str, spec: dict) -> float:
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise ConfigError(f"sweep [sample.params.{key!r}]: dist must be one of {DISTRIBUTIONS}")
    lo, hi = float(spec.get("low", -math.inf)), float(spec.get("high", math.inf))
    if dist == "normal":
        mean, std = float(spec["mean"]), float(spec["std"])
        for _ in range(10_000):
            x = float(rng.normal(mean, std))
            if lo <= x <= hi:
                return x
        raise ConfigError(f"sweep [sample.params.{key!r}]: bounds too narrow for the normal")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"sweep [sample.params.{key!r}]: {dist} needs finite low < high")
    if dist == "uniform":
        return float(rng.uniform(lo, hi))
    if lo <= 0:
        raise ConfigError(f"sweep [sample.params.{key!r}]: log_uniform needs low > 0")
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _sample_points(sample: dict) -> list[Point]:
    try:
        n, seed, params = int(sample["n"]), int(sample["seed"]), dict(sample["params"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError("sweep [sample]: give n, seed and [sample.params.KEY] tables") from None
    if n < 1 or not params:
        raise ConfigError("sweep [sample]: n must be >= 1 and at least one parameter given")
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(n):
        values = {key: _draw(rng, key, spec) for key, spec in params.items()}
        points.append(Point(dict(values), dict(values)))
    return points


def parse_sweep(path: str | Path, overrides: Iterable[str] = ()) -> SweepDeclaration:
    """Read a sweep declaration file (module docstring); ``ConfigError`` naming the problem."""
    path = Path(path)
    raw = read_toml(path)
    head = raw.get("sweep", {})
    unknown = set(raw) - {"sweep", "rig", *_KINDS}
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {sorted(unknown)}")
    if "pipeline" not in head:
        raise ConfigError(f"{path}: [sweep] needs pipeline = 'path/to/pipeline.toml'")
    if sum(k in raw for k in _KINDS) != 1:
        raise ConfigError(f"{path}: give exactly one of [grid], [sample] or [monte_carlo]")
    monte_carlo = None
    if "monte_carlo" in raw:
        from workbench.campaign.monte_carlo import parse_monte_carlo

        try:
            monte_carlo = parse_monte_carlo(raw["monte_carlo"])
        except ValueError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        points = []
    elif "grid" in raw:
        points = _grid_points(raw["grid"])
    else:
        points = _sample_points(raw["sample"])
    name = head.get("name")
    if name is not None and not (isinstance(name, str) and _NAME.match(name)):
        raise ConfigError(f"{path}: [sweep] name must be a plain directory name, got {name!r}")
    return SweepDeclaration(
        pipeline=(path.parent / head["pipeline"]).resolve(),
        points=points,
        overrides=(*head.get("set", []), *overrides),
        rig=dict(raw.get("rig", {})),
        collect=tuple(head.get("collect", ())),
        until=head.get("until"),
        describe={k: raw[k] for k in (*_KINDS, "rig") if k in raw},
        name=name,
        monte_carlo=monte_carlo,
    )


def grid_declaration(
    config: str | Path,
    grid: Iterable[str],
    overrides: Iterable[str] = (),
    collect: Iterable[str] | None = None,
    until: str | None = None,
) -> SweepDeclaration:
    """The sweep of ``--grid KEY=V1,V2,...`` strings (one axis each) on ``config``."""
    path = Path(config)
    overrides = tuple(overrides)
    base_p = parse_pipeline(read_toml(path), path, overrides)
    grid_values = parse_grid(base_p.raw, grid)
    return SweepDeclaration(
        pipeline=path,
        points=_grid_points(grid_values),
        overrides=overrides,
        collect=tuple(collect or ()),
        until=until,
        describe={"grid": grid_values},
    )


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
    """Run the ``--grid`` sweep of ``config`` (:func:`grid_declaration`, then
    :func:`run_declaration`)."""
    decl = grid_declaration(config, grid, overrides, collect, until)
    return run_declaration(decl, executor, reporter, lock_timeout_s)


def _variant_raw(raw: dict, decl: SweepDeclaration, point: Point) -> dict:
    out = copy.deepcopy(raw)
    for key, value in decl.rig.items():
        assign(out, RIG_PREFIX + key, value)
    for key, value in point.assign.items():
        assign(out, key, value)
    return out


def run_declaration(
    decl: SweepDeclaration,
    executor: Executor | None = None,
    reporter: Reporter | None = None,
    lock_timeout_s: float = 60.0,
) -> SweepResult:
    """Run a sweep (see the module docstring).

    Returns
    -------
    SweepResult
        The collected tables, their paths and the columns of every variant.
    """
    path = decl.pipeline
    raw = read_toml(path)
    overrides = tuple(decl.overrides)
    base_p: Pipeline = parse_pipeline(raw, path, overrides)
    for point in decl.points:  # every key takes its value, every check passes, before any run
        parse_pipeline(_variant_raw(raw, decl, point), path, overrides).run_checks()
    collect = tuple(decl.collect or (base_p.sweep.collect if base_p.sweep else ()))
    if not collect:
        raise ConfigError(
            "sweep: nothing to collect; declare [sweep] collect = [...] or pass --collect"
        )
    for a in collect:
        if a not in base_p.producer:
            raise ConfigError(f"--collect: unknown artifact {a!r}")
    until = decl.until or (base_p.sweep.until if base_p.sweep else None)
    producers = [base_p.producer[a] for a in collect]
    if until is None:
        until = max(producers, key=list(base_p.stages).index)
    base_p.check_stages([until], "--until")
    needed = base_p.closure([until])
    for a, s in zip(collect, producers, strict=True):
        if s not in needed:
            raise ConfigError(f"sweep: artifact {a!r} (stage {s!r}) is not built up to {until!r}")

    keys = {k for p in decl.points for k in p.assign} | {RIG_PREFIX + k for k in decl.rig}
    touched = {
        s
        for k in keys
        for s in (rig_stages(raw) if k.startswith(RIG_PREFIX) else [k.split(".")[0]])
    }
    affected = set(base_p.stages) if "pipeline" in touched else set(base_p.downstream(touched))
    shared = [s for s in needed if s not in affected]

    reporter = reporter or Reporter()
    base = Runner(base_p, executor, reporter, lock_timeout_s)
    sweep_id = hash_bytes(
        canonical_json(
            {"sweep": decl.describe, "overrides": overrides, "until": until},
        ).encode()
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
        for i, point in enumerate(decl.points, start=1):
            label = ", ".join(f"{k}={_label(v)}" for k, v in point.columns.items())
            reporter.message(f"variant {i}/{len(decl.points)}: {label}")
            vp = parse_pipeline(_variant_raw(raw, decl, point), path, overrides)
            vid = hash_bytes(canonical_json(point.assign | _rig_keys(decl)).encode())[:12]
            vdir = sweeps_dir / vid
            runner = Runner(
                vp,
                executor,
                reporter,
                data_dir=vdir,
                base=[base, *done],
                files_root=vdir / "files",
                use_lock=False,
                run_cache=base.store.data_dir / RUN_CACHE_DIR,
            )
            result = runner.run([until])
            done.append(runner)
            for a in collect:
                df = read_artifact(result.artifacts[a])
                units = df.attrs.get("units", {})
                df = df.copy()
                for j, (k, v) in enumerate(point.columns.items()):
                    df.insert(j, k, v)
                df.attrs = {"units": units}
                frames[a].append(df)
        out_dir = sweeps_dir / (decl.name or f"sweep-{sweep_id}")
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
                    "sweep": decl.describe | {"overrides": list(overrides), "until": until},
                    "artifact": a,
                    "deterministic": base_p.output_spec(a).deterministic,
                },
            )
            tables[a] = table
            paths[a] = p
    return SweepResult(tables, paths, [dict(p.columns) for p in decl.points])


def _rig_keys(decl: SweepDeclaration) -> dict[str, Any]:
    return {RIG_PREFIX + k: v for k, v in decl.rig.items()}
