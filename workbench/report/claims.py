"""The report's "Does it reproduce?" rows: every claim of the thesis the run checks.

Each function turns artifacts into :class:`Claim` rows: the thesis's number or statement (read
from the catalogue, :mod:`workbench.reference.catalogue`, or the shipped CSVs), ours, and a
verdict whose rule is stated in the note. Verdicts are computed, never written by hand.
:func:`report_claims` gathers them all for the report, in the index's order.

Verdict kinds (issue 10, :attr:`Claim.kind`): a comparison is **held out** when nothing in
it was chosen from the thesis number it is compared with (then the verdict is "reproduces" or
"does not reproduce": evidence), **calibrated** when a rig or controller parameter was chosen
from that number (the verdict is "calibrated": agreement by construction, not evidence),
**thesis-internal** when the thesis's own numbers are checked against each other (ERRATA.md:
"erratum confirmed" when the thesis contradicts itself, so a disagreement is the thesis's and
not this run's), or **beyond the thesis**. Every claim names what its parameters were chosen
from (:attr:`Claim.calibrated_from`): :data:`RIG_BASIS` for the rig, :data:`CONTROLLER_BASIS`
for the controllers; Table 6.1 is never among them on the default rig.

One concept, the claims, in one module (issue 9): it runs over 500 lines (about 900) because
each claim's rule, note and basis are spelled out where its verdict is computed, and the
verdict vocabulary is defined beside the rules that use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from workbench.hysteresis.pi_model import PIModel, pi_output
from workbench.reference import load_table
from workbench.reference.catalogue import (
    REFERENCES,
    main_campaign,
    thesis_cell,
    thesis_compute_ms,
    thesis_text_percent,
    thesis_variants,
)
from workbench.report.inputs import ReportInputs
from workbench.report.seed_medians import case_metrics_by_median, table_6_1_by_median
from workbench.report.vocabulary import sort_cases

#: The references the thesis calls high frequency (§4.4, §6.1: 10 Hz and 30 Hz).
HIGH_FREQ: tuple[str, ...] = tuple(
    r.name for r in REFERENCES.values() if len(r.frequencies_hz) == 1 and r.frequencies_hz[0] >= 10
)
#: The variants the thesis compares (Table 6.1 with AMPC at N_p = 3 and 5).
THESIS_ROWS: tuple[str, ...] = thesis_variants()
#: A trial has converged when its steady-state error is at most this many times its Table 6.1
#: cell (the transient claim of §5.6 compares only converged trials; issue 10).
CONVERGED_FACTOR = 2.0


#: The verdict of a cell whose trial ran ok but whose measurement is NaN (an empty
#: steady-state window, a missing trial): no data, so no verdict and no rank.
NOT_MEASURED = "not measured"

# ------------------------------------------------------------------ verdict kinds (issue 10)
#: Nothing compared was chosen from the thesis number: the verdict is evidence.
HELD_OUT = "held out"
#: A rig or controller parameter was chosen from the thesis number: agreement by construction.
CALIBRATED = "calibrated"
#: The thesis's numbers checked against each other (ERRATA.md).
THESIS_INTERNAL = "thesis-internal"
#: Beyond the thesis (§6.3 future work, issue 13): nothing printed to reproduce.
BEYOND_THESIS = "beyond the thesis"
KINDS = (HELD_OUT, CALIBRATED, THESIS_INTERNAL, BEYOND_THESIS)
#: The verdict of a calibrated comparison inside the band (outside: "calibrated, yet ...").
CALIBRATED_VERDICT = "calibrated"
#: The thesis contradicts itself (a thesis-internal check): the disagreement is the thesis's.
ERRATUM_CONFIRMED = "erratum confirmed"
ERRATUM_NOT_CONFIRMED = "erratum not confirmed"
#: Verdicts that are not a disagreement with the thesis (the index lists the others).
AGREEING = ("reproduces", CALIBRATED_VERDICT)


@dataclass(frozen=True)
class RigBasis:
    """What a rig file's parameters were chosen from (its ``source`` fields, in words).

    Attributes
    ----------
    text : str
        The rig's parameters and their evidence.
    calibrated_rows : tuple of str
        Variant keys whose Table 6.1 row was looked at to choose a rig parameter: their cells
        are "calibrated", not "held out".
    """

    text: str
    calibrated_rows: tuple[str, ...] = ()


#: Rig name (the rig file's ``name``) -> what it was derived or calibrated from.
RIG_BASIS: dict[str, RigBasis] = {
    "pft1110-sim": RigBasis(
        "rig hw/pft1110-sim.toml, derived (workbench.rigs.derivation): R from §3.4's K_p by "
        "Z–N, loop from Table 1.1's 15 % at Table 3.1's DC gain; Table 6.1 held out"
    ),
    "pft1110-slow": RigBasis(
        "rig hw/pft1110-slow.toml: R chosen by looking at Table 6.1's PI row; loop "
        "calibrated to Table 2.1's gain over the §2.2 excitation",
        calibrated_rows=("pi",),
    ),
    "pft1110-fast": RigBasis(
        "rig hw/pft1110-fast.toml: R chosen by looking at Table 6.1's feedforward row; loop "
        "calibrated to Table 2.1's gain over the §2.2 excitation",
        calibrated_rows=("feedforward",),
    ),
}


def rig_basis(rig_name: str | None) -> RigBasis:
    """:data:`RIG_BASIS` of ``rig_name``; an unknown rig's basis says to read its rig file."""
    if rig_name in RIG_BASIS:
        return RIG_BASIS[rig_name]
    return RigBasis(f"rig {rig_name or '(unnamed)'}: see the sources in its rig file")


#: Variant key -> what its parameters were chosen from (none from Table 6.1).
CONTROLLER_BASIS: dict[str, str] = {
    "feedforward": "the inverse (Eqs. 2.2–2.4) of the PI model identified on the rig",
    "pi": "§3.4's K_p and K_i (K_i·T_s, ERRATA 4)",
    "mpc": "Table 3.1 (§4.2.2's a₂, ERRATA 2), §4.2.2's ρ and N_p, reference 'preview' "
    "(Eq. 4.1, ERRATA 5)",
    "ampc_np3": "§4.3.2's θ̂₀ and P₀, N_p = 3",
    "ampc_np5": "§4.3.2's θ̂₀ and P₀, N_p = 5",
    "mrac": "Table 5.1 as printed (T_s = 0.0005 s for every reference, ERRATA 8); not "
    "printed (ERRATA 6): a_m = 0 (the derived rig's driver pole exp(−T_s/τ)), α₀ = 1e-4",
}

#: Variants whose Table 6.1 cells depend strongly on the plant (the conclusion map shows how).
PLANT_DEPENDENT: dict[str, str] = {
    "mrac": "plant-dependent: MRAC's default a_m is the derived rig's driver pole, and its "
    "error grows by orders of magnitude as the driver slows (the conclusion map)",
    "feedforward": "plant-dependent: open loop, the driver lag adds phase the inverse PI "
    "model does not undo, most at 30 Hz (the conclusion map)",
}


#: A cell's adaptation is "frozen" when more than this fraction of its steady-state steps
#: rejected the estimate (AMPC's ``est_degenerate``; workbench.controllers.ampc).
FROZEN_FRACTION = 0.5


def rejected_fractions(traces: pd.DataFrame, steady_state_start_s: float) -> dict[str, float]:
    """Per case, the fraction of steady-state steps (``t_s >= steady_state_start_s``) whose
    estimate the controller rejected (``est_degenerate == 1``), for the cases that record it."""
    if "est_degenerate" not in traces.columns or not math.isfinite(steady_state_start_s):
        return {}
    ss = traces[traces["t_s"] >= steady_state_start_s]
    ss = ss[np.isfinite(ss["est_degenerate"].to_numpy(dtype=float))]
    return {str(c): float(g.mean()) for c, g in ss.groupby("case_id")["est_degenerate"]}


def adaptation_note(fraction: float | None) -> str:
    """The note of a cell whose controller rejects estimates: "" when it never does."""
    if fraction is None or not fraction > 0.0:
        return ""
    frozen = "adaptation frozen: " if fraction > FROZEN_FRACTION else ""
    return f"{frozen}the estimate was rejected at {100 * fraction:.3g} % of steady-state steps"


def basis_of(variant: str, rig_name: str | None) -> str:
    """What a variant's Table 6.1 cell was calibrated from: the rig and the controller."""
    ctrl = CONTROLLER_BASIS.get(variant, "the variant's own settings")
    return f"{rig_basis(rig_name).text}; controller: {ctrl}"


def judged_error(status: str, error: float) -> float:
    """The error a trial is judged and ranked by: the one rule of every verdict and ranking
    (issue 11 item 2, issue 10 item 6).

    A diverged or failed trial (``status`` not ``"ok"``) counts as the worst: ``inf``, whatever
    number its metrics hold. A trial that ran ok with a NaN measurement was not measured:
    ``nan``, which is never "does not reproduce", never "diverged", and never ranks a
    controller (:func:`rank_by_error` leaves it out). Otherwise the error itself.
    """
    if str(status) != "ok":
        return math.inf
    return float(error)


def rank_by_error(
    frame: pd.DataFrame, error_col: str, status_col: str = "status"
) -> tuple[pd.DataFrame, list[str]]:
    """``frame``'s rows ranked by :func:`judged_error`, best first (a stable sort), and the
    controllers left out because they were not measured. A ranking claim built on a group
    with any such controller is "not measured" (the missing one might win or lose)."""
    status = frame[status_col] if status_col in frame.columns else pd.Series("ok", frame.index)
    judged = [judged_error(s, e) for s, e in zip(status, frame[error_col], strict=True)]
    g = frame.assign(_rank=judged)
    missing = g[g["_rank"].isna()]
    return g[g["_rank"].notna()].sort_values("_rank", kind="stable"), list(missing.controller)


def cell_verdict(status: str, ratio: float, factor: float) -> str:
    """A Table 6.1 cell's verdict from ours ÷ thesis (``ratio``): the trial's status when it
    diverged or failed, :data:`NOT_MEASURED` when the ratio is NaN, else "reproduces" within
    ``factor`` either way, "better than the thesis" or "does not reproduce" beyond it."""
    judged = judged_error(status, ratio)
    if math.isinf(judged) and str(status) != "ok":
        return str(status)
    if math.isnan(judged):
        return NOT_MEASURED
    if 1.0 / factor <= judged <= factor:
        return "reproduces"
    return "better than the thesis" if judged < 1.0 / factor else "does not reproduce"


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
    kind : str
        One of :data:`KINDS`: held out, calibrated, thesis-internal, beyond the thesis.
    calibrated_from : str
        What the parameters behind ``our_value`` were chosen from ("" when no rig or
        controller parameter enters, e.g. a thesis-internal check).
    """

    claim: str
    thesis_value: str | float
    our_value: str | float
    verdict: str
    where: str = ""
    unit: str = ""
    note: str = ""
    kind: str = HELD_OUT
    calibrated_from: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind: must be one of {KINDS}, got {self.kind!r}")


def format_claim_value(x: str | float, unit: str = "") -> str:
    """A claim's value as the index prints it: numbers to 4 significant digits, NaN as "—"."""
    if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
        v = float(x)
        s = "—" if math.isnan(v) else f"{v:.4g}"
    else:
        s = str(x)
    return f"{s} {unit}".strip() if unit and s != "—" else s


def calibrated_verdict(verdict: str) -> str:
    """A calibrated cell's verdict: "calibrated" inside the band, else "calibrated, yet
    <verdict>" (a calibrated number that still misses says so)."""
    return CALIBRATED_VERDICT if verdict == "reproduces" else f"{CALIBRATED_VERDICT}, yet {verdict}"


def _seed_note(rec: dict) -> str:
    """ "; median of N seeds (min–max a–b %)" for a cell of the seeds table, else ""."""
    n = rec.get("n_seeds")
    if n is None or not math.isfinite(float(n)) or int(n) < 2:
        return ""
    lo, hi = float(rec["min_percent"]), float(rec["max_percent"])
    return f"; ours is the median of {int(n)} seeds (min–max {lo:.3g}–{hi:.3g} %)"


def claims_from_table_6_1(
    frame: pd.DataFrame,
    *,
    factor: float = 2.0,
    rig_name: str | None = None,
    rejected: dict[str, float] | None = None,
) -> list[Claim]:
    """Claims from the metrics stage's ``table_6_1`` artifact
    (:func:`workbench.comparison.table_6_1`), in the report's case order.

    One claim per cell with a thesis value: "reproduces" when ours is within ``factor`` of
    the thesis's (either way), "better than the thesis" when ours is more than ``factor``
    times smaller, "does not reproduce" when more than ``factor`` times larger, and
    "diverged" for a trial that did. A cell is held out unless the rig ``rig_name`` was
    calibrated on its row (:data:`RIG_BASIS`): then its verdict is :func:`calibrated_verdict`.
    Each names what it was calibrated from (:func:`basis_of`); ``rejected`` (case id ->
    fraction, :func:`rejected_fractions`) marks "adaptation frozen" cells. Plus §6.1's ranking
    claim that MRAC has the smallest error, checked per reference.
    """
    if factor <= 1.0 or not math.isfinite(factor):
        raise ValueError(f"factor: must be a finite number > 1, got {factor}")
    need = ("controller", "reference", "measured_percent", "thesis_percent", "ratio")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"frame: missing columns {missing}")
    frame = sort_cases(frame)
    claims: list[Claim] = []
    for rec in frame.to_dict("records"):
        th = float(rec["thesis_percent"])
        if not math.isfinite(th):
            continue
        ours = float(rec["measured_percent"])
        ratio = float(rec["ratio"])
        controller = str(rec["controller"])
        verdict = cell_verdict(str(rec.get("status", "ok")), ratio, factor)
        calibrated = controller in rig_basis(rig_name).calibrated_rows
        note = f"ours ÷ thesis = {ratio:.3g}; agreement band ×{factor:g}"
        note += _seed_note(rec)
        text = rec.get("thesis_text_percent", float("nan"))
        if text is not None and math.isfinite(float(text)) and float(text) != th:
            note += f"; the thesis's text says {float(text):g} % (ERRATA 9)"
        if controller in PLANT_DEPENDENT:
            note += f"; {PLANT_DEPENDENT[controller]}"
        if controller == "mrac" and verdict == "does not reproduce":
            note += "; the thesis does not print a_m and α₀ (ERRATA 6)"
        adapt = adaptation_note((rejected or {}).get(f"{controller}-{rec['reference']}"))
        if adapt:
            note += f"; {adapt}"
        claims.append(
            Claim(
                claim=f"{controller} max steady-state error, {rec['reference']}",
                thesis_value=th,
                our_value=ours,
                verdict=calibrated_verdict(verdict) if calibrated else verdict,
                where="Table 6.1",
                unit="%",
                note=note,
                kind=CALIBRATED if calibrated else HELD_OUT,
                calibrated_from=basis_of(controller, rig_name),
            )
        )
    # Every controller the thesis tabulates (both AMPC horizons), not variants beyond it,
    # ranked by judged_error: a diverged or failed trial is the worst, a NaN is not ranked.
    main = frame[np.isfinite(frame.thesis_percent.astype(float))]

    def said(r) -> str:
        st = str(r.get("status", "ok"))
        return st if st != "ok" else format_claim_value(float(r.measured_percent), "%")

    for ref, g in main.groupby("reference", sort=True):
        if "mrac" not in set(g.controller) or len(g) < 2:
            continue
        ranked, missing = rank_by_error(g, "measured_percent")
        m = g[g.controller == "mrac"].iloc[0]
        if missing:
            ours = f"not measured: {', '.join(missing)}"
            verdict = NOT_MEASURED
        elif not math.isfinite(float(ranked.iloc[0]["_rank"])):
            ours = f"no controller ran ok; MRAC {said(m)}"
            verdict = "does not reproduce"
        else:
            best = ranked.iloc[0]
            ours = f"best: {best.controller} ({best.measured_percent:.3g} %); MRAC {said(m)}"
            verdict = "reproduces" if best.controller == "mrac" else "does not reproduce"
        claims.append(
            Claim(
                claim=f"MRAC has the smallest tracking error ({ref})",
                thesis_value="MRAC best",
                our_value=ours,
                verdict=verdict,
                where="§6.1, Table 6.1",
                note="rule: smallest max steady-state error among the thesis's controllers "
                "(a diverged or failed trial counts as the worst; a reference where one was "
                f"not measured is not ranked); {PLANT_DEPENDENT['mrac']}",
                calibrated_from=rig_basis(rig_name).text,
            )
        )
    return claims


def _verdict(ok: bool) -> str:
    return "reproduces" if ok else "does not reproduce"


def _cell(metrics: pd.DataFrame, controller: str, reference: str, col: str) -> float:
    sel = metrics[(metrics["controller"] == controller) & (metrics["reference"] == reference)]
    return float(sel[col].iloc[0]) if len(sel) else math.nan


def table_2_1_gain_um_per_V() -> float:
    """Table 2.1's PI model (Eq. 1.10) over the §2.2 excitation: output range ÷ input range,
    µm/V (ERRATA 2: "averages about 1.2 µm/V over ±22 V")."""
    from workbench.signals import pi_identification_excitation

    u = pi_identification_excitation().values
    y = pi_output(PIModel.table_2_1(), u)
    return float((y.max() - y.min()) / (u.max() - u.min()))


def _table_2_2_printed() -> pd.DataFrame:
    """Table 2.2 as printed (signs as printed: every weight +; ERRATA 1), indexed by i."""
    return load_table("table_2_2_inverse_pi_as_printed").set_index("i")


def errata_claims(
    inverse_cmp: pd.DataFrame, arx: pd.DataFrame, rig_name: str | None = None
) -> list[Claim]:
    """ERRATA 1 (Table 2.2 vs Eqs. 2.2-2.4), ERRATA 2 (sign of a₂: the thesis against itself,
    and the calibrated rig run), ERRATA 3 (LS vs Table 3.1)."""
    out = []
    printed = _table_2_2_printed()
    row2 = inverse_cmp[inverse_cmp["i"] == 2].iloc[0]
    row1 = inverse_cmp[inverse_cmp["i"] == 1].iloc[0]
    n_agree = int(inverse_cmp["r_hat_agrees_4dp"].sum() + inverse_cmp["mu_hat_agrees_4dp"].sum())
    n_all = 2 * len(inverse_cmp)
    out.append(
        Claim(
            claim="Table 2.2 follows from Table 2.1 by Eqs. (2.2)-(2.4)",
            thesis_value=f"r̂₂ = {printed.loc[2, 'threshold_r_hat']:.4f}, "
            f"μ̂₁ = {printed.loc[1, 'weight_mu_hat']:+.4f} (as printed)",
            our_value=f"r̂₂ = {row2['r_hat_computed']:.4f}, μ̂₁ = {row1['mu_hat_computed']:+.4f} "
            "(Eqs. 2.2-2.4 on Table 2.1)",
            verdict=ERRATUM_CONFIRMED if n_agree < n_all else ERRATUM_NOT_CONFIRMED,
            where="Table 2.2, ERRATA 1",
            note=f"the thesis contradicts itself: {n_agree} of {n_all} entries agree to 4 "
            "decimals; the computed inverse composed with Table 2.1 is the identity "
            "(tests/test_hysteresis_inverse.py); the feedforward inverts the PI model "
            "identified on the rig by the equations",
            kind=THESIS_INTERNAL,
        )
    )
    a = arx.set_index("model")
    minus, plus = a.loc["thesis_table_3_1_a2_minus"], a.loc["thesis_table_3_1_a2_plus"]
    g21 = table_2_1_gain_um_per_V()
    dc_m, dc_p = float(minus["dc_gain_um_per_V"]), float(plus["dc_gain_um_per_V"])
    out.append(
        Claim(
            claim="Table 3.1's printed a₂ agrees with the thesis's other numbers",
            thesis_value=f"a₂ = {_printed_a2():+g} (Table 3.1), {-_printed_a2():+g} (§4.2.2)",
            our_value=f"DC gain {dc_p:.3f} (+) vs {dc_m:.3f} (−) µm/V; Table 2.1's gain over the "
            f"§2.2 excitation {g21:.3f} µm/V",
            verdict=ERRATUM_CONFIRMED
            if abs(dc_m - g21) < abs(dc_p - g21)
            else ERRATUM_NOT_CONFIRMED,
            where="Table 3.1, §4.2.2, ERRATA 2",
            note="rule: the sign whose DC gain is nearer Table 2.1's gain is the thesis's own; "
            "the thesis's numbers only (no rig). The pipeline's MPC uses a₂ = −0.01666",
            kind=THESIS_INTERNAL,
        )
    )
    minus_fits = minus["sim_rmse_um"] < plus["sim_rmse_um"]
    out.append(
        Claim(
            claim="Table 3.1 with §4.2.2's a₂ simulates the rig's §3.2 run better than as printed",
            thesis_value="Table 3.1 (ARX, §3.2)",
            our_value=f"simulation RMSE {minus['sim_rmse_um']:.2f} (−) vs "
            f"{plus['sim_rmse_um']:.2f} (+) µm",
            verdict=calibrated_verdict("reproduces" if minus_fits else "does not reproduce"),
            where="§3.2, ERRATA 2",
            note="not evidence for the sign: the rig's gain was chosen from the DC gain of "
            "this model (or Table 2.1's, which agrees with it)",
            kind=CALIBRATED,
            calibrated_from=rig_basis(rig_name).text,
        )
    )
    ls = a.loc["least_squares"]
    oe = a.loc["output_error"]
    coef = ["b1", "b2", "a1", "a2"]
    rel = max(abs(ls[c] - minus[c]) / abs(minus[c]) for c in coef)
    out.append(
        Claim(
            claim="ARX least squares gives Table 3.1 (b₁, b₂, a₁, a₂)",
            thesis_value=_table_3_1_text(),
            our_value=f"LS {ls['b1']:.4g}, {ls['b2']:.4g}, {ls['a1']:.4g}, {ls['a2']:.4g} "
            f"(|poles| {ls['pole1_abs']:.4f}, {ls['pole2_abs']:.4f}; "
            f"fit {ls['fit_percent']:.1f} %); output error: fit {oe['fit_percent']:.1f} %; "
            f"Table 3.1 (−): fit {minus['fit_percent']:.1f} %",
            verdict=_verdict(rel <= 0.1),
            where="§3.2, ERRATA 3",
            note=f"rule: every coefficient within 10 % of Table 3.1 (largest relative difference "
            f"{rel:.3g}); the thesis says its values were 'manually refined', so a miss is "
            "expected and says nothing against the rig",
            calibrated_from=rig_basis(rig_name).text,
        )
    )
    return out


def text_vs_table_claims(metrics: pd.DataFrame) -> list[Claim]:
    """ERRATA 9: where the thesis's text and Table 6.1 print different numbers for one cell,
    both numbers, this run's, and which one it is nearer (on a log scale)."""
    m = main_campaign(metrics)
    out = []
    for (variant, ref), (text, where) in sorted(thesis_text_percent().items()):
        table = thesis_cell(variant, ref)
        if not (math.isfinite(text) and math.isfinite(table)) or text == table:
            continue
        rows = m[(m["controller"] == variant) & (m["reference"] == ref)]
        ours = float(rows["max_ss_error_percent"].iloc[0]) if len(rows) else math.nan
        ok = len(rows) and str(rows["status"].iloc[0]) == "ok" and math.isfinite(ours)
        nearer = "—"
        if ok and ours > 0:
            to_text, to_table = abs(math.log(ours / text)), abs(math.log(ours / table))
            nearer = "the text" if to_text < to_table else "Table 6.1"
        out.append(
            Claim(
                claim=f"{variant} at {ref}: Table 6.1 and the text print the same error",
                thesis_value=f"Table 6.1 {table:g} %, {where} {text:g} %",
                our_value=f"{ours:.3g} % (nearer {nearer})" if ok else NOT_MEASURED,
                verdict=ERRATUM_CONFIRMED,
                where=f"Table 6.1, {where}, ERRATA 9",
                note="the thesis contradicts itself; the Table 6.1 row compares with the table",
                kind=THESIS_INTERNAL,
            )
        )
    return out


def pi_discretisation_claims(metrics: pd.DataFrame) -> list[Claim]:
    """ERRATA 4: §3.4's K_i applied per sample (no T_s) diverges; with K_i·T_s it does not."""
    per_sample = metrics[(metrics["controller"] == "pi") & (metrics["label"] == "unstable")]
    main = main_campaign(metrics)
    main = main[(main["controller"] == "pi") & (main["reference"].isin(per_sample["reference"]))]
    if per_sample.empty or main.empty:
        return []
    lit = per_sample.iloc[0]
    ts = main[main["reference"] == lit["reference"]].iloc[0]
    lit_failed = str(lit["status"]) != "ok"
    return [
        Claim(
            claim="§3.4's K_i works as printed (per sample, without T_s)",
            thesis_value="K_i as printed (§3.4)",
            our_value=f"per sample: {lit['status']}; with K_i·T_s: {ts['status']} "
            f"({float(ts['max_ss_error_percent']):.3g} %) at {lit['reference']}",
            verdict=ERRATUM_CONFIRMED
            if lit_failed and str(ts["status"]) == "ok"
            else ERRATUM_NOT_CONFIRMED,
            where="§3.4, ERRATA 4",
            note="the literal reading without anti-windup ends with a recorded reason; the "
            "campaign's PI uses K_i·T_s",
            kind=THESIS_INTERNAL,
            calibrated_from=CONTROLLER_BASIS["pi"],
        )
    ]


def mrac_constants_claims(mrac_settings: pd.DataFrame) -> list[Claim]:
    """ERRATA 6 and 8: the MRAC constants the thesis does not print, and Table 5.1's sampling
    time, with the settings this run used."""
    if mrac_settings.empty:
        return []
    printed = load_table("table_5_1_mrac_settings").set_index("reference")
    used = mrac_settings.set_index("reference")
    dt = printed["sampling_time_s_as_printed"]
    odd = printed[dt != dt.mode()[0]]
    out = [
        Claim(
            claim="Table 5.1 gives every constant of the MRAC",
            thesis_value="Table 5.1: θ̂₀, T_s, Γ, λ, ϑ",
            our_value=f"not printed, set: a_m = {used['a_m'].iloc[0]:g}, "
            f"α₀ = {used['alpha_0'].iloc[0]:g}, recursion '{used['recursion'].iloc[0]}', "
            "r(k) = y_d(k) − a_m·y_d(k−1)",
            verdict=ERRATUM_CONFIRMED,
            where="§5.3, Table 5.1, ERRATA 6",
            note="each is a setting of workbench.controllers.mrac with its reasoning; "
            "pipelines/sweeps/mrac_sensitivity.toml varies them",
            kind=THESIS_INTERNAL,
            calibrated_from=CONTROLLER_BASIS["mrac"],
        )
    ]
    if not odd.empty:
        out.append(
            Claim(
                claim="Table 5.1's sampling time is the chapter's",
                thesis_value=", ".join(
                    f"{r}: {v:g} s" for r, v in printed["sampling_time_s_as_printed"].items()
                ),
                our_value=", ".join(f"{r}: {v:g} s" for r, v in used["sampling_time_s"].items()),
                verdict=ERRATUM_CONFIRMED,
                where="Table 5.1, §5.5, ERRATA 8",
                note=f"{', '.join(odd.index)} differ from the rest of the chapter; this run uses "
                "the chapter's (sampling = 'as_printed' runs the table's)",
                kind=THESIS_INTERNAL,
            )
        )
    return out


def _printed_a2() -> float:
    """Table 3.1's a₂ as printed (ERRATA 2: §4.2.2 writes it with the other sign)."""
    return float(load_table("table_3_1_arx").set_index("parameter")["value"]["a2"])


def _table_3_1_text() -> str:
    """Table 3.1's b₁, b₂, a₁, ±a₂ as the claim prints them (ERRATA 2: the sign of a₂)."""
    p = load_table("table_3_1_arx").set_index("parameter")["value"]
    b1, b2, a1 = (f"{float(p[k]):g}".replace("-", "−") for k in ("b1", "b2", "a1"))
    return f"{b1}, {b2}, {a1}, ±{abs(float(p['a2'])):g}"


def _ranked(m: pd.DataFrame, reference: str) -> tuple[pd.DataFrame, list[str]]:
    """The thesis's controllers on one reference, worst last, and those not measured
    (:func:`rank_by_error`)."""
    g = m[m["controller"].isin(THESIS_ROWS) & (m["reference"] == reference)]
    ranked, missing = rank_by_error(g, "max_ss_error_percent")
    return ranked, missing


def _high_frequency_text() -> str:
    """Table 6.1's MPC, AMPC and PI cells at the high-frequency references."""
    rows = (("MPC", "mpc"), ("AMPC", "ampc_np3"), ("PI", "pi"))
    return "; ".join(
        f"{name} " + ", ".join(f"{thesis_cell(v, r):g}" for r in HIGH_FREQ) + " %"
        for name, v in rows
    )


def chapter_6_claims(
    metrics: pd.DataFrame,
    rig_name: str | None = None,
    rejected: dict[str, float] | None = None,
) -> list[Claim]:
    """The qualitative conclusions of §6.1, each checked with a stated rule on ``metrics``
    (held out unless the rig was calibrated on a row the rule reads; ``rejected`` as for
    :func:`claims_from_table_6_1`). Claims whose controllers or references were not run are
    left out."""
    basis = rig_basis(rig_name)
    m = main_campaign(metrics)
    ok = m[m["status"] == "ok"]
    ranked = {r: _ranked(m, r) for r in sorted(set(m["reference"]))}
    unranked = {r: miss for r, (_, miss) in ranked.items() if miss}
    refs = [r for r, (g, miss) in ranked.items() if not miss and not g.empty]
    err = "max_ss_error_percent"
    out = []
    if refs or unranked:
        worst = {r: ranked[r][0].iloc[-1]["controller"] for r in refs}
        n_ff = sum(w == "feedforward" for w in worst.values())
        shown = ["worst: " + ", ".join(f"{r} {w}" for r, w in worst.items())] if refs else []
        shown += [f"{r} not measured: {', '.join(miss)}" for r, miss in unranked.items()]
        out.append(
            Claim(
                claim="Feedforward is the worst controller",
                thesis_value="worst at every reference (Table 6.1)",
                our_value="; ".join(shown),
                verdict=NOT_MEASURED
                if not refs
                else (
                    "reproduces"
                    if n_ff == len(refs) and not unranked
                    else ("partly" if n_ff else "does not reproduce")
                ),
                where="§6.1, Table 6.1",
                note="rule: highest max steady-state error among the thesis's controllers "
                "(a diverged trial counts as the worst; a reference where one was not "
                f"measured is not ranked); {PLANT_DEPENDENT['feedforward']}",
                calibrated_from=basis.text,
            )
        )
    pi1, pi3 = _cell(ok, "pi", "yd1", err), _cell(ok, "pi", "yd3", err)
    if not (math.isnan(pi1) or math.isnan(pi3)):
        pi_calibrated = "pi" in basis.calibrated_rows
        verdict = _verdict(pi1 <= 2.0 and pi3 >= 10.0)
        out.append(
            Claim(
                claim="PI control is good at 1 Hz and poor at 30 Hz",
                thesis_value=f"{thesis_cell('pi', 'yd1'):g} % at 1 Hz, "
                f"{thesis_cell('pi', 'yd3'):g} % at 30 Hz",
                our_value=f"{pi1:.3g} % at 1 Hz, {pi3:.3g} % at 30 Hz",
                verdict=calibrated_verdict(verdict) if pi_calibrated else verdict,
                where="§3.4, §6.1",
                note="rule: ≤ 2 % at 1 Hz and ≥ 10 % at 30 Hz"
                + (
                    "; the rig's driver was chosen by looking at this row: not evidence"
                    if pi_calibrated
                    else "; the rig's driver R comes from the same §3.4 gains (Z–N), not "
                    "from this row"
                ),
                kind=CALIBRATED if pi_calibrated else HELD_OUT,
                calibrated_from=basis_of("pi", rig_name),
            )
        )
    for c in ("mpc", "ampc_np3", "ampc_np5"):
        pairs = [(r, _cell(ok, c, r, err), _cell(ok, "pi", r, err)) for r in HIGH_FREQ]
        pairs = [p for p in pairs if not (math.isnan(p[1]) or math.isnan(p[2]))]
        if not pairs:
            continue
        out.append(
            Claim(
                claim=f"{c} beats PI at high frequency (10 Hz, 30 Hz)",
                thesis_value=_high_frequency_text(),
                our_value="; ".join(f"{r}: {a:.3g} vs {b:.3g} %" for r, a, b in pairs),
                verdict=_verdict(all(a < b for _, a, b in pairs)),
                where="§4.4, §6.1",
                note="rule: lower max steady-state error than PI at both",
                calibrated_from=basis.text,
            )
        )
    pairs = [(r, _cell(ok, "ampc_np3", r, err), _cell(ok, "ampc_np5", r, err)) for r in refs]
    pairs = [p for p in pairs if not (math.isnan(p[1]) or math.isnan(p[2]))]
    frozen = [
        f"{c}-{r}"
        for r, _, _ in pairs
        for c in ("ampc_np3", "ampc_np5")
        if (rejected or {}).get(f"{c}-{r}", 0.0) > FROZEN_FRACTION
    ]
    if pairs:
        out.append(
            Claim(
                claim="AMPC with N_p = 3 and 5 give almost the same error",
                thesis_value="'almost the same' (§4.4)",
                our_value="; ".join(f"{r}: {a:.3g} vs {b:.3g} %" for r, a, b in pairs),
                verdict=_verdict(all(max(a, b) <= 1.5 * min(a, b) for _, a, b in pairs)),
                where="§4.4",
                note="rule: within a factor 1.5 at every reference"
                + (
                    f"; adaptation frozen in {', '.join(frozen)}: those compare fixed models"
                    if frozen
                    else ""
                ),
                calibrated_from=basis.text,
            )
        )
    # Transients: a trial has one to compare only where it converged, i.e. its steady-state
    # error is no more than CONVERGED_FACTOR x its Table 6.1 cell (MRAC's above all: §5.6's
    # "slowest transient" is a claim about a converging adaptation).
    tr = {}
    for c in (c for c in THESIS_ROWS if c in set(ok["controller"])):
        vals = [
            _cell(ok, c, r, "transient_s")
            for r in ("yd1", "yd4")
            if _cell(ok, c, r, err) <= CONVERGED_FACTOR * thesis_cell(c, r)
        ]
        vals = [v for v in vals if not math.isnan(v)]
        if vals:
            tr[c] = max(vals)
    if "mrac" in set(ok["controller"]) and tr:
        slowest = max(tr, key=tr.get)
        out.append(
            Claim(
                claim="MRAC has the slowest transient (1-2 s)",
                thesis_value="1-2 s",
                our_value=", ".join(f"{c} {v:.2f} s" for c, v in tr.items())
                + (
                    ""
                    if "mrac" in tr
                    else f"; MRAC has not converged (error > {CONVERGED_FACTOR:g} × Table 6.1)"
                ),
                verdict=_verdict(slowest == "mrac") if "mrac" in tr else "not comparable",
                where="§5.6",
                note="transient_s (workbench.trial_metrics): time after which |e| stays within "
                "1.5 × the trial's steady-state maximum; the larger of y_d1 and y_d4, counted only "
                f"where a controller converged (steady-state error ≤ {CONVERGED_FACTOR:g} × its "
                "Table 6.1 cell)",
                calibrated_from=basis.text,
            )
        )
    return out


def mpc_reference_claims(metrics: pd.DataFrame) -> list[Claim]:
    """ERRATA 5: MPC's reference vector, "preview" (Eq. 4.1) against "hold"."""
    err = "max_ss_error_percent"
    main = main_campaign(metrics)
    main = main[main["controller"] == "mpc"]
    hold = metrics[(metrics["label"] == "hold") & (metrics["controller"] == "mpc")]
    rows = [
        (r, _cell(main, "mpc", r, err), _cell(hold, "mpc", r, err))
        for r in sorted(set(hold["reference"]))
    ]
    rows = [x for x in rows if not (math.isnan(x[1]) or math.isnan(x[2]))]
    if not rows:
        return []
    thesis = {r: thesis_cell("mpc", r) for r in REFERENCES}
    return [
        Claim(
            claim="MPC reference vector: 'preview' (Eq. 4.1) vs 'hold' (ERRATA 5)",
            thesis_value="; ".join(f"{r}: {thesis.get(r, math.nan):g} %" for r, _, _ in rows),
            our_value="; ".join(f"{r}: preview {a:.3g} %, hold {b:.3g} %" for r, a, b in rows),
            verdict="preview closer to the thesis"
            if sum(abs(a - thesis.get(r, a)) for r, a, _ in rows)
            < sum(abs(b - thesis.get(r, b)) for r, _, b in rows)
            else "hold closer to the thesis",
            where="§4.2, §4.4, Table 6.1, ERRATA 5",
            note="rule: smaller summed distance to Table 6.1's MPC cells; the pipeline's "
            "default is 'preview'",
        )
    ]


def mpc_n_form_claims(metrics: pd.DataFrame) -> list[Claim]:
    """Eq. (4.12): MPC with the input vector N as printed, [0, b₁, 0]ᵀ (the "printed_n" extra
    cases), beside the consistent default [0, b₁, 1]ᵀ (workbench.controllers.mpc)."""
    err = "max_ss_error_percent"
    main = main_campaign(metrics)
    main = main[(main["controller"] == "mpc") & (main["status"] == "ok")]
    printed = metrics[(metrics["label"] == "printed_n") & (metrics["controller"] == "mpc")]
    rows = []
    for r in sorted(set(printed["reference"])):
        p = printed[printed["reference"] == r].iloc[0]
        ours = _cell(main, "mpc", r, err)
        said = f"{float(p[err]):.3g} %" if str(p["status"]) == "ok" else str(p["status"])
        rows.append((r, ours, float(p[err]) if str(p["status"]) == "ok" else math.inf, said))
    rows = [x for x in rows if not math.isnan(x[1])]
    if not rows:
        return []

    def distance(col: int) -> float:
        return sum(abs(math.log(x[col] / thesis_cell("mpc", x[0]))) for x in rows)

    return [
        Claim(
            claim="MPC input vector N: consistent [0, b₁, 1]ᵀ vs printed [0, b₁, 0]ᵀ (Eq. 4.12)",
            thesis_value="; ".join(f"{r}: {thesis_cell('mpc', r):g} %" for r, *_ in rows),
            our_value="; ".join(f"{r}: consistent {a:.3g} %, printed {s}" for r, a, _, s in rows),
            verdict="printed closer to the thesis"
            if distance(2) < distance(1)
            else "consistent closer to the thesis",
            where="§4.2.1, Eq. (4.12), Table 6.1",
            note="rule: smaller summed |log(ours ÷ thesis)| over the references (a diverged "
            "trial is infinitely far); the printed N contradicts the state u(k) = u(k−1) + "
            "Δu(k) of the same equation; the pipeline's default is 'consistent'",
            calibrated_from=CONTROLLER_BASIS["mpc"],
        )
    ]


def timing_claims(compute_time: pd.DataFrame) -> list[Claim]:
    """§4.4: AMPC's mean computation time, and its growth with N_p."""
    ct = compute_time
    means = {
        c: float(ct[ct["controller"] == c]["mean_us"].median()) for c in ("ampc_np3", "ampc_np5")
    }
    medians = {c: float(ct[ct["controller"] == c]["median_us"].median()) for c in means}
    if any(math.isnan(v) for v in medians.values()):
        return []
    quoted = thesis_compute_ms()
    np3 = [1e3 * v for (c, _), v in quoted.items() if c == "ampc_np3"]
    np5 = [1e3 * v for (c, _), v in quoted.items() if c == "ampc_np5"]
    # §4.4 compares N_p = 3 and 5 at 10 Hz.
    at_10 = quoted[("ampc_np3", "yd2")], quoted[("ampc_np5", "yd2")]
    return [
        Claim(
            claim="AMPC computation time per sample (N_p = 3 / 5)",
            thesis_value=f"{min(np3):.0f}-{max(np3):.0f} / {min(np5):.0f} µs (mean)",
            our_value=f"{means['ampc_np3']:.3g} / {means['ampc_np5']:.3g} µs (mean), "
            f"{medians['ampc_np3']:.3g} / {medians['ampc_np5']:.3g} µs (median)",
            verdict="faster than the thesis"
            if means["ampc_np3"] < min(np3) and means["ampc_np5"] < min(np5)
            else "not faster than the thesis",
            where="§4.4",
            note="medians over the four references of the per-trial mean/median; numba kernels "
            "on a shared 2-core machine, the thesis's C program on its PC. Not deterministic",
        ),
        Claim(
            claim="Computation cost grows with N_p",
            thesis_value=f"{at_10[0]:g} → {at_10[1]:g} ms (×{at_10[1] / at_10[0]:.3g})",
            our_value=f"median {medians['ampc_np3']:.3g} → {medians['ampc_np5']:.3g} µs "
            f"(×{medians['ampc_np5'] / medians['ampc_np3']:.3g})",
            verdict=_verdict(medians["ampc_np5"] > medians["ampc_np3"]),
            where="§4.4",
        ),
    ]


def simulation_claims(mrac_sim: pd.DataFrame) -> list[Claim]:
    """§5.4: the MRAC drives the error of its own model (5.10) to zero."""
    e = np.abs(mrac_sim["e_um"].to_numpy())
    half = e[e.size // 2 :]
    return [
        Claim(
            claim="MRAC on model (5.10): tracking error → 0, signals bounded",
            thesis_value="error → 0 (Fig. 5.3, Theorem 1)",
            our_value=f"max |e| over the second half {half.max():.2e} µm; max |u| "
            f"{np.abs(mrac_sim['u_V']).max():.3g} V",
            verdict=_verdict(half.max() < 1e-3 and np.isfinite(e).all()),
            where="§5.4",
            note="Γ = 0.5 (not printed, ERRATA 6), projected recursion",
        )
    ]


def asymmetric_fit_claims(pi_fit_summary: pd.DataFrame) -> list[Claim]:
    """§6.3 future work: a modified PI model for asymmetric hysteresis, fitted beside (1.10)."""
    s = pi_fit_summary.set_index("method")
    asym = [m for m in s.index if str(m).startswith("asymmetric")]
    if not asym or "nnls" not in s.index:
        return []
    a, c = s.loc[asym[0]], s.loc["nnls"]
    return [
        Claim(
            claim="A polynomial-input (asymmetric) PI model fits the rig better than Eq. (1.10)",
            thesis_value="classical PI 'can only describe the symmetric hysteresis' (§1.3.2)",
            our_value=f"peak / RMS error {a['fit_error_percent']:.2f} / "
            f"{a['rms_error_percent']:.2f} % of range vs classical "
            f"{c['fit_error_percent']:.2f} / {c['rms_error_percent']:.2f} %",
            verdict=_verdict(a["rms_error_percent"] < c["rms_error_percent"]),
            where="§1.3.2, §6.3",
            note="same thresholds r = 1..16 V and data; rule: lower RMS error",
            kind=BEYOND_THESIS,
        )
    ]


#: (variant, the variants it is compared with, claim, note) for the beyond-the-thesis rows.
BEYOND = (
    (
        "ff_pi",
        ("feedforward", "pi"),
        "Feedforward + PI feedback beats either alone",
        "inverse of the PI model identified on the rig + the §3.4 PI loop; anti-windup on the "
        "total command (workbench.controllers.ff_feedback)",
    ),
    (
        "ff_asym",
        ("feedforward",),
        "Feedforward by the asymmetric PI inverse beats Eq. (2.1)",
        "numerical inverse of the polynomial-input PI model identified on the rig",
    ),
    (
        "ff_asym_pi",
        ("ff_pi", "pi"),
        "Asymmetric-inverse feedforward + PI beats ff_pi and PI",
        "as ff_pi with the asymmetric inverse",
    ),
)


def beyond_claims(metrics: pd.DataFrame) -> list[Claim]:
    """§6.3 future work: feedforward with feedback and asymmetric hysteresis, measured."""
    m = main_campaign(metrics)
    m = m[m["status"] == "ok"]
    err = "max_ss_error_percent"
    refs = sorted(set(m["reference"]))
    out = []
    for variant, parts, claim, note in BEYOND:
        if variant not in set(m["controller"]):
            continue
        rows = [(r, _cell(m, variant, r, err), [_cell(m, p, r, err) for p in parts]) for r in refs]
        # Only references where the variant and every part were measured are compared.
        rows = [(r, a, b) for r, a, b in rows if not (math.isnan(a) or any(map(math.isnan, b)))]
        if not rows:
            continue
        n_better = sum(a < min(b) for _, a, b in rows)
        shown = "; ".join(
            f"{r}: {a:.3g} vs "
            + ", ".join(f"{p} {v:.3g}" for p, v in zip(parts, b, strict=True))
            + " %"
            for r, a, b in rows
        )
        out.append(
            Claim(
                claim=claim,
                thesis_value="future work (not run)",
                our_value=shown,
                verdict=f"better at {n_better} of {len(rows)} references",
                where="§2.5, §6.3",
                note=note,
                kind=BEYOND_THESIS,
            )
        )
    return out


def report_claims(inputs: ReportInputs, *, factor: float = 2.0) -> list[Claim]:
    """Every "Does it reproduce?" row of the report, in the index's order: ERRATA 1-4 and 6-9,
    §6.1's conclusions, ERRATA 5, §4.4's timing, §5.4's simulation, §6.3's asymmetric model and
    the variants beyond the thesis, then one row per Table 6.1 cell (agreement band
    ``factor``) with §6.1's ranking. The rig's name (the acquire stage's metadata) says what
    was calibrated (:data:`RIG_BASIS`). Where the seeds stage ran (``table_6_1_seeds``), every
    verdict on a Table 6.1 cell judges its median over the seeds
    (:mod:`workbench.report.seed_medians`)."""
    m = case_metrics_by_median(inputs.case_metrics, inputs.table_6_1_seeds)
    table = table_6_1_by_median(inputs.table_6_1, inputs.table_6_1_seeds)
    rig = inputs.pi_ident_run.attrs.get("meta", {}).get("rig", {}).get("name")
    ss = inputs.table_6_1.attrs.get("meta", {}).get("steady_state_start_s")
    rejected = rejected_fractions(inputs.traces, float("nan" if ss is None else ss))
    return (
        errata_claims(inputs.inverse_table_2_2, inputs.arx_models, rig)
        + pi_discretisation_claims(m)
        + mrac_constants_claims(inputs.mrac_settings)
        + text_vs_table_claims(m)
        + chapter_6_claims(m, rig, rejected)
        + mpc_reference_claims(m)
        + mpc_n_form_claims(m)
        + timing_claims(inputs.compute_time)
        + simulation_claims(inputs.mrac_simulation)
        + asymmetric_fit_claims(inputs.pi_fit_summary)
        + beyond_claims(m)
        + claims_from_table_6_1(table, factor=factor, rig_name=rig, rejected=rejected)
    )


__all__ = [
    "AGREEING",
    "BEYOND_THESIS",
    "CALIBRATED",
    "CALIBRATED_VERDICT",
    "CONTROLLER_BASIS",
    "ERRATUM_CONFIRMED",
    "ERRATUM_NOT_CONFIRMED",
    "FROZEN_FRACTION",
    "HELD_OUT",
    "KINDS",
    "NOT_MEASURED",
    "RIG_BASIS",
    "THESIS_INTERNAL",
    "Claim",
    "RigBasis",
    "adaptation_note",
    "basis_of",
    "rejected_fractions",
    "calibrated_verdict",
    "mpc_n_form_claims",
    "mrac_constants_claims",
    "pi_discretisation_claims",
    "rig_basis",
    "table_2_1_gain_um_per_V",
    "text_vs_table_claims",
    "cell_verdict",
    "judged_error",
    "rank_by_error",
    "asymmetric_fit_claims",
    "beyond_claims",
    "chapter_6_claims",
    "claims_from_table_6_1",
    "errata_claims",
    "format_claim_value",
    "mpc_reference_claims",
    "report_claims",
    "simulation_claims",
    "timing_claims",
]
