"""The report lists its run's ``--set`` overrides, and they are part of its cache key
(``uses_overrides``); a bad ``trials.rig`` file is one line naming the file (issue 11)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.pipeline.declaration import load_pipeline

ROOT = Path(__file__).resolve().parents[1]
#: The short campaign of tests/test_pipeline_thesis.py, written into the pipeline file itself
#: so that a run can have no --set at all.
SHORT = {
    "trials.duration_s": "2.0",
    "metrics.steady_state_start_s": "1.0",
    "trials.controllers": '["pi", "mrac"]',
    "trials.references": '["yd1"]',
    "acquire.pi_duration_s": "3.0",
    "acquire.arx_duration_s": "3.0",
    "simulate.sec_5_4_samples": "4000",
    "learning.duration_s": "2.0",
    "learning.iterations": "2",
    "learning.references": '["yd1"]',
    "learning.steady_state_start_s": "1.0",
}


def _short_declaration(text: str) -> str:
    """thesis.toml with the SHORT values in place of the file's (one key per stage table)."""
    for key, value in SHORT.items():
        stage, name = key.split(".")
        head = text.index(f"[stages.{stage}.params]")
        pat = re.compile(rf"^{name} = (\[.*?\]|[^\n#]*)", re.M | re.S)
        m = pat.search(text, head)
        assert m is not None, key
        text = text[: m.start()] + f"{name} = {value} " + text[m.end() :]
    return text


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("settings")
    (root / "pipelines").mkdir()
    (root / "hw").mkdir()
    toml = root / "pipelines" / "thesis.toml"
    toml.write_text(_short_declaration((ROOT / "pipelines" / "thesis.toml").read_text()))
    shutil.copy(ROOT / "hw" / "pft1110-sim.toml", root / "hw" / "pft1110-sim.toml")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    # The rewritten file is the short configuration, and nothing else changed.
    ours = load_pipeline(toml)
    theirs = load_pipeline(
        ROOT / "pipelines" / "thesis.toml", [f"{k}={v}" for k, v in SHORT.items()]
    )
    assert {s: p.params for s, p in ours.stages.items()} == {
        s: p.params for s, p in theirs.stages.items()
    }
    return root


def _wb(project: Path, *args: str):
    cfg = ["--config", str(project / "pipelines" / "thesis.toml")]
    return CliRunner().invoke(main, [args[0], *cfg, *args[1:]])


def _run_settings(project: Path) -> str:
    md = (project / "reports" / "thesis" / "index.md").read_text(encoding="utf-8")
    return md.split("### Run settings", 1)[1].split("\n#", 1)[0]


def test_the_report_lists_the_runs_overrides_and_reruns_when_they_change(project: Path):
    r = _wb(project, "pipeline", "all", "--jobs", "1", "--set", "trials.seed=1")
    assert r.exit_code == 0, r.output
    listed = _run_settings(project)
    assert "trials.seed=1" in listed and "none" not in listed
    html = (project / "reports" / "thesis" / "index.html").read_text(encoding="utf-8")
    assert "Run settings" in html and "trials.seed=1" in html

    r = _wb(project, "pipeline", "all", "--jobs", "1")
    assert r.exit_code == 0, r.output
    assert re.search(r"report\s+ran \(.*params changed: --set", r.output), r.output
    listed = _run_settings(project)
    assert "none" in listed and "trials.seed" not in listed

    # Same overrides again: everything cached, the list still says none.
    r = _wb(project, "pipeline", "all", "--jobs", "1")
    assert r.exit_code == 0 and "0 ran, 9 cached" in r.output, r.output
    assert "none" in _run_settings(project)


BAD_RIGS = {
    # file content -> what the one line must say besides the file's name
    "this is = = not toml\n": "cannot read rig file",
    "[plant]\nnot_a_field = 3\n": "unknown section [plant]",
}


@pytest.mark.parametrize("content", sorted(BAD_RIGS))
@pytest.mark.parametrize("debug", [False, True])
def test_a_bad_trials_rig_file_is_one_line_naming_it(project: Path, content: str, debug: bool):
    bad = project / "hw" / "bad.toml"
    bad.write_text(content)
    args = ["pipeline", "all", "--jobs", "1", "--set", "trials.rig=hw/bad.toml"]
    r = _wb(project, *args, *(["--debug"] if debug else []))
    assert r.exit_code != 0
    (line,) = [x for x in r.output.splitlines() if x.startswith("error:")]
    assert "hw/bad.toml" in line and BAD_RIGS[content] in line, r.output
    assert "no case produced a trace" not in r.output
    assert ("Traceback" in r.output) == debug


def test_a_bad_value_in_a_trials_rig_file_names_the_file(project: Path):
    text = (project / "hw" / "pft1110-sim.toml").read_text()
    bad = project / "hw" / "bad-value.toml"
    bad.write_text(
        re.sub(r"^dt_s = \{ value = [0-9.e-]+", 'dt_s = { value = "fast"', text, flags=re.M)
    )
    r = _wb(project, "pipeline", "all", "--jobs", "1", "--set", "trials.rig=hw/bad-value.toml")
    assert r.exit_code != 0
    (line,) = [x for x in r.output.splitlines() if x.startswith("error:")]
    assert "hw/bad-value.toml" in line and "dt_s: must be a number" in line, r.output
