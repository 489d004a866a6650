"""``wb report --compare`` (issue 14 item 4): the pure comparison functions on small frames,
then the real CLI on two short runs of the thesis pipeline that differ in one ``--set`` value
(two scratch projects, "clones"): the page lists exactly that parameter and the cells that
moved."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import pandas as pd
import pytest
from click.testing import CliRunner
from scratch_project import scratch_project

from workbench.cli import main
from workbench.pipeline import read_artifact
from workbench.report import compare
from workbench.report.claims import Claim, cell_verdict
from workbench.report.compare_page import (
    build_comparison,
    comparison_document,
    data_folder,
    labels,
)
from workbench.report.document import render_markdown
from workbench.report.provenance import RunRecord, write_run_record

ROOT = Path(__file__).resolve().parents[1]


def comparison_document_markdown(c) -> str:
    return render_markdown(comparison_document(c))


# ------------------------------------------------------------------ pure functions
def _entry(params: dict, seed: int | None = 0, code: dict | None = None) -> dict:
    return {"params": params, "seed": seed, "code": code or {}}


def test_diff_params_lists_only_what_differs_with_dotted_keys():
    a = {
        "trials": _entry({"duration_s": 2.0, "options": {"mrac": {"a_m": 0.9}}, "refs": ["yd1"]}),
        "metrics": _entry({"steady_state_start_s": 1.0}),
        "report": _entry({"formats": ["png"], "--set": {"trials.duration_s": 2.0}}),
    }
    b = {
        "trials": _entry(
            {"duration_s": 2, "options": {"mrac": {"a_m": 0.95}}, "refs": ["yd1"]}, seed=3
        ),
        "metrics": _entry({"steady_state_start_s": 1.0}),
        "report": _entry({"formats": ["png"], "--set": {"trials.options.mrac.a_m": 0.95}}),
        "extra": _entry({"n": 1}),
    }
    changes = compare.diff_params(a, b)
    assert [(c.key, c.a, c.b) for c in changes] == [
        ("trials.options.mrac.a_m", 0.9, 0.95),
        ("trials.seed", 0, 3),
    ]  # 2.0 and 2 are one number; the report's --set record is not a parameter
    assert compare.one_sided_stages(a, b) == {"extra": "B"}
    b["trials"]["params"]["new_knob"] = 1
    assert compare.diff_params(a, b)[0] == compare.ParamChange("trials.new_knob", compare.ABSENT, 1)
    assert compare.overrides(b) == {"trials.options.mrac.a_m": 0.95}
    assert compare.overrides({"trials": a["trials"]}) is None
    assert compare.diff_params(a, a) == []


def test_code_changes_names_the_modules_whose_hash_differs():
    a = {"s": _entry({}, code={"m1": "1" * 64, "m2": "2" * 64})}
    b = {"s": _entry({}, code={"m1": "1" * 64, "m2": "3" * 64, "m3": "4" * 64})}
    assert compare.code_changes(a, b) == ["m2", "m3"]
    assert compare.code_changes(a, a) == []


def _t61(rows) -> pd.DataFrame:
    return pd.DataFrame(
        rows, columns=["controller", "reference", "status", "measured_percent", "thesis_percent"]
    )


def test_diff_table_marks_moves_beyond_the_tolerance_status_changes_and_one_sided_cells():
    a = _t61(
        [
            ("pi", "yd1", "ok", 1.0, 1.0),
            ("mrac", "yd1", "ok", 0.2, 0.2),
            ("mpc", "yd1", "ok", 3.0, 3.0),
            ("ampc_np3", "yd1", "ok", math.nan, 0.4),
            ("feedforward", "yd1", "ok", 10.0, 10.0),
        ]
    )
    b = _t61(
        [
            ("pi", "yd1", "ok", 1.0 + 1e-12, 1.0),  # floating-point noise: not a move
            ("mrac", "yd1", "ok", 0.25, 0.2),
            ("mpc", "yd1", "diverged", 3.0, 3.0),
            ("ampc_np3", "yd1", "ok", math.nan, 0.4),  # NaN on both sides: no move
            ("ilc", "yd1", "ok", 0.01, math.nan),
        ]
    )
    d = compare.diff_table_6_1(a, b).set_index(["controller", "reference"])
    assert not d.loc[("pi", "yd1"), "moved"]
    assert d.loc[("mrac", "yd1"), "moved"]
    assert d.loc[("mrac", "yd1"), "delta_percent"] == pytest.approx(0.05, abs=1e-12)
    assert d.loc[("mpc", "yd1"), "moved"] and d.loc[("mpc", "yd1"), "status_b"] == "diverged"
    assert not d.loc[("ampc_np3", "yd1"), "moved"]
    assert d.loc[("feedforward", "yd1"), "only_in"] == "A"
    assert d.loc[("ilc", "yd1"), "only_in"] == "B" and d.loc[("ilc", "yd1"), "moved"]
    # A looser tolerance keeps the MRAC cell still; the status change still counts.
    loose = compare.diff_table_6_1(a, b, rtol=0.5).set_index(["controller", "reference"])
    assert not loose.loc[("mrac", "yd1"), "moved"] and loose.loc[("mpc", "yd1"), "moved"]
    with pytest.raises(ValueError, match="rtol: must be a finite number >= 0"):
        compare.diff_table_6_1(a, b, rtol=-1.0)


def test_changed_verdicts_follows_the_report_rule():
    def claim(text, verdict, ours=1.0):
        return Claim(text, 1.0, ours, verdict, where="Table 6.1", unit="%")

    a = [claim("x", "reproduces"), claim("y", "reproduces"), claim("z", "partly")]
    b = [claim("x", "reproduces", 1.1), claim("y", "does not reproduce", 3.0), claim("w", "r")]
    changed = compare.changed_verdicts(a, b)
    assert [(v.claim, v.verdict_a, v.verdict_b) for v in changed] == [
        ("y", "reproduces", "does not reproduce"),
        ("z", "partly", "not made"),
        ("w", "not made", "r"),
    ]


def test_parse_trial_names_a_bad_value():
    assert compare.parse_trial("mrac/yd1", [("mrac", "yd1")]) == ("mrac", "yd1")
    with pytest.raises(ValueError, match="expected VARIANT/REFERENCE"):
        compare.parse_trial("mrac-yd1")
    with pytest.raises(ValueError, match="no such trial in either run"):
        compare.parse_trial("mrac/yd9", [("mrac", "yd1")])


def test_a_report_folder_resolves_to_its_data_folder_and_labels_are_the_differing_part(tmp_path):
    (tmp_path / "c1" / "data" / "thesis").mkdir(parents=True)
    (tmp_path / "c1" / "data" / "thesis" / "wb.lock.json").write_text("{}")
    (tmp_path / "c1" / "reports" / "thesis").mkdir(parents=True)
    data = tmp_path / "c1" / "data" / "thesis"
    assert data_folder(tmp_path / "c1" / "reports" / "thesis") == data.resolve()
    assert data_folder(data) == data
    with pytest.raises(ValueError, match="not a data folder"):
        data_folder(tmp_path / "c1")
    assert labels(tmp_path / "c1" / "data" / "thesis", tmp_path / "c2" / "data" / "thesis") == (
        "c1",
        "c2",
    )


# ------------------------------------------------------------------ two short runs
#: The short campaign of tests/test_pipeline_thesis.py, with two controllers on two references.
SHORT = [
    "trials.duration_s=2.0",
    "metrics.steady_state_start_s=1.0",
    'trials.controllers=["pi", "mrac"]',
    'trials.references=["yd1", "yd3"]',
    "trials.extra=[]",
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
    "acquire.lag_duration_s=1.0",
    "simulate.sec_5_4_samples=4000",
    "learning.duration_s=2.0",
    "learning.iterations=1",
    'learning.references=["yd1"]',
    "learning.steady_state_start_s=1.0",
]
CHANGED = "trials.mrac_gain_scale=2.0"


def _clone(root: Path) -> Path:
    return scratch_project(root)


def _run(root: Path, *extra: str) -> None:
    sets = [x for s in (*SHORT, *extra) for x in ("--set", s)]
    cfg = ["--config", str(root / "pipelines" / "thesis.toml")]
    r = CliRunner().invoke(main, ["pipeline", "metrics", *cfg, "--jobs", "2", *sets])
    assert r.exit_code == 0, r.output


@pytest.fixture(scope="module")
def clones(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("compare")
    a, b = _clone(base / "clone-a"), _clone(base / "clone-b")
    _run(a)
    _run(b, CHANGED)
    return a / "data" / "thesis", b / "data" / "thesis"


def _md_table(md: str, heading: str) -> list[list[str]]:
    section = md.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    lines = [x for x in section.splitlines() if x.startswith("|")]
    return [[c.strip() for c in x.strip("|").split("|")] for x in lines[2:]]


def test_compare_lists_exactly_the_changed_parameter_and_the_moved_cells(clones, tmp_path):
    run_a, run_b = clones
    out = tmp_path / "cmp"
    r = CliRunner().invoke(main, ["report", "--compare", str(run_a), str(run_b), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "1 parameter(s) differ:\n  trials.mrac_gain_scale: 1.0 -> 2.0\n" in r.output

    md = (out / "index.md").read_text(encoding="utf-8")
    assert _md_table(md, "Parameters that differ") == [["trials.mrac_gain_scale", "1", "2"]]
    # Only the report stage records the --set list, and these runs stop at metrics.
    assert "--set overrides: A not recorded" in md

    # The moved cells are MRAC's, every other cell is bit-for-bit the same.
    t_a = read_artifact(run_a / "metrics" / "table_6_1.parquet").set_index(
        ["controller", "reference"]
    )
    t_b = read_artifact(run_b / "metrics" / "table_6_1.parquet").set_index(
        ["controller", "reference"]
    )
    ours = "measured_percent"
    expected = sorted(cell for cell in t_a.index if t_a.loc[cell, ours] != t_b.loc[cell, ours])
    assert expected == [("mrac", "yd1"), ("mrac", "yd3")]
    rows = _md_table(md, "Table 6.1: B − A")
    assert sorted((v, ref) for v, ref, *_, mark in rows if mark == "moved") == expected
    assert all(d == "0" for v, ref, _, _, _, d, _, mark in rows if mark == "")
    assert f"{len(expected)} of {len(t_a)} cells moved" in md

    # The verdicts that changed are the Table 6.1 cells whose verdict (the report's rule)
    # differs, plus any other claim whose verdict differs.
    changed = _md_table(md, "Verdicts that changed")
    by_rule = {
        f"{c} max steady-state error, {ref}"
        for c, ref in expected
        if cell_verdict("ok", t_a.loc[(c, ref), "ratio"], 2.0)
        != cell_verdict("ok", t_b.loc[(c, ref), "ratio"], 2.0)
    }
    assert by_rule <= {row[0] for row in changed}

    # One overlay per moved cell by default, each a real PNG linked from both pages.
    html = (out / "index.html").read_text(encoding="utf-8")
    for v, ref in expected:
        png = out / "figures" / f"overlay_{v}_{ref}.png"
        assert mpimg.imread(png).shape[0] > 100
        rel = f"figures/overlay_{v}_{ref}.png"
        assert f"]({rel})" in md and f'src="{rel}"' in html
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        f"overlay_{v}_{ref}.png" for v, ref in expected
    ]


def test_compare_overlays_the_chosen_trials(clones, tmp_path):
    run_a, run_b = clones
    c = build_comparison(run_a, run_b, trials=["pi/yd3", "pi/yd3"])
    assert list(c.overlays) == [("pi", "yd3")] and (c.a.label, c.b.label) == ("clone-a", "clone-b")


def test_compare_of_a_run_with_itself_finds_nothing(clones):
    c = build_comparison(clones[0], clones[0])
    assert c.params == [] and c.code == [] and c.verdicts == [] and c.overlays == {}
    assert c.one_sided == {}
    assert not c.table["moved"].any()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--trial", "mrac/yd9"], "--trial mrac/yd9: no such trial in either run"),
        (["--trial", "mrac"], "--trial: expected VARIANT/REFERENCE"),
        (["--rtol", "-1"], "rtol: must be a finite number >= 0"),
    ],
)
def test_bad_compare_input_is_one_line_and_writes_nothing(clones, tmp_path, args, needle):
    out = tmp_path / "cmp"
    r = CliRunner().invoke(
        main, ["report", "--compare", str(clones[0]), str(clones[1]), "--out", str(out), *args]
    )
    assert r.exit_code == 2
    (line,) = r.output.strip().splitlines()
    assert line.startswith("error: ") and needle in line, r.output
    assert not out.exists()


def test_compare_of_a_folder_that_is_no_run_names_it(clones, tmp_path):
    r = CliRunner().invoke(main, ["report", "--compare", str(tmp_path), str(clones[1])])
    assert r.exit_code == 2
    assert r.output.startswith(f"error: {tmp_path}: not a data folder"), r.output


def test_compare_options_need_compare():
    r = CliRunner().invoke(main, ["report", "--trial", "mrac/yd1"])
    assert r.exit_code == 2 and "--trial needs --compare RUN_A RUN_B" in r.output


def test_the_run_records_beside_the_reports_are_compared_when_present(clones, tmp_path):
    roots = []
    for name, data, commit in (("x", clones[0], "a" * 40), ("y", clones[1], "b" * 40)):
        root = tmp_path / name
        shutil.copytree(data, root / "data" / "thesis")
        record = RunRecord("thesis", "0.1.0", commit, False, "2026-12-15T08:00:00+00:00")
        write_run_record(root / "reports" / "thesis" / "run.json", record)
        roots.append(root)
    # Given as report folders: the data folders are found beside them.
    c = build_comparison(roots[0] / "reports" / "thesis", roots[1] / "reports" / "thesis")
    assert (c.a.label, c.b.label) == ("x", "y")
    assert c.a.run_record["git_commit"] == "a" * 40
    md = comparison_document_markdown(c)
    rows = md.split("### Run records that differ (run.json)\n", 1)[1].split("\n## ", 1)[0]
    assert [r for r in rows.splitlines() if r.startswith("| git")] == [
        f"| git_commit | {'a' * 40} | {'b' * 40} |"
    ]
    assert "date_utc" not in rows  # the same in both records
    assert [p.key for p in c.params] == ["trials.mrac_gain_scale"]


def test_the_manifest_is_checked(clones, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(clones[0], bad)
    m = json.loads((bad / "wb.lock.json").read_text())
    m["stages"]["trials"]["params_hash"] = "not a hash"
    (bad / "wb.lock.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match=re.escape("stages.trials.params_hash: expected a sha256")):
        build_comparison(bad, clones[1])
