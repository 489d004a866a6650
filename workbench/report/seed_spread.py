"""Table 6.1 at the derived point and both ends of its evidence interval (issue 10).

The derived point is this run's own seeds stage (:mod:`workbench.stages.seeds`) on the
default rig ``hw/pft1110-sim.toml``. The sweep ``pipelines/sweeps/table_6_1_ends.toml``
(``wb sweep --from ...``) runs the pipeline up to the seeds stage on the two corners of the
evidence interval and collects their ``table_6_1_seeds`` (each thesis cell's median and
min–max over five trial seeds) in :data:`RESULT`. The report stage names that file in
``optional_path_params`` (its ``seed_spread`` parameter). When it exists,
:func:`seed_spread_section` shows one Table 6.1 grid per rig (the report's one rule,
:func:`workbench.report.grid_tables.table_6_1_grid`, on the median) with the count of cells
within ×2 and MRAC's ratios, and writes ``tables/table_6_1_ends.{csv,md}``; otherwise the
section names :data:`COMMAND`.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from workbench.report.claims import THESIS_ROWS, cell_verdict
from workbench.report.document import Link, Paragraph, Section
from workbench.report.grid_tables import FACTOR, table_6_1_grid
from workbench.report.table_files import write_table
from workbench.report.vocabulary import sort_cases

#: The sweep declaration.
SWEEP_FILE = "pipelines/sweeps/table_6_1_ends.toml"
#: What the report reads (the sweep's ``[sweep] name`` directory in the thesis store).
RESULT = "data/thesis/sweeps/table_6_1_ends/table_6_1_seeds.parquet"
#: The command that builds :data:`RESULT`.
COMMAND = f"wb sweep --from {SWEEP_FILE}"
#: The sweep's rig column (the label of its ``[grid.rig]`` axis) and the rigs in order.
RIG_COLUMN = "rig"
RIGS = ("derived", "fast-end", "slow-end")
#: What each rig is, for the section.
RIG_TEXT = {
    "derived": "the derived default rig (hw/pft1110-sim.toml)",
    "fast-end": "the fast end of the evidence interval (K_u = K_p/0.5, 18 % loop)",
    "slow-end": "the slow end of the evidence interval (K_u = 2.286 V/µm, 12 % loop)",
}
#: MRAC's goal at the derived point (issue 10): within this factor at every reference.
MRAC_FACTOR = 2.5


def rig_summary(table: pd.DataFrame) -> dict:
    """The goal's figures of one rig's ``table_6_1_seeds``: ``n_cells`` (thesis cells),
    ``n_within`` (median within ×2 or better, :func:`~workbench.report.claims.cell_verdict`),
    ``mrac_ratios`` (reference -> median ratio) and ``mrac_within`` (all ≤ 2.5)."""
    t = table[table["controller"].isin(THESIS_ROWS)]
    verdicts = [
        cell_verdict(str(s), float(r), FACTOR) for s, r in zip(t["status"], t["ratio"], strict=True)
    ]
    within = sum(v in ("reproduces", "better than the thesis") for v in verdicts)
    mrac = t[t["controller"] == "mrac"]
    ratios = dict(zip(mrac["reference"], mrac["ratio"].astype(float), strict=True))
    return {
        "n_cells": int(len(t)),
        "n_within": int(within),
        "mrac_ratios": ratios,
        "mrac_within": bool(ratios) and all(r <= MRAC_FACTOR for r in ratios.values()),
    }


def _summary_text(rig: str, table: pd.DataFrame) -> str:
    s = rig_summary(table)
    n = int(table["n_seeds"].max()) if len(table) else 0
    mrac = ", ".join(f"{r} {v:.2f}" for r, v in s["mrac_ratios"].items())
    what = RIG_TEXT.get(rig, rig)
    return (
        f"{what[:1].upper() + what[1:]}: {s['n_within']} of {s['n_cells']} thesis cells within "
        f"×{FACTOR:g} of Table 6.1 (or better) by their median over {n} seeds; MRAC's median "
        f"ratios {mrac} ({'all' if s['mrac_within'] else 'not all'} within ×{MRAC_FACTOR:g})."
    )


def seed_spread_section(
    derived: pd.DataFrame, sweep: pd.DataFrame | None, run_dir: Path
) -> tuple[Section, list]:
    """The index section of the three Table 6.1 grids (``derived``: this run's
    ``table_6_1_seeds``; the ends from ``sweep``) and its table file, or a paragraph naming
    :data:`COMMAND` when ``sweep`` is None (the sweep has not been run)."""
    sec = Section(
        "Table 6.1 at the derived point and both ends of the evidence interval",
        "table-6-1-ends",
        collapsible=True,
        toc="Table 6.1 ends",
    )
    if sweep is None:
        sec.add(
            Paragraph(
                "Table 6.1 at both ends of the default rig's evidence interval has not been "
                f"computed: run `{COMMAND}`, then rebuild the report."
            )
        )
        return sec, []
    if RIG_COLUMN not in sweep.columns:
        raise ValueError(f"sweep: no {RIG_COLUMN!r} column (is it {RESULT}?)")
    if derived is not None and not derived.empty:
        sweep = pd.concat([derived.assign(**{RIG_COLUMN: "derived"}), sweep], ignore_index=True)
    rigs = [r for r in RIGS if r in set(sweep[RIG_COLUMN])]
    rigs += [r for r in dict.fromkeys(sweep[RIG_COLUMN]) if r not in rigs]
    long = pd.concat([sort_cases(sweep[sweep[RIG_COLUMN] == r]) for r in rigs], ignore_index=True)
    out = write_table(
        long,
        Path(run_dir) / "tables",
        "table_6_1_ends",
        number="6.1 (ends)",
        title="Table 6.1 by the median over seeds at the derived point and both ends",
        notes=(f"from {RESULT} ({COMMAND}); verdict rule: ×{FACTOR:g} band on the median",),
        decimals=4,
    )
    rel = out.csv_path.relative_to(run_dir).as_posix()
    sec.add(
        Paragraph(
            (
                "Each grid is Table 6.1 on one rig, every thesis cell the median over the "
                "seeds stage's trial seeds with its [min–max]; the rigs are derived by the one "
                "fixed procedure (workbench.rigs.derivation), none from Table 6.1. Table: ",
                Link(out.csv_path.name, rel),
                ".",
            )
        )
    )
    for r in rigs:
        table = sweep[sweep[RIG_COLUMN] == r]
        sec.add(Paragraph(_summary_text(r, table)))
        sec.add(table_6_1_grid(table).table())
    return sec, [out]


__all__ = ["COMMAND", "RESULT", "RIGS", "SWEEP_FILE", "rig_summary", "seed_spread_section"]
