"""The report index: ``reports/<run>/index.md`` and ``index.html`` from one document.

The index opens with a summary, the provenance block (:mod:`workbench.report.provenance`)
and a table of contents; then one section per thesis chapter (:mod:`workbench.report.
navigation`) with that chapter's tables (the thesis's grids, :mod:`workbench.report.
grid_tables`) and figures (each anchored ``#fig-<ch>-<n>``, captioned by
:mod:`workbench.report.captions`), "Beyond the thesis", "Does it reproduce?" (for each thesis
claim, :class:`~workbench.report.claims.Claim`, what the thesis says, what this run found and
the verdict, disagreements included) and the run's details (overrides, rig and parameters,
recording). :func:`build_index_document` lays it out as a
:class:`~workbench.report.document.Document`; both pages are rendered from it.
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
    Columns,
    Contents,
    Document,
    Figure,
    Heading,
    Inline,
    Link,
    Paragraph,
    Section,
    Table,
    format_value,
    render_html,
    render_markdown,
)
from workbench.report.figure_specs import FAMILIES, FAMILY_TITLES
from workbench.report.grid_tables import FACTOR
from workbench.report.navigation import (
    BEYOND,
    CHAPTERS,
    REPRODUCE,
    RUN,
    TAIL_TITLES,
    chapter_anchor,
    chapter_of,
    family_anchor,
    figure_anchor,
    table_anchor,
)
from workbench.report.provenance import RUN_RECORD_NAME, RunRecord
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
            rows.append((key, format_value(float(v))))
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


def _verdict_counts(claims: Sequence[Claim]) -> str:
    counts: dict[str, int] = {}
    for c in claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    return ", ".join(f"{v}: {n}" for v, n in sorted(counts.items()))


def _claims_section(claims: Sequence[Claim]) -> Section:
    sec = Section(TAIL_TITLES[REPRODUCE], REPRODUCE, collapsible=True)
    if not claims:
        sec.add(Paragraph("No claims were given to this report."))
        return sec
    sec.add(Paragraph("Verdicts: " + _verdict_counts(claims) + "."))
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
    sec.add(Table(header, rows, "claims"))
    disagree = [c for c in claims if c.verdict not in AGREEING]
    if disagree:
        sub = sec.add(
            Section(
                "Where this run disagrees with the thesis",
                "disagreements",
                level=3,
                toc="disagreements",
            )
        )
        sub.add(
            Bullets(
                tuple(
                    f"{c.claim} ({c.where}): thesis {format_claim_value(c.thesis_value, c.unit)}, "
                    f"this run {format_claim_value(c.our_value, c.unit)} — {c.verdict}"
                    + (f"; {c.note}" if c.note else "")
                    for c in disagree
                )
            )
        )
    return sec


def _table_sections(t: TableOutput, run_dir: Path) -> list[tuple[str, Section]]:
    """``(chapter, section)`` of one table: the thesis's grid (or the long form) with its
    notes and file links; a beyond-the-thesis grid goes to the "Beyond the thesis" chapter."""
    files: tuple[Inline, ...] = (
        "Files: ",
        Link(t.md_path.name, _rel(t.md_path, run_dir)),
        ", ",
        Link(t.csv_path.name, _rel(t.csv_path, run_dir)),
        " (long form, full precision).",
    )
    short = f"Table {t.number}" if not t.number.startswith("§") else f"{t.number} compute times"
    main = Section(t.title, table_anchor(t.number), level=3, toc=short)
    grids = t.grids or ()
    thesis_grid = next((g for g in grids if not g.beyond), None)
    if thesis_grid is not None:
        main.add(thesis_grid.table())
        main.add(Paragraph("Legend: " + "; ".join(thesis_grid.legend) + "."))
    else:
        main.add(_table_block(t))
    if t.notes:
        main.add(Bullets(tuple(t.notes)))
    main.add(Paragraph(files))
    out = [(chapter_of(t.number), main)]
    for g in (g for g in grids if g.beyond):
        sec = Section(g.title, g.anchor, level=3, toc=f"Table {g.number} beyond the thesis")
        sec.add(g.table())
        sec.add(Paragraph("Legend: " + "; ".join(g.legend) + "."))
        sec.add(Paragraph(files))
        out.append(("B", sec))
    return out


def _figure_sections(
    figures: FigureReport | None, run_dir: Path, captions: Mapping[str, str]
) -> list[tuple[str, Section]]:
    """``(chapter, section)`` per figure family, each figure anchored by its number."""
    if not figures or not figures.written:
        return []
    by_family: dict[str, list] = {}
    for w in figures.written:
        by_family.setdefault(w.spec.family, []).append(w)
    out = []
    for fam in (f for f in FAMILIES if f in by_family):
        short = FAMILY_TITLES[fam].split(" — ", 1)[-1]
        sec = Section(FAMILY_TITLES[fam], family_anchor(fam), level=3, toc=short)
        for w in by_family[fam]:
            title: list[Inline] = [w.spec.title]
            for p in w.paths:
                title += [" ", Link(f"[{p.suffix[1:]}]", _rel(p, run_dir))]
            caption = captions.get(w.spec.number, "")
            if w.spec.note and w.spec.note not in caption:
                caption = f"{caption} {w.spec.note}".strip()
            png = next((p for p in w.paths if p.suffix == ".png"), None)
            src = _rel(png, run_dir) if png is not None else ""
            sec.add(Figure(figure_anchor(w.spec.number), tuple(title), caption, src, w.spec.title))
        out.append((chapter_of(by_family[fam][0].spec.number), sec))
    return out


def _run_section(
    run_name: str,
    parameters: Mapping[str, Any],
    overrides: Mapping[str, Any],
    figures: FigureReport | None,
    recording: Path | None,
    run_dir: Path,
) -> Section:
    sec = Section(TAIL_TITLES[RUN], RUN, collapsible=True)
    settings = sec.add(Section("Run settings", "run-settings", level=3))
    if not overrides:
        settings.add(Paragraph("This run's --set overrides: none (the pipeline file as written)."))
    else:
        settings.add(Paragraph("This run's --set overrides:"))
        settings.add(Bullets(tuple(f"{k}={json.dumps(v)}" for k, v in overrides.items())))
    rig = sec.add(Section("Rig and parameters", "parameters", level=3))
    prow = flatten_parameters(parameters)
    if prow:
        rig.add(Table(("parameter", "value"), tuple(prow)))
    else:
        rig.add(Paragraph("No parameters were recorded."))
    rec = sec.add(Section("Recording", "recording", level=3))
    if recording is not None:
        rec.add(
            Paragraph(
                (
                    "The rerun recording ",
                    Link(recording.name, _rel(recording, run_dir)),
                    " is rebuilt from the Parquet artifacts (its properties hold the "
                    "provenance above); open it with:",
                )
            )
        )
        rec.add(Code(f"wb view {run_name}"))
    else:
        rec.add(Paragraph("No recording was written for this run."))
    if figures and figures.missing:
        miss = sec.add(Section("Figures not produced", "figures-not-produced", level=3))
        miss.add(
            Bullets(tuple(f"Fig. {s.number} — {s.caption}: {why}" for s, why in figures.missing))
        )
    return sec


def _summary(
    figures: FigureReport | None,
    tables: Sequence[TableOutput],
    recording: Path | None,
    claims: Sequence[Claim],
) -> Paragraph:
    n_fig = len(figures.written) if figures else 0
    text = (
        f"Regenerated from this run's artifacts: {n_fig} thesis figures, {len(tables)} tables"
        + (", one rerun recording." if recording else ".")
    )
    t61 = next((t for t in tables if t.number == "6.1" and t.grids), None)
    if t61 is not None:
        cells = [c for _, row in t61.grids[0].rows for c in row]
        counts = {k: sum(c.verdict == k for c in cells) for k in ("within", "better", "worse")}
        measured = sum(counts.values())
        text += (
            f" Table 6.1: of {measured} measured cells, {counts['within']} within "
            f"{FACTOR:g}× of the thesis, {counts['better']} better, {counts['worse']} worse."
        )
    if claims:
        text += f" Does it reproduce? {len(claims)} claims ({_verdict_counts(claims)})."
    return Paragraph(text)


def _provenance_block(record: RunRecord | None) -> tuple:
    head = Heading("Provenance", 3, "provenance")
    if record is None:
        return (head, Paragraph("No provenance was given to this report."))
    note = Paragraph(
        (
            "Also in ",
            Link(RUN_RECORD_NAME, RUN_RECORD_NAME),
            " and the recording's properties. The report stage is cached: these are the facts "
            "of the run that built this report.",
        )
    )
    return (head, Table(("fact", "value"), tuple(record.rows())), note)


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
    provenance: RunRecord | None = None,
    captions: Mapping[str, str] | None = None,
    sections: Sequence[Section] = (),
) -> Document:
    """The index as a :class:`~workbench.report.document.Document`: the title, a summary,
    the provenance beside the contents, then one collapsible section per thesis chapter
    (its tables, then its figure families), "Beyond the thesis", "Does it reproduce?",
    ``sections`` (the conclusion map and the seed spread, :mod:`workbench.report.write`) and
    the run's details."""
    doc = Document(title)
    doc.add(Heading(title, 1))
    doc.add(_summary(figures, tables, recording, claims))
    doc.add(Columns((_provenance_block(provenance), (Contents("Contents"),))))
    parts = [s for t in tables for s in _table_sections(t, run_dir)]
    parts += _figure_sections(figures, run_dir, captions or {})
    for chapter, name in CHAPTERS.items():
        subs = [s for c, s in parts if c == chapter]
        if subs:
            doc.add(Section(name, chapter_anchor(chapter), blocks=subs, collapsible=True))
    beyond = [s for c, s in parts if c not in CHAPTERS]
    if beyond:
        doc.add(Section(TAIL_TITLES[BEYOND], BEYOND, blocks=beyond, collapsible=True))
    doc.add(_claims_section(claims))
    for extra in sections:
        doc.add(extra)
    doc.add(_run_section(run_name, parameters, overrides or {}, figures, recording, run_dir))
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
    provenance: RunRecord | None = None,
    captions: Mapping[str, str] | None = None,
    sections: Sequence[Section] = (),
) -> tuple[Path, Path]:
    """Write ``index.md`` and ``index.html`` in ``run_dir`` (``reports/<run>``).

    Parameters
    ----------
    parameters : mapping, optional
        Rig and run parameters (nested mappings are flattened to dotted keys).
    claims : iterable of Claim
        The "Does it reproduce?" rows (:mod:`workbench.report.claims`).
    figures : FigureReport, optional
        From :func:`workbench.report.render.write_figures` (or ``draw_planned``).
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
    provenance : RunRecord, optional
        The provenance block at the top (:mod:`workbench.report.provenance`).
    captions : mapping, optional
        Figure number -> the caption under its title (:mod:`workbench.report.captions`).
    sections : sequence of Section
        Extra sections after "Does it reproduce?" (the conclusion map, the seed spread).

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
        provenance=provenance,
        captions=captions,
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
