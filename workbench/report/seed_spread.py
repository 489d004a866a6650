"""Table 6.1's seed spread (issue 10): each thesis cell's median and min–max over seeds.

The sweep ``pipelines/sweeps/seeds.toml`` (``wb sweep --from ...``) re-runs the six thesis
controllers on the four references with five sensor-noise seeds of the trials and writes its
``case_metrics`` to :data:`RESULT`. The report stage names that file in
``optional_path_params`` (read by :func:`workbench.report.conclusion_map.read_result`); when
it exists, :func:`seed_spread_section` writes
``tables/table_6_1_seeds.{csv,md}`` and judges every cell by its **median** over the seeds
(the one rule, :func:`workbench.report.claims.cell_verdict`), so that one lucky or unlucky
seed near the sensor floor does not decide a verdict. Otherwise the section names
:data:`COMMAND`. The "Does it reproduce?" rows stay this run's (one seed).
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from workbench.reference.catalogue import thesis_cell
from workbench.report.claims import THESIS_ROWS, cell_verdict
from workbench.report.document import Link, Paragraph, Section, Table, format_value
from workbench.report.table_files import write_table
from workbench.report.vocabulary import sort_cases

#: The sweep declaration.
SWEEP_FILE = "pipelines/sweeps/seeds.toml"
#: What the report reads (the sweep's ``[sweep] name`` directory in the thesis store).
RESULT = "data/thesis/sweeps/seeds/case_metrics.parquet"
#: The command that builds :data:`RESULT`.
COMMAND = f"wb sweep --from {SWEEP_FILE}"
#: The sweep's seed column.
SEED_COLUMN = "trials.seed"


def seed_table(sweep: pd.DataFrame, factor: float = 2.0) -> pd.DataFrame:
    """One row per thesis cell: ``n_seeds``, ``n_ok`` (seeds whose trial ran ok), the median,
    min and max of ``max_ss_error_percent`` over the ok seeds, Table 6.1's value, the median's
    ratio to it and the verdict of the median (a cell where any seed diverged or failed
    takes that status: the worst seed decides a divergence)."""
    need = (SEED_COLUMN, "controller", "reference", "status", "max_ss_error_percent")
    missing = [c for c in need if c not in sweep.columns]
    if missing:
        raise ValueError(f"sweep: missing columns {missing} (is it {RESULT}?)")
    main = sweep[sweep["label"].fillna("") == ""] if "label" in sweep.columns else sweep
    main = main[main["controller"].isin(THESIS_ROWS)]
    rows = []
    for (c, r), g in main.groupby(["controller", "reference"], sort=False):
        ok = g[g["status"] == "ok"]["max_ss_error_percent"].astype(float)
        bad = sorted(set(g["status"]) - {"ok"})
        th = thesis_cell(c, r)
        med = float(ok.median()) if len(ok) else math.nan
        ratio = med / th
        rows.append(
            {
                "controller": c,
                "reference": r,
                "n_seeds": int(g[SEED_COLUMN].nunique()),
                "n_ok": int(len(ok)),
                "median_percent": med,
                "min_percent": float(ok.min()) if len(ok) else math.nan,
                "max_percent": float(ok.max()) if len(ok) else math.nan,
                "thesis_percent": th,
                "median_ratio": ratio,
                "verdict_of_median": cell_verdict(bad[0] if bad else "ok", ratio, factor),
            }
        )
    return sort_cases(pd.DataFrame(rows))


def seed_spread_section(sweep: pd.DataFrame | None, run_dir: Path) -> tuple[Section, list]:
    """The index section of the seed spread and its table file, or a paragraph naming
    :data:`COMMAND` when ``sweep`` is None (the sweep has not been run)."""
    sec = Section(
        "Table 6.1 over seeds: median and min–max", "seed-spread", collapsible=True, toc="Seeds"
    )
    if sweep is None:
        sec.add(
            Paragraph(
                f"The seed spread of Table 6.1 has not been computed: run `{COMMAND}`, then "
                "rebuild the report."
            )
        )
        return sec, []
    table = seed_table(sweep)
    out = write_table(
        table,
        Path(run_dir) / "tables",
        "table_6_1_seeds",
        number="6.1 (seeds)",
        title="Table 6.1 over sensor-noise seeds: median and min–max, judged by the median",
        notes=(f"from {RESULT} ({COMMAND}); verdict rule: ×2 band on the median",),
        decimals=4,
    )
    within = table["verdict_of_median"].isin(("reproduces", "better than the thesis"))
    mrac = table[table["controller"] == "mrac"]["median_ratio"]
    seeds = int(table["n_seeds"].max()) if len(table) else 0
    rel = out.csv_path.relative_to(run_dir).as_posix()
    blocks = [
        Paragraph(
            (
                f"{int(within.sum())} of {len(table)} thesis cells are within ×2 of Table 6.1 "
                f"(or better) by their median over {seeds} seeds; MRAC's median ratios "
                + ", ".join(f"{v:.3g}" for v in mrac)
                + ". Table: ",
                Link(out.csv_path.name, rel),
                ".",
            )
        ),
        Table(
            tuple(table.columns),
            tuple(
                tuple(format_value(v, 4 if isinstance(v, float) else None) for v in r)
                for r in table.itertuples(index=False)
            ),
        ),
    ]
    sec.blocks.extend(blocks)
    return sec, [out]


__all__ = ["COMMAND", "RESULT", "SWEEP_FILE", "seed_spread_section", "seed_table"]
