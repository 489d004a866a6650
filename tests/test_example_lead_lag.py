"""The worked example of a controller from outside the workbench (examples/lead_lag/).

Runs the real ``wb pipeline all`` on the example's pipeline file in a scratch project (a copy
of the example directory and the rig files; nothing inside ``workbench/`` is touched) and
checks that the external variant is run, measured and recorded like the thesis's.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from workbench.cli import main
from workbench.pipeline import read_artifact
from workbench.reference.catalogue import variant

ROOT = Path(__file__).resolve().parents[1]
SHORT = [
    "trials.duration_s=1.0",
    "metrics.steady_state_start_s=0.5",
    'trials.controllers=["pi", "lead_lag:LeadLag"]',
    'trials.references=["yd1", "yd2"]',
    "trials.extra=[]",
    "acquire.pi_duration_s=3.0",
    "acquire.arx_duration_s=3.0",
    "simulate.sec_5_4_samples=4000",
    "report.recording=true",
]


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("example")
    shutil.copytree(ROOT / "examples" / "lead_lag", root / "examples" / "lead_lag")
    (root / "hw").mkdir()
    shutil.copy(ROOT / "hw" / "pft1110-sim.toml", root / "hw" / "pft1110-sim.toml")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    sets = [x for s in SHORT for x in ("--set", s)]
    cfg = ["--config", str(root / "examples" / "lead_lag" / "pipeline.toml")]
    r = CliRunner().invoke(main, ["pipeline", *cfg, "all", "--jobs", "2", *sets])
    assert r.exit_code == 0, r.output
    return root


def test_external_variant_fills_table_6_1_and_case_metrics(built: Path):
    data = built / "data" / "lead_lag_example"
    t61 = read_artifact(data / "metrics" / "table_6_1.parquet")
    rows = t61[t61["controller"] == "lead_lag"]
    assert sorted(rows["reference"]) == ["yd1", "yd2"]
    assert rows["measured_percent"].notna().all() and rows["thesis_percent"].isna().all()
    cm = read_artifact(data / "metrics" / "case_metrics.parquet")
    assert set(cm.loc[cm["controller"] == "lead_lag", "status"]) == {"ok"}


def test_external_variant_is_traced_and_described_in_metadata(built: Path):
    data = built / "data" / "lead_lag_example" / "trials"
    traces = read_artifact(data / "traces.parquet")
    lead = traces[traces["controller"] == "lead_lag"]
    assert set(lead["case_id"]) == {"lead_lag-yd1", "lead_lag-yd2"}
    assert lead["est_integral_V"].notna().all()  # the example's own diagnostic
    status = read_artifact(data / "trial_status.parquet")
    known = status.attrs["workbench"]["meta"]["external_variants"]
    v = variant("lead_lag", known)  # how the report and the recording label it
    assert v.origin == "external" and v.label == "lead-lag + integral (example)"
    assert v.build == "lead_lag:LeadLag"


def test_report_and_recording_show_the_external_variant(built: Path):
    from workbench.trace.rerun_sink import read_recording_summary, trial_path

    reports = built / "reports" / "lead_lag_example"
    index = (reports / "index.md").read_text(encoding="utf-8")
    assert "lead-lag + integral (example)" in index  # its label, from the catalogue
    samples = read_recording_summary(reports / "recording.rrd")  # rerun's own reader
    base = trial_path("lead_lag", "yd1")
    assert any(entity.startswith(base) and n > 0 for entity, n in samples.items())


def test_unknown_factory_is_a_named_error():
    from workbench.campaign import CampaignCase

    with pytest.raises(ValueError, match="^controller: cannot import 'nowhere_pkg.mod'"):
        CampaignCase("nowhere_pkg.mod:Factory", "yd1")
    with pytest.raises(ValueError, match="^controller: expected 'package.module:Factory'"):
        CampaignCase(":Factory", "yd1")
