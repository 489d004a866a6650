"""``wb report --compare RUN_A RUN_B``: the command's glue; the comparison is
:mod:`workbench.report.compare`, the page :mod:`workbench.report.compare_page`."""

from __future__ import annotations

from collections.abc import Sequence

import click


def compare(
    run_a: str,
    run_b: str,
    *,
    trials: Sequence[str] = (),
    out_dir: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
) -> None:
    """Compare two runs and write the page; print what changed and where the page is."""
    from workbench.report import compare as cmp
    from workbench.report.compare_page import build_comparison, default_out_dir, write_comparison

    c = build_comparison(
        run_a,
        run_b,
        trials=trials,
        rtol=cmp.DEFAULT_RTOL if rtol is None else rtol,
        atol=cmp.DEFAULT_ATOL_PERCENT if atol is None else atol,
    )
    out = default_out_dir(c) if out_dir is None else out_dir
    md, html = write_comparison(c, out)
    click.echo(f"A = {c.a.label} ({c.a.data_dir}), B = {c.b.label} ({c.b.data_dir})")
    click.echo(f"{len(c.params)} parameter(s) differ" + (":" if c.params else ""))
    for p in c.params:
        click.echo(f"  {p.key}: {p.a!r} -> {p.b!r}")
    moved = cmp.moved_cells(c.table)
    click.echo(
        f"{len(moved)} of {len(c.table)} Table 6.1 cell(s) moved"
        + (": " + ", ".join(f"{v}/{r}" for v, r in moved) if moved else "")
    )
    click.echo(f"{len(c.verdicts)} verdict(s) changed, {len(c.overlays)} overlay figure(s)")
    click.echo(f"wrote {md} and {html}")
