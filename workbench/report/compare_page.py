"""``wb report --compare RUN_A RUN_B``: read two runs, write one comparison page.

A run is a data folder (``data/<pipeline>``, the one with ``wb.lock.json``) or a report folder
(``reports/<pipeline>``, whose data folder is ``../../data/<pipeline>``). From each it reads the
manifest (per-stage parameters and code hashes), the metrics stage's ``table_6_1`` and
``case_metrics`` artifacts, the chosen trials' rows of the trials stage's ``traces`` and, when
there is one, the report's ``run.json`` beside it. The comparison itself is
:mod:`workbench.report.compare`; this module lays it out as a
:class:`~workbench.report.document.Document` and writes ``index.md``, ``index.html`` and
``figures/overlay_<variant>_<reference>.png``.

Everything is read and drawn before anything is written, so a bad folder or ``--trial`` leaves
the output directory as it was.
"""

from __future__ import annotations

import io
import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from workbench.reference.catalogue import REFERENCES, main_campaign
from workbench.report import compare
from workbench.report.document import (
    Bullets,
    Code,
    Document,
    Heading,
    Image,
    Paragraph,
    Table,
    format_value,
    render_html,
    render_markdown,
)
from workbench.report.provenance import RUN_RECORD_NAME, read_run_record
from workbench.report.vocabulary import reference_label, variant_label

#: The manifest's file name in a data folder (:mod:`workbench.pipeline.store`).
MANIFEST_NAME = "wb.lock.json"
#: Overlays drawn when no ``--trial`` is given: the first moved cells, at most this many.
DEFAULT_MAX_OVERLAYS = 12
#: The trace columns an overlay draws.
TRACE_COLUMNS = ("case_id", "t_s", "yd_um", "y_um", "e_um")


@dataclass(frozen=True)
class Run:
    """One side of the comparison.

    Attributes
    ----------
    label : str
        What the page calls it (the part of its path that differs from the other run's).
    data_dir : Path
        Its data folder.
    stages : dict
        Stage name -> manifest entry (``wb.lock.json``'s ``stages``, each checked against the
        manifest schema).
    run_record : dict or None
        ``run.json`` of its report, when there is one.
    """

    label: str
    data_dir: Path
    stages: Mapping[str, Mapping[str, Any]]
    run_record: Mapping[str, Any] | None

    def artifact_path(self, artifact: str) -> Path:
        """Where the stage that built ``artifact`` put it
        (``<data_dir>/<stage>/<artifact>.parquet``); ``ValueError`` when no stage of this run
        built it or the file is gone."""
        for stage, entry in self.stages.items():
            if artifact in entry.get("outputs", {}):
                path = self.data_dir / stage / f"{artifact}.parquet"
                if not path.is_file():
                    raise ValueError(f"{self.data_dir}: artifact {artifact!r} is missing ({path})")
                return path
        raise ValueError(
            f"{self.data_dir}: no stage built {artifact!r}; run `wb pipeline` there first"
        )

    def read(self, artifact: str) -> pd.DataFrame:
        from workbench.pipeline import read_artifact

        return read_artifact(self.artifact_path(artifact))


def data_folder(folder: str | os.PathLike) -> Path:
    """The data folder of a data or report folder (see the module docstring); ``ValueError``
    naming the folder when it is neither."""
    p = Path(folder)
    if not p.is_dir():
        raise ValueError(f"{folder}: no such folder")
    if (p / MANIFEST_NAME).is_file():
        return p
    sibling = p.resolve().parent.parent / "data" / p.resolve().name
    if p.resolve().parent.name == "reports" and (sibling / MANIFEST_NAME).is_file():
        return sibling
    raise ValueError(
        f"{folder}: not a data folder (no {MANIFEST_NAME}) nor a report folder with one in"
        f" ../../data/{p.resolve().name}"
    )


def read_stages(manifest: Path) -> dict[str, dict[str, Any]]:
    """The manifest's stage entries, each checked against the manifest schema
    (:class:`workbench.pipeline.manifest.ManifestEntry`); ``ValueError`` naming the file."""
    from workbench.pipeline.manifest import MANIFEST_FORMAT, ManifestEntry, ManifestError

    try:
        data = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{manifest}: cannot read the manifest ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("stages"), dict):
        raise ValueError(f"{manifest}: not a manifest (expected an object with 'stages')")
    if data.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{manifest}: format {data.get('format')!r}, expected {MANIFEST_FORMAT}")
    for stage, raw in data["stages"].items():
        try:
            ManifestEntry.from_dict(raw, f"stages.{stage}")
        except ManifestError as exc:
            raise ValueError(f"{manifest}: {exc}") from None
    return data["stages"]


def _report_dir(data_dir: Path) -> Path:
    return data_dir.resolve().parent.parent / "reports" / data_dir.resolve().name


def _run_record(report_dir: Path) -> dict[str, Any] | None:
    """The report's ``run.json`` (:func:`workbench.report.provenance.read_run_record`) as a
    mapping, or None when the report has none (a run that stopped before the report)."""
    if not (report_dir / RUN_RECORD_NAME).is_file():
        return None
    return read_run_record(report_dir).to_dict()


def labels(a: str | os.PathLike, b: str | os.PathLike) -> tuple[str, str]:
    """Short names of two run folders: the last path parts where they differ (``clone1`` and
    ``clone2`` for ``clone1/data/thesis`` and ``clone2/data/thesis``)."""
    pa, pb = Path(a).resolve().parts, Path(b).resolve().parts
    n = min(len(pa), len(pb))
    for i in range(1, n + 1):
        if pa[-i] != pb[-i]:
            return pa[-i], pb[-i]
    return "A", "B"


def load_run(folder: str | os.PathLike, label: str) -> Run:
    """Read one run's manifest (and ``run.json``, when present)."""
    d = data_folder(folder)
    stages = read_stages(d / MANIFEST_NAME)
    given = Path(folder)
    record_dir = given if not (given / MANIFEST_NAME).is_file() else _report_dir(d)
    return Run(label, d, stages, _run_record(record_dir))


def _case_ids(case_metrics: pd.DataFrame) -> dict[tuple[str, str], str]:
    main = main_campaign(case_metrics)
    return {
        (c, r): cid
        for c, r, cid in zip(main["controller"], main["reference"], main["case_id"], strict=True)
    }


def read_traces(run: Run, case_ids: Mapping[tuple[str, str], str]) -> dict[tuple[str, str], Any]:
    """The traces of the given main-campaign trials (only their rows and the overlay's
    columns are read from the Parquet file)."""
    import pyarrow.parquet as pq

    if not case_ids:
        return {}
    path = run.artifact_path("traces")
    table = pq.read_table(
        path, columns=list(TRACE_COLUMNS), filters=[("case_id", "in", sorted(case_ids.values()))]
    )
    df = table.to_pandas()
    by_id = {cid: g.sort_values("t_s") for cid, g in df.groupby("case_id", sort=False)}
    return {cell: by_id[cid] for cell, cid in case_ids.items() if cid in by_id}


def overlay_png(
    cell: tuple[str, str], trace_a: pd.DataFrame | None, trace_b: pd.DataFrame | None,
    label_a: str, label_b: str,
) -> bytes:  # fmt: skip
    """One trial of both runs on the same axes: the reference and both outputs over the whole
    trial, then a zoom on the reference's last window (``REFERENCES[...].zoom_window_s``): both
    outputs and both tracking errors; PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variant, reference = cell
    fig, (full, zoom, err) = plt.subplots(3, 1, figsize=(8.0, 8.4), layout="constrained")
    fig.suptitle(f"{variant_label(variant)}, {reference_label(reference)}: {label_a} vs {label_b}")
    shown = [(trace_a, label_a, "-"), (trace_b, label_b, "--")]  # solid A, dashed B
    ref_trace = trace_a if trace_a is not None else trace_b
    t_end = float(ref_trace["t_s"].iloc[-1])
    window = REFERENCES[reference].zoom_window_s if reference in REFERENCES else t_end
    lo = max(t_end - window, float(ref_trace["t_s"].iloc[0]))
    for ax, part in ((full, None), (zoom, lo)):
        tr = ref_trace if part is None else ref_trace[ref_trace["t_s"] >= part]
        ax.plot(tr["t_s"], tr["yd_um"], color="0.35", lw=1.2, label="reference y_d")
        for t, lab, sty in shown:
            if t is None:
                continue
            t = t if part is None else t[t["t_s"] >= part]
            ax.plot(t["t_s"], t["y_um"], lw=0.8, ls=sty, label=f"measured y, {lab}")
        ax.set_ylabel("displacement (µm)")
        ax.set_xlabel("time t (s)")
    zoom.set_title(f"zoom: last {t_end - lo:.3g} s", fontsize=9, color="0.25")
    for t, lab, sty in shown:
        if t is not None:
            t = t[t["t_s"] >= lo]
            err.plot(t["t_s"], t["e_um"], lw=0.7, ls=sty, label=f"error e = y_d − y, {lab}")
    err.axhline(0.0, color="0.4", lw=0.7)
    err.set_title(f"tracking error, last {t_end - lo:.3g} s", fontsize=9, color="0.25")
    err.set_ylabel("error e (µm)")
    err.set_xlabel("time t (s)")
    for ax in (full, zoom, err):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _value(x: Any) -> str:
    if x is compare.ABSENT:
        return "(absent)"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, dict):
        return json.dumps(x, sort_keys=True)
    return format_value(x)


def _overrides_text(o: Mapping[str, Any] | None) -> str:
    if o is None:
        return "not recorded (no stage that records them was built)"
    return ", ".join(f"{k}={_value(v)}" for k, v in sorted(o.items())) or "none"


def _figure_name(cell: tuple[str, str]) -> str:
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{cell[0]}_{cell[1]}")
    return f"figures/overlay_{safe}.png"


@dataclass(frozen=True)
class Comparison:
    """What the page shows (all computed before anything is written)."""

    a: Run
    b: Run
    params: list[compare.ParamChange]
    one_sided: dict[str, str]
    code: list[str]
    table: pd.DataFrame
    verdicts: list[compare.VerdictChange]
    overlays: dict[tuple[str, str], bytes]
    overlay_note: str
    rtol: float
    atol: float


def build_comparison(
    folder_a: str | os.PathLike,
    folder_b: str | os.PathLike,
    *,
    trials: Sequence[str] = (),
    rtol: float = compare.DEFAULT_RTOL,
    atol: float = compare.DEFAULT_ATOL_PERCENT,
    max_overlays: int = DEFAULT_MAX_OVERLAYS,
) -> Comparison:
    """Read both runs and compare them (see :mod:`workbench.report.compare`).

    ``trials`` are ``VARIANT/REFERENCE`` cells to overlay; default the moved Table 6.1 cells
    (the first ``max_overlays``).
    """
    la, lb = labels(folder_a, folder_b)
    a, b = load_run(folder_a, la), load_run(folder_b, lb)
    t_a, t_b = a.read("table_6_1"), b.read("table_6_1")
    m_a, m_b = a.read("case_metrics"), b.read("case_metrics")
    table = compare.diff_table_6_1(t_a, t_b, rtol=rtol, atol=atol)
    verdicts = compare.changed_verdicts(compare.run_claims(t_a, m_a), compare.run_claims(t_b, m_b))
    ids_a, ids_b = _case_ids(m_a), _case_ids(m_b)
    known = sorted(set(ids_a) | set(ids_b))
    if trials:
        cells = list(dict.fromkeys(compare.parse_trial(t, known) for t in trials))
        note = "the trials asked for (--trial)"
    else:
        moved = [c for c in compare.moved_cells(table) if c in set(known)]
        cells = moved[:max_overlays]
        note = "the moved cells" + (
            f" (the first {max_overlays} of {len(moved)}; choose others with --trial)"
            if len(moved) > max_overlays
            else ""
        )
    tr_a = read_traces(a, {c: ids_a[c] for c in cells if c in ids_a})
    tr_b = read_traces(b, {c: ids_b[c] for c in cells if c in ids_b})
    overlays = {
        c: overlay_png(c, tr_a.get(c), tr_b.get(c), la, lb) for c in cells if c in tr_a or c in tr_b
    }
    return Comparison(
        a, b, compare.diff_params(a.stages, b.stages), compare.one_sided_stages(a.stages, b.stages),
        compare.code_changes(a.stages, b.stages), table, verdicts, overlays, note, rtol, atol,
    )  # fmt: skip


def _record_rows(a: Mapping[str, Any] | None, b: Mapping[str, Any] | None) -> list[tuple]:
    fa = compare.flatten(a or {})
    fb = compare.flatten(b or {})
    return [
        (k, _value(fa.get(k, compare.ABSENT)), _value(fb.get(k, compare.ABSENT)))
        for k in sorted(set(fa) | set(fb))
        if fa.get(k, compare.ABSENT) != fb.get(k, compare.ABSENT)
    ]


def _table_rows(table: pd.DataFrame) -> list[tuple]:
    rows = []
    for r in table.to_dict("records"):
        status = r["status_a"] if r["status_a"] == r["status_b"] else (
            f"{r['status_a'] or '—'} → {r['status_b'] or '—'}"
        )  # fmt: skip
        mark = f"only in {r['only_in']}" if r["only_in"] else ("moved" if r["moved"] else "")
        d = float(r["delta_percent"])
        rows.append(
            (
                r["controller"],
                r["reference"],
                format_value(float(r["thesis_percent"])),
                format_value(float(r["measured_a_percent"])),
                format_value(float(r["measured_b_percent"])),
                "—" if d != d else ("0" if d == 0 else f"{d:+.4g}"),
                status,
                mark,
            )
        )
    return rows


def comparison_document(c: Comparison) -> Document:
    """The page: runs, parameters, Table 6.1 deltas, changed verdicts, overlays."""
    la, lb = c.a.label, c.b.label
    doc = Document(f"Piezo workbench comparison — {la} vs {lb}")
    doc.add(Heading(doc.title, 1))
    doc.add(Bullets((f"A = {la}: {c.a.data_dir}", f"B = {lb}: {c.b.data_dir}")))

    doc.add(Heading("Parameters that differ"))
    if c.params:
        doc.add(
            Table(
                ("parameter", f"A ({la})", f"B ({lb})"),
                tuple((p.key, _value(p.a), _value(p.b)) for p in c.params),
            )
        )
    else:
        doc.add(Paragraph("None: every stage both runs built has the same parameters."))
    if c.one_sided:
        built = ", ".join(f"{s} ({side} only)" for s, side in c.one_sided.items())
        doc.add(Paragraph(f"Stages built in one run only (not compared): {built}."))
    doc.add(
        Paragraph(
            "From each run's manifest (wb.lock.json: every stage's parameters and seed as it was"
            f" built). --set overrides: A {_overrides_text(compare.overrides(c.a.stages))}; B"
            f" {_overrides_text(compare.overrides(c.b.stages))}."
        )
    )
    if c.code:
        doc.add(Paragraph(f"Code that differs ({len(c.code)} modules or data packages):"))
        doc.add(Code("\n".join(c.code)))
    else:
        doc.add(Paragraph("Code: the same in every stage (equal code hashes)."))
    records = _record_rows(c.a.run_record, c.b.run_record)
    if c.a.run_record is not None or c.b.run_record is not None:
        doc.add(Heading("Run records that differ (run.json)", 3))
        doc.add(Table(("field", f"A ({la})", f"B ({lb})"), tuple(records)) if records else
                Paragraph("None."))  # fmt: skip

    n_moved = int(c.table["moved"].sum())
    doc.add(Heading("Table 6.1: B − A"))
    doc.add(
        Paragraph(
            f"{n_moved} of {len(c.table)} cells moved. Max steady-state error (%) of each run;"
            f" Δ = B − A in percentage points. A cell moved when |Δ| > {c.atol:g} +"
            f" {c.rtol:g} × max(|A|, |B|), when its status changed, or when only one run has it."
        )
    )
    doc.add(
        Table(
            (
                "variant",
                "reference",
                "thesis (%)",
                f"A {la} (%)",
                f"B {lb} (%)",
                "Δ (pp)",
                "status",
                "moved",
            ),
            tuple(_table_rows(c.table)),
        )  # fmt: skip
    )

    doc.add(Heading("Verdicts that changed"))
    doc.add(
        Paragraph(
            "Each run's verdicts by the report's rules (workbench.report.claims: every Table"
            " 6.1 cell, §6.1's conclusions, ERRATA 5 and the variants beyond the thesis; the"
            " compute-time claims are not deterministic and are left out)."
        )
    )
    if c.verdicts:
        doc.add(
            Table(
                ("claim", "where", f"verdict A ({la})", f"verdict B ({lb})", "ours A", "ours B"),
                tuple(
                    (
                        v.claim,
                        v.where,
                        v.verdict_a,
                        v.verdict_b,
                        _claim_value(v.ours_a, v.unit),
                        _claim_value(v.ours_b, v.unit),
                    )
                    for v in c.verdicts
                ),
            )  # fmt: skip
        )
    else:
        doc.add(Paragraph("None."))

    doc.add(Heading("Overlays"))
    if c.overlays:
        doc.add(Paragraph(f"Trials drawn: {c.overlay_note}. Solid: A ({la}); dashed: B ({lb})."))
        for cell in c.overlays:
            doc.add(Heading(f"{variant_label(cell[0])}, {reference_label(cell[1])}", 3))
            doc.add(Image(f"{cell[0]}/{cell[1]}: {la} vs {lb}", _figure_name(cell)))
    else:
        doc.add(Paragraph("None: no cell moved (choose trials with --trial VARIANT/REFERENCE)."))
    return doc


def _claim_value(x: str | float, unit: str) -> str:
    from workbench.report.claims import format_claim_value

    return format_claim_value(x, unit)


def default_out_dir(c: Comparison, reports_dir: str | os.PathLike | None = None) -> Path:
    """``<reports_dir>/compare-<A>-<B>`` (labels made file-name safe); by default in run B's
    project, beside its report (``<project>/reports``, whatever the current directory)."""

    def safe(s: str) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", s).strip("_") or "run"

    top = _report_dir(c.b.data_dir).parent if reports_dir is None else Path(reports_dir)
    return top / f"compare-{safe(c.a.label)}-{safe(c.b.label)}"


def write_comparison(c: Comparison, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``index.md``, ``index.html`` and the overlay figures in ``out_dir``; each file
    atomically. Returns the two pages."""
    from workbench.pipeline.store import atomic_write_bytes

    out = Path(out_dir)
    doc = comparison_document(c)
    for cell, png in c.overlays.items():
        path = out / _figure_name(cell)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, png)
    out.mkdir(parents=True, exist_ok=True)
    md, ht = out / "index.md", out / "index.html"
    atomic_write_bytes(md, render_markdown(doc).encode("utf-8"))
    atomic_write_bytes(ht, render_html(doc).encode("utf-8"))
    return md, ht


__all__ = [
    "Comparison",
    "Run",
    "build_comparison",
    "comparison_document",
    "data_folder",
    "default_out_dir",
    "labels",
    "load_run",
    "overlay_png",
    "read_stages",
    "read_traces",
    "write_comparison",
]
