"""``wb view [RUN]``: open a run's rerun recording in the viewer.

No logic here beyond resolving the file and checking that a native viewer can open at all:
:func:`workbench.report.index.resolve_recording` finds it and
:func:`workbench.trace.rerun_sink.open_viewer` starts ``rerun``. The viewer's servers
listen on 127.0.0.1 unless ``--bind`` says otherwise.
"""

from __future__ import annotations

import ipaddress
import os
import sys

import click


def has_display() -> bool:
    """Whether a native window can open: always off Linux, else DISPLAY or WAYLAND_DISPLAY."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _check_bind(ctx, param, value: str) -> str:
    try:
        ipaddress.ip_address(value)
    except ValueError:
        raise click.BadParameter(f"must be an IP address, got {value!r}") from None
    return value


@click.command("view")
@click.argument("run", required=False)
@click.option("--web", is_flag=True, help="Serve the web viewer instead of the native one.")
@click.option(
    "--bind",
    default="127.0.0.1",
    show_default=True,
    callback=_check_bind,
    help="Address the viewer's servers listen on (0.0.0.0: every interface).",
)
@click.option(
    "--port",
    type=click.IntRange(1, 65535),
    default=9876,
    show_default=True,
    help="The viewer's gRPC port.",
)
@click.option(
    "--web-port",
    type=click.IntRange(1, 65535),
    default=9090,
    show_default=True,
    help="The web viewer's HTTP port (with --web).",
)
@click.option(
    "--reports-dir",
    default="reports",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Where the report runs live.",
)
@click.option("--print-path", is_flag=True, help="Only print the resolved .rrd path.")
def view(
    run: str | None,
    web: bool,
    bind: str,
    port: int,
    web_port: int,
    reports_dir: str,
    print_path: bool,
) -> None:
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
    if not web and not has_display():
        raise click.ClickException(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset): use `wb view --web` to "
            "serve the viewer to a browser"
        )
    from workbench.trace.rerun_sink import open_viewer

    where = f"http://{bind}:{web_port}" if web else "a native window"
    click.echo(f"opening {path} in {where}")
    raise SystemExit(open_viewer(path, web=web, bind=bind, ports=(port, web_port)))
