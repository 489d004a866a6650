"""Two runs side by side (issue 14 item 4): what changed in the parameters, in Table 6.1, and in
the verdicts. Pure functions of already-loaded records and artifacts; reading two data folders
and writing the page is :mod:`workbench.report.compare_page`.

- :func:`diff_params`: every stage parameter (and stage seed) whose value differs, from each
  run's manifest entries (``data/<pipeline>/wb.lock.json``). The report stage's record of the
  ``--set`` overrides (its ``"--set"`` parameter) is not a parameter: its effect shows in the
  stage parameters it set, and :func:`overrides` lists it apart.
- :func:`diff_table_6_1`: Table 6.1 cell by cell (the metrics stage's ``table_6_1`` artifact,
  :func:`workbench.comparison.table_6_1`), with the cells that moved beyond a stated tolerance
  marked.
- :func:`changed_verdicts`: the "Does it reproduce?" verdicts that differ, each run's claims
  computed by the report's own rules (:func:`run_claims`, from
  :mod:`workbench.report.claims`), never re-derived here.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from workbench.nested import flatten
from workbench.report.claims import (
    Claim,
    beyond_claims,
    chapter_6_claims,
    claims_from_table_6_1,
    mpc_reference_claims,
)
from workbench.report.vocabulary import sort_cases

#: The report stage's parameter holding its run's ``--set`` overrides (the engine adds it for
#: stages with ``uses_overrides``, :mod:`workbench.pipeline.cache`).
OVERRIDES_PARAM = "--set"

#: Default tolerance of a moved Table 6.1 cell: relative to the larger magnitude, and
#: absolute in percentage points. Beyond floating-point noise between machines; any real
#: change of a parameter moves a cell by far more.
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL_PERCENT = 1e-9


#: The columns of :func:`diff_table_6_1`'s frame.
TABLE_DIFF_COLUMNS = (
    "controller",
    "reference",
    "thesis_percent",
    "status_a",
    "status_b",
    "measured_a_percent",
    "measured_b_percent",
    "delta_percent",
    "moved",
    "only_in",
)


class _Missing:
    """The value of a parameter in a run that does not have it (a stage not built there)."""

    def __repr__(self) -> str:
        return "(absent)"


#: See :class:`_Missing`.
ABSENT = _Missing()


@dataclass(frozen=True)
class ParamChange:
    """One parameter that differs: dotted key ``stage.param[.sub]`` (or ``stage.seed``), and its
    value in run A and in run B (:data:`ABSENT` where a run does not have it)."""

    key: str
    a: Any
    b: Any


@dataclass(frozen=True)
class VerdictChange:
    """One claim whose verdict differs between the runs, with what each run found."""

    claim: str
    where: str
    verdict_a: str
    verdict_b: str
    ours_a: str | float
    ours_b: str | float
    unit: str = ""


def _same(a: Any, b: Any) -> bool:
    """Equal as the manifest records them (JSON values: 1 and 1.0 are the same number)."""
    if a is ABSENT or b is ABSENT:
        return a is b
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(
        b, sort_keys=True, default=str
    ) or (_is_number(a) and _is_number(b) and float(a) == float(b))


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def stage_parameters(entry: Mapping[str, Any]) -> dict[str, Any]:
    """A manifest entry's parameters as compared: its ``params`` flattened, without the
    ``--set`` record (:data:`OVERRIDES_PARAM`), plus ``seed``."""
    params = {k: v for k, v in dict(entry.get("params", {})).items() if k != OVERRIDES_PARAM}
    flat = flatten(params)
    flat.setdefault("seed", entry.get("seed"))
    return flat


def diff_params(
    stages_a: Mapping[str, Mapping[str, Any]], stages_b: Mapping[str, Mapping[str, Any]]
) -> list[ParamChange]:
    """The parameters that differ between two runs.

    Parameters
    ----------
    stages_a, stages_b : mapping
        Stage name -> manifest entry (at least ``params`` and ``seed``, as in
        ``wb.lock.json``'s ``stages``).

    Returns
    -------
    list of ParamChange
        By stage name, then key, over the stages both runs built (:func:`one_sided_stages`
        names the others); a parameter one run's stage does not have is :data:`ABSENT` there.
    """
    out = []
    for stage in sorted(set(stages_a) & set(stages_b)):
        pa, pb = stage_parameters(stages_a[stage]), stage_parameters(stages_b[stage])
        for key in sorted(set(pa) | set(pb)):
            a, b = pa.get(key, ABSENT), pb.get(key, ABSENT)
            if not _same(a, b):
                out.append(ParamChange(f"{stage}.{key}", a, b))
    return out


def one_sided_stages(
    stages_a: Mapping[str, Mapping[str, Any]], stages_b: Mapping[str, Mapping[str, Any]]
) -> dict[str, str]:
    """Stages built in one run only: stage -> ``"A"`` or ``"B"`` (a run stopped earlier, a
    sweep variant that shared a stage with the main store), by stage name."""
    only = {s: "A" for s in set(stages_a) - set(stages_b)}
    only.update({s: "B" for s in set(stages_b) - set(stages_a)})
    return dict(sorted(only.items()))


def overrides(stages: Mapping[str, Mapping[str, Any]]) -> dict[str, Any] | None:
    """The run's ``--set`` overrides as its manifest recorded them (the first stage that
    records them), or None when no stage built there records them."""
    for entry in stages.values():
        params = entry.get("params", {})
        if OVERRIDES_PARAM in params:
            return dict(params[OVERRIDES_PARAM])
    return None


def code_changes(
    stages_a: Mapping[str, Mapping[str, Any]], stages_b: Mapping[str, Mapping[str, Any]]
) -> list[str]:
    """Modules (and data packages) whose code hash differs between the runs, over every
    stage's recorded ``code`` hashes: empty for two runs of one commit."""
    code_a: dict[str, str] = {}
    code_b: dict[str, str] = {}
    for stages, code in ((stages_a, code_a), (stages_b, code_b)):
        for entry in stages.values():
            code.update(entry.get("code", {}))
    return sorted(m for m in set(code_a) | set(code_b) if code_a.get(m) != code_b.get(m))


def moved(a: float, b: float, rtol: float, atol: float) -> bool:
    """Whether a cell moved: ``|b - a| > atol + rtol · max(|a|, |b|)``; a NaN on one side
    only is a move, NaN on both is not."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) != math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a != b
    return abs(b - a) > atol + rtol * max(abs(a), abs(b))


def _check_tolerance(rtol: float, atol: float) -> None:
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: must be a finite number >= 0, got {v}")


def diff_table_6_1(
    a: pd.DataFrame,
    b: pd.DataFrame,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL_PERCENT,
) -> pd.DataFrame:
    """Table 6.1 of run B against run A, one row per (controller, reference).

    Parameters
    ----------
    a, b : pandas.DataFrame
        The metrics stage's ``table_6_1`` artifacts (``controller``, ``reference``,
        ``status``, ``measured_percent`` [%], ``thesis_percent`` [%]).
    rtol, atol : float
        A cell moved when its max steady-state error changed by more than
        ``atol + rtol · max(|a|, |b|)`` percentage points (:func:`moved`), or its status
        changed, or it is in one run only.

    Returns
    -------
    pandas.DataFrame
        In the report's case order: ``controller``, ``reference``, ``thesis_percent``,
        ``status_a``, ``status_b``, ``measured_a_percent``, ``measured_b_percent``,
        ``delta_percent`` (B − A, percentage points), ``moved`` (bool), ``only_in`` (``"A"``,
        ``"B"`` or ``""``).
    """
    _check_tolerance(rtol, atol)
    need = ("controller", "reference", "status", "measured_percent", "thesis_percent")
    for name, t in (("a", a), ("b", b)):
        missing = [c for c in need if c not in t.columns]
        if missing:
            raise ValueError(f"table_6_1 of run {name.upper()}: missing columns {missing}")
    keys = ["controller", "reference"]
    cols = ["status", "measured_percent", "thesis_percent"]
    m = pd.merge(
        a[keys + cols], b[keys + cols], on=keys, how="outer", suffixes=("_a", "_b"), indicator=True
    )
    rows = []
    for r in m.to_dict("records"):
        only = {"left_only": "A", "right_only": "B"}.get(str(r["_merge"]), "")
        va, vb = float(r["measured_percent_a"]), float(r["measured_percent_b"])
        th = r["thesis_percent_a"] if only != "B" else r["thesis_percent_b"]
        status_a = "" if only == "B" else str(r["status_a"])
        status_b = "" if only == "A" else str(r["status_b"])
        rows.append(
            {
                "controller": r["controller"],
                "reference": r["reference"],
                "thesis_percent": float(th),
                "status_a": status_a,
                "status_b": status_b,
                "measured_a_percent": va,
                "measured_b_percent": vb,
                "delta_percent": vb - va,
                "moved": bool(only) or status_a != status_b or moved(va, vb, rtol, atol),
                "only_in": only,
            }
        )
    return sort_cases(pd.DataFrame(rows, columns=list(TABLE_DIFF_COLUMNS)))


def run_claims(table_6_1: pd.DataFrame, case_metrics: pd.DataFrame) -> list[Claim]:
    """The claims of one run that follow from its metrics alone, by the report's rules: every
    Table 6.1 cell and §6.1's ranking (:func:`~workbench.report.claims.claims_from_table_6_1`,
    the report's agreement band), §6.1's conclusions, ERRATA 5 and the variants beyond the
    thesis. The compute-time claims are left out: they are not deterministic."""
    return (
        chapter_6_claims(case_metrics)
        + mpc_reference_claims(case_metrics)
        + beyond_claims(case_metrics)
        + claims_from_table_6_1(table_6_1)
    )


def changed_verdicts(claims_a: Iterable[Claim], claims_b: Iterable[Claim]) -> list[VerdictChange]:
    """The claims whose verdict differs, matched by their text (in run A's order, then claims
    of run B only). A claim one run does not make has the verdict ``"not made"``."""
    a = {c.claim: c for c in claims_a}
    b = {c.claim: c for c in claims_b}
    out = []
    for text in [*a, *(t for t in b if t not in a)]:
        ca, cb = a.get(text), b.get(text)
        va = ca.verdict if ca else "not made"
        vb = cb.verdict if cb else "not made"
        if va == vb:
            continue
        ref = ca or cb
        out.append(
            VerdictChange(
                claim=text,
                where=ref.where,
                verdict_a=va,
                verdict_b=vb,
                ours_a=ca.our_value if ca else "",
                ours_b=cb.our_value if cb else "",
                unit=ref.unit,
            )
        )
    return out


def moved_cells(diff: pd.DataFrame) -> list[tuple[str, str]]:
    """``(controller, reference)`` of the cells :func:`diff_table_6_1` marked as moved."""
    sel = diff[diff["moved"]]
    return list(zip(sel["controller"], sel["reference"], strict=True))


def parse_trial(text: str, known: Sequence[tuple[str, str]] = ()) -> tuple[str, str]:
    """A ``--trial VARIANT/REFERENCE`` value as ``(variant, reference)``; ``ValueError`` naming
    it when it is not of that form or (when ``known`` is given) not a cell of either run."""
    parts = text.split("/")
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"--trial: expected VARIANT/REFERENCE (e.g. mrac/yd1), got {text!r}")
    cell = (parts[0], parts[1])
    if known and cell not in set(known):
        cells = ", ".join(f"{v}/{r}" for v, r in known)
        raise ValueError(f"--trial {text}: no such trial in either run (trials: {cells})")
    return cell


__all__ = [
    "ABSENT",
    "DEFAULT_ATOL_PERCENT",
    "DEFAULT_RTOL",
    "OVERRIDES_PARAM",
    "TABLE_DIFF_COLUMNS",
    "ParamChange",
    "VerdictChange",
    "changed_verdicts",
    "code_changes",
    "diff_params",
    "diff_table_6_1",
    "flatten",
    "moved",
    "moved_cells",
    "one_sided_stages",
    "overrides",
    "parse_trial",
    "run_claims",
    "stage_parameters",
]
