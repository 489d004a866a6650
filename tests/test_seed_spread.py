"""Table 6.1's seed spread (workbench.report.seed_spread): medians judged by the one rule."""

from __future__ import annotations

import pandas as pd
import pytest

from workbench.reference.catalogue import REFERENCES, thesis_cell
from workbench.report import seed_spread as ss
from workbench.report.claims import THESIS_ROWS
from workbench.report.document import Table


def _sweep(scale_by_seed: dict[int, float], status=None) -> pd.DataFrame:
    rows = []
    for seed, scale in scale_by_seed.items():
        for c in THESIS_ROWS:
            for r in REFERENCES:
                rows.append(
                    {
                        ss.SEED_COLUMN: seed,
                        "controller": c,
                        "reference": r,
                        "label": "",
                        "status": (status or {}).get((seed, c, r), "ok"),
                        "max_ss_error_percent": scale * thesis_cell(c, r),
                    }
                )
    return pd.DataFrame(rows)


def test_the_median_decides_not_one_seed():
    # Seeds 0-4 at 1, 1, 1.5, 3, 3 x the thesis: the median is 1.5x, inside the x2 band,
    # although two seeds are outside it.
    t = ss.seed_table(_sweep({0: 1.0, 1: 1.0, 2: 1.5, 3: 3.0, 4: 3.0}))
    assert len(t) == 24 and (t["n_seeds"] == 5).all() and (t["n_ok"] == 5).all()
    assert t["median_ratio"].tolist() == pytest.approx([1.5] * 24)
    assert (t["verdict_of_median"] == "reproduces").all()
    assert t["min_percent"].tolist() == pytest.approx(list(t["thesis_percent"]))
    assert t["max_percent"].tolist() == pytest.approx(list(3 * t["thesis_percent"]))
    worse = ss.seed_table(_sweep({0: 1.0, 1: 3.0, 2: 3.0}))
    assert (worse["verdict_of_median"] == "does not reproduce").all()


def test_a_diverged_seed_gives_the_cell_its_status():
    t = ss.seed_table(_sweep({0: 1.0, 1: 1.0, 2: 1.0}, status={(1, "mrac", "yd3"): "diverged"}))
    cell = t[(t.controller == "mrac") & (t.reference == "yd3")].iloc[0]
    assert cell["verdict_of_median"] == "diverged" and cell["n_ok"] == 2


def test_the_section_writes_the_table_or_names_the_command(tmp_path):
    sec, tables = ss.seed_spread_section(_sweep({0: 1.0, 1: 2.5}), tmp_path)
    assert (tmp_path / "tables" / "table_6_1_seeds.csv").is_file()
    assert any(isinstance(b, Table) and len(b.rows) == 24 for b in sec.blocks)
    assert "24 of 24 thesis cells" in sec.blocks[0].text[0]  # median 1.75x: all inside
    sec, tables = ss.seed_spread_section(None, tmp_path)
    assert tables == [] and ss.COMMAND in sec.blocks[-1].text
    with pytest.raises(ValueError, match="missing columns"):
        ss.seed_table(pd.DataFrame({"controller": ["pi"]}))
