"""The Monte-Carlo robustness section (issue 15, item 2): Table 6.1's designs on drawn rigs.

``wb sweep --from pipelines/sweeps/monte_carlo.toml`` runs the campaign's controllers on
rigs drawn around the pipeline's rig, with the nominal identified models, and writes one row
per case, controller and reference to :data:`RESULT` (:mod:`workbench.pipeline.monte_carlo`).
The report stage names that file in ``optional_path_params``: when it exists, this section
draws, per reference, the distribution of each controller's max steady-state error (its
empirical CDF, Table 6.1's metric) with the error bound of the declaration, and shows the
probability of meeting the bound, the table the sweep wrote beside the rows
(:data:`workbench.pipeline.monte_carlo.SUMMARY_NAME`,
:func:`workbench.campaign.monte_carlo.meet_probability`); otherwise it
names :data:`COMMAND`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from workbench.report.document import Image, Link, Paragraph, Section, Table, format_value
from workbench.report.table_files import TableOutput, write_table
from workbench.report.vocabulary import reference_label, variant_label

#: The sweep declaration.
SWEEP_FILE = "pipelines/sweeps/monte_carlo.toml"
#: What the report reads (the sweep's ``[sweep] name`` directory in the thesis store).
RESULT = "data/thesis/sweeps/monte_carlo/monte_carlo.parquet"
#: The command that builds :data:`RESULT`.
COMMAND = f"wb sweep --from {SWEEP_FILE}"
FIGURE_STEM = "monte_carlo"
TABLE_STEM = "monte_carlo_bound"
SECTION_TITLE = "Monte-Carlo robustness: the max error over drawn rigs"
SECTION_ANCHOR = "monte-carlo"


def plot_monte_carlo(rows: pd.DataFrame):
    """One panel per reference: for each controller the empirical CDF of the max
    steady-state error over the cases (trials that did not run to the end drawn at the
    right edge, as never meeting a bound), its error bound as a dotted vertical line of the
    same colour."""
    from workbench.report.plots import plt  # the Agg backend is chosen there

    refs = list(dict.fromkeys(rows["reference"]))
    ctrls = list(dict.fromkeys(rows["controller"]))
    colours = {c: f"C{i % 10}" for i, c in enumerate(ctrls)}
    ncols = min(2, len(refs))
    nrows = math.ceil(len(refs) / ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(6.5 * ncols, 4.2 * nrows), constrained_layout=True, squeeze=False
    )
    finite = rows.loc[rows["status"] == "ok", "max_ss_error_percent"].astype(float)
    finite = finite[np.isfinite(finite) & (finite > 0)]
    right = float(finite.max()) * 2 if len(finite) else 1.0
    for ax, ref in zip(axes.flat, refs, strict=False):
        for c in ctrls:
            g = rows[(rows["reference"] == ref) & (rows["controller"] == c)]
            if g.empty:
                continue
            err = np.where(g["status"] == "ok", g["max_ss_error_percent"].astype(float), np.inf)
            x = np.sort(np.minimum(err, right))
            p = np.arange(1, len(x) + 1) / len(x)
            ax.step(x, p, where="post", color=colours[c], label=variant_label(c))
            bound = float(g["bound_percent"].iloc[0])
            if math.isfinite(bound):
                ax.axvline(bound, color=colours[c], ls=":", lw=1.2)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{reference_label(ref)}: max steady-state error over the cases")
        ax.set_xlabel("max steady-state error [% of amplitude]")
        ax.set_ylabel("fraction of cases at or below [-]")
    for ax in list(axes.flat)[len(refs) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, title="⋯ error bound", title_fontsize=7)
    n = rows["case"].nunique()
    fig.suptitle(f"Monte-Carlo robustness, {n} drawn rigs, nominal models ({COMMAND})")
    return fig


def _describe(meta: dict) -> str:
    mc = meta.get("sweep", {}).get("monte_carlo", {})
    params = ", ".join(
        f"{d['key']} {d['dist']} on [{d['low']:g}, {d['high']:g}]" for d in mc.get("params", [])
    )
    if mc.get("bound_percent") is not None:
        bound = f"a max error of at most {mc['bound_percent']:g} % of the amplitude"
    else:
        bound = f"a max error within {mc.get('bound_factor', 2.0):g} × the Table 6.1 cell"
    return f"Drawn: {params or 'see the declaration'}. The bound: {bound}."


def monte_carlo_section(
    result: tuple[pd.DataFrame, pd.DataFrame, dict] | None,
    run_dir: Path,
    formats: tuple[str, ...] = ("png",),
) -> tuple[Section, list[TableOutput]]:
    """The index section and its table file: the figure (``figures/monte_carlo.<fmt>``)
    and the bound table, or a paragraph naming :data:`COMMAND` when ``result`` (rows, bound
    table, metadata: :func:`read_monte_carlo`) is None."""
    sec = Section(SECTION_TITLE, SECTION_ANCHOR, collapsible=True, toc="Monte-Carlo")
    if result is None:
        sec.add(
            Paragraph(
                "The Monte-Carlo robustness study (the controllers on drawn rigs with the "
                f"nominal models) has not been run: run `{COMMAND}`, then rebuild the report."
            )
        )
        return sec, []
    rows, summary, meta = result
    from workbench.report.plots import save_figure_files

    fig = plot_monte_carlo(rows)
    paths = save_figure_files(fig, Path(run_dir) / "figures", FIGURE_STEM, formats, 110)
    table = write_table(
        summary,
        Path(run_dir) / "tables",
        TABLE_STEM,
        number="Monte-Carlo",
        title="Probability of meeting the error bound over the drawn rigs",
        notes=(
            f"from {RESULT} ({COMMAND}); p_meet_bound: the fraction of cases whose trial ran "
            "to the end with a max steady-state error within bound_percent; the median and "
            "95th percentile are over the trials that ran to the end",
        ),
        decimals=4,
    )
    rel = lambda p: p.relative_to(run_dir).as_posix()  # noqa: E731
    shown = summary.assign(
        controller=[variant_label(c) for c in summary["controller"]],
        reference=[reference_label(r) for r in summary["reference"]],
    )
    sec.blocks.extend(
        [
            Paragraph(
                (
                    f"{rows['case'].nunique()} rigs drawn around "
                    f"`{meta.get('nominal_rig', 'the nominal rig')}` (`{COMMAND}`), "
                    "every controller on each with the models identified on the nominal rig. "
                    f"{_describe(meta)} Table: ",
                    Link(table.csv_path.name, rel(table.csv_path)),
                    ".",
                )
            ),
            Image("Monte-Carlo robustness", rel(paths[0])),
            Table(
                tuple(shown.columns),
                tuple(tuple(format_value(v) for v in r) for r in shown.itertuples(index=False)),
            ),
        ]
    )
    return sec, [table]


def read_monte_carlo(path: Path) -> tuple[pd.DataFrame, pd.DataFrame, dict] | None:
    """The sweep's rows, its bound table and the rows' ``workbench`` metadata (the
    declaration), or None when the sweep has not been run."""
    import pyarrow.parquet as pq

    from workbench.pipeline.monte_carlo import SUMMARY_NAME

    path = Path(path)
    summary = path.parent / SUMMARY_NAME
    if not (path.is_file() and summary.is_file()):
        return None
    raw = (pq.read_schema(path).metadata or {}).get(b"workbench")
    return pd.read_parquet(path), pd.read_parquet(summary), json.loads(raw) if raw else {}


__all__ = [
    "COMMAND",
    "RESULT",
    "SWEEP_FILE",
    "monte_carlo_section",
    "plot_monte_carlo",
    "read_monte_carlo",
]
