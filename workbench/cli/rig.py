"""``wb rig``: serve a rig on loopback (the network rig, hw/README.md).

No logic of its own: builds the rig from its file and runs :class:`workbench.rigs.net.RigServer`.
"""

from __future__ import annotations

import json
import signal
import sys

import click


@click.group("rig")
def rig() -> None:
    """Rig tools: serve a rig over the bench protocol (hw/README.md)."""


@rig.command("serve")
@click.option(
    "--rig",
    "rig_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Rig file (TOML) [default: hw/pft1110-sim.toml, the simulated PFT-1110].",
)
@click.option("--host", default="127.0.0.1", show_default=True, help="Loopback only.")
@click.option(
    "--port", type=int, default=47110, show_default=True, help="Port (0 picks a free one)."
)
@click.option("--transport", type=click.Choice(["udp", "tcp"]), default="udp", show_default=True)
@click.option(
    "--watchdog-periods",
    type=int,
    default=20,
    show_default=True,
    help="Missed sample periods before the safe voltage is driven.",
)
@click.option("--duration", type=float, default=None, help="Stop after this many seconds.")
@click.option(
    "--idle-exit", type=float, default=None, help="Stop after this many seconds without messages."
)
def serve(rig_file, host, port, transport, watchdog_periods, duration, idle_exit) -> None:
    """Serve the rig on 127.0.0.1, paced in real time at its sample period."""
    from workbench.rigs import load_rig
    from workbench.rigs.net import RigServer
    from workbench.rigs.sim import DEFAULT_RIG_FILE

    try:
        bench = load_rig(rig_file or DEFAULT_RIG_FILE)
        server = RigServer(
            bench,
            host=host,
            port=port,
            transport=transport,
            watchdog_periods=watchdog_periods,
            max_duration_s=duration,
            idle_exit_s=idle_exit,
        )
    except (ValueError, OSError) as exc:
        raise click.ClickException(" ".join(str(exc).split())) from None
    h, p = server.address
    click.echo(
        f"serving {bench.params.name} on {transport}://{h}:{p} "
        f"(dt {bench.dt_s} s, watchdog {watchdog_periods} periods)"
    )
    sys.stdout.flush()
    # SIGTERM ends the loop cleanly too, so the rig is left at its safe voltage
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    try:
        stats = server.serve()
    except KeyboardInterrupt:
        stats = server.final_stats or server.stats.as_dict()
    click.echo("stopped: " + json.dumps(stats))
