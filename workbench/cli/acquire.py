"""``wb acquire``: record an identification excitation on a rig, or import a measured file.

No logic of its own: it calls :mod:`workbench.rigs.acquire` and :mod:`workbench.rigs.importer`
and writes the result atomically (temp file + ``os.replace``) with the metadata in the
Parquet schema. Any problem prints one ``error: ...`` line and exits non-zero; nothing is
written then.
"""

from __future__ import annotations

import click


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _bench_options(offset_V, limits_V, max_bytes) -> dict:
    """The import keywords given on the command line (absent ones keep the defaults)."""
    kw: dict = {}
    if offset_V is not None:
        kw["offset_V"] = offset_V
    if limits_V is not None:
        parts = limits_V.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            kw["limits_V"] = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise ValueError(
                f"limits_V: --limits-V needs LO,HI in volts, got {limits_V!r}"
            ) from None
    if max_bytes is not None:
        kw["max_bytes"] = max_bytes
    return kw


@click.command("acquire")
@click.option(
    "--rig",
    "rig_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Rig file (TOML): the simulated bench, a bench on the network (kind = 'network', "
    "e.g. hw/bench-network.toml: a measurement, Ctrl-C sends it to its safe voltage), or a "
    "model rig (kind = 'model', from wb identify --rig-out) [default: hw/pft1110-sim.toml].",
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
@click.option("--time-col", default=None, help="Time column (--from) [default: t_s or t_<unit>].")
@click.option("--u-col", default=None, help="Command column (--from) [default: u_V or u_<unit>].")
@click.option(
    "--y-col", default=None, help="Displacement column (--from) [default: y_um or y_<unit>]."
)
@click.option(
    "--time-unit",
    type=click.Choice(["s", "ms"]),
    default=None,
    help="Unit of a time column whose name has no unit suffix [default: s].",
)
@click.option(
    "--y-unit",
    type=click.Choice(["um", "mm", "m"]),
    default=None,
    help="Unit of a displacement column whose name has no unit suffix [default: um].",
)
@click.option(
    "--u-unit",
    type=click.Choice(["V", "mV"]),
    default=None,
    help="Unit of a command column whose name has no unit suffix [default: V].",
)
@click.option("--no-header", is_flag=True, help="The file has no header row (use --columns).")
@click.option(
    "--columns",
    default=None,
    help="One name per file column, '-' to skip one, e.g. -,t_s,y_um,u_V.",
)
@click.option(
    "--offset-V",
    "offset_V",
    type=float,
    default=None,
    help="Driver offset of the measuring bench, V [default: 30, thesis §2.4].",
)
@click.option(
    "--limits-V",
    "limits_V",
    default=None,
    metavar="LO,HI",
    help="Absolute drive limits of the bench, V; rows at or beyond are flagged clipped "
    "[default: 0,150, Table 1.1].",
)
@click.option(
    "--max-bytes",
    type=int,
    default=None,
    help="Largest file read, bytes [default: 268435456].",
)
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    required=True,
    help="Output Parquet file (t_s, u_V, v_abs_V, y_um, clipped).",
)
def acquire(
    rig_file,
    which,
    seed,
    from_file,
    time_col,
    u_col,
    y_col,
    time_unit,
    y_unit,
    u_unit,
    no_header,
    columns,
    offset_V,
    limits_V,
    max_bytes,
    out,
) -> None:
    """Acquire identification data from a rig (--rig/--signal) or a file (--from)."""
    from workbench.rigs.acquire import acquire_from_rig_file, write_acquisition
    from workbench.rigs.guarded import BenchAbort

    try:
        if from_file is not None:
            if which is not None or rig_file is not None:
                raise ValueError("from: --from cannot be combined with --rig or --signal")
            from workbench.rigs.importer import check_output_path, import_measured

            check_output_path(from_file, out)
            df, meta = import_measured(
                from_file,
                time_col=time_col,
                u_col=u_col,
                y_col=y_col,
                time_unit=time_unit,
                y_unit=y_unit,
                u_unit=u_unit,
                header=not no_header,
                columns=columns,
                **_bench_options(offset_V, limits_V, max_bytes),
            )
        else:
            import_only = {
                "--no-header": no_header,
                "--columns": columns is not None,
                "--offset-V": offset_V is not None,
                "--limits-V": limits_V is not None,
                "--max-bytes": max_bytes is not None,
            }
            used = [k for k, v in import_only.items() if v]
            if used:
                raise ValueError(f"from: {', '.join(used)} only apply with --from FILE")
            if which is None:
                raise ValueError("signal: give --signal pi|arx (or --from FILE to import)")
            df, meta = acquire_from_rig_file(rig_file, which, seed=seed)
        write_acquisition(out, df, meta)
    except (ValueError, OSError, BenchAbort) as exc:
        raise click.ClickException(_one_line(exc)) from None
    n_clip = int(df["clipped"].sum())
    dt = meta.get("dt_s", meta.get("signal", {}).get("dt_s"))
    click.echo(f"wrote {out}: {len(df)} samples, dt {dt:.6g} s, {n_clip} clipped")
