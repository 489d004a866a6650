"""``wb acquire``: record an identification excitation on a rig, or import a measured file.

No logic of its own: it calls :mod:`workbench.rigs.acquire` and :mod:`workbench.rigs.importer`
and writes the result atomically (temp file + ``os.replace``) with the metadata in the
Parquet schema. Any problem prints one ``Error: ...`` line and exits non-zero; nothing is
written then.
"""

from __future__ import annotations

import click


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


@click.command("acquire")
@click.option(
    "--rig",
    "rig_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Rig file (TOML) of the simulated bench [default: hw/pft1110-sim.toml].",
)
@click.option(
    "--signal",
    "which",
    type=click.Choice(["pi", "arx"]),
    default=None,
    help="Excitation: pi (§2.2, 1 ms) or arx (§3.2, 0.5 ms).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Sensor-noise seed.")
@click.option(
    "--from",
    "from_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Import this measured CSV or Parquet file instead of running a rig.",
)
@click.option("--time-col", default="t_s", show_default=True, help="Time column (--from).")
@click.option("--u-col", default="u_V", show_default=True, help="Command column (--from).")
@click.option("--y-col", default="y_um", show_default=True, help="Displacement column (--from).")
@click.option("--time-unit", type=click.Choice(["s", "ms"]), default="s", show_default=True)
@click.option("--y-unit", type=click.Choice(["um", "mm", "m"]), default="um", show_default=True)
@click.option("--u-unit", type=click.Choice(["V", "mV"]), default="V", show_default=True)
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    required=True,
    help="Output Parquet file (t_s, u_V, v_abs_V, y_um, clipped).",
)
def acquire(
    rig_file, which, seed, from_file, time_col, u_col, y_col, time_unit, y_unit, u_unit, out
) -> None:
    """Acquire identification data from a rig (--rig/--signal) or a file (--from)."""
    from workbench.rigs.acquire import acquire_from_rig_file, write_acquisition

    try:
        if from_file is not None:
            if which is not None or rig_file is not None:
                raise ValueError("from: --from cannot be combined with --rig or --signal")
            from workbench.rigs.importer import import_measured

            df, meta = import_measured(
                from_file,
                time_col=time_col,
                u_col=u_col,
                y_col=y_col,
                time_unit=time_unit,
                y_unit=y_unit,
                u_unit=u_unit,
            )
        else:
            if which is None:
                raise ValueError("signal: give --signal pi|arx (or --from FILE to import)")
            df, meta = acquire_from_rig_file(rig_file, which, seed=seed)
        write_acquisition(out, df, meta)
    except (ValueError, OSError) as exc:
        raise click.ClickException(_one_line(exc)) from None
    n_clip = int(df["clipped"].sum())
    dt = meta.get("dt_s", meta.get("signal", {}).get("dt_s"))
    click.echo(f"wrote {out}: {len(df)} samples, dt {dt} s, {n_clip} clipped")
