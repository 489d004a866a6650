"""Run a Monte-Carlo sweep: a ``[monte_carlo]`` declaration (``wb sweep --from FILE``).

The study itself (distributions, the sampled rigs, the per-chunk worker, the bound) is
:mod:`workbench.campaign.monte_carlo`; this module runs it on the pipeline:

1. the stages that produce the models the controllers need (``identify``, ``learning`` for
   the ``ilc`` variant) are brought up to date in the main store, as every sweep shares its
   untouched stages: the controllers use these **nominal** models in every case (with
   ``models = "per_case"`` the same stage functions run again in the worker on each case's
   rig, :func:`identified_models`, and the case's controllers take those);
2. the campaign's cases are built as the trials stage builds them
   (:func:`workbench.stages.trials.build_cases`, with the declaration's ``controllers`` and
   ``references``, without the ``extra`` cases) and the metrics stage's
   ``steady_state_start_s``;
3. the cases not yet stored are split into chunks (about :data:`CHUNKS_PER_WORKER` per
   worker; one task per chunk, never per trial) and mapped with
   ``executor.map_unordered(run_chunk, chunks, shared)``: the templates and the rig travel
   once per worker (Dask: scattered), each chunk returns small metric rows, no traces;
4. each finished chunk is written at once to ``<out>/cases/<chunk>.parquet`` with every
   case's key, so a killed sweep keeps its finished cases and a re-run runs only the rest;
5. the rows of every case, with the error bound of their cell, go to
   ``<out>/monte_carlo.parquet`` (``<out>`` = ``data/<pipeline>/sweeps/<[sweep] name>/``),
   and the probability of meeting the bound per controller and reference
   (:func:`~workbench.campaign.monte_carlo.meet_probability`) to
   ``<out>/monte_carlo_bound.parquet``, the table the report shows.

A case's key hashes the template's trial key (:func:`workbench.campaign.case_cache.case_key`:
the variant, its options and settings, the models, the code closure, the reference,
duration and window), the environment, the worker's code and the case's drawn rig and seed.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .declaration import parse_pipeline, read_toml
from .environment import environment
from .errors import ConfigError
from .executors import Executor, SerialExecutor
from .hashing import canonical_json, hash_bytes
from .progress import Reporter
from .runner import Runner
from .store import read_artifact, write_frame

__all__ = [
    "CHUNKS_PER_WORKER",
    "RESULT_NAME",
    "SUMMARY_NAME",
    "MonteCarloResult",
    "pipeline_of",
    "run_monte_carlo",
]

#: Chunks per worker (load balance and how much a kill loses, against per-task overhead).
CHUNKS_PER_WORKER = 8
#: The result file in the sweep's directory.
RESULT_NAME = "monte_carlo.parquet"
#: The probability of meeting the bound per controller and reference, beside the rows.
SUMMARY_NAME = "monte_carlo_bound.parquet"
#: The cached chunks' directory in the sweep's directory.
CASES_DIR = "cases"
TRIALS_FN = "workbench.stages.trials:trials"
METRICS_FN = "workbench.stages.metrics:metrics"
_WORKER_MODULES = ("workbench.campaign.monte_carlo",)


@dataclass
class MonteCarloResult:
    """The rows (one per case × controller × reference), where they were written, how many
    cases (and trials) ran and how many cases came from the cache, the wall time (from the
    start, the models' stages included) and the CPU time of the trials that ran, s."""

    table: pd.DataFrame
    path: Path
    cases_run: int
    cases_cached: int
    trials_run: int
    wall_s: float
    cpu_s: float


def _stage(p, fn: str) -> str | None:
    return next((n for n, s in p.stages.items() if s.fn_ref == fn), None)


def pipeline_of(decl):
    """The pipeline of the sweep ``decl``: its file with the declaration's ``[rig]`` and
    ``set`` overrides, checks run."""
    from .sweep import RIG_PREFIX, assign

    raw = read_toml(decl.pipeline)
    raw = copy.deepcopy(raw)
    for key, value in decl.rig.items():
        assign(raw, RIG_PREFIX + key, value)
    p = parse_pipeline(raw, decl.pipeline, decl.overrides)
    p.run_checks()
    return p


@dataclass(frozen=True)
class Reidentify:
    """The stages that make the controllers' models (``(name, fn, inputs, params, seed)`` in
    order), run again on each case's rig when the declaration says ``models = "per_case"``."""

    stages: tuple[tuple[str, str, tuple[str, ...], dict, int], ...]
    needs: tuple[str, ...]
    pipeline: str
    root: str


def _reidentify_plan(p, producers: list[str], needs: list[str]) -> Reidentify:
    stages = tuple(
        (n, p.stages[n].fn_ref, tuple(p.stages[n].inputs), p.stages[n].params, p.stages[n].seed)
        for n in p.closure(producers)
    )
    return Reidentify(stages, tuple(needs), p.name, str(p.root))


def identified_models(plan: Reidentify, params: dict) -> dict:
    """The models of ``plan.needs`` identified on the bench whose fields differ from the
    pipeline's rig by ``params`` (``rig_overrides`` of every stage that has them), by the
    pipeline's own stage functions, in this process."""
    import importlib
    import tempfile

    from workbench.artifact_models import decode_artifacts

    from .context import StageContext

    artifacts: dict[str, pd.DataFrame] = {}
    for name, fn_ref, inputs, stage_params, seed in plan.stages:
        module, _, attr = fn_ref.partition(":")
        fn = getattr(importlib.import_module(module), attr)
        stage_params = copy.deepcopy(stage_params)
        if "rig_overrides" in stage_params:
            stage_params["rig_overrides"] = dict(stage_params["rig_overrides"]) | params
        with tempfile.TemporaryDirectory(prefix="wb-mc-") as tmp:
            ctx = StageContext(
                name, seed, SerialExecutor(), Path(tmp), plan.pipeline, Path(plan.root)
            )
            artifacts |= fn({a: artifacts[a] for a in inputs}, stage_params, ctx)
    return decode_artifacts(artifacts, plan.needs)


def run_chunk_reidentified(shared: tuple, chunk: list) -> pd.DataFrame:
    """Worker: :func:`~workbench.campaign.monte_carlo.run_chunk`, each case's controllers
    with the models identified on its own rig (:func:`identified_models`); a trial's
    ``cpu_s`` includes its share of the case's identification."""
    from workbench.campaign.monte_carlo import MonteCarloShared, run_chunk

    base, plan = shared
    nominal = base.rig.params
    frames = []
    for mc in chunk:
        changed = {
            f.name: getattr(mc.params, f.name)
            for f in dataclasses.fields(nominal)
            if getattr(mc.params, f.name) != getattr(nominal, f.name)
        }
        t0 = time.process_time()
        models = identified_models(plan, changed)
        ident_s = time.process_time() - t0
        templates = tuple(
            dataclasses.replace(t, models={n: models[n] for n in t.variant.needs})
            for t in base.templates
        )
        rows = run_chunk(MonteCarloShared(templates, base.rig), [mc])
        frames.append(rows.assign(cpu_s=rows["cpu_s"] + ident_s / len(templates)))
    return pd.concat(frames, ignore_index=True)


def _case_keys(templates, cases, nominal: dict, plan: Reidentify | None) -> list[str]:
    from workbench.campaign.case_cache import case_key
    from workbench.code_closure import closure_hash

    context = {
        "templates": [case_key(t) for t in templates],
        "environment": environment(),
        "code": closure_hash(_WORKER_MODULES),
        "rig": nominal,
    }
    if plan is not None:  # the identification's stages, parameters and code
        context["reidentify"] = [list(st) for st in plan.stages]
        context["reidentify_code"] = closure_hash(
            tuple(fn.partition(":")[0] for _, fn, *_ in plan.stages)
        )
    head = canonical_json(context)
    return [
        hash_bytes(
            (
                head
                + canonical_json(
                    {"seed": c.seed, "sampled": c.sampled, "params": c.params.to_dict()}
                )
            ).encode()
        )
        for c in cases
    ]


def _load_cached(cases_dir: Path, wanted: set[str], per_case: int) -> dict[str, pd.DataFrame]:
    """Rows of every complete stored case whose key is in ``wanted``, by key."""
    if not cases_dir.is_dir():
        return {}
    found: dict[str, pd.DataFrame] = {}
    for f in sorted(cases_dir.glob("*.parquet")):
        try:
            df = pd.read_parquet(f)
        except Exception:  # noqa: BLE001 - a damaged chunk is run again
            continue
        if "case_key" not in df:
            continue
        for key, g in df.groupby("case_key", sort=False):
            if key in wanted and len(g) == per_case:
                found[key] = g
    return found


def _chunks(items: list, jobs: int) -> list[list]:
    """``items`` in about ``jobs`` × :data:`CHUNKS_PER_WORKER` contiguous chunks."""
    if not items:
        return []
    n = min(len(items), max(1, jobs) * CHUNKS_PER_WORKER)
    size, extra = divmod(len(items), n)  # the first ``extra`` chunks take one more
    bounds = np.cumsum([0] + [size + (i < extra) for i in range(n)])
    return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def run_monte_carlo(
    decl,
    executor: Executor | None = None,
    reporter: Reporter | None = None,
    lock_timeout_s: float = 60.0,
    out_dir: Path | None = None,
) -> MonteCarloResult:
    """Run the Monte-Carlo sweep ``decl`` (a :class:`~workbench.pipeline.sweep.
    SweepDeclaration` with ``monte_carlo``; module docstring).

    Parameters
    ----------
    out_dir : Path, optional
        Where the result and the cached cases go (default
        ``data/<pipeline>/sweeps/<[sweep] name or "monte_carlo">``; the benchmark passes a
        fresh directory).

    Raises
    ------
    ConfigError
        The pipeline has no trials stage, its rig is not a simulated bench, a variant needs
        an artifact no stage produces, or a drawn rig is not a valid bench.
    """
    from workbench.campaign.monte_carlo import (
        DERIVED,
        RESULT_UNITS,
        SUMMARY_UNITS,
        MonteCarloShared,
        bound_percent,
        meet_probability,
        run_chunk,
        sample_cases,
    )
    from workbench.stages.trials import build_cases, resolve_rig, resolve_variants

    spec = decl.monte_carlo
    executor = executor or SerialExecutor()
    reporter = reporter or Reporter()
    p = pipeline_of(decl)
    trials = _stage(p, TRIALS_FN)
    if trials is None:
        raise ConfigError(f"monte_carlo: the pipeline {p.path} has no stage {TRIALS_FN}")
    tparams = copy.deepcopy(p.stages[trials].params)
    if spec.controllers:
        tparams["controllers"] = list(spec.controllers)
    if spec.references:
        tparams["references"] = list(spec.references)
    tparams["extra"] = []
    try:
        rig = resolve_rig(tparams, p.root)
        variants = resolve_variants(tparams)
        if rig.kind != "simulated":
            raise ValueError(
                f"monte_carlo: samples a simulated bench's parameters; {tparams['rig']} is a "
                f"{rig.kind} rig"
            )
        mc_cases = sample_cases(spec, rig.params)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    needs = sorted({n for v in variants.values() for n in v.needs})
    unknown = [a for a in needs if a not in p.producer]
    if unknown:
        raise ConfigError(f"monte_carlo: the controllers need {unknown}, which no stage makes")
    out_dir = out_dir or p.data_dir / "sweeps" / (decl.name or "monte_carlo")
    base = Runner(p, executor, reporter, lock_timeout_s)
    t0 = time.perf_counter()
    with base.lock():
        base.store.tidy()
        base.use_lock = False
        producers = sorted({p.producer[a] for a in needs})
        if producers:
            reporter.message(f"nominal models (main store): {', '.join(producers)}")
        artifacts = base.run(producers).artifacts if producers else {}
        inputs = {a: read_artifact(artifacts[a]) for a in needs}
        root = p.root
        python_path = tuple(str(root / d) for d in tparams.get("python_path", []))
        templates = build_cases(inputs, tparams, rig, python_path)
        metrics = _stage(p, METRICS_FN)
        if metrics is not None and "steady_state_start_s" in p.stages[metrics].params:
            start = float(p.stages[metrics].params["steady_state_start_s"])
            templates = [dataclasses.replace(t, steady_state_start_s=start) for t in templates]
        plan = _reidentify_plan(p, producers, needs) if spec.models == "per_case" else None
        keys = _case_keys(templates, mc_cases, rig.params.to_dict(), plan)
        cases_dir = out_dir / CASES_DIR
        cached = _load_cached(cases_dir, set(keys), len(templates))
        todo = [(k, c) for k, c in zip(keys, mc_cases, strict=True) if k not in cached]
        n_trials = len(todo) * len(templates)
        reporter.message(
            f"monte carlo: {len(mc_cases)} cases x {len(templates)} trials; "
            f"{len(mc_cases) - len(todo)} from the cache, {len(todo)} to run "
            f"({n_trials} trials) on {executor.describe()}"
        )
        chunks = _chunks(todo, executor.jobs)
        reporter.stage_start("monte_carlo", f"{len(todo)} of {len(mc_cases)} cases to run")
        t_run = time.perf_counter()
        shared = MonteCarloShared(tuple(templates), rig)
        worker = run_chunk if plan is None else run_chunk_reidentified
        shared = shared if plan is None else (shared, plan)
        fresh: dict[str, pd.DataFrame] = {}
        payload = [[c for _, c in chunk] for chunk in chunks]
        for n, (i, rows) in enumerate(executor.map_unordered(worker, payload, shared), start=1):
            rows = rows.assign(case_key=np.repeat([k for k, _ in chunks[i]], len(templates)))
            write_frame(
                cases_dir / f"{hash_bytes(''.join(k for k, _ in chunks[i]).encode())[:16]}.parquet",
                rows,
                {"sweep": {"monte_carlo_chunk": True}},  # the mark wb clean --all removes
            )
            fresh.update({k: g for k, g in rows.groupby("case_key", sort=False)})
            reporter.progress(n, len(chunks), "chunks")
        reporter.stage_end("monte_carlo", f"ran ({n_trials} trials)", time.perf_counter() - t_run)
        wall = time.perf_counter() - t0
        by_key = cached | fresh
        table = pd.concat([by_key[k] for k in keys], ignore_index=True)
        cpu = float(sum(g["cpu_s"].sum() for g in fresh.values()))
        table = table.drop(columns="case_key")
        cells = zip(table["controller"], table["reference"], strict=True)
        table["bound_percent"] = [bound_percent(spec, c, r) for c, r in cells]
        units = RESULT_UNITS | {d.key: DERIVED[d.key] for d in spec.params if d.key in DERIVED}
        table.attrs = {"units": units}
        summary = meet_probability(table)
        summary.attrs = {"units": {k: units[k] for k in ("bound_percent",)} | SUMMARY_UNITS}
        path = out_dir / RESULT_NAME
        # the summary first: the rows (which the report's key hashes) land last, so a
        # failure in between leaves the old rows, and the report re-runs on the new ones
        write_frame(
            out_dir / SUMMARY_NAME,
            summary,
            {"pipeline": p.name, "sweep": {"monte_carlo": spec.describe()}, "artifact": "bound"},
        )
        write_frame(
            path,
            table,
            {
                "pipeline": p.name,
                "sweep": {"monte_carlo": spec.describe(), "overrides": list(decl.overrides)},
                "artifact": "monte_carlo",
                "deterministic": False,  # cpu_s is measured
                "nominal_rig": rig.source,
            },
        )
    reporter.message(
        f"monte carlo: {len(todo)} cases ran in {wall:.1f} s wall, {cpu:.1f} s worker CPU "
        f"({cpu / max(1, n_trials) * 1e3:.1f} ms per trial) -> {path}"
    )
    return MonteCarloResult(table, path, len(todo), len(mc_cases) - len(todo), n_trials, wall, cpu)
