"""The conclusion map (issue 10): the sweep declaration, the engine pieces it uses (a ``rig``
table axis, ``[sweep] name``, ``optional_path_params``), the τ-range rule, and a real 2×1
grid through ``wb sweep`` drawn by the report's section."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from pipeline_toy.project import ToyProject
from scratch_project import scratch_project

from workbench.cli import main
from workbench.pipeline.errors import ConfigError
from workbench.pipeline.sweep import assign, parse_sweep
from workbench.report import conclusion_map as cm
from workbench.rigs import derivation
from workbench.rigs.sim import params_from_toml

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / cm.SWEEP_FILE


def test_the_declaration_spans_the_derivation_interval_to_beyond_the_slow_rig():
    decl = parse_sweep(SWEEP)
    assert decl.name == "conclusion_map"
    r = sorted({p.assign[cm.R_COLUMN] for p in decl.points})
    widths = sorted({cm._width(p.columns[cm.WIDTH_COLUMN]) for p in decl.points})
    assert widths == list(derivation.WIDTH_TARGETS_PERCENT)
    assert len(decl.points) == len(r) * len(widths) and len(r) >= 8
    c_uF = params_from_toml(ROOT / "hw" / "pft1110-sim.toml").capacitance_uF
    tau_ms = [x * c_uF * 1e-3 for x in r]
    slow_ms = params_from_toml(ROOT / "hw" / "pft1110-slow.toml").driver_tau_s * 1e3
    assert tau_ms[0] <= 0.013 and tau_ms[-1] > slow_ms
    steps = [b / a for a, b in zip(tau_ms, tau_ms[1:], strict=False)]
    assert max(steps) / min(steps) == pytest.approx(1.0, abs=1e-3)  # log-spaced


def test_the_15_percent_row_is_the_default_rig_hysteresis():
    decl = parse_sweep(SWEEP)
    rig = params_from_toml(ROOT / "hw" / "pft1110-sim.toml")
    row = next(p.assign["rig"] for p in decl.points if p.columns["rig"] == "15")
    assert row["a0_um_per_V"] == pytest.approx(rig.a0_um_per_V, abs=1e-4)
    assert row["weights_um_per_V"] == pytest.approx(list(rig.weights_um_per_V), abs=1e-5)


def test_a_rig_table_sets_several_fields_and_refuses_a_non_table():
    raw = {"stages": {"acquire": {"params": {"rig_overrides": {}}}}}
    assign(raw, "rig", {"a0_um_per_V": 0.7, "driver_R_ohm": 2.0})
    assert raw["stages"]["acquire"]["params"]["rig_overrides"] == {
        "a0_um_per_V": 0.7,
        "driver_R_ohm": 2.0,
    }
    with pytest.raises(ConfigError, match="table of rig fields"):
        assign(raw, "rig", 3.0)


def test_a_sweep_name_must_be_a_directory_name(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[sweep]\npipeline = "x.toml"\nname = "../up"\n[grid]\n"a.b" = [1]\n')
    with pytest.raises(ConfigError, match="plain directory name"):
        parse_sweep(f)


def test_an_optional_path_param_reruns_its_stage_when_the_file_appears_changes_or_goes(
    tmp_path,
):
    proj = ToyProject(tmp_path / "p")
    proj.raw["stages"]["summarize"]["optional_path_params"] = ["extra"]
    proj.raw["stages"]["summarize"]["params"]["extra"] = "extra.txt"
    proj.save()

    def ran() -> list[str]:
        """Stages rebuilt, from scratch or from the run cache (an earlier key's result)."""
        res, _ = proj.run()
        return sorted(res.ran + res.fetched)

    assert "summarize" in ran()
    assert ran() == []
    extra = proj.root / "extra.txt"
    extra.write_text("one")
    assert "summarize" in ran()
    assert ran() == []
    extra.write_text("two")
    assert "summarize" in ran()
    extra.unlink()
    assert "summarize" in ran()


@pytest.mark.parametrize(
    ("holds", "text"),
    [
        ([False, False, False], "none"),
        ([True, True, True], "all (0.01–1 ms)"),
        ([True, True, False], "0.01–0.1 ms"),
        ([True, False, True], "0.01, 1 ms"),
        ([False, True, False], "0.1 ms"),
    ],
)
def test_tau_intervals_are_runs_of_neighbouring_grid_points(holds, text):
    assert cm.tau_intervals([0.01, 0.1, 1.0], holds) == text


def _point(tau_R: float, errors: dict[str, float]) -> pd.DataFrame:
    rows = []
    for (c, r), e in errors.items():
        rows.append(
            {
                cm.R_COLUMN: tau_R,
                cm.WIDTH_COLUMN: "15",
                "controller": c,
                "reference": r,
                "label": "",
                "status": "ok",
                "max_ss_error_percent": e,
                "transient_s": 0.5,
            }
        )
    return pd.DataFrame(rows)


def test_point_summary_counts_cells_and_never_ranks_a_nan():
    from workbench.reference.catalogue import REFERENCES, thesis_cell
    from workbench.report.claims import THESIS_ROWS

    thesis = {(c, r): thesis_cell(c, r) for c in THESIS_ROWS for r in REFERENCES}
    good = _point(1.0, thesis)  # every cell exactly the thesis's
    bad = dict(thesis)
    bad[("mrac", "yd1")] = math.nan  # not measured
    bad[("pi", "yd3")] *= 3.0  # outside the band
    sweep = pd.concat([good, _point(10.0, bad)], ignore_index=True)
    s = cm.point_summary(cm.plant_columns(sweep, capacitance_uF=10.0))
    assert s["n_cells"].tolist() == [24, 24]
    assert s["n_within"].tolist() == [24, 22]
    assert s["n_not_measured"].tolist() == [0, 1]
    assert s["goal_met"].tolist() == [True, False]  # MRAC's NaN is not "within 2.5x"
    assert s["best_yd1"].tolist() == ["mrac", ""]  # a NaN leaves the reference unranked


def test_a_width_label_that_is_not_a_number_is_refused():
    bad = _point(1.0, {("pi", "yd1"): 1.0}).assign(rig="wide")
    with pytest.raises(ValueError, match="width label 'wide'"):
        cm.plant_columns(bad, 10.8)


# ---------------------------------------------------------------- a real 2x1 grid
SHORT = [
    "trials.duration_s=2.0",
    "metrics.steady_state_start_s=1.0",
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
    "acquire.lag_duration_s=2.0",
    "learning.duration_s=2.0",
    "learning.steady_state_start_s=1.0",
]


@pytest.fixture(scope="module")
def small_map(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    root = tmp_path_factory.mktemp("cmap")
    scratch_project(root, sweeps=True)
    text = SWEEP.read_text(encoding="utf-8")
    text = re.sub(r'"rig.driver_R_ohm" = \[.*\]', '"rig.driver_R_ohm" = [1.205, 1100.0]', text)
    text = re.sub(r'"1[28]" = .*\n', "", text)  # the 15 % width only
    decl = root / cm.SWEEP_FILE
    decl.write_text(text, encoding="utf-8")
    sets = [x for s in SHORT for x in ("--set", s)]
    r = CliRunner().invoke(main, ["sweep", "--from", str(decl), "--jobs", "2", *sets])
    assert r.exit_code == 0, r.output
    result = root / cm.RESULT
    assert result.is_file()
    return root, cm.read_result(result)


def test_the_sweep_runs_every_thesis_cell_at_each_plant_point(small_map):
    _, sweep = small_map
    assert sorted(set(sweep[cm.R_COLUMN])) == [1.205, 1100.0]
    assert set(sweep[cm.WIDTH_COLUMN]) == {"15"}
    assert len(sweep) == 2 * 24
    # The plant changes the result: the slow driver is a different Table 6.1.
    fast = sweep[sweep[cm.R_COLUMN] == 1.205].set_index("case_id")["max_ss_error_percent"]
    slow = sweep[sweep[cm.R_COLUMN] == 1100.0].set_index("case_id")["max_ss_error_percent"]
    assert (fast != slow).any()


def test_the_report_section_draws_the_map_and_the_tau_range_table(small_map, tmp_path):
    from workbench.report.document import Image, Table

    _, sweep = small_map
    rig = {"driver_tau_s": 1.3e-5, "params": {"capacitance_uF": 10.8}}
    sec, tables = cm.conclusion_map_section(sweep, rig, tmp_path, ("png",))
    blocks = sec.blocks
    assert sec.anchor == "conclusion-map"
    assert (tmp_path / "figures" / "conclusion_map.png").stat().st_size > 10_000
    assert any(isinstance(b, Image) and "conclusion_map" in b.src for b in blocks)
    ranges = tables[0].frame
    assert list(ranges.columns) == ["conclusion", "width_15_percent"]
    assert any(c.startswith("MRAC has the smallest tracking error") for c in ranges.conclusion)
    assert any(isinstance(b, Table) and len(b.rows) == len(ranges) for b in blocks)
    points = tables[1].frame
    assert points["tau_ms"].tolist() == pytest.approx([1.205 * 10.8e-3, 1100 * 10.8e-3])
    assert (points["n_cells"] == 24).all()


def test_without_the_sweep_the_section_names_the_command(tmp_path):
    sec, tables = cm.conclusion_map_section(None, {}, tmp_path)
    assert tables == [] and cm.COMMAND in sec.blocks[-1].text
