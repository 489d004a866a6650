"""The conclusion map (issue 10): Table 6.1's verdicts as a function of the plant.

The sweep ``pipelines/sweeps/conclusion_map.toml`` (``wb sweep --from ...``) runs the six
thesis controllers on the four references of §2.4 on a grid of driver time constants
τ = R·C × Table 1.1 loop widths, each point re-identified on its rig, and writes its
``case_metrics`` to :data:`RESULT` (``[sweep] name``). The report stage names that file in
``optional_path_params``: when it exists, the report draws :func:`plot_conclusion_map` and the
τ-range table (:func:`tau_ranges`); otherwise the section names :data:`COMMAND`.

Every verdict is the report's one rule (:mod:`workbench.report.claims`): a plant point's
Table 6.1 cells are judged by :func:`~workbench.report.claims.cell_verdict` (×2 band), its
§6.1 conclusions by :func:`~workbench.report.claims.chapter_6_claims` and the MRAC-best
ranking of :func:`~workbench.report.claims.claims_from_table_6_1`, each on that point's case
metrics. A conclusion *holds* at a point when its verdict there is "reproduces".
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.comparison import table_6_1
from workbench.reference.catalogue import REFERENCES, thesis_cell
from workbench.report.claims import (
    NOT_MEASURED,
    THESIS_ROWS,
    cell_verdict,
    chapter_6_claims,
    claims_from_table_6_1,
    rank_by_error,
)
from workbench.report.document import Image, Link, Paragraph, Section, Table, format_value
from workbench.report.table_files import TableOutput, write_table
from workbench.report.vocabulary import reference_label, variant_label

#: The sweep declaration.
SWEEP_FILE = "pipelines/sweeps/conclusion_map.toml"
#: What the report reads (the sweep's ``[sweep] name`` directory in the thesis pipeline's store).
RESULT = "data/thesis/sweeps/conclusion_map/case_metrics.parquet"
#: The command that builds :data:`RESULT`.
COMMAND = f"wb sweep --from {SWEEP_FILE}"
#: The sweep's columns: the driver resistance axis and the width axis (label = width in %).
R_COLUMN = "rig.driver_R_ohm"
WIDTH_COLUMN = "rig"
#: File stem of the figure.
FIGURE_STEM = "conclusion_map"
#: The index section's title and anchor.
SECTION_TITLE = "Conclusion map: Table 6.1 as a function of the plant"
SECTION_ANCHOR = "conclusion-map"
#: The issue-10 goal at a plant point: this many of the 24 thesis cells within the ×2 band,
#: and MRAC within this factor at every reference.
GOAL_CELLS = 22
GOAL_MRAC_FACTOR = 2.5


def plant_columns(sweep: pd.DataFrame, capacitance_uF: float) -> pd.DataFrame:
    """``sweep`` with ``tau_ms`` = R·C and ``width_percent`` (the width axis's label)."""
    missing = [c for c in (R_COLUMN, WIDTH_COLUMN, "controller", "reference") if c not in sweep]
    if missing:
        raise ValueError(f"sweep: missing columns {missing} (is it {RESULT}?)")
    if not (capacitance_uF > 0 and math.isfinite(capacitance_uF)):
        raise ValueError(f"capacitance_uF: must be a positive number, got {capacitance_uF}")
    width = [_width(v) for v in sweep[WIDTH_COLUMN]]
    tau_ms = sweep[R_COLUMN].astype(float) * capacitance_uF * 1e-3  # Ω·µF = µs
    return sweep.assign(tau_ms=tau_ms.to_numpy(), width_percent=width)


def _width(label: object) -> float:
    m = re.fullmatch(r"\s*([0-9.]+)\s*%?\s*", str(label))
    if m is None:
        raise ValueError(f"sweep: width label {label!r} is not a number of percent")
    return float(m.group(1))


def _groups(points: pd.DataFrame):
    main = points[points["label"].fillna("") == ""] if "label" in points else points
    return main.groupby(["width_percent", "tau_ms"], sort=True)


def point_summary(points: pd.DataFrame, factor: float = 2.0) -> pd.DataFrame:
    """One row per plant point: how many thesis cells are within ``factor`` (``n_within``,
    of ``n_cells``; ``n_not_measured``), MRAC's largest ours ÷ thesis, whether the issue-10
    goal holds, and the best thesis controller per reference (``best_<ref>``)."""
    rows = []
    for (width, tau), g in _groups(points):
        g = g[g["controller"].isin(THESIS_ROWS)]
        verdicts, mrac = [], []
        for r in g.itertuples():
            ratio = float(r.max_ss_error_percent) / thesis_cell(r.controller, r.reference)
            verdicts.append(cell_verdict(r.status, ratio, factor))
            if r.controller == "mrac":
                mrac.append(ratio if r.status == "ok" else math.inf)
        n_within = sum(v in ("reproduces", "better than the thesis") for v in verdicts)
        row = {
            "width_percent": width,
            "tau_ms": tau,
            "n_cells": len(verdicts),
            "n_within": n_within,
            "n_not_measured": sum(v == NOT_MEASURED for v in verdicts),
            "mrac_max_ratio": max(mrac) if mrac else math.nan,
        }
        row["goal_met"] = bool(n_within >= GOAL_CELLS and mrac and max(mrac) <= GOAL_MRAC_FACTOR)
        for ref in REFERENCES:
            ranked, missing = rank_by_error(g[g["reference"] == ref], "max_ss_error_percent")
            ok = ranked[np.isfinite(ranked["_rank"].astype(float))]
            row[f"best_{ref}"] = "" if missing or ok.empty else str(ok.iloc[0]["controller"])
        rows.append(row)
    return pd.DataFrame(rows)


def conclusion_verdicts(points: pd.DataFrame) -> pd.DataFrame:
    """Long table ``width_percent, tau_ms, conclusion, verdict``: every §6.1 conclusion and
    MRAC-best ranking (per reference) judged on each plant point's case metrics, plus the
    issue-10 goal (:data:`GOAL_CELLS`, :data:`GOAL_MRAC_FACTOR`)."""
    summary = point_summary(points).set_index(["width_percent", "tau_ms"])
    rows = []
    for (width, tau), g in _groups(points):
        claims = chapter_6_claims(g) + [
            c for c in claims_from_table_6_1(table_6_1(g)) if c.claim.startswith("MRAC has")
        ]
        for c in claims:
            rows.append((width, tau, c.claim, c.verdict))
        met = bool(summary.loc[(width, tau), "goal_met"])
        rows.append(
            (
                width,
                tau,
                f"≥ {GOAL_CELLS} of 24 cells within ×2 and MRAC within ×{GOAL_MRAC_FACTOR:g}",
                "reproduces" if met else "does not reproduce",
            )
        )
    return pd.DataFrame(rows, columns=["width_percent", "tau_ms", "conclusion", "verdict"])


def _fmt_tau(x: float) -> str:
    return f"{x:.2g}"


def tau_intervals(taus: list[float], holds: list[bool]) -> str:
    """The grid τ where a conclusion holds, as runs of neighbouring grid points:
    ``"0.01–0.29 ms"``, several runs joined by ``", "``, ``"none"`` when it never holds,
    ``"all (a–b ms)"`` when it holds at every point."""
    if len(taus) != len(holds):
        raise ValueError("holds: must have one entry per tau")
    if not any(holds):
        return "none"
    runs, start = [], None
    for i, h in enumerate([*holds, False]):
        if h and start is None:
            start = i
        elif not h and start is not None:
            lo, hi = taus[start], taus[i - 1]
            runs.append(_fmt_tau(lo) if lo == hi else f"{_fmt_tau(lo)}–{_fmt_tau(hi)}")
            start = None
    text = ", ".join(runs) + " ms"
    return f"all ({text})" if all(holds) else text


def tau_ranges(verdicts: pd.DataFrame) -> pd.DataFrame:
    """One row per conclusion, one column per width (``width_<w>_percent``): the τ range in
    which it holds (:func:`tau_intervals`), in the order the conclusions first appear."""
    widths = sorted(set(verdicts["width_percent"]))
    out = []
    for conclusion in dict.fromkeys(verdicts["conclusion"]):
        row = {"conclusion": conclusion}
        for w in widths:
            g = verdicts[(verdicts.conclusion == conclusion) & (verdicts.width_percent == w)]
            g = g.sort_values("tau_ms")
            row[f"width_{w:g}_percent"] = tau_intervals(
                list(g["tau_ms"]), list(g["verdict"] == "reproduces")
            )
        out.append(row)
    return pd.DataFrame(out)


def plot_conclusion_map(points: pd.DataFrame, summary: pd.DataFrame, run_tau_ms: float):
    """The conclusion map: one panel per reference (max steady-state error against τ for each
    thesis controller at the middle width, the band over the widths shaded, Table 6.1's value
    as a dotted line of the same colour), a panel of the thesis cells within ×2 against τ per
    width, and one of the best controller per reference; this run's rig τ is the vertical
    line. Diverged or failed trials are not drawn (they count as outside the band)."""
    from workbench.report.plots import plt  # the Agg backend is chosen there

    widths = sorted(set(points["width_percent"]))
    mid = widths[len(widths) // 2]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    colours = {c: f"C{i}" for i, c in enumerate(THESIS_ROWS)}
    ok = points[(points["status"] == "ok") & points["controller"].isin(THESIS_ROWS)]
    for ax, ref in zip(axes.flat[:4], REFERENCES, strict=False):
        sel = ok[ok["reference"] == ref]
        for c in THESIS_ROWS:
            s = sel[sel["controller"] == c]
            if s.empty:
                continue
            band = s.groupby("tau_ms")["max_ss_error_percent"].agg(["min", "max"])
            ax.fill_between(band.index, band["min"], band["max"], color=colours[c], alpha=0.15)
            m = s[s["width_percent"] == mid].sort_values("tau_ms")
            ax.plot(
                m["tau_ms"],
                m["max_ss_error_percent"],
                "o-",
                ms=3,
                color=colours[c],
                label=variant_label(c),
            )
            th = thesis_cell(c, ref)
            if math.isfinite(th):
                ax.axhline(th, color=colours[c], ls=":", lw=1.2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{reference_label(ref)}: max steady-state error")
        ax.set_xlabel("driver τ = R·C [ms]")
        ax.set_ylabel("max steady-state error [% of amplitude]")
    axes.flat[0].legend(
        fontsize=7, title=f"{mid:g} % loop (band: all widths); ⋯ Table 6.1", title_fontsize=7
    )
    ax = axes.flat[4]
    for w in widths:
        s = summary[summary["width_percent"] == w].sort_values("tau_ms")
        ax.plot(s["tau_ms"], s["n_within"], "o-", ms=3, label=f"{w:g} % loop")
    ax.axhline(GOAL_CELLS, color="k", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_ylim(0, 24.5)
    ax.set_title("thesis cells within ×2 of Table 6.1 (of 24)")
    ax.set_xlabel("driver τ = R·C [ms]")
    ax.set_ylabel("cells within ×2 [-]")
    ax.legend(fontsize=7)
    ax = axes.flat[5]
    s = summary[summary["width_percent"] == mid]
    refs = list(REFERENCES)
    for j, ref in enumerate(refs):
        for c in THESIS_ROWS:
            x = s[s[f"best_{ref}"] == c]["tau_ms"]
            ax.scatter(
                x, [j] * len(x), color=colours[c], s=40, label=variant_label(c) if j == 0 else None
            )
    ax.set_xscale("log")
    ax.set_yticks(range(len(refs)), [reference_label(r) for r in refs])
    ax.set_ylim(-0.5, len(refs) - 0.5)
    ax.set_title(f"best thesis controller, {mid:g} % loop")
    ax.set_xlabel("driver τ = R·C [ms]")
    for a in axes.flat:
        if math.isfinite(run_tau_ms) and run_tau_ms > 0:
            a.axvline(run_tau_ms, color="grey", lw=1.0, ls="-.")
    fig.suptitle(
        f"Table 6.1 as a function of the plant ({COMMAND}); dash-dot: this run's rig, "
        f"τ = {run_tau_ms:.3g} ms"
    )
    return fig


def run_tau_ms(rig_meta: dict) -> tuple[float, float]:
    """This run's rig: (τ in ms, capacitance in µF) from the acquire stage's rig metadata
    (``driver_tau_s``, ``params.capacitance_uF``); NaN where it is not recorded."""
    tau = float(rig_meta.get("driver_tau_s", math.nan)) * 1e3
    cap = float(rig_meta.get("params", {}).get("capacitance_uF", math.nan))
    return tau, cap


def conclusion_map_section(
    sweep: pd.DataFrame | None,
    rig_meta: dict,
    run_dir: Path,
    formats: tuple[str, ...] = ("png",),
) -> tuple[Section, list[TableOutput]]:
    """The index section of the conclusion map and its table files: the figure
    (``figures/conclusion_map.<fmt>``) and the τ-range and per-point tables, or a paragraph
    naming :data:`COMMAND` when ``sweep`` is None (the sweep has not been run)."""
    sec = Section(SECTION_TITLE, SECTION_ANCHOR, collapsible=True, toc="Conclusion map")
    if sweep is None:
        sec.add(
            Paragraph(
                f"The conclusion map (Table 6.1 over the driver τ and the loop width) has not "
                f"been computed: run `{COMMAND}`, then rebuild the report."
            )
        )
        return sec, []
    tau, cap = run_tau_ms(rig_meta)
    if not math.isfinite(cap):
        sec.add(Paragraph("The conclusion map needs the rig's capacitance (metadata)."))
        return sec, []
    points = plant_columns(sweep, cap)
    summary = point_summary(points)
    ranges = tau_ranges(conclusion_verdicts(points))
    from workbench.report.plots import save_figure_files

    fig = plot_conclusion_map(points, summary, tau)
    paths = save_figure_files(fig, Path(run_dir) / "figures", FIGURE_STEM, formats, 120)
    tables_dir = Path(run_dir) / "tables"
    t_ranges = write_table(
        ranges,
        tables_dir,
        "conclusion_map_tau_ranges",
        number="conclusion map",
        title="Where each chapter-6 conclusion holds: the driver τ range per loop width",
        notes=(
            f"from {RESULT} ({COMMAND}); a conclusion holds where its verdict is "
            "'reproduces' (the rules of the 'Does it reproduce?' section, on that point's "
            "case metrics); τ = R·C on the sweep's grid",
        ),
    )
    t_points = write_table(
        summary,
        tables_dir,
        "conclusion_map_points",
        number="conclusion map",
        title="Conclusion map: every plant point",
        notes=("n_within: thesis cells within ×2 of Table 6.1 (or better)",),
        decimals=4,
    )
    rel = lambda p: p.relative_to(run_dir).as_posix()  # noqa: E731
    n_goal = int(summary["goal_met"].sum())
    blocks: list = [
        Paragraph(
            (
                f"Table 6.1 recomputed on {len(summary)} plant points (`{COMMAND}`; each "
                "point re-runs acquire → identify → trials → metrics on its rig). This run's "
                f"rig: τ = {tau:.3g} ms. The issue-10 goal (≥ {GOAL_CELLS} of 24 cells within "
                f"×2, MRAC within ×{GOAL_MRAC_FACTOR:g}) holds at {n_goal} of them. Tables: ",
                Link(t_ranges.csv_path.name, rel(t_ranges.csv_path)),
                ", ",
                Link(t_points.csv_path.name, rel(t_points.csv_path)),
                ".",
            )
        ),
        Image("conclusion map", rel(paths[0])),
        Table(
            tuple(ranges.columns),
            tuple(tuple(format_value(v) for v in r) for r in ranges.itertuples(index=False)),
        ),
    ]
    sec.blocks.extend(blocks)
    return sec, [t_ranges, t_points]


def read_result(path: Path) -> pd.DataFrame | None:
    """A sweep's collected case metrics (Parquet; the conclusion map's, the seed spread's),
    or None when the sweep has not been run."""
    return pd.read_parquet(path) if Path(path).is_file() else None


__all__ = [
    "COMMAND",
    "RESULT",
    "SWEEP_FILE",
    "conclusion_map_section",
    "conclusion_verdicts",
    "plant_columns",
    "plot_conclusion_map",
    "point_summary",
    "read_result",
    "tau_intervals",
    "tau_ranges",
]
