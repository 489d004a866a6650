"""Report tables: the published numbers are the input numbers; thesis values are the CSVs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from workbench import comparison
from workbench.reference import TABLE_2_1_A, load_table
from workbench.reference.catalogue import REFERENCES, VARIANTS, thesis_variants
from workbench.report.campaign_tables import (
    compute_time_table,
    parse_table_6_1_markdown,
    table_6_1,
)
from workbench.report.document import markdown_table
from workbench.report.table_files import parse_markdown_table
from workbench.report.tables import table_2_1, table_2_2, table_3_1, table_5_1

#: Table 6.1's row and column of each thesis variant and reference (the catalogue's).
TABLE_6_1_ROWS = {v: VARIANTS[v].table_6_1_row for v in thesis_variants()}
TABLE_6_1_COLUMNS = {r.name: r.table_6_1_column for r in REFERENCES.values()}

#: The catalogue's thesis variants plus one with no thesis row.
CONTROLLERS = ("feedforward", "pi", "mpc", "ampc_np3", "ampc_np5", "mrac", "mpc_hold")
REFS = ("yd1", "yd2", "yd3", "yd4")


def _metrics(seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for c in CONTROLLERS:
        for r in REFS:
            rows.append(
                {
                    "controller": c,
                    "reference": r,
                    # Irrational-looking values, so rounding would show.
                    "max_ss_error_percent": float(rng.uniform(0.05, 25.0)),
                    "compute_mean_ns": float(rng.uniform(800, 9000)),
                    "compute_median_ns": float(rng.uniform(800, 9000)),
                    "compute_p99_ns": float(rng.uniform(800, 9000)),
                    "compute_max_ns": float(rng.uniform(9000, 20000)),
                    "deadline_misses": int(rng.integers(0, 3)),
                    "status": "ok",
                }
            )
    df = pd.DataFrame(rows)
    df.loc[(df.controller == "pi") & (df.reference == "yd3"), "status"] = "diverged"
    return df


def _table_6_1(m: pd.DataFrame, out_dir, **kw):
    """The metrics stage's computation, then the report's rendering."""
    return table_6_1(comparison.table_6_1(m), out_dir, **kw)


def _compute_time(m: pd.DataFrame, out_dir):
    return compute_time_table(comparison.compute_time_table(m), out_dir)


def test_table_6_1_csv_equals_input_metrics_exactly(tmp_path):
    m = _metrics()
    out = _table_6_1(m, tmp_path)
    back = pd.read_csv(out.csv_path)
    merged = m.merge(back, on=["controller", "reference"], validate="one_to_one")
    assert len(merged) == len(m) == 28
    # Written with %.17g: float64 round-trips exactly.
    np.testing.assert_array_equal(merged.max_ss_error_percent, merged.ours_percent)
    thesis = load_table("table_6_1_max_error_percent").set_index("controller")
    for rec in merged.to_dict("records"):
        row = TABLE_6_1_ROWS.get(rec["controller"])
        if row is None:  # mpc_hold: no thesis row
            assert np.isnan(rec["thesis_percent"]) and np.isnan(rec["ratio_ours_to_thesis"])
            continue
        th = float(thesis.loc[row, TABLE_6_1_COLUMNS[rec["reference"]]])
        assert rec["thesis_percent"] == th
        assert rec["ratio_ours_to_thesis"] == pytest.approx(rec["ours_percent"] / th, rel=1e-12)
    assert set(back.loc[back.status != "ok", "controller"]) == {"pi"}


def test_table_6_1_markdown_shows_the_input_numbers(tmp_path):
    m = _metrics(seed=11)
    out = _table_6_1(m, tmp_path, decimals=2)
    parsed = parse_table_6_1_markdown(out.md_path.read_text(encoding="utf-8"))
    merged = m.merge(parsed, on=["controller", "reference"], validate="one_to_one")
    assert len(merged) == 28
    # Printed with 2 decimals: off by at most half a unit in the last place.
    assert np.all(np.abs(merged.ours - merged.max_ss_error_percent) <= 0.005 + 1e-12)
    np.testing.assert_array_equal(merged.ours, np.round(merged.max_ss_error_percent, 2))
    thesis = load_table("table_6_1_max_error_percent").set_index("controller")
    for rec in merged.to_dict("records"):
        row = TABLE_6_1_ROWS.get(rec["controller"])
        if row is not None:
            assert rec["thesis"] == thesis.loc[row, TABLE_6_1_COLUMNS[rec["reference"]]]
    text = out.md_path.read_text(encoding="utf-8")
    assert "[diverged]" in text
    # ERRATA 9: the text's differing values are shown beside the table's.
    assert "text 8" in text and "text 2" in text


def test_table_6_1_thesis_values_come_from_the_catalogue_with_mrac_text_values(tmp_path):
    assert list(TABLE_6_1_ROWS) == ["feedforward", "pi", "mpc", "ampc_np3", "ampc_np5", "mrac"]
    table = comparison.table_6_1(_metrics())
    out = table_6_1(table, tmp_path)
    # The report renders the artifact's numbers: nothing is recomputed on the way.
    shown = out.frame.set_index(["controller", "reference"])
    art = table.set_index(["controller", "reference"]).loc[shown.index]
    np.testing.assert_array_equal(shown.ours_percent, art.measured_percent)
    np.testing.assert_array_equal(shown.ratio_ours_to_thesis, art.ratio)
    mrac = out.frame[out.frame.controller == "mrac"].set_index("reference")
    # §5.5: within ±0.02, 0.1, 0.2, 0.05 µm of the 10 µm amplitude, in percent.
    assert mrac.thesis_text_percent.to_dict() == {"yd1": 0.2, "yd2": 1.0, "yd3": 2.0, "yd4": 0.5}
    long_form = out.md_path.read_text(encoding="utf-8").split("Long form:")[1]
    rows = parse_markdown_table(long_form.strip())
    got = rows[rows.controller == "mrac"].set_index("reference").thesis_text_percent.to_dict()
    assert got == {"yd1": "0.2", "yd2": "1", "yd3": "2", "yd4": "0.5"}
    assert "MRAC §5.5: 0.02, 0.1, 0.2, 0.05 µm" in out.md_path.read_text(encoding="utf-8")


def test_table_6_1_rejects_bad_metrics(tmp_path):
    m = _metrics()
    with pytest.raises(ValueError, match="^metrics: missing column 'max_ss_error_percent'"):
        comparison.table_6_1(m.drop(columns=["max_ss_error_percent"]))
    t = comparison.table_6_1(m)
    with pytest.raises(ValueError, match="^table_6_1: missing columns"):
        table_6_1(t.drop(columns=["ratio"]), tmp_path)
    with pytest.raises(ValueError, match="^table_6_1: duplicate"):
        table_6_1(pd.concat([t, t.iloc[:1]]), tmp_path)


def test_table_2_1_beside_thesis(tmp_path):
    ours = load_table("table_2_1_pi_model")
    ours["weight_mu"] = ours["weight_mu"] * 1.25
    ours.attrs["A"] = 0.47
    out = table_2_1(ours, tmp_path, label="lm")
    back = pd.read_csv(out.csv_path)
    ops = back[back.i != "A"]
    np.testing.assert_array_equal(ops.weight_mu_lm.to_numpy(), ours.weight_mu.to_numpy())
    thesis_mu = load_table("table_2_1_pi_model").weight_mu.to_numpy()
    np.testing.assert_allclose(ops.weight_difference, thesis_mu * 0.25, rtol=1e-12)
    a = back[back.i == "A"].iloc[0]
    assert a.weight_mu_lm == 0.47 and a.weight_mu_thesis == TABLE_2_1_A
    with pytest.raises(ValueError, match="^A:"):
        table_2_1(load_table("table_2_1_pi_model"), tmp_path)


def test_table_2_2_computed_beside_printed(tmp_path):
    printed = load_table("table_2_2_inverse_pi_as_printed")
    inv = pd.DataFrame(
        {"i": printed.i, "r_hat": printed.threshold_r_hat * 2, "mu_hat": -printed.weight_mu_hat}
    )
    inv.attrs["A_hat"] = 2.0
    out = table_2_2(inv, tmp_path)
    back = pd.read_csv(out.csv_path)
    rows = back[back.i != "A_hat"]
    np.testing.assert_array_equal(rows.r_hat_eq.to_numpy(), inv.r_hat.to_numpy())
    np.testing.assert_array_equal(rows.mu_hat_thesis.to_numpy(), printed.weight_mu_hat.to_numpy())
    assert "ERRATA 1" in out.md_path.read_text(encoding="utf-8")


def test_table_3_1_dc_gains_match_errata_2(tmp_path):
    out = table_3_1({"least_squares": {"b1": 0.03, "b2": 0.01, "a1": -0.9, "a2": -0.05}}, tmp_path)
    back = pd.read_csv(out.csv_path).set_index("parameter")
    # ERRATA 2: DC gain 0.55 µm/V with a2 = +0.01666, 1.19 µm/V with a2 = -0.01666.
    assert back.loc["dc_gain_um_per_V", "thesis_as_printed"] == pytest.approx(0.5485, abs=5e-4)
    assert back.loc["dc_gain_um_per_V", "thesis_a2_sec_4_2_2"] == pytest.approx(1.1912, abs=5e-4)
    assert back.loc["dc_gain_um_per_V", "least_squares"] == pytest.approx(0.04 / 0.05, rel=1e-12)
    assert back.loc["a2", "least_squares"] == -0.05
    with pytest.raises(ValueError, match="^identified: method 'x' lacks"):
        table_3_1({"x": {"b1": 1.0}}, tmp_path)


def test_table_5_1_flags_errata(tmp_path):
    s = load_table("table_5_1_mrac_settings").rename(
        columns={"sampling_time_s_as_printed": "sampling_time_s"}
    )
    s["sampling_time_s"] = 0.0005
    s["alpha_0"] = 1e-4
    out = table_5_1(s, tmp_path)
    f = out.frame
    st = f[f.setting == "sampling_time_s"].set_index("reference")
    assert st.loc["yd3", "thesis"] == 0.005 and st.loc["yd3", "ours"] == 0.0005
    assert "ERRATA 8" in st.loc["yd3", "note"] and st.loc["yd1", "note"] == ""
    assert (f[f.setting == "alpha_0"].note.str.contains("ERRATA 6")).all()
    gain = f[f.setting == "adaptive_gain"].set_index("reference")
    assert gain.loc["yd2", "ours"] == gain.loc["yd2", "thesis"] == 0.015


def test_compute_time_table_units(tmp_path):
    m = _metrics()
    out = _compute_time(m, tmp_path)
    f = out.frame.set_index(["controller", "reference"])
    src = m.set_index(["controller", "reference"])
    np.testing.assert_allclose(f.mean_us, src.compute_mean_ns / 1000.0, rtol=1e-12)
    np.testing.assert_allclose(f.max_us, src.compute_max_ns / 1000.0, rtol=1e-12)
    quoted = load_table("other_reported_figures").set_index("quantity")
    th = float(quoted.loc["ampc_np3_mean_compute_time_1hz", "value"])  # ms, §4.4
    assert f.loc[("ampc_np3", "yd1"), "thesis_mean_us"] == pytest.approx(1000 * th, rel=1e-12)
    assert np.isnan(f.loc[("mrac", "yd1"), "thesis_mean_us"])
    back = pd.read_csv(out.csv_path)
    np.testing.assert_array_equal(back.mean_us, out.frame.mean_us)


def test_markdown_round_trip():
    df = pd.DataFrame({"a": ["x|y", "z"], "b": [1.23456, np.nan]})
    md = markdown_table(df, decimals=2)
    back = parse_markdown_table(md + "\n\nnot a table\n| other | table |\n")
    assert list(back.columns) == ["a", "b"]
    assert back.b.tolist() == ["1.23", "—"]


def test_tables_accept_the_stage_artifact_shapes(tmp_path):
    """Column names of the identify/invert stages' artifacts (workbench/stages)."""
    # identify: pi_model with r_V, mu and attrs meta A_um_per_V.
    pm = pd.DataFrame({"i": np.arange(1, 17), "r_V": np.arange(1.0, 17.0), "mu": np.full(16, 0.05)})
    pm.attrs["meta"] = {"A_um_per_V": 0.61}
    t21 = pd.read_csv(table_2_1(pm, tmp_path).csv_path)
    assert t21[t21.i == "A"].weight_mu_identified.iloc[0] == 0.61
    # identify: arx_models, one row per model; thesis_* rows are skipped.
    arx = pd.DataFrame(
        {
            "model": ["least_squares", "output_error", "thesis_table_3_1_a2_minus"],
            "a1": [-1.9, -0.95, -0.9549],
            "a2": [0.9, -0.02, -0.01666],
            "b1": [0.01, 0.026, 0.02623],
            "b2": [-0.0099, 0.0076, 0.007647],
        }
    )
    t31 = pd.read_csv(table_3_1(arx, tmp_path).csv_path).set_index("parameter")
    assert list(t31.columns) == [
        "thesis_as_printed",
        "thesis_a2_sec_4_2_2",
        "least_squares",
        "output_error",
    ]
    assert t31.loc["a1", "output_error"] == -0.95
    # invert: inverse_pi (r_hat_um, mu_hat_V_per_um) and inverse_table_2_2 (*_computed).
    inv_pi = pd.DataFrame(
        {"i": np.arange(1, 17), "r_hat_um": np.arange(16) * 1.1, "mu_hat_V_per_um": -0.01}
    )
    inv_pi.attrs["meta"] = {"A_hat_V_per_um": 1.0 / 0.61}
    cmp = pd.DataFrame(
        {
            "i": np.arange(1, 17),
            "r_hat_computed": np.arange(16) * 0.9,
            "mu_hat_computed": -0.02,
            "r_hat_printed": 0.0,
        }
    )
    t22 = pd.read_csv(table_2_2(cmp, tmp_path, identified_inverse=inv_pi, A_hat=2.0).csv_path)
    a = t22[t22.i == "A_hat"].iloc[0]
    assert a.mu_hat_eq == 2.0 and a.mu_hat_identified == pytest.approx(1 / 0.61, rel=1e-12)
    ops = t22[t22.i != "A_hat"]
    np.testing.assert_array_equal(ops.r_hat_identified.to_numpy(), inv_pi.r_hat_um.to_numpy())
    np.testing.assert_array_equal(ops.r_hat_eq.to_numpy(), cmp.r_hat_computed.to_numpy())
    with pytest.raises(ValueError, match="^inverse:"):
        table_2_2(None, tmp_path)
    # metrics: the compute_time artifact in µs, rendered as it is.
    ct = comparison.compute_time_table(_metrics().iloc[[0]])
    f = compute_time_table(ct, tmp_path).frame
    assert f.mean_us.iloc[0] == ct.mean_us.iloc[0]
    with pytest.raises(ValueError, match="^compute_time: missing columns"):
        compute_time_table(ct.drop(columns=["p99_us"]), tmp_path)
