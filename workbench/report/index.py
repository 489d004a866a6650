"""The report index: ``reports/<run>/index.md`` and ``index.html`` from one document.

The index links every figure and table, states the rig and the parameters of the run, and
has a "Does it reproduce?" section: for each thesis claim (:class:`~workbench.report.claims.
Claim`) what the thesis says, what this run found, and the verdict, disagreements included.
:func:`build_index_document` lays it out as a :class:`~workbench.report.document.Document`;
both pages are rendered from it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from workbench.report.claims import AGREEING, Claim, format_claim_value
from workbench.report.document import (
    Bullets,
    Code,
    Document,
    Heading,
    Image,
    Inline,
    Link,
    Paragraph,
    Table,
    format_value,
    render_html,
    render_markdown,
)
from workbench.report.figure_specs import FAMILIES, FAMILY_TITLES
from workbench.report.render import FigureReport
from workbench.report.table_files import TableOutput

#: Default file name of a run's recording.
RECORDING_NAME = "recording.rrd"


def flatten_parameters(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, str]]:
    """Nested parameters as ``(dotted key, text)`` rows."""
    rows: list[tuple[str, str]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            rows += flatten_parameters(v, key + ".")
        elif isinstance(v, float | np.floating):
            rows.append((key, f"{float(v):.6g}"))
        elif isinstance(v, list | tuple | np.ndarray):
            rows.append((key, ", ".join(str(x) for x in v)))
        else:
            rows.append((key, str(v)))
    return rows


def _rel(path: Path, run_dir: Path) -> str:
    try:
        return path.resolve().relative_to(run_dir.resolve()).as_posix()
    except ValueError:
        return path.resolve().as_posix()


def _table_block(t: TableOutput) -> Table:
    rows = tuple(
        tuple(format_value(v, 4 if isinstance(v, float) else None) for v in r)
        for r in t.frame.itertuples(index=False)
    )
    return Table(tuple(str(c) for c in t.frame.columns), rows)


def _claims_section(doc: Document, claims: Sequence[Claim]) -> None:
    doc.add(Heading("Does it reproduce?"))
    if not claims:
        doc.add(Paragraph("No claims were given to this report."))
        return
    counts: dict[str, int] = {}
    for c in claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    doc.add(
        Paragraph("Verdicts: " + ", ".join(f"{v}: {n}" for v, n in sorted(counts.items())) + ".")
    )
    header = ("claim", "where", "thesis", "this run", "verdict", "kind", "note")
    rows = tuple(
        (
            c.claim,
            c.where,
            format_claim_value(c.thesis_value, c.unit),
            format_claim_value(c.our_value, c.unit),
            c.verdict,
            c.kind,
            c.note + (f" — calibrated from: {c.calibrated_from}" if c.calibrated_from else ""),
        )
        for c in claims
    )
    doc.add(Table(header, rows))
    disagree = [c for c in claims if c.verdict not in AGREEING]
    if disagree:
        doc.add(Heading("Where this run disagrees with the thesis", 3))
        doc.add(
            Bullets(
                tuple(
                    f"{c.claim} ({c.where}): thesis {format_claim_value(c.thesis_value, c.unit)}, "
                    f"this run {format_claim_value(c.our_value, c.unit)} — {c.verdict}"
                    + (f"; {c.note}" if c.note else "")
                    for c in disagree
                )
            )
        )


def _tables_section(doc: Document, tables: Sequence[TableOutput], run_dir: Path) -> None:
    doc.add(Heading("Tables"))
    if not tables:
        doc.add(Paragraph("No tables were written."))
        return
    doc.add(
        Bullets(
            tuple(
                (
                    f"{t.title}: ",
                    Link(t.md_path.name, _rel(t.md_path, run_dir)),
                    ", ",
                    Link(t.csv_path.name, _rel(t.csv_path, run_dir)),
                )
                for t in tables
            )
        )
    )
    for t in tables:
        doc.add(Heading(t.title, 3))
        doc.add(_table_block(t))
        if t.notes:
            doc.add(Bullets(tuple(t.notes)))


def _figures_section(doc: Document, figures: FigureReport | None, run_dir: Path) -> None:
    doc.add(Heading("Figures"))
    if figures and figures.written:
        by_family: dict[str, list] = {}
        for w in figures.written:
            by_family.setdefault(w.spec.family, []).append(w)
        for fam in (f for f in FAMILIES if f in by_family):
            doc.add(Heading(FAMILY_TITLES[fam], 3))
            for w in by_family[fam]:
                links: list[Inline] = [w.spec.title]
                for p in w.paths:
                    links += [" ", Link(f"[{p.suffix[1:]}]", _rel(p, run_dir))]
                if w.spec.note:
                    links.append(f" — {w.spec.note}")
                doc.add(Paragraph(tuple(links)))
                png = next((p for p in w.paths if p.suffix == ".png"), None)
                if png is not None:
                    doc.add(Image(w.spec.title, _rel(png, run_dir)))
    else:
        doc.add(Paragraph("No figures were written."))
    if figures and figures.missing:
        doc.add(Heading("Figures not produced", 3))
        doc.add(
            Bullets(tuple(f"Fig. {s.number} — {s.caption}: {why}" for s, why in figures.missing))
        )


def _run_settings_section(doc: Document, overrides: Mapping[str, Any]) -> None:
    """The run's ``--set`` overrides as given on the command line (after type checking)."""
    doc.add(Heading("Run settings"))
    if not overrides:
        doc.add(Paragraph("This run's --set overrides: none (the pipeline file as written)."))
        return
    doc.add(Paragraph("This run's --set overrides:"))
    doc.add(Bullets(tuple(f"{k}={json.dumps(v)}" for k, v in overrides.items())))


def build_index_document(
    run_dir: Path,
    *,
    run_name: str,
    title: str,
    parameters: Mapping[str, Any],
    claims: Sequence[Claim],
    figures: FigureReport | None,
    tables: Sequence[TableOutput],
    recording: Path | None,
    overrides: Mapping[str, Any] | None = None,
    sections: Sequence = (),
) -> Document:
    """The index as a :class:`~workbench.report.document.Document`; ``sections`` are extra
    blocks placed after the claims (the conclusion map)."""
    doc = Document(title)
    doc.add(Heading(title, 1))
    n_fig = len(figures.written) if figures else 0
    doc.add(
        Paragraph(
            f"Regenerated from this run's artifacts: {n_fig} thesis figures, {len(tables)} tables"
            + (", one rerun recording." if recording else ".")
        )
    )
    _claims_section(doc, claims)
    for block in sections:
        doc.add(block)
    _run_settings_section(doc, overrides or {})
    doc.add(Heading("Rig and parameters"))
    prow = flatten_parameters(parameters)
    if prow:
        doc.add(Table(("parameter", "value"), tuple(prow)))
    else:
        doc.add(Paragraph("No parameters were recorded."))
    _tables_section(doc, tables, run_dir)
    _figures_section(doc, figures, run_dir)
    doc.add(Heading("Recording"))
    if recording is not None:
        doc.add(
            Paragraph(
                (
                    "The rerun recording ",
                    Link(recording.name, _rel(recording, run_dir)),
                    " is rebuilt from the Parquet artifacts; open it with:",
                )
            )
        )
        doc.add(Code(f"wb view {run_name}"))
    else:
        doc.add(Paragraph("No recording was written for this run."))
    return doc


def write_index(
    run_dir: str | Path,
    *,
    parameters: Mapping[str, Any] | None = None,
    claims: Iterable[Claim] = (),
    figures: FigureReport | None = None,
    tables: Sequence[TableOutput] = (),
    recording: str | Path | None = None,
    title: str | None = None,
    run_name: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    sections: Sequence = (),
) -> tuple[Path, Path]:
    """Write ``index.md`` and ``index.html`` in ``run_dir`` (``reports/<run>``).

    Parameters
    ----------
    parameters : mapping, optional
        Rig and run parameters (nested mappings are flattened to dotted keys).
    claims : iterable of Claim
        The "Does it reproduce?" rows (:mod:`workbench.report.claims`).
    figures : FigureReport, optional
        From :func:`workbench.report.render.write_figures`.
    tables : sequence of TableOutput
        From :mod:`workbench.report.tables` and :mod:`workbench.report.campaign_tables`.
    recording : str or Path, optional
        The run's ``.rrd`` file.
    title : str, optional
        Page title; default "Piezo workbench report — <run name>".
    run_name : str, optional
        The run's name (for the title and the ``wb view <run>`` hint); default the name of
        ``run_dir`` (give it when writing into a scratch directory that is moved later).
    overrides : mapping, optional
        The run's ``--set`` overrides (key -> type-checked value), listed under "Run
        settings" ("none" when empty or not given).
    sections : sequence of blocks
        Extra document blocks after the claims (the conclusion map).

    Returns
    -------
    (Path, Path)
        ``index.md`` and ``index.html``.
    """
    rd = Path(run_dir)
    cl = list(claims)
    for c in cl:
        if not isinstance(c, Claim):
            raise ValueError(f"claims: expected Claim items, got {type(c).__name__}")
    if parameters is not None and not isinstance(parameters, Mapping):
        raise ValueError("parameters: must be a mapping")
    for t in tables:
        if not isinstance(t, TableOutput):
            raise ValueError(f"tables: expected TableOutput items, got {type(t).__name__}")
    rd.mkdir(parents=True, exist_ok=True)
    rec = Path(recording) if recording is not None else None
    name = run_name or rd.name
    doc = build_index_document(
        rd,
        run_name=name,
        title=title or f"Piezo workbench report — {name}",
        parameters=parameters or {},
        claims=cl,
        figures=figures,
        tables=list(tables),
        recording=rec,
        overrides=overrides,
        sections=sections,
    )
    md = rd / "index.md"
    ht = rd / "index.html"
    md.write_text(render_markdown(doc), encoding="utf-8")
    ht.write_text(render_html(doc), encoding="utf-8")
    return md, ht


# ------------------------------------------------------------------ wb view
def resolve_recording(run: str | Path | None, *, reports_dir: str | Path = "reports") -> Path:
    """Find a run's recording for ``wb view``.

    ``run`` may be an ``.rrd`` file, a run directory, a run name under ``reports_dir``, or
    None for the most recently modified ``reports_dir/<run>/recording.rrd``.
    """
    base = Path(reports_dir)
    if run is None:
        found = sorted(base.glob(f"*/{RECORDING_NAME}"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise ValueError(
                f"run: no {base.as_posix()}/<run>/{RECORDING_NAME} found; "
                "run `wb pipeline all` first or give a path"
            )
        return found[-1]
    p = Path(run)
    if p.suffix == ".rrd":
        if p.is_file():
            return p
        raise ValueError(f"run: recording {p.as_posix()!r} does not exist")
    for cand in (p / RECORDING_NAME, base / str(run) / RECORDING_NAME):
        if cand.is_file():
            return cand
    raise ValueError(
        f"run: no recording for {str(run)!r} (looked for {(p / RECORDING_NAME).as_posix()} "
        f"and {(base / str(run) / RECORDING_NAME).as_posix()})"
    )


__all__ = [
    "RECORDING_NAME",
    "build_index_document",
    "flatten_parameters",
    "resolve_recording",
    "write_index",
]
