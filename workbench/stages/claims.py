"""The report's "Does it reproduce?" rows beyond the Table 6.1 cells.

Each function turns artifacts into :class:`workbench.report.index.Claim` rows: the thesis's
number or statement, ours, and a verdict whose rule is stated in the note. Verdicts are
computed, never written by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from workbench.report.index import Claim

HIGH_FREQ = ("yd2", "yd3")
THESIS_ROWS = ("feedforward", "pi", "mpc", "ampc_np3", "ampc_np5", "mrac")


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
            thesis_value="0.02623, 0.007647, −0.9549, ±0.01666",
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


def _ranked(m: pd.DataFrame, reference: str) -> pd.DataFrame:
    """The thesis's controllers on one reference, worst last; a diverged or failed trial
    ranks as the worst (its error counts as infinite)."""
    g = m[m["controller"].isin(THESIS_ROWS) & (m["reference"] == reference)].copy()
    g["_rank"] = g["max_ss_error_percent"].where(g["status"] == "ok", math.inf)
    return g.sort_values("_rank")


def chapter_6_claims(metrics: pd.DataFrame) -> list[Claim]:
    """The qualitative conclusions of §6.1, each checked with a stated rule. Claims whose
    controllers or references were not run are left out."""
    m = metrics[metrics["label"] == ""]
    ok = m[m["status"] == "ok"]
    refs = [r for r in sorted(set(m["reference"])) if not _ranked(m, r).empty]
    err = "max_ss_error_percent"
    out = []
    if refs:
        worst = {r: _ranked(m, r).iloc[-1]["controller"] for r in refs}
        n_ff = sum(w == "feedforward" for w in worst.values())
        out.append(
            Claim(
                claim="Feedforward is the worst controller",
                thesis_value="worst at every reference (Table 6.1)",
                our_value="worst: " + ", ".join(f"{r} {w}" for r, w in worst.items()),
                verdict="reproduces"
                if n_ff == len(refs)
                else ("partly" if n_ff else "does not reproduce"),
                where="§6.1, Table 6.1",
                note="rule: highest max steady-state error among the thesis's controllers "
                "(a diverged trial counts as the worst)",
            )
        )
    pi1, pi3 = _cell(ok, "pi", "yd1", err), _cell(ok, "pi", "yd3", err)
    if not (math.isnan(pi1) or math.isnan(pi3)):
        out.append(
            Claim(
                claim="PI control is good at 1 Hz and poor at 30 Hz",
                thesis_value="1 % at 1 Hz, 20 % at 30 Hz",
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
                thesis_value="MPC 4, 18 %; AMPC 4, 8 %; PI 6, 20 %",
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
                note="transient_s (workbench.metrics): time after which |e| stays within 1.5 × "
                "the trial's steady-state maximum; the larger of y_d1 and y_d4, counted only "
                "where the steady-state error is ≤ 10 %",
            )
        )
    return out


def mpc_reference_claims(metrics: pd.DataFrame) -> list[Claim]:
    """ERRATA 5: MPC's reference vector, "preview" (Eq. 4.1) against "hold"."""
    err = "max_ss_error_percent"
    main = metrics[(metrics["label"] == "") & (metrics["controller"] == "mpc")]
    hold = metrics[(metrics["label"] == "hold") & (metrics["controller"] == "mpc")]
    rows = [
        (r, _cell(main, "mpc", r, err), _cell(hold, "mpc", r, err))
        for r in sorted(set(hold["reference"]))
    ]
    rows = [x for x in rows if not (math.isnan(x[1]) or math.isnan(x[2]))]
    if not rows:
        return []
    thesis = {"yd2": 4.0, "yd3": 18.0}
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
    return [
        Claim(
            claim="AMPC computation time per sample (N_p = 3 / 5)",
            thesis_value="364-366 / 379 µs (mean)",
            our_value=f"{means['ampc_np3']:.3g} / {means['ampc_np5']:.3g} µs (mean), "
            f"{medians['ampc_np3']:.3g} / {medians['ampc_np5']:.3g} µs (median)",
            verdict="faster than the thesis"
            if means["ampc_np3"] < 364.4 and means["ampc_np5"] < 379.4
            else "not faster than the thesis",
            where="§4.4",
            note="medians over the four references of the per-trial mean/median; numba kernels "
            "on a shared 2-core machine, the thesis's C program on its PC. Not deterministic",
        ),
        Claim(
            claim="Computation cost grows with N_p",
            thesis_value="0.3661 → 0.3794 ms (×1.04)",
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
    m = metrics[(metrics["label"] == "") & (metrics["status"] == "ok")]
    err = "max_ss_error_percent"
    refs = sorted(set(m["reference"]))
    out = []
    for variant, parts, claim, note in BEYOND:
        if variant not in set(m["controller"]):
            continue
        rows = [(r, _cell(m, variant, r, err), [_cell(m, p, r, err) for p in parts]) for r in refs]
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
