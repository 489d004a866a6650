"""``wb cache push|pull|gc|list``: share built stages through a content-addressed store.

A LOCATION is a directory (a shared mount) or, with the ``cache`` extra, an fsspec URL; the
default is ``$WB_CACHE_STORE``. ``gc`` and ``list`` default to the local run cache
(``data/<pipeline>/.store``). See docs/pipeline.md, "Cache stores".
"""

from __future__ import annotations

import os
import sys
import time

import click

from workbench.cli import ERROR_PREFIX
from workbench.cli.pipeline import (
    EXIT_FAILED,
    _load,
    _make_executor,
    common_options,
    executor_options,
    handle_errors,
)

ENV_STORE = "WB_CACHE_STORE"


def _location(given: str | None, option: str) -> str:
    loc = given or os.environ.get(ENV_STORE)
    if not loc:
        raise click.UsageError(f"give {option} LOCATION (a directory or URL) or set ${ENV_STORE}")
    return loc


def _store_option(name: str, help_text: str):
    return click.option(name, "location", metavar="LOCATION", default=None, help=help_text)


@click.group("cache")
def cache() -> None:
    """Share built stages through a cache store (a directory or an fsspec URL).

    Entries are keyed by each stage's cache key (code, parameters, inputs, dependency files,
    and the Python, numpy, numba and pyarrow versions), and every fetched file is checked
    against its sha256 before it is used.
    """


@cache.command("push")
@click.argument("targets", nargs=-1, metavar="[all|STAGE]...")
@_store_option("--to", f"Store to push to (default ${ENV_STORE}).")
@common_options
@handle_errors
def push(targets, location, config, overrides, lock_timeout, debug):
    """Push every fresh stage (and what it needs) to a store; a stale one is not pushed.

    Each stage says `pushed`, `exists` (the store has its key already) or why it was not
    pushed. Exit 1 if a stage was stale or refused.
    """
    from workbench.pipeline import Runner

    loc = _location(location, "--to")
    p = _load(config, overrides)
    rows = Runner(p).push(loc, targets or ["all"])
    width = max(len(s) for s, _ in rows)
    for stage, outcome in rows:
        click.echo(f"  {stage:<{width}}  {outcome}")
    n = {k: sum(o == k for _, o in rows) for k in ("pushed", "exists")}
    bad = len(rows) - n["pushed"] - n["exists"]
    click.echo(f"{n['pushed']} pushed, {n['exists']} exist, {bad} not pushed to {loc}")
    if bad:
        sys.exit(EXIT_FAILED)


@cache.command("pull")
@click.argument("targets", nargs=-1, metavar="[all|STAGE]...")
@_store_option("--from", f"Store to fetch from (default ${ENV_STORE}).")
@executor_options
@common_options
@handle_errors
def pull(
    targets, location, executor, jobs, scheduler, quiet, config, overrides, lock_timeout, debug
):
    """Fetch every stage whose key the store holds; run none.

    Each stage says `cached`, `fetched`, `not in any store` or `skipped` (an input is in no
    store). Exit 1 unless every stage is cached or fetched.
    """
    from workbench.pipeline import Reporter, Runner

    loc = _location(location, "--from")
    p = _load(config, overrides)
    with _make_executor(executor, jobs, scheduler) as ex:
        runner = Runner(
            p, ex, Reporter(quiet=quiet), lock_timeout, cache_from=[loc], fetch_only=True
        )
        res = runner.run(targets or ["all"])
    if res.missing:
        click.echo(f"{ERROR_PREFIX}{len(res.missing)} stage(s) not in {loc}", err=True)
        sys.exit(EXIT_FAILED)


@cache.command("gc")
@_store_option("--store", "Store to collect (default: the pipeline's run cache).")
@click.option("--keep-last", type=int, default=None, metavar="N",
              help="Keep the N most recently pushed entries of each stage.")  # fmt: skip
@click.option("--older-than", default=None, metavar="AGE",
              help="Remove entries pushed more than AGE ago (30d, 12h, 45m, 90s).")  # fmt: skip
@click.option("--dry-run", is_flag=True, help="Say what would be removed; remove nothing.")
@common_options
@handle_errors
def gc(location, keep_last, older_than, dry_run, config, overrides, lock_timeout, debug):
    """Remove entries by count (--keep-last) or age (--older-than).

    A kept entry also keeps the entries it was built from (those whose outputs are its
    inputs), so no kept entry becomes unreachable.
    """
    from workbench.pipeline.cache_gc import collect_garbage, parse_age
    from workbench.pipeline.cache_store import open_store

    age = parse_age(older_than) if older_than is not None else None
    store = open_store(location or _run_cache(config, overrides))
    res = collect_garbage(store, keep_last, age, dry_run)
    verb = "would remove" if dry_run else "removed"
    for r in res.removed:
        click.echo(f"  {verb} {r.key[:12]}  {r.pipeline}.{r.stage}  {_age(r.pushed_at)}")
    for key, why in res.broken:
        click.echo(f"  {verb} {key[:12]}  (refused: {why})")
    for key, why in res.skipped:
        click.echo(f"  left {key[:12]}  ({why})")
    size = sum(r.size for r in res.removed) / 1e6
    click.echo(
        f"{verb} {len(res.removed) + len(res.broken)} entr(y/ies) ({size:.1f} MB),"
        f" kept {len(res.kept)} in {store.label}"
    )


@cache.command("list")
@_store_option("--store", "Store to list (default: the pipeline's run cache).")
@common_options
@handle_errors
def list_entries(location, config, overrides, lock_timeout, debug):
    """List a store's entries: key, stage, size, age, and where timings were measured."""
    from workbench.pipeline.cache_store import open_store

    store = open_store(location or _run_cache(config, overrides))
    records, bad = store.records()
    for r in sorted(records, key=lambda r: (r.pipeline, r.stage, -r.pushed_at)):
        m = r.measured_on or {}
        where = f"  measured on {m['description']}" if m.get("description") else ""
        click.echo(
            f"  {r.key[:12]}  {r.pipeline}.{r.stage:<10}  {r.size / 1e6:8.1f} MB"
            f"  {_age(r.pushed_at)}{where}"
        )
    for key, why in bad:
        click.echo(f"  {key[:12]}  unusable: {why}")
    click.echo(f"{len(records)} entr(y/ies) in {store.label}")


def _run_cache(config, overrides) -> str:
    from workbench.pipeline.runner import RUN_CACHE_DIR

    return str(_load(config, overrides).data_dir / RUN_CACHE_DIR)


def _age(t: float) -> str:
    s = max(0.0, time.time() - t)
    for unit, n in (("d", 86400), ("h", 3600), ("m", 60)):
        if s >= n:
            return f"{s / n:.0f}{unit} ago"
    return f"{s:.0f}s ago"
