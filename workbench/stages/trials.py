"""Stage 4, trials: every controller on every reference on the rig (Table 6.1 campaign)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from workbench.artifact_models import decode_artifacts, plain_settings
from workbench.campaign.batches import by_variant
from workbench.campaign.case_cache import CaseCache, case_key
from workbench.campaign.cases import CampaignCase
from workbench.campaign.runner import run_case, use_python_path
from workbench.campaign.timing import select_timed
from workbench.campaign.variants import Knobs
from workbench.frames import TRACE_UNITS, with_units
from workbench.fused_loop import NOT_TIMED
from workbench.reference.catalogue import Variant, external_variant, variant
from workbench.rigs.loader import RigSpec, load_rig_spec
from workbench.validation import check_positive


def resolve_rig(params: dict, root: Path) -> RigSpec:
    """The stage's rig, read once: ``rig`` with ``rig_overrides``; ``sensor_noise_scale``
    multiplies the rig file's sensor noise (a sweep knob, 1 = as the file)."""
    overrides = dict(params.get("rig_overrides", {}))
    spec = load_rig_spec(params["rig"], overrides, root=root)
    scale = check_positive(
        params["sensor_noise_scale"], "trials.sensor_noise_scale", allow_zero=True
    )
    if scale == 1.0:
        return spec
    if spec.is_hardware:
        raise ValueError(
            "trials.sensor_noise_scale: a bench on the network has its own sensor noise; "
            f"leave it at 1 (got {scale:g})"
        )
    if spec.kind == "simulated":
        overrides["sensor_noise_um"] = spec.params.sensor_noise_um * scale
    else:  # a model rig's builder scales its own noise
        overrides["sensor_noise_scale"] = scale
    return load_rig_spec(params["rig"], overrides, root=root)


def resolve_variants(params: dict) -> dict[str, Variant]:
    """The variants the stage runs, by key: ``controllers`` entries (workbench keys, keys of
    ``external`` tables, or ``package.module:Factory``) in order."""
    external = {}
    for entry in params.get("external", []):
        if "build" not in entry:
            raise ValueError("trials.external: every entry needs build = 'package.module:Factory'")
        v = external_variant(
            entry["build"],
            key=entry.get("key"),
            label=entry.get("label"),
            needs=entry.get("needs"),
            options=entry.get("options"),
        )
        external[v.key] = v
    out: dict[str, Variant] = {}
    for name in params["controllers"]:
        v = variant(name, external)
        if v.key in out:
            raise ValueError(f"trials.controllers: variant {v.key!r} given twice")
        out[v.key] = v
    return out


def build_cases(
    inputs: dict, params: dict, rig: RigSpec, python_path: tuple[str, ...] = ()
) -> list[CampaignCase]:
    """The campaign cases: ``controllers`` × ``references`` plus the ``extra`` cases, on the
    resolved ``rig``; ``python_path`` (resolved directories) travels with every case."""
    variants = resolve_variants(params)
    extras = params.get("extra", [])
    used = dict(variants) | {v.key: v for v in (variant(e["controller"], variants) for e in extras)}
    for v in used.values():
        missing = [n for n in v.needs if n not in inputs]
        if missing:
            raise ValueError(f"trials.controllers: {v.key} needs {missing}, not stage inputs")
    models = decode_artifacts(inputs, sorted({n for v in used.values() for n in v.needs}))
    knobs = Knobs(
        feedforward_inverse=params["feedforward_inverse"],
        mpc_model=params["mpc_model"],
        mrac_gain_scale=float(params["mrac_gain_scale"]),
    )
    user_options = params.get("options", {})
    common = {
        "duration_s": float(params["duration_s"]),
        "seed": int(params["seed"]),
        "rig": rig,
        "knobs": knobs,
        "python_path": tuple(python_path),
    }

    def case(key: str, ref: str, extra_options: dict, label: str = "") -> CampaignCase:
        v = variant(key, used)
        return CampaignCase(
            v.key,
            ref,
            options=dict(user_options.get(v.key, {})) | extra_options,
            models={n: models[n] for n in v.needs},
            variant=v,
            label=label,
            **common,
        )

    cases = [case(k, r, {}) for k in variants for r in params["references"]]
    for extra in extras:
        cases.append(
            case(
                extra["controller"],
                extra["reference"],
                dict(extra.get("options", {})),
                extra["label"],
            )
        )
    return cases


def timed_cases(cases: list[CampaignCase], params: dict) -> list[CampaignCase]:
    """``cases`` with the §4.4 timing pass where ``timing_reference`` and
    ``timing_controllers`` ask for it (:func:`workbench.campaign.timing.select_timed`);
    every case timed when the parameters give neither."""
    if "timing_reference" not in params and "timing_controllers" not in params:
        return cases
    return select_timed(
        cases,
        params.get("timing_reference", ""),
        params.get("timing_controllers", []),
        references=params["references"],
        variants=list(resolve_variants(params)),
    )


def _run(case: CampaignCase) -> tuple[pd.DataFrame, dict]:
    """Worker: one case (module level, so the process pool can pickle it)."""
    return run_case(case)


def _run_batch(jobs: list[tuple[CampaignCase, str | None, str | None]]) -> list:
    """Worker: one variant's cases (:func:`workbench.campaign.batches.by_variant`), each
    ``(case, key, cache directory)``; a case with a key is stored in the case cache by the
    worker, so that the stage's process does not encode it."""
    out = []
    for case, key, directory in jobs:
        result = run_case(case)
        if key is not None:
            CaseCache(directory).store(key, *result)
        out.append(result)
    return out


def _run_by_variant(ctx, cases: list[CampaignCase], keys: list, directory: str | None) -> list:
    """Results of ``cases`` (item order), run through the executor one batch per variant."""
    groups = by_variant(cases)
    jobs = [[(cases[i], keys[i], directory) for i in g] for g in groups]
    done = ctx.map(_run_batch, jobs, f"variants ({len(cases)} trials)")
    results: list = [None] * len(cases)
    for g, batch in zip(groups, done, strict=True):
        for i, res in zip(g, batch, strict=True):
            results[i] = res
    return results


def _log_trial(sink, case: CampaignCase, trace: pd.DataFrame) -> None:
    from workbench.trace.columns import trial_controller_part

    if trace.empty:
        return
    if (trace["compute_ns"] == NOT_TIMED).all():  # an untimed case: its compute time is not
        trace = trace.drop(columns=["compute_ns"])  # measured (workbench.campaign.timing)
    sink.log_trial(trial_controller_part(case.controller, case.label), case.reference, trace)


def _run_streaming(ctx, cases: list[CampaignCase], address: str, cached: list) -> list:
    """Stream the ``cached`` ``(case, trace)`` pairs to the rerun viewer at ``address``, then
    run ``cases`` a batch (one per core) at a time, streaming each finished trial. Results
    are the same as ``ctx.map`` (item order)."""
    from workbench.trace.rerun_sink import RerunSink

    sink = RerunSink().connect(address)
    batch = max(1, os.cpu_count() or 1)
    results: list = []
    try:
        for case, trace in cached:
            _log_trial(sink, case, trace)
        for i in range(0, len(cases), batch):
            chunk = cases[i : i + batch]
            done = ctx.map(_run, chunk, what=f"trials {i + 1}-{i + len(chunk)}/{len(cases)}")
            for case, (trace, _row) in zip(chunk, done, strict=True):
                _log_trial(sink, case, trace)
            results.extend(done)
        sink.send_blueprint()
    finally:
        sink.close()
    return results


def _cached_run(ctx, cases: list[CampaignCase]) -> list:
    """Results of every case: from the stage's case cache (``ctx.cache_dir/cases``, when the
    context has one) where the case's key is stored, else run through the executor and
    stored (:mod:`workbench.campaign.case_cache`). Item order as ``cases``."""
    cache_dir = getattr(ctx, "cache_dir", None)
    cache = CaseCache(Path(cache_dir) / "cases") if cache_dir is not None else None
    keys = [case_key(c) for c in cases] if cache is not None else [None] * len(cases)
    results: list = [cache.load(k) if cache is not None else None for k in keys]
    todo = [i for i, r in enumerate(results) if r is None]
    run = [cases[i] for i in todo]
    address = getattr(ctx, "rerun_connect", None)
    stored = False
    if address:
        hits = [(c, r[0]) for c, r in zip(cases, results, strict=True) if r is not None]
        fresh = _run_streaming(ctx, run, address, hits)
    else:
        directory = str(cache.dir) if cache is not None else None
        fresh, stored = _run_by_variant(ctx, run, [keys[i] for i in todo], directory), True
    for i, res in zip(todo, fresh, strict=True):
        results[i] = res
        if cache is not None and not stored:
            cache.store(keys[i], *res)
    if cache is not None and hasattr(ctx, "log"):
        ctx.log(f"{len(todo)} of {len(cases)} cases run, {len(cases) - len(todo)} from the cache")
    return results


#: Units of the deadline statistics a trial on a bench adds to ``trial_status``.
BENCH_UNITS = {
    "bench_ticks": "-",
    "bench_missed_ticks": "-",
    "bench_late_packets": "-",
    "bench_lost_packets": "-",
    "bench_watchdog_trips": "-",
    "bench_miss_fraction": "-",
    "bench_clamps": "-",
    "bench_flag_fraction": "-",
}


def _on_bench(inputs: dict, params: dict, ctx, cases: list[CampaignCase], rig: RigSpec) -> list:
    """The hardware path: the model-based check of every case on the identified ARX model
    ``bench_check_model`` (a row of ``arx_models``; default the output-error refinement,
    ERRATA 3), then the cases one at a time in real time on the bench
    (:func:`workbench.campaign.runner.run_cases_on_bench`); no process pool, no case cache
    (a trial on hardware is never re-used behind the user's back)."""
    from workbench.campaign.runner import bench_loop_checks, run_cases_on_bench

    label = params.get("bench_check_model", "output_error")
    if "arx_models" not in inputs:
        raise ValueError("trials: a bench run needs the arx_models input for its stability check")
    models = decode_artifacts(inputs, ["arx_models"])["arx_models"]
    if label not in models:
        raise ValueError(
            f"trials.bench_check_model: {label!r} is not a row of arx_models ({sorted(models)})"
        )
    log = getattr(ctx, "log", print)
    log(f"{len(cases)} case(s) on the bench at {rig.bench.address}, one at a time in real time")
    checks = bench_loop_checks(cases, models[label], label)
    return run_cases_on_bench(
        cases,
        rig,
        checks,
        force_unstable=bool(params.get("bench_force_unstable", False)),
        log=log,
    )


def _recorded_options(case: CampaignCase) -> dict:
    """The case's plain settings read from its artifacts, then its options (no model objects)."""
    opts = plain_settings(case.models) | case.options
    return {k: v for k, v in opts.items() if k != "model"}


def _external(cases: list[CampaignCase]) -> dict[str, dict]:
    return {c.controller: c.variant.to_dict() for c in cases if c.variant.origin == "external"}


def _columns(trace: pd.DataFrame) -> dict[str, np.ndarray]:
    """The trace's columns as arrays (without touching ``attrs``: pandas deep-copies them on
    every column access); a boolean ``est_*`` column as float64 (NaN where another
    controller has no such estimate)."""
    plain = trace.copy(deep=False)
    plain.attrs = {}
    out = {}
    for col in plain.columns:
        a = plain[col].to_numpy()
        out[col] = a.astype(np.float64) if col.startswith("est_") and a.dtype == bool else a
    return out


def _strings(values: list[str], lengths: list[int]) -> pd.Series:
    """``values[i]`` repeated ``lengths[i]`` times, as pandas' default string column (built in
    Arrow: a million Python strings would take a third of a second)."""
    taken = pa.array(values, type=pa.large_string()).take(
        pa.array(np.repeat(np.arange(len(values)), lengths))
    )
    return pd.Series(pd.arrays.ArrowStringArray(taken), copy=False).astype("str")


def long_frame(ids: dict[str, list[str]], parts: list[dict[str, np.ndarray]]) -> pd.DataFrame:
    """One long frame of the ``parts`` (columns by name, each part its own length) under the
    string columns ``ids`` (one value per part), columns in order of first appearance.

    The frame ``pd.concat`` of the parts would give (a column a part lacks is NaN there; it
    must then be floating-point), assembled with numpy: ``pd.concat`` of 63 traces with
    differing ``est_*`` columns took seconds.
    """
    lengths = [len(next(iter(p.values()))) if p else 0 for p in parts]
    names: dict[str, None] = {}
    for p in parts:
        names.update(dict.fromkeys(p))
    data: dict[str, object] = {k: _strings(v, lengths) for k, v in ids.items()}
    # two threads (numpy copies without the GIL): most of the time is the kernel's first
    # touch of the new columns' pages (350 MB for the trial traces), which both cores share
    with ThreadPoolExecutor(max_workers=2) as pool:
        columns = pool.map(lambda name: _long_column(name, parts, lengths), names)
        data.update(zip(names, columns, strict=True))
    return pd.DataFrame(data, copy=False)


def _long_column(name: str, parts: list[dict[str, np.ndarray]], lengths: list[int]) -> np.ndarray:
    """Column ``name`` of :func:`long_frame`: the parts' chunks end to end, NaN where a part
    has none (then it must be floating-point)."""
    chunks = [p.get(name) for p in parts]
    kinds = {c.dtype for c in chunks if c is not None}
    if len(kinds) != 1:
        raise ValueError(f"traces: column {name!r} has the dtypes {sorted(map(str, kinds))}")
    (dtype,) = kinds
    if any(c is None for c in chunks) and dtype.kind != "f":
        raise ValueError(f"traces: column {name!r} ({dtype}) is missing from some cases")
    out = np.empty(sum(lengths), dtype)
    start = 0
    for chunk, n in zip(chunks, lengths, strict=True):
        if chunk is not None and len(chunk) != n:
            raise ValueError(f"traces: column {name!r} has {len(chunk)} rows in a {n}-row case")
        out[start : start + n] = np.nan if chunk is None else chunk
        start += n
    return out


def trials(inputs: dict, params: dict, ctx) -> dict[str, pd.DataFrame]:
    """Run the campaign through the executor and split the results.

    Outputs: ``traces`` (every sample of every case; ``est_*`` columns NaN where a controller
    has no such estimate), ``compute_times`` (the measured ``compute_ns`` per step of the
    timed cases, :mod:`workbench.campaign.timing`; an untimed case has no rows: not measured;
    not deterministic) and ``trial_status`` (one row per case: status and reason of a diverged or
    failed trial, ARCHITECTURE: a diverging trial does not crash the run).

    Parameters beside the knobs (``[stages.trials.params]``): ``rig`` (resolved once against
    the project root, :func:`workbench.rigs.load_rig_spec`) and ``rig_overrides``;
    ``controllers`` (workbench keys, keys of ``[[external]]`` tables or
    ``package.module:Factory``); ``timing_reference`` and ``timing_controllers`` (which
    cases get the §4.4 timing pass: every variant on the one reference, the given variants on
    every reference; :mod:`workbench.campaign.timing`; neither given = every case);
    ``external`` (tables ``build``, ``key``, ``label``,
    ``needs``, ``options``: :mod:`workbench.campaign.variants`); ``python_path``
    (directories, relative to the project root, where external modules are found; also in
    the workers); ``options`` (variant key -> user options).
    The metadata of ``trial_status`` records the external variants (``external_variants``,
    :meth:`Variant.to_dict`), so that the report can label them (``catalogue.variant``).

    Per-case caching: with ``ctx.cache_dir`` (the pipeline gives one shared by every sweep
    variant), a case whose key (:func:`workbench.campaign.case_cache.case_key`) is stored
    is not run again; the outputs are the same bytes either way.

    On a bench on the network (``rig`` of ``kind = "network"``): the hardware path
    (:func:`_on_bench`): a stability check of every case first (``bench_check_model``,
    ``bench_force_unstable``), then one trial at a time in real time, never in the pool and
    never from the case cache; ``trial_status`` gets each trial's deadline statistics
    (``bench_*`` columns: ticks, missed ticks, late and lost packets, watchdog trips, the
    miss fraction, the server's clamps, the rig file's flag fraction) and its metadata the
    rig file's bench settings.
    """
    root = Path(ctx.root)
    python_path = tuple(str(root / p) for p in params.get("python_path", []))
    use_python_path(python_path)
    rig = resolve_rig(params, root)
    cases = timed_cases(build_cases(inputs, params, rig, python_path), params)
    results = (
        _on_bench(inputs, params, ctx, cases, rig) if rig.is_hardware else _cached_run(ctx, cases)
    )
    traces, times, status = [], [], []
    traced, timed = [], []
    for case, (trace, row) in zip(cases, results, strict=True):
        status.append(
            {
                "case_id": case.case_id,
                "controller": case.controller,
                "reference": case.reference,
                "label": case.label,
                "status": row["status"],
                "reason": row.get("reason", "") or "",
                "n_steps": int(row.get("n_steps", 0)),
                "options": ", ".join(f"{k}={v!r}" for k, v in _recorded_options(case).items()),
            }
            | {k: v for k, v in row.items() if k.startswith("bench_")}  # on a bench only
        )
        if trace.empty:
            continue
        cols = _columns(trace)
        ns = cols.pop("compute_ns")
        traces.append(cols)
        traced.append(case)
        if case.timed and np.all(ns != NOT_TIMED):  # measured, and asked for
            times.append({"k": cols["k"], "compute_ns": ns})
            timed.append(case.case_id)
    if not traces:
        raise ValueError("trials: no case produced a trace")
    units = TRACE_UNITS | {c: "see controller" for t in traces for c in t if c.startswith("est_")}
    ids = {
        "case_id": [c.case_id for c in traced],
        "controller": [c.controller for c in traced],
        "reference": [c.reference for c in traced],
    }
    out_traces = with_units(long_frame(ids, traces), units, dt_s=float(cases[0].dt_s))
    none = {"k": np.zeros(0, np.int64), "compute_ns": np.zeros(0, np.int64)}  # none timed
    out_times = with_units(
        long_frame({"case_id": timed or [""]}, times or [none]), {"k": "-", "compute_ns": "ns"}
    )
    meta = {"external_variants": ext} if (ext := _external(cases)) else {}
    if rig.is_hardware:  # the rig file's settings and the bench's HELLO reply
        hellos = (t.attrs.get("rig", {}).get("hello") for t, _ in results if not t.empty)
        meta["bench"] = rig.bench.to_dict() | {"hello": next(hellos, None)}
    out_status = with_units(pd.DataFrame(status), {"n_steps": "-"} | BENCH_UNITS, **meta)
    return {"traces": out_traces, "compute_times": out_times, "trial_status": out_status}
