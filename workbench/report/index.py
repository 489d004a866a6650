"""The report index: ``reports/<run>/index.md`` and ``index.html`` from one structure.

The index links every figure and table, states the rig and the parameters of the run, and
has a "Does it reproduce?" section: for each thesis claim (given as structured input, see
:class:`Claim`) what the thesis says, what this run found, and the verdict, disagreements
included. Markdown and HTML are rendered from the same list of blocks, so they say the same
thing; no Markdown library is needed.

:func:`write_report` is the single call of the pipeline's ``report`` stage: figures, tables,
the rerun recording and the index, from DataFrames loaded from artifacts.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from workbench.report.figures import FAMILIES, FigureReport, write_figures
from workbench.report.tables import (
    TableOutput,
    _fmt,
    compute_time_table,
    table_2_1,
    table_2_2,
    table_3_1,
    table_5_1,
    table_6_1,
)
from workbench.trace import model_columns

#: Default file name of a run's recording.
RECORDING_NAME = "recording.rrd"

_FAMILY_TITLES = {
    "pi_identification": "Chapter 2 — PI model identification (§2.2)",
    "feedforward": "Chapter 2 — Feedforward compensation with the inverse PI model (§2.5)",
    "arx_identification": "Chapter 3 — ARX identification (§3.2)",
    "pi_control": "Chapter 3 — PI control (§3.4)",
    "mpc": "Chapter 4 — MPC (§4.2.2)",
    "ampc": "Chapter 4 — Adaptive MPC (§4.3.2)",
    "bouc_wen": "Chapter 5 — Pseudo Bouc-Wen model and MRAC simulation (§5.2, §5.4)",
    "mrac": "Chapter 5 — MRAC experiments (§5.5)",
}


# ------------------------------------------------------------------ claims
@dataclass(frozen=True)
class Claim:
    """One thesis claim and what the run found.

    Attributes
    ----------
    claim : str
        The claim in words, e.g. "MPC max steady-state error at 30 Hz".
    thesis_value, our_value : str or float
        The numbers (with units in ``unit`` or inside the strings).
    verdict : str
        e.g. ``"reproduces"``, ``"partly"``, ``"does not reproduce"``, ``"not run"``.
    where : str
        Thesis location (table, section, figure).
    unit : str
        Unit of the two values, if numeric.
    note : str
        How the comparison was made, ERRATA items, caveats.
    """

    claim: str
    thesis_value: str | float
    our_value: str | float
    verdict: str
    where: str = ""
    unit: str = ""
    note: str = ""

    @classmethod
    def coerce(cls, c: Claim | Mapping[str, Any]) -> Claim:
        """Accept a :class:`Claim` or a mapping with the same keys."""
        if isinstance(c, Claim):
            return c
        if not isinstance(c, Mapping):
            raise ValueError(f"claims: each claim must be a Claim or a mapping, got {c!r}")
        missing = [k for k in ("claim", "thesis_value", "our_value", "verdict") if k not in c]
        if missing:
            raise ValueError(f"claims: claim {c.get('claim', c)!r} lacks {missing}")
        known = {k: c[k] for k in cls.__dataclass_fields__ if k in c}
        return cls(**known)


def _num(x: str | float, unit: str = "") -> str:
    if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
        v = float(x)
        s = "—" if math.isnan(v) else f"{v:.4g}"
    else:
        s = str(x)
    return f"{s} {unit}".strip() if unit and s != "—" else s


def claims_from_table_6_1(frame: pd.DataFrame, *, factor: float = 2.0) -> list[Claim]:
    """Claims from the long :func:`~workbench.report.tables.table_6_1` frame.

    One claim per cell with a thesis value: "reproduces" when ours is within ``factor`` of
    the thesis's (either way), "better than the thesis" when ours is more than ``factor``
    times smaller, "does not reproduce" when more than ``factor`` times larger, and
    "diverged" for a trial that did. Plus §6.1's ranking claim that MRAC has the smallest
    error, checked per reference.
    """
    if factor <= 1.0 or not math.isfinite(factor):
        raise ValueError(f"factor: must be a finite number > 1, got {factor}")
    need = ("controller", "reference", "ours_percent", "thesis_percent", "ratio_ours_to_thesis")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"frame: missing columns {missing}")
    claims: list[Claim] = []
    for rec in frame.to_dict("records"):
        th = float(rec["thesis_percent"])
        if not math.isfinite(th):
            continue
        ours = float(rec["ours_percent"])
        ratio = float(rec["ratio_ours_to_thesis"])
        status = str(rec.get("status", "ok"))
        if status != "ok":
            verdict = status
        elif 1.0 / factor <= ratio <= factor:
            verdict = "reproduces"
        elif ratio < 1.0 / factor:
            verdict = "better than the thesis"
        else:
            verdict = "does not reproduce"
        note = f"ours ÷ thesis = {ratio:.3g}; agreement band ×{factor:g}"
        text = rec.get("thesis_text_percent", float("nan"))
        if text is not None and math.isfinite(float(text)) and float(text) != th:
            note += f"; the thesis's text says {float(text):g} % (ERRATA 9)"
        claims.append(
            Claim(
                claim=f"{rec['controller']} max steady-state error, {rec['reference']}",
                thesis_value=th,
                our_value=ours,
                verdict=verdict,
                where="Table 6.1",
                unit="%",
                note=note,
            )
        )
    # Every controller the thesis tabulates (both AMPC horizons), not variants beyond it.
    # A diverged or failed trial ranks as the worst: its error counts as infinite (the rule
    # of workbench.stages.claims._ranked), whatever number its metrics hold.
    main = frame[np.isfinite(frame.thesis_percent.astype(float))].copy()
    status = main["status"] if "status" in main.columns else pd.Series("ok", index=main.index)
    err = main.ours_percent.astype(float)
    main["_rank"] = err.where((status.astype(str) == "ok") & np.isfinite(err), math.inf)

    def said(r) -> str:
        st = str(r.get("status", "ok"))
        return f"{r.ours_percent:.3g} %" if st == "ok" else st

    for ref, g in main.groupby("reference", sort=True):
        if "mrac" not in set(g.controller) or len(g) < 2:
            continue
        g = g.sort_values("_rank", kind="stable")
        best = g.iloc[0]
        m = g[g.controller == "mrac"].iloc[0]
        if not math.isfinite(float(best["_rank"])):
            ours = f"no controller ran ok; MRAC {said(m)}"
            wins = False
        else:
            ours = f"best: {best.controller} ({best.ours_percent:.3g} %); MRAC {said(m)}"
            wins = best.controller == "mrac"
        claims.append(
            Claim(
                claim=f"MRAC has the smallest tracking error ({ref})",
                thesis_value="MRAC best",
                our_value=ours,
                verdict="reproduces" if wins else "does not reproduce",
                where="§6.1, Table 6.1",
                note="rule: smallest max steady-state error among the thesis's controllers "
                "(a diverged or failed trial counts as the worst)",
            )
        )
    return claims


# ------------------------------------------------------------------ document model
@dataclass(frozen=True)
class Link:
    text: str
    href: str


Inline = str | Link


@dataclass(frozen=True)
class Block:
    """One block of the document: ``kind`` in h1, h2, h3, p, ul, table, img, code."""

    kind: str
    content: Any
    extra: Any = None


@dataclass
class Document:
    blocks: list[Block] = field(default_factory=list)

    def add(self, kind: str, content: Any, extra: Any = None) -> None:
        self.blocks.append(Block(kind, content, extra))


def _inline_md(parts: Inline | Sequence[Inline]) -> str:
    seq = [parts] if isinstance(parts, str | Link) else list(parts)
    out = []
    for p in seq:
        out.append(f"[{p.text}]({p.href})" if isinstance(p, Link) else str(p))
    return "".join(out)


def _inline_html(parts: Inline | Sequence[Inline]) -> str:
    seq = [parts] if isinstance(parts, str | Link) else list(parts)
    out = []
    for p in seq:
        if isinstance(p, Link):
            out.append(f'<a href="{html.escape(p.href, quote=True)}">{html.escape(p.text)}</a>')
        else:
            out.append(html.escape(str(p)))
    return "".join(out)


def _cell_md(x: Any) -> str:
    return _inline_md(x).replace("|", "\\|").replace("\n", " ")


def render_markdown(doc: Document) -> str:
    """Render the document as GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in doc.blocks:
        if b.kind in ("h1", "h2", "h3"):
            out += ["#" * int(b.kind[1]) + " " + _inline_md(b.content), ""]
        elif b.kind == "p":
            out += [_inline_md(b.content), ""]
        elif b.kind == "ul":
            out += [f"- {_inline_md(item)}" for item in b.content] + [""]
        elif b.kind == "table":
            header, rows = b.content
            out.append("| " + " | ".join(_cell_md(h) for h in header) + " |")
            out.append("|" + "|".join("---" for _ in header) + "|")
            out += ["| " + " | ".join(_cell_md(c) for c in r) + " |" for r in rows]
            out.append("")
        elif b.kind == "img":
            out += [f"![{b.content}]({b.extra})", ""]
        elif b.kind == "code":
            out += ["```", str(b.content), "```", ""]
        else:  # pragma: no cover - internal
            raise ValueError(f"kind: unknown block {b.kind!r}")
    return "\n".join(out).rstrip() + "\n"


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0 1em; }
code, pre { background: #f6f6f6; padding: 0.1em 0.3em; }
.verdict-reproduces { color: #1a7f37; font-weight: 600; }
.verdict-does-not-reproduce { color: #b42318; font-weight: 600; }
"""


def render_html(doc: Document, title: str) -> str:
    """Render the document as a standalone HTML page."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    for b in doc.blocks:
        if b.kind in ("h1", "h2", "h3"):
            out.append(f"<{b.kind}>{_inline_html(b.content)}</{b.kind}>")
        elif b.kind == "p":
            out.append(f"<p>{_inline_html(b.content)}</p>")
        elif b.kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.content) + "</ul>")
        elif b.kind == "table":
            header, rows = b.content
            out.append("<table><thead><tr>")
            out.append("".join(f"<th>{_inline_html(h)}</th>" for h in header))
            out.append("</tr></thead><tbody>")
            for r in rows:
                cells = []
                for h, c in zip(header, r, strict=True):
                    cls = ""
                    if str(h) == "verdict":
                        cls = ' class="verdict-' + str(c).replace(" ", "-") + '"'
                    cells.append(f"<td{cls}>{_inline_html(c)}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
        elif b.kind == "img":
            src = html.escape(str(b.extra), quote=True)
            out.append(f'<img src="{src}" alt="{html.escape(str(b.content))}" loading="lazy">')
        elif b.kind == "code":
            out.append(f"<pre><code>{html.escape(str(b.content))}</code></pre>")
        else:  # pragma: no cover - internal
            raise ValueError(f"kind: unknown block {b.kind!r}")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ the index
def _flatten(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            rows += _flatten(v, key + ".")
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


def _table_rows(t: TableOutput) -> tuple[list[str], list[list[str]]]:
    frame = t.frame
    header = [str(c) for c in frame.columns]
    rows = [
        [_fmt(v, 4 if isinstance(v, float) else None) for v in r]
        for r in frame.itertuples(index=False)
    ]
    return header, rows


def build_index_document(
    run_dir: Path,
    *,
    run_name: str | None = None,
    title: str,
    parameters: Mapping[str, Any],
    claims: Sequence[Claim],
    figures: FigureReport | None,
    tables: Sequence[TableOutput],
    recording: Path | None,
) -> Document:
    """The index as a :class:`Document` (rendered by :func:`render_markdown`/``render_html``)."""
    doc = Document()
    doc.add("h1", title)
    n_fig = len(figures.written) if figures else 0
    doc.add(
        "p",
        f"Regenerated from this run's artifacts: {n_fig} thesis figures, {len(tables)} tables"
        + (", one rerun recording." if recording else "."),
    )
    # --- Does it reproduce?
    doc.add("h2", "Does it reproduce?")
    if claims:
        counts: dict[str, int] = {}
        for c in claims:
            counts[c.verdict] = counts.get(c.verdict, 0) + 1
        doc.add("p", "Verdicts: " + ", ".join(f"{v}: {n}" for v, n in sorted(counts.items())) + ".")
        header = ["claim", "where", "thesis", "this run", "verdict", "note"]
        rows = [
            [
                c.claim,
                c.where,
                _num(c.thesis_value, c.unit),
                _num(c.our_value, c.unit),
                c.verdict,
                c.note,
            ]
            for c in claims
        ]
        doc.add("table", (header, rows))
        disagree = [c for c in claims if c.verdict not in ("reproduces",)]
        if disagree:
            doc.add("h3", "Where this run disagrees with the thesis")
            doc.add(
                "ul",
                [
                    f"{c.claim} ({c.where}): thesis {_num(c.thesis_value, c.unit)}, this run "
                    f"{_num(c.our_value, c.unit)} — {c.verdict}" + (f"; {c.note}" if c.note else "")
                    for c in disagree
                ],
            )
    else:
        doc.add("p", "No claims were given to this report.")
    # --- Rig and parameters
    doc.add("h2", "Rig and parameters")
    prow = _flatten(parameters)
    if prow:
        doc.add("table", (["parameter", "value"], [list(r) for r in prow]))
    else:
        doc.add("p", "No parameters were recorded.")
    # --- Tables
    doc.add("h2", "Tables")
    if tables:
        doc.add(
            "ul",
            [
                [
                    f"{t.title}: ",
                    Link(t.md_path.name, _rel(t.md_path, run_dir)),
                    ", ",
                    Link(t.csv_path.name, _rel(t.csv_path, run_dir)),
                ]
                for t in tables
            ],
        )
        for t in tables:
            doc.add("h3", t.title)
            doc.add("table", _table_rows(t))
            if t.notes:
                doc.add("ul", list(t.notes))
    else:
        doc.add("p", "No tables were written.")
    # --- Figures
    doc.add("h2", "Figures")
    if figures and figures.written:
        by_family: dict[str, list] = {}
        for w in figures.written:
            by_family.setdefault(w.spec.family, []).append(w)
        for fam in FAMILIES:
            ws = by_family.get(fam)
            if not ws:
                continue
            doc.add("h3", _FAMILY_TITLES.get(fam, fam))
            for w in ws:
                links: list[Inline] = [w.spec.title]
                for p in w.paths:
                    links += [" ", Link(f"[{p.suffix[1:]}]", _rel(p, run_dir))]
                if w.spec.note:
                    links.append(f" — {w.spec.note}")
                doc.add("p", links)
                png = next((p for p in w.paths if p.suffix == ".png"), None)
                if png is not None:
                    doc.add("img", w.spec.title, _rel(png, run_dir))
    else:
        doc.add("p", "No figures were written.")
    if figures and figures.missing:
        doc.add("h3", "Figures not produced")
        doc.add("ul", [f"Fig. {s.number} — {s.caption}: {why}" for s, why in figures.missing])
    # --- Recording
    doc.add("h2", "Recording")
    if recording is not None:
        doc.add(
            "p",
            [
                "The rerun recording ",
                Link(recording.name, _rel(recording, run_dir)),
                " is rebuilt from the Parquet artifacts; open it with:",
            ],
        )
        doc.add("code", f"wb view {run_name or run_dir.name}")
    else:
        doc.add("p", "No recording was written for this run.")
    return doc


def write_index(
    run_dir: str | Path,
    *,
    parameters: Mapping[str, Any] | None = None,
    claims: Iterable[Claim | Mapping[str, Any]] = (),
    figures: FigureReport | None = None,
    tables: Sequence[TableOutput] = (),
    recording: str | Path | None = None,
    title: str | None = None,
    run_name: str | None = None,
) -> tuple[Path, Path]:
    """Write ``index.md`` and ``index.html`` in ``run_dir``.

    Parameters
    ----------
    run_dir : str or Path
        The report directory, ``reports/<run>``.
    parameters : mapping, optional
        Rig and run parameters (nested mappings are flattened to dotted keys), e.g.
        ``{"rig": rig.describe(), "seed": 0, "mpc.reference_mode": "preview"}``.
    claims : iterable of Claim or mapping
        The "Does it reproduce?" rows (``claim, thesis_value, our_value, verdict`` and
        optional ``where, unit, note``); see :func:`claims_from_table_6_1`.
    figures : FigureReport, optional
        From :func:`workbench.report.figures.write_figures`.
    tables : sequence of TableOutput
        From the :mod:`workbench.report.tables` functions.
    recording : str or Path, optional
        The run's ``.rrd`` file.
    title : str, optional
        Page title; default "Piezo workbench report — <run name>".
    run_name : str, optional
        The run's name (for the title and the ``wb view <run>`` hint); default the name of
        ``run_dir`` (give it when writing into a scratch directory that is moved later).

    Returns
    -------
    (Path, Path)
        ``index.md`` and ``index.html``.
    """
    rd = Path(run_dir)
    rd.mkdir(parents=True, exist_ok=True)
    cl = [Claim.coerce(c) for c in claims]
    if parameters is not None and not isinstance(parameters, Mapping):
        raise ValueError("parameters: must be a mapping")
    for t in tables:
        if not isinstance(t, TableOutput):
            raise ValueError(f"tables: expected TableOutput items, got {type(t).__name__}")
    rec = Path(recording) if recording is not None else None
    name = run_name or rd.name
    ttl = title or f"Piezo workbench report — {name}"
    doc = build_index_document(
        rd,
        run_name=name,
        title=ttl,
        parameters=parameters or {},
        claims=cl,
        figures=figures,
        tables=list(tables),
        recording=rec,
    )
    md = rd / "index.md"
    ht = rd / "index.html"
    md.write_text(render_markdown(doc), encoding="utf-8")
    ht.write_text(render_html(doc, ttl), encoding="utf-8")
    return md, ht


# ------------------------------------------------------------------ artifacts -> inputs
def trials_from_artifacts(
    traces: pd.DataFrame,
    *,
    compute_times: pd.DataFrame | None = None,
    trial_status: pd.DataFrame | None = None,
    label: str = "",
) -> dict[tuple[str, str], pd.DataFrame]:
    """Split the trials stage's long ``traces`` artifact into one trace per trial.

    Parameters
    ----------
    traces : pandas.DataFrame
        Every sample of every case: ``case_id, controller, reference`` plus the trace columns
        (docs/CONTRACTS.md); ``est_*`` NaN where a controller has no such estimate.
    compute_times : pandas.DataFrame, optional
        ``case_id, k, compute_ns`` (kept apart because it is not deterministic); merged back
        on ``(case_id, k)``.
    trial_status : pandas.DataFrame, optional
        ``case_id, label, ...``; with it only cases whose ``label`` equals ``label`` are kept
        (``""`` = the main campaign, not the sensitivity extras).
    label : str
        Which labelled cases to keep (needs ``trial_status``).

    Returns
    -------
    dict
        ``{(controller, reference): trace}``, each sorted by ``k``, without the case columns
        and without ``est_*`` columns that are NaN throughout.
    """
    if not isinstance(traces, pd.DataFrame):
        raise ValueError("traces: must be a pandas DataFrame")
    need = ["case_id", "controller", "reference", "t_s"]
    missing = [c for c in need if c not in traces.columns]
    if missing:
        raise ValueError(f"traces: missing columns {missing}")
    keep = None
    if trial_status is not None:
        for c in ("case_id", "label"):
            if c not in trial_status.columns:
                raise ValueError(f"trial_status: missing column {c!r}")
        keep = set(trial_status.loc[trial_status["label"].fillna("") == label, "case_id"])
    if compute_times is not None:
        for c in ("case_id", "k", "compute_ns"):
            if c not in compute_times.columns:
                raise ValueError(f"compute_times: missing column {c!r}")
    out: dict[tuple[str, str], pd.DataFrame] = {}
    for case_id, tr in traces.groupby("case_id", sort=False):
        if keep is not None and case_id not in keep:
            continue
        df = tr.sort_values("k") if "k" in tr.columns else tr
        c, r = str(df["controller"].iloc[0]), str(df["reference"].iloc[0])
        if (c, r) in out:
            raise ValueError(
                f"traces: two cases for ({c}, {r}); pass trial_status to keep one label"
            )
        df = df.drop(columns=["case_id", "controller", "reference"]).reset_index(drop=True)
        if compute_times is not None and "compute_ns" not in df.columns:
            ct = compute_times[compute_times["case_id"] == case_id][["k", "compute_ns"]]
            df = df.merge(ct, on="k", how="left", validate="one_to_one")
        dead = [
            col
            for col in df.columns
            if str(col).startswith("est_")
            and not np.isfinite(np.asarray(df[col], dtype=np.float64)).any()
        ]
        out[(c, r)] = df.drop(columns=dead)
    return out


# ------------------------------------------------------------------ one call
@dataclass(frozen=True)
class ReportOutput:
    """Everything :func:`write_report` wrote."""

    index_md: Path
    index_html: Path
    figures: FigureReport
    tables: tuple[TableOutput, ...]
    recording: Path | None
    claims: tuple[Claim, ...]


def write_report(
    run_dir: str | Path,
    *,
    trials: Mapping | None = None,
    identification: Mapping[str, pd.DataFrame] | None = None,
    simulations: Mapping[str, pd.DataFrame] | None = None,
    pi_model: pd.DataFrame | None = None,
    pi_A: float | None = None,
    inverse: pd.DataFrame | None = None,
    identified_inverse: pd.DataFrame | None = None,
    inverse_printed_recipe: pd.DataFrame | None = None,
    arx: Mapping[str, Mapping[str, float]] | pd.DataFrame | None = None,
    mrac_settings: pd.DataFrame | None = None,
    metrics: pd.DataFrame | None = None,
    metrics_value_column: str = "max_ss_error_percent",
    compute_time: pd.DataFrame | None = None,
    parameters: Mapping[str, Any] | None = None,
    claims: Iterable[Claim | Mapping[str, Any]] = (),
    table_6_1_claims: bool = True,
    agreement_factor: float = 2.0,
    formats: str | Sequence[str] = ("png",),
    controller_alias: Mapping[str, str] | None = None,
    recording: bool = True,
    title: str | None = None,
    run_name: str | None = None,
    figures: FigureReport | None = None,
) -> ReportOutput:
    """Write the whole report of one run into ``run_dir`` (``reports/<run>``).

    Layout: ``figures/fig_<ch>_<nn>.png``, ``tables/table_*.{csv,md}``, ``recording.rrd``,
    ``index.md``, ``index.html``. Every input is optional; what is missing is listed in the
    index ("Figures not produced") rather than failing the report.

    Parameters
    ----------
    trials : mapping, optional
        ``{(controller, reference): trace}`` (:func:`trials_from_artifacts` builds it from the
        trials stage's ``traces``, ``compute_times``, ``trial_status``).
    identification : mapping, optional
        ``{"pi": pi_fit_trace, "arx": arx_fit_trace}`` (``t_s, u_V, y_um`` and ``y_model_um``
        or ``y_<model>_um`` columns).
    simulations : mapping, optional
        ``{"bouc_wen_loop": ..., "mrac_simulation": ...}`` (the simulate stage's outputs).
    pi_model, pi_A
        Table 2.1 (:func:`~workbench.report.tables.table_2_1`): the ``pi_model`` artifact and
        A (µm/V) if its ``attrs`` do not carry it.
    inverse, identified_inverse, inverse_printed_recipe
        Table 2.2 (``table_2_2``): the inverse of Table 2.1 by the equations (the
        ``inverse_table_2_2`` artifact fits), the inverse of the identified model
        (``inverse_pi``), and the recipe that reproduces the print.
    arx
        Table 3.1 (``table_3_1``): the ``arx_models`` artifact or ``{method: params}``.
    mrac_settings
        Table 5.1 (``table_5_1``).
    metrics
        Table 6.1 (``table_6_1``): long format ``controller, reference,
        <metrics_value_column>`` [%], optional ``status``, ``label``; with a ``label`` column
        only the main campaign (``label == ""``) is tabulated. With ``compute_mean_ns`` it
        also gives the compute-time table, unless ``compute_time`` is given.
    compute_time
        The metrics stage's ``compute_time`` artifact (``mean_us`` ...), for
        ``compute_time_table``.
    parameters : mapping, optional
        Rig and run parameters for the index and the recording.
    claims : iterable
        Extra "Does it reproduce?" rows; with ``table_6_1_claims`` the Table 6.1 cells are
        added by :func:`claims_from_table_6_1` (agreement band ``agreement_factor``).
    formats : str or sequence
        Figure formats (``"png"``, ``"pdf"``, ``"svg"``).
    recording : bool
        Rebuild ``recording.rrd`` with :func:`workbench.trace.rerun_sink.build_recording`.
    title, run_name : str, optional
        See :func:`write_index`; links in the index are relative, so ``run_dir`` may be a
        scratch directory (the pipeline's ``ctx.output_dir``) moved into place afterwards.
    figures : FigureReport, optional
        Figures already written into ``run_dir/figures`` (e.g. rendered in parallel with
        :func:`~workbench.report.figures.figure_tasks`, ``render_figure_task`` and
        ``write_rendered``); then no figure is drawn here and ``formats`` and
        ``controller_alias`` are not used. Default: :func:`write_figures` draws them.
    """
    rd = Path(run_dir)
    rd.mkdir(parents=True, exist_ok=True)
    if figures is not None and not isinstance(figures, FigureReport):
        raise ValueError(f"figures: must be a FigureReport, got {type(figures).__name__}")
    fig = figures
    if fig is None:
        fig = write_figures(
            rd / "figures",
            trials=trials,
            identification=identification,
            simulations=simulations,
            formats=formats,
            controller_alias=controller_alias,
        )
    tdir = rd / "tables"
    tables: list[TableOutput] = []
    if pi_model is not None:
        tables.append(table_2_1(pi_model, tdir, A=pi_A))
    if inverse is not None or identified_inverse is not None:
        tables.append(
            table_2_2(
                inverse,
                tdir,
                identified_inverse=identified_inverse,
                printed_recipe=inverse_printed_recipe,
            )
        )
    if arx is not None:
        tables.append(table_3_1(arx, tdir))
    if mrac_settings is not None:
        tables.append(table_5_1(mrac_settings, tdir))
    all_claims = [Claim.coerce(c) for c in claims]
    if metrics is not None:
        main = metrics
        if "label" in metrics.columns:
            main = metrics[metrics["label"].fillna("") == ""]
        t61 = table_6_1(main, tdir, value_column=metrics_value_column)
        tables.append(t61)
        if table_6_1_claims:
            all_claims += claims_from_table_6_1(t61.frame, factor=agreement_factor)
        if compute_time is None and "compute_mean_ns" in main.columns:
            tables.append(compute_time_table(main, tdir))
    if compute_time is not None:
        ct = compute_time
        if "label" in ct.columns:
            ct = ct[ct["label"].fillna("") == ""]
        tables.append(compute_time_table(ct, tdir))
    rec_path: Path | None = None
    if recording:
        from workbench.trace.rerun_sink import build_recording

        ident_rec = {
            k: v
            for k, v in (identification or {}).items()
            if {"t_s", "u_V", "y_um"} <= set(v.columns) and model_columns(v)
        }
        rec_path = build_recording(
            rd / RECORDING_NAME,
            trials or {},
            ident_rec,
            parameters={k: v for k, v in _flatten(parameters or {})},
        )
    md, ht = write_index(
        rd,
        parameters=parameters,
        claims=all_claims,
        figures=fig,
        tables=tables,
        recording=rec_path,
        title=title,
        run_name=run_name,
    )
    return ReportOutput(md, ht, fig, tuple(tables), rec_path, tuple(all_claims))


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
    "Claim",
    "RECORDING_NAME",
    "ReportOutput",
    "build_index_document",
    "claims_from_table_6_1",
    "render_html",
    "render_markdown",
    "resolve_recording",
    "trials_from_artifacts",
    "write_index",
    "write_report",
]
