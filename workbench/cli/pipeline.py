"""``wb pipeline``, ``wb status``, ``wb clean``, ``wb sweep``, ``wb report``.

Thin click wrappers around :mod:`workbench.pipeline`. Exit codes: 0 success, 1 a stage
failed (bad input or an error inside a stage), an input is missing or a file could not be
written, 2 usage or configuration error (unknown stage, bad ``--set``, broken TOML, a failed
pipeline check), 3 another run holds the lock, 130 interrupted (Ctrl-C), 143 terminated
(SIGTERM). Errors print one line on stderr; ``--debug`` adds the traceback.
"""

from __future__ import annotations

import functools
import os
import sys
import traceback
from pathlib import Path

import click

DEFAULT_CONFIG = "pipelines/thesis.toml"

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_LOCKED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_TERMINATED = 143  # 128 + SIGTERM, as a shell reports a process SIGTERM ended


def find_config(config: str | None) -> Path:
    """``--config`` if given, else ``pipelines/thesis.toml`` here or in a parent directory."""
    from workbench.pipeline import ConfigError

    if config:
        return Path(config)
    env = os.environ.get("WB_CONFIG")
    if env:
        return Path(env)
    here = Path.cwd().resolve()
    for d in (here, *here.parents):
        if (d / DEFAULT_CONFIG).is_file():
            return d / DEFAULT_CONFIG
    raise ConfigError(
        f"config: no {DEFAULT_CONFIG} in {here} or its parents; pass --config FILE.toml"
    )


def _fail(message: str, code: int) -> None:
    from workbench.cli import ERROR_PREFIX

    click.echo(f"{ERROR_PREFIX}{message}", err=True)
    sys.exit(code)


def handle_errors(fn):
    """Turn engine errors into one-line messages and exit codes (tracebacks with --debug)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from workbench.pipeline import PipelineError, StageError, Terminated
        from workbench.pipeline.shutdown import sigterm_raises

        debug = kwargs.get("debug", False) or os.environ.get("WB_DEBUG") == "1"
        try:
            with sigterm_raises():
                return fn(*args, **kwargs)
        except click.exceptions.Exit:
            raise
        except click.ClickException:
            raise
        except Terminated:
            _fail(
                "terminated (SIGTERM); completed stages are kept, nothing half-written is trusted",
                EXIT_TERMINATED,
            )
        except KeyboardInterrupt:
            _fail(
                "interrupted; completed stages are kept, nothing half-written is trusted",
                EXIT_INTERRUPTED,
            )
        except PipelineError as exc:
            if debug:
                cause = exc.cause if isinstance(exc, StageError) else exc
                traceback.print_exception(cause, file=sys.stderr)
            hint = (
                "" if debug or not isinstance(exc, StageError) else " (--debug for the traceback)"
            )
            _fail(f"{exc}{hint}", exc.exit_code)
        except ValueError as exc:  # bad option values caught by the engine (jobs, executor)
            if debug:
                traceback.print_exc()
            _fail(str(exc), EXIT_USAGE)
        except OSError as exc:  # outside the engine's writes (which say which file)
            if debug:
                traceback.print_exc()
            where = f"{exc.filename}: " if exc.filename else ""
            _fail(f"{where}{exc.strerror or exc} [errno {exc.errno}]", EXIT_FAILED)

    return wrapper


def common_options(fn):
    """--config, --set, --debug, --lock-timeout."""
    fn = click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")(fn)
    fn = click.option(
        "--lock-timeout",
        type=float,
        default=60.0,
        show_default=True,
        metavar="SECONDS",
        help="If another run holds the pipeline's lock, wait this long, then give up (exit 3)."
        " 0 refuses at once; negative waits forever.",
    )(fn)
    fn = click.option(
        "--set",
        "overrides",
        multiple=True,
        metavar="KEY=VALUE",
        help="Override a parameter, e.g. --set trials.mrac_gain_scale=2 (STAGE.PARAM[.SUB]=VALUE,"
        " STAGE.seed=N, pipeline.seed=N). The key must exist in the TOML; the value must have"
        " its type. Repeatable.",
    )(fn)
    fn = click.option(
        "--config",
        "config",
        type=click.Path(dir_okay=False),
        default=None,
        help=f"Pipeline declaration (default: {DEFAULT_CONFIG}, searched upwards; or $WB_CONFIG).",
    )(fn)
    return fn


def executor_options(fn):
    """--executor, --jobs, --scheduler, --quiet."""
    fn = click.option("--quiet", "-q", is_flag=True, help="Print only the summary and errors.")(fn)
    fn = click.option(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask scheduler address (tcp://host:8786); implies --executor dask.",
    )(fn)
    fn = click.option(
        "--jobs",
        "-j",
        type=click.IntRange(min=1),
        default=None,
        help="Worker processes for fan-out inside stages (default: all cores).",
    )(fn)
    fn = click.option(
        "--executor",
        type=click.Choice(["local", "dask", "serial"]),
        default="local",
        show_default=True,
        help="Where stages fan out: local process pool, a Dask cluster (LocalCluster unless"
        " --scheduler), or serially in this process. Results are identical.",
    )(fn)
    return fn


def _make_executor(executor: str, jobs: int | None, scheduler: str | None):
    from workbench.pipeline import make_executor

    if scheduler and executor == "local":
        executor = "dask"
    if scheduler and executor != "dask":
        raise click.UsageError("--scheduler needs --executor dask")
    return make_executor(executor, jobs, scheduler)


def _load(config, overrides):
    from workbench.pipeline import load_pipeline

    return load_pipeline(find_config(config), overrides)


@click.command("pipeline")
@click.argument("targets", nargs=-1, metavar="[all|STAGE]...")
@click.option(
    "--force",
    "force",
    multiple=True,
    is_flag=False,
    flag_value="all",
    metavar="[STAGE]",
    help="Re-run STAGE even if cached (alone: every stage in the run). Repeatable. Put"
    " targets before it: `wb pipeline trials --force`.",
)
@click.option(
    "--rerun-connect",
    "rerun_connect",
    metavar="ADDRESS",
    default=None,
    help="Stream each trial's traces live to a running rerun viewer (host:port, default port"
    " 9876) as the trials stage runs them (stages get it as ctx.rerun_connect). A view only:"
    " artifacts and caching are unchanged, so a cached trials stage streams nothing (add"
    " `--force trials`).",
)
@click.option(
    "--cache-from",
    "cache_from",
    multiple=True,
    metavar="LOCATION",
    help="A cache store (directory or fsspec URL) to fetch a stage from when its key is"
    " there, instead of running it; the stage says `fetched`. Repeatable (tried in order).",
)
@click.option(
    "--remeasure",
    "remeasure",
    multiple=True,
    metavar="STAGE",
    help="Drive the bench again for STAGE (its rig file is kind = 'network'): a new"
    " measurement (acquire) or the bench trials again. A kept measurement is otherwise"
    " re-used whatever changed. Repeatable.",
)
@click.option(
    "--yes",
    "-y",
    "yes",
    is_flag=True,
    help="Let every stage that drives a bench and must run do so without asking (no"
    " prompt). Without it, such a stage asks on a terminal and elsewhere does not run.",
)
@executor_options
@common_options
@handle_errors
def pipeline(
    targets,
    force,
    rerun_connect,
    cache_from,
    remeasure,
    yes,
    executor,
    jobs,
    scheduler,
    quiet,
    config,
    overrides,
    lock_timeout,
    debug,
):
    """Build the pipeline's artifacts, re-running only what changed.

    TARGETS are stage names or `all` (the default). A stage re-runs only when its code (every
    module its module imports, transitively, and any declared `code` data package), its
    parameters or seed, an input artifact, a declared dependency file, or one of its own
    outputs (missing or edited) differs from what data/<pipeline>/wb.lock.json recorded;
    otherwise it is `cached`. Each stage prints `ran (why)` or `cached` with its time. The
    pipeline's [[pipeline.checks]] run first.

    \b
    Examples:
      wb pipeline all                       build everything
      wb pipeline trials                    build trials and what it needs
      wb pipeline all --force               rebuild everything
      wb pipeline all --force trials        rebuild trials (and whatever then changes)
      wb pipeline all --set trials.mrac_gain_scale=2 --jobs 4
      wb pipeline all --executor dask --scheduler tcp://10.0.0.5:8786
      wb pipeline all --set acquire.rig=hw/bench-network.toml --remeasure acquire --yes

    \b
    Stages that drive a bench (rig file kind = "network", README "Running on a real
    bench"): an acquisition there is a measurement, kept until --remeasure acquire; bench
    trials run when never built or stale only when asked (--yes, --remeasure trials, or "y"
    at the prompt on a terminal), else their last artifacts are kept and the line says so.

    \b
    Exit codes: 0 ok; 1 a stage failed (one-line message; --debug for the traceback);
    2 bad usage or configuration (a failed pipeline check included); 3 another run holds
    the lock; 130 interrupted; 143 terminated (SIGTERM).
    """
    from workbench.pipeline import Reporter, Runner
    from workbench.pipeline.measurement import MeasurementPolicy

    p = _load(config, overrides)
    reporter = Reporter(quiet=quiet)
    interactive = sys.stdin.isatty() and sys.stdout.isatty()
    bench = MeasurementPolicy(
        frozenset(remeasure),
        yes,
        (lambda q: click.confirm(q, default=False)) if interactive else None,
    )
    with _make_executor(executor, jobs, scheduler) as ex:
        runner = Runner(
            p,
            ex,
            reporter,
            lock_timeout,
            rerun_connect=rerun_connect,
            cache_from=cache_from,
            measurements=bench,
        )
        runner.run(targets or ["all"], list(force))


@click.command("status")
@click.argument("targets", nargs=-1, metavar="[all|STAGE]...")
@click.option(
    "--check",
    is_flag=True,
    help="Also import every stage function and check its signature (exit 2 if one is wrong),"
    " and exit with status 1 if anything is stale.",
)
@common_options
@handle_errors
def status(targets, check, config, overrides, lock_timeout, debug):
    """Show which stages are fresh and which are stale, and why (changes nothing).

    Without --check no stage module is imported: the code hashes come from reading the
    sources.
    """
    from workbench.pipeline import Runner

    p = _load(config, overrides)
    if check:
        p.check_functions()
    rows = Runner(p).status(targets or ["all"])
    width = max(len(r.name) for r in rows)
    for r in rows:
        state = (r.note or "fresh") if r.fresh else f"stale ({'; '.join(r.reasons)})"
        click.echo(f"  {r.name:<{width}}  {state}")
    n_stale = sum(not r.fresh for r in rows)
    click.echo(f"{len(rows) - n_stale} fresh, {n_stale} stale ({p.data_dir})")
    if check and n_stale:
        sys.exit(EXIT_FAILED)


@click.command("clean")
@click.argument("stages", nargs=-1, metavar="[STAGE]...")
@click.option(
    "--all",
    "everything",
    is_flag=True,
    help="The whole store (the default when no STAGE is given): every stage, the sweeps and"
    " the manifest itself.",
)
@common_options
@handle_errors
def clean(stages, everything, config, overrides, lock_timeout, debug):
    """Delete what the pipeline built: artifacts, tracked report files, manifest entries.

    With STAGE names, only those stages (their readers become stale). Without, or with
    --all, the whole store of the pipeline (sweeps included) and the files the stages wrote.
    Only files the manifest says the pipeline wrote are removed (and the store's own
    artifact paths when the manifest is unusable): other files in the same directories stay.
    """
    from workbench.pipeline import Reporter, clean_pipeline

    if everything and stages:
        raise click.UsageError("give STAGE names or --all, not both")
    p = _load(config, overrides)
    removed = clean_pipeline(p, stages, Reporter(), lock_timeout)
    click.echo(f"removed {len(removed)} file(s) from {p.name}")


#: Rows of each collected table that ``wb sweep`` prints (the Parquet file has them all).
SWEEP_ROWS_SHOWN = 200


@click.command("sweep")
@click.option(
    "--from",
    "from_file",
    type=click.Path(dir_okay=False),
    default=None,
    metavar="FILE",
    help="A sweep declaration (TOML: [sweep], [grid], [sample] or [monte_carlo], [rig]), e.g."
    " pipelines/sweeps/mrac_sensitivity.toml. Its pipeline replaces --config.",
)
@click.option(
    "--grid",
    "grid",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="Values of one parameter (keys as for --set), e.g. trials.mrac_gain_scale=0.5,1,2."
    " Several --grid options form a Cartesian product.",
)
@click.option(
    "--until",
    default=None,
    metavar="STAGE",
    help="Last stage each variant runs (default: [sweep].until, else the producer of"
    " the collected artifacts).",
)
@click.option(
    "--collect",
    multiple=True,
    metavar="ARTIFACT",
    help="Artifact(s) to concatenate across variants (default: [sweep].collect).",
)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the (first) collected table as CSV.",
)
@executor_options
@common_options
@handle_errors
def sweep(
    from_file,
    grid,
    until,
    collect,
    csv_path,
    executor,
    jobs,
    scheduler,
    quiet,
    config,
    overrides,
    lock_timeout,
    debug,
):
    """Run a sweep through the pipeline and stack the results in one table.

    A sweep is a grid (--grid, or [grid] in a --from file) or sampled distributions
    ([sample] in a --from file: uniform, log-uniform, normal with bounds; n and a seed), with
    optional rig overrides (rig.<field> keys, [rig]). Each variant is the declaration with
    its values set, run up to --until in its own store (data/<pipeline>/sweeps/<id>/);
    stages no variant touches are built once and shared. The collected artifacts get one
    leading column per swept key and are written to
    data/<pipeline>/sweeps/sweep-<id>/<artifact>.parquet. A [monte_carlo] declaration
    runs the campaign on N drawn rigs with the nominal models instead (chunks per worker,
    finished cases cached: an interrupted sweep resumes) and writes one row per case,
    controller and reference to data/<pipeline>/sweeps/<name>/monte_carlo.parquet.

    \b
    Examples:
      wb sweep --grid trials.mrac_gain_scale=0.5,1,2
      wb sweep --from pipelines/sweeps/mrac_sensitivity.toml --csv mrac.csv
      wb sweep --from pipelines/sweeps/monte_carlo.toml --executor dask
    """
    import pandas as pd

    from workbench.pipeline import Reporter
    from workbench.pipeline.errors import ConfigError
    from workbench.pipeline.sweep import grid_declaration, parse_sweep, run_declaration

    if (from_file is None) == (not grid):
        raise ConfigError("sweep: give either --from FILE or at least one --grid KEY=V1,V2,...")
    if from_file is not None:
        decl = parse_sweep(from_file, overrides)
        decl.collect = tuple(collect) or decl.collect
        decl.until = until or decl.until
    else:
        decl = grid_declaration(find_config(config), grid, overrides, collect or None, until)
    reporter = Reporter(quiet=quiet)
    if decl.monte_carlo is not None:
        from workbench.cli.monte_carlo import run_and_print

        if until or collect:
            raise ConfigError("sweep: --until and --collect do not apply to a [monte_carlo] sweep")

        with _make_executor(executor, jobs, scheduler) as ex:
            run_and_print(decl, ex, reporter, lock_timeout, csv_path)
        return
    with _make_executor(executor, jobs, scheduler) as ex:
        res = run_declaration(decl, ex, reporter, lock_timeout)
    with pd.option_context("display.width", 160, "display.max_columns", 30):
        for name, table in res.tables.items():
            click.echo(f"\n{name} ({len(res.variants)} variants) -> {res.paths[name]}")
            click.echo(table.head(SWEEP_ROWS_SHOWN).to_string(index=False))
            if len(table) > SWEEP_ROWS_SHOWN:  # a traces table has ~1e5 rows per variant
                click.echo(f"... {len(table) - SWEEP_ROWS_SHOWN} more rows in {res.paths[name]}")
    if csv_path:
        first = next(iter(res.tables.values()))
        first.to_csv(csv_path, index=False)
        click.echo(f"wrote {csv_path}")


@click.command("report")
@click.option(
    "--compare",
    "compare_runs",
    nargs=2,
    type=click.Path(file_okay=False),
    default=None,
    metavar="RUN_A RUN_B",
    help="Compare two runs instead of building the report: two data folders (data/<pipeline>)"
    " or report folders (reports/<pipeline>), e.g. of two clones. Writes a page with the"
    " parameters that differ, Table 6.1's deltas, the verdicts that changed and overlay"
    " figures.",
)
@click.option(
    "--trial",
    "trials",
    multiple=True,
    metavar="VARIANT/REFERENCE",
    help="With --compare: a trial to overlay, e.g. mrac/yd1. Repeatable (default: the Table"
    " 6.1 cells that moved).",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="With --compare: the output folder (default: reports/compare-<A>-<B>).",
)
@click.option(
    "--rtol",
    type=float,
    default=None,
    help="With --compare: a Table 6.1 cell moved when |B - A| > atol + rtol * max(|A|, |B|)"
    " (default 1e-6).",
)
@click.option(
    "--atol",
    type=float,
    default=None,
    metavar="PERCENT",
    help="With --compare: the absolute part of that tolerance, percentage points (default 1e-9).",
)
@executor_options
@common_options
@handle_errors
def report(
    compare_runs,
    trials,
    out_dir,
    rtol,
    atol,
    executor,
    jobs,
    scheduler,
    quiet,
    config,
    overrides,
    lock_timeout,
    debug,
):
    """Build only the report stage, from the artifacts already in the store; or, with
    --compare, compare two runs.

    Upstream stages are not re-run (a note says if they are stale); a missing or damaged
    input is an error that names the stage to build. The report stage is
    [pipeline].report_stage (default `report`).

    \b
    Examples:
      wb report
      wb report --compare ../clone-a/data/thesis data/thesis
      wb report --compare data/thesis /tmp/run2/data/thesis --trial mrac/yd1 --out /tmp/cmp
    """
    from workbench.pipeline import ConfigError, Reporter, Runner

    if compare_runs is None:
        given = [n for n, v in (("--trial", trials), ("--out", out_dir), ("--rtol", rtol),
                                ("--atol", atol)) if v]  # fmt: skip
        if given:
            raise click.UsageError(f"{given[0]} needs --compare RUN_A RUN_B")
    else:
        from workbench.cli.compare import compare

        compare(*compare_runs, trials=trials, out_dir=out_dir, rtol=rtol, atol=atol)
        return
    p = _load(config, overrides)
    if p.report_stage not in p.stages:
        raise ConfigError(f"report: the pipeline has no stage {p.report_stage!r}")
    with _make_executor(executor, jobs, scheduler) as ex:
        Runner(p, ex, Reporter(quiet=quiet), lock_timeout).run([p.report_stage], only=True)
