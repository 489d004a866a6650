"""The report's navigation: its chapters and the anchors of its sections, figures and tables.

Anchors are derived from thesis numbers, so they are stable from run to run and across
versions: Fig. 4.12 is ``#fig-4-12``, Fig. B.1 (beyond the thesis) ``#fig-b-1``, Table 6.1
``#table-6-1``, the §4.4 compute-time table ``#table-sec-4-4``, Chapter 4 ``#ch-4``, a figure
family ``#sec-<family>`` (``#sec-pi-identification``). The index is laid out by thesis
chapter (:data:`CHAPTERS`, titles from the thesis's contents), then "Beyond the thesis"
(``#beyond``), "Does it reproduce?" (``#reproduce``) and the run's details (``#run``).
"""

from __future__ import annotations

import re

#: Thesis chapters the report has data for: number -> title (the thesis's table of contents).
CHAPTERS: dict[str, str] = {
    "2": "Chapter 2 — Feedforward compensation",
    "3": "Chapter 3 — Conventional PI control",
    "4": "Chapter 4 — Model predictive control and adaptive MPC",
    "5": "Chapter 5 — Adaptive control based on the pseudo discrete-time Bouc-Wen model",
    "6": "Chapter 6 — Comparison analysis (§6.1)",
}
#: The sections after the chapters: anchor -> title.
BEYOND, REPRODUCE, RUN = "beyond", "reproduce", "run"
TAIL_TITLES: dict[str, str] = {
    BEYOND: "Beyond the thesis",
    REPRODUCE: "Does it reproduce?",
    RUN: "Run details",
}


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def figure_anchor(number: str) -> str:
    """``"4.12"`` -> ``"fig-4-12"``; ``"B.1"`` -> ``"fig-b-1"``."""
    return "fig-" + _slug(number)


def table_anchor(number: str) -> str:
    """``"6.1"`` -> ``"table-6-1"``; ``"§4.4"`` -> ``"table-sec-4-4"``."""
    return "table-" + ("sec-" if number.startswith("§") else "") + _slug(number)


def family_anchor(family: str) -> str:
    """A figure family's section: ``"pi_identification"`` -> ``"sec-pi-identification"``."""
    return "sec-" + _slug(family)


def chapter_anchor(chapter: str) -> str:
    """``"4"`` -> ``"ch-4"``; a chapter not in :data:`CHAPTERS` (a ``B.n`` figure) ->
    :data:`BEYOND`."""
    return f"ch-{chapter}" if chapter in CHAPTERS else BEYOND


def chapter_of(number: str) -> str:
    """The thesis chapter of a figure or table number: ``"4.12"`` -> ``"4"``, ``"§4.4"`` ->
    ``"4"``; ``"B.1"`` -> ``"B"`` (beyond the thesis)."""
    return number.lstrip("§").split(".")[0]


__all__ = [
    "BEYOND",
    "CHAPTERS",
    "REPRODUCE",
    "RUN",
    "TAIL_TITLES",
    "chapter_anchor",
    "chapter_of",
    "family_anchor",
    "figure_anchor",
    "table_anchor",
]
