"""The real ``wb`` commands (click) on the toy pipeline: output, exit codes, error messages."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pandas as pd
import pytest
from click.testing import CliRunner
from pipeline_toy.project import ToyProject

from workbench.cli import main
from workbench.pipeline import read_artifact


@pytest.fixture
def proj(tmp_path):
    return ToyProject(tmp_path / "p")


def wb(proj, *args):
    runner = CliRunner()
    return runner.invoke(main, [*args[:1], "--config", str(proj.config), *args[1:]])


def test_pipeline_runs_then_caches_with_reasons_and_times(proj):
    r = wb(proj, "pipeline", "--jobs", "1")
    assert r.exit_code == 0, r.output
    assert "make       ran (never built)  [" in r.output
    assert "4 ran, 0 cached" in r.output
    r = wb(proj, "pipeline", "all", "--jobs", "1", "--set", "summarize.gain=2.5")
    assert r.exit_code == 0
    assert "make       cached" in r.output
    assert "summarize  ran (params changed: gain)" in r.output
    assert (
        read_artifact(proj.artifact("summarize", "summary")).attrs["workbench"]["params"]["gain"]
        == 2.5
    )


def test_force_forms(proj):
    wb(proj, "pipeline", "--executor", "serial")
    r = wb(proj, "pipeline", "--executor", "serial", "--force", "square")
    assert r.exit_code == 0
    assert "square     ran (forced)" in r.output and "make       cached" in r.output
    r = wb(proj, "pipeline", "square", "--executor", "serial", "--force")
    assert r.exit_code == 0
    assert "make    ran (forced)" in r.output and "square  ran (forced)" in r.output
    assert "summarize" not in r.output
    r = wb(proj, "pipeline", "--executor", "serial", "--force", "nosuch")
    assert r.exit_code == 2 and "--force: unknown stage 'nosuch' (known: " in r.output


def test_bad_set_and_unknown_stage_exit_2_with_one_line(proj):
    r = wb(proj, "pipeline", "--set", "make.n=lots")
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        "error: --set make.n: expects an integer (current value 2000), got 'lots'"
    ]
    r = wb(proj, "pipeline", "--set", "make.size=3")
    assert r.exit_code == 2 and "unknown parameter make.size" in r.output
    r = wb(proj, "pipeline", "frobnicate")
    assert r.exit_code == 2 and "unknown stage 'frobnicate'" in r.output
    r = wb(proj, "pipeline", "--jobs", "0")
    assert r.exit_code == 2
    r = CliRunner().invoke(main, ["pipeline", "--config", str(proj.root / "nope.toml")])
    assert r.exit_code == 2 and "file not found" in r.output


def test_stage_value_error_is_one_line_exit_1_and_damages_nothing(proj):
    assert wb(proj, "pipeline", "--executor", "serial").exit_code == 0
    before = proj.parquet_bytes()
    manifest = (proj.data / "wb.lock.json").read_text()
    r = wb(proj, "pipeline", "--executor", "serial", "--set", "make.n=-5")
    assert r.exit_code == 1
    err = [line for line in r.output.splitlines() if line.startswith("error:")]
    assert err == [
        "error: stage 'make' failed (bad input): n: must be positive, got -5"
        " (--debug for the traceback)"
    ]
    assert "Traceback" not in r.output
    assert proj.parquet_bytes() == before
    assert (proj.data / "wb.lock.json").read_text() == manifest
    r = wb(proj, "pipeline", "--executor", "serial", "--set", "make.n=-5", "--debug")
    assert (
        r.exit_code == 1
        and "Traceback" in r.output
        and "ValueError: n: must be positive" in r.output
    )
    assert "0 ran, 4 cached" in wb(proj, "pipeline", "--executor", "serial").output


def test_status_check_and_clean(proj):
    r = wb(proj, "status")
    assert r.exit_code == 0 and "make       stale (never built)" in r.output
    assert wb(proj, "status", "--check").exit_code == 1
    wb(proj, "pipeline", "--executor", "serial")
    r = wb(proj, "status", "--check")
    assert r.exit_code == 0 and "4 fresh, 0 stale" in r.output
    r = wb(proj, "status", "--set", "square.chunks=3")
    assert "square     stale (params changed: chunks)" in r.output
    assert "summarize  stale (upstream will re-run: square)" in r.output
    r = wb(proj, "clean", "summarize")
    assert r.exit_code == 0 and not proj.artifact("summarize", "summary").exists()
    assert proj.artifact("square", "squared").exists()
    assert "summarize" not in json.loads((proj.data / "wb.lock.json").read_text())["stages"]
    r = wb(proj, "clean")
    assert r.exit_code == 0 and "removed" in r.output
    assert not list(proj.data.rglob("*.parquet"))
    assert not (proj.root / "reports" / "toy" / "summary.md").exists()


def test_report_command_builds_only_report(proj):
    r = wb(proj, "report")
    assert r.exit_code == 1 and "has not been built; run `wb pipeline summarize`" in r.output
    wb(proj, "pipeline", "summarize", "--executor", "serial")
    r = wb(proj, "report")
    assert r.exit_code == 0, r.output
    assert "report  ran (never built)" in r.output and "make" not in r.output.replace("make ", "")
    assert (proj.root / "reports" / "toy" / "summary.md").is_file()


def test_sweep_produces_one_table(proj):
    r = wb(
        proj,
        "sweep",
        "--executor",
        "serial",
        "--grid",
        "summarize.gain=1,2,4",
        "--csv",
        str(proj.root / "s.csv"),
    )
    assert r.exit_code == 0, r.output
    table = pd.read_csv(proj.root / "s.csv")
    assert list(table.columns) == ["summarize.gain", "mean_um2", "max_um2"]
    assert table["summarize.gain"].tolist() == [1.0, 2.0, 4.0]
    base = table["mean_um2"].iloc[0]
    assert table["mean_um2"].tolist() == pytest.approx([base, 2 * base, 4 * base], rel=1e-12)
    # make and square are shared: built once in the main store
    assert len(re.findall(r"square +ran \(never built\)", r.output)) == 1
    assert len(re.findall(r"square +cached \(shared with data/toy\)", r.output)) == 3
    parquet = next((proj.data / "sweeps").glob("sweep-*/summary.parquet"))
    assert read_artifact(parquet)["summarize.gain"].tolist() == [1.0, 2.0, 4.0]
    r = wb(proj, "sweep", "--grid", "summarize.gain=1,x")
    assert r.exit_code == 2 and "expects a float" in r.output
    r = wb(proj, "sweep", "--grid", "summarize.nested=1")
    assert r.exit_code == 2 and "only scalar parameters" in r.output


def test_help_explains():
    r = CliRunner().invoke(main, ["pipeline", "--help"])
    assert r.exit_code == 0
    for word in ("--force", "--jobs", "--executor", "--scheduler", "--set", "cached", "Exit codes"):
        assert word in r.output


def test_live_progress_on_tty_and_quiet_without(proj):
    import io

    from workbench.pipeline import Reporter, Runner, SerialExecutor

    live = io.StringIO()
    Runner(proj.pipeline(), SerialExecutor(), Reporter(stream=live, live=True)).run()
    text = live.getvalue()
    assert "\r" in text and "[square] [" in text and "8/8 chunks" in text
    assert "square     ran (never built)" in text
    plain = io.StringIO()
    Runner(proj.pipeline(["square.chunks=4"]), SerialExecutor(), Reporter(stream=plain)).run()
    assert "\r" not in plain.getvalue() and "4/4" not in plain.getvalue()  # StringIO: no TTY
    assert "square     ran (params changed: chunks)" in plain.getvalue()
    quiet = io.StringIO()
    Runner(proj.pipeline(), SerialExecutor(), Reporter(stream=quiet, quiet=True)).run()
    # back to the declared chunks: the run cache kept that build
    assert quiet.getvalue().strip().splitlines()[-1].startswith("0 ran, 1 cached, 3 fetched")
    assert len(quiet.getvalue().strip().splitlines()) == 1


def test_rerun_connect_travels_on_the_stage_context_not_the_environment(proj, tmp_path):
    mods = tmp_path / "mods"
    mods.mkdir()
    seen = tmp_path / "seen.json"
    (mods / "live_stage.py").write_text(
        "import json, os\n"
        "from pipeline_toy.toy import summarize as _s\n"
        "def summarize(inputs, params, ctx):\n"
        f"    with open({str(seen)!r}, 'w') as f:\n"
        "        json.dump({'ctx': ctx.rerun_connect,\n"
        "                   'env': sorted(k for k in os.environ if 'RERUN' in k),\n"
        "                   'rel': ctx.relative(ctx.root / 'a' / 'b.toml')}, f)\n"
        "    return _s(inputs, params, ctx)\n"
    )
    proj.raw["stages"]["summarize"]["fn"] = "live_stage:summarize"
    proj.save()
    r = proj.wb(
        "pipeline", "--config", "toy.toml", "--executor", "serial",
        "--rerun-connect", "127.0.0.1:9876", pythonpath=[mods],
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(seen.read_text()) == {"ctx": "127.0.0.1:9876", "env": [], "rel": "a/b.toml"}
    # a live view only: the address is not part of any cache key
    r = proj.wb("pipeline", "--config", "toy.toml", "--executor", "serial", pythonpath=[mods])
    assert "0 ran, 4 cached" in r.stdout


def test_status_check_imports_and_checks_stage_functions(proj):
    proj.raw["stages"]["summarize"]["fn"] = "pipeline_toy.toy:no_such_function"
    proj.save()
    r = wb(proj, "status")
    assert r.exit_code == 0, r.output  # no stage module imported, nothing checked
    r = wb(proj, "status", "--check")
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        f"error: {proj.config}: stages.summarize.fn: module 'pipeline_toy.toy' has no"
        " attribute 'no_such_function'"
    ]


def test_a_cached_run_imports_neither_pandas_nor_pyarrow_nor_numpy(tmp_path):
    """The cached path of ``wb pipeline`` is the engine only: start-up stays small (issue 15:
    a cached re-run within 3 % of cold). The real ``wb`` entry point, in a subprocess."""
    proj = ToyProject(tmp_path / "p")
    cfg = ["--config", str(proj.config), "--jobs", "1"]
    assert proj.wb("pipeline", *cfg).returncode == 0  # the toy's stage modules import pandas
    probe = (
        "import atexit, sys\n"
        "heavy = ('pandas', 'pyarrow', 'numpy', 'matplotlib', 'numba')\n"
        "atexit.register(lambda: print('heavy:', [m for m in heavy if m in sys.modules]))\n"
        "from workbench.cli import main\n"
        "main()\n"
    )
    r = proj.wb("pipeline", *cfg)
    assert r.returncode == 0 and "0 ran, 4 cached" in r.stdout
    (proj.root / "probe.py").write_text(probe)
    r = subprocess.run(
        [sys.executable, "probe.py", "pipeline", *cfg],
        cwd=proj.root,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "0 ran, 4 cached" in r.stdout and "heavy: []" in r.stdout, r.stdout
