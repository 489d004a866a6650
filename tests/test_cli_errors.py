"""The command line's error lines (issue 14 item 6): "did you mean" for a mistyped command,
option or stage name, and one prefix, ``error:``, for every error whichever layer raised it
(click's usage errors, a command's ClickException, the engine's errors)."""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner
from pipeline_toy.project import ToyProject

from workbench.cli import ERROR_PREFIX, main


@pytest.fixture
def toy(tmp_path) -> ToyProject:
    return ToyProject(tmp_path / "p")


def _wb(*args: str):
    return CliRunner().invoke(main, list(args))


def _error_line(output: str) -> str:
    """The one error line of ``output``; no other spelling of the prefix anywhere."""
    assert "Error:" not in output, output
    (line,) = [x for x in output.splitlines() if x.startswith(ERROR_PREFIX)]
    return line


@pytest.mark.parametrize(
    "typo, suggestion", [("pipline", "pipeline"), ("statsu", "status"), ("reprot", "report")]
)
def test_a_mistyped_command_gets_the_closest_name(typo, suggestion):
    r = _wb(typo)
    assert r.exit_code == 2
    line = _error_line(r.output)
    assert line == f"error: No such command '{typo}'. Did you mean '{suggestion}'?"
    assert "Usage: " in r.output  # click's usage line and help hint stay


def test_wb_alone_shows_the_help_not_an_error():
    r = _wb()
    assert r.exit_code == 2  # click's code for a group called without a command
    assert r.output.startswith("Usage: ") and "Commands:" in r.output
    assert ERROR_PREFIX not in r.output


def test_a_command_far_from_every_name_gets_no_suggestion():
    r = _wb("zzzzzz")
    assert r.exit_code == 2
    assert _error_line(r.output) == "error: No such command 'zzzzzz'."


def test_a_mistyped_option_gets_the_closest_name():
    r = _wb("pipeline", "--forc")
    assert r.exit_code == 2
    assert _error_line(r.output) == "error: No such option '--forc'. Did you mean '--force'?"


@pytest.mark.parametrize(
    "args, start",
    [
        (["pipeline", "sqare"], "error: stage: unknown stage 'sqare'"),
        (["status", "sqare"], "error: stage: unknown stage 'sqare'"),
        (["clean", "sqare"], "error: stage: unknown stage 'sqare'"),
        (["pipeline", "all", "--force", "sqare"], "error: --force: unknown stage 'sqare'"),
        (["pipeline", "--remeasure", "sqare"], "error: --remeasure: unknown stage 'sqare'"),
        (["sweep", "--grid", "make.n=10,20", "--until", "sqare"], "error: --until: unknown"),
        (["pipeline", "--set", "sqare.chunks=2"], "error: --set sqare.chunks: unknown stage"),
        (["pipeline", "--set", "square.chunk=2"], "error: --set square.chunk: unknown parameter"),
    ],
)
def test_a_mistyped_stage_or_parameter_gets_the_closest_name(toy, args, start):
    r = _wb(*args, "--config", str(toy.config))
    assert r.exit_code == 2, r.output
    line = _error_line(r.output)
    assert line.startswith(start), line
    assert re.search(r"did you mean '(square|chunks)'\?$", line), line
    assert "(known: " in line


@pytest.mark.parametrize(
    "args, needle",
    [
        (["pipeline", "--jobs", "0"], "Invalid value for '--jobs' / '-j'"),  # click
        (["clean", "make", "--all"], "give STAGE names or --all, not both"),  # UsageError
        (["pipeline", "--set", "make.n=lots"], "--set make.n: expects an integer"),  # engine
        (["acquire", "--from", "no-such-file.csv", "--out", "x.parquet"], "no-such-file.csv"),
        (["view", "--bind", "not-an-ip", "--print-path"], "must be an IP address"),
        (["report", "--compare", "nowhere-a", "nowhere-b"], "nowhere-a: no such folder"),
    ],
)
def test_every_error_path_uses_one_prefix(toy, args, needle, monkeypatch):
    monkeypatch.chdir(toy.root)
    r = _wb(*args, *(["--config", str(toy.config)] if args[0] in ("pipeline", "clean") else []))
    assert r.exit_code != 0
    assert needle in _error_line(r.output), r.output
