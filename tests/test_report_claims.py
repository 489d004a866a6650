"""The report's computed verdicts (workbench.report.claims): each rule can go both ways, and
missing or diverged trials are handled, not hidden."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from workbench import comparison
from workbench.reference import load_table
from workbench.reference.catalogue import thesis_number
from workbench.report.claims import (
    NOT_MEASURED,
    THESIS_ROWS,
    _table_3_1_text,
    beyond_claims,
    cell_verdict,
    chapter_6_claims,
    claims_from_table_6_1,
    judged_error,
    timing_claims,
)
from workbench.trial_metrics import trial_metrics

REFS = ("yd1", "yd2", "yd3", "yd4")

#: Table 6.1 itself.
THESIS_LIKE = {
    "feedforward": (10, 15, 21, 16),
    "pi": (1, 6, 20, 1),
    "mpc": (3, 4, 18, 4),
    "ampc_np3": (0.4, 4, 8, 0.8),
    "ampc_np5": (0.4, 4, 8, 0.8),
    "mrac": (0.2, 1, 2, 0.5),
}


def _metrics(errors, status=None, transient=None) -> pd.DataFrame:
    rows = []
    for c, errs in errors.items():
        for r, e in zip(REFS, errs, strict=True):
            rows.append(
                {
                    "controller": c,
                    "reference": r,
                    "label": "",
                    "status": (status or {}).get((c, r), "ok"),
                    "max_ss_error_percent": float(e),
                    "transient_s": (transient or {}).get(c, 0.1),
                }
            )
    return pd.DataFrame(rows)


def _by_claim(claims):
    return {c.claim: c for c in claims}


def test_the_thesis_own_numbers_reproduce_its_conclusions():
    c = _by_claim(chapter_6_claims(_metrics(THESIS_LIKE, transient={"mrac": 1.5})))
    assert c["Feedforward is the worst controller"].verdict == "reproduces"
    assert c["PI control is good at 1 Hz and poor at 30 Hz"].verdict == "reproduces"
    assert c["mpc beats PI at high frequency (10 Hz, 30 Hz)"].verdict == "reproduces"
    assert c["AMPC with N_p = 3 and 5 give almost the same error"].verdict == "reproduces"
    assert c["MRAC has the slowest transient (1-2 s)"].verdict == "reproduces"


def test_rules_can_fail():
    worse = dict(THESIS_LIKE, pi=(5, 6, 2, 1), ampc_np5=(0.4, 40, 8, 0.8))
    c = _by_claim(chapter_6_claims(_metrics(worse, transient={"mrac": 0.01})))
    assert c["PI control is good at 1 Hz and poor at 30 Hz"].verdict == "does not reproduce"
    assert c["mpc beats PI at high frequency (10 Hz, 30 Hz)"].verdict == "does not reproduce"
    assert c["AMPC with N_p = 3 and 5 give almost the same error"].verdict == "does not reproduce"
    assert c["MRAC has the slowest transient (1-2 s)"].verdict == "does not reproduce"


def test_a_diverged_trial_ranks_as_the_worst():
    # MRAC "diverges" at 10 Hz with a small recorded error: it must not let feedforward win.
    m = _metrics(THESIS_LIKE, status={("mrac", "yd2"): "diverged"})
    c = _by_claim(chapter_6_claims(m))["Feedforward is the worst controller"]
    assert c.verdict == "partly" and "yd2 mrac" in c.our_value


def test_subsets_leave_claims_out_instead_of_failing():
    m = _metrics({"pi": THESIS_LIKE["pi"]})
    claims = _by_claim(chapter_6_claims(m))
    assert "MRAC has the slowest transient (1-2 s)" not in claims
    assert "AMPC with N_p = 3 and 5 give almost the same error" not in claims
    assert beyond_claims(m) == []
    only_pi = pd.DataFrame({"controller": ["pi"], "mean_us": [1.0], "median_us": [1.0]})
    assert timing_claims(only_pi) == []


def test_beyond_rows_count_references_where_the_variant_wins():
    m = _metrics(dict(THESIS_LIKE, ff_pi=(0.5, 3, 30, 0.5)))
    (c,) = [x for x in beyond_claims(m) if x.claim.startswith("Feedforward + PI")]
    # Beats min(feedforward, pi) at yd1 (0.5 < 1), yd2 (3 < 6) and yd4 (0.5 < 1); not at yd3.
    assert c.verdict == "better at 3 of 4 references"


def test_thesis_numbers_in_the_claims_are_read_from_the_shipped_csvs():
    """The §4.4 times, Table 6.1's cells and Table 3.1's coefficients are printed from the
    catalogue/CSVs, as the thesis prints them."""
    quantities = load_table("other_reported_figures")["quantity"]
    ct = pd.DataFrame(
        {
            "controller": ["ampc_np3", "ampc_np5"],
            "mean_us": [5.0, 6.0],
            "median_us": [4.0, 5.0],
        }
    )
    per_sample, growth = timing_claims(ct)
    np3 = pd.Series([1000 * thesis_number(q) for q in quantities if q.startswith("ampc_np3_mean")])
    np5 = 1000 * thesis_number("ampc_np5_mean_compute_time")
    assert per_sample.thesis_value == f"{np3.min():.0f}-{np3.max():.0f} / {np5:.0f} µs (mean)"
    assert per_sample.thesis_value == "364-366 / 379 µs (mean)"
    assert per_sample.verdict == "faster than the thesis"
    assert growth.thesis_value == "0.3661 → 0.3794 ms (×1.04)"
    assert growth.verdict == "reproduces"  # 5.0 > 4.0
    claims = _by_claim(chapter_6_claims(_metrics(THESIS_LIKE, transient={"mrac": 1.5})))
    assert claims["PI control is good at 1 Hz and poor at 30 Hz"].thesis_value == (
        "1 % at 1 Hz, 20 % at 30 Hz"
    )
    assert claims["mpc beats PI at high frequency (10 Hz, 30 Hz)"].thesis_value == (
        "MPC 4, 18 %; AMPC 4, 8 %; PI 6, 20 %"
    )
    arx = load_table("table_3_1_arx").set_index("parameter")["value"]
    text = _table_3_1_text()
    assert text == "0.02623, 0.007647, −0.9549, ±0.01666"
    assert text.split(", ")[0] == f"{arx['b1']:g}"


def _short_trial_metrics(controller: str, reference: str) -> dict:
    """trial_metrics of a 0.5 s trace with the default 5 s steady-state start: the window is
    empty, so the error is NaN although the trial ran ok (issue 11 item 2)."""
    t = np.arange(1000) * 0.0005
    trace = pd.DataFrame({"t_s": t, "e_um": 0.1 * np.sin(t), "compute_ns": np.full(t.size, 4e3)})
    out = trial_metrics(trace, amplitude_um=10.0)
    assert out["n_ss_samples"] == 0 and math.isnan(out["max_ss_error_percent"])
    return {"controller": controller, "reference": reference, "label": "", "status": "ok", **out}


def test_nan_measurements_get_no_verdict_and_no_rank():
    # yd1: every trial ran ok but none has a steady state. yd2: MRAC diverged, the others
    # were measured, so MRAC still ranks worst there.
    rows = [_short_trial_metrics(c, "yd1") for c in THESIS_ROWS]
    rows += [
        {
            "controller": c,
            "reference": "yd2",
            "label": "",
            "status": "ok",
            "transient_s": 0.1,
            "max_ss_error_percent": float(e),
        }
        for c, e in zip(THESIS_ROWS, (15, 6, 4, 4, 4, 1), strict=True)
        if c != "mrac"
    ]
    rows.append(
        {
            "controller": "mrac",
            "reference": "yd2",
            "label": "",
            "status": "diverged",
            "max_ss_error_percent": float("nan"),
            "transient_s": 0.1,
        }
    )
    m = pd.DataFrame(rows)
    cells = _by_claim(claims_from_table_6_1(comparison.table_6_1(m)))
    yd1 = {k: c.verdict for k, c in cells.items() if k.endswith(", yd1")}
    assert set(yd1.values()) == {NOT_MEASURED} and len(yd1) == len(THESIS_ROWS)
    assert cells["mrac max steady-state error, yd2"].verdict == "diverged"
    assert cells["pi max steady-state error, yd2"].verdict == "reproduces"
    rank1 = cells["MRAC has the smallest tracking error (yd1)"]
    assert rank1.verdict == NOT_MEASURED and "mrac" in rank1.our_value
    rank2 = cells["MRAC has the smallest tracking error (yd2)"]
    assert rank2.verdict == "does not reproduce" and rank2.our_value.endswith("MRAC diverged")
    worst = _by_claim(chapter_6_claims(m))["Feedforward is the worst controller"]
    # yd1 is not ranked at all; at yd2 the diverged MRAC is the worst.
    assert worst.verdict == "does not reproduce"
    assert worst.our_value.startswith("worst: yd2 mrac;") and "yd1 not measured" in worst.our_value


def test_all_nan_ranking_is_not_measured():
    m = pd.DataFrame([_short_trial_metrics(c, r) for c in THESIS_ROWS for r in REFS])
    worst = _by_claim(chapter_6_claims(m))["Feedforward is the worst controller"]
    assert worst.verdict == NOT_MEASURED and "worst:" not in worst.our_value
    claims = claims_from_table_6_1(comparison.table_6_1(m))
    assert {c.verdict for c in claims} == {NOT_MEASURED}


def test_the_rule_itself():
    assert judged_error("diverged", 0.01) == math.inf
    assert math.isnan(judged_error("ok", math.nan))
    assert cell_verdict("failed", 1.0, 2.0) == "failed"
    assert cell_verdict("ok", math.nan, 2.0) == NOT_MEASURED
    assert cell_verdict("ok", 3.0, 2.0) == "does not reproduce"


# ---------------------------------------------------------------- verdict kinds (issue 10)
def _arx_frame(swap: bool = False) -> pd.DataFrame:
    from workbench.ident.arx import ARXModel

    rows = []
    for name, sign in (("thesis_table_3_1_a2_minus", -1), ("thesis_table_3_1_a2_plus", +1)):
        m = ARXModel.table_3_1(a2_sign=-sign if swap else sign)
        rows.append(
            {
                "model": name,
                "a1": m.a[0],
                "a2": m.a[1],
                "b1": m.b[0],
                "b2": m.b[1],
                "dc_gain_um_per_V": m.dc_gain,
                "sim_rmse_um": 1.0 if sign < 0 else 6.0,
                "pole1_abs": 0.97,
                "pole2_abs": 0.02,
                "fit_percent": 90.0,
            }
        )
    for name in ("least_squares", "output_error"):
        rows.append(dict(rows[0], model=name))
    return pd.DataFrame(rows)


def test_the_errata_are_thesis_internal_and_quote_the_printed_sign():
    from workbench.hysteresis.inverse import compare_to_printed
    from workbench.report.claims import (
        CALIBRATED,
        ERRATUM_CONFIRMED,
        THESIS_INTERNAL,
        errata_claims,
    )

    c = _by_claim(errata_claims(compare_to_printed(None), _arx_frame(), "pft1110-sim"))
    t22 = c["Table 2.2 follows from Table 2.1 by Eqs. (2.2)-(2.4)"]
    printed = load_table("table_2_2_inverse_pi_as_printed").set_index("i")
    assert printed.loc[1, "weight_mu_hat"] > 0  # printed with a + sign (ERRATA 1)
    assert f"μ̂₁ = +{printed.loc[1, 'weight_mu_hat']:.4f}" in t22.thesis_value
    assert t22.verdict == ERRATUM_CONFIRMED and t22.kind == THESIS_INTERNAL
    assert "contradicts itself" in t22.note
    a2 = c["Table 3.1's printed a₂ agrees with the thesis's other numbers"]
    assert a2.verdict == ERRATUM_CONFIRMED and a2.kind == THESIS_INTERNAL
    rig_run = [x for x in c.values() if x.claim.startswith("Table 3.1 with §4.2.2's a₂")][0]
    assert rig_run.kind == CALIBRATED and rig_run.verdict == "calibrated"
    assert "pft1110-sim" in rig_run.calibrated_from


def test_the_errata_rules_can_fail():
    from workbench.hysteresis.inverse import compare_to_printed
    from workbench.report.claims import ERRATUM_NOT_CONFIRMED, errata_claims

    agreeing = compare_to_printed(None).assign(r_hat_agrees_4dp=True, mu_hat_agrees_4dp=True)
    c = _by_claim(errata_claims(agreeing, _arx_frame(swap=True)))
    assert c["Table 2.2 follows from Table 2.1 by Eqs. (2.2)-(2.4)"].verdict == (
        ERRATUM_NOT_CONFIRMED
    )
    # With the signs swapped, the printed sign is the one near Table 2.1's gain.
    a2 = c["Table 3.1's printed a₂ agrees with the thesis's other numbers"]
    assert a2.verdict == ERRATUM_NOT_CONFIRMED


def test_table_2_1_gain_is_the_errata_1_2_um_per_V():
    from workbench.report.claims import table_2_1_gain_um_per_V

    assert 1.1 < table_2_1_gain_um_per_V() < 1.3  # ERRATA 2: "about 1.2 µm/V over ±22 V"


def test_a_cell_is_calibrated_only_where_the_rig_was_chosen_from_its_row():
    from workbench.report.claims import CALIBRATED, HELD_OUT, RIG_BASIS

    m = _metrics(dict(THESIS_LIKE, pi=(1, 6, 60, 1)))
    t = comparison.table_6_1(m)
    derived = _by_claim(claims_from_table_6_1(t, rig_name="pft1110-sim"))
    slow = _by_claim(claims_from_table_6_1(t, rig_name="pft1110-slow"))
    assert RIG_BASIS["pft1110-slow"].calibrated_rows == ("pi",)
    assert derived["pi max steady-state error, yd1"].kind == HELD_OUT
    assert derived["pi max steady-state error, yd1"].verdict == "reproduces"
    assert slow["pi max steady-state error, yd1"].kind == CALIBRATED
    assert slow["pi max steady-state error, yd1"].verdict == "calibrated"
    assert slow["pi max steady-state error, yd3"].verdict == "calibrated, yet does not reproduce"
    assert slow["mpc max steady-state error, yd1"].kind == HELD_OUT
    for c in derived.values():  # every verdict names what it was calibrated from
        assert c.calibrated_from
    assert "§3.4's K_p" in derived["pi max steady-state error, yd1"].calibrated_from
    assert "Table 6.1's PI row" in slow["pi max steady-state error, yd1"].calibrated_from
    unknown = _by_claim(claims_from_table_6_1(t, rig_name="my-bench"))
    assert "my-bench" in unknown["pi max steady-state error, yd1"].calibrated_from


def test_mrac_and_feedforward_cells_say_they_depend_on_the_plant():
    t = comparison.table_6_1(_metrics(dict(THESIS_LIKE, mrac=(0.2, 1, 20, 0.5))))
    c = _by_claim(claims_from_table_6_1(t))
    assert "conclusion map" in c["mrac max steady-state error, yd1"].note
    assert "conclusion map" in c["feedforward max steady-state error, yd1"].note
    assert "ERRATA 6" in c["mrac max steady-state error, yd3"].note
    assert "ERRATA 6" not in c["mrac max steady-state error, yd1"].note  # it reproduces
    assert "conclusion map" not in c["pi max steady-state error, yd1"].note


def test_an_unknown_kind_is_refused():
    from workbench.report.claims import Claim

    with pytest.raises(ValueError, match="kind: must be one of"):
        Claim("c", 1.0, 1.0, "reproduces", kind="vibes")


def test_the_slowest_transient_needs_mrac_to_have_converged():
    # MRAC's transient is the longest, but its y_d1 and y_d4 errors are 3x the thesis's.
    errs = dict(THESIS_LIKE, mrac=(0.6, 1, 2, 1.5))
    c = _by_claim(chapter_6_claims(_metrics(errs, transient={"mrac": 1.5})))
    tr = c["MRAC has the slowest transient (1-2 s)"]
    assert tr.verdict == "not comparable" and "has not converged" in tr.our_value
    ok = dict(THESIS_LIKE, mrac=(0.4, 1, 2, 1.0))  # exactly 2x: converged
    c = _by_claim(chapter_6_claims(_metrics(ok, transient={"mrac": 1.5})))
    assert c["MRAC has the slowest transient (1-2 s)"].verdict == "reproduces"


def test_text_and_table_disagreements_show_both_numbers_and_ours():
    from workbench.reference.catalogue import thesis_text_percent
    from workbench.report.claims import ERRATUM_CONFIRMED, text_vs_table_claims

    m = _metrics(dict(THESIS_LIKE, mpc=(3, 4, 9, 4)))
    claims = text_vs_table_claims(m)
    differing = {
        k for k, (v, _) in thesis_text_percent().items() if v != thesis_cell_of(*k) and v == v
    }
    assert len(claims) == len(differing) >= 2
    (mpc,) = [c for c in claims if c.claim.startswith("mpc at yd3")]
    assert mpc.verdict == ERRATUM_CONFIRMED
    assert "Table 6.1 18 %" in mpc.thesis_value and "8 %" in mpc.thesis_value
    assert mpc.our_value == "9 % (nearer the text)"


def thesis_cell_of(variant: str, reference: str) -> float:
    from workbench.reference.catalogue import thesis_cell

    return thesis_cell(variant, reference)


def test_the_printed_ki_reading_is_confirmed_only_if_it_fails():
    from workbench.report.claims import (
        ERRATUM_CONFIRMED,
        ERRATUM_NOT_CONFIRMED,
        pi_discretisation_claims,
    )

    m = _metrics(THESIS_LIKE)
    extra = m[(m.controller == "pi") & (m.reference == "yd1")].assign(label="unstable")
    (c,) = pi_discretisation_claims(pd.concat([m, extra.assign(status="diverged")]))
    assert c.verdict == ERRATUM_CONFIRMED and "per sample: diverged" in c.our_value
    (c,) = pi_discretisation_claims(pd.concat([m, extra]))
    assert c.verdict == ERRATUM_NOT_CONFIRMED
    assert pi_discretisation_claims(m) == []


def test_the_mrac_constants_and_table_5_1_sampling_are_named():
    from workbench.report.claims import mrac_constants_claims
    from workbench.stages.report import mrac_settings_frame

    c = _by_claim(mrac_constants_claims(mrac_settings_frame()))
    assert "a_m = 0" in c["Table 5.1 gives every constant of the MRAC"].our_value
    dt = c["Table 5.1's sampling time is the chapter's"]
    printed = load_table("table_5_1_mrac_settings").set_index("reference")
    odd = printed["sampling_time_s_as_printed"] != printed["sampling_time_s_as_printed"].mode()[0]
    assert dt.note.startswith(", ".join(printed.index[odd]))
    assert mrac_constants_claims(pd.DataFrame()) == []


def test_the_rejected_fraction_marks_frozen_adaptation():
    from workbench.report.claims import FROZEN_FRACTION, rejected_fractions

    t = np.arange(20) * 0.5  # 0 .. 9.5 s; steady state from 5 s: 10 samples
    rej3 = np.r_[np.ones(10), np.ones(6), np.zeros(4)]  # 60 % of the steady state
    rej5 = np.r_[np.ones(10), np.ones(2), np.zeros(8)]  # 20 %
    traces = pd.concat(
        [
            pd.DataFrame({"case_id": "ampc_np3-yd3", "t_s": t, "est_degenerate": rej3}),
            pd.DataFrame({"case_id": "ampc_np5-yd3", "t_s": t, "est_degenerate": rej5}),
            pd.DataFrame({"case_id": "pi-yd3", "t_s": t, "est_degenerate": np.nan}),
        ]
    )
    frac = rejected_fractions(traces, 5.0)
    assert frac == pytest.approx({"ampc_np3-yd3": 0.6, "ampc_np5-yd3": 0.2})
    assert frac["ampc_np3-yd3"] > FROZEN_FRACTION > frac["ampc_np5-yd3"]
    t61 = comparison.table_6_1(_metrics(THESIS_LIKE))
    c = _by_claim(claims_from_table_6_1(t61, rejected=frac))
    assert "adaptation frozen: the estimate was rejected at 60 %" in (
        c["ampc_np3 max steady-state error, yd3"].note
    )
    np5 = c["ampc_np5 max steady-state error, yd3"].note
    assert "rejected at 20 %" in np5 and "frozen" not in np5
    assert "rejected" not in c["ampc_np3 max steady-state error, yd1"].note
    same = _by_claim(chapter_6_claims(_metrics(THESIS_LIKE), rejected=frac))
    assert "adaptation frozen in ampc_np3-yd3" in (
        same["AMPC with N_p = 3 and 5 give almost the same error"].note
    )
    assert rejected_fractions(traces.drop(columns="est_degenerate"), 5.0) == {}


def test_the_printed_n_case_is_compared_with_the_consistent_default():
    from workbench.report.claims import mpc_n_form_claims

    m = _metrics(dict(THESIS_LIKE, mpc=(6, 8, 36, 8)))  # consistent: 2x the thesis
    near = m[m.controller == "mpc"].assign(label="printed_n")  # printed: the thesis itself
    near["max_ss_error_percent"] = list(THESIS_LIKE["mpc"])
    (c,) = mpc_n_form_claims(pd.concat([m, near]))
    assert c.verdict == "printed closer to the thesis"
    assert "yd3: consistent 36 %, printed 18 %" in c.our_value
    far = near.assign(status="diverged")
    (c,) = mpc_n_form_claims(pd.concat([m, far]))
    assert c.verdict == "consistent closer to the thesis" and "printed diverged" in c.our_value
    assert mpc_n_form_claims(m) == []
