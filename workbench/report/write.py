"""One call writes a run's report: :func:`write_report(run_dir, inputs, options)`.

Layout of ``run_dir`` (``reports/<run>``): ``figures/fig_<ch>_<nn>.<format>``,
``tables/<table>.{csv,md}``, ``recording.rrd``, ``run.json`` (the provenance, when given) and
``index.{md,html}``. The report renders the
artifacts in :class:`~workbench.report.inputs.ReportInputs` and computes no table of its own:
Table 6.1 and the compute-time table are the metrics stage's.
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from workbench.report.campaign_tables import compute_time_table, table_6_1
from workbench.report.captions import caption_facts, figure_caption
from workbench.report.claims import Claim, report_claims
from workbench.report.conclusion_map import conclusion_map_section, read_result
from workbench.report.figure_cache import FigureCache
from workbench.report.index import RECORDING_NAME, flatten_parameters, write_index
from workbench.report.inputs import ReportInputs, trials_from_artifacts
from workbench.report.monte_carlo import monte_carlo_section, read_monte_carlo
from workbench.report.provenance import RUN_RECORD_NAME, RunRecord, write_run_record
from workbench.report.render import FigureReport, MapFn, draw_planned, plan_figures, serial_map
from workbench.report.seed_medians import table_6_1_by_median
from workbench.report.seed_spread import seed_spread_section
from workbench.report.table_files import TableOutput
from workbench.report.tables import table_2_1, table_2_2, table_3_1, table_5_1
from workbench.trace.columns import model_columns, trial_controller_part


@dataclass(frozen=True)
class ReportOptions:
    """How the report is written (the report stage's parameters).

    Attributes
    ----------
    formats : tuple of str
        Figure formats: ``"png"``, ``"pdf"``, ``"svg"``.
    recording : bool
        Rebuild ``recording.rrd`` (:func:`workbench.trace.rerun_sink.build_recording`).
    run_name : str, optional
        The run's name for the title and the ``wb view <run>`` hint; default the name of
        ``run_dir`` (links are relative, so ``run_dir`` may be a scratch directory).
    settings : mapping
        The report stage's parameters, listed under ``report.`` in the index.
    overrides : mapping
        The run's ``--set`` overrides (``ctx.overrides``), listed under "Run settings".
    provenance : RunRecord, optional
        What built the report (:func:`workbench.report.provenance.gather_run_record`): shown
        at the top of the index, written to ``run.json`` and into the recording's
        properties. None: no provenance block and no ``run.json``.
    conclusion_map : Path, optional
        The conclusion-map sweep's result (:mod:`workbench.report.conclusion_map`); None: no
        such section. A path to a missing file: the section names the sweep command.
    seed_spread : Path, optional
        The seed sweep's result (:mod:`workbench.report.seed_spread`), as ``conclusion_map``.
    monte_carlo : Path, optional
        The Monte-Carlo sweep's rows (:mod:`workbench.report.monte_carlo`), as
        ``conclusion_map``.
    figure_cache : Path, optional
        A directory of drawn figures (:mod:`workbench.report.figure_cache`): figures whose
        data, registry entry and drawing code are stored there are not drawn again. None:
        every figure is drawn.
    """

    formats: tuple[str, ...] = ("png",)
    recording: bool = True
    run_name: str | None = None
    settings: Mapping[str, Any] = field(default_factory=dict)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    provenance: RunRecord | None = None
    conclusion_map: Path | None = None
    seed_spread: Path | None = None
    monte_carlo: Path | None = None
    figure_cache: Path | None = None


@dataclass(frozen=True)
class ReportOutput:
    """Everything :func:`write_report` wrote."""

    index_md: Path
    index_html: Path
    figures: FigureReport
    tables: tuple[TableOutput, ...]
    recording: Path | None
    claims: tuple[Claim, ...]
    run_record: Path | None = None


def run_parameters(inputs: ReportInputs, settings: Mapping[str, Any]) -> dict:
    """The rig and run parameters the index lists, read from the artifacts' metadata."""
    status = inputs.trial_status
    failed = [f"{r.case_id}: {r.reason}" for r in status.itertuples() if r.status != "ok"]
    return {
        "rig": inputs.pi_ident_run.attrs.get("meta", {}).get("rig", {}),
        "trials": status.attrs.get("meta", {})
        | {"cases": int(len(status)), "diverged_or_failed": ", ".join(failed) or "none"},
        "steady_state_start_s": inputs.table_6_1.attrs.get("meta", {}).get("steady_state_start_s"),
        "report": dict(settings),
    }


def write_tables(inputs: ReportInputs, out_dir: Path) -> list[TableOutput]:
    """Tables 2.1, 2.2, 3.1, 5.1, 6.1 and the §4.4 compute-time table, in that order."""
    a_um_per_v = float(inputs.pi_model.attrs.get("meta", {}).get("A_um_per_V"))
    return [
        table_2_1(inputs.pi_model, out_dir, A=a_um_per_v),
        table_2_2(inputs.inverse_table_2_2, out_dir, identified_inverse=inputs.inverse_pi),
        table_3_1(inputs.arx_models, out_dir),
        table_5_1(inputs.mrac_settings, out_dir),
        table_6_1(table_6_1_by_median(inputs.table_6_1, inputs.table_6_1_seeds), out_dir),
        compute_time_table(inputs.compute_time, out_dir),
    ]


def labelled_trials(
    traces: pd.DataFrame, compute_times: pd.DataFrame, trial_status: pd.DataFrame
) -> dict[tuple[str, str], pd.DataFrame]:
    """The labelled extra trials (the unstable PI, MPC "hold", "printed_n", ...) of the
    trials stage's artifacts, keyed ``(<controller>_<label>, reference)`` as the recording
    files them (:func:`workbench.trace.columns.trial_controller_part`); the figures draw
    none of them."""
    if trial_status.empty or "label" not in trial_status.columns:
        return {}
    extras = trial_status[trial_status["label"].fillna("") != ""]
    ids = set(extras["case_id"])
    traces = traces[traces["case_id"].isin(ids)]
    times = compute_times[compute_times["case_id"].isin(ids)]
    out: dict[tuple[str, str], pd.DataFrame] = {}
    for label in dict.fromkeys(extras["label"]):
        split = trials_from_artifacts(
            traces, compute_times=times, trial_status=extras, label=str(label)
        )
        for (c, r), df in split.items():
            out[(trial_controller_part(c, str(label)), r)] = df
    return out


def _write_recording(
    path: Path,
    inputs: ReportInputs,
    trials: Mapping,
    parameters: dict,
    provenance: RunRecord | None,
    run_name: str,
) -> Path:
    from workbench.trace.rerun_sink import build_recording  # rerun is loaded only here

    trials = {
        **trials,
        **labelled_trials(inputs.traces, inputs.compute_times, inputs.trial_status),
    }
    identification = {
        k: v
        for k, v in {"pi": inputs.pi_fit_trace, "arx": inputs.arx_fit_trace}.items()
        if {"t_s", "u_V", "y_um"} <= set(v.columns) and model_columns(v)
    }
    return build_recording(
        path,
        trials,
        identification,
        parameters=dict(flatten_parameters(parameters)),
        recording_name=run_name,
        properties=provenance.properties() if provenance is not None else None,
    )


def write_report(
    run_dir: str | Path,
    inputs: ReportInputs,
    options: ReportOptions = ReportOptions(),
    *,
    map_fn: MapFn = serial_map,
) -> ReportOutput:
    """Write the whole report of one run into ``run_dir``.

    Parameters
    ----------
    run_dir : str or Path
        ``reports/<run>`` (created).
    inputs : ReportInputs
        The artifacts, one field each.
    options : ReportOptions
        Figure formats, whether to write the recording, the run's name, the stage's settings.
    map_fn : callable
        ``map(fn, items) -> list`` that renders the figure tasks (the report stage passes
        ``ctx.map``; default: serially in this process).
    """
    if not isinstance(inputs, ReportInputs):
        raise ValueError(f"inputs: must be a ReportInputs, got {type(inputs).__name__}")
    if not isinstance(options, ReportOptions):
        raise ValueError(f"options: must be a ReportOptions, got {type(options).__name__}")
    rd = Path(run_dir)
    data = inputs.figure_data()
    cache = FigureCache(options.figure_cache) if options.figure_cache is not None else None
    name = options.run_name or rd.name
    prov = options.provenance
    # The figure tasks are made here first (their data, their cache keys), before the tables
    # and the recording compete with it for the interpreter's lock; then drawn (by map_fn's
    # workers) while this process writes the tables, the claims and the recording, which need
    # no figure. The sections draw with matplotlib here, so they wait for the figures (pyplot
    # is not thread-safe, and map_fn may draw here).
    plan = plan_figures(data, formats=options.formats, cache=cache)
    drawing = ThreadPoolExecutor(max_workers=1, thread_name_prefix="report-figures")
    try:
        drawn = drawing.submit(draw_planned, rd / "figures", plan, map_fn)
        tables = write_tables(inputs, rd / "tables")
        claims = report_claims(inputs)
        parameters = run_parameters(inputs, options.settings)
        recording = None
        if options.recording:
            recording = _write_recording(
                rd / RECORDING_NAME, inputs, data.trials, parameters, prov, name
            )
        figures = drawn.result()
    except BaseException:
        # An error or Ctrl-C/SIGTERM: return at once, without joining the drawing thread
        # (it waits on the pool's workers, which the runner's abort then stops).
        drawing.shutdown(wait=False, cancel_futures=True)
        raise
    drawing.shutdown()
    sections = []
    if options.conclusion_map is not None:
        sections.append(
            conclusion_map_section(
                read_result(options.conclusion_map), parameters["rig"], rd, options.formats
            )[0]
        )
    if options.seed_spread is not None:
        ends = read_result(options.seed_spread)
        sections.append(seed_spread_section(inputs.table_6_1_seeds, ends, rd)[0])
    if options.monte_carlo is not None:
        mc = read_monte_carlo(options.monte_carlo)
        sections.append(monte_carlo_section(mc, rd, options.formats)[0])
    facts = caption_facts(inputs)
    captions = {w.spec.number: figure_caption(w.spec, facts) for w in figures.written}
    record = write_run_record(rd / RUN_RECORD_NAME, prov) if prov is not None else None
    md, ht = write_index(
        rd,
        parameters=parameters,
        claims=claims,
        figures=figures,
        tables=tables,
        recording=recording,
        run_name=options.run_name,
        overrides=options.overrides,
        provenance=prov,
        captions=captions,
        sections=sections,
    )
    return ReportOutput(md, ht, figures, tuple(tables), recording, tuple(claims), record)


__all__ = [
    "ReportOptions",
    "ReportOutput",
    "labelled_trials",
    "run_parameters",
    "write_report",
    "write_tables",
]
