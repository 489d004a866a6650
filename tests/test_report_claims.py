"""The report's computed verdicts (workbench.report.claims): each rule can go both ways, and
missing or diverged trials are handled, not hidden."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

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
