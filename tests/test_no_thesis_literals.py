"""No thesis number is typed into ``workbench/`` outside ``workbench/reference/``.

Every number the thesis prints lives in the shipped CSVs of :mod:`workbench.reference` and is
read through the catalogue (``thesis_number``, ``load_table``, ...), never typed again.

The rule this test applies
--------------------------
A *distinctive* value is a number in a shipped CSV cell written with at least 3 significant
digits (leading zeros, the decimal point and trailing zeros of a decimal do not count):
0.926, 1819, 0.9995, 0.3644, 0.02623, -0.9549, 1.0011 are distinctive; 0.5, 2, 10, 30, 150,
0.0005, 0.0010 are too generic to attribute to the thesis and are excluded. A value and its
negative are both distinctive (ERRATA 1 and 2 flip printed signs). The test parses (AST)
every ``.py`` under ``workbench/`` except ``workbench/reference/`` and fails on any numeric
literal (an ``int`` or ``float`` constant, a unary minus included) exactly equal to a
distinctive value. Values derived from thesis numbers by arithmetic (e.g. 364.4 µs for
0.3644 ms) are not caught by this rule.
"""

from __future__ import annotations

import ast
import csv
from importlib import resources
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "workbench"


def _significant_digits(text: str) -> int:
    digits = text.strip().lstrip("+-")
    mantissa = digits.split("e")[0].split("E")[0]
    if "." in mantissa:
        mantissa = mantissa.replace(".", "").lstrip("0").rstrip("0")
    else:
        mantissa = mantissa.lstrip("0").rstrip("0")
    return len(mantissa)


def distinctive_values() -> set[float]:
    """Every distinctive value of the shipped CSVs (see the module docstring) and its negative."""
    out: set[float] = set()
    for entry in resources.files("workbench.reference").iterdir():
        if not entry.name.endswith(".csv"):
            continue
        with entry.open("r", encoding="utf-8") as fh:
            for row in csv.reader(fh):
                for cell in row:
                    try:
                        value = float(cell)
                    except ValueError:
                        continue
                    if _significant_digits(cell) >= 3:
                        out |= {value, -value}
    return out


def literal_hits(source: str, values: set[float]) -> list[tuple[int, float]]:
    """``(line, value)`` of every numeric literal of ``source`` equal to one of ``values``."""
    hits = []
    negated = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            inner = node.operand
            if isinstance(inner, ast.Constant) and type(inner.value) in (int, float):
                negated.add(id(inner))
                if -inner.value in values:
                    hits.append((node.lineno, -inner.value))
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float):
            if id(node) not in negated and node.value in values:
                hits.append((node.lineno, node.value))
    return sorted(set(hits))


def test_the_rule_selects_distinctive_values_only():
    values = distinctive_values()
    for v in (0.926, 1819.0, 0.9995, 0.3644, 0.02623, -0.9549, 0.01666, 1.0011):
        assert v in values and -v in values
    for v in (0.5, 2.0, 10.0, 30.0, 150.0, 0.0005, 0.001):
        assert v not in values


def test_the_scan_catches_an_injected_literal():
    values = distinctive_values()
    source = "KP = 0.926\nA2 = -0.01666\nOK = 0.5\ndef f(x=1819):\n    return x * 2\n"
    assert literal_hits(source, values) == [(1, 0.926), (2, -0.01666), (4, 1819)]


def test_no_thesis_number_is_typed_outside_the_reference_package():
    values = distinctive_values()
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if (PACKAGE / "reference") in path.parents:
            continue
        for line, value in literal_hits(path.read_text(encoding="utf-8"), values):
            found.append(f"{path.relative_to(ROOT)}:{line}: {value!r}")
    assert not found, "thesis numbers typed outside workbench/reference/:\n" + "\n".join(found)
