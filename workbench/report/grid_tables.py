"""Tables 6.1 and 5.1 as the thesis prints them: a grid, ours beside the thesis's in each cell.

A :class:`Grid` has a row per controller (Table 6.1) or setting (Table 5.1) and a column per
reference (§2.4), each cell a :class:`GridCell` holding ours, the thesis's value and a verdict
that colours it. One rule per kind of table, stated in the grid's legend:

- **Table 6.1** (errors, lower is better): :func:`workbench.report.claims.cell_verdict` with
  the claims' band, so a cell's colour and its "Does it reproduce?" verdict never disagree:
  *within 2×* when ½ ≤ ours ÷ thesis ≤ 2, *better* below ½, *worse* above 2 (a diverged or
  failed trial is worse), *not measured* when the trial is missing.
- **Table 5.1** (settings, neither better nor worse): *same* when ours equals the printed
  value, *differs* otherwise (the reading is in the notes, e.g. ERRATA 8), *not in the thesis*
  where Table 5.1 gives no value (ERRATA 6).

Numbers are printed by :func:`workbench.report.document.format_value` (no ``-0.0000``). The
grids are rendered into the index (:meth:`Grid.table`) and the table files
(:meth:`Grid.markdown`); issue 10's bench comparison uses the same functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from workbench.reference.catalogue import (
    REFERENCES,
    table_5_1_thesis,
    thesis_cell,
    thesis_variants,
)
from workbench.report.claims import NOT_MEASURED, cell_verdict
from workbench.report.document import Cell, Table, format_value, pipe_table
from workbench.report.navigation import table_anchor
from workbench.report.vocabulary import variant_label

#: The agreement band of Table 6.1's rule (the claims' default factor).
FACTOR = 2.0

#: Verdict -> (HTML class, Markdown mark, legend text).
VERDICTS: dict[str, tuple[str, str, str]] = {
    "within": ("grid-within", "✓", f"within {FACTOR:g}× (½ ≤ ours ÷ thesis ≤ {FACTOR:g})"),
    "better": ("grid-better", "↓", f"better (ours ÷ thesis < ½: more than {FACTOR:g}× smaller)"),
    "worse": ("grid-worse", "✗", f"worse (ours ÷ thesis > {FACTOR:g}, or the trial diverged)"),
    "not measured": ("grid-not-measured", "·", "not measured (no trial for this cell)"),
    "no thesis": ("grid-no-thesis", "", "a cell without '/': ours only, the thesis gives none"),
    "same": ("grid-same", "=", "same as printed"),
    "differs": ("grid-differs", "≠", "differs from the print (see the notes)"),
}


@dataclass(frozen=True)
class GridCell:
    """One cell: ours, the thesis's value, the verdict (a key of :data:`VERDICTS`) and the
    extra text (the thesis's text value, a trial's status)."""

    ours: float | str
    thesis: float
    verdict: str
    extra: str = ""
    decimals: int | None = None

    def text(self) -> str:
        """``"ours / thesis ×ratio mark"``; ours only where the thesis has no value."""
        ours = format_value(self.ours, self.decimals)
        mark = VERDICTS[self.verdict][1]
        if self.verdict == "not measured":
            body = f"— / {format_value(self.thesis)}"
        elif isinstance(self.thesis, float) and math.isnan(self.thesis):
            body = ours
        else:
            body = f"{ours} / {format_value(self.thesis)}"
            o = float(self.ours) if isinstance(self.ours, int | float | np.number) else math.nan
            if self.verdict in ("within", "better", "worse") and self.thesis and math.isfinite(o):
                body += f" ×{format_value(o / self.thesis, 2)}"
        return " ".join(x for x in (body, self.extra, mark) if x)


@dataclass(frozen=True)
class Grid:
    """A thesis table as its grid: ``rows`` of (label, cells), one cell per column.

    ``beyond`` marks the grid of the variants beyond the thesis (placed in the report's
    "Beyond the thesis" section, anchor ``table-<n>-beyond``).
    """

    number: str
    title: str
    row_header: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, tuple[GridCell, ...]], ...]
    legend: tuple[str, ...]
    beyond: bool = False

    @property
    def anchor(self) -> str:
        """``table-6-1`` (``table-6-1-beyond`` for the beyond grid)."""
        return table_anchor(self.number) + ("-beyond" if self.beyond else "")

    def table(self) -> Table:
        """The grid as a document table, each cell coloured by its verdict."""
        body = tuple(
            (label, *(Cell(c.text(), VERDICTS[c.verdict][0]) for c in cells))
            for label, cells in self.rows
        )
        return Table((self.row_header, *self.columns), body)

    def markdown(self) -> str:
        """The grid as a Markdown pipe table followed by its legend."""
        body = [[label, *(c.text() for c in cells)] for label, cells in self.rows]
        legend = "Legend: " + "; ".join(self.legend) + "."
        return pipe_table([self.row_header, *self.columns], body) + "\n\n" + legend


def _legend(keys: tuple[str, ...]) -> tuple[str, ...]:
    return tuple((f"{VERDICTS[k][1]} " if VERDICTS[k][1] else "") + VERDICTS[k][2] for k in keys)


def _reference_columns(refs) -> tuple[str, ...]:
    return tuple(REFERENCES[r].short_label if r in REFERENCES else r for r in refs)


def error_verdict(status: str, ours: float, thesis: float) -> str:
    """Table 6.1's rule for one cell (a key of :data:`VERDICTS`)."""
    if not math.isfinite(thesis):
        return "no thesis"
    if status == "ok" and not math.isfinite(ours):
        return "not measured"
    v = cell_verdict(status, ours / thesis if math.isfinite(ours) else math.nan, FACTOR)
    if v == NOT_MEASURED:
        return "not measured"
    return {"reproduces": "within", "better than the thesis": "better"}.get(v, "worse")


def _error_cell(rec: pd.Series | None, thesis: float, decimals: int) -> GridCell:
    if rec is None:
        return GridCell(math.nan, thesis, "not measured" if math.isfinite(thesis) else "no thesis")
    ours, status = float(rec["measured_percent"]), str(rec["status"])
    extra = []
    text_value = float(rec.get("thesis_text_percent", math.nan))
    if math.isfinite(text_value) and text_value != thesis:
        extra.append(f"(text {format_value(text_value)})")
    lo, hi = float(rec.get("min_percent", math.nan)), float(rec.get("max_percent", math.nan))
    if math.isfinite(lo) and math.isfinite(hi):  # a cell of the seeds table: its range
        extra.append(f"[{format_value(lo, decimals)}–{format_value(hi, decimals)}]")
    if status != "ok":
        extra.append(f"[{status}]")
    deadline = rec.get("deadline_flag", "")
    if isinstance(deadline, str) and deadline:  # a trial on a bench that missed its deadlines
        extra.append(f"[deadline: {deadline}]")
    return GridCell(ours, thesis, error_verdict(status, ours, thesis), " ".join(extra), decimals)


def table_6_1_grid(table: pd.DataFrame, *, decimals: int = 2, beyond: bool = False) -> Grid:
    """Table 6.1's grid from the metrics stage's ``table_6_1`` artifact.

    Parameters
    ----------
    table : pandas.DataFrame
        ``controller, reference, status, measured_percent, thesis_percent,
        thesis_text_percent`` (one row per main-campaign trial).
    decimals : int
        Decimals of ours.
    beyond : bool
        False: the thesis's controllers in Table 6.1's order, a cell for every reference
        (thesis values from the catalogue where a trial is missing). True: the variants beyond
        the thesis that the run has, ours only.
    """
    refs = [r for r in REFERENCES if r in set(table["reference"])] or list(REFERENCES)
    thesis_keys = thesis_variants()
    if beyond:
        keys = [k for k in dict.fromkeys(table["controller"]) if k not in thesis_keys]
    else:
        keys = list(thesis_keys)
    by_case = {(r["controller"], r["reference"]): r for _, r in table.iterrows()}
    rows = []
    for k in keys:
        cells = []
        for r in refs:
            rec = by_case.get((k, r))
            thesis = float(rec["thesis_percent"]) if rec is not None else thesis_cell(k, r)
            cells.append(_error_cell(rec, math.nan if beyond else thesis, decimals))
        rows.append((variant_label(k), tuple(cells)))
    if beyond:
        title = "Beyond the thesis — maximum steady-state tracking error (% of amplitude)"
        legend = ("ours only: the thesis has no such controller",)
    else:
        title = "Table 6.1 — Maximum steady-state tracking error (% of amplitude): ours / thesis"
        legend = _legend(("within", "better", "worse", "not measured"))
        legend += ("each cell: ours / thesis ×(ours ÷ thesis)",)
        n = table["n_seeds"].max() if "n_seeds" in table.columns else math.nan
        if math.isfinite(float(n)) and n > 1:
            legend += (
                f"ours is the median over {int(n)} trial seeds, [min–max] after the ratio; "
                "the verdict judges the median",
            )
    return Grid("6.1", title, "controller", _reference_columns(refs), tuple(rows), legend, beyond)


#: Table 5.1's rows in the thesis's order, then the settings the thesis leaves open.
SETTING_LABELS: dict[str, str] = {
    "alpha_hat_0": "α̂(0)",
    "beta_hat_0": "β̂(0)",
    "gamma_hat_0": "γ̂(0)",
    "sampling_time_s": "sampling time (s)",
    "adaptive_gain": "adaptive gain Γ",
    "lambda": "λ",
    "vartheta": "ϑ",
    "alpha_0": "α₀",
    "a_m": "a_m",
    "recursion": "recursion",
}


def _same(ours: object, thesis: float) -> str:
    if not math.isfinite(thesis):
        return "no thesis"
    if isinstance(ours, int | float | np.number) and math.isclose(
        float(ours), thesis, rel_tol=1e-12, abs_tol=1e-15
    ):
        return "same"
    return "differs"


def table_5_1_grid(settings: pd.DataFrame) -> Grid:
    """Table 5.1's grid: a row per setting, a column per reference, each cell "ours /
    thesis" (thesis values from :func:`workbench.reference.catalogue.table_5_1_thesis`).

    Parameters
    ----------
    settings : pandas.DataFrame
        One row per reference: ``reference`` and the settings (the report stage's
        ``mrac_settings``; columns of :data:`SETTING_LABELS`, others after them).
    """
    thesis = table_5_1_thesis()
    refs = [str(r) for r in settings["reference"]]
    cols = [c for c in settings.columns if c != "reference"]
    order = [c for c in SETTING_LABELS if c in cols] + [c for c in cols if c not in SETTING_LABELS]
    by_ref = {str(r["reference"]): r for _, r in settings.iterrows()}
    rows = []
    for c in order:
        cells = []
        for r in refs:
            ours = by_ref[r][c]
            tv = float(thesis.loc[r, c]) if r in thesis.index and c in thesis.columns else math.nan
            ours = float(ours) if isinstance(ours, int | float | np.number) else ours
            cells.append(GridCell(ours, tv, _same(ours, tv)))
        rows.append((SETTING_LABELS.get(c, c), tuple(cells)))
    legend = _legend(("same", "differs", "no thesis")) + ("each cell: ours / thesis",)
    title = "Table 5.1 — MRAC settings: this run / the thesis"
    return Grid("5.1", title, "setting", _reference_columns(refs), tuple(rows), legend)


__all__ = [
    "FACTOR",
    "SETTING_LABELS",
    "VERDICTS",
    "Grid",
    "GridCell",
    "error_verdict",
    "table_5_1_grid",
    "table_6_1_grid",
]
