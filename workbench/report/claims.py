"""The report's "Does it reproduce?" rows: every claim of the thesis the run checks.

Each function turns artifacts into :class:`Claim` rows: the thesis's number or statement (read
from the catalogue, :mod:`workbench.reference.catalogue`, or the shipped CSVs), ours, and a
verdict whose rule is stated in the note. Verdicts are computed, never written by hand.
:func:`report_claims` gathers them all for the report, in the index's order.

One concept, the claims, in one module (issue 9): it runs over 500 lines because each claim's
rule and note are spelled out where its verdict is computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from workbench.reference import load_table
from workbench.reference.catalogue import (
    REFERENCES,
    main_campaign,
    thesis_cell,
    thesis_compute_ms,
    thesis_variants,
)
from workbench.report.inputs import ReportInputs
from workbench.report.vocabulary import sort_cases

#: The references the thesis calls high frequency (§4.4, §6.1: 10 Hz and 30 Hz).
HIGH_FREQ: tuple[str, ...] = tuple(
    r.name for r in REFERENCES.values() if len(r.frequencies_hz) == 1 and r.frequencies_hz[0] >= 10
)
#: The variants the thesis compares (Table 6.1 with AMPC at N_p = 3 and 5).
THESIS_ROWS: tuple[str, ...] = thesis_variants()


#: The verdict of a cell whose trial ran ok but whose measurement is NaN (an empty
#: steady-state window, a missing trial): no data, so no verdict and no rank.
NOT_MEASURED = "not measured"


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
    """

    claim: str
    thesis_value: str | float
    our_value: str | float
    verdict: str
    where: str = ""
    unit: str = ""
    note: str = ""


def format_claim_value(x: str | float, unit: str = "") -> str:
    """A claim's value as the index prints it: numbers to 4 significant digits, NaN as "—"."""
    if isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool):
        v = float(x)
        s = "—" if math.isnan(v) else f"{v:.4g}"
    else:
        s = str(x)
    return f"{s} {unit}".strip() if unit and s != "—" else s


def claims_from_table_6_1(frame: pd.DataFrame, *, factor: float = 2.0) -> list[Claim]:
    """Claims from the metrics stage's ``table_6_1`` artifact
    (:func:`workbench.comparison.table_6_1`), in the report's case order.

    One claim per cell with a thesis value: "reproduces" when ours is within ``factor`` of
    the thesis's (either way), "better than the thesis" when ours is more than ``factor``
    times smaller, "does not reproduce" when more than ``factor`` times larger, and
    "diverged" for a trial that did. Plus §6.1's ranking claim that MRAC has the smallest
    error, checked per reference.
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
        verdict = cell_verdict(str(rec.get("status", "ok")), ratio, factor)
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
                "not measured is not ranked)",
            )
        )
    return claims


def _verdict(ok: bool) -> str:
    return "reproduces" if ok else "does not reproduce"


def _cell(metrics: pd.DataFrame, controller: str, reference: str, col: str) -> float:
    sel = metrics[(metrics["controller"] == controller) & (metrics["reference"] == reference)]
    return float(sel[col].iloc[0]) if len(sel) else math.nan


def errata_claims(inverse_cmp: pd.DataFrame, arx: pd.DataFrame) -> list[Claim]:
    """ERRATA 1 (Table 2.2 vs Eqs. 2.2-2.4), ERRATA 2 (sign of a₂), ERRATA 3 (LS vs Table 3.1)."""
    out = []
    row2 = inverse_cmp[inverse_cmp["i"] == 2].iloc[0]
    row1 = inverse_cmp[inverse_cmp["i"] == 1].iloc[0]
    n_agree = int(inverse_cmp["r_hat_agrees_4dp"].sum() + inverse_cmp["mu_hat_agrees_4dp"].sum())
    out.append(
        Claim(
            claim="Table 2.2 follows from Table 2.1 by Eqs. (2.2)-(2.4)",
            thesis_value=f"r̂₂ = {row2['r_hat_printed']:.4f}, μ̂₁ = {row1['mu_hat_printed']:+.4f}",
            our_value=f"r̂₂ = {row2['r_hat_computed']:.4f}, μ̂₁ = {row1['mu_hat_computed']:+.4f}",
            verdict=_verdict(n_agree == 2 * len(inverse_cmp)),
            where="Table 2.2, ERRATA 1",
            note=f"{n_agree} of {2 * len(inverse_cmp)} entries agree to 4 decimals; the computed "
            "inverse composed with Table 2.1 is the identity (tests/test_hysteresis_inverse.py)",
        )
    )
    a = arx.set_index("model")
    minus, plus = a.loc["thesis_table_3_1_a2_minus"], a.loc["thesis_table_3_1_a2_plus"]
    out.append(
        Claim(
            claim="Table 3.1's a₂ = +0.01666 (vs −0.01666 in §4.2.2)",
            thesis_value="DC gain ≈ 1.2 µm/V (Table 2.1 over ±22 V)",
            our_value=f"DC gain {plus['dc_gain_um_per_V']:.3f} (+) vs "
            f"{minus['dc_gain_um_per_V']:.3f} (−) µm/V; simulation RMSE on the rig's §3.2 run "
            f"{plus['sim_rmse_um']:.2f} vs {minus['sim_rmse_um']:.2f} µm",
            verdict="− sign fits" if minus["sim_rmse_um"] < plus["sim_rmse_um"] else "+ sign fits",
            where="Table 3.1, §4.2.2, ERRATA 2",
            note="the pipeline's MPC uses a₂ = −0.01666",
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
            f"{rel:.3g}); the thesis says its values were 'manually refined'",
        )
    )
    return out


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


def chapter_6_claims(metrics: pd.DataFrame) -> list[Claim]:
    """The qualitative conclusions of §6.1, each checked with a stated rule. Claims whose
    controllers or references were not run are left out."""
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
                "measured is not ranked)",
            )
        )
    pi1, pi3 = _cell(ok, "pi", "yd1", err), _cell(ok, "pi", "yd3", err)
    if not (math.isnan(pi1) or math.isnan(pi3)):
        out.append(
            Claim(
                claim="PI control is good at 1 Hz and poor at 30 Hz",
                thesis_value=f"{thesis_cell('pi', 'yd1'):g} % at 1 Hz, "
                f"{thesis_cell('pi', 'yd3'):g} % at 30 Hz",
                our_value=f"{pi1:.3g} % at 1 Hz, {pi3:.3g} % at 30 Hz",
                verdict=_verdict(pi1 <= 2.0 and pi3 >= 10.0),
                where="§3.4, §6.1",
                note="rule: ≤ 2 % at 1 Hz and ≥ 10 % at 30 Hz. The rig's driver resistance was "
                "chosen with the §3.4 PI loop in view (hw/pft1110-sim.toml), so this row is not "
                "an independent check",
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
            )
        )
    pairs = [(r, _cell(ok, "ampc_np3", r, err), _cell(ok, "ampc_np5", r, err)) for r in refs]
    pairs = [p for p in pairs if not (math.isnan(p[1]) or math.isnan(p[2]))]
    if pairs:
        out.append(
            Claim(
                claim="AMPC with N_p = 3 and 5 give almost the same error",
                thesis_value="'almost the same' (§4.4)",
                our_value="; ".join(f"{r}: {a:.3g} vs {b:.3g} %" for r, a, b in pairs),
                verdict=_verdict(all(max(a, b) <= 1.5 * min(a, b) for _, a, b in pairs)),
                where="§4.4",
                note="rule: within a factor 1.5 at every reference",
            )
        )
    # Transients: only trials that converge (steady-state error ≤ 10 %) have one to compare.
    tr = {}
    for c in (c for c in THESIS_ROWS if c in set(ok["controller"])):
        vals = [
            _cell(ok, c, r, "transient_s") for r in ("yd1", "yd4") if _cell(ok, c, r, err) <= 10.0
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
                + ("" if "mrac" in tr else "; MRAC does not converge (error > 10 %)"),
                verdict=_verdict(slowest == "mrac") if "mrac" in tr else "not comparable",
                where="§5.6",
                note="transient_s (workbench.trial_metrics): time after which |e| stays within "
                "1.5 × the trial's steady-state maximum; the larger of y_d1 and y_d4, counted only "
                "where the steady-state error is ≤ 10 %",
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
            )
        )
    return out


def report_claims(inputs: ReportInputs, *, factor: float = 2.0) -> list[Claim]:
    """Every "Does it reproduce?" row of the report, in the index's order: ERRATA 1-3, §6.1's
    conclusions, ERRATA 5, §4.4's timing, §5.4's simulation, §6.3's asymmetric model and the
    variants beyond the thesis, then one row per Table 6.1 cell (agreement band ``factor``)
    with §6.1's ranking."""
    m = inputs.case_metrics
    return (
        errata_claims(inputs.inverse_table_2_2, inputs.arx_models)
        + chapter_6_claims(m)
        + mpc_reference_claims(m)
        + timing_claims(inputs.compute_time)
        + simulation_claims(inputs.mrac_simulation)
        + asymmetric_fit_claims(inputs.pi_fit_summary)
        + beyond_claims(m)
        + claims_from_table_6_1(inputs.table_6_1, factor=factor)
    )


__all__ = [
    "NOT_MEASURED",
    "Claim",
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
