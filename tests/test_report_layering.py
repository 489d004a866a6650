"""The report floor's seams, checked on the source: the report renders artifacts (no import of
the campaign module), trace/ is the only package importing rerun, and the rerun sink does not
import its own package module (no import cycle)."""

from __future__ import annotations

import ast
from pathlib import Path

import workbench

ROOT = Path(workbench.__file__).parent


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at the top or inside functions."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _report_floor() -> list[Path]:
    files = sorted((ROOT / "report").glob("*.py"))
    return (
        files
        + [ROOT / "stages" / "report.py", ROOT / "stages" / "metrics.py"]
        + [ROOT / "comparison.py"]
    )


def test_the_report_floor_does_not_import_the_campaign_module():
    offenders = {
        p.relative_to(ROOT).as_posix(): sorted(
            m for m in _imports(p) if m.startswith("workbench.campaign")
        )
        for p in _report_floor()
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_only_the_rerun_sink_imports_rerun():
    users = sorted(
        p.relative_to(ROOT).as_posix()
        for p in ROOT.rglob("*.py")
        if any(m == "rerun" or m.startswith("rerun.") for m in _imports(p))
    )
    assert users == ["trace/rerun_sink.py"]


def test_trace_package_and_sink_do_not_import_each_other_at_the_top():
    sink = _imports(ROOT / "trace" / "rerun_sink.py")
    assert "workbench.trace" not in sink  # the helpers come from workbench.trace.columns
    assert "workbench.trace.columns" in sink
    init = _imports(ROOT / "trace" / "__init__.py")
    assert "workbench.trace.rerun_sink" not in init  # loaded lazily, by name, on first use
