"""Figure captions that add to the title: what was run, on which rig, with which model, and
the headline number.

The title of a figure is the thesis's caption (:attr:`FigureSpec.title`); the caption under
it says what this run did to produce it. :func:`caption_facts` reads the facts once from the
artifacts (their metadata and the metrics stage's tables: nothing is recomputed) and
:func:`figure_caption` writes one figure's sentence from them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import pandas as pd

from workbench.reference.catalogue import REFERENCES, VARIANTS
from workbench.report.document import format_value
from workbench.report.figure_specs import FigureSpec
from workbench.report.grid_tables import VERDICTS, error_verdict
from workbench.report.inputs import ReportInputs
from workbench.report.vocabulary import variant_label


def _g(x: float, n: int = 3) -> str:
    return format_value(float(x), significant=n)


@dataclass(frozen=True)
class CaptionFacts:
    """What the captions say, read from the artifacts.

    Attributes
    ----------
    trial_rig, ident_rig : str
        The rig files of the trials and acquire stages.
    trial_duration_s, trial_dt_ms : float
        Length and sampling period of every trial.
    models : dict
        Controller key -> the model it was built from ("" when none).
    errors : dict
        ``(controller, reference) -> (ours %, thesis %, status)`` from ``table_6_1`` (the
        drawn trial's seed).
    medians : dict
        ``(controller, reference) -> (median %, n seeds, status)`` from ``table_6_1_seeds``
        (the seeds stage; empty without it): the caption's verdict judges the median, as
        Table 6.1 does.
    compute : dict
        ``(controller, reference) -> (mean µs, thesis mean µs)`` from ``compute_time``.
    pi_fit, arx_fit, pi_duration_s, arx_duration_s, simulations, learning_final
        The identification fits, excitation lengths, the simulations' settings and the
        learning stage's final errors per reference.
    """

    trial_rig: str = "the rig"
    ident_rig: str = "the rig"
    trial_duration_s: float = math.nan
    trial_dt_ms: float = math.nan
    models: dict[str, str] = field(default_factory=dict)
    errors: dict[tuple[str, str], tuple[float, float, str]] = field(default_factory=dict)
    compute: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    medians: dict[tuple[str, str], tuple[float, int, str]] = field(default_factory=dict)
    pi_fit: str = ""
    arx_fit: str = ""
    pi_duration_s: float = math.nan
    arx_duration_s: float = math.nan
    simulations: dict[str, Mapping] = field(default_factory=dict)
    learning_final: str = ""


def _params(df: pd.DataFrame) -> dict:
    return dict(df.attrs.get("workbench", {}).get("params", {}))


def _models(trial_params: Mapping, pi_method: str) -> dict[str, str]:
    """Controller key -> the identified models its build needs (the catalogue's ``needs``)."""
    names = {
        "pi_model": f"identified PI model ({pi_method})" if pi_method else "identified PI model",
        "arx_models": f"ARX model '{trial_params.get('mpc_model', 'table_3_1')}'",
        "asym_pi_model": "asymmetric PI model",
        "lag_model": "fitted first-order lag",
        "learned_feedforward": "the learning stage's feedforward",
    }
    return {k: ", ".join(names.get(n, n) for n in v.needs) for k, v in VARIANTS.items()}


def _pi_fit(summary: pd.DataFrame) -> tuple[str, str]:
    need = {"method", "rms_error_um", "fit_percent"}
    if summary.empty or not need <= set(summary.columns):
        return "", ""
    chosen = summary[summary["chosen"]] if "chosen" in summary.columns else summary
    row = (chosen if len(chosen) else summary).iloc[0]
    text = (
        f"PI model by {row['method']}: RMS error {_g(row['rms_error_um'])} µm "
        f"(fit {_g(row['fit_percent'])} %)"
    )
    return text, str(row["method"])


def _arx_fit(models: pd.DataFrame) -> str:
    if models.empty or not {"model", "sim_rmse_um"} <= set(models.columns):
        return ""
    parts = [f"{r.model} {_g(r.sim_rmse_um)} µm" for r in models.itertuples()]
    return "simulation RMSE " + ", ".join(parts)


def _learning_final(conv: pd.DataFrame) -> str:
    if conv.empty or not {"reference", "final_max_error_percent"} <= set(conv.columns):
        return ""
    last = conv.groupby("reference", sort=False)["final_max_error_percent"].first()
    n = int(conv["iteration"].max()) if "iteration" in conv.columns else 0
    refs = ", ".join(
        f"{REFERENCES[r].short_label if r in REFERENCES else r} {_g(v)} %" for r, v in last.items()
    )
    rig = _params(conv).get("rig", "the rig")
    return f"on {rig}: after {n} iterations, max steady-state error {refs}"


def caption_facts(inputs: ReportInputs) -> CaptionFacts:
    """The captions' facts from the report's inputs."""
    tp = _params(inputs.trial_status)
    ap = _params(inputs.pi_ident_run)
    pi_text, pi_method = _pi_fit(inputs.pi_fit_summary)
    dt_s = inputs.pi_ident_run.attrs.get("meta", {}).get("rig", {}).get("dt_s", math.nan)
    errors = {
        (str(r.controller), str(r.reference)): (
            float(r.measured_percent),
            float(r.thesis_percent),
            str(r.status),
        )
        for r in inputs.table_6_1.itertuples()
    }
    seeds = inputs.table_6_1_seeds
    medians = {
        (str(r.controller), str(r.reference)): (
            float(r.measured_percent),
            int(r.n_seeds),
            str(r.status),
        )
        for r in (seeds.itertuples() if not seeds.empty else ())
    }
    ct = inputs.compute_time
    compute = {}
    if {"controller", "reference", "mean_us", "thesis_mean_us"} <= set(ct.columns):
        compute = {
            (str(r.controller), str(r.reference)): (float(r.mean_us), float(r.thesis_mean_us))
            for r in ct.itertuples()
        }
    sims = {
        "bouc_wen_loop": inputs.bouc_wen_loop.attrs.get("meta", {}),
        "mrac_simulation": inputs.mrac_simulation.attrs.get("meta", {}),
    }
    return CaptionFacts(
        trial_rig=str(tp.get("rig", "the rig")),
        ident_rig=str(ap.get("rig", "the rig")),
        trial_duration_s=float(tp.get("duration_s", math.nan)),
        trial_dt_ms=1000.0 * float(dt_s),
        models=_models(tp, pi_method),
        errors=errors,
        medians=medians,
        compute=compute,
        pi_fit=pi_text,
        arx_fit=_arx_fit(inputs.arx_models),
        pi_duration_s=float(ap.get("pi_duration_s", math.nan)),
        arx_duration_s=float(ap.get("arx_duration_s", math.nan)),
        simulations=sims,
        learning_final=_learning_final(inputs.learning_convergence),
    )


def _error_text(facts: CaptionFacts, c: str, r: str) -> str:
    if (c, r) not in facts.errors:
        return ""
    ours, thesis, status = facts.errors[(c, r)]
    if status != "ok":
        return f"The trial {status}."
    text = f"Max steady-state error {_g(ours)} %"
    if (c, r) in facts.medians:  # Table 6.1 judges the median over the seeds
        med, n, med_status = facts.medians[(c, r)]
        text += f" (this trial); median over {n} seeds {_g(med)} %"
        ours, status = med, med_status
    if math.isfinite(thesis):
        verdict = VERDICTS[error_verdict(status, ours, thesis)][2].split(" (")[0]
        text += f" (thesis Table 6.1: {_g(thesis)} %; ×{_g(ours / thesis, 2)}, {verdict})"
    return text + "."


def _compute_text(facts: CaptionFacts, c: str, r: str) -> str:
    if (c, r) not in facts.compute:
        return ""
    mean, thesis = facts.compute[(c, r)]
    text = f"Mean controller compute time {_g(mean)} µs per step"
    if math.isfinite(thesis):
        text += f" (thesis §4.4: {_g(thesis)} µs on its 2015 PC)"
    return text + "."


def _trial_caption(spec: FigureSpec, facts: CaptionFacts) -> str:
    c, r = spec.controller or "", spec.reference or ""
    ref = REFERENCES[r].short_label if r in REFERENCES else r
    run = (
        f"{variant_label(c)} on {ref}: {_g(facts.trial_duration_s)} s at "
        f"{_g(facts.trial_dt_ms)} ms on {facts.trial_rig}"
    )
    model = facts.models.get(c, "")
    run += f", built from the {model}." if model else "."
    head = _compute_text(facts, c, r) if spec.kind == "compute" else _error_text(facts, c, r)
    return " ".join(x for x in (run, head) if x)


def _sim_caption(name: str, facts: CaptionFacts) -> str:
    m = facts.simulations.get(name, {})
    sym = {"alpha": "α", "beta": "β", "gamma": "γ", "lam": "λ", "vartheta": "ϑ", "gain": "Γ"}
    values = ", ".join(f"{sym[k]} = {format_value(float(m[k]))}" for k in sym if k in m)
    where = str(m.get("source", name))
    return f"Simulated ({where}) with {values}." if values else f"Simulated ({where})."


def figure_caption(spec: FigureSpec, facts: CaptionFacts) -> str:
    """One sentence or two under figure ``spec``'s title: the run behind it and its number."""
    kind, _, name = spec.source.partition(":")
    if spec.source == "trial":
        return _trial_caption(spec, facts)
    if kind == "ident" and name == "pi":
        run = f"The §2.2 excitation, {_g(facts.pi_duration_s)} s at 1 ms on {facts.ident_rig}" + (
            f"; {facts.pi_fit}." if facts.pi_fit else "."
        )
        return run
    if kind == "ident" and name == "arx":
        return (
            f"The §3.2 excitation, {_g(facts.arx_duration_s)} s at 0.5 ms on {facts.ident_rig}"
            + (f"; ARX (Eq. 3.1) {facts.arx_fit}." if facts.arx_fit else ".")
        )
    if kind == "sim":
        return _sim_caption(name, facts)
    if kind == "learning" and facts.learning_final:
        return f"Inverse-model ILC {facts.learning_final}."
    return spec.note


__all__ = ["CaptionFacts", "caption_facts", "figure_caption"]
