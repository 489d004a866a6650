"""``wb sweep --from FILE`` with a ``[monte_carlo]`` table: run it, print the bound table."""

from __future__ import annotations

import click
import pandas as pd


def run_and_print(decl, executor, reporter, lock_timeout_s: float, csv_path: str | None) -> None:
    """Run the Monte-Carlo sweep ``decl`` (:func:`workbench.pipeline.monte_carlo.
    run_monte_carlo`) and print, per controller and reference, the error distribution's
    median and 95th percentile and the probability of meeting the bound."""
    from workbench.campaign.monte_carlo import meet_probability
    from workbench.pipeline.monte_carlo import run_monte_carlo

    res = run_monte_carlo(decl, executor, reporter, lock_timeout_s)
    summary = meet_probability(res.table)
    n_cases = res.cases_run + res.cases_cached
    click.echo(
        f"\nmonte_carlo ({n_cases} cases, {len(res.table)} trials; {res.cases_run} cases run, "
        f"{res.cases_cached} from the cache) -> {res.path}"
    )
    with pd.option_context("display.width", 160, "display.max_columns", 30):
        click.echo(summary.to_string(index=False))
    if csv_path:
        res.table.to_csv(csv_path, index=False)
        click.echo(f"wrote {csv_path}")
