"""Writing a report table: ``<stem>.csv`` and ``<stem>.md``, and reading the Markdown back.

:func:`write_table` writes the CSV with full float precision (numbers parse back exactly) and
the Markdown rounded for reading, with the title and the notes that say which reading of the
thesis is used; it returns a :class:`TableOutput`. :func:`parse_markdown_table` reads a pipe
table back (tests check that the published numbers are the input numbers).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from workbench.report.document import markdown_table

if TYPE_CHECKING:
    from workbench.report.grid_tables import Grid


@dataclass(frozen=True)
class TableOutput:
    """One written table: its number, title, data (long form), files, and the thesis's grid
    layout where the table has one (:mod:`workbench.report.grid_tables`)."""

    number: str
    title: str
    frame: pd.DataFrame
    csv_path: Path
    md_path: Path
    notes: tuple[str, ...] = field(default_factory=tuple)
    grids: tuple[Grid, ...] = ()


def parse_markdown_table(text: str) -> pd.DataFrame:
    """Parse the first pipe table in ``text`` back into a DataFrame of strings."""
    rows: list[str] = []
    for ln in text.splitlines():
        if ln.strip().startswith("|"):
            rows.append(ln.strip())
        elif rows:
            break  # the first table ends at its first non-table line
    if len(rows) < 2:
        raise ValueError("text: contains no Markdown table")

    def cells(r: str) -> list[str]:
        inner = r[1:-1] if r.endswith("|") and not r.endswith("\\|") else r[1:]
        return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]

    split = [cells(r) for r in rows]
    header, body = split[0], [r for r in split[2:]]
    return pd.DataFrame(body, columns=header)


def write_table(
    frame: pd.DataFrame,
    out_dir: str | Path,
    stem: str,
    *,
    number: str,
    title: str,
    notes: Sequence[str] = (),
    decimals: Mapping[str, int] | int | None = None,
    grids: Sequence[Grid] = (),
) -> TableOutput:
    """Write ``frame`` as ``<stem>.csv`` and ``<stem>.md`` under ``out_dir``.

    With ``grids`` (the thesis's layout, :mod:`workbench.report.grid_tables`) the Markdown
    shows the first grid and its legend, the notes, the other grids, then ``frame`` as the
    long form (the CSV is always the long form, full precision).
    """
    if not isinstance(frame, pd.DataFrame):
        raise ValueError("frame: must be a pandas DataFrame")
    if not stem or "/" in stem:
        raise ValueError(f"stem: must be a plain file stem, got {stem!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{stem}.csv"
    md_path = out / f"{stem}.md"
    frame.to_csv(csv_path, index=False, float_format="%.17g")
    long = markdown_table(frame, decimals=decimals)
    grids = tuple(grids)
    parts = [f"### {title}", "", grids[0].markdown() if grids else long, ""]
    parts += [f"- {n}" for n in notes]
    for g in grids[1:]:
        parts += ["", f"### {g.title}", "", g.markdown()]
    if grids:
        parts += ["", "Long form:", "", long]
    md_path.write_text("\n".join(parts).rstrip() + "\n", encoding="utf-8")
    return TableOutput(number, title, frame, csv_path, md_path, tuple(notes), grids)


def require_frame(df: pd.DataFrame, cols: Sequence[str], name: str) -> None:
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{name}: must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValueError(f"{name}: missing columns {missing}")
    if len(df) == 0:
        raise ValueError(f"{name}: has no rows")


def pick_column(df: pd.DataFrame, options: Sequence[str], name: str) -> str:
    for c in options:
        if c in df.columns:
            return c
    raise ValueError(f"{name}: needs one of the columns {list(options)}")


__all__ = ["TableOutput", "parse_markdown_table", "pick_column", "require_frame", "write_table"]
