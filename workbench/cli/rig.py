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
@click.option(
    "--session-timeout",
    type=float,
    default=10.0,
    show_default=True,
    help="Seconds of silence after which the owner's session expires.",
)
@click.option(
    "--log",
    "log_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also append the event log to this file (it always goes to stderr).",
)
@click.option("--duration", type=float, default=None, help="Stop after this many seconds.")
@click.option(
    "--idle-exit", type=float, default=None, help="Stop after this many seconds without messages."
)
def serve(
    rig_file,
    host,
    port,
    transport,
    watchdog_periods,
    session_timeout,
    log_file,
    duration,
    idle_exit,
) -> None:
    """Serve the rig on 127.0.0.1, paced in real time at its sample period, to one session.

    Simulated rigs only (the simulated bench or a model rig): a network rig file
    (kind = "network") is refused with one line.

    Events (start, session open and close, watchdog trips, dropped foreign or malformed
    traffic) are logged one line each to stderr, and to ``--log FILE`` if given.
    """
    from workbench.rigs import load_rig_spec
    from workbench.rigs.net import EventLog, RigServer
    from workbench.rigs.sim import DEFAULT_RIG_FILE

    log_stream = None
    try:
        spec = load_rig_spec(rig_file or DEFAULT_RIG_FILE)
        if spec.is_hardware:
            raise ValueError(
                f"rig: {spec.source} is a bench on the network (kind = 'network'): "
                "`wb rig serve` serves simulated rigs only; run the bench's own server "
                "(hw/bench-server)"
            )
        bench = spec.build()
        if log_file is not None:
            try:
                log_stream = open(log_file, "a", encoding="utf-8")  # noqa: SIM115 (closed below)
            except OSError as exc:
                raise ValueError(f"log: cannot open {log_file!r}: {exc.strerror}") from None
        log = EventLog((sys.stderr,) if log_stream is None else (sys.stderr, log_stream))
        server = RigServer(
            bench,
            host=host,
            port=port,
            transport=transport,
            watchdog_periods=watchdog_periods,
            session_timeout_s=session_timeout,
            max_duration_s=duration,
            idle_exit_s=idle_exit,
            log=log,
        )
    except (ValueError, OSError) as exc:
        if log_stream is not None:
            log_stream.close()
        raise click.ClickException(" ".join(str(exc).split())) from None
    h, p = server.address
    click.echo(
        f"serving {bench.params.name} on {transport}://{h}:{p} "
        f"(dt {bench.dt_s} s, watchdog {watchdog_periods} periods, "
        f"session timeout {session_timeout} s)"
    )
    sys.stdout.flush()
    # SIGTERM ends the loop cleanly too, so the rig is left at its safe voltage
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    try:
        stats = server.serve()
    except KeyboardInterrupt:
        stats = server.final_stats or server.stats.as_dict()
    finally:
        if log_stream is not None:
            log_stream.close()
    click.echo("stopped: " + json.dumps(stats))
