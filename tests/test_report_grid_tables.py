"""Tables 6.1 and 5.1 as the thesis's grids (issue 14, item 3): every cell's verdict follows
the stated rule, thesis values come from the catalogue, numbers follow one formatting rule."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from workbench import comparison
from workbench.reference.catalogue import REFERENCES, table_5_1_thesis, thesis_cell
from workbench.report.campaign_tables import parse_table_6_1_markdown, table_6_1
from workbench.report.document import Document, format_value, render_html
from workbench.report.grid_tables import (
    VERDICTS,
    error_verdict,
    table_5_1_grid,
    table_6_1_grid,
)
from workbench.report.tables import table_5_1
from workbench.stages.report import mrac_settings_frame


def _metrics() -> pd.DataFrame:
    """Ours chosen against Table 6.1 (catalogue) so that each verdict, and both edges of the
    2x band, occur: PI yd1 1 % row: thesis 1, 6, 20, 1."""
    rows = [
        ("pi", "yd1", 1.5, "ok"),  # x1.5: within
        ("pi", "yd2", 2.0, "ok"),  # x0.333: better
        ("pi", "yd3", 50.0, "ok"),  # x2.5: worse
        ("pi", "yd4", 2.0, "ok"),  # x2 exactly: within (the band is closed)
        ("mpc", "yd1", 1.5, "ok"),  # thesis 3, x0.5 exactly: within
        ("mrac", "yd1", 0.1, "diverged"),  # a diverged trial is worse, whatever its number
        ("ff_pi", "yd1", 0.38, "ok"),  # beyond the thesis: ours only
    ]
    return pd.DataFrame(rows, columns=["controller", "reference", "max_ss_error_percent", "status"])


@pytest.fixture(scope="module")
def grid():
    return table_6_1_grid(comparison.table_6_1(_metrics()))


def _cell(grid, label: str, ref: str):
    col = grid.columns.index(REFERENCES[ref].short_label)
    return dict(grid.rows)[label][col]


def test_table_6_1_grid_is_the_thesis_layout_with_catalogue_values(grid):
    assert grid.columns == tuple(REFERENCES[r].short_label for r in REFERENCES)
    labels = [label for label, _ in grid.rows]
    assert labels == [
        "feedforward (inverse PI)",
        "PI control",
        "MPC (N_p = 3)",
        "AMPC (N_p = 3)",
        "AMPC (N_p = 5)",
        "MRAC",
    ]
    for label, key in (("PI control", "pi"), ("feedforward (inverse PI)", "feedforward")):
        for r in REFERENCES:
            assert _cell(grid, label, r).thesis == thesis_cell(key, r)


def test_each_cell_is_coloured_by_the_stated_rule(grid):
    expect = {
        ("PI control", "yd1"): "within",
        ("PI control", "yd2"): "better",
        ("PI control", "yd3"): "worse",
        ("PI control", "yd4"): "within",
        ("MPC (N_p = 3)", "yd1"): "within",
        ("MRAC", "yd1"): "worse",
        ("feedforward (inverse PI)", "yd1"): "not measured",
        ("MPC (N_p = 3)", "yd2"): "not measured",
    }
    for (label, ref), verdict in expect.items():
        assert _cell(grid, label, ref).verdict == verdict, (label, ref)
    table = grid.table()
    row = next(r for r in table.rows if r[0] == "PI control")
    assert [c.css for c in row[1:]] == ["grid-within", "grid-better", "grid-worse", "grid-within"]
    page = render_html(Document("t", [table]))
    assert '<td class="grid-worse">50.00 / 20 ×2.50 ✗</td>' in page
    assert _cell(grid, "MRAC", "yd1").text() == "0.10 / 0.2 ×0.50 [diverged] ✗"
    assert _cell(grid, "feedforward (inverse PI)", "yd1").text() == "— / 10 ·"


def test_the_rule_is_the_claims_rule_and_is_stated(grid):
    assert error_verdict("ok", 2.0, 1.0) == "within"
    assert error_verdict("ok", 2.0000001, 1.0) == "worse"
    assert error_verdict("ok", 0.4999999, 1.0) == "better"
    assert error_verdict("ok", math.nan, 1.0) == "not measured"
    assert error_verdict("failed", math.nan, 1.0) == "worse"
    assert error_verdict("ok", 1.0, math.nan) == "no thesis"
    md = grid.markdown()
    for key in ("within", "better", "worse", "not measured"):
        mark, text = VERDICTS[key][1], VERDICTS[key][2]
        assert f"{mark} {text}" in md


def test_beyond_grid_holds_ours_only():
    beyond = table_6_1_grid(comparison.table_6_1(_metrics()), beyond=True)
    assert beyond.beyond and beyond.anchor == "table-6-1-beyond"
    assert [label for label, _ in beyond.rows] == ["feedforward + PI"]
    cell = dict(beyond.rows)["feedforward + PI"][0]
    assert cell.verdict == "no thesis" and cell.text() == "0.38"


def test_table_6_1_file_shows_both_grids_and_parses_back(tmp_path):
    out = table_6_1(comparison.table_6_1(_metrics()), tmp_path)
    assert [g.beyond for g in out.grids] == [False, True]
    text = out.md_path.read_text(encoding="utf-8")
    assert (
        text.index("| PI control |") < text.index("| feedforward + PI |") < text.index("Long form:")
    )
    back = parse_table_6_1_markdown(text)
    merged = _metrics().merge(back, on=["controller", "reference"], validate="one_to_one")
    assert len(merged) == len(_metrics())
    assert (merged.ours.round(2) == merged.max_ss_error_percent.round(2)).all()


def test_table_5_1_grid_states_same_differs_and_open_settings(tmp_path):
    settings = mrac_settings_frame()
    g = table_5_1_grid(settings)
    rows = dict(g.rows)
    thesis = table_5_1_thesis()
    ts = rows["sampling time (s)"]
    # ERRATA 8: the printed 0.005 s for y_d3, y_d4 is read as 0.0005 s.
    assert [c.verdict for c in ts] == ["same", "same", "differs", "differs"]
    assert [c.thesis for c in ts] == list(thesis["sampling_time_s"])
    assert {c.verdict for c in rows["adaptive gain Γ"]} == {"same"}
    assert {c.verdict for c in rows["α₀"]} == {"no thesis"}
    assert ts[2].text() == "0.0005 / 0.005 ≠"
    out = table_5_1(settings, tmp_path)
    md = out.md_path.read_text(encoding="utf-8")
    assert "| sampling time (s) | 0.0005 / 0.0005 = | 0.0005 / 0.0005 = | 0.0005 / 0.005 ≠" in md
    assert "Long form:" in md


@pytest.mark.parametrize(
    ("x", "decimals", "text"),
    [
        (-0.0, 4, "0.0000"),
        (-1e-7, 4, "0.0000"),
        (-0.00004, 4, "0.0000"),
        (-0.4, 0, "0"),
        (-0.0, None, "0"),
        (-1e-12, None, "-1e-12"),  # not zero at 6 significant digits: the sign stays
        (-0.25, 2, "-0.25"),
        (float("nan"), 2, "—"),
    ],
)
def test_one_rule_for_numbers_and_signed_zeros(x, decimals, text):
    assert format_value(x, decimals) == text
