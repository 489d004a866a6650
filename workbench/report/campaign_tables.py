"""Table 6.1 and the §4.4 compute-time table, rendered from the metrics stage's artifacts.

The metrics stage computes both once (:mod:`workbench.comparison`, the ``table_6_1`` and
``compute_time`` artifacts); the functions here select, order and name columns for reading,
lay Table 6.1 out as the thesis does, and compute nothing.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.reference.catalogue import REFERENCES
from workbench.report.document import format_value, markdown_table
from workbench.report.table_files import (
    TableOutput,
    parse_markdown_table,
    require_frame,
    write_table,
)
from workbench.report.vocabulary import sort_cases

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


def _table_6_1_cell(x, decimals: int) -> str:
    cell = format_value(x.ours_percent, decimals)
    if np.isfinite(x.thesis_percent):
        cell += f" / {format_value(x.thesis_percent)}"
        if np.isfinite(x.ratio_ours_to_thesis):
            cell += f" (×{x.ratio_ours_to_thesis:.2f})"
    if np.isfinite(x.thesis_text_percent) and x.thesis_text_percent != x.thesis_percent:
        cell += f"; text {format_value(x.thesis_text_percent)}"
    if x.status != "ok":
        cell += f" [{x.status}]"
    return cell


def _table_6_1_wide(frame: pd.DataFrame, decimals: int) -> pd.DataFrame:
    """The thesis's layout: a row per controller, a column per reference, each cell
    "ours / thesis (×ratio)"."""
    refs = [r for r in REFERENCES if r in set(frame.reference)]
    refs += sorted(set(frame.reference) - set(refs))
    wide_rows = []
    for c in frame.controller.unique():
        row: dict[str, str] = {"controller": c}
        for r in refs:
            m = frame[(frame.controller == c) & (frame.reference == r)]
            row[r] = "—" if m.empty else _table_6_1_cell(m.iloc[0], decimals)
        wide_rows.append(row)
    return pd.DataFrame(wide_rows)


def table_6_1(table: pd.DataFrame, out_dir: str | Path, *, decimals: int = 2) -> TableOutput:
    """Table 6.1: our maximum steady-state tracking errors beside the thesis's, with ratios.

    Parameters
    ----------
    table : pandas.DataFrame
        The metrics stage's ``table_6_1`` artifact (:func:`workbench.comparison.table_6_1`):
        one row per main-campaign trial, ``controller, reference, status,
        measured_percent, thesis_percent, ratio, thesis_text_percent``.
    decimals : int
        Decimals of ours in the Markdown (the CSV keeps full precision).

    Returns
    -------
    TableOutput
        ``frame`` is long, in the report's case order: ``controller, reference,
        ours_percent, thesis_percent, ratio_ours_to_thesis, thesis_text_percent, status``.
        The Markdown is the wide thesis layout, each cell "ours / thesis (×ratio)".
    """
    require_frame(table, tuple(_TABLE_6_1_VIEW), "table_6_1")
    if table.duplicated(["controller", "reference"]).any():
        raise ValueError(
            "table_6_1: duplicate (controller, reference) rows; give one row per trial "
            "(the main campaign only)"
        )
    frame = sort_cases(table[list(_TABLE_6_1_VIEW)].rename(columns=_TABLE_6_1_VIEW))
    out = Path(out_dir)
    result = write_table(
        frame,
        out,
        "table_6_1",
        number="6.1",
        title="Table 6.1 — Maximum steady-state tracking error (% of amplitude): ours / thesis",
        notes=(),
        decimals={"ours_percent": decimals, "ratio_ours_to_thesis": 2},
    )
    notes = (
        "Each cell: ours / thesis Table 6.1 (×ratio ours ÷ thesis); 'text' is the value the "
        "thesis's text gives where it differs from or adds to the table (ERRATA 9: MPC 30 Hz "
        "18 % in the table, 8 % in §4.4; AMPC 10 Hz 4 % in the table, about 2 % in §4.3.2.1). "
        "The long form's thesis_text_percent also lists the text values that equal the table "
        "(AMPC §4.3.2.1; MRAC §5.5: 0.02, 0.1, 0.2, 0.05 µm of the 10 µm amplitude).",
        f"Ours rounded to {decimals} decimals here; {result.csv_path.name} keeps full "
        "precision in long format.",
        "Columns: yd1 = 1 Hz, yd2 = 10 Hz, yd3 = 30 Hz, yd4 = multiple frequencies (§2.4).",
    )
    md = [f"### {result.title}", "", markdown_table(_table_6_1_wide(frame, decimals)), ""]
    md += [f"- {n}" for n in notes]
    md += [
        "",
        "Long form:",
        "",
        markdown_table(frame, decimals={"ours_percent": decimals, "ratio_ours_to_thesis": 2}),
    ]
    result.md_path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return TableOutput("6.1", result.title, frame, result.csv_path, result.md_path, notes)


def parse_table_6_1_markdown(text: str) -> pd.DataFrame:
    """Parse the wide Table 6.1 Markdown back: ``controller, reference, ours, thesis``.

    Used by tests to check that the published numbers are the input metrics.
    """
    wide = parse_markdown_table(text)
    recs = []
    for _, row in wide.iterrows():
        for ref in wide.columns[1:]:
            cell = row[ref]
            if cell in ("—", ""):
                continue
            m = re.match(r"^\s*([-+0-9.eE]+|—)(?:\s*/\s*([-+0-9.eE]+))?", cell)
            if not m:
                raise ValueError(f"text: cannot parse Table 6.1 cell {cell!r}")
            ours = float("nan") if m.group(1) == "—" else float(m.group(1))
            thesis = float(m.group(2)) if m.group(2) else float("nan")
            recs.append(
                {"controller": row["controller"], "reference": ref, "ours": ours, "thesis": thesis}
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
        mean_us, thesis_mean_us, ratio_mean, median_us, p99_us, max_us, deadline_misses``.
    """
    require_frame(compute_time, _COMPUTE_TIME_VIEW, "compute_time")
    # deadline_misses is printed like the other timing columns (as a float).
    frame = compute_time[list(_COMPUTE_TIME_VIEW)].astype({"deadline_misses": float})
    notes = (
        "Per-step controller compute time in µs (the thesis quotes ms on its 2015 PC, §4.4); "
        "the thesis's sampling period is 500 µs.",
    ) + _measured_on(compute_time)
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
