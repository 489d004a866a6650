"""Cases sent to the executor as one batch per controller variant, heaviest first.

A worker process loads numba's cached machine code for each fused driver (one per
controller kernel and rig kernel, :mod:`workbench.fused_loop`) and each controller kernel the
first time it runs one: a quarter of a second each on the 2-core machine, so a pool that
spreads every variant's cases over every worker loads every kernel in every worker. One
task per variant loads each variant's kernels in one worker. The batches go out heaviest
first (a timed case, :mod:`workbench.campaign.timing`, costs a Python step per sample:
:data:`TIMED_WEIGHT` untimed fused trials) so that the last task to start is a short one.
"""

from __future__ import annotations

from collections.abc import Sequence

from workbench.campaign.cases import CampaignCase

__all__ = ["TIMED_WEIGHT", "by_variant"]

#: Cost of a timed case in untimed fused trials (the replay pass: ~0.15 s against ~0.03 s).
TIMED_WEIGHT = 6


def by_variant(cases: Sequence[CampaignCase]) -> list[list[int]]:
    """Indices of ``cases`` grouped by controller variant (each group in case order), the
    groups ordered by their weight (:data:`TIMED_WEIGHT` per timed case, 1 per other),
    heaviest first, ties in order of first appearance."""
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(cases):
        groups.setdefault(c.controller, []).append(i)

    def weight(group: list[int]) -> int:
        return sum(TIMED_WEIGHT if cases[i].timed else 1 for i in group)

    return sorted(groups.values(), key=weight, reverse=True)  # stable: ties keep their order
