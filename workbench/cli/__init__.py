"""The ``wb`` command line. Click commands only: every command calls into the library.

Each command group lives in its own module here; heavy imports happen inside the command
functions so that ``wb --help`` stays fast.
"""

from __future__ import annotations

import errno
import importlib
import os
import sys
from pathlib import Path

import click

#: command name -> "module:attribute" of a click command, imported on first use.
_COMMANDS: dict[str, str] = {
    "pipeline": "workbench.cli.pipeline:pipeline",
    "status": "workbench.cli.pipeline:status",
    "clean": "workbench.cli.pipeline:clean",
    "sweep": "workbench.cli.pipeline:sweep",
    "report": "workbench.cli.pipeline:report",
    "acquire": "workbench.cli.acquire:acquire",
    "identify": "workbench.cli.identify:identify",
    "rig": "workbench.cli.rig:rig",
    "view": "workbench.cli.view:view",
    "cache": "workbench.cli.cache:cache",
}


#: The one prefix of an error line on stderr, for every command (click's usage errors too).
ERROR_PREFIX = "error: "


def show_error(exc: click.ClickException) -> None:
    """Print a click error as :data:`ERROR_PREFIX` and one line (a usage error first shows the
    command's usage and the help hint, as click does). ``wb`` alone is not an error: it shows
    the help, as click does."""
    if isinstance(exc, click.exceptions.NoArgsIsHelpError):
        exc.show()
        return
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and ctx is not None:
        hint = ""
        if ctx.command.get_help_option(ctx) is not None:
            hint = f"Try '{ctx.command_path} {max(ctx.help_option_names, key=len)}' for help.\n"
        click.echo(f"{ctx.get_usage()}\n{hint}", err=True, color=ctx.color)
    click.echo(f"{ERROR_PREFIX}{' '.join(exc.format_message().split())}", err=True)


#: The thread-count settings of the BLAS libraries numpy and scipy may be built with.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    """Give ``wb`` and the worker processes it starts one BLAS thread each, where the user set
    no count: the workbench's parallelism is its process pool (one worker per core), and
    BLAS threads on top of it oversubscribe the cores. On this project's 2-core machine a
    15000 x 20 least-squares solve took 0.2 s with OpenBLAS's 2 threads while another
    process was busy, 0.003-0.008 s with one. Applies to numpy imported after it (``wb``
    imports it only in the commands that need it) and to every process started after it."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


#: Arrow's allocator setting (read when Arrow first allocates).
ARROW_POOL_VARIABLE = "ARROW_DEFAULT_MEMORY_POOL"


def system_arrow_allocator() -> None:
    """Have Arrow (Parquet encoding and decoding, the pandas conversions) allocate with the C
    library's malloc in ``wb`` and the worker processes it starts, where the user chose no
    allocator. pyarrow's default, mimalloc, hands freed memory back to the kernel within
    milliseconds, and the next allocation faults every page in again: on this project's
    2-core virtual machine, where a first touch of a page is slow, encoding the trial traces
    (64 MB of Parquet) took 1.5-1.6 s with mimalloc and 0.4 s with the system allocator (or
    jemalloc); in alternating cold runs of ``wb pipeline all`` the trials stage took 5.9 s
    against 3.3 s (medians of 3, the same session; ``benchmarks/bench_pipeline.py`` measures
    the pipeline it gives)."""
    os.environ.setdefault(ARROW_POOL_VARIABLE, "system")


class _LazyGroup(click.Group):
    """A click group whose subcommands are imported only when they are used, that suggests a
    close command name for a mistyped one, and prints every error with :data:`ERROR_PREFIX`."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(_COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = _COMMANDS.get(cmd_name)
        if target is None:
            return None
        module_name, attr = target.split(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:  # a command whose module is not built yet
            if exc.name == module_name:
                return None
            raise
        return getattr(module, attr)

    def resolve_command(self, ctx: click.Context, args: list[str]):
        try:
            return super().resolve_command(ctx, args)
        except click.exceptions.NoSuchCommand as exc:
            # click looks for close names in self.commands, which a lazy group leaves empty.
            raise click.exceptions.NoSuchCommand(
                exc.command_name, possibilities=self.list_commands(ctx), ctx=ctx
            ) from None

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """As click's, with errors shown by :func:`show_error` (one prefix for every path),
        one BLAS thread per process and Arrow on the system allocator unless the environment
        says otherwise (:func:`one_blas_thread`, :func:`system_arrow_allocator`)."""
        one_blas_thread()
        system_arrow_allocator()
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, **extra)
        except click.ClickException as exc:
            show_error(exc)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo(f"{ERROR_PREFIX}aborted", err=True)
            sys.exit(1)
        except OSError as exc:
            if exc.errno != errno.EPIPE:
                raise
            sys.exit(1)  # the reader of stdout went away (`wb ... | head`)
        # Not standalone, click returns ctx.exit()'s code, or the command's return value (None).
        sys.exit(rv if isinstance(rv, int) else 0)


def version_text(code_dir: str | Path | None = None) -> str:
    """``piezo-workbench 0.1.0 (commit <sha>, dirty)`` when the code in ``code_dir`` (default:
    the ``workbench`` package) is a git checkout, else ``piezo-workbench 0.1.0``. The commit
    and "dirty" are the report's (:func:`workbench.report.provenance.git_state`)."""
    from workbench import __version__
    from workbench.report.provenance import git_state

    here = Path(code_dir) if code_dir is not None else Path(__file__).resolve().parents[1]
    commit, dirty = git_state(here)
    tail = f" (commit {commit}{', dirty' if dirty else ''})" if commit else ""
    return f"piezo-workbench {__version__}{tail}"


def _print_version(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if not value or ctx.resilient_parsing:
        return
    click.echo(version_text())
    ctx.exit()


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_version,
    help="Show the package version (and the git commit, from a checkout) and exit.",
)
def main() -> None:
    """Piezo-actuator control workbench.

    Reproduces the thesis "Precision Control of Piezo Electric Actuator" (Tran Vu Minh, 2015):
    PI hysteresis model and inverse, ARX model, pseudo Bouc-Wen model, and the five
    controllers of Table 6.1, on a simulated PFT-1110 bench by default.

    Start with `wb pipeline all`. `python -m workbench` is the same command.
    """
