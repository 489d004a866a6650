"""What the report is made of: :class:`ReportInputs`, one field per artifact, one shape each.

The report stage builds it from the pipeline's artifacts (:meth:`ReportInputs.from_artifacts`)
and hands it to :func:`workbench.report.write.write_report`; the trials stage's long
``traces`` are split into one trace per main-campaign trial by :func:`trials_from_artifacts`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
import pandas as pd

from workbench.reference.catalogue import main_campaign
from workbench.report.render import FigureData


@dataclass(frozen=True)
class ReportInputs:
    """The artifacts the report renders (docs/CONTRACTS.md gives their columns).

    Attributes
    ----------
    pi_ident_run : DataFrame
        The acquire stage's §2.2 run (its ``attrs["meta"]["rig"]`` describes the rig).
    pi_model, pi_fit_summary, pi_fit_trace, arx_fit_trace, arx_models : DataFrame
        The identify stage's outputs (Table 2.1, Figs. 2.1-2.4, 3.1-3.2, Table 3.1).
    inverse_pi, inverse_table_2_2 : DataFrame
        The invert stage's outputs (Table 2.2).
    bouc_wen_loop, mrac_simulation : DataFrame
        The simulate stage's outputs (Figs. 5.1, 5.3).
    traces, compute_times, trial_status : DataFrame
        The trials stage's outputs (the trial figures and the recording).
    table_6_1, case_metrics, compute_time : DataFrame
        The metrics stage's outputs (Table 6.1, the claims, the §4.4 table).
    mrac_settings : DataFrame
        The Table 5.1 settings the campaign's MRAC used, one row per reference.
    learning_convergence : DataFrame
        The learning stage's convergence record (beyond the thesis; empty when the pipeline
        has no learning stage: Fig. B.1 is then listed as missing).
    table_6_1_seeds : DataFrame
        The seeds stage's Table 6.1 by the median over seeds, with min and max (empty when
        the pipeline has no seeds stage: Table 6.1 and its verdicts are then the one seed's).
    """

    pi_ident_run: pd.DataFrame
    pi_model: pd.DataFrame
    pi_fit_summary: pd.DataFrame
    pi_fit_trace: pd.DataFrame
    arx_fit_trace: pd.DataFrame
    arx_models: pd.DataFrame
    inverse_pi: pd.DataFrame
    inverse_table_2_2: pd.DataFrame
    bouc_wen_loop: pd.DataFrame
    mrac_simulation: pd.DataFrame
    traces: pd.DataFrame
    compute_times: pd.DataFrame
    trial_status: pd.DataFrame
    table_6_1: pd.DataFrame
    case_metrics: pd.DataFrame
    compute_time: pd.DataFrame
    mrac_settings: pd.DataFrame
    learning_convergence: pd.DataFrame = field(default_factory=pd.DataFrame)
    table_6_1_seeds: pd.DataFrame = field(default_factory=pd.DataFrame)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, pd.DataFrame):
                raise ValueError(f"{f.name}: must be a pandas DataFrame, got {type(v).__name__}")

    @classmethod
    def from_artifacts(
        cls, artifacts: Mapping[str, pd.DataFrame], mrac_settings: pd.DataFrame
    ) -> ReportInputs:
        """From the report stage's inputs (a mapping artifact name -> frame)."""
        optional = {"mrac_settings", "learning_convergence", "table_6_1_seeds"}
        names = [f.name for f in fields(cls) if f.name not in optional]
        missing = [n for n in names if n not in artifacts]
        if missing:
            raise ValueError(f"artifacts: missing {missing}")
        extra = {
            n: artifacts[n] for n in ("learning_convergence", "table_6_1_seeds") if n in artifacts
        }
        return cls(**{n: artifacts[n] for n in names}, mrac_settings=mrac_settings, **extra)

    def figure_data(self) -> FigureData:
        """What the figures draw: the main campaign's trials, both identification runs and
        both simulations (their columns; the figures read no ``attrs``)."""
        return FigureData(
            trials=trials_from_artifacts(
                self.traces, compute_times=self.compute_times, trial_status=self.trial_status
            ),
            identification={
                "pi": _without_attrs(self.pi_fit_trace),
                "arx": _without_attrs(self.arx_fit_trace),
            },
            simulations={
                "bouc_wen_loop": _without_attrs(self.bouc_wen_loop),
                "mrac_simulation": _without_attrs(self.mrac_simulation),
            },
            learning=(
                {"convergence": _without_attrs(self.learning_convergence)}
                if not self.learning_convergence.empty
                else {}
            ),
        )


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
        on ``(case_id, k)``. It holds the timed cases only (the trials stage's
        ``timing_reference`` and ``timing_controllers``, :mod:`workbench.campaign.timing`):
        a trace of another case gets no ``compute_ns`` column (not measured).
    trial_status : pandas.DataFrame, optional
        ``case_id, label, ...``; with it only cases whose ``label`` equals ``label`` are kept
        (``""`` = the main campaign, not the sensitivity extras).
    label : str
        Which labelled cases to keep (needs ``trial_status``).

    Returns
    -------
    dict
        ``{(controller, reference): trace}``, each sorted by ``k``, without the case columns,
        without ``est_*`` columns that are NaN throughout and without ``attrs`` (pandas
        deep-copies a frame's ``attrs`` in every operation on it, and the figures and the
        recording need only the columns).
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
        chosen = (
            main_campaign(trial_status)
            if label == ""
            else trial_status[trial_status["label"] == label]
        )
        keep = set(chosen["case_id"])
    if compute_times is not None:
        for c in ("case_id", "k", "compute_ns"):
            if c not in compute_times.columns:
                raise ValueError(f"compute_times: missing column {c!r}")
    traces = _without_attrs(traces)
    times = (
        dict(
            tuple(
                _without_attrs(compute_times[["case_id", "k", "compute_ns"]]).groupby(
                    "case_id", sort=False
                )
            )
        )
        if compute_times is not None
        else {}
    )
    out: dict[tuple[str, str], pd.DataFrame] = {}
    for case_id, tr in _cases(traces):
        if keep is not None and case_id not in keep:
            continue
        # a trace written in k order (every trials stage trace) needs no sort: the same rows
        in_order = "k" not in tr.columns or tr["k"].is_monotonic_increasing
        df = tr if in_order else tr.sort_values("k")
        c, r = str(df["controller"].iloc[0]), str(df["reference"].iloc[0])
        if (c, r) in out:
            raise ValueError(
                f"traces: two cases for ({c}, {r}); pass trial_status to keep one label"
            )
        df = df.drop(columns=["case_id", "controller", "reference"]).reset_index(drop=True)
        if case_id in times and "compute_ns" not in df.columns:  # a timed case
            ct = times[case_id][["k", "compute_ns"]]
            df = df.merge(ct, on="k", how="left", validate="one_to_one")
        dead = [
            col
            for col in df.columns
            if str(col).startswith("est_")
            and not np.isfinite(np.asarray(df[col], dtype=np.float64)).any()
        ]
        out[(c, r)] = df.drop(columns=dead)
    return out


def _cases(traces: pd.DataFrame):
    """``(case_id, rows)`` of each case in ``traces``, in order of first appearance (as
    ``groupby("case_id", sort=False)``). Each case's rows are one block in every trials-stage
    artifact, and then each is a slice of ``traces`` (no copy of the 1.2 M rows); rows of a
    case that are not one block are grouped."""
    codes, uniques = pd.factorize(traces["case_id"], sort=False)
    starts = np.flatnonzero(np.diff(codes)) + 1 if len(codes) else np.zeros(0, dtype=np.int64)
    if len(starts) + 1 != len(uniques) or (len(codes) and codes.min() < 0):
        yield from traces.groupby("case_id", sort=False)  # not one block per case, or NaN
        return
    bounds = [0, *starts.tolist(), len(codes)]
    for i, case_id in enumerate(uniques):
        yield case_id, traces.iloc[bounds[i] : bounds[i + 1]]


def _without_attrs(df: pd.DataFrame) -> pd.DataFrame:
    """``df``'s columns (shared, not copied) without its ``attrs``."""
    out = df.copy(deep=False)
    out.attrs = {}
    return out


__all__ = ["ReportInputs", "trials_from_artifacts"]
