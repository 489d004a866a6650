"""The one sweep format (workbench.pipeline.sweep): a declaration file with a grid or sampled
distributions, run by ``wb sweep --from FILE``; ``--grid`` maps onto the same format."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from pipeline_toy.project import ToyProject

from workbench.cli import main
from workbench.pipeline.errors import ConfigError
from workbench.pipeline.sweep import _draw, assign, parse_sweep


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "p")


def _sweep(proj, text: str, *args: str):
    f = proj.config.parent / "sweep.toml"
    f.write_text(f'[sweep]\npipeline = "{proj.config.name}"\n' + text, encoding="utf-8")
    csv = proj.config.parent / "out.csv"
    r = CliRunner().invoke(
        main, ["sweep", "--from", str(f), "--executor", "serial", "--csv", str(csv), *args]
    )
    return r, (pd.read_csv(csv) if r.exit_code == 0 else None)


def test_grid_file_gives_the_same_table_as_the_grid_flag(proj):
    r, from_file = _sweep(proj, '[grid]\n"summarize.gain" = [1.0, 2.0]\n')
    assert r.exit_code == 0, r.output
    csv = proj.config.parent / "flag.csv"
    r = CliRunner().invoke(
        main,
        ["sweep", "--config", str(proj.config), "--executor", "serial"]
        + ["--grid", "summarize.gain=1,2", "--csv", str(csv)],
    )
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(from_file, pd.read_csv(csv))


def test_named_values_label_the_column_and_tables_replace_tables(proj):
    text = (
        '[grid."summarize.nested"]\n'
        'low = { level = 1, label = "x", values = [1.0] }\n'
        'high = { level = 9, label = "y", values = [2.0] }\n'
        '[grid]\n"summarize.gain" = [1.0, 3.0]\n'
    )
    r, table = _sweep(proj, text)
    assert r.exit_code == 0, r.output
    assert list(table.columns[:2]) == ["summarize.nested", "summarize.gain"]
    assert table["summarize.nested"].tolist() == ["low", "low", "high", "high"]
    assert table["summarize.gain"].tolist() == [1.0, 3.0, 1.0, 3.0]


def test_sampled_sweep_is_reproducible_from_its_seed_and_within_bounds(proj):
    text = (
        "[sample]\nn = 3\nseed = 7\n"
        '[sample.params."summarize.gain"]\ndist = "log_uniform"\nlow = 0.5\nhigh = 4.0\n'
    )
    r, first = _sweep(proj, text)
    assert r.exit_code == 0, r.output
    gains = first["summarize.gain"].tolist()
    assert len(gains) == 3 and all(0.5 <= g <= 4.0 for g in gains)
    rng = np.random.default_rng(7)
    expected = [math.exp(rng.uniform(math.log(0.5), math.log(4.0))) for _ in range(3)]
    assert gains == pytest.approx(expected, rel=1e-12)
    base = first["mean_um2"].iloc[0] / gains[0]
    assert first["mean_um2"].tolist() == pytest.approx([base * g for g in gains], rel=1e-12)
    r, again = _sweep(proj, text)
    pd.testing.assert_frame_equal(first, again)


def test_normal_draws_respect_bounds():
    rng = np.random.default_rng(0)
    spec = {"dist": "normal", "mean": 0.0, "std": 1.0, "low": -0.1, "high": 0.2}
    xs = [_draw(rng, "k", spec) for _ in range(200)]
    assert min(xs) >= -0.1 and max(xs) <= 0.2


def test_bad_declarations_are_one_line_errors(proj, tmp_path):
    r, _ = _sweep(proj, '[grid]\n"summarize.nope" = [1.0]\n')
    assert r.exit_code == 2 and "summarize.nope" in r.output
    r, _ = _sweep(proj, '[grid]\n"summarize.gain" = ["x"]\n')
    assert r.exit_code == 2 and "expects float" in r.output
    r, _ = _sweep(proj, "[sample]\nn = 2\nseed = 1\n[sample.params.x]\ndist = 'cauchy'\n")
    assert r.exit_code == 2 and "dist must be one of" in r.output
    f = tmp_path / "neither.toml"
    f.write_text('[sweep]\npipeline = "x.toml"\n', encoding="utf-8")
    with pytest.raises(
        ConfigError, match=r"exactly one of \[grid\], \[sample\] or \[monte_carlo\]"
    ):
        parse_sweep(f)
    r = CliRunner().invoke(main, ["sweep", "--config", str(proj.config)])
    assert r.exit_code == 2 and "--from FILE or at least one --grid" in r.output


def test_rig_keys_go_to_every_stage_with_rig_overrides():
    raw = {
        "stages": {
            "acquire": {"params": {"rig_overrides": {}}},
            "trials": {"params": {"rig_overrides": {}, "seed": 0}},
            "report": {"params": {}},
        }
    }
    assign(raw, "rig.sensor_noise_um", 0.002)
    assert raw["stages"]["acquire"]["params"]["rig_overrides"] == {"sensor_noise_um": 0.002}
    assert raw["stages"]["trials"]["params"]["rig_overrides"] == {"sensor_noise_um": 0.002}
    assert raw["stages"]["report"]["params"] == {}


def test_the_mrac_sensitivity_declaration_parses():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    decl = parse_sweep(root / "pipelines" / "sweeps" / "mrac_sensitivity.toml")
    labels = [p.columns["trials.options"] for p in decl.points]
    taus = sorted({p.columns["rig.driver_R_ohm"] for p in decl.points})
    assert labels[0] == "default" and "a_m=0.9" in labels
    assert len(taus) == 4 and len(labels) == 11 * len(taus)  # every setting at every driver tau
    assert decl.points[0].assign == {"rig.driver_R_ohm": 1.205, "trials.options": {}}
    assert decl.pipeline == (root / "pipelines" / "thesis.toml").resolve()
