"""``wb view [RUN]``: open a run's rerun recording in the viewer.

No logic here beyond resolving the file: :func:`workbench.report.index.resolve_recording`
finds it and :func:`workbench.trace.rerun_sink.open_viewer` starts ``rerun``.
"""

from __future__ import annotations

import click


@click.command("view")
@click.argument("run", required=False)
@click.option("--web", is_flag=True, help="Serve the web viewer instead of the native one.")
@click.option(
    "--reports-dir",
    default="reports",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Where the report runs live.",
)
@click.option("--print-path", is_flag=True, help="Only print the resolved .rrd path.")
def view(run: str | None, web: bool, reports_dir: str, print_path: bool) -> None:
    """Open RUN's recording.rrd in the rerun viewer.

    RUN is a run name under REPORTS_DIR, a run directory, or an .rrd file; it defaults to
    the most recent reports/<run>/recording.rrd.
    """
    from workbench.report.index import resolve_recording

    try:
        path = resolve_recording(run, reports_dir=reports_dir)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    if print_path:
        click.echo(str(path))
        return
    from workbench.trace.rerun_sink import open_viewer

    click.echo(f"opening {path}")
    raise SystemExit(open_viewer(path, web=web))
