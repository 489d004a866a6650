"""Cross-stage checks of the thesis pipeline, run before any stage (``[[pipeline.checks]]``).

Each check takes every stage's parameter table (after ``--set``), keyed by stage name, and
raises ``ValueError("stage.param: ...")`` when the parameters cannot give a meaningful
result together. ``wb pipeline`` then prints that one line and exits 2 before anything runs
(docs/pipeline.md). Checks import nothing from the library: they run on every ``wb`` call,
cached ones included.
"""

from __future__ import annotations

from typing import Any


def duration_exceeds_steady_state(params: dict[str, dict[str, Any]]) -> None:
    """Refuse trials that end before Table 6.1's steady-state window begins.

    Table 6.1 reports the maximum error in steady state; the metrics stage measures it from
    ``metrics.steady_state_start_s`` to the end of each trial. A trial of
    ``trials.duration_s`` no longer than that start leaves the window empty, and every cell
    of the table would be a verdict on no data (issue 11: ``--set trials.duration_s=5``
    produced an empty Table 6.1).

    Raises
    ------
    ValueError
        ``trials.duration_s: ...`` when ``duration_s <= steady_state_start_s``, or when
        either stage or parameter is missing from the pipeline.
    """
    try:
        duration_s = float(params["trials"]["duration_s"])
        start_s = float(params["metrics"]["steady_state_start_s"])
    except KeyError as exc:
        raise ValueError(
            f"duration_exceeds_steady_state: needs trials.duration_s and"
            f" metrics.steady_state_start_s (missing {exc})"
        ) from None
    if duration_s <= start_s:
        raise ValueError(
            f"trials.duration_s: {duration_s:g} s leaves no steady state to measure:"
            f" Table 6.1's window starts at metrics.steady_state_start_s = {start_s:g} s;"
            " set trials.duration_s above it or lower metrics.steady_state_start_s"
        )
