"""Table 6.1 and the §4.4 compute-time table, rendered from the metrics stage's artifacts.

The metrics stage computes both once (:mod:`workbench.comparison`, the ``table_6_1`` and
``compute_time`` artifacts); the functions here select, order and name columns for reading,
lay Table 6.1 out as the thesis does (:mod:`workbench.report.grid_tables`), and compute
nothing.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from workbench.reference.catalogue import REFERENCES, VARIANTS
from workbench.report.grid_tables import table_6_1_grid
from workbench.report.table_files import (
    TableOutput,
    parse_markdown_table,
    require_frame,
    write_table,
)
from workbench.report.vocabulary import sort_cases, variant_label

# ------------------------------------------------------------------ Table 6.1
#: The ``table_6_1`` artifact's columns as the report names them.
_TABLE_6_1_VIEW = {
    "controller": "controller",
    "reference": "reference",
    "measured_percent": "ours_percent",
    "thesis_percent": "thesis_percent",
    "ratio": "ratio_ours_to_thesis",
    "thesis_text_percent": "thesis_text_percent",
    "status": "status",
}


#: The seeds stage's columns the long form keeps when the table has them.
_SEED_COLUMNS = ("min_percent", "max_percent", "n_seeds")


def table_6_1(table: pd.DataFrame, out_dir: str | Path, *, decimals: int = 2) -> TableOutput:
    """Table 6.1: our maximum steady-state tracking errors beside the thesis's, with ratios.

    Parameters
    ----------
    table : pandas.DataFrame
        The metrics stage's ``table_6_1`` artifact (:func:`workbench.comparison.table_6_1`):
        one row per main-campaign trial, ``controller, reference, status,
        measured_percent, thesis_percent, ratio, thesis_text_percent``; with the seeds
        stage's columns (:func:`workbench.report.seed_medians.table_6_1_by_median`:
        ``min_percent, max_percent, n_seeds``) the thesis's cells are medians over seeds
        and the long form and the grid show their min–max.
    decimals : int
        Decimals of ours in the Markdown (the CSV keeps full precision).

    Returns
    -------
    TableOutput
        ``frame`` is long, in the report's case order: ``controller, reference,
        ours_percent, thesis_percent, ratio_ours_to_thesis, thesis_text_percent, status``.
        ``grid`` is the thesis's layout (:func:`workbench.report.grid_tables.table_6_1_grid`);
        the Markdown shows it, the grid of the variants beyond the thesis, and the long form.
    """
    require_frame(table, tuple(_TABLE_6_1_VIEW), "table_6_1")
    if table.duplicated(["controller", "reference"]).any():
        raise ValueError(
            "table_6_1: duplicate (controller, reference) rows; give one row per trial "
            "(the main campaign only)"
        )
    seeded = [c for c in _SEED_COLUMNS if c in table.columns]
    view = list(_TABLE_6_1_VIEW) + [c for c in ("deadline_flag", *seeded) if c in table.columns]
    frame = sort_cases(table[view].rename(columns=_TABLE_6_1_VIEW))
    grid = table_6_1_grid(table, decimals=decimals)
    beyond = table_6_1_grid(table, decimals=decimals, beyond=True)
    notes = (
        "'text' is the value the thesis's text gives where it differs from the table "
        "(ERRATA 9: MPC 30 Hz 18 % in the table, 8 % in §4.4; AMPC 10 Hz 4 % in the table, "
        "about 2 % in §4.3.2.1). The long form's thesis_text_percent also lists the text values "
        "that equal the table (AMPC §4.3.2.1; MRAC §5.5: 0.02, 0.1, 0.2, 0.05 µm of the 10 µm "
        "amplitude).",
        "AMPC with N_p = 3 and N_p = 5 are both compared with Table 6.1's one AMPC row (§4.4: "
        "their errors are 'almost the same').",
        f"Ours rounded to {decimals} decimals here; table_6_1.csv keeps full precision in "
        "long format.",
    )
    if seeded:
        notes += (
            "The thesis's cells give ours as the median over the trial seeds of the seeds stage "
            "(workbench.stages.seeds), with the min–max in brackets and in the long form's "
            "min_percent and max_percent; the cells beyond the thesis are the trials seed's.",
        )
    return write_table(
        frame,
        Path(out_dir),
        "table_6_1",
        number="6.1",
        title=grid.title,
        notes=notes,
        decimals={"ours_percent": decimals, "ratio_ours_to_thesis": 2},
        grids=(grid, beyond) if beyond.rows else (grid,),
    )


def parse_table_6_1_markdown(text: str) -> pd.DataFrame:
    """Parse the Table 6.1 grids' Markdown back: ``controller, reference, ours, thesis``
    (controller keys and reference names; cells without ours are left out).

    Used by tests to check that the published numbers are the input metrics.
    """
    labels = {variant_label(k): k for k in VARIANTS}
    refs = {REFERENCES[r].short_label: r for r in REFERENCES}
    recs = []
    grids = text.split("\nLong form:")[0].split("\n### ")
    for part in grids:
        if "|" not in part:
            continue
        wide = parse_markdown_table(part[part.index("|") :])
        for _, row in wide.iterrows():
            for col in wide.columns[1:]:
                cell = row[col]
                m = re.match(r"^\s*([-+0-9.eE]+|—)(?:\s*/\s*([-+0-9.eE]+))?", cell)
                if cell in ("—", "") or not m or m.group(1) == "—":
                    continue
                thesis = float(m.group(2)) if m.group(2) else float("nan")
                recs.append(
                    {
                        "controller": labels.get(row.iloc[0], row.iloc[0]),
                        "reference": refs.get(col, col),
                        "ours": float(m.group(1)),
                        "thesis": thesis,
                    }
                )
    return pd.DataFrame(recs)


# ------------------------------------------------------------------ compute times
#: The ``compute_time`` artifact's columns in the report's order.
_COMPUTE_TIME_VIEW = (
    "controller",
    "reference",
    "mean_us",
    "thesis_mean_us",
    "ratio_mean",
    "median_us",
    "p99_us",
    "max_us",
    "deadline_misses",
)


def compute_time_table(compute_time: pd.DataFrame, out_dir: str | Path) -> TableOutput:
    """Controller compute time per step beside the means quoted in §4.4 (AMPC).

    Parameters
    ----------
    compute_time : pandas.DataFrame
        The metrics stage's ``compute_time`` artifact
        (:func:`workbench.comparison.compute_time_table`): ``controller, reference,
        mean_us, thesis_mean_us, ratio_mean, median_us, p99_us, max_us, deadline_misses``,
        one row per timed case; ``attrs["meta"]["not_measured"]`` lists the case ids that
        were not timed (a note says so: no row is left silently out).
    """
    require_frame(compute_time, _COMPUTE_TIME_VIEW, "compute_time")
    # deadline_misses is printed like the other timing columns (as a float).
    frame = compute_time[list(_COMPUTE_TIME_VIEW)].astype({"deadline_misses": float})
    notes = (
        "Per-step controller compute time in µs (the thesis quotes ms on its 2015 PC, §4.4); "
        "the thesis's sampling period is 500 µs.",
    )
    untimed = compute_time.attrs.get("meta", {}).get("not_measured", [])
    if untimed:
        notes += (
            f"Not measured: the {len(untimed)} other trials of the campaign, run in the fused "
            "compiled loop without the timing pass (the trials stage times every variant on "
            "trials.timing_reference and trials.timing_controllers on every reference): "
            + ", ".join(untimed)
            + ".",
        )
    notes += _measured_on(compute_time)
    return write_table(
        frame.reset_index(drop=True),
        out_dir,
        "compute_time",
        number="§4.4",
        title="Controller computation time per step: this run beside §4.4",
        notes=notes,
        decimals=3,
    )


def _measured_on(frame: pd.DataFrame) -> tuple[str, ...]:
    """ "Measured on …" from the artifact's ``measured_on`` label (the pipeline engine writes it
    into every non-deterministic artifact; timings fetched from a cache store keep the label
    of the machine that measured them)."""
    m = frame.attrs.get("workbench", {}).get("measured_on")
    if not isinstance(m, dict) or not m.get("description"):
        return ()
    return (f"Measured on {m['description']}.",)


__all__ = ["compute_time_table", "parse_table_6_1_markdown", "table_6_1"]
