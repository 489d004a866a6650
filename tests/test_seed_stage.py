"""Table 6.1 over seeds (issue 10, item 9): the seeds stage's median table, the report's
overlay that makes every Table 6.1 verdict judge the median, the section of the derived point
and both ends, and the ends sweep's rigs against the derivation procedure."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pandas as pd
import pytest

from workbench.pipeline.sweep import parse_sweep
from workbench.reference.catalogue import REFERENCES, thesis_cell
from workbench.report import seed_spread as ss
from workbench.report.claims import THESIS_ROWS, claims_from_table_6_1
from workbench.report.document import Table
from workbench.report.seed_medians import case_metrics_by_median, table_6_1_by_median
from workbench.rigs import derivation as D
from workbench.rigs.sim import DEFAULT_RIG_FILE, params_from_toml
from workbench.stages.seeds import median_table

ROOT = Path(__file__).resolve().parents[1]


def _per_seed(scale_by_seed: dict[int, float], status=None) -> pd.DataFrame:
    rows = []
    for seed, scale in scale_by_seed.items():
        for c in THESIS_ROWS:
            for r in REFERENCES:
                rows.append(
                    {
                        "seed": seed,
                        "case_id": f"{c}-{r}",
                        "controller": c,
                        "reference": r,
                        "status": (status or {}).get((seed, c, r), "ok"),
                        "max_ss_error_percent": scale * thesis_cell(c, r),
                        "transient_s": float(seed),
                    }
                )
    return pd.DataFrame(rows)


def test_the_median_decides_not_one_seed():
    # Seeds 0-4 at 1, 1, 1.5, 3, 3 x the thesis: the median is 1.5x, inside the x2 band,
    # although two seeds are outside it; the claims judge the median.
    t = median_table(_per_seed({0: 1.0, 1: 1.0, 2: 1.5, 3: 3.0, 4: 3.0}))
    assert len(t) == 24 and (t["n_seeds"] == 5).all() and (t["n_ok"] == 5).all()
    assert t["ratio"].tolist() == pytest.approx([1.5] * 24)
    assert t["min_percent"].tolist() == pytest.approx(list(t["thesis_percent"]))
    assert t["max_percent"].tolist() == pytest.approx(list(3 * t["thesis_percent"]))
    assert t["transient_s"].tolist() == pytest.approx([2.0] * 24)
    cells = [c for c in claims_from_table_6_1(t) if c.where == "Table 6.1"]
    assert len(cells) == 24 and {c.verdict for c in cells} == {"reproduces"}
    assert all("median of 5 seeds" in c.note for c in cells)
    worse = median_table(_per_seed({0: 1.0, 1: 3.0, 2: 3.0}))
    verdicts = {c.verdict for c in claims_from_table_6_1(worse) if c.where == "Table 6.1"}
    assert verdicts == {"does not reproduce"}


def test_a_diverged_seed_gives_the_cell_its_status_and_no_ok_seed_is_not_measured():
    bad = {(1, "mrac", "yd3"): "diverged"} | {(s, "pi", "yd1"): "failed" for s in (0, 1, 2)}
    t = median_table(_per_seed({0: 1.0, 1: 1.0, 2: 1.0}, status=bad)).set_index(
        ["controller", "reference"]
    )
    assert t.loc[("mrac", "yd3"), "status"] == "diverged"
    assert t.loc[("mrac", "yd3"), "n_ok"] == 2
    assert t.loc[("pi", "yd1"), "n_ok"] == 0
    assert math.isnan(t.loc[("pi", "yd1"), "measured_percent"])


def test_the_report_overlay_replaces_only_the_cells_the_seeds_table_has():
    seeds = median_table(_per_seed({0: 1.0, 1: 2.0, 2: 2.0}))  # medians 2x the thesis
    one = median_table(_per_seed({0: 1.0}))  # the trials seed alone
    beyond = pd.DataFrame(
        [{"controller": "ff_pi", "reference": "yd1", "status": "ok", "measured_percent": 0.3}]
    )
    t61 = pd.concat([one.drop(columns=["min_percent", "max_percent"]), beyond])
    t61.attrs["meta"] = {"steady_state_start_s": 5.0}
    out = table_6_1_by_median(t61, seeds)
    assert len(out) == 25 and out.attrs["meta"] == {"steady_state_start_s": 5.0}
    thesis = out[out["controller"].isin(THESIS_ROWS)]
    assert thesis["ratio"].tolist() == pytest.approx([2.0] * 24)
    assert out.iloc[-1]["measured_percent"] == 0.3 and math.isnan(out.iloc[-1]["n_seeds"])
    assert table_6_1_by_median(t61, pd.DataFrame()) is t61

    cm = _per_seed({0: 1.0}).assign(label="")
    extra = cm.iloc[[0]].assign(label="hold", max_ss_error_percent=99.0)
    cm = pd.concat([cm, extra], ignore_index=True)
    m = case_metrics_by_median(cm, seeds)
    main = m[m["label"] == ""]
    assert main["max_ss_error_percent"].tolist() == pytest.approx(
        [
            2.0 * thesis_cell(c, r)
            for c, r in zip(main["controller"], main["reference"], strict=True)
        ]
    )
    assert m.iloc[-1]["max_ss_error_percent"] == 99.0  # a labelled case keeps its own


def test_the_section_shows_three_grids_or_names_the_command(tmp_path):
    derived = median_table(_per_seed({0: 1.0, 1: 1.0, 2: 1.0}))
    ends = pd.concat(
        [
            median_table(_per_seed({0: 1.0, 1: 3.0, 2: 3.0})).assign(rig="fast-end"),
            median_table(_per_seed({0: 1.5})).assign(rig="slow-end"),
        ],
        ignore_index=True,
    )
    sec, tables = ss.seed_spread_section(derived, ends, tmp_path)
    assert (tmp_path / "tables" / "table_6_1_ends.csv").is_file()
    grids = [b for b in sec.blocks if isinstance(b, Table)]
    assert len(grids) == 3 and all(len(g.rows) == 6 for g in grids)
    text = " ".join(str(b.text) for b in sec.blocks if hasattr(b, "text"))
    assert "The derived default rig" in text and "24 of 24" in text and "0 of 24" in text
    written = pd.read_csv(tmp_path / "tables" / "table_6_1_ends.csv")
    assert list(dict.fromkeys(written["rig"])) == ["derived", "fast-end", "slow-end"]
    sec, tables = ss.seed_spread_section(derived, None, tmp_path)
    assert tables == [] and ss.COMMAND in sec.blocks[-1].text
    with pytest.raises(ValueError, match="no 'rig' column"):
        ss.seed_spread_section(derived, derived, tmp_path)


def test_rig_summary_counts_the_goal():
    t = median_table(_per_seed({0: 1.0}))
    t.loc[t["controller"] == "mrac", "ratio"] = [1.0, 2.4, 2.6, 1.0]
    t.loc[(t["controller"] == "pi") & (t["reference"] == "yd1"), "ratio"] = 2.1
    s = ss.rig_summary(t)
    # MRAC 2.4x and 2.6x and PI 2.1x are outside x2; MRAC 2.6x is outside its x2.5 goal
    assert s["n_cells"] == 24 and s["n_within"] == 21
    assert s["mrac_within"] is False
    assert s["mrac_ratios"]["yd2"] == pytest.approx(2.4)


def _end_params(label: str):
    decl = parse_sweep(ROOT / ss.SWEEP_FILE)
    row = next(p.assign["rig"] for p in decl.points if p.columns["rig"] == label)
    base = params_from_toml(DEFAULT_RIG_FILE)
    return dataclasses.replace(
        base,
        driver_R_ohm=row["driver_R_ohm"],
        a0_um_per_V=row["a0_um_per_V"],
        weights_um_per_V=tuple(row["weights_um_per_V"]),
    )


def test_the_ends_are_the_corners_of_the_evidence_interval():
    """The sweep's rigs meet the derivation's targets (workbench.rigs.derivation): the fast end
    K_u = K_p/0.5 with an 18 % loop (R = 0, the bound: the ideal driver already exceeds that
    K_u), the slow end K_u = 2.286 V/µm with a 12 % loop; both at Table 3.1's DC gain."""
    low, _centre, high = D.ku_targets()
    decl = parse_sweep(ROOT / ss.SWEEP_FILE)
    assert decl.name == "table_6_1_ends" and decl.until == "seeds"
    assert [p.columns["rig"] for p in decl.points] == ["fast-end", "slow-end"]
    for label, width, ku in (("fast-end", 18.0, low), ("slow-end", 12.0, high)):
        p = _end_params(label)
        got_width, gain = D.loop_width(p)
        assert got_width == pytest.approx(width, abs=0.02), label
        assert gain == pytest.approx(D.gain_target_um_per_V(), abs=1e-3), label
        k_u = D.ultimate_gain_of(p).k_u
        if p.driver_R_ohm == 0.0:
            assert k_u >= ku, label  # at the bound
        else:
            assert k_u == pytest.approx(ku, rel=0.01), label


def test_a_trial_caption_quotes_its_seed_and_judges_the_median():
    from workbench.report.captions import CaptionFacts, _error_text

    facts = CaptionFacts(
        errors={("mrac", "yd2"): (1.5, 1.0, "ok")}, medians={("mrac", "yd2"): (2.5, 5, "ok")}
    )
    text = _error_text(facts, "mrac", "yd2")
    assert "1.5 % (this trial); median over 5 seeds 2.5 %" in text
    assert "×2.5" in text and "worse" in text  # the median's verdict, not this trial's
    alone = _error_text(CaptionFacts(errors={("mrac", "yd2"): (1.5, 1.0, "ok")}), "mrac", "yd2")
    assert "median" not in alone and "×1.5" in alone
